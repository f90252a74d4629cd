"""Automatic acquisition: which objects in a video are the targets, and which colour box finds them.

A target is a thing that moves (or that a seed points at), is compact, and is distinct
from its surroundings. :func:`acquire_targets` works on a handful of frames spread over
the clip (:func:`sample_frames`):

1. a background model, the per-pixel temporal median of the samples, each sample's
   global gain divided out first (an auto-exposing camera); a pixel far from the
   background in a sample is *moving* there;
2. the colours worth trying, learnt as target against background: a hue histogram of
   the moving pixels divided by that of the static ones (a discriminative ratio), so a
   yellow casing on an orange-yellow board gives the hues where the casing, not the
   board, lives; each hue window is tried with several saturation floors, since under
   warm light only saturation tells a casing from wood;
3. per colour box, the compact components of each sample are linked from sample to
   sample, and each is judged: does it move (its centroid moves, or its pixels differ
   from the background), does it keep its shape (area and aspect over the samples),
   does it stay clear of the frame's border, is it isolated in the mask (a ring around
   it outside the box). The box that yields the asked-for number of such objects, best
   separated, wins, and its range is refitted to their own pixels;
4. with seeds, the targets are the blobs at the seeds, and the colour is the box that
   isolates each of them best.

Where it cannot tell, it refuses (:class:`AcquisitionError`): fewer moving objects
than asked for, or more that are about equally good. The tracker then measures the
chosen targets with its soft mask (:mod:`wormtrack.blobs`): acquisition decides *what*
and *which colour box*, not where the edges are.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from wormtrack.blobs import ColorModel, detect_blobs, learn_color
from wormtrack.errors import InputError, check_all
from wormtrack.follow import parse_seeds
from wormtrack.video import decode_lazily, iter_frames, parse_roi, probe_video, read_frames

__all__ = [
    "AcquireConfig",
    "Candidate",
    "Acquisition",
    "AcquisitionError",
    "sample_frames",
    "acquire_targets",
    "acquire_video",
]


class AcquisitionError(InputError):
    """The targets asked for could not be told apart from what else is in view.

    Parameters
    ----------
    name : str
        The video's name, at the head of the message.
    detail : str
        What was seen, without the video's name or the advice (kept as ``detail``).
    n_found : int
        How many acceptable objects were seen (more than asked for when the refusal
        is an ambiguity; kept as ``n_found``).
    advice : str
        What to give instead, naming the settings in backticks.
    """

    def __init__(self, name: str, detail: str, n_found: int, advice: str = "give `seeds` or `color`"):
        super().__init__(f"{name}: {detail}; {advice}")
        self.detail = detail
        self.n_found = n_found


@dataclass(frozen=True)
class AcquireConfig:
    """Settings of :func:`acquire_targets` / :func:`acquire_video`.

    Parameters
    ----------
    n_targets : int
        How many targets to find.
    color : ColorModel or str
        ``"auto"`` (any hue), ``"auto:yellow"`` (learnt among yellowish hues) or a fixed
        box (then only which of its blobs are the targets is decided).
    roi : (x, y, w, h) or str, optional
        Look only inside this rectangle; its border counts as the frame's border.
    seeds : sequence of (x, y), optional
        One point on each target (pixels, OpenCV pixel centres) in frame ``seed_frame``
        of the span: the targets are the blobs there, whether they move or not.
    seed_frame : int
        The frame (counted from the span's first) the seeds were given in.
    start_s, end_s, fps : float, optional
        The span and frame-rate override, as in :class:`wormtrack.track.TrackConfig`.
    n_samples : int
        Frames sampled, evenly spread over the scanned part of the span.
    max_scan_frames : int
        Frames decoded at most to draw the samples from (decoding is the cost: the
        samples cover the first this-many frames of a long video; 240 frames at 30 fps
        hold two strides of the robot).
    min_area_px : float
        Smallest component taken as an object (full-resolution pixels).
    max_area_fraction : float
        Largest component, as a fraction of the frame (walls and tables are not targets).
    similar_ratio : float
        Refuse when the best rejected-for-number candidate scores at least this
        fraction of the weakest chosen one (two about equally good: no guess).
    max_size_ratio : float, optional
        The chosen targets' areas may differ by at most this factor (analysis: two
        casings of one size).
    order : {"x", "y"}
        Targets found without seeds are numbered by increasing x (or y).
    """

    n_targets: int = 1
    color: ColorModel | str = "auto"
    roi: tuple[int, int, int, int] | str | None = None
    seeds: tuple[tuple[float, float], ...] | str | None = None
    seed_frame: int = 0
    start_s: float | None = None
    end_s: float | None = None
    fps: float | None = None
    n_samples: int = 12
    max_scan_frames: int = 240
    min_area_px: float = 6.0
    max_area_fraction: float = 0.03
    similar_ratio: float = 0.7
    max_size_ratio: float | None = None
    order: Literal["x", "y"] = "x"

    def __post_init__(self) -> None:
        object.__setattr__(self, "color", ColorModel.parse(self.color))
        object.__setattr__(self, "roi", parse_roi(self.roi))
        object.__setattr__(self, "seeds", parse_seeds(self.seeds))
        problems = [
            None if isinstance(self.n_targets, (int, np.integer)) and self.n_targets >= 1 else f"n_targets must be an integer >= 1, not {self.n_targets!r}",
            None if self.seeds is None or len(self.seeds) == self.n_targets else f"{len(self.seeds or ())} seeds given for {self.n_targets} targets",
            None if isinstance(self.seed_frame, (int, np.integer)) and self.seed_frame >= 0 else f"seed_frame must be an integer >= 0, not {self.seed_frame!r}",
            None if 3 <= self.n_samples <= 64 else f"n_samples must be 3-64, not {self.n_samples}",
            None if self.max_scan_frames >= 1 else f"max_scan_frames must be >= 1, not {self.max_scan_frames}",
            None if self.min_area_px > 0 else f"min_area_px must be positive, not {self.min_area_px}",
            None if 0 < self.max_area_fraction <= 1 else f"max_area_fraction must lie in (0, 1], not {self.max_area_fraction}",
            None if 0 < self.similar_ratio <= 1 else f"similar_ratio must lie in (0, 1], not {self.similar_ratio}",
            None if self.max_size_ratio is None or self.max_size_ratio >= 1 else f"max_size_ratio must be >= 1, not {self.max_size_ratio}",
            None if self.order in ("x", "y") else f"order must be 'x' or 'y', not {self.order!r}",
        ]
        check_all(problems, context="acquisition settings")


@dataclass(frozen=True)
class Candidate:
    """One object considered as a target, with the evidence for and against it.

    Attributes
    ----------
    x_px, y_px : float
        Centroid in the chosen frame (sub-pixel soft-mask centroid for chosen targets).
    area_px : float
        Area in the chosen frame, pixels.
    bbox : (x, y, w, h)
        Bounding box in the chosen frame.
    seen_fraction : float
        Fraction of the samples it was found in.
    moved_px : float
        Largest distance of its centroid from where it is in the chosen frame, over
        the samples, pixels.
    motion_fraction : float
        Mean fraction of its pixels that differ from the background (0 for a thing
        that never moves).
    area_spread : float
        Relative spread (std / mean) of its area over the samples.
    aspect_change : float
        Largest over smallest aspect ratio over the samples.
    isolation : float
        Fraction of a ring just outside it that is not of its colour (1 = clear).
    score : float
        How good a target it looks (saturation × fill × isolation × motion).
    reason : str or None
        Why it was not chosen; None for a chosen target.
    label : str
        Its name in the output (``"back"``, ``"front"``, ``"0"``, ...).
    """

    x_px: float
    y_px: float
    area_px: float
    bbox: tuple[int, int, int, int]
    seen_fraction: float = 1.0
    moved_px: float = 0.0
    motion_fraction: float = 0.0
    area_spread: float = 0.0
    aspect_change: float = 1.0
    isolation: float = 1.0
    score: float = 0.0
    reason: str | None = None
    label: str = ""

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True, eq=False)
class Acquisition:
    """Result of :func:`acquire_targets`.

    Attributes
    ----------
    chosen : tuple of Candidate
        The targets, in target order (by x, or the seeds' order).
    rejected : tuple of Candidate
        Objects considered and not taken, each with its ``reason``.
    color : ColorModel
        The colour box for the tracker (named ``"learnt"`` when learnt).
    mask : ndarray
        ``uint8`` hard mask of ``color`` in the chosen frame (255 inside).
    frame : ndarray
        The chosen frame, BGR.
    frame_index : int
        Its index in the video.
    sample_indices : tuple of int
        The frames sampled.
    evidence : str
        ``"motion"``, ``"seeds"`` or ``"colour only"`` (nothing moved in the samples).
    """

    chosen: tuple[Candidate, ...]
    rejected: tuple[Candidate, ...]
    color: ColorModel
    mask: np.ndarray = field(repr=False)
    frame: np.ndarray = field(repr=False)
    frame_index: int = 0
    sample_indices: tuple[int, ...] = ()
    evidence: str = "motion"

    @property
    def positions_px(self) -> list[tuple[float, float]]:
        return [(c.x_px, c.y_px) for c in self.chosen]

    def with_labels(self, labels: Sequence[str]) -> Acquisition:
        """A copy whose chosen targets carry these labels (same order)."""
        chosen = tuple(dataclasses.replace(c, label=str(name)) for c, name in zip(self.chosen, labels))
        return dataclasses.replace(self, chosen=chosen)

    def plot(self, *, title: str | None = None):
        """``targets.png``'s figure (:func:`wormtrack.plots.plot_acquisition`)."""
        from wormtrack.plots import plot_acquisition

        return plot_acquisition(self, title=title)

    def to_dict(self) -> dict:
        """The record for ``summary.json`` / ``tracks.json``."""
        return {
            "frame": int(self.frame_index),
            "samples": [int(i) for i in self.sample_indices],
            "evidence": self.evidence,
            "color": {"name": self.color.name, "hsv": self.color.spec},
            "chosen": [c.to_dict() for c in self.chosen],
            "rejected": [c.to_dict() for c in self.rejected],
        }


# ---------------------------------------------------------------------------------
# Sampling


def sample_frames(
    path: str | os.PathLike,
    n: int,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    fps: float | None = None,
    max_scan_frames: int = 240,
    include: Sequence[int] = (),
) -> tuple[list[np.ndarray], list[int]]:
    """About ``n`` frames spread evenly over a video's span (or its first ``max_scan_frames``).

    Frames are decoded without conversion to BGR (:class:`wormtrack.frames.LazyImage`)
    and only the sampled ones converted, so the scan costs about the decoding alone.

    Parameters
    ----------
    path : str or PathLike
        The video.
    n : int
        Frames wanted.
    start_s, end_s, fps : float, optional
        As in :func:`wormtrack.video.iter_frames`.
    max_scan_frames : int
        Decode at most this many frames of the span.
    include : sequence of int
        Positions in the span (0 = its first frame) to sample as well (a seed frame).

    Returns
    -------
    frames : list of ndarray
        BGR images, in order.
    indices : list of int
        Their frame indices in the video.
    """
    info = probe_video(path)
    rate = fps or info.fps
    total = info.n_frames
    if start_s is not None or end_s is not None:
        first = int(math.ceil((start_s or 0.0) * rate - 1e-9))
        last = int(math.floor(end_s * rate + 1e-9)) if end_s is not None else total - 1
        total = max(1, min(total, last + 1) - first)
    span = max(1, min(total, max_scan_frames))
    wanted = set(np.unique(np.linspace(0, span - 1, n).round().astype(int)).tolist()) | {int(i) for i in include}
    last_wanted = max(wanted)
    frames, indices = [], []
    # As the tracker decodes, so that the colours learnt are exactly those it will see.
    stream = iter_frames(path, start_s=start_s, end_s=end_s, fps=fps, backend="pyav", lazy=decode_lazily(info))
    try:
        for position, frame in enumerate(stream):
            if position in wanted:
                frames.append(np.ascontiguousarray(np.asarray(frame.image)))
                indices.append(frame.index)
            if position >= last_wanted:
                break
    finally:
        stream.close()
    if not frames:
        raise InputError(f"no frames in the selected span of {info.path.name}")
    return frames, indices


# ---------------------------------------------------------------------------------
# Background and motion


def _background_and_motion(small: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray], bool]:
    """Temporal-median background, per-sample moving masks, and whether anything moved."""
    stack = np.stack(small).astype(np.float32)
    grey = stack.mean(axis=3)
    # Gain per sample against the overall median, then the background of the
    # gain-corrected samples: an auto-exposing camera brightens everything together.
    ref = np.median(grey, axis=0)
    bright = ref > 20
    gains = np.array([float(np.median(g[bright] / ref[bright])) if bright.any() else 1.0 for g in grey])
    gains = np.where(np.isfinite(gains) & (gains > 0.2), gains, 1.0)
    corrected = stack / gains[:, None, None, None]
    background = np.median(corrected, axis=0)
    moving = []
    kernel = np.ones((3, 3), np.uint8)
    for sample in corrected:
        diff = np.abs(sample - background).max(axis=2)
        mad = float(np.median(np.abs(diff - np.median(diff))))
        threshold = max(18.0, 6.0 * 1.4826 * mad)
        mask = cv2.morphologyEx((diff > threshold).astype(np.uint8), cv2.MORPH_OPEN, kernel)
        moving.append(mask.astype(bool))
    anything = any(m.mean() > 2e-4 for m in moving[1:]) if len(moving) > 1 else False
    return np.clip(background, 0, 255).astype(np.uint8), moving, anything


