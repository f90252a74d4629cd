"""Pixels to metres on the surface plane, and the travel axis.

A :class:`Calibration` is a plane homography from image pixels to metres on the surface
the robot (or cart, or block) moves on. It can come from

- a known scale (:meth:`Calibration.from_scale`), optionally with non-square pixels;
- an ArUco or AprilTag marker (default ``DICT_4X4_50``; any dictionary of
  :func:`wormtrack.fiducials.resolve_dictionary`) of known side lying on the surface
  (:meth:`Calibration.from_marker`): corners detected to sub-pixel precision in several
  frames and averaged, then the homography of the surface plane (which also corrects a
  camera that does not look straight down);
- a checkerboard of known square size lying on the surface (:meth:`Calibration.from_board`):
  its inner corners, found in frames sampled over the video, give a homography over
  the whole field;
- an object of known length (:meth:`Calibration.from_length`,
  :meth:`Calibration.from_points`), e.g. a casing measured along the travel axis, or
  two points a known distance apart on the surface;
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

Which source wins when several are given is decided in one place,
:func:`choose_scale` (see :data:`SCALE_PRECEDENCE`); :func:`resolve_scale` applies it,
cross-checks the sources it did not use and is what every command calls.

Metric axes: with a given scale, x_m and y_m point like the image's x (right) and y
(down), origin at pixel (0, 0). With a marker, the origin is the marker's top-left
corner and the axes run along its top edge (x) and left edge (y), as printed; with a
board, its first inner corner, x along its first row of corners. With a
line fit, x_m and y_m point like the image's x and y, origin at the fit's reference
point.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

from wormtrack.errors import InputError, check_all

__all__ = [
    "Calibration",
    "ScaleSources",
    "ScaleChoice",
    "ResolvedScale",
    "SCALE_PRECEDENCE",
    "choose_scale",
    "resolve_scale",
    "parse_board",
    "parse_known_points",
    "find_board_corners",
    "square_scale_along",
    "marker_scale_along",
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
    method : {"scale", "marker", "board", "length", "line"}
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
    method: Literal["scale", "marker", "board", "length", "line"]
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
        low, high = PX_PER_M_RANGE
        check_all([None if low <= px_per_m <= high else f"px_per_m {px_per_m:g} is outside {low:g}-{high:g} pixels per metre",
                   None if 0.1 <= pixel_aspect <= 10 else f"pixel_aspect {pixel_aspect:g} is outside 0.1-10"],
                  context="calibration")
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
        camera=None,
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
        camera : wormtrack.lens.CameraModel, optional
            The lens: corners are undistorted before the homography is fitted.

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
        if camera is not None:
            stack = np.stack(camera.undistort_points(stack[..., 0], stack[..., 1]), axis=-1)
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
            **_marker_perspective(corners, world, spread),
        }
        return cls(h, "marker", px_per_m, 1.0, details)

    @classmethod
    def from_board(
        cls,
        source: str | os.PathLike | Sequence[np.ndarray],
        pattern: tuple[int, int],
        square_m: float,
        *,
        max_frames: int = 60,
        min_detections: int = 3,
        camera=None,
    ) -> Calibration:
        """Calibrate from a checkerboard of ``square_m`` squares lying on the surface.

        The board's inner corners (:func:`find_board_corners`) are looked for in frames
        sampled evenly over the video (a robot crossing the board hides it in some);
        the median of the detections, the camera being still, is fitted by one
        homography over all the corners: the whole field is covered, so nothing is
        extrapolated far.

        Parameters
        ----------
        source : path or sequence of ndarray
            A video or BGR images of the same view.
        pattern : (cols, rows)
            Inner corners per row and per column (a board of 5 x 8 squares has 4 x 7).
        square_m : float
            Side of one square, metres.
        max_frames : int
            Frames sampled from a video.
        min_detections : int
            Stop sampling once the board was found this often.
        camera : wormtrack.lens.CameraModel, optional
            The lens: corners are undistorted before the homography is fitted.

        Returns
        -------
        Calibration
            ``method="board"``; ``details`` hold the corners' residual about the
            homography (``residual_px``), their spread over frames, the frames used and
            ``scale_rel_uncertainty``.

        Raises
        ------
        InputError
            Bad arguments, or the board not found in any sampled frame.
        """
        cols, rows = _check_pattern(pattern)
        check_all([None if isinstance(square_m, (int, float)) and math.isfinite(square_m) and square_m > 0
                   else f"square side must be positive, not {square_m!r}"], context="board calibration")
        name = "the images"
        if isinstance(source, (str, os.PathLike)):
            name = os.path.basename(os.fspath(source))
            images = _sample_frames(source, max_frames)
        else:
            images = list(source)
        found, parts = [], []
        n_read = 0
        for image in images:
            n_read += 1
            detection = find_board_corners(image, (cols, rows), partial=not found)
            if detection is None:
                continue
            if len(detection[0]) == cols * rows:
                found.append(detection[0])
                if len(found) >= min_detections:
                    break
            else:
                parts.append(detection)
        if not found and parts:
            # Something lies on the board in every frame: the largest part seen.
            best, grid = max(parts, key=lambda d: len(d[0]))
            found, cols_rows_grid = [best], grid
        else:
            cols_rows_grid = None
        if not found:
            raise InputError(
                f"no {cols}x{rows} checkerboard (inner corners) found in {n_read} frames of {name}; "
                "count the inner corners (squares - 1 per side), and keep the whole board in view in some frames"
            )
        stack = np.array(found)
        if camera is not None:
            stack = np.stack(camera.undistort_points(stack[..., 0], stack[..., 1]), axis=-1)
        corners = np.median(stack, axis=0)
        spread = float(np.sqrt(((stack - corners) ** 2).sum(axis=2).mean())) if len(stack) > 1 else float("nan")
        if cols_rows_grid is None:
            gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
            cols_rows_grid = np.column_stack([gx.ravel(), gy.ravel()]).astype(float)
        world = cols_rows_grid * square_m
        h, _ = cv2.findHomography(corners, world, 0)
        if h is None:
            raise InputError(f"the checkerboard corners found in {name} do not define a plane map")
        back = _apply(np.linalg.inv(h), world)
        residual_px = float(np.sqrt(((back - corners) ** 2).sum(axis=1).mean()))
        centre = corners.mean(axis=0)
        cal = cls(h / h[2, 2], "board", 1.0, 1.0, {})
        px_per_m = 1.0 / math.sqrt(cal.metres_per_px(centre, (1.0, 0.0)) * cal.metres_per_px(centre, (0.0, 1.0)))
        extent_px = float(np.hypot(*np.ptp(corners, axis=0)))
        # A scale fitted to n points spread over extent_px: the standard error of a slope.
        rel = residual_px * math.sqrt(12.0 / len(corners)) / extent_px
        if residual_px > 1.0:
            warnings.warn(
                f"{name}: the checkerboard corners lie {residual_px:.2f} px (rms) off one plane map: "
                "a bent board or lens distortion (give --camera)", stacklevel=2)
        details = {
            "pattern": [cols, rows],
            "square_m": float(square_m),
            "corners_used": int(len(corners)),
            "partial": bool(len(corners) < cols * rows),
            "frames_used": int(len(stack)),
            "frames_read": int(n_read),
            "corners_px": corners.tolist(),
            "corner_spread_px": spread,
            "residual_px": residual_px,
            "scale_rel_uncertainty": float(rel),
        }
        return cls(h / h[2, 2], "board", float(px_per_m), 1.0, details)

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

    def px_per_m_along(self, point_px: Sequence[float], axis: Sequence[float]) -> float:
        """Local scale at ``point_px``: image pixels per metre on the surface along image ``axis``.

        For a marker or board seen obliquely this differs along and across the travel
        axis; ``px_per_m`` (a nominal value) is neither.
        """
        return 1.0 / self.metres_per_px(point_px, axis)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record of this calibration."""
        return {
            "method": self.method,
            "px_per_m": self.px_per_m,
            "pixel_aspect": self.pixel_aspect,
            "homography_px_to_m": np.asarray(self.homography).tolist(),
            **({"details": self.details} if self.details else {}),
        }


