"""The fenced blocks of README.md and docs/*.md, and how to run each one
(``tests/docs/test_docs_commands.py``).

Every fenced block but a diagram has an entry in :data:`BLOCKS`, keyed by its file and a fingerprint
of its text: editing a block makes the test fail until its entry here is updated, so the list stays
in step with the docs. An entry says how the block runs in a small size (:class:`Shell`,
:class:`Python`, :class:`Synopsis`, :class:`Yaml`) or why CI does not run it (:class:`NotInCI`, with
the test that covers it instead, if any).

In the docs an executable name alone (``experiment ...``, ``ros2_run.py avr_nodes X``, ``ros2 run
avr_nodes X``) stands for ``.venv/bin/python tools/ros2_run.py avr_nodes X`` (README.md, "Commands
in these docs").
"""
from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: the pages whose blocks are listed
PAGES = ("README.md", *sorted(f"docs/{p.name}" for p in (REPO / "docs").glob("*.md")))
#: fence languages that are no command, snippet or data (diagrams)
SKIPPED_LANGUAGES = ("mermaid",)
#: the runner every documented command goes through
RUN = ".venv/bin/python tools/ros2_run.py"
#: the project's executables, which the docs name alone
EXECUTABLES = ("experiment", "planner", "teach", "build_model", "replay", "reach", "viewpoint_driver",
               "feature_extractor", "belief_fusion", "viewpoint_policy", "termination")
#: small scenario settings for a run in seconds (a 10-degree model grid, few particles, one training episode)
SMALL = {"model_azimuth_step_deg": 10, "n_particles": 144, "n_train_episodes": 1, "t_max": 3, "n_noisy": 4}
SMALL_SET = " ".join(f"--set {k}={v}" for k, v in SMALL.items())
SMALL_P = " ".join(f"-p {k}:={v}" for k, v in SMALL.items())


@dataclass(frozen=True)
class Block:
    page: str
    line: int  # of the opening fence
    language: str
    text: str

    @property
    def key(self) -> str:
        return f"{self.page}#{hashlib.sha1(self.text.encode()).hexdigest()[:10]}"

    def commands(self) -> list[str]:
        """The block's shell commands: continuations joined, comments and blank lines left out."""
        joined = re.sub(r"\s*\\\n\s*", " ", self.text)
        out = []
        for line in joined.splitlines():
            line = re.sub(r"(^|\s)#.*$", "", line).strip()
            if line:
                out.append(line)
        return out


def blocks(page: str) -> list[Block]:
    """The fenced blocks of ``page`` (also indented ones inside a list), diagrams left out."""
    lines = (REPO / page).read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = re.match(r"^(\s*)```(\w*)\s*$", lines[i])
        if m:
            indent, j = len(m.group(1)), i + 1
            while j < len(lines) and not re.match(r"^\s*```\s*$", lines[j]):
                j += 1
            if m.group(2) not in SKIPPED_LANGUAGES:
                text = "\n".join(line[indent:] for line in lines[i + 1:j])
                out.append(Block(page, i + 1, m.group(2), text))
            i = j
        i += 1
    return out


def all_blocks() -> list[Block]:
    return [b for page in PAGES for b in blocks(page)]


def expand(command: str) -> str:
    """A documented command as it runs: the short forms of the project's executables through the
    runner."""
    command = re.sub(r"^ros2 run (\S+) (\S+)", rf"{RUN} \1 \2", command)
    command = re.sub(r"^(?:\S*/)?ros2_run\.py ", f"{RUN} ", command)
    word = command.split(" ", 1)[0]
    if word in EXECUTABLES:
        command = f"{RUN} avr_nodes {command}"
    return command


# -- how a block runs
# -----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Shell:
    """Each documented command runs in a small size: ``runs[i]`` runs the block's i-th command,
    ``{cmd}`` (it must start with it: the command as documented, its short form expanded, ``subs``
    applied: a placeholder such as DIR or my_arm.yaml replaced), then options appended for the small
    size (for argparse the last of a repeated option wins), or says with :func:`skip` why it is not
    run. ``{tmp}`` is the test's temp dir, ``{small_set}`` / ``{small_p}`` the small scenario
    settings as ``--set`` / ``-p``. ``expect`` a text each run's output holds."""

    runs: tuple[str, ...]
    subs: tuple[tuple[str, str], ...] = ()
    expect: tuple[str, ...] = ()
    timeout: float = 120.0


@dataclass(frozen=True)
class Python:
    """The snippet runs as a script, with the workspace sourced (``source
    ros2_ws/install/setup.bash``, what the docs ask), after ``prelude`` (what the snippet assumes:
    its ``ctx``, files) and before ``check``."""

    prelude: str = ""
    check: str = ""
    subs: tuple[tuple[str, str], ...] = ()
    expect: tuple[str, ...] = ()


