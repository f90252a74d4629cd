"""Progress of a fit: one line per stage as it ends, for a terminal.

:func:`~wormtrack.fit.fit_model` takes ``progress=True`` (these lines on stderr), a
callable ``progress(stage, elapsed_s, n_simulations)`` of its own, or ``False`` (the
default: nothing). ``wormtrack fit`` turns it on when stderr is a terminal and
``--quiet`` is not given.
"""

from __future__ import annotations

import sys
from typing import Callable, TextIO

from wormtrack.errors import InputError

__all__ = ["STAGE_LABELS", "Progress", "stage_printer", "resolve_progress"]

Progress = Callable[[str, float, int], None]
"""``progress(stage, elapsed_s, n_simulations)``, called as each stage of the fit ends."""

STAGE_LABELS = {
    "setup": "set up (rests, segments, time offset)",
    "global": "global search",
    "local": "local search (CMA-ES)",
    "joint": "joint polish (parameters and rests)",
    "path": "walk along mu_s_low",
    "guard": "second-optimum guard",
    "polish": "rests held at the joint fit",
    "scans": "profile scans",
    "surface": "intervals (response surface)",
}
"""What each stage name of :attr:`FitResult.interval_parts` ``["stages"]`` stands for."""


def stage_printer(stream: TextIO | None = None) -> Progress:
    """A :data:`Progress` that prints ``fit: <stage> done at <s> s (<n> segment simulations)``.

    Parameters
    ----------
    stream : text file, optional
        Where to print; default ``sys.stderr`` as it is when each line is printed.
    """
    def show(stage: str, elapsed_s: float, n_simulations: int) -> None:
        print(f"fit: {STAGE_LABELS.get(stage, stage)} done at {elapsed_s:.1f} s ({n_simulations:,} segment simulations)",
              file=stream or sys.stderr, flush=True)
    return show


def resolve_progress(progress: bool | Progress | None) -> Progress | None:
    """The callable ``fit_model``'s ``progress`` argument stands for (None: report nothing).

    Parameters
    ----------
    progress : bool, callable or None
        ``True``: :func:`stage_printer` on stderr; ``False`` or ``None``: nothing; a callable: itself.
    """
    if progress is None or progress is False:
        return None
    if progress is True:
        return stage_printer()
    if callable(progress):
        return progress
    raise InputError(f"fit_model: `progress` must be True, False or a callable progress(stage, elapsed_s, "
                     f"n_simulations), got {progress!r}")
