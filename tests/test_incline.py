"""Incline tests: board angle, tilt (μs), slide (μk), multi-tilt scale fit, spring scale.

Ground truth: rendered tilt and slide experiments (wormtrack.synth, driven by the
simulator, sidecar JSON with θ*, μs, μk), images drawn at known angles, physics
(a = g (sin θ - μk cos θ)) and hand-computed numbers. The real PhysTrack clips have no
ground truth; the physics checks there are one straight path along the board edge and
one μk for one pair of materials at four tilts.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import cv2
import numpy as np
import pandas as pd
import pytest

from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.incline import (
    G_M_S2,
    SlideConfig,
    TiltConfig,
    analyze_slide,
    analyze_tilt,
    detect_board_angle,
    detect_board_line,
    find_slip_onset,
    fit_constant_acceleration,
    fit_multi_tilt,
    kinetic_from_force,
    load_angle_log,
    mu_k_from_slide,
    save_slide,
    save_tilt,
    summarize_trials,
)

CAMERA = {"size": (480, 270), "px_per_m": 1200.0}


# ---------------------------------------------------------------------------------
# Rendered experiments (session-scoped: rendered once, ~4 s in all)


@pytest.fixture(scope="session")
def rendered(tmp_path_factory):
    from wormtrack.synth.experiments import render_experiment, simulate_slide, simulate_tilt
    from wormtrack.synth.scene import CameraConfig, RenderConfig

    out = tmp_path_factory.mktemp("incline")
    clips = {}
    jobs = {
        "tilt": (simulate_tilt("hdpe", rate_deg_s=2.0, hold_s=0.5, slide_m=0.05), 30.0, 0.0),
        "slide": (simulate_slide("hdpe", slide_m=0.1), 60.0, 1.0),
        "slide_steep": (simulate_slide("hdpe", incline_deg=16.0, slide_m=0.12, hold_s=0.3), 60.0, 1.0),
    }
    for name, (experiment, fps, noise) in jobs.items():
        video = out / f"{name}.mp4"
        render_experiment(
            video, experiment, CameraConfig(fps=fps, **CAMERA), RenderConfig(noise_sigma=noise, seed=7), progress=False
        )
        clips[name] = (video, json.loads(video.with_suffix(".json").read_text()), pd.read_csv(out / f"{name}_truth.csv"))
    return clips


@pytest.fixture(scope="session")
def rig_tilts(tmp_path_factory):
    """Tilt tests the old detector got wrong: the robot sits on a level board for 3 s, the
    hinge, a stopper and the pull cord are in view, the camera is rolled, and while the
    board is level a yellow object flashes past one casing for one frame (and, in the
    first, the whole frame is over-exposed once). Slips at 20 deg and, implausibly, 1 deg."""
    from wormtrack.synth.experiments import render_experiment, simulate_tilt
    from wormtrack.synth.scene import CameraConfig, RenderConfig

    out = tmp_path_factory.mktemp("rig_tilts")
    clips = {}
    jobs = {
        "slip20": (simulate_tilt("hdpe", rate_deg_s=4.0, hold_s=3.0, slide_m=0.03, mu_s=math.tan(math.radians(20.0)),
                                 rig=True, glitch_s=[(1.5, "object"), (2.2, "flash")]), 2.0),
        "slip1": (simulate_tilt("hdpe", rate_deg_s=2.0, hold_s=1.0, slide_m=0.02, mu_s=math.tan(math.radians(1.0)),
                                rig=True, front_side="left"), -1.5),
    }
    for name, (experiment, roll) in jobs.items():
        video = out / f"{name}.mp4"
        render_experiment(video, experiment, CameraConfig(roll_deg=roll, **CAMERA),
                          RenderConfig(noise_sigma=1.0, preset="veryfast", seed=3), progress=False)
        clips[name] = (video, json.loads(video.with_suffix(".json").read_text()))
    return clips


@pytest.fixture(scope="session")
def tilt_result(rendered):
    return analyze_tilt(rendered["tilt"][0])


@pytest.fixture(scope="session")
def slide_result(rendered):
    return analyze_slide(rendered["slide"][0], SlideConfig(color="yellow", px_per_m=CAMERA["px_per_m"]))


# ---------------------------------------------------------------------------------
# Board angle


def _board_image(angle_deg: float, *, size=(480, 320), thickness_px=14.0, occlude=True, rng=None):
    """A dark board (anti-aliased polygon) on a light wall, rising at angle_deg to the right."""
    w, h = size
    scale = 8  # draw at 8x and shrink: area-averaged, sub-pixel-exact edges
    big = np.full((h * scale, w * scale), 200, np.uint8)
    a = math.radians(angle_deg)
    d = np.array([math.cos(a), -math.sin(a)])
    n = np.array([math.sin(a), math.cos(a)])  # down, into the board
    c = np.array([w / 2, h / 2 + 20])
    far = 2 * w
    top = [c - far * d, c + far * d]
    poly = np.array([top[0], top[1], top[1] + thickness_px * n, top[0] + thickness_px * n]) * scale
    cv2.fillPoly(big, [poly.round().astype(np.int32)], 60)
    if occlude:  # an object resting on the board hides part of its top edge
        box = np.array([c + 40 * d, c + 90 * d, c + 90 * d - 30 * n, c + 40 * d - 30 * n]) * scale
        cv2.fillPoly(big, [box.round().astype(np.int32)], 120)
    image = cv2.resize(big, size, interpolation=cv2.INTER_AREA).astype(float)
    if rng is not None:
        image += rng.normal(0, 2.0, image.shape)
    gray = np.clip(image, 0, 255).astype(np.uint8)
    # Small pixel i covers big pixels [8i, 8i + 8): big coordinate X is small (X - 3.5) / 8.
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), c - (scale - 1) / (2 * scale)


@pytest.mark.parametrize("angle_deg", [-25.0, 0.0, 7.5, 22.0, 35.0])
def test_board_angle_of_a_drawn_board(angle_deg, rng):
    image, _ = _board_image(angle_deg, rng=rng)
    line = detect_board_line(image)
    assert abs(line.angle_deg - angle_deg) < 0.05
    assert 0 < line.uncertainty_deg < 0.05
    # The stated uncertainty is honest: the error is within a few standard errors.
    assert abs(line.angle_deg - angle_deg) < 5 * line.uncertainty_deg + 0.01
    assert detect_board_angle(image) == (line.angle_deg, line.uncertainty_deg)


def test_board_line_picks_the_top_edge(rng):
    image, centre = _board_image(15.0, thickness_px=20.0, occlude=False, rng=rng)
    line = detect_board_line(image)
    # The top edge passes through the centre point used to draw it, not 20 px lower.
    assert abs(float(line.distance_px(*centre))) < 0.1
    a = math.radians(15.0)
    above = centre + 60 * np.array([math.cos(a), -math.sin(a)]) - 10 * np.array([math.sin(a), math.cos(a)])
    hinted = detect_board_line(image, near_px=tuple(above))
    assert abs(float(hinted.distance_px(*centre))) < 0.1
    # Downhill points to the lower end: left for a board rising to the right.
    assert line.downhill[0] < 0 and line.downhill[1] > 0


def test_board_line_errors():
    with pytest.raises(InputError, match="no straight board edge"):
        detect_board_line(np.full((120, 160, 3), 128, np.uint8))
    with pytest.raises(InputError, match="expected_deg"):
        detect_board_line(np.zeros((50, 50), np.uint8), expected_deg=120.0)
    with pytest.raises(InputError, match="image"):
        detect_board_line(np.zeros((0, 0)))


# ---------------------------------------------------------------------------------
# Slip onset and acceleration fits on known curves


def test_slip_onset_of_a_known_hinge(rng):
    fps = 30.0
    t = np.arange(300) / fps
    t0 = 6.123
    s = 0.5 * 40.0 * np.clip(t - t0, 0, None) ** 2 + rng.normal(0, 0.1, t.size)
    onset = find_slip_onset(t, s)
    assert onset.slipped
    assert abs(onset.t_s - t0) < 1.0 / fps
    assert abs(onset.t_s - t0) < 4 * onset.uncertainty_s
    rest = find_slip_onset(t, rng.normal(0, 0.1, t.size))
    assert not rest.slipped and math.isnan(rest.t_s)


def test_constant_acceleration_span_excludes_rest_and_stop(rng):
    t = np.arange(0, 3, 1 / 120)
    a_true, t_release, t_stop = 300.0, 0.5, 2.0
    s = 0.5 * a_true * np.clip(t - t_release, 0, None) ** 2
    s_stop = 0.5 * a_true * (t_stop - t_release) ** 2
    s = np.where(t > t_stop, s_stop + 5.0 * (1 - np.exp(-(t - t_stop) / 0.02)), s)  # hits the stop
    s += rng.normal(0, 0.15, t.size)
    fit = fit_constant_acceleration(t, s)
    assert abs(fit.accel - a_true) < 3 * fit.accel_uncertainty + 0.5
    assert fit.t_start_s >= t_release - 0.1 and fit.t_end_s <= t_stop + 1e-9
    assert fit.t_end_s - fit.t_start_s > 0.8  # most of the slide
    assert fit.rms < 0.25


def test_mu_k_from_slide_inverts_the_physics():
    theta, mu = 24.0, 0.32
    th = math.radians(theta)
    a = G_M_S2 * (math.sin(th) - mu * math.cos(th))
    got, u = mu_k_from_slide(theta, a, theta_uncertainty_deg=0.1, accel_uncertainty_m_s2=0.01)
    assert got == pytest.approx(mu, abs=1e-12)
    # Propagation against finite differences.
    d_a = (mu_k_from_slide(theta, a + 1e-6)[0] - mu_k_from_slide(theta, a - 1e-6)[0]) / 2e-6
    d_th = (mu_k_from_slide(theta + 1e-6, a)[0] - mu_k_from_slide(theta - 1e-6, a)[0]) / 2e-6
    assert u == pytest.approx(math.hypot(d_a * 0.01, d_th * 0.1), rel=1e-5)


# ---------------------------------------------------------------------------------
# Multi-tilt fit and spring scale


def test_multi_tilt_recovers_scale_and_mu_k(rng):
    scale, mu = 480.0, 0.32
    thetas = np.array([21.0, 23.5, 26.0, 28.5, 31.0])
    accel = scale * G_M_S2 * (np.sin(np.radians(thetas)) - mu * np.cos(np.radians(thetas)))
    exact = fit_multi_tilt(list(zip(thetas, accel)))
    assert exact.scale_px_per_m == pytest.approx(scale, rel=1e-9)
    assert exact.mu_k == pytest.approx(mu, abs=1e-12)
    assert np.allclose(exact.points["mu_k"], mu)
    u_a = 0.01 * accel
    noisy = accel + rng.normal(0, u_a)
    fit = fit_multi_tilt([(th, a, 0.05, u) for th, a, u in zip(thetas, noisy, u_a)])
    got_scale, got_mu, unc = fit
    assert abs(got_scale - scale) < 4 * unc["scale_px_per_m"]
    assert abs(got_mu - mu) < 4 * unc["mu_k"]
    assert 0 < unc["mu_k"] < 0.05
    # A wrong frame rate scales every acceleration alike: μk is unchanged.
    slow = fit_multi_tilt(list(zip(thetas, accel / 8.0**2)))
    assert slow.mu_k == pytest.approx(mu, abs=1e-12)
    assert slow.scale_px_per_m == pytest.approx(scale / 64)
    with pytest.raises(InputError, match="2 or more"):
        fit_multi_tilt([(20.0, 100.0)])
    with pytest.raises(InputError, match="different tilts"):
        fit_multi_tilt([(20.0, 100.0), (20.0, 110.0)])


def test_kinetic_from_force_hand_numbers():
    # Paper: m = 0.2 kg per block, μk = 0.75 μs; two blocks on silicone (μs 1.0):
    # F = 0.75 * 0.4 kg * 9.81 m/s² = 2.943 N.
    result = kinetic_from_force(2.943, 0.4, mu_s=1.0)
    assert result.mu_k == pytest.approx(0.75)
    assert result.ratio_k_s == pytest.approx(0.75)
    with_errors = kinetic_from_force(1.0, 0.5, force_uncertainty_n=0.03, mass_uncertainty_kg=0.02)
    assert with_errors.mu_k == pytest.approx(1.0 / (0.5 * 9.81))
    assert with_errors.mu_k_uncertainty == pytest.approx(with_errors.mu_k * math.hypot(0.03, 0.04))
    assert math.isnan(with_errors.ratio_k_s)
    with pytest.raises(InputError, match="mass_kg"):
        kinetic_from_force(1.0, 0.0)


# ---------------------------------------------------------------------------------
# Rendered tilt test


def test_tilt_theta_star_and_mu_s(rendered, tilt_result):
    _, side, truth = rendered["tilt"]
    r = tilt_result
    assert r.slipped
    assert abs(r.theta_star_deg - side["theta_star_deg"]) < 0.5
    assert abs(r.mu_s - side["mu_s"]) < 0.01
    assert 0 < r.theta_star_uncertainty_deg < 0.5
    assert r.mu_s_uncertainty == pytest.approx(math.radians(r.theta_star_uncertainty_deg) / math.cos(math.radians(r.theta_star_deg)) ** 2)
    assert abs(r.onset_t_s - side["t_slip_s"]) < 3 / side["fps"]
    assert r.angle_rate_deg_s == pytest.approx(side["rate_deg_s"], rel=0.1)
    # Per-frame board angle from the video against the rendered angle.
    angle = r.series["angle_video_deg"].to_numpy()
    assert np.all(np.isfinite(angle))
    assert np.isnan(angle).sum() <= 2  # frames excluded as one-frame jumps
    assert np.nanmax(np.abs(angle - truth["incline_deg"].to_numpy()[: len(angle)])) < 0.2


@pytest.mark.slow
def test_tilt_after_a_level_hold_with_a_glitch_rig_and_roll(rig_tilts):
    video, side = rig_tilts["slip20"]
    with pytest.warns(UserWarning, match=r"one-frame jump .* tracking faults, excluded"):
        r = analyze_tilt(video)
    assert r.status == "slipped" and r.slipped
    assert abs(r.theta_star_deg - side["theta_star_deg"]) < 0.5
    # The uncertainty covers the error (it includes every frame the onset could be in).
    assert abs(r.theta_star_deg - side["theta_star_deg"]) <= 3 * r.theta_star_uncertainty_deg
    assert abs(r.onset_t_s - side["t_slip_s"]) < 3 / side["fps"]
    # The yellow object's frame is excluded and said so; the level is the rolled view's.
    glitch_frame = round(side["glitches"][0]["t_s"] * side["fps"])
    assert glitch_frame in {f["frame"] for f in r.tracking_faults}
    assert "tracking faults, excluded" in r.message and r.to_dict()["tracking_faults"]
    assert r.level_deg == pytest.approx(2.0, abs=0.2)
    assert r.board_start_t_s == pytest.approx(side["hold_s"], abs=0.2)


@pytest.mark.slow
def test_tilt_slip_at_an_implausible_angle_fails(rig_tilts, tmp_path, capsys):
    video, side = rig_tilts["slip1"]
    assert side["theta_star_deg"] < 2.0
    r = analyze_tilt(video)
    assert r.status == "failed" and not r.slipped
    assert math.isnan(r.mu_s) and math.isnan(r.theta_star_deg) and math.isnan(r.mu_s_lower_bound)
    assert "below 2°" in r.failure_reason and "no μs" in r.message
    # CLI: the JSON says "failed" with the reason, then one error line and exit 2.
    assert main(["incline", "tilt", str(video), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wormtrack: error: slip1.mp4: tilt test failed:")
    record = json.loads((tmp_path / "tilt.json").read_text())
    assert record["status"] == "failed" and record["mu_s"] is None and "below 2°" in record["failure_reason"]


@pytest.mark.slow
def test_tilt_motion_before_the_board_rises_fails(rig_tilts, monkeypatch):
    # The robot is pushed 30 px towards the hinge (downhill, image left) while the board is
    # still level, and stays there: a knock, not a slip.
    import wormtrack.incline.tilt as tilt

    video, side = rig_tilts["slip20"]
    track = tilt.track
    knock_s = 1.0

    def knocked(*args, **kwargs):
        tracks = track(*args, **kwargs)
        tracks.loc[tracks["t_s"] >= knock_s, "x_px"] -= 30.0
        return tracks

    monkeypatch.setattr(tilt, "track", knocked)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        r = analyze_tilt(video)
    assert r.status == "failed" and math.isnan(r.mu_s)
    assert "before the board started to rise" in r.failure_reason
    assert r.onset_t_s == pytest.approx(knock_s, abs=0.1)


def test_slip_onset_ignores_a_departure_that_returns(rng):
    fps = 30.0
    t = np.arange(300) / fps
    t0 = 7.0
    s = 0.5 * 40.0 * np.clip(t - t0, 0, None) ** 2 + rng.normal(0, 0.1, t.size)
    s[60:68] += 25.0 + np.arange(8)  # the tracker on something else (moving) for eight frames
    onset = find_slip_onset(t, s)
    assert onset.slipped and abs(onset.t_s - t0) < 1.0 / fps
    assert find_slip_onset(t, s, persist=False).t_s == pytest.approx(2.0, abs=0.05)


def test_slip_onset_when_the_clip_ends_soon_after_it(rng):
    # 15 fps, the recording stops 4 frames after the slip (the robot has slid 3 cm): too
    # few frames for `sustain`, but a steady rise to far beyond the noise is a slip.
    fps = 15.0
    t = np.arange(222) / fps
    t0 = t[-1] - 0.23
    s = 0.5 * 1500.0 * np.clip(t - t0, 0, None) ** 2 + rng.normal(0, 0.05, t.size)
    onset = find_slip_onset(t, s)
    assert onset.slipped and abs(onset.t_s - t0) < 1.0 / fps
    # Two frames leaving rest at the very end: neither a slip nor its absence.
    early = find_slip_onset(t[:-2], s[:-2])
    assert not early.slipped and early.moving_at_end
    assert not find_slip_onset(t, rng.normal(0, 0.05, t.size)).moving_at_end


def test_motion_at_the_end_of_the_clip_is_no_lower_bound(rng):
    # "no slip up to X deg: mu_s > tan X" would be wrong when the robot was already going.
    from wormtrack.incline.tilt import _critical_angle

    fps = 15.0
    t = np.arange(200) / fps
    angle = np.clip(t - 2.0, 0, None) * 2.0
    s = np.where(t > t[-3], 3.0, 0.0) + rng.normal(0, 0.05, t.size)
    onset = find_slip_onset(t, s)
    assert onset.moving_at_end
    lines = pd.DataFrame({"angle_uncertainty_deg": np.full(t.size, 0.05)})
    found = _critical_angle(onset, t, angle, lines, 2.0, TiltConfig(), True)
    assert found["status"] == "failed" and math.isnan(found["lower"]) and "last frames" in found["failure"]


@pytest.mark.slow
def test_tilt_at_15_fps_that_stops_as_the_robot_slides(tmp_path):
    """A rendered 15 fps test whose clip ends 3 cm of slide (4 frames) after the slip at
    25 deg: before, `no slip up to 25.3°: μs > 0.473` (the true μs is 0.466)."""
    from wormtrack.synth.experiments import render_experiment, simulate_tilt
    from wormtrack.synth.scene import CameraConfig, RenderConfig

    experiment = simulate_tilt("hdpe", rate_deg_s=4.0, hold_s=0.5, slide_m=0.03, mu_s=math.tan(math.radians(25.0)), rig=True)
    video = tmp_path / "tilt15.mp4"
    render_experiment(video, experiment, CameraConfig(fps=15.0, roll_deg=1.0, **CAMERA),
                      RenderConfig(noise_sigma=2.0, blur=0.6, preset="veryfast", seed=5), progress=False)
    side = json.loads(video.with_suffix(".json").read_text())
    assert side["duration_s"] - side["t_slip_s"] < 5 / 15.0  # fewer frames after the slip than `sustain_frames`
    r = analyze_tilt(video)
    assert r.status == "slipped"
    assert abs(r.theta_star_deg - side["theta_star_deg"]) < 0.5


def test_tilt_outputs(rendered, tilt_result, tmp_path):
    files = save_tilt(tilt_result, tmp_path)
    record = json.loads(files["json"].read_text())
    for key in ("theta_star_deg", "mu_s", "theta_star_uncertainty_deg", "mu_s_uncertainty", "slipped", "provenance"):
        assert key in record
    assert record["slipped"] is True
    table = pd.read_csv(files["csv"])
    assert list(table.columns[:3]) == ["t_s", "angle_deg", "displacement_px"]
    # The robot rests before the onset and has slid ~5 cm (60 px at 1200 px/m) by the end.
    before = table[table.t_s < tilt_result.onset_t_s - 0.2]
    assert before["displacement_px"].abs().max() < 1.0
    assert table["displacement_px"].iloc[-1] > 40
    assert files["png"].stat().st_size > 0


@pytest.mark.slow
def test_tilt_without_slip_gives_a_lower_bound(rendered):
    video, side, truth = rendered["tilt"]
    end_s = side["t_slip_s"] - 0.5
    r = analyze_tilt(video, TiltConfig(end_s=end_s))
    assert not r.slipped
    assert math.isnan(r.theta_star_deg) and math.isnan(r.mu_s)
    reached = float(np.interp(end_s, truth["t_s"], truth["incline_deg"]))
    assert abs(r.max_angle_deg - reached) < 0.2
    assert r.mu_s_lower_bound == pytest.approx(math.tan(math.radians(r.max_angle_deg)))
    assert r.mu_s_lower_bound < side["mu_s"]
    assert r.message.startswith("no slip up to")
    assert r.to_dict()["mu_s"] is None


@pytest.mark.slow
def test_tilt_with_angle_log(rendered, tmp_path, tilt_result):
    video, side, truth = rendered["tilt"]
    log = tmp_path / "angles.csv"
    truth[["t_s", "incline_deg"]].rename(columns={"incline_deg": "angle_deg"}).to_csv(log, index=False)
    r = analyze_tilt(video, TiltConfig(angle_log=log))
    assert r.angle_source == "angles.csv"
    assert r.angle_log_check_deg < 0.15
    assert abs(r.theta_star_deg - side["theta_star_deg"]) < 0.5
    # A log off by 3 degrees is used, but the cross-check says so.
    bad = truth[["t_s"]].assign(angle_deg=truth["incline_deg"] + 3.0)
    with pytest.warns(UserWarning, match="differs from the board angle"):
        r_bad = analyze_tilt(video, TiltConfig(angle_log=bad))
    assert r_bad.theta_star_deg == pytest.approx(r.theta_star_deg + 3.0, abs=0.1)
    # A log that covers only the first half second says nothing about the rest of the test.
    short = truth[truth["t_s"] <= 0.5][["t_s", "incline_deg"]].rename(columns={"incline_deg": "angle_deg"})
    with pytest.raises(InputError, match=r"the angle log \(angle log\) covers t = 0.00-0.50 s"):
        analyze_tilt(video, TiltConfig(angle_log=short))


def test_summarize_trials(tilt_result):
    other = dataclasses.replace(tilt_result, theta_star_deg=tilt_result.theta_star_deg + 1.0, mu_s=tilt_result.mu_s + 0.02)
    none = dataclasses.replace(tilt_result, slipped=False, theta_star_deg=math.nan, mu_s=math.nan, max_angle_deg=5.0, mu_s_lower_bound=math.tan(math.radians(5.0)))
    summary = summarize_trials([tilt_result, other, none])
    assert summary.n_trials == 3 and summary.n_slipped == 2
    assert summary.theta_star_mean_deg == pytest.approx(tilt_result.theta_star_deg + 0.5)
    assert summary.theta_star_std_deg == pytest.approx(math.sqrt(0.5))
    assert summary.mu_s_std == pytest.approx(0.02 / math.sqrt(2))
    assert summary.mu_s_lower_bound == pytest.approx(math.tan(math.radians(5.0)))
    with pytest.raises(InputError):
        summarize_trials([])


def test_angle_log_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,deg\n0,1\n1,2\n")
    with pytest.raises(InputError, match="t_s, angle_deg"):
        load_angle_log(bad)
    with pytest.raises(InputError, match="topic"):
        load_angle_log(bad.with_suffix(".mcap").resolve().parent)  # a folder: treated as a split bag


def _write_angle_mcap(path, t_s, angle_deg, *, topic="/board/angle", start_ns=1_700_000_000_000_000_000):
    """A JSON-encoded MCAP channel ``{"angle_deg": ...}`` at log times start + t."""
    from mcap.writer import Writer

    schema = json.dumps({"type": "object", "properties": {"angle_deg": {"type": "number"}}}).encode()
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        channel = writer.register_channel(
            topic=topic, message_encoding="json", schema_id=writer.register_schema(name="Angle", encoding="jsonschema", data=schema)
        )
        for k, (t, a) in enumerate(zip(t_s, angle_deg)):
            stamp = start_ns + round(float(t) * 1e9)
            writer.add_message(channel_id=channel, log_time=stamp, publish_time=stamp, data=json.dumps({"angle_deg": float(a)}).encode(), sequence=k)
        writer.finish()
    return path


def test_mcap_angle_log(tmp_path):
    t = np.arange(0, 2.0, 0.05)
    angle = 3.0 + 10.0 * t
    log = load_angle_log(_write_angle_mcap(tmp_path / "angle.mcap", t, angle), topic="/board/angle", field="angle_deg")
    assert list(log.columns) == ["t_s", "angle_deg"]
    assert np.allclose(log["t_s"], t, atol=1e-9) and np.allclose(log["angle_deg"], angle)
    with pytest.raises(InputError, match="topic"):
        load_angle_log(tmp_path / "angle.mcap")
    with pytest.raises(InputError, match="/missing"):
        load_angle_log(tmp_path / "angle.mcap", topic="/missing")


@pytest.mark.slow
def test_cli_tilt_several_videos_with_mcap_and_csv_logs(rendered, tmp_path, capsys):
    """Two trials, one with the true angles as an MCAP log, one with a CSV log 0.6° high.

    The robot slips at the same moment in both (same video), so θ* differs by exactly
    the logs' offset: mean θ* = truth + 0.3°, std = 0.6° / √2.
    """
    video, side, truth = rendered["tilt"]
    mcap_log = _write_angle_mcap(tmp_path / "angles.mcap", truth["t_s"], truth["incline_deg"])
    csv_log = tmp_path / "angles_high.csv"
    truth[["t_s"]].assign(angle_deg=truth["incline_deg"] + 0.6).to_csv(csv_log, index=False)
    out = tmp_path / "out"
    argv = ["incline", "tilt", str(video), str(video), "--angle-log", str(mcap_log), "--angle-log", str(csv_log)]
    assert main([*argv, "--angle-topic", "/board/angle", "--angle-field", "angle_deg", "--out", str(out)]) == 0
    first = json.loads((out / "01_tilt" / "tilt.json").read_text())
    second = json.loads((out / "02_tilt" / "tilt.json").read_text())
    assert first["angle_source"] == "angles.mcap" and second["angle_source"] == "angles_high.csv"
    # The log is an input of the result: its path and hash are in the provenance.
    assert first["provenance"]["inputs"]["angle_log"]["path"] == str(mcap_log)
    assert len(first["provenance"]["inputs"]["angle_log"]["sha256"]) == 64
    assert first["angle_log_check_deg"] < 0.15
    assert abs(first["theta_star_deg"] - side["theta_star_deg"]) < 0.5
    assert second["theta_star_deg"] - first["theta_star_deg"] == pytest.approx(0.6, abs=1e-6)
    summary = json.loads((out / "tilt_summary.json").read_text())
    assert summary["n_trials"] == 2 and summary["n_slipped"] == 2
    assert summary["theta_star_mean_deg"] == pytest.approx(first["theta_star_deg"] + 0.3, abs=1e-6)
    assert summary["theta_star_std_deg"] == pytest.approx(0.6 / math.sqrt(2), abs=1e-6)
    assert "provenance" in summary
    assert "2 of 2 trials slipped" in capsys.readouterr().out


@pytest.fixture(scope="session")
def distorted_tilt(rendered, tmp_path_factory):
    """The rendered tilt test seen through a known barrel lens, and that lens's camera.json.

    Each recorded pixel shows what the ideal (pinhole) camera saw where the pixel
    undistorts to, as in tests/test_lens.py.
    """
    from wormtrack.lens import CameraModel, save_camera
    from wormtrack.video import iter_frames, write_video

    video, side, truth = rendered["tilt"]
    w, h = CAMERA["size"]
    matrix = np.array([[320.0, 0.0, w / 2 - 0.5], [0.0, 320.0, h / 2 - 0.5], [0.0, 0.0, 1.0]])
    dist = np.array([-0.3, 0.1, 0.0, 0.0, 0.0])
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    src = cv2.undistortPoints(np.column_stack([xs.ravel(), ys.ravel()]).reshape(-1, 1, 2), matrix, dist, P=matrix,
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-8)).reshape(h, w, 2)
    map_x, map_y = src[..., 0].astype(np.float32), src[..., 1].astype(np.float32)
    out = tmp_path_factory.mktemp("lens")
    frames = (cv2.remap(np.asarray(f.image), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
              for f in iter_frames(video))
    bent = write_video(out / "tilt_lens.mp4", frames, fps=side["fps"])
    camera = save_camera(out / "camera.json", CameraModel(matrix, dist, "standard", (w, h), 0.0))
    return bent, camera, side, truth


@pytest.mark.slow
def test_tilt_through_a_lens_with_camera(distorted_tilt, tmp_path):
    """--camera undistorts the tracked points and the board's edge points: θ* as the pinhole camera's."""
    video, camera, side, truth = distorted_tilt
    assert main(["incline", "tilt", str(video), "--camera", str(camera), "--out", str(tmp_path / "lens")]) == 0
    record = json.loads((tmp_path / "lens" / "tilt.json").read_text())
    assert record["status"] == "slipped"
    assert abs(record["theta_star_deg"] - side["theta_star_deg"]) < 0.5
    assert record["provenance"]["settings"]["camera"] == str(camera)
    # The sidecar's camera is the same lens (a path relative to the sidecar).
    video.with_suffix(".json").write_text(json.dumps({"camera": camera.name}))
    try:
        assert main(["incline", "tilt", str(video), "--out", str(tmp_path / "sidecar")]) == 0
    finally:
        video.with_suffix(".json").unlink()
    again = json.loads((tmp_path / "sidecar" / "tilt.json").read_text())
    assert again["theta_star_deg"] == record["theta_star_deg"]
    # Every frame's board angle is the pinhole camera's; without the lens model the
    # bent edge reads up to degrees off.
    angle = pd.read_csv(tmp_path / "lens" / "tilt.csv")["angle_video_deg"].to_numpy()
    assert np.isnan(angle).sum() <= 2  # frames excluded as one-frame jumps
    assert np.nanmax(np.abs(angle - truth["incline_deg"].to_numpy()[: len(angle)])) < 0.2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the bent edge's jumps, excluded as faults
        plain = analyze_tilt(video)
    assert np.nanmax(np.abs(plain.series["angle_video_deg"].to_numpy() - truth["incline_deg"].to_numpy()[: len(angle)])) > 1.0


@pytest.mark.slow
def test_camera_of_another_size_is_refused(distorted_tilt, tmp_path):
    from wormtrack.lens import CameraModel

    video = distorted_tilt[0]
    other = CameraModel(np.array([[300.0, 0, 320], [0, 300.0, 240], [0, 0, 1]]), np.zeros(5), "standard", (640, 480), 0.0)
    with pytest.raises(InputError, match="calibrated on 640x480"):
        analyze_tilt(video, TiltConfig(camera=other))
    with pytest.raises(InputError, match="`camera` must be"):
        TiltConfig(camera=3)


def test_cli_tilt_needs_one_log_per_video(rendered, tmp_path, capsys):
    video = str(rendered["tilt"][0])
    assert main(["incline", "tilt", video, video, "--angle-log", "a.csv", "--out", str(tmp_path)]) == 2
    assert "one per video" in capsys.readouterr().err


# ---------------------------------------------------------------------------------
# Rendered slide test


def test_slide_mu_k(rendered, slide_result):
    _, side, _ = rendered["slide"]
    r = slide_result
    assert abs(r.mu_k - side["mu_k"]) < 0.01
    assert abs(r.theta_deg - side["theta_deg"]) < 0.2
    assert r.accel_m_s2 == pytest.approx(side["accel_m_s2"], rel=0.02)
    assert abs(r.mu_k - side["mu_k"]) < 4 * r.mu_k_uncertainty + 0.002
    # The fit starts after the release (the robot is held until release_s).
    assert r.fit.t_start_s >= side["release_s"] - 0.05
    assert r.fit.rms < 0.3


def test_slide_outputs(slide_result, tmp_path):
    files = save_slide(slide_result, tmp_path)
    record = json.loads(files["json"].read_text())
    for key in ("theta_deg", "accel_m_s2", "mu_k", "theta_uncertainty_deg", "accel_m_s2_uncertainty", "mu_k_uncertainty", "provenance"):
        assert record[key] is not None
    assert record["accel_units"] == "m/s^2"


def test_multi_tilt_on_rendered_slides(rendered, slide_result):
    """Two rendered tilts without a scale give back the renderer's px/m and μk."""
    steep = analyze_slide(rendered["slide_steep"][0], SlideConfig(color="yellow"))
    assert math.isnan(steep.mu_k) and steep.to_dict()["accel_units"] == "px/s^2"
    shallow = dataclasses.replace(slide_result)
    fit = fit_multi_tilt([shallow, steep])
    assert fit.scale_px_per_m == pytest.approx(CAMERA["px_per_m"], rel=0.03)
    assert abs(fit.mu_k - rendered["slide"][1]["mu_k"]) < 0.01


