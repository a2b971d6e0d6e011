"""A small Zenoh client for Footfall topics and a handle on a controller process.

Used by the demo watcher, the latency benchmark and the system tests (tests/system). Messages are
JSON dicts on ``footfall/<robot>/<suffix>``; received payloads are parsed strictly: ``NaN`` or
``Infinity`` make :func:`parse_strict` raise, so a test sees any non-finite number published.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[1]


def controller_binary() -> Path:
    """``$FOOTFALL_CONTROLLER``, else the release build in ``$CARGO_TARGET_DIR`` (default target/)."""
    env = os.environ.get("FOOTFALL_CONTROLLER")
    if env:
        return Path(env)
    return REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "controller"


class NonFinite(ValueError):
    """A payload holds NaN or +-Infinity."""


def _refuse_constant(name: str):
    raise NonFinite(f"non-finite number {name} in payload")


def parse_strict(payload: bytes) -> dict:
    """JSON to a dict, refusing NaN and Infinity (Python's json accepts them by default)."""
    return json.loads(payload, parse_constant=_refuse_constant)


def header(seq: int, stamp: float = 0.0, frame: str = "world") -> dict:
    return {"stamp": stamp, "frame": frame, "seq": seq}


def zenoh_config(connect: list[str], listen: list[str] | None = None, mode: str | None = None,
                 config: str | Path | None = None) -> zenoh.Config:
    """Explicit endpoints, multicast scouting off. ``config``: a Zenoh config file loaded first
    (e.g. a node's TLS config of the secure profile, config/zenoh/secure/); the endpoints and
    ``mode`` given override it. Without a file the mode defaults to peer."""
    c = zenoh.Config.from_file(str(config)) if config else zenoh.Config()
    if mode or not config:
        c.insert_json5("mode", json.dumps(mode or "peer"))
    if connect or not config:
        c.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


@dataclass
class Received:
    """Messages of one topic as ``(receive time (monotonic s), message)``; bad payloads counted."""

    items: list = field(default_factory=list)
    bad: list = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    event: threading.Event = field(default_factory=threading.Event)

    def add(self, payload: bytes) -> None:
        t = time.monotonic()
        try:
            msg = parse_strict(payload)
        except ValueError as e:
            with self.lock:
                self.bad.append((t, str(e), payload[:200]))
            return
        with self.lock:
            self.items.append((t, msg))
        self.event.set()

    def messages(self) -> list[dict]:
        with self.lock:
            return [m for _, m in self.items]

    def last(self) -> dict | None:
        with self.lock:
            return self.items[-1][1] if self.items else None

    def count(self) -> int:
        with self.lock:
            return len(self.items)

    def clear(self) -> None:
        with self.lock:
            self.items.clear()

    def wait_for(self, pred, timeout: float, start: int = 0) -> dict | None:
        """The first message at index >= ``start`` for which ``pred`` holds, waiting up to ``timeout``."""
        deadline = time.monotonic() + timeout
        i = start
        while True:
            with self.lock:
                items = self.items[i:]
            for _, m in items:
                if pred(m):
                    return m
            i += len(items)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.event.wait(min(left, 0.05))
            self.event.clear()


class Client:
    """A Zenoh session publishing and collecting Footfall messages."""

    def __init__(self, connect: list[str], listen: list[str] | None = None, robot: str = "hrp2", mode: str | None = None,
                 config: str | Path | None = None):
        self.prefix = f"footfall/{robot}"
        self.robot = robot
        self.session = zenoh.open(zenoh_config(connect, listen, mode, config))
        self._subs: list = []
        self._pubs: dict[str, zenoh.Publisher] = {}
        self.received: dict[str, Received] = {}

    def key(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    def subscribe(self, *suffixes: str) -> None:
        for s in suffixes:
            rec = self.received.setdefault(s, Received())
            self._subs.append(self.session.declare_subscriber(self.key(s), lambda sample, rec=rec: rec.add(sample.payload.to_bytes())))

    def __getitem__(self, suffix: str) -> Received:
        return self.received[suffix]

    def publisher(self, suffix: str) -> zenoh.Publisher:
        pub = self._pubs.get(suffix)
        if pub is None:
            pub = self._pubs[suffix] = self.session.declare_publisher(self.key(suffix), encoding=zenoh.Encoding.APPLICATION_JSON)
        return pub

    def wait_matching(self, *suffixes: str, timeout: float = 10.0) -> None:
        """Waits until a subscriber matches each topic's publisher."""
        deadline = time.monotonic() + timeout
        for s in suffixes:
            pub = self.publisher(s)
            while not pub.matching_status.matching:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no subscriber on {self.key(s)} within {timeout:.1f} s")
                time.sleep(0.02)

    def put(self, suffix: str, message: dict | bytes | str) -> None:
        pub = self.publisher(suffix)
        if isinstance(message, dict):
            message = json.dumps(message, allow_nan=True)
        pub.put(message)

    def wait_connected(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if list(self.session.info.peers_zid()) or list(self.session.info.routers_zid()):
                return
            time.sleep(0.02)
        raise TimeoutError("no Zenoh peer within %.1f s" % timeout)

    def alive(self, name: str = "controller", timeout: float = 2.0) -> bool:
        """Whether the liveliness token ``footfall/<robot>/alive/<name>`` is declared."""
        replies = self.session.liveliness().get(f"{self.prefix}/alive/{name}", timeout=timeout)
        return any(r.ok is not None for r in replies)

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        for p in self._pubs.values():
            p.undeclare()
        self.session.close()


class Controller:
    """A ``controller run`` process on a loopback port, stopped with SIGTERM."""

    def __init__(self, port: int, *extra: str, log_dir: Path | None = None, name: str = "controller",
                 config: Path | None = None):
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.log_dir = log_dir or Path(os.environ.get("TMPDIR", "/tmp"))
        self.stdout_path = self.log_dir / f"{name}-{port}.out"
        self.stderr_path = self.log_dir / f"{name}-{port}.err"
        cmd = [
            str(controller_binary()), "run", "--config", str(config or REPO / "config" / "hrp2.toml"),
            "--mode", "peer", "--listen", self.endpoint, "--no-multicast-scouting", *extra,
        ]
        self.cmd = cmd
        self._out = open(self.stdout_path, "wb")
        self._err = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(cmd, stdout=self._out, stderr=self._err, cwd=REPO)

    def running(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, wait; returns the exit code (kills after ``timeout``)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()
        self._err.close()
        return self.proc.returncode

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")


class Lockstep:
    """Drives a ``controller run --lockstep`` node: one clock message per NMPC iteration, each
    answered by its ``plan/footsteps`` (the client must subscribe to it)."""

    def __init__(self, client: Client, period: float = 0.1):
        self.client = client
        self.period = period
        self.n = 0
        client.wait_matching("clock")

    def tick(self, timeout: float = 10.0) -> dict:
        """One iteration; returns its footstep plan."""
        self.n += 1
        n = self.n
        self.client.put("clock", {"header": header(n, n * self.period), "t": n * self.period})
        plan = self.client["plan/footsteps"].wait_for(lambda m: m["iteration"] == n, timeout)
        if plan is None:
            raise TimeoutError(f"no footstep plan for iteration {n} within {timeout:.1f} s")
        return plan
