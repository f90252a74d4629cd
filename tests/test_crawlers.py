"""N-anchor crawlers rendered with exact truth, tracked and analysed: positions, stance
intervals and cycles against the truth (top and side views, tags and colours, any
travel direction)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from wormtrack.anchors import analyze_gait, anchor_positions
from wormtrack.errors import InputError
from wormtrack.synth.crawlers import CrawlerGait, anchor_truth, gait_schedule, render_crawler

PX_PER_M = 2500.0
FPS = 25.0


def _check(tracks: pd.DataFrame, clip, *, max_rmse_m: float):
    names = list(clip.gait.names)
    tracks = tracks.assign(x_m=tracks["x_px"] / PX_PER_M, y_m=tracks["y_px"] / PX_PER_M)
    placed = anchor_positions(tracks, names=names)
    target_of = placed.attrs["order"]
    truth = clip.positions
    for name in names:
        seen = tracks[(tracks["target"] == target_of[name]) & (tracks["ok"] == 1)].set_index("frame")
        true = truth[truth["anchor"] == name].set_index("frame").loc[seen.index]
        error = np.hypot(seen["x_px"] - true["x_px"], seen["y_px"] - true["y_px"]) / PX_PER_M
        assert np.sqrt(np.mean(error ** 2)) <= max_rmse_m, (name, float(np.sqrt(np.mean(error ** 2))))
    gait = analyze_gait(placed)
    swings = gait.intervals[gait.intervals["state"] == "swing"]
    for name in names:
        found = swings[swings["anchor"] == name]
        true = clip.intervals[clip.intervals["anchor"] == name]
        assert len(found) == len(true), name
        np.testing.assert_allclose(np.rint(found["t_start_s"] * FPS), true["first_frame"], atol=1)
        np.testing.assert_allclose(np.rint(found["t_end_s"] * FPS), true["last_frame"], atol=1)
    # n swings of the reference group: n - 1 whole cycles, each one step of the body.
    assert len(gait.cycles) == clip.gait.n_cycles - 1
    np.testing.assert_allclose(gait.cycles["length_m"], clip.gait.step_m, rtol=0.01)
    np.testing.assert_allclose(gait.cycles["period_s"], clip.gait.period_s, atol=1.01 / FPS)
    return gait


@pytest.mark.slow
def test_four_tagged_feet_seen_from_above_at_an_angle(tmp_path):
    from wormtrack.fiducials import TagTrackConfig, track_tags

    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3)
    clip = render_crawler(tmp_path / "quad.mp4", gait, style="tags", angle_deg=30.0, px_per_m=PX_PER_M, size=(480, 360))
    tracks = track_tags(clip.video, TagTrackConfig(dictionary="36h11", ids=list(clip.tag_ids.values())), progress=False)
    found = _check(tracks, clip, max_rmse_m=0.2e-3)
    assert sorted(map(sorted, found.groups)) == [["front_left", "rear_right"], ["front_right", "rear_left"]]
    lags = found.anchor_cycles.groupby("anchor")["phase"].mean()
    assert abs(lags["front_right"] - lags["front_left"]) == pytest.approx(0.5, abs=0.03)


@pytest.mark.slow
def test_peristaltic_worm_with_coloured_segments_travelling_down_the_image(tmp_path):
    from wormtrack.track import TrackConfig, track_targets

    gait = CrawlerGait(kind="peristaltic", n_anchors=4, step_m=0.008, spacing_m=0.03, n_cycles=3)
    clip = render_crawler(tmp_path / "worm.mp4", gait, angle_deg=-100.0, px_per_m=PX_PER_M, size=(480, 360))
    tracks = track_targets(clip.video, TrackConfig(n_targets=4, color="red"), progress=False)
    found = _check(tracks, clip, max_rmse_m=0.2e-3)
    # The wave runs from the front segment back: each segment a quarter cycle after the one ahead.
    lags = found.anchor_cycles.groupby("anchor")["phase"].mean()
    np.testing.assert_allclose(np.diff([lags[f"segment_{i}"] for i in (3, 2, 1, 0)]) % 1.0, 0.25, atol=0.03)


def test_truth_of_the_gaits():
    worm = gait_schedule(CrawlerGait(kind="worm", n_cycles=2))
    assert worm["back"][0][0] - worm["front"][0][0] == pytest.approx(1.0)
    quad = gait_schedule(CrawlerGait(kind="quadruped"))
    assert quad["front_left"] == quad["rear_right"]
    positions, intervals = anchor_truth(CrawlerGait(kind="worm", n_cycles=2, step_m=0.01), FPS)
    back = positions[positions["anchor"] == "back"]["along_m"].to_numpy()
    assert back[-1] - back[0] == pytest.approx(0.02)
    assert len(intervals) == 4
    with pytest.raises(InputError, match="swing_s"):
        CrawlerGait(swing_s=3.0)


def test_render_options_change_what_they_say(tmp_path):
    import cv2

    gait = CrawlerGait(kind="worm", n_cycles=1, period_s=0.6, swing_s=0.2, start_s=0.1)
    plain = render_crawler(tmp_path / "plain.mp4", gait, px_per_m=PX_PER_M, size=(320, 240), noise_dn=0.0)
    varied = render_crawler(tmp_path / "varied.mp4", gait, px_per_m=PX_PER_M, size=(320, 240), noise_dn=0.0,
                            anchor_bgr=(60.0, 170.0, 40.0), blur_px=2.0, light_gain=(1.0, 0.5))

    def frames(clip):
        capture = cv2.VideoCapture(str(clip.video))
        out = []
        while True:
            ok, frame = capture.read()
            if not ok:
                return np.array(out, np.float64)
            out.append(frame)

    a, b = frames(plain), frames(varied)
    # The light dims linearly to half: the floor's mean level follows.
    ratio = b.mean(axis=(1, 2, 3)) / a.mean(axis=(1, 2, 3))
    assert ratio[0] == pytest.approx(1.0, abs=0.03) and ratio[-1] == pytest.approx(0.5, abs=0.03)
    # The anchor's centre has the colour asked for (at full light in the first frame).
    x, y = plain.positions.loc[(plain.positions["frame"] == 0) & (plain.positions["anchor"] == "back"), ["x_px", "y_px"]].iloc[0]
    np.testing.assert_allclose(b[0, int(round(y)), int(round(x))], (60, 170, 40), atol=12)
    # Blur softens the anchor's edge: a smaller largest step across it.
    assert np.abs(np.diff(b[0, int(round(y))], axis=0)).max() < 0.6 * np.abs(np.diff(a[0, int(round(y))], axis=0)).max()


def test_square_pads_a_checkerboard_and_a_coarser_codec(tmp_path):
    import cv2

    gait = CrawlerGait(kind="worm", n_cycles=1, period_s=0.6, swing_s=0.2, start_s=0.1)
    common = dict(px_per_m=PX_PER_M, size=(320, 240), noise_dn=0.0, angle_deg=30.0)
    square = render_crawler(tmp_path / "square.mp4", gait, anchor_shape="square", floor="checker", **common)
    coarse = render_crawler(tmp_path / "coarse.mp4", gait, anchor_shape="square", floor="checker", crf=28, **common)
    ok, frame = cv2.VideoCapture(str(square.video)).read()
    assert ok
    frame = frame.astype(float)
    # A checkerboard's black and white squares, not a grey floor.
    assert np.percentile(frame.mean(axis=2), 5) < 60 and np.percentile(frame.mean(axis=2), 95) > 190
    # A pad's corner, beyond a disc's radius from its centre and turned with the travel
    # direction, has the anchor's colour.
    x, y = square.positions.loc[(square.positions["frame"] == 0) & (square.positions["anchor"] == "back"),
                                ["x_px", "y_px"]].iloc[0]
    a = math.radians(30.0)
    direction, left = np.array([math.cos(a), -math.sin(a)]), np.array([-math.sin(a), -math.cos(a)])
    corner = np.array([x, y]) + 0.4 * 16e-3 * PX_PER_M * (direction + left)
    np.testing.assert_allclose(frame[int(round(corner[1])), int(round(corner[0]))], (40, 40, 200), atol=20)
    assert coarse.video.stat().st_size < 0.8 * square.video.stat().st_size


def _seeded_analysis(clip):
    """``analyze --anchors seeds:`` on ``clip``, seeded on the true centres in frame 0;
    returns the analysis and each anchor's tracks joined with its truth."""
    from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors
    from wormtrack.calibrate import ScaleSources

    names = list(clip.gait.names)
    first = clip.positions[clip.positions["frame"] == 0].set_index("anchor").loc[names]
    seeds = ";".join(f"{x:.1f},{y:.1f}" for x, y in zip(first["x_px"], first["y_px"]))
    analysis = analyze_anchors(clip.video, AnchorConfig(anchors=f"seeds:{seeds}", names=tuple(names),
                                                        scale=ScaleSources(px_per_m=PX_PER_M), use_sidecar=False,
                                                        progress=False))
    order = analysis.positions.attrs["order"]
    joined = {}
    for name in names:
        tracks = analysis.tracks[analysis.tracks["target"] == order[name]].set_index("frame")
        truth = clip.positions[clip.positions["anchor"] == name].set_index("frame").loc[tracks.index]
        joined[name] = (tracks, truth)
    return analysis, joined


