"""Foxglove WebSocket bridge of already-serialised ROS 2 messages (no rclpy).

:class:`FoxgloveBridge` serves topics over the Foxglove WebSocket protocol with
the ``foxglove-sdk`` server: one channel per topic, schema encoding
``ros2msg`` (the same definition text the MCAP log embeds,
:func:`ros2msg_schema`) and message encoding ``cdr`` -- the bytes an rclpy
``raw=True`` subscription hands over go to the clients untouched, so the
bridge never decodes a message and Foxglove decodes exactly what the log holds.

Never slowing the graph: :meth:`FoxgloveBridge.offer` (called from an rclpy
callback) only appends to a bounded queue and returns; a sender thread of the
bridge hands the messages to the SDK. When the queue is full the *oldest*
message is dropped (a live view wants the newest) and counted per topic. The
SDK keeps one bounded outbox per client (``client_backlog`` messages) and drops
a slow client's oldest messages there; it does not count them, it logs
``outbox for client <addr> full`` (at most once per 30 s). The bridge catches
that record, counts it and names the client (:class:`BridgeStats`), so a
stalled client shows up as "dropping" even though the number of messages it
missed is not known. A topic nobody subscribes to costs a dictionary lookup.
The SDK's control queue per client (advertisements, status) has the same size
as its outbox and a client whose control queue overflows is disconnected: a
``client_backlog`` below the number of channels advertised at once (a few
dozen for the demo graph) disconnects clients when the graph comes up.

Log times: a message that starts with a ``std_msgs/Header`` goes out with its
header stamp (the graph stamps data time), one without with the latest log time
sent (0 before any) -- what the MCAP log of a graph on ``use_sim_time`` records, so Foxglove
plots a live connection and a log alike (its "receive time").

Latched topics (the active layout, the ranking) keep their latest message; a
client that subscribes to one gets it at once (the SDK does not replay: without
this a client connecting between two rankings would show none).
"""

from __future__ import annotations

import ipaddress
import logging
import re
import struct
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from hems_vibration.diagnostics import OK, WARN, Status
from hems_vibration.errors import InputError

#: what the SDK's server logs (through Python logging, logger ``foxglove.*``) about its clients
_REGISTERED = re.compile(r"Registered client (\S+)")
_UNREGISTERED = re.compile(r"Unregistered client (\S+)")
_OUTBOX_FULL = re.compile(r"outbox for client (\S+) full")


@dataclass(frozen=True)
class BridgeStats:
    """Counters of a bridge since it started.

    received: messages offered; forwarded: handed to the SDK for at least one
    subscribed client; dropped: dropped from the bridge's own queue (full),
    ``dropped_by_topic`` per topic; clients: connected now; slow_clients:
    addresses whose SDK outbox was full (their oldest messages dropped by the SDK,
    count unknown); outbox_full_reports: how often the SDK said so (it says it
    at most once per 30 s).
    """

    received: int
    forwarded: int
    dropped: int
    dropped_by_topic: tuple[tuple[str, int], ...]
    clients: int
    slow_clients: tuple[str, ...]
    outbox_full_reports: int
    queue_size: int
    client_backlog: int

    @property
    def dropping(self) -> bool:
        """Some message did not reach a subscribed client (bridge queue or an SDK outbox)."""
        return self.dropped > 0 or self.outbox_full_reports > 0


def ros2msg_schema(msgtype: str) -> bytes:
    """ROS 2 message definition of ``pkg/msg/Type`` with its dependencies, as MCAP's ``ros2msg``.

    The text the project's MCAP logs embed (rosbags' generator over
    :func:`hems_vibration.bagio.typestore`), so live and logged channels decode alike.
    """
    from hems_vibration import bagio

    try:
        # ros_version=2 as rosbags' MCAP writer (the default, 1, writes ROS 1 `time` that ROS 2 decoders refuse)
        text, _md5 = bagio.typestore().generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # noqa: BLE001 - rosbags raises its own error types
        raise InputError(f"message type {msgtype!r}: no definition known ({exc})") from None
    return text.encode()


