"""live_view node: the graph's topics served to Foxglove over WebSocket (thin shell).

Listens on ``ws://<host>:<port>`` (parameters ``host``, default 127.0.0.1, and
``port``, default 8765; port 0 picks a free one) with the ``foxglove-sdk``
server (:class:`hems_vibration.live_bridge.FoxgloveBridge`). It discovers the
topics of the graph of its namespace every ``discovery_period_s`` -- everything
under ``<ns>/hems/`` (VI, per-subject ratings, the ranking, the active layout,
the plottable series) plus ``/diagnostics`` -- except the signal blocks (large,
not plottable), the plot-point batches and the flow-control acknowledgements, and forwards their CDR
bytes untouched (raw subscriptions, ``ros2msg`` schemas): Foxglove decodes and
plots them as it does the MCAP log.

A slow or absent client costs the graph nothing: a topic is subscribed only while
a client subscribes to its channel (the latched layout and ranking always), the
subscriptions are KEEP_LAST (the reader, never a writer, gives way), the
callback only queues, the bridge's
queue (``queue_size``) and the SDK's per-client outbox (``client_backlog``)
are bounded and drop their oldest messages. Drops are counted and shown: the
``<node>: live view`` status on ``/diagnostics`` every second (WARN once
something was dropped), a warning in the node's log and a line
``hems_vibration live_view drops dropped=<n> outbox_full=<n> slow_clients=<addr,...>``
when they grow.

Prints ``hems_vibration live_view listening ws://<host>:<port>`` then
``hems_vibration live_view ready`` once serving.
"""

from __future__ import annotations

import logging
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration import diagnostics
from hems_vibration.live_bridge import FoxgloveBridge, bridge_status, select_topics
from hems_vibration.nodes import common, params
from hems_vibration.nodes.graph_logger import message_class

#: not bridged: sample blocks (not plottable; a client would drain the graph's bandwidth) and the
#: nodes' batches of plot points (the same points go out per point on each series' topic while
#: a client subscribes to it: nodes.plot_pub)
EXCLUDED_TYPES = ("hems_vibration_msgs/msg/SignalBlock", "hems_vibration_msgs/msg/PlotPoints")


class LiveViewNode(Node):
    finished = False  # serves until stopped
    exit_code = 0

    def __init__(self, name: str = "live_view", **kw: Any) -> None:
        super().__init__(name, **common.node_kwargs(kw))
        self.p = params.declare(self, params.NODE_PARAMS["live_view"])
        # the graph of our namespace: /hems/... at the root, /heli1/hems/... under __ns:=/heli1
        self.prefix = self.resolve_topic_name("hems") + "/"
        self.exclude = (self.resolve_topic_name(common.ACK),)
        self.bridge = FoxgloveBridge(host=self.p["host"], port=self.p["port"], queue_size=self.p["queue_size"],
                                     client_backlog=self.p["client_backlog"], on_log=self._sdk_log)
        self.port = self.bridge.start()
        self.url = f"ws://{self.p['host']}:{self.port}"
        self._channels: dict[str, tuple[Any, QoSProfile, bool] | None] = {}  # None: type not servable
        self._subs: dict[str, Any] = {}  # topic -> subscription, while a client wants it
        self._reported = (0, 0, ())
        self.pub_diag = self.create_publisher(_diagnostic_array(), common.DIAGNOSTICS, 10)
        self._discover()
        common.wall_timer(self, self.p["discovery_period_s"], self._discover)
        common.wall_timer(self, 1.0, self._publish_diagnostics)
        self.get_logger().info(f"serving the graph under {self.prefix} on {self.url}")

    def announce(self) -> None:
        print(f"hems_vibration live_view listening {self.url}", flush=True)
        common.ready_line("live_view")

    # ------------------------------------------------------------------ topics
    def _discover(self) -> None:
        found = select_topics(self.get_topic_names_and_types(), self.prefix, extra=(common.DIAGNOSTICS,),
                              exclude_topics=self.exclude, exclude_types=EXCLUDED_TYPES)
        for topic, msgtype in found.items():
            if topic not in self._channels:
                self._advertise(topic, msgtype)
        self._follow_clients()

    def _advertise(self, topic: str, msgtype: str) -> None:
        """A channel for ``topic``, with the QoS its publishers offer (subscribed when a client wants it)."""
        offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
        if not offered:
            return  # subscribers only so far: the next discovery looks again
        try:
            cls = message_class(msgtype)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
            self.bridge.add_topic(topic, msgtype, latched=latched)
        except Exception as exc:  # noqa: BLE001 - an unknown type is skipped, said once
            self.get_logger().warning(f"live view: not serving {topic} ({msgtype}): {exc}")
            self._channels[topic] = None
            return
        qos = QoSProfile(
            # KEEP_LAST: a reader that falls behind drops its own oldest samples; a KEEP_ALL reader
            # would hold a reliable KEEP_ALL writer (the graph's flow control) back
            history=HistoryPolicy.KEEP_LAST, depth=self.p["reader_depth"],
            reliability=(ReliabilityPolicy.RELIABLE if all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self._channels[topic] = (cls, qos, latched)
        self.get_logger().debug(f"live view: advertising {topic} ({msgtype})")

    def _follow_clients(self) -> None:
        """Subscribe a topic while some client subscribes to its channel (latched ones always).

        Without a client the live view is no reader of the graph's streams at all: an absent
        client costs the graph's writers nothing (no DDS deliveries to this process). The
        latched topics stay subscribed so a client gets the current ranking and layout at once.
        """
        for topic, spec in self._channels.items():
            if spec is None:
                continue
            cls, qos, latched = spec
            want = latched or self.bridge.has_subscribers(topic)
            sub = self._subs.get(topic)
            if want and sub is None:
                self._subs[topic] = self.create_subscription(
                    cls, topic, lambda raw, t=topic: self.bridge.offer(t, raw), qos, raw=True)
            elif not want and sub is not None:
                self.destroy_subscription(sub)
                del self._subs[topic]

    @property
    def topics(self) -> list[str]:
        return self.bridge.topics

    # ------------------------------------------------------------------ drops and health
    def _sdk_log(self, level: int, text: str) -> None:
        log = self.get_logger()
        (log.warning if level >= logging.WARNING else log.info)(f"foxglove server: {text}")

    def _publish_diagnostics(self) -> None:
        st = self.bridge.stats()
        now = (st.dropped, st.outbox_full_reports, st.slow_clients)
        if now != self._reported:
            self._reported = now
            self.get_logger().warning(
                f"live view dropped messages: {st.dropped} from its queue (full at {st.queue_size}), "
                f"outbox of slow client(s) {', '.join(st.slow_clients) or '-'} full "
                f"{st.outbox_full_reports} time(s)")
            print(f"hems_vibration live_view drops dropped={st.dropped} outbox_full={st.outbox_full_reports} "
                  f"slow_clients={','.join(st.slow_clients)}", flush=True)
        # stamped with the latest data time served (0 before any), as the graph stamps its statuses
        stamp = self.bridge.latest_time_ns or 0
        status = bridge_status(st, self.url, len(self.topics), len(self._subs))
        self.pub_diag.publish(diagnostics.to_diagnostic_array([status], stamp, self.get_fully_qualified_name()))

    def close(self) -> None:
        self.bridge.close()


def _diagnostic_array() -> Any:
    from diagnostic_msgs.msg import DiagnosticArray

    return DiagnosticArray


def main(args: list[str] | None = None) -> int:
    return common.single_node_main(LiveViewNode, args)
