"""``hems-vibration rank``: tables, JSON/CSV, figures, bad input; once as a real subprocess."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "config" / "cabin" / "demo_cabin.yaml"
EXE = Path(sys.executable).parent / "hems-vibration"


@pytest.fixture(scope="module")
def ranked(tmp_path_factory):
    out = tmp_path_factory.mktemp("rank")
    rc = main(["rank", "--config", str(DEMO), "--executor", "serial", "--phase-samples", "16", "--quiet",
               "--json", str(out / "r.json"), "--csv", str(out / "r.csv"), "--png-dir", str(out / "png")])
    assert rc == 0
    return out, json.loads((out / "r.json").read_text())


def test_json_holds_every_plant_and_cost_ranked_best_first(ranked):
    _, doc = ranked
    costs = [c["id"] for c in doc["costs"]]
    assert costs[:4] == ["equal", "patient", "two_crew", "equipment"]
    assert len(doc["rankings"]) == 2 * len(costs)
    assert doc["baseline_layout_id"] == "L1"
    for r in doc["rankings"]:
        rows = r["layouts"]
        assert len(rows) == 8 and [x["rank"] for x in rows] == list(range(1, 9))
        vi = [x["vi_normalized"] for x in rows]
        assert vi == sorted(vi)
        assert rows[0]["layout_id"] == r["best_layout_id"]
        assert abs(sum(x["p_best"] for x in rows) - 1.0) < 1e-12
        for x in rows:
            assert set(x["aw"]) == {"pilot1", "pilot2", "crew1", "crew2", "patient", "patient.head(Wj)", "equipment"}
        if r["plant_id"] == "nominal":
            base = next(x for x in rows if x["layout_id"] == "L1")
            assert base["vi_normalized"] == pytest.approx(1.0, rel=1e-14)
    # VI = y^T W y of the reported a_w
    for r in doc["rankings"]:
        W = np.array(next(c["W"] for c in doc["costs"] if c["id"] == r["cost_id"]))
        for x in r["layouts"]:
            y = np.array([x["aw"][s] for s in ("pilot1", "pilot2", "crew1", "crew2", "patient", "equipment")])
            assert x["vi"] == pytest.approx(float(y @ W @ y), rel=1e-12)


def test_json_equals_the_library_result(ranked):
    from hems_vibration.layouts.study import load_study, run_study

    _, doc = ranked
    res = run_study(load_study(DEMO), phase_samples=16, progress=False)
    for r in doc["rankings"]:
        lib = res.ranking(r["plant_id"], r["condition_id"], r["cost_id"])
        got = {x["layout_id"]: x["vi"] for x in r["layouts"]}
        for i in range(8):
            assert got[f"L{i + 1}"] == lib.vi[i]


def test_csv_and_figures(ranked):
    out, doc = ranked
    with (out / "r.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(doc["rankings"]) * 8
    first = doc["rankings"][0]["layouts"][0]
    row = rows[0]
    assert row["layout_id"] == first["layout_id"] and float(row["vi"]) == first["vi"]
    assert row["loc:patient"] == first["locations"]["patient"]
    for name in ("vi_per_layout", "best_per_cost", "cabin_best", "floor_map"):
        png = out / "png" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_terminal_table(capsys):
    rc = main(["rank", "--config", str(DEMO), "--executor", "serial", "--costs", "equal", "--plants", "modified",
               "--phase-samples", "0", "--top", "3"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "plant 'nominal'" in text and "plant 'modified'" in text  # the nominal plant always normalises
    assert "cost 'equal'" in text and "cost 'patient'" not in text
    assert "... 5 more layouts" in text
    assert "sensitivity:" in text and "patient.head(Wj)" in text


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--config", "/nonexistent/cabin.yaml"], "does not exist"),
        (["--costs", "cheap"], "--costs: unknown id 'cheap'"),
        (["--baseline", "L99"], "there are 8 layouts"),
        (["--phase-samples", "-1"], "--phase-samples must be >= 0"),
    ],
)
def test_bad_input_exits_2_with_a_named_error(args, needle, capsys):
    cfg = [] if args[0] == "--config" else ["--config", str(DEMO)]
    assert main(["rank", *cfg, *args, "--quiet", "--executor", "serial"]) == 2
    assert needle in capsys.readouterr().err


def test_bad_study_file_names_file_field_and_value(tmp_path, capsys):
    doc = yaml.safe_load(DEMO.read_text())
    base = DEMO.parent
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((base / s["model"]).resolve())
    doc["vehicle"]["config"] = str((base / doc["vehicle"]["config"]).resolve())
    doc["plants"][1]["absorbers"]["model"] = str((base / doc["plants"][1]["absorbers"]["model"]).resolve())
    doc["costs"] = str((base / doc["costs"]).resolve())
    doc["conditions"][0]["hub_loads"]["hub.fz"]["percent_tow"] = "a lot"
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert main(["rank", "--config", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and "conditions[0].hub_loads.hub.fz.percent_tow: must be a number, got 'a lot'" in err


def test_rank_as_a_subprocess(tmp_path):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    out = tmp_path / "r.json"
    proc = subprocess.run([str(EXE), "rank", "--config", str(DEMO), "--costs", "equal", "--phase-samples", "0",
                           "--json", str(out)], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "plant 'modified'" in proc.stdout and f"wrote {out}" in proc.stdout
    assert json.loads(out.read_text())["rankings"][0]["best_layout_id"].startswith("L")


def test_rank_on_a_users_vehicle_model_file(tmp_path, capsys):
    """A study on a vehicle model file (.npz + YAML sidecar) instead of the demo helicopter."""
    from hems_vibration.layouts.synthetic import modal_floor
    from hems_vibration.vehicle.model_files import save_model

    doc = yaml.safe_load(DEMO.read_text())
    base = DEMO.parent
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((base / s["model"]).resolve())
    positions = {p["label"]: p["position"] for p in doc["cabin"]["attachment_points"]}
    save_model(tmp_path / "floor.npz", modal_floor(positions, seed=2))
    doc["vehicle"] = {"file": "floor.npz", "tow_kg": 6500, "nb_rev_hz": 25.0}
    doc["plants"] = [{"id": "nominal"}]
    doc["costs"] = str((base / doc["costs"]).resolve())
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert main(["rank", "--config", str(p), "--executor", "serial", "--phase-samples", "0", "--costs", "equal",
                 "--json", str(tmp_path / "r.json"), "--quiet"]) == 0
    r = json.loads((tmp_path / "r.json").read_text())["rankings"]
    assert len(r) == 1 and len(r[0]["layouts"]) == 8


def test_limits_from_the_study_file_flag_and_demote_layouts(tmp_path):
    doc = yaml.safe_load(DEMO.read_text())
    base = DEMO.parent
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((base / s["model"]).resolve())
    doc["vehicle"]["config"] = str((base / doc["vehicle"]["config"]).resolve())
    doc["plants"] = [{"id": "nominal"}]
    doc["costs"] = str((base / doc["costs"]).resolve())
    doc["limits"] = [{"who": "patient", "output": "head.z:acc", "aw_max": 0.1}]  # m/s^2, Wj
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert main(["rank", "--config", str(p), "--executor", "serial", "--phase-samples", "0", "--costs", "two_crew",
                 "--json", str(tmp_path / "r.json"), "--quiet"]) == 0
    rows = json.loads((tmp_path / "r.json").read_text())["rankings"][0]["layouts"]
    bad = [x for x in rows if x["aw"]["patient.head(Wj)"] > 0.1]
    assert bad and all(not x["feasible"] and x["violated_limits"] for x in bad)
    assert all(x["feasible"] for x in rows if x["aw"]["patient.head(Wj)"] <= 0.1)
    feasible_first = [x["feasible"] for x in rows]
    assert feasible_first == sorted(feasible_first, reverse=True)  # infeasible ones last
