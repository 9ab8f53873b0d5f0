"""Fault containment: bad blocks dropped and reported, dead subjects rated around, lost data from sample 0.

Core (no DDS): the block gate's rules, the rater bank's lost-data count from
sample 0 and its absent subjects. Multi-process (real nodes, ``ros_procs``): a
fault matrix on the live graph -- malformed, non-finite, out-of-order and
duplicate floor blocks; a rogue second publisher; a subject killed and
restarted -- each asserting what /diagnostics reports and that the numbers of
what was not hit equal an offline run of the same data.
"""

from __future__ import annotations

import json
import math
import signal
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402
from hems_vibration.block_gate import Admitted, BlockGate, Rejection  # noqa: E402
from hems_vibration.signal_block import Block, split_record, to_msg  # noqa: E402

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent
FS = 1000.0
SUBJECTS = ("pilot1", "crew1", "patient")
FINAL = r"hems_vibration rater final (\{.*\})"


# ---------------------------------------------------------------- core: the gate
def _stream(n: int = 6, samples: int = 100, start_ns: int = 0, channels: tuple[str, ...] = ("1L.z", "2L.z")):
    data = np.random.default_rng(1).standard_normal((n * samples, len(channels)))
    return split_record(data, channels, ("m/s^2",) * len(channels), FS, samples, stream_start_ns=start_ns)


def _rule(res: Admitted | Rejection) -> str:
    return "admitted" if isinstance(res, Admitted) else res.rule


def test_gate_admits_one_stream_in_order_and_names_each_broken_rule() -> None:
    blocks = _stream()
    gate = BlockGate("/hems/floor_accel", "pilot1")
    bad_shape = to_msg(blocks[1])
    bad_shape.samples = 99
    bad_rate = to_msg(blocks[1])
    bad_rate.sample_rate = 0.0
    nan = to_msg(blocks[1])
    nan.data[7] = float("nan")
    inf = to_msg(blocks[1])
    inf.data[0] = float("-inf")
    foreign = to_msg(_stream(start_ns=1_700_000_000 * 10 ** 9)[1])
    seq = [(to_msg(blocks[0]), "admitted"), (bad_shape, "data-shape"), (bad_rate, "sample-rate"),
           (nan, "non-finite"), (inf, "non-finite"), (foreign, "foreign-stream"),
           (to_msg(blocks[2]), "admitted"),   # block 1 never admitted: a gap downstream
           (to_msg(blocks[1]), "out-of-order"), (to_msg(blocks[2]), "duplicate"),
           (to_msg(blocks[3]), "admitted"), (to_msg(blocks[5]), "admitted"),
           (to_msg(blocks[4]), "after-end"), (to_msg(blocks[5]), "after-end")]
    got = [_rule(gate.admit(m, wall_s=float(i))) for i, (m, _) in enumerate(seq)]
    assert got == [r for _, r in seq]
    assert gate.admitted == 4 and gate.ended and gate.next_index == 600
    rej = BlockGate("/t", "crew1").admit(nan, 0.0)
    assert isinstance(rej, Rejection) and (rej.topic, rej.sequence, rej.subject) == ("/t", 1, "crew1")
    assert "sample 3 of channel '2L.z' is nan" in rej.detail  # flat index 7 = sample 3, channel 1


def test_gate_new_stream_only_after_the_end_or_silence() -> None:
    a, b = _stream(n=2), _stream(n=2, start_ns=5 * 10 ** 9)
    gate = BlockGate("/f", new_stream_after_s=5.0)
    assert _rule(gate.admit(to_msg(a[0]), 0.0)) == "admitted"
    assert _rule(gate.admit(to_msg(b[0]), 4.0)) == "foreign-stream"   # the followed stream is alive
    res = gate.admit(to_msg(b[0]), 10.0)                                # ... silent for 10 s > 5 s
    assert isinstance(res, Admitted) and res.new_stream
    assert not gate.admit(to_msg(b[1]), 10.1).new_stream
    # after an end, the next stream starts at once; a gate that never changes stream refuses it
    assert gate.admit(to_msg(a[0]), 10.2).new_stream
    # silence never hands over with new_stream_after_s = inf; an end does
    only = BlockGate("/f", new_stream_after_s=math.inf)
    only.admit(to_msg(a[0]), 0.0)
    assert _rule(only.admit(to_msg(b[0]), 1e9)) == "foreign-stream"
    only.admit(to_msg(a[1]), 1e9)  # end_of_stream
    assert _rule(only.admit(to_msg(a[1]), 1e9)) == "after-end"
    assert _rule(only.admit(to_msg(b[0]), 1e9)) == "admitted"


