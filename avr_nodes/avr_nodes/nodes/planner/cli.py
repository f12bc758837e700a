"""``planner``: the coordinator of the active recognition loop, and the one command a user runs.

The command line and the run: parse the options, bring up the graph (or only the coordinator), record the
run into a bag, run the episodes and print their tables, and in train mode turn the episodes into the
experience base (Eq. 19, ``core.training``) that recognize runs load.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rclpy.parameter import Parameter

from avr_nodes.bags.layout import default_bag_path
from avr_nodes.bags.recorder import Recorder, add_recording_arguments, install_signal_handlers, run_recorder
from avr_nodes.bags.retention import prune
from avr_nodes.core import progress
from avr_nodes.core.arm_config import ArmConfigError, load_arm_config
from avr_nodes.core.experience import ExperienceBase
from avr_nodes.core.files import FileWriteError, check_writable_dir
from avr_nodes.core.labels import run_label as scenario_label
from avr_nodes.core.params import CommandParser
from avr_nodes.core.policy import policy_arg

from .. import components, overrides
from ..common import ParameterError, describe, ensure_local_discovery, init_ros
from .arm_layout import LAYOUTS, arm_view_overrides, make_robot_nodes, use_layout
from .bringup import GraphSpinner, effective_policy, make_graph_nodes
from .coordinator import MODES, PlannerNode, StepError
from .outcome import EpisodeList, FailedEpisode
from .records import GraphEpisode
from .report import Printer, StepPrinter, console, plot_episode, print_decision, print_failure, print_summary

log = logging.getLogger(__name__)
#: the in-process graph of a plain ``planner`` run (``make demo`` passes ``--layout robot``)
DEFAULT_LAYOUT = "simulator"


def run(planner: PlannerNode, episodes: int, seed: int, mode: str, out: Path | None,
        printer: Printer = console, overwrite: bool = False, scenario: str = "cups") -> EpisodeList:
    """Run ``episodes`` episodes, print each step as it happens and the decision, write PNGs into ``out``.

    A failed episode (StepError: a timeout, a node's error) is printed with its reason after the steps it had,
    and the run goes on with the next one, once the graph is complete again (if it is not, the remaining
    episodes are not run). Returns the completed episodes; ``.failures`` the failed ones.
    """
    results = EpisodeList()
    planner.keep_images = out is not None  # the camera images only for the plots
    planner.wait_for_graph()
    table = StepPrinter(printer)
    try:
        _run_episodes(planner, episodes, seed, mode, out, printer, table, results)
    except (KeyboardInterrupt, SystemExit, RCLError) as err:  # Ctrl-C, SIGTERM: keep the finished episodes' work
        if isinstance(err, RCLError) and planner.context.ok():
            raise  # the context is still up: a real error, not an interrupt
        _keep_interrupted(planner, episodes, mode, out, printer, table, results)
        if isinstance(err, SystemExit):
            raise
        raise KeyboardInterrupt from None
    if mode == "train":  # every train episode runs to T_max: the summary says what was collected
        if results:
            base = experience_from_results(results, planner.parts.gamma, planner.parts.experience_config,
                                          planner.parts.termination.threshold)
            path = save_training(planner.parts, base, overwrite)
            printer(f"experience base written: {path}")
            printer(train_summary(len(results), len(results.failures), base.size, path, scenario))
        else:
            printer(train_summary(0, len(results.failures), 0, None, scenario))
    elif episodes > 1:
        print_summary(results, printer, results.failures, results.not_run,
                      label=run_label(planner.parts))
    return results


def _run_episodes(planner: PlannerNode, episodes: int, seed: int, mode: str, out: Path | None, printer: Printer,
                  table: StepPrinter, results: EpisodeList) -> None:
    """The episodes of :func:`run`, each appended to ``results`` (or its failures) as it ends."""
    threshold = planner.parts.termination.threshold
    for i in range(episodes):
        table.current = None
        try:
            res = planner.run_episode(i, seed + i, mode, observer=table)
        except StepError as err:
            steps = () if table.current is None else tuple(table.current.steps)
            failed = FailedEpisode(i, seed + i, str(err), steps)
            results.failures.append(failed)
            print_failure(failed, printer)
            if i + 1 < episodes and not _graph_complete(planner, printer):
                results.not_run = episodes - i - 1
                break
            continue
        print_decision(res, printer)
        results.append(res)
        if out is not None:
            png = plot_episode(res, out / f"episode_{i:03d}.png", planner.parts.class_names, threshold)
            printer(f"plot: {png}")
            res.drop_images()
        if mode != "train":  # training needs every belief for the experience base; recognition only the summary
            res.drop_beliefs()


def _keep_interrupted(planner: PlannerNode, episodes: int, mode: str, out: Path | None, printer: Printer,
                      table: StepPrinter, results: EpisodeList) -> None:
    """After Ctrl-C: the plot of the episode it cut short (its views so far) and the summary of the finished ones."""
    current = table.current
    finished = {r.episode for r in results} | {f.episode for f in results.failures}
    if current is not None and current.episode not in finished and current.steps:
        printer(f"episode {current.episode} (seed {current.seed}) interrupted after {len(current.steps)} view(s)")
        if out is not None and all(s.belief is not None for s in current.steps):
            try:
                png = plot_episode(current, out / f"episode_{current.episode:03d}.png", planner.parts.class_names,
                                   planner.parts.termination.threshold)
                printer(f"plot: {png}")
            except (OSError, ValueError) as err:
                log.warning("the plot of the interrupted episode %d was not written: %s", current.episode, err)
    if mode == "train":
        printer(f"train summary: interrupted after {len(results)} episode(s) completed; no experience base written "
                "(run the training again)")
        return
    not_run = episodes - len(results) - len(results.failures)
    print_summary(results, printer, results.failures, not_run, label=run_label(planner.parts))
    printer(f"(interrupted: {len(results)} of {episodes} episode(s) completed)")


def run_label(parts: components.Components) -> str:
    """'scenario cups, object set blocks': what a summary ran (the object set's name, a file's
    stem)."""
    return scenario_label(parts.scenario, str(parts.scenario_params.get("object_set") or ""))


def train_summary(completed: int, failed: int, triples: int, path: Path | None, scenario: str) -> str:
    """Train mode's summary: what it collected and how to use it (instead of recognition figures)."""
    head = f"train summary: {completed} episode(s) completed" + (f", {failed} failed" if failed else "")
    if path is None:
        return head + "; no experience base written (no training episode completed)"
    return (f"{head}, {triples} (state, action, Q) triples -> {path}\n"
            f"use it: planner --scenario {scenario} --experience-file {path}  (or experience_file: {path} in the "
            "scenario); the default base is unchanged")


def _graph_complete(planner: PlannerNode, printer: Printer) -> bool:
    """After a failed episode: is every node of the graph still there (waits up to ``startup_timeout``)?"""
    try:
        planner.wait_for_graph()
    except StepError as err:
        printer(f"stopping the run: {err}")
        return False
    return True


def experience_from_results(results: Sequence[GraphEpisode], gamma: float,
                            config: dict[str, object], threshold: float = 0.9) -> ExperienceBase:
    """The experience base of train-mode episodes: (s_t, a_t, R_t) with R_t of Eq. 19 (core.training). Under
    ``train_returns: terminal`` a view is terminal when its class certainty reached ``threshold`` (the
    termination's), and each episode ends at its first terminal view, as the core's training does."""
    from avr_nodes.core.training import ends_at_terminal, experience_from_sequences

    terminal = ([[s.certainty >= threshold for s in res.steps] for res in results]
                if ends_at_terminal(str(config.get("train_returns", "t_max"))) else None)
    # each move's arm travel (avr/travel), stored with the pairs when the scenario records it (an arm scenario:
    # ``pair_travel``, assembly.Pipeline.experience_config); every move must have reported one
    travel = None
    if config.get("pair_travel"):
        missing = [(res.episode, s.t) for res in results for s in res.steps[1:] if s.travel_rad is None]
        if missing:
            raise StepError(f"the scenario prices arm travel, but {len(missing)} move(s) came without avr/travel "
                            f"(first: episode {missing[0][0]}, view {missing[0][1]}); is the simulator or the "
                            "viewpoint_driver publishing it?")
        travel = [[float(s.travel_rad or 0.0) for s in res.steps[1:]] for res in results]
    try:
        return experience_from_sequences(
            ((res.episode, [s.belief for s in res.steps[:-1]], [s.move for s in res.steps[1:]],
              [np.nan if s.reward is None else s.reward for s in res.steps[1:]]) for res in results), gamma, config,
            terminal=terminal, travel=travel)
    except ValueError as exc:
        raise StepError(f"cannot build the experience base from the training episodes: {exc}") from exc


def save_training(parts: components.Components, base: ExperienceBase, overwrite: bool = False) -> Path:
    """Write the experience base of train-mode episodes: a new file (``--experience-file`` when it does not
    exist, else a new versioned one beside the base), never over a base without ``overwrite``."""
    if parts.save_experience is None:
        raise StepError("this scenario's components cannot store an experience base")
    return Path(parts.save_experience(base, overwrite=True) if overwrite else parts.save_experience(base))


def _parse(argv: Sequence[str]) -> tuple[argparse.Namespace, list[str]]:
    p = CommandParser(
        prog="planner", description=(__doc__ or "").splitlines()[0],
        epilog="Arguments after --ros-args go to rclpy (e.g. --ros-args -p step_timeout:=60.0). Options left out "
               "come from --params-file (its /** section applies to every node), else the defaults.")
    p.add_argument("--scenario", help="scenario name (cups, figures, clutter) or parameter-file path; default: "
                   "the --params-file, else cups")
    p.add_argument("--policy", type=policy_arg, help="viewpoint policy in recognize mode (default rl): a built-in "
                   "(experiment --list-policies) or an installed plug-in's name (docs/plugins.md)")
    p.add_argument("--mode", choices=MODES, help="recognize (default: the decision, no ground truth), evaluate "
                   "(simulator only: the object placed, the decision scored) or train")
    p.add_argument("--episodes", type=int, help="number of episodes (default 1)")
    p.add_argument("--seed", type=int, help="seed of the first episode (default 0)")
    p.add_argument("--params-file", type=Path, help="ROS 2 parameter file for every node (a scenario file is one)")
    p.add_argument("--out", type=Path, default=Path("out") / "planner", help="parent directory of the run's PNG "
                   "plots: each run writes into a new folder named like its bag (default out/planner)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNGs")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (they are drawn only on a terminal)")
    p.add_argument("--step-timeout", type=float, help="seconds to wait for each answer (parameter step_timeout)")
    p.add_argument("--cache-dir", help="cache of models and experience bases (default $AVR_CACHE_DIR, else "
                   "$XDG_CACHE_HOME/avr, else ~/.cache/avr)")
    p.add_argument("--experience-file", help="recognize: the experience base to load instead of the cached one (it "
                   "must exist); train: the new file to write (an existing one is kept: a versioned file is written "
                   "beside it, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="train: write over the --experience-file, else over "
                   "the cached base recognize runs load (default: a new versioned file, the base is kept)")
    p.add_argument("--coordinator-only", action="store_true",
                   help="run only the planner; the other nodes run in other processes (same ROS_DOMAIN_ID)")
    p.add_argument("--layout", choices=LAYOUTS, default=DEFAULT_LAYOUT,
                   help=f"in-process graph: simulator (the simulation package's simulator node) or robot (its stand-in "
                   f"robot behind the viewpoint_driver: JointTrajectory / JointState / Image / CameraInfo, "
                   f"docs/your-arm.md); default {DEFAULT_LAYOUT}")
    p.add_argument("--arm-config", metavar="NAME|FILE",
                   help="robot layout: the arm configuration of the stand-in robot and the viewpoint_driver, a shipped "
                   "name (avr_nodes/config/arms/) or a YAML path (default panda_turntable, docs/your-arm.md)")
    add_recording_arguments(p)  # --runs-dir, --no-record: every run is recorded into a bag (docs/bags.md)
    ns, rest = p.parse_known_args(argv)
    if ns.arm_config is not None and (ns.layout != "robot" or ns.coordinator_only):
        p.error("--arm-config needs --layout robot (the in-process stand-in robot and viewpoint_driver); the simulator "
                "layout has its own Panda, and with --coordinator-only start the driver with -p arm_config:=...")
    if ns.episodes is not None and ns.episodes < 1:
        p.error(f"--episodes must be >= 1, got {ns.episodes}")
    if ns.keep_bags is not None and ns.keep_bags < 1:
        p.error(f"--keep-bags must be >= 1 (this run's bag), got {ns.keep_bags}")
    if ns.keep_gb is not None and ns.keep_gb <= 0:
        p.error(f"--keep-gb must be > 0, got {ns.keep_gb}")
    if ns.seed is not None and ns.seed < 0:
        p.error(f"--seed must be >= 0, got {ns.seed}")
    if ns.params_file is not None and not ns.params_file.is_file():
        p.error(f"--params-file {ns.params_file} does not exist")
    given = overrides.ros_argument(rest, "scenario")  # -p scenario:=figures is read, not ignored
    if given is not None and ns.scenario is not None and given != ns.scenario:
        p.error(f"--scenario {ns.scenario} and --ros-args -p scenario:={given} disagree; give one of them")
    if ns.scenario is None:
        ns.scenario = given if given is not None else str(ns.params_file) if ns.params_file is not None else "cups"
    unknown = [a for a in rest if a.startswith("--") and a != "--ros-args"]
    if unknown and "--ros-args" not in rest[: rest.index(unknown[0])]:
        p.error(f"unrecognized arguments: {' '.join(unknown)}")
    return ns, rest


def _keep_bags(ns: argparse.Namespace, bag: Path, started: bool, summary: object) -> None:
    """After the run: a refused run (no episode started) leaves no bag; else the bag is named and
    the runs directory pruned to ``--keep-bags`` / ``--keep-gb`` (docs/bags.md, Retention)."""
    if not started:
        shutil.rmtree(bag, ignore_errors=True)
        return
    dropped, error = getattr(summary, "dropped", 0), getattr(summary, "error", None)
    print(f"bag: {bag} ({getattr(summary, 'message_count', 0)} messages"
          + (f", {dropped} dropped" if dropped else "") + (f"; {error}" if error else "") + ")")
    limit = None if ns.keep_gb is None else int(ns.keep_gb * 1e9)
    removed = prune(ns.runs_dir, ns.keep_bags, limit, protect=bag)
    if removed:
        print(f"bags: removed the {len(removed)} oldest of {ns.runs_dir} (--keep-bags / --keep-gb)")


def plot_folder(ns: argparse.Namespace, recorder: Recorder) -> Path:
    """The run's own folder of plots under ``--out``: named like its bag (with ``--no-record``: a new name of
    the same form), so that no run overwrites another's."""
    bag = recorder.bag_path
    return ns.out / bag.name if bag is not None else default_bag_path(ns.out, ns.scenario)


def main(argv: Sequence[str] | None = None) -> int:
    """``planner``: parse the options, prepare the run (its files, the scenario and its parts) without ROS, then
    bring the graph up and run the episodes (``_run_graph``); the exit code: 0 every episode ran, 1 a failure, 2 a
    bad option or scenario, 130 interrupted."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ns, rest = _parse(argv)
    prepared = _prepare(ns, rest)
    if isinstance(prepared, int):
        return prepared
    given, parts = prepared
    ros_args = list(rest)
    if ns.params_file is not None:
        ros_args = [*ros_args, "--ros-args", "--params-file", str(ns.params_file)]
    return _run_graph(ns, argv, ros_args, given, parts)


def _prepare(ns: argparse.Namespace, rest: list[str]) -> tuple[dict[str, Any], components.Components] | int:
    """Everything before ROS: the places the run writes, the scenario keys given as parameters, the arm's reach, the
    scenario's parts (model, experience base); an exit code (one line on stderr) when one of them is refused."""
    try:  # the places the run writes, checked before any work (not after episode 1)
        if not ns.no_record:
            check_writable_dir(ns.runs_dir, "--runs-dir")
        if not ns.no_plots:
            check_writable_dir(ns.out, "--out")
    except FileWriteError as err:
        print(f"planner: {err}", file=sys.stderr)
        return 2
    ensure_local_discovery()
    if ns.no_progress:
        progress.hide()
    if ns.cache_dir is not None:  # the simulator node (assets) reads the cache directory from the environment
        os.environ["AVR_CACHE_DIR"] = str(ns.cache_dir)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    # scenario keys given as node parameters (-p t_max:=1, a --params-file's /** section): applied
    try:
        given = overrides.scenario_overrides(rest, ns.params_file)
    except ValueError as err:
        print(f"planner: {err}", file=sys.stderr)
        return 2
    shown = "".join(f", {k}={v}" for k, v in sorted(overrides.scenario_overrides(rest).items()))
    print(f"planner: scenario {ns.scenario}{shown}; loading the object model (built on first use, "
          "then cached; a recognize run with policy rl also trains the experience base on first use)",
          flush=True)
    if ns.experience_file is not None and ns.mode != "train" and not Path(ns.experience_file).is_file():
        print(f"planner: --experience-file {ns.experience_file} does not exist (it is only loaded); create it with "
              f"`planner --scenario {ns.scenario} --mode train --episodes N --experience-file {ns.experience_file}`, "
              "or leave the option out to use the cached base", file=sys.stderr)
        return 2
    if ns.arm_config is not None:
        try:  # a missing or inconsistent file: one line before the model is loaded
            arm = load_arm_config(ns.arm_config)
        except ArmConfigError as err:
            print(f"planner: --arm-config {ns.arm_config}: {err}", file=sys.stderr)
            return 2
        try:  # an arm without a turntable: train and plan within its reach (arm_layout.arm_view_overrides)
            reach = arm_view_overrides(arm, ns.scenario, given)
        except (ValueError, OSError):  # a scenario that does not load: components.load below names why
            reach = {}
        if reach:
            given = {**given, **reach}
            print(f"planner: --arm-config {ns.arm_config} has no turntable: the views are limited to its reach ("
                  + ", ".join(f"{k}={v}" for k, v in reach.items()) + "), so the experience base is trained on "
                  "moves the arm can make (a scenario file with view_azimuth_sectors sets others)", flush=True)
    try:
        parts = components.load(ns.scenario, ns.cache_dir, ns.experience_file, overrides=given)
    except KeyboardInterrupt:  # Ctrl-C while the model or the experience base is built
        print("planner: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # an unknown scenario, a model file it refuses or cannot read, ...
        log.debug("loading scenario %s failed", ns.scenario, exc_info=True)
        print(f"planner: cannot load scenario {ns.scenario}: {describe(err)}", file=sys.stderr)
        return 2
    return given, parts


def _run_graph(ns: argparse.Namespace, argv: list[str], ros_args: list[str], given: dict[str, Any],
               parts: components.Components) -> int:
    """The graph in this process (the recorder, the planner, the layout's nodes) on one executor, the episodes, and
    everything closed again whatever happens (the bag kept or removed, the nodes destroyed, the context shut down)."""
    install_signal_handlers()  # SIGTERM -> SystemExit: the finally below still closes the bag
    try:
        init_ros(["planner", *ros_args], "planner")
    except ParameterError as err:  # e.g. `-p episodes` without `:=value`: one line, no RCLError traceback
        print(err, file=sys.stderr)
        return 2
    ctx = rclpy.get_default_context()
    nodes: list[Node] = []
    spinner = GraphSpinner(ctx)  # the graph's one executor (bringup.py: EventsExecutor, spun in bounded slices)
    recorder: Recorder | None = None
    started = False
    try:
        # the recorder first, so that it hears everything the graph publishes
        recorder = run_recorder(ctx, ns.scenario, ns.runs_dir, enabled=not ns.no_record)
        if given:  # replay applies them to the recorded scenario
            recorder.set_custom_data("scenario_overrides", json.dumps(given, sort_keys=True))
        spinner.add(recorder)
        planner_params = [Parameter("scenario", value=ns.scenario)]
        for name in ("mode", "episodes", "seed"):
            if getattr(ns, name) is not None:
                planner_params.append(Parameter(name, value=getattr(ns, name)))
        if ns.step_timeout is not None:
            planner_params.append(Parameter("step_timeout", value=float(ns.step_timeout)))
        # the nodes of this process share its --ros-args: a name is unknown when none of them declares it
        with overrides.together():
            planner = PlannerNode(parts, context=ctx, parameter_overrides=planner_params)
            planner.command_line = argv  # a refusal's planner command keeps the user's options
            nodes.append(planner)
            use_layout(planner, ns.layout)
            if not ns.coordinator_only:
                # train episodes move at random: no experience base needed (nor trained) to start the policy node
                policy = "random" if planner.params["mode"] == "train" else ns.policy
                if ns.layout == "robot":  # the stand-in robot and the driver on the arm configuration, then the rest
                    nodes.extend(make_robot_nodes(parts, ctx, arm_config=ns.arm_config))
                nodes.extend(make_graph_nodes(parts, ctx, policy, scenario=ns.scenario,
                                              with_simulator=ns.layout == "simulator"))
        # the effective settings (the options, else the parameter files' or defaults), for whoever replays the bag
        recorder.set_custom_data("mode", str(planner.params["mode"]))
        recorder.set_custom_data("policy", effective_policy(nodes, planner.params["mode"]))
        for n in nodes:
            spinner.add(n)
        spinner.start()
        p = planner.params
        planner.wait_for_graph()
        if ns.coordinator_only and not recorder.wait_for_publishers():
            print("planner: the recorder is not matched with every publisher yet; the bag may miss early messages",
                  file=sys.stderr)
        print(f"planner: mode {p['mode']}, {p['episodes']} episode(s) from seed {p['seed']}"
              + ("" if ns.coordinator_only else f", policy {ns.policy or 'from the parameters (default rl)'}"),
              flush=True)
        # from here the bag holds episodes (before: a refused run, whose bag is removed)
        started = True
        results = run(planner, p["episodes"], p["seed"], p["mode"], None if ns.no_plots else plot_folder(ns, recorder),
                      overwrite=ns.overwrite, scenario=ns.scenario)
        for failed in results.failures:  # on stdout beside the table; the errors of the run on stderr too
            print(f"planner: episode {failed.episode} (seed {failed.seed}) failed: {failed.reason}", file=sys.stderr)
        return 0 if results.ok else 1
    except (ValueError, StepError) as err:
        if not rclpy.ok(context=ctx):  # Ctrl-C shut the context down under a node being made: not the node's error
            print("planner: interrupted", file=sys.stderr)
            return 130
        # a value out of range, a name no node declares, policy rl without an experience base, a scenario the
        # nodes refuse, a step that failed: one line, no traceback
        text = str(err)
        print(text if text.startswith("planner") else f"planner: {text}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C: the episodes decided so far are printed already
        print("planner: interrupted", file=sys.stderr)
        return 130
    except RCLError:  # Ctrl-C shut the context down under a node being made or a publish: a normal end
        if rclpy.ok(context=ctx):
            raise
        print("planner: interrupted", file=sys.stderr)
        return 130
    finally:
        if recorder is not None:
            summary = recorder.close()
            if summary is not None and getattr(summary, "path", None) is not None:
                _keep_bags(ns, Path(summary.path), started, summary)
        spinner.stop()  # joins the spin thread before nodes and context go
        for n in nodes:
            n.destroy_node()
        if recorder is not None:
            recorder.destroy_node()
        if rclpy.ok(context=ctx):
            rclpy.shutdown()  # ctx is the default context: so shut down, rclpy makes a new one for a next main()
