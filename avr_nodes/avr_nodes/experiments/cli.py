"""The ``experiment`` command line: parse the options, run the settings of a scenario (or rewrite the tables
and plots of an existing summary) and write the outputs."""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import shlex
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

from avr_nodes.assembly import ModelFileMissingError
from avr_nodes.core.files import FileWriteError, check_writable_dir
from avr_nodes.core.params import CommandParser, did_you_mean
from avr_nodes.core.policy import PolicyPluginError, policy_names, policy_spec
from avr_nodes.core.scenario import Scenario, is_file_reference, parse_set_items, scenario_file, shipped_scenarios

from .outputs import write_outputs
from .parallel import RunInterrupted, SourceSpec, run_experiment
from .provenance import (
    EPISODES_FILE,
    SEED_ROLES,
    DirtyTreeError,
    SeedRoleError,
    check_results_tree,
    check_seed_role,
    provenance,
    read_episodes,
)
from .records import FORMAT_VERSION, EpisodeRecord
from .settings import (
    BACKGROUNDS,
    PAPER_EPISODES_PER_CLASS,
    PAPER_POLICIES,
    POLICIES,
    SCENARIOS,
    Setting,
    dedupe_settings,
    default_settings,
)
from .tables import markdown_tables

__all__ = ["DEFAULT_EPISODES_PER_CLASS", "DEFAULT_POLICIES", "build_parser", "main"]

#: Default evaluation episodes per class and setting: what the scenario's default run (the scenario's rl
#: setting and the baselines) finishes in well under 30 minutes on this 2-core machine (docs/results/).
DEFAULT_EPISODES_PER_CLASS = {"cups": 100, "figures": 10, "clutter": 5}
#: Default policies per scenario. Clutter: the information-gain look-ahead evaluates the wavelet likelihood
#: (25-shift search over 16800 model views) ~600 times per decision, minutes per step; ask for it explicitly.
DEFAULT_POLICIES = {"cups": PAPER_POLICIES, "figures": PAPER_POLICIES, "clutter": ("rl", "random")}
#: The episode source the command line runs (``--source``, hidden: tests give a fake one).
DEFAULT_SOURCE = "avr_nodes.experiments.sources:PipelineEpisodeSource"

N = TypeVar("N", int, float)


def _list_arg(convert: Callable[[str], N], what: str) -> Callable[[str], list[N]]:
    def parse(text: str) -> list[N]:
        try:
            return [convert(x) for x in text.split(",") if x.strip()]
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}") from exc
    return parse


def _eigenspaces_arg(text: str) -> list[tuple[int, int | None]]:
    """``--n-components``: N_c entries, each ``N`` (the plain eigenspace) or ``N:B`` (B of the N rows between-class
    directions, the scenario key between_class_components), e.g. ``5:3,20``."""
    out: list[tuple[int, int | None]] = []
    for entry in (x.strip() for x in text.split(",") if x.strip()):
        nc, sep, bc = entry.partition(":")
        try:
            space = (int(nc), int(bc) if sep else None)
        except ValueError:
            space = (0, None)
        if space[0] < 1 or (space[1] is not None and not 0 <= space[1] < space[0]):
            raise argparse.ArgumentTypeError(f"expected comma-separated N_c entries N or N:B (0 <= B < N), e.g. "
                                             f"5:3,20, got {text!r}")
        out.append(space)
    if not out:
        raise argparse.ArgumentTypeError(f"expected comma-separated N_c entries N or N:B, got {text!r}")
    return out


def _names_arg(allowed: Sequence[str]) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        names = [x.strip() for x in text.split(",") if x.strip()]
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected comma-separated names among {', '.join(allowed)}, got {text!r}")
        return names
    return parse


def _policies_arg(text: str) -> list[str]:
    """``--policies``: built-in names, or also installed plug-ins' (their entry points read only then)."""
    names = [x.strip() for x in text.split(",") if x.strip()]
    if names and all(n in POLICIES for n in names):
        return names
    try:
        known = policy_names()
    except PolicyPluginError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return _names_arg(known)(text)


