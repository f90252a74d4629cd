"""Robot analysis: a video of the crawling robot -> calibrated casing trajectories and strides.

The pipeline of :func:`analyze_video` (``wormtrack analyze``):

1. settings: the :class:`AnalysisConfig`, with defaults from the sidecar ``VIDEO.json``
   beside the video when there is one (:func:`load_sidecar`);
2. acquisition (:func:`wormtrack.acquire.acquire_video`): the casings are the two moving,
   compact, yellowish objects of one size in frames sampled over the clip (or the blobs
   at the given seeds), their colour box learnt against the background; the line
   through them gives a first travel axis in the image (a rolled camera is handled
   here). When it cannot tell which objects they are, it refuses;
3. tracking: :func:`wormtrack.track.track_targets` follows both casings, measuring each
   one's rear and front edges along that axis from a soft, colour-linear mask
   (sub-pixel); the back/front identity comes from the front side. Frames where a
   casing's length or area departs from its usual value (a hand over it, a merge) are
   flagged as not seen;
4. calibration (:mod:`wormtrack.calibrate`): a given scale, an ArUco ``DICT_4X4_50``
   marker (a homography of the surface plane) or the known casing length; then the
   perspective along the travel axis, self-calibrated from the casings: in the frames
   where a casing stands still its length along the axis is measured, and a camera
   that does not look square at the robot sees it change with position. A 1-D
   projective map of the axis coordinate, ``x = k t / (1 + c t)``, is fitted to all
   those lengths (:func:`wormtrack.calibrate.fit_line_perspective`, one length per
   casing, ``c`` shared); when the scale changes by more than 0.5 % across the
   tracked span it replaces the uniform map (:meth:`Calibration.from_line`), its
   scale at the casings' mean position taken from the casing length when it is known
   (given, or the sidecar's ``casing_length_mm``), else from the marker's sides seen
   through the corrected map, else from the given px/m. A small marker's own
   homography extrapolates its corner errors into percents of scale at the robot
   (3.6 % on the hard sample), and px/m stated for an uncorrected view holds nowhere
   in particular: the casings, measured hundreds of times on the line of motion
   itself, are the better-conditioned source. ``summary.json`` records the fit and
   the calibration it replaced (``calibration.perspective``). The correction is
   applied only when the casings behave as two rigid bodies of one constant length
   (their lengths' spread about the model at the level of their noise, the two
   lengths equal, each casing alone giving the same perspective) and the change of
   scale is well determined; otherwise the scale given is kept, with a warning, and
   ``calibration.perspective.reason`` says why;
5. trajectories: each casing's reference point (by default the middle of its two
   edges, see :class:`AnalysisConfig` ``edge``) is mapped to metres, the travel axis
   re-estimated there from the casings' displacements, and positions along it
   (forward = back to front casing) become displacements from the first frame in
   which each casing is seen. The axis of step 2 is checked against the principal
   direction of the casings' motion: beyond a few degrees (when the motion is well
   determined) the edges are measured again along the motion, with a warning, and
   an axis that still disagrees is an error (``axis.check`` records both);
6. strides: :func:`wormtrack.strides.segment_strides` on the two trajectories.

Nothing is invented: a frame where a casing is not seen is NaN with ``ok = 0``.

References
----------
Ge et al. (2019), section 6 (the paper tracked the casings' left edges with OpenCV),
figure 11 (displacements of both casings) and table 2 (strides).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.acquire import Acquisition, AcquireConfig, AcquisitionError, acquire_video, plot_acquisition
from wormtrack.follow import parse_seeds
from wormtrack.calibrate import (
    Calibration,
    LinePerspective,
    ScaleSources,
    choose_scale,
    estimate_travel_axis,
    fit_line_perspective,
    parse_board,
    parse_known_points,
    resolve_scale,
    marker_scale_along,
)
from wormtrack.errors import InputError, check_all
from wormtrack.fiducials import DEFAULT_DICTIONARY, dictionary_size, resolve_dictionary, short_name
from wormtrack.strides import STRIDE_COLUMNS, detect_motion_events, empty_stride_table, segment_strides, summarize_strides
from wormtrack.track import ColorModel, TrackConfig, parse_roi, track_targets
from wormtrack.video import VideoInfo, iter_frames, probe_video

__all__ = [
    "AnalysisConfig",
    "Analysis",
    "TRAJECTORY_COLUMNS",
    "SIDECAR_KEYS",
    "load_sidecar",
    "analyze_video",
    "save_analysis",
    "plot_trajectory",
]

TRAJECTORY_COLUMNS = ("frame", "t_s", "back_x_m", "front_x_m", "cm_x_m", "back_ok", "front_ok")
"""The columns of ``trajectory.csv`` every consumer can rely on (extra ones follow them)."""

SIDECAR_KEYS = ("fps", "px_per_m", "front_side", "surface", "marker", "checkerboard", "known", "casing_length_mm", "incline_deg",
                "camera", "direction")
"""Keys of ``VIDEO.json`` the analysis (and a report's manifest: ``direction``) uses; any other key is ignored."""

Edge = Literal["centre", "rear", "front", "left", "right", "centroid"]


@dataclass(frozen=True, kw_only=True)
class AnalysisConfig:
    """Settings of :func:`analyze_video`; ``None`` means "from the sidecar, else the default".

    Parameters
    ----------
    px_per_m, marker_mm, casing_length_mm : float, optional
        The scale: pixels per metre on the surface plane; the side of a
        fiducial marker lying in that plane, mm; or the length of one yellow
        casing along the travel axis, mm. Several may be given: the one scale rule
        (:func:`wormtrack.calibrate.choose_scale`) picks one and cross-checks the rest.
    marker_dict : str, optional
        Dictionary of the ``marker_mm`` marker (default ArUco ``DICT_4X4_50``; any name
        :func:`wormtrack.fiducials.resolve_dictionary` accepts, e.g. ``"36h11"``).
    board : (cols, rows) or "COLSxROWS", optional
        Inner corners of a checkerboard lying on the surface (with ``square_mm``).
    square_mm : float, optional
        Side of the checkerboard's squares, mm.
    known : ((x1, y1), (x2, y2), mm) or "X1,Y1;X2,Y2;MM", optional
        Two image points a known distance apart on the surface.
    camera : path, optional
        ``camera.json`` from ``wormtrack calibrate camera``: tracked points (and the
        marker's or board's corners) are undistorted before they are mapped to metres.
    front_side : {"right", "left"}, optional
        Image side the robot's front casing is on (default right).
    surface : str, optional
        Name of the surface, recorded in the summary.
    color : str, optional
        Casing colour for :meth:`wormtrack.track.ColorModel.parse`; default
        ``"auto:yellow"`` (learnt from the video among yellowish hues).
    roi : (x, y, w, h) or "X,Y,W,H", optional
        Look for the casings only inside this rectangle.
    fps : float, optional
        True frame rate (slow-motion footage); times become frame / fps.
    start_s, end_s : float, optional
        Time span to analyse, s.
    incline_deg : float or "auto", optional
        Board angle (forward uphill positive), recorded for the reports and fits
        (crawling on a slope). Positions are always measured along the
        direction the casings move in, i.e. along the board. ``"auto"`` takes the
        angle of that direction above the calibrated frame's horizontal (meaningful
        with a level marker or a level camera).
    overlay, mcap : bool
        :func:`save_analysis` also writes ``overlay.mp4`` / ``results.mcap``.
    edge : {"centre", "rear", "front", "left", "right", "centroid"}
        Which point of each casing is followed: the middle of its rear and front edges
        along the axis (default: both edges averaged, the most precise), one edge
        (the paper followed the left edges), or the soft-mask centroid.
    pixel_aspect : float, optional
        Pixel width/height for a scale calibration; default the container's.
    m_back, m_front : float
        Masses of the two ends for the centre of mass, kg.
    use_sidecar : bool
        Read ``VIDEO.json`` beside the video for defaults.
    max_length_change : float
        A casing whose length along the axis departs from its median by more than
        this fraction is taken as not seen in that frame (partly hidden, or merged
        with something yellow). Motion blur shortens a fast casing's mask by up to
        ~25 % (measured on renders with an exposure of 0.6 frame), hence 0.3.
    margin_px : int
        Soft-mask margin of the tracker (:class:`wormtrack.track.TrackConfig`).
    perspective : {"auto", "on", "off"}
        Correct the perspective along the travel axis from the casings' lengths
        (:func:`wormtrack.calibrate.fit_line_perspective`): a camera that does not look
        square at the robot sees the casings longer at one side of the frame, and that
        change of length is the change of scale. ``"auto"`` (default) corrects when the
        scale changes measurably (> 0.5 % across the tracked span, > 5 standard
        errors, see :meth:`wormtrack.calibrate.LinePerspective.is_significant`) and
        the casings pass the rigidity checks (module docstring, step 4); ``"on"``
        always (a warning when the checks fail); ``"off"`` never. When it corrects, the scale at the
        casings' mean position comes from the casing length if one is known (given, or
        the sidecar's ``casing_length_mm``), else from the chosen calibration (scale or
        marker) at that position. See :func:`analyze_video`.
    progress : bool, optional
        Progress bar (default: on a terminal, for videos longer than 5 s).
    seeds : ((x, y), (x, y)) or "X,Y;X,Y", optional
        A point on the back casing, then one on the front casing (pixels, OpenCV pixel
        centres) in frame ``seed_frame``: the casings are the blobs there, their colour
        learnt around them against the background (see :mod:`wormtrack.acquire`). The
        front side follows from them. Without seeds the casings are found
        automatically: the two moving, compact, yellowish objects of one size.
    seed_frame : int
        Frame of the analysed span (0 = its first) the seeds were given in.
    """

    px_per_m: float | None = None
    marker_mm: float | None = None
    marker_dict: str | None = None
    casing_length_mm: float | None = None
    board: tuple[int, int] | str | None = None
    square_mm: float | None = None
    known: tuple | str | None = None
    camera: str | os.PathLike | None = None
    front_side: Literal["right", "left"] | None = None
    surface: str | None = None
    color: str | None = None
    roi: tuple[int, int, int, int] | str | None = None
    fps: float | None = None
    start_s: float | None = None
    end_s: float | None = None
    incline_deg: float | Literal["auto"] | None = None
    overlay: bool = False
    mcap: bool = False
    edge: Edge = "centre"
    pixel_aspect: float | None = None
    m_back: float = 0.2
    m_front: float = 0.2
    use_sidecar: bool = True
    max_length_change: float = 0.3
    margin_px: int = 3
    perspective: Literal["auto", "on", "off"] = "auto"
    progress: bool | None = None
    seeds: tuple[tuple[float, float], ...] | str | None = None
    seed_frame: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "roi", parse_roi(self.roi))
        object.__setattr__(self, "seeds", parse_seeds(self.seeds))

        def positive(name: str) -> str | None:
            value = getattr(self, name)
            if value is None:
                return None
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
            return None if ok else f"{name} must be a positive number, not {value!r}"

        incline = self.incline_deg
        incline_ok = incline is None or incline == "auto" or (
            isinstance(incline, (int, float)) and math.isfinite(incline) and -60 < incline < 60
        )
        problems = [positive(n) for n in ("px_per_m", "marker_mm", "casing_length_mm", "square_mm", "fps", "pixel_aspect",
                                          "m_back", "m_front")]
        problems += [
            None if self.front_side in (None, "right", "left") else f"front_side must be 'right' or 'left', not {self.front_side!r}",
            None if self.edge in ("centre", "rear", "front", "left", "right", "centroid") else f"unknown edge {self.edge!r}",
            None if self.start_s is None or (math.isfinite(self.start_s) and self.start_s >= 0) else f"start_s must be >= 0, not {self.start_s}",
            None if self.start_s is None or self.end_s is None or self.end_s > self.start_s
            else f"end_s ({self.end_s}) must be after start_s ({self.start_s})",
            None if incline_ok else f"incline_deg must be a number in (-60, 60) or 'auto', not {incline!r}",
            None if 0 < self.max_length_change < 1 else "max_length_change must lie in (0, 1)",
            None if self.perspective in ("auto", "on", "off") else f"perspective must be 'auto', 'on' or 'off', not {self.perspective!r}",
            None if self.marker_dict is None or self.marker_mm is not None else "marker_dict needs marker_mm (the marker's side)",
            None if self.seeds is None or len(self.seeds) == 2 else f"give two seeds (back casing first), not {len(self.seeds)}",
            None if isinstance(self.seed_frame, int) and not isinstance(self.seed_frame, bool) and self.seed_frame >= 0
            else f"seed_frame must be an integer >= 0, not {self.seed_frame!r}",
        ]
        check_all(problems, context="analysis settings")
        if self.marker_dict is not None:
            object.__setattr__(self, "marker_dict", resolve_dictionary(self.marker_dict))
        if self.color is not None:
            ColorModel.parse(self.color)
        if self.camera is not None:
            object.__setattr__(self, "camera", os.fspath(self.camera))
        sources = self.scale_sources()  # checks board / known
        object.__setattr__(self, "board", sources.board)
        object.__setattr__(self, "known", sources.known)

    def scale_sources(self) -> ScaleSources:
        """The scales given in these settings, for :func:`wormtrack.calibrate.resolve_scale`."""
        return ScaleSources(px_per_m=self.px_per_m, marker_mm=self.marker_mm, marker_dict=self.marker_dict, board=self.board,
                            square_mm=self.square_mm, known=self.known, casing_length_mm=self.casing_length_mm)


