"""Incline tests: friction coefficients from tilt and slide videos.

Three ways the paper (Ge et al. 2019, section 4) measures friction, each from footage:

tilt test (:func:`analyze_tilt`)
    The robot rests on a board that is raised slowly until it slips. At the critical
    angle θ*, ``m g sin θ* = μs m g cos θ*`` (paper eqs. 10-12), so ``μs = tan θ*``.
    The board angle comes from the board's top edge in every frame (or from an angle
    log, cross-checked against the video); the slip onset from the robot's motion
    along the board.
slide test (:func:`analyze_slide`)
    A block released on a fixed slope slides with ``a = g (sin θ - μk cos θ)``, so
    ``μk = tan θ - a / (g cos θ)``. Without a scale (px/m) the acceleration is known in
    px/s² only; several tilts of one block then give both the scale and μk
    (:func:`fit_multi_tilt`).
spring scale (:func:`kinetic_from_force`)
    ``μk = F / (M g)`` from the force that keeps the robot sliding.

Image convention: x right, y down. A board *image angle* is the angle of its top edge
above the image horizontal, positive when the edge rises to the right; the tilt is its
magnitude (the camera is assumed square-on to the board's plane with no roll, so the
image angle is the board's angle).

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, "An earthworm-inspired friction-controlled soft
robot capable of bidirectional locomotion", Bioinspir. Biomim. 14 036004 (2019),
eqs. (10)-(12) and section 4.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all

__all__ = [
    "G_M_S2",
    "BoardLine",
    "BoardAngle",
    "detect_board_line",
    "detect_board_angle",
    "measure_board_angles",
    "load_angle_log",
    "find_slip_onset",
    "SlipOnset",
    "TiltResult",
    "analyze_tilt",
    "TrialSummary",
    "summarize_trials",
    "fit_constant_acceleration",
    "AccelFit",
    "SlideResult",
    "analyze_slide",
    "mu_k_from_slide",
    "MultiTiltFit",
    "fit_multi_tilt",
    "KineticResult",
    "kinetic_from_force",
    "plot_tilt",
    "plot_slide",
    "plot_multi_tilt",
    "save_tilt",
    "save_slide",
]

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


def _problems(rule: str, values: Mapping[str, Any], *, optional: bool = False) -> list[str | None]:
    """One message per value breaking ``rule`` (a key of ``_RULES``), for :func:`check_all`.

    With ``optional``, ``None`` passes.
    """
    what, ok = _RULES[rule]
    return [None if (optional and v is None) or ok(v) else f"{name} must be {what}, not {v!r}" for name, v in values.items()]


def _settings(arguments: Mapping[str, Any], *skip: str) -> dict[str, Any]:
    """A call's arguments (``locals()`` on entry) for the provenance record.

    Paths become strings; tables (an angle log given as a DataFrame) are left out.
    """
    return {
        name: str(value) if isinstance(value, os.PathLike) else value
        for name, value in arguments.items()
        if name not in skip and not isinstance(value, pd.DataFrame)
    }


def _opt(value: Any) -> Any:
    """``None`` for missing / non-finite numbers, a Python float otherwise (JSON-friendly)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _numbers(obj: Any, names: str) -> dict[str, Any]:
    """``{name: _opt(obj.name)}`` for the space-separated ``names`` (JSON records)."""
    return {name: _opt(getattr(obj, name)) for name in names.split()}


# ---------------------------------------------------------------------------------
# Board edge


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
    """

    angle_deg: float
    uncertainty_deg: float
    point_px: tuple[float, float]
    n_points: int
    rms_px: float
    length_px: float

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

    def to_dict(self) -> dict[str, Any]:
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
    """``(angle_deg, uncertainty_deg)`` of a board edge (see :class:`BoardLine`)."""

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


def _angle_of(d: np.ndarray) -> float:
    a = math.degrees(math.atan2(-d[1], d[0]))
    # Fold into (-90, 90]: a line has no sense of direction.
    if a <= -90:
        a += 180
    elif a > 90:
        a -= 180
    return a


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
    along = (pts[inl] - centre) @ direction
    resid = (pts[inl] - centre) @ np.array([-direction[1], direction[0]])
    dof = max(int(inl.sum()) - 2, 1)
    rms = float(np.sqrt(np.sum(resid**2) / dof))
    spread = float(np.sum((along - along.mean()) ** 2))
    se_rad = rms / math.sqrt(spread) if spread > 0 else float("inf")
    line = BoardLine(
        angle_deg=_angle_of(direction),
        uncertainty_deg=math.degrees(se_rad),
        point_px=(float(centre[0]), float(centre[1])),
        n_points=int(inl.sum()),
        rms_px=rms,
        length_px=float(along.max() - along.min()),
    )
    return line, polarity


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
    problems = [
        None if expected_deg is None or (_finite(expected_deg) and -90 < float(expected_deg) <= 90) else f"expected_deg must lie in (-90, 90], not {expected_deg!r}",
    ] + _problems("positive", {"tolerance_deg": tolerance_deg, "smooth_px": smooth_px, "step_px": step_px})
    if near_px is not None and (len(near_px) != 2 or not all(_finite(v) for v in near_px)):
        problems.append(f"near_px must be a point (x, y), not {near_px!r}")
    if roi is not None and (len(roi) != 4 or any(int(v) != v for v in roi) or roi[2] <= 0 or roi[3] <= 0):
        problems.append(f"roi must be (x, y, w, h) with positive integer w, h, not {roi!r}")
    check_all(problems, context="detect_board_line")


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
        angle = _angle_of(d)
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
            + ": check that the board's edge is in view, or give expected_deg / roi"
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

    Returns
    -------
    DataFrame
        ``frame, t_s, angle_deg, angle_uncertainty_deg, point_x_px, point_y_px,
        n_points, rms_px``; NaN where no edge was found (with a warning giving the
        count).
    """
    from wormtrack.video import iter_frames

    check_all(_problems("integer >= 1", {"every": every, "relock_frames": relock_frames}), context="measure_board_angles")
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
        rows.append(
            (frame.index, frame.t_s, line.angle_deg, line.uncertainty_deg, line.point_px[0], line.point_px[1], line.n_points, line.rms_px)
        )
    table = pd.DataFrame(
        rows, columns=["frame", "t_s", "angle_deg", "angle_uncertainty_deg", "point_x_px", "point_y_px", "n_points", "rms_px"]
    )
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
        missing = [c for c in ("t_s", "angle_deg") if c not in table.columns]
        if missing:
            raise InputError(f"angle log {path.name} lacks column(s) {', '.join(missing)} (needs t_s,angle_deg)")
        table = table[["t_s", "angle_deg"]].apply(lambda column: pd.to_numeric(column.str.strip(), errors="coerce"))
        bad = table.isna().any(axis=1)
        if bad.any():
            # A value that is not a number is a broken log, not a gap to skip quietly.
            rows = ", ".join(str(i + 2) for i in np.flatnonzero(bad.to_numpy())[:5])
            raise InputError(f"angle log {path.name}: {int(bad.sum())} row(s) with a value that is not a number (line {rows})")
    else:
        from wormtrack.mcap_io import read_channel

        if topic is None:
            raise InputError(f"angle log {path.name} is not a CSV: give the MCAP topic (and field) of the angle")
        channel = read_channel(path, topic, field)
        table = pd.DataFrame({"t_s": channel["t_s"].to_numpy(float), "angle_deg": channel["value"].to_numpy(float)})
    table = table.sort_values("t_s").reset_index(drop=True)
    if len(table) < 2:
        raise InputError(f"angle log {path.name} has fewer than 2 usable rows")
    return table


# ---------------------------------------------------------------------------------
# Slip onset


@dataclass(frozen=True)
class SlipOnset:
    """When an object at rest starts to move (see :func:`find_slip_onset`).

    Attributes
    ----------
    slipped : bool
    t_s : float
        Onset time (sub-frame, from a hinge fit); NaN when it never slipped.
    uncertainty_s : float
        Standard error of ``t_s`` (hinge fit and frame quantisation).
    index : int
        First sample of the sustained departure (-1 without one).
    noise : float
        Noise of the position at rest (same units as the input).
    threshold : float
        Departure that counts as motion.
    """

    slipped: bool
    t_s: float
    uncertainty_s: float
    index: int
    noise: float
    threshold: float


