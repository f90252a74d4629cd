"""The samples' robot: the parameters the paper leaves open, and what they make of table 2.

:data:`SAMPLE_ROBOT` and :data:`SAMPLE_GAIT` are the model and gait settings of the
shipped samples (the reasoning is in their docstrings and README's "Sample data");
:func:`gait_performance` measures speed and anchor slip of a gait over many models in
one batch, :func:`surface_speeds` compares the presets with table 2, and
:func:`tune_surface_friction` is how the presets' friction (the anchor's grip, the
deflated casing's coefficient and the kinetic ratio) was chosen.
``benchmarks/sweep_samples.py`` maps every choice.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.schema import FRICTION_SWEEP_COLUMNS, GAIT_PERFORMANCE_COLUMNS, SURFACE_SPEED_COLUMNS
from wormtrack.synth.scene import SURFACES

__all__ = [
    "SAMPLE_ROBOT",
    "SAMPLE_GAIT",
    "SAMPLE_PHASES_S",
    "robot_params",
    "sample_gait",
    "paper_speed_m_s",
    "gait_performance",
    "surface_speeds",
    "SAMPLE_MAX_SLIP_FRACTION",
    "SAMPLE_MAX_MU",
    "FrictionChoice",
    "friction_sweep",
    "choose_friction",
    "tune_surface_friction",
]


SAMPLE_ROBOT: dict[str, float] = {"k": 545.0}
"""Model parameters of the sample robot that differ from :class:`~wormtrack.model.RobotParams`'s.

The paper's k = 200 N/m was identified for its figure-7 simulation, not from the robot:
the central actuator's effective stiffness is left open. With the anchors holding, a
stride is the swing of the spring's extension, about (fa - friction of the free
blocks) / k with fa = 19.3 kPa x sa = 18.6 N, so k is set by HDPE forward's stride
(table 2: 8.9 mm/s over 3 s): 545 N/m.
"""

SAMPLE_GAIT: dict[str, Any] = {"lag_s": 0.1, "central_lag_s": 0.5, "front_lag_s": 0.3}
"""Settings of :class:`~wormtrack.gait.Table1Gait` the paper leaves open, as the samples use them.

The anchors' pressures settle within a few tenths of a second (figure 9: lag 0.1 s).
The central actuator fills more slowly (lag 0.5 s): with one lag for all, its 18.6 N
reaches the anchored block through the spring before the free block follows, and the
front anchor slips 40-60 % of the stride; with 0.5 s the extension follows the force
and the anchors hold (figure 11). The front anchor's slower response (0.3 s, the longer
tube) is the only asymmetry of the robot: the model is mirror-symmetric, so without one
HDPE backward would be exactly as fast as forward (table 2: 7.0 against 8.9 mm/s); a
slower front anchor makes the back one slip in the backward contraction (16 % of the
stride), 0.45 s would make it slip beyond 20 %. The phases of the stance are
:data:`SAMPLE_PHASES_S`.
"""

SAMPLE_PHASES_S: dict[str, float] = {"phase 3": 0.6, "phase 4": 0.9}
"""Durations of the stance's phases 3 and 4 in the samples' gait, s; phase 1 takes the rest.

