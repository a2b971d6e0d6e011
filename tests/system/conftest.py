"""System tests of the controller node: real processes, real Zenoh on loopback (ports 17600-17699,
multicast scouting off, explicit endpoints). The controller binary comes from
``$FOOTFALL_CONTROLLER`` or the release build in ``$CARGO_TARGET_DIR`` (default target/, the one
both README commands use; built here if missing)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))

from footfall_client import Client, Controller, controller_binary  # noqa: E402

def port_range(first: int, last: int, start: int | None = None):
    """A function that returns a free TCP port in first..last on 127.0.0.1: the next one after the
    last it returned (from ``start``, default ``first``), wrapping around the range, so that a
    suite that asks for many ports gets them whichever the start."""
    span = last - first + 1
    state = {"next": (start if start is not None else first) - first}

    def free_port() -> int:
        for i in range(span):
            port = first + (state["next"] + i) % span
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    continue
            state["next"] = (port - first + 1) % span
            return port
        raise RuntimeError(f"no free port left in {first}-{last}")

    return free_port


free_port = port_range(17600, 17699, start=17600 + (os.getpid() % 10) * 10)


@pytest.fixture(scope="session", autouse=True)
def binary() -> Path:
    path = controller_binary()
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "controller"], cwd=REPO, check=True)
    return path


@pytest.fixture(scope="session")
def paper_schedule(tmp_path_factory) -> str:
    """A copy of the shipped config that re-plans once per 0.1 s sample: for the lockstep scripts,
    whose ticks (one NMPC iteration each) then cover 0.1 s of walking instead of 5 ms. What they
    test (determinism, avoidance, fall reporting over Zenoh) does not depend on the rate; the
    5 ms default is walked by the real-time tests here and in ``controller/tests``."""
    text = (REPO / "config" / "hrp2.toml").read_text()
    lines = [("replan_period = 0.1" if ln.startswith("replan_period") else ln) for ln in text.splitlines()]
    assert lines != text.splitlines(), "no replan_period in config/hrp2.toml"
    path = tmp_path_factory.mktemp("config") / "paper_schedule.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.fixture
def start_controller(tmp_path):
    """``start_controller(*args, config=None)`` runs a controller node on a fresh port (with the
    shipped config or ``config``); all are stopped at the end."""
    started: list[Controller] = []

    def start(*args: str, config: str | None = None) -> Controller:
        c = Controller(free_port(), *args, log_dir=tmp_path, name=f"controller{len(started)}", config=config)
        started.append(c)
        return c

    yield start
    for c in started:
        c.stop()


@pytest.fixture
def connect():
    """``connect(controller)`` opens a client session to the controller, waits for the link."""
    clients: list[Client] = []

    def open_client(controller: Controller, *subscriptions: str) -> Client:
        c = Client([controller.endpoint])
        clients.append(c)
        c.subscribe(*subscriptions)
        c.wait_connected()
        return c

    yield open_client
    for c in clients:
        c.close()
