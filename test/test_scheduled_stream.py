"""Scheduled streaming (issue #14 item 3): the vehicle ROM follows the stream's flight condition.

* a slow gross-weight sweep through the demo family's grid agrees, at every grid point it
  passes, with the frozen-condition steady state there (the Nb/rev phasor of the frequency
  response of the interpolated model, coupled with the layout: an independent reference);
* at a constant condition the scheduled stream is the unscheduled stream of that model;
* the updates and the output do not depend on the blocks (partition invariance);
* the shipped synthetic flight (6500 kg throughout) replays the same scheduled or not; a
  synthetic flight of the lighter aircraft differs from the single-model replay as
  docs/demo_helicopter.md ("Scheduled streaming") says, and only the scheduled replay
  recovers its hub loads;
* a condition outside the family, a missing channel, and the configuration rules are errors.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hems_vibration import bagio
from hems_vibration.errors import InputError
from hems_vibration.graph_core.config import GraphConfig
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, load_models
from hems_vibration.graph_core.replay import Pipeline, strut_hub_blocks
from hems_vibration.graph_core.schedule import Schedule, coupled_at, load_vehicle_family
from hems_vibration.graph_core.vehicle_stream import VehicleStream
from hems_vibration.signal_block import Block
from hems_vibration.vehicle.sources import HUB_FORCES, harmonic_phasors

FS = 1000.0
F25 = 25.0
#: Nb/rev hub-force phasors (N): Table 5 at 6500 kg, with phases so every force matters
HUB = np.array([2295.0, 893.0 * np.exp(0.4j), 10457.0 * np.exp(-0.3j)])
SHIPPED = Path(__file__).parent.parent / "bags" / "synthetic_flight_struts.mcap"


@pytest.fixture(scope="module")
def fam():
    return load_vehicle_family("demo")


@pytest.fixture(scope="module")
def models() -> Models:
    return load_models("demo")


@pytest.fixture(scope="module")
def pilot(models: Models) -> LayoutSpec:
    """One pilot on 1L: a small closed loop keeps the many updates of a sweep cheap."""
    lay = models.candidates[0]
    p = lay.placements[0]
    return LayoutSpec.from_lists("pilot_only", [p.subject_id], [p.role], [p.location])


def hub_stream(weight: np.ndarray, extra: dict[str, tuple[np.ndarray, str]] | None = None) -> Block:
    """Harmonic Nb/rev hub forces (:data:`HUB`) at 25 Hz with a ``flight.gross_weight`` channel, one block."""
    n = weight.size
    ph = 2 * np.pi * F25 * np.arange(n) / FS
    F = np.real(HUB[None, :] * np.exp(1j * ph)[:, None])
    cols, chans, units = [F, weight[:, None]], list(HUB_FORCES) + ["flight.gross_weight"], ["N"] * 3 + ["kg"]
    for name, (x, u) in (extra or {}).items():
        cols.append(x[:, None])
        chans.append(name)
        units.append(u)
    return Block(np.hstack(cols), tuple(chans), tuple(units), FS, first_sample_index=0, sequence=0,
                 end_of_stream=True)


def cut(stream: Block, sizes: list[int]) -> list[Block]:
    out, pos, k = [], 0, 0
    while pos < stream.samples:
        n = sizes[k % len(sizes)]
        out.append(replace(stream, data=stream.data[pos:pos + n], first_sample_index=pos, sequence=k,
                           end_of_stream=pos + n >= stream.samples))
        pos, k = pos + n, k + 1
    return out


def run(models: Models, layout: LayoutSpec, blocks: list[Block], schedule: Schedule | None,
        vehicle_models: Models | None = None) -> tuple[np.ndarray, VehicleStream]:
    vs = VehicleStream(vehicle_models or models, layout, FS, schedule=schedule)
    return np.vstack([vs.step(b).data for b in blocks]), vs


def steady_state(S, f_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state response per input at ``f_hz`` of ``S``: continuous ``H(j w)`` and that of scipy's
    FOH discretisation at ``FS``, ``C (z I - Ad)^-1 Bd + Dd`` at ``z = e^(j w / FS)`` (what a sampled
    stream shows: the triangle hold attenuates the input's fundamental by sinc^2(f / FS), -0.21 %
    at 25 Hz and 1 kHz, scheduled or not)."""
    import scipy.signal

    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((S.A, S.B, S.C, S.D), 1 / FS, method="foh")
    z = np.exp(2j * np.pi * f_hz / FS)
    return S.freqresp([f_hz])[0], Cd @ np.linalg.solve(z * np.eye(Ad.shape[0]) - Ad, Bd) + Dd


