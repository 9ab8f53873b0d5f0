"""Live terminal view of the rating graph: VI, per-subject ratings, diagnostics, layout ranking.

:class:`Monitor` attaches subscriptions to a node and keeps the latest message
of each in a :class:`MonitorState`; :func:`render` turns a state into the text
table (pure function, no ROS). Subscribed:

* ``/hems/vi`` (VibrationIndex),
* ``/hems/subjects/<id>/rating`` (SubjectRating; topics discovered every
  ``discovery_period_s`` from the graph),
* ``/diagnostics`` (DiagnosticArray; the latest status per name is kept),
* ``/hems/layout_ranking`` (LayoutRanking, transient local: a monitor started
  late still shows the last ranking) and ``/hems/active_layout`` (CabinLayout,
  transient local).

The command ``hems-vibration monitor`` (:mod:`hems_vibration.commands.monitor`)
redraws the table periodically.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.diagnostics import LEVEL_NAMES, Status, from_diagnostic_status

RATING_TOPIC = re.compile(r"^/hems/subjects/([^/]+)/rating$")
VI_TOPIC = "/hems/vi"
DIAGNOSTICS_TOPIC = "/diagnostics"
RANKING_TOPIC = "/hems/layout_ranking"
LAYOUT_TOPIC = "/hems/active_layout"

LIVE = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass
class MonitorState:
    """Latest messages seen (messages duck-typed: rclpy or rosbags), with wall time of arrival (s)."""

    vi: Any = None
    vi_wall_s: float | None = None
    ratings: dict[str, Any] = field(default_factory=dict)
    rating_wall_s: dict[str, float] = field(default_factory=dict)
    diagnostics: dict[str, Status] = field(default_factory=dict)
    ranking: Any = None
    layout: Any = None
    n_vi: int = 0
    n_ratings: int = 0


def _stamp_s(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _age(then: float | None, now: float) -> str:
    return "never" if then is None else f"{now - then:.1f} s ago"


def render(state: MonitorState, now_wall_s: float, max_ranking: int = 8) -> str:
    """The monitor table as text (no ANSI codes); ``now_wall_s`` gives the ages shown."""
    lines = [f"hems-vibration monitor  {time.strftime('%H:%M:%S', time.localtime(now_wall_s))}"]
    if state.layout is not None:
        subs = ", ".join(f"{s}@{loc}" for s, loc in zip(state.layout.subject_ids, state.layout.locations))
        lines.append(f"active layout {state.layout.layout_id}: {subs}")
    v = state.vi
    if v is None:
        lines.append(f"VI: waiting for {VI_TOPIC}")
    else:
        lines.append(f"VI {v.vi:.6g} (m/s^2)^2  layout {v.layout_id}  cost {v.cost_id}  "
                     f"data t={_stamp_s(v):.3f} s  ({_age(state.vi_wall_s, now_wall_s)}, {state.n_vi} received)")
        for sid, aw, c in zip(v.subject_ids, v.aw, v.cost):
            lines.append(f"    {sid:<12} aw {float(aw):9.4f} m/s^2  cost {float(c):g}")
    lines.append("")
    head = (f"{'subject':<12} {'role':<10} {'location':<9} {'W':<5} {'k':>4} {'exposure s':>10} "
            f"{'aw m/s^2':>9} {'A(8)':>7} {'MTVV':>7} {'VDV':>7} {'CF':>5}  comfort")
    lines.append(head)
    lines.append("-" * len(head))
    if not state.ratings:
        lines.append("(no /hems/subjects/*/rating yet)")
    for sid in sorted(state.ratings):
        r = state.ratings[sid]
        lines.append(f"{r.subject_id:<12} {r.role:<10} {r.location:<9} {r.weighting:<5} {r.k_factor:>4.2g} "
                     f"{r.exposure_s:>10.1f} {r.aw:>9.4f} {r.a8:>7.3f} {r.mtvv:>7.3f} {r.vdv:>7.3f} "
                     f"{r.crest_factor:>5.2f}  {r.comfort}")
    lines.append("")
    if state.diagnostics:
        lines.append("diagnostics:")
        for name in sorted(state.diagnostics):
            s = state.diagnostics[name]
            lines.append(f"  {LEVEL_NAMES.get(s.level, str(s.level)):<5} {name}: {s.message}")
    else:
        lines.append("diagnostics: (none yet)")
    rk = state.ranking
    if rk is not None:
        lines.append("")
        lines.append(f"layout ranking (plant {rk.plant_id}, cost {rk.cost_id}, baseline {rk.baseline_layout_id}, "
                     f"data t={_stamp_s(rk):.3f} s):")
        for i, sc in enumerate(rk.layouts[:max_ranking], 1):
            lines.append(f"  {i:>2}. {sc.layout_id:<8} VI {sc.vi:10.5g}  normalized {sc.vi_normalized:7.4f}")
    return "\n".join(lines)


class Monitor:
    """Subscriptions of the monitor on ``node``; ``state`` is updated from its callbacks."""

    def __init__(self, node: Node, discovery_period_s: float = 0.5) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from hems_vibration_msgs.msg import CabinLayout, LayoutRanking, VibrationIndex

        self.node = node
        self.state = MonitorState()
        self._rating_subs: dict[str, Any] = {}
        node.create_subscription(VibrationIndex, VI_TOPIC, self._on_vi, LIVE)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics, LIVE)
        node.create_subscription(LayoutRanking, RANKING_TOPIC, self._on_ranking, LATCHED)
        node.create_subscription(CabinLayout, LAYOUT_TOPIC, self._on_layout, LATCHED)
        self._discover()
        node.create_timer(discovery_period_s, self._discover)

    def _discover(self) -> None:
        from hems_vibration_msgs.msg import SubjectRating

        for topic, _types in self.node.get_topic_names_and_types():
            if topic not in self._rating_subs and RATING_TOPIC.match(topic):
                self._rating_subs[topic] = self.node.create_subscription(
                    SubjectRating, topic, self._on_rating, LIVE)

    def _on_vi(self, msg: Any) -> None:
        self.state.vi, self.state.vi_wall_s = msg, time.time()
        self.state.n_vi += 1

    def _on_rating(self, msg: Any) -> None:
        self.state.ratings[msg.subject_id] = msg
        self.state.rating_wall_s[msg.subject_id] = time.time()
        self.state.n_ratings += 1

    def _on_diagnostics(self, msg: Any) -> None:
        for s in msg.status:
            st = from_diagnostic_status(s)
            self.state.diagnostics[st.name] = st

    def _on_ranking(self, msg: Any) -> None:
        self.state.ranking = msg

    def _on_layout(self, msg: Any) -> None:
        self.state.layout = msg

    @property
    def rating_topics(self) -> list[str]:
        return sorted(self._rating_subs)
