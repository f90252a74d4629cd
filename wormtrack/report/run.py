"""``run_report``: a manifest of experiments and a :class:`ReportConfig` in, a :class:`Report` out.

The run is a short sequence of named steps: read the manifest, plan each row (a
cached result, a task, or the reason it cannot be analysed), analyse the tasks,
lay the outcomes out in manifest order, and compare the surfaces. Writing the
report's files is :func:`wormtrack.report.save_report`'s; the run itself writes only
the per-video cache folders it is given (``cache_dir``), each as soon as its video
is done, so that an interrupted report keeps what it has analysed.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.outputs import file_sha256
from wormtrack.report.aggregate import group_label, surface_table, with_paper_values
from wormtrack.report.batch import (
    AnalyzeFn, Experiment, ExperimentResult, _config_record, _function_name, _Task, analyze_experiment, cache_key,
    code_fingerprint, default_jobs, execute, load_cached, save_result,
)
from wormtrack.report.manifest import load_manifest, parse_direction
from wormtrack.schema import EXPERIMENT_COLUMNS, REPORT_STRIDE_COLUMNS, require_columns
from wormtrack.video import source_sha256

__all__ = ["ReportConfig", "Report", "run_report"]


def _parse_reference(reference: Any) -> tuple[str, int] | None:
    if reference is None:
        return None
    if isinstance(reference, str):
        surface, _, direction = reference.partition(":")
        return surface.strip(), (parse_direction(direction) or 1) if direction else 1
    surface, direction = reference
    return str(surface), int(direction)


@dataclass(frozen=True, kw_only=True)
class ReportConfig:
    """Settings of :func:`run_report` and :func:`~wormtrack.report.save_report`, checked when made.

    Parameters
    ----------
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
    analysis_config : AnalysisConfig, optional
        Settings of the analysis shared by all videos (default
        ``AnalysisConfig()``); each manifest row's own values replace fields of the
        same name (:meth:`wormtrack.report.Experiment.to_config`). Anything picklable
        for a custom ``analyze``.
    analyze : callable, optional
        The analysis of one experiment, ``fn(experiment, analysis_config)``
        (:data:`~wormtrack.report.batch.AnalyzeFn`); default
        :func:`~wormtrack.report.batch.analyze_experiment`. It must be picklable
        (a module-level function) for the process pool and Dask.
    reference : "SURFACE[:DIRECTION]" or (surface, direction) or None
        Row the speeds are compared with (default HDPE forward; the first row when
        that is absent; None: no comparison). Kept as a ``(surface, direction)`` pair.
    n_resamples, confidence, seed
        Bootstrap settings (:func:`~wormtrack.report.bootstrap_mean_difference`).
    title : str, optional
        Heading of the HTML page (default from the folder name).
    figure_formats : tuple of str
        Files written for each figure in ``figures/`` (``png``, ``svg``, ``pdf``);
        the page embeds PNG whatever this says.

    Raises
    ------
    InputError
        Every unusable setting, in one message.
    """

    jobs: int | None = None
    scheduler: Any = None
    cache: bool = True
    with_paper: bool = False
    progress: bool = True
    analysis_config: Any = None
    analyze: AnalyzeFn | None = None
    reference: str | tuple[str, int] | None = ("HDPE", 1)
    n_resamples: int = 2000
    confidence: float = 0.95
    seed: int = 0
    title: str | None = None
    figure_formats: tuple[str, ...] = ("png", "svg")

    def __post_init__(self) -> None:
        jobs, scheduler, formats = self.jobs, self.scheduler, tuple(self.figure_formats)
        check_all(
            [
                None if jobs is None or (isinstance(jobs, int) and not isinstance(jobs, bool) and jobs >= 1)
                else f"`jobs` must be a whole number >= 1, got {jobs!r}",
                None if scheduler is None or isinstance(scheduler, str) and scheduler.strip() or hasattr(scheduler, "submit")
                else f"`scheduler` must be a Dask scheduler address or a distributed.Client, got {scheduler!r}",
                None if isinstance(self.n_resamples, int) and self.n_resamples >= 10
                else f"`n_resamples` must be >= 10, got {self.n_resamples!r}",
                None if 0 < self.confidence < 1 else f"`confidence` must lie in (0, 1), got {self.confidence!r}",
                None if set(formats) <= {"png", "svg", "pdf"} else f"`figure_formats` must be png, svg or pdf, got {formats!r}",
            ],
            context="report settings",
        )
        object.__setattr__(self, "figure_formats", formats)
        object.__setattr__(self, "reference", _parse_reference(self.reference))
        if self.analyze is None:
            if self.analysis_config is None:
                from wormtrack.analyze import AnalysisConfig

                # The same settings spelled two ways (None, or the defaults) share a cache key.
                object.__setattr__(self, "analysis_config", AnalysisConfig())
            elif type(self.analysis_config).__name__ != "AnalysisConfig":
                raise InputError("`analysis_config` must be a wormtrack.analyze.AnalysisConfig, "
                                 f"not {type(self.analysis_config).__name__}")

    @property
    def analysis(self) -> AnalyzeFn:
        """The analysis of one experiment: ``analyze`` or the default."""
        return analyze_experiment if self.analyze is None else self.analyze


@dataclass(frozen=True)
class Report:
    """What :func:`run_report` found; :func:`~wormtrack.report.save_report` writes it.

    Attributes
    ----------
    table : DataFrame
        One row per surface and direction (``table.csv``).
    strides : DataFrame
        Every stride of every analysed video,
        :data:`~wormtrack.schema.REPORT_STRIDE_COLUMNS` (``strides.csv``).
    experiments : DataFrame
        One row per manifest row, :data:`~wormtrack.schema.EXPERIMENT_COLUMNS`.
    results : dict
        A video's name -> its :class:`~wormtrack.report.ExperimentResult` (the
        analysed and cached ones; their trajectories make the figures).
    config : ReportConfig
        The settings of the run.
    manifest : Path or None
        The manifest file (None for a table given directly).
    settings : dict
        The settings as recorded in ``report.json`` (jobs resolved, the analysis'
        name, the analysis settings).
    wall_s : float
        Wall time of the run, s.
    """

    table: pd.DataFrame
    strides: pd.DataFrame
    experiments: pd.DataFrame
    results: dict = field(default_factory=dict, repr=False)
    config: ReportConfig = field(default_factory=ReportConfig, repr=False)
    manifest: Path | None = None
    settings: dict = field(default_factory=dict, repr=False)
    wall_s: float = 0.0

    @property
    def failures(self) -> pd.DataFrame:
        """Rows of :attr:`experiments` that could not be analysed, with their errors."""
        return self.experiments[self.experiments["status"] == "failed"].reset_index(drop=True)

    @property
    def n_cached(self) -> int:
        """How many videos came from the cache."""
        return int((self.experiments["status"] == "cached").sum())


@dataclass
class _Batch:
    """The state of one run, filled step by step: what each manifest row became."""

    config: ReportConfig
    cache_dir: Path
    analyze: AnalyzeFn
    code: str
    results: dict[str, ExperimentResult] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    experiments: dict[str, Experiment] = field(default_factory=dict)
    hashes: dict[str, dict[str, str | None]] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)
    tasks: list[_Task] = field(default_factory=list)

    def plan(self, row: dict[str, Any]) -> bool:
        """A usable row's cached result or its task; an unusable one's error. True when a task is queued."""
        name = row["name"]
        if row.get("error"):
            self.errors[name] = str(row["error"])
            return False
        if row.get("skip"):
            return False
        experiment = Experiment.from_row(row)
        sidecar = Path(experiment.video).with_suffix(".json")
        try:
            hashes = {"video": source_sha256(experiment.video),
                      "sidecar": file_sha256(sidecar) if sidecar.is_file() else None}
        except OSError as error:
            self.errors[name] = f"cannot read {error.filename or experiment.video}: {error.strerror or error}"
            return False
        twin = next((other for other, seen in self.hashes.items() if seen["video"] == hashes["video"]), None)
        if twin is not None:
            # The same footage twice would count its strides twice in every statistic.
            self.errors[name] = f"the same video as {twin} (listed twice in the manifest); not counted again"
            return False
        self.experiments[name], self.hashes[name] = experiment, hashes
        config = self.config.analysis_config
        self.keys[name] = cache_key(hashes, experiment, config, self.analyze, code=self.code)
        hit = load_cached(self.cache_dir / name, self.keys[name], name) if self.config.cache else None
        if hit is not None:
            self.results[name] = hit
            return False
        self.tasks.append(_Task(experiment, config, self.analyze))
        return True

    def keep(self, result: ExperimentResult) -> None:
        """Save a fresh result in its cache folder and keep it as saved."""
        name = result.name
        self.results[name] = result
        if result.ok:
            folder = self.cache_dir / name
            save_result(folder, result, key=self.keys[name], experiment=self.experiments[name], inputs=self.hashes[name],
                        config=self.config.analysis_config)
            # The statistics use the tables as saved (9 significant digits), so that a
            # re-run from the cache gives the same report to the last digit.
            saved = load_cached(folder, self.keys[name], name)
            if saved is not None:
                self.results[name] = replace(saved, cached=False, elapsed_s=result.elapsed_s)


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="videos", unit="video", disable=not enabled or total == 0, file=sys.stderr,
                dynamic_ncols=True, leave=False)


def _scheduler_label(scheduler: Any) -> str | None:
    if scheduler is None or isinstance(scheduler, str):
        return scheduler
    return getattr(getattr(scheduler, "scheduler", None), "address", None) or repr(scheduler)


def check_folder(folder: Path, what: str) -> None:
    """Refuse a folder that is a file (or lies below one) before any work starts.

    Parameters
    ----------
    folder : Path
        The folder outputs go to (it may not exist yet).
    what : str
        What it is, for the message ("output folder").
    """
    for existing in (folder, *folder.parents):
        if existing.exists():
            if not existing.is_dir():
                raise InputError(f"{what} {folder} is a file" if existing == folder else f"{what} {folder} lies below the file {existing}")
            return


def _read_manifest(manifest: str | os.PathLike | pd.DataFrame) -> tuple[pd.DataFrame, Path | None]:
    if isinstance(manifest, pd.DataFrame):
        require_columns(manifest, ("row", "name", "video", "surface", "error"),
                        context="the manifest table (make it with load_manifest)")
        return manifest.reset_index(drop=True), None
    return load_manifest(manifest), Path(manifest)


@contextmanager
def _cache_folder(cache_dir: str | os.PathLike | None) -> Iterator[Path]:
    """``cache_dir``, or a temporary folder the run's results pass through (the same digits either way)."""
    if cache_dir is not None:
        yield Path(cache_dir)
        return
    with tempfile.TemporaryDirectory(prefix="wormtrack-report-") as folder:
        yield Path(folder)


