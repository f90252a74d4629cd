"""Writing recordings: pressure logs as ROS 2 bags, results as Foxglove-ready JSON channels.

:func:`save_pressure_log` writes actuator pressures as ``sensor_msgs/msg/FluidPressure``
(CDR, the schema embedded), readable by ``ros2 bag``, Foxglove and
:func:`~wormtrack.mcap_io.load_pressure_log`; :func:`save_results_mcap` writes the
analysis (casings, strides, the fitted simulation) as JSON channels with JSON schemas,
so that one timeline shows them next to the controller's data; :func:`export_pressures`
writes a pressure log's table and figure-9-style plot.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.mcap_io.read import ACTUATORS, REFERENCES, _COLUMN, _resolve_topics, load_pressure_log
from wormtrack.outputs import atomic_write, provenance, save_csv, save_figure, to_jsonable
from wormtrack.schema import LOG_TIME, PRESSURE_COLUMNS, REFERENCE_PRESSURE_COLUMNS, TIME, require_columns

__all__ = ["FLUID_PRESSURE_MSGDEF", "save_pressure_log", "save_results_mcap", "export_pressures"]

#: ``sensor_msgs/msg/FluidPressure`` with its dependencies, in the concatenated
#: ``ros2msg`` form ``ros2 bag record`` embeds (80 ``=`` then ``MSG: pkg/Name``).
FLUID_PRESSURE_MSGDEF = """\
# Single pressure reading.  This message is appropriate for measuring the
# pressure inside of a fluid (air, water, etc).  This also includes
# atmospheric or barometric pressure.
#
# This message is not appropriate for force/pressure contact sensors.

std_msgs/Header header # timestamp of the measurement
                             # frame_id is the location of the pressure sensor

float64 fluid_pressure       # Absolute pressure reading in Pascals.

float64 variance             # 0 is interpreted as variance unknown
================================================================================
MSG: std_msgs/Header
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
================================================================================
MSG: builtin_interfaces/Time
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
"""

_FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"


_COMPRESSION = ("zstd", "lz4", "none")


def _compression(name: str):
    from mcap.writer import CompressionType

    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[name]


def _lacks(frame: pd.DataFrame, columns: Sequence[str], name: str) -> str | None:
    """:func:`~wormtrack.schema.require_columns`' complaint about ``frame``, or None: gathered with the others."""
    try:
        require_columns(frame, columns, context=name)
    except InputError as error:
        return str(error)
    return None


def _log_times(frame: pd.DataFrame, start_ns: int | None) -> np.ndarray:
    """Absolute ns times: a ``t_ns`` column when no start is given, else start + t_s."""
    if start_ns is None and LOG_TIME in frame.columns:
        return frame[LOG_TIME].to_numpy(np.int64)
    t_s = frame[TIME].to_numpy(float)
    return int(start_ns or 0) + np.round(t_s * 1e9).astype(np.int64)


