"""Frame times from a container's stamps, and frame rates: what :mod:`wormtrack.video` times frames by.

:func:`wormtrack.video.probe_video` reads every packet's stamp (no decoding: ≈1 % of
decoding a 720p H.264 clip) and :func:`repair_stamps` turns them into one time per
decoded frame: the k-th decoded frame gets the k-th smallest stamp. On a clean file that
is the frame's own stamp; stamps out of order are thus re-sorted, repeated or missing
ones interpolated between their neighbours', and when more than half are unusable the
times are ``index / fps``. A raw elementary stream (``.h264``) has no stamps: its rate
is the codec header's or FFmpeg's guess (25 fps, :func:`nominal_rate`), and a warning
says so (:func:`start_note`, :func:`repair_note`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

__all__ = ["Timing", "NO_STAMPS", "MAX_FPS", "fps_problem", "repair_stamps", "frame_step", "nominal_rate", "start_note", "repair_note"]

# Above this share of frames without a usable stamp the stamps say nothing: index / fps.
_MAX_BAD_STAMPS = 0.5

MAX_FPS = 1e6
"""Highest frame rate accepted: beyond it a rate is a typo (times would be microseconds apart)."""


@dataclass(frozen=True)
class Timing:
    """The time of each frame in the order the decoder gives them, from the packets' stamps.

    Attributes
    ----------
    times_s : ndarray or None
        Repaired times, strictly increasing; None without stamps.
    stamps_s : ndarray or None
        The stamps sorted, before repair: what a clean decode gives.
    filled : ndarray of bool, optional
        Where ``stamps_s`` holds a missing stamp's stand-in.
    repeated : ndarray of bool, optional
        Where ``stamps_s`` repeats the one before.
    n_missing, n_repeated : int
        How many stamps were missing, and how many repeated another.
    rule : str
        ``"timestamps"``, ``"interpolated"``, ``"index"`` (stamps unusable: index / fps)
        or ``"none"`` (no stamps).
    """

    times_s: np.ndarray | None
    stamps_s: np.ndarray | None
    filled: np.ndarray | None = None
    repeated: np.ndarray | None = None
    n_missing: int = 0
    n_repeated: int = 0
    rule: str = "timestamps"


NO_STAMPS = Timing(None, None, rule="none")
"""The timing of a file without stamps."""


def fps_problem(fps: float | None, name: str = "fps") -> str | None:
    """What is wrong with a frame-rate override, or None (None itself is fine: no override).

    Parameters
    ----------
    fps : float or None
        The override.
    name : str
        The setting's name, for the message.
    """
    if fps is None:
        return None
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        return f"{name} must be a positive number, not {fps!r}"
    if fps > MAX_FPS:
        return f"{name} {fps:g} is above {MAX_FPS:.0e} frames per second; is it a typo?"
    return None


def repair_stamps(ticks: list[int | None], time_base: Fraction, start: int, fps: float) -> Timing:
    """Monotone frame times from the packets' stamps (in decoding order, None where missing).

    The decoder gives frames in presentation order, so the k-th frame's time is the k-th
    smallest stamp; a frame whose stamp repeats an earlier one or is missing gets a time
    between its neighbours'; with most stamps unusable, ``index / fps``.

    Parameters
    ----------
    ticks : list of int or None
        Each packet's stamp in ``time_base`` units, in decoding order.
    time_base : Fraction
        Seconds per tick.
    start : int
        The stream's first stamp (time 0).
    fps : float
        The nominal rate, for frames past the last usable stamp.
    """
    n = len(ticks)
    present = np.array([t is not None for t in ticks], bool)
    if not present.any():
        return NO_STAMPS
    # (ticks * num) / den: one correctly rounded division, as float((pts - start) * time_base).
    seconds = np.array([(t - start) * time_base.numerator if t is not None else 0 for t in ticks], float) / time_base.denominator
    index = np.arange(n, dtype=float)
    n_missing = int(n - present.sum())
    if n_missing:
        # Where a stamp is missing, decoding order is the best guess of presentation order.
        seconds = _interpolate(index, seconds, present, fps)
    order = np.argsort(seconds, kind="stable")
    stamps = seconds[order]
    filled = ~present[order] if n_missing else None
    distinct = np.concatenate([[True], np.diff(stamps) > 0])
    n_repeated = int(n - distinct.sum())
    if n_missing + n_repeated > _MAX_BAD_STAMPS * n or distinct.sum() < 2:
        return Timing(index * frame_step(fps), stamps, filled, ~distinct, n_missing, n_repeated, rule="index")
    times = _interpolate(index, stamps, distinct, fps) if n_repeated else stamps
    rule = "interpolated" if n_missing + n_repeated else "timestamps"
    return Timing(times, stamps, filled, ~distinct, n_missing, n_repeated, rule=rule)


def frame_step(fps: float) -> float:
    """Seconds per frame at the nominal rate (1 s when there is none).

    Parameters
    ----------
    fps : float
        The nominal rate (NaN or 0 when unknown).
    """
    return 1.0 / fps if math.isfinite(fps) and fps > 0 else 1.0


def _interpolate(index: np.ndarray, values: np.ndarray, good: np.ndarray, fps: float) -> np.ndarray:
    """``values`` with the entries not ``good`` linear in ``index`` between the good ones.

    Past the last good entry (or before the first) the step is the good entries' median
    step per frame (``1 / fps`` with fewer than two), so the result stays increasing.
    """
    out = values.copy()
    xs, ys = index[good], values[good]
    step = float(np.median(np.diff(ys) / np.diff(xs))) if len(xs) >= 2 else 0.0
    step = step if step > 0 else frame_step(fps)
    bad = ~good
    out[bad] = np.interp(index[bad], xs, ys)
    out[bad & (index > xs[-1])] = ys[-1] + (index[bad & (index > xs[-1])] - xs[-1]) * step
    out[bad & (index < xs[0])] = ys[0] - (xs[0] - index[bad & (index < xs[0])]) * step
    return out


def nominal_rate(stream, has_stamps: bool) -> tuple[float, str | None, str]:
    """The nominal rate, a note when it is not backed by timestamps, and the timing's name.

    Parameters
    ----------
    stream : av.video.stream.VideoStream
        The PyAV stream.
    has_stamps : bool
        Whether the file's frames carry usable stamps.
    """
    if has_stamps:
        rate = stream.average_rate or stream.guessed_rate or stream.base_rate
        return (float(rate) if rate else float("nan")), None, "timestamps"
    # No stamps (a raw elementary stream): the rate the codec's headers state, else
    # FFmpeg's default guess (25 frames/s), which is nobody's measurement.
    header = stream.codec_context.framerate
    if header and float(header) > 0:
        return float(header), f"frame rate {float(header):g} fps taken from the {stream.codec_context.name.upper()} stream header (no timestamps in the file); give `fps` if the camera ran at another rate", "header rate"
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate or 25
    return float(rate), f"frame rate guessed as {float(rate):g} fps (no timestamps in the file); give `fps`", "guessed rate"


def start_note(name: str, fps: float, n_frames: int, timing: Timing, rate_note: str | None) -> str | None:
    """What to say, before decoding, when the times will not come from the file's own stamps.

    Parameters
    ----------
    name : str
        The video's file name.
    fps : float
        Its nominal rate.
    n_frames : int
        Its frame count.
    timing : Timing
        Its stamps, repaired.
    rate_note : str or None
        :func:`nominal_rate`'s note.
    """
    if rate_note is not None:
        return f"{name}: {rate_note}"
    if timing.rule == "index":
        rate = f"{fps:g} fps (the container's rate)" if math.isfinite(fps) else "1 fps (the container states no rate)"
        return (
            f"{name}: container timestamps unusable ({timing.n_repeated} of {n_frames} frames repeat "
            f"another's stamp, {timing.n_missing} have none): frames kept in decoding order, times = frame index / "
            f"{rate}; give `fps` to set the rate"
        )
    return None


def repair_note(name: str, timing: Timing, n_reordered: int, n_read: int) -> str | None:
    """The warning for the stamps repaired among the first ``n_read`` frames (None if none was).

    Parameters
    ----------
    name : str
        The video's file name.
    timing : Timing
        Its stamps, repaired.
    n_reordered : int
        Frames whose decoder time differed from their sorted stamp.
    n_read : int
        Frames decoded.
    """
    if timing.rule not in ("timestamps", "interpolated"):
        return None
    n_repeated = int(timing.repeated[:n_read].sum()) if timing.n_repeated else 0
    n_missing = int(timing.filled[:n_read].sum()) if timing.n_missing else 0
    if not (n_reordered or n_repeated or n_missing):
        return None
    done = [f"{n_reordered} frames out of order: stamps re-sorted"] if n_reordered else []
    bad = [f"{n} {what} stamps" for n, what in ((n_repeated, "repeated"), (n_missing, "missing")) if n]
    if bad:
        done.append(f"{' and '.join(bad)}: interpolated between neighbours")
    return (
        f"{name}: container timestamps repaired ({'; '.join(done)}; in the {n_read} frames read): "
        "frames kept in decoding order, times strictly increasing; `fps` overrides (times = frame index / fps)"
    )
