"""Per-surface statistics of stride tables, their comparison, and the paper's table 2.

The statistics pool the strides of every video of one surface and direction: means
and sample standard deviations (ddof = 1) over strides. The comparison with a
reference surface and direction (HDPE forward by default) gives, for the mean
stride speed,

* Welch's t-test over strides (two-sided p-value), and
* a two-stage bootstrap confidence interval of the difference of means: videos are
  resampled with replacement, then strides within each drawn video, so that the
  interval widens when videos disagree (strides of one video are not independent
  draws); with one video per group it reduces to resampling strides.

References
----------
Ge et al. (2019), table 2 (stride period, stride length and speed per surface).
Welch, B. L. (1947), "The generalization of 'Student's' problem when several
different population variances are involved", Biometrika 34, 28-35.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

from wormtrack.errors import check_all
from wormtrack.schema import COMPARISON_COLUMNS, PAPER_COLUMNS, REPORT_TABLE_COLUMNS, STRIDE_COLUMNS, require_columns

__all__ = [
    "PAPER_TABLE2",
    "surface_table",
    "welch_test",
    "bootstrap_mean_difference",
    "paper_key",
    "group_label",
    "with_paper_values",
]

PAPER_TABLE2 = pd.DataFrame(
    [
        ("HDPE", 1, 3.0, 0.028, 0.0089),
        ("HDPE", -1, 3.0, 0.022, 0.0070),
        ("Benchtop", 1, 3.5, 0.027, 0.0067),
        ("Wood", 1, 3.0, 0.012, 0.0038),
        ("Foam", 1, 3.0, 0.016, 0.0054),
        ("Aluminum", 1, 3.5, 0.021, 0.0058),
        ("Foam + HDPE", 1, 3.5, 0.021, 0.0058),
        ("HDPE @ 7.5°", 1, math.nan, 0.018, 0.0061),
    ],
    columns=["surface", "direction", *PAPER_COLUMNS],
)
"""Table 2 of Ge et al. (2019), horizontal surfaces, and the 7.5° incline of section 6
(stride length and speed; no period given). The paper gives a direction only for
HDPE; the other surfaces are taken as forward runs."""

_ALIASES = {"aluminium": "aluminum", "alu": "aluminum", "hdpefoam": "foamhdpe", "foamtohdpe": "foamhdpe",
            "foamhdpetransition": "foamhdpe", "bench": "benchtop"}


def paper_key(surface: str) -> str:
    """Normalised surface name for matching ('Foam + HDPE' -> 'foamhdpe', 'HDPE @ 7.5°' -> 'hdpe@7.5').

    Parameters
    ----------
    surface : str
        A surface label (a manifest's or the paper's), with its incline after ``@``.
    """
    name, at, incline = str(surface).partition("@")
    key = re.sub(r"[^a-z0-9]+", "", name.lower().replace("→", "to").replace("->", "to"))
    key = _ALIASES.get(key, key)
    number = re.search(r"-?\d+(?:\.\d+)?", incline) if at else None
    return f"{key}@{float(number.group()):g}" if number else key


def group_label(surface: str, incline_deg: float | None) -> str:
    """The table's surface label: the surface, and its incline to 0.1° when the board is not level.

    Parameters
    ----------
    surface : str
        The manifest's surface name.
    incline_deg : float or None
        The board's incline in degrees; None, NaN or one that rounds to 0.0° is level.

    Returns
    -------
    str
        ``'HDPE'``, ``'HDPE @ 7.5°'``, ``'hdpe @ 10.4°'`` (from 10.4069): an inclinometer
        reads to about 0.1°, so boards within it share a label and a row.
    """
    rounded = round(float(incline_deg), 1) if incline_deg is not None and math.isfinite(incline_deg) else 0.0
    if rounded == 0:
        return str(surface)
    return f"{surface} @ {rounded:.1f}°"


def welch_test(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """Welch's unequal-variance t-test of mean(a) - mean(b): ``(t, df, p)`` (two-sided).

    NaN when a group has fewer than two values. When both groups have zero
    variance the test is degenerate: p is 1 for equal means and 0 otherwise.

    Parameters
    ----------
    a, b : sequence of float
        The two samples (non-finite values are left out).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if len(a) < 2 or len(b) < 2:
        return math.nan, math.nan, math.nan
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    diff = a.mean() - b.mean()
    se2 = va + vb
    if se2 <= 0 or se2 < 1e-24 * max(a.mean() ** 2, b.mean() ** 2, 1e-300):
        return (0.0 if diff == 0 else math.copysign(math.inf, diff)), math.nan, (1.0 if diff == 0 else 0.0)
    t = diff / math.sqrt(se2)
    df = se2**2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    return float(t), float(df), float(2 * stats.t.sf(abs(t), df))


