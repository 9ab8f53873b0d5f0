"""Live terminal view of the rating graph: VI, per-subject ratings, diagnostics, layout ranking.

:class:`Monitor` attaches subscriptions to a node and keeps the latest message
of each input in a :class:`MonitorState`, with its wall time of arrival and
recent arrival intervals; :func:`render` turns a state into text tables that
fit a terminal width (pure function, no ROS; :mod:`hems_vibration.tables`).
Subscribed (relative names, in the monitor node's namespace):

* ``hems/vi`` (VibrationIndex): the *measured* VI, from the subjects' ratings,
* ``hems/subjects/<id>/rating`` (SubjectRating; topics discovered every
  ``discovery_period_s`` from the graph),
* ``/diagnostics`` (DiagnosticArray; the latest status per name is kept; under a
  namespace only the statuses of its nodes, whose names start with their fully
  qualified names),
* ``hems/layout_ranking`` (LayoutRanking, transient local: a monitor started
  late still shows the last ranking): its VI of the active layout is the
  *predicted* one (the model at the latest hub-force estimate), and
  ``hems/active_layout`` (CabinLayout, transient local).

Silence: every value shows its age (wall seconds since it arrived). A streamed
input (VI, each rating, each diagnostic status) is ``STALE`` once older than
its stale time: ``stale_after_s`` when given, else :data:`STALE_PERIODS` of its
own arrival period (the median of its recent intervals: a block period for a
rating, a second of data for the VI, the rater's 1 s diagnostics), at least
:data:`MIN_STALE_S`; :data:`DEFAULT_STALE_S` until it has arrived three times.
The ranking and the layout are published on change only (latched): their age
is shown, they never go stale. Ratings are sorted by role (:data:`ROLE_ORDER`),
then subject id.

The command ``hems-vibration monitor`` (:mod:`hems_vibration.commands.monitor`)
redraws the tables periodically.
"""

from __future__ import annotations

import math
import re
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from hems_vibration.diagnostics import LEVEL_NAMES, Status, from_diagnostic_status
from hems_vibration.tables import Column, Table, render as render_tables

#: stale after this many of an input's own arrival periods (a few block periods for a rating)
STALE_PERIODS = 3.0
#: never stale sooner (s): the redraw period and DDS/scheduling jitter of a loaded machine
MIN_STALE_S = 2.0
#: stale time (s) of an input whose period is not known yet (fewer than 3 arrivals)
DEFAULT_STALE_S = 5.0
#: order of the rows of the subjects' table (other roles after these, by name)
ROLE_ORDER = ("pilot", "crew", "patient", "equipment")
_INTERVALS = 20  # arrival intervals kept per input (their median is its period)


@dataclass
class Seen:
    """The latest message of one input, when it arrived (wall s) and how often it came."""

    msg: Any
    wall_s: float
    count: int = 1
    intervals: deque = field(default_factory=lambda: deque(maxlen=_INTERVALS))

    def update(self, msg: Any, wall_s: float) -> None:
        self.intervals.append(wall_s - self.wall_s)
        self.msg, self.wall_s = msg, wall_s
        self.count += 1

    @property
    def period_s(self) -> float | None:
        """Median arrival interval (s); None before two intervals were seen."""
        return statistics.median(self.intervals) if len(self.intervals) >= 2 else None

    def stale_after_s(self, fixed_s: float | None) -> float:
        if fixed_s is not None:
            return fixed_s
        p = self.period_s
        return DEFAULT_STALE_S if p is None else max(MIN_STALE_S, STALE_PERIODS * p)

    def age_s(self, now_wall_s: float) -> float:
        return max(0.0, now_wall_s - self.wall_s)

    def stale(self, now_wall_s: float, fixed_s: float | None) -> bool:
        return self.age_s(now_wall_s) > self.stale_after_s(fixed_s)


def _note(state: dict[str, Seen], key: str, msg: Any, wall_s: float) -> None:
    s = state.get(key)
    if s is None:
        state[key] = Seen(msg, wall_s)
    else:
        s.update(msg, wall_s)


@dataclass
class MonitorState:
    """Latest messages seen (duck-typed: rclpy or rosbags messages), each with its arrival.

    ``stale_after_s``: fixed stale time of every streamed input (None: from its period).
    """

    vi: Seen | None = None
    ratings: dict[str, Seen] = field(default_factory=dict)
    diagnostics: dict[str, Seen] = field(default_factory=dict)  # status name -> Seen(Status)
    ranking: Seen | None = None
    layout: Seen | None = None
    stale_after_s: float | None = None
    namespace: str = "/"

    def on_vi(self, msg: Any, wall_s: float) -> None:
        if self.vi is None:
            self.vi = Seen(msg, wall_s)
        else:
            self.vi.update(msg, wall_s)

    def on_rating(self, msg: Any, wall_s: float) -> None:
        _note(self.ratings, msg.subject_id, msg, wall_s)

    def on_status(self, status: Status, wall_s: float) -> None:
        _note(self.diagnostics, status.name, status, wall_s)

    def on_ranking(self, msg: Any, wall_s: float) -> None:
        self.ranking = Seen(msg, wall_s)

    def on_layout(self, msg: Any, wall_s: float) -> None:
        self.layout = Seen(msg, wall_s)