def save_pressure_log(
    path: str | os.PathLike,
    pressures: pd.DataFrame,
    *,
    topics: Mapping[str, str] | None = None,
    start_ns: int | None = None,
    compression: Literal["zstd", "lz4", "none"] = "zstd",
    chunk_bytes: int = 256 * 1024,
) -> Path:
    """Write actuator pressures as a ROS 2 recording of ``sensor_msgs/msg/FluidPressure``.

    One topic per actuator (and per reference present), CDR-encoded with the FluidPressure
    ``ros2msg`` schema embedded, header stamp equal to the log time, ``fluid_pressure``
    in pascals, ``variance`` 0 (unknown). Readable by ``ros2 bag``, Foxglove and
    :func:`load_pressure_log`. The file is written atomically.

    Parameters
    ----------
    path : path-like
        Output ``.mcap`` file.
    pressures : DataFrame
        Columns ``t_s``, ``front_kpa``, ``central_kpa``, ``back_kpa``; optional
        ``front_ref_kpa``, ``central_ref_kpa``, ``back_ref_kpa`` (each written when
        present) and ``t_ns``. NaN values are written as NaN.
    topics : mapping, optional
        Actuator name -> topic, overriding :data:`DEFAULT_TOPICS`.
    start_ns : int, optional
        Log time of ``t_s = 0`` in ns. Default: the ``t_ns`` column if there is one,
        else 0.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_bytes : int
        Target chunk size; smaller chunks lose less of a damaged file.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Missing columns, non-finite or negative times, bad mapping or options.

    Examples
    --------
    >>> t = np.arange(0, 3, 0.01)
    >>> log = pd.DataFrame({"t_s": t, "front_kpa": 8.6 * (t > 1.5),
    ...     "central_kpa": 19.3 * (t > 0.5), "back_kpa": 7.6 * (t < 2.5)})
    >>> save_pressure_log("truth.mcap", log)  # doctest: +SKIP
    """
    from mcap_ros2.writer import Writer

    if not isinstance(pressures, pd.DataFrame):
        raise InputError("save_pressure_log: `pressures` must be a pandas DataFrame")
    mapping, _ = _resolve_topics(topics)
    required = [TIME, *PRESSURE_COLUMNS]
    missing = _lacks(pressures, required, "pressures")
    problems = [
        missing,
        None if compression in _COMPRESSION else f"`compression` must be one of {', '.join(_COMPRESSION)}",
        None if isinstance(chunk_bytes, int) and chunk_bytes > 0 else "`chunk_bytes` must be a positive int",
        None if start_ns is None or (isinstance(start_ns, (int, np.integer)) and start_ns >= 0) else "`start_ns` must be a non-negative int",
    ]
    names = list(ACTUATORS) + [name for name in REFERENCES if _COLUMN[name] in pressures.columns]
    if not missing:
        numeric = [TIME, *(_COLUMN[name] for name in names)] + ([LOG_TIME] if LOG_TIME in pressures.columns else [])
        bad = [c for c in numeric if not pd.api.types.is_numeric_dtype(pressures[c])]
        problems.append(f"column(s) {', '.join(bad)} are not numeric" if bad else None)
        problems.append("pressures has no rows: nothing to write" if len(pressures) == 0 else None)
        if not bad:
            t_s = pressures[TIME].to_numpy(float)
            problems.append(None if np.all(np.isfinite(t_s)) else "t_s has non-finite values")
    check_all(problems, context="save_pressure_log")
    t_ns = _log_times(pressures, start_ns)
    check_all(
        [
            None if np.all(t_ns >= 0) else "times before the epoch: give `start_ns` so that start_ns + t_s >= 0",
            None if len(t_ns) == 0 or t_ns.max() < 2**31 * 10**9 else "times beyond 2038 do not fit a ROS 2 stamp (int32 seconds)",
        ],
        context="save_pressure_log",
    )
    order = np.argsort(t_ns, kind="stable")
    values = {name: pressures[_COLUMN[name]].to_numpy(float) for name in names}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            writer = Writer(handle, chunk_size=chunk_bytes, compression=_compression(compression))
            schema = writer.register_msgdef(_FLUID_PRESSURE, FLUID_PRESSURE_MSGDEF)
            for sequence, row in enumerate(order):
                stamp_ns = int(t_ns[row])
                stamp = {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}
                for name in names:
                    message = {
                        "header": {"stamp": stamp, "frame_id": name},
                        # pascals, as FluidPressure defines the field
                        "fluid_pressure": float(values[name][row]) * 1000.0,
                        "variance": 0.0,
                    }
                    writer.write_message(mapping[name], schema, message, log_time=stamp_ns, publish_time=stamp_ns, sequence=sequence)
            writer.add_metadata(
                "wormtrack",
                _metadata_strings(provenance(settings={"kind": "pressure_log", "topics": {n: mapping[n] for n in names}})),
            )
            writer.finish()

    return atomic_write(path, write)


def _metadata_strings(record: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata values are strings: nested values become JSON."""
    out = {}
    for key, value in to_jsonable(dict(record)).items():
        out[str(key)] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return out


def _json_type(series: pd.Series) -> dict[str, Any]:
    dtype = series.dtype
    if pd.api.types.is_bool_dtype(dtype):
        return {"type": ["boolean", "null"]}
    if pd.api.types.is_integer_dtype(dtype):
        return {"type": ["integer", "null"]}
    if pd.api.types.is_numeric_dtype(dtype):
        return {"type": ["number", "null"]}
    return {"type": ["string", "boolean", "number", "null"]}


_DESCRIPTIONS = {
    "frame": "video frame index",
    "t_s": "time since the start of the video, s",
    "back_x_m": "back casing position along the travel axis, m (+x from back to front)",
    "front_x_m": "front casing position along the travel axis, m",
    "cm_x_m": "centre-of-mass position along the travel axis, m",
    "back_ok": "back casing found in this frame",
    "front_ok": "front casing found in this frame",
    "stride": "stride number",
    "direction": "forward or backward",
    "t_start_s": "stride start, s",
    "t_end_s": "stride end, s",
    "period_s": "stride period, s",
    "length_m": "stride length, m",
    "speed_m_s": "mean centre-of-mass speed over the stride, m/s",
    "protrusion_s": "protrusion (central extension) time, s",
    "stance_s": "stance time, s",
    "back_slip_m": "back anchor slip during the stride, m",
    "front_slip_m": "front anchor slip during the stride, m",
}


def _json_schema(title: str, frame: pd.DataFrame) -> bytes:
    properties: dict[str, Any] = {
        "timestamp": {
            "type": "object",
            "title": "time",
            "description": "Foxglove time: seconds and nanoseconds since the log epoch",
            "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
            "required": ["sec", "nsec"],
        }
    }
    for column in frame.columns:
        prop = _json_type(frame[column])
        if column in _DESCRIPTIONS:
            prop["description"] = _DESCRIPTIONS[column]
        properties[str(column)] = prop
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": properties,
        "required": ["timestamp", *map(str, frame.columns)],
    }
    return json.dumps(schema).encode()


def _clean(value: Any) -> Any:
    if value is None or value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return to_jsonable(value)


def _results_check(name: str, frame: Any, time_column: str) -> list[str | None]:
    """The complaints about one table of results: not a table, or rows without a time."""
    if not isinstance(frame, pd.DataFrame):
        return [f"`{name}` must be a pandas DataFrame"]
    problems = [_lacks(frame, [time_column], name)]
    if time_column in frame.columns:
        if not pd.api.types.is_numeric_dtype(frame[time_column]):
            problems.append(f"{name}.{time_column} is not numeric")
        elif not np.all(np.isfinite(frame[time_column].to_numpy(float))):
            problems.append(f"{name}.{time_column} has non-finite values (each row needs a time)")
    return problems


def save_results_mcap(
    path: str | os.PathLike,
    *,
    trajectory: pd.DataFrame,
    strides: pd.DataFrame | None = None,
    simulated: pd.DataFrame | None = None,
    metadata: Mapping[str, Any] | None = None,
    start_ns: int = 0,
) -> Path:
    """Write wormtrack's results as JSON channels that Foxglove can plot.

    Channels (message encoding ``json``, schema encoding ``jsonschema``):

    ``/wormtrack/casings``
        one message per trajectory row (frame), at its ``t_s``.
    ``/wormtrack/strides``
        one message per stride, at its ``t_start_s``.
    ``/wormtrack/simulated``
        one message per row of the fitted simulation, at its ``t_s``.

    Every message holds the row's columns (NaN and missing values as ``null``) and a
    Foxglove ``timestamp`` ``{sec, nsec}`` equal to its log time. A metadata record
    named ``wormtrack`` carries the provenance (version, time, python) and the given
    ``metadata`` (non-string values as JSON). Written atomically.

    Parameters
    ----------
    path : path-like
        Output ``.mcap`` file (``results.mcap``).
    trajectory : DataFrame
        The analyze trajectory: ``frame, t_s, back_x_m, front_x_m, cm_x_m, back_ok,
        front_ok`` (``t_s`` required; every column present is written).
    strides : DataFrame, optional
        The stride table (``t_start_s`` required).
    simulated : DataFrame, optional
        The fit's simulated trajectory ``t_s, back_x_m, front_x_m``.
    metadata : mapping, optional
        Extra key/values for the metadata record (settings, input video, ...).
    start_ns : int
        Log time of ``t_s = 0`` in ns, e.g. the video's recording time, so that the
        results line up with a controller recording on one timeline.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Missing or non-finite time columns, negative log times, bad arguments.
    """
    from mcap.writer import CompressionType, Writer

    problems = _results_check("trajectory", trajectory, TIME)
    if strides is not None:
        problems += _results_check("strides", strides, "t_start_s")
    if simulated is not None:
        problems += _results_check("simulated", simulated, TIME)
    problems.append(None if metadata is None or isinstance(metadata, Mapping) else "`metadata` must be a mapping")
    problems.append(None if isinstance(start_ns, (int, np.integer)) and start_ns >= 0 else "`start_ns` must be a non-negative int")
    check_all(problems, context="save_results_mcap")
    tables = [("/wormtrack/casings", "wormtrack.Casings", trajectory, TIME)]
    if strides is not None:
        tables.append(("/wormtrack/strides", "wormtrack.Stride", strides, "t_start_s"))
    if simulated is not None:
        tables.append(("/wormtrack/simulated", "wormtrack.SimulatedTrajectory", simulated, TIME))
    events = []
    for index, (_, _, frame, time_column) in enumerate(tables):
        times = int(start_ns) + np.round(frame[time_column].to_numpy(float) * 1e9).astype(np.int64)
        check_all(
            [None if np.all(times >= 0) else f"{time_column} before the log epoch: give `start_ns` so that start_ns + t >= 0"],
            context="save_results_mcap",
        )
        for row, record in enumerate(frame.to_dict("records")):
            events.append((int(times[row]), index, row, record))
    events.sort(key=lambda event: event[:3])
    from wormtrack import __version__

    record = provenance(settings={"kind": "results", "start_ns": int(start_ns)})
    if metadata:
        record.update(to_jsonable(dict(metadata)))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            writer = Writer(handle, compression=CompressionType.ZSTD)
            writer.start(profile="", library=f"wormtrack/{__version__}")
            channel_ids = []
            for topic, title, frame, _ in tables:
                schema_id = writer.register_schema(name=title, encoding="jsonschema", data=_json_schema(title, frame))
                channel_ids.append(writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id))
            sequences = [0] * len(tables)
            for t_ns, index, _, row in events:
                message = {"timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}}
                message.update({str(k): _clean(v) for k, v in row.items()})
                data = json.dumps(message, allow_nan=False).encode()
                writer.add_message(channel_id=channel_ids[index], log_time=t_ns, publish_time=t_ns, data=data, sequence=sequences[index])
                sequences[index] += 1
            writer.add_metadata("wormtrack", _metadata_strings(record))
            writer.finish()

    return atomic_write(path, write)


def export_pressures(
    log: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    topics: Mapping[str, str] | None = None,
    field: str | None = None,
    time_source: Literal["log", "header"] = "log",
) -> dict[str, Path]:
    """Read a pressure log and write ``pressures.csv`` and ``pressures.png`` to ``out_dir``.

    The figure is drawn by :func:`wormtrack.plots.plot_pressures`. Warns when the log has no
    reference pressures (the plot then shows measured only).

    Parameters
    ----------
    log : path-like
        An MCAP file, split-bag folder or CSV, as :func:`~wormtrack.mcap_io.load_pressure_log` reads.
    out_dir : path-like
        The folder to write into (made if missing).
    topics, field, time_source
        As for :func:`~wormtrack.mcap_io.load_pressure_log`.

    Returns
    -------
    dict
        ``{"csv": Path, "png": Path}``.
    """
    from wormtrack.plots import plot_pressures

    pressures = load_pressure_log(log, topics=topics, field=field, time_source=time_source)
    if not any(column in pressures.columns for column in REFERENCE_PRESSURE_COLUMNS):
        warnings.warn(f"{log}: no reference pressures logged; plotting measured pressures only", stacklevel=2)
    out = Path(out_dir)
    csv_path = save_csv(out / "pressures.csv", pressures)
    png_path = save_figure(out / "pressures.png", plot_pressures(pressures))
    return {"csv": csv_path, "png": png_path}