class _FakeNode:
    """What GraphNodeMixin needs of an rclpy node, recorded (no DDS)."""

    def __init__(self, policy: str) -> None:
        self.p = {"bad_block_policy": policy}
        self.published: list = []
        self.timers: list = []
        self.logged: list[str] = []
        self.subscriptions = []

    def get_name(self) -> str:
        return "subject_pilot1"

    def get_fully_qualified_name(self) -> str:
        return "/subject_pilot1"

    def resolve_topic_name(self, topic: str) -> str:
        return topic if topic.startswith("/") else "/" + topic

    def get_logger(self):
        node = self

        class Log:
            def warning(self, m):
                node.logged.append(m)

            error = info = warning
        return Log()

    def create_publisher(self, *_a):
        node = self

        class Pub:
            def publish(self, m):
                node.published.append(m)
        return Pub()

    def create_timer(self, period, cb, **_kw):
        self.timers.append((period, cb))
        return object()


def test_node_mixin_drops_reports_or_fails_by_policy(capsys: pytest.CaptureFixture[str]) -> None:
    from hems_vibration.diagnostics import from_diagnostic_status
    from hems_vibration.nodes.common import GraphNodeMixin

    class Node(GraphNodeMixin, _FakeNode):
        pass

    good, nan = to_msg(_stream()[0]), to_msg(_stream()[1])
    nan.data[0] = float("nan")
    drop = Node("drop")
    assert drop.block_or_fail(good, "/hems/floor_accel", "pilot1") == _stream()[0]
    assert drop.block_or_fail(nan, "/hems/floor_accel", "pilot1") is None
    assert not drop.finished and drop.exit_code == 0
    (st,) = [from_diagnostic_status(x) for x in drop.published[-1].status]
    assert st.name == "/subject_pilot1: faults" and st.value("dropped.non-finite") == "1"
    assert st.value("rejected.0").startswith("topic=/hems/floor_accel sequence=1 rule=non-finite subject=pilot1")
    assert len(drop.timers) == 1  # republished every second
    assert ("hems_vibration subject_pilot1 dropped topic=/hems/floor_accel sequence=1 rule=non-finite "
            "subject=pilot1") in capsys.readouterr().out
    fail = Node("fail")
    fail.block_or_fail(good, "/hems/floor_accel")
    assert fail.block_or_fail(nan, "/hems/floor_accel") is None
    assert fail.finished and fail.exit_code == 2 and "bad_block_policy: fail" in capsys.readouterr().err
    assert fail.block_or_fail(to_msg(_stream()[2]), "/hems/floor_accel") is None  # a failed node takes nothing


# ---------------------------------------------------------------- core: lost data and absent subjects
@pytest.fixture(scope="module")
def models() -> pl.Models:
    return gm.models()


def _sine(amp: float, seconds: float, block: int, f0: float = 20.0) -> list[Block]:
    t = np.arange(int(seconds * FS)) / FS
    return split_record((amp * np.sin(2 * np.pi * f0 * t))[:, None], ("seat.z:acc",), ("m/s^2",), FS, block)


def test_missing_leading_block_is_lost_time(models: pl.Models) -> None:
    lay = pl.LayoutSpec.from_lists("one", ["pilot1"], ["pilot"], ["1L"])
    blocks = _sine(1.0, 5.0, 250)
    bank = pl.RaterBank(models, lay, {"pilot": 1.0})
    vis = []
    for b in blocks[1:]:  # the first 0.25 s never arrived
        bank.feed("pilot1", b)
        vis += bank.pop_vi()
    (r,) = bank.final_ratings()
    assert r.metrics.lost_s == 0.25 and math.isclose(r.metrics.exposure_s, 4.75)
    assert [v.stamp_ns for v in vis] == [k * 10 ** 9 for k in range(1, 6)]  # the first second still completes
    # independent reference: the same samples rated by themselves (a rater knows nothing of indices)
    ref = pl.make_rater("Wk", 1.0, FS)
    ref.update(np.concatenate([b.data[:, 0] for b in blocks[1:]]))
    assert math.isclose(r.metrics.aw, ref.result("a").aw, rel_tol=1e-12)
    # a leading gap of a whole second and more (a recording that joined late): counted the same way
    bank2 = pl.RaterBank(models, lay, {"pilot": 1.0})
    for b in blocks[6:]:
        bank2.feed("pilot1", b)
    assert bank2.final_ratings()[0].metrics.lost_s == 1.5


