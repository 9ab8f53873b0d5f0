"""Mission profiles: a sequence of flight conditions with durations, and the layouts ranked on its exposure.

A study's ``missions`` section (docs/layouts.md, "Missions") lists missions;
each is a sequence of *segments*, a flight condition held for a duration:

- ``{id, airspeed_m_s, rotor_speed_rpm, gross_weight_kg, duration}``: a point of
  the vehicle family (``vehicle.family``): the ROM interpolated at the gross
  weight, Nb/rev hub loads from the airspeed schedule (a fraction of Table 5
  in % of that weight) at Nb x rpm / 60;
- ``{id, on_ground: true, hub_load_fraction, rotor_speed_rpm, gross_weight_kg,
  duration}``: start-up and shut-down, rotor turning on the ground at flat
  pitch: the same ROM, hub loads a given fraction of Table 5 (no airspeed);
- ``{condition: <id of a study condition>, duration}``: a condition of the
  study's ``conditions`` section.

Every segment is a study condition, so it is ranked on its own as every
condition is. The mission combines them by exposure, per rating column (m/s^2):

- energy-equivalent ``a_w,eq = sqrt(sum_i a_w,i^2 T_i / sum_i T_i)``
  (:func:`hems_vibration.iso2631.equivalent_aw`);
- VI over the mission ``y_eq^T W y_eq`` of the subjects' ``a_w,eq``, as the VI of a
  condition is formed from its a_w (:func:`hems_vibration.layouts.cost.vibration_index`);
- VDV over the mission ``(sum_i VDV_i^4)^(1/4)``, ``VDV_i`` the steady VDV of
  condition i (one Nb/rev period) scaled to ``T_i`` as ISO 2631-1 does,
  ``(VDV_rec^4 T_i / T_rec)^(1/4)`` (people only);
- for the shift's workers (default the pilots and the crew), over ``N``
  missions a day: ``A(8) = a_w,eq sqrt(N T / 8 h)`` and ``VDV (N)^(1/4)`` of the
  mission's, with the EU directive's factor of the cabin axis, judged against the
  action and limit values when reported (no exposure verdict for what is not a person).

Phase robustness over a mission pairs the s-th sampled phase set of every
condition (they are drawn independently per condition, so the pairs are a
sample of the joint phases); a layout is feasible on a mission when it is
feasible in every one of its conditions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.layouts._yaml import Where
from hems_vibration.layouts.evaluate import Excitation, RatingColumn
from hems_vibration.statespace import StateSpace

if TYPE_CHECKING:
    from hems_vibration.vehicle.demo_family import DemoFamily
    from hems_vibration.vehicle.sources import HubLoads

__all__ = [
    "FlightPoint",
    "Segment",
    "Mission",
    "MissionResult",
    "DEFAULT_SHIFT_ROLES",
    "parse_missions",
    "exposure_arrays",
    "segment_vdv",
    "condition_shares",
]

#: roles whose daily exposure over a shift is assessed (they fly every mission of the shift)
DEFAULT_SHIFT_ROLES = ("pilot", "crew")
_FLIGHT_FIELDS = ("id", "label", "airspeed_m_s", "rotor_speed_rpm", "gross_weight_kg", "duration", "on_ground",
                  "hub_load_fraction")
_REF_FIELDS = ("condition", "duration")


@dataclass(frozen=True, eq=False)
class FlightPoint:
    """A mission segment's point of the vehicle family.

    airspeed_m_s (0 on the ground), rotor_speed_rpm, gross_weight_kg; load_fraction:
    Nb/rev hub loads / Table 5 at that weight; nb_rev_hz; model: the ROM at the weight
    (the condition's vehicle in every plant, whose own elements stay attached).
    """

    condition_id: str
    label: str
    airspeed_m_s: float
    rotor_speed_rpm: float
    gross_weight_kg: float
    load_fraction: float
    nb_rev_hz: float
    on_ground: bool
    model: StateSpace

    def as_dict(self) -> dict[str, Any]:
        return {"airspeed_m_s": self.airspeed_m_s, "rotor_speed_rpm": self.rotor_speed_rpm,
                "gross_weight_kg": self.gross_weight_kg, "hub_load_fraction": self.load_fraction,
                "nb_rev_hz": self.nb_rev_hz, "on_ground": self.on_ground}


@dataclass(frozen=True)
class Segment:
    """One condition of a mission held for ``duration_s`` (s)."""

    condition_id: str
    duration_s: float


@dataclass(frozen=True)
class Mission:
    """A mission: its segments in order; a shift is ``missions_per_shift`` of it a day,
    flown by the subjects of ``shift_roles``."""

    mission_id: str
    label: str
    segments: tuple[Segment, ...]
    missions_per_shift: int
    shift_roles: tuple[str, ...]

    @property
    def durations_s(self) -> np.ndarray:
        """[n_segments] s."""
        return np.array([s.duration_s for s in self.segments], dtype=float)

    @property
    def duration_s(self) -> float:
        return float(np.sum(self.durations_s))

    @property
    def shift_s(self) -> float:
        return self.missions_per_shift * self.duration_s

    @property
    def condition_ids(self) -> tuple[str, ...]:
        return tuple(s.condition_id for s in self.segments)


@dataclass(frozen=True, eq=False)
class MissionResult:
    """A mission's exposure per plant and layout; rankings keyed (plant, cost).

    ``conditions`` [n_seg] study condition index of each segment; ``aw_eq``
    [P x n_case x L x n_cols] (m/s^2); ``feasible`` [P x n_case x L]; ``pareto`` [P x L];
    ``vdv`` [P x L x n_cols] over one mission (m/s^1.75, NaN where not a person);
    ``shift_a8`` / ``shift_vdv`` [P x L x n_cols] of a shift (NaN outside the shift's
    workers); ``segment_vi`` (plant, cost) -> [n_seg x L] VI of each segment's condition
    (m^2/s^4, nominal phases); ``notes``: what was left out and why.
    """

    mission: Mission
    conditions: tuple[int, ...]
    aw_eq: np.ndarray
    feasible: np.ndarray
    pareto: np.ndarray
    vdv: np.ndarray
    shift_a8: np.ndarray
    shift_vdv: np.ndarray
    rankings: Mapping[tuple[str, str], Any]
    segment_vi: Mapping[tuple[str, str], np.ndarray]
    notes: tuple[str, ...] = ()

    def ranking(self, plant_id: str, cost_id: str) -> Any:
        return self.rankings[(plant_id, cost_id)]


def condition_shares(segment_vi: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Each segment's share of a layout's mission exposure, ``T_i VI_i / sum_j T_j VI_j``
    ([n_seg x L] -> [n_seg x L], columns sum to 1). For a diagonal cost matrix the mission
    VI is ``sum_i (T_i / T) VI_i``, so this is exactly the segment's share of it."""
    e = np.asarray(segment_vi, dtype=float) * np.asarray(durations_s, dtype=float)[:, None]
    tot = e.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tot > 0, e / np.where(tot > 0, tot, 1.0), np.nan)


