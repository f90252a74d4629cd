"""Batch analysis: one experiment -> its stride table, cached, on a process pool or Dask.

The unit of work is :func:`run_experiment`: it calls an analysis function on one
:class:`Experiment` and returns an :class:`ExperimentResult` holding either the
stride table, trajectory and summary, or the error that stopped it. It never
raises, so one bad video cannot abort a batch, and it is a module-level function
of picklable arguments, so the same call runs in-process, in a local
:class:`~concurrent.futures.ProcessPoolExecutor` or on a Dask cluster.

Results are written (by the calling process, so Dask workers need no access to the
output folder) into one folder per video with a cache key: the SHA-256 of the
video file, the experiment's analysis settings, the global analysis configuration,
the analysis function's name, the wormtrack version and a fingerprint of the analysis
code (and the SHA-256 of the video's sidecar JSON, which the analysis reads). A later run whose key is
unchanged loads the folder instead of analysing again; a change to any of those
invalidates it. Failures are not cached: they are retried on the next run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import os
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from wormtrack.cluster import dask_map
from wormtrack.errors import describe_error
from wormtrack.outputs import deferred_signals, file_sha256, provenance, save_csv, save_json, to_jsonable
from wormtrack.schema import SCALE_COLUMNS, STRIDE_COLUMNS, require_columns

__all__ = [
    "Experiment",
    "ExperimentResult",
    "AnalyzeFn",
    "analyze_experiment",
    "run_experiment",
    "cache_key",
    "code_fingerprint",
    "load_cached",
    "save_result",
    "display_path",
    "execute",
    "dask_map",
    "default_jobs",
]

AnalyzeFn = Callable[["Experiment", Any], Any]
"""``fn(experiment, config)`` returning an object with ``strides`` (DataFrame with
:data:`~wormtrack.schema.STRIDE_COLUMNS`), ``trajectory`` (DataFrame or None) and
``summary`` (dict) attributes, a mapping with those keys, or a tuple
``(strides, trajectory, summary)``."""

CACHE_FILE = "cache.json"
# Every scale field of AnalysisConfig: a row's scales replace all of the config's.
_ALL_SCALES = ("px_per_m", "marker_mm", "marker_dict", "casing_length_mm", "board", "square_mm", "known")


@dataclass(frozen=True)
class Experiment:
    """One usable manifest row: a video and what is known about it.

    Settings that are not known are None (NaN in the manifest table).

    Attributes
    ----------
    name : str
        The row's unique name (its folder in the report, ``videos/NAME``).
    video : str
        The video's path.
    surface : str
        The surface it was filmed on.
    direction : int
        +1 (forward), -1 (backward) or 0 (auto: the analysis finds each stride's).
    incline_deg : float, optional
        The board's incline, degrees (forward uphill positive).
    repeat : int, optional
        Repeat number of the run.
    px_per_m, marker_mm, casing_length_mm : float, optional
        The row's scales (:class:`wormtrack.analyze.AnalysisConfig`'s fields of the
        same names); they replace every scale of the shared settings.
    front_side : {"right", "left"}, optional
        Image side of the front casing.
    fps : float, optional
        True frame rate (slow-motion footage).
    camera : str, optional
        A lens model's path (``wormtrack calibrate camera``).
    notes : str
        Free text.
    marker_dict : str, optional
        Dictionary of the ``marker_mm`` marker.
    anchors : str, optional
        What anchors the crawler (``analyze --anchors``: ``tags:DICT:IDS``, ``seeds:...``,
        ``color:N``); default the robot's two casings.
    anchor_names : str, optional
        The anchors' names, comma-separated (``analyze --anchor-names``).
    """

    name: str
    video: str
    surface: str
    direction: int = 0
    incline_deg: float | None = None
    repeat: int | None = None
    px_per_m: float | None = None
    marker_mm: float | None = None
    front_side: str | None = None
    fps: float | None = None
    casing_length_mm: float | None = None
    camera: str | None = None
    notes: str = ""
    marker_dict: str | None = None
    anchors: str | None = None
    anchor_names: str | None = None

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> "Experiment":
        """An experiment from a row of :func:`~wormtrack.report.load_manifest`.

        Parameters
        ----------
        row : mapping
            The row (NaN, None and ``pd.NA`` are "not known").
        """

        def known(value):
            if value is None or value is pd.NA:
                return None
            if isinstance(value, float) and math.isnan(value):
                return None
            return value

        values = {f.name: known(row.get(f.name)) for f in dataclasses.fields(cls)}
        for key in ("incline_deg", "px_per_m", "marker_mm", "fps", "casing_length_mm"):
            if values[key] is not None:
                values[key] = float(values[key])
        values["repeat"] = None if values["repeat"] is None else int(values["repeat"])
        values["direction"] = int(values["direction"] or 0)
        values["notes"] = values["notes"] or ""
        return cls(**values)

    def analysis_settings(self) -> dict[str, Any]:
        """The fields that can change the analysis' numbers (they enter the cache key).

        Surface, direction, repeat and notes only label and group results (the
        analysis finds each stride's direction itself), so renaming a surface does
        not re-analyse its videos.
        """
        keys = ("px_per_m", "marker_mm", "marker_dict", "casing_length_mm", "front_side", "fps", "incline_deg", "camera",
                "anchors", "anchor_names")
        return {k: getattr(self, k) for k in keys if getattr(self, k) is not None}

    def to_config(self, base: Any = None) -> Any:
        """The settings this video is analysed with: an :class:`~wormtrack.analyze.AnalysisConfig`.

        The experiment's own settings (front side, fps, incline, lens, scale) replace
        the fields of the same name of ``base``; scales given for the experiment
        replace every scale of ``base`` (the marker's dictionary goes with the
        marker). Which of several scales is used, and the fallback when one cannot be
        (a marker not found), is the analysis' own scale rule
        (:func:`wormtrack.calibrate.choose_scale`), the same as for ``wormtrack
        analyze`` with those flags: a video gets the same calibration through either
        command. What the row gives no scale for, the analysis takes from the video's
        sidecar. No progress bar of its own unless ``base`` asks for one.

        A tilt or slide row (a manifest's direction ``tilt``, ``slide``, ``none``) is
        analysed by :mod:`wormtrack.incline`: with a
        :class:`~wormtrack.incline.TiltConfig` or :class:`~wormtrack.incline.SlideConfig`
        as ``base``, the row's values of that config's fields (``fps``,
        ``px_per_m``, ``camera``) replace them.

        Parameters
        ----------
        base : AnalysisConfig, TiltConfig or SlideConfig, optional
            The settings shared by every video (default ``AnalysisConfig()``).

        Returns
        -------
        AnalysisConfig, TiltConfig or SlideConfig
            ``base`` with the row's settings.
        """
        from wormtrack.analyze import AnalysisConfig

        base = AnalysisConfig() if base is None else base
        settings = self.analysis_settings()
        if isinstance(base, AnalysisConfig) and settings.get("anchors", "casings").strip().lower() != "casings":
            return self._anchor_config(base, settings)
        settings = {k: v for k, v in settings.items() if k not in ("anchors", "anchor_names")}
        if not isinstance(base, AnalysisConfig):
            names = {f.name for f in dataclasses.fields(base)}
            return dataclasses.replace(base, **{k: v for k, v in settings.items() if k in names})
        changes = {k: v for k, v in settings.items() if k not in SCALE_COLUMNS and k != "marker_dict"}
        if base.progress is None:
            changes["progress"] = False
        row_scales = {k: settings[k] for k in SCALE_COLUMNS if k in settings}
        if row_scales:
            changes.update({k: None for k in _ALL_SCALES})
            changes.update(row_scales)
            if "marker_mm" in row_scales:
                # The marker's dictionary goes with the marker (alone it means nothing).
                changes["marker_dict"] = settings.get("marker_dict")
        return dataclasses.replace(base, **changes)


    def _anchor_config(self, base: Any, settings: dict[str, Any]) -> Any:
        """A row of another crawler: the :class:`~wormtrack.analyze_anchors.AnchorConfig` of its anchors,
        with the row's scale (else the shared settings'), lens, fps and span."""
        from wormtrack.analyze_anchors import AnchorConfig
        from wormtrack.calibrate import ScaleSources

        if any(k in settings for k in SCALE_COLUMNS):
            scale = ScaleSources(px_per_m=settings.get("px_per_m"), marker_mm=settings.get("marker_mm"),
                                 marker_dict=settings.get("marker_dict"))
        else:
            scale = base.scale_sources()
        names = tuple(n.strip() for n in settings["anchor_names"].split(",")) if settings.get("anchor_names") else None
        return AnchorConfig(anchors=settings["anchors"], names=names, scale=scale,
                            camera=settings.get("camera", base.camera), fps=settings.get("fps", base.fps),
                            start_s=base.start_s, end_s=base.end_s, use_sidecar=base.use_sidecar,
                            progress=False if base.progress is None else base.progress)


@dataclass(frozen=True)
class ExperimentResult:
    """Outcome of one experiment: its tables, or the error that stopped the analysis.

    Attributes
    ----------
    name : str
        The experiment's name.
    strides : DataFrame or None
        Its stride table (:data:`~wormtrack.schema.STRIDE_COLUMNS`); None when it failed.
    trajectory : DataFrame or None
        Its trajectory (``trajectory.csv``), when the analysis gives one.
    summary : dict
        The analysis' summary (``summary.json`` less provenance).
    error : str or None
        Why the analysis failed; None when it did not.
    warnings : tuple of str
        Warnings the analysis emitted.
    elapsed_s : float
        Wall time of the analysis, s.
    cached : bool
        Loaded from the cache, not analysed in this run.
    """

    name: str
    strides: pd.DataFrame | None = None
    trajectory: pd.DataFrame | None = None
    summary: dict = field(default_factory=dict)
    error: str | None = None
    warnings: tuple[str, ...] = ()
    elapsed_s: float = 0.0
    cached: bool = False

    @property
    def ok(self) -> bool:
        """The analysis succeeded."""
        return self.error is None


def analyze_experiment(experiment: Experiment, config: Any = None) -> Any:
    """The default analysis: :func:`wormtrack.analyze.analyze_video` on the experiment's video
    (:func:`wormtrack.analyze_anchors.analyze_anchors` for a row with ``anchors``).

    Parameters
    ----------
    experiment : Experiment
        The video and its row's settings.
    config : AnalysisConfig, optional
        The settings shared by every video (None: the defaults); the video is
        analysed with ``experiment.to_config(config)`` (:meth:`Experiment.to_config`).

    Returns
    -------
    Analysis
    """
    from wormtrack.analyze import analyze_video
    from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors

    settings = experiment.to_config(config)
    if isinstance(settings, AnchorConfig):
        return analyze_anchors(experiment.video, settings)
    return analyze_video(experiment.video, settings)


def _unpack(output: Any) -> tuple[pd.DataFrame, pd.DataFrame | None, dict]:
    if isinstance(output, tuple) and len(output) == 3:
        strides, trajectory, summary = output
    elif isinstance(output, Mapping):
        strides, trajectory, summary = output.get("strides"), output.get("trajectory"), output.get("summary", {})
    else:
        strides = getattr(output, "strides", None)
        trajectory = getattr(output, "trajectory", None)
        summary = getattr(output, "summary", {})
    if callable(summary):
        summary = summary()
    if isinstance(trajectory, pd.DataFrame):
        pass
    elif trajectory is not None and hasattr(trajectory, "to_frame"):
        trajectory = trajectory.to_frame()
    if not isinstance(strides, pd.DataFrame):
        raise TypeError(f"the analysis returned {type(strides).__name__} instead of a stride table")
    require_columns(strides, STRIDE_COLUMNS, context="the analysis' stride table")
    return strides[list(STRIDE_COLUMNS)].reset_index(drop=True), trajectory, dict(summary or {})


@dataclass(frozen=True)
class _Task:
    experiment: Experiment
    config: Any
    analyze: AnalyzeFn


def run_experiment(experiment: Experiment, config: Any = None, analyze: AnalyzeFn | None = None) -> ExperimentResult:
    """Analyse one experiment; never raises (the error goes into the result).

    Warnings the analysis emits are recorded in the result rather than printed, so
    that those of worker processes reach the report. (Python's warning filters are
    process-wide: on a Dask worker running several threads, a warning may be
    recorded against a neighbouring task; with one thread per worker, or processes,
    it is not.)

    Parameters
    ----------
    experiment : Experiment
        The video and its row's settings.
    config : AnalysisConfig or any, optional
        The settings shared by every video, passed to ``analyze``.
    analyze : callable, optional
        ``fn(experiment, config)`` (:data:`AnalyzeFn`); default :func:`analyze_experiment`.

    Returns
    -------
    ExperimentResult
    """
    analyze = analyze_experiment if analyze is None else analyze
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            strides, trajectory, summary = _unpack(analyze(experiment, config))
        except (Exception, SystemExit) as error:  # noqa: BLE001 - isolating failures is the point
            if isinstance(error, SystemExit):
                # An analysis function that calls sys.exit() must not end the whole report.
                error = RuntimeError(f"the analysis called sys.exit({error.code!r})")
            return ExperimentResult(experiment.name, error=describe_error(error),
                                    warnings=tuple(dict.fromkeys(str(w.message) for w in caught)),
                                    elapsed_s=time.perf_counter() - start)
    return ExperimentResult(
        experiment.name, strides=strides, trajectory=trajectory, summary=summary,
        warnings=tuple(dict.fromkeys(str(w.message) for w in caught)), elapsed_s=time.perf_counter() - start,
    )


def _run_task(task: _Task) -> ExperimentResult:
    return run_experiment(task.experiment, task.config, task.analyze)


def _config_record(config: Any) -> Any:
    if config is None:
        return None
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {"type": type(config).__qualname__, **to_jsonable(dataclasses.asdict(config))}
    if isinstance(config, Mapping):
        return to_jsonable(dict(config))
    return repr(config)


def _function_name(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"


def code_fingerprint(analyze: AnalyzeFn) -> str:
    """SHA-256 of the analysis code: wormtrack's modules (less report/ and cli/) and the file defining ``analyze``.

    The version alone would keep stale results across edits of a development tree
    or a patched install; hashing the sources costs a few milliseconds per run.

    Parameters
    ----------
    analyze : callable
        The analysis function (:data:`AnalyzeFn`); its source file counts when it
        lies outside wormtrack.
    """
    source_file = _source_file(analyze)
    package = Path(__file__).resolve().parents[1]
    files = sorted(p for p in package.rglob("*.py") if not {"report", "cli"} & set(p.relative_to(package).parts[:-1]))
    if source_file and Path(source_file).is_file() and package not in Path(source_file).resolve().parents:
        files.append(Path(source_file))
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _source_file(fn: Callable) -> str | None:
    try:
        return inspect.getsourcefile(fn)
    except TypeError:
        return None


def cache_key(inputs: Mapping[str, str | None], experiment: Experiment, config: Any, analyze: AnalyzeFn, *,
              code: str | None = None) -> str:
    """SHA-256 of everything an analysis result depends on (see the module docstring).

    Parameters
    ----------
    inputs : mapping
        Input names (``video``, ``sidecar``) -> their files' SHA-256 (None for an
        absent file).
    experiment : Experiment
        The row; its :meth:`~Experiment.analysis_settings` count.
    config : AnalysisConfig or any
        The settings shared by every video.
    analyze : callable
        The analysis function (its qualified name counts).
    code : str, optional
        :func:`code_fingerprint` of ``analyze`` (computed when not given).
    """
    from wormtrack import __version__

    record = {
        "inputs": dict(inputs),
        "experiment": to_jsonable(experiment.analysis_settings()),
        "config": _config_record(config),
        "analysis": _function_name(analyze),
        "wormtrack_version": __version__,
        "code": code_fingerprint(analyze) if code is None else code,
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True, default=repr).encode()).hexdigest()


def _read_strides(path: Path) -> pd.DataFrame:
    strides = pd.read_csv(path)
    require_columns(strides, STRIDE_COLUMNS, context=str(path))
    strides = strides[list(STRIDE_COLUMNS)]
    return strides.astype({"stride": "int64", "direction": "int64"})


def load_cached(folder: str | os.PathLike, key: str, name: str) -> ExperimentResult | None:
    """The result saved in ``folder`` if its cache key is ``key``, else None.

    A damaged, partial or edited folder is a miss (None), never an error.

    Parameters
    ----------
    folder : path-like
        The video's cache folder (``videos/NAME``).
    key : str
        The cache key the result must have (:func:`cache_key`).
    name : str
        The experiment's name, for the result.
    """
    folder = Path(folder)
    try:
        record = json.loads((folder / CACHE_FILE).read_text(encoding="utf-8"))
        if record.get("key") != key:
            return None
        # Outputs edited (or damaged) since they were written are not the analysis's: re-run it.
        for file_name, digest in record.get("outputs", {}).items():
            if file_sha256(folder / file_name) != digest:
                return None
        if "outputs" not in record:
            return None  # written before outputs were hashed
        strides = _read_strides(folder / "strides.csv")
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        trajectory = pd.read_csv(folder / "trajectory.csv") if (folder / "trajectory.csv").is_file() else None
    except (OSError, ValueError, KeyError, pd.errors.ParserError, pd.errors.EmptyDataError):
        # A damaged or partial folder is a cache miss, never an error.
        return None
    summary.pop("provenance", None)
    return ExperimentResult(name, strides=strides, trajectory=trajectory, summary=summary,
                            warnings=tuple(record.get("warnings", ())), elapsed_s=float(record.get("elapsed_s", 0.0)),
                            cached=True)


def save_result(folder: str | os.PathLike, result: ExperimentResult, *, key: str, experiment: Experiment,
                inputs: Mapping[str, str | None], config: Any) -> None:
    """Write ``strides.csv``, ``trajectory.csv``, ``summary.json`` and the cache key into ``folder``.

    The key is removed first and written last, so an interrupted write is a cache
    miss next time.

    Parameters
    ----------
    folder : path-like
        The video's cache folder (created).
    result : ExperimentResult
        A successful result.
    key : str
        Its cache key (:func:`cache_key`).
    experiment : Experiment
        The row, recorded in the provenance.
    inputs : mapping
        Input names -> SHA-256, as for :func:`cache_key`.
    config : AnalysisConfig or any
        The shared settings, recorded in the provenance.
    """
    folder = Path(folder)
    (folder / CACHE_FILE).unlink(missing_ok=True)
    settings = {"experiment": {**dataclasses.asdict(experiment), "video": display_path(experiment.video)},
                "config": _config_record(config)}
    record = provenance(settings=settings)
    paths = {"video": display_path(experiment.video), "sidecar": display_path(Path(experiment.video).with_suffix(".json"))}
    record["inputs"] = {name: {"path": paths.get(name), "sha256": sha} for name, sha in inputs.items() if sha}
    save_csv(folder / "strides.csv", result.strides)
    if result.trajectory is not None:
        save_csv(folder / "trajectory.csv", result.trajectory)
    else:
        (folder / "trajectory.csv").unlink(missing_ok=True)
    save_json(folder / "summary.json", {**result.summary, "provenance": record})
    outputs = {name: file_sha256(folder / name) for name in ("strides.csv", "trajectory.csv", "summary.json")
               if (folder / name).is_file()}
    save_json(folder / CACHE_FILE, {"key": key, "inputs": dict(inputs), "outputs": outputs, "elapsed_s": result.elapsed_s,
                                    "warnings": list(result.warnings)})


def display_path(path: str | os.PathLike) -> str:
    """``path`` relative to the working directory when it lies below it, else absolute.

    Recorded paths then read ``datasets/samples/x.mp4`` in a report made from the
    repository, not the absolute path of one machine.

    Parameters
    ----------
    path : path-like
        A file's path.
    """
    path = Path(path).absolute()
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return str(path)


def default_jobs() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _failure(task: _Task, message: str) -> ExperimentResult:
    return ExperimentResult(task.experiment.name, error=message)


_DIED = "the worker process died while analysing this video (a crash or out of memory)"


def _pool_context():
    """Start method of the local pool: ``forkserver`` where there is one.

    ``fork`` copies the calling process with whatever OpenCV, FFmpeg or BLAS thread
    pools it has started (a report run from a notebook or a test that decoded a
    video); a child that touches such a pool can deadlock on a lock whose owner
    thread was not copied. A fork server is a clean, single-threaded process that
    has imported this module once, so workers start fast and safe.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context()  # spawn (Windows, macOS default)
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["wormtrack.report.batch"])
    # The fork server and the workers it forks inherit a blocked SIGINT: Ctrl-C is the
    # parent's to handle (it stops the pool), instead of a traceback from every process
    # of the group, the fork server's own while it is importing. Blocked, not ignored:
    # a Ctrl-C during the start-up reaches this process as soon as it is unblocked.
    from multiprocessing import forkserver

    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return context


