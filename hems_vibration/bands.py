"""One-third-octave band rms of a record, unweighted or weighted, as a WBV meter shows them.

Band ``n`` has the exact centre ``10^(n/10)`` Hz and edges ``centre 10^(+-1/20)``
(base-10 bands, ISO 266 / IEC 61260). The rms of a band is taken from the
record's FFT (Parseval): the power of every bin with ``lower <= f < upper``,
after multiplying the spectrum by the analog weighting ``k W(f)`` when one is
given. The bands tile the axis, so their powers add up to the power of the
record between the first lower and the last upper edge. Bands above Nyquist,
or too narrow to hold an FFT bin of a short record (width 0.23 fc: a band
needs a record longer than about 4.3 / fc seconds), are NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.weighting import Weighting, frequency_response

__all__ = ["DEFAULT_BANDS", "BandSpectrum", "band_centres", "band_numbers", "third_octave_rms", "third_octave_spectra"]

DEFAULT_BANDS = (-3, 19)  # 0.5 Hz .. 79.4 Hz
_HALF_BAND = 10.0 ** (1.0 / 20.0)


@dataclass(frozen=True)
class BandSpectrum:
    """Band rms ``(n_bands,)`` or ``(n_bands, n_channels)`` in the signal's units (m/s^2)."""

    band_n: np.ndarray
    centre_hz: np.ndarray
    lower_hz: np.ndarray
    upper_hz: np.ndarray
    rms: np.ndarray
    weighting: str | None
    k: float


def band_numbers(first: int = DEFAULT_BANDS[0], last: int = DEFAULT_BANDS[1]) -> np.ndarray:
    """Band numbers ``first..last`` inclusive."""
    return np.arange(int(first), int(last) + 1)


def band_centres(first: int = DEFAULT_BANDS[0], last: int = DEFAULT_BANDS[1]) -> np.ndarray:
    """Exact one-third-octave centres ``10^(n/10)`` Hz for bands ``first..last``."""
    return 10.0 ** (band_numbers(first, last) / 10.0)


def third_octave_rms(x: np.ndarray, sample_rate_hz: float, weighting: str | Weighting | None = None,
                     k: float = 1.0, bands: tuple[int, int] = DEFAULT_BANDS) -> BandSpectrum:
    """Band rms of a record ``[samples]`` or ``[samples x channels]`` (time along axis 0).

    ``weighting=None``: unweighted; otherwise the analog ``k W(f)`` is applied.
    """
    return third_octave_spectra(x, sample_rate_hz, [(weighting, k)], bands)[0]


def third_octave_spectra(x: np.ndarray, sample_rate_hz: float,
                         weightings: Sequence[tuple[str | Weighting | None, float]],
                         bands: tuple[int, int] = DEFAULT_BANDS) -> list[BandSpectrum]:
    """:func:`third_octave_rms` of one record for several ``(weighting or None, k)``, from one FFT.

    (The FFT of a long record costs more than everything else here: the unweighted and
    the weighted spectra of a channel should share it.)
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n < 2:
        raise ValueError(f"need at least 2 samples, got {n}")
    fs = float(sample_rate_hz)
    freqs = np.fft.rfftfreq(n, 1.0 / fs)
    nums = band_numbers(*bands)
    centre = 10.0 ** (nums / 10.0)
    lower, upper = centre / _HALF_BAND, centre * _HALF_BAND
    i_lo = np.searchsorted(freqs, lower, side="left")
    i_hi = np.searchsorted(freqs, upper, side="left")
    # power and weighting only on the bins the bands cover (0.45-89 Hz of a 2 kHz record's
    # 1000 Hz: a tenth of the work; the weighting's analog response is the costly part)
    a0, b0 = int(i_lo[0]), int(i_hi[-1])
    spec = np.fft.rfft(x, axis=0)[a0:b0]
    power0 = np.abs(spec) ** 2 / float(n) ** 2
    # one-sided: every bin except DC (and Nyquist for even n) stands for two
    two = (np.arange(a0, b0) >= 1) & (np.arange(a0, b0) < (n + 1) // 2)
    power0[two] *= 2.0
    out = []
    for weighting, k in weightings:
        power = power0
        if weighting is not None:
            gain = np.abs(k * frequency_response(weighting, freqs[a0:b0])) ** 2
            power = power0 * gain.reshape((-1,) + (1,) * (x.ndim - 1))
        # a sum per band, not differences of a cumulative sum: the 1 g at DC would swamp small bands
        rms = np.sqrt(np.stack([power[a - a0:b - a0].sum(axis=0) for a, b in zip(i_lo, i_hi)]))
        rms[(i_hi <= i_lo) | (upper > fs / 2.0)] = np.nan
        name = None if weighting is None else getattr(weighting, "name", weighting)
        out.append(BandSpectrum(nums, centre, lower, upper, rms, name, float(k) if weighting is not None else 1.0))
    return out
