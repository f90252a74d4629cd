"""The gait of a crawler that anchors in turn: each anchor's stance and swing, the
gait cycle, duty factors and phase lags.

Any number of anchors (two casings, four feet, the segments of a peristaltic
worm) is handled the same way, from each anchor's position along the travel axis:

1. an anchor is in *stance* while it holds its place and in *swing* while it moves
   (:func:`anchor_intervals`). The noise of the position is measured from the series
   itself (:func:`wormtrack.strides.estimate_noise_m`), a sample moves when its
   displacement across a short window stands out of that noise, and each swing's ends
   are put at the onset of its motion, fitted to the samples around where it leaves
   (and joins) the band of the stances beside it, so a boundary is found within a frame
   however slowly the motion starts;
2. anchors one of whose swings lie mostly within the other's move *together* (a group:
   the diagonal feet of a trotting quadruped); the order in which the groups swing is
   the gait's sequence, and a *cycle* runs from one swing start of the reference group
   to the next (:func:`gait_cycles`). Its length is the advance of the centre of the
   anchors over it, which does not depend on where in the cycle one starts counting.

Positions come in the long layout of :data:`wormtrack.schema.ANCHOR_POSITION_COLUMNS`:
a row per time and anchor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.schema import (
    FRAME,
    ANCHOR_CYCLE_COLUMNS,
    ANCHOR_INTERVAL_COLUMNS,
    ANCHOR_POSITION_COLUMNS,
    CYCLE_COLUMNS,
    TIME,
    require_columns,
)
from wormtrack.strides import _runs, estimate_noise_m

REFINE_FRACTION = 0.6
"""The band that places a swing's ends, as a fraction of the noise band (3 of 5 deviations)."""

DETECT_FRACTION = 0.02
"""A swing is detected where its anchor has moved at least this fraction of the largest swing."""

PLACE_FRACTION = 0.005
"""And its ends are first placed where the anchor is within this fraction of it from rest
(then refined by the onset's fit, which keeps this end where it cannot fit). Not
less: a video codec that re-encodes a whole frame steps a resting anchor's measured
position by about 0.2 px (0.004 of a 20 mm swing at 2500 px/m on the rendered
quadrupeds), and at 0.002 a swing's end was placed at that step, 7-8 frames off."""

ONSET_FRACTION = 0.1
"""A swing's ends are fitted to its motion up to this fraction of its travel from rest
(:func:`_onset`: there a motion from rest is still close to a parabola; further on it
bends)."""

ONSET_MIN_REST = 5
"""The onset fit takes at least this many samples at rest beside a swing's end."""

REGULAR_TRAVEL = 0.5
"""In a regular cycle every anchor's travel is within this fraction of the centre's advance."""

__all__ = ["GaitConfig", "Gait", "anchor_positions", "travel_direction", "anchor_intervals", "gait_cycles", "analyze_gait"]

_SCREEN_DIRECTIONS = {"right": (1.0, 0.0), "left": (-1.0, 0.0), "down": (0.0, 1.0), "up": (0.0, -1.0)}


