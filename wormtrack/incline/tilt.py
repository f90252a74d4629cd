"""The tilt test: the board is raised slowly until the robot slips; ``μs = tan θ*``.

At the critical angle θ*, ``m g sin θ* = μs m g cos θ*`` (Ge et al. 2019, eqs. 10-12).
The board angle comes from the board's top edge in every frame (or from an angle log,
cross-checked against the video); the slip onset from the robot's motion along the
board (:func:`find_slip_onset`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.incline._common import (
    camera_problem,
    check_type,
    load_lens,
    numbers,
    opt,
    problems,
    robust_sigma,
    save_result,
    settings_of,
    target_arrays,
    track,
    undistort,
)
from wormtrack.incline.board import load_angle_log, measure_board_angles
from wormtrack.lens import CameraModel
from wormtrack.schema import ANGLE_LOG_COLUMNS, FRAME, TIME, TRIAL_COLUMNS, displacement_column, require_columns, tilt_columns

__all__ = [
    "MIN_PLAUSIBLE_SLIP_DEG",
    "SlipOnset",
    "find_slip_onset",
    "TiltConfig",
    "TiltResult",
    "analyze_tilt",
    "TrialSummary",
    "summarize_trials",
    "save_tilt",
]


MIN_PLAUSIBLE_SLIP_DEG = 2.0
"""Below this board angle a "slip" is a fault (a knock, a tracking error), not friction:
μs < 0.035 is far below any material pair a crawling robot's casings meet."""


@dataclass(frozen=True)
class SlipOnset:
    """When an object at rest starts to move (see :func:`find_slip_onset`).

    Attributes
    ----------
    slipped : bool
    t_s : float
        Onset time (sub-frame, from a hinge fit); NaN when it never slipped.
    uncertainty_s : float
        Standard error of ``t_s`` (hinge fit and frame quantisation).
    index : int
        First sample of the sustained departure (-1 without one).
    noise : float
        Noise of the position at rest (same units as the input).
    threshold : float
        Departure that counts as motion.
    moving_at_end : bool
        Without a slip: the last samples leave the rest level, too few of them to
        tell a slip from a fault (the clip ends as the object starts to move).
    """

    slipped: bool
    t_s: float
    uncertainty_s: float
    index: int
    noise: float
    threshold: float
    moving_at_end: bool = False


