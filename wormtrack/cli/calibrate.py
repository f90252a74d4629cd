"""``wormtrack calibrate camera SOURCE``: the lens model from views of a checkerboard."""

from __future__ import annotations

import argparse
from pathlib import Path

from wormtrack.cli._common import finite_number

__all__ = ["register"]


def register(subparsers) -> None:
    parser = subparsers.add_parser("calibrate", help="calibrate the camera's lens (camera.json)")
    commands = parser.add_subparsers(dest="calibrate_command", metavar="WHAT")
    camera = commands.add_parser(
        "camera",
        help="fit OpenCV's camera model to a checkerboard held at several poses",
        description=(
            "Find a checkerboard in a folder of images or in frames sampled over a video, fit OpenCV's camera "
            "model (calibrateCamera) and write it as JSON for --camera. Views without the whole board are skipped."
        ),
    )
    camera.add_argument("source", type=Path, help="video, or folder of images, of the board at different poses")
    camera.add_argument("--board", required=True, metavar="COLSxROWS", help="inner corners of the checkerboard")
    camera.add_argument("--square-mm", required=True, type=finite_number("--square-mm"), metavar="S", help="side of a square, mm")
    camera.add_argument("--model", choices=("standard", "rational", "fisheye"), default="standard",
                        help="distortion model (default standard: k1 k2 p1 p2 k3)")
    camera.add_argument("--max-frames", type=int, default=60, metavar="N", help="frames sampled from a video (default 60)")
    camera.add_argument("--out", type=Path, required=True, metavar="JSON", help="where to write the camera model")
    camera.set_defaults(handler=run_camera)
    parser.set_defaults(handler=lambda args: parser.print_help() or 2)


def run_camera(args: argparse.Namespace) -> int:
    from wormtrack.calibrate import parse_board
    from wormtrack.errors import InputError
    from wormtrack.lens import calibrate_camera, save_camera
    from wormtrack.outputs import provenance

    if args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, not {args.max_frames}")
    if not args.source.exists():
        raise InputError(f"not found: {args.source}")
    pattern = parse_board(args.board)
    camera = calibrate_camera(args.source, pattern, args.square_mm / 1000.0, model=args.model, max_frames=args.max_frames)
    settings = {"board": list(pattern), "square_mm": args.square_mm, "model": args.model, "max_frames": args.max_frames}
    inputs = {"source": args.source} if args.source.is_file() else {}
    save_camera(args.out, camera, provenance=provenance(settings=settings, inputs=inputs))
    used = len(camera.details["views_used"])
    print(f"{args.source.name}: {args.model} model from {used} of {camera.details['views']} views, "
          f"RMS reprojection error {camera.rms_px:.3f} px; wrote {args.out}")
    return 0
