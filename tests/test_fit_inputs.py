"""The pressure between a log's samples (wormtrack.fit.inputs) against the known lagged inputs it sampled.

Ground truth: the samples' gait on the simulator's 1 kHz grid (each pressure a first-order lag,
0.1-0.5 s, of a stepped reference), sampled as a lab logger would (50-200 Hz, jitter, sensor noise).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.signal import lfilter

from wormtrack.errors import InputError
from wormtrack.fit import load_actuation
from wormtrack.fit.inputs import estimate_pressure_lag, lagged_interpolation, rebuild_pressures
from wormtrack.gait import Table1Gait
from wormtrack.synth.robot import SAMPLE_GAIT, sample_gait

LAGS_S = {"back_kpa": SAMPLE_GAIT["lag_s"], "central_kpa": SAMPLE_GAIT["central_lag_s"],
          "front_kpa": SAMPLE_GAIT["front_lag_s"]}


@pytest.fixture(scope="module")
def truth() -> pd.DataFrame:
    return sample_gait("forward").inputs(15.0, 0.001).pressures_kpa


def _log(truth: pd.DataFrame, rate_hz: float, *, jitter_s: float = 0.0, noise_kpa: float = 0.0,
         seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = np.arange(int(15.0 * rate_hz) + 1) / rate_hz
    t[1:-1] += rng.uniform(-jitter_s, jitter_s, t.size - 2)
    t = np.sort(t)
    return pd.DataFrame({"t_s": t, **{c: np.interp(t, truth["t_s"], truth[c]) + rng.normal(0, noise_kpa, t.size)
                                      if noise_kpa else np.interp(t, truth["t_s"], truth[c]) for c in LAGS_S}})


@pytest.mark.parametrize("rate_hz, jitter_s", [(50.0, 0.0), (100.0, 0.001), (200.0, 0.0005)])
def test_exact_lagged_log_is_rebuilt_to_its_1khz_truth(truth, rate_hz, jitter_s):
    log = _log(truth, rate_hz, jitter_s=jitter_s)
    grid = truth["t_s"].to_numpy()
    for column, tau in LAGS_S.items():
        lag = estimate_pressure_lag(log["t_s"].to_numpy(), log[column].to_numpy())
        assert lag.tau_s == pytest.approx(tau, rel=0.02)
        rebuilt = lagged_interpolation(log["t_s"].to_numpy(), log[column].to_numpy(), grid, lag.tau_s)
        linear = np.interp(grid, log["t_s"], log[column])
        error_lag = np.abs(rebuilt - truth[column].to_numpy()).max()
        error_linear = np.abs(linear - truth[column].to_numpy()).max()
        # The chord's error at a switch is dp/dt h / 2 (hundredths of a kPa here); the lag's path has none.
        assert error_lag < 0.01 * error_linear + 5e-4, (column, error_lag, error_linear)


def test_noisy_log_keeps_its_lag_and_its_noise_averages_out(truth):
    log = _log(truth, 100.0, jitter_s=0.001, noise_kpa=0.05, seed=4)
    grid = truth["t_s"].to_numpy()
    table, how = rebuild_pressures(log, 0.001)
    assert table["t_s"].to_numpy() == pytest.approx(grid[:table.shape[0]])
    for column, tau in LAGS_S.items():
        assert how[column]["interpolation"] == "lag"
        assert how[column]["tau_s"] == pytest.approx(tau, rel=0.1)
        assert how[column]["noise_kpa"] == pytest.approx(0.05, rel=0.25)
        true = truth[column].to_numpy()[:table.shape[0]]
        rms_lag = np.sqrt(np.mean((table[column].to_numpy() - true) ** 2))
        rms_linear = np.sqrt(np.mean((np.interp(table["t_s"], log["t_s"], log[column]) - true) ** 2))
        # Each run's settling curve is fitted to all its samples: a quarter of the chord's error or less
        # (measured: 0.006-0.007 kPa against 0.041).
        assert rms_lag < 0.25 * rms_linear, (column, rms_lag, rms_linear)


def test_a_log_that_is_not_a_lag_is_drawn_straight():
    t = np.arange(0, 10, 0.01)
    sine = pd.DataFrame({"t_s": t, "front_kpa": 5 + 5 * np.sin(2 * np.pi * 0.7 * t),
                         "central_kpa": np.where(np.sin(2 * np.pi * 0.3 * t) > 0, 19.3, 0.0),  # no lag: steps
                         "back_kpa": np.zeros_like(t)})
    table, how = rebuild_pressures(sine, 0.001)
    assert {c: how[c]["interpolation"] for c in LAGS_S} == {c: "linear" for c in LAGS_S}
    assert all(how[c]["reason"] for c in LAGS_S), how
    np.testing.assert_allclose(table["front_kpa"], np.interp(table["t_s"], t, sine["front_kpa"]))


def test_load_actuation_gives_the_force_of_the_1khz_inputs(tmp_path):
    inputs = Table1Gait(**SAMPLE_GAIT).inputs(15.0, 0.001)
    log = _log(inputs.pressures_kpa, 100.0)
    log.to_csv(tmp_path / "log.csv", index=False)
    n = inputs.fa_n.size
    lag = load_actuation(tmp_path / "log.csv", 15.0)
    linear = load_actuation(tmp_path / "log.csv", 15.0, pressure_interpolation="linear")
    assert lag.description["pressure_interpolation"]["central_kpa"]["interpolation"] == "lag"
    assert np.abs(lag.fa_n[:n] - inputs.fa_n).max() < 1e-3  # N
    assert np.abs(linear.fa_n[:n] - inputs.fa_n).max() > 0.01
    assert np.array_equal(lag.inflated[:n], inputs.inflated)


def test_a_log_rounded_to_a_tenth_of_a_kpa_is_filled_as_a_lag(truth):
    # Rounded, most second differences are exactly 0: the noise is the rounding's, 0.1 / sqrt(12) kPa.
    log = _log(truth, 100.0, jitter_s=0.001)
    log[list(LAGS_S)] = log[list(LAGS_S)].round(1)
    table, how = rebuild_pressures(log, 0.001)
    for column, tau in LAGS_S.items():
        assert how[column]["interpolation"] == "lag", (column, how[column])
        assert how[column]["tau_s"] == pytest.approx(tau, rel=0.05)
        error = np.abs(table[column].to_numpy() - truth[column].to_numpy()[:table.shape[0]]).max()
        # Measured 0.013-0.027 kPa; drawn straight (before) it was 0.06-0.09.
        assert error < 0.05, (column, error)


def _stepped_lag_log(tau_s: float, rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Samples of an exact first-order lag ``tau_s`` of a square-wave reference (computed on a 0.1 ms grid)."""
    fine = np.arange(0.0, 10.0, 1e-4)
    reference = np.where(np.sin(2 * np.pi * 0.37 * fine + 0.3) > 0, 10.0, 2.0)
    decay = np.exp(-1e-4 / tau_s)
    p = reference[0] + lfilter([0.0, 1.0 - decay], [1.0, -decay], reference - reference[0])
    t = np.arange(0.0, 9.99, 1.0 / rate_hz)
    return t, np.interp(t, fine, p)


