"""``rate --posture --exposure --report``: numbers against ISO 2631-1 / EU formulas, the page in a headless browser."""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hems_vibration.cli import main
from hems_vibration.wbv_figures import nominal_band_label

FS = 1000.0
SECONDS = 30.0
H = 3600.0
STAMP = Path(__file__).resolve().parents[1] / ".venv" / ".stamps" / "browser"

# tones at exact one-third-octave centres, m/s^2 peak; |W| there from ISO 8041-1 Annex B (4 digits)
TONES = {"seat_x": [(1.5849, 0.3)], "seat_y": [(3.9811, 0.2)], "seat_z": [(3.9811, 0.6), (25.119, 0.3)]}
ANNEX_B = {("Wd", 1.5849): 0.9707, ("Wd", 3.9811): 0.5143, ("Wk", 3.9811): 0.9648, ("Wk", 25.119): 0.5103}
# ISO 2631-1 7.2.3, seated health: weighting and k per axis
HEALTH = {"x": ("Wd", 1.4), "y": ("Wd", 1.4), "z": ("Wk", 1.0)}


def write_seat_csv(path: Path) -> Path:
    t = np.arange(int(SECONDS * FS)) / FS
    cols = [t]
    for name, tones in TONES.items():
        x = sum(a * np.sin(2 * np.pi * f * t) for f, a in tones)
        cols.append(x + (9.80665 if name == "seat_z" else 0.0))
    np.savetxt(path, np.column_stack(cols), delimiter=",", header="time,seat_x,seat_y,seat_z", comments="",
               fmt="%.17g")
    return path


def iso_aw(name: str) -> float:
    """a_w of a sum of tones: sqrt(sum (k |W(f)| A)^2 / 2) with the tabulated |W|."""
    w, k = HEALTH[name[-1]]
    return math.sqrt(sum((k * ANNEX_B[(w, f)] * a) ** 2 for f, a in TONES[name]) / 2.0)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, dict, str]:
    d = tmp_path_factory.mktemp("report")
    src = write_seat_csv(d / "seat.csv")
    out = d / "rep"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["rate", str(src), "--posture", "seated-health", "--exposure", "cruise=2h30m",
                     "--exposure", "1h", "--report", str(out)])
    assert code == 0
    return out, json.loads((out / "report.json").read_text()), buf.getvalue()


