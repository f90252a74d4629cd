"""Tracking a video: find the targets in every frame and keep their identities.

The stages, each in its own module:

1. :mod:`wormtrack.video` decodes the frames (in a background thread, kept in their
   4:2:0 planes where only windows are looked at);
2. :mod:`wormtrack.acquire` chooses the targets and the colour box that finds them
   (the moving, compact, distinct objects of the colour), unless the colour given
   finds exactly the targets in the first frame;
3. :mod:`wormtrack.blobs` finds the colour's blobs and measures them sub-pixel with a
   soft mask that is linear in colour; the box is applied to each window as lit like
   the first frame (:mod:`wormtrack.lighting`, the light measured on the background),
   so a light that dims, brightens, flickers or takes a cast keeps the targets;
4. :mod:`wormtrack.linking` links the detections from frame to frame.

:func:`track_targets` runs them over a video and returns the one long table of
tracking output (:data:`wormtrack.schema.TRACK_COLUMNS`); seeded objects
(:mod:`wormtrack.follow`) and fiducial tags (:mod:`wormtrack.fiducials`) give the same
table. :func:`save_tracks` writes it as ``tracks.csv`` (positions in metres beside the
pixels, :data:`wormtrack.schema.TRACK_FILE_COLUMNS`) with ``tracks.json`` and
``targets.png``.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from wormtrack.acquire import AcquireConfig, AcquisitionError, acquire_video
from wormtrack.blobs import (
    PRESETS,
    Blob,
    ColorModel,
    Extent,
    blob_extent,
    detect_blobs,
    learn_color,
    measure_extent_along_axis,
    soft_weights,
    unit_axis,
)
from wormtrack.errors import InputError, check_all
from wormtrack.fiducials import TagTrackConfig, display_name, track_tags
from wormtrack.follow import FollowConfig, parse_seeds, track_seeded
from wormtrack.linking import Tracker, assign_min_cost
from wormtrack.outputs import provenance, save_csv, save_figure, save_json
from wormtrack.schema import EXTENT_COLUMNS, TRACK_COLUMNS, TRACK_FILE_COLUMNS
from wormtrack.video import Frame, VideoInfo, check_roi_fits, decode_lazily, fps_problem, frame_progress, iter_frames, parse_roi, probe_video

__all__ = [
    "TrackConfig",
    "track_targets",
    "tracks_in_metres",
    "save_tracks",
    # The stages' names, importable from here as before the split.
    "ColorModel",
    "Blob",
    "Extent",
    "PRESETS",
    "parse_roi",
    "check_roi_fits",
    "learn_color",
    "detect_blobs",
    "soft_weights",
    "blob_extent",
    "measure_extent_along_axis",
    "assign_min_cost",
]


@dataclass(frozen=True)
class TrackConfig:
    """Settings of :func:`track_targets`.

    Parameters
    ----------
    n_targets : int, optional
        Number of targets of the colour to follow (default 1; with ``seeds``, the
        number of seeds, and any other value is an error).
    color : ColorModel or str
        A :class:`ColorModel` or a spec for :meth:`ColorModel.parse` (``"yellow"``,
        ``"auto"``, ``"auto:yellow"``, ``"H1,S1,V1:H2,S2,V2"``).
    roi : (x, y, w, h) or str, optional
        Track only inside this rectangle (pixels); must lie inside the frame.
    start_s, end_s : float, optional
        Time span (on the output time scale, after ``fps``).
    fps : float, optional
        Frame-rate override (slow-motion footage), see :func:`wormtrack.video.iter_frames`.
    search_px : float
        Margin (pixels) searched around each target's predicted box; multiplied by
        1 + the frames it has been unseen, up to 4 (and by 4 until its velocity is
        known).
    max_missing : int
        Frames a target may stay unseen before the whole frame is searched again.
    min_area_px : float
        Smallest hard-mask blob taken as a target.
    max_jump_px : float, optional
        Largest distance between prediction and detection accepted (default: the
        search window).
    margin_px : int
        Soft-mask margin around the hard mask (edge blur width), pixels.
    extent_axis : (u_x, u_y), optional
        When given, each detection's extent along this axis is measured too (columns
        ``lo_px``, ``hi_px`` along the axis, see :class:`Extent`).
    order : {"x", "y"}
        Targets first seen together are numbered 0, 1, ... by increasing x (or y).
    learn_frames : int
        Frames from the start an ``auto`` colour is first fitted to; kept when it
        isolates the targets chosen over the span (:func:`wormtrack.acquire.acquire_targets`).
    seeds : sequence of (x, y) or str, optional
        One point on each object to follow (pixels, OpenCV pixel centres), or
        ``"X,Y;X,Y"``. Seeded targets are followed by their appearance
        (:mod:`wormtrack.follow`), whatever their colour: ``color`` is then not used.
    seed_frame : int
        Video frame index the seeds were taken in (default 0); it must lie in the
        tracked span. Earlier frames are tracked backward from it.
    follow : FollowConfig
        Settings of the seeded tracker.
    """

    n_targets: int | None = None
    color: ColorModel | str = "yellow"
    roi: tuple[int, int, int, int] | str | None = None
    start_s: float | None = None
    end_s: float | None = None
    fps: float | None = None
    search_px: float = 24.0
    max_missing: int = 15
    min_area_px: float = 6.0
    max_jump_px: float | None = None
    margin_px: int = 3
    extent_axis: tuple[float, float] | None = None
    order: Literal["x", "y"] = "x"
    learn_frames: int = 5
    seeds: tuple[tuple[float, float], ...] | str | None = None
    seed_frame: int = 0
    follow: FollowConfig = FollowConfig()

    def __post_init__(self) -> None:
        seeds = parse_seeds(self.seeds)
        object.__setattr__(self, "seeds", seeds)
        seed_problem = None
        if seeds is not None:
            if self.n_targets is not None and self.n_targets != len(seeds):
                seed_problem = f"{len(seeds)} seed(s) given but n_targets = {self.n_targets}: with seeds, the targets are the seeds"
            object.__setattr__(self, "n_targets", len(seeds))
        elif self.n_targets is None:
            object.__setattr__(self, "n_targets", 1)
        color = ColorModel.parse(self.color)
        object.__setattr__(self, "color", color)
        object.__setattr__(self, "roi", parse_roi(self.roi))
        problems = [
            None if isinstance(self.n_targets, (int, np.integer)) and self.n_targets >= 1 else f"n_targets must be an integer >= 1, not {self.n_targets!r}",
            fps_problem(self.fps),
            None if self.start_s is None or self.start_s >= 0 else f"start_s must be >= 0, not {self.start_s}",
            None if self.start_s is None or self.end_s is None or self.end_s > self.start_s else f"end_s ({self.end_s}) must be after start_s ({self.start_s})",
            None if self.search_px > 0 else f"search_px must be positive, not {self.search_px}",
            None if self.max_missing >= 0 else f"max_missing must be >= 0, not {self.max_missing}",
            None if self.min_area_px > 0 else f"min_area_px must be positive, not {self.min_area_px}",
            None if self.max_jump_px is None or self.max_jump_px > 0 else f"max_jump_px must be positive, not {self.max_jump_px}",
            None if 1 <= self.margin_px <= 20 else f"margin_px must be 1-20, not {self.margin_px}",
            None if self.order in ("x", "y") else f"order must be 'x' or 'y', not {self.order!r}",
            None if self.learn_frames >= 1 else f"learn_frames must be >= 1, not {self.learn_frames}",
            seed_problem,
            None if isinstance(self.seed_frame, (int, np.integer)) and self.seed_frame >= 0 else f"seed_frame must be an integer >= 0, not {self.seed_frame!r}",
            None if isinstance(self.follow, FollowConfig) else f"follow must be a FollowConfig, not {type(self.follow).__name__}",
            None if seeds is None or self.roi is None else "seeds and roi cannot be combined: a seeded target is searched for around itself",
        ]
        if self.extent_axis is not None:
            try:
                object.__setattr__(self, "extent_axis", tuple(float(v) for v in unit_axis(self.extent_axis)))
            except InputError as error:
                problems.append(str(error))
        check_all(problems, context="track settings")

    def check_video(self, info: VideoInfo) -> None:
        """Raise :class:`InputError` if the ROI does not fit ``info``'s frames."""
        check_roi_fits(self.roi, info)


