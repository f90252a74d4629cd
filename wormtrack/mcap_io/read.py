"""Reading recordings: what a file holds, one numeric series, the actuator pressures.

:func:`mcap_info` lists channels, counts and time range (from the statistics record
when it can be trusted, else by walking the file); :func:`read_channel` reads one
numeric series; :func:`load_pressure_log` reads the three actuator pressures and
their references into one table in kPa, from an MCAP file, a rosbag2 split-bag
folder or a CSV. The walking itself, tolerant of damage, is in
:mod:`wormtrack.mcap_io.scan`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.mcap_io.scan import _damage_message, _mcap_files, _scan, _scan_file, _series_arrays, _Wanted
from wormtrack.schema import (
    CHANNEL_COLUMNS,
    LOG_TIME,
    PRESSURE_COLUMNS,
    REFERENCE_PRESSURE_COLUMNS,
    TIME,
    require_columns,
)

__all__ = [
    "ACTUATORS",
    "REFERENCES",
    "DEFAULT_TOPICS",
    "ChannelInfo",
    "McapInfo",
    "mcap_info",
    "read_channel",
    "load_pressure_log",
]

ACTUATORS = tuple(column.removesuffix("_kpa") for column in PRESSURE_COLUMNS)
"""The actuators, in the pressure table's order: ``front``, ``central``, ``back``."""

REFERENCES = tuple(column.removesuffix("_kpa") for column in REFERENCE_PRESSURE_COLUMNS)
"""Their references: ``front_ref``, ``central_ref``, ``back_ref``."""

# An actuator's (or reference's) name -> its column of the pressure table.
_COLUMN = dict(zip(ACTUATORS + REFERENCES, PRESSURE_COLUMNS + REFERENCE_PRESSURE_COLUMNS))

#: Topics our own writer uses; the reader's default mapping.
DEFAULT_TOPICS: Mapping[str, str] = MappingProxyType(
    {
        **{name: f"/wormtrack/pressure/{name}" for name in ACTUATORS},
        **{f"{name}_ref": f"/wormtrack/pressure_ref/{name}" for name in ACTUATORS},
    }
)

_TOPICS_HELP = "map actuator names (front, central, back, front_ref, central_ref, back_ref) to topics"


# ----------------------------------------------------------------------------- info


@dataclass(frozen=True)
class ChannelInfo:
    """One channel (topic) of a recording.

    Attributes
    ----------
    topic : str
        The channel's topic.
    schema : str
        Its schema's name (``sensor_msgs/msg/FluidPressure``; empty without a schema).
    encoding : str
        Its message encoding (``cdr``, ``json``).
    messages : int
        How many messages it has.
    """

    topic: str
    schema: str
    encoding: str
    messages: int

    def to_dict(self) -> dict[str, Any]:
        """``{"topic", "schema", "encoding", "messages"}``."""
        return {"topic": self.topic, "schema": self.schema, "encoding": self.encoding, "messages": self.messages}


@dataclass(frozen=True)
class McapInfo:
    """What a recording holds.

    Attributes
    ----------
    path : Path
        The file or split-bag folder as given.
    files : tuple of Path
        The MCAP files read, in recording order.
    channels : tuple of ChannelInfo
        One entry per topic (a split bag's files are merged by topic).
    start_ns, end_ns : int or None
        Log time of the first and last message, ns since the recorder's epoch; ``None``
        when there is no message.
    profile, library : str
        From the MCAP header of the first file (``ros2``, ``mcap go``, ...).
    from_index : bool
        ``True`` when counts come from the files' statistics records, ``False`` when every
        message was counted (``scan=True``, or a file without a usable summary).
    """

    path: Path
    files: tuple[Path, ...]
    channels: tuple[ChannelInfo, ...]
    start_ns: int | None
    end_ns: int | None
    profile: str = ""
    library: str = ""
    from_index: bool = True

    @property
    def message_count(self) -> int:
        """Messages on all channels."""
        return sum(channel.messages for channel in self.channels)

    @property
    def duration_s(self) -> float | None:
        """From the first message to the last, s (``None`` without messages)."""
        if self.start_ns is None or self.end_ns is None:
            return None
        return (self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict[str, Any]:
        """``{"channels": [{"topic", "schema", "encoding", "messages"}, ...], "start_ns", "end_ns"}``."""
        return {
            "channels": [channel.to_dict() for channel in self.channels],
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
        }

    def to_table(self) -> str:
        """A human-readable summary: one header line, then one line per channel."""
        files = f"{len(self.files)} files" if len(self.files) > 1 else "1 file"
        if self.start_ns is None:
            span = "no messages"
        else:
            span = (
                f"{self.message_count} messages, {_iso(self.start_ns)} to {_iso(self.end_ns)}"
                f" ({self.duration_s:.3f} s)"
            )
        lines = [f"{self.path}: {files}, profile {self.profile or '-'}, {span}"]
        rows = [("topic", "schema", "encoding", "messages")] + [
            (c.topic, c.schema or "-", c.encoding, str(c.messages)) for c in self.channels
        ]
        widths = [max(len(row[i]) for row in rows) for i in range(4)]
        for row in rows:
            lines.append("  ".join(cell.ljust(w) if i < 3 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))).rstrip())
        return "\n".join(lines)


