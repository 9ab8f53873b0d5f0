"""The offline twin: the whole graph as one synchronous chain over a bag or the model source."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import socket
import sys
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.graph_core.advisor import Advisor, RankingValue
from hems_vibration.graph_core.config import GraphConfig
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, load_models
from hems_vibration.graph_core.rater_bank import RaterBank, RatingValue, VIValue
from hems_vibration.graph_core.schedule import coupled_at, schedule_of
from hems_vibration.graph_core.sources import (StrutToHub, floor_channels, model_source, strut_channels_of,
                                               strut_model, table5_loads)
from hems_vibration.graph_core.subject_filter import SubjectFilter
from hems_vibration.graph_core.vehicle_stream import VehicleStream
from hems_vibration.signal_block import Block
from hems_vibration.recordings.record import unit_factor
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.sources import HUB_FORCES


def check_source(cfg: GraphConfig) -> None:
    """Fail early, naming bag and topic, for a missing/unreadable bag or a topic of the wrong type."""
    if cfg.source == "model":
        return
    from hems_vibration import bagio

    have = bagio.topics(cfg.bag_path)
    if cfg.topic not in have:
        raise InputError(f"{cfg.bag_path}: no topic {cfg.topic!r} in the bag (topics: {', '.join(sorted(have)) or 'none'})")
    if have[cfg.topic] != bagio.SIGNAL_BLOCK:
        raise InputError(f"{cfg.bag_path}: topic {cfg.topic!r} has message type {have[cfg.topic]}, "
                         f"expected {bagio.SIGNAL_BLOCK}")


def hub_blocks(cfg: GraphConfig, models: Models, layout: LayoutSpec) -> tuple[Iterator[Block], Any]:
    """Source blocks for ``cfg`` and the converter state (``{"conv": StrutToHub}`` once created, or None).

    ``model`` and ``strut_bag`` give hub-force blocks; ``floor_bag`` floor blocks.
    """
    from hems_vibration import bagio

    if cfg.source == "model":
        loads = table5_loads(cfg.tow_kg, cfg.nb_rev_hz, rpm_variation=cfg.rpm_variation,
                             noise_fraction=cfg.noise_fraction, seed=cfg.seed)
        return model_source(loads, cfg.sample_rate_hz, cfg.duration_s, cfg.block_s), None
    topic = cfg.topic
    raw = rechunk(bagio.read_blocks(cfg.bag_path, topic), cfg.block_s)
    if cfg.source == "floor_bag":
        return (floor_channels(b) for b in raw), None
    return strut_hub_blocks(raw, cfg, models, layout, f"{cfg.bag_path}: topic {topic!r}")


def strut_hub_blocks(raw: Iterable[Block], cfg: GraphConfig, models: Models, layout: LayoutSpec,
                     where: str = "strut blocks") -> tuple[Iterator[Block], dict[str, StrutToHub]]:
    """Strut-elongation blocks -> equivalent hub-force blocks (:class:`StrutToHub`, created at the first
    block from its channels and units); returns the blocks and ``{"conv": converter}`` once created."""
    state: dict[str, StrutToHub] = {}

    def convert() -> Iterator[Block]:
        for b in raw:
            if "conv" not in state:
                # the equivalent hub forces are those of the cabin flown: the initial layout
                chans = strut_channels_of(b, where)
                scale = [unit_factor(b.units[b.channels.index(c)], "length", f"{where}: channel {c!r}")
                         for c in chans]
                if not cfg.vehicle_family:
                    state["conv"] = StrutToHub(strut_model(models, layout, chans), chans, scale, cfg.nb_rev_hz,
                                               cfg.hub_window_s)
                else:
                    sched = schedule_of(cfg)
                    nominal = models.nominal()

                    def model_at(cond: Mapping[str, float], chans: tuple[str, ...] = chans) -> StateSpace:
                        # the aircraft as flown (nominal plant, initial layout) at the condition
                        return coupled_at(nominal, sched.family.model_at(cond), layout).select(
                            outputs=list(chans), inputs=list(HUB_FORCES))

                    state["conv"] = StrutToHub(model_at(sched.condition_at(b)), chans, scale, cfg.nb_rev_hz,
                                               cfg.hub_window_s, schedule=sched, model_at=model_at)
            yield state["conv"](b)
    return convert(), state


def rechunk(blocks: Iterable[Block], block_s: float) -> Iterator[Block]:
    """Re-cut a stream into blocks of ``block_s``; a gap or channel change flushes (sequence renumbered).

    Cuts depend only on sample indices, so the graph and the replay see the same blocks;
    gaps stay gaps (the next block starts at the later ``first_sample_index``).
    """
    seq = 0
    nb = 0
    # the pending samples: their arrays, count and first index, and the block whose metadata
    # they carry (None: nothing pending); joined once per output block, not once per input
    meta: Block | None = None
    parts: list[np.ndarray] = []
    count = start = 0

    def emit(data: np.ndarray, first: int, eos: bool) -> Block:
        nonlocal seq
        assert meta is not None
        out = replace(meta, data=data, first_sample_index=first, sequence=seq, end_of_stream=eos)
        seq += 1
        return out

    def joined() -> np.ndarray:
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)

    for b in blocks:
        if nb == 0:
            nb = max(1, int(round(block_s * b.sample_rate_hz)))
        if meta is not None and (b.first_sample_index != start + count
                                 or b.channels != meta.channels or b.units != meta.units):
            yield emit(joined(), start, False)
            meta = None
        if meta is None:
            meta, parts, count, start = b, [b.data], b.samples, b.first_sample_index
        else:
            parts.append(b.data)
            count += b.samples
        if count >= nb:
            data, a = joined(), 0
            while count - a >= nb:
                yield emit(data[a:a + nb], start + a, b.end_of_stream and count - a == nb)
                a += nb
            if a == count:
                meta, parts, count = None, [], 0
            else:
                parts, count, start = [data[a:]], count - a, start + a
        if b.end_of_stream and meta is not None:
            yield emit(joined(), start, True)
            meta = None
    if meta is not None:
        yield emit(joined(), start, True)


@dataclass(frozen=True)
class HubSettling:
    """A :class:`StrutToHub`'s settling as a replay reports it, sent back by the reader process.

    ``sample_rate_hz`` (0: no sample converted), ``unsettled``: the ``[first, end)`` sample spans
    estimated from a partial window, ``tracker_next``: the sample index after the last converted.
    """

    sample_rate_hz: float
    unsettled: tuple[tuple[int, int], ...]
    tracker_next: int

    @classmethod
    def of(cls, conv: StrutToHub) -> HubSettling:
        return cls(conv.sample_rate_hz, tuple(conv.unsettled), conv.tracker_next)


#: source samples the reader process sends per message: pickling and a pipe write per
#: block would cost more than converting a 50 ms block
READ_AHEAD_SAMPLES = 4096


def _read_ahead(reader: Any, writer: Any, cfg: GraphConfig, models: Models, layout: LayoutSpec) -> None:
    """The reader process: :func:`hub_blocks` sent in batches, then the converter's settling or the error."""
    reader.close()   # the parent's end: with it closed here, a parent gone makes a write fail (EPIPE)
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C reaches the whole process group: the parent ends us
    batch: list[Block] = []
    try:
        blocks, state = hub_blocks(cfg, models, layout)
        n = 0
        for b in blocks:
            batch.append(b)
            n += b.samples
            if n >= READ_AHEAD_SAMPLES:
                writer.send(("blocks", batch))
                batch, n = [], 0
        writer.send(("blocks", batch))
        batch = []
        conv = state.get("conv") if state else None
        writer.send(("end", None if conv is None else HubSettling.of(conv)))
    except (BrokenPipeError, KeyboardInterrupt):
        pass
    except BaseException as exc:  # noqa: BLE001 - raised again in the parent, after the blocks before it
        with contextlib.suppress(BrokenPipeError):
            writer.send(("blocks", batch))
            writer.send(("error", _picklable(exc)))
    finally:
        writer.close()


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` itself if it pickles (to be raised again in the parent), else a RuntimeError of its traceback."""
    try:
        pickle.dumps(exc)
    except Exception:  # noqa: BLE001 - an exception that does not pickle: its text
        return RuntimeError("".join(traceback.format_exception(exc)))
    return exc


#: kernel buffer of the pipes between the replay's processes: room for a few batches
PIPE_BUFFER_BYTES = 1 << 20


def _widen(conn: Any, size: int = PIPE_BUFFER_BYTES) -> None:
    """Raise the kernel buffer of a :func:`multiprocessing.Pipe` end to ``size`` bytes, best effort.

    A batch (:data:`READ_AHEAD_SAMPLES` samples of a few channels, ~140 kB) is larger than the
    default pipe buffer (64 kB): each send waited until the receiver took all of it, so the bag
    reader, the slowest of the three processes, stood still whenever the chain was busy, and the
    chain whenever the advisor was ranking. Linux pipes (``F_SETPIPE_SZ``, up to
    ``/proc/sys/fs/pipe-max-size``) and Unix sockets (``SO_SNDBUF`` / ``SO_RCVBUF``); elsewhere,
    or refused, the default stays (only slower).
    """
    import fcntl

    fd = conn.fileno()
    if hasattr(fcntl, "F_SETPIPE_SZ"):
        with contextlib.suppress(OSError):
            fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, size)
            return
    with contextlib.suppress(OSError):
        with socket.socket(fileno=os.dup(fd)) as sock:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)


def _before_fork() -> None:
    """Import what every replay process needs before forking one, so that they share it.

    scipy.linalg is imported on use (a node whose models come from the disk cache never
    loads it), but both children decompose models (the reader its strut model, the advisor
    the candidates'): imported after the fork, each paid its 0.43 s of CPU again.
    """
    import scipy.linalg  # noqa: F401


class ReadAhead:
    """:func:`hub_blocks` in a forked process, pipelined with the rest of the chain.

    The bag's decoding and the strut -> hub conversion are about half a strut-bag replay's
    work; in a second process they run beside the vehicle, subjects, raters and advisor.
    The blocks are the very ones :func:`hub_blocks` makes in-process (same code, same data),
    so every number is the same; an error reading or converting is raised at the same
    place in the stream. Forked, not spawned: the models (closures among them) need not be
    pickled and the reader starts at once. :attr:`state` holds ``{"conv": HubSettling}``
    once the stream has ended.
    """

    def __init__(self, cfg: GraphConfig, models: Models, layout: LayoutSpec) -> None:
        _before_fork()
        ctx = multiprocessing.get_context("fork")
        self._conn, writer = ctx.Pipe(duplex=False)
        _widen(writer)
        self._proc = ctx.Process(target=_read_ahead, args=(self._conn, writer, cfg, models, layout), daemon=True,
                                 name="hems-vibration replay reader")
        self._proc.start()
        writer.close()
        self.state: dict[str, HubSettling] = {}

    @staticmethod
    def available() -> bool:
        """True where processes can be forked (Linux, macOS)."""
        return "fork" in multiprocessing.get_all_start_methods()

    def blocks(self) -> Iterator[Block]:
        while True:
            try:
                kind, payload = self._conn.recv()
            except EOFError:
                self._proc.join(5.0)
                raise RuntimeError(f"replay: the bag reader process ended without a result "
                                   f"(exit code {self._proc.exitcode})") from None
            if kind == "blocks":
                yield from payload
            elif kind == "end":
                if payload is not None:
                    self.state["conv"] = payload
                return
            else:
                raise payload

    def close(self) -> None:
        """End the reader (at once if the stream was not read to its end) and reap it."""
        self._conn.close()
        _reap(self._proc)

    def forget(self) -> None:
        """In a process forked after this one: close the inherited end of the pipe (the reader is not ours)."""
        self._conn.close()


def _reap(proc: Any) -> None:
    """Join a child that was told to end (its pipe closed); terminate it if it does not within 1 s."""
    if proc.is_alive():
        proc.join(1.0)
    if proc.is_alive():
        proc.terminate()
        proc.join()


@dataclass(frozen=True)
class AdvisorOutcome:
    """What a replay reports of its advisor: every ranking (data order), the latest, the hub-force
    phasors it was ranked for and the advisor's settling instant (s from the stream's first sample)."""

    rankings: tuple[RankingValue, ...]
    ranking: RankingValue | None
    ranked_for: np.ndarray | None
    settled_s: float | None

    @classmethod
    def of(cls, advisor: Advisor, rankings: Iterable[RankingValue]) -> AdvisorOutcome:
        return cls(tuple(rankings), advisor.ranking, advisor.ranked_for, advisor.settled_s)


def _advise(conn: Any, parent: Any, cfg: GraphConfig, models: Models, layout: LayoutSpec,
            inherited: tuple[Any, ...]) -> None:
    """The advisor process: batches of ``(block, layout or None: unchanged)`` in, then ``("end", None)``;
    out ``("end", AdvisorOutcome)``, or ``("error", exc)`` as soon as a block fails."""
    parent.close()   # the parent's end: with it closed here, a parent gone ends recv (EOF)
    for other in inherited:
        other.forget()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C reaches the whole process group: the parent ends us
    try:
        advisor = Advisor.from_config(cfg, models, layout)
        rankings: list[RankingValue] = []
        while True:
            kind, batch = conn.recv()
            if kind == "end":
                break
            for block, new in batch:
                layout = new if new is not None else layout
                rankings += advisor.add(block, layout)
        conn.send(("end", AdvisorOutcome.of(advisor, rankings)))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    except BaseException as exc:  # noqa: BLE001 - raised again in the parent (see AdvisorAside)
        with contextlib.suppress(BrokenPipeError):
            conn.send(("error", _picklable(exc)))
    finally:
        conn.close()


class AdvisorAside:
    """The layout advisor (:meth:`Advisor.add`) in a forked process, fed the source blocks as they pass.

    Ranking is about a third of a strut-bag replay's work once the bag is read aside
    (:class:`ReadAhead`), and nothing else in the chain waits for it: its rankings are only
    reported at the end. The blocks go over in batches of :data:`READ_AHEAD_SAMPLES`, each
    with the layout flown when it passed (sent again only when it changed), to the same
    :class:`Advisor` the one-process chain runs, so every ranking is the same.

    Errors: the advisor is given only blocks the one-process chain would have ranked before
    any failure of this process, so when both fail, the advisor's error is the one to raise
    (:meth:`error`); alone it is raised at the next batch or at :meth:`outcome`, the chain
    having possibly run further meanwhile (its output is never reported). ``inherited``:
    other children's pipe ends (with a ``forget()``) this process holds, closed in the child.
    """

    def __init__(self, cfg: GraphConfig, models: Models, layout: LayoutSpec, inherited: Iterable[Any] = ()) -> None:
        _before_fork()
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe(duplex=True)
        _widen(self._conn)
        _widen(child)
        self._proc = ctx.Process(target=_advise, args=(child, self._conn, cfg, models, layout, tuple(inherited)),
                                 daemon=True, name="hems-vibration replay advisor")
        self._proc.start()
        child.close()
        self._batch: list[tuple[Block, LayoutSpec | None]] = []
        self._samples = 0
        self._layout = layout
        self._failed: BaseException | None = None

    def add(self, block: Block, layout: LayoutSpec) -> None:
        """Queue ``block`` (with the layout flown) for the advisor; raise the advisor's error if it has one."""
        self._batch.append((block, None if layout is self._layout else layout))
        self._layout = layout
        self._samples += block.samples
        if self._samples >= READ_AHEAD_SAMPLES:
            self._flush()
            if self._conn.poll():      # nothing comes back before the end but an error
                raise self._receive_error()

    def _flush(self) -> None:
        try:
            self._conn.send(("blocks", self._batch))
        except (BrokenPipeError, ConnectionResetError):
            raise self._receive_error() from None
        self._batch, self._samples = [], 0

    def _receive_error(self) -> BaseException:
        if self._failed is None:
            try:
                kind, payload = self._conn.recv()
            except (EOFError, ConnectionResetError):
                self._proc.join(5.0)
                kind, payload = "error", RuntimeError(f"replay: the advisor process ended without a result "
                                                      f"(exit code {self._proc.exitcode})")
            self._failed = payload if kind == "error" else RuntimeError(f"replay: the advisor process sent "
                                                                        f"{kind!r} before the end")
        return self._failed

    def outcome(self) -> AdvisorOutcome:
        """Every block queued ranked: the advisor's outcome (its error raised, if it had one)."""
        if self._failed is not None:
            raise self._failed
        self._flush()
        try:
            self._conn.send(("end", None))
        except (BrokenPipeError, ConnectionResetError):
            raise self._receive_error() from None
        try:
            kind, payload = self._conn.recv()
        except (EOFError, ConnectionResetError):
            raise self._receive_error() from None
        if kind != "end":
            self._failed = payload
            raise payload
        return payload

    def error(self) -> BaseException | None:
        """After a failure in this process: the advisor's error on the blocks it was given, if any."""
        try:
            self.outcome()
        except Exception as exc:  # noqa: BLE001 - returned for the caller to raise in its place
            return exc
        return None

    def close(self) -> None:
        """End the advisor process (at once if it was not asked for its outcome) and reap it."""
        self._conn.close()
        _reap(self._proc)


@dataclass(frozen=True)
class ReplayResult:
    """Final ratings, VI history and ranking of an offline run.

    Settling (data times in s): ``hub_settled_s`` is the time of the first sample whose
    strut -> hub-force estimate used a full ``hub_window_s`` window (``strut_bag``; None
    when the data ended before; 0.0 for the model source, whose loads are exact; None for
    ``floor_bag``); hub forces, floor accelerations and ratings of the data before it rest
    on a partial window. ``hub_unsettled_s`` lists every such ``[start, end)`` span (the
    estimate restarts after a gap). ``advisor_settled_s`` is the instant of the
    advisor's first full window (it ranks only from then on; None: never settled). All three
    are s from the stream's first sample, not absolute data times.
    """

    layout: LayoutSpec
    ratings: tuple[RatingValue, ...]
    vi: tuple[VIValue, ...]          # per second of data
    final_vi: VIValue
    ranking: RankingValue | None
    hub_phasors: np.ndarray | None
    floor: tuple[Block, ...] = ()    # floor blocks, when keep_floor
    rankings: tuple[RankingValue, ...] = ()   # every ranking, in data order (stamp = its instant)
    hub_settled_s: float | None = None
    hub_unsettled_s: tuple[tuple[float, float], ...] = ()
    advisor_settled_s: float | None = None
    #: scheduled vehicle: (s from the stream's first sample, condition) of every model update
    vehicle_updates: tuple[tuple[float, Mapping[str, float]], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        sched = ({"vehicle_updates": [{"t_s": t, "condition": dict(c)} for t, c in self.vehicle_updates]}
                 if self.vehicle_updates else {})
        return {**sched, "layout_id": self.layout.layout_id,
                "hub_settled_s": self.hub_settled_s,
                "hub_unsettled_s": [list(s) for s in self.hub_unsettled_s],
                "advisor_settled_s": self.advisor_settled_s,
                "ratings": [r.as_dict() for r in self.ratings],
                "vi": self.final_vi.vi, "vi_subject_ids": list(self.final_vi.subject_ids),
                "vi_aw": list(self.final_vi.aw), "vi_history": [v.vi for v in self.vi],
                "ranking": None if self.ranking is None else [
                    {"layout_id": s.layout_id, "vi": s.vi, "vi_normalized": s.vi_normalized}
                    for s in self.ranking.layouts]}


class Pipeline:
    """The whole graph as one synchronous chain (what ``replay`` runs)."""

    def __init__(self, cfg: GraphConfig, models: Models) -> None:
        self.cfg = cfg
        self.models = models
        self.layout = cfg.initial_layout(models)
        self.vehicle: VehicleStream | None = None
        self.filters: dict[str, SubjectFilter] = {}
        self.bank = RaterBank(models, self.layout, cfg.cost, cfg.cost_id, cfg.daily_exposure_h * 3600.0)
        self.advisor = Advisor.from_config(cfg, models, self.layout)
        self._set_filters()

    def _set_filters(self) -> None:
        new = {}
        for p in self.layout.placements:
            f = self.filters.get(p.subject_id)
            new[p.subject_id] = f if f is not None and f.element is self.models.element(p) \
                else SubjectFilter(self.models.element(p))
        self.filters = new

    def set_layout(self, layout: LayoutSpec) -> None:
        self.layout = layout
        if self.vehicle is not None:
            self.vehicle.set_layout(layout)
        self._set_filters()
        self.bank.set_layout(layout)

    def floor_block(self, src: Block) -> Block:
        if self.cfg.source == "floor_bag":
            return src
        if self.vehicle is None:
            self.vehicle = VehicleStream(self.models, self.layout, src.sample_rate_hz,
                                         schedule=schedule_of(self.cfg))
        return self.vehicle.step(src)

    def run(self, blocks: Iterable[Block], layout_changes: Mapping[int, LayoutSpec] | None = None,
            keep_floor: bool = False, progress: Callable[[Block], None] | None = None,
            converter: StrutToHub | HubSettling | Mapping[str, StrutToHub | HubSettling] | None = None,
            advisor: AdvisorAside | None = None) -> ReplayResult:
        """Run source blocks through; ``layout_changes``: block sequence -> layout applied before it.

        ``converter``: the :class:`StrutToHub` that made hub-force blocks from struts (or the state
        of :func:`strut_hub_blocks` or :class:`ReadAhead`), whose settling the result reports.
        ``advisor``: rank in that process (:class:`AdvisorAside`) instead of with :attr:`advisor`.
        """
        vis: list[VIValue] = []
        floors: list[Block] = []
        rankings: list[RankingValue] = []
        try:
            for src in blocks:
                if layout_changes and src.sequence in layout_changes:
                    self.set_layout(layout_changes[src.sequence])
                floor = self.floor_block(src)
                if keep_floor:
                    floors.append(floor)
                ranked = src if self.cfg.source != "floor_bag" else floor
                if advisor is not None:
                    advisor.add(ranked, self.layout)
                else:
                    rankings += self.advisor.add(ranked, self.layout)
                for sid, f in self.filters.items():
                    acc, _gap = f.step(floor)
                    self.bank.advance(sid, acc)
                vis.extend(self.bank.pop_vi())
                if progress is not None:
                    progress(src)
        except Exception:
            first = advisor.error() if advisor is not None else None
            if first is not None:   # it failed on a block before this failure: in one process, it came first
                raise first from None
            raise
        adv = advisor.outcome() if advisor is not None else AdvisorOutcome.of(self.advisor, rankings)
        conv = converter.get("conv") if isinstance(converter, Mapping) else converter
        if isinstance(conv, StrutToHub):
            conv = HubSettling.of(conv)
        hub_settled: float | None = 0.0 if self.cfg.source == "model" else None
        spans: tuple[tuple[float, float], ...] = ()
        if conv is not None and conv.sample_rate_hz:
            f = conv.sample_rate_hz
            spans = tuple((a / f, b / f) for a, b in conv.unsettled)
            settled = conv.unsettled[0][1] if conv.unsettled else 0
            hub_settled = settled / f if settled < conv.tracker_next else None
        ups = ()
        if self.vehicle is not None and self.vehicle.schedule is not None:
            ups = tuple((i / self.vehicle.sample_rate_hz, c) for i, c in self.vehicle.updates)
        return ReplayResult(self.layout, tuple(self.bank.final_ratings()), tuple(vis), self.bank.final_vi(),
                            adv.ranking, adv.ranked_for, tuple(floors), adv.rankings,
                            hub_settled, spans, adv.settled_s, ups)


class Progress:
    """A one-line progress bar on stderr (data seconds done / total)."""

    def __init__(self, total_s: float | None, stream: Any = None) -> None:
        self.total_s = total_s
        self.stream = stream if stream is not None else sys.stderr
        self.done_s = 0.0

    def __call__(self, b: Block) -> None:
        self.done_s = b.next_sample_index / b.sample_rate_hz
        if self.total_s:
            frac = min(1.0, self.done_s / self.total_s)
            bar = "#" * int(30 * frac)
            self.stream.write(f"\rreplay [{bar:<30}] {100 * frac:5.1f}% {self.done_s:8.1f} s of data")
        else:
            self.stream.write(f"\rreplay {self.done_s:8.1f} s of data")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def bag_duration_s(path: str | Path, topic: str) -> float | None:
    """Data duration of ``topic`` in a bag from its metadata (None when unknown)."""
    try:
        from rosbags.highlevel import AnyReader

        from hems_vibration import bagio

        with AnyReader([Path(path)], default_typestore=bagio.READER_DEFAULT_TYPESTORE) as r:
            return (r.end_time - r.start_time) / 1e9 or None
    except Exception:
        return None


def replay(bag_path: str | Path | None, cfg: GraphConfig, models: Models | None = None,
           progress: bool = True, keep_floor: bool = False,
           layout_changes: Mapping[int, LayoutSpec] | None = None, processes: int = 1) -> ReplayResult:
    """The offline twin: ratings, VI and ranking from a bag (or the model source) without DDS.

    ``processes``: 2 reads and converts a bag in a second process (:class:`ReadAhead`),
    pipelined with the rest; 3 also ranks in a third (:class:`AdvisorAside`, whatever the
    source): the same numbers, in less time on two cores. 1 (or no ``fork``): all in this
    process; the model source is never read aside.
    """
    if processes not in (1, 2, 3):
        raise InputError(f"replay: processes = {processes!r}: 1, 2 or 3")
    if bag_path is not None:
        cfg = replace(cfg, bag_path=str(bag_path),
                      source=cfg.source if cfg.source != "model" else "strut_bag")
    check_source(cfg)
    models = models if models is not None else load_models(cfg.models)
    ahead = aside = None
    layout = cfg.initial_layout(models)
    try:
        if processes >= 2 and cfg.source != "model" and ReadAhead.available():
            # started first: the reader decodes while this process builds the vehicle, raters and advisor
            ahead = ReadAhead(cfg, models, layout)
        if processes == 3 and ReadAhead.available():
            aside = AdvisorAside(cfg, models, layout, inherited=[ahead] if ahead else [])
        pipe = Pipeline(cfg, models)
        if ahead is not None:
            blocks, state = ahead.blocks(), ahead.state
        else:
            blocks, state = hub_blocks(cfg, models, pipe.layout)
        bar = None
        if progress:
            total = cfg.duration_s if cfg.source == "model" else bag_duration_s(cfg.bag_path, cfg.topic)
            bar = Progress(total)
        try:
            return pipe.run(blocks, layout_changes=layout_changes, keep_floor=keep_floor, progress=bar,
                            converter=state, advisor=aside)
        finally:
            if bar is not None:
                bar.close()
    finally:
        if aside is not None:
            aside.close()
        if ahead is not None:
            ahead.close()
