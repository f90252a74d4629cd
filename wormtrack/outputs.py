"""Writing results: atomic files, whole output sets, and provenance metadata.

Every output goes through these helpers, so that an interrupted run never leaves a
half-written file behind (temporary file in the same folder, then ``os.replace``)
and every JSON result records how it was made. Inside :func:`staged_output` the
files of one run are collected in a hidden folder and moved into place together
when the run succeeds, so that a failed or interrupted re-run leaves the previous
set whole instead of a mix of old and new files.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.errors import OutputError, WormtrackError

__all__ = [
    "atomic_write",
    "check_output_dir",
    "deferred_signals",
    "staged_output",
    "save_text",
    "save_json",
    "save_csv",
    "save_figure",
    "OutputError",
    "file_sha256",
    "provenance",
    "to_jsonable",
]


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` and move the result to ``path`` in one step.

    Inside :func:`staged_output`, a path in the staged folder is written into the
    stage instead and moved to ``path`` when the stage is published. The returned
    path is always the final one.

    Parameters
    ----------
    path : str or PathLike
        The file to write; its parent folders are created.
    write : callable
        ``write(tmp_path)`` writes the whole content to the temporary file
        ``tmp_path`` (a :class:`~pathlib.Path` beside ``path``, with its suffix).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputError
        The folder or the file cannot be written.
    """
    final = Path(path)
    path = _STAGE.redirect(final)
    _make_parents(path.parent)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    except OSError as error:
        raise OutputError(f"cannot write into {final.parent}: {error.strerror or error}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        try:
            write(tmp)
        except OSError as error:
            if isinstance(error, WormtrackError):
                raise
            # A full disk, a quota, a device that refuses writes: the user's problem to fix, in one line.
            raise OutputError(f"cannot write {final}: {error.strerror or error}") from None
        # mkstemp makes the file private (0600); outputs get the usual umask-based mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return final


def _make_parents(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"cannot write into {folder}: a file of that name is in the way") from None
    except OSError as error:
        raise OutputError(f"cannot write into {folder}: {error.strerror or error}") from None


def check_output_dir(folder: str | os.PathLike) -> Path:
    """Make sure ``folder`` can take outputs before any work starts.

    Creates it (and its parents) and writes and removes a probe file in it, so that
    a bad output folder (a file, below a file, read-only, a name too long, ``/proc``)
    fails in a second rather than after a long analysis.

    Parameters
    ----------
    folder : str or PathLike
        The output folder.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    OutputError
        The folder cannot be created or written.
    """
    folder = Path(folder)
    try:
        is_file = folder.exists() and not folder.is_dir()
    except OSError as error:
        raise OutputError(f"cannot write into {folder}: {error.strerror or error}") from None
    if is_file:
        raise OutputError(f"the output folder {folder} is a file")
    _make_parents(folder)
    try:
        fd, probe = tempfile.mkstemp(prefix=".wormtrack-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        raise OutputError(f"cannot write into {folder}: {error.strerror or error}") from None
    return folder


class _Stage:
    """The one active stage of this process: final folder, hidden stage folder, excluded subfolders."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.final: Path | None = None
        self.stage: Path | None = None
        self.exclude: tuple[str, ...] = ()

    def redirect(self, path: Path) -> Path:
        with self._lock:
            if self.final is None:
                return path
            try:
                relative = path.resolve().relative_to(self.final)
            except ValueError:
                return path
            if relative.parts and relative.parts[0] in self.exclude:
                return path
            return self.stage / relative


_STAGE = _Stage()


@contextlib.contextmanager
def staged_output(folder: str | os.PathLike, *, exclude: tuple[str, ...] = ()) -> Iterator[Path]:
    """Collect every file written under ``folder`` and publish them together on success.

    Files written through this module's helpers while the context is open go to a
    hidden folder inside it; when the block ends without an exception they are moved
    into ``folder`` (each with ``os.replace``, with SIGINT/SIGTERM held off while
    they move), and files of ``folder`` the run did not write are left alone. When
    the block raises, nothing is moved and the previous outputs stay as they were.

    Parameters
    ----------
    folder : str or PathLike
        The output folder; checked with :func:`check_output_dir` first.
    exclude : tuple of str
        Top-level subfolders written directly (a cache that must survive an
        interrupted run).

    Yields
    ------
    Path
        ``folder``.
    """
    folder = Path(folder)
    created = _missing_folders(folder)
    folder = check_output_dir(folder)
    final = folder.resolve()
    # Inside the folder itself: the same file system (so files move with a rename)
    # and a place already known to be writable.
    stage = Path(tempfile.mkdtemp(prefix=".wormtrack-staging-", dir=final))
    with _STAGE._lock:
        if _STAGE.final is not None:
            shutil.rmtree(stage, ignore_errors=True)
            raise RuntimeError("staged_output does not nest")
        _STAGE.final, _STAGE.stage, _STAGE.exclude = final, stage, tuple(exclude)
    published = False
    try:
        yield folder
        with _STAGE._lock:
            _STAGE.final = None
        _publish(stage, final)
        published = True
    finally:
        with _STAGE._lock:
            _STAGE.final = _STAGE.stage = None
            _STAGE.exclude = ()
        shutil.rmtree(stage, ignore_errors=True)
        if not published:
            # A run that failed leaves no trace: not even the empty folders it made.
            for made in created:
                try:
                    made.rmdir()
                except OSError:
                    break


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, deepest first."""
    missing = []
    try:
        while not folder.exists():
            missing.append(folder)
            if folder.parent == folder:
                break
            folder = folder.parent
    except OSError:  # a name too long: check_output_dir says so
        pass
    return missing


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM for the block, then act on the first that came.

    For steps that must not be cut in half: publishing a run's files, starting a pool
    worker (an interrupt between its start and its registration leaves a process
    nothing can stop). Outside the main thread, where handlers cannot be set, a no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: caught.append(signum)) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)
            elif handler != signal.SIG_IGN:
                raise KeyboardInterrupt