def _hue_centres(hsvs, moving, prior: ColorModel | None, any_motion: bool, seeds_px=None) -> list[int]:
    """Hue window centres to try: where moving (or seeded) pixels are, and static ones are not."""
    allowed = np.ones(180, bool)
    if prior is not None:
        allowed[:] = False
        lo, hi = (prior.lo[0] - 8) % 180, (prior.hi[0] + 8) % 180
        hues = np.arange(180)
        allowed = (hues >= lo) & (hues <= hi) if lo <= hi else (hues >= lo) | (hues <= hi)
    if seeds_px is not None:
        index, points = seeds_px
        hsv = hsvs[index]
        centres = []
        for x, y in points:
            xi, yi = int(round(x)), int(round(y))
            patch = hsv[max(0, yi - 2) : yi + 3, max(0, xi - 2) : xi + 3].reshape(-1, 3)
            if patch.size:
                centres.append(int(np.median(patch[:, 0])))
        return sorted(set(centres))
    if not any_motion:
        return [c for c in range(0, 180, 4) if allowed[c]]
    target = np.zeros(180)
    static = np.zeros(180)
    for hsv, move in zip(hsvs, moving):
        coloured = (hsv[..., 1] >= 40) & (hsv[..., 2] >= 40)
        target += np.bincount(hsv[..., 0][coloured & move], minlength=180)[:180]
        static += np.bincount(hsv[..., 0][coloured & ~move], minlength=180)[:180]
    if target.sum() == 0:
        return []
    kernel = np.exp(-0.5 * (np.arange(-6, 7) / 2.5) ** 2)
    smooth = lambda h: np.convolve(np.r_[h[-6:], h, h[:6]], kernel, mode="same")[6:-6]
    target, static = smooth(target), smooth(static)
    p_target = target / target.sum()
    p_static = static / max(static.sum(), 1.0)
    # A discriminative ratio of the two histograms: hues that are common among moving
    # pixels and rare among static ones.
    ratio = p_target / (p_target + p_static + 1e-4)
    score = np.where(allowed, p_target * ratio, 0.0)
    # The peaks of that score (a small marker's hue is a peak of its own beside a large
    # body's), strongest first.
    peaks = [c for c in range(180) if score[c] > 0 and score[c] >= score[(c - 1) % 180] and score[c] >= score[(c + 1) % 180]]
    peaks.sort(key=lambda c: score[c], reverse=True)
    centres = []
    for c in peaks:
        if score[c] <= 0.01 * score.max() or len(centres) >= 5:
            break
        if all(min(abs(c - d), 180 - abs(c - d)) >= 6 for d in centres):
            centres.append(int(c))
    # Each peak's window also shifted by half its width: the best cut between a
    # target's hue and a background's next to it need not be centred on the peak.
    return [int(c + d) % 180 for c in centres for d in (0, -4, 4)]


