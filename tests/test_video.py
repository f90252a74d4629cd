"""Tests of wormtrack.video: probing, frame iteration, timestamps, broken files."""

from __future__ import annotations

import threading
import time
import warnings
from fractions import Fraction

import av
import cv2
import numpy as np
import pytest

from wormtrack.errors import InputError, TruncatedVideoWarning, VideoError
from wormtrack.video import LazyImage, VideoInfo, iter_frames, probe_video, read_frame, read_frames, write_video

W, H = 64, 48


def _pattern(i: int) -> np.ndarray:
    """Frame i shows i in binary: eight 8-px columns, white where a bit is set (survives H.264)."""
    bits = (i >> np.arange(8)) & 1
    row = np.repeat(np.where(bits, 230, 25), W // 8).astype(np.uint8)
    return np.repeat(np.tile(row, (H, 1))[:, :, None], 3, axis=2)


def _grey_frames(n: int):
    for i in range(n):
        yield _pattern(i)


def _which_frames(frames) -> list[int]:
    """The number each decoded image shows (see :func:`_pattern`)."""
    out = []
    for f in frames:
        image = f.image if hasattr(f, "image") else f
        columns = image.reshape(H, 8, W // 8, 3).mean(axis=(0, 2, 3))
        out.append(int(((columns > 128) * (1 << np.arange(8))).sum()))
    return out


@pytest.fixture
def clip(tmp_path):
    path = tmp_path / "grey.mp4"
    write_video(path, _grey_frames(30), fps=25)
    return path


def _write_with_pts(path, pts_ticks, time_base=Fraction(1, 1000), *, movflags=None, noise=False):
    """H.264 clip whose frame i has presentation time pts_ticks[i] * time_base (VFR)."""
    container = av.open(str(path), "w", options={"movflags": movflags} if movflags else {})
    stream = container.add_stream("libx264", rate=30)
    stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
    stream.time_base = time_base
    stream.codec_context.time_base = time_base
    rng = np.random.default_rng(0)
    for i, pts in enumerate(pts_ticks):
        image = _pattern(i)
        if noise:  # big packets, so that cutting the file in half leaves whole frames
            image = (image + rng.integers(-20, 20, image.shape)).clip(0, 255).astype(np.uint8)
        frame = av.VideoFrame.from_ndarray(image, format="bgr24")
        frame.pts = int(pts)
        frame.time_base = time_base
        for packet in stream.encode(frame):
            container.mux(packet)
    for packet in stream.encode():
        container.mux(packet)
    container.close()


def test_probe_synthetic_clip(clip):
    info = probe_video(clip)
    assert isinstance(info, VideoInfo)
    assert (info.width, info.height, info.n_frames) == (W, H, 30)
    assert info.fps == pytest.approx(25)
    assert info.duration_s == pytest.approx(30 / 25, abs=1e-6)
    assert info.codec == "h264"
    assert info.has_timestamps
    assert info.sample_aspect == 1.0


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
@pytest.mark.parametrize("threaded", [True, False])
def test_iter_frames_order_times_content(clip, backend, threaded):
    frames = list(iter_frames(clip, backend=backend, threaded=threaded))
    assert [f.index for f in frames] == list(range(30))
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(30) / 25, atol=1e-6)
    assert _which_frames(frames) == list(range(30))
    assert all(f.image.shape == (H, W, 3) and f.image.dtype == np.uint8 for f in frames)


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_variable_frame_rate_uses_timestamps(tmp_path, backend):
    # Irregular gaps (ms): a phone camera's variable frame rate.
    rng = np.random.default_rng(3)
    ticks = np.concatenate([[0], np.cumsum(rng.integers(20, 60, size=24))])
    path = tmp_path / "vfr.mp4"
    _write_with_pts(path, ticks)
    frames = list(iter_frames(path, backend=backend))
    assert len(frames) == len(ticks)
    np.testing.assert_allclose([f.t_s for f in frames], ticks / 1000, atol=1e-6)
    assert _which_frames(frames) == list(range(len(ticks)))
    # The override ignores the timestamps: recorded at 240 frames/s.
    slow = list(iter_frames(path, fps=240, backend=backend))
    np.testing.assert_allclose([f.t_s for f in slow], np.arange(len(ticks)) / 240)


def test_start_end_select_on_the_output_time_scale(clip):
    frames = list(iter_frames(clip, start_s=0.4, end_s=0.8))
    assert [f.index for f in frames] == list(range(10, 21))  # 0.4 s = frame 10, 0.8 s = 20
    # With an fps override, start/end are in the overridden (real) time.
    frames = list(iter_frames(clip, fps=100, start_s=0.05, end_s=0.1))
    assert [f.index for f in frames] == list(range(5, 11))
    assert _which_frames(frames) == list(range(5, 11))


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_every_nth_frame_is_the_same_frame_as_in_the_whole_stream(clip, backend):
    whole = list(iter_frames(clip, backend=backend))
    sampled = list(iter_frames(clip, backend=backend, every=7, start_s=0.1))
    assert [f.index for f in sampled] == [7, 14, 21, 28]  # multiples of 7 from 0.1 s (frame 3) on
    for frame in sampled:
        assert frame.t_s == whole[frame.index].t_s
        np.testing.assert_array_equal(frame.image, whole[frame.index].image)
    with pytest.raises(InputError, match="`every` must be a whole number >= 1, not 0"):
        iter_frames(clip, every=0)


def test_breaking_out_of_the_loop_stops_the_decoder(clip):
    before = threading.active_count()
    iterator = iter_frames(clip, queue_size=2)
    first = next(iterator)
    assert first.index == 0
    iterator.close()
    assert threading.active_count() == before
    assert not any(t.name == "wormtrack-decode" for t in threading.enumerate())


def test_read_frame(clip):
    assert _which_frames([read_frame(clip, 7)]) == [7]
    with pytest.raises(InputError, match="no frame 99"):
        read_frame(clip, 99)


def test_read_frames_gives_the_first_n_of_the_span(clip):
    assert _which_frames(read_frames(clip, 4)) == [0, 1, 2, 3]
    assert _which_frames(read_frames(clip, 3, start_s=0.4, backend="pyav")) == [10, 11, 12]  # 0.4 s = frame 10 at 25 fps
    assert _which_frames(read_frames(clip, 99)) == list(range(30))  # the clip is shorter
    with pytest.raises(InputError, match="n >= 1"):
        read_frames(clip, 0)


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_truncated_video_warns_with_the_frame_count(tmp_path, backend):
    full = tmp_path / "full.mp4"
    _write_with_pts(full, np.arange(60) * 33, movflags="faststart", noise=True)  # index first: survives truncation
    data = full.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    assert probe_video(cut).n_frames == 60
    with pytest.warns(TruncatedVideoWarning, match=r"cut\.mp4: the video broke off after \d+ frames") as record:
        frames = list(iter_frames(cut, backend=backend))
    assert 5 < len(frames) < 60
    n_said = int(str(record[0].message).split("after ")[1].split()[0])
    assert n_said == len(frames)
    assert _which_frames(frames) == list(range(len(frames)))


def test_truncated_index_is_not_a_video(tmp_path):
    full = tmp_path / "full.mp4"
    _write_with_pts(full, np.arange(30) * 33)  # index (moov) at the end: cut away
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(full.read_bytes()[:2000])
    with pytest.raises(VideoError, match="cut.mp4"):
        probe_video(cut)


def _zero_frame_video(path):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (W, H))
    writer.release()
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p / "missing.mp4", "video not found"),
        (lambda p: (p / "notes.mp4").write_text("not a video") and p / "notes.mp4", "not a video"),
        (lambda p: (p / "empty.mp4").write_bytes(b"") or p / "empty.mp4", "empty file"),
        (lambda p: _zero_frame_video(p / "zero.mp4"), "zero frames|no video frames"),
        (lambda p: cv2.imwrite(str(p / "still.png"), np.zeros((8, 8, 3), np.uint8)) and p / "still.png", "still image"),
        (lambda p: p, "directory"),
    ],
    ids=["missing", "text", "empty", "zero-frames", "image", "directory"],
)
def test_bad_files_raise_one_line_video_error(tmp_path, make, message):
    path = make(tmp_path)
    for call in (probe_video, iter_frames):
        with pytest.raises(VideoError, match=message) as error:
            call(path)
        text = str(error.value)
        assert "\n" not in text and str(path.name) in text
        assert isinstance(error.value, OSError)


