"""``wormtrack report MANIFEST --out DIR``: analyse many videos and compare the surfaces."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import tomllib
import warnings
from pathlib import Path

from wormtrack.errors import InputError


def _analysis_function(spec: str | None):
    if spec is None:
        return None
    module_name, sep, function_name = spec.partition(":")
    if not sep or not module_name or not function_name:
        raise InputError(f"`analyze` must be MODULE:FUNCTION, got {spec!r}")
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as error:
        raise InputError(f"cannot import the analysis {spec}: {error}") from None
    if not callable(function):
        raise InputError(f"`analyze` {spec} is not a function")
    return function


def _analysis_settings(path: Path | None, custom: bool):
    """The ``[analysis]`` table of a TOML file: an AnalysisConfig (a plain dict for a custom analysis)."""
    if path is None:
        return None
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"config file {path} does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise InputError(f"config file {path} is not valid TOML: {error}") from None
    unknown = sorted(set(data) - {"analysis"})
    if unknown:
        raise InputError(f"config file {path} has unknown tables {unknown}; put analysis settings in [analysis]")
    values = data.get("analysis", {})
    if custom:
        return values
    from wormtrack.analyze import AnalysisConfig

    fields = {f.name for f in dataclasses.fields(AnalysisConfig)}
    bad = sorted(set(values) - fields)
    if bad:
        raise InputError(f"config file {path}: unknown analysis settings {bad}; known: {', '.join(sorted(fields))}")
    return AnalysisConfig(**values)


def _run(args: argparse.Namespace) -> int:
    from wormtrack.report import ReportConfig, run_report, save_report

    analyze = _analysis_function(args.analyze)
    config = ReportConfig(
        jobs=args.jobs, scheduler=args.scheduler, cache=not args.no_cache, with_paper=args.with_paper,
        progress=not args.quiet, analyze=analyze,
        analysis_config=_analysis_settings(args.analysis_config, custom=analyze is not None),
        reference=None if args.reference.lower() == "none" else args.reference, n_resamples=args.n_resamples,
        seed=args.seed, title=args.title,
        figure_formats=tuple(f.strip().lower() for f in args.figure_formats.split(",") if f.strip()),
    )
    report = run_report(args.manifest, config, cache_dir=args.out / "videos")
    save_report(report, args.out)
    experiments = report.experiments
    failed = report.failures
    skipped = int((experiments["status"] == "skipped").sum())
    ok = len(experiments) - len(failed) - skipped
    if len(failed):
        listed = "; ".join(f"{r['name']}: {r['error']}" for r in failed.head(5).to_dict("records"))
        more = f"; and {len(failed) - 5} more" if len(failed) > 5 else ""
        warnings.warn(f"{len(failed)} of {len(experiments) - skipped} videos failed ({listed}{more}); see report.html")
    print(f"{len(report.table)} rows (surface × direction) from {ok} videos ({report.n_cached} from cache, "
          f"{len(failed)} failed{f', {skipped} skipped: not crawls' if skipped else ''}); "
          f"wrote {Path(args.out) / 'report.html'}, table.csv, table.md")
    if ok == 0:
        print("wormtrack: error: no video could be analysed; the report lists why", file=sys.stderr)
        return 1
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="analyse the videos of a manifest and compare the surfaces (table 2)",
        description="Analyse every video listed in MANIFEST (CSV or TOML: video,surface,direction,incline_deg,"
                    "repeat,px_per_m,marker_mm,front_side,notes), reusing cached results, and write a surface "
                    "table (table.csv, table.md), figures and a self-contained report.html into --out.",
    )
    parser.add_argument("manifest", type=Path, help="manifest file (.csv or .toml); video paths relative to it")
    parser.add_argument("--out", required=True, type=Path, help="report folder, e.g. reports/NAME")
    parser.add_argument("--jobs", type=int, default=None, help="local worker processes (default: all cores)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="Dask distributed scheduler address (tcp://host:8786) instead of local processes")
    parser.add_argument("--no-cache", action="store_true", help="re-analyse every video even if its results are current")
    parser.add_argument("--paper", dest="with_paper", action="store_true",
                        help="show the paper's table 2 beside the measured values")
    parser.add_argument("--reference", default="HDPE:forward", metavar="SURFACE[:DIRECTION]",
                        help="row the speeds are compared with (default HDPE:forward; 'none' for no comparison)")
    parser.add_argument("--bootstrap", dest="n_resamples", type=int, default=2000, metavar="N",
                        help="bootstrap resamples (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    parser.add_argument("--title", default=None, help="heading of report.html")
    parser.add_argument("--config", dest="analysis_config", type=Path, default=None, metavar="TOML",
                        help="analysis settings shared by all videos: an [analysis] table of AnalysisConfig fields "
                             "(edge, color, max_length_change, ...); a manifest row's own values win")
    parser.add_argument("--analysis", dest="analyze", metavar="MODULE:FUNCTION", default=None,
                        help="analyse each video with this function fn(experiment, config) instead of wormtrack's")
    parser.add_argument("--figures", dest="figure_formats", default="png,svg", metavar="FORMATS",
                        help="files written per figure in figures/ (png, svg, pdf; default png,svg)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    # videos/ is the cache: what an interrupted report has analysed is kept.
    parser.set_defaults(handler=_run, output_dir=lambda args: args.out, output_exclude=("videos",))
