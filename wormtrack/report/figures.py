"""Figures of a surface-comparison report. Each takes data and returns the Figure."""

from __future__ import annotations

import math
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

__all__ = ["plot_surface_bars", "plot_trajectory_grid", "plot_speed_vs_length", "row_label"]

_FORWARD_COLOR = "tab:blue"
_BACKWARD_COLOR = "tab:orange"
_QUANTITIES = (
    ("period_s", "stride period (s)", 1.0, "paper_period_s"),
    ("length_m", "stride length (mm)", 1e3, "paper_length_m"),
    ("speed_m_s", "speed (mm/s)", 1e3, "paper_speed_m_s"),
)


def row_label(surface: str, direction: int) -> str:
    return f"{surface} {'fwd' if direction > 0 else 'bwd'}"


def _empty(fig, ax, text: str):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_axis_off()
    return fig


def plot_surface_bars(table: pd.DataFrame, *, ax=None):
    """Bars of mean stride period, length and speed per surface and direction, ± one std.

    ``table`` is the report's table (:func:`~wormtrack.report.surface_table`); when
    it has the ``paper_*`` columns the paper's values are drawn as black diamonds.
    ``ax`` may be a sequence of three axes.
    """
    if ax is None:
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    else:
        axes = list(ax)
        fig = axes[0].figure
    if table.empty:
        for a in axes[1:]:
            a.set_axis_off()
        return _empty(fig, axes[0], "no strides to compare")
    labels = [row_label(s, d) for s, d in zip(table["surface"], table["direction"])]
    x = np.arange(len(table))
    colors = [_FORWARD_COLOR if d > 0 else _BACKWARD_COLOR for d in table["direction"]]
    for a, (name, ylabel, scale, paper) in zip(axes, _QUANTITIES):
        mean = table[f"{name}_mean"].to_numpy(dtype=float) * scale
        std = np.nan_to_num(table[f"{name}_std"].to_numpy(dtype=float) * scale)
        a.bar(x, mean, yerr=std, color=colors, alpha=0.85, capsize=3, error_kw={"elinewidth": 1})
        if paper in table.columns and table[paper].notna().any():
            a.plot(x, table[paper].to_numpy(dtype=float) * scale, "kD", ms=5, label="paper (table 2)")
            a.legend(fontsize=8, loc="best")
        a.set_xticks(x, labels, rotation=40, ha="right", fontsize=8)
        a.set_ylabel(ylabel)
        a.grid(axis="y", alpha=0.3)
    if ax is None:
        # Fixed margins (room for the slanted labels) instead of tight_layout's extra draw.
        fig.subplots_adjust(left=0.05, right=0.99, bottom=0.27, top=0.97, wspace=0.25)
    return fig


def plot_trajectory_grid(trajectories: Mapping[str, pd.DataFrame], *, titles: Mapping[str, str] | None = None,
                         columns: int = 4):
    """Small multiples: back, front and centre-of-mass positions (mm) against time, one panel per video.

    ``trajectories`` maps a video's name to its ``t_s, back_x_m, front_x_m[, cm_x_m]``
    table (the analysis' trajectory.csv).
    """
    names = [n for n, t in trajectories.items() if t is not None and len(t)]
    if not names:
        fig, ax = plt.subplots(figsize=(6, 2.5))
        return _empty(fig, ax, "no trajectories")
    columns = max(1, min(columns, len(names)))
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.4 * columns, 2.3 * rows + 0.4), squeeze=False)
    for a, name in zip(axes.flat, names):
        frame = trajectories[name]
        t = frame["t_s"].to_numpy(dtype=float)
        for column, color, label, width in (("back_x_m", "tab:blue", "back", 0.9), ("front_x_m", "tab:red", "front", 0.9),
                                            ("cm_x_m", "m", "CM", 1.3)):
            if column in frame.columns:
                a.plot(t, frame[column].to_numpy(dtype=float) * 1e3, color=color, lw=width, label=label)
        a.set_title((titles or {}).get(name, name), fontsize=8)
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    for a in list(axes.flat)[len(names):]:
        a.set_axis_off()
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.supxlabel("time (s)", fontsize=9)
    fig.supylabel("displacement (mm)", fontsize=9)
    # Fixed margins: tight_layout would draw the whole grid once more just to measure it.
    height_in = fig.get_size_inches()[1]
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.6 / height_in, top=1 - 0.3 / height_in, wspace=0.28, hspace=0.45)
    return fig


def plot_speed_vs_length(strides: pd.DataFrame, *, ax=None):
    """Every stride's speed against its length, one colour per surface; circles forward, triangles backward."""
    fig, ax = (plt.subplots(figsize=(6.5, 4.5), layout="constrained") if ax is None else (ax.figure, ax))
    if strides.empty:
        return _empty(fig, ax, "no strides")
    palette = plt.get_cmap("tab10")
    for i, (surface, group) in enumerate(strides.groupby("surface", sort=False)):
        for direction, marker in ((1, "o"), (-1, "^")):
            part = group[group["direction"] == direction]
            if len(part):
                ax.scatter(part["length_m"] * 1e3, part["speed_m_s"] * 1e3, s=18, marker=marker, color=palette(i % 10),
                           alpha=0.75, label=row_label(surface, direction))
    ax.set_xlabel("stride length (mm)")
    ax.set_ylabel("stride speed (mm/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return fig
