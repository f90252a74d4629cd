"""Seeded local tracking: follow any object clicked on in one frame, through clutter.

Where :mod:`wormtrack.blobs` finds targets by their colour, this module follows whatever
lies under a seed point (a ball, a cart, a marker of no particular colour), the way a
Tracker (Open Source Physics) user clicks on an object and expects it followed:

1. **Extent** (:func:`segment_around`, in :mod:`wormtrack.seed_object`): the blob under the seed, from a colour scale
   space of Laplacians of Gaussian (the largest scale that peaks nearly as strongly as
   the strongest, so that a highlight or a lamp inside a ball does not win), its centre
   the centroid of its colour weights. Where no blob stands out, a patch on the seed
   that grows until it holds structure in both directions (a patch of a straight edge
   can be located across the edge only).
2. **Prediction**: constant velocity (an alpha-beta filter), and a search radius of four
   times the running RMS of the prediction errors, so that it widens for an
   accelerating object and narrows for a steady one.
3. **Appearance**: normalised cross-correlation (``cv2.matchTemplate``,
   ``TM_CCOEFF_NORMED``, colour) of a template over the object's disc only (the
   background in the template's corners changes as the object moves), the peak refined
   by a 2-D quadratic fitted to the 3x3 scores around it. The template is blended with
   the matched patch only after confident matches, and only while the blend still
   matches the seed frame's template: a template that adapts freely walks onto the
   background.
4. **Confidence and loss**: the score is the correlation at the peak (0-1). A score
   below ``min_score``, two candidates of nearly the same cost (ambiguity), a peak
   stretched along a ridge (an edge sliding along itself), a candidate beyond the
   search radius (a jump the motion does not allow) or one that already looked the
   same at the same place in the previous frame while the object was elsewhere (a
   static look-alike) give ``ok = 0`` and NaN, never a held position. A lost object is
   searched for from its last sighting to its coasted prediction, the radius growing
   by its speed each frame (a bounce turns the velocity round), and taken up again
   once it matches ``reacquire_score``.
5. **Several targets**: each target's candidate peaks are pooled, peaks closer than
   half an object apart are one object, and the targets are assigned to objects by
   cost (correlation and distance from the prediction,
   :func:`wormtrack.linking.assign_min_cost`). An object two targets both claim with
   similar costs (a crossing) goes to neither: both coast until they separate.

Measured choices (renders with known positions; Tracker's hand-marked clips):

- sub-pixel peak: the 2-D quadratic gave 0.10 px RMSE on a clean textured render and
  0.075 px with noise; an ECC translation refinement (``cv2.findTransformECC``, the
  whole template) 0.53 and 0.50 px;
- correlation over the object's disc against the whole template: ball clips 1.76 and
  1.58 px against 2.01 and 1.69 px, and scores that stay above 0.72 on clutter renders
  (against 0.52);
- reported centre: the template's match, the template centred on the object's centre
  found at the seed (default), against re-segmenting the blob in every frame (0.10
  against 0.25 px on the render; on the hand marks 2.01/1.69/0.78 px against
  1.74/1.78/1.00 px for the slow ball, fast ball and cart 2, unmasked) and against
  keeping the seed itself as the reference point (off by the first mark's own error:
  2.2 px on the slow ball).

Frames before the seed frame are tracked backward from it, in reverse order, by a
tracker started from the same seed.

Coordinates: pixel centres at integer positions (OpenCV's convention), x right, y down.
Tracker's marks put pixel centres at ``i + 0.5``: see :func:`read_tracker_marks`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.linking import assign_min_cost
from wormtrack.marks import estimate_mark_noise, read_tracker_marks
from wormtrack.peaks import local_peaks, peak_roundness, subpixel_peak
from wormtrack.schema import TRACK_COLUMNS
from wormtrack.seed_object import (
    ObjectExtent,
    _blob_centre,
    _chroma,
    _clip_rect,
    _window,
    choose_cue,
    colour_kept,
    colour_print,
    segment_around,
)
from wormtrack.video import VideoInfo, decode_lazily, frame_progress, iter_frames

__all__ = [
    "FollowConfig",
    "ObjectExtent",
    "FollowResult",
    "segment_around",
    "follow_seeds",
    "parse_seeds",
    "read_tracker_marks",
    "track_seeded",
    "estimate_mark_noise",
    "choose_cue",
]


@dataclass(frozen=True)
class FollowConfig:
    """Settings of the seeded tracker (:func:`follow_seeds`).

    Parameters
    ----------
    min_score : float
        Correlation (0-1) below which a match is not the object: ``ok = 0``.
    reacquire_score : float
        Correlation needed to take an object up again after a loss (higher than
        ``min_score``: a wider search meets more look-alikes).
    update_score : float
        Correlation above which the template is blended with the matched patch.
    update_rate : float
        Weight of the new patch in that blend (0 keeps the seed frame's template).
    patch_px : int
        Half-size (pixels) of the fallback template when no compact object is found
        around the seed.
    search_px : float
        Search radius (pixels) around the seed in the first frame after it, before any
        motion has been measured; also the smallest radius after a loss.
    max_search_px : float
        Largest search radius, reached while an object stays lost.
    min_reach_px : float
        Smallest search radius while the object is followed.
    min_reach_radii : float
        And at least this many object radii: an object at rest for long has a
        tiny prediction error, yet it may start to move at any frame (a foot that
        lifts off), faster than ``min_reach_px`` in its first frame of motion.
    ambiguity : float
        Two candidate peaks further apart than half the object whose costs differ by
        less than this make a match ambiguous (``ok = 0``).
    min_roundness : float
        Smallest ratio of the correlation peak's two curvatures (1 for a round peak):
        below it the peak is a ridge, the position along it unknown (``ok = 0``).
        Measured: 0.27-0.9 on the followed balls, carts and renders, 0.02-0.08 for a
        patch of an edge sliding along a rail.
    keep_score : float
        The blended template must still correlate this well with the seed frame's
        template, or it is not blended (a template that adapts freely walks onto the
        background).
    centre : {"blob", "template", "seed"}
        Reported position: the centroid of the object's region re-segmented in the
        matched window (``"blob"``, falls back to the template's position when the
        region is not found), the template's matched position, the template being
        centred on the object's centre found around the seed (``"template"``), or
        centred on the seed itself (``"seed"``). Measured against hand marks and
        renders: see the module notes.
    segment_px : int
        Half-size of the patch searched around the seed for the object (and the
        largest half-size of a fallback patch).
    context : float
        Template half-size in object radii (the object and a little of its
        surroundings).
    mask : bool
        Correlate over the object's disc only (radius + 1.5 px), not the template's
        corners, whose background changes as the object moves.
    cue : {"bgr", "chroma", "auto"}
        What is correlated: the colour image (``"bgr"``), or its chroma only (CIE
        a*, b*: ``"chroma"``), in which a grey, black and white floor is flat and a
        coloured object the only structure; ``"auto"`` takes chroma for an object
        whose colour stands out of the grey (see :func:`choose_cue`).
    keep_colour : float
        Share (0-1) of the seed template's coloured pixels that a match must keep in
        their colour, or it has left the object: ``ok = 0``, and a warning names the
        seed (:func:`wormtrack.seed_object.colour_kept`). A seed on an object's edge or
        beside it makes a template of the object and the floor, and once the object
        has moved on the floor's part may still match well. 0 (default) turns the
        check off; it applies to templates matched in BGR (``cue``) that hold colour.
    """

    min_score: float = 0.5
    reacquire_score: float = 0.6
    update_score: float = 0.8
    update_rate: float = 0.1
    keep_score: float = 0.8
    patch_px: int = 10
    search_px: float = 96.0
    max_search_px: float = 160.0
    min_reach_px: float = 4.0
    min_reach_radii: float = 0.0
    ambiguity: float = 1.0
    min_roundness: float = 0.15
    centre: str = "template"
    segment_px: int = 64
    context: float = 1.3
    mask: bool = True
    cue: str = "bgr"
    keep_colour: float = 0.0

    def __post_init__(self) -> None:
        check_all(
            [
                None if 0 <= self.min_score < 1 else f"min_score must be in [0, 1), not {self.min_score}",
                None if self.min_score <= self.reacquire_score <= 1 else f"reacquire_score must be in [min_score, 1], not {self.reacquire_score}",
                None if 0 <= self.update_score <= 1 else f"update_score must be in [0, 1], not {self.update_score}",
                None if 0 <= self.update_rate < 1 else f"update_rate must be in [0, 1), not {self.update_rate}",
                None if 2 <= self.patch_px <= 200 else f"patch_px must be 2-200, not {self.patch_px}",
                None if self.search_px > 0 else f"search_px must be positive, not {self.search_px}",
                None if self.max_search_px >= self.search_px else f"max_search_px ({self.max_search_px}) must be >= search_px ({self.search_px})",
                None if self.min_reach_px > 0 else f"min_reach_px must be positive, not {self.min_reach_px}",
                None if self.min_reach_radii >= 0 else f"min_reach_radii must be >= 0, not {self.min_reach_radii}",
                None if self.ambiguity >= 0 else f"ambiguity must be >= 0, not {self.ambiguity}",
                None if 0 <= self.min_roundness <= 1 else f"min_roundness must be in [0, 1], not {self.min_roundness}",
                None if 0 <= self.keep_score <= 1 else f"keep_score must be in [0, 1], not {self.keep_score}",
                None if self.centre in ("blob", "template", "seed") else f"centre must be 'blob', 'template' or 'seed', not {self.centre!r}",
                None if 8 <= self.segment_px <= 400 else f"segment_px must be 8-400, not {self.segment_px}",
                None if self.cue in ("bgr", "chroma", "auto") else f"cue must be 'bgr', 'chroma' or 'auto', not {self.cue!r}",
                None if 0 <= self.keep_colour <= 1 else f"keep_colour must be in [0, 1], not {self.keep_colour}",
            ],
            context="follow settings",
        )


def parse_seeds(text: str | Sequence[Sequence[float]] | None) -> tuple[tuple[float, float], ...] | None:
    """Read ``"X,Y;X,Y"`` (pixels, OpenCV pixel centres) or a sequence of pairs.

    Parameters
    ----------
    text : str, sequence of (x, y), or None
        The seed points; None stays None.

    Raises
    ------
    InputError
        Not pairs of finite numbers.
    """
    if text is None:
        return None
    if isinstance(text, str):
        parts = [p for p in text.replace(" ", "").split(";") if p]
        pairs = [p.split(",") for p in parts]
    else:
        pairs = [list(p) for p in text]
    try:
        seeds = tuple((float(p[0]), float(p[1])) for p in pairs if len(p) == 2)
        if len(seeds) != len(pairs) or not seeds:
            raise ValueError
    except (TypeError, ValueError, IndexError):
        raise InputError(f"bad seeds {text!r}: use X,Y or X,Y;X,Y (pixels)") from None
    if not all(math.isfinite(v) for s in seeds for v in s):
        raise InputError(f"bad seeds {text!r}: coordinates must be finite")
    return seeds


# ---------------------------------------------------------------------------------
# Matching (the object's extent around a seed: wormtrack.seed_object)


@dataclass
class _Candidate:
    x: float  # template centre, frame coordinates
    y: float
    score: float
    roundness: float = 1.0


_MIN_HALF_PX = 4
"""Smallest template half-size (pixels) left for an object seeded at the frame's edge."""


class _Follower:
    """One seeded target: template, motion state, loss and re-acquisition."""

    def __init__(self, image, extent: ObjectExtent, frame: int, config: FollowConfig):
        self.config = config
        self.extent = extent
        self.half = (extent.half_w, extent.half_h)
        self.size = float(max(2 * extent.half_w + 1, 2 * extent.half_h + 1))
        self.radius = extent.half_w / config.context
        self.cue = choose_cue(image, extent, config)
        template = self._patch(image, extent.x_px, extent.y_px)
        if template is None:
            # An object near the frame's edge: a template cut down to what is in view.
            height, width = image.shape[:2]
            fit = (int(min(self.half[0], math.floor(extent.x_px), math.floor(width - 1 - extent.x_px))),
                   int(min(self.half[1], math.floor(extent.y_px), math.floor(height - 1 - extent.y_px))))
            if min(fit) >= _MIN_HALF_PX:
                self.half = fit
                self.size = float(max(2 * fit[0] + 1, 2 * fit[1] + 1))
                template = self._patch(image, extent.x_px, extent.y_px)
        if template is None:
            raise InputError(f"seed {extent.x_px:.1f},{extent.y_px:.1f} is too close to the frame's edge for a template")
        self.first = template
        self.template = template.copy()
        self.mask = None
        if extent.compact and config.mask:
            # Correlate over the object and a pixel beyond its edge only: the background
            # in the template's corners changes as the object moves over it.
            hw, hh = self.half
            ys, xs = np.mgrid[-hh : hh + 1, -hw : hw + 1]
            disc = (np.hypot(xs, ys) <= self.radius + 1.5).astype(np.float32)
            self.mask = np.repeat(disc[..., None], template.shape[2], axis=2)
        # The colour in a template matched in BGR (a seed on grey beside a coloured part):
        # a match that has lost it has left the object. A template matched by its chroma
        # carries its colour in the match already, and the colour of a real part varies
        # more than the check allows (the 2018 GeckoBot's feet: in a fifth of the frames
        # under a third of their seed frame's chroma, followed right).
        self.colour = colour_print(self._patch(image, extent.x_px, extent.y_px, bgr=True), self.mask) \
            if self.cue == "bgr" else None
        self.left_frames = 0
        self.pos = np.array([extent.x_px, extent.y_px])
        self.vel = np.zeros(2)
        self.velocity_known = False
        self.last_frame = frame
        self.missing = 0
        self.rms_error = float("nan")

    # -- geometry ---------------------------------------------------------------
    def _patch(self, image, x: float, y: float, *, bgr: bool = False) -> np.ndarray | None:
        """The template-sized patch centred on (x, y), sub-pixel (bilinear); in BGR with ``bgr``."""
        hw, hh = self.half
        height, width = image.shape[:2]
        if x - hw < 0 or y - hh < 0 or x + hw > width - 1 or y + hh > height - 1:
            return None
        rect = _clip_rect(int(math.floor(x)) - hw - 1, int(math.floor(y)) - hh - 1, int(math.floor(x)) + hw + 3, int(math.floor(y)) + hh + 3, image.shape)
        window = _window(image, rect).astype(np.float32)
        patch = cv2.getRectSubPix(window, (2 * hw + 1, 2 * hh + 1), (x - rect[0], y - rect[1]))
        return _chroma(patch) if self.cue == "chroma" and not bgr else patch

    def _look(self, image, rect: tuple[int, int, int, int]) -> np.ndarray:
        """The pixels of ``rect`` in the space the templates are matched in."""
        window = _window(image, rect).astype(np.float32)
        return _chroma(window) if self.cue == "chroma" else window

    def predict(self, frame: int) -> np.ndarray:
        return self.pos + self.vel * (frame - self.last_frame)

    def reach(self, frame: int) -> float:
        """Search radius around the prediction for ``frame``."""
        c = self.config
        if not self.velocity_known:
            base = c.search_px
        else:
            base = max(c.min_reach_px, c.min_reach_radii * self.radius, 4.0 * self.rms_error + 1.0)
        gap = max(1, abs(frame - self.last_frame))
        if gap > 1:
            # Coasting: the position's uncertainty grows with the time unseen, by up to
            # the speed per frame (a bounce turns the velocity round).
            speed = float(np.hypot(*self.vel))
            base += (gap - 1) * max(base, speed + 2.0)
        return float(min(c.max_search_px, base))

    # -- matching ---------------------------------------------------------------
    def candidates(self, image, frame: int) -> tuple[list[_Candidate], float]:
        """Candidate positions of the object in ``frame`` (best first) and the best score."""
        p = self.predict(frame)
        reach = self.reach(frame)
        if self.missing:
            # Lost: search the whole way from where it was last seen to where it would
            # be by now (it may have bounced or stopped), widened by the reach.
            half_way = 0.5 * float(np.hypot(*(p - self.pos)))
            p = 0.5 * (p + self.pos)
            reach += half_way
        hw, hh = self.half
        margin = int(math.ceil(reach)) + 2
        rect = _clip_rect(
            int(math.floor(p[0])) - hw - margin, int(math.floor(p[1])) - hh - margin,
            int(math.floor(p[0])) + hw + margin + 2, int(math.floor(p[1])) + hh + margin + 2, image.shape,
        )
        x0, y0, x1, y1 = rect
        if x1 - x0 < 2 * hw + 1 or y1 - y0 < 2 * hh + 1:
            return [], 0.0
        window = self._look(image, rect)
        scores = self._scores(window, self.template)
        best_score = float(scores.max()) if scores.size else 0.0
        floor = min(self.config.min_score, best_score)
        found = []
        step = max(1, int(round(min(hw, hh) / 3)))
        for ix, iy, score in local_peaks(scores, floor, radius=max(1, int(0.5 * min(hw, hh)))):
            dx, dy = subpixel_peak(scores, ix, iy)
            found.append(_Candidate(x0 + hw + ix + dx, y0 + hh + iy + dy, score, peak_roundness(scores, ix, iy, step)))
        return found, best_score

    def _scores(self, window: np.ndarray, template: np.ndarray) -> np.ndarray:
        if self.mask is not None:
            scores = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED, mask=self.mask)
        else:
            scores = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
        # A flat window makes the normalisation 0/0: such places are not the object.
        scores[~(np.abs(scores) <= 1.0001)] = 0.0
        return scores

    def cost(self, candidate: _Candidate, frame: int) -> float:
        """Lower is better: a negative log-likelihood of the correlation's shortfall
        (a spread of 0.1) and of the distance from the prediction (a spread of a
        quarter of the search radius)."""
        appearance = (1.0 - candidate.score) / 0.1
        if not self.velocity_known:
            return appearance  # anywhere within the first search radius alike
        return appearance + 0.5 * (4.0 * self._distance(candidate, frame) / self.reach(frame)) ** 2

    def within_gate(self, candidate: _Candidate, frame: int) -> bool:
        return self._distance(candidate, frame) <= self.reach(frame)

    def _distance(self, candidate: _Candidate, frame: int) -> float:
        """Distance from the prediction; while lost, from the nearest point between the
        last sighting and the prediction."""
        point = np.array([candidate.x, candidate.y])
        p = self.predict(frame)
        if not self.missing:
            return float(np.hypot(*(point - p)))
        span = p - self.pos
        length2 = float(span @ span)
        t = 0.0 if length2 == 0 else float(np.clip((point - self.pos) @ span / length2, 0.0, 1.0))
        return float(np.hypot(*(point - (self.pos + t * span))))

    def static_lookalike(self, candidate: _Candidate, previous) -> bool:
        """Whether ``candidate`` is something that already looked like the object, at the
        same place, in the previous frame while the object was seen elsewhere: a static
        look-alike (a dark spot on a rail), not the object that moved there. While
        the object is lost this holds as well: it was moving, or it is found where it
        was last seen."""
        if math.hypot(candidate.x - self.pos[0], candidate.y - self.pos[1]) <= 0.5 * self.size:
            return False
        before = self._patch(previous, candidate.x, candidate.y)
        if before is None:
            return False
        return _ncc(before, self.template, self.mask) >= candidate.score - 0.05

    def holds_colour(self, image, candidate: _Candidate) -> bool:
        """Whether a match still holds the seed's colour (always, for a grey seed)."""
        if self.colour is None or self.config.keep_colour <= 0:
            return True
        patch = self._patch(image, candidate.x, candidate.y, bgr=True)
        return patch is None or colour_kept(patch, self.colour) >= self.config.keep_colour

    def threshold(self) -> float:
        return self.config.reacquire_score if self.missing else self.config.min_score

    # -- state ------------------------------------------------------------------
    def accept(self, image, candidate: _Candidate, frame: int) -> tuple[float, float]:
        """Take ``candidate`` as the object's position; return the reported centre."""
        new = np.array([candidate.x, candidate.y])
        gap = max(1, abs(frame - self.last_frame))
        error = float(np.hypot(*(new - self.predict(frame))))
        measured_vel = (new - self.pos) / (frame - self.last_frame)
        if not self.velocity_known:
            self.vel = measured_vel
            self.velocity_known = True
            # The first velocity is measured once: allow for a quarter of it as error.
            self.rms_error = max(2.0, 0.25 * float(np.hypot(*measured_vel)))
        else:
            # Alpha-beta: a velocity that follows a steady acceleration within a frame or
            # two, smoothed a little against the positions' own noise.
            self.vel = self.vel + 0.8 * (measured_vel - self.vel) if gap == 1 else measured_vel
            self.rms_error = math.sqrt(0.5 * self.rms_error**2 + 0.5 * error**2)
        self.pos = new
        self.last_frame = frame
        self.missing = 0
        if candidate.score >= self.config.update_score and self.config.update_rate > 0:
            patch = self._patch(image, candidate.x, candidate.y)
            if patch is not None:
                blended = (1 - self.config.update_rate) * self.template + self.config.update_rate * patch
                # Never let the template leave the seed frame's object: blend only while the
                # result still matches the first template well.
                if _ncc(blended, self.first, self.mask) >= self.config.keep_score:
                    self.template = blended
        return self.centre(image, new)

    def centre(self, image, pos: np.ndarray) -> tuple[float, float]:
        if self.config.centre != "blob" or not self.extent.compact:
            return float(pos[0]), float(pos[1])
        radius = self.radius
        reach = int(math.ceil(2 * radius + 3))
        rect = _clip_rect(int(round(pos[0])) - reach, int(round(pos[1])) - reach, int(round(pos[0])) + reach + 1, int(round(pos[1])) + reach + 1, image.shape)
        patch = _window(image, rect).astype(np.float32)
        found = _blob_centre(patch, pos[0] - rect[0], pos[1] - rect[1], radius, own_region=True,
                             chromatic=self.cue == "chroma")
        if found is None:
            return float(pos[0]), float(pos[1])
        cx, cy = found[0] + rect[0], found[1] + rect[1]
        if math.hypot(cx - pos[0], cy - pos[1]) > radius:
            return float(pos[0]), float(pos[1])
        return cx, cy

    def miss(self) -> None:
        self.missing += 1


def _ncc(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Normalised cross-correlation of two same-sized patches (over ``mask`` > 0), the
    measure of ``TM_CCOEFF_NORMED``. Element-wise sums: BLAS's threaded dot products
    stall on a loaded machine."""
    a = a.astype(np.float32, copy=False)
    b = b.astype(np.float32, copy=False)
    if mask is not None:
        keep = mask > 0
        a, b = a[keep], b[keep]
    a = a - a.mean()
    b = b - b.mean()
    denominator = math.sqrt(float(np.multiply(a, a).sum()) * float(np.multiply(b, b).sum()))
    return float(np.multiply(a, b).sum()) / denominator if denominator > 0 else 0.0


def _step(followers: list[_Follower], image, frame: int, previous=None) -> list[tuple[float, float, float, int]]:
    """Match every follower in ``image``; one ``(x, y, score, ok)`` per follower.

    ``previous`` is the frame matched just before (the later one when going backward).
    """
    pooled: list[tuple[int, _Candidate]] = []
    best_scores = []
    for k, follower in enumerate(followers):
        found, best = follower.candidates(image, frame)
        best_scores.append(best)
        if previous is not None:
            found = [c for c in found if not follower.static_lookalike(c, previous)]
        # A match good enough to take that has lost the seed's colour is not the object
        # (the floor beside a seed on the object's edge): counted, for the warning.
        kept = [c for c in found if follower.holds_colour(image, c)]
        if len(kept) < len(found) and not any(c.score >= follower.threshold() for c in kept):
            follower.left_frames += any(c.score >= follower.threshold() for c in found)
        pooled.extend((k, c) for c in kept)
    # Peaks of different targets closer than half an object are one object.
    objects: list[list[tuple[int, _Candidate]]] = []
    for k, c in pooled:
        for group in objects:
            g = group[0][1]
            separation = 0.5 * min(followers[k].size, followers[group[0][0]].size)
            if math.hypot(c.x - g.x, c.y - g.y) <= separation:
                group.append((k, c))
                break
        else:
            objects.append([(k, c)])
    cost = np.full((len(followers), len(objects)), np.inf)
    choice: dict[tuple[int, int], _Candidate] = {}
    for j, group in enumerate(objects):
        for k, c in group:
            follower = followers[k]
            if c.score < follower.threshold() or not follower.within_gate(c, frame):
                continue
            value = follower.cost(c, frame)
            if value < cost[k, j]:
                cost[k, j] = value
                choice[(k, j)] = c

    rows, cols = assign_min_cost(cost)
    assigned = dict(zip(rows, cols))
    results: list[tuple[float, float, float, int]] = []
    for k, follower in enumerate(followers):
        j = assigned.get(k)
        ok = j is not None
        if ok:
            mine = cost[k, j]
            # An object another target wants about as much: a crossing, identity unsure.
            contested = any(
                other != k and np.isfinite(cost[other, j]) and cost[other, j] < mine + follower.config.ambiguity
                and assigned.get(other) is None
                for other in range(len(followers))
            )
            # Another object this target likes as much, far away: the match is ambiguous.
            rivals = [cost[k, jj] for jj in range(len(objects)) if jj != j and np.isfinite(cost[k, jj])]
            ambiguous = any(r < mine + follower.config.ambiguity for r in rivals)
            # A peak stretched along a ridge: the template is an edge that slides along it.
            ambiguous = ambiguous or choice[(k, j)].roundness < follower.config.min_roundness
            ok = not (contested or ambiguous)
        if ok:
            c = choice[(k, j)]
            x, y = follower.accept(image, c, frame)
            results.append((x, y, float(np.clip(c.score, 0, 1)), 1))
        else:
            follower.miss()
            results.append((math.nan, math.nan, float(np.clip(best_scores[k], 0, 1)), 0))
    return results


@dataclass(frozen=True)
class FollowResult:
    """Positions from :func:`follow_seeds`.

    Attributes
    ----------
    table : DataFrame
        ``frame, target, x_px, y_px, score, ok`` (one row per frame and target, in
        frame order); NaN positions where ``ok = 0``.
    extents : tuple of ObjectExtent
        What was found around each seed.
    """

    table: pd.DataFrame
    extents: tuple[ObjectExtent, ...]


#: Frames before the seed frame are held (as decoded) until it comes; beyond this many
#: bytes of BGR-equivalent pixels the backward part is refused rather than swapping.
_MAX_HELD_BYTES = 2 << 30


def follow_seeds(
    frames: Iterable[tuple[int, object]],
    seeds: Sequence[tuple[float, float]],
    *,
    seed_frame: int | None = None,
    config: FollowConfig = FollowConfig(),
) -> FollowResult:
    """Follow the objects under ``seeds`` through ``frames``.

    Parameters
    ----------
    frames : iterable of (int, image)
        ``(frame index, BGR image or LazyImage)`` in increasing index order.
    seeds : sequence of (x, y)
        One point on each object, in the seed frame (OpenCV pixel centres).
    seed_frame : int, optional
        Index of the frame the seeds belong to (default: the first frame). Frames before
        it are tracked backward from it (they are held in memory until it arrives).
    config : FollowConfig
        Matching, confidence and search settings.

    Returns
    -------
    FollowResult

    Raises
    ------
    InputError
        No seeds, a seed outside the frame or at its very edge, a seed frame that
        never arrives, or one so far in that the frames before it (tracked backward)
        would take more than 2 GiB to hold.
    """
    if not seeds:
        raise InputError("follow_seeds needs at least one seed")
    before: list[tuple[int, object]] = []
    rows: list[tuple[int, int, float, float, float, int]] = []
    followers: list[_Follower] | None = None
    backward: list[_Follower] = []
    previous = None
    held = 0
    extents: tuple[ObjectExtent, ...] = ()
    for index, image in frames:
        if followers is None:
            if seed_frame is not None and index < seed_frame:
                before.append((index, image))
                held += int(np.prod(image.shape))
                if held > _MAX_HELD_BYTES:
                    raise InputError(
                        f"seed frame {seed_frame} is too far from the start to track backward in memory "
                        f"({len(before)} frames held): start closer to it (`start_s`)"
                    )
                continue
            if seed_frame is not None and index != seed_frame:
                raise InputError(f"seed frame {seed_frame} is not among the frames tracked (next is {index})")
            extents = tuple(segment_around(image, s, config) for s in seeds)
            followers = [_Follower(image, e, index, config) for e in extents]
            # Reported as in every later frame (the region's centroid with centre="blob").
            rows.extend((index, k, *f.centre(image, f.pos), 1.0, 1) for k, f in enumerate(followers))
            previous = image
            if before:
                backward = [_Follower(image, e, index, config) for e in extents]
                back_rows = []
                later = image
                for b_index, b_image in reversed(before):
                    back_rows.extend((b_index, k, *r) for k, r in enumerate(_step(backward, b_image, b_index, later)))
                    later = b_image
                rows[:0] = sorted(back_rows, key=lambda r: (r[0], r[1]))
                before.clear()
            continue
        rows.extend((index, k, *r) for k, r in enumerate(_step(followers, image, index, previous)))
        previous = image
    if followers is None:
        where = f"seed frame {seed_frame}" if seed_frame is not None else "a first frame"
        raise InputError(f"no frames to seed from: {where} never came")
    for k, seed in enumerate(seeds):
        left = followers[k].left_frames + (backward[k].left_frames if backward else 0)
        if left:
            warnings.warn(f"seed {seed[0]:g},{seed[1]:g}: in {left} frames the best match had lost the "
                          "seed's colour (the track left its object: is the seed on the object, not on its edge or "
                          "beside it?); those frames are reported as lost", stacklevel=2)
    table = pd.DataFrame.from_records(rows, columns=["frame", "target", "x_px", "y_px", "score", "ok"])
    table = table.astype({"frame": "int64", "target": "int64", "ok": "int64"})
    return FollowResult(table, extents)


def track_seeded(path: str | os.PathLike, config, info: VideoInfo, *, progress: bool | None = None) -> pd.DataFrame:
    """:func:`wormtrack.track.track_targets` for a configuration with seeds.

    Parameters
    ----------
    path : str or PathLike
        The video.
    config : TrackConfig
        With ``seeds``; ``seed_frame``, ``follow``, ``start_s``, ``end_s`` and ``fps``
        are used.
    info : VideoInfo
        The video's probe.
    progress : bool, optional
        Show a progress bar (see :func:`wormtrack.track.track_targets`).

    Returns
    -------
    DataFrame
        ``frame, t_s, target, x_px, y_px, area_px, ok, score``; ``area_px`` is the
        object's area found around the seed (NaN for a fixed patch), ``score`` the
        match's correlation (where ``ok = 0``, the best correlation found, which was
        not enough or not unambiguous). ``attrs``: ``video``, ``color`` (None), ``n_frames``,
        ``full_searches`` (0) and ``extents`` (:class:`ObjectExtent` per seed).
    """
    frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav",
                         lazy=decode_lazily(info))
    times: dict[int, float] = {}
    bar = frame_progress(info, start_s=config.start_s, end_s=config.end_s, fps=config.fps, progress=progress)

    def indexed():
        for frame in frames:
            times[frame.index] = frame.t_s
            if bar is not None:
                bar.update(1)
            yield frame.index, frame.image

    try:
        result = follow_seeds(indexed(), config.seeds, seed_frame=config.seed_frame, config=config.follow)
    except InputError as error:
        raise InputError(f"{info.path.name}: {error}") from None
    finally:
        frames.close()
        if bar is not None:
            bar.close()
    table = result.table.copy()
    table["t_s"] = table["frame"].map(times).astype("float64")
    areas = np.array([e.area_px for e in result.extents])
    table["area_px"] = np.where(table["ok"] == 1, areas[table["target"].to_numpy()], np.nan)
    table = table[list(TRACK_COLUMNS)]
    table.attrs.update(video=info, color=None, n_frames=len(times), full_searches=0, extents=result.extents)
    return table
