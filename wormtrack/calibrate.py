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
from wormtrack.plane import (
    ARUCO_DICTIONARY,
    _check_pattern,
    _marker_perspective,
    _sample_frames,
    apply_homography,
    detect_markers,
    locate_markers,
    find_board_corners,
    marker_scale_along,
    parse_board,
    parse_known_points,
    refine_marker_with_lengths,
    square_scale_along,
)
from wormtrack.sidecar import load_sidecar
from wormtrack.travel_axis import LinePerspective, estimate_travel_axis, fit_line_perspective, project_onto_axis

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
    "refine_marker_with_lengths",
]

WHOLE_BOARD_TRIES = 10
"""Sampled frames in which the whole checkerboard is looked for before, when only parts
of it were seen so far, the search keeps to its visible parts."""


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

        Parameters
        ----------
        px_per_m : float
            Pixels per metre on the surface, along image y.
        pixel_aspect : float
            Pixel width / height.
        origin_px : (x, y)
            The image point that is metric (0, 0).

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

        Parameters
        ----------
        length_px : float
            The object's length in the image, pixels.
        length_m : float
            Its true length, metres.
        axis : (u_x, u_y)
            The image direction along which the length was measured (it matters only
            with non-square pixels).
        pixel_aspect : float
            Pixel width / height.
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
        """Scale from two image points ``length_m`` apart on the surface.

        Parameters
        ----------
        p1_px, p2_px : (x, y)
            The two image points, pixels.
        length_m : float
            Their distance on the surface, metres.
        pixel_aspect : float
            Pixel width / height.
        """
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
        per_frame = [locate_markers(image, dictionary) for image in images]
        seen = Counter(i for found in per_frame for i in found)
        if not seen:
            raise InputError(
                f"no {display_name(dictionary)} marker found in the first {len(images)} frames of {os.path.basename(name)}; "
                "give the scale instead (`px_per_m`) or make the marker larger/sharper in view"
            )
        if marker_id is None:
            marker_id = seen.most_common(1)[0][0]
        elif marker_id not in seen:
            raise InputError(f"{display_name(dictionary)} marker {marker_id} not found (seen: {sorted(seen)})")
        stack = np.array([found[marker_id][0] for found in per_frame if marker_id in found])  # (k, 4, 2)
        located = np.array([found[marker_id][1] for found in per_frame if marker_id in found])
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
        mapped = apply_homography(h, corners)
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
            # The corners' error: their sub-pixel estimates' disagreement (errors of the
            # image that stay from frame to frame) and the frames' spread.
            "corner_noise_px": float(math.hypot(np.nanmedian(located) if np.isfinite(located).any() else 0.0,
                                                spread if math.isfinite(spread) else 0.0)),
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
            # A board that something covers in every early frame stays covered: past
            # that, only its visible parts are looked for (the whole-board search is
            # most of the time on such a video).
            whole = bool(found) or not parts or n_read <= WHOLE_BOARD_TRIES
            detection = find_board_corners(image, (cols, rows), partial=not found, whole=whole)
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
        back = apply_homography(np.linalg.inv(h), world)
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
                "a bent board or lens distortion (give `camera`)", stacklevel=2)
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
        """Map image points to the surface plane (metres); NaN stays NaN.

        Parameters
        ----------
        x_px, y_px : array_like
            Image coordinates (broadcast together).
        """
        pts = np.stack(np.broadcast_arrays(np.asarray(x_px, float), np.asarray(y_px, float)), axis=-1)
        out = apply_homography(self.homography, pts)
        return out[..., 0], out[..., 1]

    def to_pixels(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`to_metres`.

        Parameters
        ----------
        x_m, y_m : array_like
            Metric coordinates on the surface (broadcast together).
        """
        pts = np.stack(np.broadcast_arrays(np.asarray(x_m, float), np.asarray(y_m, float)), axis=-1)
        out = apply_homography(np.linalg.inv(self.homography), pts)
        return out[..., 0], out[..., 1]

    def metres_per_px(self, point_px: Sequence[float], axis: Sequence[float]) -> float:
        """Local scale: metres on the surface per pixel step along ``axis`` at ``point_px``.

        Parameters
        ----------
        point_px : (x, y)
            Where, pixels.
        axis : (u_x, u_y)
            The image direction (any length).
        """
        p = np.asarray(point_px, float)
        u = np.asarray(axis, float)
        u = u / np.hypot(*u)
        # Central difference of the map over +-half a pixel (exact to 1e-9 for any sane homography).
        a, b = apply_homography(self.homography, np.array([p - 0.5 * u, p + 0.5 * u]))
        return float(np.hypot(*(b - a)))

    def px_per_m_along(self, point_px: Sequence[float], axis: Sequence[float]) -> float:
        """Local scale at ``point_px``: image pixels per metre on the surface along image ``axis``.

        For a marker or board seen obliquely this differs along and across the travel
        axis; ``px_per_m`` (a nominal value) is neither. ``point_px`` and ``axis`` are
        those of :meth:`metres_per_px`.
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
            return None if ok else f"`{name}` must be a positive number, not {v!r}"

        problems = [positive(n) for n in ("px_per_m", "marker_mm", "square_mm", "casing_length_mm")]
        problems.append(None if (self.board is None) == (self.square_mm is None)
                        else "a checkerboard needs both its inner corners (`board`) and its square size (`square_mm`)")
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
    """What :func:`choose_scale` decided: the level used and its sources in the order tried.

    Attributes
    ----------
    level : {"given", "sidecar", "none"}
        Whose sources are used: the run's, the sidecar's, or none given.
    sources : ScaleSources
        That level's sources.
    order : tuple of str
        Their :data:`SCALE_PRECEDENCE` names in the order tried.
    """

    level: Literal["given", "sidecar", "none"]
    sources: ScaleSources
    order: tuple[str, ...]


def choose_scale(given: ScaleSources | None, sidecar: ScaleSources | None = None) -> ScaleChoice:
    """The one scale rule: which level, and in which order its sources are tried.

    What is given for the run wins over the sidecar as a whole; within a level,
    :data:`SCALE_PRECEDENCE`. The first source in ``order`` gives the calibration when
    it can be used, the next ones otherwise; the rest are cross-checks.

    Parameters
    ----------
    given : ScaleSources or None
        The sources given for the run (flags, a manifest row, the API's config).
    sidecar : ScaleSources, optional
        The video's sidecar's sources.

    Returns
    -------
    ScaleChoice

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
                f"no scale for {name}: give `px_per_m`, `board` COLSxROWS with `square_mm`, `marker_mm` (a marker in view; "
                f"`marker_dict`, default {ARUCO_DICTIONARY}), `known` \"X1,Y1;X2,Y2;MM\" or `casing_length_mm`, or put them in "
                "its sidecar JSON"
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
        sidecar = ScaleSources.from_sidecar(load_sidecar(video))
    return resolve_scale(video, sources, sidecar, pixel_aspect=pixel_aspect, required=required, camera=camera).calibration