def _stamp_s(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _num(x: float, fmt: str) -> str:
    return format(float(x), fmt) if math.isfinite(float(x)) else "n/a"


def _role_key(role: str, subject_id: str) -> tuple[int, str, str]:
    return (ROLE_ORDER.index(role) if role in ROLE_ORDER else len(ROLE_ORDER), role, subject_id)


def _state(seen: Seen, now: float, fixed: float | None) -> str:
    return "STALE" if seen.stale(now, fixed) else "OK"


def render(state: MonitorState, now_wall_s: float, width: int = 100, color: bool = False,
           max_ranking: int = 8) -> str:
    """The monitor's screen as text, at most ``width`` columns (tables split, text wrapped).

    ``now_wall_s`` gives the ages shown; ``color`` False: plain ASCII, no ANSI codes.
    """
    fixed = state.stale_after_s
    stale_rule = (f"STALE: {fixed:g} s silent" if fixed is not None else
                  f"STALE: {STALE_PERIODS:g} arrival periods silent, >= {MIN_STALE_S:g} s")
    streamed = [s for s in (state.vi, *state.ratings.values(), *state.diagnostics.values()) if s is not None]
    n_stale = sum(s.stale(now_wall_s, fixed) for s in streamed)
    blocks: list[Table | str] = [
        f"hems-vibration monitor  {time.strftime('%H:%M:%S', time.localtime(now_wall_s))}  "
        f"namespace {state.namespace}  ({stale_rule})"]
    if streamed and n_stale == len(streamed):
        newest = min(s.age_s(now_wall_s) for s in streamed)
        blocks.append(f"ALL {n_stale} INPUTS STALE: nothing received for {newest:.1f} s (has the graph stopped?)")
    elif n_stale:
        blocks.append(f"{n_stale} of {len(streamed)} inputs STALE")
    lay = state.layout
    if lay is not None:
        subs = ", ".join(f"{s}@{loc}" for s, loc in zip(lay.msg.subject_ids, lay.msg.locations))
        blocks.append(f"active layout {lay.msg.layout_id}: {subs}  (latched, {lay.age_s(now_wall_s):.1f} s old)")
    blocks.append("")

    # --- VI: measured (from the ratings) and predicted (the model, in the ranking)
    rows = []
    v = state.vi
    if v is None:
        rows.append(("measured", "-", "-", "-", "-", "waiting for hems/vi"))
    else:
        missing = list(getattr(v.msg, "missing_subject_ids", []) or [])
        rows.append(("measured", _num(v.msg.vi, ".6g"), v.msg.layout_id, f"{_stamp_s(v.msg):.3f}",
                     f"{v.age_s(now_wall_s):.1f}", _state(v, now_wall_s, fixed)
                     + (f" missing {','.join(missing)}" if missing else "")))
    rk = state.ranking
    active = lay.msg.layout_id if lay is not None else (v.msg.layout_id if v is not None else None)
    score = None if rk is None else next((s for s in rk.msg.layouts if s.layout_id == active), None)
    if score is None:
        rows.append(("predicted", "-", active or "-", "-", "-",
                     "waiting for hems/layout_ranking" if rk is None else "active layout not ranked"))
    else:
        rows.append(("predicted", _num(score.vi, ".6g"), score.layout_id, f"{_stamp_s(rk.msg):.3f}",
                     f"{rk.age_s(now_wall_s):.1f}", "latched"))
    cost = v.msg.cost_id if v is not None else (rk.msg.cost_id if rk is not None else "?")
    blocks.append(Table(f"Vibration index (cost {cost})", (
        Column("VI", "left"), Column("(m/s^2)^2"), Column("layout", "left"), Column("data t\ns"),
        Column("age\ns"), Column("state", "left")), tuple(rows), keys=1,
        caption="measured: from the subjects' ratings (hems/vi); predicted: the model for the latest "
                "hub-force estimate (hems/layout_ranking)"))

    # --- subjects, by role
    rows = []
    for sid, seen in sorted(state.ratings.items(), key=lambda kv: _role_key(kv[1].msg.role, kv[0])):
        r = seen.msg
        rows.append((r.subject_id, r.role, r.location, _state(seen, now_wall_s, fixed), f"{seen.age_s(now_wall_s):.1f}",
                     _num(r.aw, ".4f"), _num(r.a8, ".3f"), f"{_num(r.exposure_s, '.1f')}", _num(r.mtvv, ".3f"),
                     _num(r.vdv, ".3f"), _num(r.crest_factor, ".2f"), f"{r.weighting} k={float(r.k_factor):g}",
                     r.comfort))
    if not rows:
        blocks.append("Subjects: no hems/subjects/*/rating yet")
    else:
        blocks.append(Table("Subjects (by role)", (
            Column("subject", "left"), Column("role", "left"), Column("location", "left"), Column("state", "left"),
            Column("age\ns"), Column("a_w\nm/s^2"), Column("A(8)\nm/s^2"), Column("exposure\ns"),
            Column("MTVV\nm/s^2"), Column("VDV\nm/s^1.75"), Column("CF"), Column("weighting", "left"),
            Column("comfort", "left")), tuple(rows), keys=1))

    # --- diagnostics: text lines (messages are long; wrapped to the width)
    if state.diagnostics:
        blocks.append("Diagnostics (level, status, age, state):")
        for name in sorted(state.diagnostics):
            seen = state.diagnostics[name]
            s: Status = seen.msg
            blocks.append(f"  {LEVEL_NAMES.get(s.level, str(s.level)):<5} {name}: {s.message}  "
                          f"[{seen.age_s(now_wall_s):.1f} s, {_state(seen, now_wall_s, fixed)}]")
    else:
        blocks.append("Diagnostics: none yet")
    if rk is not None:
        blocks.append("")
        rows = tuple((str(i), sc.layout_id, _num(sc.vi, ".5g"), _num(sc.vi_normalized, ".4f"))
                     for i, sc in enumerate(rk.msg.layouts[:max_ranking], 1))
        blocks.append(Table(
            f"Layout ranking, predicted (plant {rk.msg.plant_id}, cost {rk.msg.cost_id}, baseline "
            f"{rk.msg.baseline_layout_id}, data t={_stamp_s(rk.msg):.3f} s, {rk.age_s(now_wall_s):.1f} s old)",
            (Column("rank"), Column("layout", "left"), Column("VI\n(m/s^2)^2"), Column("normalized")), rows, keys=2))
    return render_tables(blocks, width, color)


class Monitor:
    """Subscriptions of the monitor on ``node``; ``state`` is updated from its callbacks."""

    def __init__(self, node: Any, discovery_period_s: float = 0.5, stale_after_s: float | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from hems_vibration.nodes import common
        from hems_vibration_msgs.msg import CabinLayout, LayoutRanking, VibrationIndex

        live = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node = node
        self.state = MonitorState(stale_after_s=stale_after_s, namespace=node.get_namespace())
        self._rating_subs: dict[str, Any] = {}
        # a rating topic of this namespace: the resolved name of a made-up subject, its id cut out
        probe = node.resolve_topic_name(common.subject_rating_topic("ID"))
        head, _id, tail = probe.rpartition("/ID/")
        self._rating_topic = re.compile("^" + re.escape(head + "/") + r"([^/]+)" + re.escape("/" + tail) + "$")
        node.create_subscription(VibrationIndex, common.VI, lambda m: self.state.on_vi(m, time.time()), live)
        node.create_subscription(DiagnosticArray, common.DIAGNOSTICS, self._on_diagnostics, live)
        node.create_subscription(LayoutRanking, common.RANKING, lambda m: self.state.on_ranking(m, time.time()),
                                 latched)
        node.create_subscription(CabinLayout, common.LAYOUT, lambda m: self.state.on_layout(m, time.time()), latched)
        self._live = live
        self._discover()
        node.create_timer(discovery_period_s, self._discover)

    def _discover(self) -> None:
        from hems_vibration_msgs.msg import SubjectRating

        for topic, _types in self.node.get_topic_names_and_types():
            if topic not in self._rating_subs and self._rating_topic.match(topic):
                self._rating_subs[topic] = self.node.create_subscription(
                    SubjectRating, topic, lambda m: self.state.on_rating(m, time.time()), self._live)

    def _on_diagnostics(self, msg: Any) -> None:
        now = time.time()
        ns = self.state.namespace.rstrip("/") + "/"
        for s in msg.status:
            # /diagnostics is global; a status name starts with its node's fully qualified name
            if ns == "/" or s.name.startswith(ns):
                self.state.on_status(from_diagnostic_status(s), now)

    @property
    def rating_topics(self) -> list[str]:
        return sorted(self._rating_subs)
