"""Reliability of the simulation: unreachable and NaN pose requests, IK failure, pybullet disconnect.

The ROS-free ``Simulator`` raises ValueError (a request it refuses; nothing moves) or SimulatorError
(the physics client is gone); the ``simulator`` node turns both into an error on the latched
``avr/sim/status`` naming the request's stamp, counts the request in ``dropped`` and keeps running.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pybullet")

import pybullet as p  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from avr_interfaces import conversions as cv  # noqa: E402
from avr_interfaces import topics  # noqa: E402
from avr_sim.ik import IKError  # noqa: E402
from avr_sim.sim_node import SimulatorNode  # noqa: E402
from avr_sim.simulator import Simulator, SimulatorError  # noqa: E402
from support.reliability_harness import bench, dropped, header  # noqa: E402

pytestmark = pytest.mark.sim

SMALL = dict(width=16, height=16)


@pytest.fixture
def sim2d(tmp_path):
    s = Simulator("cups", dims=2, motion_sigma_deg=0.0, cache_dir=tmp_path, **SMALL)
    yield s
    s.close()


# --------------------------------------------------------------------------------------------- ROS-free simulator
def test_unreachable_requests_are_refused_and_nothing_moves(sim2d):
    sim2d.reset("A1", [30.0, 40.0])
    before = (sim2d.true_pose, sim2d.image())
    for start in ([30.0, 85.0], [30.0, 5.0]):
        with pytest.raises(ValueError, match=r"start_pose: elevation .* outside the allowed band \[10.0, 80.0\]"):
            sim2d.reset("A1", start)
    # a move whose target leaves the band is reflected into it (tests/sim/test_sim_moves.py); an absurd one is not
    with pytest.raises(ValueError, match=r"move \[0.0, 4500.0\] deg has a component beyond \+-360 deg"):
        sim2d.move([0.0, 4500.0])
    np.testing.assert_array_equal(sim2d.true_pose, before[0])
    np.testing.assert_array_equal(sim2d.image(), before[1])


@pytest.mark.parametrize("bad", [[float("nan"), 30.0], [10.0, float("inf")], [1.0, 2.0, 3.0], []])
def test_nan_and_malformed_poses_are_refused(sim2d, bad):
    sim2d.reset("A1", [30.0, 40.0])
    with pytest.raises(ValueError):
        sim2d.reset("A2", bad)
    with pytest.raises(ValueError):
        sim2d.move(bad)
    np.testing.assert_allclose(sim2d.true_pose, [30.0, 40.0], atol=0.2)
    assert sim2d.scene.stage.current == "A1"


def test_an_ik_failure_is_a_refusal_and_the_simulator_stays_usable(sim2d, monkeypatch):
    sim2d.reset("A1", [30.0, 40.0])
    reach = sim2d.scene.reach

    def fail(az, el):
        raise IKError(f"no joint solution for azimuth {az}, elevation {el}", np.zeros(3), np.eye(3))

    monkeypatch.setattr(sim2d.scene, "reach", fail)
    with pytest.raises(ValueError, match=r"viewpoint azimuth 50.00, elevation 40.00 deg is not reachable: no joint"):
        sim2d.move([20.0, 0.0])
    np.testing.assert_allclose(sim2d.true_pose, [30.0, 40.0], atol=0.2)  # the pose it reports did not change
    monkeypatch.setattr(sim2d.scene, "reach", reach)
    sim2d.move([20.0, 0.0])
    np.testing.assert_allclose(sim2d.true_pose, [50.0, 40.0], atol=0.2)


def test_a_disconnected_physics_client_raises_simulator_error(sim2d):
    sim2d.reset("A1", [30.0, 40.0])
    p.disconnect(sim2d.client)
    for call in (lambda: sim2d.move([5.0, 0.0]), lambda: sim2d.reset("A1", [0.0, 30.0]), sim2d.image,
                 sim2d.joint_state):
        with pytest.raises(SimulatorError, match="pybullet client is disconnected .*create a new Simulator"):
            call()
    sim2d.close()  # closing a dead client is fine


# --------------------------------------------------------------------------------------------- the node
@pytest.fixture
def node_bench(ros_context, tmp_path, monkeypatch):
    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path))
    params = dict(dims=2, motion_sigma_deg=[0.0], **SMALL)
    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    with bench(ros_context, node, (topics.SIM_RESET, topics.MOVE), (topics.IMAGE, topics.SIM_STATUS)) as b:
        yield b


def _reset_msg(stamp, obj="A1", pose=(30.0, 40.0), seed=None):
    return cv.ResetRequest(obj, np.asarray(pose, float), seed, header(stamp)).to_msg()


def _errors(b):
    return [s for s in b.probe.status() if s.level == "error"]


def _poses(b):
    return {cv.stamp_of(m): cv.pose_msg_to_viewpoint(m, 2) for m in b.probe.got[topics.CAMERA_POSE.name]}


@pytest.mark.ros
def test_the_node_refuses_nan_and_unreachable_requests_and_counts_them(node_bench):
    b, pr = node_bench, node_bench.probe
    pr.publish(topics.SIM_RESET, _reset_msg(1))
    assert b.spin_until(lambda: 1 in pr.stamps(topics.IMAGE))
    nan_reset = String(data=json.dumps({"header": cv.header_to_dict(header(2)), "object": "A1",
                                        "pose_deg": [float("nan"), 30.0]}))  # json writes NaN
    nan_move = cv.move_to_msg([0.0, 0.0], header(4))
    nan_move.vector.y = float("nan")
    bad = [(topics.SIM_RESET, nan_reset), (topics.SIM_RESET, _reset_msg(3, pose=(0.0, 89.0))), (topics.MOVE, nan_move),
           (topics.MOVE, cv.move_to_msg([0.0, -3600.0], header(5)))]  # the last one is absurd (10 turns)
    for i, (t, msg) in enumerate(bad):  # one at a time: avr/sim/status is latched, keep-last 1
        pr.publish(t, msg)
        assert b.spin_until(lambda n=i + 1: len(_errors(b)) == n)
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(6)))
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(6)))  # a duplicate
    assert b.spin_until(lambda: 6 in pr.stamps(topics.IMAGE) and 6 in _poses(b) and b.node.dropped["duplicate move"])
    errs = _errors(b)
    assert [cv.stamp_to_ns(e.header) for e in errs] == [0, 3, 4, 5]  # the NaN reset had no readable header
    assert "finite" in errs[0].message and "outside the allowed band" in errs[1].message
    assert "finite" in errs[2].message and "beyond" in errs[3].message
    assert sorted(pr.stamps(topics.IMAGE)) == [1, 6]
    np.testing.assert_allclose(_poses(b)[6], [40.0, 40.0], atol=0.2)  # from the unchanged state
    assert b.node.requests_refused == 4
    assert dict(b.node.dropped) == {"refused reset": 2, "refused move": 2, "duplicate move": 1}
    assert dropped(b.node) == 5


@pytest.mark.ros
def test_the_node_reports_an_ik_failure_and_goes_on(node_bench, monkeypatch):
    b, pr = node_bench, node_bench.probe
    pr.publish(topics.SIM_RESET, _reset_msg(1))
    assert b.spin_until(lambda: 1 in pr.stamps(topics.IMAGE))
    reach = b.node.sim.scene.reach
    calls = {"n": 0}

    def fail_once(az, el):
        calls["n"] += 1
        if calls["n"] == 1:
            raise IKError("joint limits", np.zeros(3), np.eye(3))
        return reach(az, el)

    monkeypatch.setattr(b.node.sim.scene, "reach", fail_once)
    pr.publish(topics.MOVE, cv.move_to_msg([15.0, 0.0], header(2)))
    pr.publish(topics.MOVE, cv.move_to_msg([15.0, 0.0], header(3)))
    assert b.spin_until(lambda: 3 in pr.stamps(topics.IMAGE) and 3 in _poses(b) and _errors(b))
    err = _errors(b)[0]
    assert cv.stamp_to_ns(err.header) == 2 and "not reachable" in err.message and err.extra["request"] == "move"
    assert 2 not in pr.stamps(topics.IMAGE)
    np.testing.assert_allclose(_poses(b)[3], [45.0, 40.0], atol=0.2)


@pytest.mark.ros
def test_after_a_pybullet_disconnect_the_node_restarts_and_answers_like_a_fresh_one(node_bench, tmp_path):
    b, pr = node_bench, node_bench.probe
    pr.publish(topics.SIM_RESET, _reset_msg(1, seed=5))
    assert b.spin_until(lambda: 1 in pr.stamps(topics.IMAGE))
    first = bytes(pr.got[topics.IMAGE.name][-1].data)
    p.disconnect(b.node.sim.client)  # the physics server dies under the node
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(2)))
    assert b.spin_until(lambda: _errors(b))
    assert "disconnected" in _errors(b)[0].message and "restarting" in _errors(b)[0].message
    pr.publish(topics.SIM_RESET, _reset_msg(3, seed=5))
    assert b.spin_until(lambda: 3 in pr.stamps(topics.IMAGE))
    assert bytes(pr.got[topics.IMAGE.name][-1].data) == first  # same request, same image as before the crash
    assert b.node.dropped["refused move"] == 1


@pytest.mark.ros
def test_refusals_are_logged_throttled(node_bench, capfd):
    """Twenty refused requests in a row: each is answered on avr/sim/status and counted; the log is throttled."""
    b, pr = node_bench, node_bench.probe
    for i in range(20):
        pr.publish(topics.SIM_RESET, _reset_msg(100 + i, obj="no_such_cup"))
        assert b.spin_until(lambda n=i + 1: len(_errors(b)) == n)
    assert b.node.dropped["refused reset"] == 20
    lines = [ln for ln in capfd.readouterr().err.splitlines() if "refused reset" in ln]
    assert 1 <= len(lines) < 20


@pytest.mark.ros
@pytest.mark.parametrize("where", ["move", "publish"])
def test_an_unforeseen_simulation_error_is_reported_and_the_node_restarts(node_bench, monkeypatch, where):
    """Any exception in the simulation (here a pybullet.error) is a refusal plus a restart, never a dead node."""
    b, pr = node_bench, node_bench.probe
    pr.publish(topics.SIM_RESET, _reset_msg(1))
    assert b.spin_until(lambda: 1 in pr.stamps(topics.IMAGE))

    def boom(*args, **kwargs):
        raise p.error("Not connected to physics server.")

    # 'publish': reading the reached pose back for the answer fails (the joint states are read only when someone
    # subscribes to them)
    target = b.node.sim if where == "move" else b.node.sim.scene
    monkeypatch.setattr(target, "move" if where == "move" else "relative_viewpoint", boom)
    pr.publish(topics.MOVE, cv.move_to_msg([10.0, 0.0], header(2)))
    assert b.spin_until(lambda: _errors(b))
    err = _errors(b)[0]
    assert cv.stamp_to_ns(err.header) == 2 and "error: Not connected to physics server." in err.message
    assert "restarting" in err.message and b.node.dropped["refused move"] == 1
    assert 2 not in pr.stamps(topics.IMAGE)
    pr.publish(topics.SIM_RESET, _reset_msg(3, pose=(100.0, 30.0)))  # the restarted simulation answers
    assert b.spin_until(lambda: 3 in pr.stamps(topics.IMAGE) and 3 in _poses(b))
    np.testing.assert_allclose(_poses(b)[3], [100.0, 30.0], atol=0.2)


@pytest.mark.ros
def test_a_scenario_file_is_a_valid_simulator_parameter_file(ros_context, tmp_path):
    """The scenario's keys the simulator shares (a scalar motion_sigma_deg, image_width/height) are taken; a
    value of the wrong type is refused naming the parameter."""
    import yaml

    from avr_nodes.core.scenario import Scenario
    from avr_sim.sim_node import ParameterError as SimParameterError

    scenario = Scenario.load("cups").replace(image_width=24, image_height=16, motion_sigma_deg=1.5)
    path = scenario.save(tmp_path / "tiny.yaml")
    node = SimulatorNode(context=ros_context, cli_args=["--ros-args", "--params-file", str(path), "-p",
                                                        f"cache_dir:={tmp_path / 'assets'}"])
    try:
        assert (node.sim.width, node.sim.height) == (24, 16)
        np.testing.assert_array_equal(node.sim.motion_sigma_deg, [1.5])
        assert node.sim.fixed_elevation == scenario.fixed_elevation_deg and node.sim.radius == scenario.radius
        assert (tmp_path / "assets").is_dir()  # the assets went to the cache_dir parameter
    finally:
        node.destroy_node()
    params = yaml.safe_load(path.read_text())
    params["/**"]["ros__parameters"]["dims"] = "two"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(params))
    with pytest.raises(SimParameterError, match=r"parameter 'dims' is invalid.*INTEGER.*must be one of 1, 2"):
        SimulatorNode(context=ros_context, cli_args=["--ros-args", "--params-file", str(bad)])
