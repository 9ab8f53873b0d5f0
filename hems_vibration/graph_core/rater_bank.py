"""One streaming ISO 2631 rater per subject of the active layout, the VI per second of data.

Lost data are counted from the start of each subject's exposure: sample 0 of the
stream (``stream_start_ns``, the time of sample 0 by the SignalBlock's
definition) for the subjects of the first layout, the sample at which a later
layout took effect for a subject it placed. Every sample from there on that was
not rated is lost -- a missing *leading* block as much as one in the middle, and
the leading span of a recording that joined a stream late (its blocks still
count from the stream's sample 0: the exposure before the recording started was
not measured). Lost samples are left out of the exposure and reported as
``lost_s``.

A subject whose data stopped coming (a dead or silent node) is declared
:meth:`RaterBank.absent` by the caller: its data up to a sample index count as
lost, the VI of those seconds is made with the a_w it had and names it as
missing (:attr:`VIValue.missing`), and its next block resumes its rating.
"""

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
from hems_vibration.graph_core.subject_filter import Gap, GapTracker
from hems_vibration.plot_series import MetricPoint, decimation_factor
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.signal_block import Block, ceil_product, floor_quotient, sample_time_ns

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
    a8: the daily exposure A(8) (:mod:`hems_vibration.iso2631`'s one definition,
    ``sqrt(sum (k a_w)^2 T_i / 8 h)``) of a day of ``daily_exposure_s`` at the a_w so far --
    a configured day (default 8 h: A(8) = a_w), never the time rated so far; what the EU
    action/limit values are checked against while the flight goes on. NaN for a subject
    that is not a person (:func:`assessed_for_exposure`): no exposure verdict for a box.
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
    settled: bool = True  # False during the rater's lead-in (values provisional)

    @classmethod
    def of(cls, r: ChannelRating | None, daily_exposure_s: float | None = iso2631.EIGHT_HOURS_S) -> Metrics:
        """From a rater's current rating (None: nothing rated yet); ``daily_exposure_s`` None: no A(8) (NaN)."""
        if r is None:
            a8 = 0.0 if daily_exposure_s is not None else math.nan
            return cls(0, 0, 0, 0, 0, 0, a8, comfort="; ".join(iso2631.comfort_labels(0.0)), settled=False)
        crest = r.crest_factor if math.isfinite(r.crest_factor) else 0.0
        # r.aw holds k: the day's one task at this vibration (iso2631.daily_exposure)
        a8 = iso2631.daily_exposure([r.aw], [daily_exposure_s]) if daily_exposure_s is not None else math.nan
        return cls(exposure_s=r.exposure_s, aw=r.aw, running_rms=r.running_rms_exp, mtvv=r.mtvv_exp,
                   vdv=r.vdv, crest_factor=crest, a8=a8, lost_s=r.gap_s, comfort="; ".join(r.comfort),
                   settled=r.settled)


def assessed_for_exposure(role: str, weighting: str) -> bool:
    """Whether a subject is a person whose daily exposure A(8) the EU directive judges.

    Equipment (role ``"equipment"``) and anything rated without a human frequency
    weighting (``"band"``: band limits only) is not: its A(8) is NaN and no EU
    action/limit diagnostic is raised for it.
    """
    return role != "equipment" and weighting != "band"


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
                "crest_factor": m.crest_factor, "a8": self.a8 if math.isfinite(self.a8) else None,
                "comfort": self.comfort, "lost_s": m.lost_s,
                "settled": m.settled}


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
    missing: tuple[str, ...] = ()  # subjects without data in this second (a_w of their exposure before)

    @property
    def complete(self) -> bool:
        return not self.missing


def cost_vector(layout: LayoutSpec, cost: Mapping[str, float]) -> tuple[float, ...]:
    """Diagonal of W per subject from a cost per role (unknown roles cost 1)."""
    return tuple(float(cost.get(r, 1.0)) for r in layout.roles)


class _SubjectRater:
    def __init__(self, placement: Placement, weighting: str, k: float, channel: str,
                 start_index: int | None = 0, start_ns: int | None = None) -> None:
        self.placement = placement
        self.weighting = weighting
        self.k = k
        self.channel = channel
        self.rater: Any = None
        self.gaps = GapTracker()
        self.stream_start_ns = 0
        self.fs = 0.0
        self.aw_at: dict[int, float] = {}  # second k -> a_w at data time (k+1) s
        self.absent_at: set[int] = set()  # seconds completed while absent
        self.ended = False
        # first sample of this subject's exposure (lost data count from here): a sample index,
        # or a data time converted once the stream's start and rate are known (first block)
        self.start_index = start_index
        self.start_ns = start_ns
        self.absent_since: int | None = None  # sample index from which the subject is absent
        self.plot_step = 0  # samples between metric plot points (0: not yet known / none)
        self.points: list[MetricPoint] = []  # metric plot points not yet popped

    def boundary(self, k: int) -> int:
        """First sample index of second ``k + 1``: ``ceil((k + 1) fs)``, exact for the float ``fs``."""
        return ceil_product(k + 1, self.fs)

    def second_of(self, index: int) -> int:
        """The second of data sample ``index`` (>= 0) falls in: ``floor(index / fs)``, exact."""
        return floor_quotient(index, self.fs)


