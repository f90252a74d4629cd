"""Tests of wormtrack.fit against simulator-made experiments with known parameters."""

from __future__ import annotations

import json
from pathlib import Path
import math
import sys

import numpy as np
import pandas as pd
import pytest

from conftest import SAMPLES
from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.fit import FitOptions, find_rests, fit_model, load_actuation, load_trajectory, sample_trajectory
from wormtrack.fit.progress import STAGE_LABELS
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.simulate import SimOptions, simulate

TRUTH = {"k": 260.0, "c": 1.8, "mu_s_high": 0.7, "mu_s_low": 0.16}
# Issue 6: k and c within 5 %, mu_s_high within 3 %, mu_s_low within 10 %.
TOLERANCE = {"k": 0.05, "c": 0.05, "mu_s_high": 0.03, "mu_s_low": 0.10}
# A lighter search for the tests that check behaviour rather than accuracy.
QUICK = FitOptions(n_global=64, cma_generations=30, restarts=0, alternations=0, n_surface=60, surface_rounds=2, n_scan=7)


def _experiment(duration_s, rng, *, truth=TRUTH, offset_s=0.0, noise_m=2e-4):
    params = RobotParams(**truth)
    inputs = Table1Gait().inputs(duration_s + 3.0, params.ts)
    run = simulate(params, inputs, catch_sign_change=True)
    video = sample_trajectory(run.time, run.states, duration_s=duration_s, noise_m=noise_m, rng=rng,
                              time_offset_s=offset_s)
    return video, inputs


def _start(factor_signs):
    return {name: TRUTH[name] * (1 + 0.3 * s) for name, s in zip(TRUTH, factor_signs)}


