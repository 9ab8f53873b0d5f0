"""SignalBlock: a block of uniformly sampled multi-channel signal, and its messages.

One helper for every node and tool: a numpy array ``[samples x channels]`` plus
channel names, units, sample rate, the stream's start time and the index of the
block's first sample. The header stamp is *derived* from the sample index
(``stream_start + first_sample_index / sample_rate``, in exact rational
arithmetic), so stamps stay exact at any rate after any number of samples, and
a gap in ``first_sample_index`` says exactly how many samples were lost.

Conversions exist for the rclpy-generated class (``hems_vibration_msgs.msg.
SignalBlock``) and for the rosbags dataclass (bags written without a ROS
runtime). The ``float64[]`` field is filled and read through contiguous
buffers (``array.array('d')`` / ``np.frombuffer``), never element by element.
This module does not import rclpy.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from hems_vibration.errors import InputError

NS_PER_S = 1_000_000_000


class MalformedBlockError(InputError):
    """A SignalBlock that breaks one of the rules below; the message names the rule.

    Rules: ``data-shape`` (len(data) == samples * len(channels)), ``units-length``
    (len(units) == len(channels)), ``sample-rate`` (finite and > 0),
    ``duplicate-channel`` (channel names unique), ``index`` (first sample index and
    sequence >= 0), ``non-finite`` (every sample finite: one NaN would poison every
    filter state downstream, so it is refused at the message boundary, :func:`from_msg`).
    """

    def __init__(self, rule: str, detail: str) -> None:
        super().__init__(f"malformed SignalBlock ({rule}): {detail}")
        self.rule = rule


def sample_time_ns(stream_start_ns: int, sample_index: int, sample_rate_hz: float) -> int:
    """Time of sample ``sample_index`` in ns, exact to the nearest ns.

    ``sample_rate_hz`` is converted to the exact rational value of its float, so
    1 kHz and 2048 Hz (and any other rate) give exact stamps at any index.
    """
    # round(Fraction(index * 1e9) / Fraction(rate)) in integers: rate = p / q exactly, so the
    # offset is index * 1e9 * q / p, rounded half to even as round() of a Fraction does (the
    # Fraction objects cost ~10 us per stamp, and every block, VI and metric point needs stamps)
    p, q = float(sample_rate_hz).as_integer_ratio()
    if p <= 0:
        return int(stream_start_ns) + round(Fraction(int(sample_index) * NS_PER_S) / Fraction(sample_rate_hz))
    quo, rem = divmod(int(sample_index) * NS_PER_S * q, p)
    if 2 * rem > p or (2 * rem == p and quo & 1):
        quo += 1
    return int(stream_start_ns) + quo


def _ratio(factors: Sequence[float]) -> tuple[int, int]:
    """``(p, q)`` with ``p / q`` exactly the product of the floats' (or ints') rational values, ``q > 0``."""
    p, q = 1, 1
    for f in factors:
        a, b = f.as_integer_ratio()
        p, q = p * a, q * b
    return p, q


def ceil_product(*factors: float) -> int:
    """``ceil(x * y * ...)`` exactly, for the rational values of the floats (``ceil(t_s * fs)``: the first
    sample at or after ``t_s``). Integers, not Fractions: sample-index arithmetic runs per block."""
    p, q = _ratio(factors)
    return -((-p) // q)


def floor_quotient(n: int, *factors: float) -> int:
    """``floor(n / (x * y * ...))`` exactly for an integer ``n`` and positive factors (``floor(index / fs)``)."""
    p, q = _ratio(factors)
    return (n * q) // p


@dataclass(frozen=True, eq=False)
class Block:
    """A block of samples of a stream.

    data: float64 ``[samples x channels]`` (C-contiguous), in ``units``.
    sample_rate_hz: samples per second. first_sample_index: samples since the
    stream started. stream_start_ns: time of sample 0 (ns since the epoch, or
    data time of a replay). sequence: block counter, +1 per block.
    """

    data: np.ndarray
    channels: tuple[str, ...]
    units: tuple[str, ...]
    sample_rate_hz: float
    first_sample_index: int = 0
    sequence: int = 0
    stream_start_ns: int = 0
    end_of_stream: bool = False
    frame_id: str = "base_link"

    def __post_init__(self) -> None:
        data = np.ascontiguousarray(self.data, dtype=np.float64)
        if data.ndim == 1 and len(self.channels) == 1:
            data = data.reshape(-1, 1)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "units", tuple(self.units))
        if data.ndim != 2 or data.shape[1] != len(self.channels):
            raise MalformedBlockError(
                "data-shape", f"data shape {data.shape} is not [samples x {len(self.channels)} channels]")
        validate(self.channels, self.units, self.sample_rate_hz, data.size, data.shape[0])
        if self.first_sample_index < 0 or self.sequence < 0:
            raise MalformedBlockError(
                "index", f"first_sample_index={self.first_sample_index}, sequence={self.sequence}")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Block):
            return NotImplemented
        return (self.channels == other.channels and self.units == other.units
                and self.sample_rate_hz == other.sample_rate_hz
                and self.first_sample_index == other.first_sample_index
                and self.sequence == other.sequence and self.stream_start_ns == other.stream_start_ns
                and self.end_of_stream == other.end_of_stream and self.frame_id == other.frame_id
                and np.array_equal(self.data, other.data))

    __hash__ = None  # type: ignore[assignment]  # mutable array inside

    @property
    def samples(self) -> int:
        return int(self.data.shape[0])

    @property
    def stamp_ns(self) -> int:
        """Time of the block's first sample, ns."""
        return sample_time_ns(self.stream_start_ns, self.first_sample_index, self.sample_rate_hz)

    @property
    def end_ns(self) -> int:
        """Time of the first sample after this block, ns."""
        return sample_time_ns(self.stream_start_ns, self.next_sample_index, self.sample_rate_hz)

    @property
    def next_sample_index(self) -> int:
        return self.first_sample_index + self.samples

    def channel(self, name: str) -> np.ndarray:
        """One channel's samples, shape ``(samples,)``."""
        try:
            return self.data[:, self.channels.index(name)]
        except ValueError:
            raise InputError(f"SignalBlock has no channel {name!r} (channels: {', '.join(self.channels)})") from None

    def select(self, names: Sequence[str]) -> np.ndarray:
        """Columns ``names`` as ``[samples x len(names)]``."""
        idx = []
        for n in names:
            try:
                idx.append(self.channels.index(n))
            except ValueError:
                raise InputError(
                    f"SignalBlock has no channel {n!r} (channels: {', '.join(self.channels)})") from None
        return self.data[:, idx]


