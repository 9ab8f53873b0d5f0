"""Subject parameter files: YAML with a value and a unit for every parameter.

File layout (``config/subjects/*.yaml``)::

    model: seated_wan_schimmels      # must match the factory
    parameters:
      m1: {value: 36.0, unit: kg}    # abdomen / pelvis
      k1: {value: 49.3416, unit: kN/m}

Units are checked against the parameter's quantity and converted to SI;
missing, unknown, non-numeric, negative (where not allowed) parameters and
wrong units raise :class:`~hems_vibration.errors.InputError` naming the file
and the parameter. A mapping with the same layout may be passed instead of
a file (named ``<dict>`` in messages).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.resources import data_path

__all__ = [
    "ParamSpec",
    "ParamSet",
    "UNITS",
    "load_params",
    "default_subject_config",
    "ParamSource",
]

ParamSource = str | Path | Mapping[str, Any] | None

#: accepted units per quantity -> factor to SI
UNITS: dict[str, dict[str, float]] = {
    "mass": {"kg": 1.0, "g": 1e-3, "t": 1e3},
    "inertia": {"kg m^2": 1.0, "kg*m^2": 1.0, "kg m2": 1.0, "kg.m^2": 1.0},
    "stiffness": {"N/m": 1.0, "kN/m": 1e3, "N/mm": 1e3},
    "damping": {"N s/m": 1.0, "N*s/m": 1.0, "Ns/m": 1.0, "kN s/m": 1e3},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "flexural_rigidity": {"N m^2": 1.0, "N*m^2": 1.0, "kN m^2": 1e3, "kN*m^2": 1e3},
    "frequency": {"Hz": 1.0},
    "ratio": {"1": 1.0, "-": 1.0, "%": 1e-2},
    "count": {"1": 1.0, "-": 1.0},
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: key, quantity (a key of :data:`UNITS`), and its admissible range.

    ``positive``: strictly > 0; otherwise >= 0 (no physical parameter here
    may be negative). ``integer``: a whole number (element counts).
    """

    key: str
    quantity: str
    description: str
    positive: bool = False
    integer: bool = False
    optional: bool = False
    default: float | None = None  # SI, used when optional and absent


@dataclass(frozen=True)
class ParamSet:
    """Validated parameters in SI units, plus where they came from."""

    values: Mapping[str, float]
    source: str
    model: str

    def __getitem__(self, key: str) -> float:
        return self.values[key]

    def get(self, key: str, default: float | None = None) -> float | None:
        return self.values.get(key, default)


def default_subject_config(filename: str) -> Path:
    """``config/subjects/<filename>`` of the source tree, else the installed copy."""
    try:
        return data_path(Path("config") / "subjects" / filename)
    except FileNotFoundError as exc:
        raise InputError(f"subject parameter file {filename!r}: {exc}") from None


def _read(source: ParamSource, default_file: str) -> tuple[Mapping[str, Any], str]:
    if source is None:
        source = default_subject_config(default_file)
    if isinstance(source, Mapping):
        return source, "<dict>"
    path = Path(source)
    return yamlio.load_mapping(path, "subject parameter file"), str(path)


def load_params(source: ParamSource, specs: tuple[ParamSpec, ...], model: str, default_file: str) -> ParamSet:
    """Read and validate a parameter file (or mapping) against ``specs``; values in SI."""
    data, where = _read(source, default_file)
    file_model = data.get("model")
    if file_model is not None and file_model != model:
        raise InputError(f"{where}: model is {file_model!r}, expected {model!r}")
    params = data.get("parameters")
    if not isinstance(params, Mapping):
        raise InputError(f"{where}: missing 'parameters' mapping (key: {{value: ..., unit: ...}})")
    known = {s.key for s in specs}
    for key in params:
        if key not in known:
            raise InputError(
                f"{where}: unknown parameter {key!r} for model {model!r} (known: {', '.join(sorted(known))})"
            )
    values: dict[str, float] = {}
    for spec in specs:
        if spec.key not in params:
            if spec.optional:
                if spec.default is not None:
                    values[spec.key] = spec.default
                continue
            raise InputError(f"{where}: missing parameter {spec.key!r} ({spec.description})")
        values[spec.key] = _convert(params[spec.key], spec, where)
    return ParamSet(values=values, source=where, model=model)


def _convert(entry: Any, spec: ParamSpec, where: str) -> float:
    table = UNITS[spec.quantity]
    label = f"{where}: parameter {spec.key!r} ({spec.description})"
    if not isinstance(entry, Mapping) or "value" not in entry or "unit" not in entry:
        raise InputError(f"{label}: expected {{value: <number>, unit: <one of {', '.join(table)}>}}, got {entry!r}")
    extra = set(entry) - {"value", "unit", "note"}
    if extra:
        raise InputError(f"{label}: unexpected fields {sorted(extra)}")
    unit = str(entry["unit"]).strip()
    if unit not in table:
        raise InputError(
            f"{label}: unit {unit!r} is not a {spec.quantity.replace('_', ' ')} unit (use one of {', '.join(table)})"
        )
    raw = entry["value"]
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise InputError(f"{label}: value {raw!r} is not a number")
    value = float(raw) * table[unit]
    if value != value or value in (float("inf"), float("-inf")):
        raise InputError(f"{label}: value {raw!r} is not finite")
    if value < 0.0:
        raise InputError(f"{label}: value {raw!r} {unit} is negative")
    if spec.positive and value == 0.0:
        raise InputError(f"{label}: value must be > 0, got {raw!r} {unit}")
    if spec.integer and value != int(value):
        raise InputError(f"{label}: value must be a whole number, got {raw!r}")
    return value