@dataclass(frozen=True, eq=False)
class Analysis:
    """Result of :func:`analyze_video`.

    Attributes
    ----------
    trajectory : DataFrame
        :data:`TRAJECTORY_COLUMNS` (displacements along the travel axis, m, forward
        positive; NaN and ok = 0 where a casing was not seen) followed by the image
        position of each casing's tracked point, ``back_x_px, back_y_px, front_x_px,
        front_y_px``, and its length along the axis, ``back_length_px,
        front_length_px``.
    strides : DataFrame
        :data:`wormtrack.strides.STRIDE_COLUMNS`.
    summary : dict
        Video metadata, settings, calibration, axis, tracking quality, per-direction
        stride statistics, warnings (what ``summary.json`` holds, less provenance).
    calibration : Calibration
    events : DataFrame
        The strokes found by :func:`wormtrack.strides.detect_motion_events`.
    video : VideoInfo
    config : AnalysisConfig
        The settings after the sidecar's defaults were applied.
    acquisition : Acquisition, optional
        How the casings were found (``targets.png``).
    """

    trajectory: pd.DataFrame
    strides: pd.DataFrame
    summary: dict
    calibration: Calibration
    events: pd.DataFrame = field(repr=False)
    video: VideoInfo = field(repr=False)
    config: AnalysisConfig = field(repr=False)
    acquisition: Acquisition | None = field(default=None, repr=False)

    def plot(self, *, zoom_s: tuple[float, float] | None = None):
        """The figure-11 view; see :func:`plot_trajectory`."""
        return plot_trajectory(self.trajectory, self.strides, zoom_s=zoom_s, title=self.video.path.name)


# ---------------------------------------------------------------------------------
# Sidecar


def load_sidecar(video: str | os.PathLike) -> dict[str, Any] | None:
    """The settings in ``VIDEO.json`` beside ``VIDEO.*``, or None when there is none.

    Returns only :data:`SIDECAR_KEYS` that are present and not null, checked:
    ``fps``, ``px_per_m``, ``casing_length_mm`` positive numbers, ``front_side`` right
    or left, ``marker`` an object with a positive ``side_mm`` (and optionally ``id``),
    ``checkerboard`` an object with ``pattern`` ("COLSxROWS" inner corners) and ``square_mm``,
    ``known`` "X1,Y1;X2,Y2;MM", ``camera`` the path of a ``camera.json`` (relative to
    the sidecar; an object there is a description and ignored), ``incline_deg`` a number, ``surface`` a string,
    ``direction`` as given (the run's direction, for reports). Other keys are ignored.

    Raises
    ------
    InputError
        The file cannot be read or parsed, is not a JSON object, or holds a bad value
        for a key it uses (the message names the file).
    """
    path = Path(video).with_suffix(".json")
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        reason = error.msg if isinstance(error, json.JSONDecodeError) else str(error)
        raise InputError(f"unreadable sidecar {path.name}: {reason}; fix it, or move it away to analyse without it") from None
    if not isinstance(data, dict):
        raise InputError(f"unreadable sidecar {path.name}: expected a JSON object, got {type(data).__name__}")
    out: dict[str, Any] = {}
    problems = []

    def number(key: str, value: Any, *, positive: bool) -> float | None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (positive and value <= 0):
            problems.append(f"{key} must be a {'positive ' if positive else ''}number, not {value!r}")
            return None
        return float(value)

    for key in SIDECAR_KEYS:
        value = data.get(key)
        if value is None:
            continue
        if key in ("fps", "px_per_m", "casing_length_mm"):
            out[key] = number(key, value, positive=True)
        elif key == "incline_deg":
            out[key] = number(key, value, positive=False)
        elif key == "front_side":
            if value not in ("right", "left"):
                problems.append(f"front_side must be 'right' or 'left', not {value!r}")
            out[key] = value
        elif key == "surface":
            out[key] = str(value)
        elif key == "direction":
            out[key] = value  # a label for reports (checked by wormtrack.report.manifest.parse_direction)
        elif key == "checkerboard":
            try:
                if not isinstance(value, dict):
                    raise InputError(f"checkerboard must be an object with pattern and square_mm, not {value!r}")
                out[key] = {"pattern": parse_board(value.get("pattern", "")),
                            "square_mm": number("checkerboard.square_mm", value.get("square_mm"), positive=True)}
            except InputError as error:
                problems.append(str(error))
        elif key == "known":
            try:
                out[key] = parse_known_points(value)
            except InputError as error:
                problems.append(str(error))
        elif key == "camera":
            # Only a path is a lens model; the renderer's sidecars describe their camera as an object.
            if isinstance(value, str):
                out[key] = str(path.parent / value)
        elif key == "marker":
            if not isinstance(value, dict):
                problems.append(f"marker must be an object with side_mm, not {value!r}")
                continue
            side = number("marker.side_mm", value.get("side_mm"), positive=True)
            try:
                dictionary = resolve_dictionary(value.get("dictionary", DEFAULT_DICTIONARY))
            except InputError as error:
                problems.append(f"marker.dictionary: {error}")
                dictionary = DEFAULT_DICTIONARY
            size = dictionary_size(dictionary)
            marker_id = value.get("id")
            if marker_id is not None and (isinstance(marker_id, bool) or not isinstance(marker_id, int) or not 0 <= marker_id < size):
                problems.append(f"marker.id must be an integer 0-{size - 1} ({short_name(dictionary)}), not {marker_id!r}")
                marker_id = None
            out[key] = {"side_mm": side, "id": marker_id, "dictionary": dictionary}
    check_all(problems, context=f"sidecar {path.name}")
    out["_path"] = str(path)
    return out


