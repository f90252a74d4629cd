"""Pixels to metres on the surface plane, and the travel axis.

A :class:`Calibration` is a plane homography from image pixels to metres on the surface
the robot (or cart, or block) moves on. It can come from

- a known scale (:meth:`Calibration.from_scale`), optionally with non-square pixels;
- an ArUco or AprilTag marker (default ``DICT_4X4_50``; any dictionary of
  :func:`wormtrack.fiducials.resolve_dictionary`) of known side lying on the surface
  (:meth:`Calibration.from_marker`): corners detected to sub-pixel precision in several
  frames and averaged, then the homography of the surface plane (which also corrects a
  camera that does not look straight down);
- an object of known length (:meth:`Calibration.from_length`,
  :meth:`Calibration.from_points`), e.g. a casing measured along the travel axis;
- the perspective along a straight line of motion, fitted from an object of constant
  length that moves along it (:func:`fit_line_perspective`,
  :meth:`Calibration.from_line`): a camera that looks at the surface at an angle sees
  the robot's casings longer at one side of the frame than at the other, and that
  change of length is the change of scale (self-calibration from the robot itself).

Pixel aspect: ``pixel_aspect`` is the width of one pixel divided by its height (the
video's sample aspect ratio). ``px_per_m`` is then the vertical scale (pixels per
metre along image y); along x there are ``px_per_m / pixel_aspect`` pixels per metre. Example: ``tracker-osp/two-carts.mp4`` was stretched from 642 to 656
pixels wide, so ``pixel_aspect = 642/656`` and ``px_per_m = 613.5`` give 626.9 px/m
horizontally, as its SOURCE.md says.

Metric axes: with a given scale, x_m and y_m point like the image's x (right) and y
(down), origin at pixel (0, 0). With a marker, the origin is the marker's top-left
corner and the axes run along its top edge (x) and left edge (y), as printed. With a
line fit, x_m and y_m point like the image's x and y, origin at the fit's reference
point.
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

__all__ = [
    "Calibration",
    "LinePerspective",
    "fit_line_perspective",
    "estimate_travel_axis",
    "project_onto_axis",
    "detect_markers",
    "resolve_calibration",
]

ARUCO_DICTIONARY = "DICT_4X4_50"


@dataclass(frozen=True, eq=False)
class Calibration:
    """A map from image pixels to metres on the surface plane.

    Attributes
    ----------
    homography : ndarray
        3x3 matrix ``H`` with ``[x_m, y_m, 1] ~ H @ [x_px, y_px, 1]``.
    method : {"scale", "marker", "length", "line"}
        How it was obtained.
    px_per_m : float
        Nominal scale (pixels per metre along image y; for a marker, the square root of its
        image area over its true area; for a line fit, the scale at its reference point).
    pixel_aspect : float
        Pixel width / height assumed (1.0 for a marker: the homography has it).
    details : dict
        Method-specific facts for the record (marker id, frames used, residuals, ...).
    """

    homography: np.ndarray
    method: Literal["scale", "marker", "length", "line"]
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
        dictionary: str = ARUCO_DICTIONARY,
    ) -> Calibration:
        """Calibrate from a fiducial marker of side ``side_m`` on the surface.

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
        dictionary : str
            The marker's dictionary (default ArUco ``DICT_4X4_50``), any name
            :func:`wormtrack.fiducials.resolve_dictionary` accepts (``36h11``, ...).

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
        from wormtrack.fiducials import display_name, resolve_dictionary

        dictionary = resolve_dictionary(dictionary)
        name = "the images"
        if isinstance(source, (str, os.PathLike)):
            from wormtrack.video import read_frames

            name = os.fspath(source)
            images = read_frames(source, n_frames)
        else:
            images = list(source)[:n_frames]
        per_frame = [detect_markers(image, dictionary) for image in images]
        seen = Counter(i for found in per_frame for i in found)
        if not seen:
            raise InputError(
                f"no {display_name(dictionary)} marker found in the first {len(images)} frames of {os.path.basename(name)}; "
                "give the scale instead (--px-per-m) or make the marker larger/sharper in view"
            )
        if marker_id is None:
            marker_id = seen.most_common(1)[0][0]
        elif marker_id not in seen:
            raise InputError(f"{display_name(dictionary)} marker {marker_id} not found (seen: {sorted(seen)})")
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
            "dictionary": dictionary,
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

    @classmethod
    def from_line(
        cls,
        perspective: LinePerspective,
        origin_px: Sequence[float],
        *,
        length_m: float | None = None,
        px_per_m: float | None = None,
        pixel_aspect: float = 1.0,
        angle_rad: float = 0.0,
        scale_source: str | None = None,
    ) -> Calibration:
        """A plane map that undoes the perspective along a line, from :func:`fit_line_perspective`.

        Along the line through ``origin_px`` in the direction ``perspective.axis``,
        a point ``t`` pixels from the origin lies ``m_per_px * t / (1 + c * t)``
        metres from it (``c = perspective.c_per_px``); the whole image is mapped by the
        homography ``[x_m, y_m] = m_per_px * A (p - p0) / (1 + c * u·A(p - p0) / |A u|)``
        (``A`` the pixel aspect, ``u`` the axis): positions along the line exactly,
        the axes pointing like the image's. The vanishing line it implies is
        perpendicular to the axis, which is all that positions along the line can
        tell (a camera yawed with respect to the line of motion; a pitch only moves
        points across the line).

        Parameters
        ----------
        perspective : LinePerspective
            The fit; its ``s0_px`` must be the origin's coordinate along its axis.
        origin_px : (x, y)
            Reference point on the line (e.g. the mean of the tracked positions).
        length_m, px_per_m : float
            The scale, one of: the true length of the object the fit measured
            (``length_m``: ``m_per_px = length_m / perspective.length_px``), or the
            scale at the origin, pixels (rows) per metre along the axis.
        pixel_aspect : float
            Pixel width / height.
        angle_rad : float
            Turn the metric axes: x_m points along the image direction at this angle
            from image x (towards image y), e.g. along a marker's top edge.
        scale_source : str, optional
            Where the scale came from, for the record.

        Examples
        --------
        >>> fit = LinePerspective(axis=(1.0, 0.0), s0_px=100.0, c_per_px=1e-4, length_px=80.0)
        >>> cal = Calibration.from_line(fit, (100.0, 50.0), length_m=0.032)
        >>> x_m, _ = cal.to_metres([100.0, 180.0], [50.0, 50.0])
        >>> round(float(x_m[1] - x_m[0]) * 1000, 3)  # 80 px at the origin are 31.75 mm, not 32
        31.746
        """
        if (length_m is None) == (px_per_m is None):
            raise InputError("Calibration.from_line needs exactly one of length_m and px_per_m")
        if length_m is not None:
            _check_positive(length_m=length_m, pixel_aspect=pixel_aspect)
        else:
            _check_positive(px_per_m=px_per_m, pixel_aspect=pixel_aspect)
        u = np.asarray(perspective.axis, float)
        p0 = np.asarray(origin_px, float)
        a = np.diag([pixel_aspect, 1.0])
        rho = float(np.hypot(*(a @ u)))  # rows per pixel step along u
        m_per_px = length_m / perspective.length_px if length_m is not None else rho / px_per_m
        k_q, c_q = m_per_px / rho, perspective.c_per_px / rho
        v = a @ u / rho
        top = k_q * a
        bottom = c_q * (v @ a)
        h = np.vstack([np.column_stack([top, -top @ p0]), np.r_[bottom, 1.0 - bottom @ p0]])
        ca, sa = math.cos(angle_rad), math.sin(angle_rad)
        h = np.array([[ca, sa, 0.0], [-sa, ca, 0.0], [0.0, 0.0, 1.0]]) @ h
        details = {
            "axis": u.tolist(),
            "origin_px": p0.tolist(),
            "s0_px": perspective.s0_px,
            "c_per_px": perspective.c_per_px,
            "angle_rad": float(angle_rad),
            "scale_source": scale_source or ("length" if length_m is not None else "px_per_m"),
            **({"length_m": float(length_m)} if length_m is not None else {}),
            "perspective": perspective.to_dict(),
        }
        return cls(h / h[2, 2], "line", float(rho / m_per_px), float(pixel_aspect), details)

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

    def metres_per_px(self, point_px: Sequence[float], axis: Sequence[float]) -> float:
        """Local scale: metres on the surface per pixel step along ``axis`` at ``point_px``."""
        p = np.asarray(point_px, float)
        u = np.asarray(axis, float)
        u = u / np.hypot(*u)
        # Central difference of the map over +-half a pixel (exact to 1e-9 for any sane homography).
        a, b = _apply(self.homography, np.array([p - 0.5 * u, p + 0.5 * u]))
        return float(np.hypot(*(b - a)))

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


