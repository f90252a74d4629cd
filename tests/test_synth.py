"""Tests of the synthetic experiment renderer (wormtrack.synth) and ``wormtrack synth``."""

from __future__ import annotations

import json
import math

import av
import cv2
import numpy as np
import pandas as pd
import pytest

from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.schema import TRUTH_COLUMNS
from wormtrack.synth import (
    SURFACES,
    CameraConfig,
    FrameRenderer,
    Pose,
    RenderConfig,
    Scene,
    SceneMotion,
    choose_friction,
    render_experiment,
    simulate_crawl,
    simulate_slide,
    simulate_tilt,
    surface_speeds,
    tune_surface_friction,
)

SMALL = CameraConfig(size=(320, 240), px_per_m=900.0)


def _edge_from_coverage(frame: np.ndarray, x_true: float, row: float) -> float:
    """Edge position along a row from the colour coverage (an 'area' estimate).

    The blue channel separates the yellow casing from everything around it; pixel i
    covers [i - 0.5, i + 0.5], so the edge lies at a - 0.5 + sum(1 - alpha).
    """
    a = int(math.floor(x_true)) - 3
    profile = frame[int(round(row)), a:a + 8, 2].astype(float)
    alpha = (profile - profile[0]) / (profile[-1] - profile[0])
    return a - 0.5 + float(np.sum(1 - alpha))


def _decode(path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


@pytest.fixture(scope="module")
def crawl_clip(tmp_path_factory):
    """A 2 s rendered HDPE crawl at 320x240 with its ground truth."""
    out = tmp_path_factory.mktemp("synth") / "crawl.mp4"
    experiment = simulate_crawl("hdpe", "forward", 2.0)
    rendered = render_experiment(out, experiment, SMALL, RenderConfig(seed=5), progress=False)
    return rendered, experiment


def test_clean_frame_edges_match_truth_to_a_hundredth_of_a_pixel():
    renderer = FrameRenderer(Scene(), CameraConfig(size=(640, 360), px_per_m=1250.0))
    errors = []
    for x1 in np.linspace(0.0, 0.004, 23):  # sub-pixel steps of the back casing
        pose = Pose(x1, 1.7 * x1 + 0.0013, back_inflation=0.4)
        edges = renderer.casing_edges_px(pose)
        frame = renderer.render_clean(pose)
        for key, row in (("back_rear", "back_row"), ("back_front", "back_row"), ("front_rear", "front_row"), ("front_front", "front_row")):
            errors.append(_edge_from_coverage(frame, edges[key], edges[row]) - edges[key])
    errors = np.abs(errors)
    assert errors.max() < 0.02  # target: 0.1 px
    # The edges really moved with the truth (not a constant frame).
    assert np.ptp([renderer.casing_edges_px(Pose(x, 0.0))["back_rear"] for x in (0.0, 0.004)]) == pytest.approx(5.0)


def test_h264_frames_keep_edges_within_a_third_of_a_pixel(crawl_clip):
    rendered, _ = crawl_clip
    truth = pd.read_csv(rendered.truth)
    sidecar = json.loads(rendered.sidecar.read_text())
    frames = _decode(rendered.video)
    assert len(frames) == len(truth) == rendered.n_frames
    # Mid-height of the casings (back lifted by its inflation: stay near the middle).
    row = sidecar["camera"]["board_row"] * 240 - 20.5e-3 * SMALL.px_per_m - 1
    errors = [
        _edge_from_coverage(frames[i], truth[col][i], row) - truth[col][i]
        for i in range(0, len(frames), 4) for col in ("back_left_px", "front_left_px")
    ]
    assert np.sqrt(np.mean(np.square(errors))) < 0.15
    assert np.max(np.abs(errors)) < 0.35


def test_truth_follows_the_simulation_and_sidecar_has_the_keys(crawl_clip):
    rendered, experiment = crawl_clip
    truth = pd.read_csv(rendered.truth)
    assert isinstance(experiment, SceneMotion) and tuple(truth.columns) == TRUTH_COLUMNS
    assert list(truth.columns[:4]) == ["frame", "t_s", "back_x_m", "front_x_m"]
    m = experiment.motion
    np.testing.assert_allclose(truth["back_x_m"], np.interp(truth["t_s"], m["t_s"], m["back_x_m"]), atol=1e-12)
    # 1 m of travel moves the left edge by px_per_m pixels (axis-aligned camera).
    np.testing.assert_allclose(truth["back_left_px"] - truth["back_left_px"][0], SMALL.px_per_m * truth["back_x_m"], atol=1e-6)
    sidecar = json.loads(rendered.sidecar.read_text())
    for key in ("fps", "px_per_m", "front_side", "surface", "marker", "casing_length_mm", "incline_deg"):
        assert key in sidecar
    assert sidecar["fps"] == 30.0 and sidecar["px_per_m"] == 900.0 and sidecar["marker"]["side_mm"] == 30.0
    assert sidecar["model"]["mu_s_high"] == SURFACES["hdpe"].mu_s_high
    assert "provenance" in sidecar


def test_marker_is_detected_where_the_sidecar_says(crawl_clip):
    rendered, _ = crawl_clip
    sidecar = json.loads(rendered.sidecar.read_text())
    frame = _decode(rendered.video)[0]
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY))
    assert ids is not None and ids.ravel().tolist() == [0]
    expected = np.array(sidecar["marker"]["corners_px"])
    assert np.abs(corners[0][0] - expected).max() < 1.0
    side_px = np.linalg.norm(expected[1] - expected[0])
    assert side_px / (sidecar["marker"]["side_mm"] / 1000) == pytest.approx(sidecar["px_per_m"], rel=1e-6)


