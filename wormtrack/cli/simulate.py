"""``wormtrack simulate ...`` and ``wormtrack controllability``.

Every field of RobotParams, SimOptions, the feedforward inputs and Table1Gait is a
flag (``--mu-s-high 0.9``) and a key of the TOML file given with ``--config``
(tables ``[params]``, ``[options]``, ``[feedforward]``, ``[gait]``); flags win.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import math
import re
import sys
import tomllib
import typing
from pathlib import Path

from wormtrack import gait as gait_module
from wormtrack.cli._common import finite_number, positive_int
from wormtrack.errors import InputError
from wormtrack.model import RobotParams, controllability
from wormtrack.outputs import provenance, save_csv, save_figure, save_json, to_jsonable

SECTIONS = ("params", "options", "feedforward", "gait")


def _feedforward_fields() -> dict[str, tuple[type, object]]:
    signature = inspect.signature(gait_module.feedforward_inputs)
    hints = typing.get_type_hints(gait_module.feedforward_inputs)
    return {
        name: (hints[name], p.default)
        for name, p in signature.parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }


def _dataclass_fields(cls) -> dict[str, tuple[type, object]]:
    hints = typing.get_type_hints(cls)
    return {f.name: (hints[f.name], f.default) for f in dataclasses.fields(cls)}


def _section_fields() -> dict[str, dict[str, tuple[type, object]]]:
    from wormtrack.simulate import SimOptions

    return {
        "params": _dataclass_fields(RobotParams),
        "options": _dataclass_fields(SimOptions),
        "feedforward": _feedforward_fields(),
        "gait": {k: v for k, v in _dataclass_fields(gait_module.Table1Gait).items() if k != "direction"},
    }


def _field_help(source) -> dict[str, str]:
    """Each parameter's description (first sentence, units included) from ``source``'s
    numpydoc Parameters section, so that every flag says what it sets and in what unit."""
    doc = inspect.getdoc(source) or ""
    lines = doc.split("Parameters\n----------\n", 1)[-1].split("\n\n    ")[0].splitlines() if "Parameters" in doc else []
    helps: dict[str, str] = {}
    names: list[str] = []
    for line in lines:
        if line and not line.startswith(" ") and " : " in line:
            names = [n.strip() for n in line.split(" : ")[0].split(",")]
            for name in names:
                helps[name] = ""
        elif line.strip() and names:
            if line.strip() in ("Returns", "Raises", "Notes", "Examples"):
                break
            for name in names:
                helps[name] = f"{helps[name]} {line.strip()}".strip()
    return {name: re.split(r"\.\s+(?=[A-Z])", text)[0].rstrip(".") for name, text in helps.items()}


def _parse_bool(text: str) -> bool:
    key = text.strip().lower()
    if key in ("1", "true", "yes", "on"):
        return True
    if key in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false (yes/no, on/off, 1/0), not {text!r}")


def _scalar_type(hint):
    """The converter argparse should use for a field annotated ``hint``."""
    origin = typing.get_origin(hint)
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if origin is typing.Literal:
        return str, list(typing.get_args(hint))
    if origin in (typing.Union, getattr(__import__("types"), "UnionType")) and args:
        return _scalar_type(args[0])
    if hint is bool:
        return _parse_bool, None
    if origin is tuple:
        return (lambda s: tuple(float(v) for v in s.split(","))), None
    if hint in (int, float, str):
        return hint, None
    return float, None


def _add_model_flags(parser: argparse.ArgumentParser, sections: tuple[str, ...]) -> None:
    parser.add_argument("--config", type=Path, help="TOML file with [params], [options], [feedforward], [gait] tables")
    from wormtrack.simulate import SimOptions

    fields = _section_fields()
    described = {"params": RobotParams, "options": SimOptions, "feedforward": gait_module.feedforward_inputs,
                 "gait": gait_module.Table1Gait}
    for section in sections:
        group = parser.add_argument_group(section)
        helps = _field_help(described[section])
        for name, (hint, default) in fields[section].items():
            convert, choices = _scalar_type(hint)
            what = helps.get(name, "")
            group.add_argument(
                f"--{name.replace('_', '-')}", dest=f"{section}.{name}", type=convert, choices=choices, default=None,
                metavar=None if choices else "true|false" if convert is _parse_bool else name.upper(),
                help=f"{what} (default {default!r})" if what else f"default {default!r}",
            )


def _settings(args: argparse.Namespace, sections: tuple[str, ...]) -> dict[str, dict[str, object]]:
    """Merge the TOML file and the flags into one dict per section."""
    merged: dict[str, dict[str, object]] = {s: {} for s in SECTIONS}
    if args.config is not None:
        try:
            data = tomllib.loads(Path(args.config).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"config file {args.config} does not exist") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            raise InputError(f"config file {args.config} is not valid TOML: {error}") from None
        fields = _section_fields()
        unknown = [f"[{s}]" for s in data if s not in SECTIONS]
        for section, values in data.items():
            if section in SECTIONS:
                unknown += [f"{section}.{k}" for k in values if k not in fields[section]]
                merged[section].update(values)
        if unknown:
            raise InputError(f"config file {args.config} has unknown keys: {', '.join(unknown)}")
    for key, value in vars(args).items():
        section, _, name = key.partition(".")
        if name and section in sections and value is not None:
            merged[section][name] = value
    if "stance_split" in merged["gait"]:
        merged["gait"]["stance_split"] = tuple(merged["gait"]["stance_split"])
    return merged


def _build(args: argparse.Namespace, sections: tuple[str, ...]):
    from wormtrack.simulate import SimOptions

    settings = _settings(args, sections)
    try:
        params = RobotParams(**settings["params"])
        options = SimOptions(**settings["options"])
    except TypeError as error:
        raise InputError(str(error)) from None
    return params, options, settings


def _summary_with_provenance(summary: dict, settings: dict, command: str) -> dict:
    return {**summary, "provenance": provenance(settings={"command": command, **settings})}


def _save_sweep(out: Path, stem: str, table, figure, settings: dict, command: str, scheduler: str | None) -> None:
    """A sweep's STEM.csv (the table), STEM.png (its figure) and STEM.json (provenance)."""
    save_csv(out / f"{stem}.csv", table)
    save_figure(out / f"{stem}.png", figure)
    save_json(out / f"{stem}.json", provenance(settings={"command": command, **settings, "scheduler": scheduler}))