@dataclass(frozen=True)
class GaitConfig:
    """How stance and swing are told apart.

    Attributes
    ----------
    noise_m : float, optional
        Standard deviation of each anchor's position noise, m; default measured per
        anchor from its own series.
    threshold_sigma : float
        A sample moves when its displacement across ``window_frames`` exceeds this
        many noise deviations (of that displacement); the band around a stance is as
        many deviations of the position.
    window_frames : int
        Span, in frames, over which a sample's displacement is measured (odd; longer
        finds slower motion in more noise).
    min_swing_m : float
        A swing must carry the anchor at least this far (m); shorter excursions are
        noise or a wobble and stay part of the stance.
    min_swing_fraction : float
        A swing must also carry its anchor at least this fraction of the largest swing
        of any anchor: the wobble of a holding foot stands far out of the noise but is
        a small part of a stride.
    min_stance_frames : int
        A stance shorter than this between two swings is merged into them (one motion
        that paused for a frame).
    together : float
        Anchors move together when the swings of one of them lie within the other's
        for at least this fraction of their time.
    reference : str, optional
        The anchor whose group's swing starts a cycle; default the first anchor.
    """

    noise_m: float | None = None
    threshold_sigma: float = 5.0
    window_frames: int = 5
    min_swing_m: float = 0.0
    min_swing_fraction: float = 0.2
    min_stance_frames: int = 2
    together: float = 0.5
    reference: str | None = None

    def __post_init__(self):
        check_all([
            None if self.noise_m is None or (math.isfinite(self.noise_m) and self.noise_m >= 0)
            else "`noise_m` must be >= 0",
            None if math.isfinite(self.threshold_sigma) and self.threshold_sigma > 0 else "`threshold_sigma` must be > 0",
            None if isinstance(self.window_frames, int) and self.window_frames >= 3 and self.window_frames % 2
            else "`window_frames` must be an odd integer >= 3",
            None if math.isfinite(self.min_swing_m) and self.min_swing_m >= 0 else "`min_swing_m` must be >= 0",
            None if 0 <= self.min_swing_fraction < 1 else "`min_swing_fraction` must be in [0, 1)",
            None if isinstance(self.min_stance_frames, int) and self.min_stance_frames >= 1
            else "`min_stance_frames` must be an integer >= 1",
            None if 0 < self.together <= 1 else "`together` must be in (0, 1]",
        ], context="GaitConfig")


@dataclass(frozen=True)
class Gait:
    """The gait measured from the anchors' positions.

    Attributes
    ----------
    intervals : DataFrame
        Each anchor's stance and swing intervals (:data:`~wormtrack.schema.ANCHOR_INTERVAL_COLUMNS`).
    cycles : DataFrame
        One row per gait cycle (:data:`~wormtrack.schema.CYCLE_COLUMNS`).
    anchor_cycles : DataFrame
        Per cycle and anchor: duty factor, phase lag, travel (:data:`~wormtrack.schema.ANCHOR_CYCLE_COLUMNS`).
    groups : list of tuple of str
        The anchors that move together, in the order the groups swing within a cycle.
    noise_m : dict
        The position noise used per anchor, m.
    """

    intervals: pd.DataFrame
    cycles: pd.DataFrame
    anchor_cycles: pd.DataFrame
    groups: list[tuple[str, ...]] = field(default_factory=list)
    noise_m: dict[str, float] = field(default_factory=dict)


def analyze_gait(positions: pd.DataFrame, config: GaitConfig | None = None) -> Gait:
    """Stance and swing of every anchor, and the gait cycles they make.

    Parameters
    ----------
    positions : DataFrame
        The long layout of :data:`~wormtrack.schema.ANCHOR_POSITION_COLUMNS`: ``t_s``,
        ``anchor``, ``along_m`` (forward positive) and ``across_m``; NaN where an anchor
        was not measured.
    config : GaitConfig, optional
        Thresholds; the defaults suit footage whose noise is measured from itself.
    """
    config = config or GaitConfig()
    intervals = anchor_intervals(positions, config)
    cycles, anchor_cycles, groups = gait_cycles(intervals, positions, config)
    return Gait(intervals=intervals, cycles=cycles, anchor_cycles=anchor_cycles, groups=groups,
                noise_m=dict(intervals.attrs.get("noise_m", {})))


