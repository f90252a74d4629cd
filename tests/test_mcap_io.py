"""MCAP in and out: real ROS 2 recordings, round trips, damaged files, CLI."""

from __future__ import annotations

import functools
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from wormtrack.cli import main
from wormtrack.errors import InputError
from wormtrack.mcap_io import (
    DEFAULT_TOPICS,
    FLUID_PRESSURE_MSGDEF,
    export_pressures,
    load_pressure_log,
    mcap_info,
    read_channel,
    save_pressure_log,
    save_results_mcap,
)
from wormtrack.plots import plot_pressures

BAGS = {"talker": "talker/talker.mcap", "cdr_test": "cdr_test/cdr_test_0.mcap"}
FLOAT64_MSGDEF = "float64 data\n"


def _metadata(folder: Path) -> dict:
    return yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _gait_log(n: int = 301, dt: float = 0.01) -> pd.DataFrame:
    """Table-1 forward gait references (kPa) and a lagging 'measured' response; dyadic times."""
    t = np.arange(n) * dt
    phase = (t % 3.0) // 0.75
    front_ref = np.where(phase >= 2, 8.6, 0.0)
    central_ref = np.where((phase == 1) | (phase == 2), 19.3, 0.0)
    back_ref = np.where(phase <= 2, 7.6, 0.0)
    lag = 1 - np.exp(-(t % 0.75) / 0.1)
    return pd.DataFrame(
        {
            "t_s": t,
            "front_kpa": front_ref * lag,
            "central_kpa": central_ref * lag,
            "back_kpa": back_ref * lag,
            "front_ref_kpa": front_ref,
            "central_ref_kpa": central_ref,
            "back_ref_kpa": back_ref,
        }
    )


def _decoded(path: Path, topic: str) -> list:
    """Messages of one topic through the plain mcap reader + mcap_ros2 decoder factory."""
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


# ------------------------------------------------------------------ real recordings


@pytest.mark.parametrize("bag", sorted(BAGS))
@pytest.mark.parametrize("scan", [False, True], ids=["index", "scan"])
def test_info_matches_rosbag2_metadata(realdata, bag, scan):
    folder = realdata / "rosbag2-mcap" / bag
    meta = _metadata(folder)
    info = mcap_info(folder / Path(BAGS[bag]).name, scan=scan)
    counts = {c.topic: c.messages for c in info.channels}
    types = {c.topic: c.schema for c in info.channels}
    expected = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == expected
    assert types == {t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in meta["topics_with_message_count"]}
    assert {c.encoding for c in info.channels} == {"cdr"}
    assert info.message_count == meta["message_count"]
    assert info.start_ns == meta["starting_time"]["nanoseconds_since_epoch"]
    assert info.end_ns - info.start_ns == meta["duration"]["nanoseconds"]
    assert info.from_index is not scan


def test_folder_with_metadata_yaml_reads_the_listed_file(realdata):
    folder = realdata / "rosbag2-mcap" / "talker"
    assert mcap_info(folder).to_dict() == mcap_info(folder / "talker.mcap").to_dict()


def test_split_bag_folder_is_one_recording(realdata):
    folder = realdata / "rosbag2-mcap" / "multiple_files"
    parts = [mcap_info(folder / f"multiple_files_{i}.mcap") for i in range(3)]
    # SOURCE.md: 1324 + 1324 + 529 /chatter messages, the first file spanning 2.65 s
    assert [p.message_count for p in parts] == [1324, 1324, 529]
    assert parts[0].duration_s == pytest.approx(2.65, abs=0.01)
    assert parts[0].end_ns < parts[1].start_ns and parts[1].end_ns < parts[2].start_ns
    for scan in (False, True):
        info = mcap_info(folder, scan=scan)
        assert [p.name for p in info.files] == [f"multiple_files_{i}.mcap" for i in range(3)]
        assert info.to_dict()["channels"] == [{"topic": "/chatter", "schema": "std_msgs/msg/String", "encoding": "cdr", "messages": 3177}]
        assert (info.start_ns, info.end_ns) == (parts[0].start_ns, parts[2].end_ns)
    # ~500 Hz publisher: 3177 messages over the whole span
    assert 3176 / info.duration_s == pytest.approx(500, rel=0.01)


