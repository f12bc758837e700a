"""Shared by the tests in tests/reliability/: a probe node that injects messages and collects answers.

Holds no tests itself. A node under test and a :class:`Probe` spin on one SingleThreadedExecutor of the
test's own rclpy.Context (``bench``); the probe publishes on any topic of the graph contract and keeps
every message it receives per topic, so a test injects a bad message, then a good one, and checks that
the bad one was refused with a clear error on ``avr/errors`` while the good one was still handled.

``dropped(node)`` reads the counter of refused input that every node is to expose (see
docs/reliability.md): ``node.dropped``, a mapping kind -> count (``collections.Counter``).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from rclpy.executors import SingleThreadedExecutor

from avr_interfaces import conversions as cv
from avr_interfaces import frames, topics
from avr_nodes.core.types import Belief
from support.nodes_harness import CLASSES, render
from support.ros import spin_until

#: topics whose messages the probe collects
WATCHED = (topics.IMAGE, topics.CAMERA_POSE, topics.FEATURES, topics.BELIEF, topics.CLASS_PROBABILITIES,
           topics.TERMINATION, topics.POSE_ESTIMATE, topics.NEXT_MOVE, topics.ERRORS, topics.SIM_STATUS,
           topics.DECISION)


class Probe:
    """A node that publishes on any avr topic and records what arrives on the watched ones."""

    def __init__(self, ctx: Any, watched: tuple[topics.Topic, ...] = WATCHED) -> None:
        import rclpy

        self.node = rclpy.create_node("reliability_probe", context=ctx)
        self.got: dict[str, list[Any]] = defaultdict(list)
        self.pubs: dict[str, Any] = {}
        self.subs = [topics.create_subscription(self.node, t, self._keep(t.name)) for t in watched]

    def _keep(self, name: str) -> Callable[[Any], None]:
        return lambda msg: self.got[name].append(msg)

    def publisher(self, t: topics.Topic) -> Any:
        if t.name not in self.pubs:
            self.pubs[t.name] = topics.create_publisher(self.node, t)
        return self.pubs[t.name]

    def publish(self, t: topics.Topic, msg: Any) -> None:
        self.publisher(t).publish(msg)

    # -- what arrived ---------------------------------------------------------------------------------
    def stamps(self, t: topics.Topic) -> list[int]:
        return [cv.stamp_of(m) for m in self.got[t.name]]

    def errors(self) -> list[cv.NodeError]:
        return [cv.NodeError.from_msg(m) for m in self.got[topics.ERRORS.name]]

    def error_for(self, stamp: int) -> cv.NodeError | None:
        return next((e for e in self.errors() if cv.stamp_to_ns(e.header) == stamp), None)

    def status(self) -> list[cv.Status]:
        return [cv.Status.from_msg(m) for m in self.got[topics.SIM_STATUS.name]]


class Bench:
    """A node under test, a probe and the executor that spins both."""

    def __init__(self, ctx: Any, node: Any, probe: Probe, executor: Any) -> None:
        self.ctx, self.node, self.probe, self.executor = ctx, node, probe, executor

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
        return spin_until(self.executor, condition, timeout=timeout)

    def connect(self, inputs: tuple[topics.Topic, ...], outputs: tuple[topics.Topic, ...] = ()) -> None:
        """Wait until the probe's publishers on ``inputs`` reach the node and the node's ``outputs`` reach the probe."""
        for t in inputs:
            self.probe.publisher(t)
        me = self.probe.node.get_fully_qualified_name()

        def ready() -> bool:
            pubs_ok = all(self.probe.pubs[t.name].get_subscription_count() >= 1 for t in inputs)
            subs_ok = all(any(i.node_name == self.node.get_name() for i in
                              self.probe.node.get_publishers_info_by_topic("/" + t.name)) for t in outputs)
            return pubs_ok and subs_ok and bool(me)

        assert self.spin_until(ready, timeout=10.0), f"the probe and {self.node.get_name()} did not match"


@contextmanager
def bench(ctx: Any, node: Any, inputs: tuple[topics.Topic, ...], outputs: tuple[topics.Topic, ...] = ()
          ) -> Iterator[Bench]:
    """Spin ``node`` with a probe on ``ctx``; destroys both afterwards."""
    probe = Probe(ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe.node)
    b = Bench(ctx, node, probe, ex)
    try:
        b.connect(inputs, outputs)
        yield b
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        node.destroy_node()


def dropped(node: Any) -> int:
    """Total count of refused input messages of a node (the ``dropped`` counter of docs/reliability.md)."""
    counter = getattr(node, "dropped", None)
    if counter is None:
        raise AssertionError(f"node {node.get_name()} has no 'dropped' counter of refused messages "
                             "(a mapping kind -> count)")
    return int(sum(dict(counter).values()))


# --------------------------------------------------------------------------------------------- messages
def header(stamp: int, frame: str = frames.OBJECT) -> Any:
    return cv.make_header(stamp, frame)


def episode_msg(stamp: int, seed: int = 0, episode: int = 0, mode: str = "recognize") -> Any:
    return cv.EpisodeStart(episode, seed, mode, header(stamp)).to_msg()


def uniform_belief(class_names: tuple[str, ...], space: Any, per_class: int = 60) -> Belief:
    k = len(class_names)
    m = k * per_class
    az = np.tile(np.arange(per_class) * (360.0 / per_class), k)
    return Belief(class_names, np.repeat(np.arange(k), per_class), az.reshape(m, 1), np.full(m, 1.0 / m), space)


def belief_cloud(belief: Belief, stamp: int, precision: str = "float64") -> Any:
    return cv.belief_to_cloud(belief, header(stamp), precision=precision)


def raw_belief_cloud(belief: Belief, stamp: int) -> Any:
    """A float64 cloud whose weight and class fields are written without the encoder's checks (to inject bad ones)."""
    good = cv.belief_to_cloud(uniform_belief(belief.class_names, belief.space, belief.size // belief.n_classes),
                              header(stamp), precision="float64")
    fields = {f.name: f for f in good.fields}
    rec = np.frombuffer(bytes(good.data), dtype=np.uint8).reshape(belief.size, good.point_step).copy()

    def put(name: str, values: np.ndarray) -> None:
        f = fields[name]
        dt = "<f4" if f.datatype == 7 else "<f8"
        size = 4 if dt == "<f4" else 8
        rec[:, f.offset:f.offset + size] = np.asarray(values, dtype=dt).reshape(-1, 1).view(np.uint8)

    put("class", belief.classes.astype(np.float64))
    put("weight", belief.weights)
    put("azimuth", np.radians(belief.poses[:, 0]))
    put("azimuth_deg", belief.poses[:, 0])
    good.data = rec.tobytes()
    return good


START = 1_000  # the episode-start stamp of the probe tests


def features_msg(parts, stamp: int, pose: float = 40.0, cls: int = 0):
    """Features of the synthetic class ``cls`` seen at ``pose``, stamped ``stamp``."""
    f = parts.extractor.observe(render(CLASSES[cls], np.array([pose])))
    return cv.features_to_msg(f, header(stamp, frames.CAMERA_OPTICAL), precision="float64")


def move_msg(stamp: int, deg: float = 20.0):
    """A 1-D move of ``deg`` degrees stamped ``stamp``."""
    return cv.move_to_msg([deg], header(stamp))


def ask_for(b: Bench, stamps: Any) -> None:
    """Publish the moves that ask for the captures ``stamps`` (as the planner does) and wait until the termination
    node under test knows them: it counts only beliefs of captures asked for."""
    stamps = list(stamps)
    for s in stamps:
        b.probe.publish(topics.MOVE, move_msg(s))
    assert b.spin_until(lambda: all(b.node.asked.asked(s) for s in stamps)), f"termination did not get moves {stamps}"