def _iso(t_ns: int) -> str:
    stamp = pd.Timestamp(int(t_ns), unit="ns", tz="UTC")
    return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def mcap_info(path: str | os.PathLike, *, scan: bool = False) -> McapInfo:
    """List the channels, schemas, message counts and time range of a recording.

    Parameters
    ----------
    path : path-like
        An MCAP file, or a folder holding a split bag (``metadata.yaml`` and/or several
        ``.mcap`` files, read in the order metadata.yaml lists them, else by name).
    scan : bool, optional
        Count every message by reading the whole file instead of trusting the
        statistics record of the summary section.

    Returns
    -------
    McapInfo

    Raises
    ------
    InputError
        If the path does not exist or is not an MCAP file / bag folder.

    Warns
    -----
    UserWarning
        If a file is truncated or damaged (counts are then those of the readable part).

    Examples
    --------
    >>> info = mcap_info("talker/talker.mcap")            # doctest: +SKIP
    >>> {c.topic: c.messages for c in info.channels}      # doctest: +SKIP
    {'/rosout': 10, '/parameter_events': 0, '/topic': 10}
    """
    source = Path(path)
    files = _mcap_files(source)
    merged: dict[str, list[Any]] = {}
    starts, ends = [], []
    profile = library = ""
    from_index = True
    damage: list[str] = []
    for number, file in enumerate(files):
        summary = None if scan else _summary_info(file)
        if summary is None:
            from_index = False
            scan_result = _scan_file(file, wanted=None)
            damage.extend(scan_result.damage)
            summary = scan_result.info()
        file_profile, file_library, channels, start, end = summary
        if number == 0:
            profile, library = file_profile, file_library
        for topic, schema, encoding, count in channels:
            entry = merged.setdefault(topic, [schema, encoding, 0])
            entry[2] += count
        if start is not None:
            starts.append(start)
            ends.append(end)
    if damage:
        warnings.warn(_damage_message(source, damage, "counted", sum(e[2] for e in merged.values())), stacklevel=2)
    channels = tuple(ChannelInfo(topic, schema, encoding, count) for topic, (schema, encoding, count) in merged.items())
    return McapInfo(
        path=source,
        files=tuple(files),
        channels=channels,
        start_ns=min(starts) if starts else None,
        end_ns=max(ends) if ends else None,
        profile=profile,
        library=library,
        from_index=from_index,
    )


def _summary_info(file: Path):
    """(profile, library, channels, start, end) from the summary section, or None to scan."""
    from mcap.reader import SeekingReader

    # The summary is an index written last; anything odd about it means "read the data".
    try:
        with open(file, "rb") as handle:
            reader = SeekingReader(handle, record_size_limit=max(file.stat().st_size, 1))
            header = reader.get_header()
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            stats = summary.statistics
            counts = stats.channel_message_counts
            if any(channel_id not in summary.channels for channel_id in counts):
                return None
            channels = []
            for channel_id in sorted(summary.channels):
                channel = summary.channels[channel_id]
                schema = summary.schemas.get(channel.schema_id)
                channels.append((channel.topic, schema.name if schema else "", channel.message_encoding, int(counts.get(channel_id, 0))))
            if stats.message_count == 0:
                start = end = None
            else:
                start, end = int(stats.message_start_time), int(stats.message_end_time)
            return header.profile, header.library, channels, start, end
    except Exception:  # noqa: BLE001 - any damage in the index: fall back to scanning
        return None


# ----------------------------------------------------------------------------- one series


def _check_field(field: str | None) -> str | None:
    return None if field is None or (isinstance(field, str) and field) else "`field` must be a non-empty string or None"


def _check_time_source(time_source: str) -> str | None:
    if time_source not in ("log", "header"):
        return f"`time_source` must be 'log' or 'header', not {time_source!r}"
    return None


