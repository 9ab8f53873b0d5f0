"""NASTRAN SOL 103 normal modes (OP2 + BDF) -> the project's modal ROM with named DOFs.

pyNastran (pinned, 1.4.1) needs numpy < 2 and the project runs numpy 2, so the
OP2/BDF are read in a separate tool venv (``.venv/nastran``, built by
``make setup``) by :mod:`hems_vibration.vehicle.nastran_adapter`, run as a
subprocess; it writes the eigenvalue table, the eigenvectors at the requested
grids in the NASTRAN basic frame and the grid coordinates as plain arrays.
This module (main venv, no rclpy, no pyNastran) validates them, converts the
units, checks the mass normalisation, maps ``<grid>`` components to the user's
``<point>.<axis>`` names, adds the modal damping of the points map and builds
the state space with :func:`hems_vibration.vehicle.model_files.modal_model`
(force inputs, disp/vel/acc outputs at every named DOF; rigid-body modes with
the demo's station-keeping springs). See docs/nastran.md for the points map.

Every problem raises :class:`~hems_vibration.vehicle.model_files.ModelFileError`
naming the file, the field and the value.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import yamlio
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.frame_fe import RIGID_LABELS, principal_axes, rigid_transform
from hems_vibration.vehicle.model_files import DOF_RE, ModelFileError, VehicleModelFile, _sha256, modal_model

__all__ = [
    "LENGTH_UNITS",
    "MASS_UNITS",
    "PointSpec",
    "PointsMap",
    "NastranModes",
    "NastranImport",
    "tool_python",
    "load_points_map",
    "read_op2_modes",
    "import_op2",
    "load_op2_model",
    "points_map_for",
]

#: NASTRAN length units -> m
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254, "ft": 0.3048}
#: unit of the mass matrix NASTRAN solved with (input mass x WTMASS) -> kg
_LBF_N = 4.4482216152605
MASS_UNITS = {"kg": 1.0, "t": 1000.0, "Mg": 1000.0, "g": 1e-3,
              "lbf-s^2/in": _LBF_N / 0.0254, "slinch": _LBF_N / 0.0254,
              "lbf-s^2/ft": _LBF_N / 0.3048, "slug": _LBF_N / 0.3048}
_AXES = ("x", "y", "z", "rx", "ry", "rz")

_ENV_PYTHON = "HEMS_VIBRATION_NASTRAN_PYTHON"
_ADAPTER = Path(__file__).with_name("nastran_adapter.py")
#: float32 tables (LAMA, most OP2s) agree with themselves to about 6e-8; 1e-5 leaves room
_TABLE_RTOL = 1e-5
_KEYS = ("op2", "bdf", "subcase", "name", "units", "frame", "points", "damping", "rigid_body", "modes",
         "mass_normalisation", "checks")


# --------------------------------------------------------------------------- points map

@dataclass(frozen=True)
class PointSpec:
    """One named point: its NASTRAN grid, its DOFs and (optionally) where the user says it is.

    axes: subset of ``x y z rx ry rz`` (body frame); axial: unit vector (body
    frame) of an extra ``<name>.axial`` DOF, or None; position_m: expected body
    position (m), checked against the BDF.
    """

    name: str
    grid: int
    axes: tuple[str, ...]
    axial: tuple[float, float, float] | None = None
    position_m: tuple[float, float, float] | None = None

    @property
    def dofs(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.{a}" for a in self.axes) + ((f"{self.name}.axial",) if self.axial else ())


@dataclass(frozen=True, eq=False)
class PointsMap:
    """The user's import configuration (see docs/nastran.md); paths resolved against the map's folder."""

    path: str
    points: tuple[PointSpec, ...]
    length_unit: str
    mass_unit: str
    damping: Mapping[str, Any]
    op2: Path | None = None
    bdf: Path | None = None
    subcase: int | None = None
    name: str | None = None
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))   # v_body = rotation @ v_basic
    origin_m: np.ndarray = field(default_factory=lambda: np.zeros(3))  # body origin, basic frame, m
    rigid_threshold_hz: float = 0.1
    station_keeping_hz: float = 0.05
    rigid_damping_per_s: float | Mapping[str, float] = 0.5  # one value, or per RIGID_LABELS
    max_frequency_hz: float | None = None
    mass_normalisation: str = "rescale"
    expected_mass_kg: float | None = None
    mass_tolerance: float = 0.02
    position_tolerance_m: float = 0.01


def _err(path: str, fld: str, msg: str) -> ModelFileError:
    return ModelFileError(f"{path}: {fld}: {msg}")


def _num(path: str, fld: str, v: Any, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(path, fld, f"must be a finite number, got {v!r}")
    x = float(v)
    if positive and x <= 0:
        raise _err(path, fld, f"must be > 0, got {v!r}")
    if nonneg and x < 0:
        raise _err(path, fld, f"must be >= 0, got {v!r}")
    return x


def _vec3(path: str, fld: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise _err(path, fld, f"must be a list of 3 numbers, got {v!r}")
    a, b, c = (_num(path, f"{fld}[{i}]", x) for i, x in enumerate(v))
    return a, b, c


def _mapping(path: str, fld: str, v: Any, keys: Sequence[str]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise _err(path, fld, f"must be a mapping, got {v!r}")
    for k in v:
        if k not in keys:
            raise _err(path, f"{fld}.{k}", f"unknown key{yamlio.did_you_mean(k, keys)} "
                                            f"(known: {', '.join(keys)})")
    return v


def _grid_id(path: str, fld: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 < v < 2**31:
        raise _err(path, fld, f"must be a NASTRAN grid id (integer 1 .. 2147483647), got {v!r}")
    return int(v)


def _parse_damping(path: str, d: Any) -> dict[str, Any]:
    m = _mapping(path, "damping", d, ("ratio", "per_mode", "curve"))
    out: dict[str, Any] = {}
    if "ratio" in m and "curve" in m:
        raise _err(path, "damping", "give 'ratio' (every mode) or 'curve' (against frequency), not both")
    if "ratio" in m:
        out["ratio"] = _num(path, "damping.ratio", m["ratio"], positive=True)
        if out["ratio"] >= 1:
            raise _err(path, "damping.ratio", f"must be < 1 (a fraction of critical), got {m['ratio']!r}")
    if "curve" in m:
        c = _mapping(path, "damping.curve", m["curve"], ("frequency_hz", "ratio"))
        for k in ("frequency_hz", "ratio"):
            if k not in c:
                raise _err(path, f"damping.curve.{k}", "is missing")
        f = [_num(path, f"damping.curve.frequency_hz[{i}]", x, nonneg=True)
             for i, x in enumerate(c["frequency_hz"] if isinstance(c["frequency_hz"], list) else [None])]
        z = [_num(path, f"damping.curve.ratio[{i}]", x, positive=True)
             for i, x in enumerate(c["ratio"] if isinstance(c["ratio"], list) else [None])]
        if len(f) != len(z) or len(f) < 1:
            raise _err(path, "damping.curve", f"needs as many ratios as frequencies (got {len(z)} and {len(f)})")
        if any(b <= a for a, b in zip(f, f[1:])):
            raise _err(path, "damping.curve.frequency_hz", f"must increase, got {f}")
        if any(x >= 1 for x in z):
            raise _err(path, "damping.curve.ratio", f"every ratio must be < 1, got {z}")
        out["curve"] = (np.array(f), np.array(z))
    if "per_mode" in m:
        pm = m["per_mode"]
        if not isinstance(pm, dict) or not pm:
            raise _err(path, "damping.per_mode", f"must map NASTRAN mode numbers to ratios, got {pm!r}")
        per: dict[int, float] = {}
        for k, v in pm.items():
            if isinstance(k, bool) or not isinstance(k, int) or k < 1:
                raise _err(path, f"damping.per_mode.{k}", "key must be a mode number (integer >= 1)")
            per[k] = _num(path, f"damping.per_mode.{k}", v, positive=True)
            if per[k] >= 1:
                raise _err(path, f"damping.per_mode.{k}", f"must be < 1, got {v!r}")
        out["per_mode"] = per
    if not out:
        raise _err(path, "damping", "give 'ratio', 'curve' and/or 'per_mode'")
    return out


def _rigid_damping(src: str, v: Any) -> float | dict[str, float]:
    if not isinstance(v, dict):
        return _num(src, "rigid_body.damping_per_s", v, positive=True)
    _mapping(src, "rigid_body.damping_per_s", v, RIGID_LABELS)
    missing = [k for k in RIGID_LABELS if k not in v]
    if missing:
        raise _err(src, "rigid_body.damping_per_s", f"per axis needs all of {', '.join(RIGID_LABELS)} "
                                                    f"(missing {', '.join(missing)})")
    return {k: _num(src, f"rigid_body.damping_per_s.{k}", v[k], positive=True) for k in RIGID_LABELS}


def load_points_map(path: str | Path) -> PointsMap:
    """Read and validate a points map (YAML; see docs/nastran.md)."""
    p = Path(path)
    src = str(p)
    d = yamlio.load_mapping(p, "NASTRAN points map", error=ModelFileError)
    _mapping(src, "top level", d, _KEYS)
    base = p.parent

    def ref(k: str) -> Path | None:
        if d.get(k) is None:
            return None
        if not isinstance(d[k], str) or not d[k]:
            raise _err(src, k, f"must be a file name, got {d[k]!r}")
        return (base / d[k]) if not os.path.isabs(d[k]) else Path(d[k])

    if "units" not in d:
        raise _err(src, "units", "is missing: say the NASTRAN model's units, e.g. {length: mm, mass: t} "
                                 "(mass: the unit of the mass matrix, i.e. input mass x WTMASS)")
    u = _mapping(src, "units", d["units"], ("length", "mass"))
    for k, table in (("length", LENGTH_UNITS), ("mass", MASS_UNITS)):
        if u.get(k) not in table:
            raise _err(src, f"units.{k}", f"must be one of {', '.join(table)}, got {u.get(k)!r}")
    rot, org = np.eye(3), np.zeros(3)
    if "frame" in d:
        fr = _mapping(src, "frame", d["frame"], ("rotation", "origin_m"))
        if "rotation" in fr:
            rows = fr["rotation"]
            if not isinstance(rows, list) or len(rows) != 3:
                raise _err(src, "frame.rotation", f"must be 3 rows of 3 numbers, got {rows!r}")
            rot = np.array([_vec3(src, f"frame.rotation[{i}]", r) for i, r in enumerate(rows)])
            if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-9 or np.linalg.det(rot) < 0:
                raise _err(src, "frame.rotation", "must be a proper rotation (orthonormal rows, determinant +1)")
        if "origin_m" in fr:
            org = np.array(_vec3(src, "frame.origin_m", fr["origin_m"]))
    if "points" not in d or not isinstance(d["points"], dict) or not d["points"]:
        raise _err(src, "points", "must map each point name to its NASTRAN grid (e.g. 3L: 1003)")
    specs = []
    for name, v in d["points"].items():
        fld = f"points.{name}"
        if not isinstance(name, str) or not DOF_RE.match(f"{name}.x"):
            raise _err(src, fld, "point names are letters, digits, '_' and '-'")
        if isinstance(v, dict):
            m = _mapping(src, fld, v, ("grid", "axes", "axial", "position_m"))
            if "grid" not in m:
                raise _err(src, f"{fld}.grid", "is missing")
            grid = _grid_id(src, f"{fld}.grid", m["grid"])
            axes = m.get("axes", ["x", "y", "z"] if "axial" not in m else [])
            if not isinstance(axes, list) or any(a not in _AXES for a in axes) or len(set(axes)) != len(axes):
                raise _err(src, f"{fld}.axes", f"must be a list of distinct axes of {', '.join(_AXES)}, got {axes!r}")
            axial = None
            if "axial" in m:
                e = np.array(_vec3(src, f"{fld}.axial", m["axial"]))
                n = float(np.linalg.norm(e))
                if abs(n - 1) > 1e-6:
                    raise _err(src, f"{fld}.axial", f"must be a unit vector (body frame), its length is {n:.6g}")
                axial = tuple(float(x) for x in e / n)
            pos = _vec3(src, f"{fld}.position_m", m["position_m"]) if "position_m" in m else None
            spec = PointSpec(name, grid, tuple(axes), axial, pos)  # type: ignore[arg-type]
        else:
            spec = PointSpec(name, _grid_id(src, fld, v), ("x", "y", "z"))
        if not spec.dofs:
            raise _err(src, fld, "names no DOF (axes is empty and there is no axial)")
        # one grid may carry several names (a strut end's axial DOF next to its x y z)
        specs.append(spec)
    damping = _parse_damping(src, d.get("damping")) if "damping" in d else None
    if damping is None:
        raise _err(src, "damping", "is missing: NASTRAN SOL 103 gives no damping; give e.g. {ratio: 0.02}, "
                                   "a curve or per-mode ratios")
    rb = _mapping(src, "rigid_body", d.get("rigid_body", {}),
                  ("threshold_hz", "station_keeping_hz", "damping_per_s"))
    md = _mapping(src, "modes", d.get("modes", {}), ("max_frequency_hz",))
    ck = _mapping(src, "checks", d.get("checks", {}), ("mass_kg", "mass_tolerance", "position_tolerance_m"))
    norm = d.get("mass_normalisation", "rescale")
    if norm not in ("rescale", "require"):
        raise _err(src, "mass_normalisation", f"must be 'rescale' or 'require', got {norm!r}")
    sub = d.get("subcase")
    if sub is not None and (isinstance(sub, bool) or not isinstance(sub, int) or sub < 1):
        raise _err(src, "subcase", f"must be a subcase id (integer >= 1), got {sub!r}")
    name = d.get("name")
    if name is not None and not isinstance(name, str):
        raise _err(src, "name", f"must be a string, got {name!r}")
    return PointsMap(
        path=src, points=tuple(specs), length_unit=u["length"], mass_unit=u["mass"], damping=damping,
        op2=ref("op2"), bdf=ref("bdf"), subcase=sub, name=name, rotation=rot, origin_m=org,
        rigid_threshold_hz=_num(src, "rigid_body.threshold_hz", rb.get("threshold_hz", 0.1), positive=True),
        station_keeping_hz=_num(src, "rigid_body.station_keeping_hz", rb.get("station_keeping_hz", 0.05),
                                positive=True),
        rigid_damping_per_s=_rigid_damping(src, rb.get("damping_per_s", 0.5)),
        max_frequency_hz=(_num(src, "modes.max_frequency_hz", md["max_frequency_hz"], positive=True)
                          if "max_frequency_hz" in md else None),
        mass_normalisation=norm,
        expected_mass_kg=_num(src, "checks.mass_kg", ck["mass_kg"], positive=True) if "mass_kg" in ck else None,
        mass_tolerance=_num(src, "checks.mass_tolerance", ck.get("mass_tolerance", 0.02), positive=True),
        position_tolerance_m=_num(src, "checks.position_tolerance_m", ck.get("position_tolerance_m", 0.01),
                                  positive=True),
    )


def points_map_for(op2: str | Path) -> Path:
    """The points map that goes with an OP2 named directly (a study file): ``<stem>.points.yaml``."""
    p = Path(op2)
    return p.with_name(p.stem + ".points.yaml")


# --------------------------------------------------------------------------- the tool venv

def tool_python() -> Path:
    """The NASTRAN tool venv's interpreter: ``$HEMS_VIBRATION_NASTRAN_PYTHON``, else ``<venv>/nastran/bin/python``."""
    env = os.environ.get(_ENV_PYTHON)
    return Path(env) if env else Path(sys.prefix) / "nastran" / "bin" / "python"