def _robust_sigma(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    if len(values) < 3:
        return float("nan")
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def find_slip_onset(
    t_s: np.ndarray,
    s: np.ndarray,
    *,
    k_sigma: float = 6.0,
    min_departure: float = 0.0,
    sustain: int = 5,
    baseline_window: int = 30,
    persist: bool = True,
) -> SlipOnset:
    """First sustained departure of a position from rest, and its sub-frame time.

    ``s`` is the position along the direction of expected motion (downhill positive).
    The noise σ comes from the frame-to-frame differences (robust, so a short slip at
    the end does not inflate it). Motion starts at the first sample where ``s`` exceeds
    the median of the preceding ``baseline_window`` samples by ``max(k_sigma σ,
    min_departure)``, stays beyond it for ``sustain`` samples and, with ``persist``,
    never comes back to rest afterwards (within half that departure of the baseline):
    an object that slips keeps sliding or stays where it stopped, while a tracking
    fault of a few frames, or a knock, returns. The onset time is then refined by
    fitting ``s = b + c (t - t0)²`` for ``t > t0`` (an object that breaks away under
    constant force accelerates uniformly) on a grid of ``t0``.

    Its uncertainty covers the hinge fit, the frame quantisation and every sample
    where the onset could be: from the last sample still at rest (within ``2 σ`` of
    the baseline) to the first sample of the sustained departure.

    Parameters
    ----------
    t_s, s : array_like
        Times (s) and positions (any unit); NaN samples are skipped.
    k_sigma : float
        Departure that counts as motion, in units of the noise σ.
    min_departure : float
        Smallest departure that counts as motion (units of ``s``).
    sustain : int
        Samples the departure must last.
    baseline_window : int
        Samples of the running baseline before each candidate.
    persist : bool
        Reject a departure after which the position returns to rest.

    Returns
    -------
    SlipOnset
    """
    t = np.asarray(t_s, float)
    s = np.asarray(s, float)
    good = np.isfinite(t) & np.isfinite(s)
    t, s = t[good], s[good]
    n = len(s)
    if n < 2 * sustain + 3:
        raise InputError(f"too few samples ({n}) to look for a slip onset")
    sigma = _robust_sigma(np.diff(s)) / math.sqrt(2)
    if not np.isfinite(sigma) or sigma == 0:
        sigma = max(1e-9, float(np.std(np.diff(s))) / math.sqrt(2))
    threshold = max(k_sigma * sigma, min_departure)
    # Running baseline: the median of the preceding samples (slow drift is tolerated).
    index = -1
    for i in range(3, n - sustain + 1):
        ref = float(np.median(s[max(0, i - baseline_window) : i]))
        if s[i] - ref > threshold and np.all(s[i : i + sustain] - ref > threshold) and s[i + sustain - 1] > s[i]:
            if persist and np.any(s[i + sustain :] - ref < 0.5 * threshold):
                continue
            index = i
            break
    if index < 0:
        return SlipOnset(False, math.nan, math.nan, -1, sigma, threshold)
    dt = float(np.median(np.diff(t)))
    lo = max(0, index - baseline_window)
    ref = float(np.median(s[lo:index]))
    # Fit window: the rest before the departure and the start of the motion, up to
    # where the object has moved by ~20 thresholds (the quadratic holds early on).
    hi = index
    while hi < n - 1 and s[hi] - ref < 20 * threshold and hi - index < 4 * baseline_window:
        hi += 1
    tw, sw = t[lo : hi + 1], s[lo : hi + 1]
    grid = np.arange(t[max(lo, index - baseline_window // 2)], t[index] + 1e-12, dt / 20.0)
    sse = np.empty(len(grid))
    for g, t0 in enumerate(grid):
        x = np.clip(tw - t0, 0, None) ** 2
        design = np.column_stack([np.ones_like(x), x])
        coef, *_ = np.linalg.lstsq(design, sw, rcond=None)
        r = sw - design @ coef
        sse[g] = float(r @ r)
    best = int(np.argmin(sse))
    t0 = float(grid[best])
    dof = max(len(sw) - 3, 1)
    scale = max(sigma**2, sse[best] / dof)
    inside = grid[sse <= sse[best] + scale]
    u_fit = 0.5 * float(inside.max() - inside.min()) if len(inside) > 1 else dt / 20.0
    uncertainty = math.hypot(u_fit, dt / math.sqrt(12.0))
    # Where the onset could be: after the last sample still on the fitted rest level.
    x_best = np.clip(tw - t0, 0, None) ** 2
    design = np.column_stack([np.ones_like(x_best), x_best])
    (rest_level, _), *_ = np.linalg.lstsq(design, sw, rcond=None)
    band = 2.0 * max(sigma, math.sqrt(sse[best] / dof))
    at_rest = np.flatnonzero(s[lo:index] - rest_level <= band)
    t_rest = float(t[lo + at_rest[-1]]) if at_rest.size else float(t[lo])
    uncertainty = max(uncertainty, t0 - t_rest, float(t[index]) - t0)
    return SlipOnset(True, t0, uncertainty, int(index), sigma, threshold)


# ---------------------------------------------------------------------------------
# Tracking glue


def _track(video_path, *, color, n_targets, fps, start_s, end_s, roi) -> pd.DataFrame:
    """Colour-target positions (wide table): frame, t_s, x{k}_px, y{k}_px per target."""
    from wormtrack.track import TrackConfig, track_targets

    config = TrackConfig(n_targets=n_targets, color=color, fps=fps, start_s=start_s, end_s=end_s, roi=roi)
    tracks = track_targets(video_path, config, progress=False)
    tracks = tracks.copy()
    tracks.loc[tracks["ok"] == 0, ["x_px", "y_px"]] = np.nan
    wide = tracks.pivot(index="frame", columns="target", values=["x_px", "y_px"])
    times = tracks.groupby("frame")["t_s"].first()
    out = pd.DataFrame({"frame": times.index.to_numpy(), "t_s": times.to_numpy()})
    for target in sorted(tracks["target"].unique()):
        out[f"x{target}_px"] = wide[("x_px", target)].to_numpy()
        out[f"y{target}_px"] = wide[("y_px", target)].to_numpy()
    out.attrs["n_targets"] = int(tracks["target"].nunique())
    out.attrs["video"] = tracks.attrs.get("video")
    return out


def _targets(wide: pd.DataFrame) -> list[int]:
    return sorted(int(c[1:-3]) for c in wide.columns if c.startswith("x") and c.endswith("_px"))


# ---------------------------------------------------------------------------------
# Tilt test


@dataclass(frozen=True)
class TiltResult:
    """Outcome of a tilt test (see :func:`analyze_tilt`).

    Attributes
    ----------
    video : str
    slipped : bool
        Whether the robot slipped within the video.
    theta_star_deg, theta_star_uncertainty_deg : float
        Critical angle and its standard error (NaN without slip).
    mu_s, mu_s_uncertainty : float
        ``tan θ*`` and its standard error (NaN without slip).
    max_angle_deg : float
        Largest board angle reached before the slip (the whole video without slip).
    mu_s_lower_bound : float
        ``tan(max_angle_deg)`` when the robot did not slip (μs is larger), else NaN.
    onset_t_s, onset_uncertainty_s : float
        Slip onset time.
    angle_rate_deg_s : float
        Rate at which the board turned at the onset (sets the time-resolution part of
        the uncertainty).
    angle_source : str
        ``"video"`` or the angle log's file name.
    angle_log_check_deg : float
        Median |video angle - log angle| when a log was given (NaN otherwise).
    units : str
        Unit of the displacement: ``"m"`` with a scale, else ``"px"``.
    series : DataFrame
        ``t_s, angle_deg, angle_video_deg, displacement`` (+ ``_m`` or ``_px``) per frame.
    status : {"slipped", "no slip", "failed"}
        ``"failed"``: what was found is not a slip (see ``failure_reason``); θ* and μs
        are NaN.
    failure_reason : str
        Why the test failed (empty otherwise).
    level_deg, level_source : float, str
        Image angle taken as level (the still board at the start, else 0) and where
        it came from.
    board_start_t_s : float
        When the board started to rise (NaN when it did not, or from the first frame).
    tracking_faults : tuple of dict
        Frames excluded as one-frame tracking faults: ``frame, t_s, what``.
    """

    video: str
    slipped: bool
    theta_star_deg: float
    theta_star_uncertainty_deg: float
    mu_s: float
    mu_s_uncertainty: float
    max_angle_deg: float
    mu_s_lower_bound: float
    onset_t_s: float
    onset_uncertainty_s: float
    angle_rate_deg_s: float
    angle_source: str
    angle_log_check_deg: float
    noise: float
    units: str
    series: pd.DataFrame = field(repr=False, compare=False)
    settings: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    status: Literal["slipped", "no slip", "failed"] = "slipped"
    failure_reason: str = ""
    level_deg: float = 0.0
    level_source: str = "image horizontal"
    board_start_t_s: float = math.nan
    tracking_faults: tuple[dict[str, Any], ...] = field(default=(), compare=False)

    @property
    def message(self) -> str:
        faults = f" ({_fault_note(self.tracking_faults)})" if self.tracking_faults else ""
        if self.status == "failed":
            return f"tilt test failed: {self.failure_reason}; no μs{faults}"
        if self.slipped:
            return (
                f"slipped at θ* = {self.theta_star_deg:.2f} ± {self.theta_star_uncertainty_deg:.2f}°: "
                f"μs = {self.mu_s:.4f} ± {self.mu_s_uncertainty:.4f}{faults}"
            )
        return f"no slip up to {self.max_angle_deg:.2f}°: μs > {self.mu_s_lower_bound:.3f}{faults}"

    def to_dict(self) -> dict[str, Any]:
        numbers = "theta_star_deg theta_star_uncertainty_deg mu_s mu_s_uncertainty max_angle_deg mu_s_lower_bound"
        return (
            {"video": self.video, "status": self.status, "slipped": bool(self.slipped),
             "failure_reason": self.failure_reason or None}
            | _numbers(self, numbers + " onset_t_s onset_uncertainty_s angle_rate_deg_s")
            | {"angle_source": self.angle_source, "angle_log_check_deg": _opt(self.angle_log_check_deg)}
            | {"level_deg": _opt(self.level_deg), "level_source": self.level_source,
               "board_start_t_s": _opt(self.board_start_t_s), "tracking_faults": list(self.tracking_faults)}
            | {"displacement_noise": _opt(self.noise), "displacement_units": self.units, "message": self.message}
        )

    def plot(self, ax=None):
        return plot_tilt(self, ax=ax)


def _pivot(lines: pd.DataFrame) -> np.ndarray | None:
    """Least-squares common point of the board edges of all frames (the hinge)."""
    ok = lines.dropna(subset=["angle_deg"])
    if len(ok) < 3 or float(ok["angle_deg"].max() - ok["angle_deg"].min()) < 1.0:
        return None
    a = np.radians(ok["angle_deg"].to_numpy())
    n = np.column_stack([np.sin(a), np.cos(a)])  # normal of direction (cos a, -sin a)
    p = ok[["point_x_px", "point_y_px"]].to_numpy()
    lhs = np.einsum("ki,kj->ij", n, n)
    rhs = np.einsum("ki,kj,kj->i", n, n, p)
    if np.linalg.cond(lhs) > 1e8:
        return None
    return np.linalg.solve(lhs, rhs)


def _local_linear(t: np.ndarray, y: np.ndarray, t0: float, half_window_s: float) -> tuple[float, float, float]:
    """Value at t0, its standard error, and slope of a local straight-line fit."""
    good = np.isfinite(y) & (np.abs(t - t0) <= half_window_s)
    if good.sum() < 3:
        order = np.argsort(np.abs(t - t0))
        good = np.zeros_like(good)
        good[order[: max(3, min(len(t), 5))]] = True
        good &= np.isfinite(y)
    tt, yy = t[good] - t0, y[good]
    if len(tt) < 2:
        return (float(yy[0]) if len(yy) else math.nan), math.nan, math.nan
    design = np.column_stack([np.ones_like(tt), tt])
    coef, *_ = np.linalg.lstsq(design, yy, rcond=None)
    r = yy - design @ coef
    dof = max(len(tt) - 2, 1)
    var = float(r @ r) / dof
    cov = var * np.linalg.pinv(design.T @ design)
    return float(coef[0]), math.sqrt(max(cov[0, 0], 0.0)), float(coef[1])


def analyze_tilt(
    video_path: str | os.PathLike,
    *,
    angle_log: str | os.PathLike | pd.DataFrame | None = None,
    angle_topic: str | None = None,
    angle_field: str | None = None,
    angle_log_offset_s: float = 0.0,
    color: str = "yellow",
    n_targets: int = 2,
    fps: float | None = None,
    px_per_m: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    roi: tuple[int, int, int, int] | None = None,
    k_sigma: float = 6.0,
    min_departure_px: float = 1.0,
    sustain_frames: int = 5,
    angle_window_s: float | None = None,
    log_tolerance_deg: float = 1.0,
) -> TiltResult:
    """Static friction from a tilt-test video: θ* at the slip onset and μs = tan θ*.

    1. The colour targets (the robot's casings) are tracked
       (:func:`wormtrack.track.track_targets`). A tracked position that leaves its
       neighbours for one or two frames and comes back (a flash, an object passing
       the casing) is a tracking fault: excluded, warned about and listed in
       ``tracking_faults``; likewise a one-frame jump of the board angle.
    2. The board's top edge is measured in every frame (:func:`measure_board_angles`,
       the robot's position telling which edge is the board's); or the angle comes
       from ``angle_log``, interpolated at the frame times and cross-checked against
       the video angle (a warning when they differ by more than
       ``log_tolerance_deg`` in median). The board starts level: its image angle
       while it is still at the start is the zero of the video angle (a rolled
       camera sees the level board turned by its roll), and the frame where it
       starts to turn away from it is ``board_start_t_s``.
    3. Each target's position is projected on the board's downhill direction,
       relative to the board's hinge (the common point of all the edges), so that the
       board's rotation does not count as motion; the targets' displacements are
       averaged.
    4. The slip onset (:func:`find_slip_onset`): a departure from rest downhill,
       sustained for ``sustain_frames`` and never returning to rest, gives the time
       t0; θ* is the board angle at t0 from a local straight-line fit of angle
       against time.
    5. An onset before the board starts to rise, or at a board angle below
       :data:`MIN_PLAUSIBLE_SLIP_DEG`, is not a slip (a knock, a fault): the result has
       ``status = "failed"`` with ``failure_reason``, and no θ* or μs.

    Uncertainty: ``u(θ*)² = u_fit(θ at t0)² + (dθ/dt · u(t0))² + u_edge²``: the
    standard error of the local angle fit, the angle the board turns within the
    onset's time uncertainty (which covers the hinge fit, a frame period / √12 and
    every frame the onset could be in), and one frame's edge-fit error (shared by
    neighbouring frames, so not averaged away; video angle only);
    ``u(μs) = u(θ*) / cos² θ*``. Not included: perspective (the image angle of the
    edge, less the level's, is taken as the board angle).

    Parameters
    ----------
    video_path : path-like
    angle_log : path-like or DataFrame, optional
        CSV ``t_s,angle_deg``, MCAP (with ``angle_topic``, ``angle_field``) or a frame
        with those columns. Times on the video's clock plus ``angle_log_offset_s``.
    color, n_targets, roi :
        What to track (see :class:`wormtrack.track.TrackConfig`): the robot's two
        yellow casings by default.
    fps : float, optional
        Frame-rate override (slow motion).
    px_per_m : float, optional
        Scale, for a displacement in metres (the result does not depend on it).
    start_s, end_s : float, optional
        Time span analysed.
    k_sigma, min_departure_px, sustain_frames :
        Slip detection (see :func:`find_slip_onset`).
    angle_window_s : float, optional
        Half-width of the local fit of the angle around the onset (default: 15 frames).

    Returns
    -------
    TiltResult
        ``status``: ``"slipped"`` (θ*, μs), ``"no slip"`` (``slipped=False`` and
        ``mu_s_lower_bound``) or ``"failed"`` (``failure_reason``, no μs).

    Raises
    ------
    InputError, VideoError
        Bad arguments, unreadable video or log, no target or no board edge found.

    References
    ----------
    Ge et al. (2019), eqs. (10)-(12): ``μs = tan θ*``.

    Examples
    --------
    >>> result = analyze_tilt("tilt.mp4")  # doctest: +SKIP
    >>> result.message
    'slipped at θ* = 29.87 ± 0.05°: μs = 0.574 ± 0.001'
    """
    settings = _settings(locals(), "video_path")
    check_all(
        [
            None if Path(video_path).exists() else f"video not found: {video_path}",
            None if angle_log is None or isinstance(angle_log, pd.DataFrame) or Path(angle_log).exists() else f"angle log not found: {angle_log}",
        ]
        + _problems("integer >= 1", {"n_targets": n_targets, "sustain_frames": sustain_frames})
        + _problems("positive", {"fps": fps, "px_per_m": px_per_m, "angle_window_s": angle_window_s}, optional=True)
        + _problems("positive", {"k_sigma": k_sigma})
        + _problems(">= 0", {"min_departure_px": min_departure_px})
        + _problems("number", {"angle_log_offset_s": angle_log_offset_s}),
        context="tilt test",
    )
    log = None
    if angle_log is not None:
        if isinstance(angle_log, pd.DataFrame):
            missing = [c for c in ("t_s", "angle_deg") if c not in angle_log.columns]
            if missing:
                raise InputError(f"angle log lacks column(s) {', '.join(missing)}")
            log = angle_log[["t_s", "angle_deg"]].astype(float).sort_values("t_s")
            source = "angle log"
        else:
            log = load_angle_log(angle_log, topic=angle_topic, field=angle_field)
            source = Path(angle_log).name
    else:
        source = "video"
    name = Path(video_path).name
    wide = _track(video_path, color=color, n_targets=n_targets, fps=fps, start_s=start_s, end_s=end_s, roi=roi)
    targets = _targets(wide)
    xs = wide[[f"x{k}_px" for k in targets]].to_numpy()
    ys = wide[[f"y{k}_px" for k in targets]].to_numpy()
    frame_numbers = wide["frame"].to_numpy()
    t = wide["t_s"].to_numpy(float)
    faults: list[dict[str, Any]] = []
    for k, target in enumerate(targets):
        spikes = _one_frame_spikes(xs[:, k], floor=2.0) | _one_frame_spikes(ys[:, k], floor=2.0)
        for i in np.flatnonzero(spikes):
            faults.append({"frame": int(frame_numbers[i]), "t_s": float(t[i]), "what": f"target {target} position"})
        xs[spikes, k] = np.nan
        ys[spikes, k] = np.nan
    # The robot's lowest point rests on the board: the hint for which edge is the board.
    hints = {}
    for frame_index, x_row, y_row in zip(frame_numbers, xs, ys):
        if np.isfinite(x_row).any():
            hints[int(frame_index)] = (float(np.nanmean(x_row)), float(np.nanmean(y_row)))
    lines = measure_board_angles(video_path, start_s=start_s, end_s=end_s, fps=fps, near_px=hints)
    lines = lines.set_index("frame").reindex(frame_numbers)
    signed = lines["angle_deg"].to_numpy(float)
    angle_spikes = _one_frame_spikes(signed, floor=0.3)
    for i in np.flatnonzero(angle_spikes):
        faults.append({"frame": int(frame_numbers[i]), "t_s": float(t[i]), "what": "board angle"})
    signed = np.where(angle_spikes, np.nan, signed)
    lines.loc[lines.index[angle_spikes], ["angle_deg", "point_x_px", "point_y_px"]] = np.nan
    faults.sort(key=lambda f: (f["frame"], f["what"]))
    if faults:
        warnings.warn(f"{name}: {_fault_note(faults)}", stacklevel=2)
    level = _level_reference(t, signed, sustain_frames)
    video_angle = np.abs(signed - level["level_deg"])
    check = math.nan
    if log is not None:
        log_angle = np.interp(t + angle_log_offset_s, log["t_s"].to_numpy(), np.abs(log["angle_deg"].to_numpy()), left=np.nan, right=np.nan)
        covered = float(np.isfinite(log_angle).mean()) if len(t) else 0.0
        if covered < 0.9:
            # Outside the log there is no angle: a slip there could not be seen, and
            # "no slip up to X deg" would describe the log, not the test.
            raise InputError(
                f"{Path(video_path).name}: the angle log ({source}) covers t = {log['t_s'].iloc[0] - angle_log_offset_s:.2f}-"
                f"{log['t_s'].iloc[-1] - angle_log_offset_s:.2f} s, {covered:.0%} of the video's {t[0]:.2f}-{t[-1]:.2f} s; "
                "give the whole log, its clock offset, or --start/--end"
            )
        both = np.isfinite(log_angle) & np.isfinite(video_angle)
        if both.sum() >= 3:
            check = float(np.median(np.abs(log_angle[both] - video_angle[both])))
            if check > log_tolerance_deg:
                warnings.warn(
                    f"{name}: the angle log differs from the board angle measured in the video by "
                    f"{check:.2f}° (median); check its clock offset and units",
                    stacklevel=2,
                )
        angle = log_angle
    else:
        angle = video_angle

    # Displacement along the board, downhill positive, in the board's own frame.
    pivot = _pivot(lines.reset_index())
    a = np.radians(np.where(np.isfinite(signed), signed, np.nan))
    direction = np.stack([np.cos(a), -np.sin(a)], axis=1)
    # One downhill sense for the whole clip (the board starts level, where the sense
    # of a single frame is arbitrary): the side that goes down at the steepest angle.
    tilt_signed = signed - level["level_deg"]
    steepest = tilt_signed[int(np.nanargmax(np.abs(tilt_signed)))] if np.isfinite(tilt_signed).any() else 0.0
    downhill = -direction if steepest > 0 else direction
    if pivot is None:
        first = np.nonzero(np.isfinite(signed))[0]
        if len(first) == 0:
            raise InputError("no board edge found in any frame")
        row = lines.iloc[first[0]]
        pivot = np.array([row["point_x_px"], row["point_y_px"]])
    disp = []
    for k in range(xs.shape[1]):
        rel = np.stack([xs[:, k] - pivot[0], ys[:, k] - pivot[1]], axis=1)
        s_k = np.einsum("ij,ij->i", rel, downhill)
        first = np.nonzero(np.isfinite(s_k))[0]
        if len(first) < max(10, 0.2 * len(s_k)):
            continue  # a target barely seen (e.g. n_targets larger than the robot's casings)
        disp.append(s_k - np.nanmedian(s_k[first[: max(5, min(len(first), 15))]]))
    if not disp:
        raise InputError(f"{name}: the {color} target is seen in too few frames")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanmean(np.vstack(disp), axis=0)
    usable = np.isfinite(s) & np.isfinite(angle)
    if usable.sum() < 2 * sustain_frames + 3:
        raise InputError(f"{name}: too few frames with both the target and the board angle")
    onset = find_slip_onset(t[usable], s[usable], k_sigma=k_sigma, min_departure=min_departure_px, sustain=sustain_frames)
    dt = float(np.median(np.diff(t)))
    window = angle_window_s if angle_window_s is not None else 15 * dt
    failure = None
    if onset.slipped:
        fit_mask = np.isfinite(angle) & (t <= onset.t_s + window)
        theta, u_fit, rate = _local_linear(t[fit_mask], angle[fit_mask], onset.t_s, window)
        if not np.isfinite(u_fit):
            u_fit = 0.0
        u_theta = math.hypot(u_fit, (rate if np.isfinite(rate) else 0.0) * onset.uncertainty_s)
        if log is None:
            # Averaging neighbouring frames beats down the random part of the edge fit,
            # not what the frames share (same pixels, same edge): keep one frame's error.
            near = np.abs(t - onset.t_s) <= window
            per_frame = lines["angle_uncertainty_deg"].to_numpy(float)[near]
            if np.isfinite(per_frame).any():
                u_theta = math.hypot(u_theta, float(np.nanmedian(per_frame)))
        board_start = level["board_start_t_s"]
        if math.isfinite(board_start) and onset.t_s < board_start:
            failure = (f"the robot moved along the board at t = {onset.t_s:.2f} s, before the board started to rise "
                       f"(t = {board_start:.2f} s): a knock or a tracking fault, not a slip")
        elif theta < MIN_PLAUSIBLE_SLIP_DEG:
            failure = (f"the motion found at t = {onset.t_s:.2f} s is at a board angle of {theta:.2f}° "
                       f"(below {MIN_PLAUSIBLE_SLIP_DEG:.0f}°): not a plausible slip")
    if onset.slipped and failure is None:
        mu = math.tan(math.radians(theta))
        u_mu = math.radians(u_theta) / math.cos(math.radians(theta)) ** 2
        max_angle = float(np.nanmax(angle[t <= onset.t_s])) if np.any(np.isfinite(angle[t <= onset.t_s])) else theta
        lower = math.nan
        status = "slipped"
    else:
        theta = u_theta = mu = u_mu = math.nan
        if failure is None:
            rate = math.nan
        # The largest angle reached, smoothed over a few frames so one noisy frame does
        # not set the bound.
        smooth = pd.Series(angle).rolling(5, center=True, min_periods=1).median().to_numpy()
        max_angle = float(np.nanmax(smooth))
        lower = math.tan(math.radians(max_angle)) if failure is None else math.nan
        status = "no slip" if failure is None else "failed"
    units = "m" if px_per_m else "px"
    scale = float(px_per_m) if px_per_m else 1.0
    series = pd.DataFrame(
        {
            "frame": frame_numbers,
            "t_s": t,
            "angle_deg": angle,
            "angle_video_deg": video_angle,
            f"displacement_{units}": s / scale,
        }
    )
    settings |= {"pivot_px": pivot.tolist()}
    return TiltResult(
        video=str(video_path),
        slipped=status == "slipped",
        theta_star_deg=theta,
        theta_star_uncertainty_deg=u_theta,
        mu_s=mu,
        mu_s_uncertainty=u_mu,
        max_angle_deg=max_angle,
        mu_s_lower_bound=lower,
        onset_t_s=onset.t_s if status != "no slip" else math.nan,
        onset_uncertainty_s=onset.uncertainty_s if status != "no slip" else math.nan,
        angle_rate_deg_s=rate,
        angle_source=source,
        angle_log_check_deg=check,
        noise=onset.noise / scale,
        units=units,
        series=series,
        settings=settings,
        status=status,
        failure_reason=failure or "",
        level_deg=level["level_deg"],
        level_source=level["level_source"],
        board_start_t_s=level["board_start_t_s"],
        tracking_faults=tuple(faults),
    )


MIN_PLAUSIBLE_SLIP_DEG = 2.0
"""Below this board angle a "slip" is a fault (a knock, a tracking error), not friction:
μs < 0.035 is far below any material pair a crawling robot's casings meet."""


def _one_frame_spikes(values: np.ndarray, *, floor: float, k_sigma: float = 10.0) -> np.ndarray:
    """Samples (at most two in a row) that jump away from both neighbours and back.

    A tracked position cannot leave its neighbours for one frame and return: the
    running median of five samples passes through any steady or accelerating motion
    (a monotone run is its own median) and steps, but not through such a spike. A
    departure from it beyond ``max(k_sigma σ, floor)``, σ the frame-to-frame noise,
    is a tracking fault.
    """
    v = np.asarray(values, float)
    finite = np.isfinite(v)
    spikes = np.zeros(v.shape, bool)
    if finite.sum() < 7:
        return spikes
    idx = np.flatnonzero(finite)
    w = v[idx]
    # The first and last two samples have no neighbours on one side: never judged.
    median = pd.Series(w).rolling(5, center=True, min_periods=5).median().to_numpy()
    sigma = _robust_sigma(np.diff(w)) / math.sqrt(2)
    limit = max(k_sigma * sigma if np.isfinite(sigma) else 0.0, floor)
    with np.errstate(invalid="ignore"):
        spikes[idx] = np.abs(w - median) > limit
    return spikes


def _fault_note(faults: Sequence[Mapping[str, Any]]) -> str:
    frames = sorted({f["frame"] for f in faults})
    shown = ", ".join(str(f) for f in frames[:8]) + (" ..." if len(frames) > 8 else "")
    return (f"{len(frames)} frame(s) with a one-frame jump of a tracked position or of the board angle "
            f"(frames {shown}): tracking faults, excluded")


def _level_reference(t: np.ndarray, signed_deg: np.ndarray, sustain: int) -> dict[str, Any]:
    """The image angle of the level board, and when the board starts to rise.

    A tilt test starts from a level board: its image angle while it is still at the
    start is the level (a rolled camera sees it turned by the roll). The board starts
    to rise at the first frame from which the angle stays more than ``max(0.3°, 6 σ)``
    from that level for ``sustain`` frames (σ: the frame-to-frame noise of the angle).
    A board already moving in the first frames gives no level: the image horizontal
    is used, ``level_source`` says so.
    """
    finite = np.flatnonzero(np.isfinite(signed_deg))
    record = {"level_deg": 0.0, "level_source": "image horizontal (no still board at the start)",
              "board_start_t_s": math.nan}
    if finite.size < 2 * sustain + 10:
        return record
    a, tt = signed_deg[finite], t[finite]
    sigma = _robust_sigma(np.diff(a)) / math.sqrt(2)
    limit = max(0.3, 6.0 * sigma if np.isfinite(sigma) else 0.0)
    first = float(np.median(a[:10]))
    start = None
    for i in range(len(a) - sustain + 1):
        if np.all(np.abs(a[i : i + sustain] - first) > limit):
            start = i
            break
    if start is None:
        record["level_deg"] = float(np.median(a))
        record["level_source"] = "the board's angle (it never moved)"
        return record
    if start >= 10:
        record["level_deg"] = float(np.median(a[:start]))
        record["level_source"] = f"the board's angle while still at the start ({tt[start - 1] - tt[0]:.2f} s)"
    record["board_start_t_s"] = float(tt[start])
    return record


@dataclass(frozen=True)
class TrialSummary:
    """Mean ± standard deviation of several tilt trials (see :func:`summarize_trials`)."""

    n_trials: int
    n_slipped: int
    theta_star_mean_deg: float
    theta_star_std_deg: float
    mu_s_mean: float
    mu_s_std: float
    mu_s_lower_bound: float
    trials: pd.DataFrame = field(repr=False, compare=False)

    @property
    def message(self) -> str:
        parts = []
        if self.n_slipped:
            parts.append(
                f"{self.n_slipped} of {self.n_trials} trials slipped: θ* = {self.theta_star_mean_deg:.2f} ± "
                f"{self.theta_star_std_deg:.2f}°, μs = {self.mu_s_mean:.3f} ± {self.mu_s_std:.3f} (mean ± std)"
            )
        if self.n_slipped < self.n_trials:
            parts.append(f"{self.n_trials - self.n_slipped} did not slip (μs > {self.mu_s_lower_bound:.3f})")
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return (
            {"n_trials": self.n_trials, "n_slipped": self.n_slipped}
            | _numbers(self, "theta_star_mean_deg theta_star_std_deg mu_s_mean mu_s_std mu_s_lower_bound")
            | {"message": self.message, "trials": self.trials.to_dict(orient="records")}
        )


def summarize_trials(results: Sequence[TiltResult]) -> TrialSummary:
    """Mean ± sample standard deviation of θ* and μs over tilt trials.

    Trials without slip do not enter the mean; the largest of their lower bounds is
    reported as ``mu_s_lower_bound`` (every trial says μs exceeds its own bound).
    Failed trials (``status == "failed"``) enter neither. One trial gives a standard
    deviation of NaN.
    """
    if not results:
        raise InputError("summarize_trials needs at least one tilt result")
    rows = [
        {
            "video": r.video,
            "status": r.status,
            "slipped": bool(r.slipped),
            "theta_star_deg": r.theta_star_deg,
            "theta_star_uncertainty_deg": r.theta_star_uncertainty_deg,
            "mu_s": r.mu_s,
            "mu_s_uncertainty": r.mu_s_uncertainty,
            "max_angle_deg": r.max_angle_deg,
        }
        for r in results
    ]
    table = pd.DataFrame(rows)
    slipped = table[table["slipped"]]
    n = len(slipped)
    std = (lambda col: float(slipped[col].std(ddof=1)) if n > 1 else math.nan)
    not_slipped = [r.mu_s_lower_bound for r in results if not r.slipped and r.status != "failed"]
    return TrialSummary(
        n_trials=len(results),
        n_slipped=n,
        theta_star_mean_deg=float(slipped["theta_star_deg"].mean()) if n else math.nan,
        theta_star_std_deg=std("theta_star_deg"),
        mu_s_mean=float(slipped["mu_s"].mean()) if n else math.nan,
        mu_s_std=std("mu_s"),
        mu_s_lower_bound=max(not_slipped) if not_slipped else math.nan,
        trials=table,
    )


# ---------------------------------------------------------------------------------
# Slide test


@dataclass(frozen=True)
class AccelFit:
    """A constant-acceleration fit ``s = s0 + v0 (t - t0) + a (t - t0)² / 2``.

    Attributes
    ----------
    accel, accel_uncertainty : float
        Acceleration and its standard error (units of ``s`` per s²).
    v0, s0 : float
        Speed and position at ``t0`` (the start of the fitted span).
    t_start_s, t_end_s : float
        Fitted span.
    n_points : int
    rms : float
        RMS residual of the fit.
    noise : float
        Position noise estimated from the second differences over the motion.
    accel_stat_uncertainty : float
        Standard error of ``accel`` from the residuals alone.
    accel_span_sensitivity : float
        Half the difference between the accelerations fitted to the first and the last
        two thirds of the span: a motion that is not quite uniformly accelerated (or
        correlated tracking errors) shows here; it is added in quadrature to
        ``accel_uncertainty``.
    mask : ndarray of bool
        Which input samples were fitted.
    """

    accel: float
    accel_uncertainty: float
    v0: float
    s0: float
    t_start_s: float
    t_end_s: float
    n_points: int
    rms: float
    noise: float
    accel_stat_uncertainty: float
    accel_span_sensitivity: float
    mask: np.ndarray = field(repr=False, compare=False)

    def predict(self, t_s) -> np.ndarray:
        dt = np.asarray(t_s, float) - self.t_start_s
        return self.s0 + self.v0 * dt + 0.5 * self.accel * dt**2


def _quadratic_rss(t: np.ndarray, s: np.ndarray, i: int, ends: np.ndarray, prefix) -> np.ndarray:
    """Residual sum of squares of quadratic fits to samples i..j for every j in ends."""
    pt, ps, pss = prefix
    sums_t = pt[:, ends + 1] - pt[:, i][:, None]  # Σ t^k, k = 0..4
    sums_s = ps[:, ends + 1] - ps[:, i][:, None]  # Σ s t^k, k = 0..2
    sss = pss[ends + 1] - pss[i]
    normal = np.empty((len(ends), 3, 3))
    for r in range(3):
        for c in range(3):
            normal[:, r, c] = sums_t[r + c]
    rhs = sums_s.T[:, :, None]
    try:
        beta = np.linalg.solve(normal, rhs)
    except np.linalg.LinAlgError:
        beta = np.linalg.lstsq(normal, rhs, rcond=None)[0]
    return np.maximum(sss - np.einsum("ni,ni->n", beta[:, :, 0], sums_s.T), 0.0)


def fit_constant_acceleration(
    t_s: np.ndarray,
    s: np.ndarray,
    *,
    min_points: int = 12,
    k_sigma: float = 6.0,
    noise_floor: float = 0.05,
    span: tuple[float, float] | None = None,
) -> AccelFit:
    """Fit constant acceleration to the longest stretch of a slide that a parabola fits.

    A released block is first held (rest), then slides at constant acceleration, then
    stops at the bottom or leaves the view; the hand may touch it at release. So the
    fit is not made over the whole clip: among the samples between the start of the
    motion (first sustained departure from rest, :func:`find_slip_onset`) and the
    farthest point reached, the longest contiguous span is chosen whose quadratic fit
    is within the noise, i.e. whose reduced χ² stays below ``1 + 3 √(2/dof)``. The
    noise σ is the larger of the frame-to-frame estimate (second differences,
    robust) and the median residual of quadratic fits over windows of
    ``2 min_points`` samples: video noise is correlated over a few frames, and with
    the frame-to-frame σ alone every long span sits at the threshold, so that a
    1-grey-level change of the frames moved the chosen span (and ``a``, by up to 20 %
    on the PhysTrack clips). With the windowed σ the span ends where the motion
    stops being uniformly accelerated (release, stop).
    Searching every span is quadratic in their number, each fit in O(1) from prefix
    sums.

    Parameters
    ----------
    t_s, s : array
        Times (s) and positions along the direction of motion (any unit).
    min_points : int
        Shortest span accepted.
    k_sigma : float
        Departure from rest that marks the motion (in noise σ).
    noise_floor : float
        Smallest noise σ assumed (units of ``s``): video noise is not white, and a σ
        far below the compression's systematic errors would reject every long span.
    span : (t0, t1), optional
        Fit exactly this time span instead of searching.

    Returns
    -------
    AccelFit

    Raises
    ------
    InputError
        Fewer than ``min_points`` usable samples, or no motion.
    """
    t = np.asarray(t_s, float)
    s = np.asarray(s, float)
    if t.shape != s.shape:
        raise InputError(f"t_s and s must have the same shape, got {t.shape} and {s.shape}")
    good = np.isfinite(t) & np.isfinite(s)
    idx = np.nonzero(good)[0]
    tg, sg = t[good], s[good]
    check_all(
        [
            None if isinstance(min_points, (int, np.integer)) and min_points >= 4 else f"min_points must be an integer >= 4, not {min_points!r}",
            None if len(tg) >= max(min_points, 4) else f"need at least {min_points} samples with a position, got {len(tg)}",
            None if span is None or (len(span) == 2 and span[1] > span[0]) else f"span must be (t0, t1) with t1 > t0, not {span!r}",
        ],
        context="constant-acceleration fit",
    )
    d2 = np.diff(sg, 2)
    if span is not None:
        lo = int(np.searchsorted(tg, span[0]))
        hi = int(np.searchsorted(tg, span[1], side="right")) - 1
        if hi - lo + 1 < 4:
            raise InputError(f"the span {span} holds {hi - lo + 1} samples: need at least 4")
        noise = max(_robust_sigma(d2[lo : max(hi - 1, lo + 1)]) / math.sqrt(6.0), noise_floor)
        best = (lo, hi)
    else:
        onset = find_slip_onset(tg, sg, k_sigma=k_sigma, sustain=3, baseline_window=10)
        if not onset.slipped:
            raise InputError("no motion found: the object never leaves its starting position")
        start = max(0, onset.index - 10)
        end = int(np.argmax(sg))
        if end - start + 1 < min_points:
            raise InputError(f"the motion spans only {end - start + 1} samples: need at least {min_points}")
        noise = max(
            _robust_sigma(d2[start : max(end - 1, start + 1)]) / math.sqrt(6.0),
            # From the onset on: a window across the start of the motion is no parabola.
            _window_noise(tg[onset.index : end + 1], sg[onset.index : end + 1], 2 * min_points),
            noise_floor,
        )
        # Centre and scale time for a well-conditioned normal matrix.
        tc = (tg - tg[start:end + 1].mean()) / max(np.ptp(tg[start:end + 1]) / 2, 1e-12)
        seg_t, seg_s = tc[start : end + 1], sg[start : end + 1]
        powers = np.vstack([seg_t**k for k in range(5)])
        pt = np.hstack([np.zeros((5, 1)), np.cumsum(powers, axis=1)])
        ps = np.hstack([np.zeros((3, 1)), np.cumsum(powers[:3] * seg_s, axis=1)])
        pss = np.concatenate([[0.0], np.cumsum(seg_s**2)])
        m = len(seg_s)
        best, best_len, best_rss = None, 0, math.inf
        for i in range(0, m - min_points + 1):
            ends = np.arange(i + min_points - 1, m)
            if len(ends) == 0 or ends[-1] - i + 1 < best_len:
                continue
            rss = _quadratic_rss(seg_t, seg_s, i, ends, (pt, ps, pss))
            dof = ends - i + 1 - 3
            ok = rss / dof <= noise**2 * (1 + 3 * np.sqrt(2.0 / dof))
            if not ok.any():
                continue
            j = int(ends[np.nonzero(ok)[0][-1]])
            length = j - i + 1
            if length > best_len or (length == best_len and rss[j - ends[0]] < best_rss):
                best, best_len, best_rss = (start + i, start + j), length, float(rss[j - ends[0]])
        if best is None:
            raise InputError(
                f"no span of {min_points} samples or more fits a constant acceleration within the noise "
                f"({noise:.3g}): the motion is not uniformly accelerated (or tracking failed)"
            )
    lo, hi = best
    coef, cov, rms = _quadratic_fit(tg[lo : hi + 1] - tg[lo], sg[lo : hi + 1], noise)
    u_stat = math.sqrt(cov[2, 2])
    third = (hi - lo + 1) // 3
    sensitivity = 0.0
    if third >= 2 and hi - lo + 1 - third >= 6:
        a_first = _quadratic_fit(tg[lo : hi + 1 - third], sg[lo : hi + 1 - third], noise)[0][2]
        a_last = _quadratic_fit(tg[lo + third : hi + 1], sg[lo + third : hi + 1], noise)[0][2]
        sensitivity = 0.5 * abs(a_first - a_last)
    mask = np.zeros(len(t), bool)
    mask[idx[lo : hi + 1]] = True
    return AccelFit(
        accel=float(coef[2]),
        accel_uncertainty=math.hypot(u_stat, sensitivity),
        v0=float(coef[1]),
        s0=float(coef[0]),
        t_start_s=float(tg[lo]),
        t_end_s=float(tg[hi]),
        n_points=int(hi - lo + 1),
        rms=rms,
        noise=float(noise),
        accel_stat_uncertainty=u_stat,
        accel_span_sensitivity=float(sensitivity),
        mask=mask,
    )


def _window_noise(t: np.ndarray, s: np.ndarray, window: int) -> float:
    """Median residual σ of quadratic fits over windows of ``window`` samples (half overlapping).

    Video position noise is correlated over a few frames (compression blocks, the
    object's texture moving over the pixel grid), so the frame-to-frame estimate from
    second differences is too small for fits over many frames.
    """
    sigmas = []
    for i in range(0, len(s) - window + 1, max(1, window // 2)):
        tt, ss = t[i : i + window] - t[i], s[i : i + window]
        design = np.column_stack([np.ones_like(tt), tt, tt**2])
        resid = ss - design @ np.linalg.lstsq(design, ss, rcond=None)[0]
        sigmas.append(math.sqrt(float(resid @ resid) / (window - 3)))
    return float(np.median(sigmas)) if sigmas else 0.0


def _quadratic_fit(tt: np.ndarray, ss: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(s0, v0, a), their covariance (residual variance, at least noise²) and the RMS."""
    tt = tt - tt[0]
    design = np.column_stack([np.ones_like(tt), tt, 0.5 * tt**2])
    coef, *_ = np.linalg.lstsq(design, ss, rcond=None)
    resid = ss - design @ coef
    dof = max(len(ss) - 3, 1)
    var = max(float(resid @ resid) / dof, noise**2)
    cov = var * np.linalg.inv(design.T @ design)
    return coef, cov, float(np.sqrt(np.mean(resid**2)))


def mu_k_from_slide(
    theta_deg: float,
    accel_m_s2: float,
    *,
    theta_uncertainty_deg: float = 0.0,
    accel_uncertainty_m_s2: float = 0.0,
    g_m_s2: float = G_M_S2,
) -> tuple[float, float]:
    """``μk = tan θ - a / (g cos θ)`` and its propagated standard error.

    ``u(μk)² = (u_a / (g cos θ))² + ((1/cos² θ - a sin θ / (g cos² θ)) u_θ)²``.
    """
    check_all(
        [
            None if _finite(theta_deg) and 0 <= abs(theta_deg) < 90 else f"theta_deg must lie in (-90, 90), not {theta_deg!r}",
        ]
        + _problems("number", {"accel_m_s2": accel_m_s2})
        + _problems(">= 0", {"theta_uncertainty_deg": theta_uncertainty_deg, "accel_uncertainty_m_s2": accel_uncertainty_m_s2})
        + _problems("positive", {"g_m_s2": g_m_s2}),
        context="mu_k_from_slide",
    )
    th = math.radians(abs(theta_deg))
    c = math.cos(th)
    mu = math.tan(th) - accel_m_s2 / (g_m_s2 * c)
    d_theta = 1 / c**2 - accel_m_s2 * math.sin(th) / (g_m_s2 * c**2)
    u = math.hypot(accel_uncertainty_m_s2 / (g_m_s2 * c), d_theta * math.radians(theta_uncertainty_deg))
    return mu, u


@dataclass(frozen=True)
class SlideResult:
    """Outcome of a slide test (see :func:`analyze_slide`).

    Attributes
    ----------
    video : str
    theta_deg, theta_uncertainty_deg : float
        Board tilt from its edge (median over sampled frames) and its uncertainty.
    theta_motion_deg : float
        Tilt of the object's path in the image (a cross-check of ``theta_deg``).
    accel_px_s2, accel_px_s2_uncertainty : float
        Acceleration along the board in px/s².
    accel_m_s2, accel_m_s2_uncertainty : float
        The same in m/s² (NaN without ``px_per_m``).
    mu_k, mu_k_uncertainty : float
        ``tan θ - a / (g cos θ)`` (NaN without a scale: use :func:`fit_multi_tilt`).
    fit : AccelFit
        Fit in pixels (span, residual RMS, noise).
    px_per_m : float
        Scale used (NaN if none).
    trajectory : DataFrame
        ``frame, t_s, x_px, y_px, s_px, s_fit_px, residual_px, in_fit``.
    """

    video: str
    theta_deg: float
    theta_uncertainty_deg: float
    theta_motion_deg: float
    accel_px_s2: float
    accel_px_s2_uncertainty: float
    accel_m_s2: float
    accel_m_s2_uncertainty: float
    mu_k: float
    mu_k_uncertainty: float
    px_per_m: float
    fit: AccelFit = field(repr=False, compare=False)
    trajectory: pd.DataFrame = field(repr=False, compare=False)
    settings: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def message(self) -> str:
        text = f"θ = {self.theta_deg:.2f} ± {self.theta_uncertainty_deg:.2f}°, "
        if np.isfinite(self.accel_m_s2):
            text += f"a = {self.accel_m_s2:.4f} ± {self.accel_m_s2_uncertainty:.4f} m/s², μk = {self.mu_k:.3f} ± {self.mu_k_uncertainty:.3f}"
        else:
            text += f"a = {self.accel_px_s2:.1f} ± {self.accel_px_s2_uncertainty:.1f} px/s² (no scale: μk needs px/m or several tilts)"
        return text

    def to_dict(self) -> dict[str, Any]:
        scaled = bool(np.isfinite(self.px_per_m))
        fit = self.fit
        return (
            {"video": self.video}
            | _numbers(self, "theta_deg theta_uncertainty_deg theta_motion_deg accel_m_s2 accel_m_s2_uncertainty")
            | _numbers(self, "accel_px_s2 accel_px_s2_uncertainty")
            | {"accel_units": "m/s^2" if scaled else "px/s^2"}
            | _numbers(self, "mu_k mu_k_uncertainty px_per_m")
            | {"fit_start_s": fit.t_start_s, "fit_end_s": fit.t_end_s, "fit_points": fit.n_points, "fit_rms_px": fit.rms}
            | {"position_noise_px": fit.noise}
            | {"accel_px_s2_stat_uncertainty": _opt(fit.accel_stat_uncertainty)}
            | {"accel_px_s2_span_sensitivity": _opt(fit.accel_span_sensitivity)}
            | {"speed_at_fit_start_px_s": fit.v0, "message": self.message}
        )

    def plot(self, ax=None):
        return plot_slide(self, ax=ax)


def _motion_angle(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Image angle of a path (principal direction of its points) and that unit vector."""
    pts = np.column_stack([x, y])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    d = vt[0] if vt[0][0] >= 0 else -vt[0]
    return _angle_of(d), d


def _link_runs(frames: np.ndarray, xs: np.ndarray, ys: np.ndarray, *, max_jump_px: float, max_gap_frames: int) -> list[np.ndarray]:
    """Re-link the tracker's detections (all targets pooled) into runs of consistent motion.

    ``xs``, ``ys`` are ``(n_frames, n_targets)``. Frame by frame, each detection joins
    the open run whose constant-velocity prediction it is nearest to, within
    ``max_jump_px`` (greedy, nearest pairs first, one detection per run); any other
    detection starts a run. A run closes after ``max_gap_frames`` frames without a
    detection. Returns each run as an array of ``(row, target)`` pairs.

    Why: once the block has left the view (or while it is hidden), a tracker target
    latches onto any other blob of the colour; those detections jump, so here they
    form short runs of their own instead of bending the block's path. Pooling the
    targets also follows the block across a swap of target numbers.
    """
    runs: list[list[tuple[int, int]]] = []
    open_runs: list[int] = []
    for row in range(len(frames)):
        seen = np.nonzero(np.isfinite(xs[row]) & np.isfinite(ys[row]))[0]
        if not len(seen):
            continue
        frame = frames[row]
        open_runs = [r for r in open_runs if frame - frames[runs[r][-1][0]] <= max_gap_frames + 1]
        pairs = []
        for r in open_runs:
            run = runs[r]
            (j, tj), (k, tk) = run[-1], run[max(0, len(run) - 4)]
            vx = vy = 0.0
            if j != k:
                step = frames[j] - frames[k]
                vx, vy = (xs[j, tj] - xs[k, tk]) / step, (ys[j, tj] - ys[k, tk]) / step
            gap = frame - frames[j]
            px, py = xs[j, tj] + vx * gap, ys[j, tj] + vy * gap
            for target in seen:
                dist = math.hypot(xs[row, target] - px, ys[row, target] - py)
                if dist <= max_jump_px:
                    pairs.append((dist, r, int(target)))
        used_runs, used_targets = set(), set()
        for _, r, target in sorted(pairs):
            if r not in used_runs and target not in used_targets:
                runs[r].append((row, target))
                used_runs.add(r)
                used_targets.add(target)
        for target in seen:
            if int(target) not in used_targets:
                runs.append([(row, int(target))])
                open_runs.append(len(runs) - 1)
    return [np.array(run) for run in runs]


def _sliding_path(wide: pd.DataFrame, *, max_jump_px: float, max_gap_frames: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Positions of the sliding object (NaN outside its run) and its travel, pixels.

    The sliding object is the run of consistent motion (:func:`_link_runs`) that
    travels farthest; a static object of the colour travels a few pixels, and stray
    blobs give short, jumping runs.
    """
    targets = _targets(wide)
    xs = wide[[f"x{k}_px" for k in targets]].to_numpy(float)
    ys = wide[[f"y{k}_px" for k in targets]].to_numpy(float)
    x = np.full(len(wide), np.nan)
    y = np.full(len(wide), np.nan)
    runs = _link_runs(wide["frame"].to_numpy(), xs, ys, max_jump_px=max_jump_px, max_gap_frames=max_gap_frames)
    if not runs:
        return x, y, 0.0

    def travel(run: np.ndarray) -> float:
        return float(np.hypot(np.ptp(xs[run[:, 0], run[:, 1]]), np.ptp(ys[run[:, 0], run[:, 1]])))

    best = max(runs, key=travel)
    x[best[:, 0]] = xs[best[:, 0], best[:, 1]]
    y[best[:, 0]] = ys[best[:, 0], best[:, 1]]
    return x, y, travel(best)


def _middle_of_travel(x: np.ndarray, y: np.ndarray, lo_pct: float = 10.0, hi_pct: float = 90.0) -> np.ndarray:
    """Samples between the 10th and 90th percentiles of the position along the path."""
    _, direction = _motion_angle(x, y)
    along = (x - np.nanmedian(x)) * direction[0] + (y - np.nanmedian(y)) * direction[1]
    lo, hi = np.nanpercentile(along, [lo_pct, hi_pct])
    return np.isfinite(along) & (along >= lo) & (along <= hi)


def _board_lines_under(video_path, frames, x, y, middle, n_frames, motion_deg, *, start_s, end_s, fps) -> list[BoardLine]:
    """The board edge under the object in ``n_frames`` frames spread over the middle of its travel.

    The object rests on the board's top edge: the line just below its centroid is the
    edge (``near_px``), parallel to its path within 5°. Frames without the object
    would leave only the parallel-line heuristics of :func:`detect_board_line`,
    which can pick another edge of the board.
    """
    from wormtrack.video import iter_frames

    rows = np.nonzero(middle)[0]
    rows = np.unique(rows[np.linspace(0, len(rows) - 1, min(n_frames, len(rows))).round().astype(int)])
    wanted = {int(frames[r]): (float(x[r]), float(y[r])) for r in rows}
    lines: list[BoardLine] = []
    last = max(wanted)
    for frame in iter_frames(video_path, start_s=start_s, end_s=end_s, fps=fps):
        near = wanted.get(frame.index)
        if near is not None:
            try:
                lines.append(detect_board_line(frame.image, expected_deg=motion_deg, tolerance_deg=5.0, near_px=near))
            except InputError:
                pass
        if frame.index >= last:
            break
    return lines


def analyze_slide(
    video_path: str | os.PathLike,
    *,
    color: str,
    fps: float | None = None,
    px_per_m: float | None = None,
    px_per_m_uncertainty: float = 0.0,
    start_s: float | None = None,
    end_s: float | None = None,
    roi: tuple[int, int, int, int] | None = None,
    candidates: int = 2,
    n_angle_frames: int = 9,
    min_points: int = 12,
    noise_floor_px: float = 0.05,
    fit_span_s: tuple[float, float] | None = None,
    g_m_s2: float = G_M_S2,
    max_jump_px: float = 6.0,
    max_gap_frames: int = 5,
) -> SlideResult:
    """Kinetic friction from a block sliding down a fixed slope.

    1. Up to ``candidates`` objects of ``color`` are tracked, and their detections
       re-linked into runs of consistent motion (no jump beyond ``max_jump_px`` from
       a constant-velocity prediction, no gap longer than ``max_gap_frames``): the
       sliding object is the run that travels farthest. Other objects of the colour
       stay put, and the stray blobs a tracker target latches onto once the block
       has left the view form runs of their own, so they neither enter the fit nor
       bend the path.
    2. The board's top edge is measured in ``n_angle_frames`` frames spread over the
       middle of that run, as the edge just below the object (parallel to its path
       within 5°); θ is their median, its uncertainty the larger of the edge fit's
       standard error and the spread between frames, with half the difference
       between the board and the path angles over the fitted span added in
       quadrature (and a warning beyond 2°).
    3. The position along the board (downhill positive) is fitted with constant
       acceleration over the longest span a parabola fits within the noise
       (:func:`fit_constant_acceleration`), which leaves out release and stop.
    4. ``μk = tan θ - a / (g cos θ)`` (:func:`mu_k_from_slide`) when the scale
       ``px_per_m`` is known; otherwise ``a`` stays in px/s² and several tilts give
       the scale and μk (:func:`fit_multi_tilt`).

    Parameters
    ----------
    video_path : path-like
    color : str
        Colour of the block (``"green"``, ``"yellow"``, ``"H1,S1,V1:H2,S2,V2"``, ...).
    fps : float, optional
        Frame-rate override: slow-motion clips (240 fps stored as 29.97) need the true
        rate, or ``a`` comes out (240/29.97)² too small.
    px_per_m, px_per_m_uncertainty : float, optional
        Image scale along the board and its standard error.
    start_s, end_s : float, optional
        Time span analysed.
    roi : (x, y, w, h), optional
        Track only inside this rectangle.
    candidates : int
        Objects of the colour tracked to find the sliding one.
    n_angle_frames : int
        Frames in which the board edge is measured.
    min_points, noise_floor_px :
        See :func:`fit_constant_acceleration`.
    fit_span_s : (t0, t1), optional
        Fit this time span instead of searching.
    g_m_s2 : float
    max_jump_px, max_gap_frames :
        Linking of the object's run (step 1): largest distance from the predicted
        position, pixels, and longest gap, frames.

    Returns
    -------
    SlideResult

    Raises
    ------
    InputError, VideoError

    Examples
    --------
    >>> r = analyze_slide("SlidingFriction_R1.mp4", color="green", fps=240)  # doctest: +SKIP
    >>> round(r.theta_deg, 1), round(r.accel_px_s2)
    """
    settings = _settings(locals(), "video_path")
    from wormtrack.video import probe_video

    check_all(
        [
            None if isinstance(color, str) and color.strip() else "color is required (e.g. green)",
        ]
        + _problems("positive", {"fps": fps, "px_per_m": px_per_m}, optional=True)
        + _problems("positive", {"g_m_s2": g_m_s2, "max_jump_px": max_jump_px})
        + _problems(">= 0", {"px_per_m_uncertainty": px_per_m_uncertainty})
        + _problems("integer >= 1", {"candidates": candidates, "n_angle_frames": n_angle_frames})
        + _problems("integer >= 0", {"max_gap_frames": max_gap_frames}),
        context="slide test",
    )
    info = probe_video(video_path)
    wide = _track(video_path, color=color, n_targets=candidates, fps=fps, start_s=start_s, end_s=end_s, roi=roi)
    frames = wide["frame"].to_numpy()
    t = wide["t_s"].to_numpy(float)
    x, y, travel = _sliding_path(wide, max_jump_px=max_jump_px, max_gap_frames=max_gap_frames)
    if np.isfinite(x).sum() < min_points:
        raise InputError(f"{info.path.name}: the {color} object is seen in fewer than {min_points} frames")
    if travel < 10:
        raise InputError(f"{info.path.name}: the {color} object moves by {travel:.1f} px only: no slide to analyse")
    # The middle of the travel: at its start a hand may hold the block, at its end it
    # hits the stop or leaves the board.
    middle = _middle_of_travel(x, y)
    motion_deg, _ = _motion_angle(x[middle], y[middle])
    lines = _board_lines_under(video_path, frames, x, y, middle, n_angle_frames, motion_deg, start_s=start_s, end_s=end_s, fps=fps)
    if not lines:
        raise InputError(
            f"{info.path.name}: no board edge parallel to the object's path ({motion_deg:.1f}°) found under it: "
            "is the board's edge in view?"
        )
    angles = np.array([line.angle_deg for line in lines])
    signed_theta = float(np.median(angles))
    theta = abs(signed_theta)
    u_theta = max(float(np.median([line.uncertainty_deg for line in lines])), float(np.std(angles, ddof=1)) if len(angles) > 1 else 0.0)
    reference = lines[len(lines) // 2]
    downhill = reference.downhill
    s = (x - x[np.isfinite(x)][0]) * downhill[0] + (y - y[np.isfinite(y)][0]) * downhill[1]
    fit = fit_constant_acceleration(t, s, min_points=min_points, noise_floor=noise_floor_px, span=fit_span_s)
    # The path over the fitted span is parallel to the board; what difference remains
    # (perspective: the object's centre is not in the plane of the board's edge) is
    # a systematic error of the angle, half of it added in quadrature.
    path_deg = abs(_motion_angle(x[fit.mask], y[fit.mask])[0])
    u_theta = math.hypot(u_theta, 0.5 * (path_deg - theta))
    if abs(path_deg - theta) > 2.0:
        warnings.warn(
            f"{info.path.name}: the object's path ({path_deg:.2f}°) is not parallel to the board edge "
            f"({theta:.2f}°): check the tracking and the camera",
            stacklevel=2,
        )
    s_fit = np.where(np.isfinite(t), fit.predict(t), np.nan)
    a_px, u_a_px = fit.accel, fit.accel_uncertainty
    if px_per_m:
        a_m = a_px / px_per_m
        u_a_m = abs(a_m) * math.hypot(u_a_px / a_px if a_px else 0.0, px_per_m_uncertainty / px_per_m)
        mu, u_mu = mu_k_from_slide(theta, a_m, theta_uncertainty_deg=u_theta, accel_uncertainty_m_s2=u_a_m, g_m_s2=g_m_s2)
    else:
        a_m = u_a_m = mu = u_mu = math.nan
    trajectory = pd.DataFrame(
        {
            "frame": frames,
            "t_s": t,
            "x_px": x,
            "y_px": y,
            "s_px": s,
            "s_fit_px": s_fit,
            "residual_px": np.where(fit.mask, s - s_fit, np.nan),
            "in_fit": fit.mask,
        }
    )
    settings |= {"board_angles_deg": angles.tolist()}
    return SlideResult(
        video=str(video_path),
        theta_deg=theta,
        theta_uncertainty_deg=u_theta,
        theta_motion_deg=path_deg,
        accel_px_s2=a_px,
        accel_px_s2_uncertainty=u_a_px,
        accel_m_s2=a_m,
        accel_m_s2_uncertainty=u_a_m,
        mu_k=mu,
        mu_k_uncertainty=u_mu,
        px_per_m=float(px_per_m) if px_per_m else math.nan,
        fit=fit,
        trajectory=trajectory,
        settings=settings,
    )


# ---------------------------------------------------------------------------------
# Several tilts, one unknown scale


@dataclass(frozen=True)
class MultiTiltFit:
    """Scale and kinetic friction from slides at several tilts (see :func:`fit_multi_tilt`).

    Attributes
    ----------
    scale_px_per_m, scale_uncertainty_px_per_m : float
    mu_k, mu_k_uncertainty : float
    slope, intercept : float
        Of the line ``a/cos θ = slope · tan θ + intercept`` (px/s²).
    chi2, dof : float, int
        χ² of the weighted fit; with ``dof > 0`` and ``chi2/dof > 1`` the parameter
        uncertainties are scaled by ``sqrt(chi2/dof)`` (the scatter is larger than the
        stated errors).
    points : DataFrame
        Per tilt: ``theta_deg, accel_px_s2, tan_theta, accel_over_cos_px_s2,
        sigma_px_s2, residual_px_s2, mu_k`` (each tilt's μk with the common scale).
    """

    scale_px_per_m: float
    scale_uncertainty_px_per_m: float
    mu_k: float
    mu_k_uncertainty: float
    slope: float
    intercept: float
    chi2: float
    dof: int
    points: pd.DataFrame = field(repr=False, compare=False)

    @property
    def mu_k_spread(self) -> float:
        """Sample standard deviation of the per-tilt μk values."""
        return float(self.points["mu_k"].std(ddof=1)) if len(self.points) > 1 else math.nan

    @property
    def uncertainties(self) -> dict[str, float]:
        return {"scale_px_per_m": self.scale_uncertainty_px_per_m, "mu_k": self.mu_k_uncertainty}

    def __iter__(self):
        """Unpack as ``scale_px_per_m, mu_k, uncertainties``."""
        return iter((self.scale_px_per_m, self.mu_k, self.uncertainties))

    def to_dict(self) -> dict[str, Any]:
        return (
            _numbers(self, "scale_px_per_m scale_uncertainty_px_per_m mu_k mu_k_uncertainty mu_k_spread")
            | {"slope_px_s2": _opt(self.slope), "intercept_px_s2": _opt(self.intercept), "chi2": _opt(self.chi2)}
            | {"dof": self.dof, "points": self.points.to_dict(orient="records")}
        )

    def plot(self, ax=None):
        return plot_multi_tilt(self, ax=ax)


def _tilt_points(results) -> pd.DataFrame:
    rows = []
    for k, item in enumerate(results):
        if isinstance(item, SlideResult):
            rows.append((item.theta_deg, item.accel_px_s2, item.theta_uncertainty_deg, item.accel_px_s2_uncertainty, item.video))
        elif isinstance(item, Mapping):
            rows.append(
                (
                    item.get("theta_deg"),
                    item.get("accel_px_s2", item.get("accel")),
                    item.get("theta_uncertainty_deg", 0.0),
                    item.get("accel_px_s2_uncertainty", item.get("accel_uncertainty", 0.0)),
                    str(item.get("video", k)),
                )
            )
        else:
            values = tuple(item)
            if len(values) not in (2, 4):
                raise InputError(f"tilt {k}: give (theta_deg, accel) or (theta_deg, accel, u_theta_deg, u_accel), got {values!r}")
            theta, accel = values[:2]
            u_theta, u_accel = values[2:] if len(values) == 4 else (0.0, 0.0)
            rows.append((theta, accel, u_theta, u_accel, str(k)))
    table = pd.DataFrame(rows, columns=["theta_deg", "accel_px_s2", "theta_uncertainty_deg", "accel_uncertainty_px_s2", "video"])
    problems = []
    for k, row in table.iterrows():
        if not (_finite(row.theta_deg) and 0 < abs(row.theta_deg) < 90):
            problems.append(f"tilt {k}: theta_deg must lie in (0, 90), not {row.theta_deg!r}")
        if not _finite(row.accel_px_s2):
            problems.append(f"tilt {k}: acceleration must be a number, not {row.accel_px_s2!r}")
        if not (_finite(row.theta_uncertainty_deg) and row.theta_uncertainty_deg >= 0 and _finite(row.accel_uncertainty_px_s2) and row.accel_uncertainty_px_s2 >= 0):
            problems.append(f"tilt {k}: uncertainties must be numbers >= 0")
    check_all(problems, context="fit_multi_tilt")
    return table


def fit_multi_tilt(results: Sequence[SlideResult | Mapping[str, float] | Sequence[float]], *, g_m_s2: float = G_M_S2) -> MultiTiltFit:
    """Image scale and μk from slides of one block at several tilts, without a ruler.

    With the acceleration known in px/s² only (``a_i = s · g (sin θ_i - μk cos θ_i)``
    for an unknown scale ``s`` in px/m),

        a_i / cos θ_i = s g · tan θ_i - s g μk

    is a straight line in ``tan θ_i``: its slope gives ``s = slope / g`` and its
    intercept ``μk = -intercept / slope``. The fit is weighted least squares with the
    effective variance of each point (its acceleration error and its angle error,
    which moves both coordinates), iterated on the slope. A frame-rate error scales
    every ``a_i`` alike and so leaves μk unchanged (it moves only ``s``).

    Parameters
    ----------
    results : sequence
        :class:`SlideResult` objects, mappings with ``theta_deg``, ``accel_px_s2`` (and
        optional ``theta_uncertainty_deg``, ``accel_px_s2_uncertainty``), or tuples
        ``(theta_deg, accel_px_s2[, u_theta_deg, u_accel_px_s2])``. At least two
        different tilts.
    g_m_s2 : float

    Returns
    -------
    MultiTiltFit
        Unpacks as ``scale_px_per_m, mu_k, uncertainties``.

    Examples
    --------
    >>> fit = fit_multi_tilt([(22.0, 361.0), (24.1, 451.0), (26.7, 779.0), (28.9, 906.0)])  # doctest: +SKIP
    >>> scale, mu_k, uncertainties = fit
    """
    table = _tilt_points(results)
    if len(table) < 2:
        raise InputError(f"fit_multi_tilt needs slides at 2 or more tilts, got {len(table)}")
    th = np.radians(np.abs(table["theta_deg"].to_numpy(float)))
    a = table["accel_px_s2"].to_numpy(float)
    u_th = np.radians(table["theta_uncertainty_deg"].to_numpy(float))
    u_a = table["accel_uncertainty_px_s2"].to_numpy(float)
    x = np.tan(th)
    y = a / np.cos(th)
    if np.ptp(x) < 1e-6:
        raise InputError("fit_multi_tilt needs at least two different tilts")
    design = np.column_stack([x, np.ones_like(x)])
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    weighted = bool(np.any(u_a > 0) or np.any(u_th > 0))
    var = np.ones_like(x)
    for _ in range(5):
        slope = coef[0]
        # d(residual)/dθ = d(a/cosθ)/dθ - slope d(tanθ)/dθ = (a sinθ - slope) / cos²θ
        var = (u_a / np.cos(th)) ** 2 + ((a * np.sin(th) - slope) / np.cos(th) ** 2 * u_th) ** 2
        if not weighted:
            var = np.ones_like(x)
            break
        var = np.maximum(var, 1e-12 * max(float(np.max(var)), 1e-300))
        w = 1 / var
        coef = np.linalg.solve(design.T @ (design * w[:, None]), design.T @ (w * y))
    w = 1 / var
    cov = np.linalg.inv(design.T @ (design * w[:, None]))
    resid = y - design @ coef
    chi2 = float(np.sum(w * resid**2))
    dof = len(x) - 2
    if not weighted:
        # No stated errors: the scatter of the points is the only error estimate.
        cov = cov * (chi2 / dof if dof > 0 else math.nan)
    elif dof > 0 and chi2 / dof > 1:
        cov = cov * (chi2 / dof)
    slope, intercept = float(coef[0]), float(coef[1])
    if slope <= 0:
        raise InputError(
            f"the accelerations do not grow with the tilt (slope {slope:.3g} px/s²): check the tilts and the fits"
        )
    scale = slope / g_m_s2
    mu = -intercept / slope
    grad = np.array([intercept / slope**2, -1 / slope])  # d mu / d(slope, intercept)
    u_mu = math.sqrt(max(float(grad @ cov @ grad), 0.0)) if np.all(np.isfinite(cov)) else math.nan
    u_scale = math.sqrt(cov[0, 0]) / g_m_s2 if np.isfinite(cov[0, 0]) else math.nan
    points = table.assign(
        tan_theta=x,
        accel_over_cos_px_s2=y,
        sigma_px_s2=np.sqrt(var) if weighted else np.nan,
        residual_px_s2=resid,
        mu_k=x - y / slope,
    )
    return MultiTiltFit(
        scale_px_per_m=scale,
        scale_uncertainty_px_per_m=u_scale,
        mu_k=mu,
        mu_k_uncertainty=u_mu,
        slope=slope,
        intercept=intercept,
        chi2=chi2,
        dof=dof,
        points=points,
    )


# ---------------------------------------------------------------------------------
# Spring scale


@dataclass(frozen=True)
class KineticResult:
    """``μk = F / (M g)`` from a spring-scale pull (see :func:`kinetic_from_force`)."""

    force_n: float
    mass_kg: float
    mu_k: float
    mu_k_uncertainty: float
    mu_s: float
    ratio_k_s: float
    ratio_uncertainty: float

    @property
    def message(self) -> str:
        text = f"μk = {self.mu_k:.4f}"
        if self.mu_k_uncertainty > 0:
            text += f" ± {self.mu_k_uncertainty:.4f}"
        if np.isfinite(self.ratio_k_s):
            text += f", μk/μs = {self.ratio_k_s:.3f} (paper eq. 14 assumes 0.75)"
        return text

    def to_dict(self) -> dict[str, Any]:
        return (
            {"force_n": self.force_n, "mass_kg": self.mass_kg, "mu_k": self.mu_k, "mu_k_uncertainty": self.mu_k_uncertainty}
            | _numbers(self, "mu_s ratio_k_s ratio_uncertainty")
            | {"message": self.message}
        )


def kinetic_from_force(
    force_n: float,
    mass_kg: float,
    *,
    mu_s: float | None = None,
    force_uncertainty_n: float = 0.0,
    mass_uncertainty_kg: float = 0.0,
    mu_s_uncertainty: float = 0.0,
    g_m_s2: float = G_M_S2,
) -> KineticResult:
    """Kinetic friction from the force that keeps the robot sliding on level ground.

    ``μk = F / (M g)`` (paper section 4), and ``μk / μs`` when μs is given (the model
    assumes 0.75, eq. 14). Uncertainties propagate in quadrature (relative errors add).

    Examples
    --------
    >>> kinetic_from_force(2.943, 0.4, mu_s=1.0).mu_k
    0.75
    """
    check_all(
        _problems("positive", {"mass_kg": mass_kg, "g_m_s2": g_m_s2})
        + _problems("positive", {"mu_s": mu_s}, optional=True)
        + _problems(">= 0", {"force_n": force_n, "force_uncertainty_n": force_uncertainty_n})
        + _problems(">= 0", {"mass_uncertainty_kg": mass_uncertainty_kg, "mu_s_uncertainty": mu_s_uncertainty}),
        context="kinetic friction",
    )
    mu = float(force_n) / (float(mass_kg) * g_m_s2)
    if not math.isfinite(mu):
        raise InputError(f"kinetic friction: force_n {force_n} N over mass_kg {mass_kg} kg gives no finite mu_k; check the units")
    rel = math.hypot(force_uncertainty_n / force_n if force_n else 0.0, mass_uncertainty_kg / mass_kg)
    u_mu = mu * rel if force_n else force_uncertainty_n / (mass_kg * g_m_s2)
    ratio = u_ratio = math.nan
    if mu_s is not None:
        ratio = mu / float(mu_s)
        u_ratio = abs(ratio) * math.hypot(rel, mu_s_uncertainty / mu_s) if force_n else u_mu / mu_s
    return KineticResult(
        force_n=float(force_n),
        mass_kg=float(mass_kg),
        mu_k=mu,
        mu_k_uncertainty=u_mu,
        mu_s=math.nan if mu_s is None else float(mu_s),
        ratio_k_s=ratio,
        ratio_uncertainty=u_ratio,
    )


# ---------------------------------------------------------------------------------
# Plots and files


def plot_tilt(result: TiltResult, ax=None):
    """Board angle and displacement along the board against time, θ* marked.

    With ``ax`` the angle goes on it and the displacement on a twin axis; otherwise a
    new figure with two panels.
    """
    import matplotlib.pyplot as plt

    series = result.series
    column = f"displacement_{result.units}"
    if ax is None:
        fig, (ax_angle, ax_disp) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    else:
        fig, ax_angle = ax.figure, ax
        ax_disp = ax.twinx()
    ax_angle.plot(series["t_s"], series["angle_deg"], color="tab:blue", lw=1.2, label=f"board angle ({result.angle_source})")
    if result.angle_source != "video":
        ax_angle.plot(series["t_s"], series["angle_video_deg"], color="tab:cyan", lw=0.8, ls="--", label="board angle (video)")
    ax_angle.set_ylabel("board angle (°)")
    ax_disp.plot(series["t_s"], series[column], color="tab:red", lw=1.0, label="displacement along the board")
    ax_disp.set_ylabel(f"displacement downhill ({result.units})")
    for axis in {ax_angle, ax_disp}:
        if result.slipped:
            axis.axvline(result.onset_t_s, color="k", lw=0.8, ls=":")
    if result.slipped:
        ax_angle.axhline(result.theta_star_deg, color="k", lw=0.8, ls=":")
        ax_angle.plot([result.onset_t_s], [result.theta_star_deg], "ko")
        ax_angle.annotate(
            f"θ* = {result.theta_star_deg:.2f}°, μs = {result.mu_s:.3f}",
            (result.onset_t_s, result.theta_star_deg),
            xytext=(-10, 10),
            textcoords="offset points",
            ha="right",
        )
    else:
        ax_angle.set_title(result.message)
    ax_angle.legend(loc="upper left", fontsize="small")
    if ax is None:
        ax_disp.set_xlabel("time (s)")
        ax_angle.set_title(Path(result.video).name + ": " + result.message, fontsize="medium")
    return fig


def plot_slide(result: SlideResult, ax=None):
    """Position along the board with the constant-acceleration fit, and its residuals."""
    import matplotlib.pyplot as plt

    tr = result.trajectory
    fit = tr["in_fit"].to_numpy()
    if ax is None:
        fig, (ax_pos, ax_res) = plt.subplots(2, 1, sharex=True, figsize=(8, 6), gridspec_kw={"height_ratios": [2.2, 1]})
    else:
        fig, ax_pos, ax_res = ax.figure, ax, None
    ax_pos.plot(tr["t_s"], tr["s_px"], ".", ms=2.5, color="0.6", label="tracked")
    ax_pos.plot(tr["t_s"][fit], tr["s_px"][fit], ".", ms=2.5, color="tab:green", label="fitted span")
    span = (tr["t_s"] >= result.fit.t_start_s - 0.15 * (result.fit.t_end_s - result.fit.t_start_s)) & (
        tr["t_s"] <= result.fit.t_end_s + 0.15 * (result.fit.t_end_s - result.fit.t_start_s)
    )
    ax_pos.plot(tr["t_s"][span], tr["s_fit_px"][span], "-", color="k", lw=1, label=f"a = {result.accel_px_s2:.1f} px/s²")
    ax_pos.set_ylabel("position down the board (px)")
    ax_pos.legend(loc="upper left", fontsize="small")
    if ax_res is not None:
        ax_res.plot(tr["t_s"][fit], tr["residual_px"][fit], ".", ms=3, color="tab:green")
        ax_res.axhline(0, color="k", lw=0.6)
        ax_res.set_ylabel("residual (px)")
        ax_res.set_xlabel("time (s)")
        ax_pos.set_title(Path(result.video).name + ": " + result.message, fontsize="medium")
    return fig


def plot_multi_tilt(fit: MultiTiltFit, ax=None):
    """``a / cos θ`` against ``tan θ`` with the fitted line (slope s g, root at μk)."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
    else:
        fig = ax.figure
    pts = fit.points
    sigma = pts["sigma_px_s2"].to_numpy(float)
    ax.errorbar(pts["tan_theta"], pts["accel_over_cos_px_s2"], yerr=np.where(np.isfinite(sigma), sigma, 0), fmt="o", capsize=3)
    x = np.linspace(min(fit.mu_k, pts["tan_theta"].min()), pts["tan_theta"].max() * 1.02, 50)
    ax.plot(x, fit.slope * x + fit.intercept, "k-", lw=1)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("tan θ")
    ax.set_ylabel("a / cos θ (px/s²)")
    ax.set_title(
        f"scale = {fit.scale_px_per_m:.0f} ± {fit.scale_uncertainty_px_per_m:.0f} px/m, "
        f"μk = {fit.mu_k:.3f} ± {fit.mu_k_uncertainty:.3f}",
        fontsize="medium",
    )
    return fig


def save_tilt(result: TiltResult, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``tilt.json``, ``tilt.csv`` and ``tilt.png`` into ``out_dir``."""
    from wormtrack.outputs import provenance, save_csv, save_figure, save_json

    out = Path(out_dir)
    inputs = {"video": result.video}
    if result.angle_source not in ("video", "angle log"):
        log = result.settings.get("angle_log")
        if log:
            inputs["angle_log"] = log
    record = result.to_dict() | {"provenance": provenance(settings=result.settings, inputs=inputs)}
    column = f"displacement_{result.units}"
    return {
        "json": save_json(out / "tilt.json", record),
        "csv": save_csv(out / "tilt.csv", result.series[["t_s", "angle_deg", column, "angle_video_deg"]]),
        "png": save_figure(out / "tilt.png", plot_tilt(result)),
    }


def save_slide(result: SlideResult, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``slide.json``, ``slide.csv`` (trajectory) and ``slide.png`` into ``out_dir``."""
    from wormtrack.outputs import provenance, save_csv, save_figure, save_json

    out = Path(out_dir)
    record = result.to_dict() | {"provenance": provenance(settings=result.settings, inputs={"video": result.video})}
    return {
        "json": save_json(out / "slide.json", record),
        "csv": save_csv(out / "slide.csv", result.trajectory),
        "png": save_figure(out / "slide.png", plot_slide(result)),
    }
