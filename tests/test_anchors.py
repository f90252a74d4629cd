"""Per-anchor gait against synthetic crawls of known stance and swing intervals."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from wormtrack.anchors import GaitConfig, analyze_gait, anchor_intervals, anchor_positions, travel_direction
from wormtrack.errors import InputError

FPS = 30.0


def _cosine(tau):
    return 0.5 * (1 - np.cos(np.pi * tau))


def _trapezoid(tau, ramp=0.15):
    """Travel (0-1) at a speed that ramps up over ``ramp`` of the swing, holds, and ramps down."""
    peak = 1.0 / (1.0 - ramp)
    rising = 0.5 * peak * tau**2 / ramp
    falling = 1.0 - 0.5 * peak * (1.0 - tau) ** 2 / ramp
    return np.where(tau < ramp, rising, np.where(tau > 1 - ramp, falling, 0.5 * peak * ramp + peak * (tau - ramp)))


def _smoothstep(tau):
    """Cubic smoothstep: zero speed but finite acceleration at rest."""
    return 3 * tau**2 - 2 * tau**3


def _minimum_jerk(tau):
    """Minimum-jerk ramp: zero speed and zero acceleration at rest, so it leaves rest as a cubic."""
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def _crawl(schedule, *, duration_s, noise_m=0.0, seed=0, profile=_cosine):
    """Positions of anchors that each swing by ``step_m`` over ``[start, start + swing_s]`` (a smooth, slow-starting ramp).

    ``schedule``: anchor -> list of (start_s, swing_s, step_m). Returns the long positions and the truth's swing
    intervals in frames (last frame at rest before, first frame at rest after).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * FPS)) / FPS
    rows, truth = [], {}
    for anchor, swings in schedule.items():
        x = np.zeros_like(t)
        truth[anchor] = []
        for start, swing_s, step in swings:
            tau = np.clip((t - start) / swing_s, 0.0, 1.0)
            x += step * profile(tau)
            truth[anchor].append((int(math.floor(start * FPS + 1e-6)), int(math.ceil((start + swing_s) * FPS - 1e-6))))
        x = x + rng.normal(0.0, noise_m, len(t))
        rows.append(pd.DataFrame({"t_s": t, "anchor": anchor, "along_m": x, "across_m": 0.0}))
    return pd.concat(rows, ignore_index=True), truth


def _worm(n_cycles=5, period=2.0, offset=0.3, duty_swing=0.4):
    """Two anchors: the front moves, then the back, 10 mm each, once per cycle."""
    schedule = {"back": [], "front": []}
    for k in range(n_cycles):
        t0 = offset + k * period
        schedule["front"].append((t0, duty_swing * period, 0.010))
        schedule["back"].append((t0 + 0.5 * period, duty_swing * period, 0.010))
    return schedule


def _frames(intervals, anchor):
    swing = intervals[(intervals["anchor"] == anchor) & (intervals["state"] == "swing")]
    return list(zip(np.rint(swing["t_start_s"] * FPS).astype(int), np.rint(swing["t_end_s"] * FPS).astype(int)))


@pytest.mark.parametrize("noise_m", [0.0, 2e-5])
def test_two_anchor_worm_intervals_within_a_frame(noise_m):
    positions, truth = _crawl(_worm(), duration_s=11.0, noise_m=noise_m, seed=3)
    gait = analyze_gait(positions)
    for anchor in ("back", "front"):
        found = _frames(gait.intervals, anchor)
        assert len(found) == len(truth[anchor])
        for (lo, hi), (tlo, thi) in zip(found, truth[anchor]):
            assert abs(lo - tlo) <= 1 and abs(hi - thi) <= 1, (anchor, found, truth[anchor])
    # Intervals of an anchor tile its record.
    back = gait.intervals[gait.intervals["anchor"] == "back"]
    assert np.allclose(back["t_start_s"].to_numpy()[1:], back["t_end_s"].to_numpy()[:-1])
    assert not back["complete"].iloc[0] and not back["complete"].iloc[-1]
    # Stances of a worm that does not slip: excursions at the noise level.
    stance = gait.intervals[gait.intervals["state"] == "stance"]
    assert np.abs(stance["slip_m"]).max() <= max(6 * noise_m, 1e-12)
    assert gait.groups == [("back",), ("front",)]
    # Cycles start at the first anchor's swings: 5 of them, the last cycle open, so 4 whole
    # cycles of 2 s and 10 mm of the centre.
    assert len(gait.cycles) == 4
    np.testing.assert_allclose(gait.cycles["period_s"], 2.0, atol=1.5 / FPS)
    np.testing.assert_allclose(gait.cycles["length_m"], 0.010, atol=5 * noise_m + 1e-9)
    assert gait.cycles["regular"].all()
    ac = gait.anchor_cycles.set_index(["cycle", "anchor"])
    np.testing.assert_allclose(ac.xs("back", level="anchor")["duty_factor"], 0.6, atol=1.5 / FPS / 2.0 + 0.01)
    np.testing.assert_allclose(ac.xs("back", level="anchor")["phase"], 0.0, atol=1.5 / FPS / 2.0)
    np.testing.assert_allclose(ac.xs("front", level="anchor")["phase"], 0.5, atol=1.5 / FPS / 2.0)


