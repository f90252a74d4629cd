"""Experiment manifests: which videos a report analyses and what is known about each.

A manifest is a CSV file with the columns :data:`~wormtrack.schema.MANIFEST_COLUMNS` (only ``video`` and
``surface`` are required), or the same as TOML, one ``[[experiment]]`` table per
video. Paths are relative to the manifest's folder. A sidecar ``VIDEO.json`` next to
a video (same stem, as the renderer of :mod:`wormtrack.synth` writes and
``wormtrack analyze`` reads) fills the surface, direction, incline, front side and
frame rate a row leaves empty; the row wins where both give a value. A scale
(``px_per_m``, ``marker_mm`` or the extra column ``casing_length_mm``) given in the row
overrides the sidecar's (the extra column ``marker_dict`` names the marker's
dictionary, default ArUco ``DICT_4X4_50``); without one, the analysis takes the scale from the sidecar
itself. A row may give several scales: which one is used is the scale rule of
:func:`wormtrack.calibrate.choose_scale`, the same as for ``wormtrack analyze``. The
extra column ``camera`` names a lens model (``wormtrack calibrate camera``).

A row whose direction is ``none`` (a tilt or slide test sharing the manifest) is
kept with a ``skip`` reason: it is listed in the report but not analysed.

Validation is per row: a row with a missing video or an unusable value keeps its
place in the table with the problem in its ``error`` column, so that a report still
analyses every other row and lists the bad one with its reason.
"""

from __future__ import annotations

import csv
import math
import os
import re
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from wormtrack.errors import InputError
from wormtrack.schema import MANIFEST_COLUMNS, MANIFEST_EXTRA_COLUMNS
from wormtrack.video import is_video_source

__all__ = ["load_manifest", "parse_direction"]

SIDECAR_FILLS = ("surface", "direction", "incline_deg", "front_side", "fps")
"""Fields a sidecar ``VIDEO.json`` fills when the row leaves them empty."""

_DIRECTIONS = {
    "forward": 1, "fwd": 1, "+1": 1, "1": 1, "+": 1,
    "backward": -1, "bwd": -1, "-1": -1, "-": -1,
    "auto": 0, "both": 0, "bidirectional": 0, "": 0,
}
_NOT_CRAWLS = ("none", "static", "tilt", "slide")


