"""``wormtrack track VIDEO``: follow coloured targets, write ``tracks.csv`` and ``tracks.json``."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from wormtrack.calibrate import resolve_calibration
from wormtrack.cli._common import finite_number
from wormtrack.errors import InputError
from wormtrack.outputs import provenance, save_csv, save_json
from wormtrack.track import TrackConfig, track_targets

CSV_COLUMNS = ["frame", "t_s", "target", "x_px", "y_px", "x_m", "y_m", "area_px", "ok"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track coloured targets in a video (tracks.csv)",
        description=(
            "Find N targets of one colour in every frame, keep their identities, and write "
            "DIR/tracks.csv (frame,t_s,target,x_px,y_px,x_m,y_m,area_px,ok) and DIR/tracks.json."
        ),
    )
    parser.add_argument("video", type=Path, help="video file")
    parser.add_argument("--targets", type=int, default=1, metavar="N", help="number of targets (default 1)")
    parser.add_argument(
        "--color",
        default="yellow",
        metavar="SPEC",
        help="yellow, green, red, blue, auto (learnt from the video), auto:<name>, or H1,S1,V1:H2,S2,V2 "
        "(OpenCV HSV, H 0-179). Default yellow",
    )
    scale = parser.add_mutually_exclusive_group()
    scale.add_argument("--px-per-m", type=finite_number("--px-per-m"), metavar="F", help="scale: pixels per metre (along image y)")
    scale.add_argument("--marker-mm", type=finite_number("--marker-mm"), metavar="F", help="side of an ArUco DICT_4X4_50 marker in view, mm")
    parser.add_argument(
        "--pixel-aspect",
        type=finite_number("--pixel-aspect"),
        metavar="F",
        help="pixel width/height (default: the container's sample aspect ratio, else 1)",
    )
    parser.add_argument("--fps", type=finite_number("--fps"), metavar="F", help="true frame rate (slow-motion footage); times become frame/F")
    parser.add_argument("--roi", metavar="X,Y,W,H", help="track only inside this rectangle (pixels)")
    parser.add_argument("--start", type=finite_number("--start"), metavar="S", help="start time, s")
    parser.add_argument("--end", type=finite_number("--end"), metavar="S", help="end time, s")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run, output_dir=lambda args: args.out)


def run(args: argparse.Namespace) -> int:
    config = TrackConfig(
        n_targets=args.targets,
        color=args.color,
        roi=args.roi,
        start_s=args.start,
        end_s=args.end,
        fps=args.fps,
    )
    if args.pixel_aspect is not None and args.pixel_aspect <= 0:
        raise InputError(f"--pixel-aspect must be positive, not {args.pixel_aspect}")
    calibration = resolve_calibration(
        args.video,
        px_per_m=args.px_per_m,
        marker_side_m=args.marker_mm / 1000 if args.marker_mm is not None else None,
        pixel_aspect=args.pixel_aspect,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tracks = track_targets(args.video, config, progress=False if args.no_progress else None)
    notes = [str(w.message) for w in caught]

    table = tracks.copy()
    if calibration is not None:
        x_m, y_m = calibration.to_metres(table["x_px"].to_numpy(), table["y_px"].to_numpy())
    else:
        x_m = y_m = np.full(len(table), np.nan)
    table["x_m"], table["y_m"] = x_m, y_m
    table = table[CSV_COLUMNS]

    out = args.out
    save_csv(out / "tracks.csv", table)
    info = tracks.attrs["video"]
    color = tracks.attrs["color"]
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
                "mean_area_px": float(seen.area_px.mean()) if len(seen) else None,
            }
        )
    settings = {
        "targets": args.targets,
        "color": args.color,
        "roi": config.roi,
        "start_s": args.start,
        "end_s": args.end,
        "fps": args.fps,
        "px_per_m": args.px_per_m,
        "marker_mm": args.marker_mm,
        "pixel_aspect": args.pixel_aspect,
    }
    summary = {
        "provenance": provenance(settings=settings, inputs={"video": args.video}),
        "video": info.to_dict(),
        "frames_tracked": int(tracks.attrs["n_frames"]),
        "complete": not notes,
        "warnings": notes,
        "color_used": {"name": color.name, "hsv": color.spec},
        "calibration": calibration.to_dict() if calibration is not None else None,
        "targets": per_target,
        "columns": CSV_COLUMNS,
    }
    save_json(out / "tracks.json", summary)
    for note in notes:
        warnings.warn(note, stacklevel=1)
    return 0
