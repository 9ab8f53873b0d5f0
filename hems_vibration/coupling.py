"""Feedback coupling of a vehicle model with subjects, absorbers and user elements.

Convention (paper Eq. 6, docs/dynamics.md): the vehicle sees the total
force ``f = f_v - f_s`` at each attachment DOF, where ``f_s = Ks(s) y_s`` is
the force the floor applies to the element and ``y_s`` holds the floor
displacement and velocity at the element's DOFs. Elements sharing a DOF add
their forces.

* :func:`coupled_freqresp` / :class:`FrequencyCoupler`: frequency domain,
  ``f_s = (I + Ks G_yf)^-1 Ks G_yu f_v`` and ``y = G_u f_v - G_f f_s`` (the
  force-space form of ``y = (I + G Ks)^-1 G f_v``); the vehicle's response is
  evaluated once and reused for any set of elements.
* :func:`couple`: time domain, the closed-loop state space with vehicle and
  element states stacked; the vehicle matrices are used as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace, as_name_tuple
from hems_vibration.subjects.base import FeedbackElement

__all__ = ["couple", "coupled_freqresp", "FrequencyCoupler", "loop_ports", "LoopPorts"]

#: condition number of I + D Ds (or I + Ks G at a frequency) above which the
#: loop is treated as ill-posed
_ILL_POSED_COND = 1e12


@dataclass(frozen=True)
class LoopPorts:
    """Vehicle port names used by a set of elements (stacked in element order)."""

    y_names: tuple[str, ...]  # vehicle outputs fed to the elements (disp..., vel... per element)
    f_names: tuple[str, ...]  # vehicle force inputs receiving -f_s (one per element DOF)
    spans: tuple[tuple[int, int, int, int], ...]  # per element: (y0, y1, f0, f1) slices


def _check_elements(elements: Sequence[FeedbackElement]) -> tuple[FeedbackElement, ...]:
    els = tuple(elements)
    seen: set[str] = set()
    for e in els:
        if not isinstance(e, FeedbackElement):
            raise InputError(f"coupling: expected FeedbackElement, got {type(e).__name__}")
        if e.element_id in seen:
            raise InputError(f"coupling: element id {e.element_id!r} is used twice")
        seen.add(e.element_id)
    return els


def loop_ports(G: StateSpace, elements: Sequence[FeedbackElement]) -> LoopPorts:
    """Vehicle outputs and inputs the elements connect to; InputError if G lacks one."""
    els = _check_elements(elements)
    outs = set(G.outputs)
    ins = set(G.inputs)
    y_names: list[str] = []
    f_names: list[str] = []
    spans = []
    for e in els:
        y0, f0 = len(y_names), len(f_names)
        for name in e.ks.inputs:
            if name not in outs:
                dof = name.split(":")[0]
                raise InputError(
                    f"element {e.element_id!r} ({e.role}) is attached at DOF {dof!r}, but vehicle "
                    f"model {G.name!r} has no output {name!r}"
                )
            y_names.append(name)
        for dof in e.dofs:
            name = f"{dof}:force"
            if name not in ins:
                raise InputError(
                    f"element {e.element_id!r} ({e.role}) is attached at DOF {dof!r}, but vehicle "
                    f"model {G.name!r} has no input {name!r}"
                )
            f_names.append(name)
        spans.append((y0, len(y_names), f0, len(f_names)))
    return LoopPorts(tuple(y_names), tuple(f_names), tuple(spans))


def _block_diag_ks(els: Sequence[FeedbackElement]) -> tuple[np.ndarray, ...]:
    n = sum(e.ks.n_states for e in els)
    ny = sum(e.ks.n_inputs for e in els)
    nf = sum(e.ks.n_outputs for e in els)
    As = _bd([e.ks.A for e in els], n, n)
    Bs = _bd([e.ks.B for e in els], n, ny)
    Cs = _bd([e.ks.C for e in els], nf, n)
    Ds = _bd([e.ks.D for e in els], nf, ny)
    return As, Bs, Cs, Ds


def _bd(blocks: Sequence[np.ndarray], rows: int, cols: int) -> np.ndarray:
    out = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:
        out[r : r + b.shape[0], c : c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return out


def couple(
    G: StateSpace,
    elements: Sequence[FeedbackElement],
    name: str | None = None,
    with_rating: bool = False,
) -> StateSpace:
    """Closed-loop state space of ``G`` with the feedback elements attached.

    States: vehicle states, then each element's states (then, with
    ``with_rating``, each element's rating-model states). Inputs: all vehicle
    inputs (``f_v``; a force input at an attachment DOF stays an external
    force added to ``-f_s``). Outputs: all vehicle outputs, then
    ``f"{element_id}/{dof}:force"`` (= ``f_s``) for each element, then with
    ``with_rating`` the rating outputs ``f"{element_id}/{name}"`` (the
    element's ``T`` applied to the coupled floor accelerations, which ``G``
    must expose as ``f"{dof}:acc"``).
    """
    els = _check_elements(elements)
    ports = loop_ports(G, els)
    yi = G.output_index(ports.y_names)
    fi = G.input_index(ports.f_names)
    A, B, C, D = G.A, G.B, G.C, G.D
    As, Bs, Cs, Ds = _block_diag_ks(els)
    Cy, Dyu = C[yi], D[yi]
    Dl = D[np.ix_(yi, fi)]  # loop feed-through: element forces -> element inputs
    nfs = len(fi)
    E = np.eye(nfs) + Ds @ Dl
    cond = np.linalg.cond(E) if nfs else 1.0
    if not np.isfinite(cond) or cond > _ILL_POSED_COND:
        raise InputError(
            f"coupling of {G.name!r} with {[e.element_id for e in els]} is ill-posed: "
            f"I + D Ds is singular (condition number {cond:.3g}); an element with direct "
            "feed-through meets a vehicle output with direct feed-through from its force"
        )
    Einv = np.linalg.inv(E) if nfs else np.zeros((0, 0))
    # f_s = Fx x + Fs xs + Fu u
    Fx = Einv @ Ds @ Cy
    Fs = Einv @ Cs
    Fu = Einv @ Ds @ Dyu
    Bf = B[:, fi]
    Df = D[:, fi]
    A_cl = np.block([[A - Bf @ Fx, -Bf @ Fs], [Bs @ (Cy - Dl @ Fx), As - Bs @ Dl @ Fs]])
    B_cl = np.vstack([B - Bf @ Fu, Bs @ (Dyu - Dl @ Fu)])
    C_cl = np.block([[C - Df @ Fx, -Df @ Fs], [Fx, Fs]])
    D_cl = np.vstack([D - Df @ Fu, Fu])
    outputs = list(G.outputs)
    units = list(G.output_units)
    for e in els:
        outputs += [f"{e.element_id}/{o}" for o in e.ks.outputs]
        units += list(e.ks.output_units)
    cl_name = name if name is not None else f"{G.name}+{'+'.join(e.element_id for e in els)}"
    if with_rating:
        rated = [e for e in els if e.rating is not None]
        rows_acc: list[int] = []
        for e in rated:
            for nm in e.rating.inputs:
                if nm not in G.outputs:
                    raise InputError(
                        f"element {e.element_id!r}: rating needs vehicle output {nm!r}, "
                        f"which model {G.name!r} does not expose"
                    )
            rows_acc.extend(G.output_index(e.rating.inputs).tolist())
        if rated:
            Ca = C_cl[rows_acc]
            Da = D_cl[rows_acc]
            Ar = _bd([e.rating.A for e in rated], sum(e.rating.n_states for e in rated),
                     sum(e.rating.n_states for e in rated))
            Br = _bd([e.rating.B for e in rated], Ar.shape[0], len(rows_acc))
            Cr = _bd([e.rating.C for e in rated], sum(e.rating.n_outputs for e in rated), Ar.shape[0])
            Dr = _bd([e.rating.D for e in rated], Cr.shape[0], len(rows_acc))
            n_cl = A_cl.shape[0]
            A_cl = np.block([[A_cl, np.zeros((n_cl, Ar.shape[0]))], [Br @ Ca, Ar]])
            B_cl = np.vstack([B_cl, Br @ Da])
            C_cl = np.block([[C_cl, np.zeros((C_cl.shape[0], Ar.shape[0]))], [Dr @ Ca, Cr]])
            D_cl = np.vstack([D_cl, Dr @ Da])
            for e in rated:
                outputs += [f"{e.element_id}/{o}" for o in e.rating.outputs]
                units += list(e.rating.output_units)
    return StateSpace(
        A=A_cl,
        B=B_cl,
        C=C_cl,
        D=D_cl,
        inputs=G.inputs,
        outputs=tuple(outputs),
        input_units=G.input_units,
        output_units=tuple(units),
        name=cl_name,
    )


class FrequencyCoupler:
    """Vehicle frequency response evaluated once, coupled with any element set.

    ``dofs`` lists every attachment DOF any element may use (e.g. all cabin
    points and strut ends); ``outputs``/``inputs`` the vehicle ports of
    interest. Rating outputs of elements need ``f"{dof}:acc"`` outputs of the
    vehicle; they are included automatically when present.
    Each element's ``Ks(jw)`` and ``T(jw)`` are cached per element object, so
    ranking thousands of layouts built from a few elements costs one small
    complex solve per frequency and layout.
    """

    def __init__(
        self,
        G: StateSpace,
        freqs_hz: Sequence[float] | np.ndarray,
        outputs: str | Sequence[str] | None = None,
        inputs: str | Sequence[str] | None = None,
        dofs: Sequence[str] = (),
    ) -> None:
        self.G = G
        self.freqs_hz = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        out = as_name_tuple(outputs, "outputs")
        inp = as_name_tuple(inputs, "inputs")
        self.outputs = G.outputs if out is None else out
        self.inputs = G.inputs if inp is None else inp
        rows = list(dict.fromkeys(self.outputs))
        cols = list(dict.fromkeys(self.inputs))
        have_out = set(G.outputs)
        have_in = set(G.inputs)
        for d in dofs:
            for q in ("disp", "vel", "acc"):
                nm = f"{d}:{q}"
                if nm in have_out and nm not in rows:
                    rows.append(nm)
            nm = f"{d}:force"
            if nm in have_in and nm not in cols:
                cols.append(nm)
        self._rows = {n: i for i, n in enumerate(rows)}
        self._cols = {n: i for i, n in enumerate(cols)}
        sub = G.select(outputs=rows, inputs=cols)
        self.H = sub.freqresp(self.freqs_hz)  # (nf, R, Cc)
        self._ks_cache: dict[FeedbackElement, np.ndarray] = {}
        self._t_cache: dict[FeedbackElement, np.ndarray] = {}

    def _ks(self, e: FeedbackElement) -> np.ndarray:
        K = self._ks_cache.get(e)
        if K is None:
            K = e.ks.freqresp(self.freqs_hz)
            self._ks_cache[e] = K
        return K

    def _t(self, e: FeedbackElement) -> np.ndarray:
        T = self._t_cache.get(e)
        if T is None:
            T = e.rating.freqresp(self.freqs_hz)
            self._t_cache[e] = T
        return T

    def _row(self, name: str, why: str) -> int:
        i = self._rows.get(name)
        if i is None:
            raise InputError(f"vehicle model {self.G.name!r}: output {name!r} ({why}) is not available "
                             "(not an output of the model, or not requested from the FrequencyCoupler)")
        return i

    def _col(self, name: str, why: str) -> int:
        i = self._cols.get(name)
        if i is None:
            raise InputError(f"vehicle model {self.G.name!r}: input {name!r} ({why}) is not available "
                             "(not an input of the model, or not requested from the FrequencyCoupler)")
        return i

    def response(
        self,
        elements: Sequence[FeedbackElement],
        outputs: str | Sequence[str] | None = None,
        inputs: str | Sequence[str] | None = None,
    ) -> np.ndarray:
        """Coupled response, complex ``[n_freq x n_outputs x n_inputs]``.

        Outputs may be vehicle outputs, ``f"{element_id}/{dof}:force"`` or an
        element's rating output ``f"{element_id}/{rating_name}"``.
        """
        els = _check_elements(elements)
        out = as_name_tuple(outputs, "outputs") or self.outputs
        inp = as_name_tuple(inputs, "inputs") or self.inputs
        H = self.H
        nfq = H.shape[0]
        ci = np.array([self._col(n, "requested input") for n in inp], dtype=np.intp)
        by_id = {e.element_id: e for e in els}
        # loop ports
        yr, fc, spans = [], [], []
        for e in els:
            y0, f0 = len(yr), len(fc)
            for n in e.ks.inputs:
                yr.append(self._row(n, f"element {e.element_id!r} at {n.split(':')[0]!r}"))
            for d in e.dofs:
                fc.append(self._col(f"{d}:force", f"element {e.element_id!r} at {d!r}"))
            spans.append((y0, len(yr), f0, len(fc)))
        yr_a = np.array(yr, dtype=np.intp)
        fc_a = np.array(fc, dtype=np.intp)
        nfs = fc_a.size
        if nfs:
            Ks = np.zeros((nfq, nfs, yr_a.size), dtype=complex)
            for e, (y0, y1, f0, f1) in zip(els, spans):
                Ks[:, f0:f1, y0:y1] = self._ks(e)
            Gyf = H[:, yr_a][:, :, fc_a]
            Gyu = H[:, yr_a][:, :, ci]
            M = np.eye(nfs)[None] + Ks @ Gyf
            cond = np.linalg.cond(M)
            bad = ~np.isfinite(cond) | (cond > _ILL_POSED_COND)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise InputError(
                    f"coupling of {self.G.name!r} with {[e.element_id for e in els]} is ill-posed at "
                    f"{self.freqs_hz[k]} Hz: I + Ks G is singular (condition number {cond[k]:.3g})"
                )
            Fs = np.linalg.solve(M, Ks @ Gyu)  # (nf, nfs, m): f_s per unit f_v
        else:
            Fs = np.zeros((nfq, 0, ci.size), dtype=complex)

        def vehicle_rows(rows: np.ndarray) -> np.ndarray:
            r = H[:, rows][:, :, ci]
            if nfs:
                r = r - H[:, rows][:, :, fc_a] @ Fs
            return r

        result = np.empty((nfq, len(out), ci.size), dtype=complex)
        plain: list[tuple[int, int]] = []
        for k, name in enumerate(out):
            if "/" not in name:
                plain.append((k, self._row(name, "requested output")))
                continue
            eid, port = name.split("/", 1)
            e = by_id.get(eid)
            if e is None:
                raise InputError(f"coupled output {name!r}: no element {eid!r} in this layout")
            j = els.index(e)
            y0, y1, f0, f1 = spans[j]
            if port in e.ks.outputs:
                result[:, k] = Fs[:, f0 + e.ks.outputs.index(port)]
            elif e.rating is not None and port in e.rating.outputs:
                acc_rows = np.array(
                    [self._row(n, f"rating of element {eid!r}") for n in e.rating.inputs], dtype=np.intp
                )
                a = vehicle_rows(acc_rows)  # (nf, ndof, m)
                T = self._t(e)[:, [e.rating.outputs.index(port)], :]
                result[:, k] = (T @ a)[:, 0]
            else:
                raise InputError(f"coupled output {name!r}: element {eid!r} has no output {port!r}")
        if plain:
            ks_, rows = zip(*plain)
            result[:, list(ks_)] = vehicle_rows(np.array(rows, dtype=np.intp))
        return result


def coupled_freqresp(
    G: StateSpace,
    elements: Sequence[FeedbackElement],
    freqs_hz: Sequence[float] | np.ndarray,
    outputs: str | Sequence[str] | None = None,
    inputs: str | Sequence[str] | None = None,
) -> np.ndarray:
    """Coupled frequency response ``y = (I + G Ks)^-1 G f_v``: ``[n_freq x n_out x n_in]``.

    ``outputs`` default to all vehicle outputs, ``inputs`` to all vehicle
    inputs; element ports ``f"{element_id}/..."`` are allowed as outputs (see
    :meth:`FrequencyCoupler.response`). ``G`` is not rebuilt: only the rows and
    columns needed are evaluated.
    """
    els = _check_elements(elements)
    loop_ports(G, els)  # clear error for a DOF the vehicle does not expose
    out = as_name_tuple(outputs, "outputs") or G.outputs
    inp = as_name_tuple(inputs, "inputs") or G.inputs
    vehicle_out = [n for n in out if "/" not in n]
    dofs = list(dict.fromkeys(d for e in els for d in e.dofs))
    fc = FrequencyCoupler(G, freqs_hz, outputs=vehicle_out, inputs=inp, dofs=dofs)
    return fc.response(els, outputs=out, inputs=inp)
