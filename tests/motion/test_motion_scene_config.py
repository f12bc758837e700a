"""The arm configuration's ``planning_scene:`` and ``motion:`` mappings: defaults, every key read, and a bad key
refused in one line that names the key and the file."""
from __future__ import annotations

import pytest
import yaml

from avr_nodes.core.planning_scene import MotionSettings, Obstacle, PlanningSceneConfig, PlanningSceneError

SRC = "/cell/arms/my_arm.yaml"


def test_no_mapping_gives_the_defaults():
    assert PlanningSceneConfig.from_mapping(None, SRC) == PlanningSceneConfig(source=SRC)
    assert PlanningSceneConfig.from_mapping({}, SRC) == PlanningSceneConfig(source=SRC)
    assert MotionSettings.from_mapping(None, SRC) == MotionSettings()


def test_every_key_is_read_from_a_yaml_file(tmp_path):
    path = tmp_path / "cell.yaml"
    path.write_text("""
planning_scene:
  table_height: -0.02
  table_margin: 0.005
  object_radius: 0.12
  object_height: 0.3
  object_margin: 0.02
  obstacles:
    - {name: post, shape: box, size: [0.1, 0.2, 0.6], xyz: [0.3, 0.3, 0.3], rpy_deg: [0, 0, 45]}
    - {name: lamp, shape: sphere, radius: 0.08, xyz: [0.0, -0.4, 0.5]}
    - {name: pipe, shape: cylinder, radius: 0.03, length: 0.8, xyz: [0.4, 0.0, 0.4], rpy_deg: [90, 0, 0]}
  camera_box: [0, 0, 0]
  self_collision: false
  disabled_pairs: [[panda_link5, panda_hand]]
  check_step_rad: 0.01
motion:
  velocity_scale: 0.3
  max_velocity_rad_s: 1.0
  acceleration_rad_s2: [1, 2, 3, 4, 5, 6, 7]
  planning_time_s: 2.5
  planner_range_rad: 0.4
  seed: 7
  simplify_steps: 0
  interpolation: spline
  samples: 80
  gridpoints: 30
  limit_tolerance_rad: 0.0
""")
    raw = yaml.safe_load(path.read_text())
    scene = PlanningSceneConfig.from_mapping(raw["planning_scene"], str(path))
    assert scene.table_height == -0.02 and scene.table_margin == 0.005 and scene.object_radius == 0.12
    assert scene.object_height == 0.3 and scene.object_margin == 0.02 and scene.check_step_rad == 0.01
    assert scene.obstacles == (Obstacle("post", "box", (0.1, 0.2, 0.6), (0.3, 0.3, 0.3), (0.0, 0.0, 45.0)),
                               Obstacle("lamp", "sphere", (0.08,), (0.0, -0.4, 0.5)),
                               Obstacle("pipe", "cylinder", (0.03, 0.8), (0.4, 0.0, 0.4), (90.0, 0.0, 0.0)))
    assert not scene.camera_housing and not scene.self_collision
    assert scene.disabled_pairs == (("panda_link5", "panda_hand"),) and scene.source == str(path)
    motion = MotionSettings.from_mapping(raw["motion"], str(path))
    assert motion == MotionSettings(0.3, 1.0, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0), 2.5, 0.4, 7, 0, "spline", 80, 30,
                                    0.0)


def test_one_acceleration_is_every_joints_and_a_wrong_count_is_refused():
    assert MotionSettings.from_mapping({"acceleration_rad_s2": 3}, SRC).accelerations(7) == (3.0,) * 7
    with pytest.raises(PlanningSceneError, match="3 values for 7 arm joints"):
        MotionSettings.from_mapping({"acceleration_rad_s2": [1, 2, 3]}, SRC).accelerations(7)


