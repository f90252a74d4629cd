"""Tests of wormtrack.follow (seeded tracking): renders with known trajectories through
clutter, a crossing, an occlusion, noise and lighting drift; the Tracker clips' hand
marks; bad input."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.follow import FollowConfig, estimate_mark_noise, follow_seeds, parse_seeds, read_tracker_marks, segment_around
from wormtrack.track import TrackConfig, track_targets
from wormtrack.video import write_video

H, W = 120, 176
SS = 4  # supersampling per axis: exact enough coverage for sub-pixel truth


def _background(rng: np.random.Generator) -> np.ndarray:
    """Clutter: smooth texture plus random dark and bright blobs and bars."""
    import cv2

    image = cv2.GaussianBlur(rng.normal(120, 30, (H, W, 3)).astype(np.float32), (0, 0), 1.5)
    for _ in range(25):
        x, y = int(rng.integers(0, W)), int(rng.integers(0, H))
        colour = tuple(float(c) for c in rng.uniform(30, 230, 3))
        if rng.random() < 0.5:
            cv2.circle(image, (x, y), int(rng.integers(3, 9)), colour, -1, lineType=cv2.LINE_AA)
        else:
            cv2.rectangle(image, (x, y), (x + int(rng.integers(4, 20)), y + int(rng.integers(2, 6))), colour, -1)
    return image


def _object_layer(cx: float, cy: float, radius: float, phase: float):
    """Coverage (H, W) and colour (H, W, 3) of a textured disc centred at (cx, cy)."""
    x0, x1 = max(0, int(cx - radius) - 2), min(W, int(cx + radius) + 3)
    y0, y1 = max(0, int(cy - radius) - 2), min(H, int(cy + radius) + 3)
    coverage = np.zeros((H, W), np.float32)
    colour = np.zeros((H, W, 3), np.float32)
    if x1 <= x0 or y1 <= y0:
        return coverage, colour
    offsets = (np.arange(SS) + 0.5) / SS - 0.5
    xs = np.arange(x0, x1)[None, :, None, None] + offsets[None, None, None, :]
    ys = np.arange(y0, y1)[:, None, None, None] + offsets[None, None, :, None]
    u, v = xs - cx, ys - cy
    inside = (u**2 + v**2) <= radius**2
    # A texture fixed to the object (it moves with it): a two-tone pattern and a ring.
    shade = 0.5 + 0.5 * np.sin(0.8 * u + phase) * np.cos(0.7 * v)
    cov = inside.mean(axis=(2, 3))
    safe = np.where(cov > 0, cov, 1.0)
    tone = (inside * shade).mean(axis=(2, 3)) / safe
    coverage[y0:y1, x0:x1] = cov
    # Its texture (40 levels per channel) is weaker than its contrast with the
    # surroundings (about 70 levels): what a click on "the object" means.
    for k, (dark, bright) in enumerate(((60, 100), (125, 165), (195, 155))):
        colour[y0:y1, x0:x1, k] = dark + (bright - dark) * tone
    return coverage, colour


def render(tracks, *, n_frames: int, seed: int = 3, noise: float = 0.0, drift: float = 0.0, occluder=None, radius: float = 6.0):
    """Frames of textured discs moving along ``tracks`` (callables f -> (x, y)) over
    clutter; ``occluder`` = (x0, y0, x1, y1, first, last) is a textured slab drawn in
    front during those frames; ``drift`` is the lighting gain change over the clip."""
    rng = np.random.default_rng(seed)
    background = _background(rng)
    slab = _background(np.random.default_rng(seed + 100))
    frames, truth = [], []
    for f in range(n_frames):
        image = background.copy()
        points = []
        for k, track in enumerate(tracks):
            x, y = track(f)
            coverage, colour = _object_layer(x, y, radius, phase=0.9 * k)
            image = coverage[..., None] * colour + (1 - coverage[..., None]) * image
            points.append((x, y))
        if occluder is not None:
            x0, y0, x1, y1, first, last = occluder
            if first <= f <= last:
                image[y0:y1, x0:x1] = slab[y0:y1, x0:x1]
        image = image * (1.0 + drift * f / max(1, n_frames - 1))
        if noise:
            image = image + rng.normal(0, noise, image.shape)
        frames.append(np.clip(np.round(image), 0, 255).astype(np.uint8))
        truth.append(points)
    return frames, np.array(truth)


def _follow(frames, seeds, **kwargs):
    return follow_seeds(list(enumerate(frames)), seeds, **kwargs).table


def _errors(table: pd.DataFrame, truth: np.ndarray, target: int = 0):
    rows = table[table.target == target].sort_values("frame")
    ok = rows.ok.to_numpy() == 1
    error = np.hypot(rows.x_px.to_numpy() - truth[:, target, 0], rows.y_px.to_numpy() - truth[:, target, 1])
    return ok, error


def _steady(f):
    return 30.0 + 2.37 * f, 50.0 + 0.61 * f + 4.0 * np.sin(f / 9.0)


def test_clean_render_is_followed_to_sub_pixel_accuracy():
    frames, truth = render([_steady], n_frames=40)
    table = _follow(frames, [tuple(truth[0, 0])])
    ok, error = _errors(table, truth)
    assert ok.all()
    rmse = float(np.sqrt(np.mean(error**2)))
    assert rmse < 0.4, rmse
    assert table.score.between(0, 1).all() and table.score.iloc[1:].min() > 0.6


def test_an_object_seeded_at_the_frame_edge_is_followed():
    # Seeded 5 px from the left edge (its 8 px half-template would not fit) and moving in.
    frames, truth = render([lambda f: (5.0 + 2.0 * f, 60.0)], n_frames=25)
    table = _follow(frames, [tuple(truth[0, 0])])
    ok, error = _errors(table, truth)
    assert ok[5:].all()
    assert float(np.sqrt(np.mean(error[ok] ** 2))) < 0.6


def test_the_object_is_found_around_a_click_off_its_centre():
    frames, truth = render([_steady], n_frames=2)
    extent = segment_around(frames[0], (truth[0, 0, 0] + 2.0, truth[0, 0, 1] - 1.5))
    assert extent.compact
    assert np.hypot(extent.x_px - truth[0, 0, 0], extent.y_px - truth[0, 0, 1]) < 0.6
    # The template covers the disc (radius 6) and a little of its surroundings.
    assert 7 <= extent.half_w <= 16


def test_noise_and_lighting_drift():
    frames, truth = render([_steady], n_frames=40, noise=4.0, drift=-0.35)
    ok, error = _errors(_follow(frames, [tuple(truth[0, 0])]), truth)
    assert ok.mean() >= 0.95
    assert float(np.sqrt(np.mean(error[ok] ** 2))) < 0.6


def test_occlusion_is_flagged_and_the_object_reacquired():
    def track(f):
        return 20.0 + 3.1 * f, 60.0 + 0.4 * f

    # The slab hides the disc fully in frames 14-18 (x 63-77 +- 6 px).
    frames, truth = render([track], n_frames=36, occluder=(52, 40, 92, 85, 14, 18))
    table = _follow(frames, [tuple(truth[0, 0])])
    ok, error = _errors(table, truth)
    hidden = np.arange(14, 19)
    assert not ok[hidden].any(), table.iloc[hidden]
    assert table.x_px.iloc[hidden].isna().all()
    # Never a wild position: every reported one is on the object.
    assert error[ok].max() < 1.0
    assert ok[22:].all(), "not re-acquired after the occlusion"
    assert ok[:14].all()


def test_identity_is_kept_through_a_crossing():
    def left(f):
        return 25.0 + 3.0 * f, 40.0 + 1.2 * f

    def right(f):
        return 150.0 - 3.0 * f, 44.0 + 0.9 * f

    frames, truth = render([left, right], n_frames=42)
    table = _follow(frames, [tuple(truth[0, 0]), tuple(truth[0, 1])])
    for target in (0, 1):
        ok, error = _errors(table, truth, target)
        # Wherever a position is given it is this target's, not the other's (pulled
        # by at most a pixel or two while they overlap in part).
        assert error[ok].max() < 2.0, (target, error[ok].max())
        assert ok[:15].all() and ok[-12:].all(), (target, ok.astype(int))
        assert ok.mean() > 0.75


def test_frames_before_the_seed_frame_are_tracked_backward():
    frames, truth = render([_steady], n_frames=30)
    table = _follow(frames, [tuple(truth[12, 0])], seed_frame=12)
    ok, error = _errors(table, truth)
    assert list(table.frame) == list(range(30))
    assert ok.all()
    assert float(np.sqrt(np.mean(error**2))) < 0.4


def test_a_seed_frame_too_far_in_is_refused(monkeypatch):
    import wormtrack.follow

    frames, truth = render([_steady], n_frames=6)
    monkeypatch.setattr(wormtrack.follow, "_MAX_HELD_BYTES", 2 * frames[0].size)
    with pytest.raises(InputError, match="too far"):
        _follow(frames, [tuple(truth[5, 0])], seed_frame=5)


def test_a_jump_is_refused_not_reported():
    # The disc teleports 40 px between frames 15 and 16, then moves on steadily.
    def track(f):
        return 20.0 + 2.0 * f + (40.0 if f >= 16 else 0.0), 60.0

    frames, truth = render([track], n_frames=24)
    table = _follow(frames, [tuple(truth[0, 0])])
    ok, error = _errors(table, truth)
    assert ok[:16].all()
    assert error[ok].max() < 1.0  # whatever it reports after the jump is on the object


def test_a_bounce_is_reacquired_and_no_look_alike_taken():
    # Falls under gravity (0.5 px/frame²) and bounces elastically off y = 95.
    def track(f):
        fall = math.sqrt(2 * 75.0 / 0.5)
        t = float(f) if f < fall else (f - fall) % (2 * fall)
        y = 20.0 + 0.25 * t * t if f < fall else 95.0 - (0.5 * fall * t - 0.25 * t * t)
        return 30.0 + 1.5 * f, y

    frames, truth = render([track], n_frames=40)
    ok, error = _errors(_follow(frames, [tuple(truth[0, 0])]), truth)
    assert error[ok].max() < 1.0
    assert ok.sum() >= 36  # at most a few frames around the bounce given up
    assert ok[22:].all()


def test_an_edge_is_not_followed_along_itself(rng):
    # A long horizontal band: a click on its edge gives a template that matches all
    # along the edge, so the position along it is unknown and must not be reported.
    frames = []
    for _ in range(8):
        image = np.full((H, W, 3), 90.0) + rng.normal(0, 2.0, (H, W, 3))
        image[60:, :] += 80.0
        frames.append(np.clip(image, 0, 255).astype(np.uint8))
    table = _follow(frames, [(88.0, 60.0)])
    assert not table.ok.iloc[1:].any(), table


def test_track_targets_with_seeds_writes_scores(tmp_path):
    frames, truth = render([_steady], n_frames=20)
    path = tmp_path / "clip.mp4"
    write_video(path, iter(frames), fps=30)
    tracks = track_targets(path, TrackConfig(seeds=[tuple(truth[0, 0])]), progress=False)
    assert list(tracks.columns) == ["frame", "t_s", "target", "x_px", "y_px", "area_px", "ok", "score"]
    assert tracks.ok.all()
    error = np.hypot(tracks.x_px - truth[:, 0, 0], tracks.y_px - truth[:, 0, 1])
    assert float(np.sqrt(np.mean(error**2))) < 0.5  # H.264 at its default quality
    np.testing.assert_allclose(tracks.t_s, np.arange(20) / 30, atol=1e-6)


# ---------------------------------------------------------------------------------
# Real clips: seeded from the first hand mark, as a Tracker user would


CLIPS = ["uniform-motion-ball-slow", "uniform-motion-ball-fast", "two-carts"]


@pytest.mark.parametrize("name", CLIPS)
def test_real_clip_seeded_from_first_hand_mark(realdata, name):
    folder = realdata / "tracker-osp"
    marks = read_tracker_marks(folder / f"{name}_groundtruth.csv")
    names = sorted(marks.track.unique())
    seeds = [tuple(marks[marks.track == n].sort_values("frame").iloc[0][["x_px", "y_px"]]) for n in names]
    tracks = track_targets(folder / f"{name}.mp4", TrackConfig(seeds=seeds), progress=False)
    for target, track in enumerate(names):
        own = marks[marks.track == track]
        merged = own.merge(tracks[tracks.target == target], on="frame", suffixes=("_mark", ""))
        assert merged.ok.all(), merged
        rmse = float(np.sqrt(np.mean((merged.x_px - merged.x_px_mark) ** 2 + (merged.y_px - merged.y_px_mark) ** 2)))
        goal = max(1.5, 2 * estimate_mark_noise(own))
        assert rmse <= goal, (track, rmse, goal)


def test_bouncing_cart_follows_constant_acceleration_between_bounces(realdata):
    # No hand marks, but physics: on the incline the cart's acceleration is constant
    # between bounces (g sin(theta) -+ friction), the same on every run of one
    # direction, larger going up (friction adds to gravity) than coming down.
    video = realdata / "tracker-osp" / "bouncing_cart.mov"
    tracks = track_targets(video, TrackConfig(seeds="432,245", end_s=4.7), progress=False)  # 4 runs
    assert tracks.ok.mean() >= 0.9
    x = tracks.x_px.to_numpy()
    lost = np.flatnonzero(tracks.ok.to_numpy() == 0)
    bounds = [-1, *lost, len(x)]
    # Two frames off each end: the spring is pressed for a few frames around a bounce.
    runs = [(a + 3, b - 3) for a, b in zip(bounds[:-1], bounds[1:]) if b - a > 14]
    assert len(runs) >= 3
    up, down = [], []
    for a, b in runs:
        # Up the incline to a stop, then down again: two parabolas, split at the stop.
        apex = a + int(np.argmax(x[a : b + 1])) if x[a + 1] > x[a] else a + int(np.argmin(x[a : b + 1]))
        for lo, hi in ((a, apex), (apex, b)):
            if hi - lo < 8:
                continue
            frames = np.arange(lo, hi + 1)
            coeffs = np.polyfit(frames, x[lo : hi + 1], 2)
            residual = x[lo : hi + 1] - np.polyval(coeffs, frames)
            assert np.sqrt(np.mean(residual**2)) < 0.5, (lo, hi)
            (up if x[hi] > x[lo] else down).append(-2 * coeffs[0])
    up, down = np.array(up), np.array(down)
    assert up.std() < 0.03 * up.mean() and down.std() < 0.03 * down.mean()
    assert 1.0 < up.mean() / down.mean() < 1.1


def test_estimate_mark_noise_recovers_known_scatter(rng):
    frames = np.arange(60)
    marks = pd.DataFrame(
        {
            "frame": frames,
            "x_px": 10 + 3.0 * frames - 0.01 * frames**2 + rng.normal(0, 0.8, 60),
            "y_px": 50 + 0.2 * frames + rng.normal(0, 0.6, 60),
        }
    )
    assert estimate_mark_noise(marks) == pytest.approx(1.0, rel=0.2)


# ---------------------------------------------------------------------------------
# Bad input


def test_seeds_parse_and_set_the_number_of_targets():
    assert parse_seeds("10,20; 30.5,40") == ((10.0, 20.0), (30.5, 40.0))
    assert TrackConfig(seeds="1,2;3,4").n_targets == 2
    assert TrackConfig().n_targets == 1
    with pytest.raises(InputError, match="n_targets"):
        TrackConfig(seeds="1,2", n_targets=2)
    for bad in ("1", "a,b", "1,2,3", ";", "nan,1"):
        with pytest.raises(InputError, match="seeds"):
            parse_seeds(bad)
    with pytest.raises(InputError, match="min_score"):
        FollowConfig(min_score=1.5)


def test_cli_seed_errors_are_one_line(tmp_path, capsys):
    frames, _ = render([_steady], n_frames=3)
    path = tmp_path / "clip.mp4"
    write_video(path, iter(frames), fps=30)
    for argv, message in (
        (["--seed", "5000,10"], "outside"),
        (["--seed", "10,10", "--targets", "3"], "n_targets"),
        (["--seed", "60,50", "--seed-frame", "9"], "seed frame 9"),
        (["--seed", "x"], "bad seeds"),
        (["--seed", "60,50", "--targets", "tag:36h11"], "not tags"),
    ):
        code = main(["track", str(path), "--out", str(tmp_path / "out"), *argv])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("wormtrack: error:") and message in err, err
        assert err.count("\n") == 1


def test_cli_seeded_track(tmp_path, capsys):
    frames, truth = render([_steady], n_frames=12)
    path = tmp_path / "clip.mp4"
    write_video(path, iter(frames), fps=30)
    x, y = truth[0, 0]
    code = main(["track", str(path), "--seed", f"{x:.3f},{y:.3f}", "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    tracks = pd.read_csv(tmp_path / "out" / "tracks.csv")
    assert "score" in tracks.columns and tracks.ok.all()
    # A --color given beside the seeds is said to be unused, and changes nothing.
    code = main(["track", str(path), "--seed", f"{x:.3f},{y:.3f}", "--color", "auto", "--out", str(tmp_path / "colour"),
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0 and "--color is not used with --seed" in err, err
    with_colour = pd.read_csv(tmp_path / "colour" / "tracks.csv")
    pd.testing.assert_frame_equal(with_colour, tracks)
