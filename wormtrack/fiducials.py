"""Fiducial tags (ArUco and AprilTag) as tracked targets and as a scale.

Every predefined dictionary of OpenCV's ``cv2.aruco`` is accepted: ArUco
``DICT_4X4_50`` ... ``DICT_7X7_1000``, ``DICT_ARUCO_ORIGINAL``, ``DICT_ARUCO_MIP_36h12``
and AprilTag 16h5, 25h9, 36h10 and 36h11. :func:`resolve_dictionary` reads their names
leniently (``DICT_4X4_50``, ``4x4_50``, ``36h11``, ``apriltag_36h11``, ``tag36h11``, any
case); every part of the package that takes a dictionary name goes through it.

Detection (:func:`detect_tags`) is OpenCV's ``ArucoDetector``; the corners it gives
are then refined by aligning the tag's own image (its known bit pattern, drawn by
``generateImageMarker``) to the frame with ``findTransformECC`` and a full homography.
Measured on renders of 36h11 tags (random pose, perspective, blur, noise; 40 each):

============  ===========  ============  ==============  =============
side, blur    no refine    cornerSubPix  contour refine  template (ECC)
============  ===========  ============  ==============  =============
16 px, 0.6    0.39 px      0.47 px       0.13 px         0.02 px
22 px, 0.6    0.39 px      0.46 px       0.16 px         0.01 px
22 px, 1.2    0.51 px      0.61 px       0.19 px         0.04 px
40 px, 1.2    0.55 px      0.61 px       0.14 px         0.01 px
============  ===========  ============  ==============  =============

(RMS error of the tag's centre; the AprilTag refinement missed most blurred small
tags.) A corner alone is a poor feature of a tag a few pixels per bit wide; the whole
pattern constrains the homography far better.

A tag's position is its centre: the intersection of its diagonals, which is the image
of the square's centre under any homography (the mean of the four corners is not,
under perspective).

Tracking (:func:`track_tags`): every frame is searched whole; a tag asked for (or seen
before) that is missing is looked for again in a window around where it was last seen,
upsampled, which finds small tags (15-25 px) through blur that the full-frame search
misses. A tag not found is ``ok = 0`` in that frame, never held or interpolated.
"""

from __future__ import annotations

import functools
import math
import os
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.schema import CORNER_COLUMNS, TRACK_COLUMNS
from wormtrack.video import check_roi_fits, fps_problem, frame_progress, iter_frames, parse_roi, probe_video

__all__ = [
    "DEFAULT_DICTIONARY",
    "TagDetection",
    "TagTrackConfig",
    "dictionary_names",
    "resolve_dictionary",
    "short_name",
    "display_name",
    "dictionary_size",
    "get_dictionary",
    "parse_tag_spec",
    "tag_centre",
    "detect_tags",
    "dictionaries_seen",
    "track_tags",
]

DEFAULT_DICTIONARY = "DICT_4X4_50"

Refinement = Literal["template", "contour", "none"]


# ---------------------------------------------------------------------------------
# Dictionary names


def _canonical_names() -> dict[str, int]:
    names: dict[str, int] = {}
    for attr in dir(cv2.aruco):
        if not attr.startswith("DICT_"):
            continue
        # OpenCV spells AprilTag families both ways (36h11 and 36H11); keep one.
        canonical = re.sub(r"(\d+)H(\d+)$", r"\1h\2", attr)
        names[canonical] = int(getattr(cv2.aruco, attr))
    return dict(sorted(names.items(), key=lambda kv: kv[1]))


def _normalise(name: str) -> str:
    text = name.strip().lower().replace("-", "_")
    changed = True
    while changed:
        changed = False
        for prefix in ("dict_", "apriltag_", "april_", "aruco_", "tag_", "tag"):
            if text.startswith(prefix) and len(text) > len(prefix):
                text = text[len(prefix):]
                changed = True
    return text


@functools.cache
def _name_table() -> tuple[dict[str, int], dict[str, str]]:
    canonical = _canonical_names()
    lookup = {_normalise(name): name for name in canonical}
    return canonical, lookup


def dictionary_names() -> list[str]:
    """Canonical names of every dictionary OpenCV predefines, e.g. ``"DICT_APRILTAG_36h11"``."""
    return list(_name_table()[0])


