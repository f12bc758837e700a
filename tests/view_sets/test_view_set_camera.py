"""nodes.view_set_camera on its own: resets and moves answered with the nearest test view's image and pose (the
request's stamp), a request it cannot execute refused on avr/sim/status, the simulator's settings announced; the
CameraInfo of each image (the scenario's camera, a manifest's intrinsics); the installed executable in a process
of its own waits for the image readers before an episode's first image, and a planner completes episodes."""
from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from view_set_support import EXAMPLE, write_coil_folder

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.assembly import simulator_settings
from avr_nodes.core.camera_input import Intrinsics
from avr_nodes.core.scenario import Scenario
from avr_nodes.core.view_sets import image_rule
from avr_nodes.core.view_sets.reader import model_intrinsics
from avr_nodes.nodes.consistency import SIMULATOR
from avr_nodes.nodes.view_set_camera import ViewSetCameraNode
from support.ros import spin_until


def test_the_camera_answers_with_recorded_views_and_refuses_what_it_cannot_do(ros_context, tmp_path):
    from rclpy.node import Node

    folder = write_coil_folder(tmp_path / "coil", n_classes=2, step=5.0, size=32)
    scenario = Scenario.load(EXAMPLE).replace(view_set=str(folder), motion_sigma_deg=0.0)
    camera = ViewSetCameraNode(scenario, context=ros_context)
    probe = Node("probe", context=ros_context)
    got: dict[str, list] = {"image": [], "pose": [], "status": [], "info": [], "camera": []}
    subs = [topics.create_subscription(probe, topics.IMAGE, lambda m: got["image"].append(m)),
            topics.create_subscription(probe, topics.IMAGE_INFO, lambda m: got["camera"].append(m)),
            topics.create_subscription(probe, topics.CAMERA_POSE, lambda m: got["pose"].append(m)),
            topics.create_subscription(probe, topics.SIM_STATUS, lambda m: got["status"].append(m)),
            topics.create_subscription(probe, topics.NODE_INFO, lambda m: got["info"].append(m))]
    reset, move = topics.create_publisher(probe, topics.SIM_RESET), topics.create_publisher(probe, topics.MOVE)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(camera)
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: bool(got["info"]) and reset.get_subscription_count() > 0)
        info = cv.NodeInfo.from_msg(got["info"][0])
        assert info.role == SIMULATOR and info.node == "simulator" and info.scenario == ""
        assert all(info.settings[k] == v for k, v in simulator_settings(scenario).items())
        stamp = time.time_ns()
        reset.publish(cv.ResetRequest("obj2", np.array([41.0]), 5, cv.make_header(stamp)).to_msg())
        assert spin_until(ex, lambda: got["image"] and got["pose"])
        image = cv.msg_to_image(got["image"][0])
        assert image.shape == (32, 32) and image.dtype == np.uint8
        # the nearest test view (5, 15, ..., 355), published at the scenario's radius
        assert cv.pose_msg_to_viewpoint(got["pose"][0], 1)[0] == pytest.approx(45.0, abs=1e-9)
        assert got["pose"][0].header.stamp == got["image"][0].header.stamp == cv.make_header(stamp).stamp
        # no intrinsics in a COIL folder: the scenario's camera, described as avr_sim describes its own
        assert spin_until(ex, lambda: got["camera"])
        info_msg = got["camera"][0]
        assert info_msg.header.stamp == got["image"][0].header.stamp
        assert info_msg.header.frame_id == got["image"][0].header.frame_id == frames.CAMERA_OPTICAL
        assert cv.msg_to_camera_info(info_msg) == cv.PinholeCamera.from_fov(32, 32, 30.0)
        move.publish(cv.move_to_msg(np.array([20.0]), cv.make_header(stamp + 1)))
        assert spin_until(ex, lambda: len(got["pose"]) == 2)
        assert cv.pose_msg_to_viewpoint(got["pose"][1], 1)[0] == 65.0  # 41 + 20 = 61: the view at 65
        reset.publish(cv.ResetRequest("obj9", np.array([0.0]), 5, cv.make_header(stamp + 2)).to_msg())
        assert spin_until(ex, lambda: any("unknown object 'obj9'" in m.data for m in got["status"]))
        assert camera.requests_done == 2 and camera.requests_refused == 1 and len(got["image"]) == 2
    finally:
        for s in subs:
            probe.destroy_subscription(s)
        ex.shutdown()
        probe.destroy_node()
        camera.destroy_node()


