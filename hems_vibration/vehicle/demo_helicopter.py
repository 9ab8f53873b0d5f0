"""The documented generic demo helicopter: FE airframe -> reduced-order model.

The paper's vehicle model is proprietary; this is an honest stand-in whose
every number lives in ``config/vehicle/demo_helicopter.yaml`` with the reason
it is plausible (see ``docs/demo_helicopter.md``). Build steps:

1. a small 3-D frame FE model (:mod:`hems_vibration.vehicle.frame_fe`):
   cabin floor grid with the attachment points ``1L 1R`` (pilots) and
   ``2L .. 5R``, roof and MGB deck, side frames, nose, tail cone, tail boom,
   fin; main gearbox + rotor as one rigid body on four axial struts plus an
   anti-torque plate; lumped masses (engines, fuel, systems ...);
2. free-free modes of that model; the six rigid-body modes are replaced by
   exact geometric rigid modes about the centre of gravity (translations and
   rotations about the principal axes), given flight-mechanics-like damping
   and weak symmetric station-keeping springs (0.05 Hz) so the ROM is
   asymptotically stable and reciprocal;
3. elastic modes up to ``max_frequency_hz`` (50 Hz = 2 Nb/rev) with 1.5 %
   modal damping, plus residual vectors for every force input (static
   inertia-relief shapes orthogonalised into the basis, NASTRAN RESVEC-style,
   re-diagonalised into pseudo-modes above 50 Hz, same damping);
4. the modal model as a named :class:`~hems_vibration.statespace.StateSpace`
   (:mod:`hems_vibration.vehicle.modal`): velocity = s * displacement and
   acceleration = s^2 * displacement exactly, every output proper.

Axial quantities of a strut use one unit vector for both ends, pointing from
the airframe-side end (``strutN_af``) to the gearbox-side end (``strutN_gbx``):
``strutN:elongation = strutN_gbx.axial:disp - strutN_af.axial:disp`` and an
axial force input pushes its node along that vector.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.resources import data_path
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle import frame_fe as fe
from hems_vibration.vehicle.modal import modal_state_space

__all__ = [
    "AttachmentPoint",
    "Strut",
    "ModeInfo",
    "DemoFE",
    "DemoHelicopter",
    "default_config_path",
    "read_config",
    "build_fe",
    "build_demo_helicopter",
    "load_demo_helicopter",
    "demo_helicopter",
    "AXES3",
    "QUANTITY_UNITS",
]

AXES3 = ("x", "y", "z")
QUANTITY_UNITS = {"disp": "m", "vel": "m/s", "acc": "m/s^2"}
HUB_INPUTS = (("hub.fx", "x", "N"), ("hub.fy", "y", "N"), ("hub.fz", "z", "N"),
              ("hub.mx", "rx", "N m"), ("hub.my", "ry", "N m"), ("hub.mz", "rz", "N m"))
RIGID_LABELS = fe.RIGID_LABELS
CONFIG_RELATIVE = Path("vehicle") / "demo_helicopter.yaml"


# --------------------------------------------------------------------------- config

def default_config_path() -> Path:
    """``config/vehicle/demo_helicopter.yaml`` of the source tree, else the installed copy."""
    try:
        return data_path(Path("config") / CONFIG_RELATIVE)
    except FileNotFoundError as exc:
        raise InputError(f"demo helicopter configuration: {exc}") from None


def read_config(path: str | Path | None = None) -> tuple[dict, str]:
    """Parsed YAML mapping and the file name used in error messages."""
    p = Path(path) if path is not None else default_config_path()
    return yamlio.load_mapping(p, "vehicle configuration file"), str(p)


class _Cfg:
    """Typed access to a nested config mapping with errors naming file and field."""

    def __init__(self, data: Mapping, src: str, path: str = "") -> None:
        self.data, self.src, self.path = data, src, path

    def _where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise InputError(f"{self.src}: missing field {self._where(key)!r}")
            return default
        return self.data[key]

    def sub(self, key: str) -> _Cfg:
        v = self.raw(key)
        if not isinstance(v, dict):
            raise InputError(f"{self.src}: field {self._where(key)!r} must be a mapping, got {v!r}")
        return _Cfg(v, self.src, self._where(key))

    def num(self, key: str, default: Any = ..., positive: bool = False, nonneg: bool = False) -> float:
        v = self.raw(key, default)
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{self.src}: field {self._where(key)!r} must be a number, got {v!r}") from None
        if not np.isfinite(x) or (positive and x <= 0) or (nonneg and x < 0):
            need = "> 0" if positive else ">= 0" if nonneg else "finite"
            raise InputError(f"{self.src}: field {self._where(key)!r} must be {need}, got {v!r}")
        return x

    def vec(self, key: str, n: int = 3, default: Any = ...) -> np.ndarray:
        v = self.raw(key, default)
        try:
            a = np.asarray(v, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.size != n or not np.all(np.isfinite(a)):
            raise InputError(f"{self.src}: field {self._where(key)!r} must be a list of {n} numbers, got {v!r}")
        return a

    def err(self, key: str, msg: str) -> InputError:
        return InputError(f"{self.src}: field {self._where(key)!r}: {msg}")


# --------------------------------------------------------------------------- data types

@dataclass(frozen=True)
class AttachmentPoint:
    """Cabin floor attachment point: ``label`` (``"3L"``), FE node, position (m), row, side."""

    label: str
    node: str
    position: tuple[float, float, float]
    row: int
    side: str


@dataclass(frozen=True)
class Strut:
    """Main-gearbox strut.

    axis: unit vector from the airframe-side end to the gearbox-side end (both
    ends' axial DOFs use it); stiffness_n_per_m: axial stiffness K of the strut
    (the absorber is tuned for it).
    """

    name: str
    gbx_point: str
    af_point: str
    gbx_position: tuple[float, float, float]
    af_position: tuple[float, float, float]
    axis: tuple[float, float, float]
    stiffness_n_per_m: float
    length_m: float


@dataclass(frozen=True)
class ModeInfo:
    """One ROM mode: kind ``rigid`` | ``elastic`` | ``residual`` (RESVEC pseudo-mode)."""

    index: int
    kind: str
    frequency_hz: float
    damping_ratio: float
    description: str


@dataclass(frozen=True, eq=False)
class DemoFE:
    """The full FE model with the modal data the ROM is cut from (for checks).

    sensor_rows: displacement-type row per sensor DOF name (``"3L.z"``,
    ``"strut1_gbx.axial"``, ``"strut1:elongation"``), each ``(n_dof,)``;
    force_vectors: generalised load per input name (``"hub.fz"``, ``"3L.z:force"``).
    """

    frame: fe.FrameModel
    rigid_shapes: np.ndarray        # [n_dof x 6], mass-normalised
    rigid_omega2: np.ndarray        # (6,) station-keeping stiffness per unit modal mass
    rigid_damping: np.ndarray       # (6,) 1/s
    elastic_omega: np.ndarray       # (n_el,) rad/s, all elastic modes of the FE model
    elastic_shapes: np.ndarray      # [n_dof x n_el], mass-normalised
    damping_ratio: float
    sensor_rows: Mapping[str, np.ndarray]
    force_vectors: Mapping[str, np.ndarray]
    input_units: Mapping[str, str]
    mass_kg: float
    cg_m: np.ndarray
    inertia_kgm2: np.ndarray
    node_groups: Mapping[str, str] = field(default_factory=dict)

    def direct_freqresp(self, freqs_hz: Sequence[float] | np.ndarray, outputs: Sequence[str],
                        inputs: Sequence[str]) -> np.ndarray:
        """Full-model response by a direct solve ``(K + j w C - w^2 M) u = F`` at each frequency.

        Damping identical to the ROM's: station-keeping springs and rigid-body
        damping on the rigid modes, ``damping_ratio`` on *every* elastic mode.
        outputs: sensor names with a ``:disp|:vel|:acc`` suffix (``"3L.z:acc"``)
        or ``"strutN:elongation"``. Returns complex ``(n_freq, n_out, n_in)``.
        """
        M, K = self.frame.M, self.frame.K
        Mr = M @ self.rigid_shapes
        Me = M @ self.elastic_shapes
        Kt = K + Mr @ np.diag(self.rigid_omega2) @ Mr.T
        C = Mr @ np.diag(self.rigid_damping) @ Mr.T + Me @ np.diag(
            2 * self.damping_ratio * self.elastic_omega) @ Me.T
        F = np.column_stack([self.force_vectors[n] for n in inputs])
        rows, powers = [], []
        for name in outputs:
            base, _, kind = name.rpartition(":")
            if kind == "elongation":
                base, kind = name, "disp"
            if kind not in QUANTITY_UNITS or base not in self.sensor_rows:
                raise InputError(f"demo FE: unknown output {name!r}")
            rows.append(self.sensor_rows[base])
            powers.append({"disp": 0, "vel": 1, "acc": 2}[kind])
        S = np.vstack(rows)
        p = np.array(powers)
        out = np.empty((len(freqs_hz), len(outputs), len(inputs)), dtype=complex)
        for k, f in enumerate(np.asarray(freqs_hz, dtype=float)):
            w = 2 * np.pi * f
            U = np.linalg.solve(Kt + 1j * w * C - w * w * M, F)
            out[k] = ((1j * w) ** p)[:, None] * (S @ U)
        return out


@dataclass(frozen=True, eq=False)
class DemoHelicopter:
    """Demo helicopter ROM plus the geometry the layout and subject code needs.

    rom: nominal vehicle model (inputs/outputs per the naming contract);
    points: cabin attachment points in grid order (1L, 1R, 2L, ... 5R);
    struts: main-gearbox struts (axial stiffness for absorber tuning);
    tow_kg: take-off weight; airframe_mass_kg: mass of the FE model (TOW minus
    HEMS payload); nb_rev_hz: blade-passage frequency.
    """

    rom: StateSpace
    points: tuple[AttachmentPoint, ...]
    struts: tuple[Strut, ...]
    tow_kg: float
    airframe_mass_kg: float
    payload_kg: float
    cg_m: tuple[float, float, float]
    hub_position: tuple[float, float, float]
    n_blades: int
    rotor_speed_rpm: float
    nb_rev_hz: float
    gravity_m_s2: float
    modes: tuple[ModeInfo, ...]
    flight_condition: Mapping[str, Any]
    config_path: str
    fe: DemoFE | None = None
    #: FE shapes of the ROM's modes [n_dof x n_modes] (rigid, elastic, residual), with ``fe``
    modal_basis: np.ndarray | None = None

    def point(self, label: str) -> AttachmentPoint:
        for p in self.points:
            if p.label == label:
                return p
        raise InputError(f"demo helicopter has no attachment point {label!r} "
                         f"(points: {', '.join(p.label for p in self.points)})")

    @property
    def point_positions(self) -> dict[str, tuple[float, float, float]]:
        """Attachment point label -> (x, y, z) in m."""
        return {p.label: p.position for p in self.points}

    def strut(self, name: str) -> Strut:
        for s in self.struts:
            if s.name == name:
                return s
        raise InputError(f"demo helicopter has no strut {name!r}")


# --------------------------------------------------------------------------- FE build

def _section(c: _Cfg, materials: _Cfg) -> fe.Section:
    mat_name = c.raw("material")
    if not materials.has(str(mat_name)):
        raise c.err("material", f"unknown material {mat_name!r}")
    mat = materials.sub(str(mat_name))
    return fe.Section(
        E=mat.num("E_pa", positive=True), G=mat.num("G_pa", positive=True),
        A=c.num("A_m2", positive=True), Iy=c.num("I_h_m4", positive=True),
        Iz=c.num("I_v_m4", positive=True), J=c.num("J_m4", positive=True),
        mass_per_m=c.num("mass_per_m_kg", nonneg=True),
        polar_inertia_per_m=(c.num("polar_inertia_per_m_kgm") if c.has("polar_inertia_per_m_kgm") else None),
    )


def _inertia(c: _Cfg, key: str) -> tuple[tuple[float, float, float], ...]:
    if not c.has(key):
        return ((0.0, 0.0, 0.0),) * 3
    v = c.vec(key, 3)
    if np.any(v < 0):
        raise c.err(key, f"principal inertias must be >= 0, got {list(v)}")
    return tuple(tuple(r) for r in np.diag(v))


@dataclass
class _Build:
    nodes: dict[str, np.ndarray] = field(default_factory=dict)
    groups: dict[str, str] = field(default_factory=dict)
    beams: list[fe.Beam] = field(default_factory=list)
    springs: list[fe.AxialSpring] = field(default_factory=list)
    bushings: list[fe.Bushing] = field(default_factory=list)
    links: list[fe.RigidLink] = field(default_factory=list)
    masses: list[fe.PointMass] = field(default_factory=list)

    def node(self, name: str, xyz: Sequence[float], group: str, src: str) -> None:
        if name in self.nodes:
            raise InputError(f"{src}: node {name!r} defined twice")
        if "." in name:
            raise InputError(f"{src}: node name {name!r} must not contain '.'")
        self.nodes[name] = np.asarray(xyz, dtype=float)
        self.groups[name] = group


def _grid(b: _Build, g: _Cfg, prefix: str, stations: Mapping[str, float], sections: dict, src: str,
          group: str) -> None:
    """Nodes ``<prefix>_<station>_<line>`` with longitudinal and transverse members."""
    z = g.num("z_m")
    lines = g.sub("lines")
    per_station: dict[str, list[tuple[float, str]]] = {}
    for line in lines.data:
        lc = lines.sub(line)
        y = lc.num("y_m")
        sts = lc.raw("stations")
        if not isinstance(sts, list) or not sts:
            raise lc.err("stations", "must be a non-empty list of station names")
        sec = lc.raw("section", None)
        prev = None
        for st in sts:
            if st not in stations:
                raise lc.err("stations", f"unknown station {st!r}")
            name = f"{prefix}_{st}_{line}"
            b.node(name, (stations[st], y, z), group, src)
            per_station.setdefault(st, []).append((y, name))
            if prev is not None:
                if sec not in sections:
                    raise lc.err("section", f"unknown section {sec!r}")
                b.beams.append(fe.Beam(prev, name, sections[sec], name=f"{prev}-{name}"))
            prev = name
    trans = g.sub("transverse_sections")
    default = trans.raw("default", None)
    for st, members in per_station.items():
        sec = trans.raw(st, default)
        if sec is None or len(members) < 2:
            continue
        if sec not in sections:
            raise trans.err(st, f"unknown section {sec!r}")
        members.sort()
        for (_, a), (_, c) in zip(members[:-1], members[1:]):
            b.beams.append(fe.Beam(a, c, sections[sec], orientation=(0.0, 0.0, 1.0), name=f"{a}-{c}"))


def build_fe(config: Mapping, src: str = "<config>") -> tuple[DemoFE, dict]:
    """FE model, modal data and the named sensors/loads from a parsed configuration.

    Returns the :class:`DemoFE` and a dict of derived geometry (points, struts,
    hub, rotor, mass budget) for :func:`build_demo_helicopter`.
    """
    cfg = _Cfg(config, src)
    materials = cfg.sub("materials")
    sections = {n: _section(cfg.sub("sections").sub(n), materials) for n in cfg.sub("sections").data}
    geo = cfg.sub("geometry")
    stations = {k: geo.sub("stations_x_m").num(k) for k in geo.sub("stations_x_m").data}
    b = _Build()
    _grid(b, geo.sub("floor"), "F", stations, sections, src, "floor")
    _grid(b, geo.sub("roof"), "R", stations, sections, src, "roof")

    nodes_cfg = geo.sub("nodes")
    for name in nodes_cfg.data:
        nc = nodes_cfg.sub(name)
        b.node(name, nc.vec("xyz_m"), str(nc.raw("group")), src)

    def member_list(key: str) -> list:
        v = geo.raw(key, [])
        if not isinstance(v, list):
            raise geo.err(key, "must be a list")
        return v

    for i, m in enumerate(member_list("members")):
        if not (isinstance(m, list) and len(m) in (3, 4)):
            raise geo.err(f"members[{i}]", f"expected [node_a, node_b, section(, orientation)], got {m!r}")
        a, c, sec = m[0], m[1], m[2]
        for n in (a, c):
            if n not in b.nodes:
                raise geo.err(f"members[{i}]", f"unknown node {n!r}")
        if sec not in sections:
            raise geo.err(f"members[{i}]", f"unknown section {sec!r}")
        orient = tuple(float(x) for x in m[3]) if len(m) == 4 else None
        b.beams.append(fe.Beam(a, c, sections[sec], orientation=orient, name=f"{a}-{c}"))

    for i, post in enumerate(member_list("posts")):
        # vertical side-frame members between floor and roof at a station and side
        st, side, sec = post
        a, c = f"F_{st}_{side}", f"R_{st}_{side}"
        if a not in b.nodes or c not in b.nodes or sec not in sections:
            raise geo.err(f"posts[{i}]", f"bad post {post!r} (nodes {a}, {c}, section {sec})")
        b.beams.append(fe.Beam(a, c, sections[sec], orientation=(1.0, 0.0, 0.0), name=f"{a}-{c}"))

    # --- main gearbox + rotor: one rigid body on struts and an anti-torque plate
    gb = cfg.sub("gearbox")
    b.node("gbx", gb.vec("cg_m"), "pylon", src)
    b.masses.append(fe.PointMass("gbx", gb.num("mass_kg", positive=True), tuple(gb.vec("cg_m")),
                                 _inertia(gb, "inertia_kgm2"), name="main gearbox"))
    rotor = cfg.sub("rotor")
    hub = rotor.vec("hub_m")
    b.node("hub", hub, "pylon", src)
    b.links.append(fe.RigidLink("gbx", "hub"))
    b.masses.append(fe.PointMass("hub", rotor.num("mass_kg", positive=True), tuple(hub),
                                 _inertia(rotor, "inertia_kgm2"), name="main rotor"))
    struts: list[Strut] = []
    sc = gb.sub("struts")
    for sname in sc.data:
        s = sc.sub(sname)
        af_node = str(s.raw("af_node"))
        if af_node not in b.nodes:
            raise s.err("af_node", f"unknown node {af_node!r}")
        p_af = b.nodes[af_node]
        p_gbx = s.vec("gbx_end_m")
        k = s.num("stiffness_n_per_m", positive=True)
        gname, aname = f"{sname}_gbx", f"{sname}_af"
        b.node(gname, p_gbx, "pylon", src)
        b.node(aname, p_af, b.groups[af_node], src)
        b.links.append(fe.RigidLink("gbx", gname))
        b.links.append(fe.RigidLink(af_node, aname))
        b.springs.append(fe.AxialSpring(aname, gname, k, mass=s.num("mass_kg", 0.0, nonneg=True), name=sname))
        d = p_gbx - p_af
        L = float(np.linalg.norm(d))
        if L <= 0:
            raise s.err("gbx_end_m", "strut has zero length")
        struts.append(Strut(sname, gname, aname, tuple(p_gbx), tuple(p_af), tuple(d / L), k, L))
    if not struts:
        raise gb.err("struts", "at least one strut is needed")
    pl = gb.sub("anti_torque_plate")
    pl_node = str(pl.raw("af_node"))
    if pl_node not in b.nodes:
        raise pl.err("af_node", f"unknown node {pl_node!r}")
    b.node("plate_gbx", b.nodes[pl_node], "pylon", src)
    b.links.append(fe.RigidLink("gbx", "plate_gbx"))
    b.bushings.append(fe.Bushing("plate_gbx", pl_node, tuple(pl.vec("stiffness", 6)), name="anti-torque plate"))

    # --- lumped masses
    ml = cfg.raw("masses")
    if not isinstance(ml, list):
        raise cfg.err("masses", "must be a list")
    for i, item in enumerate(ml):
        if not isinstance(item, dict):
            raise cfg.err(f"masses[{i}]", f"must be a mapping, got {item!r}")
        unknown = set(item) - {"name", "kg", "cg_m", "nodes", "inertia_kgm2"}
        if unknown:
            raise cfg.err(f"masses[{i}]", f"unknown key(s) {sorted(map(str, unknown))} (quote names with commas)")
        mc = _Cfg(item, src, f"masses[{i}]")
        at = mc.raw("nodes")
        at = [at] if isinstance(at, str) else list(at)
        for n in at:
            if n not in b.nodes:
                raise mc.err("nodes", f"unknown node {n!r}")
        kg = mc.num("kg", positive=True)
        cgm = mc.vec("cg_m") if mc.has("cg_m") else None
        inertia = np.asarray(_inertia(mc, "inertia_kgm2")) / len(at)
        for n in at:
            pos = tuple(cgm) if cgm is not None else tuple(b.nodes[n])
            b.masses.append(fe.PointMass(n, kg / len(at), pos, tuple(map(tuple, inertia)),
                                         name=str(mc.raw("name", f"masses[{i}]"))))

    # --- attachment points (floor nodes named by their grid label)
    points: list[AttachmentPoint] = []
    apc = cfg.sub("attachment_points")
    for label in apc.data:
        a = apc.sub(label)
        node = str(a.raw("node"))
        if node not in b.nodes:
            raise a.err("node", f"unknown node {node!r}")
        side = str(a.raw("side"))
        if side not in ("L", "R"):
            raise a.err("side", f"must be 'L' or 'R', got {side!r}")
        if "." in label or ":" in label:
            raise apc.err(label, "point labels must not contain '.' or ':'")
        points.append(AttachmentPoint(str(label), node, tuple(float(x) for x in b.nodes[node]),
                                      int(a.num("row")), side))

    frame0 = fe.assemble(b.nodes, b.beams, b.springs, b.bushings, b.links, b.masses)
    mass, cg, J = fe.mass_properties(frame0)
    # the CG sensor/force point sits exactly at the model's centre of gravity
    cg_master = str(cfg.sub("cg_point").raw("master"))
    if cg_master not in b.nodes or cg_master in frame0.masters:
        raise cfg.sub("cg_point").err("master", f"must be an independent node, got {cg_master!r}")
    b.node("cg", cg, "sensor", src)
    b.links.append(fe.RigidLink(cg_master, "cg"))
    frame = fe.assemble(b.nodes, b.beams, b.springs, b.bushings, b.links, b.masses)

    # --- modes
    rom = cfg.sub("rom")
    zeta = rom.num("modal_damping_ratio", positive=True)
    f_sk = rom.num("station_keeping_hz", positive=True)
    rd = rom.sub("rigid_body_damping_per_s")
    rigid_damp = np.array([rd.num(k, positive=True) for k in RIGID_LABELS])

    import scipy.linalg  # on use: a model from the disk cache (models.cached_demo_helicopter) needs none
    lam, vec = scipy.linalg.eigh(frame.K, frame.M)
    lam_scale = float(np.abs(lam).max())
    n_zero = int(np.sum(lam < 1e-9 * lam_scale))
    f_first = np.sqrt(max(lam[min(6, lam.size - 1)], 0.0)) / (2 * np.pi)
    if n_zero != 6 or f_first < 0.5:
        raise InputError(
            f"{src}: the free-free FE model must have exactly 6 rigid-body modes, found {n_zero} "
            f"near-zero eigenvalues (7th mode at {f_first:.3g} Hz): a mechanism or a missing connection")
    el_omega = np.sqrt(lam[6:])
    el_shapes = vec[:, 6:]

    R = fe.rigid_body_modes(frame, cg)
    M6 = R.T @ frame.M @ R
    Jc = M6[3:, 3:]
    # the principal axes as roll, pitch, yaw by their dominant body axis
    evals, evecs = fe.principal_axes(Jc)
    rig = np.column_stack([R[:, :3] / np.sqrt(mass), (R[:, 3:] @ evecs) / np.sqrt(evals)])
    rig_w2 = np.full(6, (2 * np.pi * f_sk) ** 2)

    # --- sensors (displacement-type rows) and loads (their transposes: collocated)
    rows: dict[str, np.ndarray] = {}
    forces: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for name, ax, unit in HUB_INPUTS:
        forces[name] = frame.dof_row("hub", ax)
        units[name] = unit
    for p in [*points, AttachmentPoint("hub", "hub", tuple(hub), 0, ""),
              AttachmentPoint("cg", "cg", tuple(cg), 0, "")]:
        for ax in AXES3:
            rows[f"{p.label}.{ax}"] = frame.dof_row(p.node, ax)
            if p.label != "hub":
                forces[f"{p.label}.{ax}:force"] = rows[f"{p.label}.{ax}"]
                units[f"{p.label}.{ax}:force"] = "N"
    for s in struts:
        e = np.asarray(s.axis)
        rg, ra = frame.dof_row(s.gbx_point, e), frame.dof_row(s.af_point, e)
        rows[f"{s.gbx_point}.axial"] = rg
        rows[f"{s.af_point}.axial"] = ra
        rows[f"{s.name}:elongation"] = rg - ra
        for end, r in ((s.gbx_point, rg), (s.af_point, ra)):
            forces[f"{end}.axial:force"] = r
            units[f"{end}.axial:force"] = "N"

    demo_fe = DemoFE(frame=frame, rigid_shapes=rig, rigid_omega2=rig_w2, rigid_damping=rigid_damp,
                     elastic_omega=el_omega, elastic_shapes=el_shapes, damping_ratio=zeta,
                     sensor_rows=rows, force_vectors=forces, input_units=units,
                     mass_kg=mass, cg_m=cg, inertia_kgm2=J, node_groups=dict(b.groups))
    extra = dict(points=tuple(points), struts=tuple(struts), hub=tuple(float(x) for x in hub))
    return demo_fe, extra


# --------------------------------------------------------------------------- reduction

def _residual_vectors(dfe: DemoFE, kept: np.ndarray, F: np.ndarray, rank_tol: float = 1e-8
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Pseudo-modes (mass-normalised shapes, omega) spanning the static residual of loads ``F``.

    Inertia-relief static shapes of the elastic structure (rigid-body inertia
    loads removed), minus their components on the kept modes, M-orthonormalised
    with a rank check, then re-diagonalised.
    """
    M, K = dfe.frame.M, dfe.frame.K
    Phr = dfe.rigid_shapes
    Mr = M @ Phr
    P = F - Mr @ (Phr.T @ F)                       # self-equilibrated loads
    Ks = K + Mr @ Mr.T                             # regular; same elastic flexibility
    import scipy.linalg  # on use: a model from the disk cache (models.cached_demo_helicopter) needs none
    U = scipy.linalg.solve(Ks, P, assume_a="sym")
    for basis in (Phr, kept):
        U -= basis @ (basis.T @ (M @ U))
    U -= kept @ (kept.T @ (M @ U))                 # second pass: re-orthogonalise
    G = U.T @ M @ U
    g, V = np.linalg.eigh(0.5 * (G + G.T))
    keep = g > rank_tol * max(g.max(), 1e-300)
    W = U @ (V[:, keep] / np.sqrt(g[keep]))
    Kr = W.T @ K @ W
    w2, Z = np.linalg.eigh(0.5 * (Kr + Kr.T))
    return W @ Z, np.sqrt(np.maximum(w2, 0.0))


def _describe(dfe: DemoFE, phi: np.ndarray) -> str:
    """Short description of a mode from its kinetic-energy distribution."""
    fr = dfe.frame
    Mphi = fr.M @ phi
    indep = [n for n in fr.node_names if n not in fr.masters]
    ke_group: dict[str, float] = {}
    dir_group: dict[str, np.ndarray] = {}
    for k, n in enumerate(indep):
        sl = slice(6 * k, 6 * k + 6)
        e = phi[sl] * Mphi[sl]
        g = dfe.node_groups.get(n, "other")
        ke_group[g] = ke_group.get(g, 0.0) + float(e.sum())
        dir_group[g] = dir_group.get(g, np.zeros(6)) + e
    total = sum(ke_group.values())
    parts = sorted(ke_group.items(), key=lambda kv: -kv[1])
    names = {0: "fore-aft (x)", 1: "lateral (y)", 2: "vertical (z)", 3: "roll (rx)", 4: "pitch (ry)",
             5: "yaw (rz)"}
    out = []
    for g, e in parts[:2]:
        frac = e / total
        if frac < 0.15 and out:
            break
        d = dir_group[g]
        trans = d[:3]
        rot = d[3:]
        if g == "pylon" and rot.sum() > trans.sum():
            motion = names[3 + int(np.argmax(rot))]
        else:
            motion = names[int(np.argmax(trans))]
        out.append(f"{g.replace('_', ' ')} {motion} {100 * frac:.0f} %")
    return ", ".join(out)


def build_demo_helicopter(config: Mapping, src: str = "<config>", residual_vectors: bool | None = None,
                          keep_fe: bool = True,
                          select_elastic: Callable[[DemoFE], np.ndarray] | None = None) -> DemoHelicopter:
    """Build the demo helicopter from a parsed configuration (no caching).

    select_elastic: indices (into ``DemoFE.elastic_omega``) of the elastic
    modes to keep, instead of those below ``rom.max_frequency_hz``: a family
    of ROMs over flight conditions keeps the same physical modes at every
    condition (:mod:`hems_vibration.vehicle.demo_family` tracks them).
    """
    cfg = _Cfg(config, src)
    dfe, extra = build_fe(config, src)
    rom_cfg = cfg.sub("rom")
    f_max = rom_cfg.num("max_frequency_hz", positive=True)
    use_resvec = bool(rom_cfg.raw("residual_vectors", True)) if residual_vectors is None else residual_vectors
    zeta = dfe.damping_ratio

    sel = dfe.elastic_omega <= 2 * np.pi * f_max
    if select_elastic is not None:
        sel = np.asarray(select_elastic(dfe), dtype=int)
    kept_w, kept = dfe.elastic_omega[sel], dfe.elastic_shapes[:, sel]
    points: tuple[AttachmentPoint, ...] = extra["points"]
    struts: tuple[Strut, ...] = extra["struts"]

    input_names = [n for n, _, _ in HUB_INPUTS]
    input_names += [f"{p.label}.{ax}:force" for p in points for ax in AXES3]
    input_names += [f"cg.{ax}:force" for ax in AXES3]
    input_names += [f"{end}.axial:force" for s in struts for end in (s.gbx_point, s.af_point)]
    F = np.column_stack([dfe.force_vectors[n] for n in input_names])

    if use_resvec:
        res_shapes, res_w = _residual_vectors(dfe, kept, F)
    else:
        res_shapes, res_w = np.zeros((F.shape[0], 0)), np.zeros(0)

    Phi = np.column_stack([dfe.rigid_shapes, kept, res_shapes])
    omega2 = np.concatenate([dfe.rigid_omega2, kept_w**2, res_w**2])
    damp = np.concatenate([dfe.rigid_damping, 2 * zeta * kept_w, 2 * zeta * res_w])

    out_names: list[str] = []
    out_units: list[str] = []
    out_rows: list[np.ndarray] = []
    kinds: list[str] = []
    for label in [p.label for p in points] + ["hub", "cg"]:
        for q, unit in QUANTITY_UNITS.items():
            for ax in AXES3:
                out_names.append(f"{label}.{ax}:{q}")
                out_units.append(unit)
                out_rows.append(dfe.sensor_rows[f"{label}.{ax}"])
                kinds.append(q)
    for s in struts:
        for end in (s.gbx_point, s.af_point):
            for q in ("disp", "vel"):
                out_names.append(f"{end}.axial:{q}")
                out_units.append(QUANTITY_UNITS[q])
                out_rows.append(dfe.sensor_rows[f"{end}.axial"])
                kinds.append(q)
    for s in struts:
        out_names.append(f"{s.name}:elongation")
        out_units.append("m")
        out_rows.append(dfe.sensor_rows[f"{s.name}:elongation"])
        kinds.append("disp")

    S = np.vstack(out_rows)
    name = str(cfg.raw("name", "demo_helicopter"))
    rom = modal_state_space(omega2, damp, Phi.T @ F, S @ Phi, kinds, input_names,
                            [dfe.input_units[n] for n in input_names], out_names, out_units, name=name)

    modes: list[ModeInfo] = []
    for k, lbl in enumerate(RIGID_LABELS):
        w0 = np.sqrt(dfe.rigid_omega2[k])
        modes.append(ModeInfo(k + 1, "rigid", float(w0 / (2 * np.pi)), float(dfe.rigid_damping[k] / (2 * w0)),
                              f"rigid-body {lbl} (station-keeping spring, damping {dfe.rigid_damping[k]:g} 1/s)"))
    for k in range(kept.shape[1]):
        modes.append(ModeInfo(len(modes) + 1, "elastic", float(kept_w[k] / (2 * np.pi)), zeta,
                              _describe(dfe, kept[:, k])))
    for k in range(res_shapes.shape[1]):
        modes.append(ModeInfo(len(modes) + 1, "residual", float(res_w[k] / (2 * np.pi)), zeta,
                              "residual-vector pseudo-mode"))

    mb = cfg.sub("mass_budget")
    payload = mb.raw("payload")
    if not isinstance(payload, list) or not payload:
        raise mb.err("payload", "must be a non-empty list of {item, kg}")
    payload_kg = sum(_Cfg(p, src, f"mass_budget.payload[{i}]").num("kg", nonneg=True)
                     for i, p in enumerate(payload))
    rot = cfg.sub("rotor")
    n_blades = int(rot.num("n_blades", positive=True))
    rpm = rot.num("speed_rpm", positive=True)
    fc = cfg.raw("flight_condition", {})
    return DemoHelicopter(
        rom=rom, points=points, struts=struts, tow_kg=mb.num("tow_kg", positive=True),
        airframe_mass_kg=dfe.mass_kg, payload_kg=float(payload_kg),
        cg_m=tuple(float(x) for x in dfe.cg_m), hub_position=extra["hub"], n_blades=n_blades,
        rotor_speed_rpm=rpm, nb_rev_hz=n_blades * rpm / 60.0,
        gravity_m_s2=mb.num("gravity_m_s2", 9.80665, positive=True), modes=tuple(modes),
        flight_condition=dict(fc) if isinstance(fc, dict) else {}, config_path=src,
        fe=dfe if keep_fe else None, modal_basis=Phi if keep_fe else None)


@functools.lru_cache(maxsize=8)
def _cached(path: str, residual_vectors: bool | None) -> DemoHelicopter:
    data, src = read_config(path)
    return build_demo_helicopter(data, src, residual_vectors=residual_vectors)


def load_demo_helicopter(config_path: str | Path | None = None,
                         residual_vectors: bool | None = None) -> DemoHelicopter:
    """Demo helicopter from its YAML (default ``config/vehicle/demo_helicopter.yaml``), cached per file."""
    path = Path(config_path) if config_path is not None else default_config_path()
    return _cached(str(path.resolve()), residual_vectors)


def demo_helicopter(config_path: str | Path | None = None) -> StateSpace:
    """Nominal ROM of the demo helicopter (cached)."""
    return load_demo_helicopter(config_path).rom