def _run_feedforward(args: argparse.Namespace) -> int:
    from wormtrack.simulate import simulate

    params, options, settings = _build(args, ("params", "options", "feedforward"))
    inputs = gait_module.feedforward_inputs(args.duration_s, params.ts, **settings["feedforward"])
    result = simulate(params, inputs, options=options)
    out = Path(args.out)
    summary = result.summary()
    save_json(out / "summary.json", _summary_with_provenance(summary, settings, "paper-fig7a"))
    save_csv(out / "timeseries.csv", result.to_frame().iloc[:: args.every])
    save_figure(out / "fig7ab.png", result.plot())
    print(
        f"x_cm after {summary['duration_s']:.1f} s: {summary['x_cm_final_m']:+.3f} m "
        f"(mean speed {summary['mean_speed_m_s']:+.4f} m/s); wrote {out}/summary.json, timeseries.csv, fig7ab.png"
    )
    return 0


def _where_to_run(args: argparse.Namespace) -> dict:
    """The sweep's ``scheduler``, ``jobs`` and ``progress`` from its flags."""
    return {"scheduler": args.scheduler, "jobs": args.jobs, "progress": not args.quiet and sys.stderr.isatty()}


def _run_phase_sweep(args: argparse.Namespace) -> int:
    import numpy as np

    from wormtrack.plots import plot_phase_sweep
    from wormtrack.sweeps import phase_sweep

    params, options, settings = _build(args, ("params", "options", "feedforward"))
    feedforward = {k: v for k, v in settings["feedforward"].items() if k != "phi_rad"}
    phis = np.linspace(0.0, 2 * math.pi, args.n_phases)
    table = phase_sweep(params, phis, duration_s=args.duration_s, options=options, **_where_to_run(args), **feedforward)
    out = Path(args.out)
    _save_sweep(out, "phase_sweep", table[["phi_rad", "x1_final_m", "x2_final_m", "x_cm_final_m"]],
                plot_phase_sweep(table, mark_phi_rad=1.64 * math.pi), settings, "phase-sweep", args.scheduler)
    reversal = bool((table["x_cm_final_m"] > 0).any() and (table["x_cm_final_m"] < 0).any())
    print(f"{len(table)} phases; x_cm from {table['x_cm_final_m'].min():+.2f} to {table['x_cm_final_m'].max():+.2f} m"
          f" ({'with' if reversal else 'without'} a direction reversal); wrote {out}/phase_sweep.csv, phase_sweep.png")
    return 0


def _run_frequency_sweep(args: argparse.Namespace) -> int:
    import numpy as np

    from wormtrack.plots import plot_frequency_sweep
    from wormtrack.sweeps import frequency_sweep

    params, options, settings = _build(args, ("params", "options", "feedforward"))
    feedforward = {k: v for k, v in settings["feedforward"].items() if k not in ("fa_freq_hz", "friction_freq_hz")}
    freqs = np.linspace(0.01, 1.0, args.n_freqs)
    table = frequency_sweep(params, freqs, freqs, duration_s=args.duration_s, options=options, **_where_to_run(args),
                            **feedforward)
    out = Path(args.out)
    _save_sweep(out, "frequency_sweep", table, plot_frequency_sweep(table), settings, "frequency-sweep", args.scheduler)
    best = table.loc[table["x1_final_m"].abs().idxmax()]
    print(f"{len(table)} runs; largest |x1| {best['x1_final_m']:+.2f} m at fa {best['fa_freq_hz']:.3f} Hz, "
          f"friction {best['friction_freq_hz']:.3f} Hz; wrote {out}/frequency_sweep.csv, frequency_sweep.png")
    return 0


def _run_conventions(args: argparse.Namespace) -> int:
    import numpy as np

    from wormtrack.plots import plot_convention_sweep
    from wormtrack.sweeps import convention_sweep

    params, options, settings = _build(args, ("params", "options", "feedforward"))
    swept = ("lagging_anchor", "duty", "fa_phase_rad")
    feedforward = {k: v for k, v in settings["feedforward"].items() if k not in swept}
    phases = np.linspace(0.0, 2 * math.pi, args.n_phases, endpoint=False)
    table = convention_sweep(params, fa_phases_rad=phases, duration_s=args.duration_s, options=options,
                             **_where_to_run(args), **feedforward)
    out = Path(args.out)
    _save_sweep(out, "conventions", table, plot_convention_sweep(table), settings, "conventions", args.scheduler)
    closest = table.iloc[(table["x_cm_final_m"] - 2.4).abs().argsort()[:3]]
    print(f"{len(table)} readings; x_cm from {table['x_cm_final_m'].min():+.2f} to {table['x_cm_final_m'].max():+.2f} m; "
          f"closest to 2.4 m:")
    for _, row in closest.iterrows():
        print(f"  {row['lagging_anchor']} lags, duty {row['duty']:.2f}, fa phase {row['fa_phase_rad'] / math.pi:.3f}π: "
              f"{row['x_cm_final_m']:+.3f} m")
    return 0


def _run_gait(args: argparse.Namespace) -> int:
    from wormtrack.simulate import simulate
    from wormtrack.strides import stride_table_from_schedule

    params, options, settings = _build(args, ("params", "options", "gait"))
    try:
        gait = gait_module.Table1Gait(direction=args.direction, **settings["gait"])
    except TypeError as error:
        raise InputError(str(error)) from None
    inputs = gait.inputs(args.duration_s, params.ts, sa=params.sa)
    result = simulate(params, inputs, options=options)
    frame = result.to_frame()
    strides = stride_table_from_schedule(frame, inputs.schedule, m_back=params.m1, m_front=params.m2)
    out = Path(args.out)
    summary = {
        **result.summary(),
        "direction": args.direction,
        "strides": int(len(strides)),
        "stride_length_m_mean": float(strides["length_m"].mean()) if len(strides) else float("nan"),
        "stride_period_s": gait.period_s,
        "speed_m_s_mean": float(strides["speed_m_s"].mean()) if len(strides) else float("nan"),
    }
    save_json(out / "summary.json", _summary_with_provenance(summary, {**settings, "direction": args.direction}, "gait"))
    save_csv(out / "timeseries.csv", frame.iloc[:: args.every])
    save_csv(out / "strides.csv", strides)
    save_csv(out / "pressures.csv", inputs.pressures_kpa.iloc[:: args.every])
    save_figure(out / "gait.png", result.plot())
    print(f"{summary['strides']} {args.direction} strides: length {summary['stride_length_m_mean'] * 1e3:.1f} mm, "
          f"speed {summary['speed_m_s_mean'] * 1e3:.2f} mm/s; wrote {out}/summary.json, strides.csv, timeseries.csv")
    return 0