def _marker_perspective(corners: np.ndarray, world: np.ndarray, spread: float) -> dict[str, Any]:
    """Whether four marker corners show perspective beyond their noise, and the scale's uncertainty.

    The best affine map of the square leaves the corners ``affine_residual_px`` off: a
    few hundredths of a pixel (their noise) for a marker facing the camera or seen from
    afar, tenths to pixels for one close and oblique. Only then is the homography's
    perspective measured rather than noise, which extrapolated to the robot costs
    millimetres (see :func:`resolve_scale`).
    """
    design = np.column_stack([world, np.ones(4)])
    coef, *_ = np.linalg.lstsq(design, corners, rcond=None)
    residual = float(np.sqrt(((corners - design @ coef) ** 2).sum(axis=1).mean()))
    noise = max(spread if math.isfinite(spread) else 0.0, 0.05)
    significant = residual > max(0.25, 4.0 * noise)
    side_px = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)))
    # A side measured between two corners, each off by the noise (or by the unmodelled
    # perspective when the affine view is used).
    sigma = noise if significant else max(noise, residual)
    return {
        "affine_residual_px": residual,
        "perspective_significant": bool(significant),
        "side_px": side_px,
        "scale_rel_uncertainty": float(math.sqrt(2.0) * sigma / side_px),
    }


