"""Vehicle model files: save/load ROMs, load users' MATLAB models and modal data.

Formats
-------
- **npz + YAML sidecar** (the project's own): ``<stem>.npz`` holds ``A B C D``
  (float64, bit-exact round trip); ``<stem>.yaml`` holds the model name, the
  input/output names and units, provenance, the flight condition and the
  SHA-256 of the ``.npz`` (a sidecar that does not belong to its arrays is
  rejected).
- **MATLAB .mat** (v5/v7 through :func:`scipy.io.loadmat`, v7.3 = HDF5 through
  h5py): top-level variables ``A B C D`` (plain double matrices) and the port
  names ``inputs``/``InputName`` and ``outputs``/``OutputName`` (cell arrays of
  char or char matrices); units optional (``input_units``/``InputUnit``,
  ``output_units``/``OutputUnit``), else inferred from the names.
- **Modal data** (what a NASTRAN SOL 103 run gives): natural frequencies (Hz),
  damping ratios, mass-normalised mode shapes at named DOFs ``<point>.<axis>``
  (axis ``x y z rx ry rz axial``), as ``.npz`` (arrays ``frequencies_hz``,
  ``damping_ratios``, ``mode_shapes`` [dofs x modes], ``dofs``) or ``.yaml``
  (same keys; ``mode_shapes`` a mapping dof -> list per mode). Rigid-body modes
  (below ``rigid_threshold_hz``) get the station-keeping spring and damping of
  the demo (docs/demo_helicopter.md) so the model is asymptotically stable.

Every loader validates dimensions, names, finiteness and stability, and raises
:class:`ModelFileError` (an :class:`~hems_vibration.errors.InputError`) naming
the file and the problem.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.matfile import read_mat
from hems_vibration.vehicle.modal import modal_state_space

__all__ = [
    "FORMAT",
    "ModelFileError",
    "VehicleModelFile",
    "save_model",
    "load_model",
    "load_npz_model",
    "load_mat_model",
    "load_modal_data",
    "modal_model",
    "infer_unit",
    "DOF_RE",
]

FORMAT = "hems_vibration/state_space/1"
DOF_RE = re.compile(r"^[A-Za-z0-9_\-]+\.(x|y|z|rx|ry|rz|axial)$")
_ROT = ("rx", "ry", "rz")


class ModelFileError(InputError):
    """A model file that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class VehicleModelFile:
    """A loaded vehicle model and its metadata."""

    model: StateSpace
    path: str
    provenance: Mapping[str, Any] = field(default_factory=dict)
    flight_condition: Mapping[str, Any] = field(default_factory=dict)


def infer_unit(name: str) -> str | None:
    """SI unit implied by a contract port name (``3L.z:acc`` -> ``m/s^2``), or None."""
    if re.fullmatch(r"hub\.f[xyz]", name):
        return "N"
    if re.fullmatch(r"hub\.m[xyz]", name):
        return "N m"
    base, _, q = name.rpartition(":")
    rot = base.rsplit(".", 1)[-1] in _ROT
    table = {"disp": "rad" if rot else "m", "vel": "rad/s" if rot else "m/s",
             "acc": "rad/s^2" if rot else "m/s^2", "force": "N", "moment": "N m", "elongation": "m"}
    return table.get(q)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _sidecar(path: Path) -> Path:
    return path.with_suffix(".yaml")


# --------------------------------------------------------------------------- save

def save_model(path: str | Path, model: StateSpace, provenance: Mapping[str, Any] | None = None,
               flight_condition: Mapping[str, Any] | None = None, overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``<stem>.npz`` (A, B, C, D) and ``<stem>.yaml`` (names, units, metadata).

    Returns both paths. Refuses to overwrite unless ``overwrite``.
    """
    p = Path(path)
    npz = p.with_suffix(".npz")
    side = _sidecar(npz)
    for f in (npz, side):
        if f.exists() and not overwrite:
            raise InputError(f"{f}: already exists (pass overwrite=True to replace it)")
    npz.parent.mkdir(parents=True, exist_ok=True)
    # np.savez appends ".npz" to names without it; write through a file object instead
    with npz.open("wb") as fh:
        np.savez(fh, A=np.asarray(model.A, dtype=np.float64), B=np.asarray(model.B, dtype=np.float64),
                 C=np.asarray(model.C, dtype=np.float64), D=np.asarray(model.D, dtype=np.float64))
    prov = {"created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "created_by": "hems_vibration.vehicle.model_files.save_model"}
    prov.update(dict(provenance or {}))
    meta = {
        "format": FORMAT,
        "name": model.name,
        "n_states": model.n_states,
        "arrays": {"file": npz.name, "sha256": _sha256(npz)},
        "inputs": [{"name": n, "unit": u} for n, u in zip(model.inputs, model.input_units)],
        "outputs": [{"name": n, "unit": u} for n, u in zip(model.outputs, model.output_units)],
        "provenance": _plain(prov),
        "flight_condition": _plain(dict(flight_condition or {})),
    }
    side.write_text(yaml.safe_dump(meta, sort_keys=False, allow_unicode=True))
    return npz, side


def _plain(obj: Any) -> Any:
    """YAML-safe copy (numpy scalars/arrays to Python types)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# --------------------------------------------------------------------------- validation

def _validated(path: str, A: Any, B: Any, C: Any, D: Any, inputs: Sequence[str], outputs: Sequence[str],
               input_units: Sequence[str], output_units: Sequence[str], name: str) -> StateSpace:
    mats = {}
    for label, val in (("A", A), ("B", B), ("C", C), ("D", D)):
        try:
            arr = np.asarray(val, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelFileError(f"{path}: matrix {label} is not numeric") from None
        if arr.ndim != 2:
            raise ModelFileError(f"{path}: matrix {label} must be 2-D, got shape {arr.shape}")
        bad = ~np.isfinite(arr)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ModelFileError(f"{path}: matrix {label}[{i}, {j}] = {arr[i, j]} is not finite "
                                 f"({int(bad.sum())} non-finite entries)")
        mats[label] = arr
    n = mats["A"].shape[0]
    if mats["A"].shape != (n, n):
        raise ModelFileError(f"{path}: A must be square, got shape {mats['A'].shape}")
    m, p = len(inputs), len(outputs)
    for label, want in (("B", (n, m)), ("C", (p, n)), ("D", (p, m))):
        if mats[label].shape != want:
            raise ModelFileError(
                f"{path}: matrix {label} has shape {mats[label].shape}, expected {want} "
                f"(A is {n}x{n}, {m} input names, {p} output names)")
    for kind, names, units in (("input", inputs, input_units), ("output", outputs, output_units)):
        seen: set[str] = set()
        for k, nm in enumerate(names):
            if not isinstance(nm, str) or not nm.strip():
                raise ModelFileError(f"{path}: {kind} name #{k} is missing or empty ({nm!r})")
            if nm in seen:
                raise ModelFileError(f"{path}: {kind} name {nm!r} appears more than once")
            seen.add(nm)
        if len(units) != len(names):
            raise ModelFileError(f"{path}: {len(units)} {kind} units for {len(names)} {kind} names")
        for nm, u in zip(names, units):
            if not isinstance(u, str) or not u:
                raise ModelFileError(f"{path}: {kind} {nm!r} has no unit")
    try:
        ss = StateSpace(mats["A"], mats["B"], mats["C"], mats["D"], inputs=tuple(inputs),
                        outputs=tuple(outputs), input_units=tuple(input_units),
                        output_units=tuple(output_units), name=name)
        ss.check_stable(f"{path}: model {name!r}")
    except ModelFileError:
        raise
    except InputError as exc:
        raise ModelFileError(str(exc) if str(exc).startswith(path) else f"{path}: {exc}") from None
    return ss


def _units_for(path: str, names: Sequence[str], units: Sequence[str] | None, kind: str) -> list[str]:
    if units is not None:
        return [str(u) for u in units]
    out = []
    for nm in names:
        u = infer_unit(nm)
        if u is None:
            raise ModelFileError(f"{path}: no {kind} units given and none implied by the name {nm!r} "
                                 f"(add {kind}_units)")
        out.append(u)
    return out


# --------------------------------------------------------------------------- npz + yaml

def load_npz_model(path: str | Path) -> VehicleModelFile:
    """Load ``<stem>.npz`` with its ``<stem>.yaml`` sidecar (see :func:`save_model`)."""
    npz = Path(path)
    if npz.suffix == ".yaml":
        npz = npz.with_suffix(".npz")
    side = _sidecar(npz)
    src = str(npz)
    if not npz.is_file():
        raise ModelFileError(f"{src}: no such model file")
    if not side.is_file():
        raise ModelFileError(f"{src}: sidecar {side.name} with the names and units is missing")
    meta = yamlio.load_mapping(side, "model sidecar", error=ModelFileError)
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{side}: field 'format' must be {FORMAT!r}, got {meta.get('format')!r}")
    want_sha = (meta.get("arrays") or {}).get("sha256")
    if want_sha is not None and want_sha != _sha256(npz):
        raise ModelFileError(f"{side}: arrays.sha256 does not match {npz.name} (sidecar of another model?)")

    def ports(key: str) -> tuple[list[str], list[str]]:
        lst = meta.get(key)
        if not isinstance(lst, list):
            raise ModelFileError(f"{side}: field {key!r} must be a list of {{name, unit}}")
        names, units = [], []
        for k, e in enumerate(lst):
            if not isinstance(e, dict) or "name" not in e:
                raise ModelFileError(f"{side}: {key}[{k}] has no 'name'")
            if "unit" not in e:
                raise ModelFileError(f"{side}: {key}[{k}] ({e['name']!r}) has no 'unit'")
            names.append(e["name"])
            units.append(e["unit"])
        return names, units

    inputs, iu = ports("inputs")
    outputs, ou = ports("outputs")
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:
        raise ModelFileError(f"{src}: cannot read the arrays: {exc}") from None
    for k in ("A", "B", "C", "D"):
        if k not in arrays:
            raise ModelFileError(f"{src}: matrix {k} is missing (has {', '.join(sorted(arrays)) or 'nothing'})")
        if arrays[k].dtype != np.float64:
            raise ModelFileError(f"{src}: matrix {k} has dtype {arrays[k].dtype}, expected float64")
    ss = _validated(src, arrays["A"], arrays["B"], arrays["C"], arrays["D"], inputs, outputs, iu, ou,
                    str(meta.get("name") or npz.stem))
    return VehicleModelFile(ss, src, dict(meta.get("provenance") or {}), dict(meta.get("flight_condition") or {}))


# --------------------------------------------------------------------------- MATLAB

_IN_KEYS = ("inputs", "input_names", "InputName")
_OUT_KEYS = ("outputs", "output_names", "OutputName")
_IU_KEYS = ("input_units", "InputUnit")
_OU_KEYS = ("output_units", "OutputUnit")


def _pick(d: Mapping[str, Any], keys: Sequence[str]) -> tuple[str | None, Any]:
    for k in keys:
        if k in d:
            return k, d[k]
    return None, None


def load_mat_model(path: str | Path, name: str | None = None) -> VehicleModelFile:
    """Load A, B, C, D and port names from a MATLAB .mat file (v5/v7 or v7.3)."""
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise ModelFileError(f"{src}: no such model file")
    try:
        variables = read_mat(p)
    except ModelFileError:
        raise
    except InputError as exc:
        raise ModelFileError(str(exc)) from None
    strings = {k: v for k, v in variables.items() if isinstance(v, list)}
    mats = {}
    for k in ("A", "B", "C", "D"):
        if k not in variables:
            raise ModelFileError(f"{src}: variable {k} is missing (variables: {', '.join(sorted(variables))})")
        v = variables[k]
        if isinstance(v, list):
            raise ModelFileError(f"{src}: variable {k} must be a numeric matrix")
        arr = np.asarray(v)
        if np.iscomplexobj(arr):
            raise ModelFileError(f"{src}: variable {k} is complex; A, B, C, D must be real")
        if arr.dtype.kind not in "fiub":
            raise ModelFileError(f"{src}: variable {k} must be a numeric matrix, got {arr.dtype}")
        mats[k] = np.atleast_2d(arr.astype(np.float64))
    names = {}
    for label, keys in (("inputs", _IN_KEYS), ("outputs", _OUT_KEYS)):
        k, _ = _pick(strings, keys)
        if k is None:
            raise ModelFileError(f"{src}: the {label} names are missing (variable {' or '.join(keys)})")
        names[label] = strings[k]
    units = {}
    for label, keys in (("input", _IU_KEYS), ("output", _OU_KEYS)):
        k, _ = _pick(strings, keys)
        names_for = names[label + "s"]
        given = strings[k] if k is not None else None
        if given is not None and not any(given):
            given = None
        units[label] = _units_for(src, names_for, given, label)
    return VehicleModelFile(
        _validated(src, mats["A"], mats["B"], mats["C"], mats["D"], names["inputs"], names["outputs"],
                   units["input"], units["output"], name or p.stem),
        src, {"source": src, "format": "MATLAB .mat"}, {})


# --------------------------------------------------------------------------- modal data

def modal_model(frequencies_hz: np.ndarray, damping_ratios: np.ndarray | float, mode_shapes: np.ndarray,
                dofs: Sequence[str], name: str = "modal_model", rigid_threshold_hz: float = 0.1,
                station_keeping_hz: float = 0.05, rigid_damping_per_s: float | np.ndarray = 0.5,
                src: str = "<modal data>") -> StateSpace:
    """State space of a modal model (mass-normalised shapes at named DOFs).

    frequencies_hz: (n_modes,); damping_ratios: (n_modes,) or scalar, used for
    modes above ``rigid_threshold_hz``; mode_shapes: [n_dofs x n_modes] in
    m/sqrt(kg) (rad/sqrt(kg m^2) for rotations); dofs: ``<point>.<axis>``.
    Rigid-body modes get ``station_keeping_hz`` and ``rigid_damping_per_s`` (1/s; one value, or
    (n_modes,) per mode, of which the rigid modes' entries are used).
    Ports: outputs ``<dof>:disp|vel|acc`` and ``strutN:elongation`` when both
    ``strutN_gbx.axial`` and ``strutN_af.axial`` are present; inputs
    ``<dof>:force`` (``:moment`` for rotations; ``hub.fx .. hub.mz`` at the hub).
    """
    f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    Phi = np.asarray(mode_shapes, dtype=float)
    nm = f.size
    if Phi.ndim != 2 or Phi.shape[1] != nm:
        raise ModelFileError(f"{src}: mode_shapes must be [dofs x modes] = [{len(dofs)} x {nm}], "
                             f"got shape {Phi.shape}")
    if Phi.shape[0] != len(dofs):
        raise ModelFileError(f"{src}: {len(dofs)} dof names for {Phi.shape[0]} mode-shape rows")
    z = np.broadcast_to(np.asarray(damping_ratios, dtype=float), f.shape).copy() \
        if np.ndim(damping_ratios) == 0 else np.asarray(damping_ratios, dtype=float).reshape(-1)
    if z.size != nm:
        raise ModelFileError(f"{src}: {z.size} damping ratios for {nm} modes")
    for label, arr in (("frequencies_hz", f), ("damping_ratios", z), ("mode_shapes", Phi)):
        bad = ~np.isfinite(arr)
        if bad.any():
            raise ModelFileError(f"{src}: {label} has {int(bad.sum())} non-finite value(s), first at "
                                 f"index {tuple(int(i) for i in np.argwhere(bad)[0])}")
    if np.any(f < 0):
        raise ModelFileError(f"{src}: frequencies_hz must be >= 0, got {f[f < 0][0]} (mode {int(np.argmax(f < 0)) + 1})")
    elastic = f >= rigid_threshold_hz
    badz = elastic & ((z <= 0) | (z >= 1))
    if badz.any():
        k = int(np.argmax(badz))
        raise ModelFileError(f"{src}: damping ratio of mode {k + 1} ({f[k]:.4g} Hz) is {z[k]}; elastic modes "
                             "need 0 < zeta < 1 (an undamped mode is not asymptotically stable)")
    seen: set[str] = set()
    for d in dofs:
        if not isinstance(d, str) or not DOF_RE.match(d):
            raise ModelFileError(f"{src}: dof name {d!r} is not '<point>.<axis>' with axis x|y|z|rx|ry|rz|axial")
        if d in seen:
            raise ModelFileError(f"{src}: dof {d!r} appears more than once")
        seen.add(d)
    rd = np.asarray(rigid_damping_per_s, dtype=float)
    if rd.ndim and rd.shape != f.shape:
        raise ModelFileError(f"{src}: {rd.size} rigid-body damping values for {nm} modes")
    w = 2 * np.pi * f
    w_sk = 2 * np.pi * station_keeping_hz
    omega2 = np.where(elastic, w**2, w_sk**2)
    damp = np.where(elastic, 2 * z * w, rd)

    in_names, in_units, in_rows = [], [], []
    for k, d in enumerate(dofs):
        point, ax = d.split(".")
        rot = ax in _ROT
        if point == "hub" and ax != "axial":
            in_names.append(f"hub.{'m' if rot else 'f'}{ax[-1]}")
        else:
            in_names.append(f"{d}:{'moment' if rot else 'force'}")
        in_units.append("N m" if rot else "N")
        in_rows.append(k)
    out_names, out_units, out_rows, kinds = [], [], [], []
    for k, d in enumerate(dofs):
        rot = d.split(".")[1] in _ROT
        for q, u in (("disp", "rad" if rot else "m"), ("vel", "rad/s" if rot else "m/s"),
                     ("acc", "rad/s^2" if rot else "m/s^2")):
            out_names.append(f"{d}:{q}")
            out_units.append(u)
            out_rows.append(Phi[k])
            kinds.append(q)
    idx = {d: k for k, d in enumerate(dofs)}
    for d in dofs:
        m = re.fullmatch(r"(.+)_gbx\.axial", d)
        if m and f"{m.group(1)}_af.axial" in idx:
            out_names.append(f"{m.group(1)}:elongation")
            out_units.append("m")
            out_rows.append(Phi[idx[d]] - Phi[idx[f"{m.group(1)}_af.axial"]])
            kinds.append("disp")
    Bq = Phi[in_rows].T
    ss = modal_state_space(omega2, damp, Bq, np.vstack(out_rows), kinds, in_names, in_units,
                           out_names, out_units, name=name)
    try:
        ss.check_stable(f"{src}: modal model {name!r}")
    except InputError as exc:
        raise ModelFileError(str(exc)) from None
    return ss


def load_modal_data(path: str | Path, name: str | None = None, **kwargs: Any) -> VehicleModelFile:
    """Load modal data from ``.npz`` or ``.yaml`` (see module docstring) as a state space."""
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise ModelFileError(f"{src}: no such modal data file")
    meta: dict[str, Any] = {}
    if p.suffix == ".npz":
        try:
            with np.load(p, allow_pickle=False) as zf:
                data = {k: zf[k] for k in zf.files}
        except Exception as exc:
            raise ModelFileError(f"{src}: cannot read modal data: {exc}") from None
        for k in ("frequencies_hz", "damping_ratios", "mode_shapes", "dofs"):
            if k not in data:
                raise ModelFileError(f"{src}: array {k!r} is missing (has {', '.join(sorted(data))})")
        dofs = [str(s) for s in np.asarray(data["dofs"]).reshape(-1)]
        shapes = data["mode_shapes"]
        freqs, zetas = data["frequencies_hz"], data["damping_ratios"]
    elif p.suffix in (".yaml", ".yml"):
        try:
            meta = yamlio.safe_load(p.read_text())
        except yaml.YAMLError as exc:
            raise ModelFileError(f"{src}: invalid YAML: {exc}") from None
        if not isinstance(meta, dict):
            raise ModelFileError(f"{src}: expected a mapping")
        for k in ("frequencies_hz", "damping_ratios", "mode_shapes"):
            if k not in meta:
                raise ModelFileError(f"{src}: field {k!r} is missing")
        ms = meta["mode_shapes"]
        if not isinstance(ms, dict) or not ms:
            raise ModelFileError(f"{src}: field 'mode_shapes' must map each dof to its list of modal values")
        dofs = [str(k) for k in ms]
        try:
            freqs = np.asarray(meta["frequencies_hz"], dtype=float)
            zetas = np.asarray(meta["damping_ratios"], dtype=float)
            rows = [np.asarray(v, dtype=float).reshape(-1) for v in ms.values()]
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"{src}: non-numeric modal data: {exc}") from None
        lens = {r.size for r in rows}
        if len(lens) != 1:
            bad = next(d for d, r in zip(dofs, rows) if r.size != rows[0].size)
            raise ModelFileError(f"{src}: mode_shapes[{bad!r}] has a different number of modes than "
                                 f"mode_shapes[{dofs[0]!r}] ({sorted(lens)})")
        shapes = np.vstack(rows)
    else:
        raise ModelFileError(f"{src}: modal data must be .npz or .yaml")
    opts = {k: meta[k] for k in ("rigid_threshold_hz", "station_keeping_hz", "rigid_damping_per_s") if k in meta}
    opts.update(kwargs)
    ss = modal_model(freqs, zetas, shapes, dofs, name=name or str(meta.get("name") or p.stem), src=src, **opts)
    return VehicleModelFile(ss, src, dict(meta.get("provenance") or {"source": src, "format": "modal data"}),
                            dict(meta.get("flight_condition") or {}))


def load_model(path: str | Path, **kwargs: Any) -> VehicleModelFile:
    """Load any supported vehicle model file by its extension.

    ``.npz`` with a state-space sidecar -> :func:`load_npz_model`; ``.npz`` with
    modal arrays, ``.yaml`` modal data -> :func:`load_modal_data`; ``.mat`` ->
    :func:`load_mat_model`; ``.op2`` (NASTRAN SOL 103, with its points map) ->
    :func:`hems_vibration.vehicle.nastran.load_op2_model`.
    """
    p = Path(path)
    if p.suffix.lower() == ".op2":
        from hems_vibration.vehicle.nastran import load_op2_model  # reads through the NASTRAN tool venv

        if not p.is_file():
            raise ModelFileError(f"{p}: no such model file")
        return load_op2_model(p, **kwargs)
    if p.suffix in (".mat", ".npz", ".yaml", ".yml") and not p.is_file():
        raise ModelFileError(f"{p}: no such model file")
    if p.suffix == ".mat":
        return load_mat_model(p, **kwargs)
    if p.suffix == ".npz":
        if _sidecar(p).is_file():
            return load_npz_model(p)
        return load_modal_data(p, **kwargs)
    if p.suffix in (".yaml", ".yml"):
        try:
            head = yamlio.safe_load(p.read_text()) if p.is_file() else None
        except yaml.YAMLError as exc:
            raise ModelFileError(f"{p}: invalid YAML: {exc}") from None
        if isinstance(head, dict) and head.get("format") == FORMAT:
            return load_npz_model(p)
        return load_modal_data(p, **kwargs)
    raise ModelFileError(f"{p}: unknown model file type {p.suffix!r} (use .npz, .yaml, .mat or .op2)")
