"""Parametric vehicle models: a family of modal LTI ROMs on a grid of flight-condition parameters.

The paper's vehicle model is parametric: the matrices A, B, C, D of a
generic configuration are interpolated from linear models evaluated on a
grid of parameters (rotor speed, advance ratio, weight, c.g. position ...).
This module holds such a family for *modal* ROMs, the form the project's
vehicle models take (:func:`hems_vibration.vehicle.modal.modal_state_space`:
states ``[q; q']``, ``A = [[0, I], [-W, -Dq]]``, ``B = [0; Bq]``, output rows
``disp | vel | acc`` of displacement-type mode-shape rows ``Co``).

Consistent coordinates
    Interpolating matrices entry by entry is only meaningful if state ``k``
    is the same physical mode at every grid point. Eigen-solvers return modes
    sorted by frequency with arbitrary signs, and modes cross as parameters
    change. :func:`align_family` therefore tracks the modes of every grid
    point by the modal assurance criterion (MAC) against an already aligned
    neighbour, walking outwards from a reference grid point: an optimal
    one-to-one assignment (:func:`scipy.optimize.linear_sum_assignment` on
    the MAC matrix) fixes the order, the sign of the dot product with the
    neighbour's shape fixes the sign. The shape vector of a mode is its
    output row entries ``Co[:, k]`` followed by its input entries
    ``Bq[k, :]`` (mass-normalised shapes at the model's ports). A matched
    MAC below ``min_mac`` is an error naming the grid point and the mode: a
    grid too coarse to follow the modes.

What is interpolated (and why)
    Multilinear interpolation on the grid of the modal quantities
    ``omega^2``, damping rate ``2 zeta omega``, ``Bq`` and ``Co``; the state
    space is then assembled from them. ``A``, ``B`` and the ``disp``/``vel``
    rows of ``C`` are linear in those quantities, so they *are* the
    entrywise multilinear interpolation of the grid models' matrices. The
    ``acc`` rows (``-Co W``, ``-Co Dq``) and ``D = Co Bq`` are products;
    building them from the interpolated factors keeps ``acc = s^2 disp``
    exactly and the model stable (convex combinations of positive
    ``omega^2`` and damping rates) at every query, which entrywise
    interpolation of those rows would only give to first order. At a grid
    point every weight but one is exactly zero, so the family returns that
    grid point's (aligned) model to round-off.

A query outside the grid is an :class:`~hems_vibration.errors.InputError`
naming the parameter, the value and the range.

File format (npz + YAML sidecar, like :mod:`hems_vibration.vehicle.model_files`)
    ``<stem>.npz``: ``axis_<k>`` (grid values of parameter k), ``omega2``
    ``[*grid, n_modes]``, ``damping_rate`` ``[*grid, n_modes]``,
    ``input_shapes`` ``[*grid, n_modes, n_inputs]``, ``output_shapes``
    ``[*grid, n_outputs, n_modes]``, ``tracking_mac`` ``[*grid, n_modes]``
    (float64, bit-exact round trip); ``<stem>.yaml``: format, name,
    parameters (name, unit, values), ports (name, unit, kind), the reference
    grid point, provenance and the SHA-256 of the ``.npz``.
"""

from __future__ import annotations

import datetime as _dt
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.modal import KINDS, modal_state_space
from hems_vibration.vehicle.model_files import ModelFileError, _plain, _sha256

__all__ = [
    "FORMAT",
    "ModalROM",
    "Parameter",
    "ParametricModel",
    "modal_rom_from_state_space",
    "mac_matrix",
    "align_family",
    "save_parametric",
    "load_parametric",
]

FORMAT = "hems_vibration/parametric_modal/1"


# --------------------------------------------------------------------------- one modal ROM