def square_scale_along(corners: np.ndarray, side: float, direction: Sequence[float]) -> float:
    """Units of ``corners`` per unit of ``side`` along ``direction``, from a square's four corners.

    The best affine map from the square (TL, TR, BR, BL, side ``side``) to its
    ``corners``: a square seen obliquely is a parallelogram whose sides have
    different scales, and the mean of its sides is neither the scale along the
    travel axis nor across it.

    Examples
    --------
    >>> corners = np.array([[0, 0], [100, 0], [100, 50], [0, 50]])  # foreshortened 2x across
    >>> [round(square_scale_along(corners, 0.04, d), 6) for d in ((1, 0), (0, 1))]
    [2500.0, 1250.0]
    """
    c = np.asarray(corners, float)
    world = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    coef, *_ = np.linalg.lstsq(np.column_stack([world, np.ones(4)]), c, rcond=None)
    to_image = coef[:2].T  # image = to_image @ world + t
    d = np.asarray(direction, float)
    d = d / np.hypot(*d)
    # One image unit along d is |to_image^-1 d| metres.
    return float(1.0 / np.hypot(*(np.linalg.solve(to_image, d))))


def marker_scale_along(corners: np.ndarray, side: float, direction: Sequence[float], *, noise_px: float = 0.05) -> float:
    """A marker's scale along ``direction``: its sides' mean when it faces the camera, else its affine fit's.

    The mean of the four sides averages the corners' noise best, but only a marker
    whose image is a square (up to that noise) has one scale in every direction; a
    marker seen obliquely is a parallelogram, and its scale along the travel axis is
    :func:`square_scale_along`'s. Anisotropy beyond ``max(1 %, 6 x noise / side)``
    decides.

    Parameters
    ----------
    corners : array_like, shape (4, 2)
        TL, TR, BR, BL in pixels (or pixel-like units).
    side : float
        The marker's side, metres.
    direction : (d_x, d_y)
        Direction of the scale wanted, in the corners' frame.
    noise_px : float
        Error of one corner.
    """
    c = np.asarray(corners, float)
    world = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    coef, *_ = np.linalg.lstsq(np.column_stack([world, np.ones(4)]), c, rcond=None)
    stretch = np.linalg.svd(coef[:2].T, compute_uv=False)
    side_px = float(np.mean(np.hypot(*(np.roll(c, -1, axis=0) - c).T)))
    if stretch[0] / stretch[1] - 1.0 > max(0.01, 6.0 * noise_px / side_px):
        return square_scale_along(c, side, direction)
    return side_px / side


def _check_pattern(pattern: Any) -> tuple[int, int]:
    ok = (isinstance(pattern, (tuple, list)) and len(pattern) == 2
          and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 3 for v in pattern))
    if not ok:
        # OpenCV's detector needs at least 3 x 3 inner corners.
        raise InputError(f"board pattern must be (cols, rows) inner corners, each >= 3, not {pattern!r}")
    return int(pattern[0]), int(pattern[1])


def parse_board(text: str | Sequence[int]) -> tuple[int, int]:
    """``"COLSxROWS"`` (inner corners, e.g. ``"4x7"``) -> ``(4, 7)``.

    Raises
    ------
    InputError
        Not two integers >= 3 joined by ``x``.
    """
    if not isinstance(text, str):
        return _check_pattern(tuple(text))
    parts = text.lower().replace(" ", "").split("x")
    try:
        pattern = tuple(int(v) for v in parts)
    except ValueError:
        pattern = None
    if pattern is None or len(pattern) != 2:
        raise InputError(f"board must be COLSxROWS inner corners (e.g. 4x7), not {text!r}")
    return _check_pattern(pattern)


def parse_known_points(text: str | Sequence[Any]) -> tuple[tuple[float, float], tuple[float, float], float]:
    """``"X1,Y1;X2,Y2;MM"`` -> ``((x1, y1), (x2, y2), mm)``: two image points a known distance apart.

    Raises
    ------
    InputError
        Not two points and a positive distance, or the points coincide.
    """
    try:
        if isinstance(text, str):
            a, b, mm = text.replace(" ", "").split(";")
            p1 = tuple(float(v) for v in a.split(","))
            p2 = tuple(float(v) for v in b.split(","))
            distance = float(mm)
        else:
            p1, p2, distance = tuple(float(v) for v in text[0]), tuple(float(v) for v in text[1]), float(text[2])
        values = [*p1, *p2, distance]
        if len(p1) != 2 or len(p2) != 2 or not all(math.isfinite(v) for v in values):
            raise ValueError
    except (ValueError, TypeError, IndexError):
        raise InputError(f'known points must be "X1,Y1;X2,Y2;MM" (pixels, pixels, millimetres), not {text!r}') from None
    if distance <= 0:
        raise InputError(f"the known distance must be positive, not {distance} mm")
    if p1 == p2:
        raise InputError("the two known points coincide")
    return (p1[0], p1[1]), (p2[0], p2[1]), distance


