"""Rule-based layout enumeration on the demo cabin (docs/layouts.md)."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.errors import InputError
from hems_vibration.layouts.cabin import Rule, load_cabin
from hems_vibration.layouts.enumerate import (
    InfeasibleRulesError,
    _canonical_key,
    candidate_placements,
    check_layout,
    count_layouts,
    enumerate_layouts,
)

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "config" / "cabin" / "demo_cabin.yaml"

# The paper's eight candidates as docs/layouts.md reads the rules, derived by
# hand: stretcher in any row 2..5 with the head on either side; the equipment on
# the head's side, fore/aft of the head (the only way that stays in the cabin);
# the crew on the two remaining points adjacent to it and to each other.
EXPECTED = [
    {"patient": ("2L", "2R"), "equipment": ("3L", "4L"), "crew": {"3R", "4R"}},
    {"patient": ("2R", "2L"), "equipment": ("3R", "4R"), "crew": {"3L", "4L"}},
    {"patient": ("3L", "3R"), "equipment": ("4L", "5L"), "crew": {"4R", "5R"}},
    {"patient": ("3R", "3L"), "equipment": ("4R", "5R"), "crew": {"4L", "5L"}},
    {"patient": ("4L", "4R"), "equipment": ("2L", "3L"), "crew": {"2R", "3R"}},
    {"patient": ("4R", "4L"), "equipment": ("2R", "3R"), "crew": {"2L", "3L"}},
    {"patient": ("5L", "5R"), "equipment": ("3L", "4L"), "crew": {"3R", "4R"}},
    {"patient": ("5R", "5L"), "equipment": ("3R", "4R"), "crew": {"3L", "4L"}},
]


@pytest.fixture(scope="module")
def cabin():
    return load_cabin(DEMO)


def _as_sets(layouts):
    out = set()
    for lay in layouts:
        pl = dict(lay.placements)
        out.add((pl["pilot1"], pl["pilot2"], pl["patient"], tuple(sorted(pl["equipment"])),
                 frozenset(pl["crew1"] + pl["crew2"])))
    return out


def _brute_force(cabin):
    """Independent reference: every combination of mount-valid placements that the
    scalar checker accepts (fixed subjects only tried at their fixed points)."""
    fixed = {s: pts for r in cabin.rules if r.kind == "fixed" for s, pts in r.placements}
    domains = []
    for spec in cabin.subjects:
        cands = candidate_placements(cabin, spec)
        if spec.subject_id in fixed:
            cands = [c for c in cands if set(c) == set(fixed[spec.subject_id])]
        domains.append(cands)
    found = set()
    for combo in itertools.product(*domains):
        pl = dict(zip(cabin.subject_ids, combo))
        if not check_layout(cabin, pl):
            found.add(_canonical_key(cabin, pl))
    return found


def _keys(cabin, ls):
    return {_canonical_key(cabin, dict(lay.placements)) for lay in ls}


def test_demo_rules_yield_the_papers_eight_layouts(cabin):
    ls = enumerate_layouts(cabin)
    assert len(ls) == 8
    expected = {(("1L",), ("1R",), e["patient"], e["equipment"], frozenset(e["crew"])) for e in EXPECTED}
    assert _as_sets(ls) == expected
    for lay in ls:
        assert check_layout(cabin, dict(lay.placements)) == [], lay.describe()
    # numbering: by stretcher row, head on L first
    assert [ls.layout(i).points("patient") for i in range(8)] == [e["patient"] for e in EXPECTED]
    assert _keys(cabin, ls) == _brute_force(cabin)


def test_layout_is_a_set_of_crew_placements(cabin):
    ls = enumerate_layouts(cabin)
    # each crew pair appears once, with crew1 on the lower-numbered point
    labels = cabin.labels
    for lay in ls:
        assert labels.index(lay.points("crew1")[0]) < labels.index(lay.points("crew2")[0])
    ordered = dataclasses.replace(cabin, interchangeable=())
    assert count_layouts(ordered) == 16


@pytest.mark.parametrize(
    "rule_id", ["pilots_fixed", "one_subject_per_point", "equipment_at_patient_head", "crew_at_equipment",
                "crew_together"]
)
def test_removing_a_rule_grows_the_set(cabin, rule_id):
    base = _keys(cabin, enumerate_layouts(cabin))
    relaxed = cabin.without_rule(rule_id)
    ls = enumerate_layouts(relaxed)
    keys = _keys(relaxed, ls)
    assert len(ls) > 8 and base < keys
    assert len(keys) == len(ls)  # no duplicates
    for lay in ls:
        assert check_layout(relaxed, dict(lay.placements)) == []
    if rule_id != "pilots_fixed":  # brute force stays small while the pilots are fixed
        assert keys == _brute_force(relaxed)


def test_impossible_rule_is_named(cabin):
    extra = Rule(rule_id="crew_next_to_pilot", kind="adjacent", where="test: rules[5]",
                 subjects=("crew1", "crew2"), target="pilot1")
    bad = cabin.with_rules(cabin.rules + (extra,))
    with pytest.raises(InfeasibleRulesError, match="crew_next_to_pilot") as err:
        enumerate_layouts(bad)
    assert err.value.rule is extra
    assert "together with the rules before it" in str(err.value)
    # the same rule first: it is feasible alone, so the later rule that empties the set is named
    reordered = cabin.with_rules((extra,) + cabin.rules)
    with pytest.raises(InfeasibleRulesError) as err2:
        enumerate_layouts(reordered)
    assert err2.value.rule is not None and err2.value.rule.rule_id != "crew_next_to_pilot"


def test_rule_impossible_on_its_own_is_named(cabin):
    extra = Rule(rule_id="no_stretcher_anywhere", kind="forbidden", where="test: rules[5]",
                 subjects=("patient",), points=cabin.labels)
    with pytest.raises(InfeasibleRulesError, match="no_stretcher_anywhere.*even on its own"):
        enumerate_layouts(cabin.with_rules(cabin.rules + (extra,)))


def _write(tmp_path, mutate):
    doc = yaml.safe_load(DEMO.read_text())
    subj_dir = DEMO.parent.parent / "subjects"
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((DEMO.parent / s["model"]).resolve())
    mutate(doc["cabin"])
    p = tmp_path / "cabin.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert subj_dir.is_dir()
    return p


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda c: c["rules"][0]["placements"].update(pilot1="9L"), "rules[0].placements.pilot1: unknown attachment point '9L'"),
        (lambda c: c["rules"][3].update(to="doctor"), "rules[3].to: unknown subject 'doctor'"),
        (lambda c: c["subjects"][4].update(mount="diagonal"), "subjects[4].mount: unknown mounting pattern 'diagonal'"),
        (lambda c: c["attachment_points"][3].update(label="2L"), "attachment_points[3].label: duplicate attachment point '2L'"),
        (lambda c: c["attachment_points"][0].update(side="C"), "attachment_points[0].side: side 'C'"),
        (lambda c: c["rules"][2].update(part="knees"), "rules[2].part: subject 'patient' has no part 'knees'"),
        (lambda c: c["rules"][4].update(subjects=["crew1", "equipment"]), "names ['crew1'] in 'subjects'"),
        (lambda c: c["rules"][1].update(type="sometimes"), "rules[1].type: unknown rule type 'sometimes'"),
        (lambda c: c["subjects"][0].update(model="nope.yaml"), "subjects[0].model: model parameter file 'nope.yaml'"),
        (lambda c: c["rules"][2].update(points=["2L"]), "rules[2].points: field 'points' does not apply"),
    ],
)
def test_bad_cabin_files_name_file_field_and_value(tmp_path, mutate, needle):
    p = _write(tmp_path, mutate)
    with pytest.raises(InputError) as err:
        load_cabin(p)
    assert str(p) in str(err.value)
    assert needle in str(err.value)


def test_large_generated_cabin_matches_scalar_checker(tmp_path):
    from hems_vibration.layouts.synthetic import generated_cabin

    m = str((DEMO.parent / "../subjects").resolve())
    models = {r: str(next(Path(m).glob("*.yaml"))) for r in ("pilot", "crew", "patient", "equipment")}
    cab = load_cabin(generated_cabin(tmp_path / "gen.yaml", models, n_rows=5, crew_pairs=2))
    ls = enumerate_layouts(cab, max_cells=5000)  # small chunks: exercises the depth-first split
    assert len(ls) > 100
    assert np.array_equal(ls.choice, enumerate_layouts(cab).choice)
    rng = np.random.default_rng(0)
    for i in rng.choice(len(ls), size=50, replace=False):
        assert check_layout(cab, dict(ls.layout(int(i)).placements)) == []
    assert len(_keys(cab, ls)) == len(ls)
