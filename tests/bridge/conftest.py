"""A real walk for the Foxglove tests: controller, planner (on a small map) and ``bridge record
--serve`` on loopback (Zenoh peers on 127.0.0.1:17850-17899, multicast scouting off), with a Zenoh
client and a Foxglove WebSocket client that note when each message arrives; and the demo itself
(``scripts/demo.sh --out TMP``, ports 17900-17949), whose recording the same tests read.

Binaries: ``$FOOTFALL_CONTROLLER`` / ``$FOOTFALL_BRIDGE``, else the release build in
``$CARGO_TARGET_DIR`` (default target/), built if missing.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))

from footfall_client import Client  # noqa: E402

from foxglove_ws import FoxgloveClient  # noqa: E402

TARGET = Path(os.environ.get("CARGO_TARGET_DIR", "target"))
PLANNER = REPO / ".venv" / "bin" / "footfall-planner"

# Start (0, 0), goal (2.2, 0.3): a post on the way, a polygon beside it.
MAP = """
name = "foxglove-test"
frame = "world"
[bounds]
x = [-1.0, 3.5]
y = [-2.0, 2.0]
[start]
x = 0.0
y = 0.0
yaw = 0.0
[goal]
x = 2.2
y = 0.3
yaw = 0.0
[[circles]]
x = 1.1
y = 0.0
radius = 0.2
[[polygons]]
points = [[1.4, -1.3], [1.9, -1.3], [1.9, -0.9], [1.4, -0.9]]
"""
GOAL = (2.2, 0.3)


def binary(name: str) -> Path:
    env = os.environ.get(f"FOOTFALL_{name.upper()}")
    path = Path(env) if env else REPO / TARGET / "release" / name
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "controller", "-p", "bridge"], cwd=REPO, check=True)
    return path


def free_port(first: int, last: int, count: int = 1) -> int:
    """The first of ``count`` consecutive free ports of ``first..=last``, tried from an offset of
    the pid (parallel runs differ)."""
    n = last - first + 2 - count
    for i in range(n):
        port = first + (os.getpid() * 5 + i) % n
        with contextlib.ExitStack() as held:
            try:
                for p in range(port, port + count):
                    held.enter_context(socket.socket()).bind(("127.0.0.1", p))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no {count} free port(s) in {first}-{last}")


class Proc:
    """A child process logging to files; stopped with SIGTERM (SIGKILL after 15 s), by its pid."""

    def __init__(self, name: str, cmd: list, log_dir: Path):
        self.name, self.cmd = name, [str(c) for c in cmd]
        self.out, self.err = log_dir / f"{name}.out", log_dir / f"{name}.err"
        with open(self.out, "wb") as o, open(self.err, "wb") as e:
            self.proc = subprocess.Popen(self.cmd, stdout=o, stderr=e, cwd=REPO)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def stderr(self) -> str:
        return self.err.read_text(errors="replace")


@dataclass
class Walk:
    mcap: Path
    log_dir: Path
    # Zenoh arrivals: suffix -> [(time.time_ns(), message)]
    zenoh: dict = field(default_factory=dict)
    ws: FoxgloveClient | None = None
    late: FoxgloveClient | None = None
    bridge_stderr: str = ""
    reached_goal: bool = False
    goal: tuple = GOAL


def _wait_port(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on {port}")


@pytest.fixture(scope="session")
def walk(tmp_path_factory) -> Walk:
    """Runs the walk once for the whole suite: to the goal, then everything stopped."""
    d = tmp_path_factory.mktemp("foxglove-walk")
    (d / "map.toml").write_text(MAP)
    ctl_port, plan_port = free_port(17850, 17874), free_port(17875, 17899)
    ws_port = free_port(18765, 18799)
    ep_c, ep_p = f"tcp/127.0.0.1:{ctl_port}", f"tcp/127.0.0.1:{plan_port}"
    zenoh = ["--mode", "peer", "--no-multicast-scouting"]
    w = Walk(mcap=d / "walk.mcap", log_dir=d)
    procs: list[Proc] = []
    client = None
    try:
        procs.append(Proc("controller", [binary("controller"), "run", *zenoh, "--listen", ep_c], d))
        procs.append(Proc("bridge", [binary("bridge"), "record", "--out", w.mcap, "--progress", "0", "--serve",
                                     "--ws-port", ws_port, *zenoh, "--connect", ep_c, "--connect", ep_p], d))
        _wait_port(ws_port, 20)
        w.ws = FoxgloveClient(f"ws://127.0.0.1:{ws_port}", subscribe=lambda topic: topic.startswith("/footfall/"))
        client = Client([ep_c])
        lock = threading.Lock()
        for suffix in ("plan/footsteps", "map/obstacles", "state", "plan/waypoints"):
            got = w.zenoh.setdefault(suffix, [])

            def note(sample, got=got):
                t = time.time_ns()
                with lock:
                    got.append((t, json.loads(sample.payload.to_bytes())))

            client._subs.append(client.session.declare_subscriber(client.key(suffix), note))
        client.wait_connected()
        procs.append(Proc("planner", [PLANNER, "--map", d / "map.toml", "--map-goal", "--seed", "1",
                                      "--publish-period", "0.25", *zenoh, "--listen", ep_p, "--connect", ep_c], d))
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            time.sleep(0.5)
            with lock:
                states = [m for _, m in w.zenoh["state"][-5:]]
            if states and all(s["mode"] == "standing" for s in states) and any(
                    s["mode"] != "standing" for _, s in w.zenoh["state"]):
                com = states[-1]["com"]
                w.reached_goal = ((com["x"] - GOAL[0]) ** 2 + (com["y"] - GOAL[1]) ** 2) ** 0.5 < 0.3
                if w.reached_goal:
                    break
            if any(p.proc.poll() is not None for p in procs) or any(m["mode"] == "fallen" for m in states):
                break
        time.sleep(0.5)
        # With the planner gone no map is published: a client connecting now gets the last one
        # only if the server hands it to new subscribers.
        procs[-1].stop()
        time.sleep(0.5)
        w.late = FoxgloveClient(f"ws://127.0.0.1:{ws_port}", subscribe=lambda topic: topic.startswith("/footfall/"))
        time.sleep(1.0)
        w.late.close()
    finally:
        for p in reversed(procs):  # the planner, the controller, then the recorder
            if p.name != "bridge":
                p.stop()
        for p in procs:
            if p.name == "bridge":
                p.stop()
                w.bridge_stderr = p.stderr()
        if w.ws is not None:
            w.ws.close()
        if client is not None:
            client.close()
    return w


DEMO_GOAL = (4.0, 0.5)  # config/maps/default.toml


@pytest.fixture(scope="session")
def demo(tmp_path_factory) -> Walk:
    """Runs the README's main command, ``scripts/demo.sh``, into a temporary directory with the
    binaries under test (``FOOTFALL_BIN_DIR``: no build)."""
    d = tmp_path_factory.mktemp("demo")
    controller, bridge = binary("controller").resolve(), binary("bridge").resolve()
    assert controller.parent == bridge.parent, "the demo takes both binaries from one directory"
    env = dict(os.environ, FOOTFALL_BIN_DIR=str(controller.parent),
               FOOTFALL_DEMO_PORT=str(free_port(17900, 17949, count=2)))
    with open(d / "demo.out", "wb") as out:
        status = subprocess.run([REPO / "scripts" / "demo.sh", "--out", d, "--timeout", "150"], cwd=REPO, env=env,
                                stdout=out, stderr=subprocess.STDOUT, timeout=400).returncode
    return Walk(mcap=d / "demo.mcap", log_dir=d, reached_goal=status == 0, goal=DEMO_GOAL)