def segment_vdv(aw: np.ndarray, nb_rev_hz: float, duration_s: float) -> np.ndarray:
    """VDV (m/s^1.75) of a steady Nb/rev condition of a_w ``aw`` held for ``duration_s``.

    The steady response's VDV over one period ``T_rec = 1 / f`` (a sinusoid,
    :func:`~hems_vibration.iso2631.harmonic_vdv`), scaled to the duration as
    ISO 2631-1 scales a representative record: ``(VDV_rec^4 T / T_rec)^(1/4)``.
    """
    t_rec = 1.0 / nb_rev_hz
    return np.asarray(iso2631.vdv_daily(iso2631.harmonic_vdv(aw, t_rec), t_rec, duration_s))


# ---------------------------------------------------------------------------- parsing
def _duration(w: Where, value: Any) -> float:
    """Seconds from a number (s) or a duration text (``20m``, ``1h30m``, ``90s``); > 0."""
    if isinstance(value, str):
        try:
            return iso2631.parse_duration(value, what=str(w))
        except InputError:
            raise w.error(f"not a duration: {value!r}; write e.g. 20m, 1h30m, 90s or a number of seconds > 0") \
                from None
    return w.number(value, positive=True)


def _family_call(w: Where, fn: Any, *args: Any) -> Any:
    """A family range check, its error re-addressed to the field that holds the value."""
    try:
        return fn(*args)
    except InputError as exc:
        raise w.error(str(exc)) from None


