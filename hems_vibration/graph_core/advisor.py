"""Layout advisor core: Nb/rev hub-force estimate -> predicted a_w and VI of every candidate -> ranking."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, used_dofs
from hems_vibration.graph_core.rater_bank import cost_vector
from hems_vibration.graph_core.schedule import Schedule, schedule_of
from hems_vibration.graph_core.sources import PHASE, SPEED, RotorPhase, _Window
from hems_vibration.layouts.cost import vibration_index
from hems_vibration.layouts.evaluate import Excitation, attached_floor_acc, plant_compliance
from hems_vibration.signal_block import Block, ceil_product, floor_quotient, sample_time_ns
from hems_vibration.subjects.base import FeedbackElement, impedance, transmissibility
from hems_vibration.vehicle.sources import HUB_FORCES

if TYPE_CHECKING:
    from hems_vibration.graph_core.config import GraphConfig


@dataclass(frozen=True)
class LayoutScoreValue:
    layout_id: str
    subject_ids: tuple[str, ...]
    locations: tuple[str, ...]
    vi: float
    vi_normalized: float
    aw: tuple[float, ...]


@dataclass(frozen=True)
class RankingValue:
    plant_id: str
    cost_id: str
    baseline_layout_id: str
    layouts: tuple[LayoutScoreValue, ...]  # best first
    stamp_ns: int = 0                      # data time of the estimate ranked for (its ranking instant)


def predict_aw(models: Models, layout: LayoutSpec, hub_phasors: np.ndarray, frequency_hz: float) -> np.ndarray:
    """a_w per subject of ``layout`` (its first rating point) for hub-force phasors (N) at one harmonic."""
    return layouts_aw(models, [layout], hub_phasors, frequency_hz)[0]


def layouts_aw(models: Models, layouts: Sequence[LayoutSpec], hub_phasors: np.ndarray,
               frequency_hz: float) -> list[np.ndarray]:
    """a_w per subject (first rating point) of each layout for hub-force phasors (N) at one harmonic.

    The layout evaluation of :mod:`hems_vibration.layouts.evaluate` (paper Eq. 6): the
    plant's compliance once over every DOF the layouts use, each layout's subject
    impedances attached, each subject's transmissibility in series and
    :func:`hems_vibration.iso2631.harmonic_aw`. Impedance and transmissibility of an
    element are computed once per call, on the cached modal or Schur form of its model
    (:meth:`~hems_vibration.statespace.StateSpace.freqresp`: for the stiff stretcher the Schur
    path with extended-precision refinement, which agrees with a fresh dense solve to ~1e-13;
    a dense LU per ranking made replay 1.5x slower).
    """
    if not layouts:
        return []
    f = np.array([float(frequency_hz)])
    dofs = tuple(dict.fromkeys(d for lay in layouts for d in used_dofs(models, lay)))
    exc = Excitation("hub", f, HUB_FORCES, np.asarray(hub_phasors, dtype=complex).reshape(1, 1, -1))
    comp = plant_compliance(models.plant(), dofs, exc)
    pos = {d: i for i, d in enumerate(dofs)}
    resp: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def response(e: FeedbackElement) -> tuple[np.ndarray, np.ndarray]:
        """(impedance [1 x d x d], primary rating row of the transmissibility [d]) at f."""
        if id(e) not in resp:
            row = e.rating.outputs.index(e.rating_spec[0].output)  # type: ignore[union-attr]
            resp[id(e)] = (impedance(e, f), transmissibility(e, f)[0, row])
        return resp[id(e)]

    # the rating-point amplitudes of every subject of every layout first, then one harmonic_aw per
    # weighting over all of them: its weighting response at f is the same for every subject (computed
    # once per subject, it was a third of a ranking); per amplitude the arithmetic is the same
    amps: list[complex] = []
    ks: list[float] = []
    groups: dict[str, list[int]] = {}
    sizes = []
    for lay in layouts:
        elems = [models.element(p) for p in lay.placements]
        acc = attached_floor_acc(comp, elems, [response(e)[0] for e in elems])[0, :, 0]
        for e in elems:
            groups.setdefault(e.rating_spec[0].weighting, []).append(len(amps))
            amps.append(response(e)[1] @ acc[[pos[d] for d in e.dofs]])
            ks.append(e.rating_spec[0].k)
        sizes.append(len(elems))
    aw = np.empty(len(amps))
    for weighting, idx in groups.items():
        aw[idx] = iso2631.harmonic_aw(f, np.array([[amps[i] for i in idx]]), weighting, np.array([ks[i] for i in idx]))
    return np.split(aw, np.cumsum(sizes)[:-1])


def layout_vi(layout: LayoutSpec, cost: Mapping[str, float], aw: Sequence[float] | np.ndarray) -> float:
    """VI = y^T W y (:func:`hems_vibration.layouts.cost.vibration_index`), W diagonal by role."""
    return float(vibration_index(np.asarray(aw, dtype=float), np.diag(cost_vector(layout, cost))))


def rank_layouts(models: Models, candidates: Sequence[LayoutSpec], hub_phasors: np.ndarray,
                 frequency_hz: float, cost: Mapping[str, float], cost_id: str = "equal",
                 baseline_vi: float | None = None, stamp_ns: int = 0) -> RankingValue:
    """Candidates ranked by VI, best first; normalised by ``baseline_vi`` (default: the first candidate's VI).

    ``baseline_layout_id`` names the first candidate (of the nominal plant when the
    caller passes its VI as ``baseline_vi``).
    """
    if not candidates:
        raise InputError("ranking: no candidate layouts")
    scores = [(lay, layout_vi(lay, cost, aw), aw)
              for lay, aw in zip(candidates, layouts_aw(models, candidates, hub_phasors, frequency_hz))]
    base = baseline_vi if baseline_vi is not None else scores[0][1]
    ranked = sorted(scores, key=lambda s: s[1])
    return RankingValue(models.plant_id, cost_id, candidates[0].layout_id, tuple(
        LayoutScoreValue(lay.layout_id, lay.subject_ids, lay.locations, vi, vi / base if base else 0.0,
                         tuple(float(a) for a in aw)) for lay, vi, aw in ranked), stamp_ns)


def instants(first_sample_index: int, samples: int, period_s: float, sample_rate_hz: float) -> list[int]:
    """Sample indices ``m_k = ceil(k * period_s * fs)`` (k >= 1) with ``first < m_k <= first + samples``.

    Instant ``m_k`` is reached when sample ``m_k - 1`` has arrived; exact rational arithmetic,
    so the instants depend only on sample indices (as the rater's seconds do).
    """
    period_s, sample_rate_hz = float(period_s), float(sample_rate_hz)
    k = max(1, floor_quotient(first_sample_index, period_s, sample_rate_hz))
    out = []
    while True:
        m = ceil_product(k, period_s, sample_rate_hz)
        if m > first_sample_index + samples:
            return out
        if m > first_sample_index:
            out.append(m)
        k += 1


@dataclass(frozen=True)
class PhasorEstimate:
    """The Nb/rev phasors of a window of ``samples`` ending just before sample ``sample_index``."""

    sample_index: int
    stamp_ns: int          # data time of ``sample_index`` (the instant)
    channels: tuple[str, ...]
    phasors: np.ndarray    # complex [channels]
    frequency_hz: float


class PhasorEstimator:
    """Nb/rev phasors of a block stream over a sliding window of data (``window_s``), evaluated
    at fixed data instants every ``period_s`` (sample indices ``ceil(k period_s fs)``).

    At an instant the estimate is :func:`hems_vibration.vehicle.sources.harmonic_phasors`
    over the last ``window_s`` of samples before it (the same sliding-window least
    squares that :class:`~hems_vibration.graph_core.sources.PhasorTracker` computes at
    every sample; the advisor needs it only at its instants). The rotor phase comes from
    the block (``rotor.phase`` / ``rotor.speed``) or is the nominal one; then the constant
    Nb/rev frequency that explains most of the window's power is searched at the instant
    (``_Window.refine_frequency``, a nonlinear search: evaluated only at instants).
    Instants, windows and so estimates depend only on sample indices, never on blocks.

    Samples before ``start_s`` of data are ignored (an upstream estimate still settling).
    An instant whose window is not full (stream start, after a gap) gives no estimate;
    :attr:`settled_ns` is the data time of the first instant that did, :attr:`settled_s`
    the same instant in s from the stream's first sample (like the hub estimate's settling).
    """

    def __init__(self, frequency_hz: float, window_s: float, blades: int = 5, period_s: float = 1.0,
                 start_s: float = 0.0) -> None:
        self.window = _Window(window_s)
        self.phase = RotorPhase(frequency_hz, blades)
        self.period_s = float(period_s)
        self.start_s = float(start_s)
        self.channels: tuple[str, ...] = ()
        self.nominal = True
        self.settled_ns: int | None = None
        self.settled_s: float | None = None

    def add(self, block: Block) -> list[PhasorEstimate]:
        """Add a block; the estimates of the instants it completes (full windows only), oldest first."""
        chans = tuple(c for c in block.channels if c not in (PHASE, SPEED))
        x, ph = block.select(chans), self.phase(block)
        self.channels = chans
        self.nominal = PHASE not in block.channels and SPEED not in block.channels
        fs, first = block.sample_rate_hz, block.first_sample_index
        skip = max(0, min(block.samples, ceil_product(self.start_s, float(fs)) - first))
        x, ph, first = x[skip:], ph[skip:], first + skip
        out = []
        pos = 0
        for m in instants(first, x.shape[0], self.period_s, fs):
            cut = m - first
            self.window.add(x[pos:cut], ph[pos:cut], first + pos, fs)
            pos = cut
            if self.full:
                P, f = self.estimate()
                stamp = sample_time_ns(block.stream_start_ns, m, fs)
                out.append(PhasorEstimate(m, stamp, chans, P, f))
                if self.settled_ns is None:
                    self.settled_ns, self.settled_s = stamp, m / fs
        self.window.add(x[pos:], ph[pos:], first + pos, fs)
        return out

    @property
    def full(self) -> bool:
        return self.window.full

    def estimate(self) -> tuple[np.ndarray, float]:
        """(phasors [channels], Nb/rev frequency in Hz) of the window ending at the latest sample."""
        w = self.window
        if self.nominal:
            # on a copy: the window keeps the nominal phases it is built from
            w = _Window(self.window.window_s)
            w.x, w.ph, w.fs, w.next = self.window.x, self.window.ph.copy(), self.window.fs, self.window.next
            w.refine_frequency()
        return w.phasors(), w.frequency_hz()


def hub_phasors_from_floor(models: Models, layout: LayoutSpec, floor_phasors: np.ndarray,
                           channels: Sequence[str], frequency_hz: float) -> np.ndarray:
    """Least-squares hub-force phasors from floor acceleration phasors through the coupled model
    of the aircraft as flown (the nominal plant with ``layout``)."""
    T = models.nominal().coupled(layout)
    H = T.select(outputs=list(channels), inputs=list(HUB_FORCES)).freqresp([frequency_hz])[0]
    F, *_ = np.linalg.lstsq(H, np.asarray(floor_phasors, dtype=complex), rcond=None)
    return F


def phasor_move(new: np.ndarray, old: np.ndarray) -> float:
    """Relative change ``min_theta |new e^{j theta} - old| / |old|`` of hub-force phasors, up to a common phase.

    A common phase of every force changes no a_w (every response turns with it), and it
    is arbitrary without a recorded rotor phase: the refined constant frequency of each
    window sets its own time origin, so the phasors of consecutive windows turn by up to
    a cycle while the loads stay the same.
    """
    a2, b2 = float(np.vdot(new, new).real), float(np.vdot(old, old).real)
    d2 = max(0.0, a2 + b2 - 2 * abs(np.vdot(new, old)))
    return math.sqrt(d2) / max(math.sqrt(b2), 1e-300)


@dataclass(frozen=True)
class RankRequest:
    """A ranking the advisor decided on at one instant: hub-force phasors (N) at ``frequency_hz``."""

    stamp_ns: int
    hub_phasors: np.ndarray
    frequency_hz: float
    layout: LayoutSpec
    models: Models | None = None  # a scheduled vehicle: the models at the instant's flight condition


@dataclass
class AdvisorStats:
    instants: int = 0        # estimates made (settled instants)
    decided: int = 0         # instants whose estimate moved by more than the threshold
    ranked: int = 0          # rankings computed
    dropped: int = 0         # decided rankings skipped as stale (a newer one was due: see the node)
    last_dropped_ns: int | None = None


class Advisor:
    """Layout advisor core: hub-force estimate at fixed data instants -> ranking.

    Every ``period_s`` of data (instants of :class:`PhasorEstimator`, once its window of
    ``window_s`` is full) the hub-force phasors are estimated (from hub-force blocks
    directly; from floor blocks by least squares through the coupled model of the
    layout flown); when they moved by more than ``threshold`` (relative, up to a common
    phase: :func:`phasor_move`) since the last decided instant (or at the first), a
    ranking is decided for that instant. So the
    advisor ranks at most once per ``period_s`` of data, and when it ranks depends only
    on the data. :meth:`update` is the cheap part (estimate and decision, always run in
    order); :meth:`rank` the expensive one (~1 s of dense solves), which a real-time
    caller may skip for a decided request when a newer one is already due
    (:meth:`drop`): the decisions, and so the last ranking of a stream, do not change.
    """

    def __init__(self, models: Models, candidates: Sequence[LayoutSpec], frequency_hz: float,
                 window_s: float, threshold: float, cost: Mapping[str, float], cost_id: str,
                 period_s: float = 1.0, start_s: float = 0.0, schedule: Schedule | None = None) -> None:
        """schedule: a scheduled vehicle (:mod:`hems_vibration.graph_core.schedule`, fed the same
        hub-load blocks, which carry the flight-condition channels): an instant is ranked with the
        vehicle of the condition in effect at its last sample, as the vehicle stream computes the
        floor with it; without one, with ``models``' fixed vehicle."""
        self.models = models
        self.schedule = schedule
        self._scheduled: list[tuple[int, Models]] = []  # (first sample index, models) of each update
        self.ranked_models = models                      # the models of the latest ranking
        self.candidates = tuple(candidates)
        self.frequency_hz = frequency_hz   # of the estimate ranked for
        self.threshold = threshold
        self.cost, self.cost_id = dict(cost), cost_id
        self.estimator = PhasorEstimator(frequency_hz, window_s, period_s=period_s, start_s=start_s)
        self.decided_for: np.ndarray | None = None   # hub phasors of the last decided instant
        self.ranked_for: np.ndarray | None = None    # hub phasors of the latest ranking
        self.ranking: RankingValue | None = None
        self.latest: RankRequest | None = None        # the latest estimate (decided or not)
        self.stats = AdvisorStats()

    @classmethod
    def from_config(cls, cfg: GraphConfig, models: Models, layout: LayoutSpec) -> Advisor:
        """The graph's advisor: candidates of ``models`` (else ``layout``), windows and periods of ``cfg``.

        With the strut source the hub forces are themselves estimates that settle after
        ``hub_window_s``: those first samples are left out of the advisor's window.
        """
        return cls(models, models.candidates or (layout,), cfg.nb_rev_hz, cfg.advisor_window_s,
                   cfg.rerank_threshold, cfg.cost, cfg.cost_id, period_s=cfg.rank_period_s,
                   start_s=cfg.hub_window_s if cfg.source == "strut_bag" else 0.0, schedule=schedule_of(cfg))

    @property
    def settled_ns(self) -> int | None:
        """Data time of the first settled estimate (None: not settled yet)."""
        return self.estimator.settled_ns

    @property
    def settled_s(self) -> float | None:
        """The first settled estimate's instant in s from the stream's first sample (None: not yet)."""
        return self.estimator.settled_s

    def update(self, block: Block, layout: LayoutSpec) -> list[RankRequest]:
        """Add a hub-load block (``hub.f*``) or a floor block (``<dof>:acc``); the rankings decided, oldest first."""
        out = []
        if self.schedule is not None:
            for up in self.schedule.updates(block):
                self._scheduled.append((up.index, replace(self.models, vehicle=self.schedule.family.model_at(
                    up.condition), _coupled={})))
        for est in self.estimator.add(block):
            P, f = est.phasors, est.frequency_hz
            models = self._models_before(est.sample_index)
            if all(c in est.channels for c in HUB_FORCES):
                F = P[[est.channels.index(c) for c in HUB_FORCES]]
            else:
                F = hub_phasors_from_floor(models or self.models, layout, P, est.channels, f)
            self.stats.instants += 1
            req = RankRequest(est.stamp_ns, F, f, layout, models)
            self.latest = req
            if self.decided_for is not None and phasor_move(F, self.decided_for) <= self.threshold:
                continue
            self.decided_for = F
            self.stats.decided += 1
            out.append(req)
        return out

    def _models_before(self, sample_index: int) -> Models | None:
        """A scheduled vehicle's models in effect at sample ``sample_index - 1`` (None: not scheduled)."""
        if self.schedule is None:
            return None
        k = max((i for i, (start, _m) in enumerate(self._scheduled) if start < sample_index), default=None)
        if k is None:
            return self.models  # before the first update (an estimate cannot be: sample 0 is one)
        del self._scheduled[:k]  # instants only move forward: earlier models are done with
        return self._scheduled[0][1]

    def rank(self, req: RankRequest) -> RankingValue:
        """The ranking for a decided request (becomes :attr:`ranking`)."""
        F, f = req.hub_phasors, req.frequency_hz
        models = req.models if req.models is not None else self.models
        base = None
        if models.plant_elements:  # normalise by the nominal plant's baseline layout (paper)
            nom = models.nominal()
            base = layout_vi(self.candidates[0], self.cost, predict_aw(nom, self.candidates[0], F, f))
        self.ranking = rank_layouts(models, self.candidates, F, f, self.cost, self.cost_id,
                                    baseline_vi=base, stamp_ns=req.stamp_ns)
        self.ranked_for, self.frequency_hz, self.ranked_models = F, f, models
        self.stats.ranked += 1
        return self.ranking

    def drop(self, req: RankRequest) -> None:
        """Skip a decided request (stale: a newer one is due); counted in :attr:`stats`."""
        self.stats.dropped += 1
        self.stats.last_dropped_ns = req.stamp_ns

    def add(self, block: Block, layout: LayoutSpec) -> list[RankingValue]:
        """:meth:`update` then :meth:`rank` every decided request (what the offline twin does)."""
        return [self.rank(r) for r in self.update(block, layout)]

    def predicted_vi(self, layout: LayoutSpec) -> float | None:
        if self.ranked_for is None:
            return None
        return layout_vi(layout, self.cost, predict_aw(self.ranked_models, layout, self.ranked_for, self.frequency_hz))