def test_replay_counts_a_missing_leading_block(tmp_path: Path) -> None:
    # a floor bag without its first block: the offline twin reports it as lost for every subject
    models = gm.small_models()
    cfg = pl.GraphConfig(models="x", duration_s=2.0, block_s=0.25)
    floor = pl.replay(None, cfg, models=models, progress=False, keep_floor=True).floor
    bag = tmp_path / "no_first"
    bagio.write_blocks(bag, "/hems/floor_accel", floor[1:])
    res = pl.replay(None, replace(cfg, source="floor_bag", bag_path=str(bag)), models=models,
                    progress=False).as_dict()
    for r in res["ratings"]:
        assert r["lost_s"] == 0.25 and math.isclose(r["exposure_s"], 1.75), r


def test_subject_node_named_from_its_subject_id_argument() -> None:
    from hems_vibration.nodes.subject import node_name_from_args as name

    assert name(["subject_node", "--ros-args", "--params-file", "p.yaml", "-p", "subject_id:=pilot1"]) \
        == "subject_pilot1"
    assert name(["x", "--ros-args", "-p", "subject_id:=a", "-r", "__node:=n", "--param", "subject_id:=crew-2"]) \
        == "subject_crew_2"  # the last one, made a valid node name
    assert name(["x"]) == name(["x", "-p", "subject_id:=a"]) == "subject"  # no --ros-args: not a parameter


def test_layout_change_starts_new_subjects_where_it_took_effect(models: pl.Models) -> None:
    lay1 = pl.LayoutSpec.from_lists("a", ["pilot1"], ["pilot"], ["1L"])
    lay2 = pl.LayoutSpec.from_lists("b", ["pilot1", "crew1"], ["pilot", "crew"], ["1L", "2L"])
    blocks = _sine(1.0, 4.0, 500)
    for start_ns in (None, 2 * 10 ** 9):  # inferred from the stream's position, or the layout's stamp
        bank = pl.RaterBank(models, lay1, {})
        for b in blocks[:4]:
            bank.feed("pilot1", b)
        bank.set_layout(lay2, start_ns=start_ns)
        for b in blocks[4:]:
            bank.feed("pilot1", b)
            bank.feed("crew1", b)
        r = {x.subject_id: x for x in bank.final_ratings()}
        assert r["crew1"].metrics.lost_s == 0 and math.isclose(r["crew1"].metrics.exposure_s, 2.0)
        assert r["pilot1"].metrics.lost_s == 0 and math.isclose(r["pilot1"].metrics.exposure_s, 4.0)


