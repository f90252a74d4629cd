"""Linking colour detections from frame to frame into targets that keep their identities.

Each target's position is predicted at constant velocity and the detections of
:func:`wormtrack.blobs.detect_blobs` are assigned to the targets by distance
(:func:`assign_min_cost`, ``scipy.optimize.linear_sum_assignment``); a blob that
swallows two predicted targets (a crossing) is given to neither, and a target unseen
for a while is looked for again over the whole frame.

Speed: decoding is the limit, so frames are decoded in a background thread
(:func:`wormtrack.video.iter_frames`) and kept in their 4:2:0 planes
(:class:`wormtrack.frames.LazyImage`), while the linker converts and searches only small
windows around each target's predicted position; the full frame is searched (and
converted) only to acquire targets and to recover lost ones. About 0.25 ms of CPU per
target and frame at 720p, against ≈ 1.2 ms to decode and convert the frame.

:func:`assign_min_cost` is the one assignment of the package: the seeded tracker
(:mod:`wormtrack.follow`) assigns its targets with it too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment

from wormtrack.blobs import Blob, ColorModel, detect_blobs
from wormtrack.lighting import SceneLight
from wormtrack.video import LazyImage, VideoInfo

if TYPE_CHECKING:
    from wormtrack.track import TrackConfig

__all__ = ["Tracker", "assign_min_cost"]


@dataclass
class _Target:
    id: int
    pos: np.ndarray | None = None
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))
    last_frame: int = -1
    missing: int = 0
    area: float = float("nan")
    size: np.ndarray = field(default_factory=lambda: np.zeros(2))
    moving_known: bool = False  # velocity measured (two sightings in a row, or across a gap)
    colour: np.ndarray | None = None  # median BGR of the first sighting

    def score(self, blob: Blob) -> float:
        """How well ``blob`` agrees with this target's model, 0-1: the ratio of its area
        to the target's running area (smaller over larger) times its colour's closeness
        to the first sighting's (1 - distance / 80 grey levels in BGR, at least 0)."""
        area = 1.0 if not np.isfinite(self.area) else min(blob.area_px, self.area) / max(blob.area_px, self.area, 1e-9)
        colour = 1.0
        if self.colour is not None and blob.colour_bgr is not None:
            colour = max(0.0, 1.0 - float(np.linalg.norm(blob.colour_bgr - self.colour)) / 80.0)
        return float(area * colour)

    @property
    def acquired(self) -> bool:
        return self.pos is not None

    def predict(self, frame: int) -> np.ndarray:
        return self.pos + self.vel * (frame - self.last_frame)

    def update(self, blob: Blob, frame: int) -> None:
        new = np.array([blob.x_px, blob.y_px])
        if self.pos is not None:
            # Averaged over a gap (a crossing, a short loss) this is still the velocity.
            self.vel = (new - self.pos) / max(1, frame - self.last_frame)
            self.moving_known = True
        self.pos = new
        self.last_frame = frame
        self.missing = 0
        size = np.array(blob.bbox[2:], float)
        self.area = blob.area_px if not np.isfinite(self.area) else 0.8 * self.area + 0.2 * blob.area_px
        self.size = size if not self.size.any() else 0.8 * self.size + 0.2 * size


