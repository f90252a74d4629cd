"""The fit's uncertainty: covariance at the optimum, response surface, the identifiability rule.

Everything here works in the log-parameter coordinates the fit searches (the
parameters' logarithms, then the time and extension offsets).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from wormtrack.fit.noise import ResidualBlocks, correlated_middle, estimate_residual_noise
from wormtrack.fit.options import FitOptions

CHI2_95_1DOF = 3.841458820694124
"""The 95 % quantile of chi-square with one degree of freedom."""


def loss_rho(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """rho(z) and rho'(z) of scipy's robust losses, z = (r / f_scale)^2."""
    if loss == "linear":
        return z, np.ones_like(z)
    if loss == "soft_l1":
        s = np.sqrt(1.0 + z)
        return 2.0 * (s - 1.0), 1.0 / s
    if loss == "huber":
        big = z > 1.0
        root = np.sqrt(np.where(big, z, 1.0))
        return np.where(big, 2.0 * root - 1.0, z), np.where(big, 1.0 / root, 1.0)
    return np.log1p(z), 1.0 / (1.0 + z)  # cauchy


def uncertainty(res: np.ndarray, jac: np.ndarray, valid: np.ndarray, cluster: np.ndarray, loss: str,
                f_scale: float, blocks: ResidualBlocks | None = None) -> dict[str, Any]:
    """Robust Gauss-Newton covariance, widened where a sandwich clustered by segment, or one for residuals
    correlated over frames (``blocks`` given: :mod:`~wormtrack.fit.noise`), is larger.

    Returns ``sigma`` (the largest), ``sigma_white`` (Gauss-Newton), ``sigma_cluster``, ``sigma_correlated``
    (with ``blocks``; else the white one), ``corr``, ``cov`` (Gauss-Newton), ``s2``, ``undefined`` and
    ``noise`` (:class:`~wormtrack.fit.noise.ResidualNoise`, or None).
    """
    r, j = res[valid], jac[valid]
    _, weight = loss_rho((r / f_scale) ** 2, loss)
    m, p = j.shape
    s2 = float(np.sum(weight * r * r) / max(m - p, 1))
    hessian = j.T @ (weight[:, None] * j)
    norms = np.sqrt(np.diag(hessian))
    norms = np.where(norms > 0, norms, 1.0)
    # Scaled to unit diagonal so that the null-space test does not depend on units.
    eigval, eigvec = np.linalg.eigh(hessian / np.outer(norms, norms))
    null = eigval <= max(eigval.max(), 0.0) * 1e-9
    inv = (eigvec[:, ~null] / eigval[~null]) @ eigvec[:, ~null].T
    bread = inv / np.outer(norms, norms)
    cov = s2 * bread
    undefined = (np.abs(eigvec[:, null]) > 1e-3).any(axis=1) if null.any() else np.zeros(p, dtype=bool)
    # Errors correlated within a segment (a tracker's, a misplaced start) are not independent samples.
    seg = cluster[valid]
    n_clusters = int(seg.max()) + 1
    scores = np.zeros((n_clusters, p))
    np.add.at(scores, seg, (weight * r)[:, None] * j)
    sandwich = bread @ (scores.T @ scores) @ bread
    if n_clusters > 1:
        sandwich *= n_clusters / (n_clusters - 1)
    noise = None
    var_correlated = np.diag(cov)
    if blocks is not None:
        sub = ResidualBlocks(blocks.series[valid], blocks.segment[valid], blocks.frame[valid])
        everything = np.ones(m, dtype=bool)
        noise = estimate_residual_noise(r, weight, everything, sub, p)
        var_correlated = np.diag(bread @ (s2 * correlated_middle(j, weight, everything, sub, noise)) @ bread)

    def root(var: np.ndarray) -> np.ndarray:
        out = np.sqrt(np.maximum(var, 0.0))
        out[undefined] = np.inf
        return out

    sigma_white, sigma_cluster, sigma_correlated = root(np.diag(cov)), root(np.diag(sandwich)), root(var_correlated)
    sigma = np.maximum(np.maximum(sigma_white, sigma_cluster), sigma_correlated)
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = np.clip(cov / np.outer(d, d), -1.0, 1.0)
    corr[undefined, :] = np.nan
    corr[:, undefined] = np.nan
    np.fill_diagonal(corr, 1.0)
    return {"sigma": sigma, "sigma_white": sigma_white, "sigma_cluster": sigma_cluster,
            "sigma_correlated": sigma_correlated, "corr": corr, "s2": s2, "cov": cov, "undefined": undefined,
            "noise": noise}


def why_not_identifiable(j: int, free: tuple[str, ...], values: Mapping[str, float],
                          ci95: Mapping[str, tuple[float, float]], sigma_log: float, log_bounds: tuple[float, float],
                          log_ci: tuple[float, float], corr: np.ndarray, fits: bool, options: FitOptions) -> str:
    """Why parameter ``j`` is not identifiable, or "" if it is (the rule of :attr:`FitResult.identifiable`)."""
    name = free[j]
    if not fits:
        return "the model does not explain the data"
    if not np.isfinite(sigma_log):
        return "the data do not constrain it (flat direction of the cost)"
    if log_ci[0] <= log_bounds[0] + 1e-9 or log_ci[1] >= log_bounds[1] - 1e-9:
        return "its interval reaches a search bound"
    value, (low, high) = values[name], ci95[name]
    rel = max(high - value, value - low) / value
    limit = options.rel_ci_limit(name)
    if not rel <= limit:
        return f"95 % interval -{100 * (1 - low / value):.1f} %/+{100 * (high / value - 1):.1f} %, wider than " \
               f"+-{100 * limit:g} %"
    row = np.where(np.arange(len(free)) == j, 0.0, np.abs(np.nan_to_num(corr[j], nan=0.0)))
    if row.size and row.max() > options.max_abs_correlation:
        other = int(np.argmax(row))
        return f"correlation {corr[j, other]:+.3f} with {free[other]}: the data pin down a combination; fix one"
    return ""


TOOTH_CAP_CHI2 = 100.0
"""Deepest tooth of a rugged chi-square scan counted as ambiguity (:func:`envelope_range`): a point
that far (about 10 sigma) above the floor is a stick/slip sequence the data refute, and far from the
optimum a robust loss bends the cost over (concave), which is no tooth either."""


def _lower_hull(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices (in ``x`` order) of the lower convex hull of points ``(x, y)``, ``x`` sorted."""
    hull: list[int] = []
    for i in range(x.size):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            # b lies on or above the chord from a to i: not on the lower hull.
            if (y[b] - y[a]) * (x[i] - x[a]) >= (y[i] - y[a]) * (x[b] - x[a]):
                hull.pop()
            else:
                break
        hull.append(i)
    return np.array(hull, dtype=int)


