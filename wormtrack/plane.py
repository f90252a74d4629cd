"""The surface plane seen in the image: fiducial markers and checkerboards lying on it.

What :class:`wormtrack.calibrate.Calibration` is built from: marker corners
(:func:`detect_markers`, refined to sub-pixel as the intersections of lines fitted to
the marker's outer edges), a checkerboard's inner corners (:func:`find_board_corners`),
a marker's scale along a direction (:func:`square_scale_along`,
:func:`marker_scale_along`) and the refinement of a marker's homography by objects of
constant length seen along a line on the plane (:func:`refine_marker_with_lengths`).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from wormtrack.errors import InputError

__all__ = [
    "ARUCO_DICTIONARY",
    "apply_homography",
    "detect_markers",
    "locate_markers",
    "find_board_corners",
    "parse_board",
    "parse_known_points",
    "square_scale_along",
    "marker_scale_along",
    "refine_marker_with_lengths",
]

ARUCO_DICTIONARY = "DICT_4X4_50"


def _marker_perspective(corners: np.ndarray, world: np.ndarray, spread: float) -> dict[str, Any]:
    """Whether four marker corners show perspective beyond their noise, and the scale's uncertainty.

    The best affine map of the square leaves the corners ``affine_residual_px`` off: a
    few hundredths of a pixel (their noise) for a marker facing the camera or seen from
    afar, tenths to pixels for one close and oblique. Only then is the homography's
    perspective measured rather than noise, which extrapolated to the robot costs
    millimetres (see :func:`resolve_scale`).
    """
    design = np.column_stack([world, np.ones(4)])
    coef, *_ = np.linalg.lstsq(design, corners, rcond=None)
    residual = float(np.sqrt(((corners - design @ coef) ** 2).sum(axis=1).mean()))
    noise = max(spread if math.isfinite(spread) else 0.0, 0.05)
    significant = residual > max(0.25, 4.0 * noise)
    side_px = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)))
    # A side measured between two corners, each off by the noise (or by the unmodelled
    # perspective when the affine view is used).
    sigma = noise if significant else max(noise, residual)
    return {
        "affine_residual_px": residual,
        "perspective_significant": bool(significant),
        "side_px": side_px,
        "scale_rel_uncertainty": float(math.sqrt(2.0) * sigma / side_px),
    }


def square_scale_along(corners: np.ndarray, side: float, direction: Sequence[float]) -> float:
    """Units of ``corners`` per unit of ``side`` along ``direction``, from a square's four corners.

    The best affine map from the square (TL, TR, BR, BL, side ``side``) to its
    ``corners``: a square seen obliquely is a parallelogram whose sides have
    different scales, and the mean of its sides is neither the scale along the
    travel axis nor across it.

    Parameters
    ----------
    corners : array_like, shape (4, 2)
        TL, TR, BR, BL (pixels, or pixel-like units).
    side : float
        The square's side.
    direction : (d_x, d_y)
        Direction of the scale wanted, in the corners' frame.

    Examples
    --------
    >>> corners = np.array([[0, 0], [100, 0], [100, 50], [0, 50]])  # foreshortened 2x across
    >>> [round(square_scale_along(corners, 0.04, d), 6) for d in ((1, 0), (0, 1))]
    [2500.0, 1250.0]
    """
    c = np.asarray(corners, float)
    world = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    coef, *_ = np.linalg.lstsq(np.column_stack([world, np.ones(4)]), c, rcond=None)
    to_image = coef[:2].T  # image = to_image @ world + t
    d = np.asarray(direction, float)
    d = d / np.hypot(*d)
    # One image unit along d is |to_image^-1 d| metres.
    return float(1.0 / np.hypot(*(np.linalg.solve(to_image, d))))


def marker_scale_along(corners: np.ndarray, side: float, direction: Sequence[float], *, noise_px: float = 0.05) -> float:
    """A marker's scale along ``direction``: its sides' mean when it faces the camera, else its affine fit's.

    The mean of the four sides averages the corners' noise best, but only a marker
    whose image is a square (up to that noise) has one scale in every direction; a
    marker seen obliquely is a parallelogram, and its scale along the travel axis is
    :func:`square_scale_along`'s. Anisotropy beyond ``max(1 %, 6 x noise / side)``
    decides.

    Parameters
    ----------
    corners : array_like, shape (4, 2)
        TL, TR, BR, BL in pixels (or pixel-like units).
    side : float
        The marker's side, metres.
    direction : (d_x, d_y)
        Direction of the scale wanted, in the corners' frame.
    noise_px : float
        Error of one corner.
    """
    c = np.asarray(corners, float)
    world = np.array([[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]])
    coef, *_ = np.linalg.lstsq(np.column_stack([world, np.ones(4)]), c, rcond=None)
    stretch = np.linalg.svd(coef[:2].T, compute_uv=False)
    side_px = float(np.mean(np.hypot(*(np.roll(c, -1, axis=0) - c).T)))
    if stretch[0] / stretch[1] - 1.0 > max(0.01, 6.0 * noise_px / side_px):
        return square_scale_along(c, side, direction)
    return side_px / side


def _check_pattern(pattern: Any) -> tuple[int, int]:
    ok = (isinstance(pattern, (tuple, list)) and len(pattern) == 2
          and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 3 for v in pattern))
    if not ok:
        # OpenCV's detector needs at least 3 x 3 inner corners.
        raise InputError(f"board pattern must be (cols, rows) inner corners, each >= 3, not {pattern!r}")
    return int(pattern[0]), int(pattern[1])


def parse_board(text: str | Sequence[int]) -> tuple[int, int]:
    """``"COLSxROWS"`` (inner corners, e.g. ``"4x7"``) -> ``(4, 7)``.

    Parameters
    ----------
    text : str or (cols, rows)
        The pattern; a pair is checked and returned.

    Raises
    ------
    InputError
        Not two integers >= 3 joined by ``x``.
    """
    if not isinstance(text, str):
        return _check_pattern(tuple(text))
    parts = text.lower().replace(" ", "").split("x")
    try:
        pattern = tuple(int(v) for v in parts)
    except ValueError:
        pattern = None
    if pattern is None or len(pattern) != 2:
        raise InputError(f"board must be COLSxROWS inner corners (e.g. 4x7), not {text!r}")
    return _check_pattern(pattern)


def parse_known_points(text: str | Sequence[Any]) -> tuple[tuple[float, float], tuple[float, float], float]:
    """``"X1,Y1;X2,Y2;MM"`` -> ``((x1, y1), (x2, y2), mm)``: two image points a known distance apart.

    Parameters
    ----------
    text : str or ((x1, y1), (x2, y2), mm)
        The points (pixels) and their distance on the surface (mm).

    Raises
    ------
    InputError
        Not two points and a positive distance, or the points coincide.
    """
    try:
        if isinstance(text, str):
            a, b, mm = text.replace(" ", "").split(";")
            p1 = tuple(float(v) for v in a.split(","))
            p2 = tuple(float(v) for v in b.split(","))
            distance = float(mm)
        else:
            p1, p2, distance = tuple(float(v) for v in text[0]), tuple(float(v) for v in text[1]), float(text[2])
        values = [*p1, *p2, distance]
        if len(p1) != 2 or len(p2) != 2 or not all(math.isfinite(v) for v in values):
            raise ValueError
    except (ValueError, TypeError, IndexError):
        raise InputError(f'known points must be "X1,Y1;X2,Y2;MM" (pixels, pixels, millimetres), not {text!r}') from None
    if distance <= 0:
        raise InputError(f"the known distance must be positive, not {distance} mm")
    if p1 == p2:
        raise InputError("the two known points coincide")
    return (p1[0], p1[1]), (p2[0], p2[1]), distance


def find_board_corners(image: np.ndarray, pattern: tuple[int, int], *, partial: bool = False, whole: bool = True):
    """The inner corners of a checkerboard in a BGR (or grey) image, sub-pixel, or None.

    ``findChessboardCornersSB`` (its corners are located by the pattern's own
    symmetry), else ``findChessboardCorners`` + ``cornerSubPix``. A detection whose
    corners do not lie on one plane map within a pixel is dropped: both detectors
    sometimes fit the pattern to other edges in the view. The corners run along rows
    from the one nearest the image's top-left.

    Parameters
    ----------
    image : ndarray
    pattern : (cols, rows)
        Inner corners of the whole board.
    partial : bool
        When the whole board is not found (something lies on it), return the largest
        part of it that is visible (``CALIB_CB_LARGER``), at least 3 x 3 corners.
    whole : bool
        Look for the whole board (the slow part of a search); False with ``partial``
        looks for a part only.

    Returns
    -------
    None, or (corners, grid)
        ``corners`` (n, 2) pixels and ``grid`` (n, 2) their (column, row) indices on
        the board (for a part, from its own first corner).
    """
    cols, rows = _check_pattern(pattern)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    accurate = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    ok, corners = cv2.findChessboardCornersSB(grey, (cols, rows), flags=accurate) if whole else (False, None)
    size = (cols, rows)
    if not ok and whole:
        ok, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
                                                | cv2.CALIB_CB_FAST_CHECK)
        if ok:
            corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 0.01))
    if not ok and partial:
        ok, corners = cv2.findChessboardCornersSB(grey, (3, 3), flags=accurate | cv2.CALIB_CB_LARGER)
        if ok:
            size = _grid_size(np.asarray(corners, float).reshape(-1, 2))
            if size is None or sorted(size) > sorted((cols, rows)) or min(size) < 3 or max(size) > max(cols, rows):
                return None
    if not ok:
        return None
    pts = np.asarray(corners, float).reshape(-1, 2)
    if pts[0].sum() > pts[-1].sum():
        pts = pts[::-1].copy()
    gx, gy = np.meshgrid(np.arange(size[0]), np.arange(size[1]))
    grid = np.column_stack([gx.ravel(), gy.ravel()]).astype(float)
    h, _ = cv2.findHomography(grid, pts, 0)
    if h is None or np.sqrt(((apply_homography(h, grid) - pts) ** 2).sum(axis=1).mean()) > 1.0:
        return None
    return pts, grid


def _grid_size(pts: np.ndarray) -> tuple[int, int] | None:
    """(per row, rows) of corners listed row by row: a row ends where the step turns."""
    steps = np.diff(pts, axis=0)
    first = steps[0]
    turn = np.flatnonzero(np.hypot(*(steps - first).T) > 0.5 * np.hypot(*first))
    per_row = int(turn[0]) + 1 if turn.size else len(pts)
    if len(pts) % per_row:
        return None
    return per_row, len(pts) // per_row


def _sample_frames(path: str | os.PathLike, max_frames: int):
    """Up to ``max_frames`` frames spread evenly over a video (decoded in order, only those converted)."""
    from wormtrack.video import iter_frames, probe_video

    n = probe_video(path).n_frames or max_frames
    step = max(1, int(n) // max(1, max_frames))
    for frame in iter_frames(path, every=step):
        yield frame.image


def apply_homography(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points ``pts`` (..., 2) mapped by the 3x3 homography ``h`` (NaN stays NaN).

    Parameters
    ----------
    h : ndarray, shape (3, 3)
        The homography.
    pts : array_like, shape (..., 2)
        The points.
    """
    pts = np.asarray(pts, float)
    x, y = pts[..., 0], pts[..., 1]
    w = h[2, 0] * x + h[2, 1] * y + h[2, 2]
    return np.stack([(h[0, 0] * x + h[0, 1] * y + h[0, 2]) / w, (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / w], axis=-1)


_DETECTORS: dict[str, Any] = {}


def detect_markers(image: np.ndarray, dictionary: str = ARUCO_DICTIONARY) -> dict[int, np.ndarray]:
    """Fiducial markers in a BGR (or grey) image, corners refined to sub-pixel.

    Parameters
    ----------
    image : ndarray
        BGR or grey image.
    dictionary : str
        Marker dictionary (default ArUco ``DICT_4X4_50``), any name
        :func:`wormtrack.fiducials.resolve_dictionary` accepts.

    Returns
    -------
    dict
        ``{marker_id: (4, 2) array}`` of corners in image pixels, in the marker's order:
        top-left, top-right, bottom-right, bottom-left (as printed).
    """
    return {i: corners for i, (corners, _) in locate_markers(image, dictionary).items()}


def locate_markers(image: np.ndarray, dictionary: str = ARUCO_DICTIONARY) -> dict[int, tuple[np.ndarray, float]]:
    """Fiducial markers' corners (as :func:`detect_markers`) and how well each is located.

    Parameters
    ----------
    image : ndarray
        BGR or grey image.
    dictionary : str
        Marker dictionary, any name :func:`wormtrack.fiducials.resolve_dictionary` accepts.

    Returns
    -------
    dict
        ``{marker_id: (corners, spread_px)}``: the (4, 2) corners and the rms distance of
        the sub-pixel estimates they are the mean of from that mean (see
        :func:`_locate_corners`), an estimate of the corners' own error.
    """
    from wormtrack.fiducials import get_dictionary, resolve_dictionary

    canonical = resolve_dictionary(dictionary)
    detector = _DETECTORS.get(canonical)
    if detector is None:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 5
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.01
        detector = _DETECTORS[canonical] = cv2.aruco.ArucoDetector(get_dictionary(canonical), params)
    n_cells = int(detector.getDictionary().markerSize) + 2
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return {}
    found = {}
    for i, c in zip(ids.ravel(), corners):
        found[int(i)] = _locate_corners(grey, np.asarray(c, float).reshape(4, 2), canonical, int(i), n_cells)
    return found


def _locate_corners(grey: np.ndarray, corners: np.ndarray, canonical: str, marker_id: int, n_cells: int) -> tuple[np.ndarray, float]:
    """A marker's corners as the mean of two sub-pixel estimates that err independently.

    The outer edges' lines (:func:`_refine_corners`, each profile between its own
    dark and light ends) and the homography fitted to every black-white edge of the
    pattern (:func:`_fit_marker_pattern`, between the cells' levels) each leave the
    corners a few hundredths of a pixel off, by errors of the image (resampling,
    compression, blur) that each weighs differently. Measured on 9 oblique videos of
    30-60 mm markers (``benchmarks/accuracy_oblique.py``), the error of the marker's
    map extrapolated along a 220 mm path on the robot's line: lines 0.70 mm rms,
    pattern 0.51, their mean 0.38 (worst 1.33 -> 0.66 mm). Adding the ECC alignment
    of the pattern (the tag tracker's template refinement in ``wormtrack.fiducials``)
    did better before the casings' lengths refine the map (0.30 mm) but worse after
    (worst casing RMSE 0.27 -> 0.37 mm: it has no defence against something lying on
    the marker's margin), so it is left out. The two estimates' distance from their
    mean is returned as the corners' noise: it is a lower bound of their error
    (0.01-0.05 px against 0.02-0.07 px on those videos), which is why its users keep
    a floor.
    """
    lines = _refine_corners(grey, corners, n_cells)
    pattern = _fit_marker_pattern(grey, lines, _pattern_edges(canonical, marker_id))
    mean = 0.5 * (lines + pattern)
    spread = float(np.sqrt(0.5 * (((lines - mean) ** 2).sum(axis=1).mean() + ((pattern - mean) ** 2).sum(axis=1).mean())))
    return mean, spread


@functools.cache
def _pattern_edges(canonical: str, marker_id: int) -> dict[str, np.ndarray]:
    """Every unit edge between a black and a white cell of a marker and its white margin.

    Marker coordinates in cells, the black square spanning ``[0, n]``. Per unit edge:
    its ``start`` and ``end`` points, the ``normal`` from its dark side to its light
    side, the centres of its ``dark`` and ``light`` cells, and the part of it a profile
    may use (``lo``, ``hi``, fractions of its length): all of it where the same edge
    goes on into the next cell, else up to a third of a cell from its end, where the
    crossing edge would enter the profile.
    """
    from wormtrack.fiducials import get_dictionary

    dictionary = get_dictionary(canonical)
    n = int(dictionary.markerSize) + 2
    white = np.ones((n + 2, n + 2), bool)  # the margin is white
    white[1:-1, 1:-1] = cv2.aruco.generateImageMarker(dictionary, marker_id, n) > 127
    parts = []
    # ``transposed`` looks at the edges between rows as edges between columns.
    for transposed, cells in ((False, white), (True, white.T)):
        change = cells[:, 1:] != cells[:, :-1]  # change[r, c]: between columns c and c + 1, on the line a = c
        dark_first = ~cells[:, :-1]
        rows, cols = np.nonzero(change)
        first = dark_first[rows, cols]
        same = change & np.roll(change, 1, axis=0) & (dark_first == np.roll(dark_first, 1, axis=0))
        same[0] = False
        after = np.zeros_like(same)
        after[:-1] = same[1:]
        line = cols.astype(float)
        sign = np.where(first, 1.0, -1.0)
        dark_a, light_a = line - 0.5 * sign, line + 0.5 * sign  # centres across, in the a direction
        centre_b = rows - 0.5
        pts = [np.column_stack([line, rows - 1.0]), np.column_stack([line, rows + 0.0]), np.column_stack([sign, 0.0 * sign]),
               np.column_stack([dark_a, centre_b]), np.column_stack([light_a, centre_b])]
        if transposed:
            pts = [q[:, ::-1] for q in pts]
        parts.append(pts + [np.where(same[rows, cols], 0.0, 0.3), np.where(after[rows, cols], 1.0, 0.7)])
    names = ("start", "end", "normal", "dark", "light", "lo", "hi")
    edges = {name: np.concatenate([part[k] for part in parts]) for k, name in enumerate(names)}
    edges["n"] = np.array(float(n))
    return edges


def _fit_marker_pattern(grey: np.ndarray, corners: np.ndarray, edges: dict[str, np.ndarray], *, iterations: int = 3) -> np.ndarray:
    """Corners of the homography that puts every black-white edge of the marker's pattern where the image shows it.

    Four corners fix the homography exactly, so their errors go straight into the
    perspective, which is extrapolated far from a small marker. The bit cells' edges
    are many more lines of known place on the plane: each edge point is located on a
    profile across the edge (the area of its dark part between the two cells' own
    grey levels, unbiased by a symmetric blur and by uneven light), then one
    homography is fitted to all of them (robustly) and the profiles are taken again
    along it. Cells whose level is far from their colour's (something lying on the
    margin, a print with a narrower margin) are left out. The detector's corners are
    kept when the cells are too small to profile (under 4 px), when too few edges
    have contrast, or when the fit leaves them by more than half a cell.
    """
    from scipy.optimize import least_squares

    n = float(edges["n"])
    square = np.array([[0.0, 0.0], [n, 0.0], [n, n], [0.0, n]])
    cell_px = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T))) / n
    if cell_px < 4.0:
        return corners
    img = grey.astype(np.float32)
    h = cv2.getPerspectiveTransform(square.astype(np.float32), corners.astype(np.float32)).astype(float)
    # About one profile per pixel along each edge; across it no further than 0.4 cell
    # to either side, short of the next edge.
    k = max(3, int(round(cell_px)))
    t = (np.arange(k) + 0.5) / k
    edge_of, t_of = np.nonzero((t[None, :] >= edges["lo"][:, None]) & (t[None, :] <= edges["hi"][:, None]))
    world = edges["start"][edge_of] + t[t_of][:, None] * (edges["end"] - edges["start"])[edge_of]
    step, reach = 0.25, 0.4 * cell_px
    offsets = ((np.arange(int(round(2 * reach / step))) + 0.5) * step - reach).astype(np.float32)
    patch = np.linspace(-1.0, 1.0, 5) * max(1.0, cell_px / 6.0)
    n_edges = len(edges["start"])
    for _ in range(iterations):
        # Each cell's grey level: the mean of a patch at its centre.
        centres = apply_homography(h, np.vstack([edges["dark"], edges["light"]]))
        xs = np.broadcast_to(centres[:, None, None, 0] + patch[None, None, :], (len(centres), 5, 5))
        ys = np.broadcast_to(centres[:, None, None, 1] + patch[None, :, None], (len(centres), 5, 5))
        levels = cv2.remap(img, xs.reshape(len(centres), -1).astype(np.float32), ys.reshape(len(centres), -1).astype(np.float32),
                           cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).mean(axis=1)
        dark, light = levels[:n_edges], levels[n_edges:]
        tolerance = 0.2 * (np.median(light) - np.median(dark))
        usable = (np.abs(dark - np.median(dark)) < tolerance) & (np.abs(light - np.median(light)) < tolerance) & (light - dark > 20)
        good = usable[edge_of]
        if good.sum() < 4 * k:
            return corners
        image_pts = apply_homography(h, world)
        normal = apply_homography(h, world + 0.01 * edges["normal"][edge_of]) - image_pts
        normal /= np.hypot(*normal.T)[:, None]
        xs = image_pts[:, 0:1] + offsets[None, :] * normal[:, 0:1]
        ys = image_pts[:, 1:2] + offsets[None, :] * normal[:, 1:2]
        profiles = cv2.remap(img, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        lo, hi = dark[edge_of][:, None], light[edge_of][:, None]
        frac_dark = np.clip((hi - profiles) / np.where(hi > lo, hi - lo, 1.0), 0.0, 1.0)
        found = image_pts + (-reach + step * frac_dark.sum(axis=1))[:, None] * normal
        on_plane, found, across = world[good], found[good], normal[good]
        start = h / h[2, 2]

        def residuals(p: np.ndarray) -> np.ndarray:
            return ((apply_homography((start.ravel() + np.r_[p, 0.0]).reshape(3, 3), on_plane) - found) * across).sum(axis=1)

        solution = least_squares(residuals, np.zeros(8), x_scale="jac", loss="soft_l1", f_scale=0.1)
        h = (start.ravel() + np.r_[solution.x, 0.0]).reshape(3, 3)
    fitted = apply_homography(h, square)
    if not np.all(np.isfinite(fitted)) or np.abs(fitted - corners).max() > 0.5 * cell_px:
        return corners
    if not _cells_on_their_grid(residuals(solution.x), edge_of[good], edges):
        return corners
    return fitted


def _cells_on_their_grid(residual_px: np.ndarray, edge_of: np.ndarray, edges: dict[str, np.ndarray]) -> bool:
    """Whether the pattern's inner edges lie on a uniform grid with its outer border.

    A marker image generated at a size that is not a multiple of its cells (200 px
    for 6 cells: cells of 33 and 34 px) has inner edges up to half a pixel of the
    print off the grid, the outer border exact: measured 0.2-0.38 px off in the image,
    the border 0.05, and the fit 0.1-0.18 px off where the border's lines were
    0.02. Then only the border is trusted: the inner edges' mean offsets must stay
    within ``max(0.1 px, 2 x`` the border's).
    """
    n = float(edges["n"])
    start, end = edges["start"], edges["end"]
    on_border = ((start[:, 0] == end[:, 0]) & np.isin(start[:, 0], (0.0, n))) | ((start[:, 1] == end[:, 1]) & np.isin(start[:, 1], (0.0, n)))
    count = np.bincount(edge_of, minlength=len(start))
    offset = np.bincount(edge_of, weights=residual_px, minlength=len(start)) / np.maximum(count, 1)
    seen = count > 0
    inner, border = offset[seen & ~on_border], offset[seen & on_border]
    if inner.size == 0 or border.size == 0:
        return True
    rms = lambda v: float(np.sqrt(np.mean(v ** 2)))  # noqa: E731
    return rms(inner) <= max(0.1, 2.0 * rms(border))


def _refine_corners(grey: np.ndarray, corners: np.ndarray, n_cells: int = 6) -> np.ndarray:
    """Corners as intersections of straight lines fitted to the marker's outer edges.

    ``cornerSubPix`` pulls the corner of a lone dark square inwards by 0.1-0.4 px
    (measured on rendered markers); an edge is located better than a corner: each
    side's edge points come from the dark-to-light profiles across it (the area of the
    dark part, like the tracker's edges), then a line through them. A homography keeps
    lines straight, so this holds under perspective too.
    """
    img = grey.astype(np.float32)
    n_sides = 4
    lines = []
    side_px = float(np.mean([np.hypot(*(corners[(k + 1) % 4] - corners[k])) for k in range(4)]))
    # The black border is one cell (1/n_cells of the side) wide; stay inside it.
    reach = float(np.clip(0.3 * side_px / n_cells, 1.5, 4.0))
    offsets = np.arange(-math.ceil(reach) - 1, math.ceil(reach) + 2, dtype=np.float32)
    centre = corners.mean(axis=0)
    for k in range(n_sides):
        a, b = corners[k], corners[(k + 1) % 4]
        t = b - a
        length = float(np.hypot(*t))
        if length < 8:
            return corners
        t /= length
        normal = np.array([-t[1], t[0]])
        if normal @ (centre - a) > 0:
            normal = -normal  # point outwards, from the black border to the white quiet zone
        s = np.linspace(0.15, 0.85, max(5, int(length * 0.7)))
        base = a[None, :] + s[:, None] * (b - a)[None, :]
        xs = (base[:, None, 0] + offsets[None, :] * normal[0]).astype(np.float32)
        ys = (base[:, None, 1] + offsets[None, :] * normal[1]).astype(np.float32)
        profiles = cv2.remap(img, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        dark = profiles[:, :2].mean(axis=1, keepdims=True)
        light = profiles[:, -2:].mean(axis=1, keepdims=True)
        contrast = light - dark
        good = contrast[:, 0] > 20
        if good.sum() < 5:
            return corners
        frac_dark = np.clip((light - profiles) / np.where(contrast == 0, 1, contrast), 0, 1)
        # Dark fraction summed over unit steps = distance from the first sample to the edge.
        edge = offsets[0] - 0.5 + frac_dark.sum(axis=1)
        points = base + edge[:, None] * normal[None, :]
        points = points[good]
        mean = points.mean(axis=0)
        _, _, vt = np.linalg.svd(points - mean)
        lines.append((mean, vt[0]))
    refined = []
    for k in range(4):
        (p1, d1), (p2, d2) = lines[(k - 1) % 4], lines[k]
        matrix = np.array([d1, -d2]).T
        if abs(np.linalg.det(matrix)) < 1e-6:
            return corners
        s1, _ = np.linalg.solve(matrix, p2 - p1)
        refined.append(p1 + s1 * d1)
    refined = np.array(refined)
    # Trust the refinement only if it stays close to the detector's corners.
    if np.abs(refined - corners).max() > 1.5:
        return corners
    return refined


MIN_TREND_SPREAD_PER_PX = 5e-6
"""Least uncertainty of the objects' mean length trend (relative change per pixel):
half the difference between the two casings' trends through the true homography on
the oblique renders (0.05-0.09 % per 100 px: edge biases that follow position)."""


def _length_trend(ends: Sequence[tuple[np.ndarray, np.ndarray]], h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per object, the relative change of its length on the plane per pixel along its line, and its standard error."""
    slopes, errors = [], []
    for a, b in ends:
        direction = (b - a).mean(axis=0)
        s = 0.5 * (a + b) @ (direction / np.hypot(*direction))
        length = np.hypot(*(apply_homography(h, b) - apply_homography(h, a)).T)
        relative = length / length.mean()
        coef = np.polyfit(s - s.mean(), relative, 1)
        scatter = float(np.std(relative - np.polyval(coef, s - s.mean()), ddof=2)) if len(s) > 2 else float("inf")
        slopes.append(coef[0])
        errors.append(scatter / (np.std(s) * math.sqrt(len(s))) if np.std(s) > 0 else float("inf"))
    return np.array(slopes), np.array(errors)


def refine_marker_with_lengths(
    homography: np.ndarray,
    corners_px: np.ndarray,
    side_m: float,
    segments: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    corner_noise_px: float = 0.05,
    min_span_px: float = 20.0,
) -> tuple[np.ndarray, dict[str, Any]]:
    """A marker's homography refined with rigid bodies of constant length seen along a line on the plane.

    Four corners fix a homography exactly, and their errors (a few hundredths of a
    pixel) are extrapolated far from a small marker: how the scale changes across the
    view is its ill-determined part (0.8 mm at a casing 150 mm away on an oblique
    render, the corners 0.04 px off). An object of constant length seen at many
    places along its line (a casing of the robot, standing still between strokes)
    tells how the scale changes along that line: its length on the plane must not
    trend with position. One least-squares fit of the homography's eight parameters to
    the corners (weighted by ``corner_noise_px``) and to that trend (zero, the mean
    over the objects, weighted by how well the trend is known: the objects' own
    disagreement, which is what edge biases that depend on position leave, and each
    trend's standard error) keeps the marker's scale and axes and corrects its
    perspective where the lengths know better.

    Parameters
    ----------
    homography : ndarray
        3x3 map from image pixels to metres on the plane, fitted to the corners.
    corners_px : array_like, shape (4, 2)
        The marker's corners (TL, TR, BR, BL as printed), pixels.
    side_m : float
        The marker's side, metres.
    segments : sequence of (ends_a, ends_b)
        Per object, its two ends in image pixels in the frames it was measured,
        arrays of shape (n, 2) (undistorted like the corners).
    corner_noise_px : float
        Error of one marker corner, pixels.
    min_span_px : float
        Least range of positions along its line an object must cover to count.

    Returns
    -------
    homography : ndarray
        The refined map (normalised, ``[2, 2] = 1``), or the given one when no object
        covers ``min_span_px`` or the lengths would move the corners beyond three
        times their noise (``record["applied"]`` False, ``record["reason"]`` why).
    record : dict
        The trend before and after (relative change per 100 px, per object), its
        uncertainty, the corners' shift (rms, pixels), the observations used.
    """
    from scipy.optimize import least_squares

    corners = np.asarray(corners_px, float)
    side = float(side_m)
    homography = np.asarray(homography, float)
    centre = corners.mean(axis=0)
    side_px = float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)))
    # Pixels in marker sides about its centre, metres in marker sides: parameters of order one.
    to_norm = np.array([[1 / side_px, 0, -centre[0] / side_px], [0, 1 / side_px, -centre[1] / side_px], [0, 0, 1.0]])
    start = np.diag([1 / side, 1 / side, 1.0]) @ homography @ np.linalg.inv(to_norm)
    start = start / start[2, 2]
    world = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    corners_n = apply_homography(to_norm, corners)
    ends = []
    for a, b in segments:
        a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        a, b = a[ok], b[ok]
        if len(a) >= 5 and np.ptp(0.5 * (a + b) @ ((b - a).mean(axis=0) / np.hypot(*(b - a).mean(axis=0)))) >= min_span_px:
            ends.append((apply_homography(to_norm, a), apply_homography(to_norm, b)))
    record: dict[str, Any] = {"observations": [int(len(a)) for a, _ in ends], "applied": False}
    if not ends:
        record["reason"] = f"no object covered {min_span_px:g} px along its line"
        return homography, record
    slopes0, errors = _length_trend(ends, start)
    # Edge biases that follow position make the objects' trends differ: what one
    # object's trend says about the scale is uncertain by at least that much.
    spread = 0.5 * float(np.ptp(slopes0)) if len(slopes0) > 1 else 0.0
    # One object alone cannot show its bias: at least the largest spread seen between
    # the two casings of an unbiased render (0.1 % per 100 px).
    spread = max(spread, MIN_TREND_SPREAD_PER_PX * side_px)
    sigma = float(math.sqrt(spread ** 2 + np.mean(errors ** 2)) / math.sqrt(len(slopes0)))

    def matrix(p: np.ndarray) -> np.ndarray:
        return (start.ravel() + np.r_[p, 0.0]).reshape(3, 3)

    def residuals(p: np.ndarray) -> np.ndarray:
        h = matrix(p)
        projected = apply_homography(np.linalg.inv(h), world)
        trend = float(np.mean(_length_trend(ends, h)[0]))
        return np.r_[((projected - corners_n) * side_px / corner_noise_px).ravel(), trend / sigma]

    solution = least_squares(residuals, np.zeros(8), x_scale="jac")
    h = matrix(solution.x)
    refined = np.diag([side, side, 1.0]) @ h @ to_norm
    refined = refined / refined[2, 2]
    shift = (apply_homography(np.linalg.inv(h), world) - corners_n) * side_px
    per_100 = 100.0 / side_px  # relative change per normalised unit -> per 100 px
    record.update({
        "trend_before_per_100px": [float(v * per_100) for v in slopes0],
        "trend_after_per_100px": [float(v * per_100) for v in _length_trend(ends, h)[0]],
        "trend_sigma_per_100px": sigma * per_100,
        "corner_noise_px": float(corner_noise_px),
        "corner_shift_px": float(np.sqrt((shift ** 2).sum(axis=1).mean())),
    })
    # The lengths may move the corners within their noise, no further: beyond it the
    # two disagree (not rigid bodies, or the marker not in their plane).
    record["applied"] = bool(record["corner_shift_px"] <= 3.0 * corner_noise_px)
    if not record["applied"]:
        record["reason"] = (f"the lengths' trend would move the marker's corners by {record['corner_shift_px']:.2f} px, "
                            f"beyond three times their noise ({corner_noise_px:.2f} px)")
        return homography, record
    return refined, record
