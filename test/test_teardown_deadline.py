"""The teardown deadline (hems_vibration.nodes.teardown): a process blocked in C with the GIL held ends with its code.

The DDS hang it guards against (Fast DDS deadlocking in ``destroy_node`` while peers
leave at the same moment) cannot be provoked on demand, so the block here is a stand-in
with the same property: a single C call that never releases the GIL (a regular
expression with catastrophic backtracking), during which no Python thread, timer or
signal handler runs. A Python-level watchdog would not end it; the POSIX timer does.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

CHILD = r"""
import sys, threading, time
from hems_vibration.nodes.teardown import exit_by_deadline
code, deadline = int(sys.argv[1]), float(sys.argv[2])
import os, re
def python_watchdog():   # what a Python-level deadline would do: it never gets the GIL
    time.sleep(0.3)
    os._exit(99)
print("ARMED", flush=True)
exit_by_deadline(code, deadline)
threading.Thread(target=python_watchdog, daemon=True).start()
time.sleep(0.1)
re.match(r"(a+)+$", "a" * 60 + "b")   # ~2^60 steps in one C call, GIL held
print("NOT REACHED", flush=True)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX timers of glibc")
@pytest.mark.parametrize("code", [0, 3])
def test_blocked_process_exits_with_its_code_at_the_deadline(code: int) -> None:
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-c", CHILD, str(code), "1.5"], capture_output=True, text=True, timeout=60)
    wall = time.monotonic() - t0
    assert res.returncode == code, (res.returncode, res.stdout, res.stderr)
    assert res.stdout.splitlines() == ["ARMED"], res.stdout
    # faulthandler's dump before the exit says where the process was stuck
    assert "Timeout" in res.stderr and "in <module>" in res.stderr, res.stderr
    assert 1.4 < wall < 30, wall


def test_normal_exit_before_the_deadline_is_untouched() -> None:
    child = ("from hems_vibration.nodes.teardown import exit_by_deadline\n"
             "exit_by_deadline(0, 5.0)\nprint('DONE', flush=True)\nraise SystemExit(7)\n")
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=60)
    assert (res.returncode, res.stdout.strip(), res.stderr) == (7, "DONE", ""), res
    assert time.monotonic() - t0 < 5.0
