"""The fit's figure: measured vs simulated casings and the residuals."""

from __future__ import annotations

import pandas as pd

__all__ = ["plot_fit", "fit_title"]


def fit_title(result) -> str:
    """One line with the estimates, their intervals and the residual RMS."""
    parts = []
    for name in result.free:
        lo, hi = result.ci95[name]
        flag = "" if result.identifiable[name] else " (not identifiable)"
        parts.append(f"{name} = {result.values[name]:.4g} [{lo:.4g}, {hi:.4g}]{flag}")
    return "; ".join(parts) + f"\nresidual RMS {result.residual_rms_m * 1e3:.3f} mm, time offset {result.time_offset_s:+.3f} s"


def plot_fit(measured: pd.DataFrame, simulated: pd.DataFrame, *, ax=None, title: str | None = None):
    """Measured vs simulated positions of both casings (top) and the residuals (bottom).

    Parameters
    ----------
    measured, simulated : DataFrame
        ``t_s, back_x_m, front_x_m`` each, on the same times.
    ax : pair of Axes, optional
        Where to draw (positions, residuals); a new figure otherwise.
    title : str, optional

    Returns
    -------
    matplotlib Figure
    """
    import matplotlib.pyplot as plt

    from wormtrack.plots import BACK_COLOR, FRONT_COLOR

    if ax is None:
        fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    else:
        axes = list(ax)
        fig = axes[0].figure
    t = measured["t_s"].to_numpy()
    for column, color, label in (("back_x_m", BACK_COLOR, "back"), ("front_x_m", FRONT_COLOR, "front")):
        axes[0].plot(t, measured[column].to_numpy() * 1e3, ".", ms=2.5, color=color, alpha=0.5, label=f"{label} measured")
        axes[0].plot(simulated["t_s"], simulated[column].to_numpy() * 1e3, "-", lw=1.0, color=color,
                     label=f"{label} simulated")
        axes[1].plot(t, (simulated[column].to_numpy() - measured[column].to_numpy()) * 1e3, ".", ms=2.5, color=color,
                     label=label)
    axes[0].set_ylabel("position (mm)")
    axes[0].legend(loc="best", fontsize=8, ncol=2)
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[1].set_ylabel("simulated − measured (mm)")
    axes[1].set_xlabel("video time (s)")
    for a in axes:
        a.grid(alpha=0.3)
    if title:
        axes[0].set_title(title, fontsize=8)
    fig.tight_layout()
    return fig
