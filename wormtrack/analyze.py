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
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.acquire import Acquisition, AcquireConfig, AcquisitionError, acquire_video, plot_acquisition
from wormtrack.calibrate import Calibration, ScaleSources, choose_scale, resolve_scale
from wormtrack.casings import (
    _check_travel_axis,
    _correct_perspective,
    _measure_casings,
    _measured_length_mm,
    _models_perspective,
    _refine_marker,
    _undistort_tracks,
)
from wormtrack.errors import InputError, TruncatedVideoWarning, check_all
from wormtrack.fiducials import resolve_dictionary
from wormtrack.follow import parse_seeds
from wormtrack.schema import TRAJECTORY_COLUMNS
from wormtrack.sidecar import SIDECAR_KEYS, load_sidecar
from wormtrack.strides import STRIDE_COLUMNS, detect_motion_events, segment_strides, summarize_strides
from wormtrack.track import ColorModel, TrackConfig, parse_roi, track_targets
from wormtrack.travel_axis import estimate_travel_axis
from wormtrack.video import VideoInfo, iter_frames, probe_video

__all__ = [
    "AnalysisConfig",
    "Analysis",
    "TRAJECTORY_COLUMNS",
    "SIDECAR_KEYS",
    "load_sidecar",
    "analyze_video",
    "save_analysis",
]


def __getattr__(name: str):
    # The figure-11 plot lives with every other plot; its old place still finds it.
    if name == "plot_trajectory":
        from wormtrack.plots import plot_trajectory

        return plot_trajectory
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
            return None if ok else f"`{name}` must be a positive number, not {value!r}"

        incline = self.incline_deg
        incline_ok = incline is None or incline == "auto" or (
            isinstance(incline, (int, float)) and math.isfinite(incline) and -60 < incline < 60
        )
        problems = [positive(n) for n in ("px_per_m", "marker_mm", "casing_length_mm", "square_mm", "fps", "pixel_aspect",
                                          "m_back", "m_front")]
        problems += [
            None if self.front_side in (None, "right", "left") else f"`front_side` must be 'right' or 'left', not {self.front_side!r}",
            None if self.edge in ("centre", "rear", "front", "left", "right", "centroid") else f"unknown `edge` {self.edge!r}",
            None if self.start_s is None or (math.isfinite(self.start_s) and self.start_s >= 0) else f"`start_s` must be >= 0, not {self.start_s}",
            None if self.start_s is None or self.end_s is None or self.end_s > self.start_s
            else f"`end_s` ({self.end_s}) must be after `start_s` ({self.start_s})",
            None if incline_ok else f"`incline_deg` must be a number in (-60, 60) or 'auto', not {incline!r}",
            None if 0 < self.max_length_change < 1 else "`max_length_change` must lie in (0, 1)",
            None if self.perspective in ("auto", "on", "off") else f"`perspective` must be 'auto', 'on' or 'off', not {self.perspective!r}",
            None if self.marker_dict is None or self.marker_mm is not None else "marker_dict needs marker_mm (the marker's side)",
            None if self.seeds is None or len(self.seeds) == 2 else f"give two seeds (back casing first), not {len(self.seeds)}",
            None if isinstance(self.seed_frame, int) and not isinstance(self.seed_frame, bool) and self.seed_frame >= 0
            else f"`seed_frame` must be an integer >= 0, not {self.seed_frame!r}",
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
        """The figure-11 view; see :func:`wormtrack.plots.plot_trajectory`."""
        from wormtrack.plots import plot_trajectory

        return plot_trajectory(self.trajectory, self.strides, zoom_s=zoom_s, title=self.video.path.name)


# ---------------------------------------------------------------------------------
# Sidecar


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
                "give `color` (e.g. yellow or H1,S1,V1:H2,S2,V2), `seeds` or a `roi` around the robot"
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
                   acquisition: Acquisition, camera=None) -> tuple[pd.DataFrame, list[str], bool]:
    """Both casings, from where ``acquisition`` found them, tracked with their edges measured
    along ``axis`` (undistorted through ``camera``, a lens model, when given); the tracker's
    warnings (re-issued, of their own classes); whether the video broke off."""
    track_config = dataclasses.replace(track_config, extent_axis=(float(axis[0]), float(axis[1])))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tracks = track_targets(path, track_config, progress=progress, acquisition=acquisition)
    for w in caught:
        warnings.warn(w.message, stacklevel=4)
    return (_undistort_tracks(tracks, camera, axis) if camera is not None else tracks), [str(w.message) for w in caught], \
        any(issubclass(w.category, TruncatedVideoWarning) for w in caught)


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


def _marker_axes(calibration: Calibration) -> bool:
    """Whether the metric axes are the marker's (its homography, or a line map turned to it)."""
    return calibration.method in ("marker", "board") or calibration.details.get("scale_source") == "marker sides"