def test_absent_subject_rated_around_then_resumed(models: pl.Models) -> None:
    lay = pl.LayoutSpec.from_lists("two", ["pilot1", "crew1"], ["pilot", "crew"], ["1L", "2L"])
    a1, a2 = _sine(1.0, 6.0, 500), _sine(0.5, 6.0, 500, f0=8.0)
    bank = pl.RaterBank(models, lay, {"pilot": 1.0, "crew": 1.0})
    solo = pl.RaterBank(models, pl.LayoutSpec.from_lists("p", ["pilot1"], ["pilot"], ["1L"]), {"pilot": 1.0})
    vis = []
    for k, (b1, b2) in enumerate(zip(a1, a2)):
        if 3 <= k <= 6:  # crew1 silent for blocks 3..6 (2 s): the caller declares it absent
            bank.absent("crew1", b1)
            assert set(bank.missing()) == {"crew1"} and bank.missing()["crew1"] == 1.5
        else:
            assert not bank.late("crew1", b2)
            bank.feed("crew1", b2)
            assert not bank.missing()
        r1 = bank.feed("pilot1", b1)
        assert r1 == solo.feed("pilot1", b1)  # pilot1 unaffected, exactly
        vis += bank.pop_vi()
    assert bank.late("crew1", a2[5]) and not bank.late("crew1", replace(a2[-1], first_sample_index=6000))
    # second 1 ends in the silence (1.5..3.5 s), so does second 2; second 3 ends with crew1 back
    assert [v.missing for v in vis] == [(), ("crew1",), ("crew1",), (), (), ()]
    assert all(v.complete == (not v.missing) for v in vis)
    r = {x.subject_id: x for x in bank.final_ratings()}
    assert r["crew1"].metrics.lost_s == 2.0 and math.isclose(r["crew1"].metrics.exposure_s, 4.0)
    # crew1's a_w is that of the samples it delivered, joined end to end
    ref = pl.make_rater("Wk", 1.0, FS)
    for k, b in enumerate(a2):
        if not 3 <= k <= 6:
            ref.update(b.data[:, 0])
    assert math.isclose(r["crew1"].metrics.aw, ref.result("a").aw, rel_tol=1e-12)
    # a subject dead to the end ends with the others' end of stream, still named missing
    bank = pl.RaterBank(models, lay, {})
    for b1, b2 in zip(a1, a2):
        bank.feed("pilot1", b1)
        if b1.sequence < 4:
            bank.feed("crew1", b2)
        else:
            bank.absent("crew1", b1)
    assert bank.ended and bank.final_vi().missing == ("crew1",)


# ---------------------------------------------------------------- multi-process: the fault matrix
def write_params(tmp: Path, n_floor: int, vehicle: dict | None = None, rater: dict | None = None,
                 **graph) -> Path:
    """Graph parameters; the vehicle waits for ``n_floor`` floor readers (and no advisor: no hub reader)."""
    graph = {"block_s": 0.2, **graph}
    lines = ["/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
             "    advisor_window_s: 1.0"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in graph.items()]
    lines += ["vehicle:", "  ros__parameters:", f"    min_floor_subscribers: {n_floor}",
              "    min_hub_subscribers: 0"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in (vehicle or {}).items()]
    if rater:
        lines += ["rater:", "  ros__parameters:"] + [f"    {k}: {json.dumps(v)}" for k, v in rater.items()]
    p = tmp / "params.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def start_nodes(ros_procs, params: Path, out: Path, *, subjects=SUBJECTS, advisor=False, extra=()) -> dict:
    """The fault probe, subject nodes (named by their -p subject_id, no remap), the rater, the advisor."""
    ros_args = ["--ros-args", "--params-file", str(params), *extra]
    procs = {"probe": ros_procs.python("probe", HERE / "procs" / "fault_probe.py", str(out), ",".join(subjects))}
    for s in subjects:
        procs[s] = ros_procs.start(s, [str(BIN / "subject_node"), *ros_args, "-p", f"subject_id:={s}"])
    procs["rater"] = ros_procs.start("rater", [str(BIN / "rater_node"), *ros_args])
    if advisor:
        procs["advisor"] = ros_procs.start("advisor", [str(BIN / "layout_advisor_node"), *ros_args])
    for name, p in procs.items():
        if name != "probe":  # the probe is ready once the rater has its layout, from the source
            p.wait_for({"advisor": "layout_advisor ready", "rater": "rater ready"}.get(
                name, f"subject {name} ready"), 90)
    return procs


def finish(procs: dict, out: Path) -> tuple[dict, dict]:
    """The rater's final JSON (it exits 0) and the probe's record."""
    final = json.loads(procs["rater"].wait_for(FINAL, 90).group(1))
    assert procs["rater"].wait(30) == 0
    procs["probe"].stop()
    return final, json.loads(out.read_text())


def replay_ref(bag: Path | None, params: Path) -> dict:
    cfg = pl.config_from_params_file(params)
    if bag is not None:
        cfg = replace(cfg, source="floor_bag", bag_path=str(bag))
    return pl.replay(None, cfg, models=gm.small_models(), progress=False).as_dict()