def track_targets(
    path: str | os.PathLike,
    config: TrackConfig | TagTrackConfig = TrackConfig(),
    *,
    progress: bool | None = None,
    acquisition=None,
) -> pd.DataFrame:
    """Track ``config.n_targets`` targets of one colour through a video, or the objects
    under ``config.seeds`` by their appearance (:func:`wormtrack.follow.track_seeded`).

    Parameters
    ----------
    path : str or PathLike
        The video.
    config : TrackConfig or TagTrackConfig
        What to track and how. A :class:`wormtrack.fiducials.TagTrackConfig` follows
        fiducial tags instead, one target per tag id: see
        :func:`wormtrack.fiducials.track_tags` for its table.
    progress : bool, optional
        Show a progress bar (tqdm, on stderr). Default: only when stderr is a terminal
        and the video is longer than 5 s.
    acquisition : wormtrack.acquire.Acquisition, optional
        The targets and colour box already chosen (:func:`wormtrack.acquire.acquire_video`);
        by default they are chosen here: an ``auto`` colour is learnt, and the targets
        are the moving, compact, distinct objects of the colour (see
        :mod:`wormtrack.acquire`). Without a usable acquisition for a given colour, the
        largest blobs of the colour are taken.

    Returns
    -------
    DataFrame
        One row per frame and target: ``frame, t_s, target, x_px, y_px, area_px, ok,
        score`` (plus ``lo_px, hi_px`` with ``config.extent_axis``). ``score`` (0-1)
        is the detection's agreement with its target's model: the ratio of its area to
        the target's running area (smaller over larger) times its colour's closeness
        to the target's first sighting (1 - BGR distance / 80, at least 0); 0 where
        not seen. With seeds it is the template's correlation (:mod:`wormtrack.follow`). ``x_px``, ``y_px`` is the
        soft-mask centroid (sub-pixel); NaN and ``ok = 0`` when the target was not seen
        (never an interpolated value). ``attrs`` holds ``video`` (VideoInfo),
        ``color`` (the ColorModel used, learnt if ``auto``), ``n_frames`` (frames
        processed), ``full_searches`` (frames searched in full) and ``acquisition``
        (what was chosen and why, or None).

    Warns
    -----
    TruncatedVideoWarning
        The video broke off mid-way: the frames read so far are returned.

    Raises
    ------
    VideoError
        Missing file, not a video, no frames.
    InputError
        Bad settings, an ROI outside the frame, no target of the colour found in the
        whole span (or none to learn an ``auto`` colour from).

    Examples
    --------
    >>> tracks = track_targets("two-carts.mp4", TrackConfig(n_targets=2, color="yellow"))  # doctest: +SKIP
    >>> tracks.groupby("target").ok.mean()
    """
    if isinstance(config, TagTrackConfig):
        return track_tags(path, config, progress=progress)
    info = probe_video(path)
    config.check_video(info)
    if config.seeds is not None:
        return track_seeded(path, config, info, progress=progress)
    lazy = decode_lazily(info)
    frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav", lazy=lazy)
    if acquisition is None:
        first = next(frames, None)
        if first is not None and _given_colour_finds_them(first, config):
            frames = _prepend(first, frames)
        else:
            frames.close()
            acquisition = _acquire(path, config, info)
            frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav", lazy=lazy)
    color = acquisition.color if acquisition is not None else config.color
    hints = None
    if acquisition is not None:
        hints = [(c.x_px, c.y_px, 0.5 * math.hypot(c.bbox[2], c.bbox[3]) + 8.0, acquisition.frame_index) for c in acquisition.chosen]
    tracker = Tracker(config, info, color, hints)
    axis = config.extent_axis
    records: list[tuple] = []
    bar = frame_progress(info, start_s=config.start_s, end_s=config.end_s, fps=config.fps, progress=progress)
    n_frames = 0
    try:
        for frame in frames:
            found = tracker.step(frame.image, frame.index)
            n_frames += 1
            for target, blob in enumerate(found):
                if blob is None:
                    row = (frame.index, frame.t_s, target, np.nan, np.nan, np.nan, 0, 0.0)
                    if axis is not None:
                        row += (np.nan, np.nan)
                else:
                    row = (frame.index, frame.t_s, target, blob.x_px, blob.y_px, blob.area_px, 1, tracker.scores[target])
                    if axis is not None:
                        extent = blob_extent(blob, axis)
                        row += (extent.lo_px, extent.hi_px) if extent is not None else (np.nan, np.nan)
                records.append(row)
            if bar is not None:
                bar.update(1)
    finally:
        frames.close()
        if bar is not None:
            bar.close()

    columns = list(TRACK_COLUMNS) + (list(EXTENT_COLUMNS) if axis is not None else [])
    table = pd.DataFrame.from_records(records, columns=columns)
    table = table.astype({"frame": "int64", "target": "int64", "ok": "int64", "t_s": "float64"})
    if n_frames == 0:
        raise InputError(f"no frames in the selected span of {info.path.name}")
    if not table["ok"].any():
        where = f" inside ROI {','.join(map(str, config.roi))}" if config.roi is not None else ""
        raise InputError(
            f"no {color.name} target (HSV {color.spec}) found{where} in {info.path.name}: "
            "check `color` (or try `color` auto) and `roi`"
        )
    table.attrs.update(video=info, color=color, n_frames=n_frames, full_searches=tracker.n_full, acquisition=acquisition)
    return table