Table 1 gives only the stance (1.8 s, or 2.3 s in the 3.5 s strides). Phase 3 (both
anchors set, central still inflated) must outlast the front anchor's grip (about 0.2 s)
to leave a rest with both casings still, where a fit cuts the record; phase 4 (the
contraction) must empty the slow central actuator before phase 1 releases the front
anchor, or the released casing is dragged back. What the 3.5 s strides add is rest in
phase 1: their strides are as long as the 3.0 s ones, and slower.
"""


def robot_params(surface: str, **overrides: Any) -> RobotParams:
    """Model parameters of the sample robot with the friction of a surface preset.

    Parameters
    ----------
    surface : str
        Key of :data:`~wormtrack.synth.scene.SURFACES`.
    **overrides
        :class:`~wormtrack.model.RobotParams` fields replacing the preset's and
        :data:`SAMPLE_ROBOT`'s.
    """
    check_all([None if surface in SURFACES else f"unknown surface {surface!r}; choose one of {sorted(SURFACES)}"])
    return RobotParams(**{**SAMPLE_ROBOT, **SURFACES[surface].friction(), **overrides})


def sample_gait(direction: Literal["forward", "backward"] = "forward", stride_period_s: float = 3.0, *,
                reverse_every_s: float | None = None) -> Table1Gait:
    """The table-1 gait of the samples (:data:`SAMPLE_GAIT`, :data:`SAMPLE_PHASES_S`), protrusion 1.2 s.

    Parameters
    ----------
    direction : {"forward", "backward"}
        Direction of the first stride.
    stride_period_s : float
        Stride period, s (table 2: 3.0 or 3.5); phase 1 is what is left after 1.2 s of
        protrusion and phases 3 and 4.
    reverse_every_s : float, optional
        Reverse the direction every this many seconds.
    """
    protrusion = 1.2
    phase3, phase4 = SAMPLE_PHASES_S["phase 3"], SAMPLE_PHASES_S["phase 4"]
    phase1 = stride_period_s - protrusion - phase3 - phase4
    check_all([None if phase1 > 0 else f"`stride_period_s` must exceed {protrusion + phase3 + phase4:g} s "
               f"(protrusion and phases 3 and 4), got {stride_period_s}"])
    return Table1Gait(direction=direction, protrusion_s=protrusion, stance_s=stride_period_s - protrusion,
                      stance_split=(phase3, phase4, phase1), reverse_every_s=reverse_every_s, **SAMPLE_GAIT)


def _gait(surface: str, direction: str, reverse_every_s: float | None, stride_period_s: float | None) -> Table1Gait:
    return sample_gait(direction, stride_period_s or SURFACES[surface].stride_period_s, reverse_every_s=reverse_every_s)


def paper_speed_m_s(surface: str, surface_after: str | None = None, direction: str = "forward",
                    incline_deg: float = 0.0) -> float:
    """Table 2's speed (or the 7.5 deg test's) for a crawl, m/s; NaN when the paper has none.

    Parameters
    ----------
    surface, surface_after : str, str or None
        Preset under the robot, and the one after a joint.
    direction : str
        ``forward``, ``backward`` or ``bidirectional``.
    incline_deg : float
        Slope, degrees.
    """
    if surface_after is not None:
        return 0.0058 if {surface, surface_after} == {"foam", "hdpe"} else float("nan")
    if incline_deg != 0:
        return 0.0061 if (surface == "hdpe" and abs(incline_deg - 7.5) < 1e-9) else float("nan")
    if surface == "hdpe" and direction == "backward":
        return 0.0070
    return SURFACES[surface].paper_speed_m_s


def gait_performance(params: Sequence[RobotParams], gait: Table1Gait, *, n_strides: int = 8) -> pd.DataFrame:
    """Speed and anchor slip of the table-1 gait for many parameter sets (one batch).

    The first stride (from rest) is left out of the means.

    Parameters
    ----------
    params : sequence of RobotParams
        The models to run.
    gait : Table1Gait
        The gait (one direction).
    n_strides : int
        Strides per run (at least 2).

    Returns
    -------
    DataFrame
        One row per parameter set: ``stride_m``, ``speed_m_s`` (mean over strides),
        ``back_slip_m``, ``front_slip_m`` (mean per stride of the casing that should
        hold, as in :func:`wormtrack.strides.stride_table_from_schedule`),
        ``slip_fraction``, the larger of the two over the stride length, and
        ``measured_slip_fraction``, the slip as ``wormtrack report`` measures it from the
        casings' motion alone (:func:`wormtrack.strides.segment_strides`, every stride:
        the mean of both anchors' slip over the mean stride length; infinite when no
        stride is found).
    """
    from wormtrack.simulate import simulate_batch
    from wormtrack.strides import segment_strides, stride_table_from_schedule

    check_all([None if n_strides >= 2 else f"`n_strides` must be >= 2, got {n_strides}"], context="gait_performance")
    inputs = gait.inputs(n_strides * gait.period_s, params[0].ts)
    res = simulate_batch(params, inputs, record_every=10)
    rows = []
    for states in res.states:
        motion = pd.DataFrame({"t_s": res.time, "back_x_m": states[:, 0], "front_x_m": states[:, 1]})
        strides = stride_table_from_schedule(motion, inputs.schedule).iloc[1:]
        length = float(strides["length_m"].mean())
        back, front = float(strides["back_slip_m"].mean()), float(strides["front_slip_m"].mean())
        rows.append({"stride_m": length, "speed_m_s": float(strides["speed_m_s"].mean()), "back_slip_m": back,
                     "front_slip_m": front, "slip_fraction": max(back, front) / length if length > 0 else float("inf"),
                     "measured_slip_fraction": _measured_slip_fraction(motion, segment_strides)})
    return pd.DataFrame(rows, columns=list(GAIT_PERFORMANCE_COLUMNS))


def _measured_slip_fraction(motion: pd.DataFrame, segment_strides) -> float:
    # The report's figure (wormtrack.report.aggregate: slip_m_mean over length_m_mean), from the
    # motion as a video shows it: the schedule's windows and the motion's strokes differ.
    seen = motion.assign(frame=np.arange(len(motion)), back_ok=1, front_ok=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a run without strides says so through the infinite fraction
        strides = segment_strides(seen, fps=1.0 / float(np.median(np.diff(motion["t_s"]))))
    length = float(strides["length_m"].mean()) if len(strides) else 0.0
    slip = float(pd.concat([strides["back_slip_m"], strides["front_slip_m"]]).mean()) if len(strides) else 0.0
    return slip / length if length > 0 else float("inf")


def surface_speeds(surfaces: list[str] | None = None, *, n_strides: int = 8) -> pd.DataFrame:
    """Simulated speed and slip of each preset's sample gait against table 2 (forward; HDPE both ways).

    Parameters
    ----------
    surfaces : list of str, optional
        Presets to simulate (default all of :data:`~wormtrack.synth.scene.SURFACES`).
    n_strides : int
        Strides per run.

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.SURFACE_SPEED_COLUMNS`: ``surface, direction,
        mu_s_high, mu_s_low, mu_k_ratio, stride_period_s, stride_m, speed_m_s,
        slip_fraction, measured_slip_fraction, paper_speed_m_s, ratio``.
    """
    rows = []
    for name in surfaces or list(SURFACES):
        for direction in ["forward", "backward"] if name == "hdpe" else ["forward"]:
            gait = _gait(name, direction, None, None)
            perf = gait_performance([robot_params(name)], gait, n_strides=n_strides).iloc[0]
            paper = paper_speed_m_s(name, None, direction, 0.0)
            preset = SURFACES[name]
            rows.append({"surface": name, "direction": direction, "mu_s_high": preset.mu_s_high,
                         "mu_s_low": preset.mu_s_low, "mu_k_ratio": preset.mu_k_ratio, "stride_period_s": gait.period_s,
                         "stride_m": perf["stride_m"], "speed_m_s": perf["speed_m_s"],
                         "slip_fraction": perf["slip_fraction"], "measured_slip_fraction": perf["measured_slip_fraction"],
                         "paper_speed_m_s": paper,
                         "ratio": perf["speed_m_s"] / paper})
    return pd.DataFrame(rows, columns=list(SURFACE_SPEED_COLUMNS))


SAMPLE_MAX_SLIP_FRACTION = 0.18
"""Largest anchor slip the samples allow, as a fraction of the stride.

The rule for the samples is slip under 20 % of the stride (figure 11: anchors that
hold), counted both ways :func:`gait_performance` gives it (the schedule's holding
casing, and the report's measure from the motion); 18 % leaves a margin for the
tracking of the rendered videos.
"""

SAMPLE_MAX_MU = 1.0
"""Largest friction coefficient the samples give a surface whose friction the paper did not measure.

Only HDPE's was measured (silicone 1.0, ABS casing 0.13). Elsewhere the anchor's grip,
the deflated casing's friction and the kinetic ratio are free, and the model's slowest
crawl with holding anchors falls as the grip rises (``benchmarks/sweep_samples.py``:
wood's 3.8 mm/s needs about 2.0). The footage speaks against a grip above HDPE's 1.0 on
the slow surfaces: a deflated casing gripping foam harder than the silicone grips
HDPE cannot be dragged across the foam -> HDPE joint (the simulated robot stops
there, while the paper's crossed), and the paper blames wood's slowness on a grip
reduced by timber dust.
"""


@dataclass(frozen=True)
class FrictionChoice:
    """A surface's friction chosen for a target speed, and what the sample gait makes of it.

    Attributes
    ----------
    mu_s_high, mu_s_low : float
        Static coefficients of the inflated anchor (silicone) and the deflated casing.
    mu_k_ratio : float
        Kinetic over static coefficient.
    speed_m_s : float
        Simulated crawling speed, m/s.
    slip_fraction : float
        Slip over the stride length: the larger of the schedule's holding casing and
        the report's measure (:func:`gait_performance`).
    target_speed_m_s : float
        The speed asked for, m/s.
    """

    mu_s_high: float
    mu_s_low: float
    mu_k_ratio: float
    speed_m_s: float
    slip_fraction: float
    target_speed_m_s: float

    @property
    def speed_error(self) -> float:
        """Relative error of the speed against the target."""
        return self.speed_m_s / self.target_speed_m_s - 1


def friction_sweep(stride_period_s: float = 3.0, *, direction: Literal["forward", "backward"] = "forward",
                   grips: Sequence[float] | None = None, low_fractions: Sequence[float] | None = None,
                   mu_k_ratios: Sequence[float] = (0.75, 0.85, 0.95, 1.0), n_strides: int = 6) -> pd.DataFrame:
    """Speed and anchor slip of the sample gait over a grid of a surface's friction (one batch).

    Every combination of the anchor's grip (``mu_s_high``, both anchors), the deflated
    casing's coefficient as a fraction of it and the kinetic ratio is simulated with
    the sample robot (:data:`SAMPLE_ROBOT`, :func:`sample_gait`).

    Parameters
    ----------
    stride_period_s : float
        Stride period of the gait, s.
    direction : {"forward", "backward"}
        Gait direction.
    grips : sequence of float, optional
        Values of ``mu_s_high`` (default 0.5 to :data:`SAMPLE_MAX_MU` in steps of 0.05).
    low_fractions : sequence of float, optional
        Values of ``mu_s_low / mu_s_high``, each below 1 (default 0.05 to 0.995).
    mu_k_ratios : sequence of float
        Values of the kinetic over static ratio (eq. 14 measured 0.75 on HDPE).
    n_strides : int
        Strides per simulated run.

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.FRICTION_SWEEP_COLUMNS`: ``mu_s_high``, ``mu_s_low``,
        ``mu_k_ratio``, ``stride_period_s`` and the columns of :func:`gait_performance`.
    """
    grips = np.round(np.arange(0.5, SAMPLE_MAX_MU + 1e-9, 0.05), 4) if grips is None else np.asarray(grips, float)
    # Finer near 1, where the slowest holding crawls are (the anchor only just out-grips the free casing).
    fractions = (np.round(np.r_[np.arange(0.05, 0.97, 0.02), np.arange(0.97, 0.996, 0.0025)], 4) if low_fractions is None
                 else np.asarray(low_fractions, float))
    check_all([None if len(grips) and (grips > 0).all() else "`grips` must be positive coefficients",
               None if len(fractions) and ((fractions > 0) & (fractions < 1)).all() else "`low_fractions` must lie in (0, 1)",
               None if len(mu_k_ratios) and all(0 < r <= 1 for r in mu_k_ratios) else "`mu_k_ratios` must lie in (0, 1]"],
              context="friction_sweep")
    grid = pd.DataFrame([(float(h), round(float(h * f), 4), float(r)) for h in grips for f in fractions for r in mu_k_ratios],
                        columns=["mu_s_high", "mu_s_low", "mu_k_ratio"])
    params = [robot_params("hdpe", mu_s_high=row.mu_s_high, mu_s_low=row.mu_s_low, mu_k_ratio=row.mu_k_ratio,
                           front_mu_s_high=None, front_mu_s_low=None) for row in grid.itertuples()]
    perf = gait_performance(params, sample_gait(direction, stride_period_s), n_strides=n_strides)
    return grid.assign(stride_period_s=float(stride_period_s)).join(perf)[list(FRICTION_SWEEP_COLUMNS)]


def choose_friction(sweep: pd.DataFrame, target_speed_m_s: float, *, max_slip_fraction: float = SAMPLE_MAX_SLIP_FRACTION,
                    max_mu: float = SAMPLE_MAX_MU, tolerance: float = 0.01) -> FrictionChoice:
    """The friction of a :func:`friction_sweep` that brings the gait closest to a speed with holding anchors.

    Candidates are the runs whose slip stays within ``max_slip_fraction`` of the stride,
    both as the schedule counts it and as the report measures it (``slip_fraction``,
    ``measured_slip_fraction``), and whose coefficients stay within ``max_mu``. Among those within ``tolerance`` of
    the best speed error, the one nearest HDPE's measured friction is taken: the grip
    nearest the silicone's 1.0, then the kinetic ratio nearest eq. 14's 0.75, then
    the largest contrast between inflated and deflated. The choice may miss the target (see
    :attr:`FrictionChoice.speed_error`): with holding anchors the model's stride is the
    actuator's swing less what the free casing's friction holds back, and that friction
    cannot exceed what the anchor grips.

    Parameters
    ----------
    sweep : DataFrame
        A :func:`friction_sweep` table (one stride period).
    target_speed_m_s : float
        The crawling speed to reach, m/s.
    max_slip_fraction : float
        Largest slip of the holding casing, as a fraction of the stride.
    max_mu : float
        Largest coefficient allowed.
    tolerance : float
        Relative speed error counted as a tie with the best.

    Raises
    ------
    InputError
        When no run of the sweep lets the anchors hold within the limits.
    """
    slip = sweep[["slip_fraction", "measured_slip_fraction"]].max(axis=1)
    held = sweep[(slip <= max_slip_fraction) & (sweep["mu_s_high"] <= max_mu + 1e-9)]
    if held.empty:
        raise InputError(f"no friction of the sweep lets the anchors hold within {max_slip_fraction:.0%} of the stride "
                         f"with coefficients up to `max_mu` {max_mu}")
    error = (held["speed_m_s"] / target_speed_m_s - 1).abs()
    ties = held[error <= error.min() + tolerance]
    measured = SURFACES["hdpe"]
    best = ties.assign(_grip_gap=(ties["mu_s_high"] - measured.mu_s_high).abs().round(6),
                       _ratio_gap=(ties["mu_k_ratio"] - measured.mu_k_ratio).abs()).sort_values(
        ["_grip_gap", "_ratio_gap", "mu_s_low"]).iloc[0]
    return FrictionChoice(float(best["mu_s_high"]), float(best["mu_s_low"]), float(best["mu_k_ratio"]),
                          float(best["speed_m_s"]), float(max(best["slip_fraction"], best["measured_slip_fraction"])),
                          float(target_speed_m_s))


def tune_surface_friction(target_speed_m_s: float, *, stride_period_s: float = 3.0,
                          direction: Literal["forward", "backward"] = "forward",
                          max_slip_fraction: float = SAMPLE_MAX_SLIP_FRACTION, max_mu: float = SAMPLE_MAX_MU,
                          n_strides: int = 6, grip_step: float = 0.05) -> FrictionChoice:
    """The surface friction that brings the sample gait closest to ``target_speed_m_s`` with holding anchors.

    :func:`friction_sweep` over grips up to ``max_mu`` (every deflated fraction and
    kinetic ratio), then :func:`choose_friction`. This is how the presets of
    :data:`~wormtrack.synth.scene.SURFACES` other than HDPE were chosen.

    Parameters
    ----------
    target_speed_m_s : float
        The crawling speed to reach, m/s.
    stride_period_s : float
        Stride period of the gait, s.
    direction : {"forward", "backward"}
        Gait direction.
    max_slip_fraction : float
        Largest slip of the holding casing, as a fraction of the stride.
    max_mu : float
        Largest coefficient allowed.
    n_strides : int
        Strides per simulated run.
    grip_step : float
        Grid step of ``mu_s_high``.

    Raises
    ------
    InputError
        When no friction of the grid lets the anchors hold.
    """
    check_all([None if 0 < grip_step <= max_mu else f"`grip_step` must lie in (0, `max_mu`], got {grip_step}"],
              context="tune_surface_friction")
    grips = np.round(np.arange(grip_step, max_mu + 1e-9, grip_step), 4)
    sweep = friction_sweep(stride_period_s, direction=direction, grips=grips, n_strides=n_strides)
    return choose_friction(sweep, target_speed_m_s, max_slip_fraction=max_slip_fraction, max_mu=max_mu)