def anchor_intervals(positions: pd.DataFrame, config: GaitConfig | None = None) -> pd.DataFrame:
    """Each anchor's stance (holding) and swing (moving) intervals.

    Parameters
    ----------
    positions : DataFrame
        Anchor positions, long layout (see :func:`analyze_gait`).
    config : GaitConfig, optional
        Thresholds.

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.ANCHOR_INTERVAL_COLUMNS`, one row per interval, the
        intervals of an anchor covering its measured span without gaps. ``travel_m``
        is the anchor's net displacement over the interval; ``slip_m``, for a stance,
        its largest excursion from where the stance began (NaN for a swing);
        ``complete`` is False for an interval cut by the start or end of the record.
        ``attrs["noise_m"]`` holds each anchor's noise level.
    """
    config = config or GaitConfig()
    require_columns(positions, ANCHOR_POSITION_COLUMNS, context="anchor positions")
    series, noise, candidates = {}, {}, {}
    for anchor in _anchor_names(positions):
        t, x = _series(positions, anchor)
        if len(t) < config.window_frames + 2:
            continue
        sigma = estimate_noise_m(x) if config.noise_m is None else float(config.noise_m)
        series[anchor], noise[anchor] = (t, x), sigma
        candidates[anchor] = _find_swings(x, *_bands(sigma, 0.0, config), config)
    # Trackers have errors that the noise of one frame to the next does not show (a tag's
    # fit pulled by what moves beside it, a slow drift); bands at least a small fraction of
    # the gait's largest swing keep them out of it. Real anchors also wobble while they hold
    # (a suction cup flexes, a body bends): motions far out of the noise yet a small part of
    # a stride. They stay in the stance, as slip.
    largest = max((abs(x[hi] - x[lo]) for a, (_, x) in series.items() for lo, hi in candidates[a]), default=0.0)
    floor = max(config.min_swing_m, config.min_swing_fraction * largest)
    rows = []
    for anchor, (t, x) in series.items():
        swings = [[lo, hi] for lo, hi in _find_swings(x, *_bands(noise[anchor], largest, config), config)
                  if abs(x[hi] - x[lo]) >= floor]
        swings = _join_close(swings, config.min_stance_frames)
        for number, (state, lo, hi, complete) in enumerate(_tile(swings, len(x))):
            rows.append(_interval_row(anchor, number, state, t, x, lo, hi, complete, config.window_frames))
    table = pd.DataFrame(rows, columns=list(ANCHOR_INTERVAL_COLUMNS))
    table.attrs["noise_m"] = noise
    return table


def gait_cycles(intervals: pd.DataFrame, positions: pd.DataFrame,
                config: GaitConfig | None = None) -> tuple[pd.DataFrame, pd.DataFrame, list[tuple[str, ...]]]:
    """Gait cycles from the anchors' swings.

    Parameters
    ----------
    intervals : DataFrame
        From :func:`anchor_intervals`.
    positions : DataFrame
        The anchor positions the intervals were found in.
    config : GaitConfig, optional
        ``together`` (which anchors form a group) and ``reference`` (whose group's swing
        starts a cycle).

    Returns
    -------
    cycles : DataFrame
        :data:`~wormtrack.schema.CYCLE_COLUMNS`: a cycle from one swing start of the
        reference group to the next, the centre of the anchors' advance over it, its
        period and speed; ``regular`` is False when some group did not swing exactly
        once in it, a swing in it was cut by the record's end, or an anchor's travel
        over it is off the centre's advance by more than ``REGULAR_TRAVEL`` of it.
    anchor_cycles : DataFrame
        :data:`~wormtrack.schema.ANCHOR_CYCLE_COLUMNS`: per cycle and anchor, the
        fraction of the cycle in stance (duty factor), the phase at which its swing
        starts (0 = the cycle's start, 1 = its end) and its travel.
    groups : list of tuple of str
        Anchors that move together, in the order their swings follow the reference's.
    """
    config = config or GaitConfig()
    require_columns(intervals, ANCHOR_INTERVAL_COLUMNS, context="anchor intervals")
    names = [a for a in _anchor_names(positions) if a in set(intervals["anchor"])]
    empty = (pd.DataFrame(columns=list(CYCLE_COLUMNS)), pd.DataFrame(columns=list(ANCHOR_CYCLE_COLUMNS)), [])
    if not names:
        return empty
    swings = {a: _swings(intervals, a) for a in names}
    groups = _groups(names, swings, config.together)
    reference = config.reference if config.reference is not None else names[0]
    check_all([None if reference in names else f"`reference` anchor {reference!r} is not among {', '.join(names)}"],
              context="gait cycles")
    home = next(g for g in groups if reference in g)
    starts = [s for s, _ in _merged([iv for a in home for iv in swings[a]])]
    if len(starts) < 2:
        return empty[0], empty[1], groups
    group_starts = {g: [s for s, _ in _merged([iv for a in g for iv in swings[a]])] for g in groups}
    groups = sorted(groups, key=lambda g: _first_lag(group_starts[g], starts))
    centre = _centre(positions, names)
    cycle_rows, anchor_rows = [], []
    cut = intervals[(intervals["state"] == "swing") & ~intervals["complete"].astype(bool)]["t_start_s"].to_numpy(float)
    for number, (t0, t1) in enumerate(zip(starts[:-1], starts[1:])):
        advance = float(np.interp(t1, *centre) - np.interp(t0, *centre))
        period = t1 - t0
        rows = [_anchor_cycle_row(number, anchor, t0, t1, intervals, positions) for anchor in names]
        # Regular: every group swung once, no swing was cut by the record's end, and every
        # anchor advanced with the body (a foot that stayed put or went back while the others
        # stepped is not a cycle of the gait, whatever the swings' count).
        regular = (all(sum(t0 <= s < t1 for s in group_starts[g]) == 1 for g in groups)
                   and not np.any((cut >= t0) & (cut < t1))
                   and all(abs(r["travel_m"] - advance) <= REGULAR_TRAVEL * abs(advance) for r in rows))
        cycle_rows.append({"cycle": number, "t_start_s": t0, "t_end_s": t1, "period_s": period, "length_m": advance,
                           "speed_m_s": advance / period, "regular": regular})
        anchor_rows.extend(rows)
    return (pd.DataFrame(cycle_rows, columns=list(CYCLE_COLUMNS)),
            pd.DataFrame(anchor_rows, columns=list(ANCHOR_CYCLE_COLUMNS)), groups)


