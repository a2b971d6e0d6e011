"""Shared fixtures: shipped maps, the repository's schemas, loopback ports for Zenoh."""

from __future__ import annotations

import itertools
import socket
from pathlib import Path

import pytest

from footfall_planner.maps import load_map
from footfall_planner.messages import SchemaSet

REPO = Path(__file__).resolve().parents[2]
MAPS_DIR = REPO / "config" / "maps"
SCHEMA_DIR = REPO / "config" / "schemas"
MAP_FILES = sorted(MAPS_DIR.glob("*.toml"))

_ports = itertools.count(17500)


def free_port() -> int:
    """The next free TCP port in 17500-17599 on 127.0.0.1."""
    for port in _ports:
        if port > 17599:
            break
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port left in 17500-17599")


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture(scope="session")
def schemas() -> SchemaSet:
    return SchemaSet(SCHEMA_DIR)


@pytest.fixture(params=[p.stem for p in MAP_FILES])
def shipped_map(request):
    return load_map(MAPS_DIR / f"{request.param}.toml")


@pytest.fixture
def default_map():
    return load_map(MAPS_DIR / "default.toml")
