"""Open videos, read their metadata and iterate over their frames.

Decoding is the speed limit of every tracker on this kind of machine, so frames are
decoded in a background thread that overlaps the caller's work. Two decoders:

``"opencv"`` (the default for :func:`iter_frames`)
    ``cv2.VideoCapture``: one call per frame that decodes *and* converts to BGR with
    the GIL released, so the decoding thread hardly ever waits for the caller's thread.
    Times come from ``CAP_PROP_POS_MSEC``, which is the frame's presentation timestamp
    (checked against PyAV on every real clip in ``shared/realdata`` and on a
    variable-frame-rate clip: same frames, same times to 1e-6 s).
``"pyav"``
    PyAV (FFmpeg). Faster alone (≈ 1.1-1.3x ``read()`` on 720p H.264 here) but each
    frame takes several Python-level calls (packet, frame, conversion) that need the
    GIL: behind a busy tracking thread it fell to ≈ 0.85x ``read()`` while OpenCV in
    the same thread kept ≈ 0.95x (measured with ``benchmarks/bench_track.py``).
    Reports a damaged stream with FFmpeg's own error.

``lazy=True`` (what the tracker uses, with PyAV): frames stay in their 4:2:0 planes
and :class:`LazyImage` converts to BGR only the windows asked for. The whole-frame
BGR conversion is 20-60 % of ``read()``'s cost; skipping it lets a tracker that works
in windows run *faster* than a bare ``read()`` loop (``benchmarks/bench_track.py``).

Metadata (:func:`probe_video`: frame count, rate, timestamps, sample aspect ratio) and
writing (:func:`write_video`, H.264 through PyAV's libx264, the same bytes for the same
frames by default; OpenCV's wheel writes only MPEG-4 part 2) always use PyAV. A stream
that ends before the container's frame count is reported with a warning by either
decoder.

Frames are BGR ``uint8`` arrays (OpenCV's order), image x to the right, y down.
"""

from __future__ import annotations

import itertools
import math
import os
import queue
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Literal, NamedTuple

import cv2
import numpy as np

from wormtrack.errors import InputError, VideoError, check_all

__all__ = ["VideoInfo", "Frame", "LazyImage", "probe_video", "iter_frames", "write_video", "read_frame", "read_frames"]

Backend = Literal["pyav", "opencv"]

# Container formats that hold still images rather than video.
_IMAGE_FORMATS = ("image2", "png_pipe", "jpeg_pipe", "bmp_pipe", "tiff_pipe", "webp_pipe", "gif")


@dataclass(frozen=True)
class VideoInfo:
    """What a video file holds.

    Attributes
    ----------
    path : Path
    fps : float
        Nominal frame rate stored in the container (frames per second of video time).
    width, height : int
        Frame size in pixels.
    n_frames : int
        Number of frames (from the container; estimated from the duration when the
        container does not store it).
    duration_s : float
        ``n_frames / fps`` when the container gives no better figure.
    codec : str
        FFmpeg codec name, e.g. ``"h264"``.
    has_timestamps : bool
        Whether frames carry presentation timestamps (then :func:`iter_frames` uses them,
        which handles variable frame rates).
    sample_aspect : float
        Width of one pixel divided by its height as the container states it (1.0 when it
        says nothing). A video can still have non-square pixels the container does not
        declare: pass ``pixel_aspect`` to the calibration then.
    """

    path: Path
    fps: float
    width: int
    height: int
    n_frames: int
    duration_s: float
    codec: str
    has_timestamps: bool
    sample_aspect: float = 1.0

    def to_dict(self) -> dict:
        """The metadata outputs record: path, fps, size, frame count, duration, codec, pixel aspect."""
        return {
            "path": str(self.path),
            "fps": self.fps,
            "width": self.width,
            "height": self.height,
            "n_frames": self.n_frames,
            "duration_s": self.duration_s,
            "codec": self.codec,
            "sample_aspect": self.sample_aspect,
        }


