"""Colour-target tracking: find coloured markers in every frame and keep their identities.

The pipeline for one frame is

1. a coarse *hard* mask: HSV thresholds of a :class:`ColorModel`, closed and split into
   connected components (:func:`detect_blobs`);
2. a *soft* mask around each component that is linear in colour: each pixel's weight is
   its position between the local background colour (0) and the target's colour (1), so
   a pixel half covered by the target weighs 0.5. Centroids, areas and edges are sums
   over these weights, which is what makes them sub-pixel (:func:`soft_weights`);
3. linking detections to targets (:func:`track_targets`): each target's position is
   predicted at constant velocity, detections are assigned by distance
   (``scipy.optimize.linear_sum_assignment``), a blob that swallows two predicted
   targets (a crossing) is given to neither, and a target unseen for a while is looked
   for again over the whole frame.

Speed: decoding is the limit, so frames are decoded in a
background thread (:func:`wormtrack.video.iter_frames`) and kept in their 4:2:0 planes
(:class:`wormtrack.video.LazyImage`), while this module converts and searches only small
windows around each target's predicted position; the full frame is searched (and
converted) only to acquire targets and to recover lost ones. About 0.25 ms of CPU per
target and frame at 720p, against ≈ 1.2 ms to decode and convert the frame.

The same functions serve the robot analysis: :func:`measure_extent_along_axis` (and
:func:`blob_extent`) give the extent of a casing along the travel axis from the same soft
mask, to a few hundredths of a pixel on clean 4:2:0 video.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import cv2
import numba
import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from wormtrack.errors import InputError, check_all
from wormtrack.follow import FollowConfig, parse_seeds, track_seeded
from wormtrack.video import Frame, LazyImage, VideoInfo, decode_lazily, fps_problem, frame_progress, iter_frames, probe_video

if TYPE_CHECKING:
    from wormtrack.fiducials import TagTrackConfig

__all__ = [
    "ColorModel",
    "TrackConfig",
    "Blob",
    "Extent",
    "PRESETS",
    "TRACK_COLUMNS",
    "parse_roi",
    "learn_color",
    "detect_blobs",
    "soft_weights",
    "blob_extent",
    "measure_extent_along_axis",
    "track_targets",
    "assign_min_cost",
]

TRACK_COLUMNS = ("frame", "t_s", "target", "x_px", "y_px", "area_px", "ok", "score")

#: HSV ranges (OpenCV scale: H 0-179, S and V 0-255) of the named colours. Broad on
#: purpose: the soft mask, not these thresholds, decides where a target's edge is.
PRESETS: dict[str, tuple[tuple[int, int, int], tuple[int, int, int]]] = {
    "yellow": ((18, 80, 70), (38, 255, 255)),
    "green": ((38, 50, 40), (90, 255, 255)),
    "red": ((170, 90, 60), (8, 255, 255)),  # wraps through 0
    "blue": ((95, 90, 50), (130, 255, 255)),
}


# ---------------------------------------------------------------------------------
# Colour models


@dataclass(frozen=True)
class ColorModel:
    """An HSV box that says which pixels may belong to a target.

    Parameters
    ----------
    lo, hi : tuple of int
        Lower and upper ``(H, S, V)`` bounds, OpenCV scale (H 0-179, S, V 0-255),
        inclusive. ``lo[0] > hi[0]`` means the hue range wraps through 0 (reds).
    name : str
        ``"yellow"``, ``"learnt"``, ``"custom"``, ...
    auto : bool
        A placeholder to be learnt from the video (:func:`learn_color`) before use;
        ``lo``/``hi`` are then the prior range the learning is restricted to.

    Examples
    --------
    >>> ColorModel.parse("yellow").spec
    '18,80,70:38,255,255'
    >>> ColorModel.parse("170,100,60:8,255,255").wraps
    True
    """

    lo: tuple[int, int, int]
    hi: tuple[int, int, int]
    name: str = "custom"
    auto: bool = False

    def __post_init__(self) -> None:
        problems = []
        for label, value in (("lower", self.lo), ("upper", self.hi)):
            if len(value) != 3:
                problems.append(f"{label} bound needs 3 numbers (H,S,V), got {len(value)}")
                continue
            h, s, v = value
            if not 0 <= h <= 179:
                problems.append(f"hue {h} outside 0-179 (OpenCV scale)")
            if not (0 <= s <= 255 and 0 <= v <= 255):
                problems.append(f"saturation/value {s},{v} outside 0-255")
        if not problems and (self.lo[1] > self.hi[1] or self.lo[2] > self.hi[2]):
            problems.append("lower S,V above upper S,V")
        check_all(problems, context=f"colour {self.name!r}")
        object.__setattr__(self, "lo", tuple(int(x) for x in self.lo))
        object.__setattr__(self, "hi", tuple(int(x) for x in self.hi))

    @property
    def wraps(self) -> bool:
        return self.lo[0] > self.hi[0]

    @property
    def spec(self) -> str:
        """The ``"H1,S1,V1:H2,S2,V2"`` form, accepted back by :meth:`parse`."""
        return ",".join(map(str, self.lo)) + ":" + ",".join(map(str, self.hi))

    @classmethod
    def preset(cls, name: str) -> ColorModel:
        if name not in PRESETS:
            raise InputError(f"unknown colour {name!r}: choose one of {', '.join(PRESETS)}, auto, or H1,S1,V1:H2,S2,V2")
        lo, hi = PRESETS[name]
        return cls(lo, hi, name=name)

    @classmethod
    def parse(cls, spec: str | ColorModel) -> ColorModel:
        """Read ``yellow|green|red|blue``, ``auto``, ``auto:<preset>`` or ``H1,S1,V1:H2,S2,V2``.

        ``auto`` learns the colour from the video with no prior; ``auto:yellow`` learns
        it among yellowish hues only (lighting shifts the exact hue and saturation).

        Raises
        ------
        InputError
            An unknown name or a malformed range, with the accepted forms.
        """
        if isinstance(spec, ColorModel):
            return spec
        text = str(spec).strip().lower()
        if text == "auto":
            return cls((0, 0, 0), (179, 255, 255), name="auto", auto=True)
        if text.startswith("auto:"):
            prior = cls.preset(text[5:])
            return cls(prior.lo, prior.hi, name=f"auto:{prior.name}", auto=True)
        if text in PRESETS:
            return cls.preset(text)
        parts = text.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            lo, hi = (tuple(int(float(x)) for x in p.split(",")) for p in parts)
            if len(lo) != 3 or len(hi) != 3:
                raise ValueError
        except ValueError:
            raise InputError(
                f"bad colour spec {spec!r}: use yellow, green, red, blue, auto, auto:<name> "
                "or H1,S1,V1:H2,S2,V2 (OpenCV HSV: H 0-179, S and V 0-255)"
            ) from None
        return cls(lo, hi, name="custom")

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """``uint8`` mask (255 inside the box) of an HSV image."""
        if self.wraps:
            upper = cv2.inRange(hsv, self.lo, (179, self.hi[1], self.hi[2]))
            lower = cv2.inRange(hsv, (0, self.lo[1], self.lo[2]), self.hi)
            return cv2.bitwise_or(upper, lower)
        return cv2.inRange(hsv, self.lo, self.hi)


def _hue_in(h: np.ndarray, lo: int, hi: int) -> np.ndarray:
    return (h >= lo) & (h <= hi) if lo <= hi else (h >= lo) | (h <= hi)


def learn_color(
    images: Sequence[np.ndarray],
    n_targets: int,
    *,
    prior: ColorModel | None = None,
    roi: tuple[int, int, int, int] | None = None,
    min_area_px: float = 6.0,
    max_area_fraction: float = 0.03,
) -> ColorModel:
    """Learn the targets' colour from a few frames: the most saturated compact blobs.

    Each hue window (16 OpenCV hue units wide, every 4 units) is thresholded at a
    moderate saturation; its connected components that are compact (fill at least 45 %
    of their bounding box, not elongated), not tiny and not huge (at most
    ``max_area_fraction`` of the image: walls and tables are not targets) are
    candidates. Each window's ``n_targets`` candidates of highest saturation ×
    compactness are scored by that product times the square root of their share of
    all the window's pixels (a background of that hue dilutes it). The best window in
    which ``n_targets`` candidates appear in most frames wins; the returned range is
    then fitted to those blobs' own pixels, so it follows the lighting of this video.

    Parameters
    ----------
    images : sequence of ndarray
        BGR frames (a few from the start of the video).
    n_targets : int
        How many targets share the colour.
    prior : ColorModel, optional
        Look only at hues in (or within 8 units of) this model's hue range.
    roi : (x, y, w, h), optional
        Look only inside this rectangle.

    Returns
    -------
    ColorModel
        Named ``"learnt"``.

    Raises
    ------
    InputError
        No hue has ``n_targets`` compact saturated blobs.
    """
    if not images:
        raise InputError("learn_color needs at least one frame")
    crops = [_crop(image, roi) for image in images]
    hsvs = [cv2.cvtColor(c, cv2.COLOR_BGR2HSV) for c in crops]
    frame_area = crops[0].shape[0] * crops[0].shape[1]
    # Candidates need a clear saturation whatever the prior: pale greys and browns come
    # in every hue and would otherwise win on size.
    s_min, v_min = 80, 50
    kernel = np.ones((3, 3), np.uint8)

    best = None
    for centre in range(0, 180, 4):
        lo_h, hi_h = (centre - 8) % 180, (centre + 8) % 180
        if prior is not None and not _hue_window_overlaps(lo_h, hi_h, prior.lo[0], prior.hi[0], pad=8):
            continue
        model = ColorModel((lo_h, s_min, v_min), (hi_h, 255, 255), name="probe")
        per_frame = []
        for hsv in hsvs:
            mask = cv2.morphologyEx(model.mask(hsv), cv2.MORPH_CLOSE, kernel)
            n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            blobs = []
            for label in range(1, n):
                x, y, w, h, area = stats[label]
                if area < min_area_px or area > max_area_fraction * frame_area:
                    continue
                fill = area / float(w * h)
                if fill < 0.45:
                    continue
                if max(w, h) > 8 * min(w, h):
                    continue  # a stripe or an edge, not a marker
                sat = float(hsv[y : y + h, x : x + w, 1][labels[y : y + h, x : x + w] == label].mean())
                blobs.append((sat * fill, area, sat, fill, label))
            # The most saturated compact blobs, not the largest: pale boxes are bigger.
            blobs.sort(reverse=True)
            chosen = [b[1:] for b in blobs[:n_targets]]
            # Purity: the chosen blobs' share of all pixels of this hue. Bits of a blue
            # wall can look like markers; the wall itself then fills the mask.
            purity = sum(b[0] for b in chosen) / max(1, cv2.countNonZero(mask))
            per_frame.append((chosen, labels, purity))
        hits = sum(len(b) >= n_targets for b, _, _ in per_frame)
        if hits < max(1, math.ceil(0.6 * len(per_frame))):
            continue
        index = next(i for i, (b, _, _) in enumerate(per_frame) if len(b) >= n_targets)
        chosen, labels, purity = per_frame[index]
        score = float(np.mean([sat * fill for _, sat, fill, _ in chosen])) * math.sqrt(purity) * hits / len(per_frame)
        if best is None or score > best[0]:
            best = (score, centre, index, chosen, labels)
    if best is None:
        where = f" within {prior.name.split(':')[-1]} hues" if prior is not None else ""
        raise InputError(
            f"could not learn a target colour{where}: no hue shows {n_targets} compact saturated "
            "blob(s) in the first frames; give --color explicitly or an --roi around the targets"
        )
    _, centre, index, blobs, labels = best
    hsv = hsvs[index]
    # Interior pixels only: edge pixels mix in the surroundings' colour.
    cores = []
    for *_, label in blobs:
        core = labels == label
        inner = cv2.erode(core.astype(np.uint8), _disk(1)).astype(bool)
        cores.append(hsv[inner if inner.sum() >= 4 else core])
    pixels = np.concatenate(cores)
    # Hue offsets from the window centre, so that reds wrapping through 0 stay contiguous.
    dh = ((pixels[:, 0].astype(int) - centre + 90) % 180) - 90
    lo_dh, hi_dh = np.percentile(dh, [1, 99])
    lo_h = int(round(centre + lo_dh - 4)) % 180
    hi_h = int(round(centre + hi_dh + 4)) % 180
    s_lo = int(max(40, np.percentile(pixels[:, 1], 5) - 30))
    v_lo = int(max(40, np.percentile(pixels[:, 2], 5) - 40))
    return ColorModel((lo_h, s_lo, v_lo), (hi_h, 255, 255), name="learnt")


def _hue_window_overlaps(lo: int, hi: int, plo: int, phi: int, *, pad: int) -> bool:
    window = set(range(lo, hi + 1)) if lo <= hi else set(range(lo, 180)) | set(range(0, hi + 1))
    plo, phi = (plo - pad) % 180, (phi + pad) % 180
    prior = set(range(plo, phi + 1)) if plo <= phi else set(range(plo, 180)) | set(range(0, phi + 1))
    return bool(window & prior)


# ---------------------------------------------------------------------------------
# Detection and sub-pixel measurement


@dataclass(frozen=True, eq=False)
class Blob:
    """One detected target candidate.

    Attributes
    ----------
    x_px, y_px : float
        Centroid of the soft mask (sub-pixel), image coordinates.
    area_px : float
        Sum of the soft mask (pixels).
    bbox : (x, y, w, h)
        Bounding box of the hard-mask component, image coordinates.
    hard_area_px : int
        Pixel count of the hard-mask component.
    weights : ndarray
        The soft mask (float32, 0-1) over a window around the blob ...
    origin : (int, int)
        ... whose top-left pixel is at these image coordinates.
    colour_bgr : ndarray, optional
        Median BGR colour of the hard-mask component.
    """

    x_px: float
    y_px: float
    area_px: float
    bbox: tuple[int, int, int, int]
    hard_area_px: int
    weights: np.ndarray = field(repr=False)
    origin: tuple[int, int]
    colour_bgr: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Extent:
    """Where a blob starts and ends along an axis.

    ``lo_px`` and ``hi_px`` are coordinates along the unit axis ``u``, measured from the
    image origin: ``s = x * u_x + y * u_y`` in pixels; ``lo_px < hi_px``. ``width_px``
    is the blob's size across the axis (its mean height in the strip).
    """

    lo_px: float
    hi_px: float
    width_px: float
    axis: tuple[float, float]

    @property
    def length_px(self) -> float:
        return self.hi_px - self.lo_px

    @property
    def centre_px(self) -> float:
        return 0.5 * (self.lo_px + self.hi_px)


def _crop(image: np.ndarray, roi: tuple[int, int, int, int] | None) -> np.ndarray:
    if roi is None:
        return image
    x, y, w, h = roi
    return image[y : y + h, x : x + w]


_KERNELS: dict[int, np.ndarray] = {}
_SQUARE3 = np.ones((3, 3), np.uint8)


def _disk(radius: int) -> np.ndarray:
    kernel = _KERNELS.get(radius)
    if kernel is None:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        _KERNELS[radius] = kernel
    return kernel


def soft_weights(patch: np.ndarray, core: np.ndarray, *, margin_px: int = 3, exclude: np.ndarray | None = None) -> np.ndarray:
    """A soft mask that is linear in colour, from a patch and a hard mask of one target.

    The target's colour ``c_t`` is the median over the hard mask's interior. Each pixel
    ``p`` of the support is unmixed against the background *around it*: ``b`` is the
    mean colour of the background ring (1-3 pixels outside the support) in a box of
    about 10 pixels around ``p``, and ``p`` weighs
    ``clip((p - b)·(c_t - b) / |c_t - b|², 0, 1)``. A pixel that mixes target and
    background in proportion ``a`` (optical or motion blur, anti-aliasing, chroma
    subsampling) thus weighs ``a``, and sums of weights measure areas and edge
    positions to a small fraction of a pixel. HSV saturation would not: it is not
    linear in the mixture. Nor would one background colour for the whole ring when
    the target stands against several (a casing between a shadow, a dark cap and a
    white body): the ring's median then jumps between them from frame to frame, and
    the edges with it. Where no ring pixel is near, or the local background has no
    contrast with the target, the ring's median colour is used.

    Parameters
    ----------
    patch : ndarray
        ``(h, w, 3)`` BGR window around the target.
    core : ndarray of bool
        ``(h, w)`` hard mask of the target's component in the patch.
    margin_px : int
        The soft mask's support is ``core`` dilated by a disc of this radius (the
        blur width of the edge); the background ring lies 1-3 pixels beyond.
    exclude : ndarray of bool, optional
        Pixels that belong to other targets: weight 0, and not background.

    Returns
    -------
    ndarray
        ``(h, w)`` float32 weights in [0, 1].
    """
    core8 = core.view(np.uint8) if core.dtype == np.bool_ else core.astype(np.uint8)
    core = core8.view(bool)
    # The support is a disc (a square would reach margin·√2 into the corners and take
    # in more of the surroundings); the ring beyond is three cheap 3x3 dilations.
    support8 = cv2.dilate(core8, _disk(margin_px))
    outer = cv2.dilate(support8, _SQUARE3, iterations=3).view(bool)
    support = support8.view(bool)
    ring = outer & ~support
    if exclude is not None:
        support &= ~exclude
        ring &= ~exclude
    interior = cv2.erode(core8, _disk(1)).view(bool)
    if np.count_nonzero(interior) < 3:
        interior = core
    if np.count_nonzero(ring) < 3:
        return core.astype(np.float32)
    c_t = _median_colour(patch, interior)
    c_b = _median_colour(patch, ring)
    d = c_t - c_b
    if float(d @ d) < 100.0:  # target and background within ~10 grey levels: no contrast to use
        return core.astype(np.float32)
    if patch.dtype != np.uint8 or not patch.flags.c_contiguous:
        patch = np.ascontiguousarray(patch, dtype=np.uint8)
    weights = np.empty(core.shape, np.float32)
    # Cells of 2x2 pixels, the ring's mean over the 5x5 cells around each: a box of 10
    # pixels reaches the ring from the support and from the hard mask's edge pixels,
    # while staying on one side of the target (a larger box mixes in more of the
    # neighbouring sides' ring at corners).
    _unmix(patch, support, ring, c_t, c_b, 2, weights)
    return weights


@numba.njit(cache=True, nogil=True)
def _cell_means(patch, mask, reach):  # pragma: no cover - compiled
    """Mean colour of the masked pixels around each 2x2 cell of the patch.

    ``means[cy, cx, :3]`` is the mean over the masked pixels of the cells within
    ``reach`` cells (a box of ``2 * (2 * reach + 1)`` pixels), ``means[cy, cx, 3]`` their
    count. Cells of 2x2 pixels make it four times cheaper than per pixel, and a local
    background averaged over a dozen pixels does not need finer steps.
    """
    h, w = mask.shape
    ch = (h + 1) // 2
    cw = (w + 1) // 2
    sums = np.zeros((ch + 1, cw + 1, 4), np.int32)
    for y in range(h):
        for x in range(w):
            if mask[y, x]:
                cy = y // 2 + 1
                cx = x // 2 + 1
                sums[cy, cx, 0] += patch[y, x, 0]
                sums[cy, cx, 1] += patch[y, x, 1]
                sums[cy, cx, 2] += patch[y, x, 2]
                sums[cy, cx, 3] += 1
    for cy in range(1, ch + 1):
        for c in range(4):
            run = 0
            for cx in range(1, cw + 1):
                run += sums[cy, cx, c]
                sums[cy, cx, c] = sums[cy - 1, cx, c] + run
    means = np.zeros((ch, cw, 4), np.float32)
    for cy in range(ch):
        ya = max(0, cy - reach)
        yb = min(ch, cy + reach + 1)
        for cx in range(cw):
            xa = max(0, cx - reach)
            xb = min(cw, cx + reach + 1)
            n = sums[yb, xb, 3] - sums[ya, xb, 3] - sums[yb, xa, 3] + sums[ya, xa, 3]
            if n > 0:
                for c in range(3):
                    means[cy, cx, c] = (sums[yb, xb, c] - sums[ya, xb, c] - sums[yb, xa, c] + sums[ya, xa, c]) / n
                means[cy, cx, 3] = n
    return means


@numba.njit(cache=True, nogil=True)
def _unmix(patch, support, ring, c_t, c_b, reach, out):  # pragma: no cover - compiled
    """Weights of the support pixels against their local background (see soft_weights)."""
    local = _cell_means(patch, ring, reach)
    ch, cw = local.shape[0], local.shape[1]
    # Per cell, the weight is an affine function of the colour: w = p·g + k.
    coef = np.empty((ch, cw, 4), np.float32)
    d0 = c_t[0] - c_b[0]
    d1 = c_t[1] - c_b[1]
    d2 = c_t[2] - c_b[2]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    for cy in range(ch):
        for cx in range(cw):
            b0 = c_b[0]
            b1 = c_b[1]
            b2 = c_b[2]
            e0 = d0
            e1 = d1
            e2 = d2
            ee = dd
            if local[cy, cx, 3] > 0:
                f0 = c_t[0] - local[cy, cx, 0]
                f1 = c_t[1] - local[cy, cx, 1]
                f2 = c_t[2] - local[cy, cx, 2]
                ff = f0 * f0 + f1 * f1 + f2 * f2
                if ff >= 100.0:
                    b0 = c_t[0] - f0
                    b1 = c_t[1] - f1
                    b2 = c_t[2] - f2
                    e0 = f0
                    e1 = f1
                    e2 = f2
                    ee = ff
            coef[cy, cx, 0] = e0 / ee
            coef[cy, cx, 1] = e1 / ee
            coef[cy, cx, 2] = e2 / ee
            coef[cy, cx, 3] = -(b0 * e0 + b1 * e1 + b2 * e2) / ee
    h, w = support.shape
    for y in range(h):
        cy = y >> 1
        for x in range(w):
            if support[y, x]:
                cx = x >> 1
                v = patch[y, x, 0] * coef[cy, cx, 0] + patch[y, x, 1] * coef[cy, cx, 1] + patch[y, x, 2] * coef[cy, cx, 2] + coef[cy, cx, 3]
                out[y, x] = min(max(v, 0.0), 1.0)
            else:
                out[y, x] = 0.0


def _median_colour(patch: np.ndarray, where: np.ndarray, max_pixels: int = 200) -> np.ndarray:
    """Per-channel median of the masked pixels (a regular subsample of at most ~200)."""
    index = np.flatnonzero(where)
    step = max(1, len(index) // max_pixels)
    pixels = patch.reshape(-1, patch.shape[-1])[index[::step]]
    k = len(pixels) // 2
    return np.partition(pixels, k, axis=0)[k].astype(np.float64)


def detect_blobs(
    image: np.ndarray,
    color: ColorModel,
    *,
    roi: tuple[int, int, int, int] | None = None,
    min_area_px: float = 6.0,
    margin_px: int = 3,
    origin: tuple[int, int] = (0, 0),
) -> list[Blob]:
    """Find the blobs of one colour in an image (or in a region of it).

    Parameters
    ----------
    image : ndarray
        BGR frame.
    color : ColorModel
        Must not be an ``auto`` placeholder (learn it first).
    roi : (x, y, w, h), optional
        Work only inside this rectangle (image coordinates).
    min_area_px : float
        Smaller hard-mask components are noise.
    margin_px : int
        Soft-mask support beyond the hard mask (see :func:`soft_weights`).
    origin : (int, int)
        Where ``image``'s top-left pixel lies in the frame, when ``image`` is itself a
        window cut from a frame.

    Returns
    -------
    list of Blob
        Largest first; coordinates in the frame's pixels.
    """
    if color.auto:
        raise InputError("colour model 'auto' must be learnt from the video first (learn_color)")
    x0, y0 = (roi[0], roi[1]) if roi is not None else (0, 0)
    x0, y0 = x0 + origin[0], y0 + origin[1]
    patch = _crop(image, roi)
    if patch.size == 0:
        return []
    hsv = cv2.cvtColor(patch, cv2.COLOR_BGR2HSV)
    # Closing joins a marker split by a specular highlight or a thin dark line.
    mask = cv2.morphologyEx(color.mask(hsv), cv2.MORPH_CLOSE, _disk(1))
    # Outer contours (8-connected, holes filled) cost a fraction of labelling the window.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    ph, pw = mask.shape
    pad = margin_px + 4
    blobs = []
    for contour in contours:
        x, y, w, h = cv2.boundingRect(contour)
        if w * h < min_area_px:
            continue
        sx0, sy0 = max(0, x - pad), max(0, y - pad)
        sx1, sy1 = min(pw, x + w + pad), min(ph, y + h + pad)
        core8 = np.zeros((sy1 - sy0, sx1 - sx0), np.uint8)
        cv2.drawContours(core8, [contour], -1, 1, thickness=cv2.FILLED, offset=(-sx0, -sy0))
        sub_mask = mask[sy0:sy1, sx0:sx1].view(bool)
        # The component's own pixels: the filled outline without its holes (a pale
        # patch inside a marker is not the marker's colour).
        core = core8.view(bool) & sub_mask
        area = int(np.count_nonzero(core))
        if area < min_area_px:
            continue
        others = sub_mask & ~core8.view(bool)
        weights = soft_weights(patch[sy0:sy1, sx0:sx1], core, margin_px=margin_px, exclude=others if others.any() else None)
        columns = weights.sum(axis=0, dtype=np.float64)
        total = float(columns.sum())
        if total <= 0:
            continue
        rows = weights.sum(axis=1, dtype=np.float64)
        cx = float(columns @ np.arange(columns.size)) / total + sx0 + x0
        cy = float(rows @ np.arange(rows.size)) / total + sy0 + y0
        colour = _median_colour(patch[sy0:sy1, sx0:sx1], core)
        blobs.append(Blob(cx, cy, total, (x + x0, y + y0, w, h), area, weights, (sx0 + x0, sy0 + y0), colour))
    blobs.sort(key=lambda b: b.area_px, reverse=True)
    return blobs


def _unit(axis: Sequence[float]) -> np.ndarray:
    u = np.asarray(axis, dtype=float)
    norm = float(np.hypot(*u)) if u.shape == (2,) else 0.0
    if not np.isfinite(norm) or norm == 0:
        raise InputError(f"axis must be a non-zero 2-vector, got {axis!r}")
    return u / norm


def blob_extent(blob: Blob, axis: Sequence[float] = (1.0, 0.0), *, trim_px: int = 2) -> Extent | None:
    """Extent of a blob along ``axis``, from its soft mask (the "area" estimate).

    The soft mask is resampled (bilinear, which keeps sums) so that ``axis`` runs along
    the columns; the column sums ``P`` then equal the blob's width ``W`` where it is
    fully covered and ``a·W`` in a column a fraction ``a`` covered. With ``W`` the
    median of ``P`` away from the ends and ``m`` a fully covered column,

        hi = s_m - 1/2 + Σ_{c ≥ m} P_c / W,    lo = s_m + 1/2 - Σ_{c ≤ m} P_c / W,

    so each edge is an area, not a threshold crossing: it measures
    0.05-0.07 px this way on 4:2:0 video against ≈ 0.3 px for 50 % crossings. It
    assumes the blob is one interval along each line parallel to the axis (a casing,
    a block, a disc).

    Returns
    -------
    Extent or None
        None when the blob has no weight.
    """
    u = _unit(axis)
    weights = blob.weights
    ox, oy = blob.origin
    h, w = weights.shape
    if abs(u[1]) < 1e-9 or abs(u[0]) < 1e-9:
        # Axis along x or y: no resampling needed.
        if abs(u[1]) < 1e-9:
            profile = weights.sum(axis=0, dtype=np.float64)
            coords = (np.arange(w) + ox) * u[0]
        else:
            profile = weights.sum(axis=1, dtype=np.float64)
            coords = (np.arange(h) + oy) * u[1]
        if coords[0] > coords[-1]:
            profile, coords = profile[::-1], coords[::-1]
    else:
        n = np.array([-u[1], u[0]])
        size = int(math.ceil(math.hypot(h, w))) + 2
        cc = (size - 1) / 2.0
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        # dst (c, r) -> src: centre + (c - cc) u + (r - cc) n
        matrix = np.array(
            [
                [u[0], n[0], cx - cc * u[0] - cc * n[0]],
                [u[1], n[1], cy - cc * u[1] - cc * n[1]],
            ]
        )
        rotated = cv2.warpAffine(
            weights, matrix, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0.0
        )
        profile = rotated.sum(axis=0, dtype=np.float64)
        s_centre = (ox + cx) * u[0] + (oy + cy) * u[1]
        coords = s_centre + (np.arange(size) - cc)
    return _extent_from_profile(profile, coords, (float(u[0]), float(u[1])), trim_px)


def _extent_from_profile(profile: np.ndarray, coords: np.ndarray, axis, trim_px: int) -> Extent | None:
    peak = float(profile.max()) if profile.size else 0.0
    if peak <= 0:
        return None
    top = int(np.argmax(profile))
    half = profile >= 0.5 * peak
    a = top
    while a > 0 and half[a - 1]:
        a -= 1
    b = top
    while b < len(profile) - 1 and half[b + 1]:
        b += 1
    inner = profile[a + trim_px : b - trim_px + 1]
    width = float(np.median(inner)) if inner.size else peak
    q = profile / width
    m = (a + b) // 2
    step = 1.0  # coords advance by one pixel per column
    hi = coords[m] - 0.5 * step + q[m:].sum()
    lo = coords[m] + 0.5 * step - q[: m + 1].sum()
    return Extent(float(lo), float(hi), width, axis)


def measure_extent_along_axis(
    image: np.ndarray,
    roi: tuple[int, int, int, int] | None,
    color: ColorModel,
    axis: Sequence[float] = (1.0, 0.0),
    *,
    min_area_px: float = 6.0,
    margin_px: int = 3,
) -> Extent | None:
    """Sub-pixel extent, along ``axis``, of the largest blob of ``color`` inside ``roi``.

    Parameters
    ----------
    image : ndarray
        BGR frame.
    roi : (x, y, w, h) or None
        Window around one target (leave a few pixels of background around it).
    color : ColorModel
    axis : (u_x, u_y)
        Direction (image coordinates, any length) along which to measure, e.g. the
        travel axis from :func:`wormtrack.calibrate.estimate_travel_axis`.

    Returns
    -------
    Extent or None
        ``lo_px``/``hi_px`` along the axis (see :class:`Extent`); None if no blob.

    Examples
    --------
    >>> ext = measure_extent_along_axis(frame, (100, 50, 80, 60), ColorModel.parse("yellow"))  # doctest: +SKIP
    >>> ext.lo_px, ext.hi_px   # left and right edge x, sub-pixel
    """
    blobs = detect_blobs(image, color, roi=roi, min_area_px=min_area_px, margin_px=margin_px)
    if not blobs:
        return None
    return blob_extent(blobs[0], axis)


# ---------------------------------------------------------------------------------
# Tracking


def parse_roi(text: str | Sequence[int] | None) -> tuple[int, int, int, int] | None:
    """Read ``"X,Y,W,H"`` (pixels) into a tuple; None stays None."""
    if text is None:
        return None
    try:
        values = [int(round(float(v))) for v in (text.split(",") if isinstance(text, str) else text)]
    except (TypeError, ValueError):
        raise InputError(f"bad ROI {text!r}: use X,Y,W,H in pixels") from None
    if len(values) != 4:
        raise InputError(f"bad ROI {text!r}: use X,Y,W,H in pixels (4 numbers)")
    if values[0] < 0 or values[1] < 0 or values[2] <= 0 or values[3] <= 0:
        raise InputError(f"bad ROI {text!r}: X,Y must be >= 0 and W,H > 0")
    return tuple(values)  # type: ignore[return-value]


@dataclass(frozen=True)
class TrackConfig:
    """Settings of :func:`track_targets`.

    Parameters
    ----------
    n_targets : int, optional
        Number of targets of the colour to follow (default 1; with ``seeds``, the
        number of seeds, and any other value is an error).
    color : ColorModel or str
        A :class:`ColorModel` or a spec for :meth:`ColorModel.parse` (``"yellow"``,
        ``"auto"``, ``"auto:yellow"``, ``"H1,S1,V1:H2,S2,V2"``).
    roi : (x, y, w, h) or str, optional
        Track only inside this rectangle (pixels); must lie inside the frame.
    start_s, end_s : float, optional
        Time span (on the output time scale, after ``fps``).
    fps : float, optional
        Frame-rate override (slow-motion footage), see :func:`wormtrack.video.iter_frames`.
    search_px : float
        Margin (pixels) searched around each target's predicted box; multiplied by
        1 + the frames it has been unseen, up to 4 (and by 4 until its velocity is
        known).
    max_missing : int
        Frames a target may stay unseen before the whole frame is searched again.
    min_area_px : float
        Smallest hard-mask blob taken as a target.
    max_jump_px : float, optional
        Largest distance between prediction and detection accepted (default: the
        search window).
    margin_px : int
        Soft-mask margin around the hard mask (edge blur width), pixels.
    extent_axis : (u_x, u_y), optional
        When given, each detection's extent along this axis is measured too (columns
        ``lo_px``, ``hi_px`` along the axis, see :class:`Extent`).
    order : {"x", "y"}
        Targets first seen together are numbered 0, 1, ... by increasing x (or y).
    learn_frames : int
        Frames from the start an ``auto`` colour is first fitted to; kept when it
        isolates the targets chosen over the span (:func:`wormtrack.acquire.acquire_targets`).
    seeds : sequence of (x, y) or str, optional
        One point on each object to follow (pixels, OpenCV pixel centres), or
        ``"X,Y;X,Y"``. Seeded targets are followed by their appearance
        (:mod:`wormtrack.follow`), whatever their colour: ``color`` is then not used.
    seed_frame : int
        Video frame index the seeds were taken in (default 0); it must lie in the
        tracked span. Earlier frames are tracked backward from it.
    follow : FollowConfig
        Settings of the seeded tracker.
    """

    n_targets: int | None = None
    color: ColorModel | str = "yellow"
    roi: tuple[int, int, int, int] | str | None = None
    start_s: float | None = None
    end_s: float | None = None
    fps: float | None = None
    search_px: float = 24.0
    max_missing: int = 15
    min_area_px: float = 6.0
    max_jump_px: float | None = None
    margin_px: int = 3
    extent_axis: tuple[float, float] | None = None
    order: Literal["x", "y"] = "x"
    learn_frames: int = 5
    seeds: tuple[tuple[float, float], ...] | str | None = None
    seed_frame: int = 0
    follow: FollowConfig = FollowConfig()

    def __post_init__(self) -> None:
        seeds = parse_seeds(self.seeds)
        object.__setattr__(self, "seeds", seeds)
        seed_problem = None
        if seeds is not None:
            if self.n_targets is not None and self.n_targets != len(seeds):
                seed_problem = f"{len(seeds)} seed(s) given but n_targets = {self.n_targets}: with seeds, the targets are the seeds"
            object.__setattr__(self, "n_targets", len(seeds))
        elif self.n_targets is None:
            object.__setattr__(self, "n_targets", 1)
        color = ColorModel.parse(self.color)
        object.__setattr__(self, "color", color)
        object.__setattr__(self, "roi", parse_roi(self.roi))
        problems = [
            None if isinstance(self.n_targets, (int, np.integer)) and self.n_targets >= 1 else f"n_targets must be an integer >= 1, not {self.n_targets!r}",
            fps_problem(self.fps),
            None if self.start_s is None or self.start_s >= 0 else f"start_s must be >= 0, not {self.start_s}",
            None if self.start_s is None or self.end_s is None or self.end_s > self.start_s else f"end_s ({self.end_s}) must be after start_s ({self.start_s})",
            None if self.search_px > 0 else f"search_px must be positive, not {self.search_px}",
            None if self.max_missing >= 0 else f"max_missing must be >= 0, not {self.max_missing}",
            None if self.min_area_px > 0 else f"min_area_px must be positive, not {self.min_area_px}",
            None if self.max_jump_px is None or self.max_jump_px > 0 else f"max_jump_px must be positive, not {self.max_jump_px}",
            None if 1 <= self.margin_px <= 20 else f"margin_px must be 1-20, not {self.margin_px}",
            None if self.order in ("x", "y") else f"order must be 'x' or 'y', not {self.order!r}",
            None if self.learn_frames >= 1 else f"learn_frames must be >= 1, not {self.learn_frames}",
            seed_problem,
            None if isinstance(self.seed_frame, (int, np.integer)) and self.seed_frame >= 0 else f"seed_frame must be an integer >= 0, not {self.seed_frame!r}",
            None if isinstance(self.follow, FollowConfig) else f"follow must be a FollowConfig, not {type(self.follow).__name__}",
            None if seeds is None or self.roi is None else "seeds and roi cannot be combined: a seeded target is searched for around itself",
        ]
        if self.extent_axis is not None:
            try:
                object.__setattr__(self, "extent_axis", tuple(float(v) for v in _unit(self.extent_axis)))
            except InputError as error:
                problems.append(str(error))
        check_all(problems, context="track settings")

    def check_video(self, info: VideoInfo) -> None:
        """Raise :class:`InputError` if the ROI does not fit ``info``'s frames."""
        check_roi_fits(self.roi, info)


