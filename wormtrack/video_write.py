"""Encode frames into a video file: H.264 through PyAV's libx264, the same bytes for the same frames.

OpenCV's wheel writes only MPEG-4 part 2; PyAV's includes libx264. Files are written
atomically (a temporary file, then a rename), so a run cut short leaves no half file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path

import numpy as np

from wormtrack.errors import InputError, check_all

__all__ = ["write_video"]


# x264 settings that make the same frames give the same stream on every run. Measured here
# (PyAV 18, x264 core 165): with its lookahead (rc-lookahead, mbtree, adaptive B-frames,
# scenecut) and its threads, x264 gave a slightly different stream on each run when frames
# arrive at the pace of a renderer or a decoder, even with threads=1; without them the
# same frames give the same file.
_X264_DETERMINISTIC = "threads=1:sync-lookahead=0:rc-lookahead=0:b-adapt=0:scenecut=0:mbtree=0"


def write_video(
    path: str | os.PathLike,
    frames: Iterable[np.ndarray],
    fps: float,
    *,
    codec: str = "libx264",
    crf: int | None = 18,
    pix_fmt: str = "yuv420p",
    options: dict[str, str] | None = None,
    faststart: bool = True,
    deterministic: bool = True,
) -> Path:
    """Encode BGR frames into a video file, atomically.

    Parameters
    ----------
    path : str or PathLike
        Output file; the container follows its suffix (``.mp4``, ``.mkv``, ...).
    frames : iterable of ndarray
        ``(height, width, 3)`` BGR ``uint8`` arrays, all the same size (even sizes for
        ``yuv420p``).
    fps : float
        Frame rate stored in the container; frame ``i`` is stamped ``i / fps``.
    codec, crf, pix_fmt, options
        Encoder settings (PyAV's wheel includes libx264; OpenCV's writes only MPEG-4
        part 2), e.g. ``options={"preset": "veryfast"}``. Options given here win over
        the deterministic ones below (an ``x264-params`` string is appended to them).
    faststart : bool
        MP4/MOV: put the index at the front, so that a copy cut short still opens
        (and plays while downloading).
    deterministic : bool
        The same frames give the same bytes on every run: one encoder thread and, for
        libx264, no lookahead (``rc-lookahead=0``, ``mbtree=0``, ``b-adapt=0``,
        ``scenecut=0``), and the conversion to ``pix_fmt`` done here with the planes'
        row padding zeroed (it is uninitialised memory, and x264's output depends on
        it). ``False``: x264's own threads and lookahead: 1.6-3.4x faster and 2-3x smaller
        at the same ``crf`` on the real clips here, but not reproducible.

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import numpy as np
    >>> frames = [np.full((48, 64, 3), 10 * i, np.uint8) for i in range(5)]
    >>> write_video("ramp.mp4", frames, fps=30)  # doctest: +SKIP
    PosixPath('ramp.mp4')
    """
    from wormtrack.outputs import atomic_write

    check_all([None if math.isfinite(fps) and fps > 0 else f"fps must be positive, not {fps}"], context="write_video")

    opts: dict[str, str] = {}
    if crf is not None and codec in ("libx264", "libx265"):
        opts["crf"] = str(crf)
    if deterministic:
        opts["threads"] = "1"
        if codec == "libx264":
            opts["x264-params"] = _X264_DETERMINISTIC
    for key, value in (options or {}).items():
        opts[key] = f"{opts[key]}:{value}" if key == "x264-params" and key in opts else value

    def write(tmp: Path) -> None:
        import av

        rate = Fraction(fps).limit_denominator(100_000)
        fmt = _format_for(Path(path))
        container_options = {"movflags": "faststart"} if faststart and fmt in ("mp4", "mov") else {}
        container = av.open(str(tmp), "w", format=fmt, options=container_options)
        try:
            stream = None
            for i, image in enumerate(frames):
                image = np.ascontiguousarray(image)
                if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                    raise InputError(f"write_video needs (h, w, 3) uint8 BGR frames, got {image.shape} {image.dtype}")
                if stream is None:
                    height, width = image.shape[:2]
                    if pix_fmt == "yuv420p" and (width % 2 or height % 2):
                        raise InputError(f"yuv420p video needs even frame sizes, got {width}x{height}")
                    stream = container.add_stream(codec, rate=rate, options=opts)
                    stream.width, stream.height, stream.pix_fmt = width, height, pix_fmt
                    stream.codec_context.time_base = 1 / rate
                elif image.shape[:2] != (stream.height, stream.width):
                    raise InputError(f"frame size changed from {stream.width}x{stream.height} to {image.shape[1]}x{image.shape[0]}")
                frame = av.VideoFrame.from_ndarray(image, format="bgr24")
                if deterministic:
                    frame = _zero_row_padding(frame.reformat(format=pix_fmt))
                frame.pts = i
                frame.time_base = 1 / rate
                container.mux(stream.encode(frame))
            if stream is None:
                raise InputError("write_video got no frames")
            container.mux(stream.encode(None))
        finally:
            container.close()

    return atomic_write(path, write)


def _zero_row_padding(frame):
    """Zero the bytes past each row's pixels in every plane of a PyAV frame (in place)."""
    components = frame.format.components
    for k, plane in enumerate(frame.planes):
        # Bytes a pixel takes in this plane: one per 8-bit component, two for deeper ones.
        pixel_bytes = sum(1 if c.bits <= 8 else 2 for c in components if c.plane == k)
        rows = np.frombuffer(plane, dtype=np.uint8).reshape(-1, plane.line_size)
        rows[:, plane.width * pixel_bytes:] = 0
    return frame


def _format_for(path: Path) -> str | None:
    return {".mp4": "mp4", ".m4v": "mp4", ".mov": "mov", ".mkv": "matroska", ".avi": "avi"}.get(path.suffix.lower())
