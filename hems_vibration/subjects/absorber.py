"""Tuned beater-mass vibration absorber across a gearbox strut (paper Section 3.6, Fig. 8).

A beater mass ``m_a`` between spring ``k1`` (to the gearbox-side strut
terminal) and spring ``k2`` (to the airframe-side terminal), in parallel
with the strut of axial stiffness ``K`` (the strut itself belongs to the
vehicle model). With the airframe end fixed and the gearbox end moving by
``u``, the force the strut and the absorber pass to the airframe is
``F = [K + k1 k2 / (k1 + k2 - m_a w^2)] u``, which vanishes at

    m_a w_t^2 = k1 + k2 + k1 k2 / K          (tuned "for the strut stiffness")

With ``k1 = k2 = k``: ``k = K (sqrt(1 + m_a w_t^2 / K) - 1)``. Damping:
``damping_ratio`` of the beater mode (both terminals fixed,
``w_b^2 = (k1 + k2)/m_a``), split over the two springs in proportion to
their stiffness. The depth of the notch is limited by that damping:
``|F/(K u)| ~ w c / |k1 k2 / K - j w c|`` at ``w_t`` with ``c = c1 + c2``.
The element has no rating point.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.subjects.base import FeedbackElement, add_link, mechanical_element
from hems_vibration.subjects.params import ParamSet, ParamSource, ParamSpec, load_params

__all__ = [
    "MODEL",
    "SPECS",
    "load_absorber_params",
    "tuned_spring_stiffness",
    "tuning_frequency_hz",
    "tuned_absorber",
    "absorber_from_file",
    "absorber_for_strut",
]

MODEL = "tuned_absorber"
DEFAULT_FILE = "absorber.yaml"

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("m_a", "mass", "beater mass", positive=True),
    ParamSpec("tuning_frequency", "frequency", "tuning frequency (Nb/rev)", positive=True),
    ParamSpec("damping_ratio", "ratio", "damping ratio of the beater mode"),
)


def load_absorber_params(params: ParamSource = None) -> ParamSet:
    """Validated absorber parameters (SI); ``None`` = config/subjects/absorber.yaml."""
    return load_params(params, SPECS, MODEL, DEFAULT_FILE)


def tuned_spring_stiffness(m_a: float, tuning_hz: float, strut_stiffness: float) -> float:
    """``k = k1 = k2`` (N/m) solving ``m_a w_t^2 = 2 k + k^2 / K``."""
    if not (strut_stiffness > 0 and np.isfinite(strut_stiffness)):
        raise InputError(f"absorber: strut stiffness must be a positive finite N/m value, got {strut_stiffness!r}")
    K = float(strut_stiffness)
    mw2 = m_a * (2 * np.pi * tuning_hz) ** 2
    # K (sqrt(1 + x) - 1) written without cancellation for x = mw2/K << 1
    x = mw2 / K
    return K * x / (np.sqrt(1.0 + x) + 1.0)


def tuning_frequency_hz(m_a: float, k1: float, k2: float, strut_stiffness: float) -> float:
    """Frequency (Hz) where the transmitted force vanishes: ``sqrt((k1+k2+k1 k2/K)/m_a)/(2 pi)``."""
    return float(np.sqrt((k1 + k2 + k1 * k2 / strut_stiffness) / m_a) / (2 * np.pi))


def tuned_absorber(
    element_id: str,
    gbx_dof: str,
    af_dof: str,
    strut_stiffness: float,
    params: ParamSource = None,
    tuning_hz: float | None = None,
    role: str = "absorber",
) -> FeedbackElement:
    """Absorber between the strut terminals ``gbx_dof`` and ``af_dof`` (axial DOFs)."""
    if gbx_dof == af_dof:
        raise InputError(f"absorber {element_id!r}: the two terminals must differ, got {gbx_dof!r} twice")
    p = load_absorber_params(params)
    m_a = p["m_a"]
    f_t = float(tuning_hz) if tuning_hz is not None else p["tuning_frequency"]
    if not (f_t > 0 and np.isfinite(f_t)):
        raise InputError(f"absorber {element_id!r}: tuning frequency must be > 0 Hz, got {tuning_hz!r}")
    k = tuned_spring_stiffness(m_a, f_t, strut_stiffness)
    c_total = 2.0 * p["damping_ratio"] * np.sqrt(2.0 * k * m_a)
    q = ("beater.axial",)
    M = np.array([[m_a]])
    K = np.zeros((3, 3))
    C = np.zeros((3, 3))
    for u in (1, 2):  # 1: gearbox terminal, 2: airframe terminal
        add_link(K, {0: 1.0, u: -1.0}, k)
        add_link(C, {0: 1.0, u: -1.0}, c_total / 2)
    return mechanical_element(
        element_id, role, (gbx_dof, af_dof), M, K, C, q,
        rating_rows=None,
        description=(
            f"tuned absorber m_a={m_a:g} kg, k1=k2={k:.6g} N/m, tuned at {f_t:g} Hz for strut "
            f"stiffness {strut_stiffness:.6g} N/m ({p.source})"
        ),
    )


def absorber_from_file(
    path: str | Path | None,
    element_id: str,
    gbx_dof: str,
    af_dof: str,
    strut_stiffness: float,
    tuning_hz: float | None = None,
) -> FeedbackElement:
    """:func:`tuned_absorber` with parameters from a YAML file (``None`` = default file)."""
    return tuned_absorber(element_id, gbx_dof, af_dof, strut_stiffness, params=path, tuning_hz=tuning_hz)


def absorber_for_strut(
    strut: str, strut_stiffness: float, params: ParamSource = None, tuning_hz: float | None = None
) -> FeedbackElement:
    """Absorber ``absorber_<strut>`` on ``<strut>_gbx.axial`` / ``<strut>_af.axial``."""
    return tuned_absorber(
        f"absorber_{strut}", f"{strut}_gbx.axial", f"{strut}_af.axial", strut_stiffness,
        params=params, tuning_hz=tuning_hz,
    )
