"""Colour anchors under a light that changes during the record (:mod:`wormtrack.lighting`):
renders with exact truth under dimming, brightening, flicker, a colour cast and a passing
shadow, and a marker whose own colour changes (lost, not followed)."""

from __future__ import annotations

import numpy as np
import pytest

from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors
from wormtrack.blobs import ColorModel
from wormtrack.calibrate import ScaleSources
from wormtrack.lighting import SceneLight
from wormtrack.synth.crawlers import CrawlerGait, render_crawler
from wormtrack.synth.lights import colour_cast, flicker, passing_shadow
from wormtrack.track import TrackConfig, track_targets
from wormtrack.video_write import write_video

PX_PER_M = 2000.0
FPS = 25.0
# Two full cycles and the start of a third: one regular cycle between them.
GAIT = CrawlerGait(kind="quadruped", step_m=0.016, n_cycles=2)
N_FRAMES = 120

LIGHTS = {
    "dims to 55 %": {"light_gain": (1.0, 0.55)},
    "brightens to 150 %": {"light_gain": (1.0, 1.5)},
    "flickers +-15 %": {"light_field": flicker(0.15, seed=1)},
    "drifts to a cool cast": {"light_field": colour_cast((1.3, 1.0, 0.75), n_frames=N_FRAMES)},
    "a shadow passes": {"light_field": passing_shadow(0.5, n_frames=N_FRAMES)},
}


@pytest.mark.slow
@pytest.mark.parametrize("light", list(LIGHTS))
def test_coloured_feet_keep_their_truth_as_the_light_changes(tmp_path, light):
    clip = render_crawler(tmp_path / "quad.mp4", GAIT, px_per_m=PX_PER_M, size=(352, 272), fps=FPS, angle_deg=20.0,
                          seed=5, **LIGHTS[light])
    names = tuple(GAIT.names)
    config = AnchorConfig(anchors="color:4", names=names, scale=ScaleSources(px_per_m=PX_PER_M), use_sidecar=False,
                          progress=False)
    analysis = analyze_anchors(clip.video, config)
    order = analysis.positions.attrs["order"]
    swings = analysis.gait.intervals[analysis.gait.intervals["state"] == "swing"]
    for name in names:
        tracks = analysis.tracks[analysis.tracks["target"] == order[name]].set_index("frame")
        truth = clip.positions[clip.positions["anchor"] == name].set_index("frame").loc[tracks.index]
        assert tracks["ok"].all(), f"{name} lost in {int((tracks['ok'] == 0).sum())} frames"
        error_m = np.hypot(tracks["x_px"] - truth["x_px"], tracks["y_px"] - truth["y_px"]) / PX_PER_M
        assert np.sqrt(np.mean(error_m**2)) <= 0.2e-3  # the target on clean footage
        found = swings[swings["anchor"] == name]
        true = clip.intervals[clip.intervals["anchor"] == name]
        assert len(found) == len(true)
        assert np.abs(np.rint(found["t_start_s"].to_numpy() * FPS) - true["first_frame"].to_numpy()).max() <= 1
        assert np.abs(np.rint(found["t_end_s"].to_numpy() * FPS) - true["last_frame"].to_numpy()).max() <= 1
    assert int(analysis.gait.cycles["regular"].astype(bool).sum()) == GAIT.n_cycles - 1


def _disc_scene(k: int, colours: list[tuple[int, int, int]], gain: float, rng) -> np.ndarray:
    """A grey textured floor under a light ``gain``, two discs moving right at 2 px a frame."""
    floor = np.clip(120 + rng.normal(0, 6, (120, 200, 1)), 0, 255) * np.ones(3)
    frame = floor.copy()
    yy, xx = np.mgrid[:120, :200]
    for i, colour in enumerate(colours):
        inside = (xx - (40 + 2 * k)) ** 2 + (yy - (35 + 50 * i)) ** 2 <= 12**2
        frame[inside] = colour
    return np.clip(np.rint(frame * gain + rng.normal(0, 1.5, frame.shape)), 0, 255).astype(np.uint8)


def test_a_marker_that_changes_colour_is_lost_while_its_twin_is_followed_in_dimming_light(tmp_path):
    rng = np.random.default_rng(0)
    red, blue = (40, 40, 200), (200, 60, 40)
    # The light dims from 100 to 60 % over 40 frames; from frame 20 the lower disc is blue.
    frames = [_disc_scene(k, [red, red if k < 20 else blue], 1.0 - 0.4 * k / 39, rng) for k in range(40)]
    video = write_video(tmp_path / "discs.mp4", frames, FPS)
    tracks = track_targets(video, TrackConfig(n_targets=2, color=ColorModel((170, 120, 110), (8, 255, 255), name="red"),
                                              order="y"))
    upper, lower = (tracks[tracks["target"] == t].set_index("frame") for t in (0, 1))
    assert upper["ok"].all()
    np.testing.assert_allclose(upper["x_px"], 40 + 2 * upper.index.to_numpy(), atol=0.3)
    assert lower["ok"].loc[:19].all() and not lower["ok"].loc[20:].any()


def test_scene_light_undoes_a_dim_tinted_light_and_leaves_a_steady_one_alone(rng):
    reference = np.clip(rng.normal(120, 8, (200, 260, 3)), 0, 255).astype(np.uint8)
    reference[80:110, 100:130] = (40, 40, 200)  # a red marker: not background
    red = ColorModel((170, 120, 110), (8, 255, 255), name="red")
    light = SceneLight.from_frame(reference, red, origin=(10, 20))
    window = (slice(30, 190), slice(40, 220))  # frame rows 50-209, columns 50-229
    gain = np.array([0.7, 0.6, 0.5])  # dimmer and warmer
    now = reference.copy()
    now[100:130, 150:180] = (40, 40, 200)  # the marker moved
    now = np.clip(np.rint(now * gain), 0, 255).astype(np.uint8)
    patch = now[window]
    box = red.mask(np.zeros_like(patch))  # nothing in the box as the window is
    seen = light.in_reference_light(patch, (50, 50), red, box)
    assert seen is not None
    background = np.ones(patch.shape[:2], bool)
    background[70:100, 110:140] = background[50:80, 60:90] = False
    difference = seen.astype(float)[background] - reference[window].astype(float)[background]
    assert np.abs(np.median(difference, axis=0)).max() <= 1.0
    np.testing.assert_allclose(seen[85, 125], (40, 40, 200), atol=4)  # the marker's own colour, back
    steady = np.clip(reference.astype(float) + rng.normal(0, 1.5, reference.shape), 0, 255).astype(np.uint8)
    assert light.in_reference_light(steady[window], (50, 50), red, red.mask(np.zeros_like(patch))) is None
    # A window beyond the reference: no measure of its light, nothing changed.
    assert light.in_reference_light(patch, (0, 0), red, box) is None