def assert_same(final: dict, ref: dict, rtol: float = 1e-9) -> None:
    assert math.isclose(final["vi"], ref["vi"], rel_tol=rtol)
    for a, b in zip(final["ratings"], ref["ratings"], strict=True):
        assert a["subject_id"] == b["subject_id"]
        assert (a["a8"] is None) == (b["a8"] is None)  # None: not a person, no A(8)
        for k in ("aw", "vdv", "mtvv", "exposure_s", "a8", "lost_s", "crest_factor"):
            assert b[k] is None or math.isclose(a[k], b[k], rel_tol=rtol, abs_tol=1e-15), (a["subject_id"], k, a[k], b[k])


def rejections(rec: dict, status: str) -> set[tuple[int, str, str, str]]:
    """(sequence, rule, topic, subject) of every rejection the status ``status`` reported."""
    out = set()
    for entry in rec["rejected"].get(status, []):
        kv = dict(part.split("=", 1) for part in entry.split(" detail=")[0].split())
        out.add((int(kv["sequence"]), kv["rule"], kv["topic"], kv["subject"]))
    return out


def test_bad_floor_blocks_dropped_reported_and_rated_as_gaps(ros_procs, tmp_path: Path) -> None:
    # 4 s of floor data in 0.2 s blocks; the injector publishes them with faults, in this order
    models = gm.small_models()
    cfg = pl.GraphConfig(models="x", duration_s=4.0, block_s=0.2)
    floor = [replace(b, stream_start_ns=1_600_000_000 * 10 ** 9)
             for b in pl.replay(None, cfg, models=models, progress=False, keep_floor=True).floor]
    bag = tmp_path / "floor"
    bagio.write_blocks(bag, "/hems/floor_accel", floor)
    faults = {3: ("shape", "data-shape"), 5: ("nan", "non-finite"), 10: ("rate0", "sample-rate")}
    plan = [[k, faults.get(k, ("", ""))[0]] for k in range(7)] + [[8, ""], [7, ""], [8, ""]] \
        + [[k, faults.get(k, ("", ""))[0]] for k in range(9, len(floor))]
    expected = {(k, rule) for k, (_f, rule) in faults.items()} | {(7, "out-of-order"), (8, "duplicate")}
    lost = {3, 5, 7, 10}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    (tmp_path / "layout.json").write_text(json.dumps({
        "layout_id": gm.SMALL[0].layout_id, "subject_ids": list(gm.SMALL[0].subject_ids),
        "roles": list(gm.SMALL[0].roles), "locations": list(gm.SMALL[0].locations)}))
    # the reference: the same stream without the blocks that were dropped, replayed offline
    ref_bag = tmp_path / "floor_ref"
    bagio.write_blocks(ref_bag, "/hems/floor_accel", [b for b in floor if b.sequence not in lost])
    params = write_params(tmp_path, 5, source="floor_bag", bag_path=str(bag))
    ref = replay_ref(ref_bag, params)
    assert [r["lost_s"] for r in ref["ratings"]] == pytest.approx([0.8] * 3)

    procs = start_nodes(ros_procs, params, tmp_path / "probe.json", advisor=True)
    inj = ros_procs.python("inject", HERE / "procs" / "floor_inject.py", str(bag), str(tmp_path / "layout.json"),
                           str(tmp_path / "plan.json"), "rater," + ",".join(SUBJECTS), "5", ready="READY",
                           timeout=90)
    procs["probe"].wait_for("READY", 90)
    inj.wait_for("DONE", 90)
    final, rec = finish(procs, tmp_path / "probe.json")
    # every node kept running and rated the rest exactly as the offline twin rates the stream without them
    assert_same(final, ref)
    assert [v["stamp"] // 10 ** 9 - 1_600_000_000 for v in rec["vi"]][:4] == [1, 2, 3, 4]
    for s in SUBJECTS:
        assert procs[s].popen.poll() is None, procs[s].output()  # still running
        # reported on /diagnostics by the subject node, named subject_<id> from its -p subject_id
        assert rejections(rec, f"/subject_{s}: faults") == {
            (k, rule, "/hems/floor_accel", s) for k, rule in expected}
        st = rec["status"][f"/subject_{s}: faults"]
        assert st["values"]["dropped"] == "5" and st["level"] == 1
        assert rec["status"][f"/rater: subject {s}"]["values"]["lost_s"] == "0.8"
        # and nothing a subject published was bad: the rater dropped nothing
    assert "/rater: faults" not in rec["status"]
    # the advisor (floor_bag mode: it reads the floor too) dropped the same blocks, through the same gate
    assert procs["advisor"].popen.poll() in (None, 0), procs["advisor"].output()
    assert {(k, r) for k, r, _t, _s in rejections(rec, "/layout_advisor: faults")} == expected


def offline_ratings(params: Path, until_ns: int) -> dict[str, dict[int, pl.RatingValue]]:
    """Every subject's rating after every block, from the offline chain, up to data time ``until_ns``."""
    cfg = pl.config_from_params_file(params)
    models = gm.small_models()
    pipe = pl.Pipeline(cfg, models)
    out: dict[str, dict[int, pl.RatingValue]] = {s: {} for s in SUBJECTS}
    for src in pl.hub_blocks(cfg, models, pipe.layout)[0]:
        floor = pipe.floor_block(src)
        for sid, f in pipe.filters.items():
            r = pipe.bank.feed(sid, f.step(floor)[0])
            out[sid][r.stamp_ns] = r
        if floor.end_ns > until_ns:
            return out
    return out


def test_rogue_publisher_and_a_subject_killed_and_restarted(ros_procs, tmp_path: Path) -> None:
    # One graph run, two faults (start-up is the slow part of these tests): a rogue second publisher
    # on the floor topic, then a subject killed and restarted. Realtime pacing (the stream goes on
    # whoever is dead), 2x real time; stopped once crew1 is back.
    params = write_params(tmp_path, 5, vehicle={"pacing": "realtime", "rate_factor": 2.0},
                          rater={"stale_s": 1.0}, source="model", duration_s=600.0)
    procs = start_nodes(ros_procs, params, tmp_path / "probe.json")
    ros_args = ["--ros-args", "--params-file", str(params), "-p", "subject_id:=crew1"]
    # its writer's readers: the 3 subjects, the vehicle's end-of-stream watch and its own
    rogue = ros_procs.python("rogue", HERE / "procs" / "rogue_pub.py", "3", "2", str(len(SUBJECTS) + 2),
                             ready="READY", timeout=90)
    vehicle = ros_procs.start("vehicle", [str(BIN / "vehicle_node"), "--ros-args", "--params-file", str(params)])
    probe, rater = procs["probe"], procs["rater"]
    probe.wait_for("READY", 90)
    rogue.wait_for("SENT", 90)
    for s in ("pilot1", "patient"):
        for k in (0, 1):
            probe.wait_for(rf"probe fault node=/subject_{s}: faults topic=/hems/floor_accel sequence={k} "
                           rf"rule=duplicate subject={s}", 30)
    probe.wait_for(r"probe vi stamp=(?:[2-9]\d{9}|\d{11,}) missing=$", 90)  # 2 s of data, complete
    procs["crew1"].stop(sig=signal.SIGKILL)
    rater.wait_for(r"rater missing subject=crew1 ", 60)
    probe.wait_for(r"probe vi_status missing=crew1$", 30)
    probe.wait_for(r"probe vi stamp=\d+ missing=crew1$", 30)  # the VI goes on without crew1
    crew = ros_procs.start("crew1_again", [str(BIN / "subject_node"), *ros_args])
    crew.wait_for("subject crew1 ready", 90)
    back = rater.wait_for(r"rater resumed subject=crew1 block=(\d+) lost_s=(\S+)", 90)
    probe.wait_for(r"probe vi_status missing=$", 30)
    n_vi = len([ln for ln in probe.lines if ln.startswith("probe vi stamp=")])
    probe.wait_for(r"probe vi stamp=\d+ missing=$", 30)  # complete again ...
    while len([ln for ln in probe.lines if ln.startswith("probe vi stamp=")]) < n_vi + 2:
        probe.wait_for(r"probe vi stamp=", 30)  # ... and it stays so
    vehicle.stop()
    rater.stop()
    probe.stop()
    rec = json.loads((tmp_path / "probe.json").read_text())
    # crew1's outage is lost time for crew1 alone, a whole number of blocks
    lost_s = float(back.group(2))
    assert lost_s > 0 and math.isclose(lost_s / 0.2, round(lost_s / 0.2), abs_tol=1e-9)
    st = rec["status"]["/rater: subject crew1"]["values"]
    assert float(st["lost_s"]) == pytest.approx(lost_s)
    # pilot1 and patient: every rating, through the outage, equals the offline chain's at that data time
    last = max(r["stamp"] for s in ("pilot1", "patient") for r in rec["ratings"][s])
    off = offline_ratings(params, last)
    for s in ("pilot1", "patient"):
        live = rec["ratings"][s]
        stamps = [r["stamp"] for r in live]
        assert stamps == [stamps[0] + k * 200_000_000 for k in range(len(stamps))]  # none skipped
        assert len(live) > 20
        for r in live:
            m = off[s][r["stamp"]].metrics
            for k, v in (("aw", m.aw), ("vdv", m.vdv), ("mtvv", m.mtvv), ("exposure_s", m.exposure_s),
                         ("running_rms", m.running_rms), ("crest_factor", m.crest_factor),
                         ("lost_s", m.lost_s), ("settled", m.settled)):
                assert math.isclose(r[k], v, rel_tol=1e-9, abs_tol=1e-15), (s, r["stamp"], k, r[k], v)
        assert rec["status"][f"/rater: subject {s}"]["values"]["lost_s"] == "0"
    # the VI named crew1 as missing while it was, and holds every subject after
    missing = [v["missing"] for v in rec["vi_status"]]
    assert "crew1" in missing and missing[-1] == ""
    # ... and so did the VibrationIndex messages themselves: rated around crew1, then complete
    in_msg = [tuple(v["missing_subject_ids"]) for v in rec["vi"]]
    assert ("crew1",) in in_msg and in_msg[-1] == () and set(in_msg) <= {(), ("crew1",)}
    # crew1's outage is lost time in its own rating messages
    assert rec["ratings"]["crew1"][-1]["lost_s"] > 1.0
    # the rogue's blocks: reported by each subject, never in a filter (the numbers above are exact)
    for s in ("pilot1", "patient"):
        got = rejections(rec, f"/subject_{s}: faults")
        # 3 blocks of another stream; 2 claiming the real one's blocks 0 and 1 (same sequence and first sample)
        assert sorted((k, rule) for k, rule, _t, _s in got) == [
            (0, "duplicate"), (0, "foreign-stream"), (1, "duplicate"), (1, "foreign-stream"),
            (2, "foreign-stream")]
        assert {t for _k, _r, t, _s in got} == {"/hems/floor_accel"} and {x for *_, x in got} == {s}
        assert procs[s].popen.poll() is None
    # the rater drops only what crew1's new process sent for a span it had already declared lost
    assert {(r, sub) for _k, r, _t, sub in rejections(rec, "/rater: faults")} <= {("late", "crew1")}


@pytest.mark.parametrize("outcome", ["raises", "exit 2", "exit 0"])
def test_standalone_advisor_marks_its_log_incomplete_when_the_run_fails(monkeypatch, outcome: str) -> None:
    # the layout_advisor executable hosts the MCAP log: a run that fails (unexpected error or a
    # non-zero exit) must leave it marked .incomplete; a clean end or SIGINT (exit 0) keeps it
    from hems_vibration.nodes import common, layout_advisor

    marked: list[str] = []

    class FakeLogger:
        def mark_incomplete(self) -> list[Path]:
            marked.append(outcome)
            return [Path("log.incomplete")]

    class FakeNode:
        logger = FakeLogger()

    def fake_run_nodes(make, args=None, epilogue=None, **kw):
        # as common.run_nodes: the epilogue gets the nodes' exit code, unless an exception propagates
        make()
        if outcome == "raises":
            raise RuntimeError("boom")
        code = 2 if outcome == "exit 2" else 0
        return epilogue(code) if epilogue is not None else code

    monkeypatch.setattr(layout_advisor, "LayoutAdvisorNode", FakeNode)
    monkeypatch.setattr(common, "run_nodes", fake_run_nodes)
    if outcome == "raises":
        with pytest.raises(RuntimeError):
            layout_advisor.main([])
    else:
        assert layout_advisor.main([]) == (2 if outcome == "exit 2" else 0)
    assert marked == ([] if outcome == "exit 0" else [outcome])