def read_channel(
    path: str | os.PathLike,
    topic: str,
    field: str | None = None,
    *,
    time_source: Literal["log", "header"] = "log",
) -> pd.DataFrame:
    """Read one numeric series from a recording.

    Parameters
    ----------
    path : path-like
        MCAP file or split-bag folder.
    topic : str
        Channel topic, e.g. ``"/wormtrack/pressure/front"``.
    field : str, optional
        Dotted path to a numeric field of the message, e.g. ``"fluid_pressure"``,
        ``"header.stamp.sec"`` or ``"float64_values.1"`` (integers index sequences).
        Default: the first of ``fluid_pressure``, ``data``, ``pressure_kpa``, ``value``
        that the message has. Values are returned as stored (no unit conversion).
    time_source : {"log", "header"}
        ``"log"``: the MCAP log time (when the recorder received the message).
        ``"header"``: the stamp inside the message (``header.stamp``, ``stamp`` or a
        Foxglove ``timestamp``), i.e. when the publisher measured it.

    Returns
    -------
    DataFrame
        :data:`~wormtrack.schema.CHANNEL_COLUMNS`: ``t_ns`` (int64, absolute), ``t_s``
        (s since the first message of this series), ``value``; sorted by time, one row
        per distinct time.

    Raises
    ------
    InputError
        Missing topic (the message lists the topics the file has), missing or
        non-numeric field, unsupported encoding, not an MCAP file.
    """
    check_all(
        [
            None if isinstance(topic, str) and topic else "`topic` must be a non-empty string",
            _check_field(field),
            _check_time_source(time_source),
        ],
        context="read_channel",
    )
    target = _Wanted(field=field, header_time=time_source == "header")
    _scan(Path(path), {topic: target})
    t_ns, values = _series_arrays(target, time_source)
    t_s = (t_ns - t_ns[0]) / 1e9 if len(t_ns) else np.zeros(0)
    frame = pd.DataFrame(dict(zip(CHANNEL_COLUMNS, (t_ns, t_s, values))))
    frame.attrs.update({"source": str(path), "topic": topic, "field": target.resolved_field, "schema": target.schema})
    return frame


# ----------------------------------------------------------------------------- pressure log


def _resolve_topics(topics: Mapping[str, str] | None) -> tuple[dict[str, str], set[str]]:
    """Full mapping name -> topic, and the names the caller asked for explicitly."""
    if topics is None:
        return dict(DEFAULT_TOPICS), set()
    problems = []
    if not isinstance(topics, Mapping):
        raise InputError(f"`topics` must be a mapping; {_TOPICS_HELP}")
    for name, topic in topics.items():
        if name not in DEFAULT_TOPICS:
            problems.append(f"unknown actuator {name!r} (expected one of {', '.join(DEFAULT_TOPICS)})")
        if not isinstance(topic, str) or not topic:
            problems.append(f"topic for {name!r} must be a non-empty string")
    check_all(problems, context="`topics`")
    mapping = dict(DEFAULT_TOPICS)
    mapping.update(topics)
    return mapping, set(topics)


def _to_kpa_scale(field_path: str | None, units: str) -> float:
    if units == "kPa":
        return 1.0
    if units == "Pa":
        return 1e-3
    leaf = (field_path or "").rsplit(".", 1)[-1].lower()
    # FluidPressure.fluid_pressure is defined in pascals; so is any *_pa field.
    if leaf == "fluid_pressure" or leaf.endswith("_pa"):
        return 1e-3
    return 1.0


_GAP_STEPS = 5
_GAP_MIN_S = 0.25


def _gaps(t_ns: np.ndarray) -> list[tuple[int, int]]:
    """Spans (last sample before, first sample after) with no samples where the series
    had them regularly: longer than ``_GAP_STEPS`` median steps and ``_GAP_MIN_S``.

    A chunk lost to damage, or a recorder that stalled, leaves such a hole; across it
    nothing was measured, so nothing is interpolated.
    """
    if len(t_ns) < 3:
        return []
    steps = np.diff(t_ns.astype(np.int64))
    limit = max(_GAP_STEPS * float(np.median(steps)), _GAP_MIN_S * 1e9)
    return [(int(t_ns[i]), int(t_ns[i + 1])) for i in np.flatnonzero(steps > limit)]


