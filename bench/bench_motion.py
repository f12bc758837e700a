#!/usr/bin/env python3
"""Motion planning benchmark (core.collision, core.motion): the time to plan one move of the arm, on the Panda
(``panda_turntable``) and the KUKA iiwa without a turntable (``iiwa_fixed``), over random reachable moves: views
drawn around the camera's home view (azimuth +-45 degrees, elevation and radius in the configuration's reach),
each solved by the IK and collision-free, taken in turn; each arm with its configuration's planning scene and
motion settings (the seed the benchmark's).

Figures per arm (``<arm>`` = panda, iiwa): ``motion_plan_ms_straight_<arm>`` (median time of ``plan`` for the
moves whose straight joint path is free: the collision checks along it, toppra's timing and the final check of
every chord; goal < 100), ``motion_plan_ms_rrt_<arm>`` (median for the same moves with a 4-cm box where the tool
passes halfway: RRT-Connect, the shortcuts, the re-check and the timing), ``motion_rrt_solved_<arm>`` (share of
those planned within the configuration's budget), ``motion_check_ms_<arm>`` (median of one collision check of every pair),
``motion_path_check_ms_<arm>`` (median of the straight-path check of a free move) and
``motion_straight_free_<arm>`` (share of the random moves whose straight path is free);
``motion_plan_cpu_ms_straight_<arm>`` / ``_rrt_<arm>``: the same plans in process CPU time (informative when other
jobs load the machine). ``--quick``: 3 moves an arm instead of 20.

    .venv/bin/python bench/bench_motion.py [--quick]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for sub in ("avr_interfaces", "avr_nodes", "sim"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from avr_nodes.core.arm_config import load_arm_config  # noqa: E402
from avr_nodes.core.collision import CollisionChecker  # noqa: E402
from avr_nodes.core.kinematics import ArmKinematics, IKFailed, look_at, spherical_offset, viewpoint_of  # noqa: E402
from avr_nodes.core.motion import MotionPlanner, NoSafePath  # noqa: E402
from avr_nodes.core.planning_scene import Obstacle  # noqa: E402

ARMS = ("panda", "iiwa")
FIGURES = tuple(f"motion_{what}_{arm}" for arm in ARMS for what in (
    "plan_ms_straight", "plan_ms_rrt", "plan_cpu_ms_straight", "plan_cpu_ms_rrt", "rrt_solved", "check_ms",
    "path_check_ms", "straight_free"))

def _ms(times: list[float]) -> float:
    if not times:
        raise RuntimeError("no move to time: no reachable, collision-free views were found")
    return 1e3 * float(np.median(times))


def _views(k: ArmKinematics, checker: CollisionChecker, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """``n`` collision-free IK solutions of views around the home view (IK from the previous one)."""
    cfg = k.config
    az0, _, _ = viewpoint_of(k.camera_pose(k.home_q)[0], k.centre, 0.0)
    views, q_prev = [], k.home_q
    for _ in range(20 * n):
        if len(views) == n:
            break
        eye = k.centre + spherical_offset(az0 + rng.uniform(-45.0, 45.0), rng.uniform(*cfg.reach_elevation_deg),
                                          rng.uniform(*cfg.reach_radius))
        try:
            q = k.solve(eye, look_at(eye, k.centre), q_prev)
        except IKFailed:
            continue
        if checker.free(q):
            views.append(q)
            q_prev = q
    return views


def _tool_box(checker: CollisionChecker, k: ArmKinematics, qa: np.ndarray, qb: np.ndarray) -> Obstacle:
    """A 4-cm box where the tool link passes halfway from ``qa`` to ``qb`` (workcell frame)."""
    model = checker.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, (qa + qb) / 2)
    p = k.base_position + k.base_rotation @ data.oMf[model.getFrameId(k.config.tool_link)].translation
    return Obstacle("post", "box", (0.04, 0.04, 0.04), (float(p[0]), float(p[1]), float(p[2])))


def bench_arm(name: str, config: str, n_moves: int, seed: int) -> dict[str, float]:
    cfg = load_arm_config(config)
    k = ArmKinematics(cfg)
    checker = CollisionChecker(k, cfg.planning_scene)
    settings = dataclasses.replace(cfg.motion, seed=seed)
    planner = MotionPlanner(k, checker, settings)
    rng = np.random.default_rng(seed)
    views = _views(k, checker, rng, n_moves + 1)
    checks = []
    for q in views:
        t = time.perf_counter()
        checker.contacts(q)
        checks.append(time.perf_counter() - t)
    planner.plan(views[0], views[1])  # warm-up (first toppra and OMPL calls)
    straight, path_checks, rrt, solved, free_moves = [], [], [], [], 0
    straight_cpu: list[float] = []
    rrt_cpu: list[float] = []
    for qa, qb in zip(views[:-1], views[1:]):
        t = time.perf_counter()
        blocked = checker.path_contacts(qa, qb)
        path_time = time.perf_counter() - t
        if blocked:
            continue
        free_moves += 1
        path_checks.append(path_time)
        c, t = time.process_time(), time.perf_counter()
        plan = planner.plan(qa, qb)
        straight.append(time.perf_counter() - t)
        straight_cpu.append(time.process_time() - c)
        assert plan.method == "straight"
        scene = dataclasses.replace(cfg.planning_scene, obstacles=(*cfg.planning_scene.obstacles,
                                                                   _tool_box(checker, k, qa, qb)))
        around = CollisionChecker(k, scene)
        if around.contacts(qa) or around.contacts(qb) or not around.path_contacts(qa, qb):
            continue  # the box touches an end, or the tool passes it by: not a detour to plan
        rrt_planner = MotionPlanner(k, around, settings)
        c, t = time.process_time(), time.perf_counter()
        try:
            rrt_planner.plan(qa, qb)
            solved.append(1.0)
        except NoSafePath:
            solved.append(0.0)
        rrt.append(time.perf_counter() - t)
        rrt_cpu.append(time.process_time() - c)
    return {f"motion_plan_ms_straight_{name}": _ms(straight), f"motion_plan_ms_rrt_{name}": _ms(rrt),
            f"motion_plan_cpu_ms_straight_{name}": _ms(straight_cpu), f"motion_plan_cpu_ms_rrt_{name}": _ms(rrt_cpu),
            f"motion_rrt_solved_{name}": float(np.mean(solved)), f"motion_check_ms_{name}": _ms(checks),
            f"motion_path_check_ms_{name}": _ms(path_checks),
            f"motion_straight_free_{name}": free_moves / max(1, len(views) - 1)}


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    n_moves = 3 if quick else 20
    return {**bench_arm("panda", "panda_turntable", n_moves, seed), **bench_arm("iiwa", "iiwa_fixed", n_moves, seed)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 moves an arm instead of 20 (the CI smoke)")
    for key, value in run(ap.parse_args(argv).quick).items():
        print(f"{key:34s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