def _given_colour_finds_them(first: Frame, config: TrackConfig) -> bool:
    """Whether a given colour's first frame holds exactly the targets asked for.

    Then the motion scan of :func:`_acquire` could only choose those same blobs (or
    fail, and they would be taken anyway), so it is skipped: a short clip keeps its
    tracking at the decoding rate, with no second decoding of its start.
    """
    if config.color.auto:
        return False
    blobs = detect_blobs(np.asarray(first.image), config.color, roi=config.roi, min_area_px=config.min_area_px)
    return len(blobs) == config.n_targets


def _prepend(first: Frame, rest):
    """``first``, then the frames of ``rest`` (closed with this generator)."""
    try:
        yield first
        yield from rest
    finally:
        rest.close()


def _acquire(path, config: TrackConfig, info: VideoInfo):
    """The acquisition for a track: required for an ``auto`` colour, a help for a given one."""
    settings = AcquireConfig(n_targets=config.n_targets, color=config.color, roi=config.roi, start_s=config.start_s,
                             end_s=config.end_s, fps=config.fps, min_area_px=config.min_area_px, order=config.order)
    try:
        return acquire_video(path, settings, head_frames=config.learn_frames)
    except AcquisitionError as error:
        if config.color.auto:
            raise InputError(f"{info.path.name}: could not learn a target colour: {error.detail}; give `seeds` or `color`") from None
        # A colour given by the user: its largest blobs, as asked.
        return None


