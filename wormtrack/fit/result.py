"""What :func:`~wormtrack.fit.fit_model` returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.fit.noise import ResidualNoise
from wormtrack.model import RobotParams

__all__ = ["FitResult"]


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
        elapsed s, simulations so far) of the fit; ``kappa`` (per estimate) and ``kappa_lr``: how much
        the residuals' correlation over frames inflates the variances and the likelihood-ratio thresholds.
    residual_noise : ResidualNoise or None
        The noise of the residuals at the optimum: their standard deviation, autocorrelation
        over frames per casing (lag-1 ``rho``) and the independent samples they are worth
        (``n_effective``); see :mod:`wormtrack.fit.noise`. ``noise_sigma_m`` is the
        scatter at the rests, which a tracker can make far smaller than its error in motion.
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
    residual_noise: ResidualNoise | None = None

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
            "residual_noise": None if self.residual_noise is None else self.residual_noise.to_dict(),
        }

    def plot(self):
        """Measured vs simulated positions of both casings, and the residuals; see :func:`wormtrack.plots.plot_fit`."""
        from wormtrack.plots import fit_title, plot_fit

        return plot_fit(self.measured, self.simulated, title=fit_title(self))
