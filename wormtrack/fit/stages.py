"""The fit as a sequence of named stages on one object that holds its state.

:func:`~wormtrack.fit.fit_model` runs them in order (see the package docstring for
the method): :meth:`FitRun.global_search`, :meth:`~FitRun.local_polish`,
:meth:`~FitRun.joint_polish`, :meth:`~FitRun.walk`, :meth:`~FitRun.guard`,
:meth:`~FitRun.hold_rests`, :meth:`~FitRun.scan`, :meth:`~FitRun.curvature`,
:meth:`~FitRun.widen` and :meth:`~FitRun.result`. Setting up (checking the
arguments, cutting the record at its rests, the vector searched) is the
constructor's work.

The vector searched, ``z``, holds the free parameters' logarithms, then the time
offset and the extension offset. The state the stages hand on is explicit:
``z_best``/``best_cost`` (the optimum so far), ``rests`` (the rest positions the
segments start from: measured, then fitted jointly with the parameters),
``prior_sd`` (the width of the relaxed-start prior), ``evaluated`` (every batch
costed, for the likelihood-ratio interval) and what each stage adds for the ones
after it.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np
import pandas as pd
import scipy.optimize
import scipy.stats

from wormtrack.errors import InputError, WormtrackError, check_all
from wormtrack.fit.intervals import (CHI2_95_1DOF, envelope_range, loss_rho, response_surface, uncertainty,
                                     why_not_identifiable)
from wormtrack.fit.io import TRAJECTORY_COLUMNS
from wormtrack.fit.noise import ResidualBlocks, estimate_residual_noise
from wormtrack.fit.options import DEFAULT_BOUNDS, FREE_PARAMETERS, FitOptions
from wormtrack.fit.progress import Progress
from wormtrack.fit.rests import find_rests, noise_from_differences, windowed_slope
from wormtrack.fit.result import FitResult
from wormtrack.fit.search import cma_es, cost_scans, latin_hypercube
from wormtrack.fit.shooting import ShootingProblem
from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams
from wormtrack.schema import FIT_SEGMENT_COLUMNS, POSITION_COLUMNS, TIME, require_columns
from wormtrack.simulate import SimOptions, simulate

__all__ = ["FitRun"]



def _check_free_and_bounds(free: Sequence[str], fixed: RobotParams, bounds: Mapping[str, Sequence[float]] | None,
                           initial: Mapping[str, float] | None) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(free, str):
        free = tuple(s.strip() for s in free.split(",") if s.strip())
    free = tuple(free)
    problems = [f"unknown free parameter {name!r} (choose from {', '.join(FREE_PARAMETERS)})"
                for name in free if name not in FREE_PARAMETERS]
    problems += [f"free parameter {name!r} given twice" for name in sorted(set(free)) if free.count(name) > 1]
    problems.append(None if free else "no free parameters")
    bounds = dict(bounds or {})
    problems += [f"bounds given for {name!r}, which is not free" for name in bounds if name not in free]
    initial = dict(initial or {})
    problems += [f"initial value given for {name!r}, which is not free" for name in initial if name not in free]
    check_all(problems, context="fit_model")
    lo, hi, start_values = [], [], []
    for name in free:
        b = bounds.get(name, DEFAULT_BOUNDS[name])
        try:
            low, high = (float(v) for v in b)
        except (TypeError, ValueError):
            problems.append(f"bounds of {name!r} must be (low, high), got {b!r}")
            continue
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            problems.append(f"bounds of {name!r} must be finite with 0 < low < high (non-physical otherwise), "
                            f"got ({low:g}, {high:g})")
        if name == "mu_k_ratio" and high > 1:
            problems.append(f"bounds of 'mu_k_ratio' cannot exceed 1 (kinetic above static friction), got {high:g}")
        start = initial.get(name)
        if start is None:
            start = getattr(fixed, name)
            if start is None:  # per-anchor and kinetic overrides start from the shared values
                start = {"front_mu_s_high": fixed.mu_s_high, "front_mu_s_low": fixed.mu_s_low,
                         "mu_k_high": fixed.mu_k_ratio * fixed.mu_s_high,
                         "mu_k_low": fixed.mu_k_ratio * fixed.mu_s_low}[name]
        try:
            start = float(start)
        except (TypeError, ValueError):
            problems.append(f"starting value of {name!r} must be a number, got {start!r}")
            continue
        if not (math.isfinite(start) and low <= start <= high):
            problems.append(f"starting value of {name!r} ({start:g}) lies outside its bounds ({low:g}, {high:g})")
        lo.append(low)
        hi.append(high)
        start_values.append(start)
    check_all(problems, context="fit_model")
    return free, np.log(lo), np.log(hi), np.log(start_values)


def _make_params(fixed: RobotParams, free: tuple[str, ...], theta: np.ndarray) -> RobotParams | None:
    try:
        return fixed.replace(**{name: float(v) for name, v in zip(free, theta)})
    except WormtrackError:
        return None  # e.g. kinetic above static friction: the candidate is rejected


def _estimate_offset(t: np.ndarray, back: np.ndarray, front: np.ndarray, inputs: ActuationInputs,
                     params: RobotParams, simulation: SimOptions, width: int, lo: float, hi: float) -> float:
    """Offset in [lo, hi] maximising the correlation of measured and simulated casing speeds."""
    sim = simulate(params, inputs, options=simulation)
    t_in = inputs.t_s
    speed_sim = np.abs(sim.states[:, 2]) + np.abs(sim.states[:, 3])
    with np.errstate(invalid="ignore"):
        speed = np.nan_to_num(np.abs(windowed_slope(t, back, width))) + np.nan_to_num(np.abs(windowed_slope(t, front, width)))
    # Average the simulated speed over the same window, so that both are alike.
    dt = float(np.median(np.diff(t)))
    kernel = max(1, int(round(width * dt / inputs.ts)))
    smooth = np.convolve(speed_sim, np.ones(kernel) / kernel, mode="same")
    step = max(0.005, inputs.ts)
    offsets = np.arange(lo, hi + step / 2, step)
    meas = speed - speed.mean()
    grid = t[None, :] + offsets[:, None]
    sims = np.interp(grid, t_in, smooth, left=smooth[0], right=smooth[-1])
    sims -= sims.mean(axis=1, keepdims=True)
    denom = np.linalg.norm(sims, axis=1) * np.linalg.norm(meas)
    with np.errstate(invalid="ignore", divide="ignore"):
        scores = np.where(denom > 0, sims @ meas / denom, -np.inf)
    best = float(scores.max())
    if not np.isfinite(best):
        return float(np.clip(0.0, lo, hi))
    # Periodic gaits correlate at every period: among near-equal peaks take the smallest |offset|.
    near = np.flatnonzero(scores >= best - 0.01 * abs(best))
    return float(offsets[near[np.argmin(np.abs(offsets[near]))]])




class FitRun:
    """One run of :func:`~wormtrack.fit.fit_model`: the data, the vector searched and the stages' state.

    Parameters
    ----------
    trajectory, inputs, free, fixed, initial, bounds, time_offset, options, progress
        As :func:`~wormtrack.fit.fit_model` takes them; checked here, before any work.
    """

    def __init__(self, trajectory: pd.DataFrame, inputs: ActuationInputs, *, free: Sequence[str], fixed: RobotParams,
                 initial: Mapping[str, float] | None, bounds: Mapping[str, Sequence[float]] | None,
                 time_offset: float | Literal["estimate"], options: FitOptions, progress: Progress | None) -> None:
        self.started = time.perf_counter()
        self.inputs, self.fixed, self.options, self.progress = inputs, fixed, options, progress
        self.stages: list[tuple[str, float, int]] = []
        self._models: dict[bytes, RobotParams | None] = {}
        self.evaluated: list[tuple[np.ndarray, np.ndarray]] = []
        self._check(trajectory, free, initial, bounds, time_offset)
        self._cut_at_rests()
        self._set_up_search(time_offset)
        self.mark("setup")

    # ------------------------------------------------------------------ setup

    def _check(self, trajectory, free, initial, bounds, time_offset) -> None:
        """Every argument, before any work; the trajectory's usable rows."""
        inputs, fixed = self.inputs, self.fixed
        is_frame = isinstance(trajectory, pd.DataFrame)
        check_all([None if is_frame else "trajectory must be a DataFrame",
                   None if isinstance(inputs, ActuationInputs) else "inputs must be ActuationInputs (see load_actuation)",
                   None if isinstance(fixed, RobotParams) else "`fixed` must be RobotParams",
                   None if isinstance(self.options, FitOptions) else "`options` must be FitOptions",
                   None if time_offset == "estimate"
                   or (isinstance(time_offset, (int, float)) and math.isfinite(time_offset))
                   else f"`time_offset` must be a number of seconds or 'estimate', got {time_offset!r}"],
                  context="fit_model")
        require_columns(trajectory, TRAJECTORY_COLUMNS, context="fit_model: the trajectory")
        self.free, self.log_lo, self.log_hi, self.log_start = _check_free_and_bounds(free, fixed, bounds, initial)
        check_all([None if math.isclose(inputs.ts, fixed.ts, rel_tol=1e-6)
                   else f"inputs are sampled every {inputs.ts:g} s but `fixed.ts` is {fixed.ts:g} s"], context="fit_model")
        table = trajectory[list(TRAJECTORY_COLUMNS)].apply(pd.to_numeric, errors="coerce").astype(float)
        self.table = table[np.isfinite(table[TIME].to_numpy())].sort_values(TIME).reset_index(drop=True)
        t = self.t = self.table[TIME].to_numpy()
        back, front = self.back, self.front = self.table["back_x_m"].to_numpy(), self.table["front_x_m"].to_numpy()
        check_all(
            [
                None if t.size >= 10 else f"trajectory has only {t.size} samples with a time",
                None if t.size < 2 or np.all(np.diff(t) > 0) else "trajectory times must not repeat",
                None if np.isfinite(back).sum() >= 10 and np.isfinite(front).sum() >= 10
                else "trajectory has fewer than 10 valid positions of a casing",
            ],
            context="fit_model",
        )
        self.start_params = _make_params(fixed, self.free, np.exp(self.log_start))
        check_all([None if self.start_params is not None else "the starting values give invalid RobotParams "
                   "(kinetic above static friction?)"], context="fit_model")

    def _cut_at_rests(self) -> None:
        """The rests, the noise, the origin (the first rest) and enough movement between rests."""
        options, t = self.options, self.t
        self.dt = float(np.median(np.diff(t)))
        rests, noise = find_rests(self.table, window_s=options.rest_window_s, min_rest_s=options.min_rest_s,
                                  speed_m_s=options.rest_speed_m_s)
        if rests.empty:
            raise InputError("fit_model: no moment with both casings at rest in the trajectory; the fit cuts the "
                             "record at rests (positions must be in metres; else set `rest_speed_m_s`)")
        if not (np.isfinite(noise) and noise > 0):
            noise = noise_from_differences(self.back)
        self.noise = max(float(noise) if np.isfinite(noise) else 1e-4, options.min_noise_m)
        self.origin = rests[["back_x_m", "front_x_m"]].to_numpy()[0].copy()
        self.rest_table = rests.assign(back_x_m=rests["back_x_m"] - self.origin[0],
                                       front_x_m=rests["front_x_m"] - self.origin[1])
        self.back_rel, self.front_rel = self.back - self.origin[0], self.front - self.origin[1]
        stops = list(self.rest_table["first"].iloc[1:]) + [t.size - 1]
        moving = 0
        for last, stop in zip(self.rest_table["last"], stops):
            span = [np.nanmax(x[last:stop + 1]) - np.nanmin(x[last:stop + 1]) for x in (self.back_rel, self.front_rel)
                    if np.isfinite(x[last:stop + 1]).any()]
            moving += bool(span and max(span) > 10 * self.noise)
        if moving < options.min_segments:
            raise InputError(
                f"fit_model: too few strides to identify friction: {moving} movement phase(s) between rests, at "
                f"least {options.min_segments} needed (`min_segments`; two strides of the table-1 gait); record longer"
            )

    def _offset_range(self, time_offset) -> tuple[bool, float, float]:
        """Whether the time offset is estimated, and its range (the inputs must cover the video)."""
        t = self.t
        t_in_end = float(self.inputs.t_s[-1])
        estimate = time_offset == "estimate"
        off_lo, off_hi = (float(v) for v in self.options.offset_range_s) if estimate else (float(time_offset),) * 2
        # Before the log the robot idles; after it the last inputs are held for `input_hold_s` (a log that
        # stops with the video must not pin the offset at 0, the estimate on the edge of its range).
        off_hi = min(off_hi, t_in_end - t[-1] + self.options.input_hold_s)
        if off_hi < off_lo - 1e-12:
            raise InputError(
                f"fit_model: the inputs end at {t_in_end:.2f} s (their last sample held for `input_hold_s` = "
                f"{self.options.input_hold_s:g} s more) but the video needs them until "
                f"{t[-1] + off_lo:.2f} s (video {t[-1] - t[0]:.2f} s, time offset "
                f"{'at least ' if estimate else ''}{off_lo:g} s): inputs shorter than the trajectory"
            )
        return estimate, off_lo, off_hi

    def _set_up_search(self, time_offset) -> None:
        """The segments (:class:`ShootingProblem`), the vector searched, its box and steps, the prior."""
        options, t, noise = self.options, self.t, self.noise
        estimate, off_lo, off_hi = self._offset_range(time_offset)
        width = max(3, int(round(options.rest_window_s / self.dt)) | 1)
        problem = self.problem = ShootingProblem(
            t, self.back_rel, self.front_rel, self.rest_table, self.inputs, options.simulation,
            half_window_s=(width // 2) * self.dt, max_runs_per_call=options.max_runs_per_call)
        offset0 = (_estimate_offset(t, self.back, self.front, self.inputs, self.start_params, options.simulation, width,
                                    off_lo, off_hi)
                   if estimate and off_hi > off_lo else off_lo)
        n_free = self.n_free = len(self.free)
        self.i_off, self.i_ext = n_free, n_free + 1
        e_max = options.max_extension_offset_m
        self.z_lo = np.concatenate([self.log_lo, [off_lo, -e_max]])
        self.z_hi = np.concatenate([self.log_hi, [off_hi, e_max]])
        self.active = np.ones(n_free + 2, dtype=bool)
        self.active[self.i_off] = estimate and off_hi > off_lo
        self.physical = np.zeros(n_free + 2, dtype=bool)
        self.physical[:n_free] = True
        self.k_act = int(self.active.sum())
        self.steps = np.concatenate([np.full(n_free, options.fd_step), [options.offset_step_s, options.extension_step_m]])
        self.z_start = np.concatenate([self.log_start, [offset0, 0.0]])
        self.f_scale = options.f_scale_sigmas * noise
        # A relaxed first rest fixes the extension offset to the precision of its positions.
        self.e0_sd = noise * math.sqrt(2.0 / max(int(self.rest_table["n_valid"].iloc[0]), 1))
        self.prior_sd = self.e0_sd  # then, once the starts are fitted, tight
        self.n_seg = problem.n_seg
        self.valid_all = np.append(problem.valid, True)
        self.cluster = np.append(problem.segment_of_residual(), problem.n_seg)
        self.seg_rows = np.append(problem.segment_of_residual(), 0)  # the prior row belongs to the first rest
        self.measured_rests = problem.x0[:, :2].copy()
        self.rests = self.measured_rests.copy()

    def mark(self, stage: str) -> None:
        """Record the end of a stage (name, elapsed s, simulations so far) and report it."""
        self.stages.append((stage, time.perf_counter() - self.started, int(self.problem.n_simulations)))
        if self.progress is not None:
            self.progress(*self.stages[-1])

    # ------------------------------------------------------------------ costs

    def residual_batch(self, zs: Sequence[np.ndarray], starts: Sequence[np.ndarray] | None = None) -> np.ndarray:
        """Residuals of full vectors, from ``starts`` (default: the current rests); the relaxed-start prior is one more."""
        n_free, i_off, i_ext = self.n_free, self.i_off, self.i_ext
        zs = np.asarray(zs, dtype=float).reshape(-1, n_free + 2)
        params = [self._model_at(z[:n_free]) for z in zs]
        if starts is None:
            res = self.problem.residuals(params, zs[:, i_off], zs[:, i_ext], [self.rests] * len(zs))
            first = np.tile(self.rests[0], (len(zs), 1))
        else:
            res = self.problem.residuals(params, zs[:, i_off], zs[:, i_ext], starts)
            first = np.array([p[0] for p in starts])
        if self.options.relaxed_start:
            # The spring is at its rest length at the first rest: simulated extension 0 there.
            prior = (first[:, 1] - first[:, 0] - zs[:, i_ext])[:, None] * (self.noise / self.prior_sd)
        else:
            prior = np.zeros((len(zs), 1))
        return np.hstack([res, prior])

    def _model_at(self, log_theta: np.ndarray) -> RobotParams | None:
        """The model at log-parameters ``log_theta``; cached, as a polish costs one point from many starts."""
        key = log_theta.tobytes()
        model = self._models.get(key, False)
        if model is False:
            if len(self._models) >= 4096:
                self._models.clear()
            model = self._models[key] = _make_params(self.fixed, self.free, np.exp(log_theta))
        return model

    def robust_cost(self, res: np.ndarray) -> np.ndarray:
        """The robust cost of residual rows (scipy's ``0.5 f² Σ rho``)."""
        rho, _ = loss_rho((res / self.f_scale) ** 2, self.options.loss)
        return 0.5 * self.f_scale**2 * rho.sum(axis=-1)

    def cost_of(self, zs: Sequence[np.ndarray]) -> np.ndarray:
        """Costs of full vectors from the current rests; every batch is kept for the likelihood-ratio interval."""
        zs = np.asarray(zs, dtype=float).reshape(-1, self.n_free + 2)
        costs = self.robust_cost(self.residual_batch(zs))
        self.evaluated.append((zs, costs))
        return costs

    def cost_on(self, mask: np.ndarray, base: np.ndarray) -> Callable[[Sequence[np.ndarray]], np.ndarray]:
        """Cost of sub-vectors over ``mask`` with the other coordinates from ``base``."""
        def cost_sub(us: Sequence[np.ndarray]) -> np.ndarray:
            zs = np.tile(base, (len(us), 1))
            zs[:, mask] = np.asarray(us, dtype=float)
            return self.cost_of(zs)
        return cost_sub

    def cma_on(self, mask: np.ndarray, base: np.ndarray, sigma0: float, seed_shift: int = 1) -> tuple[np.ndarray, float]:
        """CMA-ES over the coordinates of ``mask`` from ``base``; the best full vector and its cost."""
        options, steps = self.options, self.steps
        u, cost, _ = cma_es(self.cost_on(mask, base), base[mask], steps[mask] / options.fd_step, self.z_lo[mask],
                            self.z_hi[mask], population=options.cma_population, generations=options.cma_generations,
                            sigma0=sigma0, tol=options.cma_tol, seed=options.seed + seed_shift,
                            stall_generations=options.cma_stall_generations,
                            stall_cost=0.5 * options.cma_stall_chi2 * self.noise**2)  # chi-square = 2 cost / noise^2
        z = base.copy()
        z[mask] = u
        return z, cost

    # ------------------------------------------------------------------ the joint problem (parameters and rests)

    def _unpack(self, v: np.ndarray, mask: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = base.copy()
        k = int(mask.sum())
        z[mask] = v[:k]
        return z, v[k:].reshape(self.n_seg, 2)

    def fun_joint(self, v: np.ndarray, mask: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Residuals of a joint vector: ``z`` over ``mask`` (the rest from ``base``), then every rest position."""
        z, pos = self._unpack(np.asarray(v, dtype=float), mask, base)
        return self.residual_batch([z], [pos])[0]

    def jac_joint(self, v: np.ndarray, mask: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Batched central-difference Jacobian of :meth:`fun_joint` (one-sided at a bound)."""
        steps, z_lo, z_hi, n_seg = self.steps, self.z_lo, self.z_hi, self.n_seg
        h_pos = self.options.extension_step_m
        z, pos = self._unpack(np.asarray(v, dtype=float), mask, base)
        idx = np.flatnonzero(mask)
        points, starts, h = [], [], np.empty(idx.size)
        for k, j in enumerate(idx):
            up, down = z.copy(), z.copy()
            up[j] = min(z[j] + steps[j], z_hi[j])
            down[j] = max(z[j] - steps[j], z_lo[j])
            h[k] = up[j] - down[j]
            points += [up, down]
            starts += [pos, pos]
        for col in (0, 1):
            # One shift of every rest at once: each moves only its own segment.
            shift = np.zeros_like(pos)
            shift[:, col] = h_pos
            points += [z, z]
            starts += [pos + shift, pos - shift]
        res = self.residual_batch(points, starts)
        jac = np.zeros((res.shape[1], idx.size + 2 * n_seg))
        for k in range(idx.size):
            if h[k] > 0:
                jac[:, k] = (res[2 * k] - res[2 * k + 1]) / h[k]
        for col in (0, 1):
            d = (res[2 * idx.size + 2 * col] - res[2 * idx.size + 2 * col + 1]) / (2 * h_pos)
            jac[np.arange(d.size), idx.size + 2 * self.seg_rows + col] = d
        return jac

    def joint_uncertainty(self, z: np.ndarray) -> dict[str, Any]:
        """:func:`uncertainty` of the active coordinates and every rest at ``z`` and the current rests."""
        v = np.concatenate([z[self.active], self.rests.ravel()])
        return uncertainty(self.fun_joint(v, self.active, z), self.jac_joint(v, self.active, z), self.valid_all,
                           self.cluster, self.options.loss, self.f_scale, self.residual_blocks)

    def polish(self, z: np.ndarray, max_nfev: int | None = None, mask: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Least-squares polish of ``z`` over ``mask`` (default: the active coordinates) and of the rests.

        The rests then hold the fitted positions (the measured ones if the polish did not lower the cost).
        """
        options, n_seg = self.options, self.n_seg
        mask = self.active if mask is None else mask
        max_nfev = options.max_nfev if max_nfev is None else max_nfev
        v0 = np.concatenate([z[mask], self.rests.ravel()])
        v_best = v0
        cost_v0 = float(self.robust_cost(self.fun_joint(v0, mask, z)[None, :])[0])
        if max_nfev:
            v_lo = np.concatenate([self.z_lo[mask], np.full(2 * n_seg, -np.inf)])
            v_hi = np.concatenate([self.z_hi[mask], np.full(2 * n_seg, np.inf)])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                polished = scipy.optimize.least_squares(
                    self.fun_joint, v0, jac=self.jac_joint, bounds=(v_lo, v_hi), method="trf", loss=options.loss,
                    f_scale=self.f_scale, max_nfev=max_nfev, args=(mask, z),
                    x_scale=np.concatenate([self.steps[mask] / options.fd_step, np.full(2 * n_seg, 1e-4)]),
                    xtol=1e-6, ftol=1e-9, gtol=1e-9,
                )
            if float(self.robust_cost(self.fun_joint(polished.x, mask, z)[None, :])[0]) < cost_v0:
                v_best = polished.x
        z_new, pos_new = self._unpack(v_best, mask, z)
        self.rests = pos_new.copy()
        return z_new, float(self.robust_cost(self.fun_joint(v_best, mask, z)[None, :])[0])

    def _distinct_candidates(self, n: int, taken: list[np.ndarray]) -> list[np.ndarray]:
        """The ``n`` best global candidates each more than 5 % of the box from the others and from ``taken``."""
        n_free, width = self.n_free, self.box_hi - self.box_lo + 1e-12
        chosen: list[np.ndarray] = []
        for i in np.argsort(self.costs):
            if len(chosen) >= n:
                break
            if all(np.max(np.abs(self.candidates[i, :n_free] - p[:n_free]) / width) > 0.05 for p in taken + chosen):
                chosen.append(self.candidates[i])
        return chosen

    # ------------------------------------------------------------------ the stages

    def global_search(self) -> None:
        """A Latin hypercube of the physical parameters around the start, costed in batches."""
        options, n_free = self.options, self.n_free
        span = math.log(options.search_span)
        self.box_lo = np.maximum(self.log_lo, self.log_start - span)
        self.box_hi = np.minimum(self.log_hi, self.log_start + span)
        self.candidates = np.tile(self.z_start, (options.n_global + 1, 1))
        self.candidates[1:, :n_free] = latin_hypercube(self.box_lo, self.box_hi, options.n_global, options.seed)
        self.costs = self.cost_of(self.candidates)
        self.picks = self._distinct_candidates(options.n_refine, [])
        self.mark("global")

    def local_polish(self) -> None:
        """CMA-ES on the physical parameters (offsets held) of each pick, then on everything, with restarts."""
        options, physical, active = self.options, self.physical, self.active
        stage1 = [self.cma_on(physical, p, options.cma_sigma) for p in self.picks]
        z_best, best_cost = min(stage1, key=lambda s: s[1])
        z_best, best_cost = min([(z_best, best_cost), self.cma_on(active, z_best, options.cma_sigma / 3)],
                                key=lambda s: s[1])
        # Restarts with a wider step from the optimum look for a second mode of the likelihood (the
        # extension offset, mu_s_low and mu_s_high can trade against each other across a stick/slip barrier).
        for restart in range(options.restarts):
            z_r, _ = self.cma_on(physical, z_best, 2 * options.cma_sigma, seed_shift=20 + restart)
            z_r, cost_r = self.cma_on(active, z_r, options.cma_sigma / 3, seed_shift=40 + restart)
            if cost_r < best_cost:
                z_best, best_cost = z_r, cost_r
        self.z_best, self.best_cost = z_best, best_cost
        self.mark("local")

    def joint_polish(self) -> None:
        """Parameters and every rest position fitted together (errors in the starts are errors too)."""
        options = self.options
        self.prior_sd = min(self.e0_sd, self.noise * 1e-2)
        self.z_best, self.best_cost = self.polish(self.z_best)
        # With the rests fitted the cost's valleys move: search the parameters again from there.
        for round_ in range(options.alternations):
            z_r, _ = self.cma_on(self.physical, self.z_best, 2 * options.cma_sigma, seed_shift=60 + round_)
            saved = self.rests.copy()
            z_r, cost_r = self.polish(z_r)
            if cost_r < self.best_cost:
                self.z_best, self.best_cost = z_r, cost_r
            else:
                self.rests = saved
        self.mark("joint")

    def walk(self) -> None:
        """A walk along mu_s_low, everything else refitted at each step; a lower point found is adopted.

        The optimum found can be a local one, a few chi-square units above a better one 5-15 % away in
        mu_s_low, with mu_s_high, the rests and the offsets moved with it: a walk in small steps crosses
        the stick/slip ridges between them that a polish from the optimum does not. Its points, each a
        joint fit, also feed the interval (:meth:`widen`).
        """
        options = self.options
        self.path_points: list[tuple[np.ndarray, float]] = []
        if options.path_steps and "mu_s_low" in self.free:
            j_low = self.free.index("mu_s_low")
            held = self.active.copy()
            held[j_low] = False
            for _ in range(options.path_rounds):  # again from a point adopted: the better basin may go on
                z_before = self.z_best
                self._walk_round(j_low, held)
                if self.z_best is z_before:
                    break
        self.mark("path")

    def _walk_round(self, j_low: int, held: np.ndarray) -> None:
        options, k_act, n_seg, noise = self.options, self.k_act, self.n_seg, self.noise
        active, z_lo, z_hi = self.active, self.z_lo, self.z_hi
        z_best = self.z_best
        x0_start = self.rests.copy()
        cov_low = self.joint_uncertainty(z_best)["cov"][:, j_low]
        # Each step first moves everything by its regression on mu_s_low (the valley's direction).
        slope = np.zeros(k_act + 2 * n_seg)
        slope[j_low] = 1.0
        if np.isfinite(cov_low).all() and cov_low[j_low] > 0:
            slope = cov_low / cov_low[j_low]
        # A rest the cost is nearly flat in has a huge regression: at most half a noise deviation a step.
        slope[k_act:] = np.clip(slope[k_act:], -0.5 * noise / options.path_step, 0.5 * noise / options.path_step)
        lowest_per_side = []
        for side in (1.0, -1.0):
            z_walk = z_best.copy()
            self.rests = x0_start.copy()
            walk = []
            for _ in range(options.path_steps):
                step = side * options.path_step
                z_walk = z_walk.copy()
                z_walk[active] = np.clip(z_walk[active] + step * slope[:k_act], z_lo[active], z_hi[active])
                self.rests = self.rests + step * slope[k_act:].reshape(n_seg, 2)
                z_walk, cost_walk = self.polish(z_walk, max_nfev=options.path_nfev, mask=held)
                walk.append((z_walk.copy(), cost_walk, self.rests.copy()))
            self.path_points += [(z, c) for z, c, _ in walk]
            lowest_per_side.append(min(walk, key=lambda w: w[1]))
        self.rests = x0_start
        for z_w, cost_w, x0_w in lowest_per_side:
            if cost_w < self.best_cost:
                self.rests = x0_w
                z_f, cost_f = self.polish(z_w, max_nfev=options.guard_nfev)
                if cost_f < self.best_cost:
                    self.z_best, self.best_cost, x0_start = z_f, cost_f, self.rests.copy()
                self.rests = x0_start

    def guard(self) -> None:
        """The next distinct global candidates, polished: one lower is adopted, one as low widens the interval."""
        options, physical = self.options, self.physical
        self.alternatives: list[tuple[np.ndarray, float]] = []
        if options.n_guard:
            extra = self._distinct_candidates(options.n_guard, self.picks + [self.z_best])
            found: list[tuple[np.ndarray, float, np.ndarray]] = []
            # The rests fitted to the optimum favour it (a start in the other basin, polished with them,
            # slides back): each start is polished jointly from the measured rests, and joint optima compared.
            x0_best = self.rests.copy()
            for cand in extra:
                self.rests = self.measured_rests.copy()
                z_g = cand.copy()
                z_g[~physical] = self.z_best[~physical]  # the offsets of the optimum: only the physical mode differs
                z_g, cost_g = self.polish(z_g, max_nfev=options.guard_nfev)
                found.append((z_g, cost_g, self.rests.copy()))
            self.rests = x0_best
            if found:
                z_g, cost_g, x0_g = min(found, key=lambda f: f[1])
                if cost_g < self.best_cost:
                    found.append((self.z_best, self.best_cost, self.rests.copy()))
                    self.z_best, self.best_cost = z_g, cost_g
                    self.rests = x0_g
                self.alternatives = [(z, c) for z, c, _ in found if c >= self.best_cost and z is not self.z_best]
        self.mark("guard")

    def hold_rests(self) -> None:
        """The rests stay at their joint fit from here on: their share of the uncertainty, the cost afresh."""
        self.joint_stats = self.joint_uncertainty(self.z_best)
        self.evaluated.clear()  # the likelihood-ratio interval reads only costs with these rests
        self.best_cost = float(self.cost_of([self.z_best])[0])
        self._residuals: dict[bytes, np.ndarray] = {}
        self.mark("polish")

    def scan(self) -> None:
        """One-dimensional cost scans through the optimum, near and across the whole box (the physical
        parameters, ``2 n_scan`` points: where stick/slip makes the cost rugged, its floor sets the interval);
        a lower point restarts CMA-ES once."""
        options, active = self.options, self.active
        self.scans: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.wide_scans: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        wide = active & self.physical
        # Across what the global search spans around the start, here around the optimum, within the bounds.
        span = math.log(options.search_span)
        if options.n_scan:
            for attempt in range(4):
                sub_scans, _, better = cost_scans(self.cost_on(active, self.z_best), self.z_best[active],
                                                  self.z_lo[active], self.z_hi[active], 5 * self.steps[active],
                                                  options.n_scan)
                self.scans = {int(np.flatnonzero(active)[j]): v for j, v in sub_scans.items()}
                wide_scans, _, better_wide = cost_scans(self.cost_on(wide, self.z_best), self.z_best[wide],
                                                        self.z_lo[wide], self.z_hi[wide],
                                                        np.full(int(wide.sum()), span), 2 * options.n_scan)
                self.wide_scans = {int(np.flatnonzero(wide)[j]): v for j, v in wide_scans.items()}
                if better is None and better_wide is not None:
                    better = self.z_best[active].copy()
                    better[wide[active]] = better_wide
                if better is None or attempt == 3:
                    break  # the fourth round only scans: the intervals read scans through the point they report
                z_better = self.z_best.copy()
                z_better[active] = better
                # The lower point itself stands if CMA-ES from it finds nothing lower (a narrow tooth of the cost);
                # the third round only moves there, and the fourth scans through it.
                candidates = [(self.best_cost, self.z_best), (float(self.cost_of([z_better])[0]), z_better)]
                if attempt < 2:
                    candidates.append(self.cma_on(active, z_better, options.cma_sigma / 3)[::-1])
                self.best_cost, self.z_best = min(candidates, key=lambda pair: pair[0])
        self.mark("scans")

    def _residual_at(self, z: np.ndarray) -> np.ndarray:
        key = np.asarray(z, dtype=float).tobytes()
        if key not in self._residuals:
            self._residuals[key] = self.residual_batch([z])[0]
        return self._residuals[key]

    def _uncertainty_at(self, z: np.ndarray) -> dict[str, Any]:
        """:func:`uncertainty` of the active coordinates at ``z``, the rests held."""
        res = self._residual_at(z)
        v = np.concatenate([z[self.active], self.rests.ravel()])
        jac = self.jac_joint(v, self.active, z)[:, :self.k_act]
        return uncertainty(res, jac, self.valid_all, self.cluster, self.options.loss, self.f_scale)

    @functools.cached_property
    def residual_blocks(self) -> ResidualBlocks:
        """Casing, segment and frame of every residual (the relaxed-start prior row in no series)."""
        problem = self.problem
        n = problem.index.size
        return ResidualBlocks(np.concatenate([np.zeros(n, dtype=int), np.ones(n, dtype=int), [-1]]),
                              np.append(problem.segment_of_residual(), problem.n_seg),
                              np.concatenate([problem.index, problem.index, [0]]))

    def _correlation_factor(self) -> None:
        """How much the residuals' correlation over frames inflates each variance (``kappa``, at least 1).

        The ratio of the joint fit's variance for residuals correlated as measured
        (:mod:`~wormtrack.fit.noise`) to the white-noise one; ``kappa_lr``, the largest over the physical
        parameters, scales the chi-square of the likelihood-ratio thresholds alike.
        """
        joint, k_act = self.joint_stats, self.k_act
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = (joint["sigma_correlated"][:k_act] / joint["sigma_white"][:k_act]) ** 2
        self.kappa = np.where(np.isfinite(ratio), np.maximum(ratio, 1.0), 1.0)
        # One threshold serves every direction of the parameter space, so it must hold for the direction whose
        # noise is most inflated: with the median, a friction whose data are only a lower bound (anchors that
        # never slip) got an interval of +-3 % that missed the truth by 30 % on a rendered crawl.
        self.kappa_lr = float(np.max(self.kappa[:self.n_free]))
        # Residuals correlated over frames are worth fewer samples: their chi-square differences shrink by kappa.
        self.s2_lr = self.s2 * self.kappa_lr

    def _combined_sigma(self, sigma_surface: np.ndarray | None = None) -> np.ndarray:
        """The curvature's sigma: the white-noise ones (rests held, joint, response surface) times sqrt(kappa),
        or the sandwich clustered by segment, whichever is larger."""
        held, joint, k_act = self.stats, self.joint_stats, self.k_act
        white = np.maximum(held["sigma_white"], joint["sigma_white"][:k_act])
        if sigma_surface is not None:
            white = np.maximum(white, sigma_surface)
        cluster = np.maximum(held["sigma_cluster"], joint["sigma_cluster"][:k_act])
        return np.maximum(np.sqrt(self.kappa) * white, cluster)

    def curvature(self) -> None:
        """The curvature's sigma: the Jacobian's (clustered sandwich), the joint one's, the response surface's,
        for residuals correlated over frames as measured."""
        options, active, k_act = self.options, self.active, self.k_act
        joint_sigma = self.joint_stats["sigma"][:k_act]
        self.stats = self._uncertainty_at(self.z_best)
        self.s2 = s2 = self.stats["s2"]
        self._correlation_factor()
        # The joint Jacobian carries the uncertainty of the rest positions into the parameters.
        self.sigma = self._combined_sigma()
        names = [name for name, a in zip(list(self.free) + ["time_offset_s", "extension_offset_m"], active) if a]
        self.parts: dict[str, Any] = {"names": names, "sigma_jacobian": self.stats["sigma"].copy(),
                                      "sigma_joint": joint_sigma.copy(), "kappa": self.kappa.copy(),
                                      "kappa_lr": self.kappa_lr}
        if options.n_surface:
            z_best = self.z_best
            cov0 = np.where(np.isfinite(self.stats["cov"]), self.stats["cov"], 0.0)
            cov0[np.diag_indices(cov0.shape[0])] = np.where(np.isfinite(self.sigma), self.sigma, np.inf) ** 2
            chi2_sub = lambda us: 2 * self.cost_on(active, z_best)(us) / s2  # noqa: E731
            surface = response_surface(chi2_sub, z_best[active], 2 * self.best_cost / s2, cov0, self.steps[active],
                                       self.z_lo[active], self.z_hi[active], options.n_surface,
                                       options.surface_rounds, options.seed + 2)
            if surface["cov"] is not None:
                centre = z_best.copy()
                centre[active] = surface["centre"]
                centre_cost = float(self.cost_of([centre])[0])
                # The quadratic's minimum averages over the stick/slip ruggedness; keep it if the data agree.
                if 2 * (centre_cost - self.best_cost) / self.s2_lr <= 1.0:
                    self.z_best = centre
                    self.stats = self._uncertainty_at(self.z_best)
                cov_rs = surface["cov"]
                sigma_rs = np.sqrt(np.where(np.isfinite(np.diag(cov_rs)), np.maximum(np.diag(cov_rs), 0.0), np.inf))
                self.sigma = self._combined_sigma(sigma_rs)
                self.parts["sigma_surface"] = sigma_rs.copy()
        self.mark("surface")
        self.res = self._residual_at(self.z_best)
        _, weight = loss_rho((self.res / self.f_scale) ** 2, options.loss)
        self.residual_noise = estimate_residual_noise(self.res, weight, self.valid_all, self.residual_blocks,
                                                      k_act + 2 * self.n_seg)
        self.parts.update(stages=self.stages, s2=s2, cost=float(self.robust_cost(self.res[None, :])[0]),
                          z=self.z_best[active].copy(), sigma=self.sigma.copy())

    def widen(self) -> None:
        """The interval: the calibrated curvature's, widened by every point the data do not tell apart.

        The cost is not quadratic where stick/slip events switch: every point evaluated within the 95 %
        likelihood-ratio threshold of the best one widens it, so do the walk's points (read at the
        calibrated level), scans still under the threshold at their ends, and a second optimum of the
        guard as good as this one.
        """
        options, active, s2 = self.options, self.active, self.s2_lr
        z_act = self.z_best[active]
        half = 1.96 * options.ci_scale * self.sigma
        ci = np.column_stack([z_act - half, z_act + half])
        all_points = np.concatenate([p for p, _ in self.evaluated])
        all_costs = np.concatenate([c for _, c in self.evaluated])
        chi2 = 2 * all_costs / s2
        threshold = float(chi2.min()) + CHI2_95_1DOF
        inside = all_points[chi2 <= threshold][:, active]
        self.parts["lr_range"] = _cover(ci, inside)
        # The walk is the profile along mu_s_low, each point a joint fit: its points widen the interval up
        # to the level the curvature's half-widths stand for (ci_scale x 1.96 sigma on a quadratic profile:
        # a rise of ci_scale^2 x 3.84), so that measured and quadratic profiles are read at one calibration.
        if self.path_points:
            walk_z = np.array([z for z, _ in self.path_points])[:, active]
            walk_chi2 = 2 * np.array([c for _, c in self.path_points]) / s2
            level = min(float(chi2.min()), float(walk_chi2.min())) + options.ci_scale**2 * CHI2_95_1DOF
            self.parts["walk_range"] = _cover(ci, walk_z[walk_chi2 <= level])
        self._cover_floors(ci, float(chi2.min()))
        for k, j in enumerate(np.flatnonzero(active)):
            if j not in self.scans:
                continue
            grid, scan_cost = self.scans[j]
            ok = 2 * scan_cost / s2 <= threshold
            # A scan still under the threshold at its end says the interval goes further.
            if ok[0] and grid[0] > self.z_lo[j]:
                ci[k, 0] = -np.inf
            if ok[-1] and grid[-1] < self.z_hi[j]:
                ci[k, 1] = np.inf
        ci = self._cover_alternatives(ci, z_act)
        self.ci = np.column_stack([np.maximum(ci[:, 0], self.z_lo[active]), np.minimum(ci[:, 1], self.z_hi[active])])
        self.parts["ci"] = self.ci.copy()

    def _cover_floors(self, ci: np.ndarray, chi2_best: float) -> None:
        """Widen ``ci`` (in place) over each physical parameter's scans (near and wide, the others at the
        optimum) to where their floor stays within the threshold plus the depth of their stick/slip teeth
        (:func:`~wormtrack.fit.intervals.envelope_range`)."""
        active, s2 = self.active, self.s2_lr
        self.parts["floor_range"], self.parts["ruggedness_chi2"] = {}, {}
        for k, j in enumerate(np.flatnonzero(active)):
            if j not in self.wide_scans:
                continue
            grids, costs = zip(*[scans[j] for scans in (self.scans, self.wide_scans) if j in scans])
            found = envelope_range(np.concatenate(grids), 2 * np.concatenate(costs) / s2, chi2_best + CHI2_95_1DOF)
            if found is None:
                continue
            low, high, depth = found
            ci[k, 0], ci[k, 1] = min(ci[k, 0], low), max(ci[k, 1], high)
            self.parts["floor_range"][self.free[j]] = (low, high)
            self.parts["ruggedness_chi2"][self.free[j]] = depth

    def _cover_alternatives(self, ci: np.ndarray, z_act: np.ndarray) -> np.ndarray:
        """A second optimum of the guard as good as this one (chi-square for every estimated quantity)
        outside the interval: the data cannot choose; cover both (the other's interval as wide as this one's)."""
        active = self.active
        self.two_optima: dict[int, float] = {}
        chi2_p = float(scipy.stats.chi2.ppf(0.95, int(active.sum())))
        self.parts["alternatives"] = []
        for z_alt, cost_alt in self.alternatives:
            delta = 2 * (cost_alt - self.best_cost) / self.s2_lr
            self.parts["alternatives"].append({"z": z_alt[active].copy(), "delta_chi2": float(delta)})
            if delta > chi2_p:
                continue
            u = z_alt[active]
            outside = (u < ci[:, 0]) | (u > ci[:, 1])
            for k, j in enumerate(np.flatnonzero(active)):
                if j < self.n_free and outside[k]:
                    self.two_optima[int(j)] = float(np.exp(u[k]))
            ci[:, 0] = np.where(outside, np.minimum(ci[:, 0], u - (z_act - ci[:, 0])), ci[:, 0])
            ci[:, 1] = np.where(outside, np.maximum(ci[:, 1], u + (ci[:, 1] - z_act)), ci[:, 1])
        self.parts["chi2_threshold_alternatives"] = chi2_p
        return ci

    def _offset_note(self) -> str:
        """A word when the time offset's estimate sits on an end of the range searched (its interval one-sided)."""
        i_off = self.i_off
        if not self.active[i_off]:
            return ""
        value, low, high = self.z_best[i_off], self.z_lo[i_off], self.z_hi[i_off]
        if min(value - low, high - value) > 1e-3 * max(self.options.offset_step_s, high - low):
            return ""
        return (f"; the time offset ({value:+.4f} s) lies on an end of the range searched ({low:+.3f}, {high:+.3f}) s:"
                f" widen `offset_range_s`, or give inputs that cover the video (`input_hold_s`)")

    def result(self) -> FitResult:
        """The estimates, their intervals and flags, the fitted model's trajectory, as a :class:`FitResult`."""
        options, free, n_free, active = self.options, self.free, self.n_free, self.active
        problem, noise, origin, t = self.problem, self.noise, self.origin, self.t
        i_off, i_ext = self.i_off, self.i_ext
        z_all = self.z_best
        ci_all = np.column_stack([z_all, z_all])
        ci_all[active] = self.ci
        sigma_all = np.zeros(z_all.size)
        sigma_all[active] = self.sigma
        theta = np.exp(z_all[:n_free])
        res = self.res[:-1]
        rms = float(np.sqrt(np.mean(res[problem.valid] ** 2)))
        fits = rms <= options.max_misfit * noise
        values = {name: float(v) for name, v in zip(free, theta)}
        ci95 = {name: (float(np.exp(ci_all[j, 0])), float(np.exp(ci_all[j, 1]))) for j, name in enumerate(free)}
        corr = np.full((z_all.size, z_all.size), np.nan)
        corr[np.ix_(active, active)] = self.stats["corr"]
        corr = corr[:n_free, :n_free]
        reasons = {name: why_not_identifiable(j, free, values, ci95, sigma_all[j], (self.log_lo[j], self.log_hi[j]),
                                              (ci_all[j, 0], ci_all[j, 1]), corr, fits, options)
                   for j, name in enumerate(free)}
        # Two optima as good whose intervals together stay within max_rel_ci give one measurement; flag
        # only those they make too uncertain, and say why.
        for j, other in self.two_optima.items():
            if reasons[free[j]]:
                reasons[free[j]] = (f"two optima fit equally well ({free[j]} {values[free[j]]:.4g} and {other:.4g}, "
                                    f"within the 95 % chi-square threshold; the interval covers both: "
                                    f"{reasons[free[j]]}); a longer record or another gait may choose")
        # Covariance in SI units from the log-parameter one (d theta = theta d log theta).
        sd = theta * sigma_all[:n_free]
        with np.errstate(invalid="ignore"):
            outer = np.outer(sd, sd)
            cov = np.where(np.isfinite(outer), np.nan_to_num(corr) * np.where(np.isfinite(outer), outer, 0.0), np.inf)
        params = _make_params(self.fixed, free, theta)
        predicted = problem.simulate_positions([params], [z_all[i_off]], [z_all[i_ext]], [self.rests])[0]
        n = problem.index.size
        simulated = pd.DataFrame({c: (t if c == TIME else np.nan) for c in POSITION_COLUMNS})
        simulated.loc[problem.index, "back_x_m"] = predicted[:n] + origin[0]
        simulated.loc[problem.index, "front_x_m"] = predicted[n:] + origin[1]
        seg_res = problem.segment_of_residual()
        segments = pd.DataFrame(dict(zip(FIT_SEGMENT_COLUMNS, (
            np.arange(problem.n_seg), t[problem.cuts], t[problem.ends - 1], self.rests[:, 0] + origin[0],
            self.rests[:, 1] + origin[1],
            [float(np.sqrt(np.mean(res[(seg_res == j) & problem.valid] ** 2))) for j in range(problem.n_seg)],
        ))))
        return FitResult(
            free=free,
            values=values,
            ci95=ci95,
            identifiable={name: not why for name, why in reasons.items()},
            not_identifiable_because={name: why for name, why in reasons.items() if why},
            correlation=corr,
            cov=cov,
            params=params,
            residual_rms_m=rms,
            noise_sigma_m=float(noise),
            time_offset_s=float(z_all[i_off]),
            time_offset_ci95_s=(float(ci_all[i_off, 0]), float(ci_all[i_off, 1])) if active[i_off] else None,
            extension_offset_m=float(z_all[i_ext]),
            n_simulations=int(problem.n_simulations),
            n_segments=int(problem.n_seg),
            seconds=float(time.perf_counter() - self.started),
            success=bool(fits and np.isfinite(res).all()),
            message=_message(reasons, fits, rms, noise, options) + self._offset_note(),
            simulated=simulated,
            measured=self.table.copy(),
            segments=segments,
            interval_parts=self.parts,
            residual_noise=self.residual_noise,
        )


def _cover(ci: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Widen ``ci`` (in place) to cover ``points`` (rows); their extent, or None if there are none."""
    if not points.size:
        return None
    low, high = points.min(axis=0), points.max(axis=0)
    ci[:, 0] = np.minimum(ci[:, 0], low)
    ci[:, 1] = np.maximum(ci[:, 1], high)
    return low, high


def _message(reasons: Mapping[str, str], fits: bool, rms: float, noise: float, options: FitOptions) -> str:
    weak = [f"{name} ({why})" for name, why in reasons.items() if why]
    if not fits:
        return (f"the model does not explain the data: residual RMS {rms * 1e3:.3f} mm is more than "
                f"{options.max_misfit:g} times the noise ({noise * 1e3:.3f} mm); no parameter is identifiable")
    if weak:
        return f"converged; not identifiable from these data: {'; '.join(weak)} (read their ci95)"
    return "converged"
