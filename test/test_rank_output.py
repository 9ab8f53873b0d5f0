"""What a user reads from ``rank`` and ``weightings``: terminal tables that fit
80 and 120 columns and whose every number is the JSON/CSV one, headers that
mean one thing per table, and figures checked through their matplotlib
artists (whisker extents, P(best) texts, labels inside the axes and clear of
the subjects, the REP 103 y axis, label contrast on the floor map)."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.cli import main
from hems_vibration.tables import Column, Table, render, split_to_width

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "config" / "cabin" / "demo_cabin.yaml"
ANSI = re.compile(r"\x1b\[")
RULE = re.compile(r"^-+$")
HEADING = re.compile(r"== plant '([^']+)' .*?condition '([^']+)', cost '([^']+)'", re.S)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The demo study once (8 phase sets), its JSON and CSV as the command writes them."""
    from hems_vibration.layouts.report import write_csv, write_json
    from hems_vibration.layouts.study import load_study, run_study

    out = tmp_path_factory.mktemp("rank_output")
    res = run_study(load_study(DEMO), phase_samples=8, progress=False)
    write_json(res, out / "r.json")
    write_csv(res, out / "r.csv")
    doc = json.loads((out / "r.json").read_text())
    with (out / "r.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return res, doc, rows


def _parse(text: str) -> list[dict]:
    """Every table of the plain-text report: its ranking (from the heading above
    it), its two header lines, and its rows as whitespace-split cells."""
    lines = text.splitlines()
    out = []
    key = None
    for k, line in enumerate(lines):
        if line.startswith("== plant"):
            m = HEADING.search(line + " " + lines[k + 1])
            key = m.groups()
        if not RULE.match(line):
            continue
        h1, h2 = lines[k - 2].split(), lines[k - 1].split()
        rows = []
        for row in lines[k + 1:]:
            if not row.strip() or row.startswith(("flags:", "...")):
                break
            rows.append(row.split())
        out.append({"key": key, "h1": h1, "h2": h2, "rows": rows, "title_line": lines[k - 3]})
    return out


@pytest.mark.parametrize("width", [80, 120])
def test_report_fits_the_width_and_every_number_is_the_json_one(study, width):
    from hems_vibration.layouts.report import column_names, format_report

    res, doc, csv_rows = study
    text = format_report(res, top=None, width=width)
    assert not ANSI.search(text)
    too_long = [ln for ln in text.splitlines() if len(ln) > width]
    assert not too_long, too_long
    rankings = {(r["plant_id"], r["condition_id"], r["cost_id"]): r for r in doc["rankings"]}
    by_csv = {(r["plant_id"], r["condition_id"], r["cost_id"], r["layout_id"]): r for r in csv_rows}
    names = column_names(res)
    seen = {"ranking": set(), "where": set(), "aw": {}, "sens": set()}
    tables = _parse(text)
    assert tables
    for t in tables:
        r = rankings[t["key"]]
        layouts = {x["layout_id"]: x for x in r["layouts"]}
        h1, h2 = t["h1"], t["h2"]
        if h2[:1] == ["group"]:  # sensitivity: one row per group
            assert h1 == ["factor", "factor", "best", "best"] and h2 == ["group", "low", "high", "below", "above"]
            sens = {s["group"]: s for s in r["sensitivity"]}
            for g, lo, hi, below, above in t["rows"]:
                s = sens[g]
                assert lo == f"{s['factor_low']:.3g}"
                assert hi == ("inf" if s["factor_high"] is None else f"{s['factor_high']:.3g}")
                assert below == (s["layout_below"] or "-") and above == (s["layout_above"] or "-")
            seen["sens"].add(t["key"])
            continue
        assert h2[:2] == ["rank", "layout"]  # every part keyed by rank and layout
        quantities = h2[2:]
        assert [int(row[0]) for row in t["rows"]] == list(range(1, len(t["rows"]) + 1))
        for row in t["rows"]:
            x = layouts[row[1]]
            assert x["rank"] == int(row[0])
        if quantities[0] == "VI/VI0":  # the ranking: VI/VI0, P(best), p5, p95, flags
            assert h1 == ["VI/VI0", "VI/VI0"] and quantities == ["VI/VI0", "P(best)", "p5", "p95", "flags"]
            for row in t["rows"]:
                x = layouts[row[1]]
                c = by_csv[(*t["key"], row[1])]
                assert row[2] == f"{x['vi_normalized']:.4f}" == f"{float(c['vi_normalized']):.4f}"
                assert row[3] == f"{x['p_best']:.3f}" == f"{float(c['p_best']):.3f}"
                assert row[4] == f"{x['vi_normalized_spread']['p5']:.3f}"
                assert row[5] == f"{x['vi_normalized_spread']['p95']:.3f}"
                flags = set(row[6].split(",")) if len(row) > 6 else set()
                assert flags == {f for f, on in (("pareto", x["pareto"]), ("LIMIT", not x["feasible"])) if on}
            seen["ranking"].add(t["key"])
        elif set(quantities) <= {"point", "points"}:  # where each subject sits
            assert "attachment points" in t["title_line"]
            for j, head in enumerate(h1):
                for row in t["rows"]:
                    x = layouts[row[1]]
                    want = "+".join(x["locations"][m] for m in head.split("+"))
                    assert row[2 + j] == want
                    assert all(by_csv[(*t["key"], row[1])][f"loc:{m}"] in row[2 + j] for m in head.split("+"))
            seen["where"].add(t["key"])
        else:  # a_w, and nothing else, in every column of the table
            assert set(quantities) == {"a_w"}, quantities
            assert set(h1) <= set(names)
            for j, head in enumerate(h1):
                for row in t["rows"]:
                    x = layouts[row[1]]
                    c = by_csv[(*t["key"], row[1])]
                    assert row[2 + j] == f"{x['aw'][head]:.4f}" == f"{float(c[f'aw:{head}']):.4f}"
                seen["aw"].setdefault(t["key"], []).append(head)
    for kind in ("ranking", "where", "sens"):
        assert seen[kind] == set(rankings), kind
    # every rating column once per ranking, over the parts of its split a_w table
    assert all(cols == names for cols in seen["aw"].values()) and set(seen["aw"]) == set(rankings)
    n_aw_parts = len([t for t in tables if t["h2"][2:3] == ["a_w"]]) // len(rankings)
    assert n_aw_parts == (2 if width == 80 else 1)  # split at 80 columns, whole at 120
    for r in rankings.values():
        assert f"VI0 = {r['baseline_vi']:.4g} m^2/s^4" in text


def test_rank_command_output_fits_columns_and_has_no_ansi(monkeypatch, capsys):
    monkeypatch.setenv("COLUMNS", "80")
    monkeypatch.setenv("FORCE_COLOR", "1")  # not a TTY: still plain text
    assert main(["rank", "--config", str(DEMO), "--executor", "serial", "--costs", "equal", "--phase-samples", "4",
                 "--top", "3"]) == 0
    out = capsys.readouterr().out
    assert not ANSI.search(out)
    assert max(len(ln) for ln in out.splitlines()) <= 80
    tables = _parse(out)
    assert {t["key"][0] for t in tables} == {"nominal", "modified"}
    assert all(len(t["rows"]) == 3 for t in tables if t["h2"][:1] == ["rank"])
    assert out.count("... 5 more layouts") >= 2


def test_weightings_columns_are_separated(monkeypatch, capsys):
    from hems_vibration.bands import band_centres
    from hems_vibration.weighting import WEIGHTINGS, frequency_response

    from hems_vibration.commands.weightings import factor_table

    # the command once (its digital-error table is slow), the factor table alone at 120 columns
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["weightings", "--sample-rate", "4000"]) == 0
    for width, out in ((80, capsys.readouterr().out), (120, render([factor_table()], 120))):
        assert max(len(ln) for ln in out.splitlines()) <= width and not ANSI.search(out)
        lines = out.splitlines()
        got: dict[str, list[float]] = {}
        for k, line in enumerate(lines):
            if RULE.match(line) and lines[k - 1].startswith("f (Hz)"):
                head = lines[k - 1].split()[2:]
                rows = [ln.split() for ln in lines[k + 1:k + 1 + 37]]
                assert all(len(r) == 1 + len(head) for r in rows)  # one token per column: never run together
                for j, n in enumerate(head):
                    got[n] = [float(r[1 + j]) for r in rows]
        assert list(got) == list(WEIGHTINGS)
        f = band_centres(-10, 26)
        for n, vals in got.items():
            np.testing.assert_allclose(vals, np.abs(frequency_response(n, f)), rtol=5e-4)


