"""GraphLogger: record every topic of the ROS graph (or a chosen list) into MCAP bags.

Public API (used by the layout_advisor node and runnable standalone)::

    logger = GraphLogger(node, output_dir, topics=None, split_bytes=None, split_seconds=None,
                         bag_name=None, exclude=DEFAULT_EXCLUDE, discovery_period_s=0.5)
    logger.callback_group   # MutuallyExclusiveCallbackGroup of all its subscriptions + timer
    logger.counts           # {topic: messages recorded}
    logger.bag_paths        # bag directories (final names), in order
    logger.close()          # flush: finish the bag(s); idempotent; -> list of bag paths

* ``topics=None``: every topic of the graph, discovered by a periodic
  ``node.get_topic_names_and_types()`` (hidden topics and ``exclude`` left
  out); else an iterable of topic names (types discovered) or a mapping
  name -> ``pkg/msg/Type``. A topic is subscribed once a publisher of it is seen.
* Subscriptions are raw (``raw=True``: CDR bytes go to the bag untouched),
  KEEP_ALL, RELIABLE unless a publisher offers only BEST_EFFORT, and
  TRANSIENT_LOCAL when every publisher offers it (``/hems/active_layout``,
  ``/hems/layout_ranking``), so a late-joining logger still gets the latched
  message. QoS is chosen from the publishers present at first discovery.
* All its callbacks are in one :class:`MutuallyExclusiveCallbackGroup` of its
  own. The host must not block its executor thread for long: the
  layout_advisor runs its ranking in a worker thread and spins single-threaded
  (rclpy Jazzy's MultiThreadedExecutor polls busily: a layout_advisor with 50 ms
  blocks used 0.46 core with it, 0.11 core single-threaded, logging included).
* The bag is ``output_dir/<bag_name>`` (default ``hems_graph_<UTC time>``); with
  ``split_bytes``/``split_seconds`` consecutive bags ``<bag_name>_000``, ``_001``, ...
  A latched message is recorded once, in the part that was open when it
  arrived (later parts do not repeat it), so counts summed over the parts equal
  what was published.
* Log times are data time (:meth:`hems_vibration.recorder.Recorder.log`, ``docs/bags.md``):
  a message's header stamp, or for a message without one the latest data time logged;
  the node clock only if nothing ever carried a time. So the log is in the data's order
  whatever the pacing, and its times are the ones on ``/clock``.
* Plottable series (:mod:`hems_vibration.nodes.plot_pub`): the per-point series topics
  (``geometry_msgs/Vector3Stamped``, one message per point) are never subscribed; the
  logger subscribes the nodes' ``hems/plot_points`` batches instead and writes each
  batch out as the messages of those topics, one per point (byte for byte what a
  per-point subscriber receives). The batch topic itself is not recorded (it holds
  the same points again). With a ``topics`` list, the series named in it are.
* Per topic the bag records the type hash (compared with what each publisher reports:
  a foreign one is warned about) and one offered QoS profile per publisher, as
  ``ros2 bag record`` does, with history and depth of the project's topics from
  :func:`declared_qos` (discovery does not carry them).
* Closing: the host node must call :meth:`GraphLogger.close` on the way out (a
  ``finally`` around spinning); the logger also closes itself on rclpy context
  shutdown. The node executables do this in
  :func:`hems_vibration.nodes.common.run_nodes`. rclpy's default signal handlers turn SIGINT and SIGTERM into a
  context shutdown (``ExternalShutdownException`` out of ``spin``), but for
  SIGINT they *also* chain to Python's handler, whose KeyboardInterrupt lands
  at an arbitrary later point of the main thread -- it can interrupt
  ``close()`` and leave the bag ``.partial``. A host that must always leave a
  complete log should do as :func:`main` does: ``rclpy.init(...,
  signal_handler_options=SignalHandlerOptions.NO)``, SIGINT/SIGTERM handlers
  that only set a flag, ``spin_once`` until the flag is set, then ``close()``.
  SIGKILL cannot be handled: see :mod:`hems_vibration.recorder`.

Standalone: ``python -m hems_vibration.nodes.graph_logger --output-dir DIR
[--topics T ...] [--split-bytes N] [--split-seconds S] [--bag-name NAME]``;
prints ``READY`` when spinning, ``STATUS <json counts>`` every
``--status-period`` s, and ``RECORDED <json {"counts":..., "bags":...}>`` after closing.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.bagio import TopicQos
from hems_vibration.errors import InputError
from hems_vibration.recorder import Recorder, RecorderError

DEFAULT_EXCLUDE: tuple[str, ...] = ("/parameter_events",)
#: a node's batch of plot points, and the per-point series the log writes it out as (nodes.plot_pub)
PLOT_POINTS_TYPE = "hems_vibration_msgs/msg/PlotPoints"
PLOT_SERIES_TYPE = "geometry_msgs/msg/Vector3Stamped"
#: messages one callback takes at most from a subscription's queue after the one it was given
BURST_TAKE_MAX = 1000
#: wall seconds one callback spends at most taking those
BURST_TAKE_S = 0.05
#: wall seconds :meth:`GraphLogger.take_pending` spends at most taking queued messages on closing
TAKE_PENDING_S = 2.0


def default_bag_name(output_dir: Path) -> str:
    """``hems_graph_<UTC time>``, with ``_<n>`` appended if a bag of that name is already there."""
    base = "hems_graph_" + time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    name, n = base, 0
    while list(output_dir.glob(name + "*")):
        n += 1
        name = f"{base}_{n}"
    return name


def message_class(msgtype: str) -> Any:
    """rclpy message class of ``pkg/msg/Name``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _is_hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE in ns


