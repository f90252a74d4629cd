"""The look of a report shared by its figures and its page: one colour per group, labels, resolution.

Not plotting (the figures are :mod:`wormtrack.plots`' ``plot_surface_bars``,
``plot_speed_vs_length`` and ``plot_trajectory_grid``): the colour of each surface and
direction, the short labels, the one minus sign, and the resolution the page embeds.
"""

from __future__ import annotations

import re

import matplotlib
import pandas as pd
from matplotlib.colors import to_hex

from wormtrack.errors import InputError

__all__ = ["row_label", "group_colors", "colors_for", "display_minus", "FIGURE_DPI"]

FIGURE_DPI = 110
"""Resolution of the PNG figures the page embeds (pixels per inch)."""

# One hue per surface, dark for forward and light for backward (tab20's pairs). Blue, red
# and pink are left out: they are the back casing, front casing and centre of mass of the
# trajectory figures, and a colour must mean one thing on the page.
_TAB20, _TAB20B = matplotlib.colormaps["tab20"], matplotlib.colormaps["tab20b"]
_SURFACE_PAIRS = tuple(
    (to_hex(_TAB20(2 * i)), to_hex(_TAB20(2 * i + 1))) for i in (1, 2, 4, 5, 7, 8, 9)
) + tuple((to_hex(_TAB20B(4 * i)), to_hex(_TAB20B(4 * i + 2))) for i in range(5))


def display_minus(text: str) -> str:
    """``text`` with the hyphen-minus of every negative number replaced by U+2212, the page's one minus sign.

    Parameters
    ----------
    text : str
        Text to show (a number, a label); anything else is converted with ``str``.
    """
    return re.sub(r"(?<![\w.])-(?=\.?\d)", "\u2212", str(text))


def row_label(surface: str, direction: int) -> str:
    """Short label of a surface and direction group in figures ('HDPE fwd', 'wood bwd').

    Parameters
    ----------
    surface : str
        The group's surface label.
    direction : int
        +1 forward, -1 backward.
    """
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


def colors_for(colors, pairs) -> dict:
    """``colors`` when given (it must cover every group drawn), else a mapping made from ``pairs``.

    Parameters
    ----------
    colors : mapping or None
        ``(surface, direction) -> colour`` (:func:`group_colors`).
    pairs : iterable of (surface, direction)
        The groups a figure draws.

    Raises
    ------
    InputError
        ``colors`` lacks one of the groups.
    """
    pairs = [(str(s), 1 if int(d) > 0 else -1) for s, d in pairs]
    if colors is None:
        return group_colors(pairs)
    missing = [p for p in pairs if p not in colors]
    if missing:
        raise InputError(f"`colors` has no entry for {', '.join(f'{s} {d:+d}' for s, d in dict.fromkeys(missing))}")
    return colors


