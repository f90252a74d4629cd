"""Automatic acquisition: the right objects, on footage made unlike the samples, or a refusal."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from wormtrack.acquire import AcquireConfig, AcquisitionError, acquire_targets, acquire_video
from wormtrack.follow import parse_seeds
from wormtrack.analyze import AnalysisConfig, analyze_video
from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.plots import plot_acquisition
from wormtrack.synth import CameraConfig, RenderConfig, StaticProp, render_experiment, simulate_crawl
from wormtrack.track import TrackConfig, track_targets

SIZE = (320, 180)
PX_PER_M = 800.0
DURATION_S = 3.4  # the front casing moves at ~0.6-1.1 s, the back one at ~2.4-3.0 s
SEEDS = (11, 12)
FPS = 15.0  # few frames: acquisition, not the stride statistics, is tested


def _condition(name: str, seed: int) -> tuple[dict, dict]:
    """Scene and render options of one condition; hues, sizes and places vary with the seed."""
    rng = np.random.default_rng([seed, 7])

    def jitter(rgb, spread):
        return tuple(int(np.clip(v + rng.uniform(-spread, spread), 0, 255)) for v in rgb)

    if name == "wood_warm":  # yellow casings on wood grain under tungsten-like light
        warm = (1.12 + rng.uniform(0, 0.08), 1.0, 0.72 + rng.uniform(0, 0.08))
        return {"surface": "wood", "surface_rgb": jitter((185, 135, 70), 15)}, {"white_balance": warm}
    if name == "benchtop_hue":  # a benchtop of about the casings' hue
        return {"surface": "benchtop", "surface_rgb": jitter((200, 160, 70), 15)}, {}
    if name == "static_things":  # a yellow box on the wall and an orange frame round the view, never moving
        x0 = 0.05 + rng.uniform(0, 0.1)
        box = StaticProp(jitter((240, 200, 30), 10), (x0, 0.08, x0 + 0.08 + rng.uniform(0, 0.04), 0.3))
        frame = StaticProp(jitter((230, 120, 20), 10), kind="frame", width_px=8 + rng.uniform(0, 4))
        return {"surface": "hdpe", "props": (box, frame)}, {}
    if name == "hand_exposure":  # a hand crossing, seen by an auto-exposing camera, with sensor noise
        start = 1.2 + rng.uniform(0, 0.8)
        return {"surface": "hdpe"}, {"occlusion_s": (start, start + 0.8), "auto_exposure": 0.12 + rng.uniform(0, 0.06),
                                     "noise_sigma": 2.0}
    raise KeyError(name)


CONDITIONS = ("wood_warm", "benchtop_hue", "static_things", "hand_exposure")


def _render(folder: Path, name: str, seed: int) -> Path:
    scene_options, render_options = _condition(name, seed)
    experiment = simulate_crawl(scene_options.pop("surface"), "forward", DURATION_S)
    experiment = dataclasses.replace(experiment, scene=dataclasses.replace(experiment.scene, **scene_options))
    camera = CameraConfig(size=SIZE, px_per_m=PX_PER_M, fps=FPS)
    render = RenderConfig(preset="veryfast", seed=seed, **render_options)
    return render_experiment(folder / f"{name}_{seed}.mp4", experiment, camera, render, progress=False).video


@pytest.fixture(scope="session")
def renders(tmp_path_factory) -> dict[tuple[str, int], Path]:
    folder = tmp_path_factory.mktemp("acquire")
    return {(name, seed): _render(folder, name, seed) for name in CONDITIONS for seed in SEEDS}


def _analyse(video: Path, **settings):
    with warnings.catch_warnings():
        # A 3.4 s clip holds no complete stride: that warning is not what is tested.
        warnings.simplefilter("ignore")
        return analyze_video(video, AnalysisConfig(px_per_m=PX_PER_M, use_sidecar=False, progress=False, **settings))


def _rmse_mm(analysis, video: Path) -> dict[str, tuple[float, float]]:
    truth = pd.read_csv(str(video.with_suffix("")) + "_truth.csv")
    merged = analysis.trajectory.merge(truth, on="frame", suffixes=("", "_true"))
    out = {}
    for which in ("back", "front"):
        visible = merged[f"{which}_occluded"] == 0
        seen = merged[f"{which}_ok"] == 1
        error = (merged[f"{which}_x_m"] - merged[f"{which}_x_m_true"])[seen & visible]
        out[which] = (1e3 * float(np.sqrt(np.mean(error**2))), float(seen[visible].mean()))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", CONDITIONS)
def test_only_a_scale_finds_the_casings_or_refuses(renders, name, seed):
    """Given only px/m: the right two casings (RMSE <= 0.3 mm), or one line saying what was seen."""
    video = renders[(name, seed)]
    try:
        analysis = _analyse(video)
    except InputError as error:
        message = str(error)
        assert "\n" not in message and ("found" in message or "casing" in message), message
        # Conditions where the colour separates must not be refused.
        assert name == "benchtop_hue", message
        return
    errors = _rmse_mm(analysis, video)
    print(name, seed, errors, analysis.summary["tracking"]["color"])
    for which, (rmse, seen) in errors.items():
        assert rmse <= 0.3, (which, rmse)
        assert seen >= 0.95, (which, seen)
    chosen = analysis.acquisition.chosen
    assert [c.label for c in chosen] == ["back", "front"]
    assert analysis.summary["tracking"]["acquisition"]["evidence"] == "motion"


@pytest.mark.slow
def test_seeds_pick_the_casings_and_set_the_front(renders):
    video = renders[("static_things", SEEDS[0])]
    automatic = _analyse(video)
    back, front = (c for c in automatic.acquisition.chosen)
    seeds = f"{back.x_px:.0f},{back.y_px:.0f};{front.x_px:.0f},{front.y_px:.0f}"
    seeded = _analyse(video, seeds=seeds)
    assert seeded.acquisition.evidence == "seeds"
    for which, (rmse, seen) in _rmse_mm(seeded, video).items():
        assert rmse <= 0.3 and seen >= 0.95, (which, rmse, seen)
    with pytest.raises(InputError, match="front casing on the left"):
        _analyse(video, seeds=f"{front.x_px:.0f},{front.y_px:.0f};{back.x_px:.0f},{back.y_px:.0f}", front_side="right")
    # A seed on the static yellow box is honoured (it was asked for), a seed on the bare wall refused.
    with pytest.raises(InputError, match="no compact blob of one colour at the seeds"):
        _analyse(video, seeds=f"{back.x_px:.0f},{back.y_px:.0f};{SIZE[0] // 2},20")


@pytest.mark.slow
def test_cli_writes_targets_png_and_takes_seeds(renders, tmp_path, capsys):
    video = renders[("wood_warm", SEEDS[0])]
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["analyze", str(video), "--px-per-m", str(PX_PER_M), "--no-sidecar", "--out", str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    picture = cv2.imread(str(out / "targets.png"))
    assert picture is not None and picture.shape[0] > 100
    record = json.loads((out / "summary.json").read_text())["tracking"]["acquisition"]
    assert [c["label"] for c in record["chosen"]] == ["back", "front"]
    assert "targets.png" in json.loads((out / "summary.json").read_text())["files"]
    code = main(["analyze", str(video), "--px-per-m", str(PX_PER_M), "--no-sidecar", "--out", str(out),
                 "--seed", "5,5", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("wormtrack: error:") and "two seeds" in err and err.count("\n") == 1


# ---------------------------------------------------------------------------------
# Drawn frames: motion, shape, border and ambiguity


def _disc(image, x, y, r, colour):
    yy, xx = np.mgrid[: image.shape[0], : image.shape[1]]
    image[(xx - x) ** 2 + (yy - y) ** 2 <= r * r] = colour
    return image


YELLOW_BGR = (30, 200, 235)


def _scene(n_frames: int, movers, statics=(), size=(120, 200), border=None):
    frames = []
    for f in range(n_frames):
        image = np.full(size + (3,), 120, np.uint8)
        image += (np.arange(size[1]) % 7).astype(np.uint8)[None, :, None]  # some texture
        if border is not None:
            image[:6], image[-6:], image[:, :6], image[:, -6:] = border, border, border, border
        for x, y, r in statics:
            _disc(image, x, y, r, YELLOW_BGR)
        for x0, y0, vx, r in movers:
            _disc(image, x0 + vx * f, y0, r, YELLOW_BGR)
        frames.append(image)
    return frames


def test_the_moving_object_not_the_static_one():
    frames = _scene(12, movers=[(40, 80, 4, 7)], statics=[(150, 30, 8)], border=(20, 20, 20))
    found = acquire_targets(frames, AcquireConfig(n_targets=1, color="auto"))
    (chosen,) = found.chosen
    assert abs(chosen.y_px - 80) < 1 and abs(chosen.x_px - 40) < 1
    assert any(c.reason and "never moves" in c.reason for c in found.rejected)
    fig = plot_acquisition(found.with_labels(["0"]), title="drawn")
    assert len(fig.axes) == 2


def test_equally_good_candidates_are_refused():
    frames = _scene(12, movers=[(30, 40, 3, 7), (30, 85, 4, 7), (150, 60, -3, 7)])
    with pytest.raises(AcquisitionError, match="found 3 moving yellow objects of similar colour") as caught:
        acquire_targets(frames, AcquireConfig(n_targets=2, color="auto:yellow"))
    assert caught.value.n_found == 3
    with pytest.raises(AcquisitionError, match="found 1 moving yellow object where 2 were asked for"):
        acquire_targets(_scene(12, movers=[(30, 40, 3, 7)]), AcquireConfig(n_targets=2, color="auto:yellow"))


def test_settings_are_checked():
    with pytest.raises(InputError, match="2 seeds given for 1 targets"):
        AcquireConfig(n_targets=1, seeds="1,2;3,4")
    with pytest.raises(InputError, match="bad seeds"):
        parse_seeds("1,2;3")
    assert parse_seeds("10.5,20; 30,40") == ((10.5, 20.0), (30.0, 40.0))


# ---------------------------------------------------------------------------------
# Real footage


@pytest.mark.slow
def test_geckobot_never_the_static_dark_frame(realdata):
    """The 2019 GeckoBot clip: the dark frame round the board never moves and touches the
    border; whatever is chosen (or refused) is not it."""
    path = realdata / "geckobot" / "geckobot_frontiers2019_v40_std_incl00.mp4"
    try:
        found = acquire_video(path, AcquireConfig(n_targets=1, color="auto"))
    except AcquisitionError as error:
        assert "found" in str(error)
        return
    (chosen,) = found.chosen
    x, y, w, h = chosen.bbox
    assert chosen.moved_px > 5 and x > 0 and y > 0 and x + w < 640 and y + h < 480


@pytest.mark.parametrize("clip", ["uniform-motion-ball-slow", "uniform-motion-ball-fast"])
@pytest.mark.slow
def test_ball_clips_follow_the_ball_or_refuse(realdata, clip):
    folder = realdata / "tracker-osp"
    marks = pd.read_csv(folder / f"{clip}_groundtruth.csv")
    try:
        tracks = track_targets(folder / f"{clip}.mp4", TrackConfig(n_targets=1, color="auto"), progress=False)
    except InputError as error:
        assert "could not learn" in str(error) and "\n" not in str(error)
        return
    merged = marks.merge(tracks, left_on="video_frame", right_on="frame", suffixes=("_mark", ""))
    # Tracker's pixel centres sit at i + 0.5.
    d = np.hypot(merged.x_px - (merged.x_px_mark - 0.5), merged.y_px - (merged.y_px_mark - 0.5))
    assert np.sqrt(np.nanmean(d**2)) <= 3.0


@pytest.mark.slow
def test_cli_track_writes_targets_png(realdata, tmp_path, capsys):
    out = tmp_path / "carts"
    code = main(["track", str(realdata / "tracker-osp" / "two-carts.mp4"), "--targets", "2", "--color", "auto", "--out", str(out),
                 "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert cv2.imread(str(out / "targets.png")) is not None
    record = json.loads((out / "tracks.json").read_text())["acquisition"]
    assert [c["label"] for c in record["chosen"]] == ["0", "1"]
    assert record["color"]["name"] == "learnt"
