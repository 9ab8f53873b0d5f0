"""The package as ROS 2 users get it: colcon in a workspace, data through the ament index, package.xml.

The module fixture does what the README's "Use it in a ROS 2 workspace" section
says, in a temporary workspace whose src/ holds a copy of this repository's
tracked files: activate the venv with the ROS 2 wheels and colcon, point
AMENT_PREFIX_PATH at it, copy colcon_defaults.yaml to the workspace root, run the
plain ``colcon build`` (both packages), ``source install/setup.bash``. Everything
installed then runs from a directory outside the repository and the workspace,
against the installed share directory, and its numbers are compared with the
editable install's on the same inputs. The fast tests at the top need no build:
path resolution from another directory, the loud failure without a default
config, and package.xml against the imports of the code.
"""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from hems_vibration.errors import InputError

REPO = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)


def setup_nodes() -> dict[str, str]:
    """setup.py's NODES (the executables of lib/hems_vibration), read without running setup()."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no NODES dict")


# ---------------------------------------------------------------- package.xml
#: third-party top-level module -> the package.xml dependency providing it (rosdep key or ROS package)
IMPORT_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "h5py": "python3-h5py", "rich": "python3-rich",
    "rosbags": "python3-rosbags-pip",
}


def third_party_imports(*roots: Path) -> set[str]:
    mods: set[str] = set()
    for root in roots:
        for f in root.rglob("*.py"):
            for n in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                if isinstance(n, ast.Import):
                    mods.update(a.name.split(".")[0] for a in n.names)
                elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                    mods.add(n.module.split(".")[0])
    return {m for m in mods if m not in sys.stdlib_module_names and m != "hems_vibration"}


def test_package_xml_names_every_runtime_import():
    root = ET.parse(REPO / "package.xml").getroot()
    deps = {e.text for e in root.iter("exec_depend")}
    text = (REPO / "package.xml").read_text()
    # pip-only packages rosdep has no key for: "<!-- pip only, no rosdep key: MODULE from PIP-NAME ... -->"
    pip_only = {m for line in re.findall(r"<!-- pip only, no rosdep key: ([^(]*?)(?: \(|-->)", text)
                for m in re.findall(r"(\w+) from ", line)}
    mods = third_party_imports(REPO / "hems_vibration", REPO / "launch")
    assert {"numpy", "rclpy", "rosbags", "rcl_interfaces", "launch_ros"} <= mods  # the scan sees imports
    missing = sorted(m for m in mods if IMPORT_KEYS.get(m, m) not in deps and m not in pip_only)
    assert not missing, f"imported but not in package.xml: {missing}"
    # every ROS package dependency is a real package of the venv's ament index or ours
    share = VENV / "share"
    for d in deps:
        if not d.startswith("python3-") and d not in ("hems_vibration_msgs", "launch", "launch_ros"):
            assert (share / "ament_index/resource_index/packages" / d).is_file(), d


# ---------------------------------------------------------------- resolution, no build needed
def test_params_file_paths_resolve_relative_to_the_file_from_another_cwd(tmp_path, monkeypatch):
    from hems_vibration.graph_core.config import config_from_params_file
    from hems_vibration.resources import package_share

    cfg_dir = tmp_path / "cfg"
    cfg_dir.mkdir()
    (cfg_dir / "params.yaml").write_text("/**:\n  ros__parameters:\n    source: strut_bag\n"
                                         "    bag_path: ../bags/flight.mcap\n    models: my_models.py:build\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cfg = config_from_params_file(cfg_dir / "params.yaml")
    assert cfg.bag_path == str(tmp_path / "bags" / "flight.mcap")
    assert cfg.models == f"{cfg_dir / 'my_models.py'}:build"
    shipped = config_from_params_file(REPO / "config/nodes/demo.yaml")  # package://hems_vibration/bags/...
    assert shipped.bag_path == str(package_share() / "bags/synthetic_flight_struts.mcap")
    assert Path(shipped.bag_path).is_file()


def test_node_paths_resolve_relative_to_the_params_file_that_set_them(tmp_path):
    from hems_vibration.nodes.params import params_file_of

    a, b = tmp_path / "a.yaml", tmp_path / "sub" / "b.yaml"
    b.parent.mkdir()
    a.write_text("/**:\n  ros__parameters:\n    bag_path: x.mcap\n")
    b.write_text("/**/vehicle:\n  ros__parameters:\n    bag_path: y.mcap\n")
    argv = ["vehicle_node", "--ros-args", "--params-file", str(a), "--params-file", str(b)]
    assert params_file_of(argv, "vehicle", "/vehicle", "bag_path") == b
    assert params_file_of(argv, "rater", "/rater", "bag_path") == a  # b's section is the vehicle's
    assert params_file_of(argv + ["-p", "bag_path:=z.mcap"], "vehicle", "/vehicle", "bag_path") is None
    assert params_file_of(argv, "vehicle", "/vehicle", "record_dir") is None


def test_study_file_package_reference(tmp_path, monkeypatch):
    from hems_vibration.resources import package_share, resolve_reference

    monkeypatch.chdir(tmp_path)
    assert resolve_reference("package://hems_vibration/config/costs.yaml", None) == \
        str(package_share() / "config/costs.yaml")
    assert resolve_reference("../costs.yaml", REPO / "config/cabin") == str(REPO / "config/costs.yaml")
    assert resolve_reference("costs.yaml", None) == str(tmp_path / "costs.yaml")  # a command-line path
    with pytest.raises(InputError, match="study.yaml: costs: 'package://no_such_pkg/x.yaml'"):
        resolve_reference("package://no_such_pkg/x.yaml", None, "study.yaml: costs")


def test_no_default_config_is_a_loud_failure(tmp_path, monkeypatch, capsys):
    """An installed copy (not the source tree) with no ament index entry: graph/replay/rank exit 2, say why."""
    from hems_vibration import cli, resources

    monkeypatch.setattr(resources, "source_root", lambda: None)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "empty_prefix"))
    monkeypatch.chdir(REPO)  # a config/ in the current directory must not be picked up
    for argv in (["graph"], ["replay", str(REPO / "bags/synthetic_flight_struts.mcap")], ["rank"]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "no --config given" in err and "not found" in err and "pass --config" in err, err
    # the same installed copy with its share directory on the ament index finds the shipped file there
    prefix = tmp_path / "prefix"
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/hems_vibration").write_text("")
    (prefix / "share/hems_vibration/config/nodes").mkdir(parents=True)
    (prefix / "share/hems_vibration/config/nodes/demo.yaml").write_text("/**:\n  ros__parameters: {}\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    from hems_vibration.graph_core.config import default_params_file

    assert default_params_file() == prefix / "share/hems_vibration/config/nodes/demo.yaml"


# ---------------------------------------------------------------- the colcon workspace
def _copy_tracked(dst: Path) -> None:
    """The repository's tracked (and new, not ignored) files, as a clone would have them."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         capture_output=True, check=True).stdout.decode()
    for rel in filter(None, out.split("\0")):
        src = REPO / rel
        if src.is_file():  # a file deleted in the working tree but still in the index is skipped
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            (dst / rel).write_bytes(src.read_bytes())
            os.chmod(dst / rel, src.stat().st_mode)


