"""ISO 2631-1 / ISO 8041-1 frequency weightings: analog response, digital filters, FFT use.

Every weighting is the Annex A product ``H = K Hh Hl Ht Hs`` of four analog
second-order sections (band limits Hh, Hl; acceleration-velocity transition Ht;
upward step Hs), with ``s = j 2 pi f``:

- ``Hh = s^2 / (s^2 + sqrt2 w1 s + w1^2)``            (high pass, f1)
- ``Hl = w2^2 / (s^2 + sqrt2 w2 s + w2^2)``           (low pass, f2)
- ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)``    (f3 absent: numerator 1)
- ``Hs = (w5/w6)^2 (1 + s/(Q5 w5) + (s/w5)^2) / (1 + s/(Q6 w6) + (s/w6)^2)``

A missing term is 1. ``band`` is the pseudo-weighting made of the band limits
only (0.4-100 Hz), for unweighted channels such as equipment: it still removes
the 1 g a recorded accelerometer carries.

Digital realisation (streaming): one biquad per analog section, bilinear
transform with a pre-warping frequency per section. Design ``"prewarp"``
warps each section at its own corner; design ``"optimized"`` (default) then
moves the warping frequencies of the low-pass and transition sections
(the only ones near the top of the band) to minimise the worst magnitude
error in the weighting's nominal band: about 10x smaller errors at the same
rate (Wk at 1 kHz: 1.4 % -> 0.1 %). Errors are relative magnitude errors
against the analog response over the ISO 8041 nominal frequency range where
``|W| >= 0.01``.
"""

from __future__ import annotations

import functools
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType, ModuleType

import numpy as np

from hems_vibration import disk_cache
from hems_vibration.errors import InputError

__all__ = [
    "DEFAULT_MAX_ERROR", "DESIGNS", "WEIGHTINGS", "Weighting", "apply_weighting_fft", "check_sample_rate",
    "digital_error", "digital_sos", "filter_digital", "frequency_response", "get_weighting", "min_sample_rate",
    "sosfilt_rows", "steady_state_zi", "unit_steady_state_zi",
]

DEFAULT_MAX_ERROR = 0.05
DESIGNS = ("optimized", "prewarp")
_GRID_POINTS = 200  # log grid over the nominal band for error evaluation


@dataclass(frozen=True)
class Weighting:
    """Parameters of one Annex A weighting (frequencies in Hz; None = term absent).

    ``band_hz`` is the nominal frequency range (ISO 8041-1) over which the
    digital realisation is checked.
    """

    name: str
    f1: float | None
    f2: float | None
    f3: float | None = None
    f4: float | None = None
    q4: float | None = None
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None
    gain: float = 1.0
    band_hz: tuple[float, float] = (0.5, 80.0)
    description: str = ""

    def response(self, freqs_hz: np.ndarray) -> np.ndarray:
        """Complex analog response at ``freqs_hz`` (any shape, Hz; 0 allowed)."""
        return frequency_response(self, freqs_hz)


def _w(name: str, *params: float | None, gain: float = 1.0, band: tuple[float, float] = (0.5, 80.0),
       description: str = "") -> Weighting:
    return Weighting(name, *params, gain=gain, band_hz=band, description=description)


WEIGHTINGS: Mapping[str, Weighting] = MappingProxyType({
    w.name: w
    for w in (
        _w("Wk", 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91,
           description="vertical, seat surface / standing / recumbent (ISO 2631-1)"),
        _w("Wd", 0.4, 100.0, 2.0, 2.0, 0.63, description="horizontal x, y (ISO 2631-1)"),
        _w("Wf", 0.08, 0.63, None, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, band=(0.1, 0.5),
           description="motion sickness, vertical (ISO 2631-1)"),
        _w("Wc", 0.4, 100.0, 8.0, 8.0, 0.63, description="seat back x (ISO 2631-1)"),
        _w("We", 0.4, 100.0, 1.0, 1.0, 0.63, description="rotational (ISO 2631-1)"),
        _w("Wj", 0.4, 100.0, None, None, None, 3.75, 0.91, 5.32, 0.91,
           description="vertical under the head, recumbent (ISO 2631-1)"),
        _w("Wb", 0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, gain=1.024,
           description="vertical, railway / BS 6841 (ISO 2631-4)"),
        _w("Wm", 0.7943, 100.0, 5.684, 5.684, 0.5, band=(1.0, 80.0),
           description="buildings, all directions (ISO 2631-2)"),
        _w("band", 0.4, 100.0, description="band limits 0.4-100 Hz only (unweighted, e.g. equipment)"),
    )
})