# ---------------------------------------------------------------- the table helper
def _table(n_cols: int, cell: str = "0.0123", keys: int = 2) -> Table:
    cols = (Column("rank"), Column("layout", "left")) + tuple(Column(f"s{i}\na_w") for i in range(n_cols))
    rows = tuple((str(r), f"L{r}") + tuple(cell for _ in range(n_cols)) for r in range(1, 4))
    return Table("a_w (m/s^2)", cols, rows, keys=keys, caption="note")


@pytest.mark.parametrize("width", [40, 80, 100, 120])
def test_split_keeps_keys_order_and_width(width):
    t = _table(25)
    parts = split_to_width(t, width)
    assert len(parts) > 1 and all(p.title == f"a_w (m/s^2) ({i + 1} of {len(parts)})" for i, p in enumerate(parts))
    assert [c for p in parts for c in p.columns[2:]] == list(t.columns[2:])
    assert all(p.columns[:2] == t.columns[:2] for p in parts)
    assert [p.caption for p in parts] == [""] * (len(parts) - 1) + ["note"]
    sizes = [len(p.columns) - 2 for p in parts]
    assert max(sizes) - min(sizes) <= 1  # columns shared evenly
    text = render([t], width)
    assert max(len(ln) for ln in text.splitlines()) <= width
    assert text.count("0.0123") == 3 * 25  # no cell cut or wrapped