def test_slow_sweep_agrees_with_frozen_steady_states(fam, models, pilot):
    """Weight 6400 -> 6000 kg at 4 kg/s (2 s held at each end) through the grid points 6300 and
    6100 kg: the Nb/rev floor phasor over the 1 s centred where the sweep passes a grid point is
    the steady state of the model frozen there, in amplitude (0.1 %) and phase (0.05 deg).

    Measured: +0.058 % / 0.015 deg at 6300 kg, +0.034 % / 0.004 deg at 6100 kg; the error grows
    with the sweep rate (0.036, 0.058, 0.115, 0.22 % at 1, 4, 8, 16 kg/s; the fuel burns at
    ~0.15 kg/s), and it is not the schedule's steps (tolerance 0, an update every 0.1 s: 0.054 %)."""
    rate, hold = 4.0, 2.0
    w_a, w_b = 6400.0, 6000.0
    t_sweep = (w_a - w_b) / rate
    t = np.arange(int(round((2 * hold + t_sweep) * FS))) / FS
    w = np.clip(w_a - rate * (t - hold), w_b, w_a)
    sched = Schedule(fam, 0.1, 0.005)      # 1 kg: the model steps by 1.2 kg every 0.3 s
    y, vs = run(models, pilot, cut(hub_stream(w), [1000]), sched)
    assert len(vs.updates) == 1 + round((w_a - w_b) / 1.2)   # every 0.3 s (1.2 kg > 1 kg)
    chans = [f"{d}:acc" for d in vs.dofs]
    errs, frozen = [], []
    hold_factor = np.sinc(F25 / FS) ** 2
    for wg in (6300.0, 6100.0):
        tg = hold + (w_a - wg) / rate
        i0 = int(round((tg - 0.5) * FS))
        seg = slice(i0, i0 + int(FS))
        got = harmonic_phasors(y[seg], 2 * np.pi * F25 * t[seg])[0]
        S = coupled_at(models, fam.model_at({"gross_weight_kg": wg}), pilot).select(outputs=chans,
                                                                                    inputs=list(HUB_FORCES))
        Hc, Hd = steady_state(S, F25)
        want = Hd @ HUB
        assert np.abs(np.abs(want) / (hold_factor * np.abs(Hc @ HUB)) - 1).max() < 1e-4
        amp_err = np.abs(np.abs(got) / np.abs(want) - 1)
        ph_err = np.degrees(np.abs(np.angle(got / want)))
        print(f"sweep at {wg:g} kg: amplitude error {amp_err.max():.2e}, phase error {ph_err.max():.3f} deg")
        assert amp_err.max() < 1e-3 and ph_err.max() < 0.05, (wg, amp_err, ph_err)
        errs.append(amp_err.max())
        frozen.append(want)
    # and the frozen steady states differ between the grid points by far more than that
    step = np.abs(np.abs(frozen[0]) / np.abs(frozen[1]) - 1).max()
    print(f"frozen steady states 6300 vs 6100 kg differ by {step:.2e}")
    assert step > 10 * max(errs)


@pytest.mark.parametrize("weight", [6100.0, 6037.5])
def test_constant_condition_is_the_unscheduled_stream(fam, models, weight):
    """At a constant condition (a grid point, and between grid points) the scheduled stream is the
    fixed-model stream of the family's model there: one update at the first sample, no cut."""
    lay = models.candidates[0]
    stream = hub_stream(np.full(3000, weight))
    blocks = cut(stream, [1000])
    sched = Schedule(fam, 0.1, 0.005)
    y, vs = run(models, lay, blocks, sched)
    fixed = replace(models, vehicle=fam.model_at({"gross_weight_kg": weight}), _coupled={})
    y0, _ = run(fixed, lay, blocks, None)
    assert vs.updates == [(0, {"gross_weight_kg": weight})]
    assert np.abs(y - y0).max() <= 1e-12 * np.abs(y0).max()


