"""Surface-comparison reports: manifests, aggregation, cache, execution, failure isolation, HTML.

The analysis of one video is replaced by :func:`fake_analysis`, whose "videos" are
small files: a JSON spec that the simulator turns into a trajectory and its
ground-truth stride table (``wormtrack.strides.stride_table_from_schedule``), or a
literal stride table in CSV for hand-computed statistics. It logs each call to
``calls.log`` beside the video, which counts calls across processes.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from conftest import SHARED
from planar_scene import truth_lengths_over
from wormtrack.cli import main
from wormtrack.errors import InputError, VideoError
from wormtrack.gait import Table1Gait
from wormtrack.model import RobotParams
from wormtrack.report import (
    PAPER_TABLE2, TABLE_COLUMNS, Experiment, ReportConfig, bootstrap_mean_difference, load_manifest, run_report, save_report,
    surface_table, welch_test, with_paper_values,
)
from wormtrack.report.aggregate import group_label
from wormtrack.report.render import format_mean_spread
from wormtrack.simulate import simulate
from wormtrack.strides import STRIDE_COLUMNS, stride_table_from_schedule

# Report settings for runs that check numbers, not the figure files.
FAST = {"progress": False, "n_resamples": 50, "figure_formats": ("png",)}


def make_report(manifest, out, **settings):
    """A report into ``out`` as ``wormtrack report`` makes it: ``out/videos`` is the cache."""
    report = run_report(manifest, ReportConfig(**settings), cache_dir=Path(out) / "videos")
    save_report(report, out)
    return report

# --------------------------------------------------------------------------- fake analysis


def simulated_experiment(spec: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Ground truth of a simulated table-1 gait run: stride table and a 30 fps trajectory."""
    params = RobotParams(mu_s_high=spec.get("mu_s_high", 1.0))
    gait = Table1Gait(direction=spec.get("direction", "forward"), reverse_every_strides=spec.get("reverse_every_strides"))
    inputs = gait.inputs(spec.get("duration_s", 9.0), params.ts, sa=params.sa)
    frame = simulate(params, inputs).to_frame()
    strides = stride_table_from_schedule(frame, inputs.schedule, m_back=params.m1, m_front=params.m2)
    video = frame.iloc[::33].reset_index(drop=True)
    trajectory = pd.DataFrame({
        "frame": np.arange(len(video)), "t_s": video["t_s"], "back_x_m": video["back_x_m"],
        "front_x_m": video["front_x_m"], "cm_x_m": video["cm_x_m"], "back_ok": 1, "front_ok": 1,
    })
    return strides, trajectory


def fake_analysis(experiment, config):
    path = Path(experiment.video)
    with open(path.parent / "calls.log", "a", encoding="utf-8") as log:
        log.write(path.name + "\n")
    text = path.read_text(encoding="utf-8")
    if not text.startswith("{"):
        return pd.read_csv(path), None, {"source": "table"}
    spec = json.loads(text)
    if "fail" in spec:
        raise VideoError(spec["fail"])
    if spec.get("crash"):
        os._exit(3)
    if spec.get("segfault"):
        os.kill(os.getpid(), signal.SIGSEGV)
    if spec.get("exit"):
        sys.exit(0)
    if "warn" in spec:
        warnings.warn(spec["warn"])
    strides, trajectory = simulated_experiment(spec)
    scale = (config or {}).get("scale", 1.0)
    strides = strides.assign(length_m=strides["length_m"] * scale, speed_m_s=strides["speed_m_s"] * scale)
    return {"strides": strides, "trajectory": trajectory, "summary": {"strides": len(strides)}}


def calls(folder: Path) -> list[str]:
    log = folder / "calls.log"
    return log.read_text(encoding="utf-8").split() if log.exists() else []


def write_video(folder: Path, name: str, **spec) -> Path:
    path = folder / name
    path.write_text(json.dumps(spec), encoding="utf-8")
    return path


@pytest.fixture
def sim_set(tmp_path) -> Path:
    """Four simulated videos on two surfaces, both directions on HDPE; returns the manifest."""
    data = tmp_path / "data"
    data.mkdir()
    write_video(data, "hdpe_fwd_1.mp4", direction="forward", duration_s=9.0)
    write_video(data, "hdpe_fwd_2.mp4", direction="forward", duration_s=12.0)
    write_video(data, "hdpe_bwd.mp4", direction="backward", duration_s=9.0)
    write_video(data, "wood_fwd.mp4", direction="forward", duration_s=9.0, mu_s_high=0.5)
    manifest = data / "manifest.csv"
    manifest.write_text(
        "video,surface,direction,px_per_m,notes\n"
        "hdpe_fwd_1.mp4,HDPE,forward,2000,\n"
        "hdpe_fwd_2.mp4,HDPE,forward,2000,\n"
        "hdpe_bwd.mp4,HDPE,backward,2000,\n"
        "wood_fwd.mp4,Wood,auto,2000,lower grip\n",
        encoding="utf-8",
    )
    return manifest


def stride_row(stride, direction, period, length, back_slip=0.0, front_slip=0.0):
    return {"stride": stride, "direction": direction, "t_start_s": 3.0 * stride, "t_end_s": 3.0 * stride + period,
            "period_s": period, "length_m": length, "speed_m_s": length / period, "protrusion_s": 1.2,
            "stance_s": period - 1.2, "back_slip_m": back_slip, "front_slip_m": front_slip}


# --------------------------------------------------------------------------- manifest


def test_manifest_resolves_paths_directions_and_sidecar(tmp_path):
    (tmp_path / "clips").mkdir()
    for name in ("a.mp4", "b.mp4", "c.mp4"):
        (tmp_path / "clips" / name).write_bytes(b"x")
    (tmp_path / "clips" / "b.json").write_text(json.dumps(
        {"surface": "Wood", "px_per_m": 1500.0, "front_side": "left", "fps": 30.0, "marker": {"side_mm": 40.0},
         "direction": "backward", "unrelated": [1, 2]}))
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        "# comment line\n"
        "video,surface,direction,incline_deg,repeat,px_per_m,marker_mm,front_side,notes\n"
        "clips/a.mp4,HDPE,forward,0,1,2000,,right,first\n"
        "clips/b.mp4,,,,2,1800,,,from sidecar\n"
        f"{tmp_path / 'clips' / 'c.mp4'},Foam,-1,7.5,,,50,,\n"
    )
    table = load_manifest(manifest)
    assert list(table["name"]) == ["a", "b", "c"]
    assert table["error"].isna().all()
    assert list(table["video"]) == [str(tmp_path / "clips" / n) for n in ("a.mp4", "b.mp4", "c.mp4")]
    assert list(table["direction"]) == [1, -1, -1]
    b = table.iloc[1]
    # Labels and settings the row leaves empty come from the sidecar; its own scale wins,
    # and a sidecar's scale is left to the analysis (which reads the sidecar itself).
    assert b["surface"] == "Wood" and b["px_per_m"] == 1800.0 and b["front_side"] == "left"
    assert b["fps"] == 30.0 and np.isnan(b["marker_mm"]) and b["repeat"] == 2
    assert table.iloc[2]["incline_deg"] == 7.5 and table.iloc[2]["marker_mm"] == 50.0
    assert np.isnan(table.iloc[0]["marker_mm"]) and table.iloc[0]["notes"] == "first"


def test_manifest_toml_equals_csv(tmp_path):
    for name in ("a.mp4", "b.mp4"):
        (tmp_path / name).write_bytes(b"x")
    (tmp_path / "m.csv").write_text("video,surface,direction,px_per_m\na.mp4,HDPE,forward,2000\nb.mp4,Wood,auto,\n")
    (tmp_path / "m.toml").write_text(
        '[[experiment]]\nvideo = "a.mp4"\nsurface = "HDPE"\ndirection = "forward"\npx_per_m = 2000\n\n'
        '[[experiment]]\nvideo = "b.mp4"\nsurface = "Wood"\ndirection = "auto"\n'
    )
    pd.testing.assert_frame_equal(load_manifest(tmp_path / "m.csv"), load_manifest(tmp_path / "m.toml"))