# ---------------------------------------------------------------------------------
# Tracks on the plane -> anchor positions along the travel direction


def travel_direction(centre_xy: np.ndarray, axis: str | float = "auto", front: str | None = None) -> np.ndarray:
    """The unit vector of travel on the plane, in the plane's x/y (x right, y down, as in the image).

    Parameters
    ----------
    centre_xy : ndarray, shape (n, 2)
        The centre of the anchors over time (NaN rows ignored).
    axis : {"auto", "x", "y"} or float
        ``"auto"``: the line the centre moves along (its principal direction, signed by
        its net motion); ``"x"``, ``"y"``: the image axes; a number: that angle in
        degrees, counter-clockwise on screen from the image's +x.
    front : {"right", "left", "up", "down"}, optional
        Which way along the axis is forward (as seen on screen); default the way the
        centre went.
    """
    path = centre_xy[np.isfinite(centre_xy).all(axis=1)]
    if isinstance(axis, str) and axis.lower() in ("x", "y"):
        direction = np.array([1.0, 0.0]) if axis.lower() == "x" else np.array([0.0, 1.0])
    elif isinstance(axis, str) and axis.lower() != "auto":
        try:
            axis = float(axis)
        except ValueError:
            raise InputError(f"`axis` {axis!r} is not auto, x, y or an angle in degrees") from None
    if not isinstance(axis, str):
        angle = math.radians(float(axis))
        direction = np.array([math.cos(angle), -math.sin(angle)])  # y points down on screen
    elif axis.lower() == "auto":
        if len(path) < 2:
            raise InputError("the anchors were not seen in two frames: no travel direction")
        centred = path - path.mean(axis=0)
        direction = np.linalg.svd(centred, full_matrices=False)[2][0]
        net = path[-1] - path[0]
        if float(np.hypot(*net)) == 0.0:
            raise InputError("the anchors did not move: no travel direction (give `axis`)")
    if front is not None:
        if front not in _SCREEN_DIRECTIONS:
            raise InputError(f"`front` {front!r} is not one of {', '.join(_SCREEN_DIRECTIONS)}")
        wanted = np.array(_SCREEN_DIRECTIONS[front])
        if abs(float(direction @ wanted)) < 0.2:
            raise InputError(f"`front` {front} is across the travel axis ({_angle_deg(direction):.0f}°), not along it")
        return direction * (1.0 if direction @ wanted > 0 else -1.0)
    if len(path) >= 2 and float((path[-1] - path[0]) @ direction) < 0:
        direction = -direction
    return direction


