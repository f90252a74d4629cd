"""Any crawler that anchors in turn, from a video: anchors tracked by tag, seed or colour,
mapped onto the plane, and their gait measured (:mod:`wormtrack.anchors`).

The robot's two casings have their own analysis (:func:`wormtrack.analyze.analyze_video`,
``--anchors casings``); this stage serves feet, tags and N segments:

    spec ("tags:36h11:0,2,3,5", "seeds:X,Y;X,Y", "color:N")
      -> tracking (wormtrack.track / fiducials / follow)
      -> metres on the plane (the one scale rule, the lens undone)
      -> positions along and across the travel direction, named
      -> stance and swing per anchor, gait cycles
"""

from __future__ import annotations

import dataclasses
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.anchors import Gait, GaitConfig, analyze_gait, anchor_positions
from wormtrack.errors import InputError, TruncatedVideoWarning, check_all
from wormtrack.follow import FollowConfig
from wormtrack.schema import STRIDE_COLUMNS

__all__ = ["AnchorSpec", "AnchorConfig", "AnchorAnalysis", "parse_anchor_spec", "analyze_anchors",
           "save_anchor_analysis", "gait_of_trajectory", "cycle_strides", "two_anchor_trajectory", "MIN_SEEN",
           "SEEDED_ANCHORS"]


MIN_SEEN = 0.5
"""An anchor must be tracked in at least this share of the frames for its gait to be measured."""

SEEDED_ANCHORS = FollowConfig(cue="auto", update_rate=0.0, min_reach_radii=0.5, centre="blob", keep_colour=0.5)
"""The seeded tracker's settings for anchors. The anchors of a crawler are often parts of
one coloured body on a patterned floor: matched by their colour where they are coloured
on grey (:func:`wormtrack.follow.choose_cue`), with the seed frame's template (a
template blended with its matches drifted 2-3 px on rendered quadrupeds, feet joined by
a body, three cycles), and reported at the centroid of the anchor's own coloured region
in every frame (``centre="blob"``), each pixel weighed by its share of the anchor's
colour off grey. Measured on the clean render: the template's match was off by 0.56 mm
RMSE (a constant 0.3-1.3 px per foot from where the seed's segmentation put the
centre); the region's centroid weighed by the full colour's share 0.11 mm (its rim
where the foot meets its pale body was left out: 0.25 px off the body, 0.6 px under a
1.5 px blur, 0.27 mm), by the colour off the floor's grey 0.034 mm (blur 0.077 mm;
``benchmarks/anchors_robustness.py``, both sets: 0.020-0.105 mm). A template
matched in BGR that holds colour (a seed on grey beside a coloured foot) must keep it
(``keep_colour``), or the frames are lost, with a warning: on a checkerboard the squares
alone matched such a template at 0.98 once the foot had gone. A foot at rest for a
second may start to move faster than the 4-pixel floor of the search (a 1 s gait was
lost at every first swing): hence ``min_reach_radii``."""


@dataclass(frozen=True)
class AnchorSpec:
    """Which things in the video are the anchors.

    Attributes
    ----------
    kind : {"casings", "tags", "seeds", "color"}
        The robot's two casings; fiducial tags (one anchor per id); points given in
        one frame, followed by their appearance; or N blobs of one colour.
    dictionary : str, optional
        The tags' dictionary (``kind="tags"``).
    ids : tuple of int
        The tags' ids, one anchor each (``kind="tags"``).
    seeds : tuple of (float, float)
        The points, pixels (``kind="seeds"``).
    count : int
        How many anchors.
    color : str
        The blobs' colour (``kind="color"``): a preset name, ``auto``, or HSV bounds.
    """

    kind: str
    dictionary: str | None = None
    ids: tuple[int, ...] = ()
    seeds: tuple[tuple[float, float], ...] = ()
    count: int = 2
    color: str = "auto"


