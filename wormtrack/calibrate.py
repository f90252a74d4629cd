"""Pixels to metres on the surface plane, and the travel axis.

A :class:`Calibration` is a plane homography from image pixels to metres on the surface
the robot (or cart, or block) moves on. It can come from

- a known scale (:meth:`Calibration.from_scale`), optionally with non-square pixels;
- an ArUco marker (``DICT_4X4_50``) of known side lying on the surface
  (:meth:`Calibration.from_marker`): corners detected to sub-pixel precision in several
  frames and averaged, then the homography of the surface plane (which also corrects a
  camera that does not look straight down);
- an object of known length (:meth:`Calibration.from_length`,
  :meth:`Calibration.from_points`), e.g. a casing measured along the travel axis.

Pixel aspect: ``pixel_aspect`` is the width of one pixel divided by its height (the
video's sample aspect ratio). ``px_per_m`` is then the vertical scale (pixels per
metre along image y); along x there are ``px_per_m / pixel_aspect`` pixels per metre. Example: ``tracker-osp/two-carts.mp4`` was stretched from 642 to 656
pixels wide, so ``pixel_aspect = 642/656`` and ``px_per_m = 613.5`` give 626.9 px/m
horizontally, as its SOURCE.md says.

Metric axes: with a given scale, x_m and y_m point like the image's x (right) and y
(down), origin at pixel (0, 0). With a marker, the origin is the marker's top-left
corner and the axes run along its top edge (x) and left edge (y), as printed.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

from wormtrack.errors import InputError, check_all

__all__ = ["Calibration", "estimate_travel_axis", "project_onto_axis", "detect_markers", "resolve_calibration"]

ARUCO_DICTIONARY = "DICT_4X4_50"


@dataclass(frozen=True, eq=False)
class Calibration:
    """A map from image pixels to metres on the surface plane.

    Attributes
    ----------
    homography : ndarray
        3x3 matrix ``H`` with ``[x_m, y_m, 1] ~ H @ [x_px, y_px, 1]``.
    method : {"scale", "marker", "length"}
        How it was obtained.
    px_per_m : float
        Nominal scale (pixels per metre along image y; for a marker, the square root of its
        image area over its true area).
    pixel_aspect : float
        Pixel width / height assumed (1.0 for a marker: the homography has it).
    details : dict
        Method-specific facts for the record (marker id, frames used, residuals, ...).
    """

    homography: np.ndarray
    method: Literal["scale", "marker", "length"]
    px_per_m: float
    pixel_aspect: float = 1.0
    details: dict[str, Any] = field(default_factory=dict)

    # -- constructors -----------------------------------------------------------
    @classmethod
    def from_scale(cls, px_per_m: float, *, pixel_aspect: float = 1.0, origin_px: Sequence[float] = (0.0, 0.0)) -> Calibration:
        """A uniform scale: ``px_per_m`` pixels per metre along y, pixels ``pixel_aspect`` wide.

        Examples
        --------
        >>> cal = Calibration.from_scale(613.5, pixel_aspect=642 / 656)
        >>> [round(float(v), 4) for v in cal.to_metres(626.9, 613.5)]
        [1.0, 1.0]
        """
        _check_positive(px_per_m=px_per_m, pixel_aspect=pixel_aspect)
        ox, oy = (float(v) for v in origin_px)
        sx = pixel_aspect / px_per_m
        sy = 1.0 / px_per_m
        h = np.array([[sx, 0.0, -ox * sx], [0.0, sy, -oy * sy], [0.0, 0.0, 1.0]])
        return cls(h, "scale", float(px_per_m), float(pixel_aspect), {"origin_px": [ox, oy]})

    @classmethod
    def from_length(
        cls,
        length_px: float,
        length_m: float,
        *,
        axis: Sequence[float] = (1.0, 0.0),
        pixel_aspect: float = 1.0,
    ) -> Calibration:
        """Scale from an object ``length_m`` long that spans ``length_px`` pixels along ``axis``.

        ``axis`` is the image direction along which the length was measured (it matters
        only with non-square pixels).
        """
        _check_positive(length_px=length_px, length_m=length_m, pixel_aspect=pixel_aspect)
        u = np.asarray(axis, float)
        u = u / np.hypot(*u)
        # One pixel step along u is |(u_x * aspect, u_y)| row-units long.
        rows_per_px = math.hypot(u[0] * pixel_aspect, u[1])
        px_per_m = length_px * rows_per_px / length_m
        cal = cls.from_scale(px_per_m, pixel_aspect=pixel_aspect)
        return cls(cal.homography, "length", px_per_m, pixel_aspect, {"length_px": float(length_px), "length_m": float(length_m), "axis": u.tolist()})

    @classmethod
    def from_points(cls, p1_px: Sequence[float], p2_px: Sequence[float], length_m: float, *, pixel_aspect: float = 1.0) -> Calibration:
        """Scale from two image points ``length_m`` apart on the surface."""
        d = np.asarray(p2_px, float) - np.asarray(p1_px, float)
        length_px = float(np.hypot(*d))
        if length_px == 0:
            raise InputError("the two calibration points coincide")
        return cls.from_length(length_px, length_m, axis=d, pixel_aspect=pixel_aspect)

    @classmethod
    def from_marker(
        cls,
        source: str | os.PathLike | Sequence[np.ndarray],
        side_m: float,
        *,
        marker_id: int | None = None,
        n_frames: int = 10,
        model: Literal["homography", "affine"] = "homography",
    ) -> Calibration:
        """Calibrate from an ArUco ``DICT_4X4_50`` marker of side ``side_m`` on the surface.

        Parameters
        ----------
        source : path or sequence of ndarray
            A video (its first ``n_frames`` frames are used) or BGR images.
        side_m : float
            Side of the marker's black square, metres.
        marker_id : int, optional
            Which marker; default the one seen in most frames.
        n_frames : int
            Frames to average the corners over (the camera must not move).
        model : {"homography", "affine"}
            ``"homography"`` rectifies a tilted camera; ``"affine"`` (no perspective)
            extrapolates more stably far from a small marker when the camera looks
            straight at the surface.

        Raises
        ------
        InputError
            No marker in the frames (with the remedy), bad arguments.
        """
        check_all(
            [
                None if side_m > 0 and math.isfinite(side_m) else f"marker side must be positive, not {side_m}",
                None if n_frames >= 1 else f"n_frames must be >= 1, not {n_frames}",
                None if model in ("homography", "affine") else f"model must be 'homography' or 'affine', not {model!r}",
            ],
            context="marker calibration",
        )
        name = "the images"
        if isinstance(source, (str, os.PathLike)):
            from wormtrack.video import iter_frames

            name = os.fspath(source)
            images = []
            frames = iter_frames(source)
            try:
                for frame in frames:
                    images.append(frame.image)
                    if len(images) >= n_frames:
                        break
            finally:
                frames.close()
        else:
            images = list(source)[:n_frames]
        per_frame = [detect_markers(image) for image in images]
        seen = Counter(i for found in per_frame for i in found)
        if not seen:
            raise InputError(
                f"no ArUco {ARUCO_DICTIONARY} marker found in the first {len(images)} frames of {os.path.basename(name)}; "
                "give the scale instead (--px-per-m) or make the marker larger/sharper in view"
            )
        if marker_id is None:
            marker_id = seen.most_common(1)[0][0]
        elif marker_id not in seen:
            raise InputError(f"ArUco marker {marker_id} not found (seen: {sorted(seen)})")
        stack = np.array([found[marker_id] for found in per_frame if marker_id in found])  # (k, 4, 2)
        corners = np.median(stack, axis=0)
        spread = float(np.sqrt(((stack - corners) ** 2).sum(axis=2).mean())) if len(stack) > 1 else float("nan")
        world = np.array([[0.0, 0.0], [side_m, 0.0], [side_m, side_m], [0.0, side_m]])
        if model == "homography":
            h = cv2.getPerspectiveTransform(corners.astype(np.float32), world.astype(np.float32)).astype(float)
        else:
            a, _ = cv2.estimateAffine2D(corners, world, method=cv2.LMEDS)
            h = np.vstack([a, [0.0, 0.0, 1.0]])
        mapped = _apply(h, corners)
        residual_m = float(np.sqrt(((mapped - world) ** 2).sum(axis=1).mean()))
        area_px = 0.5 * abs(np.dot(corners[:, 0], np.roll(corners[:, 1], 1)) - np.dot(corners[:, 1], np.roll(corners[:, 0], 1)))
        px_per_m = math.sqrt(area_px) / side_m
        details = {
            "dictionary": ARUCO_DICTIONARY,
            "marker_id": int(marker_id),
            "side_m": float(side_m),
            "frames_used": int(len(stack)),
            "frames_read": int(len(images)),
            "corners_px": corners.tolist(),
            "corner_spread_px": spread,
            "residual_m": residual_m,
            "model": model,
        }
        return cls(h, "marker", px_per_m, 1.0, details)

    # -- use ----------------------------------------------------------------------
    def to_metres(self, x_px, y_px) -> tuple[np.ndarray, np.ndarray]:
        """Map image points to the surface plane (metres); NaN stays NaN."""
        pts = np.stack(np.broadcast_arrays(np.asarray(x_px, float), np.asarray(y_px, float)), axis=-1)
        out = _apply(self.homography, pts)
        return out[..., 0], out[..., 1]

    def to_pixels(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`to_metres`."""
        pts = np.stack(np.broadcast_arrays(np.asarray(x_m, float), np.asarray(y_m, float)), axis=-1)
        out = _apply(np.linalg.inv(self.homography), pts)
        return out[..., 0], out[..., 1]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record of this calibration."""
        return {
            "method": self.method,
            "px_per_m": self.px_per_m,
            "pixel_aspect": self.pixel_aspect,
            "homography_px_to_m": np.asarray(self.homography).tolist(),
            **({"details": self.details} if self.details else {}),
        }


def _check_positive(**values: float) -> None:
    check_all(
        [None if (isinstance(v, (int, float)) and math.isfinite(v) and v > 0) else f"{k} must be a positive number, not {v!r}" for k, v in values.items()],
        context="calibration",
    )


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts, float)
    x, y = pts[..., 0], pts[..., 1]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    return np.stack([(h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w, (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w], axis=-1)


_DETECTOR = None


def detect_markers(image: np.ndarray) -> dict[int, np.ndarray]:
    """ArUco ``DICT_4X4_50`` markers in a BGR (or grey) image, corners refined to sub-pixel.

    Returns
    -------
    dict
        ``{marker_id: (4, 2) array}`` of corners in image pixels, in the marker's order:
        top-left, top-right, bottom-right, bottom-left (as printed).
    """
    global _DETECTOR
    if _DETECTOR is None:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, ARUCO_DICTIONARY))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 5
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.01
        _DETECTOR = cv2.aruco.ArucoDetector(dictionary, params)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    corners, ids, _ = _DETECTOR.detectMarkers(grey)
    if ids is None:
        return {}
    found = {}
    for i, c in zip(ids.ravel(), corners):
        c = np.asarray(c, float).reshape(4, 2)
        found[int(i)] = _refine_corners(grey, c)
    return found


def _refine_corners(grey: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Corners as intersections of straight lines fitted to the marker's outer edges.

    ``cornerSubPix`` pulls the corner of a lone dark square inwards by 0.1-0.4 px
    (measured on rendered markers); an edge is located better than a corner: each
    side's edge points come from the dark-to-light profiles across it (the area of the
    dark part, like the tracker's edges), then a line through them. A homography keeps
    lines straight, so this holds under perspective too.
    """
    img = grey.astype(np.float32)
    n_sides = 4
    lines = []
    side_px = float(np.mean([np.hypot(*(corners[(k + 1) % 4] - corners[k])) for k in range(4)]))
    # The black border is one bit (1/6 of the side) wide; stay inside it.
    reach = float(np.clip(0.3 * side_px / 6, 1.5, 4.0))
    offsets = np.arange(-math.ceil(reach) - 1, math.ceil(reach) + 2, dtype=np.float32)
    centre = corners.mean(axis=0)
    for k in range(n_sides):
        a, b = corners[k], corners[(k + 1) % 4]
        t = b - a
        length = float(np.hypot(*t))
        if length < 8:
            return corners
        t /= length
        normal = np.array([-t[1], t[0]])
        if normal @ (centre - a) > 0:
            normal = -normal  # point outwards, from the black border to the white quiet zone
        s = np.linspace(0.15, 0.85, max(5, int(length * 0.7)))
        base = a[None, :] + s[:, None] * (b - a)[None, :]
        xs = (base[:, None, 0] + offsets[None, :] * normal[0]).astype(np.float32)
        ys = (base[:, None, 1] + offsets[None, :] * normal[1]).astype(np.float32)
        profiles = cv2.remap(img, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        dark = profiles[:, :2].mean(axis=1, keepdims=True)
        light = profiles[:, -2:].mean(axis=1, keepdims=True)
        contrast = light - dark
        good = contrast[:, 0] > 20
        if good.sum() < 5:
            return corners
        frac_dark = np.clip((light - profiles) / np.where(contrast == 0, 1, contrast), 0, 1)
        # Dark fraction summed over unit steps = distance from the first sample to the edge.
        edge = offsets[0] - 0.5 + frac_dark.sum(axis=1)
        points = base + edge[:, None] * normal[None, :]
        points = points[good]
        mean = points.mean(axis=0)
        _, _, vt = np.linalg.svd(points - mean)
        lines.append((mean, vt[0]))
    refined = []
    for k in range(4):
        (p1, d1), (p2, d2) = lines[(k - 1) % 4], lines[k]
        matrix = np.array([d1, -d2]).T
        if abs(np.linalg.det(matrix)) < 1e-6:
            return corners
        s1, _ = np.linalg.solve(matrix, p2 - p1)
        refined.append(p1 + s1 * d1)
    refined = np.array(refined)
    # Trust the refinement only if it stays close to the detector's corners.
    if np.abs(refined - corners).max() > 1.5:
        return corners
    return refined


def estimate_travel_axis(points_px: np.ndarray, *, toward: Sequence[float] = (1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Principal direction of a set of tracked positions: the line things move along.

    Handles a camera rolled about its optical axis: the axis comes from the data, not
    from the image's rows.

    Parameters
    ----------
    points_px : array_like, shape (n, 2)
        Positions (any units; NaN rows are ignored), e.g. both casings' centroids.
    toward : (x, y)
        The returned direction has a positive component along this vector (default:
        image right). The robot analysis passes the back-to-front direction.

    Returns
    -------
    origin : ndarray, shape (2,)
        Mean of the points.
    direction : ndarray, shape (2,)
        Unit vector of the largest spread.

    Raises
    ------
    InputError
        Fewer than two distinct finite points.

    Examples
    --------
    >>> origin, u = estimate_travel_axis([[0, 0], [10, 1], [20, 2]])
    >>> [round(float(v), 4) for v in u]
    [0.995, 0.0995]
    """
    pts = np.asarray(points_px, float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"points must have shape (n, 2), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 2:
        raise InputError("the travel axis needs at least two tracked positions")
    origin = pts.mean(axis=0)
    centred = pts - origin
    if float(np.abs(centred).max()) < 1e-9:
        raise InputError("the travel axis cannot be estimated: the target never moved")
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    direction = vt[0]
    hint = np.asarray(toward, float)
    dot = float(direction @ hint)
    if dot < 0 or (dot == 0 and (direction[1], direction[0]) < (0, 0)):
        direction = -direction
    return origin, direction / np.hypot(*direction)


def project_onto_axis(points: np.ndarray, origin: Sequence[float], direction: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates along and across an axis: ``(along, across)`` for each point."""
    pts = np.asarray(points, float) - np.asarray(origin, float)
    u = np.asarray(direction, float)
    u = u / np.hypot(*u)
    n = np.array([-u[1], u[0]])
    return pts @ u, pts @ n


def resolve_calibration(
    video: str | os.PathLike | None,
    *,
    px_per_m: float | None = None,
    marker_side_m: float | None = None,
    pixel_aspect: float | None = None,
    required: bool = False,
) -> Calibration | None:
    """The calibration a command line asks for: a scale, a marker, or none.

    ``pixel_aspect`` defaults to the video's declared sample aspect ratio.

    Raises
    ------
    InputError
        Both a scale and a marker given; ``required`` and neither given; no marker
        found.
    """
    if px_per_m is not None and marker_side_m is not None:
        raise InputError("give either a scale (--px-per-m) or a marker size (--marker-mm), not both")
    if pixel_aspect is None:
        pixel_aspect = 1.0
        if video is not None:
            from wormtrack.video import probe_video

            pixel_aspect = probe_video(video).sample_aspect
    if px_per_m is not None:
        return Calibration.from_scale(px_per_m, pixel_aspect=pixel_aspect)
    if marker_side_m is not None:
        if video is None:
            raise InputError("a marker calibration needs the video")
        return Calibration.from_marker(video, marker_side_m)
    if required:
        name = os.path.basename(os.fspath(video)) if video is not None else "the video"
        raise InputError(
            f"no scale for {name}: give --px-per-m, or --marker-mm with an ArUco {ARUCO_DICTIONARY} marker in view, "
            "or a known object length"
        )
    return None
