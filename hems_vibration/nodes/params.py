"""ROS parameters of the nodes: declared with descriptors and ranges, read into a GraphConfig.

The graph fields (:data:`hems_vibration.pipeline.SCALAR_FIELDS`) are parameters
of every node, so one params file (``config/nodes/*.yaml``, ``/**`` section plus
per-node sections) configures the graph and ``hems-vibration replay --config``
alike. Values outside a declared range are rejected by rclpy at declaration
(startup) and at run time; :func:`read_config` turns that into an InputError
naming the parameter, the value and the range.

Every parameter of ours is declared ``read_only``: the graph is configured at
start-up (a model, a source, a window cannot change under a running stream), so
rclpy refuses a ``set_parameters`` on any of them ("read-only parameter"); a
layout change goes through the ``hems/active_layout`` topic instead. rclpy's own
``use_sim_time`` stays settable.
"""

from __future__ import annotations

import fnmatch
import functools
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.graph_core.config import COSTS, SCALAR_FIELDS, SOURCES, GraphConfig, config_from_mapping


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
    ParamSpec("rank_period_s", 1.0, "the advisor estimates (and at most ranks) once per this much data, s",
              0.01, 600.0),
    ParamSpec("cost_id", "equal", "cost matrix of the vibration index", choices=tuple(COSTS)),
    ParamSpec("daily_exposure_h", 8.0, "the working day each person's A(8) is of (SubjectRating.a8), h",
              0.01, 24.0),
    ParamSpec("vehicle_family", "", "scheduled vehicle: '' (the fixed vehicle of models), 'demo', a demo-family "
              ".yaml or a parametric .npz; follows the strut bag's flight-condition channels"),
    ParamSpec("schedule_period_s", 0.1, "scheduled vehicle: the flight condition is checked every this much "
              "data, s", 0.001, 600.0),
    ParamSpec("schedule_tolerance", 0.005, "scheduled vehicle: re-interpolate when a parameter moved by more "
              "than this fraction of its grid spacing", 0.0, 1.0),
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
        ParamSpec("min_floor_subscribers", -1, "subscribers of hems/floor_accel to wait for "
                  "(-1 = one per subject, plus the advisor in floor_bag mode and the logger with wait_for_recorder)",
                  -1, 64),
        ParamSpec("min_hub_subscribers", 1, "subscribers of hems/hub_loads to wait for (the advisor)", 0, 64),
        ParamSpec("wait_for_recorder", False, "start only once the advisor's MCAP log records every topic and "
                  "every writer is matched with it (both pacings; without it, when the advisor says it records)"),
        ParamSpec("start_timeout_s", 60.0, "give up when the graph is not there after this wall time, s", 1.0, 3600.0),
        ParamSpec("ack_timeout_s", 10.0, "fast pacing: after this wall time without progress (a dead rater), go on "
                  "without its acknowledgements, counting the blocks never acknowledged, s", 0.1, 3600.0),
        ParamSpec("exit_on_end", True, "exit after the end-of-stream block was acknowledged"),
        ParamSpec("plot_rate_hz", 100.0, "rate of the plottable floor series (anti-aliased, decimated; must "
                  "divide the sample rate; 0 = none), Hz", 0.0, 100000.0),
    ),
    "subject": (
        ParamSpec("subject_id", "", "id of the subject this node filters (e.g. pilot1)"),
    ),
    "rater": (
        ParamSpec("stale_s", 5.0, "an input is stale after this wall time without data, s", 0.1, 3600.0),
        ParamSpec("plot_rate_hz", 100.0, "rate of the plottable rating-point acceleration series (anti-aliased, "
                  "decimated; must divide the sample rate; 0 = none), Hz", 0.0, 100000.0),
        ParamSpec("plot_metrics_rate_hz", 10.0, "rate of the plottable running rms and a_w series (must divide "
                  "the sample rate; 0 = none), Hz", 0.0, 100000.0),
        ParamSpec("exit_on_end", True, "exit after the final ratings of a finite stream"),
    ),
    "layout_advisor": (
        ParamSpec("record_dir", "", "directory of the MCAP log of every topic ('' = no log)"),
        ParamSpec("split_bytes", 0, "start a new MCAP file after this many bytes (0 = never)", 0, 2 ** 62),
        ParamSpec("split_seconds", 0.0, "start a new MCAP file after this many seconds (0 = never)", 0.0, 1.0e7),
        ParamSpec("exit_on_end", True, "exit after the final ranking of a finite stream"),
    ),
    # not part of the rating chain; here so that a params file may configure it like the others
    "live_view": (
        ParamSpec("host", "127.0.0.1", "address the WebSocket server binds (loopback unless you mean otherwise)"),
        ParamSpec("port", 8765, "TCP port of the WebSocket server (0 = any free one)", 0, 65535),
        ParamSpec("queue_size", 4096, "the bridge's queue between the ROS callbacks and the server, messages "
                  "(full: the oldest is dropped and counted)", 1, 10_000_000),
        ParamSpec("client_backlog", 1024, "the server's outbox per client, messages (full: the client's "
                  "oldest messages are dropped; also the size of its control queue, whose overflow "
                  "disconnects the client: keep it above the number of topics)", 1, 10_000_000),
        ParamSpec("discovery_period_s", 0.5, "look for new topics of the graph this often, wall s", 0.05, 60.0),
        ParamSpec("reader_depth", 100, "KEEP_LAST depth of each subscription, messages", 1, 100_000),
    ),
}