class Tracker:
    """Frame-by-frame linking of colour detections; one instance per video.

    :meth:`step` takes each frame in turn and returns, per target, the blob that is
    that target in the frame (or None); ``scores`` then holds each blob's agreement
    with its target's model and ``n_full`` counts the frames searched in full.

    Parameters
    ----------
    config : TrackConfig
        The tracking settings (``n_targets``, ``roi``, ``search_px``, ``max_missing``,
        ``min_area_px``, ``max_jump_px``, ``margin_px``, ``order`` are used).
    info : VideoInfo
        The video (its frame size bounds the search without an ROI).
    color : ColorModel
        The colour box to detect (learnt already, not ``auto``).
    hints : list of (x, y, reach_px, frame), optional
        Where acquisition found each target: a target is first taken up at the
        detection within ``reach_px`` (growing 3 px a frame away from ``frame``) of
        its place. None: the largest detections, numbered by ``config.order``.
    """

    def __init__(self, config: TrackConfig, info: VideoInfo, color: ColorModel, hints=None):
        self.config = config
        self.color = color
        self.targets = [_Target(i) for i in range(config.n_targets)]
        # Where acquisition found each target: (x, y, reach px, frame); None = largest blobs.
        self.hints = hints
        x, y, w, h = config.roi if config.roi is not None else (0, 0, info.width, info.height)
        self.bounds = (x, y, x + w, y + h)
        self.n_full = 0
        self.scores: list[float] = []
        # The first frame's light: later frames are thresholded as if lit like it.
        self.light: SceneLight | None = None

    # -- detection ------------------------------------------------------------
    def _detect(self, image, roi) -> list[Blob]:
        c = self.config
        if isinstance(image, LazyImage):
            # Convert only this window to BGR (see LazyImage).
            origin = (roi[0], roi[1]) if roi is not None else (0, 0)
            return detect_blobs(image.bgr(roi), self.color, min_area_px=c.min_area_px, margin_px=c.margin_px, origin=origin,
                                light=self.light)
        return detect_blobs(image, self.color, roi=roi, min_area_px=c.min_area_px, margin_px=c.margin_px, light=self.light)

    def _take_reference_light(self, image) -> None:
        x0, y0, x1, y1 = self.bounds
        region = (x0, y0, x1 - x0, y1 - y0)
        bgr = image.bgr(region) if isinstance(image, LazyImage) else np.asarray(image)[y0:y1, x0:x1]
        self.light = SceneLight.from_frame(bgr, self.color, origin=(x0, y0))

    def _full(self, image: np.ndarray) -> list[Blob]:
        self.n_full += 1
        return self._detect(image, self.config.roi)

    def _window(self, target: _Target, frame: int) -> tuple[int, int, int, int]:
        p = target.predict(frame)
        # The window grows while a target is unseen, up to 4x (beyond that the whole
        # frame is cheaper, and comes after max_missing frames anyway).
        reach = self.config.search_px * self._growth(target)
        half = 0.5 * target.size + reach
        x0, y0, x1, y1 = self.bounds
        wx0 = int(max(x0, math.floor(p[0] - half[0])))
        wy0 = int(max(y0, math.floor(p[1] - half[1])))
        wx1 = int(min(x1, math.ceil(p[0] + half[0]) + 1))
        wy1 = int(min(y1, math.ceil(p[1] + half[1]) + 1))
        return (wx0, wy0, max(0, wx1 - wx0), max(0, wy1 - wy0))

    def _gate(self, target: _Target) -> float:
        if self.config.max_jump_px is not None:
            return self.config.max_jump_px
        return self.config.search_px * self._growth(target) + 0.5 * float(target.size.max())

    @staticmethod
    def _growth(target: _Target) -> int:
        # Until its velocity is known, a target may be anywhere near: search 4x wider.
        return 4 if not target.moving_known else min(1 + target.missing, 4)

    def _windowed(self, image: np.ndarray, active: list[_Target], frame: int) -> list[Blob] | None:
        """Detections in merged windows around the active targets; None if a blob was
        cut by a window's border (the caller then searches the whole frame)."""
        windows = _merge_rects([self._window(t, frame) for t in active])
        blobs = []
        x0, y0, x1, y1 = self.bounds
        for wx, wy, ww, wh in windows:
            if ww == 0 or wh == 0:
                continue
            for blob in self._detect(image, (wx, wy, ww, wh)):
                bx, by, bw, bh = blob.bbox
                cut = (bx <= wx and wx > x0) or (by <= wy and wy > y0) or (bx + bw >= wx + ww and wx + ww < x1) or (
                    by + bh >= wy + wh and wy + wh < y1
                )
                if cut and blob.hard_area_px >= 0.3 * self._typical_area():
                    return None
                if not cut:
                    blobs.append(blob)
        return blobs

    def _typical_area(self) -> float:
        areas = [t.area for t in self.targets if np.isfinite(t.area)]
        return float(min(areas)) if areas else 0.0

    # -- one frame --------------------------------------------------------------
    def step(self, image: np.ndarray, frame: int) -> list[Blob | None]:
        c = self.config
        if self.light is None:
            self._take_reference_light(image)
        active = [t for t in self.targets if t.acquired and t.missing <= c.max_missing]
        searching = len(active) < len(self.targets)
        blobs = None
        if not searching:
            blobs = self._windowed(image, active, frame)
        if blobs is None:
            searching = True
            blobs = self._full(image)

        found: dict[int, Blob] = {}
        free = list(range(len(blobs)))
        # 1. Targets being followed: nearest detection to the prediction, within the gate.
        if active and blobs:
            predicted = np.array([t.predict(frame) for t in active])
            centres = np.array([[b.x_px, b.y_px] for b in blobs])
            cost = np.linalg.norm(predicted[:, None, :] - centres[None, :, :], axis=2)
            for i, t in enumerate(active):
                area_ok = np.array([0.2 * t.area <= b.area_px <= 5 * t.area for b in blobs])
                cost[i, (cost[i] > self._gate(t)) | ~area_ok] = np.inf
            rows, cols = assign_min_cost(cost)
            for i, j in zip(rows, cols):
                found[active[i].id] = blobs[j]
            free = [j for j in free if j not in set(cols)]
            self._split_merged(found, active, predicted, blobs)

        # 2. Lost targets: nearest free detection to where they were last seen.
        if searching and free:
            lost = [t for t in self.targets if t.acquired and t.id not in found and t.missing > c.max_missing]
            if lost:
                last = np.array([t.pos for t in lost])
                centres = np.array([[blobs[j].x_px, blobs[j].y_px] for j in free])
                cost = np.linalg.norm(last[:, None, :] - centres[None, :, :], axis=2)
                for i, t in enumerate(lost):
                    area_ok = np.array([0.2 * t.area <= blobs[j].area_px <= 5 * t.area for j in free])
                    cost[i, ~area_ok] = np.inf
                rows, cols = assign_min_cost(cost)
                for i, j in zip(rows, cols):
                    found[lost[i].id] = blobs[free[j]]
                taken = {free[j] for j in cols}
                free = [j for j in free if j not in taken]
            # 3. Targets never seen: the largest free detections, numbered by x (or y).
            new = [t for t in self.targets if not t.acquired]
            if new and free and self.hints is not None:
                # Acquisition chose these targets: take the detection at each one's place.
                for t in new:
                    hx, hy, reach, hint_frame = self.hints[t.id]
                    gate = reach + 3.0 * abs(frame - hint_frame)
                    near = [(math.hypot(blobs[j].x_px - hx, blobs[j].y_px - hy), j) for j in free]
                    near = [(d, j) for d, j in near if d <= gate]
                    if near:
                        _, j = min(near)
                        found[t.id] = blobs[j]
                        free.remove(j)
            elif new and free:
                chosen = sorted(free, key=lambda j: blobs[j].area_px, reverse=True)[: len(new)]
                axis = 0 if c.order == "x" else 1
                chosen.sort(key=lambda j: (blobs[j].x_px, blobs[j].y_px)[axis])
                for t, j in zip(new, chosen):
                    found[t.id] = blobs[j]

        out: list[Blob | None] = []
        self.scores = []
        for t in self.targets:
            blob = found.get(t.id)
            if blob is None:
                if t.acquired:
                    t.missing += 1
                self.scores.append(0.0)
            else:
                self.scores.append(t.score(blob))
                if t.colour is None:
                    t.colour = blob.colour_bgr
                t.update(blob, frame)
            out.append(blob)
        return out

    def _split_merged(self, found: dict[int, Blob], active: list[_Target], predicted: np.ndarray, blobs) -> None:
        """A blob that holds another target's prediction while that target found no blob
        of its own is two targets merged (a crossing): it belongs to neither, since its
        centroid lies between them. A blob no larger than one target is left alone (one
        target hides the other: its centroid is right)."""
        for i, t in enumerate(active):
            blob = found.get(t.id)
            if blob is None or blob.area_px < 1.15 * t.area:
                continue
            bx, by, bw, bh = blob.bbox
            for k, other in enumerate(active):
                if other.id == t.id or found.get(other.id) is not None:
                    continue
                px, py = predicted[k]
                if bx - 2 <= px <= bx + bw + 2 and by - 2 <= py <= by + bh + 2:
                    found.pop(t.id, None)
                    break


def assign_min_cost(cost: np.ndarray) -> tuple[list[int], list[int]]:
    """Minimum-cost assignment of rows to columns that never uses an infinite pair.

    Parameters
    ----------
    cost : ndarray
        ``(rows, columns)`` costs; ``inf`` forbids a pair.

    Returns
    -------
    rows, cols : list of int
        The assigned pairs (rows left out when only forbidden pairs were left).
    """
    if cost.size == 0:
        return [], []
    finite = np.isfinite(cost)
    if not finite.any():
        return [], []
    big = (cost[finite].max() + 1.0) * (cost.shape[0] + cost.shape[1]) + 1.0
    rows, cols = linear_sum_assignment(np.where(finite, cost, big))
    keep = finite[rows, cols]
    return list(rows[keep]), list(cols[keep])


def _merge_rects(rects: Iterable[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Union overlapping rectangles so that no pixel is searched twice."""
    boxes = [[x, y, x + w, y + h] for x, y, w, h in rects]
    merged = True
    while merged:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return [(x0, y0, x1 - x0, y1 - y0) for x0, y0, x1, y1 in boxes]