@dataclass(frozen=True, eq=False)
class ModalROM:
    """A modal LTI ROM: ``q'' + diag(damping_rate) q' + diag(omega2) q = input_shapes u``.

    omega2: ``(n_modes,)`` rad^2/s^2; damping_rate: ``(n_modes,)`` 1/s;
    input_shapes: ``[n_modes x n_inputs]`` generalised force per unit input;
    output_shapes: ``[n_outputs x n_modes]`` displacement-type row per output;
    output_kinds: ``disp | vel | acc`` per output; names and units of the ports.
    """

    omega2: np.ndarray
    damping_rate: np.ndarray
    input_shapes: np.ndarray
    output_shapes: np.ndarray
    output_kinds: tuple[str, ...]
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    name: str = ""

    @property
    def n_modes(self) -> int:
        return int(np.asarray(self.omega2).size)

    def state_space(self, name: str | None = None) -> StateSpace:
        return modal_state_space(self.omega2, self.damping_rate, self.input_shapes, self.output_shapes,
                                 self.output_kinds, self.inputs, self.input_units, self.outputs,
                                 self.output_units, name=self.name if name is None else name)

    def shape_vectors(self) -> np.ndarray:
        """``[n_outputs + n_inputs x n_modes]``: each mode's entries at the outputs, then the inputs."""
        return np.vstack([np.asarray(self.output_shapes), np.asarray(self.input_shapes).T])

    def reordered(self, order: np.ndarray, signs: np.ndarray) -> ModalROM:
        """Modes taken in ``order`` and multiplied by ``signs`` (+-1): same transfer function."""
        o, s = np.asarray(order, dtype=int), np.asarray(signs, dtype=float)
        return ModalROM(np.asarray(self.omega2)[o], np.asarray(self.damping_rate)[o],
                        s[:, None] * np.asarray(self.input_shapes)[o], np.asarray(self.output_shapes)[:, o] * s,
                        self.output_kinds, self.inputs, self.input_units, self.outputs, self.output_units,
                        self.name)


def modal_rom_from_state_space(ss: StateSpace, rtol: float = 1e-9, src: str | None = None) -> ModalROM:
    """Modal data of a state space in the form of :func:`~hems_vibration.vehicle.modal.modal_state_space`.

    Checks the block structure (``A = [[0, I], [-W, -Dq]]`` with diagonal W, Dq,
    ``B = [0; Bq]``) and classifies each output row: ``disp`` (no velocity
    part), ``vel`` (no displacement part, no feed-through), else ``acc``
    (``Co = -C_disp / omega^2``, verified against the velocity part and D).
    Anything else is an InputError naming the model and the block.
    """
    where = src or f"model {ss.name!r}"
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    if n % 2:
        raise InputError(f"{where}: {n} states is odd; a modal ROM has states [q; q']")
    nm = n // 2
    scale = max(float(np.abs(A).max()), 1.0)
    w2 = -np.diag(A[nm:, :nm]).copy()
    dr = -np.diag(A[nm:, nm:]).copy()
    want_A = np.zeros_like(A)
    want_A[:nm, nm:] = np.eye(nm)
    want_A[nm:, :nm] = -np.diag(w2)
    want_A[nm:, nm:] = -np.diag(dr)
    if np.abs(A - want_A).max() > rtol * scale:
        raise InputError(f"{where}: A is not of the modal form [[0, I], [-diag(omega^2), -diag(2 zeta omega)]]")
    if np.any(w2 <= 0) or np.any(dr <= 0):
        raise InputError(f"{where}: modal stiffness and damping must be > 0 (station-keeping springs on "
                         f"rigid-body modes), got min omega^2 {w2.min():.3g}, min damping rate {dr.min():.3g}")
    b_scale = max(float(np.abs(B).max()), 1e-300)
    if np.abs(B[:nm]).max(initial=0.0) > rtol * b_scale:
        raise InputError(f"{where}: B must be [0; Bq] (inputs act on the modal accelerations only)")
    Bq = B[nm:].copy()
    Co = np.zeros((C.shape[0], nm))
    kinds: list[str] = []
    for i in range(C.shape[0]):
        cd, cv, d = C[i, :nm], C[i, nm:], D[i]
        row_scale = max(float(np.abs(C[i]).max()), 1e-300)
        if np.abs(cv).max(initial=0.0) <= rtol * row_scale and np.abs(d).max(initial=0.0) == 0.0:
            kinds.append("disp")
            Co[i] = cd
        elif np.abs(cd).max(initial=0.0) <= rtol * row_scale and np.abs(d).max(initial=0.0) == 0.0:
            kinds.append("vel")
            Co[i] = cv
        else:
            co = -cd / w2
            ok_v = np.abs(cv + co * dr).max(initial=0.0) <= rtol * row_scale
            d_scale = max(float(np.abs(d).max(initial=0.0)), float(np.abs(co).max(initial=0.0)) * b_scale, 1e-300)
            ok_d = np.abs(d - co @ Bq).max(initial=0.0) <= rtol * d_scale
            if not (ok_v and ok_d):
                raise InputError(f"{where}: output {ss.outputs[i]!r} is neither a displacement, a velocity nor "
                                 f"an acceleration row of a modal model")
            kinds.append("acc")
            Co[i] = co
    return ModalROM(w2, dr, Bq, Co, tuple(kinds), tuple(ss.inputs), tuple(ss.input_units), tuple(ss.outputs),
                    tuple(ss.output_units), ss.name)


