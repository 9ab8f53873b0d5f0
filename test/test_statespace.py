"""StateSpace: validation, names, modal frequency response (vs direct solves), stability."""

from __future__ import annotations

import numpy as np
import pytest

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace, UnstableModelError


def _random_stable(n: int, m: int, p: int, seed: int = 0) -> StateSpace:
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, n))
    A = X - (np.abs(np.linalg.eigvals(X)).max() + 0.5) * np.eye(n)
    return StateSpace(
        A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)),
        inputs=tuple(f"u{i}" for i in range(m)), outputs=tuple(f"y{i}" for i in range(p)),
        input_units=("N",) * m, output_units=("m",) * p, name="rand",
    )


def _direct(G: StateSpace, f: np.ndarray) -> np.ndarray:
    out = []
    for fk in f:
        s = 2j * np.pi * fk
        out.append(G.C @ np.linalg.solve(s * np.eye(G.n_states) - G.A, G.B) + G.D)
    return np.array(out)


def test_freqresp_matches_direct_solve():
    G = _random_stable(12, 3, 4)
    f = np.linspace(0.0, 5.0, 57)
    H = G.freqresp(f)
    assert H.shape == (57, 4, 3)
    assert G.modal_form.kind == "modal"
    np.testing.assert_allclose(H, _direct(G, f), rtol=1e-10, atol=1e-12 * np.abs(H).max())


def test_defective_matrix_takes_the_refined_solve():
    # Jordan block: G(s) = 1/(s+2)^2, eigenvectors not independent
    A = np.array([[-2.0, 1.0], [0.0, -2.0]])
    G = StateSpace(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], ("u",), ("y",), ("N",), ("m",))
    assert G.modal_form.kind == "dense" and not G.modal_form.freqresp_modal
    np.testing.assert_allclose(G.poles(), [-2.0, -2.0], atol=1e-7)  # a double pole: sqrt(eps) splitting
    f = np.linspace(0, 3, 31)
    s = 2j * np.pi * f
    np.testing.assert_allclose(G.freqresp(f)[:, 0, 0], 1.0 / (s + 2.0) ** 2, rtol=1e-12)
    np.testing.assert_allclose(G.freqresp(f, method="dense")[:, 0, 0], 1.0 / (s + 2.0) ** 2, rtol=1e-12)
    G.check_stable()


def test_refined_solve_with_empty_rows_of_a():
    # free mass (double integrator, defective): the last row of A is empty
    G = StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 1.0]], [[0.0], [0.0]],
                   ("u",), ("x", "v"), ("N",), ("m", "m/s"), name="free")
    assert not G.modal_form.freqresp_modal
    f = np.array([0.5, 2.0])
    s = 2j * np.pi * f
    for method in ("modal", "dense"):
        H = G.freqresp(f, method=method)
        np.testing.assert_allclose(H[:, 0, 0], 1.0 / s**2, rtol=1e-13)
        np.testing.assert_allclose(H[:, 1, 0], 1.0 / s, rtol=1e-13)


def _stiff_chain(k_stiff: float) -> StateSpace:
    """Base-excited mass (1 kg, soft spring 1e4 N/m and damper 20 N s/m to the
    base) with a Maxwell element to ground: a stiff spring ``k_stiff`` to a
    massless node on a 1 N s/m damper (first-order state, pole ~ -k_stiff): a
    stand-in for the stretcher's cushion states. Input: base displacement;
    output: force of the soft spring on the base."""
    k1, c1, c2, m = 1.0e4, 20.0, 1.0, 1.0
    # states [x, v, q]: m x'' = k1 (u - x) - c1 v + k_stiff (q - x);  c2 q' = k_stiff (x - q)
    A = np.array([[0.0, 1.0, 0.0],
                  [-(k1 + k_stiff) / m, -c1 / m, k_stiff / m],
                  [k_stiff / c2, 0.0, -k_stiff / c2]])
    B = np.array([[0.0], [k1 / m], [0.0]])
    C = np.array([[-k1, 0.0, 0.0]])
    D = np.array([[k1]])
    return StateSpace(A, B, C, D, ("base:disp",), ("base:force",), ("m",), ("N",), name="chain")


def test_refined_solve_matches_direct_long_double_solve():
    # against an independent direct solve: dense in np.clongdouble by Gauss-Jordan
    G = _stiff_chain(1.0e9)
    f = np.array([0.01, 1.0, 25.0, 1e3])
    ref = []
    for fk in f:
        s = np.clongdouble(2j * np.pi * fk)
        M = s * np.eye(3, dtype=np.clongdouble) - G.A.astype(np.clongdouble)
        Mb = np.hstack([M, G.B.astype(np.clongdouble)])
        for i in range(3):  # Gauss-Jordan with partial pivoting in extended precision
            piv = i + int(np.argmax(np.abs(Mb[i:, i])))
            Mb[[i, piv]] = Mb[[piv, i]]
            Mb[i] /= Mb[i, i]
            for r in range(3):
                if r != i:
                    Mb[r] -= Mb[r, i] * Mb[i]
        ref.append(complex((G.C.astype(np.clongdouble) @ Mb[:, 3:])[0, 0] + G.D[0, 0]))
    ref = np.array(ref)
    for H in (G.freqresp(f)[:, 0, 0], G.freqresp(f, method="dense")[:, 0, 0]):
        np.testing.assert_allclose(H, ref, rtol=1e-10)