def _with_sidecar(config: AnalysisConfig, sidecar: dict[str, Any] | None) -> tuple[AnalysisConfig, dict[str, Any]]:
    """Fill the config's unset fields from the sidecar; return it and the sidecar's scale entries.

    Which scale is used (the config's win over the sidecar's as a whole) is decided by
    :func:`wormtrack.calibrate.choose_scale`.
    """
    if not sidecar:
        return config, {}
    changes: dict[str, Any] = {}
    for key in ("fps", "front_side", "surface", "camera"):
        if getattr(config, key) is None and key in sidecar:
            changes[key] = sidecar[key]
    if config.incline_deg is None and "incline_deg" in sidecar:
        changes["incline_deg"] = sidecar["incline_deg"]
    return dataclasses.replace(config, **changes), sidecar


# ---------------------------------------------------------------------------------
# The analysis


def _acquire(path: Path, config: AnalysisConfig) -> tuple[Acquisition, str]:
    """The casings (back, front) as acquisition finds them, and the front side.

    Without seeds the casings are the two moving, compact, yellowish objects of about
    one size (areas within a factor 2); with seeds, the blobs at the seeds (back first).
    """
    name = path.name
    settings = AcquireConfig(n_targets=2, color=config.color or "auto:yellow", roi=config.roi, seeds=config.seeds,
                             seed_frame=config.seed_frame, start_s=config.start_s, end_s=config.end_s, fps=config.fps,
                             max_size_ratio=None if config.seeds is not None else 2.0, max_area_fraction=0.08)
    try:
        found = acquire_video(path, settings)
    except AcquisitionError as error:
        if config.seeds is None and error.n_found == 0:
            raise InputError(
                f"{name}: no casing colour found (looked for {settings.color.name}): {error.detail}; "
                "give --color (e.g. yellow or H1,S1,V1:H2,S2,V2), --seed or an --roi around the robot"
            ) from None
        if config.seeds is None and error.n_found == 1:
            raise InputError(f"{name}: only one casing visible: {error.detail} (both casings must be in view)") from None
        raise
    if config.seeds is not None:
        back, front = found.chosen
        seeded_side = "right" if front.x_px >= back.x_px else "left"
        if config.front_side is not None and config.front_side != seeded_side:
            raise InputError(
                f"{name}: the seeds put the front casing on the {seeded_side} of the back one, but front side "
                f"{config.front_side!r} was given; give the back casing's seed first"
            )
        return found.with_labels(["back", "front"]), seeded_side
    front_side = config.front_side or "right"
    labels = ["back", "front"] if front_side == "right" else ["front", "back"]
    return found.with_labels(labels), front_side


def _edge_speed(rear: np.ndarray, front: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Per frame, the slower of the two edges' speeds along the axis, px/frame (central
    differences over the seen neighbours; 0 where no neighbour was seen)."""
    speeds = []
    for edge in (rear, front):
        e = np.where(ok, edge, np.nan)
        steps = np.vstack([np.abs(e - np.r_[np.nan, e[:-1]]), np.abs(np.r_[e[1:], np.nan] - e)])
        seen = np.isfinite(steps)
        total = np.where(seen, steps, 0.0).sum(axis=0)
        count = seen.sum(axis=0)
        speeds.append(np.divide(total, count, out=np.zeros(e.shape), where=count > 0))
    return np.minimum(*speeds)


def _reference_length(length: np.ndarray, centre: np.ndarray, good: np.ndarray, limit: float) -> np.ndarray:
    """The casing's expected length in each frame: a robust straight line in its position.

    Under perspective a casing looks longer at one side of the frame than at the other
    (±4 % across the hard sample): a single median would call the far ends deviant.
    """
    use = good & np.isfinite(centre)
    l_med = float(np.median(length[use]))
    reference = np.full(length.shape, l_med)
    for _ in range(3):
        with np.errstate(invalid="ignore"):
            inlier = use & (np.abs(length / reference - 1.0) <= min(limit, 0.05))
        if inlier.sum() < 10 or np.ptp(centre[inlier]) < 0.5 * l_med:
            break
        slope, intercept = np.polyfit(centre[inlier], length[inlier], 1)
        reference = np.where(np.isfinite(centre), intercept + slope * centre, l_med)
    return reference


def _quality(
    length: np.ndarray,
    ok: np.ndarray,
    limit: float,
    *,
    rear: np.ndarray | None = None,
    front: np.ndarray | None = None,
    guard: float = 0.02,
) -> np.ndarray:
    """Frames in which the casing looks like itself: its length along the axis near the expected one.

    The expected length follows the casing's position (perspective, see
    :func:`_reference_length`). Motion blur shortens a fast casing's soft mask by up to
    the distance it moves in a frame (the smear beyond the mask's margin is lost, at
    both ends alike, so its centre stays right): a shortfall no larger than the slower
    edge's speed (px/frame) is not counted. A hand or a frame edge that cuts the casing
    leaves its other edge still, so it gets no such allowance. Next to a frame where it
    was lost, a casing is usually half covered by whatever hid it: there the length must
    be within ``guard`` of the expected one (two frames deep).
    """
    good = ok & np.isfinite(length)
    if good.sum() < 3:
        return good
    if rear is not None and front is not None:
        centre = 0.5 * (rear + front)
        reference = _reference_length(length, centre, good, limit)
        allowance = _edge_speed(rear, front, good)
    else:
        reference = np.full(length.shape, float(np.median(length[good])))
        allowance = np.zeros(length.shape)
    with np.errstate(invalid="ignore"):
        shortfall = np.clip(reference - length - allowance, 0.0, None)
        excess = np.clip(length - reference, 0.0, None)
        deviation = np.maximum(shortfall, excess) / reference
    good &= deviation <= limit
    for _ in range(2):
        lost = ~good
        beside = np.zeros_like(lost)
        beside[1:] |= lost[:-1]
        beside[:-1] |= lost[1:]
        good &= ~(beside & (deviation > guard))
    return good


def _calibrate(
    path: Path,
    config: AnalysisConfig,
    sidecar_scale: dict[str, Any],
    info: VideoInfo,
    lengths_px: np.ndarray,
    axis: np.ndarray,
    reference_px: np.ndarray | None = None,
    camera=None,
):
    """The plane calibration by the one scale rule, a word on where it came from, and the record.

    The casing-length source gets the casings' median length along ``axis``;
    scales are cross-checked along ``axis`` at ``reference_px`` (the casings' mean
    position).
    """
    aspect = config.pixel_aspect if config.pixel_aspect is not None else info.sample_aspect
    resolved = resolve_scale(
        path, config.scale_sources(), ScaleSources.from_sidecar(sidecar_scale), pixel_aspect=aspect,
        casing=lambda length_mm: _from_casings(lengths_px, length_mm, axis, aspect, path),
        reference_px=reference_px, axis=axis, required=True, camera=camera, warn_disagreements=False,
    )
    return resolved.calibration, resolved.label, resolved


def _placement_axis(acquisition: Acquisition) -> np.ndarray:
    """Unit image direction from the back casing to the front one, where acquisition found them."""
    back, front = sorted(acquisition.chosen, key=lambda c: c.label != "back")
    axis = np.array([front.x_px - back.x_px, front.y_px - back.y_px])
    return axis / np.hypot(*axis)


def _track_casings(path: Path, track_config: TrackConfig, axis: np.ndarray, progress: bool | None,
                   acquisition: Acquisition, camera=None) -> tuple[pd.DataFrame, list[str]]:
    """Both casings, from where ``acquisition`` found them, tracked with their edges measured
    along ``axis`` (undistorted through ``camera``, a lens model, when given); the tracker's
    warnings (re-issued)."""
    track_config = dataclasses.replace(track_config, extent_axis=(float(axis[0]), float(axis[1])))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tracks = track_targets(path, track_config, progress=progress, acquisition=acquisition)
    notes = [str(w.message) for w in caught]
    for note in notes:
        warnings.warn(note, stacklevel=3)
    if camera is not None:
        tracks = _undistort_tracks(tracks, camera, axis)
    return tracks, notes


def _measure_casings(
    tracks: pd.DataFrame, axis: np.ndarray, config: AnalysisConfig, front_side: str
) -> tuple[np.ndarray, np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """Frames, times and, per casing, its quality-checked reference point, edges and length along ``axis``."""
    # Targets are numbered by image x when first seen together.
    wide = {}
    for target, rows in tracks.groupby("target"):
        wide[int(target)] = rows.set_index("frame").sort_index()
    left_id, right_id = 0, 1
    if wide[0]["x_px"].dropna().median() > wide[1]["x_px"].dropna().median():
        left_id, right_id = 1, 0
    ids = {"back": left_id, "front": right_id} if front_side == "right" else {"back": right_id, "front": left_id}
    frames = wide[0].index.to_numpy()
    t_s = wide[0]["t_s"].to_numpy()
    per: dict[str, dict[str, np.ndarray]] = {}
    for which, target in ids.items():
        rows = wide[target]
        ok = rows["ok"].to_numpy().astype(bool)
        lo, hi = rows["lo_px"].to_numpy(), rows["hi_px"].to_numpy()
        length = hi - lo
        good = _quality(length, ok, config.max_length_change, rear=lo, front=hi)
        cx, cy = rows["x_px"].to_numpy(), rows["y_px"].to_numpy()
        s_c = cx * axis[0] + cy * axis[1]
        if config.edge == "centroid":
            s_ref = s_c
        else:
            leftward = axis[0] < 0  # the axis points back -> front; "left" is the image's
            pick = {"centre": 0.5 * (lo + hi), "rear": lo, "front": hi,
                    "left": hi if leftward else lo, "right": lo if leftward else hi}
            s_ref = pick[config.edge]
        px = np.where(good, cx + (s_ref - s_c) * axis[0], np.nan)
        py = np.where(good, cy + (s_ref - s_c) * axis[1], np.nan)
        per[which] = {"ok": good, "x_px": px, "y_px": py, "length_px": np.where(good, length, np.nan), "seen": ok,
                      "rear_px": np.where(good, lo, np.nan), "front_px": np.where(good, hi, np.nan),
                      "centroid_x_px": np.where(ok, cx, np.nan), "centroid_y_px": np.where(ok, cy, np.nan),
                      "speed_px": _edge_speed(lo, hi, good)}
    return frames, t_s, per


AXIS_TOLERANCE_DEG = 5.0
"""Largest angle between the travel axis from the casings' placement and their motion
accepted without re-measuring (a few degrees: the robot's casings sit on its line of
motion; the rolled and yawed renders agree within 1 degree)."""


def _motion_direction(per: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """The principal direction of the casings' displacements over the clip, and how well it is determined.

    Each casing's positions are taken relative to its own median, so that where the two
    casings sit relative to each other plays no part: only how they move.
    """
    moves = []
    for d in per.values():
        xy = np.column_stack([d["centroid_x_px"], d["centroid_y_px"]])
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) >= 3:
            moves.append(xy - np.median(xy, axis=0))
    record: dict[str, Any] = {"motion_direction": None, "motion_angle_deg": None, "motion_span_px": 0.0,
                              "motion_angle_uncertainty_deg": None, "motion_well_determined": False}
    if not moves:
        return record
    steps = np.vstack(moves)
    centred = steps - steps.mean(axis=0)
    if float(np.abs(centred).max()) < 1e-9:
        return record
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    n = len(centred)
    along, across = (float(v) / math.sqrt(n) for v in singular)
    direction = vt[0]
    projected = centred @ direction
    span = float(np.percentile(projected, 95) - np.percentile(projected, 5))
    # Standard error of the direction of a line through n points with this scatter.
    uncertainty = math.degrees(across / max(along, 1e-12) / math.sqrt(n))
    record.update(
        motion_direction=[float(v) for v in direction],
        motion_angle_deg=math.degrees(math.atan2(-direction[1], direction[0])),
        motion_span_px=span,
        motion_angle_uncertainty_deg=uncertainty,
        # Moved at least ten pixels, along a line rather than in a blob.
        motion_well_determined=bool(span >= 10.0 and across <= 0.5 * along),
    )
    return record


def _check_travel_axis(per: dict[str, dict[str, np.ndarray]], axis: np.ndarray, front_side: str) -> dict[str, Any]:
    """Compare the travel axis ``axis`` with the direction the casings move in.

    Returns a record with both directions, their angle (``disagreement_deg``, the angle
    between the two lines) and ``disagrees``: the motion is well determined and the
    lines differ by more than :data:`AXIS_TOLERANCE_DEG` (or three standard errors of
    the motion's direction). The motion direction is signed to point forward: towards
    the front casing, or towards the front side when the casings lie across it.
    """
    record = _motion_direction(per)
    record["acquisition_direction"] = [float(v) for v in axis]
    record["acquisition_angle_deg"] = math.degrees(math.atan2(-axis[1], axis[0]))
    record["disagreement_deg"] = None
    record["disagrees"] = False
    if record["motion_direction"] is None:
        return record
    direction = np.asarray(record["motion_direction"])
    cosine = abs(float(direction @ axis))
    disagreement = math.degrees(math.acos(min(1.0, cosine)))
    record["disagreement_deg"] = disagreement
    offsets = [np.nanmedian(np.column_stack([d["centroid_x_px"], d["centroid_y_px"]]), axis=0) for d in (per["back"], per["front"])]
    toward = offsets[1] - offsets[0]
    if not np.isfinite(toward).all() or abs(float(toward @ direction)) < 0.5 * float(np.hypot(*toward)):
        toward = np.array([1.0, 0.0]) if front_side == "right" else np.array([-1.0, 0.0])
    if float(direction @ toward) < 0:
        direction = -direction
    record["motion_direction"] = [float(v) for v in direction]
    record["motion_angle_deg"] = math.degrees(math.atan2(-direction[1], direction[0]))
    tolerance = max(AXIS_TOLERANCE_DEG, 3.0 * record["motion_angle_uncertainty_deg"])
    record["disagrees"] = bool(record["motion_well_determined"] and disagreement > tolerance)
    return record


def _still_edges(d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A casing's rear and front edges in the frames where it is seen and still
    (a casing moving more than a pixel per frame is shortened by motion blur)."""
    still = d["ok"] & (d["speed_px"] < 1.0)
    return d["rear_px"][still], d["front_px"][still]


def _fit_perspective(per: dict[str, dict[str, np.ndarray]], axis: np.ndarray, s0_px: float) -> tuple[LinePerspective | None, str | None]:
    """The perspective along the travel axis from both casings' lengths (frames where they stand still)."""
    rear, front, group = [], [], []
    for i, which in enumerate(("back", "front")):
        r, f = _still_edges(per[which])
        rear.append(r)
        front.append(f)
        group.append(np.full(len(r), i))
    rear_all, front_all = np.concatenate(rear), np.concatenate(front)
    try:
        return fit_line_perspective(rear_all, front_all, group=np.concatenate(group), axis=axis, s0_px=s0_px,
                                    min_samples=20), None
    except InputError as error:
        return None, str(error)


RIGID_RESIDUAL_FLOOR_PX = 0.25
"""Spread of the casings' lengths about the perspective model always accepted: the
edge biases of a few hundredths to tenths of a pixel that depend on what lies beside
a casing (0.01-0.08 px on the shipped renders, noisy and blurred ones included)."""

RIGID_RESIDUAL_NOISE_FACTOR = 4.0
"""Above the floor, the spread may reach this many times the frame-to-frame noise of
the lengths (a body that changes shape gives tens of times more)."""

MAX_CASING_MISMATCH = 0.02
"""Largest relative difference between the two casings' lengths at the same scale for
a correction to be applied: the casings are identical, so half of it is the
uncertainty of a scale taken from their length (1 %); 0.1 % on the perspective
renders, 7-300 % where the "casings" are parts of another robot or of a damaged video."""


def _perspective_checks(per: dict[str, dict[str, np.ndarray]], fit: LinePerspective) -> dict[str, Any]:
    """Whether the casings behave as two rigid bodies of one constant length seen in perspective.

    Tests, each recorded with its figures: the lengths' spread about the fitted model
    is at the level of their frame-to-frame noise (``rigid``: a body that changes shape
    or length over time leaves residuals far beyond it); the two casings have the same
    length at the same scale (``same_length``); each casing on its own gives the same
    perspective (``consistent``: a change of length of one casing that follows its
    position passes for perspective only in that one); and the change of scale is known
    to better than a fifth of itself (``well_determined``).
    """
    noises = []
    for d in per.values():
        r, f = _still_edges(d)
        steps = np.diff(f - r)
        steps = steps[np.isfinite(steps)]
        if steps.size >= 3:
            noises.append(1.4826 * float(np.median(np.abs(steps - np.median(steps)))) / math.sqrt(2))
    noise = float(np.median(noises)) if noises else float("nan")
    residual_limit = max(RIGID_RESIDUAL_FLOOR_PX, RIGID_RESIDUAL_NOISE_FACTOR * noise) if math.isfinite(noise) else RIGID_RESIDUAL_FLOOR_PX
    k_back, k_front = fit.group_lengths_px if len(fit.group_lengths_px) == 2 else (fit.length_px, fit.length_px)
    mismatch = abs(k_back - k_front) / (0.5 * (k_back + k_front)) if k_back + k_front > 0 else float("inf")
    own = {}
    for which in ("back", "front"):
        r, f = _still_edges(per[which])
        try:
            alone = fit_line_perspective(r, f, axis=fit.axis, s0_px=fit.s0_px, min_samples=20)
        except InputError:
            continue
        own[which] = (alone.c_per_px, alone.c_std_per_px)
    lo, hi = (v - fit.s0_px for v in fit.span_px)
    if len(own) == 2:
        (c_b, u_b), (c_f, u_f) = own["back"], own["front"]
        # Edge biases make the two casings' c differ by more than their standard errors
        # on renders without perspective: a difference that changes the scale by less
        # than a correction worth applying (0.5 %) is no contradiction.
        insignificant = 5e-3 / (2.0 * max(hi - lo, 1.0))
        c_tolerance = 5.0 * math.hypot(u_b, u_f) + 0.1 * abs(fit.c_per_px) + insignificant
        consistent = bool(abs(c_b - c_f) <= c_tolerance)
    else:
        c_b = c_f = c_tolerance = float("nan")
        consistent = True  # one casing alone cannot contradict itself
    # d(change)/dc of ((1 + c hi) / (1 + c lo))^2 - 1, for the change's standard error.
    ratio = (1.0 + fit.c_per_px * hi) / (1.0 + fit.c_per_px * lo)
    change_std = abs(2.0 * ratio * (hi - lo) / (1.0 + fit.c_per_px * lo) ** 2) * fit.c_std_per_px
    change = fit.scale_change()
    relative_std = change_std / abs(change) if change else float("inf")
    checks = {
        "length_noise_px": noise,
        "residual_px": fit.residual_px,
        "residual_limit_px": residual_limit,
        "rigid": bool(fit.residual_px <= residual_limit),
        "casing_mismatch": mismatch,
        "casing_mismatch_limit": MAX_CASING_MISMATCH,
        "same_length": bool(mismatch <= MAX_CASING_MISMATCH),
        "c_back_per_px": c_b,
        "c_front_per_px": c_f,
        "c_tolerance_per_px": c_tolerance,
        "consistent": consistent,
        "scale_change": change,
        "scale_change_std": change_std,
        "well_determined": bool(math.isfinite(relative_std) and relative_std <= 0.2),
    }
    failed = []
    if not checks["rigid"]:
        failed.append(f"the casings' lengths scatter by {fit.residual_px:.2f} px about the perspective model, beyond "
                      f"{residual_limit:.2f} px (their noise is {noise:.3f} px): not two rigid bodies of constant length")
    if not checks["same_length"]:
        failed.append(f"the two casings measure {k_back:.1f} and {k_front:.1f} px at the same scale "
                      f"({100 * mismatch:.1f} % apart, more than {100 * MAX_CASING_MISMATCH:.0f} %)")
    if not consistent:
        failed.append(f"each casing alone gives a different perspective (c = {c_b:.3g} and {c_f:.3g} /px)")
    if not checks["well_determined"]:
        failed.append(f"the change of scale ({100 * change:.2f} %) is uncertain by {100 * change_std:.2f} %")
    checks["failed"] = failed
    return checks


def _correct_perspective(
    base: Calibration,
    source: str,
    config: AnalysisConfig,
    per: dict[str, dict[str, np.ndarray]],
    axis: np.ndarray,
    aspect: float,
    length_mm: float | None,
) -> tuple[Calibration, str, dict[str, Any]]:
    """The calibration to use once the casings' perspective fit is known; its source; a record.

    With a significant perspective (or ``perspective="on"``) ``base`` is replaced by a
    line calibration whose scale comes from the casing length, else the marker's
    sides, else ``base``'s px/m. Without one, a marker calibration is still replaced:
    by the uniform scale of its sides (its own homography extrapolates errors of a few
    hundredths of a pixel at its corners into 0.2-1.5 mm at the robot, measured on
    the shipped samples), turned to the marker's axes.
    """
    record: dict[str, Any] = {"mode": config.perspective, "applied": False}
    if config.perspective == "off":
        return base, source, record
    # The reference point: the mean tracked position, on the line of motion.
    points = np.vstack([np.column_stack([per[w]["x_px"], per[w]["y_px"]]) for w in ("back", "front")])
    origin = points[np.isfinite(points).all(axis=1)].mean(axis=0)
    fit, problem = _fit_perspective(per, axis, float(origin @ axis))
    if fit is None:
        record["reason"] = problem
        return base, source, record
    record["fit"] = fit.to_dict()
    record["significant"] = fit.is_significant()
    checks = _perspective_checks(per, fit)
    record["checks"] = checks
    trusted = not checks["failed"]
    apply = config.perspective == "on" or (record["significant"] and trusted)
    if not record["significant"]:
        record["reason"] = "no significant change of scale along the travel axis"
        if not (checks["rigid"] and checks["same_length"]):
            record["reason"] += "; nor could one be trusted: " + "; ".join(
                f for f in checks["failed"] if "uncertain" not in f and "different perspective" not in f)
    elif not trusted:
        # A correction the data contradict is no correction: keep the scale given.
        record["reason"] = "; ".join(checks["failed"])
        verdict = "applied anyway (perspective='on')" if apply else f"not applied, the {source} is kept"
        record["warning"] = (f"perspective correction of {100 * fit.scale_change():+.1f} % across the view {verdict}: "
                             + record["reason"])
    else:
        record["reason"] = (f"the scale changes by {100 * fit.scale_change():+.2f} ± {100 * checks['scale_change_std']:.2f} % "
                            "across the tracked span and the casings behave as rigid bodies of one length")
    if config.perspective == "on" and "warning" not in record:
        record["reason"] = "perspective='on': " + record["reason"]
    if not apply:
        if base.method != "marker":
            return base, source, record
        fit = dataclasses.replace(fit, c_per_px=0.0)
    record["reference_px"] = [float(v) for v in origin]
    record["base"] = base.to_dict()
    if apply and length_mm is not None:
        calibration = Calibration.from_line(fit, origin, length_m=length_mm / 1000.0, pixel_aspect=aspect,
                                            scale_source="casing length")
        new_source = f"perspective from the casings, scale from the casing length ({source})"
        k_back, k_front = fit.group_lengths_px
        if abs(k_back / k_front - 1.0) > 0.005 and "warning" not in record:
            # The two casings are the same length: one of them is measured off by
            # what lies beside it, and the scale (their mean) by half the difference.
            record["warning"] = (
                f"the two casings measure {k_back:.2f} and {k_front:.2f} px at the same scale "
                f"({100 * abs(k_back / k_front - 1.0):.1f} % apart): the scale from the casing length is uncertain "
                f"by about {50 * abs(k_back / k_front - 1.0):.1f} %"
            )
    elif base.method == "marker":
        # The marker's sides seen through the casings' perspective give the scale;
        # its top edge gives the metric x axis (a level marker keeps its meaning).
        unit = Calibration.from_line(fit, origin, px_per_m=1.0, pixel_aspect=aspect)
        corners = np.asarray(base.details["corners_px"], float)
        x_m, y_m = unit.to_metres(corners[:, 0], corners[:, 1])
        # The scale along the travel axis (an oblique marker's sides differ).
        along = marker_scale_along(np.column_stack([x_m, y_m]), base.details["side_m"], np.diag([aspect, 1.0]) @ axis)
        top = np.array([x_m[1] - x_m[0], y_m[1] - y_m[0]])
        calibration = Calibration.from_line(fit, origin, px_per_m=along, pixel_aspect=aspect,
                                            angle_rad=math.atan2(top[1], top[0]), scale_source="marker sides")
        new_source = (f"perspective from the casings, scale from the marker's sides ({source})" if apply
                      else f"uniform scale from the marker's sides ({source})")
    else:
        # A uniform scale is taken to hold at the casings' mean position.
        calibration = Calibration.from_line(fit, origin, px_per_m=base.px_per_m, pixel_aspect=aspect,
                                            scale_source="px_per_m at the reference point")
        new_source = f"perspective from the casings, scale from the {source} at their mean position"
    record["applied"] = bool(apply)
    return calibration, new_source, record


def _refine_marker(calibration, per, axis, perspective):
    from wormtrack.calibrate import refine_marker_with_lengths

    segments = []
    for d in per.values():
        still = d["ok"] & (d["speed_px"] < 1.0)
        across = np.column_stack([d["x_px"][still], d["y_px"][still]])
        centre = 0.5 * (d["rear_px"][still] + d["front_px"][still])
        ends = [across + (d[k][still] - centre)[:, None] * axis[None, :] for k in ("rear_px", "front_px")]
        segments.append(tuple(ends))
    spread = calibration.details.get("corner_spread_px")
    corner_noise = max(spread if spread is not None and math.isfinite(spread) else 0.0, 0.05)
    refined, record = refine_marker_with_lengths(calibration, segments, corner_noise_px=corner_noise)
    return refined, {**perspective, "refined": record}


def _models_perspective(calibration: Calibration) -> bool:
    """Whether a plane calibration's homography carries measured perspective (a board; a marker beyond its noise)."""
    return calibration.method == "board" or (calibration.method == "marker" and bool(calibration.details.get("perspective_significant")))


def _plane_record(calibration: Calibration, reference_px: np.ndarray | None, axis: np.ndarray) -> dict[str, Any]:
    """The plane calibration's scale along and across the travel axis at the casings, and how well it is known."""
    record: dict[str, Any] = {"method": calibration.method,
                              "scale_rel_uncertainty": calibration.details.get("scale_rel_uncertainty")}
    for key in ("residual_px", "affine_residual_px", "corner_spread_px"):
        if key in calibration.details:
            record[key] = calibration.details[key]
    if reference_px is not None:
        across = np.array([-axis[1], axis[0]])
        record["reference_px"] = [float(v) for v in reference_px]
        record["px_per_m_along_axis"] = calibration.px_per_m_along(reference_px, axis)
        record["px_per_m_across_axis"] = calibration.px_per_m_along(reference_px, across)
    return record


def _undistort_tracks(tracks: pd.DataFrame, camera, axis: np.ndarray) -> pd.DataFrame:
    """The tracks as an ideal pinhole camera would have seen them: centroids and both edges undistorted."""
    out = tracks.copy()
    x, y = tracks["x_px"].to_numpy(float), tracks["y_px"].to_numpy(float)
    s_c = x * axis[0] + y * axis[1]
    ux, uy = camera.undistort_points(x, y)
    out["x_px"], out["y_px"] = ux, uy
    for column in ("lo_px", "hi_px"):
        if column in tracks:
            offset = tracks[column].to_numpy(float) - s_c
            ex, ey = camera.undistort_points(x + offset * axis[0], y + offset * axis[1])
            out[column] = ex * axis[0] + ey * axis[1]
    return out


def _marker_axes(calibration: Calibration) -> bool:
    """Whether the metric axes are the marker's (its homography, or a line map turned to it)."""
    return calibration.method in ("marker", "board") or calibration.details.get("scale_source") == "marker sides"


def _casing_length_mm(config: AnalysisConfig, sidecar: dict[str, Any] | None) -> float | None:
    """The casing length known for a perspective fit: given, else the sidecar's."""
    if config.casing_length_mm is not None:
        return config.casing_length_mm
    return (sidecar or {}).get("casing_length_mm")


def _measured_length_mm(calibration: Calibration, per: dict[str, dict[str, np.ndarray]], axis: np.ndarray) -> float | None:
    """Median casing length on the surface: both edges of each seen casing mapped to metres."""
    lengths = []
    for d in per.values():
        still = d["ok"] & (d["speed_px"] < 1.0)
        if not still.any():
            continue
        across = np.column_stack([d["x_px"][still], d["y_px"][still]])
        centre = 0.5 * (d["rear_px"][still] + d["front_px"][still])
        ends = [across + (d[k][still] - centre)[:, None] * axis[None, :] for k in ("rear_px", "front_px")]
        (xr, yr), (xf, yf) = (calibration.to_metres(e[:, 0], e[:, 1]) for e in ends)
        lengths.append(np.hypot(xf - xr, yf - yr))
    if not lengths:
        return None
    return float(np.median(np.concatenate(lengths))) * 1000.0


def _from_casings(lengths_px: np.ndarray, length_mm: float, axis: np.ndarray, aspect: float, path: Path) -> Calibration:
    values = lengths_px[np.isfinite(lengths_px)]
    if values.size < 3:
        raise InputError(f"{path.name}: too few frames with a fully visible casing to calibrate from its length")
    return Calibration.from_length(float(np.median(values)), length_mm / 1000.0, axis=axis, pixel_aspect=aspect)


def _video_record(info: VideoInfo, fps_used: float) -> dict:
    """The video's metadata, with the container's rate and the one used told apart."""
    record = info.to_dict()
    record["fps_container"] = record.pop("fps")
    return {"path": record.pop("path"), "name": info.path.name, **record, "fps_used": fps_used}


def analyze_video(path: str | os.PathLike, config: AnalysisConfig | None = None) -> Analysis:
    """Track both casings of the robot in a video and segment its strides.

    Parameters
    ----------
    path : str or PathLike
        The video. A sidecar ``VIDEO.json`` beside it supplies defaults (see
        :func:`load_sidecar`) unless ``config.use_sidecar`` is False.
    config : AnalysisConfig, optional
        Settings; those given win over the sidecar's.

    Returns
    -------
    Analysis

    Warns
    -----
    UserWarning
        The video broke off mid-way (results cover the frames read); no complete stride
        found; the given incline disagrees with the one seen; a casing was lost often;
        the travel axis disagreed with the casings' motion; a perspective correction
        was refused (the casings do not behave as rigid bodies of one length).

    Raises
    ------
    VideoError
        Missing file, not a video, no frames.
    InputError
        No scale anywhere, bad settings, an unreadable sidecar, an ROI outside the frame,
        no casing colour found, only one casing visible, a travel axis that disagrees
        with the casings' motion even when measured along it.

    Examples
    --------
    >>> result = analyze_video("hdpe_forward.mp4", AnalysisConfig(px_per_m=2500))  # doctest: +SKIP
    >>> result.strides.groupby("direction")["length_m"].mean()  # doctest: +SKIP
    """
    config = config or AnalysisConfig()
    if not isinstance(config, AnalysisConfig):
        raise InputError(f"config must be an AnalysisConfig, not {type(config).__name__}")
    path = Path(path)
    info = probe_video(path)
    sidecar = load_sidecar(path) if config.use_sidecar else None
    config, sidecar_scale = _with_sidecar(config, sidecar)
    if not choose_scale(config.scale_sources(), ScaleSources.from_sidecar(sidecar_scale)).order:
        _calibrate(path, config, {}, info, np.array([]), np.array([1.0, 0.0]))  # raises the "no scale" error
    camera = None
    if config.camera is not None:
        from wormtrack.lens import load_camera

        camera = load_camera(config.camera)
        camera.check_size((info.width, info.height), path.name)
    # A casing hidden for more than two frames is looked for in the whole frame: its
    # last velocity was measured on a half-covered casing (a hand crossing it), and
    # extrapolating it sent the search window away while the casing stood still.
    track_config = TrackConfig(n_targets=2, color="yellow", roi=config.roi, start_s=config.start_s, end_s=config.end_s,
                               fps=config.fps, margin_px=config.margin_px, max_missing=2)
    track_config.check_video(info)

    acquisition, front_side = _acquire(path, config)
    config = dataclasses.replace(config, front_side=front_side)
    axis0 = _placement_axis(acquisition)
    track_config = dataclasses.replace(track_config, color=acquisition.color)
    tracks, notes = _track_casings(path, track_config, axis0, config.progress, acquisition, camera)
    frames, t_s, per = _measure_casings(tracks, axis0, config, front_side)
    u0, axis_record = axis0, _check_travel_axis(per, axis0, front_side)
    if axis_record["disagrees"]:
        # The casings' edges were measured along the wrong line: measure them again
        # along the line they move on.
        u0 = np.asarray(axis_record["motion_direction"])
        note = (f"the travel axis from the casings' placement ({axis_record['acquisition_angle_deg']:.1f} deg) "
                f"disagrees with their motion ({axis_record['motion_angle_deg']:.1f} deg) by "
                f"{axis_record['disagreement_deg']:.1f} deg; measuring along the direction of motion")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=2)
        tracks, renotes = _track_casings(path, track_config, u0, config.progress, acquisition, camera)
        notes += renotes
        frames, t_s, per = _measure_casings(tracks, u0, config, front_side)
        recheck = _check_travel_axis(per, u0, front_side)
        axis_record["remeasured_disagreement_deg"] = recheck["disagreement_deg"]
        if recheck["disagrees"]:
            raise InputError(
                f"{path.name}: the travel axis cannot be resolved: measured along the casings' motion "
                f"({axis_record['motion_angle_deg']:.1f} deg) they then move along {recheck['motion_angle_deg']:.1f} deg; "
                "check --roi and --front, and that the two targets are the robot's casings"
            )
    axis_record["used"] = "motion" if axis_record["disagrees"] else "acquisition"
    if not axis_record["motion_well_determined"]:
        note = (f"the casings' motion does not determine a direction (they moved {axis_record['motion_span_px']:.0f} px "
                "along their main direction): the travel axis from their placement is unchecked; are the tracked "
                "targets the robot's casings?")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=2)

    n_frames = len(frames)
    for which in ("back", "front"):
        seen = per[which]["ok"].mean() if n_frames else 0.0
        if per[which]["seen"].sum() == 0:
            raise InputError(f"{path.name}: only one casing visible (the {which} casing was never found); check --roi and --front")
        if seen < 0.5:
            warnings.warn(f"{path.name}: the {which} casing was seen in only {100 * seen:.0f} % of the frames", stacklevel=2)

    lengths = np.concatenate([per["back"]["length_px"], per["front"]["length_px"]])
    tracked = np.vstack([np.column_stack([per[w]["x_px"], per[w]["y_px"]]) for w in ("back", "front")])
    tracked = tracked[np.isfinite(tracked).all(axis=1)]
    reference_px = tracked.mean(axis=0) if len(tracked) else None
    with warnings.catch_warnings(record=True) as scale_notes:
        warnings.simplefilter("always")
        calibration, scale_source, resolved = _calibrate(path, config, sidecar_scale, info, lengths, u0, reference_px, camera)
    for note in scale_notes:
        notes.append(str(note.message))
        warnings.warn(str(note.message), stacklevel=2)
    aspect = config.pixel_aspect if config.pixel_aspect is not None else info.sample_aspect
    plane = _plane_record(calibration, reference_px, u0)
    if _models_perspective(calibration):
        # The plane's own homography (a board's many corners, or a marker that shows
        # perspective beyond its corners' noise) already maps the whole plane; the
        # 1-D correction along the axis knows nothing across it (measured on an
        # oblique render: 0.73 mm RMSE replacing the marker's homography, 0.33 mm with it).
        perspective = {"mode": config.perspective, "applied": False,
                       "reason": f"the {calibration.method}'s homography models the perspective of the plane"}
        if calibration.method == "marker" and config.perspective != "off":
            calibration, perspective = _refine_marker(calibration, per, u0, perspective)
    else:
        calibration, scale_source, perspective = _correct_perspective(
            calibration, scale_source, config, per, u0, aspect, _casing_length_mm(config, sidecar)
        )
    if perspective.get("applied"):
        # Scales from different places in a perspective view differ by the perspective
        # itself (9 % between a corner marker and the robot at 6 deg yaw): not a fault.
        for check in resolved.checks:
            check.pop("disagrees", None)
            check["note"] = "not compared: the scale changes across the view (perspective corrected from the casings)"
    else:
        for note in resolved.disagreements:
            notes.append(note)
            warnings.warn(note, stacklevel=2)
    if "warning" in perspective:
        notes.append(perspective["warning"])
        warnings.warn(f"{path.name}: {perspective['warning']}", stacklevel=2)

    metric = {}
    for which in ("back", "front"):
        mx, my = calibration.to_metres(per[which]["x_px"], per[which]["y_px"])
        metric[which] = np.column_stack([mx, my])
    both = np.vstack([metric["back"], metric["front"]])
    if np.isfinite(both).all(axis=1).sum() < 2:
        raise InputError(f"{path.name}: the casings were too rarely seen to measure anything")
    forward_hint = np.nanmean(metric["front"], axis=0) - np.nanmean(metric["back"], axis=0)
    origin, axis_m = estimate_travel_axis(both, toward=forward_hint)
    if axis_record["motion_well_determined"]:
        # The line the casings move along, not the line through where they sit.
        moves = np.vstack([metric[w] - np.nanmedian(metric[w], axis=0) for w in ("back", "front")])
        _, axis_m = estimate_travel_axis(moves, toward=axis_m)
    along = {w: (metric[w] - origin) @ axis_m for w in ("back", "front")}
    start_positions = {}
    for which in ("back", "front"):
        valid = np.flatnonzero(np.isfinite(along[which]))
        start_positions[which] = float(along[which][valid[0]])
    # Elevation of the forward direction above the calibrated frame's horizontal
    # (metric y points down like the image's for a scale, down the marker otherwise).
    elevation_deg = math.degrees(math.atan2(-axis_m[1], abs(axis_m[0])))
    incline = config.incline_deg
    incline_source = "given" if incline is not None else None
    if incline == "auto":
        incline, incline_source = elevation_deg, "detected"
    elif incline is not None and _marker_axes(calibration) and abs(float(incline) - elevation_deg) > 2.0:
        warnings.warn(
            f"{path.name}: incline {float(incline):.1f} deg given, but the casings move {elevation_deg:.1f} deg above "
            "the marker's horizontal; positions are measured along the direction of motion",
            stacklevel=2,
        )

    back_x = along["back"] - start_positions["back"]
    front_x = along["front"] - start_positions["front"]
    total = config.m_back + config.m_front
    trajectory = pd.DataFrame({
        "frame": frames.astype("int64"),
        "t_s": t_s,
        "back_x_m": back_x,
        "front_x_m": front_x,
        "cm_x_m": (config.m_back * back_x + config.m_front * front_x) / total,
        "back_ok": per["back"]["ok"].astype("int64"),
        "front_ok": per["front"]["ok"].astype("int64"),
        "back_x_px": per["back"]["x_px"],
        "back_y_px": per["back"]["y_px"],
        "front_x_px": per["front"]["x_px"],
        "front_y_px": per["front"]["y_px"],
        "back_length_px": per["back"]["length_px"],
        "front_length_px": per["front"]["length_px"],
    })
    fps_used = config.fps or info.fps
    events = detect_motion_events(trajectory, fps=fps_used)
    with warnings.catch_warnings(record=True) as stride_notes:
        warnings.simplefilter("always")
        strides = segment_strides(trajectory, fps=fps_used, m_back=config.m_back, m_front=config.m_front, events=events)
    for note in stride_notes:
        notes.append(str(note.message))
        warnings.warn(f"{path.name}: {note.message}", stacklevel=2)

    measured_mm = _measured_length_mm(calibration, per, u0)
    known_mm = _casing_length_mm(config, sidecar)
    if measured_mm is not None and known_mm is not None and abs(measured_mm / known_mm - 1.0) > 0.02:
        note = (f"the casings measure {measured_mm:.1f} mm on the calibrated plane, not the {known_mm:g} mm known: "
                f"the scale ({scale_source}) is off by about {100 * (measured_mm / known_mm - 1.0):+.1f} %")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=2)
    duration = float(t_s[-1] - t_s[0]) if n_frames > 1 else 0.0
    cm = trajectory["cm_x_m"].to_numpy()
    cm_valid = np.flatnonzero(np.isfinite(cm))
    net = float(cm[cm_valid[-1]] - cm[cm_valid[0]]) if cm_valid.size >= 2 else float("nan")
    net_time = float(t_s[cm_valid[-1]] - t_s[cm_valid[0]]) if cm_valid.size >= 2 else float("nan")
    summary = {
        "video": _video_record(info, fps_used),
        "sidecar": sidecar.get("_path") if sidecar else None,
        "settings": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("progress",)},
        "surface": config.surface,
        "front_side": front_side,
        "incline_deg": None if incline is None else float(incline),
        "incline_source": incline_source,
        "calibration": {**calibration.to_dict(), "source": scale_source, "scale": {**resolved.to_dict(), **plane},
                        "camera": camera.to_dict() if camera is not None else None, "perspective": perspective},
        "axis": {
            "image_direction": [float(v) for v in u0],
            "image_angle_deg": math.degrees(math.atan2(-u0[1], u0[0])),
            "metric_direction": [float(v) for v in axis_m],
            "elevation_deg": elevation_deg,
            "origin_m": [float(v) for v in origin],
            "check": axis_record,
        },
        "tracking": {
            "color": {"name": acquisition.color.name, "hsv": acquisition.color.spec},
            "edge": config.edge,
            "frames_analysed": int(n_frames),
            "complete": not any("broke off" in n for n in notes),
            "back_fraction_seen": float(per["back"]["ok"].mean()) if n_frames else 0.0,
            "front_fraction_seen": float(per["front"]["ok"].mean()) if n_frames else 0.0,
            "back_start_along_m": start_positions["back"],
            "front_start_along_m": start_positions["front"],
            "casing_length_px": float(np.nanmedian(lengths)) if np.isfinite(lengths).any() else None,
            "casing_length_mm": measured_mm,
            "noise_m": events.attrs.get("noise_m"),
            "motion_threshold_m": events.attrs.get("threshold_m"),
            "full_frame_searches": int(tracks.attrs.get("full_searches", 0)),
            "acquisition": acquisition.to_dict(),
        },
        "motion": {
            "duration_s": duration,
            "net_cm_displacement_m": net,
            "mean_cm_speed_m_s": net / net_time if net_time and math.isfinite(net_time) and net_time > 0 else float("nan"),
            "n_strokes": int(events["major"].sum()) if len(events) else 0,
        },
        "strides": summarize_strides(strides),
        "n_strides": int(len(strides)),
        "warnings": notes,
    }
    return Analysis(trajectory, strides, summary, calibration, events, info, config, acquisition)


# ---------------------------------------------------------------------------------
# Outputs


def save_analysis(
    analysis: Analysis,
    out_dir: str | os.PathLike,
    *,
    overlay: bool | None = None,
    mcap: bool | None = None,
) -> dict[str, Path]:
    """Write ``trajectory.csv``, ``strides.csv``, ``summary.json``, ``trajectory.png``,
    ``targets.png`` (the frame the casings were found in, labelled) (and ``overlay.mp4``,
    ``results.mcap``) into ``out_dir``, each atomically.

    ``overlay`` / ``mcap`` default to the analysis' config. Returns the paths written.
    """
    from wormtrack.outputs import provenance, save_csv, save_figure, save_json

    out = Path(out_dir)
    config = analysis.config
    overlay = config.overlay if overlay is None else overlay
    mcap = config.mcap if mcap is None else mcap
    files: dict[str, Path] = {}
    files["trajectory.csv"] = save_csv(out / "trajectory.csv", analysis.trajectory)
    files["strides.csv"] = save_csv(out / "strides.csv", analysis.strides[list(STRIDE_COLUMNS)])
    files["trajectory.png"] = save_figure(out / "trajectory.png", analysis.plot())
    if analysis.acquisition is not None:
        files["targets.png"] = save_figure(out / "targets.png", plot_acquisition(analysis.acquisition, title=analysis.video.path.name))
    if overlay:
        files["overlay.mp4"] = write_overlay(analysis, out / "overlay.mp4")
    if mcap:
        try:
            from wormtrack.mcap_io import save_results_mcap
        except ImportError:  # pragma: no cover - mcap_io ships with the package
            warnings.warn("wormtrack.mcap_io is not available: results.mcap not written", stacklevel=2)
        else:
            metadata = {"video": analysis.video.path.name, "calibration": analysis.summary["calibration"]["method"],
                        "px_per_m": analysis.calibration.px_per_m, "front_side": analysis.summary["front_side"]}
            files["results.mcap"] = save_results_mcap(out / "results.mcap", trajectory=analysis.trajectory,
                                                      strides=analysis.strides, metadata=metadata)
    summary = {
        "provenance": provenance(settings=analysis.summary["settings"], inputs={"video": analysis.video.path}),
        **analysis.summary,
        "files": sorted([*files, "summary.json"]),
    }
    files["summary.json"] = save_json(out / "summary.json", summary)
    return files


