"""The shared readers (hems_vibration.recordings): every format and CSV dialect gives the same data,
hence the same rating, as a plain CSV of the same numbers; every bad file is a named error, exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from matlab_files import write_mat73
from hems_vibration import bagio
from hems_vibration.cli import main
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import rate_record
from hems_vibration.recordings import csv_text
from hems_vibration.recordings.read import file_format, read_recording
from hems_vibration.recordings.record import G0, ReadOptions, accel_si
from hems_vibration.signal_block import split_record

FS = 1000.0
N = 3000
NAMES = ("seat_x", "seat_y", "seat_z")
EXE = Path(sys.executable).with_name("hems-vibration")


def signals() -> np.ndarray:
    """[3 x N] m/s^2: tones and noise about zero (no gravity: no units warning)."""
    t = np.arange(N) / FS
    rng = np.random.default_rng(7)
    return np.vstack([0.3 * np.sin(2 * np.pi * 4 * t) + 0.05 * rng.standard_normal(N),
                      0.2 * np.sin(2 * np.pi * 8 * t + 1) + 0.05 * rng.standard_normal(N),
                      0.5 * np.sin(2 * np.pi * 6 * t + 2) + 0.05 * rng.standard_normal(N)])


def rating(data: np.ndarray) -> list[tuple[float, ...]]:
    """The numbers the readers must not change (the rater is checked elsewhere)."""
    rs = rate_record(data.T, FS, list(NAMES), ["Wd", "Wd", "Wk"], [1.4, 1.4, 1.0], msdv=True)
    return [(r.aw, r.mtvv, r.vdv, r.crest_factor, r.msdv) for r in rs]


def same_rating(a, b, rel=1e-12):
    for ra, rb in zip(a, b):
        for x, y in zip(ra, rb):
            assert x == pytest.approx(y, rel=rel, abs=0)


def fmt(v: float, decimal: str = ".") -> str:
    s = repr(float(v))  # shortest round-trip text: the file holds the float64 exactly
    return s.replace(".", ",") if decimal == "," else s


def text_file(path: Path, x: np.ndarray, *, delim=",", decimal=".", header=None, units_row=None, scale=1.0,
              comments=(), crlf=False, bom=False, time=True) -> Path:
    t = np.arange(x.shape[1]) / FS
    rows = [*comments]
    if header is not None:
        rows.append(delim.join(header))
    if units_row is not None:
        rows.append(delim.join(units_row))
    for k in range(x.shape[1]):
        cells = ([fmt(t[k], decimal)] if time else []) + [fmt(v / scale, decimal) for v in x[:, k]]
        rows.append(delim.join(cells))
        if k == 1500:
            rows += ["", "# a note in the middle"]
    eol = "\r\n" if crlf else "\n"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + (eol.join(rows) + eol).encode())
    return path


@pytest.fixture(scope="module")
def x() -> np.ndarray:
    return signals()


@pytest.fixture(scope="module")
def reference(x, tmp_path_factory):
    plain = text_file(tmp_path_factory.mktemp("plain") / "plain.csv", x, header=("time",) + NAMES)
    rec = read_recording(plain)
    data, units = accel_si(rec)
    assert np.array_equal(data, x) and units == ("m/s^2",) * 3 and rec.sample_rate_hz == FS
    return rating(data)


@pytest.fixture(scope="module")
def reference_g(x, tmp_path_factory):
    """The same numbers in g: ``x / G0`` in a plain CSV, read with ``--units g``."""
    plain = text_file(tmp_path_factory.mktemp("plain") / "plain_g.csv", x, header=("time",) + NAMES, scale=G0)
    rec = read_recording(plain)
    assert np.array_equal(rec.data, x / G0)
    return rating(accel_si(rec, "g")[0])


def h5_file(path: Path, x: np.ndarray, units="m/s^2", rate=FS, time=False, group="seat") -> Path:
    import h5py

    with h5py.File(path, "w") as f:
        g = f.create_group(group) if group else f
        if rate is not None:
            g.attrs["sample_rate_hz"] = rate
        if time:
            g.create_dataset("time", data=np.arange(x.shape[1]) / FS)
        for name, row in zip(NAMES, x):
            ds = g.create_dataset(name, data=row / (G0 if units == "g" else 1.0))
            ds.attrs["units"] = units
    return path


DIALECTS = {
    # name: (writer kwargs, read options)
    "semicolon, decimal comma, units row in g, comments": (
        dict(delim=";", decimal=",", header=("time",) + NAMES, units_row=("s", "g", "g", "g"), scale=G0,
             comments=("# Svantek export", "# seat pad")), ReadOptions()),
    "tab, header units [g]": (
        dict(delim="\t", header=("time [s]",) + tuple(f"{n} [g]" for n in NAMES), scale=G0), ReadOptions()),
    "comma, CRLF, byte-order mark, units row m/s2": (
        dict(header=("t",) + NAMES, units_row=("s", "m/s2", "m/s2", "m/s2"), crlf=True, bom=True), ReadOptions()),
    "no header, given rate": (dict(time=False), ReadOptions(sample_rate_hz=FS)),
    "flags: delimiter, decimal, units row": (
        dict(delim=";", decimal=",", header=("time",) + NAMES, units_row=("s", "g", "g", "g"), scale=G0),
        ReadOptions(delimiter=";", decimal=",", units_row=True)),
}


@pytest.mark.parametrize("dialect", list(DIALECTS))
def test_csv_dialects_rate_as_the_plain_csv(x, reference, reference_g, tmp_path, monkeypatch, dialect):
    kw, opts = DIALECTS[dialect]
    monkeypatch.setattr(csv_text, "CHUNK_BYTES", 20_000)  # many chunks, lines cut at their ends
    p = text_file(tmp_path / "seat.csv", x, **kw)
    rec = read_recording(p, opts)
    data, units = accel_si(rec)
    assert rec.sample_rate_hz == FS and rec.samples == N
    assert np.array_equal(rec.data, x / kw.get("scale", 1.0))  # every cell read back exactly
    assert units == (("g",) * 3 if kw.get("scale") == G0 else ("m/s^2",) * 3 if "units_row" not in kw
                     else ("m/s2",) * 3)
    same_rating(rating(data), reference_g if kw.get("scale") == G0 else reference)
    if kw.get("header"):  # the comment and blank lines after data row 1500 shift the lines after it
        first = 1 + len(kw.get("comments", ())) + 1 + ("units_row" in kw)
        assert rec.lines.line(0) == first and rec.lines.line(1501) == first + 1501 + 2


@pytest.mark.parametrize("fmt_name", ["hdf5", "hdf5 in g with time", "mat v5", "mat v7.3", "bag", "hdf5 named .csv"])
def test_binary_formats_rate_as_the_plain_csv(x, reference, reference_g, tmp_path, fmt_name):
    if fmt_name == "hdf5":
        p, opts = h5_file(tmp_path / "seat.h5", x), ReadOptions(group="seat")
    elif fmt_name == "hdf5 in g with time":
        p, opts = h5_file(tmp_path / "seat.hdf5", x, units="g", rate=None, time=True, group=None), ReadOptions()
    elif fmt_name == "hdf5 named .csv":  # the content decides, not the extension
        p, opts = h5_file(tmp_path / "seat.csv", x, group=None), ReadOptions()
    elif fmt_name == "mat v5":
        p = tmp_path / "seat.mat"
        scipy.io.savemat(p, {**{n: row[:, None] for n, row in zip(NAMES, x)}, "fs": np.array([[FS]])})
        opts = ReadOptions()
    elif fmt_name == "mat v7.3":
        p = tmp_path / "seat.mat"
        write_mat73(p, {"data": x.T, "channels": list(NAMES), "units": ["m/s^2"] * 3,
                        "t": (np.arange(N) / FS)[:, None]})
        opts = ReadOptions()
    else:
        p = tmp_path / "seat_bag"
        bagio.write_blocks(p, "/seat/accel", split_record(x.T, list(NAMES), ["m/s^2"] * 3, FS, 256))
        opts = ReadOptions(topic="/seat/accel")
    rec = read_recording(p, opts)
    data, _ = accel_si(rec)
    assert rec.channels == NAMES and rec.sample_rate_hz == FS
    assert np.array_equal(rec.data, x / G0 if "in g" in fmt_name else x)
    same_rating(rating(data), reference_g if "in g" in fmt_name else reference)


def test_channels_by_name_or_pattern_and_the_cli_on_every_format(x, tmp_path, capsys):
    h5 = h5_file(tmp_path / "seat.h5", x, group=None)
    rec = read_recording(h5, ReadOptions(channels=("seat_z", "seat_[xy]")))
    assert rec.channels == ("seat_z", "seat_x", "seat_y") and np.array_equal(rec.data, x[[2, 0, 1]])
    mat = tmp_path / "seat.mat"
    scipy.io.savemat(mat, {**{n: row[:, None] for n, row in zip(NAMES, x)}, "fs": np.array([[FS]])})
    bag = tmp_path / "bag"
    bagio.write_blocks(bag, "/seat/accel", split_record(x.T, list(NAMES), ["m/s^2"] * 3, FS, 256))
    csv = text_file(tmp_path / "seat.csv", x, delim=";", decimal=",", header=("time",) + NAMES)
    docs = []
    for src in (csv, h5, mat, bag):
        out = tmp_path / f"{src.name}.json"
        assert main(["rate", str(src), "--channels", "seat_*", "--json", str(out)]) == 0, capsys.readouterr().err
        docs.append(json.loads(out.read_text()))
    capsys.readouterr()
    for d in docs[1:]:
        assert json.dumps(d["channels"]) == json.dumps(docs[0]["channels"])  # the same numbers, to the last digit


def test_time_base_conflicts_name_both_values(x, tmp_path, capsys):
    import h5py

    p = h5_file(tmp_path / "c.h5", x, rate=2000.0, time=True, group=None)  # time says 1000 Hz
    line = error_line(capsys, ["rate", str(p)])
    assert "c.h5" in line and "sample_rate_hz 2000 Hz" in line and "1000 Hz" in line
    with h5py.File(p, "r+") as f:
        del f["time"]
    line = error_line(capsys, ["rate", str(p), "--sample-rate", "500"])
    assert "--sample-rate 500 Hz" in line and "2000 Hz" in line and "--force-sample-rate" in line
    assert read_recording(p, ReadOptions(sample_rate_hz=500.0, force_sample_rate=True)).sample_rate_hz == 500.0
    g = text_file(tmp_path / "g.csv", x, header=("time",) + tuple(f"{n} [g]" for n in NAMES), scale=G0)
    line = error_line(capsys, ["rate", str(g), "--units", "m/s2"])
    assert "'seat_x'" in line and "'g'" in line and "--units" in line


def test_gravity_in_the_wrong_unit_is_warned_about(x, tmp_path, capsys):
    up = x.copy()
    up[2] += G0  # seat z carries 1 g of gravity
    as_g = text_file(tmp_path / "as_g.csv", up, header=("time",) + NAMES)  # in m/s^2 but ...
    assert main(["rate", str(as_g), "--units", "g"]) == 0  # ... declared as g
    err = capsys.readouterr().err
    assert "warning" in err and "'seat_z'" in err and "mean 9.8" in err and "'seat_x'" not in err
    in_g = text_file(tmp_path / "in_g.csv", up, header=("time",) + NAMES, scale=G0)  # in g, read as m/s^2
    assert main(["rate", str(in_g)]) == 0
    err = capsys.readouterr().err
    assert "'seat_z'" in err and "mean 0.9999 m/s^2" in err and "--units g" in err


def error_line(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_bad_files_are_named_errors(x, tmp_path, capsys):
    good = text_file(tmp_path / "good.csv", x, header=("time",) + NAMES)
    lines = good.read_text().splitlines()

    def variant(name, edit):
        ls = list(lines)
        edit(ls)
        p = tmp_path / name
        p.write_text("\n".join(ls) + "\n")
        return p

    cases = [
        (variant("ragged.csv", lambda ls: ls.__setitem__(40, ls[40] + ",1.0")), [], ["ragged.csv", "line 41",
                                                                                   "5 values", "4"]),
        (variant("word.csv", lambda ls: ls.__setitem__(99, ls[99].rsplit(",", 1)[0] + ",0.1x")), [],
         ["word.csv", "line 100", "column 'seat_z'", "'0.1x'"]),
        (variant("cut.csv", lambda ls: ls.__setitem__(slice(2000, None), [ls[2000].split(",")[0] + ","])), [],
         ["cut.csv", "line 2001", "2 values"]),
        (variant("late.csv", lambda ls: ls.__setitem__(700, f"{0.6994:.4f}" + ls[700][ls[700].index(","):])), [],
         ["late.csv", "not uniform", "lines 700 and 701"]),
        (good, ["--channels", "seat_q*"], ["good.csv", "'seat_q*' not found", "seat_x"]),
    ]
    h5 = h5_file(tmp_path / "cut.h5", x)
    h5.write_bytes(h5.read_bytes()[:3000])
    cases.append((h5, [], ["cut.h5", "cannot read HDF5"]))
    mat = tmp_path / "cut.mat"
    scipy.io.savemat(mat, {n: row[:, None] for n, row in zip(NAMES, x)})
    mat.write_bytes(mat.read_bytes()[:5000])
    cases.append((mat, ["--sample-rate", "1000"], ["cut.mat", "MATLAB"]))
    binary = tmp_path / "noise.csv"
    binary.write_bytes(b"time,a\n0,1\n\xff\xfe\x00\x01\n")
    cases.append((binary, [], ["noise.csv", "line 3", "not UTF-8"]))
    lens = tmp_path / "lens.h5"
    import h5py

    with h5py.File(lens, "w") as f:
        f.attrs["fs"] = FS
        f["a"], f["b"] = np.zeros(10), np.zeros(11)
    cases.append((lens, [], ["lens.h5", "different lengths a=10, b=11"]))
    for path, extra, fragments in cases:
        line = error_line(capsys, ["rate", str(path), *extra])
        for f in fragments:
            assert f in line, (f, line)
    assert file_format(tmp_path / "cut.h5") == "hdf5"


def test_rate_of_an_hdf5_file_as_a_subprocess(x, tmp_path):
    p = h5_file(tmp_path / "seat.h5", x, units="g", group=None)
    ok = subprocess.run([str(EXE), "rate", str(p)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "utf-8" not in ok.stderr and "seat_z" in ok.stdout and "3000 samples at 1000 Hz" in ok.stdout
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)
    res = subprocess.run([str(EXE), "rate", str(bad)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "bad.h5" in res.stderr and "Traceback" not in res.stderr


def test_a_long_file_parsed_in_processes_equals_the_serial_read(x, tmp_path, monkeypatch):
    """Parts of a long CSV are parsed in worker processes: same data, line map, time base and errors."""
    p = text_file(tmp_path / "long.csv", x, delim=";", decimal=",", header=("time",) + NAMES,
                  units_row=("s", "g", "g", "g"), comments=("# logger",))
    serial = read_recording(p)
    monkeypatch.setattr(csv_text, "PARALLEL_MIN_BYTES", 0)
    monkeypatch.setattr(csv_text.os, "cpu_count", lambda: 4)
    monkeypatch.setattr(csv_text, "CHUNK_BYTES", 10_000)
    spans = csv_text._spans(p, 0, 1, p.stat().st_size)
    assert len(spans) == 4 and spans[2][2] > 1500  # the third part starts past the mid-file comment
    par = read_recording(p)
    assert np.array_equal(par.data, serial.data) and par.lines == serial.lines
    assert par.sample_rate_hz == serial.sample_rate_hz == FS and par.units == serial.units
    lines = p.read_text().splitlines()
    lines[2600] = lines[2600].rsplit(";", 1)[0] + ";x1"  # in the last part
    lines[2700] = "1;2"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"long\.csv: line 2601, column 'seat_z': 'x1' is not a number"):
        read_recording(p)
