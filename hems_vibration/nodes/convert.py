"""Conversions between the pipeline's plain values and the ROS messages (no numerics).

``LayoutSpec`` <-> ``CabinLayout``; ``RatingValue`` -> ``SubjectRating``;
``VIValue`` -> ``VibrationIndex``; ``RankingValue`` -> ``LayoutRanking``.
A CabinLayout with ``effective`` true was published by the vehicle node and says
from which data time (stamp) the layout is in effect; any other CabinLayout on
``/hems/active_layout`` is a request to change layout.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hems_vibration.graph_core.layout_spec import LayoutSpec

if TYPE_CHECKING:  # annotations only: a subject node never loads the rater's or the advisor's stages
    from hems_vibration.graph_core.advisor import RankingValue
    from hems_vibration.graph_core.rater_bank import RatingValue, VIValue

NS = 1_000_000_000


def _stamp(header: Any, t_ns: int) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(int(t_ns), NS)


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


def layout_to_msg(layout: LayoutSpec, t_ns: int = 0, effective: bool = False) -> Any:
    from hems_vibration_msgs.msg import CabinLayout

    msg = CabinLayout()
    _stamp(msg.header, t_ns)
    msg.effective = bool(effective)
    msg.layout_id = layout.layout_id
    msg.subject_ids = list(layout.subject_ids)
    msg.roles = list(layout.roles)
    msg.locations = list(layout.locations)
    return msg


def layout_from_msg(msg: Any) -> LayoutSpec:
    """LayoutSpec of a CabinLayout (raises InputError for an inconsistent message)."""
    return LayoutSpec.from_lists(msg.layout_id, list(msg.subject_ids), list(msg.roles), list(msg.locations))


def is_effective(msg: Any) -> bool:
    return bool(msg.effective)


def rating_to_msg(r: RatingValue) -> Any:
    from hems_vibration_msgs.msg import SubjectRating

    m = r.metrics
    msg = SubjectRating()
    _stamp(msg.header, r.stamp_ns)
    msg.subject_id, msg.role, msg.location = r.subject_id, r.role, r.location
    msg.weighting, msg.k_factor = r.weighting, float(r.k_factor)
    msg.exposure_s, msg.aw, msg.running_rms, msg.mtvv = m.exposure_s, m.aw, m.running_rms, m.mtvv
    msg.vdv, msg.crest_factor, msg.a8, msg.comfort = m.vdv, m.crest_factor, r.a8, r.comfort
    msg.lost_s, msg.settled = float(m.lost_s), bool(m.settled)
    return msg


def vi_to_msg(v: VIValue) -> Any:
    from hems_vibration_msgs.msg import VibrationIndex

    msg = VibrationIndex()
    _stamp(msg.header, v.stamp_ns)
    msg.layout_id, msg.cost_id, msg.vi = v.layout_id, v.cost_id, float(v.vi)
    msg.subject_ids = list(v.subject_ids)
    msg.aw = [float(a) for a in v.aw]
    msg.cost = [float(c) for c in v.cost]
    msg.missing_subject_ids = list(v.missing)
    return msg


def ranking_to_msg(r: RankingValue, t_ns: int) -> Any:
    from hems_vibration_msgs.msg import LayoutRanking, LayoutScore

    msg = LayoutRanking()
    _stamp(msg.header, t_ns)
    msg.plant_id, msg.cost_id, msg.baseline_layout_id = r.plant_id, r.cost_id, r.baseline_layout_id
    msg.layouts = [LayoutScore(layout_id=s.layout_id, subject_ids=list(s.subject_ids), locations=list(s.locations),
                               vi=float(s.vi), vi_normalized=float(s.vi_normalized), aw=[float(a) for a in s.aw])
                   for s in r.layouts]
    return msg