def header_stamp_ns(cdr: bytes) -> int | None:
    """``header.stamp`` (ns) of a CDR message whose first field is a ``std_msgs/Header``; None if unset.

    The 4-byte encapsulation header says the byte order (second byte 1: little endian),
    then come ``int32 sec`` and ``uint32 nanosec``.
    """
    if len(cdr) < 12:
        return None
    sec, nsec = struct.unpack_from("<iI" if cdr[1] & 1 else ">iI", cdr, 4)
    return sec * 1_000_000_000 + nsec if (sec or nsec) else None


def select_topics(graph: Iterable[tuple[str, Sequence[str]]], prefix: str, *, extra: Sequence[str] = (),
                  exclude_topics: Sequence[str] = (), exclude_types: Sequence[str] = ()) -> dict[str, str]:
    """Topics of ``graph`` (name, types) to bridge: ``{name: msgtype}``.

    Those under ``prefix`` (e.g. ``/hems/``: the graph of one namespace) plus the
    ``extra`` names (``/diagnostics``), except ``exclude_topics``, hidden topics
    (a ``_`` part) and topics of an ``exclude_types`` type. A topic with several
    types takes the first.
    """
    if not prefix.endswith("/"):
        raise ValueError(f"prefix {prefix!r} must end with '/'")
    out: dict[str, str] = {}
    skip, skip_types = set(exclude_topics), set(exclude_types)
    for name, types in graph:
        if not types or name in skip or any(p.startswith("_") for p in name.split("/")):
            continue
        if not (name.startswith(prefix) or name in extra) or types[0] in skip_types:
            continue
        out[name] = types[0]
    return out


def check_bind(host: str, port: int) -> None:
    """A numeric IP address to bind and a TCP port 0..65535 (0: any free one), or InputError."""
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise InputError(f"live view: host {host!r} is not an IP address (e.g. 127.0.0.1)") from None
    if not 0 <= int(port) <= 65535:
        raise InputError(f"live view: port {port} is not a TCP port (0 .. 65535)")


