"""Bring-up of the whole graph in one process: every node but the planner, sharing one ``Components``,
and the one executor that spins them.

The simulator (the simulation package's node, or a stand-in from ``simulator_factory``), feature_extractor,
belief_fusion, viewpoint_policy and termination, each its own rclpy Node on the caller's context; the
caller adds them (and the planner) to a :class:`GraphSpinner`, which spins them on a background thread
while the planner's blocking episode loop runs in the caller's thread.

Why the EventsExecutor (measured, docs/graph.md "Performance"): the Python executors rebuild a wait set of
every entity of every node for each callback they run; with six nodes (~30 subscriptions) that costs
milliseconds per hand-off, and the MultiThreadedExecutor adds thread hand-offs that fight over the GIL
on two cores. rclpy's ``EventsExecutor`` queues the middleware's per-message events in C++ and runs the
callbacks on one thread in arrival order. Its ``spin()`` without a timeout busy-waits in this rclpy
(7.1.6): ``EventsQueue::Run`` waits until ``steady_clock::time_point::max()``, which libstdc++ converts to
a system_clock deadline that overflows, so the wait returns at once and the loop holds the queue mutex
nearly all the time; a thread that publishes (the planner) enters the middleware's new-message callback,
which must take that mutex, and starves (the "hang"). Spinning in bounded slices
(``spin_until_future_complete`` with a timeout, a finite deadline) waits properly.
"""
from __future__ import annotations

import io
import logging
import threading
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Protocol

from rclpy.context import Context
from rclpy.node import Node

from avr_nodes import simulation
from avr_nodes.core.view_sets.uses import serves_params

from .. import components
from ..common import describe, ensure_local_discovery, guard_callbacks

if TYPE_CHECKING:
    from rclpy.executors import Executor

log = logging.getLogger(__name__)

#: the executors a GraphSpinner can run: 'events' (the default: rclpy.experimental.EventsExecutor),
#: 'single' and 'multi' (rclpy's Python executors, kept for comparison in bench/bench_nodes.py)
EXECUTOR_KINDS = ("events", "single", "multi")
#: seconds per bounded spin of the EventsExecutor (the longest a stop request waits)
SPIN_SLICE_S = 0.25


class SimulatorFactory(Protocol):
    """Makes a node that stands in for the simulation package's simulator (tests: a synthetic renderer)."""

    def __call__(self, *, context: Context) -> Node: ...


def make_graph_nodes(parts: components.Components, context: Context, policy: str | None = "rl",
                     with_simulator: bool = True, simulator_factory: SimulatorFactory | None = None,
                     scenario: str | None = None, layout: str = "simulator") -> list[Node]:
    """Every node of the graph except the planner, on ``context`` (the simulator first).

    ``layout`` 'robot' (``arm_layout``): the simulation package's stand-in robot and the viewpoint_driver instead
    of the simulator.
    ``policy`` None leaves the viewpoint_policy node's parameter to the parameter file (default rl);
    ``scenario`` sets every node's ``scenario`` parameter (they share ``parts``).
    """
    from rclpy.parameter import Parameter

    from ..belief_fusion import BeliefFusionNode
    from ..feature_extractor import FeatureExtractorNode
    from ..termination import TerminationNode
    from ..viewpoint_policy import ViewpointPolicyNode

    common = [] if scenario is None else [Parameter("scenario", value=scenario)]
    from .arm_layout import check_layout, make_robot_nodes

    nodes: list[Node] = []
    try:
        if with_simulator and check_layout(layout) == "robot":
            nodes.extend(make_robot_nodes(parts, context))
        elif with_simulator and simulator_factory is None and serves_params(parts.scenario_params, "evaluation"):
            from ..view_set_camera import view_set_camera  # photographs in place of the simulator (core.view_sets)

            nodes.append(view_set_camera(parts, context))
        elif with_simulator:
            if simulator_factory is None:
                # the scenario's settings win over a parameter file's (whose keys are the scenario's, not the node's)
                sim_params = [Parameter(k, value=v) for k, v in parts.simulator_settings.items()]
                nodes.append(simulation.simulator_node()(context=context, parameter_overrides=sim_params))
            else:
                nodes.append(simulator_factory(context=context))
        nodes.append(FeatureExtractorNode(parts, context=context, parameter_overrides=list(common)))
        nodes.append(BeliefFusionNode(parts, context=context, parameter_overrides=list(common)))
        chosen = [] if policy is None else [Parameter("policy", value=policy)]
        nodes.append(ViewpointPolicyNode(parts, context=context, parameter_overrides=common + chosen))
        nodes.append(TerminationNode(parts, context=context, parameter_overrides=list(common)))
    except BaseException:
        for n in nodes:
            n.destroy_node()
        raise
    return nodes


def effective_policy(nodes: Sequence[Node], mode: str) -> str:
    """The policy the graph's viewpoint-policy node runs (``random`` in train mode), or ``external`` when it
    runs in another process (``--coordinator-only``)."""
    if mode == "train":
        return "random"
    from ..viewpoint_policy import ViewpointPolicyNode

    for n in nodes:
        if isinstance(n, ViewpointPolicyNode):
            return str(n.params["policy"])
    return "external"


