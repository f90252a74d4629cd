"""Strides: the stride table of a crawling experiment.

A stride is one cycle of the gait (paper section 2): its length is the advance of
the centre of mass, its period the time it takes, the protrusion time the span in
which the central actuator extends and the leading casing moves, the stance time
the rest. Slip is the unwanted motion of the casing that should be anchored.

References
----------
Ge et al. (2019), section 2 (stride length, protrusion and stance times, period),
section 6 and table 2.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from wormtrack.errors import check_all

__all__ = ["STRIDE_COLUMNS", "stride_table_from_schedule", "empty_stride_table"]

STRIDE_COLUMNS = (
    "stride", "direction", "t_start_s", "t_end_s", "period_s", "length_m", "speed_m_s",
    "protrusion_s", "stance_s", "back_slip_m", "front_slip_m",
)


def empty_stride_table() -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype="int64" if c in ("stride", "direction") else "float64") for c in STRIDE_COLUMNS})


def _interp(trajectory: pd.DataFrame, column: str, t: np.ndarray) -> np.ndarray:
    valid = trajectory[column].notna().to_numpy()
    return np.interp(t, trajectory["t_s"].to_numpy()[valid], trajectory[column].to_numpy()[valid])


def stride_table_from_schedule(
    trajectory: pd.DataFrame, schedule: pd.DataFrame, *, m_back: float = 0.2, m_front: float = 0.2
) -> pd.DataFrame:
    """Stride table of a trajectory whose commanded strides are known.

    Used for the ground truth of simulated and rendered experiments, where the
    gait schedule says when each stride and its protrusion begin and end.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` (forward positive).
    schedule : DataFrame
        ``stride, direction, t_start_s, t_end_s, protrusion_start_s,
        protrusion_end_s`` as made by :meth:`wormtrack.gait.Table1Gait.references`.
        Strides that end after the trajectory are dropped.
    m_back, m_front : float
        Masses of the two ends, kg, for the centre of mass (eq. 4).

    Returns
    -------
    DataFrame with the columns :data:`STRIDE_COLUMNS`. Slip is the net distance
    moved by the casing that should hold still: the rear one (in the direction
    of travel) during protrusion, the leading one from the end of protrusion to
    the end of the stride.
    """
    needed = {"t_s", "back_x_m", "front_x_m"} - set(trajectory.columns)
    needed_s = {"stride", "direction", "t_start_s", "t_end_s", "protrusion_start_s", "protrusion_end_s"} - set(schedule.columns)
    check_all(
        [f"trajectory lacks column {c!r}" for c in sorted(needed)] + [f"schedule lacks column {c!r}" for c in sorted(needed_s)],
        context="stride_table_from_schedule",
    )
    t_last = float(trajectory["t_s"].iloc[-1])
    done = schedule[schedule["t_end_s"] <= t_last + 1e-9].reset_index(drop=True)
    if done.empty:
        return empty_stride_table()
    back = lambda t: _interp(trajectory, "back_x_m", np.asarray(t, dtype=float))  # noqa: E731
    front = lambda t: _interp(trajectory, "front_x_m", np.asarray(t, dtype=float))  # noqa: E731
    t0, t1 = done["t_start_s"].to_numpy(), done["t_end_s"].to_numpy()
    p0, p1 = done["protrusion_start_s"].to_numpy(), done["protrusion_end_s"].to_numpy()
    cm = lambda t: (m_back * back(t) + m_front * front(t)) / (m_back + m_front)  # noqa: E731
    forward = done["direction"].to_numpy() > 0
    # Forward: the back holds during protrusion, the front afterwards; backward mirrors it.
    back_slip = np.where(forward, back(p1) - back(p0), back(t1) - back(p1))
    front_slip = np.where(forward, front(t1) - front(p1), front(p1) - front(p0))
    length = done["direction"].to_numpy() * (cm(t1) - cm(t0))
    period = t1 - t0
    table = pd.DataFrame(
        {
            "stride": done["stride"].astype("int64"),
            "direction": done["direction"].astype("int64"),
            "t_start_s": t0,
            "t_end_s": t1,
            "period_s": period,
            "length_m": length,
            "speed_m_s": length / period,
            "protrusion_s": p1 - p0,
            "stance_s": period - (p1 - p0),
            "back_slip_m": np.abs(back_slip),
            "front_slip_m": np.abs(front_slip),
        }
    )
    return table[list(STRIDE_COLUMNS)]
