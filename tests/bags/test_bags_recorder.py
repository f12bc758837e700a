"""The Recorder node: every published message of the graph lands in a standard rosbag2/MCAP bag."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import uuid
from pathlib import Path

import pytest

from support.ros import other_domain_id, spin_until

pytestmark = pytest.mark.ros

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped, Vector3Stamped  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from avr_interfaces import topics as T  # noqa: E402
from avr_interfaces.conversions import make_header  # noqa: E402
from avr_nodes import bags as R  # noqa: E402
from avr_nodes.bags.recorder import Recorder  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _ns() -> str:
    return f"/bagtest_{uuid.uuid4().hex[:8]}"


def _sample(t: T.Topic, i: int):
    """A distinct message of topic t's type (i-th)."""
    stamp = {"sec": 100 + i, "nanosec": 17 * i}
    if t.msg_type is Image:
        m = Image(height=4, width=5, encoding="mono8", step=5, data=bytes((i + k) % 256 for k in range(20)))
    elif t.msg_type is Vector3Stamped:
        m = Vector3Stamped()
        m.vector.x, m.vector.y = 0.1 * i, -0.2 * i
    elif t.msg_type is PoseStamped:
        m = PoseStamped()
        m.pose.position.x, m.pose.orientation.w = 0.3 + i, 1.0
    elif t.msg_type is JointState:
        m = JointState(name=["j1", "j2"], position=[0.1 * i, 0.2])
    elif t.msg_type is CameraInfo:
        m = CameraInfo(width=5, height=4, distortion_model="plumb_bob", k=[10.0 + i, 0, 2, 0, 10, 1.5, 0, 0, 1])
    elif t.msg_type is PointCloud2:
        m = PointCloud2(height=1, width=1, point_step=4, row_step=4, is_dense=True, data=bytes([i % 256, 0, 0, 63]),
                        fields=[PointField(name="weight", offset=0, datatype=PointField.FLOAT32, count=1)])
    elif t.msg_type is Float32MultiArray:
        m = Float32MultiArray(data=[0.25, 0.75 - 0.01 * i])
        m.layout.dim = [MultiArrayDimension(label="class:a,b", size=2, stride=2)]
        return m
    elif t.msg_type is JointTrajectory:
        m = JointTrajectory(joint_names=["j1", "j2"],
                            points=[JointTrajectoryPoint(positions=[0.1 * i, 0.2], velocities=[0.0, 0.0])])
    elif t.msg_type is MarkerArray:
        return MarkerArray(markers=[Marker(header=make_header((100 + i) * 10**9 + 17 * i, t.frame_id), ns="avr", id=i)])
    else:
        return String(data=f'{{"topic": "{t.name}", "i": {i}}}')
    m.header.stamp.sec, m.header.stamp.nanosec = stamp["sec"], stamp["nanosec"]
    m.header.frame_id = t.frame_id
    return m


def _wait_matched(executor, pubs, timeout: float = 10.0) -> None:
    assert spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in pubs), timeout=timeout), \
        "the recorder's subscriptions were not matched"


