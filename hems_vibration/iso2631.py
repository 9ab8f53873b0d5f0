"""ISO 2631-1:1997 (+Amd 1:2010) metrics, posture factors, exposure and comfort assessment.

Metric functions take a *frequency-weighted* acceleration (m/s^2) as a 1-D
array ``[samples]`` or ``[samples x channels]`` (time along axis 0) sampled at
``sample_rate_hz``; weight raw data first with :mod:`hems_vibration.weighting`
(or let :class:`hems_vibration.rating_stream.StreamingRater` do all of it on
streamed blocks). Posture factors ``k`` multiply the weighted signal.

Running rms (Eqs. 2-3) uses tau = 1 s. Linear integration averages the last
``round(tau fs)`` samples; samples before the record starts count as zero (the
first second under-reads rather than inventing data). Exponential integration
is the recursion ``y[n] = a y[n-1] + (1 - a) x[n]^2`` with ``a = exp(-1/(tau fs))``,
whose DC gain is exactly 1. MTVV is the maximum of the linear running rms
(ISO 8041); :func:`mtvv` takes ``method="exponential"`` for the other one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy import signal

from hems_vibration.errors import InputError
from hems_vibration.weighting import Weighting, frequency_response

__all__ = [
    "AxisFactor", "COMFORT_BANDS", "CREST_FACTOR_LIMIT", "EIGHT_HOURS_S", "EUAssessment", "EU_ACTION_A8",
    "EU_ACTION_VDV", "EU_LIMIT_A8", "EU_LIMIT_VDV", "G_STANDARD", "MTVV_RATIO_LIMIT", "POSTURES", "TAU_S", "UNITS",
    "VDV_RATIO_LIMIT", "ValidityFlags", "a8", "comfort_labels", "crest_factor", "daily_exposure", "eu_assessment",
    "eu_daily_a8", "exponential_coefficient", "harmonic_aw", "msdv", "mtvv", "posture_factors", "rms",
    "running_rms", "to_si", "validity_flags", "vdv", "vdv_daily", "vdv_total", "vector_sum", "window_samples",
]

G_STANDARD = 9.80665  # m/s^2 per g (ISO 80000-3)
EIGHT_HOURS_S = 8.0 * 3600.0
TAU_S = 1.0  # running-rms integration time (ISO 2631-1 6.3.1)

# EU Directive 2002/44/EC, whole-body vibration (Art. 3)
EU_ACTION_A8 = 0.5  # m/s^2
EU_LIMIT_A8 = 1.15  # m/s^2
EU_ACTION_VDV = 9.1  # m/s^1.75
EU_LIMIT_VDV = 21.0  # m/s^1.75

# ISO 2631-1 6.3.3: the basic (rms) method may underestimate above these
CREST_FACTOR_LIMIT = 9.0
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75

UNITS: Mapping[str, float] = MappingProxyType({"m/s2": 1.0, "m/s^2": 1.0, "g": G_STANDARD})


def to_si(x: np.ndarray, units: str) -> np.ndarray:
    """Acceleration in ``units`` (``"m/s2"`` or ``"g"``) converted to m/s^2."""
    try:
        scale = UNITS[units]
    except KeyError:
        raise InputError(f"unknown acceleration units {units!r}; known: {', '.join(UNITS)}") from None
    return np.asarray(x, dtype=float) * scale


# --- posture factors (ISO 2631-1 Table 1 / paper Table 1) ---------------------------------

@dataclass(frozen=True)
class AxisFactor:
    """Weighting and multiplying factor ``k`` of one axis at one measuring position."""

    weighting: str
    k: float


def _axes(**kw: tuple[str, float]) -> Mapping[str, AxisFactor]:
    return MappingProxyType({axis: AxisFactor(*v) for axis, v in kw.items()})


POSTURES: Mapping[str, Mapping[str, AxisFactor]] = MappingProxyType({
    # comfort
    "seated_seat": _axes(x=("Wd", 1.0), y=("Wd", 1.0), z=("Wk", 1.0),
                         rx=("We", 0.63), ry=("We", 0.4), rz=("We", 0.2)),
    "seated_backrest": _axes(x=("Wc", 0.8), y=("Wd", 0.5), z=("Wd", 0.4)),
    "seated_feet": _axes(x=("Wk", 0.25), y=("Wk", 0.25), z=("Wk", 0.4)),
    "standing_floor": _axes(x=("Wd", 1.0), y=("Wd", 1.0), z=("Wk", 1.0)),
    "recumbent": _axes(x=("Wd", 1.0), y=("Wd", 1.0), z=("Wk", 1.0)),
    "recumbent_head": _axes(z=("Wj", 1.0)),
    # health assessment of seated people (ISO 2631-1 7.2.3, EU 2002/44/EC)
    "seated_health": _axes(x=("Wd", 1.4), y=("Wd", 1.4), z=("Wk", 1.0)),
})


def posture_factors(posture: str) -> Mapping[str, AxisFactor]:
    """Axis -> :class:`AxisFactor` for a posture name in :data:`POSTURES`."""
    try:
        return POSTURES[posture]
    except KeyError:
        raise InputError(f"unknown posture {posture!r}; known: {', '.join(POSTURES)}") from None


def vector_sum(awx: np.ndarray | float, awy: np.ndarray | float, awz: np.ndarray | float,
               k: Sequence[float] = (1.0, 1.0, 1.0)) -> np.ndarray | float:
    """Vibration total value ``sqrt(kx^2 awx^2 + ky^2 awy^2 + kz^2 awz^2)`` (pass k = 1 if the aw hold k)."""
    kx, ky, kz = k
    return np.sqrt((kx * np.asarray(awx)) ** 2 + (ky * np.asarray(awy)) ** 2 + (kz * np.asarray(awz)) ** 2)[()]


# --- metrics of a weighted signal ----------------------------------------------------------

def window_samples(sample_rate_hz: float, tau_s: float = TAU_S) -> int:
    """Samples in the linear running-rms window (``round(tau fs)``, at least 1)."""
    return max(1, int(round(tau_s * sample_rate_hz)))


def exponential_coefficient(sample_rate_hz: float, tau_s: float = TAU_S) -> float:
    """Pole ``a = exp(-1/(tau fs))`` of the exponential running mean square."""
    return math.exp(-1.0 / (tau_s * sample_rate_hz))


def rms(a: np.ndarray) -> np.ndarray | float:
    """``a_w``: rms over axis 0 (the exposure), m/s^2."""
    a = np.asarray(a, dtype=float)
    return np.sqrt(np.mean(a * a, axis=0))[()]


def running_rms(a: np.ndarray, sample_rate_hz: float, tau_s: float = TAU_S,
                method: str = "linear") -> np.ndarray:
    """Running rms ``a_w(t0)`` (ISO 2631-1 Eq. 2 linear, Eq. 3 exponential), same shape as ``a``."""
    a2 = np.square(np.asarray(a, dtype=float))
    if method == "linear":
        n = window_samples(sample_rate_hz, tau_s)
        c = np.cumsum(a2, axis=0)
        win = c.copy()
        win[n:] -= c[:-n]
        return np.sqrt(np.maximum(win, 0.0) / n)
    if method == "exponential":
        alpha = exponential_coefficient(sample_rate_hz, tau_s)
        return np.sqrt(signal.lfilter([1.0 - alpha], [1.0, -alpha], a2, axis=0))
    raise ValueError(f"method must be 'linear' or 'exponential', got {method!r}")


def mtvv(a: np.ndarray, sample_rate_hz: float, tau_s: float = TAU_S,
         method: str = "linear") -> np.ndarray | float:
    """Maximum transient vibration value: maximum of the running rms (m/s^2)."""
    return np.max(running_rms(a, sample_rate_hz, tau_s, method), axis=0)[()]


def vdv(a: np.ndarray, sample_rate_hz: float) -> np.ndarray | float:
    """Vibration dose value ``(integral a^4 dt)^(1/4)`` in m/s^1.75."""
    a2 = np.square(np.asarray(a, dtype=float))
    return (np.sum(a2 * a2, axis=0) / sample_rate_hz) ** 0.25


def msdv(a_wf: np.ndarray, sample_rate_hz: float) -> np.ndarray | float:
    """Motion sickness dose value ``(integral a^2 dt)^(1/2)`` (m/s^1.5) of a Wf-weighted signal."""
    a = np.asarray(a_wf, dtype=float)
    return np.sqrt(np.sum(a * a, axis=0) / sample_rate_hz)[()]


def crest_factor(a: np.ndarray) -> np.ndarray | float:
    """Peak ``max |a|`` over rms (dimensionless; nan for a zero signal)."""
    a = np.asarray(a, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.max(np.abs(a), axis=0) / np.sqrt(np.mean(a * a, axis=0)))[()]


# --- exposure -------------------------------------------------------------------------------

def a8(aw: np.ndarray | float, exposure_s: np.ndarray | float) -> np.ndarray | float:
    """Daily exposure ``A(8) = a_w sqrt(T / 8 h)`` (m/s^2)."""
    return np.asarray(aw, dtype=float) * np.sqrt(np.asarray(exposure_s, dtype=float) / EIGHT_HOURS_S)[()]


def daily_exposure(aws: Sequence[float], exposures_s: Sequence[float]) -> float:
    """A(8) of several exposures of a day: ``sqrt(sum a_i^2 T_i / 8 h)`` (m/s^2)."""
    aw = np.asarray(aws, dtype=float)
    t = np.asarray(exposures_s, dtype=float)
    if aw.shape != t.shape:
        raise ValueError(f"aws {aw.shape} and exposures_s {t.shape} differ in shape")
    return float(math.sqrt(float(np.sum(aw * aw * t)) / EIGHT_HOURS_S))


def vdv_total(vdvs: Sequence[float]) -> float:
    """VDV of consecutive periods: ``(sum VDV_i^4)^(1/4)`` (m/s^1.75)."""
    v = np.asarray(vdvs, dtype=float)
    return float(np.sum(v**4) ** 0.25)


def vdv_daily(vdv_measured: float, measured_s: float, exposure_s: float) -> float:
    """VDV of a day extrapolated from a representative measurement: ``VDV (T_exp/T_meas)^(1/4)``."""
    return float(vdv_measured * (exposure_s / measured_s) ** 0.25)


@dataclass(frozen=True)
class EUAssessment:
    """Daily exposure against EU Directive 2002/44/EC (whole body)."""

    a8: float | None
    vdv: float | None
    exceeds_action: bool
    exceeds_limit: bool


def eu_assessment(a8_value: float | None = None, vdv_value: float | None = None) -> EUAssessment:
    """Compare A(8) (m/s^2) and/or daily VDV (m/s^1.75) with the action and limit values."""
    if a8_value is None and vdv_value is None:
        raise ValueError("give a8_value, vdv_value or both")
    action = (a8_value is not None and a8_value > EU_ACTION_A8) or (
        vdv_value is not None and vdv_value > EU_ACTION_VDV)
    limit = (a8_value is not None and a8_value > EU_LIMIT_A8) or (
        vdv_value is not None and vdv_value > EU_LIMIT_VDV)
    return EUAssessment(a8_value, vdv_value, bool(action), bool(limit))


def eu_daily_a8(awx: float, awy: float, awz: float, exposure_s: float) -> tuple[float, str]:
    """EU A(8): the highest of ``1.4 awx, 1.4 awy, awz`` times ``sqrt(T/8 h)``; returns (A8, axis)."""
    vals = {"x": 1.4 * awx, "y": 1.4 * awy, "z": awz}
    axis = max(vals, key=vals.__getitem__)
    return float(a8(vals[axis], exposure_s)), axis


# --- comfort (ISO 2631-1 Annex C) and validity of the basic method --------------------------

COMFORT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("not uncomfortable", 0.0, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, math.inf),
)


def comfort_labels(aw: float) -> tuple[str, ...]:
    """Every Annex C label whose band holds ``aw`` (m/s^2); the bands overlap on purpose.

    Inner bands are closed; the first is ``aw < 0.315``, the last ``aw > 2``.
    """
    v = float(aw)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"comfort needs a finite non-negative aw, got {aw!r}")
    first, last = COMFORT_BANDS[0], COMFORT_BANDS[-1]
    out = [first[0]] if v < first[2] else []
    out += [name for name, lo, hi in COMFORT_BANDS[1:-1] if lo <= v <= hi]
    if v > last[1]:
        out.append(last[0])
    return tuple(out)


@dataclass(frozen=True)
class ValidityFlags:
    """ISO 2631-1 6.3.3: True where the basic (rms) evaluation may underestimate."""

    crest_factor_above_9: bool
    mtvv_ratio_above_1_5: bool
    vdv_ratio_above_1_75: bool

    @property
    def basic_method_valid(self) -> bool:
        return not (self.crest_factor_above_9 or self.mtvv_ratio_above_1_5 or self.vdv_ratio_above_1_75)


def validity_flags(aw: float, crest: float, mtvv_value: float, vdv_value: float,
                   exposure_s: float) -> ValidityFlags:
    """Flags from the crest factor, ``MTVV/aw`` and ``VDV/(aw T^(1/4))`` (nan ratios give False)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        mr = mtvv_value / aw if aw > 0 else math.nan
        vr = vdv_value / (aw * exposure_s**0.25) if aw > 0 and exposure_s > 0 else math.nan
    return ValidityFlags(bool(crest > CREST_FACTOR_LIMIT), bool(mr > MTVV_RATIO_LIMIT),
                         bool(vr > VDV_RATIO_LIMIT))


