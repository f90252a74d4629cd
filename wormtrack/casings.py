"""The robot's two casings seen along the travel axis: what the analysis measures on them.

- which frames each casing looks like itself in (:func:`_quality`: its length along
  the axis near the expected one, motion blur allowed for);
- the travel axis checked against the direction the casings move in
  (:func:`_check_travel_axis`);
- the perspective their constant length shows: along the axis
  (:func:`_correct_perspective`, a 1-D projective map fitted to both casings' lengths,
  applied when they behave as two rigid bodies of one length), or, with an oblique
  marker, as the trend that refines the marker's homography (:func:`_refine_marker`);
- their length on the calibrated plane (:func:`_measured_length_mm`).

Used by :func:`wormtrack.analyze.analyze_video`; ``per`` is, per casing (``"back"``,
``"front"``), the dict of per-frame arrays :func:`_measure_casings` makes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pandas as pd

from wormtrack.calibrate import Calibration
from wormtrack.errors import InputError
from wormtrack.plane import marker_scale_along, refine_marker_with_lengths
from wormtrack.travel_axis import LinePerspective, fit_line_perspective

__all__: list[str] = []


def _edge_speed(rear: np.ndarray, front: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Per frame, the slower of the two edges' speeds along the axis, px/frame (central
    differences over the seen neighbours; 0 where no neighbour was seen)."""
    speeds = []
    for edge in (rear, front):
        e = np.where(ok, edge, np.nan)
        steps = np.vstack([np.abs(e - np.r_[np.nan, e[:-1]]), np.abs(np.r_[e[1:], np.nan] - e)])
        seen = np.isfinite(steps)
        total = np.where(seen, steps, 0.0).sum(axis=0)
        count = seen.sum(axis=0)
        speeds.append(np.divide(total, count, out=np.zeros(e.shape), where=count > 0))
    return np.minimum(*speeds)


def _reference_length(length: np.ndarray, centre: np.ndarray, good: np.ndarray, limit: float) -> np.ndarray:
    """The casing's expected length in each frame: a robust straight line in its position.

    Under perspective a casing looks longer at one side of the frame than at the other
    (±4 % across the hard sample): a single median would call the far ends deviant.
    """
    use = good & np.isfinite(centre)
    l_med = float(np.median(length[use]))
    reference = np.full(length.shape, l_med)
    for _ in range(3):
        with np.errstate(invalid="ignore"):
            inlier = use & (np.abs(length / reference - 1.0) <= min(limit, 0.05))
        if inlier.sum() < 10 or np.ptp(centre[inlier]) < 0.5 * l_med:
            break
        slope, intercept = np.polyfit(centre[inlier], length[inlier], 1)
        reference = np.where(np.isfinite(centre), intercept + slope * centre, l_med)
    return reference


def _quality(
    length: np.ndarray,
    ok: np.ndarray,
    limit: float,
    *,
    rear: np.ndarray | None = None,
    front: np.ndarray | None = None,
    guard: float = 0.02,
) -> np.ndarray:
    """Frames in which the casing looks like itself: its length along the axis near the expected one.

    The expected length follows the casing's position (perspective, see
    :func:`_reference_length`). Motion blur shortens a fast casing's soft mask by up to
    the distance it moves in a frame (the smear beyond the mask's margin is lost, at
    both ends alike, so its centre stays right): a shortfall no larger than the slower
    edge's speed (px/frame) is not counted. A hand or a frame edge that cuts the casing
    leaves its other edge still, so it gets no such allowance. Next to a frame where it
    was lost, a casing is usually half covered by whatever hid it: there the length must
    be within ``guard`` of the expected one (two frames deep).
    """
    good = ok & np.isfinite(length)
    if good.sum() < 3:
        return good
    if rear is not None and front is not None:
        centre = 0.5 * (rear + front)
        reference = _reference_length(length, centre, good, limit)
        allowance = _edge_speed(rear, front, good)
    else:
        reference = np.full(length.shape, float(np.median(length[good])))
        allowance = np.zeros(length.shape)
    with np.errstate(invalid="ignore"):
        shortfall = np.clip(reference - length - allowance, 0.0, None)
        excess = np.clip(length - reference, 0.0, None)
        deviation = np.maximum(shortfall, excess) / reference
    good &= deviation <= limit
    for _ in range(2):
        lost = ~good
        beside = np.zeros_like(lost)
        beside[1:] |= lost[:-1]
        beside[:-1] |= lost[1:]
        good &= ~(beside & (deviation > guard))
    return good


