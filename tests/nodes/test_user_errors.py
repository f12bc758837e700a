"""User errors of the avr commands, fed as a user would: each is one line (two at most: what was wrong, what to do),
with "did you mean" for a misspelt option, no traceback; Ctrl-C says "interrupted" and keeps the finished work."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from avr_nodes import bags as R
from avr_nodes.core.params import CommandParser
from avr_nodes.experiments.cli import build_parser
from avr_nodes.teach.teach import next_command
from support.ros import TEST_DOMAIN_ID, installed, offset_domain

STRING = "std_msgs/msg/String"


def _lines(text: str) -> list[str]:
    """The lines a user reads: without pybullet's banner and the log lines of the nodes."""
    return [line for line in text.splitlines()
            if line.strip() and not line.startswith(("pybullet build time", "INFO ", "WARNING "))]


def _command(executable: str, *args: str, timeout: float = 120, **extra_env: str) -> subprocess.CompletedProcess[str]:
    env, exe = installed("avr_nodes", executable, domain_id=offset_domain(41), **extra_env)
    return subprocess.run([str(exe), *args], env=env, capture_output=True, text=True, timeout=timeout)


def _broken_object_set(tmp_path: Path) -> Path:
    path = tmp_path / "broken_set.yaml"
    path.write_text("name: broken\nclasses: [a, b\n")  # an unclosed list
    return path