def _outcome(row: dict[str, Any], batch: _Batch) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """A manifest row's line of :attr:`Report.experiments`, and its strides labelled when it was analysed."""
    name = row["name"]
    result = batch.results.get(name)
    error = batch.errors.get(name) or (result.error if result is not None else None)
    skipped = row.get("skip") if error is None else None
    if result is None and error is None and not skipped:
        error = "not analysed (interrupted)"
    ok = error is None and not skipped
    label = group_label(row["surface"], row.get("incline_deg")) if row["surface"] else row["surface"]
    strides = result.strides if ok else None
    status = {
        "row": int(row["row"]), "name": name, "video": row["video"], "surface": label,
        "direction": int(row["direction"]) if row.get("direction") is not None else 0,
        "status": "skipped" if skipped else "failed" if not ok else ("cached" if result.cached else "analysed"),
        "strides": int(len(strides)) if ok else None,
        "elapsed_s": float(result.elapsed_s) if result is not None else math.nan,
        "error": error,
        "warnings": list(result.warnings) if result is not None else [],
        # The manifest's own notes travel with the row: they say what a run is (the samples
        # say where they miss table 2, and why).
        "note": "; ".join(text for text in (skipped, row.get("notes")) if text),
    }
    if ok and row.get("direction") in (1, -1) and len(strides) and not (strides["direction"] == row["direction"]).any():
        status["warnings"].append(
            f"the manifest says {'forward' if row['direction'] > 0 else 'backward'} but no stride went that way")
    return status, strides.assign(name=name, surface=label) if ok and len(strides) else None


