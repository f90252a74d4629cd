"""``wormtrack mcap info`` and ``wormtrack pressures``: look into recordings, plot pressure logs."""

from __future__ import annotations

import json
from pathlib import Path

from wormtrack.cli._common import print_usage
from wormtrack.errors import InputError

__all__ = ["register"]


def register(subparsers) -> None:
    mcap = subparsers.add_parser("mcap", help="inspect MCAP recordings", description="Inspect MCAP recordings (ROS 2 bags, Foxglove).")
    mcap_commands = mcap.add_subparsers(dest="mcap_command", metavar="SUBCOMMAND")
    info = mcap_commands.add_parser(
        "info",
        help="list channels, schemas, message counts and time range",
        description="List the channels, schemas, message counts and time range of an MCAP file or split-bag folder.",
    )
    info.add_argument("file", metavar="FILE", help="MCAP file, or a rosbag2 folder with several .mcap files")
    info.add_argument("--json", action="store_true", help='print {"channels": [...], "start_ns", "end_ns"} as JSON')
    info.add_argument("--scan", action="store_true", help="count every message instead of trusting the file's statistics record")
    info.set_defaults(handler=_info)
    mcap.set_defaults(handler=lambda args: print_usage(mcap))

    pressures = subparsers.add_parser(
        "pressures",
        help="plot actuator pressures from a log (figure 9 style)",
        description="Read actuator pressures from an MCAP log (or CSV) and write DIR/pressures.csv and "
        "DIR/pressures.png: one panel per actuator, reference dashed, measured solid.",
    )
    pressures.add_argument("log", metavar="LOG", help="MCAP file, split-bag folder, or CSV (t_s,front_kpa,central_kpa,back_kpa)")
    pressures.add_argument(
        "--topics",
        metavar="MAP",
        help="actuator topics, e.g. front=/a,central=/b,back=/c (also front_ref=, central_ref=, back_ref=); "
        "default: the /wormtrack/pressure/... topics wormtrack writes",
    )
    pressures.add_argument("--field", metavar="PATH", help="dotted path of the pressure field in each message (default: fluid_pressure, else data)")
    pressures.add_argument("--time-source", choices=("log", "header"), default="log", help="MCAP log time (default) or the header stamp in each message")
    pressures.add_argument("--out", metavar="DIR", required=True, help="output folder")
    pressures.set_defaults(handler=_pressures, output_dir=lambda args: Path(args.out))


def parse_topics(text: str | None) -> dict[str, str] | None:
    """``"front=/a,central=/b"`` -> ``{"front": "/a", "central": "/b"}``."""
    if text is None:
        return None
    mapping: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, topic = item.partition("=")
        if not sep or not name.strip() or not topic.strip():
            raise InputError(f"--topics: {item!r} is not NAME=TOPIC (e.g. front=/valve1/pressure)")
        mapping[name.strip()] = topic.strip()
    if not mapping:
        raise InputError("--topics: empty mapping (e.g. front=/a,central=/b,back=/c)")
    return mapping


def _info(args) -> int:
    from wormtrack.mcap_io import mcap_info

    info = mcap_info(args.file, scan=args.scan)
    print(json.dumps(info.to_dict(), indent=2) if args.json else info.to_table())
    return 0


def _pressures(args) -> int:
    from wormtrack.mcap_io import export_pressures

    written = export_pressures(args.log, args.out, topics=parse_topics(args.topics), field=args.field, time_source=args.time_source)
    print(f"wrote {written['csv']} and {written['png']}")
    return 0
