"""Benchmark of ``fit_model``: a 4-parameter fit of a 60 s table-1 experiment (target <= 5 s, issue 17).

The experiment is simulator-made (k = 260 N/m, c = 1.8 N s/m, mu_s_high = 0.7,
mu_s_low = 0.16), sampled at 30 fps with 0.2 mm Gaussian noise and a 0.25 s offset
between video and actuation; the fit starts 30 % off. Prints the wall time, the
simulations run, their rate against one plain ``simulate`` of the whole record
(the baseline, measured in the same run), and the accuracy and intervals achieved.

``--coverage N`` repeats the fit on N noise realisations of each parameter set of
``--sets`` (A: the one above, B: the paper's k = 200, c = 1.3, mu_s_high = 1.0,
mu_s_low = 0.13, C: k = 320, c = 1.0, mu_s_high = 0.55, mu_s_low = 0.2) and each
duration of ``--coverage-durations-s``, and reports how often each 95 % interval
covered the truth, the error distribution, how often each parameter was flagged
identifiable, and the fits that break issue 6's rule (error beyond the tolerance
without an interval that covers the truth and a flag saying so). The study's
figures, and what they calibrate, are in ``benchmarks/FIT_STUDY.md``.

``--video-coverage N`` takes the path a user takes: N crawls of each parameter set of
``--video-sets`` (S: the HDPE sample's k = 545, c = 1.3, mu_s_high = 1.0, mu_s_low =
0.13; T: 480, 1.8, 0.9, 0.16; U: 620, 1.0, 1.1, 0.10) are rendered (``wormtrack.synth``, the samples' camera, 1 % flicker, a seed
per video: its textures), tracked (``analyze_video``) and fitted from the pressure
log the render wrote, as README's example does (four parameters,
default start, no sign-change stop); the same table per parameter, and whether the
time offset's estimate lies inside its interval (the truth is 0). ``--video-log-hz`` fits
from a lab-like log instead (that rate, ``--video-log-noise-kpa`` sensor noise,
``--video-log-jitter-ms`` jitter of its sample times) made from the crawl's 1 kHz pressures.

``--scheduler ADDRESS`` runs the fits of both studies on a Dask cluster (the report's
``dask_map``), as ``wormtrack report --scheduler`` does.

    python benchmarks/bench_fit.py [--duration-s 60] [--json FILE] [--coverage N [--sets A,B,C]
                                   [--coverage-durations-s 30,60]] [--video-coverage N [--video-sets S,T,U]
                                   [--video-duration-s 21] [--video-log-hz 50 [--video-log-noise-kpa 0.05]
                                   [--video-log-jitter-ms 2]] [--video-pressure-interpolation lag|linear]
                                   [--video-cache DIR]] [--scheduler tcp://host:8786]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from wormtrack.fit import FitOptions, fit_model, sample_trajectory
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.outputs import save_json, to_jsonable
from wormtrack.simulate import simulate

TRUTH = {"k": 260.0, "c": 1.8, "mu_s_high": 0.7, "mu_s_low": 0.16}
SETS = {
    "A": TRUTH,
    "B": {"k": 200.0, "c": 1.3, "mu_s_high": 1.0, "mu_s_low": 0.13},
    "C": {"k": 320.0, "c": 1.0, "mu_s_high": 0.55, "mu_s_low": 0.2},
}
# Issue 6: k and c within 5 %, mu_s_high within 3 %, mu_s_low within 10 %.
TOLERANCE = {"k": 0.05, "c": 0.05, "mu_s_high": 0.03, "mu_s_low": 0.10, "front_mu_s_high": 0.03}
TARGET_S = 5.0


def experiment(duration_s: float, seed: int, offset_s: float = 0.25, truth: dict[str, float] = TRUTH):
    params = RobotParams(**truth)
    inputs = Table1Gait().inputs(duration_s + 3.0, params.ts)
    run = simulate(params, inputs, catch_sign_change=True)
    video = sample_trajectory(run.time, run.states, duration_s=duration_s, noise_m=2e-4,
                              rng=np.random.default_rng(seed), time_offset_s=offset_s)
    return video, inputs


def start(seed: int, truth: dict[str, float] = TRUTH) -> dict[str, float]:
    signs = np.random.default_rng(seed + 100).choice([-1, 1], len(truth))
    return {name: truth[name] * (1 + 0.3 * s) for name, s in zip(truth, signs)}


def accuracy(result, truth: dict[str, float] = TRUTH) -> dict[str, dict[str, float | bool]]:
    """Per parameter: value, error, interval, whether it covers the truth, the flag, and issue 6's rule."""
    out = {}
    for name, value in truth.items():
        low, high = result.ci95[name]
        error = result.values[name] / value - 1
        covers = bool(low <= value <= high)
        identifiable = bool(result.identifiable[name])
        out[name] = {"value": result.values[name], "error_pct": 100 * error, "ci95": [low, high], "covers": covers,
                     "identifiable": identifiable,
                     "rel_half_width_pct": 100 * max(high - result.values[name], result.values[name] - low)
                     / result.values[name],
                     "breaks_rule": not (abs(error) <= TOLERANCE[name] or (covers and not identifiable))}
    return out