def test_poles_are_the_balanced_eigenvalues_on_every_path():
    G = _stiff_chain(1.0e7)
    lam = np.linalg.eigvals(G.A.astype(float))  # 3x3: LAPACK's own balancing is enough here
    np.testing.assert_allclose(np.sort_complex(G.poles()), np.sort_complex(lam), rtol=1e-9)
    assert G.is_stable()


def test_a_selection_made_before_the_decomposition_shares_it(monkeypatch):
    import hems_vibration.statespace as st

    G = _random_stable(8, 3, 2)
    sub = G.select(outputs=["y1"], inputs=["u0", "u2"])   # nothing decomposed yet
    calls = []
    real = st._decompose
    monkeypatch.setattr(st, "_decompose", lambda A: calls.append(1) or real(A))
    assert sub.modal_form is G.modal_form and G.select(outputs=["y0"]).modal_form is G.modal_form
    assert len(calls) == 1


def test_selections_share_the_decompositions():
    G = _random_stable(8, 3, 2)
    G.modal_form
    sub = G.select(outputs=["y1"], inputs=["u0", "u2"])
    assert sub.modal_form is G.modal_form
    assert G.renamed(name="other").modal_form is G.modal_form
    # the Schur solver of a stiff model, made by one selection, serves the others
    S = _stiff_chain(1.0e9)
    S.modal_form
    assert not S.modal_form.freqresp_modal
    a, b = S.select(outputs=["base:force"]), S.renamed(name="again")
    a.freqresp([25.0])
    solver = S.modal_form.lazy["schur"]
    b.freqresp([12.5])
    assert b.modal_form.lazy["schur"] is solver


def test_select_and_indices_keep_given_order():
    G = _random_stable(6, 3, 4)
    sub = G.select(outputs=["y3", "y0"], inputs=["u2"])
    assert sub.outputs == ("y3", "y0") and sub.inputs == ("u2",)
    H = G.freqresp([0.7])
    np.testing.assert_allclose(sub.freqresp([0.7])[0], H[0][np.ix_([3, 0], [2])], rtol=1e-12)
    np.testing.assert_array_equal(G.output_index(["y2", "y1"]), [2, 1])
    np.testing.assert_array_equal(G.input_index("u1"), [1])
    with pytest.raises(InputError, match="no output named 'y9'"):
        G.select(outputs=["y9"])
    with pytest.raises(InputError, match="no input named 'hub.fz'"):
        G.input_index(["hub.fz"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(A=np.zeros((2, 3))), "square|shape"),
        (dict(B=np.zeros((3, 1))), "B has shape"),
        (dict(C=np.full((1, 2), np.nan)), "not finite"),
        (dict(outputs=("y", "y"), C=np.zeros((2, 2)), D=np.zeros((2, 1)), output_units=("m", "m")), "not unique"),
        (dict(input_units=()), "input units"),
    ],
)
def test_validation_errors(kwargs, match):
    base = dict(A=-np.eye(2), B=np.ones((2, 1)), C=np.ones((1, 2)), D=np.zeros((1, 1)),
                inputs=("u",), outputs=("y",), input_units=("N",), output_units=("m",), name="bad")
    base.update(kwargs)
    with pytest.raises(InputError, match=match):
        StateSpace(**base)


def test_arrays_are_read_only_copies():
    A = -np.eye(2)
    G = StateSpace(A, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)), ("u",), ("y",), ("N",), ("m",))
    A[0, 0] = 5.0
    assert G.A[0, 0] == -1.0
    with pytest.raises(ValueError):
        G.A[0, 0] = 3.0


def test_check_stable():
    _random_stable(5, 1, 1).check_stable("random")
    unstable = StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], ("u",), ("y",), ("N",), ("m",), name="u")
    with pytest.raises(UnstableModelError, match="unstable"):
        unstable.check_stable("the vehicle")
    assert issubclass(UnstableModelError, InputError)
    # free rigid body: double integrator -> marginal, not asymptotically stable
    marginal = StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]],
                          ("u",), ("y",), ("N",), ("m",), name="free")
    with pytest.raises(UnstableModelError, match="marginally"):
        marginal.check_stable()
    assert not marginal.is_stable()


def test_frequency_at_pole_is_an_error():
    G = StateSpace([[0.0]], [[1.0]], [[1.0]], [[0.0]], ("u",), ("y",), ("N",), ("m",), name="integrator")
    with pytest.raises(InputError, match="pole"):
        G.freqresp([0.0])


def test_static_gain_model():
    G = StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[2.0, 3.0]],
                   ("a", "b"), ("y",), ("N", "N"), ("m",))
    np.testing.assert_allclose(G.freqresp([1.0, 2.0]), [[[2.0, 3.0]], [[2.0, 3.0]]])
    G.check_stable()
