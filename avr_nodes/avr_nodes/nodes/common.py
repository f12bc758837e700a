"""What every avr node shares: discovery defaults, declared-and-validated parameters, stamp bookkeeping, the
guard of every callback (``guard_callbacks``), the stand-alone entry point (``run_single``). The recognition nodes' scaffold is ``base.RecognitionNode``.

Nothing here computes anything of the recognition: the nodes convert messages with ``avr_interfaces``
and call ``avr_nodes.core``.
"""
from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections import Counter, OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from avr_interfaces import conversions as cv
from avr_interfaces import qos, topics
from avr_nodes.core.params import Param, ParameterError
from avr_nodes.core.scenario import SCENARIO_PARAMS

from . import overrides

if TYPE_CHECKING:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.node import Node
    from rclpy.publisher import Publisher
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header, String

    from avr_nodes.core.types import Belief

    from .components import Components

log = logging.getLogger(__name__)

DISCOVERY_VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
LOG_THROTTLE_S = 1.0  # at most one log line per second and kind of drop
MAX_ECHO = 200  # characters of a string from outside (a name, a value) echoed into a log line or an error
MAX_REPORT = 2000  # characters of a whole error report (log line, avr/errors, avr/sim/status)
SPIN_SLICE_S = 0.25  # seconds per spin of a stand-alone node's executor (new callbacks are guarded between them)
FUTURE_MARGIN_S = 5.0  # how far ahead of a node's clock a stamp from outside may be (parameter future_margin_s)
NS_PER_S = 1_000_000_000


