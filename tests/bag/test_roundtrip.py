"""Write real serialized messages with BagWriter; read them back with BagReader, mcap, rosbags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from nbvs_ros.bag import (
    BagError,
    BagReader,
    BagWriter,
    deserialize,
    message_definition,
    qos_to_dict,
    signal_block_info,
    type_hash,
)
from nbvs_ros.graph import BLOCK_QOS

from . import SIGNAL_BLOCK, run_interop, sample_messages, write_sample_bag

ROSBAG2_KEYS = [
    "version",
    "storage_identifier",
    "duration",
    "starting_time",
    "message_count",
    "topics_with_message_count",
    "compression_format",
    "compression_mode",
    "relative_file_paths",
    "files",
    "custom_data",
    "ros_distro",
]
QOS_KEYS = [
    "history",
    "depth",
    "reliability",
    "durability",
    "deadline",
    "lifespan",
    "liveliness",
    "liveliness_lease_duration",
    "avoid_ros_namespace_conventions",
]


@pytest.fixture
def bag(tmp_path: Path) -> tuple[Path, list]:
    d = tmp_path / "session_bag"
    return d, write_sample_bag(d)


def _counts(written) -> dict[str, int]:
    out: dict[str, int] = {}
    for topic, *_ in written:
        out[topic] = out.get(topic, 0) + 1
    return out


def test_reader_returns_exactly_what_was_written(bag) -> None:
    d, written = bag
    r = BagReader(d)
    assert r.complete and not r.warnings
    assert r.counts == _counts(written)
    assert list(r.messages()) == written
    assert r.custom_data["session_id"] == "s-test"
    assert r.start_ns == min(w[2] for w in written)
    assert r.duration_ns == max(w[2] for w in written) - r.start_ns


def test_deserialized_messages_equal_the_originals(bag) -> None:
    d, _ = bag
    originals = sample_messages()
    got = list(BagReader(d).deserialized())
    assert len(got) == len(originals)
    for (topic, _t, msg), (otopic, _typ, _ot, orig) in zip(got, originals, strict=True):
        assert topic == otopic and msg == orig
        if hasattr(orig, "data") and not isinstance(orig.data, str):
            np.testing.assert_array_equal(np.frombuffer(msg.data), np.frombuffer(orig.data))


def test_signal_block_info_parses_cdr_like_rclpy(bag) -> None:
    d, _ = bag
    for _topic, typ, _t, data in BagReader(d).messages():
        if typ != SIGNAL_BLOCK:
            continue
        info, msg = signal_block_info(data), deserialize(typ, data)
        assert info == (
            msg.run_id,
            msg.signal,
            msg.unit,
            msg.surface,
            msg.first_sample_index,
            msg.record_start_index,
            msg.record_length,
            msg.sample_rate_hz,
            msg.block_index,
            msg.last,
            len(msg.data),
        )


def test_metadata_yaml_is_rosbag2_v9(bag) -> None:
    d, written = bag
    doc = yaml.safe_load((d / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert list(doc) == ["rosbag2_bagfile_information"]
    assert list(info) == ROSBAG2_KEYS
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["relative_file_paths"] == ["session_bag_0.mcap"]
    assert info["message_count"] == len(written)
    assert info["files"] == [
        {
            "path": "session_bag_0.mcap",
            "starting_time": info["starting_time"],
            "duration": info["duration"],
            "message_count": len(written),
        }
    ]
    assert all(isinstance(v, str) for v in info["custom_data"].values())
    assert info["custom_data"]["nbvs.state"] == "complete"
    counts = _counts(written)
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert list(tm) == [
            "name",
            "type",
            "serialization_format",
            "offered_qos_profiles",
            "type_description_hash",
        ]
        assert entry["message_count"] == counts[tm["name"]]
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == type_hash(tm["type"])
        (qos,) = tm["offered_qos_profiles"]
        assert list(qos) == QOS_KEYS
        assert isinstance(qos["history"], str) and isinstance(qos["reliability"], str)
        if tm["type"] == SIGNAL_BLOCK:
            assert qos == qos_to_dict(BLOCK_QOS.profile())
            assert qos["history"] == BLOCK_QOS.profile().history.name.lower()
    assert not (d / "session_bag_0.mcap.progress").exists()


def test_mcap_file_is_a_ros2_profile_mcap(bag) -> None:
    d, written = bag
    with (d / "session_bag_0.mcap").open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = list(reader.iter_metadata())
    assert header.profile == "ros2" and header.library.startswith("nbvs_ros")
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        assert schema.data.decode() == message_definition(schema.name)
    for chan in summary.channels.values():
        assert chan.message_encoding == "cdr"
        assert set(chan.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        qos = yaml.safe_load(chan.metadata["offered_qos_profiles"])
        assert isinstance(qos, list) and list(qos[0]) == QOS_KEYS
        assert chan.metadata["topic_type_hash"] == type_hash(summary.schemas[chan.schema_id].name)
    assert summary.statistics.message_count == len(written)
    (rosbag2,) = [m for m in meta if m.name == "rosbag2"]
    embedded = yaml.safe_load(rosbag2.metadata["serialized_metadata"])
    assert embedded["version"] == 9 and embedded["message_count"] == len(written)


def test_rosbags_in_a_clean_process_decodes_everything(bag) -> None:
    d, written = bag
    out = run_interop(d)
    meta = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = {
        e["topic_metadata"]["name"]: e["message_count"] for e in meta["topics_with_message_count"]
    }
    assert out["forbidden_loaded"] == []
    assert out["counts"] == expected == out["decoded"] == _counts(written)
    originals = sample_messages()
    for topic in ("/nbvs/force", "/nbvs/piezo/command"):
        blocks = [m for t, _typ, _ts, m in originals if t == topic]
        assert out["samples"][topic] == sum(len(b.data) for b in blocks)
        assert out["sums"][topic] == pytest.approx(sum(float(np.sum(b.data)) for b in blocks))
    assert out["runs"] == {"s-test-it01-soft": 11000, "s-test-it01-hard": 11000}
    assert out["samples"]["/nbvs/trajectory"] == 3000
    assert out["strings"] and "s-test" in out["strings"][0]
    assert out["hashes"]["/nbvs/force"] == type_hash(SIGNAL_BLOCK)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_roundtrip_and_interop(tmp_path: Path, compression: str) -> None:
    d = tmp_path / "c"
    written = write_sample_bag(d, compression=compression, chunk_size_bytes=16_000)
    r = BagReader(d)
    assert r.files[0].chunks > 3
    assert list(r.messages()) == written
    assert run_interop(d)["counts"] == _counts(written)


def test_metadata_is_written_on_open_and_marks_the_recording(tmp_path: Path) -> None:
    from nbvs_ros.bag import serialize
    from nbvs_ros.msgconv import make_block

    d = tmp_path / "live"
    w = BagWriter(d, flush_interval_s=100.0)
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"]["nbvs.state"] == "recording" and info["message_count"] == 0
    w.add_topic("/nbvs/force", SIGNAL_BLOCK)
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert [e["topic_metadata"]["name"] for e in info["topics_with_message_count"]] == [
        "/nbvs/force"
    ]
    blk = make_block(
        "r",
        "force",
        "N",
        np.zeros(10),
        first_sample_index=0,
        sample_rate_hz=1.0,
        block_index=0,
        last=True,
    )
    w.write("/nbvs/force", serialize(blk), 5)
    assert (d / "live_0.mcap.progress").read_text().strip() == '{"/nbvs/force":1}'
    w.flush()
    info = yaml.safe_load((d / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 1 and info["custom_data"]["nbvs.state"] == "recording"
    w.close()
    assert BagReader(d).complete


def test_writer_refuses_misuse_with_one_line_errors(tmp_path: Path) -> None:
    d = tmp_path / "w"
    with BagWriter(d) as w:
        with pytest.raises(BagError, match="was not added"):
            w.write("/nope", b"\x00\x01\x00\x00", 1)
        w.add_topic("/a", "std_msgs/msg/String")
        with pytest.raises(BagError, match="already added"):
            w.add_topic("/a", "nbvs_msgs/msg/Waveform")
        with pytest.raises(BagError, match="reserved"):
            w.set_custom_data("nbvs.state", "x")
        with pytest.raises(BagError, match="str to str"):
            w.set_custom_data("n", 3)  # type: ignore[arg-type]
    with pytest.raises(BagError, match="not empty") as info:
        BagWriter(d)
    assert "\n" not in str(info.value)
    with pytest.raises(BagError, match="closed"):
        w.write("/a", b"", 1)


def test_an_undecodable_result_message_does_not_block_reanalysis(tmp_path):
    """A PronySeries recorded with an older (shorter) definition cannot be decoded with the
    installed type: the session still loads and re-analyses, with a warning naming it."""
    from nbvs_ros.bag import BagWriter
    from nbvs_ros.bag.session import load_session, reanalyze
    from nbvs_ros.graph import LATCHED_QOS, Topics
    from tests.helpers.session_bag import write_session_bag

    bag = tmp_path / "old"
    write_session_bag(bag, "old1")
    extra = tmp_path / "extra"
    with BagWriter(extra) as w:  # a second file in the bag dir holding the stale message
        w.add_topic(Topics.PRONY, "nbvs_msgs/msg/PronySeries", [LATCHED_QOS.profile()])
        w.write(Topics.PRONY, b"\x00\x01\x00\x00" + b"\x07" * 5, 1_797_000_000_000_000_500)
    (bag / "old1_extra.mcap").write_bytes(next(extra.glob("*.mcap")).read_bytes())
    (bag / "metadata.yaml").unlink()  # read the MCAP files directly (both of them)
    loaded = load_session(bag)
    assert any(Topics.PRONY in w and "skipped" in w for w in loaded.warnings), loaded.warnings
    assert reanalyze(loaded).fit.order >= 1