class Frame(NamedTuple):
    """One decoded frame: its index in the file (0-based), time in seconds, BGR image."""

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
    """

    __slots__ = ("_frame", "_planes", "_bgr", "shape")

    def __init__(self, frame=None, *, bgr: np.ndarray | None = None):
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
                views.append(np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)[:, :width])
            self._planes = views
            self.shape = (frame.height, frame.width, 3)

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


@dataclass(frozen=True)
class _Probe:
    info: VideoInfo
    n_frames_exact: bool
    time_base: Fraction | None
    start_pts: int | None


def _open_container(path: Path):
    import av

    if not path.exists():
        raise VideoError(f"video not found: {path}")
    if path.is_dir():
        raise VideoError(f"not a video file (a directory): {path}")
    if path.stat().st_size == 0:
        raise VideoError(f"empty file, not a video: {path}")
    try:
        container = av.open(str(path))
    except av.error.FFmpegError as error:
        raise VideoError(f"not a video file, or truncated (FFmpeg: {error.strerror}): {path}") from None
    if container.format.name in _IMAGE_FORMATS or container.format.name.endswith("_pipe"):
        container.close()
        raise VideoError(f"not a video file (a still image): {path}")
    if not container.streams.video:
        container.close()
        raise VideoError(f"no video stream (zero frames) in {path}")
    return container


def _probe(path: str | os.PathLike) -> _Probe:
    path = Path(path)
    container = _open_container(path)
    try:
        stream = container.streams.video[0]
        ctx = stream.codec_context
        rate = stream.average_rate or stream.guessed_rate or stream.base_rate
        fps = float(rate) if rate else float("nan")
        time_base = stream.time_base
        start_pts = stream.start_time
        duration_s = float("nan")
        if stream.duration is not None and time_base is not None:
            duration_s = float(stream.duration * time_base)
        elif container.duration is not None:
            duration_s = container.duration / 1_000_000
        n_frames = int(stream.frames or 0)
        exact = n_frames > 0
        if not exact:
            # Containers such as MKV or raw streams do not store a frame count; counting
            # packets is cheap (no decoding) and exact for video streams.
            n_frames = 0
            has_pts = False
            try:
                for packet in container.demux(stream):
                    if packet.size:
                        n_frames += 1
                        has_pts = has_pts or packet.pts is not None
            except Exception:  # noqa: BLE001 - a broken tail: keep the count so far
                pass
            exact = n_frames > 0
            if start_pts is None or not has_pts:
                start_pts = None
        if n_frames == 0:
            raise VideoError(f"no video frames in {path}")
        if not math.isfinite(fps) or fps <= 0:
            fps = n_frames / duration_s if duration_s > 0 else float("nan")
        if not math.isfinite(duration_s) or duration_s <= 0:
            duration_s = n_frames / fps if fps > 0 else float("nan")
        sar = stream.sample_aspect_ratio or ctx.sample_aspect_ratio
        sample_aspect = float(sar) if sar and float(sar) > 0 else 1.0
        info = VideoInfo(
            path=path,
            fps=fps,
            width=int(ctx.width),
            height=int(ctx.height),
            n_frames=n_frames,
            duration_s=duration_s,
            codec=str(ctx.name),
            has_timestamps=start_pts is not None and time_base is not None,
            sample_aspect=sample_aspect,
        )
        return _Probe(info, exact, time_base, start_pts)
    finally:
        container.close()


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Read a video's metadata without decoding it.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    VideoInfo

    Raises
    ------
    VideoError
        The file is missing, is not a video (or its index is truncated away), or holds
        no frames. The message is one line naming the file.

    Examples
    --------
    >>> info = probe_video("two-carts.mp4")  # doctest: +SKIP
    >>> info.fps, info.n_frames
    (5.0, 15)
    """
    return _probe(path).info


# ---------------------------------------------------------------------------------
# Decoding


class _End(NamedTuple):
    """Sent by the decoding thread when it stops; ``error`` set if the stream broke."""

    error: str | None
    n_decoded: int


def _decode_pyav(probe: _Probe, stop: threading.Event, lazy: bool = False) -> Iterator[tuple[int, float | None, Callable[[], np.ndarray]]]:
    """Yield (index, container time in s or None, to_image) for every frame of the file."""
    import av

    container = _open_container(probe.info.path)
    try:
        stream = container.streams.video[0]
        # Frame threading: FFmpeg's own decoder threads (≈40 % faster on 1080p H.264).
        stream.thread_type = "AUTO"
        tb = probe.time_base
        start = probe.start_pts or 0
        index = 0
        broke: str | None = None

        def decoded():
            nonlocal broke
            try:
                for packet in container.demux(stream):
                    yield from stream.decode(packet)
            except av.error.FFmpegError as error:
                broke = f"FFmpeg: {error.strerror or error}"
            # Frame threading holds a few frames back: drain them, even after an error,
            # so that a damaged tail loses only the frames that are really damaged.
            try:
                yield from stream.decode(None)
            except av.error.FFmpegError:
                pass

        for frame in decoded():
            if stop.is_set():
                return
            t = None
            pts = frame.pts if frame.pts is not None else frame.dts
            if probe.info.has_timestamps and pts is not None and tb is not None:
                t = float((pts - start) * tb)
            # One swscale thread: the decoding thread already runs beside the caller's,
            # and FFmpeg's own pool only adds hand-offs on a busy 2-core machine.
            if lazy:
                yield index, t, (lambda f=frame: LazyImage(f) if LazyImage.accepts(f) else LazyImage(bgr=f.to_ndarray(format="bgr24", threads=1)))
            else:
                yield index, t, (lambda f=frame: f.to_ndarray(format="bgr24", threads=1))
            index += 1
        if broke is not None:
            raise _StreamBroke(broke)
    finally:
        container.close()