def test_a_lag_at_the_grids_lower_edge_is_drawn_straight_and_said_so():
    # tau = h / 2 at 100 Hz: the criterion's best is the grid's first point, the lag may be shorter still.
    edge = estimate_pressure_lag(*_stepped_lag_log(0.005))
    assert edge.tau_s is None and "lower edge" in edge.reason, edge
    inside = estimate_pressure_lag(*_stepped_lag_log(0.02))
    assert inside.reason is None and inside.tau_s == pytest.approx(0.02, rel=0.01), inside


@pytest.mark.parametrize("times", [[0.0, 0.01, 0.01, 0.03], [0.0]], ids=["repeated time", "one row"])
def test_a_log_that_linear_refuses_is_refused_by_lag_too(tmp_path, times):
    t = np.array(times)
    pd.DataFrame({"t_s": t, **{c: 1.0 + t for c in LAGS_S}}).to_csv(tmp_path / "log.csv", index=False)
    for interpolation in ("lag", "linear"):
        with pytest.raises(InputError, match="pressure times must have >= 2 increasing samples"):
            load_actuation(tmp_path / "log.csv", 1.0, pressure_interpolation=interpolation)


def test_lagged_interpolation_refuses_what_it_cannot_fill():
    with pytest.raises(InputError, match="pressure times must have >= 2 increasing samples"):
        lagged_interpolation(np.array([0.0]), np.array([1.0]), np.linspace(0, 1, 5), 0.1)
    with pytest.raises(InputError, match="`p_kpa` has missing values"):
        lagged_interpolation(np.array([0.0, 0.1]), np.array([1.0, np.nan]), np.linspace(0, 1, 5), 0.1)
    with pytest.raises(InputError, match="`tau_s` must be positive"):
        lagged_interpolation(np.array([0.0, 0.1]), np.array([1.0, 2.0]), np.linspace(0, 1, 5), 0.0)
