#!/usr/bin/env python3
"""Run every benchmark script bench/bench_*.py and write their figures to one JSON file.

Each script exposes ``run(quick: bool = False) -> dict[str, float]`` (named figures; ``quick``: the smallest sizes
that still run every code path and report every figure) and may declare ``FIGURES``, the names ``run`` reports:
the runner then refuses a result that misses one or adds an undeclared one. Every script runs in a process of its
own (its rclpy contexts, Ray instance, pybullet clients and environment variables end with it), with no stdin and,
with ``--timeout``, a time limit. The result is one flat JSON object of named figures plus ``cpu_count``, ``date``,
``python``, ``mode`` and each script's wall time (``wall_s_<script>``), also printed as a table.

A script that fails (an exception, no figures, a crash, the time limit) does not stop the others; the runner then
exits 1 and names each failed script with its last error line. Benchmarks are measurements, never tests: nothing
here asserts a goal.

    .venv/bin/python tools/bench.py [--quick] [--only bench_core ...] [--out FILE] [--timeout SECONDS]
"""
from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import inspect
import io
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import IO

ROOT = Path(__file__).resolve().parent.parent
BENCH_DIR = ROOT / "bench"
#: where a run writes its figures: the full run and the quick one keep separate files
DEFAULT_OUT = {"full": ROOT / "bench.json", "quick": ROOT / "bench-quick.json"}
#: the time limit per script in the quick mode (s); the full run has none unless --timeout is given
QUICK_TIMEOUT_S = 900.0
#: how much of a script's stderr is kept to name its last error line (bytes)
TAIL_BYTES = 16384
_META = ("cpu_count", "date", "python", "mode", "wall_s")


@dataclass(frozen=True)
class Outcome:
    """What one script gave: its figures, or the error line that names why it gave none."""

    script: str
    seconds: float
    figures: Mapping[str, float]
    error: str | None = None


# ------------------------------------------------------------------------------------------ in the child process
def load_script(path: Path) -> ModuleType:
    """Import a bench script by its path (its folder first on sys.path, as when run as ``python bench/x.py``)."""
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_figures(result: object, declared: Sequence[str] | None) -> dict[str, float]:
    """The figures of ``run()``'s result as floats; ValueError naming what is wrong with it."""
    if not isinstance(result, Mapping):
        raise ValueError(f"run() returned {type(result).__name__}, not a dict of named figures")
    if not result:
        raise ValueError("run() returned no figures")
    figures: dict[str, float] = {}
    for key, value in result.items():
        if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"figure {key!r} = {value!r}: figures are named numbers")
        if key in _META or key.startswith("wall_s_"):
            raise ValueError(f"figure {key!r}: the name is the runner's own; rename it")
        figures[key] = float(value)
    if declared is not None:
        missing = [k for k in declared if k not in figures]
        extra = sorted(k for k in figures if k not in set(declared))
        if missing or extra:
            raise ValueError("run() did not report the declared FIGURES: "
                             + "; ".join(p for p in (f"missing {', '.join(missing)}" if missing else "",
                                                     f"undeclared {', '.join(extra)}" if extra else "") if p))
    return figures