def anchor_positions(tracks: pd.DataFrame, *, names: list[str] | None = None, axis: str | float = "auto",
                     front: str | None = None) -> pd.DataFrame:
    """Each tracked anchor's position along and across the travel direction.

    Parameters
    ----------
    tracks : DataFrame
        Tracking output on the plane (:data:`~wormtrack.schema.TRACK_FILE_COLUMNS`: one
        row per frame and target, ``x_m``/``y_m`` in metres, ``ok``).
    names : list of str, optional
        Anchor names in the default order: rows of anchors from the rearmost forward,
        each row from left to right as seen facing forward (``back, front`` for a worm
        seen from the side; ``rear_left, rear_right, front_left, front_right`` for four
        feet seen from above). Default: the target ids.
    axis, front
        The travel direction (:func:`travel_direction`).

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.ANCHOR_POSITION_COLUMNS`, plus ``frame``; positions
        from where the centre of the anchors started. ``attrs``: ``direction`` (the unit
        vector), ``angle_deg`` (counter-clockwise on screen from +x) and ``order`` (the
        target of each name).
    """
    require_columns(tracks, (FRAME, TIME, "target", "x_m", "y_m", "ok"), context="tracks")
    seen = tracks[tracks["ok"].astype(bool)]
    x = seen.pivot_table(index=[FRAME, TIME], columns="target", values="x_m", aggfunc="first")
    y = seen.pivot_table(index=[FRAME, TIME], columns="target", values="y_m", aggfunc="first")
    targets = list(x.columns)
    if names is not None and len(names) != len(targets):
        raise InputError(f"{len(names)} anchor names for {len(targets)} tracked anchors")
    centre = np.column_stack([x.mean(axis=1, skipna=False), y.mean(axis=1, skipna=False)])
    direction = travel_direction(centre, axis, front)
    left = np.array([direction[1], -direction[0]])  # to the left of travel on screen (y down)
    start = centre[np.isfinite(centre).all(axis=1)][0]
    order = _row_order(x, y, centre, direction, left)
    labels = dict(zip(order, names if names is not None else [str(t) for t in order]))
    frames = []
    for target in order:
        px, py = x[target].to_numpy() - start[0], y[target].to_numpy() - start[1]
        frames.append(pd.DataFrame({FRAME: x.index.get_level_values(FRAME), TIME: x.index.get_level_values(TIME),
                                    "anchor": labels[target], "along_m": px * direction[0] + py * direction[1],
                                    "across_m": px * left[0] + py * left[1]}))
    out = pd.concat(frames, ignore_index=True)[[FRAME, *ANCHOR_POSITION_COLUMNS]]
    out.attrs.update(direction=direction.tolist(), angle_deg=_angle_deg(direction),
                     order={labels[t]: t for t in order})
    return out


def _angle_deg(direction: np.ndarray) -> float:
    return float(math.degrees(math.atan2(-direction[1], direction[0])))


def _row_order(x: pd.DataFrame, y: pd.DataFrame, centre: np.ndarray, direction: np.ndarray, left: np.ndarray) -> list:
    """Targets from the rearmost row forward, each row from left to right.

    Positions are taken in the body's frame (relative to the centre at the same time,
    averaged over the record), so a moving foot is placed where it is on average. Two
    anchors are in one row when they are further apart across the travel axis than
    along it (the left and right feet of a pair).
    """
    body = {}
    for target in x.columns:
        rel = np.column_stack([x[target].to_numpy(), y[target].to_numpy()]) - centre
        rel = rel[np.isfinite(rel).all(axis=1)]
        body[target] = (float(np.mean(rel @ direction)), float(np.mean(rel @ left))) if len(rel) else (0.0, 0.0)
    by_along = sorted(body, key=lambda t: body[t][0])
    rows: list[list] = []
    for target in by_along:
        if rows:
            last = rows[-1][-1]
            if abs(body[target][0] - body[last][0]) < abs(body[target][1] - body[last][1]):
                rows[-1].append(target)
                continue
        rows.append([target])
    return [t for row in rows for t in sorted(row, key=lambda t: -body[t][1])]


# ---------------------------------------------------------------------------------
# One anchor's intervals


