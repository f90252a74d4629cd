"""Exceptions raised by wormtrack.

Each subclasses a built-in as well, so ``except ValueError`` or ``except OSError``
in a caller's code keeps working. The CLI turns any :class:`WormtrackError` into a
single line on stderr and exit code 2.

Messages name settings by their field names in backticks (```px_per_m```), the way
a library caller sets them; the CLI shows the flag that sets the field instead
(``--px-per-m``).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["WormtrackError", "InputError", "VideoError", "OutputError", "TruncatedVideoWarning", "check_all",
           "describe_error"]


class WormtrackError(Exception):
    """Base class of every error wormtrack raises on purpose."""


class InputError(WormtrackError, ValueError):
    """An argument, file or setting that cannot be used as given."""


class VideoError(WormtrackError, OSError):
    """A video that cannot be opened or decoded."""


class OutputError(WormtrackError, OSError):
    """An output folder or file that cannot be written (a file in the way, no permission, disk full)."""


class TruncatedVideoWarning(UserWarning):
    """A video that broke off before its end: the results cover the frames read.

    Code that must know whether a run is complete catches this class (``warnings``'
    ``record=True``) rather than matching the message.
    """


def check_all(problems: Iterable[str | None], *, context: str = "") -> None:
    """Raise one :class:`InputError` listing every problem that is not ``None``.

    Validation code collects all its complaints first, so that a user fixes a bad
    configuration in one go rather than one error at a time.

    Parameters
    ----------
    problems : iterable of str or None
        One entry per check: the complaint, or ``None`` when the check passed.
    context : str, optional
        What was checked, put before the complaints (``"TrackConfig"``).
    """
    found = [p for p in problems if p]
    if found:
        prefix = f"{context}: " if context else ""
        raise InputError(prefix + "; ".join(found))


def describe_error(error: BaseException) -> str:
    """``error`` in one line: its message, after its type unless wormtrack raised it on purpose.

    Batch runs record a failure as this line rather than a traceback.

    Parameters
    ----------
    error : BaseException
        The exception caught.
    """
    text = " ".join(str(error).split())
    if isinstance(error, WormtrackError):
        return text or type(error).__name__
    return f"{type(error).__name__}: {text}" if text else type(error).__name__
