#!/usr/bin/env python3
"""Soak the node graph: many episodes through the installed executables, with RSS, wall time and failures.

Two layouts (issue 14, docs/graph.md "Soak"):

- ``one-process``: ``planner --episodes N`` brings the whole graph up in its own process;
- ``processes``: the simulator and the four recognition nodes each in a process of their own,
  ``planner --coordinator-only --episodes N`` in another.

The planner's resident set size (``VmRSS`` of ``/proc/<pid>/status``) is sampled at every decision line it
prints, so growth per episode is measured on the real executable (bag recording included). Prints one JSON
object (and writes it to ``--json``): episodes asked and decided, correct, failures, the exit status, wall time,
RSS after the first decision / after ``--warmup`` decisions / at the end / max, the RSS of the first ten
decisions (the warm-up) and the growth in MB, from the first decision and from the ``--warmup``-th.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the soak's own ``ROS_DOMAIN_ID``; the
soak stops what it started, by pid.

Usage: ``.venv/bin/python tools/soak.py --layout one-process --episodes 200 [--scenario cups] [--seed 0]``
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from ros2_run import find_executable, workspace_env  # noqa: E402

NODES = ("feature_extractor", "belief_fusion", "viewpoint_policy", "termination")


def rss_mb(pid: int) -> float | None:
    """The resident set size of process ``pid`` in MB (None once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def _stop(procs: list[subprocess.Popen], timeout: float = 10.0) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _drain(stream, sink: list[str]) -> None:
    for line in stream:
        sink.append(line)


def soak(layout: str, episodes: int, scenario: str, seed: int, domain_id: int, warmup: int,
         extra: list[str]) -> dict:
    env = workspace_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id), MPLBACKEND="Agg")
    runs = Path(tempfile.mkdtemp(prefix="avr_soak_"))
    helpers: list[subprocess.Popen] = []
    helper_err: list[str] = []
    planner_args = ["--scenario", scenario, "--mode", "evaluate", "--episodes", str(episodes), "--seed", str(seed),
                    "--no-plots",
                    "--runs-dir", str(runs), *extra]
    try:
        if layout == "processes":
            sys.path[:0] = [str(ROOT / "avr_interfaces"), str(ROOT / "avr_nodes"), str(ROOT / "sim")]
            from avr_nodes.nodes import components

            parts = components.load(scenario)
            sim = find_executable("avr_sim", "simulator", env)
            helpers.append(subprocess.Popen([str(sim), *parts.simulator_ros_args()], env=env,
                                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            for name in NODES:
                exe = find_executable("avr_nodes", name, env)
                helpers.append(subprocess.Popen([str(exe), "--ros-args", "-p", f"scenario:={scenario}"], env=env,
                                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            for h in helpers:
                threading.Thread(target=_drain, args=(h.stderr, helper_err), daemon=True).start()
            planner_args.append("--coordinator-only")
        exe = find_executable("avr_nodes", "planner", env)
        t0 = time.monotonic()
        proc = subprocess.Popen([str(exe), *planner_args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, bufsize=1)
        err: list[str] = []
        threading.Thread(target=_drain, args=(proc.stderr, err), daemon=True).start()
        decided = correct = 0
        samples: list[float] = []
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("decision:"):
                decided += 1
                correct += " -- correct" in line
                r = rss_mb(proc.pid)
                if r is not None:
                    samples.append(r)
        rc = proc.wait()
        wall = time.monotonic() - t0
    finally:
        _stop(helpers)
    first = samples[0] if samples else None
    after_warmup = samples[min(warmup, len(samples)) - 1] if samples else None
    last = samples[-1] if samples else None
    return {
        "layout": layout, "scenario": scenario, "seed": seed, "episodes": episodes, "decided": decided,
        "correct": correct, "failures": episodes - decided, "exit_status": rc, "wall_s": round(wall, 1),
        "s_per_episode": round(wall / max(decided, 1), 3),
        "rss_mb_first": first and round(first, 1), f"rss_mb_after_{warmup}": after_warmup and round(after_warmup, 1),
        "rss_mb_last": last and round(last, 1), "rss_mb_max": samples and round(max(samples), 1),
        # the warm-up, decision by decision (cups: each object's mesh and texture enter pybullet at its first episode)
        "rss_mb_first_decisions": [round(r, 1) for r in samples[:10]],
        "rss_growth_mb": None if first is None or last is None else round(last - first, 1),
        f"rss_growth_after_{warmup}_mb": None if after_warmup is None or last is None else round(last - after_warmup, 1),
        "planner_stderr_tail": "".join(err[-5:]).strip()[-2000:],
        "nodes_stderr_errors": [ln.strip()[:300] for ln in helper_err if "ERROR" in ln][:10],
        "runs_dir": str(runs),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--layout", choices=("one-process", "processes"), default="one-process")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--scenario", default="cups")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--warmup", type=int, default=10, help="decisions before the RSS baseline of the growth figure")
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--json", type=Path, help="also write the result here")
    ns, extra = p.parse_known_args(argv)
    if ns.episodes < 1:
        p.error("--episodes must be >= 1")
    result = soak(ns.layout, ns.episodes, ns.scenario, ns.seed, ns.domain_id, ns.warmup, extra)
    text = json.dumps(result, indent=1)
    print(text)
    if ns.json is not None:
        ns.json.write_text(text + "\n")
    return 0 if result["failures"] == 0 and result["exit_status"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
