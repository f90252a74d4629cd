"""Incline tests: friction coefficients from tilt and slide videos.

Three ways the paper (Ge et al. 2019, section 4) measures friction, each from footage:

tilt test (:func:`analyze_tilt`, :mod:`wormtrack.incline.tilt`)
    The robot rests on a board that is raised slowly until it slips. At the critical
    angle θ*, ``m g sin θ* = μs m g cos θ*`` (paper eqs. 10-12), so ``μs = tan θ*``.
    The board angle comes from the board's top edge in every frame (or from an angle
    log, cross-checked against the video); the slip onset from the robot's motion
    along the board.
slide test (:func:`analyze_slide`, :mod:`wormtrack.incline.slide`)
    A block released on a fixed slope slides with ``a = g (sin θ - μk cos θ)``, so
    ``μk = tan θ - a / (g cos θ)``. Without a scale (px/m) the acceleration is known in
    px/s² only; several tilts of one block then give both the scale and μk
    (:func:`fit_multi_tilt`, :mod:`wormtrack.incline.friction`).
spring scale (:func:`kinetic_from_force`)
    ``μk = F / (M g)`` from the force that keeps the robot sliding.

The board's edge, in one image or every frame, and angle logs are
:mod:`wormtrack.incline.board`. Each analysis takes its settings as a frozen config
(:class:`TiltConfig`, :class:`SlideConfig`) and returns a result object with
``to_dict()`` and ``plot()``; ``save_tilt`` / ``save_slide`` write the files.

Image convention: x right, y down. A board *image angle* is the angle of its top edge
above the image horizontal, positive when the edge rises to the right; the tilt is its
magnitude (the camera is assumed square-on to the board's plane with no roll, so the
image angle is the board's angle).

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, "An earthworm-inspired friction-controlled soft
robot capable of bidirectional locomotion", Bioinspir. Biomim. 14 036004 (2019),
eqs. (10)-(12) and section 4.
"""

from __future__ import annotations

from wormtrack.incline._common import G_M_S2
from wormtrack.incline.board import (
    BoardAngle,
    BoardLine,
    detect_board_angle,
    detect_board_line,
    load_angle_log,
    measure_board_angles,
)
from wormtrack.incline.friction import KineticResult, MultiTiltFit, fit_multi_tilt, kinetic_from_force
from wormtrack.incline.slide import (
    AccelFit,
    SlideConfig,
    SlideResult,
    analyze_slide,
    fit_constant_acceleration,
    mu_k_from_slide,
    save_slide,
)
from wormtrack.incline.tilt import (
    MIN_PLAUSIBLE_SLIP_DEG,
    SlipOnset,
    TiltConfig,
    TiltResult,
    TrialSummary,
    analyze_tilt,
    find_slip_onset,
    save_tilt,
    summarize_trials,
)

__all__ = [
    "G_M_S2",
    "MIN_PLAUSIBLE_SLIP_DEG",
    "BoardLine",
    "BoardAngle",
    "detect_board_line",
    "detect_board_angle",
    "measure_board_angles",
    "load_angle_log",
    "find_slip_onset",
    "SlipOnset",
    "TiltConfig",
    "TiltResult",
    "analyze_tilt",
    "TrialSummary",
    "summarize_trials",
    "fit_constant_acceleration",
    "AccelFit",
    "SlideConfig",
    "SlideResult",
    "analyze_slide",
    "mu_k_from_slide",
    "MultiTiltFit",
    "fit_multi_tilt",
    "KineticResult",
    "kinetic_from_force",
    "save_tilt",
    "save_slide",
]
