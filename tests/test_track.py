"""Tests of wormtrack.track and ``wormtrack track``: colour models, sub-pixel edges and
centroids, identities through crossings and losses, real footage, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import linear_sum_assignment

from wormtrack.calibrate import Calibration, estimate_travel_axis, project_onto_axis
from wormtrack.cli import main
from wormtrack.errors import InputError, TruncatedVideoWarning, VideoError
from wormtrack.track import (
    ColorModel,
    TrackConfig,
    blob_extent,
    detect_blobs,
    learn_color,
    measure_extent_along_axis,
    track_targets,
)
from wormtrack.video import iter_frames, write_video

YELLOW = np.array([30.0, 200.0, 235.0])  # BGR
GREY = np.array([95.0, 100.0, 105.0])


# ---------------------------------------------------------------------------------
# Rendering with exact pixel coverage (anti-aliased), pixel centres at integers


def _coverage_1d(n: int, a: float, b: float) -> np.ndarray:
    c = np.arange(n)
    return np.clip(np.minimum(c + 0.5, b) - np.maximum(c - 0.5, a), 0, 1)


def _paint(image: np.ndarray, coverage: np.ndarray, colour: np.ndarray) -> np.ndarray:
    cov = coverage[..., None]
    return cov * colour + (1 - cov) * image


def _rect_coverage(shape, x0, x1, y0, y1) -> np.ndarray:
    h, w = shape
    return _coverage_1d(h, y0, y1)[:, None] * _coverage_1d(w, x0, x1)[None, :]


def _rotated_rect_coverage(shape, cx, cy, length, width, angle, ss=12) -> np.ndarray:
    """Coverage by supersampling (ss x ss per pixel) over the rectangle's bounding box."""
    h, w = shape
    u = np.array([math.cos(angle), math.sin(angle)])
    r = 0.5 * math.hypot(length, width) + 2
    x0, x1 = max(0, int(cx - r)), min(w, int(cx + r) + 1)
    y0, y1 = max(0, int(cy - r)), min(h, int(cy + r) + 1)
    off = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(x0, x1)[:, None] + off[None, :]).ravel()
    ys = (np.arange(y0, y1)[:, None] + off[None, :]).ravel()
    x, y = np.meshgrid(xs, ys)
    s = (x - cx) * u[0] + (y - cy) * u[1]
    t = -(x - cx) * u[1] + (y - cy) * u[0]
    inside = (np.abs(s) <= length / 2) & (np.abs(t) <= width / 2)
    out = np.zeros(shape)
    out[y0:y1, x0:x1] = inside.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3))
    return out


def _disc_coverage(shape, cx, cy, r, ss=8) -> np.ndarray:
    h, w = shape
    y0, y1 = max(0, int(cy - r - 2)), min(h, int(cy + r + 3))
    x0, x1 = max(0, int(cx - r - 2)), min(w, int(cx + r + 3))
    out = np.zeros(shape)
    if y0 >= y1 or x0 >= x1:
        return out
    off = (np.arange(ss) + 0.5) / ss - 0.5
    ys = (np.arange(y0, y1)[:, None] + off).ravel()
    xs = (np.arange(x0, x1)[:, None] + off).ravel()
    x, y = np.meshgrid(xs, ys)
    inside = (x - cx) ** 2 + (y - cy) ** 2 <= r * r
    out[y0:y1, x0:x1] = inside.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3))
    return out


def _background(shape, rng, noise=2.0) -> np.ndarray:
    return GREY + rng.normal(0, noise, (*shape, 3))


def _to_u8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------
# Colour models


def test_color_presets_and_specs():
    yellow = ColorModel.parse("yellow")
    assert yellow.name == "yellow" and not yellow.auto
    assert ColorModel.parse(yellow.spec) == ColorModel((18, 80, 70), (38, 255, 255), name="custom")
    red = ColorModel.parse("170,100,60:8,255,255")
    assert red.wraps
    hsv = np.array([[[175, 200, 200], [3, 200, 200], [90, 200, 200], [3, 50, 200]]], np.uint8)
    assert red.mask(hsv).ravel().tolist() == [255, 255, 0, 0]
    auto = ColorModel.parse("auto")
    assert auto.auto and auto.name == "auto"
    assert ColorModel.parse("auto:green").name == "auto:green"


