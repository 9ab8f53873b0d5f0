"""One streaming ISO 2631 rater per subject of the active layout, the VI per second of data."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec, Placement
from hems_vibration.graph_core.models import Models
from hems_vibration.graph_core.subject_filter import GapTracker
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.signal_block import Block, sample_time_ns

EU_ACTION = iso2631.EU_ACTION_A8
EU_LIMIT = iso2631.EU_LIMIT_A8


def weighting_gain(weighting: str, freqs_hz: float | np.ndarray) -> np.ndarray:
    """|W(f)| of the analog ISO weighting, shape of ``freqs_hz`` (at least 1-D)."""
    from hems_vibration.weighting import frequency_response

    return np.abs(frequency_response(weighting, np.atleast_1d(np.asarray(freqs_hz, dtype=float))))


@dataclass(frozen=True)
class Metrics:
    """Running ISO 2631 metrics of one weighted channel (m/s^2, VDV m/s^1.75, A(8) m/s^2).

    The SubjectRating view of a :class:`hems_vibration.rating_stream.ChannelRating`:
    running_rms: exponential, tau = 1 s (ISO 2631-1 Eq. 3); mtvv: its maximum so far;
    a8: daily exposure *projected* to an 8 h day at this a_w (SubjectRating.a8: equals a_w),
    what the EU action/limit values are checked against while the flight goes on.
    """

    exposure_s: float
    aw: float
    running_rms: float
    mtvv: float
    vdv: float
    crest_factor: float
    a8: float = 0.0
    lost_s: float = 0.0
    comfort: str = ""

    @classmethod
    def of(cls, r: ChannelRating | None) -> Metrics:
        """From a rater's current rating (None: nothing rated yet)."""
        if r is None:
            return cls(0, 0, 0, 0, 0, 0, comfort="; ".join(iso2631.comfort_labels(0.0)))
        crest = r.crest_factor if math.isfinite(r.crest_factor) else 0.0
        return cls(exposure_s=r.exposure_s, aw=r.aw, running_rms=r.running_rms_exp, mtvv=r.mtvv_exp,
                   vdv=r.vdv, crest_factor=crest, a8=r.aw, lost_s=r.gap_s, comfort="; ".join(r.comfort))


def make_rater(weighting: str, k: float, sample_rate_hz: float) -> StreamingRater:
    """A one-channel (``"a"``) streaming rater (weighting, posture factor k, at ``sample_rate_hz``)."""
    return StreamingRater(("a",), sample_rate_hz, weighting, k)


@dataclass(frozen=True)
class RatingValue:
    """SubjectRating content for one subject at data time ``stamp_ns``."""

    subject_id: str
    role: str
    location: str
    weighting: str
    k_factor: float
    stamp_ns: int
    metrics: Metrics

    @property
    def a8(self) -> float:
        return self.metrics.a8

    @property
    def comfort(self) -> str:
        return self.metrics.comfort

    def as_dict(self) -> dict[str, Any]:
        m = self.metrics
        return {"subject_id": self.subject_id, "role": self.role, "location": self.location,
                "weighting": self.weighting, "k_factor": self.k_factor, "exposure_s": m.exposure_s,
                "aw": m.aw, "running_rms": m.running_rms, "mtvv": m.mtvv, "vdv": m.vdv,
                "crest_factor": m.crest_factor, "a8": self.a8, "comfort": self.comfort, "lost_s": m.lost_s}


@dataclass(frozen=True)
class VIValue:
    """VibrationIndex content at data time ``stamp_ns`` (end of the second rated)."""

    layout_id: str
    cost_id: str
    stamp_ns: int
    vi: float
    subject_ids: tuple[str, ...]
    aw: tuple[float, ...]
    cost: tuple[float, ...]


def cost_vector(layout: LayoutSpec, cost: Mapping[str, float]) -> tuple[float, ...]:
    """Diagonal of W per subject from a cost per role (unknown roles cost 1)."""
    return tuple(float(cost.get(r, 1.0)) for r in layout.roles)


class _SubjectRater:
    def __init__(self, placement: Placement, weighting: str, k: float, channel: str) -> None:
        self.placement = placement
        self.weighting = weighting
        self.k = k
        self.channel = channel
        self.rater: Any = None
        self.gaps = GapTracker()
        self.stream_start_ns = 0
        self.fs = 0.0
        self.aw_at: dict[int, float] = {}  # second k -> a_w at data time (k+1) s
        self.ended = False

    def boundary(self, k: int) -> int:
        return math.ceil(Fraction(k + 1) * Fraction(self.fs))


