"""The tables wormtrack reads and writes: their columns, one name per quantity.

Every stage that makes a table takes its columns from here and every stage that
reads one checks them with :func:`require_columns`, so a quantity has one name from
the simulator through the analysis to the fit (the back casing's position is
``back_x_m`` wherever it appears) and a file of the wrong kind is refused in one
line that names what it lacks.

Units are in the names: ``_s`` seconds, ``_m`` metres, ``_px`` pixels, ``_kpa``
kilopascals, ``_n`` newtons, ``_deg`` degrees. Positions along the travel axis are
displacements from the start, forward positive.
"""

from __future__ import annotations

from collections.abc import Iterable

import pandas as pd

from wormtrack.errors import InputError

__all__ = [
    "TIME",
    "FRAME",
    "ANCHORS",
    "position_column",
    "ok_column",
    "TRAJECTORY_COLUMNS",
    "POSITION_COLUMNS",
    "SIMULATION_COLUMNS",
    "TRACK_COLUMNS",
    "TRACK_FILE_COLUMNS",
    "CORNER_COLUMNS",
    "STRIDE_COLUMNS",
    "EVENT_COLUMNS",
    "PRESSURE_COLUMNS",
    "ANGLE_LOG_COLUMNS",
    "TRUTH_COLUMNS",
    "MANIFEST_COLUMNS",
    "MANIFEST_EXTRA_COLUMNS",
    "SCALE_COLUMNS",
    "ANCHOR_POSITION_COLUMNS",
    "ANCHOR_INTERVAL_COLUMNS",
    "CYCLE_COLUMNS",
    "ANCHOR_CYCLE_COLUMNS",
    "REST_COLUMNS",
    "FIT_SEGMENT_COLUMNS",
    "require_columns",
]

TIME = "t_s"
"""Time on the video's (or the simulation's) clock, seconds."""

FRAME = "frame"
"""Index of a video frame, from 0."""

ANCHORS = ("back", "front")
"""The robot's two anchors (casings; the simulator's blocks 1 and 2), back first."""


def position_column(anchor: str) -> str:
    """The column of an anchor's position along the travel axis: ``back_x_m``.

    Parameters
    ----------
    anchor : str
        An anchor's name (``"back"``, ``"front"``, ``"cm"`` for the centre of mass).
    """
    return f"{anchor}_x_m"


def ok_column(anchor: str) -> str:
    """The column saying whether an anchor was measured in a frame: ``back_ok``.

    Parameters
    ----------
    anchor : str
        An anchor's name.
    """
    return f"{anchor}_ok"


TRAJECTORY_COLUMNS = (FRAME, TIME, "back_x_m", "front_x_m", "cm_x_m", "back_ok", "front_ok")
"""``trajectory.csv`` of ``analyze``: each casing's position along the travel axis
(metres on the board plane), their midpoint, and whether each was measured."""

POSITION_COLUMNS = (TIME, "back_x_m", "front_x_m")
"""What the fit and the stride analysis need of any trajectory (measured or simulated)."""

SIMULATION_COLUMNS = (
    TIME, "back_x_m", "front_x_m", "back_v_m_s", "front_v_m_s", "cm_x_m",
    "back_friction_n", "front_friction_n", "actuator_force_n",
    "back_inflated", "front_inflated", "back_stuck", "front_stuck",
)
"""The simulator's time series (:meth:`wormtrack.simulate.SimResult.to_frame`): the
paper's blocks 1 and 2 are the back and front anchors."""

TRACK_COLUMNS = (FRAME, TIME, "target", "x_px", "y_px", "area_px", "ok", "score")
"""The one layout of tracking output, long: a row per frame and target. ``ok`` is 0
where the target was not measured (its position is then a prediction or NaN);
``score`` (0–1) is how well the detection matched."""

TRACK_FILE_COLUMNS = (FRAME, TIME, "target", "x_px", "y_px", "x_m", "y_m", "area_px", "ok", "score")
"""``tracks.csv`` of ``track``: :data:`TRACK_COLUMNS` with positions on the plane in metres."""

