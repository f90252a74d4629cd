"""The pressure between a log's samples, rebuilt the way the plant makes it.

A pressure log samples, at 50-200 Hz, each actuator's pressure, which follows its
stepped reference through a first-order lag (the valves switch, the pressure settles
with a time constant of 0.1-0.5 s). Drawn straight between samples, the curve bends
at the wrong place: where a reference switches inside a sampling interval the chord
starts rising at the interval's start, and the force ``fa = p sa`` is off by up to
``dp/dt h / 2`` (0.16 N at 100 Hz for the central actuator) just where the robot's
stick/slip events are decided. The fit then explains that error with its parameters,
and its intervals, which know only the video's noise, miss the truth.

Here each pressure's lag ``tau`` is measured from the log itself: for each ``tau`` on a
grid from half the sampling step to 3 s, every interval implies the reference that, held
over it, takes one sample to the next; the reference's switches are where those levels
jump, and one settling curve per run between switches is fitted to the run's samples.
The ``tau`` whose curves explain the log best by an information criterion (few runs,
small misfit) is the lag. The log is then filled with those curves, each switch placed
where the fitted curves either side of it meet. A log that does not settle like a
first-order lag of a stepped reference (too few samples, a misfit well beyond its noise,
or a lag at either edge of the grid, which the grid cannot bound) is drawn straight, as
before, and the reason is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from wormtrack.errors import check_all
from wormtrack.gait import pressure_time_problem, time_grid
from wormtrack.schema import PRESSURE_COLUMNS, TIME

__all__ = ["LagEstimate", "estimate_pressure_lag", "lagged_interpolation", "rebuild_pressures"]

_MAX_MISFIT = 4.0
"""Largest misfit (mean square over the noise's) of a log taken as a first-order lag of a stepped reference."""
_RUN_WINDOW = 12
"""Intervals on each side of a candidate switch whose implied reference is averaged."""
_MIN_ROUNDING_LEVELS = 20
"""Fewest rounding steps a log's range spans for its smallest change to be taken as its rounding."""


@dataclass(frozen=True)
class LagEstimate:
    """A pressure's first-order lag as measured from its log.

    Attributes
    ----------
    tau_s : float or None
        Time constant, s; None where the log does not settle like a first-order lag.
    n_switches : int
        Reference switches found in the log.
    misfit : float
        Mean square of the samples' departure from the lag of a stepped reference over
        what their noise explains (about 1 for a first-order lag; NaN when not measured).
    noise_kpa : float
        Robust standard deviation of the samples' noise, kPa (from second differences),
        or, where larger, that of their rounding (step / sqrt(12)).
    reason : str or None
        Why the log is not taken as a lag (None when ``tau_s`` is measured).
    """

    tau_s: float | None
    n_switches: int
    misfit: float
    noise_kpa: float
    reason: str | None = None


def _value_problem(t: np.ndarray, p: np.ndarray, name: str) -> str | None:
    """What is wrong with one pressure's samples against their times, or None."""
    if p.shape != t.shape:
        return f"{name} must have one value per time, got shape {p.shape} for {t.shape}"
    return None if np.isfinite(p).all() else f"{name} has missing values"


def _check_samples(t: np.ndarray, p: np.ndarray, context: str) -> None:
    """Refuse, in one message, samples a public function here cannot fill."""
    check_all([pressure_time_problem(t), _value_problem(t, p, "`p_kpa`")], context=context)


def _noise_kpa(p: np.ndarray) -> float:
    """Robust noise of samples from second differences (white noise: var(d2) = 6 sigma^2), at least the
    rounding's: a log rounded to a step has second differences mostly exactly 0, yet each sample is off
    its curve by a uniform error of that step (standard deviation step / sqrt(12))."""
    if p.size < 4:
        return 0.0
    d2 = np.diff(p, 2)
    robust = float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))
    return max(robust, _rounding_step_kpa(p) / math.sqrt(12.0))


def _rounding_step_kpa(p: np.ndarray) -> float:
    """The step a log was rounded to (its smallest change, when every sample lies on that lattice and the range
    spans many steps), else 0: a log of a few levels (steps without lag) is not rounded, only coarse."""
    span = float(np.ptp(p))
    # Changes below a billionth of the range are the floats' own rounding, not the log's.
    changes = np.abs(np.diff(p))
    changes = changes[changes > 1e-9 * max(span, 1e-12)]
    if not changes.size:
        return 0.0
    step = float(changes.min())
    offsets = (p - p[0]) / step
    on_lattice = np.abs(offsets - np.round(offsets)).max() < 1e-3
    return step if on_lattice and span >= _MIN_ROUNDING_LEVELS * step else 0.0


