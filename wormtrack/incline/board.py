"""The board's top edge: its angle in one image, in every frame of a video, or from a log.

Image convention: x right, y down. A board *image angle* is the angle of its top edge
above the image horizontal, positive when the edge rises to the right; the tilt is its
magnitude (the camera is assumed square-on to the board's plane with no roll, so the
image angle is the board's angle). Through a lens model the edge points are
undistorted before the line is fitted (:meth:`BoardLine.undistorted`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.incline._common import _finite, angle_of, problems, undistort
from wormtrack.schema import ANGLE_LOG_COLUMNS, BOARD_ANGLE_COLUMNS, require_columns

__all__ = [
    "BoardLine",
    "BoardAngle",
    "detect_board_line",
    "detect_board_angle",
    "measure_board_angles",
    "load_angle_log",
]


@dataclass(frozen=True)
class BoardLine:
    """A straight board edge found in one image.

    Attributes
    ----------
    angle_deg : float
        Image angle of the edge above the horizontal, degrees in (-90, 90]; positive
        when the edge rises to the right (image y points down).
    uncertainty_deg : float
        Standard error of ``angle_deg`` from the scatter of the sub-pixel edge points.
    point_px : (float, float)
        A point on the edge (the centroid of the points used), pixels.
    n_points : int
        Edge points used in the final fit (profiles across the edge every few pixels).
    rms_px : float
        RMS distance of those points from the line.
    length_px : float
        Extent of the points along the line.
    edge_px : ndarray, shape (n_points, 2)
        The sub-pixel edge points the line was fitted to, pixels.
    """

    angle_deg: float
    uncertainty_deg: float
    point_px: tuple[float, float]
    n_points: int
    rms_px: float
    length_px: float
    edge_px: np.ndarray = field(default_factory=lambda: np.empty((0, 2)), repr=False, compare=False)

    @property
    def tilt_deg(self) -> float:
        """Magnitude of the board angle, degrees."""
        return abs(self.angle_deg)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector along the edge, pointing to the image right."""
        a = math.radians(self.angle_deg)
        return np.array([math.cos(a), -math.sin(a)])

    @property
    def normal(self) -> np.ndarray:
        """Unit normal pointing down in the image (into the board)."""
        dx, dy = self.direction
        return np.array([-dy, dx]) if dx >= 0 else np.array([dy, -dx])

    @property
    def downhill(self) -> np.ndarray:
        """Unit vector along the edge pointing down the slope in the image.

        For a level edge (angle 0) this is the image right, by convention.
        """
        return -self.direction if self.angle_deg > 0 else self.direction

    def distance_px(self, x_px, y_px):
        """Signed distance of points from the line, positive below it (image y down)."""
        n = self.normal
        return (np.asarray(x_px) - self.point_px[0]) * n[0] + (np.asarray(y_px) - self.point_px[1]) * n[1]

    def undistorted(self, camera) -> BoardLine:
        """The edge as an ideal pinhole camera would have seen it: its points undistorted, the line refitted.

        A straight edge seen through a lens is bent; its undistorted points lie on a
        line again, whose angle is the board's.

        Parameters
        ----------
        camera : wormtrack.lens.CameraModel or None
            The lens; None returns the line itself.
        """
        if camera is None or len(self.edge_px) < 2:
            return self
        x, y = undistort(camera, self.edge_px[:, 0], self.edge_px[:, 1])
        return _principal_line(np.column_stack([x, y]))

    def to_dict(self) -> dict[str, Any]:
        """The line as a JSON-ready record (without its edge points)."""
        return {
            "angle_deg": self.angle_deg,
            "tilt_deg": self.tilt_deg,
            "uncertainty_deg": self.uncertainty_deg,
            "point_px": list(self.point_px),
            "n_points": self.n_points,
            "rms_px": self.rms_px,
            "length_px": self.length_px,
        }


