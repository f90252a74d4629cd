"""Writing a report: ``table.md`` and a self-contained ``report.html``.

The HTML page carries its figures as base64 PNG ``data:`` URIs and its style inline:
it opens the same from a USB stick, an e-mail attachment or a lab wiki, and fetches
nothing.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

__all__ = ["markdown_table", "render_html"]


def _fmt(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{float(value) * scale:.{digits}f}"


def _pm(mean: Any, std: Any, scale: float, digits: int) -> str:
    text = _fmt(mean, scale, digits)
    if std is not None and isinstance(std, float) and math.isfinite(std):
        text += f" ± {std * scale:.{digits}f}"
    return text


def _p_value(p: Any) -> str:
    if p is None or not math.isfinite(float(p)):
        return "–"
    return "<0.001" if p < 1e-3 else f"{p:.3f}"


def _display_rows(table: pd.DataFrame, with_paper: bool) -> tuple[list[str], list[list[str]]]:
    header = ["Surface", "Direction", "Videos", "Strides", "Period (s)", "Length (mm)", "Speed (mm/s)", "Slip (mm)",
              "Δ speed vs ref (mm/s)", "95 % CI (mm/s)", "Welch p"]
    if with_paper:
        header += ["Paper period (s)", "Paper length (mm)", "Paper speed (mm/s)"]
    rows = []
    for r in table.to_dict("records"):
        is_ref = r.get("speed_diff_m_s") == 0.0 and not (isinstance(r.get("welch_p"), float) and math.isfinite(r["welch_p"]))
        ci = "reference" if is_ref else (
            f"[{_fmt(r['speed_diff_ci_low_m_s'], 1e3, 2)}, {_fmt(r['speed_diff_ci_high_m_s'], 1e3, 2)}]")
        row = [
            str(r["surface"]), "forward (+1)" if r["direction"] > 0 else "backward (−1)", str(int(r["videos"])),
            str(int(r["strides"])), _pm(r["period_s_mean"], r["period_s_std"], 1.0, 2),
            _pm(r["length_m_mean"], r["length_m_std"], 1e3, 1), _pm(r["speed_m_s_mean"], r["speed_m_s_std"], 1e3, 2),
            _fmt(r["slip_m_mean"], 1e3, 2), _fmt(r["speed_diff_m_s"], 1e3, 2), ci, _p_value(r["welch_p"]),
        ]
        if with_paper:
            row += [_fmt(r.get("paper_period_s"), 1, 1), _fmt(r.get("paper_length_m"), 1e3, 0),
                    _fmt(r.get("paper_speed_m_s"), 1e3, 1)]
        rows.append(row)
    return header, rows


def markdown_table(table: pd.DataFrame, *, with_paper: bool = False, failures: Sequence[tuple[str, str]] = ()) -> str:
    """The report's table as GitHub-flavoured Markdown (means ± std over strides)."""
    header, rows = _display_rows(table, with_paper)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    if table.empty:
        lines.append("\n_No strides were measured._")
    reference = next((r for r in table["reference"] if isinstance(r, str)), None) if "reference" in table else None
    notes = ["", "Means ± sample standard deviations over all strides of a surface and direction; "
             "slip is the mean motion of the anchor that should hold."]
    if reference:
        notes.append(f"Δ speed is against {reference}: two-stage bootstrap 95 % CI (videos, then strides) and "
                     "Welch's t-test over strides.")
    if failures:
        notes += ["", f"{len(failures)} video(s) failed:"] + [f"- `{n}`: {e}" for n, e in failures]
    return "\n".join(lines + notes) + "\n"


_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1200px;
       color: #222; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.88em; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th { background: #f1f1f1; } td.l, th.l { text-align: left; }
