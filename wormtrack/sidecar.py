"""The sidecar ``VIDEO.json`` beside a video: the settings recorded with it.

:func:`load_sidecar` is the one reader: the analysis takes its defaults from it, the
scale rule its scales (:meth:`wormtrack.calibrate.ScaleSources.from_sidecar`), the
report's manifest the fields a row leaves empty.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from wormtrack.errors import InputError, check_all
from wormtrack.fiducials import DEFAULT_DICTIONARY, dictionary_size, resolve_dictionary, short_name
from wormtrack.plane import parse_board, parse_known_points

__all__ = ["SIDECAR_KEYS", "load_sidecar"]


SIDECAR_KEYS = ("fps", "px_per_m", "front_side", "surface", "marker", "checkerboard", "known", "casing_length_mm", "incline_deg",
                "camera", "direction")
"""Keys of ``VIDEO.json`` wormtrack reads (the analysis, the scale rule, the report's
manifest); any other key is ignored."""


def load_sidecar(video: str | os.PathLike) -> dict[str, Any] | None:
    """The settings in ``VIDEO.json`` beside ``VIDEO.*``, or None when there is none.

    Returns only :data:`SIDECAR_KEYS` that are present and not null, checked:
    ``fps``, ``px_per_m``, ``casing_length_mm`` positive numbers, ``front_side`` right
    or left, ``marker`` an object with a positive ``side_mm`` (and optionally ``id``),
    ``checkerboard`` an object with ``pattern`` ("COLSxROWS" inner corners) and ``square_mm``,
    ``known`` "X1,Y1;X2,Y2;MM", ``direction`` as given (the run's direction, for reports),
    ``camera`` the path of a ``camera.json`` (relative to
    the sidecar; an object there is a description and ignored), ``incline_deg`` a number, ``surface`` a string. Other keys are ignored.

    Parameters
    ----------
    video : str or PathLike
        The video (or image folder); its sidecar is the same path with ``.json``.

    Raises
    ------
    InputError
        The file cannot be read or parsed, is not a JSON object, or holds a bad value
        for a key it uses (the message names the file).
    """
    path = Path(video).with_suffix(".json")
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        reason = error.msg if isinstance(error, json.JSONDecodeError) else str(error)
        raise InputError(f"unreadable sidecar {path.name}: {reason}; fix it, or move it away to analyse without it") from None
    if not isinstance(data, dict):
        raise InputError(f"unreadable sidecar {path.name}: expected a JSON object, got {type(data).__name__}")
    out: dict[str, Any] = {}
    problems = []

    def number(key: str, value: Any, *, positive: bool) -> float | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (positive and value <= 0):
            problems.append(f"{key} must be a {'positive ' if positive else ''}number, not {value!r}")
            return None
        return float(value)

    for key in SIDECAR_KEYS:
        value = data.get(key)
        if value is None:
            continue
        if key in ("fps", "px_per_m", "casing_length_mm"):
            out[key] = number(key, value, positive=True)
        elif key == "incline_deg":
            out[key] = number(key, value, positive=False)
        elif key == "front_side":
            if value not in ("right", "left"):
                problems.append(f"front_side must be 'right' or 'left', not {value!r}")
            out[key] = value
        elif key == "surface":
            out[key] = str(value)
        elif key == "direction":
            out[key] = value  # a label for reports, read by the report's manifest as its direction column
        elif key == "checkerboard":
            try:
                if not isinstance(value, dict):
                    raise InputError(f"checkerboard must be an object with pattern and square_mm, not {value!r}")
                out[key] = {"pattern": parse_board(value.get("pattern", "")),
                            "square_mm": number("checkerboard.square_mm", value.get("square_mm"), positive=True)}
            except InputError as error:
                problems.append(str(error))
        elif key == "known":
            try:
                out[key] = parse_known_points(value)
            except InputError as error:
                problems.append(str(error))
        elif key == "camera":
            # Only a path is a lens model; the renderer's sidecars describe their camera as an object.
            if isinstance(value, str):
                out[key] = str(path.parent / value)
        elif key == "marker":
            if not isinstance(value, dict):
                problems.append(f"marker must be an object with side_mm, not {value!r}")
                continue
            side = number("marker.side_mm", value.get("side_mm"), positive=True)
            try:
                dictionary = resolve_dictionary(value.get("dictionary", DEFAULT_DICTIONARY))
            except InputError as error:
                problems.append(f"marker.dictionary: {error}")
                dictionary = DEFAULT_DICTIONARY
            size = dictionary_size(dictionary)
            marker_id = value.get("id")
            if marker_id is not None and (isinstance(marker_id, bool) or not isinstance(marker_id, int) or not 0 <= marker_id < size):
                problems.append(f"marker.id must be an integer 0-{size - 1} ({short_name(dictionary)}), not {marker_id!r}")
                marker_id = None
            out[key] = {"side_mm": side, "id": marker_id, "dictionary": dictionary}
    check_all(problems, context=f"sidecar {path.name}")
    out["_path"] = str(path)
    return out
