"""Decoded frames: their pixels, kept in 4:2:0 planes where only windows are looked at, and turned upright.

:class:`LazyImage` is what the trackers decode into (:func:`wormtrack.video.iter_frames`
with ``lazy=True``): a frame that converts to BGR only the windows asked for.
Phones store portrait video landscape with a display matrix (:func:`display_matrix`);
:func:`upright` turns (and mirrors) a stored image by it, for both decoders.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

__all__ = ["Frame", "LazyImage", "display_matrix", "rotation_of", "upright"]


class Frame(NamedTuple):
    """One decoded frame.

    Attributes
    ----------
    index : int
        Its index in the file, from 0 (decoding order).
    t_s : float
        Its time, seconds.
    image : ndarray or LazyImage
        ``(height, width, 3)`` BGR ``uint8`` pixels (a :class:`LazyImage` with ``lazy=True``).
    """

    index: int
    t_s: float
    image: np.ndarray


class LazyImage:
    """A decoded frame that converts to BGR only where it is looked at.

    Converting a whole frame to BGR costs 20-60 % of decoding it; a tracker that works
    in small windows around its targets needs only those windows. A 4:2:0 frame
    (``yuv420p``, limited range: nearly every camera and phone video) is kept in its
    planes and each window is converted on request (OpenCV's BT.601 conversion, within
    3 grey levels of FFmpeg's); any other frame is held as a BGR array.

    ``np.asarray(image)`` gives the whole BGR frame.

    Parameters
    ----------
    frame : av.VideoFrame, optional
        A decoded ``yuv420p`` frame (see :meth:`accepts`), kept in its planes.
    bgr : ndarray, optional
        A BGR frame, held as it is (instead of ``frame``).
    orientation : (a, b, c, d), optional
        The display matrix ``frame``'s planes are turned by (None: upright).
    """

    __slots__ = ("_frame", "_planes", "_bgr", "shape")

    def __init__(self, frame=None, *, bgr: np.ndarray | None = None, orientation: tuple[int, int, int, int] | None = None):
        self._frame = frame
        self._bgr = bgr
        self._planes = None
        if bgr is not None:
            self.shape = bgr.shape
        else:
            planes = frame.planes
            views = []
            for k, plane in enumerate(planes[:3]):
                width = frame.width if k == 0 else frame.width // 2
                view = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)[:, :width]
                # A turned frame turns its planes (half the bytes of a BGR frame, and no
                # conversion): chroma's 2x2 blocks stay blocks since the sizes are even.
                views.append(upright(view, orientation) if orientation is not None else view)
            self._planes = views
            self.shape = (*views[0].shape, 3)

    @staticmethod
    def accepts(frame) -> bool:
        """Whether ``frame`` (a PyAV VideoFrame) can stay planar."""
        return (
            frame.format.name == "yuv420p"
            and frame.width % 2 == 0
            and frame.height % 2 == 0
            and int(getattr(frame, "color_range", 0) or 0) != 2  # full ("JPEG") range: let FFmpeg convert
        )

    def bgr(self, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """BGR pixels of the whole frame or of ``roi = (x, y, w, h)`` (a new array).

        With planes, the window is widened to even coordinates internally (chroma
        comes in 2x2 blocks) and cropped back, so the result has exactly ``roi``'s size.
        """
        if self._planes is None:
            if roi is None:
                return self._bgr
            x, y, w, h = roi
            return self._bgr[y : y + h, x : x + w]
        height, width = self.shape[:2]
        x, y, w, h = roi if roi is not None else (0, 0, width, height)
        x0, y0 = x & ~1, y & ~1
        x1, y1 = min(width, (x + w + 1) & ~1), min(height, (y + h + 1) & ~1)
        if x1 <= x0 or y1 <= y0:
            return np.zeros((max(0, h), max(0, w), 3), np.uint8)
        ww, hh = x1 - x0, y1 - y0
        Y, U, V = self._planes
        buf = np.empty((hh * 3 // 2, ww), np.uint8)
        buf[:hh] = Y[y0:y1, x0:x1]
        flat = buf.reshape(-1)
        q = (hh // 2) * (ww // 2)
        start = hh * ww
        flat[start : start + q] = U[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2].reshape(-1)
        flat[start + q : start + 2 * q] = V[y0 // 2 : y1 // 2, x0 // 2 : x1 // 2].reshape(-1)
        out = cv2.cvtColor(buf, cv2.COLOR_YUV2BGR_I420)
        return out[y - y0 : y - y0 + h, x - x0 : x - x0 + w]

    def __array__(self, dtype=None, copy=None):
        image = self.bgr()
        return image if dtype is None else image.astype(dtype)


def display_matrix(frame) -> tuple[int, int, int, int] | None:
    """The display matrix of a decoded PyAV frame as ``(a, b, c, d)`` in {-1, 0, 1}; None for upright.

    Parameters
    ----------
    frame : av.VideoFrame
        A decoded frame; the matrix is in its side data.
    """
    from av.sidedata.sidedata import Type

    try:
        data = frame.side_data.get(Type.DISPLAYMATRIX)
    except (AttributeError, KeyError, ValueError):
        return None
    if data is None:
        return None
    m = np.frombuffer(bytes(data), np.int32)[:5].astype(float) / 65536.0
    a, b, c, d = (int(round(v)) for v in (m[0], m[1], m[3], m[4]))
    if (a, b, c, d) == (1, 0, 0, 1):
        return None
    if sorted(map(abs, (a, b, c, d))) != [0, 0, 1, 1] or (a == 0) != (d == 0):
        return None  # not a multiple of 90 degrees: left as stored (no camera writes one)
    return (a, b, c, d)


def rotation_of(orientation: tuple[int, int, int, int] | None) -> tuple[int, bool]:
    """Counter-clockwise rotation (degrees) and mirroring that ``orientation`` applies.

    Parameters
    ----------
    orientation : (a, b, c, d) or None
        A display matrix (:func:`display_matrix`); None for upright.
    """
    if orientation is None:
        return 0, False
    a, b, c, d = orientation
    mirrored = a * d - b * c < 0
    # Undo the mirror (a flip of x), then read the rotation of the image's x axis.
    if mirrored:
        a, b = -a, -b
    return int(round(math.degrees(math.atan2(-b, a)))) % 360, mirrored


def upright(image: np.ndarray, orientation: tuple[int, int, int, int] | None) -> np.ndarray:
    """The stored image turned as its display matrix says (upright pixel (x', y') = M (x, y)).

    Parameters
    ----------
    image : ndarray
        ``(height, width, ...)`` pixels as stored.
    orientation : (a, b, c, d) or None
        The display matrix (:func:`display_matrix`); None returns ``image`` itself.
    """
    if orientation is None:
        return image
    a, b, c, d = orientation
    if a != 0:  # x' = a x, y' = d y
        out = image[:: d, :: a]
    else:  # x' = c y, y' = b x: rows of the result run along the stored x
        out = image.swapaxes(0, 1)[:: b, :: c]
    return np.ascontiguousarray(out)