_DETECTORS: dict[str, Any] = {}


def detect_markers(image: np.ndarray, dictionary: str = ARUCO_DICTIONARY) -> dict[int, np.ndarray]:
    """Fiducial markers in a BGR (or grey) image, corners refined to sub-pixel.

    Parameters
    ----------
    image : ndarray
        BGR or grey image.
    dictionary : str
        Marker dictionary (default ArUco ``DICT_4X4_50``), any name
        :func:`wormtrack.fiducials.resolve_dictionary` accepts.

    Returns
    -------
    dict
        ``{marker_id: (4, 2) array}`` of corners in image pixels, in the marker's order:
        top-left, top-right, bottom-right, bottom-left (as printed).
    """
    from wormtrack.fiducials import get_dictionary, resolve_dictionary

    canonical = resolve_dictionary(dictionary)
    detector = _DETECTORS.get(canonical)
    if detector is None:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 5
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.01
        detector = _DETECTORS[canonical] = cv2.aruco.ArucoDetector(get_dictionary(canonical), params)
    n_cells = int(detector.getDictionary().markerSize) + 2
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return {}
    found = {}
    for i, c in zip(ids.ravel(), corners):
        c = np.asarray(c, float).reshape(4, 2)
        found[int(i)] = _refine_corners(grey, c, n_cells)
    return found