def _align(t_union: np.ndarray, t: np.ndarray, v: np.ndarray, how: str) -> np.ndarray:
    """Values of one series on the union time grid; NaN inside its gaps (:func:`_gaps`)."""
    out = np.full(len(t_union), np.nan)
    if len(t) == 0:
        return out
    own = np.searchsorted(t_union, t)
    if how == "none":
        out[own] = v
        return out
    tu = t_union.astype(float)
    if how == "linear":
        inside = (t_union >= t[0]) & (t_union <= t[-1])
        out[inside] = np.interp(tu[inside], t.astype(float), v)
    else:  # previous: zero-order hold, as a controller holds its last set-point
        index = np.searchsorted(t, t_union, side="right") - 1
        valid = index >= 0
        out[valid] = v[index[valid]]
    out[own] = v  # the recorded samples themselves, exactly
    for start, end in _gaps(t):
        out[(t_union > start) & (t_union < end)] = np.nan
    return out


def load_pressure_log(
    path: str | os.PathLike,
    *,
    topics: Mapping[str, str] | None = None,
    field: str | None = None,
    time_source: Literal["log", "header"] = "log",
    units: Literal["auto", "kPa", "Pa"] = "auto",
    align: Literal["auto", "linear", "previous", "none"] = "auto",
) -> pd.DataFrame:
    """Read the actuator pressures (and their references) from a recording.

    Parameters
    ----------
    path : path-like
        An MCAP file, a split-bag folder, or a CSV with columns
        ``t_s,front_kpa,central_kpa,back_kpa`` (optional ``*_ref_kpa`` and ``t_ns``).
    topics : mapping, optional
        Actuator name -> topic, for names ``front``, ``central``, ``back``,
        ``front_ref``, ``central_ref``, ``back_ref``; entries given replace those of
        :data:`DEFAULT_TOPICS` (our writer's topics). The three measured topics must be
        in the file; a reference topic is read when present, and must be present when
        named explicitly.
    field : str, optional
        Dotted path to the pressure in each message (see :func:`read_channel`); default
        ``fluid_pressure`` (``sensor_msgs/msg/FluidPressure``), else ``data``
        (``std_msgs/msg/Float64``), else ``pressure_kpa``, ``value`` (JSON).
    time_source : {"log", "header"}
        Log time, or the header stamp inside each message.
    units : {"auto", "kPa", "Pa"}
        Unit of the stored values. ``"auto"``: pascals for a field named
        ``fluid_pressure`` (as FluidPressure defines it) or ending in ``_pa``, kilopascals
        otherwise.
    align : {"auto", "linear", "previous", "none"}
        The actuators may be sampled at different times. The table has one row per
        distinct time of any of them (the union); each column keeps its own samples
        exactly and is filled at the other rows by linear interpolation
        (``"linear"``, NaN outside its own first..last sample), by zero-order hold
        (``"previous"``: the last value, NaN before the first; right for set-points
        published only on change) or not at all (``"none"``: NaN). ``"auto"`` uses
        linear for measured pressures and zero-order hold for references. When all
        topics share their time stamps (our writer) no value is filled in.

    Returns
    -------
    DataFrame
        ``t_s`` (s since the first sample of any actuator), ``front_kpa``,
        ``central_kpa``, ``back_kpa``, then ``front_ref_kpa``, ``central_ref_kpa``,
        ``back_ref_kpa`` when references were read, then ``t_ns`` (int64, absolute log or
        header time; for a CSV without one, ``t_s`` in ns); see
        :data:`~wormtrack.schema.REFERENCE_PRESSURE_COLUMNS`. ``attrs["topics"]``
        records the topics read.

    Raises
    ------
    InputError
        Missing topic (naming it and listing the file's topics), bad mapping, missing or
        non-numeric field, not an MCAP file, bad CSV, no pressure sample at all (an
        empty log, or one whose messages were all lost).

    Warns
    -----
    UserWarning
        Damaged or truncated file (how many messages were recovered); a span with no
        samples (left as NaN rows, listed in ``attrs["gaps_s"]``).

    Examples
    --------
    >>> log = load_pressure_log("run3.mcap", topics={"front": "/valve1/pressure",
    ...     "central": "/valve2/pressure", "back": "/valve3/pressure"})  # doctest: +SKIP
    """
    mapping, explicit = _resolve_topics(topics)
    check_all(
        [
            _check_field(field),
            _check_time_source(time_source),
            None if units in ("auto", "kPa", "Pa") else f"`units` must be 'auto', 'kPa' or 'Pa', not {units!r}",
            None if align in ("auto", "linear", "previous", "none") else f"`align` must be 'auto', 'linear', 'previous' or 'none', not {align!r}",
        ],
        context="load_pressure_log",
    )
    source = Path(path)
    if source.suffix.lower() == ".csv":
        return _load_pressure_csv(source)
    wanted: dict[str, _Wanted] = {}
    for name in ACTUATORS + REFERENCES:
        # a mapping may name one topic twice; it is read once
        wanted.setdefault(mapping[name], _Wanted(field=field, header_time=time_source == "header"))
    # With topics named, the actuators left out are not expected (a rig that logs only
    # the front anchor); with the defaults, all three measured topics must be there.
    optional = [mapping[name] for name in (REFERENCES if not explicit else ACTUATORS + REFERENCES) if name not in explicit]
    result = _scan(source, wanted, optional=optional)
    names = [name for name in ACTUATORS + REFERENCES if mapping[name] in result.channels]
    series = {}
    for name in names:
        target = wanted[mapping[name]]
        t_ns, values = _series_arrays(target, time_source)
        series[name] = (t_ns, values * _to_kpa_scale(target.resolved_field, units))
    t_union = np.unique(np.concatenate([t for t, _ in series.values()])) if series else np.zeros(0, np.int64)
    if not len(t_union):
        damaged = " (the recording is damaged: see the warning)" if result.damage else ""
        raise InputError(f"{source}: no pressure samples on the topics {', '.join(mapping[n] for n in ACTUATORS)}{damaged}")
    t_union, holes = _mark_holes(source, t_union)
    frame = _aligned_table(t_union, series, align)
    frame.attrs.update(
        {
            "source": str(source),
            "topics": {name: mapping[name] for name in names},
            "fields": {name: wanted[mapping[name]].resolved_field for name in names},
            "time_source": time_source,
        }
    )
    frame.attrs["gaps_s"] = [((start - t_union[0]) / 1e9, (end - t_union[0]) / 1e9) for start, end in holes]
    return frame