def find_slip_onset(
    t_s: np.ndarray,
    s: np.ndarray,
    *,
    k_sigma: float = 6.0,
    min_departure: float = 0.0,
    sustain: int = 5,
    baseline_window: int = 30,
    persist: bool = True,
) -> SlipOnset:
    """First sustained departure of a position from rest, and its sub-frame time.

    ``s`` is the position along the direction of expected motion (downhill positive).
    The noise σ comes from the frame-to-frame differences (robust, so a short slip at
    the end does not inflate it). Motion starts at the first sample where ``s`` exceeds
    the median of the preceding ``baseline_window`` samples by ``max(k_sigma σ,
    min_departure)``, stays beyond it for ``sustain`` samples and, with ``persist``,
    never comes back to rest afterwards (within half that departure of the baseline):
    an object that slips keeps sliding or stays where it stopped, while a tracking
    fault of a few frames, or a knock, returns. A clip that ends fewer than
    ``sustain`` samples after the departure (a low frame rate, a recording stopped
    once the robot slid) still shows a slip if the last samples, at least three,
    rise steadily to ten times the threshold; fewer, or less, is ``moving_at_end``
    rather than a slip or its absence. The onset time is then refined by
    fitting ``s = b + c (t - t0)²`` for ``t > t0`` (an object that breaks away under
    constant force accelerates uniformly) on a grid of ``t0``.

    Its uncertainty covers the hinge fit, the frame quantisation and every sample
    where the onset could be: from the last sample still at rest (within ``2 σ`` of
    the baseline) to the first sample of the sustained departure.

    Parameters
    ----------
    t_s, s : array_like
        Times (s) and positions (any unit); NaN samples are skipped.
    k_sigma : float
        Departure that counts as motion, in units of the noise σ.
    min_departure : float
        Smallest departure that counts as motion (units of ``s``).
    sustain : int
        Samples the departure must last.
    baseline_window : int
        Samples of the running baseline before each candidate.
    persist : bool
        Reject a departure after which the position returns to rest.

    Returns
    -------
    SlipOnset
    """
    t = np.asarray(t_s, float)
    s = np.asarray(s, float)
    good = np.isfinite(t) & np.isfinite(s)
    t, s = t[good], s[good]
    n = len(s)
    if n < 2 * sustain + 3:
        raise InputError(f"too few samples ({n}) to look for a slip onset")
    sigma = robust_sigma(np.diff(s)) / math.sqrt(2)
    if not np.isfinite(sigma) or sigma == 0:
        sigma = max(1e-9, float(np.std(np.diff(s))) / math.sqrt(2))
    threshold = max(k_sigma * sigma, min_departure)
    # Running baseline: the median of the preceding samples (slow drift is tolerated).
    index = -1
    for i in range(3, n - 2):
        ref = float(np.median(s[max(0, i - baseline_window) : i]))
        tail = s[i : i + sustain] - ref
        if not (tail[0] > threshold and np.all(tail > threshold) and tail[-1] > tail[0]):
            continue
        if len(tail) < sustain and not (np.all(np.diff(tail) > 0) and tail[-1] > 10 * threshold):
            continue  # the clip ends too soon after it to call it a slip
        if persist and np.any(s[i + sustain :] - ref < 0.5 * threshold):
            continue
        index = i
        break
    if index < 0:
        ref = float(np.median(s[max(0, n - 1 - baseline_window) : n - 1]))
        return SlipOnset(False, math.nan, math.nan, -1, sigma, threshold, moving_at_end=bool(s[-1] - ref > threshold))
    dt = float(np.median(np.diff(t)))
    lo = max(0, index - baseline_window)
    ref = float(np.median(s[lo:index]))
    # Fit window: the rest before the departure and the start of the motion, up to
    # where the object has moved by ~20 thresholds (the quadratic holds early on).
    hi = index
    while hi < n - 1 and s[hi] - ref < 20 * threshold and hi - index < 4 * baseline_window:
        hi += 1
    tw, sw = t[lo : hi + 1], s[lo : hi + 1]
    grid = np.arange(t[max(lo, index - baseline_window // 2)], t[index] + 1e-12, dt / 20.0)
    sse = np.empty(len(grid))
    for g, t0 in enumerate(grid):
        x = np.clip(tw - t0, 0, None) ** 2
        design = np.column_stack([np.ones_like(x), x])
        coef, *_ = np.linalg.lstsq(design, sw, rcond=None)
        r = sw - design @ coef
        sse[g] = float(r @ r)
    best = int(np.argmin(sse))
    t0 = float(grid[best])
    dof = max(len(sw) - 3, 1)
    scale = max(sigma**2, sse[best] / dof)
    inside = grid[sse <= sse[best] + scale]
    u_fit = 0.5 * float(inside.max() - inside.min()) if len(inside) > 1 else dt / 20.0
    uncertainty = math.hypot(u_fit, dt / math.sqrt(12.0))
    # Where the onset could be: after the last sample still on the fitted rest level.
    x_best = np.clip(tw - t0, 0, None) ** 2
    design = np.column_stack([np.ones_like(x_best), x_best])
    (rest_level, _), *_ = np.linalg.lstsq(design, sw, rcond=None)
    band = 2.0 * max(sigma, math.sqrt(sse[best] / dof))
    at_rest = np.flatnonzero(s[lo:index] - rest_level <= band)
    t_rest = float(t[lo + at_rest[-1]]) if at_rest.size else float(t[lo])
    uncertainty = max(uncertainty, t0 - t_rest, float(t[index]) - t0)
    return SlipOnset(True, t0, uncertainty, int(index), sigma, threshold)


@dataclass(frozen=True)
class TiltConfig:
    """Settings of :func:`analyze_tilt`.

    Parameters
    ----------
    angle_log : path-like or DataFrame, optional
        CSV ``t_s,angle_deg``, MCAP (with ``angle_topic``, ``angle_field``) or a frame
        with those columns. Times on the video's clock plus ``angle_log_offset_s``.
    angle_topic, angle_field : str, optional
        MCAP channel and numeric field of the angle (see :func:`load_angle_log`).
    angle_log_offset_s : float
        Log time of the video's first frame, seconds.
    color : str
        Colour of the robot's targets (see :class:`wormtrack.track.TrackConfig`): its
        two yellow casings by default.
    n_targets : int
        Targets of that colour on the robot.
    fps : float, optional
        Frame-rate override (slow motion).
    px_per_m : float, optional
        Scale, for a displacement in metres (the result does not depend on it).
    start_s, end_s : float, optional
        Time span analysed.
    roi : (x, y, w, h), optional
        Track only inside this rectangle.
    k_sigma, min_departure_px, sustain_frames :
        Slip detection (see :func:`find_slip_onset`): departure in noise σ, smallest
        departure (pixels), frames it must last.
    angle_window_s : float, optional
        Half-width of the local fit of the angle around the onset (default: 15 frames).
    log_tolerance_deg : float
        Median difference between the log and the video angle beyond which a warning
        says they disagree.
    camera : path-like or wormtrack.lens.CameraModel, optional
        The lens (``camera.json`` from ``wormtrack calibrate camera``): the tracked
        points and the board's edge points are undistorted before anything is
        measured (the frames are not).
    """

    angle_log: str | os.PathLike | pd.DataFrame | None = None
    angle_topic: str | None = None
    angle_field: str | None = None
    angle_log_offset_s: float = 0.0
    color: str = "yellow"
    n_targets: int = 2
    fps: float | None = None
    px_per_m: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    roi: tuple[int, int, int, int] | None = None
    k_sigma: float = 6.0
    min_departure_px: float = 1.0
    sustain_frames: int = 5
    angle_window_s: float | None = None
    log_tolerance_deg: float = 1.0
    camera: str | os.PathLike | CameraModel | None = None

    def __post_init__(self) -> None:
        log = self.angle_log
        check_all(
            [
                None if log is None or isinstance(log, pd.DataFrame) or Path(log).exists() else f"angle log not found: {log}",
                camera_problem(self.camera),
            ]
            + problems("integer >= 1", {"n_targets": self.n_targets, "sustain_frames": self.sustain_frames})
            + problems("positive", {"fps": self.fps, "px_per_m": self.px_per_m, "angle_window_s": self.angle_window_s}, optional=True)
            + problems("positive", {"k_sigma": self.k_sigma})
            + problems(">= 0", {"min_departure_px": self.min_departure_px})
            + problems("number", {"angle_log_offset_s": self.angle_log_offset_s}),
            context="tilt test",
        )


@dataclass(frozen=True)
class TiltResult:
    """Outcome of a tilt test (see :func:`analyze_tilt`).

    Attributes
    ----------
    video : str
    slipped : bool
        Whether the robot slipped within the video.
    theta_star_deg, theta_star_uncertainty_deg : float
        Critical angle and its standard error (NaN without slip).
    mu_s, mu_s_uncertainty : float
        ``tan θ*`` and its standard error (NaN without slip).
    max_angle_deg : float
        Largest board angle reached before the slip (the whole video without slip).
    mu_s_lower_bound : float
        ``tan(max_angle_deg)`` when the robot did not slip (μs is larger), else NaN.
    onset_t_s, onset_uncertainty_s : float
        Slip onset time.
    angle_rate_deg_s : float
        Rate at which the board turned at the onset (sets the time-resolution part of
        the uncertainty).
    angle_source : str
        ``"video"`` or the angle log's file name.
    angle_log_check_deg : float
        Median |video angle - log angle| when a log was given (NaN otherwise).
    noise : float
        Noise of the displacement at rest (units of ``units``).
    units : str
        Unit of the displacement: ``"m"`` with a scale, else ``"px"``.
    series : DataFrame
        ``frame, t_s, angle_deg, angle_video_deg, displacement`` (+ ``_m`` or ``_px``) per frame.
    settings : dict
        The settings used (:class:`TiltConfig`'s fields) and the hinge ``pivot_px``.
    status : {"slipped", "no slip", "failed"}
        ``"failed"``: what was found is not a slip (see ``failure_reason``); θ* and μs
        are NaN.
    failure_reason : str
        Why the test failed (empty otherwise).
    level_deg, level_source : float, str
        Image angle taken as level (the still board at the start, else 0) and where
        it came from.
    board_start_t_s : float
        When the board started to rise (NaN when it did not, or from the first frame).
    tracking_faults : tuple of dict
        Frames excluded as one-frame tracking faults: ``frame, t_s, what``.
    """

    video: str
    slipped: bool
    theta_star_deg: float
    theta_star_uncertainty_deg: float
    mu_s: float
    mu_s_uncertainty: float
    max_angle_deg: float
    mu_s_lower_bound: float
    onset_t_s: float
    onset_uncertainty_s: float
    angle_rate_deg_s: float
    angle_source: str
    angle_log_check_deg: float
    noise: float
    units: str
    series: pd.DataFrame = field(repr=False, compare=False)
    settings: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    status: Literal["slipped", "no slip", "failed"] = "slipped"
    failure_reason: str = ""
    level_deg: float = 0.0
    level_source: str = "image horizontal"
    board_start_t_s: float = math.nan
    tracking_faults: tuple[dict[str, Any], ...] = field(default=(), compare=False)

    @property
    def message(self) -> str:
        faults = f" ({_fault_note(self.tracking_faults)})" if self.tracking_faults else ""
        if self.status == "failed":
            return f"tilt test failed: {self.failure_reason}; no μs{faults}"
        if self.slipped:
            return (
                f"slipped at θ* = {self.theta_star_deg:.2f} ± {self.theta_star_uncertainty_deg:.2f}°: "
                f"μs = {self.mu_s:.4f} ± {self.mu_s_uncertainty:.4f}{faults}"
            )
        return f"no slip up to {self.max_angle_deg:.2f}°: μs > {self.mu_s_lower_bound:.3f}{faults}"

    def to_dict(self) -> dict[str, Any]:
        names = "theta_star_deg theta_star_uncertainty_deg mu_s mu_s_uncertainty max_angle_deg mu_s_lower_bound"
        return (
            {"video": self.video, "status": self.status, "slipped": bool(self.slipped),
             "failure_reason": self.failure_reason or None}
            | numbers(self, names + " onset_t_s onset_uncertainty_s angle_rate_deg_s")
            | {"angle_source": self.angle_source, "angle_log_check_deg": opt(self.angle_log_check_deg)}
            | {"level_deg": opt(self.level_deg), "level_source": self.level_source,
               "board_start_t_s": opt(self.board_start_t_s), "tracking_faults": list(self.tracking_faults)}
            | {"displacement_noise": opt(self.noise), "displacement_units": self.units, "message": self.message}
        )

    def plot(self, ax=None):
        """The board angle and the displacement against time (:func:`wormtrack.plots.plot_tilt`).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Draw the angle on it (the displacement on a twin axis).
        """
        from wormtrack.plots import plot_tilt

        return plot_tilt(self, ax=ax)


def analyze_tilt(video_path: str | os.PathLike, config: TiltConfig | None = None) -> TiltResult:
    """Static friction from a tilt-test video: θ* at the slip onset and μs = tan θ*.

    1. The colour targets (the robot's casings) are tracked
       (:func:`wormtrack.track.track_targets`). A tracked position that leaves its
       neighbours for one or two frames and comes back (a flash, an object passing
       the casing) is a tracking fault: excluded, warned about and listed in
       ``tracking_faults``; likewise a one-frame jump of the board angle.
    2. The board's top edge is measured in every frame (:func:`measure_board_angles`,
       the robot's position telling which edge is the board's); or the angle comes
       from ``angle_log``, interpolated at the frame times and cross-checked against
       the video angle (a warning when they differ by more than
       ``log_tolerance_deg`` in median). The board starts level: its image angle
       while it is still at the start is the zero of the video angle (a rolled
       camera sees the level board turned by its roll), and the frame where it
       starts to turn away from it is ``board_start_t_s``.
    3. Each target's position is projected on the board's downhill direction,
       relative to the board's hinge (the common point of all the edges), so that the
       board's rotation does not count as motion; the targets' displacements are
       averaged. With a lens model (``camera``) the positions and the edges are
       undistorted first.
    4. The slip onset (:func:`find_slip_onset`): a departure from rest downhill,
       sustained for ``sustain_frames`` and never returning to rest, gives the time
       t0; θ* is the board angle at t0 from a local straight-line fit of angle
       against time.
    5. An onset before the board starts to rise, or at a board angle below
       :data:`MIN_PLAUSIBLE_SLIP_DEG`, is not a slip (a knock, a fault): the result has
       ``status = "failed"`` with ``failure_reason``, and no θ* or μs.

    Uncertainty: ``u(θ*)² = u_fit(θ at t0)² + (dθ/dt · u(t0))² + u_edge²``: the
    standard error of the local angle fit, the angle the board turns within the
    onset's time uncertainty (which covers the hinge fit, a frame period / √12 and
    every frame the onset could be in), and one frame's edge-fit error (shared by
    neighbouring frames, so not averaged away; video angle only);
    ``u(μs) = u(θ*) / cos² θ*``. Not included: perspective (the image angle of the
    edge, less the level's, is taken as the board angle).

    Parameters
    ----------
    video_path : path-like
        The tilt-test video.
    config : TiltConfig, optional
        The settings (default ``TiltConfig()``: two yellow casings, the video angle).

    Returns
    -------
    TiltResult
        ``status``: ``"slipped"`` (θ*, μs), ``"no slip"`` (``slipped=False`` and
        ``mu_s_lower_bound``) or ``"failed"`` (``failure_reason``, no μs).

    Raises
    ------
    InputError, VideoError
        Bad arguments, unreadable video or log, no target or no board edge found.

    References
    ----------
    Ge et al. (2019), eqs. (10)-(12): ``μs = tan θ*``.

    Examples
    --------
    >>> result = analyze_tilt("tilt.mp4", TiltConfig(color="yellow"))  # doctest: +SKIP
    >>> result.message
    'slipped at θ* = 29.87 ± 0.05°: μs = 0.574 ± 0.001'
    """
    config = TiltConfig() if config is None else config
    check_type(config, TiltConfig, "analyze_tilt")
    check_all([None if Path(video_path).exists() else f"video not found: {video_path}"], context="tilt test")
    settings = settings_of(config)
    log, source = _angle_log(config)
    name = Path(video_path).name
    camera = load_lens(config.camera, video_path)
    frames, t, xs, ys, faults = _positions(video_path, config)
    lines, signed = _board_angles(video_path, config, frames, t, xs, ys, faults, camera)
    faults.sort(key=lambda f: (f["frame"], f["what"]))
    if faults:
        warnings.warn(f"{name}: {_fault_note(faults)}", stacklevel=2)
    xs, ys = undistort(camera, xs, ys)
    level = _level_reference(t, signed, config.sustain_frames)
    if log is None and level["level_source"].startswith("image horizontal"):
        warnings.warn(f"{name}: the board is not seen still and level at the start: its angle is taken from the image "
                      "horizontal, off by the camera's roll (start the recording before the board rises, or give `angle_log`)",
                      stacklevel=2)
    video_angle = np.abs(signed - level["level_deg"])
    if log is not None:
        angle, check = _logged_angle(log, source, config, t, video_angle, name)
    else:
        angle, check = video_angle, math.nan
    s, pivot = _displacement(lines, signed, level["level_deg"], xs, ys, name, config.color)
    usable = np.isfinite(s) & np.isfinite(angle)
    if usable.sum() < 2 * config.sustain_frames + 3:
        raise InputError(f"{name}: too few frames with both the target and the board angle")
    onset = find_slip_onset(
        t[usable], s[usable], k_sigma=config.k_sigma, min_departure=config.min_departure_px, sustain=config.sustain_frames
    )
    found = _critical_angle(onset, t, angle, lines, level["board_start_t_s"], config, log is None)
    units = "m" if config.px_per_m else "px"
    scale = float(config.px_per_m) if config.px_per_m else 1.0
    series = pd.DataFrame(
        {
            FRAME: frames,
            TIME: t,
            "angle_deg": angle,
            "angle_video_deg": video_angle,
            displacement_column(units): s / scale,
        }
    )
    settings |= {"pivot_px": pivot.tolist()}
    status = found["status"]
    return TiltResult(
        video=str(video_path),
        slipped=status == "slipped",
        theta_star_deg=found["theta"],
        theta_star_uncertainty_deg=found["u_theta"],
        mu_s=found["mu"],
        mu_s_uncertainty=found["u_mu"],
        max_angle_deg=found["max_angle"],
        mu_s_lower_bound=found["lower"],
        onset_t_s=onset.t_s if status != "no slip" else math.nan,
        onset_uncertainty_s=onset.uncertainty_s if status != "no slip" else math.nan,
        angle_rate_deg_s=found["rate"],
        angle_source=source,
        angle_log_check_deg=check,
        noise=onset.noise / scale,
        units=units,
        series=series,
        settings=settings,
        status=status,
        failure_reason=found["failure"] or "",
        level_deg=level["level_deg"],
        level_source=level["level_source"],
        board_start_t_s=level["board_start_t_s"],
        tracking_faults=tuple(faults),
    )


def _angle_log(config: TiltConfig) -> tuple[pd.DataFrame | None, str]:
    """The angle log of the settings (None without one) and the angle's source name."""
    angle_log = config.angle_log
    if angle_log is None:
        return None, "video"
    if isinstance(angle_log, pd.DataFrame):
        require_columns(angle_log, ANGLE_LOG_COLUMNS, context="angle log")
        return angle_log[list(ANGLE_LOG_COLUMNS)].astype(float).sort_values(TIME), "angle log"
    return load_angle_log(angle_log, topic=config.angle_topic, field=config.angle_field), Path(angle_log).name


def _positions(video_path, config: TiltConfig):
    """Tracked target positions (recorded pixels) with one-frame tracking faults set to NaN.

    Returns ``frames, t_s, xs, ys, faults``: ``xs``, ``ys`` are ``(n_frames,
    n_targets)``; ``faults`` lists each excluded sample (``frame, t_s, what``).
    """
    tracks = track(
        video_path, color=config.color, n_targets=config.n_targets, fps=config.fps,
        start_s=config.start_s, end_s=config.end_s, roi=config.roi,
    )
    frames, t, targets, xs, ys = target_arrays(tracks)
    faults: list[dict[str, Any]] = []
    for k, target in enumerate(targets):
        spikes = _one_frame_spikes(xs[:, k], floor=2.0) | _one_frame_spikes(ys[:, k], floor=2.0)
        for i in np.flatnonzero(spikes):
            faults.append({"frame": int(frames[i]), "t_s": float(t[i]), "what": f"target {target} position"})
        xs[spikes, k] = np.nan
        ys[spikes, k] = np.nan
    return frames, t, xs, ys, faults


def _board_angles(video_path, config: TiltConfig, frames, t, xs, ys, faults: list, camera) -> tuple[pd.DataFrame, np.ndarray]:
    """The board edge in every tracked frame (one-frame jumps of its angle added to ``faults``).

    Returns the edges (:func:`measure_board_angles`, by frame, a jump's row set to
    NaN) and the signed image angles.
    """
    # The robot's lowest point rests on the board: the hint for which edge is the board.
    hints = {}
    for frame_index, x_row, y_row in zip(frames, xs, ys):
        if np.isfinite(x_row).any():
            hints[int(frame_index)] = (float(np.nanmean(x_row)), float(np.nanmean(y_row)))
    lines = measure_board_angles(video_path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, near_px=hints, camera=camera)
    lines = lines.set_index(FRAME).reindex(frames)
    signed = lines["angle_deg"].to_numpy(float)
    angle_spikes = _one_frame_spikes(signed, floor=0.3)
    for i in np.flatnonzero(angle_spikes):
        faults.append({"frame": int(frames[i]), "t_s": float(t[i]), "what": "board angle"})
    signed = np.where(angle_spikes, np.nan, signed)
    lines.loc[lines.index[angle_spikes], ["angle_deg", "point_x_px", "point_y_px"]] = np.nan
    return lines, signed


def _logged_angle(log: pd.DataFrame, source: str, config: TiltConfig, t: np.ndarray, video_angle: np.ndarray, name: str):
    """The log's angle at the frame times and its median difference from the video's.

    Raises when the log covers less than 90 % of the video; warns when it differs by
    more than ``log_tolerance_deg``.
    """
    offset = config.angle_log_offset_s
    log_angle = np.interp(t + offset, log[TIME].to_numpy(), np.abs(log["angle_deg"].to_numpy()), left=np.nan, right=np.nan)
    covered = float(np.isfinite(log_angle).mean()) if len(t) else 0.0
    if covered < 0.9:
        # Outside the log there is no angle: a slip there could not be seen, and
        # "no slip up to X deg" would describe the log, not the test.
        raise InputError(
            f"{name}: the angle log ({source}) covers t = {log[TIME].iloc[0] - offset:.2f}-"
            f"{log[TIME].iloc[-1] - offset:.2f} s, {covered:.0%} of the video's {t[0]:.2f}-{t[-1]:.2f} s; "
            "give the whole log, its clock offset (`angle_log_offset_s`), or `start_s`/`end_s`"
        )
    check = math.nan
    both = np.isfinite(log_angle) & np.isfinite(video_angle)
    if both.sum() >= 3:
        check = float(np.median(np.abs(log_angle[both] - video_angle[both])))
        if check > config.log_tolerance_deg:
            warnings.warn(
                f"{name}: the angle log differs from the board angle measured in the video by "
                f"{check:.2f}° (median); check its clock offset and units",
                stacklevel=3,
            )
    return log_angle, check


def _displacement(lines: pd.DataFrame, signed: np.ndarray, level_deg: float, xs, ys, name: str, color: str):
    """Mean displacement of the targets along the board, downhill positive, in the board's own frame.

    Returns the displacement per frame (pixels) and the hinge it is measured from.
    """
    pivot = _pivot(lines.reset_index())
    a = np.radians(np.where(np.isfinite(signed), signed, np.nan))
    direction = np.stack([np.cos(a), -np.sin(a)], axis=1)
    # One downhill sense for the whole clip (the board starts level, where the sense
    # of a single frame is arbitrary): the side that goes down at the steepest angle.
    tilt_signed = signed - level_deg
    steepest = tilt_signed[int(np.nanargmax(np.abs(tilt_signed)))] if np.isfinite(tilt_signed).any() else 0.0
    downhill = -direction if steepest > 0 else direction
    if pivot is None:
        first = np.nonzero(np.isfinite(signed))[0]
        if len(first) == 0:
            raise InputError("no board edge found in any frame")
        row = lines.iloc[first[0]]
        pivot = np.array([row["point_x_px"], row["point_y_px"]])
    disp = []
    for k in range(xs.shape[1]):
        rel = np.stack([xs[:, k] - pivot[0], ys[:, k] - pivot[1]], axis=1)
        s_k = np.einsum("ij,ij->i", rel, downhill)
        first = np.nonzero(np.isfinite(s_k))[0]
        if len(first) < max(10, 0.2 * len(s_k)):
            continue  # a target barely seen (e.g. n_targets larger than the robot's casings)
        disp.append(s_k - np.nanmedian(s_k[first[: max(5, min(len(first), 15))]]))
    if not disp:
        raise InputError(f"{name}: the {color} target is seen in too few frames")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanmean(np.vstack(disp), axis=0)
    return s, pivot


def _critical_angle(onset: SlipOnset, t, angle, lines: pd.DataFrame, board_start: float, config: TiltConfig, video_angle: bool) -> dict[str, Any]:
    """θ*, μs and their errors at the onset, or the bound without a slip, or why it failed.

    Returns ``status, theta, u_theta, mu, u_mu, max_angle, lower, rate, failure``.
    """
    dt = float(np.median(np.diff(t)))
    window = config.angle_window_s if config.angle_window_s is not None else 15 * dt
    failure = None
    theta = u_theta = rate = math.nan
    if onset.slipped:
        fit_mask = np.isfinite(angle) & (t <= onset.t_s + window)
        theta, u_fit, rate = _local_linear(t[fit_mask], angle[fit_mask], onset.t_s, window)
        if not np.isfinite(u_fit):
            u_fit = 0.0
        u_theta = math.hypot(u_fit, (rate if np.isfinite(rate) else 0.0) * onset.uncertainty_s)
        if video_angle:
            # Averaging neighbouring frames beats down the random part of the edge fit,
            # not what the frames share (same pixels, same edge): keep one frame's error.
            near = np.abs(t - onset.t_s) <= window
            per_frame = lines["angle_uncertainty_deg"].to_numpy(float)[near]
            if np.isfinite(per_frame).any():
                u_theta = math.hypot(u_theta, float(np.nanmedian(per_frame)))
        if math.isfinite(board_start) and onset.t_s < board_start:
            failure = (f"the robot moved along the board at t = {onset.t_s:.2f} s, before the board started to rise "
                       f"(t = {board_start:.2f} s): a knock or a tracking fault, not a slip")
        elif theta < MIN_PLAUSIBLE_SLIP_DEG:
            failure = (f"the motion found at t = {onset.t_s:.2f} s is at a board angle of {theta:.2f}° "
                       f"(below {MIN_PLAUSIBLE_SLIP_DEG:.0f}°): not a plausible slip")
    if onset.moving_at_end:
        failure = ("the robot starts to move in the last frames of the clip, too few of them to tell a slip from a "
                   "tracking fault: record until it has slid")
    if onset.slipped and failure is None:
        before = angle[t <= onset.t_s]
        max_angle = float(np.nanmax(before)) if np.any(np.isfinite(before)) else theta
        return {"status": "slipped", "theta": theta, "u_theta": u_theta, "mu": math.tan(math.radians(theta)),
                "u_mu": math.radians(u_theta) / math.cos(math.radians(theta)) ** 2, "max_angle": max_angle,
                "lower": math.nan, "rate": rate, "failure": None}
    # The largest angle reached, smoothed over a few frames so one noisy frame does
    # not set the bound.
    smooth = pd.Series(angle).rolling(5, center=True, min_periods=1).median().to_numpy()
    max_angle = float(np.nanmax(smooth))
    return {"status": "no slip" if failure is None else "failed", "theta": math.nan, "u_theta": math.nan, "mu": math.nan,
            "u_mu": math.nan, "max_angle": max_angle,
            "lower": math.tan(math.radians(max_angle)) if failure is None else math.nan,
            "rate": rate if failure is not None else math.nan, "failure": failure}


def _pivot(lines: pd.DataFrame) -> np.ndarray | None:
    """Least-squares common point of the board edges of all frames (the hinge)."""
    ok = lines.dropna(subset=["angle_deg"])
    if len(ok) < 3 or float(ok["angle_deg"].max() - ok["angle_deg"].min()) < 1.0:
        return None
    a = np.radians(ok["angle_deg"].to_numpy())
    n = np.column_stack([np.sin(a), np.cos(a)])  # normal of direction (cos a, -sin a)
    p = ok[["point_x_px", "point_y_px"]].to_numpy()
    lhs = np.einsum("ki,kj->ij", n, n)
    rhs = np.einsum("ki,kj,kj->i", n, n, p)
    if np.linalg.cond(lhs) > 1e8:
        return None
    return np.linalg.solve(lhs, rhs)


def _local_linear(t: np.ndarray, y: np.ndarray, t0: float, half_window_s: float) -> tuple[float, float, float]:
    """Value at t0, its standard error, and slope of a local straight-line fit."""
    good = np.isfinite(y) & (np.abs(t - t0) <= half_window_s)
    if good.sum() < 3:
        order = np.argsort(np.abs(t - t0))
        good = np.zeros_like(good)
        good[order[: max(3, min(len(t), 5))]] = True
        good &= np.isfinite(y)
    tt, yy = t[good] - t0, y[good]
    if len(tt) < 2:
        return (float(yy[0]) if len(yy) else math.nan), math.nan, math.nan
    design = np.column_stack([np.ones_like(tt), tt])
    coef, *_ = np.linalg.lstsq(design, yy, rcond=None)
    r = yy - design @ coef
    dof = max(len(tt) - 2, 1)
    var = float(r @ r) / dof
    cov = var * np.linalg.pinv(design.T @ design)
    return float(coef[0]), math.sqrt(max(cov[0, 0], 0.0)), float(coef[1])


def _one_frame_spikes(values: np.ndarray, *, floor: float, k_sigma: float = 10.0) -> np.ndarray:
    """Samples (at most two in a row) that jump away from both neighbours and back.

    A tracked position cannot leave its neighbours for one frame and return: the
    running median of five samples passes through any steady or accelerating motion
    (a monotone run is its own median) and steps, but not through such a spike. A
    departure from it beyond ``max(k_sigma σ, floor)``, σ the frame-to-frame noise,
    is a tracking fault.
    """
    v = np.asarray(values, float)
    finite = np.isfinite(v)
    spikes = np.zeros(v.shape, bool)
    if finite.sum() < 7:
        return spikes
    idx = np.flatnonzero(finite)
    w = v[idx]
    # The first and last two samples have no neighbours on one side: never judged.
    median = pd.Series(w).rolling(5, center=True, min_periods=5).median().to_numpy()
    sigma = robust_sigma(np.diff(w)) / math.sqrt(2)
    limit = max(k_sigma * sigma if np.isfinite(sigma) else 0.0, floor)
    with np.errstate(invalid="ignore"):
        spikes[idx] = np.abs(w - median) > limit
    return spikes


def _fault_note(faults: Sequence[Mapping[str, Any]]) -> str:
    frames = sorted({f["frame"] for f in faults})
    shown = ", ".join(str(f) for f in frames[:8]) + (" ..." if len(frames) > 8 else "")
    return (f"{len(frames)} frame(s) with a one-frame jump of a tracked position or of the board angle "
            f"(frames {shown}): tracking faults, excluded")


def _level_reference(t: np.ndarray, signed_deg: np.ndarray, sustain: int) -> dict[str, Any]:
    """The image angle of the level board, and when the board starts to rise.

    A tilt test starts from a level board: its image angle while it is still at the
    start is the level (a rolled camera sees it turned by the roll). The board starts
    to rise at the first frame from which the angle stays more than ``max(0.3°, 6 σ)``
    from that level for ``sustain`` frames (σ: the frame-to-frame noise of the angle).
    A board already moving in the first frames gives no level: the image horizontal
    is used, ``level_source`` says so.
    """
    finite = np.flatnonzero(np.isfinite(signed_deg))
    record = {"level_deg": 0.0, "level_source": "image horizontal (no still board at the start)",
              "board_start_t_s": math.nan}
    if finite.size < 2 * sustain + 10:
        return record
    a, tt = signed_deg[finite], t[finite]
    sigma = robust_sigma(np.diff(a)) / math.sqrt(2)
    limit = max(0.3, 6.0 * sigma if np.isfinite(sigma) else 0.0)
    first = float(np.median(a[:5]))
    start = None
    for i in range(len(a) - sustain + 1):
        if np.all(np.abs(a[i : i + sustain] - first) > limit):
            start = i
            break
    if start is None:
        record["level_deg"] = float(np.median(a))
        record["level_source"] = "the board's angle (it never moved)"
        return record
    # A few still frames are enough (the angle's noise is hundredths of a degree),
    # while the image horizontal is off by the camera's roll: 0.9 deg on a 15 fps
    # clip held level for 0.5 s (7 frames) with the camera rolled by 1 deg.
    if start >= 3:
        record["level_deg"] = float(np.median(a[:start]))
        record["level_source"] = f"the board's angle while still at the start ({tt[start - 1] - tt[0]:.2f} s)"
    record["board_start_t_s"] = float(tt[start])
    return record


@dataclass(frozen=True)
class TrialSummary:
    """Mean ± standard deviation of several tilt trials (see :func:`summarize_trials`).

    Attributes
    ----------
    n_trials, n_slipped : int
        Trials summarised, and how many of them slipped.
    theta_star_mean_deg, theta_star_std_deg : float
        Mean and sample standard deviation of θ* over the trials that slipped.
    mu_s_mean, mu_s_std : float
        The same of μs.
    mu_s_lower_bound : float
        The largest lower bound of the trials that did not slip (NaN without one).
    trials : DataFrame
        One row per trial (:data:`wormtrack.schema.TRIAL_COLUMNS`).
    """

    n_trials: int
    n_slipped: int
    theta_star_mean_deg: float
    theta_star_std_deg: float
    mu_s_mean: float
    mu_s_std: float
    mu_s_lower_bound: float
    trials: pd.DataFrame = field(repr=False, compare=False)

    @property
    def message(self) -> str:
        parts = []
        if self.n_slipped:
            parts.append(
                f"{self.n_slipped} of {self.n_trials} trials slipped: θ* = {self.theta_star_mean_deg:.2f} ± "
                f"{self.theta_star_std_deg:.2f}°, μs = {self.mu_s_mean:.3f} ± {self.mu_s_std:.3f} (mean ± std)"
            )
        if self.n_slipped < self.n_trials:
            parts.append(f"{self.n_trials - self.n_slipped} did not slip (μs > {self.mu_s_lower_bound:.3f})")
        return "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return (
            {"n_trials": self.n_trials, "n_slipped": self.n_slipped}
            | numbers(self, "theta_star_mean_deg theta_star_std_deg mu_s_mean mu_s_std mu_s_lower_bound")
            | {"message": self.message, "trials": self.trials.to_dict(orient="records")}
        )


def summarize_trials(results: Sequence[TiltResult]) -> TrialSummary:
    """Mean ± sample standard deviation of θ* and μs over tilt trials.

    Trials without slip do not enter the mean; the largest of their lower bounds is
    reported as ``mu_s_lower_bound`` (every trial says μs exceeds its own bound).
    Failed trials (``status == "failed"``) enter neither. One trial gives a standard
    deviation of NaN.

    Parameters
    ----------
    results : sequence of TiltResult
        The trials (at least one).

    Returns
    -------
    TrialSummary
    """
    if not results:
        raise InputError("summarize_trials needs at least one tilt result")
    rows = [{column: getattr(r, column) for column in TRIAL_COLUMNS} | {"slipped": bool(r.slipped)} for r in results]
    table = pd.DataFrame(rows, columns=list(TRIAL_COLUMNS))
    slipped = table[table["slipped"]]
    n = len(slipped)
    std = (lambda col: float(slipped[col].std(ddof=1)) if n > 1 else math.nan)
    not_slipped = [r.mu_s_lower_bound for r in results if not r.slipped and r.status != "failed"]
    return TrialSummary(
        n_trials=len(results),
        n_slipped=n,
        theta_star_mean_deg=float(slipped["theta_star_deg"].mean()) if n else math.nan,
        theta_star_std_deg=std("theta_star_deg"),
        mu_s_mean=float(slipped["mu_s"].mean()) if n else math.nan,
        mu_s_std=std("mu_s"),
        mu_s_lower_bound=max(not_slipped) if not_slipped else math.nan,
        trials=table,
    )


def save_tilt(result: TiltResult, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``tilt.json``, ``tilt.csv`` and ``tilt.png`` into ``out_dir``.

    Parameters
    ----------
    result : TiltResult
        The tilt test.
    out_dir : path-like
        The folder (made when missing).

    Returns
    -------
    dict
        The paths written, by kind (``json``, ``csv``, ``png``).
    """
    from wormtrack.plots import plot_tilt

    inputs = {"video": result.video}
    if result.angle_source not in ("video", "angle log"):
        log = result.settings.get("angle_log")
        if log:
            inputs["angle_log"] = log
    return save_result(result, out_dir, "tilt", result.series[list(tilt_columns(result.units))], plot_tilt, inputs)
