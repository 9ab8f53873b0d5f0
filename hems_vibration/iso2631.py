"""ISO 2631-1:1997 (+Amd 1:2010) metrics, posture factors, exposure and comfort assessment.

A(8) has one definition here and everywhere in the package: the daily exposure
``A(8) = sqrt(sum_i (k a_w,i)^2 T_i / 8 h)`` over the exposures ``T_i`` *of a day*
(EU 2002/44/EC Annex B). A measurement stands for the vibration of a task; the
day (``--exposure``, :func:`daily_exposure_eu`; the graph's configured daily
exposure) says how long it lasts. A record's own length is the day only where
that is said (``ChannelRating.a8`` of the streaming rater, a library value).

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
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.weighting import Weighting, frequency_response

__all__ = [
    "ASSESSED_POSTURES", "AXES", "Assessment", "AxisFactor", "AxisPlan", "AxisSetting", "AxisValues",
    "COMFORT_BANDS", "CREST_FACTOR_LIMIT", "DEFAULT_POSTURE", "DailyExposure", "EIGHT_HOURS_S", "EUAssessment",
    "EU_ACTION_A8", "EU_ACTION_VDV", "EU_AXIS_FACTORS", "EU_LIMIT_A8", "EU_LIMIT_VDV", "G_STANDARD",
    "MTVV_RATIO_LIMIT", "POSTURES", "TAU_S", "Task", "UNITS", "VDV_RATIO_LIMIT", "ValidityFlags", "a8", "assess",
    "comfort_labels", "crest_factor", "daily_exposure", "daily_exposure_eu", "eu_assessment", "eu_axis_values",
    "eu_daily_a8", "equivalent_aw", "exponential_coefficient", "harmonic_aw", "harmonic_vdv", "infer_axis", "msdv",
    "mtvv", "parse_duration", "parse_task", "plan_axes", "posture_factors", "rms", "running_rms", "time_to_reach_a8",
    "time_to_reach_vdv", "to_si", "validity_flags", "validity_ratios", "vdv", "vdv_daily", "vdv_total", "vector_sum",
    "window_samples",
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
        from scipy import signal  # imported on use: see weighting._sosfilt_in_place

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


def equivalent_aw(aws: np.ndarray | Sequence[float], exposures_s: np.ndarray | Sequence[float],
                  reference_s: float | None = None) -> np.ndarray | float:
    """Energy-equivalent a_w of consecutive exposures: ``sqrt(sum_i a_i^2 T_i / T_ref)`` (m/s^2).

    ``aws`` [... x n] (m/s^2, the exposures along the last axis), ``exposures_s`` [n] (s);
    ``reference_s`` None: the total ``sum_i T_i`` (the a_w of the whole, e.g. a mission);
    8 h: the daily exposure A(8). Returns [...] (a float for one set of exposures).
    """
    aw = np.asarray(aws, dtype=float)
    t = np.asarray(exposures_s, dtype=float)
    if aw.shape[-1:] != t.shape or t.ndim != 1:
        raise ValueError(f"aws {aw.shape} and exposures_s {t.shape}: need [... x n] and [n]")
    ref = float(np.sum(t)) if reference_s is None else float(reference_s)
    # time fractions first: one exposure over the reference time gives back its a_w exactly
    return np.sqrt(np.sum(aw * aw * (t / ref), axis=-1))[()]


def daily_exposure(aws: Sequence[float], exposures_s: Sequence[float]) -> float:
    """A(8) of several exposures of a day: ``sqrt(sum a_i^2 T_i / 8 h)`` (m/s^2)."""
    aw = np.asarray(aws, dtype=float)
    t = np.asarray(exposures_s, dtype=float)
    if aw.shape != t.shape:
        raise ValueError(f"aws {aw.shape} and exposures_s {t.shape} differ in shape")
    return float(equivalent_aw(aw, t, EIGHT_HOURS_S))


def vdv_total(vdvs: np.ndarray | Sequence[float], axis: int | None = None) -> np.ndarray | float:
    """VDV of consecutive periods: ``(sum VDV_i^4)^(1/4)`` (m/s^1.75); ``axis``: the periods' axis
    of an array (None: all values are periods of one exposure, a float)."""
    v = np.asarray(vdvs, dtype=float)
    out = np.sum(v**4, axis=axis) ** 0.25
    return float(out) if np.ndim(out) == 0 else out


def vdv_daily(vdv_measured: np.ndarray | float, measured_s: float,
              exposure_s: np.ndarray | float) -> np.ndarray | float:
    """VDV of a day extrapolated from a representative measurement: ``VDV (T_exp/T_meas)^(1/4)``
    (elementwise on arrays; a float for scalars)."""
    out = np.asarray(vdv_measured, dtype=float) * (np.asarray(exposure_s, dtype=float) / measured_s) ** 0.25
    return float(out) if out.ndim == 0 else out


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


def validity_ratios(aw: float, mtvv_value: float, vdv_value: float, exposure_s: float) -> tuple[float, float]:
    """``(MTVV / aw, VDV / (aw T^(1/4)))``, the ISO 2631-1 6.3.3 ratios (nan where aw or T is 0)."""
    mr = mtvv_value / aw if aw > 0 else math.nan
    vr = vdv_value / (aw * exposure_s**0.25) if aw > 0 and exposure_s > 0 else math.nan
    return float(mr), float(vr)


def validity_flags(aw: float, crest: float, mtvv_value: float, vdv_value: float,
                   exposure_s: float) -> ValidityFlags:
    """Flags from the crest factor, ``MTVV/aw`` and ``VDV/(aw T^(1/4))`` (nan ratios give False)."""
    mr, vr = validity_ratios(aw, mtvv_value, vdv_value, exposure_s)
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


def harmonic_vdv(aw: np.ndarray | float, duration_s: float) -> np.ndarray | float:
    """VDV (m/s^1.75) over ``duration_s`` of a steady single-frequency vibration of weighted rms ``aw``.

    A sinusoid of rms ``a_w`` has mean fourth power ``3/2 a_w^4``, so ``VDV = (3/2 a_w^4 T)^(1/4)``
    over whole periods (and for T much longer than one). Only for one frequency: the fourth
    moment of several harmonics depends on their relative phases, not on a_w alone.
    """
    if not duration_s >= 0:
        raise ValueError(f"duration_s must be >= 0, got {duration_s!r}")
    return (np.asarray(aw, dtype=float) * (1.5 * duration_s) ** 0.25)[()]


# --- postures of a measurement: axis roles, weighting and k per channel ------------------------

#: ``--posture`` names -> (measuring position in :data:`POSTURES`, what is assessed).
#: Health (ISO 2631-1 7.2.3) is assessed on the dominant axis of ``k a_w``, comfort
#: (8.2.2) on the vector sum ``a_v``; ISO 2631-1 gives health guidance for seated people only.
ASSESSED_POSTURES: Mapping[str, tuple[str, str]] = MappingProxyType({
    "seated-health": ("seated_health", "health"),
    "seated-comfort": ("seated_seat", "comfort"),
    "standing": ("standing_floor", "comfort"),
    "recumbent": ("recumbent", "comfort"),
})
#: the posture assumed when none is given: a seated occupant's health, the usual purpose of
#: a seat measurement in a cabin (and the factors of the EU directive)
DEFAULT_POSTURE = "seated-health"
AXES = ("x", "y", "z")
#: axis -> (weighting, k) of the EU directive's A(8) and VDV (2002/44/EC Annex B: 1.4 awx,
#: 1.4 awy, awz for a seated or standing worker), the seated-health factors
EU_AXIS_FACTORS: Mapping[str, AxisFactor] = MappingProxyType({a: POSTURES["seated_health"][a] for a in AXES})

_TOKEN = re.compile(r"[a-z0-9]+")
_AXIS_TOKEN = re.compile(r"^(?:a|acc|accel|acceleration)?([xyz])$")


def infer_axis(channel: str) -> str | None:
    """The axis ``x``/``y``/``z`` a channel name stands for, or None.

    A name is split at non-alphanumerics; a token ``x``, ``ax``, ``acc_x``'s ``x``,
    ``accelz`` ... names the axis (``seat_z``, ``accel_x``, ``3L.x``, ``az``). No token
    or tokens naming two axes: None (map it with ``--axis COL=x``).
    """
    found = {m.group(1) for t in _TOKEN.findall(channel.lower()) if (m := _AXIS_TOKEN.match(t))}
    return found.pop() if len(found) == 1 else None


@dataclass(frozen=True)
class AxisSetting:
    """How one channel is rated: its axis (None: none known), weighting, k, and where they came from.

    ``source``: ``"posture"`` (the posture's factor of the axis), ``"option"`` (a
    ``--weighting``/``--k`` given for the channel or all channels) or ``"no axis"``
    (Wk, k = 1 for a channel of no known axis when the posture was assumed).
    """

    channel: str
    axis: str | None
    weighting: str
    k: float
    source: str


@dataclass(frozen=True)
class AxisPlan:
    """The posture and per-channel settings of a rating, and the notices the user must see."""

    posture: str
    assumed: bool
    assessment: str  # "health" | "comfort"
    settings: tuple[AxisSetting, ...]
    notices: tuple[str, ...]

    def setting(self, channel: str) -> AxisSetting:
        return next(s for s in self.settings if s.channel == channel)


def _factor_text(position: str) -> str:
    f = POSTURES[position]
    return ", ".join(f"{a} {f[a].weighting} k={f[a].k:g}" for a in AXES)


def plan_axes(channels: Sequence[str], posture: str | None = None, axes: Mapping[str, str] | None = None,
              weightings: Mapping[str | None, str] | None = None,
              ks: Mapping[str | None, float] | None = None) -> AxisPlan:
    """Weighting and k per channel from the posture and each channel's axis role.

    ``posture``: a key of :data:`ASSESSED_POSTURES` (None: :data:`DEFAULT_POSTURE`,
    said in a notice); ``axes``: channel -> axis overriding :func:`infer_axis`;
    ``weightings`` / ``ks``: per channel (key = channel) or for all (key None),
    overriding the posture's factor. A channel without axis and without an explicit
    weighting and k is an error under a given posture, Wk and k = 1 with a notice
    under the assumed one. Never silent: every assumption is a notice.
    """
    axes, weightings, ks = dict(axes or {}), dict(weightings or {}), dict(ks or {})
    notices: list[str] = []
    assumed = posture is None
    name = DEFAULT_POSTURE if assumed else posture
    if name not in ASSESSED_POSTURES:
        raise InputError(f"--posture {name!r}: unknown; known: {', '.join(ASSESSED_POSTURES)}")
    position, assessment = ASSESSED_POSTURES[name]
    factors = POSTURES[position]
    for col, ax in axes.items():
        if col not in channels:
            raise InputError(f"--axis {col}={ax}: column {col!r} is not rated; rated: {', '.join(channels)}")
        if ax not in AXES:
            raise InputError(f"--axis {col}={ax}: the axis must be one of {', '.join(AXES)}")
    for what, given in (("weighting", weightings), ("k", ks)):
        for col in given:
            if col is not None and col not in channels:
                raise InputError(f"--{what} {col}={given[col]}: column {col!r} is not rated; "
                                 f"rated: {', '.join(channels)}")
    settings = []
    for c in channels:
        axis = axes.get(c, infer_axis(c))
        w_opt = weightings.get(c, weightings.get(None))
        k_opt = ks.get(c, ks.get(None))
        if axis is not None:
            w = w_opt if w_opt is not None else factors[axis].weighting
            k = float(k_opt) if k_opt is not None else factors[axis].k
            source = "posture" if w_opt is None and k_opt is None else "option"
        elif w_opt is not None and k_opt is not None:
            w, k, source = w_opt, float(k_opt), "option"
        elif not assumed:
            raise InputError(f"column {c!r}: no axis in its name for --posture {name}; give --axis {c}=x|y|z "
                             f"(or --weighting {c}=W and --k {c}=K)")
        else:
            w = w_opt if w_opt is not None else "Wk"
            k = float(k_opt) if k_opt is not None else 1.0
            source = "no axis"
            notices.append(f"column {c!r}: no axis in its name: rated with {w}, k={k:g} "
                           f"(give --axis {c}=x|y|z to rate it as its axis)")
        settings.append(AxisSetting(c, axis, w, k, source))
    if assumed:
        mapped = ", ".join(f"{s.channel}->{s.axis}" for s in settings if s.axis is not None) or "none"
        notices.insert(0, f"no --posture given: assumed {name} ({_factor_text(position)}); axes from the column "
                          f"names: {mapped}. Give --posture seated-health|seated-comfort|standing|recumbent.")
    return AxisPlan(name, assumed, assessment, tuple(settings), tuple(notices))


# --- assessment of one measurement: vector sum, dominant axis, MSDV -----------------------------

@dataclass(frozen=True)
class AxisValues:
    """What the assessment needs of one rated channel (weighted, times k; SI units)."""

    channel: str
    axis: str | None
    weighting: str
    k: float
    aw: float
    vdv: float
    msdv: float | None = None  # Wf, k = 1 (m/s^1.5)


@dataclass(frozen=True)
class Assessment:
    """ISO 2631-1 assessment of a measurement with one channel per axis x, y, z.

    ``vector_sum``: ``a_v = sqrt(sum (k a_w)^2)`` over x, y, z (None unless all three are
    rated once); ``dominant_axis`` / ``dominant_aw``: the highest ``k a_w``; ``value``: what
    is assessed, ``a_v`` for comfort, the dominant ``k a_w`` for health; ``comfort``:
    Annex C labels of ``a_v`` (empty without it); ``msdv_z``: motion sickness dose of z (Wf) only.
    """

    posture: str
    kind: str
    axes: Mapping[str, str]  # axis -> channel
    vector_sum: float | None
    dominant_axis: str | None
    dominant_aw: float | None
    value: float | None
    comfort: tuple[str, ...]
    msdv_z: float | None
    notes: tuple[str, ...]


def _one_per_axis(values: Sequence[AxisValues]) -> tuple[dict[str, AxisValues], list[str]]:
    """Axis -> its channel where exactly one channel has the axis; notes for axes with several."""
    by: dict[str, list[AxisValues]] = {}
    for v in values:
        if v.axis is not None:
            by.setdefault(v.axis, []).append(v)
    notes = [f"axis {a}: {len(vs)} channels ({', '.join(v.channel for v in vs)}): left out of the values over "
             f"axes; rate one channel per axis (--columns)" for a, vs in by.items() if len(vs) > 1]
    return {a: vs[0] for a, vs in by.items() if len(vs) == 1}, notes


def assess(plan: AxisPlan, values: Sequence[AxisValues]) -> Assessment:
    """Vector sum, dominant axis and MSDV (z) of the rated channels under ``plan``'s posture."""
    one, notes = _one_per_axis(values)
    missing = [a for a in AXES if a not in one]
    av = float(vector_sum(one["x"].aw, one["y"].aw, one["z"].aw)) if not missing else None
    if missing:
        notes.append(f"no single channel for axis {', '.join(missing)}: no vector sum a_v")
    dom = max(one.values(), key=lambda v: v.aw) if one else None
    value = av if plan.assessment == "comfort" else (dom.aw if dom is not None else None)
    return Assessment(plan.posture, plan.assessment, MappingProxyType({a: v.channel for a, v in one.items()}),
                      av, dom.axis if dom else None, dom.aw if dom else None, value,
                      comfort_labels(av) if av is not None else (),  # Annex C judges the vector sum
                      one["z"].msdv if "z" in one else None, tuple(notes))