# ---------------------------------------------------------------------------------
# Real footage: PhysTrack block sliding down a wooden board at four tilts


@pytest.fixture(scope="session")
def phystrack_slides(realdata):
    folder = realdata / "phystrack-incline"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return [analyze_slide(folder / f"SlidingFriction_R{k}.mp4", SlideConfig(color="green", fps=240.0)) for k in (1, 2, 3, 4)]


@pytest.mark.slow
def test_phystrack_slides_physics(phystrack_slides):
    thetas = [r.theta_deg for r in phystrack_slides]
    # SOURCE.md's rough Hough estimate: about 22, 24, 26.5, 28.7 degrees.
    assert np.allclose(thetas, [22.0, 24.1, 26.7, 28.9], atol=0.6)
    for r in phystrack_slides:
        # The block's path runs along the board's edge, and the fit leaves out the stop.
        assert abs(r.theta_motion_deg - r.theta_deg) < 0.5
        assert r.accel_px_s2 > 0 and r.fit.n_points >= 60
        assert r.fit.rms < 0.3
        assert r.fit.t_end_s < r.trajectory.loc[r.trajectory.s_px.idxmax(), "t_s"]
    accel = [r.accel_px_s2 for r in phystrack_slides]
    assert np.all(np.diff(accel) > 0)  # steeper, faster
    fit = fit_multi_tilt(phystrack_slides)
    # One pair of materials: the four tilts agree on μk within a few hundredths, and
    # the scale is that of a board ~0.7 m long spanning the 320-px frame.
    assert fit.mu_k_spread < 0.03
    assert 0.2 < fit.mu_k < 0.45
    assert 300 < fit.scale_px_per_m < 700