# --- harmonic (steady-state) rating ---------------------------------------------------------

def harmonic_aw(freqs_hz: np.ndarray, amplitudes: np.ndarray, weighting: str | Weighting,
                k: float | np.ndarray = 1.0) -> np.ndarray | float:
    """``a_w = sqrt(sum_n |W(f_n) k A_n|^2 / 2)`` of a steady-state response.

    ``freqs_hz``: (n_freq,) distinct frequencies >= 0; ``amplitudes``: complex
    peak amplitudes (m/s^2), shape (n_freq,) or (n_freq, n_channels); ``k``
    scalar or (n_channels,). Returns a float or (n_channels,).
    """
    f = np.asarray(freqs_hz, dtype=float)
    amp = np.asarray(amplitudes)
    if f.ndim != 1 or amp.ndim not in (1, 2) or amp.shape[0] != f.shape[0]:
        raise ValueError(f"freqs_hz {f.shape} and amplitudes {amp.shape}: need (n,) and (n,) or (n, channels)")
    if np.any(f < 0) or not np.all(np.isfinite(f)):
        raise ValueError("freqs_hz must be finite and >= 0")
    if np.unique(f).size != f.size:
        # equal frequencies add coherently; summing powers would be wrong
        raise ValueError("freqs_hz must be distinct: add the complex amplitudes of equal frequencies first")
    w = frequency_response(weighting, f)
    wa = (w if amp.ndim == 1 else w[:, None]) * amp * np.asarray(k, dtype=float)
    return np.sqrt(np.sum(np.abs(wa) ** 2, axis=0) / 2.0)[()]