def _decode_opencv(probe: _Probe, stop: threading.Event, lazy: bool = False) -> Iterator[tuple[int, float | None, Callable[[], np.ndarray]]]:

    capture = cv2.VideoCapture(str(probe.info.path))
    if not capture.isOpened():
        raise VideoError(f"OpenCV cannot open the video: {probe.info.path}")
    try:
        index = 0
        while not stop.is_set():
            if not capture.grab():
                return
            t = capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0 if probe.info.has_timestamps else None
            if lazy:
                yield index, t, (lambda: LazyImage(bgr=capture.retrieve()[1]))
            else:
                yield index, t, (lambda: capture.retrieve()[1])
            index += 1
    finally:
        capture.release()


class _StreamBroke(Exception):
    pass


def iter_frames(
    path: str | os.PathLike,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    fps: float | None = None,
    backend: Backend = "opencv",
    threaded: bool = True,
    queue_size: int = 8,
    lazy: bool = False,
) -> Iterator[Frame]:
    """Iterate over a video's frames, decoded in a background thread.

    Parameters
    ----------
    path : str or PathLike
    start_s, end_s : float, optional
        Keep frames with ``start_s <= t_s <= end_s`` (seconds, on the same time scale as
        the returned ``t_s``, i.e. after any ``fps`` override).
    fps : float, optional
        Override the frame rate: ``t_s = index / fps``. Slow-motion cameras record at,
        say, 240 frames/s and store 30 frames/s; give 240 to get real time. Without it,
        each frame's timestamp is used when the container has them (variable frame
        rates), else ``index / VideoInfo.fps``.
    backend : {"opencv", "pyav"}
        Decoder (see the module docstring for why OpenCV is the default).
    threaded : bool
        Decode in a background thread (default) so that decoding overlaps the caller's
        work.
    queue_size : int
        Frames decoded ahead at most.
    lazy : bool
        Yield :class:`LazyImage` images that convert to BGR only the windows asked
        for (``image.bgr(roi)``). Meant for trackers; use with ``backend="pyav"``
        (OpenCV always converts whole frames).

    Yields
    ------
    Frame
        ``(index, t_s, image)``; ``image`` is an ``(height, width, 3)`` BGR ``uint8``
        array the caller may keep.

    Warns
    -----
    UserWarning
        The video broke off before its end (a truncated or damaged file): iteration
        stops after the frames read so far, so that callers can save partial results.

    Raises
    ------
    VideoError
        Missing file, not a video, zero frames (raised by this call, before iterating).
    InputError
        Bad ``start_s``/``end_s``/``fps``/``backend``.

    Examples
    --------
    >>> for frame in iter_frames("R1.mp4", fps=240, start_s=0.5, end_s=1.0):  # doctest: +SKIP
    ...     print(frame.index, frame.t_s, frame.image.shape)
    """
    check_all(
        [
            None if backend in ("pyav", "opencv") else f"backend must be 'pyav' or 'opencv', not {backend!r}",
            None if fps is None or (math.isfinite(fps) and fps > 0) else f"fps must be a positive number, not {fps}",
            None if start_s is None or (math.isfinite(start_s) and start_s >= 0) else f"start_s must be >= 0, not {start_s}",
            None if end_s is None or math.isfinite(end_s) else f"end_s must be a finite number, not {end_s}",
            None
            if start_s is None or end_s is None or end_s > start_s
            else f"end_s ({end_s}) must be greater than start_s ({start_s})",
            None if queue_size >= 1 else f"queue_size must be >= 1, not {queue_size}",
        ],
        context="iter_frames",
    )
    probe = _probe(path)
    return _iterate(probe, start_s, end_s, fps, backend, threaded, queue_size, lazy)


def _frame_time(index: int, t_container: float | None, info: VideoInfo, fps: float | None) -> float:
    if fps is not None:
        return index / fps
    if t_container is not None:
        return t_container
    return index / info.fps


def _produce(probe, start_s, end_s, fps, backend, stop, lazy=False) -> Iterator[Frame | _End]:
    """Decode and select frames; ends with an :class:`_End` record."""
    decode = _decode_pyav if backend == "pyav" else _decode_opencv
    info = probe.info
    read = 0
    try:
        for index, t_container, to_bgr in decode(probe, stop, lazy):
            read += 1
            t_s = _frame_time(index, t_container, info, fps)
            # Skipped frames are decoded but never converted to BGR (the costly part).
            if start_s is not None and t_s < start_s - 1e-9:
                continue
            if end_s is not None and t_s > end_s + 1e-9:
                yield _End(None, read)
                return
            yield Frame(index, t_s, to_bgr())
    except _StreamBroke as broke:
        yield _End(f"{broke}", read)
        return
    if probe.n_frames_exact and read < info.n_frames and not stop.is_set():
        yield _End(f"the container announces {info.n_frames} frames", read)
        return
    yield _End(None, read)


def _iterate(probe, start_s, end_s, fps, backend, threaded, queue_size, lazy=False) -> Iterator[Frame]:
    stop = threading.Event()
    if threaded:
        source = _threaded(_produce(probe, start_s, end_s, fps, backend, stop, lazy), stop, queue_size)
    else:
        source = _produce(probe, start_s, end_s, fps, backend, stop, lazy)
    n_read = 0
    try:
        for item in source:
            if isinstance(item, _End):
                if item.error is not None:
                    # Warn from the consumer's thread: warning filters are per-thread state.
                    warnings.warn(
                        f"{probe.info.path.name}: the video broke off after {item.n_decoded} frames "
                        f"({n_read} frames read in the selected span; {item.error}); "
                        "results cover only the frames read",
                        stacklevel=2,
                    )
                return
            n_read += 1
            yield item
    finally:
        stop.set()
        close = getattr(source, "close", None)
        if close is not None:
            close()


def _threaded(producer: Iterator, stop: threading.Event, queue_size: int) -> Iterator:
    """Run ``producer`` in a daemon thread, passing items (and exceptions) through a queue."""
    items: queue.Queue = queue.Queue(maxsize=queue_size)
    failure: list[BaseException] = []
    done = object()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                items.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        try:
            for item in producer:
                if not put(item):
                    break
        except BaseException as error:  # noqa: BLE001 - re-raised in the consumer
            failure.append(error)
        finally:
            producer.close()
            put(done)

    thread = threading.Thread(target=run, name="wormtrack-decode", daemon=True)
    thread.start()
    try:
        while True:
            item = items.get()
            if item is done:
                break
            yield item
        if failure:
            raise failure[0]
    finally:
        stop.set()
        # Unblock the producer if it waits on a full queue, then let it finish.
        while thread.is_alive():
            try:
                items.get(timeout=0.05)
            except queue.Empty:
                pass
        thread.join()


def read_frames(
    path: str | os.PathLike,
    n: int,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    fps: float | None = None,
    backend: Backend = "opencv",
) -> list[np.ndarray]:
    """The first ``n`` frames of a video (of its ``start_s``-``end_s`` span) as BGR arrays.

    Fewer when the video or the span is shorter; the decoder stops as soon as it has
    them. ``start_s``, ``end_s``, ``fps`` and ``backend`` are those of :func:`iter_frames`.

    Raises
    ------
    InputError
        ``n`` < 1, or bad options.
    VideoError
        The file is not a readable video.
    """
    if n < 1:
        raise InputError(f"read_frames needs n >= 1, not {n}")
    frames = iter_frames(path, start_s=start_s, end_s=end_s, fps=fps, backend=backend)
    try:
        return [frame.image for frame in itertools.islice(frames, n)]
    finally:
        frames.close()


def read_frame(path: str | os.PathLike, index: int = 0, *, backend: Backend = "opencv") -> np.ndarray:
    """Return frame ``index`` (0-based) of a video as a BGR array.

    Decodes from the start: meant for a look at the first frames, not for random access.
    """
    if index < 0:
        raise InputError(f"frame index must be >= 0, not {index}")
    for frame in iter_frames(path, backend=backend, threaded=False):
        if frame.index == index:
            return frame.image
    raise InputError(f"{Path(path).name} has no frame {index}")


# ---------------------------------------------------------------------------------
# Writing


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