def fit_case(case: dict) -> dict:
    """One fit of the simulated coverage study: ``case`` gives ``set``, ``duration_s`` and ``seed``."""
    truth = SETS[case["set"]]
    video, inputs = experiment(case["duration_s"], case["seed"], truth=truth)
    fit = fit_model(video, inputs, initial=start(case["seed"], truth))
    return {**case, **fit_record(fit, truth, offset_truth_s=0.25)}


def fit_record(fit, truth: dict[str, float], offset_truth_s: float | None = None) -> dict:
    """What a coverage run keeps of a fit: accuracy per parameter, the time offset, the noise, the sigmas."""
    low, high = fit.time_offset_ci95_s or (fit.time_offset_s, fit.time_offset_s)
    parts = fit.interval_parts
    return {"seconds": fit.seconds, "simulations": fit.n_simulations, "accuracy": accuracy(fit, truth),
            "residual_rms_m": fit.residual_rms_m,
            "time_offset_s": fit.time_offset_s, "time_offset_ci95_s": [low, high],
            "offset_inside": bool(low < fit.time_offset_s < high),
            "offset_covers": None if offset_truth_s is None else bool(low <= offset_truth_s <= high),
            "noise": getattr(fit, "residual_noise", None) and fit.residual_noise.to_dict(),
            "interval_parts": to_jsonable({k: parts[k] for k in parts if k not in ("stages", "alternatives")})}


# The video study: rendered crawls (the sample's camera and encoding, 1 % flicker, each seed other
# textures; sensor noise would make H.264 several times slower), tracked by ``analyze`` and fitted as
# README's example does.
VIDEO_FREE = ("k", "c", "mu_s_high", "mu_s_low")  # README's example
# The samples' robot (wormtrack.synth.robot: anchors that hold, table-2 speeds) and two neighbours
# whose anchors hold too (slip 2-4 % of strides of 23-30 mm); mu_s_high then shows only as a bound.
VIDEO_SETS = {
    "S": {"k": 545.0, "c": 1.3, "mu_s_high": 1.0, "mu_s_low": 0.13},  # the HDPE sample's
    "T": {"k": 480.0, "c": 1.8, "mu_s_high": 0.9, "mu_s_low": 0.16},
    "U": {"k": 620.0, "c": 1.0, "mu_s_high": 1.1, "mu_s_low": 0.10},
}