def write_overlay(analysis: Analysis, path: str | os.PathLike) -> Path:
    """``overlay.mp4``: the video with each casing's tracked point, axis and stride count drawn."""
    import cv2

    from wormtrack.video import write_video

    traj = analysis.trajectory.set_index("frame")
    config = analysis.config
    u = np.asarray(analysis.summary["axis"]["image_direction"])
    n = np.array([-u[1], u[0]])
    starts = analysis.strides["t_start_s"].to_numpy() if len(analysis.strides) else np.array([])
    colours = {"back": (255, 128, 0), "front": (0, 0, 255)}

    def frames():
        for frame in iter_frames(analysis.video.path, start_s=config.start_s, end_s=config.end_s, fps=config.fps):
            image = frame.image.copy()
            if frame.index in traj.index:
                row = traj.loc[frame.index]
                for which, colour in colours.items():
                    x, y = row[f"{which}_x_px"], row[f"{which}_y_px"]
                    if not (np.isfinite(x) and np.isfinite(y)):
                        continue
                    half = 0.5 * (row[f"{which}_length_px"] if np.isfinite(row[f"{which}_length_px"]) else 20.0)
                    a = (x - half * u[0], y - half * u[1])
                    b = (x + half * u[0], y + half * u[1])
                    for end in (a, b):
                        p0 = (int(round(end[0] - 12 * n[0])), int(round(end[1] - 12 * n[1])))
                        p1 = (int(round(end[0] + 12 * n[0])), int(round(end[1] + 12 * n[1])))
                        cv2.line(image, p0, p1, colour, 1, cv2.LINE_AA)
                    cv2.circle(image, (int(round(x)), int(round(y))), 3, colour, -1, cv2.LINE_AA)
                    cv2.putText(image, which[0].upper(), (int(round(x)) - 4, int(round(y)) - 16), cv2.FONT_HERSHEY_SIMPLEX,
                                0.5, colour, 1, cv2.LINE_AA)
                text = f"t={frame.t_s:6.2f}s  stride {int((starts <= frame.t_s).sum())}/{len(starts)}"
                cv2.putText(image, text, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 2, cv2.LINE_AA)
                cv2.putText(image, text, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
            if image.shape[0] % 2 or image.shape[1] % 2:
                image = image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2]
            yield image

    fps = config.fps or analysis.video.fps
    # A visual check, not data: x264's lookahead makes it 2-3x smaller and faster, and
    # its bytes need not repeat from run to run.
    return write_video(path, frames(), fps, crf=23, options={"preset": "veryfast"}, deterministic=False)


