"""``wormtrack fit TRAJECTORY --inputs SPEC --out DIR``: identify the model's parameters.

TRAJECTORY is a ``wormtrack analyze`` output folder or a CSV ``t_s, back_x_m,
front_x_m``; SPEC a gait TOML, a pressure-log CSV or an MCAP recording. Writes
``fit.json``, ``fit.png`` and ``fit.csv`` (the simulated trajectory), and with
``--mcap`` also ``results.mcap``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from wormtrack.errors import InputError, check_all

DEFAULT_FREE = "k,c,mu_s_high,mu_s_low"


def _pairs(text: str | None, what: str) -> dict[str, str]:
    """``a=1,b=2`` -> {"a": "1", "b": "2"}."""
    out: dict[str, str] = {}
    if not text:
        return out
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise InputError(f"{what}: expected NAME=VALUE pairs separated by commas, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def _number(name: str, value: str, what: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise InputError(f"{what}: {name}={value!r} is not a number") from None
    if not math.isfinite(number):
        raise InputError(f"{what}: {name}={value!r} is not finite")
    return number


def _fixed_params(args: argparse.Namespace, free: tuple[str, ...]):
    from wormtrack.model import RobotParams

    fields = {f.name for f in dataclasses.fields(RobotParams)}
    raw = _pairs(args.fix, "--fix")
    check_all(
        [f"unknown parameter {name!r} (RobotParams fields: {', '.join(sorted(fields))})" for name in raw if name not in fields]
        + [f"{name!r} is both free and fixed; give its start with --init instead" for name in raw if name in free],
        context="--fix",
    )
    values = {name: _number(name, v, "--fix") for name, v in raw.items()}
    if args.incline_deg is not None:
        values["incline_deg"] = args.incline_deg
    return RobotParams(**values)


def _bounds(text: str | None) -> dict[str, tuple[float, float]]:
    out = {}
    for name, value in _pairs(text, "--bounds").items():
        low, sep, high = value.partition(":")
        if not sep:
            raise InputError(f"--bounds: expected NAME=LOW:HIGH, got {name}={value}")
        out[name] = (_number(name, low, "--bounds"), _number(name, high, "--bounds"))
    return out


def _offset_range(text: str) -> tuple[float, float]:
    low, sep, high = text.partition(",")
    if not sep:
        raise InputError(f"--offset-range-s: expected LOW,HIGH in seconds, got {text!r}")
    return _number("low", low, "--offset-range-s"), _number("high", high, "--offset-range-s")


def _run(args: argparse.Namespace) -> int:
    import time

    from wormtrack.fit import DEFAULT_MAX_REL_CI, FitOptions, fit_model, load_actuation, load_trajectory, save_fit

    started = time.perf_counter()
    free = tuple(name.strip() for name in args.free.split(",") if name.strip())
    fixed = _fixed_params(args, free)
    initial = {name: _number(name, v, "--init") for name, v in _pairs(args.init, "--init").items()}
    bounds = _bounds(args.bounds)
    if args.time_offset_s.strip().lower() == "estimate":
        time_offset: float | str = "estimate"
    else:
        time_offset = _number("time offset", args.time_offset_s, "--time-offset-s")
    from wormtrack.simulate import SimOptions

    max_rel_ci = {**DEFAULT_MAX_REL_CI, **{name: _number(name, v, "--max-rel-ci")
                                           for name, v in _pairs(args.max_rel_ci, "--max-rel-ci").items()}}
    options = FitOptions(offset_range_s=_offset_range(args.offset_range_s), seed=args.seed, max_rel_ci=max_rel_ci,
                         simulation=SimOptions(catch_sign_change=not args.no_catch_sign_change))
    trajectory = load_trajectory(args.trajectory)
    t_last = float(trajectory["t_s"].max()) if len(trajectory) else 0.0
    # A gait file is turned into inputs that cover the video whatever the offset.
    longest = t_last + max(0.0, options.offset_range_s[1] if time_offset == "estimate" else float(time_offset)) + 1.0
    inputs = load_actuation(
        args.inputs, max(longest, 1.0), ts=fixed.ts, switch_fraction=args.switch_fraction,
        front_threshold_kpa=args.front_threshold_kpa, back_threshold_kpa=args.back_threshold_kpa, sa=fixed.sa,
        pressure_interpolation=args.pressure_interpolation,
    )
    filled = _how_filled(inputs.description.get("pressure_interpolation", {}))
    result = fit_model(trajectory, inputs, free=free, fixed=fixed, initial=initial or None, bounds=bounds or None,
                       time_offset=time_offset, options=options,
                       progress=not args.quiet and sys.stderr.isatty())
    out = Path(args.out)
    settings = {
        "command": "fit", "free": list(free), "fixed": fixed.to_dict(), "initial": initial, "bounds": bounds,
        "time_offset": time_offset, "switch_fraction": args.switch_fraction,
        "front_threshold_kpa": args.front_threshold_kpa, "back_threshold_kpa": args.back_threshold_kpa,
        "pressure_interpolation": args.pressure_interpolation, "pressures_filled": filled,
        "options": {k: v for k, v in dataclasses.asdict(options).items()},
    }
    seconds = time.perf_counter() - started
    written = save_fit(out, result, settings=settings, seconds=seconds, mcap=args.mcap,
                       inputs={"trajectory": _trajectory_file(args.trajectory), "inputs": args.inputs})
    for name in free:
        low, high = result.ci95[name]
        why = result.not_identifiable_because.get(name)
        note = f"  (not identifiable: {why})" if why else ""
        print(f"{name:>16s} = {result.values[name]:.5g}   95% CI [{low:.5g}, {high:.5g}]{note}")
    print(f"residual RMS {result.residual_rms_m * 1e3:.3f} mm (noise {result.noise_sigma_m * 1e3:.3f} mm), "
          f"time offset {result.time_offset_s:+.4f} s, {result.n_segments} segments, "
          f"{result.n_simulations} simulations, {seconds:.1f} s")
    if result.residual_noise is not None:
        noise = result.residual_noise
        print(f"residuals correlated over frames: lag-1 autocorrelation {noise.rho[0]:.2f} (back), {noise.rho[1]:.2f} "
              f"(front), worth {sum(noise.n_effective):.0f} of {sum(noise.n_samples)} samples (the intervals allow for it)")
    if filled:
        print("pressure log filled between samples: " + ", ".join(
            f"{name} as a lag (tau {how['tau_s']:.3f} s)" if how["interpolation"] == "lag"
            else f"{name} straight ({how['reason'] or 'not a lag'})" for name, how in filled.items()))
    print(f"{result.message}; wrote {out}/" + ", ".join(written))
    return 0


def _how_filled(description: dict) -> dict:
    """How each pressure of a log was filled between its samples, in plain numbers for fit.json."""
    return {name: {"interpolation": str(how["interpolation"]),
                   "tau_s": None if how.get("tau_s") is None else float(how["tau_s"]),
                   "reason": None if how.get("reason") is None else str(how["reason"])}
            for name, how in description.items()}


def _trajectory_file(path: str) -> Path:
    p = Path(path)
    return p / "trajectory.csv" if p.is_dir() else p


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "fit", help="identify k, c and friction from a tracked experiment and its actuation",
        description="Fit the lumped model (stride-wise multiple shooting) to a tracked experiment.",
    )
    parser.add_argument("trajectory", help="analyze output folder, or CSV with t_s,back_x_m,front_x_m")
    parser.add_argument("--inputs", required=True,
                        help="gait .toml, pressure-log .csv (t_s,front_kpa,central_kpa,back_kpa) or .mcap recording")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--free", default=DEFAULT_FREE,
                        help=f"parameters to estimate (default {DEFAULT_FREE}; also mu_k_ratio, mu_k_high, mu_k_low, "
                             "front_mu_s_high, front_mu_s_low)")
    parser.add_argument("--fix", help="fixed RobotParams fields, e.g. m1=0.2,m2=0.2,mu_k_ratio=0.75")
    parser.add_argument("--init", help="starting values of free parameters, e.g. k=250,c=1.5")
    parser.add_argument("--bounds", help="search bounds, e.g. k=50:2000,mu_s_high=0.1:3")
    parser.add_argument("--switch-fraction", type=float, default=None,
                        help="an anchor grips at this fraction of its threshold pressure (default 0.5)")
    parser.add_argument("--front-threshold-kpa", type=float, default=None, help="front anchor threshold (default 8.6)")
    parser.add_argument("--back-threshold-kpa", type=float, default=None, help="back anchor threshold (default 7.6)")
    parser.add_argument("--incline-deg", type=float, default=None, help="slope of the ground, degrees (forward uphill > 0)")
    parser.add_argument("--time-offset-s", default="estimate",
                        help="inputs time minus video time, s, or 'estimate' (default)")
    parser.add_argument("--offset-range-s", default="-2,2", help="range searched for the time offset (default -2,2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the global search (default 0)")
    parser.add_argument("--max-rel-ci", metavar="NAME=FRACTION,...",
                        help="largest relative 95%% half-width of a parameter reported identifiable, e.g. "
                             "mu_s_high=0.05 (default: k and c 0.05, mu_s_high 0.03, others 0.10)")
    parser.add_argument("--no-catch-sign-change", action="store_true",
                        help="simulate without stopping a block whose speed changes sign within a step (the "
                             "simulator's default; use it for data made that way)")
    parser.add_argument("--pressure-interpolation", choices=("lag", "linear"), default="lag",
                        help="how a pressure log is filled between its samples: as the first-order lag of a stepped "
                             "reference, measured from the log (default; a pressure that does not settle like one is "
                             "drawn straight), or straight lines")
    parser.add_argument("--mcap", action="store_true", help="also write results.mcap (trajectory and simulation)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress lines (one per fit stage, on stderr when it is a terminal)")
    parser.set_defaults(handler=_run, output_dir=lambda args: args.out)
