"""A rosbag2 topic of SignalBlock messages as a recording (through :func:`hems_vibration.bagio.read_blocks`).

The blocks must form one gapless stream (consecutive ``first_sample_index``); the
sample rate is the blocks' own, the start the first block's stamp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hems_vibration.recordings.record import RawChannels, ReadOptions, RecordingError, select_channels


def read_bag(path: str | Path, opts: ReadOptions = ReadOptions()) -> RawChannels:
    """Read the chosen channels of a bag's SignalBlock topic (``opts.topic``, default its only one)."""
    from hems_vibration import bagio

    src = str(path)
    if opts.time_column is not None:
        raise RecordingError(f"{src}: a bag's blocks carry their own time base; drop --time-column")
    pieces: list[np.ndarray] = []
    first = None
    expect = 0
    cols: list[int] = []
    for b in bagio.read_blocks(path, opts.topic):
        if first is None:
            first = b
            chosen = select_channels(src, b.channels, opts.channels)
            cols = [b.channels.index(c) for c in chosen]
            expect = b.first_sample_index
        if b.first_sample_index != expect:
            raise RecordingError(f"{src}: block sequence {b.sequence} starts at sample {b.first_sample_index}, "
                                 f"expected {expect}: {b.first_sample_index - expect} samples are missing")
        expect += b.samples
        pieces.append(b.data[:, cols].T.copy())
    assert first is not None  # read_blocks raises for a topic without messages
    data = np.concatenate(pieces, axis=1) if len(pieces) > 1 else pieces[0]
    return RawChannels(src, tuple(first.channels[j] for j in cols), tuple(first.units[j] for j in cols),
                       np.ascontiguousarray(data), None, file_rate=first.sample_rate_hz,
                       file_rate_name="SignalBlock sample_rate", start_ns=first.stamp_ns)