# ------------------------------------------------------------------------------------------- options
def test_the_shared_parser_names_the_closest_option_and_choice(capsys) -> None:
    p = CommandParser(prog="cmd")
    p.add_argument("--episodes", type=int)
    p.add_argument("--policy", choices=["rl", "random", "info_gain"])
    for argv, hint in ((["--epsiodes", "3"], "did you mean '--episodes'?"),
                       (["--episodes=3", "--polcy=rl"], "did you mean '--policy'?"),
                       (["--policy", "randon"], "did you mean 'random'?")):
        with pytest.raises(SystemExit) as exc:
            p.parse_args(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert _lines(err) == [err.strip()] and hint in err and "(see cmd --help)" in err, err
    with pytest.raises(SystemExit):
        p.parse_args(["--zzzzzz"])
    assert "did you mean" not in capsys.readouterr().err  # nothing close: no guess


def test_experiment_suggests_the_option(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--episodes-per-clss", "2"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(_lines(err)) == 1 and "did you mean '--episodes-per-class'?" in err, err


@pytest.mark.parametrize(("executable", "args", "hint"), [
    ("planner", ["--epsiodes", "3"], "--episodes"),
    ("teach", ["--out", "x", "--scenaro", "cups"], "--scenario"),
    ("replay", ["some_bag", "--scenaro", "cups"], "--scenario"),
    ("reach", ["--arm-config", "panda_turntable", "--step-degs", "5"], "--step-deg"),
    ("experiment", ["--epsiodes-per-class", "2"], "--episodes-per-class"),
])
def test_a_misspelt_option_of_a_command_is_one_line_with_the_closest(executable, args, hint) -> None:
    proc = _command(executable, *args)
    assert proc.returncode == 2, proc.stderr
    lines = _lines(proc.stderr)
    assert len(lines) == 1 and f"did you mean '{hint}'?" in lines[0], proc.stderr
    assert lines[0].startswith(f"{executable}: ") and "Traceback" not in proc.stderr


# ------------------------------------------------------------------------------------------- object sets
@pytest.mark.sim
def test_a_broken_object_set_file_is_one_line_naming_the_file_for_teach(tmp_path) -> None:
    broken = _broken_object_set(tmp_path)
    proc = _command("teach", "--set", f"object_set={broken}", "--out", str(tmp_path / "bag"), "--no-progress")
    lines = _lines(proc.stderr)
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert str(broken) in lines[0] and "line 3, column 1" in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.sim
def test_a_broken_object_set_file_is_one_line_naming_the_file_and_the_field_for_the_planner(tmp_path) -> None:
    from avr_nodes.core.scenario import scenario_file

    sets = tmp_path / "sets"
    sets.mkdir()
    (sets / "missing_mesh.yaml").write_text("name: broken\nclasses:\n  - {name: a, mesh: nothere.obj, size_m: 0.1}\n")
    scenario = tmp_path / "scenario.yaml"
    text = scenario_file("cups").read_text()
    assert "object_set: cups" in text
    scenario.write_text(text.replace("object_set: cups", f"object_set: {sets / 'missing_mesh.yaml'}"))
    proc = _command("planner", "--scenario", str(scenario), "--no-record", "--no-plots", "--no-progress",
                    "--cache-dir", str(tmp_path / "cache"))
    lines = [line for line in _lines(proc.stderr) if not line.startswith("planner: scenario")]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "missing_mesh.yaml" in lines[0] and "field 'mesh'" in lines[0] and "Traceback" not in proc.stderr


# ------------------------------------------------------------------------------------------- replay
def _cups_bag(path: Path) -> Path:
    with R.BagWriter(path, [R.TopicSpec("/avr/episode", STRING)], custom_data={"scenario": "cups"}):
        pass
    return path


def test_replay_with_another_scenario_than_the_bag_names_the_settings_and_the_command(tmp_path) -> None:
    bag = _cups_bag(tmp_path / "cups_run")
    proc = _command("replay", str(bag), "--scenario", "figures")
    lines = _lines(proc.stderr)
    assert proc.returncode == 2 and len(lines) == 2, proc.stderr
    assert "recorded with scenario cups, not figures" in lines[0] and "object_set: 'cups' / 'figures'" in lines[0]
    assert f"replay {bag} --scenario cups" in lines[1] and "Traceback" not in proc.stderr


# ------------------------------------------------------------------------------------------- teach's hint
def test_teach_hint_carries_the_scenario_and_every_set_option() -> None:
    hint = next_command(Path("bags/my set"), "my_scenario.yaml", ["object_set=my.yaml", "dims=1"])
    assert hint == ("build_model --from-bag 'bags/my set' --scenario my_scenario.yaml --set object_set=my.yaml "
                    "--set dims=1 --out MODEL.npz")
    assert next_command(Path("b"), "cups", []) == "build_model --from-bag b --scenario cups --out MODEL.npz"


# ------------------------------------------------------------------------------------------- Ctrl-C
_START_UP = """
import os, signal, sys
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from avr_nodes.nodes.common import run_single

def {name}():
    {action}
    node = Node("{name}")
    node.create_publisher(String, "x", 1)
    return node

run_single({name}, ["{name}"])
"""


@pytest.mark.ros
@pytest.mark.parametrize("action", [
    "os.kill(os.getpid(), signal.SIGINT)",  # Ctrl-C while the node is made
    "rclpy.get_default_context().shutdown()",  # what the signal does to rcl: "rcl node's context is invalid"
])
def test_a_node_interrupted_while_it_starts_says_interrupted(action) -> None:
    env, _ = installed("avr_nodes", "termination", domain_id=offset_domain(43))
    code = _START_UP.format(name="starting_node", action=action)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert _lines(proc.stderr) == ["starting_node: interrupted"], proc.stderr


@pytest.mark.ros
@pytest.mark.sim
def test_the_planner_interrupted_while_it_loads_says_interrupted(tmp_path) -> None:
    env, exe = installed("avr_nodes", "planner", domain_id=offset_domain(47))
    proc = subprocess.Popen([str(exe), "--cache-dir", str(tmp_path / "cache"), "--no-record", "--no-plots",
                             "--no-progress"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # a fresh cache: the model is built now
            if "loading the object model" in line:
                break
        time.sleep(1.0)  # inside the build (or the start of the nodes after it): either is "while it starts"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "RCLError" not in err and "planner: interrupted" in err, err[-3000:]


@pytest.mark.ros
@pytest.mark.sim
@pytest.mark.slow
def test_the_planner_on_ctrl_c_prints_the_summary_and_keeps_the_plots(tmp_path) -> None:
    from support.nodes_harness import quick_cups_file

    scenario = quick_cups_file(tmp_path / "cache", tmp_path / "cups.yaml")  # the planner's run is all episodes
    env, exe = installed("avr_nodes", "planner", domain_id=offset_domain(53))
    plots = tmp_path / "plots"
    proc = subprocess.Popen([str(exe), "--scenario", str(scenario), "--cache-dir", str(tmp_path / "cache"),
                             "--mode", "evaluate", "--episodes", "200", "--out", str(plots), "--no-record",
                             "--no-progress"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: list[str] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 240
        rows = 0
        for line in proc.stdout:  # after episode 0 has decided, in the first view of episode 1
            seen.append(line)
            if line.startswith("episode 1 ("):
                rows = 1
            elif rows:
                rows += 1
            if rows == 3 or time.monotonic() > deadline:  # the heading, the table's header, the first row
                break
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = "".join(seen) + out
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "planner: interrupted" in err, err[-3000:]
    assert "\nsummary: 200 episodes" in out and "(interrupted: " in out, out[-3000:]
    written = sorted(p.name for p in plots.glob("*/episode_*.png"))
    assert written[:1] == ["episode_000.png"], (written, out[-3000:])
    assert "episode_001.png" in written and "episode 1 (seed 1) interrupted after" in out, (written, out[-3000:])


# ------------------------------------------------------------------------------- scenario keys as node parameters
def test_scenario_keys_of_the_command_line_and_the_parameter_file_become_scenario_overrides(tmp_path) -> None:
    from avr_nodes.nodes import overrides

    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters: {t_max: 4, step_timeout: 9.0, object_set: sets/blocks.yaml}\n")
    args = ["--ros-args", "-p", "certainty_threshold:=0.3", "-p", "planner:t_max:=1", "-p", "step_timeout:=5.0",
            "-p", "object_set:=my.yaml"]
    got = overrides.scenario_overrides(args, params)
    # -p wins over the file; node parameters (step_timeout) are no scenario key; a file relative to where it is given
    assert got == {"t_max": 1, "certainty_threshold": 0.3, "object_set": str(Path("my.yaml").resolve())}
    assert overrides.scenario_overrides([], params) == {"t_max": 4,
                                                        "object_set": str(tmp_path / "sets" / "blocks.yaml")}
    assert overrides.scenario_overrides(["-p", "t_max:=1"]) == {}  # not after --ros-args: no ROS argument


@pytest.mark.ros
def test_a_scenario_key_a_node_would_ignore_is_refused_in_one_line() -> None:
    import rclpy

    from avr_nodes.core.params import ParameterError
    from avr_nodes.nodes.termination import TerminationNode
    from support.nodes_harness import synthetic_components

    parts = synthetic_components(t_max=5)
    parts.scenario_params = {"t_max": 5, "certainty_threshold": 0.9}
    parts.settings["scenario"] = "synthetic"
    for args, refused in ((["-p", "t_max:=1", "-p", "certainty_threshold:=0.9"], True),
                          (["-p", "t_max:=5", "-p", "certainty_threshold:=0.9"], False)):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, args=["--ros-args", *args], domain_id=TEST_DOMAIN_ID)
        try:
            if refused:
                with pytest.raises(ParameterError) as err:
                    TerminationNode(parts, context=ctx)
                text = str(err.value)
                assert "\n" not in text and text.startswith("termination: scenario key(s) t_max:=1 (it runs 5)")
                assert "certainty_threshold" not in text and "-p scenario:=FILE" in text
            else:
                TerminationNode(parts, context=ctx).destroy_node()  # the values its scenario holds: taken
        finally:
            rclpy.shutdown(context=ctx)


@pytest.mark.ros
@pytest.mark.sim
def test_the_planner_honours_scenario_keys_given_as_parameters(tmp_path) -> None:
    small = ["-p", "model_azimuth_step_deg:=10", "-p", "n_particles:=144", "-p", "n_noisy:=4"]
    proc = _command("planner", "--episodes", "1", "--policy", "random", "--no-plots", "--no-record",
                    "--no-progress", "--cache-dir", str(tmp_path / "cache"), "--ros-args", *small,
                    "-p", "certainty_threshold:=0.3", "-p", "t_max:=1", timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = _lines(proc.stdout)
    assert "certainty_threshold=0.3" in out[0] and "t_max=1" in out[0]
    decision = next(line for line in out if line.startswith("decision:"))
    assert "after 1 view " in decision and "threshold" in decision  # cups at 0.9 / t_max 10 takes more views
    proc = _command("planner", "--episodes", "1", "--no-record", "--ros-args", "-p",
                    f"object_set:={tmp_path / 'missing.yaml'}", timeout=120)
    assert proc.returncode == 2 and len(_lines(proc.stderr)) == 1 and "missing.yaml" in proc.stderr, proc.stderr


def test_the_mismatch_refusal_stays_short_with_long_settings() -> None:
    import re

    from avr_interfaces import conversions as cv
    from avr_nodes.nodes.consistency import MAX_DIFFERENCES, GraphCheck, fingerprint

    ours = {"classes": [f"class_{i}" for i in range(10)], **{f"s{i}": i for i in range(10)}}
    theirs = {"classes": [f"other_{i}" for i in range(10)], **{f"s{i}": i + 1 for i in range(10)}}
    check = GraphCheck({"feature_extractor": ours}, {})
    check.add(cv.NodeInfo("feature_extractor", "feature_extractor", "figures", fingerprint(theirs), theirs))
    text = check.refusal("cups")
    assert text is not None and len(text) < 1200, text
    head, *settings, more, fix = text.splitlines()
    assert head.endswith("no episode started:") and len(settings) == MAX_DIFFERENCES, text
    assert all(re.fullmatch(r"  feature_extractor: [\w.]+: ours .+ / theirs .+", line) and len(line) < 200
               for line in settings), settings
    assert "  feature_extractor: s0: ours 0 / theirs 1" in settings
    assert more == f"  feature_extractor: and {11 - MAX_DIFFERENCES} more setting(s)"
    classes = next(line for line in settings if ": classes: " in line)
    assert '/ theirs ["other_0", "other_1", ' in classes and '"other_9"' not in classes  # cut, not 10 names
    assert fix.startswith("fix: `planner --scenario figures`"), fix  # the one node announced runs figures


def test_the_step_table_is_explained_once_and_the_summary_names_the_object_set() -> None:
    from types import SimpleNamespace

    import numpy as np

    from avr_nodes.nodes.planner.cli import run_label
    from avr_nodes.nodes.planner.report import StepPrinter, print_summary, views_text

    lines: list[str] = []
    table = StepPrinter(lines.append)
    for episode in range(2):
        table.started(SimpleNamespace(episode=episode, seed=episode, mode="recognize", true_class=None,
                                      start_pose=np.array([10.0])))
    legends = [line for line in lines if line.startswith("the tables below: t: the view")]
    assert len(legends) == 1 and lines[0] == legends[0] and "reflected: " in legends[0] and "executed: " in legends[0]
    assert "true class" not in legends[0]  # recognize mode's table has no such column
    assert views_text(1) == "1 view" and views_text(2) == "2 views"
    parts = SimpleNamespace(scenario="cups", scenario_params={"object_set": "/x/my_sets/blocks.yaml"})
    assert run_label(parts) == "scenario cups, object set blocks"  # type: ignore[arg-type]
    done = SimpleNamespace(steps=[1], travel_rad=None, true_class=None, decision=SimpleNamespace(class_name="plain"))
    lines.clear()
    print_summary([done], lines.append, label=run_label(parts))  # type: ignore[list-item]
    assert lines[-1].endswith("decisions: plain x1 (scenario cups, object set blocks)"), lines


def test_the_mismatch_refusal_names_the_planner_command_when_most_nodes_agree_on_another_scenario() -> None:
    from avr_interfaces import conversions as cv
    from avr_nodes.core.scenario import scenario_file
    from avr_nodes.nodes.consistency import ROLES, GraphCheck, fingerprint, planner_command

    ours, theirs = {"classes": ["A1", "A2"]}, {"classes": ["F1", "F2"]}
    argv = ["--coordinator-only", "--scenario", "cups", "--episodes", "3", "--ros-args", "-p", "t_max:=2"]
    for n_wrong in (4, 3, 2, 1):
        check = GraphCheck({role: ours for role in ROLES}, {"fixed_elevation_deg": 20.0})
        for i, role in enumerate(ROLES):
            settings, scenario = (theirs, "figures") if i < n_wrong else (ours, "cups")
            check.add(cv.NodeInfo(role, role, scenario, fingerprint(settings), settings))
        text = check.refusal("cups", planner_argv=argv)
        assert text is not None and "Start every node alike" not in text, text  # no generic advice
        lines = text.splitlines()
        assert len(lines) == 1 + n_wrong + 1, text  # the heading, one line per setting, the command
        assert all(f"  {role}: classes: ours [\"A1\", \"A2\"] / theirs [\"F1\", \"F2\"]" in lines
                   for role in ROLES[:n_wrong]), text
        if n_wrong > 2:  # most nodes run figures: the planner's command, with the user's other options
            assert lines[-1].startswith("fix: `planner --scenario figures --coordinator-only --episodes 3` ("), text
        else:  # most run cups: the differing nodes, restarted on the planner's scenario file
            assert lines[-1].startswith(f"fix: restart {', '.join(sorted(ROLES[:n_wrong]))} on the planner's scenario"), text
            assert all(f"`ros2 run avr_nodes {role} --ros-args --params-file {scenario_file('cups')}`" in lines[-1]
                       for role in ROLES[:n_wrong]) and "planner --scenario" not in text, text
    # the issue's case: every node runs figures (the simulator too), the planner alone is at cups
    check = GraphCheck({role: ours for role in ROLES}, {"fixed_elevation_deg": 20.0})
    for role in ROLES:
        check.add(cv.NodeInfo(role, role, "figures", fingerprint(theirs), theirs))
    check.add(cv.NodeInfo("simulator", "simulator", "", "f", {"fixed_elevation_deg": 30.0}))
    text = check.refusal("cups") or ""
    assert "  simulator: fixed_elevation_deg: ours 20.0 / theirs 30.0" in text.splitlines(), text
    assert text.splitlines()[-1] == "fix: `planner --scenario figures` (most nodes, 5 of 5, agree on scenario 'figures')"
    # nodes that name the planner's own scenario but run other settings: the nodes are restarted, not the planner
    check = GraphCheck({role: ours for role in ROLES}, {})
    for role in ROLES:
        check.add(cv.NodeInfo(role, role, "cups", fingerprint(theirs), theirs))
    assert "fix: restart " in (check.refusal("cups") or "")
    assert planner_command("figures", ["--params-file=x.yaml", "--policy", "random", "--scenario=cups"]) == \
        "planner --scenario figures --policy random"


@pytest.mark.ros
@pytest.mark.sim
def test_a_node_started_on_its_own_applies_the_scenario_keys_it_is_given(tmp_path, monkeypatch) -> None:
    pytest.importorskip("pybullet")
    import rclpy

    from avr_nodes.core.scenario import Scenario
    from avr_nodes.nodes.termination import TerminationNode

    monkeypatch.setenv("AVR_CACHE_DIR", str(tmp_path / "cache"))
    small = Scenario.load("cups").replace(model_azimuth_step_deg=30.0, n_particles=144, n_noisy=2, t_max=5)
    scenario = small.save(tmp_path / "small.yaml")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "-p", f"scenario:={scenario}", "-p", "t_max:=2", "-p",
                                  "certainty_threshold:=0.5"], domain_id=TEST_DOMAIN_ID)
    try:
        node = TerminationNode(context=ctx)
        assert (node.parts.termination.t_max, node.parts.termination.threshold) == (2, 0.5)
        assert node.node_info.settings["t_max"] == 2  # announced as it runs: the planner compares that
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