def parse_anchor_spec(spec: str) -> AnchorSpec:
    """``casings``, ``tags:DICT:ID,ID,...``, ``seeds:X,Y;X,Y;...`` or ``color:N[:COLOUR]``.

    Parameters
    ----------
    spec : str
        The anchors, as the ``--anchors`` flag takes them.
    """
    text = spec.strip()
    kind, _, rest = text.partition(":")
    kind = kind.lower()
    if kind == "casings" and not rest:
        return AnchorSpec("casings")
    if kind == "tags":
        dictionary, _, ids = rest.partition(":")
        try:
            numbers = tuple(int(i) for i in ids.split(",") if i.strip())
        except ValueError:
            numbers = ()
        check_all([None if dictionary and len(numbers) >= 2 else
                   f"`anchors` {spec!r}: give the dictionary and two or more ids, e.g. tags:36h11:0,2,3,5",
                   None if len(set(numbers)) == len(numbers) else f"`anchors` {spec!r}: an id is given twice"])
        from wormtrack.fiducials import resolve_dictionary

        return AnchorSpec("tags", dictionary=resolve_dictionary(dictionary), ids=numbers, count=len(numbers))
    if kind == "seeds":
        from wormtrack.follow import parse_seeds

        seeds = parse_seeds(rest)
        check_all([None if len(seeds) >= 2 else f"`anchors` {spec!r}: give two or more points X,Y;X,Y"])
        return AnchorSpec("seeds", seeds=tuple(seeds), count=len(seeds))
    if kind == "color":
        count, _, color = rest.partition(":")
        if not re.fullmatch(r"\d+", count.strip()) or int(count) < 2:
            raise InputError(f"`anchors` {spec!r}: give the number of blobs (2 or more), e.g. color:4 or color:4:red")
        return AnchorSpec("color", count=int(count), color=color.strip() or "auto")
    raise InputError(f"`anchors` {spec!r} is not casings, tags:DICT:IDS, seeds:X,Y;X,Y or color:N[:COLOUR]")


@dataclass(frozen=True)
class AnchorConfig:
    """Settings of :func:`analyze_anchors`.

    Attributes
    ----------
    anchors : AnchorSpec or str
        Which things are the anchors (:func:`parse_anchor_spec`).
    names : tuple of str, optional
        Anchor names in the default order (rows from the rear forward, left to right in
        a row); default ``back, front`` for two anchors, else the trackers' ids.
    axis : str or float
        Travel direction: ``auto`` (the anchors' mean motion), ``x``, ``y`` or an angle
        in degrees (counter-clockwise on screen from +x).
    front : {"right", "left", "up", "down"}, optional
        Which way is forward on screen; default the way the anchors went.
    scale : wormtrack.calibrate.ScaleSources, optional
        The run's scale sources (the sidecar's come second, by the one scale rule).
    camera : path, optional
        A lens model (``wormtrack calibrate camera``): points are undistorted.
    seed_frame : int
        The frame the seeds are given in.
    start_s, end_s : float, optional
        The span analysed.
    fps : float, optional
        The true frame rate (slow-motion footage).
    roi : str or (x, y, w, h), optional
        Look for the anchors only inside this rectangle.
    gait : GaitConfig
        How stance and swing are told apart.
    follow : wormtrack.follow.FollowConfig, optional
        Settings of the seeded tracker (``seeds``); default :data:`SEEDED_ANCHORS`.
    use_sidecar : bool
        Read ``VIDEO.json`` beside the video (scale, camera, fps).
    progress : bool, optional
        Show a progress bar; default when stderr is a terminal.
    """

    anchors: AnchorSpec | str
    names: tuple[str, ...] | None = None
    axis: str | float = "auto"
    front: str | None = None
    scale: Any = None
    camera: str | os.PathLike | None = None
    seed_frame: int = 0
    start_s: float | None = None
    end_s: float | None = None
    fps: float | None = None
    roi: Any = None
    gait: GaitConfig = field(default_factory=GaitConfig)
    follow: Any = None
    use_sidecar: bool = True
    progress: bool | None = None

    def __post_init__(self):
        spec = parse_anchor_spec(self.anchors) if isinstance(self.anchors, str) else self.anchors
        object.__setattr__(self, "anchors", spec)
        names = tuple(self.names) if self.names is not None else None
        object.__setattr__(self, "names", names)
        check_all([
            None if spec.kind != "casings" else "two casings are analysed by analyze_video (`anchors` casings)",
            None if names is None or len(names) == spec.count
            else f"{len(names)} `names` for {spec.count} anchors",
            None if names is None or len(set(names)) == len(names) else "`names` repeat a name",
        ], context="AnchorConfig")


