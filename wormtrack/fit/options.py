"""The settings of :func:`~wormtrack.fit.fit_model`: what is free, how far to search, how to read the intervals."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Mapping

from wormtrack.errors import check_all
from wormtrack.simulate import SimOptions

__all__ = ["FREE_PARAMETERS", "DEFAULT_BOUNDS", "DEFAULT_MAX_REL_CI", "OTHER_MAX_REL_CI", "FitOptions"]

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



DEFAULT_MAX_REL_CI: dict[str, float] = {"k": 0.05, "c": 0.05, "mu_s_high": 0.03, "front_mu_s_high": 0.03}
"""Relative 95 % half-width up to which a parameter is flagged identifiable (the accuracy
targets of the fit); parameters not named here: :data:`OTHER_MAX_REL_CI`."""
OTHER_MAX_REL_CI = 0.10
"""The ``max_rel_ci`` of a parameter :data:`DEFAULT_MAX_REL_CI` does not name."""


def _check_max_rel_ci(limits: Any) -> list[str | None]:
    if isinstance(limits, Mapping):
        return ([f"`max_rel_ci` names an unknown parameter {name!r}" for name in limits if name not in FREE_PARAMETERS]
                + [None if isinstance(v, (int, float)) and v > 0 else f"`max_rel_ci` of {name!r} must be positive, got {v!r}"
                   for name, v in limits.items()])
    return [None if isinstance(limits, (int, float)) and limits > 0 else f"`max_rel_ci` must be positive, got {limits!r}"]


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
    cma_stall_generations, cma_stall_chi2
        A CMA-ES also stops when its best cost has fallen by less than
        ``cma_stall_chi2`` chi-square units (cost over half the measured noise
        variance, before any allowance for correlated residuals) over the last
        ``cma_stall_generations`` generations: a least-squares polish follows each
        search, and a unit is a quarter of the 95 % threshold's 3.84 in those units
        (the intervals' thresholds, allowing for correlation, are wider). 0 generations: only ``cma_tol`` and ``cma_generations``.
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
    input_hold_s : float
        How long after their last sample the inputs are taken to hold it, s: the
        time offset may reach this far past the end of the inputs. A pressure log
        that stops with the video would otherwise pin the offset at the end of its
        range, with the estimate on the edge of its interval.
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
        Segment simulations per :func:`~wormtrack.simulate.simulate_segments` call: a
        whole generation of candidates in one parallel call. Each run keeps only the
        positions at the video's samples, so memory does not limit it.
    simulation : SimOptions
        Simulator options; the default stops a block whose speed changes sign
        within a step, so that it cannot skip over the ±vs band.
    seed : int
        Seed of the Latin hypercube and of CMA-ES.

    Notes
    -----
    ``ci_scale`` and the rules of the walk and the guard were calibrated by the
    coverage study of ``benchmarks/bench_fit.py --coverage``; its figures and the
    variants tried are in ``benchmarks/FIT_STUDY.md``.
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
    cma_stall_generations: int = 10
    cma_stall_chi2: float = 1.0
    max_nfev: int = 30
    fd_step: float = 0.01
    offset_step_s: float = 0.004
    extension_step_m: float = 2e-5
    loss: Literal["soft_l1", "huber", "cauchy", "linear"] = "soft_l1"
    f_scale_sigmas: float = 3.0
    offset_range_s: tuple[float, float] = (-2.0, 2.0)
    input_hold_s: float = 0.1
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
    max_runs_per_call: int = 8192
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
                None if self.n_global >= 0 else f"`n_global` must be >= 0, got {self.n_global}",
                None if self.search_span >= 1 else f"`search_span` must be >= 1, got {self.search_span}",
                None if self.n_refine >= 1 else f"`n_refine` must be >= 1, got {self.n_refine}",
                None if self.restarts >= 0 else f"`restarts` must be >= 0, got {self.restarts}",
                None if self.cma_population >= 4 else f"`cma_population` must be >= 4, got {self.cma_population}",
                None if self.cma_generations >= 0 else f"`cma_generations` must be >= 0, got {self.cma_generations}",
                None if self.cma_sigma > 0 else f"`cma_sigma` must be positive, got {self.cma_sigma}",
                None if self.cma_tol > 0 else f"`cma_tol` must be positive, got {self.cma_tol}",
                None if self.cma_stall_generations >= 0
                else f"`cma_stall_generations` must be >= 0, got {self.cma_stall_generations}",
                None if self.cma_stall_chi2 >= 0 else f"`cma_stall_chi2` must be >= 0, got {self.cma_stall_chi2}",
                None if self.max_nfev >= 0 else f"`max_nfev` must be >= 0, got {self.max_nfev}",
                None if 0 < self.fd_step < 0.5 else f"`fd_step` must lie in (0, 0.5), got {self.fd_step}",
                None if self.offset_step_s > 0 else f"`offset_step_s` must be positive, got {self.offset_step_s}",
                None if self.extension_step_m > 0 else f"`extension_step_m` must be positive, got {self.extension_step_m}",
                None if self.loss in ("soft_l1", "huber", "cauchy", "linear") else f"unknown `loss` {self.loss!r}",
                None if self.f_scale_sigmas > 0 else f"`f_scale_sigmas` must be positive, got {self.f_scale_sigmas}",
                None if range_ok else f"`offset_range_s` must be (low, high), got {self.offset_range_s!r}",
                None if self.max_extension_offset_m > 0 else "`max_extension_offset_m` must be positive",
                None if self.input_hold_s >= 0 else f"`input_hold_s` must be >= 0, got {self.input_hold_s}",
                None if self.rest_window_s > 0 else f"`rest_window_s` must be positive, got {self.rest_window_s}",
                None if self.min_rest_s > 0 else f"`min_rest_s` must be positive, got {self.min_rest_s}",
                None if self.rest_speed_m_s is None or self.rest_speed_m_s > 0 else "`rest_speed_m_s` must be positive",
                None if self.min_segments >= 1 else f"`min_segments` must be >= 1, got {self.min_segments}",
                *_check_max_rel_ci(self.max_rel_ci),
                None if self.max_misfit > 1 else f"`max_misfit` must exceed 1, got {self.max_misfit}",
                None if self.min_noise_m > 0 else f"`min_noise_m` must be positive, got {self.min_noise_m}",
                None if self.n_scan == 0 or self.n_scan >= 3 else f"`n_scan` must be 0 or >= 3, got {self.n_scan}",
                None if self.n_surface >= 0 else f"`n_surface` must be >= 0, got {self.n_surface}",
                None if self.surface_rounds >= 1 else f"`surface_rounds` must be >= 1, got {self.surface_rounds}",
                None if self.n_guard >= 0 else f"`n_guard` must be >= 0, got {self.n_guard}",
                None if self.path_steps >= 0 else f"`path_steps` must be >= 0, got {self.path_steps}",
                None if self.path_step > 0 else f"`path_step` must be positive, got {self.path_step}",
                None if self.path_nfev >= 1 else f"`path_nfev` must be >= 1, got {self.path_nfev}",
                None if self.path_rounds >= 1 else f"`path_rounds` must be >= 1, got {self.path_rounds}",
                None if self.guard_nfev >= 1 else f"`guard_nfev` must be >= 1, got {self.guard_nfev}",
                None if self.alternations >= 0 else f"`alternations` must be >= 0, got {self.alternations}",
                None if 0 < self.max_abs_correlation <= 1
                else f"`max_abs_correlation` must lie in (0, 1], got {self.max_abs_correlation}",
                None if self.ci_scale >= 1 else f"`ci_scale` must be >= 1, got {self.ci_scale}",
                None if self.max_runs_per_call >= 1 else "`max_runs_per_call` must be >= 1",
                None if isinstance(self.simulation, SimOptions) else "`simulation` must be SimOptions",
            ],
            context="FitOptions",
        )