def _run_adapter(op2: Path, grids: Sequence[int], bdf: Path | None, subcase: int | None,
                 timeout_s: float = 600.0) -> dict[str, Any]:
    py = tool_python()
    if not py.is_file():
        raise ModelFileError(
            f"{op2}: reading an OP2 needs the NASTRAN tool venv, but {py} does not exist: run `make setup` "
            f"(it builds {Path(sys.prefix) / 'nastran'} from tools/nastran-requirements.txt) or set "
            f"{_ENV_PYTHON} to a python with pyNastran 1.4.1")
    with tempfile.TemporaryDirectory(prefix="hems_nastran_") as tmp:
        out = Path(tmp) / "modes.npz"
        cmd = [str(py), str(_ADAPTER), str(op2), "--grids", ",".join(map(str, grids)), "-o", str(out)]
        if bdf is not None:
            cmd += ["--bdf", str(bdf)]
        if subcase is not None:
            cmd += ["--subcase", str(subcase)]
        # the tool venv must see nothing of this interpreter's packages
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env, check=False)
        except subprocess.TimeoutExpired:
            raise ModelFileError(f"{op2}: the NASTRAN reader took more than {timeout_s:g} s") from None
        if r.returncode == 3:
            try:
                rep = json.loads(r.stdout.strip().splitlines()[-1])
            except (ValueError, IndexError):
                rep = {"error": r.stdout.strip() or r.stderr.strip(), "field": ""}
            raise _AdapterError(str(rep.get("error")), str(rep.get("field") or ""))
        if r.returncode != 0 or not out.is_file():
            tail = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise ModelFileError(f"{op2}: the NASTRAN reader failed (exit {r.returncode}): {tail}")
        with np.load(out, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    data["meta"] = json.loads(str(data.pop("meta_json")))
    return data


class _AdapterError(Exception):
    def __init__(self, message: str, fld: str) -> None:
        super().__init__(message)
        self.field = fld


# --------------------------------------------------------------------------- modes

@dataclass(frozen=True, eq=False)
class NastranModes:
    """Validated modal data at the named DOFs, SI units, body frame.

    frequencies_hz, eigenvalues (rad^2/s^2), damping_ratios: (n_modes,);
    mode_numbers: NASTRAN's; shapes: [n_dofs x n_modes], mass-normalised,
    m/sqrt(kg) (rad/sqrt(kg m^2) for rotations); dofs: ``<point>.<axis>``;
    positions_m: body position per point (NaN without a BDF);
    rigid_damping_per_s: (n_modes,) damping of the rigid-body modes per unit
    modal mass (1/s), NaN for the elastic ones.
    """

    frequencies_hz: np.ndarray
    eigenvalues: np.ndarray
    mode_numbers: np.ndarray
    shapes: np.ndarray
    dofs: tuple[str, ...]
    positions_m: Mapping[str, tuple[float, float, float]]
    meta: Mapping[str, Any]
    rigid_damping_per_s: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True, eq=False)
