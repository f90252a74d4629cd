"""What the synthetic camera looks at: surfaces, robot geometry, camera and render options.

All options live in frozen dataclasses validated on construction (one
:class:`~wormtrack.errors.InputError` listing every problem). Geometry is in the
*scene plane*: the vertical plane of the robot's side, metres, X to the right and Y
up at zero camera roll, origin on the board's top edge below the image centre. The
board, the robot and the ArUco card all lie in that plane, so ``px_per_m`` is the
scale of the robot's side as well as of the marker.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from wormtrack.errors import check_all

__all__ = [
    "SurfacePreset",
    "SURFACES",
    "RobotGeometry",
    "Scene",
    "CameraConfig",
    "RenderConfig",
    "StaticProp",
    "FrontSide",
]

FrontSide = Literal["right", "left"]
_TEXTURES = ("hdpe", "benchtop", "wood", "foam", "aluminium")


@dataclass(frozen=True)
class SurfacePreset:
    """Look and friction of one test surface.

    Parameters
    ----------
    name : str
        Key in :data:`SURFACES`.
    label : str
        Human-readable name as in table 2 of the paper.
    rgb : tuple of 3 ints
        Mean colour of the board's visible face, 0-255.
    texture : str
        Procedural texture kind (one of the preset names).
    mu_s_high, mu_s_low : float
        Static friction of an inflated (silicone) and a deflated (ABS casing) anchor.
    mu_k_ratio : float
        Kinetic over static coefficient (eq. 14).
    stride_period_s : float
        Stride period of the gait on this surface (table 2: 3.0 or 3.5 s).
    paper_stride_m, paper_speed_m_s : float
        Table 2 stride length and speed, for comparison.
    front_mu_s_high, front_mu_s_low : float, optional
        The front anchor's own coefficients where they differ from the back's
        (default: the same).
    """

    name: str
    label: str
    rgb: tuple[int, int, int]
    texture: str
    mu_s_high: float
    mu_s_low: float
    mu_k_ratio: float = 0.75
    stride_period_s: float = 3.0
    paper_stride_m: float = float("nan")
    paper_speed_m_s: float = float("nan")
    front_mu_s_high: float | None = None
    front_mu_s_low: float | None = None

    def friction(self) -> dict[str, float | None]:
        """Keyword arguments for :class:`wormtrack.model.RobotParams`."""
        return {"mu_s_high": self.mu_s_high, "mu_s_low": self.mu_s_low, "mu_k_ratio": self.mu_k_ratio,
                "front_mu_s_high": self.front_mu_s_high, "front_mu_s_low": self.front_mu_s_low}

    def front_friction(self) -> tuple[float, float]:
        """Static coefficients (inflated, deflated) of the front anchor."""
        return (self.mu_s_high if self.front_mu_s_high is None else self.front_mu_s_high,
                self.mu_s_low if self.front_mu_s_low is None else self.front_mu_s_low)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# Friction values (see wormtrack.synth for the speeds they give). HDPE's are the paper's tilt
# tests: silicone 1.0 (without the steel plates), ABS casing 0.13, kinetic 0.75 x static (eq. 14).
# Nothing else was measured: the deflated casing's friction and the kinetic ratio were solved for
# with wormtrack.synth.robot.tune_surface_friction, the values nearest HDPE's that bring the
# samples' gait closest to table 2's speed while the anchors hold (slip <= 18 % of the stride as
# the schedule counts it and as the report measures it), with the silicone's grip at most its
# measured 1.0 (SAMPLE_MAX_MU: a foam casing gripping more than silicone on HDPE could not be
# dragged across the foam -> HDPE joint, and the paper blames wood's slowness on a grip reduced
# by timber dust). Wood gets the slowest such friction (0.98, kinetic = static) and stays faster
# than table 2 (it would need a grip of about 2, see benchmarks/sweep_samples.py). Foam is one
# step less (0.97): with 0.98 the foam -> HDPE sample's front anchor, on HDPE, slips 20 % of the
# stride dragging the back casing over the foam.
SURFACES: dict[str, SurfacePreset] = {
    "hdpe": SurfacePreset("hdpe", "HDPE", (226, 227, 221), "hdpe", 1.0, 0.13, 0.75, 3.0, 0.028, 0.0089),
    "benchtop": SurfacePreset("benchtop", "Benchtop", (58, 61, 66), "benchtop", 1.0, 0.75, 0.75, 3.5, 0.027, 0.0067),
    "wood": SurfacePreset("wood", "Wood", (172, 122, 74), "wood", 1.0, 0.98, 1.0, 3.0, 0.012, 0.0038),
    "foam": SurfacePreset("foam", "Foam", (112, 128, 146), "foam", 1.0, 0.97, 1.0, 3.0, 0.016, 0.0054),
    "aluminium": SurfacePreset("aluminium", "Aluminum", (178, 181, 186), "aluminium", 1.0, 0.90, 0.75, 3.5, 0.021, 0.0058),
}
"""Surface presets of table 2 (paper: Ge et al. 2019)."""


@dataclass(frozen=True)
class RobotGeometry:
    """Visible dimensions of the robot, millimetres (the paper's 35 mm actuators).

    The casing length is what a tracker may use for scale (``casing_length_mm`` of
    :class:`wormtrack.analyze.AnalysisConfig`); it is recorded in every sidecar.

    Attributes
    ----------
    casing_length_mm : float
        Outer length of each yellow casing along the travel axis (26 mm actuator + walls).
    casing_height_mm : float
        Height of a casing.
    plate_length_mm, plate_thickness_mm : float
        The end plates beside each casing.
    central_rest_mm, central_diameter_mm : float
        Rest length and diameter of the central (axial) actuator.
    oring_width_mm : float
        Width of each O-ring on the central actuator.
    n_orings : int
        O-rings on the central actuator.
    anchor_lift_mm : float
        How far an inflated anchor's silicone lifts its casing off the ground.
    tube_diameter_mm : float
        Diameter of the air tubes.
    """

    casing_length_mm: float = 32.0
    casing_height_mm: float = 41.0
    plate_length_mm: float = 30.0
    plate_thickness_mm: float = 10.0
    central_rest_mm: float = 83.0
    central_diameter_mm: float = 35.0
    oring_width_mm: float = 2.5
    n_orings: int = 3
    anchor_lift_mm: float = 1.5
    tube_diameter_mm: float = 4.0

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        check_all(
            [None if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else f"{k} must be positive, got {v!r}"
             for k, v in values.items() if k != "n_orings"]
            + [None if isinstance(self.n_orings, int) and self.n_orings >= 0 else "`n_orings` must be an int >= 0",
               None if self.plate_length_mm <= self.casing_length_mm else "`plate_length_mm` must not exceed casing_length_mm",
               None if self.central_diameter_mm < self.casing_height_mm else "`central_diameter_mm` must be below casing_height_mm"],
            context="RobotGeometry",
        )

    @property
    def length_m(self) -> float:
        """Rest length of the robot from the back casing's rear face to the front casing's front face."""
        return (2 * self.casing_length_mm + self.central_rest_mm) / 1000.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class StaticProp:
    """Something in view that never moves: a box, or a frame round the whole image.

    Acquisition must not take it for a target, however much its colour looks like one.

    Parameters
    ----------
    rgb : tuple of 3 ints
        Its colour, 0-255.
    box : (x0, y0, x1, y1)
        Its rectangle as fractions of the frame's width and height (``kind="box"``).
    kind : {"box", "frame"}
        A filled rectangle, or a border of ``width_px`` all round the image (a dark
        or coloured frame round a board filmed from above).
    width_px : float
        Width of the border (``kind="frame"``), pixels.
    """

    rgb: tuple[int, int, int]
    box: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    kind: Literal["box", "frame"] = "box"
    width_px: float = 12.0

    def __post_init__(self) -> None:
        box_ok = len(self.box) == 4 and all(_finite(v) and 0 <= v <= 1 for v in self.box)
        check_all(
            [
                None if len(self.rgb) == 3 and all(_finite(v) and 0 <= v <= 255 for v in self.rgb) else f"`rgb` must be 3 values in 0-255, got {self.rgb!r}",
                None if self.kind in ("box", "frame") else f"`kind` must be 'box' or 'frame', got {self.kind!r}",
                None if box_ok and (self.kind == "frame" or (self.box[0] < self.box[2] and self.box[1] < self.box[3]))
                else f"`box` must be (x0, y0, x1, y1) fractions with x0 < x1 and y0 < y1, got {self.box!r}",
                None if _finite(self.width_px) and self.width_px > 0 else f"`width_px` must be positive, got {self.width_px!r}",
            ],
            context="StaticProp",
        )


@dataclass(frozen=True)
class Scene:
    """The physical set-up in front of the camera.

    Parameters
    ----------
    surface : str
        Key of :data:`SURFACES` for the board (the back part of the board when
        ``surface_after`` is given).
    front_side : {"right", "left"}
        Image side the robot faces (its forward direction).
    incline_deg : float
        Static board angle, degrees; positive raises the front side (forward uphill).
    surface_after : str or None
        Second board piece, from ``transition_m`` ahead of the robot's front face at
        rest (foam -> HDPE transition).
    transition_m : float
        Distance from the front face of the robot at t = 0 to the joint, m.
    marker_mm : float or None
        Side of the ArUco marker (black square), mm; ``None`` for no marker.
    marker_id : int
        Marker id in DICT_4X4_50.
    geometry : RobotGeometry
    board_thickness_mm : float
        Visible thickness of the board's front face.
    surface_rgb : tuple of 3 ints, optional
        The board's mean colour instead of the surface preset's (its texture kind and
        friction stay): a benchtop or a wood of another hue.
    props : tuple of StaticProp
        Static objects in view, drawn in front of the wall and the board, behind the
        robot.
    """

    surface: str = "hdpe"
    front_side: FrontSide = "right"
    incline_deg: float = 0.0
    surface_after: str | None = None
    transition_m: float = 0.03
    marker_mm: float | None = 30.0
    marker_id: int = 0
    geometry: RobotGeometry = field(default_factory=RobotGeometry)
    board_thickness_mm: float = 12.0
    surface_rgb: tuple[int, int, int] | None = None
    props: tuple[StaticProp, ...] = ()

    def __post_init__(self) -> None:
        names = sorted(SURFACES)
        check_all(
            [
                None if self.surface in SURFACES else f"unknown surface {self.surface!r}; choose one of {names}",
                None if self.surface_after is None or self.surface_after in SURFACES
                else f"unknown surface_after {self.surface_after!r}; choose one of {names}",
                None if self.front_side in ("right", "left") else f"`front_side` must be 'right' or 'left', got {self.front_side!r}",
                None if _finite(self.incline_deg) and -45 <= self.incline_deg <= 45 else f"`incline_deg` must lie in [-45, 45], got {self.incline_deg!r}",
                None if _finite(self.transition_m) and self.transition_m >= 0 else "`transition_m` must be >= 0",
                None if self.marker_mm is None or (_finite(self.marker_mm) and 5 <= self.marker_mm <= 200)
                else f"`marker_mm` must lie in [5, 200] mm, got {self.marker_mm!r}",
                None if isinstance(self.marker_id, int) and 0 <= self.marker_id < 50 else f"`marker_id` must be 0-49 (DICT_4X4_50), got {self.marker_id!r}",
                None if isinstance(self.geometry, RobotGeometry) else "`geometry` must be a RobotGeometry",
                None if _finite(self.board_thickness_mm) and self.board_thickness_mm > 0 else "`board_thickness_mm` must be positive",
                None if self.surface_rgb is None or (len(self.surface_rgb) == 3 and all(_finite(v) and 0 <= v <= 255 for v in self.surface_rgb))
                else f"`surface_rgb` must be 3 values in 0-255, got {self.surface_rgb!r}",
                None if all(isinstance(p, StaticProp) for p in self.props) else "`props` must be StaticProp objects",
            ],
            context="Scene",
        )

    @property
    def forward_sign(self) -> int:
        """+1 when forward is image-right."""
        return 1 if self.front_side == "right" else -1

    def preset(self) -> SurfacePreset:
        return SURFACES[self.surface]

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        # Options at their defaults stay out: the shipped samples' sidecars keep their keys.
        if self.surface_rgb is None:
            del out["surface_rgb"]
        if not self.props:
            del out["props"]
        return out


@dataclass(frozen=True)
class CameraConfig:
    """Geometry of the camera.

    Parameters
    ----------
    size : (width, height)
        Frame size in pixels; both even (yuv420p).
    fps : float
        Frame rate, Hz.
    px_per_m : float
        Scale of the scene plane before roll and perspective, px/m.
    roll_deg : float
        Camera roll; the image content turns counter-clockwise by this angle.
    perspective_deg : float
        Yaw of the camera about the image's vertical axis: keystone along the travel
        axis (scale changes across the frame).
    pitch_deg : float
        Pitch about the image's horizontal axis.
    focal_px : float or None
        Focal length of the pinhole used for perspective; default = frame width.
    board_row : float
        Row of the board's top edge as a fraction of the height (before roll).
    """

    size: tuple[int, int] = (1280, 720)
    fps: float = 30.0
    px_per_m: float = 2500.0
    roll_deg: float = 0.0
    perspective_deg: float = 0.0
    pitch_deg: float = 0.0
    focal_px: float | None = None
    board_row: float = 0.68

    def __post_init__(self) -> None:
        size_ok = (
            isinstance(self.size, tuple) and len(self.size) == 2 and all(isinstance(v, (int, np.integer)) for v in self.size)
        )
        check_all(
            [
                None if size_ok and 64 <= self.size[0] <= 7680 and 64 <= self.size[1] <= 4320
                else f"`size` must be (width, height) integers in 64-7680 x 64-4320, got {self.size!r}",
                None if not size_ok or (self.size[0] % 2 == 0 and self.size[1] % 2 == 0)
                else f"`size` must be even in both dimensions for yuv420p video, got {self.size[0]}x{self.size[1]}",
                None if _finite(self.fps) and 0 < self.fps <= 1000 else f"`fps` must lie in (0, 1000], got {self.fps!r}",
                None if _finite(self.px_per_m) and 100 <= self.px_per_m <= 1e5 else f"`px_per_m` must lie in [100, 1e5], got {self.px_per_m!r}",
                None if _finite(self.roll_deg) and abs(self.roll_deg) <= 30 else f"`roll_deg` must lie in [-30, 30], got {self.roll_deg!r}",
                None if _finite(self.perspective_deg) and abs(self.perspective_deg) <= 30 else f"`perspective_deg` must lie in [-30, 30], got {self.perspective_deg!r}",
                None if _finite(self.pitch_deg) and abs(self.pitch_deg) <= 30 else f"`pitch_deg` must lie in [-30, 30], got {self.pitch_deg!r}",
                None if self.focal_px is None or (_finite(self.focal_px) and self.focal_px > 0) else "`focal_px` must be positive",
                None if _finite(self.board_row) and 0.3 <= self.board_row <= 0.9 else "`board_row` must lie in [0.3, 0.9]",
            ],
            context="CameraConfig",
        )

    @property
    def width(self) -> int:
        return int(self.size[0])

    @property
    def height(self) -> int:
        return int(self.size[1])

    def homography(self) -> np.ndarray:
        """3x3 map from scene-plane metres (X right, Y up) to pixel coordinates.

        Pixel (i, j) has its centre at x = i, y = j and covers [i - 0.5, i + 0.5].
        """
        w, h = self.width, self.height
        s = self.px_per_m
        base = np.array([[s, 0.0, (w - 1) / 2.0], [0.0, -s, self.board_row * h], [0.0, 0.0, 1.0]])
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        phi = math.radians(self.roll_deg)
        to_c = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
        back = np.array([[1, 0, cx], [0, 1, cy], [0, 0, 1.0]])
        # Counter-clockwise on screen with y pointing down.
        rot = np.array([[math.cos(phi), math.sin(phi), 0], [-math.sin(phi), math.cos(phi), 0], [0, 0, 1.0]])
        roll = back @ rot @ to_c
        f = self.focal_px or float(w)
        k = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        yaw, pitch = math.radians(self.perspective_deg), math.radians(self.pitch_deg)
        ry = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
        rx = np.array([[1, 0, 0], [0, math.cos(pitch), -math.sin(pitch)], [0, math.sin(pitch), math.cos(pitch)]])
        persp = k @ ry @ rx @ np.linalg.inv(k)
        hom = persp @ roll @ base
        return hom / hom[2, 2]

    @property
    def is_axis_aligned(self) -> bool:
        return self.roll_deg == 0 and self.perspective_deg == 0 and self.pitch_deg == 0

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["size"] = list(self.size)
        return out


@dataclass(frozen=True)
class RenderConfig:
    """Photometric and encoding options.

    Parameters
    ----------
    noise_sigma : float
        Standard deviation of additive Gaussian sensor noise, grey levels (0-255).
    blur : float
        Exposure as a fraction of the frame period (0 = no motion blur); frames
        average ``blur_samples`` sub-frame renders over the exposure.
    blur_samples : int
        Number of sub-frame renders when ``blur > 0``.
    flicker : float
        Relative amplitude of the frame-to-frame brightness flicker (0.02 = ±2 %).
    occlusion_s : (start, end) or None
        Time window in which an object (a hand) crosses the view in front of the robot.
    crf : int
        H.264 constant rate factor (libx264, yuv420p); 0 is lossless luma.
    preset : str
        libx264 preset.
    seed : int
        Seed of every random choice (textures, noise, flicker).
    white_balance : (r, g, b)
        Gains of the three channels applied to every frame: ``(1.15, 1.0, 0.75)`` is a
        warm (tungsten-like) light on a camera balanced for daylight.
    auto_exposure : float
        Strength of a camera's automatic exposure: a slow drift of the global gain
        (± this fraction) and a reaction to the hand, which darkens the view as it
        crosses (the gain rises by up to this fraction). 0 = fixed exposure.
    """

    noise_sigma: float = 0.0
    blur: float = 0.0
    blur_samples: int = 5
    flicker: float = 0.0
    occlusion_s: tuple[float, float] | None = None
    crf: int = 18
    preset: str = "medium"
    seed: int = 0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    auto_exposure: float = 0.0

    def __post_init__(self) -> None:
        occ = self.occlusion_s
        occ_ok = occ is None or (
            isinstance(occ, tuple) and len(occ) == 2 and all(_finite(v) for v in occ) and 0 <= occ[0] < occ[1]
        )
        check_all(
            [
                None if _finite(self.noise_sigma) and 0 <= self.noise_sigma <= 50 else f"`noise_sigma` must lie in [0, 50], got {self.noise_sigma!r}",
                None if _finite(self.blur) and 0 <= self.blur <= 1 else f"blur (exposure fraction) must lie in [0, 1], got {self.blur!r}",
                None if isinstance(self.blur_samples, int) and 2 <= self.blur_samples <= 64 else f"`blur_samples` must be an int in [2, 64], got {self.blur_samples!r}",
                None if _finite(self.flicker) and 0 <= self.flicker <= 0.5 else f"`flicker` must lie in [0, 0.5], got {self.flicker!r}",
                None if occ_ok else f"`occlusion_s` must be (start, end) with 0 <= start < end, got {occ!r}",
                None if isinstance(self.crf, int) and 0 <= self.crf <= 51 else f"`crf` must be an int in [0, 51], got {self.crf!r}",
                None if self.preset in _X264_PRESETS else f"`preset` must be one of {list(_X264_PRESETS)}, got {self.preset!r}",
                None if isinstance(self.seed, int) and self.seed >= 0 else f"`seed` must be an int >= 0, got {self.seed!r}",
                None if len(self.white_balance) == 3 and all(_finite(v) and 0.2 <= v <= 3 for v in self.white_balance)
                else f"`white_balance` must be 3 gains in [0.2, 3], got {self.white_balance!r}",
                None if _finite(self.auto_exposure) and 0 <= self.auto_exposure <= 0.5 else f"`auto_exposure` must lie in [0, 0.5], got {self.auto_exposure!r}",
            ],
            context="RenderConfig",
        )

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["occlusion_s"] = None if self.occlusion_s is None else list(self.occlusion_s)
        # Options at their defaults stay out: the shipped samples' sidecars keep their keys.
        if tuple(self.white_balance) == (1.0, 1.0, 1.0):
            del out["white_balance"]
        else:
            out["white_balance"] = list(self.white_balance)
        if self.auto_exposure == 0:
            del out["auto_exposure"]
        return out


_X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)