def _rmse_m(tracks, truth) -> float:
    error = np.hypot(tracks["x_px"] - truth["x_px"], tracks["y_px"] - truth["y_px"]) / PX_PER_M
    return float(np.sqrt(np.mean(error**2)))


def _assert_seeded_within_0_2_mm_and_a_frame(clip, gait) -> None:
    """Seeded feet: every one seen, within 0.2 mm, its swings within a frame, every whole cycle regular."""
    analysis, joined = _seeded_analysis(clip)
    swings = analysis.gait.intervals[analysis.gait.intervals["state"] == "swing"]
    for name, (tracks, truth) in joined.items():
        assert tracks["ok"].all(), name
        assert _rmse_m(tracks, truth) <= 0.2e-3, (name, _rmse_m(tracks, truth))
        found, true = swings[swings["anchor"] == name], clip.intervals[clip.intervals["anchor"] == name]
        assert len(found) == len(true), name
        np.testing.assert_allclose(np.rint(found["t_start_s"].to_numpy() * FPS), true["first_frame"], atol=1)
        np.testing.assert_allclose(np.rint(found["t_end_s"].to_numpy() * FPS), true["last_frame"], atol=1)
    assert len(analysis.gait.cycles) == gait.n_cycles - 1 and analysis.gait.cycles["regular"].all()


