"""A small, fast renderer for calibration tests: the robot seen from above, on a board plane,
through any plane-to-image homography and, optionally, a distorting lens.

The board plane has metric coordinates (u along the travel axis, v across it, metres).
The two yellow casings crawl along u by the simulator's motion; a 40 mm ArUco marker and
a checkerboard can lie on the board. Each frame is drawn once on a fine texture of the
plane and warped into the image (``cv2.warpPerspective``), then through the lens
(``cv2.remap``). The ground truth is exact: the casings' displacements, the stride
table, the marker's and board's positions on the plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

TEX_PX_PER_M = 2400.0  # a 40 mm marker's cell (6.67 mm) is 16 texture pixels, a 20 mm square 48
U_RANGE = (-0.06, 0.30)
V_RANGE = (-0.11, 0.12)
CASING_MM = 32.0
GAP_MM = 83.0  # central part at rest, between the casings
CASING_WIDTH_MM = 41.0
YELLOW_BGR = (20, 196, 238)


@dataclass
class PlaneClip:
    video: Path
    truth: pd.DataFrame  # frame, t_s, back_x_m, front_x_m
    strides: pd.DataFrame  # the simulator's stride table
    plane_to_px: np.ndarray


def truth_lengths_over(truth: pd.DataFrame, strides: pd.DataFrame) -> np.ndarray:
    """The true advance of the centre of mass over each measured stride's window, m.

    The simulator's stride table cuts at the commanded phase 1; a measured stride runs
    from one protrusion's onset to the next. The slow central actuator's contraction runs
    on into the next phase 1, so the first stride from rest differs between the two by
    that tail: compare a measured length with the truth over the same window.
    """
    cm = (truth["back_x_m"].to_numpy() + truth["front_x_m"].to_numpy()) / 2
    at = lambda t: np.interp(t, truth["t_s"].to_numpy(), cm)  # noqa: E731
    return at(strides["t_end_s"].to_numpy()) - at(strides["t_start_s"].to_numpy())


def camera_homography(size, *, f_px: float, distance_m: float, tilt_deg: float, roll_deg: float, yaw_deg: float,
                      look_at=(0.11, 0.0)) -> np.ndarray:
    """Plane (u, v) metres -> ideal image pixels of a pinhole camera looking at ``look_at``."""
    def rx(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    r = rz(math.radians(roll_deg)) @ rx(math.radians(tilt_deg)) @ ry(math.radians(yaw_deg))
    k = np.array([[f_px, 0, (size[0] - 1) / 2], [0, f_px, (size[1] - 1) / 2], [0, 0, 1.0]])
    centre = np.array([look_at[0], look_at[1], 0.0])
    t = np.array([0.0, 0.0, distance_m]) - r @ centre
    h = k @ np.column_stack([r[:, 0], r[:, 1], t])
    return h / h[2, 2]


MARKER_AT = (0.005, -0.095)  # the marker card's corner on the plane (u, v), m


def _texture(rng: np.random.Generator, marker_mm: float | None, board: tuple[int, int, float] | None,
             marker_at: tuple[float, float] = MARKER_AT) -> np.ndarray:
    n_u = int(round((U_RANGE[1] - U_RANGE[0]) * TEX_PX_PER_M))
    n_v = int(round((V_RANGE[1] - V_RANGE[0]) * TEX_PX_PER_M))
    grain = cv2.GaussianBlur(rng.normal(0, 1, (n_v // 8, n_u // 8)).astype(np.float32), (0, 0), 2)
    grain = cv2.resize(grain, (n_u, n_v), interpolation=cv2.INTER_LINEAR)
    tex = np.clip(110 + 12 * grain / (grain.std() + 1e-9), 0, 255)
    tex = np.repeat(tex[..., None], 3, axis=2).astype(np.float32)
    if marker_mm is not None:
        cell = marker_mm / 6 / 1000
        u0, v0 = marker_at  # the card's corner
        bits = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 0, 6)
        card = np.full((8, 8), 255, np.uint8)
        card[1:7, 1:7] = bits
        n = int(round(cell * TEX_PX_PER_M))
        big = np.kron(card, np.ones((n, n), np.uint8))
        iu, iv = _tex_index(u0, v0)
        tex[iv:iv + 8 * n, iu:iu + 8 * n] = big[..., None]
    if board is not None:
        cols, rows, square_m = board
        iu, iv = _tex_index(0.02, 0.03)
        sq = int(round(square_m * TEX_PX_PER_M))
        tex[iv - sq // 2: iv + (rows + 1) * sq + sq // 2, iu - sq // 2: iu + (cols + 1) * sq + sq // 2] = 235
        for r in range(rows + 1):
            for c in range(cols + 1):
                if (r + c) % 2 == 0:
                    tex[iv + r * sq: iv + (r + 1) * sq, iu + c * sq: iu + (c + 1) * sq] = 20
    return tex


def marker_corners_m(marker_mm: float, marker_at: tuple[float, float] = MARKER_AT) -> np.ndarray:
    """The plane coordinates of the marker's black square's corners (TL, TR, BR, BL as printed)."""
    n = int(round(marker_mm / 6 / 1000 * TEX_PX_PER_M))
    iu, iv = _tex_index(*marker_at)
    u0, v0 = U_RANGE[0] + (iu + n) / TEX_PX_PER_M, V_RANGE[0] + (iv + n) / TEX_PX_PER_M
    side = 6 * n / TEX_PX_PER_M
    return np.array([[u0, v0], [u0 + side, v0], [u0 + side, v0 + side], [u0, v0 + side]])


def board_corners_m(board: tuple[int, int, float]) -> np.ndarray:
    """The plane coordinates of a board's inner corners, row by row."""
    cols, rows, square_m = board
    iu, iv = _tex_index(0.02, 0.03)
    sq = int(round(square_m * TEX_PX_PER_M))
    u0 = U_RANGE[0] + (iu + sq) / TEX_PX_PER_M
    v0 = V_RANGE[0] + (iv + sq) / TEX_PX_PER_M
    gu, gv = np.meshgrid(np.arange(cols), np.arange(rows))
    return np.column_stack([u0 + gu.ravel() * square_m, v0 + gv.ravel() * square_m])


