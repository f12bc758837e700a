"""The ``experiment`` command line: parse the options, run the settings of a scenario (or rewrite the tables
and plots of an existing summary) and write the outputs."""
from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

from avr_nodes.core.files import FileWriteError, check_writable_dir
from avr_nodes.core.params import did_you_mean
from avr_nodes.core.scenario import Scenario, is_file_reference, parse_set_items

from .outputs import write_outputs
from .parallel import SourceSpec, run_experiment
from .records import FORMAT_VERSION
from .settings import (
    BACKGROUNDS,
    PAPER_EPISODES_PER_CLASS,
    PAPER_POLICIES,
    POLICIES,
    SCENARIOS,
    Setting,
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


def _names_arg(allowed: Sequence[str]) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        names = [x.strip() for x in text.split(",") if x.strip()]
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected comma-separated names among {', '.join(allowed)}, got {text!r}")
        return names
    return parse


def build_parser() -> argparse.ArgumentParser:
    floats, ints = _list_arg(float, "numbers"), _list_arg(int, "integers")
    p = argparse.ArgumentParser(
        prog="experiment",
        description="Reproduce the paper's tables and figures (planned rl beside random and info_gain); writes "
                    "summary.json, tables.md and PNG plots into --out.")
    p.add_argument("--scenario", default="cups",
                   help="scenario name (cups, figures, clutter: avr_nodes/config/<name>.yaml) or the path of a scenario "
                        "file, as the planner takes; a file gets the tables and defaults of the paper's scenario with "
                        "its object set")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--episodes-per-class", type=int, default=None,
                   help=f"evaluation episodes per class and setting (paper: {PAPER_EPISODES_PER_CLASS}; "
                        "default: the scenario's quick budget, see docs/results/README.md)")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--policies", type=_names_arg(POLICIES), default=None,
                   help=f"comma-separated among {','.join(POLICIES)} (default rl,random,info_gain; clutter: "
                        "rl,random)")
    p.add_argument("--gammas", type=floats, default=None, help="rl: gamma grid, e.g. 0,0.5,1")
    p.add_argument("--kernel-widths", type=floats, default=None, help="rl: kernel width D grid, e.g. 2,5,10")
    p.add_argument("--n-train", type=ints, default=None,
                   help="rl: N_R grid (training episodes per class); cups: gives Fig. 5")
    p.add_argument("--n-components", type=ints, default=None, help="figures: N_c grid, e.g. 5,20")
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
    p.add_argument("--source", default=DEFAULT_SOURCE, help=argparse.SUPPRESS)
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _scenario(text: str) -> tuple[str, str, str]:
    """``--scenario``: (the paper's scenario whose tables and defaults apply, what the episode source loads: the
    name or the file's absolute path, the name the summary gives it)."""
    if text in SCENARIOS:
        return text, text, text
    path = Path(text)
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


def _run(args: argparse.Namespace, spec: SourceSpec, settings: list[Setting], epc: int, label: str,
         command: str) -> dict[str, Any]:
    """The run on the chosen backend (``--backend``, ``--address``)."""
    if args.backend == "local":
        if args.address is not None:
            raise SystemExit("experiment: --address needs --backend ray")
        return run_experiment(spec, settings, epc, args.seed, workers=args.workers, progress=not args.no_progress,
                              scenario=label, command=command)
    from .ray_backend import RayBackend, RayClusterError, RaySettings

    try:
        with RayBackend(RaySettings(address=args.address, num_cpus=max(1, args.workers))) as backend:
            return run_experiment(spec, settings, epc, args.seed, progress=not args.no_progress, scenario=label,
                                  command=command, backend=backend)
    except RayClusterError as exc:
        raise SystemExit(f"experiment: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:  # where the outputs go, checked before any episode runs
        check_writable_dir(args.out, "--out")
    except FileWriteError as exc:
        raise SystemExit(f"experiment: {exc}") from None
    if args.from_summary is not None:
        return _rewrite(args)
    family, source_scenario, label = _scenario(args.scenario)
    if args.workers < 0:
        raise SystemExit(f"experiment: --workers must be >= 0, got {args.workers}")
    epc = args.episodes_per_class if args.episodes_per_class is not None else DEFAULT_EPISODES_PER_CLASS[family]
    if epc < 1:
        raise SystemExit(f"experiment: --episodes-per-class must be >= 1, got {epc}")
    overrides = _parse_overrides(args.set, source_scenario)
    try:
        policies = args.policies if args.policies is not None else list(DEFAULT_POLICIES[family])
        # --set reward=... is the swept rows' reward (they name one: without it they would override the --set)
        settings = default_settings(family, full=args.full, policies=policies, gammas=args.gammas,
                                    kernel_widths=args.kernel_widths, n_train=args.n_train,
                                    n_components=args.n_components, backgrounds=args.backgrounds,
                                    reward=overrides.get("reward"))
    except ValueError as exc:
        raise SystemExit(f"experiment: {exc}") from exc
    kwargs: dict[str, Any] = {"scenario": source_scenario}
    if overrides:
        kwargs["overrides"] = overrides
    spec = SourceSpec(args.source, kwargs)
    command = "experiment " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    summary = _run(args, spec, settings, epc, label, command)
    paths = write_outputs(summary, args.out, plots=not args.no_plots)
    print(markdown_tables(summary))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0

