"""Bag files without ROS: BagWriter writes rosbag2/MCAP bags that read back exactly; bad bags give clear errors."""
from __future__ import annotations

import shutil
from datetime import UTC, datetime
from pathlib import Path

import pytest
import yaml

from avr_nodes import bags as R

STRING = "std_msgs/msg/String"
IMAGE = "sensor_msgs/msg/Image"


def _string(text: str) -> bytes:
    ts = R.typestore()
    return ts.serialize_cdr(ts.types[STRING](data=text), STRING)


def _image(i: int, size: int = 8) -> bytes:
    ts = R.typestore()
    t = ts.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=7), frame_id="cam")
    import numpy as np

    data = np.full(size * size, i % 256, dtype=np.uint8)
    msg = t[IMAGE](header=header, height=size, width=size, encoding="mono8", is_bigendian=0, step=size, data=data)
    return ts.serialize_cdr(msg, IMAGE)


SPECS = [R.TopicSpec("/avr/image", IMAGE), R.TopicSpec("/avr/episode", STRING),
         R.TopicSpec("/avr/decision", STRING, durability="transient_local", depth=1)]


def _write_bag(path: Path, n_images: int = 30, flush_interval: float = 1.0) -> R.BagSummary:
    with R.BagWriter(path, SPECS, flush_interval=flush_interval, custom_data={"scenario": "start"}) as w:
        w.set_custom_data("scenario", "unit")  # settable while open (settings known after start); the last wins
        with pytest.raises(TypeError, match="strings"):
            w.set_custom_data("episodes", 3)  # type: ignore[arg-type]
        assert w.put("/avr/episode", 1_000, _string('{"episode": 0}'))
        for i in range(n_images):
            assert w.put("/avr/image", 2_000 + i, _image(i))
        assert w.put("/avr/decision", 9_000, _string('{"class": "a"}'))
    return w.close()