def get_weighting(weighting: str | Weighting) -> Weighting:
    """The :class:`Weighting` for a name (``"Wk"``, ..., ``"band"``) or the object itself."""
    if isinstance(weighting, Weighting):
        return weighting
    try:
        return WEIGHTINGS[weighting]
    except (KeyError, TypeError):
        raise InputError(
            f"unknown weighting {weighting!r}; known: {', '.join(WEIGHTINGS)}") from None


@dataclass(frozen=True)
class _Section:
    """Analog biquad ``(b0 + b1 s + b2 s^2) / (a0 + a1 s + a2 s^2)`` and its natural warp (Hz)."""

    kind: str  # "Hh" | "Hl" | "Ht" | "Hs"
    b: tuple[float, float, float]
    a: tuple[float, float, float]
    warp_hz: float


@functools.lru_cache(maxsize=None)
def _sections(w: Weighting) -> tuple[_Section, ...]:
    tau = 2.0 * math.pi
    out: list[_Section] = []
    if w.f1 is not None:
        w1 = tau * w.f1
        out.append(_Section("Hh", (0.0, 0.0, 1.0 / w1**2), (1.0, math.sqrt(2) / w1, 1.0 / w1**2), w.f1))
    if w.f2 is not None:
        w2 = tau * w.f2
        out.append(_Section("Hl", (1.0, 0.0, 0.0), (1.0, math.sqrt(2) / w2, 1.0 / w2**2), w.f2))
    if w.f4 is not None:
        w4 = tau * w.f4
        b1 = 0.0 if w.f3 is None else 1.0 / (tau * w.f3)
        out.append(_Section("Ht", (1.0, b1, 0.0), (1.0, 1.0 / (w.q4 * w4), 1.0 / w4**2), w.f4))
    if w.f5 is not None:
        w5, w6 = tau * w.f5, tau * w.f6
        g = (w5 / w6) ** 2
        out.append(_Section("Hs", (g, g / (w.q5 * w5), g / w5**2),
                            (1.0, 1.0 / (w.q6 * w6), 1.0 / w6**2), math.sqrt(w.f5 * w.f6)))
    if not out:
        raise ValueError(f"weighting {w.name!r} has no section")
    if w.gain != 1.0:
        s0 = out[0]
        out[0] = _Section(s0.kind, tuple(w.gain * c for c in s0.b), s0.a, s0.warp_hz)
    return tuple(out)


def frequency_response(weighting: str | Weighting, freqs_hz: np.ndarray) -> np.ndarray:
    """Complex analog response ``W(j 2 pi f)`` at ``freqs_hz`` (Hz, any shape)."""
    w = get_weighting(weighting)
    s = 2j * np.pi * np.asarray(freqs_hz, dtype=float)
    h = np.ones(s.shape, dtype=complex)
    for sec in _sections(w):
        h *= (sec.b[0] + s * (sec.b[1] + s * sec.b[2])) / (sec.a[0] + s * (sec.a[1] + s * sec.a[2]))
    return h


def _bilinear(sec: _Section, fs: float, warp_hz: float) -> np.ndarray:
    """Digital biquad [b0 b1 b2 1 a1 a2] of an analog section, exact at ``warp_hz``."""
    wp = 2.0 * math.pi * warp_hz
    c = wp / math.tan(wp / (2.0 * fs))

    def z_poly(p: tuple[float, float, float]) -> np.ndarray:
        # s = c (1 - z^-1)/(1 + z^-1), both sides multiplied by (1 + z^-1)^2
        p0, p1, p2 = p
        return np.array([p0 + p1 * c + p2 * c * c, 2.0 * (p0 - p2 * c * c), p0 - p1 * c + p2 * c * c])

    b, a = z_poly(sec.b), z_poly(sec.a)
    return np.concatenate([b / a[0], a / a[0]])


