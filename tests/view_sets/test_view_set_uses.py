"""The three uses of a view set, each selectable (``view_set_uses``; core.view_sets.uses): the key,
the refusals of combinations that cannot work (one line naming the fix), what each use takes its
images from in the pipeline and the graph, and an experiment with the model rendered from meshes,
trained and evaluated on the recorded views."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from view_set_support import BLOCKS, EXAMPLE, block_the_simulator, write_coil_folder

from avr_nodes.core.scenario import Scenario
from avr_nodes.core.view_sets import ViewSetEnvironment, ViewSetError
from avr_nodes.core.view_sets.uses import serves, serves_params

BLOCK_NAMES = (
    "plain",
    "front",
    "back",
    "both",
)  # tests/objects/data/blocks.yaml, obj1..obj4 of the view set


def _named_like_the_blocks(folder: Path, out: Path) -> Path:
    """A manifest over the COIL folder whose classes are the blocks object set's names."""
    rows = ["file,class,azimuth"]
    for f in sorted(folder.glob("obj*__*.png")):
        obj, az = f.stem.split("__")
        rows.append(f"{f},{BLOCK_NAMES[int(obj[3:]) - 1]},{az}")
    out.write_text("\n".join(rows) + "\n")
    return out


def test_the_key_defaults_to_every_use_and_refuses_what_is_no_use(tmp_path):
    s = Scenario.load(EXAMPLE).replace(view_set="photos")
    assert (
        s.view_set_uses == ("model", "training", "evaluation")
        and "view_set_uses" not in s.to_params()
    )
    two = s.replace(view_set_uses=["training", "evaluation"])
    assert (
        two.view_set_uses == ("training", "evaluation")
        and two.to_params()["view_set_uses"] == two.view_set_uses
    )
    assert Scenario.load(two.save(tmp_path / "two.yaml")).view_set_uses == two.view_set_uses
    assert s.replace(view_set_uses="model").view_set_uses == ("model",)
    assert (
        serves(two, "training")
        and not serves(two, "model")
        and not serves(Scenario(), "evaluation")
    )
    assert not serves_params(
        {"view_set": "x", "view_set_uses": ["model", "training"]}, "evaluation"
    )
    assert serves_params({"view_set": "x"}, "evaluation") and not serves_params({}, "evaluation")
    for bad in ([], ["model", "model"], ["model", "testing"]):
        with pytest.raises(
            ValueError, match="view_set_uses .* allowed: a non-empty list of distinct model"
        ):
            s.replace(view_set_uses=bad)


def test_a_use_left_out_renders_an_object_set_that_must_have_the_view_sets_classes(tmp_path):
    from avr_nodes.assembly import Pipeline

    folder = write_coil_folder(tmp_path / "coil", n_classes=2, step=5.0, size=32)
    s = Scenario.load(EXAMPLE).replace(
        view_set=str(folder), view_set_uses=["training", "evaluation"]
    )
    with pytest.raises(ViewSetError) as exc:
        Pipeline(s, cache_dir=tmp_path / "cache", progress=False)  # object set cups: A1, A2, ...
    text = str(exc.value)
    assert "\n" not in text and "view_set_uses leaves out model" in text and "'cups'" in text
    assert "add model to view_set_uses or set object_set" in text and "(obj1, obj2)" in text
    with pytest.raises(
        ViewSetError, match="model_file .* and view_set_uses 'model' both give the object model"
    ):
        Pipeline(
            s.replace(view_set_uses=["model", "evaluation"], model_file=str(tmp_path / "m.npz")),
            cache_dir=tmp_path / "cache",
            progress=False,
        )


