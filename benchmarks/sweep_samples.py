"""Why the samples crawl as they do: the sample gait's speed and anchor slip over the choices the paper leaves open.

The samples (``datasets/samples``) must look like the paper's robot: anchors that hold
(figure 11; the anchored casing's slip under 20 % of the stride) and the speeds of
table 2. This script maps what the lumped model allows, with the sample robot
(``wormtrack.synth.SAMPLE_ROBOT``, ``SAMPLE_GAIT``, ``SAMPLE_PHASES_S``) unless a sweep changes a setting:

1. ``central_lag_s`` (HDPE forward): one lag for all actuators lets the central
   actuator's 18.6 N reach the anchored block faster than the free block follows;
   the anchors hold from about 0.4 s on.
2. the surface's friction (unmeasured except on HDPE) at 3.0 and 3.5 s strides: the
   anchor's grip ``mu_s_high`` (0.5 to 2.5), the deflated casing's ``mu_s_low`` as a
   fraction of it and the kinetic ratio (0.75, eq. 14, or 1.0). With holding anchors
   the stride is the spring's swing less what the free casing's friction holds back,
   and that friction cannot exceed the anchor's grip: the slowest holding crawl falls
   as the grip rises. Slip counts as the larger of the schedule's and the report's
   measure. With the grip at most HDPE's measured 1.0 (``SAMPLE_MAX_MU``) it is about
   5.7 mm/s at 3.0 s strides: foam (5.4) and wood (3.8) are not reached, wood only with a
   grip of about 2 or with anchors slipping some 60 % of the stride. Figure
   ``docs/samples_frontier.png`` (``wormtrack.plots.plot_sample_frontier``).
3. ``front_lag_s`` (HDPE both ways): the model is mirror-symmetric, so backward is as
   fast as forward unless the robot has an asymmetry; a slower front anchor slows
   backward strides by making the back anchor slip, beyond 20 % from 0.45 s on.

    python benchmarks/sweep_samples.py [--out DIR] [--docs PNG] [--json FILE] [--strides N]

Writes ``sweep_samples.png`` (the lags) into ``--out`` (default ``reports/sweep_samples``)
and the friction frontier into ``--docs`` (default ``docs/samples_frontier.png``, shown
in README). About 5 minutes on two idle cores.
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
from wormtrack.synth import (
    SAMPLE_MAX_MU,
    SAMPLE_MAX_SLIP_FRACTION,
    SURFACES,
    friction_sweep,
    gait_performance,
    robot_params,
    sample_gait,
    surface_speeds,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
# Table 2's rows as (stride period s, speed m/s).
PAPER = {"HDPE forward": (3.0, 0.0089), "HDPE backward": (3.0, 0.0070), "wood": (3.0, 0.0038), "foam": (3.0, 0.0054),
         "benchtop": (3.5, 0.0067), "aluminium, foam + HDPE": (3.5, 0.0058)}
GRIPS = np.round(np.arange(0.5, 2.51, 0.1), 3)


def central_lag_sweep(n_strides: int) -> pd.DataFrame:
    lags = np.round(np.arange(0.1, 0.71, 0.05), 3)
    gait = sample_gait("forward")
    runs = [gait_performance([robot_params("hdpe")], dataclasses.replace(gait, central_lag_s=float(lag)), n_strides=n_strides)
            for lag in lags]
    return pd.concat(runs, ignore_index=True).assign(central_lag_s=lags)


def surface_friction_sweep(n_strides: int) -> pd.DataFrame:
    sweep = pd.concat([friction_sweep(period, grips=GRIPS, mu_k_ratios=(0.75, 1.0), n_strides=n_strides)
                       for period in (3.0, 3.5)], ignore_index=True)
    # The samples' rule counts the larger of the schedule's slip and the report's measure (choose_friction).
    return sweep.assign(slip_fraction=sweep[["slip_fraction", "measured_slip_fraction"]].max(axis=1))


def slowest(sweep: pd.DataFrame, by: str, levels: np.ndarray, *, max_mu: float = np.inf,
            max_slip: float = np.inf) -> pd.DataFrame:
    """Per stride period, the slowest speed over runs with ``by`` at most each level (and within the limits)."""
    rows = []
    for period, runs in sweep.groupby("stride_period_s"):
        runs = runs[(runs["mu_s_high"] <= max_mu + 1e-9) & (runs["slip_fraction"] <= max_slip)]
        for level in levels:
            under = runs[runs[by] <= level + 1e-9]
            if len(under):
                rows.append({"stride_period_s": period, by: float(level), "speed_m_s": float(under["speed_m_s"].min())})
    return pd.DataFrame(rows, columns=["stride_period_s", by, "speed_m_s"])


def front_lag_sweep(n_strides: int) -> pd.DataFrame:
    lags = np.round(np.arange(0.1, 0.51, 0.05), 3)
    parts = []
    for direction in ("forward", "backward"):
        gait = sample_gait(direction)
        runs = [gait_performance([robot_params("hdpe")], dataclasses.replace(gait, front_lag_s=float(lag)), n_strides=n_strides)
                for lag in lags]
        parts.append(pd.concat(runs, ignore_index=True).assign(front_lag_s=lags, direction=direction))
    return pd.concat(parts, ignore_index=True)


def plot(central: pd.DataFrame, front: pd.DataFrame, path: Path) -> None:
    from wormtrack.plots import new_figure

    fig, axes = new_figure(2, 2, figsize=(10, 7), layout="constrained", sharex="col")
    (a_speed, c_speed), (a_slip, c_slip) = axes
    a_speed.plot(central["central_lag_s"], 1e3 * central["speed_m_s"], "o-")
    a_speed.axhline(8.9, color="k", ls="--", lw=1)
    a_speed.set(title="HDPE forward: central actuator's lag", ylabel="speed (mm/s)")
    a_slip.plot(central["central_lag_s"], 100 * central["slip_fraction"], "o-")
    a_slip.set(xlabel="central_lag_s (s)", ylabel="slip (% of the stride)")
    for direction, color in (("forward", "C0"), ("backward", "C3")):
        rows = front[front["direction"] == direction]
        c_speed.plot(rows["front_lag_s"], 1e3 * rows["speed_m_s"], "o-", color=color, label=direction)
        c_slip.plot(rows["front_lag_s"], 100 * rows["slip_fraction"], "o-", color=color)
    for speed in (8.9, 7.0):
        c_speed.axhline(speed, color="k", ls="--", lw=1)
    c_speed.set(title="HDPE: front anchor's lag", ylabel="speed (mm/s)")
    c_speed.legend(fontsize=8)
    c_slip.set(xlabel="front_lag_s (s)", ylabel="slip (% of the stride)")
    for ax in (a_slip, c_slip):
        ax.axhline(20, color="r", ls=":", lw=1)
        ax.set_ylim(0, 60)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def plot_frontier(sweep: pd.DataFrame, presets: pd.DataFrame, path: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    from wormtrack.plots import plot_sample_frontier

    by_slip = slowest(sweep, "slip_fraction", np.round(np.arange(0.0, 0.605, 0.01), 3), max_mu=SAMPLE_MAX_MU)
    by_grip = slowest(sweep, "mu_s_high", GRIPS, max_slip=SAMPLE_MAX_SLIP_FRACTION)
    # The presets' own grip and speed; the transition's and the incline's are not single presets.
    forward = presets[presets["direction"] == "forward"]
    fig = plot_sample_frontier(sweep, by_slip, by_grip, PAPER, forward, max_slip_fraction=SAMPLE_MAX_SLIP_FRACTION,
                               max_mu=SAMPLE_MAX_MU)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Small enough for the repository; the temporary name keeps a half-written PNG from replacing the old one.
    partial = path.with_name(path.stem + ".partial.png")
    fig.savefig(partial, dpi=72)
    partial.replace(path)
    return by_slip, by_grip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "reports" / "sweep_samples")
    parser.add_argument("--docs", type=Path, default=REPO_ROOT / "docs" / "samples_frontier.png",
                        help="where the friction frontier's figure goes")
    parser.add_argument("--json", help="write the figures to this JSON file")
    parser.add_argument("--strides", type=int, default=6, help="strides per simulated run (the first is left out)")
    args = parser.parse_args(argv)
    central, front = central_lag_sweep(args.strides), front_lag_sweep(args.strides)
    sweep = surface_friction_sweep(args.strides)
    pd.set_option("display.width", 160)
    print("1. central_lag_s, HDPE forward (speed mm/s, slip % of the stride)")
    print(central.assign(speed_mm_s=1e3 * central["speed_m_s"], slip_pct=100 * central["slip_fraction"])
          [["central_lag_s", "speed_mm_s", "slip_pct"]].round(2).to_string(index=False))
    print(f"\n2. surface friction: slowest speed with slip <= {SAMPLE_MAX_SLIP_FRACTION:.0%} of the stride (the larger of the "
          "schedule's and the report's measure), by grip mu_s_high")
    lowest = {}
    for period, runs in sweep.groupby("stride_period_s"):
        held = runs[runs["slip_fraction"] <= SAMPLE_MAX_SLIP_FRACTION]
        best = held.loc[held.groupby("mu_s_high")["speed_m_s"].idxmin()]
        lowest[period] = best[["mu_s_high", "mu_s_low", "mu_k_ratio", "speed_m_s", "slip_fraction"]].to_dict("records")
        print(f"   {period} s strides:")
        print(best.assign(speed_mm_s=1e3 * best["speed_m_s"], slip_pct=100 * best["slip_fraction"])
              [["mu_s_high", "mu_s_low", "mu_k_ratio", "speed_mm_s", "slip_pct"]].round(3).to_string(index=False))
        capped = runs[runs["mu_s_high"] <= SAMPLE_MAX_MU + 1e-9]
        for limit in (0.2, 0.3, 0.5):
            under = capped[capped["slip_fraction"] <= limit]
            print(f"   grip <= {SAMPLE_MAX_MU:g}, slip <= {limit:.0%}: slowest {1e3 * under['speed_m_s'].min():.2f} mm/s")
    print("\n3. front_lag_s, HDPE (speed mm/s, slip % of the stride)")
    print(front.assign(speed_mm_s=1e3 * front["speed_m_s"], slip_pct=100 * front["slip_fraction"])
          .pivot(index="front_lag_s", columns="direction", values=["speed_mm_s", "slip_pct"]).round(2).to_string())
    presets = surface_speeds(n_strides=args.strides)
    presets["within_5pct"] = presets["ratio"].sub(1).abs() < 0.05
    presets["anchors_hold"] = presets[["slip_fraction", "measured_slip_fraction"]].max(axis=1) <= SAMPLE_MAX_SLIP_FRACTION
    print("\nThe presets (wormtrack.synth.SURFACES) against table 2:")
    print(presets.assign(speed_mm_s=1e3 * presets["speed_m_s"], paper_mm_s=1e3 * presets["paper_speed_m_s"],
                         slip_pct=100 * presets["slip_fraction"], measured_slip_pct=100 * presets["measured_slip_fraction"])
          [["surface", "direction", "mu_s_high", "mu_s_low", "mu_k_ratio", "stride_period_s", "speed_mm_s", "paper_mm_s",
            "ratio", "slip_pct", "measured_slip_pct", "within_5pct", "anchors_hold"]].round(4).to_string(index=False))
    figure = args.out / "sweep_samples.png"
    plot(central, front, figure)
    by_slip, by_grip = plot_frontier(sweep, presets, args.docs)
    print(f"\nfigures: {figure}, {args.docs}")
    if args.json:
        save_json(args.json, {"central_lag": central.to_dict("records"), "front_lag": front.to_dict("records"),
                              "slowest_holding_by_grip": lowest, "slowest_by_slip": by_slip.to_dict("records"),
                              "presets": presets.to_dict("records"), "surfaces": sorted(SURFACES)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
