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
from support.ros import TEST_DOMAIN_ID, installed

STRING = "std_msgs/msg/String"


def _lines(text: str) -> list[str]:
    """The lines a user reads: without pybullet's banner and the log lines of the nodes."""
    return [line for line in text.splitlines()
            if line.strip() and not line.startswith(("pybullet build time", "INFO ", "WARNING "))]


def _command(executable: str, *args: str, timeout: float = 120, **extra_env: str) -> subprocess.CompletedProcess[str]:
    env, exe = installed("avr_nodes", executable, domain_id=1 + (TEST_DOMAIN_ID + 41) % 100, **extra_env)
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
    env, _ = installed("avr_nodes", "termination", domain_id=1 + (TEST_DOMAIN_ID + 43) % 100)
    code = _START_UP.format(name="starting_node", action=action)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert _lines(proc.stderr) == ["starting_node: interrupted"], proc.stderr


@pytest.mark.ros
@pytest.mark.sim
def test_the_planner_interrupted_while_it_loads_says_interrupted(tmp_path) -> None:
    env, exe = installed("avr_nodes", "planner", domain_id=1 + (TEST_DOMAIN_ID + 47) % 100)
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
    from support.nodes_harness import quick_cups

    pipe = quick_cups(tmp_path / "cache")
    try:
        pipe.model(), pipe.experience()  # built here, so the planner's run is all episodes
        scenario = pipe.scenario.save(tmp_path / "cups.yaml")
    finally:
        pipe.close()
    env, exe = installed("avr_nodes", "planner", domain_id=1 + (TEST_DOMAIN_ID + 53) % 100)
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