# ---------------------------------------------------------------------------------
# Components and their evidence


@dataclass
class _Component:
    x: float
    y: float
    area: int
    bbox: tuple[int, int, int, int]
    fill: float
    aspect: float
    saturation: float
    moving: float
    border: bool
    isolation: float
    label: int


def _components(hsv, box: ColorModel, moving, limits, bounds) -> tuple[list[_Component], np.ndarray, np.ndarray]:
    min_area, max_area = limits
    x0b, y0b, x1b, y1b = bounds
    mask = cv2.morphologyEx(box.mask(hsv), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = []
    for label in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[label])
        if area < min_area or area > max_area:
            continue
        cut = labels[y : y + h, x : x + w] == label
        sat = float(hsv[y : y + h, x : x + w, 1][cut].mean())
        mov = float(moving[y : y + h, x : x + w][cut].mean()) if moving is not None else 0.0
        border = x <= x0b or y <= y0b or x + w >= x1b or y + h >= y1b
        # The ring of 2 pixels around the component's box: how much of it is of the colour.
        rx0, ry0 = max(x0b, x - 2), max(y0b, y - 2)
        rx1, ry1 = min(x1b, x + w + 2), min(y1b, y + h + 2)
        ring = mask[ry0:ry1, rx0:rx1] > 0
        inner = np.zeros_like(ring)
        inner[y - ry0 : y - ry0 + h, x - rx0 : x - rx0 + w] = True
        ring_px = int((~inner).sum())
        isolation = 1.0 - float((ring & ~inner).sum()) / ring_px if ring_px else 1.0
        out.append(_Component(float(centroids[label][0]), float(centroids[label][1]), area, (x, y, w, h), area / float(w * h),
                              w / float(h), sat, mov, border, isolation, label))
    return out, mask, labels