def _digital_response(sos: np.ndarray, freqs_hz: np.ndarray, fs: float) -> np.ndarray:
    z1 = np.exp(-2j * np.pi * np.asarray(freqs_hz, dtype=float) / fs)[:, None]
    num = sos[:, 0] + z1 * (sos[:, 1] + z1 * sos[:, 2])
    den = sos[:, 3] + z1 * (sos[:, 4] + z1 * sos[:, 5])
    return np.prod(num / den, axis=1)


def _error_grid(w: Weighting) -> tuple[np.ndarray, np.ndarray]:
    f = np.geomspace(w.band_hz[0], w.band_hz[1], _GRID_POINTS)
    mag = np.abs(frequency_response(w, f))
    keep = mag >= 0.01
    return f[keep], mag[keep]


def _max_error(sos: np.ndarray, w: Weighting, fs: float) -> float:
    f, mag = _error_grid(w)
    return float(np.max(np.abs(np.abs(_digital_response(sos, f, fs)) / mag - 1.0)))


def _sos_from_warps(secs: tuple[_Section, ...], fs: float, warps: np.ndarray) -> np.ndarray:
    return np.array([_bilinear(sec, fs, fw) for sec, fw in zip(secs, warps)])


@functools.lru_cache(maxsize=256)
def _design(w: Weighting, fs: float, design: str) -> tuple[np.ndarray, float]:
    secs = _sections(w)
    nyq_margin = 0.45 * fs
    if w.band_hz[1] >= 0.5 * fs or any(s.warp_hz >= nyq_margin for s in secs):
        return np.full((len(secs), 6), np.nan), math.inf
    natural = np.array([s.warp_hz for s in secs])
    sos = _sos_from_warps(secs, fs, natural)
    err = _max_error(sos, w, fs)
    free = [i for i, s in enumerate(secs) if s.kind in ("Hl", "Ht")]
    if design == "optimized" and free and err > 1e-6:
        lo = natural[free] / 4.0

        def warps_of(x: np.ndarray) -> np.ndarray:
            warps = natural.copy()
            warps[free] = np.exp(np.clip(x, np.log(lo), math.log(nyq_margin)))
            return warps

        def objective(x: np.ndarray) -> float:
            return _max_error(_sos_from_warps(secs, fs, warps_of(x)), w, fs)

        from scipy import optimize  # here: a cached design never pays for importing it

        res = optimize.minimize(objective, np.log(natural[free]), method="Nelder-Mead",
                                options={"maxiter": 400, "xatol": 1e-3, "fatol": 1e-7})
        if res.fun < err:
            sos = _sos_from_warps(secs, fs, warps_of(res.x))
            err = _max_error(sos, w, fs)
    return sos, err


@functools.lru_cache(maxsize=256)
def _design_kept(w: Weighting, fs: float, design: str) -> tuple[np.ndarray, float]:
    """:func:`_design`, the optimised one kept on disk: its Nelder-Mead search is a third of a
    second per weighting and rate, the same every run (the bisection of :func:`_min_rate`
    stays in memory: it would leave an entry per trial rate)."""
    if design != "optimized":
        return _design(w, fs, design)
    key = disk_cache.content_key((__name__,), repr(w).encode(), fs.hex().encode(), design.encode())
    return disk_cache.cached(f"weighting_{w.name}", key, disk_cache.cache_dir(), lambda: _design(w, fs, design),
                             lambda got: (isinstance(got, tuple) and len(got) == 2
                                          and isinstance(got[0], np.ndarray) and isinstance(got[1], float)))


def _checked_design(weighting: str | Weighting, sample_rate_hz: float, design: str) -> tuple[np.ndarray, float]:
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    fs = float(sample_rate_hz)
    if not (math.isfinite(fs) and fs > 0.0):
        raise InputError(f"sample rate must be a positive number, got {sample_rate_hz!r}")
    return _design_kept(get_weighting(weighting), fs, design)


