"""The strut-to-hub least squares in closed form against numpy's SVD and lstsq (independent references).

``StrutToHub.hub_phasors`` solves, per sample, the column-scaled normal equations of a
struts x 3 response with a closed-form 3x3 Cholesky and checks the scaled condition
number with the closed-form eigenvalues of the 3x3 Gram matrix.
"""

from __future__ import annotations

import numpy as np
import pytest

from hems_vibration.graph_core.sources import _cholesky_solve_3x3, _condition_3x3


def entries(G: np.ndarray) -> tuple[np.ndarray, ...]:
    """The six entries of a batch of (B, 3, 3) Hermitian matrices, as the closed forms take them."""
    return (G[:, 0, 0].real, G[:, 1, 1].real, G[:, 2, 2].real, G[:, 1, 0], G[:, 2, 0], G[:, 2, 1])


def scaled(rng: np.random.Generator, b: int, struts: int = 4) -> np.ndarray:
    H = rng.standard_normal((b, struts, 3)) + 1j * rng.standard_normal((b, struts, 3))
    return H / np.linalg.norm(H, axis=1)[:, None, :]


def test_condition_numbers_equal_the_squared_svd_ratio() -> None:
    A = scaled(np.random.default_rng(4), 2000)
    sv = np.linalg.svd(A, compute_uv=False)
    G = np.einsum("bki,bkj->bij", A.conj(), A)
    ref = (sv[:, 0] / sv[:, -1]) ** 2
    keep = ref <= 30.0 ** 2  # the range the check decides in
    assert keep.sum() > 1000
    np.testing.assert_allclose(_condition_3x3(entries(G))[keep], ref[keep], rtol=1e-11)
    # and the decision is the same either side of the limit
    assert np.array_equal(np.sqrt(_condition_3x3(entries(G))) <= 30.0, sv[:, 0] / sv[:, -1] <= 30.0)


def test_solution_equals_lstsq_per_sample() -> None:
    rng = np.random.default_rng(5)
    A = scaled(rng, 300, struts=5)
    P = rng.standard_normal((300, 5)) + 1j * rng.standard_normal((300, 5))
    G = np.einsum("bki,bkj->bij", A.conj(), A)
    rhs = np.einsum("bki,bk->ib", A.conj(), P)
    got = np.stack(_cholesky_solve_3x3(entries(G), (rhs[0], rhs[1], rhs[2])), axis=1)
    sv = np.linalg.svd(A, compute_uv=False)
    for k in np.flatnonzero(sv[:, 0] / sv[:, -1] <= 30.0):
        ref = np.linalg.lstsq(A[k], P[k], rcond=None)[0]
        np.testing.assert_allclose(got[k], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("rank_deficient", ["repeated column", "zero combination"])
def test_singular_responses_are_refused(rank_deficient: str) -> None:
    A = scaled(np.random.default_rng(6), 8)
    if rank_deficient == "repeated column":
        A[:, :, 2] = A[:, :, 0]
    else:
        A[:, :, 2] = (A[:, :, 0] + A[:, :, 1]) / np.linalg.norm(A[:, :, 0] + A[:, :, 1], axis=1)[:, None]
    G = np.einsum("bki,bkj->bij", A.conj(), A)
    assert np.all(np.sqrt(_condition_3x3(entries(G))) > 1e6)


def test_multi_column_solve_equals_numpy_solve() -> None:
    # the phasor tracker's real symmetric 3x3 normal equations, several channels at once
    rng = np.random.default_rng(7)
    ph = rng.uniform(0.0, 60.0, (400, 300))
    c, s = np.cos(ph), np.sin(ph)
    G = np.empty((400, 3, 3))
    G[:, 0] = np.stack([np.full(400, 300.0), c.sum(1), s.sum(1)], axis=1)
    G[:, 1] = np.stack([c.sum(1), (c * c).sum(1), (c * s).sum(1)], axis=1)
    G[:, 2] = np.stack([s.sum(1), (c * s).sum(1), (s * s).sum(1)], axis=1)
    b = rng.standard_normal((400, 3, 5))
    ref = np.linalg.solve(G, b)
    x = _cholesky_solve_3x3(entries(G), (b[:, 0].T, b[:, 1].T, b[:, 2].T))   # 5 right-hand sides
    np.testing.assert_allclose(np.stack([xi.T for xi in x], axis=1), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
