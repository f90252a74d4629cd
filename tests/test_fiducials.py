"""Fiducial tags: dictionary names, detection, tracking and scale, against known truth.

Truth comes from renders (tags drawn by ``cv2.aruco.generateImageMarker``, warped by a
known homography, moved along a known path, blurred, with noise) and, on the real
GeckoBot clip, from OpenCV's own ``ArucoDetector`` run frame by frame.
"""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pandas as pd
import pytest

from wormtrack.calibrate import Calibration
from wormtrack.cli import main
from wormtrack.errors import InputError, TruncatedVideoWarning
from wormtrack.fiducials import (
    TagTrackConfig,
    detect_tags,
    dictionary_names,
    dictionary_size,
    parse_tag_spec,
    resolve_dictionary,
    tag_centre,
    track_tags,
)
from wormtrack.schema import CORNER_COLUMNS
from wormtrack.video import write_video

GECKOBOT = "geckobot/geckobot_frontiers2019_v40_std_incl00.mp4"
SUPERSAMPLE = 4


def _square_to_image(centre, side_px: float, angle: float, tilt=(0.0, 0.0)) -> np.ndarray:
    """Homography from the tag's unit square (its black square, (0,0) top-left) to image pixels."""
    c, s = np.cos(angle), np.sin(angle)
    rotate = np.array([[side_px * c, -side_px * s, 0.0], [side_px * s, side_px * c, 0.0], [0.0, 0.0, 1.0]])
    perspective = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [tilt[0], tilt[1], 1.0]])
    about_centre = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
    g = rotate @ perspective @ about_centre
    p = g @ [0.5, 0.5, 1.0]
    shift = np.array([[1.0, 0.0, centre[0] - p[0] / p[2]], [0.0, 1.0, centre[1] - p[1] / p[2]], [0.0, 0.0, 1.0]])
    return shift @ g


def _map(g: np.ndarray, points) -> np.ndarray:
    q = np.c_[np.asarray(points, float), np.ones(len(points))] @ g.T
    return q[:, :2] / q[:, 2:]


def _render(tags, size=(160, 120), *, blur=0.8, noise=2.0, rng=None, background=110) -> np.ndarray:
    """A BGR frame with each ``(dictionary, id, homography)`` tag on white paper (two cells wide).

    Drawn at 4x and area-averaged down, so edges are anti-aliased like a camera's.
    """
    w, h = size
    canvas = np.full((h * SUPERSAMPLE, w * SUPERSAMPLE), float(background), np.float32)
    to_big = np.array([[SUPERSAMPLE, 0, 0.5 * SUPERSAMPLE - 0.5], [0, SUPERSAMPLE, 0.5 * SUPERSAMPLE - 0.5], [0, 0, 1]], float)
    for dictionary, tag_id, g in tags:
        aruco = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, resolve_dictionary(dictionary)))
        cell = 16
        side = (aruco.markerSize + 2) * cell
        pad = 2 * cell
        marker = cv2.aruco.generateImageMarker(aruco, tag_id, side)
        paper = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255).astype(np.float32)
        to_unit = np.array([[1 / side, 0, (0.5 - pad) / side], [0, 1 / side, (0.5 - pad) / side], [0, 0, 1]])
        m = to_big @ g @ to_unit
        warped = cv2.warpPerspective(paper, m, canvas.shape[::-1], flags=cv2.INTER_LINEAR, borderValue=-1)
        inside = cv2.warpPerspective(np.ones_like(paper), m, canvas.shape[::-1], flags=cv2.INTER_NEAREST, borderValue=0) > 0
        canvas[inside] = warped[inside]
    small = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)
    if blur:
        small = cv2.GaussianBlur(small, (0, 0), blur)
    if noise and rng is not None:
        small = small + rng.normal(0.0, noise, small.shape)
    grey = np.clip(np.round(small), 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


# ---------------------------------------------------------------------------------
# Names


@pytest.mark.parametrize(
    "name, canonical",
    [
        ("DICT_4X4_50", "DICT_4X4_50"),
        ("4x4_50", "DICT_4X4_50"),
        ("36h11", "DICT_APRILTAG_36h11"),
        ("apriltag_36h11", "DICT_APRILTAG_36h11"),
        ("DICT_APRILTAG_36h11", "DICT_APRILTAG_36h11"),
        ("DICT_APRILTAG_36H11", "DICT_APRILTAG_36h11"),
        ("tag16h5", "DICT_APRILTAG_16h5"),
        ("25H9", "DICT_APRILTAG_25h9"),
        (" 36h10 ", "DICT_APRILTAG_36h10"),
        ("aruco_original", "DICT_ARUCO_ORIGINAL"),
        ("mip_36h12", "DICT_ARUCO_MIP_36h12"),
        ("7x7-1000", "DICT_7X7_1000"),
    ],
)
def test_dictionary_names_are_read_leniently(name, canonical):
    assert resolve_dictionary(name) == canonical


def test_every_opencv_dictionary_is_accepted_and_unknown_names_list_them():
    names = dictionary_names()
    families = {"DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12", *(f"DICT_APRILTAG_{f}" for f in ("16h5", "25h9", "36h10", "36h11"))}
    sizes = {f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)}
    assert families | sizes <= set(names) and len(names) == len(set(names))
    for name in names:
        assert resolve_dictionary(name) == name
        aruco = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        assert dictionary_size(name) == aruco.bytesList.shape[0]
    assert dictionary_size("36h11") == 587 and dictionary_size("4x4_50") == 50
    with pytest.raises(InputError, match=r"unknown tag dictionary '5x5_60'.*4X4_50.*36h11") as error:
        resolve_dictionary("5x5_60")
    assert "\n" not in str(error.value)


