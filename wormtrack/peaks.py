"""Peaks of a correlation map (``cv2.matchTemplate`` scores): local maxima, their
sub-pixel position and how point-like they are. Used by the seeded tracker
(:mod:`wormtrack.follow`)."""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["subpixel_peak", "peak_roundness", "local_peaks"]


def subpixel_peak(scores: np.ndarray, ix: int, iy: int) -> tuple[float, float]:
    """Sub-pixel offset of a maximum: a 2-D quadratic least-squares fit to the 3x3
    scores around (ix, iy) (a border peak keeps its integer position along that axis).

    Parameters
    ----------
    scores : ndarray, shape (h, w)
        The correlation map.
    ix, iy : int
        The maximum's integer column and row.
    """
    h, w = scores.shape
    if not (0 < ix < w - 1 and 0 < iy < h - 1):
        dx = dy = 0.0
        if 0 < ix < w - 1:
            dx = _parabola(scores[iy, ix - 1], scores[iy, ix], scores[iy, ix + 1])
        if 0 < iy < h - 1:
            dy = _parabola(scores[iy - 1, ix], scores[iy, ix], scores[iy + 1, ix])
        return dx, dy
    z = scores[iy - 1 : iy + 2, ix - 1 : ix + 2].astype(np.float64).ravel()
    # z = a + b x + c y + d x² + e x y + f y², x, y in {-1, 0, 1}: closed-form least squares.
    xs = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1], float)
    ys = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1], float)
    b = (z @ xs) / 6.0
    c = (z @ ys) / 6.0
    d = (z @ (3 * xs**2 - 2)) / 6.0
    f = (z @ (3 * ys**2 - 2)) / 6.0
    e = (z @ (xs * ys)) / 4.0
    det = 4 * d * f - e * e
    if d >= 0 or f >= 0 or det <= 0:
        return (
            _parabola(scores[iy, ix - 1], scores[iy, ix], scores[iy, ix + 1]),
            _parabola(scores[iy - 1, ix], scores[iy, ix], scores[iy + 1, ix]),
        )
    dx = (e * c - 2 * f * b) / det
    dy = (e * b - 2 * d * c) / det
    return float(np.clip(dx, -1, 1)), float(np.clip(dy, -1, 1))


def _parabola(a: float, b: float, c: float) -> float:
    denominator = a - 2 * b + c
    if denominator >= 0:
        return 0.0
    return float(np.clip(0.5 * (a - c) / denominator, -0.5, 0.5))


def peak_roundness(scores: np.ndarray, ix: int, iy: int, step: int) -> float:
    """How point-like a peak is: the ratio of the smaller to the larger curvature of
    the scores around (ix, iy), second differences ``step`` apart (1 for a round peak,
    near 0 along a ridge: a template that is an edge slides along that edge). 1 where
    the window is too small to tell.

    Parameters
    ----------
    scores : ndarray, shape (h, w)
        The correlation map.
    ix, iy : int
        The peak's column and row.
    step : int
        Spacing of the second differences, pixels (about a third of the template).
    """
    h, w = scores.shape
    k = int(min(step, ix, iy, w - 1 - ix, h - 1 - iy))
    if k < 1:
        return 1.0
    centre = 2.0 * scores[iy, ix]
    dxx = scores[iy, ix + k] + scores[iy, ix - k] - centre
    dyy = scores[iy + k, ix] + scores[iy - k, ix] - centre
    dxy = 0.25 * (scores[iy + k, ix + k] - scores[iy + k, ix - k] - scores[iy - k, ix + k] + scores[iy - k, ix - k])
    # Eigenvalues of minus the Hessian (positive at a maximum).
    mean = -0.5 * (dxx + dyy)
    spread = math.hypot(0.5 * (dxx - dyy), dxy)
    big, small = mean + spread, mean - spread
    if big <= 0:
        return 0.0
    return float(max(0.0, small) / big)


def local_peaks(scores: np.ndarray, floor: float, radius: int, limit: int = 5) -> list[tuple[int, int, float]]:
    """Local maxima of ``scores`` at or above ``floor``, best first, at least ``radius`` apart.

    Parameters
    ----------
    scores : ndarray, shape (h, w)
        The correlation map (float32).
    floor : float
        Lowest score kept.
    radius : int
        Smallest separation of two maxima along either axis, pixels.
    limit : int
        Most maxima returned.

    Returns
    -------
    list of (x, y, score)
    """
    if scores.size == 0:
        return []
    kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    dilated = cv2.dilate(scores, kernel)
    ys, xs = np.nonzero((scores >= dilated) & (scores >= floor))
    order = np.argsort(scores[ys, xs])[::-1]
    out: list[tuple[int, int, float]] = []
    for k in order:
        x, y = int(xs[k]), int(ys[k])
        if all(abs(x - a) > radius or abs(y - b) > radius for a, b, _ in out):
            out.append((x, y, float(scores[y, x])))
            if len(out) >= limit:
                break
    return out