# ---------------------------------------------------------------------------------
# Writing


def tracks_in_metres(tracks: pd.DataFrame, calibration=None, camera=None) -> pd.DataFrame:
    """The table of ``tracks.csv``: the tracks with each position on the plane in metres.

    Parameters
    ----------
    tracks : DataFrame
        :func:`track_targets`' (or :func:`wormtrack.fiducials.track_tags`') table.
    calibration : wormtrack.calibrate.Calibration, optional
        Pixels to metres; without it ``x_m`` and ``y_m`` are NaN.
    camera : wormtrack.lens.Camera, optional
        The lens: pixel positions are undistorted before they are mapped to metres.

    Returns
    -------
    DataFrame
        The columns :data:`wormtrack.schema.TRACK_FILE_COLUMNS` (a tag's corners are
        left out).
    """
    table = tracks.copy()
    x_px, y_px = table["x_px"].to_numpy(), table["y_px"].to_numpy()
    if camera is not None:
        x_px, y_px = camera.undistort_points(x_px, y_px)
    if calibration is not None:
        x_m, y_m = calibration.to_metres(x_px, y_px)
    else:
        x_m = y_m = np.full(len(table), np.nan)
    table["x_m"], table["y_m"] = x_m, y_m
    return table[list(TRACK_FILE_COLUMNS)]


