"""The `ros2 run` layout: a colcon build puts executables in lib/hems_vibration."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ["hems-vibration", "vehicle_node", "subject_node", "rater_node", "layout_advisor_node"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = Path(sys.executable).with_name("colcon")
    if not colcon.exists():
        pytest.fail("colcon not installed in the venv (make setup installs colcon-common-extensions)")
    work = tmp_path_factory.mktemp("colcon")
    # colcon would crawl .venv/build otherwise: build from a copy of the sources only
    src = work / "src" / "hems_vibration"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", "build", "out", ".git", "__pycache__",
                                                             "*.egg-info", ".pytest_cache"))
    res = subprocess.run(
        [str(colcon), "--log-base", str(work / "log"), "build", "--base-paths", str(work / "src"),
         "--build-base", str(work / "build"), "--install-base", str(work / "install"),
         "--packages-select", "hems_vibration"],
        cwd=work, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return work / "install" / "hems_vibration"


def test_ament_index_marker_and_share(colcon_install):
    assert (colcon_install / "share/ament_index/resource_index/packages/hems_vibration").is_file()
    assert (colcon_install / "share/hems_vibration/package.xml").is_file()
    assert list((colcon_install / "share/hems_vibration/config").glob("**/*.yaml")) or \
        not list((REPO / "config").glob("**/*.yaml"))


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_executables_in_lib_pkg(colcon_install, exe):
    assert os.access(colcon_install / "lib" / "hems_vibration" / exe, os.X_OK)


def test_installed_executable_starts(colcon_install):
    site = next((colcon_install / "lib").glob("python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    res = subprocess.run([str(colcon_install / "lib/hems_vibration/hems-vibration"), "--help"],
                         capture_output=True, text=True, env=env, timeout=60, cwd="/")
    assert res.returncode == 0, res.stderr
    assert "hems-vibration" in res.stdout
    # the installed copy runs, not the source tree
    res = subprocess.run([sys.executable, "-c", "import hems_vibration; print(hems_vibration.__file__)"],
                         capture_output=True, text=True, env=env, cwd="/", timeout=60)
    assert str(site) in res.stdout
