"""ament_python package hems_vibration (ROS 2 Jazzy)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hems_vibration"

# Node executables: reachable as `ros2 run hems_vibration <name>` (installed to
# lib/hems_vibration by setup.cfg) and as console scripts on PATH.
NODES = {
    "vehicle_node": "hems_vibration.nodes.vehicle:main",
    "subject_node": "hems_vibration.nodes.subject:main",
    "rater_node": "hems_vibration.nodes.rater:main",
    "layout_advisor_node": "hems_vibration.nodes.layout_advisor:main",
    "live_view_node": "hems_vibration.nodes.live_view:main",
}



def tree(src: str, patterns: tuple[str, ...]) -> list[tuple[str, list[str]]]:
    """data_files entries installing ``src`` under share/<pkg>/<src>, subfolders kept."""
    entries: dict[str, list[str]] = {}
    for pattern in patterns:
        for f in sorted(glob(os.path.join(src, "**", pattern), recursive=True)):
            if os.path.isfile(f):
                entries.setdefault(os.path.join("share", PACKAGE, os.path.dirname(f)), []).append(f)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *tree("config", ("*.yaml", "*.yml", "*.csv", "*.xml", "*.json")),  # *.xml: the DDS loopback profile; *.json: the Foxglove layout
        *tree("bags", ("*",)),
        *tree("msg_defs", ("*.msg",)),
        *tree("launch", ("*.launch.py",)),  # ros2 launch hems_vibration hems_graph.launch.py
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hems_vibration developers",
    maintainer_email="hems-vibration@example.invalid",
    description="Cabin vibration rating and layout optimisation for HEMS helicopters (ISO 2631-1).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "hems-vibration = hems_vibration.cli:main",
            *(f"{name} = {target}" for name, target in NODES.items()),
        ],
    },
)
