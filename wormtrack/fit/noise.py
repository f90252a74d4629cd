"""The noise of a fit's residuals, with its correlation over frames, and what it does to the covariance.

A tracker's position errors are not independent from frame to frame: the same blur,
the same edge pixels, the same lighting persist over several frames, and a model that
is a little off (a rendered or real robot against the lumped model) leaves residuals
that are smooth in time. Treated as white, ``n`` such residuals count as ``n``
independent measurements and the intervals shrink with ``sqrt(n)`` far below what the
data support. Here each casing's residuals within one segment of the multiple
shooting form one time series; their autocorrelation function is estimated, pooled
over segments, per casing, and the covariance of the estimates becomes the sandwich
``bread (Jᵀ W½ s² R W½ J) bread`` with ``R`` the correlation matrix of the residuals
(block-diagonal: one block per casing and segment) instead of ``s² bread``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ResidualBlocks", "ResidualNoise", "estimate_residual_noise", "correlated_middle"]

SERIES_NAMES = ("back", "front")
"""The residual series: each casing's positions."""


@dataclass(frozen=True)
class ResidualBlocks:
    """Which residuals form one time series: one casing within one segment, by frame.

    Attributes
    ----------
    series : ndarray of int (m,)
        Series of each residual: 0 the back casing, 1 the front casing, -1 none (a
        prior row, taken as independent of everything else).
    segment : ndarray of int (m,)
        Segment of each residual (blocks do not cross segments: each starts from its
        own fitted rest).
    frame : ndarray of int (m,)
        Frame index of each residual, for the lags between them.
    """

    series: np.ndarray
    segment: np.ndarray
    frame: np.ndarray

    def blocks(self, valid: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """``(series, rows)`` of every block, rows in frame order, valid residuals only."""
        out = []
        rows_in_series = np.flatnonzero((self.series >= 0) & valid)
        keys = self.series[rows_in_series] * (int(self.segment.max()) + 1) + self.segment[rows_in_series]
        order = np.lexsort((self.frame[rows_in_series], keys))
        rows_sorted, keys_sorted = rows_in_series[order], keys[order]
        for chunk in np.split(rows_sorted, np.flatnonzero(np.diff(keys_sorted)) + 1):
            if chunk.size:
                out.append((int(self.series[chunk[0]]), chunk))
        return out


@dataclass(frozen=True)
class ResidualNoise:
    """The noise of a fit's residuals: its size and its correlation over frames.

    Attributes
    ----------
    sigma_m : float
        Standard deviation of the (robust-loss weighted) residuals, m, corrected for
        the quantities fitted.
    autocorrelation : ndarray (2, L + 1)
        Autocorrelation of each casing's residuals at lags 0..L frames (row 0 the back
        casing, row 1 the front), pooled over segments; zero from the first lag at which
        it is no longer distinguishable from zero (below 2 / sqrt(pairs)) on, it decays
        geometrically at the lag-1 rate, as an AR(1) process would.
    rho : tuple of float
        Lag-1 autocorrelation of the back and front casings' residuals (an AR(1)
        model's coefficient).
    n_samples : tuple of int
        Valid residuals of each casing.
    n_effective : tuple of float
        Independent samples they are worth for a mean, ``n / (1 + 2 sum_k rho_k)``
        (for AR(1) noise ``n (1 - rho) / (1 + rho)``).
    """

    sigma_m: float
    autocorrelation: np.ndarray
    rho: tuple[float, float]
    n_samples: tuple[int, int]
    n_effective: tuple[float, float]

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {"sigma_m": self.sigma_m, "rho": list(self.rho), "n_samples": list(self.n_samples),
                "n_effective": list(self.n_effective),
                "autocorrelation": {name: [float(v) for v in row] for name, row in
                                    zip(SERIES_NAMES, self.autocorrelation)}}


def _lag_products(u: np.ndarray, frames: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Sums of ``u[i] u[j]`` and pair counts over frame lags ``0..max_lag`` within one block."""
    span = int(frames[-1] - frames[0]) + 1
    dense = np.full(span, np.nan)
    dense[frames - frames[0]] = u
    sums, pairs = np.zeros(max_lag + 1), np.zeros(max_lag + 1)
    for lag in range(min(max_lag, span - 1) + 1):
        prod = dense[:span - lag] * dense[lag:]
        ok = np.isfinite(prod)
        sums[lag], pairs[lag] = prod[ok].sum(), ok.sum()
    return sums, pairs


def estimate_residual_noise(res: np.ndarray, weight: np.ndarray, valid: np.ndarray, blocks: ResidualBlocks,
                            n_fitted: int, *, max_lag: int = 90) -> ResidualNoise:
    """Size and autocorrelation of a fit's residuals, per casing, pooled over segments.

    Parameters
    ----------
    res : ndarray (m,)
        Residuals, m.
    weight : ndarray (m,)
        Robust-loss weights ``rho'`` of the residuals (1 for least squares): the
        series analysed is ``sqrt(weight) res``, whose mean square the covariance uses.
    valid : ndarray of bool (m,)
        Residuals that are measurements.
    blocks : ResidualBlocks
        Series, segment and frame of each residual.
    n_fitted : int
        Quantities fitted (for the degrees of freedom of ``sigma_m``).
    max_lag : int
        Longest lag examined, frames.

    Returns
    -------
    ResidualNoise
    """
    u = np.sqrt(weight) * res
    m = int(valid.sum())
    sigma = math.sqrt(float(np.sum(u[valid] ** 2)) / max(m - n_fitted, 1))
    sums, pairs = np.zeros((2, max_lag + 1)), np.zeros((2, max_lag + 1))
    for series, rows in blocks.blocks(valid):
        s, p = _lag_products(u[rows], blocks.frame[rows], max_lag)
        sums[series] += s
        pairs[series] += p
    acf = np.zeros((2, max_lag + 1))
    rho, n_samples, n_effective = [], [], []
    for series in range(2):
        n = int(pairs[series, 0])
        n_samples.append(n)
        if n < 3 or sums[series, 0] <= 0:
            acf[series, 0] = 1.0
            rho.append(0.0)
            n_effective.append(float(n))
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            row = np.where(pairs[series] > 0, sums[series] / pairs[series], 0.0) / (sums[series, 0] / n)
        # Beyond the first lag the data cannot tell from zero the estimate is noise; the correlation does not
        # stop there, though (cutting it would shrink the intervals): it goes on decaying as an AR(1) would.
        significant = row > 2.0 / np.sqrt(np.maximum(pairs[series], 1.0))
        significant[0] = True
        cut = int(np.argmin(significant)) if not significant.all() else row.size
        decay = min(max(float(row[1]), 0.0), 0.99) if cut > 1 else 0.0
        row[cut:] = row[cut - 1] * decay ** np.arange(1, row.size - cut + 1)
        acf[series] = row
        rho.append(float(row[1]) if row.size > 1 else 0.0)
        n_effective.append(float(n / max(1.0 + 2.0 * row[1:].sum(), 1.0)))
    return ResidualNoise(sigma, acf, (rho[0], rho[1]), (n_samples[0], n_samples[1]),
                         (n_effective[0], n_effective[1]))


def correlated_middle(jac: np.ndarray, weight: np.ndarray, valid: np.ndarray, blocks: ResidualBlocks,
                      noise: ResidualNoise) -> np.ndarray:
    """The sandwich's middle ``Jᵀ W½ R W½ J`` for residuals correlated as ``noise`` says (in units of s²).

    With no correlation (``R = I``) it is the Gauss-Newton ``Jᵀ W J``, so that
    ``bread @ (s² middle) @ bread`` is then the usual ``s² (Jᵀ W J)⁻¹``.

    Parameters
    ----------
    jac : ndarray (m, p)
        Jacobian of the residuals.
    weight : ndarray (m,)
        Robust-loss weights of the residuals.
    valid : ndarray of bool (m,)
        Residuals that are measurements (others do not count).
    blocks : ResidualBlocks
        Series, segment and frame of each residual; rows outside every series are
        independent.
    noise : ResidualNoise
        The residuals' autocorrelation (:func:`estimate_residual_noise`).

    Returns
    -------
    ndarray (p, p)
    """
    scaled = np.sqrt(weight)[:, None] * jac
    alone = valid & (blocks.series < 0)
    middle = scaled[alone].T @ scaled[alone]
    max_lag = noise.autocorrelation.shape[1] - 1
    for series, rows in blocks.blocks(valid):
        acf = noise.autocorrelation[series]
        frames = blocks.frame[rows]
        lags = np.abs(frames[:, None] - frames[None, :])
        corr = np.where(lags <= max_lag, acf[np.minimum(lags, max_lag)], 0.0)
        # A truncated autocorrelation need not be a valid correlation matrix: then its nearest one (PSD).
        try:
            np.linalg.cholesky(corr)
        except np.linalg.LinAlgError:
            eigval, eigvec = np.linalg.eigh(corr)
            corr = (eigvec * np.maximum(eigval, 0.0)) @ eigvec.T
        block = scaled[rows]
        middle += block.T @ corr @ block
    return middle
