"""Benchmark of how soon two processes on this machine find each other (Fast DDS discovery); not a test.

Each pair is two fresh processes: one makes a fresh rclpy context with a subscriber, then starts the second, which
publishes a std_msgs/String every 50 ms (each message carries the publisher's time since its start), and
measures the time from starting the process to the first delivered message and which message it was (a
first message sent after 0 s means the earlier ones were lost while the two had not yet found each other).

Run in the same run, same machine:

- ``avr``: avr_interfaces/fastdds_profiles.xml (what every avr process loads);
- ``heartbeat_only``: the same profile without its participant section (Fast DDS's 3 s re-announcement), the
  baseline.

Figures per profile (discovery_<profile>_*): median seconds to the first message, the slowest pair, and how many pairs lost messages
sent in their first second; discovery_avr_over_heartbeat_only_first_median: avr's median over the baseline's.
``--quick``: one pair per profile instead of 12.

    .venv/bin/python bench/bench_discovery.py [--pairs N] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "avr_interfaces" / "avr_interfaces" / "fastdds_profiles.xml"
PAIRS, QUICK_PAIRS = 12, 1
PROFILES = ("avr", "heartbeat_only")
FIGURES = (*(f"discovery_{name}_{what}" for name in PROFILES for what in ("pairs", "late_pairs", "first_median_s",
                                                                          "first_max_s")),
           "discovery_avr_over_heartbeat_only_first_median")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

_PUBLISHER = """
import os, sys, time
import rclpy
from std_msgs.msg import String
ctx = rclpy.Context()
rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
node = rclpy.create_node("bench_discovery_publisher", context=ctx)
pub = node.create_publisher(String, "bench_discovery", 10)
t0 = time.monotonic()
while time.monotonic() - t0 < float(sys.argv[1]):
    pub.publish(String(data=repr(time.monotonic() - t0)))
    time.sleep(0.05)
"""


def _pair(limit_s: float) -> tuple[float, float] | None:
    """(seconds to the first message, the publisher's time of that message), or None if none came in time."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    got: list[tuple[float, float]] = []
    try:
        node = rclpy.create_node("bench_discovery_subscriber", context=ctx)

        def on_message(msg: String) -> None:
            got.append((time.monotonic(), float(msg.data)))

        node.create_subscription(String, "bench_discovery", on_message, 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        proc = subprocess.Popen([sys.executable, "-c", _PUBLISHER, str(limit_s)])
        t0 = time.monotonic()
        try:
            while not got and time.monotonic() - t0 < limit_s:
                ex.spin_once(timeout_sec=0.05)
        finally:
            proc.kill()
            proc.wait()
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return (got[0][0] - t0, got[0][1]) if got else None


def _heartbeat_only(path: Path) -> None:
    text = PROFILE.read_text(encoding="utf-8")
    stripped = re.sub(r"<participant .*?</participant>", "", text, flags=re.S)
    if stripped == text:
        raise SystemExit(f"{PROFILE} has no participant section: nothing to compare")
    path.write_text(stripped, encoding="utf-8")


def _profile(name: str, profile: Path, pairs: int, limit_s: float) -> dict[str, float]:
    """The figures of ``pairs`` process pairs under ``profile``, printed and returned (keys discovery_<name>_*)."""
    # Fast DDS reads its profile file once per process, and a pair is two fresh processes, as in a bring-up
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    results: list[tuple[float, float] | None] = []
    for _ in tqdm(range(pairs), desc=name, unit="pair"):
        out = subprocess.run([sys.executable, __file__, "--one", "--limit", str(limit_s)], env=env,
                             check=True, capture_output=True, text=True).stdout
        found = json.loads(out.strip().splitlines()[-1])
        results.append((float(found[0]), float(found[1])) if found else None)
    firsts = [r[0] for r in results if r is not None]
    late = sum(1 for r in results if r is None or r[1] >= 1.0)
    figures = {f"discovery_{name}_pairs": float(pairs), f"discovery_{name}_late_pairs": float(late),
               f"discovery_{name}_first_median_s": statistics.median(firsts) if firsts else float("nan"),
               f"discovery_{name}_first_max_s": max(firsts) if firsts else float("nan")}
    print(f"{name}: pairs {pairs}, first message median {figures[f'discovery_{name}_first_median_s']:.2f} s, "
          f"slowest {figures[f'discovery_{name}_first_max_s']:.2f} s, pairs that lost the first second's "
          f"messages {late}", flush=True)
    return figures


def run(quick: bool = False, pairs: int | None = None, limit_s: float = 10.0) -> dict[str, float]:
    """Both profiles, measured in the same run (tools/bench.py calls this); ``quick``: one pair each."""
    n = pairs if pairs is not None else (QUICK_PAIRS if quick else PAIRS)
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        baseline = Path(tmp) / "heartbeat_only.xml"
        _heartbeat_only(baseline)
        for name, profile in zip(PROFILES, (PROFILE, baseline)):
            figures.update(_profile(name, profile, n, limit_s))
    figures["discovery_avr_over_heartbeat_only_first_median"] = (figures["discovery_avr_first_median_s"]
                                                                 / figures["discovery_heartbeat_only_first_median_s"])
    print(f"avr's median over the baseline's: {figures['discovery_avr_over_heartbeat_only_first_median']:.2f}",
          flush=True)
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, help=f"process pairs per profile (default {PAIRS}, {QUICK_PAIRS} with --quick)")
    ap.add_argument("--quick", action="store_true", help="one pair per profile (the CI smoke)")
    ap.add_argument("--limit", type=float, default=10.0, help="seconds to wait for a first message (default 10)")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # one pair, printed as JSON (by _profile)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(_pair(args.limit)))
    else:
        if args.pairs is not None and args.pairs < 1:
            ap.error(f"--pairs must be >= 1, got {args.pairs}")
        run(args.quick, args.pairs, args.limit)
    return 0


if __name__ == "__main__":
    sys.exit(main())
