"""Flight-test import (CSV / .mat / HDF5 -> SignalBlock bags), synthetic flight data, sample bags."""

from __future__ import annotations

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
from hems_vibration.recordings.read import read_recording
from hems_vibration.recordings.record import G0, NonUniformSamplingError, UnknownChannelError
from hems_vibration.recordings.record import RecordingError as FlightDataError
from hems_vibration.vehicle.flight_test import import_recording, recording_blocks
from hems_vibration.vehicle.synthetic import flight_blocks, load_profile, profile_series, synthesize

REPO = Path(__file__).resolve().parents[1]
HEMS = Path(sys.executable).with_name("hems-vibration")


def read_all(bag, topic=None):
    blocks = list(bagio.read_blocks(bag, topic))
    return blocks, np.vstack([b.data for b in blocks])


def check_stream(blocks, start_ns, rate):
    """Sequence +1, contiguous sample indices, exact stamps, end-of-stream on the last block only."""
    idx = 0
    for k, b in enumerate(blocks):
        assert b.sequence == k and b.first_sample_index == idx
        assert b.stamp_ns == start_ns + round(idx * 10**9 / rate)
        assert b.end_of_stream == (k == len(blocks) - 1)
        idx += b.samples
    return idx


def strut_signals(n, rate, seed=0):
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    amp = rng.uniform(0.1, 0.4, 4)  # mm
    return np.column_stack([a * np.sin(2 * np.pi * 25 * t + k) for k, a in enumerate(amp)])


# ----------------------------------------------------------------- CSV in mm

def write_csv(path, t, cols, header, fmt=repr):
    lines = ["# strut test rig export", ",".join(header)]
    lines += [",".join([fmt(float(ti))] + [repr(float(v)) for v in row]) for ti, row in zip(t, cols)]
    path.write_text("\n".join(lines) + "\n")


def test_csv_in_mm_gives_exact_values_units_and_stamps(tmp_path):
    rate, n = 2000.0, 1500
    t = 12.5 + np.arange(n) / rate
    x = strut_signals(n, rate)
    rpm = 300.0 + 3.0 * np.sin(np.arange(n) / 400)
    csv = tmp_path / "struts.csv"
    write_csv(csv, t, np.column_stack([x, rpm]), ["time", "SG_FL [mm]", "SG_FR [mm]", "SG_RL", "SG_RR", "NR"])
    out = tmp_path / "bag"
    res = import_recording(csv, out, mapping=["SG_FL=strut1:elongation", "SG_FR=strut2:elongation",
                                              "SG_RL=strut3:elongation", "SG_RR=strut4:elongation"],
                           default_unit="mm", rotor_speed="NR", rotor_speed_unit="rpm", block_s=0.1)
    assert res.topic == "/hems/strut_elongation" and res.sample_rate_hz == 2000.0
    blocks, data = read_all(out)
    assert blocks[0].channels == ("strut1:elongation", "strut2:elongation", "strut3:elongation",
                                  "strut4:elongation", "rotor.speed")
    assert blocks[0].units == ("m", "m", "m", "m", "rad/s")
    assert np.array_equal(data[:, :4], x * 1e-3)
    assert np.array_equal(data[:, 4], rpm * (2 * np.pi / 60))
    # a relative time column (12.5 s on) is placed at the documented epoch, not at 1970
    assert res.start_from == "default epoch" and res.start_ns == bagio.DEFAULT_EPOCH_NS + 12_500_000_000
    assert check_stream(blocks, bagio.DEFAULT_EPOCH_NS + 12_500_000_000, rate) == n
    for b in blocks:  # stamps equal the source's time column, shifted by the epoch
        assert b.stamp_ns == bagio.DEFAULT_EPOCH_NS + round(t[b.first_sample_index] * 1e9)
    assert [b.samples for b in blocks] == [200] * 7 + [100]


def test_csv_with_integer_ns_epoch_time_column(tmp_path):
    rate, n = 1000.0, 300
    t_ns = 1_700_000_000_123_456_789 + np.arange(n, dtype=np.int64) * 1_000_000
    x = strut_signals(n, rate)
    lines = ["time_ns,strut1:elongation [m],strut2:elongation [m]"]
    lines += [f"{ti},{float(a)!r},{float(b)!r}" for ti, a, b in zip(t_ns, x[:, 0], x[:, 1])]
    (tmp_path / "e.csv").write_text("\n".join(lines))
    import_recording(tmp_path / "e.csv", tmp_path / "bag")  # names already in the contract, units from header
    blocks, data = read_all(tmp_path / "bag")
    assert np.array_equal(data, x[:, :2])
    for b in blocks:
        assert b.stamp_ns == int(t_ns[b.first_sample_index])


