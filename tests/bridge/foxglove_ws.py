"""A minimal client of the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``, the
Foxglove SDK's name for what was ``foxglove.websocket.v1``), as a viewer uses it: it reads
``serverInfo`` and ``advertise``, subscribes to the channels it wants as they are advertised, and
decodes ``MessageData`` frames (opcode 1: subscription id u32, log time u64, payload,
little-endian), noting when each arrives (``time.time_ns()``).
"""
from __future__ import annotations

import base64
import json
import struct
import threading
import time
from dataclasses import dataclass

from websockets.sync.client import connect

from foxglove_messages import Decoder

SUBPROTOCOL = "foxglove.sdk.v1"


@dataclass
class Received:
    arrival_ns: int
    log_time: int
    topic: str
    schema_name: str
    message: dict  # the JSON form of Foxglove's JSON Schemas


class FoxgloveClient:
    def __init__(self, url: str, subscribe=lambda topic: True, timeout: float = 10.0):
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout, max_size=None)
        assert self.ws.subprotocol == SUBPROTOCOL, self.ws.subprotocol
        self.want = subscribe
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}
        self.decoders: dict[int, Decoder] = {}
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.messages: list[Received] = []
        self.errors: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for frame in self.ws:
                now = time.time_ns()
                if isinstance(frame, str):
                    self._on_text(json.loads(frame))
                else:
                    self._on_binary(frame, now)
        except Exception as e:  # noqa: BLE001 - the connection closed; tests look at self.errors
            if "1000" not in str(e) and "closed" not in str(e).lower():
                self.errors.append(repr(e))

    def _on_text(self, msg: dict) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            subs = []
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
                if ch["encoding"] == "protobuf":
                    self.decoders[ch["id"]] = Decoder(base64.b64decode(ch["schema"]))
                if self.want(ch["topic"]):
                    sid = len(self.subscriptions) + 1
                    self.subscriptions[sid] = ch["id"]
                    subs.append({"id": sid, "channelId": ch["id"]})
            if subs:
                self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        elif op == "status" and msg.get("level", 0) >= 2:
            self.errors.append(msg.get("message", ""))

    def _on_binary(self, frame: bytes, now: int) -> None:
        if frame[0] != 1:
            return
        sid, log_time = struct.unpack_from("<IQ", frame, 1)
        ch = self.channels[self.subscriptions[sid]]
        message = self.decoders[ch["id"]].to_json(ch["schemaName"], frame[13:])
        with self._lock:
            self.messages.append(Received(now, log_time, ch["topic"], ch["schemaName"], message))

    def received(self, topic_suffix: str) -> list[Received]:
        with self._lock:
            return [m for m in self.messages if m.topic.endswith(topic_suffix)]

    def close(self) -> None:
        self.ws.close()
        self._thread.join(5)
