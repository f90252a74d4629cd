"""Command-line interface: ``wormtrack <command> ...``.

A thin layer over the library: each module in this package adds its subcommands
to the parser (``register(subparsers)``) and converts arguments into one library
call. Errors the library raises on purpose become one line on stderr and exit
code 2; an interrupted run (SIGINT or SIGTERM) exits 130 or 143. A command whose
parser sets ``output_dir`` (a function of the parsed arguments) has its folder
checked before any work and its files published together when it succeeds
(:func:`wormtrack.outputs.staged_output`), so a failed re-run leaves the previous
outputs whole.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

from wormtrack.errors import WormtrackError

__all__ = ["main", "build_parser", "in_flags"]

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
    "calibrate",
)


def build_parser() -> argparse.ArgumentParser:
    from wormtrack import __version__

    parser = _Parser(
        prog="wormtrack",
        description="Track, analyse, model and fit the earthworm-inspired crawling robot from video.",
    )
    parser.add_argument("--version", action="version", version=f"wormtrack {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"wormtrack.cli.{name}").register(subparsers)
    return parser


class _Parser(argparse.ArgumentParser):
    """Usage errors in two lines (the error and where help is), not the whole usage.

    A command with thirty flags would otherwise print thirty lines of usage above
    the one line that says what was wrong.
    """

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n{self.prog}: see '{self.prog} --help'\n")


# Flags of the running command by the library field they set: a library message names
# ```px_per_m```, the user reads ``--px-per-m``.
_FLAGS: dict[str, str] = {}

_FIELD = re.compile(r"`([A-Za-z_][A-Za-z0-9_]*)`")


def _flags_of(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> dict[str, str]:
    """Map each option's destination to its long flag, for the command being run (and its subcommand)."""
    flags: dict[str, str] = {}
    words = list(sys.argv[1:] if argv is None else argv)
    while parser is not None:
        chosen = None
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = next((action.choices[w] for w in words if w in action.choices), None)
            elif action.option_strings and action.dest not in flags:
                flags[action.dest] = max(action.option_strings, key=len)
        parser = chosen
    return flags


def in_flags(message: str) -> str:
    """``message`` with each field it names in backticks shown as the flag that sets it."""
    return _FIELD.sub(lambda m: _FLAGS.get(m.group(1), m.group(1)), message)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"wormtrack: warning: {in_flags(str(message))}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        with _terminate_as_interrupt():
            return _main(argv)
    except _Terminated:  # from the imports of the command modules to the last output
        print("wormtrack: terminated; outputs of this run were not published", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("wormtrack: interrupted; outputs of this run were not published", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse has printed its own one-line usage error
        return int(exit_.code or 0)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    _FLAGS.clear()
    _FLAGS.update(_flags_of(parser, argv))
    # Warnings are messages to the user here: printed once each as one line, never
    # turned into exceptions by a caller's warning filters.
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        for category in (DeprecationWarning, PendingDeprecationWarning, FutureWarning):
            warnings.simplefilter("ignore", category)  # libraries' notes to developers, not to users
        warnings.showwarning = _show_warning
        try:
            return _run_handler(args)
        except WormtrackError as error:
            message = " ".join(str(error).split())
            print(f"wormtrack: error: {in_flags(message)}", file=sys.stderr)
            return 2
        except BrokenPipeError:
            # The reader of our output went away (``wormtrack ... | head``): not an error of ours.
            _silence_stdout()
            return 141
        except MemoryError:
            print("wormtrack: error: ran out of memory; use a shorter span or fewer steps", file=sys.stderr)
            return 2
        except OSError as error:
            print(f"wormtrack: error: {error.strerror or error}" + (f": {error.filename}" if error.filename else ""), file=sys.stderr)
            return 2
        except Exception as error:  # a bug: one line, the traceback on request
            if os.environ.get("WORMTRACK_DEBUG"):
                raise
            print(f"wormtrack: internal error ({type(error).__name__}: {' '.join(str(error).split())}); "
                  "please report it (WORMTRACK_DEBUG=1 shows the traceback)", file=sys.stderr)
            return 3


def _run_handler(args: argparse.Namespace) -> int:
    output_dir = getattr(args, "output_dir", None)
    folder = output_dir(args) if output_dir is not None else None
    if folder is None:
        return int(args.handler(args) or 0)
    from wormtrack.outputs import staged_output

    with staged_output(folder, exclude=tuple(getattr(args, "output_exclude", ()))):
        status = int(args.handler(args) or 0)
    return status


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so it unwinds like Ctrl-C (temporary files removed)."""


@contextlib.contextmanager
def _terminate_as_interrupt():
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminate(signum, frame):
        raise _Terminated()

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
