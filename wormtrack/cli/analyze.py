"""``wormtrack analyze VIDEO``: casing trajectories, strides and the figure-11 plot of one video."""

from __future__ import annotations

import argparse
from pathlib import Path

from wormtrack.cli._common import add_scale_arguments, finite_number

__all__ = ["register"]


def _incline(text: str):
    return "auto" if text.strip().lower() == "auto" else finite_number("--incline-deg")(text)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "analyze",
        help="track the robot's casings, segment strides (trajectory.csv, strides.csv, summary.json)",
        description=(
            "Track the two yellow casings of the robot, measure their displacements along the travel axis in "
            "metres and segment the strides. A sidecar VIDEO.json beside the video supplies defaults (fps, "
            "px_per_m, front_side, surface, marker, casing_length_mm, incline_deg). Writes trajectory.csv, "
            "strides.csv, summary.json, trajectory.png and targets.png (where the casings were found) into DIR (default reports/<video stem>/)."
        ),
    )
    parser.add_argument("video", type=Path, help="video file")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default reports/<video stem>/)")
    add_scale_arguments(parser, casing=True)
    parser.add_argument("--anchors", default="casings", metavar="SPEC",
                        help="what anchors the crawler: casings (default: the robot's two casings, by colour), "
                             "tags:DICT:ID,ID,... (one anchor per fiducial tag), seeds:\"X,Y;X,Y;...\" (points at "
                             "--seed-frame, followed by appearance) or color:N[:COLOUR] (N blobs of one colour); "
                             "other than casings writes anchors.csv, cycles.csv, gait.png")
    parser.add_argument("--anchor-names", metavar="A,B,...",
                        help="names of the anchors, rows from the rear forward, left to right in a row "
                             "(e.g. rear_left,rear_right,front_left,front_right; default back,front for two)")
    parser.add_argument("--axis", default="auto", metavar="auto|x|y|DEG",
                        help="travel direction of --anchors other than casings: the anchors' mean motion (default), "
                             "an image axis or an angle counter-clockwise from +x")
    parser.add_argument("--front", dest="front_side", choices=("right", "left", "up", "down"),
                        help="image side the crawler faces (default right for casings; the way it moved for other anchors)")
    parser.add_argument("--surface", metavar="NAME", help="surface name, recorded in the summary")
    parser.add_argument("--color", metavar="SPEC", help="casing colour: auto:yellow (default, learnt), yellow, auto, or H1,S1,V1:H2,S2,V2")
    parser.add_argument("--roi", metavar="X,Y,W,H", help="look for the casings only inside this rectangle (pixels)")
    parser.add_argument("--seed", dest="seeds", metavar="X,Y;X,Y",
                        help="a point on the back casing, then one on the front casing (pixels, OpenCV pixel centres): "
                             "the casings are the blobs there")
    parser.add_argument("--seed-frame", type=int, default=0, metavar="N",
                        help="frame of the analysed span the seeds are given in (default 0, its first)")
    parser.add_argument("--fps", type=finite_number("--fps"), metavar="F", help="true frame rate (slow-motion footage)")
    parser.add_argument("--start", dest="start_s", type=finite_number("--start"), metavar="S", help="start time, s")
    parser.add_argument("--end", dest="end_s", type=finite_number("--end"), metavar="S", help="end time, s")
    parser.add_argument("--incline-deg", type=_incline, metavar="F|auto", help="board angle, degrees (forward uphill positive), or auto")
    parser.add_argument("--edge", choices=("centre", "rear", "front", "left", "right", "centroid"), default="centre",
                        help="point of each casing to follow (default centre: both edges averaged)")
    parser.add_argument("--overlay", action="store_true", help="also write overlay.mp4 with the detections drawn")
    parser.add_argument("--mcap", action="store_true", help="also write results.mcap (Foxglove)")
    parser.add_argument("--no-sidecar", action="store_true", help="ignore VIDEO.json")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run, output_dir=_output_dir)


def _output_dir(args: argparse.Namespace) -> Path:
    return args.out if args.out is not None else Path("reports") / args.video.stem


def run(args: argparse.Namespace) -> int:
    from wormtrack.analyze import AnalysisConfig, analyze_video, save_analysis
    from wormtrack.analyze_anchors import parse_anchor_spec

    spec = parse_anchor_spec(args.anchors)
    if spec.kind != "casings":
        return _run_anchors(args, spec)
    if args.axis.lower() != "auto" or args.anchor_names:
        from wormtrack.errors import InputError

        raise InputError("--axis and --anchor-names are for --anchors other than casings (the casings' axis is measured)")

    config = AnalysisConfig(
        px_per_m=args.px_per_m,
        marker_mm=args.marker_mm,
        marker_dict=args.marker_dict,
        casing_length_mm=args.casing_length_mm,
        board=args.board,
        square_mm=args.square_mm,
        known=args.known,
        camera=args.camera,
        front_side=args.front_side,
        surface=args.surface,
        color=args.color,
        roi=args.roi,
        fps=args.fps,
        start_s=args.start_s,
        end_s=args.end_s,
        incline_deg=args.incline_deg,
        overlay=args.overlay,
        mcap=args.mcap,
        edge=args.edge,
        use_sidecar=not args.no_sidecar,
        progress=False if args.no_progress else None,
        seeds=args.seeds,
        seed_frame=args.seed_frame,
    )
    analysis = analyze_video(args.video, config)
    out = _output_dir(args)
    files = save_analysis(analysis, out)
    summary = analysis.summary
    parts = [f"{name}: {s['n_strides']} strides" for name, s in summary["strides"].items() if s["n_strides"]]
    casing = summary["tracking"].get("casing_length_mm")
    scale = f"; casing {casing:.1f} mm on the plane ({summary['calibration']['source']})" if casing else ""
    print(f"{args.video.name}: {', '.join(parts) or 'no strides'}{scale}; wrote {len(files)} files to {out}")
    return 0


def _run_anchors(args: argparse.Namespace, spec) -> int:
    from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors, save_anchor_analysis
    from wormtrack.cli._common import scale_sources
    from wormtrack.errors import InputError

    if args.seeds is not None:
        raise InputError("--seed picks the two casings; with --anchors give seeds:X,Y;X,Y;... instead")
    names = tuple(n.strip() for n in args.anchor_names.split(",")) if args.anchor_names else None
    axis = args.axis if args.axis.lower() in ("auto", "x", "y") else finite_number("--axis")(args.axis)
    config = AnchorConfig(anchors=spec, names=names, axis=axis, front=args.front_side, scale=scale_sources(args),
                          camera=args.camera, seed_frame=args.seed_frame, start_s=args.start_s, end_s=args.end_s,
                          fps=args.fps, roi=args.roi, use_sidecar=not args.no_sidecar,
                          progress=False if args.no_progress else None)
    analysis = analyze_anchors(args.video, config)
    out = _output_dir(args)
    files = save_anchor_analysis(analysis, out)
    gait = analysis.summary["gait"]
    measured = (f"{gait['regular_cycles']} cycles of {gait['period_s']:.2f} s, {gait['length_m'] * 1e3:.1f} mm, "
                f"{gait['speed_m_s'] * 1e3:.2f} mm/s" if gait["regular_cycles"] else "no complete gait cycle")
    groups = " | ".join("+".join(g) for g in analysis.summary["anchors"]["groups"])
    print(f"{args.video.name}: {len(analysis.positions.attrs['order'])} anchors ({groups}); {measured}; "
          f"wrote {len(files)} files to {out}")
    return 0
