"""The seeded tracker's colour cue: a foot of one coloured body, its leg turning, walking
over a black-and-white checkerboard (the 2018 GeckoBot's case), against its known path."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from wormtrack.analyze_anchors import SEEDED_ANCHORS
from wormtrack.follow import FollowConfig, choose_cue, follow_seeds, segment_around

OVERSAMPLE = 4


def _foot_over_a_checkerboard(n_frames=40, seed=0):
    """A red-brown foot (a disc) at the end of a leg of the same colour that turns as it
    walks up and right over 28-px black and white squares; the foot's true centres."""
    rng = np.random.default_rng(seed)
    h, w, s = 200, 240, OVERSAMPLE
    ys, xs = np.mgrid[0:h * s, 0:w * s]
    board = np.where((xs // (28 * s) + ys // (28 * s)) % 2 == 0, 225.0, 25.0)
    frames, truth = [], []
    for k in range(n_frames):
        cx, cy = 60 + 2.1 * k, 150 - 1.3 * k
        angle = math.radians(30 + 1.5 * k)
        fine = np.repeat(board[..., None], 3, axis=2)
        end = (cx + 60 * math.cos(angle), cy - 60 * math.sin(angle))
        cv2.line(fine, (int(cx * s), int(cy * s)), (int(end[0] * s), int(end[1] * s)), (60, 70, 150), 9 * s)
        cv2.circle(fine, (int(round((cx + 0.5) * s - 0.5)), int(round((cy + 0.5) * s - 0.5))), 10 * s, (45, 55, 120), -1)
        image = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA) + rng.normal(0.0, 2.0, (h, w, 3))
        frames.append((k, np.clip(image, 0, 255).astype(np.uint8)))
        truth.append((cx, cy))
    return frames, np.array(truth)


def _follow(frames, truth, cue):
    config = FollowConfig(cue=cue, update_rate=0.0, min_reach_radii=0.5)
    table = follow_seeds(frames, [tuple(truth[0])], config=config).table
    ok = table["ok"].to_numpy() == 1
    return ok, np.hypot(table["x_px"].to_numpy() - truth[:, 0], table["y_px"].to_numpy() - truth[:, 1])


def test_a_coloured_foot_over_a_checkerboard_is_followed_by_its_chroma():
    frames, truth = _foot_over_a_checkerboard()
    extent = segment_around(frames[0][1], tuple(truth[0]))
    assert choose_cue(frames[0][1], extent, FollowConfig(cue="auto")) == "chroma"
    ok, error = _follow(frames, truth, "auto")
    assert ok.all()
    assert error.max() < 1.5 and np.sqrt(np.mean(error**2)) < 1.0, error
    # The colour image's correlation is ruled by the squares' black and white: it jumps off the foot.
    ok, error = _follow(frames, truth, "bgr")
    assert not ok.all() or error[ok].max() > 10


def test_a_grey_object_keeps_the_colour_image():
    frames, truth = _foot_over_a_checkerboard(n_frames=1)
    grey = frames[0][1].mean(axis=2, keepdims=True).repeat(3, axis=2).astype(np.uint8)
    extent = segment_around(grey, tuple(truth[0]))
    assert choose_cue(grey, extent, FollowConfig(cue="auto")) == "bgr"
    assert choose_cue(grey, extent, FollowConfig(cue="chroma")) == "chroma"


def test_a_seed_beside_the_foot_is_lost_with_it_not_left_on_the_checkerboard():
    frames, truth = _foot_over_a_checkerboard()
    # 12 px down-left of the foot's centre (its radius is 10 px): the template is part foot,
    # part squares, and the squares alone still match it well once the foot has walked on.
    seed = (truth[0][0] - 8.5, truth[0][1] + 8.5)

    def follow(keep_colour):
        table = follow_seeds(frames, [seed], config=dataclasses.replace(SEEDED_ANCHORS, keep_colour=keep_colour)).table
        ok = table["ok"].to_numpy() == 1
        return ok, np.hypot(table["x_px"].to_numpy() - truth[:, 0], table["y_px"].to_numpy() - truth[:, 1])

    ok, error = follow(0.0)  # without the colour check: the checkerboard, reported as seen
    assert (ok & (error > 20)).sum() >= 30
    with pytest.warns(UserWarning, match="lost the seed's colour"):
        ok, error = follow(SEEDED_ANCHORS.keep_colour)
    assert not (ok & (error > 20)).any(), error[ok]
    assert ok.mean() < 0.2
