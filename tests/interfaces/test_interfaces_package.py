"""avr_interfaces as a package: the conversions facade re-exports and defines nothing, the package never
imports avr_nodes (the packages would form a cycle), and its modules stay small."""
from __future__ import annotations

import ast
import inspect
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import avr_interfaces
from avr_interfaces import conversions as cv

PACKAGE_DIR = Path(avr_interfaces.__file__).resolve().parent

# Every cv.<name> that nodes, simulator, tools and tests use (grep `cv\.` over the tree when adding one).
USED_BY_CALLERS = (
    "BeliefData", "ConversionError", "Decision", "EpisodeStart", "NodeError", "ResetRequest", "Status", "Verdict",
    "belief_to_cloud", "class_probabilities_to_msg", "cloud_to_belief", "features_to_msg", "header_from_dict",
    "header_to_dict", "image_to_msg", "joint_state_to_msg", "make_header", "move_to_msg", "msg_to_class_probabilities",
    "msg_to_features", "msg_to_image", "msg_to_joint_state", "msg_to_move", "ns_to_stamp", "pose_msg_to_viewpoint",
    "stamp_of", "stamp_to_ns", "viewpoint_to_pose_msg",
)


def test_facade_exports_every_name_callers_use():
    missing = [n for n in USED_BY_CALLERS if n not in cv.__all__ or not hasattr(cv, n)]
    assert not missing, f"avr_interfaces.conversions no longer exports {missing}"
    assert all(hasattr(cv, n) for n in cv.__all__)


def test_facade_defines_nothing():
    tree = ast.parse(inspect.getsource(cv))
    for node in tree.body:
        docstring = isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
        all_list = isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["__all__"]
        assert docstring or all_list or isinstance(node, ast.ImportFrom), \
            f"conversions.py line {node.lineno} defines something: put it in avr_interfaces.convert or .payloads"
    for name in cv.__all__:
        obj = getattr(cv, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert obj.__module__.startswith(("avr_interfaces.convert.", "avr_interfaces.payloads")), (name, obj.__module__)


def test_avr_interfaces_never_imports_avr_nodes():
    modules = sorted(m.name for m in pkgutil.walk_packages([str(PACKAGE_DIR)], "avr_interfaces."))
    assert "avr_interfaces.convert.belief" in modules and "avr_interfaces.payloads" in modules
    script = (
        "import importlib, importlib.abc, sys\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'avr_nodes' or name.startswith('avr_nodes.'):\n"
        "            raise ImportError(f'avr_interfaces must not import {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr


def test_modules_are_small():
    sizes = {str(p.relative_to(PACKAGE_DIR)): len(p.read_text().splitlines()) for p in PACKAGE_DIR.rglob("*.py")}
    assert {k: v for k, v in sizes.items() if v > 500} == {}
