"""Test process: record what the graph tells -- VI, ratings, /diagnostics -- and print it as it comes.

argv: out.json subject_ids(comma-separated). Prints READY once its readers are
matched with the rater's writers (then it subscribes the floor topic, which
the source counts before it starts), then one line per VI (``probe vi stamp=<ns>
complete=<0|1> missing=<ids>``) and per new fault report (``probe fault
node=<status name> <rejected entry>``). On SIGINT it takes what is still queued
and writes out.json: vi, ratings per subject, the latest status per name and
every distinct rejection reported.
"""

import json
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from diagnostic_msgs.msg import DiagnosticArray
from hems_vibration.nodes.common import stop_on_signals
from hems_vibration_msgs.msg import SignalBlock, SubjectRating, VibrationIndex


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def main() -> int:
    out, sids = sys.argv[1], sys.argv[2].split(",")
    with stop_on_signals() as stop:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        st = {"vi": [], "ratings": {s: [] for s in sids}, "status": {}, "rejected": {}, "vi_status": []}
        node = rclpy.create_node("fault_probe")
        missing = {"now": ""}

        def on_vi(m):
            st["vi"].append({"stamp": stamp(m.header), "vi": m.vi, "aw": list(m.aw),
                             "missing_subject_ids": list(m.missing_subject_ids)})
            print(f"probe vi stamp={stamp(m.header)} missing={missing['now']}", flush=True)

        def on_rating(s, m):
            st["ratings"][s].append({"stamp": stamp(m.header), "aw": m.aw, "exposure_s": m.exposure_s,
                                     "vdv": m.vdv, "mtvv": m.mtvv, "running_rms": m.running_rms,
                                     "crest_factor": m.crest_factor, "lost_s": m.lost_s,
                                     "settled": m.settled})

        def on_diag(m):
            for s in m.status:
                values = {kv.key: kv.value for kv in s.values}
                st["status"][s.name] = {"level": s.level[0] if isinstance(s.level, bytes) else int(s.level),
                                        "message": s.message, "values": values}
                if s.name == "/rater: vi":
                    if values.get("missing", "") != missing["now"]:
                        print(f"probe vi_status missing={values.get('missing', '')}", flush=True)
                    missing["now"] = values.get("missing", "")
                    st["vi_status"].append(values)
                for k, v in values.items():
                    if k.startswith("rejected.") and v not in st["rejected"].setdefault(s.name, []):
                        st["rejected"][s.name].append(v)
                        print(f"probe fault node={s.name} {v}", flush=True)

        subs = [node.create_subscription(VibrationIndex, "/hems/vi", on_vi, qos),
                node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)]
        subs += [node.create_subscription(SubjectRating, f"/hems/subjects/{s}/rating",
                                          lambda m, s=s: on_rating(s, m), qos) for s in sids]
        try:
            while not stop.is_set() and not all(x.get_publisher_count() > 0 for x in subs[:1] + subs[2:]):
                rclpy.spin_once(node, timeout_sec=0.05)
            # the source waits for its floor readers: reading it only now, nothing the rater says is missed
            subs.append(node.create_subscription(SignalBlock, "/hems/floor_accel", lambda m: None, qos))
            print("READY", flush=True)
            while not stop.is_set():
                rclpy.spin_once(node, timeout_sec=0.1)
            until = time.monotonic() + 0.5  # what is already here
            while time.monotonic() < until:
                rclpy.spin_once(node, timeout_sec=0.05)
            with open(out, "w") as fh:
                json.dump(st, fh)
            print("WRITTEN", flush=True)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
