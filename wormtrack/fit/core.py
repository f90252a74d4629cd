"""fit_model: identify the lumped model's parameters from a tracked experiment.

See the package docstring (:mod:`wormtrack.fit`) for the method.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np
import pandas as pd
import scipy.optimize
import scipy.stats

from threadpoolctl import threadpool_limits

from wormtrack.errors import InputError, WormtrackError, check_all
from wormtrack.fit.io import TRAJECTORY_COLUMNS
from wormtrack.fit.rests import find_rests, noise_from_differences, windowed_slope
from wormtrack.fit.search import cma_es, cost_scans, latin_hypercube
from wormtrack.fit.shooting import ShootingProblem
from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams
from wormtrack.simulate import SimOptions, simulate

__all__ = ["FREE_PARAMETERS", "DEFAULT_BOUNDS", "DEFAULT_MAX_REL_CI", "FitOptions", "FitResult", "fit_model"]

FREE_PARAMETERS = (
    "k", "c", "mu_s_high", "mu_s_low", "mu_k_ratio", "mu_k_high", "mu_k_low", "front_mu_s_high", "front_mu_s_low",
)
"""Names of the RobotParams fields :func:`fit_model` can estimate."""

DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "k": (5.0, 20000.0),
    "c": (1e-3, 100.0),
    "mu_s_high": (0.01, 5.0),
    "mu_s_low": (0.002, 5.0),
    "mu_k_ratio": (0.05, 1.0),
    "mu_k_high": (0.005, 5.0),
    "mu_k_low": (0.001, 5.0),
    "front_mu_s_high": (0.01, 5.0),
    "front_mu_s_low": (0.002, 5.0),
}
"""Physical search bounds of each free parameter (SI units)."""

_CHI2_95_1DOF = 3.841458820694124


DEFAULT_MAX_REL_CI: dict[str, float] = {"k": 0.05, "c": 0.05, "mu_s_high": 0.03, "front_mu_s_high": 0.03}
"""Relative 95 % half-width up to which a parameter is flagged identifiable (the accuracy
targets of the fit); parameters not named here: :data:`OTHER_MAX_REL_CI`."""
OTHER_MAX_REL_CI = 0.10


def _check_max_rel_ci(limits: Any) -> list[str | None]:
    if isinstance(limits, Mapping):
        return ([f"max_rel_ci names an unknown parameter {name!r}" for name in limits if name not in FREE_PARAMETERS]
                + [None if isinstance(v, (int, float)) and v > 0 else f"max_rel_ci of {name!r} must be positive, got {v!r}"
                   for name, v in limits.items()])
    return [None if isinstance(limits, (int, float)) and limits > 0 else f"max_rel_ci must be positive, got {limits!r}"]


@dataclass(frozen=True)
class FitOptions:
    """Settings of :func:`fit_model`; the defaults suit 30 fps video of table-1 gaits.

    Parameters
    ----------
    n_global : int
        Candidates of the global (Latin hypercube) stage.
    search_span : float
        The global stage samples each parameter log-uniformly within this factor
        of its starting value, clipped to the bounds.
    n_refine : int
        Best global candidates refined by the local stage.
    restarts : int
        CMA-ES restarts from the optimum with twice the first step, looking for a
        second mode of the likelihood, before the rests are fitted.
    alternations : int
        Rounds of CMA-ES (twice the first step) and least-squares polish after
        the rests have been fitted jointly with the parameters: with the rests
        moved, the cost's valleys move too, and the first optimum (found with
        the rests at their noisy measured positions) is often not the joint one.
        A round is kept only if it lowers the cost.
    path_steps, path_step, path_nfev, path_rounds
        A walk along mu_s_low (when it is free), run once the fit has converged:
        ``path_steps`` steps of ``path_step`` in log mu_s_low on each side of the
        optimum, everything else (parameters, offsets, rests) first moved by its
        regression on mu_s_low in the joint covariance, then refitted by a
        polish of at most ``path_nfev`` evaluations with mu_s_low held. The
        lowest point of each side, if below the optimum, is polished freely and
        adopted if it stays lower, and then the walk is repeated from there (at
        most ``path_rounds`` walks). The walk is the profile likelihood along
        mu_s_low, and every point of it within ``ci_scale``² x 3.84 of the best
        cost (the rise at which a quadratic profile reaches the curvature's
        ``ci_scale`` x 1.96 sigma) widens the interval. The simulation study
        found optima 5-15 % in mu_s_low from a better one, separated by stick/
        slip ridges of a few chi-square units that a polish does not cross (see
        the Notes). 0 steps: no walk.
    n_guard, guard_nfev
        A guard against a second optimum elsewhere: the ``n_guard`` next
        distinct global candidates, each polished jointly with the rests (from
        the measured rests, at most ``guard_nfev`` evaluations; the free polish
        after the walk has as many). A start that reaches a lower cost is
        adopted; one within the 95 % chi-square threshold for the number of
        estimated quantities (noise-scaled cost) that lies outside the interval
        widens it to cover both optima with their intervals (the other's taken
        as wide as this one's); a parameter whose widened interval then fails
        the ``max_rel_ci`` rule is flagged not identifiable with the reason "two
        optima fit equally well" (two optima within the accuracy asked for are
        one measurement). 0: no guard.
    cma_population, cma_generations, cma_sigma, cma_tol
        The local CMA-ES: candidates per generation, most generations, first step
        (0.1 = 10 % in every parameter) and the step at which it stops.
    max_nfev : int
        Largest number of residual evaluations of the least-squares polish.
    fd_step : float
        Central finite-difference step in log-parameter (0.01 = 1 %), larger than
        the scale of the cost's stick/slip ruggedness.
    offset_step_s, extension_step_m : float
        Finite-difference steps of the time offset (s) and of the extension offset (m).
    loss : {"soft_l1", "huber", "cauchy", "linear"}
        Robust loss (scipy.optimize.least_squares names).
    f_scale_sigmas : float
        Scale of the robust loss, in measured-noise standard deviations.
    offset_range_s : (float, float)
        Range searched for the time offset (inputs time = video time + offset), s.
    max_extension_offset_m : float
        Largest difference between the first rest's extension and the spring's
        rest length, m (the extension offset is always estimated).
    rest_window_s, min_rest_s, rest_speed_m_s
        Rest detection: speed window, shortest rest (s) and threshold (m/s;
        ``None``: from the measured noise), see :func:`~wormtrack.fit.find_rests`.
    min_segments : int
        Fewest movement phases between rests; fewer cannot identify friction.
    max_rel_ci : float or mapping
        Largest relative half-width of the 95 % interval, ``max(hi - v, v - lo) / v``,
        of a parameter flagged identifiable: one number for all, or ``name ->
        number`` with 0.10 for the names left out. The default,
        :data:`DEFAULT_MAX_REL_CI`, is the accuracy the fit aims for (k and c
        within 5 %, mu_s_high within 3 %, the rest within 10 %): a flagged
        parameter whose interval covers the truth is within its tolerance.
    max_abs_correlation : float
        A parameter whose correlation with another free parameter exceeds this in
        magnitude is flagged not identifiable: the data then pin down a
        combination of the two, the cost is a long thin valley and its curvature
        (the basis of the interval) is not to be trusted; fix one of the pair.
    max_misfit : float
        Residual RMS over the measured noise above which the model is taken not
        to explain the data: then no parameter is flagged identifiable.
    min_noise_m : float
        Floor of the noise estimate, m. The scatter of a tracker at rest can be
        far below its error in motion (a rendered video tracks to microns at rest,
        to 0.1 mm in motion); the robust loss, the relaxed-start prior and the
        misfit test use at least this.
    n_scan : int
        Points of each one-dimensional cost scan through the optimum (0: none).
    n_surface, surface_rounds : int
        Points and rounds of the response-surface stage: points are sampled
        around the optimum at the scale of its interval, a quadratic is fitted
        to their chi-square, and its minimum and curvature give the estimate and
        the covariance. Stick/slip events make the cost rugged on the scale of a
        per cent; the fitted quadratic averages over them where the Jacobian
        would not (0 points: Jacobian only).
    ci_scale : float
        Factor applied to the curvature half-widths ``1.96 sigma`` before the
        likelihood-ratio and scan widening. See the Notes: the curvature alone
        gives intervals that are too narrow on stick/slip data, and this factor
        is calibrated by a simulation study, not derived from the data at hand.
    relaxed_start : bool
        The first rest shows the relaxed robot: the extension offset is then
        known to the precision of that rest's positions (a Gaussian prior);
        otherwise it is free within ``max_extension_offset_m``.
    max_runs_per_call : int
        Simulations per :func:`~wormtrack.simulate.simulate_batch` call (memory).
    simulation : SimOptions
        Simulator options; the default stops a block whose speed changes sign
        within a step, so that it cannot skip over the ±vs band.
    seed : int
        Seed of the Latin hypercube and of CMA-ES.

    Notes
    -----
    Calibration of ``ci_scale`` (``benchmarks/bench_fit.py --coverage``; table-1 gait,
    0.2 mm noise, 30 fps, start 30 % off; 26 fits over three parameter sets, A: k 260,
    c 1.8, mu_s_high 0.7, mu_s_low 0.16; B: 200, 1.3, 1.0, 0.13; C: 320, 1.0, 0.55,
    0.2; 16 fits of 30 s and 10 of 60 s records). The error over the curvature
    ``sigma`` had a median of 0.7-1.3 (30 s) and 1.3-3 (60 s), a 90th percentile of
    2.3-6.5 (30 s), and a second optimum (k +0.5 %, mu_s_high -4.5 %, mu_s_low
    -21 %, worse than the truth) was found in 1 of 10 long runs. With the default
    2.5 the 95 % intervals covered the truth in 23/26 (k), 26/26 (c), 21/26
    (mu_s_high) and 20/26 (mu_s_low) fits: below the nominal 95 %, because the
    error is not proportional to the curvature. With ``max_rel_ci`` = 0.10, 3 of
    the 104 estimates broke the rule (outside the tolerance yet flagged
    identifiable), all in two 60 s runs of set A (mu_s_low -11.9 % and -21.5 %,
    mu_s_high -4.5 %). The intervals are therefore a calibrated guide, not exact
    95 % intervals. That study predates the guard (``n_guard``); with it those two
    runs (``bench_fit.experiment(60, seed)`` and ``start(seed)``, seeds 400 and 402)
    no longer break the rule: in one the guard finds a lower optimum (mu_s_low
    -4.3 %, mu_s_high -1.1 %), in the other an equally good one, and mu_s_low is
    flagged with an interval covering the truth.

    Repeated with the walk along mu_s_low (``path_steps``), its points read at the
    ``ci_scale`` level, and per-parameter ``max_rel_ci``; 10 seeds of each set and
    duration (60 fits, 240 estimates):

    ==========  ==============  ==============  ==============  ==============
    30 s        k               c               mu_s_high       mu_s_low
    covered     30/30           30/30           30/30           30/30
    max |err|   0.25 %          1.61 %          2.31 %          9.98 %
    flagged     30/30           30/30           20/30           20/30
    60 s
    covered     30/30           29/30           30/30           30/30
    max |err|   0.30 %          1.59 %          2.81 %          14.06 %
    flagged     30/30           30/30           20/30           20/30
    ==========  ==============  ==============  ==============  ==============

    No estimate broke the rule (the one interval that missed, c +1.59 % with
    +-1.1 %, is within tolerance). Read at the plain 95 % threshold (3.84) the walk
    left one break: 60 s set A seed 2006, mu_s_low +14.1 % flagged identifiable
    with +-9.4 %, 11 chi-square units better than the best fit with mu_s_low held at
    the truth. Such rises at the truth average 2.6 (30 s) and 1.7 (60 s, without
    seed 2006) over six seeds of set A, where a calibrated likelihood ratio averages 1:
    the likelihood is overconfident, most likely because the rests are 82 free
    nuisance positions on a 60 s record, each pinned by a few frames (the
    Neyman-Scott effect). That is what ``ci_scale`` stands in for; deriving it
    (random-effect rests) is the next step. Variants tried and dropped: guard starts
    along a fixed mu_s_low/mu_s_high trade (1 break in 30 short fits), along the
    covariance valley, and a grid search of every rest's extension before each
    polish (it made wrong basins self-consistent: 3 of 30 long fits broke the rule).
    """

    n_global: int = 256
    search_span: float = 3.0
    n_refine: int = 2
    restarts: int = 1
    alternations: int = 1
    path_steps: int = 6
    path_step: float = 0.025
    path_nfev: int = 10
    path_rounds: int = 3
    n_guard: int = 1
    guard_nfev: int = 60
    cma_population: int = 24
    cma_generations: int = 60
    cma_sigma: float = 0.1
    cma_tol: float = 0.002
    max_nfev: int = 30
    fd_step: float = 0.01
    offset_step_s: float = 0.004
    extension_step_m: float = 2e-5
    loss: Literal["soft_l1", "huber", "cauchy", "linear"] = "soft_l1"
    f_scale_sigmas: float = 3.0
    offset_range_s: tuple[float, float] = (-2.0, 2.0)
    max_extension_offset_m: float = 0.005
    rest_window_s: float = 0.2
    min_rest_s: float = 0.2
    rest_speed_m_s: float | None = None
    min_segments: int = 4
    max_rel_ci: float | Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_MAX_REL_CI))
    max_abs_correlation: float = 0.99
    max_misfit: float = 3.0
    min_noise_m: float = 5e-5
    n_scan: int = 15
    n_surface: int = 160
    ci_scale: float = 2.5
    surface_rounds: int = 3
    relaxed_start: bool = True
    max_runs_per_call: int = 256
    simulation: SimOptions = SimOptions(catch_sign_change=True)
    seed: int = 0

    def rel_ci_limit(self, name: str) -> float:
        """The ``max_rel_ci`` of parameter ``name``."""
        if isinstance(self.max_rel_ci, Mapping):
            return float(self.max_rel_ci.get(name, OTHER_MAX_REL_CI))
        return float(self.max_rel_ci)

    def __post_init__(self) -> None:
        try:
            lo, hi = (float(v) for v in self.offset_range_s)
            range_ok = lo <= hi
        except (TypeError, ValueError):
            range_ok = False
        check_all(
            [
                None if self.n_global >= 0 else f"n_global must be >= 0, got {self.n_global}",
                None if self.search_span >= 1 else f"search_span must be >= 1, got {self.search_span}",
                None if self.n_refine >= 1 else f"n_refine must be >= 1, got {self.n_refine}",
                None if self.restarts >= 0 else f"restarts must be >= 0, got {self.restarts}",
                None if self.cma_population >= 4 else f"cma_population must be >= 4, got {self.cma_population}",
                None if self.cma_generations >= 0 else f"cma_generations must be >= 0, got {self.cma_generations}",
                None if self.cma_sigma > 0 else f"cma_sigma must be positive, got {self.cma_sigma}",
                None if self.cma_tol > 0 else f"cma_tol must be positive, got {self.cma_tol}",
                None if self.max_nfev >= 0 else f"max_nfev must be >= 0, got {self.max_nfev}",
                None if 0 < self.fd_step < 0.5 else f"fd_step must lie in (0, 0.5), got {self.fd_step}",
                None if self.offset_step_s > 0 else f"offset_step_s must be positive, got {self.offset_step_s}",
                None if self.extension_step_m > 0 else f"extension_step_m must be positive, got {self.extension_step_m}",
                None if self.loss in ("soft_l1", "huber", "cauchy", "linear") else f"unknown loss {self.loss!r}",
                None if self.f_scale_sigmas > 0 else f"f_scale_sigmas must be positive, got {self.f_scale_sigmas}",
                None if range_ok else f"offset_range_s must be (low, high), got {self.offset_range_s!r}",
                None if self.max_extension_offset_m > 0 else "max_extension_offset_m must be positive",
                None if self.rest_window_s > 0 else f"rest_window_s must be positive, got {self.rest_window_s}",
                None if self.min_rest_s > 0 else f"min_rest_s must be positive, got {self.min_rest_s}",
                None if self.rest_speed_m_s is None or self.rest_speed_m_s > 0 else "rest_speed_m_s must be positive",
                None if self.min_segments >= 1 else f"min_segments must be >= 1, got {self.min_segments}",
                *_check_max_rel_ci(self.max_rel_ci),
                None if self.max_misfit > 1 else f"max_misfit must exceed 1, got {self.max_misfit}",
                None if self.min_noise_m > 0 else f"min_noise_m must be positive, got {self.min_noise_m}",
                None if self.n_scan == 0 or self.n_scan >= 3 else f"n_scan must be 0 or >= 3, got {self.n_scan}",
                None if self.n_surface >= 0 else f"n_surface must be >= 0, got {self.n_surface}",
                None if self.surface_rounds >= 1 else f"surface_rounds must be >= 1, got {self.surface_rounds}",
                None if self.n_guard >= 0 else f"n_guard must be >= 0, got {self.n_guard}",
                None if self.path_steps >= 0 else f"path_steps must be >= 0, got {self.path_steps}",
                None if self.path_step > 0 else f"path_step must be positive, got {self.path_step}",
                None if self.path_nfev >= 1 else f"path_nfev must be >= 1, got {self.path_nfev}",
                None if self.path_rounds >= 1 else f"path_rounds must be >= 1, got {self.path_rounds}",
                None if self.guard_nfev >= 1 else f"guard_nfev must be >= 1, got {self.guard_nfev}",
                None if self.alternations >= 0 else f"alternations must be >= 0, got {self.alternations}",
                None if 0 < self.max_abs_correlation <= 1
                else f"max_abs_correlation must lie in (0, 1], got {self.max_abs_correlation}",
                None if self.ci_scale >= 1 else f"ci_scale must be >= 1, got {self.ci_scale}",
                None if self.max_runs_per_call >= 1 else "max_runs_per_call must be >= 1",
                None if isinstance(self.simulation, SimOptions) else "simulation must be SimOptions",
            ],
            context="FitOptions",
        )


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_model`.

    Attributes
    ----------
    free : tuple of str
        Names of the fitted parameters, in the order of ``cov`` and ``correlation``.
    values : dict
        Estimates, SI units.
    ci95 : dict
        95 % confidence interval ``(low, high)`` of each estimate.
    identifiable : dict
        True when the value can be used as a measurement: the model explains the
        data (residual RMS within ``max_misfit`` noise deviations), the interval
        is defined, does not reach a search bound, its relative half-width
        ``max(hi - v, v - lo) / v`` is at most ``options.max_rel_ci`` (the
        tolerance of the parameter: 5 % for k and c, 3 % for mu_s_high, 10 % else), and
        the parameter's correlation with every other free one is at most
        ``options.max_abs_correlation`` in magnitude. False: read the interval,
        not the value, and see ``not_identifiable_because``.
    not_identifiable_because : dict
        For each parameter flagged not identifiable, the first rule it failed, in
        words (what to do: a longer record, fixing a correlated parameter, wider
        bounds).
    correlation, cov : ndarray (p, p)
        Correlation and covariance of the estimates (SI units; ``inf`` for a
        parameter whose variance is undefined).
    params : RobotParams
        The fixed parameters with the estimates filled in.
    residual_rms_m : float
        RMS of the position residuals of both casings, m.
    noise_sigma_m : float
        Position noise estimated from the rests, m.
    time_offset_s : float
        Inputs time minus video time, s.
    time_offset_ci95_s : (float, float) or None
        Its interval, when it was estimated.
    extension_offset_m : float
        Front-back distance at the first rest minus the spring's rest length in
        the fitted model, m (0 for a robot that starts relaxed).
    n_simulations : int
        Segment simulations run.
    n_segments : int
        Segments (rest to rest) fitted.
    seconds : float
        Wall time of the fit.
    success : bool
        The optimiser ended normally and the model explains the data (residual
        RMS below ``max_misfit`` noise standard deviations).
    message : str
    simulated : DataFrame
        ``t_s, back_x_m, front_x_m``: the fitted model simulated segment by segment
        from the measured rests, at the measured times, in the trajectory's
        coordinates (NaN before the first rest).
    measured : DataFrame
        The trajectory fitted, ``t_s, back_x_m, front_x_m``.
    segments : DataFrame
        ``segment, t_start_s, t_end_s, back_x0_m, front_x0_m, rms_m``.
    interval_parts : dict
        Diagnostics of the interval, in the log-parameter coordinates searched
        (``names``: the free parameters, then the offsets estimated): ``z`` the
        estimate, ``sigma_jacobian``, ``sigma_joint`` (rests fitted too),
        ``sigma_surface`` (response surface, if fitted) and their maximum
        ``sigma``, ``lr_range`` (extent of the points within the likelihood-ratio
        threshold), ``ci``, ``s2``, ``cost``, ``alternatives`` (the other optima
        of the guard, see ``FitOptions.n_guard``: ``z`` and ``delta_chi2`` over
        this one) with ``chi2_threshold_alternatives``, and ``stages`` (name,
        elapsed s, simulations so far) of the fit.
    """

    free: tuple[str, ...]
    values: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    identifiable: dict[str, bool]
    not_identifiable_because: dict[str, str]
    correlation: np.ndarray
    cov: np.ndarray
    params: RobotParams
    residual_rms_m: float
    noise_sigma_m: float
    time_offset_s: float
    time_offset_ci95_s: tuple[float, float] | None
    extension_offset_m: float
    n_simulations: int
    n_segments: int
    seconds: float
    success: bool
    message: str
    simulated: pd.DataFrame = field(repr=False)
    measured: pd.DataFrame = field(repr=False)
    segments: pd.DataFrame = field(repr=False)
    interval_parts: dict[str, Any] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the body of ``fit.json``, provenance aside)."""
        return {
            "values": dict(self.values),
            "ci95": {k: [float(lo), float(hi)] for k, (lo, hi) in self.ci95.items()},
            "identifiable": {k: bool(v) for k, v in self.identifiable.items()},
            "not_identifiable_because": dict(self.not_identifiable_because),
            "correlation": {"names": list(self.free), "matrix": np.asarray(self.correlation).tolist()},
            "cov": {"names": list(self.free), "matrix": np.asarray(self.cov).tolist()},
            "residual_rms_m": self.residual_rms_m,
            "noise_sigma_m": self.noise_sigma_m,
            "time_offset_s": self.time_offset_s,
            "time_offset_ci95_s": None if self.time_offset_ci95_s is None else list(self.time_offset_ci95_s),
            "extension_offset_m": self.extension_offset_m,
            "n_simulations": self.n_simulations,
            "n_segments": self.n_segments,
            "seconds": self.seconds,
            "success": self.success,
            "message": self.message,
            "params": self.params.to_dict(),
        }

    def plot(self):
        """Measured vs simulated positions of both casings, and the residuals; see :func:`~wormtrack.fit.plot_fit`."""
        from wormtrack.fit.plot import fit_title, plot_fit

        return plot_fit(self.measured, self.simulated, title=fit_title(self))


# ----------------------------------------------------------------------------- helpers


def _loss_rho(z: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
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


def _uncertainty(res: np.ndarray, jac: np.ndarray, valid: np.ndarray, cluster: np.ndarray, loss: str,
                 f_scale: float) -> dict[str, Any]:
    """Robust Gauss-Newton covariance, widened by a sandwich clustered by segment where larger."""
    r, j = res[valid], jac[valid]
    _, weight = _loss_rho((r / f_scale) ** 2, loss)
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
    sigma = np.sqrt(np.maximum(np.maximum(np.diag(cov), np.diag(sandwich)), 0.0))
    sigma[undefined] = np.inf
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    corr = np.clip(cov / np.outer(d, d), -1.0, 1.0)
    corr[undefined, :] = np.nan
    corr[:, undefined] = np.nan
    np.fill_diagonal(corr, 1.0)
    return {"sigma": sigma, "corr": corr, "s2": s2, "cov": cov, "undefined": undefined}


def _why_not_identifiable(j: int, free: tuple[str, ...], values: Mapping[str, float],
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


def _quadratic_features(u: np.ndarray) -> np.ndarray:
    n, d = u.shape
    iu, ju = np.triu_indices(d)
    return np.hstack([np.ones((n, 1)), u, u[:, iu] * u[:, ju]])


def _response_surface(chi2_of, z_best: np.ndarray, chi2_best: float, cov0: np.ndarray, floor_sd: np.ndarray,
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


# ----------------------------------------------------------------------------- the fit


def fit_model(
    trajectory: pd.DataFrame,
    inputs: ActuationInputs,
    *,
    free: Sequence[str] = ("k", "c", "mu_s_high", "mu_s_low"),
    fixed: RobotParams = RobotParams(),
    initial: Mapping[str, float] | None = None,
    bounds: Mapping[str, Sequence[float]] | None = None,
    time_offset: float | Literal["estimate"] = "estimate",
    options: FitOptions = FitOptions(),
    progress: Callable[[str, float, int], None] | None = None,
) -> FitResult:
    """Identify the model's parameters from a tracked experiment.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m``: video time (s) and the positions of both
        casings along the travel axis (forward positive, m); NaN positions are
        ignored. The record must contain rests (both casings still), the first of
        them with the robot relaxed.
    inputs : ActuationInputs
        The actuation the robot received (see :func:`~wormtrack.fit.load_actuation`),
        on the simulation grid ``fixed.ts``; it must cover the video.
    free : sequence of str
        Parameters to estimate, from :data:`FREE_PARAMETERS`.
    fixed : RobotParams
        Every other parameter (masses, incline, vs, ...), and the default start.
    initial : mapping, optional
        Starting values of free parameters (default: their values in ``fixed``).
    bounds : mapping, optional
        ``name -> (low, high)`` replacing entries of :data:`DEFAULT_BOUNDS`.
    time_offset : float or "estimate"
        Inputs time minus video time, s, or ``"estimate"``: cross-correlation of
        measured and simulated speeds within ``options.offset_range_s``, then
        refined with the other parameters.
    options : FitOptions
        Method settings.
    progress : callable, optional
        Called as ``progress(stage, elapsed_s, n_simulations)`` when each stage of the
        fit ends (``setup``, ``global``, ``local``, ``path``, ``guard``, ``polish``,
        ``scans``, ``surface``), so that a caller can show where a long fit is.

    Returns
    -------
    FitResult

    Raises
    ------
    InputError
        Missing columns, no rests, too few strides to identify friction, inputs
        shorter than the video, unknown free parameter, non-physical bounds.

    Notes
    -----
    Stride-wise multiple shooting (segments from rest to rest, each simulated from
    its measured rest), a Latin-hypercube global stage, CMA-ES and a least-squares
    polish with a robust loss; intervals from the Jacobian (widened by a sandwich
    estimate clustered by segment), by one-dimensional cost scans and by every
    evaluated point within the 95 % likelihood-ratio threshold of the optimum.

    References
    ----------
    Ge et al. (2019), eqs. (1), (5)-(9), (13), (14) and table 1.

    Examples
    --------
    >>> from wormtrack.gait import Table1Gait
    >>> from wormtrack.fit import sample_trajectory
    >>> truth = RobotParams(k=260, c=1.8, mu_s_high=0.7, mu_s_low=0.16)
    >>> inputs = Table1Gait().inputs(32.0)
    >>> run = simulate(truth, inputs, catch_sign_change=True)
    >>> video = sample_trajectory(run.time, run.states, duration_s=30.0, noise_m=2e-4)
    >>> fit = fit_model(video, inputs, initial={"k": 180, "c": 1.3, "mu_s_high": 0.5, "mu_s_low": 0.11})
    >>> round(fit.values["k"])  # doctest: +SKIP
    260
    """
    # numba's parallel batches alternate with BLAS calls here; on two cores the two
    # thread pools fight (a 7x7 product measured at 5-9 ms instead of 10 µs), and one
    # BLAS thread costs nothing at these matrix sizes.
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit_model(trajectory, inputs, free=free, fixed=fixed, initial=initial, bounds=bounds,
                          time_offset=time_offset, options=options, progress=progress)


def _fit_model(trajectory, inputs, *, free, fixed, initial, bounds, time_offset, options, progress) -> FitResult:
    started = time.perf_counter()
    # ---- validation, before any work
    is_frame = isinstance(trajectory, pd.DataFrame)
    check_all([None if is_frame else "trajectory must be a DataFrame"]
              + [f"trajectory lacks column {c!r}" for c in TRAJECTORY_COLUMNS if is_frame and c not in trajectory.columns]
              + [None if isinstance(inputs, ActuationInputs) else "inputs must be ActuationInputs (see load_actuation)",
                 None if isinstance(fixed, RobotParams) else "fixed must be RobotParams",
                 None if isinstance(options, FitOptions) else "options must be FitOptions",
                 None if time_offset == "estimate" or (isinstance(time_offset, (int, float)) and math.isfinite(time_offset))
                 else f"time_offset must be a number of seconds or 'estimate', got {time_offset!r}"],
              context="fit_model")
    free, log_lo, log_hi, log_start = _check_free_and_bounds(free, fixed, bounds, initial)
    check_all([None if math.isclose(inputs.ts, fixed.ts, rel_tol=1e-6)
               else f"inputs are sampled every {inputs.ts:g} s but fixed.ts is {fixed.ts:g} s"], context="fit_model")
    table = trajectory[list(TRAJECTORY_COLUMNS)].apply(pd.to_numeric, errors="coerce").astype(float)
    table = table[np.isfinite(table["t_s"].to_numpy())].sort_values("t_s").reset_index(drop=True)
    t = table["t_s"].to_numpy()
    back, front = table["back_x_m"].to_numpy(), table["front_x_m"].to_numpy()
    check_all(
        [
            None if t.size >= 10 else f"trajectory has only {t.size} samples with a time",
            None if t.size < 2 or np.all(np.diff(t) > 0) else "trajectory times must not repeat",
            None if np.isfinite(back).sum() >= 10 and np.isfinite(front).sum() >= 10
            else "trajectory has fewer than 10 valid positions of a casing",
        ],
        context="fit_model",
    )
    start_params = _make_params(fixed, free, np.exp(log_start))
    check_all([None if start_params is not None else "the starting values give invalid RobotParams "
               "(kinetic above static friction?)"], context="fit_model")

    # ---- rests, segments and the inputs' coverage
    dt = float(np.median(np.diff(t)))
    rests, noise = find_rests(table, window_s=options.rest_window_s, min_rest_s=options.min_rest_s,
                              speed_m_s=options.rest_speed_m_s)
    if rests.empty:
        raise InputError("fit_model: no moment with both casings at rest in the trajectory; the fit cuts the record "
                         "at rests (positions must be in metres; else set FitOptions.rest_speed_m_s)")
    if not (np.isfinite(noise) and noise > 0):
        noise = noise_from_differences(back)
    noise = max(float(noise) if np.isfinite(noise) else 1e-4, options.min_noise_m)
    origin = rests[["back_x_m", "front_x_m"]].to_numpy()[0].copy()
    rests = rests.assign(back_x_m=rests["back_x_m"] - origin[0], front_x_m=rests["front_x_m"] - origin[1])
    back_rel, front_rel = back - origin[0], front - origin[1]
    stops = list(rests["first"].iloc[1:]) + [t.size - 1]
    moving = 0
    for last, stop in zip(rests["last"], stops):
        span = [np.nanmax(x[last:stop + 1]) - np.nanmin(x[last:stop + 1]) for x in (back_rel, front_rel)
                if np.isfinite(x[last:stop + 1]).any()]
        moving += bool(span and max(span) > 10 * noise)
    if moving < options.min_segments:
        raise InputError(
            f"fit_model: too few strides to identify friction: {moving} movement phase(s) between rests, at least "
            f"{options.min_segments} needed (two strides of the table-1 gait); record longer"
        )
    t_in_end = float(inputs.t_s[-1])
    estimate_offset = time_offset == "estimate"
    off_lo, off_hi = (float(v) for v in options.offset_range_s) if estimate_offset else (float(time_offset),) * 2
    off_hi = min(off_hi, t_in_end - t[-1])  # before the log the robot idles; after it nothing is known
    if off_hi < off_lo - 1e-12:
        raise InputError(
            f"fit_model: the inputs end at {t_in_end:.2f} s but the video needs them until "
            f"{t[-1] + off_lo:.2f} s (video {t[-1] - t[0]:.2f} s, time offset "
            f"{'at least ' if estimate_offset else ''}{off_lo:g} s): inputs shorter than the trajectory"
        )

    width = max(3, int(round(options.rest_window_s / dt)) | 1)
    problem = ShootingProblem(t, back_rel, front_rel, rests, inputs, options.simulation,
                              half_window_s=(width // 2) * dt, max_runs_per_call=options.max_runs_per_call)
    offset0 = (_estimate_offset(t, back, front, inputs, start_params, options.simulation, width, off_lo, off_hi)
               if estimate_offset and off_hi > off_lo else off_lo)

    # ---- the vector searched: log-parameters, time offset, extension offset
    n_free = len(free)
    i_off, i_ext = n_free, n_free + 1
    e_max = options.max_extension_offset_m
    z_lo = np.concatenate([log_lo, [off_lo, -e_max]])
    z_hi = np.concatenate([log_hi, [off_hi, e_max]])
    active = np.ones(n_free + 2, dtype=bool)
    active[i_off] = estimate_offset and off_hi > off_lo
    steps = np.concatenate([np.full(n_free, options.fd_step), [options.offset_step_s, options.extension_step_m]])
    z_start = np.concatenate([log_start, [offset0, 0.0]])
    f_scale = options.f_scale_sigmas * noise
    # A relaxed first rest fixes the extension offset to the precision of its positions.
    e0_sd = noise * math.sqrt(2.0 / max(int(rests["n_valid"].iloc[0]), 1))
    valid_all = np.append(problem.valid, True)
    cluster = np.append(problem.segment_of_residual(), problem.n_seg)

    relax = {"sd": e0_sd}  # the relaxed-start prior's width: the first rest's precision, then (starts fitted) tight

    def residual_batch(zs: Sequence[np.ndarray], starts: Sequence[np.ndarray] | None = None) -> np.ndarray:
        """Residuals of full vectors; the relaxed-start prior is one more residual."""
        zs = np.asarray(zs, dtype=float).reshape(-1, n_free + 2)
        params = [_make_params(fixed, free, np.exp(z[:n_free])) for z in zs]
        res = problem.residuals(params, zs[:, i_off], zs[:, i_ext], starts)
        first = (np.array([p[0] for p in starts]) if starts is not None
                 else np.tile(problem.x0[0, :2], (len(zs), 1)))
        if options.relaxed_start:
            # The spring is at its rest length at the first rest: simulated extension 0 there.
            prior = (first[:, 1] - first[:, 0] - zs[:, i_ext])[:, None] * (noise / relax["sd"])
        else:
            prior = np.zeros((len(zs), 1))
        return np.hstack([res, prior])

    def robust_cost(res: np.ndarray) -> np.ndarray:
        rho, _ = _loss_rho((res / f_scale) ** 2, options.loss)
        return 0.5 * f_scale**2 * rho.sum(axis=-1)

    evaluated: list[tuple[np.ndarray, np.ndarray]] = []

    def cost_of(zs: Sequence[np.ndarray]) -> np.ndarray:
        zs = np.asarray(zs, dtype=float).reshape(-1, n_free + 2)
        costs = robust_cost(residual_batch(zs))
        evaluated.append((zs, costs))
        return costs

    def on(mask: np.ndarray, base: np.ndarray):
        """Cost of sub-vectors over ``mask`` with the other coordinates from ``base``."""
        def cost_sub(us: Sequence[np.ndarray]) -> np.ndarray:
            zs = np.tile(base, (len(us), 1))
            zs[:, mask] = np.asarray(us, dtype=float)
            return cost_of(zs)
        return cost_sub

    def cma_on(mask: np.ndarray, base: np.ndarray, sigma0: float, seed_shift: int = 1) -> tuple[np.ndarray, float]:
        u, cost, _ = cma_es(on(mask, base), base[mask], steps[mask] / options.fd_step, z_lo[mask], z_hi[mask],
                            population=options.cma_population, generations=options.cma_generations, sigma0=sigma0,
                            tol=options.cma_tol, seed=options.seed + seed_shift)
        z = base.copy()
        z[mask] = u
        return z, cost

    stages: list[tuple[str, float, int]] = []

    def mark(stage: str) -> None:
        stages.append((stage, time.perf_counter() - started, int(problem.n_simulations)))
        if progress is not None:
            progress(*stages[-1])

    mark("setup")
    # ---- global stage: Latin hypercube of the physical parameters around the start, batched
    span = math.log(options.search_span)
    box_lo = np.maximum(log_lo, log_start - span)
    box_hi = np.minimum(log_hi, log_start + span)
    candidates = np.tile(z_start, (options.n_global + 1, 1))
    candidates[1:, :n_free] = latin_hypercube(box_lo, box_hi, options.n_global, options.seed)
    costs = cost_of(candidates)
    picks: list[np.ndarray] = []
    for i in np.argsort(costs):
        if len(picks) >= options.n_refine:
            break
        if all(np.max(np.abs(candidates[i, :n_free] - p[:n_free]) / (box_hi - box_lo + 1e-12)) > 0.05 for p in picks):
            picks.append(candidates[i])

    mark("global")
    # ---- local stage: CMA-ES on the physical parameters (offsets held), then on everything, then a polish
    physical = np.zeros(n_free + 2, dtype=bool)
    physical[:n_free] = True
    stage1 = [cma_on(physical, p, options.cma_sigma) for p in picks]
    z_best, best_cost = min(stage1, key=lambda s: s[1])
    z_best, best_cost = min([(z_best, best_cost), cma_on(active, z_best, options.cma_sigma / 3)], key=lambda s: s[1])
    # Restarts with a wider step from the optimum look for a second mode of the likelihood (the
    # extension offset, mu_s_low and mu_s_high can trade against each other across a stick/slip barrier).
    for restart in range(options.restarts):
        z_r, _ = cma_on(physical, z_best, 2 * options.cma_sigma, seed_shift=20 + restart)
        z_r, cost_r = cma_on(active, z_r, options.cma_sigma / 3, seed_shift=40 + restart)
        if cost_r < best_cost:
            z_best, best_cost = z_r, cost_r

    mark("local")
    # ---- joint polish: parameters and every rest position (errors in the starts are errors too)
    n_seg = problem.n_seg
    k_act = int(active.sum())
    seg_rows = np.append(problem.segment_of_residual(), 0)  # the prior row belongs to the first rest
    relax["sd"] = min(e0_sd, noise * 1e-2)
    h_pos = options.extension_step_m

    base_z = {"z": z_best}

    def unpack(v: np.ndarray, mask: np.ndarray = active) -> tuple[np.ndarray, np.ndarray]:
        z = base_z["z"].copy()
        k = int(mask.sum())
        z[mask] = v[:k]
        return z, v[k:].reshape(n_seg, 2)

    def jac_joint(v: np.ndarray, mask: np.ndarray = active) -> np.ndarray:
        z, pos = unpack(np.asarray(v, dtype=float), mask)
        idx = np.flatnonzero(mask)
        points, starts, h = [], [], np.empty(idx.size)
        for k, j in enumerate(idx):
            up, down = z.copy(), z.copy()
            up[j] = min(z[j] + steps[j], z_hi[j])  # one-sided at a bound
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
        res = residual_batch(points, starts)
        jac = np.zeros((res.shape[1], idx.size + 2 * n_seg))
        for k in range(idx.size):
            if h[k] > 0:
                jac[:, k] = (res[2 * k] - res[2 * k + 1]) / h[k]
        for col in (0, 1):
            d = (res[2 * idx.size + 2 * col] - res[2 * idx.size + 2 * col + 1]) / (2 * h_pos)
            jac[np.arange(d.size), idx.size + 2 * seg_rows + col] = d
        return jac

    def fun_joint(v: np.ndarray, mask: np.ndarray = active) -> np.ndarray:
        z, pos = unpack(np.asarray(v, dtype=float), mask)
        return residual_batch([z], [pos])[0]

    def polish(z: np.ndarray, max_nfev: int = options.max_nfev, mask: np.ndarray = active) -> tuple[np.ndarray, float]:
        """Least-squares polish of z over ``mask`` and of the rests; the segments then start from the fitted rests."""
        base_z["z"] = z
        v0 = np.concatenate([z[mask], problem.x0[:, :2].ravel()])
        v_best = v0
        cost_v0 = float(robust_cost(fun_joint(v0, mask)[None, :])[0])
        if max_nfev:
            v_lo = np.concatenate([z_lo[mask], np.full(2 * n_seg, -np.inf)])
            v_hi = np.concatenate([z_hi[mask], np.full(2 * n_seg, np.inf)])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                polished = scipy.optimize.least_squares(
                    fun_joint, v0, jac=jac_joint, bounds=(v_lo, v_hi), method="trf", loss=options.loss,
                    f_scale=f_scale, max_nfev=max_nfev, args=(mask,),
                    x_scale=np.concatenate([steps[mask] / options.fd_step, np.full(2 * n_seg, 1e-4)]),
                    xtol=1e-6, ftol=1e-9, gtol=1e-9,
                )
            if float(robust_cost(fun_joint(polished.x, mask)[None, :])[0]) < cost_v0:
                v_best = polished.x
        z_new, pos_new = unpack(v_best, mask)
        problem.x0[:, :2] = pos_new
        problem.clear_cache()
        return z_new, float(robust_cost(fun_joint(v_best, mask)[None, :])[0])

    x0_measured = problem.x0[:, :2].copy()  # the guard searches from these, as the local stage did
    z_best, best_cost = polish(z_best)
    # With the rests fitted the cost's valleys move: search the parameters again from there.
    for round_ in range(options.alternations):
        z_r, _ = cma_on(physical, z_best, 2 * options.cma_sigma, seed_shift=60 + round_)
        saved = problem.x0[:, :2].copy()
        z_r, cost_r = polish(z_r)
        if cost_r < best_cost:
            z_best, best_cost = z_r, cost_r
        else:
            problem.x0[:, :2] = saved
            problem.clear_cache()
    # ---- a walk along mu_s_low. The optimum found can be a local one, a few chi-square units above a
    # better one 5-15 % away in mu_s_low, with mu_s_high, the rests and the offsets moved with it
    # (the fit's simulation study): a walk in small steps, everything else refitted at each, crosses
    # the stick/slip ridges between them that a polish from the optimum does not. Its points, each a
    # joint fit, also feed the likelihood-ratio interval below.
    path_points: list[tuple[np.ndarray, float]] = []
    if options.path_steps and "mu_s_low" in free:
        j_low = free.index("mu_s_low")
        held = active.copy()
        held[j_low] = False
        for _ in range(options.path_rounds):  # again from a point adopted: the better basin may go on
            z_before = z_best
            x0_start = problem.x0[:, :2].copy()
            v_opt = np.concatenate([z_best[active], x0_start.ravel()])
            cov_low = _uncertainty(fun_joint(v_opt), jac_joint(v_opt), valid_all, cluster, options.loss,
                                   f_scale)["cov"][:, j_low]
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
                problem.x0[:, :2] = x0_start
                walk = []
                for _ in range(options.path_steps):
                    step = side * options.path_step
                    z_walk = z_walk.copy()
                    z_walk[active] = np.clip(z_walk[active] + step * slope[:k_act], z_lo[active], z_hi[active])
                    problem.x0[:, :2] += step * slope[k_act:].reshape(n_seg, 2)
                    problem.clear_cache()
                    z_walk, cost_walk = polish(z_walk, max_nfev=options.path_nfev, mask=held)
                    walk.append((z_walk.copy(), cost_walk, problem.x0[:, :2].copy()))
                path_points += [(z, c) for z, c, _ in walk]
                lowest_per_side.append(min(walk, key=lambda w: w[1]))
            problem.x0[:, :2] = x0_start
            for z_w, cost_w, x0_w in lowest_per_side:
                if cost_w < best_cost:
                    problem.x0[:, :2] = x0_w
                    problem.clear_cache()
                    z_f, cost_f = polish(z_w, max_nfev=options.guard_nfev)
                    if cost_f < best_cost:
                        z_best, best_cost, x0_start = z_f, cost_f, problem.x0[:, :2].copy()
                    problem.x0[:, :2] = x0_start
            problem.clear_cache()
            if z_best is z_before:
                break
    mark("path")
    # ---- guard against a second optimum elsewhere: the next distinct global candidates, polished. One
    # that ends lower is adopted, one that ends statistically as low widens the interval (below).
    alternatives: list[tuple[np.ndarray, float]] = []
    if options.n_guard:
        extra: list[np.ndarray] = []
        for i in np.argsort(costs):
            if len(extra) >= options.n_guard:
                break
            if all(np.max(np.abs(candidates[i, :n_free] - p[:n_free]) / (box_hi - box_lo + 1e-12)) > 0.05
                   for p in picks + extra + [z_best]):
                extra.append(candidates[i])
        found: list[tuple[np.ndarray, float, np.ndarray]] = []
        # The rests fitted to the optimum favour it (a start in the other basin, polished with them,
        # slides back): each start is polished jointly from the measured rests, and joint optima compared.
        x0_best = problem.x0[:, :2].copy()
        problem.x0[:, :2] = x0_measured
        problem.clear_cache()
        for cand in extra:
            z_g = cand.copy()
            z_g[~physical] = z_best[~physical]  # the offsets of the optimum: only the physical mode differs
            # A joint polish from the measured rests: with the optimum's rests the other basin is hidden.
            z_g, cost_g = polish(z_g, max_nfev=options.guard_nfev)
            found.append((z_g, cost_g, problem.x0[:, :2].copy()))
            problem.x0[:, :2] = x0_measured
            problem.clear_cache()
        problem.x0[:, :2] = x0_best
        problem.clear_cache()
        if found:
            z_g, cost_g, x0_g = min(found, key=lambda f: f[1])
            if cost_g < best_cost:
                found.append((z_best, best_cost, problem.x0[:, :2].copy()))
                z_best, best_cost = z_g, cost_g
                problem.x0[:, :2] = x0_g
                problem.clear_cache()
            alternatives = [(z, c) for z, c, _ in found if c >= best_cost and z is not z_best]
    mark("guard")
    base_z["z"] = z_best
    joint_stats = _uncertainty(fun_joint(np.concatenate([z_best[active], problem.x0[:, :2].ravel()])),
                               jac_joint(np.concatenate([z_best[active], problem.x0[:, :2].ravel()])),
                               valid_all, cluster, options.loss, f_scale)
    evaluated.clear()
    best_cost = float(cost_of([z_best])[0])

    cache: dict[bytes, np.ndarray] = {}

    def fun_full(z: np.ndarray) -> np.ndarray:
        key = np.asarray(z, dtype=float).tobytes()
        if key not in cache:
            if len(cache) > 8:
                cache.clear()
            cache[key] = residual_batch([z])[0]
        return cache[key]

    def jac_full(z: np.ndarray) -> np.ndarray:
        return jac_joint(np.concatenate([z[active], problem.x0[:, :2].ravel()]))[:, :k_act]

    mark("polish")
    # ---- scans through the optimum (a lower cost restarts the local stage once)
    scans: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if options.n_scan:
        for attempt in range(2):
            sub_scans, _, better = cost_scans(on(active, z_best), z_best[active], z_lo[active], z_hi[active],
                                              5 * steps[active], options.n_scan)
            scans = {int(np.flatnonzero(active)[j]): v for j, v in sub_scans.items()}
            if better is None or attempt == 1:
                break
            z_new = z_best.copy()
            z_new[active] = better
            z_new, cost_new = cma_on(active, z_new, options.cma_sigma / 3)
            if cost_new < best_cost:
                z_best, best_cost = z_new, cost_new

    mark("scans")
    # ---- uncertainty: Jacobian (with a clustered sandwich), response surface, every point under the threshold
    res = fun_full(z_best)
    stats = _uncertainty(res, jac_full(z_best), valid_all, cluster, options.loss, f_scale)
    s2 = stats["s2"]
    # The joint Jacobian carries the uncertainty of the rest positions into the parameters.
    sigma = np.maximum(stats["sigma"], joint_stats["sigma"][:k_act])
    active_names = [name for name, a in zip(list(free) + ["time_offset_s", "extension_offset_m"], active) if a]
    parts: dict[str, Any] = {"names": active_names, "sigma_jacobian": stats["sigma"].copy(),
                             "sigma_joint": joint_stats["sigma"][:k_act].copy()}
    corr_active = joint_stats["corr"][:k_act, :k_act]
    if options.n_surface:
        cov0 = np.where(np.isfinite(stats["cov"]), stats["cov"], 0.0)
        cov0[np.diag_indices(cov0.shape[0])] = np.where(np.isfinite(sigma), sigma, np.inf) ** 2
        chi2_sub = lambda us: 2 * on(active, z_best)(us) / s2  # noqa: E731
        surface = _response_surface(chi2_sub, z_best[active], 2 * best_cost / s2, cov0, steps[active],
                                    z_lo[active], z_hi[active], options.n_surface, options.surface_rounds,
                                    options.seed + 2)
        if surface["cov"] is not None:
            centre = z_best.copy()
            centre[active] = surface["centre"]
            centre_cost = float(cost_of([centre])[0])
            # The quadratic's minimum averages over the stick/slip ruggedness; keep it if the data agree.
            if 2 * (centre_cost - best_cost) / s2 <= 1.0:
                z_best = centre
                res = fun_full(z_best)
                stats = _uncertainty(res, jac_full(z_best), valid_all, cluster, options.loss, f_scale)
            cov_rs = surface["cov"]
            sigma_rs = np.sqrt(np.where(np.isfinite(np.diag(cov_rs)), np.maximum(np.diag(cov_rs), 0.0), np.inf))
            sigma = np.maximum(np.maximum(stats["sigma"], joint_stats["sigma"][:k_act]), sigma_rs)
            parts["sigma_surface"] = sigma_rs.copy()
            with np.errstate(invalid="ignore"):
                corr_rs = cov_rs / np.outer(sigma_rs, sigma_rs)
            corr_active = np.clip(np.where(np.isfinite(corr_rs), corr_rs, np.nan), -1.0, 1.0)
            np.fill_diagonal(corr_active, 1.0)
    mark("surface")
    z_act = z_best[active]
    parts.update(stages=stages, s2=s2, cost=float(robust_cost(res[None, :])[0]), z=z_act.copy(), sigma=sigma.copy())
    half = 1.96 * options.ci_scale * sigma
    ci = np.column_stack([z_act - half, z_act + half])
    # The cost is not quadratic where stick/slip events switch: every point evaluated within the
    # 95 % likelihood-ratio threshold of the best one widens the interval.
    all_points = np.concatenate([p for p, _ in evaluated])
    all_costs = np.concatenate([c for _, c in evaluated])
    chi2 = 2 * all_costs / s2
    threshold = float(chi2.min()) + _CHI2_95_1DOF
    inside = all_points[chi2 <= threshold][:, active]
    parts["lr_range"] = (inside.min(axis=0), inside.max(axis=0)) if inside.size else None
    if inside.size:
        ci[:, 0] = np.minimum(ci[:, 0], inside.min(axis=0))
        ci[:, 1] = np.maximum(ci[:, 1], inside.max(axis=0))
    # The walk is the profile along mu_s_low, each point a joint fit: its points widen the interval up to
    # the level the curvature's half-widths stand for (ci_scale x 1.96 sigma on a quadratic profile: a rise
    # of ci_scale^2 x 3.84), so that measured and quadratic profiles are read at one calibration.
    if path_points:
        walk_z = np.array([z for z, _ in path_points])[:, active]
        walk_chi2 = 2 * np.array([c for _, c in path_points]) / s2
        near = walk_z[walk_chi2 <= min(float(chi2.min()), float(walk_chi2.min())) + options.ci_scale**2 * _CHI2_95_1DOF]
        parts["walk_range"] = (near.min(axis=0), near.max(axis=0)) if near.size else None
        if near.size:
            ci[:, 0] = np.minimum(ci[:, 0], near.min(axis=0))
            ci[:, 1] = np.maximum(ci[:, 1], near.max(axis=0))
    for k, j in enumerate(np.flatnonzero(active)):
        if j not in scans:
            continue
        grid, scan_cost = scans[j]
        ok = 2 * scan_cost / s2 <= threshold
        # A scan still under the threshold at its end says the interval goes further.
        if ok[0] and grid[0] > z_lo[j]:
            ci[k, 0] = -np.inf
        if ok[-1] and grid[-1] < z_hi[j]:
            ci[k, 1] = np.inf
    # A second optimum of the guard as good as this one (chi-square for every estimated quantity)
    # outside the interval: the data cannot choose; cover both.
    two_optima: dict[int, float] = {}
    chi2_p = float(scipy.stats.chi2.ppf(0.95, int(active.sum())))
    parts["alternatives"] = []
    for z_alt, cost_alt in alternatives:
        delta = 2 * (cost_alt - best_cost) / s2
        parts["alternatives"].append({"z": z_alt[active].copy(), "delta_chi2": float(delta)})
        if delta > chi2_p:
            continue
        u = z_alt[active]
        outside = (u < ci[:, 0]) | (u > ci[:, 1])
        for k, j in enumerate(np.flatnonzero(active)):
            if j < n_free and outside[k]:
                two_optima[int(j)] = float(np.exp(u[k]))
        # Cover both optima with their intervals (the other's taken as wide as this one's).
        ci[:, 0] = np.where(outside, np.minimum(ci[:, 0], u - (z_act - ci[:, 0])), ci[:, 0])
        ci[:, 1] = np.where(outside, np.maximum(ci[:, 1], u + (ci[:, 1] - z_act)), ci[:, 1])
    parts["chi2_threshold_alternatives"] = chi2_p
    ci = np.column_stack([np.maximum(ci[:, 0], z_lo[active]), np.minimum(ci[:, 1], z_hi[active])])
    parts["ci"] = ci.copy()

    # ---- results
    z_all = z_best
    ci_all = np.column_stack([z_all, z_all])
    ci_all[active] = ci
    sigma_all = np.zeros(z_all.size)
    sigma_all[active] = sigma
    theta = np.exp(z_all[:n_free])
    res = res[:-1]
    rms = float(np.sqrt(np.mean(res[problem.valid] ** 2)))
    fits = rms <= options.max_misfit * noise
    values = {name: float(v) for name, v in zip(free, theta)}
    ci95 = {name: (float(np.exp(ci_all[j, 0])), float(np.exp(ci_all[j, 1]))) for j, name in enumerate(free)}
    corr_active = stats["corr"]
    corr = np.full((z_all.size, z_all.size), np.nan)
    corr[np.ix_(active, active)] = corr_active
    corr = corr[:n_free, :n_free]
    reasons = {name: _why_not_identifiable(j, free, values, ci95, sigma_all[j], (log_lo[j], log_hi[j]),
                                           (ci_all[j, 0], ci_all[j, 1]), corr, fits, options)
               for j, name in enumerate(free)}
    # Two optima as good whose intervals together stay within max_rel_ci give one measurement; flag
    # only those they make too uncertain, and say why.
    for j, other in two_optima.items():
        if reasons[free[j]]:
            reasons[free[j]] = (f"two optima fit equally well ({free[j]} {values[free[j]]:.4g} and {other:.4g}, "
                                f"within the 95 % chi-square threshold; the interval covers both: "
                                f"{reasons[free[j]]}); a longer record or another gait may choose")
    identifiable = {name: not why for name, why in reasons.items()}
    # Covariance in SI units from the log-parameter one (d theta = theta d log theta).
    sd = theta * sigma_all[:n_free]
    with np.errstate(invalid="ignore"):
        outer = np.outer(sd, sd)
        cov = np.where(np.isfinite(outer), np.nan_to_num(corr) * np.where(np.isfinite(outer), outer, 0.0), np.inf)
    params = _make_params(fixed, free, theta)
    predicted = problem.simulate_positions([params], [z_all[i_off]], [z_all[i_ext]])[0]
    n = problem.index.size
    simulated = pd.DataFrame({"t_s": t, "back_x_m": np.nan, "front_x_m": np.nan})
    simulated.loc[problem.index, "back_x_m"] = predicted[:n] + origin[0]
    simulated.loc[problem.index, "front_x_m"] = predicted[n:] + origin[1]
    seg_res = problem.segment_of_residual()
    segments = pd.DataFrame({
        "segment": np.arange(problem.n_seg),
        "t_start_s": t[problem.cuts],
        "t_end_s": t[problem.ends - 1],
        "back_x0_m": problem.x0[:, 0] + origin[0],
        "front_x0_m": problem.x0[:, 1] + origin[1],
        "rms_m": [float(np.sqrt(np.mean(res[(seg_res == j) & problem.valid] ** 2))) for j in range(problem.n_seg)],
    })
    weak = [f"{name} ({why})" for name, why in reasons.items() if why]
    if not fits:
        message = (f"the model does not explain the data: residual RMS {rms * 1e3:.3f} mm is more than "
                   f"{options.max_misfit:g} times the noise ({noise * 1e3:.3f} mm); no parameter is identifiable")
    elif weak:
        message = f"converged; not identifiable from these data: {'; '.join(weak)} (read their ci95)"
    else:
        message = "converged"
    return FitResult(
        free=free,
        values=values,
        ci95=ci95,
        identifiable=identifiable,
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
        seconds=float(time.perf_counter() - started),
        success=bool(fits and np.isfinite(res).all()),
        message=message,
        simulated=simulated,
        measured=table.copy(),
        segments=segments,
        interval_parts=parts,
    )
