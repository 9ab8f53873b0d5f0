"""Named, unit-carrying continuous-time state-space models.

``x' = A x + B u``, ``y = C x + D u`` with ``A [n x n]``, ``B [n x m]``,
``C [p x n]``, ``D [p x m]``. Every input and output has a unique name
(``"3L.z:acc"``, ``"hub.fz"``) and a unit string (``"m/s^2"``, ``"N"``).

Frequency responses are evaluated through an eigendecomposition of ``A``
computed once per model (cached on the instance); when the eigenvector
matrix is ill-conditioned (defective or nearly defective ``A``) the response
falls back to a complex Schur form, where each frequency costs one
triangular solve instead of a dense LU.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from hems_vibration.errors import InputError

__all__ = [
    "StateSpace",
    "UnstableModelError",
    "MODAL_COND_LIMIT",
    "as_name_tuple",
]

#: Eigenvector condition number (after balancing) above which the modal form
#: is not trusted and the Schur form is used. The modal form's relative
#: round-off is at most about cond(V) * eps (usually far less): 1e10 bounds it
#: near 1e-6 while keeping models that are stiff but diagonalisable (a vehicle
#: with a patient's stretcher FE attached reaches ~1e7) on the fast path; a
#: defective A (Jordan block) has cond(V) ~ 1e16 and always falls back.
MODAL_COND_LIMIT = 1.0e10


class UnstableModelError(InputError):
    """A model that must be asymptotically stable has a pole with Re >= 0."""


def as_name_tuple(names: str | Iterable[str] | None, what: str) -> tuple[str, ...] | None:
    """Normalise a name or a sequence of names to a tuple (``None`` passes through)."""
    if names is None:
        return None
    if isinstance(names, str):
        return (names,)
    out = tuple(names)
    for n in out:
        if not isinstance(n, str):
            raise InputError(f"{what}: names must be strings, got {n!r}")
    return out


def _as_matrix(value: object, label: str, model: str) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim != 2:
        raise InputError(f"state space {model!r}: {label} must be 2-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(
            f"state space {model!r}: {label}[{bad[0]}, {bad[1]}] = {arr[tuple(bad)]} is not finite"
        )
    arr.setflags(write=False)
    return arr


def _check_names(names: tuple[str, ...], label: str, model: str) -> None:
    seen: set[str] = set()
    for n in names:
        if not isinstance(n, str) or not n:
            raise InputError(f"state space {model!r}: {label} contains an invalid name {n!r}")
        if n in seen:
            raise InputError(f"state space {model!r}: {label} name {n!r} is not unique")
        seen.add(n)


@dataclass(frozen=True, eq=False)
class _ModalForm:
    """Cached decomposition of A: either diagonal (modal) or complex Schur."""

    kind: str  # "modal" | "schur" | "empty"
    eigvals: np.ndarray  # (n,) complex
    left: np.ndarray  # modal: V; schur: Z   (n, n) complex
    right: np.ndarray  # modal: V^-1; schur: Z^H   (n, n) complex
    tri: np.ndarray | None = None  # schur: upper-triangular T
    cond: float = 1.0


@dataclass(frozen=True, eq=False)
class StateSpace:
    """Continuous-time LTI model with named, unit-carrying ports.

    Arrays are copied to read-only float arrays on construction.
    ``eq=False``: two models compare equal only if they are the same object.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]
    name: str = ""
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nm = self.name
        A = _as_matrix(self.A, "A", nm)
        B = _as_matrix(self.B, "B", nm)
        C = _as_matrix(self.C, "C", nm)
        D = _as_matrix(self.D, "D", nm)
        n = A.shape[0]
        if A.shape != (n, n):
            raise InputError(f"state space {nm!r}: A must be square, got shape {A.shape}")
        m = len(tuple(self.inputs))
        p = len(tuple(self.outputs))
        for label, arr, want in (("B", B, (n, m)), ("C", C, (p, n)), ("D", D, (p, m))):
            if arr.shape != want:
                raise InputError(
                    f"state space {nm!r}: {label} has shape {arr.shape}, expected {want} "
                    f"(n_states={n}, n_inputs={m}, n_outputs={p})"
                )
        inputs = tuple(self.inputs)
        outputs = tuple(self.outputs)
        iu = tuple(self.input_units)
        ou = tuple(self.output_units)
        _check_names(inputs, "inputs", nm)
        _check_names(outputs, "outputs", nm)
        if len(iu) != m:
            raise InputError(f"state space {nm!r}: {len(iu)} input units for {m} inputs")
        if len(ou) != p:
            raise InputError(f"state space {nm!r}: {len(ou)} output units for {p} outputs")
        for label, units in (("input_units", iu), ("output_units", ou)):
            for u in units:
                if not isinstance(u, str):
                    raise InputError(f"state space {nm!r}: {label} entry {u!r} is not a string")
        for attr, val in (
            ("A", A), ("B", B), ("C", C), ("D", D), ("inputs", inputs), ("outputs", outputs),
            ("input_units", iu), ("output_units", ou), ("name", str(nm)),
        ):
            object.__setattr__(self, attr, val)

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def __repr__(self) -> str:
        return (
            f"StateSpace(name={self.name!r}, n_states={self.n_states}, "
            f"inputs={len(self.inputs)}, outputs={len(self.outputs)})"
        )

    # ------------------------------------------------------------------ names
    def input_index(self, names: str | Iterable[str]) -> np.ndarray:
        """Column indices of the named inputs, in the order given."""
        return self._index(as_name_tuple(names, "inputs") or (), self.inputs, "input")

    def output_index(self, names: str | Iterable[str]) -> np.ndarray:
        """Row indices of the named outputs, in the order given."""
        return self._index(as_name_tuple(names, "outputs") or (), self.outputs, "output")

    def _index(self, names: tuple[str, ...], pool: tuple[str, ...], kind: str) -> np.ndarray:
        lookup = self._cache.get(kind + "_lookup")
        if lookup is None:
            lookup = {n: i for i, n in enumerate(pool)}
            self._cache[kind + "_lookup"] = lookup
        idx = np.empty(len(names), dtype=np.intp)
        for k, n in enumerate(names):
            i = lookup.get(n)
            if i is None:
                avail = ", ".join(pool[:12]) + (" ..." if len(pool) > 12 else "")
                raise InputError(
                    f"state space {self.name!r} has no {kind} named {n!r} (available: {avail})"
                )
            idx[k] = i
        return idx

    def has_input(self, name: str) -> bool:
        return name in self.inputs

    def has_output(self, name: str) -> bool:
        return name in self.outputs

    def select(
        self,
        outputs: str | Sequence[str] | None = None,
        inputs: str | Sequence[str] | None = None,
    ) -> StateSpace:
        """Sub-model with the named outputs and inputs (``None`` keeps all), order as given.

        The states are kept unchanged; a cached eigendecomposition is shared.
        """
        out_names = as_name_tuple(outputs, "outputs")
        in_names = as_name_tuple(inputs, "inputs")
        oi = np.arange(self.n_outputs) if out_names is None else self.output_index(out_names)
        ii = np.arange(self.n_inputs) if in_names is None else self.input_index(in_names)
        sub = StateSpace(
            A=self.A,
            B=self.B[:, ii],
            C=self.C[oi, :],
            D=self.D[np.ix_(oi, ii)],
            inputs=tuple(self.inputs[i] for i in ii),
            outputs=tuple(self.outputs[i] for i in oi),
            input_units=tuple(self.input_units[i] for i in ii),
            output_units=tuple(self.output_units[i] for i in oi),
            name=self.name,
        )
        if "modal" in self._cache:
            sub._cache["modal"] = self._cache["modal"]
        return sub

    def renamed(
        self,
        name: str | None = None,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
    ) -> StateSpace:
        """Same dynamics with new model/port names (units kept)."""
        new = StateSpace(
            self.A, self.B, self.C, self.D,
            inputs=tuple(inputs) if inputs is not None else self.inputs,
            outputs=tuple(outputs) if outputs is not None else self.outputs,
            input_units=self.input_units,
            output_units=self.output_units,
            name=self.name if name is None else name,
        )
        if "modal" in self._cache:
            new._cache["modal"] = self._cache["modal"]
        return new

    # --------------------------------------------------------------- spectra
    @property
    def modal_form(self) -> _ModalForm:
        """Eigendecomposition of A (or complex Schur fallback), computed once."""
        mf = self._cache.get("modal")
        if mf is None:
            mf = _decompose(self.A)
            self._cache["modal"] = mf
        return mf

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (rad/s), complex, shape (n,)."""
        return self.modal_form.eigvals

    def freqresp(self, freqs_hz: float | Sequence[float] | np.ndarray, method: str = "modal") -> np.ndarray:
        """Frequency response G(j 2 pi f), complex, shape (n_freq, n_outputs, n_inputs).

        ``method="modal"`` (default): one eigendecomposition, cached, then
        O(n) per frequency — the fast path for many frequencies. ``"dense"``:
        a balanced LU solve per frequency with iterative refinement, for stiff
        models whose eigenvectors are ill-conditioned (see :func:`freqresp_dense`).
        """
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        if f.ndim != 1 or not np.all(np.isfinite(f)):
            raise InputError(f"state space {self.name!r}: freqs_hz must be a finite 1-D array")
        if method == "dense":
            return freqresp_dense(self, f)
        if method != "modal":
            raise InputError(f"state space {self.name!r}: freqresp method must be 'modal' or 'dense', got {method!r}")
        s = 2j * np.pi * f
        p, m, n = self.n_outputs, self.n_inputs, self.n_states
        out = np.empty((f.size, p, m), dtype=complex)
        out[:] = self.D[None, :, :]
        if n == 0 or p == 0 or m == 0 or f.size == 0:
            return out
        mf = self.modal_form
        key = "io_proj"
        proj = self._cache.get(key)
        if proj is None:
            proj = (self.C @ mf.left, mf.right @ self.B)
            self._cache[key] = proj
        Ct, Bt = proj
        if mf.kind == "modal":
            denom = s[:, None] - mf.eigvals[None, :]
            self._check_poles(denom, f)
            R = 1.0 / denom  # (nf, n)
            # chunk so the (chunk, p, n) temporary stays ~32 MB
            chunk = max(1, int(2_000_000 // max(1, p * n)))
            for a in range(0, f.size, chunk):
                b = min(f.size, a + chunk)
                out[a:b] += (Ct[None, :, :] * R[a:b, None, :]) @ Bt
        else:
            T = mf.tri
            eye = np.eye(n)
            denom = s[:, None] - mf.eigvals[None, :]
            self._check_poles(denom, f)
            for k, sk in enumerate(s):
                X = scipy.linalg.solve_triangular(sk * eye - T, Bt, check_finite=False)
                out[k] += Ct @ X
        return out

    def _check_poles(self, denom: np.ndarray, f: np.ndarray) -> None:
        tiny = np.abs(denom) <= 1e-14 * (1.0 + np.abs(denom).max())
        if np.any(tiny):
            k = int(np.argwhere(tiny)[0, 0])
            raise InputError(
                f"state space {self.name!r}: frequency {f[k]} Hz coincides with a pole "
                "(the response is infinite there)"
            )

    def check_stable(self, what: str = "", margin: float = 0.0) -> None:
        """Raise :class:`UnstableModelError` unless every pole has Re < -margin (rad/s).

        A marginal pole (Re == 0 to round-off, e.g. a free rigid-body mode or a
        pure integrator) counts as unstable: the analyses that call this need
        asymptotic stability (finite steady state, finite H2 norm).
        """
        if self.n_states == 0:
            return
        lam = self.poles()
        scale = max(1.0, float(np.abs(lam).max()))
        tol = max(margin, 1e-10 * scale)
        bad = lam.real >= -tol
        if np.any(bad):
            worst = lam[np.argmax(lam.real)]
            label = what or self.name or "model"
            kind = "unstable" if worst.real > tol else "marginally stable (not asymptotically stable)"
            raise UnstableModelError(
                f"{label} is {kind}: {int(bad.sum())} pole(s) with Re >= {-tol:.3g} rad/s, "
                f"worst {worst.real:.6g}{worst.imag:+.6g}j rad/s "
                f"({abs(worst.imag) / (2 * np.pi):.4g} Hz)"
            )

    def is_stable(self, margin: float = 0.0) -> bool:
        """True when every pole has Re < -margin (see :meth:`check_stable`)."""
        try:
            self.check_stable(margin=margin)
        except UnstableModelError:
            return False
        return True


def _decompose(A: np.ndarray) -> _ModalForm:
    n = A.shape[0]
    if n == 0:
        z = np.zeros((0, 0), dtype=complex)
        return _ModalForm("empty", np.zeros(0, dtype=complex), z, z)
    # diagonal balancing (exact powers of 2): states of very different scale
    # (rotations vs translations, velocities of stiff modes) otherwise make
    # the eigenvectors look ill-conditioned
    Ab, (sc, _perm) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    lam, Vb = np.linalg.eig(Ab)
    cond = float(np.linalg.cond(Vb))
    if np.isfinite(cond) and cond < MODAL_COND_LIMIT:
        Vbinv = np.linalg.inv(Vb)
        V = sc[:, None] * Vb
        Vinv = Vbinv / sc[None, :]
        # guard: the diagonal form must reproduce A to round-off
        resid = np.linalg.norm(Vb @ (lam[:, None] * Vbinv) - Ab) / max(1.0, np.linalg.norm(Ab))
        if resid < 1e-8:
            return _ModalForm("modal", lam, V, Vinv, cond=cond)
    T, Z = scipy.linalg.schur(A.astype(complex), output="complex")
    return _ModalForm("schur", np.diag(T).copy(), Z, Z.conj().T, tri=T, cond=cond)


def freqresp_dense(model: "StateSpace", freqs_hz: np.ndarray, refine: int = 2) -> np.ndarray:
    """Frequency response by a balanced dense solve per frequency with
    mixed-precision iterative refinement: complex [n_freq x n_out x n_in].

    For stiff models, where the modal form loses accuracy: the stretcher
    model (and any closed loop containing it) has stiff beam and massless-cushion
    states (poles up to ~1e6 rad/s, ``|A|`` ~ 1e13), so its eigenvectors are
    ill-conditioned and ``(jw I - A)`` has a condition number ~1e8 even after
    diagonal balancing (``A_b = S^-1 A S``, exact powers of 2). A plain LU then
    loses ~1e-9; ``refine`` steps with the residual in extended precision
    (``np.clongdouble``) bring the solve back to ~1e-13.
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    n = model.n_states
    out = np.broadcast_to(model.D, (f.size,) + model.D.shape).astype(complex)
    if n == 0 or model.n_outputs == 0 or model.n_inputs == 0:
        return out
    Ab, (sc, _) = scipy.linalg.matrix_balance(model.A, permute=False, separate=True)
    Bb = model.B / sc[:, None]
    Cb = model.C * sc[None, :]
    Bl = Bb.astype(np.clongdouble)
    Cl = Cb.astype(np.clongdouble)
    eye = np.eye(n)
    for k, fk in enumerate(f):
        M = 2j * np.pi * fk * eye - Ab
        lu = scipy.linalg.lu_factor(M, check_finite=False)
        X = scipy.linalg.lu_solve(lu, Bb, check_finite=False)
        if refine:
            Ml = M.astype(np.clongdouble)
            for _ in range(refine):
                R = (Bl - Ml @ X.astype(np.clongdouble)).astype(complex)
                X = X + scipy.linalg.lu_solve(lu, R, check_finite=False)
        out[k] += (Cl @ X.astype(np.clongdouble)).astype(complex)
    return out