def _link(reference: list[_Component], per_sample: list[list[_Component]], diag: float) -> list[list[_Component | None]]:
    """For each reference component, its match in every sample (nearest of similar area)."""
    chains = []
    for c in reference:
        size = math.hypot(c.bbox[2], c.bbox[3])
        gate = 2.0 * size + 0.25 * diag
        chain = []
        for comps in per_sample:
            best, best_d = None, gate
            for d in comps:
                if not (0.4 <= d.area / c.area <= 2.5):
                    continue
                dist = math.hypot(d.x - c.x, d.y - c.y)
                if dist < best_d:
                    best, best_d = d, dist
            chain.append(best)
        chains.append(chain)
    return chains


def _judge(c: _Component, chain: list[_Component | None], any_motion: bool, k: float) -> tuple[Candidate, bool]:
    """The candidate record (small-image units scaled by ``k`` to full resolution) and whether it passes."""
    seen = [d for d in chain if d is not None]
    seen_fraction = len(seen) / len(chain)
    moved = max((math.hypot(d.x - c.x, d.y - c.y) for d in seen), default=0.0)
    motion = float(np.mean([d.moving for d in seen])) if seen else 0.0
    areas = np.array([d.area for d in seen], float)
    spread = float(areas.std() / areas.mean()) if areas.size > 1 else 0.0
    aspects = np.array([d.aspect for d in seen], float)
    aspect_change = float(aspects.max() / aspects.min()) if aspects.size else 1.0
    size = math.sqrt(c.area)
    reasons = []
    if any(d.border for d in seen):
        reasons.append("touches the frame border")
    if c.fill < 0.45 or max(c.aspect, 1 / c.aspect) > 8:
        reasons.append("not compact")
    if seen_fraction < 0.5:
        reasons.append(f"seen in {len(seen)} of {len(chain)} samples")
    moves = moved >= max(1.5, 0.08 * size) or motion >= 0.15
    if any_motion and not moves:
        reasons.append("never moves")
    if spread > 0.35 or aspect_change > 2.0:
        reasons.append("changes shape")
    motion_weight = 1.0 if not any_motion else min(1.0, 0.3 + motion + moved / max(size, 1.0))
    score = (c.saturation / 255.0) * c.fill * c.isolation * motion_weight
    x, y, w, h = c.bbox
    candidate = Candidate(
        x_px=c.x * k, y_px=c.y * k, area_px=c.area * k * k, bbox=(int(x * k), int(y * k), int(math.ceil(w * k)), int(math.ceil(h * k))),
        seen_fraction=seen_fraction, moved_px=moved * k, motion_fraction=motion, area_spread=spread,
        aspect_change=aspect_change, isolation=c.isolation, score=score, reason="; ".join(reasons) or None,
    )
    return candidate, not reasons


# ---------------------------------------------------------------------------------
# The acquisition


_S_FLOORS = (50, 80, 110, 140, 170, 200)
_MIN_PURITY = 0.25
_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _scale_factor(width: int, height: int) -> int:
    # Acquisition needs blobs, not edges: frames are shrunk to about 320 x 240 pixels
    # (labelling components in every probe and sample is the cost).
    return max(1, int(math.sqrt(width * height / (320.0 * 240.0))))