def validate(channels: Sequence[str], units: Sequence[str], sample_rate_hz: float,
             n_values: int, samples: int) -> None:
    """Raise :class:`MalformedBlockError` naming the first broken rule."""
    n_ch = len(channels)
    if samples < 0 or n_values != samples * n_ch:
        raise MalformedBlockError(
            "data-shape", f"len(data)={n_values} != samples ({samples}) x channels ({n_ch})")
    if len(units) != n_ch:
        raise MalformedBlockError("units-length", f"len(units)={len(units)} != len(channels)={n_ch}")
    if not (isinstance(sample_rate_hz, (int, float)) and math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise MalformedBlockError("sample-rate", f"sample_rate={sample_rate_hz!r} is not finite and > 0")
    if len(set(channels)) != n_ch:
        seen: set[str] = set()
        dup = next(c for c in channels if c in seen or seen.add(c))
        raise MalformedBlockError("duplicate-channel", f"channel {dup!r} appears more than once")


def validate_finite(data: np.ndarray, channels: Sequence[str]) -> None:
    """Raise :class:`MalformedBlockError` (``non-finite``) naming the first NaN/Inf sample and its channel.

    ``data`` is ``[samples x channels]``. Not part of :class:`Block` construction
    (blocks computed from checked inputs are not re-scanned); :func:`from_msg` runs it.
    """
    finite = np.isfinite(data)
    if not finite.all():
        i, j = np.argwhere(~finite)[0]
        raise MalformedBlockError("non-finite", f"sample {int(i)} of channel {channels[j]!r} is {float(data[i, j])!r}")


def _split_ns(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(t_ns), NS_PER_S)
    return sec, nsec


def _data_from_field(values: Any, samples: int, n_ch: int) -> np.ndarray:
    flat = np.frombuffer(values, dtype=np.float64) if isinstance(values, (array.array, bytes, memoryview)) \
        else np.asarray(values, dtype=np.float64)
    if flat.size != samples * n_ch:
        raise MalformedBlockError(
            "data-shape", f"len(data)={flat.size} != samples ({samples}) x channels ({n_ch})")
    return flat.reshape(samples, n_ch)


# --- rclpy-generated message class ------------------------------------------------

def to_msg(block: Block, msg: Any | None = None) -> Any:
    """Fill (or create) a ``hems_vibration_msgs.msg.SignalBlock`` from ``block``."""
    if msg is None:
        from hems_vibration_msgs.msg import SignalBlock  # generated code, no rclpy import

        msg = SignalBlock()
    sec, nsec = _split_ns(block.stamp_ns)
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nsec
    msg.header.frame_id = block.frame_id
    msg.sequence = block.sequence
    msg.first_sample_index = block.first_sample_index
    msg.sample_rate = float(block.sample_rate_hz)
    msg.channels = list(block.channels)
    msg.units = list(block.units)
    msg.samples = block.samples
    msg.data = array_field("d", block.data)
    msg.end_of_stream = bool(block.end_of_stream)
    return msg


def array_field(typecode: str, values: np.ndarray) -> array.array:
    """``values`` as the ``array.array`` an rclpy message's numeric sequence field holds (``typecode``
    ``'d'``: float64[], ``'q'``: int64[]), copied from the bytes: a numpy array given to the field's
    setter is converted element by element."""
    out = array.array(typecode)
    out.frombytes(np.ascontiguousarray(values, dtype=typecode).tobytes())
    return out


def from_msg(msg: Any) -> Block:
    """Block from an rclpy ``SignalBlock`` or a rosbags ``SignalBlock`` dataclass.

    The stream start time is recovered from the stamp and the sample index, so
    ``from_msg(to_msg(b)) == b`` for any block whose stamp was derived by this module.
    Raises :class:`MalformedBlockError` for a message breaking any rule, NaN/Inf samples included.
    """
    channels = tuple(msg.channels)
    units = tuple(msg.units)
    samples = int(msg.samples)
    rate = float(msg.sample_rate)
    validate(channels, units, rate, len(msg.data), samples)
    data = _data_from_field(msg.data, samples, len(channels))
    validate_finite(data, channels)
    stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
    start = stamp - (sample_time_ns(0, int(msg.first_sample_index), rate))
    return Block(data=data, channels=channels, units=units, sample_rate_hz=rate,
                 first_sample_index=int(msg.first_sample_index), sequence=int(msg.sequence),
                 stream_start_ns=start, end_of_stream=bool(msg.end_of_stream),
                 frame_id=str(msg.header.frame_id))


# --- rosbags dataclass --------------------------------------------------------------

def to_bag_msg(block: Block, typestore: Any) -> Any:
    """rosbags ``hems_vibration_msgs/msg/SignalBlock`` instance for ``typestore``."""
    types = typestore.types
    Time = types["builtin_interfaces/msg/Time"]
    Header = types["std_msgs/msg/Header"]
    Msg = types["hems_vibration_msgs/msg/SignalBlock"]
    sec, nsec = _split_ns(block.stamp_ns)
    return Msg(
        header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=block.frame_id),
        sequence=block.sequence,
        first_sample_index=block.first_sample_index,
        sample_rate=float(block.sample_rate_hz),
        channels=list(block.channels),
        units=list(block.units),
        samples=block.samples,
        data=block.data.reshape(-1),
        end_of_stream=bool(block.end_of_stream),
    )


def split_record(data: np.ndarray, channels: Sequence[str], units: Sequence[str], sample_rate_hz: float,
                 block_samples: int, stream_start_ns: int = 0, first_sample_index: int = 0,
                 first_sequence: int = 0, end_of_stream: bool = True,
                 frame_id: str = "base_link") -> list[Block]:
    """Cut a record ``[samples x channels]`` into consecutive blocks of ``block_samples``.

    The last block carries ``end_of_stream`` when asked.
    """
    if block_samples <= 0:
        raise InputError(f"block_samples must be > 0, got {block_samples}")
    data = np.ascontiguousarray(data, dtype=np.float64)
    n = data.shape[0]
    starts = list(range(0, n, block_samples)) or [0]
    blocks = []
    for k, s in enumerate(starts):
        blocks.append(Block(data=data[s:s + block_samples], channels=tuple(channels), units=tuple(units),
                            sample_rate_hz=sample_rate_hz, first_sample_index=first_sample_index + s,
                            sequence=first_sequence + k, stream_start_ns=stream_start_ns,
                            end_of_stream=end_of_stream and k == len(starts) - 1, frame_id=frame_id))
    return blocks