def test_sliding_path_ignores_a_static_object_and_stray_blobs(rng):
    """Target 1 follows the block, then latches onto stray blobs once it has left."""
    from wormtrack.incline.slide import _sliding_path

    n = 400
    frames = np.arange(n)
    t = frames / 240.0
    slide = (frames >= 50) & (frames < 250)
    s = 0.5 * 800.0 * np.clip(t - 50 / 240, 0, None) ** 2
    a = math.radians(28.0)
    x1 = np.where(frames < 250, 290 - s * math.cos(a), np.nan) + rng.normal(0, 0.1, n)
    y1 = np.where(frames < 250, 35 + s * math.sin(a), np.nan) + rng.normal(0, 0.1, n)
    # After the block is gone: a flickering blob in a corner, and one far away.
    stray = np.zeros(n, bool)
    stray[300::7] = True
    x1[stray], y1[stray] = 2.0 + rng.normal(0, 1, stray.sum()), 193.0 + rng.normal(0, 5, stray.sum())
    x1[320], y1[320] = 48.6, 2.2
    static = {"x_px": 5.0 + rng.normal(0, 0.3, n), "y_px": 230.0 + rng.normal(0, 0.3, n)}
    tracks = pd.concat([pd.DataFrame({"frame": frames, "t_s": t, "target": 0, **static}),
                        pd.DataFrame({"frame": frames, "t_s": t, "target": 1, "x_px": x1, "y_px": y1})]).sort_values(["frame", "target"])
    _, _, x, y, travel = _sliding_path(tracks, max_jump_px=6.0, max_gap_frames=5)
    seen = np.isfinite(x)
    assert np.array_equal(np.nonzero(seen)[0], np.arange(250))  # the block's run, strays left out
    assert travel == pytest.approx(float(np.hypot(np.ptp(x1[:250]), np.ptp(y1[:250]))))
    assert abs(abs(_motion_angle_of(x[slide], y[slide])) - 28.0) < 0.05