def run_script(path: Path, quick: bool) -> dict[str, float]:
    """Import the script, call its ``run`` (``quick=True`` in the quick mode) and check the figures."""
    module = load_script(path)
    run = getattr(module, "run", None)
    if not callable(run):
        raise AttributeError("no run() function: define run(quick: bool = False) -> dict[str, float]")
    params = inspect.signature(run).parameters
    required = [n for n, p in params.items() if p.default is inspect.Parameter.empty
                and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    if required:
        raise TypeError(f"run() requires {', '.join(required)}; the runner calls run(quick=...): give "
                        "every other parameter a default")
    if "quick" not in params:
        raise TypeError("run() takes no 'quick' argument: define run(quick: bool = False)")
    declared = getattr(module, "FIGURES", None)
    return check_figures(run(quick=quick), None if declared is None else tuple(declared))


def _write_json(path: Path, data: object) -> None:
    """Write ``data`` as JSON next to ``path`` and rename it over ``path`` (no half-written file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def child_main(script: Path, result_file: Path, quick: bool) -> int:
    """One script in this process: its figures (or its error line) into ``result_file``; exit 0 or 1."""
    try:
        figures = run_script(script, quick)
    except (Exception, SystemExit) as exc:  # a script's SystemExit is its failure, reported the same way
        traceback.print_exc()
        text = str(exc).strip().splitlines()
        line = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
        _write_json(result_file, {"error": line})
        return 1
    _write_json(result_file, {"figures": figures})
    return 0


# ------------------------------------------------------------------------------------------ in the runner
def last_line(text: str) -> str | None:
    """The last non-empty line of ``text`` (carriage returns of progress bars count as line ends)."""
    lines = [s.strip() for s in text.replace("\r", "\n").splitlines()]
    lines = [s for s in lines if s]
    return lines[-1] if lines else None


def _relay(stream: io.BufferedReader, out: IO[bytes], tail: deque[bytes]) -> None:
    """Copy ``stream`` to ``out`` as it comes, keeping its last TAIL_BYTES in ``tail``."""
    size = 0
    while True:
        chunk = stream.read1(4096)  # what has arrived, up to 4 KB
        if not chunk:
            return
        out.write(chunk)
        out.flush()
        tail.append(chunk)
        size += len(chunk)
        while size > TAIL_BYTES and len(tail) > 1:
            size -= len(tail.popleft())


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """Stop the script's process group (the script and the processes it started), then wait for it."""
    for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 30.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
            break
        except subprocess.TimeoutExpired:
            continue


def run_child(script: Path, quick: bool, timeout: float | None) -> Outcome:
    """Run ``script`` in a process of its own (tools/bench.py --child) and collect its figures or its error."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(script)]
    with tempfile.TemporaryDirectory(prefix="avr-bench-") as tmp:
        result_file = Path(tmp) / "result.json"
        cmd += ["--result", str(result_file)] + (["--quick"] if quick else [])
        start = time.perf_counter()
        env = dict(os.environ)
        env.setdefault("MPLBACKEND", "Agg")
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                                start_new_session=True)
        tail: deque[bytes] = deque()
        assert isinstance(proc.stderr, io.BufferedReader)
        relay = threading.Thread(target=_relay, args=(proc.stderr, sys.stderr.buffer, tail), daemon=True)
        relay.start()
        timed_out = False
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            _stop(proc)
        except BaseException:  # Ctrl-C: the script's processes go with the runner
            _stop(proc)
            raise
        seconds = time.perf_counter() - start
        try:  # what the script started and left running (its process group) ends with it
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        relay.join(timeout=10.0)
        result = json.loads(result_file.read_text(encoding="utf-8")) if result_file.exists() else {}
    stderr_line = last_line(b"".join(tail).decode("utf-8", "replace"))
    if timed_out:
        return Outcome(script.name, seconds, {}, f"timed out after {timeout:g} s (stopped); last output: "
                                                   f"{stderr_line or 'none'}")
    if "figures" in result and proc.returncode == 0:
        return Outcome(script.name, seconds, result["figures"])
    if "error" in result:
        return Outcome(script.name, seconds, {}, str(result["error"]))
    how = f"killed by signal {-proc.returncode}" if proc.returncode < 0 else f"exit code {proc.returncode}"
    return Outcome(script.name, seconds, {}, f"{how}: {stderr_line or 'no error output'}")


def merge(outcomes: Sequence[Outcome]) -> tuple[dict[str, float], list[Outcome]]:
    """All figures in one mapping and the failed outcomes; a figure two scripts report fails the later one."""
    figures: dict[str, float] = {}
    owner: dict[str, str] = {}
    failed: list[Outcome] = []
    for o in outcomes:
        if o.error is not None:
            failed.append(o)
            continue
        twice = sorted(k for k in o.figures if k in owner)
        if twice:
            failed.append(Outcome(o.script, o.seconds, {}, f"figure(s) {', '.join(twice)} already reported by "
                                                           f"{', '.join(sorted({owner[k] for k in twice}))}: rename"))
            continue
        for key, value in o.figures.items():
            figures[key] = value
            owner[key] = o.script
    return figures, failed


def _shown(value: object) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.3f}"
    return str(value)


def select_scripts(bench_dir: Path, only: Sequence[str] | None) -> list[Path]:
    """The scripts to run, in name order; SystemExit naming an ``--only`` entry that is no script."""
    scripts = sorted(bench_dir.glob("bench_*.py"))
    if not only:
        return scripts
    stems = {s.stem: s for s in scripts}
    wanted = [Path(o).stem for o in only]
    unknown = [w for w in wanted if w not in stems]
    if unknown:
        raise SystemExit(f"bench: --only {', '.join(unknown)}: no such script in {bench_dir}; "
                         f"known: {', '.join(stems)}")
    return [stems[w] for w in dict.fromkeys(wanted)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="every script in its quick mode (smallest sizes, every figure); the CI smoke")
    parser.add_argument("--only", nargs="+", metavar="SCRIPT", help="run only these scripts (e.g. bench_core)")
    parser.add_argument("--out", type=Path, help="the JSON file to write (default bench.json, bench-quick.json "
                                                 "with --quick)")
    parser.add_argument("--timeout", type=float, help=f"seconds per script before it is stopped and counted as "
                                                      f"failed (default: none; {QUICK_TIMEOUT_S:g} with --quick)")
    parser.add_argument("--bench-dir", type=Path, default=BENCH_DIR, help=argparse.SUPPRESS)
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)  # run one script in this process
    parser.add_argument("--result", type=Path, help=argparse.SUPPRESS)  # where --child writes its result
    ns = parser.parse_args(argv)
    if ns.child is not None:
        if ns.result is None:
            parser.error("--child needs --result")
        return child_main(ns.child, ns.result, ns.quick)
    if ns.timeout is not None and ns.timeout <= 0:
        parser.error(f"--timeout must be > 0 seconds, got {ns.timeout:g}")
    # a SIGTERM (a CI job cancelled) unwinds like Ctrl-C: the running script's process group is stopped too
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    mode = "quick" if ns.quick else "full"
    out_path: Path = ns.out if ns.out is not None else DEFAULT_OUT[mode]
    timeout = ns.timeout if ns.timeout is not None else (QUICK_TIMEOUT_S if ns.quick else None)
    scripts = select_scripts(ns.bench_dir, ns.only)
    if not scripts:
        raise SystemExit(f"bench: no bench_*.py script in {ns.bench_dir}")
    began = time.perf_counter()
    outcomes = []
    for script in scripts:
        print(f"== {script.name}{' (quick)' if ns.quick else ''}", flush=True)
        o = run_child(script, ns.quick, timeout)
        outcomes.append(o)
        for key, value in o.figures.items():
            print(f"   {key} {_shown(value)}")
        state = "ok" if o.error is None else f"FAILED: {o.error}"
        print(f"   {script.name}: {o.seconds:.1f} s, {len(o.figures)} figures, {state}", flush=True)
    figures, failed = merge(outcomes)
    total = time.perf_counter() - began
    meta: dict[str, object] = {
        "cpu_count": os.cpu_count(), "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(), "mode": mode, "wall_s": total,
        **{f"wall_s_{Path(o.script).stem}": o.seconds for o in outcomes}}
    table: dict[str, object] = {**meta, **figures}
    _write_json(out_path, table)
    width = max(len(k) for k in table)
    print(f"\n{'figure':<{width}}  value")
    for key in sorted(table):
        print(f"{key:<{width}}  {_shown(table[key])}")
    print(f"\nwrote {out_path} ({mode}, {len(figures)} figures of {len(outcomes)} scripts, {total:.1f} s)")
    if failed:
        for o in failed:
            print(f"bench: {o.script} failed: {o.error}", file=sys.stderr)
        print(f"bench: {len(failed)} of {len(outcomes)} scripts failed: {', '.join(o.script for o in failed)}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
