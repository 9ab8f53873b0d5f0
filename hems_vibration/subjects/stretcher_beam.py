"""Euler–Bernoulli stretcher beam with Hermite cubic finite elements.

Nodes ``0..n_elements`` equally spaced on ``[0, length]``, two DOFs per node
(transverse displacement ``w`` and rotation ``theta = dw/ds``), DOF order
``[w0, theta0, w1, theta1, ...]``. Consistent mass, exact element stiffness.
"""

from __future__ import annotations

import numpy as np

from hems_vibration import disk_cache
from hems_vibration.errors import InputError

__all__ = ["beam_matrices", "hermite_row", "beam_modal_damping"]


def _check(n_elements: int, length: float) -> None:
    if int(n_elements) != n_elements or n_elements < 1:
        raise InputError(f"stretcher beam: n_elements must be a whole number >= 1, got {n_elements!r}")
    if not np.isfinite(length) or length <= 0:
        raise InputError(f"stretcher beam: length must be > 0 m, got {length!r}")


def beam_matrices(n_elements: int, length: float, EI: float, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness ``[2(n+1) x 2(n+1)]`` of a uniform beam (mass in kg, EI in N m^2)."""
    _check(n_elements, length)
    n = int(n_elements)
    h = length / n
    mu = mass / length
    ke = EI / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
    )
    me = mu * h / 420.0 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
    )
    N = 2 * (n + 1)
    M = np.zeros((N, N))
    K = np.zeros((N, N))
    for e in range(n):
        s = slice(2 * e, 2 * e + 4)
        M[s, s] += me
        K[s, s] += ke
    return M, K


def hermite_row(n_elements: int, length: float, station: float) -> np.ndarray:
    """Coefficients ``a`` with ``w(station) = a . q`` (cubic Hermite interpolation)."""
    _check(n_elements, length)
    if not (-1e-12 <= station <= length + 1e-12):
        raise InputError(f"stretcher beam: station {station} m outside [0, {length}] m")
    n = int(n_elements)
    h = length / n
    e = min(int(station // h), n - 1)
    xi = (station - e * h) / h
    N1 = 1 - 3 * xi**2 + 2 * xi**3
    N2 = h * (xi - 2 * xi**2 + xi**3)
    N3 = 3 * xi**2 - 2 * xi**3
    N4 = h * (-(xi**2) + xi**3)
    a = np.zeros(2 * (n + 1))
    a[2 * e : 2 * e + 4] = (N1, N2, N3, N4)
    return a


def beam_modal_damping(M: np.ndarray, K: np.ndarray, ratio: float) -> np.ndarray:
    """Damping matrix giving every elastic free-free mode the damping ``ratio``.

    ``C = M Phi diag(2 ratio omega) Phi^T M`` with mass-normalised modes; the
    two rigid-body modes get none (the supports and the cushion carry them).
    The paper gives no litter damping; this keeps its bending modes
    asymptotically stable without Rayleigh damping's overdamped high modes.

    Kept on disk (:mod:`hems_vibration.disk_cache`, keyed by ``M``, ``K``, ``ratio`` and
    this module's source): the generalised eigenproblem needs scipy.linalg, whose import
    (0.43 s of CPU) was most of what building the patient cost the rater node and the
    patient's subject node at every start.
    """
    M, K = np.ascontiguousarray(M, dtype=float), np.ascontiguousarray(K, dtype=float)
    where = disk_cache.cache_dir()
    if where is None:
        return _modal_damping(M, K, ratio)
    key = disk_cache.content_key(("hems_vibration.subjects.stretcher_beam",), repr((M.shape, K.shape)).encode(),
                                 M.tobytes(), K.tobytes(), float(ratio).hex().encode())
    return disk_cache.cached("beam_damping", key, where, lambda: _modal_damping(M, K, ratio),
                             lambda got: isinstance(got, np.ndarray) and got.shape == M.shape)


def _modal_damping(M: np.ndarray, K: np.ndarray, ratio: float) -> np.ndarray:
    import scipy.linalg

    w2, Phi = scipy.linalg.eigh(K, M)
    w = np.sqrt(np.clip(w2, 0.0, None))
    w[:2] = 0.0  # rigid-body modes of the free beam
    MP = M @ Phi
    C = MP @ np.diag(2.0 * ratio * w) @ MP.T
    return 0.5 * (C + C.T)
