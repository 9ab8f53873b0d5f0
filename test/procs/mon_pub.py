"""Test process: publish what the monitor shows, every 0.1 s until stopped.

VibrationIndex on /hems/vi (vi = 0.0123457, layout L3), a SubjectRating on
/hems/subjects/pilot1/rating (aw 0.6 -> A(8) WARN), the matching
DiagnosticArray on /diagnostics, and once a LayoutRanking (transient local).
Prints READY when the publishers exist.

``mon_pub.py rating-only SUBJECT ROLE``: only a SubjectRating of that subject (a second
publisher process the monitor test stops on its own).
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration import diagnostics as dg
from hems_vibration_msgs.msg import LayoutRanking, LayoutScore, SubjectRating, VibrationIndex
from diagnostic_msgs.msg import DiagnosticArray

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def rating_only(subject_id: str, role: str) -> int:
    rclpy.init()
    try:
        node = rclpy.create_node(f"mon_pub_{subject_id}")
        pub = node.create_publisher(SubjectRating, f"/hems/subjects/{subject_id}/rating", RELIABLE)
        state = {"t": 0}

        def tick() -> None:
            state["t"] += 1
            r = SubjectRating(subject_id=subject_id, role=role, location="3R", weighting="Wk", k_factor=1.0,
                              exposure_s=float(state["t"]), aw=0.3, running_rms=0.31, mtvv=0.4, vdv=0.5,
                              crest_factor=2.0, a8=0.3, comfort="not uncomfortable")
            r.header.stamp.sec = state["t"]
            pub.publish(r)

        node.create_timer(0.1, tick)
        print("READY", flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


def main() -> int:
    if sys.argv[1:2] == ["rating-only"]:
        return rating_only(sys.argv[2], sys.argv[3])
    rclpy.init()
    try:
        node = rclpy.create_node("mon_pub")
        vi_pub = node.create_publisher(VibrationIndex, "/hems/vi", RELIABLE)
        rating_pub = node.create_publisher(SubjectRating, "/hems/subjects/pilot1/rating", RELIABLE)
        diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        rank_pub = node.create_publisher(LayoutRanking, "/hems/layout_ranking", LATCHED)
        rank_pub.publish(LayoutRanking(plant_id="nominal", cost_id="equal", baseline_layout_id="L1", layouts=[
            LayoutScore(layout_id="L3", vi=0.0100, vi_normalized=0.8),
            LayoutScore(layout_id="L1", vi=0.0125, vi_normalized=1.0)]))
        state = {"t": 0}

        def tick() -> None:
            state["t"] += 1
            t = state["t"]
            vi = VibrationIndex(layout_id="L3", cost_id="equal", vi=0.0123457, subject_ids=["pilot1"])
            vi.header.stamp.sec = t
            vi.aw = [0.6]
            vi.cost = [1.0]
            vi_pub.publish(vi)
            r = SubjectRating(subject_id="pilot1", role="pilot", location="1L", weighting="Wk", k_factor=1.0,
                              exposure_s=float(t), aw=0.6, running_rms=0.61, mtvv=0.7, vdv=1.1,
                              crest_factor=3.2, a8=0.6, comfort="a little uncomfortable; fairly uncomfortable")
            r.header.stamp.sec = t
            rating_pub.publish(r)
            diag_pub.publish(dg.to_diagnostic_array([dg.subject_status_from_rating(r)], t * 10**9))

        node.create_timer(0.1, tick)
        print("READY", flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