def test_the_camera_info_carries_a_manifests_intrinsics_through_the_crop(ros_context, tmp_path):
    """Views with intrinsics: the CameraInfo of the image sent is theirs carried through the crop
    to the scenario's field of view and the resize (core.view_sets.reader.model_intrinsics), not
    the scenario's."""
    from rclpy.node import Node

    folder = write_coil_folder(tmp_path / "photos", n_classes=1, step=5.0, size=32)
    rows = ["file,class,azimuth,fx,fy,cx,cy"]
    rows += [f"{f.name},mug,{f.stem.split('__')[1]},40,44,15.5,15.5"
             for f in sorted(folder.glob("*.png"))]
    (folder / "manifest.csv").write_text("\n".join(rows) + "\n")
    scenario = Scenario.load(EXAMPLE).replace(view_set=str(folder), motion_sigma_deg=0.0)
    camera = ViewSetCameraNode(scenario, context=ros_context)
    probe = Node("probe", context=ros_context)
    got: list = []
    sub = topics.create_subscription(probe, topics.IMAGE_INFO, got.append)
    reset = topics.create_publisher(probe, topics.SIM_RESET)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(camera)
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: reset.get_subscription_count() > 0
                          and camera.pub_camera_info.get_subscription_count() > 0)
        reset.publish(cv.ResetRequest("mug", np.array([12.0]), 1, cv.make_header(77)).to_msg())
        assert spin_until(ex, lambda: got)
        sent = cv.msg_to_camera_info(got[0])
        given = Intrinsics(32, 32, 40.0, 44.0, 15.5, 15.5)
        expected = model_intrinsics(given, image_rule(scenario))
        assert (sent.fx, sent.fy, sent.cx, sent.cy) == pytest.approx(expected)
        assert (sent.width, sent.height) == (32, 32) and sent.fx != sent.fy
        assert sent != cv.PinholeCamera.from_fov(32, 32, 30.0)
    finally:
        probe.destroy_subscription(sub)
        ex.shutdown()
        probe.destroy_node()
        camera.destroy_node()


def test_the_installed_camera_in_its_own_process_serves_a_planners_episodes(
        blocks_view_set, ros_context, tmp_path):
    """``view_set_camera`` (the installed executable, found like ``ros2 run``) in a process of its
    own, the rest of the graph here: it waits for this process's image readers before each
    episode's first image (no warning that it sent one unmatched), and the episodes reach
    decisions on recorded test views."""
    import subprocess

    from avr_nodes.assembly import Pipeline
    from avr_nodes.nodes import components
    from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes
    from support.nodes_harness import spinning
    from support.ros import installed

    scenario = Scenario.load(EXAMPLE).replace(view_set=str(blocks_view_set), n_noisy=4, t_max=3,
                                              policy="random")
    scenario_file = scenario.save(tmp_path / "photos.yaml")
    pipe = Pipeline(Scenario.load(scenario_file), cache_dir=tmp_path / "cache", progress=False)
    parts = components.from_pipeline(pipe)
    env, exe = installed("avr_nodes", "view_set_camera")
    args = [str(exe), "--ros-args", "-p", f"scenario:={scenario_file}", "--log-level", "warn"]
    cam = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           text=True)
    try:
        nodes = make_graph_nodes(parts, ros_context, "random", with_simulator=False)
        planner = PlannerNode(parts, context=ros_context)
        with spinning(ros_context, [*nodes, planner]):
            planner.wait_for_graph(timeout=60.0)
            results = [planner.run_episode(e, 11 + e) for e in range(2)]
        for res in results:
            assert res.decision is not None and res.decision.views == len(res.steps) >= 1
            # every image a test view (5, 15, ..., 355)
            assert all(s.true_pose is not None and s.true_pose[0] % 10.0 == 5.0 for s in res.steps)
    finally:
        cam.terminate()
        try:
            _, err = cam.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            cam.kill()
            _, err = cam.communicate()
    assert "Traceback" not in err, err
    assert "readers the planner counts are matched" not in err, err
