"""MCAP in and out: actuator pressure logs, and results for Foxglove.

Labs record their pneumatic controllers with ROS 2 (``ros2 bag record``) or Foxglove,
in MCAP files. This module reads the three actuator pressures (front anchor, central
extensor, back anchor) and their references from such a recording, so that the fit
can use them and figure 9 of the paper (reference vs measured pressure) can be drawn,
and writes wormtrack's own results as MCAP so that one timeline shows the video
analysis next to the controller data.

Reading
    :func:`load_pressure_log` (MCAP file, split-bag folder or CSV -> one table in kPa),
    :func:`read_channel` (one numeric series), :func:`mcap_info` (channels, counts,
    time range).
Writing
    :func:`save_pressure_log` (ROS 2 ``sensor_msgs/msg/FluidPressure``, CDR),
    :func:`save_results_mcap` (JSON channels with JSON schemas, Foxglove-ready).
Plotting
    :func:`plot_pressures`, :func:`export_pressures` (CSV + figure-9-style PNG).

Damaged files
    The reader walks the file record by record instead of trusting the summary
    section, so a recording cut short by a crash (no summary, no footer) or with a
    damaged chunk (CRC mismatch) still gives every message that can be read, with a
    warning saying how many were recovered; when the file's statistics record survives,
    its message count is checked against what was read. A file that does not start
    with the MCAP magic is an :class:`~wormtrack.errors.InputError`.

References
----------
Ge, Calderón, Chang, Pérez-Arancibia, Bioinspir. Biomim. 14 036004 (2019): section 6,
table 1 (reference pressures) and figure 9 (reference vs measured pressures).
MCAP format: https://mcap.dev/spec; ROS 2 ``sensor_msgs/msg/FluidPressure``
(``fluid_pressure`` in pascals).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import mmap
import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field as dataclass_field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
import pandas as pd

from wormtrack.errors import InputError, check_all
from wormtrack.outputs import atomic_write, provenance, save_csv, save_figure, to_jsonable

__all__ = [
    "ACTUATORS",
    "REFERENCES",
    "DEFAULT_TOPICS",
    "FLUID_PRESSURE_MSGDEF",
    "ChannelInfo",
    "McapInfo",
    "mcap_info",
    "read_channel",
    "load_pressure_log",
    "save_pressure_log",
    "save_results_mcap",
    "plot_pressures",
    "export_pressures",
]

ACTUATORS = ("front", "central", "back")
REFERENCES = tuple(f"{name}_ref" for name in ACTUATORS)

#: Topics our own writer uses; the reader's default mapping.
DEFAULT_TOPICS: Mapping[str, str] = MappingProxyType(
    {
        **{name: f"/wormtrack/pressure/{name}" for name in ACTUATORS},
        **{f"{name}_ref": f"/wormtrack/pressure_ref/{name}" for name in ACTUATORS},
    }
)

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
_MAGIC = b"\x89MCAP0\r\n"
# Field names tried, in order, when no field path is given.
_DEFAULT_FIELDS = ("fluid_pressure", "data", "pressure_kpa", "value")
# Where a message may carry its own time: ROS headers, rcl Log/ParameterEvent, Foxglove.
_STAMP_FIELDS = ("header.stamp", "stamp", "timestamp")
_TOPICS_HELP = "map actuator names (front, central, back, front_ref, central_ref, back_ref) to topics"


# ----------------------------------------------------------------------------- info


@dataclass(frozen=True)
class ChannelInfo:
    """One channel (topic) of a recording: schema name, message encoding and count."""

    topic: str
    schema: str
    encoding: str
    messages: int

    def to_dict(self) -> dict[str, Any]:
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
        return sum(channel.messages for channel in self.channels)

    @property
    def duration_s(self) -> float | None:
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


# ----------------------------------------------------------------------------- scanning


@dataclass
class _Series:
    """Samples of one wanted topic, as the scan collects them."""

    t_log: list[int] = dataclass_field(default_factory=list)
    t_header: list[int] = dataclass_field(default_factory=list)
    values: list[float] = dataclass_field(default_factory=list)


@dataclass
class _ScanResult:
    profile: str = ""
    library: str = ""
    # topic -> [schema name, message encoding, count, channel id]
    channels: dict[str, list[Any]] = dataclass_field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    recovered: int = 0
    damage: list[str] = dataclass_field(default_factory=list)

    def info(self):
        # channel id order, as the summary section lists them
        ordered = sorted(self.channels.items(), key=lambda item: item[1][3])
        channels = [(topic, schema, encoding, count) for topic, (schema, encoding, count, _) in ordered]
        return self.profile, self.library, channels, self.start, self.end


@dataclass
class _Wanted:
    """What the scan extracts from one topic: a numeric field and, optionally, a header stamp."""

    field: str | None
    header_time: bool
    series: _Series = dataclass_field(default_factory=_Series)
    resolved_field: str | None = None
    schema: str = ""


def _mcap_files(source: Path) -> list[Path]:
    if not source.exists():
        raise InputError(f"{source}: no such file or folder")
    if source.is_file() and source.name == "metadata.yaml":
        source = source.parent
    if source.is_file():
        return [source]
    listed: list[Path] = []
    meta = source / "metadata.yaml"
    if meta.is_file():
        listed = [source / name for name in _bag_relative_paths(meta)]
        listed = [p for p in listed if p.is_file() and p.suffix == ".mcap"]
    if not listed:
        listed = sorted(source.glob("*.mcap"), key=_natural_key)
    if not listed:
        raise InputError(f"{source}: folder holds no .mcap files (expected a rosbag2 split bag)")
    return listed


def _bag_relative_paths(meta: Path) -> list[str]:
    # PyYAML comes with dask; without it (or with a broken file) the name order is used.
    try:
        import yaml

        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        return [str(name) for name in info.get("relative_file_paths") or []]
    except Exception:  # noqa: BLE001
        return []


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _scan_file(file: Path, wanted: Mapping[str, _Wanted] | None, result: _ScanResult | None = None) -> _ScanResult:
    """Walk one MCAP file record by record, collecting channel counts and wanted samples.

    Each top-level record is parsed from its own length-delimited slice, so damage inside
    a record cannot make the parser run off; chunk CRCs are checked and a bad chunk is
    skipped, not fatal. After DataEnd only the summary's Schema/Channel records (channels
    without messages, and channels whose own record was in a lost chunk) and its Statistics
    (to notice messages lost without any other sign) are read.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Header, Message, Schema, Statistics
    from mcap.stream_reader import breakup_chunk

    result = result if result is not None else _ScanResult()
    size = file.stat().st_size
    with open(file, "rb") as handle:
        if handle.read(len(_MAGIC)) != _MAGIC:
            raise InputError(f"{file}: not an MCAP file (it does not start with the MCAP magic bytes)")
        if size == len(_MAGIC):
            result.damage.append(f"{file.name}: holds only the magic bytes")
            return result
        buffer = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    bad_messages = 0
    bad_chunks = 0
    noted = len(result.damage)
    orphans: list[Any] = []

    def on_record(record) -> None:
        nonlocal bad_messages
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            schema = schemas.get(record.schema_id)
            result.channels.setdefault(record.topic, [schema.name if schema else "", record.message_encoding, 0, record.id])
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                # its Channel record was in a damaged chunk: the summary may repeat it
                orphans.append(record)
                return
            entry = result.channels[channel.topic]
            entry[2] += 1
            result.recovered += 1
            result.start = record.log_time if result.start is None else min(result.start, record.log_time)
            result.end = record.log_time if result.end is None else max(result.end, record.log_time)
            target = wanted.get(channel.topic) if wanted else None
            if target is None:
                return
            decoder = decoders.get(channel.id)
            if decoder is None:
                decoder = decoders[channel.id] = _decoder_for(channel, schemas.get(channel.schema_id))
                target.schema = entry[0]
            try:
                message = decoder(record.data)
            except Exception:  # noqa: BLE001 - a damaged payload: count it, keep going
                bad_messages += 1
                return
            value = _extract_value(message, target, channel.topic)
            if target.header_time:
                stamp = _header_stamp_ns(message, channel.topic)
                target.series.t_header.append(stamp)
            target.series.t_log.append(record.log_time)
            target.series.values.append(value)

    readers = {0x03: Schema.read, 0x04: Channel.read, 0x0B: Statistics.read}
    # Past DataEnd every message has been read: the summary only repeats Schema/Channel
    # records (info lists channels without messages from them) and gives the Statistics
    # that tell whether anything was lost silently.
    in_summary = False
    statistics = None
    recovered_before = result.recovered
    try:
        position = len(_MAGIC)
        while position < size:
            problem = None
            opcode = buffer[position]
            length = int.from_bytes(buffer[position + 1 : position + 9], "little") if position + 9 <= size else -1
            body_start = position + 9
            if length < 0:
                problem = f"cut inside a record header at byte {position}"
            elif length > size - body_start:
                problem = f"cut at byte {size} inside a record of {length} bytes starting at byte {position}"
            elif opcode == 0 or 0x10 <= opcode < 0x80:
                problem = f"unreadable record at byte {position} (opcode {opcode:#04x})"
            if problem:
                if not in_summary or wanted is None:
                    result.damage.append(f"{file.name}: {problem}")
                break
            position = body_start + length
            if opcode == 0x02:  # Footer
                break
            if opcode == 0x0F:  # DataEnd
                in_summary = True
                continue
            wanted_here = (0x03, 0x04, 0x0B) if in_summary else (0x01, 0x03, 0x04, 0x05, 0x06)
            if opcode not in wanted_here:
                continue  # indexes, attachments, metadata, private records
            stream = ReadDataStream(io.BytesIO(buffer[body_start:position]))
            try:
                if opcode == 0x01:
                    header = Header.read(stream)
                    result.profile = result.profile or header.profile
                    result.library = result.library or header.library
                    continue
                if opcode == 0x06:
                    chunk = Chunk.read(stream)
                    if chunk.uncompressed_size > max(64 << 20, 4096 * len(chunk.data)):
                        raise ValueError("implausible uncompressed size")
                    records = breakup_chunk(chunk, validate_crc=True)
                elif opcode == 0x05:
                    records = [Message.read(stream, length)]
                else:
                    records = [readers[opcode](stream)]
            except Exception:  # noqa: BLE001 - a damaged record: skip it, the framing still holds
                if not in_summary or wanted is None:
                    bad_chunks += 1
                continue
            for record in records:
                if isinstance(record, Statistics):
                    statistics = record
                elif not (in_summary and isinstance(record, Channel) and record.id in channels):
                    on_record(record)
    finally:
        buffer.close()
    pending, orphans = orphans, []
    for record in pending:
        on_record(record)
    bad_messages += len(orphans)
    if not in_summary and len(result.damage) == noted:
        result.damage.append(f"{file.name}: ends without a DataEnd record (cut short)")
    if bad_chunks:
        result.damage.append(f"{file.name}: {bad_chunks} damaged record(s) or chunk(s) skipped")
    if bad_messages:
        result.damage.append(f"{file.name}: {bad_messages} message(s) could not be read")
    readable = result.recovered - recovered_before
    if statistics is not None and statistics.message_count != readable and not (bad_chunks or bad_messages):
        result.damage.append(f"{file.name}: its statistics record lists {statistics.message_count} messages, {readable} were found")
    return result


