"""``replay`` with the bag read in a second process (``processes=2``) and the advisor in a third (``3``).

The reader process (:class:`~hems_vibration.graph_core.replay.ReadAhead`) runs the same
:func:`hub_blocks` as the one-process replay, and the advisor process
(:class:`~hems_vibration.graph_core.replay.AdvisorAside`) the same :class:`Advisor` on the same
blocks, so every number must be the same, compared with ``==``; an error reading, converting or
ranking must reach the caller as it would in one process (when two fail, the one that comes
first in one process); a child that dies or is abandoned must never hang the replay or outlive it.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.graph_core import replay as rp
from hems_vibration.graph_core.config import config_from_params_file, default_params_file
from hems_vibration.graph_core.sources import StrutToHub

BAGS = Path(__file__).parent.parent / "bags"
STRUTS = BAGS / "synthetic_flight_struts.mcap"
FLOOR = BAGS / "synthetic_flight_floor_accel.mcap"
EXE = Path(sys.executable).with_name("hems-vibration")

pytestmark = pytest.mark.skipif(not rp.ReadAhead.available(), reason="no fork on this platform")


@pytest.fixture(scope="module")
def models() -> pl.Models:
    return pl.load_models("demo")


def cfg_for(bag: Path, block_s: float, source: str = "strut_bag") -> pl.GraphConfig:
    if not bag.exists():
        pytest.skip(f"{bag.name} not in this checkout")
    return replace(config_from_params_file(default_params_file()), block_s=block_s, source=source,
                   bag_path=str(bag))


def assert_same_result(a: rp.ReplayResult, b: rp.ReplayResult) -> None:
    assert a.as_dict() == b.as_dict()
    assert a.ratings == b.ratings and a.vi == b.vi and a.rankings == b.rankings
    assert len(a.floor) == len(b.floor) > 0
    for x, y in zip(a.floor, b.floor):
        assert (x.first_sample_index, x.sequence, x.channels) == (y.first_sample_index, y.sequence, y.channels)
        np.testing.assert_array_equal(x.data, y.data)
    np.testing.assert_array_equal(a.hub_phasors, b.hub_phasors)


@pytest.mark.parametrize("bag,source,block_s", [(STRUTS, "strut_bag", 0.05), (STRUTS, "strut_bag", 1.0),
                                                (FLOOR, "floor_bag", 0.3)])
def test_more_processes_give_the_very_numbers_of_one(models: pl.Models, bag: Path, source: str,
                                                     block_s: float) -> None:
    cfg = cfg_for(bag, block_s, source)
    second = models.candidates[1] if len(models.candidates) > 1 else None
    changes = {7: second} if second is not None else None
    one = pl.replay(None, cfg, models, progress=False, keep_floor=True, layout_changes=changes, processes=1)
    assert len(one.rankings) > 1   # the advisor's output is compared, not only its absence
    for n in (2, 3):
        more = pl.replay(None, cfg, models, progress=False, keep_floor=True, layout_changes=changes, processes=n)
        assert_same_result(more, one)
        assert more.advisor_settled_s == one.advisor_settled_s is not None
        if source == "strut_bag":   # the converter's settling came back from the reader
            assert more.hub_settled_s is not None and more.hub_unsettled_s == one.hub_unsettled_s != ()
    assert not multiprocessing.active_children()


def test_the_advisor_aside_on_the_model_source(models: pl.Models) -> None:
    # no bag to read aside: only the advisor moves
    cfg = replace(config_from_params_file(default_params_file()), block_s=0.2, duration_s=12.0, source="model",
                  rpm_variation=0.01)
    one = pl.replay(None, cfg, models, progress=False, keep_floor=True, processes=1)
    three = pl.replay(None, cfg, models, progress=False, keep_floor=True, processes=3)
    assert one.rankings
    assert_same_result(three, one)
    assert not multiprocessing.active_children()


def _fail_at_block(k: int, exc: BaseException):
    call = StrutToHub.__call__

    def patched(self: StrutToHub, block: pl.Block) -> pl.Block:
        if block.sequence == k:
            raise exc
        return call(self, block)
    return patched


def test_an_error_in_the_reader_reaches_the_caller_after_the_blocks_before_it(
        models: pl.Models, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = cfg_for(STRUTS, 0.05)
    # patched before the fork: the reader process inherits it
    monkeypatch.setattr(StrutToHub, "__call__", _fail_at_block(150, InputError("bag.mcap: block 150: bad")))
    seen: dict[int, list[int]] = {}
    orig = rp.Pipeline.floor_block
    for n in (1, 2, 3):
        got: list[int] = []

        def floor_block(self: rp.Pipeline, src: pl.Block, got: list[int] = got) -> pl.Block:
            got.append(src.sequence)
            return orig(self, src)
        monkeypatch.setattr(rp.Pipeline, "floor_block", floor_block)
        with pytest.raises(InputError, match=r"^bag.mcap: block 150: bad$"):
            pl.replay(None, cfg, models, progress=False, processes=n)
        seen[n] = got
    assert seen[3] == seen[2] == seen[1] == list(range(150))
    assert not multiprocessing.active_children()


def _advisor_fails_at_block(k: int, exc: BaseException):
    add = rp.Advisor.add

    def patched(self: rp.Advisor, block: pl.Block, layout: pl.LayoutSpec) -> list:
        if block.sequence == k:
            raise exc
        return add(self, block, layout)
    return patched


def _floor_fails_at_block(k: int, exc: BaseException):
    orig = rp.Pipeline.floor_block

    def patched(self: rp.Pipeline, src: pl.Block) -> pl.Block:
        if src.sequence == k:
            raise exc
        return orig(self, src)
    return patched


def test_an_error_in_the_advisor_process_reaches_the_caller(models: pl.Models,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    # patched before the fork: the advisor process inherits it
    monkeypatch.setattr(rp.Advisor, "add", _advisor_fails_at_block(120, InputError("advisor: block 120: bad")))
    for n in (1, 3):
        with pytest.raises(InputError, match=r"^advisor: block 120: bad$"):
            pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=n)
        assert not multiprocessing.active_children()


@pytest.mark.parametrize("advisor_at,chain_at,first", [(100, 150, "advisor"), (150, 100, "chain"),
                                                       (100, 100, "chain")])
def test_when_both_fail_the_error_of_one_process_is_raised(models: pl.Models, monkeypatch: pytest.MonkeyPatch,
                                                           advisor_at: int, chain_at: int, first: str) -> None:
    # in one process a block's floor comes before its ranking: at the same block the chain's error wins
    monkeypatch.setattr(rp.Advisor, "add", _advisor_fails_at_block(advisor_at, InputError("advisor failed")))
    monkeypatch.setattr(rp.Pipeline, "floor_block", _floor_fails_at_block(chain_at, InputError("chain failed")))
    for n in (1, 3):
        with pytest.raises(InputError, match=f"^{first} failed$"):
            pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=n)
        assert not multiprocessing.active_children()


def test_an_advisor_process_that_dies_is_reported_with_its_exit_code(models: pl.Models,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    add = rp.Advisor.add

    def dies(self: rp.Advisor, block: pl.Block, layout: pl.LayoutSpec) -> list:
        if block.sequence == 200:
            os._exit(9)
        return add(self, block, layout)
    monkeypatch.setattr(rp.Advisor, "add", dies)
    with pytest.raises(RuntimeError, match=r"advisor process ended without a result \(exit code 9\)"):
        pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=3)
    assert not multiprocessing.active_children()


def test_an_exception_that_does_not_pickle_arrives_as_its_text(models: pl.Models,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    class Local(Exception):   # a local class: pickle cannot find it by name
        pass
    monkeypatch.setattr(StrutToHub, "__call__", _fail_at_block(3, Local("the strut table is odd")))
    with pytest.raises(RuntimeError, match="Local: the strut table is odd"):
        pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=2)
    assert not multiprocessing.active_children()


def test_a_reader_that_dies_is_reported_with_its_exit_code(models: pl.Models,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    call = StrutToHub.__call__

    def dies(self: StrutToHub, block: pl.Block) -> pl.Block:
        if block.sequence == 200:
            os._exit(7)
        return call(self, block)
    monkeypatch.setattr(StrutToHub, "__call__", dies)
    with pytest.raises(RuntimeError, match=r"bag reader process ended without a result \(exit code 7\)"):
        pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=2)
    assert not multiprocessing.active_children()


def test_a_replay_that_fails_downstream_ends_its_reader(models: pl.Models, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(self: rp.Pipeline, src: pl.Block) -> pl.Block:
        if src.sequence == 2:
            raise InputError("downstream")
        return orig(self, src)
    orig = rp.Pipeline.floor_block
    monkeypatch.setattr(rp.Pipeline, "floor_block", boom)
    for n in (2, 3):
        with pytest.raises(InputError, match="downstream"):
            pl.replay(None, cfg_for(STRUTS, 0.05), models, progress=False, processes=n)
        assert not multiprocessing.active_children()   # not left blocked on a full pipe


def test_processes_must_be_one_two_or_three(models: pl.Models) -> None:
    with pytest.raises(InputError, match=r"processes = 4: 1, 2 or 3"):
        pl.replay(None, cfg_for(STRUTS, 1.0), models, progress=False, processes=4)


def test_the_command_gives_the_same_json_with_one_two_or_three_processes(tmp_path: Path) -> None:
    if not STRUTS.exists():
        pytest.skip("shipped strut bag not in this checkout")
    docs = {}
    for n in ("1", "2", "3"):
        out = tmp_path / f"p{n}.json"
        r = subprocess.run([str(EXE), "replay", str(STRUTS), "--no-progress", "--processes", n, "--json", str(out)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        docs[n] = (json.loads(out.read_text()), r.stdout)
    assert docs["1"] == docs["2"] == docs["3"]
    r = subprocess.run([str(EXE), "replay", str(STRUTS), "--processes", "4"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "--processes" in r.stderr


@pytest.mark.parametrize("duplex", [False, True])   # the reader's pipe, the advisor's socket pair
def test_a_child_sends_batches_without_waiting_for_the_receiver(models: pl.Models, duplex: bool) -> None:
    """Four batches of the strut source's hub blocks (140 kB each) go into the pipe with nobody
    reading (a default 64 kB pipe takes half of one, a default socket pair one: the sender then
    stood still until the receiver had taken it)."""
    if Path("/proc/sys/fs/pipe-max-size").is_file() and \
            int(Path("/proc/sys/fs/pipe-max-size").read_text()) < rp.PIPE_BUFFER_BYTES:
        pytest.skip("pipe-max-size below PIPE_BUFFER_BYTES here")
    blocks, _state = rp.hub_blocks(cfg_for(STRUTS, 0.05), models, models.candidates[0])
    batch, n = [], 0
    for b in blocks:
        batch.append(b)
        n += b.samples
        if n >= rp.READ_AHEAD_SAMPLES:
            break
    blocks.close()
    receiver, sender = multiprocessing.get_context("fork").Pipe(duplex=duplex)
    try:
        rp._widen(sender)
        rp._widen(receiver)
        os.set_blocking(sender.fileno(), False)
        for _ in range(4):
            sender.send(("blocks", batch))   # BlockingIOError when the buffer is full
    finally:
        receiver.close()
        sender.close()