# --- daily exposure against EU 2002/44/EC ------------------------------------------------------

_DURATION = re.compile(r"^(?:(\d+(?:\.\d*)?)h)?(?:(\d+(?:\.\d*)?)m(?:in)?)?(?:(\d+(?:\.\d*)?)s)?$")


def parse_duration(text: str, what: str = "--exposure") -> float:
    """Seconds of ``"2h30m"``, ``"4h"``, ``"45m"``, ``"90s"``, ``"1.5h"``, ``"1h15m30s"`` (units required)."""
    t = str(text).strip().lower().replace(" ", "")
    m = _DURATION.match(t)
    if not t or m is None or not any(m.groups()):
        raise InputError(f"{what} {text!r}: not a duration; write e.g. 2h30m, 4h, 45m or 90s")
    h, mi, s = (float(g) if g else 0.0 for g in m.groups())
    seconds = 3600.0 * h + 60.0 * mi + s
    if not (math.isfinite(seconds) and 0.0 < seconds <= 24 * 3600.0):
        raise InputError(f"{what} {text!r}: a daily exposure must be more than 0 and at most 24 h")
    return seconds


@dataclass(frozen=True)
class Task:
    """One exposure of the day: ``duration_s`` of the measured vibration, named ``label``."""

    label: str
    duration_s: float