def _anchor_names(positions: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(positions["anchor"].astype(str)))


def _series(positions: pd.DataFrame, anchor: str) -> tuple[np.ndarray, np.ndarray]:
    rows = positions[positions["anchor"].astype(str) == anchor].sort_values(TIME)
    t = rows[TIME].to_numpy(float)
    x = rows["along_m"].to_numpy(float)
    keep = np.isfinite(t) & np.isfinite(x)
    return t[keep], x[keep]


def _bands(sigma: float, largest: float, config: GaitConfig) -> tuple[float, float]:
    """(detect, place): how far from rest an anchor must be to be moving, and to be placed off rest."""
    tiny = 1e-9  # keeps a noise-free (simulated) series from calling rounding errors a swing
    detect = max(config.threshold_sigma * sigma, DETECT_FRACTION * largest, tiny)
    place = max(REFINE_FRACTION * config.threshold_sigma * sigma, PLACE_FRACTION * largest, tiny)
    return detect, place


def _find_swings(x: np.ndarray, detect: float, place: float, config: GaitConfig) -> list[tuple[int, int]]:
    """(first, last) sample of each motion beyond ``detect``, its ends at rest within ``place``."""
    n = len(x)
    half = config.window_frames // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    moving = np.abs(padded[2 * half:] - padded[:n]) > detect * math.sqrt(2.0)
    runs = _join_close([[max(0, lo - half), min(n - 1, hi + half)] for lo, hi in _runs(moving)], config.min_stance_frames)
    swings, previous_end = [], 0
    for k, (lo, hi) in enumerate(runs):
        next_start = runs[k + 1][0] if k + 1 < len(runs) else n
        ends = _place(x, lo, hi, detect, place, previous_end=previous_end, next_start=next_start)
        if ends is not None:
            swings.append(ends)
            previous_end = ends[1]
    return swings


def _tile(swings: list[list[int]], n: int) -> list[tuple[str, int, int, bool]]:
    """(state, first, last, complete) of each interval: the swings and the stances between them."""
    intervals, cursor = [], 0
    for lo, hi in swings:
        if lo > cursor:
            intervals.append(("stance", cursor, lo))
        intervals.append(("swing", lo, hi))
        cursor = hi
    if cursor < n - 1:
        intervals.append(("stance", cursor, n - 1))
    # Consecutive intervals share their boundary sample: the last at rest is the first of the swing.
    return [(state, lo, hi, bool(lo > 0 and hi < n - 1)) for state, lo, hi in intervals]


def _join_close(spans: list[list[int]], min_gap: int) -> list[list[int]]:
    joined: list[list[int]] = []
    for lo, hi in spans:
        if joined and lo - joined[-1][1] < min_gap:
            joined[-1][1] = max(joined[-1][1], hi)
        else:
            joined.append([lo, hi])
    return joined


def _place(x: np.ndarray, lo: int, hi: int, detect: float, place: float, *, previous_end: int,
           next_start: int) -> tuple[int, int] | None:
    """A swing's ends: the last sample at rest before it and the first at rest after it.

    The stances' levels are their medians (noise averages out at rest). From the first
    sample clearly off the level before (beyond ``detect``) the search goes back to the
    nearest sample within ``place`` of it, and from the last sample clearly off the level
    after, forward to the nearest within ``place`` of that: a slow start or end is not
    cut, and a wobble earlier in the stance does not pull the start back to it. Each end
    is then put where the motion's onset is (:func:`_onset`): a band crosses a slow start
    late, by as many frames as the motion takes to leave it.
    """
    before = x[previous_end:lo + 1]
    after = x[hi:next_start]
    level_before = float(np.median(before)) if len(before) else float(x[lo])
    level_after = float(np.median(after)) if len(after) else float(x[hi])
    off_before = np.flatnonzero(np.abs(x[lo:hi + 1] - level_before) > detect)
    off_after = np.flatnonzero(np.abs(x[lo:hi + 1] - level_after) > detect)
    if not len(off_before) or not len(off_after):
        return None  # out and back within the noise: no net motion
    first_off, last_off = lo + int(off_before[0]), lo + int(off_after[-1])
    start = first_off
    while start > previous_end and abs(x[start] - level_before) > place:
        start -= 1
    end = last_off
    while end < len(x) - 1 and end < next_start and abs(x[end] - level_after) > place:
        end += 1
    if end <= start:
        return None
    reach = ONSET_FRACTION * abs(level_after - level_before)
    start = _onset_end(x, start, first_off, previous_end, level_before, reach, forward=True)
    end = _onset_end(x, end, last_off, min(next_start, len(x) - 1), level_after, reach, forward=False)
    return (start, end) if end > start else None


