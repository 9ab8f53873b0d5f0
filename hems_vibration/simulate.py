"""Exact zero-order-hold / first-order-hold discretisation and a block-streaming simulator.

``discretize_zoh`` is the exact ZOH of a :class:`StateSpace`: the matrix
exponential of the augmented matrix ``[[A, B], [0, 0]] dt``.
``discretize_foh`` is the exact first-order (triangle) hold, inputs linear
between samples, in its causal form (``scipy.signal.cont2discrete(method="foh")``):
with ``G1 = int_0^dt e^(A s) ds B`` and ``G2 = sum_k A^k dt^(k+1)/(k+2)! B``,
``Ad = e^(A dt)``, ``Bd = G1 + (Ad - I) G2``, ``Cd = C``, ``Dd = D + C G2``; its
state is ``xi = x - G2 u``. Why a FOH at all: a ZOH model of sampled
*continuous* signals lags by half a sample on its state path but not on its
feedthrough ``D`` (4.5 degrees at 25 Hz and 1 kHz), which skews phases between
channels (accelerations, which have a feedthrough, against displacements).

:class:`StreamingSimulator` runs the same discrete model on consecutive
blocks of input samples (``[samples x inputs]``), carrying the state across
blocks, in modal (complex-diagonal) coordinates: ``A = V diag(lam) V^-1``
gives ``z[k+1] = e^(lam dt) z[k] + phi(lam) V^-1 B u[k]`` with
``phi(lam) = (e^(lam dt) - 1)/lam``, i.e. exactly ``expm`` of the augmented
matrix, written per mode (FOH: the same recursion with
``w = (phi + (e^(lam dt) - 1) phi2) V^-1 B u`` and ``phi2 = (e^(lam dt) - 1 - lam dt)/(lam^2 dt)``,
the feedthrough becoming ``D + C G2``). Only one mode of each complex-conjugate pair is
propagated (``y = Re(2 c z)``), and the within-block recursion of each mode
is a vectorised prefix sum, so a block costs a handful of array operations
whatever its length. The output product ``C x`` is then one real matrix
product per block, which is the practical floor of the method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace

__all__ = ["DiscreteStateSpace", "discretize_zoh", "discretize_foh", "StreamingSimulator", "simulate", "HOLDS"]

#: input holds: zero-order (piecewise constant) and first-order (piecewise linear)
HOLDS = ("zoh", "foh")

#: largest decay exponent (natural log) a mode may have over one block for the
#: prefix-sum form; faster modes use a short exact convolution instead.
_MAX_BLOCK_DECAY = 300.0
#: a mode whose per-sample factor |e^(lam dt)| is below this has forgotten
#: its past after a few samples (|.|^l < 1e-17 for l <= 7).
_MIN_SAMPLE_FACTOR = 1e-17


@dataclass(frozen=True, eq=False)
class DiscreteStateSpace:
    """``x[k+1] = Ad x[k] + Bd u[k]``, ``y[k] = C x[k] + D u[k]`` at ``sample_rate_hz``."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sample_rate_hz: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]
    name: str = ""

    @property
    def dt(self) -> float:
        return 1.0 / self.sample_rate_hz

    def as_scipy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """``(Ad, Bd, C, D, dt)`` as accepted by ``scipy.signal.dlsim``."""
        return self.Ad, self.Bd, self.C, self.D, self.dt


def _check_rate(sample_rate_hz: float) -> float:
    fs = float(sample_rate_hz)
    if not np.isfinite(fs) or fs <= 0.0:
        raise InputError(f"sample_rate_hz must be a positive finite number, got {sample_rate_hz!r}")
    return fs


def _discrete(model: StateSpace, fs: float, Ad: np.ndarray, Bd: np.ndarray, D: np.ndarray) -> DiscreteStateSpace:
    """``(Ad, Bd, C, D)`` at ``fs`` with ``model``'s names, units and output matrix."""
    return DiscreteStateSpace(Ad=Ad, Bd=Bd, C=np.array(model.C), D=D, sample_rate_hz=fs, inputs=model.inputs,
                              outputs=model.outputs, input_units=model.input_units,
                              output_units=model.output_units, name=model.name)


def discretize_zoh(model: StateSpace, sample_rate_hz: float) -> DiscreteStateSpace:
    """Exact zero-order-hold discretisation (matrix exponential of the augmented matrix)."""
    fs = _check_rate(sample_rate_hz)
    n, m = model.n_states, model.n_inputs
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = model.A
    aug[:n, n:] = model.B
    E = scipy.linalg.expm(aug / fs)
    return _discrete(model, fs, E[:n, :n].copy(), E[:n, n:].copy(), np.array(model.D))