def test_scheduled_stream_is_block_invariant(fam, models):
    """A weight ramp with many updates, cut into blocks of 0.01 .. 2 s and an irregular mix: the same
    update samples and the same floor accelerations (1e-9 relative, the partition tests' bound)."""
    lay = models.candidates[0]
    n = 3000
    w = 6250.0 - 20.0 * np.arange(n) / FS          # 20 kg/s: an update at every 0.1 s grid sample
    stream = hub_stream(w)
    ref, vs_ref = None, None
    for sizes in ([10], [137], [1000], [2000], [1, 333, 7, 1500, 40, 2, 999, 123, 1]):
        y, vs = run(models, lay, cut(stream, sizes), Schedule(fam, 0.1, 0.005))
        if ref is None:
            ref, vs_ref = y, vs
            assert [i for i, _ in vs.updates] == list(range(0, n, 100))
            continue
        assert vs.updates == vs_ref.updates
        assert np.abs(y - ref).max() <= 1e-9 * np.abs(ref).max(), sizes


def test_state_carries_across_an_update(fam, models, pilot):
    """A step in the condition (6300 -> 6200 kg at sample 4000): the stream equals an independent
    reference, scipy's FOH discretisation of each model run with ``scipy.signal.dlsim``, the second
    from the first one's continuous state at the switch (``x = xi + G2 u``, the causal FOH state
    converted); a restart at rest would differ by the whole response."""
    import scipy.linalg
    import scipy.signal

    n, k = 8000, 4000
    w = np.where(np.arange(n) < k, 6300.0, 6200.0)
    stream = hub_stream(w)
    y, vs = run(models, pilot, cut(stream, [1000]), Schedule(fam, 0.1, 0.005))
    assert [i for i, _ in vs.updates] == [0, k]
    chans = [f"{d}:acc" for d in vs.dofs]
    u = stream.select(HUB_FORCES)
    parts, x = [], None
    for wk, seg in ((6300.0, slice(0, k)), (6200.0, slice(k, n))):
        S = coupled_at(models, fam.model_at({"gross_weight_kg": wk}), pilot).select(outputs=chans,
                                                                                    inputs=list(HUB_FORCES))
        ns, m = S.n_states, S.n_inputs
        aug = np.zeros((ns + 2 * m, ns + 2 * m))
        aug[:ns, :ns], aug[:ns, ns:ns + m], aug[ns:ns + m, ns + m:] = S.A / FS, S.B / FS, np.eye(m)
        G2 = scipy.linalg.expm(aug)[:ns, ns + m:]
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((S.A, S.B, S.C, S.D), 1 / FS, method="foh")
        xi0 = np.zeros(ns) if x is None else x - G2 @ u[seg.start]
        _, yk, xk = scipy.signal.dlsim((Ad, Bd, Cd, Dd, 1 / FS), u[seg], x0=xi0)
        parts.append(yk)
        x = Ad @ xk[-1] + Bd @ u[seg.stop - 1] + G2 @ u[seg.stop] if seg.stop < n else None
    ref = np.vstack(parts)
    assert np.abs(y - ref).max() <= 1e-8 * np.abs(ref).max()
    y_rest, _ = run(models, pilot, cut(hub_stream(np.full(n - k, 6200.0)), [1000]), Schedule(fam, 0.1, 0.005))
    assert np.abs(y_rest[:200] - y[k:k + 200]).max() > 0.3 * np.abs(ref).max()


def test_condition_outside_the_family_is_an_error(fam, models):
    lay = models.candidates[0]
    w = np.full(1000, 6500.0)
    w[500:] = 6600.0
    vs = VehicleStream(models, lay, FS, schedule=Schedule(fam, 0.1, 0.005))
    with pytest.raises(InputError, match=r"sample 500 \(0\.500 s of data\): gross_weight_kg = 6600 kg "
                                         r"\(channel 'flight.gross_weight'\) is outside the range of vehicle "
                                         r"family .*\[5700, 6500\] kg"):
        vs.step(hub_stream(w))
    rpm = np.full(1000, 300.0)
    rpm[200:] = 320.0
    vs = VehicleStream(models, lay, FS, schedule=Schedule(fam, 0.1, 0.005))
    with pytest.raises(InputError, match=r"rotor_speed_rpm = 320 rpm \(channel 'rotor.speed'\) is outside .*"
                                         r"\[291, 309\] rpm"):
        vs.step(hub_stream(np.full(1000, 6500.0), {"rotor.speed": (rpm, "rpm")}))
    no_weight = Block(np.zeros((10, 3)), HUB_FORCES, ("N",) * 3, FS)
    vs = VehicleStream(models, lay, FS, schedule=Schedule(fam, 0.1, 0.005))
    with pytest.raises(InputError, match=r"no channel 'flight.gross_weight' \(gross_weight_kg, kg\)"):
        vs.step(no_weight)


