"""Synthetic flight-test data: strut elongations (and floor accelerations) for a flight profile.

The profile (``config/vehicle/synthetic_flight.yaml``) is a sequence of
segments -- hover, transition, cruise -- each with a start and end value of

- the Nb/rev hub-load amplitude as a fraction of the paper's Table 5
  maximum (transition through translational lift and high-speed cruise are
  the high-vibration conditions of a helicopter; hover is low),
- the rotor speed as a fraction of nominal (within +-2 %),
- the airspeed (m/s) the segment flies at,

joined by smooth (cosine) ramps inside each segment, plus a slow rotor-speed
wander (governor), optional 2Nb/rev loads following the same envelope, and
white sensor noise. The hub loads go through the demo helicopter ROM
(nominal plant, no occupants) by quasi-steady harmonic synthesis
(:func:`hems_vibration.vehicle.sources.harmonic_response_series`), at the
profile's gross weight (default the model's take-off weight; another weight
takes the demo family's ROM there, :mod:`hems_vibration.vehicle.demo_family`).

The strut bag carries the flight condition next to the struts, as channels a
scheduled replay follows (:mod:`hems_vibration.graph_core.schedule`):
``rotor.speed`` (rad/s), ``flight.airspeed`` (m/s), ``flight.gross_weight`` (kg).

Everything here is synthetic and labelled so: the numbers illustrate the
pipeline, they are not flight-test results.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import yamlio
from hems_vibration.bagio import DEFAULT_EPOCH_NS
from hems_vibration.errors import InputError
from hems_vibration.signal_block import Block, split_record
from hems_vibration.vehicle.flight_test import ROTOR_SPEED, TOPICS
from hems_vibration.vehicle.sources import harmonic_response_series, rotor_phase, table5_hub_loads

#: flight-condition channels of the strut bag (names of :mod:`hems_vibration.graph_core.schedule`)
AIRSPEED = "flight.airspeed"          # m/s
GROSS_WEIGHT = "flight.gross_weight"  # kg

__all__ = [
    "Segment",
    "FlightProfile",
    "SyntheticFlight",
    "default_profile_path",
    "load_profile",
    "profile_series",
    "synthesize",
    "flight_blocks",
    "write_flight_bags",
]


@dataclass(frozen=True)
class Segment:
    """Flight segment: amplitude (fraction of Table 5) and rotor speed ratio, start -> end."""

    name: str
    duration_s: float
    amplitude: tuple[float, float]
    speed_ratio: tuple[float, float]
    description: str = ""
    airspeed_m_s: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class FlightProfile:
    """A flight profile and its sensor model.

    speed_wander: amplitude (fraction) and period (s) of a sinusoidal rotor-speed
    wander on top of the segments; two_nb: also 2Nb/rev loads (a quarter of the
    Nb/rev amplitudes, same envelope); noise: white sensor noise rms of strut
    elongations (m) and floor accelerations (m/s^2); seed: noise seed;
    gross_weight_kg: the aircraft's weight over the flight (None: the model's
    take-off weight; a flight of minutes burns a few kg, so it is one value).
    """

    segments: tuple[Segment, ...]
    speed_wander: tuple[float, float] = (0.003, 7.0)
    two_nb: bool = True
    elongation_noise_m: float = 1.0e-6
    accel_noise_m_s2: float = 0.02
    seed: int = 2020
    name: str = "synthetic"
    gross_weight_kg: float | None = None

    @property
    def duration_s(self) -> float:
        return float(sum(s.duration_s for s in self.segments))


def default_profile_path() -> Path:
    from hems_vibration.vehicle.demo_helicopter import default_config_path

    return default_config_path().with_name("synthetic_flight.yaml")


def _num(d: Mapping, key: str, src: str, where: str, default: Any = ..., lo: float | None = None,
         hi: float | None = None) -> float:
    if key not in d:
        if default is ...:
            raise InputError(f"{src}: missing field {where}.{key}")
        return default
    try:
        x = float(d[key])
    except (TypeError, ValueError):
        raise InputError(f"{src}: field {where}.{key} must be a number, got {d[key]!r}") from None
    if not math.isfinite(x) or (lo is not None and x < lo) or (hi is not None and x > hi):
        raise InputError(f"{src}: field {where}.{key} = {x} is outside [{lo}, {hi}]")
    return x


def _pair(d: Mapping, key: str, src: str, where: str, lo: float, hi: float) -> tuple[float, float]:
    v = d.get(key)
    if isinstance(v, (int, float)):
        v = [v, v]
    if not (isinstance(v, list) and len(v) == 2):
        raise InputError(f"{src}: field {where}.{key} must be [start, end], got {v!r}")
    out = []
    for k, x in enumerate(v):
        try:
            x = float(x)
        except (TypeError, ValueError):
            raise InputError(f"{src}: field {where}.{key}[{k}] must be a number, got {x!r}") from None
        if not (lo <= x <= hi):
            raise InputError(f"{src}: field {where}.{key}[{k}] = {x} is outside [{lo}, {hi}]")
        out.append(x)
    return out[0], out[1]


def load_profile(path: str | Path | None = None) -> FlightProfile:
    """Flight profile from YAML (default ``config/vehicle/synthetic_flight.yaml``)."""
    p = Path(path) if path is not None else default_profile_path()
    src = str(p)
    d = yamlio.load_mapping(p, "flight profile")
    if not isinstance(d.get("segments"), list) or not d["segments"]:
        raise InputError(f"{src}: expected a mapping with a non-empty list 'segments'")
    segs = []
    for i, s in enumerate(d["segments"]):
        w = f"segments[{i}]"
        if not isinstance(s, dict):
            raise InputError(f"{src}: {w} must be a mapping")
        segs.append(Segment(str(s.get("name", f"segment{i}")), _num(s, "duration_s", src, w, lo=1e-3),
                            _pair(s, "amplitude", src, w, 0.0, 10.0),
                            _pair(s, "speed_ratio", src, w, 0.98, 1.02), str(s.get("description", "")),
                            _pair(s, "airspeed_m_s", src, w, 0.0, 200.0) if "airspeed_m_s" in s else (0.0, 0.0)))
    wander = d.get("speed_wander", {}) or {}
    noise = d.get("noise", {}) or {}
    prof = FlightProfile(
        tuple(segs),
        (_num(wander, "amplitude", src, "speed_wander", 0.0, 0.0, 0.02),
         _num(wander, "period_s", src, "speed_wander", 7.0, 0.1)),
        bool(d.get("two_nb", True)),
        _num(noise, "elongation_m", src, "noise", 0.0, 0.0),
        _num(noise, "accel_m_s2", src, "noise", 0.0, 0.0),
        int(d.get("seed", 2020)), str(d.get("name", p.stem)),
        _num(d, "gross_weight_kg", src, "profile", None, 100.0) if d.get("gross_weight_kg") is not None else None)
    return prof


def _smooth(a: float, b: float, x: np.ndarray) -> np.ndarray:
    return a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


def airspeed_series(profile: FlightProfile, t: np.ndarray) -> np.ndarray:
    """Airspeed (m/s) at times ``t`` (s): each segment's start -> end value by the cosine ramp."""
    t = np.asarray(t, dtype=float)
    v = np.empty_like(t)
    t0 = 0.0
    for k, s in enumerate(profile.segments):
        m = (t >= t0) & ((t < t0 + s.duration_s) | (k == len(profile.segments) - 1))
        v[m] = _smooth(*s.airspeed_m_s, (t[m] - t0) / s.duration_s)
        t0 += s.duration_s
    return v