def video_case(case: dict) -> dict:
    """Render a crawl of ``case["set"]`` (seed ``case["seed"]``, ``case["duration_s"]``), analyze it, fit it.

    With ``case["cache"]`` (a folder) the crawl and its analysis are kept in ``cache/SET_SEED_DURATION`` and
    reused from there: the fit can then be re-run without rendering again.
    """
    import tempfile
    from pathlib import Path

    from wormtrack.analyze import analyze_video, save_analysis
    from wormtrack.fit import load_actuation, load_trajectory
    from wormtrack.simulate import SimOptions
    from wormtrack.synth import CameraConfig, RenderConfig, render_experiment, simulate_crawl

    truth = VIDEO_SETS[case["set"]]
    with tempfile.TemporaryDirectory(prefix="wormtrack-video-coverage-") as scratch:
        folder = Path(scratch)
        if case.get("cache"):
            folder = Path(case["cache"]) / f"{case['set']}_{case['seed']}_{case['duration_s']:g}"
            folder.mkdir(parents=True, exist_ok=True)
        video = folder / "crawl.mp4"
        if not (folder / "analysis" / "trajectory.csv").is_file():
            motion = simulate_crawl("hdpe", "forward", case["duration_s"], friction=dict(truth))
            render_experiment(video, motion, CameraConfig(), RenderConfig(flicker=0.01, seed=case["seed"]),
                              progress=False)
            save_analysis(analyze_video(video), folder / "analysis")
        trajectory = load_trajectory(folder / "analysis")
        log = video.with_name("crawl_pressures.mcap")
        if case.get("log_hz"):
            log = lab_pressure_log(Path(scratch) / "lab_pressures.csv", case)
        inputs = load_actuation(log, case["duration_s"] + 3.0,
                                pressure_interpolation=case.get("pressure_interpolation", "lag"))
        # README's example: the sample's simulator settings (no sign-change stop), the default start.
        fit = fit_model(trajectory, inputs, free=VIDEO_FREE,
                        options=FitOptions(simulation=SimOptions(catch_sign_change=False)))
    return {**case, **fit_record(fit, truth, offset_truth_s=0.0),
            "pressure_interpolation": inputs.description.get("pressure_interpolation")}


def lab_pressure_log(path, case: dict):
    """The crawl's pressures as a lab's logger would record them: ``case["log_hz"]`` samples a second whose times
    jitter by up to ``log_jitter_ms`` (uniform), with Gaussian sensor noise ``log_noise_kpa``; written as CSV."""
    import pandas as pd

    from wormtrack.synth.robot import sample_gait
    from wormtrack.synth.scene import SURFACES

    # The same gait the render's crawl ran, on the simulator's 1 kHz grid: the truth the logger samples.
    truth = sample_gait("forward", SURFACES["hdpe"].stride_period_s).inputs(case["duration_s"], 0.001).pressures_kpa
    rng = np.random.default_rng(case["seed"] + 55)
    n = int(np.floor(case["duration_s"] * case["log_hz"])) + 1
    t = np.arange(n) / case["log_hz"]
    t[1:-1] += rng.uniform(-1, 1, n - 2) * case.get("log_jitter_ms", 0.0) * 1e-3
    t = np.sort(np.clip(t, 0.0, case["duration_s"]))
    table = pd.DataFrame({"t_s": t})
    for column in ("front_kpa", "central_kpa", "back_kpa"):
        table[column] = np.interp(t, truth["t_s"], truth[column]) + rng.normal(0, case.get("log_noise_kpa", 0.0), n)
    table.to_csv(path, index=False)
    return path


def run_cases(function, cases: list[dict], scheduler: str | None) -> list[dict]:
    """Every case, here or on the Dask cluster at ``scheduler``, printed as each ends."""
    if scheduler is None:
        done = ((i, function(case), None) for i, case in enumerate(cases))
    else:
        from wormtrack.report.batch import dask_map

        done = dask_map(function, cases, scheduler, name="wormtrack-bench-fit")
    runs = []
    for index, run, error in done:
        case = cases[index]
        label = f"  set {case['set']} {case['duration_s']:.0f} s seed {case['seed']}"
        if error is not None:
            print(f"{label}: FAILED {error}", flush=True)
            continue
        runs.append(run)
        offset = run["time_offset_ci95_s"]
        print(f"{label}: {run['seconds']:.1f} s, " + ", ".join(
            f"{p} {a['error_pct']:+.2f} % ±{a['rel_half_width_pct']:.1f}"
            f"{'' if a['identifiable'] else ' (n.i.)'}{'' if a['covers'] else ' NOT COVERED'}"
            f"{' BREAKS RULE' if a['breaks_rule'] else ''}" for p, a in run["accuracy"].items())
            + f"; offset {run['time_offset_s'] * 1e3:+.2f} ms [{offset[0] * 1e3:+.2f}, {offset[1] * 1e3:+.2f}]"
            + ("" if run["offset_inside"] else " (estimate on an edge)"), flush=True)
    return runs


