"""Open videos, read their metadata and iterate over their frames.

Decoding is the speed limit of every tracker on this kind of machine, so frames are
decoded in a background thread that overlaps the caller's work. Two decoders:

``"opencv"`` (the default for :func:`iter_frames`)
    ``cv2.VideoCapture``: one call per frame that decodes *and* converts to BGR with
    the GIL released, so the decoding thread hardly ever waits for the caller's thread.
    Times come from ``CAP_PROP_POS_MSEC``, which is the frame's presentation timestamp
    (checked against PyAV on every real clip at hand and on a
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

Metadata (:func:`probe_video`: frame count, rate, timestamps, sample aspect ratio,
rotation) and writing (:func:`write_video`, H.264 through PyAV's libx264, the same bytes
for the same frames by default; OpenCV's wheel writes only MPEG-4 part 2) always use
PyAV. A stream that ends before the container's frame count is reported with a
:class:`~wormtrack.errors.TruncatedVideoWarning` by either decoder.

What the two decoders share, so that every stage sees the same frames at the same times:

Times
    :func:`probe_video` reads every packet's stamp (no decoding; probes are cached per
    file) and the k-th decoded frame gets the k-th smallest stamp
    (:mod:`wormtrack.timebase`): stamps out of order are re-sorted, repeated or missing
    ones interpolated, and when more than half are unusable the times are ``index /
    fps``. Frames stay in decoding order. One ``UserWarning`` says what was repaired.
Orientation
    Phones store portrait video landscape with a display matrix. PyAV does not apply it
    and OpenCV applies only its rotation; here both decoders turn (and mirror) frames by
    the whole matrix, and :class:`VideoInfo` gives the upright size.
Other sources
    Animated GIF and APNG are videos whose frame durations give the times; a folder or
    glob of numbered images (natural order) is a video that needs ``fps``.

Frames are BGR ``uint8`` arrays (OpenCV's order), image x to the right, y down.
"""

from __future__ import annotations

import dataclasses
import functools
import glob
import itertools
import math
import os
import queue
import re
import sys
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Literal, NamedTuple

import cv2
import numpy as np

from wormtrack.errors import InputError, TruncatedVideoWarning, VideoError, check_all
from wormtrack.frames import Frame, LazyImage, display_matrix, rotation_of, upright
from wormtrack.timebase import NO_STAMPS, Timing, fps_problem, frame_step, nominal_rate, repair_note, repair_stamps, start_note
from wormtrack.video_write import write_video

__all__ = [
    "VideoInfo",
    "Frame",
    "LazyImage",
    "probe_video",
    "iter_frames",
    "read_frame",
    "read_frames",
    "is_video_source",
    "source_sha256",
    "decode_lazily",
    "frame_progress",
    "parse_roi",
    "check_roi_fits",
    "fps_problem",
    "write_video",
]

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
        says nothing), in the upright frame. A video can still have non-square pixels the
        container does not declare: pass ``pixel_aspect`` to the calibration then.
    rotation_deg : int
        Counter-clockwise rotation (0, 90, 180 or 270 degrees) that the file's display
        matrix asks for and every reader applies: phones store portrait video landscape.
        ``width`` and ``height`` are those of the upright frames.
    mirrored : bool
        Whether the display matrix also mirrors the frames (applied too).
    timing : str
        Where the frames' times come from: ``"timestamps"`` (the container's),
        ``"repaired timestamps"`` (some repeated or missing: interpolated),
        ``"frame index / fps"`` (stamps unusable), ``"header rate"`` / ``"guessed rate"``
        (no stamps: the codec header's rate, or FFmpeg's guess), ``"fps required"`` (an
        image sequence: give ``fps``). Stamps merely out of order are found (and
        re-sorted) while decoding.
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
    rotation_deg: int = 0
    mirrored: bool = False
    timing: str = "timestamps"

    def to_dict(self) -> dict:
        """The metadata outputs record: path, fps, size, frame count, duration, codec, pixel aspect, rotation, timing."""
        return {
            "path": str(self.path),
            "fps": self.fps,
            "width": self.width,
            "height": self.height,
            "n_frames": self.n_frames,
            "duration_s": self.duration_s,
            "codec": self.codec,
            "sample_aspect": self.sample_aspect,
            "rotation_deg": self.rotation_deg,
            "mirrored": self.mirrored,
            "timing": self.timing,
        }



