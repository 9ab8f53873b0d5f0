"""The graph's start and end protocol: who must be listening before the source starts, and whose end it is.

**Start.** DDS matches every writer with every reader separately, and each side
learns of the match on its own: a subject whose floor subscription is matched
may not yet have its accel writer matched by the rater, and a VOLATILE writer
delivers nothing to a reader it matches later. So the source (the vehicle)
publishes its first block only when every writer of the graph that must be
heard is matched with every reader that must hear it. Each node checks its own
writers (:class:`ReadyAck`) and says so on ``/hems/ack`` (``std_msgs/String``):

* ``layout <layout_id> <who> <n>``: ``who`` has the effective layout
  ``layout_id``, its inputs are matched, and each of its block writers is matched
  with at least ``n`` readers. The line is repeated (a new ``n`` at once, the same
  every :data:`REPEAT_S`) until the node's first input block arrives, because
  the ack writer itself may not be matched with the vehicle's reader yet.
* ``layout <layout_id> advisor 0``: the layout advisor has the layout and its
  input is matched; when it hosts the MCAP logger it says ``record <layout_id>``
  first, so the vehicle knows the graph is recorded (one process per node
  included) without being told;
* ``layout <layout_id> recorder``: the MCAP logger has subscribed every topic of
  the stream and each subscription is matched with its publishers.

The vehicle knows how many readers each writer needs (a subject's accel: the
rater, plus the logger when one records; the rater's ratings and VI: the logger)
and waits for that, with the same condition in fast and real-time pacing.

**Flow.** ``block <sequence>``: the rater has rated that block (fast pacing
keeps at most ``max_in_flight`` blocks ahead of these; after ``ack_timeout_s``
without one it goes on, counting the blocks never acknowledged).

**Layout change.** In fast pacing the vehicle drains the graph (every block
acknowledged) and waits for the ``layout`` lines of the new layout before it
publishes a block of it, so every node applies the change at the same block;
real-time pacing keeps its pace.

**End.** Only the source ends a stream. Just before its last block (the one with
``end_of_stream``) the vehicle publishes on the latched :data:`STREAM_END`
topic ``end <sequence> <next_sample_index> complete`` -- or ``... early`` when
it ends the stream before the source's end because an ``end_of_stream`` it did
not publish appeared on ``/hems/floor_accel`` (it then ends its own stream at
its next block, so every node stops at an end, whichever it saw first). A node
that reaches an end of stream asks :class:`StreamEndWatch` whether that end is
the source's complete one; results of any other end say ``"complete": false``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from hems_vibration.nodes.common import wall_timer

STREAM_END = "hems/stream_end"  # relative, like every topic of the graph (nodes.common)
REPEAT_S = 0.5          # wall s between repeats of an unchanged ready ack
END_CONFIRM_S = 2.0     # wall s a node waits for the source's word on an end it reached
LOG_DRAIN_S = 5.0       # wall s the MCAP log may take, after the end, to receive the stream's last messages


@dataclass(frozen=True)
class Ack:
    """One parsed ``/hems/ack`` line: kind ``block`` (sequence) or ``layout`` (layout_id, who, matched)."""

    kind: str                   # block | layout | record
    sequence: int = -1
    layout_id: str = ""
    who: str = ""
    matched: int | None = None  # None: the line names no count (the recorder's)


def parse_ack(text: str) -> Ack | None:
    """The :class:`Ack` of a ``/hems/ack`` line; None for a line of no known form."""
    parts = text.split()
    try:
        if len(parts) == 2 and parts[0] == "block":
            return Ack("block", sequence=int(parts[1]))
        if len(parts) == 2 and parts[0] == "record":
            return Ack("record", layout_id=parts[1])
        if len(parts) in (3, 4) and parts[0] == "layout":
            return Ack("layout", layout_id=parts[1], who=parts[2],
                       matched=int(parts[3]) if len(parts) == 4 else None)
    except ValueError:
        return None
    return None


class ReadyAck:
    """Announces ``layout <id> <who> <n>`` on ``/hems/ack`` for a node (see the module doc).

    ``writers()``: the node's block writers whose readers count (``n`` is the
    smallest matched-reader count among them; no writer: ``n`` = 0); nothing is
    said before ``n >= min_matched`` (a subject: its rater must be there).
    ``inputs_ready()``: the node's own reader-side condition (e.g. the rater's
    subscriptions matched with every subject's writer). :meth:`arm` on each
    effective layout, :meth:`data` on each input block (stops the repeats).
    ``before(layout_id)``: lines sent just before each ack line (the advisor's ``record``).
    """

    def __init__(self, node: Any, who: str, pub_ack: Any, writers: Callable[[], Sequence[Any]],
                 inputs_ready: Callable[[], bool] = lambda: True, min_matched: int = 1,
                 before: Callable[[str], Sequence[str]] = lambda _lid: (), poll_s: float = 0.02) -> None:
        self.node = node
        self.min_matched = min_matched
        self.before = before
        self.who = who
        self.pub_ack = pub_ack
        self.writers = writers
        self.inputs_ready = inputs_ready
        self.layout_id: str | None = None
        self._sent: tuple[int, float] | None = None  # (n, wall time) of the last line sent
        # polls only while armed (an always-on 100 Hz timer costs each process ~0.02 core)
        self._timer = wall_timer(node, poll_s, self._tick, autostart=False)

    def arm(self, layout_id: str) -> None:
        self.layout_id = layout_id
        self._sent = None
        self._timer.reset()

    def data(self) -> None:
        """An input block arrived: the source has started, no more repeats (until the next layout)."""
        if self.layout_id is not None:
            self.layout_id = None
            self._timer.cancel()

    def _tick(self) -> None:
        if self.layout_id is None:
            self._timer.cancel()
            return
        if not self.inputs_ready():
            return
        ws = list(self.writers())
        n = min((w.get_subscription_count() for w in ws), default=0)
        if n < self.min_matched:
            return
        now = time.monotonic()
        if self._sent is not None and self._sent[0] == n and now - self._sent[1] < REPEAT_S:
            return
        from std_msgs.msg import String

        for line in self.before(self.layout_id):
            self.pub_ack.publish(String(data=line))
        self.pub_ack.publish(String(data=f"layout {self.layout_id} {self.who} {n}"))
        self._sent = (n, now)


@dataclass(frozen=True)
class StreamEnd:
    """The source's word on its stream's end: the last block's sequence, where it ends, complete or early."""

    sequence: int
    next_sample_index: int
    complete: bool

    def line(self) -> str:
        return f"end {self.sequence} {self.next_sample_index} {'complete' if self.complete else 'early'}"

    @staticmethod
    def parse(text: str) -> StreamEnd | None:
        parts = text.split()
        if len(parts) != 4 or parts[0] != "end" or parts[3] not in ("complete", "early"):
            return None
        try:
            return StreamEnd(int(parts[1]), int(parts[2]), parts[3] == "complete")
        except ValueError:
            return None


def stream_end_publisher(node: Any) -> Any:
    from std_msgs.msg import String

    from hems_vibration.nodes.common import latched_qos

    return node.create_publisher(String, STREAM_END, latched_qos())


class StreamEndWatch:
    """A node's view of :data:`STREAM_END`: is the end it reached the source's complete one?

    :meth:`confirm` calls ``done(complete)`` once: at once when the source's word
    is there, else when it arrives or after ``END_CONFIRM_S`` of wall time
    (no word: not complete -- the end did not come from a source that finished).
    """

    def __init__(self, node: Any, wait_s: float = END_CONFIRM_S) -> None:
        from std_msgs.msg import String

        from hems_vibration.nodes.common import latched_qos

        self.node = node
        self.wait_s = wait_s
        self.end: StreamEnd | None = None
        self._pending: tuple[int, int, Callable[[bool], None], float] | None = None
        self._confirmed = False
        node.create_subscription(String, STREAM_END, self._on_end, latched_qos())
        self._timer = wall_timer(node, 0.05, self._poll, autostart=False)

    def _on_end(self, msg: Any) -> None:
        end = StreamEnd.parse(msg.data)
        if end is None:
            self.node.get_logger().warning(f"{STREAM_END}: unreadable line {msg.data!r}")
            return
        self.end = end
        self._poll()

    def verdict(self, sequence: int, next_sample_index: int) -> bool | None:
        """True: the source ended completely with this block; False: it ended elsewhere or early; None: no word."""
        if self.end is None:
            return None
        return self.end.complete and (self.end.sequence, self.end.next_sample_index) == (sequence, next_sample_index)

    def confirm(self, sequence: int, next_sample_index: int, done: Callable[[bool], None]) -> None:
        if self._confirmed or self._pending is not None:
            return  # one end per stream
        self._pending = (sequence, next_sample_index, done, time.monotonic())
        self._poll()
        if self._pending is not None:
            self._timer.reset()

    def _poll(self) -> None:
        if self._pending is None:
            self._timer.cancel()
            return
        seq, nxt, done, t0 = self._pending
        v = self.verdict(seq, nxt)
        if v is None and time.monotonic() - t0 < self.wait_s:
            return
        self._pending = None
        self._confirmed = True
        self._timer.cancel()
        if not v:
            e = self.end
            self.node.get_logger().warning(
                f"the stream ended at block {seq} (sample {nxt}) "
                + ("without word from the source" if e is None else
                   "where the source ended it early" if (e.sequence, e.next_sample_index) == (seq, nxt) else
                   f"but the source's end is block {e.sequence} (sample {e.next_sample_index}"
                   f"{', ended early' if not e.complete else ''})")
                + ": results marked incomplete")
        done(bool(v))
