"""Ground-truthed videos of crawlers with any number of anchors: a two-anchor worm, an
N-segment peristaltic worm, a four-footed crawler that moves its diagonal feet in
pairs; seen from above or from the side, travelling in any direction on screen, with
coloured anchors or AprilTags on them.

The motion is a gait schedule (:func:`gait_schedule`): each anchor holds still, then
swings forward by one step along a slow-starting, slow-ending ramp, so its stance and
swing intervals are known exactly (:func:`anchor_truth`). Frames are drawn at
``OVERSAMPLE`` times the output resolution with sub-pixel shapes and averaged down
(``cv2.INTER_AREA``), so a shape's centroid in the output is its true centre to a few
hundredths of a pixel; a body joining the anchors, a textured floor and sensor noise
stand around them as they would in a lab.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import pandas as pd

from wormtrack.errors import check_all
from wormtrack.schema import FRAME, TIME

__all__ = ["CrawlerGait", "CrawlerClip", "gait_schedule", "anchor_truth", "render_crawler", "ANCHOR_NAMES"]

OVERSAMPLE = 4
_SHIFT = 4  # fractional bits of OpenCV's drawing coordinates

ANCHOR_NAMES = {
    "worm": ("back", "front"),
    "quadruped": ("rear_left", "rear_right", "front_left", "front_right"),
}
"""Default anchor names per kind, in the analysis' order (rows from the rear, left to right)."""

Kind = Literal["worm", "peristaltic", "quadruped"]


@dataclass(frozen=True)
class CrawlerGait:
    """A gait: which anchors swing when, how far.

    Attributes
    ----------
    kind : {"worm", "peristaltic", "quadruped"}
        ``worm``: two anchors, the front swings, then the back; ``peristaltic``:
        ``n_anchors`` segments swing one after another from the front; ``quadruped``:
        four feet, the diagonal pairs (front-left with rear-right) swing in turn.
    n_anchors : int
        Number of segments of a peristaltic worm (the other kinds fix it).
    period_s : float
        Duration of one gait cycle.
    swing_s : float
        Duration of one anchor's swing.
    step_m : float
        How far an anchor moves in one swing (so the crawler advances one step per cycle).
    n_cycles : int
        Cycles in the record.
    start_s : float
        Stance of every anchor before the first swing.
    spacing_m : float
        Distance between consecutive anchors (rows of feet) along the body.
    width_m : float
        Distance between left and right feet (quadruped).
    """

    kind: Kind = "worm"
    n_anchors: int = 2
    period_s: float = 2.0
    swing_s: float = 0.7
    step_m: float = 0.012
    n_cycles: int = 4
    start_s: float = 0.4
    spacing_m: float = 0.05
    width_m: float = 0.05

    def __post_init__(self):
        check_all([
            None if self.kind in ("worm", "peristaltic", "quadruped") else f"`kind` {self.kind!r} is not worm, peristaltic or quadruped",
            None if self.kind != "peristaltic" or self.n_anchors >= 2 else "a peristaltic worm needs `n_anchors` >= 2",
            None if 0 < self.swing_s < self.period_s else "`swing_s` must be in (0, `period_s`)",
            None if self.step_m > 0 and self.spacing_m > 0 and self.width_m > 0 else "lengths must be > 0",
            None if self.n_cycles >= 1 and self.start_s >= 0 else "`n_cycles` must be >= 1 and `start_s` >= 0",
        ], context="CrawlerGait")

    @property
    def names(self) -> tuple[str, ...]:
        if self.kind == "peristaltic":
            return tuple(f"segment_{i}" for i in range(self.n_anchors))
        return ANCHOR_NAMES[self.kind]

    @property
    def duration_s(self) -> float:
        return self.start_s + self.n_cycles * self.period_s + 0.3


def gait_schedule(gait: CrawlerGait) -> dict[str, list[tuple[float, float]]]:
    """Each anchor's swings as ``(start_s, end_s)``, and where each anchor sits on the body.

    Parameters
    ----------
    gait : CrawlerGait
        The gait.
    """
    names = gait.names
    if gait.kind == "worm":
        lags = {"front": 0.0, "back": 0.5}
    elif gait.kind == "quadruped":
        lags = {"front_left": 0.0, "rear_right": 0.0, "front_right": 0.5, "rear_left": 0.5}
    else:  # the wave runs from the front segment back
        lags = {name: (len(names) - 1 - i) / len(names) for i, name in enumerate(names)}
    return {name: [(gait.start_s + (k + lags[name]) * gait.period_s,
                    gait.start_s + (k + lags[name]) * gait.period_s + gait.swing_s) for k in range(gait.n_cycles)]
            for name in names}