class _SdkLogTap(logging.Handler):
    """Counts the SDK's client events (registered, unregistered, outbox full) for every bridge."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.bridges: list[FoxgloveBridge] = []
        self.forward: list[Callable[[int, str], None]] = []

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        for b in list(self.bridges):
            b._sdk_event(msg)
        for f in list(self.forward):
            f(record.levelno, msg)


_tap: _SdkLogTap | None = None
_tap_lock = threading.Lock()


def _sdk_log_tap() -> _SdkLogTap:
    """The one handler on the ``foxglove`` logger (the SDK's logging is process-wide, set once)."""
    global _tap
    with _tap_lock:
        if _tap is None:
            import foxglove

            _tap = _SdkLogTap()
            lg = logging.getLogger("foxglove")
            lg.addHandler(_tap)
            lg.setLevel(logging.INFO)
            lg.propagate = False  # the host decides where the SDK's messages go (BridgeOptions.on_log)
            # INFO: the client events above are INFO records; only the first call in a process counts
            foxglove.set_log_level("INFO")
        return _tap


@dataclass(frozen=True)
class _Item:
    topic: str
    data: bytes
    log_time_ns: int


class FoxgloveBridge:
    """Foxglove WebSocket server of raw CDR messages (see the module doc).

    host/port: where to listen (port 0: a free one; :attr:`port` after :meth:`start`);
    queue_size: the bridge's queue, messages; client_backlog: the SDK's outbox
    per client, messages; on_log(level, text): the SDK's own log lines (clients
    connecting, a full outbox), for the host's log.
    """

    def __init__(self, *, host: str = "127.0.0.1", port: int = 8765, queue_size: int = 4096,
                 client_backlog: int = 1024, name: str = "hems_vibration",
                 on_log: Callable[[int, str], None] | None = None) -> None:
        check_bind(host, port)
        if queue_size < 1 or client_backlog < 1:
            raise InputError(f"live view: queue_size {queue_size} and client_backlog {client_backlog} must be >= 1")
        self.host, self.requested_port, self.name = host, int(port), name
        self.queue_size, self.client_backlog = int(queue_size), int(client_backlog)
        self._on_log = on_log
        self._channels: dict[str, Any] = {}
        self._channel_ids: dict[int, str] = {}
        self._latched: dict[str, _Item | None] = {}
        self._stamped: set[str] = set()  # topics whose messages start with a std_msgs/Header
        self._last_time_ns: int | None = None  # log time of the latest message
        self._queue: deque[_Item] = deque()
        self._cond = threading.Condition()  # queue, counters, channels
        self._events = threading.Lock()  # the SDK's client events (taken from the SDK's threads)
        self._received = self._forwarded = self._dropped = self._outbox_full = 0
        self._dropped_by_topic: dict[str, int] = {}
        self._clients: set[str] = set()
        self._slow: set[str] = set()
        self._stop = False
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._ctx: Any = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> int:
        """Listen and start the sender thread; returns the port. InputError if it cannot listen."""
        import foxglove

        tap = _sdk_log_tap()
        tap.bridges.append(self)
        if self._on_log is not None:
            tap.forward.append(self._on_log)
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name=self.name, host=self.host, port=self.requested_port, context=self._ctx,
                server_listener=_Listener(self), message_backlog_size=self.client_backlog)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error type
            self._detach()
            raise InputError(f"live view: cannot listen on {self.host}:{self.requested_port}: {exc} "
                             f"(another server on that port? choose one with port:=N)") from None
        self._thread = threading.Thread(target=self._send_loop, name="foxglove-bridge", daemon=True)
        self._thread.start()
        return self.port

    @property
    def port(self) -> int:
        return int(self._server.port) if self._server is not None else self.requested_port

    def close(self) -> None:
        """Send what is queued, stop the sender thread and the server; idempotent.

        Messages still in a client's outbox when the server stops are lost (the SDK has no flush).
        """
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(5.0)
        if self._server is not None:
            self._server.stop()
            self._server = None
        self._detach()

    def _detach(self) -> None:
        tap = _tap
        if tap is not None:
            if self in tap.bridges:
                tap.bridges.remove(self)
            if self._on_log in tap.forward:
                tap.forward.remove(self._on_log)

    # ------------------------------------------------------------------ channels and messages
    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    @property
    def topics(self) -> list[str]:
        return sorted(self._channels)

    @property
    def latest_time_ns(self) -> int | None:
        """Log time of the latest message offered (data time on the graph's topics); None before any."""
        return self._last_time_ns

    def has_subscribers(self, topic: str) -> bool:
        """Some client subscribes to ``topic``'s channel now."""
        ch = self._channels.get(topic)
        return ch is not None and ch.has_sinks()

    def add_topic(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """Advertise ``topic`` (``pkg/msg/Type``) to every client; ``latched``: replay the latest on subscribe."""
        import foxglove

        definition = ros2msg_schema(msgtype)
        schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=definition)
        ch = foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self._ctx)
        with self._cond:
            self._channels[topic] = ch
            self._channel_ids[ch.id()] = topic
            if definition.startswith(b"std_msgs/Header header\n"):
                self._stamped.add(topic)
            if latched:
                self._latched[topic] = None

    def offer(self, topic: str, data: bytes, log_time_ns: int | None = None) -> None:
        """Queue one CDR message of ``topic`` for the clients; never blocks (see the module doc).

        ``log_time_ns`` None: the message's header stamp (the graph stamps data time), else the
        latest log time sent (a message without a header), else 0. So Foxglove's
        "receive time" of a live message is the time the MCAP log of a graph with
        ``use_sim_time`` records it at, and one layout plots both alike.
        """
        data = bytes(data)
        if log_time_ns is None:
            log_time_ns = header_stamp_ns(data) if topic in self._stamped else None
            if log_time_ns is None:
                # never the wall clock: a live player whose time jumped to "now" would not come back
                log_time_ns = self._last_time_ns if self._last_time_ns is not None else 0
        self._last_time_ns = int(log_time_ns)
        item = _Item(topic, data, int(log_time_ns))
        ch = self._channels.get(topic)
        # asked outside our lock: the SDK's threads take their own locks and then ours (_sdk_event)
        subscribed = ch is not None and ch.has_sinks()
        with self._cond:
            self._received += 1
            if topic in self._latched:
                self._latched[topic] = item
            if not subscribed:
                return  # nobody subscribed: nothing to send (the latched copy waits for one)
            if len(self._queue) >= self.queue_size:
                old = self._queue.popleft()
                self._dropped += 1
                self._dropped_by_topic[old.topic] = self._dropped_by_topic.get(old.topic, 0) + 1
            self._queue.append(item)
            self._cond.notify()

    def _replay_latched(self, channel_id: int) -> None:
        """A client subscribed: queue the latest message of a latched channel (SDK thread: no logging here)."""
        with self._cond:
            topic = self._channel_ids.get(channel_id)
            item = self._latched.get(topic) if topic is not None else None
            if item is not None:
                self._queue.append(item)
                self._cond.notify()

    def _send_loop(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stop:
                    self._cond.wait()
                if self._stop and not self._queue:
                    return  # stopping: what was queued went out first (at most queue_size messages)
                batch = list(self._queue)
                self._queue.clear()
            for it in batch:
                ch = self._channels[it.topic]
                ch.log(it.data, log_time=it.log_time_ns)
            with self._cond:
                self._forwarded += len(batch)

    # ------------------------------------------------------------------ what happened
    def _sdk_event(self, msg: str) -> None:
        with self._events:
            if m := _REGISTERED.search(msg):
                self._clients.add(m.group(1))
            elif m := _UNREGISTERED.search(msg):
                self._clients.discard(m.group(1))
            elif m := _OUTBOX_FULL.search(msg):
                self._outbox_full += 1
                self._slow.add(m.group(1))

    def stats(self) -> BridgeStats:
        with self._events:
            clients, slow, outbox_full = len(self._clients), tuple(sorted(self._slow)), self._outbox_full
        with self._cond:
            return BridgeStats(
                received=self._received, forwarded=self._forwarded, dropped=self._dropped,
                dropped_by_topic=tuple(sorted(self._dropped_by_topic.items())), clients=clients,
                slow_clients=slow, outbox_full_reports=outbox_full,
                queue_size=self.queue_size, client_backlog=self.client_backlog)


class _Listener:
    """foxglove ServerListener: a subscription to a latched channel replays its latest message."""

    def __init__(self, bridge: FoxgloveBridge) -> None:
        self._bridge = bridge

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._bridge._replay_latched(int(channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        return None


def bridge_status(st: BridgeStats, url: str, topics: int, subscribed: int | None = None) -> Status:
    """``live view`` status: OK, or WARN once a message was dropped (queue or a client's outbox).

    topics: channels advertised; subscribed: ROS topics the bridge reads now (those a client wants).
    """
    if st.dropping:
        msg = (f"dropped {st.dropped} message(s) from the bridge queue"
               + (f"; slow client(s) {', '.join(st.slow_clients)}: outbox full, oldest messages dropped"
                  if st.slow_clients else ""))
    else:
        msg = f"serving {topics} topic(s) to {st.clients} client(s)"
    values = (("url", url), ("clients", str(st.clients)), ("topics", str(topics)),
              *((("ros_subscriptions", str(subscribed)),) if subscribed is not None else ()),
              ("received", str(st.received)), ("forwarded", str(st.forwarded)),
              ("dropped", str(st.dropped)), ("outbox_full_reports", str(st.outbox_full_reports)),
              ("slow_clients", ",".join(st.slow_clients)), ("queue_size", str(st.queue_size)),
              ("client_backlog", str(st.client_backlog)),
              *((f"dropped {t}", str(n)) for t, n in st.dropped_by_topic))
    return Status("live view", WARN if st.dropping else OK, msg, values=values)
