"""launch/hems_graph.launch.py, tested without a ROS 2 launch install.

The PyPI wheels have no ``launch``/``launch_ros``, so the launch file runs here
against stand-ins that record what it asks for (Node(...), DeclareLaunchArgument(...),
OpaqueFunction(...)); the real launch system is not exercised. What is checked:
the file compiles; it declares exactly the documented arguments; every node it
starts is an executable of setup.py's NODES whose entry point exists; every
parameter it gives a node is declared by that node (real rclpy nodes built in
this process with those parameters) with the value given; its node set and
namespace equal those ``hems-vibration graph`` composes for the same config
(the composed nodes captured from the graph command itself).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from hems_vibration import bagio
from hems_vibration.errors import InputError
from hems_vibration.signal_block import split_record

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
LAUNCH_FILE = REPO / "launch" / "hems_graph.launch.py"


def setup_nodes() -> dict[str, str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no NODES dict")


class _Recorded:
    """A launch action stand-in: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    """The launch file imported against recording stand-ins of launch / launch_ros."""
    mods = {name: types.ModuleType(name) for name in
            ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = type("LaunchDescription", (_Recorded,), {})
    mods["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (_Recorded,), {})
    mods["launch.actions"].OpaqueFunction = type("OpaqueFunction", (_Recorded,), {})
    mods["launch.substitutions"].LaunchConfiguration = _LaunchConfiguration
    mods["launch_ros.actions"].Node = type("Node", (_Recorded,), {})
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("hems_graph_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def launched(mod, **arguments) -> list[_Recorded]:
    """The Node actions the launch file returns for these launch arguments (others at their defaults)."""
    ld = mod.generate_launch_description()
    (entities,) = ld.args
    declared = {e.kwargs.get("name", e.args[0] if e.args else None): e.kwargs["default_value"]
                for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    unknown = set(arguments) - set(declared)
    assert not unknown, f"not launch arguments: {unknown}"
    return opaque.kwargs["function"]({**declared, **arguments})


def small_params(tmp_path: Path) -> Path:
    """A params file of the small test models and a strut bag next to it (relative path, as users write)."""
    fs = 1000.0
    x = 1e-5 * np.sin(2 * np.pi * 25.0 * np.arange(2000) / fs)[:, None] * np.ones((1, 4))
    bagio.write_blocks(tmp_path / "bags" / "s.mcap", "/hems/strut_elongation",
                       split_record(x, [f"strut{i}:elongation" for i in range(1, 5)], ["m"] * 4, fs, 500))
    p = tmp_path / "cfg" / "params.yaml"
    p.parent.mkdir()
    p.write_text("\n".join([
        "/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
        "    source: strut_bag", "    bag_path: ../bags/s.mcap", "    block_s: 0.5",
        "/**/vehicle:", "  ros__parameters:", "    pacing: fast", "    start_timeout_s: 30.0",
        "/**/layout_advisor:", "  ros__parameters:", "    split_bytes: 0"]) + "\n")
    return p


def test_launch_file_compiles_and_is_installed():
    compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), "exec")
    setup_py = (REPO / "setup.py").read_text()
    assert 'tree("launch", ("*.launch.py",))' in setup_py  # share/hems_vibration/launch (colcon test checks it)


def test_declares_the_documented_arguments(launch_module):
    from hems_vibration.nodes.launch_plan import LAUNCH_ARGUMENTS

    (entities,) = launch_module.generate_launch_description().args
    names = [e.kwargs["name"] if "name" in e.kwargs else e.args[0] for e in entities
             if type(e).__name__ == "DeclareLaunchArgument"]
    assert names == list(LAUNCH_ARGUMENTS)
    assert set(names) == {"namespace", "params_file", "source", "bag", "pacing", "use_sim_time", "record_dir"}


def test_shipped_config_one_subject_node_per_subject_and_real_executables(launch_module, tmp_path, monkeypatch):
    from hems_vibration.graph_core.config import config_from_params_file, default_params_file, graph_nodes

    monkeypatch.chdir(tmp_path)  # the shipped config is found without the repository as cwd
    nodes = launched(launch_module)
    exes = setup_nodes()
    for n in nodes:
        assert n.kwargs["package"] == "hems_vibration"
        target = exes[n.kwargs["executable"]]  # KeyError: not an installed executable
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func))
    cfg = config_from_params_file(default_params_file())
    assert [n.kwargs["name"] for n in nodes] == [g.name for g in graph_nodes(cfg)]
    subjects = [n for n in nodes if n.kwargs["executable"] == "subject_node"]
    assert [s.kwargs["parameters"][0]["subject_id"] for s in subjects] == \
        ["pilot1", "pilot2", "crew1", "crew2", "patient", "equipment"]
    # the shipped bag, found through the package (not the cwd), reaches every node as an absolute path
    for n in nodes:
        (params,) = n.kwargs["parameters"]
        assert Path(params["bag_path"]).is_absolute() and Path(params["bag_path"]).is_file()
        assert params["use_sim_time"] is False


