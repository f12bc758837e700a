"""``teach --scenario S [--set KEY=VALUE ...] --out BAG [--class NAME]``: record the model views of a scenario.

Drives the camera through the scenario's model grid through the graph (``avr/sim/reset`` with the object and the
grid pose; answered by ``avr/image`` and ``avr/camera_pose`` with the request's stamp) and records every capture
(image, reached camera pose, class label: the reset's ``object``) with the bag writer of ``avr_nodes.bags``. By
default the simulator node runs in this process; ``--external-driver`` drives whatever answers those topics on the
ROS domain (another process, a real rig's viewpoint driver).

``--out BAG`` is a directory of bag parts (``part-000``, ``part-001``, ...: rosbag2 MCAP bags). An interrupted
run resumes: the parts already there (a killed one is recovered first) are read and only the grid views still
missing are recorded, into a new part. ``--class NAME`` records one class (on a real rig: one bag per class, the
object changed by hand between runs, no prompt). ``build_model --from-bag BAG...`` turns the bags into the model.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import Image

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes import simulation
from avr_nodes.core import progress
from avr_nodes.core.model_build import grid_poses
from avr_nodes.core.params import CommandParser
from avr_nodes.core.scenario import Scenario, parse_set_items

from .captures import bag_parts, read_captures

__all__ = ["TeachNode", "done_views", "main", "missing_views", "next_command"]


class TeachNode(Node):
    """Requests one capture at a time (a reset to the class and the pose) and waits for its image and pose."""

    def __init__(self, context: Context, dims: int) -> None:
        super().__init__("teach", context=context)
        self.dims = dims
        self.pub_reset = topics.create_publisher(self, topics.SIM_RESET)
        self._cond = threading.Condition()
        self._images: dict[int, Image] = {}
        self._poses: dict[int, PoseStamped] = {}
        self._errors: list[str] = []
        self.subs = [topics.create_subscription(self, topics.IMAGE, self._on_image),
                     topics.create_subscription(self, topics.CAMERA_POSE, self._on_pose),
                     topics.create_subscription(self, topics.SIM_STATUS, self._on_status)]
        self._last = 0

    def _on_image(self, msg: Image) -> None:
        with self._cond:
            self._images[cv.stamp_to_ns(msg.header.stamp)] = msg
            self._cond.notify_all()

    def _on_pose(self, msg: PoseStamped) -> None:
        with self._cond:
            self._poses[cv.stamp_to_ns(msg.header.stamp)] = msg
            self._cond.notify_all()

    def _on_status(self, msg: object) -> None:
        status = cv.Status.from_msg(msg)  # type: ignore[arg-type]
        if status.level == "error":
            with self._cond:
                self._errors.append(status.message)
                self._cond.notify_all()

    def wait_for_driver(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.pub_reset.get_subscription_count() < 1 or self.count_publishers(topics.IMAGE.name) < 1:
            if time.monotonic() > deadline:
                raise TimeoutError(f"teach: no viewpoint driver answers '{topics.SIM_RESET.name}' within {timeout:g} s "
                                   "(start the simulator node or the arm's driver on this ROS_DOMAIN_ID)")
            time.sleep(0.05)

    def capture(self, class_name: str, pose: np.ndarray, seed: int, timeout: float) -> np.ndarray:
        """Put ``class_name`` at ``pose`` and wait for the capture; returns the reached viewpoint (degrees)."""
        stamp = max(time.time_ns(), self._last + 1)
        self._last = stamp
        header = cv.make_header(stamp, frames.OBJECT)
        self.pub_reset.publish(cv.ResetRequest(class_name, np.asarray(pose, float), seed, header).to_msg())
        deadline = time.monotonic() + timeout
        with self._cond:
            while stamp not in self._images or stamp not in self._poses:
                if self._errors:
                    raise RuntimeError(f"teach: the driver refused the capture of {class_name} at {list(pose)}: "
                                       f"{self._errors[-1]}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"teach: no image and camera pose for {class_name} at {list(pose)} within "
                                       f"{timeout:g} s")
                self._cond.wait(left)
            self._images.pop(stamp)
            return cv.pose_msg_to_viewpoint(self._poses.pop(stamp), self.dims)


def _cell(scenario: Scenario, poses: np.ndarray, pose: np.ndarray) -> int | None:
    """The grid point within half a grid step of ``pose`` (None: none)."""
    az_step = scenario.model_azimuth_step_deg
    d = np.abs((poses[:, 0] - pose[0] + 180.0) % 360.0 - 180.0) / az_step
    if scenario.dims == 2:
        d = np.maximum(d, np.abs(poses[:, 1] - pose[1]) / scenario.model_elevation_step_deg)
    i = int(np.argmin(d))
    return i if d[i] <= 0.5 else None


def done_views(out: Path, scenario: Scenario) -> set[tuple[str, int]]:
    """(class, grid index) of the captures already in the parts of ``out`` (a killed part is recovered first)."""
    from avr_nodes.bags.recovery import recover_bag

    poses = grid_poses(scenario.space, scenario.model_azimuths(), scenario.model_elevations())
    done: set[tuple[str, int]] = set()
    for part in bag_parts(out, recover=recover_bag):
        for c in read_captures(part, scenario.dims):
            i = _cell(scenario, poses, c.pose)
            if i is not None:
                done.add((c.class_name, i))
    return done


def missing_views(scenario: Scenario, classes: Sequence[str], done: set[tuple[str, int]]) -> list[tuple[str, int]]:
    poses = grid_poses(scenario.space, scenario.model_azimuths(), scenario.model_elevations())
    return [(c, i) for c in classes for i in range(len(poses)) if (c, i) not in done]


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    p = CommandParser(prog="teach", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--scenario", default="cups", help="scenario name or file (default cups)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario parameter")
    p.add_argument("--out", required=True, type=Path, help="the bag directory (parts part-NNN; resumed if present)")
    p.add_argument("--class", dest="class_name", help="record only this class (one bag per class on a real rig)")
    p.add_argument("--external-driver", action="store_true",
                   help="do not start the simulator: drive the node that answers avr/sim/reset (a real arm)")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for each capture (default 30)")
    p.add_argument("--max-views", type=int, default=None, help=argparse.SUPPRESS)  # tests: stop early (a kill)
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(list(argv))


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.parameter import Parameter

    from avr_nodes.assembly import object_set_class_names, simulator_settings
    from avr_nodes.bags.recorder import Recorder, install_signal_handlers
    from avr_nodes.nodes.common import ensure_local_discovery
    from avr_nodes.nodes.planner.bringup import GraphSpinner

    ns = _parse(sys.argv[1:] if argv is None else argv)
    if ns.no_progress:
        progress.hide()
    try:
        scenario = Scenario.load(ns.scenario).replace(**parse_set_items(ns.set))
        classes = object_set_class_names(scenario.object_set)
        if ns.class_name is not None and ns.class_name not in classes:
            raise ValueError(f"--class {ns.class_name!r} is not a class of object set {scenario.object_set!r} "
                             f"({', '.join(classes)})")
        todo = missing_views(scenario, [ns.class_name] if ns.class_name else classes, done_views(ns.out, scenario))
    except (OSError, TypeError, ValueError) as err:
        print(f"teach: {err}", file=sys.stderr)
        return 2
    poses = grid_poses(scenario.space, scenario.model_azimuths(), scenario.model_elevations())
    if not todo:
        print(f"teach: {ns.out} already holds every grid view ({len(poses)} per class); nothing to record")
        return 0
    if ns.max_views is not None:
        todo = todo[: ns.max_views]
    used = [int(q.name[5:8]) for q in ns.out.glob("part-[0-9][0-9][0-9]*")] if ns.out.is_dir() else []
    part = ns.out / f"part-{max(used, default=-1) + 1:03d}"
    print(f"teach: scenario {scenario.name}, {len(todo)} views to record into {part}", flush=True)
    ensure_local_discovery()
    install_signal_handlers()
    rclpy.init(args=["teach"])
    ctx = rclpy.get_default_context()
    nodes: list[Node] = []
    spinner = GraphSpinner(ctx)
    recorder = Recorder(context=ctx, bag_path=part, topics=(topics.SIM_RESET, topics.IMAGE, topics.CAMERA_POSE,
                                                               topics.JOINT_STATES),
                        custom_data={"scenario": scenario.name, "mode": "teach"})
    try:
        spinner.add(recorder)
        if not ns.external_driver:
            params = [Parameter(k, value=v) for k, v in simulator_settings(scenario).items()]
            nodes.append(simulation.simulator_node()(context=ctx, parameter_overrides=params))
        teacher = TeachNode(ctx, scenario.dims)
        nodes.append(teacher)
        for n in nodes:
            spinner.add(n)
        spinner.start()
        teacher.wait_for_driver(ns.timeout)
        recorder.wait_for_publishers()
        for cname, i in progress.bar(todo, desc="teach", unit="view"):
            teacher.capture(cname, poses[i], int(scenario.seed), ns.timeout)
    except (RuntimeError, TimeoutError) as err:
        print(f"teach: {err}; run teach again to resume", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("teach: interrupted; run teach again to resume", file=sys.stderr)
        return 130
    finally:
        summary = recorder.close()
        spinner.stop()
        for n in nodes:
            n.destroy_node()
        recorder.destroy_node()
        if rclpy.ok(context=ctx):
            rclpy.shutdown()
    print(f"bag: {part} ({getattr(summary, 'message_count', '?')} messages)")
    print(f"next: {next_command(ns.out, ns.scenario, ns.set)}")
    return 0


def next_command(out: Path, scenario: str, settings: Sequence[str]) -> str:
    """The ``build_model`` command that turns the bag ``out`` into a model of the same scenario: its name or file
    and every ``--set KEY=VALUE`` teach was given, quoted for a shell."""
    words = ["build_model", "--from-bag", str(out), "--scenario", scenario]
    for item in settings:
        words += ["--set", item]
    return " ".join(shlex.quote(w) for w in words) + " --out MODEL.npz"


if __name__ == "__main__":
    sys.exit(main())