tr.failed td { background: #fdecea; } .muted { color: #666; font-size: 0.9em; }
img { max-width: 100%; height: auto; } code { font-size: 0.92em; }
"""


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]], *, left: int = 1,
                row_classes: Sequence[str] | None = None) -> str:
    def cells(tag: str, values: Sequence[str]) -> str:
        out = []
        for i, value in enumerate(values):
            attr = ' class="l"' if i < left else ""
            out.append(f"<{tag}{attr}>{html.escape(str(value))}</{tag}>")
        return "".join(out)

    body = []
    for i, row in enumerate(rows):
        attr = f' class="{row_classes[i]}"' if row_classes and row_classes[i] else ""
        body.append(f"<tr{attr}>{cells('td', row)}</tr>")
    return f"<table><thead><tr>{cells('th', header)}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _image(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def render_html(
    *,
    title: str,
    table: pd.DataFrame,
    experiments: pd.DataFrame,
    figures: Mapping[str, tuple[str, bytes]],
    with_paper: bool,
    meta: Mapping[str, Any],
) -> str:
    """The self-contained report page.

    Parameters
    ----------
    table : DataFrame
        The surface table (with the paper columns when ``with_paper``).
    experiments : DataFrame
        One row per manifest row: ``name, surface, status, strides, elapsed_s, error, warnings``.
    figures : mapping
        Section heading -> (caption, PNG bytes), in display order.
    meta : mapping
        Provenance shown at the top: manifest, created, version, counts, settings.
    """
    header, rows = _display_rows(table, with_paper)
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<p class=\"muted\">" + " · ".join(html.escape(f"{k}: {v}") for k, v in meta.items()) + "</p>",
        "<h2>Surfaces</h2>",
        _html_table(header, rows, left=2) if rows else "<p>No strides were measured.</p>",
        "<p class=\"muted\">Means ± sample standard deviations over all strides of a surface and direction. "
        "Slip: mean motion of the anchor that should hold. Δ speed: difference of mean stride speed against the "
        "reference row, with a two-stage bootstrap 95 % confidence interval (videos, then strides within videos) "
        "and the p-value of Welch's t-test over strides.</p>",
    ]
    if with_paper:
        paper_rows = [
            [str(r["surface"]), "forward" if r["direction"] > 0 else "backward",
             _fmt(r["period_s_mean"], 1, 2), _fmt(r.get("paper_period_s"), 1, 1),
             _fmt(r["length_m_mean"], 1e3, 1), _fmt(r.get("paper_length_m"), 1e3, 0),
             _fmt(r["speed_m_s_mean"], 1e3, 2), _fmt(r.get("paper_speed_m_s"), 1e3, 1),
             _fmt(r["speed_m_s_mean"] / r["paper_speed_m_s"], 1, 2)
             if isinstance(r.get("paper_speed_m_s"), float) and math.isfinite(r["paper_speed_m_s"]) else "–"]
            for r in table.to_dict("records")
        ]
        parts += [
            "<h2>Against the paper's table 2</h2>",
            _html_table(["Surface", "Direction", "Period (s)", "paper", "Length (mm)", "paper", "Speed (mm/s)", "paper",
                         "speed ratio"], paper_rows, left=2) if paper_rows else "<p>No rows to compare.</p>",
            "<p class=\"muted\">Ge et al. (2019), table 2, horizontal surfaces; the paper gives a direction only for "
            "HDPE, its other surfaces are compared with forward runs.</p>",
        ]
    for heading, (caption, png) in figures.items():
        parts += [f"<h2>{html.escape(heading)}</h2>", _image(png, caption), f"<p class=\"muted\">{html.escape(caption)}</p>"]
    failed = experiments[experiments["status"] == "failed"]
    parts.append(f"<h2>Failed videos ({len(failed)})</h2>")
    if len(failed):
        parts.append(_html_table(["Video", "Surface", "Error"],
                                 [[r["name"], r["surface"] or "", r["error"]] for r in failed.to_dict("records")],
                                 left=3, row_classes=["failed"] * len(failed)))
    else:
        parts.append("<p>None: every video was analysed.</p>")
    video_rows = [
        [r["name"], r["surface"] or "", r["status"], "" if r["strides"] is None or pd.isna(r["strides"]) else str(int(r["strides"])),
         _fmt(r["elapsed_s"], 1, 1), "; ".join([*([r["note"]] if r.get("note") else []), *(r["warnings"] or [])])]
        for r in experiments.to_dict("records")
    ]
    parts += ["<h2>Videos</h2>",
              _html_table(["Video", "Surface", "Status", "Strides", "Analysis (s)", "Notes and warnings"], video_rows, left=3,
                          row_classes=["failed" if r[2] == "failed" else "" for r in video_rows]),
              "</body></html>"]
    return "\n".join(parts) + "\n"