def find_board_corners(image: np.ndarray, pattern: tuple[int, int], *, partial: bool = False):
    """The inner corners of a checkerboard in a BGR (or grey) image, sub-pixel, or None.

    ``findChessboardCornersSB`` (its corners are located by the pattern's own
    symmetry), else ``findChessboardCorners`` + ``cornerSubPix``. A detection whose
    corners do not lie on one plane map within a pixel is dropped: both detectors
    sometimes fit the pattern to other edges in the view. The corners run along rows
    from the one nearest the image's top-left.

    Parameters
    ----------
    image : ndarray
    pattern : (cols, rows)
        Inner corners of the whole board.
    partial : bool
        When the whole board is not found (something lies on it), return the largest
        part of it that is visible (``CALIB_CB_LARGER``), at least 3 x 3 corners.

    Returns
    -------
    None, or (corners, grid)
        ``corners`` (n, 2) pixels and ``grid`` (n, 2) their (column, row) indices on
        the board (for a part, from its own first corner).
    """
    cols, rows = _check_pattern(pattern)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    accurate = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    ok, corners = cv2.findChessboardCornersSB(grey, (cols, rows), flags=accurate)
    size = (cols, rows)
    if not ok:
        ok, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
                                                | cv2.CALIB_CB_FAST_CHECK)
        if ok:
            corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 0.01))
    if not ok and partial:
        ok, corners = cv2.findChessboardCornersSB(grey, (3, 3), flags=accurate | cv2.CALIB_CB_LARGER)
        if ok:
            size = _grid_size(np.asarray(corners, float).reshape(-1, 2))
            if size is None or sorted(size) > sorted((cols, rows)) or min(size) < 3 or max(size) > max(cols, rows):
                return None
    if not ok:
        return None
    pts = np.asarray(corners, float).reshape(-1, 2)
    if pts[0].sum() > pts[-1].sum():
        pts = pts[::-1].copy()
    gx, gy = np.meshgrid(np.arange(size[0]), np.arange(size[1]))
    grid = np.column_stack([gx.ravel(), gy.ravel()]).astype(float)
    h, _ = cv2.findHomography(grid, pts, 0)
    if h is None or np.sqrt(((_apply(h, grid) - pts) ** 2).sum(axis=1).mean()) > 1.0:
        return None
    return pts, grid


def _grid_size(pts: np.ndarray) -> tuple[int, int] | None:
    """(per row, rows) of corners listed row by row: a row ends where the step turns."""
    steps = np.diff(pts, axis=0)
    first = steps[0]
    turn = np.flatnonzero(np.hypot(*(steps - first).T) > 0.5 * np.hypot(*first))
    per_row = int(turn[0]) + 1 if turn.size else len(pts)
    if len(pts) % per_row:
        return None
    return per_row, len(pts) // per_row


def _sample_frames(path: str | os.PathLike, max_frames: int):
    """Up to ``max_frames`` frames spread evenly over a video (decoded in order)."""
    from wormtrack.video import iter_frames, probe_video

    n = probe_video(path).n_frames or max_frames
    step = max(1, int(n) // max(1, max_frames))
    for frame in iter_frames(path):
        if frame.index % step == 0:
            yield frame.image


# ---------------------------------------------------------------------------------
# The scale rule: which source gives the calibration, for every command

SCALE_PRECEDENCE = ("board", "px_per_m", "marker", "known", "casing_length")
"""The order in which the sources of one level are used (the first usable one gives the
calibration; the others are cross-checked against it):

- ``board``: a checkerboard on the surface, many corners over the whole field;
- ``px_per_m``: a stated scale, exact where it was measured (on the rendered samples
  it is the truth: 0.014 mm RMSE, against 0.05-0.07 mm from their 30 mm markers);
- ``marker``: a fiducial marker on the surface (four corners; its homography when it
  shows perspective, else its uniform scale);
- ``known``: two image points a known distance apart;
- ``casing_length``: the robot's casing length (needs the tracked casings).

Levels: what is given for this run (command-line flags, a manifest row, the API's
config) wins over the video's sidecar as a whole; the sidecar is read only when
nothing was given."""


@dataclass(frozen=True)
class ScaleSources:
    """Every way a scale can be given, from one level (flags or manifest row, or a sidecar).

    Parameters
    ----------
    px_per_m : float, optional
        Pixels per metre on the surface (along image y with non-square pixels).
    marker_mm : float, optional
        Side of an ArUco marker lying on the surface, mm.
    marker_id : int, optional
        Which marker (default the one seen most).
    marker_dict : str, optional
        The marker's dictionary (default ArUco ``DICT_4X4_50``; any name
        :func:`wormtrack.fiducials.resolve_dictionary` accepts).
    board : (cols, rows), optional
        Inner corners of a checkerboard on the surface; needs ``square_mm``.
    square_mm : float, optional
        Side of the checkerboard's squares, mm.
    known : ((x1, y1), (x2, y2), mm), optional
        Two image points (pixels) that lie ``mm`` apart on the surface.
    casing_length_mm : float, optional
        Length of one casing along the travel axis, mm.
    """

    px_per_m: float | None = None
    marker_mm: float | None = None
    marker_id: int | None = None
    marker_dict: str | None = None
    board: tuple[int, int] | None = None
    square_mm: float | None = None
    known: tuple[tuple[float, float], tuple[float, float], float] | None = None
    casing_length_mm: float | None = None

    def __post_init__(self) -> None:
        def positive(name: str) -> str | None:
            v = getattr(self, name)
            ok = v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0)
            return None if ok else f"{name} must be a positive number, not {v!r}"

        problems = [positive(n) for n in ("px_per_m", "marker_mm", "square_mm", "casing_length_mm")]
        problems.append(None if (self.board is None) == (self.square_mm is None)
                        else "a checkerboard needs both its inner corners (board) and its square size (square_mm)")
        check_all(problems, context="scale")
        if self.board is not None:
            object.__setattr__(self, "board", parse_board(self.board))
        if self.known is not None:
            object.__setattr__(self, "known", parse_known_points(self.known))

    def available(self) -> tuple[str, ...]:
        """The sources given, in :data:`SCALE_PRECEDENCE` order."""
        present = {"board": self.board is not None, "px_per_m": self.px_per_m is not None,
                   "marker": self.marker_mm is not None, "known": self.known is not None,
                   "casing_length": self.casing_length_mm is not None}
        return tuple(name for name in SCALE_PRECEDENCE if present[name])

    def describe(self, name: str) -> str:
        """A short phrase for one source (``"marker 40 mm"``)."""
        return {
            "board": lambda: f"{self.board[0]}x{self.board[1]} checkerboard of {self.square_mm:g} mm squares" if self.board else "",
            "px_per_m": lambda: f"{self.px_per_m:g} px/m",
            "marker": lambda: f"marker {self.marker_mm:g} mm",
            "known": lambda: f"points {self.known[2]:g} mm apart" if self.known else "",
            "casing_length": lambda: f"casing length {self.casing_length_mm:g} mm",
        }[name]()

    @classmethod
    def from_sidecar(cls, sidecar: dict[str, Any] | None) -> ScaleSources:
        """The scale entries of a (checked) sidecar dict: ``px_per_m``, ``marker``
        (``side_mm``, ``id``), ``checkerboard`` (``pattern`` "COLSxROWS", ``square_mm``),
        ``known`` ("X1,Y1;X2,Y2;MM") and ``casing_length_mm``."""
        sidecar = sidecar or {}
        marker = sidecar.get("marker") or {}
        board = sidecar.get("checkerboard") or {}
        return cls(
            px_per_m=sidecar.get("px_per_m"),
            marker_mm=marker.get("side_mm"),
            marker_id=marker.get("id"),
            marker_dict=marker.get("dictionary"),
            board=board.get("pattern"),
            square_mm=board.get("square_mm"),
            known=sidecar.get("known"),
            casing_length_mm=sidecar.get("casing_length_mm"),
        )


