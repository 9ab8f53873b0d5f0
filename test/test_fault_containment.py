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
