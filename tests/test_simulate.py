"""The simulator against physics invariants, an independent Python loop and the paper's figure 7."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wormtrack.errors import InputError
from wormtrack.gait import ActuationInputs, Table1Gait, feedforward_inputs, time_grid
from wormtrack.model import RobotParams
from wormtrack.simulate import (
    SimOptions,
    simulate,
    simulate_batch,
    simulate_python,
    simulate_segments,
)
from wormtrack.strides import stride_table_from_schedule

FRICTIONLESS = dict(mu_s_high=0.0, mu_s_low=0.0)


def constant_inputs(duration_s, fa_n, inflated_back, inflated_front, ts=1e-3):
    t = time_grid(duration_s, ts)
    return ActuationInputs(t, np.full(t.size, fa_n), np.column_stack([np.full(t.size, inflated_back), np.full(t.size, inflated_front)]))


@settings(max_examples=25, deadline=None)
@given(
    amplitude=st.floats(0.0, 40.0),
    freq=st.floats(0.05, 5.0),
    noise=st.floats(0.0, 10.0),
    m1=st.floats(0.05, 1.0),
    m2=st.floats(0.05, 1.0),
    k=st.floats(10.0, 500.0),
    c=st.floats(0.0, 5.0),
    seed=st.integers(0, 2**16),
    scheme=st.sampled_from(["zoh", "rk4"]),
)
def test_frictionless_centre_of_mass_never_moves(amplitude, freq, noise, m1, m2, k, c, seed, scheme):
    params = RobotParams(m1=m1, m2=m2, k=k, c=c, **FRICTIONLESS)
    t = time_grid(5.0, params.ts)
    fa = amplitude * (1 + np.sin(2 * math.pi * freq * t)) + noise * np.random.default_rng(seed).random(t.size)
    inputs = ActuationInputs(t, fa, np.random.default_rng(seed + 1).integers(0, 2, (t.size, 2)).astype(float))
    result = simulate(params, inputs, scheme=scheme)
    assert result.success
    assert np.abs(result.x_cm).max() < 1e-9
    # ...while the blocks themselves do move when pushed
    if amplitude > 1.0:
        assert np.abs(result.states[:, 1] - result.states[:, 0]).max() > 1e-4


def test_block_under_its_static_limit_stays_stuck():
    params = RobotParams()
    # both anchors inflated: static limit 1.96 N each; fa = 1.5 N pushes the blocks apart
    result = simulate(params, constant_inputs(3.0, 1.5, 1, 1))
    assert np.abs(result.states).max() == 0.0
    assert result.stuck.all()
    np.testing.assert_allclose(result.friction, [[1.5, -1.5]] * len(result.time))


def test_block_over_its_static_limit_breaks_away():
    params = RobotParams()
    # back anchored (1.96 N), front deflated (0.255 N): 1.5 N moves the front only
    result = simulate(params, constant_inputs(3.0, 1.5, 1, 0))
    assert np.abs(result.states[:, 0]).max() < 1e-12
    # the front settles where the spring balances fa minus kinetic-then-static friction
    assert 0.4 * 1.5 / params.k < result.states[-1, 1] < 1.5 / params.k


@pytest.mark.parametrize("scheme", ["zoh", "rk4"])
def test_incline_steeper_than_friction_angle_slides_shallower_stays(scheme):
    critical_deg = math.degrees(math.atan(0.13))  # deflated casings, 7.41 deg
    below = simulate(RobotParams(incline_deg=critical_deg - 0.4), constant_inputs(2.0, 0.0, 0, 0), scheme=scheme)
    assert np.abs(below.states).max() == 0.0
    theta = math.radians(critical_deg + 2.0)
    above = simulate(RobotParams(incline_deg=math.degrees(theta)), constant_inputs(2.0, 0.0, 0, 0), scheme=scheme)
    accel = 9.81 * (math.sin(theta) - 0.0975 * math.cos(theta))
    # sliding downhill (negative x) with a = g (sin θ - μk cos θ), both blocks together
    assert above.states[-1, 0] == pytest.approx(-0.5 * accel * 2.0**2, rel=0.02)
    assert above.states[-1, 1] == pytest.approx(above.states[-1, 0], rel=1e-3)


def test_zoh_and_rk4_agree_on_a_smooth_case():
    params = RobotParams(**FRICTIONLESS)
    t = time_grid(5.0, params.ts)
    inputs = ActuationInputs(t, 5 + 5 * np.sin(2 * math.pi * t), np.zeros((t.size, 2)))
    zoh = simulate(params, inputs, scheme="zoh").states
    rk4 = simulate(params, inputs, scheme="rk4").states
    assert np.abs(zoh[:, :2] - rk4[:, :2]).max() < 1e-6
    assert np.abs(zoh[:, :2]).max() > 1e-2  # the case is not trivial


@pytest.mark.parametrize("options", [SimOptions(), SimOptions(stick="drift"), SimOptions(catch_sign_change=True),
                                     SimOptions(breakaway="oppose_velocity")])
def test_compiled_kernel_equals_plain_python_loop(options):
    params = RobotParams(incline_deg=3.0, front_mu_s_high=0.8)
    inputs = Table1Gait(lag_s=0.15).inputs(4.0, params.ts)
    compiled = simulate(params, inputs, options=options).states
    reference = simulate_python(params, inputs, options=options)
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-12)


def test_figure_7a_reproduced():
    """About 2.4 m of centre-of-mass travel in 60 s, mean speed 0.04 m/s (paper section 5)."""
    for options in (SimOptions(), SimOptions(scheme="rk4"), SimOptions(catch_sign_change=True), SimOptions(stick="drift")):
        summary = simulate(RobotParams(), feedforward_inputs(60.0), options=options).summary()
        assert summary["x_cm_final_m"] == pytest.approx(2.4, rel=0.10)
        assert summary["mean_speed_m_s"] == pytest.approx(0.04, rel=0.10)
        assert summary["duration_s"] == pytest.approx(60.0)


def test_figure_7a_staircase_both_blocks_slide_in_opposite_directions():
    result = simulate(RobotParams(), feedforward_inputs(10.0))
    v = result.states[5000:, 2:]
    opposite = (v[:, 0] * v[:, 1] < 0) & (np.abs(v).min(axis=1) > 0.01)
    assert opposite.mean() > 0.05
    # staircase: the centre of mass rests (flat steps) for part of each cycle
    steps = np.abs(np.diff(result.x_cm[5000:])) < 1e-7
    assert 0.1 < steps.mean() < 0.9


def test_batch_results_equal_single_runs():
    params = [RobotParams(), RobotParams(k=150.0, c=2.0), RobotParams(mu_s_high=0.7, front_mu_s_low=0.2)]
    inputs = [feedforward_inputs(5.0, phi_rad=p) for p in (1.0, 2.0, 5.1)]
    batch = simulate_batch(params, inputs, record_every=7)
    for i, (p, inp) in enumerate(zip(params, inputs)):
        single = simulate(p, inp, record_every=7)
        np.testing.assert_array_equal(batch.states[i], single.states)
        np.testing.assert_array_equal(batch.stuck[i], single.stuck)
    shared = simulate_batch(params, inputs[0], final_only=True)
    for i, p in enumerate(params):
        assert shared.states[i, -1].tolist() == simulate(p, inputs[0]).states[-1].tolist()


def _segments_one_by_one(params, inputs, first_steps, x0, sample_steps, bounds, last_index, options):
    """simulate_segments' contract, run by run: a window of the inputs (held at the ends), then interpolation."""
    out = np.full((len(params), 2, sample_steps.shape[1]), np.nan)
    length = last_index + 1
    for c, p in enumerate(params):
        for j in range(len(bounds) - 1):
            first = first_steps[c, j]
            steps = np.clip(first + np.arange(length), 0, len(inputs.t_s) - 1)
            window = ActuationInputs(np.arange(length) * p.ts, inputs.fa_n[steps], inputs.inflated[steps])
            states = simulate(p, window, x0=x0[c, j], options=options).states
            for s in range(bounds[j], bounds[j + 1]):
                pos = sample_steps[c, s] - first
                il = min(max(int(math.floor(pos)), 0), last_index - 1)
                out[c, :, s] = states[il, :2] + (pos - il) * (states[il + 1, :2] - states[il, :2])
    return out