def acquire_targets(
    frames: Sequence[np.ndarray],
    config: AcquireConfig = AcquireConfig(),
    *,
    indices: Sequence[int] | None = None,
    name: str = "video",
    head: Sequence[np.ndarray] | None = None,
) -> Acquisition:
    """Find the targets in a few sampled frames: moving (or seeded), compact, distinct.

    Parameters
    ----------
    frames : sequence of ndarray
        BGR frames spread over the clip (:func:`sample_frames`), in time order; the
        first is where tracking starts.
    config : AcquireConfig
        What to look for.
    indices : sequence of int, optional
        The frames' indices in the video (default 0, 1, ...).
    name : str
        The video's name, for messages.
    head : sequence of ndarray, optional
        The span's first few consecutive frames. A learnt colour is then first fitted
        to them (:func:`wormtrack.blobs.learn_color`, the fit the tracker's sub-pixel
        accuracy was validated with) and kept if it isolates the chosen targets in the
        chosen frame and in most samples; otherwise the box refitted to the targets'
        pixels over the samples is used.

    Returns
    -------
    Acquisition
        The chosen targets (ordered by x, or by the seeds' order), the rejected ones
        with their reasons, the colour box, its mask in the chosen frame.

    Raises
    ------
    AcquisitionError
        Fewer acceptable objects than ``n_targets``, or more that are about equally
        good; a seed on no compact blob. The message says what was seen.
    """
    if not frames:
        raise InputError("acquire_targets needs at least one frame")
    scan = _scan(frames, config, indices, name)
    color = config.color
    prior = None if not color.auto or color.name == "auto" else color
    best = None  # (quality, box, reference sample, chosen comps, candidates, rejected, sightings)
    tally = _Tally()
    for box in _boxes(scan, color, prior):
        found = _try_box(scan, box, config, tally)
        if found is not None and (best is None or found[0] > best[0]):
            best = found
    if best is None:
        _refuse(scan, config, prior, tally, name)
    return _finish(scan, config, best, prior, head, name)


@dataclass(frozen=True, eq=False)
class _Scan:
    """The samples shrunk for the search (to the ROI, about 320 x 240 pixels), and what
    every colour box is tried on: their HSV images, the moving pixels, the size limits."""

    frames: Sequence[np.ndarray]
    indices: list[int]
    hsvs: list[np.ndarray]
    moving: list[np.ndarray]
    any_motion: bool
    limits: tuple[float, float]
    bounds: tuple[int, int, int, int]
    diag: float
    k: int
    roi: tuple[int, int, int, int]
    seeds_small: list[tuple[float, float]] | None
    seed_sample: int


@dataclass
class _Tally:
    """What the boxes that failed saw, for the refusal's message."""

    most_found: int = 0
    ambiguous: tuple[int, ColorModel] | None = None
    diffuse: int = 0


