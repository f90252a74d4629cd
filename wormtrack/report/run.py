"""``run_report``: a manifest of experiments in, a surface-comparison report out."""

from __future__ import annotations

import io
import math
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.outputs import atomic_write, file_sha256, provenance, save_csv, save_figure, save_json, save_text
from wormtrack.video import source_sha256
from wormtrack.report.aggregate import PAPER_COLUMNS, group_label, surface_table, with_paper_values
from wormtrack.report.batch import (
    AnalyzeFn, Experiment, ExperimentResult, _config_record, _function_name, _Task, analyze_experiment, cache_key,
    code_fingerprint, default_jobs, display_path, execute, load_cached, save_result,
)
from wormtrack.report.figures import (
    FIGURE_DPI, group_colors, plot_speed_vs_length, plot_surface_bars, plot_trajectory_grid, row_label,
)
from wormtrack.report.manifest import load_manifest
from wormtrack.report.render import markdown_table, render_html
from wormtrack.strides import STRIDE_COLUMNS

__all__ = ["Report", "run_report", "EXPERIMENT_COLUMNS"]

EXPERIMENT_COLUMNS = ("row", "name", "video", "surface", "direction", "status", "strides", "elapsed_s", "error", "warnings",
                      "note")
"""Columns of :attr:`Report.experiments`; ``status`` is ``analysed``, ``cached``, ``failed`` or
``skipped`` (not a crawl: ``note`` says why); ``surface`` is the table's label (with the
incline when the board is not level)."""


@dataclass(frozen=True)
class Report:
    """What :func:`run_report` produced.

    Attributes
    ----------
    table : DataFrame
        One row per surface and direction (``table.csv``).
    strides : DataFrame
        Every stride of every analysed video: ``name, surface`` and the stride columns.
    experiments : DataFrame
        One row per manifest row, :data:`EXPERIMENT_COLUMNS`.
    out_dir : Path
        The report folder.
    files : dict
        Output name -> path.
    """

    table: pd.DataFrame
    strides: pd.DataFrame
    experiments: pd.DataFrame
    out_dir: Path
    files: dict = field(default_factory=dict)

    @property
    def failures(self) -> pd.DataFrame:
        """Rows of :attr:`experiments` that could not be analysed, with their errors."""
        return self.experiments[self.experiments["status"] == "failed"].reset_index(drop=True)

    @property
    def n_cached(self) -> int:
        return int((self.experiments["status"] == "cached").sum())


def _parse_reference(reference: Any) -> tuple[str, int] | None:
    if reference is None:
        return None
    if isinstance(reference, str):
        from wormtrack.report.manifest import parse_direction

        surface, _, direction = reference.partition(":")
        return surface.strip(), (parse_direction(direction) or 1) if direction else 1
    surface, direction = reference
    return str(surface), int(direction)


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="videos", unit="video", disable=not enabled or total == 0, file=sys.stderr,
                dynamic_ncols=True, leave=False)


