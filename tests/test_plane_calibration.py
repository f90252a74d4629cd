"""Plane calibration on renders of an oblique camera (marker, checkerboard, lens), and one
scale rule through every command."""

from __future__ import annotations

import json
import warnings

import cv2
import numpy as np
import pandas as pd
import pytest

import wormtrack.plane as plane
from planar_scene import board_corners_m, camera_homography, render_plane_crawl, render_plane_still, truth_lengths_over
from wormtrack.analyze import AnalysisConfig, analyze_video
from wormtrack.calibrate import Calibration, ScaleSources, choose_scale, resolve_calibration, square_scale_along
from wormtrack.cli import main

SIZE = (480, 360)
BOARD = (7, 3, 0.02)  # inner corners of 8 x 4 squares of 20 mm, on the board beside the robot's path
OBLIQUE = {"f_px": 520.0, "distance_m": 0.42, "tilt_deg": 50.0, "roll_deg": 8.0, "yaw_deg": 10.0}
LENS_K = np.array([[520.0, 0.0, 239.5], [0.0, 520.0, 179.5], [0.0, 0.0, 1.0]])
LENS_DIST = np.array([-0.25, 0.08, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def oblique(tmp_path_factory):
    """The robot crawling on a board seen 50 deg off its normal, rolled 8 deg and yawed 10 deg,
    a 40 mm marker and a checkerboard lying on the board (76 frames, 480x360)."""
    folder = tmp_path_factory.mktemp("oblique")
    h = camera_homography(SIZE, **OBLIQUE)
    return render_plane_crawl(folder / "oblique.mp4", h, SIZE, fps=10.0, board=BOARD)


def _true_scale_along(h: np.ndarray, u: float) -> float:
    """Image pixels per metre along the travel axis at board position u (on the robot's line)."""
    a, b = (h @ np.array([u, 0.0, 1.0]), h @ np.array([u + 1e-4, 0.0, 1.0]))
    return float(np.hypot(*(b[:2] / b[2] - a[:2] / a[2])) / 1e-4)


def _errors(analysis, truth: pd.DataFrame) -> dict[str, float]:
    merged = analysis.trajectory.merge(truth, on="frame", suffixes=("", "_true"))
    out = {}
    for which in ("back", "front"):
        seen = merged[f"{which}_ok"] == 1
        assert seen.mean() > 0.95
        error = (merged[f"{which}_x_m"] - merged[f"{which}_x_m_true"])[seen]
        out[which] = float(np.sqrt(np.mean(error ** 2)))
    return out


def _quiet_analysis(video, config):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        analysis = analyze_video(video, config)
    return analysis, [str(w.message) for w in caught]


@pytest.mark.slow
def test_oblique_marker_gives_the_scale_along_the_travel_axis(oblique):
    analysis, notes = _quiet_analysis(oblique.video, AnalysisConfig(marker_mm=40.0))
    scale = analysis.summary["calibration"]["scale"]
    # The truth where the scale is reported: at the tracked casings' mean position.
    reference = np.linalg.inv(oblique.plane_to_px) @ np.r_[scale["reference_px"], 1.0]
    true_along = _true_scale_along(oblique.plane_to_px, reference[0] / reference[2])
    # Seen obliquely: the plane's scale across the travel axis is a third below the one along it.
    assert scale["px_per_m_across_axis"] < 0.75 * scale["px_per_m_along_axis"]
    assert analysis.calibration.details["perspective_significant"]
    assert scale["px_per_m_along_axis"] == pytest.approx(true_along, rel=0.01)
    errors = _errors(analysis, oblique.truth)
    # 4 corners of a 56 px marker extrapolated 250 px put the far casing 0.86 mm off; the
    # casings' constant length fixes the perspective along their line (0.09 / 0.33 mm with
    # the outer lines' corners, 0.07 / 0.27 mm with the pattern's edges too). What is left
    # is the scale's level at the robot's line, extrapolated across from the marker: the
    # corners' 0.03-0.05 px errors.
    record = analysis.summary["calibration"]["perspective"]["refined"]
    assert record["applied"] and abs(np.mean(record["trend_after_per_100px"])) < 0.1 * abs(np.mean(record["trend_before_per_100px"]))
    assert errors["back"] <= 0.15e-3 and errors["front"] <= 0.3e-3, errors
    lengths = analysis.strides["length_m"].to_numpy()
    assert len(lengths) == len(oblique.strides)
    np.testing.assert_allclose(lengths, oblique.strides["length_m"], rtol=0.02)
    assert analysis.summary["tracking"]["casing_length_mm"] == pytest.approx(32.0, rel=0.02)
    assert not any("gives" in n for n in notes)


@pytest.mark.slow
def test_oblique_marker_elsewhere(tmp_path_factory):
    """Another camera pose and the marker on the other side of the path, near its far end
    (a set-up the refinement was not tuned on): both casings within 0.3 mm."""
    folder = tmp_path_factory.mktemp("pose2")
    h = camera_homography(SIZE, f_px=560.0, distance_m=0.45, tilt_deg=40.0, roll_deg=-6.0, yaw_deg=-8.0)
    clip = render_plane_crawl(folder / "pose2.mp4", h, SIZE, fps=10.0, marker_at=(0.16, 0.05), seed=11)
    analysis, _ = _quiet_analysis(clip.video, AnalysisConfig(marker_mm=40.0))
    errors = _errors(analysis, clip.truth)
    assert max(errors.values()) <= 0.3e-3, errors  # measured 0.04 / 0.16 mm (0.03 / 0.13 with the pattern's edges)
    np.testing.assert_allclose(analysis.strides["length_m"], clip.strides["length_m"], rtol=0.02)


@pytest.mark.slow
def test_checkerboard_maps_the_whole_field(oblique):
    cal = Calibration.from_board(oblique.video, BOARD[:2], BOARD[2], max_frames=4)
    assert cal.method == "board" and cal.details["residual_px"] < 0.25
    # Every inner corner back where it is on the plane (up to the board's own origin and axes).
    truth = board_corners_m(BOARD)
    got = np.column_stack(cal.to_metres(*np.asarray(cal.details["corners_px"]).T))
    d_true = np.hypot(*(truth - truth[0]).T)
    d_got = np.hypot(*(got - got[0]).T)
    np.testing.assert_allclose(d_got, d_true, atol=2.5e-4)  # single corners: 0.1-0.3 px off on this small render
    # The scale along the robot's line, far from the board's centre.
    for u in (0.0, 0.2):
        p = oblique.plane_to_px @ np.array([u, 0.0, 1.0])
        direction = (oblique.plane_to_px @ np.array([u + 1e-3, 0.0, 1.0]))
        direction = direction[:2] / direction[2] - p[:2] / p[2]
        assert cal.px_per_m_along(p[:2] / p[2], direction) == pytest.approx(_true_scale_along(oblique.plane_to_px, u), rel=1e-2)
    analysis, _ = _quiet_analysis(oblique.video, AnalysisConfig(board="7x3", square_mm=20.0))
    assert analysis.summary["calibration"]["source"] == "given checkerboard"
    assert analysis.summary["calibration"]["perspective"]["applied"] is False
    errors = _errors(analysis, oblique.truth)
    assert max(errors.values()) <= 0.3e-3, errors
    assert len(analysis.strides) == len(oblique.strides)
    np.testing.assert_allclose(analysis.strides["length_m"], truth_lengths_over(oblique.truth, analysis.strides), rtol=0.01)


@pytest.mark.slow
def test_one_scale_rule_through_every_command(oblique, tmp_path):
    """Every kind of scale in the sidecar: analyze, report, track and incline use the same calibration."""
    video = tmp_path / "run.mp4"
    video.write_bytes(oblique.video.read_bytes())
    true_along = _true_scale_along(oblique.plane_to_px, 0.06)
    sidecar = {"px_per_m": round(true_along * 1.1, 1), "marker": {"side_mm": 40.0},
               "checkerboard": {"pattern": "7x3", "square_mm": 20.0}, "casing_length_mm": 32.0, "front_side": "right"}
    video.with_suffix(".json").write_text(json.dumps(sidecar))
    assert choose_scale(None, ScaleSources.from_sidecar(sidecar)).order == ("board", "px_per_m", "marker", "casing_length")

    assert main(["analyze", str(video), "--out", str(tmp_path / "analyze"), "--no-progress"]) == 0
    analyzed = json.loads((tmp_path / "analyze" / "summary.json").read_text())
    plane = np.asarray(analyzed["calibration"]["homography_px_to_m"])
    assert analyzed["calibration"]["source"] == "sidecar checkerboard"
    # The px/m 10 % off is cross-checked and flagged; the marker agrees.
    checks = {c["source"]: c for c in analyzed["calibration"]["scale"]["cross_checks"]}
    assert checks["px_per_m"]["relative_difference"] > 0.05  # 10 % at u = 6 cm, less where the robot is on average
    assert abs(checks["marker"]["relative_difference"]) < 0.02
    assert any("px/m gives" in w and "from the 7x3 checkerboard" in w for w in analyzed["warnings"])

    manifest = tmp_path / "manifest.csv"
    manifest.write_text("video,surface\nrun.mp4,HDPE\n")
    assert main(["report", str(manifest), "--out", str(tmp_path / "report"), "--jobs", "1"]) == 0
    reported = json.loads(next((tmp_path / "report").rglob("summary.json")).read_text())
    np.testing.assert_allclose(reported["calibration"]["homography_px_to_m"], plane, rtol=1e-12)

    assert main(["track", str(video), "--targets", "2", "--out", str(tmp_path / "track"), "--no-progress"]) == 0
    tracked = json.loads((tmp_path / "track" / "tracks.json").read_text())
    assert tracked["calibration"]["scale"]["source"] == "board"
    np.testing.assert_allclose(tracked["calibration"]["homography_px_to_m"], plane, rtol=1e-12)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the same px/m cross-check warning
        inclined = resolve_calibration(video)  # what `wormtrack incline` calls
    np.testing.assert_allclose(inclined.homography, plane, rtol=1e-12)
    # Flags win over the sidecar as a whole, the same everywhere.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        given = resolve_calibration(video, sources=ScaleSources(px_per_m=1500.0))
    assert given.method == "scale" and given.px_per_m == 1500.0


@pytest.mark.slow
def test_lens_model_restores_the_strides(tmp_path_factory, tmp_path):
    """The same crawl through a barrel lens: with --camera the strides are the pinhole render's to 0.4 %."""
    folder = tmp_path_factory.mktemp("lens")
    h = camera_homography(SIZE, f_px=520.0, distance_m=0.40, tilt_deg=20.0, roll_deg=4.0, yaw_deg=5.0)
    pinhole = render_plane_crawl(folder / "pinhole.mp4", h, SIZE, fps=10.0, board=BOARD, marker_mm=None)
    bent = render_plane_crawl(folder / "barrel.mp4", h, SIZE, fps=10.0, board=BOARD, marker_mm=None, lens=(LENS_K, LENS_DIST))
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps({"model": "standard", "image_size": list(SIZE), "camera_matrix": LENS_K.tolist(),
                                  "distortion": LENS_DIST.tolist()}))
    config = AnalysisConfig(board="7x3", square_mm=20.0)
    reference, _ = _quiet_analysis(pinhole.video, config)
    corrected, _ = _quiet_analysis(bent.video, AnalysisConfig(board="7x3", square_mm=20.0, camera=camera))
    raw, _ = _quiet_analysis(bent.video, config)
    assert len(corrected.strides) == len(reference.strides) == len(bent.strides)
    # The pinhole render, analysed the same way, is the lens-free truth of what is measured:
    # its strides are read from rest levels, which the front casing's drag back as the
    # central actuator finishes emptying blurs by ~0.15 mm at 10 fps (0.3 % here).
    np.testing.assert_allclose(corrected.strides["length_m"], reference.strides["length_m"], rtol=4e-3)
    truth = truth_lengths_over(bent.truth, corrected.strides)
    np.testing.assert_allclose(corrected.strides["length_m"], truth, rtol=1e-2)
    assert max(_errors(corrected, bent.truth).values()) <= 0.3e-3
    assert corrected.summary["calibration"]["camera"]["distortion"][0] == pytest.approx(-0.25)
    # Without the lens model the board's corners fit one plane map less well, and the strides are off.
    assert raw.calibration.details["residual_px"] > 1.5 * corrected.calibration.details["residual_px"]
    raw_error = np.abs(raw.strides["length_m"].to_numpy() / reference.strides["length_m"].to_numpy() - 1).max()
    assert raw_error > 5e-3  # 0.3 % with the model


STILL_POSES = [dict(f_px=520.0, distance_m=0.42, tilt_deg=50.0, roll_deg=8.0, yaw_deg=10.0),
               dict(f_px=560.0, distance_m=0.45, tilt_deg=30.0, roll_deg=-6.0, yaw_deg=-8.0),
               dict(f_px=520.0, distance_m=0.40, tilt_deg=15.0, roll_deg=3.0, yaw_deg=4.0)]


def _outer_lines_only(image: np.ndarray) -> np.ndarray:
    """The corners from the outer edges' lines alone (what the marker calibration used before)."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    plane.detect_markers(image)  # builds the detector
    corners, ids, _ = plane._DETECTORS["DICT_4X4_50"].detectMarkers(grey)
    return plane._refine_corners(grey, np.asarray(corners[list(ids.ravel()).index(0)], float).reshape(4, 2), 6)


def _corner_rms(found: np.ndarray, true: np.ndarray) -> float:
    return float(np.sqrt(((found - true) ** 2).sum(axis=1).mean()))


def test_marker_corners_from_every_edge_of_its_pattern():
    """Oblique stills of 30 and 40 mm markers (sharp, or blurred and JPEG-compressed):
    the corners from the pattern's edges with the outer lines are nearer the truth than
    the outer lines alone (measured 0.026 -> 0.020 px rms, better in 11 of 12)."""
    lines, both = [], []
    for seed, pose in enumerate(STILL_POSES):
        for mm in (30.0, 40.0):
            for jpeg, blur in ((None, 0.7), (70, 1.5)):
                image, true = render_plane_still(camera_homography(SIZE, **pose), SIZE, marker_mm=mm, blur_px=blur,
                                                 jpeg_quality=jpeg, seed=seed)
                lines.append(_corner_rms(_outer_lines_only(image), true))
                both.append(_corner_rms(plane.detect_markers(image)[0], true))
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    assert rms(both) < 0.023 and rms(both) < 0.85 * rms(lines), (rms(both), rms(lines))
    assert np.mean(np.array(both) < np.array(lines)) >= 0.75


def test_marker_corners_with_something_on_its_margin():
    """A yellow piece across the white margin of one side: the edges next to it are left
    out of the pattern fit (measured 0.041 px against 0.035 clean; the outer lines 0.156)."""
    h = camera_homography(SIZE, **STILL_POSES[0])
    image, true = render_plane_still(h, SIZE, marker_mm=40.0, seed=0)
    clean = _corner_rms(plane.detect_markers(image)[0], true)
    bl, br = true[3], true[2]
    side = br - bl
    out = np.array([-side[1], side[0]]) / np.hypot(*side)
    out = out if out @ (bl - true[0]) > 0 else -out
    cell = np.hypot(*side) / 6
    piece = np.array([bl + 0.1 * side + 0.3 * cell * out, bl + 0.4 * side + 0.3 * cell * out,
                      bl + 0.4 * side + 1.5 * cell * out, bl + 0.1 * side + 1.5 * cell * out])
    cv2.fillPoly(image, [np.round(piece * 16).astype(np.int32)], (20, 196, 238), lineType=cv2.LINE_AA, shift=4)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    lines = _outer_lines_only(image)
    pattern = plane._fit_marker_pattern(grey, lines, plane._pattern_edges("DICT_4X4_50", 0))
    assert _corner_rms(pattern, true) < clean + 0.015
    assert _corner_rms(plane.detect_markers(image)[0], true) < _corner_rms(lines, true)


def test_square_scale_along():
    # A 40 mm square seen foreshortened by half across, rotated 30 deg.
    a = np.radians(30)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * 0.04
    corners = (square * [2500.0, 1250.0]) @ rot.T + [100.0, 80.0]
    along = rot @ [1.0, 0.0]
    assert square_scale_along(corners, 0.04, along) == pytest.approx(2500.0)
    assert square_scale_along(corners, 0.04, rot @ [0.0, 1.0]) == pytest.approx(1250.0)
    mean_of_sides = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T))) / 0.04
    assert mean_of_sides == pytest.approx(1875.0)