def resolve_dictionary(name: str) -> str:
    """The canonical name of a tag dictionary, read leniently.

    Parameters
    ----------
    name : str
        ``DICT_4X4_50``, ``4x4_50``, ``36h11``, ``apriltag_36h11``, ``DICT_APRILTAG_36H11``,
        ``tag36h11``, ``aruco_original``, ``mip_36h12``, ... (any case).

    Returns
    -------
    str
        OpenCV's constant name with AprilTag families in lower case, e.g.
        ``"DICT_APRILTAG_36h11"``.

    Raises
    ------
    InputError
        An unknown name, with the accepted ones.

    Examples
    --------
    >>> resolve_dictionary("36h11"), resolve_dictionary("4x4_50")
    ('DICT_APRILTAG_36h11', 'DICT_4X4_50')
    """
    canonical, lookup = _name_table()
    found = lookup.get(_normalise(str(name))) if isinstance(name, str) else None
    if found is None:
        accepted = ", ".join(short_name(n) for n in canonical)
        raise InputError(f"unknown tag dictionary {name!r}: use one of {accepted} (with or without DICT_/APRILTAG_, any case)")
    return found


def short_name(name: str) -> str:
    """The short form of a dictionary name: ``"36h11"``, ``"4X4_50"``, ``"ARUCO_ORIGINAL"``.

    Parameters
    ----------
    name : str
        Any name :func:`resolve_dictionary` accepts.
    """
    canonical = resolve_dictionary(name)
    return canonical.removeprefix("DICT_").removeprefix("APRILTAG_")


def display_name(name: str) -> str:
    """The family and name for messages: ``"AprilTag 36h11"``, ``"ArUco DICT_4X4_50"``.

    Parameters
    ----------
    name : str
        Any name :func:`resolve_dictionary` accepts.
    """
    canonical = resolve_dictionary(name)
    return f"AprilTag {short_name(canonical)}" if "APRILTAG" in canonical else f"ArUco {canonical}"


@functools.cache
def _dictionary(canonical: str) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(_name_table()[0][canonical])


def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """OpenCV's predefined dictionary of that name.

    Parameters
    ----------
    name : str
        Any name :func:`resolve_dictionary` accepts.
    """
    return _dictionary(resolve_dictionary(name))


def dictionary_size(name: str) -> int:
    """How many ids the dictionary has (ids run from 0 to this minus one).

    Parameters
    ----------
    name : str
        Any name :func:`resolve_dictionary` accepts.
    """
    return int(_dictionary(resolve_dictionary(name)).bytesList.shape[0])


def _bits(canonical: str) -> int:
    """Cells across a tag's black square: its data bits plus a one-cell border each side."""
    return int(_dictionary(canonical).markerSize) + 2


def parse_tag_spec(spec: str) -> tuple[str, tuple[int, ...] | None]:
    """Read a tag targets spec: ``tag:36h11`` (every id seen) or ``tag:36h11:0,2,3``.

    Parameters
    ----------
    spec : str
        ``tag:DICTIONARY`` or ``tag:DICTIONARY:ID,ID,...``.

    Returns
    -------
    dictionary : str
        Canonical dictionary name.
    ids : tuple of int or None
        The ids asked for (sorted, unique), or None for every id seen.

    Raises
    ------
    InputError
        Not of that form, an unknown dictionary, ids that are not integers of the
        dictionary.

    Examples
    --------
    >>> parse_tag_spec("tag:36h11:3,0")
    ('DICT_APRILTAG_36h11', (0, 3))
    """
    parts = str(spec).strip().split(":")
    if len(parts) not in (2, 3) or parts[0].lower() != "tag" or not parts[1]:
        raise InputError(f"bad tag target {spec!r}: use tag:DICTIONARY or tag:DICTIONARY:ID,ID,... (e.g. tag:36h11:0,2,3)")
    dictionary = resolve_dictionary(parts[1])
    if len(parts) == 2 or not parts[2].strip():
        return dictionary, None
    try:
        ids = tuple(sorted({int(p) for p in parts[2].split(",")}))
    except ValueError:
        raise InputError(f"bad tag ids {parts[2]!r} in {spec!r}: give integers separated by commas") from None
    _check_ids(ids, dictionary)
    return dictionary, ids


