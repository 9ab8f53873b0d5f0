"""The modified plant: the demo helicopter with one tuned absorber per gearbox strut.

Paper Section 3.6: a beater mass between two springs mounted at the two
terminals of each main-gearbox strut, tuned "for the strut stiffness" so the
force strut + absorber pass to a fixed airframe vanishes at Nb/rev. The
absorbers are feedback elements (:func:`hems_vibration.subjects.absorber.
absorber_for_strut`) on the strut-end axial ports of the *unchanged* nominal
ROM, exactly like subjects; :meth:`ModifiedPlant.closed_loop` couples them
when a single state space is wanted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement
from hems_vibration.vehicle.demo_helicopter import DemoHelicopter, load_demo_helicopter

__all__ = ["ModifiedPlant", "strut_absorbers", "modified_plant"]


@dataclass(frozen=True, eq=False)
class ModifiedPlant:
    """Nominal ROM plus the absorbers (``absorber_strut1`` ... on ``strutN_gbx/af.axial``)."""

    nominal: StateSpace
    absorbers: tuple[FeedbackElement, ...]
    tuning_hz: float
    plant_id: str = "modified"

    def closed_loop(self) -> StateSpace:
        """Nominal ROM with the absorbers coupled in (vehicle ports kept, absorber outputs appended)."""
        from hems_vibration.coupling import couple

        return couple(self.nominal, self.absorbers)


def strut_absorbers(heli: DemoHelicopter, params: str | Path | dict | None = None,
                    tuning_hz: float | None = None) -> tuple[FeedbackElement, ...]:
    """One absorber per strut, tuned for that strut's axial stiffness at ``tuning_hz`` (default Nb/rev)."""
    from hems_vibration.subjects.absorber import absorber_for_strut

    f_t = heli.nb_rev_hz if tuning_hz is None else float(tuning_hz)
    return tuple(absorber_for_strut(s.name, s.stiffness_n_per_m, params=params, tuning_hz=f_t)
                 for s in heli.struts)


def modified_plant(config_path: str | Path | None = None, params: str | Path | dict | None = None,
                   tuning_hz: float | None = None) -> ModifiedPlant:
    """The demo helicopter's modified plant (the nominal ROM object is shared, not copied)."""
    heli = load_demo_helicopter(config_path)
    f_t = heli.nb_rev_hz if tuning_hz is None else float(tuning_hz)
    return ModifiedPlant(heli.rom, strut_absorbers(heli, params, f_t), f_t)
