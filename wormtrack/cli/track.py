"""``wormtrack track VIDEO``: follow coloured targets, fiducial tags or seeded objects, write ``tracks.csv`` and ``tracks.json``."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from wormtrack.calibrate import resolve_scale
from wormtrack.cli._common import add_scale_arguments, scale_sources, finite_number
from wormtrack.errors import InputError
from wormtrack.fiducials import TagTrackConfig, parse_tag_spec
from wormtrack.track import TrackConfig, save_tracks, track_targets


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "track",
        help="track coloured targets, fiducial tags or any object seeded by a point in a video (tracks.csv)",
        description=(
            "Find N targets of one colour (or ArUco/AprilTag tags, one target per id; or the objects under "
            "--seed points, by their appearance) in every frame, keep their identities, and write "
            "DIR/tracks.csv (frame,t_s,target,x_px,y_px,x_m,y_m,area_px,ok,score; for tags target is the "
            "tag id), DIR/tracks.json and, for colour targets, DIR/targets.png (the frame they were chosen "
            "in, labelled)."
        ),
    )
    parser.add_argument("video", type=Path, help="video file")
    parser.add_argument(
        "--targets",
        metavar="N|tag:DICT[:IDS]",
        help="number of coloured targets (default 1, or the number of seeds), or fiducial tags: tag:36h11 "
        "(every id seen) or tag:36h11:0,2,3 (those ids); any ArUco/AprilTag dictionary",
    )
    parser.add_argument(
        "--seed",
        dest="seeds",
        metavar="X,Y;X,Y",
        help="follow the object under each point (pixels, OpenCV pixel centres: Tracker's minus 0.5) by its "
        "appearance, whatever its colour",
    )
    parser.add_argument("--seed-frame", type=int, default=0, metavar="N", help="video frame the seeds were taken in (default 0)")
    parser.add_argument(
        "--color",
        metavar="SPEC",
        help="yellow, green, red, blue, auto (learnt from the video), auto:<name>, or H1,S1,V1:H2,S2,V2 "
        "(OpenCV HSV, H 0-179). Default yellow",
    )
    add_scale_arguments(parser)
    parser.add_argument(
        "--pixel-aspect",
        type=finite_number("--pixel-aspect"),
        metavar="F",
        help="pixel width/height (default: the container's sample aspect ratio, else 1)",
    )
    parser.add_argument("--fps", type=finite_number("--fps"), metavar="F", help="true frame rate (slow-motion footage); times become frame/F")
    parser.add_argument("--roi", metavar="X,Y,W,H", help="track only inside this rectangle (pixels)")
    parser.add_argument("--start", dest="start_s", type=finite_number("--start"), metavar="S", help="start time, s")
    parser.add_argument("--end", dest="end_s", type=finite_number("--end"), metavar="S", help="end time, s")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run, output_dir=lambda args: args.out)


def _config(args: argparse.Namespace) -> TrackConfig | TagTrackConfig:
    spec = str(args.targets).strip() if args.targets is not None else None
    if spec is not None and spec.lower().startswith("tag"):
        if args.color is not None:
            raise InputError("--color is for coloured targets, not tags (--targets tag:...)")
        if args.seeds is not None:
            raise InputError("--seed follows the objects under the points, not tags (--targets tag:...)")
        dictionary, ids = parse_tag_spec(spec)
        return TagTrackConfig(dictionary, ids=ids, roi=args.roi, start_s=args.start_s, end_s=args.end_s, fps=args.fps)
    if args.seeds is not None and args.color is not None:
        # A colour given out of habit beside the seeds must not stop the run: the seeded
        # objects are followed by their appearance, and the colour is not used (said).
        warnings.warn("--color is not used with --seed: the seeded objects are followed by their appearance", stacklevel=2)
    try:
        n_targets = int(spec) if spec is not None else None
    except ValueError:
        raise InputError(f"--targets must be a number of targets or tag:DICTIONARY[:IDS], not {spec!r}") from None
    return TrackConfig(
        n_targets=n_targets,
        seeds=args.seeds,
        seed_frame=args.seed_frame,
        color=args.color if args.color is not None else "yellow",
        roi=args.roi,
        start_s=args.start_s,
        end_s=args.end_s,
        fps=args.fps,
    )


def run(args: argparse.Namespace) -> int:
    config = _config(args)
    tags = isinstance(config, TagTrackConfig)
    if args.pixel_aspect is not None and args.pixel_aspect <= 0:
        raise InputError(f"--pixel-aspect must be positive, not {args.pixel_aspect}")
    sources = scale_sources(args)
    marker_dict = sources.marker_dict
    from wormtrack.analyze import load_sidecar
    from wormtrack.calibrate import ScaleSources
    from wormtrack.video import probe_video

    info = probe_video(args.video)
    sidecar = load_sidecar(args.video) or {}
    camera_path = args.camera if args.camera is not None else sidecar.get("camera")
    camera = None
    if camera_path is not None:
        from wormtrack.lens import load_camera

        camera = load_camera(camera_path)
        camera.check_size((info.width, info.height), args.video.name)
    aspect = args.pixel_aspect if args.pixel_aspect is not None else info.sample_aspect
    resolved = resolve_scale(args.video, sources, ScaleSources.from_sidecar(sidecar), pixel_aspect=aspect,
                             camera=camera)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tracks = track_targets(args.video, config, progress=False if args.no_progress else None)
    notes = [str(w.message) for w in caught]

    settings = {
        "targets": config.label if tags else config.n_targets,
        "color": None if tags or config.seeds is not None else (args.color if args.color is not None else "yellow"),
        "seeds": None if tags else config.seeds,
        "seed_frame": args.seed_frame if not tags and config.seeds is not None else None,
        "roi": config.roi,
        "start_s": args.start_s,
        "end_s": args.end_s,
        "fps": args.fps,
        "px_per_m": args.px_per_m,
        "marker_mm": args.marker_mm,
        "marker_dict": marker_dict,
        "board": args.board,
        "square_mm": args.square_mm,
        "known": args.known,
        "camera": str(camera_path) if camera_path is not None else None,
        "pixel_aspect": args.pixel_aspect,
    }
    out = args.out
    summary = save_tracks(out, tracks, video=args.video, scale=resolved, camera=camera, settings=settings, notes=notes)
    per_target = summary["targets"]
    for note in notes:
        warnings.warn(note, stacklevel=1)
    seen = ", ".join(f"{e['target']}: {e['fraction_seen']:.0%}" for e in per_target)
    print(f"{args.video.name}: {len(per_target)} target(s) in {int(tracks.attrs['n_frames'])} frames (seen {seen}); "
          f"wrote {out / 'tracks.csv'} and tracks.json")
    return 0