# ----------------------------------------------------------------- MATLAB in g

@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_mat_in_g_gives_exact_values_units_and_stamps(tmp_path, version):
    rate, n = 1024.0, 2000  # a binary rate: stamps are exact rationals, not float sums
    acc_g = np.random.default_rng(3).normal(0, 0.2, (n, 2))
    start = 1_650_000_000_000_000_000
    v = {"acc_3L": acc_g[:, :1], "acc_3R": acc_g[:, 1:], "fs": np.array([[rate]]), "start_ns": np.array([[start]])}
    p = tmp_path / "floor.mat"
    if version == "v5":
        scipy.io.savemat(p, v)
    else:
        write_mat73(p, {**v, "start_ns": np.array([[float(start)]])})
    res = import_recording(p, tmp_path / "bag", mapping={"acc_3L": "3L.z:acc", "acc_3R": "3R.z:acc"},
                           default_unit="g", block_s=0.25)
    assert res.topic == "/hems/floor_accel"
    blocks, data = read_all(tmp_path / "bag")
    assert blocks[0].channels == ("3L.z:acc", "3R.z:acc") and blocks[0].units == ("m/s^2", "m/s^2")
    assert np.array_equal(data, acc_g * G0)
    assert check_stream(blocks, start, rate) == n
    assert blocks[1].stamp_ns == start + 250_000_000  # 256 samples at 1024 Hz


def test_mat_data_matrix_with_time_and_units(tmp_path):
    rate, n = 500.0, 400
    t = np.arange(n) / rate
    x = strut_signals(n, rate)
    p = tmp_path / "m.mat"
    scipy.io.savemat(p, {"data": x, "channels": np.array(["a", "b", "c", "d"], dtype=object), "t": t[:, None],
                         "units": np.array(["mm", "mm", "mm", "um"], dtype=object)})
    rec = read_recording(p)
    assert rec.sample_rate_hz == 500.0 and rec.units == ("mm", "mm", "mm", "um")
    blocks, _, ignored = recording_blocks(rec, mapping=["a=strut1:elongation", "d=strut4:elongation"])
    d = np.vstack([b.data for b in blocks])
    assert np.array_equal(d, np.column_stack([x[:, 0] * 1e-3, x[:, 3] * 1e-6])) and ignored == ("b", "c")


def test_hdf5_channels_with_unit_attributes(tmp_path):
    import h5py

    rate, n = 2000.0, 1000
    x = strut_signals(n, rate)
    p = tmp_path / "r.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("flight1")
        g.attrs["sample_rate_hz"] = rate
        for k in range(4):
            ds = g.create_dataset(f"strut{k + 1}:elongation", data=x[:, k])
            ds.attrs["units"] = "mm"
    import_recording(p, tmp_path / "bag", group="flight1")
    blocks, data = read_all(tmp_path / "bag")
    assert np.array_equal(data, x * 1e-3)
    assert check_stream(blocks, bagio.DEFAULT_EPOCH_NS, rate) == n


# ----------------------------------------------------------------- named errors

@pytest.fixture()
def good_csv(tmp_path):
    rate, n = 1000.0, 50
    t = np.arange(n) / rate
    p = tmp_path / "g.csv"
    write_csv(p, t, strut_signals(n, rate), ["time", "SG1 [mm]", "SG2 [mm]", "SG3 [mm]", "SG4 [mm]"])
    return p


def test_unknown_channel(good_csv, tmp_path):
    with pytest.raises(UnknownChannelError, match=r"g\.csv: no channel 'SG9' \(channels: SG1, SG2, SG3, SG4\)"):
        import_recording(good_csv, tmp_path / "b", mapping=["SG9=strut1:elongation"])
    with pytest.raises(UnknownChannelError, match="no channel is named like a destination"):
        import_recording(good_csv, tmp_path / "b")
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("mapping, kw, message", [
    (["SG1=strut1:force"], {}, "is not 'strutN:elongation'"),
    (["SG1=strut1:elongation", "SG2=strut1:elongation"], {}, "mapped from more than one"),
    (["SG1=strut1:elongation", "SG2=3L.z:acc"], {}, "mix of strut elongations and accelerations"),
    (["SG1=strut1:elongation"], {"default_unit": "furlong"}, "unit 'furlong' is not a length unit"),
    (["SG1=strut1:elongation"], {"kind": "accel"}, "is not a accel channel"),
    (["SG1=strut1:elongation"], {"rotor_speed": "SG1"}, "mapped twice"),
])
def test_bad_mappings(good_csv, tmp_path, mapping, kw, message):
    with pytest.raises(FlightDataError, match=message):
        import_recording(good_csv, tmp_path / "b", mapping=mapping, **kw)