def _tex_index(u: float, v: float) -> tuple[int, int]:
    return int(round((u - U_RANGE[0]) * TEX_PX_PER_M)), int(round((v - V_RANGE[0]) * TEX_PX_PER_M))


def _tex_to_plane() -> np.ndarray:
    """Texture pixel (centre at integer coordinates, covering +-0.5) -> plane metres."""
    s = 1.0 / TEX_PX_PER_M
    return np.array([[s, 0, U_RANGE[0] + 0.5 * s], [0, s, V_RANGE[0] + 0.5 * s], [0, 0, 1.0]])


def distortion_maps(size, k: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel of the distorted image, where the ideal camera saw it (for ``cv2.remap``)."""
    xs, ys = np.meshgrid(np.arange(size[0], dtype=np.float64), np.arange(size[1], dtype=np.float64))
    src = cv2.undistortPoints(np.column_stack([xs.ravel(), ys.ravel()]).reshape(-1, 1, 2), k, dist, P=k,
                              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-8)).reshape(size[1], size[0], 2)
    return src[..., 0].astype(np.float32), src[..., 1].astype(np.float32)


def render_plane_still(plane_to_px: np.ndarray, size=(480, 360), *, marker_mm: float = 40.0, blur_px: float = 0.7,
                       noise: float = 1.5, jpeg_quality: int | None = None, seed: int = 0,
                       marker_at: tuple[float, float] = MARKER_AT) -> tuple[np.ndarray, np.ndarray]:
    """One frame of the board with its marker (no robot), and the marker's true corners in pixels.

    ``blur_px`` blurs the plane's texture (sigma, texture pixels) before the warp;
    ``jpeg_quality`` compresses the frame.
    """
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(_texture(rng, marker_mm, None, marker_at), (0, 0), blur_px)
    frame = cv2.warpPerspective(texture, plane_to_px @ _tex_to_plane(), size, flags=cv2.INTER_LINEAR, borderValue=(90, 90, 90))
    frame = np.clip(frame + rng.normal(0, noise, frame.shape), 0, 255).astype(np.uint8)
    if jpeg_quality is not None:
        frame = cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])[1], cv2.IMREAD_COLOR)
    corners = plane_to_px @ np.column_stack([marker_corners_m(marker_mm, marker_at), np.ones(4)]).T
    return frame, (corners[:2] / corners[2]).T


def render_plane_crawl(path: Path, plane_to_px: np.ndarray, size=(480, 360), *, fps: float = 15.0, duration_s: float = 7.5,
                       marker_mm: float | None = 40.0, board: tuple[int, int, float] | None = None, lens=None,
                       seed: int = 3, marker_at: tuple[float, float] = MARKER_AT, defocus_px: float = 0.0,
                       noise: float = 1.5, crf: int = 16) -> PlaneClip:
    """Render the crawl to ``path`` (.mp4) and return its ground truth.

    ``lens`` is ``(K, dist)``: the frames are then seen through that distortion;
    ``marker_at`` is where the marker's card (its white margin's corner) lies, (u, v) m;
    ``defocus_px`` a Gaussian blur of the image (sigma, pixels), ``noise`` the sensor
    noise's sigma (grey levels), ``crf`` the H.264 quality (higher: more artefacts).
    """
    from wormtrack.synth import simulate_crawl
    from wormtrack.video import write_video

    rng = np.random.default_rng(seed)
    experiment = simulate_crawl("hdpe", "forward", duration_s, marker_mm=None)
    motion = experiment.motion
    t = np.arange(int(math.floor(duration_s * fps + 1e-9)) + 1) / fps
    back = np.interp(t, motion["t_s"], motion["back_x_m"])
    front = np.interp(t, motion["t_s"], motion["front_x_m"])
    base = _texture(rng, marker_mm, board, marker_at)
    warp = plane_to_px @ _tex_to_plane()
    maps = distortion_maps(size, *lens) if lens is not None else None
    half_w = CASING_WIDTH_MM / 2000
    rear0 = 0.0

    def boxes(image: np.ndarray, u_lo: float, u_hi: float, v_lo: float, v_hi: float, colour) -> None:
        a = ((u_lo - U_RANGE[0]) * TEX_PX_PER_M, (v_lo - V_RANGE[0]) * TEX_PX_PER_M)
        b = ((u_hi - U_RANGE[0]) * TEX_PX_PER_M, (v_hi - V_RANGE[0]) * TEX_PX_PER_M)
        # Exact fractional coverage at the ends along u (the edges that are measured).
        i0, i1 = int(math.floor(a[0] - 0.5)), int(math.ceil(b[0] + 0.5))
        j0, j1 = int(round(a[1])), int(round(b[1]))
        cols = np.arange(i0, i1 + 1)
        cover = np.clip(np.minimum(cols + 0.5, b[0]) - np.maximum(cols - 0.5, a[0]), 0, 1)[None, :, None]
        region = image[j0:j1, i0:i1 + 1]
        image[j0:j1, i0:i1 + 1] = region * (1 - cover) + np.asarray(colour, np.float32) * cover

    def frames():
        for xb, xf in zip(back, front):
            image = base.copy()
            ub = rear0 + xb
            uf = rear0 + (CASING_MM + GAP_MM) / 1000 + xf
            boxes(image, ub + CASING_MM / 1000, uf, -0.012, 0.012, (225, 225, 222))
            boxes(image, ub, ub + CASING_MM / 1000, -half_w, half_w, YELLOW_BGR)
            boxes(image, uf, uf + CASING_MM / 1000, -half_w, half_w, YELLOW_BGR)
            # Blur the texture a little: the warp below samples it sparsely.
            image = cv2.GaussianBlur(image, (0, 0), 0.7)
            frame = cv2.warpPerspective(image, warp, size, flags=cv2.INTER_LINEAR, borderValue=(90, 90, 90))
            if maps is not None:
                frame = cv2.remap(frame, maps[0], maps[1], cv2.INTER_LINEAR, borderValue=(90, 90, 90))
            if defocus_px > 0:
                frame = cv2.GaussianBlur(frame, (0, 0), defocus_px)
            grain = rng.normal(0, noise, frame.shape)
            yield np.clip(frame + grain, 0, 255).astype(np.uint8)

    write_video(path, frames(), fps, crf=crf, options={"preset": "veryfast"})
    truth = pd.DataFrame({"frame": np.arange(len(t)), "t_s": t, "back_x_m": back, "front_x_m": front})
    return PlaneClip(Path(path), truth, experiment.strides, plane_to_px)