def test_channels_without_messages_are_listed(realdata):
    info = mcap_info(realdata / "rosbag2-mcap" / "only_topics.mcap", scan=True)
    assert {c.topic: c.messages for c in info.channels} == {"/rosout": 0, "/parameter_events": 7, "/events/write_split": 0}


@pytest.mark.parametrize(
    "bag, topic, field",
    [
        ("cdr_test/cdr_test_0.mcap", "/test_topic", "int32_value"),  # uncompressed chunk
        ("cdr_test/cdr_test_0.mcap", "/test_topic", "float64_value"),
        ("cdr_test/cdr_test_0.mcap", "/array_topic", "float64_values.1"),
        ("talker/talker.mcap", "/rosout", "level"),  # zstd chunk
        ("talker/talker.mcap", "/rosout", "stamp.nanosec"),
    ],
)
def test_read_channel_agrees_with_the_mcap_reader(realdata, bag, topic, field):
    path = realdata / "rosbag2-mcap" / bag
    series = read_channel(path, topic, field)
    reference = _decoded(path, topic)
    expected = []
    for _, message in reference:
        value = message
        for part in field.split("."):
            value = value[int(part)] if part.isdigit() else getattr(value, part)
        expected.append(float(value))
    assert series["t_ns"].tolist() == [t for t, _ in reference]
    assert series["value"].tolist() == expected
    assert series["t_s"].iloc[0] == 0.0 and np.all(np.diff(series["t_s"]) > 0)


def test_header_stamps_of_the_talker(realdata):
    path = realdata / "rosbag2-mcap" / "talker" / "talker.mcap"
    by_log = read_channel(path, "/rosout", "level")
    by_stamp = read_channel(path, "/rosout", "level", time_source="header")
    # the node stamps its log line, then the recorder receives it: 0 <= delay << 1 s
    delay_s = (by_log["t_ns"].to_numpy() - by_stamp["t_ns"].to_numpy()) / 1e9
    assert np.all(delay_s >= 0) and np.all(delay_s < 0.01)
    # minimal_publisher publishes every 0.5 s (INFO level = 20)
    assert np.diff(by_stamp["t_s"]) == pytest.approx(0.5, abs=0.01)
    assert set(by_stamp["value"]) == {20.0}


def test_string_field_and_missing_stamp_are_clear_errors(realdata):
    path = realdata / "rosbag2-mcap" / "talker" / "talker.mcap"
    with pytest.raises(InputError, match=r"/topic.*'data' is str, not a number"):
        read_channel(path, "/topic", "data")
    with pytest.raises(InputError, match=r"/topic.*no field 'pressure'.*its fields: data"):
        read_channel(path, "/topic", "pressure")
    with pytest.raises(InputError, match=r"/test_topic: messages carry no header stamp"):
        read_channel(path.parents[1] / "cdr_test", "/test_topic", "int32_value", time_source="header")


def test_missing_topic_names_it_and_lists_the_file_topics(realdata):
    with pytest.raises(InputError) as error:
        load_pressure_log(realdata / "rosbag2-mcap" / "talker")
    message = str(error.value)
    assert DEFAULT_TOPICS["front"] in message
    assert "its topics: /rosout, /parameter_events, /topic" in message


def test_not_an_mcap_file(tmp_path, realdata):
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a recording\n")
    for call in (lambda: mcap_info(text), lambda: load_pressure_log(text), lambda: read_channel(text, "/a")):
        with pytest.raises(InputError, match="not an MCAP file"):
            call()
    with pytest.raises(InputError, match="no such file"):
        mcap_info(tmp_path / "missing.mcap")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .mcap files"):
        mcap_info(tmp_path / "empty")


