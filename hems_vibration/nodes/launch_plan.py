"""What ``launch/hems_graph.launch.py`` starts: one process per node of the graph, with its parameters.

No rclpy and no ``launch`` import here, so the plan is computed (and tested) without
a ROS 2 launch install. The node set is :func:`hems_vibration.graph_core.config.graph_nodes`,
the one ``hems-vibration graph`` composes in one process.

Each node gets one parameter mapping, merged here from the params file and the
launch arguments, rather than the params file plus launch overrides: launch_ros
hands dict parameters to the node as a ``/**`` section, and rclpy lets a node
section of the params file (``/**/vehicle: pacing: fast``) win over it, so a
``pacing:=realtime`` launch argument would be silently ignored. Merging here also
resolves the file's relative paths against the file (the node would otherwise see
launch's temporary parameter file as their origin).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.graph_core.config import (SCALAR_FIELDS, GraphNode, config_from_mapping,
                                              config_from_params_file, default_params_file, graph_nodes,
                                              params_file_sections, resolve_config_paths)
from hems_vibration.resources import resolve_reference

#: launch arguments of hems_graph.launch.py: name -> (default, description); "" = from the params file
LAUNCH_ARGUMENTS: dict[str, tuple[str, str]] = {
    "namespace": ("", "ROS namespace of the whole graph, e.g. /heli1 ('' = the root namespace)"),
    "params_file": ("", "ROS params file of the graph ('' = the shipped config/nodes/demo.yaml)"),
    "source": ("", "hub-load source: model | strut_bag | floor_bag ('' = the params file's)"),
    "bag": ("", "rosbag2 bag to replay ('' = the params file's bag_path; a bag alone means source strut_bag)"),
    "pacing": ("", "fast | realtime ('' = the params file's)"),
    "use_sim_time": ("false", "every node's ROS clock follows the replay's clock topic (true | false)"),
    "record_dir": ("", "log every topic to MCAP in a new folder here ('' = no log)"),
}


@dataclass(frozen=True)
class LaunchNode:
    """One process of the launch: the node and every parameter it is given (all declared by its role)."""

    node: GraphNode
    namespace: str
    parameters: Mapping[str, Any] = field(default_factory=dict)


def _bool(name: str, text: str) -> bool:
    t = text.strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off", ""):
        return False
    raise InputError(f"launch argument {name}:={text!r} is not true or false")


def namespace_of(text: str) -> str:
    """A launch ``namespace`` argument as an absolute namespace ('' stays '')."""
    t = text.strip()
    if not t or t == "/":
        return ""
    return t if t.startswith("/") else "/" + t


def file_parameters(path: Path, name: str, fqn: str) -> dict[str, Any]:
    """The parameters ``path`` gives node ``name`` (fully qualified ``fqn``): wildcard sections (``/**``,
    ``/**/vehicle``) in file order, then sections naming the node exactly, as rclpy ranks them."""
    from hems_vibration.nodes.params import _section_applies

    sections = params_file_sections(path)
    out: dict[str, Any] = {}
    for wild in (True, False):
        for key, params in sections.items():
            if ("*" in key) == wild and _section_applies(key, name, fqn):
                out.update(params)
    return out


def launch_plan(arguments: Mapping[str, str]) -> tuple[LaunchNode, ...]:
    """The processes of the launch for these launch arguments (names of :data:`LAUNCH_ARGUMENTS`).

    Relative ``params_file``/``bag``/``record_dir`` arguments are relative to the current
    directory (command-line values); paths inside the params file relative to the file.
    Raises :class:`InputError` for an unknown argument, a bad params file, value or bag.
    """
    from hems_vibration.graph_core.replay import check_source
    from hems_vibration.nodes.params import check_params_file, known_parameters

    bad = sorted(set(arguments) - set(LAUNCH_ARGUMENTS))
    if bad:
        raise InputError(f"unknown launch argument(s) {', '.join(bad)} (known: {', '.join(LAUNCH_ARGUMENTS)})")
    a = {k: str(arguments.get(k, d)) for k, (d, _) in LAUNCH_ARGUMENTS.items()}
    path = Path(resolve_reference(a["params_file"], None)) if a["params_file"] else default_params_file()
    check_params_file(path)  # a misspelt key would configure nothing, silently
    cfg = config_from_params_file(path)
    over: dict[str, Any] = {}
    if a["bag"]:
        over["bag_path"] = resolve_reference(a["bag"], None)
        if cfg.source == "model":
            over["source"] = "strut_bag"
    if a["source"]:
        over["source"] = a["source"]
    if over:
        cfg = config_from_mapping({**{k: getattr(cfg, k) for k in SCALAR_FIELDS}, **over}, "launch arguments")
    check_source(cfg)  # a missing bag fails the launch, before any process starts
    if a["pacing"] not in ("", "fast", "realtime"):
        raise InputError(f"launch argument pacing:={a['pacing']!r} is not fast or realtime")
    record_dir = resolve_reference(a["record_dir"], None)
    sim = _bool("use_sim_time", a["use_sim_time"])
    if sim and cfg.source == "model":  # as `hems-vibration graph --use-sim-time`: nothing would publish a clock
        raise InputError("launch argument use_sim_time:=true: the model source publishes no clock (only a bag "
                         "replay does: source strut_bag or floor_bag)")
    ns = namespace_of(a["namespace"])
    graph = {k: getattr(cfg, k) for k in SCALAR_FIELDS}
    out = []
    for n in graph_nodes(cfg):
        fqn = f"{ns}/{n.name}"
        own = resolve_config_paths(file_parameters(path, n.name, fqn), path.resolve().parent)
        params: dict[str, Any] = {**own, **graph, "use_sim_time": sim}
        if n.role == "subject":
            params["subject_id"] = n.subject_id
        if n.role == "vehicle":
            if a["pacing"]:
                params["pacing"] = a["pacing"]
            if record_dir:
                params["wait_for_recorder"] = True
        if n.role == "layout_advisor" and record_dir:
            params["record_dir"] = record_dir
        known = known_parameters(n.role)
        out.append(LaunchNode(n, ns, {k: v for k, v in params.items()
                                      if k in known or str(k).startswith("qos_overrides")}))
    return tuple(out)