def save_tracks(
    folder: str | os.PathLike,
    tracks: pd.DataFrame,
    *,
    video: str | os.PathLike,
    scale=None,
    camera=None,
    settings: Mapping | None = None,
    notes: Sequence[str] = (),
) -> dict:
    """Write ``tracks.csv``, ``tracks.json`` and, when targets were acquired, ``targets.png``.

    Parameters
    ----------
    folder : str or PathLike
        The output folder (it must exist).
    tracks : DataFrame
        :func:`track_targets`' table, with its ``attrs``.
    video : str or PathLike
        The video tracked (recorded with its hash; its name titles ``targets.png``).
    scale : wormtrack.calibrate.ResolvedScale, optional
        The calibration and where it came from (:func:`wormtrack.calibrate.resolve_scale`);
        without one, positions in metres are NaN.
    camera : wormtrack.lens.Camera, optional
        The lens, undone before positions are mapped to metres.
    settings : mapping, optional
        The settings to record in the provenance.
    notes : sequence of str
        The warnings of the run: the run counts as complete only without any.

    Returns
    -------
    dict
        The summary written to ``tracks.json``.
    """
    folder = Path(folder)
    calibration = scale.calibration if scale is not None else None
    table = tracks_in_metres(tracks, calibration, camera)
    save_csv(folder / "tracks.csv", table)
    summary = {
        "provenance": provenance(settings=settings, inputs={"video": video}),
        "video": tracks.attrs["video"].to_dict(),
        "frames_tracked": int(tracks.attrs["n_frames"]),
        "complete": not notes,
        "warnings": list(notes),
        **_what_was_tracked(tracks),
        "calibration": ({**calibration.to_dict(), "scale": {**scale.to_dict(),
                         "scale_rel_uncertainty": calibration.details.get("scale_rel_uncertainty"),
                         "residual_px": calibration.details.get("residual_px")}}
                        if calibration is not None else None),
        "camera": camera.to_dict() if camera is not None else None,
        "targets": _per_target(table, tracks.attrs.get("redetected")),
        "columns": list(TRACK_FILE_COLUMNS),
    }
    acquisition = tracks.attrs.get("acquisition")
    if acquisition is not None:
        from wormtrack.plots import plot_acquisition

        summary["acquisition"] = acquisition.to_dict()
        save_figure(folder / "targets.png", plot_acquisition(acquisition, title=Path(video).name))
    save_json(folder / "tracks.json", summary)
    return summary


def _what_was_tracked(tracks: pd.DataFrame) -> dict:
    """The tags' dictionary and ids, or the colour used (None for seeded objects)."""
    if "dictionary" in tracks.attrs:
        dictionary = tracks.attrs["dictionary"]
        return {"tags": {"dictionary": dictionary, "name": display_name(dictionary), "ids": list(tracks.attrs["ids"])}}
    color = tracks.attrs["color"]
    return {"color_used": {"name": color.name, "hsv": color.spec} if color is not None else None}


def _per_target(table: pd.DataFrame, redetected: Mapping[int, int] | None) -> list[dict]:
    """Each target's share of frames seen, first and last sighting, mean area and score."""
    per_target = []
    for target, rows in table.groupby("target"):
        seen = rows[rows.ok == 1]
        per_target.append(
            {
                "target": int(target),
                "frames_seen": int(len(seen)),
                "fraction_seen": float(len(seen) / len(rows)),
                "first_t_s": float(seen.t_s.min()) if len(seen) else None,
                "last_t_s": float(seen.t_s.max()) if len(seen) else None,
                "mean_area_px": float(seen.area_px.mean()) if seen.area_px.notna().any() else None,
                "mean_score": float(seen.score.mean()) if len(seen) else None,
            }
        )
    if redetected is not None:
        for entry in per_target:
            entry["redetected_frames"] = redetected[entry["target"]]
    return per_target