def parse_task(spec: str, index: int) -> Task:
    """``[LABEL=]DURATION`` of one ``--exposure`` (label default ``task N``, 1-based)."""
    label, sep, dur = str(spec).rpartition("=")
    return Task(label.strip() if sep and label.strip() else f"task {index + 1}", parse_duration(dur))


def time_to_reach_a8(aw: float, value: float) -> float:
    """Daily time (s) at which ``A(8) = aw sqrt(T / 8 h)`` reaches ``value``: ``8 h (value / aw)^2`` (inf at aw 0)."""
    return EIGHT_HOURS_S * (value / aw) ** 2 if aw > 0 else math.inf


def time_to_reach_vdv(vdv_value: float, measured_s: float, value: float) -> float:
    """Daily time (s) at which ``VDV (T / T_meas)^(1/4)`` reaches ``value``: ``T_meas (value / VDV)^4``."""
    return measured_s * (value / vdv_value) ** 4 if vdv_value > 0 else math.inf


@dataclass(frozen=True)
class DailyExposure:
    """Daily exposure of a day of ``tasks`` at the measured vibration, EU 2002/44/EC.

    ``a8_by_axis``: ``A_j(8) = sqrt(sum_i (k_j a_wj)^2 T_i / 8 h)`` with the directive's
    k (1.4, 1.4, 1); ``a8``: the highest, on ``a8_axis``. ``vdv_by_axis``: ``(sum_i
    VDV_j,i^4)^(1/4)`` with ``VDV_j,i = k_j VDV_j (T_i / T_meas)^(1/4)``; ``vdv``: the highest.
    ``time_to_*_s``: the daily time at this vibration (dominant axis) at which A(8) / VDV
    reach the action / limit value. ``eu``: the verdicts (strictly above, as "exceeds").
    """

    tasks: tuple[Task, ...]
    total_s: float
    measured_s: float
    a8_by_axis: Mapping[str, float]
    a8: float
    a8_axis: str
    vdv_by_axis: Mapping[str, float]
    vdv: float
    vdv_axis: str
    eu: EUAssessment
    time_to_action_a8_s: float
    time_to_limit_a8_s: float
    time_to_action_vdv_s: float
    time_to_limit_vdv_s: float


