"""docs/your-arm.md matches the code: every key of the shipped arm configuration, every driver parameter and every
topic of the robot boundary is documented there."""
from __future__ import annotations

from pathlib import Path

import yaml

from avr_interfaces import topics
from avr_nodes.core.arm_config import IKSettings, arm_config_file
from avr_nodes.nodes.viewpoint_driver import PARAMETERS

DOC = (Path(__file__).resolve().parents[2] / "docs" / "your-arm.md").read_text()


def _keys(raw, prefix=""):
    for k, v in raw.items():
        yield k
        if isinstance(v, dict) and k not in ("locked_joints",):
            yield from _keys(v, f"{prefix}{k}.")


def test_every_arm_configuration_key_is_documented():
    raw = yaml.safe_load(arm_config_file("panda_turntable").read_text())
    missing = [k for k in _keys(raw) if f"`{k}" not in DOC and f" {k}" not in DOC and f"{k}," not in DOC]
    assert not missing, f"docs/your-arm.md does not name the arm configuration keys {missing}"
    ik = [name for name in IKSettings.__dataclass_fields__ if name not in DOC]
    assert not ik, f"docs/your-arm.md does not name the ik keys {ik}"


def test_every_driver_parameter_and_boundary_topic_is_documented():
    assert not [p.name for p in PARAMETERS if f"| `{p.name}` |" not in DOC]
    assert not [t.name for t in (*topics.ARM_TOPICS, topics.SIM_PLACE, topics.MARKERS, topics.IMAGE,
                                 topics.CAMERA_POSE, topics.JOINT_STATES) if f"`{t.name}`" not in DOC]


def test_the_readme_route_on_a_ros_install_pip_installs_only_what_apt_lacks():
    """The README's section for a machine with ROS 2 Jazzy: a venv over the ROS install, rosdep for the apt keys,
    pip for exactly the package.xml files' pip keys, nothing apt provides pinned over it."""
    import re

    repo = Path(__file__).resolve().parents[2]
    text = (repo / "README.md").read_text()
    section = text.split("## On a machine with ROS 2 Jazzy installed", 1)[1].split("\n## ", 1)[0]
    assert "--system-site-packages" in section and "rosdep install --from-paths ros2_ws/src" in section
    keys = set()
    for xml in ("avr_nodes/package.xml", "sim/package.xml", "avr_interfaces/package.xml"):
        keys |= set(re.findall(r"<(?:exec|test)_depend>([^<]+-pip)</", (repo / xml).read_text()))
    skipped = set(re.search(r'--skip-keys "([^"]+)"', section).group(1).split())
    assert skipped == keys  # rosdep would pip-install these system-wide, which PEP 668 refuses
    pip = re.search(r"^pip install (.+?)(?:#|$)", section, re.M).group(1).split()
    assert {f"python3-{p}-pip" for p in pip} >= keys
    assert not {"numpy", "scipy", "opencv-python", "opencv-python-headless", "matplotlib", "PyYAML"} & set(pip)