def test_configuration_rules(tmp_path):
    with pytest.raises(InputError, match="vehicle_family 'demo' needs source strut_bag"):
        GraphConfig(vehicle_family="demo")
    with pytest.raises(InputError, match="schedule_tolerance must be in"):
        GraphConfig(source="strut_bag", bag_path="x", vehicle_family="demo", schedule_tolerance=-1.0)
    with pytest.raises(InputError, match="expected 'demo', a demo-family .yaml or a parametric .npz"):
        load_vehicle_family(str(tmp_path / "family.txt"))


# ------------------------------------------------------------------ replays of synthetic flights

def pipeline_run(cfg: GraphConfig, models: Models, raw: list[Block]):
    pipe = Pipeline(cfg, models)
    src, state = strut_hub_blocks(raw, cfg, models, pipe.layout)
    hub: list[Block] = []

    def keep(b: Block) -> None:
        hub.append(b)

    res = pipe.run(src, converter=state, progress=keep)
    return res, hub, pipe


def test_shipped_flight_replays_the_same_scheduled(models):
    """The shipped strut bag records 6500 kg throughout (the model it was made with): the scheduled
    replay (one update, at the first sample) gives the single-model replay's ratings (to 1e-6: the
    family's 6500 kg grid point is the shipped model to round-off, and the strut estimate's first
    samples, a fit over less than a period, amplify round-off to ~1e-8)."""
    raw = []
    for b in bagio.read_blocks(SHIPPED, "/hems/strut_elongation"):
        raw.append(b)
        if b.next_sample_index >= 8000:
            break
    raw[-1] = replace(raw[-1], end_of_stream=True)
    assert raw[0].channels[-3:] == ("rotor.speed", "flight.airspeed", "flight.gross_weight")
    cfg = GraphConfig(source="strut_bag", bag_path=str(SHIPPED))
    a, _, _ = pipeline_run(cfg, models, raw)
    b, hub, pipe = pipeline_run(replace(cfg, vehicle_family="demo"), models, raw)
    assert pipe.vehicle.updates == [(0, {"gross_weight_kg": 6500.0})]
    assert hub[0].channels[:4] == HUB_FORCES + ("rotor.phase",)
    for ra, rb in zip(a.ratings, b.ratings):
        assert rb.metrics.aw == pytest.approx(ra.metrics.aw, rel=1e-6)
    assert b.final_vi.vi == pytest.approx(a.final_vi.vi, rel=1e-6)


def test_lighter_flight_differs_from_the_single_model_replay(tmp_path, models):
    """The profile flown at 5900 kg (600 kg of fuel burned): its struts come from the family's ROM at
    5900 kg. The scheduled replay recovers the hub loads (Table 5 in % of 5900 kg times the profile's
    amplitude) within 0.5 %; the single 6500 kg model misreads them through the wrong strut response,
    and the ratings differ as docs/demo_helicopter.md says (the pilots' and crew's a_w by 5-25 %)."""
    from hems_vibration.vehicle.synthetic import flight_blocks, load_profile, synthesize

    prof = replace(load_profile(), gross_weight_kg=5900.0, two_nb=False)
    fl = synthesize(prof, duration_s=6.0)
    raw = flight_blocks(fl, "elongation", 0.1)
    assert raw[0].channels[-3:] == ("rotor.speed", "flight.airspeed", "flight.gross_weight")
    cfg = GraphConfig(source="strut_bag", bag_path=str(tmp_path / "unused"), block_s=0.1)
    single, hub_s, _ = pipeline_run(cfg, models, raw)
    sched, hub_d, pipe = pipeline_run(replace(cfg, vehicle_family="demo"), models, raw)
    assert pipe.vehicle.updates == [(0, {"gross_weight_kg": 5900.0})]
    # hub forces after the estimator settled (1 s window), against the true ones
    true = fl.hub_loads_n[2000:, :3]
    est_d = np.vstack([b.data for b in hub_d])[2000:, :3]
    est_s = np.vstack([b.data for b in hub_s])[2000:, :3]
    rms = np.sqrt(np.mean(true ** 2, axis=0))
    err_d = np.sqrt(np.mean((est_d - true) ** 2, axis=0)) / rms
    err_s = np.sqrt(np.mean((est_s - true) ** 2, axis=0)) / rms
    print("hub-force rms error scheduled", err_d, "single", err_s)
    assert err_d.max() < 0.02, err_d          # the 2Nb/rev loads and the noise are not estimated
    assert err_s.min() > 0.1, err_s           # 40 % (fx), 12 % (fy), 16 % (fz) measured
    rel = {ra.subject_id: rb.metrics.aw / ra.metrics.aw - 1 for ra, rb in zip(single.ratings, sched.ratings)}
    print("a_w scheduled / single - 1:", {k: round(v, 4) for k, v in rel.items()})
    assert all(0.2 < v < 0.45 for v in rel.values()), rel   # measured 25-34 %