@dataclass(frozen=True)
class _Probe:
    info: VideoInfo
    n_frames_exact: bool
    time_base: Fraction | None
    start_pts: int | None
    timing: Timing = NO_STAMPS
    # Stored pixel (x, y) -> upright (a*x + c*y, b*x + d*y): the display matrix's 2x2 part.
    orientation: tuple[int, int, int, int] | None = None
    images: tuple[Path, ...] = ()  # an image sequence's files, in frame order
    rate_note: str | None = None  # a frame rate that is not in the file's timestamps


# FFmpeg's AVFMT_NOTIMESTAMPS: the container format stores no timestamps.
_AVFMT_NOTIMESTAMPS = 0x0080
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
# Container formats of animations: their frames' durations give the times.
_ANIMATION_FORMATS = ("gif", "apng")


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
    name = container.format.name
    if name not in _ANIMATION_FORMATS and (name in _IMAGE_FORMATS or name.endswith("_pipe")):
        container.close()
        raise VideoError(f"not a video file (a still image): {path}")
    if not container.streams.video:
        container.close()
        raise VideoError(f"no video stream (zero frames) in {path}")
    return container


def _natural_key(path: Path) -> list:
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path.name)]


def _image_sequence(path: Path) -> tuple[Path, ...] | None:
    """The files of a folder or glob of numbered images, in natural order; None for a file."""
    text = str(path)
    if not path.exists() and any(c in text for c in "*?["):
        matches = [Path(p) for p in glob.glob(text) if Path(p).is_file()]
        if not matches:
            raise VideoError(f"no files match {text}")
        bad = sorted({p.suffix for p in matches if p.suffix.lower() not in _IMAGE_SUFFIXES})
        if bad:
            raise VideoError(f"{text} matches files that are not images ({', '.join(bad)}): narrow the pattern, e.g. img_*.png")
        return tuple(sorted(matches, key=_natural_key))
    if path.is_dir():
        files = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in _IMAGE_SUFFIXES]
        if not files:
            raise VideoError(f"not a video file (a directory without images): {path}")
        return tuple(sorted(files, key=_natural_key))
    return None


def is_video_source(path: str | os.PathLike) -> bool:
    """Whether ``path`` names something :func:`probe_video` may open.

    A file, a folder (of images) or a glob pattern that matches files. It says nothing of
    the content: opening it can still fail with a :class:`VideoError`.

    Parameters
    ----------
    path : str or PathLike
    """
    path = Path(path)
    if path.is_file() or path.is_dir():
        return True
    return any(c in str(path) for c in "*?[") and any(Path(p).is_file() for p in glob.glob(str(path)))


def source_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a video: of its file, or of an image sequence's files (names and contents, in frame order).

    Parameters
    ----------
    path : str or PathLike
        A video file, or a folder or glob of images (see :func:`probe_video`).

    Raises
    ------
    OSError
        A file cannot be read (:class:`VideoError` for a folder or glob without images).
    """
    import hashlib

    from wormtrack.outputs import file_sha256

    files = _image_sequence(Path(path))
    if files is None:
        return file_sha256(path)
    digest = hashlib.sha256()
    for file in files:
        digest.update(f"{file.name}\0{file_sha256(file)}\n".encode())
    return digest.hexdigest()


def _probe_images(path: Path, files: tuple[Path, ...]) -> _Probe:
    first = _read_image(files[0])
    height, width = first.shape[:2]
    info = VideoInfo(
        path=path, fps=float("nan"), width=int(width), height=int(height), n_frames=len(files),
        duration_s=float("nan"), codec=files[0].suffix.lower().lstrip("."), has_timestamps=False,
        timing="fps required",
    )
    return _Probe(info, True, None, None, images=files)


def _read_image(path: Path, shape: tuple[int, ...] | None = None) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise VideoError(f"unreadable image {path.name} in the image sequence {path.parent}")
    if shape is not None and image.shape != shape:
        raise VideoError(
            f"{path.name} is {image.shape[1]}x{image.shape[0]}, the sequence's first image {shape[1]}x{shape[0]}: "
            "every frame of an image sequence must have the same size"
        )
    return image



def _probe(path: str | os.PathLike) -> _Probe:
    path = Path(path)
    try:
        stat = path.stat()
        key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, stat.st_ino)
    except OSError:
        key = None
    if key is not None and not path.is_dir():
        return _probe_cached(path, key)
    return _probe_uncached(path)


@functools.lru_cache(maxsize=32)
def _probe_cached_by_key(key: tuple) -> _Probe:
    return _probe_uncached(Path(key[0]))


def _probe_cached(path: Path, key: tuple) -> _Probe:
    probe = _probe_cached_by_key(key)
    # The cache holds the resolved path: hand back the path as the caller named it.
    return probe if probe.info.path == path else dataclasses.replace(probe, info=dataclasses.replace(probe.info, path=path))


def _probe_uncached(path: Path) -> _Probe:
    images = _image_sequence(path)
    if images is not None:
        return _probe_images(path, images)
    container = _open_container(path)
    try:
        stream = container.streams.video[0]
        ctx = stream.codec_context
        time_base = stream.time_base
        start_pts = stream.start_time
        # One pass over the packets (no decoding; ≈1 % of decoding a 720p H.264 clip):
        # the exact frame count and every stamp, to give increasing times to files
        # whose stamps are out of order, repeated or missing.
        ticks: list[int | None] = []
        try:
            for packet in container.demux(stream):
                if packet.size and not packet.is_discard:
                    ticks.append(packet.pts)
        except Exception:  # noqa: BLE001 - a broken tail: keep the packets so far
            pass
        n_frames = int(stream.frames or 0)
        exact = n_frames > 0
        if not exact:
            n_frames, exact = len(ticks), len(ticks) > 0
        if n_frames == 0:
            raise VideoError(f"no video frames in {path}")
        if container.format.name in _ANIMATION_FORMATS and n_frames == 1:
            raise VideoError(f"not a video file (a still image): {path}")
        # Raw elementary streams (.h264, .mjpeg, ...) have no stamps; some demuxers make
        # them up at their default rate, which is a guess, not a record.
        raw = bool(container.format.flags & _AVFMT_NOTIMESTAMPS)
        has_stamps = not raw and any(t is not None for t in ticks) and time_base is not None
        if start_pts is None and has_stamps:
            start_pts = min(t for t in ticks if t is not None)
        rate, rate_note, timing_name = nominal_rate(stream, has_stamps)
        timing = repair_stamps(ticks, time_base, start_pts or 0, rate) if has_stamps else NO_STAMPS
        duration_s = float("nan")
        if stream.duration is not None and time_base is not None:
            duration_s = float(stream.duration * time_base)
        elif container.duration is not None:
            duration_s = container.duration / 1_000_000
        fps = rate
        if timing.rule == "index":
            duration_s = float("nan")  # the container's figure comes from the same useless stamps
        elif timing.times_s is not None and len(timing.times_s) >= 2:
            span = float(timing.times_s[-1] - timing.times_s[0])
            if math.isfinite(duration_s) and duration_s > 0:
                mean_rate = len(timing.times_s) / duration_s
            else:
                mean_rate = (len(timing.times_s) - 1) / span if span > 0 else float("nan")
            # A container's nominal rate that its own stamps contradict (an animation's
            # placeholder) gives way to the stamps' mean rate.
            if not (math.isfinite(fps) and fps > 0) or (math.isfinite(mean_rate) and abs(fps / mean_rate - 1) > 0.02):
                fps = mean_rate
            if not math.isfinite(duration_s) or duration_s <= 0:
                duration_s = span + 1.0 / fps
        if not math.isfinite(fps) or fps <= 0:
            fps = n_frames / duration_s if duration_s > 0 else float("nan")
        if not math.isfinite(duration_s) or duration_s <= 0:
            duration_s = n_frames / fps if fps > 0 else float("nan")
        orientation = _first_frame_orientation(path)
        rotation, mirrored = rotation_of(orientation)
        width, height = int(ctx.width), int(ctx.height)
        if orientation is not None and orientation[0] == 0:
            width, height = height, width
        sar = stream.sample_aspect_ratio or ctx.sample_aspect_ratio
        sample_aspect = float(sar) if sar and float(sar) > 0 else 1.0
        if orientation is not None and orientation[0] == 0:
            sample_aspect = 1.0 / sample_aspect
        if has_stamps:
            timing_name = {"timestamps": "timestamps", "interpolated": "repaired timestamps", "index": "frame index / fps"}[timing.rule]
        info = VideoInfo(
            path=path,
            fps=fps,
            width=width,
            height=height,
            n_frames=n_frames,
            duration_s=duration_s,
            codec=str(ctx.name),
            has_timestamps=has_stamps,
            sample_aspect=sample_aspect,
            rotation_deg=rotation,
            mirrored=mirrored,
            timing=timing_name,
        )
        return _Probe(info, exact, time_base, start_pts if has_stamps else None, timing, orientation, rate_note=rate_note)
    finally:
        container.close()


def _first_frame_orientation(path: Path) -> tuple[int, int, int, int] | None:
    """The display matrix the decoder attaches to the first frame (a phone's rotation)."""
    import av

    try:
        container = av.open(str(path))
    except av.error.FFmpegError:
        return None
    try:
        for frame in container.decode(container.streams.video[0]):
            return display_matrix(frame)
    except av.error.FFmpegError:
        return None
    finally:
        container.close()
    return None


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Read a video's metadata (decoding only its first frame, for the display matrix).

    Parameters
    ----------
    path : str or PathLike
        A video file (anything FFmpeg reads; animated GIF and APNG included), a folder of
        images, or a glob pattern of images such as ``"frames/img_*.png"`` (frames in
        natural order: ``img_2`` before ``img_10``). An image sequence has no rate:
        ``fps`` and ``duration_s`` are NaN and :func:`iter_frames` needs ``fps``.

    Returns
    -------
    VideoInfo

    Raises
    ------
    VideoError
        The file is missing, is not a video (a still image, or its index is truncated
        away), holds no frames, or a folder or pattern holds no images. The message is
        one line naming the file.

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
    """Sent by the decoding thread when it stops; ``error`` set if the stream broke,
    ``repaired`` the warning about repaired timestamps (None when none was)."""

    error: str | None
    n_decoded: int
    repaired: str | None = None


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
        orientation = probe.orientation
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
                yield index, t, (lambda f=frame: LazyImage(f, orientation=orientation) if LazyImage.accepts(f)
                                 else LazyImage(bgr=upright(f.to_ndarray(format="bgr24", threads=1), orientation)))
            elif orientation is not None:
                yield index, t, (lambda f=frame: upright(f.to_ndarray(format="bgr24", threads=1), orientation))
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
    # OpenCV turns frames by the rotation alone; PyAV by none. Turning them here, by the
    # whole display matrix, gives both decoders the same upright frames.
    capture.set(cv2.CAP_PROP_ORIENTATION_AUTO, 0)
    orientation = probe.orientation
    try:
        index = 0
        while not stop.is_set():
            if not capture.grab():
                return
            t = capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0 if probe.info.has_timestamps else None
            if orientation is not None:
                if lazy:
                    yield index, t, (lambda: LazyImage(bgr=upright(capture.retrieve()[1], orientation)))
                else:
                    yield index, t, (lambda: upright(capture.retrieve()[1], orientation))
            elif lazy:
                yield index, t, (lambda: LazyImage(bgr=capture.retrieve()[1]))
            else:
                yield index, t, (lambda: capture.retrieve()[1])
            index += 1
    finally:
        capture.release()


def _decode_images(probe: _Probe, stop: threading.Event, lazy: bool = False) -> Iterator[tuple[int, float | None, Callable[[], np.ndarray]]]:
    """The files of an image sequence, read (in the decoding thread) only when converted."""
    shape = (probe.info.height, probe.info.width, 3)
    for index, path in enumerate(probe.images):
        if stop.is_set():
            return
        if lazy:
            yield index, None, (lambda p=path: LazyImage(bgr=_read_image(p, shape)))
        else:
            yield index, None, (lambda p=path: _read_image(p, shape))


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
    every: int = 1,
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
        rates, repaired where they are broken), else ``index / VideoInfo.fps``.
        Required for an image sequence.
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
    every : int
        Yield only the frames whose index is a multiple of ``every``: the others are
        decoded (the codec needs them) but never converted to BGR, the costly part.

    Yields
    ------
    Frame
        ``(index, t_s, image)``; ``image`` is an ``(height, width, 3)`` BGR ``uint8``
        array the caller may keep.

    Warns
    -----
    TruncatedVideoWarning
        The video broke off before its end (a truncated or damaged file): iteration
        stops after the frames read so far, so that callers can save partial results.
    UserWarning
        Without ``fps``: the container's stamps were repaired (at the end of the
        iteration, or of the ``end_s`` span: how many frames, by which rule), are
        unusable (times are ``index / VideoInfo.fps``), or the file has none and its
        rate is the codec header's or a guess (both when this call is made).

    Raises
    ------
    VideoError
        Missing file, not a video, zero frames (raised by this call, before iterating);
        an image of a sequence that cannot be read or differs in size (while iterating).
    InputError
        Bad ``start_s``/``end_s``/``fps``/``backend``; no ``fps`` for an image sequence.

    Examples
    --------
    >>> for frame in iter_frames("R1.mp4", fps=240, start_s=0.5, end_s=1.0):  # doctest: +SKIP
    ...     print(frame.index, frame.t_s, frame.image.shape)
    """
    return _frames(path, start_s, end_s, fps, backend, threaded, queue_size, lazy, say_time_base=True, every=every)


def decode_lazily(info: VideoInfo) -> bool:
    """Whether trackers should decode ``info``'s frames as :class:`LazyImage` planes.

    Large frames stay in their planes and only the windows searched are converted to
    BGR: at 720p that is what keeps tracking at the decoding rate. Small frames are
    converted whole by FFmpeg (< 0.15 ms at 640x480), so that they have exactly the
    colours every OpenCV/FFmpeg reader sees (OpenCV's window conversion differs by 1-3
    grey levels).

    Parameters
    ----------
    info : VideoInfo
        The video's probe.
    """
    return info.width * info.height > _LAZY_MIN_PIXELS


_LAZY_MIN_PIXELS = 640 * 480


def frame_progress(info: VideoInfo, *, start_s: float | None, end_s: float | None, fps: float | None,
                   progress: bool | None):
    """A tqdm bar over the frames of a span, or None.

    Parameters
    ----------
    info : VideoInfo
        The video.
    start_s, end_s, fps : float or None
        The span and rate override, as given to :func:`iter_frames`.
    progress : bool or None
        Show the bar; None: only when stderr is a terminal and the video is longer
        than 5 s.
    """
    show = bool(progress) if progress is not None else info.duration_s > 5.0 and sys.stderr.isatty()
    if not show:
        return None
    from tqdm import tqdm

    rate = fps or info.fps
    total_s = info.n_frames / rate
    start = start_s or 0.0
    end = min(end_s, total_s) if end_s is not None else total_s
    total = max(0, int(round((end - start) * rate)) + 1)
    return tqdm(total=total, unit="frame", desc=info.path.name, leave=False, file=sys.stderr)


def parse_roi(text: str | Sequence[int] | None) -> tuple[int, int, int, int] | None:
    """Read a region of the frame, ``"X,Y,W,H"`` (pixels), into a tuple; None stays None.

    Parameters
    ----------
    text : str, sequence of 4 numbers, or None
        ``"X,Y,W,H"`` or ``(x, y, w, h)``: the top-left pixel, width and height.

    Raises
    ------
    InputError
        Not four numbers, a negative corner or an empty size.
    """
    if text is None:
        return None
    try:
        values = [int(round(float(v))) for v in (text.split(",") if isinstance(text, str) else text)]
    except (TypeError, ValueError):
        raise InputError(f"bad ROI {text!r}: use X,Y,W,H in pixels") from None
    if len(values) != 4:
        raise InputError(f"bad ROI {text!r}: use X,Y,W,H in pixels (4 numbers)")
    if values[0] < 0 or values[1] < 0 or values[2] <= 0 or values[3] <= 0:
        raise InputError(f"bad ROI {text!r}: X,Y must be >= 0 and W,H > 0")
    return tuple(values)  # type: ignore[return-value]


def check_roi_fits(roi: tuple[int, int, int, int] | None, info: VideoInfo) -> None:
    """Raise :class:`InputError` if ``roi`` does not fit ``info``'s frames.

    Parameters
    ----------
    roi : (x, y, w, h) or None
        A region of the frame (:func:`parse_roi`); None: no region, nothing to check.
    info : VideoInfo
        The video.
    """
    if roi is not None:
        x, y, w, h = roi
        if x + w > info.width or y + h > info.height:
            raise InputError(
                f"ROI {x},{y},{w},{h} lies outside the {info.width}x{info.height} frame of "
                f"{info.path.name}: it must end by x={info.width}, y={info.height}"
            )


def _frames(path, start_s, end_s, fps, backend, threaded, queue_size, lazy, *, say_time_base: bool,
            every: int = 1) -> Iterator[Frame]:
    """:func:`iter_frames`; ``say_time_base=False`` for readers that return images without times."""
    check_all(
        [
            None if backend in ("pyav", "opencv") else f"backend must be 'pyav' or 'opencv', not {backend!r}",
            fps_problem(fps),
            None if start_s is None or (math.isfinite(start_s) and start_s >= 0) else f"start_s must be >= 0, not {start_s}",
            None if end_s is None or math.isfinite(end_s) else f"end_s must be a finite number, not {end_s}",
            None
            if start_s is None or end_s is None or end_s > start_s
            else f"end_s ({end_s}) must be greater than start_s ({start_s})",
            None if queue_size >= 1 else f"queue_size must be >= 1, not {queue_size}",
            None if isinstance(every, int) and every >= 1 else f"`every` must be a whole number >= 1, not {every!r}",
        ],
        context="iter_frames",
    )
    probe = _probe(path)
    if probe.images and fps is None:
        raise InputError(
            f"{probe.info.path.name}: a sequence of {probe.info.n_frames} images has no frame rate: give `fps`"
        )
    if fps is None and say_time_base:
        _warn_timing(start_note(probe.info.path.name, probe.info.fps, probe.info.n_frames, probe.timing, probe.rate_note))
    return _iterate(probe, start_s, end_s, fps, backend, threaded, queue_size, lazy, say_time_base, every)


def _warn_timing(message: str | None) -> None:
    # One place in the code: a command that reads the same file twice shows it once.
    if message is not None:
        warnings.warn(message, UserWarning, stacklevel=1)



def _produce(probe, start_s, end_s, fps, backend, stop, lazy=False, every=1) -> Iterator[Frame | _End]:
    """Decode and select frames; ends with an :class:`_End` record."""
    if probe.images:
        decode = _decode_images
    else:
        decode = _decode_pyav if backend == "pyav" else _decode_opencv
    info = probe.info
    times, stamps, filled = probe.timing.times_s, probe.timing.stamps_s, probe.timing.filled
    n_table = len(times) if times is not None else 0
    step = frame_step(info.fps)
    read = 0
    reordered = 0

    def end(error: str | None, n_used: int | None = None) -> _End:
        n_used = read if n_used is None else n_used
        return _End(error, read, None if fps is not None else repair_note(info.path.name, probe.timing, reordered, n_used))

    try:
        for index, t_container, to_bgr in decode(probe, stop, lazy):
            read += 1
            misplaced = False
            if fps is not None:
                t_s = index / fps
            elif index < n_table:
                # The repaired table: on a clean file it is each frame's own stamp.
                t_s = float(times[index])
                # (OpenCV makes up a time where the stamp is missing: not a reordering.)
                misplaced = t_container is not None and abs(t_container - stamps[index]) > 1e-6 and (filled is None or not filled[index])
            elif n_table:
                t_s = float(times[-1]) + (index - n_table + 1) * step
            else:
                t_s = index * step
            if end_s is not None and t_s > end_s + 1e-9:
                yield end(None, read - 1)  # this frame only told that the span had ended
                return
            reordered += misplaced
            # Skipped frames are decoded but never converted to BGR (the costly part).
            if start_s is not None and t_s < start_s - 1e-9 or index % every:
                continue
            yield Frame(index, t_s, to_bgr())
    except _StreamBroke as broke:
        yield end(f"{broke}")
        return
    if probe.n_frames_exact and read < info.n_frames and not stop.is_set():
        yield end(f"the container announces {info.n_frames} frames")
        return
    yield end(None)


def _iterate(probe, start_s, end_s, fps, backend, threaded, queue_size, lazy=False, say_time_base=True,
             every=1) -> Iterator[Frame]:
    stop = threading.Event()
    if threaded:
        source = _threaded(_produce(probe, start_s, end_s, fps, backend, stop, lazy, every), stop, queue_size)
    else:
        source = _produce(probe, start_s, end_s, fps, backend, stop, lazy, every)
    n_read = 0
    try:
        for item in source:
            if isinstance(item, _End):
                # Warn from the consumer's thread: warning filters are per-thread state.
                if item.repaired is not None and say_time_base:
                    _warn_timing(item.repaired)
                if item.error is not None:
                    warnings.warn(
                        f"{probe.info.path.name}: the video broke off after {item.n_decoded} frames "
                        f"({n_read} frames read in the selected span; {item.error}); "
                        "results cover only the frames read",
                        TruncatedVideoWarning,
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
    them.

    Parameters
    ----------
    path : str or PathLike
        A video, as for :func:`probe_video`.
    n : int
        Frames wanted.
    start_s, end_s, fps : float, optional
        As in :func:`iter_frames` (an image sequence needs ``fps`` only with a span).
    backend : {"opencv", "pyav"}
        Decoder, as in :func:`iter_frames`.

    Raises
    ------
    InputError
        ``n`` < 1, or bad options.
    VideoError
        The file is not a readable video.
    """
    if n < 1:
        raise InputError(f"read_frames needs n >= 1, not {n}")
    # Images without their times: nothing to say about the time base.
    frames = _frames(path, start_s, end_s, _rate_for_images(path, fps, start_s, end_s), backend, True, 8, False, say_time_base=False)
    try:
        return [frame.image for frame in itertools.islice(frames, n)]
    finally:
        frames.close()


def read_frame(path: str | os.PathLike, index: int = 0, *, backend: Backend = "opencv") -> np.ndarray:
    """Return frame ``index`` (0-based) of a video as a BGR array.

    Decodes from the start: meant for a look at the first frames, not for random access.
    Works on image sequences without a frame rate.

    Parameters
    ----------
    path : str or PathLike
        A video, as for :func:`probe_video`.
    index : int
        Frame number, 0-based.
    backend : {"opencv", "pyav"}
        Decoder (the same upright frames either way).
    """
    if index < 0:
        raise InputError(f"frame index must be >= 0, not {index}")
    for frame in _frames(path, None, None, _rate_for_images(path, None, None, None), backend, False, 8, False, say_time_base=False):
        if frame.index == index:
            return frame.image
    raise InputError(f"{Path(path).name} has no frame {index}")


def _rate_for_images(path, fps: float | None, start_s: float | None, end_s: float | None) -> float | None:
    """``fps``, or 1 for an image sequence read without a time span (its times are not returned)."""
    if fps is None and start_s is None and end_s is None and _probe(path).images:
        return 1.0
    return fps
