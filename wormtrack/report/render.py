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

import numpy as np
import pandas as pd

from wormtrack.report.style import display_minus, group_colors

__all__ = ["markdown_table", "render_html", "format_mean_spread", "spread_decimals"]


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _fmt(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    if not _finite(value):
        return "–"
    return display_minus(f"{float(value) * scale:.{digits}f}")


def spread_decimals(spread: float) -> int:
    """Decimal places that show ``spread`` to two significant digits (negative: round to tens, hundreds...).

    Parameters
    ----------
    spread : float
        A positive, finite standard deviation or half-width.

    Returns
    -------
    int
    """
    decimals = 1 - math.floor(math.log10(abs(spread)))
    # 0.0996 rounds to 0.10: count the digits of the rounded value, not of the raw one.
    return 1 - math.floor(math.log10(abs(round(spread, decimals))))


def format_mean_spread(mean: Any, spread: Any, *, scale: float = 1.0, digits: int = 2) -> str:
    """``mean ± spread`` with the spread to two significant digits and the mean to the same decimal place.

    Parameters
    ----------
    mean, spread : float or None
        The values in their stored unit; a missing or non-finite spread (one stride)
        prints the mean alone with ``digits`` decimals, a zero spread prints ``± 0``.
    scale : float
        Factor to the displayed unit (1e3 for m -> mm).
    digits : int
        Decimals of a mean shown without a usable spread.

    Returns
    -------
    str
        Negative numbers carry U+2212, the page's minus sign; a missing mean is "–".

    Examples
    --------
    >>> format_mean_spread(0.002, 0.0004)
    '0.0020 ± 0.00040'
    >>> format_mean_spread(-12.3456, 0.04)
    '−12.346 ± 0.040'
    """
    if not _finite(mean):
        return "–"
    if not _finite(spread):
        return _fmt(mean, scale, digits)
    spread = abs(float(spread) * scale)
    if spread == 0:
        return _fmt(mean, scale, digits) + " ± 0"
    decimals = spread_decimals(spread)
    return display_minus(f"{_rounded(float(mean) * scale, decimals)} ± {_rounded(spread, decimals)}")


def _rounded(value: float, decimals: int) -> str:
    if decimals >= 0:
        return f"{value:.{decimals}f}"
    return f"{round(value, decimals):.0f}"


def _interval(centre: Any, low: Any, high: Any, scale: float) -> tuple[str, str]:
    """``centre`` and ``[low, high]`` to the decimals that show the half-width to two significant digits."""
    if not (_finite(low) and _finite(high)) or high == low:
        return _fmt(centre, scale, 2), f"[{_fmt(low, scale, 2)}, {_fmt(high, scale, 2)}]"
    decimals = spread_decimals((high - low) / 2 * scale)
    text = [display_minus(_rounded(float(v) * scale, decimals)) if _finite(v) else "–" for v in (centre, low, high)]
    return text[0], f"[{text[1]}, {text[2]}]"


def _p_value(p: Any) -> str:
    if not _finite(p):
        return "–"
    return "<0.001" if p < 1e-3 else f"{p:.3f}"


SLIP_MEANING = ("how far the anchored casing moved while it should hold (the rear one during the protrusion, the "
                "leading one after it), per stride, mean of the two anchors; under 20 % of the stride length means the "
                "anchors held, as in the paper's figure 11.")
"""What the report's slip column means, printed beside it in table.md and report.html."""


def _display_rows(table: pd.DataFrame, with_paper: bool) -> tuple[list[str], list[list[str]]]:
    header = ["Surface", "Direction", "Videos", "Strides", "Period (s)", "Length (mm)", "Speed (mm/s)", "Slip (mm)",
              "Δ speed vs ref (mm/s)", "95 % CI (mm/s)", "Welch p"]
    if with_paper:
        header += ["Paper period (s)", "Paper length (mm)", "Paper speed (mm/s)"]
    rows = []
    for r in table.to_dict("records"):
        is_ref = r.get("speed_diff_m_s") == 0.0 and not _finite(r.get("welch_p"))
        diff, ci = _interval(r["speed_diff_m_s"], r["speed_diff_ci_low_m_s"], r["speed_diff_ci_high_m_s"], 1e3)
        row = [
            display_minus(r["surface"]), "forward (+1)" if r["direction"] > 0 else "backward (−1)", str(int(r["videos"])),
            str(int(r["strides"])), format_mean_spread(r["period_s_mean"], r["period_s_std"], digits=2),
            format_mean_spread(r["length_m_mean"], r["length_m_std"], scale=1e3, digits=1),
            format_mean_spread(r["speed_m_s_mean"], r["speed_m_s_std"], scale=1e3, digits=2),
            _fmt(r["slip_m_mean"], 1e3, 2), _fmt(0.0, 1, 2) if is_ref else diff, "reference" if is_ref else ci,
            _p_value(r["welch_p"]),
        ]
        if with_paper:
            row += [_fmt(r.get("paper_period_s"), 1, 1), _fmt(r.get("paper_length_m"), 1e3, 0),
                    _fmt(r.get("paper_speed_m_s"), 1e3, 1)]
        rows.append(row)
    return header, rows


def markdown_table(table: pd.DataFrame, *, with_paper: bool = False, failures: Sequence[tuple[str, str]] = ()) -> str:
    """The report's table as GitHub-flavoured Markdown (means ± std over strides).

    Parameters
    ----------
    table : DataFrame
        The report's table (:func:`wormtrack.report.surface_table`).
    with_paper : bool
        Add the paper's table-2 columns (``table`` has them).
    failures : sequence of (name, error)
        Videos that could not be analysed, listed under the table.
    """
    header, rows = _display_rows(table, with_paper)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    if table.empty:
        lines.append("\n_No strides were measured._")
    reference = next((r for r in table["reference"] if isinstance(r, str)), None) if "reference" in table else None
    notes = ["", "Means ± sample standard deviations over all strides of a surface and direction; "
             "slip: " + SLIP_MEANING]
    if reference:
        notes.append(f"Δ speed is against {reference}: two-stage bootstrap 95 % CI (videos, then strides) and "
                     "Welch's t-test over strides.")
    if failures:
        notes += ["", f"{len(failures)} video(s) failed:"] + [f"- `{n}`: {e}" for n, e in failures]
    return "\n".join(lines + notes) + "\n"


# Readable from 900 to 1920 px: the text column stops at 1200 px, wide tables scroll inside
# their own box (never the page) and figures shrink to the column.
_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 1200px;
       color: #222; padding: 0 16px; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
p { max-width: 80em; overflow-wrap: anywhere; }
.table-scroll { overflow-x: auto; max-width: 100%; margin: 0.6em 0; }
table { border-collapse: collapse; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; white-space: nowrap; }
th { background: #f1f1f1; white-space: normal; min-width: 3em; } td.l, th.l { text-align: left; }
td.wrap { white-space: normal; min-width: 14em; max-width: 40em; overflow-wrap: anywhere; }
tr.failed td { background: #fdecea; } .muted { color: #666; font-size: 0.9em; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; margin-right: 0.4em; vertical-align: -0.1em;
          border: 1px solid rgba(0, 0, 0, 0.35); }
figure { margin: 0.8em 0; } figcaption { color: #666; font-size: 0.9em; margin-top: 0.3em; }
img { max-width: 100%; height: auto; display: block; } code { font-size: 0.92em; }
"""


def _html_table(header: Sequence[str], rows: Sequence[Sequence[str]], *, left: int = 1,
                row_classes: Sequence[str] | None = None, swatches: Sequence[str | None] | None = None,
                wrap: Sequence[int] = ()) -> str:
    """A table in its own horizontal scroll box; ``swatches`` colour the first cell's square, ``wrap`` columns wrap."""
    def cells(tag: str, values: Sequence[str], swatch: str | None = None) -> str:
        out = []
        for i, value in enumerate(values):
            classes = " ".join(c for c in ("l" if i < left or i in wrap else "", "wrap" if tag == "td" and i in wrap else "") if c)
            attr = f' class="{classes}"' if classes else ""
            square = f'<span class="swatch" style="background:{html.escape(swatch)}"></span>' if swatch and i == 0 else ""
            out.append(f"<{tag}{attr}>{square}{html.escape(str(value))}</{tag}>")
        return "".join(out)

    body = []
    for i, row in enumerate(rows):
        attr = f' class="{row_classes[i]}"' if row_classes and row_classes[i] else ""
        body.append(f"<tr{attr}>{cells('td', row, swatches[i] if swatches else None)}</tr>")
    return (f'<div class="table-scroll"><table><thead><tr>{cells("th", header)}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table></div>")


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
    colors: Mapping[tuple[str, int], str] | None = None,
) -> str:
    """The self-contained report page.

    Parameters
    ----------
    title : str
        Heading and window title.
    table : DataFrame
        The surface table (with the paper columns when ``with_paper``).
    experiments : DataFrame
        One row per manifest row: ``name, surface, status, strides, elapsed_s, error, warnings``.
    figures : mapping
        Section heading -> (caption, PNG bytes), in display order.
    with_paper : bool
        Add the comparison with the paper's table 2 (``table`` has its columns).
    meta : mapping
        Provenance shown at the top: manifest, created, version, counts, settings.
    colors : mapping, optional
        ``(surface, direction) -> colour`` of the figures
        (:func:`~wormtrack.report.style.group_colors`): each table row gets its
        group's swatch. Default: made from ``table``.

    Returns
    -------
    str
        The HTML page.
    """
    # The paper's values have their own table on the page (table.md keeps them beside the rest).
    header, rows = _display_rows(table, False)
    colors = group_colors(table) if colors is None else colors
    swatches = [colors.get((str(s), 1 if d > 0 else -1)) for s, d in zip(table["surface"], table["direction"])]
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<p class=\"muted\">" + " · ".join(html.escape(f"{k}: {v}") for k, v in meta.items()) + "</p>",
        "<h2>Surfaces</h2>",
        _html_table(header, rows, left=2, swatches=swatches) if rows else "<p>No strides were measured.</p>",
        "<p class=\"muted\">Means ± sample standard deviations over all strides of a surface and direction. "
        f"Slip: {html.escape(SLIP_MEANING)} Δ speed: difference of mean stride speed against the "
        "reference row, with a two-stage bootstrap 95 % confidence interval (videos, then strides within videos) "
        "and the p-value of Welch's t-test over strides.</p>",
    ]
    if with_paper:
        paper_rows = [
            [display_minus(r["surface"]), "forward" if r["direction"] > 0 else "backward",
             _fmt(r["period_s_mean"], 1, 2), _fmt(r.get("paper_period_s"), 1, 1),
             _fmt(r["length_m_mean"], 1e3, 1), _fmt(r.get("paper_length_m"), 1e3, 0),
             _fmt(r["speed_m_s_mean"], 1e3, 2), _fmt(r.get("paper_speed_m_s"), 1e3, 1),
             _fmt(r["speed_m_s_mean"] / r["paper_speed_m_s"], 1, 2) if _finite(r.get("paper_speed_m_s")) else "–"]
            for r in table.to_dict("records")
        ]
        parts += [
            "<h2>Against the paper's table 2</h2>",
            _html_table(["Surface", "Direction", "Period (s)", "paper", "Length (mm)", "paper", "Speed (mm/s)", "paper",
                         "speed ratio"], paper_rows, left=2, swatches=swatches) if paper_rows else "<p>No rows to compare.</p>",
            "<p class=\"muted\">Ge et al. (2019), table 2, horizontal surfaces; the paper gives a direction only for "
            "HDPE, its other surfaces are compared with forward runs.</p>",
        ]
    for heading, (caption, png) in figures.items():
        parts += [f"<h2>{html.escape(heading)}</h2>",
                  f"<figure>{_image(png, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>"]
    failed = experiments[experiments["status"] == "failed"]
    parts.append(f"<h2>Failed videos ({len(failed)})</h2>")
    if len(failed):
        parts.append(_html_table(["Video", "Surface", "Error"],
                                 [[r["name"], display_minus(r["surface"] or ""), r["error"]] for r in failed.to_dict("records")],
                                 left=3, wrap=(2,), row_classes=["failed"] * len(failed)))
    else:
        parts.append("<p>None: every video was analysed.</p>")
    video_rows = [
        [r["name"], display_minus(r["surface"] or ""), r["status"], "" if r["strides"] is None or pd.isna(r["strides"]) else str(int(r["strides"])),
         _fmt(r["elapsed_s"], 1, 1), "; ".join([*([r["note"]] if r.get("note") else []), *(r["warnings"] or [])])]
        for r in experiments.to_dict("records")
    ]
    parts += ["<h2>Videos</h2>",
              _html_table(["Video", "Surface", "Status", "Strides", "Analysis (s)", "Notes and warnings"], video_rows, left=3, wrap=(5,),
                          row_classes=["failed" if r[2] == "failed" else "" for r in video_rows]),
              "</body></html>"]
    return "\n".join(parts) + "\n"