@pytest.mark.parametrize(
    "spec, message",
    [
        ("purple", "bad colour spec"),
        ("1,2:3", "bad colour spec"),
        ("200,0,0:10,255,255", "hue 200"),
        ("10,0,0:20,300,255", "outside 0-255"),
        ("10,200,0:20,100,255", "lower S,V above upper"),
        ("auto:mauve", "unknown colour"),
    ],
)
def test_bad_color_specs(spec, message):
    with pytest.raises(InputError, match=message):
        ColorModel.parse(spec)


# ---------------------------------------------------------------------------------
# Sub-pixel measurement


def _rect_scenes(rng, n=16, shape=(120, 160)):
    truths, images = [], []
    for k in range(n):
        x0 = 40 + rng.uniform(0, 8)
        y0 = 30 + rng.uniform(0, 8)
        x1, y1 = x0 + 48 + rng.uniform(0, 2), y0 + 27 + rng.uniform(0, 2)
        image = _paint(_background(shape, rng), _rect_coverage(shape, x0, x1, y0, y1), YELLOW)
        truths.append((x0, x1, y0, y1))
        images.append(_to_u8(image))
    return truths, images


def _edge_errors(truths, images):
    yellow = ColorModel.parse("yellow")
    errors, centroid = [], []
    for (x0, x1, y0, y1), image in zip(truths, images):
        ex = measure_extent_along_axis(image, None, yellow, (1, 0))
        ey = measure_extent_along_axis(image, None, yellow, (0, 1))
        errors += [ex.lo_px - x0, ex.hi_px - x1, ey.lo_px - y0, ey.hi_px - y1]
        blob = detect_blobs(image, yellow)[0]
        centroid += [blob.x_px - (x0 + x1) / 2, blob.y_px - (y0 + y1) / 2]
    return np.array(errors), np.array(centroid)


def test_edges_of_an_antialiased_rectangle(rng):
    truths, images = _rect_scenes(rng)
    edges, centroid = _edge_errors(truths, images)
    # Noise of 2 grey levels is all that limits the area estimate here.
    assert np.sqrt(np.mean(edges**2)) < 0.04 and np.abs(edges).max() < 0.1
    assert np.abs(centroid).max() < 0.03


def test_edges_survive_h264_chroma_subsampling(rng, tmp_path):
    """4:2:0 video repeats colour over pixel pairs; the area estimate stays ≤ 0.1 px."""
    truths, images = _rect_scenes(rng)
    path = write_video(tmp_path / "rects.mp4", images, fps=10, crf=18)
    decoded = [f.image for f in iter_frames(path)]
    edges, centroid = _edge_errors(truths, decoded)
    assert np.sqrt(np.mean(edges**2)) <= 0.1, edges
    assert np.abs(edges).max() < 0.25
    assert np.sqrt(np.mean(centroid**2)) < 0.05


def test_edges_against_several_backgrounds(rng, tmp_path):
    """A casing-like block between a grey shadow (left), a dark cap (top) and a white
    body (right), stepped by sub-pixel amounts through H.264: each edge is unmixed
    against the background next to it (measured: 0.07 px RMSE, 0.16 px worst). With
    one median colour for the whole ring, as before, the rear edge was off by up to
    1.2 px (RMSE 0.66 px)."""
    shape = (120, 200)
    yellow = ColorModel.parse("yellow")
    truths, images = [], []
    for k in range(12):
        x0 = 60.0 + 0.37 * k + rng.uniform(-0.1, 0.1)
        x1 = x0 + 52.6
        image = np.empty((*shape, 3))
        image[:] = (150.0, 150.0, 148.0)  # the shadow behind the robot
        image = _paint(image, _rect_coverage(shape, x1, 200.0, 0.0, 120.0), np.array([212.0, 218.0, 214.0]))  # body
        image = _paint(image, _rect_coverage(shape, x0 - 20.0, x1 + 20.0, 72.0, 120.0), np.array([206.0, 214.0, 215.0]))  # board
        image = _paint(image, _rect_coverage(shape, x0 + 1.0, x1 - 1.0, 14.0, 26.0), np.array([52.0, 50.0, 48.0]))  # cap
        image = _paint(image, _rect_coverage(shape, x0, x1, 26.0, 72.0), YELLOW)
        images.append(_to_u8(image + rng.normal(0, 1.0, image.shape)))
        truths.append((x0, x1))
    path = write_video(tmp_path / "casing.mp4", images, fps=10, crf=18)
    errors = []
    for (x0, x1), frame in zip(truths, iter_frames(path)):
        blob = max(detect_blobs(frame.image, yellow), key=lambda b: b.area_px)
        extent = blob_extent(blob, (1.0, 0.0))
        errors += [extent.lo_px - x0, extent.hi_px - x1]
    errors = np.array(errors)
    print("edge errors vs exact (px): RMSE %.3f, max %.3f" % (np.sqrt(np.mean(errors**2)), np.abs(errors).max()))
    assert np.sqrt(np.mean(errors**2)) < 0.1 and np.abs(errors).max() < 0.25, errors


def test_extent_along_a_rolled_axis(rng):
    yellow = ColorModel.parse("yellow")
    shape = (150, 200)
    errors = []
    for _ in range(6):
        angle = math.radians(rng.uniform(-12, 12))
        cx, cy = 100 + rng.uniform(-5, 5), 75 + rng.uniform(-5, 5)
        cov = _rotated_rect_coverage(shape, cx, cy, 60.3, 25.7, angle)
        image = _to_u8(_paint(_background(shape, rng, 1.0), cov, YELLOW))
        u = (math.cos(angle), math.sin(angle))
        extent = measure_extent_along_axis(image, (40, 20, 120, 110), yellow, u)
        centre = cx * u[0] + cy * u[1]
        errors += [extent.lo_px - (centre - 30.15), extent.hi_px - (centre + 30.15)]
        assert extent.width_px == pytest.approx(25.7, abs=0.1)
        # Opposite direction: the same edges, with the coordinate's sign flipped.
        back = measure_extent_along_axis(image, (40, 20, 120, 110), yellow, (-u[0], -u[1]))
        assert back.lo_px == pytest.approx(-extent.hi_px, abs=0.02)
    assert np.abs(errors).max() < 0.05


def test_extent_none_without_blob(rng):
    image = _to_u8(_background((40, 40), rng))
    assert measure_extent_along_axis(image, None, ColorModel.parse("yellow")) is None
    with pytest.raises(InputError, match="non-zero"):
        blob_extent(detect_blobs(_to_u8(_paint(image, _rect_coverage((40, 40), 5, 20, 5, 20), YELLOW)), ColorModel.parse("yellow"))[0], (0, 0))


# ---------------------------------------------------------------------------------
# Tracking synthetic clips with known positions


def _clip(tmp_path, name, positions, *, shape=(120, 240), radius=7.0, occluders=(), rng=None, colours=None):
    """Write discs at ``positions[f][k]`` (NaN: not drawn) into an H.264 clip."""
    rng = rng or np.random.default_rng(0)
    frames = []
    for f, row in enumerate(positions):
        image = _background(shape, rng)
        for k, (x, y) in enumerate(row):
            if np.isfinite(x):
                image = _paint(image, _disc_coverage(shape, x, y, radius), YELLOW if colours is None else colours[k])
        for first, last, (x0, y0, x1, y1) in occluders:
            if first <= f <= last:
                image[y0:y1, x0:x1] = GREY
        frames.append(_to_u8(image))
    return write_video(tmp_path / name, frames, fps=30)


def _errors(tracks: pd.DataFrame, truth: np.ndarray, target: int, k: int) -> np.ndarray:
    rows = tracks[tracks.target == target].sort_values("frame")
    return np.hypot(rows.x_px.to_numpy() - truth[:, k, 0], rows.y_px.to_numpy() - truth[:, k, 1])


@pytest.mark.slow
def test_identity_kept_through_a_crossing(tmp_path):
    n = 70
    t = np.arange(n)
    a = np.stack([30 + 2.6 * t, 58 + 0 * t], axis=1)
    b = np.stack([210 - 2.4 * t, 63 + 0 * t], axis=1)
    truth = np.stack([a, b], axis=1)  # (frame, target, xy); they overlap around frame 38
    path = _clip(tmp_path, "cross.mp4", truth)
    tracks = track_targets(path, TrackConfig(n_targets=2, color="yellow"), progress=False)
    assert list(tracks.columns) == ["frame", "t_s", "target", "x_px", "y_px", "area_px", "ok", "score"]
    assert len(tracks) == 2 * n
    overlap = np.hypot(*(a - b).T) < 2 * 7 + 2
    for target in (0, 1):  # numbered left to right at the start: 0 = a, 1 = b
        err = _errors(tracks, truth, target, target)
        ok = tracks[tracks.target == target].sort_values("frame").ok.to_numpy().astype(bool)
        assert ok[~overlap].all()  # seen whenever apart
        assert np.nanmax(err[ok]) < 0.3  # never given the other's (or a merged) position
        assert np.isnan(err[~ok]).all()  # unseen means NaN, not a guess
        assert ok[-10:].all() and err[-10:].max() < 0.3  # same identity after the crossing


@pytest.mark.slow
def test_loss_and_recovery(tmp_path):
    n = 80
    t = np.arange(n)
    a = np.stack([30 + 1.5 * t, 40 + 0.2 * t], axis=1)
    b = np.stack([200 - 1.0 * t, 105 + 0 * t], axis=1)  # never closer than 20 px to a
    truth = np.stack([a, b], axis=1)
    hidden = (t >= 20) & (t < 50)  # 30 frames: longer than max_missing, so a full-frame search
    truth_drawn = truth.copy()
    truth_drawn[hidden, 0] = np.nan
    # ... and it comes back somewhere else: a jump the constant-velocity guess cannot bridge.
    truth_drawn[50:, 0, 1] += 25
    truth[50:, 0, 1] += 25
    path = _clip(tmp_path, "loss.mp4", truth_drawn)
    tracks = track_targets(path, TrackConfig(n_targets=2, color="yellow", max_missing=10), progress=False)
    rows = tracks[tracks.target == 0].sort_values("frame")
    assert (rows.ok.to_numpy() == ~hidden).all()
    assert rows.x_px[hidden].isna().all() and rows.area_px[hidden].isna().all()
    err = _errors(tracks, truth, 0, 0)
    assert np.nanmax(err) < 0.3
    assert _errors(tracks, truth, 1, 1).max() < 0.3
    assert tracks.attrs["full_searches"] >= 1


def test_lighting_fading_to_half(tmp_path):
    """The soft mask takes its colours from each frame: a light dimming to 55 %
    (a cloud, a lamp warming up) moves neither the centroids nor the identities."""
    n, shape = 40, (120, 240)
    rng = np.random.default_rng(4)
    t = np.arange(n)
    truth = np.stack([np.stack([40 + 2.2 * t, 50 + 0 * t], 1), np.stack([200 - 1.7 * t, 80 + 0.1 * t], 1)], 1)
    frames = []
    for f in range(n):
        image = _background(shape, rng)
        for x, y in truth[f]:
            image = _paint(image, _disc_coverage(shape, x, y, 7.0), YELLOW)
        frames.append(_to_u8(image * (1.0 - 0.45 * f / (n - 1))))
    path = write_video(tmp_path / "dusk.mp4", frames, fps=30)
    tracks = track_targets(path, TrackConfig(n_targets=2), progress=False)
    assert tracks.ok.all()
    for k in (0, 1):
        assert _errors(tracks, truth, k, k).max() < 0.3


