"""A policy package outside the repository, found by its entry point in group ``avr.policies``.

The example package of docs/plugins.md (its ``pyproject.toml`` and module, read from the page) is written into a
temporary folder and installed with the venv's pip (``--no-deps --no-build-isolation --target DIR``: the venv's
own setuptools, no network), then put on ``sys.path``. Then ``experiment --policies turn`` runs it on a small cups
pipeline and its rows are in the summary, the viewpoint_policy node (own rclpy.Context) answers a belief with the
plug-in's move, and a plug-in named like a built-in and one that cannot be imported are refused in one line.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avr_nodes.core.policy import POLICY_NAMES, PolicyPluginError, needs_experience, policy_names, policy_spec
from avr_nodes.core.scenario import Scenario
from support.ros import offset_domain

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "plugins.md"
SMALL = {"model_azimuth_step_deg": 10.0, "n_particles": 144, "n_train_episodes": 1, "t_max": 3, "n_noisy": 4}


def page_block(language: str) -> str:
    """The first fenced block of ``language`` in docs/plugins.md."""
    m = re.search(rf"^```{language}\n(.*?)^```$", PAGE.read_text(), re.S | re.M)
    assert m, f"no {language} block in {PAGE}"
    return m.group(1)


def install(tmp: Path, name: str, files: dict[str, str]) -> Path:
    """Write a package of ``files`` into ``tmp/name`` and install it into ``tmp/site``; the site folder."""
    pkg, site = tmp / name, tmp / "site"
    pkg.mkdir(parents=True)
    for rel, text in files.items():
        (pkg / rel).write_text(text)
    out = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
                          "--quiet", "--target", str(site), str(pkg)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    return site


def pyproject(name: str, module: str, entry: str) -> str:
    return (f'[build-system]\nrequires = ["setuptools>=61"]\nbuild-backend = "setuptools.build_meta"\n\n'
            f'[project]\nname = "{name}"\nversion = "0.1.0"\n\n[tool.setuptools]\npy-modules = ["{module}"]\n\n'
            f'[project.entry-points."avr.policies"]\n{entry}\n')


@pytest.fixture(scope="module")
def turn_site(tmp_path_factory) -> Path:
    """The example package of docs/plugins.md, installed into a folder of its own (not on the path yet)."""
    return install(tmp_path_factory.mktemp("turn"), "avr-turn",
                   {"pyproject.toml": page_block("toml"), "avr_turn.py": page_block("python")})


@pytest.fixture
def turn_installed(turn_site, monkeypatch) -> Path:
    monkeypatch.syspath_prepend(str(turn_site))
    return turn_site


def test_the_package_is_found_listed_and_built(turn_installed, capsys):
    from avr_nodes import experiments as ex
    from avr_nodes.core.policy import make_policy
    from avr_nodes.core.types import Belief, PoseSpace

    assert (turn_installed / "avr_turn.py").is_file()  # installed there, nowhere in the repository
    assert policy_names() == (*POLICY_NAMES, "turn") and not needs_experience("turn")
    assert policy_spec("turn").plugin and not policy_spec("rl").plugin and needs_experience("rl")
    assert ex.main(["--list-policies"]) == 0
    assert capsys.readouterr().out.split() == [*POLICY_NAMES, "turn"]
    space = PoseSpace(dims=1)
    belief = Belief(("a",), np.zeros(4, dtype=np.int64), np.zeros((4, 1)), np.full(4, 0.25), space)
    policy = make_policy("turn")
    assert policy.name == "turn"
    np.testing.assert_array_equal(policy.select(belief, np.random.default_rng(0)), [90.0])


def test_a_scenario_file_may_name_an_installed_plugin_policy(turn_installed):
    assert Scenario.load("cups").replace(policy="turn").policy == "turn"


def test_without_the_package_on_the_path_its_name_is_unknown():
    assert "turn" not in policy_names()
    with pytest.raises(ValueError, match="policy.*one of rl, random, info_gain"):
        Scenario.load("cups").replace(policy="turn")
    with pytest.raises(ValueError, match=r"^unknown policy 'turn'; known: rl, random, info_gain, info_gain_cost, "
                                         r"lookahead$"):
        policy_spec("turn")


@pytest.mark.sim
def test_experiment_runs_the_plugin_and_its_rows_are_in_the_summary(turn_installed, tmp_path, monkeypatch):
    pytest.importorskip("pybullet")
    from avr_nodes import experiments as ex

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "out"
    sets = [a for k, v in SMALL.items() for a in ("--set", f"{k}={v}")]
    rc = ex.main(["--scenario", "cups", "--policies", "turn,random", "--seed", "2", "--episodes-per-class", "1",
                  "--out", str(out), "--workers", "0", "--no-progress", "--no-plots", *sets])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["policies"]) == {"turn", "random"}
    assert summary["policies"]["turn"]["policy"] == "turn" and summary["policies"]["turn"]["episodes"] == 4
    assert not list((tmp_path / "cache").glob("experience/*.npz"))  # no experience base: the plug-in needs none
    turns = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()[1:]]
    turns = [r for r in turns if r.get("setting") == "turn"]
    assert len(turns) == 4
    for r in turns:  # every move of the plug-in's episodes is its 90-degree turn
        assert np.allclose(np.asarray(r["moves"], dtype=float), 90.0), r["moves"]


@pytest.mark.ros
def test_the_viewpoint_policy_node_answers_a_belief_with_the_plugin_move(turn_installed, ros_context):
    from rclpy.parameter import Parameter

    from avr_interfaces import conversions as cv
    from avr_interfaces import topics
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
    from support.nodes_harness import CLASSES, SPACE, synthetic_components
    from support.reliability_harness import START, belief_cloud, bench, episode_msg, uniform_belief

    node = ViewpointPolicyNode(synthetic_components(), context=ros_context,
                               parameter_overrides=[Parameter("policy", value="turn")])
    assert node.params["policy"] == "turn"
    with bench(ros_context, node, (topics.EPISODE, topics.BELIEF), (topics.NEXT_MOVE, topics.ERRORS)) as b:
        p = b.probe
        p.publish(topics.EPISODE, episode_msg(START, seed=3))
        p.publish(topics.BELIEF, belief_cloud(uniform_belief(CLASSES, SPACE), START))
        assert b.spin_until(lambda: len(p.got[topics.NEXT_MOVE.name]) == 1)
        msg = p.got[topics.NEXT_MOVE.name][0]
        assert cv.stamp_of(msg) == START
        np.testing.assert_allclose(cv.msg_to_move(msg, SPACE.dims), [90.0])
        assert not p.errors()


@pytest.mark.ros
def test_the_node_refuses_a_policy_name_nobody_installed(ros_context):
    from rclpy.parameter import Parameter

    from avr_nodes.core.params import ParameterError
    from avr_nodes.nodes.viewpoint_policy import ViewpointPolicyNode
    from support.nodes_harness import synthetic_components

    with pytest.raises(ParameterError, match="policy"):
        ViewpointPolicyNode(synthetic_components(), context=ros_context,
                            parameter_overrides=[Parameter("policy", value="turn")])


def test_a_plugin_named_like_a_builtin_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    from avr_nodes import experiments as ex

    site = install(tmp_path, "avr-clash", {"pyproject.toml": pyproject("avr-clash", "avr_clash",
                                                                      'random = "avr_clash:make"'),
                                           "avr_clash.py": "def make(parts):\n    return None\n"})
    monkeypatch.syspath_prepend(str(site))
    with pytest.raises(PolicyPluginError) as err:
        policy_names()
    message = str(err.value)
    assert "\n" not in message and "'random'" in message and "avr-clash" in message and "rename" in message
    assert policy_spec("random").plugin is False  # the built-ins still build: only the listing is refused
    with pytest.raises(SystemExit) as exc:
        ex.main(["--list-policies"])
    assert str(exc.value) == f"experiment: {message}"


def test_a_plugin_that_cannot_be_imported_is_refused_in_one_line(tmp_path, monkeypatch):
    from avr_nodes import experiments as ex

    site = install(tmp_path, "avr-broken", {"pyproject.toml": pyproject("avr-broken", "avr_broken",
                                                                        'broken = "avr_broken:make"'),
                                            "avr_broken.py": "import avr_no_such_module\n"})
    monkeypatch.syspath_prepend(str(site))
    assert "broken" in policy_names()  # listed without importing it
    with pytest.raises(PolicyPluginError) as err:
        policy_spec("broken")
    message = str(err.value)
    assert "\n" not in message and message.startswith("policy plug-in 'broken' (avr_broken:make from avr-broken) "
                                                      "cannot be loaded: ModuleNotFoundError: ")
    assert "avr_no_such_module" in message and message.endswith("fix or uninstall that package")
    with pytest.raises(SystemExit) as exc:
        ex.main(["--policies", "broken", "--out", str(tmp_path / "out"), "--no-progress"])
    assert str(exc.value) == f"experiment: {message}"


def test_the_planner_takes_a_plugin_policy_name_and_suggests_the_closest(turn_installed, capsys):
    from avr_nodes.nodes.planner.cli import _parse

    ns, _ = _parse(["--policy", "turn"])
    assert ns.policy == "turn"
    with pytest.raises(SystemExit) as e:
        _parse(["--policy", "trun"])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and len(err.splitlines()) == 1
    assert "invalid choice: 'trun'" in err and "did you mean 'turn'?" in err


@pytest.mark.ros
@pytest.mark.sim
def test_the_planner_runs_a_plugin_policy_through_the_graph(turn_installed, tmp_path, monkeypatch, capsys):
    pytest.importorskip("pybullet")
    from avr_nodes.core.scenario import Scenario
    from avr_nodes.nodes.planner import cli

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    # a domain of its own: another test's graph on the run's domain may still be announcing itself
    monkeypatch.setenv("ROS_DOMAIN_ID", str(offset_domain(2)))
    monkeypatch.setattr(cli, "install_signal_handlers", lambda: None)
    scenario = Scenario.load("cups").replace(
        name="tiny", image_width=16, image_height=16, model_azimuth_step_deg=30.0, n_components=4,
        likelihood="gibbs", gibbs_mu=1.0, n_noisy=0, n_particles=120, t_max=3, certainty_threshold=1.0)
    path = scenario.save(tmp_path / "tiny.yaml")
    assert cli.main(["--scenario", str(path), "--policy", "turn", "--episodes", "1", "--no-plots", "--no-progress",
                     "--runs-dir", str(tmp_path / "runs"), "--step-timeout", "30"]) == 0
    out = capsys.readouterr().out
    assert "policy turn" in out and "decision: A" in out, out
    moves = [line.split()[1:3] for line in out.splitlines() if line.strip()[:1] in "23" and "[" in line]
    assert moves == [["[", "+90.0]"], ["[", "+90.0]"]], out  # the plug-in's move at views 2 and 3
