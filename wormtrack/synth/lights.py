"""Light that changes during a render: the ``light_field`` of :func:`wormtrack.synth.crawlers.render_crawler`.

Each maker returns a function ``field(k, (width, height))`` giving frame ``k``'s gain, a
number or an array that broadcasts to the frame's ``(height, width, 3)`` BGR: a light
that flickers from frame to frame, a white balance that drifts to a colour cast, a
shadow that passes over part of the scene. The colour trackers were not tuned on any of
them (:mod:`wormtrack.lighting` measures the light on the background).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wormtrack.errors import check_all

__all__ = ["flicker", "colour_cast", "passing_shadow"]

LightField = Callable[[int, tuple[int, int]], np.ndarray]


def flicker(amplitude: float = 0.15, *, seed: int = 0) -> LightField:
    """A light whose brightness jumps at random from frame to frame.

    Parameters
    ----------
    amplitude : float
        Largest relative change: each frame's gain is uniform in 1 +- ``amplitude``.
    seed : int
        Seed of the frames' gains (frame ``k`` draws from ``(seed, k)``).
    """
    check_all([None if 0 <= amplitude < 1 else f"`amplitude` must be in [0, 1), not {amplitude}"], context="flicker")

    def field(k: int, size: tuple[int, int]) -> np.ndarray:
        return np.float32(1.0 + np.random.default_rng((seed, k)).uniform(-amplitude, amplitude))

    return field


def colour_cast(end_bgr: tuple[float, float, float] = (1.3, 1.0, 0.75), n_frames: int = 150) -> LightField:
    """A white balance that drifts linearly from neutral to a cast, then stays.

    Parameters
    ----------
    end_bgr : (float, float, float)
        The channels' gains once drifted (default: bluer, less red: a cool cast).
    n_frames : int
        Frames the drift takes.
    """
    check_all([
        None if len(end_bgr) == 3 and min(end_bgr) > 0 else "`end_bgr` must be three gains > 0",
        None if n_frames >= 1 else f"`n_frames` must be >= 1, not {n_frames}",
    ], context="colour_cast")
    end = np.asarray(end_bgr, np.float32)

    def field(k: int, size: tuple[int, int]) -> np.ndarray:
        share = np.float32(min(1.0, k / n_frames))
        return 1.0 + (end - 1.0) * share

    return field


def passing_shadow(depth: float = 0.5, width_frac: float = 0.35, edge_px: float = 20.0,
                   n_frames: int = 150) -> LightField:
    """A vertical band of shadow that crosses the frame from left to right.

    Parameters
    ----------
    depth : float
        The light left in the shadow's core (0.5: half the light).
    width_frac : float
        The band's width as a share of the frame's width.
    edge_px : float
        Width (pixels, a logistic's scale) of the shadow's soft edges.
    n_frames : int
        Frames the band takes to cross from beyond the left edge to beyond the right.
    """
    check_all([
        None if 0 < depth <= 1 else f"`depth` must be in (0, 1], not {depth}",
        None if 0 < width_frac < 1 else f"`width_frac` must be in (0, 1), not {width_frac}",
        None if edge_px > 0 else f"`edge_px` must be > 0, not {edge_px}",
        None if n_frames >= 1 else f"`n_frames` must be >= 1, not {n_frames}",
    ], context="passing_shadow")

    def field(k: int, size: tuple[int, int]) -> np.ndarray:
        width, _ = size
        half = 0.5 * width_frac * width
        centre = -half + (width + 2 * half) * min(1.0, k / n_frames)
        x = np.arange(width, dtype=float)
        # 1 in the band's core, 0 outside, a logistic across each edge (clipped: exp overflows past ~700).
        inside = 1.0 / (1.0 + np.exp(np.clip((np.abs(x - centre) - half) / edge_px, -50.0, 50.0)))
        gain = 1.0 - (1.0 - depth) * inside
        return gain[None, :, None].astype(np.float32)

    return field
