"""The scene's light against a reference frame, so that a colour box keeps holding while the light changes.

A colour box (:class:`wormtrack.blobs.ColorModel`) is chosen in the first frames. When the
light dims, brightens, flickers, takes a colour cast or a shadow passes, the targets'
pixels leave the box although the targets have not changed. Here the change is measured
on the *background*: each pixel's ratio to the same pixel of a reference frame, per
channel, over the pixels that are not a target's (neither in the reference nor now). In
tiles of about :data:`TILE_PX` pixels, the background's pixels share one ratio (the
light's change, spread by noise) while pixels where something else now stands scatter:
the ratios' peak is the tile's gain, and a tile without a clear peak (a large object
moved in) says nothing. The gains are interpolated between the tiles' centres; dividing
a window by them gives it back the reference's light, and the fixed box is applied to
the result (areas and centres still come from the window as it is).

The targets' own colour is never used to correct them: a target whose colour changes
while the scene's light does not (another object, a painted marker that fell off) stays
out of the box, and is lost rather than followed.

Coordinates: pixel centres at integer positions, x right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["SceneLight", "TILE_PX"]

#: Side of the tiles a gain is measured in (pixels): several target diameters, so a
#: tile shows background beside a target, yet small enough to follow a shadow across
#: the scene.
TILE_PX = 128

#: Gains within this much of 1 leave a window as it is: a colour box has room for so
#: small a change, and a steady or slightly flickering light gives the same detections
#: as without any correction.
_DEADBAND = 0.10

#: The largest correction trusted (a gain beyond it is clipped): a scene 3x darker or
#: brighter than its reference has lost too much of its colour to be corrected.
_MAX_GAIN = 3.0

#: Levels this near 0 or 255 are clipped in one of the two frames: their ratio says nothing.
_CLIP_DN = 8

#: A tile needs this many usable pixels for a gain of its own (else it takes the others').
_MIN_PIXELS = 20  # sampled pixels

#: A pixel agrees with its tile's change of light within this difference of log gain
#: (noise, compression) ...
_AGREE = 0.06
#: ... and a tile's gain is trusted when at least this share of its pixels agree.
_MIN_AGREEING = 0.35
#: Bins of the mean log gain the peak is looked for in: centres from _LEVEL_LO, _LEVEL_BIN
#: apart (beyond log :data:`_MAX_GAIN` in the end bins).
_LEVEL_LO, _LEVEL_BIN, _LEVEL_N = -1.1, 0.02, 111

#: The gains are measured on every this many pixels along x and y.
_STEP = 8


@dataclass(frozen=True, eq=False)
class SceneLight:
    """A reference frame's light, and the gain of any window of a later frame against it.

    Parameters
    ----------
    reference : ndarray
        BGR ``uint8`` image of the reference frame (or of the region tracked).
    usable : ndarray
        ``bool`` image, True where the reference shows background: not a target's colour
        (nor within a few pixels of it) and not clipped.
    origin : (int, int)
        Where ``reference``'s top-left pixel lies in the frame.

    Examples
    --------
    >>> light = SceneLight.from_frame(first_bgr, color)  # doctest: +SKIP
    >>> seen = light.in_reference_light(window_bgr, (x, y), color, color.mask(hsv))  # doctest: +SKIP
    """

    reference: np.ndarray
    usable: np.ndarray
    origin: tuple[int, int] = (0, 0)

    @classmethod
    def from_frame(cls, bgr: np.ndarray, color, origin: tuple[int, int] = (0, 0)) -> SceneLight:
        """The reference light of one frame.

        Parameters
        ----------
        bgr : ndarray
            The reference frame (or region), BGR ``uint8``.
        color : ColorModel
            The targets' colour box: its pixels are not background.
        origin : (int, int)
            Where ``bgr``'s top-left pixel lies in the frame.
        """
        reference = np.ascontiguousarray(bgr)
        targets = color.mask(cv2.cvtColor(reference, cv2.COLOR_BGR2HSV))
        return cls(reference, _unclipped(reference) & ~_grown(targets, _STEP // 2), (int(origin[0]), int(origin[1])))

    def in_reference_light(self, patch: np.ndarray, origin: tuple[int, int], color, box: np.ndarray) -> np.ndarray | None:
        """``patch`` as it would look in the reference's light, or None if the light has not changed.

        Parameters
        ----------
        patch : ndarray
            BGR ``uint8`` window of a frame.
        origin : (int, int)
            Where ``patch``'s top-left pixel lies in the frame.
        color : ColorModel
            The targets' colour box.
        box : ndarray
            ``color``'s mask of ``patch`` as it is (``uint8``, 255 inside): pixels
            already known to be a target's.

        Returns
        -------
        ndarray or None
            The corrected window (``uint8``), None when every gain is within
            :data:`_DEADBAND` of 1 (or nothing of the reference overlaps the window).
        """
        ref, usable = self._overlap(patch.shape, origin)
        if ref is None:
            return None
        # The gains are measured on every _STEP-th pixel (a window's light varies over
        # tiles, not pixels), and applied to the whole window once.
        now, then, box = patch[::_STEP, ::_STEP], ref[::_STEP, ::_STEP], box[::_STEP, ::_STEP]
        usable = usable[::_STEP, ::_STEP] & _unclipped(now)
        # Two passes: the pixels in the box as the window is, then those in the box once
        # corrected (a dimmed target is only partly in the box before).
        tiles = _tile_gains(now, then, usable & ~_grown(box))
        if tiles is None:
            return None
        seen = color.mask(cv2.cvtColor(_apply(now, _field(tiles, now.shape)), cv2.COLOR_BGR2HSV))
        tiles = _tile_gains(now, then, usable & ~_grown(cv2.bitwise_or(box, seen)))
        return _apply(patch, _field(tiles, patch.shape)) if tiles is not None else None

    def _overlap(self, shape, origin):
        """The reference's pixels and usable mask under a window; None when they do not match it."""
        x = int(origin[0]) - self.origin[0]
        y = int(origin[1]) - self.origin[1]
        h, w = shape[:2]
        rh, rw = self.reference.shape[:2]
        if x < 0 or y < 0 or x + w > rw or y + h > rh or w == 0 or h == 0:
            return None, None
        return self.reference[y : y + h, x : x + w], self.usable[y : y + h, x : x + w]


def _unclipped(bgr: np.ndarray) -> np.ndarray:
    return cv2.inRange(bgr, (_CLIP_DN,) * 3, (255 - _CLIP_DN,) * 3) > 0


def _grown(mask: np.ndarray, radius: int = 1) -> np.ndarray:
    """``mask`` grown by ``radius`` pixels (a target's blurred edge is not background), as bool;
    on the sampled grid, one sample is :data:`_STEP` pixels."""
    return cv2.dilate(mask, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)) > 0


def _tile_gains(now: np.ndarray, then: np.ndarray, usable: np.ndarray) -> np.ndarray | None:
    """Per-channel gain of ``now``'s background against ``then``'s in each tile, ``(ny, nx, 3)``
    (a tile that shows no clear change of light takes the others' median); None when no
    tile does, or the gain is 1 within the dead band everywhere."""
    h, w = usable.shape
    tile = TILE_PX / _STEP
    ny, nx = max(1, round(h / tile)), max(1, round(w / tile))
    tiles = np.full((ny, nx, 3), np.nan, np.float32)
    # Only usable pixels are read, where `then` is unclipped (>= _CLIP_DN); the floor keeps the rest finite.
    ratio = now.astype(np.float32) / np.maximum(then, 1).astype(np.float32)
    for i in range(ny):
        for j in range(nx):
            ys = slice(i * h // ny, (i + 1) * h // ny)
            xs = slice(j * w // nx, (j + 1) * w // nx)
            values = ratio[ys, xs][usable[ys, xs]]
            gain = _background_gain(values) if len(values) >= _MIN_PIXELS else None
            if gain is not None:
                tiles[i, j] = gain
    known = np.isfinite(tiles[..., 0])
    if not known.any():
        return None
    if not known.all():
        tiles[~known] = np.median(tiles[known], axis=0)
    tiles = np.clip(tiles, 1.0 / _MAX_GAIN, _MAX_GAIN)
    return None if np.all(np.abs(tiles - 1.0) <= _DEADBAND) else tiles


def _background_gain(ratios: np.ndarray) -> np.ndarray | None:
    """The per-channel gain of the most common change among ``ratios`` (``(n, 3)``), or None.

    A change of light scales the same background alike, so its pixels' ratios gather in
    one narrow peak (their spread is the noise); pixels where something else now stands
    (a moving body, its shadow) scatter, or gather apart. The peak is found on the mean
    log ratio and must hold :data:`_MIN_AGREEING` of the pixels; its pixels' median per
    channel is the gain (a colour cast scales the channels apart).
    """
    # The common case first, and cheaply: most of the tile as it was, the light unchanged.
    if np.count_nonzero(np.all(np.abs(ratios - 1.0) <= _AGREE, axis=1)) >= 0.5 * len(ratios):
        return np.ones(3, np.float32)
    level = np.log(ratios).mean(axis=1)
    bins = np.clip(np.rint((level - _LEVEL_LO) / _LEVEL_BIN).astype(np.intp), 0, _LEVEL_N - 1)
    counts = np.bincount(bins, minlength=_LEVEL_N)
    peak = int(np.argmax(np.convolve(counts, np.ones(3), mode="same")))
    agree = np.abs(level - (_LEVEL_LO + peak * _LEVEL_BIN)) <= _AGREE
    if np.count_nonzero(agree) < max(_MIN_PIXELS, _MIN_AGREEING * len(level)):
        return None
    return np.median(ratios[agree], axis=0)


def _field(tiles: np.ndarray, shape) -> np.ndarray:
    """The tiles' gains over an image of ``shape``: one ``(3,)`` gain, or bilinear between
    the tiles' centres (constant beyond them), a smooth field without seams."""
    if tiles.shape[:2] == (1, 1):
        return tiles[0, 0]
    return cv2.resize(tiles, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def _apply(patch: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """``patch`` divided by ``gain``, rounded back to ``uint8``."""
    if gain.ndim == 1:
        return cv2.transform(patch, np.diag(1.0 / gain).astype(np.float32))
    return np.clip(np.rint(patch / gain), 0, 255).astype(np.uint8)