def _onset_end(x: np.ndarray, at_rest: int, off: int, bound: int, level: float, reach: float, *,
               forward: bool) -> int:
    """The last sample at rest before a motion (``forward``) or the first after it (not).

    ``at_rest`` is the end found by the band, ``off`` the first (last) sample clearly
    moving and ``bound`` the end of the stance on that side. The fit takes the samples
    from ``off`` on to where the anchor is ``reach`` from rest and twice as many (at
    least five) on the other side of ``off``, within the stance; an end the fit cannot
    place keeps the band's.
    """
    step = 1 if forward else -1
    far = off
    while abs(x[far] - level) < reach and 0 <= far + step < len(x):
        far += step
    if abs(x[far] - level) < reach:
        return at_rest
    if abs(far - off) < 2 and 0 <= off + 2 * step < len(x):
        far = off + 2 * step  # a parabola through one moving sample fits any onset before it
    # As many samples before the clear motion as in it, twice: the onset and enough rest.
    near = off - step * max(ONSET_MIN_REST, 2 * abs(far - off))
    near = max(near, bound) if forward else min(near, bound)
    if abs(at_rest - near) < 2:
        return at_rest
    window = x[near:far + 1] if forward else x[far:near + 1][::-1]
    onset = _onset(window)
    if onset is None:
        return at_rest
    if forward:
        return int(np.clip(math.floor(near + onset + 1e-6), near, off - 1))
    return int(np.clip(math.ceil(near - onset - 1e-6), off + 1, near))


def _onset(y: np.ndarray) -> float | None:
    """Where a motion that starts from rest begins in ``y`` (rest first), in samples from ``y[0]``.

    The least-squares hinge ``L + A * max(0, k - k0) ** 2`` over onsets ``k0`` a
    twentieth of a sample apart: any motion from rest with a finite acceleration
    begins as a parabola. The power is not fitted: left free (1 to 3) it traded
    against the onset in the noise. Simulated (noise 0.3 % of the travel, 40 trials
    each): the last sample at rest before cosine and trapezoidal-speed ramps of 40
    frames came more than a frame off in 10-28 % of the trials with a free power, in
    none with the parabola (7.5-frame ramps: none either way); a minimum-jerk ramp,
    which starts with no acceleration, 2-3 frames late in 85 % with the parabola (33-47
    % with a free power). None when no hinge moving away from rest fits.
    """
    k = np.arange(len(y), dtype=float)
    onsets = np.arange(0.0, len(y) - 1.0, 0.05)
    r = np.clip(k[None, :] - onsets[:, None], 0.0, None) ** 2
    n, sum_y = float(len(y)), float(y.sum())
    sum_r, sum_rr, sum_ry = r.sum(-1), (r * r).sum(-1), (r * y).sum(-1)
    det = n * sum_rr - sum_r**2
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = (n * sum_ry - sum_r * sum_y) / det
        level = (sum_y - gain * sum_r) / n
        sse = ((level[:, None] + gain[:, None] * r - y) ** 2).sum(-1)
    away = np.sign(y[-1] - y[0])
    sse = np.where((det > 1e-12) & (gain * away > 0), sse, np.inf)
    if not len(sse) or not np.isfinite(sse).any():
        return None
    return float(onsets[int(np.argmin(sse))])


def _interval_row(anchor, number, state, t, x, lo, hi, complete, window) -> dict:
    first, last = _rest_levels(x, lo, hi, window, state)
    travel = last - first
    return {"anchor": anchor, "interval": number, "state": state, "t_start_s": float(t[lo]), "t_end_s": float(t[hi]),
            "travel_m": travel, "slip_m": travel if state == "stance" else math.nan, "complete": complete}


