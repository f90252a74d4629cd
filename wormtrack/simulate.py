"""Time-domain simulation of the lumped model with the friction function block.

At every step n the friction block computes f1[n], f2[n] from the state x[n], the
actuation force fa[n] and the anchor states ⊓1[n], ⊓2[n] (eq. 5), then the plant
advances: by the exact zero-order-hold map ``x[n+1] = Ad x[n] + Bd u[n]`` (figure
6(a)) or by a fixed-step RK4 whose stages re-evaluate the friction block (the
integrator the paper says it used). The loop is compiled with numba; one 60 s run
at 1 kHz takes a few milliseconds, and :func:`simulate_batch` runs many parameter
sets in parallel.

The points the paper leaves open are options: see :class:`SimOptions`.

References
----------
Ge et al. (2019), section 5 and figure 6(a); eqs. (5)-(9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Sequence

import numba
import numpy as np
import pandas as pd

from wormtrack.errors import check_all
from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams, discretize_zoh, state_matrices
from wormtrack.schema import SIMULATION_COLUMNS

__all__ = [
    "SimOptions", "SimResult", "BatchResult", "simulate", "simulate_batch", "simulate_segments", "rest_terms", "simulate_python",
]

Scheme = Literal["zoh", "rk4"]
Stick = Literal["clamp", "drift"]
Breakaway = Literal["oppose_force", "oppose_velocity"]

_SCHEMES = {"zoh": 0, "rk4": 1}
_STICKS = {"clamp": 0, "drift": 1}
_BREAKAWAYS = {"oppose_force": 0, "oppose_velocity": 1}

# Layout of the per-run parameter vector handed to the compiled kernel.
_P_M1, _P_M2, _P_K, _P_C, _P_VS, _P_TS, _P_G1, _P_G2, _P_N1, _P_N2 = range(10)
_P_MU = 10  # 8 values: mu_s[2 blocks, 2 states] then mu_k[2, 2], row-major
_N_PARAMS = 18


@dataclass(frozen=True)
class SimOptions:
    """Numerical options of the simulator: the points the paper leaves open.

    Parameters
    ----------
    scheme : {"zoh", "rk4"}
        Exact zero-order-hold map, or fixed-step RK4 whose stages re-evaluate the friction block.
    stick : {"clamp", "drift"}
        A block that sticks keeps its position with zero velocity (``"clamp"``), or the
        friction cancels the net force but it keeps the small speed it had inside the
        ±vs band (``"drift"``).
    breakaway : {"oppose_force", "oppose_velocity"}
        Sign of the kinetic force when a block inside the band breaks away: against the
        applied force (eq. 5 as printed) or against the velocity.
    catch_sign_change : bool
        Zero a sliding block's velocity when it changes sign within one step. At
        Ts = 1 ms one step of high friction changes a speed by more than the band, so
        without this a block jumps over the band and sticks only by chance.
    """

    scheme: Scheme = "zoh"
    stick: Stick = "clamp"
    breakaway: Breakaway = "oppose_force"
    catch_sign_change: bool = False

    def __post_init__(self) -> None:
        check_all(
            [
                None if self.scheme in _SCHEMES else f"`scheme` must be one of {sorted(_SCHEMES)}, got {self.scheme!r}",
                None if self.stick in _STICKS else f"`stick` must be one of {sorted(_STICKS)}, got {self.stick!r}",
                None if self.breakaway in _BREAKAWAYS else f"`breakaway` must be one of {sorted(_BREAKAWAYS)}, got {self.breakaway!r}",
            ],
            context="SimOptions",
        )

    def codes(self) -> np.ndarray:
        return np.array(
            [_SCHEMES[self.scheme], _STICKS[self.stick], _BREAKAWAYS[self.breakaway], int(self.catch_sign_change)],
            dtype=np.int64,
        )


def _param_vector(params: RobotParams) -> np.ndarray:
    mu_s, mu_k = params.friction_coefficients()
    m1, m2, g = params.m1, params.m2, params.g
    sin_t, cos_t = math.sin(params.incline_rad), math.cos(params.incline_rad)
    # Floats into one array: numpy's small-array calls would cost more than the numbers (one per candidate
    # of a fit). The products in the order of `normal_forces`, so that both give the same bits.
    return np.array([m1, m2, params.k, params.c, params.vs, params.ts, -m1 * g * sin_t, -m2 * g * sin_t,
                     m1 * g * cos_t, m2 * g * cos_t, *mu_s, *mu_k], dtype=float)


@numba.njit(cache=True, inline="always")
def _friction(v, fn, mu_s, mu_k, normal, vs, breakaway):
    """Eq. (5) for one block: (force, stuck)."""
    if abs(v) >= vs:
        return -math.copysign(mu_k * normal, v), False
    if abs(fn) <= mu_s * normal:
        return -fn, True
    if breakaway == 1 and v != 0.0:
        return -math.copysign(mu_k * normal, v), False
    return -math.copysign(mu_k * normal, fn), False


@numba.njit(cache=True, inline="always")
def _net_forces(x1, x2, v1, v2, fa, p):
    """Net non-friction forces of eq. (8), gravity along the slope included."""
    spring = p[_P_K] * (x1 - x2) + p[_P_C] * (v1 - v2)
    return -spring - fa + p[_P_G1], spring + fa + p[_P_G2]


@numba.njit(cache=True, inline="always")
def _coefficients(p, block, inflated):
    base = _P_MU + 2 * block
    mu_s = (1.0 - inflated) * p[base] + inflated * p[base + 1]
    mu_k = (1.0 - inflated) * p[base + 4] + inflated * p[base + 5]
    return mu_s, mu_k


@numba.njit(cache=True, inline="always")
def _accelerations(x1, x2, v1, v2, fa, ms1, mk1, ms2, mk2, p, breakaway):
    fn1, fn2 = _net_forces(x1, x2, v1, v2, fa, p)
    f1, s1 = _friction(v1, fn1, ms1, mk1, p[_P_N1], p[_P_VS], breakaway)
    f2, s2 = _friction(v2, fn2, ms2, mk2, p[_P_N2], p[_P_VS], breakaway)
    return (fn1 + f1) / p[_P_M1], (fn2 + f2) / p[_P_M2], f1, f2, s1, s2


@numba.njit(cache=True)
def _as_tuples(ad, bd, p, codes):
    """The plant (Ad row-major, then Bd), the parameter vector and the option codes as tuples.

    The step functions are inlined into the loops; given arrays, numba would count
    references to them at every call, atomic operations that cost more than the step.
    (Not inlined itself: the parallel loop's array analysis cannot follow the unpacking.)
    """
    plant = (ad[0, 0], ad[0, 1], ad[0, 2], ad[0, 3], ad[1, 0], ad[1, 1], ad[1, 2], ad[1, 3],
             ad[2, 0], ad[2, 1], ad[2, 2], ad[2, 3], ad[3, 0], ad[3, 1], ad[3, 2], ad[3, 3],
             bd[0, 0], bd[0, 1], bd[0, 2], bd[1, 0], bd[1, 1], bd[1, 2], bd[2, 0], bd[2, 1], bd[2, 2],
             bd[3, 0], bd[3, 1], bd[3, 2])
    params = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14], p[15],
              p[16], p[17])
    return plant, params, (codes[0], codes[1], codes[2], codes[3])


@numba.njit(cache=True, inline="always")
def _zoh_rows(m, block, x1, x2, v1, v2, u, g1, g2):
    """Position and speed of ``block`` at the next step: its two rows of ``Ad x[n] + Bd u[n]``."""
    a, b = 4 * block, 16 + 3 * block
    position = m[a] * x1 + m[a + 1] * x2 + m[a + 2] * v1 + m[a + 3] * v2 + m[b] * u + m[b + 1] * g1 + m[b + 2] * g2
    a, b = a + 8, b + 6
    speed = m[a] * x1 + m[a + 1] * x2 + m[a + 2] * v1 + m[a + 3] * v2 + m[b] * u + m[b + 1] * g1 + m[b + 2] * g2
    return position, speed


@numba.njit(cache=True, inline="always")
def _step(x1, x2, v1, v2, u, inflated1, inflated2, m, p, codes):
    """One step from the state ``x[n]`` under inputs ``u[n]``: the friction block, then the plant.

    ``m`` and ``p`` are the tuples of :func:`_as_tuples`. Returns ``x[n+1]`` (four values), then
    the friction forces and stick flags at ``x[n]``.
    """
    scheme, stick, breakaway, catch = codes[0], codes[1], codes[2], codes[3]
    ts = p[_P_TS]
    ms1, mk1 = _coefficients(p, 0, inflated1)
    ms2, mk2 = _coefficients(p, 1, inflated2)
    _, _, f1, f2, s1, s2 = _accelerations(x1, x2, v1, v2, u, ms1, mk1, ms2, mk2, p, breakaway)
    if scheme == 0:
        # Gravity along the slope is a constant force, added to the friction inputs of B1.
        g1 = f1 + p[_P_G1]
        g2 = f2 + p[_P_G2]
        # A clamped block's rows are not computed: both blocks stick for most steps of a gait.
        n1, n3 = (x1, 0.0) if stick == 0 and s1 else _zoh_rows(m, 0, x1, x2, v1, v2, u, g1, g2)
        n2, n4 = (x2, 0.0) if stick == 0 and s2 else _zoh_rows(m, 1, x1, x2, v1, v2, u, g1, g2)
    else:
        # RK4 with the friction block evaluated at every stage; inputs held over the step.
        a1, b1, _, _, _, _ = _accelerations(x1, x2, v1, v2, u, ms1, mk1, ms2, mk2, p, breakaway)
        h = 0.5 * ts
        a2, b2, _, _, _, _ = _accelerations(x1 + h * v1, x2 + h * v2, v1 + h * a1, v2 + h * b1, u, ms1, mk1, ms2, mk2, p, breakaway)
        a3, b3, _, _, _, _ = _accelerations(
            x1 + h * (v1 + h * a1), x2 + h * (v2 + h * b1), v1 + h * a2, v2 + h * b2, u, ms1, mk1, ms2, mk2, p, breakaway
        )
        a4, b4, _, _, _, _ = _accelerations(
            x1 + ts * (v1 + h * a2), x2 + ts * (v2 + h * b2), v1 + ts * a3, v2 + ts * b3, u, ms1, mk1, ms2, mk2, p, breakaway
        )
        n1 = x1 + ts / 6.0 * (v1 + 2 * (v1 + h * a1) + 2 * (v1 + h * a2) + (v1 + ts * a3))
        n2 = x2 + ts / 6.0 * (v2 + 2 * (v2 + h * b1) + 2 * (v2 + h * b2) + (v2 + ts * b3))
        n3 = v1 + ts / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        n4 = v2 + ts / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
    if stick == 0:
        if s1:
            n1 = x1
            n3 = 0.0
        if s2:
            n2 = x2
            n4 = 0.0
    if catch == 1:
        if not s1 and v1 * n3 < 0.0:
            n3 = 0.0
        if not s2 and v2 * n4 < 0.0:
            n4 = 0.0
    return n1, n2, n3, n4, f1, f2, s1, s2


@numba.njit(cache=True)
def _integrate(ad, bd, p, x0, fa, inflated, codes, record_every, out_x, out_f, out_stuck):
    """Run one simulation; write every ``record_every``-th sample into the outputs.

    ``out_x`` (m, 4) states, ``out_f`` (m, 2) friction forces applied from that
    sample on, ``out_stuck`` (m, 2) stick flags. Returns the number of samples written.
    """
    plant, params, opts = _as_tuples(ad, bd, p, codes)
    x1, x2, v1, v2 = x0[0], x0[1], x0[2], x0[3]
    n = fa.shape[0]
    m = 0
    record_at = 0  # a counter, not i % record_every: a division costs as much as the step
    for i in range(n):
        n1, n2, n3, n4, f1, f2, s1, s2 = _step(x1, x2, v1, v2, fa[i], inflated[i, 0], inflated[i, 1], plant, params, opts)
        if i == record_at:
            record_at += record_every
            out_x[m, 0] = x1
            out_x[m, 1] = x2
            out_x[m, 2] = v1
            out_x[m, 3] = v2
            out_f[m, 0] = f1
            out_f[m, 1] = f2
            out_stuck[m, 0] = s1
            out_stuck[m, 1] = s2
            m += 1
        x1, x2, v1, v2 = n1, n2, n3, n4
    return m


@numba.njit(cache=True, parallel=True)
def _integrate_batch(ads, bds, ps, x0s, fas, inflateds, codes, record_every, out_x, out_f, out_stuck):
    runs = ps.shape[0]
    input_stride = 0 if fas.shape[0] == 1 else 1
    for r in numba.prange(runs):
        j = r * input_stride
        _integrate(ads[r], bds[r], ps[r], x0s[r], fas[j], inflateds[j], codes, record_every, out_x[r], out_f[r], out_stuck[r])


_BLOCK = 16
"""Input steps per block of :func:`_input_blocks`: a stuck robot skips whole blocks at a time."""


def _input_blocks(fa: np.ndarray, inflated: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each block of :data:`_BLOCK` input steps: the largest and smallest force, the anchor
    states and whether those stay the same over the block."""
    n_blocks = fa.shape[0] // _BLOCK
    fa_b = fa[:n_blocks * _BLOCK].reshape(n_blocks, _BLOCK)
    inf_b = inflated[:n_blocks * _BLOCK].reshape(n_blocks, _BLOCK, 2)
    extremes = np.ascontiguousarray(np.column_stack([fa_b.max(axis=1), fa_b.min(axis=1)]))
    uniform = (inf_b == inf_b[:, :1]).all(axis=(1, 2))
    return extremes, np.ascontiguousarray(inf_b[:, 0]), uniform


@numba.njit(cache=True, inline="always")
def _stays_stuck(x1, x2, v1, v2, fa, inflated1, inflated2, p, breakaway):
    """Whether the friction block keeps both (clamped, still) blocks stuck under ``fa``."""
    fn1, fn2 = _net_forces(x1, x2, v1, v2, fa, p)
    ms1, mk1 = _coefficients(p, 0, inflated1)
    ms2, mk2 = _coefficients(p, 1, inflated2)
    _, s1 = _friction(v1, fn1, ms1, mk1, p[_P_N1], p[_P_VS], breakaway)
    _, s2 = _friction(v2, fn2, ms2, mk2, p[_P_N2], p[_P_VS], breakaway)
    return s1 and s2


@numba.njit(cache=True, inline="always")
def _read_samples(out, c, s, hi, pos, il, until, x1, x2, n1, n2, sample_steps, first, last_index):
    """Write the samples ``s`` .. (before ``hi``) whose step ``il`` is before ``until``, interpolated between
    the positions ``x`` of step ``il`` and ``n`` of the next; return the next sample, its position and step."""
    while s < hi and il < until:
        out[c, 0, s] = x1 + (pos - il) * (n1 - x1)
        out[c, 1, s] = x2 + (pos - il) * (n2 - x2)
        s += 1
        if s < hi:
            pos = sample_steps[c, s] - first
            il = min(max(int(math.floor(pos)), 0), last_index - 1)
    return s, pos, il


@numba.njit(cache=True, parallel=True)
def _sample_segments(ads, bds, ps, codes, fa, inflated, block_fa, block_inf, block_uniform, first_steps, x0s,
                     sample_steps, segment_bounds, last_index, out):
    """Every segment of every model, its positions read at fractional steps; see :func:`simulate_segments`.

    Each segment runs only as far as its last sample needs, and nothing but the
    interpolated positions is stored. While both blocks are clamped and still, the
    state does not change, and a whole block of input steps is skipped when the
    friction block keeps both stuck at its largest and at its smallest force with
    the anchors unchanged: for a fixed state the net forces of eq. (8) are monotone
    in fa (so is their rounding), each stick condition holds on an interval of fa,
    and both hold at every step of the block. The skipped steps are those the
    step-by-step loop would have computed as no change, so the result is the same
    bit for bit.
    """
    models, segments = first_steps.shape
    last_input = fa.shape[0] - 1
    blocked = block_fa.shape[0] * _BLOCK
    clamp = codes[1] == 0
    breakaway = codes[2]
    for run in numba.prange(models * segments):
        c = run // segments
        j = run % segments
        s, hi = segment_bounds[j], segment_bounds[j + 1]
        if hi <= s:
            continue
        plant, p, opts = _as_tuples(ads[c], bds[c], ps[c], codes)
        first = first_steps[c, j]
        x1, x2, v1, v2 = x0s[c, j, 0], x0s[c, j, 1], x0s[c, j, 2], x0s[c, j, 3]
        pos = sample_steps[c, s] - first
        il = min(max(int(math.floor(pos)), 0), last_index - 1)
        i = 0
        while s < hi:
            k = first + i
            if clamp and v1 == 0.0 and v2 == 0.0 and k >= 0 and k % _BLOCK == 0 and k + _BLOCK <= blocked:
                b = k // _BLOCK
                if (block_uniform[b]
                        and _stays_stuck(x1, x2, v1, v2, block_fa[b, 0], block_inf[b, 0], block_inf[b, 1], p, breakaway)
                        and _stays_stuck(x1, x2, v1, v2, block_fa[b, 1], block_inf[b, 0], block_inf[b, 1], p, breakaway)):
                    # States i .. i + _BLOCK all equal this one.
                    if s < hi and il < i + _BLOCK:
                        s, pos, il = _read_samples(out, c, s, hi, pos, il, i + _BLOCK, x1, x2, x1, x2, sample_steps,
                                                   first, last_index)
                    i += _BLOCK
                    continue
            k = min(max(k, 0), last_input)
            n1, n2, n3, n4, _, _, _, _ = _step(x1, x2, v1, v2, fa[k], inflated[k, 0], inflated[k, 1], plant, p, opts)
            if s < hi and il <= i:  # tested here: the call counts references to the arrays it is given
                s, pos, il = _read_samples(out, c, s, hi, pos, il, i + 1, x1, x2, n1, n2, sample_steps, first, last_index)
            x1, x2, v1, v2 = n1, n2, n3, n4
            i += 1


_BLOCKS_OF: list = [None, None]  # the inputs last seen and their blocks: a fit asks for one record again and again


def simulate_segments(
    params: Sequence[RobotParams],
    inputs: ActuationInputs,
    first_steps: np.ndarray,
    x0: np.ndarray,
    sample_steps: np.ndarray,
    segment_bounds: np.ndarray,
    *,
    last_index: int,
    options: SimOptions | None = None,
) -> np.ndarray:
    """Many short runs on one input record, read only where they are observed (the fit's segments).

    Run ``j`` of model ``c`` starts from ``x0[c, j]`` at input step ``first_steps[c, j]``
    (inputs before the record's first step or after its last are held at that
    step's values) and is read at the samples ``segment_bounds[j]`` up to
    ``segment_bounds[j + 1]``: sample ``s`` lies ``sample_steps[c, s] - first_steps[c, j]``
    steps into the run, and its positions are interpolated linearly between the
    states of the neighbouring steps, as :func:`simulate_batch` followed by that
    interpolation would give them, bit for bit. One compiled call runs them all
    in parallel.

    Parameters
    ----------
    params : sequence of RobotParams
        One model per row ``c`` (C models); all share ``ts`` with ``inputs``.
    inputs : ActuationInputs
        The whole actuation record, on the grid ``ts``.
    first_steps : int array (C, S)
        Input step at which each run starts.
    x0 : array (C, S, 4)
        Starting ``x1, x2, v1, v2`` of each run.
    sample_steps : array (C, N)
        Position of each sample on the input grid, in steps (fractional), per model.
    segment_bounds : int array (S + 1,)
        The samples of run ``j`` are ``segment_bounds[j]:segment_bounds[j + 1]``, in time order.
    last_index : int
        Interpolation uses the steps ``0 .. last_index`` of a run (samples beyond are extrapolated
        from the last two), the window :func:`simulate_batch` would have been given.
    options : SimOptions, optional
        Simulator options.

    Returns
    -------
    ndarray (C, 2, N)
        Positions ``x1`` and ``x2`` of every sample, m.
    """
    opts = options or SimOptions()
    params = tuple(params)
    n_models = len(params)
    first_steps = np.ascontiguousarray(first_steps, dtype=np.int64)
    x0 = np.ascontiguousarray(x0, dtype=float)
    sample_steps = np.ascontiguousarray(sample_steps, dtype=float)
    segment_bounds = np.ascontiguousarray(segment_bounds, dtype=np.int64)
    n_seg = segment_bounds.size - 1
    check_all(
        [
            None if first_steps.shape == (n_models, n_seg) else f"`first_steps` must have shape ({n_models}, {n_seg})",
            None if x0.shape == (n_models, n_seg, 4) else f"`x0` must have shape ({n_models}, {n_seg}, 4)",
            None if sample_steps.ndim == 2 and sample_steps.shape[0] == n_models
            and sample_steps.shape[1] >= segment_bounds[-1] else "`sample_steps` must have one row per model "
            "covering every segment's samples",
            None if int(last_index) >= 1 else "`last_index` must be >= 1",
            None if len({p.ts for p in params}) <= 1 else "all parameter sets must share ts",
        ],
        context="simulate_segments",
    )
    out = np.full((n_models, 2, sample_steps.shape[1]), np.nan)
    if not n_models:
        return out
    _check_grid(params[0], inputs)
    ads, bds, ps = _model_arrays(params)
    if _BLOCKS_OF[0] is not inputs:
        fa = np.ascontiguousarray(inputs.fa_n, dtype=float)
        inflated = np.ascontiguousarray(inputs.inflated, dtype=float)
        _BLOCKS_OF[:] = [inputs, (fa, inflated, *_input_blocks(fa, inflated))]
    _sample_segments(ads, bds, ps, opts.codes(), *_BLOCKS_OF[1], first_steps, x0, sample_steps, segment_bounds,
                     int(last_index), out)
    return out


def _model_arrays(params: Sequence[RobotParams]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete matrices and parameter vectors of each model, stacked for the kernels."""
    rows = [_model_rows(p) for p in params]
    return (np.ascontiguousarray(np.stack([r[0] for r in rows])), np.ascontiguousarray(np.stack([r[1] for r in rows])),
            np.stack([r[2] for r in rows]))


_ROWS: dict[int, tuple[RobotParams, np.ndarray, np.ndarray, np.ndarray]] = {}


def _model_rows(params: RobotParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # A fit hands the same model objects in again and again (one point with many starts, its cost
    # then its Jacobian): their numbers are worked out once per object. The entry holds the object,
    # so its id cannot be reused while the entry lives.
    entry = _ROWS.get(id(params))
    if entry is None or entry[0] is not params:
        if len(_ROWS) >= 4096:
            _ROWS.clear()
        entry = _ROWS[id(params)] = (params, *_discrete_matrices(params), _param_vector(params))
    return entry[1:]


def rest_terms(params: Sequence[RobotParams]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The numbers of eq. (8) at rest for each model, as the kernels read them.

    Parameters
    ----------
    params : sequence of RobotParams
        C models.

    Returns
    -------
    mu_s, normal, g1, g2, k
        Static coefficients (C, 2 blocks, 2 states) as :meth:`RobotParams.friction_table`, normal
        loads (C, 2) in N, gravity along the slope on each block (C,) in N, stiffness (C,) in N/m.
    """
    ps = np.stack([_model_rows(p)[2] for p in params])
    return (ps[:, _P_MU:_P_MU + 4].reshape(-1, 2, 2), ps[:, [_P_N1, _P_N2]], ps[:, _P_G1], ps[:, _P_G2],
            ps[:, _P_K])


_PLANTS: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}


def _discrete_matrices(params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    # Sweeps and fits ask again and again for the same plant (a sweep's runs, a fit's segments and
    # scans share one): each is discretised once. The key is the plant's own numbers, not the params.
    key = (params.m1, params.m2, params.k, params.c, params.ts)
    plant = _PLANTS.get(key)
    if plant is None:
        a, _, b1 = state_matrices(params)
        ad, bd = discretize_zoh(a, b1, params.ts)
        ad.flags.writeable = False
        bd.flags.writeable = False
        if len(_PLANTS) >= 4096:
            _PLANTS.clear()
        plant = _PLANTS[key] = (ad, bd)
    return plant


def _check_grid(params: RobotParams, inputs: ActuationInputs) -> None:
    check_all(
        [
            None if math.isclose(inputs.ts, params.ts, rel_tol=1e-6)
            else f"inputs are sampled every {inputs.ts:g} s but params.ts is {params.ts:g} s; build the inputs with ts=params.ts",
        ],
        context="simulate",
    )


@dataclass(frozen=True)
class SimResult:
    """Outcome of :func:`simulate` (python-control style).

    Attributes
    ----------
    time : ndarray (m,)
        Sample times, s.
    states : ndarray (m, 4)
        ``x1, x2, v1, v2`` (m, m/s).
    friction : ndarray (m, 2)
        Friction forces f1, f2 (N) acting from each sample to the next.
    stuck : ndarray (m, 2) of bool
        Whether each block sticks at each sample.
    inputs : ActuationInputs
        The inputs at full rate.
    params : RobotParams
        The model simulated.
    options : SimOptions
        The simulator options used.
    record_every : int
        Every how many steps a sample was recorded.
    success : bool
        The run completed.
    message : str
        What happened, in words ("ok").
    """

    time: np.ndarray
    states: np.ndarray
    friction: np.ndarray
    stuck: np.ndarray
    inputs: ActuationInputs
    params: RobotParams
    options: SimOptions
    record_every: int = 1
    success: bool = True
    message: str = "ok"

    @property
    def x_cm(self) -> np.ndarray:
        """Centre of mass, eq. (4), m."""
        m1, m2 = self.params.m1, self.params.m2
        return (m1 * self.states[:, 0] + m2 * self.states[:, 1]) / (m1 + m2)

    def summary(self) -> dict[str, float]:
        duration = float(self.time[-1] - self.time[0])
        x_cm = self.x_cm
        return {
            "x1_final_m": float(self.states[-1, 0]),
            "x2_final_m": float(self.states[-1, 1]),
            "x_cm_final_m": float(x_cm[-1]),
            "duration_s": duration,
            "mean_speed_m_s": float((x_cm[-1] - x_cm[0]) / duration) if duration > 0 else float("nan"),
        }

    def to_frame(self) -> pd.DataFrame:
        """One row per recorded sample, columns :data:`wormtrack.schema.SIMULATION_COLUMNS`."""
        picked = slice(None, None, self.record_every)
        values = (
            self.time, self.states[:, 0], self.states[:, 1], self.states[:, 2], self.states[:, 3], self.x_cm,
            self.friction[:, 0], self.friction[:, 1], self.inputs.fa_n[picked],
            self.inputs.inflated[picked, 0], self.inputs.inflated[picked, 1], self.stuck[:, 0], self.stuck[:, 1],
        )
        return pd.DataFrame(dict(zip(SIMULATION_COLUMNS, values)))

    def plot(self, *, zoom_s: tuple[float, float] | None = None):
        """Figure 7(a,b)-style plot; see :func:`wormtrack.plots.plot_simulation`."""
        from wormtrack.plots import plot_simulation

        return plot_simulation(self.to_frame(), zoom_s=zoom_s)


@dataclass(frozen=True)
class BatchResult:
    """Outcome of :func:`simulate_batch`: arrays with a leading run axis.

    Attributes
    ----------
    time : ndarray (m,)
        Sample times, s (shared by the runs).
    states : ndarray (runs, m, 4)
        ``x1, x2, v1, v2`` of each run (m, m/s).
    friction : ndarray (runs, m, 2)
        Friction forces f1, f2 (N).
    stuck : ndarray (runs, m, 2) of bool
        Whether each block sticks at each sample.
    params : tuple of RobotParams
        The model of each run.
    options : SimOptions
        The simulator options used.
    inputs : tuple of ActuationInputs
        The inputs (one, shared, or one per run).
    """

    time: np.ndarray
    states: np.ndarray
    friction: np.ndarray
    stuck: np.ndarray
    params: tuple[RobotParams, ...]
    options: SimOptions
    inputs: tuple[ActuationInputs, ...] = field(repr=False)

    @property
    def x_cm(self) -> np.ndarray:
        m1 = np.array([p.m1 for p in self.params])[:, None]
        m2 = np.array([p.m2 for p in self.params])[:, None]
        return (m1 * self.states[:, :, 0] + m2 * self.states[:, :, 1]) / (m1 + m2)

    def final_positions(self) -> pd.DataFrame:
        return pd.DataFrame(
            {"x1_final_m": self.states[:, -1, 0], "x2_final_m": self.states[:, -1, 1], "x_cm_final_m": self.x_cm[:, -1]}
        )


def _options(options: SimOptions | None, overrides: dict) -> SimOptions:
    base = options or SimOptions()
    return SimOptions(**{**base.__dict__, **overrides}) if overrides else base


def simulate(
    params: RobotParams,
    inputs: ActuationInputs,
    *,
    x0: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    options: SimOptions | None = None,
    record_every: int = 1,
    **option_overrides,
) -> SimResult:
    """Simulate the robot under ``inputs``.

    Parameters
    ----------
    params : RobotParams
        Physical parameters; ``params.ts`` must equal the inputs' sample step.
    inputs : ActuationInputs
        Actuation force and anchor states on the simulation grid (see
        :mod:`wormtrack.gait`).
    x0 : sequence of 4 floats
        Initial ``x1, x2, v1, v2`` (the paper starts from zero).
    options : SimOptions, optional
        Numerical options; keyword arguments ``scheme``, ``stick``, ``breakaway``
        and ``catch_sign_change`` override single fields.
    record_every : int
        Keep every this-many-th sample (e.g. 33 for 30 fps output from 1 kHz).

    Returns
    -------
    SimResult

    Examples
    --------
    >>> from wormtrack.gait import feedforward_inputs
    >>> result = simulate(RobotParams(), feedforward_inputs(60.0))
    >>> round(result.summary()["x_cm_final_m"], 1)  # doctest: +SKIP
    2.4
    """
    opts = _options(options, option_overrides)
    check_all([None if int(record_every) >= 1 else "`record_every` must be >= 1"], context="simulate")
    _check_grid(params, inputs)
    ad, bd = _discrete_matrices(params)
    n = len(inputs.t_s)
    m = (n - 1) // record_every + 1
    out_x = np.empty((m, 4))
    out_f = np.empty((m, 2))
    out_stuck = np.empty((m, 2), dtype=np.bool_)
    x0_arr = np.asarray(x0, dtype=float)
    check_all([None if x0_arr.shape == (4,) else f"x0 must have 4 values, got {x0_arr.shape}"], context="simulate")
    _integrate(ad, bd, _param_vector(params), x0_arr, np.ascontiguousarray(inputs.fa_n, dtype=float),
               np.ascontiguousarray(inputs.inflated, dtype=float), opts.codes(), int(record_every), out_x, out_f, out_stuck)
    finite = bool(np.isfinite(out_x).all())
    return SimResult(
        time=inputs.t_s[::record_every].copy(),
        states=out_x,
        friction=out_f,
        stuck=out_stuck,
        inputs=inputs,
        params=params,
        options=opts,
        record_every=int(record_every),
        success=finite,
        message="ok" if finite else "the state became non-finite (unstable parameters?)",
    )


def simulate_batch(
    params: Sequence[RobotParams],
    inputs: ActuationInputs | Sequence[ActuationInputs],
    *,
    x0: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    options: SimOptions | None = None,
    record_every: int = 1,
    final_only: bool = False,
    **option_overrides,
) -> BatchResult:
    """Simulate many parameter sets (and optionally many inputs) in parallel.

    Parameters
    ----------
    params : sequence of RobotParams
        One per run; all must share ``ts``.
    inputs : ActuationInputs or sequence of them
        Shared by every run, or one per run (same length).
    x0 : array (4,) or (runs, 4)
        Initial states.
    options : SimOptions, optional
        Simulator options (default :class:`SimOptions`); keyword overrides of its
        fields may be given as further arguments.
    record_every : int
        Record every this many steps.
    final_only : bool
        Record only the first and last samples (sweeps need nothing else).

    Returns
    -------
    BatchResult
        Results equal, run by run, to those of :func:`simulate`.
    """
    opts = _options(options, option_overrides)
    params = tuple(params)
    per_run_inputs = not isinstance(inputs, ActuationInputs)
    input_list = tuple(inputs) if per_run_inputs else (inputs,)
    lengths = {len(i.t_s) for i in input_list}
    check_all(
        [
            None if params else "no parameter sets given",
            None if not per_run_inputs or len(input_list) == len(params) else (
                f"{len(input_list)} inputs for {len(params)} parameter sets"
            ),
            None if len(lengths) == 1 else "all inputs must have the same number of samples",
            None if len({p.ts for p in params}) <= 1 else "all parameter sets must share ts",
        ],
        context="simulate_batch",
    )
    for p in params[:1]:
        for i in input_list:
            _check_grid(p, i)
    n = lengths.pop()
    step = n - 1 if final_only else int(record_every)
    m = (n - 1) // step + 1
    runs = len(params)
    ads, bds, ps = _model_arrays(params)
    x0s = np.broadcast_to(np.asarray(x0, dtype=float), (runs, 4)).copy()
    fas = np.ascontiguousarray(np.stack([i.fa_n for i in input_list]), dtype=float)
    inflateds = np.ascontiguousarray(np.stack([i.inflated for i in input_list]), dtype=float)
    out_x = np.empty((runs, m, 4))
    out_f = np.empty((runs, m, 2))
    out_stuck = np.empty((runs, m, 2), dtype=np.bool_)
    _integrate_batch(ads, bds, ps, x0s, fas, inflateds, opts.codes(), step, out_x, out_f, out_stuck)
    return BatchResult(
        time=input_list[0].t_s[::step].copy(),
        states=out_x,
        friction=out_f,
        stuck=out_stuck,
        params=params,
        options=opts,
        inputs=input_list,
    )


def simulate_python(params: RobotParams, inputs: ActuationInputs, *, options: SimOptions | None = None) -> np.ndarray:
    """The ZOH scheme as a plain per-step Python loop; returns the states (n, 4).

    Slow (about 100x slower than :func:`simulate`); it exists as an independent
    reference for the compiled kernel in the tests and as the baseline of
    ``benchmarks/bench_simulate.py``. Uses :func:`wormtrack.model.friction_force`.

    Parameters
    ----------
    params : RobotParams
        The model.
    inputs : ActuationInputs
        The inputs, on the grid ``params.ts``.
    options : SimOptions, optional
        Simulator options (the ``zoh`` scheme only).
    """
    from wormtrack.model import friction_force

    opts = options or SimOptions()
    check_all([None if opts.scheme == "zoh" else "simulate_python implements the zoh scheme only"], context="simulate_python")
    _check_grid(params, inputs)
    ad, bd = _discrete_matrices(params)
    mu_s_tab, mu_k_tab = params.friction_table()
    normal = params.normal_forces
    gravity = -np.array([params.m1, params.m2]) * params.g * math.sin(params.incline_rad)
    x = np.zeros(4)
    out = np.empty((len(inputs.t_s), 4))
    for i, (fa, inflated) in enumerate(zip(inputs.fa_n, inputs.inflated)):
        out[i] = x
        spring = params.k * (x[0] - x[1]) + params.c * (x[2] - x[3])
        fn = (-spring - fa + gravity[0], spring + fa + gravity[1])
        forces, stuck = [], []
        for block in (0, 1):
            share = inflated[block]
            mu_s = (1 - share) * mu_s_tab[block, 0] + share * mu_s_tab[block, 1]
            mu_k = (1 - share) * mu_k_tab[block, 0] + share * mu_k_tab[block, 1]
            f, s = friction_force(x[2 + block], fn[block], mu_s, mu_k, normal[block], params.vs, breakaway=opts.breakaway)
            forces.append(f)
            stuck.append(s)
        nxt = ad @ x + bd @ np.array([fa, forces[0] + gravity[0], forces[1] + gravity[1]])
        for block in (0, 1):
            if opts.stick == "clamp" and stuck[block]:
                nxt[block], nxt[2 + block] = x[block], 0.0
            if opts.catch_sign_change and not stuck[block] and x[2 + block] * nxt[2 + block] < 0:
                nxt[2 + block] = 0.0
        x = nxt
    return out
