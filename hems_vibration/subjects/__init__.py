"""Subject library: feedback elements for the cabin (seated, patient, equipment, absorber, user).

Every element exposes ``Ks(s)`` at its attachment DOFs (floor displacement and
velocity in, force the floor applies to the element out) and, except the
absorber, a rating transmissibility ``T(s)`` (floor acceleration in, rating-point
acceleration out). See :mod:`hems_vibration.subjects.base` and docs/dynamics.md.
"""

from hems_vibration.subjects.absorber import absorber_for_strut, absorber_from_file, tuned_absorber
from hems_vibration.subjects.base import (
    FeedbackElement,
    RatingPoint,
    impedance,
    impedances,
    mechanical_element,
    transmissibilities,
    transmissibility,
)
from hems_vibration.subjects.equipment import rigid_equipment
from hems_vibration.subjects.factory import element_from_file
from hems_vibration.subjects.recumbent import recumbent_patient
from hems_vibration.subjects.seated import seated_occupant, wan_schimmels_body
from hems_vibration.subjects.user import user_element

__all__ = [
    "FeedbackElement",
    "RatingPoint",
    "impedance",
    "impedances",
    "transmissibility",
    "transmissibilities",
    "mechanical_element",
    "seated_occupant",
    "wan_schimmels_body",
    "recumbent_patient",
    "rigid_equipment",
    "tuned_absorber",
    "absorber_from_file",
    "absorber_for_strut",
    "user_element",
    "element_from_file",
]