def _duration_ns(d: Any) -> int | None:
    n = int(d.nanoseconds)
    return None if n == 0 or n >= _INFINITE_NS else n  # 0: unset (rmw default), infinite: none


def topic_qos(profile: QoSProfile) -> TopicQos:
    """An rclpy QoS profile as the bag records it (:class:`~hems_vibration.bagio.TopicQos`).

    Liveliness ``system_default`` (rclpy's default) is recorded as what the RMW resolves it
    to and reports for the publisher, ``automatic``.
    """
    from rclpy.qos import LivelinessPolicy

    liveliness = LivelinessPolicy(profile.liveliness)
    if liveliness == LivelinessPolicy.SYSTEM_DEFAULT:
        liveliness = LivelinessPolicy.AUTOMATIC

    return TopicQos(
        reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
        transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy(profile.history).name.lower(), depth=int(profile.depth),
        deadline_ns=_duration_ns(profile.deadline), lifespan_ns=_duration_ns(profile.lifespan),
        liveliness=liveliness.name.lower(),
        liveliness_lease_ns=_duration_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def _matches(topic: str, name: str) -> bool:
    """Whether fully qualified ``topic`` is ``name`` (a glob; relative: in any namespace)."""
    from fnmatch import fnmatchcase

    if name.startswith("/"):
        return fnmatchcase(topic, name)
    return fnmatchcase(topic, "/" + name) or fnmatchcase(topic, "*/" + name)


def declared_qos(topic: str) -> QoSProfile | None:
    """The QoS profile the project's nodes publish ``topic`` with; None for a topic not theirs.

    DDS discovery reports a publisher's reliability, durability, deadline, lifespan and
    liveliness but not its history and depth (the RMW says ``unknown``, 0); for the
    project's topics these come from here. Keep in step with the nodes' ``create_publisher``
    calls (test_bag_conventions compares a live graph's publishers with it).
    """
    from hems_vibration.nodes import common, flow, plot_pub

    if is_plot_series(topic):  # first: the glob hems/subjects/*/accel matches .../<id>/plot/accel too
        return plot_pub.plot_qos()
    if any(_matches(topic, n) for n in (common.LAYOUT, common.RANKING, flow.STREAM_END)):
        return common.latched_qos()
    if _matches(topic, common.DIAGNOSTICS):
        return QoSProfile(depth=10)  # vehicle, rater, fault reports: create_publisher(..., 10)
    streams = (common.FLOOR, common.HUB, common.VI, common.ACK, common.CLOCK, common.PLOT_POINTS,
               common.subject_accel_topic("*"), common.subject_rating_topic("*"))
    if any(_matches(topic, n) for n in streams):
        return common.block_qos()
    return None


def is_plot_series(topic: str) -> bool:
    """Whether fully qualified ``topic`` is one of the per-point plot series (:mod:`~hems_vibration.nodes.plot_pub`)."""
    from hems_vibration.nodes import common

    plots = [common.subject_plot_topic("*", s) for s in common.PLOT_SERIES]
    plots.append(common.floor_plot_topic("x")[:-1] + "*")  # the point names' pattern
    return any(_matches(topic, n) for n in plots)


def offered_qos(topic: str, discovered: QoSProfile) -> TopicQos:
    """What a publisher of ``topic`` offers, as recorded in the bag.

    The discovered profile (as ``ros2 bag record`` records it), with history and depth
    from :func:`declared_qos` when the topic is one of the project's and the discovered
    reliability and durability agree with the declared profile; otherwise history
    ``unknown``, depth 0, as the RMW reports them.
    """
    got = topic_qos(discovered)
    dec = declared_qos(topic)
    if dec is None:
        return got
    want = topic_qos(dec)
    if (want.reliable, want.transient_local) != (got.reliable, got.transient_local):
        return got
    from dataclasses import replace

    return replace(got, history=want.history, depth=want.depth)


class GraphLogger:
    """Records topics of ``node``'s graph into MCAP bags under ``output_dir`` (see module doc)."""

    def __init__(self, node: Node, output_dir: str | Path, topics: Iterable[str] | Mapping[str, str] | None = None,
                 split_bytes: int | None = None, split_seconds: float | None = None, *,
                 bag_name: str | None = None, exclude: Sequence[str] = DEFAULT_EXCLUDE,
                 discovery_period_s: float = 0.5, namespace: str = "/") -> None:
        self.node = node
        self.output_dir = Path(output_dir)
        self.recorder = Recorder(self.output_dir / (bag_name or default_bag_name(self.output_dir)),
                                 split_bytes=split_bytes, split_seconds=split_seconds)
        self.callback_group = MutuallyExclusiveCallbackGroup()
        self._wanted: dict[str, str | None] | None
        if topics is None:
            self._wanted = None
        elif isinstance(topics, Mapping):
            self._wanted = {str(k): str(v) for k, v in topics.items()}
        else:
            self._wanted = {str(t): None for t in topics}
        self._exclude = set(exclude)
        # only topics under this namespace ("/": every topic): one aircraft's graph of several in a domain
        self._prefix = "/" if namespace.rstrip("/") == "" else namespace.rstrip("/") + "/"
        self._subs: dict[str, Any] = {}
        self._skipped: set[str] = set()
        # PlotPoints batch topics -> their message class (written out per point, not recorded)
        self._batches: dict[str, Any] = {}
        wanted_series = self._wanted is not None and any(is_plot_series(t) for t in self._wanted)
        self._series_wanted = self._wanted is None or wanted_series
        self._lock = threading.Lock()
        self._closed = False
        self.ignored_after_close = 0
        self._discovering = threading.Lock()
        self.discover()
        # on the wall clock: with use_sim_time a ROS-time timer stands still until the first /clock,
        # which the source publishes only once the log subscribed everything
        from hems_vibration.nodes.common import wall_timer

        self._timer = wall_timer(node, discovery_period_s, self.discover, callback_group=self.callback_group)
        node.context.on_shutdown(self.close)

    # --- discovery -----------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe the topics that appeared since the last look (every ``discovery_period_s``; a host
        node waiting for the log to record its streams calls it sooner, see nodes.layout_advisor)."""
        with self._discovering:   # the timer and a host's call: one subscription per topic
            self._discover()

    def _discover(self) -> None:
        if self._closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or not topic.startswith(self._prefix):
                continue
            if is_plot_series(topic):
                continue  # from the nodes' batches (module doc)
            if types[0] == PLOT_POINTS_TYPE:
                if self._series_wanted and topic not in self._exclude:
                    self._subscribe(topic, types[0])
                continue
            if self._wanted is None:
                if topic in self._exclude or _is_hidden(topic):
                    continue
                msgtype = types[0]
            elif topic in self._wanted:
                msgtype = self._wanted[topic] or types[0]
            else:
                continue
            if len(types) > 1:
                self.node.get_logger().warning(f"graph logger: {topic} has several types {types}; recording {msgtype}")
            self._subscribe(topic, msgtype)

    def _publisher_qos(self, topic: str, msgtype: str) -> tuple[TopicQos, ...]:
        """Offered QoS of every publisher of ``topic`` (empty: none yet); warns of a foreign type hash."""
        infos = self.node.get_publishers_info_by_topic(topic)
        ours = self.recorder.type_hash(msgtype)
        for i in infos:
            theirs = str(getattr(i, "topic_type_hash", "") or "")
            if theirs and not theirs.endswith("_" + "0" * 64) and theirs != ours:
                # the bag embeds our definition: a publisher of another one would not decode from it
                self.node.get_logger().warning(
                    f"graph logger: {topic}: publisher {i.node_namespace}/{i.node_name} offers {msgtype} with "
                    f"type hash {theirs}, the log's definition has {ours}")
        return tuple(offered_qos(topic, i.qos_profile) for i in infos)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        offered = self._publisher_qos(topic, msgtype)
        if not offered:
            return  # no publisher yet (subscribers only): try again at the next discovery
        try:
            cls = message_class(msgtype)
            if msgtype == PLOT_POINTS_TYPE:
                self._batches[topic] = cls
            else:
                self.recorder.add_topic(topic, msgtype, offered)
        except (ImportError, AttributeError, ValueError, InputError) as exc:
            self._skipped.add(topic)
            self.node.get_logger().warning(f"graph logger: not recording {topic} ({msgtype}): {exc}")
            return
        except RecorderError:
            return  # closed meanwhile
        # requested as rosbag2 adapts its request to the offers: reliable / transient-local only
        # when every publisher offers it (else it would not match them all); KEEP_ALL: no loss
        reliable = all(q.reliable for q in offered)
        latched = all(q.transient_local for q in offered)
        profile = QoSProfile(
            history=HistoryPolicy.KEEP_ALL, depth=1,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self._subs[topic] = self.node.create_subscription(
            cls, topic, lambda raw, t=topic: self._on_burst(t, raw), profile,
            callback_group=self.callback_group, raw=True)
        self.node.get_logger().debug(f"graph logger: recording {topic} ({msgtype}, offered {offered})")

    def _on_burst(self, topic: str, raw: bytes) -> None:
        """The message the executor took, then every one already queued behind it.

        The executor takes one message per subscription per wait; a plot series publishes
        a burst of points per block (tens per block for the demo's six subjects), so a log
        taking one per wait fell behind until the writers' KEEP_LAST histories overwrote
        points it had not taken yet (a 30 s demo graph logged 125 of 3000 points of a
        series). Bounded in count and in time (a log split costs tens of ms), so one busy
        topic cannot starve the others, nor hold the executor from seeing a shutdown.
        """
        self._on_message(topic, raw)
        self._take_queued(topic, time.monotonic() + BURST_TAKE_S, BURST_TAKE_MAX)

    def _take_queued(self, topic: str, deadline: float, most: int | None = None) -> int:
        """Record what waits in ``topic``'s subscription queue, until it runs dry, the log
        closes, the monotonic ``deadline`` passes or ``most`` were taken; returns how many."""
        sub = self._subs.get(topic)
        n = 0
        while sub is not None and not self._closed and time.monotonic() < deadline and (most is None or n < most):
            try:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - destroyed subscription / context: nothing to take
                break
            if got is None:
                break
            self._on_message(topic, got[0])
            n += 1
        return n

    def _on_message(self, topic: str, raw: bytes) -> None:
        # log time = the message's data time (Recorder.log); the node clock only for messages
        # that never get one (nothing stamped arrived before the log closed), so it is read only
        # while the time base is unknown (reading it for every message was 2 % of the composed graph)
        received = 0 if self.recorder.time_base_known else self.node.get_clock().now().nanoseconds
        try:
            if topic in self._batches:
                self._write_series(topic, raw, received)
            else:
                self.recorder.log(topic, raw, received)
        except RecorderError:
            self.ignored_after_close += 1

    def _write_series(self, batch_topic: str, raw: bytes, received: int) -> None:
        """A PlotPoints batch written out as its series' per-point messages."""
        from rclpy.serialization import deserialize_message

        from hems_vibration.nodes import plot_pub

        try:
            series = plot_pub.expand(deserialize_message(raw, self._batches[batch_topic]))
        except ValueError as exc:
            self.node.get_logger().error(f"graph logger: {batch_topic}: batch not recorded: {exc}")
            return
        for topic, stamps, points in series:
            if self._wanted is not None and topic not in self._wanted:
                continue
            if not self.recorder.has_topic(topic):
                self.recorder.add_topic(topic, PLOT_SERIES_TYPE, (topic_qos(plot_pub.plot_qos()),))
            self.recorder.log_many(topic, points, stamps, received)

    # --- results ---------------------------------------------------------------------
    @property
    def topics(self) -> list[str]:
        """Topics subscribed so far."""
        return sorted(self._subs)

    def matched_publishers(self, topic: str) -> int:
        """Publishers our subscription of ``topic`` is matched with (0: not subscribed yet)."""
        sub = self._subs.get(topic)
        return 0 if sub is None else sub.get_publisher_count()

    @property
    def counts(self) -> dict[str, int]:
        return self.recorder.counts

    @property
    def bag_paths(self) -> list[Path]:
        return self.recorder.bag_paths

    def take_pending(self) -> int:
        """Record every message already waiting in the subscriptions' queues; returns how many.

        The executor takes one message per subscription per wait, so after bursts (a plot
        series publishes ~100 points per block, :mod:`hems_vibration.plot_series`) such a
        topic lags behind the others: what has reached this process is taken before closing.
        """
        # bounded: a publisher that keeps publishing faster than the log writes (a stream stopped
        # midway, test_recorder) would otherwise keep the queue from ever running dry
        deadline = time.monotonic() + TAKE_PENDING_S
        return sum(self._take_queued(topic, deadline) for topic in list(self._subs))

    def close(self) -> list[Path]:
        """Finish the bag(s) so they are complete and readable (what has arrived taken first); idempotent."""
        if not self._closed:
            self.take_pending()
        with self._lock:
            self._closed = True
            return self.recorder.close()

    def mark_incomplete(self) -> list[Path]:
        """Rename the closed bags of a failed run to ``<bag>.incomplete``; returns the new names.

        The recorder closes a failed run's log properly (readable to its last message), so
        without this it would look like the log of a complete one.
        """
        out: list[Path] = []
        for b in self.close():
            if b.exists():
                bad = b.with_name(b.name + ".incomplete")
                b.rename(bad)
                out.append(bad)
        return out


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone logger node (tests, ad-hoc recording); see the module doc."""
    parser = argparse.ArgumentParser(prog="graph_logger", description="Record ROS topics to MCAP bags.")
    parser.add_argument("--output-dir", required=True, type=Path)
    parser.add_argument("--topics", nargs="*", default=None, help="topic names (default: every topic)")
    parser.add_argument("--split-bytes", type=int, default=None)
    parser.add_argument("--split-seconds", type=float, default=None)
    parser.add_argument("--bag-name", default=None)
    parser.add_argument("--status-period", type=float, default=0.0, help="print STATUS every S s (0: never)")
    args, ros_args = parser.parse_known_args(argv)

    from hems_vibration.nodes.common import process_deadline_s, stop_on_signals

    # rclpy's own SIGINT handler chains to Python's, which raises KeyboardInterrupt at an
    # arbitrary later bytecode of the main thread -- possibly inside close(), leaving the
    # bag unfinished (seen in test_recorder). So: no rclpy handlers; SIGINT/SIGTERM only set
    # a flag, the loop below sees it within 0.1 s and closes the log in order.
    with stop_on_signals() as stop:
        return _main(args, ros_args, stop, deadline_s=process_deadline_s(argv))


def _main(args: argparse.Namespace, ros_args: list[str], stop: threading.Event, deadline_s: float | None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    logger: GraphLogger | None = None
    clean = False   # no exception on the way out
    try:
        node = rclpy.create_node("graph_logger")
        logger = GraphLogger(node, args.output_dir, topics=args.topics, split_bytes=args.split_bytes,
                             split_seconds=args.split_seconds, bag_name=args.bag_name)
        if args.status_period > 0:
            lg = logger
            node.create_timer(args.status_period, lambda: print("STATUS " + json.dumps(lg.counts), flush=True))
        # nothing else runs here; rclpy's MultiThreadedExecutor busy-polls (measured: ~0.35 core
        # more than single-threaded for the graph's 50 ms blocks), so use the single-threaded one
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print("READY", flush=True)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        clean = True
    except ExternalShutdownException:
        clean = True
    finally:
        if logger is not None:
            bags = logger.close()
            print("RECORDED " + json.dumps({"counts": logger.counts, "bags": [str(b) for b in bags]}), flush=True)
        if clean and deadline_s is not None:
            from hems_vibration.nodes.teardown import exit_by_deadline

            exit_by_deadline(0, deadline_s)
        rclpy.try_shutdown()
    return 0

if __name__ == "__main__":
    sys.exit(main())