@dataclass(frozen=True)
class ScaleChoice:
    """What :func:`choose_scale` decided: the level used and its sources in the order tried."""

    level: Literal["given", "sidecar", "none"]
    sources: ScaleSources
    order: tuple[str, ...]


def choose_scale(given: ScaleSources | None, sidecar: ScaleSources | None = None) -> ScaleChoice:
    """The one scale rule: which level, and in which order its sources are tried.

    What is given for the run wins over the sidecar as a whole; within a level,
    :data:`SCALE_PRECEDENCE`. The first source in ``order`` gives the calibration when
    it can be used, the next ones otherwise; the rest are cross-checks.

    Examples
    --------
    >>> choose_scale(ScaleSources(marker_mm=40, px_per_m=2500), ScaleSources(board=(4, 7), square_mm=80)).order
    ('px_per_m', 'marker')
    """
    for level, sources in (("given", given), ("sidecar", sidecar)):
        if sources is not None and sources.available():
            return ScaleChoice(level, sources, sources.available())
    return ScaleChoice("none", ScaleSources(), ())


@dataclass(frozen=True, eq=False)
class ResolvedScale:
    """The calibration :func:`resolve_scale` chose, where it came from, and the cross-checks.

    Attributes
    ----------
    calibration : Calibration or None
        None when no source was given (and none was required).
    source : str
        The source used (a :data:`SCALE_PRECEDENCE` name), or ``"none"``.
    level : {"given", "sidecar", "none"}
    label : str
        A phrase for the record, e.g. ``"given marker"``.
    checks : list of dict
        One per other source of the level: its scale along the axis at the reference
        point, the relative difference from the calibration's, or why it could not be
        computed.
    notes : list of str
        Sources that were not usable (warned).
    disagreements : list of str
        Cross-checks beyond the tolerance (warned unless the caller asked to judge them).
    """

    calibration: Calibration | None
    source: str
    level: str
    label: str
    checks: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    disagreements: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (the calibration itself is recorded separately)."""
        return {"source": self.source, "level": self.level, "label": self.label, "cross_checks": self.checks}


def _scale_for_check(calibration: Calibration, reference: np.ndarray, axis: Sequence[float]) -> float:
    """A calibration's px/m along ``axis`` at ``reference``, as the analysis will use it.

    A marker without measurable perspective gives the uniform scale of its corners'
    affine fit: its homography's perspective terms are then noise, which
    extrapolated a few marker sides away moves the scale by percents (2.4 % on a
    36 px marker 150 px from the robot, measured on a render).
    """
    if calibration.method == "marker" and not calibration.details.get("perspective_significant", True):
        corners = np.asarray(calibration.details["corners_px"], float)
        return square_scale_along(corners, calibration.details["side_m"], axis)
    return calibration.px_per_m_along(reference, axis)


def _calibration_for(name: str, sources: ScaleSources, video, pixel_aspect: float, casing, camera) -> Calibration:
    if name == "board":
        if video is None:
            raise InputError("a checkerboard calibration needs the video")
        return Calibration.from_board(video, sources.board, sources.square_mm / 1000.0, camera=camera)
    if name == "px_per_m":
        return Calibration.from_scale(sources.px_per_m, pixel_aspect=pixel_aspect)
    if name == "marker":
        if video is None:
            raise InputError("a marker calibration needs the video")
        return Calibration.from_marker(video, sources.marker_mm / 1000.0, marker_id=sources.marker_id,
                                       dictionary=sources.marker_dict or ARUCO_DICTIONARY, camera=camera)
    if name == "known":
        p1, p2, mm = sources.known
        if camera is not None:
            x, y = camera.undistort_points([p1[0], p2[0]], [p1[1], p2[1]])
            p1, p2 = (x[0], y[0]), (x[1], y[1])
        return Calibration.from_points(p1, p2, mm / 1000.0, pixel_aspect=pixel_aspect)
    if casing is None:
        raise InputError("a scale from the casing length needs the tracked casings (only the robot analysis has them)")
    return casing(sources.casing_length_mm)


def resolve_scale(
    video: str | os.PathLike | None,
    given: ScaleSources | None = None,
    sidecar: ScaleSources | None = None,
    *,
    pixel_aspect: float = 1.0,
    casing=None,
    reference_px: Sequence[float] | None = None,
    axis: Sequence[float] = (1.0, 0.0),
    tolerance: float = 0.02,
    required: bool = False,
    camera=None,
    warn_disagreements: bool = True,
) -> ResolvedScale:
    """The calibration for a video by the one scale rule (:func:`choose_scale`), cross-checked.

    Every command (``analyze``, ``track``, ``incline``, ``report``) calls this, so the
    same video with the same settings gets the same calibration through each. The
    sources of the chosen level are tried in order; one that cannot be used (a marker
    not found) passes to the next with a warning. Every other source of the level is
    computed too and its scale along ``axis`` at ``reference_px`` compared with the
    calibration's: more than ``tolerance`` apart is a warning (a marker whose size was
    mistyped, a px/m measured for another zoom).

    Parameters
    ----------
    video : path or None
        The video (a marker or board is looked for in it).
    given, sidecar : ScaleSources, optional
        The run's sources and the sidecar's.
    pixel_aspect : float
        Pixel width / height for the scale-like sources (px/m, points, casing length).
    casing : callable, optional
        ``casing(length_mm) -> Calibration``: the casing-length source, which needs
        tracked casings (the robot analysis passes it; elsewhere that source is skipped).
    reference_px : (x, y), optional
        Where scales are compared (the tracked objects' mean position); default the
        marker's or board's centre, else the image origin.
    axis : (u_x, u_y)
        Image direction scales are compared along (the travel axis).
    tolerance : float
        Relative disagreement that is warned about.
    required : bool
        Raise when no source was given.
    camera : wormtrack.lens.CameraModel, optional
        The lens: marker and board corners and known points are undistorted first
        (the points the calibration is applied to must be undistorted alike).
    warn_disagreements : bool
        Warn about cross-checks beyond ``tolerance`` (a caller that can tell a
        perspective from a wrong scale judges them itself).

    Returns
    -------
    ResolvedScale

    Raises
    ------
    InputError
        ``required`` and no source; every source of the level unusable (the first
        one's error).
    """
    choice = choose_scale(given, sidecar)
    if not choice.order:
        if required:
            name = os.path.basename(os.fspath(video)) if video is not None else "the video"
            raise InputError(
                f"no scale for {name}: give --px-per-m, --board COLSxROWS --square-mm S, --marker-mm (a marker in view; --marker-dict, "
                f"default {ARUCO_DICTIONARY}), --known \"X1,Y1;X2,Y2;MM\" or --casing-length-mm, or put them in its sidecar JSON"
            )
        return ResolvedScale(None, "none", "none", "none")
    name_of = os.path.basename(os.fspath(video)) if video is not None else "the video"
    notes: list[str] = []
    built: dict[str, Calibration | InputError] = {}
    primary = None
    first_error: InputError | None = None
    for name in choice.order:
        try:
            built[name] = _calibration_for(name, choice.sources, video, pixel_aspect, casing, camera)
        except InputError as error:
            built[name] = error
            first_error = first_error or error
            continue
        if primary is None:
            primary = name
    if primary is None:
        raise first_error
    for name in choice.order[: choice.order.index(primary)]:
        note = f"{name_of}: the {choice.sources.describe(name)} was not usable ({built[name]}); used the {choice.sources.describe(primary)}"
        notes.append(note)
        warnings.warn(note, stacklevel=2)
    calibration = built[primary]
    if reference_px is None:
        corners = calibration.details.get("corners_px")
        reference_px = np.mean(np.asarray(corners, float), axis=0) if corners else (0.0, 0.0)
    reference = np.asarray(reference_px, float)
    scale = _scale_for_check(calibration, reference, axis)
    checks = []
    disagreements: list[str] = []
    for name in choice.order[choice.order.index(primary) + 1:]:
        other = built[name]
        record: dict[str, Any] = {"source": name, "what": choice.sources.describe(name)}
        if isinstance(other, InputError):
            record["error"] = str(other)
        else:
            other_scale = _scale_for_check(other, reference, axis)
            difference = other_scale / scale - 1.0
            record.update({"px_per_m_along": other_scale, "relative_difference": difference,
                           "scale_rel_uncertainty": other.details.get("scale_rel_uncertainty")})
            if abs(difference) > tolerance:
                note = (f"{name_of}: the {choice.sources.describe(name)} gives {other_scale:.1f} px/m along the travel axis, "
                        f"{100 * difference:+.1f} % from the {choice.sources.describe(primary)} ({scale:.1f} px/m) used; "
                        "check both")
                record["disagrees"] = True
                disagreements.append(note)
                if warn_disagreements:
                    warnings.warn(note, stacklevel=2)
        checks.append(record)
    words = {"board": "checkerboard", "px_per_m": "scale", "marker": "marker", "known": "known points",
             "casing_length": "casing length"}
    label = f"{'given' if choice.level == 'given' else 'sidecar'} {words[primary]}"
    return ResolvedScale(calibration, primary, choice.level, label, checks, notes, disagreements)


PX_PER_M_RANGE = (1.0, 1e8)
"""Scales accepted, px/m: from a pixel per metre (a room seen from afar) to 10 nm per pixel."""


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
    sources: ScaleSources | None = None,
    use_sidecar: bool = True,
    camera=None,
) -> Calibration | None:
    """The calibration a command line asks for, by the one scale rule (:func:`resolve_scale`).

    Parameters
    ----------
    video : path or None
        The video; its sidecar ``VIDEO.json`` supplies the scale when nothing is given.
    px_per_m, marker_side_m : float, optional
        Shorthands for ``sources`` (marker side in metres).
    pixel_aspect : float, optional
        Default: the video's declared sample aspect ratio.
    required : bool
        Raise when there is no scale at all.
    sources : ScaleSources, optional
        Every source given for the run.
    use_sidecar : bool
        Read the sidecar's scale when nothing is given.
    camera : wormtrack.lens.CameraModel, optional
        The lens (see :func:`resolve_scale`).
    marker_dictionary : str, optional
        The ``marker_side_m`` marker's dictionary (default ``DICT_4X4_50``).

    Raises
    ------
    InputError
        ``required`` and no scale; no usable source (a marker not found).
    """
    if sources is None:
        sources = ScaleSources(px_per_m=px_per_m, marker_mm=None if marker_side_m is None else marker_side_m * 1000.0,
                               marker_dict=marker_dictionary)
    if pixel_aspect is None:
        pixel_aspect = 1.0
        if video is not None:
            from wormtrack.video import probe_video

            pixel_aspect = probe_video(video).sample_aspect
    sidecar = None
    if use_sidecar and video is not None and not sources.available():
        from wormtrack.analyze import load_sidecar

        sidecar = ScaleSources.from_sidecar(load_sidecar(video))
    return resolve_scale(video, sources, sidecar, pixel_aspect=pixel_aspect, required=required, camera=camera).calibration



MIN_TREND_SPREAD_PER_PX = 5e-6
"""Least uncertainty of the objects' mean length trend (relative change per pixel):
half the difference between the two casings' trends through the true homography on
the oblique renders (0.05-0.09 % per 100 px: edge biases that follow position)."""


def _length_trend(ends: Sequence[tuple[np.ndarray, np.ndarray]], h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per object, the relative change of its length on the plane per pixel along its line, and its standard error."""
    slopes, errors = [], []
    for a, b in ends:
        direction = (b - a).mean(axis=0)
        s = 0.5 * (a + b) @ (direction / np.hypot(*direction))
        length = np.hypot(*(_apply(h, b) - _apply(h, a)).T)
        relative = length / length.mean()
        coef = np.polyfit(s - s.mean(), relative, 1)
        scatter = float(np.std(relative - np.polyval(coef, s - s.mean()), ddof=2)) if len(s) > 2 else float("inf")
        slopes.append(coef[0])
        errors.append(scatter / (np.std(s) * math.sqrt(len(s))) if np.std(s) > 0 else float("inf"))
    return np.array(slopes), np.array(errors)


def refine_marker_with_lengths(
    calibration: Calibration,
    segments: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    corner_noise_px: float = 0.05,
    min_span_px: float = 20.0,
) -> tuple[Calibration, dict[str, Any]]:
    """A marker's homography refined with rigid bodies of constant length seen along a line on the plane.

    Four corners fix a homography exactly, and their errors (a few hundredths of a
    pixel) are extrapolated far from a small marker: how the scale changes across the
    view is its ill-determined part (0.8 mm at a casing 150 mm away on an oblique
    render, the corners 0.04 px off). An object of constant length seen at many
    places along its line (a casing of the robot, standing still between strokes)
    tells how the scale changes along that line: its length on the plane must not
    trend with position. One least-squares fit of the homography's eight parameters to
    the corners (weighted by ``corner_noise_px``) and to that trend (zero, the mean
    over the objects, weighted by how well the trend is known: the objects' own
    disagreement, which is what edge biases that depend on position leave, and each
    trend's standard error) keeps the marker's scale and axes and corrects its
    perspective where the lengths know better.

    Parameters
    ----------
    calibration : Calibration
        A marker calibration (its ``details`` hold ``corners_px`` and ``side_m``).
    segments : sequence of (ends_a, ends_b)
        Per object, its two ends in image pixels in the frames it was measured,
        arrays of shape (n, 2) (undistorted like the corners).
    corner_noise_px : float
        Error of one marker corner, pixels.
    min_span_px : float
        Least range of positions along its line an object must cover to count.

    Returns
    -------
    calibration : Calibration
        The refined one (``details["refined_with_lengths"]`` holds the record), or the
        given one when no object covers ``min_span_px``.
    record : dict
        The trend before and after (relative change per 100 px, per object), its
        uncertainty, the corners' shift (rms, pixels), the observations used.
    """
    from scipy.optimize import least_squares

    corners = np.asarray(calibration.details["corners_px"], float)
    side = float(calibration.details["side_m"])
    centre = corners.mean(axis=0)
    side_px = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)))
    # Pixels in marker sides about its centre, metres in marker sides: parameters of order one.
    to_norm = np.array([[1 / side_px, 0, -centre[0] / side_px], [0, 1 / side_px, -centre[1] / side_px], [0, 0, 1.0]])
    start = np.diag([1 / side, 1 / side, 1.0]) @ calibration.homography @ np.linalg.inv(to_norm)
    start = start / start[2, 2]
    world = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    corners_n = _apply(to_norm, corners)
    ends = []
    for a, b in segments:
        a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        a, b = a[ok], b[ok]
        if len(a) >= 5 and np.ptp(0.5 * (a + b) @ ((b - a).mean(axis=0) / np.hypot(*(b - a).mean(axis=0)))) >= min_span_px:
            ends.append((_apply(to_norm, a), _apply(to_norm, b)))
    record: dict[str, Any] = {"observations": [int(len(a)) for a, _ in ends]}
    if not ends:
        record["reason"] = f"no object covered {min_span_px:g} px along its line"
        return calibration, record
    slopes0, errors = _length_trend(ends, start)
    # Edge biases that follow position make the objects' trends differ: what one
    # object's trend says about the scale is uncertain by at least that much.
    spread = 0.5 * float(np.ptp(slopes0)) if len(slopes0) > 1 else 0.0
    # One object alone cannot show its bias: at least the largest spread seen between
    # the two casings of an unbiased render (0.1 % per 100 px).
    spread = max(spread, MIN_TREND_SPREAD_PER_PX * side_px)
    sigma = float(math.sqrt(spread ** 2 + np.mean(errors ** 2)) / math.sqrt(len(slopes0)))

    def matrix(p: np.ndarray) -> np.ndarray:
        return (start.ravel() + np.r_[p, 0.0]).reshape(3, 3)

    def residuals(p: np.ndarray) -> np.ndarray:
        h = matrix(p)
        projected = _apply(np.linalg.inv(h), world)
        trend = float(np.mean(_length_trend(ends, h)[0]))
        return np.r_[((projected - corners_n) * side_px / corner_noise_px).ravel(), trend / sigma]

    solution = least_squares(residuals, np.zeros(8), x_scale="jac")
    h = matrix(solution.x)
    refined = np.diag([side, side, 1.0]) @ h @ to_norm
    refined = refined / refined[2, 2]
    shift = (_apply(np.linalg.inv(h), world) - corners_n) * side_px
    per_100 = 100.0 / side_px  # relative change per normalised unit -> per 100 px
    record.update({
        "trend_before_per_100px": [float(v * per_100) for v in slopes0],
        "trend_after_per_100px": [float(v * per_100) for v in _length_trend(ends, h)[0]],
        "trend_sigma_per_100px": sigma * per_100,
        "corner_noise_px": float(corner_noise_px),
        "corner_shift_px": float(np.sqrt((shift ** 2).sum(axis=1).mean())),
    })
    # The lengths may move the corners within their noise, no further: beyond it the
    # two disagree (not rigid bodies, or the marker not in their plane).
    record["applied"] = bool(record["corner_shift_px"] <= 3.0 * corner_noise_px)
    if not record["applied"]:
        record["reason"] = (f"the lengths' trend would move the marker's corners by {record['corner_shift_px']:.2f} px, "
                            f"beyond three times their noise ({corner_noise_px:.2f} px)")
        return calibration, record
    details = {**calibration.details, "refined_with_lengths": record}
    return Calibration(refined, "marker", calibration.px_per_m, calibration.pixel_aspect, details), record