def digital_sos(weighting: str | Weighting, sample_rate_hz: float, design: str = "optimized") -> np.ndarray:
    """Second-order sections ``(n_sections, 6)`` for :func:`scipy.signal.sosfilt` at ``sample_rate_hz``.

    Raises :class:`InputError` when the nominal band reaches Nyquist (no realisation).
    """
    sos, err = _checked_design(weighting, sample_rate_hz, design)
    if not math.isfinite(err):
        w = get_weighting(weighting)
        raise InputError(f"sample rate {sample_rate_hz:g} Hz cannot realise weighting {w.name}: "
                         f"its band reaches {w.band_hz[1]:g} Hz; minimum {min_sample_rate(w, design=design):.0f} Hz")
    return sos.copy()


def digital_error(weighting: str | Weighting, sample_rate_hz: float, design: str = "optimized") -> float:
    """Worst relative magnitude error of the digital filter vs the analog one in the nominal band (inf if unrealisable)."""
    return _checked_design(weighting, sample_rate_hz, design)[1]


@functools.lru_cache(maxsize=64)
def _min_rate(w: Weighting, max_error: float, design: str) -> float:
    lo = 2.0 * max(w.band_hz[1], max(s.warp_hz for s in _sections(w)) / 0.9)
    hi = lo
    while _design(w, hi, design)[1] > max_error:
        lo, hi = hi, 2.0 * hi
    # error falls with the rate; bisect on log scale to 0.1 %
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        if _design(w, mid, design)[1] > max_error:
            lo = mid
        else:
            hi = mid
    return hi


def min_sample_rate(weighting: str | Weighting, max_error: float = DEFAULT_MAX_ERROR,
                    design: str = "optimized") -> float:
    """Lowest sample rate (Hz, within 0.1 %) whose digital error in the band is <= ``max_error``."""
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    return _min_rate(get_weighting(weighting), float(max_error), design)


def check_sample_rate(weighting: str | Weighting, sample_rate_hz: float,
                      max_error: float = DEFAULT_MAX_ERROR, design: str = "optimized") -> float:
    """Digital error at ``sample_rate_hz``; raises :class:`InputError` naming the minimum rate if > ``max_error``."""
    err = digital_error(weighting, sample_rate_hz, design)
    if err > max_error:
        w = get_weighting(weighting)
        raise InputError(
            f"sample rate {sample_rate_hz:g} Hz is too low for weighting {w.name}: digital error "
            f"{100 * err:.3g} % in {w.band_hz[0]:g}-{w.band_hz[1]:g} Hz exceeds {100 * max_error:g} %; "
            f"minimum sample rate {math.ceil(min_sample_rate(w, max_error, design)):d} Hz")
    return err


@functools.cache
def _sosfilt_in_place() -> Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None:
    """The compiled cascade that signal.sosfilt runs after validating, copying and reshaping its
    inputs; None for a scipy that moved it (then the public function: same arithmetic, more
    overhead).

    Loaded on first use, and on its own when scipy.signal is not imported yet: importing the
    package takes more than a second here (its functions' docstrings are processed at
    import), most of a rater's or vehicle's time to its first block, where the one extension
    module takes 5 ms. It is registered under its own name, so a later ``import scipy.signal``
    uses this very module."""
    name = "scipy.signal._sosfilt"
    mod = sys.modules.get(name) or _extension_alone(name)
    if mod is None:
        try:
            from scipy.signal import _sosfilt as mod
        except ImportError:
            return None
    return getattr(mod, "_sosfilt", None)


def _extension_alone(name: str) -> ModuleType | None:
    """The compiled submodule ``name`` of scipy loaded without its package's ``__init__`` (None:
    not found or not loadable so, e.g. a pure-Python module or another layout)."""
    import importlib.machinery
    import importlib.util

    import scipy

    parts = name.split(".")
    base = Path(scipy.__file__).parent.joinpath(*parts[1:-1])
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = base / f"{parts[-1]}{suffix}"
        if path.is_file():
            try:
                loader = importlib.machinery.ExtensionFileLoader(name, str(path))
                spec = importlib.util.spec_from_file_location(name, path, loader=loader)
                assert spec is not None
                mod = importlib.util.module_from_spec(spec)
                loader.exec_module(mod)
            except Exception:  # noqa: BLE001 - the package import is the fallback
                return None
            sys.modules[name] = mod
            return mod
    return None


