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

Hostile (issue 32): ``--hostile`` (with ``--layout processes``) starts, once the first episode is
decided, a process of its own on the soak's domain that cycles through the attacks of issue 32
(:data:`ATTACKS`) while the soak runs, and adds an assertion summary (``hostile.checks``): every
episode decided or refused for one of :data:`RIGHT_REASONS`, the planner's RSS within 50 MB of its
value after ``--warmup`` decisions, no node of the graph gone.

Usage: ``.venv/bin/python tools/soak.py --layout one-process --episodes 200 [--scenario cups]``;
``.venv/bin/python tools/soak.py --layout processes --hostile --episodes 200 --step-timeout 5``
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


def _watch(proc: subprocess.Popen, heard: list[float], stall_s: float, hung: list[bool]) -> None:
    """Kill ``proc`` (by its pid) once it has printed nothing for ``stall_s`` seconds: a hang."""
    while proc.poll() is None:
        if time.monotonic() - heard[0] > stall_s:
            hung.append(True)
            proc.kill()
            return
        time.sleep(1.0)


def _drain(stream, sink: list[str]) -> None:
    for line in stream:
        sink.append(line)


def soak(layout: str, episodes: int, scenario: str, seed: int, domain_id: int, warmup: int,
         extra: list[str], hostile: bool = False, attack_period: float = 6.0,
         stall_s: float = 300.0) -> dict:
    env = workspace_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id), MPLBACKEND="Agg")
    runs = Path(tempfile.mkdtemp(prefix="avr_soak_"))
    helpers: list[subprocess.Popen] = []
    helper_err: list[str] = []
    worker: subprocess.Popen | None = None  # the hostile neighbour (``hostile``)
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
        attacks: list[str] = []

        def start_worker() -> subprocess.Popen:
            """The hostile neighbour, once the run is going (it copies the nodes' announcements;
            a planner that finds another publisher of avr/episode at start-up refuses the run,
            rightly, before any episode)."""
            w = subprocess.Popen([sys.executable, __file__, "--hostile-worker", "--attack-period",
                                  str(attack_period)], env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
            threading.Thread(target=_drain, args=(w.stdout, attacks), daemon=True).start()
            threading.Thread(target=_drain, args=(w.stderr, helper_err), daemon=True).start()
            return w
        exe = find_executable("avr_nodes", "planner", env)
        t0 = time.monotonic()
        proc = subprocess.Popen([str(exe), *planner_args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, bufsize=1)
        err: list[str] = []
        threading.Thread(target=_drain, args=(proc.stderr, err), daemon=True).start()
        decided = correct = 0
        samples: list[float] = []
        heard = [time.monotonic()]  # when the planner last printed a line
        hung: list[bool] = []
        threading.Thread(target=_watch, args=(proc, heard, stall_s, hung), daemon=True).start()
        assert proc.stdout is not None
        for line in proc.stdout:
            heard[0] = time.monotonic()
            if line.startswith("decision:"):
                decided += 1
                if hostile and worker is None:
                    worker = start_worker()
                correct += " -- correct" in line
                r = rss_mb(proc.pid)
                if r is not None:
                    samples.append(r)
        rc = proc.wait()
        wall = time.monotonic() - t0
        # no node of the graph ended (none is restarted by hand)
        alive = all(h.poll() is None for h in helpers)
    finally:
        if worker is not None:
            _stop([worker])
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
        # the planner printed nothing for stall_s seconds and was killed (a hang)
        "hung": bool(hung),
    } | (_hostile_summary(err, attacks, warmup, samples, alive and not hung, episodes, decided)
         if hostile else {})


def _hostile_summary(err: list[str], attacks: list[str], warmup: int, samples: list[float],
                     alive: bool, episodes: int, decided: int) -> dict:
    reasons = failure_reasons(err)
    done = [a.split()[1] for a in attacks if a.startswith("attack ")]
    verdict = judge({"episodes": episodes, "decided": decided}, reasons, warmup, samples, alive)
    return {"hostile": {"attacks": {a: done.count(a) for a in ATTACKS}, **verdict}}


def failure_reasons(err: list[str]) -> list[str]:
    """The reason of each ``planner: episode N failed: ...`` line of the planner's stderr, with the lines that
    continue it (a refusal of several lines: indented ones, ``fix: ...``) joined to it."""
    reasons: list[str] = []
    continued = False
    for line in err:
        if line.startswith("planner: episode ") and " failed: " in line:
            reasons.append(line.split(" failed: ", 1)[1].strip())
            continued = True
        elif continued and (line.startswith("  ") or line.startswith("fix: ")):
            reasons[-1] += " " + line.strip()
        else:
            continued = False
    return reasons


# -- the hostile neighbour (issue 32): a process of its own on the soak's domain ---------------
#: the attacks it cycles through, one per ``--attack-period`` (the graph's answer to each:
#: docs/reliability.md); the CameraInfo and robot-boundary attacks (items 1, 7) need the robot
#: layout, which the soak does not run
ATTACKS = ("future", "spoof", "announcements", "step_flood", "travel", "quiet")
#: the largest stamp a builtin_interfaces/Time carries (int32 seconds)
FAR_S = 2**31 - 1
#: the reasons an episode may be refused for while the hostile neighbour attacks (the planner's)
RIGHT_REASONS = {
    "flood": "the graph's topics were flooded during this step",
    "conflict": "with 2 different settings, a conflict",
    "second_planner": "another planner runs on ROS_DOMAIN_ID",
}


def hostile_worker(period: float) -> int:
    """Cycle through :data:`ATTACKS` until SIGINT, printing ``attack <name>`` as each starts."""
    sys.path[:0] = [str(ROOT / "avr_interfaces"), str(ROOT / "avr_nodes")]
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from avr_interfaces import conversions as cv
    from avr_interfaces import topics
    from avr_nodes.nodes.consistency import fingerprint

    rclpy.init()
    node = rclpy.create_node("soak_hostile")
    heard: dict = {"info": {}, "verdict": None}
    forging = threading.Event()
    travel = topics.create_publisher(node, topics.TRAVEL)

    def on_info(msg: String) -> None:
        try:
            info = cv.NodeInfo.from_msg(msg)
        except cv.ConversionError:
            return
        heard["info"].setdefault(info.role, info)  # the first: the real node's

    def on_verdict(msg: String) -> None:
        heard["verdict"] = msg.data

    def on_move(msg) -> None:  # the running step's stamp, 1e300 rad
        if forging.is_set():
            travel.publish(cv.TravelReport(1e300, 1.0, msg.header).to_msg())

    subs = [topics.create_subscription(node, topics.NODE_INFO, on_info),
            topics.create_subscription(node, topics.TERMINATION, on_verdict),
            topics.create_subscription(node, topics.MOVE, on_move)]
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()

    def once(t, msgs: list, hold: float = 0.0) -> None:
        """Publish ``msgs`` on ``t`` from a publisher made for them, then remove it."""
        pub = topics.create_publisher(node, t)
        deadline = time.monotonic() + 2.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        for m in msgs:
            pub.publish(m)
            pub.wait_for_all_acked(Duration(seconds=2))
        time.sleep(hold)
        node.destroy_publisher(pub)

    def future() -> None:
        stamp = {"sec": FAR_S, "nanosec": 999_999_999}
        header = cv.make_header(FAR_S * 10**9 + 999_999_999)
        once(topics.EPISODE, [cv.EpisodeStart(0, 0, "recognize", header, "", {}).to_msg()])
        reset = {"header": {"stamp": stamp, "frame_id": ""}, "object": "x", "pose_deg": [0.0],
                 "seed": 0}
        once(topics.SIM_RESET, [String(data=json.dumps(reset))])

    def spoof() -> None:
        msgs = []
        sim, term = heard["info"].get("simulator"), heard["info"].get("termination")
        if sim is not None:  # the simulator's announcement, its fingerprint, other settings
            other = {**sim.settings, "fixed_elevation_deg": 30.0}
            msgs.append(cv.NodeInfo(sim.node, sim.role, sim.scenario, sim.fingerprint, other))
        if term is not None:  # a second, self-consistent termination: a conflict while it is there
            other = {**term.settings, "t_max": int(term.settings.get("t_max", 5)) + 1}
            msgs.append(cv.NodeInfo(term.node, term.role, term.scenario, fingerprint(other), other))
        once(topics.NODE_INFO, [m.to_msg() for m in msgs], hold=0.5)

    def announcements() -> None:
        huge, small = {"pad": "x" * 900_000}, {"pad": "x" * 1000}
        msgs = [cv.NodeInfo(f"stranger-{i}", "termination", "cups", "f" * 16, huge)
                for i in range(30)]
        msgs += [cv.NodeInfo(f"stranger-{i}", "termination", "cups", fingerprint(small), small)
                 for i in range(128)]
        once(topics.NODE_INFO, [m.to_msg() for m in msgs])

    def step_flood() -> None:
        if heard["verdict"] is None:
            return
        real = json.loads(heard["verdict"])
        msgs = []
        for i in range(200):  # valid-looking verdicts of no step: 1 ... 200 s after the epoch
            real["header"]["stamp"] = {"sec": i + 1, "nanosec": 0}
            msgs.append(String(data=json.dumps(real, sort_keys=True)))
        senders = [rclpy.create_node(f"soak_hostile_{i}") for i in range(3)]
        pubs = [topics.create_publisher(n, topics.TERMINATION) for n in senders]
        end = time.monotonic() + period
        while time.monotonic() < end:
            for i, m in enumerate(msgs):
                pubs[i % 3].publish(m)
        for n in senders:
            n.destroy_node()

    def forge_travel() -> None:
        forging.set()
        time.sleep(period)
        forging.clear()

    run = {"future": future, "spoof": spoof, "announcements": announcements,
           "step_flood": step_flood, "travel": forge_travel, "quiet": lambda: time.sleep(period)}
    try:
        while True:
            for name in ATTACKS:
                print(f"attack {name}", flush=True)
                t0 = time.monotonic()
                run[name]()
                time.sleep(max(0.0, period - (time.monotonic() - t0)))
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown()
        for s in subs:
            node.destroy_subscription(s)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def judge(result: dict, reasons: list[str], warmup: int, samples: list[float], alive: bool,
          rss_limit_mb: float = 50.0) -> dict:
    """The hostile soak's assertions: every episode decided or refused for one of
    :data:`RIGHT_REASONS`, the planner's RSS within ``rss_limit_mb`` of its value after ``warmup``
    decisions, no node of the graph gone and the planner not hung (``alive``)."""
    by_reason = {k: sum(v in r for r in reasons) for k, v in RIGHT_REASONS.items()}
    wrong = [r[:300] for r in reasons if not any(v in r for v in RIGHT_REASONS.values())]
    not_run = result["episodes"] - result["decided"] - len(reasons)
    at = min(warmup, len(samples)) - 1
    over = round(max(samples[at:]) - samples[at], 1) if samples else None
    checks = {
        "every_episode_decided_or_refused_for_its_reason": not wrong and not_run == 0,
        f"planner_rss_within_{rss_limit_mb:g}_mb_of_warmup": over is not None
        and over <= rss_limit_mb,
        "no_node_gone_and_no_hang": alive,
    }
    return {"refused_by_reason": by_reason, "wrong_reasons": wrong[:10], "not_run": not_run,
            "rss_mb_max_over_warmup": over, "checks": checks, "ok": all(checks.values())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--layout", choices=("one-process", "processes"), default="one-process")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--scenario", default="cups")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--warmup", type=int, default=10, help="decisions before the RSS baseline of the growth figure")
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--json", type=Path, help="also write the result here")
    p.add_argument("--hostile", action="store_true",
                   help="a process of its own cycles through the attacks of issue 32 while the "
                   "soak runs (needs --layout processes); the result then has an assertion summary "
                   "and the exit status is 1 unless every check holds")
    p.add_argument("--attack-period", type=float, default=6.0,
                   help="seconds per attack of --hostile")
    p.add_argument("--stall-s", type=float, default=300.0,
                   help="kill the planner when it prints nothing for this long (a hang; 'hung' in "
                   "the result)")
    p.add_argument("--hostile-worker", action="store_true", help=argparse.SUPPRESS)
    ns, extra = p.parse_known_args(argv)
    if ns.hostile_worker:
        return hostile_worker(ns.attack_period)
    if ns.hostile and ns.layout != "processes":
        p.error("--hostile needs --layout processes (every node in a process of its own)")
    if ns.episodes < 1:
        p.error("--episodes must be >= 1")
    result = soak(ns.layout, ns.episodes, ns.scenario, ns.seed, ns.domain_id, ns.warmup, extra,
                  ns.hostile, ns.attack_period, ns.stall_s)
    text = json.dumps(result, indent=1)
    print(text)
    if ns.json is not None:
        ns.json.write_text(text + "\n")
    if ns.hostile:
        return 0 if result["hostile"]["ok"] else 1
    return 0 if result["failures"] == 0 and result["exit_status"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