def coverage_table(runs: list[dict], label: str) -> dict:
    """Coverage, errors, widths and flags per parameter over ``runs``; printed and returned."""
    table = {}
    for p in runs[0]["accuracy"]:
        errors = np.abs([r["accuracy"][p]["error_pct"] for r in runs])
        table[p] = {
            "runs": len(runs),
            "covered": int(sum(r["accuracy"][p]["covers"] for r in runs)),
            "identifiable": int(sum(r["accuracy"][p]["identifiable"] for r in runs)),
            "breaks_rule": int(sum(r["accuracy"][p]["breaks_rule"] for r in runs)),
            "median_abs_error_pct": float(np.median(errors)),
            "p90_abs_error_pct": float(np.percentile(errors, 90)),
            "max_abs_error_pct": float(errors.max()),
            "median_rel_half_width_pct": float(np.median([r["accuracy"][p]["rel_half_width_pct"] for r in runs])),
        }
    inside = sum(r["offset_inside"] for r in runs)
    print(f"coverage over {len(runs)} fits of {label}; time offset estimate inside its interval {inside}/{len(runs)}:")
    print(f"  {'':16s} {'covered':>8s} {'|err| med':>9s} {'p90':>6s} {'max':>6s} {'±CI med':>8s} "
          f"{'flagged':>8s} {'breaks rule':>11s}")
    for p, row in table.items():
        print(f"  {p:16s} {row['covered']:>3d}/{row['runs']:<4d} {row['median_abs_error_pct']:>8.2f}% "
              f"{row['p90_abs_error_pct']:>5.2f}% {row['max_abs_error_pct']:>5.2f}% "
              f"{row['median_rel_half_width_pct']:>7.1f}% {row['identifiable']:>4d}/{row['runs']:<3d} "
              f"{row['breaks_rule']:>7d}")
    return {"parameters": table, "offset_inside": int(inside)}


def coverage(n: int, sets: list[str], durations: list[float], scheduler: str | None = None) -> dict:
    """Fits of n noise realisations per (set, duration); coverage, errors and flags per parameter."""
    cases = [{"set": name, "duration_s": duration, "seed": 1000 * (1 + d_index) + 100 * s_index + i}
             for d_index, duration in enumerate(durations) for s_index, name in enumerate(sets) for i in range(n)]
    runs = run_cases(fit_case, cases, scheduler)
    summary = {f"{d:g}": coverage_table([r for r in runs if r["duration_s"] == d],
                                        f"{d:g} s experiments (sets {','.join(sets)})")
               for d in durations if any(r["duration_s"] == d for r in runs)}
    return {"runs": runs, "summary": summary, "mean_seconds": float(np.mean([r["seconds"] for r in runs]))}