def check_roi_fits(roi: tuple[int, int, int, int] | None, info: VideoInfo) -> None:
    """Raise :class:`InputError` if ``roi`` (x, y, w, h; None: no ROI) does not fit ``info``'s frames."""
    if roi is not None:
        x, y, w, h = roi
        if x + w > info.width or y + h > info.height:
            raise InputError(
                f"ROI {x},{y},{w},{h} lies outside the {info.width}x{info.height} frame of "
                f"{info.path.name}: it must end by x={info.width}, y={info.height}"
            )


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


class _Tracker:
    """Frame-by-frame linking; one instance per video."""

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

    # -- detection ------------------------------------------------------------
    def _detect(self, image, roi) -> list[Blob]:
        c = self.config
        if isinstance(image, LazyImage):
            # Convert only this window to BGR (see LazyImage).
            origin = (roi[0], roi[1]) if roi is not None else (0, 0)
            return detect_blobs(image.bgr(roi), self.color, min_area_px=c.min_area_px, margin_px=c.margin_px, origin=origin)
        return detect_blobs(image, self.color, roi=roi, min_area_px=c.min_area_px, margin_px=c.margin_px)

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


def track_targets(
    path: str | os.PathLike,
    config: TrackConfig | TagTrackConfig = TrackConfig(),
    *,
    progress: bool | None = None,
    acquisition=None,
) -> pd.DataFrame:
    """Track ``config.n_targets`` targets of one colour through a video, or the objects
    under ``config.seeds`` by their appearance (:func:`wormtrack.follow.track_seeded`).

    Parameters
    ----------
    path : str or PathLike
        The video.
    config : TrackConfig or TagTrackConfig
        What to track and how. A :class:`wormtrack.fiducials.TagTrackConfig` follows
        fiducial tags instead, one target per tag id: see
        :func:`wormtrack.fiducials.track_tags` for its table.
    progress : bool, optional
        Show a progress bar (tqdm, on stderr). Default: only when stderr is a terminal
        and the video is longer than 5 s.
    acquisition : wormtrack.acquire.Acquisition, optional
        The targets and colour box already chosen (:func:`wormtrack.acquire.acquire_video`);
        by default they are chosen here: an ``auto`` colour is learnt, and the targets
        are the moving, compact, distinct objects of the colour (see
        :mod:`wormtrack.acquire`). Without a usable acquisition for a given colour, the
        largest blobs of the colour are taken.

    Returns
    -------
    DataFrame
        One row per frame and target: ``frame, t_s, target, x_px, y_px, area_px, ok,
        score`` (plus ``lo_px, hi_px`` with ``config.extent_axis``). ``score`` (0-1)
        is the detection's agreement with its target's model: the ratio of its area to
        the target's running area (smaller over larger) times its colour's closeness
        to the target's first sighting (1 - BGR distance / 80, at least 0); 0 where
        not seen. With seeds it is the template's correlation (:mod:`wormtrack.follow`). ``x_px``, ``y_px`` is the
        soft-mask centroid (sub-pixel); NaN and ``ok = 0`` when the target was not seen
        (never an interpolated value). ``attrs`` holds ``video`` (VideoInfo),
        ``color`` (the ColorModel used, learnt if ``auto``), ``n_frames`` (frames
        processed), ``full_searches`` (frames searched in full) and ``acquisition``
        (what was chosen and why, or None).

    Warns
    -----
    UserWarning
        The video broke off mid-way: the frames read so far are returned.

    Raises
    ------
    VideoError
        Missing file, not a video, no frames.
    InputError
        Bad settings, an ROI outside the frame, no target of the colour found in the
        whole span (or none to learn an ``auto`` colour from).

    Examples
    --------
    >>> tracks = track_targets("two-carts.mp4", TrackConfig(n_targets=2, color="yellow"))  # doctest: +SKIP
    >>> tracks.groupby("target").ok.mean()
    """
    from wormtrack.fiducials import TagTrackConfig, track_tags

    if isinstance(config, TagTrackConfig):
        return track_tags(path, config, progress=progress)
    info = probe_video(path)
    config.check_video(info)
    if config.seeds is not None:
        return track_seeded(path, config, info, progress=progress)
    lazy = decode_lazily(info)
    frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav", lazy=lazy)
    if acquisition is None:
        first = next(frames, None)
        if first is not None and _given_colour_finds_them(first, config):
            frames = _prepend(first, frames)
        else:
            frames.close()
            acquisition = _acquire(path, config, info)
            frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav", lazy=lazy)
    color = acquisition.color if acquisition is not None else config.color
    hints = None
    if acquisition is not None:
        hints = [(c.x_px, c.y_px, 0.5 * math.hypot(c.bbox[2], c.bbox[3]) + 8.0, acquisition.frame_index) for c in acquisition.chosen]
    tracker = _Tracker(config, info, color, hints)
    axis = config.extent_axis
    records: list[tuple] = []
    bar = frame_progress(info, start_s=config.start_s, end_s=config.end_s, fps=config.fps, progress=progress)
    n_frames = 0
    try:
        for frame in frames:
            found = tracker.step(frame.image, frame.index)
            n_frames += 1
            for target, blob in enumerate(found):
                if blob is None:
                    row = (frame.index, frame.t_s, target, np.nan, np.nan, np.nan, 0, 0.0)
                    if axis is not None:
                        row += (np.nan, np.nan)
                else:
                    row = (frame.index, frame.t_s, target, blob.x_px, blob.y_px, blob.area_px, 1, tracker.scores[target])
                    if axis is not None:
                        extent = blob_extent(blob, axis)
                        row += (extent.lo_px, extent.hi_px) if extent is not None else (np.nan, np.nan)
                records.append(row)
            if bar is not None:
                bar.update(1)
    finally:
        frames.close()
        if bar is not None:
            bar.close()

    columns = list(TRACK_COLUMNS) + (["lo_px", "hi_px"] if axis is not None else [])
    table = pd.DataFrame.from_records(records, columns=columns)
    table = table.astype({"frame": "int64", "target": "int64", "ok": "int64", "t_s": "float64"})
    if n_frames == 0:
        raise InputError(f"no frames in the selected span of {info.path.name}")
    if not table["ok"].any():
        where = f" inside ROI {','.join(map(str, config.roi))}" if config.roi is not None else ""
        raise InputError(
            f"no {color.name} target (HSV {color.spec}) found{where} in {info.path.name}: "
            "check --color (or try --color auto) and --roi"
        )
    table.attrs.update(video=info, color=color, n_frames=n_frames, full_searches=tracker.n_full, acquisition=acquisition)
    return table