@pytest.mark.slow
def test_same_seed_same_frames_and_noise_changes_them(tmp_path):
    experiment = simulate_crawl("foam", "forward", 0.5)
    cfg = RenderConfig(noise_sigma=2.0, flicker=0.02, blur=0.5, blur_samples=3, occlusion_s=(0.1, 0.4), seed=3)
    a = render_experiment(tmp_path / "a.mp4", experiment, SMALL, cfg, progress=False)
    b = render_experiment(tmp_path / "b.mp4", experiment, SMALL, cfg, progress=False)
    c = render_experiment(tmp_path / "c.mp4", experiment, SMALL, RenderConfig(noise_sigma=2.0, seed=4), progress=False)
    fa, fb, fc = _decode(a.video), _decode(b.video), _decode(c.video)
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb)) and len(fa) == len(fb)
    assert not np.array_equal(fa[3], fc[3])
    truth = pd.read_csv(a.truth)
    assert truth["back_occluded"].any() or truth["front_occluded"].any()


def test_pressure_log_reads_back_with_the_plain_mcap_reader(crawl_clip):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rendered, experiment = crawl_clip
    with open(rendered.pressures_mcap, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        topics = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, []).append(msg.fluid_pressure)
    central = [t for t in topics if "central" in t and "ref" not in t]
    assert len(central) == 1
    csv = pd.read_csv(rendered.pressures_csv)
    np.testing.assert_allclose(np.array(topics[central[0]]) / 1000.0, csv["central_kpa"], rtol=1e-6, atol=1e-9)
    assert csv["central_ref_kpa"].max() == pytest.approx(19.3)  # table 1 reference
    # The pressure follows it through the central actuator's first-order lag, from the step on.
    high = csv.loc[csv["central_ref_kpa"] > 0, "t_s"]
    tau = experiment.info["gait"]["central_lag_s"]
    reached = 19.3 * (1 - math.exp(-(high.iloc[-1] - high.iloc[0]) / tau))
    assert csv["central_kpa"].max() == pytest.approx(reached, rel=0.02)


# Samples the lumped model cannot bring to table 2 with holding anchors (README, "Sample data").
UNREACHED = {("hdpe", "backward"), ("wood", "forward"), ("foam", "forward")}


