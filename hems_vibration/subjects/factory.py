"""One entry point for subject files: the file's ``model`` key picks the factory."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.subjects import absorber, equipment, recumbent, seated, user
from hems_vibration.subjects.base import FeedbackElement

__all__ = ["element_from_file", "MODELS"]

MODELS = {
    seated.MODEL: "seated occupant (one DOF)",
    recumbent.MODEL: "recumbent patient on stretcher (two DOFs: head end, foot end)",
    equipment.MODEL: "rigid equipment (two DOFs)",
    user.MODEL: "user state space (.npz or YAML)",
    absorber.MODEL: "tuned absorber (use absorber.absorber_from_file: needs the strut stiffness)",
}


def element_from_file(
    model: str | Path,
    element_id: str,
    role: str,
    dofs: Sequence[str],
    positions: Sequence[Sequence[float]] | None = None,
) -> FeedbackElement:
    """Build the element described by parameter file ``model`` on ``dofs`` at ``positions``."""
    path = Path(model)
    if path.suffix == ".npz":
        return user.user_element(path, element_id, dofs=dofs, role=role, positions=positions)
    kind = yamlio.load_mapping(path, "subject parameter file").get("model")
    if kind == seated.MODEL:
        return seated.seated_occupant(element_id, dofs, positions, params=path, role=role)
    if kind == recumbent.MODEL:
        return recumbent.recumbent_patient(element_id, dofs, positions, params=path, role=role)
    if kind == equipment.MODEL:
        return equipment.rigid_equipment(element_id, dofs, positions, params=path, role=role)
    if kind == user.MODEL:
        return user.user_element(path, element_id, dofs=dofs, role=role, positions=positions)
    if kind == absorber.MODEL:
        raise InputError(f"{path}: an absorber needs its strut stiffness; use absorber.absorber_from_file")
    raise InputError(f"{path}: 'model' must be one of {', '.join(MODELS)}, got {kind!r}")