_MINIMUM_JERK_LATE = pytest.mark.xfail(
    strict=True,
    reason="known limit: the parabolic onset puts a minimum-jerk swing's ends 2-3 frames inside it; a choice of "
           "power 3 by an F-test at 1 % does not fix it (in the fitted window, up to a tenth of the travel, the "
           "ramp's quartic term makes a cubic hinge fit no better than the parabola, even without noise)")


@pytest.mark.parametrize("profile", [_cosine, _trapezoid, _smoothstep,
                                     pytest.param(_minimum_jerk, marks=_MINIMUM_JERK_LATE)])
def test_slow_swings_end_within_a_frame_however_gently_they_start(profile):
    # 1.6 s swings at 30 fps (48 frames), noise 0.2 % of the step: a band a fixed share of the
    # step from rest put their ends 2-3 frames inside the swing; the onset's fit within one.
    positions, truth = _crawl(_worm(n_cycles=3, period=4.0, duty_swing=0.4), duration_s=12.6, noise_m=2e-5, seed=5,
                              profile=profile)
    intervals = analyze_gait(positions).intervals
    for anchor in ("back", "front"):
        found = _frames(intervals, anchor)
        assert len(found) == len(truth[anchor])
        errors = [abs(f - t) for pair, true in zip(found, truth[anchor]) for f, t in zip(pair, true)]
        assert max(errors) <= 1, (anchor, found, truth[anchor])


def test_cycles_start_at_the_reference_anchor():
    positions, _ = _crawl(_worm(), duration_s=11.0)
    gait = analyze_gait(positions, GaitConfig(reference="front"))
    assert gait.groups == [("front",), ("back",)]
    assert len(gait.cycles) == 4  # front swings at 0.3, 2.3, 4.3, 6.3, 8.3 s
    assert gait.cycles["t_start_s"].iloc[0] == pytest.approx(0.3, abs=1.5 / FPS)
    np.testing.assert_allclose(gait.anchor_cycles[gait.anchor_cycles["anchor"] == "back"]["phase"], 0.5, atol=0.03)


def test_four_feet_in_diagonal_pairs_are_two_groups():
    period = 2.0
    schedule = {name: [] for name in ("rear_left", "rear_right", "front_left", "front_right")}
    for k in range(4):
        t0 = 0.2 + k * period
        for name in ("front_left", "rear_right"):
            schedule[name].append((t0 + (0.02 if name == "rear_right" else 0.0), 0.7, 0.02))
        for name in ("front_right", "rear_left"):
            schedule[name].append((t0 + 1.0, 0.7, 0.02))
    positions, truth = _crawl(schedule, duration_s=8.6, noise_m=1e-5, seed=5)
    gait = analyze_gait(positions, GaitConfig(reference="front_left"))
    assert sorted(map(sorted, gait.groups)) == [["front_left", "rear_right"], ["front_right", "rear_left"]]
    assert gait.groups[0] == ("rear_right", "front_left") or "front_left" in gait.groups[0]
    assert len(gait.cycles) == 3
    np.testing.assert_allclose(gait.cycles["length_m"], 0.02, atol=1e-4)
    lags = gait.anchor_cycles.groupby("anchor")["phase"].mean()
    assert lags["front_left"] == pytest.approx(0.0, abs=0.02)
    assert lags["front_right"] == pytest.approx(0.5, abs=0.02)
    for anchor, spans in truth.items():
        found = _frames(gait.intervals, anchor)
        assert len(found) == len(spans)
        assert all(abs(a - c) <= 1 and abs(b - d) <= 1 for (a, b), (c, d) in zip(found, spans))


def test_peristaltic_wave_orders_the_segments():
    period, n = 2.4, 4
    schedule = {f"segment_{i}": [(0.3 + k * period + i * period / n, 0.5, 0.008) for k in range(4)] for i in range(n)}
    positions, _ = _crawl(schedule, duration_s=10.5, noise_m=1e-5, seed=9)
    gait = analyze_gait(positions)
    assert gait.groups == [(f"segment_{i}",) for i in range(n)]
    lags = gait.anchor_cycles.groupby("anchor")["phase"].mean()
    np.testing.assert_allclose([lags[f"segment_{i}"] for i in range(n)], [0.0, 0.25, 0.5, 0.75], atol=0.03)
    np.testing.assert_allclose(gait.cycles["speed_m_s"], 0.008 / period, rtol=0.02)


def test_still_anchors_have_no_swing_and_slip_is_measured():
    positions, _ = _crawl({"back": [], "front": [(1.0, 0.5, 0.004)]}, duration_s=3.0, noise_m=1e-5, seed=1)
    # The back creeps 0.5 mm while the front moves: a slip, not a swing, at this minimum swing.
    creep = positions["anchor"] == "back"
    positions.loc[creep, "along_m"] += np.clip((positions.loc[creep, "t_s"] - 1.0) / 0.5, 0, 1) * 5e-4
    intervals = anchor_intervals(positions, GaitConfig(min_swing_m=0.002))
    back = intervals[intervals["anchor"] == "back"]
    assert list(back["state"]) == ["stance"]
    assert back["slip_m"].iloc[0] == pytest.approx(5e-4, abs=1e-4)
    assert list(intervals[intervals["anchor"] == "front"]["state"]) == ["stance", "swing", "stance"]