def test_recorded_run_reads_back_with_rosbags_and_mcap(ros_context, tmp_path: Path) -> None:
    ns = _ns()
    bag = tmp_path / "run"
    rec = Recorder(context=ros_context, bag_path=bag, namespace=ns, custom_data={"scenario": "test"})
    pub_node = rclpy.create_node("publisher", namespace=ns, context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    ex.add_node(pub_node)
    pubs = {t.name: T.create_publisher(pub_node, t) for t in T.TOPICS}
    _wait_matched(ex, pubs.values())
    # a different number of messages per topic (latched ones too: the recorder is matched, it gets each)
    counts = {t.name: 1 + (k % 4) for k, t in enumerate(T.TOPICS)}
    sent: dict[str, list] = {f"{ns}/{t.name}": [] for t in T.TOPICS}
    for i in range(max(counts.values())):
        for t in T.TOPICS:
            if i < counts[t.name]:
                msg = _sample(t, i)
                pubs[t.name].publish(msg)
                sent[f"{ns}/{t.name}"].append(msg)
    expected = {name: len(msgs) for name, msgs in sent.items()}
    assert spin_until(ex, lambda: rec.written == expected, timeout=15.0), (rec.written, expected)
    assert set(rec.topics) == set(expected)
    hashes = {name: pub_node.get_publishers_info_by_topic(name)[0].topic_type_hash for name in expected}
    summary = rec.close()
    assert rec.close() is summary
    assert summary.written == expected and summary.dropped == 0 and summary.error is None

    # rosbags: counts, types, type hashes (as rclpy computes them: what `ros2 bag play` checks), contents
    info = R.open_bag(bag, list(expected))
    types = {f"{ns}/{t.name}": t.type_name for t in T.TOPICS}
    assert {k: v.type_name for k, v in info.topics.items()} == types
    assert {k: v.message_count for k, v in info.topics.items()} == expected
    assert info.custom_data == {"scenario": "test"}
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        assert {c.topic: c.digest for c in reader.connections} == {k: str(v) for k, v in hashes.items()}
    got: dict[str, list] = {name: [] for name in expected}
    by_name = {f"{ns}/{t.name}": t for t in T.TOPICS}
    for m in R.read_messages(bag):
        got[m.topic].append(deserialize_message(m.data, by_name[m.topic].msg_type))
    assert got == sent

    # the mcap library with its ROS 2 decoder
    mcap_counts: dict[str, int] = {}
    with open(bag / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary_stats = reader.get_summary().statistics
        assert summary_stats.message_count == sum(expected.values())
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert schema.name == types[channel.topic] and channel.message_encoding == "cdr"
            mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
            if channel.topic.endswith("avr/image"):
                assert bytes(decoded.data) == bytes(sent[channel.topic][mcap_counts[channel.topic] - 1].data)
    assert mcap_counts == expected
    pub_node.destroy_node()
    rec.destroy_node()


def test_burst_of_2000_images_is_recorded_without_loss(ros_context, tmp_path: Path) -> None:
    ns = _ns()
    bag = tmp_path / "burst"
    rec = Recorder(context=ros_context, bag_path=bag, topics=[T.IMAGE], namespace=ns)
    pub_node = rclpy.create_node("camera", namespace=ns, context=ros_context)
    pub = T.create_publisher(pub_node, T.IMAGE)  # the graph's QoS (reliable, keep-last 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    _wait_matched(ex, [pub])
    n = 2000
    image = Image(height=128, width=128, encoding="mono8", step=128, data=bytes(128 * 128))

    def publish() -> None:  # as fast as the publisher can, while the executor spins in this thread
        for i in range(n):
            image.header.stamp.sec = i
            pub.publish(image)

    thread = threading.Thread(target=publish)
    thread.start()
    spin_until(ex, lambda: not thread.is_alive() and sum(rec.written.values()) >= n, timeout=40.0)
    thread.join()
    summary = rec.close()
    assert summary.written == {f"{ns}/avr/image": n}
    assert summary.dropped == 0
    stamps = [deserialize_message(m.data, Image).header.stamp.sec for m in R.read_messages(bag)]
    assert stamps == list(range(n))
    pub_node.destroy_node()
    rec.destroy_node()


def test_recording_off_writes_nothing(ros_context, tmp_path: Path) -> None:
    rec = Recorder(context=ros_context, bag_path=tmp_path / "off", enabled=False)
    assert rec.topics == () and rec.close() is None and rec.written == {}
    assert not (tmp_path / "off").exists()
    with pytest.raises(ValueError, match="bag_path is required"):
        Recorder(context=ros_context, bag_path=None, node_name="other")
    rec.destroy_node()


CHILD = textwrap.dedent("""
    import os, sys, time
    sys.path[:0] = {paths!r}
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from avr_nodes.bags.recorder import Recorder, install_signal_handlers
    install_signal_handlers()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from avr_interfaces import topics as T
    from sensor_msgs.msg import Image
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    rec = Recorder(context=ctx, bag_path=sys.argv[1], topics=[T.IMAGE, T.MOVE], namespace=sys.argv[2],
                   flush_interval=0.2)
    node = rclpy.create_node("loop", namespace=sys.argv[2], context=ctx)
    pub = T.create_publisher(node, T.IMAGE)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(node)
    while pub.get_subscription_count() < 1:
        ex.spin_once(timeout_sec=0.01)
    i = 0
    def tick():
        global i
        img = Image(height=8, width=8, encoding="mono8", step=8, data=bytes(64))
        img.header.stamp.sec = i
        pub.publish(img)
        i += 1
    node.create_timer(0.002, tick)
    reported = 0
    try:
        while ctx.ok():
            ex.spin_once(timeout_sec=0.05)
            n = sum(rec.written.values())
            if n >= reported + 20:
                reported = n
                print("written", n, rec.flushed, flush=True)
    finally:
        s = rec.close()
        print("closed", s.message_count, s.dropped, s.error, flush=True)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_leaves_a_complete_bag(tmp_path: Path, sig: int) -> None:
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(paths=[str(REPO / "avr_nodes"), str(REPO / "avr_interfaces")]))
    bag = tmp_path / "killed"
    env = dict(os.environ, ROS_DOMAIN_ID=str(other_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([sys.executable, str(script), str(bag), _ns()], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        last = 0
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("written"):
                last = int(line.split()[1])
                if last >= 100:
                    break
        assert last >= 100, proc.stderr.read() if proc.stderr else ""
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode in (0, 128 + sig, -sig, 1), err
    closed = [line for line in out.splitlines() if line.startswith("closed")]
    assert closed, f"the child did not close its bag:\n{out}\n{err}"
    n_closed = int(closed[0].split()[1])
    assert closed[0].split()[2:] == ["0", "None"]
    stamps = [deserialize_message(m.data, Image).header.stamp.sec
              for m in R.read_messages(bag, required_topics=[m for m in R.open_bag(bag).topics if "image" in m])]
    # every message up to the last one written, in order, none missing
    assert len(stamps) == n_closed >= last
    assert stamps == list(range(len(stamps)))


def test_a_killed_recording_is_recovered_up_to_the_last_flush(tmp_path: Path) -> None:
    """SIGKILL leaves no metadata.yaml and no MCAP summary: recover_bag rescues every flushed message."""
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(paths=[str(REPO / "avr_nodes"), str(REPO / "avr_interfaces")]))
    bag = tmp_path / "killed"
    env = dict(os.environ, ROS_DOMAIN_ID=str(other_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([sys.executable, str(script), str(bag), _ns()], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=env)
    flushed = 0
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("written"):
                flushed = int(line.split()[2])
                if flushed >= 60:
                    break
        proc.kill()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert flushed >= 60
    with pytest.raises(R.BagError, match="metadata.yaml is missing.*recover_bag"):
        R.open_bag(bag)
    summary = R.recover_bag(bag)
    assert summary.path == tmp_path / "killed_recovered" and summary.error is None
    stamps = [deserialize_message(m.data, Image).header.stamp.sec for m in R.read_messages(summary.path)]
    assert len(stamps) >= flushed
    assert stamps == list(range(len(stamps)))
    info = R.open_bag(summary.path)
    assert {t.type_name for t in info.topics.values()} == {"sensor_msgs/msg/Image", "geometry_msgs/msg/Vector3Stamped"}


def test_context_shutdown_closes_the_bag(ros_context_factory, tmp_path: Path) -> None:
    ctx = ros_context_factory()
    ns = _ns()
    rec = Recorder(context=ctx, bag_path=tmp_path / "b", topics=[T.DECISION], namespace=ns)
    node = rclpy.create_node("planner", namespace=ns, context=ctx)
    pub = T.create_publisher(node, T.DECISION)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    _wait_matched(ex, [pub])
    pub.publish(String(data='{"class": "A1"}'))
    assert spin_until(ex, lambda: sum(rec.written.values()) == 1)
    rclpy.shutdown(context=ctx)  # the recorder closes itself (on_shutdown), without deadlocking
    assert rec.closed
    assert R.message_counts(tmp_path / "b") == {f"{ns}/avr/decision": 1}


def test_close_records_the_message_published_just_before(ros_context, tmp_path: Path) -> None:
    """The planner publishes its decision and closes the recorder at once: the decision is in the bag."""
    ns = _ns()
    rec = Recorder(context=ros_context, bag_path=tmp_path / "b", topics=[T.DECISION, T.IMAGE], namespace=ns)
    node = rclpy.create_node("planner", namespace=ns, context=ros_context)
    pubs = [T.create_publisher(node, T.DECISION), T.create_publisher(node, T.IMAGE)]
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    _wait_matched(ex, pubs)
    for i in range(5):
        pubs[1].publish(_sample(T.IMAGE, i))
    pubs[0].publish(String(data='{"class": "A1"}'))
    summary = rec.close()  # nobody spins the executor: close takes what is waiting
    assert summary.written == {f"{ns}/avr/decision": 1, f"{ns}/avr/image": 5}


def test_a_write_error_stops_recording_and_keeps_the_bag(ros_context, tmp_path: Path) -> None:
    ns = _ns()
    bag = tmp_path / "b"
    rec = Recorder(context=ros_context, bag_path=bag, topics=[T.IMAGE], namespace=ns)
    writer = rec._writer._writer
    real, calls = writer.write, [0]

    def disk_full(conn, stamp, data):
        calls[0] += 1
        if calls[0] > 3:
            raise OSError(28, "No space left on device")
        real(conn, stamp, data)

    writer.write = disk_full
    node = rclpy.create_node("camera", namespace=ns, context=ros_context)
    pub = T.create_publisher(node, T.IMAGE)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    _wait_matched(ex, [pub])
    for i in range(6):
        pub.publish(_sample(T.IMAGE, i))
    assert spin_until(ex, lambda: rec.error is not None and rec.dropped == 3)
    assert "No space left on device" in rec.error and str(bag) in rec.error
    summary = rec.close()
    assert summary.written == {f"{ns}/avr/image": 3} and summary.dropped == 3
    stamps = [deserialize_message(m.data, Image).header.stamp.sec for m in R.read_messages(bag)]
    assert stamps == [100, 101, 102]


def test_standalone_recorder_records_a_latched_decision(ros_context, tmp_path: Path) -> None:
    """``python -m avr_nodes.bags.recorder`` in another process gets the latched decision, closes on SIGINT."""
    ns = _ns()
    bag = tmp_path / "standalone"
    node = rclpy.create_node("planner", namespace=ns, context=ros_context)
    pub = T.create_publisher(node, T.DECISION)
    pub.publish(String(data='{"class": "A2"}'))  # before the recorder exists: transient local keeps it
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=os.pathsep.join([str(REPO / "avr_nodes"), str(REPO / "avr_interfaces")]))
    proc = subprocess.Popen([sys.executable, "-m", "avr_nodes.bags.recorder", "--output", str(bag),
                             "--namespace", ns, "--scenario", "cups"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().startswith("recording to"), proc.stderr.read() if proc.stderr else ""
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1, timeout=20.0)
        assert pub.wait_for_all_acked(Duration(seconds=10))  # the late joiner got the latched sample
        spin_until(ex, lambda: False, timeout=1.0)  # and its executor (spin_once every 0.1 s) takes it
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "1 messages, 0 dropped" in out, out + err
    info = R.open_bag(bag, [f"{ns}/avr/decision"])
    assert info.custom_data == {"scenario": "cups"} and len(info.topics) == len(T.TOPICS)
    assert [m.decode().data for m in R.read_messages(bag)] == ['{"class": "A2"}']
    node.destroy_node()


def test_run_recorder_names_the_bag_and_waits_for_publishers(ros_context, tmp_path: Path) -> None:
    import argparse

    from avr_nodes.bags.recorder import add_recording_arguments, run_recorder

    parser = argparse.ArgumentParser()
    add_recording_arguments(parser)
    args = parser.parse_args(["--runs-dir", str(tmp_path / "runs")])
    assert not args.no_record and parser.parse_args(["--no-record"]).no_record
    ns = _ns()
    rec = run_recorder(ros_context, "cups", args.runs_dir, namespace=ns)
    assert rec.bag_path.parent == tmp_path / "runs" and rec.bag_path.name.endswith("Z_cups")
    node = rclpy.create_node("sim", namespace=ns, context=ros_context)
    pubs = [T.create_publisher(node, T.IMAGE), T.create_publisher(node, T.DECISION)]
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(rec)
    assert spin_until(ex, lambda: node.count_subscribers(pubs[0].topic_name) >= 1)
    assert rec.wait_for_publishers(timeout=10.0)
    assert rec.unmatched() == {}
    summary = rec.close()
    assert R.open_bag(summary.path).custom_data == {"scenario": "cups"}
    off = run_recorder(ros_context, "cups", tmp_path / "runs2", enabled=False, node_name="off")
    assert off.close() is None and not (tmp_path / "runs2").exists()
    node.destroy_node()