def build_parser() -> argparse.ArgumentParser:
    floats, ints = _list_arg(float, "numbers"), _list_arg(int, "integers")
    p = CommandParser(
        prog="experiment",
        description="Reproduce the paper's tables and figures (planned rl beside random and info_gain); writes "
                    "summary.json, tables.md and PNG plots into --out.")
    p.add_argument("--scenario", default="cups",
                   help="a shipped scenario's name (--list-scenarios: avr_nodes/config/<name>.yaml) or the path of a "
                        "scenario file, as the planner takes; one other than cups, figures, clutter gets the tables "
                        "and defaults of the paper's scenario with its object set")
    p.add_argument("--list-scenarios", action="store_true", help="print the shipped scenarios' names, one a line")
    p.add_argument("--list-policies", action="store_true",
                   help="print the policies' names, one a line: the built-ins, then installed plug-ins' (docs/plugins.md)")
    p.add_argument("--seed", type=int, default=0,
                   help="master seed of the evaluation episodes (default 0)")
    p.add_argument("--train-seeds", type=ints, default=None, metavar="T1,T2,...",
                   help="rl: one experience base per training seed (distinct bases; tables add "
                        "the mean and spread over them beside the pooled interval); default: the "
                        "scenario's train_seed (-1: its seed)")
    p.add_argument("--seed-role", choices=SEED_ROLES, default=None,
                   help="what this run's seeds were for: tuning (settings chosen on them) or "
                        "held-out (never used to choose a setting); required for --out under "
                        "docs/results, recorded in summary.json")
    p.add_argument("--episodes-per-class", type=int, default=None,
                   help=f"evaluation episodes per class and setting (paper: {PAPER_EPISODES_PER_CLASS}; "
                        "default: the scenario's quick budget, see docs/results/README.md)")
    p.add_argument("--out", type=Path, default=None, help="output directory (created; required for a run)")
    p.add_argument("--policies", type=_policies_arg, default=None,
                   help=f"comma-separated among {','.join(POLICIES)} or installed plug-ins' names (--list-policies; "
                        "default rl,random,info_gain; clutter: rl,random)")
    p.add_argument("--gammas", type=floats, default=None, help="rl: gamma grid, e.g. 0,0.5,1")
    p.add_argument("--kernel-widths", type=floats, default=None, help="rl: kernel width D grid, e.g. 2,5,10")
    p.add_argument("--n-train", type=ints, default=None,
                   help="rl: N_R grid (training episodes per class); cups: gives Fig. 5")
    p.add_argument("--n-components", type=_eigenspaces_arg, default=None, metavar="N[:B],...",
                   help="figures: N_c grid, e.g. 5,20 (plain eigenspaces); N:B gives B of the N rows to between-class "
                        "directions (--full runs 5:3,20)")
    p.add_argument("--backgrounds", type=_names_arg(BACKGROUNDS), default=None,
                   help="clutter: backgrounds among uniform,mild,heavy (default all)")
    p.add_argument("--full", action="store_true", help="the paper's full grid for the scenario")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default min(2, cores)); results do not depend on it "
                        "(0: run in this process, for debugging)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="where episodes run: local worker processes (default) or a Ray cluster (docs/cluster.md); "
                        "without --address a local Ray instance of --workers CPUs on loopback")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="--backend ray: the head of a running Ray cluster ('ray start --head --port PORT')")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario parameter (repeatable), e.g. --set n_particles=720")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (they are drawn only on a terminal)")
    p.add_argument("--from-summary", type=Path, default=None, metavar="SUMMARY_JSON",
                   help="run nothing: rewrite tables.md and the plots of an existing summary.json into --out")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run in --out: run only the episodes its episodes.jsonl lacks "
                        "(the same options as the interrupted run)")
    p.add_argument("--source", default=DEFAULT_SOURCE, help=argparse.SUPPRESS)
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _scenario(text: str) -> tuple[str, str, str]:
    """``--scenario``: (the paper's scenario whose tables and defaults apply, what the episode source loads: the
    name or the file's absolute path, the name the summary gives it)."""
    if text in SCENARIOS:
        return text, text, text
    path = scenario_file(text)  # a shipped scenario's name (figures_cost) is its file
    if not path.is_file() and not is_file_reference(text):
        names = shipped_scenarios()
        raise SystemExit(f"experiment: --scenario {text!r} is no shipped scenario{did_you_mean(text, names)}: "
                         f"give one of {', '.join(names)} (--list-scenarios) or a scenario file's path")
    if not path.is_file():
        raise SystemExit(f"experiment: --scenario {text!r} is neither one of {', '.join(SCENARIOS)} nor a scenario "
                         "file")
    try:
        loaded = Scenario.load(path)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"experiment: --scenario {text}: {exc}") from None
    family = next((n for n in SCENARIOS if Scenario.load(n).object_set == loaded.object_set), None)
    if family is None and is_file_reference(loaded.object_set):
        family = "cups"  # an object set of one's own (a YAML file): the cups tables (rl beside the baselines)
    if family is None:
        raise SystemExit(f"experiment: {path}: object set {loaded.object_set!r} is none of the paper's scenarios' "
                         f"({', '.join(f'{n}: {Scenario.load(n).object_set}' for n in SCENARIOS)}) nor an object set "
                         "file, whose tables an experiment writes")
    return family, str(path.resolve()), loaded.name


