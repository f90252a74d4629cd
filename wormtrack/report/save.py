"""``save_report``: a :class:`~wormtrack.report.Report` into its folder of files."""

from __future__ import annotations

import io
import os
from pathlib import Path

import pandas as pd

from wormtrack.outputs import atomic_write, provenance, save_csv, save_figure, save_json, save_text
from wormtrack.plots import plot_speed_vs_length, plot_surface_bars, plot_trajectory_grid
from wormtrack.report.batch import display_path
from wormtrack.report.render import markdown_table, render_html
from wormtrack.report.run import Report, check_folder
from wormtrack.report.style import FIGURE_DPI, group_colors, row_label
from wormtrack.schema import PAPER_COLUMNS

__all__ = ["save_report"]

_FIGURE_STEMS = ("surfaces", "speed_vs_length", "trajectories")


def _save_figures(out_dir: Path, name: str, figure, formats: tuple[str, ...]) -> bytes:
    """Write ``figures/NAME.<format>`` for each format; return PNG bytes for the page."""
    buffer = io.BytesIO()
    # The figures lay themselves out (tight_layout): no bbox_inches="tight", which draws twice.
    figure.savefig(buffer, format="png", dpi=FIGURE_DPI)
    png = buffer.getvalue()
    for fmt in formats:
        path = out_dir / "figures" / f"{name}.{fmt}"
        if fmt == "png":
            atomic_write(path, lambda tmp: tmp.write_bytes(png))
        else:
            atomic_write(path, lambda tmp: figure.savefig(tmp, format=fmt, metadata={"Date": None} if fmt == "svg" else None))
    return png


def _write_trajectory_figure(folder: Path, name: str, trajectory: pd.DataFrame, strides: pd.DataFrame | None, *,
                             cached: bool) -> Path:
    """``folder/trajectory.png``, the figure-11 view ``wormtrack analyze`` writes; kept when still current.

    A cached video's figure is drawn again only when it is missing or older than the
    tables it shows (the cache has already checked that those are the saved ones).
    """
    from wormtrack.analyze import plot_trajectory

    path = folder / "trajectory.png"
    sources = [folder / f for f in ("trajectory.csv", "strides.csv") if (folder / f).is_file()]
    if cached and path.is_file() and all(path.stat().st_mtime_ns >= s.stat().st_mtime_ns for s in sources):
        return path
    return save_figure(path, plot_trajectory(trajectory, strides, title=name))


def _figures(report: Report, out_dir: Path, colors: dict, trajectories: dict) -> dict[str, tuple[str, bytes]]:
    """The page's three figures (heading -> caption, PNG), each also written to ``figures/``."""
    experiments, formats = report.experiments, report.config.figure_formats
    surface_of = dict(zip(experiments["name"], experiments["surface"]))
    direction_of = dict(zip(experiments["name"], experiments["direction"]))
    titles = {n: f"{n} ({surface_of[n]})" for n in trajectories}
    groups = {n: (surface_of[n], int(direction_of[n])) for n in trajectories if (surface_of[n], direction_of[n]) in colors}
    paper = "; black diamonds: the paper's table 2." if report.config.with_paper else "."
    return {
        "Stride period, length and speed per surface": (
            "Means ± one standard deviation over strides" + paper,
            _save_figures(out_dir, "surfaces", plot_surface_bars(report.table, colors=colors), formats),
        ),
        "Speed against stride length": (
            "Every stride, in its surface and direction's colour; circles forward, triangles backward.",
            _save_figures(out_dir, "speed_vs_length", plot_speed_vs_length(report.strides, colors=colors), formats),
        ),
        "Trajectories": (
            "Back (blue) and front (red) casings and the centre of mass (magenta) of every analysed video; a panel's "
            "top edge has its surface and direction's colour (none for a video that changes direction).",
            _save_figures(out_dir, "trajectories",
                          plot_trajectory_grid(trajectories, titles=titles, groups=groups, colors=colors), formats),
        ),
    }