def test_a_model_file_must_have_the_view_sets_classes(tmp_path):
    from avr_nodes.assembly import Pipeline

    base = Scenario.load(EXAMPLE).replace(n_noisy=4)
    two = write_coil_folder(tmp_path / "two", n_classes=2, step=5.0, size=32)
    model = tmp_path / "two.npz"
    Pipeline(
        base.replace(view_set=str(two)),
        cache_dir=tmp_path / "cache",
        model_file=model,
        progress=False,
    ).model()
    three = write_coil_folder(tmp_path / "three", n_classes=3, step=5.0, size=32)
    with pytest.raises(
        ViewSetError, match=r"has the classes obj1, obj2, the view set .* obj1, obj2, obj3; build"
    ):
        Pipeline(
            base.replace(
                view_set=str(three), model_file=str(model), view_set_uses=["training", "evaluation"]
            ),
            cache_dir=tmp_path / "cache",
            progress=False,
        )
    # the same classes: the model from the file, the episodes on the view set's test views
    pipe = Pipeline(
        base.replace(
            view_set=str(two), model_file=str(model), view_set_uses=["training", "evaluation"]
        ),
        cache_dir=tmp_path / "cache",
        progress=False,
    )
    assert pipe.model().class_names == ("obj1", "obj2")
    assert isinstance(pipe.make_environment("views", 0), ViewSetEnvironment)


def test_each_use_takes_its_images_from_the_view_set_or_the_renderer(tmp_path, monkeypatch):
    """With the simulator package blocked, a use the view set serves works and a use it leaves out
    asks for the renderer (ImportError naming the simulation package avr_sim); the experience base's key says where its
    training images came from."""
    import avr_nodes.assembly as assembly

    folder = _named_like_the_blocks(
        write_coil_folder(tmp_path / "coil", n_classes=4, step=5.0, size=32),
        tmp_path / "blocks.csv",
    )
    block_the_simulator(monkeypatch)
    monkeypatch.setattr(assembly, "object_set_class_names", lambda name: BLOCK_NAMES)
    s = Scenario.load(EXAMPLE).replace(view_set=str(folder), object_set=str(BLOCKS), n_noisy=4)
    episodes = assembly.Pipeline(
        s.replace(view_set_uses=["training", "evaluation"]),
        cache_dir=tmp_path / "c",
        progress=False,
    )
    for training in (True, False):
        env = episodes.make_environment("views", 0, training=training)
        assert isinstance(env, ViewSetEnvironment) and env.class_names == BLOCK_NAMES
    assert episodes.renderer("uniform", 0.0, "training").settings()["views"] == "test"
    with pytest.raises(
        ImportError, match="rendering the model views needs the simulation package avr_sim"
    ):
        episodes.renderer()  # the model: rendered from the object set's meshes
    modelled = assembly.Pipeline(
        s.replace(view_set_uses=["model", "training"]), cache_dir=tmp_path / "c", progress=False
    )
    assert modelled.renderer().settings()["views"] == "model"
    assert isinstance(modelled.make_environment("views", 0, training=True), ViewSetEnvironment)
    with pytest.raises(ImportError, match="needs the simulation package"):
        modelled.make_environment("views", 0)  # the evaluation: rendered
    everything = assembly.Pipeline(s, cache_dir=tmp_path / "c", progress=False)
    untrained = assembly.Pipeline(
        s.replace(view_set_uses=["model", "evaluation"]), cache_dir=tmp_path / "c", progress=False
    )
    assert everything.experience_config()["training_views"].startswith("view set ")
    assert untrained.experience_config()["training_views"] == f"object set {BLOCKS}"
    assert everything.default_experience_path() != untrained.default_experience_path()


def test_the_camera_refuses_a_scenario_whose_view_set_does_not_serve_the_evaluation(
    ros_context, tmp_path
):
    from avr_nodes.nodes.view_set_camera import ViewSetCameraNode

    s = Scenario.load(EXAMPLE).replace(view_set=str(tmp_path), view_set_uses=["model", "training"])
    with pytest.raises(
        ValueError, match="its episodes render the object set .* or add evaluation to view_set_uses"
    ):
        ViewSetCameraNode(s, context=ros_context)


@pytest.mark.sim
def test_experiment_with_the_model_from_meshes_trains_and_evaluates_on_the_recorded_views(
    tmp_path, monkeypatch
):
    """``view_set_uses: [training, evaluation]`` with the blocks' meshes: the model is rendered from
    the object set, the experience base trained and the episodes run on the recorded views. The
    views here are plain renders of the same meshes (uniform background, no lamp, no noise), so a
    model rendered from the meshes and one built from the model views hold the same images: the two
    experiments make the same decisions, episode by episode (classes and poses mean the same on both
    sides), while their model files say where the views came from."""
    pytest.importorskip("pybullet")
    from make_view_set import make_view_set

    from avr_nodes.core.experience import ExperienceBase
    from avr_nodes.core.model import ObjectModel
    from avr_nodes.experiments.cli import main

    plain = tmp_path / "plain"
    make_view_set(
        plain,
        str(BLOCKS),
        step=5.0,
        size=32,
        background="uniform",
        noise=0.0,
        strength=0.0,
        cache_dir=str(tmp_path / "render"),
    )
    manifest = _named_like_the_blocks(plain, tmp_path / "blocks.csv")
    runs = {}
    for name, uses in (
        ("meshes", "[training, evaluation]"),
        ("views", "[model, training, evaluation]"),
    ):
        monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / name))
        assert (
            main(
                [
                    "--scenario",
                    str(EXAMPLE),
                    "--set",
                    f"view_set={manifest}",
                    "--set",
                    f"object_set={BLOCKS}",
                    "--set",
                    f"view_set_uses={uses}",
                    "--set",
                    "n_train_episodes=2",
                    "--set",
                    "n_noisy=8",
                    "--episodes-per-class",
                    "4",
                    "--policies",
                    "rl,random",
                    "--gammas",
                    "0",
                    "--kernel-widths",
                    "3",
                    "--seed",
                    "7",
                    "--out",
                    str(tmp_path / name / "out"),
                    "--no-plots",
                    "--no-progress",
                    "--workers",
                    "0",
                ]
            )
            == 0
        )
        (model,) = (tmp_path / name / "models").glob("*.npz")
        (base,) = (tmp_path / name / "experience").glob("*.npz")
        lines = (tmp_path / name / "out" / "episodes.jsonl").read_text().splitlines()
        runs[name] = (
            ObjectModel.load(model).inputs["settings"]["render"],
            ExperienceBase.load(base).config,
            [
                {
                    k: r[k]
                    for k in ("setting", "class_index", "episode", "decision", "moves", "probs")
                }
                for r in map(json.loads, lines)
                if "setting" in r
            ],
        )
    (rendered, base_m, meshes), (recorded, base_v, views) = runs["meshes"], runs["views"]
    assert (
        rendered["object_set"] == "blocks" and "source" not in rendered
    )  # the model from the meshes
    assert recorded["source"] == "view set"
    assert base_m["training_views"] == base_v["training_views"] and base_m[
        "training_views"
    ].startswith("view set ")
    assert len(meshes) == 2 * 4 * len(BLOCK_NAMES) and meshes == views


def test_view_set_uses_without_a_view_set_is_one_line_naming_the_key_and_the_fix(tmp_path):
    """Issue 30: ``view_set_uses`` with no ``view_set`` serves nothing; refused, not ignored (in code, from a file
    and with --set), while a view set with its uses and the default without a view set load."""
    cups = Scenario.load("cups")
    for make in (lambda: cups.replace(view_set_uses=["training"]),
                 lambda: Scenario.load(_uses_file(tmp_path / "uses.yaml"))):
        with pytest.raises(ValueError) as refused:
            make()
        text = str(refused.value)
        assert "\n" not in text and "view_set_uses = ['training'] is set but view_set is empty" in text, text
        assert "set view_set (a folder of obj<N>__<angle>.png, or a manifest .csv / .yaml)" in text, text
        assert text.endswith("or leave view_set_uses out"), text
    assert cups.view_set == "" and cups.view_set_uses == ("model", "training", "evaluation")
    assert cups.replace(view_set="photos", view_set_uses=["training"]).view_set_uses == ("training",)


def _uses_file(path: Path) -> Path:
    from avr_nodes.core.scenario import scenario_file

    text = scenario_file("cups").read_text()
    assert "ros__parameters:" in text
    path.write_text(text.replace("ros__parameters:", "ros__parameters:\n    view_set_uses: [training]", 1))
    return path