def _refine_corners(grey: np.ndarray, corners: np.ndarray, n_cells: int = 6) -> np.ndarray:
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
    # The black border is one cell (1/n_cells of the side) wide; stay inside it.
    reach = float(np.clip(0.3 * side_px / n_cells, 1.5, 4.0))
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


@dataclass(frozen=True)
class LinePerspective:
    """Perspective along a straight line of the image: a 1-D projective map.

    Under a plane homography, a point of a straight line on the surface that lies
    ``t = s - s0_px`` pixels along ``axis`` from a reference point is

        x(t) = m_per_px * t / (1 + c_per_px * t)

    metres from it: ``m_per_px`` is the scale at the reference point and ``c_per_px``
    how fast it changes (the local scale, pixels per metre, goes as ``(1 + c t)^2``).
    An object of length ``L`` whose ends are at ``t_r`` and ``t_f`` then spans
    ``length_px * (1 + c t_r) (1 + c t_f)`` pixels, with ``length_px = L / m_per_px``:
    what :func:`fit_line_perspective` fits.

    Attributes
    ----------
    axis : (u_x, u_y)
        Unit image direction of the line; ``s = x u_x + y u_y``, pixels.
    s0_px : float
        Coordinate of the reference point along the axis.
    c_per_px : float
        Projective coefficient, 1/px (positive when things look larger towards +axis).
    length_px : float
        The object's length in pixels at the reference scale (``L / m_per_px``).
    c_std_per_px, length_std_px : float
        Standard errors of the fit.
    residual_px : float
        Robust spread (1.4826 MAD) of the measured lengths about the fitted ones.
    n_used : int
        Observations (frames x objects) fitted.
    span_px : (lo, hi)
        Range of ``s`` the observed objects covered.
    group_lengths_px : tuple of float
        With several objects fitted together, each one's own ``length_px``.
    """

    axis: tuple[float, float]
    s0_px: float
    c_per_px: float
    length_px: float
    c_std_per_px: float = float("nan")
    length_std_px: float = float("nan")
    residual_px: float = float("nan")
    n_used: int = 0
    span_px: tuple[float, float] = (float("nan"), float("nan"))
    group_lengths_px: tuple[float, ...] = ()

    def along_m(self, s_px, m_per_px: float) -> np.ndarray:
        """Metres along the line from the reference point of image coordinates ``s_px``."""
        t = np.asarray(s_px, float) - self.s0_px
        return m_per_px * t / (1.0 + self.c_per_px * t)

    def scale_change(self) -> float:
        """Relative change of the scale (px/m) across ``span_px``: ``((1 + c t_hi) / (1 + c t_lo))^2 - 1``."""
        lo, hi = (v - self.s0_px for v in self.span_px)
        return float(((1.0 + self.c_per_px * hi) / (1.0 + self.c_per_px * lo)) ** 2 - 1.0)

    def is_significant(self, *, min_change: float = 5e-3, min_z: float = 5.0) -> bool:
        """Whether the fitted perspective is both measurable and worth correcting.

        True when the scale changes by more than ``min_change`` (relative) across the
        observed span and ``c_per_px`` differs from zero by more than ``min_z`` standard
        errors. The default 0.5 % is twice the largest change fitted on renders without
        any perspective (0.1-0.25 %: edge biases of a few tenths of a pixel that depend
        on what lies beside a casing; the standard errors, which assume independent
        errors, call those significant); 6 degrees of yaw give 15 %.
        """
        change = self.scale_change()
        z = abs(self.c_per_px) / self.c_std_per_px if self.c_std_per_px > 0 else math.inf
        return bool(math.isfinite(change) and abs(change) > min_change and z > min_z)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (adds ``scale_change``)."""
        return {
            "axis": [float(v) for v in self.axis],
            "s0_px": float(self.s0_px),
            "c_per_px": float(self.c_per_px),
            "c_std_per_px": float(self.c_std_per_px),
            "length_px": float(self.length_px),
            "length_std_px": float(self.length_std_px),
            "residual_px": float(self.residual_px),
            "n_used": int(self.n_used),
            "span_px": [float(v) for v in self.span_px],
            "group_lengths_px": [float(v) for v in self.group_lengths_px],
            "scale_change": self.scale_change(),
        }


def fit_line_perspective(
    rear_px,
    front_px,
    *,
    group=None,
    axis: Sequence[float] = (1.0, 0.0),
    s0_px: float | None = None,
    min_samples: int = 10,
) -> LinePerspective:
    """Fit the perspective along a line from an object of constant length seen at many places.

    Every observation gives the positions ``s_r < s_f`` of the object's two ends along
    the line (image pixels along ``axis``); their physical distance is always the same
    length ``L``. Least squares (robust, soft-L1) of the measured lengths
    ``s_f - s_r`` on ``K_g (1 + c t_r)(1 + c t_f)`` gives the projective coefficient
    ``c`` and the length at the reference scale (see :class:`LinePerspective`). Many
    observations of a moving object constrain the scale along its own line far better
    than a small marker's homography extrapolated across the frame.

    Several objects of the same true length (the robot's two casings) can be stacked
    with ``group``: each gets its own ``K_g``, so that ``c`` comes only from how each
    object's length changes as it moves, never from a difference between two objects
    (a measurement bias of a few tenths of a pixel on one of them, its surroundings
    differing, would otherwise pass for perspective). ``length_px`` is then the mean
    of the ``K_g`` weighted by their observations.

    Parameters
    ----------
    rear_px, front_px : array_like, shape (n,)
        Positions of the two ends along the axis, pixels; NaN entries are skipped.
        Exclude observations where the length is not the true one (a moving, blurred
        object; a partly hidden one).
    group : array_like of int, shape (n,), optional
        Which object each observation is of (default: all the same object).
    axis : (u_x, u_y)
        Image direction the positions were measured along (recorded).
    s0_px : float, optional
        Reference point; default the mean of the observed centres.
    min_samples : int
        Fewest usable observations.

    Returns
    -------
    LinePerspective

    Raises
    ------
    InputError
        Fewer than ``min_samples`` observations, or ends out of order.

    Examples
    --------
    >>> t = np.linspace(-300, 300, 61)
    >>> c, k = 1e-4, 4e-4  # metres per px at s = 0
    >>> x = k * t / (1 + c * t)  # the object's rear end
    >>> rear = t; front = (x + 0.032) / (k - c * (x + 0.032))  # invert x(t) for the front end
    >>> fit = fit_line_perspective(rear, front, s0_px=0.0)
    >>> round(fit.c_per_px * 1e4, 6), round(fit.length_px, 4)
    (1.0, 80.0)
    """
    from scipy.optimize import least_squares

    r = np.asarray(rear_px, float).ravel()
    f = np.asarray(front_px, float).ravel()
    g = np.zeros(r.shape, int) if group is None else np.asarray(group).ravel()
    if r.shape != f.shape or g.shape != r.shape:
        raise InputError(f"rear, front (and group) must have the same length, got {r.size}, {f.size} (and {g.size})")
    keep = np.isfinite(r) & np.isfinite(f)
    r, f, g = r[keep], f[keep], g[keep]
    if np.any(f <= r):
        raise InputError("every front end must lie beyond its rear end along the axis")
    if r.size < max(3, min_samples):
        raise InputError(f"the perspective fit needs at least {max(3, min_samples)} observations of the object, got {r.size}")
    labels, index = np.unique(g, return_inverse=True)
    n_groups = len(labels)
    u = np.asarray(axis, float)
    u = u / np.hypot(*u)
    centres = 0.5 * (r + f)
    s0 = float(centres.mean()) if s0_px is None else float(s0_px)
    tr, tf = r - s0, f - s0
    length = f - r
    onehot = np.eye(n_groups)[index]
    # Linear start: length ~ K_g + K c (t_r + t_f).
    design = np.column_stack([onehot, tr + tf])
    coef, *_ = np.linalg.lstsq(design, length, rcond=None)
    k_mean0 = float(np.mean(coef[:n_groups]))
    c0 = coef[-1] / k_mean0 if k_mean0 > 0 else 0.0
    spread0 = 1.4826 * float(np.median(np.abs(length - design @ coef)))
    scale = 1e-3  # c in units of 1/(1000 px) keeps the parameters commensurate

    def residuals(p: np.ndarray) -> np.ndarray:
        c = p[-1] * scale
        return length - p[:-1][index] * (1.0 + c * tr) * (1.0 + c * tf)

    start = np.r_[coef[:n_groups], c0 / scale]
    solution = least_squares(residuals, start, loss="soft_l1", f_scale=max(spread0, 0.02), method="trf")
    ks, c_fit = solution.x[:-1], float(solution.x[-1] * scale)
    res = residuals(solution.x)
    spread = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    jac = solution.jac * np.r_[np.ones(n_groups), 1.0 / scale]  # d residual / d (K_g, c)
    weights = np.bincount(index, minlength=n_groups) / r.size
    k_fit = float(weights @ ks)
    try:
        cov = np.linalg.inv(jac.T @ jac) * max(spread, 1e-9) ** 2
        c_std = float(math.sqrt(max(cov[-1, -1], 0.0)))
        k_std = float(math.sqrt(max(weights @ cov[:-1, :-1] @ weights, 0.0)))
    except np.linalg.LinAlgError:  # every observation at one place: c is not measurable
        k_std, c_std = float("nan"), float("inf")
    if not math.isfinite(c_std):
        c_std = float("inf")
    return LinePerspective(
        axis=(float(u[0]), float(u[1])),
        s0_px=s0,
        c_per_px=c_fit,
        length_px=k_fit,
        c_std_per_px=c_std,
        length_std_px=k_std,
        residual_px=spread,
        n_used=int(r.size),
        span_px=(float(r.min()), float(f.max())),
        group_lengths_px=tuple(float(v) for v in ks),
    )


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
    marker_dictionary: str | None = None,
) -> Calibration | None:
    """The calibration a command line asks for: a scale, a marker, or none.

    ``pixel_aspect`` defaults to the video's declared sample aspect ratio;
    ``marker_dictionary`` (default ``DICT_4X4_50``) is the marker's dictionary.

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
        return Calibration.from_marker(video, marker_side_m, dictionary=marker_dictionary or ARUCO_DICTIONARY)
    if required:
        name = os.path.basename(os.fspath(video)) if video is not None else "the video"
        raise InputError(
            f"no scale for {name}: give --px-per-m, or --marker-mm with a marker in view (--marker-dict, default {ARUCO_DICTIONARY}), "
            "or a known object length"
        )
    return None