class RaterBank:
    """One streaming rater per subject of the active layout, VI per second of data.

    ``feed`` a subject's rating-point block; it returns that subject's rating after
    the block. ``pop_vi`` returns the VI values of every second of data that all
    subjects have completed; ``final_vi`` the VI at the end of the stream.
    """

    def __init__(self, models: Models, layout: LayoutSpec, cost: Mapping[str, float],
                 cost_id: str = "equal") -> None:
        self.models = models
        self.cost = dict(cost)
        self.cost_id = cost_id
        self.raters: dict[str, _SubjectRater] = {}
        self._next_second = 0
        self._last_vi: VIValue | None = None
        self.layout = layout
        self.set_layout(layout)

    def set_layout(self, layout: LayoutSpec) -> None:
        """Unchanged subjects (same id and location) keep their raters; moved or new ones start anew."""
        new: dict[str, _SubjectRater] = {}
        for p in layout.placements:
            old = self.raters.get(p.subject_id)
            if old is not None and old.placement == p:
                new[p.subject_id] = old
                continue
            e = self.models.element(p)
            if not e.rating_spec:
                raise InputError(f"subject {p.subject_id!r}: no rating point to rate")
            r = e.rating_spec[0]
            new[p.subject_id] = _SubjectRater(p, r.weighting, float(r.k), r.output)
        self.raters, self.layout = new, layout

    def feed(self, subject_id: str, block: Block) -> RatingValue:
        sr = self.raters.get(subject_id)
        if sr is None:
            raise InputError(f"rater: subject {subject_id!r} is not in layout {self.layout.layout_id!r}")
        if sr.rater is None:
            sr.rater = make_rater(sr.weighting, sr.k, block.sample_rate_hz)
            sr.fs = block.sample_rate_hz
            sr.stream_start_ns = block.stream_start_ns
            if block.first_sample_index:
                # joined mid-stream: seconds already past are not this subject's
                sr.gaps.next_index = block.first_sample_index
        gap = sr.gaps.check(block)
        if gap is not None:
            self._advance(sr, gap.first_sample_index, gap.samples, None)
            sr.rater.gap(gap.samples)
        x = block.channel(sr.channel)
        self._advance(sr, block.first_sample_index, block.samples, x)
        if block.end_of_stream:
            sr.ended = True
        return self.rating(subject_id, block.end_ns)

    def _advance(self, sr: _SubjectRater, start: int, n: int, x: np.ndarray | None) -> None:
        """Feed samples [start, start+n) (``x`` None: a gap), recording a_w at every second crossed."""
        pos = 0
        while pos < n:
            sec = int(Fraction(start + pos) / Fraction(sr.fs))
            b = sr.boundary(sec)
            if b <= start + pos:  # exactly on a boundary: it belongs to the next second
                sec += 1
                b = sr.boundary(sec)
            take = min(n - pos, b - (start + pos))
            if x is not None:
                sr.rater.update(x[pos:pos + take])
            pos += take
            if start + pos == b:
                sr.aw_at[sec] = sr.rater.result("a").aw

    def rating(self, subject_id: str, stamp_ns: int) -> RatingValue:
        sr = self.raters[subject_id]
        m = Metrics.of(sr.rater.result("a") if sr.rater is not None else None)
        p = sr.placement
        return RatingValue(p.subject_id, p.role, p.location, sr.weighting, sr.k, stamp_ns, m)

    def pop_vi(self) -> list[VIValue]:
        """VI of each second all current subjects have completed, oldest first.

        A subject has completed second ``k`` once its data (or a declared gap) reached
        the end of that second; a subject that joined later counts with the a_w it had.
        """
        out = []
        cost = cost_vector(self.layout, self.cost)
        rs = list(self.raters.values())
        while rs and all(r.rater is not None and r.gaps.next_index is not None
                         and r.gaps.next_index >= r.boundary(self._next_second) for r in rs):
            k = self._next_second
            aws = tuple(r.aw_at.get(k, 0.0) for r in rs)
            stamp = sample_time_ns(rs[0].stream_start_ns, rs[0].boundary(k), rs[0].fs)
            out.append(self._vi(stamp, aws, cost))
            for r in rs:
                r.aw_at.pop(k, None)
            self._next_second += 1
        return out

    def _vi(self, stamp_ns: int, aws: tuple[float, ...], cost: tuple[float, ...]) -> VIValue:
        vi = float(sum(c * a * a for c, a in zip(cost, aws)))
        v = VIValue(self.layout.layout_id, self.cost_id, stamp_ns, vi, self.layout.subject_ids, aws, cost)
        self._last_vi = v
        return v

    @property
    def ended(self) -> bool:
        return bool(self.raters) and all(r.ended for r in self.raters.values())

    def final_vi(self) -> VIValue:
        """VI of the whole exposure so far (at the latest data time any subject reached)."""
        aws = tuple((r.rater.result("a").aw if r.rater is not None else 0.0) for r in self.raters.values())
        ends = [sample_time_ns(r.stream_start_ns, r.gaps.next_index, r.fs)
                for r in self.raters.values() if r.rater is not None and r.gaps.next_index is not None]
        return self._vi(max(ends, default=0), aws, cost_vector(self.layout, self.cost))

    def final_ratings(self) -> list[RatingValue]:
        out = []
        for sid, r in self.raters.items():
            end = sample_time_ns(r.stream_start_ns, r.gaps.next_index or 0, r.fs) if r.fs else 0
            out.append(self.rating(sid, end))
        return out
