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

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.schema import (
    EVENT_COLUMNS,
    FRAME,
    POSITION_COLUMNS,
    SCHEDULE_COLUMNS,
    STRIDE_COLUMNS,
    TIME,
    ok_column,
    position_column,
    require_columns,
)

__all__ = [
    "STRIDE_COLUMNS",
    "EVENT_COLUMNS",
    "stride_table_from_schedule",
    "empty_stride_table",
    "estimate_noise_m",
    "detect_motion_events",
    "segment_strides",
    "summarize_strides",
]

_BACK, _FRONT = position_column("back"), position_column("front")
_POSITIONS = (_BACK, _FRONT)


def empty_stride_table() -> pd.DataFrame:
    """A stride table without strides: the columns :data:`STRIDE_COLUMNS`, typed."""
    return pd.DataFrame({c: pd.Series(dtype="int64" if c in ("stride", "direction") else "float64") for c in STRIDE_COLUMNS})


def _interp(trajectory: pd.DataFrame, column: str, t: np.ndarray) -> np.ndarray:
    valid = trajectory[column].notna().to_numpy()
    return np.interp(t, trajectory[TIME].to_numpy()[valid], trajectory[column].to_numpy()[valid])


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
    require_columns(trajectory, POSITION_COLUMNS, context="stride_table_from_schedule: trajectory")
    require_columns(schedule, SCHEDULE_COLUMNS, context="stride_table_from_schedule: schedule")
    t_last = float(trajectory[TIME].iloc[-1])
    done = schedule[schedule["t_end_s"] <= t_last + 1e-9].reset_index(drop=True)
    if done.empty:
        return empty_stride_table()
    back = lambda t: _interp(trajectory, _BACK, np.asarray(t, dtype=float))  # noqa: E731
    front = lambda t: _interp(trajectory, _FRONT, np.asarray(t, dtype=float))  # noqa: E731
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


# ---------------------------------------------------------------------------------
# Segmentation from the casings' motion alone