@pytest.mark.slow
@pytest.mark.parametrize("view", ["top", "side"])
def test_seeded_anchors_are_placed_within_0_2_mm_and_their_swings_within_a_frame(tmp_path, view):
    # The template's match was off by 0.3-1.3 px per foot (0.56 mm RMSE on the top view,
    # 0.62 mm on the side view): where the seed's segmentation put the centre, pulled by
    # the floor's texture and the body joined to the foot. The centroid of the anchor's
    # own coloured region in every frame is not.
    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3) if view == "top" else CrawlerGait(kind="worm", step_m=0.012, n_cycles=3)
    options = {"angle_deg": 20.0} if view == "top" else {"view": "side"}
    # Seeds as in benchmarks/anchors_robustness.py (seed 3 gave the same: 0.10 mm, a frame;
    # there a re-encoded frame stepped a resting foot by 0.18 px, which placed a swing's
    # start 8 frames early before the placement band was widened to 0.005).
    seed = 0 if view == "top" else 8
    clip = render_crawler(tmp_path / f"{view}.mp4", gait, px_per_m=PX_PER_M, size=(480, 360), fps=FPS, seed=seed, **options)
    _assert_seeded_within_0_2_mm_and_a_frame(clip, gait)


@pytest.mark.slow
def test_seeded_feet_under_blur_and_a_slow_gait_within_0_2_mm_and_a_frame(tmp_path):
    # A 1.5 px blur widens each foot's rim to 4-6 px, mixed with the pale body on one side:
    # a centroid over the full colour's share left that side out (0.27 mm, the feet pulled
    # 0.5-0.7 px off their bodies), over the colour's share off grey it weighs (0.08 mm).
    # A 4 s gait's swings start and end so gently that a band from rest crossed them 2
    # frames late; the onset's fit places them within one.
    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3, period_s=4.0, swing_s=1.6)
    clip = render_crawler(tmp_path / "blur.mp4", gait, angle_deg=20.0, px_per_m=PX_PER_M, size=(480, 360), fps=FPS,
                          seed=2, blur_px=1.5)
    _assert_seeded_within_0_2_mm_and_a_frame(clip, gait)


