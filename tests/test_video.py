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

from wormtrack.errors import InputError, VideoError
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
    with pytest.warns(UserWarning, match=r"cut\.mp4: the video broke off after \d+ frames") as record:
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