def _clean_env() -> dict[str, str]:
    """The test session's environment (loopback DDS, domain, log dir) without any Python/ROS path of ours."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "VIRTUAL_ENV", "COLCON_PREFIX_PATH")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    return env


#: the README's steps: the venv with the ROS 2 wheels, its ament prefix
README_ENV = 'source "{venv}/bin/activate"\nexport AMENT_PREFIX_PATH="$VIRTUAL_ENV"\n'


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    ws = tmp_path_factory.mktemp("hems_ws")
    _copy_tracked(ws / "src" / "hems_vibration")
    script = README_ENV.format(venv=VENV) + "set -e\ncp src/hems_vibration/colcon_defaults.yaml .\ncolcon list\ncolcon build\n"
    t0 = time.monotonic()
    res = subprocess.run(["bash", "-c", script], cwd=ws, env=_clean_env(), capture_output=True, text=True,
                         timeout=900)
    print(f"colcon build of both packages: {time.monotonic() - t0:.0f} s wall")
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-4000:]
    ws_info = {"root": ws, "list": res.stdout, "outside": tmp_path_factory.mktemp("elsewhere")}
    return ws_info


def installed(ws: dict, command: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """``command`` in bash after the README's steps and ``source install/setup.bash``, from a directory
    outside the repository and the workspace."""
    script = (README_ENV.format(venv=VENV) + f'source "{ws["root"]}/install/setup.bash"\n'
              f'L="{ws["root"]}/install/hems_vibration/lib/hems_vibration"\n'
              f'SHARE="{ws["root"]}/install/hems_vibration/share/hems_vibration"\n' + command)
    return subprocess.run(["bash", "-c", script], cwd=ws["outside"], env=_clean_env(), capture_output=True,
                          text=True, timeout=timeout)


def test_plain_colcon_build_finds_and_installs_both_packages(ws):
    lines = ws["list"].splitlines()
    assert any(re.match(r"hems_vibration\s+src/hems_vibration\s+\(ros\.ament_python\)", ln) for ln in lines), lines
    assert any(re.match(r"hems_vibration_msgs\s+src/hems_vibration/msg_defs\s+\(ros\.ament_cmake\)", ln)
               for ln in lines), lines
    inst = ws["root"] / "install"
    for pkg in ("hems_vibration", "hems_vibration_msgs"):
        assert (inst / pkg / "share/ament_index/resource_index/packages" / pkg).is_file()
    share = inst / "hems_vibration/share/hems_vibration"
    for rel in ("package.xml", "launch/hems_graph.launch.py", "config/nodes/demo.yaml",
                "config/cabin/demo_cabin.yaml", "config/dds/fastdds_loopback.xml",
                "bags/synthetic_flight_struts.mcap"):
        assert (share / rel).is_file(), rel
    for exe in ("hems-vibration", *setup_nodes()):
        assert os.access(inst / "hems_vibration/lib/hems_vibration" / exe, os.X_OK), exe


def test_installed_copy_runs_with_installed_data(ws):
    res = installed(ws, "python -c 'import hems_vibration, hems_vibration_msgs.msg as m; "
                        "from hems_vibration.resources import package_share; "
                        "print(hems_vibration.__file__); print(m.__file__); print(package_share())'")
    assert res.returncode == 0, res.stderr
    mod, msgs, share = res.stdout.split()
    inst = ws["root"] / "install"
    assert mod.startswith(str(inst / "hems_vibration/lib")), mod  # not the source tree of the venv
    assert msgs.startswith(str(inst / "hems_vibration_msgs")), msgs
    assert share == str(inst / "hems_vibration/share/hems_vibration")


def test_installed_replay_rank_and_graph_equal_the_editable_install(ws, monkeypatch, capsys):
    from hems_vibration import cli

    out = ws["outside"]
    # a short bag from the installed synth-flight (its default profile and vehicle from the share dir)
    res = installed(ws, '"$L/hems-vibration" synth-flight -o short.mcap --duration 4\n'
                        '"$L/hems-vibration" replay short.mcap --no-progress --json inst_replay.json\n'
                        '"$L/hems-vibration" rank --plants nominal --costs equal --phase-samples 0 '
                        '--executor serial --quiet --json inst_rank.json\n'
                        '"$L/hems-vibration" graph --bag short.mcap --log-level warn --json inst_graph.json\n')
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    share = ws["root"] / "install/hems_vibration/share/hems_vibration"
    # the editable install (this process: the source tree) on the same bag and study, from the same directory
    monkeypatch.chdir(out)
    for argv in (["replay", "short.mcap", "--no-progress", "--json", "edit_replay.json"],
                 ["rank", "--plants", "nominal", "--costs", "equal", "--phase-samples", "0", "--executor",
                  "serial", "--quiet", "--json", "edit_rank.json"]):
        assert cli.main(argv) == 0, capsys.readouterr().err
    inst, edit = (json.loads((out / f"{w}_replay.json").read_text()) for w in ("inst", "edit"))
    graph = json.loads((out / "inst_graph.json").read_text())
    assert inst["final_vi"]["vi"] > 0 and len(inst["final_vi"]["aw"]) == 6
    assert inst["final_vi"]["vi"] == pytest.approx(edit["final_vi"]["vi"], rel=1e-12)
    assert inst["final_vi"]["aw"] == pytest.approx(edit["final_vi"]["aw"], rel=1e-12)
    # live (installed nodes, shipped default params file from the share dir) = offline
    assert graph["complete"] is True
    assert graph["final_vi"]["vi"] == pytest.approx(inst["final_vi"]["vi"], rel=1e-9)
    assert inst["ranking"] and [r["layout_id"] for r in graph["ranking"]] == [r["layout_id"] for r in inst["ranking"]]
    ri, re_ = (json.loads((out / f"{w}_rank.json").read_text()) for w in ("inst", "edit"))
    assert ri["study"] == str(share / "config/cabin/demo_cabin.yaml")  # the installed study, by default
    assert re_["study"] == str(REPO / "config/cabin/demo_cabin.yaml")
    for a, b in zip(ri["rankings"], re_["rankings"], strict=True):
        assert [x["layout_id"] for x in a["layouts"]] == [x["layout_id"] for x in b["layouts"]]
        assert [x["vi"] for x in a["layouts"]] == pytest.approx([x["vi"] for x in b["layouts"]], rel=1e-12)


def test_installed_node_executables_start_on_the_shipped_params_file(ws, ros_procs):
    """Each lib/hems_vibration node, as ``ros2 run`` starts it, reads the installed params file (its bag a
    package:// reference found through the ament index) from a directory outside the repository."""
    procs = []
    for exe, extra, who in (("vehicle_node", "", "vehicle"), ("subject_node", " -p subject_id:=pilot1", "subject pilot1"),
                            ("rater_node", "", "rater"), ("layout_advisor_node", "", "layout_advisor")):
        script = (README_ENV.format(venv=VENV) + f'source "{ws["root"]}/install/setup.bash"\ncd "{ws["outside"]}"\n'
                  f'exec "{ws["root"]}/install/hems_vibration/lib/hems_vibration/{exe}" --ros-args --params-file '
                  f'"{ws["root"]}/install/hems_vibration/share/hems_vibration/config/nodes/demo.yaml"{extra}')
        procs.append((ros_procs.start(exe, ["bash", "-c", script], env=_clean_env()), who))
    for p, who in procs:
        p.wait_for(rf"^hems_vibration {who} ready$", timeout=300)
    for p, _ in procs:
        assert not re.search(r"error|Traceback", p.output(), re.IGNORECASE), p.output()
