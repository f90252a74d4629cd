"""Hostile inputs and faults: every one gets a one-line error and a non-zero exit (or a
valid result), never a traceback, and never a half-written output folder."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wormtrack.cli import main
from wormtrack.errors import OutputError
from wormtrack.outputs import atomic_write, save_text, staged_output
from wormtrack.video import read_frames, write_video

from conftest import REPO_ROOT, SAMPLES


def _as_a_shell_starts_it() -> None:
    """Start the command with default signal handling and nothing blocked, as a shell does.

    A child inherits its parent's blocked signals and ignored ones; the test process's
    state (after hundreds of tests, thread pools and process pools) is not what a user's
    shell hands over, and a SIGINT blocked there would reach the command never.
    """
    signal.pthread_sigmask(signal.SIG_SETMASK, set())
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


@pytest.fixture(scope="module")
def short_clip(tmp_path_factory) -> Path:
    """Seven frames of a shipped sample: too short for any stride."""
    path = tmp_path_factory.mktemp("short") / "short7.mp4"
    write_video(path, read_frames(SAMPLES / "hdpe_forward.mp4", 7), fps=30)
    return path


def _one_line_error(capsys, code: int, expected: str) -> None:
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip() and "warning" not in line]
    assert code != 0
    assert "Traceback" not in captured.err
    assert lines and lines[0].startswith(("wormtrack: error:", "wormtrack ")), captured.err
    assert expected in captured.err, captured.err


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["simulate", "gait", "--every", "0"], "--every must be at least 1"),
        (["simulate", "gait", "--every", "-3"], "--every must be at least 1"),
        (["simulate", "gait", "--duration-s", "1e7"], "more than 2e+07"),
        (["simulate", "gait", "--duration-s", "inf"], "--duration-s must be finite"),
        (["simulate", "phase-sweep", "--n-phases", "0"], "--n-phases must be at least 1"),
        (["simulate", "gait", "--catch-sign-change", "maybe"], "expected true or false"),
        (["incline", "kinetic", "--force-n", "1e308", "--mass-kg", "1e-308", "--mu-s", "1"], "no finite mu_k"),
    ],
)
def test_bad_numbers_are_refused_before_anything_is_written(tmp_path, capsys, argv, expected):
    out = tmp_path / "out"
    code = main([*argv, "--out", str(out)])
    _one_line_error(capsys, code, expected)
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(
    "extra, expected",
    [
        (["--px-per-m", "1e-300"], "px_per_m 1e-300 is outside"),
        (["--px-per-m", "2500", "--fps", "1e7"], "fps 1e+07 is above"),
    ],
)
def test_scales_and_rates_that_can_only_be_wrong(short_clip, tmp_path, capsys, extra, expected):
    code = main(["analyze", str(short_clip), "--out", str(tmp_path / "o"), "--no-sidecar", *extra])
    _one_line_error(capsys, code, expected)


def test_a_sidecar_frame_rate_that_can_only_be_wrong(short_clip, tmp_path, capsys):
    import json
    import shutil

    video = tmp_path / "clip.mp4"
    shutil.copy(short_clip, video)
    video.with_suffix(".json").write_text(json.dumps({"fps": 1e9, "px_per_m": 2500}))
    started = time.perf_counter()
    code = main(["analyze", str(video), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, "fps 1e+09 is above")
    assert time.perf_counter() - started < 10  # refused, not 300 M samples allocated first


@pytest.mark.slow
def test_short_series_give_no_strides_not_a_crash(short_clip, tmp_path, capsys):
    for extra in ([], ["--start", "0", "--end", "0.2"], ["--fps", "240", "--end", "0.25"]):
        out = tmp_path / f"o{len(extra)}"
        assert main(["analyze", str(short_clip), "--px-per-m", "2500", "--out", str(out), "--no-sidecar", *extra]) == 0
        err = capsys.readouterr().err
        assert "no complete stride" in err and "Traceback" not in err
        assert (out / "trajectory.csv").is_file()


def test_report_reference_with_a_bad_direction(tmp_path, capsys):
    code = main(["report", str(SAMPLES / "manifest.csv"), "--out", str(tmp_path / "r"), "--reference", "marble:sideways"])
    _one_line_error(capsys, code, "direction must be forward, backward")
    assert not (tmp_path / "r").exists()


def test_fit_with_text_in_the_pressure_log(tmp_path, capsys):
    log = tmp_path / "pressures.csv"
    log.write_text("t_s,front_kpa,central_kpa,back_kpa\n0,a,b,c\n1,2,3,4\n")
    code = main(["fit", str(SAMPLES / "hdpe_forward_truth.csv"), "--inputs", str(log), "--out", str(tmp_path / "f")])
    _one_line_error(capsys, code, "not numeric")


def test_usage_errors_are_two_lines(capsys):
    assert main(["track", "clip.mp4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "required: --out" in err[0] and "--help" in err[1]


# -- output folders ---------------------------------------------------------------


@pytest.mark.parametrize("kind", ["file", "below a file", "name too long", "proc"])
def test_bad_output_folder_fails_before_the_work(short_clip, tmp_path, capsys, kind):
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    out = {
        "file": blocker,
        "below a file": blocker / "sub",
        "name too long": tmp_path / ("x" * 300),
        "proc": Path("/proc/wormtrack-out"),
    }[kind]
    started = time.perf_counter()
    code = main(["analyze", str(short_clip), "--px-per-m", "2500", "--out", str(out), "--no-sidecar"])
    _one_line_error(capsys, code, "wormtrack: error:")
    assert time.perf_counter() - started < 5.0  # refused up front, not after the analysis
    assert blocker.read_text() == "not a folder"


def test_a_full_disk_is_one_line(tmp_path):
    def fill(tmp: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match="No space left on device"):
        atomic_write(tmp_path / "table.csv", fill)
    assert list(tmp_path.iterdir()) == []


def test_staged_outputs_are_published_together_or_not_at_all(tmp_path):
    out = tmp_path / "run"
    with staged_output(out):
        save_text(out / "a.txt", "new a")
        save_text(out / "sub" / "b.txt", "new b")
        assert not (out / "a.txt").exists()  # nothing visible before the run succeeds
    assert (out / "a.txt").read_text() == "new a" and (out / "sub" / "b.txt").read_text() == "new b"

    (out / "mine.txt").write_text("the user's own file")
    with pytest.raises(RuntimeError):
        with staged_output(out):
            save_text(out / "a.txt", "newer a")
            raise RuntimeError("the analysis broke")
    assert (out / "a.txt").read_text() == "new a"  # the previous set, whole
    assert (out / "mine.txt").read_text() == "the user's own file"
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "mine.txt", "sub"]  # no staging folder left

    fresh = tmp_path / "never" / "made"
    with pytest.raises(RuntimeError):
        with staged_output(fresh):
            raise RuntimeError("failed at once")
    assert not (tmp_path / "never").exists()


def test_staging_leaves_an_excluded_cache_in_place(tmp_path):
    out = tmp_path / "report"
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out, exclude=("videos",)):
            save_text(out / "videos" / "one" / "cache.json", "{}")
            save_text(out / "table.csv", "half a report")
            raise KeyboardInterrupt
    assert (out / "videos" / "one" / "cache.json").exists()
    assert not (out / "table.csv").exists()


@pytest.mark.slow
def test_sigterm_during_a_rerun_leaves_the_previous_outputs(tmp_path):
    """SIGTERM is handled like Ctrl-C: exit 143, the earlier run's files as they were."""
    out = tmp_path / "out"
    video = SAMPLES / "hdpe_forward.mp4"
    command = [sys.executable, "-c", "import sys; from wormtrack.cli import main; sys.exit(main())",
               "analyze", str(video), "--out", str(out), "--no-progress"]
    # 3 s: the back casing, which holds through the first protrusion, has moved by then.
    assert main(["analyze", str(video), "--out", str(out), "--no-progress", "--end", "3"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, cwd=tmp_path,
                               env={**os.environ, "PYTHONPATH": str(REPO_ROOT)}, preexec_fn=_as_a_shell_starts_it)
    started = time.monotonic()
    while not list(out.glob(".wormtrack-staging-*")) and time.monotonic() - started < 60:
        time.sleep(0.05)  # start-up takes seconds on a loaded machine
    time.sleep(1.0)  # inside the tracking
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err.decode()
    assert b"Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [0.0, 1.5])
def test_ctrl_c_while_the_report_pool_starts(tmp_path, delay_s):
    """Ctrl-C as soon as the pool's first process exists (the fork server still
    importing), or while it runs: exit 130, one line, no traceback from any process."""
    command = [sys.executable, "-c", "import sys; from wormtrack.cli import main; sys.exit(main())",
               "report", str(SAMPLES / "manifest.csv"), "--out", str(tmp_path / "r"), "--jobs", "2", "--no-cache", "--quiet"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                               env={**os.environ, "PYTHONPATH": str(REPO_ROOT)}, preexec_fn=_as_a_shell_starts_it)
    children = Path(f"/proc/{process.pid}/task/{process.pid}/children")
    started = time.monotonic()
    while process.poll() is None and not children.read_text().split() and time.monotonic() - started < 60:
        time.sleep(0.01)
    time.sleep(delay_s)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err.decode()
    assert b"Traceback" not in err and err.decode().strip().endswith("not published")
    assert not (tmp_path / "r" / "report.html").exists()


def test_model_flags_say_what_they_set_and_json_says_how_it_was_made(capsys):
    import json

    from wormtrack.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["simulate", "gait", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--vs VS Half-width of the stick band of eq. (5), m/s" in text
    assert "--sa SA Actuator cross-section of eq. (1), m^2" in text
    assert main(["controllability", "--json", "--k", "250"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["provenance"]["settings"]["params"]["k"] == 250.0 and record["rank_with_friction"] == 4


def test_angle_log_with_text_is_refused(tmp_path):
    from wormtrack.errors import InputError
    from wormtrack.incline import load_angle_log

    log = tmp_path / "angle.csv"
    log.write_text("t_s,angle_deg\n0,0\n1,1.5\n2,n/a\n3,4.5\n")
    with pytest.raises(InputError, match=r"1 row\(s\) with a value that is not a number \(line 4\)"):
        load_angle_log(log)


@pytest.mark.slow
def test_portrait_video_with_vertical_travel_reads_forward(tmp_path):
    """A sample turned to portrait (travel up the image): forward, at the sample's speed
    (it was read backward, back and front swapped)."""
    import cv2

    from wormtrack.analyze import AnalysisConfig, analyze_video
    from wormtrack.video import iter_frames

    frames = [cv2.rotate(np.asarray(f.image), cv2.ROTATE_90_COUNTERCLOCKWISE)
              for f in iter_frames(SAMPLES / "hdpe_forward.mp4", end_s=7.0)]
    video = write_video(tmp_path / "portrait.mp4", frames, fps=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analysis = analyze_video(video, AnalysisConfig(px_per_m=2500, use_sidecar=False, progress=False))
    assert len(analysis.strides) >= 1 and (analysis.strides["direction"] == 1).all()
    truth = pd.read_csv(SAMPLES / "hdpe_forward_strides.csv")
    assert analysis.strides["speed_m_s"].mean() == pytest.approx(truth["speed_m_s"].iloc[:len(analysis.strides)].mean(), rel=0.02)
    assert abs(analysis.summary["axis"]["image_angle_deg"] - 90.0) < 2.0


@pytest.mark.slow
def test_output_piped_into_a_reader_that_stops(tmp_path):
    """`wormtrack mcap info --json FILE | head -1`: the reader closes the pipe early; no
    BrokenPipeError traceback, exit 141 as a shell pipeline would say."""
    recording = SAMPLES / "hdpe_forward_pressures.mcap"
    command = [sys.executable, "-c", "import sys; from wormtrack.cli import main; sys.exit(main())",
               "mcap", "info", str(recording), "--json", "--scan"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    process.stdout.close()  # the reader is gone before anything is written (head after its first line)
    err = process.stderr.read()
    process.stderr.close()
    assert process.wait(timeout=60) == 141
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()
