"""Intervals of the fit for residuals correlated over frames (wormtrack.fit.noise), and the time offset's interval.

Ground truth: AR(1) noise of known coefficient, on a straight line (where the variance of
the estimates is known in closed form and by Monte Carlo) and on simulator-made records of
known parameters.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from wormtrack.fit import FitOptions, fit_model, sample_trajectory
from wormtrack.fit.intervals import CHI2_95_1DOF, envelope_range, uncertainty
from wormtrack.fit.noise import ResidualBlocks, ResidualNoise, correlated_middle, estimate_residual_noise
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.simulate import simulate

TRUTH = {"k": 260.0, "c": 1.8, "mu_s_high": 0.7, "mu_s_low": 0.16}
# Started at the truth, the search can be short: these tests are about the intervals.
SHORT = FitOptions(n_global=8, cma_generations=4, restarts=0, alternations=0, path_steps=0, n_guard=0, n_scan=0,
                   n_surface=0, max_nfev=10)


def _ar1(n: int, rho: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Stationary AR(1) noise of marginal standard deviation ``sigma``."""
    e = np.empty(n)
    e[0] = rng.normal(0.0, sigma)
    innovations = rng.normal(0.0, sigma * np.sqrt(1 - rho**2), n)
    for i in range(1, n):
        e[i] = rho * e[i - 1] + innovations[i]
    return e