def test_presets_hold_their_anchors_and_reach_table2_speeds_where_the_model_can():
    table = surface_speeds(n_strides=4)
    assert set(table["surface"]) == set(SURFACES)
    # The anchors hold (figure 11), by the schedule and as the report measures it.
    assert (table[["slip_fraction", "measured_slip_fraction"]] < 0.2).all().all(), table
    reached = ~table.apply(lambda r: (r["surface"], r["direction"]) in UNREACHED, axis=1)
    assert (table.loc[reached, "ratio"].sub(1).abs() < 0.05).all(), table  # paper's table 2
    assert (table.loc[~reached, "ratio"] > 1.05).all(), table  # too fast, and said so in the sample notes


def test_hdpe_preset_is_the_measured_friction():
    hdpe = SURFACES["hdpe"]
    assert (hdpe.mu_s_high, hdpe.mu_s_low, hdpe.front_friction(), hdpe.mu_k_ratio) == (1.0, 0.13, (1.0, 0.13), 0.75)


def test_choose_friction_keeps_the_anchors_holding_and_prefers_hdpe_like_friction():
    # A made-up sweep: the rows' speeds and slips are given, so the choice is known.
    sweep = pd.DataFrame({
        "mu_s_high": [1.0, 1.0, 1.0, 1.2, 0.8, 1.0],
        "mu_s_low": [0.5, 0.6, 0.9, 0.5, 0.5, 0.95],
        "mu_k_ratio": [0.75, 1.0, 0.75, 0.75, 0.75, 1.0],
        "speed_m_s": [0.0060, 0.0060, 0.0052, 0.0060, 0.0060, 0.0040],
        "slip_fraction": [0.05, 0.05, 0.10, 0.05, 0.05, 0.10],
        "measured_slip_fraction": [0.05, 0.05, 0.10, 0.05, 0.05, 0.30],  # the report's measure counts too
    })
    # 4.0 mm/s slips 30 %: out. Of the four at 6.0 mm/s, grip 1.0, then eq. 14's ratio, then most contrast.
    choice = choose_friction(sweep, 0.0060)
    assert (choice.mu_s_high, choice.mu_s_low, choice.mu_k_ratio) == (1.0, 0.5, 0.75)
    assert choose_friction(sweep, 0.0040).speed_m_s == 0.0052  # the slowest that holds, and it says it misses
    assert choose_friction(sweep, 0.0040).speed_error == pytest.approx(0.3)
    assert choose_friction(sweep, 0.0040, max_slip_fraction=0.35).mu_s_low == 0.95
    assert choose_friction(sweep, 0.0060, max_mu=0.9).mu_s_high == 0.8
    with pytest.raises(InputError, match="max_mu"):
        choose_friction(sweep, 0.0060, max_mu=0.5)


def test_foam_casing_gripping_more_than_silicone_on_hdpe_stops_the_robot_at_the_joint():
    # Why the samples' grip stays at HDPE's measured 1.0 (SAMPLE_MAX_MU): a foam preset slow
    # enough for table 2 with a grip of 1.3 leaves a back casing on foam that the front
    # anchor on HDPE cannot drag, while the shipped preset crosses (the paper's robot did).
    def crossing(friction):
        return simulate_crawl("foam", "forward", 17.5, surface_after="hdpe", transition_m=0.0, stride_period_s=3.5,
                              friction=friction)

    stuck = crossing({"mu_s_high": 1.3, "mu_s_low": 1.274, "mu_k_ratio": 1.0})
    crossed = crossing(None)
    for run in (stuck, crossed):  # the front anchor reached HDPE with the back casing still on foam
        assert [(s["back"], s["front"]) for s in run.info["surface_segments"]][-1] == ("foam", "hdpe")
    assert abs(stuck.info["net_speed_m_s"]) < 0.0005
    assert crossed.info["net_speed_m_s"] > 0.004


