"""Health statuses of the rating graph, as plain data, and their ``/diagnostics`` message.

Levels are those of ``diagnostic_msgs/DiagnosticStatus``: OK 0, WARN 1,
ERROR 2, STALE 3. A status is named for what it reports (``subject pilot1``,
``input hems/subjects/pilot1/accel``, ``faults``, ``vi``, ``flow``);
:func:`to_diagnostic_array` prefixes the publishing node's fully qualified name,
as ROS diagnostic updaters do (``/heli1/rater: subject pilot1``), so statuses of
several graphs on the one global ``/diagnostics`` stay apart. Statuses:

* subject (``subject_status``): daily exposure A(8) (of the configured day, see
  :class:`hems_vibration.graph_core.rater_bank.Metrics`) against EU
  Directive 2002/44/EC — above the action value 0.5 m/s^2 WARN, above the limit
  value 1.15 m/s^2 ERROR (strictly above, as "exceeds" in the directive and in
  :func:`hems_vibration.iso2631.eu_assessment`, whose constants are used). A
  subject that is not a person (equipment) has A(8) NaN: no exposure verdict;
  ISO 2631-1 Annex C comfort labels of a_w (:func:`hems_vibration.iso2631.comfort_labels`)
  as a value; lost samples (gaps in ``first_sample_index``) raise WARN and are
  reported in samples and seconds (the rater leaves them out of the exposure).
* input (``input_status`` / :class:`InputWatch`): STALE when no message arrived
  on an input for more than ``max_age_s`` of *wall* time (never received
  counts as stale), OK otherwise.
* dropped blocks (:class:`FaultLog`, ``faults``): WARN once a node
  dropped a received block (malformed, non-finite, of a foreign stream, out of
  order, duplicate: :mod:`hems_vibration.block_gate`), with the count per rule
  and the latest rejections (topic, sequence, rule, subject).
* VI completeness (``vi_status``, ``vi``): WARN while the VI is rated
  without one or more subjects (no data from them for ``stale_s``), naming them.

:func:`to_diagnostic_array` converts to ``diagnostic_msgs/DiagnosticArray``
(imported inside the function: this module does not need ROS).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hems_vibration import iso2631

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES: Mapping[int, str] = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass(frozen=True)
class Status:
    """One diagnostic status: ``name`` (e.g. ``subject pilot1``; the node is prefixed on publication),
    level, message, key/values."""

    name: str
    level: int
    message: str
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = field(default=())

    def value(self, key: str) -> str:
        return dict(self.values)[key]


def exposure_level(a8_m_s2: float) -> int:
    """OK / WARN (A(8) > EU action value 0.5 m/s^2) / ERROR (A(8) > EU limit value 1.15 m/s^2)."""
    eu = iso2631.eu_assessment(a8_value=float(a8_m_s2))
    return ERROR if eu.exceeds_limit else WARN if eu.exceeds_action else OK


def subject_status(subject_id: str, *, aw: float, a8: float, exposure_s: float, role: str = "",
                   location: str = "", comfort: str | Iterable[str] | None = None,
                   lost_samples: int = 0, lost_s: float = 0.0, vdv: float | None = None) -> Status:
    """Status of one subject from its current rating.

    aw: weighted rms acceleration (m/s^2); a8: daily exposure A(8) of the configured
    day (m/s^2), NaN for a subject that is not a person (equipment: no EU verdict,
    no comfort label); exposure_s: rated exposure (s, gaps excluded); comfort: Annex C
    labels (string joined with "; " as in SubjectRating, or a sequence;
    None: derived from aw); lost_samples / lost_s: samples lost so far.
    """
    name = f"subject {subject_id}"
    person = not math.isnan(a8)
    if not (math.isfinite(aw) and (math.isfinite(a8) or not person)):
        return Status(name, ERROR, f"rating not finite (aw={aw}, A(8)={a8})", subject_id)
    if not person:
        labels = ""  # ISO 2631-1 comfort and the EU exposure values are for people
    elif comfort is None:
        labels = "; ".join(iso2631.comfort_labels(aw))
    else:
        labels = comfort if isinstance(comfort, str) else "; ".join(comfort)
    level = exposure_level(a8) if person else OK
    parts = []
    if not person:
        parts.append(f"a_w {aw:.3f} m/s^2 (not a person: no exposure verdict)")
    elif level == ERROR:
        parts.append(f"A(8) {a8:.3f} m/s^2 above the EU limit value {iso2631.EU_LIMIT_A8} m/s^2")
    elif level == WARN:
        parts.append(f"A(8) {a8:.3f} m/s^2 above the EU action value {iso2631.EU_ACTION_A8} m/s^2")
    else:
        parts.append(f"A(8) {a8:.3f} m/s^2 below the EU action value")
    if lost_samples > 0:
        level = max(level, WARN)
        parts.append(f"{lost_samples} samples lost ({lost_s:.3f} s, excluded from exposure)")
    if labels:
        parts.append(labels)
    values = [("aw", f"{aw:.6g}"), ("a8", f"{a8:.6g}" if person else "none"), ("exposure_s", f"{exposure_s:.6g}"),
              ("comfort", labels), ("lost_samples", str(int(lost_samples))), ("lost_s", f"{lost_s:.6g}")]
    if vdv is not None:
        values.append(("vdv", f"{vdv:.6g}"))
    if role:
        values.append(("role", role))
    if location:
        values.append(("location", location))
    return Status(name, level, "; ".join(parts), subject_id, tuple(values))


def subject_status_from_rating(rating: Any, lost_samples: int = 0, lost_s: float = 0.0) -> Status:
    """:func:`subject_status` of a ``SubjectRating`` (rclpy or rosbags message; duck-typed)."""
    return subject_status(rating.subject_id, aw=float(rating.aw), a8=float(rating.a8),
                          exposure_s=float(rating.exposure_s), role=rating.role, location=rating.location,
                          comfort=rating.comfort or None, lost_samples=lost_samples, lost_s=lost_s,
                          vdv=float(rating.vdv))


def input_status(name: str, last_wall_s: float | None, now_wall_s: float, max_age_s: float) -> Status:
    """STALE when nothing arrived on input ``name`` for more than ``max_age_s`` s of wall time.

    ``name``: the input's topic as the node names it (relative: the node's name prefix on
    publication carries the namespace, once).
    """
    sname = f"input {name.strip('/')}"
    if last_wall_s is None:
        return Status(sname, STALE, f"no data received on {name}", name)
    age = now_wall_s - last_wall_s
    vals = (("age_s", f"{age:.3f}"), ("max_age_s", f"{max_age_s:g}"))
    if age > max_age_s:
        return Status(sname, STALE, f"no data on {name} for {age:.1f} s (> {max_age_s:g} s)", name, vals)
    return Status(sname, OK, f"receiving {name}", name, vals)


class InputWatch:
    """Wall time of the last message per input; ``statuses(now)`` gives :func:`input_status` of each.

    Inputs named in ``expected`` are stale until their first message.
    """

    def __init__(self, max_age_s: float, expected: Iterable[str] = ()) -> None:
        if not max_age_s > 0:
            raise ValueError(f"max_age_s must be > 0 s, got {max_age_s!r}")
        self.max_age_s = float(max_age_s)
        self._last: dict[str, float | None] = {n: None for n in expected}

    def seen(self, name: str, wall_s: float) -> None:
        self._last[name] = float(wall_s)

    def forget(self, name: str) -> None:
        self._last.pop(name, None)

    def stale(self, name: str, now_wall_s: float) -> bool:
        """Whether ``name`` had no message for more than ``max_age_s`` (never seen: stale)."""
        t = self._last.get(name)
        return t is None or now_wall_s - t > self.max_age_s

    def statuses(self, now_wall_s: float) -> list[Status]:
        return [input_status(n, t, now_wall_s, self.max_age_s) for n, t in sorted(self._last.items())]


class FaultLog:
    """Blocks a node dropped: count per rule and the latest ``keep`` rejections, as one status.

    ``record`` takes a :class:`hems_vibration.block_gate.Rejection` (duck-typed:
    topic, sequence, rule, subject, detail).
    """

    def __init__(self, node: str, keep: int = 16) -> None:
        self.node = node
        self.keep = int(keep)
        self.counts: dict[str, int] = {}
        self.recent: list[Any] = []

    @property
    def dropped(self) -> int:
        return sum(self.counts.values())

    def record(self, rejection: Any) -> None:
        self.counts[rejection.rule] = self.counts.get(rejection.rule, 0) + 1
        self.recent = (self.recent + [rejection])[-self.keep:]

    def status(self) -> Status:
        name = "faults"
        n = self.dropped
        if n == 0:
            return Status(name, OK, "no block dropped", self.node, (("node", self.node), ("dropped", "0")))
        last = self.recent[-1]
        per_rule = ", ".join(f"{r} {c}" for r, c in sorted(self.counts.items()))
        who = f" ({last.subject})" if last.subject else ""
        msg = (f"{n} block{'s' if n > 1 else ''} dropped ({per_rule}); latest: {last.topic}{who} "
               f"block {last.sequence}: {last.rule}")
        values = [("node", self.node), ("dropped", str(n))]
        values += [(f"dropped.{r}", str(c)) for r, c in sorted(self.counts.items())]
        values += [(f"rejected.{i}", f"topic={r.topic} sequence={r.sequence} rule={r.rule} subject={r.subject} "
                                     f"detail={r.detail}")
                   for i, r in enumerate(self.recent)]
        return Status(name, WARN, msg, self.node, tuple(values))


def vi_status(layout_id: str, subject_ids: Iterable[str], missing_since_s: Mapping[str, float]) -> Status:
    """``vi``: OK when the VI holds every subject, WARN naming those rated without (data time, s).

    missing_since_s: subject -> data time (s since the stream start) from which it had no data.
    """
    sids = list(subject_ids)
    gone = [s for s in sids if s in missing_since_s]
    values = [("layout_id", layout_id), ("complete", "false" if gone else "true"), ("missing", ",".join(gone))]
    if not gone:
        return Status("vi", OK, f"VI of layout {layout_id} holds all {len(sids)} subjects", layout_id,
                      tuple(values))
    values += [(f"missing_since_s.{s}", f"{missing_since_s[s]:.6g}") for s in gone]
    since = ", ".join(f"{s} since {missing_since_s[s]:.3f} s" for s in gone)
    return Status("vi", WARN, f"VI of layout {layout_id} incomplete: no data from {since} "
                  "(their a_w held at the last value rated)", layout_id, tuple(values))


def summary_level(statuses: Iterable[Status]) -> int:
    """Worst level (STALE counts above ERROR, as in diagnostic aggregators); OK when empty."""
    return max((s.level for s in statuses), default=OK)


def to_diagnostic_array(statuses: Iterable[Status], stamp_ns: int, node: str = "") -> Any:
    """``diagnostic_msgs/msg/DiagnosticArray`` (rclpy class) of ``statuses`` stamped ``stamp_ns``.

    ``node``: the publishing node's fully qualified name, prefixed to every status name
    (``/heli1/rater: vi``); empty: the names as they are.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.status = [
        DiagnosticStatus(level=bytes([s.level]), name=f"{node}: {s.name}" if node else s.name, message=s.message, hardware_id=s.hardware_id,
                         values=[KeyValue(key=k, value=v) for k, v in s.values])
        for s in statuses]
    return msg


def from_diagnostic_status(msg: Any) -> Status:
    """Inverse of one element of :func:`to_diagnostic_array` (rclpy message; level as bytes or int)."""
    level = msg.level[0] if isinstance(msg.level, (bytes, bytearray)) else int(msg.level)
    return Status(msg.name, level, msg.message, msg.hardware_id,
                  tuple((kv.key, kv.value) for kv in msg.values))