def profile_series(profile: FlightProfile, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Amplitude fraction, rotor speed ratio and segment index at times ``t`` (s), each ``(samples,)``.

    The rotor speed stays within +-2 % of nominal (segments and wander together).
    """
    t = np.asarray(t, dtype=float)
    amp = np.empty_like(t)
    spd = np.empty_like(t)
    seg = np.empty(t.shape, dtype=int)
    t0 = 0.0
    for k, s in enumerate(profile.segments):
        last = k == len(profile.segments) - 1
        m = (t >= t0) & ((t < t0 + s.duration_s) | last)
        x = (t[m] - t0) / s.duration_s
        amp[m] = _smooth(*s.amplitude, x)
        spd[m] = _smooth(*s.speed_ratio, x)
        seg[m] = k
        t0 += s.duration_s
    a_w, p_w = profile.speed_wander
    if a_w:
        spd = spd + a_w * np.sin(2 * np.pi * t / p_w)
    if np.any(np.abs(spd - 1.0) > 0.02 + 1e-12):
        raise InputError(f"flight profile {profile.name!r}: rotor speed leaves +-2 % of nominal "
                         f"({spd.min():.4f} .. {spd.max():.4f}); reduce speed_ratio or speed_wander")
    return amp, spd, seg


@dataclass(frozen=True, eq=False)
class SyntheticFlight:
    """Sampled synthetic flight: struts ``[samples x 4]`` (m), rotor speed (rad/s), floor acc (m/s^2);
    airspeed_m_s ``(samples,)``, gross_weight_kg (one value: the flight's)."""

    sample_rate_hz: float
    strut_channels: tuple[str, ...]
    struts_m: np.ndarray
    rotor_speed_rad_s: np.ndarray
    accel_channels: tuple[str, ...]
    accel_m_s2: np.ndarray
    amplitude: np.ndarray
    speed_ratio: np.ndarray
    segment: np.ndarray
    hub_loads_n: np.ndarray
    profile: FlightProfile
    meta: Mapping[str, Any] = field(default_factory=dict)
    airspeed_m_s: np.ndarray | None = None
    gross_weight_kg: float | None = None


def synthesize(profile: FlightProfile | None = None, sample_rate_hz: float = 1000.0,
               duration_s: float | None = None, config_path: str | Path | None = None,
               accel_points: Sequence[str] | None = None, accel_axes: str = "z",
               family_path: str | Path | None = None) -> SyntheticFlight:
    """Sample the profile through the demo helicopter ROM.

    accel_points: attachment points whose floor accelerations to produce
    (default all), ``accel_axes`` the axes (``"z"``, ``"xyz"``). A profile
    ``gross_weight_kg`` other than the model's take-off weight takes the ROM of
    the demo family (``family_path``, default ``config/vehicle/demo_family.yaml``)
    at that weight, and Table 5 loads in % of that weight.
    """
    from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter

    prof = profile or load_profile()
    heli = load_demo_helicopter(config_path)
    dur = prof.duration_s if duration_s is None else float(duration_s)
    n = int(round(dur * sample_rate_hz))
    if n < 2:
        raise InputError(f"synthetic flight: {dur} s at {sample_rate_hz} Hz gives fewer than 2 samples")
    t = np.arange(n) / sample_rate_hz
    amp, spd, seg = profile_series(prof, t)
    gw = heli.tow_kg if prof.gross_weight_kg is None else float(prof.gross_weight_kg)
    rom = heli.rom
    if gw != heli.tow_kg:   # the airframe at the flight's weight (fuel burned): the family's ROM
        from hems_vibration.vehicle.demo_family import load_demo_family

        rom = load_demo_family(family_path).rom.model_at({"gross_weight_kg": gw})
    loads = table5_hub_loads(gw, heli.nb_rev_hz, two_nb=prof.two_nb, gravity_m_s2=heli.gravity_m_s2)
    struts = tuple(f"{s.name}:elongation" for s in heli.struts)
    pts = [p.label for p in heli.points] if accel_points is None else list(accel_points)
    acc = tuple(f"{p}.{a}:acc" for p in pts for a in accel_axes)
    outs = list(struts) + list(acc)
    y = harmonic_response_series(rom, loads, outs, sample_rate_hz, n, speed_ratio=spd, amplitude_scale=amp)
    rng = np.random.default_rng(prof.seed)
    ys = y[:, :len(struts)] + prof.elongation_noise_m * rng.standard_normal((n, len(struts)))
    ya = y[:, len(struts):] + prof.accel_noise_m_s2 * rng.standard_normal((n, len(acc)))
    omega = 2 * np.pi * heli.rotor_speed_rpm / 60.0 * spd
    hub = loads.sample(sample_rate_hz, n, speed_ratio=spd, amplitude_scale=amp)
    meta = {"vehicle": rom.name, "config": heli.config_path, "nb_rev_hz": heli.nb_rev_hz,
            "tow_kg": heli.tow_kg, "gross_weight_kg": gw,
            "phase0_rad": float(rotor_phase(t[:1], heli.nb_rev_hz, spd[:1])[0])}
    return SyntheticFlight(float(sample_rate_hz), struts, ys, omega, acc, ya, amp, spd, seg, hub, prof, meta,
                           airspeed_series(prof, t), gw)


def flight_blocks(flight: SyntheticFlight, what: str = "elongation", block_s: float = 0.1,
                  stream_start_ns: int = DEFAULT_EPOCH_NS, include_rotor_speed: bool = True,
                  frame_id: str = "base_link") -> list[Block]:
    """SignalBlocks of the strut elongations (+ ``rotor.speed``, ``flight.airspeed``,
    ``flight.gross_weight`` with ``include_rotor_speed``: the flight condition) or of the floor
    accelerations.

    stream_start_ns: data time of sample 0 (ns since the Unix epoch); a synthetic flight
    has no time of its own, so by default the documented epoch
    :data:`~hems_vibration.bagio.DEFAULT_EPOCH_NS` (2020-01-01T00:00:00Z).
    """
    nb = max(1, int(round(block_s * flight.sample_rate_hz)))
    if what == "elongation":
        data, chans, units = flight.struts_m, list(flight.strut_channels), ["m"] * len(flight.strut_channels)
        if include_rotor_speed:
            data = np.column_stack([data, flight.rotor_speed_rad_s])
            chans.append(ROTOR_SPEED)
            units.append("rad/s")
            if flight.airspeed_m_s is not None and flight.gross_weight_kg is not None:
                data = np.column_stack([data, flight.airspeed_m_s,
                                        np.full(data.shape[0], float(flight.gross_weight_kg))])
                chans += [AIRSPEED, GROSS_WEIGHT]
                units += ["m/s", "kg"]
    elif what == "accel":
        data, chans, units = flight.accel_m_s2, list(flight.accel_channels), ["m/s^2"] * len(flight.accel_channels)
    else:
        raise InputError(f"what must be 'elongation' or 'accel', got {what!r}")
    return split_record(data, chans, units, flight.sample_rate_hz, nb, stream_start_ns=stream_start_ns,
                        frame_id=frame_id)


def write_flight_bags(flight: SyntheticFlight, strut_bag: str | Path | None, accel_bag: str | Path | None = None,
                      block_s: float = 0.1, stream_start_ns: int = DEFAULT_EPOCH_NS,
                      storage: str = "mcap") -> dict[str, int]:
    """Write the strut bag (topic ``/hems/strut_elongation``) and/or the floor-acceleration bag."""
    from hems_vibration import bagio

    out = {}
    if strut_bag is not None:
        out[str(strut_bag)] = bagio.write_blocks(strut_bag, TOPICS["elongation"],
                                                 flight_blocks(flight, "elongation", block_s, stream_start_ns),
                                                 storage=storage)
    if accel_bag is not None:
        out[str(accel_bag)] = bagio.write_blocks(accel_bag, TOPICS["accel"],
                                                 flight_blocks(flight, "accel", block_s, stream_start_ns),
                                                 storage=storage)
    return out
