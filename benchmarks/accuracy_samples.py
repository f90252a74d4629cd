"""Accuracy of ``wormtrack analyze`` on the shipped sample videos, against their ground truth.

For every crawl row of the manifest (``direction`` other than ``none``) the video is
analysed with its sidecar's defaults (or, with ``--marker``, with the manifest's
marker size given explicitly, as ``wormtrack report`` does) and compared with the
renderer's ``*_truth.csv`` and ``*_strides.csv``:

- ``rmse_back_mm`` / ``rmse_front_mm``: displacement RMSE over the frames where the
  casing was tracked and not hidden by the hand (target <= 0.1 mm clean, <= 0.3 mm
  hard);
- ``tracked_back`` / ``tracked_front``: fraction of the unoccluded frames tracked
  (target >= 0.99);
- ``strides`` / ``strides_truth`` and ``length_error``: the relative error of the
  mean stride length against the renderer's stride table (target 2 %);
  ``period_error_s``: of the mean period (target one frame);
- ``window_length_error``: the measured strides against the true advance of the centre
  of mass over the same windows. The stride table's mean takes every commanded stride,
  the first from rest and any the video cannot show (the hand, the ends) included, so
  where strides differ (foam -> HDPE: 23 and 27 mm) or are missed (the hard case finds
  2 of 5) the two means average different strides; this error does not;
- ``calibration``: where the scale came from, and whether a perspective correction was
  applied.

    python benchmarks/accuracy_samples.py [--manifest datasets/samples/manifest.csv] [--only NAME ...] [--marker] [--json FILE]

Accuracy only, no timing: figures are the same on any machine.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from wormtrack.outputs import save_json

REPO_ROOT = Path(__file__).resolve().parents[1]


def measure(video: Path, *, marker_mm: float | None = None) -> dict:
    from wormtrack.analyze import AnalysisConfig, analyze_video

    stem = str(video.with_suffix(""))
    truth = pd.read_csv(f"{stem}_truth.csv")
    truth_strides = pd.read_csv(f"{stem}_strides.csv")
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        analysis = analyze_video(video, AnalysisConfig(marker_mm=marker_mm, progress=False))
    elapsed = time.perf_counter() - start
    merged = analysis.trajectory.merge(truth, on="frame", suffixes=("", "_true"))
    row: dict = {"video": video.name, "seconds": round(elapsed, 1)}
    for which in ("back", "front"):
        unoccluded = merged[f"{which}_occluded"] == 0
        seen = merged[f"{which}_ok"] == 1
        error = (merged[f"{which}_x_m"] - merged[f"{which}_x_m_true"])[seen & unoccluded]
        row[f"rmse_{which}_mm"] = float(np.sqrt(np.mean(error**2)) * 1e3)
        row[f"tracked_{which}"] = float(seen[unoccluded].mean())
    found = analysis.strides
    row["strides"] = int(len(found))
    row["strides_truth"] = int(len(truth_strides))
    row["length_error"] = float(found["length_m"].mean() / truth_strides["length_m"].mean() - 1) if len(found) else None
    row["period_error_s"] = float(found["period_s"].mean() - truth_strides["period_s"].mean()) if len(found) else None
    cm = (truth["back_x_m"].to_numpy() + truth["front_x_m"].to_numpy()) / 2
    true_over = np.interp(found["t_end_s"], truth["t_s"], cm) - np.interp(found["t_start_s"], truth["t_s"], cm)
    # Lengths count either way (backward strides advance the centre of mass by a negative amount).
    row["window_length_error"] = float(found["length_m"].abs().sum() / np.abs(true_over).sum() - 1) if len(found) else None
    calibration = analysis.summary["calibration"]
    row["calibration"] = calibration["source"]
    row["perspective_applied"] = bool(calibration.get("perspective", {}).get("applied", False))
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", type=Path, default=REPO_ROOT / "datasets" / "samples" / "manifest.csv")
    parser.add_argument("--only", nargs="*", help="video names (or stems) to measure")
    parser.add_argument("--marker", action="store_true", help="give the manifest's marker size explicitly (as the report does)")
    parser.add_argument("--json", help="write the figures to this JSON file")
    args = parser.parse_args()
    if not args.manifest.is_file():
        print(f"accuracy_samples: no manifest at {args.manifest}", file=sys.stderr)
        return 2
    manifest = pd.read_csv(args.manifest)
    crawl = manifest[manifest["direction"].fillna("none") != "none"]
    if args.only:
        wanted = {Path(n).stem for n in args.only}
        crawl = crawl[[Path(v).stem in wanted for v in crawl["video"]]]
    rows = []
    for item in crawl.itertuples():
        marker = float(item.marker_mm) if args.marker and pd.notna(item.marker_mm) else None
        row = measure(args.manifest.parent / item.video, marker_mm=marker)
        rows.append(row)
        length = "-" if row["length_error"] is None else (
            f"{100 * row['length_error']:+.2f} % (same windows {100 * row['window_length_error']:+.2f} %)")
        print(
            f"{row['video']:26s} rmse {row['rmse_back_mm']:.3f}/{row['rmse_front_mm']:.3f} mm  "
            f"tracked {100 * row['tracked_back']:.1f}/{100 * row['tracked_front']:.1f} %  "
            f"strides {row['strides']}/{row['strides_truth']}  length {length}  "
            f"[{row['calibration']}{'; perspective' if row['perspective_applied'] else ''}]",
            flush=True,
        )
    if args.json:
        save_json(args.json, {"marker": args.marker, "samples": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