def _run_controllability(args: argparse.Namespace) -> int:
    params, _, settings = _build(args, ("params",))
    result = controllability(params).to_dict()
    if args.json:
        record = {**result, "provenance": provenance(settings={"command": "controllability", "params": dataclasses.asdict(params)})}
        json.dump(to_jsonable(record), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(f"rank [B0 AB0 A²B0 A³B0] = {result['rank_frictionless']} (actuator alone)")
        print(f"rank [B1 AB1 A²B1 A³B1] = {result['rank_with_friction']} (actuator and friction)")
        print(f"reachable subspace without friction: {result['reachable_subspace']}")
        for row in result["reachable_subspace_basis"]:
            print("  basis vector [x1 x2 v1 v2] =", " ".join(f"{v:+.4f}" for v in row))
    return 0


def register(subparsers) -> None:
    simulate = subparsers.add_parser("simulate", help="run the lumped model (paper section 5, table-1 gait)")
    commands = simulate.add_subparsers(dest="simulation", metavar="SIMULATION", required=True)

    def common(name: str, help_: str, handler, sections: tuple[str, ...], duration: float) -> argparse.ArgumentParser:
        parser = commands.add_parser(name, help=help_)
        parser.add_argument("--out", required=True, type=Path, help="output folder")
        parser.add_argument("--duration-s", type=finite_number("--duration-s"), default=duration, help=f"simulated time (default {duration:g} s)")
        _add_model_flags(parser, sections)
        parser.set_defaults(handler=handler, output_dir=lambda args: args.out)
        return parser

    fig7a = common("paper-fig7a", "figure 7(a,b): section-5 feedforward inputs", _run_feedforward,
                   ("params", "options", "feedforward"), 60.0)
    fig7a.add_argument("--every", type=positive_int("--every"), default=10, help="write every N-th step to timeseries.csv (default 10)")
    sweep = common("phase-sweep", "figure 7(d): final positions versus phase difference", _run_phase_sweep,
                   ("params", "options", "feedforward"), 60.0)
    sweep.add_argument("--n-phases", type=positive_int("--n-phases"), default=65, help="phases in [0, 2π] (default 65)")
    freq = common("frequency-sweep", "figure 7(c): final positions over a frequency grid", _run_frequency_sweep,
                  ("params", "options", "feedforward"), 60.0)
    freq.add_argument("--n-freqs", type=positive_int("--n-freqs"), default=25, help="frequencies per axis in [0.01, 1] Hz (default 25)")
    conventions = common("conventions", "sweep the section-5 readings the paper leaves open", _run_conventions,
                         ("params", "options", "feedforward"), 60.0)
    conventions.add_argument("--n-phases", type=positive_int("--n-phases"), default=24, help="fa phases in [0, 2π) (default 24)")
    for parser in (sweep, freq, conventions):
        where = parser.add_argument_group("where the runs go")
        where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                           help="Dask distributed scheduler address (tcp://host:8786): the runs go to that cluster")
        where.add_argument("--jobs", type=positive_int("--jobs"), default=None,
                           help="threads of a local run (default: every core)")
        where.add_argument("--quiet", action="store_true", help="no progress bar (shown on a terminal)")
    gait = common("gait", "the four-phase gait of table 1", _run_gait, ("params", "options", "gait"), 30.0)
    gait.add_argument("--direction", choices=("forward", "backward"), default="forward")
    gait.add_argument("--every", type=positive_int("--every"), default=10, help="write every N-th step to the CSVs (default 10)")

    ctrb = subparsers.add_parser("controllability", help="controllability ranks and the reachable subspace")
    ctrb.add_argument("--json", action="store_true", help="print JSON")
    _add_model_flags(ctrb, ("params",))
    ctrb.set_defaults(handler=_run_controllability)