class RaterBank:
    """One streaming rater per subject of the active layout, VI per second of data.

    ``feed`` a subject's rating-point block; it returns that subject's rating after
    the block. ``pop_vi`` returns the VI values of every second of data that all
    subjects have completed; ``final_vi`` the VI at the end of the stream.
    ``plot_metrics_rate_hz`` (set before the first block): also sample each subject's
    running rms and a_w at that rate on the absolute sample index (:meth:`pop_points`).
    """

    plot_metrics_rate_hz: float | None = None

    def __init__(self, models: Models, layout: LayoutSpec, cost: Mapping[str, float],
                 cost_id: str = "equal", daily_exposure_s: float = iso2631.EIGHT_HOURS_S) -> None:
        if not (math.isfinite(daily_exposure_s) and 0 < daily_exposure_s <= 24 * 3600.0):
            raise InputError(f"daily_exposure_s {daily_exposure_s!r}: must be more than 0 and at most 24 h")
        self.daily_exposure_s = float(daily_exposure_s)  # the day each subject's A(8) is of
        self.models = models
        self.cost = dict(cost)
        self.cost_id = cost_id
        self.raters: dict[str, _SubjectRater] = {}
        self._next_second = 0
        self._last_vi: VIValue | None = None
        self.layout = layout
        self.set_layout(layout)

    def set_layout(self, layout: LayoutSpec, start_ns: int | None = None) -> None:
        """Unchanged subjects (same id and location) keep their raters; moved or new ones start anew.

        The exposure of a moved or new subject starts where the layout took effect:
        at data time ``start_ns`` when given (the effective layout's stamp), else at the
        current position of the stream (the furthest sample any rater reached; sample
        0 before any data). Lost data of that subject count from there.
        """
        first = not self.raters
        here = max((r.gaps.next_index for r in self.raters.values() if r.gaps.next_index is not None), default=0)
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
            if first:
                new[p.subject_id] = _SubjectRater(p, r.weighting, float(r.k), r.output, 0)
            elif start_ns is not None:
                new[p.subject_id] = _SubjectRater(p, r.weighting, float(r.k), r.output, None, start_ns)
            else:
                new[p.subject_id] = _SubjectRater(p, r.weighting, float(r.k), r.output, here)
        self.raters, self.layout = new, layout

    def feed(self, subject_id: str, block: Block) -> RatingValue:
        """:meth:`advance` with ``block``, then the subject's rating after it (what the rater node publishes)."""
        self.advance(subject_id, block)
        return self.rating(subject_id, block.end_ns)

    def advance(self, subject_id: str, block: Block) -> None:
        """Rate a subject's rating-point ``block`` (a gap before it counts as lost), without building its rating."""
        sr = self.raters.get(subject_id)
        if sr is None:
            raise InputError(f"rater: subject {subject_id!r} is not in layout {self.layout.layout_id!r}")
        if sr.rater is None:
            self._start(sr, block)
        gap = sr.gaps.check(block)  # raises for a block behind (RaterBank.late says so beforehand)
        sr.absent_since = None  # data again: the subject is back
        if gap is not None:
            self._advance(sr, gap.first_sample_index, gap.samples, None)
            sr.rater.gap(gap.samples)
        x = block.channel(sr.channel)
        self._advance(sr, block.first_sample_index, block.samples, x)
        if block.end_of_stream:
            sr.ended = True

    @staticmethod
    def _start(sr: _SubjectRater, block: Block) -> None:
        """The subject's rater, at the rate and on the stream of its first ``block``."""
        sr.rater = make_rater(sr.weighting, sr.k, block.sample_rate_hz)
        sr.fs = block.sample_rate_hz
        sr.stream_start_ns = block.stream_start_ns
        if sr.start_index is None:  # the sample at the layout's data time
            sr.start_index = max(0, round(Fraction(int(sr.start_ns or 0) - block.stream_start_ns)
                                          * Fraction(sr.fs) / 1_000_000_000))
        # everything from the start of the exposure on that did not arrive is lost, leading blocks
        # included; a first block before that start (a layout stamp late by rounding) starts it
        sr.gaps.next_index = min(sr.start_index, block.first_sample_index)

    def late(self, subject_id: str, block: Block) -> bool:
        """Whether ``block`` starts inside a span already rated or declared lost (drop it: too late)."""
        sr = self.raters.get(subject_id)
        return (sr is not None and sr.rater is not None and sr.gaps.next_index is not None
                and block.first_sample_index < sr.gaps.next_index)

    def absent(self, subject_id: str, like: Block) -> None:
        """Declare ``subject_id`` without data up to the end of ``like`` (another subject's block of that time).

        For a subject that stopped delivering (a dead node): its samples up to
        ``like.next_sample_index`` are lost, the seconds up to there complete with the
        a_w it had (so the VI of the others goes on, naming it missing), and an
        ``end_of_stream`` in ``like`` ends it too. A subject that never delivered starts
        on ``like``'s stream (its whole span is lost). No-op when it is already past.
        """
        sr = self.raters.get(subject_id)
        if sr is None:
            return
        if sr.rater is None:
            self._start(sr, like)
        until_index = like.next_sample_index
        sr.ended = sr.ended or like.end_of_stream
        if sr.gaps.next_index is None or until_index <= sr.gaps.next_index:
            return
        if sr.absent_since is None:
            sr.absent_since = sr.gaps.next_index
        start = sr.gaps.next_index
        sr.gaps.lost_samples += until_index - start
        sr.gaps.gaps.append(Gap(start, until_index - start))
        sr.gaps.next_index = until_index
        self._advance(sr, start, until_index - start, None)
        sr.rater.gap(until_index - start)

    def missing(self) -> dict[str, float]:
        """Subjects declared absent now -> data time (s since the stream start) from which they are."""
        return {sid: r.absent_since / r.fs for sid, r in self.raters.items() if r.absent_since is not None}

    def _advance(self, sr: _SubjectRater, start: int, n: int, x: np.ndarray | None) -> None:
        """Feed samples [start, start+n) (``x`` None: a gap), recording a_w at every second crossed."""
        pos = 0
        while pos < n:
            sec = sr.second_of(start + pos)
            b = sr.boundary(sec)
            if b <= start + pos:  # exactly on a boundary: it belongs to the next second
                sec += 1
                b = sr.boundary(sec)
            stop = b
            q = self._plot_step(sr) if x is not None else 0
            probed = bool(q) and sr.rater.rates_every_sample
            if q and not probed:
                # lead-in or settling: end the update at the next plot instant (inclusive), where the
                # rater's (provisional) result is that point
                stop = min(b, start + pos + (-(start + pos)) % q + 1)
            take = min(n - pos, stop - (start + pos))
            first = start + pos
            if probed:
                # the plot instants of this span in one update, the rater's values read at each
                idx = np.arange(first + (-first) % q, first + take, q, dtype=np.int64)
                run, aw = sr.rater.update_probed(x[pos:pos + take], "a", idx - first)
                sr.points += [MetricPoint(i, sample_time_ns(sr.stream_start_ns, i, sr.fs), r_, a_)
                              for i, r_, a_ in zip(idx.tolist(), run.tolist(), aw.tolist())]
            elif x is not None:
                sr.rater.update(x[pos:pos + take])
            pos += take
            if q and not probed and (start + pos - 1) % q == 0:
                r = sr.rater.result("a")
                i = start + pos - 1
                sr.points.append(MetricPoint(i, sample_time_ns(sr.stream_start_ns, i, sr.fs),
                                             r.running_rms_exp, r.aw))
            if start + pos == b:
                sr.aw_at[sec] = sr.rater.aw("a")
                if sr.absent_since is not None:
                    sr.absent_at.add(sec)

    def _plot_step(self, sr: _SubjectRater) -> int:
        if self.plot_metrics_rate_hz is None:
            return 0
        if not sr.plot_step:
            sr.plot_step = decimation_factor(sr.fs, self.plot_metrics_rate_hz, "plot_metrics_rate_hz")
        return sr.plot_step

    def pop_points(self, subject_id: str) -> list[MetricPoint]:
        """The metric plot points of ``subject_id`` made since the last call, oldest first.

        One point per received sample whose absolute index is a multiple of
        ``sample rate / plot_metrics_rate_hz``: the rater's running rms and a_w just
        after that sample (the rater is updated up to it, so the values do not depend
        on the blocks). None in lost spans.
        """
        sr = self.raters.get(subject_id)
        if sr is None:
            return []
        out, sr.points = sr.points, []
        return out

    def rating(self, subject_id: str, stamp_ns: int) -> RatingValue:
        sr = self.raters[subject_id]
        p = sr.placement
        day = self.daily_exposure_s if assessed_for_exposure(p.role, sr.weighting) else None
        m = Metrics.of(sr.rater.result("a") if sr.rater is not None else None, day)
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
            missing = tuple(r.placement.subject_id for r in rs if k in r.absent_at)
            stamp = sample_time_ns(rs[0].stream_start_ns, rs[0].boundary(k), rs[0].fs)
            out.append(self._vi(stamp, aws, cost, missing))
            for r in rs:
                r.aw_at.pop(k, None)
                r.absent_at.discard(k)
            self._next_second += 1
        return out

    def _vi(self, stamp_ns: int, aws: tuple[float, ...], cost: tuple[float, ...],
            missing: tuple[str, ...] = ()) -> VIValue:
        vi = float(sum(c * a * a for c, a in zip(cost, aws)))
        v = VIValue(self.layout.layout_id, self.cost_id, stamp_ns, vi, self.layout.subject_ids, aws, cost, missing)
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
        return self._vi(max(ends, default=0), aws, cost_vector(self.layout, self.cost), tuple(self.missing()))

    def final_ratings(self) -> list[RatingValue]:
        out = []
        for sid, r in self.raters.items():
            end = sample_time_ns(r.stream_start_ns, r.gaps.next_index or 0, r.fs) if r.fs else 0
            out.append(self.rating(sid, end))
        return out
