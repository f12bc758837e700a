"""The ``robot`` layout of the in-process graph: the simulation package's stand-in robot (standard interfaces
only) and the ``viewpoint_driver`` instead of the direct simulator node (docs/your-arm.md). The direct simulator stays
the planner's default (faster: no trajectory timing, no camera stream) for experiments and tests; ``make demo``
passes ``--layout robot``."""
from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from avr_interfaces import topics

from ... import simulation
from ...core.arm_config import ArmConfig, load_arm_config
from ...core.scenario import Scenario
from .. import components

if TYPE_CHECKING:
    from .coordinator import PlannerNode

#: the in-process layouts: 'simulator' (the simulation package's simulator node answers avr/move) or 'robot'
LAYOUTS = ("simulator", "robot")
#: who publishes the captures in the robot layout (the planner's per-step timeout names it)
ROBOT_PRODUCERS = {topics.IMAGE.name: "viewpoint_driver", topics.CAMERA_POSE.name: "viewpoint_driver"}


def check_layout(layout: str) -> str:
    """``layout`` if it is one of LAYOUTS; ValueError naming them otherwise."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}: use one of {LAYOUTS}")
    return layout


def use_layout(planner: PlannerNode, layout: str) -> None:
    """Tell ``planner`` the graph's layout: in the robot layout the viewpoint_driver publishes the captures, and no
    simulator node announces render settings (the stand-in robot is configured by bring-up)."""
    if check_layout(layout) == "robot":
        planner.producers.update(ROBOT_PRODUCERS)
        planner.graph_check.simulator = {}


#: the stand-in robot's execution speed in the in-process graph: trajectories run in a tenth of their timed duration
#: (the driver's timing, settling and camera checks are the same; a real arm takes the full duration)
SIM_TIME_SCALE = 0.1
#: the stand-in robot's joint noise in the in-process graph, rad: ~0.3 mm at the camera, the order of a Panda's
#: pose repeatability. The robot node's own default (0.002 rad, ~3 mm) moves the camera off the scenario's fixed
#: elevation by up to ~0.3 degrees, which a 1-D model does not represent: 12 of 16 cups episodes decided right
#: against 16 of 16 without it (docs/your-arm.md)
SIM_JOINT_NOISE_RAD = 0.0002


#: the scenario keys that limit the views (docs/views.md)
VIEW_LIMIT_KEYS = ("view_azimuth_sectors", "view_elevation_band")


def arm_view_overrides(arm_config: ArmConfig | str, scenario: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario keys that limit a run's views to what an arm without a turntable reaches (its ``reach:``
    block, ``ArmConfig.view_limits``): ``view_azimuth_sectors`` and, for a 2-D scenario, ``view_elevation_band``.
    With them the experience base is trained on moves the arm can make (its cache key holds the limits), as in
    an experiment with the same keys. Empty with a turntable (every view is reachable), and when the scenario
    file or the command line (``given``) already limits the views: the user's limits win."""
    arm = load_arm_config(arm_config) if isinstance(arm_config, str) else arm_config  # a name, a file, or loaded
    if arm.has_turntable or any(given.get(k) for k in VIEW_LIMIT_KEYS):
        return {}
    loaded = Scenario.load(scenario)
    if loaded.view_azimuth_sectors or loaded.view_elevation_band:
        return {}
    limits = arm.view_limits()
    out: dict[str, Any] = {}
    if limits.azimuth_deg:
        out["view_azimuth_sectors"] = [list(sector) for sector in limits.azimuth_deg]
    if loaded.dims == 2 and limits.elevation_deg is not None:
        out["view_elevation_band"] = list(limits.elevation_deg)
    return out


def robot_settings(parts: components.Components, **overrides: Any) -> dict[str, Any]:
    """The stand-in robot's settings for a scenario: its object set and background, and a camera that sees exactly
    the model's input (the scenario's width, height, field of view and encoding, default mono8: the driver passes
    its frames through unchanged, so a capture is the direct simulator's image up to the arm's pose), executing
    trajectories ``SIM_TIME_SCALE`` times their duration with joint noise ``SIM_JOINT_NOISE_RAD``; ``overrides`` win (e.g. a 320 x 240 rgb8 camera)."""
    sim = parts.simulator_settings
    keys = ("object_set", "width", "height", "fov_deg", "background", "image_noise_sigma")
    out: dict[str, Any] = {k: sim[k] for k in keys if k in sim}
    out.update(encoding=str(sim.get("encoding", "mono8")), time_scale=SIM_TIME_SCALE,
               joint_noise_sigma_rad=SIM_JOINT_NOISE_RAD)
    out.update(overrides)
    return out


def make_robot_nodes(parts: components.Components, context: Context, robot: dict[str, Any] | None = None,
                     driver: dict[str, Any] | None = None, arm_config: str | None = None) -> list[Node]:
    """[the stand-in robot, the viewpoint driver] for ``parts`` on ``context``; ``robot`` / ``driver`` are
    parameter values of each (the driver places objects: evaluation on the simulator); ``arm_config`` (a shipped
    name or a YAML path; None: the driver's and the robot's default) is given to both."""
    from ..viewpoint_driver import ViewpointDriverNode

    sim = parts.simulator_settings
    centre = float(simulation.object_set(str(sim.get("object_set", "cups"))).centre_height)
    arm = {} if arm_config is None else {"arm_config": str(arm_config)}
    drv = {"place_objects": True, "centre_height": centre, **arm, **(driver or {})}
    nodes: list[Node] = [simulation.robot_node()(robot_settings(parts, **{**arm, **(robot or {})}), context=context)]
    try:
        nodes.append(ViewpointDriverNode(dict(sim), context=context,
                                         parameter_overrides=[Parameter(k, value=v) for k, v in drv.items()]))
    except BaseException:
        nodes[0].destroy_node()
        raise
    return nodes
