"""Shared pytest fixtures.

ROS 2 isolation: the test session claims a ``ROS_DOMAIN_ID`` of its own (an
exclusive lock file per domain, so concurrent test runs on one machine never
share a domain) and takes the rest of the ROS environment from
``tools/ros_env.sh`` (the one place that decides it): every DDS socket bound
to 127.0.0.1 through ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` plus the
Fast DDS profile ``config/dds/fastdds_loopback.xml``, always the two together.
ROS log files go to a temporary ``ROS_LOG_DIR`` removed at the end of the
session (never ``~/.ros/log``). All of it is set in ``os.environ`` before any
test runs, so child processes inherit it; the session refuses to start if the
script refuses (profile missing, an RMW that does not read it).

``ros_procs`` starts real OS processes (nodes, tools), waits for a readiness
line each prints (a handshake, never a sleep), stops them with SIGINT and
then SIGKILL after a timeout, prints their output when the test fails, and
removes the Fast DDS shared-memory files its processes left in /dev/shm.
"""

from __future__ import annotations

import fcntl
import glob
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from hems_vibration.threads import limit_blas_threads

# as the project's entry points do (hems_vibration.threads): one BLAS thread in the test
# process and the processes it starts, before anything imports numpy
limit_blas_threads()

REPO = Path(__file__).resolve().parents[1]
SHM_PATTERNS = ("/dev/shm/fastrtps_*", "/dev/shm/sem.fastrtps_*", "/dev/shm/fast_datasharing*")
_domain_lock = None
_ros_log_dir: str | None = None