class NastranImport:
    """The ROM of an OP2 import, its modes and what was checked."""

    model: StateSpace
    modes: NastranModes
    damping_ratios: np.ndarray
    provenance: Mapping[str, Any]
    notes: tuple[str, ...]


def _rigid_mass(shapes6: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, float]:
    """6x6 rigid-body mass matrix about the origin (kg, kg m, kg m^2) from the rigid modes.

    shapes6: [G x 6 x 6] mass-normalised rigid modes at G grids (SI, one frame);
    positions: [G x 3] (m). The rigid modes are rigid motions X (6 x 6) seen at
    the grids, ``Phi = R X``; mass normalisation ``X^T M6 X = I`` gives
    ``M6 = (X X^T)^-1``. Returns M6 and the relative residual of the rigid fit.
    """
    R = np.vstack([rigid_transform(p) for p in positions])
    Phi = shapes6.reshape(-1, shapes6.shape[-1])
    X, *_ = np.linalg.lstsq(R, Phi, rcond=None)
    resid = float(np.linalg.norm(R @ X - Phi) / max(np.linalg.norm(Phi), 1e-300))
    return np.linalg.inv(X @ X.T), resid


def read_op2_modes(op2: str | Path, pmap: PointsMap, bdf: str | Path | None = None,
                   subcase: int | None = None) -> NastranModes:
    """Eigenvalues and mass-normalised shapes at the map's points (SI, body frame), checked."""
    p = Path(op2)
    src = str(p)
    if not p.is_file():
        raise ModelFileError(f"{src}: no such OP2 file")
    bdf_p = Path(bdf) if bdf is not None else pmap.bdf
    if bdf_p is not None and not bdf_p.is_file():
        raise ModelFileError(f"{bdf_p}: no such BDF file (bdf of {pmap.path})")
    grids = list(dict.fromkeys(s.grid for s in pmap.points))
    by_grid = {}
    for s in pmap.points:
        by_grid.setdefault(s.grid, s.name)
    try:
        raw = _run_adapter(p, grids, bdf_p, subcase if subcase is not None else pmap.subcase)
    except _AdapterError as exc:
        fld = exc.field
        if fld.startswith(("grids:", "bdf_grids:")):
            bad = [int(g) for g in fld.split(":", 1)[1].split(",")]
            names = ", ".join(f"points.{by_grid[g]} = grid {g}" for g in bad if g in by_grid)
            where = src if fld.startswith("grids:") else str(bdf_p)
            raise ModelFileError(f"{where}: {exc} ({pmap.path}: {names})") from None
        where = str(bdf_p) if fld == "bdf" else src
        raise ModelFileError(f"{where}: {exc}") from None
    meta = dict(raw["meta"])
    notes = list(meta.get("notes", []))
    lam = raw["eigenvalues"]
    nm = lam.size
    has_lama = bool(meta.get("has_lama", True))
    for k in ("eigenvalues", "radians", "cycles", "shapes") + (("generalized_mass", "generalized_stiffness")
                                                                if has_lama else ()):
        bad = ~np.isfinite(raw[k])
        if bad.any():
            raise ModelFileError(f"{src}: {k} has {int(bad.sum())} non-finite value(s) (malformed or "
                                 f"failed eigen-solution), first at index {tuple(int(i) for i in np.argwhere(bad)[0])}")
    if nm == 0:
        raise ModelFileError(f"{src}: the eigenvalue table holds no mode")
    # --- self-consistency of the eigenvalue table (a damaged file or another solution sequence)
    w_thr = 2 * np.pi * pmap.rigid_threshold_hz
    wr = np.sqrt(np.abs(lam))
    for k in range(nm):
        mode = int(raw["modes"][k])
        scale = max(wr[k], w_thr)
        if abs(raw["radians"][k] - wr[k]) > _TABLE_RTOL * scale or \
                abs(2 * np.pi * raw["cycles"][k] - wr[k]) > _TABLE_RTOL * scale:
            raise ModelFileError(
                f"{src}: eigenvalue table, mode {mode}: eigenvalue {lam[k]:.7g} rad^2/s^2, radians "
                f"{raw['radians'][k]:.7g} and cycles {raw['cycles'][k]:.7g} Hz do not agree")
        ve = raw["vector_eigenvalues"][k] if raw["vector_eigenvalues"].size == nm else np.nan
        if np.isfinite(ve) and abs(ve - lam[k]) > _TABLE_RTOL * max(abs(lam[k]), w_thr**2):
            raise ModelFileError(f"{src}: mode {mode}: the eigenvector table says eigenvalue {ve:.7g}, the "
                                 f"eigenvalue table {lam[k]:.7g} rad^2/s^2 (tables of different runs?)")
        if lam[k] < 0 and wr[k] >= w_thr:
            raise ModelFileError(f"{src}: mode {mode} has a negative eigenvalue {lam[k]:.6g} rad^2/s^2 "
                                 f"({wr[k] / (2 * np.pi):.4g} Hz imaginary): a mechanism or an unstable model, "
                                 f"not a rigid-body mode below rigid_body.threshold_hz = {pmap.rigid_threshold_hz:g}")
    # --- mass normalisation: the generalised masses of the eigenvalue table
    mg, kg = raw["generalized_mass"], raw["generalized_stiffness"]
    if not has_lama:
        if pmap.mass_normalisation == "require":
            raise ModelFileError(f"{src}: has no eigenvalue table (LAMA), so the generalised masses are unknown; "
                                 f"{pmap.path}: mass_normalisation is 'require' (write the OP2 with LAMA, "
                                 "PARAM,POST,-1, or use 'rescale' with checks.mass_kg)")
        notes.append("no eigenvalue table (LAMA): eigenvalues from the eigenvector table; generalised masses "
                     "unknown, shapes taken as mass-normalised (EIGRL NORM=MASS, NASTRAN's default)"
                     + ("" if pmap.expected_mass_kg is not None else "; checks.mass_kg would check it"))
        mg, kg = np.ones(nm), lam.copy()
    if np.any(mg <= 0):
        k = int(np.argmax(mg <= 0))
        raise ModelFileError(f"{src}: mode {int(raw['modes'][k])} has generalised mass {mg[k]:.6g}; it must be > 0")
    bad_k = np.abs(kg - lam * mg) > _TABLE_RTOL * np.maximum(np.abs(lam), w_thr**2) * mg
    if bad_k.any():
        k = int(np.argmax(bad_k))
        raise ModelFileError(f"{src}: eigenvalue table, mode {int(raw['modes'][k])}: generalised stiffness "
                             f"{kg[k]:.7g} is not eigenvalue x generalised mass = {lam[k] * mg[k]:.7g}")
    shapes = raw["shapes"]  # [modes x G x 6], file units, basic frame
    rescaled = bool(np.any(np.abs(mg - 1.0) > _TABLE_RTOL))
    if rescaled:
        if pmap.mass_normalisation == "require":
            k = int(np.argmax(np.abs(mg - 1.0)))
            raise ModelFileError(
                f"{src}: the modes are not mass-normalised (mode {int(raw['modes'][k])} has generalised mass "
                f"{mg[k]:.6g}); {pmap.path}: mass_normalisation is 'require' (use 'rescale', or NORM=MASS on EIGRL)")
        # exact: a shape scaled by 1/sqrt(m_gen) has generalised mass 1
        shapes = shapes / np.sqrt(mg)[:, None, None]
        notes.append(f"modes rescaled to unit generalised mass (generalised masses {mg.min():.4g} .. {mg.max():.4g})")
    # --- units: file -> SI; frame: basic -> body
    L = LENGTH_UNITS[pmap.length_unit]
    Mu = MASS_UNITS[pmap.mass_unit]
    t_scale, r_scale = L / math.sqrt(Mu), 1.0 / (L * math.sqrt(Mu))
    Rb = pmap.rotation
    tr = np.einsum("ij,mgj->mgi", Rb, shapes[:, :, :3]) * t_scale
    rr = np.einsum("ij,mgj->mgi", Rb, shapes[:, :, 3:]) * r_scale
    pos_basic = raw["positions"] * L
    pos_body = (pos_basic - pmap.origin_m) @ Rb.T
    gi = {int(g): i for i, g in enumerate(raw["grids"])}
    positions: dict[str, tuple[float, float, float]] = {}
    for s in pmap.points:
        pb = pos_body[gi[s.grid]]
        positions[s.name] = tuple(float(x) for x in pb)  # type: ignore[assignment]
        if s.position_m is not None:
            if not np.all(np.isfinite(pb)):
                notes.append(f"points.{s.name}.position_m not checked: no BDF coordinates")
            else:
                dist = float(np.linalg.norm(pb - np.asarray(s.position_m)))
                if dist > pmap.position_tolerance_m:
                    raise ModelFileError(
                        f"{pmap.path}: points.{s.name}.position_m = {list(s.position_m)} m, but grid {s.grid} is at "
                        f"{[round(float(x), 6) for x in pb]} m in the body frame ({dist:.4g} m apart; units.length = "
                        f"{pmap.length_unit!r}, frame: check them)")
    # --- the rigid-body mass: the units and normalisation check that needs no mass matrix
    f = np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)
    rigid = f < pmap.rigid_threshold_hz
    meta["rigid_modes"] = int(rigid.sum())
    why = ""  # why the rigid-body mass properties are not known
    if rigid.sum() != 6:
        why = f"it needs 6 rigid-body modes (found {int(rigid.sum())} below rigid_body.threshold_hz)"
    elif not np.all(np.isfinite(pos_body)):
        why = "it needs the BDF's grid coordinates"
    else:
        six = np.concatenate([tr, rr], axis=2)[rigid]  # [6 x G x 6]
        M6, resid = _rigid_mass(np.transpose(six, (1, 2, 0)), pos_body)
        mass = float(M6[0, 0])
        if mass > 0 and resid < 1e-3:
            S = -M6[:3, 3:] / mass
            cg = np.array([S[2, 1], S[0, 2], S[1, 0]])
            # parallel axes: the inertia about the CG from the one about the origin
            Jc = M6[3:, 3:] - mass * (float(cg @ cg) * np.eye(3) - np.outer(cg, cg))
            meta["rigid_body_mass_kg"] = mass
            meta["rigid_body_cg_m"] = cg.tolist()
            meta["rigid_body_inertia_cg_kgm2"] = Jc.tolist()
            if isinstance(pmap.rigid_damping_per_s, Mapping):
                # as the demo: the rigid modes become the CG translations and the rotations about the
                # principal axes, mass-normalised; they span the same motions, so only the per-axis
                # damping (which needs named axes) changes the model
                evals, evecs = principal_axes(Jc)
                basis = np.zeros((6, 6))
                basis[:3, :3] = np.eye(3) / math.sqrt(mass)
                basis[3:, 3:] = evecs / np.sqrt(evals)
                idx = np.flatnonzero(rigid)
                for g in range(pos_body.shape[0]):
                    new = rigid_transform(pos_body[g] - cg) @ basis  # [6 components x 6 modes]
                    tr[idx, g, :] = new[:3].T
                    rr[idx, g, :] = new[3:].T
                meta["rigid_body_principal_moments_kgm2"] = evals.tolist()
                notes.append("rigid-body modes replaced by the principal rigid motions about the CG "
                             f"({', '.join(RIGID_LABELS)}) for the per-axis damping")
        else:
            why = (f"the 6 rigid modes are not rigid motions at the named grids (fit residual {resid:.2g}; "
                   "name grids on a stiff part, or lower rigid_body.threshold_hz)")
    if why:
        notes.append(f"rigid-body mass not recovered: {why}")
    if isinstance(pmap.rigid_damping_per_s, Mapping) and why:
        raise ModelFileError(f"{pmap.path}: rigid_body.damping_per_s per axis needs the rigid-body mass "
                             f"properties, which are not known: {why}")
    if pmap.expected_mass_kg is not None:
        got = meta.get("rigid_body_mass_kg")
        if got is None:
            raise ModelFileError(f"{pmap.path}: checks.mass_kg = {pmap.expected_mass_kg:g} kg cannot be checked: "
                                 f"{why}")
        if abs(got / pmap.expected_mass_kg - 1) > pmap.mass_tolerance:
            raise ModelFileError(
                f"{src}: the rigid-body modes carry {got:.6g} kg, {pmap.path}: checks.mass_kg says "
                f"{pmap.expected_mass_kg:g} kg (tolerance {pmap.mass_tolerance:.0%}): units {pmap.length_unit!r}/"
                f"{pmap.mass_unit!r} (mass after WTMASS) or the normalisation are not what the map says")
    # --- DOF rows
    rows, dofs = [], []
    for s in pmap.points:
        g = gi[s.grid]
        for a in s.axes:
            k = _AXES.index(a)
            rows.append(tr[:, g, k] if k < 3 else rr[:, g, k - 3])
            dofs.append(f"{s.name}.{a}")
        if s.axial is not None:
            rows.append(tr[:, g, :] @ np.asarray(s.axial))
            dofs.append(f"{s.name}.axial")
    dup = [d for d in dofs if dofs.count(d) > 1]
    if dup:
        raise ModelFileError(f"{pmap.path}: DOF {dup[0]!r} is named twice")
    Phi = np.vstack(rows)
    keep = np.ones(nm, bool) if pmap.max_frequency_hz is None else f <= pmap.max_frequency_hz
    if not keep.any():
        raise ModelFileError(f"{pmap.path}: modes.max_frequency_hz = {pmap.max_frequency_hz:g} Hz keeps no mode "
                             f"(the first is at {f.min():.4g} Hz)")
    wt = meta.get("wtmass")
    if wt is not None and abs(wt - 1.0) > 1e-12:
        notes.append(f"the BDF sets PARAM,WTMASS = {wt:g}: units.mass ({pmap.mass_unit!r}) must be the unit of the "
                     "input mass times WTMASS (e.g. lbf-s^2/in for lbm inputs with WTMASS = 1/386.09)")
    meta.update(units={"length": pmap.length_unit, "mass": pmap.mass_unit}, rescaled_to_unit_mass=rescaled,
                modes_in_file=int(nm), modes_kept=int(keep.sum()))
    meta["notes"] = notes
    rd = np.full(nm, np.nan)
    if isinstance(pmap.rigid_damping_per_s, Mapping):
        rd[np.flatnonzero(rigid)] = [pmap.rigid_damping_per_s[k] for k in RIGID_LABELS]
    else:
        rd[rigid] = pmap.rigid_damping_per_s
    return NastranModes(frequencies_hz=f[keep], eigenvalues=lam[keep], mode_numbers=raw["modes"][keep],
                        shapes=Phi[:, keep], dofs=tuple(dofs), positions_m=positions, meta=meta,
                        rigid_damping_per_s=rd[keep])


