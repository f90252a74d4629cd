"""Exceptions raised by wormtrack.

Each subclasses a built-in as well, so ``except ValueError`` or ``except OSError``
in a caller's code keeps working. The CLI turns any :class:`WormtrackError` into a
single line on stderr and exit code 2.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["WormtrackError", "InputError", "VideoError", "OutputError", "check_all"]


class WormtrackError(Exception):
    """Base class of every error wormtrack raises on purpose."""


class InputError(WormtrackError, ValueError):
    """An argument, file or setting that cannot be used as given."""


class VideoError(WormtrackError, OSError):
    """A video that cannot be opened or decoded."""


class OutputError(WormtrackError, OSError):
    """An output folder or file that cannot be written (a file in the way, no permission, disk full)."""


def check_all(problems: Iterable[str | None], *, context: str = "") -> None:
    """Raise one :class:`InputError` listing every problem that is not ``None``.

    Validation code collects all its complaints first, so that a user fixes a bad
    configuration in one go rather than one error at a time.
    """
    found = [p for p in problems if p]
    if found:
        prefix = f"{context}: " if context else ""
        raise InputError(prefix + "; ".join(found))
