"""Why the samples crawl as they do: the sample gait's speed and anchor slip over the choices the paper leaves open.

The samples (``datasets/samples``) must look like the paper's robot: anchors that hold
(figure 11; the anchored casing's slip under 20 % of the stride) and the speeds of
table 2. This script maps what the lumped model allows, with the sample robot
(``wormtrack.synth.SAMPLE_ROBOT``, ``SAMPLE_GAIT``, ``SAMPLE_PHASES_S``) unless a sweep changes a setting:

1. ``central_lag_s`` (HDPE forward): one lag for all actuators lets the central
   actuator's 18.6 N reach the anchored block faster than the free block follows;
   the anchors hold from about 0.4 s on.
2. ``mu_s_low`` (the deflated casing's friction, unmeasured except on HDPE) at 3.0 and
   3.5 s strides, ``mu_s_high`` 1.0: the one surface setting that changes the speed
   while the anchors hold. The speed falls from 9.1 to about 6.7 mm/s (3.0 s) and from
   7.8 to 5.6 mm/s (3.5 s), no further: with holding anchors the stride is the spring's swing
   (fa - friction of the free blocks) / k, and the free block's friction can be at
   most what the anchor grips (2 N against 18.6 N). Wood (3.8), foam (5.4) and foam
   lie below, as the paper says: its slow surfaces slipped.
3. ``front_lag_s`` (HDPE both ways): the model is mirror-symmetric, so backward is as
   fast as forward unless the robot has an asymmetry; a slower front anchor slows
   backward strides by making the back anchor slip, beyond 20 % from 0.45 s on.

    python benchmarks/sweep_samples.py [--out DIR] [--json FILE] [--strides N]

Writes ``sweep_samples.png`` into ``--out`` (default ``reports/sweep_samples``).
No timing: the figures are the same on any machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from wormtrack.outputs import save_json
from wormtrack.synth import SURFACES, gait_performance, robot_params, sample_gait, surface_speeds

REPO_ROOT = Path(__file__).resolve().parents[1]
PAPER_3S = {"HDPE forward": 0.0089, "HDPE backward": 0.0070, "wood": 0.0038, "foam": 0.0054}
PAPER_3P5S = {"benchtop": 0.0067, "aluminium, foam + HDPE": 0.0058}


def central_lag_sweep(n_strides: int) -> pd.DataFrame:
    lags = np.round(np.arange(0.1, 0.71, 0.05), 3)
    gait = sample_gait("forward")
    runs = [gait_performance([robot_params("hdpe")], dataclasses.replace(gait, central_lag_s=float(lag)), n_strides=n_strides)
            for lag in lags]
    return pd.concat(runs, ignore_index=True).assign(central_lag_s=lags)


def mu_low_sweep(n_strides: int) -> pd.DataFrame:
    grid = np.round(np.arange(0.05, 0.995, 0.01), 3)
    parts = []
    for period in (3.0, 3.5):
        perf = gait_performance([robot_params("hdpe", mu_s_low=float(g)) for g in grid], sample_gait("forward", period),
                                n_strides=n_strides)
        parts.append(perf.assign(mu_s_low=grid, stride_period_s=period))
    return pd.concat(parts, ignore_index=True)


def front_lag_sweep(n_strides: int) -> pd.DataFrame:
    lags = np.round(np.arange(0.1, 0.51, 0.05), 3)
    parts = []
    for direction in ("forward", "backward"):
        gait = sample_gait(direction)
        runs = [gait_performance([robot_params("hdpe")], dataclasses.replace(gait, front_lag_s=float(lag)), n_strides=n_strides)
                for lag in lags]
        parts.append(pd.concat(runs, ignore_index=True).assign(front_lag_s=lags, direction=direction))
    return pd.concat(parts, ignore_index=True)


def plot(central: pd.DataFrame, mu_low: pd.DataFrame, front: pd.DataFrame, path: Path) -> None:
    from wormtrack.plots import new_figure

    fig, axes = new_figure(2, 3, figsize=(14, 7), layout="constrained", sharex="col")
    (a_speed, b_speed, c_speed), (a_slip, b_slip, c_slip) = axes
    a_speed.plot(central["central_lag_s"], 1e3 * central["speed_m_s"], "o-")
    a_speed.axhline(8.9, color="k", ls="--", lw=1)
    a_speed.set(title="HDPE forward: central actuator's lag", ylabel="speed (mm/s)")
    a_slip.plot(central["central_lag_s"], 100 * central["slip_fraction"], "o-")
    a_slip.set(xlabel="central_lag_s (s)", ylabel="slip (% of the stride)")
    for period, style in ((3.0, "-"), (3.5, "--")):
        rows = mu_low[mu_low["stride_period_s"] == period]
        held = rows["slip_fraction"] < 0.2
        b_speed.plot(rows["mu_s_low"][held], 1e3 * rows["speed_m_s"][held], style, color="C0", label=f"{period} s strides")
        b_slip.plot(rows["mu_s_low"], 100 * rows["slip_fraction"].clip(upper=1), style, color="C0")
    targets = [(name, speed, "-") for name, speed in PAPER_3S.items()] + [(n, v, "--") for n, v in PAPER_3P5S.items()]
    for i, (name, speed, style) in enumerate(targets):
        b_speed.axhline(1e3 * speed, color=f"C{i + 1}", ls=style, lw=1)
        b_speed.annotate(f"table 2: {name}", (0.06, 1e3 * speed), fontsize=7, va="bottom", color=f"C{i + 1}")
    b_speed.set(title="deflated casing's friction (anchors holding)", ylabel="speed (mm/s)")
    b_speed.legend(loc="upper right", fontsize=8)
    b_slip.set(xlabel="mu_s_low (mu_s_high = 1.0)", ylabel="slip (% of the stride)")
    for direction, color in (("forward", "C0"), ("backward", "C3")):
        rows = front[front["direction"] == direction]
        c_speed.plot(rows["front_lag_s"], 1e3 * rows["speed_m_s"], "o-", color=color, label=direction)
        c_slip.plot(rows["front_lag_s"], 100 * rows["slip_fraction"], "o-", color=color)
    for speed in (8.9, 7.0):
        c_speed.axhline(speed, color="k", ls="--", lw=1)
    c_speed.set(title="HDPE: front anchor's lag", ylabel="speed (mm/s)")
    c_speed.legend(fontsize=8)
    c_slip.set(xlabel="front_lag_s (s)", ylabel="slip (% of the stride)")
    for ax in (a_slip, b_slip, c_slip):
        ax.axhline(20, color="r", ls=":", lw=1)
        ax.set_ylim(0, 60)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "reports" / "sweep_samples")
    parser.add_argument("--json", help="write the figures to this JSON file")
    parser.add_argument("--strides", type=int, default=6, help="strides per simulated run (the first is left out)")
    args = parser.parse_args(argv)
    central, mu_low, front = central_lag_sweep(args.strides), mu_low_sweep(args.strides), front_lag_sweep(args.strides)
    pd.set_option("display.width", 160)
    print("1. central_lag_s, HDPE forward (speed mm/s, slip % of the stride)")
    print(central.assign(speed_mm_s=1e3 * central["speed_m_s"], slip_pct=100 * central["slip_fraction"])
          [["central_lag_s", "speed_mm_s", "slip_pct"]].round(2).to_string(index=False))
    print("\n2. mu_s_low (mu_s_high 1.0): slowest speed with holding anchors (slip < 20 %)")
    lowest = {}
    for period, rows in mu_low.groupby("stride_period_s"):
        held = rows[rows["slip_fraction"] < 0.2]
        best = held.loc[held["speed_m_s"].idxmin()]
        lowest[period] = float(best["speed_m_s"])
        print(f"   {period} s strides: {1e3 * best['speed_m_s']:.2f} mm/s at mu_s_low {best['mu_s_low']:.2f} "
              f"(slip {100 * best['slip_fraction']:.1f} %); mu_s_low 0.05: {1e3 * rows['speed_m_s'].iloc[0]:.2f} mm/s")
    print("\n3. front_lag_s, HDPE (speed mm/s, slip % of the stride)")
    print(front.assign(speed_mm_s=1e3 * front["speed_m_s"], slip_pct=100 * front["slip_fraction"])
          .pivot(index="front_lag_s", columns="direction", values=["speed_mm_s", "slip_pct"]).round(2).to_string())
    presets = surface_speeds(n_strides=args.strides)
    presets["within_5pct"] = presets["ratio"].sub(1).abs() < 0.05
    presets["anchors_hold"] = presets["slip_fraction"] < 0.2
    print("\nThe presets (wormtrack.synth.SURFACES) against table 2:")
    print(presets.assign(speed_mm_s=1e3 * presets["speed_m_s"], paper_mm_s=1e3 * presets["paper_speed_m_s"],
                         slip_pct=100 * presets["slip_fraction"])
          [["surface", "direction", "stride_period_s", "speed_mm_s", "paper_mm_s", "ratio", "slip_pct", "within_5pct",
            "anchors_hold"]].round(3).to_string(index=False))
    figure = args.out / "sweep_samples.png"
    plot(central, mu_low, front, figure)
    print(f"\nfigure: {figure}")
    if args.json:
        save_json(args.json, {"central_lag": central.to_dict("records"), "mu_s_low": mu_low.to_dict("records"),
                              "front_lag": front.to_dict("records"), "slowest_holding_m_s": lowest,
                              "presets": presets.to_dict("records"), "surfaces": sorted(SURFACES)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