def test_written_bag_reads_back_exactly(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    summary = _write_bag(bag)
    assert summary.written == {"/avr/image": 30, "/avr/episode": 1, "/avr/decision": 1}
    assert summary.dropped == 0 and summary.error is None
    info = R.open_bag(bag, ["/avr/image", "/avr/decision"])
    assert info.storage == "mcap" and info.message_count == 32
    assert {k: (v.type_name, v.message_count) for k, v in info.topics.items()} == {
        "/avr/image": (IMAGE, 30), "/avr/episode": (STRING, 1), "/avr/decision": (STRING, 1)}
    assert info.custom_data == {"scenario": "unit"}
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag.mcap"]
    latched = next(t for t in meta["topics_with_message_count"] if t["topic_metadata"]["name"] == "/avr/decision")
    assert latched["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    msgs = list(R.read_messages(bag))
    assert [m.timestamp_ns for m in msgs] == sorted(m.timestamp_ns for m in msgs)
    images = [m.decode() for m in msgs if m.topic == "/avr/image"]
    assert [im.header.stamp.sec for im in images] == list(range(30))
    assert all(int(im.data[0]) == i for i, im in enumerate(images))
    assert [m.decode().data for m in msgs if m.topic == "/avr/decision"] == ['{"class": "a"}']
    assert R.message_counts(bag) == summary.written


def test_close_is_idempotent_and_late_messages_are_counted(tmp_path: Path) -> None:
    w = R.BagWriter(tmp_path / "b", SPECS)
    w.put("/avr/episode", 5, _string("x"))
    first = w.close()
    assert w.close() is first
    with pytest.raises(R.BagError, match="closed"):
        w.set_custom_data("late", "x")
    assert not w.put("/avr/episode", 6, _string("late"))
    assert w.dropped == 1
    assert R.message_counts(tmp_path / "b") == {"/avr/episode": 1}


def test_unknown_topic_and_full_queue_are_counted_as_dropped(tmp_path: Path) -> None:
    w = R.BagWriter(tmp_path / "b", SPECS, max_queue_bytes=100)
    assert not w.put("/avr/nope", 1, _string("x"))
    assert not w.put("/avr/image", 2, _image(0, size=32))  # 1 kB > 100 B queue
    summary = w.close()
    assert summary.dropped == 2 and summary.message_count == 0


def test_default_bag_path_is_utc_time_and_scenario(tmp_path: Path) -> None:
    when = datetime(2026, 12, 13, 23, 5, 7, 123456, tzinfo=UTC)
    p = R.default_bag_path(tmp_path, "cups world", now=when)
    assert p == tmp_path / "20261213T230507_123456Z_cups-world"
    p.mkdir()
    assert R.default_bag_path(tmp_path, "cups world", now=when) == tmp_path / "20261213T230507_123456Z_cups-world_2"
    assert R.default_bag_path("runs", "cups").parent == Path("runs")
    assert R.default_bag_path(tmp_path, "/etc/avr/my cups.yaml", now=when).name == "20261213T230507_123456Z_my-cups"
    with pytest.raises(ValueError, match="scenario"):
        R.default_bag_path(tmp_path, " ")


def test_existing_bag_path_is_refused(tmp_path: Path) -> None:
    _write_bag(tmp_path / "bag", n_images=1)
    with pytest.raises(R.BagError, match="cannot create bag .*bag"):
        R.BagWriter(tmp_path / "bag", SPECS)


def test_write_error_is_reported_and_what_was_written_stays_readable(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    w = R.BagWriter(bag, SPECS)
    real_write = w._writer.write
    calls = {"n": 0}

    def failing_write(conn, stamp, data):  # a disk that fills up after 10 messages
        calls["n"] += 1
        if calls["n"] > 10:
            raise OSError(28, "No space left on device")
        real_write(conn, stamp, data)

    w._writer.write = failing_write
    for i in range(25):
        w.put("/avr/image", 100 + i, _image(i))
    summary = w.close()
    assert summary.written == {"/avr/image": 10, "/avr/episode": 0, "/avr/decision": 0}
    assert summary.dropped == 15
    assert summary.error is not None
    assert "No space left on device" in summary.error and str(bag) in summary.error and "/avr/image" in summary.error
    stamps = [m.decode().header.stamp.sec for m in R.read_messages(bag)]
    assert stamps == list(range(10))


def test_missing_bag_and_missing_metadata(tmp_path: Path) -> None:
    with pytest.raises(R.BagError, match="does not exist"):
        R.open_bag(tmp_path / "nothing")
    bag = tmp_path / "bag"
    _write_bag(bag, n_images=3)
    (bag / "metadata.yaml").unlink()
    with pytest.raises(R.BagError, match=r"metadata\.yaml is missing") as e:
        list(R.read_messages(bag))
    assert str(bag) in str(e.value) and "bag.mcap" in str(e.value)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    with pytest.raises(R.BagError, match="cannot be opened") as e:
        R.open_bag(bag)
    assert "metadata.yaml" in str(e.value)


@pytest.mark.parametrize("keep", [0.5, 0.9, 0.02])
def test_truncated_bag_names_the_file(tmp_path: Path, keep: float) -> None:
    bag = tmp_path / "bag"
    _write_bag(bag)
    mcap = bag / "bag.mcap"
    size = mcap.stat().st_size
    with mcap.open("r+b") as f:
        f.truncate(int(size * keep))
    with pytest.raises(R.BagError, match="truncated or corrupt") as e:
        list(R.read_messages(bag))
    assert str(mcap) in str(e.value)


def test_corrupt_chunk_names_the_file(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_bag(bag)
    mcap = bag / "bag.mcap"
    data = bytearray(mcap.read_bytes())
    for i in range(400, 1200, 5):  # inside the first chunk (the summary at the end stays valid)
        data[i] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with pytest.raises(R.BagError, match="truncated or corrupt") as e:
        list(R.read_messages(bag))
    assert str(mcap) in str(e.value)


def test_metadata_count_mismatch_is_an_error(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_bag(bag)
    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if t["topic_metadata"]["name"] == "/avr/image":
            t["message_count"] = 31
    meta_path.write_text(yaml.safe_dump(meta))
    with pytest.raises(R.BagError, match="topic /avr/image has 30 messages but metadata.yaml says 31"):
        list(R.read_messages(bag))


def test_missing_or_empty_topic_names_bag_and_topic(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with R.BagWriter(bag, SPECS) as w:
        w.put("/avr/image", 1, _image(1))
    with pytest.raises(R.BagError) as e:
        R.open_bag(bag, ["/avr/image", "/avr/belief", "/avr/episode"])
    text = str(e.value)
    assert str(bag) in text and "/avr/belief missing" in text and "/avr/episode hold no message" in text
    with pytest.raises(R.BagError, match="/avr/belief"):
        next(R.read_messages(bag, required_topics=["/avr/belief"]))
    copy = tmp_path / "copy"
    shutil.copytree(bag, copy)
    assert R.message_counts(copy) == {"/avr/image": 1}


def test_sample_bag_reads_with_rosbags_and_mcap() -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    sample = Path(__file__).resolve().parents[2] / "bags" / "cups_sample"
    info = R.open_bag(sample, ["/avr/image", "/avr/belief", "/avr/decision"])
    counts = {name: t.message_count for name, t in info.topics.items() if t.message_count}
    assert R.message_counts(sample) == counts
    got: dict[str, int] = {}
    with next(sample.glob("*.mcap")).open("rb") as f:
        for schema, channel, _msg, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert schema.name == info.topics[channel.topic].type_name
            got[channel.topic] = got.get(channel.topic, 0) + 1
            if channel.topic == "/avr/image":
                assert (decoded.height, decoded.width, decoded.encoding) == (64, 64, "mono8")
    assert got == counts
