"""Every plot wormtrack draws: each takes data (and ``ax=None``) and returns the Figure.

The functions compute nothing beyond what a plot needs. Figures are built with
:class:`matplotlib.figure.Figure` directly, not through pyplot, so importing this
module or drawing a plot leaves the caller's backend and pyplot's figure list alone
(a notebook keeps its inline backend); show one with ``display(fig)`` or save it with
``fig.savefig``. Result objects' ``.plot()`` methods call these functions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = [
    "new_figure", "plot_anchor_positions", "plot_gait_diagram", "plot_simulation", "plot_phase_sweep",
    "plot_frequency_sweep", "plot_convention_sweep", "plot_sample_frontier", "plot_fit", "fit_title",
]

BACK_COLOR = "tab:blue"
FRONT_COLOR = "tab:red"
CM_COLOR = "m"


# --- simulate


def plot_simulation(frame: pd.DataFrame, *, zoom_s: tuple[float, float] | None = None, title: str | None = None):
    """Figure 7(a,b): positions and velocities of both blocks, with close-ups.

    Parameters
    ----------
    frame : DataFrame
        The columns of :meth:`wormtrack.simulate.SimResult.to_frame`
        (:data:`wormtrack.schema.SIMULATION_COLUMNS`).
    zoom_s : (float, float), optional
        The close-up window, s (default: the last 3 s).
    title : str, optional
        The figure's title.

    Returns
    -------
    matplotlib Figure
    """
    t = frame["t_s"].to_numpy()
    if zoom_s is None:
        zoom_s = (max(t[0], t[-1] - 3.0), t[-1])
    fig, axes = new_figure(2, 2, figsize=(11, 6.5), gridspec_kw={"width_ratios": [2.2, 1]})
    window = (t >= zoom_s[0]) & (t <= zoom_s[1])
    for column, (ax_full, ax_zoom) in zip(("x", "v"), axes):
        for ax, mask in ((ax_full, slice(None)), (ax_zoom, window)):
            if column == "x":
                ax.plot(t[mask], frame["back_x_m"].to_numpy()[mask], color=BACK_COLOR, label="x1 (back)")
                ax.plot(t[mask], frame["front_x_m"].to_numpy()[mask], color=FRONT_COLOR, label="x2 (front)")
                ax.plot(t[mask], frame["cm_x_m"].to_numpy()[mask], color=CM_COLOR, lw=1.2, label="x_CM")
                ax.set_ylabel("displacement (m)")
            else:
                ax.plot(t[mask], frame["back_v_m_s"].to_numpy()[mask], color=BACK_COLOR, lw=0.8, label="v1 (back)")
                ax.plot(t[mask], frame["front_v_m_s"].to_numpy()[mask], color=FRONT_COLOR, lw=0.8, label="v2 (front)")
                ax.set_ylabel("velocity (m/s)")
            ax.grid(alpha=0.3)
        ax_full.axvspan(*zoom_s, color="0.85", zorder=0)
        ax_zoom.set_title("close-up", fontsize=9)
    axes[0, 0].legend(loc="best", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_phase_sweep(table: pd.DataFrame, *, ax=None, mark_phi_rad: float | None = None):
    """Figure 7(d): x1 and x2 after the run versus the phase difference φ.

    Parameters
    ----------
    table : DataFrame
        ``phi_rad, x1_final_m, x2_final_m``, as :func:`wormtrack.sweeps.phase_sweep` returns.
    ax : Axes, optional
        Where to draw; a new figure otherwise.
    mark_phi_rad : float, optional
        A phase to mark with a vertical line, rad.

    Returns
    -------
    matplotlib Figure
    """
    fig, ax = _figure(ax, (7, 4))
    phi_pi = table["phi_rad"].to_numpy() / np.pi
    ax.plot(phi_pi, table["x1_final_m"], "o-", ms=3, color=BACK_COLOR, label="x1 (back)")
    ax.plot(phi_pi, table["x2_final_m"], "s-", ms=3, color=FRONT_COLOR, label="x2 (front)", alpha=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    if mark_phi_rad is not None:
        ax.axvline(mark_phi_rad / np.pi, color="0.5", ls="--", lw=1, label=f"φ = {mark_phi_rad / np.pi:.2f}π")
    ax.set_xlabel("phase difference φ (π rad)")
    ax.set_ylabel("final displacement (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_frequency_sweep(table: pd.DataFrame, *, value: str = "x1_final_m", ax=None):
    """Figure 7(c): a heat map of the final displacement over the two input frequencies.

    Parameters
    ----------
    table : DataFrame
        ``fa_freq_hz, friction_freq_hz`` and ``value``, as :func:`wormtrack.sweeps.frequency_sweep` returns.
    value : str
        The column shown.
    ax : Axes, optional
        Where to draw; a new figure otherwise.

    Returns
    -------
    matplotlib Figure
    """
    fig, ax = _figure(ax, (6.5, 5))
    grid = table.pivot(index="friction_freq_hz", columns="fa_freq_hz", values=value)
    fa = 2 * np.pi * grid.columns.to_numpy()
    fr = 2 * np.pi * grid.index.to_numpy()
    limit = float(np.nanmax(np.abs(grid.to_numpy()))) or 1.0
    mesh = ax.pcolormesh(fa / np.pi, fr / np.pi, grid.to_numpy(), shading="nearest", cmap="RdBu_r", vmin=-limit, vmax=limit)
    fig.colorbar(mesh, ax=ax, label=f"{value.replace('_final_m', '')} after the run (m)")
    ax.set_xlabel("fa frequency (π rad/s)")
    ax.set_ylabel("friction frequency (π rad/s)")
    return fig


def plot_convention_sweep(table: pd.DataFrame, *, target_m: float = 2.4):
    """Centre-of-mass travel over fa phase x duty cycle, one panel per lagging anchor.

    The contour marks the readings that give ``target_m`` (figure 7(a)'s 2.4 m).

    Parameters
    ----------
    table : DataFrame
        ``lagging_anchor, duty, fa_phase_rad, x_cm_final_m``, as
        :func:`wormtrack.sweeps.convention_sweep` returns.
    target_m : float
        The travel the contour marks, m.

    Returns
    -------
    matplotlib Figure
    """
    anchors = list(dict.fromkeys(table["lagging_anchor"]))
    fig, axes = new_figure(1, len(anchors), figsize=(5.5 * len(anchors), 4.2), squeeze=False, sharey=True)
    limit = float(np.abs(table["x_cm_final_m"]).max()) or 1.0
    for ax, anchor in zip(axes[0], anchors):
        grid = table[table["lagging_anchor"] == anchor].pivot(index="duty", columns="fa_phase_rad", values="x_cm_final_m")
        phase_pi = grid.columns.to_numpy() / np.pi
        mesh = ax.pcolormesh(phase_pi, grid.index, grid.to_numpy(), shading="nearest", cmap="RdBu_r", vmin=-limit, vmax=limit)
        if grid.shape[0] > 1 and grid.shape[1] > 1:
            ax.contour(phase_pi, grid.index, grid.to_numpy(), levels=[target_m], colors="k", linewidths=1.2)
        ax.set_title(f"{anchor} anchor lags")
        ax.set_xlabel("phase of fa (π rad)")
    axes[0, 0].set_ylabel("duty cycle of the friction waves")
    fig.colorbar(mesh, ax=axes[0].tolist(), label=f"x_CM after the run (m); contour: {target_m} m")
    return fig


# --- fit


def plot_sample_frontier(sweep: pd.DataFrame, slip_frontier: pd.DataFrame, grip_frontier: pd.DataFrame,
                         paper: Mapping[str, tuple[float, float]], presets: pd.DataFrame, *,
                         max_slip_fraction: float, max_mu: float):
    """How slow the samples' robot can crawl: speed against anchor slip and against the anchor's grip.

    Left: every run of a friction sweep (grip up to ``max_mu``) by its anchors' slip,
    with the slowest speed reached at each slip; right: the slowest speed with holding
    anchors against the grip, with the presets. Table 2's speeds are lines.

    Parameters
    ----------
    sweep : DataFrame
        :func:`wormtrack.synth.friction_sweep` rows (``stride_period_s``, ``mu_s_high``,
        ``slip_fraction``, ``speed_m_s``), one or two stride periods.
    slip_frontier : DataFrame
        ``stride_period_s, slip_fraction, speed_m_s``: the slowest speed with slip at most that.
    grip_frontier : DataFrame
        ``stride_period_s, mu_s_high, speed_m_s``: the slowest speed with holding anchors at that grip.
    paper : mapping
        Label -> (stride period s, speed m/s) of table 2's rows.
    presets : DataFrame
        ``surface, stride_period_s, mu_s_high, speed_m_s`` of the surface presets.
    max_slip_fraction : float
        The samples' slip limit (a fraction of the stride), drawn as a line.
    max_mu : float
        The samples' largest grip, drawn as a line.

    Returns
    -------
    Figure
    """
    fig, (by_slip, by_grip) = new_figure(1, 2, figsize=(11, 4.6), layout="constrained", sharey=True)
    periods = sorted(set(sweep["stride_period_s"]))
    styles = {period: (f"C{i}", "-" if i == 0 else "--") for i, period in enumerate(periods)}
    for period, (color, style) in styles.items():
        runs = sweep[(sweep["stride_period_s"] == period) & (sweep["mu_s_high"] <= max_mu + 1e-9)]
        by_slip.plot(100 * runs["slip_fraction"], 1e3 * runs["speed_m_s"], ".", ms=2, color=color, alpha=0.25)
        edge = slip_frontier[slip_frontier["stride_period_s"] == period]
        by_slip.plot(100 * edge["slip_fraction"], 1e3 * edge["speed_m_s"], style, color=color, lw=2,
                     label=f"{period:g} s strides: slowest")
        grip = grip_frontier[grip_frontier["stride_period_s"] == period]
        by_grip.plot(grip["mu_s_high"], 1e3 * grip["speed_m_s"], style, color=color, lw=2,
                     label=f"{period:g} s strides, slip ≤ {max_slip_fraction:.0%}")
        chosen = presets[presets["stride_period_s"] == period]
        by_grip.plot(chosen["mu_s_high"], 1e3 * chosen["speed_m_s"], "*", ms=10, color=color, mec="k")
    for label, (period, speed) in paper.items():
        color, style = styles.get(period, ("k", ":"))
        for ax in (by_slip, by_grip):
            ax.axhline(1e3 * speed, color=color, ls=":", lw=1)
        by_grip.annotate(f"table 2: {label}", (by_grip.get_xlim()[1], 1e3 * speed), fontsize=7, color=color,
                         ha="right", va="bottom")
    by_slip.axvline(100 * max_slip_fraction, color="r", ls="--", lw=1)
    by_slip.axvline(20, color="r", lw=1)
    by_slip.set(xlabel="anchors' slip (% of the stride)", ylabel="speed (mm/s)", xlim=(0, 60),
                title=f"every run with a grip up to {max_mu:g}")
    by_slip.legend(fontsize=8, loc="upper right")
    by_grip.axvline(max_mu, color="r", ls="--", lw=1)
    by_grip.set(xlabel="anchor's grip mu_s_high (casing and kinetic ratio free)",
                title="slowest crawl with holding anchors (stars: the presets)")
    by_grip.legend(fontsize=8, loc="lower left")
    for ax in (by_slip, by_grip):
        ax.grid(alpha=0.3)
    return fig


def fit_title(result) -> str:
    """One line with the estimates, their intervals and the residual RMS.

    Parameters
    ----------
    result : FitResult
        A fit of :func:`wormtrack.fit.fit_model`.
    """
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
        Drawn above the positions (:func:`fit_title` makes one of a fit).

    Returns
    -------
    matplotlib Figure
    """
    if ax is None:
        fig, axes = new_figure(2, 1, figsize=(11, 6.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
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


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float], layout: str | None = None, **subplots):
    """A pyplot-free Figure and its axes: ``Figure.subplots(nrows, ncols, **subplots)``.

    Parameters
    ----------
    nrows, ncols : int
        The grid of axes.
    figsize : (float, float)
        Width and height in inches.
    layout : str, optional
        Matplotlib's layout engine (``"constrained"``, ``"tight"``).
    **subplots
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``squeeze``,
        ``gridspec_kw``).
    """
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(nrows, ncols, **subplots)


def _figure(ax, size):
    if ax is None:
        return new_figure(figsize=size)
    return ax.figure, ax


# --- anchors


def plot_anchor_positions(positions: pd.DataFrame, intervals: pd.DataFrame | None = None, *, ax=None,
                          title: str | None = None):
    """Figure 11 for any number of anchors: each anchor's position along the travel axis over time, stances thick.

    Parameters
    ----------
    positions : DataFrame
        Anchor positions (:data:`wormtrack.schema.ANCHOR_POSITION_COLUMNS`).
    intervals : DataFrame, optional
        Stance and swing intervals (:func:`wormtrack.anchors.anchor_intervals`); the
        stances are drawn thick.
    ax : matplotlib Axes, optional
        Draw into these axes instead of a new figure.
    title : str, optional
        Figure title.
    """
    fig, ax = _figure(ax, (10, 4.5))
    names = list(dict.fromkeys(positions["anchor"].astype(str)))
    colors = _anchor_colors(names)
    for name in names:
        rows = positions[positions["anchor"].astype(str) == name]
        t, x = rows["t_s"].to_numpy(), rows["along_m"].to_numpy() * 1e3
        ax.plot(t, x, color=colors[name], lw=0.8, label=name)
        if intervals is not None:
            # Shading would pile up over several anchors; a stance is the line drawn thick.
            stance = intervals[(intervals["anchor"] == name) & (intervals["state"] == "stance")]
            for t0, t1 in zip(stance["t_start_s"], stance["t_end_s"]):
                inside = (t >= t0) & (t <= t1)
                ax.plot(t[inside], x[inside], color=colors[name], lw=3.0, alpha=0.6, solid_capstyle="butt")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position along the travel axis (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=min(4, len(names)))
    if title:
        ax.set_title(title)
    return fig


def plot_gait_diagram(intervals: pd.DataFrame, *, cycles: pd.DataFrame | None = None, ax=None, title: str | None = None):
    """The gait diagram biologists draw: one row per anchor, a bar where it is in stance.

    Parameters
    ----------
    intervals : DataFrame
        Stance and swing intervals (:func:`wormtrack.anchors.anchor_intervals`).
    cycles : DataFrame, optional
        Gait cycles (:func:`wormtrack.anchors.gait_cycles`): their starts are marked.
    ax : matplotlib Axes, optional
        Draw into these axes instead of a new figure.
    title : str, optional
        Figure title.
    """
    names = list(dict.fromkeys(intervals["anchor"].astype(str)))
    fig, ax = _figure(ax, (10, 0.9 + 0.45 * max(1, len(names))))
    colors = _anchor_colors(names)
    for row, name in enumerate(names):
        stance = intervals[(intervals["anchor"] == name) & (intervals["state"] == "stance")]
        spans = list(zip(stance["t_start_s"], stance["t_end_s"] - stance["t_start_s"]))
        ax.broken_barh(spans, (row - 0.35, 0.7), facecolors=colors[name])
    if cycles is not None and len(cycles):
        for t0 in list(cycles["t_start_s"]) + [cycles["t_end_s"].iloc[-1]]:
            ax.axvline(t0, color="0.3", lw=0.8, ls="--")
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set_xlabel("time (s); bars: stance, gaps: swing" + ("; dashed: cycle starts" if cycles is not None else ""))
    ax.grid(axis="x", alpha=0.3)
    if title:
        ax.set_title(title)
    return fig


def _anchor_colors(names: list[str]) -> dict[str, str]:
    """Back blue and front red as in every other figure; more anchors take tab10's other colours."""
    if names == ["back", "front"]:
        return {"back": BACK_COLOR, "front": FRONT_COLOR}
    palette = ["tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:olive", "tab:cyan"]
    return {name: palette[i % len(palette)] for i, name in enumerate(names)}


# --- incline


def plot_tilt(result, ax=None):
    """Board angle and displacement along the board against time, θ* marked.

    Parameters
    ----------
    result : wormtrack.incline.TiltResult
        The tilt test.
    ax : matplotlib Axes, optional
        The angle goes on it and the displacement on a twin axis; otherwise a new
        figure with two panels.
    """
    from pathlib import Path

    from wormtrack.schema import displacement_column

    series = result.series
    column = displacement_column(result.units)
    if ax is None:
        fig, (ax_angle, ax_disp) = new_figure(2, 1, sharex=True, figsize=(8, 5.5))
    else:
        fig, ax_angle = ax.figure, ax
        ax_disp = ax.twinx()
    ax_angle.plot(series["t_s"], series["angle_deg"], color="tab:blue", lw=1.2, label=f"board angle ({result.angle_source})")
    if result.angle_source != "video":
        ax_angle.plot(series["t_s"], series["angle_video_deg"], color="tab:cyan", lw=0.8, ls="--", label="board angle (video)")
    ax_angle.set_ylabel("board angle (°)")
    ax_disp.plot(series["t_s"], series[column], color="tab:red", lw=1.0, label="displacement along the board")
    ax_disp.set_ylabel(f"displacement downhill ({result.units})")
    for axis in {ax_angle, ax_disp}:
        if result.slipped:
            axis.axvline(result.onset_t_s, color="k", lw=0.8, ls=":")
    if result.slipped:
        ax_angle.axhline(result.theta_star_deg, color="k", lw=0.8, ls=":")
        ax_angle.plot([result.onset_t_s], [result.theta_star_deg], "ko")
        ax_angle.annotate(
            f"θ* = {result.theta_star_deg:.2f}°, μs = {result.mu_s:.3f}",
            (result.onset_t_s, result.theta_star_deg),
            xytext=(-10, 10),
            textcoords="offset points",
            ha="right",
        )
    else:
        ax_angle.set_title(result.message)
    ax_angle.legend(loc="upper left", fontsize="small")
    if ax is None:
        ax_disp.set_xlabel("time (s)")
        ax_angle.set_title(Path(result.video).name + ": " + result.message, fontsize="medium")
    return fig


def plot_slide(result, ax=None):
    """Position along the board with the constant-acceleration fit, and its residuals.

    Parameters
    ----------
    result : wormtrack.incline.SlideResult
        The slide test.
    ax : matplotlib Axes, optional
        Draw the position on it (no residual panel); otherwise a new figure with both.
    """
    from pathlib import Path

    tr = result.trajectory
    fit = tr["in_fit"].to_numpy()
    if ax is None:
        fig, (ax_pos, ax_res) = new_figure(2, 1, sharex=True, figsize=(8, 6), gridspec_kw={"height_ratios": [2.2, 1]})
    else:
        fig, ax_pos, ax_res = ax.figure, ax, None
    ax_pos.plot(tr["t_s"], tr["s_px"], ".", ms=2.5, color="0.6", label="tracked")
    ax_pos.plot(tr["t_s"][fit], tr["s_px"][fit], ".", ms=2.5, color="tab:green", label="fitted span")
    span = (tr["t_s"] >= result.fit.t_start_s - 0.15 * (result.fit.t_end_s - result.fit.t_start_s)) & (
        tr["t_s"] <= result.fit.t_end_s + 0.15 * (result.fit.t_end_s - result.fit.t_start_s)
    )
    ax_pos.plot(tr["t_s"][span], tr["s_fit_px"][span], "-", color="k", lw=1, label=f"a = {result.accel_px_s2:.1f} px/s²")
    ax_pos.set_ylabel("position down the board (px)")
    ax_pos.legend(loc="upper left", fontsize="small")
    if ax_res is not None:
        ax_res.plot(tr["t_s"][fit], tr["residual_px"][fit], ".", ms=3, color="tab:green")
        ax_res.axhline(0, color="k", lw=0.6)
        ax_res.set_ylabel("residual (px)")
        ax_res.set_xlabel("time (s)")
        ax_pos.set_title(Path(result.video).name + ": " + result.message, fontsize="medium")
    return fig


def plot_multi_tilt(fit, ax=None):
    """``a / cos θ`` against ``tan θ`` with the fitted line (slope s g, root at μk).

    Parameters
    ----------
    fit : wormtrack.incline.MultiTiltFit
        The fit over several tilts.
    ax : matplotlib Axes, optional
        Draw on it instead of a new figure.
    """
    fig, ax = _figure(ax, (6.5, 4.5))
    pts = fit.points
    sigma = pts["sigma_px_s2"].to_numpy(float)
    ax.errorbar(pts["tan_theta"], pts["accel_over_cos_px_s2"], yerr=np.where(np.isfinite(sigma), sigma, 0), fmt="o", capsize=3)
    x = np.linspace(min(fit.mu_k, pts["tan_theta"].min()), pts["tan_theta"].max() * 1.02, 50)
    ax.plot(x, fit.slope * x + fit.intercept, "k-", lw=1)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("tan θ")
    ax.set_ylabel("a / cos θ (px/s²)")
    ax.set_title(
        f"scale = {fit.scale_px_per_m:.0f} ± {fit.scale_uncertainty_px_per_m:.0f} px/m, "
        f"μk = {fit.mu_k:.3f} ± {fit.mu_k_uncertainty:.3f}",
        fontsize="medium",
    )
    return fig


__all__ += ["plot_tilt", "plot_slide", "plot_multi_tilt"]


# --- mcap


def plot_pressures(pressures: pd.DataFrame, ax=None):
    """Figure-9-style plot: one panel per actuator, reference dashed, measured solid.

    Parameters
    ----------
    pressures : DataFrame
        As :func:`wormtrack.mcap_io.load_pressure_log` returns (``t_s`` and ``*_kpa``
        columns of :data:`~wormtrack.schema.PRESSURE_COLUMNS` and
        :data:`~wormtrack.schema.REFERENCE_PRESSURE_COLUMNS`).
    ax : sequence of matplotlib Axes, optional
        One panel per actuator in the table (front, central, back, those present); new
        ones sharing the time axis by default.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from wormtrack.errors import check_all
    from wormtrack.schema import PRESSURE_COLUMNS, REFERENCE_PRESSURE_COLUMNS, TIME

    columns = list(getattr(pressures, "columns", []))
    panels = [(measured.removesuffix("_kpa"), measured, reference)
              for measured, reference in zip(PRESSURE_COLUMNS, REFERENCE_PRESSURE_COLUMNS) if measured in columns]
    names = [name for name, _, _ in panels]
    check_all([None if TIME in columns else f"missing column {TIME}",
               None if names else f"no pressure column ({', '.join(PRESSURE_COLUMNS)})"], context="plot_pressures")
    if ax is None:
        figure, axes = new_figure(len(names), 1, sharex=True, figsize=(7.0, 2.0 * len(names)), squeeze=False)
        axes = list(axes[:, 0])
    else:
        axes = list(ax)
        check_all([None if len(axes) == len(names) else f"`ax` must hold {len(names)} Axes ({', '.join(names)})"],
                  context="plot_pressures")
        figure = axes[0].figure
    t = pressures[TIME].to_numpy(float)
    for axis, (name, measured, reference) in zip(axes, panels):
        if reference in columns:
            # set-points are steps: draw them as steps rather than ramps between samples
            axis.step(t, pressures[reference].to_numpy(float), where="post", linestyle="--", color="0.35", label="reference")
        axis.plot(t, pressures[measured].to_numpy(float), linestyle="-", color="C0", label="measured")
        axis.set_ylabel(f"{name} (kPa)")
        axis.grid(True, alpha=0.3)
    # Above the top panel: a step signal fills every corner of its axes.
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize="small", frameon=False)
    axes[-1].set_xlabel("time (s)")
    return figure


__all__ += ["plot_pressures"]


# --- report

__all__ += ["plot_surface_bars", "plot_trajectory_grid", "plot_speed_vs_length"]

REPORT_WIDTH_IN = 10.0
"""Widest figure of a report (inches); at :data:`wormtrack.report.style.FIGURE_DPI` it fits
the page's 1168 px column unshrunk."""
GRID_WIDTH_IN = 7.8
"""Width of a report's trajectory grid (inches): at :data:`wormtrack.report.style.FIGURE_DPI`
it fits the 868 px column of a 900 px window unshrunk, so its 10 pt labels stay 11 px tall
(capitals) at every width."""
_FONT_PT = 10
_REPORT_QUANTITIES = (
    ("period_s", "stride period (s)", 1.0, "paper_period_s"),
    ("length_m", "stride length (mm)", 1e3, "paper_length_m"),
    ("speed_m_s", "speed (mm/s)", 1e3, "paper_speed_m_s"),
)


def _empty_figure(fig, ax, text: str):
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4", fontsize=_FONT_PT + 1)
    ax.set_axis_off()
    return fig


def plot_surface_bars(table: pd.DataFrame, *, colors: Mapping[tuple[str, int], str] | None = None, ax=None):
    """Bars of mean stride period, length and speed per surface and direction, ± one std.

    Parameters
    ----------
    table : DataFrame
        The report's table (:func:`wormtrack.report.surface_table`); when it has the
        ``paper_*`` columns the paper's values are drawn as black diamonds.
    colors : mapping, optional
        ``(surface, direction) -> colour`` (:func:`wormtrack.report.style.group_colors`), shared with the
        report's other figures; default made from ``table``.
    ax : sequence of three Axes, optional
        Where to draw period, length and speed; default a new figure, one panel above
        the other.

    Returns
    -------
    Figure
    """
    if ax is None:
        fig, axes = new_figure(3, 1, figsize=(REPORT_WIDTH_IN, 7.6), sharex=True)
    else:
        axes = list(ax)
        fig = axes[0].figure
    if table.empty:
        for a in axes[1:]:
            a.set_axis_off()
        return _empty_figure(fig, axes[0], "no strides to compare")
    from wormtrack.report.style import colors_for, row_label

    pairs = list(zip(table["surface"], table["direction"]))
    colors = colors_for(colors, pairs)
    labels = [row_label(s, d) for s, d in pairs]
    x = np.arange(len(table))
    bar_colors = [colors[(str(s), 1 if d > 0 else -1)] for s, d in pairs]
    has_paper = False
    for a, (name, ylabel, scale, paper) in zip(axes, _REPORT_QUANTITIES):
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
        ``(surface, direction) -> colour`` (:func:`wormtrack.report.style.group_colors`); default made from
        ``groups``.
    columns : int
        Panels per row.

    Returns
    -------
    Figure
    """
    from wormtrack.report.style import colors_for, display_minus

    names = [n for n, t in trajectories.items() if t is not None and len(t)]
    if not names:
        fig, ax = new_figure(figsize=(6, 2.5))
        return _empty_figure(fig, ax, "no trajectories")
    grouped = {n: (str(g[0]), int(g[1])) for n, g in (groups or {}).items() if g is not None and g[1] in (1, -1)}
    colors = colors_for(colors, list(grouped.values()))
    columns = max(1, min(columns, len(names)))
    rows = math.ceil(len(names) / columns)
    fig, axes = new_figure(rows, columns, figsize=(GRID_WIDTH_IN * columns / 2, 2.6 * rows + 0.9), squeeze=False)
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
        ``(surface, direction) -> colour`` (:func:`wormtrack.report.style.group_colors`), shared with the
        report's other figures; default made from ``strides``.
    ax : Axes, optional
        Where to draw; default a new figure, legend outside the axes on the right.

    Returns
    -------
    Figure
    """
    from wormtrack.report.style import colors_for, row_label

    fig, ax = (new_figure(figsize=(REPORT_WIDTH_IN * 0.8, 4.8), layout="constrained") if ax is None else (ax.figure, ax))
    if strides.empty:
        return _empty_figure(fig, ax, "no strides")
    pairs = list(dict.fromkeys(zip(strides["surface"].astype(str), np.where(strides["direction"] > 0, 1, -1))))
    colors = colors_for(colors, pairs)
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


# --- acquire


def plot_acquisition(acquisition, *, title: str | None = None):
    """``targets.png``: the chosen frame with the targets labelled, rejected objects faint, and the mask.

    Parameters
    ----------
    acquisition : wormtrack.acquire.Acquisition
        What :func:`wormtrack.acquire.acquire_targets` found.
    title : str, optional
        Heading (e.g. the video's name).

    Returns
    -------
    matplotlib.figure.Figure
        Built without pyplot (the caller's backend is left alone).
    """
    from matplotlib.patches import Rectangle

    frame = acquisition.frame[..., ::-1]
    h, w = frame.shape[:2]
    fig, axes = new_figure(1, 2, figsize=(11, 4.2 * h / w + 0.8))
    axes[0].imshow(frame)
    axes[1].imshow(acquisition.mask, cmap="gray", vmin=0, vmax=255)
    for candidate in acquisition.rejected:
        x, y, bw, bh = candidate.bbox
        for ax in axes:
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), bw, bh, fill=False, ec="tab:red", lw=0.8, alpha=0.45, ls="--"))
        axes[0].text(x, y + bh + 2, candidate.reason or "", color="tab:red", alpha=0.7, fontsize=6, va="top")
    for candidate in acquisition.chosen:
        x, y, bw, bh = candidate.bbox
        for ax in axes:
            ax.add_patch(Rectangle((x - 0.5, y - 0.5), bw, bh, fill=False, ec="lime", lw=1.6))
            ax.plot([candidate.x_px], [candidate.y_px], "+", color="lime", ms=8)
        axes[0].text(x, y - 3, candidate.label, color="black", fontsize=9, weight="bold",
                     bbox={"facecolor": "lime", "alpha": 0.8, "pad": 1, "lw": 0})
    for ax in axes:
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].set_title(f"frame {acquisition.frame_index}: {len(acquisition.chosen)} chosen, {len(acquisition.rejected)} rejected "
                      f"({acquisition.evidence})", fontsize=9)
    axes[1].set_title(f"mask, HSV {acquisition.color.spec}", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


__all__ += ["plot_acquisition"]


# --- analyze

__all__ += ["plot_trajectory"]


def plot_trajectory(
    trajectory: pd.DataFrame,
    strides: pd.DataFrame | None = None,
    *,
    zoom_s: tuple[float, float] | None = None,
    title: str | None = None,
    ax=None,
):
    """Figure 11 of the paper: both casings' displacements over time, strides marked, and a close-up.

    Parameters
    ----------
    trajectory : DataFrame
        ``t_s, back_x_m, front_x_m`` (and ``cm_x_m``), as :func:`wormtrack.analyze.analyze_video` makes.
    strides : DataFrame, optional
        Stride table; each stride is shaded (forward blue, backward orange) and its
        start marked.
    zoom_s : (start, end), optional
        Close-up window; default two strides from the middle of the run (or the first
        quarter of the run when there are no strides).
    title : str, optional
        Put before the strides' count in the title (the video's name).
    ax : pair of Axes, optional
        Where to draw (full view, close-up); default a new figure.

    Returns
    -------
    Figure
    """
    from wormtrack.schema import POSITION_COLUMNS, require_columns
    from wormtrack.strides import empty_stride_table

    require_columns(trajectory, POSITION_COLUMNS, context="the trajectory to plot")
    t = trajectory["t_s"].to_numpy()
    if ax is None:
        fig, axes = new_figure(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [2.2, 1]})
    else:
        axes = list(ax)
        fig = axes[0].figure
    strides = strides if strides is not None else empty_stride_table()
    if zoom_s is None:
        if len(strides) >= 2:
            mid = len(strides) // 2 - 1
            zoom_s = (float(strides["t_start_s"].iloc[mid]) - 0.3, float(strides["t_end_s"].iloc[mid + 1]) + 0.3)
        elif t.size:
            zoom_s = (float(t[0]), float(t[0] + max((t[-1] - t[0]) / 4, 1e-9)))
        else:
            zoom_s = (0.0, 1.0)
    window = (t >= zoom_s[0]) & (t <= zoom_s[1])
    for axis, mask in ((axes[0], slice(None)), (axes[1], window)):
        for column, colour, label, width in (
            ("back_x_m", BACK_COLOR, "back casing", 1.2),
            ("front_x_m", FRONT_COLOR, "front casing", 1.2),
            ("cm_x_m", CM_COLOR, "centre of mass", 0.8),
        ):
            if column in trajectory:
                axis.plot(t[mask], 1e3 * trajectory[column].to_numpy()[mask], color=colour, lw=width, label=label)
        for row in strides.itertuples():
            colour = "tab:blue" if row.direction > 0 else "tab:orange"
            if row.t_end_s >= zoom_s[0] or axis is axes[0]:
                axis.axvspan(row.t_start_s, row.t_end_s, color=colour, alpha=0.06 if row.stride % 2 else 0.14, lw=0)
                axis.axvline(row.t_start_s, color=colour, lw=0.6, alpha=0.6)
        axis.set_xlabel("time (s)")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("displacement (mm)")
    axes[0].axvspan(*zoom_s, color="0.5", alpha=0.12, lw=0)
    axes[1].set_xlim(*zoom_s)
    axes[1].set_title("close-up", fontsize=9)
    n_fwd = int((strides["direction"] > 0).sum()) if len(strides) else 0
    n_bwd = int((strides["direction"] < 0).sum()) if len(strides) else 0
    axes[0].set_title(f"{title + ': ' if title else ''}{n_fwd} forward, {n_bwd} backward strides", fontsize=10)
    axes[0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig
