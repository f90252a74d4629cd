"""``wormtrack track VIDEO``: follow coloured targets or fiducial tags, write ``tracks.csv`` and ``tracks.json``."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

from wormtrack.calibrate import resolve_calibration
from wormtrack.cli._common import finite_number
from wormtrack.errors import InputError
from wormtrack.fiducials import DEFAULT_DICTIONARY, TagTrackConfig, display_name, parse_tag_spec, resolve_dictionary
from wormtrack.outputs import provenance, save_csv, save_json
from wormtrack.track import TrackConfig, track_targets

CSV_COLUMNS = ["frame", "t_s", "target", "x_px", "y_px", "x_m", "y_m", "area_px", "ok"]
#: Tag targets add the template fit's correlation (see wormtrack.fiducials.TagDetection).
TAG_CSV_COLUMNS = [*CSV_COLUMNS, "score"]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track coloured targets or fiducial tags in a video (tracks.csv)",
        description=(
            "Find N targets of one colour (or ArUco/AprilTag tags, one target per id) in every frame, keep "
            "their identities, and write DIR/tracks.csv (frame,t_s,target,x_px,y_px,x_m,y_m,area_px,ok; "
            "tags add score and target is the tag id), DIR/tracks.json and, for colour targets, DIR/targets.png "
            "(the frame they were chosen in, labelled)."
        ),
    )
    parser.add_argument("video", type=Path, help="video file")
    parser.add_argument(
        "--targets",
        default="1",
        metavar="N|tag:DICT[:IDS]",
        help="number of coloured targets (default 1), or fiducial tags: tag:36h11 (every id seen) or "
        "tag:36h11:0,2,3 (those ids); any ArUco/AprilTag dictionary",
    )
    parser.add_argument(
        "--color",
        metavar="SPEC",
        help="yellow, green, red, blue, auto (learnt from the video), auto:<name>, or H1,S1,V1:H2,S2,V2 "
        "(OpenCV HSV, H 0-179). Default yellow",
    )
    scale = parser.add_mutually_exclusive_group()
    scale.add_argument("--px-per-m", type=finite_number("--px-per-m"), metavar="F", help="scale: pixels per metre (along image y)")
    scale.add_argument("--marker-mm", type=finite_number("--marker-mm"), metavar="F", help="side of a marker in view (see --marker-dict), mm")
    parser.add_argument("--marker-dict", metavar="NAME", help=f"dictionary of the --marker-mm marker (default {DEFAULT_DICTIONARY}; e.g. 36h11)")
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


def _config(args: argparse.Namespace) -> TrackConfig | TagTrackConfig:
    spec = str(args.targets).strip()
    if spec.lower().startswith("tag"):
        if args.color is not None:
            raise InputError("--color is for coloured targets, not tags (--targets tag:...)")
        dictionary, ids = parse_tag_spec(spec)
        return TagTrackConfig(dictionary, ids=ids, roi=args.roi, start_s=args.start, end_s=args.end, fps=args.fps)
    try:
        n_targets = int(spec)
    except ValueError:
        raise InputError(f"--targets must be a number of targets or tag:DICTIONARY[:IDS], not {spec!r}") from None
    return TrackConfig(
        n_targets=n_targets,
        color=args.color if args.color is not None else "yellow",
        roi=args.roi,
        start_s=args.start,
        end_s=args.end,
        fps=args.fps,
    )


def run(args: argparse.Namespace) -> int:
    config = _config(args)
    tags = isinstance(config, TagTrackConfig)
    if args.pixel_aspect is not None and args.pixel_aspect <= 0:
        raise InputError(f"--pixel-aspect must be positive, not {args.pixel_aspect}")
    if args.marker_dict is not None:
        marker_dict = resolve_dictionary(args.marker_dict)
        if args.marker_mm is None:
            raise InputError("--marker-dict names the dictionary of the --marker-mm marker: give --marker-mm too")
    else:
        marker_dict = None
    calibration = resolve_calibration(
        args.video,
        px_per_m=args.px_per_m,
        marker_side_m=args.marker_mm / 1000 if args.marker_mm is not None else None,
        pixel_aspect=args.pixel_aspect,
        marker_dictionary=marker_dict,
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
    columns = TAG_CSV_COLUMNS if tags else CSV_COLUMNS
    table = table[columns]

    out = args.out
    save_csv(out / "tracks.csv", table)
    info = tracks.attrs["video"]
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
    if tags:
        for entry in per_target:
            entry["redetected_frames"] = tracks.attrs["redetected"][entry["target"]]
    settings = {
        "targets": config.label if tags else config.n_targets,
        "color": None if tags else (args.color if args.color is not None else "yellow"),
        "roi": config.roi,
        "start_s": args.start,
        "end_s": args.end,
        "fps": args.fps,
        "px_per_m": args.px_per_m,
        "marker_mm": args.marker_mm,
        "marker_dict": marker_dict,
        "pixel_aspect": args.pixel_aspect,
    }
    summary = {
        "provenance": provenance(settings=settings, inputs={"video": args.video}),
        "video": info.to_dict(),
        "frames_tracked": int(tracks.attrs["n_frames"]),
        "complete": not notes,
        "warnings": notes,
        **(
            {"tags": {"dictionary": config.dictionary, "name": display_name(config.dictionary), "ids": list(tracks.attrs["ids"])}}
            if tags
            else {"color_used": {"name": tracks.attrs["color"].name, "hsv": tracks.attrs["color"].spec}}
        ),
        "calibration": calibration.to_dict() if calibration is not None else None,
        "targets": per_target,
        "columns": columns,
    }
    acquisition = tracks.attrs.get("acquisition")
    if acquisition is not None:
        from wormtrack.acquire import plot_acquisition
        from wormtrack.outputs import save_figure

        summary["acquisition"] = acquisition.to_dict()
        save_figure(out / "targets.png", plot_acquisition(acquisition, title=args.video.name))
    save_json(out / "tracks.json", summary)
    for note in notes:
        warnings.warn(note, stacklevel=1)
    return 0