@pytest.fixture(scope="module")
def main_fit():
    """24 s table-1 experiment, 0.2 mm noise, a 0.25 s video/actuation offset, NaN frames and outliers."""
    rng = np.random.default_rng(20190418)
    video, inputs = _experiment(24.0, rng, offset_s=0.25)
    drop = rng.choice(len(video), size=len(video) // 50, replace=False)
    video.loc[drop, "front_x_m"] = np.nan
    spikes = rng.choice(len(video), size=5, replace=False)
    video.loc[spikes, "back_x_m"] += 0.005
    result = fit_model(video, inputs, initial=_start((1, -1, -1, 1)))
    return result


# A second parameter set (stiffer, less damped, other friction), another seed and start.
OTHER_TRUTH = {"k": 320.0, "c": 1.0, "mu_s_high": 0.55, "mu_s_low": 0.2}


@pytest.fixture(scope="module")
def other_fit():
    video, inputs = _experiment(18.0, np.random.default_rng(301), truth=OTHER_TRUTH, offset_s=-0.4)
    start = {name: v * f for (name, v), f in zip(OTHER_TRUTH.items(), (0.7, 1.3, 1.3, 0.7))}
    return fit_model(video, inputs, initial=start)


def _assert_never_confidently_wrong(result, truth):
    """Issue 6: each parameter within its tolerance, or an interval covering the truth and the flag down."""
    for name, value in truth.items():
        error = result.values[name] / value - 1
        low, high = result.ci95[name]
        within = abs(error) <= TOLERANCE[name]
        honest = low <= value <= high and not result.identifiable[name]
        assert within or honest, (name, f"error {100 * error:+.2f} %", (low, high), result.identifiable[name])
        # What the flag promises: an identifiable parameter's interval lies within its tolerance.
        if result.identifiable[name]:
            assert max(high - result.values[name], result.values[name] - low) <= TOLERANCE[name] * result.values[name]
        else:
            assert result.not_identifiable_because[name]


@pytest.mark.slow
def test_fit_is_never_confidently_wrong(main_fit):
    _assert_never_confidently_wrong(main_fit, TRUTH)
    # k, which every stroke pins down, is measured, not just bounded; mu_s_high, flagged or not, is on target.
    assert main_fit.identifiable["k"]
    assert abs(main_fit.values["mu_s_high"] / TRUTH["mu_s_high"] - 1) <= TOLERANCE["mu_s_high"]


@pytest.mark.slow
def test_fit_is_never_confidently_wrong_other_parameters(other_fit):
    _assert_never_confidently_wrong(other_fit, OTHER_TRUTH)
    assert abs(other_fit.time_offset_s + 0.4) < 0.005


@pytest.mark.slow
def test_fit_on_a_slope():
    """A 5 degree incline (forward uphill), fixed in the model: the same parameters, never confidently wrong."""
    truth = dict(TRUTH, incline_deg=5.0)
    params = RobotParams(**truth)
    inputs = Table1Gait().inputs(21.0, params.ts)
    run = simulate(params, inputs, catch_sign_change=True)
    video = sample_trajectory(run.time, run.states, duration_s=18.0, noise_m=2e-4, rng=np.random.default_rng(7),
                              time_offset_s=0.1)
    result = fit_model(video, inputs, fixed=RobotParams(incline_deg=5.0), initial=_start((1, -1, -1, 1)))
    _assert_never_confidently_wrong(result, TRUTH)
    assert result.identifiable["k"]
    # Ignoring the slope is a wrong model: it fits worse.
    level = fit_model(video, inputs, initial=_start((1, -1, -1, 1)), options=QUICK)
    assert level.residual_rms_m > 1.2 * result.residual_rms_m


@pytest.mark.slow
def test_fit_estimates_time_offset_and_fits_to_the_noise(main_fit):
    assert main_fit.success
    assert abs(main_fit.time_offset_s - 0.25) < 0.005
    # Residuals of a right model are the measurement noise (0.2 mm), outliers aside.
    assert 1.5e-4 < main_fit.noise_sigma_m < 2.5e-4
    assert main_fit.residual_rms_m < 3 * main_fit.noise_sigma_m
    assert main_fit.n_segments >= 2 * 8 - 1  # at least two rests per 3 s stride
    # The fitted rests stay where the casings were measured at rest (a rest the cost is flat in must not drift).
    measured = main_fit.measured
    near = [np.abs(measured["t_s"] - t0) <= 0.1 for t0 in main_fit.segments["t_start_s"]]  # spikes aside: medians
    for casing in ("back", "front"):
        at_cuts = np.array([np.nanmedian(measured.loc[m, f"{casing}_x_m"]) for m in near])
        gap = np.abs(main_fit.segments[f"{casing}_x0_m"].to_numpy() - at_cuts)
        assert np.max(gap) < 1e-3, casing
    sim = main_fit.simulated
    assert list(sim.columns) == ["t_s", "back_x_m", "front_x_m"]
    assert len(sim) == len(main_fit.measured)
    corr = np.asarray(main_fit.correlation)
    assert corr.shape == (4, 4) and np.allclose(np.diag(corr), 1.0)
    record = json.loads(json.dumps(main_fit.to_dict(), default=float))
    assert set(record["values"]) == set(TRUTH) and set(record["ci95"]) == set(TRUTH)


@pytest.mark.slow
def test_fit_plot(main_fit):
    fig = main_fit.plot()
    assert len(fig.axes) == 2


@pytest.mark.slow
def test_anchor_that_never_slips_leaves_mu_s_high_unidentified(rng):
    # mu_s_high = 15 holds against 29 N, more than the 18.6 N the actuator can push with: the anchors never
    # slip, so the data hold only a lower bound on mu_s_high (about fa / (m g) = 9.5).
    truth = {**TRUTH, "mu_s_high": 15.0}
    video, inputs = _experiment(12.0, rng, truth=truth)
    start = {"k": 230.0, "c": 1.6, "mu_s_high": 12.0, "mu_s_low": 0.14}
    stages = []
    result = fit_model(video, inputs, initial=start, bounds={"mu_s_high": (0.05, 50.0)}, options=QUICK,
                       progress=lambda *stage: stages.append(stage))
    # Progress is reported once per stage, in order, with growing times and simulation counts.
    assert [s[0] for s in stages][:3] == ["setup", "global", "local"] and stages[-1][0] == "surface"
    assert all(a[1] <= b[1] and a[2] <= b[2] for a, b in zip(stages, stages[1:]))
    low, high = result.ci95["mu_s_high"]
    assert not result.identifiable["mu_s_high"]
    assert any(word in result.not_identifiable_because["mu_s_high"] for word in ("bound", "wider", "flat"))
    assert low <= 15.0 <= high
    assert high / low > 2
    assert abs(result.values["k"] / 260 - 1) < 0.05  # the stroke still gives k


def test_find_rests_on_steps():
    t = np.arange(120) / 30
    x = np.where(t < 1.0, 0.0, np.where(t < 2.5, 0.02, 0.05))
    rests, noise = find_rests(pd.DataFrame({"t_s": t, "back_x_m": x, "front_x_m": 0.5 * x}))
    assert len(rests) == 3
    assert np.allclose(rests["back_x_m"], [0.0, 0.02, 0.05])
    assert rests["t_first_s"].iloc[1] > 1.0 and rests["t_last_s"].iloc[1] < 2.5
    assert noise == 0.0


def test_sample_trajectory_offset_convention():
    t = np.arange(0, 10.0, 0.001)
    states = np.column_stack([t, 2 * t])
    video = sample_trajectory(t, states, fps=30, duration_s=5.0, time_offset_s=0.5)
    assert np.allclose(video["back_x_m"], video["t_s"] + 0.5)


def test_load_trajectory_marks_failed_detections(tmp_path):
    table = pd.DataFrame({"frame": [0, 1, 2], "t_s": [0.0, 1 / 30, 2 / 30], "back_x_m": [0.0, 0.1, 0.2],
                          "front_x_m": [0.1, 0.2, 0.3], "cm_x_m": [0.05, 0.15, 0.25],
                          "back_ok": [True, False, True], "front_ok": [1, 1, 0]})
    (tmp_path / "run").mkdir()
    table.to_csv(tmp_path / "run" / "trajectory.csv", index=False)
    loaded = load_trajectory(tmp_path / "run")
    assert list(loaded.columns) == ["t_s", "back_x_m", "front_x_m"]
    assert np.isnan(loaded["back_x_m"][1]) and np.isnan(loaded["front_x_m"][2])
    assert loaded["back_x_m"][2] == 0.2


def test_pressure_log_gives_the_gait_inputs(tmp_path):
    gait = Table1Gait()
    inputs = gait.inputs(12.0)
    log = inputs.pressures_kpa[["t_s", "front_kpa", "central_kpa", "back_kpa"]].iloc[::10]
    log.to_csv(tmp_path / "pressures.csv", index=False)
    loaded = load_actuation(tmp_path / "pressures.csv", 12.0)
    n = min(len(loaded.t_s), len(inputs.t_s)) - 20
    # fa = p_central * sa (eq. 1), anchors at half their threshold: the same as the gait's own.
    # (a log every 10 ms, interpolated, misses the kinks of the pressure lag by up to half a newton)
    assert np.abs(loaded.fa_n[:n] - inputs.fa_n[:n]).max() < 0.6
    assert np.abs(loaded.fa_n[:n] - inputs.fa_n[:n]).mean() < 0.02
    assert np.mean(loaded.inflated[:n] == inputs.inflated[:n]) > 0.99


def test_gait_toml_inputs(tmp_path):
    (tmp_path / "gait.toml").write_text('direction = "forward"\nprotrusion_s = 1.2\nstance_s = 1.8\nlag_s = 0.1\n'
                                        "[pressures]\nfront = 8.6\ncentral = 19.3\nback = 7.6\n")
    loaded = load_actuation(tmp_path / "gait.toml", 9.0, switch_fraction=0.6)
    expected = Table1Gait(switch_fraction=0.6).inputs(9.0)
    assert np.allclose(loaded.fa_n, expected.fa_n) and np.array_equal(loaded.inflated, expected.inflated)


@pytest.fixture(scope="module")
def short_case():
    video, inputs = _experiment(12.0, np.random.default_rng(7))
    return video, inputs


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"free": ("k", "stiffness")}, "unknown free parameter 'stiffness'"),
        ({"bounds": {"k": (500.0, 100.0)}}, "bounds of 'k'"),
        ({"bounds": {"c": (-1.0, 5.0)}}, "bounds of 'c'"),
        ({"bounds": {"mu_k_ratio": (0.5, 1.5)}, "free": ("k", "mu_k_ratio")}, "cannot exceed 1"),
        ({"initial": {"k": 1e6}}, "outside its bounds"),
        ({"time_offset": 5.0}, "shorter than the trajectory"),
    ],
)
def test_bad_arguments(short_case, kwargs, message):
    video, inputs = short_case
    with pytest.raises(InputError, match=message):
        fit_model(video, inputs, **kwargs)