def _given_colour_finds_them(first: Frame, config: TrackConfig) -> bool:
    """Whether a given colour's first frame holds exactly the targets asked for.

    Then the motion scan of :func:`_acquire` could only choose those same blobs (or
    fail, and they would be taken anyway), so it is skipped: a short clip keeps its
    tracking at the decoding rate, with no second decoding of its start.
    """
    if config.color.auto:
        return False
    blobs = detect_blobs(np.asarray(first.image), config.color, roi=config.roi, min_area_px=config.min_area_px)
    return len(blobs) == config.n_targets


def _prepend(first: Frame, rest):
    """``first``, then the frames of ``rest`` (closed with this generator)."""
    try:
        yield first
        yield from rest
    finally:
        rest.close()


def _acquire(path, config: TrackConfig, info: VideoInfo):
    """The acquisition for a track: required for an ``auto`` colour, a help for a given one."""
    from wormtrack.acquire import AcquireConfig, AcquisitionError, acquire_video

    settings = AcquireConfig(n_targets=config.n_targets, color=config.color, roi=config.roi, start_s=config.start_s,
                             end_s=config.end_s, fps=config.fps, min_area_px=config.min_area_px, order=config.order)
    try:
        return acquire_video(path, settings, head_frames=config.learn_frames)
    except AcquisitionError as error:
        if config.color.auto:
            raise InputError(f"{info.path.name}: could not learn a target colour: {error.detail}; give --seed or --color") from None
        # A colour given by the user: its largest blobs, as asked.
        return None