def test_tag_specs():
    assert parse_tag_spec("tag:36h11") == ("DICT_APRILTAG_36h11", None)
    assert parse_tag_spec("TAG:4x4_50:7,1,7") == ("DICT_4X4_50", (1, 7))
    for bad, message in [
        ("tag", "bad tag target"),
        ("tag:36h11:a,b", "bad tag ids"),
        ("tag:4x4_50:50", "do not exist in 4X4_50"),
        ("tag:36h12", "unknown tag dictionary"),
    ]:
        with pytest.raises(InputError, match=message):
            parse_tag_spec(bad)


# ---------------------------------------------------------------------------------
# Detection and tracking on renders


def test_centre_is_where_the_diagonals_cross_under_perspective():
    g = _square_to_image((50.0, 40.0), 30.0, 0.3, tilt=(0.4, -0.3))
    corners = _map(g, [[0, 0], [1, 0], [1, 1], [0, 1]])
    truth = _map(g, [[0.5, 0.5]])[0]
    assert np.allclose(tag_centre(corners), truth, atol=1e-9)
    assert np.hypot(*(corners.mean(axis=0) - truth)) > 0.3  # the corners' mean is off


def test_template_refinement_beats_opencv_corners(rng):
    errors = {"template": [], "contour": []}
    for k in range(12):
        g = _square_to_image((80 + rng.uniform(-4, 4), 60 + rng.uniform(-4, 4)), 22.0, rng.uniform(0, 2 * np.pi), rng.uniform(-0.15, 0.15, 2))
        frame = _render([("36h11", 3, g)], blur=1.0, rng=rng)
        truth = _map(g, [[0.5, 0.5]])[0]
        for refinement in errors:
            found = detect_tags(frame, "36h11", refinement=refinement)
            assert list(found) == [3]
            errors[refinement].append(np.hypot(*(found[3].centre - truth)))
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
    assert rms["template"] < 0.05 and rms["template"] < 0.5 * rms["contour"], rms


def test_tracked_centres_of_a_rendered_clip_within_a_tenth_of_a_pixel(tmp_path, rng):
    n = 30
    t = np.arange(n) / 30.0
    paths = {
        0: np.c_[40 + 60 * t / t[-1], 45 + 8 * np.sin(3 * t)],
        5: np.c_[120 - 50 * t / t[-1], 100 - 6 * t / t[-1]],  # passes below tag 0, their papers apart
    }
    frames, truth = [], []
    for i in range(n):
        tags = []
        for tag_id, path in paths.items():
            g = _square_to_image(path[i], 22.0 + 2 * (tag_id == 5), 0.4 * t[i] + tag_id, tilt=(0.08, -0.05))
            tags.append(("36h11", tag_id, g))
            truth.append((i, tag_id, *_map(g, [[0.5, 0.5]])[0], *_map(g, [[0, 0], [1, 0], [1, 1], [0, 1]]).ravel()))
        frames.append(_render(tags, size=(160, 136), rng=rng))
    video = write_video(tmp_path / "tags.mp4", frames, fps=30.0, crf=4)
    tracks = track_tags(video, TagTrackConfig("apriltag_36h11"), progress=False)
    truth = pd.DataFrame(truth, columns=["frame", "target", "x_true", "y_true", *[f"t{c}" for c in CORNER_COLUMNS]])
    both = tracks.merge(truth, on=["frame", "target"])
    assert len(both) == 2 * n and both.ok.all() and tracks.attrs["ids"] == (0, 5)
    error = np.hypot(both.x_px - both.x_true, both.y_px - both.y_true)
    assert error.max() < 0.1, error.describe()
    corners = both[list(CORNER_COLUMNS)].to_numpy().reshape(-1, 4, 2)
    true_corners = both[[f"t{c}" for c in CORNER_COLUMNS]].to_numpy().reshape(-1, 4, 2)
    assert np.hypot(*(corners - true_corners).transpose(2, 0, 1)).max() < 0.3
    assert (both.score > 0.8).all() and np.allclose(tracks.t_s, tracks.frame / 30.0)


def test_scale_from_a_36h11_marker_equals_the_one_from_4x4_50(rng):
    side_px, side_m = 48.0, 0.04
    k = side_px / side_m
    for tilt in ((0.0, 0.0), (4e-4, 2e-4)):  # straight down; a camera that looks at the plane at an angle
        # One plane homography from metres to pixels for both markers, 6 cm apart, turned by 0.2 rad.
        c, s = np.cos(0.2), np.sin(0.2)
        to_px = np.array([[k * c, -k * s, 100.0], [k * s, k * c, 70.0], [tilt[0] * k, tilt[1] * k, 1.0]])
        tags = [(name, tag_id, to_px @ np.array([[side_m, 0, x0], [0, side_m, 0.0], [0, 0, 1]]))
                for name, tag_id, x0 in (("4x4_50", 7, 0.0), ("36h11", 11, 0.06))]
        frames = [_render(tags, size=(360, 240), blur=0.7, noise=2.0, rng=rng) for _ in range(4)]
        aruco = Calibration.from_marker(frames, side_m)
        april = Calibration.from_marker(frames, side_m, dictionary="36h11")
        assert aruco.details["dictionary"] == "DICT_4X4_50" and april.details["dictionary"] == "DICT_APRILTAG_36h11"
        assert april.details["marker_id"] == 11 and aruco.details["marker_id"] == 7
        if tilt == (0.0, 0.0):
            assert april.px_per_m == pytest.approx(aruco.px_per_m, rel=2e-3) and aruco.px_per_m == pytest.approx(k, rel=2e-3)
        # A 5 cm segment of the plane between the markers measures the same through both.
        ends = _map(to_px, [[0.03, 0.06], [0.08, 0.06]])
        for cal in (aruco, april):
            x_m, y_m = cal.to_metres(ends[:, 0], ends[:, 1])
            assert np.hypot(np.diff(x_m), np.diff(y_m))[0] == pytest.approx(0.05, rel=3e-3), (tilt, cal.details["dictionary"])


# ---------------------------------------------------------------------------------
# The real clip