def test_composed_graph_follows_the_schedule_like_replay(tmp_path):
    """The vehicle node runs the same scheduled core: ``hems-vibration graph`` (every node in one
    process, DDS on loopback) on 4 s of the shipped struts with a falling weight channel (6300 ->
    6220 kg, an update every 0.1 s of data) gives the offline replay's ratings and VI (1e-9) and
    reports the same model updates."""
    import json
    import math
    import subprocess
    import sys

    raw = []
    for b in bagio.read_blocks(SHIPPED, "/hems/strut_elongation"):
        raw.append(b)
        if b.next_sample_index >= 4000:
            break
    k = raw[0].channels.index("flight.gross_weight")
    blocks = []
    for b in raw:
        d = b.data.copy()
        d[:, k] = 6300.0 - 20.0 * (b.first_sample_index + np.arange(b.samples)) / FS
        blocks.append(replace(b, data=d, end_of_stream=b is raw[-1]))
    bag = tmp_path / "ramp"
    bagio.write_blocks(bag, "/hems/strut_elongation", blocks)
    params = tmp_path / "params.yaml"
    params.write_text("\n".join([
        "/**:", "  ros__parameters:", "    models: demo", "    source: strut_bag",
        f"    bag_path: {json.dumps(str(bag))}", "    block_s: 0.5", "    vehicle_family: demo",
        "    schedule_period_s: 0.1", "    schedule_tolerance: 0.005"]) + "\n")
    out = tmp_path / "graph.json"
    res = subprocess.run([str(Path(sys.executable).parent / "hems-vibration"), "graph", "--config", str(params),
                          "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    from hems_vibration.graph_core.config import config_from_params_file
    from hems_vibration.graph_core.replay import replay

    ref = replay(None, config_from_params_file(params), progress=False)
    assert len(ref.vehicle_updates) == 40
    got = json.loads(out.read_text())
    assert math.isclose(got["final_vi"]["vi"], ref.final_vi.vi, rel_tol=1e-9)
    aw = {r["subject_id"]: r["aw"] for r in got["ratings"]}
    for r in ref.ratings:
        assert math.isclose(aw[r.subject_id], r.metrics.aw, rel_tol=1e-9), r.subject_id
    ups = got["vehicle"]["vehicle_updates"]
    assert [i for i, _ in ups] == [round(t * FS) for t, _ in ref.vehicle_updates] == list(range(0, 4000, 100))
    assert [c for _, c in ups] == [dict(c) for _, c in ref.vehicle_updates]


def test_simulator_physical_state_is_the_continuous_one():
    """``StreamingSimulator.physical_state`` adds the FOH's ``G2 u`` (modal and dense paths alike), so
    ``reset_physical`` of another simulator of the same model continues the stream exactly."""
    from hems_vibration.simulate import StreamingSimulator, _foh_parts
    from hems_vibration.statespace import StateSpace

    rng = np.random.default_rng(3)
    w2, dr = np.array([40.0, 900.0]) ** 2, np.array([2.0, 30.0])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.diag(w2), -np.diag(dr)]])
    B = np.vstack([np.zeros((2, 2)), rng.standard_normal((2, 2))])
    C = np.hstack([-np.diag(w2), -np.diag(dr)])
    S = StateSpace(A, B, C, B[2:], inputs=("a", "b"), outputs=("y1", "y2"), input_units=("N", "N"),
                   output_units=("m/s^2", "m/s^2"))
    u = rng.standard_normal((500, 2))
    whole = StreamingSimulator(S, 1000.0, hold="foh").step(u)
    first = StreamingSimulator(S, 1000.0, hold="foh")
    y1 = first.step(u[:200])
    assert np.abs(first._G2 - _foh_parts(S, 1000.0)[2]).max() <= 1e-12 * np.abs(first._G2).max()
    second = StreamingSimulator(S, 1000.0, hold="foh")
    second.reset_physical(first.physical_state(u[200]), u[200])
    y = np.vstack([y1, second.step(u[200:])])
    assert np.abs(y - whole).max() <= 1e-10 * np.abs(whole).max()