CORNER_COLUMNS = tuple(f"c{k}{axis}_px" for k in range(4) for axis in ("x", "y"))
"""A fiducial tag's four corners, in the tag's own order, beside :data:`TRACK_COLUMNS`."""

STRIDE_COLUMNS = (
    "stride", "direction", "t_start_s", "t_end_s", "period_s", "length_m", "speed_m_s",
    "protrusion_s", "stance_s", "back_slip_m", "front_slip_m",
)
"""``strides.csv``: one row per stride (``direction`` +1 forward, -1 backward)."""

EVENT_COLUMNS = (
    "event", "i_start", "i_end", "t_start_s", "t_end_s", "kind", "direction", "mover", "major",
    "back_start_m", "front_start_m", "back_end_m", "front_end_m", "onset_s", "settle_s",
)
"""The casings' strokes found by :func:`wormtrack.strides.detect_motion_events`."""

PRESSURE_COLUMNS = ("front_kpa", "central_kpa", "back_kpa")
"""Actuator pressures (gauge, kPa) beside :data:`TIME`."""

ANGLE_LOG_COLUMNS = (TIME, "angle_deg")
"""A board-angle log of a tilt test (an inclinometer's readings)."""

TRUTH_COLUMNS = (
    FRAME, TIME, "back_x_m", "front_x_m", "incline_deg", "back_left_px", "front_left_px",
    "back_occluded", "front_occluded",
)
"""``VIDEO_truth.csv`` of a rendered experiment: casing displacements from rest along
the travel axis (forward positive), the board angle, the image x of each casing's left
edge at mid-height, and whether the occluding hand overlaps each casing."""

MANIFEST_COLUMNS = ("video", "surface", "direction", "incline_deg", "repeat", "px_per_m", "marker_mm", "front_side", "notes")
"""A report manifest's columns, in the order ``wormtrack synth`` writes them."""

MANIFEST_EXTRA_COLUMNS = ("fps", "casing_length_mm", "marker_dict", "camera", "anchors", "anchor_names")
"""Optional manifest columns, read when present."""

SCALE_COLUMNS = ("px_per_m", "marker_mm", "casing_length_mm")
"""The manifest columns that give a video's scale."""

# --- anchors (any number of them: casings, feet, tags)

ANCHOR_POSITION_COLUMNS = (TIME, "anchor", "along_m", "across_m")
"""Anchor positions, long: a row per time and anchor, metres along the travel axis
(forward positive) and across it."""

ANCHOR_INTERVAL_COLUMNS = ("anchor", "interval", "state", "t_start_s", "t_end_s", "travel_m", "slip_m", "complete")
"""``anchors.csv``: each anchor's stance and swing intervals (``state``), the anchor's
net displacement over each, the largest excursion of a stance (its slip), and whether
the interval lies wholly inside the record."""

CYCLE_COLUMNS = ("cycle", "t_start_s", "t_end_s", "period_s", "length_m", "speed_m_s", "regular")
"""Gait cycles: the centre of the anchors' advance over each; ``regular`` when every
group of anchors swung once in it."""

ANCHOR_CYCLE_COLUMNS = ("cycle", "anchor", "duty_factor", "phase", "travel_m")
"""Per cycle and anchor: the fraction of the cycle in stance, the phase at which its
swing starts, its travel."""


# --- fit

REST_COLUMNS = ("first", "last", "t_first_s", "t_last_s", "back_x_m", "front_x_m", "n_valid")
"""The rests :func:`wormtrack.fit.find_rests` finds, one row each: first and last row
(inclusive), their times, both casings' positions over the rest and the frames with both."""

FIT_SEGMENT_COLUMNS = ("segment", "t_start_s", "t_end_s", "back_x0_m", "front_x0_m", "rms_m")
"""The segments a fit simulated (:attr:`wormtrack.fit.FitResult.segments`): span, the
fitted rest positions each starts from and its residual RMS."""


