"""Stride segmentation against simulated crawling with known commanded strides."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest

from wormtrack.errors import InputError
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.simulate import simulate
from wormtrack.strides import (
    EVENT_COLUMNS,
    STRIDE_COLUMNS,
    detect_motion_events,
    estimate_noise_m,
    segment_strides,
    stride_table_from_schedule,
    summarize_strides,
)

FPS = 30.0


def crawl(
    rng: np.random.Generator | None = None,
    *,
    duration_s: float = 40.5,
    fps: float = FPS,
    noise_m: float = 0.0,
    params: RobotParams | None = None,
    **gait,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A camera's view of a simulated table-1 gait: 1 kHz simulation sampled at ``fps``, plus noise.

    Returns the sampled trajectory and the ground-truth stride table (from the
    commanded schedule and the full-rate trajectory). The segmenter sees a
    stride start with its protrusion, 0.6 s after the commanded boundary, so a
    recording that ends within those 0.6 s holds one stride the schedule counts
    as complete and the segmenter as partial; the default durations (3 k + 1.5 s)
    end mid-stride, where both count alike.
    """
    inputs = Table1Gait(**gait).inputs(duration_s, 0.001)
    result = simulate(params or RobotParams(), inputs)
    full = pd.DataFrame({"t_s": result.time, "back_x_m": result.states[:, 0], "front_x_m": result.states[:, 1]})
    truth = stride_table_from_schedule(full, inputs.schedule)
    t = np.arange(int(math.floor(duration_s * fps + 1e-9)) + 1) / fps
    sampled = pd.DataFrame({"frame": np.arange(t.size), "t_s": t})
    for column in ("back_x_m", "front_x_m"):
        sampled[column] = np.interp(t, full["t_s"], full[column])
        if noise_m:
            sampled[column] += rng.normal(0.0, noise_m, t.size)
    return sampled, truth


def assert_matches(found: pd.DataFrame, truth: pd.DataFrame, fps: float = FPS, *, count_slack: int = 0) -> None:
    """Targets of issue 4: stride count exact (± slack), mean length within 2 %, period within a frame."""
    assert list(found.columns) == list(STRIDE_COLUMNS)
    assert abs(len(found) - len(truth)) <= count_slack, (len(found), len(truth))
    for sign in (1, -1):
        f, g = found[found["direction"] == sign], truth[truth["direction"] == sign]
        assert abs(len(f) - len(g)) <= count_slack + (1 if count_slack else 0)
        if len(g) == 0:
            continue
        assert f["length_m"].mean() == pytest.approx(g["length_m"].mean(), rel=0.02)
        assert abs(f["period_s"].mean() - g["period_s"].mean()) < 1.0 / fps
        # Every single stride too, not only on average.
        assert np.all(np.abs(f["period_s"] - g["period_s"].median()) < 1.0 / fps)
        assert np.allclose(f["speed_m_s"] * f["period_s"], f["length_m"])


def test_forward_clean_matches_schedule():
    trajectory, truth = crawl()
    found = segment_strides(trajectory)
    assert_matches(found, truth)
    assert set(found["direction"]) == {1}
    # Slips: the rear casing during protrusion, the front one afterwards (same definition as the truth).
    assert found["back_slip_m"].mean() == pytest.approx(truth["back_slip_m"].mean(), rel=0.05)
    assert found["front_slip_m"].mean() == pytest.approx(truth["front_slip_m"].mean(), rel=0.05)
    # The leading casing moves for part of the commanded protrusion phase, never longer.
    assert np.all((found["protrusion_s"] > 0) & (found["protrusion_s"] <= truth["protrusion_s"].iloc[0] + 1 / FPS))
    assert np.allclose(found["stance_s"] + found["protrusion_s"], found["period_s"])


def test_backward_noisy(rng):
    trajectory, truth = crawl(rng, noise_m=0.3e-3, direction="backward")
    found = segment_strides(trajectory)
    assert_matches(found, truth)
    assert set(found["direction"]) == {-1}
    assert np.all(found["length_m"] > 0)


@pytest.mark.parametrize("noise_m", [0.0, 0.1e-3, 0.3e-3])
def test_bidirectional_runs(rng, noise_m):
    # The paper's bidirectional run reversed every 32.5 s; 6.5 s keeps the test short.
    trajectory, truth = crawl(rng, noise_m=noise_m, reverse_every_s=6.5, duration_s=31.5)
    found = segment_strides(trajectory)
    assert_matches(found, truth)
    assert list(found["direction"]) == list(truth["direction"])


