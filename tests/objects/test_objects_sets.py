"""Object sets as data (issue 16): YAML files, the built-in sets among them, errors naming the file, the class and
the field, a cache key that covers the meshes' contents, ``object_set`` given as a file."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

import pybullet_data  # noqa: E402

from avr_sim.object_files import ObjectSetFileError  # noqa: E402
from avr_sim.objects import BUILTIN_DIR, OBJECT_SETS, object_set  # noqa: E402
from avr_sim.views import ModelViewRenderer  # noqa: E402

pytestmark = pytest.mark.sim

SHAPES = Path(__file__).parent / "data" / "blocks.yaml"
MESH = Path(pybullet_data.getDataPath()) / "random_urdfs" / "011" / "011.obj"


def test_the_built_in_sets_are_yaml_files_shipped_with_avr_sim():
    assert sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml")) == sorted(OBJECT_SETS)
    for name, s in OBJECT_SETS.items():
        assert s.name == name and s.source == str(BUILTIN_DIR / f"{name}.yaml") and s.content_key == ""
    assert OBJECT_SETS["objects10"].class_names[0] == "duck" and OBJECT_SETS["cups"].extra_names[0] == "blank"


def test_a_set_file_of_ones_own_meshes_renders_distinct_classes(tmp_path):
    s = object_set(str(SHAPES))
    assert s.name == "blocks" and s.class_names == ("plain", "front", "back", "both") and len(s.content_key) == 64
    with ModelViewRenderer(s, cache_dir=tmp_path) as r:
        images = [r.render(c, [90.0]) for c in s.class_names]  # from the side every bump shows
        assert r.settings()["object_set_content"] == s.content_key
    assert all(img.std() > 3 for img in images)  # the blocks differ only by their bumps
    assert all(not np.array_equal(a, b) for i, a in enumerate(images) for b in images[i + 1:])


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "set.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("body", "message"), [
    ("classes:\n  - {name: a, mesh: nothere.obj, size_m: 0.1}", r"class 'a' \(classes\[0\]\): field 'mesh': .*nothere.obj "
                                                              "does not exist"),
    (f"classes:\n  - {{name: a, mesh: {MESH}, size_m: big}}", r"class 'a' \(classes\[0\]\): field 'size_m' must be a "
                                                             "number > 0"),
    (f"classes:\n  - {{name: a, mesh: {MESH}, size_m: 0.1}}\n  - {{name: b, mesh: {MESH}, size_m: 0.1, colour: red}}",
     r"class 'b' \(classes\[1\]\): unknown field\(s\) colour"),
    (f"classes:\n  - {{name: a, mesh: {MESH}, size_m: 0.1, rgba: [1, 1, 2, 1]}}", r"class 'a'.*field 'rgba'"),
    (f"classes:\n  - {{name: a, mesh: {MESH}}}", r"class 'a'.*exactly one of the fields 'size_m'"),
    ("generator: teapots\nclasses: [a]", r"field 'generator' = 'teapots'"),
    ("generator: figures\nclasses: [bare, cape]", r"class 'cape' \(classes\[1\]\): field 'name': generator 'figures'"),
    ("classes: []", r"field 'classes' must be a non-empty list"),
])
def test_errors_name_the_file_the_class_and_the_field(tmp_path, body, message):
    path = _write(tmp_path, f"name: mine\n{body}\n")
    with pytest.raises(ObjectSetFileError, match=message) as err:
        object_set(str(path))
    assert str(path) in str(err.value)


def test_an_unknown_name_says_what_is_allowed():
    with pytest.raises(ValueError, match="unknown object set 'my_mugs'.*or give the path of an object set YAML"):
        object_set("my_mugs")


def test_the_render_cache_key_covers_the_meshes_contents(tmp_path):
    mesh = tmp_path / "m.obj"
    shutil.copy(MESH, mesh)
    path = _write(tmp_path, "name: mine\nclasses:\n  - {name: a, mesh: m.obj, size_m: 0.1}\n")
    first = object_set(str(path)).content_key
    assert object_set(str(path)).content_key == first  # the same bytes, the same key
    with ModelViewRenderer(object_set(str(path)), cache_dir=tmp_path / "c") as r:
        key_before = r.cache_path("a", np.array([[0.0]]))[1]
    mesh.write_text(mesh.read_text().replace("v ", "v 0.01 ", 1).replace("v 0.01 ", "v ", 1) + "\n# edited\n")
    changed = object_set(str(path))
    assert changed.content_key != first
    with ModelViewRenderer(changed, cache_dir=tmp_path / "c") as r:
        assert r.cache_path("a", np.array([[0.0]]))[1] != key_before


def test_a_scenario_takes_the_set_file_relative_to_itself(tmp_path):
    from avr_nodes.assembly import Pipeline
    from avr_nodes.core.scenario import Scenario

    shutil.copytree(SHAPES.parent, tmp_path / "sets")  # the set file and its meshes
    scenario = Scenario.load("cups").replace(object_set="sets/blocks.yaml").save(tmp_path / "mine.yaml")
    loaded = Scenario.load(scenario)
    assert loaded.object_set == str(tmp_path / "sets" / "blocks.yaml")
    assert Pipeline(loaded, cache_dir=tmp_path / "cache", progress=False).class_names == ("plain", "front", "back",
                                                                                          "both")


@pytest.mark.slow
def test_experiment_on_an_object_set_file_plans_at_least_as_well_as_random_at_t2(tmp_path, monkeypatch):
    """The cups machinery (scenario cups, its model, training, filter and policy) on the blocks set: end to end
    through ``experiment``, seed 7, 10 episodes per class (measured before 2026-12-25, D = 3 nats, training to T_max:
    rate at t=2 planned 80.0 %, random 62.5 %; D = 30 below is that kernel in today's unit)."""
    import json

    from avr_nodes.experiments.cli import main

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    assert main(["--scenario", "cups", "--set", f"object_set={SHAPES}", "--set", "model_azimuth_step_deg=3",
                 "--set", "n_train_episodes=3", "--episodes-per-class", "10", "--policies", "rl,random",
                 "--gammas", "0", "--kernel-widths", "30", "--seed", "7", "--out", str(tmp_path / "out"), "--no-plots",
                 "--no-progress", "--workers", "0"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["class_names"] == ["plain", "front", "back", "both"]
    planned, random = (summary["policies"][k]["rate_at_t"][1] for k in ("rl(gamma=0,D=30)", "random"))
    assert planned >= random and random < 1.0, (planned, random)  # a real comparison: random errs at t=2