def _parse_overrides(items: Sequence[str], scenario: str) -> dict[str, Any]:
    """``--set KEY=VALUE`` items as scenario parameters, checked against the scenario schema (one line naming
    the closest key for a misspelt one, or the allowed values)."""
    try:
        out = parse_set_items(items)
    except ValueError as exc:
        raise SystemExit(f"experiment: {exc}") from None
    known = [f.name for f in fields(Scenario) if f.name != "name"]
    for key in out:
        if key not in known:
            raise SystemExit(f"experiment: --set {key}: unknown scenario parameter{did_you_mean(key, known)}; the "
                             f"parameters are those of a scenario file (core.scenario)")
    try:
        Scenario.load(scenario).replace(**out)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"experiment: --set: {exc}") from None
    return out


def _rewrite(args: argparse.Namespace) -> int:
    """``--from-summary``: the tables and plots of an existing summary.json, nothing run."""
    try:
        summary = json.loads(Path(args.from_summary).read_text())
    except (OSError, ValueError) as exc:
        raise SystemExit(f"experiment: cannot read --from-summary {args.from_summary}: {exc}") from exc
    if summary.get("format_version") != FORMAT_VERSION or "policies" not in summary:
        raise SystemExit(f"experiment: {args.from_summary} is not a summary.json of format_version "
                         f"{FORMAT_VERSION}")
    paths = write_outputs(summary, args.out, plots=not args.no_plots)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def _resume_records(out: Path, identity: dict[str, Any]) -> dict[str, list[EpisodeRecord]]:
    """``--resume``: the finished records of the run stored in ``out``, whose header must match ``identity`` (scenario,
    seed, episodes per class, settings, ``--set`` overrides, source); SystemExit naming what differs."""
    path = Path(out) / EPISODES_FILE
    if not path.is_file():
        raise SystemExit(f"experiment: --resume: {path} does not exist, there is no run to resume in --out {out}; "
                         "run without --resume")
    try:
        head, records = read_episodes(path)
    except ValueError as exc:
        raise SystemExit(f"experiment: --resume: {exc}; run without --resume to start afresh") from None
    differ = []
    for key, now in identity.items():
        stored = head.get(key)
        if stored == now:
            continue
        if key == "settings" and isinstance(stored, list):
            gone, new = [n for n in stored if n not in now], [n for n in now if n not in stored]
            differ.append(f"settings: stored {', '.join(gone) or '-'} / now {', '.join(new) or '-'}"
                          if gone or new else "settings: in another order")
        else:
            differ.append(f"{key}: stored {json.dumps(stored)} / now {json.dumps(now)}")
    if differ:
        raise SystemExit(f"experiment: --resume: this run is not the one stored in {path} ({'; '.join(differ)}): "
                         "give the stored run's options, or another --out to start afresh")
    return records


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM stops the run as Ctrl-C does (the finished episodes are written), in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _no_interrupts() -> Iterator[None]:
    """SIGINT and SIGTERM ignored (in the main thread), while an interrupted run's files are written."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            if handler is not None:
                signal.signal(sig, handler)


def _interrupted(args: argparse.Namespace, exc: RunInterrupted, identity: dict[str, Any], command: str) -> int:
    """Write the finished episodes and the partial summary of an interrupted run, say how to resume; exit code 130."""
    with _no_interrupts():
        if exc.summary is not None:
            exc.summary["provenance"] = provenance(args.out)
            if args.seed_role is not None:
                exc.summary["seed_role"] = args.seed_role
            write_outputs(exc.summary, args.out, plots=not args.no_plots, records=exc.records, header=identity)
    resume = command if args.resume else command + " --resume"
    print(f"experiment: interrupted after {exc.finished} of {exc.planned} episodes; the finished ones are in "
          f"{args.out}; resume with: {resume}", file=sys.stderr)
    return 130


def _run(args: argparse.Namespace, spec: SourceSpec, settings: list[Setting], epc: int, label: str,
         command: str, records: dict[str, list[EpisodeRecord]],
         done: dict[str, list[EpisodeRecord]] | None = None) -> dict[str, Any]:
    """The run on the chosen backend (``--backend``, ``--address``); ``records`` receives the episode records,
    ``done``: those of the interrupted run being resumed."""
    if args.backend == "local":
        if args.address is not None:
            raise SystemExit("experiment: --address needs --backend ray")
        return run_experiment(spec, settings, epc, args.seed, workers=args.workers, progress=not args.no_progress,
                              scenario=label, command=command, records_out=records, done=done)
    from .ray_backend import RayBackend, RayClusterError, RaySettings

    try:
        with RayBackend(RaySettings(address=args.address, num_cpus=max(1, args.workers))) as backend:
            return run_experiment(spec, settings, epc, args.seed, progress=not args.no_progress, scenario=label,
                                  command=command, backend=backend, records_out=records, done=done)
    except RayClusterError as exc:
        raise SystemExit(f"experiment: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list_scenarios or args.list_policies:
        try:
            print("\n".join(shipped_scenarios() if args.list_scenarios else policy_names()))
        except PolicyPluginError as exc:
            raise SystemExit(f"experiment: {exc}") from None
        return 0
    if args.out is None:
        raise SystemExit("experiment: --out DIR is required for a run (where summary.json, episodes.jsonl, tables.md "
                         "and the plots go)")
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:  # where the outputs go, checked before any episode runs
        check_writable_dir(args.out, "--out")
    except FileWriteError as exc:
        raise SystemExit(f"experiment: {exc}") from None
    if args.from_summary is not None:
        return _rewrite(args)
    try:  # a run under docs/results names its commit: not from uncommitted changes
        check_results_tree(args.out)
        check_seed_role(args.out, args.seed_role)
    except (DirtyTreeError, SeedRoleError) as exc:
        raise SystemExit(f"experiment: {exc}") from None
    family, source_scenario, label = _scenario(args.scenario)
    if args.workers < 0:
        raise SystemExit(f"experiment: --workers must be >= 0, got {args.workers}")
    epc = args.episodes_per_class if args.episodes_per_class is not None else DEFAULT_EPISODES_PER_CLASS[family]
    if epc < 1:
        raise SystemExit(f"experiment: --episodes-per-class must be >= 1, got {epc}")
    overrides = _parse_overrides(args.set, source_scenario)
    given_base = Scenario.load(source_scenario).replace(**overrides).experience_file
    if args.train_seeds is not None and given_base:
        raise SystemExit("experiment: --train-seeds trains one base per seed, but the scenario "
                         "loads its experience_file: leave it out (--set experience_file=) to "
                         "train them")
    try:
        policies = args.policies if args.policies is not None else list(DEFAULT_POLICIES[family])
        for name in policies:  # a plug-in that cannot be imported: said before anything is built
            policy_spec(name)
        # --set reward=... is the swept rows' reward (they name one: without it they would override the --set)
        settings = default_settings(family, full=args.full, policies=policies, gammas=args.gammas,
                                    kernel_widths=args.kernel_widths, n_train=args.n_train,
                                    n_components=args.n_components, backgrounds=args.backgrounds,
                                    reward=overrides.get("reward"), train_seeds=args.train_seeds)
    except ValueError as exc:
        raise SystemExit(f"experiment: {exc}") from exc
    kwargs: dict[str, Any] = {"scenario": source_scenario}
    if overrides:
        kwargs["overrides"] = overrides
    spec = SourceSpec(args.source, kwargs)
    command = "experiment " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    # what a --resume must match: the header of episodes.jsonl carries it (with scenario, seed, episodes per class)
    identity: dict[str, Any] = {"scenario": label, "seed": int(args.seed), "episodes_per_class": int(epc),
                                "settings": [s.name for s in dedupe_settings(settings)],
                                "overrides": json.loads(json.dumps(overrides, default=str)), "source": args.source}
    if args.seed_role is not None:
        identity["seed_role"] = args.seed_role
    done = _resume_records(args.out, identity) if args.resume else None
    records: dict[str, list[EpisodeRecord]] = {}
    try:
        with _sigterm_as_interrupt():
            summary = _run(args, spec, settings, epc, label, command, records, done)
    except RunInterrupted as exc:
        return _interrupted(args, exc, identity, command)
    except KeyboardInterrupt:  # before the run began (the episode source was being built): nothing finished
        print(f"experiment: interrupted before any episode ran; nothing was written to {args.out}", file=sys.stderr)
        return 130
    except ModelFileMissingError as exc:
        raise SystemExit(f"experiment: {exc}") from None
    summary["provenance"] = provenance(args.out)
    if args.seed_role is not None:
        summary["seed_role"] = args.seed_role
    paths = write_outputs(summary, args.out, plots=not args.no_plots, records=records, header=identity)
    print(markdown_tables(summary))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0