def _decoder_for(channel, schema) -> Callable[[bytes], Any]:
    encoding = channel.message_encoding
    if encoding == "json":
        return lambda data: json.loads(data)
    if encoding == "cdr":
        from mcap_ros2.decoder import DecoderFactory

        if schema is None or schema.encoding != "ros2msg":
            found = "no schema" if schema is None else f"a {schema.encoding!r} schema"
            raise InputError(f"topic {channel.topic}: CDR messages with {found}; wormtrack decodes CDR with ros2msg schemas only")
        try:
            # the vendored rosidl parser prints its complaints; they belong in the error
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                decoder = DecoderFactory().decoder_for(encoding, schema)
        except Exception as error:  # noqa: BLE001 - the schema text is the user's file
            raise InputError(f"topic {channel.topic}: cannot parse its ros2msg schema {schema.name!r}: {error}") from None
        if decoder is None:
            raise InputError(f"topic {channel.topic}: no decoder for schema {schema.name!r}")
        return decoder
    raise InputError(
        f"topic {channel.topic}: message encoding {encoding!r} is not supported (wormtrack reads 'cdr' with ros2msg schemas, and 'json')"
    )


def _lookup(message: Any, path: str) -> Any:
    """Follow ``a.b.0.c`` through attributes, dict keys and sequence indices."""
    value = message
    for part in path.split("."):
        if isinstance(value, Mapping):
            if part not in value:
                raise KeyError(part)
            value = value[part]
        elif isinstance(value, (list, tuple, bytes, np.ndarray)) or type(value).__name__ == "array":
            try:
                value = value[int(part)]
            except (ValueError, IndexError):
                raise KeyError(part) from None
        else:
            if not hasattr(value, part) or part.startswith("_"):
                raise KeyError(part)
            value = getattr(value, part)
    return value