def _one_series(n: int, segments: int = 1) -> ResidualBlocks:
    return ResidualBlocks(np.zeros(n, dtype=int), np.repeat(np.arange(segments), n // segments), np.arange(n))


def test_correlated_middle_of_a_mean_is_the_ar1_sum():
    n, rho = 200, 0.7
    acf = np.zeros((2, n))
    acf[:, :] = rho ** np.arange(n)
    noise = ResidualNoise(1.0, acf, (rho, rho), (n, 0), (0.0, 0.0))
    middle = correlated_middle(np.ones((n, 1)), np.ones(n), np.ones(n, dtype=bool), _one_series(n), noise)
    exact = n + 2 * sum((n - k) * rho**k for k in range(1, n))
    assert middle[0, 0] == pytest.approx(exact, rel=1e-9)
    # No correlation: the Gauss-Newton J^T W J.
    white = ResidualNoise(1.0, np.eye(2, n), (0.0, 0.0), (n, 0), (n, 0))
    weight = np.linspace(0.5, 1.0, n)
    jac = np.column_stack([np.ones(n), np.arange(n)])
    np.testing.assert_allclose(correlated_middle(jac, weight, np.ones(n, dtype=bool), _one_series(n), white),
                               jac.T @ (weight[:, None] * jac))


def test_estimated_rho_and_effective_samples():
    rng = np.random.default_rng(11)
    n = 4000
    res = np.concatenate([_ar1(n, 0.8, 1e-4, rng), rng.normal(0.0, 1e-4, n)])
    blocks = ResidualBlocks(np.repeat([0, 1], n), np.tile(np.repeat(np.arange(20), n // 20), 2),
                            np.tile(np.arange(n), 2))
    noise = estimate_residual_noise(res, np.ones(2 * n), np.ones(2 * n, dtype=bool), blocks, 2)
    assert noise.rho[0] == pytest.approx(0.8, abs=0.04)
    assert abs(noise.rho[1]) < 0.05
    # AR(1): n (1 - rho) / (1 + rho) independent samples for a mean.
    assert noise.n_effective[0] == pytest.approx(n * 0.2 / 1.8, rel=0.3)
    assert noise.n_effective[1] == pytest.approx(n, rel=0.1)
    assert noise.sigma_m == pytest.approx(1e-4, rel=0.1)


def test_line_fit_intervals_cover_ar1_noise_at_their_nominal_rate():
    """A straight line under AR(1) noise: the white-noise sigma is too small by about sqrt((1+rho)/(1-rho)),
    the correlated one matches the Monte-Carlo scatter and its 95 % intervals cover about 95 % of the time."""
    rng = np.random.default_rng(3)
    n, rho, runs = 300, 0.8, 200
    t = np.linspace(-1.0, 1.0, n)
    jac = np.column_stack([np.ones(n), t])
    blocks = _one_series(n, segments=3)
    estimates, sigma_white, sigma_correlated = [], [], []
    for _ in range(runs):
        y = 0.5 + 2.0 * t + _ar1(n, rho, 1.0, rng)
        beta, *_ = np.linalg.lstsq(jac, y, rcond=None)
        stats = uncertainty(y - jac @ beta, -jac, np.ones(n, dtype=bool), blocks.segment, "linear", 1.0, blocks)
        estimates.append(beta)
        sigma_white.append(stats["sigma_white"])
        sigma_correlated.append(stats["sigma_correlated"])
    estimates, sigma_white, sigma_correlated = map(np.array, (estimates, sigma_white, sigma_correlated))
    scatter = estimates.std(axis=0)
    assert np.all(np.median(sigma_white, axis=0) < 0.5 * scatter)
    np.testing.assert_allclose(np.median(sigma_correlated, axis=0), scatter, rtol=0.25)
    covered = np.abs(estimates - [0.5, 2.0]) <= 1.96 * sigma_correlated
    assert np.all(covered.mean(axis=0) >= 0.88), covered.mean(axis=0)


def test_envelope_range_of_smooth_toothed_and_one_sided_scans():
    """Known scans: a parabola (the likelihood-ratio range, no teeth), the same with teeth of known depth every
    other point (the floor's range at that depth), a floor flat above a wall (anchors that hold: from the wall
    to the end), and a robust loss bending over far out (no tooth)."""
    x = np.linspace(-8.0, 8.0, 321)
    low, high, depth = envelope_range(x, x**2, CHI2_95_1DOF)
    assert depth == pytest.approx(0.0, abs=1e-9)
    assert (low, high) == pytest.approx((-1.95, 1.95), abs=0.03)  # sqrt(3.84) on a grid of 0.05
    teeth = np.where(np.arange(x.size) % 2 == 1, 30.0, 0.0)
    low, high, depth = envelope_range(x, x**2 + teeth, CHI2_95_1DOF)
    assert depth == pytest.approx(30.0, abs=0.1)
    assert (low, high) == pytest.approx((-np.sqrt(33.84), np.sqrt(33.84)), abs=0.06)
    wall = np.where(x < -1.0, 1e4 * (x + 1.0) ** 2, 0.0) + np.where(np.arange(x.size) % 3 == 0, 20.0, 0.0)
    low, high, depth = envelope_range(x[::-1], wall[::-1], CHI2_95_1DOF)  # any order
    assert depth == pytest.approx(20.0, abs=1e-6)
    assert low == pytest.approx(-1.0, abs=0.06) and high == x[-1]
    bent = 5e3 * (1.0 - np.exp(-(x**2) / 4.0))  # concave beyond |x| = sqrt(2): deep above the hull
    low, high, depth = envelope_range(x, bent, CHI2_95_1DOF)
    assert depth < 1.0
    assert (low, high) == pytest.approx((-0.05, 0.05), abs=0.06)
    assert envelope_range(x, np.full(x.size, np.inf), 0.0) is None
    # A point two scans share (a clipped bound) counts once, at its lower cost: no tooth from it.
    low, high, depth = envelope_range(np.array([0.0, 0.0, 1.0]), np.array([5.0, 0.0, 5.0]), CHI2_95_1DOF)
    assert depth == pytest.approx(0.0) and (low, high) == (0.0, 0.0)


@pytest.fixture(scope="module")
def white_and_correlated_fits():
    """The same 24 s record with white and with AR(1) (rho 0.8) noise of 0.2 mm; inputs that end with the video."""
    params = RobotParams(**TRUTH)
    inputs = Table1Gait().inputs(24.0, params.ts)
    run = simulate(params, inputs, catch_sign_change=True)
    fits = {}
    for rho in (0.0, 0.8):
        rng = np.random.default_rng(5)
        video = sample_trajectory(run.time, run.states, duration_s=24.0)
        for column in ("back_x_m", "front_x_m"):
            video[column] += _ar1(len(video), rho, 2e-4, rng)
        fits[rho] = fit_model(video, inputs, initial=TRUTH, options=SHORT)
    return fits


@pytest.mark.slow
def test_correlated_noise_is_measured_and_widens_the_intervals(white_and_correlated_fits):
    white, correlated = white_and_correlated_fits[0.0], white_and_correlated_fits[0.8]
    assert max(abs(r) for r in white.residual_noise.rho) < 0.15
    assert all(abs(r - 0.8) < 0.1 for r in correlated.residual_noise.rho)
    assert sum(correlated.residual_noise.n_effective) < 0.3 * sum(white.residual_noise.n_effective)
    assert white.interval_parts["kappa_lr"] < 1.2
    assert correlated.interval_parts["kappa_lr"] > 2.0
    for name, value in TRUTH.items():
        (lo_w, hi_w), (lo_c, hi_c) = white.ci95[name], correlated.ci95[name]
        assert hi_c - lo_c > 1.3 * (hi_w - lo_w), name
        assert lo_c <= value <= hi_c, (name, correlated.values[name], (lo_c, hi_c))
    assert correlated.to_dict()["residual_noise"]["rho"] == list(correlated.residual_noise.rho)


@pytest.mark.slow
def test_time_offset_interval_contains_its_estimate_when_the_inputs_end_with_the_video(white_and_correlated_fits):
    for fit in white_and_correlated_fits.values():
        low, high = fit.time_offset_ci95_s
        assert low < fit.time_offset_s < high
        assert low <= 0.0 <= high
        assert "lies on an end of the range" not in fit.message


def _bench_fit():
    """benchmarks/bench_fit.py as a module."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        import bench_fit
    finally:
        sys.path.pop(0)
    return bench_fit


def _short_case(case: dict) -> dict:
    """A short fit started at the truth, recorded as bench_fit's coverage cases are."""
    bench_fit = _bench_fit()
    video, inputs = bench_fit.experiment(case["duration_s"], case["seed"])
    fit = fit_model(video, inputs, initial=TRUTH, options=SHORT)
    return {**case, **bench_fit.fit_record(fit, TRUTH, offset_truth_s=0.25)}


@pytest.mark.slow
def test_bench_coverage_on_a_local_dask_cluster():
    """``bench_fit.py --scheduler``: the fits run on a Dask cluster (the report's dask_map) and come back."""
    distributed = pytest.importorskip("distributed")
    cases = [{"set": "A", "duration_s": 12.0, "seed": 1}, {"set": "A", "duration_s": -1.0, "seed": 2}]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=":0") as cluster:
        runs = _bench_fit().run_cases(_short_case, cases, cluster.scheduler_address)
    assert [r["seed"] for r in runs] == [1]  # the broken case is reported, not raised
    run = runs[0]
    assert set(run["accuracy"]) == set(TRUTH)
    assert all(a["covers"] for a in run["accuracy"].values()), run["accuracy"]
    assert run["offset_covers"] and run["offset_inside"]
