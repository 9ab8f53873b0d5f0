"""ROS parameters of the nodes: declared with descriptors and ranges, read into a GraphConfig.

The graph fields (:data:`hems_vibration.pipeline.SCALAR_FIELDS`) are parameters
of every node, so one params file (``config/nodes/*.yaml``, ``/**`` section plus
per-node sections) configures the graph and ``hems-vibration replay --config``
alike. Values outside a declared range are rejected by rclpy at declaration
(startup) and at run time; :func:`read_config` turns that into an InputError
naming the parameter, the value and the range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.pipeline import COSTS, SCALAR_FIELDS, SOURCES, GraphConfig, config_from_mapping


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()


GRAPH_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("models", "demo", "models: 'demo', 'demo_modified', 'module:function' or 'file.py:function'"),
    ParamSpec("layout_id", "", "initial layout among the candidates ('' = the first)"),
    ParamSpec("source", "model", "hub-load source", choices=SOURCES),
    ParamSpec("bag_path", "", "rosbag2 bag (directory) of the strut_bag / floor_bag source"),
    ParamSpec("bag_topic", "", "topic in the bag ('' = /hems/strut_elongation or /hems/floor_accel)"),
    ParamSpec("sample_rate_hz", 1000.0, "sample rate of the model source, Hz", 100.0, 100000.0),
    ParamSpec("duration_s", 10.0, "duration of the model source, s of data (0 = endless)", 0.0, 1.0e7),
    ParamSpec("block_s", 1.0, "block length, s of data", 0.001, 60.0),
    ParamSpec("nb_rev_hz", 25.0, "blade-passage frequency Nb/rev, Hz", 1.0, 200.0),
    ParamSpec("tow_kg", 6500.0, "take-off weight for the Table 5 hub loads, kg", 100.0, 100000.0),
    ParamSpec("rpm_variation", 0.0, "rotor-speed variation of the model source (fraction)", 0.0, 0.2),
    ParamSpec("noise_fraction", 0.0, "hub-load noise rms / vertical amplitude", 0.0, 1.0),
    ParamSpec("seed", 0, "noise seed", 0, 2 ** 31 - 1),
    ParamSpec("hub_window_s", 1.0, "phasor window of the strut -> hub force conversion, s", 0.01, 600.0),
    ParamSpec("advisor_window_s", 2.0, "phasor window of the layout advisor, s", 0.05, 600.0),
    ParamSpec("rerank_threshold", 0.05, "re-rank when the hub phasors move by more than this (relative)", 0.0, 10.0),
    ParamSpec("cost_id", "equal", "cost matrix of the vibration index", choices=tuple(COSTS)),
)
assert tuple(p.name for p in GRAPH_PARAMS) == SCALAR_FIELDS, "GRAPH_PARAMS out of step with GraphConfig"

# parameters of every node (graph-wide through the params file's /** section)
COMMON_NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("bad_block_policy", "drop", "a received block that is malformed, non-finite, of a foreign stream, "
              "out of order or a duplicate: drop it (counted, on /diagnostics, a gap downstream) or fail "
              "(the node exits 2)", choices=("drop", "fail")),
)

NODE_PARAMS: dict[str, tuple[ParamSpec, ...]] = {
    "vehicle": (
        ParamSpec("pacing", "fast", "fast (flow-controlled, as fast as the graph consumes) or realtime",
                  choices=("fast", "realtime")),
        ParamSpec("rate_factor", 1.0, "realtime pacing: data seconds per wall second", 0.01, 1000.0),
        ParamSpec("max_in_flight", 4, "fast pacing: blocks published but not yet acknowledged by the rater", 1, 64),
        ParamSpec("min_floor_subscribers", -1, "subscribers of /hems/floor_accel to wait for "
                  "(-1 = one per subject, plus the advisor in floor_bag mode)",
                  -1, 64),
        ParamSpec("min_hub_subscribers", 1, "subscribers of /hems/hub_loads to wait for (the advisor)", 0, 64),
        ParamSpec("wait_for_recorder", False, "start only once the advisor's MCAP log records every topic and "
                  "every writer is matched with it (both pacings; `hems-vibration graph --record-dir` sets it)"),
        ParamSpec("start_timeout_s", 60.0, "give up when the graph is not there after this wall time, s", 1.0, 3600.0),
        ParamSpec("ack_timeout_s", 10.0, "fast pacing: after this wall time without progress (a dead rater), go on "
                  "without its acknowledgements, counting the blocks never acknowledged, s", 0.1, 3600.0),
        ParamSpec("exit_on_end", True, "exit after the end-of-stream block was acknowledged"),
    ),
    "subject": (
        ParamSpec("subject_id", "", "id of the subject this node filters (e.g. pilot1)"),
    ),
    "rater": (
        ParamSpec("stale_s", 5.0, "an input is stale after this wall time without data, s", 0.1, 3600.0),
        ParamSpec("exit_on_end", True, "exit after the final ratings of a finite stream"),
    ),
    "layout_advisor": (
        ParamSpec("record_dir", "", "directory of the MCAP log of every topic ('' = no log)"),
        ParamSpec("split_bytes", 0, "start a new MCAP file after this many bytes (0 = never)", 0, 2 ** 62),
        ParamSpec("split_seconds", 0.0, "start a new MCAP file after this many seconds (0 = never)", 0.0, 1.0e7),
        ParamSpec("exit_on_end", True, "exit after the final ranking of a finite stream"),
    ),
}


def declare(node: Any, specs: tuple[ParamSpec, ...]) -> dict[str, Any]:
    """Declare ``specs`` on an rclpy node with descriptors and ranges; returns the values.

    Raises :class:`InputError` for a value out of range, of the wrong type or not a choice.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    out: dict[str, Any] = {}
    for p in specs:
        d = ParameterDescriptor(name=p.name, description=p.description)
        if p.choices:
            d.additional_constraints = "one of: " + ", ".join(p.choices)
        if p.lo is not None and isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
        elif p.lo is not None and isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
        try:
            value = node.declare_parameter(p.name, p.default, d).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            rng = f" (range {p.lo} .. {p.hi})" if p.lo is not None else ""
            raise InputError(f"node {node.get_name()}: parameter {p.name}{rng}: {exc}") from None
        if p.choices and value not in p.choices:
            raise InputError(f"node {node.get_name()}: parameter {p.name} = {value!r} is not one of "
                             f"{', '.join(p.choices)}")
        out[p.name] = value
    return out


def _reject_changes(params: list[Any]) -> Any:
    from rcl_interfaces.msg import SetParametersResult

    # the graph is configured at start-up; a layout change goes through /hems/active_layout
    return SetParametersResult(successful=False,
                               reason="parameters are read at start-up; change layouts via /hems/active_layout")


def read_config(node: Any, role: str) -> tuple[GraphConfig, dict[str, Any]]:
    """Declare the graph and ``role`` parameters; returns (GraphConfig, node parameters)."""
    g = declare(node, GRAPH_PARAMS)
    own = declare(node, COMMON_NODE_PARAMS + NODE_PARAMS.get(role, ()))
    node.add_on_set_parameters_callback(_reject_changes)  # after declaring: declarations pass
    return config_from_mapping(g, f"node {node.get_name()} parameters"), own
