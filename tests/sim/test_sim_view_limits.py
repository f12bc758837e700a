"""The simulator with view limits: it keeps the episode's cell view in the limits as the core environment does, and
the simulator node publishes each capture's allowed moves, with its stamp, before its image (and nothing without limits)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")
rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from avr_interfaces import conversions as cv  # noqa: E402
from avr_interfaces import frames, topics  # noqa: E402
from avr_nodes.core.angles import wrap_signed  # noqa: E402
from avr_nodes.core.views import MoveSet, ViewLimits  # noqa: E402
from avr_sim.sim_node import SimulatorNode  # noqa: E402
from avr_sim.simulator import Simulator, simulator_arguments  # noqa: E402

pytestmark = pytest.mark.sim
SECTOR = ViewLimits(((300.0, 390.0),))  # 90 degrees through azimuth 0


def test_flat_node_settings_become_view_limits():
    assert simulator_arguments({"view_azimuth_sectors": [300.0, 390.0]}) == {"view_limits": SECTOR}
    assert simulator_arguments({"view_azimuth_sectors": [0.0, 360.0], "view_elevation_band": [0.0, 90.0]}) == {
        "view_limits": None}


def test_every_reached_view_stays_in_the_sector(tmp_path):
    with Simulator("cups", dims=1, motion_sigma_deg=3.0, view_limits=SECTOR, cache_dir=tmp_path / "cache") as sim:
        sim.reset(0, [200.0], seed=3)
        assert sim.true_pose[0] == pytest.approx(200.0, abs=1.0)  # the relative start pose is the one given
        rng = np.random.default_rng(0)
        for move in (45.0, 80.0, -170.0, None, None, None):
            allowed = sim.allowed_moves()
            assert isinstance(allowed, MoveSet)
            sim.move([move] if move is not None else allowed.sample(rng, 1)[0])
            cell = (sim.true_pose[0] + sim.yaw_offset_deg) % 360.0
            # in the sector up to the arm's IK tolerance (1 degree)
            assert SECTOR.contains(np.array([cell])).all() or min(
                abs(float(wrap_signed(cell - e))) for e in (300.0, 30.0)) < 1.0, cell
    with Simulator("cups", dims=1, cache_dir=tmp_path / "cache") as plain:
        plain.reset(0, [200.0], seed=3)
        assert plain.allowed_moves() is None and plain.yaw_offset_deg == 0.0


def _graph(ctx, **params):
    node = SimulatorNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    client = rclpy.create_node("views_test_client", context=ctx)
    order: list[tuple[str, int]] = []
    sets: dict[int, cv.AllowedMoves] = {}

    def on_allowed(m):
        a = cv.AllowedMoves.from_msg(m)
        sets[cv.stamp_to_ns(a.header)] = a
        order.append(("allowed", cv.stamp_to_ns(a.header)))

    subs = [topics.create_subscription(client, topics.ALLOWED_MOVES, on_allowed),
            topics.create_subscription(client, topics.IMAGE, lambda m: order.append(("image", cv.stamp_of(m))))]
    pubs = (topics.create_publisher(client, topics.SIM_RESET), topics.create_publisher(client, topics.MOVE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(client)
    return node, client, ex, pubs, order, sets, subs


def test_the_node_publishes_the_allowed_moves_before_each_image(ros_context, spin, tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    node, client, ex, (reset, move), order, sets, _ = _graph(ros_context, object_set="cups",
                                                             view_azimuth_sectors=[300.0, 390.0],
                                                             motion_sigma_deg=[1.0])
    published: list[str] = []  # the order the node publishes in (what DDS delivers across topics is not ordered)
    for name in ("pub_allowed", "pub_image"):
        pub = getattr(node, name)
        pub.publish = (lambda send, n: lambda msg: (published.append(n), send(msg)))(pub.publish, name)
    try:
        assert node.render_settings()["view_azimuth_sectors"] == [300.0, 390.0]
        assert spin(ex, lambda: node.count_subscribers(topics.IMAGE.name) > 0
                    and client.count_subscribers(topics.SIM_RESET.name) > 0, timeout=10.0)
        reset.publish(cv.ResetRequest("A1", np.array([120.0]), 5, cv.make_header(1000, frames.OBJECT)).to_msg())
        assert spin(ex, lambda: ("image", 1000) in order)
        for i, stamp in enumerate((1001, 1002)):
            first = MoveSet.from_dict(sets[stamp - 1].to_dict())
            step = first.sample(np.random.default_rng(i), 1)[0]
            move.publish(cv.move_to_msg(step, cv.make_header(stamp, frames.OBJECT)))
            assert spin(ex, lambda s=stamp: ("image", s) in order)
        assert published == ["pub_allowed", "pub_image"] * 3
        for stamp in (1000, 1001, 1002):
            span = MoveSet.from_dict(sets[stamp].to_dict()).azimuth_span_deg
            assert span == pytest.approx(90.0)
    finally:
        ex.shutdown()
        node.destroy_node()
        client.destroy_node()


def test_without_limits_nothing_is_published_or_announced(ros_context, spin, tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    node, client, ex, (reset, _), order, sets, _ = _graph(ros_context, object_set="cups")
    try:
        assert "view_azimuth_sectors" not in node.render_settings() and node.pub_allowed is None
        assert spin(ex, lambda: node.count_subscribers(topics.IMAGE.name) > 0
                    and client.count_subscribers(topics.SIM_RESET.name) > 0, timeout=10.0)
        reset.publish(cv.ResetRequest("A1", np.array([120.0]), 5, cv.make_header(1000, frames.OBJECT)).to_msg())
        assert spin(ex, lambda: ("image", 1000) in order)
        assert not sets
    finally:
        ex.shutdown()
        node.destroy_node()
        client.destroy_node()