def _implied_reference(p: np.ndarray, decay: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per interval ``y = p[i+1] - a p[i]`` and ``x = 1 - a``: a reference held over it is ``y / x``."""
    return p[1:] - decay * p[:-1], 1.0 - decay


def _window_reference(y: np.ndarray, x: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares reference over the ``window`` intervals before and after each interval (itself excluded)."""
    cxy, cxx = np.concatenate([[0.0], np.cumsum(x * y)]), np.concatenate([[0.0], np.cumsum(x * x)])
    n = y.size
    i = np.arange(n)
    lo, hi = np.maximum(i - window, 0), np.minimum(i + 1 + window, n)
    with np.errstate(invalid="ignore", divide="ignore"):
        before = (cxy[i] - cxy[lo]) / (cxx[i] - cxx[lo])
        after = (cxy[hi] - cxy[i + 1]) / (cxx[hi] - cxx[i + 1])
    return before, after


def _switch_intervals(y: np.ndarray, x: np.ndarray, noise_kpa: float, scale_kpa: float) -> np.ndarray:
    """Intervals holding a reference switch: local peaks of the level jump across them above the noise."""
    before, after = _window_reference(y, x, _RUN_WINDOW)
    size = np.abs(np.nan_to_num(after - before))
    # A level averaged over a window of intervals has a noise of about noise sqrt(2) / (x sqrt(window)).
    level_noise = noise_kpa * math.sqrt(2.0 / _RUN_WINDOW) / max(float(np.median(x)), 1e-12)
    threshold = max(8.0 * level_noise, 0.01 * scale_kpa, 1e-9)
    left = np.concatenate([[0.0], size[:-1]])
    right = np.concatenate([size[1:], [0.0]])
    return np.flatnonzero((size > threshold) & (size >= left) & (size > right))


def _runs(t: np.ndarray, p: np.ndarray, tau_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The switch intervals for a trial lag, the sample runs between them (first and last sample of each: a
    switch in interval i leaves samples up to i before it, from i + 1 after) and the decay over each interval."""
    decay = np.exp(-np.diff(t) / tau_s)
    y, x = _implied_reference(p, decay)
    switches = _switch_intervals(y, x, _noise_kpa(p), float(np.ptp(p)))
    return switches, np.concatenate([[0], switches + 1]), np.concatenate([switches, [t.size - 1]]), decay


def _lag_misfit(t: np.ndarray, p: np.ndarray, tau_s: float, noise_kpa: float,
                bic: bool = False) -> tuple[float, np.ndarray]:
    """Mean square misfit of the samples to the runs' settling curves for the lag ``tau_s``, over the noise's
    (corrected for the two quantities each run fits), or with ``bic`` the Bayesian information criterion of
    those curves (which a trial lag that makes many short runs cannot win by fitting each alone); the
    switches found."""
    switches, starts, ends, _ = _runs(t, p, tau_s)
    level, amplitude, t_start = _run_curves(t, p, starts, ends, tau_s)
    fitted = np.isfinite(level)
    if not fitted.any():
        return float("inf"), switches
    square, dof = 0.0, 0
    for j in np.flatnonzero(fitted):
        rows = slice(starts[j], ends[j] + 1)
        square += float(np.sum((p[rows] - level[j] - amplitude[j] * np.exp(-(t[rows] - t_start[j]) / tau_s)) ** 2))
        dof += ends[j] - starts[j] + 1 - 2
    # A floor for noise-free logs: a thousandth of a kPa is far below what matters to the force.
    misfit = square / max(dof, 1) / max(noise_kpa, 1e-3) ** 2
    if bic:
        n = p.size
        return n * math.log(max(square / n, 1e-12) + (1e-3) ** 2) + 2 * starts.size * math.log(n), switches
    return misfit, switches


def estimate_pressure_lag(t_s: np.ndarray, p_kpa: np.ndarray) -> LagEstimate:
    """Time constant of a pressure that follows a stepped reference through a first-order lag.

    For a trial ``tau`` every interval implies the reference that, held over it, takes
    one sample to the next; the switches are where those levels jump, and between them
    one settling curve per run must explain the samples. The ``tau`` whose runs do that
    best (by the information criterion: few runs, small misfit) is the lag. If even it
    leaves a misfit well beyond the samples' noise, or it lies at an edge of the trial
    grid (half the sampling step, 3 s; the log's lag may lie beyond), the log is not
    taken as a first-order lag of a stepped reference (``tau_s`` None, ``reason`` says why).

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times, s, increasing.
    p_kpa : ndarray (n,)
        Pressures, kPa.

    Returns
    -------
    LagEstimate

    Raises
    ------
    InputError
        Fewer than two samples, times not increasing, or values not finite.
    """
    t, p = np.asarray(t_s, dtype=float), np.asarray(p_kpa, dtype=float)
    _check_samples(t, p, "estimate_pressure_lag")
    noise = _noise_kpa(p)
    if p.size < 4 * _RUN_WINDOW:
        return LagEstimate(None, 0, float("nan"), noise, f"{p.size} samples, fewer than {4 * _RUN_WINDOW}")
    if np.ptp(p) <= 0:
        return LagEstimate(None, 0, float("nan"), noise, "constant pressure")
    h = float(np.median(np.diff(t)))
    taus = np.geomspace(h / 2, 3.0, 48)
    misfits = np.array([_lag_misfit(t, p, tau, noise, bic=True)[0] for tau in taus])
    best = int(np.argmin(misfits))
    # Refined between the grid's neighbours (the misfit is smooth in log tau there).
    from scipy.optimize import minimize_scalar

    bracket = (math.log(taus[max(best - 1, 0)]), math.log(taus[min(best + 1, taus.size - 1)]))
    fine = minimize_scalar(lambda log_tau: _lag_misfit(t, p, math.exp(log_tau), noise, bic=True)[0], bounds=bracket,
                           method="bounded", options={"xatol": 1e-5})
    tau = float(math.exp(fine.x)) if fine.fun <= misfits[best] else float(taus[best])
    misfit, switches = _lag_misfit(t, p, tau, noise)
    # At either edge of the grid the criterion may still fall beyond it: the lag is not bounded by the log.
    reason = (f"misfit {misfit:.3g} over the noise's, above {_MAX_MISFIT}" if misfit > _MAX_MISFIT
              else f"lag at the trial grid's lower edge (half the sampling step, {taus[0]:.3g} s)" if best == 0
              else f"lag at the trial grid's upper edge ({taus[-1]:.3g} s)" if best == taus.size - 1 else None)
    return LagEstimate(tau if reason is None else None, int(switches.size), misfit, noise, reason)


def _run_curves(t: np.ndarray, p: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                tau_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares ``p = level + amplitude exp(-(t - t_start) / tau)`` over each run's samples
    (``starts[k]..ends[k]``); NaN for runs of fewer than three samples."""
    level, amplitude = np.full(starts.size, np.nan), np.full(starts.size, np.nan)
    for k, (a, b) in enumerate(zip(starts, ends)):
        if b - a < 2:
            continue
        basis = np.column_stack([np.ones(b - a + 1), np.exp(-(t[a:b + 1] - t[a]) / tau_s)])
        (level[k], amplitude[k]), *_ = np.linalg.lstsq(basis, p[a:b + 1], rcond=None)
    return level, amplitude, t[starts]


def lagged_interpolation(t_s: np.ndarray, p_kpa: np.ndarray, grid_s: np.ndarray, tau_s: float) -> np.ndarray:
    """Pressure on ``grid_s`` from samples of a first-order lag ``tau_s`` of a stepped reference.

    The switches of the reference are found where the levels it must have had before
    and after an interval jump by more than the noise allows. Between two switches the
    pressure is one settling curve, ``level + amplitude exp(-t / tau)``, fitted to all
    the run's samples (a sensor's noise averages out over them; an exact log is met
    exactly), and the switch time is where the curves of the runs either side meet
    (within the interval that holds it). Runs of fewer than three samples are filled
    with the lag's exponential through each pair of samples. Outside the samples the
    end values are held.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times, s, increasing.
    p_kpa : ndarray (n,)
        Sampled pressures, kPa.
    grid_s : ndarray (m,)
        Times to fill, s.
    tau_s : float
        The lag's time constant, s (:func:`estimate_pressure_lag`).

    Returns
    -------
    ndarray (m,)

    Raises
    ------
    InputError
        Fewer than two samples, times not increasing, values not finite, or ``tau_s``
        not positive.
    """
    t, p, grid = (np.asarray(a, dtype=float) for a in (t_s, p_kpa, grid_s))
    _check_samples(t, p, "lagged_interpolation")
    check_all([None if np.isfinite(tau_s) and tau_s > 0 else f"`tau_s` must be positive, got {tau_s}"],
              context="lagged_interpolation")
    h = np.diff(t)
    switches, starts, ends, decay = _runs(t, p, tau_s)
    x = 1.0 - decay
    k = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
    s = np.clip(grid - t[k], 0.0, h[k])
    # The lag's exponential through both samples: p_i + (p_i+1 - p_i) (1 - exp(-s / tau)) / (1 - exp(-h / tau)).
    out = p[k] + (p[k + 1] - p[k]) * (1.0 - np.exp(-s / tau_s)) / x[k]
    level, amplitude, t_start = _run_curves(t, p, starts, ends, tau_s)
    # Where each run's curve takes over: the meeting point of two fitted curves within the switch interval.
    begin, finish = t[starts].copy(), t[ends].copy()
    begin[0], finish[-1] = -np.inf, np.inf
    for j, i in enumerate(switches):
        before, after = j, j + 1
        if not (np.isfinite(level[before]) and np.isfinite(level[after])):
            continue
        # Both curves as a + c exp(-(t - t_i) / tau): they meet at exp(-(t - t_i) / tau) = (a2 - a1) / (c1 - c2).
        c1 = amplitude[before] * math.exp(-(t[i] - t_start[before]) / tau_s)
        c2 = amplitude[after] * math.exp(-(t[i] - t_start[after]) / tau_s)
        with np.errstate(divide="ignore", invalid="ignore"):
            e = (level[after] - level[before]) / (c1 - c2)
        meet = t[i] - tau_s * math.log(min(max(e, decay[i]), 1.0)) if np.isfinite(e) and e > 0 else t[i + 1]
        finish[before], begin[after] = meet, meet
    for j in np.flatnonzero(np.isfinite(level)):
        rows = (grid >= max(begin[j], t[0])) & (grid <= min(finish[j], t[-1]))
        out[rows] = level[j] + amplitude[j] * np.exp(-(grid[rows] - t_start[j]) / tau_s)
    return out


def rebuild_pressures(table: pd.DataFrame, ts: float) -> tuple[pd.DataFrame, dict]:
    """A pressure log on a grid of step ``ts`` from its first sample, each pressure rebuilt as its lag makes it.

    Parameters
    ----------
    table : DataFrame
        ``t_s`` and :data:`~wormtrack.schema.PRESSURE_COLUMNS` (kPa); other columns
        (references) are interpolated linearly.
    ts : float
        Step of the grid, s.

    Returns
    -------
    DataFrame, dict
        The pressures on the grid (``t_s`` as in ``table``), and per pressure how it
        was filled: ``{"column": {"interpolation": "lag" | "linear", "tau_s": ...,
        "n_switches": ..., "misfit": ..., "noise_kpa": ..., "reason": ...}}``
        (:class:`LagEstimate`).

    Raises
    ------
    InputError
        Fewer than two samples, times not increasing, or values not finite (the checks
        of :func:`~wormtrack.gait.pressure_inputs`, made before the grid is built).
    """
    t = table[TIME].to_numpy(dtype=float)
    check_all([pressure_time_problem(t)] + [_value_problem(t, table[c].to_numpy(dtype=float), f"column {c!r}")
                                    for c in PRESSURE_COLUMNS if c in table.columns], context="rebuild_pressures")
    grid = t[0] + time_grid(t[-1] - t[0], ts)
    out = pd.DataFrame({TIME: grid})
    how: dict[str, dict] = {}
    for column in table.columns:
        if column == TIME:
            continue
        values = table[column].to_numpy(dtype=float)
        if column not in PRESSURE_COLUMNS:
            out[column] = np.interp(grid, t, values)
            continue
        lag = estimate_pressure_lag(t, values)
        if lag.tau_s is None:
            out[column] = np.interp(grid, t, values)
        else:
            out[column] = lagged_interpolation(t, values, grid, lag.tau_s)
        how[column] = {"interpolation": "linear" if lag.tau_s is None else "lag", "tau_s": lag.tau_s,
                       "n_switches": lag.n_switches, "misfit": lag.misfit, "noise_kpa": lag.noise_kpa,
                       "reason": lag.reason}
    return out, how
