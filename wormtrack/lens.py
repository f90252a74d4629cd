"""The camera's lens: OpenCV's camera model, calibrated from views of a checkerboard.

A wide lens bends straight lines (barrel distortion) or pulls the corners outwards
(pincushion): a scale measured in the middle of the frame is then wrong at its edges,
by percents with a phone or action camera. :func:`calibrate_camera` fits OpenCV's
model (``cv2.calibrateCamera``: the pinhole matrix ``K`` and radial/tangential
coefficients; ``"rational"`` adds three more radial terms; ``"fisheye"`` is
``cv2.fisheye``) to a checkerboard held at several poses; ``wormtrack calibrate camera``
writes it to ``camera.json``. Measured points are then undistorted
(:meth:`CameraModel.undistort_points`, ``cv2.undistortPoints`` with ``P = K``): the
pixel coordinates an ideal pinhole camera with the same ``K`` would have seen. Only
the points are corrected, never whole frames, so tracking keeps its speed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from wormtrack.errors import InputError, check_all

__all__ = ["CameraModel", "calibrate_camera", "load_camera", "save_camera"]

LensModel = Literal["standard", "rational", "fisheye"]


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera: pinhole matrix and distortion coefficients (OpenCV's conventions).

    Attributes
    ----------
    matrix : ndarray, shape (3, 3)
        ``K``: focal lengths and principal point, pixels.
    distortion : ndarray
        ``(k1, k2, p1, p2, k3[, k4, k5, k6])`` for the standard and rational models,
        ``(k1, k2, k3, k4)`` for the fisheye model.
    model : {"standard", "rational", "fisheye"}
    image_size : (width, height)
        Size of the images it was calibrated on; points of other sizes are refused.
    rms_px : float
        RMS reprojection error of the calibration, pixels.
    details : dict
        Views used and skipped, per-view errors, for the record.
    """

    matrix: np.ndarray
    distortion: np.ndarray
    model: LensModel = "standard"
    image_size: tuple[int, int] = (0, 0)
    rms_px: float = float("nan")
    details: dict[str, Any] = field(default_factory=dict)

    def undistort_points(self, x_px, y_px) -> tuple[np.ndarray, np.ndarray]:
        """Where an ideal pinhole camera with the same ``K`` would have seen the points.

        NaN stays NaN. Shapes broadcast like :meth:`wormtrack.calibrate.Calibration.to_metres`.
        """
        x = np.asarray(x_px, float)
        y = np.asarray(y_px, float)
        x, y = np.broadcast_arrays(x, y)
        pts = np.stack([x.ravel(), y.ravel()], axis=-1)
        out = np.full(pts.shape, np.nan)
        good = np.isfinite(pts).all(axis=1)
        if good.any():
            src = pts[good].reshape(-1, 1, 2)
            if self.model == "fisheye":
                dst = cv2.fisheye.undistortPoints(src, self.matrix, self.distortion, P=self.matrix)
            else:
                dst = cv2.undistortPoints(src, self.matrix, self.distortion, P=self.matrix,
                                          criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-6))
            out[good] = dst.reshape(-1, 2)
        return out[:, 0].reshape(x.shape), out[:, 1].reshape(x.shape)

    def check_size(self, size: Sequence[int], name: str = "the video") -> None:
        """Refuse a video whose frame size differs from the calibration's (``K`` is in its pixels)."""
        if tuple(int(v) for v in size) != tuple(self.image_size):
            raise InputError(
                f"{name} is {size[0]}x{size[1]} but the camera was calibrated on {self.image_size[0]}x{self.image_size[1]} "
                "frames; calibrate the camera at this resolution")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (what ``camera.json`` holds)."""
        return {
            "model": self.model,
            "image_size": [int(v) for v in self.image_size],
            "camera_matrix": np.asarray(self.matrix, float).tolist(),
            "distortion": np.asarray(self.distortion, float).ravel().tolist(),
            "rms_px": float(self.rms_px),
            **({"details": self.details} if self.details else {}),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, name: str = "camera") -> CameraModel:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        InputError
            Missing or malformed entries (the message names ``name``).
        """
        try:
            matrix = np.asarray(data["camera_matrix"], float)
            distortion = np.asarray(data["distortion"], float).ravel()
            model = data.get("model", "standard")
            size = tuple(int(v) for v in data["image_size"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{name}: not a camera model (needs camera_matrix, distortion, image_size; "
                             "write one with wormtrack calibrate camera)") from None
        n_coef = {"standard": (4, 5, 8, 12, 14), "rational": (8, 12, 14), "fisheye": (4,)}
        check_all([
            None if matrix.shape == (3, 3) and np.isfinite(matrix).all() and matrix[0, 0] > 0 and matrix[1, 1] > 0
            else "camera_matrix must be a 3x3 matrix with positive focal lengths",
            None if model in n_coef else f"model must be standard, rational or fisheye, not {model!r}",
            None if model not in n_coef or (distortion.size in n_coef[model] and np.isfinite(distortion).all())
            else f"distortion has {distortion.size} coefficients, not a {model} model's",
            None if len(size) == 2 and min(size) > 0 else "image_size must be [width, height]",
        ], context=name)
        return cls(matrix, distortion, model, size, float(data.get("rms_px", float("nan"))), dict(data.get("details") or {}))


def load_camera(path: str | os.PathLike) -> CameraModel:
    """Read ``camera.json`` (written by :func:`save_camera` / ``wormtrack calibrate camera``).

    Parameters
    ----------
    path : str or PathLike
        The file.

    Raises
    ------
    InputError
        Missing, unreadable or malformed file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"camera file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(f"unreadable camera file {path.name}: {error}") from None
    if not isinstance(data, dict):
        raise InputError(f"unreadable camera file {path.name}: expected a JSON object")
    return CameraModel.from_dict(data, name=path.name)


def save_camera(path: str | os.PathLike, camera: CameraModel, *, provenance: dict | None = None) -> Path:
    """Write ``camera`` as JSON, atomically; returns the path.

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    camera : CameraModel
        The lens model.
    provenance : dict, optional
        Recorded under ``"provenance"`` (:func:`wormtrack.outputs.provenance`).
    """
    from wormtrack.outputs import save_json

    return save_json(path, {**({"provenance": provenance} if provenance else {}), **camera.to_dict()})


def _views(source: str | os.PathLike | Iterable[np.ndarray], max_frames: int) -> tuple[list[np.ndarray], str]:
    """Images of the board: a folder of images, or frames sampled over a video."""
    if not isinstance(source, (str, os.PathLike)):
        return list(source), "the images"
    from wormtrack.plane import _sample_frames
    from wormtrack.video import probe_video, read_frames

    path = Path(source)
    if path.is_dir():
        # Every image of a folder is a view (read, in natural order, by the video reader).
        return read_frames(path, probe_video(path).n_frames), path.name
    return list(_sample_frames(path, max_frames)), path.name


def calibrate_camera(
    source: str | os.PathLike | Iterable[np.ndarray],
    pattern: tuple[int, int],
    square_m: float,
    *,
    model: LensModel = "standard",
    max_frames: int = 60,
    min_views: int = 6,
) -> CameraModel:
    """Fit OpenCV's camera model to views of a checkerboard held at different poses.

    Parameters
    ----------
    source : path or iterable of ndarray
        A video (``max_frames`` frames sampled evenly over it), a folder of images, or
        BGR images.
    pattern : (cols, rows)
        Inner corners of the board.
    square_m : float
        Side of a square, metres (sets the poses' units only; the lens model does not
        depend on it).
    model : {"standard", "rational", "fisheye"}
        ``cv2.calibrateCamera`` with 5 coefficients, with ``CALIB_RATIONAL_MODEL`` (8),
        or ``cv2.fisheye.calibrate`` (4).
    max_frames : int
        Frames sampled from a video.
    min_views : int
        Fewest views with the whole board found; fewer is an error (the focal length
        and distortion cannot be told apart from a few poses).

    Returns
    -------
    CameraModel
        ``rms_px`` the RMS reprojection error; ``details`` the views used, skipped and
        each view's error.

    Raises
    ------
    InputError
        Bad arguments, unreadable images, too few views with the board.
    """
    from wormtrack.plane import _check_pattern, find_board_corners

    cols, rows = _check_pattern(pattern)
    check_all([
        None if isinstance(square_m, (int, float)) and math.isfinite(square_m) and square_m > 0 else f"square side must be positive, not {square_m!r}",
        None if model in ("standard", "rational", "fisheye") else f"model must be standard, rational or fisheye, not {model!r}",
        None if min_views >= 3 else "min_views must be >= 3",
    ], context="camera calibration")
    images, name = _views(source, max_frames)
    if not images:
        raise InputError(f"no frames in {name}")
    size = (int(images[0].shape[1]), int(images[0].shape[0]))
    gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
    board = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(cols * rows)]).astype(np.float32) * np.float32(square_m)
    image_points, used, skipped = [], [], []
    for i, image in enumerate(images):
        if (image.shape[1], image.shape[0]) != size:
            raise InputError(f"{name}: the images differ in size ({image.shape[1]}x{image.shape[0]} vs {size[0]}x{size[1]})")
        detection = find_board_corners(image, (cols, rows))
        if detection is None:
            skipped.append(i)
            continue
        image_points.append(detection[0].astype(np.float32))
        used.append(i)
    if len(image_points) < min_views:
        raise InputError(
            f"the {cols}x{rows} checkerboard was found in {len(image_points)} of {len(images)} views of {name}; "
            f"a camera calibration needs at least {min_views}: film the whole board at more poses (tilted, near the corners)")
    if model == "fisheye":
        obj = [board.reshape(-1, 1, 3).astype(np.float64) for _ in image_points]
        img = [p.reshape(-1, 1, 2).astype(np.float64) for p in image_points]
        k, d = np.eye(3), np.zeros((4, 1))
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        try:
            rms, k, d, rvecs, tvecs = cv2.fisheye.calibrate(obj, img, size, k, d, flags=flags,
                                                             criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9))
        except cv2.error as error:
            raise InputError(f"the fisheye calibration did not converge on {name} ({str(error).strip().splitlines()[-1]}); "
                             "try more varied views or `model` standard") from None
        per_view = []
        for o, p, r, t in zip(obj, img, rvecs, tvecs):
            proj, _ = cv2.fisheye.projectPoints(o, r, t, k, d)
            per_view.append(float(np.sqrt(((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2).sum(axis=1).mean())))
    else:
        flags = cv2.CALIB_RATIONAL_MODEL if model == "rational" else 0
        rms, k, d, rvecs, tvecs = cv2.calibrateCamera([board] * len(image_points), image_points, size, None, None, flags=flags)
        per_view = []
        for p, r, t in zip(image_points, rvecs, tvecs):
            proj, _ = cv2.projectPoints(board, r, t, k, d)
            per_view.append(float(np.sqrt(((proj.reshape(-1, 2) - p) ** 2).sum(axis=1).mean())))
    details = {"pattern": [cols, rows], "square_m": float(square_m), "views": len(images), "views_used": used,
               "views_skipped": skipped, "per_view_rms_px": per_view}
    return CameraModel(np.asarray(k, float), np.asarray(d, float).ravel(), model, size, float(rms), details)