def require_columns(frame: pd.DataFrame, columns: Iterable[str], *, context: str) -> None:
    """Refuse a table that lacks any of ``columns``, naming every missing one.

    Parameters
    ----------
    frame : DataFrame
        The table read.
    columns : iterable of str
        The columns it must have.
    context : str
        What the table is, for the message (a file's path, "the angle log").

    Raises
    ------
    InputError
        ``"CONTEXT lacks the columns a, b (it has c, d)"``.
    """
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        have = ", ".join(map(str, frame.columns[:12])) + (", ..." if len(frame.columns) > 12 else "")
        noun = "column" if len(missing) == 1 else "columns"
        raise InputError(f"{context} lacks the {noun} {', '.join(missing)} (it has {have or 'no columns'})")


# --- incline

BOARD_ANGLE_COLUMNS = (FRAME, TIME, "angle_deg", "angle_uncertainty_deg", "point_x_px", "point_y_px", "n_points", "rms_px")
"""The board's top edge per frame (:func:`wormtrack.incline.measure_board_angles`): its
image angle and standard error, a point on it, the edge points fitted and their RMS
distance from the line; NaN where no edge was found."""


def displacement_column(units: str) -> str:
    """The column of a tilt test's displacement down the board: ``displacement_m`` or ``displacement_px``.

    Parameters
    ----------
    units : {"m", "px"}
        Metres with a scale, else pixels.
    """
    return f"displacement_{units}"


def tilt_columns(units: str) -> tuple[str, ...]:
    """``tilt.csv`` of ``incline tilt``: time, the board angle used, the displacement, the video's angle.

    Parameters
    ----------
    units : {"m", "px"}
        Unit of the displacement (see :func:`displacement_column`).
    """
    return (TIME, "angle_deg", displacement_column(units), "angle_video_deg")


TRIAL_COLUMNS = (
    "video", "status", "slipped", "theta_star_deg", "theta_star_uncertainty_deg", "mu_s", "mu_s_uncertainty", "max_angle_deg",
)
"""One row per tilt trial in :func:`wormtrack.incline.summarize_trials`."""

SLIDE_COLUMNS = (FRAME, TIME, "x_px", "y_px", "s_px", "s_fit_px", "residual_px", "in_fit")
"""``slide.csv`` of ``incline slide``: the sliding object's image position, its position
down the board ``s_px``, the constant-acceleration fit and its residual, and which
frames were fitted."""

TILT_POINT_COLUMNS = ("theta_deg", "accel_px_s2", "theta_uncertainty_deg", "accel_uncertainty_px_s2", "video")
"""One slide per row, the input of :func:`wormtrack.incline.fit_multi_tilt`."""

MULTI_TILT_COLUMNS = TILT_POINT_COLUMNS + ("tan_theta", "accel_over_cos_px_s2", "sigma_px_s2", "residual_px_s2", "mu_k")
"""The points of a multi-tilt fit (``multi_tilt.json``): each slide, its coordinates on
the fitted line ``a / cos θ`` against ``tan θ``, its weight's σ, residual and μk."""

__all__ += [
    "BOARD_ANGLE_COLUMNS", "displacement_column", "tilt_columns", "TRIAL_COLUMNS", "SLIDE_COLUMNS",
    "TILT_POINT_COLUMNS", "MULTI_TILT_COLUMNS",
]


# --- mcap

LOG_TIME = "t_ns"
"""Absolute time of a recording's message, integer ns since the recorder's epoch (the
MCAP log time, or the stamp inside the message)."""

REFERENCE_PRESSURE_COLUMNS = ("front_ref_kpa", "central_ref_kpa", "back_ref_kpa")
"""The actuators' reference (commanded) pressures, gauge kPa, in the order of
:data:`PRESSURE_COLUMNS`. A pressure log (:func:`wormtrack.mcap_io.load_pressure_log`)
is :data:`TIME`, :data:`PRESSURE_COLUMNS`, those of these that were logged, and
:data:`LOG_TIME`."""

CHANNEL_COLUMNS = (LOG_TIME, TIME, "value")
"""One numeric series of a recording (:func:`wormtrack.mcap_io.read_channel`): ``t_s``
counts from its first message, ``value`` is as stored."""

