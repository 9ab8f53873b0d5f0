"""Mission profiles (docs/layouts.md, "Missions"): the mission's exposure recomputed here from the
per-condition results by the formulas written out below, a one-condition mission equal to that
condition's ranking, bad mission entries named by file, field and value, and the shipped HEMS mission."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "config" / "cabin" / "demo_cabin.yaml"
MISSION = ROOT / "config" / "cabin" / "hems_mission.yaml"
VI_SUBJECTS = ("pilot1", "pilot2", "crew1", "crew2", "patient", "equipment")
EIGHT_H = 8 * 3600.0


# ----------------------------------------------------------------------------- a small study on a model file
@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """Demo cabin on a generated modal floor (no FE build): three conditions (two at 25 Hz, one at
    23 Hz), a mission flying one of them twice, a one-condition mission, 4 sampled phase sets."""
    from hems_vibration.layouts.study import load_study, run_study
    from hems_vibration.layouts.synthetic import modal_floor
    from hems_vibration.vehicle.model_files import save_model

    d = tmp_path_factory.mktemp("mission_toy")
    doc = yaml.safe_load(DEMO.read_text())
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((DEMO.parent / s["model"]).resolve())
    save_model(d / "floor.npz", modal_floor({p["label"]: p["position"] for p in doc["cabin"]["attachment_points"]},
                                            seed=2))
    doc["vehicle"] = {"file": "floor.npz", "tow_kg": 6500, "nb_rev_hz": 25.0}
    doc["plants"] = [{"id": "nominal"}]

    def loads(fx, fy, fz, ph):
        return {"hub.fx": {"percent_tow": fx, "phase_deg": ph}, "hub.fy": {"percent_tow": fy},
                "hub.fz": {"percent_tow": fz}}

    doc["conditions"] = [
        {"id": "hover", "hub_loads": loads(1.1, 0.4, 5.0, 30.0)},
        {"id": "cruise", "hub_loads": loads(3.6, 1.4, 16.4, 0.0)},
        {"id": "slow_rotor", "nb_rev_hz": 23.0, "hub_loads": loads(2.0, 2.5, 9.0, 120.0)},
    ]
    doc["costs"] = {"table6": ["equal", "patient"],
                    "user": [{"id": "coupled", "subjects": list(VI_SUBJECTS),
                              "matrix": [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 1, 0.3, 0, 0],
                                         [0, 0, 0.3, 1, 0, 0], [0, 0, 0, 0, 2, 0.5], [0, 0, 0, 0, 0.5, 1]]}]}
    doc["robustness"] = {"phase_samples": 4, "seed": 11}
    doc["missions"] = [
        {"id": "trip", "label": "toy trip", "shift": {"missions": 3},
         "segments": [{"condition": "hover", "duration": "10m"}, {"condition": "cruise", "duration": 1500},
                      {"condition": "slow_rotor", "duration": "4m30s"}, {"condition": "hover", "duration": 90}]},
        {"id": "only_cruise", "segments": [{"condition": "cruise", "duration": "17m"}]},
    ]
    p = d / "study.yaml"
    p.write_text(yaml.safe_dump(doc))
    return run_study(load_study(p), progress=False)


def _seg(res, mission_id):
    st = res.study
    m = next(x for x in st.missions if x.mission_id == mission_id)
    cid = [c.condition_id for c in st.conditions]
    return m, [cid.index(s.condition_id) for s in m.segments], np.array([s.duration_s for s in m.segments])


def test_mission_exposure_recomputed_from_the_conditions(toy):
    """a_w,eq, VI, VI/VI0, ranking, VDV, shift A(8) and VDV from the per-condition a_w, by the formulas."""
    from hems_vibration.layouts.report import column_names

    res = toy
    m, idx, T = _seg(res, "trip")
    assert list(T) == [600.0, 1500.0, 270.0, 90.0]
    mr = res.missions["trip"]
    names = column_names(res)
    prim = list(res.primary)
    f0 = [res.study.conditions[i].freqs_hz[0] for i in idx]
    N = 3
    for case in range(res.aw.shape[2]):
        a = res.aw[0][idx, case]  # [seg x L x cols]
        # energy-equivalent a_w over the mission: sqrt(sum_i a_i^2 T_i / sum_i T_i)
        aw_eq = np.sqrt(np.einsum("slj,s->lj", a**2, T) / T.sum())
        np.testing.assert_allclose(mr.aw_eq[0, case], aw_eq, rtol=1e-13)
    for cost in res.study.costs:
        W = cost.W
        y = mr.aw_eq[0][:, :, prim]  # [case x L x n_sub]
        vi = np.einsum("cli,ij,clj->cl", y, W, y)  # VI = y_eq^T W y_eq, as for a condition
        y0 = np.sqrt(np.einsum("slj,s->lj", res.aw[0][idx, 0][:, :, prim] ** 2, T) / T.sum())
        np.testing.assert_allclose(vi[0], np.einsum("li,ij,lj->l", y0, W, y0), rtol=1e-12)
        r = mr.ranking("nominal", cost.cost_id)
        np.testing.assert_allclose(r.vi, vi[0], rtol=1e-12)
        base = vi[0, res.study.baseline]
        np.testing.assert_allclose(r.vi_norm, vi[0] / base, rtol=1e-12)
        assert list(r.order) == list(np.argsort(vi[0], kind="stable"))  # no limits: every layout feasible
        # P(best): the s-th sampled phase set of every condition together
        best = np.argmin(vi[1:], axis=1)
        np.testing.assert_allclose(r.robustness.p_best, np.bincount(best, minlength=vi.shape[1]) / (vi.shape[0] - 1))
        # exposure-weighted per-condition VI: for a diagonal W it *is* the mission VI
        seg_vi = np.array([res.ranking("nominal", res.study.conditions[i].condition_id, cost.cost_id).vi for i in idx])
        np.testing.assert_array_equal(mr.segment_vi[("nominal", cost.cost_id)], seg_vi)
        weighted = (T[:, None] * seg_vi).sum(axis=0) / T.sum()
        if cost.diagonal:
            np.testing.assert_allclose(r.vi, weighted, rtol=1e-12)
        else:
            assert not np.allclose(r.vi, weighted, rtol=1e-6)  # cross terms: y_eq^T W y_eq, not the mean VI
    # VDV: a steady Nb/rev response is a sinusoid of rms a_w; over one period T_rec = 1/f
    # VDV_rec = (integral a^4 dt)^(1/4) (here sampled at 64 points, exact for sin^4), then
    # scaled as ISO 2631-1 does, VDV_i = (VDV_rec^4 T_i / T_rec)^(1/4); mission (sum VDV_i^4)^(1/4)
    n = 64
    a0 = res.aw[0][idx, 0]  # [seg x L x cols]
    vdv_i = np.empty_like(a0)
    for s in range(len(idx)):
        fs = n * f0[s]
        sine = math.sqrt(2.0) * np.sin(2 * np.pi * np.arange(n) / n)
        vdv_rec = a0[s] * (np.sum(sine**4) / fs) ** 0.25
        vdv_i[s] = (vdv_rec**4 * T[s] / (1.0 / f0[s])) ** 0.25
    vdv = np.sum(vdv_i**4, axis=0) ** 0.25
    for j, name in enumerate(names):
        col = res.columns[j]
        if col.role == "equipment":
            assert np.all(np.isnan(mr.vdv[0, :, j])) and np.all(np.isnan(mr.shift_a8[0, :, j])), name
            continue
        np.testing.assert_allclose(mr.vdv[0, :, j], vdv[:, j], rtol=1e-12, err_msg=name)
        if col.role in ("pilot", "crew"):  # the shift: N missions a day; A(8) = sqrt(N sum a_i^2 T_i / 8 h)
            a8 = np.sqrt(N * np.einsum("sl,s->l", a0[:, :, j] ** 2, T) / EIGHT_H)
            np.testing.assert_allclose(mr.shift_a8[0, :, j], a8, rtol=1e-12, err_msg=name)
            np.testing.assert_allclose(mr.shift_vdv[0, :, j], (N * np.sum(vdv_i[:, :, j] ** 4, axis=0)) ** 0.25,
                                       rtol=1e-12, err_msg=name)
        else:  # the patient flies one mission: no daily exposure
            assert np.all(np.isnan(mr.shift_a8[0, :, j])) and np.all(np.isnan(mr.shift_vdv[0, :, j])), name


def test_condition_shares_and_drivers(toy):
    from hems_vibration.layouts.report import mission_drivers

    res = toy
    m, idx, T = _seg(res, "trip")
    mr = res.missions["trip"]
    d = mission_drivers(res, mr, "nominal", "equal")
    seg_vi = mr.segment_vi[("nominal", "equal")]
    share = T[:, None] * seg_vi / (T[:, None] * seg_vi).sum(axis=0)
    np.testing.assert_allclose(d["shares"], share, rtol=1e-13)
    r = mr.ranking("nominal", "equal")
    b, ru = int(r.order[0]), int(r.order[1])
    # the runner-up's excess per segment sums to the mission VI/VI0 difference (diagonal cost)
    assert d["margin"].sum() == pytest.approx(r.vi_norm[ru] - r.vi_norm[b], rel=1e-10)
    assert d["segment_best"] == [int(res.ranking("nominal", c, "equal").order[0]) for c in m.condition_ids]
    cum = np.cumsum(np.sort(share[:, b])[::-1])
    assert len(d["drivers"]) == int(np.searchsorted(cum, 0.8 - 1e-12)) + 1


def test_a_one_condition_mission_is_that_conditions_ranking(toy):
    res = toy
    mr = res.missions["only_cruise"]
    for cost in res.study.costs:
        a = res.ranking("nominal", "cruise", cost.cost_id)
        b = mr.ranking("nominal", cost.cost_id)
        for f in ("order", "vi", "vi_norm"):
            np.testing.assert_array_equal(getattr(b, f), getattr(a, f))
        assert b.baseline_vi == a.baseline_vi and b.best == a.best and b.sensitivity == a.sensitivity
        np.testing.assert_array_equal(b.robustness.p_best, a.robustness.p_best)
        np.testing.assert_array_equal(b.robustness.spread, a.robustness.spread)
    c = [x.condition_id for x in res.study.conditions].index("cruise")
    np.testing.assert_array_equal(mr.aw_eq[0], res.aw[0, c])


def test_mission_json_and_tables(toy, tmp_path):
    from hems_vibration.layouts.report import format_report, result_to_dict

    doc = json.loads(json.dumps(result_to_dict(toy)))
    m = next(x for x in doc["missions"] if x["id"] == "trip")
    assert [s["condition_id"] for s in m["segments"]] == ["hover", "cruise", "slow_rotor", "hover"]
    assert m["missions_per_shift"] == 3 and m["shift_s"] == 3 * 2460.0 and m["shift_roles"] == ["pilot", "crew"]
    for r in m["rankings"]:
        lib = toy.missions["trip"].ranking(r["plant_id"], r["cost_id"])
        assert [x["layout_id"] for x in r["layouts"]] == [toy.study.layouts.layout_id(int(i)) for i in lib.order]
        assert r["best_layout_id"] == r["layouts"][0]["layout_id"]
        assert all(abs(sum(x["segment_share"]) - 1) < 1e-12 for x in r["layouts"])
    for width in (80, 120):
        text = format_report(toy, width=width)
        assert max(len(ln) for ln in text.splitlines()) <= width
        assert "== mission 'trip'" in text and "which conditions drive the choice" in text
        assert "is best over the mission and in" in text


# ----------------------------------------------------------------------------- bad mission entries
def _mission_doc() -> dict:
    doc = yaml.safe_load(MISSION.read_text())
    base = MISSION.parent
    doc["cabin"] = str((base / doc["cabin"]).resolve())
    for k in ("config", "family"):
        doc["vehicle"][k] = str((base / doc["vehicle"][k]).resolve())
    doc["plants"] = [{"id": "nominal"}]
    doc["costs"] = str((base / doc["costs"]).resolve())
    doc["robustness"] = {"phase_samples": 0}
    return doc


@pytest.mark.parametrize("edit, field, needle", [
    (lambda s: s[1].update(altitude_m=500), "missions[0].segments[1].altitude_m", "unknown field 'altitude_m'"),
    (lambda s: s[3].update(gross_weight_kg=6600), "missions[0].segments[3].gross_weight_kg",
     "6600 kg is outside the grid range [5700, 6500] kg"),
    (lambda s: s[3].update(airspeed_m_s=95), "missions[0].segments[3].airspeed_m_s", "95 m/s is outside the range"),
    (lambda s: s[2].update(rotor_speed_rpm=320), "missions[0].segments[2].rotor_speed_rpm",
     "320 rpm is outside the range"),
    (lambda s: s[4].update(duration=-60), "missions[0].segments[4].duration", "must be > 0, got -60"),
    (lambda s: s[4].update(duration="-3m"), "missions[0].segments[4].duration", "not a duration: '-3m'"),
    (lambda s: s.append({"condition": "cruse", "duration": "1m"}), "missions[0].segments[7].condition",
     "unknown condition 'cruse'"),
    (lambda s: s[0].update(hub_load_fraction=1.5), "missions[0].segments[0].hub_load_fraction", "got 1.5"),
])
def test_bad_mission_entries_name_file_field_and_value(edit, field, needle, tmp_path, capsys):
    doc = _mission_doc()
    edit(doc["missions"][0]["segments"])
    p = tmp_path / "bad_mission.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert main(["rank", "--config", str(p), "--quiet", "--executor", "serial"]) == 2
    err = capsys.readouterr().err
    assert f"{p}: {field}: " in err and needle in err, err


# ----------------------------------------------------------------------------- the shipped HEMS mission
@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    out = tmp_path_factory.mktemp("hems_mission")
    return out


def test_shipped_hems_mission_ranks_and_reads_in_80_columns(shipped, monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "80")
    js = shipped / "m.json"
    assert main(["rank", "--config", str(MISSION), "--executor", "serial", "--costs", "equal",
                 "--phase-samples", "8", "--top", "4", "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert max(len(ln) for ln in text.splitlines()) <= 80
    doc = json.loads(js.read_text())
    cond = {c["id"]: c for c in doc["conditions"]}
    assert list(cond) == ["startup", "hover_lift", "transition", "cruise", "approach", "hover_land", "shutdown"]
    assert cond["startup"]["flight"]["on_ground"] and cond["startup"]["flight"]["hub_load_fraction"] == 0.15
    assert cond["cruise"]["freqs_hz"] == [pytest.approx(5 * 294 / 60)]  # 98 % NR
    (m,) = doc["missions"]
    assert m["id"] == "hems" and m["missions_per_shift"] == 4
    assert {(r["plant_id"], r["cost_id"]) for r in m["rankings"]} == {("nominal", "equal"), ("modified", "equal")}
    for r in m["rankings"]:
        assert r["driving_segments"] and r["summary"].startswith(f"{r['best_layout_id']} is best over the mission")
    assert "== mission 'hems'" in text and "beside: VI/VI0 in each condition" in text
    assert "shift of 4 missions" in text


def test_a_family_point_at_vne_and_full_weight_is_the_table5_condition(tmp_path):
    """The family's ROM at 6500 kg and its loads at VNE are the shipped cruise condition's."""
    from hems_vibration.layouts.study import load_study, run_study

    doc = _mission_doc()
    doc["conditions"] = yaml.safe_load(DEMO.read_text())["conditions"]
    doc["missions"][0]["segments"] = [{"id": "vne", "airspeed_m_s": 80, "rotor_speed_rpm": 300,
                                       "gross_weight_kg": 6500, "duration": "1m"}]
    p = tmp_path / "vne.yaml"
    p.write_text(yaml.safe_dump(doc))
    res = run_study(load_study(p), progress=False)
    np.testing.assert_allclose(res.aw[0, 1], res.aw[0, 0], rtol=1e-9)


def test_conditions_option_needs_the_missions_conditions(capsys):
    assert main(["rank", "--config", str(MISSION), "--conditions", "cruise", "--quiet", "--executor", "serial"]) == 2
    assert "mission 'hems' needs condition 'startup'" in capsys.readouterr().err


def test_the_family_is_kept_on_disk_and_read_back_bit_for_bit(tmp_path, monkeypatch):
    from hems_vibration import disk_cache
    from hems_vibration.graph_core import models as gm
    from hems_vibration.vehicle import demo_family as df

    monkeypatch.setenv(disk_cache.CACHE_ENV, str(tmp_path))
    gm._cached_family.cache_clear()
    built = gm.cached_demo_family()
    assert len(list(tmp_path.glob("demo_family-*.pickle"))) == 1
    gm._cached_family.cache_clear()
    monkeypatch.setattr(df, "load_demo_family", lambda *a, **k: pytest.fail("rebuilt despite the cache"))
    read = gm.cached_demo_family()
    gm._cached_family.cache_clear()
    assert read is not built
    for a in ("omega2", "damping_rate", "input_shapes", "output_shapes"):
        np.testing.assert_array_equal(getattr(read.rom, a), getattr(built.rom, a))
    assert read.schedule_fraction == built.schedule_fraction