def _field_names(message: Any) -> list[str]:
    if isinstance(message, Mapping):
        return [str(k) for k in message]
    slots = getattr(type(message), "__slots__", None)
    if slots:
        return list(slots)
    return [name for name in vars(message)] if hasattr(message, "__dict__") else []


def _extract_value(message: Any, target: _Wanted, topic: str) -> float:
    if target.resolved_field is None:
        candidates = (target.field,) if target.field else _DEFAULT_FIELDS
        for candidate in candidates:
            try:
                _lookup(message, candidate)
            except KeyError:
                continue
            target.resolved_field = candidate
            break
        else:
            names = ", ".join(_field_names(message)) or "none"
            if target.field:
                raise InputError(f"topic {topic}: message has no field {target.field!r} (its fields: {names})")
            raise InputError(
                f"topic {topic}: no pressure field found (looked for {', '.join(_DEFAULT_FIELDS)}; its fields: {names}); pass field="
            )
    try:
        value = _lookup(message, target.resolved_field)
    except KeyError:
        return math.nan  # a JSON message without the key: no sample there
    if value is None:
        return math.nan
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"topic {topic}: field {target.resolved_field!r} is {type(value).__name__}, not a number")
    return float(value)


def _header_stamp_ns(message: Any, topic: str) -> int:
    for path in _STAMP_FIELDS:
        try:
            stamp = _lookup(message, path)
        except KeyError:
            continue
        try:
            sec = _lookup(stamp, "sec")
            try:
                nsec = _lookup(stamp, "nanosec")
            except KeyError:
                nsec = _lookup(stamp, "nsec")
            return int(sec) * 1_000_000_000 + int(nsec)
        except (KeyError, TypeError, ValueError):
            continue
    raise InputError(
        f"topic {topic}: messages carry no header stamp (looked for {', '.join(_STAMP_FIELDS)} with sec/nanosec); use time_source='log'"
    )