def test_inputs_shorter_than_trajectory(short_case):
    video, _ = short_case
    with pytest.raises(InputError, match="shorter than the trajectory"):
        fit_model(video, Table1Gait().inputs(6.0), options=QUICK)


def test_too_few_strides(short_case):
    video, inputs = short_case
    with pytest.raises(InputError, match="too few strides"):
        fit_model(video[video["t_s"] < 3.2], inputs, options=QUICK)


def test_no_rest(short_case):
    _, inputs = short_case
    t = np.arange(300) / 30
    moving = pd.DataFrame({"t_s": t, "back_x_m": 0.01 * t, "front_x_m": 0.01 * t + 0.001 * np.sin(t)})
    with pytest.raises(InputError, match="no moment with both casings at rest"):
        fit_model(moving, inputs)


def test_progress_lines_name_every_stage(short_case, capsys):
    video, inputs = short_case
    options = FitOptions(n_global=16, cma_generations=3, restarts=0, alternations=0, path_steps=1, path_rounds=1,
                         guard_nfev=2, max_nfev=2, n_surface=20, surface_rounds=1, n_scan=3)
    fit_model(video, inputs, free=("k",), time_offset=0.0, options=options)
    assert capsys.readouterr().err == ""  # off by default
    fit_model(video, inputs, free=("k",), time_offset=0.0, options=options, progress=True)
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(" done at ")[0] for line in lines] == [f"fit: {STAGE_LABELS[s]}" for s in (
        "setup", "global", "local", "joint", "path", "guard", "polish", "scans", "surface")]
    with pytest.raises(InputError, match="`progress`"):
        fit_model(video, inputs, free=("k",), time_offset=0.0, options=options, progress="yes")