@pytest.mark.parametrize("raw,key", [
    ({"tabel_height": 0.0}, "planning_scene.tabel_height"),
    ({"table_height": "low"}, "planning_scene.table_height"),
    ({"table_margin": -0.01}, "planning_scene.table_margin"),
    ({"object_radius": 0}, "planning_scene.object_radius"),
    ({"object_height": True}, "planning_scene.object_height"),
    ({"obstacles": {"name": "post"}}, "planning_scene.obstacles"),
    ({"obstacles": [{"name": "post", "shape": "cone", "size": [1, 1, 1]}]}, "planning_scene.obstacles[0].shape"),
    ({"obstacles": [{"name": "post", "shape": "box", "xyz": [0, 0, 0]}]}, "planning_scene.obstacles[0].size"),
    ({"obstacles": [{"name": "post", "shape": "box", "size": [1, 1]}]}, "planning_scene.obstacles[0].size"),
    ({"obstacles": [{"name": "post", "shape": "box", "size": [1, 1, 1], "colour": "red"}]},
     "planning_scene.obstacles[0].colour"),
    ({"obstacles": [{"name": "ball", "shape": "sphere", "radius": -1}]}, "planning_scene.obstacles[0].radius"),
    ({"obstacles": [{"name": "pipe", "shape": "cylinder", "radius": 0.1}]}, "planning_scene.obstacles[0].length"),
    ({"obstacles": [{"shape": "sphere", "radius": 0.1}]}, "planning_scene.obstacles[0].name"),
    ({"obstacles": [{"name": "a", "shape": "sphere", "radius": 0.1, "xyz": [0, 0]}]},
     "planning_scene.obstacles[0].xyz"),
    ({"obstacles": [{"name": "a", "shape": "sphere", "radius": 0.1}, {"name": "a", "shape": "sphere", "radius": 1}]},
     "planning_scene.obstacles"),
    ({"obstacles": [{"name": "table", "shape": "sphere", "radius": 0.1}]}, "planning_scene.obstacles"),
    ({"camera_box": [0.1, 0.1]}, "planning_scene.camera_box"),
    ({"self_collision": "yes"}, "planning_scene.self_collision"),
    ({"disabled_pairs": [["panda_link5"]]}, "planning_scene.disabled_pairs"),
    ({"disabled_pairs": [["a", "a"]]}, "planning_scene.disabled_pairs"),
    ({"check_step_rad": 0.0}, "planning_scene.check_step_rad"),
    ({"check_step_rad": 2.0}, "planning_scene.check_step_rad"),
])
def test_a_bad_planning_scene_key_is_refused_in_one_line_naming_it_and_the_file(raw, key):
    with pytest.raises(PlanningSceneError) as err:
        PlanningSceneConfig.from_mapping(raw, SRC)
    text = str(err.value)
    assert key in text and SRC in text and "\n" not in text, text


@pytest.mark.parametrize("raw,key", [
    ({"velocity": 0.5}, "motion.velocity"),
    ({"velocity_scale": 1.5}, "motion.velocity_scale"),
    ({"max_velocity_rad_s": -1}, "motion.max_velocity_rad_s"),
    ({"acceleration_rad_s2": 0}, "motion.acceleration_rad_s2"),
    ({"acceleration_rad_s2": []}, "motion.acceleration_rad_s2"),
    ({"planning_time_s": 0}, "motion.planning_time_s"),
    ({"planner_range_rad": -0.1}, "motion.planner_range_rad"),
    ({"seed": 1.5}, "motion.seed"),
    ({"simplify_steps": -1}, "motion.simplify_steps"),
    ({"interpolation": "cubic"}, "motion.interpolation"),
    ({"samples": 1}, "motion.samples"),
    ({"gridpoints": 2}, "motion.gridpoints"),
    ({"limit_tolerance_rad": 1.0}, "motion.limit_tolerance_rad"),
])
def test_a_bad_motion_key_is_refused_in_one_line_naming_it_and_the_file(raw, key):
    with pytest.raises(PlanningSceneError) as err:
        MotionSettings.from_mapping(raw, SRC)
    text = str(err.value)
    assert key in text and SRC in text and "\n" not in text, text


def test_a_mapping_that_is_not_one_is_refused():
    with pytest.raises(PlanningSceneError, match="planning_scene must be a mapping"):
        PlanningSceneConfig.from_mapping([1, 2], SRC)  # type: ignore[arg-type]
    with pytest.raises(PlanningSceneError, match="motion must be a mapping"):
        MotionSettings.from_mapping("fast", SRC)  # type: ignore[arg-type]