@pytest.mark.slow
def test_no_holding_friction_with_hdpes_grip_brings_wood_to_table2():
    # The claim the wood sample makes: over every deflated coefficient and kinetic ratio that
    # keep the anchors holding with the grip at HDPE's 1.0, the sample gait is faster than
    # table 2, and the slowest such friction is the wood preset's (weaker grips are faster
    # still: benchmarks/sweep_samples.py).
    lowest = tune_surface_friction(0.0038, stride_period_s=3.0, grip_step=1.0)
    assert lowest.slip_fraction <= 0.18  # both measures of slip
    assert lowest.speed_m_s > 1.05 * 0.0038, lowest
    wood = SURFACES["wood"]
    assert (lowest.mu_s_high, lowest.mu_s_low, lowest.mu_k_ratio) == (wood.mu_s_high, wood.mu_s_low, wood.mu_k_ratio)


def test_tilt_test_slides_at_atan_mu_s_and_slide_test_has_the_textbook_acceleration():
    tilt = simulate_tilt("hdpe", rate_deg_s=2.0, hold_s=0.2, slide_m=0.02)
    assert tilt.info["theta_star_deg"] == pytest.approx(math.degrees(math.atan(SURFACES["hdpe"].mu_s_low)), abs=0.1)
    slide = simulate_slide("hdpe", slide_m=0.05, hold_s=0.2)
    m = slide.motion[slide.motion["t_s"] > slide.info["release_s"] + 0.05]
    t, x = m["t_s"].to_numpy(), m["back_x_m"].to_numpy()
    accel = 2 * np.polyfit(t, x, 2)[0]
    theta = math.radians(slide.info["theta_deg"])
    expected = 9.81 * (math.sin(theta) - slide.info["mu_k"] * math.cos(theta))
    assert -accel == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize(
    "make, text",
    [
        (lambda: Scene(surface="plastic"), "unknown surface 'plastic'"),
        (lambda: CameraConfig(fps=0), "`fps` must lie in (0, 1000]"),
        (lambda: CameraConfig(size=(321, 240)), "even"),
        (lambda: RenderConfig(blur=2.0, crf=99), "crf"),
        (lambda: simulate_crawl("hdpe", "sideways"), "direction"),
        (lambda: simulate_slide("hdpe", incline_deg=3.0), "static limit"),
    ],
)
def test_bad_options_raise_one_clear_error(make, text):
    with pytest.raises(InputError) as info:
        make()
    assert text in str(info.value)


def test_robot_that_leaves_the_view_is_refused(tmp_path):
    experiment = simulate_crawl("hdpe", "forward", 30.0)
    with pytest.raises(InputError, match="in view"):
        render_experiment(tmp_path / "x.mp4", experiment, CameraConfig(size=(320, 240), px_per_m=1500.0), progress=False)


def test_cli_crawl_writes_video_and_truth(tmp_path, capsys):
    out = tmp_path / "v.mp4"
    code = main(["synth", "crawl", "--surface", "wood", "--duration-s", "1", "--size", "320x240", "--px-per-m", "900",
                 "--front", "left", "--occlusion", "0.2,0.6", "--out", str(out), "--no-progress"])
    assert code == 0
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["front_side"] == "left" and sidecar["surface"] == "wood"
    for suffix in ("_truth.csv", "_strides.csv", "_pressures.csv", "_pressures.mcap"):
        assert (tmp_path / f"v{suffix}").is_file()


def test_cli_view_refusal_names_the_flags(tmp_path, capsys):
    code = main(["synth", "crawl", "--duration-s", "30", "--size", "320x240", "--px-per-m", "1500",
                 "--out", str(tmp_path / "v.mp4"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "lower --px-per-m, enlarge --size or shorten the run" in err


def test_cli_bad_surface_is_one_line_error(tmp_path, capsys):
    code = main(["synth", "crawl", "--surface", "plastic", "--out", str(tmp_path / "v.mp4"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("wormtrack: error:") and "plastic" in err and len(err.strip().splitlines()) == 1
