"""The dependency direction: the ROS-free core imports no ROS, simulator or message code, not even lazily.

Two checks: every module under ``avr_nodes.core`` imports in a fresh interpreter in which rclpy, the
simulator, pybullet and the graph contract cannot be imported at all (a meta-path finder refuses them),
and no ``import`` statement anywhere in a core file (inside functions included) names one of them.
Also: no package source file is over 500 lines.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "avr_nodes" / "avr_nodes" / "core"
FORBIDDEN = ("rclpy", "avr_sim", "pybullet", "avr_interfaces", "rosbags", "std_msgs", "sensor_msgs",
             "geometry_msgs", "builtin_interfaces", "rcl_interfaces")
PACKAGE_SOURCES = (REPO / "avr_nodes" / "avr_nodes", REPO / "avr_interfaces" / "avr_interfaces", REPO / "sim" / "avr_sim")
MAX_LINES = 500

_BLOCKING_IMPORT = """
import importlib, importlib.abc, pkgutil, sys
FORBIDDEN = {forbidden!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in FORBIDDEN:
            raise ImportError(f"the core must not import {{name}}")
        return None
sys.meta_path.insert(0, Block())
sys.path[:0] = {paths!r}
import avr_nodes.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, "avr_nodes.core.")]
for name in names:
    importlib.import_module(name)
print(len(names))
"""


def _core_files() -> list[Path]:
    return sorted(CORE.rglob("*.py"))


def test_every_core_module_imports_without_ros_simulator_or_messages():
    code = _BLOCKING_IMPORT.format(forbidden=FORBIDDEN, paths=[str(REPO / "avr_nodes")])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip().splitlines()[-1]) >= 10  # the walk found the core's modules


@pytest.mark.parametrize("path", _core_files(), ids=lambda p: str(p.relative_to(CORE)))
def test_no_core_file_imports_ros_simulator_or_messages_even_lazily(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        bad += [f"line {node.lineno}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not bad, f"{path.relative_to(REPO)} imports {bad}: the core must stay ROS- and simulator-free"


def test_the_blocker_itself_refuses_a_forbidden_import():
    """The subprocess check can fail: importing a node module (which uses rclpy) under the blocker fails."""
    code = _BLOCKING_IMPORT.format(forbidden=FORBIDDEN, paths=[str(REPO / "avr_nodes")]) + \
        "\nimport avr_nodes.nodes.common\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "must not import" in out.stderr


def test_no_package_source_file_is_over_500_lines():
    long = {str(p.relative_to(REPO)): n for root in PACKAGE_SOURCES for p in root.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"split these modules by what they do (at most {MAX_LINES} lines): {long}"
