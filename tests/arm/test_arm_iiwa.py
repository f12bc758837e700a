"""The shipped arm without a turntable (``iiwa_fixed``) and arm configurations without one: the configuration's
keys, its reachable views, the home configuration, IK within the limits and collision-free, the nearest allowed
view for a target outside them. ROS-free."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from avr_nodes.core.arm_config import ArmConfigError, arm_config_file, load_arm_config
from avr_nodes.core.collision import CollisionChecker
from avr_nodes.core.kinematics import ArmKinematics, NoSafeView, sphere_angle_deg
from avr_nodes.core.planning_scene import Obstacle
from avr_nodes.core.views import ViewLimits

pytest.importorskip("pybullet_data")


@pytest.fixture(scope="module")
def iiwa():
    kin = ArmKinematics(load_arm_config("iiwa_fixed"))
    return kin, CollisionChecker(kin, kin.config.planning_scene)


def _write(tmp_path: Path, raw: dict) -> Path:
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _raw(name: str = "iiwa_fixed") -> dict:
    return yaml.safe_load(arm_config_file(name).read_text())


def test_the_shipped_arm_without_a_turntable_commands_its_seven_joints_only():
    cfg = load_arm_config("iiwa_fixed")
    assert cfg.turntable_joint is None and not cfg.has_turntable
    assert cfg.joint_names == tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
    assert cfg.view_limits() == ViewLimits(((130.0, 230.0),), (10.0, 60.0))
    assert cfg.home_azimuth_deg == 180.0 and cfg.planning_scene.object_radius == 0.08
    assert cfg.motion.velocity_scale == cfg.velocity_scale == 0.1  # one knob: motion takes the timing's scale


def test_a_turntable_arm_keeps_its_joint_and_every_view():
    cfg = load_arm_config("panda_turntable")
    assert cfg.joint_names[-1] == "turntable_joint" and cfg.has_turntable
    assert cfg.view_limits().unrestricted


def test_its_home_configuration_is_free_inside_the_limits_at_the_home_view(iiwa):
    kin, checker = iiwa
    assert checker.contacts(kin.home_q) == []
    assert not kin.within_limits(kin.home_q)
    margin = np.minimum(kin.home_q - kin.lower, kin.upper - kin.home_q)
    assert margin.min() > 0.2  # a comfortable posture, no joint near a limit (ik.home_start_rad)
    az, el, r = kin.cell_view(kin.home_q)
    # the home view: azimuth 180, elevation 45, the middle of the reach band (0.35-0.40 m)
    assert abs(az - 180.0) < 0.05 and abs(el - 45.0) < 0.05 and abs(r - 0.375) < 1e-3


@pytest.mark.parametrize("az,el", [(130.0, 10.0), (150.0, 20.0), (180.0, 20.0), (205.0, 35.0), (230.0, 10.0),
                                   (130.0, 60.0), (230.0, 60.0), (160.0, 50.0)])
def test_views_across_its_sector_are_reachable_inside_the_limits_and_collision_free(iiwa, az, el):
    kin, checker = iiwa
    r = kin.reach(az, el, 0.4, 0.0, kin.home_q, checker.contacts)
    assert r.exact, r.note
    assert not r.has_turntable and r.positions.shape == (7,)
    assert not kin.within_limits(r.q) and checker.contacts(r.q) == []
    assert abs(sphere_angle_deg(r.reached[0], r.reached[1], az, el)) < 0.1 and abs(r.reached[2] - 0.4) < 0.005


def test_a_view_outside_its_sector_goes_to_the_nearest_allowed_one_and_says_why(iiwa):
    kin, checker = iiwa
    r = kin.reach(300.0, 20.0, 0.4, 0.0, kin.home_q, checker.contacts)
    assert not r.exact and "outside the arm's reachable views" in r.note and "(230.00, 20.00)" in r.note
    assert abs(r.reached[0] - 230.0) < 0.1 and abs(r.reached[1] - 20.0) < 0.1
    assert r.commanded == pytest.approx((230.0, 20.0, 0.4))
    r = kin.reach(100.0, 75.0, 0.4, 0.0, kin.home_q, checker.contacts)  # beyond the sector and the band
    assert "outside the reachability map" in r.note and abs(r.reached[0] - 130.0) < 0.1 and abs(r.reached[1] - 60) < 0.1


def test_an_ik_solution_in_collision_is_no_solution_the_nearest_safe_view_is_taken(tmp_path):
    """An obstacle where the camera would be at (180, 20): the IK's solutions touch it, so the nearest view the arm
    reaches without a contact is taken; without the contacts function the solution in the obstacle is accepted."""
    kin0 = ArmKinematics(load_arm_config("iiwa_fixed"))
    eye = kin0.centre + 0.4 * np.array([np.cos(np.radians(20)) * -1.0, 0.0, np.sin(np.radians(20))])
    raw = _raw()
    raw["planning_scene"]["obstacles"] = [{"name": "post", "shape": "sphere", "radius": 0.05, "xyz": eye.tolist()}]
    kin = ArmKinematics(load_arm_config(_write(tmp_path, raw)))
    checker = CollisionChecker(kin, kin.config.planning_scene)
    assert kin.config.planning_scene.obstacles == (Obstacle("post", "sphere", (0.05,), tuple(eye)),)
    free = kin.reach(180.0, 20.0, 0.4, 0.0, kin.home_q)
    assert free.exact and checker.contacts(free.q)  # the IK alone puts the camera into the post
    r = kin.reach(180.0, 20.0, 0.4, 0.0, kin.home_q, checker.contacts, vary_elevation=False)
    assert not r.exact and "touch something" in r.note and "post" in r.note
    assert "the nearest view it reaches" in r.note
    assert checker.contacts(r.q) == [] and abs(r.reached[1] - 20.0) < 0.1  # same elevation (1-D)
    assert 0 < sphere_angle_deg(r.reached[0], r.reached[1], 180.0, 20.0) <= 30.0


def test_no_safe_view_near_the_target_raises_naming_the_contacts(tmp_path):
    raw = _raw()
    raw["planning_scene"]["obstacles"] = [  # a slab through every camera position at elevation 20 (z = 0.19 m)
        {"name": "slab", "shape": "box", "size": [0.85, 1.2, 0.08], "xyz": [-0.325, 0.0, 0.19]}]
    raw["ik"] = {**raw["ik"], "fallback_views": 4, "restarts": 6}
    kin = ArmKinematics(load_arm_config(_write(tmp_path, raw)))
    checker = CollisionChecker(kin, kin.config.planning_scene)
    assert checker.contacts(kin.home_q) == []
    with pytest.raises(NoSafeView, match=r"without a contact.*slab.*nor does it reach any of the 4 nearest views"):
        kin.reach(180.0, 20.0, 0.4, 0.0, kin.home_q, checker.contacts, vary_elevation=False)


def test_nearby_views_stay_in_the_sector_and_band_nearest_first(iiwa):
    kin, _ = iiwa
    views = kin.nearby_views((228.0, 12.0, 0.4))
    assert len(views) == kin.config.ik.fallback_views
    assert kin.limits.contains(views).all() and (views[:, 1] >= 10.0).all()
    d = sphere_angle_deg(views[:, 0], views[:, 1], 228.0, 12.0)
    assert np.all(np.diff(d) >= -1e-9) and d[0] > 0
    flat = kin.nearby_views((180.0, 20.0, 0.4), vary_elevation=False)
    assert np.all(flat[:, 1] == 20.0)


@pytest.mark.parametrize("change,match", [
    (lambda raw: raw.update(turntable={"joint": "t", "arm_sector_deg": [0, 90], "home_azimuth_deg": 45}),
     "reach.azimuth_deg is for an arm without a turntable"),
    (lambda raw: raw["reach"].update(azimuth_deg=[[230.0, 130.0]]), r"reach.azimuth_deg\[0\] must be \[low, high\]"),
    (lambda raw: raw["reach"].update(azimuth_deg=[[0.0, 400.0]]), "spans more than 360 degrees"),
    (lambda raw: raw["reach"].update(home_azimuth_deg=90.0), "reach.home_azimuth_deg 90 is outside reach.azimuth_deg"),
    (lambda raw: raw["planning_scene"].update(wall=1), "unknown key.*planning_scene.wall"),
    (lambda raw: raw.update(motion={"velocity_scale": 2.0}), "motion.velocity_scale must be a fraction"),
    (lambda raw: raw["ik"].update(home_start_rad=[0.0, 1.0]), "ik.home_start_rad must hold one angle per arm joint"),
])
def test_a_bad_key_of_an_arm_without_a_turntable_is_named(tmp_path, change, match):
    raw = _raw()
    change(raw)
    with pytest.raises(ArmConfigError, match=match):
        load_arm_config(_write(tmp_path, raw))


def test_without_sectors_every_azimuth_and_the_home_in_the_middle(tmp_path):
    raw = _raw()
    del raw["reach"]["azimuth_deg"]
    del raw["reach"]["home_azimuth_deg"]
    cfg = load_arm_config(_write(tmp_path, raw))
    assert cfg.reach_azimuth_deg == () and cfg.home_azimuth_deg == 0.0
    assert cfg.view_limits().azimuth_span_deg == 360.0
    raw["reach"]["azimuth_deg"] = [[300.0, 420.0], [100.0, 120.0]]
    cfg = load_arm_config(_write(tmp_path, raw))
    assert cfg.home_azimuth_deg == 0.0  # the middle of the widest sector, 300..420 (wrapping)


def test_the_arm_configuration_imports_without_the_scenario_module():
    """No import cycle hidden in a function: the shipped arms' folder is found without core.scenario."""
    code = ("import sys; from avr_nodes.core.arm_config import arm_config_file, load_arm_config; "
            "p = arm_config_file('iiwa_fixed'); assert p.is_file(), p; load_arm_config('iiwa_fixed'); "
            "assert 'avr_nodes.core.scenario' not in sys.modules, 'arm_config imported the scenarios'")
    root = Path(__file__).resolve().parents[2]
    env_path = ":".join(str(root / d) for d in ("avr_interfaces", "avr_nodes", "sim"))
    done = subprocess.run([sys.executable, "-c", code], env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_docs_name_every_key_of_the_arm_without_a_turntable_and_the_safety_checklist():
    from dataclasses import fields

    from avr_nodes.core.planning_scene import MotionSettings, PlanningSceneConfig

    doc = (Path(__file__).resolve().parents[2] / "docs" / "your-arm.md").read_text()

    def keys(raw):
        for k, v in raw.items():
            yield k
            if isinstance(v, dict):
                yield from keys(v)

    names = set(keys(_raw())) | {f.name for f in fields(PlanningSceneConfig) if f.name != "source"}
    names |= {f.name for f in fields(MotionSettings)}
    missing = sorted(k for k in names if f"`{k}" not in doc and f" {k}" not in doc and f"{k}," not in doc)
    assert not missing, f"docs/your-arm.md does not name {missing}"
    for title in ("## Arms without a turntable", "## Which views your arm reaches: the reach tool",
                  "## Dry run and speed scale", "## Safety checklist: the first motion on hardware"):
        assert title in doc
    checklist = doc.split("## Safety checklist: the first motion on hardware", 1)[1].lower()
    for item in ("simulation first", "speed_scale", "dry_run", "workspace limits", "emergency stop within reach"):
        assert item in checklist, item
