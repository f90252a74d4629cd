"""Model identification: fit the lumped model's parameters to a tracked experiment.

Given the casing positions of an experiment (``t_s, back_x_m, front_x_m``, NaN
allowed) and the actuation it received, :func:`fit_model` estimates the free
parameters of :class:`~wormtrack.model.RobotParams` (stiffness ``k``, damping ``c``,
friction coefficients), the unknown time offset between video and actuation and
the front-back extension offset, with 95 % confidence intervals and a flag per
parameter saying whether the data pin it down.

Method
------
A plain least-squares fit of one simulation of the whole record, from zero initial
conditions, stalls or wanders: stick/slip makes the cost rugged and errors
accumulate over the strides. So:

1. **Rests** (:func:`find_rests`): the record is cut where both casings stand
   still (windowed speed below a threshold set from the measured noise). A rest
   is a known state: measured positions, zero velocities.
2. **Multiple shooting** (:class:`~wormtrack.fit.shooting.ShootingProblem`): each
   segment, from the middle of one rest to the middle of the next, is simulated
   from its rest with the measured actuation and compared with both casings, so
   errors cannot pile up over strides. A block that has just stopped often rests
   at the edge of its static band; each start is moved, by the least amount, into
   the band where the candidate keeps both blocks stuck while the data show the rest.
3. **Global stage**: a Latin hypercube of candidates (log-uniform within
   ``search_span`` of the start) evaluated with
   :func:`~wormtrack.simulate.simulate_segments`, all segments in one call.
4. **Local stage**: CMA-ES, which copes with the discontinuities stick/slip events
   put in the cost, then a :func:`scipy.optimize.least_squares` polish (robust
   ``soft_l1`` loss scaled to the noise, batched central differences) of the
   parameters and every rest position jointly; with the rests fitted, another
   round of CMA-ES and polish (``alternations``) looks for the joint optimum.
5. **Walk along mu_s_low**: in small steps each side of the optimum, everything
   else refitted at each, repeated from any lower point found. The simulation
   study found optima 5-15 % in mu_s_low from a better one, behind stick/slip
   ridges that a polish does not cross. Then one more global candidate is
   polished (``n_guard``); an equally good one widens the interval.
6. **Uncertainty**: ``s² (JᵀWJ)⁻¹`` at the optimum (rests fitted jointly) and a
   quadratic response surface, each scaled for residuals correlated over frames
   (:mod:`~wormtrack.fit.noise`: each casing's autocorrelation measured in the
   residuals, pooled over segments; a tracker's errors and a model's misfit persist
   over frames, so ``n`` residuals are worth far fewer independent samples), widened
   where a sandwich estimate clustered by segment is larger, multiplied by
   ``FitOptions.ci_scale`` (calibrated by a simulation study,
   ``benchmarks/FIT_STUDY.md``: the curvature alone is too narrow on stick/slip
   data), then widened by every evaluated point within the 95 % likelihood-ratio
   threshold (its chi-square scaled for the correlation alike), and by every point
   of the walk (a measured profile) within the same calibrated level as the
   curvature (``ci_scale``² x 3.84).
7. **Identifiable** means "use the value as a measurement": the model explains
   the data, the interval is defined, reaches no bound, lies within the
   parameter's tolerance (``max_rel_ci``: ±5 % for k and c, ±3 % for mu_s_high,
   ±10 % else) and the parameter is not correlated beyond
   ``max_abs_correlation`` with another. Otherwise ``not_identifiable_because``
   says which rule failed; read the interval, not the value.

Modules: :mod:`~wormtrack.fit.core` (:func:`fit_model`, the outline of the stages),
:mod:`~wormtrack.fit.options` (:class:`FitOptions`), :mod:`~wormtrack.fit.result`
(:class:`FitResult`), :mod:`~wormtrack.fit.stages` (the stages, on one object holding
their state), :mod:`~wormtrack.fit.intervals` (covariance, response surface, the
identifiability rule), :mod:`~wormtrack.fit.noise` (the residuals' correlation over frames), :mod:`~wormtrack.fit.io` (load_trajectory, load_actuation,
sample_trajectory, save_fit), :mod:`~wormtrack.fit.rests`, :mod:`~wormtrack.fit.shooting`,
:mod:`~wormtrack.fit.search` (Latin hypercube, CMA-ES, scans), :mod:`~wormtrack.fit.progress`
(a line per stage on a terminal). The figure is
:func:`wormtrack.plots.plot_fit`.

References
----------
Ge et al., Bioinspir. Biomim. 14 036004 (2019): eqs. (1), (5)-(9), (13), (14) (the
model fitted), table 1 (the gait), section 6 (experiments).
H. G. Bock and K. J. Plitt, "A multiple shooting algorithm for direct solution of
optimal control problems", IFAC Proc. 17 (1984) 1603-1608.
N. Hansen, "The CMA evolution strategy: a tutorial", arXiv:1604.00772 (2016).
"""

from wormtrack.fit.core import DEFAULT_BOUNDS, DEFAULT_MAX_REL_CI, FREE_PARAMETERS, FitOptions, FitResult, fit_model
from wormtrack.fit.io import TRAJECTORY_COLUMNS, load_actuation, load_trajectory, sample_trajectory, save_fit
from wormtrack.fit.rests import find_rests

__all__ = [
    "FREE_PARAMETERS",
    "DEFAULT_BOUNDS",
    "DEFAULT_MAX_REL_CI",
    "TRAJECTORY_COLUMNS",
    "FitOptions",
    "FitResult",
    "fit_model",
    "find_rests",
    "load_trajectory",
    "load_actuation",
    "sample_trajectory",
    "save_fit",
]
