"""Reading what a fit needs (the tracked trajectory, the actuation inputs) and writing what it found.

Also :func:`sample_trajectory`, which makes a camera-like record of a simulation
(the ground truth of the tests and benchmarks).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.gait import ActuationInputs, Table1Gait, pressure_inputs
from wormtrack.model import ACTUATOR_AREA_M2
if TYPE_CHECKING:
    from wormtrack.fit.result import FitResult
from wormtrack.schema import ANCHORS, POSITION_COLUMNS, ok_column, position_column, require_columns

__all__ = ["TRAJECTORY_COLUMNS", "load_trajectory", "load_actuation", "sample_trajectory", "save_fit"]

TRAJECTORY_COLUMNS = POSITION_COLUMNS
"""Columns of a trajectory to fit (video time, positions of the two casings):
:data:`wormtrack.schema.POSITION_COLUMNS`."""

def load_trajectory(path: str | os.PathLike) -> pd.DataFrame:
    """Read a trajectory to fit: an analyze output folder or a CSV.

    Parameters
    ----------
    path : path-like
        A folder holding ``trajectory.csv`` (``wormtrack analyze`` output) or a CSV
        with at least ``t_s, back_x_m, front_x_m``. Where ``back_ok`` / ``front_ok``
        columns say a detection failed, that position is set to NaN.

    Returns
    -------
    DataFrame ``t_s, back_x_m, front_x_m`` (float; NaN for missing positions).
    """
    path = Path(path)
    if path.is_dir():
        csv = path / "trajectory.csv"
        if not csv.is_file():
            if (path / "anchors.csv").is_file():
                raise InputError(f"{path} is the analysis of a crawler with anchors other than back and front: the "
                                 "lumped model has two blocks (analyse the robot's casings, or two anchors named back,front)")
            raise InputError(f"{path} is a folder without trajectory.csv; give an analyze output folder or a CSV")
        path = csv
    if not path.is_file():
        raise InputError(f"trajectory {path} does not exist")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise InputError(f"trajectory {path} is not a readable CSV: {' '.join(str(error).split())}") from None
    require_columns(table, TRAJECTORY_COLUMNS, context=f"trajectory {path}")
    out = pd.DataFrame({c: pd.to_numeric(table[c], errors="coerce").astype(float) for c in TRAJECTORY_COLUMNS})
    for anchor in ANCHORS:
        ok = ok_column(anchor)
        if ok in table.columns:
            good = table[ok].astype(str).str.lower().isin(("1", "true", "1.0"))
            out.loc[~good.to_numpy(), position_column(anchor)] = np.nan
    return out


def _read_gait_toml(path: Path, overrides: Mapping[str, Any]) -> Table1Gait:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"gait file {path} is not valid TOML: {error}") from None
    if "gait" in data and isinstance(data["gait"], dict):
        data = {**{k: v for k, v in data.items() if k != "gait"}, **data["gait"]}
    pressures = data.pop("pressures", None)
    if isinstance(pressures, dict):
        for name, value in pressures.items():
            key = name if name.endswith("_kpa") else f"{name}_kpa"
            data[key] = value
    elif pressures is not None:
        raise InputError(f"gait file {path}: 'pressures' must be a table like {{front = 8.6, central = 19.3, back = 7.6}}")
    fields = {f.name for f in dataclasses.fields(Table1Gait)}
    unknown = sorted(set(data) - fields)
    check_all([f"unknown keys {', '.join(unknown)} (known: {', '.join(sorted(fields))})" if unknown else None],
              context=f"gait file {path}")
    if "stance_split" in data:
        data["stance_split"] = tuple(data["stance_split"])
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return Table1Gait(**data)
    except TypeError as error:
        raise InputError(f"gait file {path}: {error}") from None


def load_actuation(
    spec: str | os.PathLike,
    duration_s: float,
    *,
    ts: float = 0.001,
    switch_fraction: float | None = None,
    front_threshold_kpa: float | None = None,
    back_threshold_kpa: float | None = None,
    sa: float = ACTUATOR_AREA_M2,
    mcap_topics: Mapping[str, str] | None = None,
    mcap_field: str | None = None,
    pressure_interpolation: Literal["lag", "linear"] = "lag",
) -> ActuationInputs:
    """Actuation inputs from a gait file or a pressure log.

    Parameters
    ----------
    spec : path-like
        A gait TOML (keys of :class:`~wormtrack.gait.Table1Gait`, at the top level or
        in a ``[gait]`` table, and optionally ``[pressures]`` with ``front``,
        ``central``, ``back`` in kPa), a pressure-log CSV ``t_s, front_kpa,
        central_kpa, back_kpa``, or an MCAP recording (file or split-bag folder, read
        with :func:`wormtrack.mcap_io.load_pressure_log`).
    duration_s : float
        Length of the inputs generated from a gait file, s (a pressure log is
        used as long as it is).
    ts : float
        Simulation step, s.
    switch_fraction, front_threshold_kpa, back_threshold_kpa : float, optional
        An anchor counts as inflated while its pressure is at least
        ``switch_fraction`` of its threshold (defaults 0.5, 8.6 kPa and 7.6 kPa, or
        the gait file's values).
    sa : float
        Actuator cross-section, m² (fa = p_central · sa).
    mcap_topics, mcap_field : optional
        Passed to :func:`~wormtrack.mcap_io.load_pressure_log`.
    pressure_interpolation : {"lag", "linear"}
        How a pressure log is filled between its samples: ``lag`` as a first-order lag
        of a stepped reference makes it, the lag measured from the log
        (:func:`~wormtrack.fit.inputs.rebuild_pressures`; a pressure that does not
        settle like one is drawn straight), or ``linear``. How each pressure was
        filled is in the inputs' ``description["pressure_interpolation"]``.

    Raises
    ------
    InputError
        Unknown file type, missing file, column or topic, invalid settings.
    """
    check_all([None if pressure_interpolation in ("lag", "linear") else
               f"`pressure_interpolation` must be 'lag' or 'linear', got {pressure_interpolation!r}"],
              context="load_actuation")
    spec = Path(spec)
    thresholds = {"switch_fraction": switch_fraction, "front_threshold_kpa": front_threshold_kpa,
                  "back_threshold_kpa": back_threshold_kpa}
    if not spec.exists():
        raise InputError(f"inputs {spec} do not exist")
    suffix = spec.suffix.lower()
    if suffix == ".toml":
        gait = _read_gait_toml(spec, thresholds)
        return gait.inputs(duration_s, ts, sa=sa)
    if suffix not in (".csv", ".mcap") and not spec.is_dir():
        raise InputError(f"inputs {spec}: expected a gait .toml, a pressure-log .csv or an .mcap recording")
    # One reader for every pressure log (CSV, MCAP, split bag), with its checks.
    from wormtrack.mcap_io import load_pressure_log

    table = load_pressure_log(spec, topics=mcap_topics, field=mcap_field)
    settings = {k: v for k, v in thresholds.items() if v is not None}
    description: dict[str, Any] = {"source": str(spec)}
    if pressure_interpolation == "lag":
        from wormtrack.fit.inputs import rebuild_pressures

        # On the grid pressure_inputs uses, so that its own (linear) resampling leaves these values as they are.
        table, description["pressure_interpolation"] = rebuild_pressures(table, ts)
    return pressure_inputs(table, ts=ts, sa=sa, description=description, **settings)


def sample_trajectory(
    t_s: np.ndarray,
    states: np.ndarray,
    *,
    fps: float = 30.0,
    duration_s: float | None = None,
    noise_m: float = 0.0,
    time_offset_s: float = 0.0,
    rng: np.random.Generator | None = None,
) -> pd.DataFrame:
    """What a camera would record of a simulation: positions at ``fps`` with noise.

    Frame n is at video time n / fps and shows the simulation at ``n / fps +
    time_offset_s`` (the convention of :attr:`FitResult.time_offset_s`).

    Parameters
    ----------
    t_s, states : arrays
        Simulation times and states ``(m, >= 2)`` (``x1, x2`` first), e.g.
        ``result.time, result.states`` of :func:`wormtrack.simulate.simulate`.
    fps : float
        Frame rate.
    duration_s : float, optional
        Length of the video (default: as much as the simulation covers).
    noise_m : float
        Standard deviation of Gaussian position noise, m.
    time_offset_s : float
        Inputs (simulation) time minus video time, s.
    rng : numpy Generator, optional
        Source of the noise.

    Returns
    -------
    DataFrame ``t_s, back_x_m, front_x_m``.
    """
    t_s = np.asarray(t_s, dtype=float)
    states = np.asarray(states, dtype=float)
    span = t_s[-1] - max(time_offset_s, 0.0) if duration_s is None else duration_s
    check_all([None if fps > 0 else f"fps must be positive, got {fps}",
               None if noise_m >= 0 else "noise_m must be >= 0",
               None if span > 0 else "nothing to sample"], context="sample_trajectory")
    t_video = np.arange(int(math.floor(span * fps + 1e-9)) + 1) / fps
    rng = rng or np.random.default_rng()
    columns = {"t_s": t_video}
    for name, col in (("back_x_m", 0), ("front_x_m", 1)):
        x = np.interp(t_video + time_offset_s, t_s, states[:, col])
        columns[name] = x + (rng.normal(0.0, noise_m, t_video.size) if noise_m > 0 else 0.0)
    return pd.DataFrame(columns)


def save_fit(
    out: str | os.PathLike,
    result: FitResult,
    *,
    settings: Mapping[str, Any] | None = None,
    inputs: Mapping[str, str | os.PathLike] | None = None,
    seconds: float | None = None,
    mcap: bool = False,
) -> list[str]:
    """Write a fit's outputs into the folder ``out``, each atomically.

    ``fit.json`` (:meth:`FitResult.to_dict` with provenance), ``fit.csv`` (the fitted
    model's trajectory, :attr:`FitResult.simulated`), ``fit.png`` (the measured and
    simulated casings, :meth:`FitResult.plot`) and, with ``mcap``, ``results.mcap``
    (trajectory and simulation, :func:`wormtrack.mcap_io.save_results_mcap`).

    Parameters
    ----------
    out : path-like
        The output folder (made if missing).
    result : FitResult
        What :func:`~wormtrack.fit.fit_model` returned.
    settings : mapping, optional
        The settings of the fit, recorded in the provenance.
    inputs : mapping, optional
        ``role -> path`` of the input files, recorded with their hashes.
    seconds : float, optional
        Wall time to record in ``fit.json`` (default: the fit's own).
    mcap : bool
        Also write ``results.mcap``.

    Returns
    -------
    list of str
        The names of the files written, in order.
    """
    from wormtrack.outputs import provenance, save_csv, save_figure, save_json

    out = Path(out)
    record = {**result.to_dict(), "provenance": provenance(settings=settings, inputs=inputs)}
    if seconds is not None:
        record["seconds"] = seconds
    save_json(out / "fit.json", record)
    save_csv(out / "fit.csv", result.simulated)
    save_figure(out / "fit.png", result.plot())
    written = ["fit.json", "fit.csv", "fit.png"]
    if mcap:
        from wormtrack.mcap_io import save_results_mcap

        save_results_mcap(out / "results.mcap", trajectory=result.measured, simulated=result.simulated,
                          metadata={"fit": result.to_dict()})
        written.append("results.mcap")
    return written