def _scan(frames: Sequence[np.ndarray], config: AcquireConfig, indices: Sequence[int] | None, name: str) -> _Scan:
    indices = list(indices) if indices is not None else list(range(len(frames)))
    full_h, full_w = frames[0].shape[:2]
    rx, ry, rw, rh = config.roi if config.roi is not None else (0, 0, full_w, full_h)
    k = _scale_factor(rw, rh)
    crops = [f[ry : ry + rh, rx : rx + rw] for f in frames]
    small = [cv2.resize(c, (rw // k, rh // k), interpolation=cv2.INTER_AREA) if k > 1 else c for c in crops]
    hsvs = [cv2.cvtColor(s, cv2.COLOR_BGR2HSV) for s in small]
    sh, sw = small[0].shape[:2]
    limits = (max(2, config.min_area_px / (k * k)), config.max_area_fraction * sh * sw)
    _, moving, any_motion = _background_and_motion(small)

    seeds_small = None
    seed_sample = 0
    if config.seeds is not None:
        position = indices[0] + config.seed_frame
        if position not in indices:
            raise InputError(f"{name}: seed frame {config.seed_frame} is not in the sampled frames")
        seed_sample = indices.index(position)
        for x, y in config.seeds:
            if not (rx <= x < rx + rw and ry <= y < ry + rh):
                raise InputError(f"{name}: seed {x:g},{y:g} lies outside the frame (or the ROI)")
        seeds_small = [((x - rx) / k, (y - ry) / k) for x, y in config.seeds]
    return _Scan(frames, indices, hsvs, moving, any_motion, limits, (0, 0, sw, sh), math.hypot(sw, sh), k,
                 (rx, ry, rw, rh), seeds_small, seed_sample)


def _boxes(scan: _Scan, color: ColorModel, prior: ColorModel | None) -> list[ColorModel]:
    """The colour boxes to try: the one given, or for a colour to learn each likely hue
    window with several saturation floors."""
    if not color.auto:
        return [color]
    seeds = (scan.seed_sample, scan.seeds_small) if scan.seeds_small else None
    centres = _hue_centres(scan.hsvs, scan.moving, prior, scan.any_motion, seeds)
    boxes = []
    floors = _S_FLOORS if (scan.any_motion or scan.seeds_small) else (80,)
    for centre in centres:
        for s_floor in floors:
            boxes.append(ColorModel(((centre - 8) % 180, s_floor, 50), ((centre + 8) % 180, 255, 255), name="probe"))
    return boxes


def _try_box(scan: _Scan, box: ColorModel, config: AcquireConfig, tally: _Tally):
    """The targets ``box`` yields in the first reference sample where it yields them, or None."""
    hsvs, moving = scan.hsvs, scan.moving
    references = [scan.seed_sample] if scan.seeds_small else [i for i in range(min(3, len(hsvs)))]
    found: list = [None] * len(hsvs)
    for r in references:
        found[r] = _components(hsvs[r], box, moving[r] if scan.any_motion else None, scan.limits, scan.bounds)
        if not any(c.fill >= 0.45 and not c.border for c in found[r][0]):
            continue  # nothing in this frame could be a target: the other samples need no labelling
        for i in range(len(hsvs)):
            if found[i] is None:
                found[i] = _components(hsvs[i], box, moving[i] if scan.any_motion else None, scan.limits, scan.bounds)
        per_sample = [f[0] for f in found]
        reference = per_sample[r]
        chains = _link(reference, per_sample, scan.diag)
        judged = [_judge(c, chain, scan.any_motion, scan.k) for c, chain in zip(reference, chains)]
        if scan.seeds_small:
            chosen_ids = _at_seeds(scan.seeds_small, reference, judged)
            if chosen_ids is None:
                continue
            quality = float(np.mean([judged[i][0].score for i in chosen_ids]))
        else:
            picked = _unseeded(reference, judged, found[r][1], box, config, tally)
            if picked is None:
                continue
            chosen_ids, quality = picked
        rejected = [judged[i][0] for i in range(len(judged)) if i not in chosen_ids]
        # The chosen objects' components in every sample they were seen in, with
        # that sample's labels: the refit takes their pixels over the whole clip.
        seen = [(hsvs[s_i], found[s_i][2], d) for i in chosen_ids for s_i, d in enumerate(chains[i]) if d is not None]
        return quality, box, r, [reference[i] for i in chosen_ids], [judged[i][0] for i in chosen_ids], rejected, seen
    return None


def _at_seeds(seeds_small, reference: list[_Component], judged) -> list[int] | None:
    """The compact component under each seed (the nearest, when several), or None if a
    seed hits none or two seeds the same one."""
    picked = []
    for sx, sy in seeds_small:
        hit = [i for i, c in enumerate(reference)
               if c.bbox[0] - 1 <= sx <= c.bbox[0] + c.bbox[2] and c.bbox[1] - 1 <= sy <= c.bbox[1] + c.bbox[3]]
        hit = [i for i in hit if "not compact" not in (judged[i][0].reason or "") and "touches" not in (judged[i][0].reason or "")]
        picked.append(min(hit, key=lambda i: math.hypot(reference[i].x - sx, reference[i].y - sy)) if hit else None)
    if any(p is None for p in picked) or len(set(picked)) < len(picked):
        return None
    return picked


def _unseeded(reference: list[_Component], judged, box_mask: np.ndarray, box: ColorModel, config: AcquireConfig,
              tally: _Tally) -> tuple[list[int], float] | None:
    """The best ``n_targets`` acceptable components and their quality, or None when there
    are too few, a rejected one is about as good (``tally.ambiguous``) or the colour is
    everywhere in view (``tally.diffuse``)."""
    good = sorted((i for i, (_, ok) in enumerate(judged) if ok), key=lambda i: judged[i][0].score, reverse=True)
    tally.most_found = max(tally.most_found, len(good))
    if len(good) < config.n_targets:
        return None
    chosen_ids = _pick(good, judged, reference, config)
    if chosen_ids is None:
        return None
    rest = [i for i in good if i not in chosen_ids]
    weakest = min(judged[i][0].score for i in chosen_ids)
    if rest and judged[rest[0]][0].score >= config.similar_ratio * weakest:
        if tally.ambiguous is None or len(good) > tally.ambiguous[0]:
            tally.ambiguous = (len(good), box)
        return None
    # Purity: the chosen objects' share of all the frame's pixels in the box. A
    # colour that is everywhere in view (browns, greys) does not make a target
    # distinct, however well one patch of it moves.
    purity = sum(reference[i].area for i in chosen_ids) / max(1, cv2.countNonZero(box_mask))
    if purity < _MIN_PURITY:
        tally.diffuse = max(tally.diffuse, len(chosen_ids))
        return None
    return chosen_ids, float(np.mean([judged[i][0].score for i in chosen_ids])) * math.sqrt(purity)


def _refuse(scan: _Scan, config: AcquireConfig, prior: ColorModel | None, tally: _Tally, name: str) -> None:
    """Raise the :class:`AcquisitionError` that says what was seen instead of the targets."""
    color = config.color
    what = (prior.name.split(":")[-1] + " " if prior is not None else (color.name + " " if not color.auto else ""))
    if scan.seeds_small:
        raise AcquisitionError(name,
            f"no compact blob of one colour at the seeds {_format_points(config.seeds)}", 0,
            "check the seeds (X,Y in pixels, in the seed frame), or give `color`")
    if tally.ambiguous is not None:
        raise AcquisitionError(name,
            f"found {tally.ambiguous[0]} moving {what}objects of similar colour and look where {config.n_targets} "
            f"{'were' if config.n_targets > 1 else 'was'} asked for", tally.ambiguous[0], "give `seeds` or `roi`")
    most_found = tally.most_found
    moving_word = "moving " if scan.any_motion else ""
    if tally.diffuse >= config.n_targets and most_found >= config.n_targets:
        raise AcquisitionError(name,
            f"found {most_found} {moving_word}object{'s' if most_found != 1 else ''}, but of a colour that fills much "
            f"more of the view than {'they do' if most_found != 1 else 'it does'} (not distinct from the surroundings)",
            0)
    raise AcquisitionError(name,
        f"found {most_found} {moving_word}{what}object{'s' if most_found != 1 else ''} where {config.n_targets} "
        f"{'were' if config.n_targets > 1 else 'was'} asked for", most_found)


def _finish(scan: _Scan, config: AcquireConfig, best, prior: ColorModel | None, head, name: str) -> Acquisition:
    """The chosen targets measured at full resolution in their frame, with the final colour box."""
    _, box, r, comps, chosen, rejected, seen = best
    hsvs, limits, bounds = scan.hsvs, scan.limits, scan.bounds
    rx, ry, rw, rh = scan.roi
    final = box
    if config.color.auto:
        # Without a prior, the first-frame fit looks only at hues near the targets' (a
        # fit over every hue costs seconds and may settle on other objects).
        near = prior or ColorModel((box.lo[0], 0, 0), (box.hi[0], 255, 255), name="near")
        final = _head_fit(head, config, near, seen, hsvs[r], limits, bounds) or _refit(box, seen, hsvs[r], limits, bounds)
    frame = scan.frames[r]
    positions = _measure(frame, final, chosen, config, scan.k)
    if positions is None and final is not box:
        final = box
        positions = _measure(frame, final, chosen, config, scan.k)
    if positions is None:
        raise AcquisitionError(name, f"the targets found could not be measured in frame {scan.indices[r]}", 0, "give `color`")
    chosen = [dataclasses.replace(c, x_px=p[0], y_px=p[1], area_px=p[2], bbox=p[3]) for c, p in zip(chosen, positions)]
    if not scan.seeds_small:
        axis = 0 if config.order == "x" else 1
        chosen.sort(key=lambda c: (c.x_px, c.y_px)[axis])
    shift = lambda c: dataclasses.replace(c, x_px=c.x_px + rx, y_px=c.y_px + ry, bbox=(c.bbox[0] + rx, c.bbox[1] + ry, *c.bbox[2:]))
    chosen = [dataclasses.replace(shift(c), label=str(i)) for i, c in enumerate(chosen)]
    rejected = [shift(c) for c in rejected][:30]
    hsv_full = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    mask = np.zeros(frame.shape[:2], np.uint8)
    mask[ry : ry + rh, rx : rx + rw] = final.mask(hsv_full[ry : ry + rh, rx : rx + rw])
    evidence = "seeds" if scan.seeds_small else ("motion" if scan.any_motion else "colour only")
    return Acquisition(tuple(chosen), tuple(rejected), final, mask, frame, int(scan.indices[r]),
                       tuple(int(i) for i in scan.indices), evidence)


def _pick(good: list[int], judged, reference, config: AcquireConfig) -> list[int] | None:
    """The ``n_targets`` best of the acceptable components (a size-matched set with ``max_size_ratio``)."""
    n = config.n_targets
    if config.max_size_ratio is None:
        return good[:n]
    for i in range(len(good) - n + 1):
        group = [good[i]]
        for j in good[i + 1 :]:
            areas = [reference[g].area for g in group] + [reference[j].area]
            if max(areas) / min(areas) <= config.max_size_ratio:
                group.append(j)
            if len(group) == n:
                return group
    return None


def _refit(box: ColorModel, seen, reference, limits, bounds) -> ColorModel:
    """The box fitted to the chosen objects' own pixels over the samples, as loose as keeps them isolated.

    ``seen`` holds (hsv, labels, component) of every sighting of a chosen object;
    ``reference`` is the chosen frame's HSV image.
    """
    pixels = []
    for sample_hsv, labels, c in seen:
        x, y, w, h = c.bbox
        core = (labels[y : y + h, x : x + w] == c.label).astype(np.uint8)
        # The object's filled interior, not only its pixels inside the probing box:
        # otherwise the hue range found would end where the probe's window did.
        filled = cv2.morphologyEx(np.pad(core, 3), cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))[3:-3, 3:-3]
        inner = cv2.erode(filled, _CROSS).astype(bool)
        pixels.append(sample_hsv[y : y + h, x : x + w][inner if inner.sum() >= 4 else core.astype(bool)])
    pieces = pixels
    pixels = np.concatenate(pixels)
    centre = (box.lo[0] + 8) % 180
    dh = ((pixels[:, 0].astype(int) - centre + 90) % 180) - 90
    # 2-98 %, but no wider than 3 robust standard deviations: 4:2:0 chroma smears the
    # surroundings' hue into the edge of the core, out to the probing window's limits.
    lo_dh, hi_dh = np.percentile(dh, [2, 98])
    median = float(np.median(dh))
    sigma = max(1.0, 1.4826 * float(np.median(np.abs(dh - median))))
    lo_dh, hi_dh = max(lo_dh, median - 3 * sigma), min(hi_dh, median + 3 * sigma)
    lo_h, hi_h = int(round(centre + lo_dh - 4)) % 180, int(round(centre + hi_dh + 4)) % 180
    # Saturation and value floors from the chosen frame (the tracker starts there;
    # samples where a hand shades an object would pull them down for the whole clip),
    # read in the loosest probe that still isolates the objects there: a tight probe
    # leaves out their own paler edge pixels.
    chosen_here = [c for h, _, c in seen if h is reference]
    own = np.concatenate([p for p, (h, _, _) in zip(pieces, seen) if h is reference])
    for floor in _S_FLOORS:
        if floor >= box.lo[1]:
            break
        probe = ColorModel(box.lo[:1] + (floor, box.lo[2]), box.hi, name="probe")
        found, _, labels = _components(reference, probe, None, limits, bounds)
        if not _keeps_apart(probe, chosen_here, reference, limits, bounds):
            continue
        parts = []
        for c in chosen_here:
            d = next(d for d in found if d.bbox[0] - 1 <= c.x <= d.bbox[0] + d.bbox[2] and d.bbox[1] - 1 <= c.y <= d.bbox[1] + d.bbox[3])
            core = (labels == d.label).astype(np.uint8)
            inner = cv2.erode(core, _CROSS).astype(bool)
            parts.append(reference[inner if inner.sum() >= 4 else core.astype(bool)])
        own = np.concatenate(parts)
        break
    s_fit = int(max(40, np.percentile(own[:, 1], 5) - 30))
    v_fit = int(max(40, np.percentile(own[:, 2], 5) - 40))
    # Loosen the saturation and value floors only as far as the objects stay apart
    # from their surroundings (on wood under warm light, only saturation separates).
    by_sample = _by_sample(seen, reference)
    for s_lo in sorted({s_fit, *range(s_fit, box.lo[1] + 1, 10), box.lo[1]}):
        s_lo = max(s_lo, min(s_fit, box.lo[1]))
        for v_lo in (v_fit, 50):
            candidate = ColorModel((lo_h, s_lo, v_lo), (hi_h, 255, 255), name="learnt")
            if _isolates(candidate, by_sample, limits, bounds):
                return candidate
    return ColorModel(box.lo, box.hi, name="learnt")


def _head_fit(head, config: AcquireConfig, prior, seen, reference, limits, bounds) -> ColorModel | None:
    """The colour :func:`wormtrack.blobs.learn_color` fits to the first frames, if it isolates the chosen objects."""
    if not head:
        return None
    try:
        fitted = learn_color(list(head), config.n_targets, prior=prior, roi=config.roi, min_area_px=config.min_area_px)
    except InputError:
        return None
    return fitted if _isolates(fitted, _by_sample(seen, reference), limits, bounds) else None


def _by_sample(seen, reference) -> list[tuple[np.ndarray, list[_Component]]]:
    """The sightings grouped per sample, the chosen frame first; a sample where two
    objects were linked to one component says nothing about a box and is left out."""
    groups: dict[int, tuple] = {}
    for sample_hsv, _, c in sorted(seen, key=lambda t: t[0] is not reference):
        groups.setdefault(id(sample_hsv), (sample_hsv, []))[1].append(c)
    return [(h, g) for h, g in groups.values() if len({id(c) for c in g}) == len(g)]


def _isolates(box: ColorModel, groups, limits, bounds) -> bool:
    """Whether ``box`` keeps the objects apart in the chosen frame and in most samples
    (a hand crossing one is no reason to tighten the box for the whole clip)."""
    apart = [_keeps_apart(box, g, h, limits, bounds) for h, g in groups]
    return bool(apart) and apart[0] and float(np.mean(apart)) >= 0.75


def _keeps_apart(box: ColorModel, comps: list[_Component], hsv, limits, bounds) -> bool:
    found, _, _ = _components(hsv, box, None, (limits[0], limits[1]), bounds)
    used = set()
    for c in comps:
        match = [d for d in found if d.bbox[0] - 1 <= c.x <= d.bbox[0] + d.bbox[2] and d.bbox[1] - 1 <= c.y <= d.bbox[1] + d.bbox[3]]
        if len(match) != 1 or id(match[0]) in used:
            return False
        d = match[0]
        # Grown beyond its edge pixels: merged with something of the colour.
        x, y, w, h = c.bbox
        slack = 2 + 0.1 * max(w, h)
        grown = (d.bbox[0] < x - slack or d.bbox[1] < y - slack or d.bbox[0] + d.bbox[2] > x + w + slack
                 or d.bbox[1] + d.bbox[3] > y + h + slack)
        if grown or d.border or d.isolation < min(0.9, c.isolation):
            return False
        used.add(id(d))
    return True


def _measure(frame, color: ColorModel, chosen: list[Candidate], config: AcquireConfig, k: int):
    """Full-resolution soft-mask blobs at the chosen places: (x, y, area, bbox) each, or None."""
    blobs = detect_blobs(frame, color, roi=config.roi, min_area_px=config.min_area_px)
    rx, ry = (config.roi[0], config.roi[1]) if config.roi is not None else (0, 0)
    out, used = [], set()
    for c in chosen:
        cx, cy = c.x_px + rx, c.y_px + ry
        gate = 0.5 * math.hypot(c.bbox[2], c.bbox[3]) + 2 * k
        near = [(math.hypot(b.x_px - cx, b.y_px - cy), j) for j, b in enumerate(blobs) if j not in used]
        near = [t for t in near if t[0] <= gate]
        if not near:
            return None
        _, j = min(near)
        used.add(j)
        b = blobs[j]
        out.append((b.x_px - rx, b.y_px - ry, b.area_px, (b.bbox[0] - rx, b.bbox[1] - ry, b.bbox[2], b.bbox[3])))
    return out


def _format_points(points) -> str:
    return ";".join(f"{x:g},{y:g}" for x, y in points)


def acquire_video(path: str | os.PathLike, config: AcquireConfig = AcquireConfig(), *, head_frames: int = 5) -> Acquisition:
    """Sample a video (:func:`sample_frames`) and find its targets (:func:`acquire_targets`).

    Parameters
    ----------
    path : str or PathLike
        The video.
    config : AcquireConfig
        What to look for, and in which span.
    head_frames : int
        First frames of the span a learnt colour is fitted to first (see
        :func:`acquire_targets`' ``head``); 0 to use only the samples.

    Returns
    -------
    Acquisition

    Raises
    ------
    AcquisitionError
        The targets could not be told apart (see :func:`acquire_targets`).
    VideoError
        Not a readable video.

    Examples
    --------
    >>> found = acquire_video("clip.mp4", AcquireConfig(n_targets=2, color="auto:yellow"))  # doctest: +SKIP
    >>> found.positions_px, found.color.spec
    """
    include = (config.seed_frame,) if config.seeds is not None else ()
    frames, indices = sample_frames(path, config.n_samples, start_s=config.start_s, end_s=config.end_s, fps=config.fps,
                                    max_scan_frames=max(config.max_scan_frames, config.seed_frame + 1), include=include)
    head = None
    if config.color.auto and head_frames > 0:
        head = read_frames(path, head_frames, start_s=config.start_s, end_s=config.end_s, fps=config.fps)
    return acquire_targets(frames, config, indices=indices, name=os.path.basename(os.fspath(path)), head=head)


def __getattr__(name: str):
    # The picture of an acquisition is drawn in wormtrack.plots with the other plots;
    # the name stays importable from here without importing matplotlib with this module.
    if name == "plot_acquisition":
        from wormtrack.plots import plot_acquisition

        return plot_acquisition
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
