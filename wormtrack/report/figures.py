"""Figures of a surface-comparison report. Each takes data and returns the Figure."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg", force=False)

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import to_hex

from wormtrack.errors import InputError

__all__ = ["plot_surface_bars", "plot_trajectory_grid", "plot_speed_vs_length", "row_label", "group_colors",
           "display_minus", "FIGURE_DPI", "FIGURE_WIDTH_IN", "GRID_WIDTH_IN"]

FIGURE_DPI = 110
"""Resolution of the PNG figures the page embeds (pixels per inch)."""

# One hue per surface, dark for forward and light for backward (tab20's pairs). Blue, red
# and pink are left out: they are the back casing, front casing and centre of mass of the
# trajectory figures, and a colour must mean one thing on the page.
_SURFACE_PAIRS = tuple(
    (to_hex(plt.get_cmap("tab20")(2 * i)), to_hex(plt.get_cmap("tab20")(2 * i + 1))) for i in (1, 2, 4, 5, 7, 8, 9)
) + tuple((to_hex(plt.get_cmap("tab20b")(4 * i)), to_hex(plt.get_cmap("tab20b")(4 * i + 2))) for i in range(5))
_FONT_PT = 10
FIGURE_WIDTH_IN = 10.0
"""Widest figure of the report (inches); at :data:`FIGURE_DPI` it fits the page's 1168 px column unshrunk."""
GRID_WIDTH_IN = 7.8
"""Width of the trajectory grid (inches): at :data:`FIGURE_DPI` it fits the 868 px column of a
900 px window unshrunk, so its 10 pt labels stay 11 px tall (capitals) at every width."""
_QUANTITIES = (
    ("period_s", "stride period (s)", 1.0, "paper_period_s"),
    ("length_m", "stride length (mm)", 1e3, "paper_length_m"),
    ("speed_m_s", "speed (mm/s)", 1e3, "paper_speed_m_s"),
)


def display_minus(text: str) -> str:
    """``text`` with the hyphen-minus of every negative number replaced by U+2212, the page's one minus sign."""
    return re.sub(r"(?<![\w.])-(?=\.?\d)", "\u2212", str(text))


def row_label(surface: str, direction: int) -> str:
    """Short label of a surface and direction group in figures ('HDPE fwd', 'wood bwd')."""
    return display_minus(f"{surface} {'fwd' if direction > 0 else 'bwd'}")


def group_colors(groups) -> dict[tuple[str, int], str]:
    """One colour per surface and direction group, to be shared by every figure and table of a report.

    Parameters
    ----------
    groups : DataFrame or iterable of (surface, direction)
        The groups in display order (a report table's ``surface`` and ``direction``
        columns, or pairs). Each surface gets one hue, dark forward and light backward,
        in order of first appearance; after twelve surfaces the hues repeat.

    Returns
    -------
    dict
        ``(surface, direction) -> '#rrggbb'``; direction is +1 or -1.
    """
    if isinstance(groups, pd.DataFrame):
        groups = zip(groups["surface"], groups["direction"])
    pairs = [(str(s), 1 if int(d) > 0 else -1) for s, d in groups]
    surfaces = list(dict.fromkeys(s for s, _ in pairs))
    colors = {}
    for surface, direction in pairs:
        dark, light = _SURFACE_PAIRS[surfaces.index(surface) % len(_SURFACE_PAIRS)]
        colors[(surface, direction)] = dark if direction > 0 else light
    return colors


def _colors_for(colors, pairs) -> dict:
    """``colors`` when given (it must cover every group drawn), else a mapping made from ``pairs``."""
    pairs = [(str(s), 1 if int(d) > 0 else -1) for s, d in pairs]
    if colors is None:
        return group_colors(pairs)
    missing = [p for p in pairs if p not in colors]
    if missing:
        raise InputError(f"colors has no entry for {', '.join(f'{s} {d:+d}' for s, d in dict.fromkeys(missing))}")
    return colors


