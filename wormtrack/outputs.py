"""Writing results: atomic files and provenance metadata.

Every output goes through these helpers, so that an interrupted run never leaves a
half-written file behind (temporary file in the same folder, then ``os.replace``)
and every JSON result records how it was made.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import tempfile
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = [
    "atomic_write",
    "save_text",
    "save_json",
    "save_csv",
    "save_figure",
    "file_sha256",
    "provenance",
    "to_jsonable",
]


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` and move the result to ``path`` in one step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        # mkstemp makes the file private (0600); outputs get the usual umask-based mode.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def save_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays, paths and dataclass-like values for ``json``."""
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
    text = json.dumps(to_jsonable(data), indent=2, sort_keys=False) + "\n"
    return save_text(path, text)


def save_csv(path: str | os.PathLike, frame: pd.DataFrame, *, float_format: str | None = "%.9g") -> Path:
    return atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format=float_format))


def save_figure(path: str | os.PathLike, figure, *, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    try:
        return atomic_write(path, lambda tmp: figure.savefig(tmp, dpi=dpi, format=fmt, bbox_inches="tight"))
    finally:
        plt.close(figure)


def file_sha256(path: str | os.PathLike, *, chunk_bytes: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_bytes):
            digest.update(chunk)
    return digest.hexdigest()


def provenance(*, settings: Mapping[str, Any] | None = None, inputs: Mapping[str, str | os.PathLike] | None = None) -> dict[str, Any]:
    """Metadata that says how an output was made: version, settings, input files and their hashes."""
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
            name: {"path": str(p), "sha256": file_sha256(p) if Path(p).is_file() else None}
            for name, p in inputs.items()
        }
    return record