@pytest.mark.parametrize(
    "case",
    [
        {"lag_s": 0.3},  # a slow pressure response: the front slides back straight into the next protrusion
        {"lag_s": 0.0},  # step pressures: the actuator rings inside each stroke
        {"params": RobotParams(front_mu_s_high=0.5)},  # the front anchor slips as far as the back advances
        {"params": RobotParams(incline_deg=7.5)},
        {"protrusion_s": 1.5, "stance_s": 2.0},  # 3.5 s period (benchtop, aluminium)
        {"fps": 240.0, "duration_s": 16.5},
        {"fps": 15.0},
    ],
    ids=["slow-lag", "no-lag", "front-slip", "incline", "period-3.5", "240fps", "15fps"],
)
def test_gait_variants(rng, case):
    case = dict(case)
    fps = case.get("fps", FPS)
    trajectory, truth = crawl(rng, noise_m=0.2e-3, **case)
    assert_matches(segment_strides(trajectory), truth, fps)


def test_gaps_are_not_filled(rng):
    trajectory, truth = crawl(rng, noise_m=0.2e-3, reverse_every_s=9.5, duration_s=31.5)
    before = trajectory.copy()
    n = len(trajectory)
    # Short losses (1-3 frames) anywhere, one casing at a time...
    for start in rng.integers(0, n - 4, 25):
        column = "back_x_m" if rng.random() < 0.5 else "front_x_m"
        trajectory.loc[start:start + int(rng.integers(0, 3)), column] = np.nan
    # ...and one long occlusion of both casings that hides whole strokes.
    gap = (14.1, 15.6)
    in_gap = trajectory["t_s"].between(*gap)
    trajectory.loc[in_gap, ["back_x_m", "front_x_m"]] = np.nan
    holed = trajectory.copy()
    with pytest.warns(UserWarning, match="not measured: a casing was hidden") as caught:
        found = segment_strides(trajectory)
    assert found.attrs["not_measured"] >= 1 and str(found.attrs["not_measured"]) in str(caught[0].message)
    pd.testing.assert_frame_equal(trajectory, holed)  # the input is never modified or filled
    assert before["t_s"].equals(trajectory["t_s"])
    # No stride may pretend to know what happened inside the long gap.
    overlapping = (found["t_start_s"] < gap[1]) & (found["t_end_s"] > gap[0])
    assert not overlapping.any()
    lost = ((truth["t_start_s"] < gap[1] + 1.0) & (truth["t_end_s"] > gap[0] - 1.0)).sum()
    assert len(truth) - lost <= len(found) <= len(truth)
    # Each stride found is one of the commanded strides, measured as accurately as without gaps.
    for row in found.itertuples():
        match = truth[(truth["t_start_s"] <= row.t_start_s) & (row.t_start_s < truth["t_end_s"])]
        assert len(match) == 1
        assert row.direction == match["direction"].iloc[0]
        assert row.length_m == pytest.approx(match["length_m"].iloc[0], rel=0.02)
        assert abs(row.period_s - 3.0) < 1.0 / FPS


def test_unseen_rows_flagged_by_ok_columns(rng):
    trajectory, truth = crawl(rng, noise_m=0.1e-3, duration_s=22.5)
    trajectory["back_ok"] = 1
    trajectory["front_ok"] = 1
    hidden = trajectory["t_s"].between(9.5, 11.0)
    trajectory.loc[hidden, "front_ok"] = 0
    trajectory.loc[hidden, "front_x_m"] = 123.0  # garbage a tracker might leave; ok=0 says ignore it
    with pytest.warns(UserWarning, match="not measured"):
        found = segment_strides(trajectory)
    assert len(found) >= len(truth) - 2
    assert len(found) + found.attrs["not_measured"] >= len(truth) - 1  # every stride measured or said to be missing
    assert found["length_m"].mean() == pytest.approx(truth["length_m"].mean(), rel=0.02)


def test_partial_strides_at_both_ends(rng):
    trajectory, truth = crawl(rng, noise_m=0.2e-3, duration_s=31.0)
    # The camera starts during a stance phase and stops in the middle of a protrusion.
    clip = trajectory[trajectory["t_s"].between(2.0, 29.8)].reset_index(drop=True)
    found = segment_strides(clip)
    inside = truth[(truth["t_start_s"] >= 2.0) & (truth["t_end_s"] <= 29.8)]
    assert len(inside) - 1 <= len(found) <= len(inside) + 1
    assert found["length_m"].mean() == pytest.approx(inside["length_m"].mean(), rel=0.02)