@dataclass(frozen=True)
class Synopsis:
    """A usage line: ``command --help`` runs and names every option of the block."""

    command: str


@dataclass(frozen=True)
class Yaml:
    """A YAML example: it parses, and ``top`` are its top-level keys (or list items' keys)."""

    top: tuple[str, ...] = ()


@dataclass(frozen=True)
class NotInCI:
    """Not run in CI, for ``reason``; ``covered_by`` the test that runs what it documents, if any.
    """

    reason: str
    covered_by: str = ""


Entry = Shell | Python | Synopsis | Yaml | NotInCI


#: a Shell run that is not run, with its reason
def skip(reason: str) -> str:
    return f"# not run: {reason}"


NO_ROS_APT = ("needs ROS 2 Jazzy from apt and root (rosdep, apt); CI runs the same graph from the wheels "
              "(`make demo`, tools/ros2_run.py)")

BLOCKS: dict[str, Entry] = {
    # -- README.md
    "README.md#0fb31df5d4": Shell(runs=(
        "{cmd} ARGS=\"--episodes 1 --no-plots --no-progress --runs-dir {tmp}/runs --ros-args {small_p}\"",
        skip("CI runs `make test` itself (.ci/run); inside the suite it would run the suite again"))),
    "README.md#59f3bf1ca2": NotInCI(NO_ROS_APT),
    # -- docs/architecture.md: an excerpt of the interface, checked against the code
    "docs/architecture.md#0f8be23554": Python(
        prelude="from typing import Protocol\nimport numpy as np\nfrom avr_nodes.core.types import PoseSpace\n",
        check="from avr_nodes.core import protocols\n"
              "for name in ('reset', 'move', 'true_pose'):\n"
              "    assert hasattr(protocols.Environment, name), name\n"
              "print('ok')\n", expect=("ok",)),
    # -- docs/bags.md
    "docs/bags.md#6623fb2c9b": Python(
        prelude="from pathlib import Path\nruns_dir = Path('{tmp}/bags_snippet')\n",
        check="assert summary.path is not None and (summary.path / 'metadata.yaml').is_file(), summary\n"
              "rclpy.shutdown(context=ctx)\nprint('bag', summary.path)\n", expect=("bag ",)),
    "docs/bags.md#e230c682b5": Shell(
        runs=("{cmd}",),
        subs=((" [--scenario S] [--rate R] [--episode K] [--namespace NS] [--atol A]", ""), ("BAG", "{bag}")),
        expect=("replay",)),
    # -- docs/cluster.md
    "docs/cluster.md#b2ba57c4be": Synopsis("experiment"),
    "docs/cluster.md#d9d5c33529": NotInCI(
        "starts a Ray head on fixed port 6379 and stops every Ray process of the user (`ray stop`); the test runs "
        "its lines as written on a free port and stops its own processes by pid",
        covered_by="tests/experiments/test_ray_backend.py::"
                   "test_the_single_machine_recipe_of_docs_cluster_md_runs_as_written"),
    "docs/cluster.md#57adae00b6": NotInCI(
        "needs two machines; the same two-node run on one machine (a second raylet on loopback)",
        covered_by="tests/experiments/test_ray_backend.py"),
    # -- docs/graph.md
    "docs/graph.md#32cbe1f59a": Synopsis("planner"),
    "docs/graph.md#01f797cb37": NotInCI(
        "a sketch: '...' stands for the rest of the scenario's simulator parameters "
        "(Components.simulator_ros_args()); the same six processes are started by the test",
        covered_by="tests/nodes/test_nodes_processes.py"),
    # -- docs/gym.md
    "docs/gym.md#757031e007": Python(
        prelude=f"SMALL = {SMALL!r}\n",
        subs=(('scenario="cups")', 'scenario="cups", overrides=SMALL)'),),
        check="assert env.observation_space.contains(obs) or isinstance(obs, dict), obs\nprint('stepped', reward)\n",
        expect=("stepped",)),
    "docs/gym.md#f12bd27f0e": NotInCI("installs stable-baselines3 and PyTorch (a few GB) into a venv of its own"),
    "docs/gym.md#6eba6b48c5": NotInCI("needs stable-baselines3 (not in the project's lock) and 50,000 steps"),
    # -- docs/plugins.md: the example package (tests/plugins writes, installs and runs it from the page)
    "docs/plugins.md#5a0a924d85": NotInCI(
        "the example package's pyproject.toml (a file, not a command); the test writes it from this page and "
        "installs it", covered_by="tests/plugins/test_policy_plugins.py"),
    "docs/plugins.md#e48d8ab113": Python(
        check="from avr_nodes.core.policy import PolicyParts\n"
              "from avr_nodes.core.types import Belief, PoseSpace\n"
              "b = Belief(('a',), np.zeros(2, dtype=np.int64), np.zeros((2, 1)), np.full(2, 0.5), PoseSpace(dims=1))\n"
              "print('move', make_policy(PolicyParts('turn')).select(b, np.random.default_rng(0)))\n",
        expect=("move [90.]",)),
    "docs/plugins.md#6b4a786a8d": NotInCI(
        "installs the example package (a folder the page describes) and starts a node that runs until stopped; "
        "the test installs the same package with the same pip options into a temporary folder and runs "
        "experiment --list-policies, experiment --policies turn and the viewpoint_policy node",
        covered_by="tests/plugins/test_policy_plugins.py"),
    # -- docs/policy.md
    "docs/policy.md#cdf6086085": Shell(runs=(
        "{cmd} --episodes-per-class 1 --kernel-widths 2 --gammas 0 {small_set} --no-progress --no-plots",),
        subs=(("DIR", "{tmp}/policy"),), expect=("wrote",)),
    # -- docs/reliability.md
    "docs/reliability.md#b93ccf96f7": NotInCI(
        "needs a keystore made with openssl; the refusal it documents is tested",
        covered_by="tests/reliability/test_reliability_security.py"),
    # -- docs/views.md
    "docs/views.md#731add4a37": Shell(runs=(
        "{cmd} --episodes-per-class 1 --policies random {small_set} --no-progress --no-plots",),
        subs=(("DIR", "{tmp}/views"),), expect=("wrote",)),
    # -- docs/your-arm.md
    "docs/your-arm.md#d21ff9267d": Python(
        subs=(('"my_arm.yaml"', '"avr_nodes/config/arms/panda_turntable.yaml"'),
              ("(10, 30, 50, 80)", "(30,)"), ("range(0, 360, 30)", "range(0, 360, 120)")),
        expect=(" 30 ",)),
    "docs/your-arm.md#4b3691ee4d": Yaml(top=("reach",)),
    "docs/your-arm.md#3a4542df0f": Shell(runs=(
        "{cmd} --step-deg 45 --radii 2 --restarts 0 --budget 4 --bearings 2 --distances 2 --search-step-deg 90 "
        "--no-collision --out {tmp}/reach1.png --no-progress",
        "{cmd} --step-deg 45 --radii 2 --restarts 0 --no-collision --out {tmp}/reach2.png --no-progress"),
        subs=(("my_arm.yaml", "avr_nodes/config/arms/iiwa_fixed.yaml"),), expect=("reachable:",)),
    "docs/your-arm.md#83ff0d5b58": Yaml(top=("planning_scene", "motion")),
    "docs/your-arm.md#33fef66232": NotInCI(
        "needs your arm's controller and camera driver; the same driver and graph against avr_sim's stand-in robot "
        "run in `make demo` (robot layout)", covered_by="tests/arm"),
    # -- docs/your-objects.md
    "docs/your-objects.md#2538116826": Yaml(top=("name", "classes")),
    "docs/your-objects.md#c66116c08b": Shell(runs=(
        "{cmd} --episodes-per-class 1 --policies random --set model_azimuth_step_deg=30 --set n_particles=144 "
        "--set t_max=2 --no-progress --no-plots",),
        subs=(("my_sets/blocks.yaml", "tests/objects/data/blocks.yaml"), ("out/blocks", "{tmp}/blocks")),
        expect=("wrote",)),
    "docs/your-objects.md#dc9fa0285e": Shell(runs=(
        "{cmd} {small_set} --no-progress",
        "{cmd} {small_set} --no-progress",
        "{cmd} {small_set} --set n_train_episodes=1 --episodes-per-class 1 --policies random --no-progress "
        "--no-plots"),
        subs=(("bags/cups_taught", "{tmp}/bags/cups_taught"), ("models/cups_taught.npz", "{tmp}/cups_taught.npz"),
              ("out/taught", "{tmp}/taught")),
        expect=("wrote",)),
    "docs/your-objects.md#893d905d15": Synopsis("experiment"),
    "docs/your-objects.md#2a8b8ad375": NotInCI("the first lines of a manifest (data, not a command)",
                                               covered_by="tests/view_sets/test_view_set_reader.py"),
    "docs/your-objects.md#c677a8215a": NotInCI("two refusals a view set can give (output, not a command)",
                                               covered_by="tests/view_sets/test_view_set_reader.py"),
    "docs/your-objects.md#fc61047b7a": NotInCI("needs COIL-100, which is not on this machine (downloaded by hand)",
                                               covered_by="tests/view_sets/test_view_set_experiment.py"),
    "docs/your-objects.md#e416718114": NotInCI("needs a view-set scenario file of your own (photographs)",
                                               covered_by="tests/view_sets/test_view_set_graph.py"),
}
