"""N-anchor crawlers rendered with exact truth, tracked and analysed: positions, stance
intervals and cycles against the truth (top and side views, tags and colours, any
travel direction)."""

from __future__ import annotations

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