def _save_figures(out_dir: Path, name: str, figure, formats: tuple[str, ...]) -> bytes:
    """Write ``figures/NAME.<format>`` for each format; return PNG bytes for the page."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    try:
        # The figures lay themselves out (tight_layout): no bbox_inches="tight", which draws twice.
        figure.savefig(buffer, format="png", dpi=FIGURE_DPI)
        png = buffer.getvalue()
        for fmt in formats:
            path = out_dir / "figures" / f"{name}.{fmt}"
            if fmt == "png":
                atomic_write(path, lambda tmp: tmp.write_bytes(png))
            else:
                atomic_write(path, lambda tmp: figure.savefig(tmp, format=fmt, metadata={"Date": None} if fmt == "svg" else None))
    finally:
        plt.close(figure)
    return png


def _write_trajectory_figure(folder: Path, name: str, trajectory: pd.DataFrame, strides: pd.DataFrame | None, *,
                             cached: bool) -> Path:
    """``folder/trajectory.png``, the figure-11 view ``wormtrack analyze`` writes; kept when still current.

    A cached video's figure is drawn again only when it is missing or older than the
    tables it shows (the cache has already checked that those are the saved ones).
    """
    from wormtrack.analyze import plot_trajectory

    path = folder / "trajectory.png"
    sources = [folder / f for f in ("trajectory.csv", "strides.csv") if (folder / f).is_file()]
    if cached and path.is_file() and all(path.stat().st_mtime_ns >= s.stat().st_mtime_ns for s in sources):
        return path
    return save_figure(path, plot_trajectory(trajectory, strides, title=name))


def _scheduler_label(scheduler: Any) -> str | None:
    if scheduler is None or isinstance(scheduler, str):
        return scheduler
    return getattr(getattr(scheduler, "scheduler", None), "address", None) or repr(scheduler)


def _check_arguments(jobs, scheduler, n_resamples, confidence, figure_formats) -> None:
    check_all(
        [
            None if jobs is None or (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1)
            else f"jobs must be a whole number >= 1, got {jobs!r}",
            None if scheduler is None or isinstance(scheduler, str) and scheduler.strip() or hasattr(scheduler, "submit")
            else f"scheduler must be a Dask scheduler address or a distributed.Client, got {scheduler!r}",
            None if isinstance(n_resamples, int) and n_resamples >= 10 else f"n_resamples must be >= 10, got {n_resamples!r}",
            None if 0 < confidence < 1 else f"confidence must lie in (0, 1), got {confidence!r}",
            None if set(figure_formats) <= {"png", "svg", "pdf"} else f"figure_formats must be png, svg or pdf, got {figure_formats!r}",
        ],
        context="run_report",
    )


def run_report(
    manifest: str | os.PathLike | pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    scheduler: Any = None,
    cache: bool = True,
    with_paper: bool = False,
    progress: bool = True,
    config: Any = None,
    analyze: AnalyzeFn | None = None,
    reference: str | tuple[str, int] | None = ("HDPE", 1),
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    title: str | None = None,
    figure_formats: tuple[str, ...] = ("png", "svg"),
) -> Report:
    """Analyse every experiment of a manifest and compare the surfaces.

    Parameters
    ----------
    manifest : path-like or DataFrame
        A manifest file (:func:`~wormtrack.report.load_manifest`) or its table.
    out_dir : path-like
        Report folder; created. Holds ``table.csv``, ``table.md``, ``report.html``,
        ``report.json``, ``figures/*.png|svg`` and ``videos/NAME/`` per experiment
        (``strides.csv``, ``trajectory.csv``, ``summary.json``, ``cache.json`` and the
        figure-11 view ``trajectory.png``).
    jobs : int, optional
        Local worker processes (default: the cores available); 1 runs in this
        process. Ignored when ``scheduler`` is given.
    scheduler : str or distributed.Client, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``) or a client:
        the videos are analysed on that cluster, whose workers must be able to read
        the video paths.
    cache : bool
        Reuse a video's saved results when its cache key (video SHA-256, settings,
        analysis, version) is unchanged. False re-analyses everything (and still
        saves the keys).
    with_paper : bool
        Add the paper's table 2 (columns ``paper_*``) beside the measured values.
    progress : bool
        Progress bar over videos on stderr.
    config : AnalysisConfig, optional
        Settings of the analysis shared by all videos; the manifest's per-video
        values replace fields of the same name.
    analyze : callable, optional
        The analysis of one experiment, ``fn(experiment, config)``
        (:data:`~wormtrack.report.batch.AnalyzeFn`); default
        :func:`~wormtrack.report.batch.analyze_experiment`. It must be picklable
        (a module-level function) for the process pool and Dask.
    reference : "SURFACE[:DIRECTION]" or (surface, direction) or None
        Row the speeds are compared with (default HDPE forward; the first row when
        that is absent; None: no comparison).
    n_resamples, confidence, seed
        Bootstrap settings (:func:`~wormtrack.report.bootstrap_mean_difference`).
    title : str, optional
        Heading of the HTML page (default from the folder name).
    figure_formats : tuple of str
        Files written for each figure in ``figures/`` (``png``, ``svg``, ``pdf``);
        the page embeds PNG whatever this says.

    Returns
    -------
    Report

    Raises
    ------
    InputError
        For an unusable manifest file or argument, or an unreachable scheduler.
        A video that cannot be analysed never raises: it is listed as failed.

    Examples
    --------
    >>> report = run_report("datasets/samples/manifest.csv", "reports/samples", with_paper=True)  # doctest: +SKIP
    >>> report.table[["surface", "direction", "speed_m_s_mean"]]  # doctest: +SKIP
    """
    _check_arguments(jobs, scheduler, n_resamples, confidence, figure_formats)
    ref = _parse_reference(reference)
    manifest_path = None
    if isinstance(manifest, pd.DataFrame):
        missing = {"row", "name", "video", "surface", "error"} - set(manifest.columns)
        check_all([f"manifest table lacks column {c!r} (make it with load_manifest)" for c in sorted(missing)],
                  context="run_report")
        table_in = manifest.reset_index(drop=True)
    else:
        manifest_path = Path(manifest)
        table_in = load_manifest(manifest_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"output folder {out_dir} is a file")
    if analyze is None:
        analyze = analyze_experiment
        if config is None:
            from wormtrack.analyze import AnalysisConfig

            # The same settings spelled two ways (None, or the defaults) share a cache key.
            config = AnalysisConfig()
        elif type(config).__name__ != "AnalysisConfig":
            raise InputError(f"config must be a wormtrack.analyze.AnalysisConfig, not {type(config).__name__}")
    jobs = default_jobs() if jobs is None else jobs
    started = time.perf_counter()

    results: dict[str, ExperimentResult] = {}
    errors: dict[str, str] = {}
    experiments: dict[str, Experiment] = {}
    hashes: dict[str, dict[str, str | None]] = {}
    keys: dict[str, str] = {}
    tasks: list[_Task] = []
    code = code_fingerprint(analyze)
    bar = _progress(len(table_in), progress)
    try:
        for row in table_in.to_dict("records"):
            name = row["name"]
            if row.get("error"):
                errors[name] = str(row["error"])
                bar.update()
                continue
            if row.get("skip"):
                bar.update()
                continue
            experiment = Experiment.from_row(row)
            experiments[name] = experiment
            sidecar = Path(experiment.video).with_suffix(".json")
            try:
                hashes[name] = {"video": source_sha256(experiment.video),
                                "sidecar": file_sha256(sidecar) if sidecar.is_file() else None}
            except OSError as error:
                errors[name] = f"cannot read {error.filename or experiment.video}: {error.strerror or error}"
                bar.update()
                continue
            twin = next((other for other, seen in hashes.items() if other != name and seen["video"] == hashes[name]["video"]), None)
            if twin is not None:
                # The same footage twice would count its strides twice in every statistic.
                errors[name] = f"the same video as {twin} (listed twice in the manifest); not counted again"
                del experiments[name], hashes[name]
                bar.update()
                continue
            keys[name] = cache_key(hashes[name], experiment, config, analyze, code=code)
            hit = load_cached(out_dir / "videos" / name, keys[name], name) if cache else None
            if hit is not None:
                results[name] = hit
                bar.update()
            else:
                tasks.append(_Task(experiment, config, analyze))
        for result in execute(tasks, jobs=jobs, scheduler=scheduler):
            name = result.name
            results[name] = result
            if result.ok:
                folder = out_dir / "videos" / name
                save_result(folder, result, key=keys[name], experiment=experiments[name], inputs=hashes[name], config=config)
                # The statistics use the tables as saved (9 significant digits), so that a
                # re-run from the cache gives the same report to the last digit.
                saved = load_cached(folder, keys[name], name)
                if saved is not None:
                    results[name] = replace(saved, cached=False, elapsed_s=result.elapsed_s)
            bar.update()
    finally:
        bar.close()

    # Per-experiment status in manifest order, and every stride labelled by video and surface.
    status_rows, stride_parts = [], []
    for row in table_in.to_dict("records"):
        name = row["name"]
        result = results.get(name)
        error = errors.get(name) or (result.error if result is not None else None)
        skipped = row.get("skip") if error is None else None
        if result is None and error is None and not skipped:
            error = "not analysed (interrupted)"
        ok = error is None and not skipped
        label = group_label(row["surface"], row.get("incline_deg")) if row["surface"] else row["surface"]
        strides = result.strides if ok else None
        if ok and len(strides):
            stride_parts.append(strides.assign(name=name, surface=label))
        status_rows.append({
            "row": int(row["row"]), "name": name, "video": row["video"], "surface": label,
            "direction": int(row["direction"]) if row.get("direction") is not None else 0,
            "status": "skipped" if skipped else "failed" if not ok else ("cached" if result.cached else "analysed"),
            "strides": int(len(strides)) if ok else None,
            "elapsed_s": float(result.elapsed_s) if result is not None else math.nan,
            "error": error,
            "warnings": list(result.warnings) if result is not None else [],
            "note": skipped or "",
        })
        if ok and row.get("direction") in (1, -1) and len(strides) and not (strides["direction"] == row["direction"]).any():
            status_rows[-1]["warnings"].append(
                f"the manifest says {'forward' if row['direction'] > 0 else 'backward'} but no stride went that way")
    experiment_table = pd.DataFrame(status_rows, columns=list(EXPERIMENT_COLUMNS))
    experiment_table["strides"] = experiment_table["strides"].astype("Int64")
    all_strides = (pd.concat(stride_parts, ignore_index=True) if stride_parts
                   else pd.DataFrame(columns=["name", "surface", *STRIDE_COLUMNS]))
    all_strides = all_strides[["name", "surface", *STRIDE_COLUMNS]]

    surfaces = list(dict.fromkeys(s for s in experiment_table["surface"] if isinstance(s, str)))
    table = surface_table(all_strides.rename(columns={"name": "video"}), reference=ref, n_resamples=n_resamples,
                          confidence=confidence, seed=seed, surfaces=surfaces)
    if with_paper:
        table = with_paper_values(table)
    table["direction"] = table["direction"].astype("int64")

    files = _write_outputs(
        out_dir, table=table, strides=all_strides, experiments=experiment_table, results=results,
        with_paper=with_paper, manifest_path=manifest_path, title=title, figure_formats=tuple(figure_formats),
        settings={
            "jobs": jobs if scheduler is None else None,
            "scheduler": _scheduler_label(scheduler),
            "cache": cache, "with_paper": with_paper, "reference": list(ref) if ref else None,
            "n_resamples": n_resamples, "confidence": confidence, "seed": seed,
            "analysis": _function_name(analyze), "config": _config_record(config),
        },
        wall_s=time.perf_counter() - started,
    )
    return Report(table=table, strides=all_strides, experiments=experiment_table, out_dir=out_dir, files=files)


def _write_outputs(out_dir: Path, *, table: pd.DataFrame, strides: pd.DataFrame, experiments: pd.DataFrame,
                   results: Mapping[str, ExperimentResult], with_paper: bool, manifest_path: Path | None,
                   title: str | None, settings: dict, wall_s: float, figure_formats: tuple[str, ...]) -> dict[str, Path]:
    from wormtrack import __version__

    files: dict[str, Path] = {}
    files["table.csv"] = save_csv(out_dir / "table.csv", table)
    files["strides.csv"] = save_csv(out_dir / "strides.csv", strides)
    failures = [(r["name"], r["error"]) for r in experiments.to_dict("records") if r["status"] == "failed"]
    files["table.md"] = save_text(out_dir / "table.md", markdown_table(table, with_paper=with_paper, failures=failures))

    ok_names = [n for n in experiments["name"] if n in results and results[n].ok]
    trajectories = {n: results[n].trajectory for n in ok_names if results[n].trajectory is not None}
    status_of = dict(zip(experiments["name"], experiments["status"]))
    for name, trajectory in trajectories.items():
        files[f"videos/{name}/trajectory.png"] = _write_trajectory_figure(
            out_dir / "videos" / name, name, trajectory, results[name].strides, cached=status_of[name] == "cached")
    surface_of = dict(zip(experiments["name"], experiments["surface"]))
    direction_of = dict(zip(experiments["name"], experiments["direction"]))
    titles = {n: f"{n} ({surface_of[n]})" for n in trajectories}
    # One colour per surface and direction, made once: every figure and table swatch uses it.
    colors = group_colors(table)
    groups = {n: (surface_of[n], int(direction_of[n])) for n in trajectories if (surface_of[n], direction_of[n]) in colors}
    figures = {
        "Stride period, length and speed per surface": (
            "Means ± one standard deviation over strides" + ("; black diamonds: the paper's table 2." if with_paper else "."),
            _save_figures(out_dir, "surfaces", plot_surface_bars(table, colors=colors), figure_formats),
        ),
        "Speed against stride length": (
            "Every stride, in its surface and direction's colour; circles forward, triangles backward.",
            _save_figures(out_dir, "speed_vs_length", plot_speed_vs_length(strides, colors=colors), figure_formats),
        ),
        "Trajectories": (
            "Back (blue) and front (red) casings and the centre of mass (magenta) of every analysed video; a panel's "
            "top edge has its surface and direction's colour (none for a video that changes direction).",
            _save_figures(out_dir, "trajectories",
                          plot_trajectory_grid(trajectories, titles=titles, groups=groups, colors=colors), figure_formats),
        ),
    }
    for stem in ("surfaces", "speed_vs_length", "trajectories"):
        for fmt in figure_formats:
            files[f"figures/{stem}.{fmt}"] = out_dir / "figures" / f"{stem}.{fmt}"

    record = provenance(settings=settings, inputs={"manifest": display_path(manifest_path)} if manifest_path else None)
    n_failed = len(failures)
    meta = {
        "manifest": display_path(manifest_path) if manifest_path else "(table)",
        "created (UTC)": record["created_utc"],
        "wormtrack": __version__,
        "videos": f"{len(experiments)} ({int((experiments['status'] == 'cached').sum())} from cache, {n_failed} failed"
                  + (f", {int((experiments['status'] == 'skipped').sum())} skipped" if (experiments["status"] == "skipped").any() else "")
                  + ")",
        "strides": len(strides),
        "reference": row_label(*settings["reference"]) if settings["reference"] else "none",
    }
    page = render_html(title=title or f"wormtrack report: {out_dir.resolve().name}", table=table,
                       experiments=experiments, figures=figures, with_paper=with_paper, meta=meta, colors=colors)
    files["report.html"] = save_text(out_dir / "report.html", page)
    files["report.json"] = out_dir / "report.json"
    save_json(files["report.json"], {
        "provenance": record,
        "wall_s": wall_s,
        "videos": [
            {**{k: r[k] for k in ("row", "name", "video", "surface", "status", "strides", "elapsed_s", "error", "warnings", "note")},
             "video": display_path(r["video"]) if r["video"] else None,
             "strides": None if pd.isna(r["strides"]) else int(r["strides"]),
             "folder": f"videos/{r['name']}" if r["status"] in ("analysed", "cached") else None}
            for r in experiments.to_dict("records")
        ],
        "table": table.to_dict("records"),
        "paper_columns": list(PAPER_COLUMNS) if with_paper else [],
        "files": sorted(files),
    })
    return files