def test_manifest_bad_rows_get_their_own_errors(tmp_path):
    for name in ("ok.mp4", "bad_dir.mp4", "neg.mp4", "nosurf.mp4", "sidecar.mp4"):
        (tmp_path / name).write_bytes(b"x")
    (tmp_path / "sidecar.json").write_text("{not json")
    (tmp_path / "m.csv").write_text(
        "video,surface,direction,px_per_m,front_side\n"
        "ok.mp4,HDPE,forward,2000,right\n"
        "missing.mp4,HDPE,forward,2000,right\n"
        "bad_dir.mp4,HDPE,sideways,2000,right\n"
        "neg.mp4,HDPE,forward,-3,up\n"
        "nosurf.mp4,,forward,2000,\n"
        "sidecar.mp4,HDPE,,,\n"
        ",HDPE,,,\n"
    )
    with open(tmp_path / "m.csv", "a") as handle:
        handle.write("ok.mp4,HDPE,,2000,,40\n")  # 8: px_per_m and marker_mm
    (tmp_path / "m.csv").write_text((tmp_path / "m.csv").read_text().replace("px_per_m,front_side\n", "px_per_m,front_side,marker_mm\n", 1))
    table = load_manifest(tmp_path / "m.csv")
    errors = dict(zip(table["row"], table["error"]))
    assert errors[1] is None
    assert "missing.mp4 not found" in errors[2]
    assert "direction must be forward, backward, auto" in errors[3] and "'sideways'" in errors[3]
    assert "px_per_m must be positive" in errors[4] and "front_side must be 'right' or 'left'" in errors[4]
    assert "no surface given" in errors[5]
    assert "unreadable sidecar sidecar.json" in errors[6]
    assert "no video given" in errors[7]
    assert errors[8] is None  # several scales are allowed: the analysis tries them in turn
    assert table.iloc[7][["px_per_m", "marker_mm"]].tolist() == [2000.0, 40.0]


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("absent.csv", None, "does not exist"),
        ("novideo.csv", "clip,surface\na.mp4,HDPE\n", "has no 'video' column"),
        ("empty.csv", "", "is empty"),
        ("header.csv", "video,surface\n", "lists no experiments"),
        ("bad.toml", "[[experiment]\nvideo=", "is not valid TOML"),
        ("table.toml", '[[run]]\nvideo = "a.mp4"\n', "unknown top-level keys"),
        ("m.xlsx", "x", "must be a .csv or .toml file"),
    ],
)
def test_manifest_file_errors(tmp_path, name, text, message):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_manifest(path)


def test_manifest_warns_about_unknown_columns(tmp_path):
    (tmp_path / "a.mp4").write_bytes(b"x")
    (tmp_path / "m.csv").write_text("video,surface,colour\na.mp4,HDPE,red\n")
    with pytest.warns(UserWarning, match="ignoring unknown columns colour"):
        table = load_manifest(tmp_path / "m.csv")
    assert table["error"].isna().all()


# --------------------------------------------------------------------------- aggregation


def test_surface_table_matches_hand_computed_values():
    strides = pd.DataFrame(
        [stride_row(0, 1, 3.0, 0.030, 0.001, 0.003), stride_row(1, 1, 3.0, 0.027, 0.002, 0.002)]  # HDPE video a
        + [stride_row(0, 1, 3.0, 0.024, 0.000, 0.004)]  # HDPE video b
        + [stride_row(0, -1, 3.0, 0.021, 0.001, 0.001), stride_row(1, -1, 3.0, 0.021, 0.003, 0.003)]  # HDPE backward
        + [stride_row(0, 1, 2.0, 0.010), stride_row(1, 1, 4.0, 0.012)]  # Wood
    )
    strides["surface"] = ["HDPE"] * 5 + ["Wood"] * 2
    strides["video"] = ["a", "a", "b", "c", "c", "d", "d"]
    table = surface_table(strides, n_resamples=200)
    assert list(table.columns[: len(TABLE_COLUMNS)]) == list(TABLE_COLUMNS)
    assert list(zip(table["surface"], table["direction"])) == [("HDPE", 1), ("HDPE", -1), ("Wood", 1)]
    fwd, bwd, wood = (table.iloc[i] for i in range(3))
    assert (fwd["videos"], fwd["strides"]) == (2, 3) and (bwd["videos"], bwd["strides"]) == (1, 2)
    assert fwd["length_m_mean"] == pytest.approx(0.027)
    assert fwd["length_m_std"] == pytest.approx(0.003)  # deviations -/+0.003, 0 -> sqrt(18e-6 / 2)
    assert fwd["speed_m_s_mean"] == pytest.approx(0.009)
    assert fwd["period_s_mean"] == 3.0 and fwd["period_s_std"] == 0.0
    assert fwd["slip_m_mean"] == pytest.approx(0.002)  # (1+2+0+3+2+4)/6 mm
    assert fwd["back_slip_m_mean"] == pytest.approx(0.001) and fwd["front_slip_m_mean"] == pytest.approx(0.003)
    assert bwd["length_m_std"] == 0.0 and bwd["speed_m_s_mean"] == pytest.approx(0.007)
    assert wood["period_s_mean"] == 3.0 and wood["period_s_std"] == pytest.approx(np.sqrt(2.0))
    assert wood["speed_m_s_mean"] == pytest.approx((0.005 + 0.003) / 2)
    assert wood["speed_m_s_std"] == pytest.approx(np.std([0.005, 0.003], ddof=1))
    # Comparison with HDPE forward, the default reference.
    assert set(table["reference"]) == {"HDPE forward"}
    assert fwd["speed_diff_m_s"] == 0.0 and np.isnan(fwd["welch_p"])
    assert wood["speed_diff_m_s"] == pytest.approx(0.004 - 0.009)
    expected = stats.ttest_ind([0.005, 0.003], [0.010, 0.009, 0.008], equal_var=False)
    assert wood["welch_p"] == pytest.approx(expected.pvalue) and wood["welch_t"] == pytest.approx(expected.statistic)
    assert wood["speed_diff_ci_low_m_s"] <= wood["speed_diff_m_s"] <= wood["speed_diff_ci_high_m_s"]


def test_surface_table_reference_choice_and_single_stride():
    strides = pd.DataFrame([stride_row(0, 1, 3.0, 0.02), stride_row(0, 1, 3.5, 0.01)])
    strides["surface"], strides["video"] = ["Foam", "Aluminium"], ["f", "al"]
    table = surface_table(strides, reference=("aluminum", 1), n_resamples=50)
    assert list(table["surface"]) == ["Foam", "Aluminium"]
    assert set(table["reference"]) == {"Aluminium forward"}
    assert np.isnan(table.loc[0, "length_m_std"]) and np.isnan(table.loc[0, "welch_p"])  # one stride each
    assert table.loc[0, "speed_diff_m_s"] == pytest.approx(0.02 / 3 - 0.01 / 3.5)
    # A reference that is absent falls back to the first row; None skips the comparison.
    assert set(surface_table(strides, reference=("HDPE", 1), n_resamples=50)["reference"]) == {"Foam forward"}
    assert surface_table(strides, reference=None)["speed_diff_m_s"].isna().all()
    empty = surface_table(strides.iloc[:0])
    assert empty.empty and list(empty.columns[: len(TABLE_COLUMNS)]) == list(TABLE_COLUMNS)