def _motion_angle_of(x, y):
    from wormtrack.incline.slide import _motion_angle

    return _motion_angle(x, y)[0]


def _shifted_frames(monkeypatch, shift_bgr):
    """Shift every decoded frame (the tracker's and the board's) by ``shift_bgr`` levels.

    Returns the list of backends used, so a test can check that both readers were hit.
    """
    from wormtrack import track, video

    original = video.iter_frames
    backends = []

    def shifted(*args, **kwargs):
        backends.append(kwargs.get("backend", "opencv"))
        for frame in original(*args, **kwargs):
            image = np.clip(np.asarray(frame.image).astype(np.int16) + np.asarray(shift_bgr, np.int16), 0, 255)
            yield frame._replace(image=image.astype(np.uint8))

    monkeypatch.setattr(video, "iter_frames", shifted)
    monkeypatch.setattr(track, "iter_frames", shifted)
    return backends


@pytest.mark.slow
@pytest.mark.parametrize("clip, shift_bgr", [(1, (-2, -2, -2)), (3, (0, -2, 0)), (4, (0, -2, 0))])
def test_phystrack_slide_is_stable_under_small_colour_changes(phystrack_slides, monkeypatch, clip, shift_bgr):
    """2-level colour changes once moved R4's board angle by 0.6° (stray blobs bent the
    path) and R1's acceleration by 20 % (a fit span chosen at the noise threshold)."""
    reference = phystrack_slides[clip - 1]
    backends = _shifted_frames(monkeypatch, shift_bgr)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = analyze_slide(reference.video, SlideConfig(color="green", fps=240.0))
    assert {"pyav", "opencv"} <= set(backends)  # tracker and board frames both shifted
    assert abs(r.theta_deg - reference.theta_deg) < 0.05
    assert abs(r.theta_motion_deg - r.theta_deg) < 0.5
    assert r.accel_px_s2 == pytest.approx(reference.accel_px_s2, rel=0.015)