def discretize_foh(model: StateSpace, sample_rate_hz: float) -> DiscreteStateSpace:
    """Exact first-order-hold discretisation, causal form (state ``x - G2 u``; see the module docstring)."""
    fs = _check_rate(sample_rate_hz)
    n, m = model.n_states, model.n_inputs
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = model.A / fs
    aug[:n, n : n + m] = model.B / fs
    aug[n : n + m, n + m :] = np.eye(m)
    E = scipy.linalg.expm(aug)
    Ad, G1, G2 = E[:n, :n], E[:n, n : n + m], E[:n, n + m :]
    return _discrete(model, fs, Ad.copy(), G1 - G2 + Ad @ G2, np.array(model.D) + model.C @ G2)


def _check_hold(hold: str) -> str:
    if hold not in HOLDS:
        raise InputError(f"hold must be one of {', '.join(HOLDS)}, got {hold!r}")
    return hold


def _discretize(model: StateSpace, sample_rate_hz: float, hold: str) -> DiscreteStateSpace:
    return (discretize_foh if _check_hold(hold) == "foh" else discretize_zoh)(model, sample_rate_hz)


class StreamingSimulator:
    """Block-streaming simulation of a continuous model discretised exactly (ZOH or FOH).

    ``step(u)`` takes one block ``[samples x n_inputs]`` (any length >= 1) and
    returns ``[samples x n_outputs]``; the state carries over to the next call,
    so splitting a signal into blocks of any sizes gives the same output.
    ``max_block`` only sizes the pre-computed power tables (longer blocks are
    processed in pieces). ``hold``: ``"zoh"`` (:func:`discretize_zoh`) or
    ``"foh"`` (:func:`discretize_foh`; ``x0`` and :attr:`state` are then the
    causal FOH state ``x - G2 u``).
    """

    def __init__(
        self,
        model: StateSpace,
        sample_rate_hz: float,
        x0: np.ndarray | None = None,
        max_block: int = 64,
        hold: str = "zoh",
    ) -> None:
        self.model = model
        self.hold = _check_hold(hold)
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        self.dt = 1.0 / self.sample_rate_hz
        self._max_block = int(max(1, max_block))
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        self._n, self._m, self._p = n, m, p
        self._DT = np.ascontiguousarray(model.D.T)
        mf = model.modal_form if n else None
        self._dense = n > 0 and mf.kind != "modal"
        if self._dense:
            # defective / ill-conditioned eigenvectors: exact dense recursion
            dss = _discretize(model, self.sample_rate_hz, self.hold)
            self._Ad, self._Bd = dss.Ad, dss.Bd
            self._CT = np.ascontiguousarray(model.C.T)
            self._DT = np.ascontiguousarray(dss.D.T)
        elif n:
            self._setup_modal(mf)
        self.reset(x0)

    # ------------------------------------------------------------ set-up
    def _setup_modal(self, mf) -> None:
        lam = mf.eigvals
        V, Vinv = mf.left, mf.right
        pos = np.flatnonzero(lam.imag > 0)
        neg = np.flatnonzero(lam.imag < 0)
        real = np.flatnonzero(lam.imag == 0)
        if pos.size == neg.size:
            keep = np.concatenate([real, pos])
            fac = np.concatenate([np.ones(real.size), 2.0 * np.ones(pos.size)])
        else:  # unpaired complex eigenvalues (not expected for a real A): keep all
            keep = np.arange(lam.size)
            fac = np.ones(lam.size)
        lam = lam[keep]
        ldt = lam * self.dt
        ld = np.exp(ldt)
        # phi = (e^(lam dt) - 1)/lam, exact also as lam -> 0
        small = np.abs(ldt) < 1e-8
        safe = np.where(small, 1.0, lam)
        phi = np.where(small, self.dt * (1.0 + ldt / 2.0), np.expm1(ldt) / safe)
        if self.hold == "foh":
            # phi2 = (e^x - 1 - x)/(lam x), x = lam dt; series where the difference cancels
            small2 = np.abs(ldt) < 1e-3
            x = np.where(small2, 1.0, ldt)
            phi2 = np.where(small2, self.dt * (0.5 + ldt / 6.0 + ldt**2 / 24.0 + ldt**3 / 120.0),
                            self.dt * (np.expm1(x) - x) / (x * x))
            # feedthrough D + C G2, G2 = Re(V diag(fac phi2) V^-1 B) over the kept modes
            G2 = ((V[:, keep] * (fac * phi2)[None, :]) @ (Vinv[keep] @ self.model.B)).real
            self._DT = np.ascontiguousarray((self.model.D + self.model.C @ G2).T)
            phi = phi + np.expm1(ldt) * phi2
        L = self._max_block
        decay = -ldt.real  # per-sample log decay
        fast = (decay * L > _MAX_BLOCK_DECAY) | (np.abs(ld) < _MIN_SAMPLE_FACTOR)
        order = np.concatenate([np.flatnonzero(~fast), np.flatnonzero(fast)])
        keep, fac, lam, ld, phi = keep[order], fac[order], lam[order], ld[order], phi[order]
        ns = int((~fast).sum())
        nf = int(fast.sum())
        nc = ns + nf
        self._ns, self._nf, self._nc = ns, nf, nc
        self._V = V[:, keep]
        self._Vinv = Vinv[keep]
        self._fac = fac
        self._ld = ld
        Bt = phi[:, None] * (self._Vinv @ self.model.B)  # (nc, m) complex: w = Bt u
        Ct = (self.model.C @ self._V) * fac[None, :]  # (p, nc) complex: y = Re(Ct z)
        m, p = self._m, self._p
        # real forms: y = Re(Ct z) = [Re z1, Im z1, ...] @ C2 with C2 rows [Re c; -Im c]
        C2 = np.empty((2 * nc, p))
        C2[0::2] = Ct.real.T
        C2[1::2] = -Ct.imag.T
        self._Cs = np.ascontiguousarray(C2[: 2 * ns])
        self._Cf = np.ascontiguousarray(C2[2 * ns :])
        # contiguous work buffers (strided views make the element-wise passes 3x slower)
        self._S = np.zeros((L + 1, ns), dtype=complex)
        self._F = np.zeros((L + 1, nf), dtype=complex)
        self._Y = np.zeros((L, p))
        self._Bt2 = np.empty((m, 2 * nc))  # u @ Bt2 = interleaved complex w
        self._Bt2[:, 0::2] = Bt.real.T
        self._Bt2[:, 1::2] = Bt.imag.T
        k = np.arange(L + 1)[:, None]
        lds = ld[:ns]
        self._pow = lds[None, :] ** k  # lam_d^k, k = 0..L
        self._ipow = lds[None, :] ** (-k[1:])  # lam_d^-(j+1), j = 0..L-1
        if nf:
            mag = np.clip(np.abs(ld[ns:]), 1e-300, 1.0 - 1e-16)
            taps = int(np.clip(np.ceil(np.log(1e-17) / np.log(mag)).max(), 1, L))
            self._taps = taps
            fpow = ld[ns:][None, :] ** np.arange(taps + 1)[:, None]  # (taps+1, nf)
            # powers below 1e-200 contribute nothing at double precision; as
            # subnormals they would slow every pass that touches them ~10x
            fpow[np.abs(fpow) < 1e-200] = 0.0
            self._fpow = fpow
            self._fpow_rev = np.ascontiguousarray(fpow[:taps][::-1].T)  # (nf, taps): lag taps-1 .. 0
            self._Wpad = np.zeros((L + taps, nf), dtype=complex)
        else:
            self._taps = 0

    # ------------------------------------------------------------ state
    def reset(self, x0: np.ndarray | None = None) -> None:
        """Set the state (original coordinates, shape (n_states,)); default zero."""
        n = self._n
        if x0 is None:
            x = np.zeros(n)
        else:
            x = np.asarray(x0, dtype=float).reshape(-1)
            if x.shape != (n,) or not np.all(np.isfinite(x)):
                raise InputError(
                    f"simulator {self.model.name!r}: x0 must be {n} finite values, got shape {x.shape}"
                )
        if self._dense or n == 0:
            self._x = x.copy()
        else:
            self._z = self._Vinv @ x.astype(complex)
        self._samples = 0
        self._view_cache: dict[int, tuple] = {}

    @property
    def state(self) -> np.ndarray:
        """Current state in the model's own coordinates, shape (n_states,)."""
        if self._dense or self._n == 0:
            return self._x.copy()
        return (self._V @ (self._fac * self._z)).real

    @property
    def samples_done(self) -> int:
        """Samples simulated since construction or the last :meth:`reset`."""
        return self._samples

    # ------------------------------------------------------------ stepping
    def step(self, u: np.ndarray) -> np.ndarray:
        """Advance by one block: ``u [samples x n_inputs]`` -> ``y [samples x n_outputs]``."""
        if not (type(u) is np.ndarray and u.dtype == np.float64 and u.ndim == 2):
            u = np.asarray(u, dtype=float)
            if u.ndim == 1 and self._m == 1:
                u = u[:, None]
        if u.ndim != 2 or u.shape[1] != self._m:
            raise InputError(
                f"simulator {self.model.name!r}: input block must be [samples x {self._m}], got {u.shape}"
            )
        N = u.shape[0]
        L = self._max_block
        if N <= L:
            y = self._step_piece(u)
        else:
            y = np.empty((N, self._p))
            for a in range(0, N, L):
                b = min(N, a + L)
                y[a:b] = self._step_piece(u[a:b])
        self._samples += N
        return y

    def _views(self, N: int) -> tuple:
        """Slices of the work buffers and tables for a piece of N samples (cached)."""
        v = self._view_cache.get(N)
        if v is None:
            S = self._S[: N + 1]
            v = (S, S[1:], S[:N].view(float), self._ipow[:N], self._pow[: N + 1], self._Y[:N])
            if self._nf:
                Wpad = self._Wpad[: N + self._taps]
                win = np.lib.stride_tricks.sliding_window_view(Wpad, self._taps, axis=0)  # (N+1, nf, taps)
                v = v + (Wpad[self._taps :], win)
            self._view_cache[N] = v
        return v

    def _step_piece(self, u: np.ndarray) -> np.ndarray:
        N = u.shape[0]
        if self._n == 0:
            return u @ self._DT
        if self._dense:
            X = np.empty((N, self._n))
            x = self._x
            Ad, Bd = self._Ad, self._Bd
            for k in range(N):
                X[k] = x
                x = Ad @ x + Bd @ u[k]
            self._x = x
            return X @ self._CT + u @ self._DT
        ns, nf = self._ns, self._nf
        W = (u @ self._Bt2).view(complex)  # (N, nc): w[k] = Bt u[k]
        S, S1, Sf, ipow, pow_, Y = self._views(N)[:6]
        z = self._z
        if ns:
            # z[k] = ld^k (z0 + sum_{j<k} ld^-(j+1) w[j]): one prefix sum per block
            S[0] = z[:ns]
            np.multiply(W[:, :ns] if nf else W, ipow, out=S1)
            np.cumsum(S, axis=0, out=S)
            np.multiply(S, pow_, out=S)
            np.matmul(Sf, self._Cs, out=Y)
            Y += u @ self._DT
            z[:ns] = S[N]
        else:
            np.matmul(u, self._DT, out=Y)
        if nf:
            # fast modes forget within `taps` samples (|ld|^taps < 1e-17): truncated
            # exact recursion z[k] = ld^k z0 + sum_{l<min(k,taps)} ld^l w[k-1-l],
            # evaluated as one windowed product (rows of Wpad: w[-taps .. N-1],
            # the past being summarised by z0)
            Wnew, win = self._views(N)[6:]
            Wnew[:] = W[:, ns:]
            F = np.einsum("kij,ij->ki", win, self._fpow_rev)
            kk = min(self._taps, N) + 1
            F[:kk] += self._fpow[:kk] * z[ns:]
            Y += F[:N].view(float) @ self._Cf
            z[ns:] = F[N]
        # Flush states far below any physical scale: multiplied by ld^k (down to
        # e^-300 within a piece) they would otherwise become subnormal, and
        # subnormals slow every floating-point pass that touches them ~10x.
        # (A state of 1e-150 of a unit-scaled response is below round-off.)
        tiny = np.abs(z) < 1e-150
        if tiny.any():
            z[tiny] = 0.0
        return Y.copy()


def simulate(
    model: StateSpace,
    u: np.ndarray,
    sample_rate_hz: float,
    x0: np.ndarray | None = None,
    block: int | None = None,
    hold: str = "zoh",
) -> np.ndarray:
    """Simulate a whole signal ``u [samples x n_inputs]`` -> ``[samples x n_outputs]``."""
    sim = StreamingSimulator(model, sample_rate_hz, x0=x0, hold=hold)
    u = np.asarray(u, dtype=float)
    if block is None:
        return sim.step(u)
    return np.concatenate([sim.step(u[a : a + block]) for a in range(0, u.shape[0], block)], axis=0)