def test_target_appearing_late_and_roi(tmp_path):
    n = 30
    t = np.arange(n)
    a = np.stack([40 + t, 60 + 0 * t], axis=1).astype(float)
    a[:10] = np.nan  # enters at frame 10
    b = np.stack([200 + 0 * t, 20 + 0 * t], axis=1).astype(float)  # outside the ROI below
    truth = np.stack([a, b], axis=1)
    path = _clip(tmp_path, "late.mp4", truth)
    tracks = track_targets(path, TrackConfig(n_targets=1, roi=(0, 40, 180, 80)), progress=False)
    assert (tracks.ok.to_numpy() == (t >= 10)).all()
    assert np.nanmax(np.hypot(tracks.x_px - a[:, 0], tracks.y_px - a[:, 1])) < 0.3
    # Start/end select frames on the output time scale; the fps override rescales t_s.
    part = track_targets(path, TrackConfig(n_targets=1, roi=(0, 40, 180, 80), fps=240, start_s=15 / 240, end_s=20 / 240))
    assert part.frame.tolist() == list(range(15, 21))
    np.testing.assert_allclose(part.t_s, np.arange(15, 21) / 240)


def test_extent_columns_while_tracking(tmp_path, rng):
    n, shape = 12, (100, 200)
    frames, truth = [], []
    for f in range(n):
        x0 = 30 + 3.37 * f
        image = _paint(_background(shape, rng), _rect_coverage(shape, x0, x0 + 40.5, 35.2, 60.8), YELLOW)
        frames.append(_to_u8(image))
        truth.append((x0, x0 + 40.5))
    path = write_video(tmp_path / "bar.mp4", frames, fps=30)
    tracks = track_targets(path, TrackConfig(n_targets=1, extent_axis=(2.0, 0.0)), progress=False)
    truth = np.array(truth)
    assert np.abs(tracks.lo_px - truth[:, 0]).max() < 0.2
    assert np.abs(tracks.hi_px - truth[:, 1]).max() < 0.2


def test_auto_colour_learnt_under_dim_orange_light(tmp_path, rng):
    """No preset fits: dim, orange-shifted "yellow" markers next to a saturated wall."""
    shape = (120, 200)
    dim_yellow = np.array([10.0, 95.0, 150.0])  # hue ≈ 18, V ≈ 150
    positions = np.array([[[50 + 2 * f, 70], [140 - f, 80]] for f in range(12)], float)
    frames = []
    for row in positions:
        image = _background(shape, rng)
        image[:, :30] = (200, 60, 20)  # a big blue wall: saturated but not compact
        image[10:14, 40:190] = (30, 30, 180)  # a thin red stripe: saturated, not compact
        for x, y in row:
            image = _paint(image, _disc_coverage(shape, x, y, 6.5), dim_yellow)
        frames.append(_to_u8(image))
    learnt = learn_color(frames[:3], 2)
    assert learnt.name == "learnt"
    assert learnt.lo[0] <= 18 <= learnt.hi[0]
    path = write_video(tmp_path / "dim.mp4", frames, fps=30)
    tracks = track_targets(path, TrackConfig(n_targets=2, color="auto"), progress=False)
    assert tracks.ok.all()
    for k in (0, 1):
        rows = tracks[tracks.target == k].sort_values("frame")
        # Low contrast, mostly in chroma (which 4:2:0 halves): a looser bound than for bright yellow.
        assert np.hypot(rows.x_px - positions[:, k, 0], rows.y_px - positions[:, k, 1]).max() < 0.5
    assert tracks.attrs["color"].name == "learnt"
    with pytest.raises(InputError, match="could not learn"):
        learn_color(frames[:3], 3)


def test_no_target_colour_is_an_input_error(tmp_path, rng):
    frames = [_to_u8(_background((48, 64), rng)) for _ in range(5)]
    path = write_video(tmp_path / "grey.mp4", frames, fps=10)
    with pytest.raises(InputError, match="no yellow target"):
        track_targets(path, TrackConfig())
    with pytest.raises(InputError, match="could not learn"):
        track_targets(path, TrackConfig(color="auto"))


# ---------------------------------------------------------------------------------
# Real footage


