"""Report speed: wall time of ``run_report`` + ``save_report`` on the sample set with 1 and 2 jobs, and the speed-up.

Each run re-analyses every video (``cache=False``) into a fresh temporary folder, so
the figures include the analysis, the statistics and the writing of the report. One
job runs the videos in this process; two use a local process pool of two workers.
Before the timed runs, one video is analysed once so that imports and JIT caches
are warm. The speed-up is bounded by the machine's cores (2 here), by the cores one
analysis already keeps busy (its decoder runs in a thread of its own: about 1.1-1.3
cores per video), and by the longest single video. On a shared machine, the load
average around each run is recorded with it; ``--repeats`` alternates the job counts.

    python benchmarks/bench_report.py [--manifest datasets/samples/manifest.csv] [--jobs 1,2] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manifest", type=Path, default=REPO_ROOT / "datasets" / "samples" / "manifest.csv")
    parser.add_argument("--jobs", default="1,2", help="comma-separated job counts to time (default 1,2)")
    parser.add_argument("--repeats", type=int, default=1, help="runs per job count; the best is kept (default 1)")
    parser.add_argument("--json", help="write the figures to this JSON file")
    args = parser.parse_args()

    from wormtrack.outputs import save_json
    from wormtrack.report import ReportConfig, load_manifest, run_report, save_report

    def report_into(table, folder: Path, **settings):
        report = run_report(table, ReportConfig(cache=False, progress=False, **settings), cache_dir=folder / "videos")
        save_report(report, folder)
        return report

    if not args.manifest.is_file():
        print(f"bench_report: no manifest at {args.manifest}; render the samples first (see README)", file=sys.stderr)
        return 2
    manifest = load_manifest(args.manifest)
    usable = manifest[manifest["error"].isna() & manifest["skip"].isna()]
    jobs_list = [int(j) for j in args.jobs.split(",")]
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        warm = time.perf_counter()
        report_into(usable.head(1), Path(tmp) / "warm-up", jobs=1, figure_formats=("png",))
        warm_s = time.perf_counter() - warm
        runs: dict[int, dict] = {}
        # Job counts alternate within each repeat, so that a neighbour's load on a shared
        # machine falls on both alike; the best run of each count is kept.
        for repeat in range(args.repeats):
            for jobs in jobs_list:
                load_before = os.getloadavg()[0]
                start = time.perf_counter()
                report = report_into(manifest, Path(tmp) / f"jobs{jobs}-{repeat}", jobs=jobs)
                wall = time.perf_counter() - start
                if jobs not in runs or wall < runs[jobs]["wall_s"]:
                    done = report.experiments[report.experiments["status"] == "analysed"]
                    runs[jobs] = {
                        "wall_s": wall,
                        "videos_analysed": int(len(done)),
                        "videos_failed": int(len(report.failures)),
                        "analysis_s_sum": float(done["elapsed_s"].sum()),
                        "analysis_s_max": float(done["elapsed_s"].max()) if len(done) else 0.0,
                        "strides": int(len(report.strides)),
                        "load_avg_1min_before": load_before,
                        "load_avg_1min_after": os.getloadavg()[0],
                    }
    base = runs[jobs_list[0]]["wall_s"]
    figures = {
        "manifest": str(args.manifest),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "warm_up_one_video_s": warm_s,
        "runs": {str(j): r for j, r in runs.items()},
        "speedup": {str(j): base / r["wall_s"] for j, r in runs.items()},
    }
    print(f"sample set: {args.manifest} ({len(manifest)} rows, {len(usable)} crawls to analyse); "
          f"{figures['cores']} cores; warm-up {warm_s:.1f} s")
    for jobs, r in runs.items():
        print(f"  jobs={jobs}: {r['wall_s']:7.1f} s wall   ({r['videos_analysed']} videos analysed, {r['videos_failed']} failed, "
              f"{r['strides']} strides; analysis {r['analysis_s_sum']:.1f} s summed, slowest video {r['analysis_s_max']:.1f} s)"
              f"   speed-up x{base / r['wall_s']:.2f}   (load {r['load_avg_1min_before']:.1f} -> {r['load_avg_1min_after']:.1f})")
    if args.json:
        save_json(args.json, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
