"""Record the sample bag: one cups episode of the whole graph with a Recorder on every topic, in one process.

    .venv/bin/python bags/record_sample.py [--seed 1] [--output bags/cups_sample]

The same bring-up as ``planner`` (pybullet simulator, feature_extractor, belief_fusion, viewpoint_policy
with policy rl, termination, planner; one MultiThreadedExecutor) plus ``avr_nodes.nodes.recorder.Recorder``
created before the graph, so no message is missed. Prints the planner's per-step table.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO / "avr_interfaces"), str(REPO / "avr_nodes"), str(REPO / "sim")]
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="cups")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--policy", default="rl", choices=("rl", "random", "info_gain"))
    p.add_argument("--output", type=Path, default=REPO / "bags" / "cups_sample")
    args = p.parse_args(argv)

    from avr_nodes.nodes.recorder import Recorder, install_signal_handlers

    install_signal_handlers()
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    from avr_nodes.nodes import components
    from avr_nodes.nodes.planner import PlannerNode, make_graph_nodes, run

    parts = components.load(args.scenario)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    recorder = Recorder(context=ctx, bag_path=args.output,
                        custom_data={"scenario": args.scenario, "seed": str(args.seed), "policy": args.policy,
                                     "command": "bags/record_sample.py " + " ".join(argv or sys.argv[1:])})
    nodes = [recorder, *make_graph_nodes(parts, ctx, args.policy, scenario=args.scenario)]
    nodes.append(PlannerNode(parts, context=ctx, parameter_overrides=[Parameter("scenario", value=args.scenario)]))
    executor = MultiThreadedExecutor(context=ctx)
    for n in nodes:
        executor.add_node(n)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        run(nodes[-1], 1, args.seed, "recognize", None)
    finally:
        summary = recorder.close()
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        ctx.try_shutdown()
    print(f"bag {summary.path}: {summary.message_count} messages "
          f"({', '.join(f'{k} {v}' for k, v in summary.written.items() if v)}), {summary.dropped} dropped")
    return 0 if not summary.dropped and summary.error is None else 1


if __name__ == "__main__":
    sys.exit(main())
