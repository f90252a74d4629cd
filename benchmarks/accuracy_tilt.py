"""Accuracy of ``wormtrack incline tilt`` on rendered tilt tests it was not tuned on.

Each case renders a tilt test (``wormtrack.synth``: the robot on a level board for
``hold`` seconds, then the board rising at ``rate`` deg/s until the robot slips at
``angle`` and has slid 3 cm, which ends the clip) with its own frame rate, camera
roll, sensor noise, motion blur, H.264 quality, facing side, tilt rig (hinge,
stopper, pull cord) and one-frame glitches, then runs ``analyze_tilt`` with its
defaults (as ``wormtrack incline tilt VIDEO``):

- ``status``: ``slipped``, ``no slip`` or ``failed`` (with its reason);
- ``theta_error_deg``: θ* minus the true slip angle (target within 0.5 deg), and
  ``u_theta_deg`` the uncertainty the analysis gives;
- ``onset_error_s``: the onset time minus the true one.

    python benchmarks/accuracy_tilt.py [--only NAME ...] [--cache DIR] [--json FILE]

Accuracy only, no timing: the figures are the same on any machine.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from rendered_cases import run_cases

# name: slip angle (deg), board rate (deg/s), level hold (s), rig, roll (deg), fps, noise, and extras.
CASES: dict[str, dict] = {
    "a10-hold3-rig-roll2": dict(angle=10, rate=2.0, hold=3.0, rig=True, roll=2.0, fps=30, noise=1.0),
    "a15-hold5-roll-4-noise3": dict(angle=15, rate=1.5, hold=5.0, rig=True, roll=-4.0, fps=30, noise=3.0),
    "a20-slow-glitches": dict(angle=20, rate=1.0, hold=3.0, rig=True, roll=1.0, fps=30, noise=1.0,
                              glitch=((1.0, "object"), (2.0, "flash"))),
    "a25-fps15-blur-ends-soon": dict(angle=25, rate=2.0, hold=2.0, rig=True, roll=0.0, fps=15, noise=2.0, blur=0.6),
    "a25-fps15-short-hold-roll1": dict(angle=25, rate=4.0, hold=0.5, rig=True, roll=1.0, fps=15, noise=2.0, blur=0.6),
    "a12-noise4-crf28-roll-3": dict(angle=12, rate=1.0, hold=2.0, rig=True, roll=-3.0, fps=30, noise=4.0, crf=28),
    "a30-hold4-fps60": dict(angle=30, rate=3.0, hold=4.0, rig=True, roll=3.0, fps=60, noise=1.0),
    "a35-crf30-left": dict(angle=35, rate=2.5, hold=1.0, rig=True, roll=-2.0, fps=25, noise=2.0, crf=30, front="left"),
    "a39-fast-no-rig": dict(angle=39, rate=5.0, hold=2.0, rig=False, roll=5.0, fps=30, noise=1.5),
}


def render(name: str, folder: Path) -> Path:
    from wormtrack.synth.experiments import render_experiment, simulate_tilt
    from wormtrack.synth.scene import CameraConfig, RenderConfig

    case = CASES[name]
    video = folder / f"{name}.mp4"
    if not (video.exists() and video.with_suffix(".json").exists()):
        experiment = simulate_tilt("hdpe", rate_deg_s=case["rate"], hold_s=case["hold"], slide_m=0.03,
                                   mu_s=math.tan(math.radians(case["angle"])), rig=case["rig"],
                                   front_side=case.get("front", "right"), glitch_s=case.get("glitch", ()))
        render_experiment(video, experiment, CameraConfig(size=(480, 270), px_per_m=1200.0, fps=case["fps"], roll_deg=case["roll"]),
                          RenderConfig(noise_sigma=case["noise"], blur=case.get("blur", 0.0), crf=case.get("crf", 18),
                                       preset="veryfast", seed=3), progress=False)
    return video


def measure(name: str, folder: Path) -> dict:
    from wormtrack.incline import analyze_tilt

    video = render(name, folder)
    side = json.loads(video.with_suffix(".json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_tilt(video)
    return {
        "case": name,
        "theta_true_deg": side["theta_star_deg"],
        "status": result.status,
        "theta_error_deg": result.theta_star_deg - side["theta_star_deg"],
        "u_theta_deg": result.theta_star_uncertainty_deg,
        "onset_error_s": result.onset_t_s - side["t_slip_s"],
        "reason": result.failure_reason,
    }


def main(argv: list[str] | None = None) -> int:
    table = run_cases(__doc__.splitlines()[0], list(CASES), measure, argv)
    slipped = table[table["status"] == "slipped"]
    within = int((slipped["theta_error_deg"].abs() <= 0.5).sum())
    print(f"\n{within}/{len(table)} cases slipped with θ* within 0.5 deg; largest error "
          f"{slipped['theta_error_deg'].abs().max():.3f} deg; {len(table) - len(slipped)} not slipped")
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
