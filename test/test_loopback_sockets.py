"""Every socket of a live graph is bound to 127.0.0.1 (issue 16, item 6).

The graph (vehicle, three subjects, rater, advisor and a probe, each its own OS
process) runs once with the session's environment (tools/ros_env.sh:
``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` + the Fast DDS loopback
profile) and once with ``LOCALHOST`` alone. While it runs, a sampler reads the
socket inodes of every process of the graph (``/proc/<pid>/fd``) and looks them
up in the kernel's socket tables (``/proc/net/udp``, ``udp6``, ``tcp``, ``tcp6``,
raw and UDP-lite). With the profile no inet socket may have a local or remote
address other than 127.0.0.1 (or an unset remote); with LOCALHOST alone the same
check must find sockets on 0.0.0.0 / the interface addresses: that case shows
the check can fail, and why the profile is needed. Both graphs must still rate.

A socket missing from every inet table is not bound to an address (a Unix or
netlink socket, or an inet socket created and never bound) and cannot receive
from the network; it is not counted.
"""

from __future__ import annotations

import ipaddress
import math
import os
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402
from test_graph_e2e import run_graph, write_params  # noqa: E402

from hems_vibration import pipeline as pl  # noqa: E402

INET_TABLES = ("udp", "udp6", "tcp", "tcp6", "raw", "raw6", "udplite", "udplite6")
LOOPBACK = ipaddress.ip_address("127.0.0.1")


@dataclass(frozen=True)
class InetSocket:
    """One socket of one process as the kernel's table shows it."""

    process: str
    table: str        # udp, tcp6, ...
    local: str        # address the socket is bound to
    local_port: int
    remote: str       # peer address of a connected socket, else the unspecified address

    def on_loopback_only(self) -> bool:
        local = ipaddress.ip_address(self.local)
        remote = ipaddress.ip_address(self.remote)
        return local == LOOPBACK and (remote == LOOPBACK or remote.is_unspecified)


def _address(hex_addr: str) -> str:
    """Address of a /proc/net table entry: the kernel prints it as host-order 32-bit words in hex."""
    raw = bytes.fromhex(hex_addr)
    return str(ipaddress.ip_address(b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))))


def inet_sockets_by_inode() -> dict[int, tuple[str, str, int, str]]:
    """inode -> (table, local address, local port, remote address) of every inet socket of this netns."""
    found: dict[int, tuple[str, str, int, str]] = {}
    for table in INET_TABLES:
        try:
            lines = Path(f"/proc/net/{table}").read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            f = line.split()
            local, port = f[1].split(":")
            remote = f[2].split(":")[0]
            found[int(f[9])] = (table, _address(local), int(port, 16), _address(remote))
    return found


def session_pids(leaders: dict[int, str]) -> dict[int, str]:
    """Every live process in the sessions of ``leaders`` (ros_procs starts each in a session of its own)."""
    pids: dict[int, str] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            # after the command name in parentheses: state ppid pgrp session ...
            sid = int(stat.read_text().rsplit(")", 1)[1].split()[3])
        except (OSError, IndexError, ValueError):
            continue
        if sid in leaders:
            pids[int(stat.parent.name)] = leaders[sid]
    return pids


def socket_inodes(pid: int) -> set[int]:
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[len("socket:["):-1]))
    return inodes


class SocketSampler:
    """Collects the inet sockets of the fixture's processes until stopped (sockets may appear late)."""

    def __init__(self, ros_procs, period_s: float = 0.2) -> None:
        self.ros_procs = ros_procs
        self.period_s = period_s
        self.sockets: set[InetSocket] = set()
        self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def sample(self) -> None:
        leaders = {p.popen.pid: p.name for p in self.ros_procs.procs if p.popen.poll() is None}
        pids = session_pids(leaders)
        inodes = {pid: socket_inodes(pid) for pid in pids}
        table = inet_sockets_by_inode()  # read after the fds: a new socket is then in it
        for pid, name in pids.items():
            for inode in inodes[pid]:
                if inode in table:
                    self.sockets.add(InetSocket(name, *table[inode]))
        self.samples += 1

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def __enter__(self) -> SocketSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def _graph_with_sockets(ros_procs, tmp_path: Path) -> tuple[dict, set[InetSocket], int]:
    params = write_params(tmp_path, source="model", duration_s=3.0)
    with SocketSampler(ros_procs) as sampler:
        final, _rec, _ = run_graph(ros_procs, params, tmp_path / "probe.json", "")
    # the graph rated, and rated right (the offline twin on the same parameters)
    ref = pl.replay(None, pl.config_from_params_file(params), models=gm.small_models(), progress=False)
    assert math.isclose(final["vi"], ref.final_vi.vi, rel_tol=1e-9)
    assert len(final["ratings"]) == 3
    return final, sampler.sockets, sampler.samples


def test_graph_binds_every_socket_to_loopback(ros_procs, tmp_path: Path) -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert Path(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]).name == "fastdds_loopback.xml"
    _final, sockets, samples = _graph_with_sockets(ros_procs, tmp_path)
    assert samples >= 2
    # not vacuous: every process of the graph was seen with its DDS sockets
    names = {p.name for p in ros_procs.procs}
    per_process = {n: {s for s in sockets if s.process == n} for n in names}
    assert all(len(v) >= 2 for v in per_process.values()), {n: len(v) for n, v in per_process.items()}
    elsewhere = sorted(s for s in sockets if not s.on_loopback_only())
    assert not elsewhere, "\n".join(map(str, elsewhere))
    assert all(s.table == "udp" for s in sockets), sorted({s.table for s in sockets})


def test_localhost_range_alone_listens_everywhere(ros_procs, tmp_path: Path) -> None:
    # yesterday's setting: no traffic leaves, but the check above must fail on it
    ros_procs.env.pop("FASTRTPS_DEFAULT_PROFILES_FILE")
    ros_procs.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    _final, sockets, _samples = _graph_with_sockets(ros_procs, tmp_path)
    elsewhere = {s for s in sockets if not s.on_loopback_only()}
    assert elsewhere
    assert {s.local for s in elsewhere} >= {"0.0.0.0"}
    # every process of the graph, not one odd socket
    assert {s.process for s in elsewhere} == {p.name for p in ros_procs.procs}


def test_socket_tables_read_as_the_kernel_binds() -> None:
    # the reference is the kernel itself: sockets bound here, found by inode in /proc/net
    import socket

    bound = {}
    for family, addr in ((socket.AF_INET, "127.0.0.1"), (socket.AF_INET, "0.0.0.0"), (socket.AF_INET6, "::1"),
                         (socket.AF_INET6, "::")):
        s = socket.socket(family, socket.SOCK_DGRAM)
        try:
            s.bind((addr, 0))
        except OSError:  # no IPv6 here
            s.close()
            continue
        bound[addr] = s
    try:
        table = inet_sockets_by_inode()
        for addr, s in bound.items():
            kind, local, port, remote = table[os.fstat(s.fileno()).st_ino]
            assert (kind[:3], ipaddress.ip_address(local), port) == ("udp", ipaddress.ip_address(addr),
                                                                        s.getsockname()[1])
            sock = InetSocket("self", kind, local, port, remote)
            assert sock.on_loopback_only() == (addr == "127.0.0.1")
    finally:
        for s in bound.values():
            s.close()
    assert _address("0100007F") == "127.0.0.1"
    assert _address("000080FE00000000FF00FC00010000FE") == "fe80::fc:ff:fe00:1"
    assert not InetSocket("x", "udp", "127.0.0.1", 7400, "192.0.2.2").on_loopback_only()