@dataclass
class AnchorAnalysis:
    """The anchors of one video and their gait.

    Attributes
    ----------
    tracks : DataFrame
        Every anchor per frame, pixels and metres (:data:`~wormtrack.schema.TRACK_FILE_COLUMNS`).
    positions : DataFrame
        Along and across the travel direction, named (:func:`wormtrack.anchors.anchor_positions`).
    gait : Gait
        Stance and swing, cycles, duty factors, phases.
    strides : DataFrame
        One row per gait cycle in the stride table's columns (what ``report`` reads).
    summary : dict
        What was measured and how (``summary.json``).
    """

    tracks: pd.DataFrame
    positions: pd.DataFrame
    gait: Gait
    strides: pd.DataFrame
    summary: dict[str, Any]


def analyze_anchors(video: str | os.PathLike, config: AnchorConfig) -> AnchorAnalysis:
    """Track the anchors of a crawler, put them on the plane and measure its gait.

    Parameters
    ----------
    video : str or PathLike
        The video.
    config : AnchorConfig
        Which anchors, the scale, the travel direction.
    """
    from wormtrack.calibrate import ScaleSources, resolve_scale
    from wormtrack.sidecar import load_sidecar
    from wormtrack.track import track_targets, tracks_in_metres
    from wormtrack.video import probe_video

    path = Path(video)
    info = probe_video(path)
    sidecar = (load_sidecar(path) or {}) if config.use_sidecar else {}
    camera = _camera(config.camera if config.camera is not None else sidecar.get("camera"), info, path)
    fps = config.fps if config.fps is not None else sidecar.get("fps")
    resolved = resolve_scale(path, config.scale, ScaleSources.from_sidecar(sidecar) if sidecar else None,
                             pixel_aspect=info.sample_aspect, camera=camera, required=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        raw = track_targets(path, _tracker_config(config, fps), progress=config.progress)
    for w in caught:
        warnings.warn(w.message, w.category, stacklevel=2)
    tracks = tracks_in_metres(raw, resolved.calibration, camera)
    _check_seen(tracks, config)
    names = list(config.names) if config.names is not None else (["back", "front"] if config.anchors.count == 2 else None)
    positions = anchor_positions(tracks, names=names, axis=config.axis, front=config.front)
    gait = analyze_gait(positions, config.gait)
    strides = cycle_strides(gait)
    notes = [str(w.message) for w in caught]
    still = _still_anchors(gait)
    if still:
        note = (f"anchor(s) {', '.join(still)} never moved while the others swung: is the track on the floor, not on "
                "the anchor? (check its seed or tag against tracks.csv); a cycle in which an anchor stays is not regular")
        warnings.warn(note, stacklevel=2)
        notes.append(note)
    summary = _summary(path, config, resolved, tracks, positions, gait,
                       truncated=any(issubclass(w.category, TruncatedVideoWarning) for w in caught), notes=notes)
    return AnchorAnalysis(tracks=tracks, positions=positions, gait=gait, strides=strides, summary=summary)


def _still_anchors(gait: Gait) -> list[str]:
    """Anchors without a swing while some other anchor swung at least twice: a seed off
    its anchor (a square of the floor beside a foot) is followed faithfully and never moves."""
    swings = gait.intervals[gait.intervals["state"] == "swing"].groupby("anchor").size()
    names = list(dict.fromkeys(gait.intervals["anchor"]))
    if not len(swings) or swings.max() < 2:
        return []
    return [a for a in names if swings.get(a, 0) == 0]


def _camera(camera_path, info, path):
    if camera_path is None:
        return None
    from wormtrack.lens import load_camera

    camera = load_camera(camera_path)
    camera.check_size((info.width, info.height), path.name)
    return camera


def _tracker_config(config: AnchorConfig, fps: float | None):
    from wormtrack.fiducials import TagTrackConfig
    from wormtrack.track import TrackConfig

    spec = config.anchors
    span = {"start_s": config.start_s, "end_s": config.end_s, "fps": fps, "roi": config.roi}
    if spec.kind == "tags":
        return TagTrackConfig(dictionary=spec.dictionary, ids=spec.ids, **span)
    if spec.kind == "seeds":
        follow = config.follow if config.follow is not None else SEEDED_ANCHORS
        return TrackConfig(seeds=spec.seeds, seed_frame=config.seed_frame, follow=follow, **span)
    return TrackConfig(n_targets=spec.count, color=spec.color, **span)


def _check_seen(tracks: pd.DataFrame, config: AnchorConfig) -> None:
    """Refuse anchors the tracker hardly saw: their gait would be a guess."""
    seen = tracks.groupby("target")["ok"].mean()
    missing = [str(t) for t, share in seen.items() if share < MIN_SEEN]
    check_all([None if not missing else
               f"anchor(s) {', '.join(missing)} seen in under {MIN_SEEN:.0%} of the frames: their stance and swing "
               "cannot be measured (check the tracking in tracks.csv, give seeds on a distinct part, or tags)"],
              context=str(config.anchors.kind))


def gait_of_trajectory(trajectory: pd.DataFrame, config: GaitConfig | None = None) -> Gait:
    """The gait of the robot's two casings from ``analyze``'s trajectory (the N = 2 case).

    Parameters
    ----------
    trajectory : DataFrame
        ``trajectory.csv``: ``t_s``, ``back_x_m``, ``front_x_m`` (along the travel axis)
        and ``back_ok``/``front_ok``.
    config : GaitConfig, optional
        Thresholds.
    """
    rows = []
    for anchor in ("back", "front"):
        along = trajectory[f"{anchor}_x_m"].to_numpy(float)
        ok = trajectory.get(f"{anchor}_ok")
        if ok is not None:
            along = np.where(ok.astype(bool).to_numpy(), along, np.nan)
        rows.append(pd.DataFrame({"t_s": trajectory["t_s"], "anchor": anchor, "along_m": along, "across_m": 0.0}))
    return analyze_gait(pd.concat(rows, ignore_index=True), config)


def cycle_strides(gait: Gait) -> pd.DataFrame:
    """Gait cycles in the stride table's columns, so ``report`` aggregates any crawler.

    Parameters
    ----------
    gait : Gait
        From :func:`wormtrack.anchors.analyze_gait`.

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.STRIDE_COLUMNS`: one stride per regular cycle, its
        length and speed as magnitudes with the direction's sign in ``direction``; the
        stance time is the mean stance of the anchors in it; the slip columns are the
        back and front anchors' stance slip when the anchors are named so, else NaN.
    """
    cycles = gait.cycles[gait.cycles["regular"].astype(bool)] if len(gait.cycles) else gait.cycles
    table = pd.DataFrame({
        "stride": np.arange(len(cycles)),
        "direction": np.where(cycles["length_m"].to_numpy(float) >= 0, 1, -1),
        "t_start_s": cycles["t_start_s"].to_numpy(float),
        "t_end_s": cycles["t_end_s"].to_numpy(float),
        "period_s": cycles["period_s"].to_numpy(float),
        "length_m": np.abs(cycles["length_m"].to_numpy(float)),
        "speed_m_s": np.abs(cycles["speed_m_s"].to_numpy(float)),
        "protrusion_s": np.nan,
        "stance_s": [_mean_stance(gait, int(c)) for c in cycles["cycle"]],
        "back_slip_m": [_stance_slip(gait, "back", t0, t1) for t0, t1 in zip(cycles["t_start_s"], cycles["t_end_s"])],
        "front_slip_m": [_stance_slip(gait, "front", t0, t1) for t0, t1 in zip(cycles["t_start_s"], cycles["t_end_s"])],
    })
    return table[list(STRIDE_COLUMNS)]


def two_anchor_trajectory(positions: pd.DataFrame) -> pd.DataFrame:
    """``trajectory.csv`` of two anchors named back and front: displacements from where each started.

    Parameters
    ----------
    positions : DataFrame
        :func:`wormtrack.anchors.anchor_positions`' table with anchors ``back`` and ``front``.
    """
    from wormtrack.schema import TRAJECTORY_COLUMNS

    wide = positions.pivot_table(index=["frame", "t_s"], columns="anchor", values="along_m", aggfunc="first")
    table = pd.DataFrame({"frame": wide.index.get_level_values("frame"), "t_s": wide.index.get_level_values("t_s")})
    for anchor in ("back", "front"):
        along = wide[anchor].to_numpy(float)
        first = along[np.isfinite(along)][0]
        table[f"{anchor}_x_m"] = along - first
        table[f"{anchor}_ok"] = np.isfinite(along)
    table["cm_x_m"] = (table["back_x_m"] + table["front_x_m"]) / 2
    return table[list(TRAJECTORY_COLUMNS)]


def _mean_stance(gait: Gait, cycle: int) -> float:
    rows = gait.anchor_cycles[gait.anchor_cycles["cycle"] == cycle]
    period = gait.cycles.set_index("cycle").loc[cycle, "period_s"]
    return float(rows["duty_factor"].mean() * period) if len(rows) else float("nan")


def _stance_slip(gait: Gait, anchor: str, t0: float, t1: float) -> float:
    rows = gait.intervals[(gait.intervals["anchor"] == anchor) & (gait.intervals["state"] == "stance")]
    inside = rows[(rows["t_end_s"] > t0) & (rows["t_start_s"] < t1)]
    return float(inside["slip_m"].abs().sum()) if len(inside) else float("nan")


def _summary(path, config, resolved, tracks, positions, gait, *, truncated: bool, notes: list[str]) -> dict[str, Any]:
    from wormtrack.outputs import provenance

    cycles = gait.cycles
    regular = cycles[cycles["regular"].astype(bool)] if len(cycles) else cycles
    per_anchor = gait.anchor_cycles.groupby("anchor")[["duty_factor", "phase", "travel_m"]].mean() \
        if len(gait.anchor_cycles) else pd.DataFrame()
    seen = tracks.groupby("target")["ok"].mean()
    return {
        "provenance": provenance(settings=_settings(config), inputs={"video": path}),
        "anchors": {
            "spec": dataclasses.asdict(config.anchors),
            "order": {name: int(target) for name, target in positions.attrs["order"].items()},
            "fraction_seen": {name: float(seen[target]) for name, target in positions.attrs["order"].items()},
            "groups": [list(g) for g in gait.groups],
            "noise_m": gait.noise_m,
        },
        "travel": {"direction": positions.attrs["direction"], "angle_deg": positions.attrs["angle_deg"]},
        "calibration": {"source": resolved.label, "method": resolved.calibration.method,
                        "cross_checks": resolved.checks, "disagreements": resolved.disagreements},
        "gait": {
            "cycles": int(len(cycles)),
            "regular_cycles": int(len(regular)),
            "period_s": float(regular["period_s"].mean()) if len(regular) else None,
            "length_m": float(regular["length_m"].mean()) if len(regular) else None,
            "speed_m_s": float(regular["speed_m_s"].mean()) if len(regular) else None,
            "per_anchor": {a: {k: float(v) for k, v in row.items()} for a, row in per_anchor.iterrows()},
        },
        "complete": not truncated,
        "warnings": notes,
    }


def _settings(config: AnchorConfig) -> dict[str, Any]:
    out = dataclasses.asdict(config)
    out["scale"] = dataclasses.asdict(config.scale) if config.scale is not None else None
    out["camera"] = str(config.camera) if config.camera is not None else None
    return out


def save_anchor_analysis(analysis: AnchorAnalysis, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``anchors.csv`` (stance and swing), ``positions.csv``, ``cycles.csv``,
    ``anchor_cycles.csv`` (duty factor, phase, travel), ``strides.csv``, ``tracks.csv``,
    ``summary.json``, ``anchors.png`` and ``gait.png``.

    Parameters
    ----------
    analysis : AnchorAnalysis
        From :func:`analyze_anchors`.
    out_dir : str or PathLike
        The output folder (made if missing).
    """
    from wormtrack.outputs import save_csv, save_figure, save_json
    from wormtrack.plots import plot_anchor_positions, plot_gait_diagram

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gait = analysis.gait
    files = {}
    if list(analysis.positions.attrs["order"]) == ["back", "front"]:
        # Two anchors named as the robot's: the trajectory the fit reads (the lumped model has two blocks).
        files["trajectory.csv"] = save_csv(out / "trajectory.csv", two_anchor_trajectory(analysis.positions))
    return files | {
        "anchors.csv": save_csv(out / "anchors.csv", gait.intervals),
        "positions.csv": save_csv(out / "positions.csv", analysis.positions),
        "cycles.csv": save_csv(out / "cycles.csv", gait.cycles),
        "anchor_cycles.csv": save_csv(out / "anchor_cycles.csv", gait.anchor_cycles),
        "strides.csv": save_csv(out / "strides.csv", analysis.strides),
        "tracks.csv": save_csv(out / "tracks.csv", analysis.tracks),
        "summary.json": save_json(out / "summary.json", analysis.summary),
        "anchors.png": save_figure(out / "anchors.png", plot_anchor_positions(analysis.positions, gait.intervals)),
        "gait.png": save_figure(out / "gait.png", plot_gait_diagram(gait.intervals, cycles=gait.cycles)),
    }