def _check_ids(ids: Sequence[int], dictionary: str) -> None:
    size = dictionary_size(dictionary)
    bad = [i for i in ids if not 0 <= i < size]
    if bad:
        raise InputError(f"tag ids {','.join(map(str, bad))} do not exist in {short_name(dictionary)} (ids 0-{size - 1})")


# ---------------------------------------------------------------------------------
# Detection


@dataclass(frozen=True, eq=False)
class TagDetection:
    """One tag found in an image.

    Attributes
    ----------
    tag_id : int
        The tag's id in its dictionary.
    corners : ndarray, shape (4, 2)
        Image pixels, in the tag's order: top-left, top-right, bottom-right,
        bottom-left as printed (pixel centres at integer coordinates).
    centre : ndarray, shape (2,)
        Intersection of the diagonals (:func:`tag_centre`).
    score : float
        Correlation (0-1) of the tag's own pattern with the image after the
        template refinement; NaN when the corners were not refined that way.
    upsampled : bool
        Found by the windowed, upsampled search rather than the full-frame one.
    """

    tag_id: int
    corners: np.ndarray
    centre: np.ndarray
    score: float = float("nan")
    upsampled: bool = False

    @property
    def area_px(self) -> float:
        """Area of the quadrilateral of the corners, pixels."""
        x, y = self.corners[:, 0], self.corners[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def tag_centre(corners: np.ndarray) -> np.ndarray:
    """Centre of a tag: where its diagonals cross.

    A homography maps the square's centre to the crossing of the imaged diagonals, so
    this is right under perspective, where the mean of the corners is not.

    Parameters
    ----------
    corners : ndarray, shape (4, 2)
        The tag's corners in its own order (image pixels).

    Examples
    --------
    >>> trapezoid = np.array([[0.0, 0.0], [4.0, 0.0], [3.0, 2.0], [1.0, 2.0]])  # a square seen tilted
    >>> [round(float(v), 4) for v in tag_centre(trapezoid)], trapezoid.mean(axis=0).tolist()
    ([2.0, 1.3333], [2.0, 1.0])
    """
    c = np.asarray(corners, float).reshape(4, 2)
    d1, d2 = c[2] - c[0], c[3] - c[1]
    matrix = np.array([d1, -d2]).T
    if abs(np.linalg.det(matrix)) < 1e-12:
        return c.mean(axis=0)
    s, _ = np.linalg.solve(matrix, c[1] - c[0])
    return c[0] + s * d1


@functools.cache
def _detector(canonical: str, refinement: str, lenient: bool = False) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    if lenient:
        # The second look, in a small window where one known tag is expected: correct
        # bits up to the dictionary's unique-decoding radius, accept rougher outlines
        # and a blurred border. On the GeckoBot clip this finds 52 of the 153 tags
        # the full-frame search missed, against 44 with the default settings.
        params.errorCorrectionRate = 1.0
        params.polygonalApproxAccuracyRate = 0.1
        params.maxErroneousBitsInBorderRate = 0.5
        params.adaptiveThreshWinSizeMin = 3
        params.adaptiveThreshWinSizeStep = 4
        params.adaptiveThreshWinSizeMax = 53
        params.adaptiveThreshConstant = 3
    # The contour refinement is the best of OpenCV's own (table in the module
    # docstring) and the template alignment starts from its corners.
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE if refinement == "none" else cv2.aruco.CORNER_REFINE_CONTOUR
    return cv2.aruco.ArucoDetector(_dictionary(canonical), params)


def _grey(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def _raw_detections(grey: np.ndarray, canonical: str, refinement: str, lenient: bool = False) -> list[tuple[int, np.ndarray]]:
    corners, ids, _ = _detector(canonical, refinement, lenient).detectMarkers(grey)
    if ids is None or len(ids) == 0:
        return []
    return [(int(i), np.asarray(c, float).reshape(4, 2)) for i, c in zip(ids.ravel(), corners)]


def detect_tags(
    image: np.ndarray,
    dictionary: str = DEFAULT_DICTIONARY,
    *,
    refinement: Refinement = "template",
) -> dict[int, TagDetection]:
    """Tags of one dictionary in a BGR (or grey) image.

    Parameters
    ----------
    image : ndarray
        BGR or grey ``uint8`` image.
    dictionary : str
        Any name :func:`resolve_dictionary` accepts.
    refinement : {"template", "contour", "none"}
        How corners are refined: aligning the tag's own pattern (the most precise,
        see the module docstring), OpenCV's contour refinement only, or not at all.

    Returns
    -------
    dict
        ``{tag_id: TagDetection}``. An id seen twice in the image is left out: which
        of the two is the tag cannot be told.

    Examples
    --------
    >>> marker = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 7, 60)
    >>> image = cv2.copyMakeBorder(marker, 20, 20, 20, 20, cv2.BORDER_CONSTANT, value=255)
    >>> found = detect_tags(image, "4x4_50")
    >>> [round(float(v), 2) for v in found[7].centre]
    [49.5, 49.5]
    """
    canonical = resolve_dictionary(dictionary)
    if refinement not in ("template", "contour", "none"):
        raise InputError(f"refinement must be 'template', 'contour' or 'none', not {refinement!r}")
    grey = _grey(image)
    raw = _raw_detections(grey, canonical, refinement)
    counts = Counter(i for i, _ in raw)
    found = {}
    for tag_id, corners in raw:
        if counts[tag_id] == 1:
            found[tag_id] = _finish(grey, corners, canonical, tag_id, refinement)
    return found


def _finish(grey: np.ndarray, corners: np.ndarray, canonical: str, tag_id: int, refinement: str, upsampled: bool = False) -> TagDetection:
    score = float("nan")
    if refinement == "template":
        refined = _refine_by_template(grey, corners, canonical, tag_id)
        if refined is not None:
            corners, score = refined
    return TagDetection(tag_id, corners, tag_centre(corners), score, upsampled)


_TEMPLATE_CELL_PX = 4  # template pixels per tag cell: the best of 4, 6, 8 on renders of 16-40 px tags


@functools.cache
def _template(canonical: str, tag_id: int) -> tuple[np.ndarray, np.ndarray]:
    """The tag's image with a one-cell white margin, and its square's corners in it."""
    cell = _TEMPLATE_CELL_PX
    side = _bits(canonical) * cell
    marker = cv2.aruco.generateImageMarker(_dictionary(canonical), tag_id, side)
    image = cv2.copyMakeBorder(marker, cell, cell, cell, cell, cv2.BORDER_CONSTANT, value=255).astype(np.float32)
    lo, hi = cell - 0.5, cell + side - 0.5
    return image, np.float32([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])


def _refine_by_template(grey: np.ndarray, corners: np.ndarray, canonical: str, tag_id: int) -> tuple[np.ndarray, float] | None:
    """Corners from aligning the tag's pattern to the image (ECC, homography); None if that fails."""
    template, square = _template(canonical, tag_id)
    side_px = float(np.mean([np.hypot(*(corners[(k + 1) % 4] - corners[k])) for k in range(4)]))
    cell_px = side_px / _bits(canonical)
    # Work in a crop around the tag: the margin cell plus room to move.
    pad = int(math.ceil(1.5 * cell_px + 3))
    x0 = max(0, int(math.floor(corners[:, 0].min())) - pad)
    y0 = max(0, int(math.floor(corners[:, 1].min())) - pad)
    x1 = min(grey.shape[1], int(math.ceil(corners[:, 0].max())) + pad + 1)
    y1 = min(grey.shape[0], int(math.ceil(corners[:, 1].max())) + pad + 1)
    crop = grey[y0:y1, x0:x1].astype(np.float32)
    start = (corners - [x0, y0]).astype(np.float32)
    warp = cv2.getPerspectiveTransform(square, start).astype(np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    try:
        rho, warp = cv2.findTransformECC(template, crop, warp, cv2.MOTION_HOMOGRAPHY, criteria, None, 1)
    except cv2.error:
        return None  # did not converge (a tag partly out of view, heavy blur)
    refined = cv2.perspectiveTransform(square[None].astype(np.float64), warp.astype(np.float64))[0] + [x0, y0]
    # The detector's corners are within about a pixel; an alignment that wandered
    # further locked onto something else.
    if not np.all(np.isfinite(refined)) or np.abs(refined - corners).max() > max(1.5, 0.5 * cell_px):
        return None
    return refined, float(rho)


def _detect_in_window(
    grey: np.ndarray, window: tuple[int, int, int, int], canonical: str, factor: int, refinement: str
) -> list[tuple[int, np.ndarray]]:
    """Detections in an upsampled window, corners mapped back to the image."""
    x, y, w, h = window
    crop = grey[y : y + h, x : x + w]
    if crop.size == 0:
        return []
    big = cv2.resize(crop, (w * factor, h * factor), interpolation=cv2.INTER_CUBIC)
    out = []
    for tag_id, corners in _raw_detections(big, canonical, refinement, lenient=True):
        # Pixel centres: big pixel (u + 0.5) / factor - 0.5 is the crop's pixel.
        out.append((tag_id, (corners + 0.5) / factor - 0.5 + [x, y]))
    return out


def dictionaries_seen(images: Sequence[np.ndarray]) -> dict[str, list[int]]:
    """Which dictionaries find tags in these images, and the ids each finds.

    Small dictionaries (AprilTag 16h5 above all) also "find" tags in plain texture;
    the result says what a detector reports, not that the tags are really there.

    Parameters
    ----------
    images : sequence of ndarray
        BGR or grey frames.
    """
    seen: dict[str, set[int]] = {}
    greys = [_grey(image) for image in images]
    for name in dictionary_names():
        ids = {i for grey in greys for i, _ in _raw_detections(grey, name, "none")}
        if ids:
            seen[name] = ids
    return {name: sorted(ids) for name, ids in seen.items()}


# ---------------------------------------------------------------------------------
# Tracking


@dataclass(frozen=True)
class TagTrackConfig:
    """Settings of :func:`track_tags`.

    Parameters
    ----------
    dictionary : str
        Tag dictionary, any name :func:`resolve_dictionary` accepts (stored canonical).
    ids : sequence of int, optional
        The tags to follow; default every id seen anywhere in the span.
    start_s, end_s : float, optional
        Time span (on the output time scale, after ``fps``).
    fps : float, optional
        Frame-rate override (slow-motion footage), see :func:`wormtrack.video.iter_frames`.
    roi : (x, y, w, h) or str, optional
        Look for tags only inside this rectangle (pixels).
    refinement : {"template", "contour", "none"}
        Corner refinement, see :func:`detect_tags`.
    redetect : bool
        Look again for a missing tag in an upsampled window around where it was last
        seen.
    upsample : int
        Upsampling factor of that window (2-4).
    search_px : float
        Margin of the window beyond the tag's own size, pixels.
    redetect_frames : int
        Look again only for tags seen within this many frames.
    """

    dictionary: str = DEFAULT_DICTIONARY
    ids: Sequence[int] | None = None
    start_s: float | None = None
    end_s: float | None = None
    fps: float | None = None
    roi: tuple[int, int, int, int] | str | None = None
    refinement: Refinement = "template"
    redetect: bool = True
    upsample: int = 2
    search_px: float = 12.0
    redetect_frames: int = 25

    def __post_init__(self) -> None:
        object.__setattr__(self, "dictionary", resolve_dictionary(self.dictionary))
        object.__setattr__(self, "roi", parse_roi(self.roi))
        if self.ids is not None:
            try:
                ids = tuple(sorted({int(i) for i in self.ids}))
            except (TypeError, ValueError):
                raise InputError(f"tag ids must be integers, not {self.ids!r}") from None
            if not ids:
                raise InputError("give at least one tag id, or None for every id seen")
            _check_ids(ids, self.dictionary)
            object.__setattr__(self, "ids", ids)
        check_all(
            [
                fps_problem(self.fps),
                None if self.start_s is None or self.start_s >= 0 else f"start_s must be >= 0, not {self.start_s}",
                None if self.start_s is None or self.end_s is None or self.end_s > self.start_s
                else f"end_s ({self.end_s}) must be after start_s ({self.start_s})",
                None if self.refinement in ("template", "contour", "none") else f"refinement must be 'template', 'contour' or 'none', not {self.refinement!r}",
                None if isinstance(self.upsample, int) and 2 <= self.upsample <= 4 else f"upsample must be an integer 2-4, not {self.upsample!r}",
                None if self.search_px > 0 else f"search_px must be positive, not {self.search_px}",
                None if self.redetect_frames >= 1 else f"redetect_frames must be >= 1, not {self.redetect_frames}",
            ],
            context="tag track settings",
        )

    @property
    def label(self) -> str:
        """``tag:36h11`` or ``tag:36h11:0,2,3``: the spec that gives these targets."""
        ids = "" if self.ids is None else ":" + ",".join(map(str, self.ids))
        return f"tag:{short_name(self.dictionary)}{ids}"


class _TagTracker:
    """Per-frame detection plus the windowed second look; one instance per video."""

    def __init__(self, config: TagTrackConfig):
        self.config = config
        self.last: dict[int, tuple[int, np.ndarray, float]] = {}  # id -> (frame, centre, side_px)
        self.redetected: Counter = Counter()
        self.all_seen: set[int] = set()  # every id of the dictionary detected, asked for or not

    def step(self, grey: np.ndarray, frame: int) -> dict[int, TagDetection]:
        c = self.config
        origin = (0, 0)
        view = grey
        if c.roi is not None:
            x, y, w, h = c.roi
            view, origin = grey[y : y + h, x : x + w], (x, y)
        raw = [(i, k + origin) for i, k in _raw_detections(view, c.dictionary, c.refinement)]
        counts = Counter(i for i, _ in raw)
        self.all_seen.update(counts)
        chosen = {i: (k, False) for i, k in raw if counts[i] == 1 and (c.ids is None or i in c.ids)}
        if c.redetect:
            for tag_id, (seen_at, centre, side) in self.last.items():
                if tag_id in chosen or counts[tag_id] > 1 or frame - seen_at > c.redetect_frames:
                    continue
                corners = self._look_again(grey, tag_id, centre, side)
                if corners is not None:
                    chosen[tag_id] = (corners, True)
                    self.redetected[tag_id] += 1
        found = {}
        for tag_id, (corners, upsampled) in chosen.items():
            detection = _finish(grey, corners, c.dictionary, tag_id, c.refinement, upsampled)
            found[tag_id] = detection
            side = math.sqrt(detection.area_px)
            self.last[tag_id] = (frame, detection.centre, side)
        return found

    def _look_again(self, grey: np.ndarray, tag_id: int, centre: np.ndarray, side: float) -> np.ndarray | None:
        c = self.config
        half = 1.0 * side + c.search_px
        bx0, by0, bx1, by1 = (0, 0, grey.shape[1], grey.shape[0])
        if c.roi is not None:
            bx0, by0 = c.roi[0], c.roi[1]
            bx1, by1 = bx0 + c.roi[2], by0 + c.roi[3]
        x0 = int(max(bx0, math.floor(centre[0] - half)))
        y0 = int(max(by0, math.floor(centre[1] - half)))
        x1 = int(min(bx1, math.ceil(centre[0] + half) + 1))
        y1 = int(min(by1, math.ceil(centre[1] + half) + 1))
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        hits = [k for i, k in _detect_in_window(grey, (x0, y0, x1 - x0, y1 - y0), c.dictionary, c.upsample, c.refinement) if i == tag_id]
        return hits[0] if len(hits) == 1 else None


def track_tags(path: str | os.PathLike, config: TagTrackConfig = TagTrackConfig(), *, progress: bool | None = None) -> pd.DataFrame:
    """Follow fiducial tags through a video: one target per tag id.

    Parameters
    ----------
    path : str or PathLike
        The video.
    config : TagTrackConfig
        Dictionary, ids and search settings.
    progress : bool, optional
        Show a progress bar (tqdm, on stderr). Default: only when stderr is a terminal
        and the video is longer than 5 s.

    Returns
    -------
    DataFrame
        One row per frame and tag id, sorted by frame then id: ``frame, t_s, target``
        (the tag id), ``x_px, y_px`` (the centre, :func:`tag_centre`), ``area_px``
        (of the corners' quadrilateral), ``ok``, ``score`` (see :class:`TagDetection`),
        then the corners ``c0x_px ... c3y_px`` (tag order, for the tag's homography).
        NaN and ``ok = 0`` where the tag was not found. ``attrs`` holds ``video``
        (VideoInfo), ``dictionary``, ``ids``, ``n_frames`` and ``redetected``
        (``{id: frames found only by the windowed search}``).

    Warns
    -----
    TruncatedVideoWarning
        The video broke off mid-way: the frames read so far are returned.

    Raises
    ------
    VideoError
        Missing file, not a video, no frames.
    InputError
        Bad settings; an id asked for never seen ("tag 36h11 id 7 not seen in ...
        (seen: ...)"); no tag of the dictionary at all (saying which dictionaries do
        detect something in the first frames).

    Examples
    --------
    >>> tracks = track_tags("clip.mp4", TagTrackConfig("36h11", ids=(0, 2)))  # doctest: +SKIP
    >>> tracks.groupby("target").ok.mean()  # doctest: +SKIP
    """
    info = probe_video(path)
    check_roi_fits(config.roi, info)
    # The colour tracker's decoder and time base, so that both tables share frames and times.
    frames = iter_frames(path, start_s=config.start_s, end_s=config.end_s, fps=config.fps, backend="pyav")
    tracker = _TagTracker(config)
    per_frame: list[tuple[int, float, dict[int, TagDetection]]] = []
    first_images: list[np.ndarray] = []
    bar = frame_progress(info, start_s=config.start_s, end_s=config.end_s, fps=config.fps, progress=progress)
    try:
        for frame in frames:
            grey = _grey(frame.image)
            if len(first_images) < 5:
                first_images.append(grey)
            per_frame.append((frame.index, frame.t_s, tracker.step(grey, frame.index)))
            if bar is not None:
                bar.update(1)
    finally:
        frames.close()
        if bar is not None:
            bar.close()
    if not per_frame:
        raise InputError(f"no frames in the selected span of {info.path.name}")

    seen = sorted({i for _, _, found in per_frame for i in found})
    short = short_name(config.dictionary)
    if not tracker.all_seen:
        raise InputError(_nothing_found_message(config, info.path.name, first_images))
    if config.ids is not None:
        missing = [i for i in config.ids if i not in seen]
        seen = sorted(tracker.all_seen)
        if missing:
            ids = ", ".join(map(str, missing))
            raise InputError(f"tag {short} id{'s' if len(missing) > 1 else ''} {ids} not seen in {info.path.name} (seen: {','.join(map(str, seen))})")
    targets = list(config.ids) if config.ids is not None else seen
    table = _table(per_frame, targets)
    table.attrs.update(
        video=info,
        dictionary=config.dictionary,
        ids=tuple(targets),
        n_frames=len(per_frame),
        redetected={int(i): int(tracker.redetected.get(i, 0)) for i in targets},
    )
    return table


def _table(per_frame: list[tuple[int, float, dict[int, TagDetection]]], targets: list[int]) -> pd.DataFrame:
    n = len(per_frame) * len(targets)
    values = np.full((n, len(TRACK_COLUMNS) + len(CORNER_COLUMNS)), np.nan)
    row = 0
    for index, t_s, found in per_frame:
        for tag_id in targets:
            values[row, :3] = (index, t_s, tag_id)
            values[row, 6] = 0
            detection = found.get(tag_id)
            if detection is not None:
                values[row, 3:5] = detection.centre
                values[row, 5] = detection.area_px
                values[row, 6] = 1
                values[row, 7] = detection.score
                values[row, 8:] = detection.corners.ravel()
            row += 1
    table = pd.DataFrame(values, columns=list(TRACK_COLUMNS) + list(CORNER_COLUMNS))
    return table.astype({"frame": "int64", "target": "int64", "ok": "int64"})


def _nothing_found_message(config: TagTrackConfig, name: str, first_images: list[np.ndarray]) -> str:
    short = short_name(config.dictionary)
    where = f" inside ROI {','.join(map(str, config.roi))}" if config.roi is not None else ""
    head = f"no {short} tag found{where} in {name}"
    others = {k: v for k, v in dictionaries_seen(first_images).items() if k != config.dictionary}
    if not others:
        return f"{head}, nor a tag of any other dictionary in its first {len(first_images)} frames"
    listed = "; ".join(f"{short_name(k)} (ids {','.join(map(str, v[:8]))}{',...' if len(v) > 8 else ''})" for k, v in others.items())
    return f"{head}; in its first {len(first_images)} frames other dictionaries detect: {listed}"