class BoardAngle(NamedTuple):
    """``(angle_deg, uncertainty_deg)`` of a board edge (see :class:`BoardLine`).

    Attributes
    ----------
    angle_deg : float
        Image angle of the edge, degrees (positive rising to the right).
    uncertainty_deg : float
        Its standard error, degrees.
    """

    angle_deg: float
    uncertainty_deg: float


def _angle_diff(a: float, b: float) -> float:
    """Difference of two line angles in degrees, folded into [-90, 90)."""
    return (a - b + 90.0) % 180.0 - 90.0


def _to_gray(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
        raise InputError(f"expected an image array (h, w) or (h, w, 3), got {getattr(image, 'shape', type(image))}")
    if image.ndim == 3:
        if image.shape[2] == 1:
            image = image[:, :, 0]
        elif image.shape[2] in (3, 4):
            image = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]).astype(np.uint8, copy=False), cv2.COLOR_BGR2GRAY)
        else:
            raise InputError(f"expected 1, 3 or 4 colour channels, got {image.shape[2]}")
    return image.astype(np.float32, copy=False)


def _smooth(gray: np.ndarray, sigma_px: float) -> np.ndarray:
    return cv2.GaussianBlur(gray, (0, 0), sigma_px)


def _hough_candidates(smooth: np.ndarray, roi, max_lines: int = 40) -> list[tuple[float, float, int]]:
    """(rho, theta, rank) of straight lines, strongest first (OpenCV sorts by votes)."""
    h, w = smooth.shape
    u8 = np.clip(smooth, 0, 255).astype(np.uint8)
    gx = cv2.Sobel(u8, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(u8, cv2.CV_32F, 0, 1)
    mag = np.abs(gx) + np.abs(gy)
    strongest = float(np.percentile(mag, 99.5))
    hi = max(20.0, 0.5 * strongest)
    edges = cv2.Canny(u8, hi / 2.5, hi)
    # Dark props (a cord, a marker) set the strongest gradients: a light board's top
    # edge against a light wall is three times weaker. Its edges come from a second,
    # lower threshold (the Hough vote still asks for a long straight line).
    low = max(20.0, 0.15 * strongest)
    if low < hi:
        edges |= cv2.Canny(u8, low / 2.5, low)
    # Frame borders (letterboxing, encoder edge artefacts) are straight and long but
    # never the board: blank a few pixels along them.
    border = 4
    edges[:border, :] = 0
    edges[-border:, :] = 0
    edges[:, :border] = 0
    edges[:, -border:] = 0
    if roi is not None:
        x, y, rw, rh = roi
        keep = np.zeros_like(edges)
        keep[y : y + rh, x : x + rw] = 1
        edges = edges * keep
    threshold = max(15, int(0.2 * min(w, h) if roi is None else 0.2 * min(roi[2], roi[3])))
    lines = cv2.HoughLines(edges, 1, np.pi / 720, threshold)
    if lines is None:
        return []
    # One strong line fills the top of the list with its near-duplicates (neighbouring
    # angle and offset bins), and a long vertical cord with its own: keep the
    # strongest of each, so that a weaker but distinct edge (a board's top edge half
    # hidden by the robot on it) still gets its turn.
    kept: list[tuple[float, float, int]] = []
    for k, ((r, t),) in enumerate(lines):
        duplicate = False
        for r0, t0, _ in kept:
            dt = abs(t - t0)
            same_dir = dt < math.radians(1.5) or abs(dt - math.pi) < math.radians(1.5)
            if same_dir and abs((r if dt < 1.0 else -r) - r0) < 4.0:
                duplicate = True
                break
        if not duplicate:
            kept.append((float(r), float(t), k))
            if len(kept) >= max_lines:
                break
    return kept


def _line_from_hough(rho: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """(point, direction pointing right) of the Hough line x cos θ + y sin θ = ρ."""
    n = np.array([math.cos(theta), math.sin(theta)])
    d = np.array([n[1], -n[0]])
    if d[0] < 0 or (d[0] == 0 and d[1] > 0):
        d = -d
    return rho * n, d


def _segment_range(p0: np.ndarray, d: np.ndarray, shape: tuple[int, int], margin: float) -> tuple[float, float] | None:
    """Range of t for which p0 + t d lies inside the image (less a margin)."""
    h, w = shape
    lo, hi = -np.inf, np.inf
    for axis, size in ((0, w), (1, h)):
        if abs(d[axis]) < 1e-12:
            if not margin <= p0[axis] <= size - 1 - margin:
                return None
            continue
        t1 = (margin - p0[axis]) / d[axis]
        t2 = (size - 1 - margin - p0[axis]) / d[axis]
        lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
    return (lo, hi) if hi - lo > 10 else None


def _refine_line(
    smooth: np.ndarray,
    p0: np.ndarray,
    d: np.ndarray,
    *,
    half_width_px: float,
    step_px: float,
    polarity: int | None,
    t_range: tuple[float, float] | None = None,
) -> tuple[BoardLine, int] | None:
    """Sub-pixel edge points across a predicted line, then a robust straight-line fit.

    Profiles of the smoothed grey image are sampled across the line every ``step_px``;
    each gives the position of the strongest gradient of the expected polarity
    (parabolic peak interpolation). A total-least-squares line is fitted with
    iterative 3-sigma rejection, which drops the points where an object on the board
    hides its edge.
    """
    h, w = smooth.shape
    span = _segment_range(p0, d, (h, w), half_width_px + 1)
    if span is None:
        return None
    if t_range is not None:
        span = (max(span[0], t_range[0]), min(span[1], t_range[1]))
        if span[1] - span[0] < 10:
            return None
    n = np.array([-d[1], d[0]])
    if n[1] < 0:
        n = -n
    t = np.arange(span[0], span[1], step_px)
    o = np.arange(-half_width_px, half_width_px + 0.25, 0.5)
    xs = (p0[0] + t[:, None] * d[0] + o[None, :] * n[0]).astype(np.float32)
    ys = (p0[1] + t[:, None] * d[1] + o[None, :] * n[1]).astype(np.float32)
    prof = cv2.remap(smooth, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    deriv = np.gradient(prof, 0.5, axis=1)
    if polarity is None:
        strongest = deriv[np.arange(len(t)), np.argmax(np.abs(deriv), axis=1)]
        polarity = 1 if np.median(strongest) >= 0 else -1
    signed = polarity * deriv
    k = np.argmax(signed, axis=1)
    peak = signed[np.arange(len(t)), k]
    strong = peak > max(2.0, 0.35 * float(np.median(peak[peak > 0])) if np.any(peak > 0) else 2.0)
    interior = (k > 0) & (k < len(o) - 1)
    use = strong & interior
    if use.sum() < 6:
        return None
    ku = k[use]
    rows = np.nonzero(use)[0]
    y0, y1, y2 = signed[rows, ku - 1], signed[rows, ku], signed[rows, ku + 1]
    denom = y0 - 2 * y1 + y2
    shift = np.where(np.abs(denom) > 1e-9, 0.5 * (y0 - y2) / np.where(denom == 0, 1, denom), 0.0)
    off = o[ku] + 0.5 * np.clip(shift, -1, 1)
    pts = p0[None, :] + t[rows, None] * d[None, :] + off[:, None] * n[None, :]
    inl = np.ones(len(pts), bool)
    centre = direction = None
    for _ in range(8):
        if inl.sum() < 6:
            return None
        centre = pts[inl].mean(axis=0)
        _, _, vt = np.linalg.svd(pts[inl] - centre, full_matrices=False)
        direction = vt[0] if vt[0][0] >= 0 else -vt[0]
        normal = np.array([-direction[1], direction[0]])
        r = (pts - centre) @ normal
        sigma = 1.4826 * float(np.median(np.abs(r[inl] - np.median(r[inl]))))
        new = np.abs(r) <= max(3.0 * sigma, 0.35)
        if np.array_equal(new, inl):
            break
        inl = new
    if inl.sum() < 6:
        return None
    line = _line_through(pts[inl], centre, direction)
    return line, polarity


def _line_through(points: np.ndarray, centre: np.ndarray, direction: np.ndarray) -> BoardLine:
    """The :class:`BoardLine` of edge points about a centre and direction (a total-least-squares fit)."""
    along = (points - centre) @ direction
    resid = (points - centre) @ np.array([-direction[1], direction[0]])
    dof = max(len(points) - 2, 1)
    rms = float(np.sqrt(np.sum(resid**2) / dof))
    spread = float(np.sum((along - along.mean()) ** 2))
    se_rad = rms / math.sqrt(spread) if spread > 0 else float("inf")
    return BoardLine(
        angle_deg=angle_of(direction),
        uncertainty_deg=math.degrees(se_rad),
        point_px=(float(centre[0]), float(centre[1])),
        n_points=len(points),
        rms_px=rms,
        length_px=float(along.max() - along.min()),
        edge_px=points,
    )


def _principal_line(points: np.ndarray) -> BoardLine:
    """The total-least-squares line through edge points (no rejection)."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    return _line_through(points, centre, vt[0] if vt[0][0] >= 0 else -vt[0])


def _refine_twice(smooth, p0, d, polarity, half_width_px, step_px):
    first = _refine_line(smooth, p0, d, half_width_px=half_width_px, step_px=step_px, polarity=polarity)
    if first is None:
        return None
    line, pol = first
    second = _refine_line(
        smooth, np.asarray(line.point_px), line.direction, half_width_px=min(half_width_px, 4.0), step_px=step_px, polarity=pol
    )
    return second if second is not None else first


def _check_detect_args(expected_deg, tolerance_deg, near_px, roi, smooth_px, step_px) -> None:
    found = [
        None if expected_deg is None or (_finite(expected_deg) and -90 < float(expected_deg) <= 90) else f"`expected_deg` must lie in (-90, 90], not {expected_deg!r}",
    ] + problems("positive", {"tolerance_deg": tolerance_deg, "smooth_px": smooth_px, "step_px": step_px})
    if near_px is not None and (len(near_px) != 2 or not all(_finite(v) for v in near_px)):
        found.append(f"`near_px` must be a point (x, y), not {near_px!r}")
    if roi is not None and (len(roi) != 4 or any(int(v) != v for v in roi) or roi[2] <= 0 or roi[3] <= 0):
        found.append(f"`roi` must be (x, y, w, h) with positive integer w, h, not {roi!r}")
    check_all(found, context="detect_board_line")


def detect_board_line(
    image: np.ndarray,
    *,
    expected_deg: float | None = None,
    tolerance_deg: float = 8.0,
    near_px: tuple[float, float] | None = None,
    roi: tuple[int, int, int, int] | None = None,
    previous: BoardLine | None = None,
    smooth_px: float = 1.2,
    step_px: float = 3.0,
) -> BoardLine:
    """Find the board's top edge in an image and measure its angle to sub-pixel precision.

    Straight-line candidates come from Canny edges and a Hough transform (0.25°
    steps); the chosen one is refined from sub-pixel edge points sampled across it (a
    robust total-least-squares fit), which gives the angle to a few hundredths of a
    degree on a long, sharp edge and its standard error.

    Which line is the board: candidates within ``tolerance_deg`` of ``expected_deg``
    (when given); among the sharp lines (length over scatter at least 0.3 of the
    best), the one closest *below* ``near_px`` (an object resting on the board, e.g.
    the tracked robot); otherwise, among the sharp lines parallel (±1.5°) to the
    best one, the uppermost one (a board seen from
    the side shows two parallel edges; objects rest on the top one).

    Parameters
    ----------
    image : ndarray
        ``(h, w, 3)`` BGR or ``(h, w)`` grey image.
    expected_deg : float, optional
        Expected image angle (see :class:`BoardLine`), degrees.
    tolerance_deg : float
        Accepted deviation from ``expected_deg``.
    near_px : (x, y), optional
        A point just above the board (an object lying on it).
    roi : (x, y, w, h), optional
        Look for candidate lines only in this rectangle.
    previous : BoardLine, optional
        The edge in a neighbouring frame: refined directly from it (no Hough search),
        falling back to the search when it is lost. Meant for frame-by-frame use.
    smooth_px : float
        Gaussian smoothing (sigma, pixels) before taking gradients.
    step_px : float
        Spacing of the profiles along the edge, pixels.

    Returns
    -------
    BoardLine

    Raises
    ------
    InputError
        Bad arguments, or no straight edge matching the constraints in the image.

    Examples
    --------
    >>> line = detect_board_line(frame)  # doctest: +SKIP
    >>> line.angle_deg, line.uncertainty_deg
    (22.31, 0.04)
    """
    _check_detect_args(expected_deg, tolerance_deg, near_px, roi, smooth_px, step_px)
    smooth = _smooth(_to_gray(image), smooth_px)
    if previous is not None:
        refined = _refine_twice(smooth, np.asarray(previous.point_px), previous.direction, None, 8.0, step_px)
        if refined is not None:
            line = refined[0]
            # A fit that scatters far more than the previous one has mixed in another
            # edge (a casing's foot, a shadow, blur): search afresh instead.
            if (
                abs(_angle_diff(line.angle_deg, previous.angle_deg)) < 3.0
                and line.length_px > 0.5 * previous.length_px
                and abs(float(previous.distance_px(*line.point_px))) < 6.0
                and line.rms_px <= max(1.5 * previous.rms_px, previous.rms_px + 0.3)
            ):
                return line
    candidates = _hough_candidates(smooth, roi)
    found: list[BoardLine] = []
    for rho, theta, rank in candidates:
        p0, d = _line_from_hough(rho, theta)
        angle = angle_of(d)
        if expected_deg is not None and abs(_angle_diff(angle, float(expected_deg))) > tolerance_deg:
            continue
        # Hough returns near-duplicates of each line: refine one per (angle, offset).
        if any(abs(_angle_diff(angle, other.angle_deg)) < 1.0 and abs(float(other.distance_px(*p0))) < 2.5 for other in found):
            continue
        refined = _refine_twice(smooth, p0, d, None, 3.0, step_px)
        if refined is None:
            continue
        line = refined[0]
        if expected_deg is not None and abs(_angle_diff(line.angle_deg, float(expected_deg))) > tolerance_deg:
            continue
        if any(abs(_angle_diff(line.angle_deg, other.angle_deg)) < 1.0 and abs(float(other.distance_px(*line.point_px))) < 2.0 for other in found):
            continue
        found.append(line)
    if not found:
        raise InputError(
            "no straight board edge found in the image"
            + (f" within {tolerance_deg}° of {expected_deg}°" if expected_deg is not None else "")
            + ": check that the board's edge is in view, or give `expected_deg` / `roi`"
        )
    longest = max(line.length_px for line in found)
    # A line through two different edges also collects many points, but scattered:
    # rank by length over scatter, among the lines at least half as long as the longest.
    found = [line for line in found if line.length_px >= 0.5 * longest]

    def score(line: BoardLine) -> float:
        return line.length_px / max(line.rms_px, 0.2)

    best = max(found, key=score)
    sharp = [line for line in found if score(line) > 0.3 * score(best)]
    if near_px is not None:
        # distance_px is positive below a line; an object rests just above the board.
        # Only sharp lines: one that runs along the object's foot and on along the
        # edge beyond it passes closer below the object than the edge itself does.
        above = [(-float(line.distance_px(*near_px)), line) for line in sharp]
        above = [(dist, line) for dist, line in above if dist > -3.0]
        if above:
            return min(above, key=lambda item: item[0])[1]
    family = [line for line in sharp if abs(_angle_diff(line.angle_deg, best.angle_deg)) < 1.5]
    centre_x = smooth.shape[1] / 2.0

    def height_at_centre(line: BoardLine) -> float:
        d = line.direction
        if abs(d[0]) < 1e-9:
            return line.point_px[1]
        return line.point_px[1] + (centre_x - line.point_px[0]) * d[1] / d[0]

    return min(family, key=height_at_centre)


def _same_edge(line: BoardLine, previous: BoardLine) -> bool:
    """Whether ``line`` continues ``previous`` (the board turns little between frames)."""
    return abs(_angle_diff(line.angle_deg, previous.angle_deg)) < 3.0 and abs(float(previous.distance_px(*line.point_px))) < 6.0


def detect_board_angle(image: np.ndarray, **kwargs) -> BoardAngle:
    """Image angle of the board's top edge and its standard error, degrees.

    A shortcut for ``detect_board_line(image, **kwargs)`` that returns
    ``(angle_deg, uncertainty_deg)``; positive angles rise to the right (image y down).
    Use ``abs(angle_deg)`` as the incline of a board seen square-on.

    Parameters
    ----------
    image : ndarray
        ``(h, w, 3)`` BGR or ``(h, w)`` grey image.
    **kwargs
        Constraints of :func:`detect_board_line` (``expected_deg``, ``near_px``, ``roi``, ...).

    Examples
    --------
    >>> angle_deg, sigma_deg = detect_board_angle(frame)  # doctest: +SKIP
    """
    line = detect_board_line(image, **kwargs)
    return BoardAngle(line.angle_deg, line.uncertainty_deg)


def measure_board_angles(
    video_path: str | os.PathLike,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    fps: float | None = None,
    every: int = 1,
    expected_deg: float | None = None,
    tolerance_deg: float = 8.0,
    near_px: Mapping[int, tuple[float, float]] | None = None,
    roi: tuple[int, int, int, int] | None = None,
    relock_frames: int = 5,
    camera=None,
) -> pd.DataFrame:
    """The board edge in every ``every``-th frame of a video.

    Each frame's edge is refined from the previous one (fast and consistent while the
    board turns); the Hough search runs on the first frame and whenever the edge is
    lost. A search that finds a different line than the last one (a flash, a passing
    object) is not followed on: that frame is left empty and the next ones are refined
    from the last good edge, until the old edge has been lost for ``relock_frames``
    frames in a row.

    Parameters
    ----------
    video_path : path-like
    start_s, end_s, fps : float, optional
        Span analysed and frame-rate override (see :func:`wormtrack.video.iter_frames`).
    every : int
        Measure every ``every``-th frame.
    expected_deg, tolerance_deg, roi :
        Constraints of the first search (see :func:`detect_board_line`).
    near_px : mapping of frame index to (x, y), optional
        Per frame, a point just above the board (the tracked robot).
    relock_frames : int
        Frames the last good edge must have been lost for before a different line is
        followed.
    camera : wormtrack.lens.CameraModel, optional
        The lens: each edge is found in the frame as recorded, then its points are
        undistorted and the line refitted (:meth:`BoardLine.undistorted`), so the
        angles and points of the table are an ideal pinhole camera's. ``near_px``
        stays in the recorded frame's pixels.

    Returns
    -------
    DataFrame
        :data:`wormtrack.schema.BOARD_ANGLE_COLUMNS`: ``frame, t_s, angle_deg,
        angle_uncertainty_deg, point_x_px, point_y_px, n_points, rms_px``; NaN where no
        edge was found (with a warning giving the count).
    """
    from wormtrack.video import iter_frames

    check_all(problems("integer >= 1", {"every": every, "relock_frames": relock_frames}), context="measure_board_angles")
    rows = []
    previous: BoardLine | None = None
    lost = 0
    streak = 0
    for frame in iter_frames(video_path, start_s=start_s, end_s=end_s, fps=fps):
        if frame.index % every:
            continue
        hint = None if near_px is None else near_px.get(frame.index)
        try:
            expected = expected_deg if previous is None else previous.angle_deg
            tol = tolerance_deg if previous is None else 3.0
            line = detect_board_line(
                frame.image, expected_deg=expected, tolerance_deg=tol, near_px=hint, roi=roi, previous=previous
            )
            if previous is not None and streak < relock_frames and not _same_edge(line, previous):
                raise InputError("a different line than the board's edge in the previous frames")
        except InputError:
            lost += 1
            streak += 1
            rows.append((frame.index, frame.t_s) + (math.nan,) * 6)
            continue
        streak = 0
        previous = line
        seen = line.undistorted(camera)
        rows.append(
            (frame.index, frame.t_s, seen.angle_deg, seen.uncertainty_deg, seen.point_px[0], seen.point_px[1], seen.n_points, seen.rms_px)
        )
    table = pd.DataFrame(rows, columns=list(BOARD_ANGLE_COLUMNS))
    if table.empty:
        raise InputError(f"no frames in the selected span of {Path(video_path).name}")
    if lost:
        warnings.warn(f"{Path(video_path).name}: no board edge found in {lost} of {len(table)} frames", stacklevel=2)
    if table["angle_deg"].isna().all():
        raise InputError(f"{Path(video_path).name}: no board edge found in any frame: is the board's edge in view?")
    return table


# ---------------------------------------------------------------------------------
# Angle logs


def load_angle_log(path: str | os.PathLike, *, topic: str | None = None, field: str | None = None) -> pd.DataFrame:
    """Read a board-angle log: CSV ``t_s,angle_deg`` or an MCAP channel.

    Parameters
    ----------
    path : path-like
        ``.csv`` with columns ``t_s`` and ``angle_deg`` (time in seconds on the video's
        clock), or an MCAP file / split-bag folder.
    topic, field : str, optional
        MCAP channel and numeric field (see :func:`wormtrack.mcap_io.read_channel`);
        ``topic`` is required for MCAP. Values must be degrees; time is seconds since
        the first message.

    Returns
    -------
    DataFrame
        ``t_s, angle_deg`` sorted by time.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"angle log not found: {path}")
    if path.suffix.lower() == ".csv":
        try:
            # As text, so that "n/a" or an empty cell is seen (pandas would make them NaN).
            table = pd.read_csv(path, dtype=str, keep_default_na=False)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
            raise InputError(f"cannot read angle log {path.name}: {error}") from None
        require_columns(table, ANGLE_LOG_COLUMNS, context=f"angle log {path.name}")
        table = table[list(ANGLE_LOG_COLUMNS)].apply(lambda column: pd.to_numeric(column.str.strip(), errors="coerce"))
        bad = table.isna().any(axis=1)
        if bad.any():
            # A value that is not a number is a broken log, not a gap to skip quietly.
            rows = ", ".join(str(i + 2) for i in np.flatnonzero(bad.to_numpy())[:5])
            raise InputError(f"angle log {path.name}: {int(bad.sum())} row(s) with a value that is not a number (line {rows})")
    else:
        from wormtrack.mcap_io import read_channel

        if topic is None:
            raise InputError(f"angle log {path.name} is not a CSV: give the MCAP topic (and field) of the angle (`angle_topic`, `angle_field`)")
        channel = read_channel(path, topic, field)
        table = pd.DataFrame({"t_s": channel["t_s"].to_numpy(float), "angle_deg": channel["value"].to_numpy(float)})
    table = table.sort_values("t_s").reset_index(drop=True)
    if len(table) < 2:
        raise InputError(f"angle log {path.name} has fewer than 2 usable rows")
    return table

