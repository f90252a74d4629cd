"""The travel axis in the image, and the perspective along it.

The line things move along (:func:`estimate_travel_axis`, :func:`project_onto_axis`)
and how the scale changes along that line, fitted from an object of constant length
that moves along it (:class:`LinePerspective`, :func:`fit_line_perspective`): a camera
that looks at the surface at an angle sees the robot's casings longer at one side of
the frame than at the other, and that change of length is the change of scale.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wormtrack.errors import InputError

__all__ = ["LinePerspective", "fit_line_perspective", "estimate_travel_axis", "project_onto_axis"]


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
    """Coordinates along and across an axis: ``(along, across)`` for each point.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        The points.
    origin : (x, y)
        A point of the axis.
    direction : (u_x, u_y)
        Its direction (any length); across is its left normal ``(-u_y, u_x)``.
    """
    pts = np.asarray(points, float) - np.asarray(origin, float)
    u = np.asarray(direction, float)
    u = u / np.hypot(*u)
    n = np.array([-u[1], u[0]])
    return pts @ u, pts @ n
