"""Rests: the moments when both casings stand still, where the fit cuts the record.

A rest is a known state of the model (measured positions, zero velocities), so a
simulation can start there without carrying errors over from earlier strides.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from wormtrack.schema import POSITION_COLUMNS, REST_COLUMNS, require_columns

__all__ = ["REST_COLUMNS", "find_rests", "windowed_slope", "noise_from_differences"]



def windowed_slope(t: np.ndarray, x: np.ndarray, width: int) -> np.ndarray:
    """Least-squares slope of ``x(t)`` over a centred window of ``width`` samples, NaN-aware.

    Returns NaN where fewer than about half the window's samples are valid.

    Parameters
    ----------
    t : ndarray (n,)
        Times, s.
    x : ndarray (n,)
        Values, NaN allowed.
    width : int
        Samples in the window (odd).
    """
    valid = np.isfinite(x).astype(float)
    xx = np.where(valid > 0, x, 0.0)
    tt = np.where(valid > 0, t - t[0], 0.0)

    def conv(a: np.ndarray) -> np.ndarray:
        return np.convolve(a, np.ones(width), mode="same")

    s0, s1, s2 = conv(valid), conv(tt), conv(tt * tt)
    sx, stx = conv(xx), conv(tt * xx)
    den = s0 * s2 - s1 * s1
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (s0 * stx - s1 * sx) / den
    slope[(s0 < max(3, width // 2 + 1)) | ~(den > 0)] = np.nan
    return slope


def noise_from_differences(x: np.ndarray) -> float:
    """Robust noise standard deviation from second differences (white noise: var(d2) = 6 σ²).

    Parameters
    ----------
    x : ndarray (n,)
        Evenly sampled values, NaN allowed; NaN if fewer than 5 differences are valid.
    """
    d2 = np.diff(x, 2)
    d2 = d2[np.isfinite(d2)]
    if d2.size < 5:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _robust_mean(values: np.ndarray, sigma: float) -> float:
    """Mean after dropping points more than 4 σ from the median (more efficient than the median)."""
    values = values[np.isfinite(values)]
    centre = float(np.median(values))
    if sigma > 0:
        values = values[np.abs(values - centre) <= 4 * sigma]
    return float(values.mean()) if values.size else centre


def find_rests(
    trajectory: pd.DataFrame,
    *,
    window_s: float = 0.2,
    min_rest_s: float = 0.2,
    speed_m_s: float | None = None,
) -> tuple[pd.DataFrame, float]:
    """Moments when both casings are at rest: the cuts of the multiple shooting.

    A frame is at rest when the least-squares speed of both casings over a window
    of ``window_s`` centred on it is below ``speed_m_s``; runs of such frames at
    least ``min_rest_s`` long are rests.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` (NaN allowed), times increasing.
    window_s, min_rest_s : float
        Speed window and shortest rest, s.
    speed_m_s : float, optional
        Rest threshold; default four standard deviations of the windowed speed
        of pure noise (noise from the second differences), at least 1 mm/s.

    Returns
    -------
    rests : DataFrame
        ``first, last`` (row indices, inclusive), ``t_first_s, t_last_s``,
        ``back_x_m, front_x_m`` (outlier-trimmed means over the rest), ``n_valid``.
    noise_sigma_m : float
        Position noise estimated from the scatter inside the rests (NaN if none).

    Examples
    --------
    >>> import pandas as pd
    >>> t = np.arange(90) / 30
    >>> x = np.where(t < 1.5, 0.0, 0.01)  # one jump at 1.5 s
    >>> rests, _ = find_rests(pd.DataFrame({"t_s": t, "back_x_m": x, "front_x_m": x}))
    >>> len(rests)
    2
    """
    require_columns(trajectory, POSITION_COLUMNS, context="find_rests: the trajectory")
    t = trajectory["t_s"].to_numpy(dtype=float)
    back = trajectory["back_x_m"].to_numpy(dtype=float)
    front = trajectory["front_x_m"].to_numpy(dtype=float)
    if t.size < 3:
        return pd.DataFrame(columns=list(REST_COLUMNS)), float("nan")
    dt = float(np.median(np.diff(t)))
    width = max(3, int(round(window_s / dt)) | 1)
    sigma = float(np.nanmedian([noise_from_differences(back), noise_from_differences(front)]))
    sigma = 0.0 if not np.isfinite(sigma) else sigma
    if speed_m_s is None:
        slope_sd = sigma * math.sqrt(12.0 / (width * (width * width - 1.0))) / dt
        speed_m_s = max(4.0 * slope_sd, 1e-3)
    with np.errstate(invalid="ignore"):
        rest = (np.abs(windowed_slope(t, back, width)) < speed_m_s) & (np.abs(windowed_slope(t, front, width)) < speed_m_s)
    rows, deviations = [], []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rest.astype(int), [0]])))
    for first, stop in zip(edges[::2], edges[1::2]):
        last = stop - 1
        if t[last] - t[first] + dt < min_rest_s - 1e-9:
            continue
        b, f = back[first:stop], front[first:stop]
        n_valid = int(np.sum(np.isfinite(b) & np.isfinite(f)))
        if n_valid < 3:
            continue
        deviations.append(np.concatenate([b - np.nanmedian(b), f - np.nanmedian(f)]))
        rows.append((int(first), int(last), t[first], t[last], _robust_mean(b, sigma), _robust_mean(f, sigma), n_valid))
    table = pd.DataFrame(rows, columns=list(REST_COLUMNS))
    noise = float("nan")
    if deviations:
        dev = np.concatenate(deviations)
        dev = dev[np.isfinite(dev)]
        if dev.size:
            noise = float(1.4826 * np.median(np.abs(dev)))
    return table, noise