@pytest.mark.slow
def test_seeded_feet_of_a_fast_gait_are_followed_through_every_swing(tmp_path):
    # A 1 s gait: a foot at rest for half a second starts by 4 px in its first frame of
    # motion and reaches 10 px/frame; the seeded tracker once lost both of the feet that
    # rested longest at their first swing (and, blending its template, drifted 2-3 px).
    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3, period_s=1.0, swing_s=0.3)
    clip = render_crawler(tmp_path / "fast.mp4", gait, angle_deg=20.0, px_per_m=PX_PER_M, size=(480, 360), seed=7)
    analysis, joined = _seeded_analysis(clip)
    for name, (tracks, truth) in joined.items():
        assert tracks["ok"].all(), name
        assert _rmse_m(tracks, truth) <= 0.2e-3, (name, _rmse_m(tracks, truth))
    cycles = analysis.gait.cycles
    assert len(cycles) == gait.n_cycles - 1 and cycles["regular"].all()
    np.testing.assert_allclose(cycles["length_m"], gait.step_m, rtol=0.02)
    np.testing.assert_allclose(cycles["period_s"], gait.period_s, atol=1.01 / FPS)


@pytest.mark.slow
def test_seeds_beside_or_off_a_foot_are_reported_not_followed_onto_the_floor(tmp_path):
    from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors
    from wormtrack.calibrate import ScaleSources

    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3, period_s=1.2, swing_s=0.4)
    clip = render_crawler(tmp_path / "board.mp4", gait, angle_deg=20.0, px_per_m=PX_PER_M, size=(480, 360), fps=FPS,
                          seed=3, floor="checker")
    names = list(gait.names)
    first = clip.positions[clip.positions["frame"] == 0].set_index("anchor").loc[names, ["x_px", "y_px"]].to_numpy()
    outward = np.array([-math.sin(math.radians(20.0)), -math.cos(math.radians(20.0))])  # the left of travel
    radius_px = 8e-3 * PX_PER_M

    def analyze(offsets):
        seeds = first + np.array(offsets)[:, None] * radius_px * outward
        spec = "seeds:" + ";".join(f"{x:.1f},{y:.1f}" for x, y in seeds)
        return analyze_anchors(clip.video, AnchorConfig(anchors=spec, names=tuple(names), use_sidecar=False,
                                                        scale=ScaleSources(px_per_m=PX_PER_M), progress=False))

    # Front left seeded just beside its foot, on the squares: followed with its foot while
    # the template holds the foot's colour, then lost (the squares alone matched it at 0.98
    # and were reported as the foot, 60-155 px from it), and refused as hardly seen.
    with pytest.warns(UserWarning, match="lost the seed's colour"), pytest.raises(InputError, match="seen in under"):
        analyze([0.0, 0.0, 1.1, 0.0])
    # Seeded on a square of the board two radii off the foot: the square is followed
    # faithfully and never moves, which is reported; no cycle counts. (The still track sits
    # behind the others on average, so it is named as a rear foot.)
    with pytest.warns(UserWarning, match=r"anchor\(s\) \w+ never moved while the others swung"):
        analysis = analyze([0.0, 0.0, 2.0, 0.0])
    assert not analysis.gait.cycles["regular"].any()
    assert any("never moved" in note for note in analysis.summary["warnings"])