# --------------------------------------------------------------------------- mode tracking

def mac_matrix(a: np.ndarray, b: np.ndarray, weight: np.ndarray | None = None) -> np.ndarray:
    """Modal assurance criterion ``(a_i' W b_j)^2 / ((a_i' W a_i) (b_j' W b_j))`` of the columns of a, b.

    weight: symmetric positive (semi-)definite W, e.g. a mass matrix; identity if None.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    Wb = b if weight is None else np.asarray(weight) @ b
    Wa = a if weight is None else np.asarray(weight) @ a
    num = (a.T @ Wb) ** 2
    den = np.outer(np.sum(a * Wa, axis=0), np.sum(b * Wb, axis=0))
    return num / np.maximum(den, 1e-300)


def _neighbour_towards(idx: tuple[int, ...], ref: tuple[int, ...]) -> tuple[int, ...]:
    """The grid neighbour one step closer to ``ref`` (first differing axis)."""
    for k, (i, r) in enumerate(zip(idx, ref)):
        if i != r:
            out = list(idx)
            out[k] += 1 if r > i else -1
            return tuple(out)
    return idx


@dataclass(frozen=True)
class Parameter:
    """One flight-condition parameter of a family: name, unit, strictly increasing grid values."""

    name: str
    unit: str
    values: tuple[float, ...]
    description: str = ""

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if v.ndim != 1 or v.size < 1 or not np.all(np.isfinite(v)):
            raise InputError(f"parameter {self.name!r}: grid values must be a non-empty list of finite numbers")
        if v.size > 1 and np.any(np.diff(v) <= 0):
            raise InputError(f"parameter {self.name!r}: grid values must be strictly increasing, got {list(v)}")
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    @property
    def range(self) -> tuple[float, float]:
        return self.values[0], self.values[-1]


def align_family(models: Mapping[tuple[int, ...], ModalROM] | np.ndarray, shape: Sequence[int],
                 reference: Sequence[int] | None = None, min_mac: float = 0.8,
                 tracking: Mapping[tuple[int, ...], np.ndarray] | None = None,
                 weight: np.ndarray | None = None, checked: Sequence[int] | None = None,
                 ) -> tuple[dict[tuple[int, ...], ModalROM], dict[tuple[int, ...], np.ndarray]]:
    """Track and sign-align the modes of every grid point against the reference point.

    models: grid index tuple -> ModalROM (same ports and mode count everywhere);
    reference: grid index whose mode order and signs define the state
    coordinates (default: the first grid point). Grid points are visited in
    order of their index distance from the reference; each is matched to its
    neighbour one step closer to the reference (already aligned), so modes are
    followed across the grid even when they change a lot from end to end.
    tracking: optional shape vectors per grid point ``[n_dof x n_modes]`` in
    the models' mode order (e.g. full FE mode shapes, which tell modes apart
    far better than the few port DOFs), with an optional MAC ``weight``
    (e.g. a mass matrix); default: :meth:`ModalROM.shape_vectors`.
    checked: mode indices (reference order) that must reach ``min_mac``
    (default all); the others (e.g. residual-vector pseudo-modes, static
    shapes with no physical identity) are matched as well as they can be.
    Returns the aligned models and the matched MAC per grid point and mode
    (reference order; 1.0 at the reference).
    """
    shape = tuple(int(s) for s in shape)
    ref = tuple(int(r) for r in (reference if reference is not None else (0,) * len(shape)))
    if len(ref) != len(shape) or any(not 0 <= r < s for r, s in zip(ref, shape)):
        raise InputError(f"parametric model: reference grid index {ref} is outside the grid {shape}")
    grid = list(itertools.product(*(range(s) for s in shape)))
    missing = [g for g in grid if g not in models]
    if missing:
        raise InputError(f"parametric model: no model for grid point(s) {missing[:5]}")
    base = models[ref]
    for g in grid:
        m = models[g]
        if m.n_modes != base.n_modes:
            raise InputError(f"parametric model: grid point {g} has {m.n_modes} modes, the reference {ref} has "
                             f"{base.n_modes} (every grid point needs the same modes)")
        for what in ("inputs", "input_units", "outputs", "output_units", "output_kinds"):
            if tuple(getattr(m, what)) != tuple(getattr(base, what)):
                raise InputError(f"parametric model: grid point {g} has other {what.replace('_', ' ')} "
                                 f"than the reference {ref}")
    def vectors(g: tuple[int, ...]) -> np.ndarray:
        if tracking is None:
            return models[g].shape_vectors()
        v = np.asarray(tracking[g], dtype=float)
        if v.ndim != 2 or v.shape[1] != base.n_modes:
            raise InputError(f"parametric model: tracking vectors of grid point {g} have shape {v.shape}, "
                             f"expected [n_dof x {base.n_modes}]")
        return v

    aligned: dict[tuple[int, ...], ModalROM] = {ref: base}
    aligned_vec: dict[tuple[int, ...], np.ndarray] = {ref: vectors(ref)}
    worst: dict[tuple[int, ...], np.ndarray] = {ref: np.ones(base.n_modes)}
    chk = np.arange(base.n_modes) if checked is None else np.asarray(checked, dtype=int)
    for g in sorted(grid, key=lambda g: (sum(abs(a - b) for a, b in zip(g, ref)), g)):
        if g == ref:
            continue
        va, vb = aligned_vec[_neighbour_towards(g, ref)], vectors(g)
        mac = mac_matrix(va, vb, weight)
        from scipy.optimize import linear_sum_assignment  # on use: scipy.optimize is 0.15 s to import

        rows, cols = linear_sum_assignment(-mac)
        order = cols[np.argsort(rows)]
        matched = mac[np.arange(base.n_modes), order]
        k = int(chk[np.argmin(matched[chk])]) if chk.size else 0
        if chk.size and matched[k] < min_mac:
            raise InputError(
                f"parametric model: mode {k + 1} of grid point {g} matches its neighbour's only with MAC "
                f"{matched[k]:.3f} < {min_mac} (grid too coarse to track the modes?)")
        dots = np.sum(va * (vb[:, order] if weight is None else np.asarray(weight) @ vb[:, order]), axis=0)
        signs = np.where(dots < 0, -1.0, 1.0)
        aligned[g] = models[g].reordered(order, signs)
        aligned_vec[g] = vb[:, order] * signs
        worst[g] = matched
    return aligned, worst


# --------------------------------------------------------------------------- the family

@dataclass(frozen=True, eq=False)
class ParametricModel:
    """A family of aligned modal ROMs on a rectangular grid, multilinearly interpolated.

    parameters: grid axes; omega2 ``[*grid, n_modes]``, damping_rate
    ``[*grid, n_modes]``, input_shapes ``[*grid, n_modes, n_inputs]``,
    output_shapes ``[*grid, n_outputs, n_modes]`` (aligned coordinates);
    reference: grid index that defines mode order and signs; tracking_mac:
    ``[*grid, n_modes]`` MAC of each mode with its match at the neighbour it
    was tracked from (1.0 at the reference).
    """

    name: str
    parameters: tuple[Parameter, ...]
    omega2: np.ndarray
    damping_rate: np.ndarray
    input_shapes: np.ndarray
    output_shapes: np.ndarray
    output_kinds: tuple[str, ...]
    inputs: tuple[str, ...]
    input_units: tuple[str, ...]
    outputs: tuple[str, ...]
    output_units: tuple[str, ...]
    reference: tuple[int, ...]
    tracking_mac: np.ndarray
    provenance: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_models(cls, parameters: Sequence[Parameter], models: Mapping[tuple[int, ...], StateSpace | ModalROM],
                    name: str = "parametric_model", reference: Sequence[int] | None = None, min_mac: float = 0.8,
                    provenance: Mapping[str, Any] | None = None,
                    tracking: Mapping[tuple[int, ...], np.ndarray] | None = None,
                    weight: np.ndarray | None = None, checked: Sequence[int] | None = None) -> ParametricModel:
        """Family from one model per grid index (StateSpace in modal form, or ModalROM).

        tracking, weight, checked: mode-tracking vectors, MAC weight, modes held to ``min_mac``
        (see :func:`align_family`).
        """
        params = tuple(parameters)
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise InputError(f"parametric model: parameter names must be unique, got {names}")
        shape = tuple(len(p.values) for p in params)
        roms = {tuple(g): (m if isinstance(m, ModalROM) else modal_rom_from_state_space(m, src=f"grid point {g}"))
                for g, m in models.items()}
        extra = [g for g in roms if len(g) != len(shape) or any(not 0 <= i < s for i, s in zip(g, shape))]
        if extra:
            raise InputError(f"parametric model: grid index {extra[0]} is outside the grid {shape}")
        aligned, worst = align_family(roms, shape, reference, min_mac,
                                      None if tracking is None else {tuple(g): v for g, v in tracking.items()},
                                      weight, checked)
        ref = tuple(reference) if reference is not None else (0,) * len(shape)
        base = aligned[ref]
        grid = list(itertools.product(*(range(s) for s in shape)))

        def stack(attr: str) -> np.ndarray:
            first = np.asarray(getattr(base, attr), dtype=float)
            out = np.empty(shape + first.shape)
            for g in grid:
                out[g] = getattr(aligned[g], attr)
            return out

        mac = np.empty(shape + (base.n_modes,))
        for g in grid:
            mac[g] = worst[g]
        return cls(name, params, stack("omega2"), stack("damping_rate"), stack("input_shapes"),
                   stack("output_shapes"), tuple(base.output_kinds), tuple(base.inputs), tuple(base.input_units),
                   tuple(base.outputs), tuple(base.output_units), ref, mac, dict(provenance or {}))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(p.values) for p in self.parameters)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def _weights(self, condition: Mapping[str, float]) -> list[tuple[tuple[int, ...], float]]:
        """(grid index, weight) of the multilinear interpolation at ``condition``."""
        unknown = set(condition) - set(self.parameter_names)
        if unknown:
            raise InputError(f"parametric model {self.name!r}: unknown parameter(s) {sorted(unknown)} "
                             f"(parameters: {', '.join(self.parameter_names)})")
        per_axis: list[list[tuple[int, float]]] = []
        for p in self.parameters:
            if p.name not in condition:
                raise InputError(f"parametric model {self.name!r}: parameter {p.name!r} ({p.unit}) is missing "
                                 f"from the condition (grid {p.range[0]:g} .. {p.range[1]:g} {p.unit})")
            try:
                x = float(condition[p.name])
            except (TypeError, ValueError):
                raise InputError(f"parametric model {self.name!r}: parameter {p.name!r} must be a number, "
                                 f"got {condition[p.name]!r}") from None
            v = np.asarray(p.values)
            if not np.isfinite(x) or x < v[0] or x > v[-1]:
                raise InputError(f"parametric model {self.name!r}: {p.name} = {x:g} {p.unit} is outside the grid "
                                 f"range [{v[0]:g}, {v[-1]:g}] {p.unit}")
            if v.size == 1:
                per_axis.append([(0, 1.0)])
                continue
            i = int(np.clip(np.searchsorted(v, x, side="right") - 1, 0, v.size - 2))
            t = (x - v[i]) / (v[i + 1] - v[i])
            # exact zeros make a grid-point query return that grid point's model bit for bit
            per_axis.append([(j, w) for j, w in ((i, 1.0 - t), (i + 1, t)) if w != 0.0])
        out = []
        for combo in itertools.product(*per_axis):
            out.append((tuple(j for j, _ in combo), float(np.prod([w for _, w in combo]))))
        return out

    def modal_at(self, condition: Mapping[str, float]) -> ModalROM:
        """Interpolated modal ROM at ``condition`` (parameter name -> value in its unit)."""
        ws = self._weights(condition)

        def mix(arr: np.ndarray) -> np.ndarray:
            acc = None
            for g, w in ws:
                term = arr[g] if w == 1.0 else w * arr[g]
                acc = term.copy() if acc is None else acc + term
            return acc

        return ModalROM(mix(self.omega2), mix(self.damping_rate), mix(self.input_shapes), mix(self.output_shapes),
                        self.output_kinds, self.inputs, self.input_units, self.outputs, self.output_units,
                        self.name)

    def model_at(self, condition: Mapping[str, float], name: str | None = None) -> StateSpace:
        """Interpolated state space at ``condition``."""
        if name is None:
            name = self.name + "@" + ",".join(f"{k}={float(condition[k]):g}" for k in self.parameter_names
                                              if k in condition)
        return self.modal_at(condition).state_space(name)

    def grid_model(self, index: Sequence[int]) -> StateSpace:
        """The aligned model of grid point ``index``."""
        g = tuple(int(i) for i in index)
        return ModalROM(self.omega2[g], self.damping_rate[g], self.input_shapes[g], self.output_shapes[g],
                        self.output_kinds, self.inputs, self.input_units, self.outputs, self.output_units,
                        self.name).state_space(f"{self.name}@{g}")

    def grid_condition(self, index: Sequence[int]) -> dict[str, float]:
        return {p.name: p.values[int(i)] for p, i in zip(self.parameters, index)}


# --------------------------------------------------------------------------- files

_ARRAYS = ("omega2", "damping_rate", "input_shapes", "output_shapes")


def save_parametric(path: str | Path, family: ParametricModel, overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``<stem>.npz`` (grid and modal arrays) and ``<stem>.yaml`` (names, units, metadata)."""
    p = Path(path)
    npz = p.with_suffix(".npz")
    side = npz.with_suffix(".yaml")
    for f in (npz, side):
        if f.exists() and not overwrite:
            raise InputError(f"{f}: already exists (pass overwrite=True to replace it)")
    npz.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"axis_{k}": np.asarray(par.values, dtype=np.float64) for k, par in enumerate(family.parameters)}
    arrays.update({a: np.asarray(getattr(family, a), dtype=np.float64) for a in _ARRAYS})
    arrays["tracking_mac"] = np.asarray(family.tracking_mac, dtype=np.float64)
    with npz.open("wb") as fh:
        np.savez(fh, **arrays)
    prov = {"created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "created_by": "hems_vibration.vehicle.parametric.save_parametric"}
    prov.update(dict(family.provenance))
    meta = {
        "format": FORMAT,
        "name": family.name,
        "n_modes": int(family.omega2.shape[-1]),
        "arrays": {"file": npz.name, "sha256": _sha256(npz)},
        "parameters": [{"name": par.name, "unit": par.unit, "values": list(par.values),
                        "description": par.description} for par in family.parameters],
        "reference_grid_index": list(family.reference),
        "inputs": [{"name": n, "unit": u} for n, u in zip(family.inputs, family.input_units)],
        "outputs": [{"name": n, "unit": u, "kind": k}
                    for n, u, k in zip(family.outputs, family.output_units, family.output_kinds)],
        "provenance": _plain(prov),
    }
    side.write_text(yaml.safe_dump(meta, sort_keys=False, allow_unicode=True))
    return npz, side


def load_parametric(path: str | Path) -> ParametricModel:
    """Load a family written by :func:`save_parametric` (arrays bit-exact; sidecar checked)."""
    npz = Path(path)
    if npz.suffix == ".yaml":
        npz = npz.with_suffix(".npz")
    side = npz.with_suffix(".yaml")
    if not npz.is_file():
        raise ModelFileError(f"{npz}: no such parametric model file")
    if not side.is_file():
        raise ModelFileError(f"{npz}: sidecar {side.name} with the parameters, names and units is missing")
    meta = yamlio.load_mapping(side, "parametric model sidecar", error=ModelFileError)
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{side}: field 'format' must be {FORMAT!r}, got {meta.get('format')!r}")
    want_sha = (meta.get("arrays") or {}).get("sha256")
    if want_sha is not None and want_sha != _sha256(npz):
        raise ModelFileError(f"{side}: arrays.sha256 does not match {npz.name} (sidecar of another model?)")
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:
        raise ModelFileError(f"{npz}: cannot read the arrays: {exc}") from None
    plist = meta.get("parameters")
    if not isinstance(plist, list) or not plist:
        raise ModelFileError(f"{side}: field 'parameters' must be a non-empty list of {{name, unit, values}}")
    params = []
    for k, e in enumerate(plist):
        if not isinstance(e, dict) or "name" not in e or "unit" not in e:
            raise ModelFileError(f"{side}: parameters[{k}] needs 'name' and 'unit'")
        ax = arrays.get(f"axis_{k}")
        if ax is None:
            raise ModelFileError(f"{npz}: array axis_{k} (grid of parameter {e['name']!r}) is missing")
        if "values" in e and not np.array_equal(np.asarray(e["values"], dtype=float), ax):
            raise ModelFileError(f"{side}: parameters[{k}].values differ from {npz.name}:axis_{k}")
        try:
            params.append(Parameter(str(e["name"]), str(e["unit"]), tuple(ax), str(e.get("description", ""))))
        except InputError as exc:
            raise ModelFileError(f"{side}: {exc}") from None
    shape = tuple(len(p.values) for p in params)

    def ports(key: str, with_kind: bool) -> tuple[list[str], list[str], list[str]]:
        lst = meta.get(key)
        if not isinstance(lst, list):
            raise ModelFileError(f"{side}: field {key!r} must be a list of {{name, unit}}")
        names, units, kinds = [], [], []
        for k, e in enumerate(lst):
            if not isinstance(e, dict) or "name" not in e or "unit" not in e:
                raise ModelFileError(f"{side}: {key}[{k}] needs 'name' and 'unit'")
            names.append(str(e["name"]))
            units.append(str(e["unit"]))
            if with_kind:
                if e.get("kind") not in KINDS:
                    raise ModelFileError(f"{side}: {key}[{k}] ({e['name']!r}) kind must be one of {KINDS}, "
                                         f"got {e.get('kind')!r}")
                kinds.append(str(e["kind"]))
        return names, units, kinds

    inputs, iu, _ = ports("inputs", False)
    outputs, ou, ok = ports("outputs", True)
    for a in (*_ARRAYS, "tracking_mac"):
        if a not in arrays:
            raise ModelFileError(f"{npz}: array {a} is missing")
        if arrays[a].dtype != np.float64 or not np.all(np.isfinite(arrays[a])):
            raise ModelFileError(f"{npz}: array {a} must be finite float64")
    nm = arrays["omega2"].shape[-1] if arrays["omega2"].ndim else -1
    want = {"omega2": shape + (nm,), "damping_rate": shape + (nm,), "input_shapes": shape + (nm, len(inputs)),
            "output_shapes": shape + (len(outputs), nm), "tracking_mac": shape + (nm,)}
    for a, w in want.items():
        if arrays[a].shape != w:
            raise ModelFileError(f"{npz}: array {a} has shape {arrays[a].shape}, expected {w} "
                                 f"(grid {shape}, {nm} modes, {len(inputs)} inputs, {len(outputs)} outputs)")
    if np.any(arrays["omega2"] <= 0) or np.any(arrays["damping_rate"] <= 0):
        raise ModelFileError(f"{npz}: omega2 and damping_rate must be > 0 at every grid point (stable model)")
    try:
        ref = tuple(int(i) for i in meta.get("reference_grid_index") or (0,) * len(shape))
    except (TypeError, ValueError):
        ref = ()
    if len(ref) != len(shape) or any(not 0 <= r < n for r, n in zip(ref, shape)):
        raise ModelFileError(f"{side}: field 'reference_grid_index' must be a grid index within {shape}, "
                             f"got {meta.get('reference_grid_index')!r}")
    return ParametricModel(str(meta.get("name") or npz.stem), tuple(params), arrays["omega2"],
                           arrays["damping_rate"], arrays["input_shapes"], arrays["output_shapes"], tuple(ok),
                           tuple(inputs), tuple(iu), tuple(outputs), tuple(ou), ref, arrays["tracking_mac"],
                           dict(meta.get("provenance") or {}))
