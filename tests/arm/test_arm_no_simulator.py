"""The recognition nodes and the viewpoint driver import neither pybullet nor the simulator package: their modules
import, and the nodes start (on the synthetic scenario; the driver on the shipped Panda configuration), in a fresh
interpreter where avr_sim and pybullet cannot be imported at all; and no import statement in their files (inside
functions included) names them."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NODES = REPO / "avr_nodes" / "avr_nodes" / "nodes"
MODULES = ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination", "viewpoint_driver")
FORBIDDEN = ("avr_sim", "pybullet")

_BLOCKED_RUN = """
import importlib, importlib.abc, os, sys
FORBIDDEN = {forbidden!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in FORBIDDEN:
            raise ImportError(f"a recognition node or the driver must not import {{name}}")
        return None
sys.meta_path.insert(0, Block())
sys.path[:0] = {paths!r}
for m in {modules!r}:
    importlib.import_module("avr_nodes.nodes." + m)
import rclpy
from support.nodes_harness import synthetic_components
from avr_nodes.nodes.feature_extractor import FeatureExtractorNode
from avr_nodes.nodes.belief_fusion import BeliefFusionNode
from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
from avr_nodes.nodes.termination import TerminationNode
from avr_nodes.nodes.viewpoint_driver import ViewpointDriverNode
from rclpy.parameter import Parameter
ctx = rclpy.Context()
rclpy.init(context=ctx)
parts = synthetic_components()
nodes = [FeatureExtractorNode(parts, context=ctx), BeliefFusionNode(parts, context=ctx),
         ViewpointPolicyNode(parts, context=ctx, parameter_overrides=[Parameter("policy", value="random")]),
         TerminationNode(parts, context=ctx)]
capture = dict(dims=1, width=64, height=64, fov_deg=30.0, radius=0.4, fixed_elevation_deg=20.0,
               elevation_min_deg=10.0, elevation_max_deg=80.0)
nodes.append(ViewpointDriverNode(capture, context=ctx))
for n in nodes:
    n.destroy_node()
ctx.try_shutdown()
print("started", len(nodes), sorted(m for m in sys.modules if m.split(".")[0] in FORBIDDEN))
"""


def test_recognition_nodes_and_driver_start_without_the_simulator(tmp_path):
    paths = [str(REPO / p) for p in ("avr_interfaces", "avr_nodes", "tests")]
    code = _BLOCKED_RUN.format(forbidden=FORBIDDEN, paths=paths, modules=MODULES)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "started 5 []"


def test_the_blocker_refuses_the_simulator():
    code = _BLOCKED_RUN.format(forbidden=FORBIDDEN, paths=[str(REPO / "avr_nodes")], modules=()) + "\nimport avr_sim\n"
    code = code.replace("from support.nodes_harness", "import avr_sim  #")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "must not import avr_sim" in out.stderr


@pytest.mark.parametrize("module", MODULES)
def test_no_import_statement_names_the_simulator(module):
    path = NODES / f"{module}.py"
    bad = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
        bad += [f"line {node.lineno}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not bad, f"{path.relative_to(REPO)} imports {bad}"