def _body_offsets(gait: CrawlerGait) -> dict[str, tuple[float, float]]:
    """(along, across) of each anchor on the body at rest, metres; left of travel positive."""
    if gait.kind == "quadruped":
        half_l, half_w = gait.spacing_m / 2, gait.width_m / 2
        return {"rear_left": (-half_l, half_w), "rear_right": (-half_l, -half_w),
                "front_left": (half_l, half_w), "front_right": (half_l, -half_w)}
    names = gait.names
    return {name: ((i - (len(names) - 1) / 2) * gait.spacing_m, 0.0) for i, name in enumerate(names)}


def anchor_truth(gait: CrawlerGait, fps: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The exact motion: every anchor's position per frame, and its stance/swing intervals.

    Parameters
    ----------
    gait : CrawlerGait
        The gait.
    fps : float
        Frame rate.

    Returns
    -------
    positions : DataFrame
        ``frame, t_s, anchor, along_m, across_m``: on the body's line of travel, from
        where the body started (its centre at rest at 0).
    intervals : DataFrame
        ``anchor, state, first_frame, last_frame``: the frames of each swing from the
        last frame at rest before it to the first at rest after it.
    """
    t = np.arange(int(math.ceil(gait.duration_s * fps))) / fps
    offsets = _body_offsets(gait)
    rows, spans = [], []
    for name, swings in gait_schedule(gait).items():
        along = np.full_like(t, offsets[name][0])
        for start, end in swings:
            tau = np.clip((t - start) / (end - start), 0.0, 1.0)
            along += gait.step_m * 0.5 * (1 - np.cos(np.pi * tau))
            spans.append({"anchor": name, "state": "swing", "first_frame": int(math.floor(start * fps + 1e-9)),
                          "last_frame": int(math.ceil(end * fps - 1e-9))})
        rows.append(pd.DataFrame({FRAME: np.arange(len(t)), TIME: t, "anchor": name, "along_m": along,
                                  "across_m": offsets[name][1]}))
    return pd.concat(rows, ignore_index=True), pd.DataFrame(spans)


@dataclass(frozen=True)
class CrawlerClip:
    """A rendered crawler and its truth.

    Attributes
    ----------
    video : Path
        The H.264 file.
    positions : DataFrame
        :func:`anchor_truth`'s positions plus ``x_px, y_px``: each anchor's true centre
        in the image.
    intervals : DataFrame
        The true swing intervals (:func:`anchor_truth`).
    gait : CrawlerGait
        The gait rendered.
    px_per_m : float
        The image scale.
    angle_deg : float
        Travel direction on screen, counter-clockwise from +x.
    tag_ids : dict
        Anchor name -> AprilTag 36h11 id (tag style), else empty.
    """

    video: Path
    positions: pd.DataFrame
    intervals: pd.DataFrame
    gait: CrawlerGait
    px_per_m: float
    angle_deg: float
    tag_ids: dict[str, int]


def render_crawler(path: str | Path, gait: CrawlerGait = CrawlerGait(), *, view: Literal["top", "side"] = "top",
                   style: Literal["color", "tags"] = "color", angle_deg: float = 0.0, px_per_m: float = 2500.0,
                   size: tuple[int, int] = (640, 480), fps: float = 25.0, noise_dn: float = 1.5,
                   anchor_mm: float = 16.0, seed: int = 0, anchor_bgr: tuple[float, float, float] = (40.0, 40.0, 200.0),
                   blur_px: float = 0.0, light_gain: tuple[float, float] = (1.0, 1.0),
                   anchor_shape: Literal["disc", "square"] = "disc", floor: Literal["grain", "checker"] = "grain",
                   crf: int = 18, light_field: Callable[[int, tuple[int, int]], np.ndarray] | None = None) -> CrawlerClip:
    """Render a crawler's gait to a video with exact truth.

    Parameters
    ----------
    path : str or Path
        The video to write (``.mp4``); the truth goes beside it, ``NAME_truth.csv``
        (every anchor's position per frame, on the body's line and in the image) and
        ``NAME_intervals.csv`` (the swings' frames).
    gait : CrawlerGait
        What moves when.
    view : {"top", "side"}
        ``top``: anchors are discs (or tags) on a floor, the body a translucent band
        joining them; ``side``: anchors are blocks standing on a board's edge.
    style : {"color", "tags"}
        Red anchors, or AprilTag 36h11 tags (ids 0, 1, ... in the anchors' order) on
        white cards (top view only).
    angle_deg : float
        Travel direction on screen, counter-clockwise from +x (a side view is drawn
        horizontal: 0 or 180).
    px_per_m : float
        Scale of the floor in the image.
    size : (int, int)
        Width and height of the video (even).
    fps : float
        Frame rate.
    noise_dn : float
        Standard deviation of the sensor noise, 8-bit levels.
    anchor_mm : float
        Anchor diameter (disc), side (tag card) or length (block).
    seed : int
        Seed of the floor's texture and the noise.
    anchor_bgr : (float, float, float)
        Colour of the coloured anchors (``style="color"``), BGR 0-255.
    blur_px : float
        Standard deviation (output pixels) of a Gaussian blur of each frame before its
        noise (a lens out of focus, motion blur of a slow shutter); 0 for none.
    light_gain : (float, float)
        The scene's brightness at the first and the last frame (1 as drawn), changing
        linearly in between: light that dims or brightens during a record.
    anchor_shape : {"disc", "square"}
        Coloured anchors seen from above as discs or as square pads (side
        ``anchor_mm``, turned with the travel direction).
    floor : {"grain", "checker"}
        A grey floor with a fine grain, or a black-and-white checkerboard of 20 mm
        squares (the GeckoBot's calibration board) under a fainter grain.
    crf : int
        H.264 constant rate factor of the video (18 nearly lossless; 28 a phone's or
        a streaming site's compression).
    light_field : callable, optional
        ``light_field(k, (width, height))`` gives frame ``k``'s light as a gain that
        broadcasts to ``(height, width, 3)`` BGR (a number, a per-channel triple, a
        per-pixel map), applied with ``light_gain``: a flicker, a colour cast, a shadow.
    """
    from wormtrack.outputs import save_csv
    from wormtrack.video import write_video

    check_all([
        None if view in ("top", "side") else f"`view` {view!r} is not top or side",
        None if style in ("color", "tags") else f"`style` {style!r} is not color or tags",
        None if style != "tags" or view == "top" else "tags are drawn in the top view only",
        None if view != "side" or angle_deg in (0.0, 180.0) else "a side view travels at 0 or 180 degrees",
        None if px_per_m > 0 and fps > 0 and anchor_mm > 0 else "`px_per_m`, `fps` and `anchor_mm` must be > 0",
        None if size[0] % 2 == 0 and size[1] % 2 == 0 else "`size` must be even",
        None if blur_px >= 0 else "`blur_px` must be >= 0",
        None if min(light_gain) > 0 else "`light_gain` must be > 0",
        None if len(anchor_bgr) == 3 and all(0 <= c <= 255 for c in anchor_bgr) else "`anchor_bgr` must be three levels 0-255",
        None if anchor_shape in ("disc", "square") else f"`anchor_shape` {anchor_shape!r} is not disc or square",
        None if floor in ("grain", "checker") else f"`floor` {floor!r} is not grain or checker",
        None if isinstance(crf, int) and 0 <= crf <= 51 else "`crf` must be an integer 0-51",
    ], context="render_crawler")
    rng = np.random.default_rng(seed)
    truth, intervals = anchor_truth(gait, fps)
    a = math.radians(angle_deg)
    direction = np.array([math.cos(a), -math.sin(a)])
    left = np.array([direction[1], -direction[0]])
    travel = gait.n_cycles * gait.step_m
    # The body's centre crosses the middle of the frame halfway through the record.
    origin = np.array([(size[0] - 1) / 2, (size[1] - 1) / 2]) - px_per_m * direction * travel / 2
    if view == "side":
        origin[1] += 0.15 * size[1]
    xy = origin + px_per_m * (np.outer(truth["along_m"], direction) + np.outer(truth["across_m"], left))
    truth = truth.assign(x_px=xy[:, 0], y_px=xy[:, 1])
    names = gait.names
    tag_ids = {name: i for i, name in enumerate(names)} if style == "tags" else {}
    floor_image = _floor(size, view, origin, rng, checker_px=20e-3 * px_per_m if floor == "checker" else None)
    fine_floor = cv2.resize(floor_image, (size[0] * OVERSAMPLE, size[1] * OVERSAMPLE), interpolation=cv2.INTER_NEAREST)
    wide = {name: truth[truth["anchor"] == name][["x_px", "y_px"]].to_numpy() for name in names}
    n_frames = int(truth[FRAME].max()) + 1
    tags = {name: _tag_image(i) for name, i in tag_ids.items()}
    anchor_px = anchor_mm * 1e-3 * px_per_m
    # Sensor noise: a few fields drawn once, each frame a random shift of one (a fresh
    # field per frame costs more than drawing the crawler).
    noise = [rng.normal(0.0, noise_dn, (size[1] + 16, size[0] + 16, 3)).astype(np.float32) for _ in range(5)]

    look = _Look(anchor_bgr, blur_px, light_gain, n_frames, anchor_shape, light_field, size)

    def frames():
        for k in range(n_frames):
            centres = {name: wide[name][k] for name in names}
            dx, dy = rng.integers(0, 17, 2)
            field = noise[k % len(noise)][dy:dy + size[1], dx:dx + size[0]]
            yield _draw(floor_image, fine_floor, centres, names, view, style, tags, direction, anchor_px, field, look, k)

    write_video(path, frames(), fps, crf=crf)
    stem = Path(path).with_suffix("")
    save_csv(Path(f"{stem}_truth.csv"), truth)
    save_csv(Path(f"{stem}_intervals.csv"), intervals)
    return CrawlerClip(video=Path(path), positions=truth, intervals=intervals, gait=gait, px_per_m=px_per_m,
                       angle_deg=angle_deg, tag_ids=tag_ids)


def _floor(size, view, origin, rng, *, checker_px: float | None = None) -> np.ndarray:
    w, h = size
    grain = cv2.GaussianBlur(rng.normal(0, 1, (h // 4, w // 4)).astype(np.float32), (0, 0), 1.5)
    grain = cv2.resize(grain, (w, h), interpolation=cv2.INTER_LINEAR)
    grain = grain / (grain.std() + 1e-9)
    if checker_px is None:
        floor = np.clip(118 + 10 * grain, 0, 255).astype(np.float32)
    else:
        ys, xs = np.mgrid[0:h, 0:w]
        dark = ((xs // checker_px).astype(int) + (ys // checker_px).astype(int)) % 2 == 1
        floor = np.clip(np.where(dark, 40.0, 215.0) + 4 * grain, 0, 255).astype(np.float32)
    floor = np.repeat(floor[..., None], 3, axis=2) * np.array([0.95, 1.0, 1.05], np.float32)
    if view == "side":  # a backdrop above the board's edge
        edge = int(round(origin[1]))
        floor[:edge] = np.array([200.0, 204.0, 206.0], np.float32)
    return floor


def _tag_image(tag_id: int) -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    bits = cv2.aruco.generateImageMarker(dictionary, tag_id, 8)
    card = np.full((10, 10), 255, np.uint8)  # one white cell of quiet zone around the tag
    card[1:9, 1:9] = bits
    return card


def _fixed(p) -> tuple[int, int]:
    """A fine-pixel point in OpenCV's fixed-point drawing coordinates."""
    return int(round(p[0] * (1 << _SHIFT))), int(round(p[1] * (1 << _SHIFT)))


def _to_fine(p: np.ndarray) -> np.ndarray:
    # Pixel centres at integers: fine pixel (i + 0.5) / S - 0.5 is coarse pixel i's sample.
    return (p + 0.5) * OVERSAMPLE - 0.5


@dataclass(frozen=True)
class _Look:
    """How the frames are drawn beyond the geometry: anchor colour, blur, light."""

    anchor_bgr: tuple[float, float, float]
    blur_px: float
    light_gain: tuple[float, float]
    n_frames: int
    shape: str = "disc"
    light_field: Callable[[int, tuple[int, int]], np.ndarray] | None = None
    size: tuple[int, int] = (0, 0)

    def gain(self, k: int):
        first, last = self.light_gain
        gain = np.float32(first + (last - first) * k / max(1, self.n_frames - 1))
        if self.light_field is not None:
            gain = gain * np.asarray(self.light_field(k, self.size), np.float32)
        return gain


def _draw(floor, fine_floor, centres, names, view, style, tags, direction, anchor_px, noise, look: _Look,
          k: int) -> np.ndarray:
    """One frame: the crawler drawn at OVERSAMPLE x in a window around it, averaged down, noise added."""
    h, w = floor.shape[:2]
    allxy = np.array([centres[n] for n in names])
    reach = anchor_px + 4
    x0, y0 = (max(0, int(math.floor(v - reach))) for v in allxy.min(axis=0))
    x1, y1 = min(w, int(math.ceil(allxy[:, 0].max() + reach))), min(h, int(math.ceil(allxy[:, 1].max() + reach)))
    fine = fine_floor[y0 * OVERSAMPLE:y1 * OVERSAMPLE, x0 * OVERSAMPLE:x1 * OVERSAMPLE].copy()
    corner = np.array([x0, y0], float)
    pts = {name: _to_fine(np.asarray(centres[name]) - corner) for name in names}
    scale = 1 << _SHIFT
    body = np.array([pts[n] for n in names])
    if view == "top":
        # The body: a pale band through the anchors (the silicone torso), drawn under them.
        thickness = max(1, int(round(0.6 * anchor_px * OVERSAMPLE)))
        order = np.argsort(body @ direction)
        for i, j in zip(order[:-1], order[1:]):
            cv2.line(fine, _fixed(body[i]), _fixed(body[j]), (214, 208, 196), thickness, cv2.LINE_8, _SHIFT)
    radius = 0.5 * anchor_px * OVERSAMPLE
    for name in names:
        c = pts[name]
        if style == "tags":
            _paste_tag(fine, tags[name], c, direction, anchor_px * OVERSAMPLE)
        elif view == "top" and look.shape == "square":
            left = np.array([direction[1], -direction[0]])
            corners = [c + radius * (a * direction + b * left) for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
            cv2.fillPoly(fine, [np.array([_fixed(p) for p in corners], np.int32)], look.anchor_bgr, cv2.LINE_8, _SHIFT)
        elif view == "top":
            cv2.circle(fine, _fixed(c), int(round(radius * scale)), look.anchor_bgr, -1, cv2.LINE_8, _SHIFT)
        else:  # a block standing on the board's edge, its centre at mid-height
            half = np.array([radius, 0.6 * radius])
            cv2.rectangle(fine, _fixed(c - half), _fixed(c + half), look.anchor_bgr, -1, cv2.LINE_8, _SHIFT)
    frame = floor.copy()
    frame[y0:y1, x0:x1] = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    if look.blur_px > 0:
        frame = cv2.GaussianBlur(frame, (0, 0), look.blur_px)
    frame = frame * look.gain(k) + noise
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


def _paste_tag(fine: np.ndarray, card: np.ndarray, centre: np.ndarray, direction: np.ndarray, side_px: float) -> None:
    """Warp a tag card, its top edge facing the travel direction's left, centred at ``centre`` (fine pixels)."""
    n = card.shape[0]
    cell = side_px / n
    left = np.array([direction[1], -direction[0]])
    # card (col, row) -> image: columns run along the travel direction, rows from left to right.
    m = np.column_stack([direction * cell, -left * cell])
    offset = centre - m @ np.array([(n - 1) / 2, (n - 1) / 2])
    # Only the card's own window is warped (its half-diagonal around the centre).
    reach = int(math.ceil(side_px * 0.75)) + 2
    h, w = fine.shape[:2]
    x0, y0 = max(0, int(centre[0]) - reach), max(0, int(centre[1]) - reach)
    x1, y1 = min(w, int(centre[0]) + reach), min(h, int(centre[1]) + reach)
    affine = np.column_stack([m, offset - [x0, y0]]).astype(np.float64)
    warped = cv2.warpAffine(card.astype(np.float32), affine, (x1 - x0, y1 - y0), flags=cv2.INTER_NEAREST,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    inside = warped >= 0
    fine[y0:y1, x0:x1][inside] = warped[inside, None]
