"""Walking a recording record by record, for a damaged file as for a sound one.

The readers of :mod:`wormtrack.mcap_io.read` do not trust a file's summary section:
:func:`_scan_file` frames each top-level record by its own length and parses it from
that slice alone, so that damage inside a record cannot make the parser run off, a
chunk whose CRC does not match is skipped rather than fatal, and a recording cut
short by a crash (no summary, no footer) still gives every message before the cut.
What went wrong is collected as text in :attr:`_ScanResult.damage`, for the caller's
one warning.

This module is internal to the package; its public face is
:func:`~wormtrack.mcap_io.read_channel`, :func:`~wormtrack.mcap_io.load_pressure_log`
and :func:`~wormtrack.mcap_io.mcap_info`.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import mmap
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field as dataclass_field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Schema, Statistics
from mcap.stream_reader import breakup_chunk

from wormtrack.errors import InputError

__all__: list[str] = []

_MAGIC = b"\x89MCAP0\r\n"
# A record is its opcode (1 byte), its body's length (uint64, little endian), its body.
_RECORD_HEADER_BYTES = 9
# Opcodes the format defines; 0x80 and above are private records, skipped like indexes.
_DEFINED = frozenset(int(opcode) for opcode in Opcode)
# The records read before DataEnd (messages and what decodes them), and after it: past
# DataEnd every message has been read, and the summary only repeats Schema/Channel records
# (info lists channels without messages from them) and gives the Statistics that tell
# whether anything was lost silently.
_DATA_RECORDS = frozenset({Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK})
_SUMMARY_RECORDS = frozenset({Opcode.SCHEMA, Opcode.CHANNEL, Opcode.STATISTICS})
# The parsers of the records read whole (a Message needs its length, a Chunk is broken up).
_READERS = {Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read, Opcode.STATISTICS: Statistics.read}
# Field names tried, in order, when no field path is given.
_DEFAULT_FIELDS = ("fluid_pressure", "data", "pressure_kpa", "value")
# Where a message may carry its own time: ROS headers, rcl Log/ParameterEvent, Foxglove.
_STAMP_FIELDS = ("header.stamp", "stamp", "timestamp")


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


# ----------------------------------------------------------------------------- files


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


# ----------------------------------------------------------------------------- one file


def _scan_file(file: Path, wanted: Mapping[str, _Wanted] | None, result: _ScanResult | None = None) -> _ScanResult:
    """Walk one MCAP file record by record, collecting channel counts and wanted samples.

    Each top-level record is parsed from its own length-delimited slice, so damage inside
    a record cannot make the parser run off; chunk CRCs are checked and a bad chunk is
    skipped, not fatal. After DataEnd only the summary's Schema/Channel records (channels
    without messages, and channels whose own record was in a lost chunk) and its Statistics
    (to notice messages lost without any other sign) are read.
    """
    result = result if result is not None else _ScanResult()
    size = file.stat().st_size
    with open(file, "rb") as handle:
        if handle.read(len(_MAGIC)) != _MAGIC:
            raise InputError(f"{file}: not an MCAP file (it does not start with the MCAP magic bytes)")
        if size == len(_MAGIC):
            result.damage.append(f"{file.name}: holds only the magic bytes")
            return result
        buffer = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    walk = _FileWalk(file, wanted, result)
    try:
        walk.records(buffer, size)
    finally:
        buffer.close()
    walk.finish()
    return result


class _FileWalk:
    """The state of one file's walk: the schemas and channels seen, and what was lost."""

    def __init__(self, file: Path, wanted: Mapping[str, _Wanted] | None, result: _ScanResult):
        self.file = file
        self.wanted = wanted
        self.result = result
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.decoders: dict[int, Callable[[bytes], Any]] = {}
        self.bad_messages = 0
        self.bad_chunks = 0
        # messages whose Channel record was in a damaged chunk: the summary may repeat it
        self.orphans: list[Any] = []
        self.in_summary = False
        self.statistics = None
        self.noted = len(result.damage)
        self.recovered_before = result.recovered

    def records(self, buffer, size: int) -> None:
        """Frame the records one by one from the magic to the Footer (or the cut)."""
        position = len(_MAGIC)
        while position < size:
            opcode = buffer[position]
            body_start = position + _RECORD_HEADER_BYTES
            problem = _framing_problem(buffer, position, size)
            if problem:
                if not self.in_summary or self.wanted is None:
                    self.result.damage.append(f"{self.file.name}: {problem}")
                break
            length = int.from_bytes(buffer[position + 1 : body_start], "little")
            position = body_start + length
            if opcode == Opcode.FOOTER:
                break
            if opcode == Opcode.DATA_END:
                self.in_summary = True
                continue
            if opcode not in (_SUMMARY_RECORDS if self.in_summary else _DATA_RECORDS):
                continue  # indexes, attachments, metadata, private records
            try:
                records = _parse(opcode, buffer[body_start:position], length)
            except Exception:  # noqa: BLE001 - a damaged record: skip it, the framing still holds
                if not self.in_summary or self.wanted is None:
                    self.bad_chunks += 1
                continue
            for record in records:
                if isinstance(record, Statistics):
                    self.statistics = record
                elif not (self.in_summary and isinstance(record, Channel) and record.id in self.channels):
                    self.on_record(record)

    def on_record(self, record) -> None:
        if isinstance(record, Header):
            self.result.profile = self.result.profile or record.profile
            self.result.library = self.result.library or record.library
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
            schema = self.schemas.get(record.schema_id)
            self.result.channels.setdefault(record.topic, [schema.name if schema else "", record.message_encoding, 0, record.id])
        elif isinstance(record, Message):
            self.on_message(record)

    def on_message(self, record) -> None:
        result = self.result
        channel = self.channels.get(record.channel_id)
        if channel is None:
            self.orphans.append(record)
            return
        entry = result.channels[channel.topic]
        entry[2] += 1
        result.recovered += 1
        result.start = record.log_time if result.start is None else min(result.start, record.log_time)
        result.end = record.log_time if result.end is None else max(result.end, record.log_time)
        target = self.wanted.get(channel.topic) if self.wanted else None
        if target is None:
            return
        decoder = self.decoders.get(channel.id)
        if decoder is None:
            decoder = self.decoders[channel.id] = _decoder_for(channel, self.schemas.get(channel.schema_id))
            target.schema = entry[0]
        try:
            message = decoder(record.data)
        except Exception:  # noqa: BLE001 - a damaged payload: count it, keep going
            self.bad_messages += 1
            return
        value = _extract_value(message, target, channel.topic)
        if target.header_time:
            target.series.t_header.append(_header_stamp_ns(message, channel.topic))
        target.series.t_log.append(record.log_time)
        target.series.values.append(value)

    def finish(self) -> None:
        """Place the orphaned messages (their channels may have come with the summary); note the damage."""
        pending, self.orphans = self.orphans, []
        for record in pending:
            self.on_record(record)
        self.bad_messages += len(self.orphans)
        name, damage = self.file.name, self.result.damage
        if not self.in_summary and len(damage) == self.noted:
            damage.append(f"{name}: ends without a DataEnd record (cut short)")
        if self.bad_chunks:
            damage.append(f"{name}: {self.bad_chunks} damaged record(s) or chunk(s) skipped")
        if self.bad_messages:
            damage.append(f"{name}: {self.bad_messages} message(s) could not be read")
        readable = self.result.recovered - self.recovered_before
        stats = self.statistics
        if stats is not None and stats.message_count != readable and not (self.bad_chunks or self.bad_messages):
            damage.append(f"{name}: its statistics record lists {stats.message_count} messages, {readable} were found")


