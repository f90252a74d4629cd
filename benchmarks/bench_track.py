"""Speed and accuracy of ``wormtrack.track`` against plain decoding and OpenCV's trackers.

On one 720p H.264 clip made in the same run (two yellow blocks moving over a textured
grey surface at known sub-pixel positions, anti-aliased by exact pixel coverage), this
measures

- ``decode_fps``: a bare ``cv2.VideoCapture.read()`` loop (the limit of any tracker);
- PyAV decoding to BGR, PyAV decoding with no colour conversion at all (the floor:
  wormtrack converts only the windows it searches), and
  :func:`wormtrack.video.iter_frames` alone (for reference);
- ``wormtrack_fps``: :func:`wormtrack.track.track_targets` end to end (probe, threaded
  decoding, tracking both blocks), and its RMSE against the known centres;
- ``seeded_fps``: the same with ``seeds`` at both blocks' first centres (the seeded
  tracker of :mod:`wormtrack.follow`), and its RMSE;
- OpenCV's own trackers that this build has (CSRT, KCF, MIL; legacy ones when
  ``cv2.legacy`` exists), one instance per block, decoding included, and their RMSE.

Targets: ``wormtrack_fps >= 0.8 * decode_fps``, and a lower RMSE than every
OpenCV tracker. Timings are the best of ``--repeat`` runs (the machine is shared).

    python benchmarks/bench_track.py [--frames 300] [--json out.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from wormtrack.outputs import provenance, save_json
from wormtrack.track import TrackConfig, track_targets
from wormtrack.video import iter_frames, write_video

WIDTH, HEIGHT = 1280, 720
BLOCK_W, BLOCK_H = 84.0, 52.0
YELLOW = np.array([30.0, 200.0, 235.0])  # BGR


def _coverage_1d(n: int, a: float, b: float) -> np.ndarray:
    c = np.arange(n)
    return np.clip(np.minimum(c + 0.5, b) - np.maximum(c - 0.5, a), 0, 1)


def truth_centres(n_frames: int) -> np.ndarray:
    """(frame, block, xy) centres: a crawl-like stick-slip advance and a steady drift."""
    t = np.arange(n_frames)
    x1 = 260 + 1.9 * t + 6.0 * np.sin(2 * np.pi * t / 45)
    y1 = 260 + 0.15 * t
    x2 = 300 + 2.3 * t
    y2 = 470 + 8 * np.sin(2 * np.pi * t / 120)
    return np.stack([np.stack([x1, y1], 1), np.stack([x2, y2], 1)], axis=1)


def make_clip(path: Path, n_frames: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    surface = cv2.GaussianBlur(rng.normal(110, 18, (HEIGHT, WIDTH, 3)).astype(np.float32), (0, 0), 3) + np.float32([0, 4, 8])
    # Sensor noise from a few stored patterns (drawing 2.7 M normals per frame is slow).
    noise = [rng.normal(0, 2.0, surface.shape).astype(np.float32) for _ in range(7)]
    centres = truth_centres(n_frames)

    def frames():
        for f in range(n_frames):
            image = surface + noise[f % len(noise)]
            for cx, cy in centres[f]:
                x0, x1 = int(cx - BLOCK_W / 2) - 2, int(cx + BLOCK_W / 2) + 3
                y0, y1 = int(cy - BLOCK_H / 2) - 2, int(cy + BLOCK_H / 2) + 3
                cov = _coverage_1d(HEIGHT, cy - BLOCK_H / 2, cy + BLOCK_H / 2)[y0:y1, None] * _coverage_1d(
                    WIDTH, cx - BLOCK_W / 2, cx + BLOCK_W / 2
                )[None, x0:x1]
                cov = cov[..., None].astype(np.float32)
                image[y0:y1, x0:x1] = cov * YELLOW.astype(np.float32) + (1 - cov) * image[y0:y1, x0:x1]
            yield np.clip(np.round(image), 0, 255).astype(np.uint8)

    # x264's lookahead and threads, as before write_video became deterministic by
    # default: keeps the clip's bit rate (and so the decoding figures) comparable.
    write_video(path, frames(), fps=30, crf=20, options={"preset": "veryfast"}, deterministic=False)
    return centres


def interleaved_best(repeat: int, runs: dict) -> tuple[dict[str, float], dict]:
    """Best wall time of each run over ``repeat`` rounds, the runs interleaved in each
    round so that a change of machine load affects them all alike."""
    best = {name: float("inf") for name in runs}
    results = {}
    for _ in range(repeat):
        for name, run in runs.items():
            t0 = time.perf_counter()
            results[name] = run()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best, results


def decode_opencv(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    n = 0
    while True:
        ok, _ = capture.read()
        if not ok:
            break
        n += 1
    capture.release()
    return n


def decode_pyav(path: Path, *, bgr: bool = True) -> int:
    """PyAV decoding to BGR; ``bgr=False``: without any colour conversion, the floor
    under every tracker."""
    import av

    n = 0
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        for frame in container.decode(stream):
            if bgr:
                frame.to_ndarray(format="bgr24", threads=1)
            else:
                frame.planes  # noqa: B018 - touch the frame as a consumer would
            n += 1
    return n


def decode_iter_frames(path: Path) -> int:
    return sum(1 for _ in iter_frames(path))


def rmse(estimates: np.ndarray, truth: np.ndarray) -> float:
    d2 = ((estimates - truth) ** 2).sum(axis=-1)
    return float(np.sqrt(np.nanmean(d2)))


def positions(tracks, n: int) -> np.ndarray:
    """(frame, block, xy) positions of both targets from a tracks table (NaN where lost)."""
    est = np.full((n, 2, 2), np.nan)
    for k in (0, 1):
        rows = tracks[tracks.target == k].sort_values("frame")
        est[:, k, 0], est[:, k, 1] = rows.x_px, rows.y_px
    return est


def opencv_trackers() -> dict[str, object]:
    """Constructors of the OpenCV trackers this build has (no model files needed)."""
    found = {}
    for name in ("CSRT", "KCF", "MIL"):
        for owner in (cv2, getattr(cv2, "legacy", None)):
            make = getattr(owner, f"Tracker{name}_create", None) if owner is not None else None
            if make is None and owner is cv2:
                cls = getattr(cv2, f"Tracker{name}", None)
                make = getattr(cls, "create", None) if cls is not None else None
            if make is not None:
                found[name] = make
                break
    return found


def run_opencv_tracker(make, path: Path, truth: np.ndarray, max_frames: int) -> tuple[float, float, int]:
    capture = cv2.VideoCapture(str(path))
    ok, frame = capture.read()
    trackers = []
    for cx, cy in truth[0]:
        tracker = make()
        tracker.init(frame, (int(round(cx - BLOCK_W / 2)), int(round(cy - BLOCK_H / 2)), int(BLOCK_W), int(BLOCK_H)))
        trackers.append(tracker)
    estimates = [truth[0].copy()]
    n = 1
    t0 = time.perf_counter()
    while n < max_frames:
        ok, frame = capture.read()
        if not ok:
            break
        row = []
        for tracker in trackers:
            found, box = tracker.update(frame)
            row.append([box[0] + box[2] / 2, box[1] + box[3] / 2] if found else [np.nan, np.nan])
        estimates.append(row)
        n += 1
    elapsed = time.perf_counter() - t0
    capture.release()
    est = np.array(estimates, float)
    # Box centres of integer boxes: pixel-centre coordinates are (x + w/2 - 0.5).
    est -= 0.5
    return (n - 1) / elapsed, rmse(est[1:], truth[1:n]), n


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames in the test clip (default 300)")
    parser.add_argument("--peer-frames", type=int, default=90, help="frames for the slow OpenCV trackers (default 90)")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved timing rounds; the best counts (default 5)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench720.mp4"
        t0 = time.perf_counter()
        truth = make_clip(path, args.frames)
        print(f"clip: {WIDTH}x{HEIGHT} H.264, {args.frames} frames, written in {time.perf_counter() - t0:.1f} s")
        n = args.frames

        config = TrackConfig(n_targets=2, color="yellow")
        # The seeded tracker (wormtrack.follow), from each block's true first centre.
        seeded = TrackConfig(seeds=[tuple(c) for c in truth[0]])
        times, outputs = interleaved_best(
            args.repeat,
            {
                "cv": lambda: decode_opencv(path),
                "pyav": lambda: decode_pyav(path),
                "planes": lambda: decode_pyav(path, bgr=False),
                "iter": lambda: decode_iter_frames(path),
                "wormtrack": lambda: track_targets(path, config, progress=False),
                "seeded": lambda: track_targets(path, seeded, progress=False),
            },
        )
        t_cv, t_av, t_it, t_wt = times["cv"], times["pyav"], times["iter"], times["wormtrack"]
        t_planes = times["planes"]
        tracks = outputs["wormtrack"]
        # Identity: target 0 is the left block at the start (block 0 here).
        wt_rmse = rmse(positions(tracks, n), truth)
        seen = float(tracks.ok.mean())
        seeded_tracks = outputs["seeded"]
        seeded_rmse = rmse(positions(seeded_tracks, n), truth)

        decode_fps = n / t_cv
        results = {
            "clip": {"width": WIDTH, "height": HEIGHT, "frames": n, "codec": "h264"},
            "decode_fps": decode_fps,
            "pyav_decode_fps": n / t_av,
            "decode_no_bgr_fps": n / t_planes,
            "iter_frames_fps": n / t_it,
            "wormtrack_fps": n / t_wt,
            "ratio_to_decode": (n / t_wt) / decode_fps,
            "wormtrack_rmse_px": wt_rmse,
            "wormtrack_fraction_seen": seen,
            "seeded_fps": n / times["seeded"],
            "seeded_ratio_to_decode": (n / times["seeded"]) / decode_fps,
            "seeded_rmse_px": seeded_rmse,
            "seeded_fraction_seen": float(seeded_tracks.ok.mean()),
            "peers": {},
        }
        available = opencv_trackers()
        for name in ("CSRT", "KCF", "MIL"):
            if name not in available:
                results["peers"][name] = {"available": False}
                continue
            fps, err, used = run_opencv_tracker(available[name], path, truth, args.peer_frames)
            results["peers"][name] = {"available": True, "fps": fps, "rmse_px": err, "frames": used, "ratio_to_decode": fps / decode_fps}

    rows = [
        ("cv2 read() loop (decode only)", results["decode_fps"], None, 1.0),
        ("PyAV decode + BGR", results["pyav_decode_fps"], None, results["pyav_decode_fps"] / decode_fps),
        ("PyAV decode, no BGR conversion", results["decode_no_bgr_fps"], None, results["decode_no_bgr_fps"] / decode_fps),
        ("wormtrack iter_frames (threaded)", results["iter_frames_fps"], None, results["iter_frames_fps"] / decode_fps),
        ("wormtrack track_targets", results["wormtrack_fps"], wt_rmse, results["ratio_to_decode"]),
        ("wormtrack track_targets --seed", results["seeded_fps"], seeded_rmse, results["seeded_ratio_to_decode"]),
    ]
    for name, peer in results["peers"].items():
        if peer["available"]:
            rows.append((f"OpenCV {name} ({peer['frames']} frames)", peer["fps"], peer["rmse_px"], peer["ratio_to_decode"]))
        else:
            rows.append((f"OpenCV {name}: not in this build", float("nan"), None, float("nan")))
    print(f"{'':38s} {'frames/s':>9s} {'RMSE px':>9s} {'x decode':>9s}")
    for name, fps, err, ratio in rows:
        err_text = f"{err:9.3f}" if err is not None else f"{'':>9s}"
        print(f"{name:38s} {fps:9.1f} {err_text} {ratio:9.2f}")
    peers_rmse = [p["rmse_px"] for p in results["peers"].values() if p.get("available")]
    speed_ok = results["ratio_to_decode"] >= 0.8
    accuracy_ok = all(wt_rmse < r for r in peers_rmse)
    print(f"target: wormtrack >= 0.80 x decode: {'met' if speed_ok else 'NOT met'} ({results['ratio_to_decode']:.2f})")
    seeded_speed_ok = results["seeded_ratio_to_decode"] >= 0.8
    print(f"target: seeded >= 0.80 x decode: {'met' if seeded_speed_ok else 'NOT met'} ({results['seeded_ratio_to_decode']:.2f})")
    print(f"target: more accurate than every OpenCV tracker here: {'met' if accuracy_ok else 'NOT met'}")
    results["targets"] = {"speed_met": speed_ok, "seeded_speed_met": seeded_speed_ok, "accuracy_met": accuracy_ok}
    if args.json:
        settings = {"frames": args.frames, "peer_frames": args.peer_frames, "repeat": args.repeat}
        save_json(args.json, {"provenance": provenance(settings=settings), **results})
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
