"""The simulator node in-process on its own rclpy.Context: reset/move protocol, stamps, errors, parameters."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pybullet")
rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from avr_interfaces import conversions as cv  # noqa: E402
from avr_interfaces import frames, topics  # noqa: E402
from avr_sim.sim_node import ParameterError, SimulatorNode  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.sim]


class Client:
    """The planner's side: publishes resets/moves and collects the simulator's answers by stamp."""

    def __init__(self, ctx):
        self.node = rclpy.create_node("sim_test_client", context=ctx)
        self.pub_reset = topics.create_publisher(self.node, topics.SIM_RESET)
        self.pub_move = topics.create_publisher(self.node, topics.MOVE)
        self.images: dict[int, object] = {}
        self.poses: dict[int, object] = {}
        self.joints: dict[int, object] = {}
        self.travel: dict[int, cv.TravelReport] = {}
        self.status: list[cv.Status] = []
        self.subs = [
            topics.create_subscription(self.node, topics.IMAGE, lambda m: self.images.__setitem__(cv.stamp_of(m), m)),
            topics.create_subscription(self.node, topics.CAMERA_POSE,
                                       lambda m: self.poses.__setitem__(cv.stamp_of(m), m)),
            topics.create_subscription(self.node, topics.JOINT_STATES,
                                       lambda m: self.joints.__setitem__(cv.stamp_of(m), m)),
            topics.create_subscription(self.node, topics.SIM_STATUS,
                                       lambda m: self.status.append(cv.Status.from_msg(m))),
            topics.create_subscription(self.node, topics.TRAVEL, self._on_travel),
        ]

    def _on_travel(self, msg):
        t = cv.TravelReport.from_msg(msg)
        self.travel[cv.stamp_to_ns(t.header)] = t

    def errors(self):
        return [s for s in self.status if s.level == "error"]


@pytest.fixture
def graph(ros_context, spin, tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    made = []

    def make(**params):
        node = SimulatorNode(context=ros_context,
                             parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        client = Client(ros_context)
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        ex.add_node(client.node)
        made.append((ex, node, client))
        assert spin(ex, lambda: node.count_subscribers(topics.IMAGE.name) > 0
                    and client.node.count_subscribers(topics.SIM_RESET.name) > 0, timeout=10.0)
        return ex, node, client

    yield make
    for ex, node, client in made:
        ex.shutdown()
        node.destroy_node()
        client.node.destroy_node()


def _reset(client, stamp, obj, pose, seed=None):
    client.pub_reset.publish(cv.ResetRequest(obj, np.asarray(pose, float), seed,
                                             cv.make_header(stamp, frames.OBJECT)).to_msg())


def test_reset_and_moves_are_answered_with_their_stamps(graph, spin):
    ex, node, client = graph(dims=2, object_set="cups", motion_sigma_deg=[0.0], encoding="rgb8", width=32, height=32)
    _reset(client, 1000, "B2", [90.0, 30.0], seed=4)
    assert spin(ex, lambda: 1000 in client.images and 1000 in client.poses and 1000 in client.joints)
    img = cv.msg_to_image(client.images[1000])
    assert img.shape == (32, 32, 3) and client.images[1000].encoding == "rgb8"
    assert client.images[1000].header.frame_id == frames.CAMERA_OPTICAL
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(client.poses[1000], 2), [90.0, 30.0], atol=0.2)
    names, q = cv.msg_to_joint_state(client.joints[1000])
    assert names[0] == "panda_joint1" and q.shape == (10,)
    client.pub_move.publish(cv.move_to_msg([20.0, 10.0], cv.make_header(2000, frames.OBJECT)))
    assert spin(ex, lambda: 2000 in client.images and 2000 in client.poses)
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(client.poses[2000], 2), [110.0, 40.0], atol=0.2)
    # the image equals the simulator's own render of that state
    np.testing.assert_array_equal(cv.msg_to_image(client.images[2000]), node.sim.image())
    # the arm's travel comes with each capture: none for the reset, the joints' |delta q| for the move
    assert spin(ex, lambda: 1000 in client.travel and 2000 in client.travel and 2000 in client.joints)
    assert (client.travel[1000].joint_rad, client.travel[1000].duration_s) == (0.0, 0.0)
    (_, q0), (_, q1) = cv.msg_to_joint_state(client.joints[1000]), cv.msg_to_joint_state(client.joints[2000])
    turn = abs(float(np.arctan2(np.sin(q1[-1] - q0[-1]), np.cos(q1[-1] - q0[-1]))))
    assert client.travel[2000].joint_rad == pytest.approx(float(np.abs(q1[:7] - q0[:7]).sum()) + turn)
    assert client.travel[2000].joint_rad > 0.1 and client.travel[2000].duration_s > 0.0
    assert not client.errors()


def test_an_episodes_first_image_waits_for_the_readers_the_planner_counts(graph, spin):
    """A reset says how many avr/image readers its sender sees; the image goes out once they are matched, and after
    reader_wait_s with a warning when they never are (a reader that cannot match)."""
    import time

    ex, node, client = graph(dims=1, object_set="cups", width=16, height=16, reader_wait_s=0.4)
    matched = node.pub_image.get_subscription_count()
    for stamp, readers in ((10, matched), (20, matched + 3)):
        t0 = time.monotonic()
        client.pub_reset.publish(cv.ResetRequest("A1", np.array([0.0]), 1, cv.make_header(stamp, frames.OBJECT),
                                                 readers).to_msg())
        assert spin(ex, lambda s=stamp: s in client.images)
        waited = time.monotonic() - t0
        assert (waited < 0.4) if readers == matched else (waited >= 0.4), (readers, waited)


def test_a_move_leaving_the_band_is_executed_to_the_reflected_pose(graph, spin):
    """The core's one rule (PoseSpace.wrap): over the top and under the bottom of the band, never refused."""
    ex, node, client = graph(dims=2, object_set="cups", motion_sigma_deg=[0.0], width=16, height=16)
    _reset(client, 100, "A1", [45.0, 20.0], seed=1)
    assert spin(ex, lambda: 100 in client.poses)
    for stamp, move, want in ((200, [0.0, 80.0], [45.0, 60.0]),  # 100 -> 80 - 20
                              (300, [-60.0, -65.0], [345.0, 25.0])):  # -5 -> 10 + 15, azimuth wrapped
        client.pub_move.publish(cv.move_to_msg(move, cv.make_header(stamp, frames.OBJECT)))
        assert spin(ex, lambda s=stamp: s in client.images and s in client.poses)
        reached = cv.pose_msg_to_viewpoint(client.poses[stamp], 2)
        assert np.all(np.abs(node.sim.space.difference(reached, want)) < 0.2), (reached, want)
    assert not client.errors() and node.requests_refused == 0