def daily_exposure_eu(aw_by_axis: Mapping[str, float], vdv_by_axis: Mapping[str, float], measured_s: float,
                      tasks: Sequence[Task]) -> DailyExposure:
    """A(8), daily VDV and the EU verdicts of ``tasks`` at the measured vibration.

    ``aw_by_axis`` / ``vdv_by_axis``: axis -> a_w (m/s^2) and VDV (m/s^1.75) of the
    measurement *with the directive's factors* (:data:`EU_AXIS_FACTORS`, Wd/Wd/Wk,
    k 1.4/1.4/1) over ``measured_s`` seconds.
    """
    if not tasks:
        raise ValueError("need at least one task")
    if not measured_s > 0:
        raise ValueError(f"measured_s must be > 0, got {measured_s!r}")
    t = [task.duration_s for task in tasks]
    a8s = {a: daily_exposure([aw] * len(t), t) for a, aw in aw_by_axis.items()}
    vdvs = {a: vdv_total([vdv_daily(v, measured_s, ti) for ti in t]) for a, v in vdv_by_axis.items()}
    a8_axis = max(a8s, key=a8s.__getitem__)
    vdv_axis = max(vdvs, key=vdvs.__getitem__)
    aw_dom, vdv_dom = aw_by_axis[a8_axis], vdv_by_axis[vdv_axis]
    return DailyExposure(
        tuple(tasks), float(sum(t)), float(measured_s), MappingProxyType(a8s), a8s[a8_axis], a8_axis,
        MappingProxyType(vdvs), vdvs[vdv_axis], vdv_axis, eu_assessment(a8s[a8_axis], vdvs[vdv_axis]),
        time_to_reach_a8(aw_dom, EU_ACTION_A8), time_to_reach_a8(aw_dom, EU_LIMIT_A8),
        time_to_reach_vdv(vdv_dom, measured_s, EU_ACTION_VDV), time_to_reach_vdv(vdv_dom, measured_s, EU_LIMIT_VDV))


def eu_axis_values(values: Sequence[AxisValues]) -> tuple[dict[str, float], dict[str, float], tuple[str, ...]]:
    """Axis -> (a_w, VDV) with the directive's weighting and k, from channels rated otherwise.

    A channel weighted as the directive wants (Wd for x, y; Wk for z) but with another
    k is rescaled (``a_w / k * k_EU``: k only scales); a channel of another weighting, or an
    axis with several channels, gives no EU value (named in the notes).
    """
    one, notes = _one_per_axis(values)
    aw, vd = {}, {}
    for a, v in sorted(one.items()):
        want = EU_AXIS_FACTORS[a]
        if v.weighting != want.weighting:
            notes.append(f"axis {a} ({v.channel}) weighted {v.weighting}, the EU directive needs {want.weighting}: "
                         f"left out of A(8) and VDV")
            continue
        aw[a] = v.aw / v.k * want.k
        vd[a] = v.vdv / v.k * want.k
    return aw, vd, tuple(notes)
