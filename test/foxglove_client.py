"""A minimal Foxglove WebSocket client for the tests (websockets' sans-I/O protocol on a plain socket).

It speaks what the Foxglove app speaks to a ``foxglove-sdk`` server: the
subprotocol (``foxglove.sdk.v1``, the SDK's name of ``foxglove.websocket.v1``;
both offered), ``serverInfo``, ``advertise`` (it subscribes to every channel it
is offered unless told not to), and binary ``messageData`` frames (opcode 1,
subscription id u32, log time u64, payload), decoded from the advertised
``ros2msg`` schema with ``mcap_ros2`` (a decoder independent of the rosbags
typestore that wrote the schema). A plain blocking socket makes a stalled
client easy: it simply stops calling :meth:`pump`, and with a small
``rcvbuf`` the server's writes back up at once.
"""

from __future__ import annotations

import json
import socket
import struct
import time
from collections.abc import Callable
from typing import Any

from websockets.client import ClientProtocol
from websockets.frames import Opcode
from websockets.http11 import Response
from websockets.typing import Subprotocol
from websockets.uri import parse_uri

SUBPROTOCOLS = (Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1"))


class FoxgloveClient:
    def __init__(self, port: int, host: str = "127.0.0.1", rcvbuf: int | None = None, maxseg: int | None = None,
                 subscribe: Callable[[str], bool] = lambda topic: True) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # both before connect (fixed at the handshake): a small receive window, and a small segment
        # size -- the server's send buffer grows with it (on loopback, 64 KiB segments: MBs of buffer)
        if rcvbuf is not None:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        if maxseg is not None:
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_MAXSEG, maxseg)
        self.sock.connect((host, port))
        self.address = "%s:%d" % self.sock.getsockname()
        self.proto = ClientProtocol(parse_uri(f"ws://{host}:{port}"), subprotocols=list(SUBPROTOCOLS),
                                    max_size=None)
        self._want = subscribe
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}  # channel id -> advertised channel
        self._sub_topic: dict[int, str] = {}  # subscription id -> topic
        self.messages: dict[str, list[tuple[int, bytes]]] = {}  # topic -> [(log time ns, payload)]
        self.closed = False
        self._decoders: dict[str, Any] = {}
        self.proto.send_request(self.proto.connect())
        self._flush()

    # ------------------------------------------------------------------ I/O
    def _flush(self) -> None:
        for chunk in self.proto.data_to_send():
            if chunk:
                self.sock.sendall(chunk)

    def pump(self, until: Callable[["FoxgloveClient"], bool], timeout: float) -> bool:
        """Read and handle frames until ``until(self)`` or the connection closes or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while not until(self):
            if self.closed or time.monotonic() > deadline:
                return until(self)
            self.sock.settimeout(0.2)
            try:
                data = self.sock.recv(1 << 16)
            except socket.timeout:
                continue
            except OSError:
                data = b""
            if data:
                self.proto.receive_data(data)
            else:
                self.proto.receive_eof()
                self.closed = True
            for ev in self.proto.events_received():
                self._handle(ev)
            self._flush()  # pongs, our subscriptions
        return True

    def _handle(self, ev: Any) -> None:
        if isinstance(ev, Response):
            if ev.status_code != 101:
                raise AssertionError(f"WebSocket handshake refused: {ev.status_code} {ev.body!r}")
            return
        if ev.opcode == Opcode.TEXT:
            msg = json.loads(ev.data)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                subs = []
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
                    if self._want(ch["topic"]):
                        sid = len(self._sub_topic) + 1
                        self._sub_topic[sid] = ch["topic"]
                        subs.append({"id": sid, "channelId": ch["id"]})
                if subs:
                    self.proto.send_text(json.dumps({"op": "subscribe", "subscriptions": subs}).encode())
            elif msg["op"] == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(cid, None)
        elif ev.opcode == Opcode.BINARY and ev.data[0] == 1:  # messageData
            sid, log_time = struct.unpack_from("<IQ", ev.data, 1)
            self.messages.setdefault(self._sub_topic[sid], []).append((log_time, bytes(ev.data[13:])))
        elif ev.opcode == Opcode.CLOSE:
            self.closed = True

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass

    # ------------------------------------------------------------------ what arrived
    @property
    def topics(self) -> dict[str, dict[str, Any]]:
        """Advertised channels by topic."""
        return {c["topic"]: c for c in self.channels.values()}

    def decode(self, topic: str, payload: bytes) -> Any:
        """``payload`` (CDR) decoded with the schema ``topic`` was advertised with."""
        from mcap_ros2._dynamic import generate_dynamic

        ch = self.topics[topic]
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        dec = self._decoders.get(ch["schemaName"])
        if dec is None:
            dec = self._decoders[ch["schemaName"]] = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        return dec(payload)