def _match_rmse(tracks: pd.DataFrame, gt: pd.DataFrame) -> dict[str, float]:
    """RMSE (px) of each hand-marked track against the tracked target that fits it best."""
    names = sorted(gt.track.unique())
    targets = sorted(tracks.target.unique())
    rmse = np.full((len(names), len(targets)), np.inf)
    for i, name in enumerate(names):
        marks = gt[gt.track == name]
        for j, target in enumerate(targets):
            m = marks.merge(tracks[tracks.target == target], left_on="video_frame", right_on="frame", suffixes=("_gt", ""))
            d2 = (m.x_px - m.x_px_gt) ** 2 + (m.y_px - m.y_px_gt) ** 2
            if len(m) == len(marks) and d2.notna().all():
                rmse[i, j] = float(np.sqrt(d2.mean()))
    rows, cols = linear_sum_assignment(np.where(np.isfinite(rmse), rmse, 1e9))
    return {names[i]: rmse[i, j] for i, j in zip(rows, cols)}


def test_two_carts_against_hand_marks(realdata):
    folder = realdata / "tracker-osp"
    gt = pd.read_csv(folder / "two-carts_groundtruth.csv")
    tracks = track_targets(folder / "two-carts.mp4", TrackConfig(n_targets=2, color="yellow"), progress=False)
    assert tracks.ok.all()
    rmse = _match_rmse(tracks, gt)
    print("two-carts RMSE vs hand marks (px):", rmse)  # measured: cart 1 0.89, cart 2 0.81
    assert set(rmse) == {"cart 1", "cart 2"}
    assert max(rmse.values()) <= 1.5


@pytest.mark.slow
@pytest.mark.parametrize("color", ["auto", "auto:yellow"])
def test_two_carts_learnt_colour(realdata, color):
    """Learnt from the clip itself, without hand tuning: the yellow markers, not the
    blue background (more saturated, but not compact) nor the pale checker scales."""
    folder = realdata / "tracker-osp"
    gt = pd.read_csv(folder / "two-carts_groundtruth.csv")
    tracks = track_targets(folder / "two-carts.mp4", TrackConfig(n_targets=2, color=color), progress=False)
    learnt = tracks.attrs["color"]
    assert learnt.name == "learnt" and 20 <= learnt.lo[0] <= learnt.hi[0] <= 40
    assert max(_match_rmse(tracks, gt).values()) <= 1.5


def test_block_sliding_down_the_incline_accelerates(realdata):
    """PhysTrack R1: 240 frames/s stored at 29.97. Along the board the block's position
    must grow monotonically with a speed that keeps increasing (constant-ish
    acceleration, kinetic friction below the slope's pull)."""
    path = realdata / "phystrack-incline" / "SlidingFriction_R1.mp4"
    # The ROI leaves out the green and yellow blocks parked at the bottom left.
    config = TrackConfig(n_targets=1, color="green", fps=240, roi=(0, 0, 320, 200), start_s=0.45, end_s=1.55)
    tracks = track_targets(path, config, progress=False)
    assert tracks.frame.iloc[0] == 108 and tracks.ok.mean() == 1.0
    pts = tracks[["x_px", "y_px"]].to_numpy()
    origin, u = estimate_travel_axis(pts, toward=(-1, 1))  # down the board: left and down
    along, across = project_onto_axis(pts, origin, u)
    assert np.std(across) < 1.0  # a straight line
    t = tracks.t_s.to_numpy()
    coarse = along[::12]
    assert np.all(np.diff(coarse) > 0)
    windows = np.array_split(np.arange(len(t)), 5)
    speeds = [np.polyfit(t[w], along[w], 1)[0] for w in windows]
    assert np.all(np.diff(speeds) > 0), speeds
    accel = 2 * np.polyfit(t, along, 2)[0]
    residual = along - np.polyval(np.polyfit(t, along, 2), t)
    assert accel > 0 and np.sqrt(np.mean(residual**2)) < 1.0  # px


# ---------------------------------------------------------------------------------
# Command line


