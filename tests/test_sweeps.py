"""The sweeps against the paper's figure 7, and the same tables from a Dask cluster."""

import json
import math
import socket

import numpy as np
import pandas as pd
import pytest

import wormtrack.cluster as cluster
import wormtrack.sweeps as sweeps
from wormtrack.cli import main
from wormtrack.errors import InputError, WormtrackError
from wormtrack.sweeps import convention_sweep, frequency_sweep, phase_sweep


def test_figure_7d_phase_sets_speed_and_direction():
    table = phase_sweep(phis_rad=np.linspace(0, 2 * math.pi, 17), duration_s=20.0)
    assert (table["x_cm_final_m"] > 0.2).any() and (table["x_cm_final_m"] < -0.2).any()
    assert table["x_cm_final_m"].iloc[0] == pytest.approx(0.0, abs=1e-9)  # in-phase anchors do not crawl


def test_open_conventions_change_the_result_by_a_factor_of_several():
    table = convention_sweep(fa_phases_rad=[0.0, 0.4 * math.pi, math.pi], duties=(0.5,), duration_s=60.0)
    chosen = table[(table.lagging_anchor == "back") & np.isclose(table.fa_phase_rad, 0.4 * math.pi)]
    assert chosen["x_cm_final_m"].item() == pytest.approx(2.4, rel=0.1)
    travel = table["x_cm_final_m"]
    assert travel.max() > 1.5 * 2.4 and travel.min() < -1.5 * 2.4  # and even the sign


SMALL_GRID = dict(fa_freqs_hz=[0.2, 0.5, 1.0], friction_freqs_hz=[0.25, 1.0], duration_s=4.0)


def test_chunks_and_threads_do_not_change_the_table(capsys):
    whole = frequency_sweep(**SMALL_GRID)
    pieces = frequency_sweep(**SMALL_GRID, chunk=4, jobs=1, progress=True)
    pd.testing.assert_frame_equal(whole, pieces, check_exact=True)
    assert list(whole.columns) == ["fa_freq_hz", "friction_freq_hz", "x1_final_m", "x2_final_m", "x_cm_final_m"]
    assert list(zip(whole.fa_freq_hz, whole.friction_freq_hz))[:3] == [(0.2, 0.25), (0.2, 1.0), (0.5, 0.25)]
    bar = capsys.readouterr().err
    assert bar.startswith("\rsweep:") and "/6 " in bar  # a bar over the 6 runs, on stderr


def test_bad_settings_are_refused_before_any_run():
    with pytest.raises(InputError, match="unknown feedforward settings `phase`"):
        phase_sweep(phis_rad=[0.0], phase=1.0)
    with pytest.raises(InputError, match=r"`chunk` must be a whole number.*`duty` must lie in \(0, 1\)") as caught:
        convention_sweep(fa_phases_rad=[0.0], duties=(0.5, 1.5), chunk=0)
    assert "the grid is empty" not in str(caught.value)
    with pytest.raises(InputError, match="the grid is empty"):
        phase_sweep(phis_rad=[])
    # A swept setting given as a fixed one would make every run of the grid the same run.
    with pytest.raises(InputError, match="`phi_rad` is swept"):
        phase_sweep(phis_rad=[0.0, 1.0], phi_rad=1.0)
    with pytest.raises(InputError, match="`duty` is swept"):
        convention_sweep(fa_phases_rad=[0.0], duty=0.5)


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        yield cluster


@pytest.mark.slow
def test_a_sweep_on_a_dask_cluster_equals_the_local_one(dask_cluster):
    import distributed

    local = frequency_sweep(**SMALL_GRID, chunk=2)
    with distributed.Client(dask_cluster, set_as_default=False) as client:
        with distributed.get_task_stream(client) as stream:
            remote = frequency_sweep(**SMALL_GRID, chunk=2, scheduler=client)
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    keys = [task["key"] for task in stream.data]
    assert len(keys) == 3 and all(str(key).startswith("wormtrack-sweep-") for key in keys)  # three chunks, remote


@pytest.mark.slow
def test_cli_sweep_on_a_dask_cluster_writes_the_local_table(dask_cluster, tmp_path):
    flags = ["simulate", "conventions", "--n-phases", "2", "--duration-s", "3"]
    assert main([*flags, "--out", str(tmp_path / "here")]) == 0
    assert main([*flags, "--out", str(tmp_path / "there"), "--scheduler", dask_cluster.scheduler_address]) == 0
    here, there = (pd.read_csv(tmp_path / place / "conventions.csv") for place in ("here", "there"))
    pd.testing.assert_frame_equal(here, there, check_exact=True)
    assert len(here) == 20  # 2 anchors x 5 duties x 2 phases
    record = json.loads((tmp_path / "there" / "conventions.json").read_text())
    assert record["settings"]["scheduler"] == dask_cluster.scheduler_address


@pytest.mark.slow
def test_a_chunk_lost_on_the_cluster_fails_the_sweep_by_name(dask_cluster, monkeypatch):
    run_chunk = sweeps._run_chunk

    def second_chunk_dies(chunk):
        if chunk.settings[0]["phi_rad"] == 2.0:
            raise MemoryError("worker ran out of memory")
        return run_chunk(chunk)

    monkeypatch.setattr(sweeps, "_run_chunk", second_chunk_dies)
    with pytest.raises(WormtrackError, match=r"sweep: runs 3-4 of 5 failed on the Dask cluster: MemoryError: worker ran"):
        phase_sweep(phis_rad=[0.0, 1.0, 2.0, 3.0, 4.0], duration_s=2.0, chunk=2,
                    scheduler=dask_cluster.scheduler_address)


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("address", ["nonsense://x", f"tcp://127.0.0.1:{_closed_port()}"])
def test_cli_names_a_scheduler_it_cannot_reach_in_one_line(address, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cluster, "_CONNECT_TIMEOUT_S", 1.0)  # nothing listens there: no need to wait 10 s
    code = main(["simulate", "phase-sweep", "--n-phases", "2", "--duration-s", "1", "--out", str(tmp_path),
                 "--scheduler", address])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"wormtrack: error: cannot connect to the Dask scheduler at {address}: ")
    assert err.count("\n") == 1 and not (tmp_path / "phase_sweep.csv").exists()
