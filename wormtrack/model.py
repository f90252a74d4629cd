"""The lumped model of the robot: two blocks, a spring-damper actuator, switched friction.

Back block m1 at x1 and front block m2 at x2 (displacements from rest, +x forward,
i.e. from the back casing towards the front one), joined by a massless spring k and
damper c with a pair of equal and opposite actuation forces fa pushing them apart.
Each block's friction switches between a high (anchor inflated, silicone on the
ground) and a low (deflated, hard casing on the ground) Karnopp stick-slip law.

References
----------
Ge et al., Bioinspir. Biomim. 14 036004 (2019): eq. (1) actuation force, (2) and (9)
state space, (3)-(4) controllability and the centre of mass, (5)-(7) friction,
(8) net non-friction forces, (13)-(14) friction switching.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from wormtrack.errors import check_all

__all__ = [
    "ACTUATOR_AREA_M2",
    "RobotParams",
    "state_matrices",
    "discretize_zoh",
    "Controllability",
    "controllability",
    "friction_force",
]

ACTUATOR_AREA_M2 = math.pi * (0.035 / 2.0) ** 2
"""Cross-section of the 35 mm central actuator, sa of eq. (1)."""


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the lumped model, SI units; defaults are the paper's.

    Parameters
    ----------
    m1, m2 : float
        Masses of the back and front blocks, kg.
    k : float
        Stiffness of the central actuator, N/m.
    c : float
        Damping of the central actuator, N s/m.
    mu_s_high, mu_s_low : float
        Static friction coefficients with the anchor inflated (silicone on the
        ground) and deflated (ABS casing on the ground). They apply to both
        anchors unless ``front_mu_s_high`` / ``front_mu_s_low`` are given.
    mu_k_ratio : float
        Kinetic over static coefficient, eq. (14) (0.75 in the paper). Used for
        every kinetic coefficient not given explicitly.
    mu_k_high, mu_k_low : float or None
        Explicit kinetic coefficients; ``None`` means ``mu_k_ratio`` times the
        static one.
    front_mu_s_high, front_mu_s_low : float or None
        Front-anchor static coefficients when they differ from the back's (the
        paper saw the front anchor slip more); kinetic ones follow ``mu_k_ratio``.
    vs : float
        Half-width of the stick band of eq. (5), m/s.
    g : float
        Gravitational acceleration, m/s^2.
    incline_deg : float
        Slope of the ground, degrees; positive means forward points uphill.
    sa : float
        Actuator cross-section of eq. (1), m^2.
    ts : float
        Integration step, s (the paper's 1 ms).
    """

    m1: float = 0.2
    m2: float = 0.2
    k: float = 200.0
    c: float = 1.3
    mu_s_high: float = 1.0
    mu_s_low: float = 0.13
    mu_k_ratio: float = 0.75
    mu_k_high: float | None = None
    mu_k_low: float | None = None
    front_mu_s_high: float | None = None
    front_mu_s_low: float | None = None
    vs: float = 0.001
    g: float = 9.81
    incline_deg: float = 0.0
    sa: float = ACTUATOR_AREA_M2
    ts: float = 0.001

    def __post_init__(self) -> None:
        # Plain floats, not arrays: a fit builds and checks a model for every candidate it costs.
        finite = [
            None if isinstance(v, (int, float)) and math.isfinite(v) else f"`{name}` must be a finite number, got {v!r}"
            for name, v in self.__dict__.items()
            if v is not None
        ]
        check_all(finite, context="RobotParams")
        mu_s, mu_k = self.friction_coefficients()
        problems = [
            None if self.m1 > 0 else f"`m1` must be positive, got {self.m1}",
            None if self.m2 > 0 else f"`m2` must be positive, got {self.m2}",
            None if self.k >= 0 else f"`k` must be >= 0, got {self.k}",
            None if self.c >= 0 else f"`c` must be >= 0, got {self.c}",
            None if self.vs > 0 else f"`vs` must be positive, got {self.vs}",
            None if self.g >= 0 else f"`g` must be >= 0, got {self.g}",
            None if self.ts > 0 else f"`ts` must be positive, got {self.ts}",
            None if self.sa > 0 else f"`sa` must be positive, got {self.sa}",
            None if -90 < self.incline_deg < 90 else f"`incline_deg` must lie in (-90, 90), got {self.incline_deg}",
            None if 0 < self.mu_k_ratio <= 1 else f"`mu_k_ratio` must lie in (0, 1], got {self.mu_k_ratio}",
            None if min(mu_s) >= 0 and min(mu_k) >= 0 else "friction coefficients must be >= 0",
            None if all(k <= s + 1e-12 for s, k in zip(mu_s, mu_k)) else (
                f"kinetic friction must not exceed static friction (mu_s={[mu_s[:2], mu_s[2:]]}, "
                f"mu_k={[mu_k[:2], mu_k[2:]]})"
            ),
        ]
        check_all(problems, context="RobotParams")

    def replace(self, **changes: Any) -> "RobotParams":
        """A copy with some fields changed (validated again)."""
        unknown = set(changes).difference(self.__dict__)
        if unknown:
            raise TypeError(f"RobotParams has no field(s) {', '.join(sorted(unknown))}")
        # As dataclasses.replace, without its per-call field inspection (a fit replaces per candidate).
        copy = object.__new__(type(self))
        copy.__dict__.update(self.__dict__)
        copy.__dict__.update(changes)
        copy.__post_init__()
        return copy

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def incline_rad(self) -> float:
        return math.radians(self.incline_deg)

    @property
    def normal_forces(self) -> np.ndarray:
        """Normal load on each block, m_i g cos(theta), N."""
        return np.array([self.m1, self.m2]) * self.g * math.cos(self.incline_rad)

    def friction_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Static and kinetic coefficients, each of shape (2 blocks, 2 states).

        Row 0 is the back block, row 1 the front; column 0 the deflated (low)
        state, column 1 the inflated (high) state.
        """
        mu_s, mu_k = self.friction_coefficients()
        return np.array(mu_s, dtype=float).reshape(2, 2), np.array(mu_k, dtype=float).reshape(2, 2)

    def friction_coefficients(self) -> tuple[list[float], list[float]]:
        """:meth:`friction_table` flattened row-major (back low, back high, front low, front high), as floats."""
        back_high, back_low = self.mu_s_high, self.mu_s_low
        front_high = self.mu_s_high if self.front_mu_s_high is None else self.front_mu_s_high
        front_low = self.mu_s_low if self.front_mu_s_low is None else self.front_mu_s_low
        mu_s = [float(back_low), float(back_high), float(front_low), float(front_high)]
        mu_k = [self.mu_k_ratio * v for v in mu_s]
        # Explicit kinetic coefficients apply to every anchor that has no static override.
        if self.mu_k_high is not None:
            mu_k[1] = float(self.mu_k_high)
            if self.front_mu_s_high is None:
                mu_k[3] = float(self.mu_k_high)
        if self.mu_k_low is not None:
            mu_k[0] = float(self.mu_k_low)
            if self.front_mu_s_low is None:
                mu_k[2] = float(self.mu_k_low)
        return mu_s, mu_k


def state_matrices(params: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time matrices A (4x4), B0 (4x1) and B1 (4x3) of eqs. (2) and (9).

    The state is ``[x1, x2, v1, v2]``; B0 takes ``fa``, B1 takes ``[fa, f1, f2]``.
    Gravity on a slope enters as a constant input and is handled by the simulator.

    Parameters
    ----------
    params : RobotParams
        The masses, stiffness and damping used.
    """
    m1, m2, k, c = params.m1, params.m2, params.k, params.c
    # Filled in place rather than from nested lists, at a fifth of the cost: a fit builds one per candidate.
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2] = (-k / m1, k / m1, -c / m1, c / m1)
    a[3] = (k / m2, -k / m2, c / m2, -c / m2)
    b0 = np.zeros((4, 1))
    b0[2:, 0] = (-1.0 / m1, 1.0 / m2)
    b1 = np.zeros((4, 3))
    b1[2] = (-1.0 / m1, 1.0 / m1, 0.0)
    b1[3] = (1.0 / m2, 0.0, 1.0 / m2)
    return a, b0, b1


