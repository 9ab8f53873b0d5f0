"""Small 3-D finite-element frame models: beams, springs, rigid links, lumped masses.

Nodes carry 6 DOF each (``x y z rx ry rz``, global REP 103 axes, SI units).
Elements:

- :class:`Beam`: 2-node Euler–Bernoulli frame element (axial, torsion, two
  bending planes), consistent mass matrix;
- :class:`AxialSpring`: spring along the line between two nodes (a strut:
  axial stiffness only), optional mass split onto its ends;
- :class:`Bushing`: 6x6 diagonal spring between two *coincident* nodes in
  global axes (coincidence keeps it invariant under rigid motion);
- :class:`RigidLink`: slave node moving rigidly with a master node
  (``u_s = u_m + theta_m x (p_s - p_m)``, ``theta_s = theta_m``), eliminated
  by a transformation ``u_all = T u``;
- :class:`PointMass`: mass (and inertia about its own centre of gravity) at a
  point rigidly carried by a node.

:func:`assemble` returns a :class:`FrameModel` with the stiffness and mass
matrices on the independent DOFs. Pure numpy; no damping here (modal damping
is added by the reduction).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hems_vibration.errors import InputError

__all__ = [
    "AXES",
    "RIGID_LABELS",
    "Section",
    "Beam",
    "AxialSpring",
    "Bushing",
    "RigidLink",
    "PointMass",
    "FrameModel",
    "assemble",
    "beam_local_stiffness",
    "beam_local_mass",
    "beam_rotation",
    "skew",
    "rigid_transform",
    "rigid_body_modes",
    "mass_properties",
    "principal_axes",
]

AXES = ("x", "y", "z", "rx", "ry", "rz")
#: rigid-body modes about the centre of gravity: translations, then rotations about the principal axes
RIGID_LABELS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Section:
    """Beam cross-section and material.

    E, G: Young's and shear moduli (Pa); A: area (m^2); Iy, Iz: second moments
    about the local y and z axes (m^4); J: torsion constant (m^4);
    mass_per_m: distributed mass (kg/m, structural plus smeared non-structural);
    polar_inertia_per_m: torsional mass moment per length (kg m); ``None`` =
    ``mass_per_m (Iy + Iz) / A`` (mass at the section's own radius of gyration).
    """

    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float
    mass_per_m: float
    polar_inertia_per_m: float | None = None

    def ip_per_m(self) -> float:
        if self.polar_inertia_per_m is not None:
            return float(self.polar_inertia_per_m)
        return float(self.mass_per_m * (self.Iy + self.Iz) / self.A)


@dataclass(frozen=True)
class Beam:
    """Frame element from node ``a`` to node ``b``.

    orientation: a vector (global) in the local x-y plane, not parallel to the
    element; ``None`` picks global z (or global y for a vertical element).
    """

    a: str
    b: str
    section: Section
    orientation: tuple[float, float, float] | None = None
    name: str = ""


@dataclass(frozen=True)
class AxialSpring:
    """Spring of axial stiffness ``stiffness`` (N/m) along the line ``a`` -> ``b``."""

    a: str
    b: str
    stiffness: float
    mass: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class Bushing:
    """Diagonal 6x6 spring (N/m, N m/rad; global axes) between coincident nodes."""

    a: str
    b: str
    stiffness: tuple[float, float, float, float, float, float]
    name: str = ""


@dataclass(frozen=True)
class RigidLink:
    master: str
    slave: str


@dataclass(frozen=True)
class PointMass:
    """``mass`` (kg) with centre of gravity at ``position`` (m), carried rigidly by ``node``.

    inertia: 3x3 inertia tensor about the item's own centre of gravity (kg m^2),
    global axes.
    """

    node: str
    mass: float
    position: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 3
    name: str = ""


def skew(r: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(r) @ v == np.cross(r, v)``."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rigid_transform(r: np.ndarray) -> np.ndarray:
    """6x6 map from a node's (u, theta) to the motion of a point at offset ``r``."""
    T = np.eye(6)
    T[:3, 3:] = -skew(np.asarray(r, dtype=float))
    return T


def beam_rotation(pa: np.ndarray, pb: np.ndarray, orientation: Sequence[float] | None) -> tuple[np.ndarray, float]:
    """Rows = local x, y, z axes in global coordinates; and the element length."""
    d = np.asarray(pb, float) - np.asarray(pa, float)
    L = float(np.linalg.norm(d))
    if L <= 0.0:
        raise InputError("beam of zero length")
    ex = d / L
    if orientation is None:
        v = np.array([0.0, 0.0, 1.0]) if abs(ex[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
    else:
        v = np.asarray(orientation, dtype=float)
    ez = np.cross(ex, v)
    nz = np.linalg.norm(ez)
    if nz < 1e-6 * np.linalg.norm(v):
        raise InputError(f"beam orientation {tuple(v)} is parallel to the element axis {tuple(ex)}")
    ez /= nz
    ey = np.cross(ez, ex)
    return np.vstack([ex, ey, ez]), L


def beam_local_stiffness(s: Section, L: float) -> np.ndarray:
    """12x12 Euler–Bernoulli frame stiffness in local axes (DOFs u v w rx ry rz per node)."""
    k = np.zeros((12, 12))
    ea, gj = s.E * s.A / L, s.G * s.J / L
    k[np.ix_([0, 6], [0, 6])] = ea * np.array([[1, -1], [-1, 1]])
    k[np.ix_([3, 9], [3, 9])] = gj * np.array([[1, -1], [-1, 1]])
    # bending in the local x-y plane (v, rz)
    a = s.E * s.Iz / L**3
    kb = a * np.array([[12, 6 * L, -12, 6 * L],
                       [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                       [-12, -6 * L, 12, -6 * L],
                       [6 * L, 2 * L**2, -6 * L, 4 * L**2]])
    k[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = kb
    # bending in the local x-z plane (w, ry): ry = -dw/dx flips the coupling signs
    a = s.E * s.Iy / L**3
    kb = a * np.array([[12, -6 * L, -12, -6 * L],
                       [-6 * L, 4 * L**2, 6 * L, 2 * L**2],
                       [-12, 6 * L, 12, 6 * L],
                       [-6 * L, 2 * L**2, 6 * L, 4 * L**2]])
    k[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = kb
    return k


def beam_local_mass(s: Section, L: float) -> np.ndarray:
    """12x12 consistent mass matrix in local axes."""
    m = np.zeros((12, 12))
    mt = s.mass_per_m * L
    m[np.ix_([0, 6], [0, 6])] = mt / 6.0 * np.array([[2, 1], [1, 2]])
    it = s.ip_per_m() * L
    m[np.ix_([3, 9], [3, 9])] = it / 6.0 * np.array([[2, 1], [1, 2]])
    c = mt / 420.0
    mb = c * np.array([[156, 22 * L, 54, -13 * L],
                       [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                       [54, 13 * L, 156, -22 * L],
                       [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    m[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = mb
    mb = c * np.array([[156, -22 * L, 54, 13 * L],
                       [-22 * L, 4 * L**2, -13 * L, -3 * L**2],
                       [54, -13 * L, 156, 22 * L],
                       [13 * L, -3 * L**2, 22 * L, 4 * L**2]])
    m[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = mb
    return m


@dataclass(frozen=True, eq=False)
class FrameModel:
    """Assembled frame model.

    node_names: all nodes (independent and slaves); positions [nodes x 3] (m).
    K, M: stiffness (N/m ...) and mass (kg ...) on the independent DOFs
    ``[n_dof x n_dof]``; T: ``[6 nodes x n_dof]`` map from independent DOFs to
    all nodal DOFs; dof_labels: ``"<node>.<axis>"`` per independent DOF.
    """

    node_names: tuple[str, ...]
    positions: np.ndarray
    K: np.ndarray
    M: np.ndarray
    T: np.ndarray
    dof_labels: tuple[str, ...]
    masters: Mapping[str, str] = field(default_factory=dict)
    _index: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index.update({n: i for i, n in enumerate(self.node_names)})

    @property
    def n_dof(self) -> int:
        return self.K.shape[0]

    def node_index(self, node: str) -> int:
        try:
            return self._index[node]
        except KeyError:
            raise InputError(f"frame model has no node {node!r}") from None

    def position(self, node: str) -> np.ndarray:
        return self.positions[self.node_index(node)]

    def node_rows(self, node: str) -> np.ndarray:
        """``[6 x n_dof]``: the node's (u, theta) as a function of the independent DOFs."""
        i = self.node_index(node)
        return self.T[6 * i:6 * i + 6]

    def dof_row(self, node: str, axis: str | Sequence[float]) -> np.ndarray:
        """``(n_dof,)`` row giving one nodal DOF (``"z"``, ``"ry"``) or a translation along a vector."""
        rows = self.node_rows(node)
        if isinstance(axis, str):
            if axis not in AXES:
                raise InputError(f"unknown axis {axis!r} (use one of {', '.join(AXES)})")
            return rows[AXES.index(axis)].copy()
        e = np.asarray(axis, dtype=float)
        return e @ rows[:3]


def assemble(
    nodes: Mapping[str, Sequence[float]],
    beams: Sequence[Beam] = (),
    springs: Sequence[AxialSpring] = (),
    bushings: Sequence[Bushing] = (),
    links: Sequence[RigidLink] = (),
    masses: Sequence[PointMass] = (),
) -> FrameModel:
    """Assemble K and M, then eliminate rigid-link slaves (one level: masters are independent)."""
    names = tuple(nodes)
    if len(set(names)) != len(names):
        raise InputError("frame model: duplicate node names")
    pos = np.array([np.asarray(nodes[n], dtype=float) for n in names]).reshape(len(names), 3)
    idx = {n: i for i, n in enumerate(names)}

    def ni(node: str, what: str) -> int:
        try:
            return idx[node]
        except KeyError:
            raise InputError(f"frame model: {what} refers to unknown node {node!r}") from None

    N = len(names)
    Ka = np.zeros((6 * N, 6 * N))
    Ma = np.zeros((6 * N, 6 * N))

    def add(mat: np.ndarray, blocks: Sequence[int], sub: np.ndarray) -> None:
        dofs = np.concatenate([np.arange(6 * b, 6 * b + 6) for b in blocks])
        mat[np.ix_(dofs, dofs)] += sub

    for bm in beams:
        ia, ib = ni(bm.a, f"beam {bm.name or bm.a + '-' + bm.b}"), ni(bm.b, "beam")
        try:
            R, L = beam_rotation(pos[ia], pos[ib], bm.orientation)
        except InputError as exc:
            raise InputError(f"frame model: beam {bm.a}-{bm.b}: {exc}") from None
        Tb = np.kron(np.eye(4), R)
        add(Ka, (ia, ib), Tb.T @ beam_local_stiffness(bm.section, L) @ Tb)
        add(Ma, (ia, ib), Tb.T @ beam_local_mass(bm.section, L) @ Tb)

    for sp in springs:
        ia, ib = ni(sp.a, f"spring {sp.name}"), ni(sp.b, f"spring {sp.name}")
        d = pos[ib] - pos[ia]
        L = np.linalg.norm(d)
        if L <= 0:
            raise InputError(f"frame model: axial spring {sp.name or sp.a + '-' + sp.b} has zero length")
        e = d / L
        kk = np.zeros((12, 12))
        ee = sp.stiffness * np.outer(e, e)
        kk[0:3, 0:3], kk[0:3, 6:9], kk[6:9, 0:3], kk[6:9, 6:9] = ee, -ee, -ee, ee
        add(Ka, (ia, ib), kk)
        if sp.mass:
            for i in (ia, ib):
                Ma[6 * i:6 * i + 3, 6 * i:6 * i + 3] += 0.5 * sp.mass * np.eye(3)

    for bu in bushings:
        ia, ib = ni(bu.a, f"bushing {bu.name}"), ni(bu.b, f"bushing {bu.name}")
        if np.linalg.norm(pos[ia] - pos[ib]) > 1e-9:
            raise InputError(f"frame model: bushing {bu.name or bu.a + '-' + bu.b} joins non-coincident nodes")
        kd = np.diag(np.asarray(bu.stiffness, dtype=float))
        add(Ka, (ia, ib), np.block([[kd, -kd], [-kd, kd]]))

    for pm in masses:
        i = ni(pm.node, f"mass {pm.name}")
        r = np.asarray(pm.position, dtype=float) - pos[i]
        m6 = np.zeros((6, 6))
        m6[:3, :3] = pm.mass * np.eye(3)
        m6[3:, 3:] = np.asarray(pm.inertia, dtype=float)
        To = rigid_transform(r)
        Ma[6 * i:6 * i + 6, 6 * i:6 * i + 6] += To.T @ m6 @ To

    masters: dict[str, str] = {}
    for lk in links:
        ni(lk.master, "rigid link")
        ni(lk.slave, "rigid link")
        if lk.slave in masters:
            raise InputError(f"frame model: node {lk.slave!r} is the slave of two rigid links")
        masters[lk.slave] = lk.master
    for s, m in masters.items():
        if m in masters:
            raise InputError(f"frame model: rigid link master {m!r} of {s!r} is itself a slave")

    indep = [n for n in names if n not in masters]
    col = {n: 6 * k for k, n in enumerate(indep)}
    T = np.zeros((6 * N, 6 * len(indep)))
    for n in names:
        i = idx[n]
        if n in masters:
            m = masters[n]
            T[6 * i:6 * i + 6, col[m]:col[m] + 6] = rigid_transform(pos[i] - pos[idx[m]])
        else:
            T[6 * i:6 * i + 6, col[n]:col[n] + 6] = np.eye(6)
    K = T.T @ Ka @ T
    M = T.T @ Ma @ T
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)
    labels = tuple(f"{n}.{a}" for n in indep for a in AXES)
    return FrameModel(node_names=names, positions=pos, K=K, M=M, T=T, dof_labels=labels, masters=masters)


def rigid_body_modes(model: FrameModel, about: Sequence[float]) -> np.ndarray:
    """``[n_dof x 6]``: unit translations x, y, z and unit rotations about x, y, z through ``about``."""
    about = np.asarray(about, dtype=float)
    indep = [n for n in model.node_names if n not in model.masters]
    R = np.zeros((model.n_dof, 6))
    for k, n in enumerate(indep):
        r = model.position(n) - about
        R[6 * k:6 * k + 6, :] = rigid_transform(r)
    return R


def mass_properties(model: FrameModel) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass (kg), centre of gravity (m) and inertia tensor about it (kg m^2), from M."""
    R0 = rigid_body_modes(model, np.zeros(3))
    M6 = R0.T @ model.M @ R0
    m = float(M6[0, 0])
    if m <= 0:
        raise InputError("frame model has no mass")
    # M6[:3, 3:] = -m skew(cg)  =>  cg from its entries
    S = -M6[:3, 3:] / m
    cg = np.array([S[2, 1], S[0, 2], S[1, 0]])
    Rc = rigid_body_modes(model, cg)
    J = (Rc.T @ model.M @ Rc)[3:, 3:]
    return m, cg, J


def principal_axes(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) (kg m^2) and axes (3 x 3, columns) of an inertia tensor, as roll, pitch, yaw.

    Each axis is put in the place of the body axis (x, y, z) it is dominated by,
    when that assignment is one-to-one (else eigh's ascending order stays), and
    turned to point along that body axis's positive direction.
    """
    evals, evecs = np.linalg.eigh(np.asarray(J, dtype=float))
    dominant = [int(np.argmax(np.abs(evecs[:, k]))) for k in range(3)]
    if sorted(dominant) == [0, 1, 2]:
        perm = np.argsort(dominant)
        evecs, evals = evecs[:, perm], evals[perm]
    for k in range(3):
        if evecs[k, k] < 0:
            evecs[:, k] *= -1
    return evals, evecs
