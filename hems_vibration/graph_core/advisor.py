"""Layout advisor core: Nb/rev hub-force estimate -> predicted a_w and VI of every candidate -> ranking."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, used_dofs
from hems_vibration.graph_core.rater_bank import cost_vector
from hems_vibration.graph_core.sources import PHASE, SPEED, RotorPhase, _Window
from hems_vibration.layouts.cost import vibration_index
from hems_vibration.layouts.evaluate import Excitation, attached_floor_acc, plant_compliance
from hems_vibration.signal_block import Block
from hems_vibration.subjects.base import FeedbackElement, impedance, transmissibility
from hems_vibration.vehicle.sources import HUB_FORCES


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
    element are computed once (``method="dense"``: the stretcher model is stiff).
    """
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
            resp[id(e)] = (impedance(e, f, method="dense"), transmissibility(e, f, method="dense")[0, row])
        return resp[id(e)]

    out = []
    for lay in layouts:
        elems = [models.element(p) for p in lay.placements]
        acc = attached_floor_acc(comp, elems, [response(e)[0] for e in elems])[0, :, 0]
        out.append(np.array([float(iso2631.harmonic_aw(f, np.array([response(e)[1] @ acc[[pos[d] for d in e.dofs]]]),
                                                       e.rating_spec[0].weighting, e.rating_spec[0].k))
                             for e in elems]))
    return out


def layout_vi(layout: LayoutSpec, cost: Mapping[str, float], aw: Sequence[float] | np.ndarray) -> float:
    """VI = y^T W y (:func:`hems_vibration.layouts.cost.vibration_index`), W diagonal by role."""
    return float(vibration_index(np.asarray(aw, dtype=float), np.diag(cost_vector(layout, cost))))


def rank_layouts(models: Models, candidates: Sequence[LayoutSpec], hub_phasors: np.ndarray,
                 frequency_hz: float, cost: Mapping[str, float], cost_id: str = "equal",
                 baseline_vi: float | None = None) -> RankingValue:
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
                         tuple(float(a) for a in aw)) for lay, vi, aw in ranked))


class PhasorEstimator:
    """Nb/rev phasors of a block stream over a sliding window of data (``window_s``).

    The rotor phase comes from the block (``rotor.phase`` / ``rotor.speed``) or is
    the nominal one; those channels are not estimated themselves.
    """

    def __init__(self, frequency_hz: float, window_s: float, blades: int = 5) -> None:
        self.window = _Window(window_s)
        self.phase = RotorPhase(frequency_hz, blades)
        self.channels: tuple[str, ...] = ()
        self.nominal = True

    def add(self, block: Block) -> None:
        chans = tuple(c for c in block.channels if c not in (PHASE, SPEED))
        self.window.add(block.select(chans), self.phase(block), block)
        self.channels = chans
        self.nominal = PHASE not in block.channels and SPEED not in block.channels

    @property
    def full(self) -> bool:
        return self.window.x is not None and self.window.duration_s >= self.window.window_s * (1 - 1e-9)

    def estimate(self) -> tuple[np.ndarray, float]:
        """(phasors [channels], Nb/rev frequency in Hz) of the current window."""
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


class Advisor:
    """Layout advisor core: hub-force estimate -> ranking; re-rank on a move > threshold."""

    def __init__(self, models: Models, candidates: Sequence[LayoutSpec], frequency_hz: float,
                 window_s: float, threshold: float, cost: Mapping[str, float], cost_id: str) -> None:
        self.models = models
        self.candidates = tuple(candidates)
        self.frequency_hz = frequency_hz   # of the latest estimate (the window's Nb/rev)
        self.threshold = threshold
        self.cost, self.cost_id = dict(cost), cost_id
        self.estimator = PhasorEstimator(frequency_hz, window_s)
        self.ranked_for: np.ndarray | None = None
        self.ranking: RankingValue | None = None

    def add(self, block: Block, layout: LayoutSpec) -> RankingValue | None:
        """Add a hub-load block (``hub.f*``) or a floor block (``<dof>:acc``); a new ranking or None."""
        self.estimator.add(block)
        if not self.estimator.full:
            return None
        P, f = self.estimator.estimate()
        if all(c in self.estimator.channels for c in HUB_FORCES):
            F = P[[self.estimator.channels.index(c) for c in HUB_FORCES]]
        else:
            F = hub_phasors_from_floor(self.models, layout, P, self.estimator.channels, f)
        if self.ranked_for is not None:
            move = np.linalg.norm(F - self.ranked_for) / max(np.linalg.norm(self.ranked_for), 1e-300)
            if move <= self.threshold:
                return None
        self.ranked_for, self.frequency_hz = F, f
        base = None
        if self.models.plant_elements:  # normalise by the nominal plant's baseline layout (paper)
            nom = self.models.nominal()
            base = layout_vi(self.candidates[0], self.cost, predict_aw(nom, self.candidates[0], F, f))
        self.ranking = rank_layouts(self.models, self.candidates, F, f, self.cost, self.cost_id, baseline_vi=base)
        return self.ranking

    def predicted_vi(self, layout: LayoutSpec) -> float | None:
        if self.ranked_for is None:
            return None
        return layout_vi(layout, self.cost, predict_aw(self.models, layout, self.ranked_for, self.frequency_hz))
