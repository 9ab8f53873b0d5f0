"""The vehicle ROM coupled with the active layout, streamed block by block (first-order hold)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, layout_elements, used_dofs
from hems_vibration.signal_block import Block
from hems_vibration.simulate import StreamingSimulator
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.sources import HUB_FORCES


#: input hold of every discretisation in the graph. Why not zero-order hold: a ZOH
#: model of sampled *continuous* signals lags by half a sample (4.5 degrees at
#: 25 Hz and 1 kHz) on its state path but not on its feedthrough ``D``
#: (accelerations), which skews phases between channels; the triangle hold has no
#: such delay and is still causal, so it streams block by block.
HOLD = "foh"


def streaming(ss: StateSpace, sample_rate_hz: float, x0: np.ndarray | None = None) -> StreamingSimulator:
    """The graph's block simulator of ``ss`` (first-order hold, modal; :mod:`hems_vibration.simulate`).

    Results do not depend on how a record is cut into blocks; the state carried is
    the causal FOH state (``scipy.signal.cont2discrete(method="foh")``'s).
    """
    return StreamingSimulator(ss, sample_rate_hz, x0=x0, hold=HOLD)


class VehicleStream:
    """Vehicle ROM coupled with the active layout: hub-force blocks -> floor acceleration blocks.

    Outputs ``<dof>:acc`` (m/s^2) of every attachment DOF of the layout's subjects.
    """

    def __init__(self, models: Models, layout: LayoutSpec, sample_rate_hz: float,
                 inputs: Sequence[str] = HUB_FORCES) -> None:
        self.models = models
        self.sample_rate_hz = float(sample_rate_hz)
        self.inputs = tuple(inputs)
        self.layout: LayoutSpec | None = None
        self._sim: StreamingSimulator | None = None
        self._blocks: dict[str, tuple[int, int]] = {}
        self.set_layout(layout)

    def set_layout(self, layout: LayoutSpec) -> None:
        """Re-couple for ``layout``; vehicle states and those of unchanged subjects carry on."""
        elems = layout_elements(self.models, layout)
        T = self.models.coupled(layout)
        self.dofs = used_dofs(self.models, layout)
        self.channels = tuple(f"{d}:acc" for d in self.dofs)
        sub = T.select(outputs=list(self.channels), inputs=list(self.inputs))
        x = np.zeros(T.n_states)
        nv = self.models.vehicle.n_states
        blocks: dict[str, tuple[int, int]] = {}
        pos = nv
        for p, e in zip(list(layout.placements) + [None] * len(self.models.plant_elements), elems):
            key = f"{e.element_id}@{'-'.join(e.dofs)}"
            blocks[key] = (pos, pos + e.ks.n_states)
            pos += e.ks.n_states
        if self._sim is not None:
            x_old = self._sim.state
            x[:nv] = x_old[:nv]
            for key, (a, b) in blocks.items():
                if key in self._blocks:
                    oa, ob = self._blocks[key]
                    x[a:b] = x_old[oa:ob]
        self._sim, self._blocks, self.layout = streaming(sub, self.sample_rate_hz, x), blocks, layout

    def step(self, hub: Block) -> Block:
        """Floor accelerations for one hub-force block (same indices, stamps, flags)."""
        if hub.sample_rate_hz != self.sample_rate_hz:
            raise InputError(f"hub-load block at {hub.sample_rate_hz} Hz, vehicle discretised at "
                             f"{self.sample_rate_hz} Hz")
        assert self._sim is not None
        y = self._sim.step(hub.select(self.inputs))
        return replace(hub, data=y, channels=self.channels, units=("m/s^2",) * len(self.channels))
