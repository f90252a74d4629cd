"""Simulated experiments and their rendering into ground-truthed videos.

Three kinds of experiment, each driven by :func:`wormtrack.simulate.simulate` and
returned as a :class:`SceneMotion` (the scene and the robot's motion in it):

* :func:`simulate_crawl` — the table-1 gait on a surface preset (forward, backward or
  reversing every N s), optionally on a fixed slope or across a joint between two
  surfaces (the anchor on each side of the joint gets that surface's friction);
* :func:`simulate_tilt` — both anchors deflated on a board whose angle ramps up
  slowly: the robot stays until θ* = atan(μs) and then slides down (eqs. 10-12);
* :func:`simulate_slide` — both anchors deflated, released on a slope steeper than
  its static limit: it slides with a = g (sin θ − μk cos θ).

:func:`render_experiment` turns one into ``VIDEO.mp4`` plus its ground truth.
(A report's experiment, a manifest row, is :class:`wormtrack.report.Experiment`.)
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.gait import ActuationInputs, sampled_inputs
from wormtrack.model import RobotParams
from wormtrack.outputs import provenance, save_csv, save_json
from wormtrack.schema import MANIFEST_COLUMNS
from wormtrack.simulate import SimOptions, simulate
from wormtrack.synth.render import FrameRenderer, Pose
from wormtrack.synth.robot import SAMPLE_ROBOT, _gait, paper_speed_m_s, robot_params
from wormtrack.synth.scene import SURFACES, CameraConfig, RenderConfig, Scene
from wormtrack.video import write_video

__all__ = [
    "SceneMotion",
    "RenderedVideo",
    "simulate_crawl",
    "simulate_tilt",
    "simulate_slide",
    "render_experiment",
    "SAMPLES",
    "experiment_from_recipe",
    "make_samples",
]

_PRESSURE_RATE_HZ = 100.0


@dataclass(frozen=True)
class SceneMotion:
    """A simulated experiment ready to render: the scene and the robot's motion in it.

    Attributes
    ----------
    kind : {"crawl", "tilt", "slide"}
        What was simulated.
    scene : Scene
        Surface, robot, marker and board angle.
    motion : DataFrame
        At the simulator rate: ``t_s, back_x_m, front_x_m, back_inflation,
        front_inflation, board_deg``.
    params : RobotParams
        Model parameters (of the first segment when they change along the run).
    pressures : DataFrame
        ``t_s, front_kpa, central_kpa, back_kpa`` and references, at 100 Hz.
    strides : DataFrame or None
        Ground-truth stride table (crawls).
    info : dict
        Settings and results recorded in the sidecar (gait, θ*, μk, segments...).
    renderer_options : dict
        Keywords for :class:`~wormtrack.synth.render.FrameRenderer` the experiment
        needs (a tilt test's ``pivot``, ``rig`` and ``glitch_s``).
    """

    kind: str
    scene: Scene
    motion: pd.DataFrame = field(repr=False)
    params: RobotParams
    pressures: pd.DataFrame = field(repr=False)
    strides: pd.DataFrame | None = field(default=None, repr=False)
    info: dict = field(default_factory=dict)
    renderer_options: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Length of the motion, s."""
        return float(self.motion["t_s"].iloc[-1])


@dataclass(frozen=True)
class RenderedVideo:
    """Files written by :func:`render_experiment`.

    Attributes
    ----------
    video : Path
        ``VIDEO.mp4``.
    sidecar : Path
        ``VIDEO.json``: the settings and results of the simulation and the render.
    truth : Path
        ``VIDEO_truth.csv`` (:data:`~wormtrack.schema.TRUTH_COLUMNS`).
    strides : Path
        ``VIDEO_strides.csv``, the ground-truth stride table.
    pressures_csv, pressures_mcap : Path
        The actuator pressures as CSV and MCAP (None when MCAP is unavailable).
    n_frames : int
        Frames written.
    render_ms_per_frame : float
        Rendering time per frame, ms.
    """

    video: Path
    sidecar: Path
    truth: Path
    strides: Path
    pressures_csv: Path
    pressures_mcap: Path | None
    n_frames: int
    render_ms_per_frame: float


def _slice_inputs(inputs: ActuationInputs, i0: int) -> ActuationInputs:
    return ActuationInputs(inputs.t_s[i0:], inputs.fa_n[i0:], inputs.inflated[i0:])


def _frame_of(result) -> pd.DataFrame:
    f = result.to_frame()
    return pd.DataFrame({"t_s": f["t_s"], "back_x_m": f["back_x_m"], "front_x_m": f["front_x_m"],
                         "v1": f["back_v_m_s"], "v2": f["front_v_m_s"]})


def _pressure_log(pressures: pd.DataFrame | None, duration_s: float) -> pd.DataFrame:
    """Pressures resampled to the logging rate (zeros when no actuator is driven)."""
    t = np.arange(int(math.floor(duration_s * _PRESSURE_RATE_HZ + 1e-9)) + 1) / _PRESSURE_RATE_HZ
    cols = ("front_kpa", "central_kpa", "back_kpa", "front_ref_kpa", "central_ref_kpa", "back_ref_kpa")
    out = {"t_s": t}
    for c in cols:
        out[c] = np.zeros_like(t) if pressures is None else np.interp(t, pressures["t_s"], pressures[c])
    return pd.DataFrame(out)


def simulate_crawl(
    surface: str = "hdpe",
    direction: Literal["forward", "backward", "bidirectional"] = "forward",
    duration_s: float = 20.0,
    *,
    reverse_every_s: float | None = None,
    incline_deg: float = 0.0,
    surface_after: str | None = None,
    transition_m: float = 0.03,
    stride_period_s: float | None = None,
    front_side: Literal["right", "left"] = "right",
    marker_mm: float | None = 30.0,
    friction: dict[str, float | None] | None = None,
    sim_options: SimOptions | None = None,
) -> SceneMotion:
    """The table-1 gait on a surface preset.

    Parameters
    ----------
    surface : str
        Key of :data:`~wormtrack.synth.scene.SURFACES` (the surface under the robot at
        the start).
    direction : {"forward", "backward", "bidirectional"}
        ``bidirectional`` starts forward and reverses every ``reverse_every_s``
        (default 32.5 s, the paper's run).
    duration_s : float
        Length of the run, s.
    reverse_every_s : float, optional
        Period of the reversals of a ``bidirectional`` run, s.
    incline_deg : float
        Fixed slope, degrees (forward uphill when positive; the paper's 7.5°).
    surface_after, transition_m : str or None, float
        A second surface from ``transition_m`` ahead of the robot's front face:
        each anchor takes that surface's friction once its casing's centre crosses.
    stride_period_s : float, optional
        Default: the preset's table-2 period.
    front_side : {"right", "left"}
        Image side the robot faces.
    marker_mm : float or None
        ArUco marker side, mm (None: no marker).
    friction : dict, optional
        :class:`~wormtrack.model.RobotParams` friction fields overriding the preset's.
    sim_options : SimOptions, optional
        Simulator settings (default ``SimOptions()``).

    Returns
    -------
    SceneMotion
    """
    check_all(
        [
            None if direction in ("forward", "backward", "bidirectional") else f"`direction` must be forward, backward or bidirectional, got {direction!r}",
            None if math.isfinite(duration_s) and 0 < duration_s <= 3600 else f"`duration_s` must lie in (0, 3600], got {duration_s!r}",
            None if reverse_every_s is None or reverse_every_s > 0 else "`reverse_every_s` must be positive",
            None if direction == "bidirectional" or reverse_every_s is None else "`reverse_every_s` needs direction='bidirectional'",
        ],
        context="simulate_crawl",
    )
    scene = Scene(surface=surface, front_side=front_side, incline_deg=incline_deg, surface_after=surface_after,
                  transition_m=transition_m, marker_mm=marker_mm)
    if direction == "bidirectional":
        reverse_every_s = 32.5 if reverse_every_s is None else reverse_every_s
    gait = _gait(surface, "backward" if direction == "backward" else "forward", reverse_every_s, stride_period_s)
    params = robot_params(surface, incline_deg=incline_deg, **(friction or {}))
    inputs = gait.inputs(duration_s, params.ts)
    opts = sim_options or SimOptions()
    result = simulate(params, inputs, options=opts)
    sim = _frame_of(result)
    segments = [{"t_start_s": 0.0, "back": surface, "front": surface}]
    if surface_after is not None:
        geo = scene.geometry
        lc = geo.casing_length_mm / 1000
        # Casing centres cross the joint at these displacements (see FrameRenderer.transition_u_m).
        front_cross = transition_m + lc / 2
        back_cross = geo.length_m + transition_m - lc / 2
        after = SURFACES[surface_after]
        mixed = params.replace(front_mu_s_high=after.front_friction()[0], front_mu_s_low=after.front_friction()[1],
                               mu_k_ratio=params.mu_k_ratio)
        for cross, col, new_params, label in (
            (front_cross, "front_x_m", mixed, {"back": surface, "front": surface_after}),
            (back_cross, "back_x_m", robot_params(surface_after, incline_deg=incline_deg), {"back": surface_after, "front": surface_after}),
        ):
            hit = np.nonzero(sim[col].to_numpy() >= cross)[0]
            if hit.size == 0:
                break
            i0 = int(hit[0])
            x0 = sim.iloc[i0][["back_x_m", "front_x_m", "v1", "v2"]].to_numpy(dtype=float)
            tail = _frame_of(simulate(new_params, _slice_inputs(inputs, i0), x0=x0, options=opts))
            sim = pd.concat([sim.iloc[:i0], tail], ignore_index=True)
            segments.append({"t_start_s": float(sim["t_s"].iloc[i0]), **label})
    p = inputs.pressures_kpa
    motion = pd.DataFrame({
        "t_s": sim["t_s"], "back_x_m": sim["back_x_m"], "front_x_m": sim["front_x_m"],
        "back_inflation": np.clip(p["back_kpa"].to_numpy() / gait.back_kpa, 0, 1),
        "front_inflation": np.clip(p["front_kpa"].to_numpy() / gait.front_kpa, 0, 1),
        "board_deg": np.full(len(sim), float(incline_deg)),
    })
    from wormtrack.strides import stride_table_from_schedule

    strides = stride_table_from_schedule(motion, inputs.schedule, m_back=params.m1, m_front=params.m2)
    duration = float(motion["t_s"].iloc[-1])
    speed = float((motion["back_x_m"].iloc[-1] + motion["front_x_m"].iloc[-1]) / 2 / duration)
    info = {
        "direction": direction,
        "gait": dataclasses.asdict(gait),
        "stride_period_s": gait.period_s,
        "simulation": dataclasses.asdict(opts),
        "surface_segments": segments,
        "friction_overrides": friction,
        "net_speed_m_s": speed,
        "mean_stride_length_m": float(strides["length_m"].mean()) if len(strides) else float("nan"),
        "mean_stride_speed_m_s": float(strides["speed_m_s"].mean()) if len(strides) else float("nan"),
        "paper_speed_m_s": paper_speed_m_s(surface, surface_after, direction, incline_deg),
    }
    return SceneMotion("crawl", scene, motion, params, _pressure_log(p, duration), strides, info)


def _still_inputs(duration_s: float, ts: float) -> ActuationInputs:
    t = np.array([0.0, duration_s])
    zeros = np.zeros(2)
    return sampled_inputs(t, zeros, zeros, zeros, ts=ts)


def _first_motion_time(sim: pd.DataFrame, tol_m: float = 1e-6) -> float:
    moved = (np.abs(sim["back_x_m"].to_numpy()) > tol_m) | (np.abs(sim["front_x_m"].to_numpy()) > tol_m)
    hit = np.nonzero(moved)[0]
    return float(sim["t_s"].iloc[hit[0]]) if hit.size else float("nan")


def simulate_tilt(
    surface: str = "hdpe",
    *,
    rate_deg_s: float = 1.0,
    hold_s: float = 1.0,
    slide_m: float = 0.15,
    front_side: Literal["right", "left"] = "right",
    marker_mm: float | None = 30.0,
    segment_s: float = 0.02,
    mu_s: float | None = None,
    rig: bool = False,
    glitch_s: Sequence[tuple[float, str]] = (),
) -> SceneMotion:
    """Tilt test: both anchors deflated, the board angle ramps up until the robot slides.

    The board stays level for ``hold_s``, then its angle rises at ``rate_deg_s`` (front
    end up). The simulator runs in segments of ``segment_s`` with the angle of each
    segment's middle. The clip ends once the robot has slid ``slide_m`` down the board.
    Both anchors rest on their casings with the preset's deflated coefficient of the
    back anchor (one material pair, so θ* = atan(μs) holds for the whole robot).

    Parameters
    ----------
    surface : str
        Surface preset (its deflated μs unless ``mu_s`` is given).
    rate_deg_s, hold_s, slide_m, segment_s : float
        Board angle rate, level time before it rises, slide distance that ends the
        clip, simulator segment (see above).
    front_side : {"right", "left"}
        Image side the robot faces.
    marker_mm : float or None
        ArUco marker side, mm.
    mu_s : float, optional
        Static friction coefficient of the casings on the board, for a slip at a
        chosen angle atan(μs) (below 40 degrees).
    rig : bool
        Draw the tilt rig: hinge, stopper and pull cord (:class:`FrameRenderer` ``rig``).
    glitch_s : sequence of (time s, kind)
        One-frame disturbances at these times (kinds ``"flash"``, ``"object"``, see
        :class:`FrameRenderer`), recorded in the sidecar as ``glitches``.

    Returns
    -------
    SceneMotion
        With ``info["theta_star_deg"]`` (simulated onset of sliding),
    ``info["theta_star_model_deg"]`` (atan μs) and ``info["mu_s"]``.
    """
    check_all(
        [
            None if math.isfinite(rate_deg_s) and 0.05 <= rate_deg_s <= 20 else f"`rate_deg_s` must lie in [0.05, 20], got {rate_deg_s!r}",
            None if math.isfinite(hold_s) and 0 <= hold_s <= 60 else "`hold_s` must lie in [0, 60]",
            None if math.isfinite(slide_m) and 0.01 <= slide_m <= 1 else "`slide_m` must lie in [0.01, 1] m",
            None if 0.001 <= segment_s <= 0.5 else "`segment_s` must lie in [0.001, 0.5]",
        ],
        context="simulate_tilt",
    )
    preset = SURFACES[surface] if surface in SURFACES else None
    check_all([None if preset else f"unknown surface {surface!r}; choose one of {sorted(SURFACES)}",
               None if mu_s is None or (isinstance(mu_s, (int, float)) and 0 < mu_s < 1) else f"`mu_s` must lie in (0, 1), got {mu_s!r}",
               *(None if len(g) == 2 and math.isfinite(g[0]) and g[0] >= 0 and g[1] in ("flash", "object")
                 else f"`glitch_s` entries must be (time >= 0, 'flash' or 'object'), got {g!r}" for g in glitch_s)])
    mu_s = preset.mu_s_low if mu_s is None else float(mu_s)
    params = RobotParams(**SAMPLE_ROBOT, mu_s_high=max(preset.mu_s_high, mu_s), mu_s_low=mu_s, mu_k_ratio=preset.mu_k_ratio)
    theta_model = math.degrees(math.atan(mu_s))
    check_all([None if theta_model < 40 else f"{surface}: atan(mu_s) = {theta_model:.1f} deg is too steep for a tilt scene"])
    angle = lambda t: max(0.0, (t - hold_s) * rate_deg_s)  # noqa: E731
    state = np.zeros(4)
    parts: list[pd.DataFrame] = []
    t0, moved_at = 0.0, None
    t_limit = hold_s + (theta_model + 25) / rate_deg_s
    ts = params.ts
    while t0 < t_limit:
        seg = _still_inputs(segment_s, ts)
        deg = angle(t0 + segment_s / 2)
        res = simulate(params.replace(incline_deg=deg), seg, x0=state)
        f = _frame_of(res)
        f["t_s"] += t0
        f["board_deg"] = deg
        parts.append(f.iloc[:-1])
        last = f.iloc[-1:]
        state = res.states[-1].copy()
        t0 += (len(seg.t_s) - 1) * ts
        if moved_at is None and (abs(state[0]) > 1e-6 or abs(state[1]) > 1e-6):
            moved_at = t0
        if moved_at is not None and min(-state[0], -state[1]) >= slide_m:
            break
    else:
        raise InputError(f"tilt test on {surface}: the robot did not slide {slide_m} m by {t_limit:.0f} s")
    sim = pd.concat([*parts, last], ignore_index=True)
    t_star = _first_motion_time(sim)
    theta_star = angle(t_star - segment_s / 2)
    motion = pd.DataFrame({
        "t_s": sim["t_s"], "back_x_m": sim["back_x_m"], "front_x_m": sim["front_x_m"],
        "back_inflation": 0.0, "front_inflation": 0.0, "board_deg": sim["board_deg"],
    })
    scene = Scene(surface=surface, front_side=front_side, incline_deg=0.0, marker_mm=marker_mm)
    info = {
        "contact": "deflated (ABS casings)",
        "rate_deg_s": rate_deg_s,
        "hold_s": hold_s,
        "mu_s": mu_s,
        "mu_k": mu_s * params.mu_k_ratio,
        "theta_star_deg": theta_star,
        "theta_star_model_deg": theta_model,
        "t_slip_s": t_star,
        "segment_s": segment_s,
    }
    options: dict[str, Any] = {"pivot": "rear"}
    if rig:
        options["rig"] = True
        info["rig"] = "hinge, stopper and pull cord in view"
    if glitch_s:
        options["glitch_s"] = [(float(t), kind) for t, kind in glitch_s]
        info["glitches"] = [{"t_s": float(t), "kind": kind} for t, kind in glitch_s]
    return SceneMotion("tilt", scene, motion, params, _pressure_log(None, float(motion["t_s"].iloc[-1])), None, info,
                      renderer_options=options)


def simulate_slide(
    surface: str = "hdpe",
    *,
    incline_deg: float | None = None,
    hold_s: float = 0.5,
    slide_m: float = 0.2,
    front_side: Literal["right", "left"] = "right",
    marker_mm: float | None = 30.0,
) -> SceneMotion:
    """Slide test: both anchors deflated, released on a slope steeper than the static limit.

    The robot is held still for ``hold_s``, then released; the clip ends once it has
    slid ``slide_m``. Default slope: atan(μs) + 3°.

    Parameters
    ----------
    surface : str
        Surface preset (its deflated μs and μk).
    incline_deg : float, optional
        The slope, degrees; above the static limit atan(μs) and below 45.
    hold_s : float
        Time held still before the release, s.
    slide_m : float
        Slide distance that ends the clip, m.
    front_side : {"right", "left"}
        Image side the robot faces.
    marker_mm : float or None
        ArUco marker side, mm.

    Returns
    -------
    SceneMotion
        With ``info["mu_k"]`` and ``info["accel_m_s2"]`` = g (sin θ − μk cos θ).
    """
    check_all([None if surface in SURFACES else f"unknown surface {surface!r}; choose one of {sorted(SURFACES)}"])
    preset = SURFACES[surface]
    mu_s, mu_k = preset.mu_s_low, preset.mu_s_low * preset.mu_k_ratio
    limit = math.degrees(math.atan(mu_s))
    theta = limit + 3.0 if incline_deg is None else float(incline_deg)
    check_all(
        [
            None if math.isfinite(theta) and limit < theta < 45 else f"`incline_deg` must exceed the static limit atan({mu_s}) = {limit:.2f} deg and stay below 45, got {theta!r}",
            None if math.isfinite(hold_s) and 0 <= hold_s <= 30 else "`hold_s` must lie in [0, 30]",
            None if math.isfinite(slide_m) and 0.01 <= slide_m <= 1 else "`slide_m` must lie in [0.01, 1] m",
        ],
        context="simulate_slide",
    )
    params = RobotParams(**SAMPLE_ROBOT, mu_s_high=max(preset.mu_s_high, mu_s), mu_s_low=mu_s, mu_k_ratio=preset.mu_k_ratio,
                         incline_deg=theta)
    g = params.g
    accel = g * (math.sin(math.radians(theta)) - mu_k * math.cos(math.radians(theta)))
    t_slide = math.sqrt(2 * slide_m / accel)
    res = simulate(params, _still_inputs(t_slide, params.ts))
    sim = _frame_of(res)
    ts = params.ts
    n_hold = int(round(hold_s / ts))
    held = pd.DataFrame({"t_s": np.arange(n_hold) * ts, "back_x_m": 0.0, "front_x_m": 0.0, "v1": 0.0, "v2": 0.0})
    sim["t_s"] += n_hold * ts
    sim = pd.concat([held, sim], ignore_index=True)
    motion = pd.DataFrame({
        "t_s": sim["t_s"], "back_x_m": sim["back_x_m"], "front_x_m": sim["front_x_m"],
        "back_inflation": 0.0, "front_inflation": 0.0, "board_deg": theta,
    })
    scene = Scene(surface=surface, front_side=front_side, incline_deg=theta, marker_mm=marker_mm)
    info = {
        "contact": "deflated (ABS casings)",
        "mu_s": mu_s,
        "mu_k": mu_k,
        "theta_deg": theta,
        "static_limit_deg": limit,
        "release_s": n_hold * ts,
        "accel_m_s2": accel,
        "direction_of_slide": "backward (downhill)",
    }
    return SceneMotion("slide", scene, motion, params, _pressure_log(None, float(motion["t_s"].iloc[-1])), None, info)


# ---------------------------------------------------------------------------------
# Rendering


def _renderer_for(experiment: SceneMotion, camera: CameraConfig, render: RenderConfig) -> FrameRenderer:
    """A renderer with the robot placed so that its whole motion stays in view."""
    scene = experiment.scene
    geo = scene.geometry
    m = experiment.motion
    pivot, board_range = None, None
    if experiment.renderer_options.get("pivot") == "rear":
        # Tilt test: the hinge sits near the frame's rear edge and the board starts there.
        half_w = camera.width / 2 / camera.px_per_m
        pivot = -scene.forward_sign * (half_w - 0.03)
        board_range = (-0.001, 4 * half_w + 0.2)
    probe = FrameRenderer(scene, camera, dataclasses.replace(render, noise_sigma=0.0), pivot_x_m=pivot, board_range_m=board_range)
    angles = np.unique(np.round([m["board_deg"].min(), m["board_deg"].max()], 6))
    lo, hi = -np.inf, np.inf
    for a in angles:
        a_lo, a_hi = probe.visible_u_range(float(a), margin_px=10.0)
        lo, hi = max(lo, a_lo), min(hi, a_hi)
    if pivot is not None:
        lo = max(lo, 0.005)
    need_lo = float(m["back_x_m"].min())
    need_hi = geo.length_m + float(m["front_x_m"].max())
    room = hi - lo
    if need_hi - need_lo > room:
        raise InputError(
            f"the robot spans {need_hi - need_lo:.3f} m of board during the run but only {max(room, 0):.3f} m is in view: "
            "lower `px_per_m`, enlarge `size` or shorten the run"
        )
    start = (lo + hi) / 2 - (need_lo + need_hi) / 2
    if pivot is not None:
        start = hi - need_hi  # tilt: start high up the board, slide down towards the hinge
    options = experiment.renderer_options
    glitches = [(int(round(t * camera.fps)), kind) for t, kind in options.get("glitch_s", ())]
    return FrameRenderer(scene, camera, render, start_u_m=start, pivot_x_m=pivot, board_range_m=board_range,
                         rig=bool(options.get("rig", False)), glitches=glitches)


def _frame_poses(motion: pd.DataFrame, t: np.ndarray) -> list[Pose]:
    t_src = motion["t_s"].to_numpy()
    cols = {c: np.interp(t, t_src, motion[c].to_numpy(dtype=float)) for c in
            ("back_x_m", "front_x_m", "back_inflation", "front_inflation", "board_deg")}
    # The board angle steps between simulator segments: show the nearest sample.
    idx = np.clip(np.searchsorted(t_src, t), 0, len(t_src) - 1)
    cols["board_deg"] = motion["board_deg"].to_numpy(dtype=float)[idx]
    return [Pose(cols["back_x_m"][i], cols["front_x_m"][i], cols["back_inflation"][i], cols["front_inflation"][i],
                 float(np.round(cols["board_deg"][i], 9))) for i in range(len(t))]


def render_experiment(
    path: str | os.PathLike,
    experiment: SceneMotion,
    camera: CameraConfig | None = None,
    render: RenderConfig | None = None,
    *,
    progress: bool = True,
    notes: str = "",
) -> RenderedVideo:
    """Render an experiment to ``path`` (.mp4, H.264) with its ground truth beside it.

    Writes ``VIDEO.mp4``, ``VIDEO.json`` (sidecar), ``VIDEO_truth.csv``
    (:data:`~wormtrack.schema.TRUTH_COLUMNS`), ``VIDEO_strides.csv``, ``VIDEO_pressures.csv`` and
    ``VIDEO_pressures.mcap``, each atomically.

    Parameters
    ----------
    path : path-like
        The video, ``.mp4``.
    experiment : SceneMotion
        What to render (:func:`simulate_crawl`, :func:`simulate_tilt`, :func:`simulate_slide`).
    camera : CameraConfig, optional
        Frame size, rate, scale and pose (default ``CameraConfig()``).
    render : RenderConfig, optional
        Noise, blur, flicker, occlusion, encoding and seed (default ``RenderConfig()``).
    progress : bool
        Progress bar over frames.
    notes : str
        Recorded in the sidecar.

    Returns
    -------
    RenderedVideo

    Raises
    ------
    InputError
        Bad options, or a motion that does not fit in the view.
    """
    import time

    from tqdm import tqdm

    camera = camera or CameraConfig()
    render = render or RenderConfig()
    path = Path(path)
    check_all([None if path.suffix.lower() == ".mp4" else f"output must end in .mp4, got {path.name}"], context="render_experiment")
    renderer = _renderer_for(experiment, camera, render)
    fps = camera.fps
    n_frames = int(math.floor(experiment.duration_s * fps + 1e-9)) + 1
    check_all([None if n_frames >= 2 else "the run is shorter than two frames"], context="render_experiment")
    t_frames = np.arange(n_frames) / fps
    mid = _frame_poses(experiment.motion, t_frames)
    if render.blur > 0:
        offs = (np.arange(render.blur_samples) / (render.blur_samples - 1) - 0.5) * render.blur / fps
        sub_t = np.clip(t_frames[:, None] + offs[None, :], 0, experiment.duration_s)
        flat = _frame_poses(experiment.motion, sub_t.ravel())
        subs = [flat[i * render.blur_samples:(i + 1) * render.blur_samples] for i in range(n_frames)]
    else:
        subs = [[p] for p in mid]
    infos = []
    elapsed = [0.0]

    def frames():
        bar = tqdm(range(n_frames), desc=f"render {path.name}", unit="frame", disable=not progress, leave=False)
        for i in bar:
            t0 = time.perf_counter()
            image, info = renderer.render(subs[i], t_s=float(t_frames[i]), index=i)
            elapsed[0] += time.perf_counter() - t0
            infos.append(info)
            yield image[..., ::-1]  # RGB -> BGR

    # Deterministic (write_video's default): the same experiment and seed give the same
    # file. The index stays at the end, as the renderer has always written it: the
    # committed datasets/samples re-render byte for byte, and tests cut these files to
    # get a video that has lost its index.
    write_video(path, frames(), fps, crf=render.crf, options={"preset": render.preset}, faststart=False)
    stem = path.with_suffix("")
    left = []
    for p in mid:
        e = renderer.casing_edges_px(p)
        # "Left edge" in the image: the rear face when facing right, the front face otherwise.
        if experiment.scene.front_side == "right":
            left.append((e["back_rear"], e["front_rear"]))
        else:
            left.append((e["back_front"], e["front_front"]))
    left = np.array(left)
    truth = pd.DataFrame({
        "frame": np.arange(n_frames),
        "t_s": t_frames,
        "back_x_m": [p.back_x_m for p in mid],
        "front_x_m": [p.front_x_m for p in mid],
        "incline_deg": [experiment.scene.incline_deg if p.board_deg is None else p.board_deg for p in mid],
        "back_left_px": left[:, 0],
        "front_left_px": left[:, 1],
        "back_occluded": [int(i.back_occluded) for i in infos],
        "front_occluded": [int(i.front_occluded) for i in infos],
    })
    truth_path = save_csv(Path(f"{stem}_truth.csv"), truth, float_format="%.9g")
    from wormtrack.strides import empty_stride_table

    strides = experiment.strides if experiment.strides is not None else empty_stride_table()
    strides_path = save_csv(Path(f"{stem}_strides.csv"), strides)
    pressures_csv = save_csv(Path(f"{stem}_pressures.csv"), experiment.pressures)
    pressures_mcap: Path | None = Path(f"{stem}_pressures.mcap")
    try:
        from wormtrack.mcap_io import save_pressure_log
    except ImportError:  # pragma: no cover - mcap_io ships with the package
        warnings.warn("wormtrack.mcap_io is missing: no MCAP pressure log written")
        pressures_mcap = None
    else:
        save_pressure_log(pressures_mcap, experiment.pressures)
    corners = renderer.marker_corners_px()
    scene = experiment.scene
    geo = scene.geometry
    sidecar = {
        "fps": fps,
        "px_per_m": camera.px_per_m,
        "front_side": scene.front_side,
        "surface": scene.surface if scene.surface_after is None else f"{scene.surface}+{scene.surface_after}",
        "marker": None if corners is None else {
            "dictionary": "DICT_4X4_50", "id": scene.marker_id, "side_mm": scene.marker_mm,
            "corners_px": np.round(corners, 4).tolist(),
            "corner_order": "top-left, top-right, bottom-right, bottom-left (ArUco)",
        },
        "casing_length_mm": geo.casing_length_mm,
        "incline_deg": scene.incline_deg,
        "board_angle_varies": experiment.kind == "tilt",
        "experiment": experiment.kind,
        "size": [camera.width, camera.height],
        "n_frames": n_frames,
        "duration_s": float(t_frames[-1]),
        "notes": notes,
        "seed": render.seed,
        "truth_definition": "back_x_m/front_x_m: displacement of each casing from its rest position along the "
                            "travel axis, forward (back -> front casing) positive, at the middle of each frame's exposure",
        "camera": {**camera.to_dict(), "homography_m_to_px": renderer.hom.round(9).tolist(),
                   "scene_plane": "X right, Y up (m) in the plane of the robot's side; origin on the board's top edge "
                                  "below the image centre (before roll/perspective)"},
        "board": {"pivot_x_m": renderer.pivot_x_m, "start_u_m": renderer.start_u_m,
                  "transition_u_m": renderer.transition_u_m if scene.surface_after else None},
        "render": render.to_dict(),
        "scene": scene.to_dict(),
        "geometry": geo.to_dict(),
        "model": experiment.params.to_dict(),
        **{k: v for k, v in experiment.info.items()},
        "surface_presets": {name: SURFACES[name].to_dict() for name in {scene.surface, scene.surface_after} if name},
        "files": {"video": path.name, "truth": truth_path.name, "strides": strides_path.name,
                  "pressures_csv": pressures_csv.name, "pressures_mcap": None if pressures_mcap is None else pressures_mcap.name},
        "render_ms_per_frame": 1e3 * elapsed[0] / n_frames,
        "provenance": provenance(settings={"experiment": experiment.kind, "camera": camera.to_dict(), "render": render.to_dict()}),
    }
    if experiment.kind == "tilt":
        sidecar["board_deg_column"] = "incline_deg of the truth CSV (per frame)"
    sidecar_path = save_json(stem.with_suffix(".json"), sidecar)
    return RenderedVideo(path, sidecar_path, truth_path, strides_path, pressures_csv, pressures_mcap, n_frames,
                         1e3 * elapsed[0] / n_frames)


# ---------------------------------------------------------------------------------
# The shipped sample set

_SMALL = {"size": (854, 480), "px_per_m": 1600.0}

SAMPLES: tuple[dict[str, Any], ...] = (
    {"name": "hdpe_forward", "kind": "crawl", "surface": "hdpe", "direction": "forward", "duration_s": 21.0,
     "notes": "table 2: HDPE forward (8.9 mm/s), with HDPE's measured friction (1.0 inflated, 0.13 deflated)"},
    {"name": "hdpe_backward", "kind": "crawl", "surface": "hdpe", "direction": "backward", "duration_s": 21.0,
     "front_side": "left", "notes": "table 2: HDPE backward (7.0 mm/s); robot faces left. The model gives 7.8 mm/s (+11 %): it is "
              "mirror-symmetric, only the slower front anchor makes backward slower, and more lag would slip beyond 20 %"},
    {"name": "benchtop_forward", "kind": "crawl", "surface": "benchtop", "direction": "forward", "duration_s": 21.0,
     "notes": "table 2: benchtop (6.7 mm/s), 3.5 s strides"},
    {"name": "wood_forward", "kind": "crawl", "surface": "wood", "direction": "forward", "duration_s": 21.0,
     "notes": "table 2: wood (3.8 mm/s). Not reached: with anchors that hold (slip under 18 % of the stride) and a grip "
              "no higher than HDPE's 1.0 the model crawls no slower than 5.7 mm/s (+51 %; deflated casing 0.98, kinetic = "
              "static); 3.8 mm/s needs a grip of about 2 or anchors slipping some 60 % of the stride (the paper says "
              "wood's slipped)"},
    {"name": "foam_forward", "kind": "crawl", "surface": "foam", "direction": "forward", "duration_s": 21.0,
     "notes": "table 2: foam (5.4 mm/s). Not reached: the model gives 6.0 mm/s (+12 %) with the deflated casing at "
              "0.97, kinetic = static, silicone 1.0, the slowest friction whose foam + HDPE run also holds (0.98 gives "
              "5.7 mm/s here but lets that run's anchors slip 20 % of the stride); slower needs slip or a grip above HDPE's"},
    {"name": "aluminium_forward", "kind": "crawl", "surface": "aluminium", "direction": "forward", "duration_s": 21.0,
     "notes": "table 2: aluminium (5.8 mm/s), 3.5 s strides"},
    {"name": "foam_hdpe_transition", "kind": "crawl", "surface": "foam", "surface_after": "hdpe", "direction": "forward",
     "duration_s": 28.0, "stride_period_s": 3.5, "transition_m": 0.0,
     "notes": "table 2: foam + HDPE (5.8 mm/s); joint at the robot's front face, each anchor switches friction as it "
              "crosses. Not reached: the model gives 6.3 mm/s (+9 %), most of it with the front casing on HDPE and the "
              "back one still on foam; the paper took only spans with both on one surface. A foam casing gripping more "
              "than silicone on HDPE would stop the robot at the joint"},
    {"name": "hdpe_bidirectional", "kind": "crawl", "surface": "hdpe", "direction": "bidirectional", "duration_s": 70.0,
     "reverse_every_s": 32.5, "camera": _SMALL, "notes": "reverses every 32.5 s (two reversals); 854x480"},
    {"name": "hdpe_tilt", "kind": "tilt", "surface": "hdpe", "rate_deg_s": 1.0, "hold_s": 1.0, "slide_m": 0.12,
     "notes": "tilt test, anchors deflated, 1 deg/s; theta* = atan(0.13)"},
    {"name": "hdpe_slide", "kind": "slide", "surface": "hdpe", "slide_m": 0.2, "camera": {"fps": 60.0},
     "notes": "slide test on a fixed slope 3 deg above the static limit, anchors deflated; 60 fps"},
    {"name": "hdpe_incline_7p5", "kind": "crawl", "surface": "hdpe", "direction": "forward", "duration_s": 21.0,
     "incline_deg": 7.5,
     "notes": "crawling up 7.5 deg with HDPE's friction (paper: 6.1 mm/s). Not reached: the anchors hold and the model "
              "gives 8.6 mm/s (+41 %); the paper saw more slip on the incline"},
    {"name": "hdpe_hard", "kind": "crawl", "surface": "hdpe", "direction": "forward", "duration_s": 15.0,
     "camera": {"roll_deg": 4.0, "perspective_deg": 6.0},
     "render": {"noise_sigma": 3.0, "blur": 0.6, "flicker": 0.03, "occlusion_s": (6.0, 8.0), "crf": 24},
     "notes": "hard case: noise 3, motion blur 0.6, flicker 3 %, roll 4 deg, perspective 6 deg, hand crossing 6-8 s"},
)
"""Recipes of ``datasets/samples`` (``wormtrack synth samples``)."""


def experiment_from_recipe(recipe: dict[str, Any]) -> SceneMotion:
    """Simulate one sample recipe (an entry of :data:`SAMPLES`).

    Parameters
    ----------
    recipe : dict
        ``kind`` (crawl, tilt, slide), ``surface`` and that kind's settings.

    Returns
    -------
    SceneMotion
    """
    kind = recipe["kind"]
    common = {"surface": recipe["surface"], "front_side": recipe.get("front_side", "right"), "marker_mm": recipe.get("marker_mm", 30.0)}
    if kind == "crawl":
        return simulate_crawl(
            direction=recipe["direction"], duration_s=recipe["duration_s"], reverse_every_s=recipe.get("reverse_every_s"),
            incline_deg=recipe.get("incline_deg", 0.0), surface_after=recipe.get("surface_after"),
            transition_m=recipe.get("transition_m", 0.03), stride_period_s=recipe.get("stride_period_s"),
            friction=recipe.get("friction"), **common,
        )
    if kind == "tilt":
        return simulate_tilt(rate_deg_s=recipe.get("rate_deg_s", 1.0), hold_s=recipe.get("hold_s", 1.0),
                             slide_m=recipe.get("slide_m", 0.12), **common)
    if kind == "slide":
        return simulate_slide(incline_deg=recipe.get("incline_deg"), slide_m=recipe.get("slide_m", 0.2), **common)
    raise InputError(f"unknown experiment kind {kind!r}")


def make_samples(out_dir: str | os.PathLike, *, only: list[str] | None = None, progress: bool = True,
                 seed: int = 2019) -> pd.DataFrame:
    """Render the shipped sample set into ``out_dir`` with ``manifest.csv``.

    Deterministic: each video's seed is ``seed`` plus its position in :data:`SAMPLES`.

    Parameters
    ----------
    out_dir : path-like
        The folder (created).
    only : list of str, optional
        Names of the samples to render (the manifest then lists just those).
    progress : bool
        Progress bars.
    seed : int
        Seed of the first sample.

    Returns
    -------
    DataFrame
        The manifest (:data:`~wormtrack.schema.MANIFEST_COLUMNS`), also written as
        ``manifest.csv``.
    """
    from tqdm import tqdm

    names = [r["name"] for r in SAMPLES]
    unknown = sorted(set(only or []) - set(names))
    check_all([f"unknown sample {u!r}; choose from {names}" for u in unknown], context="make_samples")
    out_dir = Path(out_dir)
    rows = []
    picked = [(i, r) for i, r in enumerate(SAMPLES) if not only or r["name"] in only]
    for i, recipe in tqdm(picked, desc="samples", unit="video", disable=not progress):
        experiment = experiment_from_recipe(recipe)
        camera = CameraConfig(**recipe.get("camera", {}))
        render = RenderConfig(**{**recipe.get("render", {}), "seed": seed + i})
        video = out_dir / f"{recipe['name']}.mp4"
        render_experiment(video, experiment, camera, render, progress=progress, notes=recipe["notes"])
        scene = experiment.scene
        rows.append({
            "video": video.name,
            "surface": scene.surface if scene.surface_after is None else f"{scene.surface}+{scene.surface_after}",
            "direction": recipe.get("direction", "none"),
            "incline_deg": scene.incline_deg if recipe["kind"] != "tilt" else float("nan"),
            "repeat": 1,
            "px_per_m": camera.px_per_m,
            "marker_mm": scene.marker_mm,
            "front_side": scene.front_side,
            "notes": recipe["notes"],
        })
    manifest = pd.DataFrame(rows, columns=list(MANIFEST_COLUMNS))
    save_csv(out_dir / "manifest.csv", manifest)
    return manifest
