"""Optimisers that exploit batched evaluation: Latin hypercube, CMA-ES, cost scans.

Each takes ``cost_of(points) -> costs`` evaluated for a whole batch of points at
once, which is how the simulator is fastest.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np
from scipy.stats import qmc

__all__ = ["latin_hypercube", "cma_es", "cost_scans"]

BatchCost = Callable[[Sequence[np.ndarray]], np.ndarray]


def latin_hypercube(lo: np.ndarray, hi: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` points of a Latin hypercube in the box ``[lo, hi]``, shape (n, d).

    Parameters
    ----------
    lo, hi : ndarray (d,)
        Corners of the box.
    n : int
        Points.
    seed : int
        Seed of the sampler.
    """
    if n == 0:
        return np.empty((0, lo.size))
    return lo + qmc.LatinHypercube(d=lo.size, seed=seed).random(n) * (hi - lo)


def cma_es(cost_of: BatchCost, z0: np.ndarray, scale: np.ndarray, lo: np.ndarray, hi: np.ndarray, *,
           population: int = 24, generations: int = 60, sigma0: float = 0.1, tol: float = 0.002,
           stall_generations: int = 0, stall_cost: float = 0.0,
           seed: int = 0) -> tuple[np.ndarray, float, list[tuple[np.ndarray, np.ndarray]]]:
    """Minimise ``cost_of`` with CMA-ES from ``z0``.

    The (mu/mu_w, lambda) CMA-ES with cumulative step-size adaptation of Hansen's
    tutorial, in coordinates ``(z - z0) / scale``; candidates outside ``[lo, hi]``
    are clipped for evaluation. It copes with the discontinuities that stick/slip
    events put in the cost, where a gradient method stops at the first step.

    Parameters
    ----------
    cost_of : callable
        ``cost_of(points) -> costs`` for a batch of points.
    z0 : ndarray (d,)
        Start, and the centre of the search coordinates.
    scale : ndarray (d,)
        Scale of each coordinate (a step of ``sigma`` moves ``sigma * scale``).
    lo, hi : ndarray (d,)
        Bounds; candidates are clipped to them.
    population : int
        Candidates per generation (at least 4).
    generations : int
        Most generations.
    sigma0 : float
        First step, in scaled coordinates.
    tol : float
        The search stops when its step falls below this.
    stall_generations, stall_cost : int, float
        The search also stops when the best cost of its candidates has fallen by less
        than ``stall_cost`` over the last ``stall_generations`` generations (0: never).
    seed : int
        Seed of the candidates.

    Returns
    -------
    z_best, cost_best, history
        The best point evaluated, its cost and every (points, costs) generation.

    References
    ----------
    N. Hansen, "The CMA evolution strategy: a tutorial", arXiv:1604.00772 (2016).
    """
    n = z0.size
    lam = max(4, int(population))
    mu = lam // 2
    weights = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    weights /= weights.sum()
    mu_eff = 1.0 / np.sum(weights**2)
    c_sigma = (mu_eff + 2) / (n + mu_eff + 5)
    d_sigma = 1 + 2 * max(0.0, math.sqrt((mu_eff - 1) / (n + 1)) - 1) + c_sigma
    c_c = (4 + mu_eff / n) / (n + 4 + 2 * mu_eff / n)
    c_1 = 2 / ((n + 1.3) ** 2 + mu_eff)
    c_mu = min(1 - c_1, 2 * (mu_eff - 2 + 1 / mu_eff) / ((n + 2) ** 2 + mu_eff))
    chi_n = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
    rng = np.random.default_rng(seed)
    u_lo, u_hi = (lo - z0) / scale, (hi - z0) / scale
    mean = np.zeros(n)
    sigma = float(sigma0)
    cov = np.eye(n)
    p_sigma, p_c = np.zeros(n), np.zeros(n)
    best_u, best_cost = mean.copy(), float(cost_of([z0.copy()])[0])
    history: list[tuple[np.ndarray, np.ndarray]] = []
    best_so_far: list[float] = []  # the best cost of the candidates up to each generation, for the stall rule
    for generation in range(int(generations)):
        eigval, eigvec = np.linalg.eigh(cov)
        d = np.sqrt(np.maximum(eigval, 1e-20))
        y = (rng.standard_normal((lam, n)) * d) @ eigvec.T
        u = np.clip(mean + sigma * y, u_lo, u_hi)
        y = (u - mean) / sigma  # the clipped steps are the ones taken
        points = z0 + u * scale
        costs = np.asarray(cost_of(list(points)), dtype=float)
        history.append((points, costs))
        order = np.argsort(costs)
        if costs[order[0]] < best_cost:
            best_cost, best_u = float(costs[order[0]]), u[order[0]].copy()
        y_w = weights @ y[order[:mu]]
        mean = mean + sigma * y_w
        inv_sqrt = (eigvec / d) @ eigvec.T
        p_sigma = (1 - c_sigma) * p_sigma + math.sqrt(c_sigma * (2 - c_sigma) * mu_eff) * (inv_sqrt @ y_w)
        h_sigma = float(np.linalg.norm(p_sigma) / math.sqrt(1 - (1 - c_sigma) ** (2 * (generation + 1)))
                        < (1.4 + 2 / (n + 1)) * chi_n)
        p_c = (1 - c_c) * p_c + h_sigma * math.sqrt(c_c * (2 - c_c) * mu_eff) * y_w
        elite = y[order[:mu]]
        cov = ((1 - c_1 - c_mu) * cov + c_1 * (np.outer(p_c, p_c) + (1 - h_sigma) * c_c * (2 - c_c) * cov)
               + c_mu * (elite.T * weights) @ elite)
        cov = 0.5 * (cov + cov.T)
        sigma *= math.exp(min(1.0, (c_sigma / d_sigma) * (np.linalg.norm(p_sigma) / chi_n - 1)))
        if sigma * math.sqrt(max(np.linalg.eigvalsh(cov).max(), 0.0)) < tol:
            break
        # The candidates' own best, not the start's: a restart with a wide step spends generations above
        # its start before it converges, to the same basin or a better one.
        best_so_far.append(min(best_so_far[-1], float(costs[order[0]])) if best_so_far else float(costs[order[0]]))
        if 0 < stall_generations < len(best_so_far) and best_so_far[-1 - stall_generations] - best_so_far[-1] < stall_cost:
            break
    return z0 + best_u * scale, best_cost, history


