"""Argument helpers shared by the command modules (no command of its own)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

__all__ = ["finite_number", "positive_int", "print_usage", "add_scale_arguments", "scale_sources"]


def finite_number(flag: str) -> Callable[[str], float]:
    """An argparse ``type`` that accepts finite numbers only, naming ``flag`` in its error.

    ``float`` alone lets ``nan`` and ``inf`` through, which then fail far from the
    command line (or not at all).
    """

    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number, not {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{flag} must be finite, not {text!r}")
        return value

    return convert


def positive_int(flag: str) -> Callable[[str], int]:
    """An argparse ``type`` for counts and strides that must be at least 1, naming ``flag``."""

    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a whole number, not {text!r}") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{flag} must be at least 1, not {value}")
        return value

    return convert


def print_usage(parser: argparse.ArgumentParser) -> int:
    """Handler of a command group called without its subcommand: usage, exit code 2."""
    parser.print_usage()
    return 2


def add_scale_arguments(parser, *, casing: bool = False, camera: bool = True) -> None:
    """The scale and lens flags every command that measures in metres shares (one scale rule decides)."""
    group = parser.add_argument_group("scale (several may be given: one is used by the scale rule, the rest cross-checked)")
    group.add_argument("--px-per-m", type=finite_number("--px-per-m"), metavar="F", help="scale on the surface plane, pixels per metre")
    group.add_argument("--board", metavar="COLSxROWS", help="checkerboard on the surface: inner corners (with --square-mm)")
    group.add_argument("--square-mm", type=finite_number("--square-mm"), metavar="S", help="side of the checkerboard's squares, mm")
    group.add_argument("--marker-mm", type=finite_number("--marker-mm"), metavar="F", help="side of a marker on the surface (see --marker-dict), mm")
    group.add_argument("--marker-dict", metavar="NAME", help="dictionary of the --marker-mm marker (default DICT_4X4_50; e.g. 36h11)")
    group.add_argument("--known", metavar="X1,Y1;X2,Y2;MM", help="two image points a known distance apart on the surface")
    if casing:
        group.add_argument("--casing-length-mm", type=finite_number("--casing-length-mm"), metavar="F",
                           help="length of one casing along the travel axis, mm")
    if camera:
        group.add_argument("--camera", type=Path, metavar="JSON", help="lens model from 'wormtrack calibrate camera': points are undistorted")


def scale_sources(args):
    """The :class:`wormtrack.calibrate.ScaleSources` of the flags of :func:`add_scale_arguments`."""
    from wormtrack.calibrate import ScaleSources

    marker_dict = args.marker_dict
    if marker_dict is not None:
        from wormtrack.errors import InputError
        from wormtrack.fiducials import resolve_dictionary

        if args.marker_mm is None:
            raise InputError("--marker-dict names the dictionary of the --marker-mm marker: give --marker-mm too")
        marker_dict = resolve_dictionary(marker_dict)
    return ScaleSources(px_per_m=args.px_per_m, marker_mm=args.marker_mm, marker_dict=marker_dict, board=args.board,
                        square_mm=args.square_mm, known=args.known, casing_length_mm=getattr(args, "casing_length_mm", None))
