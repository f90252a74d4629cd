"""Lens distortion: OpenCV's camera model fitted to rendered checkerboard views through a known lens."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.lens import CameraModel, calibrate_camera, load_camera

SIZE = (480, 360)
K = np.array([[420.0, 0.0, 241.3], [0.0, 420.0, 178.6], [0.0, 0.0, 1.0]])
PATTERN = (8, 5)  # inner corners of a 9 x 6 board
SQUARE_M = 0.025


def _board_texture(px_per_square: int = 24) -> tuple[np.ndarray, np.ndarray]:
    cols, rows = PATTERN[0] + 1, PATTERN[1] + 1
    margin = px_per_square
    tex = np.full((rows * px_per_square + 2 * margin, cols * px_per_square + 2 * margin), 235, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                y, x = margin + r * px_per_square, margin + c * px_per_square
                tex[y:y + px_per_square, x:x + px_per_square] = 25
    # texture pixel centre (u, v) -> board metres, origin at the first inner corner
    s = SQUARE_M / px_per_square
    first = margin + px_per_square - 0.5
    to_board = np.array([[s, 0, -first * s], [0, s, -first * s], [0, 0, 1.0]])
    return tex, to_board


def _pose_homography(rvec, tvec) -> np.ndarray:
    """Board plane (m) -> ideal image (px) of a pinhole camera K at pose (rvec, tvec)."""
    r, _ = cv2.Rodrigues(np.asarray(rvec, float))
    return K @ np.column_stack([r[:, 0], r[:, 1], np.asarray(tvec, float)])


def _distorted_view(board_to_ideal: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The view through the lens: each distorted pixel shows what the ideal camera saw where it undistorts to."""
    tex, to_board = _board_texture()
    ideal = cv2.warpPerspective(tex, board_to_ideal @ to_board, SIZE, flags=cv2.INTER_AREA, borderValue=128)
    xs, ys = np.meshgrid(np.arange(SIZE[0], dtype=np.float64), np.arange(SIZE[1], dtype=np.float64))
    src = cv2.undistortPoints(np.column_stack([xs.ravel(), ys.ravel()]).reshape(-1, 1, 2), K, dist, P=K,
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-8)).reshape(SIZE[1], SIZE[0], 2)
    view = cv2.remap(ideal, src[..., 0].astype(np.float32), src[..., 1].astype(np.float32), cv2.INTER_LINEAR, borderValue=128)
    return cv2.cvtColor(view, cv2.COLOR_GRAY2BGR)


def _poses(n: int, rng) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    centre = np.array([(PATTERN[0] - 1) * SQUARE_M / 2, (PATTERN[1] - 1) * SQUARE_M / 2, 0.0])
    for i in range(n):
        rvec = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45), rng.uniform(-0.3, 0.3)])
        r, _ = cv2.Rodrigues(rvec)
        target = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.07, 0.07), rng.uniform(0.3, 0.36)])
        out.append((rvec, target - r @ centre))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("dist", [np.array([-0.28, 0.09, 0.0, 0.0, 0.0]), np.array([0.18, 0.05, 0.0, 0.0, 0.0])],
                         ids=["barrel", "pincushion"])
def test_calibration_undoes_known_distortion(dist, rng, tmp_path):
    poses = _poses(12, rng)
    views = [_distorted_view(_pose_homography(*p), dist) for p in poses]
    for i, view in enumerate(views):
        cv2.imwrite(str(tmp_path / f"view_{i:02d}.png"), view)
    out = tmp_path / "camera.json"
    assert main(["calibrate", "camera", str(tmp_path), "--board", "8x5", "--square-mm", "25", "--out", str(out)]) == 0
    camera = load_camera(out)
    assert camera.rms_px < 0.15
    assert len(camera.details["views_used"]) >= 8  # boards partly out of view are skipped
    # Points all over the frame, distorted by the true lens, come back to where the ideal camera sees them.
    ideal = np.column_stack([rng.uniform(70, SIZE[0] - 70, 200), rng.uniform(50, SIZE[1] - 50, 200)])
    normalized = cv2.undistortPoints(ideal.reshape(-1, 1, 2), K, None).reshape(-1, 2)  # K^-1 only
    distorted, _ = cv2.projectPoints(np.column_stack([normalized, np.ones(len(normalized))]), np.zeros(3), np.zeros(3), K, dist)
    distorted = distorted.reshape(-1, 2)
    x, y = camera.undistort_points(distorted[:, 0], distorted[:, 1])
    # What is left must be a pinhole camera's (a fitted K a little off is a homography,
    # which the plane calibration absorbs): residuals about the best homography.
    undistorted = np.column_stack([x, y])
    h, _ = cv2.findHomography(undistorted, ideal, 0)
    error = np.hypot(*(cv2.perspectiveTransform(undistorted.reshape(-1, 1, 2), h).reshape(-1, 2) - ideal).T)
    shift = np.hypot(*(distorted - ideal).T)
    assert shift.max() > 5.0  # the lens matters
    assert np.sqrt(np.mean(error ** 2)) < 0.1 and error.max() < 0.3
    # A stride along the travel axis across the frame, measured through that map, is kept to 0.2 %.
    ends = cv2.perspectiveTransform(undistorted[:2].reshape(-1, 1, 2), h).reshape(-1, 2)
    assert np.hypot(*(ends[1] - ends[0])) / np.hypot(*(ideal[1] - ideal[0])) == pytest.approx(1.0, abs=2e-3)
    # Without the lens model the same points are pixels off the pinhole's.
    h_raw, _ = cv2.findHomography(distorted, ideal, 0)
    raw = np.hypot(*(cv2.perspectiveTransform(distorted.reshape(-1, 1, 2), h_raw).reshape(-1, 2) - ideal).T)
    assert raw.max() > 1.0


def test_camera_model_errors(tmp_path, rng):
    view = _distorted_view(_pose_homography(*_poses(1, rng)[0]), np.zeros(5))
    with pytest.raises(InputError, match="at least 6"):
        calibrate_camera([view, view], PATTERN, SQUARE_M)
    blank = np.full((SIZE[1], SIZE[0], 3), 128, np.uint8)
    with pytest.raises(InputError, match="found in 0 of 2"):
        calibrate_camera([blank, blank], PATTERN, SQUARE_M)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"camera_matrix": [[1, 0], [0, 1]], "distortion": [0], "image_size": [10, 10]}))
    with pytest.raises(InputError, match="bad.json"):
        load_camera(bad)
    assert main(["calibrate", "camera", str(tmp_path / "nothing"), "--board", "8x5", "--square-mm", "25",
                 "--out", str(tmp_path / "c.json")]) == 2
    model = CameraModel(K, np.zeros(5), image_size=SIZE)
    x, y = model.undistort_points([np.nan, 100.0], [5.0, 50.0])
    assert math.isnan(x[0]) and x[1] == pytest.approx(100.0) and y[1] == pytest.approx(50.0)
    with pytest.raises(InputError, match="calibrated on 480x360"):
        model.check_size((640, 480), "clip.mp4")