def test_welch_test_agrees_with_scipy(rng):
    for n_a, n_b, sd_b in ((5, 9, 1.0), (30, 4, 3.0), (2, 2, 0.5)):
        a, b = rng.normal(0.0, 1.0, n_a), rng.normal(0.4, sd_b, n_b)
        t, df, p = welch_test(a, b)
        expected = stats.ttest_ind(a, b, equal_var=False)
        assert t == pytest.approx(expected.statistic) and p == pytest.approx(expected.pvalue)
        assert df == pytest.approx(expected.df)
    assert welch_test([1.0, 1.0], [1.0, 1.0])[2] == 1.0  # no spread, equal means
    assert welch_test([1.0, 1.0], [2.0, 2.0])[2] == 0.0
    assert all(np.isnan(welch_test([1.0], [1.0, 2.0])))


def test_bootstrap_interval_covers_and_matches_normal_theory(rng):
    a, b = rng.normal(1.0, 0.2, 200), rng.normal(0.8, 0.3, 150)
    low, high = bootstrap_mean_difference([a], [b], n_resamples=4000, seed=1)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    assert low < a.mean() - b.mean() < high
    assert (high - low) == pytest.approx(2 * 1.96 * se, rel=0.1)
    assert bootstrap_mean_difference([a], [b], n_resamples=500, seed=1) == bootstrap_mean_difference([a], [b], n_resamples=500, seed=1)
    # Videos that disagree widen the interval beyond what pooled strides say.
    videos = [rng.normal(m, 0.05, 20) for m in (0.6, 1.0, 1.4)]
    reference = [rng.normal(1.0, 0.05, 20) for _ in range(3)]
    two_stage = np.diff(bootstrap_mean_difference(videos, reference, n_resamples=2000))[0]
    pooled = np.diff(bootstrap_mean_difference([np.concatenate(videos)], [np.concatenate(reference)], n_resamples=2000))[0]
    assert two_stage > 3 * pooled


def test_paper_values_beside_measured():
    table = pd.DataFrame({"surface": ["hdpe", "HDPE", "aluminium", "Foam + HDPE", "Wood"], "direction": [1, -1, 1, 1, -1]})
    merged = with_paper_values(table)
    assert list(merged["paper_speed_m_s"][:4]) == [0.0089, 0.0070, 0.0058, 0.0058]
    assert list(merged["paper_period_s"][:4]) == [3.0, 3.0, 3.5, 3.5]
    assert np.isnan(merged.loc[4, "paper_length_m"])  # the paper has no backward run on wood
    assert "paper_speed_m_s" in merged.columns and len(merged) == len(table)


def test_paper_table_is_the_one_in_model_md():
    text = (SHARED / "MODEL.md").read_text(encoding="utf-8")
    block = text.split("Measured on horizontal surfaces (paper table 2):", 1)[1].split("Direction reversed", 1)[0]
    rows = re.findall(r"^\s{4}(\S.*?)\s{2,}([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*$", block, re.MULTILINE)
    assert len(rows) == 7
    for name, period, length, speed in rows:
        surface = name.replace(" forward", "").replace(" backward", "").strip()
        sign = -1 if "backward" in name else 1
        match = PAPER_TABLE2[(PAPER_TABLE2["surface"] == surface) & (PAPER_TABLE2["direction"] == sign)]
        assert match[["paper_period_s", "paper_length_m", "paper_speed_m_s"]].values.tolist() == [
            [float(period), float(length), float(speed)]], name
    incline = re.search(r"HDPE at 7\.5°: stride ([\d.]+) m, speed ([\d.]+) m/s", text)
    slope = PAPER_TABLE2[PAPER_TABLE2["surface"] == "HDPE @ 7.5°"].iloc[0]
    assert (slope["paper_length_m"], slope["paper_speed_m_s"]) == (float(incline[1]), float(incline[2]))


# --------------------------------------------------------------------------- run_report


def assert_self_contained(page: str) -> None:
    assert not re.search(r"https?://|//[a-z0-9.-]+\.[a-z]{2,}/", page, re.IGNORECASE)
    assert "<script" not in page.lower() and "<link" not in page.lower() and "@import" not in page
    sources = re.findall(r'src="([^"]*)"', page)
    assert sources, "the page should embed figures"
    for source in sources:
        assert source.startswith("data:image/png;base64,")
        assert base64.b64decode(source.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_run_report_against_simulated_ground_truth(sim_set, tmp_path):
    out = tmp_path / "report"
    report = make_report(sim_set, out, jobs=1, analyze=fake_analysis, with_paper=True, progress=False, n_resamples=200)
    assert sorted(calls(sim_set.parent)) == ["hdpe_bwd.mp4", "hdpe_fwd_1.mp4", "hdpe_fwd_2.mp4", "wood_fwd.mp4"]
    assert report.failures.empty and set(report.experiments["status"]) == {"analysed"}
    truth = {name: simulated_experiment(spec)[0] for name, spec in (
        ("hdpe_fwd", {"duration_s": 9.0}), ("hdpe_fwd_2", {"duration_s": 12.0}),
        ("hdpe_bwd", {"direction": "backward"}), ("wood", {"mu_s_high": 0.5}))}
    fwd = pd.concat([truth["hdpe_fwd"], truth["hdpe_fwd_2"]])
    table = pd.read_csv(out / "table.csv")
    assert list(table.columns[: len(TABLE_COLUMNS)]) == list(TABLE_COLUMNS)
    assert list(zip(table["surface"], table["direction"])) == [("HDPE", 1), ("HDPE", -1), ("Wood", 1)]
    assert list(table["videos"]) == [2, 1, 1] and list(table["strides"]) == [7, 3, 3]
    assert table.loc[0, "length_m_mean"] == pytest.approx(fwd["length_m"].mean(), rel=1e-6)
    assert table.loc[0, "speed_m_s_std"] == pytest.approx(fwd["speed_m_s"].std(ddof=1), rel=1e-5)
    assert table.loc[1, "speed_m_s_mean"] == pytest.approx(truth["hdpe_bwd"]["speed_m_s"].mean(), rel=1e-6)
    assert table.loc[2, "speed_m_s_mean"] == pytest.approx(truth["wood"]["speed_m_s"].mean(), rel=1e-6)
    # Lower grip on wood slows the robot, and the comparison sees it.
    assert table.loc[2, "speed_diff_ci_high_m_s"] < 0 and table.loc[2, "welch_p"] < 0.05
    assert table.loc[0, "paper_speed_m_s"] == 0.0089 and table.loc[1, "paper_length_m"] == 0.022
    # Outputs: per-video folders, figures, markdown, a self-contained page, provenance.
    for name in ("hdpe_fwd_1", "hdpe_fwd_2", "hdpe_bwd", "wood_fwd"):
        folder = out / "videos" / name
        assert {"strides.csv", "trajectory.csv", "summary.json", "cache.json"} <= {p.name for p in folder.iterdir()}
    for stem in ("surfaces", "speed_vs_length", "trajectories"):
        assert (out / "figures" / f"{stem}.png").stat().st_size > 5000
        assert (out / "figures" / f"{stem}.svg").read_text().lstrip().startswith("<?xml")
    markdown = (out / "table.md").read_text()
    assert "| HDPE | forward (+1) | 2 | 7 |" in markdown and "Paper speed (mm/s)" in markdown
    page = (out / "report.html").read_text()
    assert_self_contained(page)
    assert "Against the paper's table 2" in page and "Failed videos (0)" in page
    record = json.loads((out / "report.json").read_text())
    assert record["provenance"]["inputs"]["manifest"]["sha256"]
    assert record["provenance"]["settings"]["analysis"].endswith("fake_analysis")
    assert [v["status"] for v in record["videos"]] == ["analysed"] * 4


@pytest.mark.slow
def test_cache_hit_and_invalidation(sim_set, tmp_path):
    out = tmp_path / "report"
    options = dict(jobs=1, analyze=fake_analysis, **FAST)
    first = make_report(sim_set, out, **options)
    assert len(calls(sim_set.parent)) == 4
    second = make_report(sim_set, out, **options)
    assert len(calls(sim_set.parent)) == 4  # nothing re-analysed
    assert second.n_cached == 4 and set(second.experiments["status"]) == {"cached"}
    pd.testing.assert_frame_equal(first.table, second.table)

    # Three videos change in three ways; each of them, and only they, run again:
    # a per-video setting of the manifest, the video file itself, and a sidecar the analysis reads.
    sim_set.write_text(sim_set.read_text().replace("wood_fwd.mp4,Wood,auto,2000", "wood_fwd.mp4,Wood,auto,2100"))
    video = sim_set.parent / "hdpe_bwd.mp4"
    video.write_text(video.read_text().replace("9.0", "6.0"))
    (sim_set.parent / "hdpe_fwd_2.json").write_text('{"front_side": "right"}')
    changed = make_report(sim_set, out, **options)
    assert sorted(calls(sim_set.parent)[4:]) == ["hdpe_bwd.mp4", "hdpe_fwd_2.mp4", "wood_fwd.mp4"]
    assert changed.n_cached == 1 and changed.table.loc[1, "strides"] == 2
    # A global setting changes: everything runs again, and the results follow it.
    scaled = make_report(sim_set, out, analysis_config={"scale": 2.0}, **options)
    assert len(calls(sim_set.parent)) == 11
    assert scaled.table.loc[0, "length_m_mean"] == pytest.approx(2 * first.table.loc[0, "length_m_mean"])
    # A renamed surface only regroups, and a damaged cache folder is a miss, not an error.
    sim_set.write_text(sim_set.read_text().replace(",Wood,", ",Oak,"))
    (out / "videos" / "hdpe_fwd_1" / "strides.csv").write_text("garbage\n")
    regrouped = make_report(sim_set, out, analysis_config={"scale": 2.0}, **options)
    assert calls(sim_set.parent)[11:] == ["hdpe_fwd_1.mp4"]
    assert "Oak" in set(regrouped.table["surface"]) and regrouped.n_cached == 3
    # cache=False runs everything.
    make_report(sim_set, out, analysis_config={"scale": 2.0}, cache=False, **options)
    assert len(calls(sim_set.parent)) == 16


@pytest.mark.slow
def test_cache_follows_the_analysis_code(sim_set, tmp_path, monkeypatch):
    """Editing the analysis (a user's module here) invalidates its cached results, as a version bump would."""
    import importlib

    module = tmp_path / "lab_analysis.py"
    module.write_text("from test_report import fake_analysis\n\ndef analyse(experiment, config):\n"
                      "    return fake_analysis(experiment, config)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    lab = importlib.import_module("lab_analysis")
    options = dict(jobs=1, **FAST)
    make_report(sim_set, tmp_path / "o", analyze=lab.analyse, **options)
    assert make_report(sim_set, tmp_path / "o", analyze=lab.analyse, **options).n_cached == 4
    module.write_text(module.read_text() + "# scale fixed\n")
    lab = importlib.reload(lab)
    assert make_report(sim_set, tmp_path / "o", analyze=lab.analyse, **options).n_cached == 0
    assert len(calls(sim_set.parent)) == 8


@pytest.mark.slow
def test_failures_are_listed_and_the_rest_runs(sim_set, tmp_path):
    data = sim_set.parent
    write_video(data, "broken.mp4", fail="no yellow casing found in broken.mp4")
    write_video(data, "noisy.mp4", direction="forward", warn="video ends early: 40 of 300 frames decoded")
    sim_set.write_text(sim_set.read_text() + "broken.mp4,Foam,forward,2000,\nmissing.mp4,Foam,forward,2000,\n"
                       "noisy.mp4,HDPE,sideways,2000,\nnoisy.mp4,HDPE,backward,2000,\n")
    out = tmp_path / "report"
    report = make_report(sim_set, out, jobs=1, analyze=fake_analysis, **FAST)
    assert "missing.mp4" not in calls(data) and calls(data).count("noisy.mp4") == 1
    failed = dict(zip(report.failures["row"], report.failures["error"]))
    assert failed == {
        5: "no yellow casing found in broken.mp4",
        6: f"video missing.mp4 not found (looked for {data / 'missing.mp4'})",
        7: "direction must be forward, backward, auto, +1 or -1, got 'sideways'",
    }
    assert list(report.experiments["status"]) == ["analysed"] * 4 + ["failed"] * 3 + ["analysed"]
    noisy = report.experiments.iloc[7]
    assert noisy["warnings"][0] == "video ends early: 40 of 300 frames decoded"
    assert "the manifest says backward but no stride went that way" in noisy["warnings"]
    assert "Foam" not in set(report.table["surface"])  # its only video failed
    assert report.table.loc[0, "videos"] == 3
    page = (out / "report.html").read_text()
    assert "Failed videos (3)" in page and "no yellow casing found in broken.mp4" in page
    assert "`broken`: no yellow casing found" in (out / "table.md").read_text()
    assert [v["error"] is not None for v in json.loads((out / "report.json").read_text())["videos"]] == [False] * 4 + [True] * 3 + [False]


def test_every_video_failing_gives_an_empty_report(tmp_path):
    write_video(tmp_path, "a.mp4", fail="unreadable")
    (tmp_path / "m.csv").write_text("video,surface\na.mp4,HDPE\n")
    report = make_report(tmp_path / "m.csv", tmp_path / "out", jobs=1, analyze=fake_analysis, progress=False,
                        figure_formats=("png",))
    assert report.table.empty and len(report.failures) == 1
    assert list(pd.read_csv(tmp_path / "out" / "table.csv").columns[: len(TABLE_COLUMNS)]) == list(TABLE_COLUMNS)
    assert_self_contained((tmp_path / "out" / "report.html").read_text())


@pytest.mark.slow
def test_process_pool_matches_serial_and_isolates_a_crash(sim_set, tmp_path):
    serial = make_report(sim_set, tmp_path / "serial", jobs=1, analyze=fake_analysis, **FAST)
    write_video(sim_set.parent, "crash.mp4", crash=True)
    sim_set.write_text(sim_set.read_text() + "crash.mp4,Foam,forward,2000,\n")
    pooled = make_report(sim_set, tmp_path / "pool", jobs=2, analyze=fake_analysis, **FAST)
    pd.testing.assert_frame_equal(serial.table, pooled.table)
    assert list(pooled.failures["name"]) == ["crash"]
    assert "worker process died" in pooled.failures.loc[0, "error"]
    assert list(pooled.experiments["status"][:4]) == ["analysed"] * 4


@pytest.mark.slow
def test_workers_killed_by_signals_and_sys_exit_are_failures_not_the_end(sim_set, tmp_path):
    """A worker killed by SIGSEGV while others are still queued (the pool breaks under
    submit), and an analysis that calls sys.exit(0), fail their own rows only."""
    for i in range(3):
        write_video(sim_set.parent, f"segv{i}.mp4", segfault=True, copy=i)
    write_video(sim_set.parent, "quits.mp4", exit=True)
    rows = "".join(f"segv{i}.mp4,Foam,forward,2000,\n" for i in range(3)) + "quits.mp4,Foam,forward,2000,\n"
    sim_set.write_text(sim_set.read_text() + rows)
    for jobs in (1, 2):
        if jobs == 1:  # a segfault in this process would end the test run: sys.exit only
            manifest = sim_set.parent / "quits.csv"
            manifest.write_text(sim_set.read_text().replace("".join(f"segv{i}.mp4,Foam,forward,2000,\n" for i in range(3)), ""))
        else:
            manifest = sim_set
        report = make_report(manifest, tmp_path / f"out{jobs}", jobs=jobs, analyze=fake_analysis, **FAST)
        failed = dict(zip(report.failures["name"], report.failures["error"]))
        assert "sys.exit(0)" in failed.pop("quits")
        assert set(failed) == ({f"segv{i}" for i in range(3)} if jobs == 2 else set())
        assert all("worker process died" in error for error in failed.values())
        assert (report.experiments["status"] == "analysed").sum() == 4
        assert (tmp_path / f"out{jobs}" / "report.html").is_file()


@pytest.mark.slow
def test_cache_is_checked_duplicates_refused_and_reruns_identical(sim_set, tmp_path):
    out = tmp_path / "out"
    first = make_report(sim_set, out, jobs=1, analyze=fake_analysis, **FAST)
    again = make_report(sim_set, out, jobs=1, analyze=fake_analysis, **FAST)
    assert (again.experiments["status"] == "cached").all()
    pd.testing.assert_frame_equal(first.table, again.table, check_exact=True)  # to the last digit

    # Strides edited by hand are not the analysis's: that video is analysed again.
    edited = out / "videos" / "hdpe_fwd_1" / "strides.csv"
    table = pd.read_csv(edited)
    table.loc[0, "length_m"] *= 2
    table.to_csv(edited, index=False)
    third = make_report(sim_set, out, jobs=1, analyze=fake_analysis, **FAST)
    status = dict(zip(third.experiments["name"], third.experiments["status"]))
    assert status["hdpe_fwd_1"] == "analysed" and status["hdpe_bwd"] == "cached"
    pd.testing.assert_frame_equal(first.table, third.table, check_exact=True)

    # The same video listed twice (here under another name) is counted once.
    copy = sim_set.parent / "copy_of_fwd_1.mp4"
    copy.write_bytes((sim_set.parent / "hdpe_fwd_1.mp4").read_bytes())
    sim_set.write_text(sim_set.read_text() + "copy_of_fwd_1.mp4,HDPE,forward,2000,\n")
    doubled = make_report(sim_set, tmp_path / "out2", jobs=1, analyze=fake_analysis, **FAST)
    failed = dict(zip(doubled.failures["name"], doubled.failures["error"]))
    assert "listed twice" in failed["copy_of_fwd_1"]
    pd.testing.assert_frame_equal(first.table, doubled.table, check_exact=True)


@pytest.mark.slow
def test_workers_die_with_a_killed_report(tmp_path):
    """SIGKILL of the report process takes its workers with it (they would otherwise
    run on for minutes, holding the caller's pipe)."""
    (tmp_path / "slow_analysis.py").write_text(
        "import os, time\n"
        "def analyse(experiment, config):\n"
        "    open(os.path.join(os.path.dirname(experiment.video), f'pid{os.getpid()}'), 'w').close()\n"
        "    time.sleep(120)\n"
    )
    data = tmp_path / "data"
    data.mkdir()
    for i in range(2):
        (data / f"v{i}.mp4").write_text(f"video {i}")
    (data / "manifest.csv").write_text("video,surface,px_per_m\nv0.mp4,HDPE,2000\nv1.mp4,HDPE,2000\n")
    script = ("import sys; from wormtrack.report import ReportConfig, run_report; import slow_analysis; "
              "run_report(sys.argv[1], ReportConfig(jobs=2, analyze=slow_analysis.analyse, progress=False), "
              "cache_dir=sys.argv[2])")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(Path(__file__).resolve().parents[1])])}
    parent = subprocess.Popen([sys.executable, "-c", script, str(data / "manifest.csv"), str(tmp_path / "out")], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(list(data.glob("pid*"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = [int(p.name[3:]) for p in data.glob("pid*")]
        assert len(workers) == 2
    finally:
        parent.kill()
        parent.wait()

    def alive(pid: int) -> bool:  # a zombie (dead, not yet reaped by whoever adopted it) is dead
        try:
            status = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            return False
        return "State:\tZ" not in status

    deadline = time.monotonic() + 15
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(pid) for pid in workers)


@pytest.fixture
def dask_cluster():
    import distributed

    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                       dashboard_address=None)
    try:
        yield cluster
    finally:
        cluster.close()


@pytest.mark.slow
def test_dask_scheduler_matches_local_and_reports_failures(sim_set, tmp_path, dask_cluster):
    serial = make_report(sim_set, tmp_path / "serial", jobs=1, analyze=fake_analysis, **FAST)
    write_video(sim_set.parent, "broken.mp4", fail="decoder error at frame 12")
    sim_set.write_text(sim_set.read_text() + "broken.mp4,Foam,forward,2000,\n")
    assert dask_cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    on_dask = make_report(sim_set, tmp_path / "dask", scheduler=dask_cluster.scheduler_address, analyze=fake_analysis,
                         **FAST)
    pd.testing.assert_frame_equal(serial.table, on_dask.table)
    assert dict(zip(on_dask.failures["name"], on_dask.failures["error"])) == {"broken": "decoder error at frame 12"}
    record = json.loads((tmp_path / "dask" / "report.json").read_text())
    assert record["provenance"]["settings"]["scheduler"] == dask_cluster.scheduler_address
    # Results computed on the cluster are cached like local ones.
    again = make_report(sim_set, tmp_path / "dask", scheduler=dask_cluster.scheduler_address, analyze=fake_analysis,
                       **FAST)
    assert again.n_cached == 4


@pytest.mark.slow
def test_run_report_returns_data_and_save_report_writes(sim_set, tmp_path):
    config = ReportConfig(jobs=1, analyze=fake_analysis, **FAST)
    report = run_report(sim_set, config)  # no cache folder: nothing written
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file() and p.suffix != ".log") == sorted(
        p.name for p in sim_set.parent.iterdir() if p.suffix != ".log")
    assert report.config is config and set(report.experiments["status"]) == {"analysed"}
    files = save_report(report, tmp_path / "out")
    assert {"table.csv", "strides.csv", "table.md", "report.html", "report.json", "figures/surfaces.png"} <= set(files)
    assert not (tmp_path / "out" / "videos" / "hdpe_bwd" / "cache.json").exists()
    # The same numbers as a report that keeps its cache (the tables pass through the same files).
    cached = make_report(sim_set, tmp_path / "cached", **config.__dict__)
    pd.testing.assert_frame_equal(report.table, cached.table, check_exact=True)
    assert (tmp_path / "out" / "table.csv").read_bytes() == (tmp_path / "cached" / "table.csv").read_bytes()
    assert (tmp_path / "out" / "strides.csv").read_bytes() == (tmp_path / "cached" / "strides.csv").read_bytes()


@pytest.mark.slow
def test_run_report_argument_errors(sim_set, tmp_path):
    with pytest.raises(InputError, match="`jobs` must be a whole number >= 1"):
        make_report(sim_set, tmp_path / "o", jobs=0)
    with pytest.raises(InputError, match="`scheduler` must be a Dask scheduler address"):
        make_report(sim_set, tmp_path / "o", scheduler=3)
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler at nonsense://x"):
        make_report(sim_set, tmp_path / "o", scheduler="nonsense://x", analyze=fake_analysis, progress=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="lies below the file"):
        make_report(sim_set, tmp_path / "file")
    with pytest.raises(InputError, match="output folder .* is a file"):
        save_report(make_report(sim_set, tmp_path / "o", jobs=1, analyze=fake_analysis, **FAST), tmp_path / "file")
    with pytest.raises(InputError, match="`analysis_config` must be a wormtrack.analyze.AnalysisConfig, not dict"):
        ReportConfig(analysis_config={"edge": "rear"})


# --------------------------------------------------------------------------- CLI


@pytest.mark.slow
def test_cli_report_writes_the_report(sim_set, tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["report", str(sim_set), "--out", str(out), "--jobs", "1", "--paper", "--figures", "png",
            "--analysis", f"{__name__}:fake_analysis"]
    assert main(argv) == 0
    printed = capsys.readouterr()
    assert "3 rows (surface × direction) from 4 videos" in printed.out and str(out / "report.html") in printed.out
    table = pd.read_csv(out / "table.csv")
    assert "paper_speed_m_s" in table.columns and len(table) == 3
    assert main(argv) == 0
    assert "4 from cache" in capsys.readouterr().out
    assert main([*argv, "--no-cache"]) == 0
    assert "0 from cache" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_report_warns_about_failed_videos(sim_set, tmp_path, capsys):
    sim_set.write_text(sim_set.read_text() + "missing.mp4,Foam,forward,2000,\n")
    out = tmp_path / "cli"
    assert main(["report", str(sim_set), "--out", str(out), "--jobs", "1", "--figures", "png",
                 "--analysis", f"{__name__}:fake_analysis"]) == 0
    err = capsys.readouterr().err
    assert "wormtrack: warning: 1 of 5 videos failed" in err and "missing.mp4" in err


@pytest.mark.slow
def test_cli_config_reaches_the_analysis(sim_set, tmp_path):
    config = tmp_path / "settings.toml"
    config.write_text("[analysis]\nscale = 3.0\n")
    out = tmp_path / "cli"
    base = ["report", str(sim_set), "--out", str(out), "--jobs", "1", "--quiet", "--figures", "png",
            "--analysis", f"{__name__}:fake_analysis"]
    assert main(base) == 0
    plain = pd.read_csv(out / "table.csv")
    assert main([*base, "--config", str(config)]) == 0
    scaled = pd.read_csv(out / "table.csv")
    assert scaled["length_m_mean"].to_numpy() == pytest.approx(3 * plain["length_m_mean"].to_numpy())
    assert len(calls(sim_set.parent)) == 8  # the new setting invalidated every cached result


def test_cli_config_for_the_default_analysis_is_checked(sim_set, tmp_path, capsys):
    config = tmp_path / "settings.toml"
    for text, message in (("[analysis]\nedgy = 1\n", "unknown analysis settings ['edgy']"),
                          ("[analysis]\nedge = 'middle'\n", "unknown edge 'middle'"),
                          ("[tracking]\n", "unknown tables ['tracking']"),
                          ("[analysis\n", "is not valid TOML")):
        config.write_text(text)
        assert main(["report", str(sim_set), "--out", str(tmp_path / "o"), "--config", str(config)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("wormtrack: error: ") and message in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["absent.csv"], "manifest absent.csv does not exist"),
        (["MANIFEST", "--config", "absent.toml"], "config file absent.toml does not exist"),
        (["MANIFEST", "--jobs", "0"], "--jobs must be a whole number >= 1, got 0"),
        (["MANIFEST", "--bootstrap", "5"], "--bootstrap must be >= 10, got 5"),
        (["MANIFEST", "--analysis", "nomodule_xyz:run"], "cannot import the analysis nomodule_xyz:run"),
        (["MANIFEST", "--analysis", "wormtrack"], "--analysis must be MODULE:FUNCTION"),
    ],
)
def test_cli_report_bad_input_is_one_line(sim_set, tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    args = [str(sim_set) if a == "MANIFEST" else a for a in args]
    assert main(["report", *args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wormtrack: error: ") and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_incline_and_non_crawl_rows(sim_set, tmp_path):
    write_video(sim_set.parent, "slope.mp4", direction="forward", mu_s_high=0.8)
    write_video(sim_set.parent, "tilt.mp4", crash=True)  # would kill the process if it were analysed
    manifest = sim_set.read_text().replace("video,surface,direction,px_per_m,notes", "video,surface,direction,px_per_m,notes,incline_deg")
    manifest = manifest.replace("\n", ",\n").replace("notes,incline_deg,", "notes,incline_deg")
    sim_set.write_text(manifest + "slope.mp4,HDPE,forward,2000,crawl uphill,7.5\ntilt.mp4,HDPE,none,2000,tilt test,\n")
    report = make_report(sim_set, tmp_path / "o", jobs=1, analyze=fake_analysis, with_paper=True, progress=False,
                        n_resamples=50, figure_formats=("png",))
    assert "tilt.mp4" not in calls(sim_set.parent)
    assert list(report.experiments["status"][-2:]) == ["analysed", "skipped"]
    assert report.experiments.iloc[-1]["note"] == "direction 'none': not a crawling run; tilt test"  # with the manifest's notes
    # The incline crawl is its own row, compared with the paper's 7.5° figures, not pooled with level HDPE.
    labels = list(zip(report.table["surface"], report.table["direction"]))
    assert labels == [("HDPE", 1), ("HDPE", -1), ("Wood", 1), ("HDPE @ 7.5°", 1)]
    assert report.table.loc[0, "videos"] == 2
    assert report.table.loc[3, "paper_speed_m_s"] == 0.0061 and np.isnan(report.table.loc[3, "paper_period_s"])
    assert report.failures.empty


def test_default_analysis_passes_the_row_settings_and_scales(tmp_path, monkeypatch):
    import wormtrack.analyze as analyze_module
    from wormtrack.analyze import AnalysisConfig
    from wormtrack.report import Experiment, analyze_experiment, run_experiment

    seen = []

    def fake_analyze_video(path, config):
        seen.append(config)
        if config.px_per_m is None:
            raise InputError(f"no ArUco marker found in {Path(path).name}")
        strides, trajectory = simulated_experiment({"duration_s": 6.0})
        return SimpleNamespace(strides=strides, trajectory=trajectory, summary={"px_per_m": config.px_per_m})

    monkeypatch.setattr(analyze_module, "analyze_video", fake_analyze_video)
    experiment = Experiment(name="a", video=str(tmp_path / "a.mp4"), surface="HDPE", direction=1, px_per_m=2000.0,
                            marker_mm=30.0, front_side="left", fps=60.0, incline_deg=0.0)
    result = run_experiment(experiment, AnalysisConfig(casing_length_mm=32.0, edge="rear"), analyze_experiment)
    assert result.ok and result.summary == {"px_per_m": 2000.0} and len(result.strides) == 2
    # One analysis with all the row's scales (the scale rule inside picks and cross-checks);
    # the row's scales replace the config's.
    (config,) = seen
    assert config == experiment.to_config(AnalysisConfig(casing_length_mm=32.0, edge="rear"))  # the one settings object
    assert (config.marker_mm, config.px_per_m, config.casing_length_mm) == (30.0, 2000.0, None)
    assert config.front_side == "left" and config.fps == 60.0 and config.edge == "rear" and config.progress is False
    # With one scale that fails, the error is the analysis' own.
    seen.clear()
    only_marker = Experiment(name="b", video=str(tmp_path / "b.mp4"), surface="HDPE", marker_mm=30.0)
    failed = run_experiment(only_marker, None, analyze_experiment)
    assert failed.error == "no ArUco marker found in b.mp4" and len(seen) == 1


def test_a_tilt_or_slide_row_gives_the_incline_settings(tmp_path):
    from wormtrack.incline import SlideConfig, TiltConfig

    (tmp_path / "t.mp4").write_bytes(b"x")
    (tmp_path / "m.csv").write_text("video,surface,direction,px_per_m,marker_mm,fps\nt.mp4,HDPE,tilt,2000,30,60\n")
    row = load_manifest(tmp_path / "m.csv").iloc[0]
    assert row["skip"] and row["error"] is None
    experiment = Experiment.from_row(row)
    tilt = experiment.to_config(TiltConfig(k_sigma=5.0))
    assert (tilt.px_per_m, tilt.fps, tilt.k_sigma, tilt.camera) == (2000.0, 60.0, 5.0, None)
    slide = experiment.to_config(SlideConfig(color="green"))
    assert (slide.px_per_m, slide.fps) == (2000.0, 60.0)


@pytest.fixture(scope="module")
def rendered_set(tmp_path_factory):
    """Two rendered 7 s crawls (HDPE and wood, 320x240) with the renderer's ground truth."""
    from wormtrack import synth

    folder = tmp_path_factory.mktemp("rendered")
    for name, surface in (("hdpe_clip", "hdpe"), ("wood_clip", "wood")):
        experiment = synth.simulate_crawl(surface, "forward", 7.0)
        synth.render_experiment(folder / f"{name}.mp4", experiment, synth.CameraConfig(size=(320, 240), px_per_m=900.0),
                                synth.RenderConfig(seed=5), progress=False)
    manifest = folder / "manifest.csv"
    manifest.write_text("video,surface,direction\nhdpe_clip.mp4,HDPE,forward\nwood_clip.mp4,Wood,auto\n")
    return manifest


@pytest.mark.slow
def test_end_to_end_render_analyze_report(rendered_set, tmp_path):
    report = make_report(rendered_set, tmp_path / "report", jobs=2, with_paper=True, progress=False, n_resamples=200,
                        figure_formats=("png",))
    assert report.failures.empty, report.failures["error"].tolist()
    for row, name in ((0, "hdpe_clip"), (1, "wood_clip")):
        truth = pd.read_csv(rendered_set.parent / f"{name}_strides.csv")
        measured = report.table.iloc[row]
        assert measured["strides"] == len(truth)
        assert measured["length_m_mean"] == pytest.approx(truth["length_m"].mean(), rel=0.02)
        # Speeds against the renderer's positions over the measured strides' own windows: the
        # commanded stride from rest ends while the contraction still runs (planar_scene).
        strides = report.strides[report.strides["name"] == name]
        true_speed = truth_lengths_over(pd.read_csv(rendered_set.parent / f"{name}_truth.csv"), strides) / strides["period_s"]
        assert measured["speed_m_s_mean"] == pytest.approx(true_speed.mean(), rel=0.02)
        assert measured["period_s_mean"] == pytest.approx(truth["period_s"].mean(), abs=1 / 30)
    # HDPE's sample friction reaches table 2; wood's cannot with holding anchors (README), and is faster.
    assert report.table.loc[0, "speed_m_s_mean"] == pytest.approx(report.table.loc[0, "paper_speed_m_s"], rel=0.1)
    assert report.table.loc[1, "speed_m_s_mean"] > 1.05 * report.table.loc[1, "paper_speed_m_s"]
    # Wood is slower (5.5 against 8.9 mm/s, two strides each) and the comparison sees it.
    assert report.table.loc[1, "speed_diff_ci_high_m_s"] < 0 and report.table.loc[1, "welch_p"] < 0.05
    trajectory = pd.read_csv(tmp_path / "report" / "videos" / "hdpe_clip" / "trajectory.csv")
    assert list(trajectory.columns[:7]) == ["frame", "t_s", "back_x_m", "front_x_m", "cm_x_m", "back_ok", "front_ok"]


# --------------------------------------------------------------------------- report page presentation

MINUS = "\u2212"


@pytest.mark.parametrize("mean, spread, scale, digits, text", [
    (0.002, 0.0004, 1.0, 2, "0.00200 ± 0.00040"),  # printed "± 0.00" before
    (12.3456, 0.04, 1.0, 2, "12.346 ± 0.040"),
    (-12.3456, 0.04, 1.0, 2, f"{MINUS}12.346 ± 0.040"),
    (-0.0004, 0.0002, 1e3, 2, f"{MINUS}0.40 ± 0.20"),  # metres shown in mm
    (1.23456, 0.0996, 1.0, 2, "1.23 ± 0.10"),  # 0.0996 rounds up to 0.10: two digits, not 0.100
    (1234.5, 456.0, 1.0, 2, "1230 ± 460"),
    (-0.0004, 0.3, 1.0, 2, f"{MINUS}0.00 ± 0.30"),
    (3.0, float("nan"), 1.0, 2, "3.00"),  # one stride: no spread
    (3.0, 0.0, 1.0, 1, "3.0 ± 0"),
    (float("nan"), 0.1, 1.0, 2, "–"),
])
def test_mean_and_spread_are_printed_to_the_spread_s_two_significant_digits(mean, spread, scale, digits, text):
    assert format_mean_spread(mean, spread, scale=scale, digits=digits) == text


def test_printed_spreads_keep_two_significant_digits_and_round_correctly(rng):
    for _ in range(300):
        spread = float(10 ** rng.uniform(-6, 4))
        mean = float(rng.normal(0, 10 ** rng.uniform(-5, 5)))
        shown_mean, shown_spread = format_mean_spread(mean, spread).replace(MINUS, "-").split(" ± ")
        assert float(shown_spread) == float(f"{spread:.2g}"), (spread, shown_spread)  # Python's 2 significant digits
        decimals = len(shown_spread.partition(".")[2])
        assert len(shown_mean.partition(".")[2]) == decimals
        last_place = 10.0 ** -decimals if decimals else 10.0 ** max(0, math.floor(math.log10(spread)) - 1)
        assert abs(float(shown_mean) - mean) <= 0.5 * last_place * (1 + 1e-9), (mean, spread, shown_mean)


@pytest.mark.parametrize("incline, label", [
    (10.4069121, "hdpe @ 10.4°"), (7.5, "hdpe @ 7.5°"), (7.46, "hdpe @ 7.5°"), (10.0, "hdpe @ 10.0°"),
    (-3.26, "hdpe @ -3.3°"), (0.04, "hdpe"), (0.0, "hdpe"), (None, "hdpe"), (float("nan"), "hdpe"),
])
def test_incline_labels_are_rounded_to_a_tenth_of_a_degree(incline, label):
    assert group_label("hdpe", incline) == label


@pytest.fixture(scope="module")
def page_report(tmp_path_factory):
    """A report of five simulated videos (one on a 10.4069° board), and the figures run_report drew."""
    import wormtrack.report.save as save_module

    data = tmp_path_factory.mktemp("page")
    write_video(data, "hdpe_fwd.mp4", direction="forward", duration_s=9.0)
    write_video(data, "hdpe_bwd.mp4", direction="backward", duration_s=9.0)
    write_video(data, "wood_fwd.mp4", direction="forward", duration_s=9.0, mu_s_high=0.5)
    write_video(data, "slope_fwd.mp4", direction="forward", duration_s=9.0, mu_s_high=0.8)
    write_video(data, "both.mp4", direction="forward", duration_s=12.0, reverse_every_strides=2)
    manifest = data / "manifest.csv"
    manifest.write_text("video,surface,direction,incline_deg,px_per_m\nhdpe_fwd.mp4,HDPE,forward,,2000\n"
                        "hdpe_bwd.mp4,HDPE,backward,,2000\nwood_fwd.mp4,Wood,forward,,2000\n"
                        "slope_fwd.mp4,HDPE,forward,10.4069121,2000\nboth.mp4,HDPE,bidirectional,,2000\n", encoding="utf-8")
    drawn = {}

    def keep(name, function):
        def draw(*args, **kwargs):
            drawn[name] = (function(*args, **kwargs), kwargs.get("colors"))
            return drawn[name][0]
        return draw

    with pytest.MonkeyPatch.context() as patch:
        for name in ("plot_surface_bars", "plot_speed_vs_length", "plot_trajectory_grid"):
            patch.setattr(save_module, name, keep(name, getattr(save_module, name)))
        report = run_report(manifest, ReportConfig(jobs=1, analyze=fake_analysis, with_paper=True, **FAST),
                            cache_dir=data / "report" / "videos")
        files = save_report(report, data / "report")
    return SimpleNamespace(report=report, files=files, out=data / "report", drawn=drawn,
                           page=(data / "report" / "report.html").read_text())


@pytest.mark.slow
def test_page_numbers_use_one_minus_sign_and_rounded_incline_labels(page_report):
    page, markdown = page_report.page, (page_report.out / "table.md").read_text()
    table = page_report.report.table
    assert (table["speed_diff_m_s"] < 0).any(), "the set should give negative differences to print"
    cells = re.findall(r"<td[^>]*>(?:<span[^>]*></span>)?([^<]*)</td>", page)
    assert any(MINUS in c for c in cells)
    assert not [c for c in cells if re.search(r"(?<![\w.])-\.?\d", c)], "a hyphen-minus is printed as a minus sign"
    assert not re.search(r"\| -\d|\[-\d|, -\d", markdown) and MINUS in markdown
    assert list(table["surface"]) == ["HDPE", "HDPE", "Wood", "HDPE @ 10.4°"]
    assert "HDPE @ 10.4°" in page and "10.4069" not in page and "10.4069" not in markdown
    bars, _ = page_report.drawn["plot_surface_bars"]
    assert "HDPE @ 10.4° fwd" in [t.get_text() for t in bars.axes[-1].get_xticklabels()]
    # Presentation only: the stored numbers keep their digits.
    assert pd.read_csv(page_report.out / "table.csv")["period_s_std"].iloc[0] == pytest.approx(table["period_s_std"].iloc[0], rel=1e-9)


@pytest.mark.slow
def test_one_colour_per_group_in_every_figure_and_table_swatch(page_report):
    from matplotlib.colors import to_hex

    from wormtrack.plots import BACK_COLOR, CM_COLOR, FRONT_COLOR
    from wormtrack.report.style import group_colors

    table, drawn = page_report.report.table, page_report.drawn
    groups = list(zip(table["surface"], table["direction"]))
    colors = drawn["plot_surface_bars"][1]
    assert colors is drawn["plot_speed_vs_length"][1] is drawn["plot_trajectory_grid"][1], "one mapping for the report"
    assert colors == group_colors(table) and set(colors) == set(groups)
    assert len(set(colors.values())) == len(groups)
    assert not {to_hex(c) for c in (BACK_COLOR, FRONT_COLOR, CM_COLOR)} & set(colors.values())
    # Bars: each bar in its group's colour, in every panel.
    bars = drawn["plot_surface_bars"][0]
    for axis in bars.axes:
        assert [to_hex(p.get_facecolor()) for p in axis.patches] == [colors[g] for g in groups]
    # Scatter: each label's points in that group's colour.
    scatter = drawn["plot_speed_vs_length"][0].axes[0]
    by_label = {c.get_label(): to_hex(c.get_facecolor()[0]) for c in scatter.collections}
    assert by_label == {f"{s} {'fwd' if d > 0 else 'bwd'}": colors[(s, d)] for s, d in groups}
    # Trajectory grid: each panel's top edge in its video's group colour; the video that reverses has none.
    grid = drawn["plot_trajectory_grid"][0]
    edges = {a.get_title(): to_hex(a.spines["top"].get_edgecolor()) for a in grid.axes if a.get_title()}
    assert edges["hdpe_bwd (HDPE)"] == colors[("HDPE", -1)] and edges["wood_fwd (Wood)"] == colors[("Wood", 1)]
    assert edges["slope_fwd (HDPE @ 10.4°)"] == colors[("HDPE @ 10.4°", 1)]
    assert edges["both (HDPE)"] not in colors.values()
    # Table swatches: the surfaces table and the paper table, row by row.
    swatches = re.findall(r'<span class="swatch" style="background:(#[0-9a-f]{6})"></span>', page_report.page)
    assert swatches == [colors[g] for g in groups] * 2


def _boxes_overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_legends_sit_outside_the_data(page_report):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    for name in ("plot_surface_bars", "plot_trajectory_grid"):
        figure = page_report.drawn[name][0]
        renderer = FigureCanvasAgg(figure).get_renderer()
        assert figure.legends and not any(a.get_legend() for a in figure.axes)
        legend = figure.legends[0].get_window_extent(renderer)
        assert not any(_boxes_overlap(legend, a.get_window_extent(renderer)) for a in figure.axes if a.axison), name
    scatter = page_report.drawn["plot_speed_vs_length"][0]
    FigureCanvasAgg(scatter).draw()
    axis = scatter.axes[0]
    assert not _boxes_overlap(axis.get_legend().get_window_extent(), axis.get_window_extent())
    # The pressure plot (export_pressures' figure 9): the legend above the panels, none on the traces.
    from wormtrack.plots import plot_pressures

    t = np.linspace(0, 6, 200)
    steps = np.where((t % 3) < 1.5, 40.0, 0.0)
    pressures = plot_pressures(pd.DataFrame({"t_s": t, **{f"{n}_{k}": steps for n in ("front", "central", "back")
                                                          for k in ("kpa", "ref_kpa")}}))
    renderer = FigureCanvasAgg(pressures).get_renderer()
    legends = [a.get_legend() for a in pressures.axes if a.get_legend()]
    assert len(legends) == 1
    assert not any(_boxes_overlap(legends[0].get_window_extent(renderer), a.get_window_extent(renderer)) for a in pressures.axes)


def test_thumbnail_labels_are_at_least_10_px_tall_in_a_900_px_window(page_report):
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    from wormtrack.report import render
    from wormtrack.report.style import FIGURE_DPI

    padding_px = int(re.search(r"body \{[^}]*padding: 0 (\d+)px", render._STYLE).group(1))
    column_px = 900 - 2 * padding_px
    grid = page_report.drawn["plot_trajectory_grid"][0]
    shown = min(1.0, column_px / (grid.get_figwidth() * FIGURE_DPI))  # max-width: 100% shrinks a wider figure
    texts = [t for a in grid.axes for t in (a.title, *a.get_xticklabels(), *a.get_yticklabels()) if t.get_text()]
    assert len(texts) > 20
    for text in texts:
        capital_pt = TextPath((0, 0), "H", size=text.get_fontsize(), prop=FontProperties(family=text.get_fontfamily())).get_extents().height
        assert capital_pt / 72 * FIGURE_DPI * shown >= 10, (text.get_text(), text.get_fontsize())


@pytest.mark.slow
def test_trajectory_png_per_analysed_video_kept_when_cached(page_report, tmp_path):
    names = ["hdpe_fwd", "hdpe_bwd", "wood_fwd", "slope_fwd", "both"]
    for name in names:
        png = page_report.out / "videos" / name / "trajectory.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
        assert page_report.files[f"videos/{name}/trajectory.png"] == png
    out = tmp_path / "again"
    manifest = page_report.out.parent / "manifest.csv"
    first = make_report(manifest, out, jobs=1, analyze=fake_analysis, **FAST)
    assert set(first.experiments["status"]) == {"analysed"}
    stamps = {n: (out / "videos" / n / "trajectory.png").stat().st_mtime_ns for n in names}
    (out / "videos" / "wood_fwd" / "trajectory.png").unlink()
    second = make_report(manifest, out, jobs=1, analyze=fake_analysis, **FAST)
    assert set(second.experiments["status"]) == {"cached"}
    assert (out / "videos" / "wood_fwd" / "trajectory.png").is_file()
    assert {n: (out / "videos" / n / "trajectory.png").stat().st_mtime_ns for n in names if n != "wood_fwd"} == {
        n: t for n, t in stamps.items() if n != "wood_fwd"}


def test_page_tables_scroll_in_their_own_box_and_figures_fit(page_report):
    page = page_report.page
    assert_self_contained(page)
    assert page.count("<table>") >= 3
    assert page.count("<table>") == page.count('<div class="table-scroll"><table>') == page.count("</table></div>")
    style = re.search(r"<style>(.*?)</style>", page, re.DOTALL).group(1)
    assert re.search(r"\.table-scroll \{[^}]*overflow-x: auto", style)
    assert re.search(r"img \{[^}]*max-width: 100%", style)
    assert re.search(r"body \{[^}]*max-width: \d+px", style)
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page


@pytest.mark.slow
def test_page_fits_900_to_1920_px_in_chromium(page_report):
    import importlib.util

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "report_screenshots.py"
    spec = importlib.util.spec_from_file_location("report_screenshots", script)
    screenshots = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(screenshots)
    browser = screenshots._chromium()
    if browser is None:
        pytest.skip("chromium not installed")
    for width in (900, 1920):
        layout = screenshots.measure(browser, page_report.out / "report.html", width)
        assert layout["scroll_width"] <= width and not layout["offenders"], (width, layout)