def _framing_problem(buffer, position: int, size: int) -> str | None:
    """Why the record at ``position`` cannot be framed (cut short, or no record at all), else None."""
    body_start = position + _RECORD_HEADER_BYTES
    if body_start > size:
        return f"cut inside a record header at byte {position}"
    length = int.from_bytes(buffer[position + 1 : body_start], "little")
    if length > size - body_start:
        return f"cut at byte {size} inside a record of {length} bytes starting at byte {position}"
    opcode = buffer[position]
    if opcode not in _DEFINED and opcode < 0x80:
        return f"unreadable record at byte {position} (opcode {opcode:#04x})"
    return None


def _parse(opcode: int, body: bytes, length: int) -> list[Any]:
    """The records in one top-level record's body: itself, or a chunk's content (CRC checked)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        if chunk.uncompressed_size > max(64 << 20, 4096 * len(chunk.data)):
            raise ValueError("implausible uncompressed size")
        return breakup_chunk(chunk, validate_crc=True)
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, length)]
    return [_READERS[opcode](stream)]


# ----------------------------------------------------------------------------- messages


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
                f"topic {topic}: no pressure field found (looked for {', '.join(_DEFAULT_FIELDS)}; its fields: {names}); give `field`"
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
        f"topic {topic}: messages carry no header stamp (looked for {', '.join(_STAMP_FIELDS)} with sec/nanosec); "
        "set `time_source` to 'log'"
    )


# ----------------------------------------------------------------------------- a recording


def _damage_message(source: Path, damage: Sequence[str], verb: str, count: int) -> str:
    return f"{source}: damaged or truncated recording ({'; '.join(damage)}); {verb} {count} readable message(s)"


def _scan(source: Path, wanted: Mapping[str, _Wanted], *, optional: Sequence[str] = ()) -> _ScanResult:
    """Scan every file of ``source``; a wanted topic not in ``optional`` must be present.

    Warns (attributed to the caller of the public reader that called this) when the
    recording is damaged.
    """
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


def _series_arrays(target: _Wanted, time_source: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns, values), sorted by time; for equal times the last message wins."""
    t = np.asarray(target.series.t_header if time_source == "header" else target.series.t_log, dtype=np.int64)
    v = np.asarray(target.series.values, dtype=float)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if len(t) > 1:
        last = np.append(t[1:] != t[:-1], True)
        t, v = t[last], v[last]
    return t, v