def _flight_point(sw: Where, m: Mapping[str, Any], family: DemoFamily, cid: str) -> tuple[FlightPoint, HubLoads]:
    """The segment's flight point and its Nb/rev hub loads (every value range-checked by the family)."""
    from hems_vibration.vehicle.sources import table5_hub_loads

    ground = (sw / "on_ground").boolean(m["on_ground"]) if "on_ground" in m else False
    if ground:
        if "airspeed_m_s" in m:
            raise (sw / "airspeed_m_s").error("a segment on the ground has no airspeed (on_ground: true)")
        frac = (sw / "hub_load_fraction").number(sw.required(m, "hub_load_fraction"), minimum=0.0)
        if frac > 1.0:
            raise (sw / "hub_load_fraction").error(f"must be <= 1 (Table 5 is the maximum), got {frac!r}")
        v = 0.0
    else:
        if "hub_load_fraction" in m:
            raise (sw / "hub_load_fraction").error(
                "only for a segment on the ground (on_ground: true); in flight the airspeed schedule gives it")
        v = (sw / "airspeed_m_s").number(sw.required(m, "airspeed_m_s"))
        frac = float(_family_call(sw / "airspeed_m_s", family.hub_load_fraction, v))
    rpm = (sw / "rotor_speed_rpm").number(sw.required(m, "rotor_speed_rpm"))
    f = float(_family_call(sw / "rotor_speed_rpm", family.nb_rev_hz, rpm))
    gw = (sw / "gross_weight_kg").number(sw.required(m, "gross_weight_kg"))
    model = _family_call(sw / "gross_weight_kg", family.rom.model_at, {"gross_weight_kg": gw},
                         f"{family.rom.name}@{cid}")
    label = (sw / "label").string(m["label"]) if "label" in m else cid
    return FlightPoint(cid, label, v, rpm, gw, frac, f, ground, model), table5_hub_loads(
        gw, f, gravity_m_s2=family.gravity_m_s2).scaled(frac)


