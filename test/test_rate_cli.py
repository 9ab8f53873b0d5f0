"""``hems-vibration rate`` and ``weightings``: results equal the library, every bad input exits 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hems_vibration.bands import third_octave_rms
from hems_vibration.cli import main
from hems_vibration.rating_stream import rate_record
from hems_vibration.weighting import min_sample_rate

FS = 1000.0
EXE = Path(sys.executable).with_name("hems-vibration")


def record(seconds: float = 12.0, fs: float = FS) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(0)
    x = np.column_stack([
        0.6 * np.sin(2 * np.pi * 25 * t) + 0.05 * rng.standard_normal(len(t)),
        9.80665 + 0.4 * np.sin(2 * np.pi * 5 * t),
        0.2 * rng.standard_normal(len(t)),
    ])
    return t, x


def write_csv(path: Path, header: str, data: np.ndarray) -> Path:
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


@pytest.fixture
def csv_file(tmp_path: Path) -> Path:
    t, x = record()
    return write_csv(tmp_path / "flight.csv", "time,3L.x,3L.z,eq.z", np.column_stack([t, x]))


def test_rate_equals_library(csv_file, tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["rate", str(csv_file), "--weighting", "3L.x=Wd", "--weighting", "eq.z=band", "--k", "3L.x=1.4",
                 "--json", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "3L.z" in printed and "aw m/s2" in printed and "12000 samples at 1000 Hz" in printed
    doc = json.loads(out.read_text())
    _, x = record()
    lib = rate_record(x, FS, ["3L.x", "3L.z", "eq.z"], ["Wd", "Wk", "band"], [1.4, 1.0, 1.0], msdv=True)
    assert [c["channel"] for c in doc["channels"]] == ["3L.x", "3L.z", "eq.z"]
    for got, ref in zip(doc["channels"], lib):
        assert got["weighting"] == ref.weighting and got["k"] == ref.k
        for key in ("aw", "mtvv", "vdv", "crest_factor", "running_rms", "exposure_s"):
            assert got[key] == pytest.approx(getattr(ref, key), rel=1e-12), key
        # MSDV is the vertical axis's (ISO 2631-1 Annex D); A(8) is the day's (--exposure), not the record's
        assert got["msdv"] == (pytest.approx(ref.msdv, rel=1e-12) if got["axis"] == "z" else None)
        assert "a8" not in got
        assert tuple(got["comfort"]) == ref.comfort
        assert got["flags"]["crest_factor_above_9"] == ref.flags.crest_factor_above_9
        assert got["flags"]["basic_method_valid"] == ref.flags.basic_method_valid
    j = 1
    bands = doc["channels"][j]["bands"]
    ref_unw = third_octave_rms(x[:, j], FS)
    ref_w = third_octave_rms(x[:, j], FS, "Wk")
    assert bands["centre_hz"] == pytest.approx(ref_unw.centre_hz.tolist(), rel=1e-15)
    assert bands["unweighted_rms"] == pytest.approx(ref_unw.rms.tolist(), rel=1e-12)
    assert bands["weighted_rms"] == pytest.approx(ref_w.rms.tolist(), rel=1e-12)


def test_sample_rate_option_columns_units_g_and_png(tmp_path, capsys):
    _, x = record()
    a = write_csv(tmp_path / "si.csv", "ax,az,ay", x)
    g = write_csv(tmp_path / "g.csv", "ax,az,ay", x / 9.80665)
    out_si, out_g, png = tmp_path / "si.json", tmp_path / "g.json", tmp_path / "bands.png"
    assert main(["rate", str(a), "--sample-rate", "1000", "--columns", "az,ax", "--json", str(out_si),
                 "--png", str(png)]) == 0
    assert main(["rate", str(g), "--sample-rate", "1000", "--columns", "az", "--columns", "ax", "--units", "g",
                 "--json", str(out_g)]) == 0
    si, gg = json.loads(out_si.read_text()), json.loads(out_g.read_text())
    assert [c["channel"] for c in si["channels"]] == ["az", "ax"]
    for c_si, c_g in zip(si["channels"], gg["channels"]):
        assert c_g["aw"] == pytest.approx(c_si["aw"], rel=1e-9)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def expect_error(capsys, argv: list[str], *fragments: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    for f in fragments:
        assert f in err, (f, err)
    return err


def test_missing_file(tmp_path, capsys):
    expect_error(capsys, ["rate", str(tmp_path / "nope.csv")], "nope.csv", "no such file")


def bad_cell_csv(tmp_path: Path, line: int, column: int, text: str) -> Path:
    """A 2 s ``time,ax,az,ay`` CSV whose cell (file line ``line``, 1-based; column index) reads ``text``."""
    t, x = record(2.0)
    path = write_csv(tmp_path / "bad.csv", "time,ax,az,ay", np.column_stack([t, x]))
    lines = path.read_text().splitlines()
    cells = lines[line - 1].split(",")
    cells[column] = text
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_non_numeric_value_names_line_column_value(tmp_path, capsys):
    path = bad_cell_csv(tmp_path, 102, 2, "12.3x")
    expect_error(capsys, ["rate", str(path)], "line 102", "column 'az'", "'12.3x'")
    path = bad_cell_csv(tmp_path, 102, 2, "nan")
    expect_error(capsys, ["rate", str(path)], "line 102", "column 'az'", "'nan'")


def test_non_uniform_time_reports_worst_jitter(tmp_path, capsys):
    t, x = record(2.0)
    t = t.copy()
    t[500] += 0.0004  # 40 % of the 1 ms step
    path = write_csv(tmp_path / "jitter.csv", "time,ax,az,ay", np.column_stack([t, x]))
    err = expect_error(capsys, ["rate", str(path)], "not uniform", "worst jitter", "lines 501 and 502")
    assert "0.0004" in err
    t[500] -= 0.0004
    t[700] = t[699]
    path = write_csv(tmp_path / "stall.csv", "time,ax,az,ay", np.column_stack([t, x]))
    expect_error(capsys, ["rate", str(path)], "does not increase", "line 702")  # header is line 1


def test_sample_rate_too_low(tmp_path, capsys):
    t, x = record(4.0, fs=200.0)
    path = write_csv(tmp_path / "slow.csv", "time,ax,az,ay", np.column_stack([t, x]))
    fmin = math.ceil(min_sample_rate("Wk"))
    expect_error(capsys, ["rate", str(path), "--weighting", "Wk"], "too low for weighting Wk",
                 f"minimum sample rate {fmin} Hz")
    # the seated posture's Wd on ax, ay needs its own minimum
    expect_error(capsys, ["rate", str(path)], "too low for weighting Wd",
                 f"minimum sample rate {math.ceil(min_sample_rate('Wd'))} Hz")


def test_other_bad_inputs(csv_file, tmp_path, capsys):
    expect_error(capsys, ["rate", str(csv_file), "--columns", "3L.q"], "'3L.q' not found")
    expect_error(capsys, ["rate", str(csv_file), "--weighting", "Wq"], "unknown weighting 'Wq'")
    expect_error(capsys, ["rate", str(csv_file), "--weighting", "zz=Wd"], "column 'zz' is not rated")
    expect_error(capsys, ["rate", str(csv_file), "--k", "abc"], "--k")
    no_time = write_csv(tmp_path / "nt.csv", "a,b", np.ones((10, 2)))
    expect_error(capsys, ["rate", str(no_time)], "no time column", "--sample-rate")
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("time,a\n0,1\n0.001,2,3\n")
    expect_error(capsys, ["rate", str(ragged)], "line 3", "3 values")


def test_real_subprocess(csv_file, tmp_path):
    out = tmp_path / "sub.json"
    ok = subprocess.run([str(EXE), "rate", str(csv_file), "--json", str(out)], capture_output=True, text=True,
                        timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(out.read_text())["channels"][1]["channel"] == "3L.z"
    bad = subprocess.run([str(EXE), "rate", str(tmp_path / "missing.csv")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "no such file" in bad.stderr and "Traceback" not in bad.stderr


def test_weightings_figure(tmp_path, capsys):
    png = tmp_path / "w.png"
    assert main(["weightings", "--png", str(png), "--sample-rate", "1000"]) == 0
    out = capsys.readouterr().out
    assert "Wk" in out and "min rate" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_long_csv_read_in_a_forked_process_gives_the_same_document_and_errors(csv_file, tmp_path, capsys,
                                                                              monkeypatch):
    # rate parses a long CSV in a forked process while it imports scipy (rate.ASIDE_MIN_BYTES);
    # here every file is "long": the document must equal the one read in this process, byte for byte
    import os

    from hems_vibration.commands import rate as rate_cmd

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU: rate reads in this process only")
    docs = []
    for aside in (False, True):
        monkeypatch.setattr(rate_cmd, "ASIDE_MIN_BYTES", 0 if aside else 1 << 62)
        out = tmp_path / f"r{aside}.json"
        assert main(["rate", str(csv_file), "--posture", "seated-health", "--axis", "3L.x=x", "--axis", "eq.z=z",
                     "--json", str(out), "--report", str(tmp_path / f"rep{aside}")]) == 0
        docs.append(out.read_text())
        capsys.readouterr()
    assert docs[0] == docs[1]
    # a bad cell: the same message from the forked reader, exit 2, and no child left behind
    path = bad_cell_csv(tmp_path, 1501, 1, "0.5.1")
    expect_error(capsys, ["rate", str(path)], "line 1501", "column 'ax'", "'0.5.1'")
    import multiprocessing

    assert not multiprocessing.active_children()
