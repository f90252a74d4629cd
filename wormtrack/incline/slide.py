"""The slide test: a block released on a fixed slope slides with ``a = g (sin θ - μk cos θ)``.

So ``μk = tan θ - a / (g cos θ)`` (:func:`mu_k_from_slide`). Without a scale (px/m) the
acceleration is known in px/s² only; several tilts of one block then give both the
scale and μk (:func:`wormtrack.incline.fit_multi_tilt`).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.incline._common import (
    G_M_S2,
    _finite,
    angle_of,
    camera_problem,
    check_type,
    load_lens,
    numbers,
    opt,
    problems,
    robust_sigma,
    save_result,
    settings_of,
    target_arrays,
    track,
    undistort,
)
from wormtrack.incline.board import BoardLine, detect_board_line
from wormtrack.incline.tilt import find_slip_onset
from wormtrack.lens import CameraModel
from wormtrack.schema import SLIDE_COLUMNS

__all__ = [
    "AccelFit",
    "fit_constant_acceleration",
    "mu_k_from_slide",
    "SlideConfig",
    "SlideResult",
    "analyze_slide",
    "save_slide",
]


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
            None if isinstance(min_points, (int, np.integer)) and min_points >= 4 else f"`min_points` must be an integer >= 4, not {min_points!r}",
            None if len(tg) >= max(min_points, 4) else f"need at least {min_points} samples with a position, got {len(tg)}",
            None if span is None or (len(span) == 2 and span[1] > span[0]) else f"`span` must be (t0, t1) with t1 > t0, not {span!r}",
        ],
        context="constant-acceleration fit",
    )
    d2 = np.diff(sg, 2)
    if span is not None:
        lo = int(np.searchsorted(tg, span[0]))
        hi = int(np.searchsorted(tg, span[1], side="right")) - 1
        if hi - lo + 1 < 4:
            raise InputError(f"the span {span} holds {hi - lo + 1} samples: need at least 4")
        noise = max(robust_sigma(d2[lo : max(hi - 1, lo + 1)]) / math.sqrt(6.0), noise_floor)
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
            robust_sigma(d2[start : max(end - 1, start + 1)]) / math.sqrt(6.0),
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

    Parameters
    ----------
    theta_deg : float
        Board tilt, degrees (its magnitude is used).
    accel_m_s2 : float
        Acceleration down the board, m/s².
    theta_uncertainty_deg, accel_uncertainty_m_s2 : float
        Their standard errors.
    g_m_s2 : float
        Gravitational acceleration, m/s².

    Returns
    -------
    mu_k, uncertainty : float
    """
    check_all(
        [
            None if _finite(theta_deg) and 0 <= abs(theta_deg) < 90 else f"`theta_deg` must lie in (-90, 90), not {theta_deg!r}",
        ]
        + problems("number", {"accel_m_s2": accel_m_s2})
        + problems(">= 0", {"theta_uncertainty_deg": theta_uncertainty_deg, "accel_uncertainty_m_s2": accel_uncertainty_m_s2})
        + problems("positive", {"g_m_s2": g_m_s2}),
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
        :data:`wormtrack.schema.SLIDE_COLUMNS`: ``frame, t_s, x_px, y_px, s_px,
        s_fit_px, residual_px, in_fit`` (positions undistorted with a lens model).
    settings : dict
        The settings used (:class:`SlideConfig`'s fields) and the board angle of
        each frame measured, ``board_angles_deg``.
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
            | numbers(self, "theta_deg theta_uncertainty_deg theta_motion_deg accel_m_s2 accel_m_s2_uncertainty")
            | numbers(self, "accel_px_s2 accel_px_s2_uncertainty")
            | {"accel_units": "m/s^2" if scaled else "px/s^2"}
            | numbers(self, "mu_k mu_k_uncertainty px_per_m")
            | {"fit_start_s": fit.t_start_s, "fit_end_s": fit.t_end_s, "fit_points": fit.n_points, "fit_rms_px": fit.rms}
            | {"position_noise_px": fit.noise}
            | {"accel_px_s2_stat_uncertainty": opt(fit.accel_stat_uncertainty)}
            | {"accel_px_s2_span_sensitivity": opt(fit.accel_span_sensitivity)}
            | {"speed_at_fit_start_px_s": fit.v0, "message": self.message}
        )

    def plot(self, ax=None):
        """The position down the board with its fit (:func:`wormtrack.plots.plot_slide`).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Draw the position on it (no residual panel).
        """
        from wormtrack.plots import plot_slide

        return plot_slide(self, ax=ax)


def _motion_angle(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Image angle of a path (principal direction of its points) and that unit vector."""
    pts = np.column_stack([x, y])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    d = vt[0] if vt[0][0] >= 0 else -vt[0]
    return angle_of(d), d


def _link_runs(frames: np.ndarray, xs: np.ndarray, ys: np.ndarray, *, max_jump_px: float, max_gap_frames: int) -> list[np.ndarray]:
    """Re-link the tracker's detections (all targets pooled) into runs of consistent motion.

    ``xs``, ``ys`` are ``(n_frames, n_targets)``. Frame by frame, the detections are
    assigned to the open runs by the tracker's own rule
    (:func:`wormtrack.track.assign_min_cost`: the least total distance from each run's
    constant-velocity prediction, no pair beyond ``max_jump_px``, one detection per
    run); any other detection starts a run. A run closes after ``max_gap_frames``
    frames without a detection. Returns each run as an array of ``(row, target)`` pairs.

    Why: once the block has left the view (or while it is hidden), a tracker target
    latches onto any other blob of the colour; those detections jump, so here they
    form short runs of their own instead of bending the block's path. Pooling the
    targets also follows the block across a swap of target numbers.
    """
    from wormtrack.track import assign_min_cost

    runs: list[list[tuple[int, int]]] = []
    open_runs: list[int] = []
    for row in range(len(frames)):
        seen = np.nonzero(np.isfinite(xs[row]) & np.isfinite(ys[row]))[0]
        if not len(seen):
            continue
        frame = frames[row]
        open_runs = [r for r in open_runs if frame - frames[runs[r][-1][0]] <= max_gap_frames + 1]
        cost = np.full((len(open_runs), len(seen)), np.inf)
        for i, r in enumerate(open_runs):
            px, py = _predict(runs[r], frames, xs, ys, frame)
            dist = np.hypot(xs[row, seen] - px, ys[row, seen] - py)
            cost[i] = np.where(dist <= max_jump_px, dist, np.inf)
        used_targets = set()
        for i, j in zip(*assign_min_cost(cost)):
            runs[open_runs[i]].append((row, int(seen[j])))
            used_targets.add(int(seen[j]))
        for target in seen:
            if int(target) not in used_targets:
                runs.append([(row, int(target))])
                open_runs.append(len(runs) - 1)
    return [np.array(run) for run in runs]


def _predict(run: list[tuple[int, int]], frames: np.ndarray, xs: np.ndarray, ys: np.ndarray, frame: int) -> tuple[float, float]:
    """Where a run's object is at ``frame``: constant velocity over its last four detections."""
    (j, tj), (k, tk) = run[-1], run[max(0, len(run) - 4)]
    vx = vy = 0.0
    if j != k:
        step = frames[j] - frames[k]
        vx, vy = (xs[j, tj] - xs[k, tk]) / step, (ys[j, tj] - ys[k, tk]) / step
    gap = frame - frames[j]
    return xs[j, tj] + vx * gap, ys[j, tj] + vy * gap


def _sliding_path(tracks: pd.DataFrame, *, max_jump_px: float, max_gap_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The sliding object's positions (NaN outside its run) and its travel, pixels.

    ``tracks`` is the long tracking table (:data:`wormtrack.schema.TRACK_COLUMNS`).
    The sliding object is the run of consistent motion (:func:`_link_runs`) that
    travels farthest; a static object of the colour travels a few pixels, and stray
    blobs give short, jumping runs. Returns ``frames, t_s, x, y, travel``.
    """
    frames, t, _, xs, ys = target_arrays(tracks)
    x = np.full(len(frames), np.nan)
    y = np.full(len(frames), np.nan)
    runs = _link_runs(frames, xs, ys, max_jump_px=max_jump_px, max_gap_frames=max_gap_frames)
    if not runs:
        return frames, t, x, y, 0.0

    def travel(run: np.ndarray) -> float:
        return float(np.hypot(np.ptp(xs[run[:, 0], run[:, 1]]), np.ptp(ys[run[:, 0], run[:, 1]])))

    best = max(runs, key=travel)
    x[best[:, 0]] = xs[best[:, 0], best[:, 1]]
    y[best[:, 0]] = ys[best[:, 0], best[:, 1]]
    return frames, t, x, y, travel(best)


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


@dataclass(frozen=True)
class SlideConfig:
    """Settings of :func:`analyze_slide`.

    Parameters
    ----------
    color : str
        Colour of the block (``"green"``, ``"yellow"``, ``"H1,S1,V1:H2,S2,V2"``, ...);
        required.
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
        Shortest fitted span and smallest position noise (pixels), see
        :func:`fit_constant_acceleration`.
    fit_span_s : (t0, t1), optional
        Fit this time span instead of searching.
    g_m_s2 : float
        Gravitational acceleration, m/s².
    max_jump_px, max_gap_frames :
        Linking of the object's run: largest distance from the predicted position,
        pixels, and longest gap, frames.
    camera : path-like or wormtrack.lens.CameraModel, optional
        The lens (``camera.json`` from ``wormtrack calibrate camera``): the tracked
        points and the board's edge points are undistorted before anything is
        measured (the frames are not).
    """

    color: str | None = None
    fps: float | None = None
    px_per_m: float | None = None
    px_per_m_uncertainty: float = 0.0
    start_s: float | None = None
    end_s: float | None = None
    roi: tuple[int, int, int, int] | None = None
    candidates: int = 2
    n_angle_frames: int = 9
    min_points: int = 12
    noise_floor_px: float = 0.05
    fit_span_s: tuple[float, float] | None = None
    g_m_s2: float = G_M_S2
    max_jump_px: float = 6.0
    max_gap_frames: int = 5
    camera: str | os.PathLike | CameraModel | None = None

    def __post_init__(self) -> None:
        check_all(
            [
                None if isinstance(self.color, str) and self.color.strip() else "`color` is required (e.g. green)",
                camera_problem(self.camera),
            ]
            + problems("positive", {"fps": self.fps, "px_per_m": self.px_per_m}, optional=True)
            + problems("positive", {"g_m_s2": self.g_m_s2, "max_jump_px": self.max_jump_px})
            + problems(">= 0", {"px_per_m_uncertainty": self.px_per_m_uncertainty})
            + problems("integer >= 1", {"candidates": self.candidates, "n_angle_frames": self.n_angle_frames})
            + problems("integer >= 0", {"max_gap_frames": self.max_gap_frames}),
            context="slide test",
        )


def analyze_slide(video_path: str | os.PathLike, config: SlideConfig) -> SlideResult:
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
       quadrature (and a warning beyond 2°). With a lens model (``camera``) the
       object's positions and the edges are undistorted first.
    3. The position along the board (downhill positive) is fitted with constant
       acceleration over the longest span a parabola fits within the noise
       (:func:`fit_constant_acceleration`), which leaves out release and stop.
    4. ``μk = tan θ - a / (g cos θ)`` (:func:`mu_k_from_slide`) when the scale
       ``px_per_m`` is known; otherwise ``a`` stays in px/s² and several tilts give
       the scale and μk (:func:`wormtrack.incline.fit_multi_tilt`).

    Parameters
    ----------
    video_path : path-like
        The slide video.
    config : SlideConfig
        The settings (``color`` at least).

    Returns
    -------
    SlideResult

    Raises
    ------
    InputError, VideoError

    Examples
    --------
    >>> r = analyze_slide("SlidingFriction_R1.mp4", SlideConfig(color="green", fps=240))  # doctest: +SKIP
    >>> round(r.theta_deg, 1), round(r.accel_px_s2)
    """
    check_type(config, SlideConfig, "analyze_slide")
    from wormtrack.video import probe_video

    settings = settings_of(config)
    info = probe_video(video_path)
    camera = load_lens(config.camera, video_path)
    frames, t, x_seen, y_seen = _sliding_object(video_path, config, info.path.name)
    lines, motion_deg = _board_lines(video_path, config, frames, x_seen, y_seen, camera)
    x, y = undistort(camera, x_seen, y_seen)
    angles = np.array([line.angle_deg for line in lines])
    theta = abs(float(np.median(angles)))
    u_theta = max(float(np.median([line.uncertainty_deg for line in lines])), float(np.std(angles, ddof=1)) if len(angles) > 1 else 0.0)
    downhill = lines[len(lines) // 2].downhill
    s = (x - x[np.isfinite(x)][0]) * downhill[0] + (y - y[np.isfinite(y)][0]) * downhill[1]
    fit = fit_constant_acceleration(t, s, min_points=config.min_points, noise_floor=config.noise_floor_px, span=config.fit_span_s)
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
    px_per_m = config.px_per_m
    if px_per_m:
        a_m = a_px / px_per_m
        u_a_m = abs(a_m) * math.hypot(u_a_px / a_px if a_px else 0.0, config.px_per_m_uncertainty / px_per_m)
        mu, u_mu = mu_k_from_slide(theta, a_m, theta_uncertainty_deg=u_theta, accel_uncertainty_m_s2=u_a_m, g_m_s2=config.g_m_s2)
    else:
        a_m = u_a_m = mu = u_mu = math.nan
    trajectory = pd.DataFrame(
        dict(zip(SLIDE_COLUMNS, (frames, t, x, y, s, s_fit, np.where(fit.mask, s - s_fit, np.nan), fit.mask)))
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


def _sliding_object(video_path, config: SlideConfig, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The sliding object's track in the recorded frames: ``frames, t_s, x_px, y_px`` (NaN outside its run).

    Raises when it is seen in fewer than ``min_points`` frames or barely moves.
    """
    tracks = track(
        video_path, color=config.color, n_targets=config.candidates, fps=config.fps,
        start_s=config.start_s, end_s=config.end_s, roi=config.roi,
    )
    frames, t, x, y, travel = _sliding_path(tracks, max_jump_px=config.max_jump_px, max_gap_frames=config.max_gap_frames)
    if np.isfinite(x).sum() < config.min_points:
        raise InputError(f"{name}: the {config.color} object is seen in fewer than {config.min_points} frames")
    if travel < 10:
        raise InputError(f"{name}: the {config.color} object moves by {travel:.1f} px only: no slide to analyse")
    return frames, t, x, y


def _board_lines(video_path, config: SlideConfig, frames, x, y, camera) -> tuple[list[BoardLine], float]:
    """The board edges under the object (undistorted through ``camera``) and the path's image angle.

    ``x``, ``y`` are the object's positions in the recorded frames, where the edges
    are looked for.
    """
    # The middle of the travel: at its start a hand may hold the block, at its end it
    # hits the stop or leaves the board.
    middle = _middle_of_travel(x, y)
    motion_deg, _ = _motion_angle(x[middle], y[middle])
    lines = _board_lines_under(
        video_path, frames, x, y, middle, config.n_angle_frames, motion_deg,
        start_s=config.start_s, end_s=config.end_s, fps=config.fps,
    )
    if not lines:
        raise InputError(
            f"{Path(video_path).name}: no board edge parallel to the object's path ({motion_deg:.1f}°) found under it: "
            "is the board's edge in view?"
        )
    return [line.undistorted(camera) for line in lines], motion_deg


def save_slide(result: SlideResult, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``slide.json``, ``slide.csv`` (trajectory) and ``slide.png`` into ``out_dir``.

    Parameters
    ----------
    result : SlideResult
        The slide test.
    out_dir : path-like
        The folder (made when missing).

    Returns
    -------
    dict
        The paths written, by kind (``json``, ``csv``, ``png``).
    """
    from wormtrack.plots import plot_slide

    return save_result(result, out_dir, "slide", result.trajectory, plot_slide, {"video": result.video})
