"""Command-line interface: ``wormtrack <command> ...``.

A thin layer over the library: each module in this package adds its subcommands
to the parser (``register(subparsers)``) and converts arguments into one library
call. Errors the library raises on purpose become one line on stderr and exit
code 2; an interrupted run exits 130.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence

from wormtrack.errors import WormtrackError

__all__ = ["main", "build_parser"]

# One module per stage of the pipeline, in the order ``--help`` lists them.
COMMAND_MODULES = (
    "simulate",
    "synth",
    "mcap",
    "track",
    "analyze",
    "report",
    "fit",
    "incline",
)


def build_parser() -> argparse.ArgumentParser:
    from wormtrack import __version__

    parser = argparse.ArgumentParser(
        prog="wormtrack",
        description="Track, analyse, model and fit the earthworm-inspired crawling robot from video.",
    )
    parser.add_argument("--version", action="version", version=f"wormtrack {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"wormtrack.cli.{name}").register(subparsers)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"wormtrack: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse has printed its own one-line usage error
        return int(exit_.code or 0)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    # Warnings are messages to the user here: printed once each as one line, never
    # turned into exceptions by a caller's warning filters.
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        for category in (DeprecationWarning, PendingDeprecationWarning, FutureWarning):
            warnings.simplefilter("ignore", category)  # libraries' notes to developers, not to users
        warnings.showwarning = _show_warning
        try:
            return int(args.handler(args) or 0)
        except WormtrackError as error:
            message = " ".join(str(error).split())
            print(f"wormtrack: error: {message}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("wormtrack: interrupted", file=sys.stderr)
            return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