def _lay_out(table_in: pd.DataFrame, batch: _Batch) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per-experiment status in manifest order, and every stride labelled by video and surface."""
    outcomes = [_outcome(row, batch) for row in table_in.to_dict("records")]
    experiments = pd.DataFrame([status for status, _ in outcomes], columns=list(EXPERIMENT_COLUMNS))
    experiments["strides"] = experiments["strides"].astype("Int64")
    parts = [strides for _, strides in outcomes if strides is not None]
    strides = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(REPORT_STRIDE_COLUMNS))
    return experiments, strides[list(REPORT_STRIDE_COLUMNS)]


def _compare(strides: pd.DataFrame, experiments: pd.DataFrame, config: ReportConfig) -> pd.DataFrame:
    """The surface table (and the paper's values) of the labelled strides."""
    surfaces = list(dict.fromkeys(s for s in experiments["surface"] if isinstance(s, str)))
    table = surface_table(strides.rename(columns={"name": "video"}), reference=config.reference,
                          n_resamples=config.n_resamples, confidence=config.confidence, seed=config.seed, surfaces=surfaces)
    if config.with_paper:
        table = with_paper_values(table)
    table["direction"] = table["direction"].astype("int64")
    return table


def run_report(
    manifest: str | os.PathLike | pd.DataFrame,
    config: ReportConfig | None = None,
    *,
    cache_dir: str | os.PathLike | None = None,
) -> Report:
    """Analyse every experiment of a manifest and compare the surfaces.

    Parameters
    ----------
    manifest : path-like or DataFrame
        A manifest file (:func:`~wormtrack.report.load_manifest`) or its table.
    config : ReportConfig, optional
        The run's settings (default ``ReportConfig()``).
    cache_dir : path-like, optional
        Folder of the per-video results, ``NAME/`` per experiment (``strides.csv``,
        ``trajectory.csv``, ``summary.json``, ``cache.json``): read when a video's
        cache key is unchanged (and ``config.cache``), written as each video is
        done. A report folder's ``videos/`` (what ``wormtrack report`` uses). None:
        no cache, every video is analysed.

    Returns
    -------
    Report
        Write it with :func:`~wormtrack.report.save_report`.

    Raises
    ------
    InputError
        For an unusable manifest file, a cache folder that is a file, or an
        unreachable scheduler. A video that cannot be analysed never raises: it is
        listed as failed.

    Examples
    --------
    >>> from wormtrack.report import ReportConfig, save_report
    >>> report = run_report("datasets/samples/manifest.csv", ReportConfig(with_paper=True),
    ...                     cache_dir="reports/samples/videos")  # doctest: +SKIP
    >>> save_report(report, "reports/samples")  # doctest: +SKIP
    >>> report.table[["surface", "direction", "speed_m_s_mean"]]  # doctest: +SKIP
    """
    config = ReportConfig() if config is None else config
    if cache_dir is not None:
        check_folder(Path(cache_dir), "cache folder")
    table_in, manifest_path = _read_manifest(manifest)
    jobs = default_jobs() if config.jobs is None else config.jobs
    started = time.perf_counter()
    analyze = config.analysis
    with _cache_folder(cache_dir) as folder:
        batch = _Batch(config, folder, analyze, code_fingerprint(analyze))
        bar = _progress(len(table_in), config.progress)
        try:
            for row in table_in.to_dict("records"):
                if not batch.plan(row):
                    bar.update()  # a queued video's step comes when it is done
            for result in execute(batch.tasks, jobs=jobs, scheduler=config.scheduler):
                batch.keep(result)
                bar.update()
        finally:
            bar.close()
    experiments, strides = _lay_out(table_in, batch)
    table = _compare(strides, experiments, config)
    ref = config.reference
    settings = {
        "jobs": jobs if config.scheduler is None else None,
        "scheduler": _scheduler_label(config.scheduler),
        "cache": config.cache, "with_paper": config.with_paper, "reference": list(ref) if ref else None,
        "n_resamples": config.n_resamples, "confidence": config.confidence, "seed": config.seed,
        "analysis": _function_name(analyze), "config": _config_record(config.analysis_config),
    }
    return Report(table=table, strides=strides, experiments=experiments, results=batch.results, config=config,
                  manifest=manifest_path, settings=settings, wall_s=time.perf_counter() - started)