def test_report_files(report):
    out, doc, printed = report
    for name in ("report.json", "results.csv", "bands.csv", "spectra.png", "running_rms.png", "index.html"):
        assert (out / name).is_file(), name
    for png in ("spectra.png", "running_rms.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "index.html").read_text()
    # offline: no script, no network address in the page
    assert "<script" not in html and "http://" not in html and "https://" not in html
    assert f"wrote {out / 'index.html'}" in printed
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("channel,axis,weighting,k,exposure_s,aw") and len(rows) == 4
    assert float(rows[3].split(",")[5]) == doc["channels"][2]["aw"]


def test_settings_and_results_are_iso_2631_1(report):
    _, doc, _ = report
    m = doc["measurement"]
    assert m["samples"] == int(SECONDS * FS) and m["sample_rate_hz"] == pytest.approx(FS, rel=1e-9)
    assert m["duration_s"] == pytest.approx(SECONDS, rel=1e-9) and m["channels"] == list(TONES)
    assert doc["settings"]["posture"] == "seated-health" and not doc["settings"]["posture_assumed"]
    aws = {}
    for c in doc["channels"]:
        assert (c["weighting"], c["k"]) == HEALTH[c["axis"]] and c["channel"].endswith(c["axis"])
        # 0.5 %: the table's 4 digits, a part period of the 1.6 Hz tone and the digital weighting at 1 kHz
        assert c["aw"] == pytest.approx(iso_aw(c["channel"]), rel=5e-3), c["channel"]
        assert c["mtvv_ratio"] == pytest.approx(c["mtvv"] / c["aw"], rel=1e-12)
        assert c["vdv_ratio"] == pytest.approx(c["vdv"] / (c["aw"] * c["exposure_s"] ** 0.25), rel=1e-12)
        assert (c["msdv"] is None) == (c["axis"] != "z")  # MSDV of the vertical axis only
        assert "a8" not in c  # A(8) is the day's, not the record's
        aws[c["axis"]] = c["aw"]
    a = doc["assessment"]
    assert a["kind"] == "health" and a["dominant_axis"] == "z" and a["value"] == aws["z"]
    assert a["vector_sum"] == pytest.approx(math.sqrt(aws["x"] ** 2 + aws["y"] ** 2 + aws["z"] ** 2), rel=1e-14)


def test_daily_exposure_is_the_eu_formula(report):
    _, doc, printed = report
    x = doc["exposure"]
    assert [t["label"] for t in x["tasks"]] == ["cruise", "task 2"]
    assert [t["duration_s"] for t in x["tasks"]] == [2.5 * H, 1.0 * H]
    aw = {c["axis"]: c["aw"] for c in doc["channels"]}  # already with the directive's 1.4, 1.4, 1
    vdv = {c["axis"]: c["vdv"] for c in doc["channels"]}
    a8 = {ax: v * math.sqrt(3.5 / 8.0) for ax, v in aw.items()}  # (2.5 h + 1 h) at one vibration
    assert x["a8_by_axis"] == pytest.approx(a8, rel=1e-12) and x["a8"] == pytest.approx(max(a8.values()), rel=1e-12)
    t_meas = doc["measurement"]["rated_s"]
    vd = {ax: (v**4 * (2.5 * H / t_meas) + v**4 * (1.0 * H / t_meas)) ** 0.25 for ax, v in vdv.items()}
    assert x["vdv_by_axis"] == pytest.approx(vd, rel=1e-12)
    dom = aw[x["a8_axis"]]
    assert x["time_to_action_a8_s"] == pytest.approx(8 * H * (0.5 / dom) ** 2, rel=1e-12)
    assert x["time_to_limit_a8_s"] == pytest.approx(8 * H * (1.15 / dom) ** 2, rel=1e-12)
    assert x["time_to_action_vdv_s"] == pytest.approx(t_meas * (9.1 / vdv[x["vdv_axis"]]) ** 4, rel=1e-12)
    assert x["exceeds_action"] == (x["a8"] > 0.5 or x["vdv"] > 9.1)
    assert x["verdict"] in printed and "A(8)" in printed


def test_spectra_use_nominal_band_labels_over_the_iso_range():
    # IEC 61260-1 nominal centres, written out
    nominal = ["0.5", "0.63", "0.8", "1", "1.25", "1.6", "2", "2.5", "3.15", "4", "5", "6.3", "8", "10", "12.5",
               "16", "20", "25", "31.5", "40", "50", "63", "80"]
    assert [nominal_band_label(n) for n in range(-3, 20)] == nominal


def test_no_posture_and_no_exposure_are_said(tmp_path, capsys):
    src = write_seat_csv(tmp_path / "seat.csv")
    out = tmp_path / "r.json"
    assert main(["rate", str(src), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "no --posture given: assumed seated-health" in printed
    assert "no --exposure given: no daily A(8)" in printed
    doc = json.loads(out.read_text())
    assert doc["settings"]["posture_assumed"] and doc["exposure"] is None
    assert [(c["weighting"], c["k"]) for c in doc["channels"]] == [HEALTH[a] for a in "xyz"]


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--exposure", "2.5"], "--exposure '2.5': not a duration"),
    (["--posture", "seated-comfort", "--axis", "seat_q=x"], "--axis seat_q=x: column 'seat_q' is not rated"),
    (["--axis", "seat_x"], "--axis 'seat_x': give COL=x|y|z"),
])
def test_bad_options_exit_2_naming_the_value(tmp_path, capsys, argv, fragment):
    src = write_seat_csv(tmp_path / "seat.csv")
    assert main(["rate", str(src), *argv]) == 2
    assert fragment in capsys.readouterr().err


# --- the page in a headless browser ------------------------------------------------------------------

PROBE = """<script>
window.addEventListener("load", () => {
  const imgs = [...document.images].map(i => ({src: i.getAttribute("src"), w: i.naturalWidth, done: i.complete}));
  const nums = [...document.querySelectorAll(".num")].map(n => ({key: n.dataset.key, fmt: n.dataset.fmt,
                                                                text: n.textContent}));
  const stray = [...document.querySelectorAll("td, p.notice")].map(el => {
      const c = el.cloneNode(true); c.querySelectorAll(".num, .unit").forEach(x => x.remove());
      return {tag: el.tagName, cls: el.className, text: c.textContent}; });
  const notices = [...document.querySelectorAll("p.notice")].filter(p => !p.querySelector(".num"))
      .map(p => p.textContent);
  const pre = document.createElement("pre"); pre.id = "probe";
  pre.textContent = JSON.stringify({imgs, nums, stray, notices}); document.body.appendChild(pre);
});
</script>"""


def browser() -> str:
    if not STAMP.is_file():
        pytest.skip(f"no browser stamp {STAMP}: run `make test-setup` (tools/browser.sh)")
    kv = dict(line.split("=", 1) for line in STAMP.read_text().splitlines() if "=" in line)
    if "browser" not in kv or not Path(kv["browser"]).exists():
        pytest.skip(f"no headless browser: {kv.get('reason', STAMP.read_text().strip())}")
    return kv["browser"]


def strings_of(v):
    if isinstance(v, str):
        yield v
    elif isinstance(v, dict):
        for x in v.values():
            yield from strings_of(x)
    elif isinstance(v, list):
        for x in v:
            yield from strings_of(x)


def value_at(doc, key: str):
    v = doc
    for part in key.split("/"):
        v = v[int(part)] if isinstance(v, list) else v[part]
    return v


def shown(value, fmt: str) -> str:
    """The page's number format, re-implemented: a format spec, 'h:' for seconds shown in hours."""
    return format(value / 3600.0, fmt[2:]) if fmt.startswith("h:") else format(value, fmt)


def test_page_in_headless_browser(report, tmp_path):
    exe = browser()
    out, doc, _ = report
    page = (out / "index.html").read_text()
    probe = out / "probe.html"  # next to index.html: the same relative image paths
    probe.write_text(page.replace("</body>", PROBE + "</body>"))
    argv = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--no-first-run", "--host-resolver-rules=MAP * ~NOTFOUND",
            f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
            probe.as_uri()]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="probe">(.*?)</pre>', res.stdout, re.S)
    assert m, (res.returncode, res.stdout[-2000:], res.stderr[-2000:])
    import html as html_mod

    got = json.loads(html_mod.unescape(m.group(1)))
    assert [i["src"] for i in got["imgs"]] == ["spectra.png", "running_rms.png"]
    assert all(i["done"] and i["w"] > 0 for i in got["imgs"]), got["imgs"]
    keys = {n["key"] for n in got["nums"]}
    for must in ("channels/2/aw", "channels/2/mtvv", "channels/2/vdv", "channels/2/crest_factor",
                 "assessment/vector_sum", "exposure/a8", "exposure/vdv", "exposure/time_to_action_a8_s",
                 "exposure/time_to_limit_a8_s", "measurement/sample_rate_hz", "measurement/duration_s"):
        assert must in keys, must
    for n in got["nums"]:
        assert n["text"] == shown(value_at(doc, n["key"]), n["fmt"]), n
    # no digit in a table cell outside the marked numbers and units, but in names of the JSON
    # text cells (names) with digits are strings of the JSON
    strings = set(strings_of(doc)) | {", ".join(doc["measurement"]["channels"])}
    for s in got["stray"]:
        if s["tag"] == "TD" and re.search(r"\d", s["text"]):
            assert s["cls"] == "t" and s["text"] in strings, s
    assert set(got["notices"]) <= set(doc["notices"]) | {n for c in doc["assessment"]["notes"] for n in [c]} | set(
        (doc["exposure"] or {}).get("notes", []))