def declare(node: Any, specs: tuple[ParamSpec, ...]) -> dict[str, Any]:
    """Declare ``specs`` on an rclpy node with descriptors and ranges; returns the values.

    Raises :class:`InputError` for a value out of range, of the wrong type or not a choice.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    argv = tuple(sys.argv)  # what rclpy.init() parsed for the node executables
    _check_params_files(argv)
    later = later_command_line_values(argv, node.get_name(), node.get_fully_qualified_name())
    out: dict[str, Any] = {}
    for p in specs:
        d = ParameterDescriptor(name=p.name, description=p.description, read_only=True)
        if p.choices:
            d.additional_constraints = "one of: " + ", ".join(p.choices)
        if p.lo is not None and isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
        elif p.lo is not None and isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
        try:
            if p.name in later:  # a -p after the params file (rclpy would let the file's node section win)
                value = node.declare_parameter(p.name, later[p.name], d, ignore_override=True).value
            else:
                value = node.declare_parameter(p.name, p.default, d).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            rng = f" (range {p.lo} .. {p.hi})" if p.lo is not None else ""
            raise InputError(f"node {node.get_name()}: parameter {p.name}{rng}: {exc}") from None
        if p.choices and value not in p.choices:
            raise InputError(f"node {node.get_name()}: parameter {p.name} = {value!r} is not one of "
                             f"{', '.join(p.choices)}")
        out[p.name] = value
    return out


def read_config(node: Any, role: str) -> tuple[GraphConfig, dict[str, Any]]:
    """Declare the graph and ``role`` parameters; returns (GraphConfig, node parameters)."""
    g = declare(node, GRAPH_PARAMS)
    own = declare(node, COMMON_NODE_PARAMS + NODE_PARAMS.get(role, ()))
    g, own = _resolve_paths(node, g), _resolve_paths(node, own)
    return config_from_mapping(g, f"node {node.get_name()} parameters"), own


def _resolve_paths(node: Any, params: dict[str, Any]) -> dict[str, Any]:
    """File references made absolute relative to the params file that set them (graph_core.config's rule;
    a ``-p`` value, an override or a default is relative to the current directory)."""
    from hems_vibration.graph_core.config import PATH_PARAMS, resolve_config_paths

    out = dict(params)
    for name in (*PATH_PARAMS, "models", "vehicle_family"):
        if name in out:
            src = params_file_of(tuple(sys.argv), node.get_name(), node.get_fully_qualified_name(), name)
            out[name] = resolve_config_paths({name: out[name]}, src.resolve().parent if src else None)[name]
    return out


# ---------------------------------------------------------------- params files and -p on the command line
#: parameters rclpy declares on every node itself
ROS_BUILTIN_PARAMS = frozenset({"use_sim_time", "start_type_description_service"})
#: node names of the graph (subject nodes are ``subject`` or ``subject_<id>``)
GRAPH_NODES = ("vehicle", "subject", "rater", "layout_advisor", "live_view")


def _role_of_section(key: str) -> str | None:
    """``/**`` -> ``"*"``; ``vehicle``, ``/vehicle``, ``/**/vehicle`` -> ``"vehicle"``; ``subject_pilot1`` ->
    ``"subject"``; anything else None."""
    if key == "/**":
        return "*"
    name = key.split("/")[-1]
    if name.startswith("subject"):
        return "subject"
    return name if name in NODE_PARAMS else None


def known_parameters(role: str) -> frozenset[str]:
    """Parameters a params-file section of ``role`` may set (``"*"``: the ``/**`` section, any node's)."""
    roles = NODE_PARAMS if role == "*" else (role,)
    own = {p.name for r in roles for p in NODE_PARAMS.get(r, ())}
    return frozenset({p.name for p in GRAPH_PARAMS} | {p.name for p in COMMON_NODE_PARAMS} | own
                     | ROS_BUILTIN_PARAMS)


def check_params_file(path: str | Path) -> None:
    """Every section of a graph params file names a node of the graph and sets only its parameters.

    rclpy ignores a parameter no node declares, so ``block_sec: 0.5`` or a ``vehicel:``
    section would silently configure nothing; both are :class:`InputError`\\ s naming the
    file, the key and the closest valid name.
    """
    from hems_vibration.graph_core.config import params_file_sections
    from hems_vibration.yamlio import did_you_mean

    for key, params in params_file_sections(path).items():
        role = _role_of_section(key)
        if role is None:
            names = [*GRAPH_NODES, *(f"/{n}" for n in GRAPH_NODES), *(f"/**/{n}" for n in GRAPH_NODES)]
            raise InputError(f"{path}: section {key!r} is not a node of the graph{did_you_mean(key, names)} "
                             f"(nodes: /**, {', '.join(GRAPH_NODES)}, subject_<id>; /**/<node> in any namespace)")
        known = known_parameters(role)
        for name in params:
            if name not in known and not str(name).startswith("qos_overrides"):
                where = "the /** section" if role == "*" else f"section {key!r}"
                raise InputError(f"{path}: {where}: unknown parameter {name!r}{did_you_mean(name, known)}")


_VALUE_OPTIONS = frozenset({"-r", "--remap", "--log-level", "--log-config-file", "-e", "--enclave",
                            "--log-file-name"})


def ros_args_in_order(argv: Sequence[str]) -> list[tuple[str, Any]]:
    """``("file", path)`` and ``("param", (name, value))`` of the ``--ros-args`` sections of ``argv``, in order.

    Values of ``-p name:=value`` are parsed as YAML, as rcl does.
    """
    from hems_vibration.yamlio import safe_load

    out: list[tuple[str, Any]] = []
    inside, i = False, 0
    while i < len(argv):
        a = argv[i]
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in ("-p", "--param") and i + 1 < len(argv):
            name, sep, text = argv[i + 1].partition(":=")
            if sep:
                try:
                    value = safe_load(text)
                except Exception:  # noqa: BLE001 - rcl takes an unparsable value as a string
                    value = text
                out.append(("param", (name, text if value is None else value)))
            i += 1
        elif inside and a == "--params-file" and i + 1 < len(argv):
            out.append(("file", argv[i + 1]))
            i += 1
        elif inside and a in _VALUE_OPTIONS:
            i += 1
        i += 1
    return out


def _section_applies(key: str, node_name: str, fqn: str) -> bool:
    if key == "/**":
        return True
    pattern = key if key.startswith("/") else "/" + key
    # rcl's rule: ``/**`` stands for any namespace, the root one included (``/**/vehicle`` is ``/vehicle``
    # and ``/heli1/vehicle``); a bare ``vehicle`` is the root namespace's node only
    return pattern == fqn or any(fnmatch.fnmatchcase(fqn, p) for p in
                                 (pattern.replace("**", "*"), pattern.replace("/**", "", 1)))


def later_command_line_values(argv: Sequence[str], node_name: str, fqn: str) -> dict[str, Any]:
    """``-p`` values that come after every ``--params-file`` setting the same parameter for this node.

    ROS 2's rule is that a later ``-p`` beats an earlier params file; rclpy applies the
    ``-p`` overrides as if they were a ``/**`` section, so a node section of the file
    (``layout_advisor: record_dir: ""``) would win over ``-p record_dir:=out``.
    """
    from hems_vibration.graph_core.config import params_file_sections

    last: dict[str, tuple[int, Any, bool]] = {}  # name -> (position, value, from -p)
    for pos, (kind, item) in enumerate(ros_args_in_order(argv)):
        if kind == "param":
            last[item[0]] = (pos, item[1], True)
            continue
        try:
            sections = params_file_sections(item)
        except InputError:
            continue  # rclpy reports an unreadable params file itself
        for key, params in sections.items():
            if _section_applies(key, node_name, fqn):
                for name in params:
                    last[name] = (pos, None, False)
    return {name: v for name, (_pos, v, from_p) in last.items() if from_p}


def params_file_of(argv: Sequence[str], node_name: str, fqn: str, name: str) -> Path | None:
    """The ``--params-file`` whose value of ``name`` this node gets: the last one setting it for the node,
    None when a later ``-p`` sets it or no file does."""
    from hems_vibration.graph_core.config import params_file_sections

    src: Path | None = None
    for kind, item in ros_args_in_order(argv):
        if kind == "param":
            if item[0] == name:
                src = None
            continue
        try:
            sections = params_file_sections(item)
        except InputError:
            continue  # rclpy reports an unreadable params file itself
        if any(_section_applies(key, node_name, fqn) and name in params for key, params in sections.items()):
            src = Path(item)
    return src


@functools.lru_cache(maxsize=8)
def _check_params_files(argv: tuple[str, ...]) -> None:
    """Check every ``--params-file`` of the command line once per process (nodes declare twice)."""
    for kind, item in ros_args_in_order(argv):
        if kind == "file":
            check_params_file(item)