def test_layout_change_keeps_the_scheduled_model(fam, models):
    """A layout change under a schedule re-couples the family's model in effect (not the fixed
    vehicle) and carries the vehicle's state; the schedule goes on from there."""
    a, b = models.candidates[0], models.candidates[1]
    w = 6300.0 - 20.0 * np.arange(3000) / FS
    blocks = cut(hub_stream(w), [1000])
    vs = VehicleStream(models, a, FS, schedule=Schedule(fam, 0.1, 0.005))
    vs.step(blocks[0])
    vs.set_layout(b)
    y = vs.step(blocks[1])
    assert y.channels == tuple(f"{d}:acc" for d in vs.dofs) and vs.layout is b
    assert vs._sim.model.n_states == coupled_at(models, fam.model_at(vs.updates[-1][1]), b).n_states
    vs.step(blocks[2])
    assert [i for i, _ in vs.updates] == list(range(0, 3000, 100))
    # the same stream with the same change, cut differently: the same output after the change
    vs2 = VehicleStream(models, a, FS, schedule=Schedule(fam, 0.1, 0.005))
    for x in cut(blocks[0], [250]):
        vs2.step(x)
    vs2.set_layout(b)
    b1 = blocks[1]
    y2 = np.vstack([vs2.step(replace(b1, data=b1.data[p:p + 333], first_sample_index=b1.first_sample_index + p)).data
                    for p in range(0, b1.samples, 333)])
    assert np.abs(y2 - y.data).max() <= 1e-9 * np.abs(y.data).max()


def test_the_advisor_ranks_with_the_vehicle_of_the_condition(models, fam):
    """The advisor follows the same schedule: a 5900 kg flight is ranked with the family's 5900 kg
    vehicle (the floor the vehicle stream computes), not with the fixed 6500 kg one, whose
    predicted VI of the baseline layout is 18 % lower at the same hub loads (measured)."""
    from hems_vibration.graph_core.advisor import layout_vi, predict_aw, rank_layouts
    from hems_vibration.vehicle.synthetic import flight_blocks, load_profile, synthesize

    fl = synthesize(replace(load_profile(), gross_weight_kg=5900.0, two_nb=False), duration_s=5.0)
    raw = flight_blocks(fl, "elongation", 0.1)
    cfg = GraphConfig(source="strut_bag", bag_path="unused", block_s=0.1, vehicle_family="demo")
    res, _hub, pipe = pipeline_run(cfg, models, raw)
    adv = pipe.advisor
    assert adv.stats.ranked >= 1 and res.ranking is not None
    at = replace(models, vehicle=fam.model_at({"gross_weight_kg": 5900.0}), _coupled={})
    F, f = adv.ranked_for, adv.frequency_hz
    ref = rank_layouts(at, adv.candidates, F, f, adv.cost, adv.cost_id, stamp_ns=res.ranking.stamp_ns)
    assert [s.layout_id for s in res.ranking.layouts] == [s.layout_id for s in ref.layouts]
    for got, want in zip(res.ranking.layouts, ref.layouts):
        assert got.vi == pytest.approx(want.vi, rel=1e-12)
    lay = adv.candidates[0]
    assert adv.predicted_vi(lay) == pytest.approx(layout_vi(lay, adv.cost, predict_aw(at, lay, F, f)), rel=1e-12)
    fixed = layout_vi(lay, adv.cost, predict_aw(models, lay, F, f))
    print("predicted VI scheduled / fixed vehicle:", adv.predicted_vi(lay) / fixed)
    assert abs(adv.predicted_vi(lay) / fixed - 1) > 0.1  # the fixed vehicle would mispredict (1.216)
