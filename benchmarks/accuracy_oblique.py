"""Accuracy of ``analyze --marker-mm`` on oblique renders: a marker lying on the board.

Each case renders the crawl on a board plane seen by a pinhole camera (tilted off the
board's normal by ``tilt``, rolled by ``roll``, yawed by ``yaw``) with an ArUco marker of
``mm`` millimetres lying on the board (``tests/planar_scene.py``), with its own defocus,
sensor noise, H.264 quality, marker place and seed, then analyses it with only the
marker's size given, as a user would (``wormtrack analyze VIDEO --marker-mm MM``):

- ``corner_px``: rms distance of the marker's corners (before any refinement) from
  their true image positions;
- ``rmse_back_mm`` / ``rmse_front_mm``: displacement RMSE of each casing (target
  <= 0.3 mm, aim 0.2);
- ``stride_error``: the largest relative error of a stride length (target 2 %);
- ``refined``: whether the casings' constant length refined the marker's homography.

    python benchmarks/accuracy_oblique.py [--only NAME ...] [--cache DIR] [--json FILE]

``--cache DIR`` keeps the renders (and their truth) between runs, so that two versions
of the analysis can be compared on the same videos (run once with each on the path).
Accuracy only, no timing: the figures are the same on any machine.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from rendered_cases import run_cases

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT / "tests"))

SIZE = (480, 360)

# name: camera pose, then the scene and the picture's quality.
CASES: dict[str, dict] = {
    "test-oblique": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=50.0, roll_deg=8.0, yaw_deg=10.0), mm=40.0,
                         board=(7, 3, 0.02)),
    "test-pose2": dict(pose=dict(f_px=560.0, distance_m=0.45, tilt_deg=40.0, roll_deg=-6.0, yaw_deg=-8.0), mm=40.0,
                       marker_at=(0.16, 0.05), seed=11),
    "t35-r4-30mm-soft": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=35.0, roll_deg=4.0, yaw_deg=6.0), mm=30.0,
                             defocus_px=1.0, noise=3.0, crf=23, seed=4),
    "t20-r0-40mm-crf28": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=20.0, roll_deg=0.0, yaw_deg=0.0), mm=40.0,
                              defocus_px=0.6, crf=28, seed=5),
    "t10-r2-60mm-noisy": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=10.0, roll_deg=2.0, yaw_deg=3.0), mm=60.0,
                              noise=2.5, seed=6),
    "t30-r8-40mm-blur": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=30.0, roll_deg=8.0, yaw_deg=-10.0), mm=40.0,
                             defocus_px=1.2, crf=26, seed=7),
    "t45-r-3-30mm-far": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=45.0, roll_deg=-3.0, yaw_deg=12.0), mm=30.0,
                             marker_at=(0.2, -0.09), seed=8),
    "t25-r6-60mm-crf30": dict(pose=dict(f_px=520.0, distance_m=0.42, tilt_deg=25.0, roll_deg=6.0, yaw_deg=0.0), mm=60.0,
                              noise=2.0, crf=30, seed=9),
    "t15-r5-40mm-640": dict(pose=dict(f_px=700.0, distance_m=0.42, tilt_deg=15.0, roll_deg=5.0, yaw_deg=-5.0), mm=40.0,
                            size=(640, 480), defocus_px=0.8, crf=24, seed=10),
}


def render(name: str, folder: Path) -> tuple[Path, pd.DataFrame, pd.DataFrame, np.ndarray]:
    """The case's video with its truth (rendered once into ``folder``)."""
    from planar_scene import MARKER_AT, camera_homography, marker_corners_m, render_plane_crawl
    from wormtrack.plane import apply_homography

    case = dict(CASES[name])
    size = case.pop("size", SIZE)
    pose, mm = case.pop("pose"), case.pop("mm")
    plane_to_px = camera_homography(size, **pose)
    corners_px = apply_homography(plane_to_px, marker_corners_m(mm, case.get("marker_at", MARKER_AT)))
    video = folder / f"{name}.mp4"
    truth_csv, strides_csv = folder / f"{name}_truth.csv", folder / f"{name}_strides.csv"
    if not (video.exists() and truth_csv.exists() and strides_csv.exists()):
        clip = render_plane_crawl(video, plane_to_px, size, fps=10.0, marker_mm=mm, **case)
        clip.truth.to_csv(truth_csv, index=False)
        clip.strides.to_csv(strides_csv, index=False)
    return video, pd.read_csv(truth_csv), pd.read_csv(strides_csv), corners_px


def measure(name: str, folder: Path) -> dict:
    from wormtrack.analyze import AnalysisConfig, analyze_video

    video, truth, strides, corners_true = render(name, folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analysis = analyze_video(video, AnalysisConfig(marker_mm=CASES[name]["mm"], progress=False))
    corners = np.asarray(analysis.calibration.details.get("corners_px", np.full((4, 2), np.nan)), float)
    row: dict = {"case": name, "corner_px": float(np.sqrt(((corners - corners_true) ** 2).sum(axis=1).mean()))}
    merged = analysis.trajectory.merge(truth, on="frame", suffixes=("", "_true"))
    for which in ("back", "front"):
        seen = merged[f"{which}_ok"] == 1
        error = (merged[f"{which}_x_m"] - merged[f"{which}_x_m_true"])[seen]
        row[f"rmse_{which}_mm"] = float(np.sqrt(np.mean(error**2)) * 1e3)
    found = analysis.strides["length_m"].to_numpy()
    expected = strides["length_m"].to_numpy()
    row["strides"] = f"{len(found)}/{len(expected)}"
    row["stride_error"] = float(np.abs(found / expected - 1).max()) if len(found) == len(expected) else float("nan")
    perspective = analysis.summary["calibration"].get("perspective", {})
    row["refined"] = bool(perspective.get("refined", {}).get("applied", False))
    return row


def main(argv: list[str] | None = None) -> int:
    table = run_cases(__doc__.splitlines()[0], list(CASES), measure, argv)
    worst = table[["rmse_back_mm", "rmse_front_mm"]].max(axis=1)
    print(f"\nworst casing RMSE {worst.max():.3f} mm (median case {worst.median():.3f}); "
          f"{int((worst <= 0.3).sum())}/{len(table)} cases <= 0.3 mm, {int((worst <= 0.2).sum())} <= 0.2 mm; "
          f"largest stride error {100 * table['stride_error'].max():.2f} %")
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
