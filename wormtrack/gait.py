"""Actuation schedules: what the controller asks of the three actuators, sampled at Ts.

Three kinds of input drive the simulator, all ending as one :class:`ActuationInputs`:

* :func:`feedforward_inputs` — section 5 of the paper: a biased sinusoidal
  actuation force and square-wave friction indicators with a phase difference.
* :class:`Table1Gait` — section 6: the four-phase gait of table 1, pressures
  following their references through a first-order lag, anchors gripping above a
  fraction of their threshold pressure, ``fa = p_central * sa``.
* :func:`sampled_inputs` and :func:`pressure_inputs` — arbitrary recorded arrays.

References
----------
Ge et al. (2019), eq. (1) (fa = pa sa), eq. (13) (friction switching), figure 6(b),
table 1 and figure 8 (the gait), figure 9 (pressures).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.model import ACTUATOR_AREA_M2
from wormtrack.schema import PRESSURE_COLUMNS, TIME, require_columns

__all__ = [
    "ActuationInputs",
    "feedforward_inputs",
    "Table1Gait",
    "TABLE1_REFERENCES_KPA",
    "THRESHOLD_KPA",
    "sampled_inputs",
    "pressure_time_problem",
    "pressure_inputs",
    "time_grid",
]

# Table 1: reference pressures (kPa) of the front, central and back actuators in phases 1-4.
TABLE1_REFERENCES_KPA: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "forward": {
        "front": (0.0, 0.0, 8.6, 8.6),
        "central": (0.0, 19.3, 19.3, 0.0),
        "back": (7.6, 7.6, 7.6, 0.0),
    },
    "backward": {
        "front": (8.6, 8.6, 8.6, 0.0),
        "central": (0.0, 19.3, 19.3, 0.0),
        "back": (0.0, 0.0, 7.6, 7.6),
    },
}
"""Reference pressures of table 1, kPa, per direction and actuator, phases 1 to 4."""

THRESHOLD_KPA = {"front": 8.6, "back": 7.6}
"""Smallest pressures that give firm ground contact (section 6)."""


def time_grid(duration_s: float, ts: float) -> np.ndarray:
    """Sample times 0, ts, 2 ts, ... up to and including ``duration_s``.

    Parameters
    ----------
    duration_s : float
        Length of the grid, s.
    ts : float
        Step, s.
    """
    check_all(
        [
            None if math.isfinite(duration_s) and duration_s > 0 else f"`duration_s` must be positive and finite, got {duration_s}",
            None if math.isfinite(ts) and ts > 0 else f"`ts` must be positive and finite, got {ts}",
        ]
    )
    n = int(math.floor(duration_s / ts + 1e-9)) + 1
    if n > MAX_SAMPLES:
        # Inputs, states and outputs hold ~20 floats per step: beyond this a run needs
        # gigabytes, and no experiment of the robot lasts that long.
        raise InputError(
            f"duration_s {duration_s:g} s at ts {ts:g} s is {n:.3g} steps, more than {MAX_SAMPLES:.0e}; "
            "simulate a shorter span or a coarser step"
        )
    return np.arange(n) * ts


MAX_SAMPLES = 20_000_000
"""Most simulation steps one run may take (about 5.5 h at the default 1 ms step)."""


@dataclass(frozen=True)
class ActuationInputs:
    """Inputs of the model sampled on the simulator's grid.

    Attributes
    ----------
    t_s : ndarray, shape (n,)
        Sample times, s, spaced by the simulator step.
    fa_n : ndarray, shape (n,)
        Actuation force magnitude, N.
    inflated : ndarray, shape (n, 2)
        Friction indicators (the paper's ⊓) of the back and front anchors, in
        [0, 1]: 1 is the high-friction (inflated) state; fractional values blend
        the coefficients linearly, as eq. (13) does for 0 and 1.
    pressures_kpa : DataFrame or None
        ``t_s, front_kpa, central_kpa, back_kpa`` and the references
        ``*_ref_kpa`` when the inputs came from pressures.
    schedule : DataFrame or None
        Commanded strides ``stride, direction, t_start_s, t_end_s,
        protrusion_start_s, protrusion_end_s`` for gait inputs.
    description : dict
        Settings that produced the inputs, for provenance.
    """

    t_s: np.ndarray
    fa_n: np.ndarray
    inflated: np.ndarray
    pressures_kpa: pd.DataFrame | None = None
    schedule: pd.DataFrame | None = None
    description: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        inflated = np.asarray(self.inflated, dtype=float)
        check_all(
            [
                None if n >= 2 else "inputs need at least two samples",
                None if np.shape(self.fa_n) == (n,) else f"fa_n must have shape ({n},), got {np.shape(self.fa_n)}",
                None if inflated.shape == (n, 2) else f"inflated must have shape ({n}, 2), got {inflated.shape}",
                None if np.isfinite(self.fa_n).all() else "fa_n has non-finite values",
                None if ((inflated >= 0) & (inflated <= 1)).all() else "`inflated` must lie in [0, 1]",
                None if n < 2 or np.all(np.diff(self.t_s) > 0) else "t_s must increase",
            ],
            context="ActuationInputs",
        )

    @property
    def ts(self) -> float:
        return float(self.t_s[1] - self.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def _square_wave(phase_cycles: np.ndarray, duty: float) -> np.ndarray:
    # floor is several times faster than np.mod on large float arrays
    return ((phase_cycles - np.floor(phase_cycles)) < duty).astype(float)


def feedforward_inputs(
    duration_s: float = 60.0,
    ts: float = 0.001,
    *,
    fa_min_n: float = 0.66,
    fa_max_n: float = 19.9,
    fa_freq_hz: float = 1.0,
    friction_freq_hz: float = 1.0,
    phi_rad: float = 1.64 * math.pi,
    lagging_anchor: Literal["front", "back"] = "back",
    duty: float = 0.5,
    fa_phase_rad: float = 0.4 * math.pi,
) -> ActuationInputs:
    """The open-loop inputs of the paper's section 5 (figure 6(b)).

    ``fa(t) = mid + amp * sin(2π fa_freq t + fa_phase_rad)`` between ``fa_min_n`` and
    ``fa_max_n``. The leading anchor's indicator is 1 during the first ``duty`` of
    each friction period, starting at t = 0; the lagging anchor's is the same wave
    delayed by ``phi_rad / (2π friction_freq)`` seconds.

    The paper leaves open which anchor lags, the duty cycle and the phase of fa
    against the square waves, and these decide the result: over fa_phase_rad in
    [0, 2π) the 60 s travel runs from -4.9 m to +4.9 m with either anchor lagging
    (``benchmarks/sweep_conventions.py`` maps it). The defaults are the reading
    that reproduces figure 7(a): the back anchor (block 1) lags, duty 0.5, and fa
    leads the front anchor's square wave by 0.4π rad, which gives 2.42 m in 60 s
    (paper: about 2.4 m) with every integrator and stick option; 0.37π..0.43π
    stay within 10 %. Phase 0 (fa rising through its bias as the front anchor
    inflates) doubles the travel to 4.9 m.

    Parameters
    ----------
    duration_s : float
        Length of the inputs, s.
    ts : float
        Simulation step, s.
    fa_min_n, fa_max_n : float
        Range of the actuator force, N.
    fa_freq_hz, friction_freq_hz : float
        Frequencies of the force's sine and of the anchors' square waves, Hz.
    phi_rad : float
        Phase difference between the anchors' square waves, rad.
    lagging_anchor : {"front", "back"}
        The anchor whose square wave is delayed by ``phi_rad``.
    duty : float
        Fraction of each friction period an anchor is inflated, in (0, 1).
    fa_phase_rad : float
        Phase of the force's sine against the leading anchor's square wave, rad.
    """
    check_all(
        [
            None if 0 <= fa_min_n <= fa_max_n else f"need 0 <= `fa_min_n` <= `fa_max_n`, got {fa_min_n}, {fa_max_n}",
            None if fa_freq_hz > 0 else f"`fa_freq_hz` must be positive, got {fa_freq_hz}",
            None if friction_freq_hz > 0 else f"`friction_freq_hz` must be positive, got {friction_freq_hz}",
            None if 0 < duty < 1 else f"`duty` must lie in (0, 1), got {duty}",
            None if lagging_anchor in ("front", "back") else f"`lagging_anchor` must be 'front' or 'back', got {lagging_anchor!r}",
        ],
        context="feedforward_inputs",
    )
    t = time_grid(duration_s, ts)
    mid, amp = (fa_max_n + fa_min_n) / 2, (fa_max_n - fa_min_n) / 2
    fa = mid + amp * np.sin(2 * math.pi * fa_freq_hz * t + fa_phase_rad)
    lead = _square_wave(friction_freq_hz * t, duty)
    lag = _square_wave(friction_freq_hz * t - phi_rad / (2 * math.pi), duty)
    inflated = np.column_stack([lag, lead] if lagging_anchor == "back" else [lead, lag])
    description = {
        "kind": "feedforward",
        "fa_min_n": fa_min_n,
        "fa_max_n": fa_max_n,
        "fa_freq_hz": fa_freq_hz,
        "friction_freq_hz": friction_freq_hz,
        "phi_rad": phi_rad,
        "lagging_anchor": lagging_anchor,
        "duty": duty,
        "fa_phase_rad": fa_phase_rad,
    }
    return ActuationInputs(t, fa, inflated, description=description)


def _first_order_lag(reference: np.ndarray, ts: float, tau_s: float) -> np.ndarray:
    """Exact discrete response of ``tau dp/dt = r - p`` to a piecewise-constant reference."""
    if tau_s <= 0:
        return reference.copy()
    from scipy.signal import lfilter

    alpha = 1.0 - math.exp(-ts / tau_s)
    # p[n+1] = p[n] + alpha (r[n] - p[n]), starting from p[0] = 0 (all deflated).
    out = np.empty_like(reference)
    out[0] = 0.0
    out[1:] = lfilter([alpha], [1.0, -(1.0 - alpha)], reference[:-1])
    return out


def _anchor_state(pressure_kpa: np.ndarray, threshold_kpa: float, switch_fraction: float) -> np.ndarray:
    return (pressure_kpa >= switch_fraction * threshold_kpa).astype(float)


@dataclass(frozen=True)
class Table1Gait:
    """The four-phase gait of table 1 and figure 8.

    Phase 2 (central actuator expanding) lasts ``protrusion_s``; phases 3, 4 and 1
    share ``stance_s`` in the proportions ``stance_split``. A stride runs phases
    1, 2, 3, 4. Each actuator's pressure follows its reference through a first-order
    lag (``lag_s``, or the actuator's own ``central_lag_s`` / ``front_lag_s``: the PID
    loops of the appendix); an anchor grips
    (high friction) while its pressure is at least ``switch_fraction`` of its
    threshold (8.6 kPa front, 7.6 kPa back).

    Parameters
    ----------
    direction : {"forward", "backward"}
        Direction of the first stride.
    protrusion_s, stance_s : float
        Protrusion and stance times, s (1.2 and 1.8 in the paper).
    stance_split : tuple of 3 floats
        Shares of phases 3, 4 and 1 in the stance time (normalised). The paper gives
        only the stance; with a slow central actuator, phase 4 (the contraction) needs
        time to empty it before phase 1 releases the front anchor.
    lag_s : float
        Time constant of the pressure response, s (0 = pressures equal references), of
        every actuator without its own (``central_lag_s``, ``front_lag_s``).
    central_lag_s : float or None
        Time constant of the central actuator's pressure response, s (None: ``lag_s``).
        The paper gives neither (figure 9 shows the anchors' pressures settle within a
        few tenths of a second). It decides whether the anchors hold: a central force
        that rises faster than the free block can follow reaches the anchored block
        through the spring and damper, and 19.3 kPa on the 35 mm actuator (18.6 N) is
        ten times what an anchor grips (mu_s m g = 2 N on HDPE). The central actuator
        (83 mm long against the anchors' 26 mm) has several times their volume and
        fills more slowly; with a lag of about 0.5 s the extension follows the force
        quasi-statically and the anchored casing stays put, as in figure 11.
    front_lag_s : float or None
        Time constant of the front anchor's pressure response, s (None: ``lag_s``). The
        lumped model is mirror-symmetric: with equal anchors a backward stride is as fast
        as a forward one, while table 2 has 7.0 against 8.9 mm/s on HDPE. A front anchor
        that empties more slowly (a longer tube) still grips while the backward
        contraction starts, so the back anchor slips and backward strides shorten.
    switch_fraction : float
        Fraction of the threshold pressure above which an anchor grips.
    central_kpa, front_kpa, back_kpa : float
        Reference pressures when inflated (table 1: 19.3, 8.6, 7.6).
    front_threshold_kpa, back_threshold_kpa : float
        Threshold pressures of the anchors, kPa (8.6 and 7.6).
    reverse_every_s, reverse_every_strides : float, int or None
        Reverse the direction for strides that start after each multiple of this
        time, or after every this many strides (the paper's bidirectional run
        reversed every 32.5 s).
    """

    direction: Literal["forward", "backward"] = "forward"
    protrusion_s: float = 1.2
    stance_s: float = 1.8
    stance_split: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    lag_s: float = 0.1
    central_lag_s: float | None = None
    front_lag_s: float | None = None
    switch_fraction: float = 0.5
    central_kpa: float = 19.3
    front_kpa: float = 8.6
    back_kpa: float = 7.6
    front_threshold_kpa: float = THRESHOLD_KPA["front"]
    back_threshold_kpa: float = THRESHOLD_KPA["back"]
    reverse_every_s: float | None = None
    reverse_every_strides: int | None = None

    def __post_init__(self) -> None:
        check_all(
            [
                None if self.direction in ("forward", "backward") else f"`direction` must be 'forward' or 'backward', got {self.direction!r}",
                None if self.protrusion_s > 0 else f"`protrusion_s` must be positive, got {self.protrusion_s}",
                None if self.stance_s > 0 else f"`stance_s` must be positive, got {self.stance_s}",
                None if len(self.stance_split) == 3 and min(self.stance_split) > 0 else "stance_split needs three positive shares",
                None if self.lag_s >= 0 else f"`lag_s` must be >= 0, got {self.lag_s}",
                None if self.central_lag_s is None or self.central_lag_s >= 0 else f"`central_lag_s` must be >= 0, got {self.central_lag_s}",
                None if self.front_lag_s is None or self.front_lag_s >= 0 else f"`front_lag_s` must be >= 0, got {self.front_lag_s}",
                None if 0 < self.switch_fraction <= 1 else f"`switch_fraction` must lie in (0, 1], got {self.switch_fraction}",
                None if min(self.central_kpa, self.front_kpa, self.back_kpa) >= 0 else "`central_kpa`, `front_kpa` and `back_kpa` must be >= 0",
                None if self.reverse_every_s is None or self.reverse_every_s > 0 else "`reverse_every_s` must be positive",
                None if self.reverse_every_strides is None or self.reverse_every_strides >= 1 else "`reverse_every_strides` must be >= 1",
            ],
            context="Table1Gait",
        )

    @property
    def period_s(self) -> float:
        return self.protrusion_s + self.stance_s

    def actuator_lag_s(self, actuator: Literal["front", "central", "back"]) -> float:
        """Time constant of one actuator's pressure response, s."""
        own = {"front": self.front_lag_s, "central": self.central_lag_s}.get(actuator)
        return self.lag_s if own is None else own

    def phase_durations_s(self) -> tuple[float, float, float, float]:
        share = np.asarray(self.stance_split, dtype=float) / sum(self.stance_split)
        p3, p4, p1 = share * self.stance_s
        return (p1, self.protrusion_s, p3, p4)

    def stride_directions(self, n_strides: int) -> np.ndarray:
        """+1 (forward) or -1 (backward) for each stride."""
        first = 1 if self.direction == "forward" else -1
        index = np.arange(n_strides)
        if self.reverse_every_strides is not None:
            flips = index // self.reverse_every_strides
        elif self.reverse_every_s is not None:
            flips = np.floor(index * self.period_s / self.reverse_every_s + 1e-9).astype(int)
        else:
            flips = np.zeros(n_strides, dtype=int)
        return first * np.where(flips % 2 == 0, 1, -1)

    def references(self, t_s: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Reference pressures at ``t_s`` and the table of commanded strides."""
        durations = np.array(self.phase_durations_s())
        phase_starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        n_strides = max(1, int(math.ceil(t_s[-1] / self.period_s - 1e-9)))
        directions = self.stride_directions(n_strides)
        stride = np.minimum((t_s // self.period_s).astype(int), n_strides - 1)
        within = t_s - stride * self.period_s
        phase = np.clip(np.searchsorted(phase_starts, within, side="right") - 1, 0, 3)
        scale = {"front": self.front_kpa / 8.6, "central": self.central_kpa / 19.3, "back": self.back_kpa / 7.6}
        refs = {"t_s": t_s}
        for actuator in ("front", "central", "back"):
            fwd = np.array(TABLE1_REFERENCES_KPA["forward"][actuator]) * scale[actuator]
            bwd = np.array(TABLE1_REFERENCES_KPA["backward"][actuator]) * scale[actuator]
            refs[f"{actuator}_ref_kpa"] = np.where(directions[stride] > 0, fwd[phase], bwd[phase])
        starts = np.arange(n_strides) * self.period_s
        schedule = pd.DataFrame(
            {
                "stride": np.arange(n_strides),
                "direction": directions,
                "t_start_s": starts,
                "t_end_s": starts + self.period_s,
                "protrusion_start_s": starts + phase_starts[1],
                "protrusion_end_s": starts + phase_starts[2],
            }
        )
        return pd.DataFrame(refs), schedule

    def inputs(self, duration_s: float, ts: float = 0.001, *, sa: float = ACTUATOR_AREA_M2) -> ActuationInputs:
        """Sample the gait on the simulator grid: pressures, fa = p_central * sa and anchor states."""
        t = time_grid(duration_s, ts)
        refs, schedule = self.references(t)
        pressures = {"t_s": t}
        for actuator in ("front", "central", "back"):
            reference = refs[f"{actuator}_ref_kpa"].to_numpy()
            pressures[f"{actuator}_kpa"] = _first_order_lag(reference, ts, self.actuator_lag_s(actuator))
        for actuator in ("front", "central", "back"):
            pressures[f"{actuator}_ref_kpa"] = refs[f"{actuator}_ref_kpa"].to_numpy()
        table = pd.DataFrame(pressures)
        description = {"kind": "table1_gait", **dataclasses.asdict(self)}
        return pressure_inputs(
            table,
            ts=ts,
            front_threshold_kpa=self.front_threshold_kpa,
            back_threshold_kpa=self.back_threshold_kpa,
            switch_fraction=self.switch_fraction,
            sa=sa,
            schedule=schedule,
            description=description,
        )


def _resample(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray, *, hold: bool) -> np.ndarray:
    if hold:
        index = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 1)
        return values[index]
    return np.interp(t_dst, t_src, values)


def sampled_inputs(
    t_s: np.ndarray,
    fa_n: np.ndarray,
    inflated_back: np.ndarray,
    inflated_front: np.ndarray,
    *,
    ts: float = 0.001,
) -> ActuationInputs:
    """Inputs from arbitrary recorded arrays, resampled onto a grid of step ``ts``.

    ``fa_n`` is interpolated linearly; the indicators are held (zero-order hold),
    since a valve state has no in-between.

    Parameters
    ----------
    t_s : array (n,)
        Times of the recorded samples, s, increasing.
    fa_n : array (n,)
        Actuator force, N.
    inflated_back, inflated_front : array (n,)
        Anchor indicators (1 inflated, 0 deflated).
    ts : float
        Step of the grid, s.
    """
    t_s = np.asarray(t_s, dtype=float)
    arrays = [np.asarray(a, dtype=float) for a in (fa_n, inflated_back, inflated_front)]
    check_all(
        [None if a.shape == t_s.shape else f"array of shape {a.shape} does not match t_s {t_s.shape}" for a in arrays]
        + [None if t_s.size >= 2 and np.all(np.diff(t_s) > 0) else "t_s must have >= 2 increasing samples"],
        context="sampled_inputs",
    )
    grid = t_s[0] + time_grid(t_s[-1] - t_s[0], ts)
    fa = _resample(t_s, arrays[0], grid, hold=False)
    inflated = np.column_stack([_resample(t_s, a, grid, hold=True) for a in arrays[1:]])
    return ActuationInputs(grid - grid[0], fa, np.clip(inflated, 0, 1), description={"kind": "sampled"})


def pressure_time_problem(t_s: np.ndarray) -> str | None:
    """What is wrong with a pressure log's sample times (one line), or None: every reader of a log asks this.

    Parameters
    ----------
    t_s : ndarray
        The log's sample times, s: one-dimensional, finite, at least two, increasing.
    """
    ok = t_s.ndim == 1 and t_s.size >= 2 and np.isfinite(t_s).all() and np.all(np.diff(t_s) > 0)
    return None if ok else "pressure times must have >= 2 increasing samples"


def pressure_inputs(
    pressures_kpa: pd.DataFrame,
    *,
    ts: float = 0.001,
    front_threshold_kpa: float = THRESHOLD_KPA["front"],
    back_threshold_kpa: float = THRESHOLD_KPA["back"],
    switch_fraction: float = 0.5,
    sa: float = ACTUATOR_AREA_M2,
    schedule: pd.DataFrame | None = None,
    description: dict | None = None,
) -> ActuationInputs:
    """Inputs from the three actuator pressures (columns ``t_s, front_kpa, central_kpa, back_kpa``).

    An anchor grips while its pressure is at least ``switch_fraction`` of its
    threshold; ``fa = p_central * sa`` (eq. 1). Pressures are interpolated onto the
    grid of step ``ts`` starting at the first sample.

    Parameters
    ----------
    pressures_kpa : DataFrame
        ``t_s`` and :data:`wormtrack.schema.PRESSURE_COLUMNS` (gauge, kPa).
    ts : float
        Step of the grid, s.
    front_threshold_kpa, back_threshold_kpa : float
        Threshold pressures of the anchors, kPa.
    switch_fraction : float
        Fraction of its threshold above which an anchor grips.
    sa : float
        Actuator cross-section, m².
    schedule : DataFrame, optional
        The commanded strides, kept with the inputs (:attr:`ActuationInputs.schedule`).
    description : dict, optional
        Where the inputs came from, kept in :attr:`ActuationInputs.description`.
    """
    require_columns(pressures_kpa, (TIME, *PRESSURE_COLUMNS), context="pressure_inputs: the pressure table")
    t_src = pressures_kpa["t_s"].to_numpy(dtype=float)
    check_all(
        [
            pressure_time_problem(t_src),
            None if 0 < switch_fraction <= 1 else f"`switch_fraction` must lie in (0, 1], got {switch_fraction}",
        ]
        + [None if np.isfinite(pressures_kpa[c].to_numpy(dtype=float)).all() else f"column {c!r} has missing values" for c in PRESSURE_COLUMNS],
        context="pressure_inputs",
    )
    grid = t_src[0] + time_grid(t_src[-1] - t_src[0], ts)
    on_grid = pd.DataFrame({"t_s": grid - t_src[0]})
    for column in pressures_kpa.columns:
        if column != "t_s":
            on_grid[column] = _resample(t_src, pressures_kpa[column].to_numpy(dtype=float), grid, hold=False)
    fa = on_grid["central_kpa"].to_numpy() * 1e3 * sa
    inflated = np.column_stack(
        [
            _anchor_state(on_grid["back_kpa"].to_numpy(), back_threshold_kpa, switch_fraction),
            _anchor_state(on_grid["front_kpa"].to_numpy(), front_threshold_kpa, switch_fraction),
        ]
    )
    desc = {"kind": "pressures", "switch_fraction": switch_fraction, "front_threshold_kpa": front_threshold_kpa,
            "back_threshold_kpa": back_threshold_kpa, **(description or {})}
    return ActuationInputs(on_grid["t_s"].to_numpy(), np.maximum(fa, 0.0), inflated, on_grid, schedule, desc)