def test_cli_two_carts(realdata, tmp_path, capsys):
    video = realdata / "tracker-osp" / "two-carts.mp4"
    out = tmp_path / "out"
    code = main(["track", str(video), "--targets", "2", "--px-per-m", "613.5", "--pixel-aspect", str(642 / 656), "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    tracks = pd.read_csv(out / "tracks.csv")
    assert list(tracks.columns) == ["frame", "t_s", "target", "x_px", "y_px", "x_m", "y_m", "area_px", "ok", "score"]
    cal = Calibration.from_scale(613.5, pixel_aspect=642 / 656)
    x_m, y_m = cal.to_metres(tracks.x_px, tracks.y_px)
    np.testing.assert_allclose(tracks.x_m, x_m, rtol=1e-6)
    # Displacements in metres match Tracker's (its origin and y-up axis aside).
    gt = pd.read_csv(realdata / "tracker-osp" / "two-carts_groundtruth.csv")
    for name, marks in gt.groupby("track"):
        first = marks.iloc[0]
        target = int(np.argmin([np.hypot(*(tracks[(tracks.target == k) & (tracks.frame == 0)][["x_px", "y_px"]].to_numpy()[0] - (first.x_px, first.y_px))) for k in (0, 1)]))
        rows = tracks[tracks.target == target].sort_values("frame")
        dx = (rows.x_m.to_numpy() - rows.x_m.iloc[0]) - (marks.x_m.to_numpy() - marks.x_m.iloc[0])
        assert np.sqrt(np.mean(dx**2)) < 2.5e-3  # 1.5 px
    summary = json.loads((out / "tracks.json").read_text())
    assert summary["complete"] and summary["frames_tracked"] == 15
    assert summary["calibration"]["px_per_m"] == 613.5
    assert summary["provenance"]["inputs"]["video"]["sha256"]
    assert [t["frames_seen"] for t in summary["targets"]] == [15, 15]


def test_cli_without_scale_writes_nan_metres(tmp_path, capsys):
    rng = np.random.default_rng(1)
    truth = np.array([[[40 + f, 50]] for f in range(8)], float)
    path = _clip(tmp_path, "one.mp4", truth, rng=rng)
    out = tmp_path / "out"
    assert main(["track", str(path), "--out", str(out), "--no-progress"]) == 0
    tracks = pd.read_csv(out / "tracks.csv")
    assert tracks.x_m.isna().all() and tracks.ok.all()
    assert json.loads((out / "tracks.json").read_text())["calibration"] is None


def test_save_tracks_writes_what_the_command_writes(tmp_path, capsys):
    from wormtrack.calibrate import ScaleSources, resolve_scale
    from wormtrack.schema import TRACK_FILE_COLUMNS
    from wormtrack.track import save_tracks

    rng = np.random.default_rng(1)
    truth = np.array([[[40 + f, 50]] for f in range(8)], float)
    path = _clip(tmp_path, "one.mp4", truth, rng=rng)
    assert main(["track", str(path), "--px-per-m", "500", "--out", str(tmp_path / "cli"), "--no-progress"]) == 0
    tracks = track_targets(path, TrackConfig())
    scale = resolve_scale(path, ScaleSources(px_per_m=500.0))
    out = tmp_path / "lib"
    out.mkdir()
    summary = save_tracks(out, tracks, video=path, scale=scale)
    assert (out / "tracks.csv").read_bytes() == (tmp_path / "cli" / "tracks.csv").read_bytes()
    assert list(pd.read_csv(out / "tracks.csv").columns) == list(TRACK_FILE_COLUMNS) == summary["columns"]
    written = json.loads((tmp_path / "cli" / "tracks.json").read_text())
    assert {k: v for k, v in summary.items() if k != "provenance"} == {k: v for k, v in written.items() if k != "provenance"}


@pytest.mark.slow
def test_cli_truncated_video_keeps_partial_results(tmp_path, capsys):
    rng = np.random.default_rng(2)
    truth = np.array([[[40 + f, 50]] for f in range(60)], float)
    frames = []
    for row in truth:
        image = _background((120, 240), rng, noise=12.0)  # big frames: the cut leaves whole ones
        image = _paint(image, _disc_coverage((120, 240), *row[0], 7.0), YELLOW)
        frames.append(_to_u8(image))
    full = write_video(tmp_path / "full.mp4", frames, fps=30)  # faststart: the index survives the cut
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    out = tmp_path / "out"
    assert main(["track", str(cut), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "wormtrack: warning: cut.mp4: the video broke off after" in err
    tracks = pd.read_csv(out / "tracks.csv")
    assert 5 < len(tracks) < 60 and tracks.ok.all()
    summary = json.loads((out / "tracks.json").read_text())
    assert not summary["complete"] and summary["warnings"]
    # The library says so with a class a caller can catch, not only a message.
    with pytest.warns(TruncatedVideoWarning):
        assert len(track_targets(cut, TrackConfig())) == len(tracks)


def _bad_inputs(tmp_path):
    rng = np.random.default_rng(3)
    grey = write_video(tmp_path / "grey.mp4", [_to_u8(_background((48, 64), rng)) for _ in range(4)], fps=10)
    text = tmp_path / "notes.mp4"
    text.write_text("hello")
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    full = write_video(tmp_path / "full.mp4", [_to_u8(_background((48, 64), rng, 20)) for _ in range(10)], fps=10, faststart=False)
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(full.read_bytes()[:1500])  # no index left
    return {
        "missing": ([str(tmp_path / "nope.mp4")], "video not found"),
        "not-a-video": ([str(text)], "not a video"),
        "empty": ([str(empty)], "empty file"),
        "truncated": ([str(cut)], "not a video file, or truncated"),
        "no-colour": ([str(grey)], "no yellow target"),
        "roi-outside": ([str(grey), "--roi", "50,0,20,20"], "outside the 64x48 frame"),
        "bad-roi": ([str(grey), "--roi", "1,2,3"], "bad ROI"),
        "bad-colour": ([str(grey), "--color", "0,0,0:1,1"], "bad colour spec"),
        "bad-targets": ([str(grey), "--targets", "0"], "n_targets"),
        "start-after-end": ([str(grey), "--start", "2", "--end", "1"], "end_s"),
        "no-marker": ([str(grey), "--marker-mm", "40"], "no ArUco"),
    }


def test_cli_bad_input_one_line_exit_2(tmp_path, capsys):
    for name, (args, message) in _bad_inputs(tmp_path).items():
        out = tmp_path / f"out-{name}"
        code = main(["track", *args, "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("wormtrack: error: "), (name, err)
        assert message in lines[0], (name, lines[0])
        assert not out.exists(), name  # nothing written on error


def test_cli_scale_options_follow_the_scale_rule(tmp_path, capsys):
    # Several scales may be given (one is used, the others cross-checked); a board needs its square size.
    code = main(["track", "v.mp4", "--px-per-m", "100", "--board", "4x7", "--out", str(tmp_path)])
    assert code == 2
    assert "needs both its inner corners (--board) and its square size (--square-mm)" in capsys.readouterr().err


def test_video_errors_are_os_errors():
    with pytest.raises(VideoError):
        track_targets("/nonexistent/clip.mp4", TrackConfig())


def test_progress_bar_only_when_asked(tmp_path, capsys):
    truth = np.array([[[40 + f, 50]] for f in range(6)], float)
    path = _clip(tmp_path, "bar.mp4", truth)
    track_targets(path, TrackConfig(), progress=True)
    assert "bar.mp4" in capsys.readouterr().err  # tqdm's line names the video
    track_targets(path, TrackConfig())  # default: not a terminal here, so silent
    assert capsys.readouterr().err == ""


def test_score_is_the_agreement_with_the_target_model(tmp_path):
    # A yellow square whose side drops from 20 to 10 px at frame 5: a quarter of the
    # area, so the score falls to about 0.25 - 0.3 there (the running area adapts after).
    frames = []
    for f in range(10):
        image = np.full((90, 120, 3), GREY, np.float64)
        side = 20 if f < 5 else 10
        x0 = 30 + 2 * f
        image[35 : 35 + side, x0 : x0 + side] = YELLOW
        frames.append(image.astype(np.uint8))
    path = tmp_path / "shrink.mp4"
    write_video(path, iter(frames), fps=30)
    tracks = track_targets(path, TrackConfig(n_targets=1, color="yellow"), progress=False)
    assert tracks.ok.all() and tracks.score.between(0, 1).all()
    assert tracks.score.iloc[0] == 1.0 and tracks.score.iloc[1:5].min() > 0.9
    assert 0.2 < tracks.score.iloc[5] < 0.35
