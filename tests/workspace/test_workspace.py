"""The colcon workspace: the ament index lists our packages and every executable the README names."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ros2_run import DEFAULT_INSTALL, find_executable, workspace_env

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("avr_interfaces", "avr_nodes", "avr_sim")


def _readme_executables() -> set[tuple[str, str]]:
    """Every `ros2 run <pkg> <exe>` the README names."""
    text = (ROOT / "README.md").read_text()
    return set(re.findall(r"ros2 run (avr_\w+) (\w+)", text))


@pytest.fixture(scope="module")
def env() -> dict[str, str]:
    if not (DEFAULT_INSTALL / "setup.bash").is_file():
        pytest.fail("ros2_ws/install is missing: run `make bootstrap` (make test does it)")
    return workspace_env(DEFAULT_INSTALL)


def test_ament_index_lists_packages(env):
    from ament_index_python.packages import get_packages_with_prefixes

    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    try:
        found = get_packages_with_prefixes()
    finally:
        if saved is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved
    for pkg in PACKAGES:
        assert pkg in found, f"{pkg} not in the ament index of {DEFAULT_INSTALL}"
        assert Path(found[pkg]).resolve() == (DEFAULT_INSTALL / pkg).resolve()


def test_readme_executables_are_registered(env):
    names = _readme_executables()
    assert ("avr_nodes", "planner") in names, "the README must name `ros2 run avr_nodes planner`"
    for pkg, exe in sorted(names):
        path = find_executable(pkg, exe, env)
        assert path.parent.name == pkg and path.parent.parent.name == "lib"


def test_package_xml_declares_ros_dependencies():
    for folder, name in (("avr_interfaces", "avr_interfaces"), ("avr_nodes", "avr_nodes"), ("sim", "avr_sim")):
        xml = (ROOT / folder / "package.xml").read_text()
        assert f"<name>{name}</name>" in xml and 'format="3"' in xml
        for dep in ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "python3-numpy"):
            assert f"<exec_depend>{dep}</exec_depend>" in xml, f"{folder}/package.xml lacks {dep}"
        assert "<build_type>ament_python</build_type>" in xml
        assert (ROOT / folder / "resource" / name).is_file()


def test_ros2_run_reports_unknown_executable(env):
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "ros2_run.py"), "avr_nodes", "no_such_exe"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert "no executable 'no_such_exe' in package 'avr_nodes'" in proc.stderr


def test_core_imports_without_rclpy():
    """The ROS-free core and simulation modules import with rclpy and the message packages blocked."""
    code = (
        "import sys, importlib, pkgutil\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'std_srvs'):\n"
        "            raise ImportError('blocked: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import avr_nodes.core as core\n"
        "mods = [m.name for m in pkgutil.iter_modules(core.__path__)]\n"
        "for m in mods: importlib.import_module('avr_nodes.core.' + m)\n"
        "print(len(mods))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(ROOT / p) for p in ("avr_interfaces", "avr_nodes", "sim")))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 1


def test_bootstrap_is_idempotent():
    """A bootstrap right after a bootstrap installs and builds nothing. The first one may rebuild (package
    metadata edited since the last `make test`); `make test` itself bootstraps first, so in CI both are no-ops."""
    runs = [subprocess.run(["bash", str(ROOT / "tools" / "bootstrap.sh")], capture_output=True, text=True, timeout=600)
            for _ in range(2)]
    for proc in runs:
        assert proc.returncode == 0, proc.stderr
    again = runs[1].stdout
    assert "installing" not in again and "colcon build" not in again, again


def test_package_code_names_no_issue_numbers():
    """History belongs to git and docs/results: the packages' code, docstrings and messages name no issue."""
    pattern = re.compile(r"\bissues? #?\d+", re.IGNORECASE)
    found = [f"{p.relative_to(ROOT)}:{i}" for folder in ("avr_nodes/avr_nodes", "avr_interfaces/avr_interfaces",
                                                         "sim/avr_sim")
             for p in sorted((ROOT / folder).rglob("*.py"))
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, found
