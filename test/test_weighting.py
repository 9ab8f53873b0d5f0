"""Weightings against ISO 8041-1 Annex B, digital realisation on sine tones, FFT application."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from hems_vibration import weighting as W
from hems_vibration.errors import InputError

# a copy of the project's reference table (ISO 8041-1 Annex B), kept with the tests
ANNEX_B = Path(__file__).resolve().parent / "data" / "iso8041-1-annexB-weighting-factors.csv"
ISO_WEIGHTINGS = ("Wb", "Wc", "Wd", "We", "Wf", "Wj", "Wk", "Wm")


def annex_b_rows() -> list[dict[str, str]]:
    with open(ANNEX_B, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def rows() -> list[dict[str, str]]:
    return annex_b_rows()


def test_annex_b_covers_every_weighting(rows):
    assert {r["weighting"] for r in rows} == set(ISO_WEIGHTINGS)


@pytest.mark.parametrize("name", ISO_WEIGHTINGS)
def test_analog_matches_every_annex_b_row(rows, name):
    mine = [r for r in rows if r["weighting"] == name]
    assert len(mine) >= 20
    n = np.array([int(r["band_n"]) for r in mine])
    table = np.array([float(r["factor"]) for r in mine])
    f = 10.0 ** (n / 10.0)  # exact band centres, not the rounded ones in the file
    assert np.allclose(f, [float(r["frequency_hz"]) for r in mine], rtol=1e-4)
    got = np.abs(W.frequency_response(name, f))
    rel = np.abs(got / table - 1.0)
    assert rel.max() <= 0.005, (name, f[rel.argmax()], got[rel.argmax()], table[rel.argmax()])


def test_band_pseudo_weighting_is_the_band_limits_only():
    f = np.array([0.0, 0.4, 1.0, 10.0, 100.0, 1000.0])
    h = W.frequency_response("band", f)
    s = 2j * np.pi * f[1:]
    w1, w2 = 2 * np.pi * 0.4, 2 * np.pi * 100.0
    hh = s**2 / (s**2 + math.sqrt(2) * w1 * s + w1**2)
    hl = w2**2 / (s**2 + math.sqrt(2) * w2 * s + w2**2)
    assert h[0] == 0.0
    assert np.allclose(h[1:], hh * hl, rtol=1e-12)
    assert abs(abs(h[1]) - 1 / math.sqrt(2)) < 1e-3 and abs(abs(h[4]) - 1 / math.sqrt(2)) < 1e-3


@pytest.mark.parametrize("name", list(W.WEIGHTINGS))
def test_no_dc_and_shape_kept(name):
    f = np.array([[0.0, 1.0], [2.0, 3.0]])
    h = W.frequency_response(name, f)
    assert h.shape == (2, 2) and h[0, 0] == 0.0
    assert np.allclose(W.get_weighting(name).response(f), h)


def test_unknown_weighting_is_input_error():
    with pytest.raises(InputError, match="unknown weighting 'Wz'"):
        W.frequency_response("Wz", [1.0])


def _tone_gains(name: str, fs: float, freqs: np.ndarray, design: str) -> np.ndarray:
    """|output| / |input| of the digital filter for steady sine tones (start-up excluded)."""
    w = W.get_weighting(name)
    settle = 80.0 if name == "Wf" else 15.0
    meas = 40.0 if name == "Wf" else 5.0
    t = np.arange(int((settle + meas) * fs)) / fs
    x = np.sin(2 * np.pi * freqs[None, :] * t[:, None])
    y = signal.sosfilt(W.digital_sos(w, fs, design), x, axis=0)
    keep = t >= settle
    gains = np.empty(len(freqs))
    for i, f in enumerate(freqs):  # least-squares amplitude: needs no whole number of periods
        basis = np.column_stack([np.sin(2 * np.pi * f * t[keep]), np.cos(2 * np.pi * f * t[keep])])
        coef, *_ = np.linalg.lstsq(basis, y[keep, i], rcond=None)
        gains[i] = math.hypot(*coef)
    return gains


def _band_tones(name: str) -> np.ndarray:
    lo, hi = W.get_weighting(name).band_hz
    f = 10.0 ** (np.arange(-20, 20) / 10.0)
    f = f[(f >= lo * 0.999) & (f <= hi * 1.001)]
    return f[np.abs(W.frequency_response(name, f)) >= 0.01]


@pytest.mark.parametrize("design", W.DESIGNS)
@pytest.mark.parametrize("name", list(W.WEIGHTINGS))
def test_digital_tones_at_1khz(name, design):
    f = _band_tones(name)
    rel = np.abs(_tone_gains(name, 1000.0, f, design) / np.abs(W.frequency_response(name, f)) - 1.0)
    assert rel[f <= 30.0].max() <= 0.01, (f, rel)
    assert rel[f <= 80.0].max() <= 0.05, (f, rel)
    # the reported error is the worst case of the same quantity on a dense grid
    assert rel.max() <= W.digital_error(name, 1000.0, design) + 1e-4


@pytest.mark.parametrize("design", W.DESIGNS)
@pytest.mark.parametrize("name", ["Wk", "Wd", "Wj", "Wb", "band"])
def test_digital_tones_at_4khz(name, design):
    f = _band_tones(name)
    rel = np.abs(_tone_gains(name, 4000.0, f, design) / np.abs(W.frequency_response(name, f)) - 1.0)
    assert rel.max() <= 0.01, (f, rel)


def test_optimized_design_beats_plain_prewarp():
    for name in ("Wk", "Wd", "Wj", "Wb"):
        for fs in (500.0, 1000.0, 2000.0):
            assert W.digital_error(name, fs) < 0.5 * W.digital_error(name, fs, "prewarp")


@pytest.mark.parametrize("design", W.DESIGNS)
def test_min_sample_rate_is_the_5_percent_boundary(design):
    for name in ("Wk", "Wj", "Wf"):
        fmin = W.min_sample_rate(name, design=design)
        assert W.digital_error(name, fmin, design) <= 0.05
        assert W.digital_error(name, fmin / 1.002, design) > 0.05
    assert 250 < W.min_sample_rate("Wk") < 400 < W.min_sample_rate("Wk", design="prewarp") < 600


def test_check_sample_rate_message_names_minimum():
    fmin = math.ceil(W.min_sample_rate("Wk"))
    with pytest.raises(InputError, match=f"minimum sample rate {fmin} Hz"):
        W.check_sample_rate("Wk", 200.0)
    assert W.check_sample_rate("Wk", 1000.0) < 0.005
    assert W.digital_error("Wk", 150.0) == math.inf
    with pytest.raises(InputError, match="minimum"):
        W.digital_sos("Wk", 150.0)


def test_fft_application_gives_exact_steady_state():
    fs, n = 512.0, 4096  # 8 s: whole periods of every tone below
    t = np.arange(n) / fs
    freqs = np.array([0.5, 2.0, 8.0, 25.0, 63.0])
    x = np.sin(2 * np.pi * freqs * t[:, None])
    for name in ("Wk", "Wd", "band"):
        y = W.apply_weighting_fft(x, fs, name, axis=0)
        h = W.frequency_response(name, freqs)
        expect = np.abs(h) * np.sin(2 * np.pi * freqs * t[:, None] + np.angle(h))
        assert np.allclose(y, expect, atol=1e-12)
    y_t = W.apply_weighting_fft(x.T, fs, "Wk", axis=1)
    assert np.allclose(y_t.T, W.apply_weighting_fft(x, fs, "Wk"), atol=1e-14)


def test_digital_matches_fft_after_startup():
    fs, n = 1000.0, 40000
    rng = np.random.default_rng(3)
    x = np.zeros((n, 1))
    x[:20000, 0] = rng.standard_normal(20000)  # then 20 s of silence: both filters end at rest
    y_fft = W.apply_weighting_fft(np.vstack([x, np.zeros((n, 1))]), fs, "Wk")[:n]
    y_dig = W.filter_digital(x, fs, "Wk", initial="zero")
    rms_fft = np.sqrt(np.mean(y_fft**2))
    rms_dig = np.sqrt(np.mean(y_dig**2))
    assert abs(rms_dig / rms_fft - 1.0) < 0.005


def test_steady_initial_state_removes_offset_transient():
    fs = 1000.0
    x = np.full((3000, 2), 9.80665)
    assert np.max(np.abs(W.filter_digital(x, fs, "Wk"))) < 1e-9
    assert np.max(np.abs(W.filter_digital(x, fs, "Wk", initial="zero"))) > 1.0
