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


def test_defective_matrix_uses_schur_fallback():
    # Jordan block: G(s) = 1/(s+2)^2, eigenvectors not independent
    A = np.array([[-2.0, 1.0], [0.0, -2.0]])
    G = StateSpace(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], ("u",), ("y",), ("N",), ("m",))
    assert G.modal_form.kind == "schur"
    f = np.linspace(0, 3, 31)
    s = 2j * np.pi * f
    np.testing.assert_allclose(G.freqresp(f)[:, 0, 0], 1.0 / (s + 2.0) ** 2, rtol=1e-12)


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