def _opencv_reference(path, first: int, last: int) -> dict[tuple[int, int], np.ndarray]:
    """Centres from OpenCV's own detector (its most precise refinement, contour), frame by frame."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), params)
    capture = cv2.VideoCapture(str(path))
    found = {}
    try:
        for index in range(last + 1):
            ok, image = capture.read()
            assert ok
            if index < first:
                continue
            corners, ids, _ = detector.detectMarkers(image)
            for tag_id, c in zip([] if ids is None else ids.ravel(), corners):
                found[(index, int(tag_id))] = tag_centre(c.reshape(4, 2))
    finally:
        capture.release()
    return found


@pytest.mark.slow
def test_geckobot_tags_against_opencv_detector(realdata):
    path = realdata / GECKOBOT
    # 5.6-7.0 s: the feet of tags 2 and 3 swing, blurred, in frames 149-162.
    tracks = track_tags(path, TagTrackConfig("36h11", ids=range(6), start_s=5.6, end_s=7.0), progress=False)
    first, last = int(tracks.frame.min()), int(tracks.frame.max())
    assert (first, last) == (140, 175)
    reference = _opencv_reference(path, first, last)
    mine = {(r.frame, r.target): np.array([r.x_px, r.y_px]) for r in tracks.itertuples() if r.ok}
    both = sorted(set(mine) & set(reference))
    distance = np.array([np.hypot(*(mine[k] - reference[k])) for k in both])
    assert len(both) > 150 and distance.max() <= 0.5 and np.median(distance) < 0.2, (len(both), np.median(distance), distance.max())
    for tag_id in range(6):
        assert sum(k[1] == tag_id for k in mine) >= sum(k[1] == tag_id for k in reference), tag_id
    # The windowed second look finds tags the full-frame search misses, and nothing else.
    plain = track_tags(path, TagTrackConfig("36h11", ids=range(6), start_s=5.6, end_s=7.0, redetect=False), progress=False)
    assert tracks.ok.sum() > plain.ok.sum() and sum(tracks.attrs["redetected"].values()) == tracks.ok.sum() - plain.ok.sum()
    assert not (plain.ok.to_numpy() > tracks.ok.to_numpy()).any()


def test_geckobot_cli_tag_targets(realdata, tmp_path, capsys):
    path = realdata / GECKOBOT
    code = main(["track", str(path), "--targets", "tag:36h11:0,4", "--start", "0", "--end", "0.5", "--px-per-m", "640",
                 "--out", str(tmp_path), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(tmp_path / "tracks.csv")
    assert list(table.columns) == ["frame", "t_s", "target", "x_px", "y_px", "x_m", "y_m", "area_px", "ok", "score"]
    assert sorted(table.target.unique()) == [0, 4] and len(table) == 2 * 13 and table.ok.all()
    assert np.allclose(table.x_m, table.x_px / 640) and table.score.between(0, 1).all()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--targets", "tag:36h11:0,7"], r"tag 36h11 id 7 not seen in geckobot_frontiers2019_v40_std_incl00.mp4 \(seen: 0,1,2,3,4,5\)$"),
        (["--targets", "tag:36h12"], "unknown tag dictionary '36h12'"),
        (["--targets", "tag:5x5_50"], "no 5X5_50 tag found in geckobot_frontiers2019_v40_std_incl00.mp4; in its first 5 frames other dictionaries detect: .*36h11 \\(ids 0,1,2,3,4,5\\)"),
        (["--targets", "2", "--marker-mm", "40", "--marker-dict", "7x7_5"], "unknown tag dictionary '7x7_5'"),
        (["--targets", "2", "--marker-mm", "40", "--marker-dict", "4x4_50"], "no ArUco DICT_4X4_50 marker found"),
    ],
)
def test_cli_tag_errors_are_one_line(realdata, tmp_path, capsys, argv, message):
    code = main(["track", str(realdata / GECKOBOT), *argv, "--end", "0.2", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("wormtrack: error: "), err
    assert re.search(message, err), err


# ---------------------------------------------------------------------------------
# The scale's dictionary in the other commands and the sidecar


def test_tag_scale_through_the_track_cli(tmp_path, rng, capsys):
    # A 40 px AprilTag 36h11 (id 3) lying still is the scale: 40 mm side -> 1000 px/m; tag 1 moves 1.5 px a frame.
    still = _square_to_image((50.0, 60.0), 40.0, 0.0)
    frames = [_render([("36h11", 3, still), ("36h11", 1, _square_to_image((110.0 + 1.5 * i, 60.0), 24.0, 0.3))], size=(200, 120), rng=rng)
              for i in range(8)]
    video = write_video(tmp_path / "scale.mp4", frames, fps=25.0, crf=4)
    code = main(["track", str(video), "--targets", "tag:36h11:1", "--marker-mm", "40", "--marker-dict", "APRILTAG_36H11",
                 "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "tracks.json").read_text())
    assert summary["calibration"]["details"]["dictionary"] == "DICT_APRILTAG_36h11" and summary["calibration"]["details"]["marker_id"] == 3
    assert summary["provenance"]["settings"]["marker_dict"] == "DICT_APRILTAG_36h11" and summary["tags"]["ids"] == [1]
    table = pd.read_csv(tmp_path / "out" / "tracks.csv")
    assert table.ok.all() and np.allclose(np.diff(table.x_m), 1.5e-3, atol=2e-5)


def test_sidecar_marker_may_name_its_dictionary(tmp_path):
    from wormtrack.analyze import AnalysisConfig, load_sidecar

    video = tmp_path / "run.mp4"
    (tmp_path / "run.json").write_text('{"marker": {"side_mm": 30, "id": 500, "dictionary": "tag36h11"}}')
    assert load_sidecar(video)["marker"] == {"side_mm": 30.0, "id": 500, "dictionary": "DICT_APRILTAG_36h11"}
    (tmp_path / "run.json").write_text('{"marker": {"side_mm": 30, "id": 7}}')
    assert load_sidecar(video)["marker"]["dictionary"] == "DICT_4X4_50"
    for text, message in [
        ('{"marker": {"side_mm": 30, "id": 60}}', r"marker.id must be an integer 0-49 \(4X4_50\)"),
        ('{"marker": {"side_mm": 30, "dictionary": "9x9_50"}}', "marker.dictionary: unknown tag dictionary '9x9_50'"),
    ]:
        (tmp_path / "run.json").write_text(text)
        with pytest.raises(InputError, match=message):
            load_sidecar(video)
    assert AnalysisConfig(marker_mm=30.0, marker_dict="36H11").marker_dict == "DICT_APRILTAG_36h11"
    with pytest.raises(InputError, match="marker_dict needs marker_mm"):
        AnalysisConfig(marker_dict="36h11")


def test_analyze_cli_rejects_a_bad_marker_dictionary(realdata, tmp_path, capsys):
    code = main(["analyze", str(realdata / GECKOBOT), "--marker-mm", "30", "--marker-dict", "36h12", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("wormtrack: error: ") and "unknown tag dictionary '36h12'" in err and err.count("\n") == 1


def test_manifest_marker_dict_column_reaches_the_analysis(tmp_path, monkeypatch):
    import wormtrack.analyze as analyze
    from wormtrack.report.batch import Experiment, analyze_experiment
    from wormtrack.report.manifest import load_manifest

    (tmp_path / "a.mp4").write_bytes(b"")
    (tmp_path / "b.mp4").write_bytes(b"")
    (tmp_path / "m.csv").write_text("video,surface,marker_mm,marker_dict\na.mp4,HDPE,30,apriltag_36h11\nb.mp4,HDPE,30,36h12\n")
    table = load_manifest(tmp_path / "m.csv")
    assert table.marker_dict[0] == "DICT_APRILTAG_36h11" and table.error[0] is None
    assert "unknown tag dictionary '36h12'" in table.error[1]
    seen = []
    monkeypatch.setattr(analyze, "analyze_video", lambda video, config: seen.append(config) or "analysis")
    experiment = Experiment.from_row(table.iloc[0])
    assert analyze_experiment(experiment) == "analysis"
    assert (seen[0].marker_mm, seen[0].marker_dict) == (30.0, "DICT_APRILTAG_36h11")
    assert experiment.analysis_settings()["marker_dict"] == "DICT_APRILTAG_36h11"


def test_truncated_video_gives_the_frames_read_with_a_warning(tmp_path, rng):
    frames = [_render([("4x4_50", 2, _square_to_image((60.0 + i, 60.0), 30.0, 0.2))], size=(240, 120), noise=12.0, rng=rng)
              for i in range(40)]
    full = write_video(tmp_path / "full.mp4", frames, fps=25.0)  # faststart: the index survives the cut
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    with pytest.warns(TruncatedVideoWarning, match="cut.mp4: the video broke off after"):
        tracks = track_tags(cut, TagTrackConfig("4x4_50"), progress=False)
    assert 5 < len(tracks) < 40 and tracks.ok.all() and tracks.attrs["n_frames"] == len(tracks)
    assert np.allclose(np.diff(tracks.x_px), 1.0, atol=0.05)


def test_a_hidden_tag_is_not_held_or_interpolated(tmp_path, rng):
    hidden = range(4, 8)
    frames = [_render([] if i in hidden else [("25h9", 4, _square_to_image((60.0 + 2 * i, 50.0), 26.0, 0.1))], size=(160, 100), rng=rng)
              for i in range(12)]
    tracks = track_tags(write_video(tmp_path / "hide.mp4", frames, fps=25.0, crf=4), TagTrackConfig("25h9"), progress=False)
    gone = tracks.frame.isin(hidden)
    assert tracks.target.unique().tolist() == [4] and tracks.ok[~gone].all() and not tracks.ok[gone].any()
    assert tracks.loc[gone, ["x_px", "y_px", "score", *CORNER_COLUMNS]].isna().all().all()
    assert sum(tracks.attrs["redetected"].values()) == 0
