"""Two separate OS processes exchange SignalBlocks over DDS (loopback only)."""

import re
from pathlib import Path

PROCS = Path(__file__).parent / "procs"


def test_200_blocks_of_1000x12_between_processes(ros_procs):
    topic = "/test/blocks"
    sub = ros_procs.python("block_sub", PROCS / "block_sub.py", topic, ready=r"^READY")
    ros_procs.python("block_pub", PROCS / "block_pub.py", topic, "200", "1000", "12", ready=r"^READY")
    m = sub.wait_for(r"RESULT received=(\d+) lost=(\d+) bad=(\d+)", timeout=120)
    assert (int(m.group(1)), int(m.group(2)), int(m.group(3))) == (200, 0, 0)
    assert sub.wait(30) == 0


def test_fixture_sets_loopback_and_domain(ros_procs, ros_domain_id):
    import os

    # the two together, never one alone (tools/ros_env.sh; sockets checked in test_loopback_sockets.py)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert 20 <= ros_domain_id < 100
    p = ros_procs.start("env", ["sh", "-c",
                                "echo $ROS_AUTOMATIC_DISCOVERY_RANGE $FASTRTPS_DEFAULT_PROFILES_FILE $ROS_DOMAIN_ID"])
    assert p.wait(10) == 0
    assert re.search(rf"SYSTEM_DEFAULT \S+/config/dds/fastdds_loopback.xml {ros_domain_id}$", p.output())