@pytest.mark.parametrize("seed", range(6))
def test_split_uses_the_rendered_width(seed):
    """A table exactly as wide as its rendering is whole at that width and split one column narrower."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    heads = [("q" * int(rng.integers(1, 9))) + ("\nm/s²" if rng.random() < 0.5 else "") for _ in range(n)]
    cols = (Column("rank"),) + tuple(Column(h, "left" if rng.random() < 0.5 else "right") for h in heads)
    rows = tuple((str(r),) + tuple("7" * int(rng.integers(1, 12)) for _ in range(n)) for r in range(4))
    t = Table("t", cols, rows, keys=1)
    wide = max(len(ln) for ln in render([t], 1000).splitlines()[1:])
    assert len(split_to_width(t, wide)) == 1 and len(split_to_width(t, wide - 1)) > 1


def test_a_column_wider_than_the_terminal_is_kept_whole():
    t = _table(2, cell="x" * 70)
    text = render([t], 40)
    assert text.count("x" * 70) == 6


def test_colour_only_when_asked():
    t = _table(3)
    assert ANSI.search(render([t], 80, color=True))
    assert not ANSI.search(render([t], 80, color=False))


def test_print_blocks_width_from_columns(monkeypatch):
    from hems_vibration.tables import print_blocks

    buf = io.StringIO()
    monkeypatch.setenv("COLUMNS", "not-a-number")
    print_blocks([_table(30)], buf)  # falls back to 100
    assert max(len(ln) for ln in buf.getvalue().splitlines()) <= 100
    monkeypatch.setenv("COLUMNS", "60")
    buf = io.StringIO()
    print_blocks([_table(30)], buf)
    assert max(len(ln) for ln in buf.getvalue().splitlines()) <= 60


# ---------------------------------------------------------------- figures
def _wcag_contrast(c1, c2) -> float:
    def lum(c):
        c = np.asarray(c[:3], dtype=float)
        c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

    a, b = sorted((lum(c1), lum(c2)), reverse=True)
    return (a + 0.05) / (b + 0.05)


def _inside(bb, box, tol=0.5) -> bool:
    return bb.x0 >= box.x0 - tol and bb.x1 <= box.x1 + tol and bb.y0 >= box.y0 - tol and bb.y1 <= box.y1 + tol


def _texts_inside_axes(fig):
    fig.canvas.draw()
    ren = fig.canvas.get_renderer()
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        box = ax.get_window_extent(ren)
        for t in ax.texts:
            if t.get_text():
                assert _inside(t.get_window_extent(ren), box), (t.get_text(), ax.get_title())
    return ren


def test_vi_per_layout_whiskers_are_p5_p95_and_p_best_is_written(study):
    from hems_vibration.layouts.figures import vi_per_layout_figure

    res, doc, _ = study
    fig = vi_per_layout_figure(res)
    _texts_inside_axes(fig)
    ax, ax_p = fig.axes[0], fig.axes[1]
    for plant in ("nominal", "modified"):
        r = next(x for x in doc["rankings"] if (x["plant_id"], x["cost_id"]) == (plant, "equal"))
        by_id = {x["layout_id"]: x for x in r["layouts"]}
        ids = [f"L{i + 1}" for i in range(8)]
        segs = [c for c in ax.collections if c.get_gid() == f"p5-p95:{plant}"]
        assert len(segs) == 1
        seg = sorted(segs[0].get_segments(), key=lambda s: s[0][0])
        assert len(seg) == 8
        for lid, s in zip(ids, seg):
            lo, hi = sorted((s[0][1], s[1][1]))
            assert lo == pytest.approx(by_id[lid]["vi_normalized_spread"]["p5"], rel=1e-12)
            assert hi == pytest.approx(by_id[lid]["vi_normalized_spread"]["p95"], rel=1e-12)
            assert s[0][0] == s[1][0]  # vertical
        texts = sorted((t for t in ax_p.texts if t.get_gid() == f"p_best:{plant}"), key=lambda t: t.xy[0])
        assert [t.get_text() for t in texts] == [f"{by_id[lid]['p_best']:.2f}" for lid in ids]
        assert any(abs(t.xy[0] - s[0][0]) < 1e-12 for t, s in zip(texts, seg))  # P(best) above its layout
    assert "P(best)" in ax_p.get_ylabel()


def _cabin_points():
    return {p["label"]: p["position"] for p in yaml.safe_load(DEMO.read_text())["cabin"]["attachment_points"]}


def test_cabin_best_labels_are_visible_and_left_is_plus_y(study):
    from hems_vibration.layouts.figures import cabin_best_figure

    res, doc, _ = study
    fig = cabin_best_figure(res)
    ren = _texts_inside_axes(fig)
    pts = _cabin_points()
    for ax in fig.axes:
        # REP 103: +y is the left side; the horizontal axis is y, drawn decreasing to the right
        assert ax.xaxis_inverted() and "+y = left" in ax.get_xlabel()
        left = ax.transData.transform((0.9, 0.0))[0]
        right = ax.transData.transform((-0.9, 0.0))[0]
        assert left < right
        # the markers sit at (y, x) of the study file's points
        offs = ax.collections[0].get_offsets()
        np.testing.assert_allclose(sorted(map(tuple, offs)), sorted((p[1], p[0]) for p in pts.values()))
        subjects = [p for p in ax.patches if str(p.get_gid()).startswith("subject:")]
        assert len(subjects) == 6
        boxes = {p.get_gid(): p.get_window_extent(ren) for p in subjects}
        labels = {t.get_gid()[6:]: t for t in ax.texts if str(t.get_gid()).startswith("point:")}
        assert set(labels) == set(pts)
        for lab, t in labels.items():
            bb = t.get_window_extent(ren)
            hidden = [g for g, b in boxes.items() if bb.overlaps(b)]
            assert not hidden, (lab, hidden)
            # a left (+y) point's label is on the left half of the plot
            mid = ax.get_window_extent(ren).x0 + ax.get_window_extent(ren).width / 2
            assert (bb.x1 < mid) == (pts[lab][1] > 0)
        head = [t for t in ax.texts if t.get_gid() == "end:patient:head"]
        assert len(head) == 1 and head[0].get_text() == "head"
        assert _inside(head[0].get_window_extent(ren), boxes["subject:patient"])


def test_floor_map_values_readable_on_their_colour(study):
    import matplotlib

    from hems_vibration.layouts.figures import floor_map_figure

    res, doc, _ = study
    fig = floor_map_figure(res)
    _texts_inside_axes(fig)
    acc = doc["free_floor_acc"]
    vmax = max(v[0] for p in acc.values() for c in p.values() for v in c.values())
    viridis = matplotlib.colormaps["viridis"]
    plants = [p["id"] for p in doc["plants"]]
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(axes) == len(plants)
    for ax, plant in zip(axes, plants):
        vals = acc[plant]["cruise"]
        texts = {t.get_gid()[6:]: t for t in ax.texts if str(t.get_gid()).startswith("value:")}
        assert set(texts) == set(vals)
        for lab, t in texts.items():
            assert t.get_text() == f"{vals[lab][0]:.2f}"
            bg = viridis(vals[lab][0] / vmax)
            ratio = _wcag_contrast(matplotlib.colors.to_rgb(t.get_color()), bg)
            assert ratio >= 4.5, (plant, lab, t.get_color(), ratio)
    # the case: the largest value sits on yellow and must be dark text
    top = max(((p, lab) for p in plants for lab in acc[p]["cruise"]), key=lambda k: acc[k[0]]["cruise"][k[1]][0])
    t = next(t for ax, p in zip(axes, plants) if p == top[0] for t in ax.texts if t.get_gid() == f"value:{top[1]}")
    assert matplotlib.colors.to_rgb(t.get_color()) == (0.0, 0.0, 0.0)
