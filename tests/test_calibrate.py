"""Tests of wormtrack.calibrate: scales, pixel aspect, ArUco homography, travel axis."""

from __future__ import annotations

import math
import warnings

import cv2
import numpy as np
import pandas as pd
import pytest

from wormtrack.calibrate import (
    Calibration,
    ScaleSources,
    detect_markers,
    estimate_travel_axis,
    fit_line_perspective,
    project_onto_axis,
    resolve_calibration,
)
from wormtrack.errors import InputError
from wormtrack.video import write_video

SIDE_M = 0.04
RES = 5000.0  # texture pixels per metre
BORDER_M = 0.05


def _texture(marker_id: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """A 0.3 m x 0.2 m light-grey surface with one marker; and texture px -> world m."""
    tex = np.full((int(0.2 * RES), int(0.3 * RES)), 185, np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    n = int(SIDE_M * RES)
    off = int(BORDER_M * RES)
    quiet = n // 4  # white quiet zone around the black square
    tex[off - quiet : off + n + quiet, off - quiet : off + n + quiet] = 255
    tex[off : off + n, off : off + n] = cv2.aruco.generateImageMarker(dictionary, marker_id, n)
    # texture pixel centre (u, v) covers world [u/RES - BORDER_M, (u+1)/RES - BORDER_M]
    tex_to_world = np.array([[1 / RES, 0, 0.5 / RES - BORDER_M], [0, 1 / RES, 0.5 / RES - BORDER_M], [0, 0, 1]])
    return tex, tex_to_world


def _view(world_to_px: np.ndarray, size=(640, 480), *, noise=0.0, rng=None, marker_id=7) -> np.ndarray:
    tex, tex_to_world = _texture(marker_id)
    m = world_to_px @ tex_to_world
    img = cv2.warpPerspective(tex, m, size, flags=cv2.INTER_AREA, borderValue=120)
    if noise:
        img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _tilted_camera() -> np.ndarray:
    """World (m) -> image (px): 2500 px/m, 12 deg roll, noticeable perspective."""
    a = math.radians(12)
    s = 2500.0
    h = np.array(
        [
            [s * math.cos(a), -s * math.sin(a), 120.0],
            [s * math.sin(a), s * math.cos(a), 90.0],
            [0.35, -0.25, 1.0],
        ]
    )
    return h


def _grid_world() -> np.ndarray:
    xs, ys = np.meshgrid(np.linspace(-0.03, 0.15, 7), np.linspace(-0.02, 0.10, 5))
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def _apply(h, pts):
    p = np.c_[pts, np.ones(len(pts))] @ h.T
    return p[:, :2] / p[:, 2:]


def test_scale_roundtrip_and_pixel_aspect():
    cal = Calibration.from_scale(500.0, pixel_aspect=0.8)
    x_m, y_m = cal.to_metres([400.0, np.nan], [250.0, 1.0])
    assert x_m[0] == pytest.approx(400 * 0.8 / 500) and y_m[0] == pytest.approx(0.5)
    assert np.isnan(x_m[1])
    x_px, y_px = cal.to_pixels(x_m[:1], y_m[:1])
    assert x_px[0] == pytest.approx(400) and y_px[0] == pytest.approx(250)
    assert cal.to_dict()["method"] == "scale"


def test_two_carts_scale_and_aspect_reproduce_tracker_metres(realdata):
    """Tracker's own px -> m for the clip: 613.5 px/m, origin (87.5, 340) on the 642-wide copy, y up."""
    gt = pd.read_csv(realdata / "tracker-osp" / "two-carts_groundtruth.csv")
    aspect = 642 / 656
    cal = Calibration.from_scale(613.5, pixel_aspect=aspect, origin_px=(87.5 / aspect, 340.0))
    x_m, y_m = cal.to_metres(gt.x_px, gt.y_px)
    np.testing.assert_allclose(x_m, gt.x_m, atol=2e-6)  # x_px is rounded to 1e-3 px
    np.testing.assert_allclose(-y_m, gt.y_m, atol=1e-9)


def test_from_length_and_points():
    cal = Calibration.from_length(200.0, 0.1)
    assert cal.px_per_m == pytest.approx(2000)
    # Non-square pixels: a horizontal length of 250 px on pixels 0.8 wide is 200 rows.
    cal = Calibration.from_points((10, 5), (260, 5), 0.1, pixel_aspect=0.8)
    x_m, _ = cal.to_metres([10.0, 260.0], [5.0, 5.0])
    assert x_m[1] - x_m[0] == pytest.approx(0.1)
    cal = Calibration.from_points((0, 0), (0, 300), 0.15, pixel_aspect=0.8)
    _, y_m = cal.to_metres([0.0, 0.0], [0.0, 300.0])
    assert y_m[1] - y_m[0] == pytest.approx(0.15)
    with pytest.raises(InputError, match="coincide"):
        Calibration.from_points((1, 1), (1, 1), 0.1)
    with pytest.raises(InputError, match="length_m"):
        Calibration.from_length(100, -1)


def test_marker_corners_are_subpixel():
    h = _tilted_camera()
    found = detect_markers(_view(h))
    assert list(found) == [7]
    true = _apply(h, np.array([[0, 0], [SIDE_M, 0], [SIDE_M, SIDE_M], [0, SIDE_M]]))
    error = np.hypot(*(found[7] - true).T)
    assert error.max() < 0.05, error  # cornerSubPix alone: 0.4 px here


def test_marker_homography_maps_the_surface(rng):
    h = _tilted_camera()
    frames = [_view(h, noise=4.0, rng=rng) for _ in range(6)]
    cal = Calibration.from_marker(frames, SIDE_M)
    assert cal.method == "marker" and cal.details["frames_used"] == 6 and cal.details["marker_id"] == 7
    world = _grid_world()
    px = _apply(h, world)
    x_m, y_m = cal.to_metres(px[:, 0], px[:, 1])
    error_m = np.hypot(x_m - world[:, 0], y_m - world[:, 1])
    distance = np.hypot(*world.T)
    # Points up to 4 marker sides away: error within 0.2 % of the distance from the marker (+ 0.05 mm).
    assert np.all(error_m <= 0.002 * distance + 5e-5), error_m.max()
    assert np.abs(error_m).mean() < 1e-4


def test_marker_affine_model_for_a_straight_on_camera():
    h = np.array([[2000.0, 0, 150.0], [0, 2000.0, 100.0], [0, 0, 1]])
    cal = Calibration.from_marker([_view(h)], SIDE_M, model="affine")
    world = _grid_world()
    px = _apply(h, world)
    x_m, y_m = cal.to_metres(px[:, 0], px[:, 1])
    assert np.hypot(x_m - world[:, 0], y_m - world[:, 1]).max() < 5e-5
    assert cal.px_per_m == pytest.approx(2000, rel=0.01)


def test_marker_from_video_file(tmp_path):
    h = np.array([[2000.0, 0, 150.0], [0, 2000.0, 100.0], [0, 0, 1]])
    path = write_video(tmp_path / "marker.mp4", [_view(h)] * 4, fps=10)
    cal = Calibration.from_marker(path, SIDE_M)
    assert cal.details["frames_read"] == 4
    x_m, y_m = cal.to_metres(*_apply(h, np.array([[0.1, 0.08]]))[0])
    assert x_m == pytest.approx(0.1, abs=5e-4) and y_m == pytest.approx(0.08, abs=5e-4)


def test_no_marker_is_a_clear_error():
    blank = [np.full((240, 320, 3), 128, np.uint8)] * 2
    with pytest.raises(InputError, match="no ArUco DICT_4X4_50 marker.*`px_per_m`"):
        Calibration.from_marker(blank, SIDE_M)
    with pytest.raises(InputError, match="marker side"):
        Calibration.from_marker(blank, 0)


def test_travel_axis_of_a_rolled_camera(rng):
    roll = math.radians(-7.5)
    u_true = np.array([math.cos(roll), math.sin(roll)])
    s = np.linspace(0, 400, 200)
    pts = np.array([50, 300]) + s[:, None] * u_true + rng.normal(0, 0.5, (200, 2))
    pts[::17] = np.nan
    origin, u = estimate_travel_axis(pts)
    assert math.degrees(math.acos(min(1.0, float(u @ u_true)))) < 0.05
    along, across = project_onto_axis(pts, origin, u)
    ok = np.isfinite(along)
    assert np.corrcoef(along[ok], s[ok])[0, 1] > 0.9999
    assert np.nanstd(across) == pytest.approx(0.5, rel=0.2)
    # The sign follows the hint: the robot's back-to-front direction.
    _, u_left = estimate_travel_axis(pts, toward=(-1, 0))
    np.testing.assert_allclose(u_left, -u)


def test_travel_axis_bad_input():
    with pytest.raises(InputError, match="at least two"):
        estimate_travel_axis([[1, 2], [np.nan, 3]])
    with pytest.raises(InputError, match="never moved"):
        estimate_travel_axis([[1, 2], [1, 2], [1, 2]])
    with pytest.raises(InputError, match="shape"):
        estimate_travel_axis([1, 2, 3])


def test_resolve_calibration(realdata):
    ramp = realdata / "tracker-osp" / "BallOnRamp.mp4"
    cal = resolve_calibration(ramp, px_per_m=1000)
    assert cal.pixel_aspect == pytest.approx(32 / 27)  # the container's sample aspect ratio
    assert resolve_calibration(ramp) is None
    with pytest.raises(InputError, match="no scale for BallOnRamp.mp4"):
        resolve_calibration(ramp, required=True)
    # Both given: the stated scale comes first (SCALE_PRECEDENCE); the marker, not in view, is a failed cross-check.
    both = resolve_calibration(ramp, px_per_m=1000, marker_side_m=0.04)
    assert both.method == "scale" and both.px_per_m == 1000


# ---------------------------------------------------------------------------------
# Perspective along a line, self-calibrated from an object of constant length


def _object_ends(x_m: np.ndarray, length_m: float, k: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Image positions (px from the reference point) of an object's ends at x and x + L (m)
    under x(t) = k t / (1 + c t), i.e. t(x) = x / (k - c x)."""
    ends = [x_m, x_m + length_m]
    return tuple(e / (k - c * e) for e in ends)


def test_line_perspective_fit_on_synthetic_numbers(rng):
    k, c, length = 4e-4, 1.2e-4, 0.032  # 2500 px/m at the reference, +-4 % per 300 px
    # Object 0 visits the left half, object 1 the right half; object 1 measures 0.4 px too
    # long (a bias from what lies beside it), which must not pass for perspective.
    x0 = rng.uniform(-0.12, -0.01, 150)
    x1 = rng.uniform(0.0, 0.11, 150)
    r0, f0 = _object_ends(x0, length, k, c)
    r1, f1 = _object_ends(x1, length, k, c)
    f1 = f1 + 0.4
    rear = np.r_[r0, r1] + rng.normal(0, 0.05, 300)
    front = np.r_[f0, f1] + rng.normal(0, 0.05, 300)
    rear[::37] = np.nan
    group = np.r_[np.zeros(150, int), np.ones(150, int)]
    fit = fit_line_perspective(rear, front, group=group, s0_px=0.0)
    assert fit.c_per_px == pytest.approx(c, rel=0.02)
    assert fit.c_std_per_px < 0.02 * c
    assert fit.group_lengths_px[0] == pytest.approx(length / k, abs=0.03)
    assert fit.group_lengths_px[1] == pytest.approx(length / k + 0.4, abs=0.03)
    assert fit.residual_px == pytest.approx(0.05 * math.sqrt(2), rel=0.25)
    assert fit.n_used == 300 - len(range(0, 300, 37))
    assert fit.is_significant() and fit.scale_change() > 0.05
    # One length for both objects: the bias is taken for perspective.
    shared = fit_line_perspective(rear, front, s0_px=0.0)
    assert abs(shared.c_per_px / c - 1) > 0.03
    # No perspective: nothing significant.
    r, f = _object_ends(rng.uniform(-0.1, 0.1, 200), length, k, 0.0)
    flat = fit_line_perspective(r + rng.normal(0, 0.05, 200), f + rng.normal(0, 0.05, 200))
    assert not flat.is_significant()
    assert abs(flat.c_per_px) < 5 * flat.c_std_per_px


def test_line_calibration_undoes_a_yawed_camera():
    """A plane seen by a camera yawed 8 deg and rolled 5 deg: along the line of motion
    the fitted map gives true distances; the scale at the reference is the true one."""
    f, cx, cy = 1280.0, 639.5, 359.5
    intr = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
    yaw, roll = math.radians(8.0), math.radians(5.0)
    ry = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    base = np.array([[2500.0 * math.cos(roll), 2500.0 * math.sin(roll), 600.0],
                     [-2500.0 * math.sin(roll), 2500.0 * math.cos(roll), 420.0], [0, 0, 1.0]])
    world_to_px = intr @ ry @ np.linalg.inv(intr) @ base
    line = _apply(world_to_px, np.array([[-0.2, 0.0], [0.2, 0.0]]))
    along = (line[1] - line[0]) / np.hypot(*(line[1] - line[0]))  # image direction of the line of motion
    xs = np.linspace(-0.15, 0.12, 60)
    length = 0.032
    ends = [_apply(world_to_px, np.column_stack([x, np.zeros_like(x)])) for x in (xs, xs + length)]
    s_rear, s_front = ends[0] @ along, ends[1] @ along
    fit = fit_line_perspective(s_rear, s_front, axis=along)
    assert fit.is_significant() and fit.residual_px < 1e-3
    origin = _apply(world_to_px, np.array([[0.0, 0.0]]))[0]
    fit = fit_line_perspective(s_rear, s_front, axis=along, s0_px=float(origin @ along))
    cal = Calibration.from_line(fit, origin, length_m=length)
    assert cal.method == "line" and cal.details["scale_source"] == "length"
    x_m, y_m = cal.to_metres(*ends[0].T)
    distance = np.hypot(x_m - x_m[0], y_m - y_m[0])
    np.testing.assert_allclose(distance, xs - xs[0], atol=2e-7)
    # The local scale at the reference point: the world's, in metres per pixel along the axis.
    step = _apply(world_to_px, np.array([[-5e-5, 0.0], [5e-5, 0.0]]))
    true_m_per_px = 1e-4 / float(np.hypot(*(step[1] - step[0])))
    assert cal.metres_per_px(origin, along) == pytest.approx(true_m_per_px, rel=1e-4)
    assert cal.px_per_m == pytest.approx(1 / true_m_per_px, rel=1e-4)
    # The same map from the scale at the reference, with the metric axes turned.
    turned = Calibration.from_line(fit, origin, px_per_m=cal.px_per_m, angle_rad=math.atan2(along[1], along[0]))
    tx, ty = turned.to_metres(*ends[0].T)
    np.testing.assert_allclose(np.hypot(tx - tx[0], ty - ty[0]), distance, atol=1e-9)
    assert abs(math.degrees(math.atan2(ty[-1] - ty[0], tx[-1] - tx[0]))) < 0.01  # along x_m now


def test_line_perspective_bad_input():
    with pytest.raises(InputError, match="at least 10 observations"):
        fit_line_perspective([0.0, 1.0], [80.0, 81.0])
    with pytest.raises(InputError, match="beyond its rear end"):
        fit_line_perspective(np.arange(20.0), np.arange(20.0) - 1)
    with pytest.raises(InputError, match="same length"):
        fit_line_perspective(np.arange(20.0), np.arange(19.0))
    fit = fit_line_perspective(np.arange(20.0), np.arange(20.0) + 80)
    with pytest.raises(InputError, match="exactly one"):
        Calibration.from_line(fit, (0.0, 0.0))
    with pytest.raises(InputError, match="length_m"):
        Calibration.from_line(fit, (0.0, 0.0), length_m=-1.0)


# ---------------------------------------------------------------------------------
# The one scale rule, checkerboards, known points


def test_scale_rule_precedence_and_levels():
    from wormtrack.calibrate import SCALE_PRECEDENCE, ScaleSources, choose_scale

    assert SCALE_PRECEDENCE == ("board", "px_per_m", "marker", "known", "casing_length")
    every = ScaleSources(px_per_m=2500, marker_mm=40, board="4x7", square_mm=80, known="1,2;3,4;10", casing_length_mm=32)
    assert choose_scale(every).order == SCALE_PRECEDENCE
    sidecar = ScaleSources(px_per_m=2000, marker_mm=30)
    # What is given wins over the sidecar as a whole; the sidecar only when nothing is given.
    chosen = choose_scale(ScaleSources(casing_length_mm=32), sidecar)
    assert (chosen.level, chosen.order) == ("given", ("casing_length",))
    chosen = choose_scale(ScaleSources(), sidecar)
    assert (chosen.level, chosen.order) == ("sidecar", ("px_per_m", "marker"))
    assert choose_scale(None, None).order == ()
    assert ScaleSources.from_sidecar({"marker": {"side_mm": 30.0, "id": 3}, "checkerboard": {"pattern": "4x7", "square_mm": 80}}) \
        == ScaleSources(marker_mm=30.0, marker_id=3, board=(4, 7), square_mm=80)
    with pytest.raises(InputError, match="square size"):
        ScaleSources(board=(4, 7))
    with pytest.raises(InputError, match="positive"):
        ScaleSources(px_per_m=-1)


def test_parse_board_and_known_points():
    from wormtrack.calibrate import parse_board, parse_known_points

    assert parse_board("4x7") == (4, 7) and parse_board(" 9X6 ") == (9, 6) and parse_board([5, 3]) == (5, 3)
    for bad in ("4", "4x", "2x7", "axb", "4x7x2"):
        with pytest.raises(InputError, match="inner corners"):
            parse_board(bad)
    assert parse_known_points("10,20; 110.5,20;40") == ((10.0, 20.0), (110.5, 20.0), 40.0)
    for bad, match in (("10,20;110,20", "X1,Y1"), ("1,2;3,4;-5", "positive"), ("1,2;1,2;5", "coincide"), ("1,2;3;4", "X1,Y1")):
        with pytest.raises(InputError, match=match):
            parse_known_points(bad)


def test_resolve_scale_falls_back_and_cross_checks(tmp_path):
    from wormtrack.calibrate import ScaleSources, resolve_scale

    video = tmp_path / "plain.mp4"
    write_video(video, [np.full((120, 160, 3), 128, np.uint8)] * 3, 10.0)
    # The marker comes before the known points, is not in view: they are used, with a warning.
    sources = ScaleSources(marker_mm=40, known="10,50;110,50;40")
    with pytest.warns(UserWarning, match="marker 40 mm was not usable .* used the points 40 mm apart"):
        resolved = resolve_scale(video, sources)
    assert resolved.source == "known" and resolved.calibration.px_per_m == pytest.approx(2500.0)
    # Two sources 4 % apart: the first by the rule is used, the other flagged.
    sources = ScaleSources(px_per_m=2600.0, known="10,50;110,50;40")
    with pytest.warns(UserWarning, match=r"points 40 mm apart gives 2500.0 px/m .* -3.8 % from the 2600 px/m"):
        resolved = resolve_scale(video, sources, reference_px=(60, 50))
    assert resolved.source == "px_per_m" and resolved.label == "given scale"
    (check,) = resolved.checks
    assert check["relative_difference"] == pytest.approx(2500 / 2600 - 1) and check["disagrees"]
    # Within 2 %: silent.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = resolve_scale(video, ScaleSources(px_per_m=2520.0, known="10,50;110,50;40"))
    assert not quiet.disagreements
    with pytest.raises(InputError, match="no scale for plain.mp4"):
        resolve_scale(video, ScaleSources(), required=True)
    with pytest.raises(InputError, match="needs the tracked casings"):
        resolve_scale(video, ScaleSources(casing_length_mm=32.0))


def test_board_calibration_on_a_tilted_view(tmp_path):
    """A checkerboard warped by a known homography: the plane map and its scale come back."""
    from wormtrack.calibrate import find_board_corners

    square = 60  # texture pixels, 20 mm
    tex = np.full((7 * square, 10 * square), 230, np.uint8)
    for r in range(5):
        for c in range(8):
            if (r + c) % 2 == 0:
                tex[square + r * square: square + (r + 1) * square, square + c * square: square + (c + 1) * square] = 25
    tex_to_world = np.array([[0.02 / square, 0, 0.5 * 0.02 / square - 0.02], [0, 0.02 / square, 0.5 * 0.02 / square - 0.02], [0, 0, 1]])
    world_to_px = _tilted_camera()
    image = cv2.warpPerspective(tex, world_to_px @ tex_to_world, (640, 480), flags=cv2.INTER_AREA, borderValue=140)
    image = cv2.cvtColor(cv2.GaussianBlur(image, (0, 0), 0.6), cv2.COLOR_GRAY2BGR)
    corners, grid = find_board_corners(image, (7, 4))
    assert corners.shape == (28, 2) and grid.shape == (28, 2)
    cal = Calibration.from_board([image], (7, 4), 0.02)
    assert cal.details["residual_px"] < 0.1 and not cal.details["partial"]
    h_true = np.linalg.inv(world_to_px)
    for point in ((150.0, 120.0), (500.0, 400.0)):
        for axis in ((1.0, 0.0), (0.0, 1.0)):
            true = 1.0 / Calibration(h_true / h_true[2, 2], "board", 1.0).metres_per_px(point, axis)
            assert cal.px_per_m_along(point, axis) == pytest.approx(true, rel=2e-3)
    # Something lying on a corner of the board: the largest visible part still gives the plane.
    covered = image.copy()
    last_column = corners.reshape(4, 7, 2)[:, -1]
    cv2.fillPoly(covered, [np.round(np.vstack([last_column + [-12, -30], last_column[::-1] + [40, 30]])).astype(np.int32)], (0, 200, 255))
    part = Calibration.from_board([covered], (7, 4), 0.02)
    assert part.details["partial"] and part.details["corners_used"] < 28
    assert part.px_per_m_along((300.0, 240.0), (1.0, 0.0)) == pytest.approx(cal.px_per_m_along((300.0, 240.0), (1.0, 0.0)), rel=5e-3)
    with pytest.raises(InputError, match="no 9x6 checkerboard"):
        Calibration.from_board([np.full((100, 100, 3), 128, np.uint8)], (9, 6), 0.02)


@pytest.mark.slow
def test_geckobot_checkerboard_scale(realdata):
    """The real clip's 8 cm squares (5 x 8 squares, 4 x 7 inner corners; the robot always
    covers part of the board): about 670 px/m as its SOURCE.md states."""
    clip = realdata / "geckobot" / "geckobot_vdi2018_lauf2_incl00.mp4"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its broken container timestamps
        cal = Calibration.from_board(clip, (4, 7), 0.08, max_frames=6)
    assert cal.px_per_m == pytest.approx(670, rel=0.02)
    assert cal.details["scale_rel_uncertainty"] < 0.01
    for axis in ((1.0, 0.0), (0.0, 1.0)):
        assert cal.px_per_m_along((195.0, 240.0), axis) == pytest.approx(670, rel=0.02)
    # The same through the scale rule every command uses (`--board 4x7 --square-mm 80`).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ruled = resolve_calibration(clip, sources=ScaleSources(board="4x7", square_mm=80.0))
    assert ruled.method == "board"
    assert ruled.px_per_m_along((195.0, 240.0), (0.0, 1.0)) == pytest.approx(670, rel=0.02)