def _rest_levels(x: np.ndarray, lo: int, hi: int, window: int, state: str) -> tuple[float, float]:
    """The positions at rest at an interval's two ends: medians of ``window`` resting samples.

    A swing's ends are samples at rest, so its travel is the difference of the stance
    levels beside it; a stance's slip is the difference of its own levels at either
    end. Neither carries one sample's noise.
    """
    if state == "stance":
        width = max(1, min(window, (hi - lo + 1) // 3))
        before, after = x[lo:lo + width], x[hi - width + 1:hi + 1]
    else:
        before, after = x[max(0, lo - window + 1):lo + 1], x[hi:hi + window]
    return float(np.median(before)), float(np.median(after))


# ---------------------------------------------------------------------------------
# Cycles


def _swings(intervals: pd.DataFrame, anchor: str) -> list[tuple[float, float]]:
    rows = intervals[(intervals["anchor"] == anchor) & (intervals["state"] == "swing")]
    return list(zip(rows["t_start_s"].astype(float), rows["t_end_s"].astype(float)))


def _overlap(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> float:
    """Fraction of the time of swings ``a`` that some swing of ``b`` covers."""
    total = sum(e - s for s, e in a)
    if total <= 0:
        return 0.0
    shared = sum(max(0.0, min(e, f) - max(s, g)) for s, e in a for g, f in b)
    return shared / total


def _groups(names: list[str], swings: dict[str, list[tuple[float, float]]], together: float) -> list[tuple[str, ...]]:
    parent = {a: a for a in names}

    def root(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for i, a in enumerate(names):
        for b in names[i + 1:]:
            # The shorter swings' share covered by the other's: a real foot's swing may take
            # half as long as its partner's and lie within it (the 2018 GeckoBot's diagonals).
            if max(_overlap(swings[a], swings[b]), _overlap(swings[b], swings[a])) >= together:
                parent[root(b)] = root(a)
    members: dict[str, list[str]] = {}
    for a in names:
        members.setdefault(root(a), []).append(a)
    return [tuple(m) for m in members.values()]


def _merged(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for s, e in sorted(spans):
        if out and s <= out[-1][1]:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return [(s, e) for s, e in out]


def _first_lag(group_starts: list[float], reference_starts: list[float]) -> float:
    """Where, in the reference's first full cycle, a group first starts to swing (0-1)."""
    t0, t1 = reference_starts[0], reference_starts[1]
    inside = [s for s in group_starts if t0 <= s < t1]
    return (inside[0] - t0) / (t1 - t0) if inside else math.inf


def _centre(positions: pd.DataFrame, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Time and mean position of the anchors (each interpolated over its gaps)."""
    wide = positions.pivot_table(index=TIME, columns="anchor", values="along_m", aggfunc="mean")
    wide = wide[[a for a in names if a in wide.columns]].interpolate(limit_area="inside")
    centre = wide.mean(axis=1, skipna=False).dropna()
    return centre.index.to_numpy(float), centre.to_numpy(float)


def _anchor_cycle_row(cycle: int, anchor: str, t0: float, t1: float, intervals: pd.DataFrame,
                      positions: pd.DataFrame) -> dict:
    rows = intervals[intervals["anchor"] == anchor]
    period = t1 - t0
    stance = 0.0
    swing_starts = []
    for state, s, e in zip(rows["state"], rows["t_start_s"].astype(float), rows["t_end_s"].astype(float)):
        shared = max(0.0, min(e, t1) - max(s, t0))
        if state == "stance":
            stance += shared
        elif t0 <= s < t1:
            swing_starts.append(s)
    t, x = _series(positions, anchor)
    travel = float(np.interp(t1, t, x) - np.interp(t0, t, x)) if len(t) else math.nan
    phase = (swing_starts[0] - t0) / period if swing_starts else math.nan
    return {"cycle": cycle, "anchor": anchor, "duty_factor": stance / period, "phase": phase, "travel_m": travel}
