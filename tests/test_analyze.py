"""End-to-end robot analysis on short rendered clips with exact ground truth."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wormtrack.analyze import TRAJECTORY_COLUMNS, AnalysisConfig, analyze_video, load_sidecar
from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.strides import STRIDE_COLUMNS

SIZE = (512, 288)
PX_PER_M = 1200.0
DURATION_S = 7.5  # two complete strides, ending mid-stride (see tests/test_strides.py)


def _render(folder: Path, name: str, *, direction: str = "forward", front_side: str = "right", camera=None, render=None) -> Path:
    from wormtrack.synth import CameraConfig, RenderConfig, render_experiment, simulate_crawl

    experiment = simulate_crawl("hdpe", direction, DURATION_S, front_side=front_side)
    camera = CameraConfig(size=SIZE, px_per_m=PX_PER_M, **(camera or {}))
    render = RenderConfig(**{"preset": "veryfast", **(render or {})})
    return render_experiment(folder / f"{name}.mp4", experiment, camera, render, progress=False).video


@pytest.fixture(scope="session")
def clips(tmp_path_factory) -> dict[str, Path]:
    """Three renders: clean; noisy, blurred, flickering, rolled, compressed and crossed by a hand; mirrored backward."""
    folder = tmp_path_factory.mktemp("clips")
    return {
        "clean": _render(folder, "clean"),
        # The hand crosses (1.5-2.5 s) while each casing it hides rests: the back before the
        # contraction, the front once anchored (a stroke of the samples' gait lasts ~1.5 s).
        "hard": _render(
            folder, "hard", camera={"roll_deg": 4.0},
            render={"noise_sigma": 3.0, "blur": 0.6, "blur_samples": 3, "flicker": 0.03, "occlusion_s": (1.5, 2.5), "crf": 24, "seed": 3},
        ),
        "backward": _render(folder, "backward", direction="backward", front_side="left"),
    }


@pytest.fixture(scope="session")
def perspective_clip(tmp_path_factory) -> Path:
    """The shipped hard sample's camera, smaller: yawed 6 deg, rolled 4 deg, with its noise,
    blur, flicker and compression (no hand), 640x360 at 2000 px/m (casings 64 px long)."""
    from wormtrack.synth import CameraConfig, RenderConfig, render_experiment, simulate_crawl

    experiment = simulate_crawl("hdpe", "forward", DURATION_S)
    camera = CameraConfig(size=(640, 360), px_per_m=2000.0, roll_deg=4.0, perspective_deg=6.0)
    render = RenderConfig(noise_sigma=3.0, blur=0.6, blur_samples=3, flicker=0.03, crf=24, seed=5, preset="veryfast")
    folder = tmp_path_factory.mktemp("perspective")
    return render_experiment(folder / "perspective.mp4", experiment, camera, render, progress=False).video


@pytest.fixture(scope="session")
def analyses(clips) -> dict[str, object]:
    return {name: analyze_video(path) for name, path in clips.items()}


def truth_of(video: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    stem = video.with_suffix("")
    return pd.read_csv(f"{stem}_truth.csv"), pd.read_csv(f"{stem}_strides.csv")


def displacement_errors(analysis, truth: pd.DataFrame) -> dict[str, tuple[float, float]]:
    """Per casing: RMSE (m) over frames seen and not occluded, and the fraction of unoccluded frames seen."""
    out = {}
    merged = analysis.trajectory.merge(truth, on="frame", suffixes=("", "_true"))
    for which in ("back", "front"):
        unoccluded = merged[f"{which}_occluded"] == 0
        seen = merged[f"{which}_ok"] == 1
        error = (merged[f"{which}_x_m"] - merged[f"{which}_x_m_true"])[seen & unoccluded]
        out[which] = (float(np.sqrt(np.mean(error ** 2))), float(seen[unoccluded].mean()))
    return out


def assert_strides_match(found: pd.DataFrame, truth: pd.DataFrame, fps: float = 30.0) -> None:
    assert list(found.columns) == list(STRIDE_COLUMNS)
    assert len(found) == len(truth)
    assert list(found["direction"]) == list(truth["direction"])
    assert found["length_m"].mean() == pytest.approx(truth["length_m"].mean(), rel=0.02)
    assert abs(found["period_s"].mean() - truth["period_s"].mean()) < 1.0 / fps
    assert np.all(np.abs(found["period_s"] - truth["period_s"].to_numpy()) < 1.0 / fps)


@pytest.mark.slow
@pytest.mark.parametrize("name, limit_m", [("clean", 0.1e-3), ("hard", 0.3e-3), ("backward", 0.1e-3)])
def test_displacements_and_strides_match_truth(analyses, clips, name, limit_m):
    analysis = analyses[name]
    truth, strides = truth_of(clips[name])
    for which, (rmse, seen) in displacement_errors(analysis, truth).items():
        assert rmse <= limit_m, (which, rmse)
        assert seen >= 0.99, (which, seen)
    assert_strides_match(analysis.strides, strides)


def _true_line_scale(video: Path, axis, s0_px: float) -> tuple[float, float]:
    """From the renderer's scene homography (ground truth, never used by the analysis): the
    projective coefficient c (1/px) of the casings' line along ``axis`` at ``s0_px`` and the
    scale there (px/m along the line)."""
    sidecar = json.loads(video.with_suffix(".json").read_text())
    h = np.array(sidecar["camera"]["homography_m_to_px"])
    geometry = sidecar["geometry"]
    height = (geometry["casing_height_mm"] / 2 + geometry["anchor_lift_mm"] / 2) / 1000.0
    u = np.linspace(-0.3, 0.3, 6001)  # scene X along the board (level, facing right)
    p = np.column_stack([u, np.full_like(u, height), np.ones_like(u)]) @ h.T
    s = (p[:, :2] / p[:, 2:]) @ np.asarray(axis)
    scale = np.gradient(s, u)  # px per metre along the line
    # The local scale goes as (1 + c t)^2: its square root is a straight line in t.
    near = np.abs(s - s0_px) < 150
    slope, root0 = np.polyfit(s[near] - s0_px, np.sqrt(scale[near]), 1)
    return slope / root0, root0 ** 2


@pytest.mark.slow
def test_perspective_is_corrected_from_the_casings(perspective_clip):
    truth, strides = truth_of(perspective_clip)
    analysis = analyze_video(perspective_clip)
    for which, (rmse, seen) in displacement_errors(analysis, truth).items():
        assert rmse <= 0.3e-3, (which, rmse)
        assert seen >= 0.99, (which, seen)
    assert_strides_match(analysis.strides, strides)
    record = analysis.summary["calibration"]["perspective"]
    assert record["applied"] and record["significant"]
    # Every guard passed, with its figures recorded: rigid casings of one length.
    checks = record["checks"]
    assert checks["failed"] == [] and "rigid bodies" in record["reason"]
    assert checks["residual_px"] <= checks["residual_limit_px"] and checks["casing_mismatch"] < 0.005
    assert analysis.summary["axis"]["check"]["disagreement_deg"] < 1.0
    assert analysis.summary["axis"]["check"]["used"] == "acquisition"
    assert analysis.calibration.method == "line"
    assert analysis.calibration.details["scale_source"] == "casing length"  # the sidecar's casing_length_mm
    assert record["base"]["method"] == "scale"
    fit = record["fit"]
    c_true, px_per_m_true = _true_line_scale(perspective_clip, fit["axis"], fit["s0_px"])
    assert fit["c_per_px"] == pytest.approx(c_true, rel=0.05)
    assert analysis.calibration.px_per_m == pytest.approx(px_per_m_true, rel=0.004)
    assert analysis.summary["tracking"]["casing_length_mm"] == pytest.approx(32.0, abs=0.1)
    # The uncorrected view: the stated 2000 px/m holds only before perspective.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        flat = analyze_video(perspective_clip, AnalysisConfig(perspective="off", px_per_m=2000.0))
    # ... and says so: the casings, measured on that plane, are not their known 32 mm.
    assert any("the casings measure" in str(w.message) and "not the 32 mm known" in str(w.message) for w in caught)
    assert flat.calibration.method == "scale"
    assert max(r for r, _ in displacement_errors(flat, truth).values()) > 1e-3
    # A marker given instead: the casing length still sets the scale under perspective.
    by_marker = analyze_video(perspective_clip, AnalysisConfig(marker_mm=30.0))
    assert by_marker.summary["calibration"]["perspective"]["base"]["method"] == "marker"
    assert max(r for r, _ in displacement_errors(by_marker, truth).values()) <= 0.3e-3


@pytest.mark.slow
def test_trajectory_never_invents_values(analyses, clips):
    analysis = analyses["hard"]
    traj = analysis.trajectory
    assert list(traj.columns[: len(TRAJECTORY_COLUMNS)]) == list(TRAJECTORY_COLUMNS)
    truth, _ = truth_of(clips["hard"])
    for which in ("back", "front"):
        unseen = traj[f"{which}_ok"] == 0
        assert traj.loc[unseen, f"{which}_x_m"].isna().all()
        assert traj.loc[~unseen, f"{which}_x_m"].notna().all()
        # The hand hides each casing for a few frames: those are reported unseen, not guessed.
        hidden = truth.loc[truth[f"{which}_occluded"] == 1, "frame"]
        assert unseen.sum() >= 1
        assert set(traj.loc[unseen, "frame"]) <= set(hidden)
    assert traj["cm_x_m"].isna().sum() == (traj["back_ok"].eq(0) | traj["front_ok"].eq(0)).sum()
    # A stride's length is the advance of the centre of mass, forward positive.
    assert np.all(analysis.strides["length_m"] > 0)


@pytest.mark.slow
def test_summary_records_settings_and_calibration(analyses, clips):
    summary = analyses["clean"].summary
    assert summary["calibration"]["method"] == "scale"
    assert summary["calibration"]["source"] == "sidecar scale"
    assert summary["calibration"]["px_per_m"] == PX_PER_M
    # The sidecar's marker and casing length, cross-checked, agree.
    checks = {c["source"]: c for c in summary["calibration"]["scale"]["cross_checks"]}
    assert abs(checks["marker"]["relative_difference"]) < 2e-3 and abs(checks["casing_length"]["relative_difference"]) < 5e-3
    assert summary["front_side"] == "right"
    assert summary["surface"] == "hdpe"
    assert summary["video"]["fps_used"] == 30.0
    assert abs(summary["axis"]["elevation_deg"]) < 0.5  # a level board and a level camera
    forward = summary["strides"]["forward"]
    assert forward["n_strides"] == len(analyses["clean"].strides)
    # The casing measures its true length (32 mm) through the sidecar's scale.
    assert summary["tracking"]["casing_length_mm"] == pytest.approx(32.0, abs=0.1)
    assert analyses["backward"].summary["front_side"] == "left"
    assert analyses["hard"].summary["axis"]["image_angle_deg"] == pytest.approx(4.0, abs=0.3)


@pytest.mark.slow
def test_scale_from_casing_length_and_marker(clips):
    video = clips["clean"]
    truth, _ = truth_of(video)
    by_length = analyze_video(video, AnalysisConfig(casing_length_mm=32.0))
    assert by_length.calibration.method == "length"
    assert by_length.calibration.px_per_m == pytest.approx(PX_PER_M, rel=3e-3)
    assert max(r for r, _ in displacement_errors(by_length, truth).values()) <= 0.2e-3
    by_marker = analyze_video(video, AnalysisConfig(marker_mm=30.0))
    # No perspective here: the marker's sides give a uniform scale, its own homography
    # (which extrapolates its corner errors across the frame) is only recorded.
    assert by_marker.calibration.method == "line"
    assert by_marker.calibration.details["scale_source"] == "marker sides"
    assert by_marker.calibration.details["c_per_px"] == 0.0
    assert by_marker.summary["calibration"]["perspective"]["base"]["method"] == "marker"
    assert by_marker.calibration.px_per_m == pytest.approx(PX_PER_M, rel=2e-3)
    assert max(r for r, _ in displacement_errors(by_marker, truth).values()) <= 0.1e-3


@pytest.mark.slow
def test_edges_and_incline(clips):
    video = clips["clean"]
    truth, _ = truth_of(video)
    centre = max(r for r, _ in displacement_errors(analyze_video(video), truth).values())
    left = analyze_video(video, AnalysisConfig(edge="left", incline_deg=7.5, px_per_m=PX_PER_M))
    # One edge (the paper's choice) is noisier than the mean of both edges.
    assert centre < max(r for r, _ in displacement_errors(left, truth).values()) <= 0.2e-3
    assert left.summary["incline_deg"] == 7.5 and left.summary["incline_source"] == "given"
    auto = analyze_video(video, AnalysisConfig(edge="centroid", incline_deg="auto"))
    assert auto.summary["incline_source"] == "detected"
    assert abs(auto.summary["incline_deg"]) < 0.5


@pytest.mark.slow
def test_cli_writes_every_output(clips, tmp_path, capsys):
    out = tmp_path / "report"
    code = main(["analyze", str(clips["clean"]), "--out", str(out), "--overlay", "--mcap", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    for name in ("trajectory.csv", "strides.csv", "summary.json", "trajectory.png", "overlay.mp4", "results.mcap"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["provenance"]["inputs"]["video"]["sha256"]
    assert summary["strides"]["forward"]["n_strides"] == 2
    assert summary["strides"]["forward"]["length_m_std"] is not None
    strides = pd.read_csv(out / "strides.csv")
    _, truth = truth_of(clips["clean"])
    assert_strides_match(strides, truth)
    from wormtrack.video import probe_video

    assert probe_video(out / "overlay.mp4").n_frames == probe_video(clips["clean"]).n_frames


@pytest.mark.slow
def test_cli_default_folder(clips, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["analyze", str(clips["backward"]), "--no-progress"]) == 0
    assert (tmp_path / "reports" / "backward" / "strides.csv").is_file()
    assert "backward: 2 strides" in capsys.readouterr().out


# ---------------------------------------------------------------------------------
# Bad input: one line on stderr, exit code 2


def _copy(video: Path, folder: Path, name: str, *, sidecar: str | None = "copy") -> Path:
    target = folder / f"{name}.mp4"
    shutil.copy(video, target)
    if sidecar == "copy":
        shutil.copy(video.with_suffix(".json"), target.with_suffix(".json"))
    elif sidecar is not None:
        target.with_suffix(".json").write_text(sidecar)
    return target


def _write(path: Path, frames: list[np.ndarray]) -> Path:
    from wormtrack.video import write_video

    return write_video(path, frames, 30.0)


def _fails(args: list[str], capsys, match: str) -> None:
    code = main([*args, "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("wormtrack: error:") and "\n" not in err, err
    assert match in err, err


def test_cli_missing_not_video_empty(tmp_path, capsys):
    _fails(["analyze", str(tmp_path / "nothing.mp4"), "--px-per-m", "1000"], capsys, "not found")
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n" * 50)
    _fails(["analyze", str(text), "--px-per-m", "1000"], capsys, "not a video")
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    _fails(["analyze", str(empty), "--px-per-m", "1000"], capsys, "empty")


@pytest.mark.slow
def test_cli_truncated_video(clips, tmp_path, capsys):
    broken = tmp_path / "cut.mp4"
    data = clips["clean"].read_bytes()
    broken.write_bytes(data[: len(data) // 2])  # the index (moov) of this mp4 sits at its end
    _fails(["analyze", str(broken), "--px-per-m", "1200", "--out", str(tmp_path / "out")], capsys, "truncated")


@pytest.mark.slow
def test_cli_video_breaking_midway_keeps_frames_read(clips, tmp_path, capsys):
    from wormtrack.video import iter_frames, write_video

    frames = [f.image for f in iter_frames(clips["clean"])]
    # The index first (faststart, write_video's default), so that a cut file still
    # announces all its frames.
    whole = write_video(tmp_path / "whole.mp4", frames, 30, crf=None, deterministic=False)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    out = tmp_path / "out"
    code = main(["analyze", str(cut), "--px-per-m", "1200", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "wormtrack: warning:" in err and "broke off" in err
    trajectory = pd.read_csv(out / "trajectory.csv")
    assert 0.4 * len(frames) < len(trajectory) < len(frames)
    assert json.loads((out / "summary.json").read_text())["tracking"]["complete"] is False


def test_cli_no_colour_and_one_casing(tmp_path, capsys):
    grey = np.full((120, 160, 3), 128, np.uint8)
    _write(tmp_path / "grey.mp4", [grey] * 10)
    _fails(["analyze", str(tmp_path / "grey.mp4"), "--px-per-m", "1000"], capsys, "no casing colour")
    one = grey.copy()
    one[50:80, 40:70] = (30, 200, 240)  # BGR yellow
    _write(tmp_path / "one.mp4", [one] * 10)
    _fails(["analyze", str(tmp_path / "one.mp4"), "--px-per-m", "1000"], capsys, "only one casing")


@pytest.mark.slow
def test_cli_sidecar_roi_scale(clips, tmp_path, capsys):
    broken = _copy(clips["clean"], tmp_path, "broken", sidecar="{ not json")
    _fails(["analyze", str(broken)], capsys, "unreadable sidecar")
    wrong = _copy(clips["clean"], tmp_path, "wrong", sidecar=json.dumps({"px_per_m": -3, "note": "unknown keys are fine"}))
    _fails(["analyze", str(wrong)], capsys, "px_per_m must be a positive number")
    bare = _copy(clips["clean"], tmp_path, "bare", sidecar=None)
    _fails(["analyze", str(bare)], capsys, "no scale")
    _fails(["analyze", str(clips["clean"]), "--roi", "400,100,200,100"], capsys, "outside")
    _fails(["analyze", str(clips["clean"]), "--roi", "1,2,3"], capsys, "ROI")
    assert main(["analyze", str(clips["clean"]), "--board", "4x7"]) == 2  # a checkerboard needs --square-mm
    capsys.readouterr()


@pytest.mark.slow
def test_sidecar_reading(clips, tmp_path):
    sidecar = load_sidecar(clips["clean"])
    assert sidecar["px_per_m"] == PX_PER_M and sidecar["front_side"] == "right" and sidecar["marker"]["side_mm"] == 30.0
    assert load_sidecar(tmp_path / "none.mp4") is None
    odd = tmp_path / "odd.mp4"
    odd.with_suffix(".json").write_text(json.dumps([1, 2]))
    with pytest.raises(InputError, match="JSON object"):
        load_sidecar(odd)
    # Several scales are allowed: the scale rule uses one and cross-checks the others.
    assert AnalysisConfig(px_per_m=1000.0, casing_length_mm=32.0).scale_sources().available() == ("px_per_m", "casing_length")
    with pytest.raises(InputError, match="square"):
        AnalysisConfig(board="4x7")
    with pytest.raises(InputError, match="front_side"):
        AnalysisConfig(front_side="up")


def _growing_front_casing(monkeypatch, growth_per_m: float) -> None:
    """Make the renderer's front casing longer the further it has moved forward (a body
    that changes shape as it goes, which mimics perspective in that casing alone)."""
    from wormtrack.synth import render as render_module

    original_parts = render_module.FrameRenderer._parts

    def parts(self, pose):
        out = original_parts(self, pose)
        u0, u1, h0, h1 = out["front"]
        out["front"] = (u0, u0 + (u1 - u0) * (1.0 + growth_per_m * pose.front_x_m), h0, h1)
        return out

    monkeypatch.setattr(render_module.FrameRenderer, "_parts", parts)


@pytest.mark.slow
def test_a_casing_that_changes_length_is_not_taken_for_perspective(tmp_path, monkeypatch):
    # The front casing grows by 1.5 % per cm it moves (about +10 % over the clip), the
    # back one stays rigid; the camera looks square at the robot.
    _growing_front_casing(monkeypatch, growth_per_m=1.5)
    video = _render(tmp_path, "growing")
    monkeypatch.undo()
    truth, _ = truth_of(video)
    with pytest.warns(UserWarning, match="perspective correction .* not applied, the sidecar scale is kept"):
        analysis = analyze_video(video)
    record = analysis.summary["calibration"]["perspective"]
    assert record["significant"] and not record["applied"]
    assert not record["checks"]["consistent"] and "different perspective" in record["reason"]
    assert analysis.calibration.method == "scale" and analysis.calibration.px_per_m == PX_PER_M
    # The rigid back casing is measured at the given scale, as on the clean render.
    back_rmse, back_seen = displacement_errors(analysis, truth)["back"]
    assert back_rmse <= 0.1e-3 and back_seen >= 0.99
    # Forced on, it is applied, but not silently.
    with pytest.warns(UserWarning, match=r"applied anyway \(perspective='on'\)"):
        forced = analyze_video(video, AnalysisConfig(perspective="on"))
    assert forced.summary["calibration"]["perspective"]["applied"]


@pytest.mark.slow
def test_travel_axis_is_checked_against_the_motion(analyses, clips):
    # The hard clip's camera is rolled by 4 degrees: axis and motion agree with it.
    for name in ("clean", "hard", "backward"):
        check = analyses[name].summary["axis"]["check"]
        assert check["motion_well_determined"] and not check["disagrees"], name
        assert check["disagreement_deg"] < 1.0, name
    hard = analyses["hard"].summary["axis"]["check"]
    assert hard["motion_angle_deg"] == pytest.approx(4.0, abs=0.5)


@pytest.mark.slow
def test_a_travel_axis_off_the_motion_is_replaced_by_it(clips, monkeypatch):
    # Acquisition fooled by 20 degrees (as by a robot whose two "casings" are not on
    # its line of motion): the motion sets the axis and the edges are measured again.
    import wormtrack.analyze as analyze_module

    placement_axis = analyze_module._placement_axis

    def rotated(acquisition):
        turn = np.radians(20.0)
        return np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]) @ placement_axis(acquisition)

    monkeypatch.setattr(analyze_module, "_placement_axis", rotated)
    with pytest.warns(UserWarning, match=r"disagrees with their motion .* by (19|20)\.\d deg"):
        analysis = analyze_video(clips["clean"])
    check = analysis.summary["axis"]["check"]
    assert check["disagrees"] and check["used"] == "motion"
    assert check["remeasured_disagreement_deg"] < 1.0
    assert analysis.summary["axis"]["image_angle_deg"] == pytest.approx(0.0, abs=0.5)
    truth, strides = truth_of(clips["clean"])
    for which, (rmse, seen) in displacement_errors(analysis, truth).items():
        assert rmse <= 0.1e-3 and seen >= 0.99, (which, rmse, seen)
    assert_strides_match(analysis.strides, strides)


@pytest.mark.slow
def test_real_soft_robot_gets_no_false_perspective(realdata):
    # GeckoBot (VDI 2018): one red-brown soft body with four feet, walking up the image.
    # Before acquisition and these guards, a whole robot and a leg were taken as the two
    # casings and a 71 % "perspective correction" was applied along 68 degrees. Now the
    # acquisition refuses (one moving object, not two casings); were anything analysed,
    # the body that changes shape must not be corrected.
    video = realdata / "geckobot" / "geckobot_vdi2018_lauf2_incl00.mp4"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            analysis = analyze_video(video, AnalysisConfig(fps=25.06, px_per_m=670.0, end_s=30.0))
    except InputError as error:
        assert "moving" in str(error) and "casing" in str(error)
        return
    record = analysis.summary["calibration"]["perspective"]
    assert not record["applied"]
    assert analysis.calibration.method == "scale" and analysis.calibration.px_per_m == 670.0
    assert abs(analysis.summary["axis"]["image_angle_deg"]) == pytest.approx(90.0, abs=5.0)  # up the image