def _measure_casings(
    tracks: pd.DataFrame, axis: np.ndarray, front_side: str, *, edge: str, max_length_change: float
) -> tuple[np.ndarray, np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """Frames, times and, per casing, its quality-checked reference point, edges and length along ``axis``."""
    # Targets are numbered by image x when first seen together.
    wide = {}
    for target, rows in tracks.groupby("target"):
        wide[int(target)] = rows.set_index("frame").sort_index()
    left_id, right_id = 0, 1
    if wide[0]["x_px"].dropna().median() > wide[1]["x_px"].dropna().median():
        left_id, right_id = 1, 0
    ids = {"back": left_id, "front": right_id} if front_side == "right" else {"back": right_id, "front": left_id}
    frames = wide[0].index.to_numpy()
    t_s = wide[0]["t_s"].to_numpy()
    per: dict[str, dict[str, np.ndarray]] = {}
    for which, target in ids.items():
        rows = wide[target]
        ok = rows["ok"].to_numpy().astype(bool)
        lo, hi = rows["lo_px"].to_numpy(), rows["hi_px"].to_numpy()
        length = hi - lo
        good = _quality(length, ok, max_length_change, rear=lo, front=hi)
        cx, cy = rows["x_px"].to_numpy(), rows["y_px"].to_numpy()
        s_c = cx * axis[0] + cy * axis[1]
        if edge == "centroid":
            s_ref = s_c
        else:
            leftward = axis[0] < 0  # the axis points back -> front; "left" is the image's
            pick = {"centre": 0.5 * (lo + hi), "rear": lo, "front": hi,
                    "left": hi if leftward else lo, "right": lo if leftward else hi}
            s_ref = pick[edge]
        px = np.where(good, cx + (s_ref - s_c) * axis[0], np.nan)
        py = np.where(good, cy + (s_ref - s_c) * axis[1], np.nan)
        per[which] = {"ok": good, "x_px": px, "y_px": py, "length_px": np.where(good, length, np.nan), "seen": ok,
                      "rear_px": np.where(good, lo, np.nan), "front_px": np.where(good, hi, np.nan),
                      "centroid_x_px": np.where(ok, cx, np.nan), "centroid_y_px": np.where(ok, cy, np.nan),
                      "speed_px": _edge_speed(lo, hi, good)}
    return frames, t_s, per


AXIS_TOLERANCE_DEG = 5.0
"""Largest angle between the travel axis from the casings' placement and their motion
accepted without re-measuring (a few degrees: the robot's casings sit on its line of
motion; the rolled and yawed renders agree within 1 degree)."""


def _motion_direction(per: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    """The principal direction of the casings' displacements over the clip, and how well it is determined.

    Each casing's positions are taken relative to its own median, so that where the two
    casings sit relative to each other plays no part: only how they move.
    """
    moves = []
    for d in per.values():
        xy = np.column_stack([d["centroid_x_px"], d["centroid_y_px"]])
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) >= 3:
            moves.append(xy - np.median(xy, axis=0))
    record: dict[str, Any] = {"motion_direction": None, "motion_angle_deg": None, "motion_span_px": 0.0,
                              "motion_angle_uncertainty_deg": None, "motion_well_determined": False}
    if not moves:
        return record
    steps = np.vstack(moves)
    centred = steps - steps.mean(axis=0)
    if float(np.abs(centred).max()) < 1e-9:
        return record
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    n = len(centred)
    along, across = (float(v) / math.sqrt(n) for v in singular)
    direction = vt[0]
    projected = centred @ direction
    span = float(np.percentile(projected, 95) - np.percentile(projected, 5))
    # Standard error of the direction of a line through n points with this scatter.
    uncertainty = math.degrees(across / max(along, 1e-12) / math.sqrt(n))
    record.update(
        motion_direction=[float(v) for v in direction],
        motion_angle_deg=math.degrees(math.atan2(-direction[1], direction[0])),
        motion_span_px=span,
        motion_angle_uncertainty_deg=uncertainty,
        # Moved at least ten pixels, along a line rather than in a blob.
        motion_well_determined=bool(span >= 10.0 and across <= 0.5 * along),
    )
    return record


def _check_travel_axis(per: dict[str, dict[str, np.ndarray]], axis: np.ndarray, front_side: str) -> dict[str, Any]:
    """Compare the travel axis ``axis`` with the direction the casings move in.

    Returns a record with both directions, their angle (``disagreement_deg``, the angle
    between the two lines) and ``disagrees``: the motion is well determined and the
    lines differ by more than :data:`AXIS_TOLERANCE_DEG` (or three standard errors of
    the motion's direction). The motion direction is signed to point forward: towards
    the front casing, or towards the front side when the casings lie across it.
    """
    record = _motion_direction(per)
    record["acquisition_direction"] = [float(v) for v in axis]
    record["acquisition_angle_deg"] = math.degrees(math.atan2(-axis[1], axis[0]))
    record["disagreement_deg"] = None
    record["disagrees"] = False
    if record["motion_direction"] is None:
        return record
    direction = np.asarray(record["motion_direction"])
    cosine = abs(float(direction @ axis))
    disagreement = math.degrees(math.acos(min(1.0, cosine)))
    record["disagreement_deg"] = disagreement
    offsets = [np.nanmedian(np.column_stack([d["centroid_x_px"], d["centroid_y_px"]]), axis=0) for d in (per["back"], per["front"])]
    toward = offsets[1] - offsets[0]
    if not np.isfinite(toward).all() or abs(float(toward @ direction)) < 0.5 * float(np.hypot(*toward)):
        toward = np.array([1.0, 0.0]) if front_side == "right" else np.array([-1.0, 0.0])
    if float(direction @ toward) < 0:
        direction = -direction
    record["motion_direction"] = [float(v) for v in direction]
    record["motion_angle_deg"] = math.degrees(math.atan2(-direction[1], direction[0]))
    tolerance = max(AXIS_TOLERANCE_DEG, 3.0 * record["motion_angle_uncertainty_deg"])
    record["disagrees"] = bool(record["motion_well_determined"] and disagreement > tolerance)
    return record


def _still_edges(d: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A casing's rear and front edges in the frames where it is seen and still
    (a casing moving more than a pixel per frame is shortened by motion blur)."""
    still = d["ok"] & (d["speed_px"] < 1.0)
    return d["rear_px"][still], d["front_px"][still]


def _fit_perspective(per: dict[str, dict[str, np.ndarray]], axis: np.ndarray, s0_px: float) -> tuple[LinePerspective | None, str | None]:
    """The perspective along the travel axis from both casings' lengths (frames where they stand still)."""
    rear, front, group = [], [], []
    for i, which in enumerate(("back", "front")):
        r, f = _still_edges(per[which])
        rear.append(r)
        front.append(f)
        group.append(np.full(len(r), i))
    rear_all, front_all = np.concatenate(rear), np.concatenate(front)
    try:
        return fit_line_perspective(rear_all, front_all, group=np.concatenate(group), axis=axis, s0_px=s0_px,
                                    min_samples=20), None
    except InputError as error:
        return None, str(error)


RIGID_RESIDUAL_FLOOR_PX = 0.25
"""Spread of the casings' lengths about the perspective model always accepted: the
edge biases of a few hundredths to tenths of a pixel that depend on what lies beside
a casing (0.01-0.08 px on the shipped renders, noisy and blurred ones included)."""

RIGID_RESIDUAL_NOISE_FACTOR = 4.0
"""Above the floor, the spread may reach this many times the frame-to-frame noise of
the lengths (a body that changes shape gives tens of times more)."""

MAX_CASING_MISMATCH = 0.02
"""Largest relative difference between the two casings' lengths at the same scale for
a correction to be applied: the casings are identical, so half of it is the
uncertainty of a scale taken from their length (1 %); 0.1 % on the perspective
renders, 7-300 % where the "casings" are parts of another robot or of a damaged video."""


def _perspective_checks(per: dict[str, dict[str, np.ndarray]], fit: LinePerspective) -> dict[str, Any]:
    """Whether the casings behave as two rigid bodies of one constant length seen in perspective.

    Tests, each recorded with its figures: the lengths' spread about the fitted model
    is at the level of their frame-to-frame noise (``rigid``: a body that changes shape
    or length over time leaves residuals far beyond it); the two casings have the same
    length at the same scale (``same_length``); each casing on its own gives the same
    perspective (``consistent``: a change of length of one casing that follows its
    position passes for perspective only in that one); and the change of scale is known
    to better than a fifth of itself (``well_determined``).
    """
    noises = []
    for d in per.values():
        r, f = _still_edges(d)
        steps = np.diff(f - r)
        steps = steps[np.isfinite(steps)]
        if steps.size >= 3:
            noises.append(1.4826 * float(np.median(np.abs(steps - np.median(steps)))) / math.sqrt(2))
    noise = float(np.median(noises)) if noises else float("nan")
    residual_limit = max(RIGID_RESIDUAL_FLOOR_PX, RIGID_RESIDUAL_NOISE_FACTOR * noise) if math.isfinite(noise) else RIGID_RESIDUAL_FLOOR_PX
    k_back, k_front = fit.group_lengths_px if len(fit.group_lengths_px) == 2 else (fit.length_px, fit.length_px)
    mismatch = abs(k_back - k_front) / (0.5 * (k_back + k_front)) if k_back + k_front > 0 else float("inf")
    own = {}
    for which in ("back", "front"):
        r, f = _still_edges(per[which])
        try:
            alone = fit_line_perspective(r, f, axis=fit.axis, s0_px=fit.s0_px, min_samples=20)
        except InputError:
            continue
        own[which] = (alone.c_per_px, alone.c_std_per_px)
    lo, hi = (v - fit.s0_px for v in fit.span_px)
    if len(own) == 2:
        (c_b, u_b), (c_f, u_f) = own["back"], own["front"]
        # Edge biases make the two casings' c differ by more than their standard errors
        # on renders without perspective: a difference that changes the scale by less
        # than a correction worth applying (0.5 %) is no contradiction.
        insignificant = 5e-3 / (2.0 * max(hi - lo, 1.0))
        c_tolerance = 5.0 * math.hypot(u_b, u_f) + 0.1 * abs(fit.c_per_px) + insignificant
        consistent = bool(abs(c_b - c_f) <= c_tolerance)
    else:
        c_b = c_f = c_tolerance = float("nan")
        consistent = True  # one casing alone cannot contradict itself
    # d(change)/dc of ((1 + c hi) / (1 + c lo))^2 - 1, for the change's standard error.
    ratio = (1.0 + fit.c_per_px * hi) / (1.0 + fit.c_per_px * lo)
    change_std = abs(2.0 * ratio * (hi - lo) / (1.0 + fit.c_per_px * lo) ** 2) * fit.c_std_per_px
    change = fit.scale_change()
    relative_std = change_std / abs(change) if change else float("inf")
    checks = {
        "length_noise_px": noise,
        "residual_px": fit.residual_px,
        "residual_limit_px": residual_limit,
        "rigid": bool(fit.residual_px <= residual_limit),
        "casing_mismatch": mismatch,
        "casing_mismatch_limit": MAX_CASING_MISMATCH,
        "same_length": bool(mismatch <= MAX_CASING_MISMATCH),
        "c_back_per_px": c_b,
        "c_front_per_px": c_f,
        "c_tolerance_per_px": c_tolerance,
        "consistent": consistent,
        "scale_change": change,
        "scale_change_std": change_std,
        "well_determined": bool(math.isfinite(relative_std) and relative_std <= 0.2),
    }
    failed = []
    if not checks["rigid"]:
        failed.append(f"the casings' lengths scatter by {fit.residual_px:.2f} px about the perspective model, beyond "
                      f"{residual_limit:.2f} px (their noise is {noise:.3f} px): not two rigid bodies of constant length")
    if not checks["same_length"]:
        failed.append(f"the two casings measure {k_back:.1f} and {k_front:.1f} px at the same scale "
                      f"({100 * mismatch:.1f} % apart, more than {100 * MAX_CASING_MISMATCH:.0f} %)")
    if not consistent:
        failed.append(f"each casing alone gives a different perspective (c = {c_b:.3g} and {c_f:.3g} /px)")
    if not checks["well_determined"]:
        failed.append(f"the change of scale ({100 * change:.2f} %) is uncertain by {100 * change_std:.2f} %")
    checks["failed"] = failed
    return checks


def _correct_perspective(
    base: Calibration,
    source: str,
    mode: str,
    per: dict[str, dict[str, np.ndarray]],
    axis: np.ndarray,
    aspect: float,
    length_mm: float | None,
) -> tuple[Calibration, str, dict[str, Any]]:
    """The calibration to use once the casings' perspective fit is known; its source; a record.

    With a significant perspective (or ``perspective="on"``) ``base`` is replaced by a
    line calibration whose scale comes from the casing length, else the marker's
    sides, else ``base``'s px/m. Without one, a marker calibration is still replaced:
    by the uniform scale of its sides (its own homography extrapolates errors of a few
    hundredths of a pixel at its corners into 0.2-1.5 mm at the robot, measured on
    the shipped samples), turned to the marker's axes.
    """
    record: dict[str, Any] = {"mode": mode, "applied": False}
    if mode == "off":
        return base, source, record
    # The reference point: the mean tracked position, on the line of motion.
    points = np.vstack([np.column_stack([per[w]["x_px"], per[w]["y_px"]]) for w in ("back", "front")])
    origin = points[np.isfinite(points).all(axis=1)].mean(axis=0)
    fit, problem = _fit_perspective(per, axis, float(origin @ axis))
    if fit is None:
        record["reason"] = problem
        return base, source, record
    record["fit"] = fit.to_dict()
    record["significant"] = fit.is_significant()
    checks = _perspective_checks(per, fit)
    record["checks"] = checks
    trusted = not checks["failed"]
    apply = mode == "on" or (record["significant"] and trusted)
    if not record["significant"]:
        record["reason"] = "no significant change of scale along the travel axis"
        if not (checks["rigid"] and checks["same_length"]):
            record["reason"] += "; nor could one be trusted: " + "; ".join(
                f for f in checks["failed"] if "uncertain" not in f and "different perspective" not in f)
    elif not trusted:
        # A correction the data contradict is no correction: keep the scale given.
        record["reason"] = "; ".join(checks["failed"])
        verdict = "applied anyway (perspective='on')" if apply else f"not applied, the {source} is kept"
        record["warning"] = (f"perspective correction of {100 * fit.scale_change():+.1f} % across the view {verdict}: "
                             + record["reason"])
    else:
        record["reason"] = (f"the scale changes by {100 * fit.scale_change():+.2f} ± {100 * checks['scale_change_std']:.2f} % "
                            "across the tracked span and the casings behave as rigid bodies of one length")
    if mode == "on" and "warning" not in record:
        record["reason"] = "perspective='on': " + record["reason"]
    if not apply:
        if base.method != "marker":
            return base, source, record
        fit = dataclasses.replace(fit, c_per_px=0.0)
    record["reference_px"] = [float(v) for v in origin]
    record["base"] = base.to_dict()
    if apply and length_mm is not None:
        calibration = Calibration.from_line(fit, origin, length_m=length_mm / 1000.0, pixel_aspect=aspect,
                                            scale_source="casing length")
        new_source = f"perspective from the casings, scale from the casing length ({source})"
        k_back, k_front = fit.group_lengths_px
        if abs(k_back / k_front - 1.0) > 0.005 and "warning" not in record:
            # The two casings are the same length: one of them is measured off by
            # what lies beside it, and the scale (their mean) by half the difference.
            record["warning"] = (
                f"the two casings measure {k_back:.2f} and {k_front:.2f} px at the same scale "
                f"({100 * abs(k_back / k_front - 1.0):.1f} % apart): the scale from the casing length is uncertain "
                f"by about {50 * abs(k_back / k_front - 1.0):.1f} %"
            )
    elif base.method == "marker":
        # The marker's sides seen through the casings' perspective give the scale;
        # its top edge gives the metric x axis (a level marker keeps its meaning).
        unit = Calibration.from_line(fit, origin, px_per_m=1.0, pixel_aspect=aspect)
        corners = np.asarray(base.details["corners_px"], float)
        x_m, y_m = unit.to_metres(corners[:, 0], corners[:, 1])
        # The scale along the travel axis (an oblique marker's sides differ).
        along = marker_scale_along(np.column_stack([x_m, y_m]), base.details["side_m"], np.diag([aspect, 1.0]) @ axis)
        top = np.array([x_m[1] - x_m[0], y_m[1] - y_m[0]])
        calibration = Calibration.from_line(fit, origin, px_per_m=along, pixel_aspect=aspect,
                                            angle_rad=math.atan2(top[1], top[0]), scale_source="marker sides")
        new_source = (f"perspective from the casings, scale from the marker's sides ({source})" if apply
                      else f"uniform scale from the marker's sides ({source})")
    else:
        # A uniform scale is taken to hold at the casings' mean position.
        calibration = Calibration.from_line(fit, origin, px_per_m=base.px_per_m, pixel_aspect=aspect,
                                            scale_source="px_per_m at the reference point")
        new_source = f"perspective from the casings, scale from the {source} at their mean position"
    record["applied"] = bool(apply)
    return calibration, new_source, record


def _refine_marker(calibration: Calibration, per: dict[str, dict[str, np.ndarray]], axis: np.ndarray,
                   perspective: dict[str, Any]) -> tuple[Calibration, dict[str, Any]]:
    """A marker calibration refined by the trend of the casings' lengths along their path
    (:func:`wormtrack.plane.refine_marker_with_lengths`), and ``perspective`` with the record."""
    segments = []
    for d in per.values():
        still = d["ok"] & (d["speed_px"] < 1.0)
        across = np.column_stack([d["x_px"][still], d["y_px"][still]])
        centre = 0.5 * (d["rear_px"][still] + d["front_px"][still])
        ends = [across + (d[k][still] - centre)[:, None] * axis[None, :] for k in ("rear_px", "front_px")]
        segments.append(tuple(ends))
    spread = calibration.details.get("corner_noise_px", calibration.details.get("corner_spread_px"))
    corner_noise = max(spread if spread is not None and math.isfinite(spread) else 0.0, 0.05)
    details = calibration.details
    homography, record = refine_marker_with_lengths(calibration.homography, details["corners_px"], details["side_m"],
                                                    segments, corner_noise_px=corner_noise)
    if record["applied"]:
        calibration = dataclasses.replace(calibration, homography=homography, details={**details, "refined_with_lengths": True})
    return calibration, {**perspective, "refined": record}


def _models_perspective(calibration: Calibration) -> bool:
    """Whether a plane calibration's homography carries measured perspective (a board; a marker beyond its noise)."""
    return calibration.method == "board" or (calibration.method == "marker" and bool(calibration.details.get("perspective_significant")))


def _undistort_tracks(tracks: pd.DataFrame, camera, axis: np.ndarray) -> pd.DataFrame:
    """The tracks as an ideal pinhole camera would have seen them: centroids and both edges undistorted."""
    out = tracks.copy()
    x, y = tracks["x_px"].to_numpy(float), tracks["y_px"].to_numpy(float)
    s_c = x * axis[0] + y * axis[1]
    ux, uy = camera.undistort_points(x, y)
    out["x_px"], out["y_px"] = ux, uy
    for column in ("lo_px", "hi_px"):
        if column in tracks:
            offset = tracks[column].to_numpy(float) - s_c
            ex, ey = camera.undistort_points(x + offset * axis[0], y + offset * axis[1])
            out[column] = ex * axis[0] + ey * axis[1]
    return out


def _measured_length_mm(calibration: Calibration, per: dict[str, dict[str, np.ndarray]], axis: np.ndarray) -> float | None:
    """Median casing length on the surface: both edges of each seen casing mapped to metres."""
    lengths = []
    for d in per.values():
        still = d["ok"] & (d["speed_px"] < 1.0)
        if not still.any():
            continue
        across = np.column_stack([d["x_px"][still], d["y_px"][still]])
        centre = 0.5 * (d["rear_px"][still] + d["front_px"][still])
        ends = [across + (d[k][still] - centre)[:, None] * axis[None, :] for k in ("rear_px", "front_px")]
        (xr, yr), (xf, yf) = (calibration.to_metres(e[:, 0], e[:, 1]) for e in ends)
        lengths.append(np.hypot(xf - xr, yf - yr))
    if not lengths:
        return None
    return float(np.median(np.concatenate(lengths))) * 1000.0