class GraphSpinner:
    """One executor spinning ``nodes`` on a background (daemon) thread: the executor of the in-process graph
    (planner, replay, bench).

    Use as a context manager, or ``start()`` / ``stop()``. Stop it before the nodes are destroyed (the
    EventsExecutor unregisters its middleware callbacks on shutdown). Every callback of its nodes is guarded
    (``common.guard_callbacks``, also those made while spinning): its unexpected exception is reported on
    ``avr/errors`` and the node goes on. Should the executor stop all the same (an exception of the executor
    itself, or one beyond ``Exception``), it is logged, kept in ``error``, and every node with an
    ``executor_stopped(reason)`` method (the planner) is told at once.
    """

    def __init__(self, context: Context, nodes: Iterable[Node] = (), kind: str = "events") -> None:
        if kind not in EXECUTOR_KINDS:
            raise ValueError(f"unknown executor kind {kind!r}: use one of {EXECUTOR_KINDS}")
        self.context = context
        self.kind = kind
        self.executor: Executor = make_executor(context, kind)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._nodes: list[Node] = []  # what it spins (guarded, told when it stops)
        for n in nodes:
            self.add(n)

    def add(self, node: Node) -> None:
        """Spin ``node`` too (also while spinning), its callbacks guarded."""
        guard_callbacks(node)
        self._nodes.append(node)
        self.executor.add_node(node)

    def start(self) -> GraphSpinner:
        if self._thread is not None:
            raise RuntimeError("GraphSpinner.start: already started")
        self._thread = threading.Thread(target=self._spin, name=f"avr-{self.kind}-executor", daemon=True)
        self._thread.start()
        return self

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        from rclpy.task import Future

        try:
            if self.kind != "events":
                self.executor.spin()
                return
            while not self._stop.is_set() and self.context.ok():
                # a bounded deadline: see the module docstring (spin() busy-waits); a fresh future never completes
                self.executor.spin_until_future_complete(Future(), timeout_sec=SPIN_SLICE_S)
                for node in list(self._nodes):  # callbacks made since (subscriptions made anew)
                    guard_callbacks(node)
        except ExternalShutdownException:
            pass
        except BaseException as err:  # the spinning ends: keep it for the caller, tell the nodes
            if not self._stop.is_set():
                self.error = err
                log.error("the graph's executor stopped: %s: %s", type(err).__name__, err, exc_info=True)
                self._tell_stopped(f"the graph's executor stopped: {type(err).__name__}: {err}")

    def _tell_stopped(self, reason: str) -> None:
        """Every node with an ``executor_stopped(reason)`` method is told that nothing spins it any more."""
        for node in list(self._nodes):
            hook = getattr(node, "executor_stopped", None)
            if callable(hook):
                try:
                    hook(reason)
                except Exception:  # noqa: BLE001 - one node's hook must not keep the others from hearing it
                    log.exception("%s.executor_stopped failed", node.get_name())

    def stop(self, timeout: float = 10.0) -> None:
        """Stop spinning and join the thread (a thread still inside rclpy at interpreter exit aborts the
        process: "terminate called without an active exception")."""
        self._stop.set()
        self.executor.shutdown(timeout_sec=timeout)
        if self._thread is not None:
            self._thread.join(timeout=timeout)

    def __enter__(self) -> GraphSpinner:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def make_executor(context: Context, kind: str = "events") -> Executor:
    """The executor of ``kind`` (see EXECUTOR_KINDS) on ``context``."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    if kind == "events":
        import sys

        from rclpy.experimental import EventsExecutor

        try:
            return EventsExecutor(context=context)
        except io.UnsupportedOperation:  # it calls faulthandler.enable(), which needs a sys.stderr with a
            saved, sys.stderr = sys.stderr, sys.__stderr__  # file descriptor (pytest's capsys has none)
            try:
                return EventsExecutor(context=context)
            finally:
                sys.stderr = saved
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind == "multi":
        return MultiThreadedExecutor(context=context)
    raise ValueError(f"unknown executor kind {kind!r}: use one of {EXECUTOR_KINDS}")


def main(argv: Sequence[str] | None = None) -> int:
    """Every node but the planner in one process, until Ctrl-C / SIGTERM (``planner --coordinator-only``
    coordinates them from another process; the bench's two-process figure)."""
    import argparse
    import sys

    import rclpy

    from avr_nodes.bags.recorder import install_signal_handlers
    from avr_nodes.core.policy import policy_arg

    p = argparse.ArgumentParser(prog="python -m avr_nodes.nodes.planner.bringup", description=main.__doc__)
    p.add_argument("--scenario", default="cups", help="scenario name or file (default cups)")
    p.add_argument("--policy", type=policy_arg, default="rl", help="viewpoint policy (default rl; plug-ins too)")
    p.add_argument("--executor", choices=EXECUTOR_KINDS, default="events", help="executor (default events)")
    p.add_argument("--layout", choices=("simulator", "robot"), default="simulator",
                   help="simulator (default) or robot: the stand-in robot and the viewpoint_driver (docs/your-arm.md)")
    ns = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    ensure_local_discovery()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        parts = components.load(ns.scenario)
    except Exception as err:  # an unknown scenario, a model file it refuses, no experience base for rl, ...
        print(f"bringup: cannot load scenario {ns.scenario}: {describe(err)}", file=sys.stderr)
        return 2
    install_signal_handlers()  # SIGTERM -> SystemExit: the finally below still stops the executor
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = make_graph_nodes(parts, ctx, ns.policy, scenario=ns.scenario, layout=ns.layout)
    spinner = GraphSpinner(ctx, nodes, ns.executor)
    try:
        spinner.start()
        first = "robot, viewpoint_driver" if ns.layout == "robot" else "simulator"
        print(f"bringup: ready: {first}, feature_extractor, belief_fusion, viewpoint_policy ({ns.policy}) and "
              f"termination on scenario {ns.scenario} ({ns.executor} executor)", flush=True)
        while spinner.error is None and ctx.ok():
            threading.Event().wait(1.0)
        return 1 if spinner.error is not None else 0
    except (KeyboardInterrupt, SystemExit):
        return 0
    finally:
        spinner.stop()
        for n in nodes:
            n.destroy_node()
        ctx.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
