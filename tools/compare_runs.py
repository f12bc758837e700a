"""Paired differences between two stored runs of the same episodes (issue 27): e.g. a scenario as
shipped against the same scenario with one default changed, on the same evaluation seed and training
seeds.

Usage: ``python tools/compare_runs.py RUN_A RUN_B [--t 2]``. Each RUN is a folder with
``summary.json`` and ``episodes.jsonl`` (``experiment --out``). The settings of the same name in
both runs are paired episode by episode on ``(train_seed, class_index, episode)`` (the same
evaluation streams and the same training seed; the settings of ``--train-seeds`` runs are matched by
that key, whatever their base), and for each setting and for all rl settings pooled the script
prints the rates at t of A and B with their Wilson 95 % intervals and the paired difference A - B
with its paired bootstrap 95 % interval (``experiments.intervals.paired_difference``); an interval
containing 0 is "no measured difference"."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "avr_nodes"))

from avr_nodes.experiments.intervals import paired_difference, wilson  # noqa: E402
from avr_nodes.experiments.provenance import EPISODES_FILE, read_episodes  # noqa: E402
from avr_nodes.experiments.records import EpisodeRecord  # noqa: E402

#: (setting, training seed (-1: none), class, episode): what pairs two records
Key = tuple[str, int, int, int]


def _correct(name: str, records: Sequence[EpisodeRecord], t: int) -> dict[Key, float]:
    return {
        (name, -1 if r.train_seed is None else r.train_seed, r.class_index, r.episode): float(
            np.argmax(r.probs[t - 1]) == r.class_index
        )
        for r in records
    }


def _line(label: str, a: dict[Key, float], b: dict[Key, float]) -> str:
    keys = sorted(set(a) & set(b))
    if not keys:
        return f"{label}: no common episodes"
    va, vb = np.array([a[k] for k in keys]), np.array([b[k] for k in keys])
    d = paired_difference(va, vb, binary=True)
    wa, wb = wilson(int(va.sum()), len(keys)), wilson(int(vb.sum()), len(keys))
    assert wa is not None and wb is not None
    text = f"{100 * d.difference:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}] points"
    return (
        f"{label}: {len(keys)} pairs; A {100 * va.mean():.1f} % [{100 * wa[0]:.1f}, "
        f"{100 * wa[1]:.1f}], "
        f"B {100 * vb.mean():.1f} % [{100 * wb[0]:.1f}, {100 * wb[1]:.1f}]; A - B "
        + (text if d.measured else f"no measured difference ({text})")
        + f", McNemar p = {d.p_value:.3g}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_a", type=Path)
    p.add_argument("run_b", type=Path)
    p.add_argument("--t", type=int, default=2, help="the view count t of the rate (default 2)")
    args = p.parse_args(argv)
    runs = []
    for folder in (args.run_a, args.run_b):
        try:
            summary = json.loads((folder / "summary.json").read_text())
            _, records = read_episodes(folder / EPISODES_FILE)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"compare_runs: {folder}: {exc}") from None
        if not 1 <= args.t <= int(summary["t_max"]):
            raise SystemExit(
                f"compare_runs: --t {args.t} is outside 1..T_max = {summary['t_max']} of {folder}"
            )
        runs.append((summary, records))
    (sa, ra), (sb, rb) = runs
    print(
        f"A = {args.run_a} ({sa.get('command')})\nB = {args.run_b} ({sb.get('command')})\nrate at "
        f"t = {args.t}:"
    )
    pooled_a: dict[Key, float] = {}
    pooled_b: dict[Key, float] = {}
    for name in [n for n in ra if n in rb]:
        a, b = _correct(name, ra[name], args.t), _correct(name, rb[name], args.t)
        print("  " + _line(name, a, b))
        if sa["policies"].get(name, {}).get("policy") == "rl":
            pooled_a.update(a)
            pooled_b.update(b)
    if pooled_a:
        print("  " + _line("all rl settings pooled", pooled_a, pooled_b))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