def test_arguments_reach_the_nodes(launch_module, tmp_path, monkeypatch):
    params = small_params(tmp_path)
    monkeypatch.chdir(tmp_path)
    nodes = launched(launch_module, namespace="heli2", params_file=str(params.relative_to(tmp_path)),
                     pacing="realtime", use_sim_time="true", record_dir="logs")
    by = {n.kwargs["name"]: n.kwargs["parameters"][0] for n in nodes}
    assert {n.kwargs["namespace"] for n in nodes} == {"/heli2"}
    assert by["vehicle"]["pacing"] == "realtime"  # beats the file's /**/vehicle pacing: fast
    assert by["vehicle"]["wait_for_recorder"] is True and by["vehicle"]["start_timeout_s"] == 30.0
    assert by["layout_advisor"]["record_dir"] == str(tmp_path / "logs")
    assert all(p["use_sim_time"] is True for p in by.values())
    assert all(p["bag_path"] == str(tmp_path / "bags" / "s.mcap") for p in by.values())  # relative to the file
    # a bag argument is relative to the current directory and implies nothing else changes
    other = tmp_path / "bags" / "s.mcap"
    nodes = launched(launch_module, params_file=str(params), bag="bags/s.mcap", source="strut_bag")
    assert {n.kwargs["parameters"][0]["bag_path"] for n in nodes} == {str(other)}
    with pytest.raises(InputError, match="no_such.mcap"):
        launched(launch_module, params_file=str(params), bag="no_such.mcap")
    with pytest.raises(InputError, match="pacing"):
        launched(launch_module, params_file=str(params), pacing="slow")
    with pytest.raises(InputError, match="use_sim_time"):
        launched(launch_module, params_file=str(params), use_sim_time="maybe")


def test_every_parameter_is_declared_by_its_node_and_the_node_set_is_the_graphs(launch_module, tmp_path,
                                                                               monkeypatch, capsys):
    import rclpy
    from rclpy.parameter import Parameter

    from hems_vibration.commands import graph as graph_cmd
    from hems_vibration.nodes import common
    from hems_vibration.nodes.layout_advisor import LayoutAdvisorNode
    from hems_vibration.nodes.rater import RaterNode
    from hems_vibration.nodes.subject import SubjectNode
    from hems_vibration.nodes.vehicle import VehicleNode

    params = small_params(tmp_path)
    nodes = launched(launch_module, namespace="/heli3", params_file=str(params))
    classes = {"vehicle_node": VehicleNode, "subject_node": SubjectNode, "rater_node": RaterNode,
               "layout_advisor_node": LayoutAdvisorNode}
    ctx = rclpy.context.Context()
    rclpy.init(args=["--ros-args", "-r", "__ns:=/heli3"], context=ctx)
    made = []
    try:
        for n in nodes:
            (p,) = n.kwargs["parameters"]
            node = classes[n.kwargs["executable"]](name=n.kwargs["name"], context=ctx,
                                                   parameter_overrides=[Parameter(k, value=v) for k, v in p.items()])
            made.append(node)
            assert node.get_fully_qualified_name() == f"/heli3/{n.kwargs['name']}"
            undeclared = sorted(k for k in p if not node.has_parameter(k))
            assert not undeclared, (n.kwargs["name"], undeclared)
            assert {k: node.get_parameter(k).value for k in p} == p
    finally:
        for node in made:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    # what `hems-vibration graph` composes for the same config and namespace: its make() captured
    composed: list[str] = []

    def fake_run_nodes(make, ros_args, until_finished=None, **kw):
        # as common.run_nodes: the default context with the graph's ros args, then make(); no spinning
        rclpy.init(args=list(ros_args))
        made = []
        try:
            made = list(make())
            composed.extend(n.get_fully_qualified_name() for n in made)
        finally:
            for n in made:
                getattr(n, "close", lambda: None)()
                n.destroy_node()
            rclpy.try_shutdown()
        return 0

    monkeypatch.setattr(common, "run_nodes", fake_run_nodes)
    args = graph_cmd_args(graph_cmd, ["--config", str(params), "--namespace", "/heli3", "--log-level", "warn"])
    graph_cmd.run(args)
    capsys.readouterr()
    assert sorted(composed) == sorted(f"/heli3/{n.kwargs['name']}" for n in nodes)


def graph_cmd_args(graph_cmd, argv):
    import argparse

    parser = argparse.ArgumentParser()
    graph_cmd.add_arguments(parser)
    args = parser.parse_args(argv)
    args.command = "graph"
    return args
