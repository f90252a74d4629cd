"""Hand marks from Tracker (Open Source Physics): the reference the seeded tracker
(:mod:`wormtrack.follow`) is measured against on real clips, and their own scatter.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd

from wormtrack.errors import InputError
from wormtrack.schema import require_columns

__all__ = ["read_tracker_marks", "estimate_mark_noise"]


def read_tracker_marks(path: str | os.PathLike, *, x_column: str = "x_px", y_column: str = "y_px") -> pd.DataFrame:
    """Hand marks exported from Tracker (Open Source Physics), in OpenCV pixel coordinates.

    Tracker draws an image from its top-left corner, so a pixel's centre is at
    ``i + 0.5`` there and at ``i`` in OpenCV and numpy: half a pixel is subtracted.

    Parameters
    ----------
    path : str or PathLike
        CSV with columns ``track, video_frame`` and the two position columns.
    x_column, y_column : str
        Columns holding Tracker's image positions in the video's pixels (a clip whose
        marks were made on a resized copy must be rescaled into such a column first).

    Returns
    -------
    DataFrame
        ``track, frame, x_px, y_px``.

    Raises
    ------
    InputError
        The file is missing or lacks the columns.
    """
    try:
        marks = pd.read_csv(path)
    except (OSError, pd.errors.ParserError) as error:
        raise InputError(f"cannot read hand marks {path}: {error}") from None
    require_columns(marks, ("track", "video_frame", x_column, y_column), context=f"hand marks {path}")
    return pd.DataFrame(
        {
            "track": marks["track"].astype(str),
            "frame": marks["video_frame"].astype("int64"),
            "x_px": marks[x_column].astype(float) - 0.5,
            "y_px": marks[y_column].astype(float) - 0.5,
        }
    )


def estimate_mark_noise(marks: pd.DataFrame) -> float:
    """Scatter (pixels, 2-D RMS) of hand marks on an object in smooth motion.

    Each coordinate is fitted with a quadratic in the frame number (constant
    acceleration: a rolling ball slows down, a cart speeds up); the residuals' RMS,
    corrected for the three fitted parameters, is the marks' noise along that axis.
    What the motion has beyond constant acceleration counts as noise too, so this is
    an upper bound for jerky motion.

    Parameters
    ----------
    marks : DataFrame
        ``frame, x_px, y_px`` of one object (e.g. one track of
        :func:`read_tracker_marks`).

    Returns
    -------
    float
        ``sqrt(sigma_x² + sigma_y²)``.

    Raises
    ------
    InputError
        Fewer than five marks.
    """
    if len(marks) < 5:
        raise InputError(f"need at least 5 marks to estimate their noise, got {len(marks)}")
    frames = marks["frame"].to_numpy(float)
    variance = 0.0
    for column in ("x_px", "y_px"):
        values = marks[column].to_numpy(float)
        residual = values - np.polyval(np.polyfit(frames, values, 2), frames)
        variance += float(residual @ residual) / (len(values) - 3)
    return math.sqrt(variance)
