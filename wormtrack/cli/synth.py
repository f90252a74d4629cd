"""``wormtrack synth``: render ground-truthed synthetic experiments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wormtrack.errors import InputError

__all__ = ["register"]


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 1280x720, got {text!r}") from None
    return w, h


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START,END in seconds, got {text!r}") from None
    return a, b


def _camera_render_options(p: argparse.ArgumentParser) -> None:
    cam = p.add_argument_group("camera")
    cam.add_argument("--size", type=_size, default=(1280, 720), help="frame size WxH (even), default 1280x720")
    cam.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    cam.add_argument("--px-per-m", type=float, default=2500.0, help="scale of the robot's plane, px/m (default 2500)")
    cam.add_argument("--roll-deg", type=float, default=0.0, help="camera roll, degrees")
    cam.add_argument("--perspective", type=float, default=0.0, metavar="DEG", help="camera yaw (keystone along the travel axis), degrees")
    cam.add_argument("--pitch", type=float, default=0.0, metavar="DEG", help="camera pitch, degrees")
    ren = p.add_argument_group("rendering")
    ren.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="sensor noise, grey levels")
    ren.add_argument("--blur", type=float, default=0.0, metavar="EXPOSURE", help="motion blur: exposure as a fraction of the frame period")
    ren.add_argument("--flicker", type=float, default=0.0, help="relative brightness flicker (0.02 = 2%%)")
    ren.add_argument("--occlusion", type=_pair, default=None, metavar="START,END", help="a hand crosses the view in this time window, s")
    ren.add_argument("--crf", type=int, default=18, help="H.264 CRF (default 18)")
    ren.add_argument("--preset", default="medium", help="libx264 preset (default medium)")
    ren.add_argument("--seed", type=int, default=0)
    sc = p.add_argument_group("scene")
    sc.add_argument("--surface", default="hdpe", help="hdpe, benchtop, wood, foam or aluminium")
    sc.add_argument("--front", choices=("right", "left"), default="right", help="image side the robot faces")
    sc.add_argument("--marker-mm", type=float, default=30.0, help="ArUco marker side, mm (0 = no marker)")
    p.add_argument("--out", required=True, help="output VIDEO.mp4 (ground truth files are written beside it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _glitch(text: str) -> tuple[float, str]:
    """``T:KIND`` -> (T, KIND) for --glitch."""
    when, _, kind = text.partition(":")
    try:
        t = float(when)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected T:KIND (e.g. 1.5:flash), got {text!r}") from None
    if kind not in ("flash", "object") or not t >= 0:
        raise argparse.ArgumentTypeError(f"expected T:KIND with T >= 0 and KIND flash or object, got {text!r}")
    return t, kind


def register(subparsers) -> None:
    parser = subparsers.add_parser("synth", help="render synthetic experiments with ground truth",
                                   description="Render simulated experiments of the robot as videos with exact ground truth.")
    sub = parser.add_subparsers(dest="synth_command", metavar="KIND")
    crawl = sub.add_parser("crawl", help="the table-1 gait on a surface")
    crawl.add_argument("--direction", choices=("forward", "backward", "bidirectional"), default="forward")
    crawl.add_argument("--reverse-every-s", type=float, default=None, help="bidirectional: reverse every this many s (32.5)")
    crawl.add_argument("--duration-s", type=float, default=20.0)
    crawl.add_argument("--incline-deg", type=float, default=0.0, help="fixed slope, degrees (forward uphill)")
    crawl.add_argument("--surface-after", default=None, help="second surface ahead of the robot (e.g. foam -> hdpe)")
    crawl.add_argument("--transition-m", type=float, default=0.03, help="distance of the joint ahead of the robot, m")
    crawl.add_argument("--stride-period-s", type=float, default=None, help="default: the surface's table-2 period")
    _camera_render_options(crawl)
    crawl.set_defaults(handler=_run, output_dir=_video_folder)
    tilt = sub.add_parser("tilt", help="tilt test: the board angle ramps until the robot slides")
    tilt.add_argument("--rate-deg-s", type=float, default=1.0)
    tilt.add_argument("--hold-s", type=float, default=1.0)
    tilt.add_argument("--slide-m", type=float, default=0.12)
    tilt.add_argument("--mu-s", type=float, default=None, help="static friction (slip at atan(mu_s)); default the surface's")
    tilt.add_argument("--rig", action="store_true", help="draw the hinge, a stopper and the pull cord")
    tilt.add_argument("--glitch", type=_glitch, action="append", default=[], metavar="T:KIND",
                      help="a one-frame flash or yellow object at T s (KIND flash or object); repeatable")
    _camera_render_options(tilt)
    tilt.set_defaults(handler=_run, output_dir=_video_folder)
    slide = sub.add_parser("slide", help="slide test: released on a slope steeper than its static limit")
    slide.add_argument("--incline-deg", type=float, default=None, help="default: static limit + 3 degrees")
    slide.add_argument("--hold-s", type=float, default=0.5)
    slide.add_argument("--slide-m", type=float, default=0.2)
    _camera_render_options(slide)
    slide.set_defaults(handler=_run, output_dir=_video_folder)
    samples = sub.add_parser("samples", help="render the shipped sample set (datasets/samples)")
    samples.add_argument("--out", default="datasets/samples", help="output folder (default datasets/samples)")
    samples.add_argument("--only", nargs="+", default=None, metavar="NAME", help="render only these samples")
    samples.add_argument("--seed", type=int, default=2019)
    samples.add_argument("--no-progress", action="store_true")
    samples.set_defaults(handler=_samples, output_dir=lambda args: Path(args.out))
    parser.set_defaults(handler=lambda args: (parser.print_help(sys.stderr), 2)[1])


def _video_folder(args) -> Path:
    # The video and its ground-truth files are one set, published together.
    return Path(args.out).parent


def _configs(args):
    from wormtrack.synth import CameraConfig, RenderConfig

    camera = CameraConfig(size=tuple(args.size), fps=args.fps, px_per_m=args.px_per_m, roll_deg=args.roll_deg,
                          perspective_deg=args.perspective, pitch_deg=args.pitch)
    render = RenderConfig(noise_sigma=args.noise, blur=args.blur, flicker=args.flicker, occlusion_s=args.occlusion,
                          crf=args.crf, preset=args.preset, seed=args.seed)
    return camera, render


def _run(args) -> int:
    from wormtrack.synth import render_experiment, simulate_crawl, simulate_slide, simulate_tilt

    if args.marker_mm < 0:
        raise InputError(f"--marker-mm must be >= 0, got {args.marker_mm}")
    marker = args.marker_mm or None
    camera, render = _configs(args)
    common = {"surface": args.surface, "front_side": args.front, "marker_mm": marker}
    if args.synth_command == "crawl":
        experiment = simulate_crawl(direction=args.direction, duration_s=args.duration_s, reverse_every_s=args.reverse_every_s,
                                    incline_deg=args.incline_deg, surface_after=args.surface_after,
                                    transition_m=args.transition_m, stride_period_s=args.stride_period_s, **common)
    elif args.synth_command == "tilt":
        experiment = simulate_tilt(rate_deg_s=args.rate_deg_s, hold_s=args.hold_s, slide_m=args.slide_m, mu_s=args.mu_s,
                                   rig=args.rig, glitch_s=args.glitch, **common)
    else:
        experiment = simulate_slide(incline_deg=args.incline_deg, hold_s=args.hold_s, slide_m=args.slide_m, **common)
    out = render_experiment(args.out, experiment, camera, render, progress=not args.no_progress and sys.stderr.isatty())
    print(f"wrote {out.video} ({out.n_frames} frames, {out.render_ms_per_frame:.1f} ms/frame to render) "
          f"and {out.sidecar.name}, {out.truth.name}, {out.strides.name}, {out.pressures_csv.name}")
    return 0


def _samples(args) -> int:
    from wormtrack.synth import make_samples

    manifest = make_samples(args.out, only=args.only, progress=not args.no_progress and sys.stderr.isatty(), seed=args.seed)
    print(f"wrote {len(manifest)} videos and manifest.csv to {args.out}")
    return 0
