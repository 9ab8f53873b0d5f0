"""Named, unit-carrying continuous-time state-space models.

``x' = A x + B u``, ``y = C x + D u`` with ``A [n x n]``, ``B [n x m]``,
``C [p x n]``, ``D [p x m]``. Every input and output has a unique name
(``"3L.z:acc"``, ``"hub.fz"``) and a unit string (``"m/s^2"``, ``"N"``).

``A`` is balanced (exact power-of-two diagonal scaling) and its eigenvalues
computed once per model (cached on the instance): they are the poles, whatever
path the frequency response takes. Where the eigenvectors of the balanced
``A`` are well conditioned the frequency response is the modal sum, O(n) per
frequency; otherwise it is a balanced solve with extended-precision iterative
refinement (a cached complex Schur form of the balanced ``A``: one triangular
solve per frequency and refinement step).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hems_vibration.errors import InputError

__all__ = [
    "StateSpace",
    "UnstableModelError",
    "MODAL_COND_LIMIT",
    "MODAL_FREQRESP_COND_LIMIT",
    "as_name_tuple",
    "freqresp_dense",
]

#: Eigenvector condition number (after balancing) above which the
#: eigendecomposition is not used at all (``modal_form.kind == "dense"``; the
#: streaming simulator then takes its dense recursion). A defective A (Jordan
#: block) has cond(V) ~ 1e16; a vehicle with a patient's stretcher FE and the
#: rating states reaches ~1e12.
MODAL_COND_LIMIT = 1.0e10

#: Eigenvector condition number (after balancing) above which the *frequency
#: response* leaves the modal sum for the refined balanced solve. The modal
#: sum's error grows like cond(V) eps times the size of the terms it adds,
#: and subject impedances cancel those terms almost completely at low
#: frequency (a free element's static force is zero: at 0.01 Hz the inertia
#: force is ~1e-6 of the support stiffness times the displacement). Measured
#: on the demo models: cond <= 91 (vehicle, seats, equipment, absorbers) gives
#: the modal sum within 4e-14 of the refined solve; the patient's stretcher
#: (cond 2e5) and any closed loop containing it (cond >= 3e7) are off by
#: ~1e-7 at 25 Hz and by 1 % in the apparent mass at 0.01 Hz.
MODAL_FREQRESP_COND_LIMIT = 1.0e4

#: Iterative refinement steps of the balanced solves (residual in extended
#: precision): two bring the stiff stretcher models from ~1e-9 to ~1e-13.
_REFINE = 2
#: Steps on the cached Schur form (the default path): measured on the demo's
#: rated closed loops and the patient, a second step changes the response by
#: < 2e-10 of its size (the limit set by the problem's own conditioning), so
#: one step is kept on this path, which runs once per block in the graph.
_REFINE_SCHUR = 1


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
    """Cached eigen-analysis of A, made on the balanced matrix.

    ``eigvals`` are always the eigenvalues of the balanced A (the poles).
    ``kind == "modal"``: A = V diag(eigvals) V^-1 with cond(V_balanced) =
    ``cond`` < :data:`MODAL_COND_LIMIT` and ``left``/``right`` = V, V^-1;
    ``"dense"``: the eigenvectors are not usable (``left``/``right`` empty);
    ``"empty"``: no states.
    """

    kind: str  # "modal" | "dense" | "empty"
    eigvals: np.ndarray  # (n,) complex
    left: np.ndarray  # modal: V (n, n) complex; else (0, 0)
    right: np.ndarray  # modal: V^-1 (n, n) complex; else (0, 0)
    cond: float = 1.0
    #: factorisations made on first use (the Schur solver), shared with every
    #: model that shares this form (selections of one model: same A)
    lazy: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def freqresp_modal(self) -> bool:
        """Whether :meth:`StateSpace.freqresp` uses the modal sum (see :data:`MODAL_FREQRESP_COND_LIMIT`)."""
        return self.kind == "modal" and self.cond <= MODAL_FREQRESP_COND_LIMIT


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
        _share_decompositions(self, sub)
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
        _share_decompositions(self, new)
        return new

    # --------------------------------------------------------------- spectra
    @property
    def modal_form(self) -> _ModalForm:
        """Eigen-analysis of the balanced A (:class:`_ModalForm`), computed once."""
        slot = self._modal_slot()
        if slot[0] is None:
            slot[0] = _decompose(self.A)
        return slot[0]

    def _modal_slot(self) -> list:
        """The one-element holder of the modal form, shared with every selection (same A)."""
        slot = self._cache.get("modal")
        if slot is None:
            slot = self._cache["modal"] = [None]
        return slot

    def poles(self) -> np.ndarray:
        """Eigenvalues of A (rad/s), complex, shape (n,): those of the balanced A, on every path."""
        return self.modal_form.eigvals

    def freqresp(self, freqs_hz: float | Sequence[float] | np.ndarray, method: str = "modal") -> np.ndarray:
        """Frequency response G(j 2 pi f), complex, shape (n_freq, n_outputs, n_inputs).

        ``method="modal"`` (default): the modal sum over the cached
        eigendecomposition, O(n) per frequency, where the balanced eigenvectors
        are well conditioned (``modal_form.freqresp_modal``); otherwise the
        balanced solve with extended-precision refinement on a cached Schur
        form of the balanced A (one triangular solve per frequency and step).
        ``"dense"``: the same refined balanced solve with a fresh LU per
        frequency (:func:`freqresp_dense`), the reference and the cheaper choice
        for one frequency of a model used once.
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
        self._check_poles(s[:, None] - mf.eigvals[None, :], f)
        if not mf.freqresp_modal:
            solver = mf.lazy.get("schur")
            if solver is None:
                solver = _SchurSolver(self.A)
                mf.lazy["schur"] = solver
            bal = self._balanced_io(solver.scale)
            for k, sk in enumerate(s):
                out[k] += solver.response(sk, *bal)
            return out
        key = "io_proj"
        proj = self._cache.get(key)
        if proj is None:
            proj = (self.C @ mf.left, mf.right @ self.B)
            self._cache[key] = proj
        Ct, Bt = proj
        R = 1.0 / (s[:, None] - mf.eigvals[None, :])  # (nf, n)
        # chunk so the (chunk, p, n) temporary stays ~32 MB
        chunk = max(1, int(2_000_000 // max(1, p * n)))
        for a in range(0, f.size, chunk):
            b = min(f.size, a + chunk)
            out[a:b] += (Ct[None, :, :] * R[a:b, None, :]) @ Bt
        return out

    def _balanced_io(self, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(S^-1 B, C S)`` for the balancing ``A_b = S^-1 A S`` (cached per model)."""
        bal = self._cache.get("balanced_io")
        if bal is None:
            bal = (self.B / scale[:, None], self.C * scale[None, :])
            self._cache["balanced_io"] = bal
        return bal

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


def _share_decompositions(src: StateSpace, dst: StateSpace) -> None:
    """Give ``dst`` (same A as ``src``) the decomposition of ``src``: the one made already or the
    one either of them makes first (a shared holder), with the factorisations it makes later
    (``_ModalForm.lazy``). Lazily: a model whose simulator comes from the disk cache never needs it."""
    dst._cache["modal"] = src._modal_slot()


def _balance(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(A_b, s)`` with ``A_b = S^-1 A S``, ``S = diag(s)`` exact powers of 2.

    States of very different scale (rotations vs translations, velocities of
    stiff modes, massless-node states) otherwise make the eigenvectors and
    the solves look far worse conditioned than they are.
    """
    import scipy.linalg  # on use: a subject node whose simulator comes from the disk cache never loads it

    Ab, (sc, _perm) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return Ab, sc


def _decompose(A: np.ndarray) -> _ModalForm:
    n = A.shape[0]
    z = np.zeros((0, 0), dtype=complex)
    if n == 0:
        return _ModalForm("empty", np.zeros(0, dtype=complex), z, z)
    Ab, sc = _balance(A)
    # the poles are these eigenvalues on every path: the balanced matrix is
    # what makes them accurate (an unbalanced Schur form of the stiff coupled
    # models loses them, up to spurious poles with Re > 0)
    lam, Vb = np.linalg.eig(Ab)
    cond = float(np.linalg.cond(Vb))
    if np.isfinite(cond) and cond < MODAL_COND_LIMIT:
        Vbinv = np.linalg.inv(Vb)
        # guard: the diagonal form must reproduce A to round-off
        resid = np.linalg.norm(Vb @ (lam[:, None] * Vbinv) - Ab) / max(1.0, np.linalg.norm(Ab))
        if resid < 1e-8:
            return _ModalForm("modal", lam, sc[:, None] * Vb, Vbinv / sc[None, :], cond=cond)
    return _ModalForm("dense", lam, z, z, cond=cond if np.isfinite(cond) else np.inf)


class _BalancedResidual:
    """``R = B - (s I - A_b) X`` with the products in extended precision.

    A_b is kept sparse (rows of (column, value) pairs in ``np.longdouble``):
    the coupled models are ~75 % zeros, and numpy has no BLAS for long
    doubles, so the sparse product is what keeps refinement cheap.
    """

    def __init__(self, Ab: np.ndarray) -> None:
        rows, cols = np.nonzero(Ab)
        self.n = Ab.shape[0]
        self.cols = cols
        self.vals = Ab[rows, cols].astype(np.longdouble)[:, None]
        counts = np.bincount(rows, minlength=self.n)
        # reduceat needs every start inside the array: empty rows (trailing ones
        # start at nnz) are clipped and their sums set to zero afterwards
        self.starts = np.minimum(np.concatenate([[0], np.cumsum(counts)[:-1]]), max(rows.size - 1, 0))
        self.empty = counts == 0

    def matmul(self, X: np.ndarray) -> np.ndarray:
        """``A_b @ X`` in extended precision (X real or complex long double)."""
        if self.vals.size == 0:
            return np.zeros_like(X)
        P = self.vals * X[self.cols]
        out = np.add.reduceat(P, self.starts, axis=0)
        out[self.empty] = 0.0
        return out

    def __call__(self, s: complex, Bl: np.ndarray, X: np.ndarray) -> np.ndarray:
        Xl = X.astype(np.clongdouble)
        m = X.shape[1]
        # one real product for the real and imaginary parts (A_b is real)
        AX = self.matmul(np.hstack([Xl.real, Xl.imag]))
        AX = AX[:, :m] + 1j * AX[:, m:]
        return (Bl - (np.clongdouble(s) * Xl - AX)).astype(complex)


def _refined_solve(solve, residual: _BalancedResidual, s: complex, Bb: np.ndarray, refine: int) -> np.ndarray:
    """Solve ``(s I - A_b) X = B_b``: ``solve`` (a double-precision factorisation)
    then ``refine`` steps with the residual in extended precision."""
    X = solve(Bb)
    if refine:
        Bl = Bb.astype(np.clongdouble)
        for _ in range(refine):
            X = X + solve(residual(s, Bl, X))
    return X


def _output(Cb: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``C_b X`` in extended precision: outputs that cancel (forces of a free
    element at low frequency) keep their digits."""
    Cl = Cb.astype(np.longdouble)
    Xl = X.astype(np.clongdouble)
    return (Cl @ Xl.real + 1j * (Cl @ Xl.imag)).astype(complex)


class _SchurSolver:
    """Complex Schur form ``A_b = Z T Z^H`` of the balanced A, made once per model.

    Each frequency then costs triangular solves with ``s I - T`` (O(n^2) per
    right-hand side) instead of an LU (O(n^3)); the refinement against A_b in
    extended precision makes the result that of :func:`freqresp_dense`.
    """

    def __init__(self, A: np.ndarray) -> None:
        import scipy.linalg

        Ab, self.scale = _balance(A)
        T, Z = scipy.linalg.schur(Ab.astype(complex), output="complex")
        self.Z = Z
        self.ZH = np.ascontiguousarray(Z.conj().T)
        self.negT = np.asfortranarray(-T)  # s I - T is built on its diagonal per frequency
        self.diagT = np.diag(T).copy()
        self.residual = _BalancedResidual(Ab)

    def response(self, s: complex, Bb: np.ndarray, Cb: np.ndarray, refine: int = _REFINE_SCHUR) -> np.ndarray:
        """``C_b (s I - A_b)^-1 B_b`` (without D), complex [p x m]."""
        M = self.negT.copy(order="F")
        idx = np.arange(M.shape[0])
        M[idx, idx] = s - self.diagT

        def solve(R: np.ndarray) -> np.ndarray:
            Y, info = _ztrtrs(M, self.ZH @ R)
            if info != 0:  # exactly singular: s is an eigenvalue (caught before, kept as a guard)
                raise InputError(f"frequency {s.imag / (2 * np.pi)} Hz coincides with a pole")
            return self.Z @ Y

        return _output(Cb, _refined_solve(solve, self.residual, s, Bb, refine))


def _ztrtrs(M: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, int]:
    from scipy.linalg import lapack

    Y, info = lapack.ztrtrs(M, np.asarray(R, dtype=complex), lower=0)
    return Y, int(info)


def freqresp_dense(model: "StateSpace", freqs_hz: np.ndarray, refine: int = _REFINE) -> np.ndarray:
    """Frequency response by a balanced dense solve per frequency with
    mixed-precision iterative refinement: complex [n_freq x n_out x n_in].

    For stiff models, where the modal form loses accuracy: the stretcher
    model (and any closed loop containing it) has stiff beam and massless-cushion
    states (poles up to ~1e6 rad/s, ``|A|`` ~ 1e13), so its eigenvectors are
    ill-conditioned and ``(jw I - A)`` has a condition number ~1e8 even after
    diagonal balancing (``A_b = S^-1 A S``, exact powers of 2). A plain LU then
    loses ~1e-9; ``refine`` steps with the residual in extended precision
    (``np.longdouble``) bring the solve back to ~1e-13. A fresh LU per
    frequency: the reference for :meth:`StateSpace.freqresp`'s Schur path,
    and the cheaper choice for a few frequencies of a model used once.
    """
    import scipy.linalg

    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    n = model.n_states
    out = np.broadcast_to(model.D, (f.size,) + model.D.shape).astype(complex)
    if n == 0 or model.n_outputs == 0 or model.n_inputs == 0:
        return out
    Ab, sc = _balance(model.A)
    Bb = model.B / sc[:, None]
    Cb = model.C * sc[None, :]
    residual = _BalancedResidual(Ab)
    eye = np.eye(n)
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        lu = scipy.linalg.lu_factor(s * eye - Ab, check_finite=False)
        X = _refined_solve(lambda R: scipy.linalg.lu_solve(lu, R, check_finite=False), residual, s, Bb, refine)
        out[k] += _output(Cb, X)
    return out