def clip(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` cut to ``limit`` characters with a note of its length (``'abc... (20000000 characters)'``): what
    every node does to a string from outside before it logs or reports it, so a 20 MB name is no 20 MB log line."""
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def ensure_local_discovery() -> None:
    """Keep DDS discovery on this machine unless the user chose a range, and use avr's transport defaults
    (``avr_interfaces.qos.use_transport_defaults``); call before ``rclpy.init``."""
    os.environ.setdefault(DISCOVERY_VARIABLE, "LOCALHOST")
    qos.use_transport_defaults()


def descriptor(param: Param, read_only: bool = False) -> ParameterDescriptor:
    """The rcl_interfaces ParameterDescriptor of ``param`` (description, constraint text, numeric range; dynamic
    typing for a :attr:`~avr_nodes.core.params.Param.dynamic` parameter)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(description=param.description, additional_constraints=f"must be {param.allowed()}",
                            read_only=read_only, dynamic_typing=param.dynamic)
    if param.lo is not None and param.hi is not None and not isinstance(param.default, bool):
        if isinstance(param.default, int):
            d.integer_range = [IntegerRange(from_value=int(param.lo), to_value=int(param.hi), step=0)]
        elif isinstance(param.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(param.lo), to_value=float(param.hi),
                                                         step=0.0)]
    return d


def declare(node: Node, params: Iterable[Param], read_only: bool = False) -> dict[str, Any]:
    """Declare ``params`` on ``node`` (with descriptions and constraints; ``read_only``: fixed at start-up), read
    and validate them.

    Raises ParameterError naming the parameter and the allowed values.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    out: dict[str, Any] = {}  # name -> value, of the type of the parameter's default
    for p in params:
        try:
            node.declare_parameter(p.name, p.default, descriptor(p, read_only))
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise ParameterError(f"{node.get_name()}: parameter '{p.name}' is invalid ({err}); it must be "
                                 f"{p.allowed()}") from None
        value = node.get_parameter(p.name).value
        if isinstance(value, tuple) or (value is not None and type(value).__name__ == "array"):
            value = list(value)
        out[p.name] = p.check(value, node.get_name())
    overrides.refuse_unknown(node)  # a -p / parameter-file name the node does not declare: refused, not ignored
    return out


def describe(err: BaseException) -> str:
    """An error as a report says it: a ValueError's own message (it names the field and what was expected),
    anything else (a core defect, an input the core did not foresee) with its type."""
    return str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"


class StampBook:
    """Remembers the stamps already handled so a node can drop duplicates (bounded memory)."""

    def __init__(self, size: int = 256) -> None:
        self._seen: OrderedDict[int, None] = OrderedDict()
        self.size = size

    def first_time(self, stamp_ns: int) -> bool:
        """True the first time a stamp is seen."""
        if stamp_ns in self._seen:
            return False
        self._seen[stamp_ns] = None
        while len(self._seen) > self.size:
            self._seen.popitem(last=False)
        return True

    def __contains__(self, stamp_ns: object) -> bool:
        return stamp_ns in self._seen

    def clear(self) -> None:
        self._seen.clear()


class ErrorReporter:
    """Counts the node's dropped input messages (``node.dropped``: kind -> count) and reports refusals on
    ``avr/errors`` (and in the log, throttled), stamped with the refused message's stamp."""

    #: the node attribute that holds the counts; any rclpy Node may get one, and Node declares none (so the
    #: reporter sets and reads it by name)
    COUNTS_ATTRIBUTE = "dropped"

    def __init__(self, node: Node) -> None:
        self.node = node
        if not hasattr(node, self.COUNTS_ATTRIBUTE):
            setattr(node, self.COUNTS_ATTRIBUTE, Counter())
        self.publisher = topics.create_publisher(node, topics.ERRORS)

    @property
    def dropped(self) -> Counter[str]:
        """The node's ``dropped`` counter itself (one per node, shared by all its reporters)."""
        counts: Counter[str] = getattr(self.node, self.COUNTS_ATTRIBUTE)
        return counts

    def report(self, header: Header | None, message: str, kind: str = "refused") -> None:
        """Count, log and publish ``message`` for the message with ``header`` (None: not tied to a capture)."""
        from std_msgs.msg import Header

        self.dropped[kind] += 1
        message = clip(message, MAX_REPORT)
        self.node.get_logger().error(message, throttle_duration_sec=LOG_THROTTLE_S)
        self.publisher.publish(cv.NodeError(self.node.get_name(), message, header or Header()).to_msg())

    def drop(self, kind: str, message: str) -> None:
        """Count a dropped message that is no error of its sender's (duplicate, stale, early, orphan) and log it."""
        self.dropped[kind] += 1
        self.node.get_logger().warning(f"{message} (dropped so far: {dict(self.dropped)})",
                                       throttle_duration_sec=LOG_THROTTLE_S)


def _shutting_down(node: Node) -> bool:
    """Whether ``node``'s context is shut down or shutting down (then its publishers and counts are invalid)."""
    try:
        return not node.context.ok()
    except Exception:  # noqa: BLE001 - a context already torn down
        return True


class _Guarded:
    """A callback that catches its unexpected exceptions: reported (:func:`guard_callbacks`), never raised."""

    def __init__(self, node: Node, inner: Callable[..., Any], what: str) -> None:
        self.node, self.inner, self.what = node, inner, what

    def __call__(self, *args: Any) -> Any:
        try:
            return self.inner(*args)
        except Exception as err:  # noqa: BLE001 - the one place no callback's exception can stop the executor
            if _shutting_down(self.node):  # Ctrl-C: a callback that met the closing context is no defect
                log.debug("%s: %s in the callback of %s while the context shuts down", self.node.get_name(),
                          type(err).__name__, self.what)
                return None
            self._report(args, err)
            return None

    def _report(self, args: tuple[Any, ...], err: Exception) -> None:
        header = getattr(args[0], "header", None) if args else None
        text = (f"{self.node.get_name()}: unexpected {type(err).__name__} in the callback of {self.what}: "
                f"{clip(str(err), 400)}; the message is dropped, the node goes on")
        try:
            reporter = getattr(self.node, "errors", None)
            if not isinstance(reporter, ErrorReporter):
                reporter = getattr(self.node, "_callback_errors", None) or ErrorReporter(self.node)
                self.node._callback_errors = reporter  # type: ignore[attr-defined]
            reporter.report(header if type(header).__name__ == "Header" else None, text, kind="callback_error")
        except Exception as failed:  # noqa: BLE001 - the report itself failed (a context shutting down): log it
            log.error("%s (not reported on avr/errors: %s)", text, describe(failed))


def guard_callbacks(node: Node) -> int:
    """Wrap each subscription and timer callback of ``node`` not wrapped yet, so that an unexpected exception is
    caught: reported on ``avr/errors`` ("NODE: unexpected TYPE in the callback of 'TOPIC': ...; the message is
    dropped, the node goes on", the message's header when it has one), counted ``callback_error`` in
    ``node.dropped``, logged throttled. No callback can then stop the executor that spins the node. Returns how
    many callbacks it wrapped (call it again after the node made new subscriptions)."""
    wrapped = 0
    for sub in list(getattr(node, "subscriptions", ())):
        if not isinstance(sub.callback, _Guarded):
            sub.callback = _Guarded(node, sub.callback, f"'{sub.topic_name.removeprefix('/')}'")
            wrapped += 1
    for timer in list(getattr(node, "timers", ())):
        if not isinstance(timer.callback, _Guarded):
            timer.callback = _Guarded(node, timer.callback, "a timer")
            wrapped += 1
    return wrapped


class StampWindow:
    """The plausibility window of the stamps a node takes from outside (episode starts, requests).

    A stamp more than ``margin_s`` ahead of the node's clock (``now_ns``) is refused (:meth:`refusal`): one message
    stamped at the largest time a stamp carries would otherwise be "the newest" for good. A stamp within the
    margin is taken, but counts at most as the moment it arrived (:meth:`settled`): the owner's next request,
    stamped by its clock after that moment, is newer, so no message ever shuts the owner out of newest-wins.
    A clock that reads 0 (simulated time before its first message) has not started: then stamps are taken as
    they are.
    """

    def __init__(self, now_ns: Callable[[], int], margin_s: float = FUTURE_MARGIN_S) -> None:
        self.now_ns = now_ns
        self.margin_s = float(margin_s)

    def refusal(self, topic: str, stamp: int) -> str | None:
        """Why ``stamp`` (ns) on ``topic`` is refused (too far ahead of the clock), or None when it is plausible."""
        now = self.now_ns()
        ahead = stamp - now
        if now <= 0 or ahead <= self.margin_s * NS_PER_S:
            return None
        return (f"stamp {stamp} on '{topic}' is {ahead / NS_PER_S:.6g} s ahead of this node's clock (at most "
                f"{self.margin_s:g} s, parameter future_margin_s): refused, not taken as the newest")

    def settled(self, stamp: int) -> int:
        """What ``stamp`` counts as in newest-wins comparisons: itself, or the clock's now if it is ahead of it."""
        now = int(self.now_ns())
        return int(stamp) if now <= 0 else min(int(stamp), now)


def scenario_setting(name: str, description: str, per_axis: bool = False) -> Param:
    """A node's parameter of scenario key ``name``: the scenario's default and range (``core.scenario.SCENARIO_PARAMS``,
    the one definition) with the node's description; ``per_axis``: a list of one value per axis (the scenario's one
    value as the default; a single number is accepted, as in a scenario file)."""
    base = SCENARIO_PARAMS[name]
    if per_axis:
        return replace(base, default=[base.default], description=description, dynamic=True)
    return replace(base, description=description)


def future_margin_param(default: float = FUTURE_MARGIN_S) -> Param:
    return Param("future_margin_s", default, "how far ahead of this node's clock the stamp of an episode start or "
                 "request may be, seconds; one further ahead is refused and reported", lo=0.0, hi=3600.0)


def node_clock_ns(node: Node) -> Callable[[], int]:
    """``node``'s clock (ROS time) as a function returning nanoseconds: the ``now_ns`` of a :class:`StampWindow`."""
    clock = node.get_clock()
    return lambda: int(clock.now().nanoseconds)


def read_episode_start(msg: String, errors: ErrorReporter) -> cv.EpisodeStart | None:
    """The episode start in ``msg``, or None after reporting it as a bad episode start."""
    try:
        return cv.EpisodeStart.from_msg(msg)
    except cv.ConversionError as err:
        errors.report(None, f"bad episode start: {err}")
        return None


def await_image_readers(node: Node, publisher: Publisher, wanted: int, timeout_s: float) -> None:
    """Before an episode's first image: wait (at most ``timeout_s``) until the image publisher has matched the
    ``wanted`` readers the planner counted. A reader in a process not matched yet would miss the image (volatile),
    and the episode would stall at its first view; after the timeout the image goes anyway (a throttled warning)."""
    deadline = time.monotonic() + float(timeout_s)
    while publisher.get_subscription_count() < wanted and time.monotonic() < deadline:
        time.sleep(0.005)
    matched = publisher.get_subscription_count()
    if matched < wanted:
        node.get_logger().warning(f"{matched} of the {wanted} {topics.IMAGE.name} readers the planner counts are "
                                  f"matched after {float(timeout_s):g} s; sending the image anyway",
                                  throttle_duration_sec=LOG_THROTTLE_S)


def heard(publisher: Publisher) -> bool:
    """Whether any subscription is matched to ``publisher``: an output of a volatile topic that only observers
    read (the simulator's joint states) is converted and written only then; a subscriber that joins later gets
    the next message, as it would anyway (a bag recorder subscribes before the first episode). Not for latched
    topics: their late subscribers expect the last message."""
    return publisher.get_subscription_count() > 0


def cloud_belief(parts: Components, cloud: PointCloud2) -> Belief:
    """The core Belief of a belief message (``avr/belief``) of the scenario ``parts``, validated."""
    return parts.belief_from(cv.cloud_to_belief(cloud, parts.class_names))


def admit(what: str, stamp: int, start_stamp: int | None, seen: StampBook, errors: ErrorReporter) -> bool:
    """The gate of every per-capture input: only after the episode start, and once per stamp (a refused
    message is counted and logged, throttled, by ``errors``)."""
    if start_stamp is None or stamp < start_stamp:
        errors.drop("before_episode", f"{what} for stamp {stamp} before any episode start ignored")
        return False
    if not seen.first_time(stamp):
        errors.drop("duplicate", f"duplicate {what} for stamp {stamp} ignored")
        return False
    return True


def scenario_param(default: str = "cups") -> Param:
    return Param("scenario", default, "scenario name (cups, figures, clutter) or path to a scenario YAML file")


def precision_param() -> Param:
    return Param("wire_precision", "float64", "float precision of features and beliefs on the wire "
                 "(float64 keeps the core's values exactly)", choices=("float32", "float64"))


def ready_line(info: cv.NodeInfo) -> str:
    """The one log line a node started on its own writes once it is ready."""
    scenario = f"scenario {info.scenario!r}" if info.scenario else "no scenario (render settings)"
    text = f"{info.node} ready: {scenario}, fingerprint {info.fingerprint}, settings " \
           f"{json.dumps(info.settings, sort_keys=True)}"
    if info.parameters:
        text += f", parameters {json.dumps(info.parameters, sort_keys=True)}"
    return text


def init_ros(args: Sequence[str], who: str) -> None:
    """``rclpy.init(args=args)``; ParameterError in one line when the ROS arguments do not parse (``-p episodes``
    without ``:=value``: rcl's RCLError would be a traceback)."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    try:
        rclpy.init(args=list(args))
    except RCLError as err:
        reason = str(err).split(". Error:")[0].split(", at /")[0].removeprefix("failed to initialize rcl: ")
        raise ParameterError(f"{who}: cannot read the ROS arguments: {clip(reason)}; give a parameter as "
                             f"`--ros-args -p name:=value`") from None


def run_single(node_factory: Callable[[], Node], args: Sequence[str] | None = None) -> None:
    """``main()`` of a stand-alone node: local discovery default, init, one "ready" log line with the node's
    scenario and settings (:func:`ready_line`), spin until Ctrl-C, clean shutdown."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    ensure_local_discovery()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        init_ros(sys.argv if args is None else args, getattr(node_factory, "__name__", "node"))
    except ParameterError as err:
        raise SystemExit(str(err)) from None
    # the executor before the node: a signal while the node starts (loading a model can take long) shuts the
    # context down, and an executor made after that fails noisily
    executor = SingleThreadedExecutor()
    node = None
    name = getattr(node_factory, "__name__", "node")

    def interrupted() -> SystemExit:  # a signal while the node starts: one line, status 130
        print(f"{name}: interrupted", file=sys.stderr)
        return SystemExit(130)

    try:
        try:
            node = node_factory()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise interrupted() from None
        except Exception as err:  # e.g. an unknown scenario, a model or experience file it refuses (or cannot read)
            if not rclpy.ok():  # the signal shut the context down under the node being made ("context is invalid")
                raise interrupted() from None
            if isinstance(err, ParameterError):
                raise SystemExit(str(err)) from None
            log.debug("start-up of %s failed", name, exc_info=True)
            raise SystemExit(f"{name}: cannot start: {describe(err)}") from None
        if not rclpy.ok():  # a signal (SIGTERM, SIGINT) ended it while it started
            raise interrupted()
        info = getattr(node, "node_info", None)  # what it runs with (RecognitionNode, the simulator node)
        if isinstance(info, cv.NodeInfo):
            node.get_logger().info(ready_line(info))
        if rclpy.ok():  # else a signal (SIGTERM, SIGINT) ended it while it started: a normal end
            guard_callbacks(node)
            executor.add_node(node)
            while executor.context.ok():
                executor.spin_once(timeout_sec=SPIN_SLICE_S)
                guard_callbacks(node)  # subscriptions made anew (the planner's announcements) are guarded too
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # a signal shut the context down between the executor's check and its next wait set ("the given
        # context is not valid"): a normal end; with the context still valid it is a real error
        if rclpy.ok():
            raise
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            try:
                rclpy.shutdown()
            except RCLError:  # a signal shut the context down between the check and here (a fresh-clone CI run)
                if rclpy.ok():
                    raise