def plot_trajectory(
    trajectory: pd.DataFrame,
    strides: pd.DataFrame | None = None,
    *,
    zoom_s: tuple[float, float] | None = None,
    title: str | None = None,
    ax=None,
):
    """Figure 11 of the paper: both casings' displacements over time, strides marked, and a close-up.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` (and ``cm_x_m``), as :func:`analyze_video` makes.
    strides : DataFrame, optional
        Stride table; each stride is shaded (forward blue, backward orange) and its
        start marked.
    zoom_s : (start, end), optional
        Close-up window; default two strides from the middle of the run (or the first
        quarter of the run when there are no strides).
    ax : pair of Axes, optional
        Where to draw (full view, close-up); default a new figure.

    Returns
    -------
    Figure
    """
    import matplotlib.pyplot as plt

    from wormtrack.plots import BACK_COLOR, CM_COLOR, FRONT_COLOR

    t = trajectory["t_s"].to_numpy()
    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    else:
        axes = list(ax)
        fig = axes[0].figure
    strides = strides if strides is not None else empty_stride_table()
    if zoom_s is None:
        if len(strides) >= 2:
            mid = len(strides) // 2 - 1
            zoom_s = (float(strides["t_start_s"].iloc[mid]) - 0.3, float(strides["t_end_s"].iloc[mid + 1]) + 0.3)
        elif t.size:
            zoom_s = (float(t[0]), float(t[0] + max((t[-1] - t[0]) / 4, 1e-9)))
        else:
            zoom_s = (0.0, 1.0)
    window = (t >= zoom_s[0]) & (t <= zoom_s[1])
    for axis, mask in ((axes[0], slice(None)), (axes[1], window)):
        for column, colour, label, width in (
            ("back_x_m", BACK_COLOR, "back casing", 1.2),
            ("front_x_m", FRONT_COLOR, "front casing", 1.2),
            ("cm_x_m", CM_COLOR, "centre of mass", 0.8),
        ):
            if column in trajectory:
                axis.plot(t[mask], 1e3 * trajectory[column].to_numpy()[mask], color=colour, lw=width, label=label)
        for row in strides.itertuples():
            colour = "tab:blue" if row.direction > 0 else "tab:orange"
            if row.t_end_s >= zoom_s[0] or axis is axes[0]:
                axis.axvspan(row.t_start_s, row.t_end_s, color=colour, alpha=0.06 if row.stride % 2 else 0.14, lw=0)
                axis.axvline(row.t_start_s, color=colour, lw=0.6, alpha=0.6)
        axis.set_xlabel("time (s)")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("displacement (mm)")
    axes[0].axvspan(*zoom_s, color="0.5", alpha=0.12, lw=0)
    axes[1].set_xlim(*zoom_s)
    axes[1].set_title("close-up", fontsize=9)
    n_fwd = int((strides["direction"] > 0).sum()) if len(strides) else 0
    n_bwd = int((strides["direction"] < 0).sum()) if len(strides) else 0
    axes[0].set_title(f"{title + ': ' if title else ''}{n_fwd} forward, {n_bwd} backward strides", fontsize=10)
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig
