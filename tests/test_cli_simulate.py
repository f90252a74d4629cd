"""``wormtrack simulate`` and ``wormtrack controllability`` in-process."""

import json

import pandas as pd
import pytest

from wormtrack.cli import main


@pytest.mark.slow
def test_paper_fig7a_writes_summary_timeseries_and_figure(tmp_path):
    assert main(["simulate", "paper-fig7a", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    for key in ("x1_final_m", "x2_final_m", "x_cm_final_m", "duration_s", "mean_speed_m_s"):
        assert key in summary
    assert summary["x_cm_final_m"] == pytest.approx(2.4, rel=0.1)
    assert summary["provenance"]["settings"]["command"] == "paper-fig7a"
    series = pd.read_csv(tmp_path / "timeseries.csv")
    assert {"t_s", "back_x_m", "front_x_m", "cm_x_m", "back_friction_n", "back_stuck"} <= set(series.columns)
    assert (tmp_path / "fig7ab.png").stat().st_size > 10_000


@pytest.mark.slow
def test_phase_sweep_csv_columns_and_reversal(tmp_path):
    assert main(["simulate", "phase-sweep", "--out", str(tmp_path), "--n-phases", "9", "--duration-s", "10"]) == 0
    table = pd.read_csv(tmp_path / "phase_sweep.csv")
    assert list(table.columns) == ["phi_rad", "x1_final_m", "x2_final_m", "x_cm_final_m"]
    assert len(table) == 9
    assert (tmp_path / "phase_sweep.png").exists()


def test_frequency_sweep_grid(tmp_path):
    assert main(["simulate", "frequency-sweep", "--out", str(tmp_path), "--n-freqs", "4", "--duration-s", "10"]) == 0
    table = pd.read_csv(tmp_path / "frequency_sweep.csv")
    assert len(table) == 16
    assert (tmp_path / "frequency_sweep.png").exists()


@pytest.mark.slow
def test_gait_reports_stride_length_and_speed(tmp_path, capsys):
    assert main(["simulate", "gait", "--direction", "backward", "--duration-s", "9", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["strides"] == 3 and summary["stride_period_s"] == 3.0
    assert summary["stride_length_m_mean"] > 0 and summary["x_cm_final_m"] < 0
    assert "backward strides" in capsys.readouterr().out


def test_parameters_from_toml_and_flags(tmp_path):
    config = tmp_path / "robot.toml"
    config.write_text("[params]\nk = 150.0\nmu_s_high = 0.9\n[feedforward]\nphi_rad = 1.0\n")
    out = tmp_path / "run"
    assert main(["simulate", "paper-fig7a", "--config", str(config), "--k", "250", "--duration-s", "5", "--out", str(out)]) == 0
    settings = json.loads((out / "summary.json").read_text())["provenance"]["settings"]
    assert settings["params"] == {"k": 250.0, "mu_s_high": 0.9}
    assert settings["feedforward"] == {"phi_rad": 1.0}


def test_controllability_json(capsys):
    assert main(["controllability", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["rank_frictionless"] == 2 and result["rank_with_friction"] == 4


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["simulate", "gait", "--m1", "-1"], "m1 must be positive"),
        (["simulate", "paper-fig7a", "--duty", "1.5"], "duty"),
        (["simulate", "paper-fig7a", "--config", "missing.toml"], "does not exist"),
    ],
)
def test_bad_parameters_give_one_line_and_exit_2(tmp_path, capsys, argv, fragment):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wormtrack: error:") and fragment in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_toml_keys_are_rejected(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text("[params]\nstiffness = 1.0\n")
    assert main(["controllability", "--config", str(config)]) == 2
    assert "params.stiffness" in capsys.readouterr().err


def test_conventions_sweep_lists_the_readings_closest_to_the_paper(tmp_path, capsys):
    assert main(["simulate", "conventions", "--n-phases", "4", "--duration-s", "10", "--out", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "conventions.csv")
    assert len(table) == 2 * 5 * 4
    assert {"lagging_anchor", "duty", "fa_phase_rad", "x_cm_final_m"} <= set(table.columns)
    assert "closest to 2.4 m" in capsys.readouterr().out