def damping_ratios(pmap: PointsMap, frequencies_hz: np.ndarray, mode_numbers: np.ndarray) -> np.ndarray:
    """Modal damping ratio per mode from the map: per_mode, else the curve (linear, held at its ends), else ratio.

    Rigid-body modes (below the threshold) get NaN: they are damped per unit mass instead.
    """
    d = pmap.damping
    z = np.full(frequencies_hz.shape, np.nan)
    if "curve" in d:
        fc, zc = d["curve"]
        z = np.interp(frequencies_hz, fc, zc)
    elif "ratio" in d:
        z = np.full(frequencies_hz.shape, float(d["ratio"]))
    for k, m in enumerate(mode_numbers):
        if int(m) in d.get("per_mode", {}):
            z[k] = d["per_mode"][int(m)]
    elastic = frequencies_hz >= pmap.rigid_threshold_hz
    missing = elastic & ~np.isfinite(z)
    if missing.any():
        k = int(np.argmax(missing))
        raise ModelFileError(f"{pmap.path}: damping: mode {int(mode_numbers[k])} ({frequencies_hz[k]:.4g} Hz) "
                             "has no damping ratio (add damping.ratio or damping.curve, or a per_mode entry)")
    return np.where(elastic, z, np.nan)


def import_op2(op2: str | Path, pmap: PointsMap | str | Path, bdf: str | Path | None = None,
               subcase: int | None = None, name: str | None = None) -> NastranImport:
    """OP2 (+ BDF) and a points map -> the modal ROM (:class:`~hems_vibration.statespace.StateSpace`)."""
    pm = pmap if isinstance(pmap, PointsMap) else load_points_map(pmap)
    modes = read_op2_modes(op2, pm, bdf=bdf, subcase=subcase)
    zeta = damping_ratios(pm, modes.frequencies_hz, modes.mode_numbers)
    nm = name or pm.name or Path(op2).stem
    # rigid modes' ratio is unused by modal_model (they get the station-keeping spring and damping)
    ss = modal_model(modes.frequencies_hz, np.where(np.isfinite(zeta), zeta, 0.0), modes.shapes, modes.dofs,
                     name=nm, rigid_threshold_hz=pm.rigid_threshold_hz,
                     station_keeping_hz=pm.station_keeping_hz,
                     rigid_damping_per_s=np.where(np.isfinite(modes.rigid_damping_per_s),
                                                  modes.rigid_damping_per_s, 0.0),
                     src=str(op2))
    bdf_p = Path(bdf) if bdf is not None else pm.bdf
    prov = {
        "source": str(op2), "format": "NASTRAN SOL 103 OP2", "op2_sha256": _sha256(Path(op2)),
        "bdf": str(bdf_p) if bdf_p else None, "bdf_sha256": _sha256(bdf_p) if bdf_p else None,
        "points_map": pm.path, "points_map_sha256": _sha256(Path(pm.path)),
        "grids": {s.name: s.grid for s in pm.points},
        # body-frame positions (m) of the points, from the BDF: what a study could check its cabin against
        "point_positions_m": {k: list(v) for k, v in modes.positions_m.items() if all(map(math.isfinite, v))},
        "frequencies_hz": [float(x) for x in modes.frequencies_hz],
        "mode_numbers": [int(x) for x in modes.mode_numbers],
        "damping_ratios": [None if not np.isfinite(x) else float(x) for x in zeta],
        "rigid_body": {"threshold_hz": pm.rigid_threshold_hz, "station_keeping_hz": pm.station_keeping_hz,
                       "damping_per_s": (dict(pm.rigid_damping_per_s) if isinstance(pm.rigid_damping_per_s, Mapping)
                                         else pm.rigid_damping_per_s)},
        **{k: v for k, v in modes.meta.items() if k != "notes"},
    }
    return NastranImport(ss, modes, zeta, prov, tuple(modes.meta.get("notes", ())))


def load_op2_model(path: str | Path, points: str | Path | None = None, bdf: str | Path | None = None,
                   subcase: int | None = None, name: str | None = None) -> VehicleModelFile:
    """An OP2 as a vehicle model file (``model_files.load_model`` for ``.op2``).

    ``points``: the points map; default ``<stem>.points.yaml`` next to the OP2
    (how a study file names an OP2 directly).
    """
    p = Path(path)
    pm_path = Path(points) if points is not None else points_map_for(p)
    if not pm_path.is_file():
        raise ModelFileError(
            f"{p}: an OP2 needs its points map (NASTRAN grids -> point names, units, damping): "
            + (f"{pm_path} does not exist" if points is not None else
               f"put it next to the OP2 as {pm_path.name} or give --points MAP.yaml") + " (see docs/nastran.md)")
    imp = import_op2(p, pm_path, bdf=bdf, subcase=subcase, name=name)
    return VehicleModelFile(imp.model, str(p), imp.provenance, {})
