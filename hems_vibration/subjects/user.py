"""User-defined feedback elements from a file (``.npz`` or YAML).

YAML layout::

    model: user_state_space
    role: crew                      # optional (the caller's role wins)
    dofs: [p1.z]                    # attachment DOFs as named in the file
    ks: {A: [[..]], B: [[..]], C: [[..]], D: [[..]]}
    rating:                         # optional: T(s), floor acc -> rating acc
      A: ...; B: ...; C: ...; D: ...
      outputs: [seat.z:acc]
    rating_spec:                    # optional, one entry per rating output
      - {output: seat.z:acc, weighting: Wk, k: 1.0, label: seat}

``.npz``: arrays ``A, B, C, D, dofs`` and optionally ``rating_A, rating_B,
rating_C, rating_D, rating_outputs, rating_weightings, rating_k, role``.

``ks`` must have inputs ``dof:disp`` for all DOFs then ``dof:vel`` and
outputs ``dof:force`` (the force the floor applies to the element; f = f_v -
f_s). Explicit ``inputs``/``outputs`` lists, when given, are checked against
that order. The file's DOFs are mapped in order onto the caller's ``dofs``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import (
    FeedbackElement,
    RatingPoint,
    ks_input_names,
    ks_output_names,
    rating_input_names,
)

__all__ = ["MODEL", "user_element", "read_user_file"]

MODEL = "user_state_space"


def read_user_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """Raw content of a user element file as a dict (YAML layout), and its name."""
    p = Path(path)
    where = str(p)
    if not p.is_file():
        raise InputError(f"{where}: no such user element file")
    if p.suffix == ".npz":
        try:
            z = np.load(p, allow_pickle=False)
        except Exception as exc:  # numpy raises several types for corrupt files
            raise InputError(f"{where}: cannot read .npz ({exc})") from None
        d: dict[str, Any] = {"model": MODEL}
        for key in ("A", "B", "C", "D"):
            if key not in z:
                raise InputError(f"{where}: missing array {key!r}")
        d["ks"] = {k: z[k] for k in ("A", "B", "C", "D")}
        if "dofs" not in z:
            raise InputError(f"{where}: missing array 'dofs' (attachment DOF names)")
        d["dofs"] = [str(s) for s in z["dofs"].tolist()]
        if "role" in z:
            d["role"] = str(z["role"])
        if "rating_A" in z:
            d["rating"] = {k: z[f"rating_{k}"] for k in ("A", "B", "C", "D") if f"rating_{k}" in z}
            outs = [str(s) for s in z["rating_outputs"].tolist()] if "rating_outputs" in z else None
            d["rating"]["outputs"] = outs
            wts = [str(s) for s in z["rating_weightings"].tolist()] if "rating_weightings" in z else None
            ks_ = z["rating_k"].tolist() if "rating_k" in z else None
            if outs is not None and wts is not None:
                kk = ks_ if ks_ is not None else [1.0] * len(outs)
                d["rating_spec"] = [
                    {"output": o, "weighting": w, "k": float(k)} for o, w, k in zip(outs, wts, kk)
                ]
        return d, where
    return yamlio.load_mapping(p, "user element file"), where


def _matrix(d: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    if key not in d:
        raise InputError(f"{where}: missing matrix {key!r}")
    try:
        a = np.array(d[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: matrix {key!r} is not numeric") from None
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, 0)
    return np.atleast_2d(a) if a.ndim < 2 and a.size else a


def user_element(
    path: str | Path | Mapping[str, Any],
    element_id: str,
    dofs: Sequence[str] | None = None,
    role: str | None = None,
    positions: Sequence[Sequence[float]] | None = None,
) -> FeedbackElement:
    """A :class:`FeedbackElement` from a user file (or an already-parsed mapping).

    ``positions`` is accepted for a uniform factory signature and not used.
    """
    if isinstance(path, Mapping):
        data, where = dict(path), "<dict>"
    else:
        data, where = read_user_file(path)
    model = data.get("model", MODEL)
    if model != MODEL:
        raise InputError(f"{where}: model is {model!r}, expected {MODEL!r}")
    file_dofs = data.get("dofs")
    if not isinstance(file_dofs, (list, tuple)) or not file_dofs:
        raise InputError(f"{where}: 'dofs' must list the attachment DOFs, e.g. [p1.z]")
    file_dofs = tuple(str(x) for x in file_dofs)
    target = tuple(dofs) if dofs is not None else file_dofs
    if len(target) != len(file_dofs):
        raise InputError(f"{where}: the element has {len(file_dofs)} DOFs {file_dofs}, placed on {len(target)} {target}")
    ksd = data.get("ks")
    if not isinstance(ksd, Mapping):
        raise InputError(f"{where}: missing 'ks' mapping with A, B, C, D")
    w_ks = f"{where}: ks"
    A, B, C, D = (_matrix(ksd, k, w_ks) for k in ("A", "B", "C", "D"))
    nd = len(file_dofs)
    if A.size == 0:  # a static element (pure stiffness/damping)
        A, B, C = np.zeros((0, 0)), np.zeros((0, 2 * nd)), np.zeros((nd, 0))
    for key, want in (("inputs", ks_input_names(file_dofs)), ("outputs", ks_output_names(file_dofs))):
        given = ksd.get(key)
        if given is not None and tuple(given) != want:
            raise InputError(f"{w_ks}.{key} must be {list(want)} (got {list(given)})")
    try:
        ks = StateSpace(
            A, B, C, D,
            inputs=ks_input_names(target),
            outputs=ks_output_names(target),
            input_units=("m",) * nd + ("m/s",) * nd,
            output_units=("N",) * nd,
            name=f"{element_id}/ks",
        )
    except InputError as exc:
        raise InputError(f"{w_ks}: {exc}") from None
    rating = None
    spec: tuple[RatingPoint, ...] = ()
    rd = data.get("rating")
    if rd is not None:
        w_r = f"{where}: rating"
        if not isinstance(rd, Mapping):
            raise InputError(f"{w_r} must be a mapping with A, B, C, D, outputs")
        Ar, Br, Cr, Dr = (_matrix(rd, k, w_r) for k in ("A", "B", "C", "D"))
        outs = rd.get("outputs")
        if not outs:
            raise InputError(f"{w_r}: 'outputs' must name the rating outputs, e.g. [seat.z:acc]")
        if Ar.size == 0:
            Ar, Br, Cr = np.zeros((0, 0)), np.zeros((0, nd)), np.zeros((len(outs), 0))
        try:
            rating = StateSpace(
                Ar, Br, Cr, Dr,
                inputs=rating_input_names(target),
                outputs=tuple(str(o) for o in outs),
                input_units=("m/s^2",) * nd,
                output_units=("m/s^2",) * len(outs),
                name=f"{element_id}/rating",
            )
        except (InputError, ValueError) as exc:
            raise InputError(f"{w_r}: {exc}") from None
        specs = data.get("rating_spec") or [{"output": o, "weighting": "Wk", "k": 1.0} for o in outs]
        try:
            spec = tuple(
                RatingPoint(str(s["output"]), str(s.get("weighting", "Wk")), float(s.get("k", 1.0)),
                            str(s.get("label", "")))
                for s in specs
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            raise InputError(f"{where}: rating_spec entries need output, weighting, k") from None
    return FeedbackElement(
        element_id=element_id,
        role=role or str(data.get("role", "user")),
        dofs=target,
        ks=ks,
        rating=rating,
        rating_spec=spec,
        description=f"user element from {where}",
    )