def _bootstrap_means(groups: Sequence[np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` two-stage bootstrap replicates of the pooled mean of ``groups`` (one array per video)."""
    groups = [g for g in groups if len(g)]
    n_videos = len(groups)
    chosen = rng.integers(0, n_videos, size=(n, n_videos))
    totals = np.zeros(n)
    counts = np.zeros(n)
    for j, values in enumerate(groups):
        for slot in range(n_videos):
            rows = np.flatnonzero(chosen[:, slot] == j)
            if rows.size:
                draws = values[rng.integers(0, len(values), size=(rows.size, len(values)))]
                totals[rows] += draws.sum(axis=1)
                counts[rows] += len(values)
    return totals / counts


def bootstrap_mean_difference(
    groups: Sequence[Sequence[float]], reference: Sequence[Sequence[float]], *, n_resamples: int = 2000,
    confidence: float = 0.95, seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of mean(groups) - mean(reference), two-stage.

    Parameters
    ----------
    groups, reference : sequence of sequences
        Stride values per video (each inner sequence is one video's strides).
    n_resamples : int
        Bootstrap replicates.
    confidence : float
        Coverage of the interval, in (0, 1).
    seed : int
        Seed of the generator (the interval is reproducible).

    Returns
    -------
    (low, high) : floats; NaN when either side has no values.
    """
    check_all(
        [
            None if n_resamples >= 10 else f"n_resamples must be at least 10, got {n_resamples}",
            None if 0 < confidence < 1 else f"confidence must lie in (0, 1), got {confidence}",
        ],
        context="bootstrap_mean_difference",
    )
    a = [np.asarray(g, dtype=float)[np.isfinite(np.asarray(g, dtype=float))] for g in groups]
    b = [np.asarray(g, dtype=float)[np.isfinite(np.asarray(g, dtype=float))] for g in reference]
    if not any(len(g) for g in a) or not any(len(g) for g in b):
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    diff = _bootstrap_means(a, n_resamples, rng) - _bootstrap_means(b, n_resamples, rng)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(diff, [tail, 100 - tail])
    return float(low), float(high)


def _std(values: pd.Series) -> float:
    return float(values.std(ddof=1)) if values.count() >= 2 else math.nan


def surface_table(
    strides: pd.DataFrame,
    *,
    reference: tuple[str, int] | None = ("HDPE", 1),
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    surfaces: Sequence[str] | None = None,
) -> pd.DataFrame:
    """One row per surface and direction: counts, means, spreads and the speed comparison.

    Parameters
    ----------
    strides : DataFrame
        The strides of many videos: :data:`~wormtrack.schema.STRIDE_COLUMNS` plus
        ``surface`` and ``video`` (any label that tells videos apart).
    reference : (surface, direction) or None
        Row every other row's mean speed is compared with. The surface matches
        case-insensitively and by :func:`paper_key` ('aluminium' = 'Aluminum'). When
        it is absent, the first row is the reference; None skips the comparison.
    n_resamples, confidence, seed
        Settings of :func:`bootstrap_mean_difference`.
    surfaces : sequence of str, optional
        Order of the surfaces (default: order of first appearance).

    Returns
    -------
    DataFrame with :data:`~wormtrack.schema.REPORT_TABLE_COLUMNS` then
    :data:`~wormtrack.schema.COMPARISON_COLUMNS`. Direction
    +1 comes before -1 within a surface. ``slip_m_mean`` is the mean slip of the
    anchor that should hold, over both anchors of every stride (the mean of the
    back and front columns, which are also given). Standard deviations need two
    strides (NaN otherwise). The reference row has a zero difference and no test.
    """
    require_columns(strides, ("surface", "video", *STRIDE_COLUMNS), context="surface_table's strides")
    columns = list(REPORT_TABLE_COLUMNS) + list(COMPARISON_COLUMNS)
    if strides.empty:
        return pd.DataFrame({c: pd.Series(dtype=object if c in ("surface", "reference") else "float64") for c in columns})
    order = list(dict.fromkeys(list(surfaces or []) + list(strides["surface"])))
    rank = {s: i for i, s in enumerate(order)}
    groups = sorted(strides.groupby(["surface", "direction"], sort=False), key=lambda g: (rank[g[0][0]], -g[0][1]))
    rows = []
    for (surface, direction), group in groups:
        back, front = group["back_slip_m"].mean(), group["front_slip_m"].mean()
        rows.append(
            {
                "surface": surface,
                "direction": int(direction),
                "videos": int(group["video"].nunique()),
                "strides": int(len(group)),
                "period_s_mean": float(group["period_s"].mean()),
                "period_s_std": _std(group["period_s"]),
                "length_m_mean": float(group["length_m"].mean()),
                "length_m_std": _std(group["length_m"]),
                "speed_m_s_mean": float(group["speed_m_s"].mean()),
                "speed_m_s_std": _std(group["speed_m_s"]),
                "slip_m_mean": float(pd.concat([group["back_slip_m"], group["front_slip_m"]]).mean()),
                "back_slip_m_mean": float(back),
                "front_slip_m_mean": float(front),
            }
        )
    table = pd.DataFrame(rows)
    for column in COMPARISON_COLUMNS[2:]:
        table[column] = math.nan
    table["reference"] = None
    if reference is not None and len(table):
        ref_surface, ref_direction = reference
        match = table.index[(table["surface"].map(paper_key) == paper_key(ref_surface)) & (table["direction"] == int(ref_direction))]
        ref_row = table.loc[match[0] if len(match) else table.index[0]]
        label = f"{ref_row['surface']} {'forward' if ref_row['direction'] > 0 else 'backward'}"
        per_video = {
            key: [g["speed_m_s"].to_numpy() for _, g in group.groupby("video", sort=False)]
            for key, group in strides.groupby(["surface", "direction"], sort=False)
        }
        ref_key = (ref_row["surface"], int(ref_row["direction"]))
        ref_speeds = np.concatenate(per_video[ref_key])
        for i, row in table.iterrows():
            key = (row["surface"], int(row["direction"]))
            table.at[i, "reference"] = label
            if key == ref_key:
                table.at[i, "speed_diff_m_s"] = 0.0
                continue
            speeds = np.concatenate(per_video[key])
            table.at[i, "speed_diff_m_s"] = float(speeds.mean() - ref_speeds.mean())
            low, high = bootstrap_mean_difference(per_video[key], per_video[ref_key], n_resamples=n_resamples,
                                                  confidence=confidence, seed=seed)
            t, df, p = welch_test(speeds, ref_speeds)
            table.loc[i, ["speed_diff_ci_low_m_s", "speed_diff_ci_high_m_s", "welch_t", "welch_df", "welch_p"]] = [low, high, t, df, p]
    return table[columns]


def with_paper_values(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the paper's table-2 values of each row's surface and direction (NaN when it has none).

    Parameters
    ----------
    table : DataFrame
        A report's table (:func:`surface_table`): its ``surface`` and ``direction``
        are matched with :data:`PAPER_TABLE2` by :func:`paper_key`; the
        :data:`~wormtrack.schema.PAPER_COLUMNS` are added.
    """
    paper = PAPER_TABLE2.assign(_key=PAPER_TABLE2["surface"].map(paper_key)).drop(columns="surface")
    out = table.assign(_key=table["surface"].map(paper_key))
    merged = out.merge(paper, on=["_key", "direction"], how="left")
    return merged.drop(columns="_key")