def _casing_length_mm(config: AnalysisConfig, sidecar: dict[str, Any] | None) -> float | None:
    """The casing length known for a perspective fit: given, else the sidecar's."""
    if config.casing_length_mm is not None:
        return config.casing_length_mm
    return (sidecar or {}).get("casing_length_mm")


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
    setup = _set_up(path, config)
    notes: list[str] = []
    casings = _follow_casings(path, setup, notes)
    setup = dataclasses.replace(setup, config=dataclasses.replace(setup.config, front_side=casings.front_side))
    plane = _calibrate_plane(path, setup, casings, notes)
    positions = _positions(path, setup.config, plane.calibration, casings)
    trajectory = _trajectory_table(casings, positions, setup.config)
    fps_used = setup.config.fps or setup.info.fps
    events = detect_motion_events(trajectory, fps=fps_used)
    with warnings.catch_warnings(record=True) as stride_notes:
        warnings.simplefilter("always")
        strides = segment_strides(trajectory, fps=fps_used, m_back=setup.config.m_back, m_front=setup.config.m_front,
                                  events=events)
    for note in stride_notes:
        notes.append(str(note.message))
        warnings.warn(f"{path.name}: {note.message}", stacklevel=2)
    measured_mm = _measured_length_mm(plane.calibration, casings.per, casings.axis)
    known_mm = _casing_length_mm(setup.config, setup.sidecar)
    if measured_mm is not None and known_mm is not None and abs(measured_mm / known_mm - 1.0) > 0.02:
        note = (f"the casings measure {measured_mm:.1f} mm on the calibrated plane, not the {known_mm:g} mm known: "
                f"the scale ({plane.source}) is off by about {100 * (measured_mm / known_mm - 1.0):+.1f} %")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=2)
    summary = _summary(setup, casings, plane, positions, trajectory, strides, events, measured_mm, notes)
    return Analysis(trajectory, strides, summary, plane.calibration, events, setup.info, setup.config, casings.acquisition)


@dataclass(frozen=True)
class _Setup:
    """The settings of one analysis once the sidecar, the lens and the video are read."""

    config: AnalysisConfig
    info: VideoInfo
    sidecar: dict[str, Any] | None
    sidecar_scale: dict[str, Any]
    camera: Any
    track_config: TrackConfig


def _set_up(path: Path, config: AnalysisConfig) -> _Setup:
    """The sidecar's defaults applied, a scale checked to exist, the lens model loaded, the tracker's settings."""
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
    return _Setup(config, info, sidecar, sidecar_scale, camera, track_config)


@dataclass(frozen=True)
class _Casings:
    """Both casings followed through the video and measured along the travel axis."""

    acquisition: Acquisition
    front_side: str
    tracks: pd.DataFrame
    frames: np.ndarray
    t_s: np.ndarray
    per: dict[str, dict[str, np.ndarray]]
    axis: np.ndarray
    axis_record: dict[str, Any]
    complete: bool


def _follow_casings(path: Path, setup: _Setup, notes: list[str]) -> _Casings:
    """Acquire, track and measure both casings; the travel axis checked against their motion
    (measured again along the motion when the two disagree). ``setup.config``'s front side
    is the one found."""
    config = setup.config
    acquisition, front_side = _acquire(path, config)
    axis0 = _placement_axis(acquisition)
    track_config = dataclasses.replace(setup.track_config, color=acquisition.color)
    measure = {"edge": config.edge, "max_length_change": config.max_length_change}
    tracks, track_notes, truncated = _track_casings(path, track_config, axis0, config.progress, acquisition, setup.camera)
    notes += track_notes
    frames, t_s, per = _measure_casings(tracks, axis0, front_side, **measure)
    u0, axis_record = axis0, _check_travel_axis(per, axis0, front_side)
    if axis_record["disagrees"]:
        # The casings' edges were measured along the wrong line: measure them again
        # along the line they move on.
        u0 = np.asarray(axis_record["motion_direction"])
        note = (f"the travel axis from the casings' placement ({axis_record['acquisition_angle_deg']:.1f} deg) "
                f"disagrees with their motion ({axis_record['motion_angle_deg']:.1f} deg) by "
                f"{axis_record['disagreement_deg']:.1f} deg; measuring along the direction of motion")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=3)
        tracks, renotes, truncated = _track_casings(path, track_config, u0, config.progress, acquisition, setup.camera)
        notes += renotes
        frames, t_s, per = _measure_casings(tracks, u0, front_side, **measure)
        recheck = _check_travel_axis(per, u0, front_side)
        axis_record["remeasured_disagreement_deg"] = recheck["disagreement_deg"]
        if recheck["disagrees"]:
            raise InputError(
                f"{path.name}: the travel axis cannot be resolved: measured along the casings' motion "
                f"({axis_record['motion_angle_deg']:.1f} deg) they then move along {recheck['motion_angle_deg']:.1f} deg; "
                "check `roi` and `front_side`, and that the two targets are the robot's casings"
            )
    axis_record["used"] = "motion" if axis_record["disagrees"] else "acquisition"
    if not axis_record["motion_well_determined"]:
        note = (f"the casings' motion does not determine a direction (they moved {axis_record['motion_span_px']:.0f} px "
                "along their main direction): the travel axis from their placement is unchecked; are the tracked "
                "targets the robot's casings?")
        notes.append(note)
        warnings.warn(f"{path.name}: {note}", stacklevel=3)
    for which in ("back", "front"):
        seen = per[which]["ok"].mean() if len(frames) else 0.0
        if per[which]["seen"].sum() == 0:
            raise InputError(f"{path.name}: only one casing visible (the {which} casing was never found); check `roi` and `front_side`")
        if seen < 0.5:
            warnings.warn(f"{path.name}: the {which} casing was seen in only {100 * seen:.0f} % of the frames", stacklevel=3)
    return _Casings(acquisition, front_side, tracks, frames, t_s, per, u0, axis_record, not truncated)