def _claim_domain() -> int:
    """Lowest free ROS domain in 20..99 (per-domain lock file held for the session)."""
    global _domain_lock
    lock_dir = Path("/tmp/hems_vibration_ros_domains")
    lock_dir.mkdir(exist_ok=True)
    for domain in range(20, 100):
        fh = open(lock_dir / f"{domain}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _domain_lock = fh
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID in 20..99")


def _ros_env(log_dir: str) -> dict[str, str]:
    """The variables ``tools/ros_env.sh --print`` decides, for logs in ``log_dir``."""
    res = subprocess.run(["bash", str(REPO / "tools" / "ros_env.sh"), "--print"], capture_output=True, text=True,
                         env=dict(os.environ, ROS_LOG_DIR=log_dir), timeout=30)
    if res.returncode != 0:
        raise pytest.UsageError(f"tools/ros_env.sh refused the ROS 2 environment:\n{res.stderr}")
    return dict(line.split("=", 1) for line in res.stdout.splitlines())


def keeps_dds_on_loopback(env: dict[str, str]) -> bool:
    """Whether a process with ``env`` keeps its DDS traffic on 127.0.0.1.

    SYSTEM_DEFAULT only with the loopback profile (alone it discovers by
    multicast on every interface) and no static peers; LOCALHOST alone keeps
    the traffic on loopback too, though its sockets listen on every interface
    (test_loopback_sockets.py shows both).
    """
    if env.get("ROS_STATIC_PEERS"):
        return False
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST":
        return True
    return (env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "SYSTEM_DEFAULT"
            and Path(env.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")).is_file())


def pytest_configure(config: pytest.Config) -> None:
    global _ros_log_dir
    _ros_log_dir = tempfile.mkdtemp(prefix="hems_vibration_ros_log_")
    os.environ.update(_ros_env(_ros_log_dir))
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT" and keeps_dds_on_loopback(os.environ)
    os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())
    os.environ["MPLBACKEND"] = "Agg"
    os.environ["PYTHONUNBUFFERED"] = "1"


def _shm_files() -> set[str]:
    return {f for pat in SHM_PATTERNS for f in glob.glob(pat)}


def _shm_in_use() -> set[str]:
    """/dev/shm files some live process has mapped or open (another test run's, say)."""
    used: set[str] = set()
    for proc in glob.glob("/proc/[0-9]*"):
        try:
            with open(f"{proc}/maps") as fh:
                used.update(line.split(None, 5)[-1].strip() for line in fh if "/dev/shm/" in line)
            for fd in os.listdir(f"{proc}/fd"):
                target = os.readlink(f"{proc}/fd/{fd}")
                if target.startswith("/dev/shm/"):
                    used.add(target)
        except OSError:
            continue
    return used


class RosProcess:
    """A child process whose combined stdout/stderr is collected line by line."""

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str], cwd: Path) -> None:
        self.name = name
        self.argv = list(argv)
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.popen = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=env, cwd=cwd, text=True, bufsize=1, start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, pattern: str, timeout: float = 30.0) -> re.Match[str]:
        """Block until an output line matches ``pattern`` (regex); return the match."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for line in self.lines[seen:]:
                    m = rx.search(line)
                    if m:
                        return m
                seen = len(self.lines)
                if self.popen.poll() is not None and not self._reader.is_alive():
                    raise AssertionError(
                        f"{self.name} exited with {self.popen.returncode} before printing "
                        f"/{pattern}/:\n{self.output()}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"{self.name}: no /{pattern}/ within {timeout} s:\n{self.output()}")
                self._cond.wait(min(left, 0.2))

    def wait(self, timeout: float = 60.0) -> int:
        """Wait for the process to exit by itself; return its exit code."""
        try:
            rc = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{self.name} still running after {timeout} s:\n{self.output()}") from None
        self._reader.join(5)
        return rc

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """SIGINT (or ``sig``), then SIGKILL after ``timeout`` s; return the exit code."""
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        self._reader.join(5)
        return self.popen.returncode

    def output(self) -> str:
        return "\n".join(f"[{self.name}] {line}" for line in self.lines)


class RosProcesses:
    """Factory of :class:`RosProcess` bound to one test; everything is stopped at teardown."""

    def __init__(self) -> None:
        self.procs: list[RosProcess] = []
        self.env = dict(os.environ)

    def start(self, name: str, argv: Sequence[str], ready: str | None = None,
              timeout: float = 30.0, env: dict[str, str] | None = None) -> RosProcess:
        """Start ``argv``; if ``ready`` is given, wait until a line matches it."""
        full_env = dict(self.env)
        full_env.update(env or {})
        assert keeps_dds_on_loopback(full_env), {k: v for k, v in full_env.items() if k.startswith(("ROS_", "FAST"))}
        proc = RosProcess(name, argv, full_env, REPO)
        self.procs.append(proc)
        if ready is not None:
            proc.wait_for(ready, timeout)
        return proc

    def python(self, name: str, script: str | Path, *args: str, ready: str | None = None,
               timeout: float = 30.0) -> RosProcess:
        """Start ``python -u script args...`` with this interpreter."""
        return self.start(name, [sys.executable, "-u", str(script), *args], ready=ready, timeout=timeout)

    def stop_all(self) -> None:
        for p in self.procs:
            p.stop()

    def output(self) -> str:
        return "\n".join(p.output() for p in self.procs)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)


@pytest.fixture
def ros_procs(request: pytest.FixtureRequest) -> Iterator[RosProcesses]:
    """Start, handshake with, and reliably stop real ROS 2 processes."""
    before = _shm_files()
    mgr = RosProcesses()
    try:
        yield mgr
    finally:
        mgr.stop_all()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed and mgr.procs:
            sys.stderr.write(f"\n---- output of the processes of {request.node.name} ----\n{mgr.output()}\n")
        # only what no live process still uses: concurrent test runs share /dev/shm
        for f in _shm_files() - before - _shm_in_use():
            try:
                os.unlink(f)
            except OSError:
                pass


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])


def pytest_unconfigure(config: pytest.Config) -> None:
    global _domain_lock, _ros_log_dir
    if _domain_lock is not None:
        _domain_lock.close()
        _domain_lock = None
    if _ros_log_dir is not None:
        shutil.rmtree(_ros_log_dir, ignore_errors=True)
        _ros_log_dir = None
