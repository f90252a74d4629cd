"""Tests of the actuation schedules' per-actuator pressure lags (wormtrack.gait.Table1Gait)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wormtrack.errors import InputError
from wormtrack.gait import Table1Gait
from wormtrack.synth import gait_performance, robot_params, sample_gait


def test_own_lags_default_to_the_shared_one():
    shared = Table1Gait(lag_s=0.2).inputs(7.0).pressures_kpa
    explicit = Table1Gait(lag_s=0.2, central_lag_s=0.2, front_lag_s=0.2).inputs(7.0).pressures_kpa
    assert shared.equals(explicit)


def test_each_actuator_follows_its_own_first_order_lag():
    gait = Table1Gait(lag_s=0.1, central_lag_s=0.5, front_lag_s=0.3)
    p = gait.inputs(3.0).pressures_kpa
    start = gait.phase_durations_s()[0]  # the central reference steps to 19.3 kPa here
    at = lambda t: p.loc[(p["t_s"] - t).abs().idxmin()]  # noqa: E731
    # tau dp/dt = r - p from 0: p(tau) = r (1 - 1/e), for the central actuator's own 0.5 s.
    assert at(start + 0.5)["central_kpa"] == pytest.approx(19.3 * (1 - math.exp(-1)), rel=0.01)
    # Forward phase 1 inflates the back anchor from t = 0 with the shared 0.1 s.
    assert at(0.1)["back_kpa"] == pytest.approx(7.6 * (1 - math.exp(-1)), rel=0.02)
    # The front anchor inflates in phase 3 with its own 0.3 s.
    front_start = start + gait.protrusion_s
    assert at(front_start + 0.3)["front_kpa"] == pytest.approx(8.6 * (1 - math.exp(-1)), rel=0.02)


def test_a_slow_central_actuator_lets_the_anchors_hold():
    # HDPE's measured friction: the central actuator's 18.6 N is ten times an anchor's grip.
    # Filled as fast as the anchors, it drags the anchored casing; filled slowly, it does not.
    params = [robot_params("hdpe")]
    slow = gait_performance(params, sample_gait("forward"), n_strides=3).iloc[0]
    fast = gait_performance(params, dataclasses.replace(sample_gait("forward"), central_lag_s=0.1), n_strides=3).iloc[0]
    assert slow["slip_fraction"] < 0.05
    assert fast["slip_fraction"] > 0.3


def test_negative_lags_are_refused():
    with pytest.raises(InputError, match="central_lag_s") as info:
        Table1Gait(central_lag_s=-1.0, front_lag_s=-0.1)
    assert "front_lag_s" in str(info.value)
    assert np.isfinite(Table1Gait(central_lag_s=0.0).inputs(1.0).fa_n).all()