@pytest.mark.parametrize("cut", [4, 8, 30, 200, 5_000, 10_437, 10_438, 20_000, 32_000])
def test_truncated_real_file_gives_the_readable_part(realdata, tmp_path, cut):
    source = realdata / "rosbag2-mcap" / "multiple_files" / "multiple_files_0.mcap"
    data = source.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    if cut < 8:
        with pytest.raises(InputError, match="not an MCAP file"):
            mcap_info(path)
        return
    with pytest.warns(UserWarning, match=r"damaged or truncated.*counted \d+ readable message"):
        info = mcap_info(path)
    # the single zstd chunk ends at byte 10438: before it nothing, after it everything
    assert info.message_count == (1324 if cut >= 10_438 else 0)
    if info.message_count:
        assert info.start_ns == 1616653333034080451 and info.end_ns == 1616653335680263369


# ------------------------------------------------------------------ pressure logs


def test_pressure_log_round_trip_is_exact(tmp_path):
    log = _gait_log()
    path = save_pressure_log(tmp_path / "truth.mcap", log, start_ns=1_700_000_000_000_000_000)
    back = load_pressure_log(path)
    assert list(back.columns) == ["t_s", "front_kpa", "central_kpa", "back_kpa", "front_ref_kpa", "central_ref_kpa", "back_ref_kpa", "t_ns"]
    np.testing.assert_allclose(back["t_s"], log["t_s"], rtol=0, atol=1e-9)
    assert back["t_ns"].iloc[0] == 1_700_000_000_000_000_000
    for column in log.columns[1:]:
        # kPa -> Pa -> kPa: the stored float64 differs from the original by at most 1 ulp
        np.testing.assert_allclose(back[column], log[column], rtol=2.3e-16, atol=0)
    assert back.attrs["topics"] == dict(DEFAULT_TOPICS)
    same = load_pressure_log(path, time_source="header")
    assert same["t_ns"].tolist() == back["t_ns"].tolist()


def test_pressure_log_is_fluid_pressure_in_pascals(tmp_path):
    log = pd.DataFrame({"t_s": [0.0, 0.5], "front_kpa": [8.6, 0.0], "central_kpa": [19.3, 0.25], "back_kpa": [7.6, 0.125]})
    path = save_pressure_log(tmp_path / "p.mcap", log)
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert reader.get_header().profile == "ros2"
        assert {c.topic for c in summary.channels.values()} == {DEFAULT_TOPICS[n] for n in ("front", "central", "back")}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    schema = schemas["sensor_msgs/msg/FluidPressure"]
    assert schema.encoding == "ros2msg" and schema.data.decode() == FLUID_PRESSURE_MSGDEF
    assert "=" * 80 + "\nMSG: std_msgs/Header" in FLUID_PRESSURE_MSGDEF and "MSG: builtin_interfaces/Time" in FLUID_PRESSURE_MSGDEF
    assert json.loads(metadata["wormtrack"]["settings"])["kind"] == "pressure_log"
    messages = _decoded(path, DEFAULT_TOPICS["central"])
    assert [m.fluid_pressure for _, m in messages] == [19300.0, 250.0]
    assert [m.variance for _, m in messages] == [0.0, 0.0]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in messages] == [(0, 0), (0, 500_000_000)]
    assert [t for t, _ in messages] == [0, 500_000_000]
    assert messages[0][1].header.frame_id == "central"


def test_custom_topics_and_no_references(tmp_path):
    log = _gait_log(50).drop(columns=["front_ref_kpa", "central_ref_kpa", "back_ref_kpa"])
    topics = {"front": "/valve1/p", "central": "/valve2/p", "back": "/valve3/p"}
    path = save_pressure_log(tmp_path / "p.mcap", log, topics=topics, compression="none")
    assert {c.topic for c in mcap_info(path).channels} == set(topics.values())
    back = load_pressure_log(path, topics=topics)
    assert list(back.columns) == ["t_s", "front_kpa", "central_kpa", "back_kpa", "t_ns"]
    np.testing.assert_allclose(back["central_kpa"], log["central_kpa"], rtol=2.3e-16)
    with pytest.raises(InputError, match="no topic /valve1/ref"):
        load_pressure_log(path, topics={**topics, "front_ref": "/valve1/ref"})
    with pytest.raises(InputError, match="unknown actuator 'middle'"):
        load_pressure_log(path, topics={"middle": "/x"})


