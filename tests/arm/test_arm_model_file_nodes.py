"""With a scenario whose ``model_file`` holds the object model (taught from recorded views, or built anywhere), the
recognition nodes' components load without the simulator: on a real arm's computer neither avr_sim nor pybullet
is imported (the class names come from the model file, not from the simulator's object set)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

_BLOCKED = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("avr_sim", "pybullet"):
            raise ImportError(f"the recognition components must not import {{name}}")
        return None
sys.meta_path.insert(0, Block())
sys.path[:0] = {paths!r}
from avr_nodes.nodes import components
parts = components.load({scenario!r}, cache_dir={cache!r}, experience_file={experience!r})
print("loaded", parts.class_names, len(parts.class_names),
      sorted(m for m in sys.modules if m.split(".")[0] in ("avr_sim", "pybullet")))
"""


def test_components_of_a_model_file_scenario_load_without_the_simulator(tmp_path):
    from support.nodes_harness import quick_cups

    pipe = quick_cups(tmp_path / "cache")
    try:
        model = pipe.model()
        model_file = tmp_path / "taught.npz"
        model.save(model_file)
        experience = tmp_path / "experience.npz"
        pipe.experience().save(experience)
        scenario = pipe.scenario.replace(model_file=str(model_file)).save(tmp_path / "cups_taught.yaml")
    finally:
        pipe.close()
    paths = [str(REPO / p) for p in ("avr_interfaces", "avr_nodes")]
    code = _BLOCKED.format(paths=paths, scenario=str(scenario), cache=str(tmp_path / "empty_cache"),
                           experience=str(experience))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == f"loaded {tuple(model.class_names)} {model.n_classes} []"