def envelope_range(grid: np.ndarray, chi2: np.ndarray, threshold: float) -> tuple[float, float, float] | None:
    """Where a rugged one-dimensional chi-square scan cannot be told from its best: ``(low, high, depth)``.

    A cost cut by stick/slip events is a floor with teeth: which tooth is lowest is a
    matter of the noise (and a scan with the other parameters held sits on a tooth
    where their profile would not), so a likelihood-ratio threshold read off the teeth
    is too strict. The floor is the scan's lower convex hull; the range is that of the
    points whose floor lies within ``threshold + depth``, ``depth`` the highest the scan
    rises above its floor within that range (the largest such consistent depth up to
    :data:`TOOTH_CAP_CHI2`). For a smooth, convex scan depth is 0 and this is the
    likelihood-ratio range of the scan.

    Parameters
    ----------
    grid : ndarray (n,)
        Scan coordinates (any order).
    chi2 : ndarray (n,)
        Chi-square at them (non-finite points are left out).
    threshold : float
        The likelihood-ratio level (the best chi-square plus the quantile).

    Returns
    -------
    tuple or None
        None when fewer than two points are finite or none lies within the threshold.
    """
    ok = np.isfinite(chi2) & np.isfinite(grid)
    order = np.argsort(grid[ok], kind="stable")
    x, y = grid[ok][order], chi2[ok][order]
    # Two scans may share a point (a clipped bound): two costs at one x would read as a tooth.
    x, repeated = np.unique(x, return_inverse=True)
    y_at = np.full(x.size, np.inf)
    np.minimum.at(y_at, repeated, y)
    y = y_at
    if x.size < 2:
        return None
    hull = _lower_hull(x, y)
    floor = np.interp(x, x[hull], y[hull])
    excess = y - floor
    if not (floor <= threshold).any():
        return None
    depth = TOOTH_CAP_CHI2
    for _ in range(x.size):  # the range shrinks with the depth, the depth with the range: at most n steps
        smaller = float(excess[floor <= threshold + depth].max())
        if smaller >= depth:
            break
        depth = smaller
    inside = x[floor <= threshold + depth]
    return float(inside.min()), float(inside.max()), depth


def _quadratic_features(u: np.ndarray) -> np.ndarray:
    n, d = u.shape
    iu, ju = np.triu_indices(d)
    return np.hstack([np.ones((n, 1)), u, u[:, iu] * u[:, ju]])


def response_surface(chi2_of, z_best: np.ndarray, chi2_best: float, cov0: np.ndarray, floor_sd: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray, n_points: int, rounds: int, seed: int) -> dict[str, Any]:
    """Fit a quadratic to chi-square values sampled around the optimum.

    Points are drawn from a normal distribution with the current covariance
    (inflated by 1.5² and floored at ``floor_sd``, the ruggedness scale), a full
    quadratic is fitted by least squares in whitened coordinates, and its
    minimum and curvature give the next centre and covariance (cov = 2 A⁻¹).
    Directions without positive curvature get infinite variance.
    """
    rng = np.random.default_rng(seed)
    d = z_best.size
    centre, cov = z_best.copy(), cov0.copy()
    result: dict[str, Any] = {"centre": z_best.copy(), "cov": None, "flat": np.zeros(d, dtype=bool)}
    for _ in range(rounds):
        finite = np.where(np.isfinite(np.diag(cov)), np.diag(cov), 0.0)
        sample_cov = np.where(np.isfinite(cov), cov, 0.0) * 2.25
        sample_cov[np.diag_indices(d)] = np.maximum(finite * 2.25, floor_sd**2)
        # Wide directions (flat or unbounded) are sampled over at most the box.
        sample_cov[np.diag_indices(d)] = np.minimum(np.diag(sample_cov), ((hi - lo) / 4) ** 2)
        try:
            chol = np.linalg.cholesky(sample_cov + np.eye(d) * 1e-18)
        except np.linalg.LinAlgError:
            chol = np.diag(np.sqrt(np.diag(sample_cov)))
        u = rng.standard_normal((n_points, d))
        z = np.clip(centre + u @ chol.T, lo, hi)
        u = np.linalg.solve(chol, (z - centre).T).T
        y = chi2_of(list(z))
        keep = np.isfinite(y) & (y < chi2_best + 50.0 + 10 * d)  # far outliers (rejected models) distort the fit
        if keep.sum() < _quadratic_features(u[:1]).shape[1] + d:
            break
        features = _quadratic_features(u[keep])
        coef, *_ = np.linalg.lstsq(features, y[keep], rcond=None)
        g = coef[1:1 + d]
        a = np.zeros((d, d))
        iu, ju = np.triu_indices(d)
        a[iu, ju] = coef[1 + d:]
        a = a + a.T  # diagonal doubled: 1/2 a_ii u_i^2 has coefficient a_ii / 2
        eigval, eigvec = np.linalg.eigh(a)
        positive = eigval > 1e-9 * max(abs(eigval).max(), 1e-300)
        inv = (eigvec[:, positive] / eigval[positive]) @ eigvec[:, positive].T
        flat = (np.abs(eigvec[:, ~positive]) > 1e-3).any(axis=1) if (~positive).any() else np.zeros(d, dtype=bool)
        cov_u = 2.0 * inv
        step_u = -inv @ g
        # Move the centre to the quadratic's minimum, but not beyond the sampled region.
        norm = np.linalg.norm(step_u)
        if norm > 2.0:
            step_u *= 2.0 / norm
        centre = np.clip(centre + chol @ step_u, lo, hi)
        cov = chol @ cov_u @ chol.T
        cov[flat, :] = np.inf
        cov[:, flat] = np.inf
        result = {"centre": centre.copy(), "cov": cov.copy(), "flat": flat}
    return result