def test_bad_settings_and_tables_are_refused():
    with pytest.raises(InputError, match="window_frames"):
        GaitConfig(window_frames=4)
    with pytest.raises(InputError, match="along_m"):
        anchor_intervals(pd.DataFrame({"t_s": [0.0], "anchor": ["a"]}))
    positions, _ = _crawl(_worm(), duration_s=5.0)
    with pytest.raises(InputError, match="reference"):
        analyze_gait(positions, GaitConfig(reference="middle"))


def _tracks_from(positions, *, angle_deg, lateral, origin=(0.3, 0.2)):
    """Lay anchor positions (along, plus a fixed lateral offset per anchor) on the plane at ``angle_deg`` on screen."""
    a = math.radians(angle_deg)
    direction = np.array([math.cos(a), -math.sin(a)])
    left = np.array([direction[1], -direction[0]])
    rows = []
    for (anchor, along_offset, across), target in zip(lateral, range(len(lateral))):
        p = positions[positions["anchor"] == anchor]
        xy = np.outer(p["along_m"].to_numpy() + along_offset, direction) + across * left + origin
        rows.append(pd.DataFrame({"frame": np.arange(len(p)), "t_s": p["t_s"].to_numpy(), "target": target,
                                  "x_m": xy[:, 0], "y_m": xy[:, 1], "ok": 1}))
    return pd.concat(rows, ignore_index=True)


@pytest.mark.parametrize("angle_deg", [0.0, 37.0, 90.0, -140.0])
def test_four_feet_travelling_any_direction_are_named_and_measured(angle_deg):
    period = 2.0
    names = ["rear_left", "rear_right", "front_left", "front_right"]
    schedule = {n: [] for n in names}
    for k in range(3):
        for n in ("front_left", "rear_right"):
            schedule[n].append((0.2 + k * period, 0.7, 0.02))
        for n in ("front_right", "rear_left"):
            schedule[n].append((1.2 + k * period, 0.7, 0.02))
    positions, _ = _crawl(schedule, duration_s=6.6, noise_m=1e-5, seed=2)
    # Shuffle the target ids: the order must come from where the feet are, not from the ids.
    layout = [("front_right", 0.05, -0.03), ("rear_left", -0.05, 0.03), ("front_left", 0.05, 0.03),
              ("rear_right", -0.05, -0.03)]
    tracks = _tracks_from(positions, angle_deg=angle_deg, lateral=layout)
    placed = anchor_positions(tracks, names=names)
    assert placed.attrs["angle_deg"] == pytest.approx(angle_deg if angle_deg > -180 else angle_deg + 360, abs=0.5)
    assert placed.attrs["order"] == {"rear_left": 1, "rear_right": 3, "front_left": 2, "front_right": 0}
    ref = analyze_gait(positions, GaitConfig(reference="front_left")).cycles
    got = analyze_gait(placed, GaitConfig(reference="front_left")).cycles
    np.testing.assert_allclose(got["length_m"], ref["length_m"], atol=1e-6)
    np.testing.assert_allclose(got["period_s"], ref["period_s"], atol=1e-9)
    across = placed.groupby("anchor")["across_m"].mean()
    assert across["front_left"] > 0 > across["front_right"]  # left of the travel direction is positive


def test_travel_direction_from_axis_and_front():
    path = np.column_stack([np.linspace(0, 0.1, 20), np.zeros(20)])
    np.testing.assert_allclose(travel_direction(path), [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(travel_direction(path, "x", front="left"), [-1.0, 0.0])
    np.testing.assert_allclose(travel_direction(path, 90.0), [0.0, -1.0], atol=1e-12)  # up on screen
    with pytest.raises(InputError, match="across the travel axis"):
        travel_direction(path, "x", front="up")
    with pytest.raises(InputError, match="did not move"):
        travel_direction(np.zeros((5, 2)))


def test_a_cycle_in_which_an_anchor_stays_or_goes_back_is_not_regular():
    # Two regular worm cycles, then the front anchor steps back instead of forward (a hand
    # lifts the robot, a foot slides back), and the back anchor's last swing is cut by the
    # record's end: neither makes a regular cycle, whatever the count of swings in it.
    schedule = _worm(n_cycles=3)
    schedule["front"].append((0.3 + 3 * 2.0, 0.8, -0.010))
    schedule["back"].append((0.3 + 3.5 * 2.0, 0.8, 0.010))
    positions, _ = _crawl(schedule, duration_s=0.3 + 3.5 * 2.0 + 0.5)
    gait = analyze_gait(positions)
    regular = gait.cycles.set_index("cycle")["regular"].astype(bool)
    assert len(gait.cycles) == 3 and regular.tolist() == [True, True, False], gait.cycles
    np.testing.assert_allclose(gait.cycles["length_m"].iloc[:2], 0.010, atol=1e-9)