def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) index pairs of the True runs of a boolean array."""
    if mask.size == 0:
        return []
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(s), int(e) - 1) for s, e in zip(edges[::2], edges[1::2])]


def estimate_noise_m(x: np.ndarray) -> float:
    """Robust white-noise level of a position series that rests most of the time.

    Uses the median absolute deviation of the second differences (whose variance is
    6 σ² for white noise); motion, being brief, barely moves the median. NaN samples
    are skipped; returns 0.0 when the series is exactly constant at rest.

    Parameters
    ----------
    x : array of float
        Positions at a steady frame rate, m (NaN where unseen).

    Returns
    -------
    float
        The noise's standard deviation, m.
    """
    x = np.asarray(x, dtype=float)
    d2 = x[2:] - 2 * x[1:-1] + x[:-2]
    d2 = d2[np.isfinite(d2)]
    if d2.size < 5:
        return 0.0
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / math.sqrt(6.0))


def _median(x: np.ndarray, lo: int, hi: int) -> float:
    """Median of the finite samples of x[lo:hi] (NaN when there are none)."""
    part = x[max(lo, 0):max(hi, 0)]
    part = part[np.isfinite(part)]
    return float(np.median(part)) if part.size else float("nan")


def _crossing(t: np.ndarray, y: np.ndarray, lo: int, hi: int, level: float, max_gap: int, *, first: bool) -> float:
    """Interpolated time at which y crosses ``level`` inside rows lo..hi.

    ``first``: the first upward crossing; otherwise the last downward one. NaN when
    there is none or its bracketing valid samples are more than ``max_gap`` rows
    apart (a gap hides the moment).
    """
    idx = np.arange(max(lo, 0), min(hi, len(y) - 1) + 1)
    idx = idx[np.isfinite(y[idx])]
    if idx.size < 2:
        return float("nan")
    above = y[idx] > level
    hits = np.flatnonzero(~above[:-1] & above[1:]) if first else np.flatnonzero(above[:-1] & ~above[1:])
    if hits.size == 0:
        return float("nan")
    k = hits[0] if first else hits[-1]
    a, b = idx[k], idx[k + 1]
    if b - a - 1 > max_gap:
        return float("nan")
    return float(t[a] + (level - y[a]) / (y[b] - y[a]) * (t[b] - t[a]))


def _moving_average(y: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` samples that skips NaN (NaN where none is finite)."""
    if len(y) == 0:
        return np.asarray(y, float).copy()
    finite = np.isfinite(y)
    # np.convolve(mode="same") returns max(len(y), width) samples: a series shorter
    # than the window would come back longer than itself.
    kernel = np.ones(max(1, min(width, len(y))))
    total = np.convolve(np.where(finite, y, 0.0), kernel, mode="same")
    count = np.convolve(finite.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / count
    out[~finite] = np.nan
    return out


def _turning_points(y: np.ndarray, idx: np.ndarray, swing: float) -> list[int]:
    """Rows where ``y`` (sampled at rows ``idx``) turns back by more than ``swing`` (a zig-zag filter)."""
    points: list[int] = []
    if idx.size < 3:
        return points
    hi = lo = int(idx[0])
    trend = 0
    for i in idx[1:]:
        v = y[i]
        if trend == 0:
            hi = i if v > y[hi] else hi
            lo = i if v < y[lo] else lo
            if y[hi] - y[lo] > swing:
                trend = 1 if hi > lo else -1
        elif trend > 0:
            if v > y[hi]:
                hi = i
            elif y[hi] - v > swing:
                points.append(int(hi))
                trend, lo = -1, i
        else:
            if v < y[lo]:
                lo = i
            elif v - y[lo] > swing:
                points.append(int(lo))
                trend, hi = 1, i
    return points


def _positions(trajectory: pd.DataFrame, fps: float | None, context: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    if not isinstance(trajectory, pd.DataFrame):
        raise InputError(f"{context}: `trajectory` must be a DataFrame, got {type(trajectory).__name__}")
    require_columns(trajectory, _POSITIONS, context=f"{context}: trajectory")
    columns = set(trajectory.columns)
    problems = []
    if TIME not in columns and (FRAME not in columns or fps is None):
        problems.append("trajectory needs a 't_s' column (or 'frame' and `fps`)")
    problems.append(None if fps is None or (math.isfinite(fps) and fps > 0) else f"`fps` must be positive, got {fps}")
    check_all(problems, context=context)
    t = trajectory[TIME].to_numpy(dtype=float) if TIME in columns else trajectory[FRAME].to_numpy(dtype=float) / fps
    check_all(
        [None if np.isfinite(t).all() and (t.size < 2 or np.all(np.diff(t) > 0)) else "t_s must be finite and increasing"],
        context=context,
    )
    back = trajectory[_BACK].to_numpy(dtype=float).copy()
    front = trajectory[_FRONT].to_numpy(dtype=float).copy()
    # Rows the tracker flagged as not seen are missing, whatever value they carry.
    for column, x in ((ok_column("back"), back), (ok_column("front"), front)):
        if column in columns:
            x[~trajectory[column].fillna(0).to_numpy().astype(bool)] = np.nan
    if fps is None:
        fps = 1.0 / float(np.median(np.diff(t))) if t.size >= 2 else float("nan")
    return t, back, front, float(fps)


def _empty_events(noise_m: float, threshold_m: float) -> pd.DataFrame:
    kinds = {"kind": object, "mover": object, "major": bool}
    table = pd.DataFrame({c: pd.Series(dtype=kinds.get(c, "int64" if c in ("event", "i_start", "i_end", "direction") else "float64"))
                          for c in EVENT_COLUMNS})
    table.attrs.update(noise_m=noise_m, threshold_m=threshold_m)
    return table


def detect_motion_events(
    trajectory: pd.DataFrame,
    *,
    fps: float | None = None,
    noise_m: float | None = None,
    half_window: int = 2,
    threshold_sigma: float = 6.0,
    min_motion_m: float = 1e-4,
    merge_gap_s: float = 0.1,
    rest_window_s: float = 0.5,
    minor_fraction: float = 0.25,
    onset_fraction: float = 0.05,
    max_gap_s: float = 0.1,
    turn_window_s: float = 0.3,
) -> pd.DataFrame:
    """Find the strokes of the two casings: when they move, apart or together.

    The steps, each a function below: the rows where a casing moves
    (:func:`_moving_rows`), grouped into intervals of activity
    (:func:`_activity_intervals`); the data gaps that may hide motion
    (:func:`_hidden_rows`); each interval cut into strokes where the casings'
    separation turns back (:func:`_strokes`); each stroke classified and the major
    ones of one kind in a row joined (:func:`_major_strokes`); onset and settling
    times measured (:func:`_event_table`).

    A casing moves at row n when ``|x[n+h] - x[n-h]|`` (h = ``half_window``) exceeds
    a threshold set from the noise level: ``threshold_sigma`` standard deviations
    of that difference, at least ``min_motion_m``. Rows where either casing moves
    form activity intervals, merged across rests shorter than ``merge_gap_s``. A
    data gap next to an interval joins it; a gap across which a casing's rest
    level changes is an interval of its own (motion hidden by the gap). Each
    interval is cut where the distance between the casings, averaged over
    ``turn_window_s``, turns back by more than three thresholds (a zig-zag
    filter), so that a contraction running straight into the next protrusion
    gives two strokes while the ringing of the actuator inside one stroke does not
    cut it. A stroke's
    displacements are measured between rest levels (medians over up to
    ``rest_window_s``) or, where one stroke turns into the next, the positions at
    the turn, so noise averages out at rest. Its kind is extension when the
    casings move apart; its mover is the casing that moves more. Strokes that move
    less than ``minor_fraction`` of a large one (the 90th percentile) are minor
    (slips, creep); consecutive major strokes of one kind merge (a protrusion in
    several bursts). ``onset_s``/``settle_s`` are where the mover's displacement
    crosses ``onset_fraction`` of its amplitude (at least 5 σ), interpolated
    between frames; a gap longer than ``max_gap_s`` there leaves NaN, and a stroke
    containing such a gap is left unclassified (``kind = ""``).

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` (NaN where unseen; rows with ``back_ok`` /
        ``front_ok`` = 0 count as unseen). Not modified.
    fps : float, optional
        Frame rate; default from the median spacing of ``t_s``.
    noise_m : float, optional
        Position noise (standard deviation), m; default the larger of the two
        casings' :func:`estimate_noise_m`.
    half_window : int
        Rows on each side of the difference that detects motion (h above).
    threshold_sigma : float
        The motion threshold in standard deviations of that difference.
    min_motion_m : float
        The least motion threshold, m (for a noiseless series).
    merge_gap_s : float
        Rests shorter than this, s, do not split an interval of activity.
    rest_window_s : float
        The longest span, s, over which a rest level is a median.
    minor_fraction : float
        Strokes moving less than this fraction of a large stroke are minor, in [0, 1).
    onset_fraction : float
        The fraction of the amplitude, in (0, 0.5), that marks onset and settling.
    max_gap_s : float
        A data gap longer than this, s, hides what happens inside it.
    turn_window_s : float
        The averaging window, s, of the separation whose turns cut strokes.

    Returns
    -------
    DataFrame
        Columns :data:`EVENT_COLUMNS`, in time order; ``attrs`` holds ``noise_m`` and
        ``threshold_m``. ``i_start``/``i_end``: row positions (inclusive) of the stroke;
        ``kind``: ``"extension"`` (the casings move apart: a protrusion),
        ``"contraction"``, or ``""`` when it cannot be measured (no rest seen on one
        side, or a long data gap inside); ``mover``: the casing that moves more
        (``"back"``/``"front"``); ``direction``: the sign of its displacement;
        ``major``: a stroke rather than a slip or creep; ``*_start_m``/``*_end_m``:
        each casing's level before and after (rest medians, or the positions where one
        stroke turns into the next); ``onset_s``/``settle_s``: the interpolated times at
        which the mover leaves its start level and reaches its end level (NaN when a
        data gap hides them).
    """
    t, back, front, fps = _positions(trajectory, fps, "detect_motion_events")
    check_all(
        [
            None if isinstance(half_window, (int, np.integer)) and half_window >= 1 else "`half_window` must be an int >= 1",
            None if threshold_sigma > 0 else "`threshold_sigma` must be positive",
            None if min_motion_m >= 0 else "`min_motion_m` must be >= 0",
            None if noise_m is None or noise_m >= 0 else "`noise_m` must be >= 0",
            None if 0 < onset_fraction < 0.5 else "`onset_fraction` must lie in (0, 0.5)",
            None if 0 <= minor_fraction < 1 else "`minor_fraction` must lie in [0, 1)",
            None if merge_gap_s >= 0 and rest_window_s > 0 and max_gap_s >= 0
            else "time windows (`merge_gap_s`, `rest_window_s`, `max_gap_s`) must be >= 0",
        ],
        context="detect_motion_events",
    )
    h = int(half_window)
    sigma = max(estimate_noise_m(back), estimate_noise_m(front)) if noise_m is None else float(noise_m)
    thr = max(threshold_sigma * sigma * math.sqrt(2.0), min_motion_m)
    if t.size < 2 * h + 2:
        return _empty_events(sigma, thr)
    motion = _Motion(t, back, front, h, thr, _moving_rows(back, front, h, thr))
    rest_n = max(int(round(rest_window_s * fps)), 1)
    max_gap = int(round(max_gap_s * fps))
    intervals = _activity_intervals(motion, rest_n, int(round(merge_gap_s * fps)))
    # Strokes are cut where the casings' separation turns back on a time scale of
    # turn_window_s: faster swings are the actuator ringing inside one stroke.
    separation = _moving_average(front - back, max(int(round(turn_window_s * fps)) | 1, 3))
    pieces = _strokes(motion, intervals, separation, rest_n)
    events = _major_strokes(pieces, _hidden_rows(motion, max_gap), thr, minor_fraction)
    return _event_table(events, motion, sigma, onset_fraction, max_gap)


def _moving_rows(back: np.ndarray, front: np.ndarray, h: int, thr: float) -> tuple[np.ndarray, np.ndarray]:
    """Each casing's rows of motion: ``|x[n+h] - x[n-h]| > thr`` (False where unseen)."""
    n = back.size
    moves = []
    for x in (back, front):
        d = np.full(n, np.nan)
        d[h:n - h] = x[2 * h:] - x[:n - 2 * h]
        with np.errstate(invalid="ignore"):
            moves.append(np.abs(d) > thr)
    return moves[0], moves[1]


@dataclass(frozen=True)
class _Motion:
    """The casings' positions and where they move, with the data gaps of each."""

    t: np.ndarray
    back: np.ndarray
    front: np.ndarray
    h: int
    thr: float
    moves: tuple[np.ndarray, np.ndarray]

    @property
    def n(self) -> int:
        return self.t.size

    @functools.cached_property
    def gaps(self) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
        """Gaps of each casing: (start, end, that casing's moving mask, its positions)."""
        return [(gs, ge, self.moves[c], x) for c, x in enumerate((self.back, self.front)) for gs, ge in _runs(~np.isfinite(x))]

    def touches(self, gs: int, ge: int, mask: np.ndarray) -> bool:
        """Whether the casing moves right next to its own gap (its motion may go on inside)."""
        return bool(mask[max(gs - self.h - 1, 0):min(ge + self.h + 2, self.n)].any())

    @staticmethod
    def jump(x: np.ndarray, gs: int, ge: int, width: int) -> float:
        """How far a casing's level moved across its gap (medians over ``width`` rows each side)."""
        return abs(_median(x, ge + 1, ge + 1 + width) - _median(x, gs - width, gs))


def _activity_intervals(motion: _Motion, rest_n: int, merge_gap: int) -> list[list[int]]:
    """Inclusive [start, end] rows of activity: motion, the gaps it touches or that hide it, merged."""
    h = motion.h
    intervals = _runs(motion.moves[0] | motion.moves[1])
    for gs, ge, mask, x in motion.gaps:
        if not motion.touches(gs, ge, mask):
            # A gap in a rest: its own interval if the casing's rest level changed across it.
            j = motion.jump(x, gs, ge, rest_n)
            if np.isfinite(j) and j > motion.thr:
                intervals.append((gs, ge))
    grown = []
    for s, e in sorted(intervals):
        for gs, ge, mask, _ in motion.gaps:
            if s - h - 1 <= ge and gs <= e + h + 1 and motion.touches(gs, ge, mask):
                s, e = min(s, gs), max(e, ge)
        grown.append((s, e))
    merged: list[list[int]] = []
    for s, e in sorted(grown):
        if merged and s - merged[-1][1] - 1 <= merge_gap:
            merged[-1][1] = max(merged[-1][1], e)
        else:
            merged.append([s, e])
    return merged


def _hidden_rows(motion: _Motion, max_gap: int) -> np.ndarray:
    """Rows of the gaps longer than ``max_gap`` rows across which their casing moved.

    Such a gap may hide whole strokes: what contains one stays unclassified. One over a
    casing at rest hides nothing.
    """
    long_gap = np.zeros(motion.n, dtype=bool)
    for gs, ge, mask, x in motion.gaps:
        j = motion.jump(x, gs, ge, 3)
        # 3 thresholds: a casing seen next to an occluder is often off by about one.
        if ge - gs + 1 > max_gap and not (np.isfinite(j) and j <= 3 * motion.thr and not motion.touches(gs, ge, mask)):
            long_gap[gs:ge + 1] = True
    return long_gap


def _strokes(motion: _Motion, intervals: list[list[int]], separation: np.ndarray, rest_n: int) -> list[dict]:
    """Each interval cut at the turns of the separation; each piece with the casings' levels before and after.

    A level is a rest median next to the interval, or the position at a turn.
    """
    back, front, n = motion.back, motion.front, motion.n
    valid = np.isfinite(back) & np.isfinite(front)

    def at_turn(x: np.ndarray, i: int) -> float:
        return _median(x, i - 1, i + 2)

    pieces = []
    for k, (s, e) in enumerate(intervals):
        lo = intervals[k - 1][1] + 1 if k > 0 else 0
        hi = intervals[k + 1][0] if k + 1 < len(intervals) else n
        rows = np.arange(s, e + 1)
        turns = [p for p in _turning_points(separation, rows[valid[rows]], 3 * motion.thr) if s < p < e]
        cuts = [s, *turns, e]
        for j in range(len(cuts) - 1):
            a, b = cuts[j], cuts[j + 1]
            first, last = j == 0, j == len(cuts) - 2
            start = [(_median(x, max(lo, s - rest_n), s) if first else at_turn(x, a)) for x in (back, front)]
            end = [(_median(x, e + 1, min(hi, e + 1 + rest_n)) if last else at_turn(x, b)) for x in (back, front)]
            pieces.append({"i_start": a, "i_end": b, "start": start, "end": end})
    return pieces


def _classify(piece: dict, long_gap: np.ndarray) -> dict:
    """A piece with its kind, direction, mover and amplitude (unclassified where a level or its course is unknown)."""
    db = piece["end"][0] - piece["start"][0]
    df = piece["end"][1] - piece["start"][1]
    a, b = piece["i_start"], piece["i_end"]
    if not (np.isfinite(db) and np.isfinite(df)):
        return {**piece, "kind": "", "direction": 0, "mover": "", "amp": float("nan"), "hidden": float("inf")}
    if long_gap[a:b + 1].any():
        # Its net motion is known, not its course: unclassified, unless nothing moved.
        return {**piece, "kind": "", "direction": 0, "mover": "", "amp": float("nan"), "hidden": max(abs(db), abs(df))}
    mover = "front" if abs(df) >= abs(db) else "back"
    dm = df if mover == "front" else db
    kind = "extension" if df - db > 0 else "contraction"
    return {**piece, "kind": kind, "direction": int(np.sign(dm)) or 1, "mover": mover, "amp": abs(dm)}


def _major_strokes(pieces: list[dict], long_gap: np.ndarray, thr: float, minor_fraction: float) -> list[dict]:
    """The pieces classified and marked major or minor; consecutive major strokes of one kind joined."""
    pieces = [_classify(p, long_gap) for p in pieces]
    amps = np.array([p["amp"] for p in pieces], dtype=float)
    # A high percentile, not the median: slips and creeps may outnumber the strokes.
    typical = float(np.nanpercentile(amps, 90)) if np.isfinite(amps).any() else float("nan")
    floor = max(3 * thr, minor_fraction * typical) if np.isfinite(typical) else 3 * thr
    events: list[dict] = []
    for p in pieces:
        p["major"] = bool(p["amp"] >= floor) if p["kind"] else bool(p["hidden"] >= floor)
        last = next((ev for ev in reversed(events) if ev["major"]), None) if p["major"] else None
        if last is not None and p["kind"] and last["kind"] == p["kind"]:
            # One stroke in several bursts: the minor motions between them fold in.
            joined = _classify({"i_start": last["i_start"], "i_end": p["i_end"], "start": last["start"], "end": p["end"]}, long_gap)
            joined["major"] = True
            events = [ev for ev in events if ev["i_start"] < last["i_start"]]
            events.append(joined)
        else:
            events.append(p)
    return events


def _event_table(events: list[dict], motion: _Motion, sigma: float, onset_fraction: float, max_gap: int) -> pd.DataFrame:
    """The strokes as the :data:`EVENT_COLUMNS` table, with the mover's onset and settling times."""
    t, n = motion.t, motion.n
    out = []
    for j, ev in enumerate(events):
        onset = settle = float("nan")
        if ev["kind"]:
            which = 1 if ev["mover"] == "front" else 0
            x = (motion.back, motion.front)[which]
            sign = ev["direction"]
            level = max(onset_fraction * ev["amp"], 5 * sigma)
            lo, hi = max(ev["i_start"] - 1, 0), min(ev["i_end"] + 1, n - 1)
            onset = _crossing(t, sign * (x - ev["start"][which]), lo, hi, level, max_gap, first=True)
            settle = _crossing(t, sign * (ev["end"][which] - x), lo, hi, level, max_gap, first=False)
        out.append({
            "event": j, "i_start": ev["i_start"], "i_end": ev["i_end"], "t_start_s": float(t[ev["i_start"]]),
            "t_end_s": float(t[ev["i_end"]]), "kind": ev["kind"], "direction": ev["direction"], "mover": ev["mover"],
            "major": ev["major"], "back_start_m": ev["start"][0], "front_start_m": ev["start"][1],
            "back_end_m": ev["end"][0], "front_end_m": ev["end"][1], "onset_s": onset, "settle_s": settle,
        })
    if not out:
        return _empty_events(sigma, motion.thr)
    table = pd.DataFrame(out, columns=list(EVENT_COLUMNS))
    table.attrs.update(noise_m=sigma, threshold_m=motion.thr)
    return table


def segment_strides(
    trajectory: pd.DataFrame,
    *,
    fps: float | None = None,
    m_back: float = 0.2,
    m_front: float = 0.2,
    events: pd.DataFrame | None = None,
    **detect,
) -> pd.DataFrame:
    """Stride table of a crawling experiment from the motion of its two casings alone.

    No gait schedule is needed. :func:`detect_motion_events` finds the strokes: the
    casings moving apart (a protrusion: the leading casing advances while the rear
    one holds) and together (the rear casing follows). A stride is a protrusion
    followed by a contraction; it runs from the onset of its protrusion to the
    onset of the next protrusion, whatever that one's direction, so every stride
    keeps its true period and direction reversals split into forward (+1) and
    backward (-1) runs. Its direction is that of its protrusion's leading casing
    (in a contraction the freshly set anchor may slip as far as the rear casing
    advances, so the contraction alone does not tell). The last stride of the
    data, with no protrusion after it, is kept only when the data extend one
    median period past its start.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` along the travel axis, forward positive (NaN
        where a casing was not seen; rows with ``back_ok``/``front_ok`` = 0 also
        count as not seen). Never modified, never interpolated.
    fps : float, optional
        Frame rate; default from ``t_s``.
    m_back, m_front : float
        Masses of the two ends, kg, for the centre of mass (eq. 4).
    events : DataFrame, optional
        Output of :func:`detect_motion_events`, if already computed.
    **detect
        Options of :func:`detect_motion_events` (noise level, thresholds, windows).

    Returns
    -------
    DataFrame
        The columns :data:`STRIDE_COLUMNS`:

        * ``length_m``: advance of the centre of mass from the rest before the
          stride's protrusion to the rest before the next one, positive in the
          stride's direction;
        * ``protrusion_s``: the time the leading casing is seen moving (onset to
          settling); the commanded protrusion phase can be longer, since the casing
          may reach its new rest before the central actuator stops extending;
          ``stance_s = period_s - protrusion_s``;
        * ``back_slip_m``, ``front_slip_m``: distance moved by the casing that should
          hold still: the rear one (in the direction of travel) during the protrusion,
          the leading one from the end of the protrusion to the end of the stride (as
          in :func:`stride_table_from_schedule`).

        Strides whose start, end or levels fall in a data gap longer than
        ``max_gap_s`` are left out rather than guessed; ``attrs`` holds the noise
        level and motion threshold used.

    Warns
    -----
    UserWarning
        No complete stride found (an empty table with the right columns is
        returned); strides or strokes not measured because of a data gap (their
        count is also ``attrs["not_measured"]``).

    Examples
    --------
    >>> strides = segment_strides(trajectory)  # doctest: +SKIP
    >>> strides.groupby("direction")["length_m"].mean()  # doctest: +SKIP
    """
    check_all(
        [None if m_back > 0 and m_front > 0 else f"masses (`m_back`, `m_front`) must be positive, got {m_back}, {m_front}"],
        context="segment_strides",
    )
    t, _, _, fps = _positions(trajectory, fps, "segment_strides")
    if events is None:
        events = detect_motion_events(trajectory, fps=fps, **detect)
    major = events[events["major"].astype(bool)].reset_index(drop=True)
    threshold = float(events.attrs.get("threshold_m") or 0.0)
    found = _stride_candidates(major, m_back, m_front, threshold)
    rows, unmeasured = _measured_strides(found, t, fps)
    hidden = int((major["kind"] == "").sum()) + unmeasured  # strokes a long data gap made unreadable, and strides
    if not rows:
        warnings.warn(
            f"no complete stride found in {t.size} samples ({len(major)} strokes detected): "
            "is the robot crawling, and are both casings tracked?",
            stacklevel=2,
        )
        table = empty_stride_table()
    else:
        table = pd.DataFrame(rows)
        table.insert(0, "stride", np.arange(len(table), dtype="int64"))
        table["direction"] = table["direction"].astype("int64")
        table = table[list(STRIDE_COLUMNS)]
    if rows and hidden:
        # Otherwise a clip whose casing was hidden for a while reads as one with fewer strides.
        warnings.warn(
            f"{hidden} stride(s) or stroke(s) not measured: a casing was hidden (a data gap) at their start, end "
            f"or rest levels; {len(rows)} stride(s) measured",
            stacklevel=2,
        )
    table.attrs.update(noise_m=events.attrs.get("noise_m"), threshold_m=events.attrs.get("threshold_m"),
                       not_measured=hidden)
    return table


def _stride_candidates(major: pd.DataFrame, m_back: float, m_front: float, threshold: float) -> list[dict]:
    """Each protrusion followed by a contraction (and then a protrusion, or the end of the data), as a stride to measure."""
    total = m_back + m_front

    def cm(ev: pd.Series, which: str) -> float:
        return (m_back * ev[f"back_{which}_m"] + m_front * ev[f"front_{which}_m"]) / total

    found = []
    for k in range(len(major) - 1):
        ext, con = major.iloc[k], major.iloc[k + 1]
        if not (ext["kind"] == "extension" and con["kind"] == "contraction"):
            continue
        nxt = major.iloc[k + 2] if k + 2 < len(major) else None
        if nxt is not None and nxt["kind"] != "extension":
            continue
        # The stride ends where the next protrusion starts (or, at the end of the data, after the contraction).
        end_ev, end_which = (nxt, "start") if nxt is not None else (con, "end")
        cm0, cm2 = cm(ext, "start"), cm(end_ev, end_which)
        # Direction of travel: where the centre of mass went; when it barely moved, the
        # stroke pattern (the leading casing moves more in the protrusion, the rear one
        # in the contraction).
        pattern = (abs(ext["front_end_m"] - ext["front_start_m"]) - abs(ext["back_end_m"] - ext["back_start_m"])
                   + abs(con["back_end_m"] - con["back_start_m"]) - abs(con["front_end_m"] - con["front_start_m"]))
        advance = cm2 - cm0
        direction = int(np.sign(advance)) if abs(advance) > 3 * threshold else (1 if pattern >= 0 else -1)
        rear, lead = ("back", "front") if direction > 0 else ("front", "back")
        found.append({
            "direction": direction,
            "t_start_s": float(ext["onset_s"]),
            "t_end_s": float(nxt["onset_s"]) if nxt is not None else float("nan"),
            "final": nxt is None,
            "settle_s": float(ext["settle_s"]),
            "cm0": cm0,
            "cm2": cm2,
            "rear_slip": ext[f"{rear}_end_m"] - ext[f"{rear}_start_m"],
            "lead_slip": end_ev[f"{lead}_{end_which}_m"] - ext[f"{lead}_end_m"],
            "rear": rear,
        })
    return found


def _measured_strides(found: list[dict], t: np.ndarray, fps: float) -> tuple[list[dict], int]:
    """The stride table's rows, and how many candidates a data gap left unmeasured.

    The last stride of the data ends one median period after its start, and is kept
    only when the data reach that far.
    """
    periods = np.array([r["t_end_s"] - r["t_start_s"] for r in found if not r["final"]], dtype=float)
    median_period = float(np.nanmedian(periods)) if np.isfinite(periods).any() else float("nan")
    rows = []
    unmeasured = 0
    for r in found:
        if r["final"]:
            end = r["t_start_s"] + median_period
            if not (np.isfinite(end) and t[-1] >= end - 0.5 / fps):
                continue
            r["t_end_s"] = end
        values = [r["t_start_s"], r["t_end_s"], r["cm0"], r["cm2"], r["rear_slip"], r["lead_slip"]]
        if not np.all(np.isfinite(values)):
            unmeasured += 1
            continue
        period = r["t_end_s"] - r["t_start_s"]
        length = r["direction"] * (r["cm2"] - r["cm0"])
        protrusion = r["settle_s"] - r["t_start_s"]
        slips = {r["rear"]: abs(r["rear_slip"]), ("front" if r["rear"] == "back" else "back"): abs(r["lead_slip"])}
        rows.append({
            "direction": r["direction"], "t_start_s": r["t_start_s"], "t_end_s": r["t_end_s"], "period_s": period,
            "length_m": length, "speed_m_s": length / period, "protrusion_s": protrusion,
            "stance_s": period - protrusion, "back_slip_m": slips["back"], "front_slip_m": slips["front"],
        })
    return rows, unmeasured


def summarize_strides(strides: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per direction (``"forward"``, ``"backward"``): stride count and mean ± std of the measures.

    Returns ``{"forward": {"n_strides": n, "period_s_mean": ..., "period_s_std": ...,
    "length_m_mean": ..., ...}, "backward": {...}}`` for period, length, speed,
    protrusion time and both slips; std is the sample standard deviation (NaN for
    one stride); directions without strides have ``n_strides = 0`` and NaN means.

    Parameters
    ----------
    strides : DataFrame
        A stride table (:data:`STRIDE_COLUMNS`), as :func:`segment_strides` makes.
    """
    out: dict[str, dict[str, float]] = {}
    for name, sign in (("forward", 1), ("backward", -1)):
        part = strides[strides["direction"] == sign] if len(strides) else strides
        entry: dict[str, float] = {"n_strides": int(len(part))}
        for column in ("period_s", "length_m", "speed_m_s", "protrusion_s", "back_slip_m", "front_slip_m"):
            values = part[column].to_numpy(dtype=float) if len(part) else np.array([])
            entry[f"{column}_mean"] = float(np.mean(values)) if values.size else float("nan")
            entry[f"{column}_std"] = float(np.std(values, ddof=1)) if values.size > 1 else float("nan")
        out[name] = entry
    return out