def parse_direction(value: Any) -> int:
    """``+1`` (forward), ``-1`` (backward) or ``0`` (auto: the analysis decides per stride).

    Accepts ``forward``/``backward``/``auto`` (also ``both``, ``bidirectional``),
    ``+1``/``-1`` and the numbers 1 and -1. Raises :class:`InputError` for anything
    else (``none``, which marks a run that is not a crawl, is handled by
    :func:`load_manifest`).

    Parameters
    ----------
    value : str, int, float or None
        A manifest's direction cell (None or NaN: auto).
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 0
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if value in (1, -1):
            return int(value)
        raise InputError(f"direction must be forward, backward, auto, +1 or -1, got {value!r}")
    key = str(value).strip().lower()
    if key not in _DIRECTIONS:
        raise InputError(f"direction must be forward, backward, auto, +1 or -1, got {value!r}")
    return _DIRECTIONS[key]


def _blank(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    return isinstance(value, str) and not value.strip()


def _float(name: str, value: Any, *, positive: bool = False) -> float:
    """A manifest cell as a finite (or positive) number; NaN when blank."""
    if _blank(value):
        return math.nan
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if positive and not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be positive, got {value!r}")
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return number


def _int_or_none(name: str, value: Any) -> int | None:
    if _blank(value):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if not number.is_integer():
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(number)


def _front_side(value: Any) -> str | None:
    if _blank(value):
        return None
    side = str(value).strip().lower()
    if side not in ("right", "left"):
        raise ValueError(f"front_side must be 'right' or 'left', got {value!r}")
    return side


def _sidecar_fills(video: Path) -> dict[str, Any]:
    """The labelling fields of the sidecar JSON of ``video`` ({} when there is none).

    The sidecar is read by the one reader, :func:`wormtrack.analyze.load_sidecar`, and
    only :data:`SIDECAR_FILLS` are taken. The scale (px_per_m, marker,
    casing_length_mm) is left to the analysis, which reads the sidecar itself and
    chooses among the scales it holds; the report puts the sidecar's hash in the
    cache key instead.
    """
    from wormtrack.analyze import load_sidecar

    sidecar = load_sidecar(video) or {}
    return {k: sidecar[k] for k in SIDECAR_FILLS if k in sidecar}


def _marker_dict(value: Any) -> str | None:
    from wormtrack.fiducials import resolve_dictionary

    return None if _blank(value) else resolve_dictionary(str(value))


def _resolve_row(raw: Mapping[str, Any], base: Path) -> dict[str, Any]:
    """One validated experiment; problems go to ``error`` instead of raising."""
    problems: list[str] = []
    row: dict[str, Any] = {
        "video": None, "surface": None, "direction": 0, "incline_deg": math.nan, "repeat": None,
        "px_per_m": math.nan, "marker_mm": math.nan, "front_side": None, "notes": "",
        "fps": math.nan, "casing_length_mm": math.nan, "marker_dict": None, "camera": None,
        "anchors": None, "anchor_names": None,
    }
    video_text = raw.get("video")
    video: Path | None = None
    if _blank(video_text):
        problems.append("no video given")
    else:
        video = Path(os.path.expanduser(str(video_text).strip()))
        if not video.is_absolute():
            video = base / video
        video = Path(os.path.normpath(video))
        row["video"] = str(video)
        if not is_video_source(video):
            problems.append(f"video {video_text} not found (looked for {video})")
    sidecar: dict[str, Any] = {}
    if video is not None and is_video_source(video):
        try:
            sidecar = _sidecar_fills(video)
        except ValueError as error:
            problems.append(str(error))

    def value(key: str) -> Any:
        given = raw.get(key)
        return sidecar.get(key) if _blank(given) and key in SIDECAR_FILLS else given

    parsers = {
        "direction": parse_direction,
        "incline_deg": lambda v: _float("incline_deg", v),
        "repeat": lambda v: _int_or_none("repeat", v),
        "px_per_m": lambda v: _float("px_per_m", v, positive=True),
        "marker_mm": lambda v: _float("marker_mm", v, positive=True),
        "front_side": _front_side,
        "fps": lambda v: _float("fps", v, positive=True),
        "casing_length_mm": lambda v: _float("casing_length_mm", v, positive=True),
        "marker_dict": _marker_dict,
    }
    row["skip"] = None
    direction_text = value("direction")
    if isinstance(direction_text, str) and direction_text.strip().lower() in _NOT_CRAWLS:
        # Tilt and slide tests share manifests with crawls; they have no strides.
        row["skip"] = f"direction {direction_text.strip()!r}: not a crawling run"
        parsers.pop("direction")
    for key, parse in parsers.items():
        try:
            row[key] = parse(value(key))
        except ValueError as error:
            origin = "" if not _blank(raw.get(key)) else " (from the sidecar)"
            problems.append(f"{error}{origin}")
    surface = value("surface")
    if _blank(surface):
        problems.append("no surface given (in the row or the video's sidecar)")
    else:
        row["surface"] = str(surface).strip()
    notes = raw.get("notes")
    row["notes"] = "" if _blank(notes) else str(notes).strip()
    camera = raw.get("camera")
    if not _blank(camera):
        camera_path = Path(os.path.expanduser(str(camera).strip()))
        camera_path = camera_path if camera_path.is_absolute() else base / camera_path
        row["camera"] = str(camera_path)
        if not camera_path.is_file():
            problems.append(f"camera file {camera} not found (looked for {camera_path})")
    anchors = raw.get("anchors")
    if not _blank(anchors):
        from wormtrack.analyze_anchors import parse_anchor_spec

        try:
            parse_anchor_spec(str(anchors))
            row["anchors"] = str(anchors).strip()
        except ValueError as error:
            problems.append(str(error))
    names = raw.get("anchor_names")
    row["anchor_names"] = None if _blank(names) else str(names).strip()
    row["error"] = "; ".join(problems) if problems else None
    return row


def _unique_names(videos: list[str | None]) -> list[str]:
    """Folder names for the per-video outputs: the stem, made unique with parent folders or a count."""
    paths = [Path(v) if v else None for v in videos]
    names = [re.sub(r"[^A-Za-z0-9._-]+", "_", p.stem) if p else "row" for p in paths]
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if names.count(name) > 1 and paths[i] is not None and paths[i].parent.name:
            names[i] = re.sub(r"[^A-Za-z0-9._-]+", "_", f"{paths[i].parent.name}-{paths[i].stem}")
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        out.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    # A name given twice may now collide with a later plain one; one more pass settles it.
    if len(set(out)) != len(out):
        out = [f"{i:03d}-{n}" for i, n in enumerate(out)]
    return out


def _read_csv_rows(path: Path) -> list[dict[str, Any]]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            lines = [line for line in handle if line.strip() and not line.lstrip().startswith("#")]
    except UnicodeDecodeError:
        raise InputError(f"manifest {path} is not a UTF-8 text file") from None
    if not lines:
        raise InputError(f"manifest {path} is empty: it needs a header line with at least video,surface")
    reader = csv.DictReader(lines, skipinitialspace=True)
    header = [h.strip() for h in (reader.fieldnames or [])]
    reader.fieldnames = header
    if "video" not in header:
        raise InputError(f"manifest {path} has no 'video' column (its header is {','.join(header)}); "
                         f"the columns are {','.join(MANIFEST_COLUMNS)}")
    rows = []
    for record in reader:
        extra = record.pop(None, None)
        row = {k: (v.strip() if isinstance(v, str) else v) for k, v in record.items()}
        if extra:
            row["_extra"] = extra
        rows.append(row)
    return rows


def _read_toml_rows(path: Path) -> list[dict[str, Any]]:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"manifest {path} is not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"manifest {path} is not valid TOML: {error}") from None
    unknown = sorted(set(data) - {"experiment"})
    if unknown:
        raise InputError(f"manifest {path} has unknown top-level keys {unknown}; list videos in [[experiment]] tables")
    experiments = data.get("experiment", [])
    if not isinstance(experiments, list) or not all(isinstance(e, dict) for e in experiments):
        raise InputError(f"manifest {path}: 'experiment' must be an array of tables ([[experiment]])")
    return [dict(e) for e in experiments]


def load_manifest(path: str | os.PathLike) -> pd.DataFrame:
    """Read and validate a manifest of experiments.

    Parameters
    ----------
    path : path-like
        A ``.csv`` file with the header :data:`~wormtrack.schema.MANIFEST_COLUMNS` (any order, only
        ``video`` and ``surface`` required; lines starting with ``#`` are comments),
        or a ``.toml`` file with one ``[[experiment]]`` table per video holding the
        same keys. Video paths are relative to the manifest's folder.

    Returns
    -------
    DataFrame
        One row per experiment, in file order, with the columns ``row`` (1-based
        position in the file), ``name`` (unique folder name for the per-video
        outputs), ``video`` (absolute path), ``surface``, ``direction`` (+1, -1 or
        0 = auto), ``incline_deg``, ``repeat``, ``px_per_m``, ``marker_mm``,
        ``front_side``, ``notes``, ``fps``, ``casing_length_mm``, ``marker_dict``
        (canonical dictionary name of the marker, :func:`wormtrack.fiducials.resolve_dictionary`),
        ``camera`` (a lens model's path, for ``--camera``; NaN or None where
        unknown) and ``error``: None for a usable row, else why it cannot be used
        (missing video, bad value, unreadable sidecar); ``skip``: None, or why
        the row is not a crawl to analyse (direction ``none``). Columns the
        manifest has beyond these are ignored with a warning. ``px_per_m``,
        ``marker_mm`` and ``casing_length_mm`` are the row's own (never the sidecar's).

    Raises
    ------
    InputError
        If the file is missing or unreadable, has no ``video`` column, or lists no
        experiment at all. Problems of single rows do not raise.

    Examples
    --------
    >>> manifest = load_manifest("datasets/samples/manifest.csv")  # doctest: +SKIP
    >>> manifest.loc[manifest["error"].isna(), ["name", "surface", "direction"]]  # doctest: +SKIP
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"manifest {path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".toml":
        rows = _read_toml_rows(path)
    elif suffix in (".csv", ".txt", ""):
        rows = _read_csv_rows(path)
    else:
        raise InputError(f"manifest {path} must be a .csv or .toml file")
    if not rows:
        raise InputError(f"manifest {path} lists no experiments")
    known = set(MANIFEST_COLUMNS) | set(MANIFEST_EXTRA_COLUMNS)
    unknown = sorted({k for r in rows for k in r if k not in known and k != "_extra"})
    if unknown:
        warnings.warn(f"manifest {path.name}: ignoring unknown columns {', '.join(unknown)}", stacklevel=2)
    base = path.parent.resolve()
    resolved = []
    for i, raw in enumerate(rows, start=1):
        row = _resolve_row(raw, base)
        if raw.get("_extra"):
            extra_msg = f"more fields than the header has ({len(raw['_extra'])} extra)"
            row["error"] = extra_msg if row["error"] is None else f"{row['error']}; {extra_msg}"
        resolved.append({"row": i, **row})
    frame = pd.DataFrame(resolved)
    frame.insert(1, "name", _unique_names([r["video"] for r in resolved]))
    frame["repeat"] = frame["repeat"].astype("Int64")
    frame["direction"] = frame["direction"].astype("int64")
    for column in ("incline_deg", "px_per_m", "marker_mm", "fps", "casing_length_mm"):
        frame[column] = frame[column].astype("float64")
    # Text columns keep None (not NaN) for "unknown", so that tests like `if row["surface"]` work.
    for column in ("video", "surface", "front_side", "camera", "error", "skip", "marker_dict", "anchors", "anchor_names"):
        frame[column] = pd.Series([r[column] for r in resolved], index=frame.index, dtype=object)
    return frame
