"""Every number of the graph's offline twin depends only on the samples, not on the blocks.

One stream per source (model loads with speed wander and noise, the first seconds of
the shipped strut bag, the floor of the test models under the model loads, as a floor
bag records it), cut into blocks of 0.01, 0.05, 0.25, 1 and 2 s
and into an irregular mix (1-sample blocks included), run through
:class:`hems_vibration.pipeline.Pipeline`: hub-force estimates, floor accelerations,
final ratings, VI history and final VI, rankings (instants, ids, VIs) and phasors
agree to 1e-9 relative. Plus the estimators' settling and their exact answer for a
stationary harmonic input (analytic reference).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402
from hems_vibration.errors import InputError  # noqa: E402
from hems_vibration.graph_core.advisor import RankRequest  # noqa: E402
from hems_vibration.graph_core.replay import strut_hub_blocks  # noqa: E402
from hems_vibration.graph_core.sources import PhasorTracker  # noqa: E402
from hems_vibration.signal_block import Block, split_record  # noqa: E402
from hems_vibration.vehicle.sources import harmonic_phasors  # noqa: E402

BAGS = Path(__file__).parent.parent / "bags"
STRUTS = BAGS / "synthetic_flight_struts.mcap"
SECONDS = 6.0
FS = 1000.0
RTOL = 1e-9
#: block lengths in samples at 1 kHz; "mix": an irregular partition (cycled)
PARTITIONS: dict[str, list[int]] = {"0.01": [10], "0.05": [50], "0.25": [250], "1": [1000], "2": [2000],
                                    "mix": [1, 333, 7, 1500, 40, 2, 999, 123, 1]}


@pytest.fixture(scope="module")
def models() -> pl.Models:
    return gm.models()


def one_block(blocks: list[Block], seconds: float) -> Block:
    """The first ``seconds`` of a gap-free stream as one block."""
    n = int(round(seconds * blocks[0].sample_rate_hz))
    data = np.vstack([b.data for b in blocks])[:n]
    assert data.shape[0] == n
    return replace(blocks[0], data=data, first_sample_index=0, sequence=0, end_of_stream=True)


def cut(stream: Block, sizes: list[int]) -> list[Block]:
    """``stream`` cut into consecutive blocks of the given sizes (cycled)."""
    out, pos, k = [], 0, 0
    while pos < stream.samples:
        n = min(sizes[k % len(sizes)], stream.samples - pos)
        out.append(replace(stream, data=stream.data[pos:pos + n], first_sample_index=pos, sequence=k,
                           end_of_stream=pos + n >= stream.samples))
        pos, k = pos + n, k + 1
    return out


@pytest.fixture(scope="module")
def streams(models: pl.Models) -> dict[str, Block]:
    if not STRUTS.exists():
        pytest.skip("shipped strut bag not in this checkout")
    loads = pl.table5_loads(rpm_variation=0.01, noise_fraction=0.05, seed=4)
    model = one_block(list(pl.model_source(loads, FS, SECONDS, SECONDS)), SECONDS)
    # the floor bag: these models' floor under the model loads, recorded in g without the
    # ':acc' suffix (read back through floor_channels, as the floor_bag source does)
    floor = pl.Pipeline(config("model"), models).run([model], keep_floor=True).floor[0]
    rec = replace(floor, data=floor.data / pl.G0, channels=tuple(c[:-4] for c in floor.channels),
                  units=("g",) * len(floor.channels))
    return {"model": model,
            # re-based to a stream starting at 0 ns (the shipped bag starts at the 2020 epoch): the
            # settle times and ranking stamps below are data times, checked against their values
            "strut_bag": replace(one_block(list(bagio.read_blocks(STRUTS, "/hems/strut_elongation")), SECONDS),
                                 stream_start_ns=0),
            "floor_bag": rec}


def config(source: str) -> pl.GraphConfig:
    # low re-rank thresholds, so that a few rankings happen within the record (the model
    # loads are stationary: their estimates move by the noise only, ~0.3-0.5 % per instant)
    return pl.GraphConfig(models="x", source=source, bag_path="" if source == "model" else "x.mcap",
                          duration_s=SECONDS, hub_window_s=1.0, advisor_window_s=1.5, rank_period_s=0.5,
                          rerank_threshold={"model": 0.004, "strut_bag": 0.01, "floor_bag": 0.008}[source])


def run(models: pl.Models, source: str, blocks: list[Block]) -> dict[str, Any]:
    """Every output of one run, as arrays/tuples to compare."""
    cfg = config(source)
    pipe = pl.Pipeline(cfg, models)
    conv = None
    hub: list[Block] = []
    if source == "strut_bag":
        src, state = strut_hub_blocks(blocks, cfg, models, pipe.layout)
        blocks = [b for b in src]
        conv = state["conv"]
    if source != "floor_bag":
        hub = blocks
    else:
        blocks = [pl.floor_channels(b) for b in blocks]
    res = pipe.run(blocks, keep_floor=True, converter=conv)
    adv = pipe.advisor
    return {
        "hub": np.vstack([b.data for b in hub]) if hub else np.zeros((0, 4)),
        "floor": np.vstack([b.data for b in res.floor]),
        # a8 is None for subjects that are not people: 0 keeps every row the same length
        "ratings": np.array([[r.stamp_ns] + [0.0 if v is None else v for k, v in r.as_dict().items()
                                             if isinstance(v, float) or k == "a8"] for r in res.ratings]),
        "vi": np.array([[v.stamp_ns, v.vi] for v in res.vi]),
        "final_vi": np.array([res.final_vi.stamp_ns, res.final_vi.vi, *res.final_vi.aw]),
        "ranking_ids": [[s.layout_id for s in r.layouts] for r in res.rankings],
        "rankings": np.array([[r.stamp_ns] + [x for s in r.layouts for x in (s.vi, s.vi_normalized, *s.aw)]
                              for r in res.rankings]),
        "hub_phasors": res.hub_phasors,
        "latest_estimate": np.concatenate([[adv.latest.stamp_ns, adv.latest.frequency_hz],
                                           adv.latest.hub_phasors.view(float)]),
        "conv_phasors": None if conv is None else np.concatenate([conv.phasors.view(float), [conv.frequency_hz]]),
        "settled": (res.hub_settled_s, res.hub_unsettled_s, res.advisor_settled_s),
        "stats": (adv.stats.instants, adv.stats.decided, adv.stats.ranked),
    }


def assert_same(got: dict[str, Any], ref: dict[str, Any], where: str) -> None:
    for k, r in ref.items():
        g = got[k]
        if isinstance(r, np.ndarray):
            assert g.shape == r.shape, (where, k, g.shape, r.shape)
            # relative to each column's scale (signals cross zero)
            scale = np.abs(r).max(axis=0) if r.ndim == 2 and r.shape[0] else np.abs(r).max(initial=0.0)
            rel = np.abs(g - r) / np.maximum(scale, 1e-300)
            assert rel.max(initial=0.0) <= RTOL, (where, k, float(rel.max()))
        else:
            assert g == r, (where, k, g, r)


@pytest.mark.parametrize("source", ["model", "strut_bag", "floor_bag"])
def test_outputs_do_not_depend_on_the_blocks(models: pl.Models, streams: dict[str, Block], source: str) -> None:
    ref = None
    for name, sizes in PARTITIONS.items():
        out = run(models, source, cut(streams[source], sizes))
        if ref is None:
            ref = out
            # the comparison has something to compare: rankings made, VI per second, settled
            assert len(out["ranking_ids"]) >= 2 and out["vi"].shape[0] == int(SECONDS)
            assert out["settled"][2] is not None
            continue
        assert_same(out, ref, f"{source}, blocks {name} s")


def test_tracker_is_windowed_least_squares_and_settles(models: pl.Models) -> None:
    """PhasorTracker = harmonic_phasors over the last N samples (a second method), at every sample."""
    rng = np.random.default_rng(5)
    n = np.arange(2600)
    ph = 2 * np.pi * 25.3 * n / FS + 0.002 * np.sin(2 * np.pi * 0.4 * n / FS) * FS / 25.0  # varying speed
    x = np.column_stack([0.7 + 1.3 * np.cos(ph + 0.4), -2.0 + 0.2 * np.sin(ph)]) + 0.01 * rng.standard_normal((2600, 2))
    tr = PhasorTracker(1.0, 25.0)
    parts = [tr.update(x[a:a + 77], ph[a:a + 77], a, FS) for a in range(0, 2600, 77)]
    P = np.vstack([p.phasors for p in parts])
    count = np.concatenate([p.count for p in parts])
    f = np.concatenate([p.frequency_hz for p in parts])
    for k in (40, 41, 500, 998, 999, 1000, 2599):
        lo = max(0, k - 999)
        np.testing.assert_allclose(P[k], harmonic_phasors(x[lo:k + 1], ph[lo:k + 1])[0], rtol=1e-10)
        assert count[k] == k + 1 - lo
        assert math.isclose(f[k], (ph[k] - ph[lo]) / (k - lo) * FS / (2 * np.pi), rel_tol=1e-12)
    assert tr.unsettled == [(0, 999)] and tr.settled_index() == 999
    assert np.all(count[999:] == 1000) and np.all(count[:999] < 1000)
    # a gap restarts the window: unsettled again for one window
    tr.update(x[:1500], ph[:1500], 3000, FS)
    assert tr.unsettled == [(0, 999), (3000, 3999)]


def test_strut_to_hub_is_exact_for_a_stationary_harmonic_after_settling(models: pl.Models) -> None:
    """Analytic reference: struts = Re(H(f) F e^{j phi}) with a static offset, rotor 1.2 % fast
    (recorded speed): from the first full window on the hub forces are F exactly, and the
    first estimates are marked unsettled."""
    chans = tuple(f"strut{i}:elongation" for i in range(1, 5))
    Hm = pl.strut_model(models, gm.L1, chans)
    F = np.array([2300.0 * np.exp(0.3j), 900.0, 10450.0 * np.exp(-0.2j)])
    ratio, omega0 = 1.012, 2 * np.pi * 5.0
    f = 25.0 * ratio
    E = Hm.freqresp([f])[0] @ F
    n = np.arange(3000)
    ph = 2 * np.pi * f * n / FS
    x = np.real(E[None, :] * np.exp(1j * ph)[:, None]) + 5e-3 * np.abs(E).max() * np.arange(1, 5)  # + static
    rec = np.column_stack([x * 1e3, np.full(n.size, ratio * omega0)])
    conv = pl.StrutToHub(Hm, chans, [1e-3] * 4, 25.0, 1.0)
    out = [conv(b) for b in split_record(rec, chans + (pl.SPEED,), ("mm",) * 4 + ("rad/s",), FS, 333)]
    hub = np.vstack([b.data for b in out])
    assert conv.settled_index == 999 and conv.unsettled == [(0, 999)]
    exact = np.real(F[None, :] * np.exp(1j * hub[:, 3])[:, None])
    np.testing.assert_allclose(hub[999:, 3], ph[999:], rtol=1e-12)   # integrated speed = the phase
    np.testing.assert_allclose(hub[999:, :3], exact[999:], rtol=0, atol=1e-7 * np.abs(F).max())
    np.testing.assert_allclose(conv.phasors, F, rtol=1e-9)
    assert math.isclose(conv.frequency_hz, f, rel_tol=1e-12)
    # a second method for the least squares through the model: equivalent_hub_loads at that frequency
    from hems_vibration.vehicle.sources import equivalent_hub_loads

    est = equivalent_hub_loads(Hm, E[None, :], [f], chans, moments=(), warn=False)
    np.testing.assert_allclose(conv.phasors, est.loads.phasors[0], rtol=1e-9)


def test_replay_marks_unsettled_and_advisor_ranks_only_when_settled(models: pl.Models, streams: dict[str, Block]) -> None:
    cfg = config("strut_bag")
    pipe = pl.Pipeline(cfg, models)
    src, state = strut_hub_blocks(cut(streams["strut_bag"], [250]), cfg, models, pipe.layout)
    res = pipe.run(src, converter=state)
    assert res.hub_settled_s == 0.999 and res.hub_unsettled_s == ((0.0, 0.999),)
    # the advisor leaves out the hub forces' first window: first full window 1.0 + 1.5 s
    assert res.advisor_settled_s == 2.5
    assert [r.stamp_ns for r in res.rankings][0] == 2_500_000_000
    assert all(r.stamp_ns % 500_000_000 == 0 for r in res.rankings)   # ranking instants, not block ends
    d = res.as_dict()
    assert d["hub_settled_s"] == 0.999 and d["advisor_settled_s"] == 2.5
    rm = pl.Pipeline(config("model"), models).run(cut(streams["model"], [1000]))
    assert rm.hub_settled_s == 0.0 and rm.advisor_settled_s == 1.5


def test_where_a_stream_starts_in_time_changes_no_number(models: pl.Models, streams: dict[str, Block]) -> None:
    """The same samples stamped from 0 and from the 2020 epoch: ratings, VI, ranking and the settle
    times (s from the stream's first sample) are identical; rankings move by the offset only."""
    cfg = config("strut_bag")
    res = {}
    for start in (0, bagio.DEFAULT_EPOCH_NS):
        pipe = pl.Pipeline(cfg, models)
        src, state = strut_hub_blocks(cut(replace(streams["strut_bag"], stream_start_ns=start), [250]), cfg,
                                      models, pipe.layout)
        res[start] = pipe.run(src, converter=state)
    a, b = res[0], res[bagio.DEFAULT_EPOCH_NS]
    da, db = a.as_dict(), b.as_dict()
    for key in ("hub_settled_s", "hub_unsettled_s", "advisor_settled_s", "vi", "vi_aw", "vi_history", "ratings"):
        assert da[key] == db[key], key
    assert a.advisor_settled_s == 2.5
    assert [r.stamp_ns - bagio.DEFAULT_EPOCH_NS for r in b.rankings] == [r.stamp_ns for r in a.rankings]


def test_advisor_estimate_is_exact_for_a_stationary_harmonic(models: pl.Models) -> None:
    """Hub-force blocks Re(F e^{j phi}): at every instant with a full window the advisor's phasors are F."""
    F = np.array([1000.0 * np.exp(0.5j), 300.0, 4000.0 * np.exp(-1j)])
    n = np.arange(4000)
    ph = 2 * np.pi * 25.0 * 1.01 * n / FS
    hub = np.column_stack([np.real(F[None, :] * np.exp(1j * ph)[:, None]), ph])
    adv = pl.Advisor(models, gm.CANDIDATES, 25.0, 1.5, 1e-6, pl.COSTS["equal"], "equal", period_s=0.5)
    stamps, phasors = [], []
    for b in split_record(hub, pl.HUB_FORCES + (pl.PHASE,), ("N",) * 3 + ("rad",), FS, 700):
        for r in adv.update(b, gm.L1):
            stamps.append(r.stamp_ns)
            phasors.append(r.hub_phasors)
            assert math.isclose(r.frequency_hz, 25.25, rel_tol=1e-12)
    assert adv.settled_ns == 1_500_000_000 and stamps[0] == 1_500_000_000
    assert adv.stats.instants == 6                          # 1.5, 2.0, ... 4.0 s
    np.testing.assert_allclose(adv.latest.hub_phasors, F, rtol=1e-9)
    np.testing.assert_allclose(phasors[0], F, rtol=1e-9)
    # only moves above the threshold are decided: here the first (rounding-level moves after)
    assert len(stamps) == adv.stats.decided == 1


def test_advisor_drop_keeps_decisions_and_last_ranking(models: pl.Models) -> None:
    """Dropping stale rankings (a real-time caller behind the stream) leaves the decisions and the
    last ranking as the offline twin's."""
    n = np.arange(5000)
    ph = 2 * np.pi * 25.0 * n / FS
    amp = 1.0 + 0.3 * n / 5000  # growing loads: several decisions
    F = np.array([1000.0, 300.0, 4000.0])
    hub = np.column_stack([amp[:, None] * np.real(F[None, :] * np.exp(1j * ph)[:, None]), ph])
    blocks = split_record(hub, pl.HUB_FORCES + (pl.PHASE,), ("N",) * 3 + ("rad",), FS, 500)

    def advisor() -> pl.Advisor:
        return pl.Advisor(models, gm.CANDIDATES, 25.0, 1.0, 0.02, pl.COSTS["equal"], "equal", period_s=0.5)

    a1 = advisor()
    full = [r for b in blocks for r in a1.add(b, gm.L1)]
    a2 = advisor()
    held: list[RankRequest] = []
    for b in blocks:
        held += a2.update(b, gm.L1)
        if not b.end_of_stream:          # as if behind: keep only the newest
            while len(held) > 1:
                a2.drop(held.pop(0))
    last = [a2.rank(r) for r in held]
    assert a1.stats.decided == a2.stats.decided >= 3
    assert a2.stats.dropped == a2.stats.decided - len(last) > 0
    assert last[-1].stamp_ns == full[-1].stamp_ns
    assert [(s.layout_id, s.vi) for s in last[-1].layouts] == [(s.layout_id, s.vi) for s in full[-1].layouts]


def test_strut_response_grid_is_the_exact_response(models: pl.Models) -> None:
    """The grid + cubic interpolation of H(f) against the exact frequency response between nodes."""
    from hems_vibration.graph_core.sources import H_GRID_STEP

    chans = tuple(f"strut{i}:elongation" for i in range(1, 5))
    Hm = pl.strut_model(models, gm.L1, chans)
    conv = pl.StrutToHub(Hm, chans, [1.0] * 4, 25.0, 1.0)
    f = 25.0 * (1 + H_GRID_STEP * np.array([-7.5, -0.31, 0.0, 0.5, 3.77, 12.2]))
    exact = Hm.select(outputs=list(chans), inputs=list(pl.HUB_FORCES)).freqresp(f)
    got = conv.response(f)
    assert np.abs(got - exact).max() <= 1e-5 * np.abs(exact).max()
    np.testing.assert_allclose(got[2], exact[2], rtol=1e-12)          # on a node: the node
    assert len(conv._nodes) <= 24                                       # nodes -9 .. 14, not one per sample
    with pytest.raises(InputError, match="more than 20 % off nb_rev_hz"):
        conv.response(np.array([31.0]))
