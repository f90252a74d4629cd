"""fit_model: identify the lumped model's parameters from a tracked experiment.

See the package docstring (:mod:`wormtrack.fit`) for the method; the stages it runs
are in :mod:`wormtrack.fit.stages`.
"""

from __future__ import annotations

from typing import Literal, Mapping, Sequence

import pandas as pd
from threadpoolctl import threadpool_limits

from wormtrack.fit.options import DEFAULT_BOUNDS, DEFAULT_MAX_REL_CI, FREE_PARAMETERS, FitOptions
from wormtrack.fit.progress import Progress, resolve_progress
from wormtrack.fit.result import FitResult
from wormtrack.fit.stages import FitRun
from wormtrack.gait import ActuationInputs
from wormtrack.model import RobotParams

__all__ = ["FREE_PARAMETERS", "DEFAULT_BOUNDS", "DEFAULT_MAX_REL_CI", "FitOptions", "FitResult", "fit_model"]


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
    progress: bool | Progress | None = False,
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
    progress : bool or callable
        Report each stage of the fit as it ends (``setup``, ``global``, ``local``,
        ``joint``, ``path``, ``guard``, ``polish``, ``scans``, ``surface``): ``True``
        prints a line per stage on stderr (see :mod:`wormtrack.fit.progress`), a
        callable is called as ``progress(stage, elapsed_s, n_simulations)``; off by
        default.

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
    >>> from wormtrack.simulate import simulate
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
        fit = FitRun(trajectory, inputs, free=free, fixed=fixed, initial=initial, bounds=bounds,
                     time_offset=time_offset, options=options, progress=resolve_progress(progress))  # checks, rests, segments
        fit.global_search()  # Latin hypercube of candidates around the start
        fit.local_polish()   # CMA-ES of the best ones, rests at their measured positions
        fit.joint_polish()   # least squares of the parameters and every rest together
        fit.walk()           # along mu_s_low, to a better optimum behind a stick/slip ridge
        fit.guard()          # the next distinct candidates: a second optimum as good?
        fit.hold_rests()     # the rests fixed at their joint fit from here on
        fit.scan()           # one-dimensional cost scans through the optimum
        fit.curvature()      # sigma from the Jacobian, the joint fit and a response surface
        fit.widen()          # the interval widened by every point the data do not tell apart
        return fit.result()