def _publish(stage: Path, final: Path) -> None:
    files = sorted(p for p in stage.rglob("*") if p.is_file())
    with deferred_signals():
        for source in files:
            target = final / source.relative_to(stage)
            _make_parents(target.parent)
            try:
                os.replace(source, target)
            except IsADirectoryError:
                raise OutputError(f"cannot write {target}: a folder of that name is in the way") from None
            except OSError as error:
                if error.errno != errno.EXDEV:
                    raise OutputError(f"cannot write {target}: {error.strerror or error}") from None
                shutil.move(source, target)


def save_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically, as UTF-8.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    text : str
        Its whole content.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, paths and dataclass-like values for ``json``.

    Parameters
    ----------
    value : object
        A mapping, list, tuple, array, numpy scalar, float, path or anything
        ``json`` takes as it is; converted recursively. Non-finite floats become
        ``None`` (JSON ``null``).

    Returns
    -------
    object
        The same value made of dicts, lists, str, int, float, bool and None.
    """
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        # JSON has no NaN; null is what readers in every language understand.
        return None if not np.isfinite(value) else value
    if isinstance(value, Path):
        return str(value)
    return value


def save_json(path: str | os.PathLike, data: Mapping[str, Any]) -> Path:
    """Write ``data`` to ``path`` atomically as indented JSON.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    data : mapping
        The record; numpy values, paths and NaN are converted by :func:`to_jsonable`.

    Returns
    -------
    Path
        ``path``.
    """
    text = json.dumps(to_jsonable(data), indent=2, sort_keys=False) + "\n"
    return save_text(path, text)


def save_csv(path: str | os.PathLike, frame: pd.DataFrame, *, float_format: str | None = "%.9g") -> Path:
    """Write ``frame`` to ``path`` atomically as CSV, without the index.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    frame : DataFrame
        The table.
    float_format : str or None, optional
        The ``%`` format of floats (nine significant digits by default); ``None``
        for pandas' own.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format=float_format))


def save_figure(path: str | os.PathLike, figure, *, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically and close it.

    Parameters
    ----------
    path : str or PathLike
        The file to write; its suffix names the format (``.png`` when it has none).
    figure : matplotlib.figure.Figure
        The figure; closed afterwards if pyplot holds it.
    dpi : int, optional
        Resolution of raster formats, dots per inch.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    try:
        return atomic_write(path, lambda tmp: figure.savefig(tmp, dpi=dpi, format=fmt, bbox_inches="tight"))
    finally:
        # Only a figure made through pyplot is held by it; importing pyplot here would
        # choose a backend for a caller that never asked for one.
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None:
            pyplot.close(figure)


def file_sha256(path: str | os.PathLike, *, chunk_bytes: int = 1 << 20) -> str:
    """The SHA-256 of a file's bytes, read in chunks.

    Parameters
    ----------
    path : str or PathLike
        The file.
    chunk_bytes : int, optional
        How much to read at a time, bytes.

    Returns
    -------
    str
        The hex digest.
    """
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_bytes):
            digest.update(chunk)
    return digest.hexdigest()


def provenance(*, settings: Mapping[str, Any] | None = None, inputs: Mapping[str, str | os.PathLike] | None = None) -> dict[str, Any]:
    """Metadata that says how an output was made: version, settings, input files and their hashes.

    Parameters
    ----------
    settings : mapping, optional
        The settings of the run, recorded under ``"settings"`` (made JSON-ready).
    inputs : mapping of str to path, optional
        Input files (or image sequences) by role, recorded under ``"inputs"`` with
        their path and SHA-256 (``None`` when it cannot be computed).

    Returns
    -------
    dict
        ``wormtrack_version``, ``created_utc``, ``python``, and ``settings`` /
        ``inputs`` when given.
    """
    from wormtrack import __version__

    record: dict[str, Any] = {
        "wormtrack_version": __version__,
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
    }
    if settings is not None:
        record["settings"] = to_jsonable(dict(settings))
    if inputs:
        record["inputs"] = {
            name: {"path": str(p), "sha256": _input_sha256(p)}
            for name, p in inputs.items()
        }
    return record


def _input_sha256(path: str | os.PathLike) -> str | None:
    """A file's hash, an image sequence's (folder or glob) hash, else None."""
    if Path(path).is_file():
        return file_sha256(path)
    from wormtrack.video import source_sha256

    try:
        return source_sha256(path)
    except OSError:  # not an image sequence either (VideoError is an OSError)
        return None