def _mark_holes(source: Path, t_union: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The time grid with one empty row in the middle of each hole in every series at once.

    A lost chunk leaves such a hole; its empty row makes plots and resampling break there
    instead of drawing across it. Warns (for the caller of :func:`load_pressure_log`).
    """
    holes = _gaps(t_union)
    if holes:
        t_union = np.union1d(t_union, [(start + end) // 2 for start, end in holes])
        warnings.warn(
            f"{source}: no samples for {', '.join(f'{(end - start) / 1e9:.2f} s' for start, end in holes)} "
            f"(at t = {', '.join(f'{(start - t_union[0]) / 1e9:.2f} s' for start, _ in holes)}): left empty, not interpolated",
            stacklevel=3,
        )
    return t_union, holes


def _aligned_table(t_union: np.ndarray, series: Mapping[str, tuple[np.ndarray, np.ndarray]], align: str) -> pd.DataFrame:
    """The pressure table: every series on the union grid, as ``align`` fills it."""
    columns: dict[str, Any] = {TIME: (t_union - t_union[0]) / 1e9}
    for name, (t, v) in series.items():
        how = align if align != "auto" else ("previous" if name in REFERENCES else "linear")
        columns[_COLUMN[name]] = _align(t_union, t, v, how)
    columns[LOG_TIME] = t_union.astype(np.int64)
    return pd.DataFrame(columns)


def _load_pressure_csv(source: Path) -> pd.DataFrame:
    try:
        table = pd.read_csv(source)
    except (OSError, ValueError, pd.errors.ParserError) as error:
        raise InputError(f"{source}: cannot read as CSV: {error}") from None
    required = [TIME, *PRESSURE_COLUMNS]
    require_columns(table, required, context=str(source))
    refs = [c for c in REFERENCE_PRESSURE_COLUMNS if c in table.columns]
    numeric = required + refs + ([LOG_TIME] if LOG_TIME in table.columns else [])
    bad = [c for c in numeric if not pd.api.types.is_numeric_dtype(table[c])]
    check_all([f"column(s) {', '.join(bad)} are not numeric" if bad else None], context=str(source))
    if LOG_TIME not in table.columns:
        table[LOG_TIME] = np.round(table[TIME].to_numpy(float) * 1e9).astype(np.int64)
    frame = table[required + refs + [LOG_TIME]].astype({c: float for c in required + refs}).sort_values(TIME, kind="stable")
    frame = frame.reset_index(drop=True)
    frame.attrs.update({"source": str(source), "topics": {}, "time_source": "csv"})
    if frame.empty:
        raise InputError(f"{source}: the pressure table has no rows")
    return frame