def video_coverage(n: int, sets: list[str], duration_s: float, scheduler: str | None = None,
                   log: dict | None = None, cache: str | None = None) -> dict:
    """Rendered, tracked and fitted crawls: n seeds per parameter set of :data:`VIDEO_SETS`; ``log`` holds
    ``pressure_interpolation`` and (``log_hz``, ``log_noise_kpa``, ``log_jitter_ms``) a lab-like pressure log
    replacing the render's; ``cache`` keeps the renders (:func:`video_case`)."""
    cases = [{"set": name, "duration_s": duration_s, "seed": 7000 + 100 * s_index + i, **(log or {}),
              **({"cache": cache} if cache else {})}
             for s_index, name in enumerate(sets) for i in range(n)]
    runs = run_cases(video_case, cases, scheduler)
    summary = coverage_table(runs, f"rendered {duration_s:g} s crawls, tracked (sets {','.join(sets)})") if runs else {}
    return {"runs": runs, "summary": summary, "mean_seconds": float(np.mean([r["seconds"] for r in runs]))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--coverage", type=int, default=0, help="also fit this many seeds per set and duration")
    parser.add_argument("--sets", default="A,B,C", help="parameter sets of the coverage runs (default A,B,C)")
    parser.add_argument("--coverage-durations-s", default="30,60", help="experiment durations of the coverage runs")
    parser.add_argument("--video-coverage", type=int, default=0, metavar="N",
                        help="also render, track and fit N crawls of each set of --video-sets")
    parser.add_argument("--video-sets", default="S,T,U", help="parameter sets of the video runs (default S,T,U)")
    parser.add_argument("--video-duration-s", type=float, default=21.0, help="length of each rendered crawl (default 21)")
    parser.add_argument("--video-cache", metavar="DIR", default=None,
                        help="keep the rendered crawls and their analyses here, and reuse them")
    parser.add_argument("--video-pressure-interpolation", choices=("lag", "linear"), default="lag",
                        help="how the video runs fill the pressure log between samples (load_actuation)")
    parser.add_argument("--video-log-hz", type=float, default=None,
                        help="fit the video runs from a lab-like pressure log at this rate instead of the render's")
    parser.add_argument("--video-log-noise-kpa", type=float, default=0.0, help="sensor noise of that log (kPa sd)")
    parser.add_argument("--video-log-jitter-ms", type=float, default=0.0, help="its sample times' jitter (ms, at most)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run the coverage fits on this Dask scheduler (tcp://host:8786) instead of here")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)

    video, inputs = experiment(args.duration_s, args.seed)
    params = RobotParams(**TRUTH)
    simulate(params, inputs, catch_sign_change=True)  # compile / warm caches outside the timings
    t0 = time.perf_counter()
    simulate(params, inputs, catch_sign_change=True)
    baseline_s = time.perf_counter() - t0
    fit_model(video.iloc[:300], inputs, initial=start(args.seed), options=FitOptions(  # warm-up (numba caches)
        n_global=8, cma_generations=2, restarts=0, alternations=0, n_surface=0, n_scan=0, max_nfev=1))
    t0, cpu0 = time.perf_counter(), time.process_time()
    result = fit_model(video, inputs, initial=start(args.seed))
    seconds, cpu_seconds = time.perf_counter() - t0, time.process_time() - cpu0
    steps = result.n_simulations  # segment simulations
    record = {
        "duration_s": args.duration_s,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,  # all threads; on a shared machine less noisy than the wall time
        "target_s": TARGET_S,
        "simulations": result.n_simulations,
        "segments": result.n_segments,
        "baseline_full_simulation_s": baseline_s,
        "fit_over_one_simulation": seconds / baseline_s,
        "time_offset_s": result.time_offset_s,
        "residual_rms_m": result.residual_rms_m,
        "accuracy": accuracy(result),
        "stages": result.interval_parts.get("stages"),
    }
    print(f"{args.duration_s:.0f} s experiment, {result.n_segments} segments: fit in {seconds:.1f} s "
          f"({cpu_seconds:.1f} s CPU; target <= {TARGET_S:.0f} s), {steps} segment simulations; "
          f"one full simulation takes "
          f"{baseline_s * 1e3:.1f} ms, the fit {seconds / baseline_s:.0f} times that")
    for name, acc in record["accuracy"].items():
        print(f"  {name:10s} {acc['value']:.5g}  error {acc['error_pct']:+.2f} %  95% CI [{acc['ci95'][0]:.5g}, "
              f"{acc['ci95'][1]:.5g}]  covers truth: {acc['covers']}  identifiable: {acc['identifiable']}")
    print(f"  time offset {result.time_offset_s:+.4f} s (truth +0.25), residual RMS {result.residual_rms_m * 1e3:.3f} mm")
    # Where the time goes: each stage's share of the wall time and of the segment simulations.
    marks = [("", 0.0, 0)] + list(record["stages"] or [])
    print("  stages (s, segment simulations): " + ", ".join(
        f"{stage} {t - t_before:.2f} s {n - n_before}" for (_, t_before, n_before), (stage, t, n) in zip(marks, marks[1:])))

    if args.coverage:
        record["coverage"] = coverage(args.coverage, args.sets.split(","),
                                      [float(d) for d in args.coverage_durations_s.split(",")], args.scheduler)
    if args.video_coverage:
        record["video_coverage"] = video_coverage(args.video_coverage, args.video_sets.split(","),
                                                  args.video_duration_s, args.scheduler,
                                                  {"pressure_interpolation": args.video_pressure_interpolation,
                                                   **({"log_hz": args.video_log_hz,
                                                       "log_noise_kpa": args.video_log_noise_kpa,
                                                       "log_jitter_ms": args.video_log_jitter_ms}
                                                      if args.video_log_hz else {})}, args.video_cache)
    if args.json:
        save_json(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