@pytest.mark.parametrize("options", [SimOptions(), SimOptions(catch_sign_change=True), SimOptions(stick="drift"),
                                     SimOptions(scheme="rk4"), SimOptions(breakaway="oppose_velocity")])
@pytest.mark.parametrize("partial", [False, True])
def test_segments_equal_windowed_runs_bit_for_bit(options, partial):
    """The fit's kernel (reads at samples only, skips blocks of steps in which the robot stays stuck)
    against plain runs of each window; starts before and after the record, samples past the window."""
    params = [RobotParams(k=260, c=1.8, mu_s_high=0.7, mu_s_low=0.16), RobotParams(incline_deg=4.0, front_mu_s_high=0.8)]
    inputs = Table1Gait().inputs(12.0, params[0].ts)
    if partial:  # an anchor partly inflated over a stretch: those blocks are stepped through
        inflated = inputs.inflated.copy()
        inflated[2000:2600, 0] = 0.5
        inputs = ActuationInputs(inputs.t_s, inputs.fa_n, inflated)
    bounds = np.array([0, 40, 40, 85, 130])  # the second segment has no samples
    first_steps = np.array([[-300, 2900, 5950, 11500], [-20, 2990, 6010, 11980]])
    rng = np.random.default_rng(3)
    x0 = np.zeros((2, 4, 4))
    x0[:, :, 1] = rng.normal(0, 2e-3, (2, 4))
    x0[1, 2, 2:] = [2e-4, -3e-3]  # a start inside the stick band, and one sliding
    sample_steps = np.empty((2, 130))
    for c in range(2):
        for j in range(4):
            n = bounds[j + 1] - bounds[j]
            sample_steps[c, bounds[j]:bounds[j + 1]] = first_steps[c, j] + np.sort(rng.uniform(-3, 1700, n))
    last_index = 1500
    fast = simulate_segments(params, inputs, first_steps, x0, sample_steps, bounds, last_index=last_index, options=options)
    slow = _segments_one_by_one(params, inputs, first_steps, x0, sample_steps, bounds, last_index, options)
    np.testing.assert_array_equal(fast, slow)
    assert np.ptp(fast[0, 1]) > 1e-3  # the robot moved