def _damage_message(source: Path, damage: Sequence[str], verb: str, count: int) -> str:
    return f"{source}: damaged or truncated recording ({'; '.join(damage)}); {verb} {count} readable message(s)"


def _scan(source: Path, wanted: Mapping[str, _Wanted], *, optional: Sequence[str] = ()) -> _ScanResult:
    """Scan every file of ``source``; a wanted topic not in ``optional`` must be present."""
    files = _mcap_files(source)
    result = _ScanResult()
    for file in files:
        _scan_file(file, wanted, result)
    missing = [topic for topic in wanted if topic not in result.channels and topic not in optional]
    if missing:
        have = ", ".join(result.channels) or "none"
        if result.damage:
            raise InputError(f"{source}: no readable topic {', '.join(missing)}: damaged or truncated recording "
                             f"({'; '.join(result.damage)}; readable topics: {have})")
        raise InputError(f"{source}: no topic {', '.join(missing)} in the recording (its topics: {have})")
    if result.damage:
        got = sum(len(w.series.values) for w in wanted.values())
        warnings.warn(
            _damage_message(source, result.damage, "recovered", result.recovered) + f", {got} on the requested topic(s)",
            stacklevel=3,
        )
    return result


def _series_frame(target: _Wanted, time_source: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns, values), sorted by time; for equal times the last message wins."""
    t = np.asarray(target.series.t_header if time_source == "header" else target.series.t_log, dtype=np.int64)
    v = np.asarray(target.series.values, dtype=float)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if len(t) > 1:
        last = np.append(t[1:] != t[:-1], True)
        t, v = t[last], v[last]
    return t, v


def _check_time_source(time_source: str) -> str | None:
    if time_source not in ("log", "header"):
        return f"time_source must be 'log' or 'header', not {time_source!r}"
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
        Columns ``t_ns`` (int64, absolute), ``t_s`` (s since the first message of this
        series), ``value``; sorted by time, one row per distinct time.

    Raises
    ------
    InputError
        Missing topic (the message lists the topics the file has), missing or
        non-numeric field, unsupported encoding, not an MCAP file.
    """
    check_all(
        [
            None if isinstance(topic, str) and topic else "topic must be a non-empty string",
            None if field is None or (isinstance(field, str) and field) else "field must be a non-empty string or None",
            _check_time_source(time_source),
        ],
        context="read_channel",
    )
    target = _Wanted(field=field, header_time=time_source == "header")
    _scan(Path(path), {topic: target})
    t_ns, values = _series_frame(target, time_source)
    t_s = (t_ns - t_ns[0]) / 1e9 if len(t_ns) else np.zeros(0)
    frame = pd.DataFrame({"t_ns": t_ns, "t_s": t_s, "value": values})
    frame.attrs.update({"source": str(path), "topic": topic, "field": target.resolved_field, "schema": target.schema})
    return frame


