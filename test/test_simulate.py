"""ZOH discretisation and the block-streaming simulator against scipy and analytic steady state."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from hems_vibration.errors import InputError
from hems_vibration.simulate import StreamingSimulator, _scan_classes, discretize_foh, discretize_zoh, simulate
from hems_vibration.statespace import StateSpace

FS = 1000.0


def _modal_model(seed: int = 3, n_pairs: int = 8, m: int = 2, p: int = 3, fast: bool = True) -> StateSpace:
    """Lightly damped modes 2-150 Hz, plus very fast real poles (massless-node like)."""
    # modal blocks in real (rotation) form
    rng = np.random.default_rng(seed)
    blocks = []
    for f, z in zip(np.sort(rng.uniform(2, 150, n_pairs)), rng.uniform(0.01, 0.05, n_pairs)):
        w = 2 * np.pi * f
        wd = w * np.sqrt(1 - z * z)
        blocks.append(np.array([[-z * w, wd], [-wd, -z * w]]))
    if fast:
        blocks += [np.array([[-3.0e4]]), np.array([[-2.0e5]]), np.array([[-800.0]])]
    A0 = np.zeros((sum(b.shape[0] for b in blocks),) * 2)
    i = 0
    for b in blocks:
        A0[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    n = A0.shape[0]
    # orthogonal mixing keeps A normal, so expm (the dlsim reference) is itself
    # accurate to round-off; companion-form blocks of norm w^2 would not be
    T, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = T @ A0 @ T.T
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)),
                      tuple(f"u{k}" for k in range(m)), tuple(f"y{k}" for k in range(p)),
                      ("N",) * m, ("m/s^2",) * p, name="modal")


@pytest.mark.parametrize("hold, discretize", [("zoh", discretize_zoh), ("foh", discretize_foh)])
def test_discretisation_matches_scipy_cont2discrete(hold, discretize):
    G = _modal_model()
    d = discretize(G, FS)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((G.A, G.B, G.C, G.D), 1 / FS, method=hold)
    np.testing.assert_allclose(d.Ad, Ad, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(d.Bd, Bd, rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(d.C, Cd)
    np.testing.assert_allclose(d.D, Dd, rtol=1e-10, atol=1e-14)


def test_streaming_equals_dlsim():
    G = _modal_model()
    rng = np.random.default_rng(1)
    u = rng.standard_normal((3000, G.n_inputs))
    x0 = rng.standard_normal(G.n_states)
    _, y_ref, x_ref = scipy.signal.dlsim(discretize_zoh(G, FS).as_scipy(), u, x0=x0)
    sim = StreamingSimulator(G, FS, x0=x0)
    y = np.concatenate([sim.step(u[a : a + 50]) for a in range(0, len(u), 50)])
    scale = np.abs(y_ref).max()
    assert np.abs(y - y_ref).max() <= 1e-9 * scale
    # the state carried across blocks is the model's own state
    Ad, Bd = discretize_zoh(G, FS).Ad, discretize_zoh(G, FS).Bd
    x_next = Ad @ x_ref[-1] + Bd @ u[-1]
    np.testing.assert_allclose(sim.state, x_next, rtol=0, atol=1e-9 * np.abs(x_next).max())
    assert np.abs(sim._ld).min() < 1e-80  # a pole that forgets within one sample was streamed


def test_block_boundaries_do_not_matter():
    G = _modal_model(seed=5)
    u = np.random.default_rng(2).standard_normal((1000, G.n_inputs))
    whole = simulate(G, u, FS)
    sizes = [1, 7, 50, 3, 64, 65, 200, 1, 609]
    sim = StreamingSimulator(G, FS)
    parts, a = [], 0
    for s in sizes:
        parts.append(sim.step(u[a : a + s]))
        a += s
    assert a == len(u)
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12 * np.abs(whole).max())
    assert sim.samples_done == len(u)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
@pytest.mark.parametrize("chunk", [1, 3, 7, 16, 32])
def test_every_chunk_length_gives_the_dlsim_output(chunk, hold):
    # the lifted chunk tables (free response, Toeplitz of Markov parameters,
    # chunk increments) against the plain recursion, with partial last chunks
    # (50 = 7 * 7 + 1) and poles that forget within one sample
    G = _modal_model(seed=11)
    rng = np.random.default_rng(6)
    u = rng.standard_normal((700, G.n_inputs))
    x0 = rng.standard_normal(G.n_states)
    sys_d = scipy.signal.cont2discrete((G.A, G.B, G.C, G.D), 1 / FS, method=hold)
    _, y_ref, x_ref = scipy.signal.dlsim(sys_d, u, x0=x0)
    sim = StreamingSimulator(G, FS, x0=x0, hold=hold, chunk=chunk)
    assert sim.chunk_for(50) == chunk
    ns, nf = _scan_classes(sim._decay, chunk, 50 // chunk)
    assert 0 < ns < sim._decay.size and nf < sim._decay.size  # closed-form and forgetting modes
    assert (nf > ns) == (chunk == 1)  # chunk 1: the -3e4 rad/s pole is stepped chunk by chunk
    y = np.concatenate([sim.step(u[a : a + 50]) for a in range(0, len(u), 50)])
    assert np.abs(y - y_ref).max() <= 1e-9 * np.abs(y_ref).max()
    x_next = sys_d[0] @ x_ref[-1] + sys_d[1] @ u[-1]
    np.testing.assert_allclose(sim.state, x_next, rtol=0, atol=1e-9 * np.abs(x_next).max())


@pytest.mark.parametrize("chunk", [None, 1, 10])
def test_closed_form_scan_at_its_decay_limit(chunk):
    # a real pole decaying by e^290 over a 50-sample block (inverse powers up to
    # e^290 in the closed-form scan) next to a 2 Hz mode, states of mixed scale
    A = np.zeros((3, 3))
    A[0, 0] = -5.8e3
    w, z = 2 * np.pi * 2.0, 0.01
    A[1:, 1:] = [[-z * w, w], [-w, -z * w]]
    T, _ = np.linalg.qr(np.random.default_rng(8).standard_normal((3, 3)))
    rng = np.random.default_rng(9)
    G = StateSpace(T @ A @ T.T, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), np.zeros((2, 2)),
                   ("a", "b"), ("y0", "y1"), ("N", "N"), ("m", "m"))
    u = rng.standard_normal((1000, 2)) * np.repeat(10.0 ** rng.uniform(-6, 6, 20), 50)[:, None]
    x0 = rng.standard_normal(3)
    _, y_ref, _ = scipy.signal.dlsim(discretize_zoh(G, FS).as_scipy(), u, x0=x0)
    sim = StreamingSimulator(G, FS, x0=x0, chunk=chunk)
    y = np.concatenate([sim.step(u[a : a + 50]) for a in range(0, len(u), 50)])
    # block by block against the block's own scale (inputs span 12 decades)
    for a in range(0, len(u), 50):
        scale = np.abs(y_ref[a : a + 50]).max()
        assert np.abs(y[a : a + 50] - y_ref[a : a + 50]).max() <= 1e-9 * scale


def test_chunk_choice_and_errors():
    G = _modal_model()
    sim = StreamingSimulator(G, FS)
    for n in (1, 7, 50, 64, 1000):
        assert 1 <= sim.chunk_for(n) <= min(n, 32)
    for bad in (0, 33, 2.5, "5"):
        with pytest.raises(InputError, match="chunk"):
            StreamingSimulator(G, FS, chunk=bad)


def test_decayed_states_are_flushed_not_left_subnormal():
    G = _modal_model(seed=2)
    sim = StreamingSimulator(G, FS, x0=np.full(G.n_states, 1e-160))  # far below round-off of any response
    for _ in range(16):
        y = sim.step(np.zeros((50, G.n_inputs)))
    assert np.all(sim.state == 0.0) and np.all(y == 0.0)


def test_sine_steady_state_rms_matches_frequency_response():
    G = _modal_model(seed=7, fast=False).select(outputs=["y0"], inputs=["u0"])
    f0, amp = 25.0, 3.0
    t = np.arange(int(6 * FS)) / FS
    u = (amp * np.sin(2 * np.pi * f0 * t))[:, None]
    y = simulate(G, u, FS, block=50)[:, 0]
    tail = y[-int(2 * FS):]  # after > 4 s every mode (>= 2 Hz, 1 %) has decayed
    expected = np.abs(G.freqresp([f0])[0, 0, 0]) * amp / np.sqrt(2)
    assert abs(np.sqrt(np.mean(tail**2)) / expected - 1) < 0.005


def test_defective_model_falls_back_to_dense_recursion():
    A = np.array([[-30.0, 1.0], [0.0, -30.0]])
    G = StateSpace(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.5]], ("u",), ("y",), ("N",), ("m",))
    u = np.random.default_rng(0).standard_normal((400, 1))
    _, y_ref, _ = scipy.signal.dlsim(discretize_zoh(G, FS).as_scipy(), u)
    y = simulate(G, u, FS, block=37)
    np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-12)


def test_static_model_and_input_errors():
    G = StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[2.0, -1.0]],
                   ("a", "b"), ("y",), ("N", "N"), ("m",))
    u = np.arange(10.0).reshape(5, 2)
    np.testing.assert_allclose(simulate(G, u, FS)[:, 0], 2 * u[:, 0] - u[:, 1])
    sim = StreamingSimulator(_modal_model(), FS)
    with pytest.raises(InputError, match="input block"):
        sim.step(np.zeros((10, 5)))
    with pytest.raises(InputError, match="sample_rate_hz"):
        StreamingSimulator(G, 0.0)
    with pytest.raises(InputError, match="x0"):
        sim.reset(np.zeros(3))


# ------------------------------------------------------------ first-order hold

def test_foh_streaming_equals_scipy_foh_dlsim():
    G = _modal_model()
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3000, G.n_inputs))
    x0 = rng.standard_normal(G.n_states)
    sys_d = scipy.signal.cont2discrete((G.A, G.B, G.C, G.D), 1 / FS, method="foh")
    _, y_ref, x_ref = scipy.signal.dlsim(sys_d, u, x0=x0)
    sim = StreamingSimulator(G, FS, x0=x0, hold="foh")
    y = np.concatenate([sim.step(u[a : a + 50]) for a in range(0, len(u), 50)])
    assert np.abs(y - y_ref).max() <= 1e-9 * np.abs(y_ref).max()
    x_next = sys_d[0] @ x_ref[-1] + sys_d[1] @ u[-1]  # the causal FOH state carried on
    np.testing.assert_allclose(sim.state, x_next, rtol=0, atol=1e-9 * np.abs(x_next).max())
    assert np.abs(sim._ld).min() < 1e-80


def test_foh_block_boundaries_do_not_matter():
    G = _modal_model(seed=5)
    u = np.random.default_rng(2).standard_normal((1000, G.n_inputs))
    whole = simulate(G, u, FS, hold="foh")
    sim = StreamingSimulator(G, FS, hold="foh")
    parts, a = [], 0
    for s in [1, 7, 50, 3, 64, 65, 200, 1, 609]:
        parts.append(sim.step(u[a : a + s]))
        a += s
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_foh_has_no_half_sample_lag():
    # a sampled sine through the model: the FOH response matches the frequency
    # response to the interpolation error of the sine (~(w dt)^2 / 12); the ZOH
    # state path lags by w dt / 2 (4.5 deg at 25 Hz, 1 kHz)
    G = _modal_model(seed=7, fast=False).select(outputs=["y0"], inputs=["u0"])
    f0 = 25.0
    u = np.exp(2j * np.pi * f0 * np.arange(int(6 * FS)) / FS)
    H = G.freqresp([f0])[0, 0, 0]
    tail = slice(-int(2 * FS), None)
    err = {}
    for hold in ("foh", "zoh"):
        y = simulate(G, u.real[:, None], FS, block=64, hold=hold)[:, 0] \
            + 1j * simulate(G, u.imag[:, None], FS, block=64, hold=hold)[:, 0]
        err[hold] = abs(np.mean(y[tail] / u[tail]) / H - 1)
    assert err["foh"] < (2 * np.pi * f0 / FS) ** 2 / 12 * 1.5
    assert err["zoh"] > 10 * err["foh"]


def test_foh_defective_model_dense_fallback_and_hold_error():
    A = np.array([[-30.0, 1.0], [0.0, -30.0]])
    G = StateSpace(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.5]], ("u",), ("y",), ("N",), ("m",))
    u = np.random.default_rng(0).standard_normal((400, 1))
    _, y_ref, _ = scipy.signal.dlsim(scipy.signal.cont2discrete((G.A, G.B, G.C, G.D), 1 / FS, method="foh"), u)
    np.testing.assert_allclose(simulate(G, u, FS, block=37, hold="foh"), y_ref, rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="hold"):
        StreamingSimulator(G, FS, hold="tustin")