def test_missing_unit_is_named(tmp_path):
    p = tmp_path / "nounit.csv"
    write_csv(p, np.arange(10) / 100.0, np.ones((10, 1)), ["t", "SG1"])
    with pytest.raises(FlightDataError, match="unit of channel 'SG1' unknown"):
        import_recording(p, tmp_path / "b", mapping=["SG1=strut1:elongation"])


@pytest.mark.parametrize("mangle, message", [
    (lambda t: np.concatenate([t[:20], t[21:]]), "interval .* at sample 20 differs"),          # a lost sample
    (lambda t: t + np.where(np.arange(t.size) == 30, 2e-4, 0.0), "non-uniform sampling"),     # 20 % jitter
    (lambda t: np.concatenate([t[:10], t[9:10], t[11:]]), "time does not increase at sample 10"),
])
def test_non_uniform_sampling(tmp_path, mangle, message):
    t = mangle(np.arange(100) / 1000.0)
    p = tmp_path / "nu.csv"
    write_csv(p, t, np.zeros((t.size, 1)), ["time", "SG1 [mm]"])
    with pytest.raises(NonUniformSamplingError, match=message) as exc:
        read_recording(p)
    assert str(p) in str(exc.value)


@pytest.mark.parametrize("content, message", [
    ("time,SG1\n0.0,1.0\n0.001,abc\n", r"line 3, column 'SG1': 'abc' is not a number"),
    ("time,SG1\n0.0,1.0\n0.001\n", "line 3 has 1 values, the header has 2"),
    ("time,SG1\n0.0,1.0\n0.001,nan\n", "line 3, column 'SG1': value 'nan' is not a finite number .sample 1."),
    ("time,SG1,SG1\n0.0,1.0,2.0\n", "appears more than once"),
    ("time,SG1\n", "needs a header row and at least one data row"),
    ("SG1\n1.0\n2.0\n", "no time column"),
])
def test_bad_csv_files(tmp_path, content, message):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(FlightDataError, match=message):
        read_recording(p)


def test_bad_binary_files(tmp_path):
    p = tmp_path / "bad.mat"
    p.write_bytes(b"\x00garbage")
    with pytest.raises(FlightDataError, match="not a readable MATLAB"):
        read_recording(p)
    p = tmp_path / "bad.h5"
    p.write_bytes(b"garbage")
    with pytest.raises(FlightDataError, match="cannot read HDF5"):
        read_recording(p)
    with pytest.raises(FlightDataError, match="unknown file type"):
        read_recording(tmp_path / "x.xlsx") if (tmp_path / "x.xlsx").write_text("") is not None else None
    with pytest.raises(FlightDataError, match="no such file"):
        read_recording(tmp_path / "missing.csv")
    q = tmp_path / "lens.mat"
    scipy.io.savemat(q, {"a": np.ones((10, 1)), "b": np.ones((11, 1)), "fs": 100.0})
    with pytest.raises(FlightDataError, match="different lengths a=10, b=11"):
        read_recording(q)


# ----------------------------------------------------------------- CLI