def _empty(fig, ax, text: str):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4", fontsize=_FONT_PT + 1)
    ax.set_axis_off()
    return fig


def plot_surface_bars(table: pd.DataFrame, *, colors: Mapping[tuple[str, int], str] | None = None, ax=None):
    """Bars of mean stride period, length and speed per surface and direction, ± one std.

    Parameters
    ----------
    table : DataFrame
        The report's table (:func:`~wormtrack.report.surface_table`); when it has the
        ``paper_*`` columns the paper's values are drawn as black diamonds.
    colors : mapping, optional
        ``(surface, direction) -> colour`` (:func:`group_colors`), shared with the
        report's other figures; default made from ``table``.
    ax : sequence of three Axes, optional
        Where to draw period, length and speed; default a new figure, one panel above
        the other.

    Returns
    -------
    Figure
    """
    if ax is None:
        fig, axes = plt.subplots(3, 1, figsize=(FIGURE_WIDTH_IN, 7.6), sharex=True)
    else:
        axes = list(ax)
        fig = axes[0].figure
    if table.empty:
        for a in axes[1:]:
            a.set_axis_off()
        return _empty(fig, axes[0], "no strides to compare")
    pairs = list(zip(table["surface"], table["direction"]))
    colors = _colors_for(colors, pairs)
    labels = [row_label(s, d) for s, d in pairs]
    x = np.arange(len(table))
    bar_colors = [colors[(str(s), 1 if d > 0 else -1)] for s, d in pairs]
    has_paper = False
    for a, (name, ylabel, scale, paper) in zip(axes, _QUANTITIES):
        mean = table[f"{name}_mean"].to_numpy(dtype=float) * scale
        std = np.nan_to_num(table[f"{name}_std"].to_numpy(dtype=float) * scale)
        a.bar(x, mean, yerr=std, color=bar_colors, capsize=3, error_kw={"elinewidth": 1})
        if paper in table.columns and table[paper].notna().any():
            has_paper = True
            a.plot(x, table[paper].to_numpy(dtype=float) * scale, "kD", ms=5, label="paper (table 2)")
        a.set_ylabel(ylabel, fontsize=_FONT_PT + 1)
        a.tick_params(labelsize=_FONT_PT)
        a.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x, labels, rotation=20, ha="right", fontsize=_FONT_PT)
    if has_paper:
        # Above the panels, not inside one: no corner of a bar chart is reliably empty.
        fig.legend(*axes[0].get_legend_handles_labels(), loc="upper right", fontsize=_FONT_PT, frameon=False,
                   bbox_to_anchor=(0.99, 1.0))
    if ax is None:
        # Fixed margins (room for the slanted labels) instead of tight_layout's extra draw.
        fig.subplots_adjust(left=0.08, right=0.99, bottom=0.15, top=0.95, hspace=0.12)
    return fig