def parse_missions(
    data: Any,
    w: Where,
    conditions: Sequence[Excitation],
    family: DemoFamily | None,
    roles: Sequence[str],
) -> tuple[tuple[Mission, ...], tuple[Excitation, ...], dict[str, FlightPoint]]:
    """The ``missions`` section -> missions, the new conditions their flight segments
    define (in order of appearance) and those conditions' flight points.

    ``conditions``: the study's own conditions (segments may name them); ``family``:
    the vehicle family flight segments need; ``roles``: the cabin's subject roles.
    """
    known = {c.condition_id: c for c in conditions}
    new: list[Excitation] = []
    points: dict[str, FlightPoint] = {}
    missions = []
    for i, item in enumerate(w.sequence(data)):
        mw = w / i
        mm = mw.mapping(item, ("id", "label", "segments", "shift"))
        mid = (mw / "id").name(mw.required(mm, "id"))
        segs = []
        for j, sitem in enumerate((mw / "segments").sequence(mw.required(mm, "segments"))):
            sw = mw / "segments" / j
            if isinstance(sitem, Mapping) and "condition" in sitem:
                sm = sw.mapping(sitem, _REF_FIELDS)
                cid = (sw / "condition").name(sm["condition"])
                if cid not in known:
                    raise (sw / "condition").error(f"unknown condition {cid!r} (conditions: {', '.join(known)})")
                if known[cid].freqs_hz.size != 1:
                    raise (sw / "condition").error(
                        f"condition {cid!r} has {known[cid].freqs_hz.size} harmonics; a mission needs one "
                        "(its VDV: the fourth moment of several harmonics depends on their relative phases)")
            else:
                sm = sw.mapping(sitem, _FLIGHT_FIELDS)
                cid = (sw / "id").name(sw.required(sm, "id"))
                if cid in known:
                    raise (sw / "id").error(f"condition id {cid!r} is already used; to fly a condition again "
                                            f"write {{condition: {cid}, duration: ...}}")
                if family is None:
                    raise sw.error("a flight-condition segment needs the vehicle family ('vehicle.family'), "
                                   "or name a study condition with 'condition'")
                fp, loads = _flight_point(sw, sm, family, cid)
                exc = Excitation(cid, loads.frequencies_hz, loads.channels, loads.phasors)
                known[cid] = exc
                new.append(exc)
                points[cid] = fp
            segs.append(Segment(cid, _duration(sw / "duration", sw.required(sm, "duration"))))
        if not segs:
            raise (mw / "segments").error("needs at least one segment")
        shw = mw / "shift"
        sh = shw.mapping(mm.get("shift", {}), ("missions", "roles"))
        n = (shw / "missions").integer(sh.get("missions", 1), minimum=1)
        if "roles" in sh:
            shift_roles = (shw / "roles").names(sh["roles"])
            for r in shift_roles:
                if r not in roles:
                    raise (shw / "roles").error(f"no subject has role {r!r} (roles: {', '.join(dict.fromkeys(roles))})")
                if r == "equipment":
                    raise (shw / "roles").error("'equipment' is not a person: no daily exposure")
        else:
            shift_roles = tuple(r for r in DEFAULT_SHIFT_ROLES if r in roles)
        if n * sum(s.duration_s for s in segs) > 24 * 3600.0:
            raise (shw / "missions").error(f"{n} missions of {sum(s.duration_s for s in segs) / 60:g} min are "
                                           "more than a day")
        label = (mw / "label").string(mm["label"]) if "label" in mm else mid
        missions.append(Mission(mid, label, tuple(segs), n, tuple(shift_roles)))
    ids = [m.mission_id for m in missions]
    if len(set(ids)) != len(ids):
        raise w.error(f"duplicate mission ids in {ids}")
    return tuple(missions), tuple(new), points


# ---------------------------------------------------------------------------- exposure
def exposure_arrays(mission: Mission, aw: np.ndarray, columns: Sequence[RatingColumn],
                    freqs_hz: Sequence[float], axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                     np.ndarray, tuple[str, ...]]:
    """``aw`` [P x n_seg x n_case x L x n_cols] of the segments' conditions ->
    ``aw_eq`` [P x n_case x L x n_cols], ``vdv``, ``shift_a8``, ``shift_vdv`` [P x L x n_cols]
    and notes. ``freqs_hz``: each segment's Nb/rev; ``axis``: the cabin's coupling axis."""
    from hems_vibration.graph_core.rater_bank import assessed_for_exposure

    T = mission.durations_s
    aw_eq = iso2631.equivalent_aw(np.moveaxis(aw, 1, -1), T)  # [P x case x L x cols]
    nom = aw[:, :, 0]  # [P x seg x L x cols]
    person = np.array([assessed_for_exposure(c.role, c.weighting) for c in columns])
    seg = np.stack([segment_vdv(nom[:, i], freqs_hz[i], T[i]) for i in range(len(T))], axis=-1)
    vdv = np.where(person, iso2631.vdv_total(seg, axis=-1), np.nan)
    eu = iso2631.EU_AXIS_FACTORS.get(axis)
    notes = []
    factor = np.full(len(columns), np.nan)
    for j, c in enumerate(columns):
        if c.role not in mission.shift_roles or not person[j]:
            continue
        if eu is None or c.weighting != eu.weighting:
            notes.append(f"{c.subject_id} {c.output} ({c.weighting}): the EU directive rates the {axis} axis with "
                         f"{eu.weighting if eu else 'another weighting'}: left out of the shift's A(8) and VDV")
            continue
        factor[j] = eu.k / c.k  # k only scales (the directive's k of the axis)
    shift_a8 = iso2631.a8(aw_eq[:, 0] * factor, mission.shift_s)
    shift_vdv = iso2631.vdv_daily(vdv * factor, mission.duration_s, mission.shift_s)
    return aw_eq, vdv, np.asarray(shift_a8), np.asarray(shift_vdv), tuple(notes)
