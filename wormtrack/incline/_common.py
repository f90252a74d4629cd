"""What the incline modules share: argument checks, JSON numbers, the tracking glue, the lens.

Private: the public names live in :mod:`wormtrack.incline.board`, ``tilt``, ``slide``
and ``friction``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.errors import InputError

#: Gravitational acceleration used throughout (the model's), m/s².
G_M_S2 = 9.81


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _positive(value: Any) -> bool:
    return _finite(value) and float(value) > 0


_RULES = {
    "positive": ("positive", _positive),
    ">= 0": ("a number >= 0", lambda v: _finite(v) and float(v) >= 0),
    "number": ("a number", _finite),
    "integer >= 1": ("an integer >= 1", lambda v: isinstance(v, (int, np.integer)) and v >= 1),
    "integer >= 0": ("an integer >= 0", lambda v: isinstance(v, (int, np.integer)) and v >= 0),
}


def problems(rule: str, values: Mapping[str, Any], *, optional: bool = False) -> list[str | None]:
    """One message per value breaking ``rule`` (a key of ``_RULES``), for :func:`check_all`.

    The messages name each setting by its field name in backticks. With ``optional``,
    ``None`` passes.
    """
    what, ok = _RULES[rule]
    return [None if (optional and v is None) or ok(v) else f"`{name}` must be {what}, not {v!r}" for name, v in values.items()]


def settings_of(config: Any) -> dict[str, Any]:
    """A config's fields for the provenance record.

    Paths become strings; tables (an angle log given as a DataFrame) are left out, and
    so is a lens that was not given; a lens model given as an object is recorded as
    its ``to_dict()``.
    """
    out: dict[str, Any] = {}
    for item in fields(config):
        value = getattr(config, item.name)
        if isinstance(value, pd.DataFrame) or (item.name == "camera" and value is None):
            continue
        if isinstance(value, os.PathLike):
            value = str(value)
        elif hasattr(value, "to_dict") and item.name == "camera":
            value = value.to_dict()
        out[item.name] = value
    return out


def opt(value: Any) -> Any:
    """``None`` for missing / non-finite numbers, a Python float otherwise (JSON-friendly)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def numbers(obj: Any, names: str) -> dict[str, Any]:
    """``{name: opt(obj.name)}`` for the space-separated ``names`` (JSON records)."""
    return {name: opt(getattr(obj, name)) for name in names.split()}


def robust_sigma(values: np.ndarray) -> float:
    """1.4826 × the median absolute deviation of the finite values (NaN for fewer than 3)."""
    values = values[np.isfinite(values)]
    if len(values) < 3:
        return float("nan")
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def angle_of(d: np.ndarray) -> float:
    """Image angle (degrees, folded into (-90, 90]) of a direction ``d`` (image y down)."""
    a = math.degrees(math.atan2(-d[1], d[0]))
    # Fold into (-90, 90]: a line has no sense of direction.
    if a <= -90:
        a += 180
    elif a > 90:
        a -= 180
    return a


# ---------------------------------------------------------------------------------
# Tracking glue


def track(video_path, *, color, n_targets, fps, start_s, end_s, roi) -> pd.DataFrame:
    """Colour-target positions in the long tracking layout (:data:`wormtrack.schema.TRACK_COLUMNS`).

    A target not measured in a frame (``ok == 0``) has NaN positions there.
    """
    from wormtrack.track import TrackConfig, track_targets

    config = TrackConfig(n_targets=n_targets, color=color, fps=fps, start_s=start_s, end_s=end_s, roi=roi)
    tracks = track_targets(video_path, config, progress=False).copy()
    tracks.loc[tracks["ok"] == 0, ["x_px", "y_px"]] = np.nan
    return tracks


def target_arrays(tracks: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, list[int], np.ndarray, np.ndarray]:
    """The long tracking table as arrays: ``frames, t_s, targets, xs, ys``.

    ``xs`` and ``ys`` are ``(n_frames, n_targets)``, frames in increasing order and
    targets by number; NaN where a target was not measured.
    """
    from wormtrack.schema import FRAME, TIME, require_columns

    require_columns(tracks, (FRAME, TIME, "target", "x_px", "y_px"), context="the tracks")
    wide = tracks.pivot(index=FRAME, columns="target", values=["x_px", "y_px"])
    times = tracks.groupby(FRAME)[TIME].first()
    targets = sorted(int(k) for k in tracks["target"].unique())
    xs = np.column_stack([wide[("x_px", k)].to_numpy(float) for k in targets])
    ys = np.column_stack([wide[("y_px", k)].to_numpy(float) for k in targets])
    return times.index.to_numpy(), times.to_numpy(float), targets, xs, ys


def save_result(result: Any, out_dir: str | os.PathLike, stem: str, table: pd.DataFrame, plot, inputs: dict[str, Any]) -> dict[str, Any]:
    """Write ``STEM.json`` (the result and its provenance), ``STEM.csv`` (``table``) and ``STEM.png`` (``plot(result)``)."""
    from pathlib import Path

    from wormtrack.outputs import provenance, save_csv, save_figure, save_json

    out = Path(out_dir)
    record = result.to_dict() | {"provenance": provenance(settings=result.settings, inputs=inputs)}
    return {
        "json": save_json(out / f"{stem}.json", record),
        "csv": save_csv(out / f"{stem}.csv", table),
        "png": save_figure(out / f"{stem}.png", plot(result)),
    }


# ---------------------------------------------------------------------------------
# The lens


def load_lens(camera, video_path):
    """The :class:`wormtrack.lens.CameraModel` of a config's ``camera`` (a path or a model), or None.

    Refuses a model calibrated at another frame size than the video's.
    """
    if camera is None:
        return None
    from wormtrack.lens import CameraModel, load_camera
    from wormtrack.video import probe_video

    model = camera if isinstance(camera, CameraModel) else load_camera(camera)
    info = probe_video(video_path)
    model.check_size((info.width, info.height), info.path.name)
    return model


def undistort(camera, x_px: np.ndarray, y_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points as an ideal pinhole camera would have seen them (unchanged without a lens)."""
    if camera is None:
        return x_px, y_px
    return camera.undistort_points(x_px, y_px)


def camera_problem(camera) -> str | None:
    """A config check: ``camera`` is None, a path or a lens model."""
    from wormtrack.lens import CameraModel

    if camera is None or isinstance(camera, (str, os.PathLike, CameraModel)):
        return None
    return f"`camera` must be the path of a camera.json or a CameraModel, not {type(camera).__name__}"


def check_type(value: Any, kind: type, name: str) -> None:
    """Refuse a config that is not a ``kind`` (a keyword call of the old API, a dict)."""
    if not isinstance(value, kind):
        raise InputError(f"{name} takes a {kind.__name__}, not {type(value).__name__}")
