"""One subject's rating-point transmissibility applied to floor acceleration blocks; gaps detected."""

from __future__ import annotations

from dataclasses import dataclass, replace

from hems_vibration.errors import InputError
from hems_vibration.graph_core.vehicle_stream import streaming
from hems_vibration.signal_block import Block
from hems_vibration.simulate import StreamingSimulator
from hems_vibration.subjects.base import FeedbackElement


@dataclass(frozen=True)
class Gap:
    """Samples lost before a block: ``[first_sample_index, first_sample_index + samples)``."""

    first_sample_index: int
    samples: int


class GapTracker:
    """Detects gaps (and restarts) in a stream from ``first_sample_index``."""

    def __init__(self) -> None:
        self.next_index: int | None = None
        self.lost_samples = 0
        self.gaps: list[Gap] = []

    def check(self, block: Block) -> Gap | None:
        gap = None
        if self.next_index is not None and block.first_sample_index > self.next_index:
            gap = Gap(self.next_index, block.first_sample_index - self.next_index)
            self.lost_samples += gap.samples
            self.gaps.append(gap)
        elif self.next_index is not None and block.first_sample_index < self.next_index:
            raise InputError(f"block sequence {block.sequence} starts at sample {block.first_sample_index}, "
                             f"before the end of the previous block ({self.next_index}): stream went back")
        self.next_index = block.next_sample_index
        return gap


class SubjectFilter:
    """One subject's rating-point transmissibility applied to floor acceleration blocks.

    Output channels are the element's rating outputs (``seat.z:acc`` ...). A gap in
    the input keeps the gap in the output (same ``first_sample_index``) — nothing is
    filled; the filter state carries over it (a continuous-signal assumption).
    """

    def __init__(self, element: FeedbackElement) -> None:
        if element.rating is None:
            raise InputError(f"subject {element.element_id!r} has no rating point")
        self.element = element
        self.inputs = tuple(element.rating.inputs)
        self.channels = tuple(r.output for r in element.rating_spec) or tuple(element.rating.outputs)
        self._sim: StreamingSimulator | None = None
        self.gaps = GapTracker()

    def step(self, floor: Block) -> tuple[Block, Gap | None]:
        gap = self.gaps.check(floor)
        if self._sim is None or self._sim.sample_rate_hz != floor.sample_rate_hz:
            # a new rate: the state carries over (same continuous model, same coordinates)
            x = None if self._sim is None else self._sim.state
            self._sim = streaming(self.element.rating.select(outputs=list(self.channels)), floor.sample_rate_hz, x,
                                  cached=True)
        y = self._sim.step(floor.select(self.inputs))
        return replace(floor, data=y, channels=self.channels, units=("m/s^2",) * len(self.channels)), gap
