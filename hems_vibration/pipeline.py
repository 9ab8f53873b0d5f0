"""ROS-free core of the live node graph, shared by the nodes and the offline twin.

The graph (docs/trust.md, README) is a chain of stateful stream stages; each
stage lives here as a plain object fed :class:`~hems_vibration.signal_block.Block`
s, so the nodes are thin shells and ``replay`` computes the very same numbers
without DDS:

- hub-load sources (``model`` harmonic loads, ``strut_bag`` strut elongations
  -> equivalent hub forces, ``floor_bag`` recorded floor accelerations as they are);
- :class:`VehicleStream`: the vehicle ROM coupled with the subjects of the active
  layout, discretised once per layout (first-order hold), hub-load blocks in, floor
  acceleration blocks of the attachment points in use out; a layout change
  re-couples and keeps the vehicle states and those of unchanged subjects;
- :class:`SubjectFilter`: one subject's rating-point transmissibility applied to
  the floor channels it needs, gaps detected from ``first_sample_index`` and
  passed on, never filled;
- :class:`RaterBank`: one streaming ISO 2631 rater per subject, ratings per
  block, the vibration index per second of *data* time (so a replay gives the
  same numbers every time), gaps excluded from exposure;
- :func:`rank_layouts`: the candidate layouts ranked for an estimated hub-force
  phasor set; :func:`replay`: the offline twin.

Channel names follow the naming contract: floor accelerations ``3L.z:acc``,
hub forces ``hub.fx``, strut elongations ``strut1:elongation``, rating points
``seat.z:acc``. Time is data time: sample ``n`` is at ``n / sample_rate_hz``.

Discretisation is a first-order hold (see :data:`HOLD`).

The stages live in :mod:`hems_vibration.graph_core` (``layout_spec``, ``models``,
``sources``, ``vehicle_stream``, ``subject_filter``, ``rater_bank``, ``advisor``,
``config``, ``replay``); this module re-exports them, the one import the nodes and
the ``replay``/``graph`` commands use. Rotor phase:
hub-load blocks carry a ``rotor.phase`` channel (Nb/rev phase, rad) next to
the forces, so phasor estimates downstream follow rotor-speed changes.
"""

from hems_vibration.graph_core.advisor import (Advisor, LayoutScoreValue, PhasorEstimator,  # noqa: F401
                                               RankingValue, hub_phasors_from_floor, layout_vi, layouts_aw,
                                               predict_aw, rank_layouts)
from hems_vibration.graph_core.config import (COSTS, SCALAR_FIELDS, SOURCES, GraphConfig,  # noqa: F401
                                              config_from_mapping, config_from_params_file, load_params_file,
                                              resolve_config_paths)
from hems_vibration.graph_core.layout_spec import LayoutSpec, Placement, layout_from_mapping  # noqa: F401
from hems_vibration.graph_core.models import (ElementFactory, Models, couple_elements, demo_models,  # noqa: F401
                                              layout_elements, load_models, resolve_callable, used_dofs)
from hems_vibration.graph_core.rater_bank import (EU_ACTION, EU_LIMIT, Metrics, RaterBank,  # noqa: F401
                                                  RatingValue, VIValue, cost_vector, make_rater, weighting_gain)
from hems_vibration.graph_core.replay import (Pipeline, Progress, ReplayResult, bag_duration_s,  # noqa: F401
                                              check_source, hub_blocks, rechunk, replay)
from hems_vibration.graph_core.sources import (PHASE, SPEED, HarmonicLoads, RotorPhase, StrutToHub,  # noqa: F401
                                               floor_channels, harmonic_fit, model_source, strut_channels_of,
                                               strut_model, strut_response, table5_loads)
from hems_vibration.graph_core.subject_filter import Gap, GapTracker, SubjectFilter  # noqa: F401
from hems_vibration.graph_core.vehicle_stream import HOLD, VehicleStream, streaming  # noqa: F401
from hems_vibration.vehicle.flight_test import unit_factor  # noqa: F401
from hems_vibration.vehicle.sources import G0, HUB_FORCES  # noqa: F401