# ----------------------------------------------------------------------------- pressure log


def _resolve_topics(topics: Mapping[str, str] | None) -> tuple[dict[str, str], set[str]]:
    """Full mapping name -> topic, and the names the caller asked for explicitly."""
    if topics is None:
        return dict(DEFAULT_TOPICS), set()
    problems = []
    if not isinstance(topics, Mapping):
        raise InputError(f"topics must be a mapping; {_TOPICS_HELP}")
    for name, topic in topics.items():
        if name not in DEFAULT_TOPICS:
            problems.append(f"unknown actuator {name!r} (expected one of {', '.join(DEFAULT_TOPICS)})")
        if not isinstance(topic, str) or not topic:
            problems.append(f"topic for {name!r} must be a non-empty string")
    check_all(problems, context="topics")
    mapping = dict(DEFAULT_TOPICS)
    mapping.update(topics)
    return mapping, set(topics)


def _pressure_columns(names: Sequence[str]) -> list[str]:
    return [f"{name}_kpa" for name in names]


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


_GAP_STEPS = 5
_GAP_MIN_S = 0.25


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
        header time; for a CSV without one, ``t_s`` in ns). ``attrs["topics"]`` records
        the topics read.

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
            None if field is None or (isinstance(field, str) and field) else "field must be a non-empty string or None",
            _check_time_source(time_source),
            None if units in ("auto", "kPa", "Pa") else f"units must be 'auto', 'kPa' or 'Pa', not {units!r}",
            None if align in ("auto", "linear", "previous", "none") else f"align must be 'auto', 'linear', 'previous' or 'none', not {align!r}",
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
        t_ns, values = _series_frame(target, time_source)
        series[name] = (t_ns, values * _to_kpa_scale(target.resolved_field, units))
    t_union = np.unique(np.concatenate([t for t, _ in series.values()])) if series else np.zeros(0, np.int64)
    if not len(t_union):
        damaged = " (the recording is damaged: see the warning)" if result.damage else ""
        raise InputError(f"{source}: no pressure samples on the topics {', '.join(mapping[n] for n in ACTUATORS)}{damaged}")
    # A hole in every series at once (a lost chunk) gets one empty row in its middle,
    # so that plots and resampling break there instead of drawing across it.
    holes = _gaps(t_union)
    if holes:
        t_union = np.union1d(t_union, [(start + end) // 2 for start, end in holes])
        warnings.warn(
            f"{source}: no samples for {', '.join(f'{(end - start) / 1e9:.2f} s' for start, end in holes)} "
            f"(at t = {', '.join(f'{(start - t_union[0]) / 1e9:.2f} s' for start, _ in holes)}): left empty, not interpolated",
            stacklevel=2,
        )
    columns: dict[str, Any] = {}
    t0 = t_union[0] if len(t_union) else 0
    columns["t_s"] = (t_union - t0) / 1e9
    for name in names:
        how = align if align != "auto" else ("previous" if name in REFERENCES else "linear")
        columns[f"{name}_kpa"] = _align(t_union, *series[name], how)
    columns["t_ns"] = t_union.astype(np.int64)
    frame = pd.DataFrame(columns)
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


def _load_pressure_csv(source: Path) -> pd.DataFrame:
    try:
        table = pd.read_csv(source)
    except (OSError, ValueError, pd.errors.ParserError) as error:
        raise InputError(f"{source}: cannot read as CSV: {error}") from None
    required = ["t_s", *_pressure_columns(ACTUATORS)]
    missing = [c for c in required if c not in table.columns]
    check_all([f"missing column(s) {', '.join(missing)}" if missing else None], context=str(source))
    refs = [c for c in _pressure_columns(REFERENCES) if c in table.columns]
    numeric = required + refs + (["t_ns"] if "t_ns" in table.columns else [])
    bad = [c for c in numeric if not pd.api.types.is_numeric_dtype(table[c])]
    check_all([f"column(s) {', '.join(bad)} are not numeric" if bad else None], context=str(source))
    if "t_ns" not in table.columns:
        table["t_ns"] = np.round(table["t_s"].to_numpy(float) * 1e9).astype(np.int64)
    frame = table[required + refs + ["t_ns"]].astype({c: float for c in required + refs}).sort_values("t_s", kind="stable")
    frame = frame.reset_index(drop=True)
    frame.attrs.update({"source": str(source), "topics": {}, "time_source": "csv"})
    if frame.empty:
        raise InputError(f"{source}: the pressure table has no rows")
    return frame


# ----------------------------------------------------------------------------- writing


_COMPRESSION = ("zstd", "lz4", "none")


def _compression(name: str):
    from mcap.writer import CompressionType

    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[name]


def _log_times(frame: pd.DataFrame, start_ns: int | None) -> np.ndarray:
    """Absolute ns times: a ``t_ns`` column when no start is given, else start + t_s."""
    if start_ns is None and "t_ns" in frame.columns:
        return frame["t_ns"].to_numpy(np.int64)
    t_s = frame["t_s"].to_numpy(float)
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

    problems: list[str | None] = []
    if not isinstance(pressures, pd.DataFrame):
        raise InputError("save_pressure_log: pressures must be a pandas DataFrame")
    mapping, _ = _resolve_topics(topics)
    required = ["t_s", *_pressure_columns(ACTUATORS)]
    missing = [c for c in required if c not in pressures.columns]
    problems.append(f"missing column(s) {', '.join(missing)}" if missing else None)
    problems.append(None if compression in _COMPRESSION else f"compression must be one of {', '.join(_COMPRESSION)}")
    problems.append(None if isinstance(chunk_bytes, int) and chunk_bytes > 0 else "chunk_bytes must be a positive int")
    problems.append(None if start_ns is None or (isinstance(start_ns, (int, np.integer)) and start_ns >= 0) else "start_ns must be a non-negative int")
    names = list(ACTUATORS) + [name for name in REFERENCES if f"{name}_kpa" in pressures.columns]
    value_columns = _pressure_columns(names)
    if not missing:
        bad = [c for c in ["t_s", *value_columns] + (["t_ns"] if "t_ns" in pressures.columns else []) if not pd.api.types.is_numeric_dtype(pressures[c])]
        problems.append(f"column(s) {', '.join(bad)} are not numeric" if bad else None)
        problems.append("pressures has no rows: nothing to write" if len(pressures) == 0 else None)
        if not bad:
            t_s = pressures["t_s"].to_numpy(float)
            problems.append(None if np.all(np.isfinite(t_s)) else "t_s has non-finite values")
    check_all(problems, context="save_pressure_log")
    t_ns = _log_times(pressures, start_ns)
    check_all(
        [
            None if np.all(t_ns >= 0) else "times before the epoch: pass start_ns so that start_ns + t_s >= 0",
            None if len(t_ns) == 0 or t_ns.max() < 2**31 * 10**9 else "times beyond 2038 do not fit a ROS 2 stamp (int32 seconds)",
        ],
        context="save_pressure_log",
    )
    order = np.argsort(t_ns, kind="stable")
    values = {name: pressures[f"{name}_kpa"].to_numpy(float) for name in names}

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


def _results_check(name: str, frame: Any, time_column: str, required: Sequence[str]) -> list[str | None]:
    if not isinstance(frame, pd.DataFrame):
        return [f"{name} must be a pandas DataFrame"]
    problems: list[str | None] = []
    missing = [c for c in required if c not in frame.columns]
    problems.append(f"{name} lacks column(s) {', '.join(missing)}" if missing else None)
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

    problems = _results_check("trajectory", trajectory, "t_s", ["t_s"])
    if strides is not None:
        problems += _results_check("strides", strides, "t_start_s", ["t_start_s"])
    if simulated is not None:
        problems += _results_check("simulated", simulated, "t_s", ["t_s"])
    problems.append(None if metadata is None or isinstance(metadata, Mapping) else "metadata must be a mapping")
    problems.append(None if isinstance(start_ns, (int, np.integer)) and start_ns >= 0 else "start_ns must be a non-negative int")
    check_all(problems, context="save_results_mcap")
    tables = [("/wormtrack/casings", "wormtrack.Casings", trajectory, "t_s")]
    if strides is not None:
        tables.append(("/wormtrack/strides", "wormtrack.Stride", strides, "t_start_s"))
    if simulated is not None:
        tables.append(("/wormtrack/simulated", "wormtrack.SimulatedTrajectory", simulated, "t_s"))
    events = []
    for index, (_, _, frame, time_column) in enumerate(tables):
        times = int(start_ns) + np.round(frame[time_column].to_numpy(float) * 1e9).astype(np.int64)
        check_all(
            [None if np.all(times >= 0) else f"{time_column} before the log epoch: pass start_ns so that start_ns + t >= 0"],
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


# ----------------------------------------------------------------------------- plots


def plot_pressures(pressures: pd.DataFrame, ax=None):
    """Figure-9-style plot: one panel per actuator, reference dashed, measured solid.

    Parameters
    ----------
    pressures : DataFrame
        As :func:`load_pressure_log` returns (``t_s`` and ``*_kpa`` columns).
    ax : sequence of matplotlib Axes, optional
        One panel per actuator in the table (front, central, back, those present); new
        ones sharing the time axis by default.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    columns = list(getattr(pressures, "columns", []))
    names = [name for name in ACTUATORS if f"{name}_kpa" in columns]
    check_all([None if "t_s" in columns else "missing column t_s",
               None if names else f"no pressure column ({', '.join(_pressure_columns(ACTUATORS))})"], context="plot_pressures")
    if ax is None:
        figure, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7.0, 2.0 * len(names)), squeeze=False)
        axes = list(axes[:, 0])
    else:
        axes = list(ax)
        check_all([None if len(axes) == len(names) else f"ax must hold {len(names)} Axes ({', '.join(names)})"], context="plot_pressures")
        figure = axes[0].figure
    t = pressures["t_s"].to_numpy(float)
    for axis, name in zip(axes, names):
        reference = f"{name}_ref_kpa"
        if reference in pressures.columns:
            # set-points are steps: draw them as steps rather than ramps between samples
            axis.step(t, pressures[reference].to_numpy(float), where="post", linestyle="--", color="0.35", label="reference")
        axis.plot(t, pressures[f"{name}_kpa"].to_numpy(float), linestyle="-", color="C0", label="measured")
        axis.set_ylabel(f"{name} (kPa)")
        axis.grid(True, alpha=0.3)
    # Above the top panel: a step signal fills every corner of its axes.
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize="small", frameon=False)
    axes[-1].set_xlabel("time (s)")
    return figure


def export_pressures(
    log: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    topics: Mapping[str, str] | None = None,
    field: str | None = None,
    time_source: Literal["log", "header"] = "log",
) -> dict[str, Path]:
    """Read a pressure log and write ``pressures.csv`` and ``pressures.png`` to ``out_dir``.

    Warns when the log has no reference pressures (the plot then shows measured only).

    Returns
    -------
    dict
        ``{"csv": Path, "png": Path}``.
    """
    pressures = load_pressure_log(log, topics=topics, field=field, time_source=time_source)
    if not any(column in pressures.columns for column in _pressure_columns(REFERENCES)):
        warnings.warn(f"{log}: no reference pressures logged; plotting measured pressures only", stacklevel=2)
    out = Path(out_dir)
    csv_path = save_csv(out / "pressures.csv", pressures)
    png_path = save_figure(out / "pressures.png", plot_pressures(pressures))
    return {"csv": csv_path, "png": png_path}
