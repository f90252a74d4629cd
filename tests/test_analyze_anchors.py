"""``analyze --anchors``: any alternating-anchor crawler from a video, against renders with
exact truth and the GeckoBot's real tagged feet."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from wormtrack.analyze_anchors import AnchorConfig, cycle_strides, parse_anchor_spec, two_anchor_trajectory
from wormtrack.anchors import analyze_gait
from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.schema import ANCHOR_INTERVAL_COLUMNS, STRIDE_COLUMNS, TRAJECTORY_COLUMNS
from wormtrack.synth.crawlers import CrawlerGait, anchor_truth, render_crawler

GECKO = "geckobot/geckobot_frontiers2019_v40_std_incl00.mp4"


def test_anchor_specs():
    assert parse_anchor_spec("casings").kind == "casings"
    tags = parse_anchor_spec("tags:36h11:0,2,3,5")
    assert (tags.kind, tags.dictionary, tags.ids, tags.count) == ("tags", "DICT_APRILTAG_36h11", (0, 2, 3, 5), 4)
    seeds = parse_anchor_spec("seeds:10,20;30.5,40")
    assert seeds.seeds == ((10.0, 20.0), (30.5, 40.0)) and seeds.count == 2
    assert parse_anchor_spec("color:4:red").color == "red" and parse_anchor_spec("color:3").color == "auto"
    for bad in ("feet", "tags:36h11:1", "tags:36h11:1,1", "color:1", "color:x", "seeds:1,2"):
        with pytest.raises(InputError):
            parse_anchor_spec(bad)
    with pytest.raises(InputError, match="names"):
        AnchorConfig("color:3", names=("a", "b"))
    with pytest.raises(InputError, match="analyze_video"):
        AnchorConfig("casings")


def test_cycles_as_strides_and_two_anchors_as_a_trajectory():
    positions, _ = anchor_truth(CrawlerGait(kind="worm", n_cycles=4, step_m=0.01), 25.0)
    gait = analyze_gait(positions)
    strides = cycle_strides(gait)
    assert list(strides.columns) == list(STRIDE_COLUMNS)
    assert len(strides) == 3 and (strides["direction"] == 1).all()
    np.testing.assert_allclose(strides["length_m"], 0.01, atol=1e-6)
    assert (strides["back_slip_m"].abs() < 1e-9).all()  # the truth's anchors hold
    positions.attrs["order"] = {"back": 0, "front": 1}
    trajectory = two_anchor_trajectory(positions)
    assert list(trajectory.columns) == list(TRAJECTORY_COLUMNS)
    assert trajectory["back_x_m"].iloc[0] == 0.0 and trajectory["front_x_m"].iloc[-1] == pytest.approx(0.04)


def test_casing_only_flags_are_refused_with_casings(tmp_path):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    assert main(["analyze", str(video), "--axis", "30", "--out", str(tmp_path / "o")]) == 2
    assert main(["analyze", str(video), "--anchors", "feet", "--out", str(tmp_path / "o")]) == 2


@pytest.mark.slow
def test_coloured_segments_through_the_command(tmp_path, capsys):
    gait = CrawlerGait(kind="peristaltic", n_anchors=3, step_m=0.008, spacing_m=0.035, n_cycles=3)
    clip = render_crawler(tmp_path / "worm.mp4", gait, angle_deg=150.0, px_per_m=2500.0, size=(480, 360))
    out = tmp_path / "out"
    names = "segment_0,segment_1,segment_2"  # rows from the rear: the render names them from the rear too
    assert main(["analyze", str(clip.video), "--anchors", "color:3:red", "--anchor-names", names,
                 "--px-per-m", "2500", "--out", str(out), "--no-progress"]) == 0
    assert "3 anchors" in capsys.readouterr().out
    intervals = pd.read_csv(out / "anchors.csv")
    assert list(intervals.columns) == list(ANCHOR_INTERVAL_COLUMNS)
    swings = intervals[intervals["state"] == "swing"]
    for name in names.split(","):
        found = swings[swings["anchor"] == name]
        true = clip.intervals[clip.intervals["anchor"] == name]
        np.testing.assert_allclose(np.rint(found["t_start_s"] * 25.0), true["first_frame"], atol=1)
        np.testing.assert_allclose(np.rint(found["t_end_s"] * 25.0), true["last_frame"], atol=1)
    strides = pd.read_csv(out / "strides.csv")
    np.testing.assert_allclose(strides["length_m"], 0.008, rtol=0.01)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["travel"]["angle_deg"] == pytest.approx(150.0, abs=0.5)
    assert (out / "gait.png").stat().st_size > 0 and (out / "anchors.png").stat().st_size > 0
    # The lumped model has two blocks: three anchors are refused by the fit, in one line.
    assert main(["fit", str(out), "--inputs", str(out / "summary.json"), "--out", str(tmp_path / "fit")]) == 2
    assert "two blocks" in capsys.readouterr().err


@pytest.mark.slow
def test_geckobot_tagged_feet(realdata, tmp_path):
    out = tmp_path / "gecko"
    assert main(["analyze", str(realdata / GECKO), "--anchors", "tags:36h11:0,2,3,5", "--px-per-m", "640",
                 "--anchor-names", "rear_left,rear_right,front_left,front_right", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    # Tags 3 and 5 are the rear feet, 0 and 2 the front ones; left is up on screen when travelling right.
    assert summary["anchors"]["order"] == {"rear_left": 3, "rear_right": 5, "front_left": 0, "front_right": 2}
    assert sorted(map(sorted, summary["anchors"]["groups"])) == [["front_left", "rear_right"], ["front_right", "rear_left"]]
    cycles = pd.read_csv(out / "cycles.csv")
    assert len(cycles) == 2 and cycles["regular"].all()
    # Against the tags' own travel over the same span, straight from the tracker's pixels.
    tracks = pd.read_csv(out / "tracks.csv")
    t0, t1 = cycles["t_start_s"].iloc[0], cycles["t_end_s"].iloc[-1]
    travel = []
    for _, tag in tracks[tracks["ok"] == 1].groupby("target"):
        travel.append(np.interp(t1, tag["t_s"], tag["x_px"]) - np.interp(t0, tag["t_s"], tag["x_px"]))
    per_frame_speed = float(np.mean(travel)) / 640.0 / (t1 - t0)
    assert summary["gait"]["speed_m_s"] == pytest.approx(per_frame_speed, rel=0.05)


@pytest.mark.slow
def test_report_rows_of_another_crawler(tmp_path):
    gait = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3)
    for i, angle in enumerate((20.0, -60.0)):
        render_crawler(tmp_path / f"q{i}.mp4", gait, angle_deg=angle, px_per_m=2500.0, size=(480, 360), seed=i)
    names = '"rear_left,rear_right,front_left,front_right"'
    (tmp_path / "manifest.csv").write_text(
        "video,surface,direction,anchors,anchor_names,px_per_m\n"
        + "".join(f"q{i}.mp4,carpet,forward,color:4:red,{names},2500\n" for i in range(2)))
    assert main(["report", str(tmp_path / "manifest.csv"), "--out", str(tmp_path / "report"), "--jobs", "1"]) == 0
    table = pd.read_csv(tmp_path / "report" / "table.csv")
    row = table.iloc[0]
    assert (row["surface"], row["videos"], row["strides"]) == ("carpet", 2, 4)  # two whole cycles per video
    assert row["length_m_mean"] == pytest.approx(0.02, rel=0.01)
    assert row["speed_m_s_mean"] == pytest.approx(0.02 / gait.period_s, rel=0.01)
    (tmp_path / "bad.csv").write_text("video,surface,anchors\nq0.mp4,carpet,feet\n")
    # A row whose anchors cannot be read fails alone, with the reason (no video left: exit 1).
    assert main(["report", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "bad")]) == 1