def test_bad_requests_get_clear_errors_and_the_node_keeps_running(graph, spin):
    ex, node, client = graph(dims=2, motion_sigma_deg=[0.0, 0.0], width=16, height=16)
    _reset(client, 10, "A1", [0.0, 85.0])  # elevation out of band
    assert spin(ex, lambda: len(client.errors()) >= 1)
    assert "outside the allowed band" in client.errors()[-1].message
    assert cv.stamp_to_ns(client.errors()[-1].header) == 10
    _reset(client, 11, "Z9", [0.0, 30.0])  # unknown object
    assert spin(ex, lambda: len(client.errors()) >= 2)
    assert "unknown object 'Z9'" in client.errors()[-1].message and "A1" in client.errors()[-1].message
    from std_msgs.msg import String

    client.pub_reset.publish(String(data="{not json"))
    assert spin(ex, lambda: len(client.errors()) >= 3)
    assert "JSON" in client.errors()[-1].message
    client.pub_reset.publish(String(data=json.dumps({"object": "A1", "pose_deg": [1.0, 2.0, 3.0]})))
    assert spin(ex, lambda: len(client.errors()) >= 4)
    assert "pose_deg" in client.errors()[-1].message
    bad_move = cv.move_to_msg([0.0, 0.0], cv.make_header(12, frames.OBJECT))
    bad_move.vector.x = float("nan")
    client.pub_move.publish(bad_move)
    assert spin(ex, lambda: len(client.errors()) >= 5)
    assert "finite" in client.errors()[-1].message
    client.pub_move.publish(cv.move_to_msg([0.0, 1e4], cv.make_header(13, frames.OBJECT)))  # absurd: 10000 deg
    assert spin(ex, lambda: len(client.errors()) >= 6)
    assert "beyond" in client.errors()[-1].message
    assert not client.images and node.requests_refused == 6
    # still works, from the unchanged state
    _reset(client, 20, "A2", [45.0, 20.0])
    assert spin(ex, lambda: 20 in client.images)
    client.pub_move.publish(cv.move_to_msg([5.0, 5.0], cv.make_header(21, frames.OBJECT)))
    assert spin(ex, lambda: 21 in client.poses)
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(client.poses[21], 2), [50.0, 25.0], atol=0.2)


def test_same_seed_same_image_bytes_over_the_wire(graph, spin):
    ex, node, client = graph(dims=1, motion_sigma_deg=[3.0], image_noise_sigma=5.0, width=16, height=16)
    answers = []
    for base in (100, 200):
        _reset(client, base, "A1", [10.0], seed=7)
        client_stamp = base + 1
        assert spin(ex, lambda b=base: b in client.images)
        client.pub_move.publish(cv.move_to_msg([30.0], cv.make_header(client_stamp, frames.OBJECT)))
        assert spin(ex, lambda s=client_stamp: s in client.images and s in client.poses)
        answers.append((bytes(client.images[base].data), bytes(client.images[client_stamp].data),
                        cv.pose_msg_to_viewpoint(client.poses[client_stamp], 1)))
    assert answers[0][0] == answers[1][0] and answers[0][1] == answers[1][1]
    np.testing.assert_array_equal(answers[0][2], answers[1][2])


def test_parameters_are_declared_with_descriptions_and_checked(ros_context, tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    node = SimulatorNode(context=ros_context)
    try:
        for name in ("object_set", "object", "seed", "motion_sigma_deg", "image_noise_sigma", "width", "encoding"):
            d = node.describe_parameter(name)
            assert d.description and d.read_only, name
        assert node.sim.class_names == ("A1", "A2", "B1", "B2")
    finally:
        node.destroy_node()
    with pytest.raises(ParameterError, match="object_set"):
        SimulatorNode(context=ros_context, parameter_overrides=[Parameter("object_set", value="spoons")])
    with pytest.raises(ParameterError, match="width"):
        SimulatorNode(context=ros_context, parameter_overrides=[Parameter("width", value=4)])


def test_a_crashed_simulation_is_reported_and_restarted(graph, spin):
    import pybullet as p

    ex, node, client = graph(dims=1, width=16, height=16)
    p.disconnect(node.sim.client)  # the physics server goes away under the node
    client.pub_move.publish(cv.move_to_msg([10.0], cv.make_header(5, frames.OBJECT)))
    assert spin(ex, lambda: len(client.errors()) >= 1)
    assert "disconnected" in client.errors()[-1].message and "restarting" in client.errors()[-1].message
    _reset(client, 6, "B1", [100.0])
    assert spin(ex, lambda: 6 in client.images and 6 in client.poses)
    np.testing.assert_allclose(cv.pose_msg_to_viewpoint(client.poses[6], 1), [100.0], atol=0.2)