def test_segments_reject_mismatched_shapes():
    params = [RobotParams()]
    inputs = Table1Gait().inputs(2.0)
    with pytest.raises(InputError, match="first_steps"):
        simulate_segments(params, inputs, np.zeros((2, 1)), np.zeros((1, 1, 4)), np.zeros((1, 3)), np.array([0, 3]),
                          last_index=100)


def test_gait_moves_in_the_commanded_direction_with_the_commanded_period():
    params = RobotParams()
    for direction, sign in (("forward", 1), ("backward", -1)):
        inputs = Table1Gait(direction=direction).inputs(15.0, params.ts)
        frame = simulate(params, inputs).to_frame()
        strides = stride_table_from_schedule(frame, inputs.schedule)
        assert len(strides) == 5
        assert (strides["direction"] == sign).all()
        assert (strides["length_m"] > 0).all()
        np.testing.assert_allclose(strides["period_s"], 3.0)
        np.testing.assert_allclose(strides["protrusion_s"], 1.2)
        assert sign * frame["cm_x_m"].iloc[-1] > 0


def test_gait_reversal_every_n_seconds():
    inputs = Table1Gait(reverse_every_s=9.0).inputs(30.0)
    assert inputs.schedule["direction"].tolist() == [1, 1, 1, -1, -1, -1, 1, 1, 1, -1]
    pressures = inputs.pressures_kpa
    # table 1: forward phase 1 inflates only the back anchor, backward phase 1 only the front
    first = pressures[(pressures.t_s > 0.45) & (pressures.t_s < 0.55)]
    assert (first["back_ref_kpa"] == 7.6).all() and (first["front_ref_kpa"] == 0).all()
    later = pressures[(pressures.t_s > 9.45) & (pressures.t_s < 9.55)]
    assert (later["front_ref_kpa"] == 8.6).all() and (later["back_ref_kpa"] == 0).all()


def test_inputs_on_another_grid_are_rejected():
    with pytest.raises(InputError, match="ts"):
        simulate(RobotParams(ts=0.002), feedforward_inputs(1.0, ts=0.001))
    with pytest.raises(InputError, match="scheme"):
        SimOptions(scheme="euler")
