"""Flight-test data in: CSV, MATLAB .mat and HDF5 recordings -> SignalBlock bags.

A recording (read by :func:`hems_vibration.recordings.read.read_recording`, the same
readers as ``rate``: CSV dialects, HDF5, MATLAB v5/v7.3, the time base) holds uniformly
sampled channels (strut elongations or floor accelerations, optionally a rotor-speed
channel). Import maps source channel names to contract names (``SG_FL=strut1:elongation``,
``acc_3L_z=3L.z:acc``, rotor speed to ``rotor.speed``), converts units to SI
(lengths ``m``, ``mm``, ``um`` -> m; accelerations ``m/s^2``, ``g`` -> m/s^2;
rotor speed ``rad/s``, ``rpm``, ``Hz`` (rev/s) -> rad/s) and writes a rosbag2
bag (MCAP, SignalBlock messages) whose stamps are exact: block stamp = start
time + first_sample_index / sample_rate, start time = the first sample's time.

Errors (all :class:`~hems_vibration.errors.InputError`, message naming the
file): :class:`~hems_vibration.recordings.record.RecordingError` (unreadable or
malformed file, unknown unit, bad mapping), ``UnknownChannelError``,
``NonUniformSamplingError``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.recordings.read import read_recording
from hems_vibration.recordings.record import SI, UNITS, ReadOptions, Recording
from hems_vibration.recordings.record import RecordingError as FlightDataError
from hems_vibration.recordings.record import UnknownChannelError, unit_factor
from hems_vibration.signal_block import Block, split_record

__all__ = ["TOPICS", "ImportResult", "kind_of", "recording_blocks", "import_recording"]

ROTOR_SPEED = "rotor.speed"
TOPICS = {"elongation": "/hems/strut_elongation", "accel": "/hems/floor_accel"}
_ELONG_RE = re.compile(r"^[A-Za-z0-9_\-]+:elongation$")
_ACC_RE = re.compile(r"^[A-Za-z0-9_\-]+\.(x|y|z):acc$")


@dataclass(frozen=True)
class ImportResult:
    bag: str
    topic: str
    blocks: int
    samples: int
    sample_rate_hz: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    start_ns: int
    ignored: tuple[str, ...]
    #: where start_ns comes from: "file" (an absolute time in the recording), "--start-ns"
    #: (given), or "default epoch" (the file's time is relative or absent)
    start_from: str = "file"


# --------------------------------------------------------------------------- units and kinds

def kind_of(dst: str) -> str:
    """``elongation`` | ``accel`` | ``speed`` for a destination channel name; InputError otherwise."""
    if dst == ROTOR_SPEED:
        return "speed"
    if _ELONG_RE.match(dst):
        return "elongation"
    if _ACC_RE.match(dst):
        return "accel"
    raise FlightDataError(
        f"destination channel {dst!r} is not 'strutN:elongation', '<point>.<x|y|z>:acc' or 'rotor.speed'")


_QUANTITY = {"elongation": "length", "accel": "accel", "speed": "speed"}


# --------------------------------------------------------------------------- import

def _parse_pairs(pairs: Mapping[str, str] | Sequence[str] | None, what: str) -> dict[str, str]:
    if pairs is None:
        return {}
    if isinstance(pairs, Mapping):
        return {str(k): str(v) for k, v in pairs.items()}
    out: dict[str, str] = {}
    for p in pairs:
        if "=" not in p:
            raise FlightDataError(f"{what} {p!r}: expected SOURCE=VALUE")
        k, v = p.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def recording_blocks(rec: Recording, mapping: Mapping[str, str] | Sequence[str] | None = None,
                     units: Mapping[str, str] | Sequence[str] | None = None, default_unit: str | None = None,
                     rotor_speed: str | None = None, rotor_speed_unit: str | None = None,
                     kind: str | None = None, block_s: float = 0.1,
                     frame_id: str = "base_link") -> tuple[list[Block], str, tuple[str, ...]]:
    """Blocks of the mapped channels in SI units; returns (blocks, kind, ignored source channels).

    mapping: source -> destination name (``{"SG1": "strut1:elongation"}`` or
    ``["SG1=strut1:elongation"]``); without it, source channels already named
    like destinations are taken. units: per-source unit; default_unit: for
    the others (else the file's own units). rotor_speed: source channel of the
    rotor speed (carried as ``rotor.speed`` in rad/s). kind: ``elongation`` |
    ``accel`` (default: from the destination names).
    """
    src = rec.source
    mp = _parse_pairs(mapping, "channel mapping")
    un = _parse_pairs(units, "unit")
    if not mp:
        mp = {c: c for c in rec.channels if c != ROTOR_SPEED and (_ELONG_RE.match(c) or _ACC_RE.match(c))}
        if not mp:
            raise UnknownChannelError(
                f"{src}: no channel is named like a destination (strutN:elongation, <point>.<axis>:acc); give a "
                f"mapping SOURCE=DESTINATION (channels: {', '.join(rec.channels)})")
    if rotor_speed is not None:
        if rotor_speed in mp:
            raise FlightDataError(f"{src}: channel {rotor_speed!r} is mapped twice (data and rotor speed)")
        mp[rotor_speed] = ROTOR_SPEED
    for s in list(mp) + list(un):
        if s not in rec.channels:
            raise UnknownChannelError(f"{src}: no channel {s!r} (channels: {', '.join(rec.channels)})")
    dsts = list(mp.values())
    if len(set(dsts)) != len(dsts):
        dup = next(d for d in dsts if dsts.count(d) > 1)
        raise FlightDataError(f"{src}: destination {dup!r} is mapped from more than one source channel")
    kinds = {}
    for s, d in mp.items():
        try:
            kinds[s] = kind_of(d)
        except FlightDataError as exc:
            raise FlightDataError(f"{src}: mapping {s}={d}: {exc}") from None
    data_kinds = {k for k in kinds.values() if k != "speed"}
    if not data_kinds:
        raise FlightDataError(f"{src}: only a rotor-speed channel mapped; map strut or acceleration channels too")
    if kind is None:
        if len(data_kinds) > 1:
            raise FlightDataError(f"{src}: mix of strut elongations and accelerations; import them separately")
        kind = data_kinds.pop()
    elif kind not in TOPICS:
        raise FlightDataError(f"kind must be one of {', '.join(TOPICS)}, got {kind!r}")
    elif data_kinds != {kind}:
        bad = next(d for s, d in mp.items() if kinds[s] not in (kind, "speed"))
        raise FlightDataError(f"{src}: destination {bad!r} is not a {kind} channel")
    cols, out_names, out_units = [], [], []
    for s, d in mp.items():
        q = _QUANTITY[kinds[s]]
        unit = un.get(s) or (rotor_speed_unit if d == ROTOR_SPEED else None) or \
            (default_unit if d != ROTOR_SPEED else None) or rec.units[rec.channels.index(s)]
        if unit is None:
            raise FlightDataError(f"{src}: unit of channel {s!r} unknown (the file gives none): "
                                  f"give it (one of {', '.join(UNITS[q])})")
        f = unit_factor(unit, q, f"{src}: channel {s!r}")
        col = rec.column(s)
        cols.append(col * f if f != 1.0 else col.copy())
        out_names.append(d)
        out_units.append(SI[q])
    data = np.column_stack(cols)
    if not (block_s > 0 and math.isfinite(block_s)):
        raise FlightDataError(f"block length must be > 0 s, got {block_s}")
    nb = max(1, int(round(block_s * rec.sample_rate_hz)))
    blocks = split_record(data, out_names, out_units, rec.sample_rate_hz, nb, stream_start_ns=rec.start_ns,
                          frame_id=frame_id)
    ignored = tuple(c for c in rec.channels if c not in mp)
    return blocks, kind, ignored


def import_recording(path: str | Path, out: str | Path, topic: str | None = None, storage: str = "mcap",
                     time_column: str | None = None, sample_rate_hz: float | None = None,
                     start_ns: int | None = None, group: str | None = None, force_sample_rate: bool = False,
                     **kw: Any) -> ImportResult:
    """Read a recording and write it as a SignalBlock bag; keyword arguments as :func:`recording_blocks`."""
    from hems_vibration import bagio

    rec = read_recording(path, ReadOptions(time_column=time_column, sample_rate_hz=sample_rate_hz, start_ns=start_ns,
                                           group=group, force_sample_rate=force_sample_rate))
    # the stream starts at the recording's own absolute time; a relative time column (or only a
    # rate) is placed at the documented epoch, never at 1970 (docs/bags.md, "Time base")
    start_from = "--start-ns" if start_ns is not None else "file"
    if start_ns is None and rec.start_ns < bagio.ABSOLUTE_TIME_MIN_NS:
        from dataclasses import replace

        rec = replace(rec, start_ns=bagio.DEFAULT_EPOCH_NS + rec.start_ns)
        start_from = "default epoch"
    blocks, kind, ignored = recording_blocks(rec, **kw)
    topic = topic or TOPICS[kind]
    n = bagio.write_blocks(out, topic, blocks, storage=storage)
    b0 = blocks[0]
    return ImportResult(str(out), topic, n, rec.samples, rec.sample_rate_hz, b0.channels, b0.units,
                        rec.start_ns, ignored, start_from)