def _float64_log(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    with open(path, "wb") as handle, Ros2Writer(handle) as writer:
        schema = writer.register_msgdef("std_msgs/msg/Float64", FLOAT64_MSGDEF)
        events = sorted((int(t), topic, v) for topic, (ts, vs) in series.items() for t, v in zip(ts, vs))
        for t, topic, v in events:
            writer.write_message(topic, schema, {"data": float(v)}, log_time=t, publish_time=t)


def test_actuators_sampled_at_different_times(tmp_path):
    # front at 100 Hz, back at 40 Hz with an offset, central at 50 Hz; reference only on change
    ramp = lambda t_ns: 2.0 + 3.0 * t_ns / 1e9  # noqa: E731 - kPa, linear: interpolation is exact
    t_front = np.arange(0, 1_000_000_000, 10_000_000)
    t_back = np.arange(3_000_000, 1_000_000_000, 25_000_000)
    t_central = np.arange(0, 1_000_000_000, 20_000_000)
    t_ref = np.array([0, 400_000_000, 700_000_000])
    path = tmp_path / "f64.mcap"
    _float64_log(
        path,
        {
            "/front": (t_front, ramp(t_front)),
            "/back": (t_back, ramp(t_back)),
            "/central": (t_central, ramp(t_central)),
            "/front_ref": (t_ref, np.array([0.0, 8.6, 0.0])),
        },
    )
    topics = {"front": "/front", "central": "/central", "back": "/back", "front_ref": "/front_ref"}
    log = load_pressure_log(path, topics=topics)
    union = np.unique(np.concatenate([t_front, t_back, t_central, t_ref]))
    assert log["t_ns"].tolist() == union.tolist()
    assert log.attrs["fields"]["front"] == "data"
    for name, t in (("front", t_front), ("back", t_back), ("central", t_central)):
        inside = (union >= t[0]) & (union <= t[-1])
        np.testing.assert_allclose(log[f"{name}_kpa"][inside], ramp(union[inside]), rtol=1e-12)
        assert log[f"{name}_kpa"][~inside].isna().all()
        own = np.isin(union, t)
        assert log[f"{name}_kpa"][own].tolist() == ramp(union[own]).tolist()  # own samples kept exactly
    held = np.select([union >= 700_000_000, union >= 400_000_000], [0.0, 8.6], 0.0)
    assert log["front_ref_kpa"].tolist() == held.tolist()  # zero-order hold of the set-point
    raw = load_pressure_log(path, topics=topics, align="none")
    assert raw["front_kpa"].notna().sum() == len(t_front) and raw["back_kpa"].notna().sum() == len(t_back)


def _json_log(path: Path, messages: dict[str, list[tuple[int, dict]]]) -> None:
    with open(path, "wb") as handle:
        writer = McapWriter(handle)
        writer.start()
        schema_id = writer.register_schema("Pressure", "jsonschema", json.dumps({"type": "object"}).encode())
        channels = {topic: writer.register_channel(topic, "json", schema_id) for topic in messages}
        events = sorted((t, topic, m) for topic, items in messages.items() for t, m in items)
        for t, topic, message in events:
            writer.add_message(channels[topic], log_time=t, publish_time=t, data=json.dumps(message).encode())
        writer.finish()


def test_json_pressure_channels(tmp_path):
    times = [0, 100_000_000, 200_000_000]
    values = {"front": [0.5, 8.6, 8.0], "central": [19.3, 19.0, None], "back": [7.6, 0.0, 1.5]}
    path = tmp_path / "json.mcap"
    _json_log(
        path,
        {
            f"/{name}": [(t, {"timestamp": {"sec": 5, "nsec": t}, "pressure_kpa": v}) for t, v in zip(times, vs)]
            for name, vs in values.items()
        },
    )
    topics = {name: f"/{name}" for name in values}
    log = load_pressure_log(path, topics=topics)
    assert log["front_kpa"].tolist() == values["front"]
    assert log["central_kpa"].tolist()[:2] == [19.3, 19.0] and np.isnan(log["central_kpa"].iloc[2])
    assert load_pressure_log(path, topics=topics, time_source="header")["t_ns"].tolist() == [5_000_000_000 + t for t in times]
    # fluid_pressure (as a bridge would forward FluidPressure) is pascals; a nested field path
    pascal = tmp_path / "pa.mcap"
    _json_log(pascal, {f"/{n}": [(0, {"fluid_pressure": 8600.0, "ctrl": {"p": {"kpa": 1.25}}})] for n in values})
    assert load_pressure_log(pascal, topics=topics)["front_kpa"].tolist() == [8.6]
    assert load_pressure_log(pascal, topics=topics, field="ctrl.p.kpa")["back_kpa"].tolist() == [1.25]
    assert load_pressure_log(pascal, topics=topics, units="Pa", field="ctrl.p.kpa")["back_kpa"].tolist() == [0.00125]


def test_csv_pressure_log(tmp_path):
    log = _gait_log(40)
    path = tmp_path / "log.csv"
    log.to_csv(path, index=False)
    back = load_pressure_log(path)
    pd.testing.assert_frame_equal(back.drop(columns="t_ns"), log, check_exact=False, rtol=1e-15)
    assert back["t_ns"].tolist() == (np.arange(40) * 10_000_000).tolist()
    (tmp_path / "bad.csv").write_text("t_s,front_kpa\n0,1\n")
    with pytest.raises(InputError, match="lacks the columns central_kpa, back_kpa"):
        load_pressure_log(tmp_path / "bad.csv")


def test_writer_rejects_bad_tables(tmp_path):
    with pytest.raises(InputError, match="pressures lacks the column back_kpa"):
        save_pressure_log(tmp_path / "a.mcap", pd.DataFrame({"t_s": [0.0], "front_kpa": [1.0], "central_kpa": [1.0]}))
    bad_t = _gait_log(3).assign(t_s=[0.0, np.nan, 1.0])
    with pytest.raises(InputError, match="non-finite"):
        save_pressure_log(tmp_path / "a.mcap", bad_t)
    with pytest.raises(InputError, match="before the epoch"):
        save_pressure_log(tmp_path / "a.mcap", _gait_log(3).assign(t_s=[-1.0, 0.0, 1.0]))
    with pytest.raises(InputError, match="no rows"):
        save_pressure_log(tmp_path / "a.mcap", _gait_log(0))
    assert not list(tmp_path.iterdir())  # nothing half-written


# ------------------------------------------------------------------ results


def test_results_mcap_reads_back_with_the_plain_reader(tmp_path):
    trajectory = pd.DataFrame(
        {
            "frame": np.arange(4),
            "t_s": np.arange(4) / 30.0,
            "back_x_m": [0.0, 0.001, np.nan, 0.003],
            "front_x_m": [0.1, 0.101, 0.102, 0.103],
            "cm_x_m": [0.05, 0.051, np.nan, 0.053],
            "back_ok": [True, True, False, True],
            "front_ok": [True, True, True, True],
        }
    )
    strides = pd.DataFrame(
        {"stride": [0, 1], "direction": ["forward", "forward"], "t_start_s": [0.02, 0.08], "t_end_s": [0.08, np.nan],
         "period_s": [0.06, np.nan], "length_m": [0.028, np.nan], "speed_m_s": [0.0089, np.nan], "protrusion_s": [1.2, np.nan],
         "stance_s": [1.8, np.nan], "back_slip_m": [0.001, np.nan], "front_slip_m": [0.002, np.nan]}
    )
    simulated = pd.DataFrame({"t_s": [0.0, 0.05, 0.1], "back_x_m": [0.0, 0.001, 0.002], "front_x_m": [0.1, 0.1, 0.101]})
    start = 1_600_000_000_000_000_000
    path = save_results_mcap(tmp_path / "results.mcap", trajectory=trajectory, strides=strides, simulated=simulated,
                             metadata={"video": "run1.mp4", "settings": {"fps": 30}}, start_ns=start)
    got: dict[str, list] = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        log_times = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            body = json.loads(message.data)
            assert message.log_time == body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"]
            got.setdefault(channel.topic, []).append((message.log_time, body))
            log_times.append(message.log_time)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert log_times == sorted(log_times)
    assert {json.loads(s.data)["title"] for s in summary.schemas.values()} == {"wormtrack.Casings", "wormtrack.Stride", "wormtrack.SimulatedTrajectory"}
    casings = got["/wormtrack/casings"]
    assert [t for t, _ in casings] == [start + round(t * 1e9) for t in trajectory["t_s"]]
    assert [b["back_x_m"] for _, b in casings] == [0.0, 0.001, None, 0.003]  # NaN -> null
    assert [b["back_ok"] for _, b in casings] == [True, True, False, True]
    assert [b["frame"] for _, b in casings] == [0, 1, 2, 3]
    strides_back = got["/wormtrack/strides"]
    assert [t for t, _ in strides_back] == [start + 20_000_000, start + 80_000_000]
    assert strides_back[0][1]["direction"] == "forward" and strides_back[1][1]["length_m"] is None
    assert [b["front_x_m"] for _, b in got["/wormtrack/simulated"]] == [0.1, 0.1, 0.101]
    record = metadata["wormtrack"]
    assert record["video"] == "run1.mp4" and json.loads(record["settings"]) == {"fps": 30}
    assert record["wormtrack_version"]
    schema = json.loads(next(s for s in summary.schemas.values() if s.name == "wormtrack.Casings").data)
    assert schema["properties"]["timestamp"]["required"] == ["sec", "nsec"]
    assert schema["properties"]["back_x_m"]["type"] == ["number", "null"]


def test_results_mcap_rejects_untimed_rows(tmp_path):
    with pytest.raises(InputError, match="trajectory lacks the column t_s"):
        save_results_mcap(tmp_path / "r.mcap", trajectory=pd.DataFrame({"frame": [0]}))
    with pytest.raises(InputError, match="strides.t_start_s has non-finite"):
        save_results_mcap(tmp_path / "r.mcap", trajectory=pd.DataFrame({"t_s": [0.0]}), strides=pd.DataFrame({"t_start_s": [np.nan]}))


# ------------------------------------------------------------------ damaged files


@functools.cache
def _small_log() -> tuple[bytes, bytes, pd.DataFrame]:
    """A small pressure log, zstd and uncompressed, in several chunks, and its table."""
    log = _gait_log(24, dt=0.125)
    with tempfile.TemporaryDirectory() as folder:
        files = [save_pressure_log(Path(folder) / f"{c}.mcap", log, compression=c, chunk_bytes=600).read_bytes() for c in ("zstd", "none")]
    truth = _load_bytes(files[0])
    assert len(truth) == len(log) and truth.notna().all().all()
    return files[0], files[1], truth


def _load_bytes(data: bytes) -> pd.DataFrame:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "log.mcap"
        path.write_bytes(data)
        # align="none": only values actually read, nothing filled in across lost chunks
        return load_pressure_log(path, align="none")


def test_truncated_pressure_log_keeps_a_prefix():
    data, _, truth = _small_log()
    assert len(truth) == 24 and len({len(data) // 4, len(data) // 2}) == 2
    with pytest.warns(UserWarning, match=r"recovered \d+ readable message"):
        partial = _load_bytes(data[: len(data) // 2])
    assert 0 < len(partial) < len(truth)
    expected = truth[truth["t_ns"].isin(partial["t_ns"])]
    np.testing.assert_array_equal(partial.drop(columns="t_s").to_numpy(), expected.drop(columns="t_s").to_numpy())


def _check_damaged_outcome(data: bytes, truth: pd.DataFrame, *, must_warn_on_loss: bool) -> None:
    """The only allowed outcomes: a table of true values (warned about when rows are lost), or InputError."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            table = _load_bytes(data)
        except InputError:
            return
    assert isinstance(table, pd.DataFrame)
    # a reference topic whose channel record was lost drops out; the measured ones cannot
    assert set(table.columns) <= set(truth.columns) and {"front_kpa", "central_kpa", "back_kpa"} <= set(table.columns)
    # every value read is a true one (chunk CRCs guard the payloads); lost ones are NaN
    assert set(table["t_ns"]) <= set(truth["t_ns"])
    columns = table.columns.drop(["t_s", "t_ns"])
    expected = truth.set_index("t_ns").loc[table["t_ns"], columns].to_numpy()
    got = table[columns].to_numpy()
    read = ~np.isnan(got)
    assert np.array_equal(got[read], expected[read])
    if must_warn_on_loss and read.sum() < truth.drop(columns=["t_s", "t_ns"]).size:
        assert caught, "samples lost without a warning"


@settings(max_examples=50, deadline=None)
@given(which=st.integers(0, 1), cut=st.floats(0, 1, exclude_max=True))
def test_fuzz_truncation(which, cut):
    data = _small_log()[which]
    _check_damaged_outcome(data[: int(cut * len(data))], _small_log()[2], must_warn_on_loss=True)


@settings(max_examples=50, deadline=None)
@given(which=st.integers(0, 1), flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)), min_size=1, max_size=3))
@pytest.mark.slow
def test_fuzz_byte_flips(which, flips):
    data = bytearray(_small_log()[which])
    for where, xor in flips:
        data[int(where * len(data))] ^= xor
    _check_damaged_outcome(bytes(data), _small_log()[2], must_warn_on_loss=len(flips) == 1)


# ------------------------------------------------------------------ plots and CLI


def test_plot_pressures_draws_reference_dashed_and_measured_solid():
    log = _gait_log(100)
    figure = plot_pressures(log)
    axes = figure.axes
    assert [a.get_ylabel() for a in axes] == ["front (kPa)", "central (kPa)", "back (kPa)"]
    for axis, name in zip(axes, ("front", "central", "back")):
        styles = {line.get_label(): line for line in axis.get_lines()}
        assert styles["reference"].get_linestyle() == "--" and styles["measured"].get_linestyle() == "-"
        assert styles["measured"].get_ydata().tolist() == log[f"{name}_kpa"].tolist()


def test_cli_mcap_info_json_matches_metadata(realdata, capsys):
    folder = realdata / "rosbag2-mcap" / "talker"
    assert main(["mcap", "info", str(folder / "talker.mcap"), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    meta = _metadata(folder)
    assert {c["topic"]: c["messages"] for c in shown["channels"]} == {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert shown["start_ns"] == meta["starting_time"]["nanoseconds_since_epoch"]
    assert shown["end_ns"] == shown["start_ns"] + meta["duration"]["nanoseconds"]
    assert set(shown) == {"channels", "start_ns", "end_ns"}
    assert set(shown["channels"][0]) == {"topic", "schema", "encoding", "messages"}
    assert main(["mcap", "info", str(realdata / "rosbag2-mcap" / "multiple_files")]) == 0
    table = capsys.readouterr().out
    assert "3 files" in table and "/chatter" in table and "3177" in table


def test_cli_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "x.mcap").write_bytes(b"PK\x03\x04 zip, not mcap")
    assert main(["mcap", "info", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("wormtrack: error:") and "not an MCAP file" in err and len(err.strip().splitlines()) == 1
    assert main(["pressures", str(tmp_path / "x.mcap"), "--topics", "front", "--out", str(tmp_path)]) == 2
    assert "is not NAME=TOPIC" in capsys.readouterr().err


def test_cli_pressures_writes_plot_and_table(tmp_path, capsys):
    log = _gait_log(120)
    path = save_pressure_log(tmp_path / "log.mcap", log)
    out = tmp_path / "out"
    assert main(["pressures", str(path), "--out", str(out)]) == 0
    assert (out / "pressures.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = pd.read_csv(out / "pressures.csv")
    np.testing.assert_allclose(table["central_ref_kpa"], log["central_ref_kpa"], rtol=1e-8)
    np.testing.assert_allclose(table["back_kpa"], log["back_kpa"], rtol=1e-8, atol=1e-12)


@pytest.mark.slow
def test_cli_pressures_without_references_warns(tmp_path, capsys):
    log = _gait_log(30).drop(columns=["front_ref_kpa", "central_ref_kpa", "back_ref_kpa"])
    topics = {"front": "/a", "central": "/b", "back": "/c"}
    path = save_pressure_log(tmp_path / "log.mcap", log, topics=topics)
    # the dispatcher prints warnings itself (its showwarning), so let them through the error filter
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        code = main(["pressures", str(path), "--topics", "front=/a,central=/b,back=/c", "--out", str(tmp_path / "o")])
    assert code == 0
    assert "wormtrack: warning:" in capsys.readouterr().err
    with pytest.warns(UserWarning, match="no reference pressures logged; plotting measured pressures only"):
        export_pressures(path, tmp_path / "o2", topics=topics)
    assert list(pd.read_csv(tmp_path / "o" / "pressures.csv").columns) == ["t_s", "front_kpa", "central_kpa", "back_kpa", "t_ns"]


def test_damage_that_leaves_nothing_is_an_error_and_a_lost_chunk_stays_a_gap(tmp_path):
    """Flipped bytes that destroy every message: an error, not an empty table. A chunk
    lost in the middle: a gap of NaN in the table, not a line interpolated across."""
    t = np.arange(0, 20, 0.01)
    pressures = pd.DataFrame({"t_s": t, "front_kpa": 10 + np.sin(t), "central_kpa": 20 + np.cos(t), "back_kpa": 5 + 0 * t})
    path = save_pressure_log(tmp_path / "log.mcap", pressures, chunk_bytes=16 * 1024)
    data = bytearray(path.read_bytes())
    wrecked = bytearray(data)
    for i in np.random.default_rng(1).integers(8, len(wrecked) - 8, 500):
        wrecked[i] ^= 0xFF
    (tmp_path / "wrecked.mcap").write_bytes(wrecked)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the damage warning, when some topic survives
        with pytest.raises(InputError, match="damaged"):
            load_pressure_log(tmp_path / "wrecked.mcap")

    # Damage one chunk in the middle: its CRC fails and it is skipped.
    with open(path, "rb") as handle:
        chunks = sorted(make_reader(handle).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    middle = chunks[len(chunks) // 2]
    hurt = bytearray(data)
    spot = middle.chunk_start_offset + middle.chunk_length - 64
    hurt[spot] ^= 0xFF
    (tmp_path / "hurt.mcap").write_bytes(hurt)
    with pytest.warns(UserWarning) as caught:
        log = load_pressure_log(tmp_path / "hurt.mcap")
    assert any("left empty, not interpolated" in str(w.message) for w in caught)
    (start, end), = log.attrs["gaps_s"]
    lost_s = (middle.message_end_time - middle.message_start_time) / 1e9
    assert end - start == pytest.approx(lost_s + 0.02, abs=0.021)
    inside = log[(log.t_s > start) & (log.t_s < end)]
    assert len(inside) == 1 and inside[["front_kpa", "central_kpa", "back_kpa"]].isna().all(axis=None)
    # Each actuator's own samples end and resume within a sample step of the gap's edges.
    outside = log[(log.t_s < start - 0.015) | (log.t_s > end + 0.015)]
    assert outside[["front_kpa", "central_kpa", "back_kpa"]].notna().all(axis=None)


def test_named_topics_need_only_those_actuators(tmp_path):
    """A rig that logs (or a user who asks for) only the front anchor gets that one."""
    t = np.arange(0, 2, 0.01)
    pressures = pd.DataFrame({"t_s": t, "front_kpa": 10 + t, "central_kpa": 20 + t, "back_kpa": 5 + t})
    path = save_pressure_log(tmp_path / "log.mcap", pressures, topics={"front": "/rig/front", "central": "/rig/c", "back": "/rig/b"})
    log = load_pressure_log(path, topics={"front": "/rig/front"})
    assert [c for c in log.columns if c.endswith("_kpa")] == ["front_kpa"]
    np.testing.assert_allclose(log["front_kpa"], 10 + t)
    figure = plot_pressures(log)
    assert len(figure.axes) == 1
    with pytest.raises(InputError, match="no topic /nope"):
        load_pressure_log(path, topics={"back": "/rig/b", "front": "/nope"})
    with pytest.raises(InputError, match="no topic /wormtrack/pressure/front"):
        load_pressure_log(path)  # the defaults: all three measured topics are expected