def plot_trajectory_grid(trajectories: Mapping[str, pd.DataFrame], *, titles: Mapping[str, str] | None = None,
                         groups: Mapping[str, tuple[str, int]] | None = None,
                         colors: Mapping[tuple[str, int], str] | None = None, columns: int = 2):
    """Small multiples: back, front and centre-of-mass positions (mm) against time, one panel per video.

    Parameters
    ----------
    trajectories : mapping
        A video's name -> its ``t_s, back_x_m, front_x_m[, cm_x_m]`` table (the
        analysis' trajectory.csv).
    titles : mapping, optional
        A video's name -> its panel's title (default the name).
    groups : mapping, optional
        A video's name -> its ``(surface, direction)`` group: the panel's top edge
        takes the group's colour. Videos without a group (or with direction 0)
        keep a plain frame.
    colors : mapping, optional
        ``(surface, direction) -> colour`` (:func:`group_colors`); default made from
        ``groups``.
    columns : int
        Panels per row.

    Returns
    -------
    Figure
    """
    from wormtrack.plots import BACK_COLOR, CM_COLOR, FRONT_COLOR

    names = [n for n, t in trajectories.items() if t is not None and len(t)]
    if not names:
        fig, ax = plt.subplots(figsize=(6, 2.5))
        return _empty(fig, ax, "no trajectories")
    grouped = {n: (str(g[0]), int(g[1])) for n, g in (groups or {}).items() if g is not None and g[1] in (1, -1)}
    colors = _colors_for(colors, list(grouped.values()))
    columns = max(1, min(columns, len(names)))
    rows = math.ceil(len(names) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(GRID_WIDTH_IN * columns / 2, 2.6 * rows + 0.9), squeeze=False)
    for a, name in zip(axes.flat, names):
        frame = trajectories[name]
        t = frame["t_s"].to_numpy(dtype=float)
        for column, color, label, width in (("back_x_m", BACK_COLOR, "back casing", 0.9),
                                            ("front_x_m", FRONT_COLOR, "front casing", 0.9),
                                            ("cm_x_m", CM_COLOR, "centre of mass", 1.3)):
            if column in frame.columns:
                a.plot(t, frame[column].to_numpy(dtype=float) * 1e3, color=color, lw=width, label=label)
        a.set_title(display_minus((titles or {}).get(name, name)), fontsize=_FONT_PT + 1)
        if name in grouped:
            a.spines["top"].set_color(colors[grouped[name]])
            a.spines["top"].set_linewidth(5)
        a.tick_params(labelsize=_FONT_PT)
        a.grid(alpha=0.3)
    for a in list(axes.flat)[len(names):]:
        a.set_axis_off()
    height_in = fig.get_size_inches()[1]
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="upper center", ncol=3, fontsize=_FONT_PT + 1, frameon=False,
               bbox_to_anchor=(0.5, 1.0))
    fig.supxlabel("time (s)", fontsize=_FONT_PT + 1)
    fig.supylabel("displacement (mm)", fontsize=_FONT_PT + 1)
    # Fixed margins: tight_layout would draw the whole grid once more just to measure it.
    fig.subplots_adjust(left=0.11, right=0.98, bottom=0.55 / height_in, top=1 - 0.65 / height_in, wspace=0.25, hspace=0.6)
    return fig


def plot_speed_vs_length(strides: pd.DataFrame, *, colors: Mapping[tuple[str, int], str] | None = None, ax=None):
    """Every stride's speed against its length, one colour per surface and direction; circles forward, triangles backward.

    Parameters
    ----------
    strides : DataFrame
        Stride table with ``surface``, ``direction``, ``length_m`` and ``speed_m_s``.
    colors : mapping, optional
        ``(surface, direction) -> colour`` (:func:`group_colors`), shared with the
        report's other figures; default made from ``strides``.
    ax : Axes, optional
        Where to draw; default a new figure, legend outside the axes on the right.

    Returns
    -------
    Figure
    """
    fig, ax = (plt.subplots(figsize=(FIGURE_WIDTH_IN * 0.8, 4.8), layout="constrained") if ax is None else (ax.figure, ax))
    if strides.empty:
        return _empty(fig, ax, "no strides")
    pairs = list(dict.fromkeys(zip(strides["surface"].astype(str), np.where(strides["direction"] > 0, 1, -1))))
    colors = _colors_for(colors, pairs)
    for surface, direction in pairs:
        part = strides[(strides["surface"].astype(str) == surface) & (np.sign(strides["direction"]) == direction)]
        ax.scatter(part["length_m"] * 1e3, part["speed_m_s"] * 1e3, s=22, marker="o" if direction > 0 else "^",
                   color=colors[(surface, int(direction))], alpha=0.85, label=row_label(surface, direction))
    ax.set_xlabel("stride length (mm)", fontsize=_FONT_PT + 1)
    ax.set_ylabel("stride speed (mm/s)", fontsize=_FONT_PT + 1)
    ax.tick_params(labelsize=_FONT_PT)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=_FONT_PT, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig
