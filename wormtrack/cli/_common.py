"""Argument helpers shared by the command modules (no command of its own)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["finite_number", "positive_int", "print_usage"]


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