__all__ += ["LOG_TIME", "REFERENCE_PRESSURE_COLUMNS", "CHANNEL_COLUMNS"]


# --- strides

SCHEDULE_COLUMNS = ("stride", "direction", "t_start_s", "t_end_s", "protrusion_start_s", "protrusion_end_s")
"""A gait's commanded strides (:meth:`wormtrack.gait.Table1Gait.references`), from which
:func:`wormtrack.strides.stride_table_from_schedule` measures the true stride table."""

__all__ += ["SCHEDULE_COLUMNS"]


# --- report

REPORT_TABLE_COLUMNS = (
    "surface", "direction", "videos", "strides", "period_s_mean", "period_s_std", "length_m_mean",
    "length_m_std", "speed_m_s_mean", "speed_m_s_std", "slip_m_mean",
)
"""``table.csv`` of ``report``: the columns every report has, in order, one row per
surface and direction (means and sample standard deviations over strides)."""

COMPARISON_COLUMNS = (
    "back_slip_m_mean", "front_slip_m_mean", "reference", "speed_diff_m_s", "speed_diff_ci_low_m_s",
    "speed_diff_ci_high_m_s", "welch_t", "welch_df", "welch_p",
)
"""``table.csv``'s columns after :data:`REPORT_TABLE_COLUMNS`: slip per anchor and the
speed comparison with the reference row (difference, bootstrap interval, Welch's test)."""

PAPER_COLUMNS = ("paper_period_s", "paper_length_m", "paper_speed_m_s")
"""The paper's table 2 beside the measured values (``report --paper``)."""

REPORT_STRIDE_COLUMNS = ("name", "surface", *STRIDE_COLUMNS)
"""``strides.csv`` of ``report``: every stride of every analysed video, labelled by the
video's name and its surface (with the incline when the board is not level)."""

EXPERIMENT_COLUMNS = ("row", "name", "video", "surface", "direction", "status", "strides", "elapsed_s", "error",
                      "warnings", "note")
"""One row per manifest row of a report; ``status`` is ``analysed``, ``cached``, ``failed``
or ``skipped`` (not a crawl: ``note`` says why); ``surface`` is the table's label (with
the incline when the board is not level)."""

__all__ += ["REPORT_TABLE_COLUMNS", "COMPARISON_COLUMNS", "PAPER_COLUMNS", "REPORT_STRIDE_COLUMNS", "EXPERIMENT_COLUMNS"]


# --- track

EXTENT_COLUMNS = ("lo_px", "hi_px")
"""A target's extent along an axis beside :data:`TRACK_COLUMNS` (``extent_axis`` of
:class:`wormtrack.track.TrackConfig`): where it starts and ends, pixels along the axis."""

__all__ += ["EXTENT_COLUMNS"]


# --- synth (the samples' robot)

GAIT_PERFORMANCE_COLUMNS = ("stride_m", "speed_m_s", "back_slip_m", "front_slip_m", "slip_fraction",
                            "measured_slip_fraction")
"""Speed and anchor slip of one simulated gait (:func:`wormtrack.synth.gait_performance`)."""

FRICTION_SWEEP_COLUMNS = ("mu_s_high", "mu_s_low", "mu_k_ratio", "stride_period_s", *GAIT_PERFORMANCE_COLUMNS)
"""One surface friction of a sweep and what the sample gait makes of it (:func:`wormtrack.synth.friction_sweep`)."""

SURFACE_SPEED_COLUMNS = ("surface", "direction", "mu_s_high", "mu_s_low", "mu_k_ratio", "stride_period_s", "stride_m",
                         "speed_m_s", "slip_fraction", "measured_slip_fraction", "paper_speed_m_s", "ratio")
"""A surface preset's simulated crawl against table 2 (:func:`wormtrack.synth.surface_speeds`)."""

__all__ += ["GAIT_PERFORMANCE_COLUMNS", "FRICTION_SWEEP_COLUMNS", "SURFACE_SPEED_COLUMNS"]