def sosfilt_rows(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> None:
    """Filter every row of ``x`` [signals x samples] through ``sos`` in place, carrying ``zi`` in place.

    ``zi`` is ``(signals, n_sections, 2)`` (this row-major layout, not sosfilt's);
    all three float64 and C-contiguous. The arithmetic is scipy's ``sosfilt``
    sample for sample; what is skipped is its per-call validation, copies and
    axis moves, which cost more than the filtering itself on a 50-sample block
    (a streaming rater calls this once per block).
    """
    compiled = _sosfilt_in_place()
    if compiled is not None:
        compiled(sos, x, zi)
        return
    from scipy import signal

    y, zo = signal.sosfilt(sos, x, axis=-1, zi=zi.transpose(1, 0, 2))
    x[...] = y
    zi[...] = zo.transpose(1, 0, 2)


def steady_state_zi(sos: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Filter state ``(n_sections, 2, n_channels)`` as if input ``x0`` (n_channels,) had been constant forever."""
    return unit_steady_state_zi(sos)[:, :, None] * np.asarray(x0, dtype=float)[None, None, :]


def unit_steady_state_zi(sos: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt_zi(sos)``: the state ``(n_sections, 2)`` of a unit input held forever.

    Kept on disk (:mod:`hems_vibration.disk_cache`, keyed by the sections' bytes), so a process
    whose filters are designed already starts them without importing scipy.signal (see
    :func:`_sosfilt_in_place`); the pickle round trip keeps the values bit-identical.
    """
    sos = np.ascontiguousarray(sos, dtype=float)
    return _unit_zi_kept(sos.tobytes(), sos.shape).copy()


@functools.lru_cache(maxsize=64)
def _unit_zi_kept(sos_bytes: bytes, shape: tuple[int, ...]) -> np.ndarray:
    """:func:`unit_steady_state_zi` of the sections ``sos_bytes``, also kept in memory (as
    :func:`_design_kept`): a rater starts its filters again at every layout and gap, and the
    disk entry's key hashes this module's source."""
    sos = np.frombuffer(sos_bytes).reshape(shape)

    def build() -> np.ndarray:
        from scipy import signal

        return signal.sosfilt_zi(sos)
    key = disk_cache.content_key((__name__,), sos_bytes, repr(shape).encode())
    return disk_cache.cached("sosfilt_zi", key, disk_cache.cache_dir(), build,
                             lambda z: isinstance(z, np.ndarray) and z.shape == (shape[0], 2))


def filter_digital(x: np.ndarray, sample_rate_hz: float, weighting: str | Weighting,
                   initial: str = "steady", design: str = "optimized") -> np.ndarray:
    """Weight a record ``[samples x channels]`` (or 1-D) with the digital filter, causal, along axis 0.

    ``initial="steady"`` starts the filter as if the first sample had held forever
    (no step transient from an offset such as 1 g); ``"zero"`` starts from rest.
    """
    x = np.asarray(x, dtype=float)
    sos = digital_sos(weighting, sample_rate_hz, design)
    x2 = x.reshape(len(x), -1)
    if initial == "steady":
        zi = steady_state_zi(sos, x2[0]) if len(x2) else np.zeros((len(sos), 2, x2.shape[1]))
    elif initial == "zero":
        zi = np.zeros((len(sos), 2, x2.shape[1]))
    else:
        raise ValueError(f"initial must be 'steady' or 'zero', got {initial!r}")
    from scipy import signal

    y, _ = signal.sosfilt(sos, x2, axis=0, zi=zi)
    return y.reshape(x.shape)


def apply_weighting_fft(x: np.ndarray, sample_rate_hz: float, weighting: str | Weighting,
                        axis: int = 0) -> np.ndarray:
    """Weight a whole record in the frequency domain with the analog response.

    The record is treated as one period of a periodic signal (circular): a
    stationary record of whole periods gets its exact steady-state response,
    with no start-up transient; anything else gets the wrap-around of the
    filter's memory at the ends. ``x`` real, any shape; returns the same shape.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[axis]
    spec = np.fft.rfft(x, axis=axis)
    h = frequency_response(weighting, np.fft.rfftfreq(n, 1.0 / float(sample_rate_hz)))
    shape = [1] * x.ndim
    shape[axis] = -1
    return np.fft.irfft(spec * h.reshape(shape), n=n, axis=axis)