def test_mass_ratio_moves_the_centre_of_mass(rng):
    trajectory, _ = crawl(rng, duration_s=13.5)
    equal = segment_strides(trajectory)
    heavy_front = segment_strides(trajectory, m_back=0.1, m_front=0.3)
    # A complete stride brings both casings forward by the same amount only on average;
    # each stride's length is the weighted mean of the two casings' advances.
    events = detect_motion_events(trajectory)
    ext = events[events["kind"] == "extension"].reset_index(drop=True)
    advance_back = ext["back_start_m"].diff().dropna().to_numpy()[: len(equal)]
    advance_front = ext["front_start_m"].diff().dropna().to_numpy()[: len(equal)]
    assert np.allclose(equal["length_m"], 0.5 * (advance_back + advance_front), atol=1e-9)
    assert np.allclose(heavy_front["length_m"], 0.25 * advance_back + 0.75 * advance_front, atol=1e-9)


def test_events_table(rng):
    trajectory, truth = crawl(rng, noise_m=0.1e-3, duration_s=9.5)
    events = detect_motion_events(trajectory)
    assert list(events.columns) == list(EVENT_COLUMNS)
    major = events[events["major"]]
    assert list(major["kind"]) == ["extension", "contraction"] * 3
    assert list(major["mover"]) == ["front", "back"] * 3
    # A protrusion starts 0.6 s into each commanded stride (phase 1 lasts stance_s / 3).
    onsets = major.loc[major["kind"] == "extension", "onset_s"].to_numpy()
    assert np.all(np.abs(onsets - (truth["t_start_s"].to_numpy()[:3] + 0.6)) < 2.0 / FPS)
    assert events.attrs["noise_m"] == pytest.approx(0.1e-3, rel=0.5)


def test_noise_estimate(rng):
    x = np.repeat(np.arange(10) * 0.01, 50) + rng.normal(0, 2e-4, 500)
    x[::37] = np.nan
    assert estimate_noise_m(x) == pytest.approx(2e-4, rel=0.2)
    assert estimate_noise_m(np.zeros(100)) == 0.0


def test_robot_at_rest_gives_empty_table_with_warning(rng):
    t = np.arange(300) / FPS
    still = pd.DataFrame({"t_s": t, "back_x_m": rng.normal(0, 1e-4, t.size), "front_x_m": 0.1 + rng.normal(0, 1e-4, t.size)})
    with pytest.warns(UserWarning, match="no complete stride"):
        found = segment_strides(still)
    assert found.empty and list(found.columns) == list(STRIDE_COLUMNS)
    assert found["direction"].dtype == np.int64
    with pytest.warns(UserWarning, match="no complete stride"):
        assert segment_strides(still.iloc[:3]).empty


def test_summary_per_direction(rng):
    trajectory, truth = crawl(rng, noise_m=0.1e-3, reverse_every_s=6.5, duration_s=31.5)
    found = segment_strides(trajectory)
    summary = summarize_strides(found)
    for name, sign in (("forward", 1), ("backward", -1)):
        part = found[found["direction"] == sign]
        assert summary[name]["n_strides"] == len(part) == (truth["direction"] == sign).sum()
        assert summary[name]["length_m_mean"] == pytest.approx(part["length_m"].mean())
        assert summary[name]["period_s_std"] == pytest.approx(part["period_s"].std(ddof=1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        empty = summarize_strides(segment_strides(trajectory.iloc[:20]))
    assert empty["forward"]["n_strides"] == 0 and math.isnan(empty["forward"]["length_m_mean"])


def test_bad_input():
    with pytest.raises(InputError, match="back_x_m"):
        segment_strides(pd.DataFrame({"t_s": [0.0, 1.0], "front_x_m": [0.0, 0.0]}))
    with pytest.raises(InputError, match="increasing"):
        segment_strides(pd.DataFrame({"t_s": [0.0, 0.0, 1.0], "back_x_m": [0.0] * 3, "front_x_m": [0.0] * 3}))
    with pytest.raises(InputError, match="DataFrame"):
        segment_strides({"t_s": [0.0]})
    with pytest.raises(InputError, match="masses"):
        segment_strides(pd.DataFrame({"t_s": [0.0], "back_x_m": [0.0], "front_x_m": [0.0]}), m_back=0)
    with pytest.raises(InputError, match="threshold_sigma"):
        detect_motion_events(pd.DataFrame({"t_s": [0.0], "back_x_m": [0.0], "front_x_m": [0.0]}), threshold_sigma=-1)
