"""The 2018 GeckoBot clip: four suction-cup feet of one red-brown body, no tags, seeded by
a point each and scaled by the checkerboard under them, against the per-cycle foot travel
and step time its source states (SOURCE.md: 12.0 / 11.85 / 11.72 / 10.92 cm, mean
11.6 cm per gait cycle; about 5.4 s per step, two steps a cycle)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from wormtrack.cli import main

CLIP = "geckobot/geckobot_vdi2018_lauf2_incl00.mp4"
# The feet's centres in frame 40 (after the pink cast of the first second), rear to front.
SEEDS = "seeds:266,255;133,303;128,408;270,463"
SOURCE_TRAVEL_M = 0.116
SOURCE_PERIOD_S = 2 * 5.4


@pytest.mark.slow
def test_seeded_feet_travel_as_the_source_states(realdata, tmp_path):
    clip = realdata / CLIP
    if not clip.exists():
        pytest.skip(f"{CLIP} is not in the real recordings")
    out = tmp_path / "gecko2018"
    # Up to 43 s: at about 44 s a hand puts the robot back at the start.
    code = main(["analyze", str(clip), "--anchors", SEEDS, "--seed-frame", "40", "--board", "4x7", "--square-mm", "80",
                 "--end", "43", "--anchor-names", "rear_left,rear_right,front_left,front_right", "--out", str(out),
                 "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    # Every foot followed (the BGR template lost two of them to the checkerboard: 38 % and 22 % seen).
    assert min(summary["anchors"]["fraction_seen"].values()) >= 0.95, summary["anchors"]["fraction_seen"]
    assert summary["calibration"]["method"] == "board"
    cycles = pd.read_csv(out / "cycles.csv")
    regular = cycles[cycles["regular"]]
    assert len(regular) >= 2, cycles
    feet = pd.read_csv(out / "anchor_cycles.csv")
    travel = feet[feet["cycle"].isin(regular["cycle"])]["travel_m"]
    assert travel.mean() == pytest.approx(SOURCE_TRAVEL_M, rel=0.10), travel.mean()
    assert regular["length_m"].mean() == pytest.approx(SOURCE_TRAVEL_M, rel=0.10)
    assert regular["period_s"].mean() == pytest.approx(SOURCE_PERIOD_S, rel=0.10)
    # The two whole cycles of the walk across the board (from 9 s to 31 s); the swing cut
    # short by its end makes no regular cycle.
    assert len(regular) == 2 and regular["t_end_s"].max() < 32.0, cycles
