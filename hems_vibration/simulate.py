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
propagated (``y = Re(2 c z)``). A block is cut into chunks of a few samples,
each lifted into one linear map (free response of the chunk-start state plus
the in-chunk Toeplitz of Markov parameters), so a block costs one product for
the chunk increments, a short scan over the chunk starts and one product for
all outputs, whatever its length; the output product ``C x`` it contains is
the practical floor of any output-per-sample method (``docs/dynamics.md`` §5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace

__all__ = ["DiscreteStateSpace", "discretize_zoh", "discretize_foh", "StreamingSimulator", "simulate", "HOLDS"]

#: input holds: zero-order (piecewise constant) and first-order (piecewise linear)
HOLDS = ("zoh", "foh")

#: longest chunk (samples): the lifted tables grow as chunk^2 m p
_MAX_CHUNK = 32
#: cost-model constants (microseconds) fitted to numpy/OpenBLAS timings on the
#: bench machine: one ufunc call, one complex element of an element-wise pass,
#: one multiply-add of a matrix product, packing one weight of a product
_UFUNC_US = 0.35
_ELEMENT_US = 1.3e-3
_MAC_US = 0.025e-3
_WEIGHT_US = 0.18e-3
#: largest log decay over a block for the closed-form scan (inverse powers <= e^300)
_MAX_SCAN_DECAY = 300.0
#: plans (tables and buffers) kept, one per block length met
_MAX_PLANS = 16
#: blocks between checks for decayed (near-subnormal) modal states
_FLUSH_EVERY = 8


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
    import scipy.linalg  # on use (see statespace._balance)

    fs = _check_rate(sample_rate_hz)
    n, m = model.n_states, model.n_inputs
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = model.A
    aug[:n, n:] = model.B
    E = scipy.linalg.expm(aug / fs)
    return _discrete(model, fs, E[:n, :n].copy(), E[:n, n:].copy(), np.array(model.D))


def _foh_parts(model: StateSpace, fs: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Ad = e^(A dt)``, ``G1`` and ``G2 = sum_k A^k dt^(k+1)/(k+2)! B`` of the FOH: one matrix
    exponential of the augmented matrix (the causal state is ``x - G2 u``)."""
    import scipy.linalg

    n, m = model.n_states, model.n_inputs
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = model.A / fs
    aug[:n, n : n + m] = model.B / fs
    aug[n : n + m, n + m :] = np.eye(m)
    E = scipy.linalg.expm(aug)
    return E[:n, :n].copy(), E[:n, n : n + m].copy(), E[:n, n + m :].copy()


def _foh_discrete(model: StateSpace, fs: float, Ad: np.ndarray, G1: np.ndarray, G2: np.ndarray) -> DiscreteStateSpace:
    return _discrete(model, fs, Ad, G1 - G2 + Ad @ G2, np.array(model.D) + model.C @ G2)


def discretize_foh(model: StateSpace, sample_rate_hz: float) -> DiscreteStateSpace:
    """Exact first-order-hold discretisation, causal form (state ``x - G2 u``; see the module docstring)."""
    fs = _check_rate(sample_rate_hz)
    return _foh_discrete(model, fs, *_foh_parts(model, fs))


def _check_hold(hold: str) -> str:
    if hold not in HOLDS:
        raise InputError(f"hold must be one of {', '.join(HOLDS)}, got {hold!r}")
    return hold


class StreamingSimulator:
    """Block-streaming simulation of a continuous model discretised exactly (ZOH or FOH).

    ``step(u)`` takes one block ``[samples x n_inputs]`` (any length >= 1) and
    returns ``[samples x n_outputs]``; the state carries over to the next call,
    so splitting a signal into blocks of any sizes gives the same output.
    ``max_block`` bounds the samples processed in one pass (work buffers);
    ``chunk`` fixes the chunk length in samples (default: chosen per block length
    from the model's size, see :meth:`chunk_for`). ``hold``: ``"zoh"``
    (:func:`discretize_zoh`) or ``"foh"`` (:func:`discretize_foh`; ``x0`` and
    :attr:`state` are then the causal FOH state ``x - G2 u``).
    """

    def __init__(
        self,
        model: StateSpace,
        sample_rate_hz: float,
        x0: np.ndarray | None = None,
        max_block: int = 1024,
        hold: str = "zoh",
        chunk: int | None = None,
    ) -> None:
        self.model = model
        self.hold = _check_hold(hold)
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        self.dt = 1.0 / self.sample_rate_hz
        self._max_block = int(max(1, max_block))
        if chunk is not None and not (isinstance(chunk, (int, np.integer)) and 1 <= chunk <= _MAX_CHUNK):
            raise InputError(f"simulator {model.name!r}: chunk must be an integer in 1..{_MAX_CHUNK}, got {chunk!r}")
        self._chunk = None if chunk is None else int(chunk)
        n, m, p = model.n_states, model.n_inputs, model.n_outputs
        self._n, self._m, self._p = n, m, p
        self._DT = np.ascontiguousarray(model.D.T)
        mf = model.modal_form if n else None
        self._dense = n > 0 and mf.kind != "modal"
        self._modal = n > 0 and not self._dense
        #: FOH: the causal state is ``x - G2 u`` (zero for ZOH); see :meth:`physical_state`
        self._G2 = np.zeros((n, m))
        if self._dense:
            # defective / ill-conditioned eigenvectors: exact dense recursion
            if self.hold == "foh":  # one matrix exponential for the model and its G2
                parts = _foh_parts(model, self.sample_rate_hz)
                dss, self._G2 = _foh_discrete(model, self.sample_rate_hz, *parts), parts[2]
            else:
                dss = discretize_zoh(model, self.sample_rate_hz)
            self._Ad, self._Bd = dss.Ad, dss.Bd
            self._CT = np.ascontiguousarray(model.C.T)
            self._DT = np.ascontiguousarray(dss.D.T)
        elif n:
            self._setup_modal(mf)
        self._tables: dict[int, _ChunkTables] = {}
        self._plans: dict[int, _Plan] = {}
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
            self._G2 = G2
            self._DT = np.ascontiguousarray((self.model.D + self.model.C @ G2).T)
            phi = phi + np.expm1(ldt) * phi2
        # slowest-decaying modes first: the scan over chunk starts treats a prefix
        # of them in closed form, the fast rest step by step (see _scan_plan)
        order = np.argsort(-ldt.real, kind="stable")
        keep, fac, ld, phi = keep[order], fac[order], ld[order], phi[order]
        self._decay = -ldt.real[order]  # per-sample log decay, ascending
        self._nc = keep.size
        self._V = V[:, keep]
        self._Vinv = Vinv[keep]
        self._fac = fac
        self._ld = ld
        self._Bt = phi[:, None] * (self._Vinv @ self.model.B)  # (nc, m): z[k+1] = ld z[k] + Bt u[k]
        self._Ct = (self.model.C @ self._V) * fac[None, :]  # (p, nc): y = Re(Ct z) + D u

    def chunk_for(self, samples: int) -> int:
        """Chunk length (samples) used for a block of ``samples``: fixed, or by cost.

        A block of N samples in nb chunks of c costs the scan over the chunk
        starts (three passes over ``(nb + 1) x nc`` and a product with an
        ``(nb + 1)^2`` triangle) and one product of ``N p (2 nc + c m)``
        multiply-adds whose ``(2 nc + c m) c p`` weights the BLAS packs on every
        call: long chunks mean a short scan but large weights. The costs are
        weighed with constants fitted to timings on the bench machine; the
        choice changes only the speed, every chunk length gives the same
        output to round-off.
        """
        if self._chunk is not None:
            return self._chunk
        N = int(samples)
        if not self._modal:
            return 1
        nc, m, p = self._nc, max(self._m, 1), max(self._p, 1)

        def cost_us(c: int, nb: int) -> float:
            ns, nf = _scan_classes(self._decay, c, nb)
            scan = 0.0
            if ns:
                scan += 3 * _UFUNC_US + 2 * (nb + 1) * ns * _ELEMENT_US + (nb + 1) ** 2 * 2 * ns * _MAC_US
            if nf > ns:
                scan += nb * 2 * (_UFUNC_US + (nf - ns) * _ELEMENT_US)
            rows = 2 * nc + c * m
            return scan + _MAC_US * nb * rows * c * p + _WEIGHT_US * rows * c * p

        best, best_cost = 1, np.inf
        for c in range(1, min(_MAX_CHUNK, N) + 1):
            nb, t = divmod(N, c)
            cost = cost_us(c, nb) + (cost_us(t, 1) if t else 0.0)
            if cost < best_cost * (1 - 1e-9):
                best, best_cost = c, cost
        return best

    def _plan(self, N: int) -> _Plan:
        """Tables and buffers for a piece of N samples (cached; bounded, block lengths vary in replays)."""
        pl = self._plans.get(N)
        if pl is None:
            if len(self._plans) >= _MAX_PLANS:
                del self._plans[next(iter(self._plans))]
            c = min(self.chunk_for(N), N)  # so at least one full chunk
            nb, t = divmod(N, c)
            pl = self._plans[N] = _Plan(nb * c, self._table_and_scan(c, nb), self._table_and_scan(t, 1) if t else None)
        return pl

    def _table_and_scan(self, c: int, nb: int) -> tuple[_ChunkTables, _Scan]:
        T = self._table(c)
        return T, _scan_tables(T.lc, self._decay, c, nb, self._m)

    def _table(self, c: int) -> _ChunkTables:
        t = self._tables.get(c)
        if t is None:
            t = self._tables[c] = _chunk_tables(self._ld, self._Bt, self._Ct, self._DT, c)
        return t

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
        self._steps = 0

    @property
    def state(self) -> np.ndarray:
        """Current state in the model's own coordinates, shape (n_states,)."""
        if self._dense or self._n == 0:
            return self._x.copy()
        return (self._V @ (self._fac * self._z)).real

    def physical_state(self, u_next: np.ndarray) -> np.ndarray:
        """The continuous model's state ``x`` at the next sample, whose input is ``u_next`` ``(n_inputs,)``.

        With a FOH the simulator carries the causal state ``x - G2 u`` (:attr:`state`), which
        depends on the discretisation; ``x`` does not, so it is what carries over to another
        model of the same state coordinates (:meth:`reset_physical`). ZOH: ``x`` = :attr:`state`.
        """
        return self.state + self._G2 @ np.asarray(u_next, dtype=float).reshape(-1)

    def reset_physical(self, x: np.ndarray, u_next: np.ndarray) -> None:
        """Set the continuous state ``x`` (shape (n_states,)) at the next sample, whose input is ``u_next``."""
        self.reset(np.asarray(x, dtype=float).reshape(-1) - self._G2 @ np.asarray(u_next, dtype=float).reshape(-1))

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
        y = np.empty((N, self._p))
        if N:
            if not u.flags.c_contiguous:
                u = np.ascontiguousarray(u)
            L = self._max_block
            if N <= L:
                self._step_piece(u, y)
            else:
                for a in range(0, N, L):
                    self._step_piece(u[a : a + L], y[a : a + L])
        self._samples += N
        if self._modal:
            self._steps += 1
            if self._steps % _FLUSH_EVERY == 0:
                # Flush states far below any physical scale: multiplied by ld^c
                # chunk after chunk once the input stops, they would become
                # subnormal, and subnormals slow every floating-point pass that
                # touches them ~10x. (1e-150 of a unit-scaled response is below
                # round-off.) Every few blocks is enough: a slow mode takes
                # thousands of chunks to decay from 1e-150 to 1e-308, and a fast
                # one passes through the subnormal range within a chunk or two.
                tiny = np.abs(self._z) < 1e-150
                if tiny.any():
                    self._z[tiny] = 0.0
        return y

    def _step_piece(self, u: np.ndarray, y: np.ndarray) -> None:
        if self._modal:
            pl = self._plan(u.shape[0])
            if pl.tail is None:
                self._chunks(u, y, *pl.full)
            else:
                k = pl.split
                self._chunks(u[:k], y[:k], *pl.full)
                self._chunks(u[k:], y[k:], *pl.tail)
        elif self._n == 0:
            np.matmul(u, self._DT, out=y)
        else:
            X = np.empty((u.shape[0], self._n))
            x = self._x
            Ad, Bd = self._Ad, self._Bd
            for k in range(u.shape[0]):
                X[k] = x
                x = Ad @ x + Bd @ u[k]
            self._x = x
            np.matmul(X, self._CT, out=y)
            y += u @ self._DT

    def _chunks(self, u: np.ndarray, y: np.ndarray, T: _ChunkTables, sc: _Scan) -> None:
        """``nb`` consecutive chunks of ``c`` samples: ``u [nb c x m]`` -> ``y [nb c x p]``, in place."""
        Z, nb = sc.Z, sc.nb
        Ub = u.reshape(nb, -1)
        # rows 1..nb: chunk increments r_b = sum_j ld^(c-1-j) Bt u[b c + j] (re/im
        # interleaved), turned in place into the chunk-start states
        # Z_b = lc Z_(b-1) + r_(b-1), row 0 being the state carried in
        np.matmul(Ub, T.R2, out=sc.X_r)
        Z[0] = self._z
        if sc.ns:
            # slow modes in closed form, three passes whatever nb:
            # Z_b = lc^b (z_0 + sum_(j<b) lc^-(j+1) r_j), the sum a product with
            # a lower-triangular matrix of ones (numpy's cumsum is far slower)
            np.multiply(sc.Zs, sc.ipow, out=sc.W)
            np.dot(sc.ones, sc.W2, out=sc.S2)
            np.multiply(sc.S, sc.pow, out=sc.Zs)
        if sc.mid is not None:
            # modes whose inverse powers would overflow but which do not forget
            # within a chunk: step by step over the chunks
            lc, tmp, rows = sc.lc_mid, sc.tmp, sc.mid
            for b in range(1, nb + 1):
                np.multiply(rows[b - 1], lc, out=tmp)
                rows[b] += tmp
        # modes from nf on forget within one chunk (|lc| < 1e-17): Z_b = r_(b-1), in place already
        self._z = Z[nb].copy()
        sc.X_u[...] = Ub
        # one product: the free response of every chunk-start state and the
        # in-chunk forced response (lower block-triangular Toeplitz of Markov parameters)
        np.dot(sc.X_m, T.M, out=y.reshape(nb, -1))  # np.dot: less call overhead than matmul


@dataclass(frozen=True, eq=False)
class _Plan:
    """A piece of ``split`` samples in full chunks, then a partial chunk (``tail``, or None)."""

    split: int
    full: tuple[_ChunkTables, _Scan]
    tail: tuple[_ChunkTables, _Scan] | None


@dataclass(frozen=True, eq=False)
class _Scan:
    """Buffers and tables of the scan over ``nb`` chunk starts (modes ``[0, ns)`` in closed form)."""

    nb: int
    X: np.ndarray  # (nb + 1, 2 nc + c m): [re/im chunk-start states | chunk inputs]
    Z: np.ndarray  # complex view of X[:, :2 nc]
    X_r: np.ndarray  # X[1:, :2 nc], the chunk increments
    X_u: np.ndarray  # X[:nb, 2 nc:], the chunk inputs
    X_m: np.ndarray  # X[:nb], the rows multiplied by M
    ns: int  # modes [0, ns): closed form; [ns, nf): step by step; [nf, nc): forget within a chunk
    nf: int
    Zs: np.ndarray  # Z[:, :ns]
    ipow: np.ndarray  # (nb + 1, ns): lc^-b (row 0: 1)
    pow: np.ndarray  # (nb + 1, ns): lc^b
    ones: np.ndarray  # (nb + 1, nb + 1) lower triangular
    W: np.ndarray  # (nb + 1, ns) complex work buffer, W2 its real view
    W2: np.ndarray
    S: np.ndarray  # (nb + 1, ns) complex work buffer, S2 its real view
    S2: np.ndarray
    mid: list | None  # row views Z[b, ns:nf] of the step-by-step modes
    lc_mid: np.ndarray  # (nf - ns,) complex: their chunk factors ld^c
    tmp: np.ndarray


def _scan_classes(decay: np.ndarray, c: int, nb: int) -> tuple[int, int]:
    """``(ns, nf)`` for per-sample log decays ``decay`` (ascending) and nb chunks of c samples.

    Closed form while the inverse powers stay below e^_MAX_SCAN_DECAY; a mode
    whose chunk factor is below 1e-17 (decay * c > 39.1) contributes nothing
    from one chunk to the next at double precision.
    """
    ns = int(np.searchsorted(decay * (c * nb), _MAX_SCAN_DECAY, side="right"))
    nf = max(ns, int(np.searchsorted(decay * c, -np.log(1e-17), side="right")))
    return ns, nf


def _scan_tables(lc: np.ndarray, decay: np.ndarray, c: int, nb: int, m: int) -> _Scan:
    """Scan tables for nb chunks of c samples; ``lc`` = ld^c (nc,), ``decay`` per sample, ascending."""
    nc = lc.size
    ns, nf = _scan_classes(decay, c, nb)
    X = np.zeros((nb + 1, 2 * nc + c * m))
    Z = X[:, : 2 * nc].view(complex)
    b = np.arange(nb + 1)[:, None]
    W = np.zeros((nb + 1, ns), dtype=complex)
    S = np.zeros((nb + 1, ns), dtype=complex)
    return _Scan(
        nb=nb, X=X, Z=Z, X_r=X[1:, : 2 * nc], X_u=X[:nb, 2 * nc :], X_m=X[:nb], ns=ns, nf=nf, Zs=Z[:, :ns],
        ipow=lc[None, :ns] ** (-b), pow=_flush(lc[None, :ns] ** b), ones=np.tril(np.ones((nb + 1, nb + 1))),
        W=W, W2=W.view(float), S=S, S2=S.view(float),
        mid=[Z[k, ns:nf] for k in range(nb + 1)] if nf > ns else None, lc_mid=lc[ns:nf].copy(),
        tmp=np.empty(nf - ns, dtype=complex))


@dataclass(frozen=True, eq=False)
class _ChunkTables:
    """Lifted one-chunk map of the modal recursion for a chunk of ``c`` samples.

    ``[Re/Im z_0 | u_0 .. u_(c-1)] @ M = [y_0 .. y_(c-1)]`` and
    ``z_c = lc * z_0 + [u_0 .. u_(c-1)] @ R2`` (R2 gives re/im interleaved).
    """

    M: np.ndarray  # (2 nc + c m, c p)
    R2: np.ndarray  # (c m, 2 nc)
    lc: np.ndarray  # (nc,) complex: ld^c


def _flush(a: np.ndarray) -> np.ndarray:
    # powers below 1e-200 contribute nothing at double precision; as subnormals
    # they would slow every product that touches them ~10x
    a[np.abs(a) < 1e-200] = 0.0
    return a


def _chunk_tables(ld: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, DT: np.ndarray, c: int) -> _ChunkTables:
    nc, (p, m) = ld.size, DT.T.shape
    P = _flush(ld[None, :] ** np.arange(c)[:, None])  # (c, nc): ld^r
    # free response y_r = Re(Ct diag(ld^r) z_0): rows [Re z; Im z] interleaved per mode
    CP = Ct[None, :, :] * P[:, None, :]  # (c, p, nc)
    M = np.zeros((2 * nc + c * m, c, p))
    M[0 : 2 * nc : 2] = CP.real.transpose(2, 0, 1)
    M[1 : 2 * nc : 2] = -CP.imag.transpose(2, 0, 1)
    # forced response y_r = sum_(j<=r) h[r-j] u_j: h[0] = D, h[l] = Re(Ct diag(ld^(l-1)) Bt)
    h = np.empty((c, p, m))
    h[0] = DT.T
    for lag in range(1, c):
        h[lag] = ((Ct * P[lag - 1][None, :]) @ Bt).real
    H = M[2 * nc :].reshape(c, m, c, p)
    for j in range(c):
        for r in range(j, c):
            H[j, :, r, :] = h[r - j].T
    Rc = _flush(ld[None, :] ** np.arange(c - 1, -1, -1)[:, None])[:, None, :] * Bt.T[None, :, :]  # (c, m, nc)
    R2 = np.empty((c, m, nc, 2))
    R2[..., 0] = Rc.real
    R2[..., 1] = Rc.imag
    return _ChunkTables(M=np.ascontiguousarray(M.reshape(2 * nc + c * m, c * p)),
                        R2=np.ascontiguousarray(R2.reshape(c * m, 2 * nc)), lc=_flush(ld**c))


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
