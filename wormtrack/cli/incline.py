"""``wormtrack incline tilt|slide|kinetic``: friction coefficients from incline tests."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wormtrack.cli._common import add_scale_arguments, print_usage, scale_sources
from wormtrack.errors import InputError

__all__ = ["register"]


def register(subparsers) -> None:
    incline = subparsers.add_parser(
        "incline",
        help="friction from tilt, slide and spring-scale tests",
        description="Friction coefficients from incline tests: the tilt angle at which the robot slips (μs = tan θ*), "
        "a block sliding down a fixed slope (μk = tan θ - a/(g cos θ)), or a spring-scale pull (μk = F/(M g)).",
    )
    commands = incline.add_subparsers(dest="incline_command", metavar="SUBCOMMAND")
    incline.set_defaults(handler=lambda args: print_usage(incline))

    tilt = commands.add_parser(
        "tilt",
        help="static friction from tilt-test videos",
        description="Measure the board angle in every frame, find when the robot slips and write DIR/tilt.json, "
        "tilt.csv, tilt.png (several videos: one folder per video plus DIR/tilt_summary.json with mean ± std).",
    )
    tilt.add_argument("videos", nargs="+", metavar="VIDEO")
    tilt.add_argument(
        "--angle-log",
        action="append",
        metavar="LOG",
        help="board-angle log (CSV t_s,angle_deg or MCAP) used instead of the video angle and cross-checked; "
        "give it once per video, in the same order",
    )
    tilt.add_argument("--angle-topic", metavar="TOPIC", help="MCAP topic of the angle (with an MCAP log)")
    tilt.add_argument("--angle-field", metavar="PATH", help="field of the angle in each MCAP message (degrees)")
    tilt.add_argument("--angle-offset", dest="angle_log_offset_s", type=float, default=0.0, metavar="S",
                      help="log time of the video's first frame, s")
    tilt.add_argument("--color", default="yellow", help="colour of the robot's markers (default: yellow)")
    tilt.add_argument("--targets", dest="n_targets", type=int, default=2, metavar="N",
                      help="markers of that colour on the robot (default: 2)")
    _common(tilt)
    tilt.set_defaults(handler=_tilt, output_dir=_output_dir)

    slide = commands.add_parser(
        "slide",
        help="kinetic friction from slide videos",
        description="Track a block sliding down a fixed slope, fit constant acceleration and write DIR/slide.json, "
        "slide.csv, slide.png. Several videos of one block at several tilts: one folder per video plus "
        "DIR/multi_tilt.json/.png, which give the scale (px/m) and μk without a ruler.",
    )
    slide.add_argument("videos", nargs="+", metavar="VIDEO")
    slide.add_argument("--color", required=True, help="colour of the block: yellow, green, red, blue, auto or H1,S1,V1:H2,S2,V2")
    _common(slide)
    slide.set_defaults(handler=_slide, output_dir=_output_dir)

    kinetic = commands.add_parser(
        "kinetic",
        help="kinetic friction from a spring-scale force",
        description="μk = F / (M g) from the force that keeps the robot sliding, and μk/μs when μs is given.",
    )
    kinetic.add_argument("--force-n", type=float, required=True, metavar="F", help="spring-scale force, N")
    kinetic.add_argument("--mass-kg", type=float, required=True, metavar="M", help="mass pulled, kg")
    kinetic.add_argument("--mu-s", type=float, metavar="X", help="static coefficient, for μk/μs")
    kinetic.add_argument("--force-uncertainty-n", type=float, default=0.0, metavar="U")
    kinetic.add_argument("--mass-uncertainty-kg", type=float, default=0.0, metavar="U")
    kinetic.add_argument("--out", metavar="DIR", help="also write DIR/kinetic.json")
    kinetic.set_defaults(handler=_kinetic, output_dir=_output_dir)


def _output_dir(args) -> Path | None:
    return Path(args.out) if args.out is not None else None


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fps", type=float, metavar="F", help="true frame rate (slow-motion footage, e.g. 240)")
    add_scale_arguments(parser)
    parser.add_argument("--start", dest="start_s", type=float, metavar="S", help="analyse from this time, s")
    parser.add_argument("--end", dest="end_s", type=float, metavar="S", help="analyse up to this time, s")
    parser.add_argument("--roi", metavar="X,Y,W,H", help="track only inside this rectangle")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder")


def _video_settings(video: str, args) -> dict:
    """The config fields of the options :func:`_common` adds, for one video.

    The scale by the one scale rule (the flags, else the video's sidecar), and the lens
    (``--camera``, else the sidecar's ``camera``), which the scale's marker or points
    are undistorted with too.
    """
    from wormtrack.calibrate import resolve_calibration

    roi = None
    if args.roi is not None:
        from wormtrack.track import parse_roi

        roi = parse_roi(args.roi)
    camera = args.camera
    if camera is None:
        from wormtrack.analyze import load_sidecar

        camera = (load_sidecar(video) or {}).get("camera")
    lens = None
    if camera is not None:
        from wormtrack.incline._common import load_lens

        lens = load_lens(camera, video)
    calibration = resolve_calibration(video, sources=scale_sources(args), camera=lens)
    return {
        "fps": args.fps, "start_s": args.start_s, "end_s": args.end_s, "roi": roi,
        "px_per_m": None if calibration is None else calibration.px_per_m, "camera": camera,
    }


def _inputs(videos: list[str]) -> dict[str, str]:
    """The videos of a multi-video summary, for its provenance."""
    return {f"video{k}": v for k, v in enumerate(videos)}


def _folders(out: Path, videos: list[str]) -> list[Path]:
    if len(videos) == 1:
        return [out]
    stems = [Path(v).stem for v in videos]
    if len(set(stems)) < len(stems):
        return [out / f"{k:02d}_{stem}" for k, stem in enumerate(stems, 1)]
    return [out / stem for stem in stems]


def _check_videos(videos: list[str]) -> None:
    from wormtrack.video import is_video_source

    missing = [v for v in videos if not is_video_source(v)]
    if missing:
        raise InputError("video not found: " + ", ".join(missing))


def _each_video(args, analyze, save, configs) -> list:
    """Analyse and save every video (one folder each when several), printing each message.

    ``configs(k, settings)`` gives the config of ``analyze`` for the ``k``-th
    video from the common settings (:func:`_video_settings`), in the order of
    ``args.videos``.
    """
    _check_videos(args.videos)
    results = []
    for k, (video, folder) in enumerate(zip(args.videos, _folders(Path(args.out), args.videos))):
        result = analyze(video, configs(k, _video_settings(video, args)))
        save(result, folder)
        results.append(result)
        print(f"{Path(video).name}: {result.message}")
    return results


def _save_summary(path: Path, record: dict, videos: list[str]) -> None:
    from wormtrack.outputs import provenance, save_json

    save_json(path, record | {"provenance": provenance(inputs=_inputs(videos))})


def _tilt(args) -> int:
    from wormtrack.incline import TiltConfig, analyze_tilt, save_tilt, summarize_trials

    logs = args.angle_log or [None] * len(args.videos)
    if len(logs) != len(args.videos):
        raise InputError(f"--angle-log given {len(logs)} times for {len(args.videos)} videos: give one per video")
    common = {
        "angle_topic": args.angle_topic,
        "angle_field": args.angle_field,
        "angle_log_offset_s": args.angle_log_offset_s,
        "color": args.color,
        "n_targets": args.n_targets,
    }
    results = _each_video(args, analyze_tilt, save_tilt,
                          lambda k, settings: TiltConfig(angle_log=logs[k], **common, **settings))
    if len(results) > 1:
        summary = summarize_trials(results)
        _save_summary(Path(args.out) / "tilt_summary.json", summary.to_dict(), args.videos)
        print(summary.message)
    failed = [r for r in results if r.status == "failed"]
    if failed:
        # The outputs say "failed" and why (so they are published), never a μs; the
        # run itself fails, with the one-line error of any refused input.
        message = "; ".join(f"{Path(r.video).name}: tilt test failed: {r.failure_reason}" for r in failed)
        print(f"wormtrack: error: {' '.join(message.split())}", file=sys.stderr)
        return 2
    return 0


def _slide(args) -> int:
    from wormtrack.incline import SlideConfig, analyze_slide, fit_multi_tilt, save_slide
    from wormtrack.outputs import save_figure

    results = _each_video(args, analyze_slide, save_slide, lambda k, settings: SlideConfig(color=args.color, **settings))
    if len(results) > 1:
        try:
            fit = fit_multi_tilt(results)
        except InputError as error:
            print(f"multi-tilt fit skipped: {error}")
            return 0
        out = Path(args.out)
        _save_summary(out / "multi_tilt.json", fit.to_dict(), args.videos)
        save_figure(out / "multi_tilt.png", fit.plot())
        print(
            f"multi-tilt fit ({len(results)} tilts): scale = {fit.scale_px_per_m:.1f} ± {fit.scale_uncertainty_px_per_m:.1f} px/m, "
            f"μk = {fit.mu_k:.4f} ± {fit.mu_k_uncertainty:.4f} (spread of the per-tilt values {fit.mu_k_spread:.4f})"
        )
    return 0


def _kinetic(args) -> int:
    from wormtrack.incline import kinetic_from_force
    from wormtrack.outputs import provenance, save_json

    result = kinetic_from_force(
        args.force_n,
        args.mass_kg,
        mu_s=args.mu_s,
        force_uncertainty_n=args.force_uncertainty_n,
        mass_uncertainty_kg=args.mass_uncertainty_kg,
    )
    if args.out:
        save_json(Path(args.out) / "kinetic.json", result.to_dict() | {"provenance": provenance(settings={k: v for k, v in vars(args).items() if not callable(v)})})
    print(result.message)
    return 0
