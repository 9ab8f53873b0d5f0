"""Admission of received SignalBlocks: valid, of one stream, in order -- or rejected, naming the rule.

Every node that consumes blocks (subjects, rater, layout advisor) puts each
received message through a :class:`BlockGate` per input topic before any
filter state sees it. A block is admitted when

* it is well formed and finite (:func:`hems_vibration.signal_block.from_msg`,
  rules ``data-shape``, ``units-length``, ``sample-rate``, ``duplicate-channel``,
  ``index``, ``non-finite``);
* it belongs to the stream the gate follows (``foreign-stream`` otherwise): the
  stream is identified by its start time (``stream_start_ns``, the time of
  sample 0) and its sample rate, taken from the first admitted block. A block of
  another stream is refused while the followed stream is alive; once that stream
  ended (``end_of_stream`` admitted) or went silent for ``new_stream_after_s`` of
  wall time (a restarted source), the next valid block of another stream starts
  a new one (:attr:`Admitted.new_stream`), which the node reports;
* it comes after what was admitted (``duplicate``: the same sequence and first
  sample index as an admitted block; ``out-of-order``: it starts before the end
  of the admitted data; ``after-end``: the followed stream already ended).

(The rater adds ``late``: a subject's block for a span it already declared lost
while that subject was silent; :meth:`hems_vibration.graph_core.rater_bank.RaterBank.late`.)

A rejected block is dropped whole: the next admitted block then starts after a
gap in ``first_sample_index``, which every consumer already handles as lost
samples (never filled). Nothing here decides *what to do* with a rejection --
the node applies its ``bad_block_policy`` (drop and report, or fail). No rclpy.

A second publisher of the *same* stream identity cannot be told from the real
one (rclpy's message info names no writer): its blocks are judged by order only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from hems_vibration.signal_block import Block, MalformedBlockError, from_msg

RULES = ("data-shape", "units-length", "sample-rate", "duplicate-channel", "index", "non-finite",
         "foreign-stream", "duplicate", "out-of-order", "after-end", "late")


@dataclass(frozen=True)
class Rejection:
    """A block dropped by a gate: where (topic, subject), which (sequence, first sample), why (rule, detail)."""

    topic: str
    sequence: int
    rule: str
    detail: str
    subject: str = ""
    first_sample_index: int = -1

    def describe(self) -> str:
        who = f" ({self.subject})" if self.subject else ""
        return f"{self.topic}{who} block {self.sequence}: {self.rule}: {self.detail}"


@dataclass(frozen=True)
class Admitted:
    """An admitted block; ``new_stream``: it starts a stream other than the one followed so far."""

    block: Block
    new_stream: bool = False


def _field(msg: Any, name: str) -> int:
    try:
        return int(getattr(msg, name))
    except (TypeError, ValueError, AttributeError):
        return -1


class BlockGate:
    """Admits the blocks of one input topic (see the module doc); one gate per topic and subject.

    ``new_stream_after_s``: wall seconds of silence after which another stream may
    take over (``math.inf``: never, the followed stream is the only one).
    """

    def __init__(self, topic: str, subject: str = "", new_stream_after_s: float = 5.0) -> None:
        self.topic = topic
        self.subject = subject
        self.new_stream_after_s = float(new_stream_after_s)
        self.stream: tuple[int, float] | None = None  # (stream_start_ns, sample_rate_hz) followed
        self.next_index: int | None = None  # first sample index after the admitted data
        self.ended = False
        self.admitted = 0
        self._last_wall: float | None = None
        self._recent: deque[tuple[int, int]] = deque(maxlen=64)  # (sequence, first index) admitted

    def admit(self, msg: Any, wall_s: float) -> Admitted | Rejection:
        """Admit or reject one received message (rclpy or rosbags SignalBlock) at wall time ``wall_s``."""
        seq = _field(msg, "sequence")
        try:
            b = from_msg(msg)
        except MalformedBlockError as exc:
            return self._reject(seq, exc.rule, str(exc), _field(msg, "first_sample_index"))
        ident = (b.stream_start_ns, b.sample_rate_hz)
        new_stream = False
        if self.stream is not None and ident != self.stream:
            silent = self._last_wall is not None and wall_s - self._last_wall > self.new_stream_after_s
            if not (self.ended or silent):
                return self._reject(b.sequence, "foreign-stream",
                                    f"stream started at {b.stream_start_ns} ns, {b.sample_rate_hz:g} Hz; following "
                                    f"the stream started at {self.stream[0]} ns, {self.stream[1]:g} Hz",
                                    b.first_sample_index)
            new_stream = True
            self.next_index, self.ended = None, False
            self._recent.clear()
        elif self.stream is not None:
            if self.ended:
                return self._reject(b.sequence, "after-end", f"the stream ended before sample {self.next_index}",
                                    b.first_sample_index)
            if self.next_index is not None and b.first_sample_index < self.next_index:
                rule = "duplicate" if (b.sequence, b.first_sample_index) in self._recent else "out-of-order"
                return self._reject(b.sequence, rule, f"starts at sample {b.first_sample_index}, before the end "
                                    f"of the admitted data (sample {self.next_index})", b.first_sample_index)
        self.stream = ident
        self.next_index = b.next_sample_index
        self.ended = b.end_of_stream
        self.admitted += 1
        self._last_wall = wall_s
        self._recent.append((b.sequence, b.first_sample_index))
        return Admitted(b, new_stream)

    def _reject(self, seq: int, rule: str, detail: str, first: int) -> Rejection:
        return Rejection(self.topic, seq, rule, detail, self.subject, first)

