"""Colour targets in one frame: which pixels are a target's, and where its centre and edges lie.

The pipeline for one frame is

1. a coarse *hard* mask: HSV thresholds of a :class:`ColorModel`, closed and split into
   connected components (:func:`detect_blobs`);
2. a *soft* mask around each component that is linear in colour: each pixel's weight is
   its position between the local background colour (0) and the target's colour (1), so
   a pixel half covered by the target weighs 0.5. Centroids, areas and edges are sums
   over these weights, which is what makes them sub-pixel (:func:`soft_weights`).

Linking the detections of successive frames into targets is :mod:`wormtrack.linking`;
:func:`wormtrack.track.track_targets` runs both over a video.

The same functions serve the robot analysis: :func:`measure_extent_along_axis` (and
:func:`blob_extent`) give the extent of a casing along the travel axis from the same soft
mask, to a few hundredths of a pixel on clean 4:2:0 video.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from wormtrack.errors import InputError, check_all
from wormtrack.lighting import SceneLight

__all__ = [
    "ColorModel",
    "Blob",
    "Extent",
    "PRESETS",
    "learn_color",
    "detect_blobs",
    "soft_weights",
    "blob_extent",
    "measure_extent_along_axis",
    "unit_axis",
]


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
    min_area_px : float
        Smaller components are noise.
    max_area_fraction : float
        Larger components (as a fraction of the image) are walls and tables, not targets.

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
            "blob(s) in the first frames; give `color` explicitly or an `roi` around the targets"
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
        Median BGR colour of the hard-mask component (in the reference's light when
        detected with a :class:`wormtrack.lighting.SceneLight`).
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

    Attributes
    ----------
    lo_px, hi_px : float
        Coordinates along the unit axis ``u``, measured from the image origin:
        ``s = x * u_x + y * u_y`` in pixels; ``lo_px < hi_px``.
    width_px : float
        The blob's size across the axis (its mean height in the strip).
    axis : (u_x, u_y)
        The unit axis.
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
    light: SceneLight | None = None,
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
    light : SceneLight, optional
        A reference frame's light: the colour box is applied to the image as it would
        look in that light (see :mod:`wormtrack.lighting`), so a dimmed, brightened or
        tinted scene keeps its targets. Areas and centres come from the image as it is.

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
    box = color.mask(cv2.cvtColor(patch, cv2.COLOR_BGR2HSV))
    seen = light.in_reference_light(patch, (x0, y0), color, box) if light is not None else None
    if seen is not None:
        # Pixels in the box as they are stay in: a correction can only give back pixels
        # the light took out, so a wrong one (a hand taken for a shadow) costs nothing.
        box = cv2.bitwise_or(box, color.mask(cv2.cvtColor(seen, cv2.COLOR_BGR2HSV)))
    else:
        seen = patch
    # Closing joins a marker split by a specular highlight or a thin dark line.
    mask = cv2.morphologyEx(box, cv2.MORPH_CLOSE, _disk(1))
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
        # The colour in the reference's light: what the target's model compares.
        colour = _median_colour(seen[sy0:sy1, sx0:sx1], core)
        blobs.append(Blob(cx, cy, total, (x + x0, y + y0, w, h), area, weights, (sx0 + x0, sy0 + y0), colour))
    blobs.sort(key=lambda b: b.area_px, reverse=True)
    return blobs


def unit_axis(axis: Sequence[float]) -> np.ndarray:
    """``axis`` scaled to unit length.

    Parameters
    ----------
    axis : (u_x, u_y)
        A direction in image coordinates, any length.

    Raises
    ------
    InputError
        Not a finite, non-zero 2-vector.
    """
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

    Parameters
    ----------
    blob : Blob
        A detection of :func:`detect_blobs`, with its soft mask.
    axis : (u_x, u_y)
        Direction (image coordinates, any length) along which to measure.
    trim_px : int
        Columns left out at each end of the fully covered run when its median width
        ``W`` is taken.

    Returns
    -------
    Extent or None
        None when the blob has no weight.
    """
    u = unit_axis(axis)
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
        The target's colour box (learnt already, not ``auto``).
    axis : (u_x, u_y)
        Direction (image coordinates, any length) along which to measure, e.g. the
        travel axis from :func:`wormtrack.calibrate.estimate_travel_axis`.
    min_area_px : float
        Smallest hard-mask blob taken (see :func:`detect_blobs`).
    margin_px : int
        Soft-mask support beyond the hard mask (see :func:`soft_weights`).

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