def _page_meta(report: Report, record: dict, n_failed: int) -> dict:
    from wormtrack import __version__

    experiments, settings = report.experiments, report.settings
    skipped = int((experiments["status"] == "skipped").sum())
    return {
        "manifest": display_path(report.manifest) if report.manifest else "(table)",
        "created (UTC)": record["created_utc"],
        "wormtrack": __version__,
        "videos": f"{len(experiments)} ({report.n_cached} from cache, {n_failed} failed"
                  + (f", {skipped} skipped" if skipped else "") + ")",
        "strides": len(report.strides),
        "reference": row_label(*settings["reference"]) if settings["reference"] else "none",
    }


def _json_record(report: Report, record: dict, files: dict[str, Path]) -> dict:
    return {
        "provenance": record,
        "wall_s": report.wall_s,
        "videos": [
            {**{k: r[k] for k in ("row", "name", "video", "surface", "status", "strides", "elapsed_s", "error", "warnings", "note")},
             "video": display_path(r["video"]) if r["video"] else None,
             "strides": None if pd.isna(r["strides"]) else int(r["strides"]),
             "folder": f"videos/{r['name']}" if r["status"] in ("analysed", "cached") else None}
            for r in report.experiments.to_dict("records")
        ],
        "table": report.table.to_dict("records"),
        "paper_columns": list(PAPER_COLUMNS) if report.config.with_paper else [],
        "files": sorted(files),
    }


def save_report(report: Report, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write a report's files into ``out_dir`` (created), each atomically.

    ``table.csv``, ``strides.csv``, ``table.md``, ``report.html`` (self-contained),
    ``report.json`` (provenance, per-video status, the table), ``figures/*.png|svg|pdf``
    (``report.config.figure_formats``) and ``videos/NAME/trajectory.png``, the
    figure-11 view of each analysed video (kept when a cached video's is current).

    Parameters
    ----------
    report : Report
        What :func:`~wormtrack.report.run_report` returned.
    out_dir : path-like
        The report folder; its ``videos/`` is where ``wormtrack report`` keeps the
        cache (``run_report``'s ``cache_dir``).

    Returns
    -------
    dict
        Output name (``table.csv``, ``figures/surfaces.png``, ...) -> its path.

    Raises
    ------
    InputError
        ``out_dir`` is a file.
    """
    out_dir = Path(out_dir)
    check_folder(out_dir, "output folder")
    table, experiments, results = report.table, report.experiments, report.results
    files: dict[str, Path] = {}
    files["table.csv"] = save_csv(out_dir / "table.csv", table)
    files["strides.csv"] = save_csv(out_dir / "strides.csv", report.strides)
    failures = [(r["name"], r["error"]) for r in experiments.to_dict("records") if r["status"] == "failed"]
    files["table.md"] = save_text(out_dir / "table.md", markdown_table(table, with_paper=report.config.with_paper,
                                                                       failures=failures))
    ok_names = [n for n in experiments["name"] if n in results and results[n].ok]
    trajectories = {n: results[n].trajectory for n in ok_names if results[n].trajectory is not None}
    status_of = dict(zip(experiments["name"], experiments["status"]))
    for name, trajectory in trajectories.items():
        files[f"videos/{name}/trajectory.png"] = _write_trajectory_figure(
            out_dir / "videos" / name, name, trajectory, results[name].strides, cached=status_of[name] == "cached")
    # One colour per surface and direction, made once: every figure and table swatch uses it.
    colors = group_colors(table)
    figures = _figures(report, out_dir, colors, trajectories)
    for stem in _FIGURE_STEMS:
        for fmt in report.config.figure_formats:
            files[f"figures/{stem}.{fmt}"] = out_dir / "figures" / f"{stem}.{fmt}"
    record = provenance(settings=report.settings,
                        inputs={"manifest": display_path(report.manifest)} if report.manifest else None)
    page = render_html(title=report.config.title or f"wormtrack report: {out_dir.resolve().name}", table=table,
                       experiments=experiments, figures=figures, with_paper=report.config.with_paper,
                       meta=_page_meta(report, record, len(failures)), colors=colors)
    files["report.html"] = save_text(out_dir / "report.html", page)
    files["report.json"] = out_dir / "report.json"
    save_json(files["report.json"], _json_record(report, record, files))
    return files