def test_bad_arguments(clip):
    with pytest.raises(InputError) as error:
        iter_frames(clip, start_s=-1, end_s=-2, fps=0, backend="gst")
    text = str(error.value)
    for word in ("backend", "fps", "start_s", "end_s"):
        assert word in text


def test_write_video_validates(tmp_path):
    with pytest.raises(InputError, match="even"):
        write_video(tmp_path / "odd.mp4", [np.zeros((5, 7, 3), np.uint8)], fps=10)
    with pytest.raises(InputError, match="no frames"):
        write_video(tmp_path / "none.mp4", [], fps=10)
    assert not list(tmp_path.iterdir())  # atomic: nothing half-written left behind


def _textured_frames(n: int, seed: int) -> list[np.ndarray]:
    """A soft colour texture sliding right 3 px a frame under fresh sensor noise.

    With x264's lookahead and threads, these frames handed over at a renderer's pace
    gave a different file on each of 6 runs (PyAV 18, x264 core 165)."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.normal(120, 40, (120, 160 + 3 * n, 3)), (0, 0), 2.0)
    return [(base[:, 3 * i:3 * i + 160] + rng.normal(0, 4, (120, 160, 3))).clip(0, 255).astype(np.uint8) for i in range(n)]


def _at_a_renderers_pace(frames, rng):
    """The frames as a renderer hands them over: irregular gaps, buffers at odd addresses."""
    for image in frames:
        time.sleep(float(rng.uniform(0, 0.004)))
        offset = int(rng.integers(0, 16))
        buf = np.empty(image.nbytes + 16, np.uint8)[offset:offset + image.nbytes].reshape(image.shape)
        buf[...] = image
        yield buf


@pytest.mark.slow
def test_write_video_same_frames_same_bytes(tmp_path):
    frames = _textured_frames(40, seed=2)
    paths = [
        write_video(tmp_path / f"run{k}.mp4", _at_a_renderers_pace(frames, np.random.default_rng(k)), fps=30)
        for k in range(3)
    ]
    data = [p.read_bytes() for p in paths]
    assert data[0] == data[1] == data[2]
    # Faststart: the index (moov) comes before the media data (mdat).
    assert data[0].index(b"moov") < data[0].index(b"mdat")
    # And it is the video of those frames, at those times.
    decoded = list(iter_frames(paths[0], backend="pyav"))
    np.testing.assert_allclose([f.t_s for f in decoded], np.arange(40) / 30, atol=1e-6)
    assert len(decoded) == 40

    def error(a, b):
        return np.abs(a.astype(int) - b.astype(int)).mean()

    # Each decoded frame is its own source frame up to the coding loss (sigma-4 noise
    # alone is a mean |error| of 3.2 grey levels), and nearer to it than to the next one.
    own = [error(f.image, image) for f, image in zip(decoded, frames)]
    assert max(own) < 5.0
    assert all(error(decoded[i].image, frames[i + 1]) > own[i] for i in range(39))
    # Other frames, other bytes (the equality above is not that of a constant output).
    other = write_video(tmp_path / "other.mp4", _textured_frames(40, seed=3), fps=30)
    assert other.read_bytes() != data[0]


def test_real_clips_metadata(realdata):
    carts = probe_video(realdata / "tracker-osp" / "two-carts.mp4")
    assert (carts.width, carts.height, carts.n_frames, carts.fps) == (656, 480, 15, 5.0)
    frames = list(iter_frames(carts.path))
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(15) * 0.2, atol=1e-9)  # Tracker's Δt = 0.2 s
    incline = probe_video(realdata / "phystrack-incline" / "SlidingFriction_R1.mp4")
    assert (incline.width, incline.height, incline.n_frames) == (320, 240, 505)
    assert incline.fps == pytest.approx(30000 / 1001)
    # The oblique-view clip declares non-square pixels (32:27) in its container.
    assert probe_video(realdata / "tracker-osp" / "BallOnRamp.mp4").sample_aspect == pytest.approx(32 / 27)


def test_no_warning_on_a_complete_clip(clip):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(list(iter_frames(clip))) == 30


def test_lazy_images_convert_windows_like_whole_frames(tmp_path):
    rng = np.random.default_rng(5)
    frames = [cv2.GaussianBlur(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), (5, 5), 1.5) for _ in range(3)]
    path = write_video(tmp_path / "colour.mp4", frames, fps=10)
    eager = [f.image for f in iter_frames(path, backend="pyav")]
    lazy = list(iter_frames(path, backend="pyav", lazy=True))
    assert [f.index for f in lazy] == [0, 1, 2]
    for full, frame in zip(eager, lazy):
        image = frame.image
        assert isinstance(image, LazyImage) and image.shape == (H, W, 3)
        whole = image.bgr()
        # OpenCV's BT.601 conversion against FFmpeg's: within a few grey levels.
        assert np.abs(whole.astype(int) - full.astype(int)).max() <= 4
        np.testing.assert_array_equal(np.asarray(image), whole)
        for roi in [(3, 5, 17, 9), (0, 0, 64, 48), (63, 47, 1, 1), (10, 1, 2, 46)]:
            x, y, w, h = roi
            np.testing.assert_array_equal(image.bgr(roi), whole[y : y + h, x : x + w])


def test_lazy_images_fall_back_to_bgr(tmp_path):
    frames = [np.full((H, W, 3), (10, 200, 90), np.uint8)] * 2
    path = write_video(tmp_path / "444.mp4", frames, fps=10, pix_fmt="yuv444p")
    eager = [f.image for f in iter_frames(path, backend="pyav")]
    for backend in ("pyav", "opencv"):
        lazy = [f.image for f in iter_frames(path, backend=backend, lazy=True)]
        np.testing.assert_array_equal(lazy[0].bgr((1, 2, 5, 7)), eager[0][2:9, 1:6])


# ---------------------------------------------------------------------------------
# Time bases real files have: broken stamps, animations, image sequences, raw streams


def _remux(source, path, edit, *, format=None):
    """Copy ``source``'s H.264 packets into ``path`` with packet k's (pts, dts) = edit(k, pts, dts)."""
    inp = av.open(str(source))
    out = av.open(str(path), "w", format=format)
    stream = out.add_stream_from_template(inp.streams.video[0])
    k = 0
    for packet in inp.demux(inp.streams.video[0]):
        if not packet.size:
            continue
        packet.pts, packet.dts = edit(k, packet.pts, packet.dts)
        packet.stream = stream
        out.mux(packet)
        k += 1
    out.close()
    inp.close()
    return path


@pytest.fixture
def plain_25fps(tmp_path):
    """30 frames at 25 frames/s, no B-frames: decoding order is presentation order (truth: t = i / 25)."""
    return write_video(tmp_path / "plain.mp4", _grey_frames(30), fps=25, options={"x264-params": "bframes=0"})


def _times_and_warnings(path, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(iter_frames(path, **kwargs))
    return frames, [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_permuted_stamps_are_re_sorted(tmp_path, plain_25fps, backend):
    # The stamps of frames 3<->4, 10<->12 and 20<->21 swapped: a permutation of the 40 ms grid.
    order = list(range(30))
    for a, b in ((3, 4), (10, 12), (20, 21)):
        order[a], order[b] = order[b], order[a]
    path = _remux(plain_25fps, tmp_path / "permuted.mp4", lambda k, pts, dts: (order[k] * 512, (k - 2) * 512))
    frames, said = _times_and_warnings(path, backend=backend)
    assert _which_frames(frames) == list(range(30))  # decoding order kept
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(30) / 25, atol=1e-9)  # the truth
    assert len(said) == 1 and "6 frames out of order" in said[0] and "re-sorted" in said[0] and "`fps`" in said[0]


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_repeated_stamps_are_interpolated(tmp_path, plain_25fps, backend):
    # Frames 5 and 17 carry their predecessor's stamp (Matroska keeps any stamp it is given).
    path = _remux(plain_25fps, tmp_path / "repeated.mkv", lambda k, pts, dts: (((k - 1) if k in (5, 17) else k) * 512,) * 2)
    assert probe_video(path).timing == "repaired timestamps"
    frames, said = _times_and_warnings(path, backend=backend)
    assert _which_frames(frames) == list(range(30))
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(30) / 25, atol=1e-9)
    assert len(said) == 1 and "2 repeated stamps" in said[0] and "interpolated" in said[0]
    # A span says what was repaired in it: frames 0-10 hold one of the two, frames 0-3 none.
    frames, said = _times_and_warnings(path, backend=backend, end_s=0.4)
    assert len(frames) == 11 and len(said) == 1 and "1 repeated stamps" in said[0] and "the 11 frames read" in said[0]
    frames, said = _times_and_warnings(path, backend=backend, end_s=0.12)
    assert len(frames) == 4 and said == []


def _strip_pes_stamps(ts_path, frames):
    """Blank the PTS/DTS of the PES headers that start the given frames of an MPEG-TS file."""
    data = bytearray(ts_path.read_bytes())
    k = 0
    for offset in range(0, len(data), 188):
        packet = data[offset : offset + 188]
        pid = ((packet[1] & 0x1F) << 8) | packet[2]
        if packet[0] != 0x47 or not packet[1] & 0x40 or pid in (0, 0x1000):
            continue
        p = 4 + (1 + packet[4] if packet[3] & 0x20 else 0)
        if packet[p : p + 3] != b"\x00\x00\x01" or packet[p + 3] < 0xE0:
            continue
        if k in frames:
            data[offset + p + 7] &= 0x3F  # PTS_DTS_flags = 00; the stamp bytes become stuffing
            data[offset + p + 9 : offset + p + 9 + packet[p + 8]] = b"\xff" * packet[p + 8]
        k += 1
    ts_path.write_bytes(bytes(data))
    return ts_path


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_missing_stamps_are_interpolated(tmp_path, plain_25fps, backend):
    path = _strip_pes_stamps(_remux(plain_25fps, tmp_path / "missing.ts", lambda k, pts, dts: (pts, dts)), {6, 13})
    container = av.open(str(path))
    assert [p.pts for p in container.demux() if p.size].count(None) == 2  # really missing for FFmpeg
    container.close()
    frames, said = _times_and_warnings(path, backend=backend)
    assert _which_frames(frames) == list(range(30))
    np.testing.assert_allclose(np.array([f.t_s for f in frames]) - frames[0].t_s, np.arange(30) / 25, atol=1e-9)
    assert len(said) == 1 and "2 missing stamps" in said[0]


@pytest.mark.parametrize("backend", ["pyav", "opencv"])
def test_useless_stamps_give_index_over_fps(tmp_path, plain_25fps, backend):
    path = _remux(plain_25fps, tmp_path / "zero.mkv", lambda k, pts, dts: (0, 0))  # every frame stamped 0
    info = probe_video(path)
    assert info.timing == "frame index / fps" and info.fps == 25 and info.duration_s == pytest.approx(30 / 25)
    frames, said = _times_and_warnings(path, backend=backend)
    assert _which_frames(frames) == list(range(30))
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(30) / 25, atol=1e-12)
    assert len(said) == 1 and "unusable" in said[0] and "frame index / 25 fps" in said[0] and "`fps`" in said[0]


def test_fps_overrides_broken_stamps_without_a_warning(tmp_path, plain_25fps):
    path = _remux(plain_25fps, tmp_path / "zero.mkv", lambda k, pts, dts: (0, 0))
    frames, said = _times_and_warnings(path, fps=50)
    np.testing.assert_allclose([f.t_s for f in frames], np.arange(30) / 50)
    assert said == []


GECKO = "geckobot/geckobot_vdi2018_lauf2_incl00.mp4"


@pytest.mark.slow
def test_real_clip_with_out_of_order_stamps(realdata):
    # SOURCE.md: three frames of this clip have out-of-order container timestamps.
    path = realdata / GECKO
    container = av.open(str(path))
    container.streams.video[0].thread_type = "AUTO"
    stamps = np.array([f.pts for f in container.decode(video=0)], float) / 90000
    container.close()
    assert (np.diff(stamps) <= 0).sum() == 3
    # The whole clip once; OpenCV over the broken stretch (frames 59-70, 2.3-2.8 s).
    for backend, end_s in (("pyav", None), ("opencv", 4.0)):
        frames, said = _times_and_warnings(path, backend=backend, end_s=end_s)
        t = np.array([f.t_s for f in frames])
        assert len(t) == (1188 if end_s is None else (stamps <= end_s).sum()) and np.all(np.diff(t) > 0)
        assert len(said) == 1 and "repaired" in said[0] and "`fps`" in said[0]
        # Away from the broken stretch the times are the container's own.
        np.testing.assert_array_equal(t[:59], stamps[:59])
        np.testing.assert_array_equal(t[71:], stamps[71 : len(t)])
    assert t[-1] == 4.0


def _exact_pattern(i: int) -> np.ndarray:
    """_pattern in black and white, which every format stores exactly."""
    return np.where(_pattern(i) > 128, 255, 0).astype(np.uint8)


def _write_animation(path, frames, durations_cs, fmt):
    """An animated GIF or APNG whose frame i lasts durations_cs[i] hundredths of a second."""
    container = av.open(str(path), "w", format=fmt)
    stream = container.add_stream(fmt, rate=100)
    stream.width, stream.height = W, H
    stream.pix_fmt = "pal8" if fmt == "gif" else "rgb24"
    # GIF: a two-colour palette (ARGB) so that black and white are stored exactly.
    palette = np.zeros((256, 4), np.uint8)
    palette[:, 0], palette[1, 1:] = 255, 255
    stream.time_base = Fraction(1, 100)
    starts = np.concatenate([[0], np.cumsum(durations_cs)[:-1]]).astype(int)
    lasting = dict(zip(starts.tolist(), durations_cs))

    def mux(packets):
        for packet in packets:
            packet.duration = lasting[packet.pts]  # the muxers store it as the frame's delay
            container.mux(packet)

    for image, start in zip(frames, starts):
        if fmt == "gif":
            frame = av.VideoFrame.from_ndarray(((image[:, :, 0] > 128).astype(np.uint8), palette), format="pal8")
        else:
            frame = av.VideoFrame.from_ndarray(image[:, :, ::-1].copy(), format="rgb24")
        frame.pts, frame.time_base = int(start), Fraction(1, 100)
        mux(stream.encode(frame))
    mux(stream.encode(None))
    container.close()
    return path


@pytest.mark.parametrize("fmt, name", [("gif", "anim.gif"), ("apng", "anim.png")])
def test_animations_are_videos_with_their_frame_durations(tmp_path, fmt, name):
    durations = [10, 10, 30, 10, 50, 20, 10]  # variable, centiseconds
    images = [_exact_pattern(i) for i in range(len(durations))]
    path = _write_animation(tmp_path / name, images, durations, fmt)
    truth = np.concatenate([[0], np.cumsum(durations)[:-1]]) / 100
    info = probe_video(path)
    assert (info.n_frames, info.width, info.height, info.has_timestamps) == (7, W, H, True)
    if fmt == "gif":  # GIF stores the last frame's duration too
        assert info.duration_s == pytest.approx(sum(durations) / 100) and info.fps == pytest.approx(7 / 1.4)
    # The equivalent mp4 (same frames, same presentation times).
    mp4 = tmp_path / "same.mp4"
    _write_with_pts(mp4, truth * 1000)
    reference = list(iter_frames(mp4))
    for backend in ("pyav", "opencv"):
        frames, said = _times_and_warnings(path, backend=backend)
        assert said == []
        np.testing.assert_allclose([f.t_s for f in frames], truth, atol=1e-9)
        np.testing.assert_allclose([f.t_s for f in frames], [f.t_s for f in reference], atol=1e-9)
        assert _which_frames(frames) == _which_frames(reference) == list(range(7))
        for frame, image in zip(frames, images):
            np.testing.assert_array_equal(frame.image, image)  # the pixels as written


def test_a_one_frame_gif_is_a_still_image(tmp_path):
    path = _write_animation(tmp_path / "still.gif", [_exact_pattern(3)], [10], "gif")
    with pytest.raises(VideoError, match="still image"):
        probe_video(path)


@pytest.fixture
def image_folder(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(12):  # img_2 must come before img_10: natural order
        cv2.imwrite(str(folder / f"img_{i + 1}.png"), _exact_pattern(i))
    (folder / "notes.txt").write_text("not an image")
    return folder


@pytest.mark.parametrize("spec", ["frames", "frames/img_*.png"])
def test_image_sequences_are_videos_that_need_fps(tmp_path, image_folder, spec):
    path = tmp_path / spec
    info = probe_video(path)
    assert (info.n_frames, info.width, info.height, info.timing) == (12, W, H, "fps required")
    with pytest.raises(InputError, match=r"no frame rate: give `fps`") as error:
        iter_frames(path)
    assert "\n" not in str(error.value)
    mp4 = write_video(tmp_path / "same.mp4", (_exact_pattern(i) for i in range(12)), fps=20)
    reference = list(iter_frames(mp4))
    for lazy in (False, True):
        frames, said = _times_and_warnings(path, fps=20, lazy=lazy)
        assert said == []
        np.testing.assert_allclose([f.t_s for f in frames], [f.t_s for f in reference], atol=1e-9)
        assert _which_frames([np.asarray(f.image) for f in frames]) == _which_frames(reference) == list(range(12))
        for i, frame in enumerate(frames):
            np.testing.assert_array_equal(np.asarray(frame.image), _exact_pattern(i))
    assert _which_frames([read_frame(path, 10)]) == [10]  # a look at one frame needs no rate
    assert _which_frames(read_frames(path, 2)) == [0, 1]


def test_image_sequence_errors(tmp_path, image_folder):
    from wormtrack.video import is_video_source, source_sha256

    assert is_video_source(image_folder) and is_video_source(tmp_path / "frames/img_*.png")
    assert not is_video_source(tmp_path / "frames/none_*.png")
    with pytest.raises(VideoError, match="no files match"):
        probe_video(tmp_path / "frames/none_*.png")
    with pytest.raises(VideoError, match="not images"):
        probe_video(tmp_path / "frames/*")
    before = source_sha256(image_folder)
    cv2.imwrite(str(image_folder / "img_13.png"), np.zeros((H // 2, W, 3), np.uint8))
    assert source_sha256(image_folder) != before
    with pytest.raises(VideoError, match="img_13.png is 64x24.*same size"):
        list(iter_frames(image_folder, fps=10))


def _encode(path, frames, *, rate=10, fmt=None, codec="libx264", pix_fmt="yuv420p", rotation_deg=0, hflip=False):
    """Encode BGR frames with PyAV (frame i stamped i / rate), optionally with a display matrix."""
    container = av.open(str(path), "w", format=fmt)
    stream = container.add_stream(codec, rate=rate, options={"x264-params": "threads=1"} if codec == "libx264" else {})
    stream.width, stream.height, stream.pix_fmt = frames[0].shape[1], frames[0].shape[0], pix_fmt
    if rotation_deg or hflip:
        stream.set_display_rotation(rotation_deg, hflip=hflip)
    for i, image in enumerate(frames):
        frame = av.VideoFrame.from_ndarray(image, format="bgr24")
        frame.pts = i
        container.mux(stream.encode(frame))
    container.mux(stream.encode(None))
    container.close()
    return path


@pytest.mark.parametrize(
    "rotation, hflip, upright",
    [
        (90, False, lambda a: np.rot90(a, 1)),  # counter-clockwise, as FFmpeg counts
        (-90, False, lambda a: np.rot90(a, -1)),
        (180, False, lambda a: np.rot90(a, 2)),
        (0, True, lambda a: a[:, ::-1]),
    ],
    ids=["90", "270", "180", "mirror"],
)
def test_display_matrix_gives_every_reader_the_same_upright_frames(tmp_path, rotation, hflip, upright):
    rng = np.random.default_rng(1)
    stored = [cv2.GaussianBlur(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), (5, 5), 1.5) for _ in range(4)]
    stored[0][:8, :16] = (0, 0, 255)  # a red corner: the top left of the stored frame
    plain = _encode(tmp_path / "plain.mp4", stored)
    turned = _encode(tmp_path / "turned.mp4", stored, rotation_deg=rotation, hflip=hflip)
    info = probe_video(turned)
    assert (info.rotation_deg, info.mirrored) == (rotation % 360, hflip)
    assert (info.width, info.height) == ((48, 64) if rotation % 180 else (64, 48))
    # The same H.264 stream (the matrix is container metadata): exact comparisons.
    truth = [np.ascontiguousarray(upright(f.image)) for f in iter_frames(plain, backend="pyav")]
    for backend in ("pyav", "opencv"):
        frames = [f.image for f in iter_frames(turned, backend=backend)]
        assert len(frames) == 4
        for frame, expected in zip(frames, truth):
            assert frame.shape == (info.height, info.width, 3)
            np.testing.assert_array_equal(frame, expected)
    # Lazy frames turn their 4:2:0 planes: the upright image, windows included.
    lazy_truth = [np.ascontiguousarray(upright(f.image.bgr())) for f in iter_frames(plain, backend="pyav", lazy=True)]
    for frame, expected in zip(iter_frames(turned, backend="pyav", lazy=True), lazy_truth):
        image = frame.image
        assert image.shape == (info.height, info.width, 3)
        np.testing.assert_array_equal(image.bgr(), expected)
        np.testing.assert_array_equal(image.bgr((3, 5, 17, 9)), expected[5:14, 3:20])
        assert np.abs(image.bgr().astype(int) - truth[frame.index]).max() <= 4
    np.testing.assert_array_equal(read_frame(turned, 0), truth[0])
    np.testing.assert_array_equal(read_frames(turned, 1, backend="pyav")[0], truth[0])
    # And it is FFmpeg's sense of the matrix: OpenCV's own auto-rotation agrees (it ignores mirrors).
    if not hflip:
        capture = cv2.VideoCapture(str(turned))
        ok, image = capture.read()
        capture.release()
        assert ok and np.array_equal(image, truth[0])


@pytest.mark.parametrize(
    "name, fmt, codec, pix_fmt, rate, said",
    [
        # x264 writes its rate into the stream header (VUI): stated, but not a timestamp.
        ("raw.h264", "h264", "libx264", "yuv420p", 30, "frame rate 30 fps taken from the H264 stream header"),
        # Motion JPEG states none: FFmpeg's demuxer stamps frames at its default guess.
        ("raw.mjpeg", "mjpeg", "mjpeg", "yuvj420p", 25, "frame rate guessed as 25 fps (no timestamps in the file); give `fps`"),
    ],
)
def test_raw_streams_say_their_rate_is_not_measured(tmp_path, name, fmt, codec, pix_fmt, rate, said):
    path = _encode(tmp_path / name, [_pattern(i) for i in range(12)], rate=30, fmt=fmt, codec=codec, pix_fmt=pix_fmt)
    info = probe_video(path)
    assert not info.has_timestamps and info.fps == rate and info.n_frames == 12
    for backend in ("pyav", "opencv"):
        frames, warned = _times_and_warnings(path, backend=backend)
        assert len(warned) == 1 and said in warned[0] and "`fps`" in warned[0]
        np.testing.assert_allclose([f.t_s for f in frames], np.arange(12) / rate)
        assert _which_frames(frames) == list(range(12))
    frames, warned = _times_and_warnings(path, fps=30)
    assert warned == []
    # Readers that return images without times have nothing to say about them.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _which_frames(read_frames(path, 20)) == list(range(12)) and _which_frames([read_frame(path, 4)]) == [4]


def _block_frames(n: int) -> tuple[list[np.ndarray], np.ndarray]:
    """A yellow 20x12 block on grey moving 3 px a frame; its centres (x, y) are the truth."""
    frames, centres = [], []
    for i in range(n):
        image = np.full((96, 160, 3), 128, np.uint8)
        x0, y0 = 20 + 3 * i, 40
        image[y0 : y0 + 12, x0 : x0 + 20] = (0, 255, 255)
        frames.append(image)
        centres.append((x0 + 9.5, y0 + 5.5))
    return frames, np.array(centres)


def test_commands_track_image_folders_and_gifs_like_the_mp4(tmp_path, capsys):
    from wormtrack.cli import main
    from wormtrack.track import TrackConfig, track_targets

    frames, centres = _block_frames(16)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, image in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i}.png"), image)
    gif = tmp_path / "clip.gif"
    container = av.open(str(gif), "w", format="gif")
    stream = container.add_stream("gif", rate=10)
    stream.width, stream.height, stream.pix_fmt = 160, 96, "pal8"
    palette = np.zeros((256, 4), np.uint8)
    palette[:, 0] = 255
    palette[1, 1:] = (128, 128, 128)
    palette[2, 1:] = (255, 255, 0)  # ARGB: yellow
    for i, image in enumerate(frames):
        frame = av.VideoFrame.from_ndarray((np.where(image[:, :, 0] == 0, 2, 1).astype(np.uint8), palette), format="pal8")
        frame.pts = i
        container.mux(stream.encode(frame))
    container.mux(stream.encode(None))
    container.close()
    mp4 = write_video(tmp_path / "clip.mp4", frames, fps=10)
    config = TrackConfig(n_targets=1, color="yellow", fps=None)
    reference = track_targets(mp4, config)
    for source, fps in ((folder, 10.0), (gif, None)):
        tracks = track_targets(source, TrackConfig(n_targets=1, color="yellow", fps=fps))
        np.testing.assert_allclose(tracks["t_s"], reference["t_s"], atol=1e-9)
        np.testing.assert_allclose(tracks[["x_px", "y_px"]].to_numpy(), centres, atol=0.05)
    assert np.abs(reference[["x_px", "y_px"]].to_numpy() - centres).max() < 0.3
    # Without a rate the command stops with one line.
    assert main(["track", str(folder), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["wormtrack: error: frames: a sequence of 16 images has no frame rate: give --fps"]
    assert main(["track", str(tmp_path / "frames/f*.png"), "--fps", "10", "--out", str(tmp_path / "out"), "--no-progress"]) == 0
