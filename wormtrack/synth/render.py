"""Frame renderer: the robot's side view with analytic, sub-pixel anti-aliasing.

Every robot part is an axis-aligned rectangle in the *board frame* (u along the
board, forward positive; h up from the board's top surface). For each pixel the
renderer maps the pixel centre back into the board frame (through the camera
homography, so roll and perspective are rendered directly, without a resampling
warp) and takes the box-filter coverage of the pixel's footprint by the
rectangle: the product of two 1-D overlaps. Without roll, perspective or incline
this is the exact area coverage of the pixel, so an edge's position can be read
back from the colour coverage to well below 0.1 px.

The static layers (backdrop, table, board, ArUco card, vignette) are rendered
once; per frame only the region around the robot (and the occluding hand while it
crosses) is recomposited, in float32, then quantised into a copy of the static
frame. Sensor noise comes from a bank of pre-drawn noise fields shifted per frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import cv2
import numpy as np

from wormtrack.errors import check_all
from wormtrack.synth.scene import SURFACES, CameraConfig, RenderConfig, Scene

__all__ = ["Pose", "FrameInfo", "FrameRenderer", "COLORS"]

COLORS = {
    "casing": (238.0, 192.0, 28.0),
    "plate": (70.0, 72.0, 78.0),
    "silicone": (232.0, 230.0, 220.0),
    "oring": (22.0, 22.0, 24.0),
    "tube": (168.0, 198.0, 222.0),
    "backdrop": (204.0, 206.0, 208.0),
    "table": (104.0, 98.0, 92.0),
    "hand": (206.0, 160.0, 128.0),
    "marker_white": (244.0, 244.0, 242.0),
    "marker_black": (22.0, 22.0, 22.0),
}
"""RGB colours of the scene's parts, 0-255."""

_MM = 1e-3


@dataclass(frozen=True)
class Pose:
    """State of the robot at one instant.

    Attributes
    ----------
    back_x_m, front_x_m : float
        Displacements of the back and front casings from rest, forward positive (x1, x2).
    back_inflation, front_inflation : float
        Anchor inflation in [0, 1] (lifts the casing on its silicone).
    board_deg : float or None
        Board angle; ``None`` uses the scene's static incline.
    """

    back_x_m: float
    front_x_m: float
    back_inflation: float = 0.0
    front_inflation: float = 0.0
    board_deg: float | None = None


@dataclass(frozen=True)
class FrameInfo:
    """What a rendered frame contains besides the pixels.

    Attributes
    ----------
    back_occluded, front_occluded : bool
        The occluding hand overlaps the back / front casing.
    gain : float
        The frame's exposure gain (auto-exposure drift and flicker).
    """

    back_occluded: bool = False
    front_occluded: bool = False
    gain: float = 1.0


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: tuple[float, float]) -> np.ndarray:
    """Zero-mean, unit-std Gaussian-filtered white noise (sigma in (x, y) pixels)."""
    white = rng.standard_normal(shape).astype(np.float32)
    out = cv2.GaussianBlur(white, (0, 0), sigmaX=max(sigma[0], 0.3), sigmaY=max(sigma[1], 0.3), borderType=cv2.BORDER_REFLECT)
    std = float(out.std())
    return out / std if std > 0 else out


def _board_texture(name: str, n_u: int, n_h: int, rng: np.random.Generator, rgb=None) -> np.ndarray:
    """RGB texture of a board's front face, rows = h from top (0) downwards, texel 0.25 mm.

    ``rgb`` replaces the preset's mean colour (the texture kind stays).
    """
    preset = SURFACES[name]
    base = np.array(preset.rgb if rgb is None else rgb, dtype=np.float32)
    shape = (n_h, n_u)
    if name == "hdpe":
        factor = 1 + 0.018 * _smooth_noise(rng, shape, (60, 20)) + 0.008 * _smooth_noise(rng, shape, (40, 0.6))
    elif name == "benchtop":
        speck = rng.random(shape) < 0.02
        factor = 1 + 0.03 * _smooth_noise(rng, shape, (1.0, 1.0)) + 0.35 * cv2.GaussianBlur(
            speck.astype(np.float32), (0, 0), 0.7) * np.sign(rng.standard_normal(shape)).astype(np.float32)
    elif name == "wood":
        h = np.arange(n_h, dtype=np.float32)[:, None]
        warp = 6.0 * _smooth_noise(rng, (1, n_u), (120, 0.3))
        grain = np.sin(2 * np.pi * (h + warp) / 7.0 + 2.0 * _smooth_noise(rng, shape, (200, 3)))
        factor = 1 + 0.10 * grain ** 3 + 0.03 * _smooth_noise(rng, shape, (30, 0.8))
    elif name == "foam":
        pores = (rng.random(shape) < 0.05).astype(np.float32)
        factor = 1 + 0.05 * _smooth_noise(rng, shape, (1.5, 1.5)) - 0.45 * cv2.GaussianBlur(pores, (0, 0), 0.9)
    else:  # aluminium: brushed along the board
        factor = 1 + 0.05 * _smooth_noise(rng, shape, (400, 0.5)) + 0.02 * _smooth_noise(rng, shape, (3, 3))
        rows = np.linspace(0.0, 1.0, n_h, dtype=np.float32)[:, None]
        factor = factor * (1.06 - 0.12 * rows)
    factor = np.asarray(factor, dtype=np.float32)
    factor[:3] *= 1.10  # a lit chamfer on the top edge
    return np.clip(factor[..., None] * base, 0, 255).astype(np.float32)