def test_pressure_log_lacking_a_column(tmp_path):
    pd.DataFrame({"t_s": [0.0, 1.0], "front_kpa": [0.0, 1.0], "back_kpa": [0.0, 1.0]}).to_csv(tmp_path / "p.csv", index=False)
    with pytest.raises(InputError, match="central_kpa"):
        load_actuation(tmp_path / "p.csv", 1.0)


@pytest.mark.slow
def test_cli_fit_writes_outputs(tmp_path, short_case, capsys, monkeypatch):
    video, _ = short_case
    video.to_csv(tmp_path / "trajectory.csv", index=False)
    (tmp_path / "gait.toml").write_text('direction = "forward"\n')
    out = tmp_path / "out"
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # a terminal: one progress line per stage
    code = main(["fit", str(tmp_path / "trajectory.csv"), "--inputs", str(tmp_path / "gait.toml"), "--out", str(out),
                 "--free", "k,mu_s_high", "--fix", "c=1.8,mu_s_low=0.16", "--init", "k=200,mu_s_high=0.9",
                 "--time-offset-s", "0", "--max-rel-ci", "mu_s_high=0.2"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert [line for line in err.splitlines() if line.startswith("fit: ")][-1].startswith(
        f"fit: {STAGE_LABELS['surface']} done at ")
    record = json.loads((out / "fit.json").read_text())
    assert record["provenance"]["settings"]["options"]["max_rel_ci"] == {"k": 0.05, "c": 0.05, "mu_s_high": 0.2,
                                                                         "front_mu_s_high": 0.03}
    assert set(record["values"]) == {"k", "mu_s_high"}
    assert abs(record["values"]["k"] / 260 - 1) < 0.05
    lo, hi = record["ci95"]["k"]
    assert lo <= 260 <= hi
    assert record["provenance"]["inputs"]["trajectory"]["sha256"]
    assert {"residual_rms_m", "time_offset_s", "n_simulations", "seconds", "identifiable", "correlation"} <= set(record)
    simulated = pd.read_csv(out / "fit.csv")
    assert list(simulated.columns) == ["t_s", "back_x_m", "front_x_m"]
    assert (out / "fit.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--free", "k,bogus"], "unknown free parameter 'bogus'"),
        (["--fix", "mass=3"], "unknown parameter 'mass'"),
        (["--fix", "k=200"], "'k' is both free and fixed"),
        (["--bounds", "k=300:100"], "bounds of 'k'"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, short_case, capsys, extra, message):
    video, _ = short_case
    video.to_csv(tmp_path / "trajectory.csv", index=False)
    (tmp_path / "gait.toml").write_text('direction = "forward"\n')
    code = main(["fit", str(tmp_path / "trajectory.csv"), "--inputs", str(tmp_path / "gait.toml"),
                 "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("wormtrack: error:") and message in err and err.count("\n") == 1


def test_cli_quiet_and_no_terminal_print_no_progress(tmp_path, short_case, capsys, monkeypatch):
    """--quiet on a terminal, and no terminal: fit_model is asked for no progress."""
    import wormtrack.fit

    asked = []

    def fake_fit(*args, progress, **kwargs):
        asked.append(progress)
        raise InputError("stopped here")

    monkeypatch.setattr(wormtrack.fit, "fit_model", fake_fit)
    video, _ = short_case
    video.to_csv(tmp_path / "trajectory.csv", index=False)
    (tmp_path / "gait.toml").write_text('direction = "forward"\n')
    argv = ["fit", str(tmp_path / "trajectory.csv"), "--inputs", str(tmp_path / "gait.toml"), "--out", str(tmp_path)]
    for terminal, extra in ((True, ["--quiet"]), (False, []), (True, [])):
        monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
        assert main(argv + extra) == 2
    assert asked == [False, False, True]
    assert "fit: " not in capsys.readouterr().err


def test_cli_missing_pressure_column(tmp_path, short_case, capsys):
    video, _ = short_case
    video.to_csv(tmp_path / "trajectory.csv", index=False)
    pd.DataFrame({"t_s": [0.0, 20.0], "front_kpa": [0.0, 0.0], "back_kpa": [0.0, 0.0]}).to_csv(tmp_path / "p.csv", index=False)
    code = main(["fit", str(tmp_path / "trajectory.csv"), "--inputs", str(tmp_path / "p.csv"), "--out", str(tmp_path / "o")])
    assert code == 2 and "central_kpa" in capsys.readouterr().err


def test_fit_options_validation():
    with pytest.raises(InputError, match="fd_step"):
        FitOptions(fd_step=0.0)
    with pytest.raises(InputError, match="offset_range_s"):
        FitOptions(offset_range_s=(1.0, -1.0))
    with pytest.raises(InputError, match="max_abs_correlation"):
        FitOptions(max_abs_correlation=1.5)
    with pytest.raises(InputError, match="n_guard.*guard_nfev"):
        FitOptions(n_guard=-1, guard_nfev=0)
    with pytest.raises(InputError, match="path_steps.*path_step.*path_nfev.*path_rounds"):
        FitOptions(path_steps=-1, path_step=0.0, path_nfev=0, path_rounds=0)
    with pytest.raises(InputError, match="unknown parameter 'q'.*'k' must be positive"):
        FitOptions(max_rel_ci={"q": 0.1, "k": -1})
    with pytest.raises(InputError, match="cma_stall_generations.*cma_stall_chi2"):
        FitOptions(cma_stall_generations=-1, cma_stall_chi2=-0.5)


def _rugged_bowl(points):
    """A quadratic bowl at (1, -2, 0.5) with steps on it, as stick/slip events put in the fit's cost."""
    points = np.asarray(points, dtype=float)
    centre = np.array([1.0, -2.0, 0.5])
    return np.sum((points - centre) ** 2, axis=1) * 1e4 + np.floor(points[:, 0] * 50) % 2


def test_cma_es_stops_when_its_best_stalls():
    """The stall rule ends the search once the best cost stops falling, near the optimum, and saves generations."""
    from wormtrack.fit.search import cma_es

    z0, scale, lo, hi = np.zeros(3), np.ones(3), np.full(3, -5.0), np.full(3, 5.0)
    _, cost_full, full = cma_es(_rugged_bowl, z0, scale, lo, hi, population=12, generations=100, sigma0=1.0,
                                tol=0.0, seed=3)
    z, cost, stalled = cma_es(_rugged_bowl, z0, scale, lo, hi, population=12, generations=100, sigma0=1.0,
                              tol=0.0, stall_generations=10, stall_cost=1.0, seed=3)
    assert len(full) == 100 and len(stalled) < 50  # no rule: every generation; with it: stopped early
    bests = np.minimum.accumulate([c.min() for _, c in stalled])
    assert bests[-11] - bests[-1] < 1.0  # the rule as stated: less than stall_cost over the last 10
    assert np.all(bests[:-11] - bests[10:-1] >= 1.0)  # and not before
    assert cost - cost_full < 1.0 and np.allclose(z, [1.0, -2.0, 0.5], atol=0.01)


@pytest.mark.slow
def test_guard_optima_lie_inside_the_intervals(main_fit):
    """Every second optimum of the guard as good as the fit (chi-square threshold) is inside the ci95."""
    parts = main_fit.interval_parts
    assert "guard" in [stage for stage, _, _ in parts["stages"]]
    assert len(parts["alternatives"]) >= 1
    for alt in parts["alternatives"]:
        assert alt["delta_chi2"] >= 0  # a better one would have been adopted
        if alt["delta_chi2"] <= parts["chi2_threshold_alternatives"]:
            for name, z in zip(parts["names"], alt["z"]):
                if name in main_fit.ci95:
                    low, high = main_fit.ci95[name]
                    assert low * (1 - 1e-9) <= math.exp(z) <= high * (1 + 1e-9), name


def test_identifiable_rule():
    from wormtrack.fit.intervals import why_not_identifiable

    free = ("k", "c")
    corr = np.array([[1.0, 0.5], [0.5, 1.0]])
    bounds = (np.log(5.0), np.log(20000.0))

    def why(low, high, *, corr=corr, fits=True, sigma=0.01, options=FitOptions(max_rel_ci=0.10)):
        return why_not_identifiable(0, free, {"k": 100.0, "c": 1.0}, {"k": (low, high), "c": (0.9, 1.1)}, sigma,
                                     bounds, (np.log(low), np.log(high)), corr, fits, options)

    # By default each parameter is held to issue 6's tolerance of it: 5 % for k.
    assert "wider than +-5 %" in why(96.0, 106.0, options=FitOptions())
    assert why(96.0, 104.0, options=FitOptions()) == ""
    assert "wider than +-20 %" in why(70.0, 110.0, options=FitOptions(max_rel_ci={"k": 0.2}))

    assert why(92.0, 109.0) == ""  # +-10 % at most: a measurement
    assert "wider than +-10 %" in why(92.0, 111.0)  # asymmetric intervals count by their wider side
    assert "search bound" in why(5.0, 109.0)
    assert "flat direction" in why(92.0, 109.0, sigma=np.inf)
    assert "does not explain" in why(92.0, 109.0, fits=False)
    assert "correlation +0.995 with c" in why(92.0, 109.0, corr=np.array([[1.0, 0.995], [0.995, 1.0]]))


@pytest.mark.slow
def test_track_then_fit_rendered_video(tmp_path):
    """Rendered sample (HDPE, anchors that hold) -> wormtrack analyze -> fit: k within 10 %, honest intervals."""
    meta = json.loads((SAMPLES / "hdpe_forward.json").read_text())
    model = meta["model"]
    out = tmp_path / "analysis"
    assert main(["analyze", str(SAMPLES / "hdpe_forward.mp4"), "--out", str(out), "--no-progress"]) == 0
    trajectory = load_trajectory(out)
    inputs = load_actuation(SAMPLES / "hdpe_forward_pressures.csv", 30.0)
    fixed = RobotParams(m1=model["m1"], m2=model["m2"], mu_k_ratio=model["mu_k_ratio"])
    free = ("k", "c", "mu_s_high", "mu_s_low")  # the sample's anchors share one friction pair
    start = {name: model[name] * f for name, f in zip(free, (1.3, 0.7, 1.3, 0.7))}
    # Fitted with the simulator options the renderer used.
    options = FitOptions(simulation=SimOptions(**meta["simulation"]), n_surface=80, restarts=0, alternations=0)
    result = fit_model(trajectory, inputs, free=free, fixed=fixed, initial=start, options=options)
    assert result.success, result.message
    assert abs(result.values["k"] / model["k"] - 1) < 0.10, (result.values["k"], model["k"])
    # Anchors that hold show mu_s_high only as a lower bound: its interval must say so by covering the
    # truth, and every interval flagged identifiable must cover the truth too.
    low, high = result.ci95["mu_s_high"]
    assert low <= model["mu_s_high"] <= high, (result.values["mu_s_high"], (low, high))
    for name in free:
        if result.identifiable[name]:
            low, high = result.ci95[name]
            assert low <= model[name] <= high, (name, result.values[name], (low, high), model[name])


def test_cli_records_how_the_sample_log_was_filled():
    # The sample's valves: anchors 0.1 s and 0.3 s, central 0.5 s (wormtrack.synth.robot); fit.json records the lags.
    from wormtrack.cli.fit import _how_filled

    sample = Path(__file__).resolve().parents[1] / "datasets" / "samples" / "hdpe_forward_pressures.mcap"
    inputs = load_actuation(sample, 1.0)
    filled = _how_filled(inputs.description["pressure_interpolation"])
    assert {name: how["interpolation"] for name, how in filled.items()} == dict.fromkeys(
        ("front_kpa", "central_kpa", "back_kpa"), "lag")
    taus = {name: how["tau_s"] for name, how in filled.items()}
    assert taus == pytest.approx({"front_kpa": 0.3, "central_kpa": 0.5, "back_kpa": 0.1}, abs=0.01)
    json.dumps(filled)  # plain numbers
