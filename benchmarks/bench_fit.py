"""Benchmark of ``fit_model``: a 4-parameter fit of a 60 s table-1 experiment (target < 30 s).

The experiment is simulator-made (k = 260 N/m, c = 1.8 N s/m, mu_s_high = 0.7,
mu_s_low = 0.16), sampled at 30 fps with 0.2 mm Gaussian noise and a 0.25 s offset
between video and actuation; the fit starts 30 % off. Prints the wall time, the
simulations run, their rate against one plain ``simulate`` of the whole record
(the baseline, measured in the same run), and the accuracy and intervals achieved.

``--coverage N`` repeats the fit on N noise realisations (30 s each) and reports
how often each 95 % interval covered the truth.

    python benchmarks/bench_fit.py [--duration-s 60] [--json FILE] [--coverage N]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from wormtrack.fit import FitOptions, fit_model, sample_trajectory
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.outputs import save_json
from wormtrack.simulate import simulate

TRUTH = {"k": 260.0, "c": 1.8, "mu_s_high": 0.7, "mu_s_low": 0.16}
TARGET_S = 30.0


def experiment(duration_s: float, seed: int, offset_s: float = 0.25):
    params = RobotParams(**TRUTH)
    inputs = Table1Gait().inputs(duration_s + 3.0, params.ts)
    run = simulate(params, inputs, catch_sign_change=True)
    video = sample_trajectory(run.time, run.states, duration_s=duration_s, noise_m=2e-4,
                              rng=np.random.default_rng(seed), time_offset_s=offset_s)
    return video, inputs


def start(seed: int) -> dict[str, float]:
    signs = np.random.default_rng(seed + 100).choice([-1, 1], len(TRUTH))
    return {name: TRUTH[name] * (1 + 0.3 * s) for name, s in zip(TRUTH, signs)}


def accuracy(result) -> dict[str, dict[str, float | bool]]:
    out = {}
    for name, truth in TRUTH.items():
        low, high = result.ci95[name]
        out[name] = {"value": result.values[name], "error_pct": 100 * (result.values[name] / truth - 1),
                     "ci95": [low, high], "covers": bool(low <= truth <= high),
                     "identifiable": bool(result.identifiable[name])}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration-s", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--coverage", type=int, default=0, help="also repeat 30 s fits on this many seeds")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)

    video, inputs = experiment(args.duration_s, args.seed)
    params = RobotParams(**TRUTH)
    simulate(params, inputs, catch_sign_change=True)  # compile / warm caches outside the timings
    t0 = time.perf_counter()
    simulate(params, inputs, catch_sign_change=True)
    baseline_s = time.perf_counter() - t0
    fit_model(video.iloc[:300], inputs, initial=start(args.seed), options=FitOptions(n_global=8, cma_generations=2,
              jackknife_groups=0, n_surface=0, n_scan=0, max_nfev=1))  # warm-up (numba caches)
    t0 = time.perf_counter()
    result = fit_model(video, inputs, initial=start(args.seed))
    seconds = time.perf_counter() - t0
    steps = result.n_simulations  # segment simulations
    record = {
        "duration_s": args.duration_s,
        "seconds": seconds,
        "target_s": TARGET_S,
        "simulations": result.n_simulations,
        "segments": result.n_segments,
        "baseline_full_simulation_s": baseline_s,
        "fit_over_one_simulation": seconds / baseline_s,
        "time_offset_s": result.time_offset_s,
        "residual_rms_m": result.residual_rms_m,
        "accuracy": accuracy(result),
    }
    print(f"{args.duration_s:.0f} s experiment, {result.n_segments} segments: fit in {seconds:.1f} s "
          f"(target < {TARGET_S:.0f} s), {steps} segment simulations; one full simulation takes "
          f"{baseline_s * 1e3:.1f} ms, the fit {seconds / baseline_s:.0f} times that")
    for name, acc in record["accuracy"].items():
        print(f"  {name:10s} {acc['value']:.5g}  error {acc['error_pct']:+.2f} %  95% CI [{acc['ci95'][0]:.5g}, "
              f"{acc['ci95'][1]:.5g}]  covers truth: {acc['covers']}  identifiable: {acc['identifiable']}")
    print(f"  time offset {result.time_offset_s:+.4f} s (truth +0.25), residual RMS {result.residual_rms_m * 1e3:.3f} mm")

    if args.coverage:
        hits = {name: 0 for name in TRUTH}
        errors = {name: [] for name in TRUTH}
        times = []
        for seed in range(100, 100 + args.coverage):
            video, inputs = experiment(30.0, seed)
            t0 = time.perf_counter()
            fit = fit_model(video, inputs, initial=start(seed))
            times.append(time.perf_counter() - t0)
            confident_wrong = []
            for name, acc in accuracy(fit).items():
                hits[name] += acc["covers"]
                errors[name].append(acc["error_pct"])
                if acc["identifiable"] and not acc["covers"]:
                    confident_wrong.append(f"{name} {acc['error_pct']:+.2f} %")
            print(f"  seed {seed}: {times[-1]:.1f} s, " + ", ".join(
                f"{n} {a['error_pct']:+.2f} %{'' if a['identifiable'] else ' (n.i.)'}{'' if a['covers'] else ' NOT COVERED'}"
                for n, a in accuracy(fit).items()), flush=True)
        record["coverage"] = {name: {"covered": hits[name], "runs": args.coverage,
                                     "max_abs_error_pct": float(np.max(np.abs(errors[name])))} for name in TRUTH}
        record["coverage_mean_seconds"] = float(np.mean(times))
        print(f"coverage over {args.coverage} fits of 30 s experiments (mean {np.mean(times):.1f} s each):")
        for name, cov in record["coverage"].items():
            print(f"  {name:10s} interval covered the truth {cov['covered']}/{cov['runs']}, "
                  f"largest error {cov['max_abs_error_pct']:.2f} %")
    if args.json:
        save_json(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