def test_import_cli_in_process_and_as_subprocess(good_csv, tmp_path, capsys):
    args = ["import", str(good_csv), "-o", str(tmp_path / "b1"), "--map", "SG1=strut1:elongation",
            "--map", "SG2=strut2:elongation", "--block-s", "0.02"]
    assert main(args) == 0
    assert "wrote" in capsys.readouterr().out
    blocks, _ = read_all(tmp_path / "b1")
    assert len(blocks) == 3 and blocks[0].channels == ("strut1:elongation", "strut2:elongation")
    assert main(["import", str(good_csv), "-o", str(tmp_path / "b2"), "--map", "SGX=strut1:elongation"]) == 2
    assert "no channel 'SGX'" in capsys.readouterr().err
    res = subprocess.run([str(HEMS), "import", str(good_csv), "-o", str(tmp_path / "b3"), "--map",
                          "SG3=strut3:elongation"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "/hems/strut_elongation" in res.stdout


# ----------------------------------------------------------------- synthetic flight and sample bags

def test_profile_keeps_rotor_speed_within_two_percent_and_segments():
    prof = load_profile()
    assert [s.name for s in prof.segments] == ["hover", "transition", "cruise"]
    t = np.arange(0, prof.duration_s, 0.01)
    amp, spd, seg = profile_series(prof, t)
    assert np.abs(spd - 1).max() <= 0.02
    assert set(seg) == {0, 1, 2}
    assert amp[seg == 0].max() < amp[seg == 2].max()  # cruise ends at the Table 5 maximum
    assert amp[-1] == pytest.approx(1.0, abs=1e-3)


def test_synthetic_flight_strut_phasors_follow_the_model():
    """Constant segment (hover): the Nb/rev strut phasor equals the ROM forward map x amplitude."""
    from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter
    from hems_vibration.vehicle.sources import forward_phasors, harmonic_phasors, rotor_phase, table5_hub_loads

    heli = load_demo_helicopter()
    fl = synthesize(duration_s=4.0, sample_rate_hz=1000.0)
    t = np.arange(fl.struts_m.shape[0]) / 1000.0
    phase = rotor_phase(t, heli.nb_rev_hz, fl.speed_ratio)
    P = harmonic_phasors(fl.struts_m, phase, orders=(1, 2))
    loads = table5_hub_loads(two_nb=True)
    ref = forward_phasors(heli.rom, loads, fl.strut_channels, speed_ratio=1.015)[0] * 0.30
    assert np.abs(P[0] - ref).max() / np.abs(ref).max() < 0.01
    assert np.array_equal(fl.rotor_speed_rad_s, 2 * np.pi * 5.0 * fl.speed_ratio)
    blocks = flight_blocks(fl, "elongation", block_s=0.5)
    assert blocks[0].channels[-3:] == ("rotor.speed", "flight.airspeed", "flight.gross_weight")
    assert blocks[0].units[-3:] == ("rad/s", "m/s", "kg")
    with pytest.raises(InputError):
        flight_blocks(fl, "pressure")


def test_synth_flight_cli_writes_readable_bags(tmp_path):
    out, acc = tmp_path / "s", tmp_path / "a"
    assert main(["synth-flight", "-o", str(out), "--accel-bag", str(acc), "--duration", "2", "--sample-rate", "500",
                 "--points", "1L,3R", "--axes", "xz", "--start-ns", "1000"]) == 0
    blocks, data = read_all(out)
    assert data.shape == (1000, 7) and check_stream(blocks, 1000, 500.0) == 1000   # + the flight condition
    blocks, data = read_all(acc)
    assert blocks[0].channels == ("1L.x:acc", "1L.z:acc", "3R.x:acc", "3R.z:acc")
    assert main(["synth-flight", "-o", str(tmp_path / "x"), "--axes", "q"]) == 2


SAMPLE_BAGS = {
    "synthetic_flight_struts.mcap": ("/hems/strut_elongation", 7),
    "synthetic_flight_floor_accel.mcap": ("/hems/floor_accel", 10),
}


@pytest.mark.parametrize("name", sorted(SAMPLE_BAGS))
def test_sample_bags_read_back_with_consistent_stamps(name):
    path = REPO / "bags" / name
    topic, n_ch = SAMPLE_BAGS[name]
    assert path.stat().st_size < 5_000_000
    assert bagio.topics(path) == {topic: "hems_vibration_msgs/msg/SignalBlock"}
    blocks, data = read_all(path, topic)
    b0 = blocks[0]
    assert len(b0.channels) == n_ch and b0.sample_rate_hz == 1000.0
    assert check_stream(blocks, b0.stream_start_ns, b0.sample_rate_hz) == data.shape[0] == 30_000
    assert all(b.channels == b0.channels and b.units == b0.units for b in blocks)
    if topic == "/hems/strut_elongation":
        assert b0.channels == ("strut1:elongation", "strut2:elongation", "strut3:elongation",
                               "strut4:elongation", "rotor.speed", "flight.airspeed", "flight.gross_weight")
        assert b0.units[-3:] == ("rad/s", "m/s", "kg")
        assert np.abs(data[:, 4] / (2 * np.pi * 5.0) - 1).max() <= 0.02
        # regenerating the bag with the documented command gives the same data
        fl = synthesize()
        assert np.allclose(data[:, :4], fl.struts_m, rtol=0, atol=1e-12)
        # the flight condition: the profile's airspeed, the take-off weight throughout
        assert np.array_equal(data[:, 5], fl.airspeed_m_s) and np.all(data[:, 6] == 6500.0)
        assert data[0, 5] == 0.0 and abs(data[-1, 5] - 72.0) < 1e-3