def cost_scans(cost_of: BatchCost, z: np.ndarray, lo: np.ndarray, hi: np.ndarray, half_widths: np.ndarray,
               n_points: int) -> tuple[dict[int, tuple[np.ndarray, np.ndarray]], float, np.ndarray | None]:
    """One-dimensional cost scans through ``z`` along each coordinate, in one batch.

    Returns ``({coordinate: (grid, costs)}, cost at z, better point or None)``.

    Parameters
    ----------
    cost_of : callable
        ``cost_of(points) -> costs`` for a batch of points.
    z : ndarray (d,)
        The point scanned through.
    lo, hi : ndarray (d,)
        Bounds of each scan.
    half_widths : ndarray (d,)
        Half-length of each scan.
    n_points : int
        Points of each scan.
    """
    points, owners, grids = [], [], {}
    for j in range(z.size):
        grid = np.linspace(max(z[j] - half_widths[j], lo[j]), min(z[j] + half_widths[j], hi[j]), n_points)
        grids[j] = grid
        for g in grid:
            p = z.copy()
            p[j] = g
            points.append(p)
            owners.append(j)
    points.append(z.copy())
    costs = np.asarray(cost_of(points), dtype=float)
    base = float(costs[-1])
    owners_arr = np.array(owners)
    scans = {j: (grids[j], costs[:-1][owners_arr == j]) for j in grids}
    i = int(np.argmin(costs[:-1]))
    better = points[i] if costs[i] < base - 1e-12 * abs(base) else None
    return scans, base, better
