"""Compare experiment ``summary.json`` files for "no behaviour change" (refactors).

Usage: ``python tools/same_records.py BEFORE_DIR AFTER_DIR`` where each directory holds one
``<name>/summary.json`` per run (as written by ``tools/records.sh``). Everything is compared except
what a re-run changes by itself (``avr_nodes.experiments.records.VOLATILE_FIELDS``, at any depth): run
times, the date, the machine, the worker count and the command line. Exit 0 when every pair is identical, 1 with the differing keys listed otherwise.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "avr_nodes"))

from avr_nodes.experiments.records import without_volatile as _strip  # noqa: E402  (run times, date, machine at any depth)


def _diff(a: Any, b: Any, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{path}/{key}: only in {'after' if key not in a else 'before'}")
            else:
                _diff(a[key], b[key], f"{path}/{key}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{path}[{i}]", out)
    elif a != b:
        out.append(f"{path}: {str(a)[:60]} != {str(b)[:60]}")


def compare(before: Path, after: Path) -> list[str]:
    problems: list[str] = []
    runs = sorted(p.parent.name for p in before.glob("*/summary.json"))
    if not runs:
        return [f"no <name>/summary.json under {before}"]
    for name in runs:
        b = after / name / "summary.json"
        if not b.is_file():
            problems.append(f"{name}: {b} is missing")
            continue
        diffs: list[str] = []
        _diff(_strip(json.loads((before / name / "summary.json").read_text())), _strip(json.loads(b.read_text())),
              name, diffs)
        problems.extend(diffs)
        print(f"{name}: {'identical' if not diffs else f'{len(diffs)} differences'}")
    return problems


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    problems = compare(Path(args[0]), Path(args[1]))
    for line in problems[:50]:
        print("  " + line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