@dataclass(frozen=True)
class _Plane:
    """The calibration used, where its scale came from, the scale rule's record and the perspective's."""

    calibration: Calibration
    source: str
    resolved: Any
    record: dict[str, Any]
    perspective: dict[str, Any]
    lengths_px: np.ndarray


def _calibrate_plane(path: Path, setup: _Setup, casings: _Casings, notes: list[str]) -> _Plane:
    """The plane calibration by the scale rule, then the perspective: a marker's homography
    refined by the casings' constant length, or the 1-D correction along the axis from it."""
    config, per, u0 = setup.config, casings.per, casings.axis
    lengths = np.concatenate([per["back"]["length_px"], per["front"]["length_px"]])
    tracked = np.vstack([np.column_stack([per[w]["x_px"], per[w]["y_px"]]) for w in ("back", "front")])
    tracked = tracked[np.isfinite(tracked).all(axis=1)]
    reference_px = tracked.mean(axis=0) if len(tracked) else None
    with warnings.catch_warnings(record=True) as scale_notes:
        warnings.simplefilter("always")
        calibration, scale_source, resolved = _calibrate(path, config, setup.sidecar_scale, setup.info, lengths, u0,
                                                         reference_px, setup.camera)
    for note in scale_notes:
        notes.append(str(note.message))
        warnings.warn(str(note.message), stacklevel=3)
    aspect = config.pixel_aspect if config.pixel_aspect is not None else setup.info.sample_aspect
    record = _plane_record(calibration, reference_px, u0)
    if _models_perspective(calibration):
        # The plane's own homography (a board's many corners, or a marker that shows
        # perspective beyond its corners' noise) already maps the whole plane; the
        # 1-D correction along the axis knows nothing across it (measured on an
        # oblique render: 0.73 mm RMSE replacing the marker's homography, 0.33 mm with it).
        perspective = {"mode": config.perspective, "applied": False,
                       "reason": f"the {calibration.method}'s homography models the perspective of the plane"}
        if calibration.method == "marker" and config.perspective != "off":
            calibration, perspective = _refine_marker(calibration, per, u0, perspective)
            record = _plane_record(calibration, reference_px, u0)  # the scale the positions are measured with
    else:
        calibration, scale_source, perspective = _correct_perspective(
            calibration, scale_source, config.perspective, per, u0, aspect, _casing_length_mm(config, setup.sidecar)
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
            warnings.warn(note, stacklevel=3)
    if "warning" in perspective:
        notes.append(perspective["warning"])
        warnings.warn(f"{path.name}: {perspective['warning']}", stacklevel=3)
    return _Plane(calibration, scale_source, resolved, record, perspective, lengths)


def _positions(path: Path, config: AnalysisConfig, calibration: Calibration, casings: _Casings) -> dict[str, Any]:
    """Each casing's displacement along the travel axis on the plane, the axis, and the incline."""
    per = casings.per
    metric = {}
    for which in ("back", "front"):
        mx, my = calibration.to_metres(per[which]["x_px"], per[which]["y_px"])
        metric[which] = np.column_stack([mx, my])
    both = np.vstack([metric["back"], metric["front"]])
    if np.isfinite(both).all(axis=1).sum() < 2:
        raise InputError(f"{path.name}: the casings were too rarely seen to measure anything")
    forward_hint = np.nanmean(metric["front"], axis=0) - np.nanmean(metric["back"], axis=0)
    origin, axis_m = estimate_travel_axis(both, toward=forward_hint)
    if casings.axis_record["motion_well_determined"]:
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
            stacklevel=3,
        )
    return {"origin": origin, "axis_m": axis_m, "start": start_positions, "elevation_deg": elevation_deg,
            "incline": incline, "incline_source": incline_source,
            "back_x": along["back"] - start_positions["back"], "front_x": along["front"] - start_positions["front"]}