def discretize_zoh(a: np.ndarray, b: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: ``x[n+1] = Ad x[n] + Bd u[n]``.

    Uses the exponential of the augmented matrix ``[[A, B], [0, 0]] * ts``, which is
    exact for inputs held constant over each step.

    Parameters
    ----------
    a : ndarray (n, n)
        Continuous-time state matrix.
    b : ndarray (n, m)
        Continuous-time input matrix.
    ts : float
        Step, s.
    """
    n = b.shape[0]
    expm = _zoh_exponential(np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), float(ts))
    return expm[:n, :n], expm[:n, n:]


@numba.njit(cache=True)
def _zoh_exponential(a: np.ndarray, b: np.ndarray, ts: float) -> np.ndarray:
    """``expm([[A, B], [0, 0]] ts)``, the augmented block assembled in the compiled code (one call a model)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    return _expm(block * ts)


@numba.njit(cache=True)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = a.shape[0]
    out = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            aik = a[i, k]
            for j in range(n):
                out[i, j] += aik * b[k, j]
    return out


@numba.njit(cache=True)
def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix by scaling and squaring a Taylor series.

    Written out in loops rather than calling ``scipy.linalg.expm``: fits discretise
    a new plant for every candidate right after numba's parallel batches, and the
    BLAS thread pool behind scipy then fights numba's for the two cores (a 7x7 expm
    measured at 5-9 ms instead of 10 µs). Accurate to a few ulps for |m| ts <~ 10.
    """
    n = m.shape[0]
    norm = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += abs(m[i, j])
        norm = max(norm, row)
    squarings = 0
    while norm > 0.25:
        norm *= 0.5
        squarings += 1
    scaled = m / (2.0 ** squarings)
    result = np.eye(n)
    term = np.eye(n)
    for k in range(1, 19):  # 0.25**19 / 19! is far below machine precision
        term = _matmul(term, scaled) / k
        result += term
    for _ in range(squarings):
        result = _matmul(result, result)
    return result


@dataclass(frozen=True)
class Controllability:
    """Ranks of the controllability matrices and the subspace the actuator alone reaches.

    Attributes
    ----------
    rank_frictionless : int
        Rank of the controllability matrix of (A, B0): the actuator alone.
    rank_with_friction : int
        Rank of that of (A, B1): actuator and friction forces.
    reachable_basis : ndarray (4, rank)
        Orthonormal columns spanning the image of [B0 AB0 A^2B0 A^3B0].
    center_of_mass_weights : ndarray (4,)
        Row (m1, m2, 0, 0): every reachable state without friction has zero inner product with it.
    """

    rank_frictionless: int
    rank_with_friction: int
    reachable_basis: np.ndarray
    center_of_mass_weights: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {
            "rank_frictionless": self.rank_frictionless,
            "rank_with_friction": self.rank_with_friction,
            "reachable_subspace_basis": self.reachable_basis.T.round(12).tolist(),
            "reachable_subspace": "states with m1*x1 + m2*x2 = 0 and m1*v1 + m2*v2 = 0 "
            "(the centre of mass neither moves nor gains momentum)",
            "center_of_mass_residual": float(np.abs(self.center_of_mass_weights @ self.reachable_basis).max()),
        }


def _controllability_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    blocks = [b]
    for _ in range(a.shape[0] - 1):
        blocks.append(a @ blocks[-1])
    return np.hstack(blocks)


def controllability(params: RobotParams | None = None) -> Controllability:
    """Controllability of the model with the actuator alone (B0) and with friction (B1).

    Reproduces section 3 of the paper: rank 2 for (A, B0), whose image is the set of
    states that leave the centre of mass where it is (eq. 4), and rank 4 for (A, B1).
    Ranks are computed with a tolerance scaled to the matrix, as ``numpy.linalg.matrix_rank``
    does, on a matrix whose rows are first scaled to unit norm (positions and speeds
    differ by orders of magnitude).

    Parameters
    ----------
    params : RobotParams, optional
        The model (default :class:`RobotParams`).
    """
    params = params or RobotParams()
    a, b0, b1 = state_matrices(params)

    def rank_and_basis(b: np.ndarray) -> tuple[int, np.ndarray]:
        ctrb = _controllability_matrix(a, b)
        u, s, _ = np.linalg.svd(ctrb)
        tol = s.max() * max(ctrb.shape) * np.finfo(float).eps * 1e3
        rank = int((s > tol).sum())
        return rank, u[:, :rank]

    rank0, basis0 = rank_and_basis(b0)
    rank1, _ = rank_and_basis(b1)
    weights = np.array([params.m1, params.m2, 0.0, 0.0])
    return Controllability(rank0, rank1, basis0, weights)


def friction_force(
    velocity: float, net_force: float, mu_s: float, mu_k: float, normal: float, vs: float,
    *, breakaway: str = "oppose_force",
) -> tuple[float, bool]:
    """The friction function block of eq. (5) for one block; returns (force, stuck).

    A reference implementation in plain Python, used by the tests and by the
    per-step baseline of ``benchmarks/bench_simulate.py``; the simulator runs the
    same law compiled in :mod:`wormtrack.simulate`.

    Parameters
    ----------
    velocity : float
        Block speed v_i, m/s.
    net_force : float
        Net non-friction force fn_i of eq. (8), N.
    mu_s, mu_k : float
        Static and kinetic coefficients in force at this step (after eq. 13).
    normal : float
        Normal load m_i g cos(theta), N.
    vs : float
        Stick band half-width, m/s.
    breakaway : {"oppose_force", "oppose_velocity"}
        Sign of the kinetic force when a block inside the band breaks away: against
        the applied force (eq. 5 as printed) or against its residual velocity.
    """
    if abs(velocity) >= vs:
        return -math.copysign(mu_k * normal, velocity), False
    if abs(net_force) <= mu_s * normal:
        return -net_force, True
    if breakaway == "oppose_velocity" and velocity != 0.0:
        return -math.copysign(mu_k * normal, velocity), False
    return -math.copysign(mu_k * normal, net_force), False
