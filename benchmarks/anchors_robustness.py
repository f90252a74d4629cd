"""Anchors of rendered crawlers under conditions the trackers were not tuned on.

Renders (:mod:`wormtrack.synth.crawlers`, exact truth) of a four-footed crawler seen
from above and a two-anchor worm seen from the side, each under one change at a time
(sensor noise, blur, light that dims, a camera rolled, another foot colour, a slower and
a faster gait), analysed as ``analyze VIDEO --anchors color:N`` and ``--anchors
seeds:...`` (seeds: the true centres in the first frame) would analyse them. Printed per
condition and spec: the anchors' position RMSE (mm, worst anchor), the share of frames
seen (worst anchor), the largest error of a swing's start or end (frames), and the
cycles found against the truth's; or the tool's refusal. Targets (the issue's): RMSE
<= 0.2 mm on clean footage, swing ends within one frame, cycles exact.

``--untuned`` runs a second set the renderer and the trackers were never tuned for:
other anchor shapes and sizes (6 mm dots, square pads), a checkerboard floor, 15 and
60 fps, a three-segment worm and an inchworm's two feet seen from above, a 640x360
frame at 1000 px/m, H.264 at crf 28; with ``tags:36h11:...`` too where tags are drawn.

    python benchmarks/anchors_robustness.py [--untuned] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wormtrack.analyze_anchors import AnchorConfig, analyze_anchors
from wormtrack.calibrate import ScaleSources
from wormtrack.errors import WormtrackError
from wormtrack.synth.crawlers import CrawlerGait, render_crawler
from wormtrack.synth.lights import colour_cast, flicker, passing_shadow

PX_PER_M = 2500.0
FPS = 25.0
QUAD = CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3)
WORM = CrawlerGait(kind="worm", step_m=0.012, n_cycles=3)

CONDITIONS = {
    "clean": (QUAD, {}),
    "noise 6 DN": (QUAD, {"noise_dn": 6.0}),
    "blur 1.5 px": (QUAD, {"blur_px": 1.5}),
    "light 100->55 %": (QUAD, {"light_gain": (1.0, 0.55)}),
    "camera rolled -65 deg": (QUAD, {"angle_deg": -65.0}),
    "green feet": (QUAD, {"anchor_bgr": (60.0, 170.0, 40.0)}),
    "slow gait (4 s)": (CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3, period_s=4.0, swing_s=1.6), {}),
    "fast gait (1 s)": (CrawlerGait(kind="quadruped", step_m=0.02, n_cycles=3, period_s=1.0, swing_s=0.3), {}),
    "side view worm": (WORM, {"view": "side"}),
    # Appended, so that the conditions above keep their seeds (the list's order).
    "light 100->150 %": (QUAD, {"light_gain": (1.0, 1.5)}),
    "light flickers +-15 %": (QUAD, {"light_field": flicker(0.15)}),
    "cast to cool (B x1.3, R x0.75)": (QUAD, {"light_field": colour_cast((1.3, 1.0, 0.75))}),
    "shadow passes (50 %)": (QUAD, {"light_field": passing_shadow(0.5)}),
}

TAGGED = {"style": "tags"}
UNTUNED = {
    "small dots 6 mm": (QUAD, {"anchor_mm": 6.0}),
    "square pads": (QUAD, {"anchor_shape": "square"}),
    "checkerboard floor": (QUAD, {"floor": "checker"}),
    "checkerboard floor, tags": (QUAD, {"floor": "checker", **TAGGED}),
    "15 fps": (QUAD, {"fps": 15.0}),
    "15 fps, tags": (QUAD, {"fps": 15.0, **TAGGED}),
    "60 fps": (QUAD, {"fps": 60.0}),
    "60 fps, tags": (QUAD, {"fps": 60.0, **TAGGED}),
    "3-segment worm, top": (CrawlerGait(kind="peristaltic", n_anchors=3, step_m=0.012, n_cycles=3), {}),
    "3-segment worm, top, tags": (CrawlerGait(kind="peristaltic", n_anchors=3, step_m=0.012, n_cycles=3), TAGGED),
    "inchworm two feet, top": (WORM, {}),
    "640x360 at 1000 px/m": (QUAD, {"size": (640, 360), "px_per_m": 1000.0}),
    "640x360 at 1000 px/m, tags": (QUAD, {"size": (640, 360), "px_per_m": 1000.0, **TAGGED}),
    "H.264 crf 28": (QUAD, {"crf": 28}),
    "H.264 crf 28, tags": (QUAD, {"crf": 28, **TAGGED}),
}


def measure(clip, spec: str) -> str:
    names = list(clip.gait.names)
    fps = 1.0 / float(np.median(np.diff(np.unique(clip.positions["t_s"]))))
    config = AnchorConfig(anchors=spec, names=tuple(names), scale=ScaleSources(px_per_m=clip.px_per_m),
                          use_sidecar=False, progress=False)
    try:
        analysis = analyze_anchors(clip.video, config)
    except WormtrackError as error:
        return f"refused: {str(error)[:90]}"
    order = analysis.positions.attrs["order"]
    rmse, seen, ends = [], [], []
    swings = analysis.gait.intervals[analysis.gait.intervals["state"] == "swing"]
    count_ok = True
    for name in names:
        tracks = analysis.tracks[analysis.tracks["target"] == order[name]].set_index("frame")
        truth = clip.positions[clip.positions["anchor"] == name].set_index("frame").loc[tracks.index]
        ok = tracks["ok"].astype(bool)
        error = np.hypot(tracks["x_px"] - truth["x_px"], tracks["y_px"] - truth["y_px"])[ok] / clip.px_per_m
        rmse.append(float(np.sqrt(np.mean(error**2))) if ok.any() else math.nan)
        seen.append(float(ok.mean()))
        found = swings[swings["anchor"] == name]
        true = clip.intervals[clip.intervals["anchor"] == name]
        if len(found) != len(true):
            count_ok = False
            continue
        ends.extend(np.abs(np.rint(found["t_start_s"].to_numpy() * fps) - true["first_frame"].to_numpy()))
        ends.extend(np.abs(np.rint(found["t_end_s"].to_numpy() * fps) - true["last_frame"].to_numpy()))
    cycles = int(analysis.gait.cycles["regular"].astype(bool).sum()) if len(analysis.gait.cycles) else 0
    worst_end = f"{max(ends):.0f}" if ends and count_ok else "swings miscounted"
    return (f"rmse {max(rmse) * 1e3:6.3f} mm  seen {min(seen):5.1%}  swing ends off by {worst_end} frame(s)  "
            f"cycles {cycles}/{clip.gait.n_cycles - 1}")


def specs(clip) -> list[str]:
    """The anchor specs a clip is analysed with: its tags where it has them, else colour and seeds."""
    names = list(clip.gait.names)
    if clip.tag_ids:
        return [f"tags:36h11:{','.join(str(clip.tag_ids[n]) for n in names)}"]
    first = clip.positions[clip.positions["frame"] == 0].set_index("anchor").loc[names]
    seeds = ";".join(f"{x:.1f},{y:.1f}" for x, y in zip(first["x_px"], first["y_px"]))
    return [f"color:{len(names)}", f"seeds:{seeds}"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--untuned", action="store_true", help="run the conditions nothing was tuned for")
    parser.add_argument("--only", nargs="*", help="conditions to run (default all)")
    args = parser.parse_args(argv)
    conditions = UNTUNED if args.untuned else CONDITIONS
    with tempfile.TemporaryDirectory() as folder:
        for number, (label, (gait, options)) in enumerate(conditions.items()):
            if args.only and label not in args.only:
                continue
            options = {"angle_deg": 20.0, **options} if options.get("view") != "side" else options
            options = {"px_per_m": PX_PER_M, "size": (480, 360), "fps": FPS, **options}
            clip = render_crawler(Path(folder) / f"c{number}.mp4", gait, seed=number, **options)
            for spec in specs(clip):
                started = time.perf_counter()
                result = measure(clip, spec)
                print(f"{label:28s} {spec.split(':')[0]:6s} {result}  ({time.perf_counter() - started:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
