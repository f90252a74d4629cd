"""Simulator speed: one 60 s run at 1 kHz, the 625-run frequency sweep, and the ratio
against a plain per-step Python loop of the same model, all measured in this run.

Targets (issue 2) on the 2-core machine, after JIT warm-up: single run < 20 ms,
sweep < 5 s, ratio > 100x.

    python benchmarks/bench_simulate.py [--json FILE] [--repeats N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wormtrack.gait import feedforward_inputs
from wormtrack.model import RobotParams
from wormtrack.outputs import save_json
from wormtrack.simulate import simulate, simulate_python
from wormtrack.sweeps import frequency_sweep


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the figures to this JSON file")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    params = RobotParams()
    inputs = feedforward_inputs(60.0, params.ts)
    simulate(params, feedforward_inputs(1.0, params.ts))  # JIT warm-up (or cache load)
    frequency_sweep(params, [1.0], [1.0], duration_s=1.0)

    single = best_of(args.repeats, lambda: simulate(params, inputs))
    with_inputs = best_of(args.repeats, lambda: simulate(params, feedforward_inputs(60.0, params.ts)))
    python_short = feedforward_inputs(6.0, params.ts)
    python_loop = best_of(1, lambda: simulate_python(params, python_short)) * (len(inputs.t_s) / len(python_short.t_s))
    sweep = best_of(max(1, args.repeats // 3), lambda: frequency_sweep(params))

    figures = {
        "single_60s_s": single,
        "single_60s_with_input_generation_s": with_inputs,
        "python_loop_60s_s": python_loop,
        "ratio_vs_python_loop": python_loop / single,
        "sweep_625_s": sweep,
        "steps_per_s_single": len(inputs.t_s) / single,
    }
    print(f"single 60 s run (60001 steps):    {single * 1e3:8.2f} ms   (target < 20 ms)")
    print(f"  ... including input generation: {with_inputs * 1e3:8.2f} ms")
    print(f"plain Python loop, same model:    {python_loop:8.2f} s    (extrapolated from 6 s of simulated time)")
    print(f"ratio vs Python loop:             {python_loop / single:8.0f} x   (target > 100x)")
    print(f"25 x 25 frequency sweep (625 x 60 s): {sweep:6.2f} s    (target < 5 s)")
    if args.json:
        save_json(args.json, figures)


if __name__ == "__main__":
    main()
