"""Friction from several slides and from a spring scale.

Several tilts of one block, one unknown scale (:func:`fit_multi_tilt`): with the
acceleration in px/s² only, ``a_i / cos θ_i = s g tan θ_i - s g μk`` is a straight line
whose slope gives the scale and whose root gives μk. A spring-scale pull
(:func:`kinetic_from_force`): ``μk = F / (M g)`` (Ge et al. 2019, section 4).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.incline._common import G_M_S2, _finite, numbers, opt, problems
from wormtrack.incline.slide import SlideResult
from wormtrack.schema import TILT_POINT_COLUMNS

__all__ = ["MultiTiltFit", "fit_multi_tilt", "KineticResult", "kinetic_from_force"]


@dataclass(frozen=True)
class MultiTiltFit:
    """Scale and kinetic friction from slides at several tilts (see :func:`fit_multi_tilt`).

    Attributes
    ----------
    scale_px_per_m, scale_uncertainty_px_per_m : float
    mu_k, mu_k_uncertainty : float
    slope, intercept : float
        Of the line ``a/cos θ = slope · tan θ + intercept`` (px/s²).
    chi2, dof : float, int
        χ² of the weighted fit; with ``dof > 0`` and ``chi2/dof > 1`` the parameter
        uncertainties are scaled by ``sqrt(chi2/dof)`` (the scatter is larger than the
        stated errors).
    points : DataFrame
        Per tilt: ``theta_deg, accel_px_s2, tan_theta, accel_over_cos_px_s2,
        sigma_px_s2, residual_px_s2, mu_k`` (each tilt's μk with the common scale).
    """

    scale_px_per_m: float
    scale_uncertainty_px_per_m: float
    mu_k: float
    mu_k_uncertainty: float
    slope: float
    intercept: float
    chi2: float
    dof: int
    points: pd.DataFrame = field(repr=False, compare=False)

    @property
    def mu_k_spread(self) -> float:
        """Sample standard deviation of the per-tilt μk values."""
        return float(self.points["mu_k"].std(ddof=1)) if len(self.points) > 1 else math.nan

    @property
    def uncertainties(self) -> dict[str, float]:
        return {"scale_px_per_m": self.scale_uncertainty_px_per_m, "mu_k": self.mu_k_uncertainty}

    def __iter__(self):
        """Unpack as ``scale_px_per_m, mu_k, uncertainties``."""
        return iter((self.scale_px_per_m, self.mu_k, self.uncertainties))

    def to_dict(self) -> dict[str, Any]:
        return (
            numbers(self, "scale_px_per_m scale_uncertainty_px_per_m mu_k mu_k_uncertainty mu_k_spread")
            | {"slope_px_s2": opt(self.slope), "intercept_px_s2": opt(self.intercept), "chi2": opt(self.chi2)}
            | {"dof": self.dof, "points": self.points.to_dict(orient="records")}
        )

    def plot(self, ax=None):
        """``a / cos θ`` against ``tan θ`` with the fitted line (:func:`wormtrack.plots.plot_multi_tilt`).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Draw on it instead of a new figure.
        """
        from wormtrack.plots import plot_multi_tilt

        return plot_multi_tilt(self, ax=ax)


def _tilt_points(results) -> pd.DataFrame:
    rows = []
    for k, item in enumerate(results):
        if isinstance(item, SlideResult):
            rows.append((item.theta_deg, item.accel_px_s2, item.theta_uncertainty_deg, item.accel_px_s2_uncertainty, item.video))
        elif isinstance(item, Mapping):
            rows.append(
                (
                    item.get("theta_deg"),
                    item.get("accel_px_s2", item.get("accel")),
                    item.get("theta_uncertainty_deg", 0.0),
                    item.get("accel_px_s2_uncertainty", item.get("accel_uncertainty", 0.0)),
                    str(item.get("video", k)),
                )
            )
        else:
            values = tuple(item)
            if len(values) not in (2, 4):
                raise InputError(f"tilt {k}: give (theta_deg, accel) or (theta_deg, accel, u_theta_deg, u_accel), got {values!r}")
            theta, accel = values[:2]
            u_theta, u_accel = values[2:] if len(values) == 4 else (0.0, 0.0)
            rows.append((theta, accel, u_theta, u_accel, str(k)))
    table = pd.DataFrame(rows, columns=list(TILT_POINT_COLUMNS))
    found = []
    for k, row in table.iterrows():
        if not (_finite(row.theta_deg) and 0 < abs(row.theta_deg) < 90):
            found.append(f"tilt {k}: theta_deg must lie in (0, 90), not {row.theta_deg!r}")
        if not _finite(row.accel_px_s2):
            found.append(f"tilt {k}: acceleration must be a number, not {row.accel_px_s2!r}")
        if not (_finite(row.theta_uncertainty_deg) and row.theta_uncertainty_deg >= 0 and _finite(row.accel_uncertainty_px_s2) and row.accel_uncertainty_px_s2 >= 0):
            found.append(f"tilt {k}: uncertainties must be numbers >= 0")
    check_all(found, context="fit_multi_tilt")
    return table


def fit_multi_tilt(results: Sequence[SlideResult | Mapping[str, float] | Sequence[float]], *, g_m_s2: float = G_M_S2) -> MultiTiltFit:
    """Image scale and μk from slides of one block at several tilts, without a ruler.

    With the acceleration known in px/s² only (``a_i = s · g (sin θ_i - μk cos θ_i)``
    for an unknown scale ``s`` in px/m),

        a_i / cos θ_i = s g · tan θ_i - s g μk

    is a straight line in ``tan θ_i``: its slope gives ``s = slope / g`` and its
    intercept ``μk = -intercept / slope``. The fit is weighted least squares with the
    effective variance of each point (its acceleration error and its angle error,
    which moves both coordinates), iterated on the slope. A frame-rate error scales
    every ``a_i`` alike and so leaves μk unchanged (it moves only ``s``).

    Parameters
    ----------
    results : sequence
        :class:`SlideResult` objects, mappings with ``theta_deg``, ``accel_px_s2`` (and
        optional ``theta_uncertainty_deg``, ``accel_px_s2_uncertainty``), or tuples
        ``(theta_deg, accel_px_s2[, u_theta_deg, u_accel_px_s2])``. At least two
        different tilts.
    g_m_s2 : float
        Gravitational acceleration, m/s².

    Returns
    -------
    MultiTiltFit
        Unpacks as ``scale_px_per_m, mu_k, uncertainties``.

    Examples
    --------
    >>> fit = fit_multi_tilt([(22.0, 361.0), (24.1, 451.0), (26.7, 779.0), (28.9, 906.0)])  # doctest: +SKIP
    >>> scale, mu_k, uncertainties = fit
    """
    table = _tilt_points(results)
    if len(table) < 2:
        raise InputError(f"fit_multi_tilt needs slides at 2 or more tilts, got {len(table)}")
    th = np.radians(np.abs(table["theta_deg"].to_numpy(float)))
    a = table["accel_px_s2"].to_numpy(float)
    u_th = np.radians(table["theta_uncertainty_deg"].to_numpy(float))
    u_a = table["accel_uncertainty_px_s2"].to_numpy(float)
    x = np.tan(th)
    y = a / np.cos(th)
    if np.ptp(x) < 1e-6:
        raise InputError("fit_multi_tilt needs at least two different tilts")
    design = np.column_stack([x, np.ones_like(x)])
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    weighted = bool(np.any(u_a > 0) or np.any(u_th > 0))
    var = np.ones_like(x)
    for _ in range(5):
        slope = coef[0]
        # d(residual)/dθ = d(a/cosθ)/dθ - slope d(tanθ)/dθ = (a sinθ - slope) / cos²θ
        var = (u_a / np.cos(th)) ** 2 + ((a * np.sin(th) - slope) / np.cos(th) ** 2 * u_th) ** 2
        if not weighted:
            var = np.ones_like(x)
            break
        var = np.maximum(var, 1e-12 * max(float(np.max(var)), 1e-300))
        w = 1 / var
        coef = np.linalg.solve(design.T @ (design * w[:, None]), design.T @ (w * y))
    w = 1 / var
    cov = np.linalg.inv(design.T @ (design * w[:, None]))
    resid = y - design @ coef
    chi2 = float(np.sum(w * resid**2))
    dof = len(x) - 2
    if not weighted:
        # No stated errors: the scatter of the points is the only error estimate.
        cov = cov * (chi2 / dof if dof > 0 else math.nan)
    elif dof > 0 and chi2 / dof > 1:
        cov = cov * (chi2 / dof)
    slope, intercept = float(coef[0]), float(coef[1])
    if slope <= 0:
        raise InputError(
            f"the accelerations do not grow with the tilt (slope {slope:.3g} px/s²): check the tilts and the fits"
        )
    scale = slope / g_m_s2
    mu = -intercept / slope
    grad = np.array([intercept / slope**2, -1 / slope])  # d mu / d(slope, intercept)
    u_mu = math.sqrt(max(float(grad @ cov @ grad), 0.0)) if np.all(np.isfinite(cov)) else math.nan
    u_scale = math.sqrt(cov[0, 0]) / g_m_s2 if np.isfinite(cov[0, 0]) else math.nan
    points = table.assign(
        tan_theta=x,
        accel_over_cos_px_s2=y,
        sigma_px_s2=np.sqrt(var) if weighted else np.nan,
        residual_px_s2=resid,
        mu_k=x - y / slope,
    )
    return MultiTiltFit(
        scale_px_per_m=scale,
        scale_uncertainty_px_per_m=u_scale,
        mu_k=mu,
        mu_k_uncertainty=u_mu,
        slope=slope,
        intercept=intercept,
        chi2=chi2,
        dof=dof,
        points=points,
    )


@dataclass(frozen=True)
class KineticResult:
    """``μk = F / (M g)`` from a spring-scale pull (see :func:`kinetic_from_force`).

    Attributes
    ----------
    force_n, mass_kg : float
        The force that keeps the robot sliding (N) and the mass pulled (kg).
    mu_k, mu_k_uncertainty : float
        The kinetic coefficient and its standard error.
    mu_s : float
        The static coefficient given (NaN without one).
    ratio_k_s, ratio_uncertainty : float
        ``μk / μs`` and its standard error (NaN without μs).
    """

    force_n: float
    mass_kg: float
    mu_k: float
    mu_k_uncertainty: float
    mu_s: float
    ratio_k_s: float
    ratio_uncertainty: float

    @property
    def message(self) -> str:
        text = f"μk = {self.mu_k:.4f}"
        if self.mu_k_uncertainty > 0:
            text += f" ± {self.mu_k_uncertainty:.4f}"
        if np.isfinite(self.ratio_k_s):
            text += f", μk/μs = {self.ratio_k_s:.3f} (paper eq. 14 assumes 0.75)"
        return text

    def to_dict(self) -> dict[str, Any]:
        return (
            {"force_n": self.force_n, "mass_kg": self.mass_kg, "mu_k": self.mu_k, "mu_k_uncertainty": self.mu_k_uncertainty}
            | numbers(self, "mu_s ratio_k_s ratio_uncertainty")
            | {"message": self.message}
        )


def kinetic_from_force(
    force_n: float,
    mass_kg: float,
    *,
    mu_s: float | None = None,
    force_uncertainty_n: float = 0.0,
    mass_uncertainty_kg: float = 0.0,
    mu_s_uncertainty: float = 0.0,
    g_m_s2: float = G_M_S2,
) -> KineticResult:
    """Kinetic friction from the force that keeps the robot sliding on level ground.

    ``μk = F / (M g)`` (paper section 4), and ``μk / μs`` when μs is given (the model
    assumes 0.75, eq. 14). Uncertainties propagate in quadrature (relative errors add).

    Parameters
    ----------
    force_n : float
        Spring-scale force, N.
    mass_kg : float
        Mass pulled, kg.
    mu_s : float, optional
        Static coefficient of the same pair, for ``μk / μs``.
    force_uncertainty_n, mass_uncertainty_kg, mu_s_uncertainty : float
        Standard errors of the force, the mass and μs.
    g_m_s2 : float
        Gravitational acceleration, m/s².

    Returns
    -------
    KineticResult

    Examples
    --------
    >>> kinetic_from_force(2.943, 0.4, mu_s=1.0).mu_k
    0.75
    """
    check_all(
        problems("positive", {"mass_kg": mass_kg, "g_m_s2": g_m_s2})
        + problems("positive", {"mu_s": mu_s}, optional=True)
        + problems(">= 0", {"force_n": force_n, "force_uncertainty_n": force_uncertainty_n})
        + problems(">= 0", {"mass_uncertainty_kg": mass_uncertainty_kg, "mu_s_uncertainty": mu_s_uncertainty}),
        context="kinetic friction",
    )
    mu = float(force_n) / (float(mass_kg) * g_m_s2)
    if not math.isfinite(mu):
        raise InputError(f"kinetic friction: `force_n` {force_n} N over `mass_kg` {mass_kg} kg gives no finite mu_k; check the units")
    rel = math.hypot(force_uncertainty_n / force_n if force_n else 0.0, mass_uncertainty_kg / mass_kg)
    u_mu = mu * rel if force_n else force_uncertainty_n / (mass_kg * g_m_s2)
    ratio = u_ratio = math.nan
    if mu_s is not None:
        ratio = mu / float(mu_s)
        u_ratio = abs(ratio) * math.hypot(rel, mu_s_uncertainty / mu_s) if force_n else u_mu / mu_s
    return KineticResult(
        force_n=float(force_n),
        mass_kg=float(mass_kg),
        mu_k=mu,
        mu_k_uncertainty=u_mu,
        mu_s=math.nan if mu_s is None else float(mu_s),
        ratio_k_s=ratio,
        ratio_uncertainty=u_ratio,
    )