def _trajectory_table(casings: _Casings, positions: dict[str, Any], config: AnalysisConfig) -> pd.DataFrame:
    """:data:`TRAJECTORY_COLUMNS` (:mod:`wormtrack.schema`), then the casings' image positions and lengths."""
    per = casings.per
    back_x, front_x = positions["back_x"], positions["front_x"]
    total = config.m_back + config.m_front
    table = pd.DataFrame({
        "frame": casings.frames.astype("int64"),
        "t_s": casings.t_s,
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
    return table


def _summary(setup: _Setup, casings: _Casings, plane: _Plane, positions: dict[str, Any], trajectory: pd.DataFrame,
             strides: pd.DataFrame, events: pd.DataFrame, measured_mm: float | None, notes: list[str]) -> dict[str, Any]:
    """What ``summary.json`` holds, less provenance."""
    config, per, u0, t_s = setup.config, casings.per, casings.axis, casings.t_s
    n_frames = len(casings.frames)
    fps_used = config.fps or setup.info.fps
    lengths = plane.lengths_px
    duration = float(t_s[-1] - t_s[0]) if n_frames > 1 else 0.0
    cm = trajectory["cm_x_m"].to_numpy()
    cm_valid = np.flatnonzero(np.isfinite(cm))
    net = float(cm[cm_valid[-1]] - cm[cm_valid[0]]) if cm_valid.size >= 2 else float("nan")
    net_time = float(t_s[cm_valid[-1]] - t_s[cm_valid[0]]) if cm_valid.size >= 2 else float("nan")
    incline = positions["incline"]
    camera = setup.camera
    return {
        "video": _video_record(setup.info, fps_used),
        "sidecar": setup.sidecar.get("_path") if setup.sidecar else None,
        "settings": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("progress",)},
        "surface": config.surface,
        "front_side": casings.front_side,
        "incline_deg": None if incline is None else float(incline),
        "incline_source": positions["incline_source"],
        "calibration": {**plane.calibration.to_dict(), "source": plane.source, "scale": {**plane.resolved.to_dict(), **plane.record},
                        "camera": camera.to_dict() if camera is not None else None, "perspective": plane.perspective},
        "axis": {
            "image_direction": [float(v) for v in u0],
            "image_angle_deg": math.degrees(math.atan2(-u0[1], u0[0])),
            "metric_direction": [float(v) for v in positions["axis_m"]],
            "elevation_deg": positions["elevation_deg"],
            "origin_m": [float(v) for v in positions["origin"]],
            "check": casings.axis_record,
        },
        "tracking": {
            "color": {"name": casings.acquisition.color.name, "hsv": casings.acquisition.color.spec},
            "edge": config.edge,
            "frames_analysed": int(n_frames),
            "complete": casings.complete,
            "back_fraction_seen": float(per["back"]["ok"].mean()) if n_frames else 0.0,
            "front_fraction_seen": float(per["front"]["ok"].mean()) if n_frames else 0.0,
            "back_start_along_m": positions["start"]["back"],
            "front_start_along_m": positions["start"]["front"],
            "casing_length_px": float(np.nanmedian(lengths)) if np.isfinite(lengths).any() else None,
            "casing_length_mm": measured_mm,
            "noise_m": events.attrs.get("noise_m"),
            "motion_threshold_m": events.attrs.get("threshold_m"),
            "full_frame_searches": int(casings.tracks.attrs.get("full_searches", 0)),
            "acquisition": casings.acquisition.to_dict(),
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
    ``targets.png`` (the frame the casings were found in, labelled), ``anchors.csv`` and
    ``gait.png`` (each casing's stance and swing) (and ``overlay.mp4``, ``results.mcap``)
    into ``out_dir``, each atomically.

    Parameters
    ----------
    analysis : Analysis
        What :func:`analyze_video` returned.
    out_dir : str or PathLike
        The output folder (made when missing).
    overlay, mcap : bool, optional
        Also write ``overlay.mp4`` / ``results.mcap``; default the analysis' config.

    Returns
    -------
    dict
        The paths written, by file name.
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
    # The casings as anchors (the N = 2 case of any crawler): their stance and swing.
    from wormtrack.analyze_anchors import gait_of_trajectory
    from wormtrack.plots import plot_gait_diagram

    gait = gait_of_trajectory(analysis.trajectory)
    files["anchors.csv"] = save_csv(out / "anchors.csv", gait.intervals)
    files["gait.png"] = save_figure(out / "gait.png", plot_gait_diagram(gait.intervals, cycles=gait.cycles))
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