def _overlap(c: np.ndarray, r: np.ndarray | float, lo: float, hi: float) -> np.ndarray:
    """Fraction of [c - r, c + r] inside [lo, hi]."""
    return np.clip(np.minimum(c + r, hi) - np.maximum(c - r, lo), 0.0, None) / (2 * r)


def _smoothbox(c: np.ndarray, lo: float, hi: float, soft: float) -> np.ndarray:
    """A box with linear ramps of width 2*soft (cheap soft shadow profile)."""
    return np.clip((c - lo) / (2 * soft) + 0.5, 0, 1) * np.clip((hi - c) / (2 * soft) + 0.5, 0, 1)


class _Canvas:
    """A float32 region of the frame with the maps needed to composite robot parts."""

    def __init__(self, background: np.ndarray, x0: int, y0: int, g: np.ndarray, forward: np.ndarray, scale: float):
        self.img = background
        self.scale = scale  # px per metre near the robot, for window padding
        self.x0, self.y0 = x0, y0
        self.g = g  # pixel -> board frame (metres)
        self.forward = forward  # board frame -> pixel
        self.h, self.w = background.shape[:2]
        xs = np.arange(x0, x0 + self.w, dtype=np.float64)
        ys = np.arange(y0, y0 + self.h, dtype=np.float64)
        self._xs, self._ys = xs, ys
        self.affine = abs(g[2, 0]) < 1e-15 and abs(g[2, 1]) < 1e-15

    def window(self, u0: float, u1: float, v0: float, v1: float, pad_m: float) -> tuple[slice, slice] | None:
        corners = np.array([[u0 - pad_m, v0 - pad_m, 1], [u1 + pad_m, v0 - pad_m, 1], [u1 + pad_m, v1 + pad_m, 1], [u0 - pad_m, v1 + pad_m, 1]])
        p = corners @ self.forward.T
        px, py = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        xa = max(int(math.floor(px.min())) - 1 - self.x0, 0)
        xb = min(int(math.ceil(px.max())) + 2 - self.x0, self.w)
        ya = max(int(math.floor(py.min())) - 1 - self.y0, 0)
        yb = min(int(math.ceil(py.max())) + 2 - self.y0, self.h)
        if xa >= xb or ya >= yb:
            return None
        return slice(ya, yb), slice(xa, xb)

    def maps(self, rows: slice, cols: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Board-frame coordinates (u, v) of the pixel centres and half the pixel footprint, metres."""
        x = self._xs[cols][None, :]
        y = self._ys[rows][:, None]
        g = self.g
        nu = g[0, 0] * x + g[0, 1] * y + g[0, 2]
        nv = g[1, 0] * x + g[1, 1] * y + g[1, 2]
        if self.affine:
            w = g[2, 2]
            r = 0.5 * math.sqrt(abs(np.linalg.det(g)) / abs(w) ** 3)
            return (nu / w).astype(np.float32), (nv / w).astype(np.float32), np.float32(r)
        w = g[2, 0] * x + g[2, 1] * y + g[2, 2]
        r = 0.5 * np.sqrt(abs(np.linalg.det(g)) / np.abs(w) ** 3)
        return (nu / w).astype(np.float32), (nv / w).astype(np.float32), r.astype(np.float32)

    def box(self, u0: float, u1: float, v0: float, v1: float, color, *, alpha: float = 1.0,
            shade: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """Composite an axis-aligned board-frame rectangle with exact box-filter coverage."""
        r_est = 0.5 / self.scale
        win = self.window(u0, u1, v0, v1, 2 * r_est)
        if win is None:
            return
        rows, cols = win
        u, v, r = self.maps(rows, cols)
        cov = _overlap(u, r, u0, u1) * _overlap(v, r, v0, v1)
        if alpha != 1.0:
            cov = cov * np.float32(alpha)
        col = np.asarray(color, dtype=np.float32)
        if shade is None:
            paint = col
        else:
            t = np.clip((v - v0) / (v1 - v0), 0, 1)
            paint = shade(t)[..., None] * col
        region = self.img[rows, cols]
        a = cov[..., None]
        region += a * (paint - region)


class FrameRenderer:
    """Renders frames of one scene through one camera.

    Parameters
    ----------
    scene : Scene
    camera : CameraConfig
    render : RenderConfig
    start_u_m : float
        Board coordinate (m, forward positive, from the board's pivot below the image
        centre) of the back casing's rear face at rest.
    pivot_x_m : float
        Scene X of the board's pivot (the point of the top edge that stays put when
        the board tilts), m.
    board_range_m : (lo, hi)
        Extent of the board along u, m, relative to the pivot.
    rig : bool
        Draw a tilt rig: the hinge at the pivot, a stopper on the board at the hinge
        end and the pull cord that lifts the board (default off).
    glitches : sequence of (frame index, kind)
        One-frame disturbances: ``"flash"`` (the whole frame over-exposed) or
        ``"object"`` (a yellow object flashing past just above the robot).

    Examples
    --------
    >>> r = FrameRenderer(Scene(), CameraConfig(size=(320, 240), px_per_m=900), RenderConfig())
    >>> frame = r.render_clean(Pose(0.0, 0.0))
    >>> frame.shape
    (240, 320, 3)
    """

    def __init__(self, scene: Scene, camera: CameraConfig, render: RenderConfig | None = None, *,
                 start_u_m: float | None = None, pivot_x_m: float | None = None,
                 board_range_m: tuple[float, float] | None = None, rig: bool = False,
                 glitches: Sequence[tuple[int, str]] = ()):
        render = render or RenderConfig()
        self.rig = bool(rig)
        self.glitches = {int(i): str(kind) for i, kind in glitches}
        check_all([None if kind in ("flash", "object") else f"glitch kind must be 'flash' or 'object', got {kind!r}"
                   for kind in self.glitches.values()], context="FrameRenderer")
        check_all(
            [
                None if isinstance(scene, Scene) else "`scene` must be a Scene",
                None if isinstance(camera, CameraConfig) else "`camera` must be a CameraConfig",
                None if isinstance(render, RenderConfig) else "`render` must be a RenderConfig",
                None if start_u_m is None or math.isfinite(start_u_m) else "`start_u_m` must be finite",
                None if pivot_x_m is None or math.isfinite(pivot_x_m) else "`pivot_x_m` must be finite",
            ],
            context="FrameRenderer",
        )
        self.scene, self.camera, self.config = scene, camera, render
        geo = scene.geometry
        self.start_u_m = -geo.length_m / 2 if start_u_m is None else float(start_u_m)
        half_width_m = camera.width / 2 / camera.px_per_m
        if pivot_x_m is None:
            # A level board pivots under the image centre; an inclined one at the frame's low side,
            # so that it rises across the view from where it rests on the table.
            low_side = -scene.forward_sign * (1 if scene.incline_deg > 0 else -1)
            pivot_x_m = 0.0 if scene.incline_deg == 0 else low_side * half_width_m
        self.pivot_x_m = float(pivot_x_m)
        self.board_range_m = board_range_m or (-4 * half_width_m - 0.2, 4 * half_width_m + 0.2)
        self.hom = camera.homography()
        self.hom_inv = np.linalg.inv(self.hom)
        rng = np.random.default_rng([render.seed, 11])
        self._texture_rng_state = rng.integers(0, 2**63)
        self._build_static()
        self._board_cache: tuple[float, np.ndarray] | None = None
        if render.noise_sigma > 0:
            nrng = np.random.default_rng([render.seed, 12])
            shape = (3, camera.height + 16, camera.width + 16, 3)
            self._noise = np.round(nrng.standard_normal(shape, dtype=np.float32) * render.noise_sigma).astype(np.int16)
        else:
            self._noise = None

    # ----------------------------------------------------------------- geometry
    def board_matrix(self, board_deg: float | None = None) -> np.ndarray:
        """3x3 map from board-frame (u, h, 1) to scene-plane (X, Y, 1)."""
        theta = math.radians(self.scene.incline_deg if board_deg is None else board_deg)
        sgn = self.scene.forward_sign
        eu = (sgn * math.cos(theta), math.sin(theta))
        eh = (-sgn * math.sin(theta), math.cos(theta))
        return np.array([[eu[0], eh[0], self.pivot_x_m], [eu[1], eh[1], 0.0], [0.0, 0.0, 1.0]])

    def board_to_px(self, board_deg: float | None = None) -> np.ndarray:
        return self.hom @ self.board_matrix(board_deg)

    def project(self, u_m, h_m, board_deg: float | None = None) -> np.ndarray:
        """Pixel coordinates (n, 2) of board-frame points."""
        pts = np.column_stack([np.atleast_1d(u_m), np.atleast_1d(h_m), np.ones(np.size(u_m))]) @ self.board_to_px(board_deg).T
        return pts[:, :2] / pts[:, 2:3]

    def casing_edges_px(self, pose: Pose) -> dict[str, float]:
        """Image x of the casings' rear and front faces at mid-height (exact when axis-aligned)."""
        geo = self.scene.geometry
        lc = geo.casing_length_mm * _MM
        ub = self.start_u_m + pose.back_x_m
        uf = self.start_u_m + lc + geo.central_rest_mm * _MM + pose.front_x_m
        hb = geo.anchor_lift_mm * _MM * pose.back_inflation + geo.casing_height_mm * _MM / 2
        hf = geo.anchor_lift_mm * _MM * pose.front_inflation + geo.casing_height_mm * _MM / 2
        pts = self.project([ub, ub + lc, uf, uf + lc], [hb, hb, hf, hf], pose.board_deg)
        return {"back_rear": pts[0, 0], "back_front": pts[1, 0], "front_rear": pts[2, 0], "front_front": pts[3, 0],
                "back_row": pts[0, 1], "front_row": pts[2, 1]}

    def visible_u_range(self, board_deg: float | None = None, *, margin_px: float = 8.0) -> tuple[float, float]:
        """Board coordinates whose top-edge point lies inside the frame (with a margin)."""
        u = np.linspace(*self.board_range_m, 4001)
        p = self.project(u, np.zeros_like(u), board_deg)
        w, h = self.camera.width, self.camera.height
        inside = (p[:, 0] >= margin_px) & (p[:, 0] <= w - 1 - margin_px) & (p[:, 1] >= margin_px) & (p[:, 1] <= h - 1 - margin_px)
        if not inside.any():
            return (0.0, 0.0)
        return float(u[inside].min()), float(u[inside].max())

    def marker_corners_px(self) -> np.ndarray | None:
        """Corners of the black marker square in pixels, ArUco order (TL, TR, BR, BL), shape (4, 2)."""
        if self.scene.marker_mm is None:
            return None
        cx, cy, side = self._marker_geometry()
        half = side / 2
        scene_pts = np.array([[cx - half, cy + half, 1], [cx + half, cy + half, 1], [cx + half, cy - half, 1], [cx - half, cy - half, 1]])
        p = scene_pts @ self.hom.T
        return p[:, :2] / p[:, 2:3]

    def _marker_geometry(self) -> tuple[float, float, float]:
        """Centre (X, Y) and side of the marker in the scene plane, m.

        The card sits on the table's front face near the bottom corner on the robot's
        rear side, placed from image coordinates so that roll and perspective keep it
        in view.
        """
        side = self.scene.marker_mm * _MM
        card = side * 8 / 6
        w, h = self.camera.width, self.camera.height
        card_px = card * self.camera.px_per_m
        below = h - (self.camera.board_row * h + self.scene.board_thickness_mm * _MM * self.camera.px_per_m)
        x = 0.7 * card_px + 12 if self.scene.forward_sign > 0 else w - 1 - 0.7 * card_px - 12
        y = h - 1 - min(below / 2, 0.7 * card_px + 8)
        p = self.hom_inv @ np.array([x, y, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2]), side

    # ----------------------------------------------------------------- static layers
    def _pixel_scene_maps(self, x: np.ndarray, y: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nu = g[0, 0] * x + g[0, 1] * y + g[0, 2]
        nv = g[1, 0] * x + g[1, 1] * y + g[1, 2]
        w = g[2, 0] * x + g[2, 1] * y + g[2, 2]
        return nu / w, nv / w

    def _build_static(self) -> None:
        cam, scene = self.camera, self.scene
        w, h = cam.width, cam.height
        rng = np.random.default_rng([self.config.seed, 21])
        x = np.arange(w, dtype=np.float64)[None, :]
        y = np.arange(h, dtype=np.float64)[:, None]
        sx, sy = self._pixel_scene_maps(x, y, self.hom_inv)
        # Backdrop: a matte wall, slightly brighter at the top, faint blotches.
        wall = np.array(COLORS["backdrop"], dtype=np.float32)
        blot = cv2.resize(_smooth_noise(rng, (max(h // 16, 4), max(w // 16, 4)), (4, 4)), (w, h), interpolation=cv2.INTER_LINEAR)
        grad = (1.04 - 0.10 * (y / h)).astype(np.float32)
        img = ((grad + 0.015 * blot)[..., None] * wall).astype(np.float32)
        # Table front face below the board (fixed, horizontal in the scene).
        t = scene.board_thickness_mm * _MM
        r = 0.5 / cam.px_per_m
        # The board rests on the table at its lowest visible point.
        table_top = -t
        if scene.incline_deg != 0:
            u = np.linspace(*self.board_range_m, 4001)
            bottom = np.column_stack([u, np.full_like(u, -t), np.ones_like(u)]) @ self.board_matrix().T
            px = self.project(u, np.full_like(u, -t))[:, 0]
            seen = (px >= 0) & (px <= w - 1)
            table_top = min(float(bottom[seen, 1].min()), -t) if seen.any() else -t
        self.table_top_m = table_top
        table_cov = _overlap(sy.astype(np.float32), np.float32(r), -10.0, table_top).astype(np.float32)
        table = np.array(COLORS["table"], dtype=np.float32)
        tex = 1 + 0.03 * cv2.resize(_smooth_noise(rng, (max(h // 4, 4), max(w // 4, 4)), (2, 1)), (w, h))
        tex = tex * (1 + 0.12 * np.clip(1 - (table_top - sy) / 0.002, 0, 1)).astype(np.float32)  # lit table edge
        img += table_cov[..., None] * (tex[..., None] * table - img)
        self._marker_layer(img)
        self.backdrop = img  # without board
        # Vignette: applied to every pixel at the very end.
        cx, cy = (w - 1) / 2, (h - 1) / 2
        rr = ((x - cx) ** 2 + (y - cy) ** 2) / (cx ** 2 + cy ** 2)
        self.vignette = (1 - 0.16 * rr).astype(np.float32)[..., None]
        # Board texture in board coordinates, texel 0.25 mm.
        trng = np.random.default_rng([self.config.seed, 22])
        self._texel_m = 0.25 * _MM
        lo, hi = self.board_range_m
        n_u = int(math.ceil((hi - lo) / self._texel_m)) + 1
        n_h = int(math.ceil(t / self._texel_m)) + 2
        tex_a = _board_texture(scene.surface, n_u, n_h, trng, scene.surface_rgb)
        if scene.surface_after is not None:
            tex_b = _board_texture(scene.surface_after, n_u, n_h, trng)
            joint = self.transition_u_m
            col = int(round((joint - lo) / self._texel_m))
            col = min(max(col, 0), n_u)
            tex_a[:, col:] = tex_b[:, col:]
            tex_a[:, max(col - 2, 0):col + 2] *= 0.45  # the seam between the two pieces
        self._board_tex = tex_a
        self.static_board_deg = scene.incline_deg
        self.static = self._with_board(scene.incline_deg)
        self.static_u8 = np.clip(self.static * self.vignette + 0.5, 0, 255).astype(np.uint8)

    @property
    def transition_u_m(self) -> float:
        """Board coordinate of the joint between ``surface`` and ``surface_after``."""
        return self.start_u_m + self.scene.geometry.length_m + self.scene.transition_m

    def _with_board(self, board_deg: float) -> np.ndarray:
        """Backdrop with the board composited at ``board_deg``."""
        img = self.backdrop.copy()
        cam = self.camera
        t = self.scene.board_thickness_mm * _MM
        lo, hi = self.board_range_m
        fwd = self.board_to_px(board_deg)
        canvas = _Canvas(img, 0, 0, np.linalg.inv(fwd), fwd, cam.px_per_m)
        win = canvas.window(lo, hi, -t, 0.0, 2.0 / cam.px_per_m)
        if win is None:
            return img
        rows, cols = win
        u, v, r = canvas.maps(rows, cols)
        cov = _overlap(u, r, lo, hi) * _overlap(v, r, -t, 0.0)
        map_x = ((u - lo) / self._texel_m).astype(np.float32)
        map_y = ((-v) / self._texel_m).astype(np.float32)
        tex = cv2.remap(self._board_tex, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        region = img[rows, cols]
        region += cov[..., None] * (tex - region)
        self._props_layer(img)
        if self.rig:
            self._draw_rig(img, board_deg)
        return img

    def _props_layer(self, img: np.ndarray) -> None:
        """The scene's static props, in front of the wall and the board (anti-aliased edges)."""
        if not self.scene.props:
            return
        h, w = img.shape[:2]
        x = np.arange(w, dtype=np.float32)[None, :]
        y = np.arange(h, dtype=np.float32)[:, None]
        for prop in self.scene.props:
            colour = np.array(prop.rgb, dtype=np.float32)
            if prop.kind == "frame":
                d = prop.width_px
                inner = _overlap(x, 0.5, d - 0.5, w - d - 0.5) * _overlap(y, 0.5, d - 0.5, h - d - 0.5)
                cover = 1.0 - inner
            else:
                x0, y0, x1, y1 = prop.box
                cover = _overlap(x, 0.5, x0 * w - 0.5, x1 * w - 0.5) * _overlap(y, 0.5, y0 * h - 0.5, y1 * h - 0.5)
            img += cover[..., None] * (colour - img)

    def _draw_rig(self, img: np.ndarray, board_deg: float) -> None:
        """The tilt rig: a stopper block at the board's hinge end, the hinge, the pull cord."""
        cam = self.camera
        stopper = self.project([0.0, 0.008, 0.008, 0.0], [0.0, 0.0, 0.016, 0.016], board_deg)
        cv2.fillConvexPoly(img, np.round(stopper * 16).astype(np.int32), (58.0, 58.0, 64.0), cv2.LINE_AA, shift=4)
        hinge = (self.hom @ np.array([self.pivot_x_m, -0.004, 1.0]))
        centre = hinge[:2] / hinge[2]
        radius = max(int(round(0.006 * cam.px_per_m)), 2)
        cv2.circle(img, (int(round(centre[0] * 16)), int(round(centre[1] * 16))), radius * 16, (90.0, 90.0, 96.0), -1, cv2.LINE_AA, shift=4)
        # The cord: from a point of the board's top edge straight up out of the frame.
        u_cord = 0.75 * cam.width / cam.px_per_m
        m = self.board_matrix(board_deg)
        attach = (m @ np.array([u_cord, 0.0, 1.0]))[:2]
        ends = np.array([[attach[0], attach[1], 1.0], [attach[0], attach[1] + 2.0, 1.0]]) @ self.hom.T
        ends = ends[:, :2] / ends[:, 2:3]
        thick = max(int(round(0.0015 * cam.px_per_m)), 1)
        cv2.line(img, tuple(int(round(v * 16)) for v in ends[0]), tuple(int(round(v * 16)) for v in ends[1]),
                 (44.0, 40.0, 36.0), thick, cv2.LINE_AA, shift=4)

    def _marker_layer(self, img: np.ndarray) -> None:
        if self.scene.marker_mm is None:
            return
        cx, cy, side = self._marker_geometry()
        card = side * 8 / 6
        bits = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), self.scene.marker_id, 6)
        card_pts = np.array([[cx - card / 2, cy - card / 2, 1], [cx + card / 2, cy + card / 2, 1],
                             [cx - card / 2, cy + card / 2, 1], [cx + card / 2, cy - card / 2, 1]]) @ self.hom.T
        px, py = card_pts[:, 0] / card_pts[:, 2], card_pts[:, 1] / card_pts[:, 2]
        h, w = img.shape[:2]
        xa, xb = max(int(px.min()) - 2, 0), min(int(px.max()) + 3, w)
        ya, yb = max(int(py.min()) - 2, 0), min(int(py.max()) + 3, h)
        if xa >= xb or ya >= yb:
            return
        ss = 6  # supersampling per axis: the card is drawn once per video
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        xs = (np.arange(xa, xb)[:, None] + offs[None, :]).ravel()[None, :]
        ys = (np.arange(ya, yb)[:, None] + offs[None, :]).ravel()[:, None]
        sx, sy = self._pixel_scene_maps(xs, ys, self.hom_inv)
        # Card coordinates: 8 x 8 cells, marker (6 x 6 incl. its black border) in cells 1..6.
        cu = (sx - (cx - card / 2)) / card * 8
        cv_ = ((cy + card / 2) - sy) / card * 8
        on_card = (cu >= 0) & (cu < 8) & (cv_ >= 0) & (cv_ < 8)
        iu = np.clip(np.floor(cu).astype(int) - 1, 0, 5)
        iv = np.clip(np.floor(cv_).astype(int) - 1, 0, 5)
        in_marker = (cu >= 1) & (cu < 7) & (cv_ >= 1) & (cv_ < 7)
        white = np.where(in_marker, bits[iv, iu] > 127, True)
        white_c = np.array(COLORS["marker_white"], dtype=np.float32)
        black_c = np.array(COLORS["marker_black"], dtype=np.float32)
        bg = np.repeat(np.repeat(img[ya:yb, xa:xb], ss, axis=0), ss, axis=1)
        sub = np.where(on_card[..., None], np.where(white[..., None], white_c, black_c), bg)
        sub = sub.reshape(yb - ya, ss, xb - xa, ss, 3).mean(axis=(1, 3))
        img[ya:yb, xa:xb] = sub.astype(np.float32)

    def background(self, board_deg: float | None = None) -> np.ndarray:
        """Float32 RGB frame without the robot (vignette not applied)."""
        deg = self.scene.incline_deg if board_deg is None else board_deg
        if deg == self.static_board_deg:
            return self.static
        if self._board_cache is None or self._board_cache[0] != deg:
            self._board_cache = (deg, self._with_board(deg))
        return self._board_cache[1]

    # ----------------------------------------------------------------- robot
    def _parts(self, pose: Pose) -> dict[str, tuple[float, float, float, float]]:
        geo = self.scene.geometry
        lc, hc = geo.casing_length_mm * _MM, geo.casing_height_mm * _MM
        lift_b = geo.anchor_lift_mm * _MM * float(np.clip(pose.back_inflation, 0, 1))
        lift_f = geo.anchor_lift_mm * _MM * float(np.clip(pose.front_inflation, 0, 1))
        ub = self.start_u_m + pose.back_x_m
        uf = self.start_u_m + lc + geo.central_rest_mm * _MM + pose.front_x_m
        return {"back": (ub, ub + lc, lift_b, lift_b + hc), "front": (uf, uf + lc, lift_f, lift_f + hc)}

    def robot_bounds(self, pose: Pose) -> tuple[float, float, float, float]:
        parts = self._parts(pose)
        geo = self.scene.geometry
        top = max(parts["back"][3], parts["front"][3]) + geo.plate_thickness_mm * _MM
        return parts["back"][0], parts["front"][1], 0.0, top

    def _tube_paths(self, pose: Pose) -> list[np.ndarray]:
        """Pixel polylines of the three air tubes, from the robot up and back out of the frame."""
        geo = self.scene.geometry
        parts = self._parts(pose)
        tp = geo.plate_thickness_mm * _MM
        ub0, ub1, _, hb_top = parts["back"]
        uf0, uf1, _, hf_top = parts["front"]
        mid_h = (parts["back"][2] + parts["front"][2]) / 2 + geo.casing_height_mm * _MM / 2 + geo.central_diameter_mm * _MM / 2
        attach_board = [((ub0 + ub1) / 2, hb_top + tp - 0.001), ((ub1 + uf0) / 2, mid_h - 0.001), ((uf0 + uf1) / 2, hf_top + tp - 0.001)]
        m = self.board_matrix(pose.board_deg)
        top_y = self._frame_top_scene_y()
        sgn = self.scene.forward_sign
        paths = []
        s = np.linspace(0, 1, 24)[:, None]
        for i, (u, h) in enumerate(attach_board):
            p0 = (m @ np.array([u, h, 1.0]))[:2]
            p2 = np.array([p0[0] - sgn * (0.05 + 0.012 * i), top_y + 0.03])
            p1 = np.array([p0[0] - sgn * 0.004, p0[1] + 0.6 * (p2[1] - p0[1])])
            pts = (1 - s) ** 2 * p0 + 2 * s * (1 - s) * p1 + s ** 2 * p2
            pp = np.column_stack([pts, np.ones(len(pts))]) @ self.hom.T
            paths.append(pp[:, :2] / pp[:, 2:3])
        return paths

    def _frame_top_scene_y(self) -> float:
        if not hasattr(self, "_top_y"):
            w, h = self.camera.width, self.camera.height
            xs = np.array([0, w / 2, w - 1, 0, w - 1], dtype=float)
            ys = np.array([0, 0, 0, h / 2, h / 2], dtype=float)
            _, sy = self._pixel_scene_maps(xs, ys, self.hom_inv)
            self._top_y = float(sy.max())
        return self._top_y

    def _robot_window(self, pose: Pose) -> tuple[int, int, int, int]:
        """Pixel window (x0, y0, x1, y1) that holds the robot, its shadow and its tubes."""
        u0, u1, h0, h1 = self.robot_bounds(pose)
        pad = 0.02
        pts = self.project([u0 - pad, u1 + pad, u1 + pad, u0 - pad], [h0 - 0.004, h0 - 0.004, h1 + pad, h1 + pad], pose.board_deg)
        tubes = np.vstack(self._tube_paths(pose))
        allp = np.vstack([pts, tubes])
        th = self.scene.geometry.tube_diameter_mm * _MM * self.camera.px_per_m * 2 + 3
        w, h = self.camera.width, self.camera.height
        x0 = int(max(math.floor(allp[:, 0].min() - th), 0))
        x1 = int(min(math.ceil(allp[:, 0].max() + th) + 1, w))
        y0 = int(max(math.floor(allp[:, 1].min() - th), 0))
        y1 = int(min(math.ceil(allp[:, 1].max() + th) + 1, h))
        return x0, y0, max(x1, x0), max(y1, y0)

    def _draw_robot(self, canvas: _Canvas, pose: Pose) -> None:
        geo = self.scene.geometry
        parts = self._parts(pose)
        ub0, ub1, hb0, hb1 = parts["back"]
        uf0, uf1, hf0, hf1 = parts["front"]
        tp = geo.plate_thickness_mm * _MM
        # Soft shadow on the wall behind (light from the front-left, above): only above the board.
        # The ramps of the shadow stay clear of the casings' outer faces (>= 3 mm away),
        # so the wall right next to those edges is uniform.
        soft = 0.0025
        du, dh = -0.006, 0.003
        win = canvas.window(ub0 + du - 3 * soft, uf1 + du + 3 * soft, 0.0, max(hb1, hf1) + tp + dh + 3 * soft, 0.002)
        if win is not None:
            rows, cols = win
            u, v, r = canvas.maps(rows, cols)
            a = 0.22 * _smoothbox(u, ub0 + du, uf1 + du, soft) * _smoothbox(v, -1.0, max(hb1, hf1) + tp + dh, soft)
            a = a * _overlap(v, r, 0.0, 10.0)
            canvas.img[rows, cols] *= (1 - a)[..., None]
        self._draw_tubes(canvas, pose)
        # Central actuator: translucent silicone cylinder, ends tucked under the casings.
        d = geo.central_diameter_mm * _MM
        axis = (hb0 + hf0) / 2 + geo.casing_height_mm * _MM / 2
        cyl = lambda t: (0.80 + 0.24 * np.abs(np.sin(np.pi * t)) ** 0.7).astype(np.float32)
        canvas.box(ub1 - 0.002, uf0 + 0.002, axis - d / 2, axis + d / 2, COLORS["silicone"], alpha=0.86, shade=cyl)
        n = geo.n_orings
        wo = geo.oring_width_mm * _MM
        for k in range(n):
            uc = ub1 + (uf0 - ub1) * (k + 1) / (n + 1)
            ring = lambda t: (0.7 + 0.6 * np.sin(np.pi * t)).astype(np.float32)
            canvas.box(uc - wo / 2, uc + wo / 2, axis - d / 2 - 0.0012, axis + d / 2 + 0.0012, COLORS["oring"], shade=ring)
        # Silicone bulging under an inflated anchor.
        for (u0, u1, lift) in ((ub0, ub1, hb0), (uf0, uf1, hf0)):
            if lift * self.camera.px_per_m > 0.05:
                c, half = (u0 + u1) / 2, 0.4 * (u1 - u0)
                canvas.box(c - half, c + half, 0.0, lift + 0.001, COLORS["silicone"])
        # Casings (uniform along u so that their edges are clean) and steel plates.
        casing_shade = lambda t: (0.90 + 0.14 * t).astype(np.float32)
        plate_shade = lambda t: (0.85 + 0.35 * t ** 4).astype(np.float32)
        lp = geo.plate_length_mm * _MM
        for (u0, u1, h0, h1) in ((ub0, ub1, hb0, hb1), (uf0, uf1, hf0, hf1)):
            canvas.box(u0, u1, h0, h1, COLORS["casing"], shade=casing_shade)
            c = (u0 + u1) / 2
            canvas.box(c - lp / 2, c + lp / 2, h1, h1 + tp, COLORS["plate"], shade=plate_shade)

    def _draw_tubes(self, canvas: _Canvas, pose: Pose) -> None:
        shift = 4
        thick = max(int(round(self.scene.geometry.tube_diameter_mm * _MM * self.camera.px_per_m)), 1)
        mask = np.zeros((canvas.h, canvas.w), np.uint8)
        for path in self._tube_paths(pose):
            pts = np.round((path - [canvas.x0, canvas.y0]) * (1 << shift)).astype(np.int32)
            cv2.polylines(mask, [pts], False, 255, thickness=thick, lineType=cv2.LINE_AA, shift=shift)
        ys, xs = np.nonzero(mask)
        if ys.size == 0:
            return
        rows, cols = slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1)
        a = (mask[rows, cols].astype(np.float32) * (0.8 / 255))[..., None]
        region = canvas.img[rows, cols]
        region += a * (np.array(COLORS["tube"], dtype=np.float32) - region)

    # ----------------------------------------------------------------- occluder
    def _hand(self, t_s: float) -> tuple[float, float, float] | None:
        """Image x of the hand's axis, its lowest y and its radius, while it crosses."""
        occ = self.config.occlusion_s
        if occ is None or not (occ[0] <= t_s <= occ[1]):
            return None
        w = self.camera.width
        radius = 0.035 * self.camera.px_per_m
        f = (t_s - occ[0]) / (occ[1] - occ[0])
        x = -radius - 10 + f * (w + 2 * radius + 20)
        y_low = self.camera.board_row * self.camera.height + 0.01 * self.camera.px_per_m
        return x, y_low, radius

    def _draw_hand(self, img: np.ndarray, hand: tuple[float, float, float], x0: int = 0, y0: int = 0) -> None:
        x, y_low, radius = hand
        soft = 3.0  # defocus: the hand is close to the lens
        h, w = img.shape[:2]
        xa, xb = max(int(x - radius - 2 * soft) - x0, 0), min(int(x + radius + 2 * soft) + 2 - x0, w)
        yb = min(int(y_low + radius + 2 * soft) + 2 - y0, h)
        if xa >= xb or yb <= 0:
            return
        xs = np.arange(xa, xb, dtype=np.float32)[None, :] + x0
        ys = np.arange(0, yb, dtype=np.float32)[:, None] + y0
        # Distance to the vertical segment from above the frame down to y_low (a capsule).
        dy = np.maximum(ys - y_low, 0)
        dist = np.sqrt((xs - x) ** 2 + dy ** 2) - radius
        a = np.clip(0.5 - dist / (2 * soft), 0, 1)
        shade = (0.75 + 0.3 * np.sqrt(np.clip(1 - ((xs - x) / radius) ** 2, 0, 1))).astype(np.float32)
        color = shade[..., None] * np.array(COLORS["hand"], dtype=np.float32)
        region = img[0:yb, xa:xb]
        region += a[..., None] * (color - region)

    def _exposure(self, t_s: float) -> float:
        """An auto-exposing camera's gain: a slow drift, and a rise while the hand darkens the view."""
        strength = self.config.auto_exposure
        if strength == 0:
            return 1.0
        phase = float(np.random.default_rng([self.config.seed, 41]).uniform(0, 2 * math.pi))
        drift = 0.6 * math.sin(2 * math.pi * t_s / 5.0 + phase)
        hand = self._hand(t_s)
        covered = 0.0
        if hand is not None:
            x, _, radius = hand
            w = self.camera.width
            covered = max(0.0, min(x + radius, w) - max(x - radius, 0.0)) / w
        return 1.0 + strength * (drift + 2.0 * covered)

    def _occluded(self, hand: tuple[float, float, float] | None, pose: Pose) -> tuple[bool, bool]:
        if hand is None:
            return False, False
        x, _, radius = hand
        parts = self._parts(pose)
        out = []
        for key in ("back", "front"):
            u0, u1, h0, h1 = parts[key]
            p = self.project([u0, u1, u1, u0], [h0, h0, h1, h1], pose.board_deg)
            out.append(bool(p[:, 0].min() - 3 < x + radius and p[:, 0].max() + 3 > x - radius))
        return out[0], out[1]

    # ----------------------------------------------------------------- frames
    def render_float(self, poses: Sequence[Pose] | Pose, *, t_s: float = 0.0, occlusion: bool = True) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """Composite the robot (averaged over sub-frame poses) into a float32 region.

        Returns the region (vignette applied, before quantisation) and its window
        ``(x0, y0, x1, y1)``.
        """
        poses = [poses] if isinstance(poses, Pose) else list(poses)
        check_all([None if poses else "need at least one pose"], context="render")
        board_deg = poses[len(poses) // 2].board_deg
        bg = self.background(board_deg)
        wins = [self._robot_window(p) for p in poses]
        hand = self._hand(t_s) if occlusion else None
        x0, y0 = min(w[0] for w in wins), min(w[1] for w in wins)
        x1, y1 = max(w[2] for w in wins), max(w[3] for w in wins)
        if hand is not None:
            x, y_low, radius = hand
            x0, x1 = min(x0, max(int(x - radius - 8), 0)), max(x1, min(int(x + radius + 9), self.camera.width))
            y0, y1 = 0, max(y1, min(int(y_low + radius + 9), self.camera.height))
            x0, x1 = min(x0, x1), max(x0, x1)
        base = bg[y0:y1, x0:x1]
        acc = None
        for pose in poses:
            fwd = self.board_to_px(pose.board_deg)
            canvas = _Canvas(base.copy(), x0, y0, np.linalg.inv(fwd), fwd, self.camera.px_per_m)
            self._draw_robot(canvas, pose)
            acc = canvas.img if acc is None else acc + canvas.img
        img = acc if len(poses) == 1 else acc / np.float32(len(poses))
        if hand is not None:
            self._draw_hand(img, hand, x0, y0)
        img *= self.vignette[y0:y1, x0:x1]
        return img, (x0, y0, x1, y1)

    def render_clean(self, pose: Pose, *, as_float: bool = False) -> np.ndarray:
        """One frame with no noise, flicker, blur or occlusion (uint8 RGB, or float32 with ``as_float``)."""
        region, (x0, y0, x1, y1) = self.render_float(pose, occlusion=False)
        if as_float:
            bg = self.background(pose.board_deg)
            out = bg * self.vignette
            out[y0:y1, x0:x1] = region
            return out
        out = self._base_u8(pose.board_deg)
        out[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
        return out

    def _base_u8(self, board_deg: float | None) -> np.ndarray:
        deg = self.scene.incline_deg if board_deg is None else board_deg
        if deg == self.static_board_deg:
            return self.static_u8.copy()
        return np.clip(self.background(deg) * self.vignette + 0.5, 0, 255).astype(np.uint8)

    def render(self, poses: Sequence[Pose] | Pose, *, t_s: float, index: int) -> tuple[np.ndarray, FrameInfo]:
        """A finished frame (uint8 RGB, shape (height, width, 3)) for frame ``index`` at ``t_s``.

        ``poses`` are the sub-frame poses over the exposure (one pose without blur).
        The result depends only on the arguments and the renderer's settings, so
        frames can be rendered in any order.
        """
        poses = [poses] if isinstance(poses, Pose) else list(poses)
        region, (x0, y0, x1, y1) = self.render_float(poses, t_s=t_s)
        mid = poses[len(poses) // 2]
        out = self._base_u8(mid.board_deg)
        out[y0:y1, x0:x1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
        cfg = self.config
        frng = np.random.default_rng([cfg.seed, 31, index])
        gain = 1.0
        if cfg.flicker > 0:
            gain = 1.0 + cfg.flicker * (0.7 * math.sin(2 * math.pi * 0.9 * t_s + 1.3) + 0.3 * float(frng.uniform(-1, 1)))
            out = cv2.convertScaleAbs(out, alpha=gain)
        if cfg.auto_exposure > 0 or tuple(cfg.white_balance) != (1.0, 1.0, 1.0):
            exposure = self._exposure(t_s)
            gains = np.array(cfg.white_balance, dtype=np.float32) * np.float32(exposure)
            out = np.clip(out.astype(np.float32) * gains + 0.5, 0, 255).astype(np.uint8)
            gain *= exposure
        if self._noise is not None:
            k, dy, dx = int(frng.integers(0, 3)), int(frng.integers(0, 16)), int(frng.integers(0, 16))
            h, w = self.camera.height, self.camera.width
            out = cv2.add(out, self._noise[k, dy:dy + h, dx:dx + w], dtype=cv2.CV_8U)
        glitch = self.glitches.get(int(index))
        if glitch == "flash":
            out = cv2.convertScaleAbs(out, alpha=1.7, beta=40.0)
        elif glitch == "object":
            # A yellow object passing in front of the back casing's upper front corner for one frame.
            geo = self.scene.geometry
            u_corner = self.start_u_m + mid.back_x_m + geo.casing_length_mm * _MM
            p = self.project([u_corner], [geo.casing_height_mm * _MM], mid.board_deg)[0]
            radius = int(round(0.45 * geo.casing_length_mm * _MM * self.camera.px_per_m))
            cv2.circle(out, (int(round(p[0])), int(round(p[1]))), max(radius, 3), tuple(int(c) for c in COLORS["casing"]), -1, cv2.LINE_AA)
        back_occ, front_occ = self._occluded(self._hand(t_s), mid)
        return out, FrameInfo(back_occ, front_occ, gain)
