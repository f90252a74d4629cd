"""The object under a seed: its region, centre and colour, and the image it is matched in.

:func:`segment_around` finds the blob a seed lies on (or a patch with structure where no
blob stands out), :func:`choose_cue` whether it is matched by its chroma or its colour,
and :func:`_blob_centre` re-segments its own region in a later frame for its centroid.
:mod:`wormtrack.follow` follows it from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np

from wormtrack.errors import InputError

if TYPE_CHECKING:
    from wormtrack.follow import FollowConfig

__all__ = ["ObjectExtent", "ColourPrint", "segment_around", "choose_cue", "colour_print", "colour_kept", "CHROMA_MIN"]


@dataclass(frozen=True)
class ObjectExtent:
    """What was found around a seed.

    Attributes
    ----------
    x_px, y_px : float
        The object's centre (the region's centroid, or the seed for a fixed patch).
    half_w, half_h : int
        Half-sizes of the template around ``(x_px, y_px)``.
    area_px : float
        The region's area (NaN for a fixed patch).
    compact : bool
        Whether a compact region was found (else a fixed patch).
    colour : ndarray
        Mean BGR colour of the region (of the 3x3 pixels under the seed for a patch).
    background : ndarray
        Mean BGR colour of the ring around the region.
    """

    x_px: float
    y_px: float
    half_w: int
    half_h: int
    area_px: float
    compact: bool
    colour: np.ndarray = field(repr=False)
    background: np.ndarray = field(repr=False)


def _clip_rect(x0: int, y0: int, x1: int, y1: int, shape) -> tuple[int, int, int, int]:
    h, w = shape[:2]
    return max(0, x0), max(0, y0), min(w, x1), min(h, y1)


def _window(image, rect: tuple[int, int, int, int]) -> np.ndarray:
    """BGR pixels of ``rect = (x0, y0, x1, y1)`` (already inside the frame)."""
    x0, y0, x1, y1 = rect
    if hasattr(image, "bgr"):  # LazyImage: convert only this window
        return image.bgr((x0, y0, x1 - x0, y1 - y0))
    return image[y0:y1, x0:x1]


def segment_around(image, seed: tuple[float, float], config: FollowConfig | None = None) -> ObjectExtent:
    """Find the object under ``seed`` in ``image``: its centre and a template size.

    The object is the blob that differs from its surroundings at the seed: over a
    scale space of scale-normalised Laplacians of Gaussian (``sigma`` from 1 pixel up to
    a third of ``config.segment_px``; their magnitude over the colour channels), the
    response near the seed peaks at one or more scales; the largest scale whose peak is
    at least 0.8 of the strongest is the object's, its radius ``sigma * sqrt(2)``
    (a highlight or a texture inside the object peaks at a smaller scale). The centre is then the centroid of the blob's weights, each
    pixel within 1.5 radii weighing by its position between the ring's mean colour
    (two radii out, 0) and the blob's (1).

    Parameters
    ----------
    image : ndarray or LazyImage
        BGR frame.
    seed : (x, y)
        Pixel coordinates on the object (OpenCV pixel centres).
    config : FollowConfig, optional
        ``segment_px`` and ``patch_px`` are used (default ``FollowConfig()``).

    Returns
    -------
    ObjectExtent
        ``compact = False`` (a patch of ``patch_px`` on the seed, widened and
        heightened up to ``segment_px`` until its column and row means vary by 4 grey
        levels or more) when no blob stands out (no peak over scale, or a peak below
        6 grey levels of contrast).

    Raises
    ------
    InputError
        The seed lies outside the frame.
    """
    if config is None:
        from wormtrack.follow import FollowConfig

        config = FollowConfig()
    height, width = image.shape[:2]
    sx, sy = float(seed[0]), float(seed[1])
    if not (-0.5 <= sx < width - 0.5 and -0.5 <= sy < height - 0.5):
        raise InputError(f"seed {sx:g},{sy:g} lies outside the {width}x{height} frame")
    r = config.segment_px
    ix, iy = int(round(sx)), int(round(sy))
    rect = _clip_rect(ix - r, iy - r, ix + r + 1, iy + r + 1, image.shape)
    patch = np.ascontiguousarray(_window(image, rect)).astype(np.float32)
    ox, oy = rect[0], rect[1]
    px, py = ix - ox, iy - oy
    core = patch[max(0, py - 1) : py + 2, max(0, px - 1) : px + 2].reshape(-1, 3).mean(axis=0)
    # A fixed patch must hold structure along both axes to be located along both:
    # inside a large flat object it widens (and heightens) until it meets the edges.
    grey = patch.mean(axis=2)
    half_w = half_h = config.patch_px
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    # The template must fit inside the frame around the seed (with a pixel to spare
    # for sub-pixel sampling).
    ph, pw = grey.shape
    most_w = max(2, min(r, px - 1, pw - 2 - px))
    most_h = max(2, min(r, py - 1, ph - 2 - py))
    half_w, half_h = min(half_w, most_w), min(half_h, most_h)
    for _ in range(12):
        box = (slice(max(0, py - half_h), py + half_h + 1), slice(max(0, px - half_w), px + half_w + 1))
        grow_w = half_w < most_w and float(grey[box].mean(axis=0).std()) < 4.0
        grow_h = half_h < most_h and float(grey[box].mean(axis=1).std()) < 4.0
        # An edge alone (one gradient direction) can be located across it only.
        if not (grow_w or grow_h) and _isotropy(gx[box], gy[box]) < 0.2:
            grow_w, grow_h = half_w < most_w, half_h < most_h
        if not (grow_w or grow_h):
            break
        half_w = min(most_w, int(math.ceil(half_w * 1.4))) if grow_w else half_w
        half_h = min(most_h, int(math.ceil(half_h * 1.4))) if grow_h else half_h
    fallback = ObjectExtent(sx, sy, half_w, half_h, float("nan"), False, core.astype(np.float64), core.astype(np.float64))

    responses = []
    for sigma in 2.0 ** np.arange(0.0, math.log2(max(1.5, r / 3.0)) + 1e-9, 0.25):
        # Per colour channel: an object can differ from its surroundings in colour
        # more than in brightness. The magnitude over channels, in grey levels.
        laplacian = sigma**2 * cv2.Laplacian(cv2.GaussianBlur(patch, (0, 0), sigma), cv2.CV_32F, ksize=1)
        laplacian = np.sqrt((laplacian * laplacian).sum(axis=2) / 3.0)
        reach = max(1, int(round(0.7 * sigma)))
        near = laplacian[max(0, py - reach) : py + reach + 1, max(0, px - reach) : px + reach + 1]
        k = np.unravel_index(int(np.argmax(near)), near.shape)
        responses.append((float(sigma), float(near[k]), max(0, px - reach) + k[1], max(0, py - reach) + k[0]))
    values = np.array([abs(v) for _, v, _, _ in responses])
    # The largest scale that peaks nearly as strongly as the strongest: a texture, a
    # highlight or a lamp on the object peak too, at smaller scales, and may even be
    # the strongest; the object against its surroundings is the largest such blob.
    peaks = [i for i in range(1, len(values) - 1) if values[i] >= values[i - 1] and values[i] > values[i + 1]]
    if not peaks or max(values[i] for i in peaks) < 6.0:
        return fallback
    strongest = max(values[i] for i in peaks)
    found = None
    # Largest first; the seed must lie well inside the blob (a click is on the object).
    for peak in sorted((i for i in peaks if values[i] >= 0.8 * strongest), reverse=True):
        sigma, _, bx, by = responses[peak]
        radius = sigma * math.sqrt(2.0)
        found = _blob_centre(patch, bx, by, radius)
        if found is not None and math.hypot(found[0] - px, found[1] - py) <= max(2.0, 0.6 * radius):
            break
        found = None
    if found is None:
        return fallback
    cx, cy, colour, background, area = found
    if config.centre == "seed":
        cx, cy = sx - ox, sy - oy
    # The template holds the object and as much of its surroundings again: for a small
    # object the context (a rail, a track) is much of what makes it unique.
    half = int(math.ceil(max(4.0, config.context * radius)))
    return ObjectExtent(cx + ox, cy + oy, half, half, area, True, colour, background)


def _chroma(bgr: np.ndarray) -> np.ndarray:
    """CIE a*, b* of float BGR pixels (0-255): colour without brightness, so a grey,
    black or white surface is flat in it whatever its pattern."""
    lab = cv2.cvtColor(bgr * np.float32(1.0 / 255.0), cv2.COLOR_BGR2Lab)
    return np.ascontiguousarray(lab[..., 1:])


def choose_cue(image, extent: ObjectExtent, config: FollowConfig | None = None) -> str:
    """``"chroma"`` or ``"bgr"``: the image the object of ``extent`` is matched in.

    ``"auto"`` takes chroma for an object that is coloured on grey: its
    colour at least ``CHROMA_MIN`` from grey in CIE a*b*, and at least twice as far
    as the median pixel of the ring two radii around it (a median, so a leg or a
    tube crossing the ring does not count). That is a coloured part on a grey,
    black-and-white patterned floor, whose pattern would dominate a colour
    correlation; an object about as colourful as its surroundings keeps ``"bgr"``.

    Parameters
    ----------
    image : ndarray or LazyImage
        The seed frame (BGR).
    extent : ObjectExtent
        What :func:`segment_around` found in it.
    config : FollowConfig, optional
        ``cue`` (anything but ``"auto"`` is returned as it is) and ``context`` (the
        object's radius from its template's size); default ``FollowConfig(cue="auto")``.
    """
    if config is None:
        from wormtrack.follow import FollowConfig

        config = FollowConfig(cue="auto")
    if config.cue != "auto":
        return config.cue
    # A fixed patch (no blob found: a click off a small part's centre) is judged by the
    # colour under the seed, and the ring around the patch.
    radius = extent.half_w / config.context if extent.compact else float(max(extent.half_w, extent.half_h))
    reach = int(math.ceil(2 * radius + 3))
    ix, iy = int(round(extent.x_px)), int(round(extent.y_px))
    rect = _clip_rect(ix - reach, iy - reach, ix + reach + 1, iy + reach + 1, image.shape)
    chroma = np.hypot(*np.moveaxis(_chroma(_window(image, rect).astype(np.float32)), 2, 0))
    ys, xs = np.mgrid[rect[1]:rect[3], rect[0]:rect[2]]
    d = np.hypot(xs - extent.x_px, ys - extent.y_px)
    ring = chroma[(d >= 2 * radius) & (d <= 2 * radius + 2)]
    colour = float(np.hypot(*_chroma(np.asarray(extent.colour, np.float32).reshape(1, 1, 3))[0, 0]))
    surroundings = float(np.median(ring)) if ring.size else math.inf
    return "chroma" if colour >= CHROMA_MIN and colour >= 2.0 * surroundings else "bgr"


CHROMA_MIN = 10.0
"""Chroma (CIE a*b* distance from grey) of an object that ``cue="auto"`` matches by its colour."""


def _isotropy(gx: np.ndarray, gy: np.ndarray) -> float:
    """Smaller over larger eigenvalue of the gradients' structure tensor (0 for a
    straight edge, 1 for structure in every direction)."""
    xx, yy, xy = float(np.multiply(gx, gx).sum()), float(np.multiply(gy, gy).sum()), float(np.multiply(gx, gy).sum())
    mean, spread = 0.5 * (xx + yy), math.hypot(0.5 * (xx - yy), xy)
    return (mean - spread) / (mean + spread) if mean > 0 else 0.0


def _blob_centre(patch: np.ndarray, bx: float, by: float, radius: float, *, own_region: bool = False,
                 chromatic: bool = False):
    """Centroid of a blob of ``radius`` near (bx, by) in ``patch`` (float BGR):
    ``(x, y, colour, background, area)`` or None when it has no contrast.

    Every pixel within 1.5 radii weighs by its share of the blob's colour against the
    background's; with ``own_region``, only the blob's own region and its rim weigh
    (see :func:`_own_region`); with ``chromatic`` as well, the share of a coloured
    blob's colour only (:func:`_chromatic_share`).
    """
    h, w = patch.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    d = np.hypot(xs - bx, ys - by)
    inner = d <= max(1.0, 0.5 * radius)
    ring = (d >= 2.0 * radius) & (d <= 2.0 * radius + 2.0)
    if inner.sum() < 1 or ring.sum() < 8:
        return None
    colour = patch[inner].mean(axis=0).astype(np.float64)
    background = np.median(patch[ring], axis=0).astype(np.float64)
    axis = colour - background
    if float(axis @ axis) < 144.0:  # under 12 levels of contrast
        return None
    share = np.clip(((patch - background.astype(np.float32)) @ axis.astype(np.float32)) / float(axis @ axis), 0, 1)
    within = d <= 1.5 * radius
    chromatic_share = _chromatic_share(patch, colour, background, within, inner, patch[ring]) \
        if own_region and chromatic else None
    if chromatic_share is not None:
        share, within = chromatic_share
    elif own_region:
        within = _own_region(patch, share, colour, background, within, inner)
        if within is None:
            return None
    weight = np.where(within, share, 0.0)
    total = float(weight.sum())
    if total <= 0:
        return None
    return float((weight * xs).sum() / total), float((weight * ys).sum() / total), colour, background, total


SHARE_FLOOR = 0.15
"""A pixel's share of a coloured blob's colour off grey counts from this on (rescaled to
0-1 above it): the floor's own colour off grey (a tinted light: 0.04-0.09 on a rendered
board's white squares, unevenly around a foot) and a codec's chroma ringing around the
blob weigh otherwise. Single frames of the seeded renders, centroid RMSE: board 0.28 ->
0.07 px, clean 0.10 -> 0.07 px, 1.5 px blur 0.24 -> 0.17 px."""


def _chromatic_share(patch, colour, background, within, inner, ring_pixels) -> tuple[np.ndarray, np.ndarray] | None:
    """Each pixel's share of a coloured blob's colour, from the colour's part off the
    floor's grey only, and the region it is weighed over: ``(share, region)``, or None
    for a blob under 12 levels of colour off that grey.

    The floor's grey is the median direction of its colours around the blob
    (``ring_pixels``: a grey under a tinted light is a scaled copy of the tint whatever
    its brightness, and a median ignores a body or a leg crossing the ring).

    Whatever is grey beside the object (a floor's texture, a checkerboard's squares, a
    pale body joined to it) has a share of about 0 however bright or dark it is, so a
    rim pixel weighs by how much of the object it holds whichever grey it is mixed
    with. The full-colour share does not: a rim of the object and a pale body falls on
    neither side of the object-floor line, and was left out of the region (a 1.5 px
    blur, whose rims are 4-6 px wide, moved each rendered foot's centroid 0.5-0.7 px
    away from its body). The region: the connected pixels of at least half the share
    that hold most of the core, grown by a quarter of a radius (at least 3 px) for the
    rim.
    """
    ring = np.asarray(ring_pixels, np.float64)
    grey = np.median(ring / np.maximum(np.linalg.norm(ring, axis=1, keepdims=True), 1.0), axis=0)
    grey = grey / max(float(np.linalg.norm(grey)), 1e-9)
    axis = colour - background
    axis = axis - (axis @ grey) * grey  # the part off the floor's grey
    contrast2 = float(axis @ axis)
    if contrast2 < 144.0:
        return None
    share = ((patch - background.astype(np.float32)) @ axis.astype(np.float32)) / contrast2
    share = np.clip((share - SHARE_FLOOR) / (1 - SHARE_FLOOR), 0, 1)
    core = _core_component((share >= 0.5) & within, inner)
    if core is None:
        return None
    radius = math.sqrt(float(within.sum()) / math.pi) / 1.5
    rim = max(3, int(math.ceil(0.25 * radius)))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rim + 1, 2 * rim + 1))
    return share, (cv2.dilate(core.astype(np.uint8), disc) > 0) & within


def _core_component(mask: np.ndarray, inner: np.ndarray) -> np.ndarray | None:
    """The connected part of ``mask`` most of the core ``inner`` belongs to (a highlight or
    a mark may split the core), or None when the core holds none of it."""
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    votes = np.bincount(labels[inner].ravel())
    votes[0] = 0
    if votes.max(initial=0) == 0:
        return None
    return labels == int(np.argmax(votes))


def _own_region(patch, share, colour, background, within, inner) -> np.ndarray | None:
    """The pixels of the blob's own region and its rim, inside ``within``.

    Darker patches of a textured floor near the object lie along the line from the
    background's colour to the object's, and a body joined to the object covers more or
    less of the floor around it as it moves: weighed, both pull the centroid (0.8 px
    on a rendered foot joined to its body, and with the body as it moves). The region:
    the connected pixels within half the contrast of the object's colour that hold
    most of its core, grown by two pixels for the rim, where a pixel counts only as a
    mix of the object and the background (near the line between their colours).
    """
    axis = (colour - background).astype(np.float32)
    contrast2 = float(axis @ axis)
    offset = patch - colour.astype(np.float32)
    near = np.einsum("ijk,ijk->ij", offset, offset) <= 0.25 * contrast2
    core = _core_component(near & within, inner)
    if core is None:
        return None
    region = cv2.dilate(core.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    residual = patch - background.astype(np.float32) - share[..., None].astype(np.float32) * axis
    on_line = np.einsum("ijk,ijk->ij", residual, residual) <= 0.09 * contrast2
    return region & (near | on_line) & within


@dataclass(frozen=True)
class ColourPrint:
    """Where a seed's template is coloured, and in what colour.

    Attributes
    ----------
    coloured : ndarray of bool, shape (h, w)
        The template's pixels at least ``CHROMA_MIN`` from grey (within its mask).
    ab : ndarray, shape (n, 2)
        Their CIE a*, b*.
    """

    coloured: np.ndarray = field(repr=False)
    ab: np.ndarray = field(repr=False)


def colour_print(patch: np.ndarray, mask: np.ndarray | None = None) -> ColourPrint | None:
    """The coloured part of a seed's template (float BGR), or None for a grey one.

    Parameters
    ----------
    patch : ndarray, shape (h, w, 3)
        The template's BGR pixels in the seed frame.
    mask : ndarray, optional
        The pixels it is matched over (> 0), as the template's mask.

    Returns
    -------
    ColourPrint or None
        None when fewer than 4 pixels, or under 5 % of the template, are coloured: a
        grey object (a ball, a cart) has no colour to lose.
    """
    ab = _chroma(np.asarray(patch, np.float32))
    inside = mask[..., 0] > 0 if mask is not None else np.ones(ab.shape[:2], bool)
    coloured = (np.hypot(ab[..., 0], ab[..., 1]) >= CHROMA_MIN) & inside
    if int(coloured.sum()) < max(4, 0.05 * int(inside.sum())):
        return None
    return ColourPrint(coloured, ab[coloured])


def colour_kept(patch: np.ndarray, reference: ColourPrint) -> float:
    """The share of the seed template's coloured pixels that keep their colour in ``patch``.

    A pixel keeps it while its chroma is at least 0.4 of the seed's (the light may dim)
    and its hue within 45 degrees. A seed on an object's edge, or beside it, makes a
    template of the object and the floor; once the object has moved on, the floor's
    part may still match well (a checkerboard's squares dominate a correlation), and
    only the colour shows that the object has gone.

    Parameters
    ----------
    patch : ndarray, shape (h, w, 3)
        BGR pixels where the template matched, the template's size.
    reference : ColourPrint
        From :func:`colour_print` on the seed frame's template.
    """
    ab = _chroma(np.asarray(patch, np.float32))[reference.coloured]
    chroma, seed_chroma = np.hypot(ab[:, 0], ab[:, 1]), np.hypot(reference.ab[:, 0], reference.ab[:, 1])
    cosine = (ab * reference.ab).sum(axis=1) / (chroma * seed_chroma + 1e-9)
    return float(np.mean((chroma >= 0.4 * seed_chroma) & (cosine >= math.cos(math.radians(45.0)))))
