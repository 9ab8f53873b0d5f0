"""The vehicle ROM coupled with the active layout, streamed block by block (first-order hold)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hems_vibration import disk_cache
from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, layout_elements, used_dofs
from hems_vibration.graph_core.schedule import Schedule, coupled_at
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


#: what a simulator's set-up is a function of besides the model's matrices and the rate
_STREAMING_MODULES = ("hems_vibration.statespace", "hems_vibration.simulate", "hems_vibration.graph_core.vehicle_stream")


def streaming(ss: StateSpace, sample_rate_hz: float, x0: np.ndarray | None = None,
              cached: bool = False) -> StreamingSimulator:
    """The graph's block simulator of ``ss`` (first-order hold, modal; :mod:`hems_vibration.simulate`).

    Results do not depend on how a record is cut into blocks; the state carried is
    the causal FOH state (``scipy.signal.cont2discrete(method="foh")``'s).

    ``cached``: set up once per model and rate and kept on disk
    (:mod:`hems_vibration.disk_cache`, keyed by the matrices, the rate and the simulator's
    source). For a subject's model, which is the same every run: computing its modal form
    and hold needs scipy.linalg, whose import alone was a quarter of a subject node's
    start-up. Not for the vehicle: a coupled model is a few MB of pickle, one per layout
    and, for a scheduled vehicle, per flight-condition update. A cached simulator is the
    pickle of a fresh one (bit-identical), given ``ss`` itself as its model and then the
    state ``x0``.
    """
    fs = float(sample_rate_hz)
    where = disk_cache.cache_dir() if cached else None
    if where is None or not (fs > 0 and np.isfinite(fs)):
        return StreamingSimulator(ss, fs, x0=x0, hold=HOLD)  # (a bad rate: the simulator's own error)
    mats = [np.ascontiguousarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D)]
    key = disk_cache.content_key(_STREAMING_MODULES, repr([m.shape for m in mats]).encode(),
                                 *(m.tobytes() for m in mats), fs.hex().encode(), HOLD.encode())
    sim = disk_cache.cached("streaming", key, where, lambda: StreamingSimulator(ss, fs, hold=HOLD),
                            lambda got: isinstance(got, StreamingSimulator) and got.samples_done == 0)
    sim.model = ss
    sim.reset(x0)
    return sim


class VehicleStream:
    """Vehicle ROM coupled with the active layout: hub-force blocks -> floor acceleration blocks.

    Outputs ``<dof>:acc`` (m/s^2) of every attachment DOF of the layout's subjects.

    schedule: a :class:`~hems_vibration.graph_core.schedule.Schedule` of a vehicle family
    (None: the fixed ``models.vehicle``). The ROM is then the family's at the condition the
    hub blocks carry (their flight-condition channels), replaced where the schedule says: the
    block is cut at those samples, and the continuous state ``x`` (vehicle modal coordinates,
    consistent across the family, and the subjects' states) carries over, so the response is
    continuous but for the change of the output and feed-through rows (the interpolation's own
    step). Where no update falls in a block it is simulated in one piece, as without a schedule.
    """

    def __init__(self, models: Models, layout: LayoutSpec, sample_rate_hz: float,
                 inputs: Sequence[str] = HUB_FORCES, schedule: Schedule | None = None) -> None:
        self.models = models
        self.sample_rate_hz = float(sample_rate_hz)
        self.inputs = tuple(inputs)
        self.schedule = schedule
        self.layout: LayoutSpec | None = None
        self._sim: StreamingSimulator | None = None
        self._blocks: dict[str, tuple[int, int]] = {}
        #: the scheduled vehicle (None until the first block gives its condition)
        self._vehicle: StateSpace | None = None if schedule is not None else models.vehicle
        #: (absolute sample index, condition) of every model update, in stream order
        self.updates: list[tuple[int, dict[str, float]]] = []
        #: seconds (wall clock) spent building models at updates (re-interpolation, coupling, discretisation)
        self.update_cpu_s = 0.0
        self.set_layout(layout)

    def _coupled(self, layout: LayoutSpec) -> StateSpace:
        if self.schedule is None:
            return self.models.coupled(layout)
        assert self._vehicle is not None
        return coupled_at(self.models, self._vehicle, layout)

    def set_layout(self, layout: LayoutSpec) -> None:
        """Re-couple for ``layout``; vehicle states and those of unchanged subjects carry on."""
        elems = layout_elements(self.models, layout)
        self.dofs = used_dofs(self.models, layout)
        self.channels = tuple(f"{d}:acc" for d in self.dofs)
        nv = self._vehicle.n_states if self._vehicle is not None else 0   # (recomputed at the first update)
        blocks: dict[str, tuple[int, int]] = {}
        pos = nv
        for p, e in zip(list(layout.placements) + [None] * len(self.models.plant_elements), elems):
            key = f"{e.element_id}@{'-'.join(e.dofs)}"
            blocks[key] = (pos, pos + e.ks.n_states)
            pos += e.ks.n_states
        if self._vehicle is None:   # scheduled, before the first block: coupled once its condition is known
            self._blocks, self.layout = blocks, layout
            return
        T = self._coupled(layout)
        sub = T.select(outputs=list(self.channels), inputs=list(self.inputs))
        x = np.zeros(T.n_states)
        if self._sim is not None:
            x_old = self._sim.state
            x[:nv] = x_old[:nv]
            for key, (a, b) in blocks.items():
                if key in self._blocks:
                    oa, ob = self._blocks[key]
                    x[a:b] = x_old[oa:ob]
        self._sim, self._blocks, self.layout = streaming(sub, self.sample_rate_hz, x), blocks, layout

    def _update(self, condition: dict[str, float], index: int, u_next: np.ndarray) -> None:
        """Replace the ROM by the family's at ``condition`` before the sample ``index`` (input ``u_next``)."""
        t0 = time.perf_counter()
        assert self.schedule is not None and self.layout is not None
        x = self._sim.physical_state(u_next) if self._sim is not None else None
        self._vehicle = self.schedule.family.model_at(condition)
        if x is None:   # the stream's first sample: couple and start at rest, as without a schedule
            self.set_layout(self.layout)
        else:
            sub = self._coupled(self.layout).select(outputs=list(self.channels), inputs=list(self.inputs))
            sim = streaming(sub, self.sample_rate_hz)
            # same state coordinates (tracked modes, then the subjects' states, as before):
            # the continuous state is what carries over, not the discretisation's causal one
            sim.reset_physical(x, u_next)
            self._sim = sim
        self.updates.append((index, dict(condition)))
        self.update_cpu_s += time.perf_counter() - t0

    def step(self, hub: Block) -> Block:
        """Floor accelerations for one hub-force block (same indices, stamps, flags)."""
        if hub.sample_rate_hz != self.sample_rate_hz:
            raise InputError(f"hub-load block at {hub.sample_rate_hz} Hz, vehicle discretised at "
                             f"{self.sample_rate_hz} Hz")
        u = hub.select(self.inputs)
        ups = self.schedule.updates(hub) if self.schedule is not None else []
        if not ups:
            assert self._sim is not None
            y = self._sim.step(u)
        else:
            parts, pos = [], 0
            for up in ups:
                if up.offset > pos:
                    parts.append(self._sim.step(u[pos:up.offset]))
                    pos = up.offset
                self._update(dict(up.condition), up.index, u[pos])
            parts.append(self._sim.step(u[pos:]))
            y = np.vstack(parts)
        return replace(hub, data=y, channels=self.channels, units=("m/s^2",) * len(self.channels))