def _die_with_parent(parent_pid: int) -> None:
    """Pool initializer: a worker ends when the report process that started it dies.

    Without it, a report killed with SIGKILL leaves its workers running for minutes,
    holding the caller's terminal or pipe. A worker's parent is the fork server, which
    itself lives as long as any worker does, so the kernel's parent-death signal
    cannot tell; a watcher thread looks for the report process instead.
    """

    def watch() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(parent_pid, 0)
            except ProcessLookupError:
                os.kill(os.getpid(), signal.SIGKILL)
            except PermissionError:  # pragma: no cover - the pid was reused by another user's process
                os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="wormtrack-parent-watch", daemon=True).start()


def _new_pool(workers: int) -> ProcessPoolExecutor:
    with deferred_signals():
        return ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context(), initializer=_die_with_parent,
                                   initargs=(os.getpid(),))


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop at once: queued tasks cancelled, running workers killed (an interrupted report)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()


def _run_pool(tasks: Sequence[_Task], jobs: int) -> Iterator[ExperimentResult]:
    """Run on a local process pool, at most ``jobs`` tasks in flight.

    Keeping no queue inside the pool bounds what a crashing worker takes down with
    it: when the pool breaks, each task that was in flight is re-run alone in a
    fresh process, which names the culprit, and the rest continue in a new pool.
    """
    pending = list(tasks)[::-1]
    while pending:
        suspects: list[_Task] = []
        pool = _new_pool(min(jobs, len(pending)))
        try:
            running: dict = {}
            while pending or running:
                while pending and len(running) < jobs and not suspects:
                    task = pending.pop()
                    try:
                        with deferred_signals():  # submit starts the workers
                            running[pool.submit(_run_task, task)] = task
                    except BrokenProcessPool:  # a worker died since the last wait
                        suspects.append(task)
                if not running and not suspects:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED) if running else (set(), set())
                for future in done:
                    task = running.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool:
                        suspects.append(task)
                    except Exception as error:  # noqa: BLE001 - e.g. a task that cannot be pickled
                        yield _failure(task, describe_error(error))
                if suspects:
                    suspects.extend(running.values())
                    running.clear()
                    break
        except BaseException:
            _stop_pool(pool)
            raise
        pool.shutdown(wait=True)
        for task in suspects:
            alone = _new_pool(1)
            try:
                with deferred_signals():
                    future = alone.submit(_run_task, task)
                yield future.result()
            except BrokenProcessPool:
                yield _failure(task, _DIED)
            except Exception as error:  # noqa: BLE001
                yield _failure(task, describe_error(error))
            except BaseException:
                _stop_pool(alone)
                raise
            alone.shutdown(wait=True)


def _run_dask(tasks: Sequence[_Task], scheduler: Any) -> Iterator[ExperimentResult]:
    """Run on a Dask distributed cluster; a task whose worker dies is reported, not raised."""
    for index, result, error in dask_map(_run_task, tasks, scheduler, name="wormtrack-report"):
        yield result if error is None else _failure(tasks[index], error)


def execute(tasks: Iterable[_Task], *, jobs: int, scheduler: Any = None) -> Iterator[ExperimentResult]:
    """Run tasks and yield their results as they complete (in no fixed order).

    Parameters
    ----------
    tasks : iterable of _Task
        The experiments with their settings and analysis.
    jobs : int
        Local worker processes; 1 runs in this process, more on a local process pool.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address or client; wins over ``jobs``.
    """
    tasks = list(tasks)
    if not tasks:
        return iter(())
    if scheduler is not None:
        return _run_dask(tasks, scheduler)
    if jobs == 1:
        return (_run_task(t) for t in tasks)
    return _run_pool(tasks, jobs)