@pytest.mark.slow
def test_phystrack_board_edge_under_the_block_across_decoders(phystrack_slides):
    """The edge under the block in single frames: both decoders, ±2 grey levels, within 0.1° of θ."""
    from wormtrack.video import iter_frames

    for r in phystrack_slides:
        tr = r.trajectory[r.trajectory["in_fit"]]
        rows = tr.iloc[[len(tr) // 3, 2 * len(tr) // 3]]
        wanted = {int(f): (float(x), float(y)) for f, x, y in zip(rows["frame"], rows["x_px"], rows["y_px"])}
        expected = float(np.median(r.settings["board_angles_deg"]))
        angles = []
        for backend in ("opencv", "pyav"):
            for frame in iter_frames(r.video, fps=240.0, backend=backend, threaded=False):
                if frame.index in wanted:
                    for shift in (-2, 2):
                        image = np.clip(frame.image.astype(np.int16) + shift, 0, 255).astype(np.uint8)
                        line = detect_board_line(image, expected_deg=expected, tolerance_deg=5.0, near_px=wanted[frame.index])
                        angles.append(line.tilt_deg)
                if frame.index >= max(wanted):
                    break
        assert len(angles) == 8
        assert np.max(np.abs(np.array(angles) - r.theta_deg)) < 0.1, (r.video, angles)


# ---------------------------------------------------------------------------------
# CLI


@pytest.mark.slow
def test_cli_tilt(rendered, tmp_path, capsys):
    video = rendered["tilt"][0]
    assert main(["incline", "tilt", str(video), "--out", str(tmp_path / "one")]) == 0
    record = json.loads((tmp_path / "one" / "tilt.json").read_text())
    assert abs(record["theta_star_deg"] - rendered["tilt"][1]["theta_star_deg"]) < 0.5
    assert (tmp_path / "one" / "tilt.csv").is_file() and (tmp_path / "one" / "tilt.png").is_file()
    assert "slipped at" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_slide_several_tilts(rendered, tmp_path, capsys):
    videos = [str(rendered["slide"][0]), str(rendered["slide_steep"][0])]
    assert main(["incline", "slide", *videos, "--color", "yellow", "--out", str(tmp_path)]) == 0
    fit = json.loads((tmp_path / "multi_tilt.json").read_text())
    assert fit["scale_px_per_m"] == pytest.approx(CAMERA["px_per_m"], rel=0.03)
    assert (tmp_path / "slide" / "slide.json").is_file() and (tmp_path / "slide_steep" / "slide.json").is_file()
    assert "multi-tilt fit" in capsys.readouterr().out


def test_cli_kinetic(tmp_path, capsys):
    assert main(["incline", "kinetic", "--force-n", "2.943", "--mass-kg", "0.4", "--mu-s", "1.0", "--out", str(tmp_path)]) == 0
    assert "μk = 0.7500" in capsys.readouterr().out
    assert json.loads((tmp_path / "kinetic.json").read_text())["mu_k"] == pytest.approx(0.75)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["incline", "kinetic", "--force-n", "1", "--mass-kg", "-1"], "--mass-kg must be positive"),
        (["incline", "slide", "missing.mp4", "--color", "green", "--out", "x"], "video not found"),
        (["incline", "tilt", "missing.mp4", "--out", "x"], "video not found"),
    ],
)
def test_cli_bad_input(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("wormtrack: error:") and message in err[0]


def test_cli_slide_needs_color(rendered, capsys):
    assert main(["incline", "slide", str(rendered["slide"][0]), "--out", "x"]) == 2
    assert "--color" in capsys.readouterr().err
