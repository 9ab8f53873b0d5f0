"""One-third-octave band rms: exact centres, sine placement, Parseval, weighted bands vs harmonic a_w."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hems_vibration.bands import band_centres, third_octave_rms
from hems_vibration.iso2631 import harmonic_aw, rms
from hems_vibration.weighting import apply_weighting_fft, frequency_response

FS = 1024.0
T = 64.0  # every centre below lands close to an FFT bin (1/64 Hz resolution)


def test_exact_centres_cover_half_to_eighty_hz():
    c = band_centres()
    assert c[0] == pytest.approx(0.5012, rel=1e-4) and c[-1] == pytest.approx(79.43, rel=1e-4)
    assert np.array_equal(c, 10.0 ** (np.arange(-3, 20) / 10.0))
    spec = third_octave_rms(np.random.default_rng(0).standard_normal(4096), FS)
    assert np.allclose(spec.upper_hz[:-1], spec.lower_hz[1:], rtol=1e-14)  # bands tile the axis
    assert np.allclose(spec.upper_hz / spec.lower_hz, 10 ** 0.1)


def test_sines_land_in_their_bands():
    t = np.arange(int(FS * T)) / FS
    bands = np.array([-3, 4, 14, 19])  # 0.5, 2.5, 25, 79 Hz
    freqs = np.round(10.0 ** (bands / 10.0) * T) / T  # whole periods
    amps = np.array([0.3, 1.0, 2.0, 0.5])
    x = np.sin(2 * np.pi * freqs * t[:, None]) * amps  # [samples x 4 channels]
    unw = third_octave_rms(x, FS)
    wtd = third_octave_rms(x, FS, "Wk", k=1.4)
    assert unw.rms.shape == (23, 4) and unw.weighting is None and wtd.weighting == "Wk" and wtd.k == 1.4
    for j, n in enumerate(bands):
        row = int(np.flatnonzero(unw.band_n == n)[0])
        assert unw.rms[row, j] == pytest.approx(amps[j] / math.sqrt(2), rel=1e-9)
        assert wtd.rms[row, j] == pytest.approx(1.4 * abs(frequency_response("Wk", freqs[j])) * amps[j] / math.sqrt(2),
                                                rel=1e-9)
        others = np.delete(unw.rms[:, j], row)
        assert np.all(others < 1e-9 * amps[j])


def test_parseval_band_powers_add_up():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(int(FS * 32)) + 9.80665  # 1 g offset must not leak into any band
    spec = third_octave_rms(x, FS, bands=(-3, 26))
    total_band = np.sum(spec.rms**2)
    f = np.fft.rfftfreq(len(x), 1 / FS)
    X = np.fft.rfft(x)
    keep = (f >= spec.lower_hz[0]) & (f < spec.upper_hz[-1])
    assert total_band == pytest.approx(2 * np.sum(np.abs(X[keep]) ** 2) / len(x) ** 2, rel=1e-12)
    # white noise: each band holds its share of the variance (statistical, loose)
    expected = np.sqrt((spec.upper_hz - spec.lower_hz) / (FS / 2))
    assert np.allclose(spec.rms[-8:], expected[-8:], rtol=0.15)


def test_weighted_bands_sum_to_aw_of_a_multisine():
    t = np.arange(int(FS * T)) / FS
    freqs = np.round(10.0 ** (np.arange(-2, 19, 2) / 10.0) * T) / T
    amps = np.linspace(0.2, 1.0, len(freqs)) * np.exp(1j * np.linspace(0, 3, len(freqs)))
    x = np.real(amps * np.exp(2j * np.pi * freqs * t[:, None])).sum(axis=1)
    wtd = third_octave_rms(x, FS, "Wk")
    aw_bands = math.sqrt(np.nansum(wtd.rms**2))
    assert aw_bands == pytest.approx(harmonic_aw(freqs, amps, "Wk"), rel=1e-9)
    assert aw_bands == pytest.approx(rms(apply_weighting_fft(x, FS, "Wk")), rel=1e-9)


def test_bands_beyond_nyquist_or_resolution_are_nan():
    spec = third_octave_rms(np.ones(256), 100.0, bands=(-3, 19))  # 2.56 s record at 100 Hz
    above = spec.upper_hz > 50.0
    assert np.all(np.isnan(spec.rms[above]))
    assert np.isnan(spec.rms[0])  # 0.45-0.56 Hz holds no bin of a 2.56 s record
    assert np.all(np.isfinite(spec.rms[~above & (spec.centre_hz > 2.0)]))
    with pytest.raises(ValueError):
        third_octave_rms(np.ones(1), 100.0)
