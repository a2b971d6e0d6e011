"""Helpers of the secure-profile tests (test_secure_*.py): the PKI (scripts/make_pki.sh), an
observer of the controller's state and diagnostics, the attack messages, and the check that the
robot did not move and took no map.

Every attack message carries ``header.stamp = ATTACK_STAMP``, so a recording can tell whether one
crossed the router."""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
import time
from pathlib import Path

from mm_procs import REPO

ATTACK_STAMP = 666.0
CONTROL_STAMP = 1.0
HERE = REPO / "tests" / "system"
MOVING = ("starting", "walking")


def make_pki(out: Path, router_ips: list[str], ca: str = "Footfall CA") -> Path:
    """``scripts/make_pki.sh out ips...`` (CA name ``ca``, the default nodes); returns ``out``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("FOOTFALL_PKI_")} | {"FOOTFALL_PKI_CA": ca}
    r = subprocess.run([str(REPO / "scripts" / "make_pki.sh"), str(out), *router_ips], env=env, capture_output=True, text=True)
    assert r.returncode == 0, f"make_pki.sh failed ({r.returncode}): {r.stderr}"
    return out


class Watch:
    """Reads an ``mm_observer.py --diagnostics`` process: states and diagnostics, with arrival times."""

    def __init__(self, proc):
        self.proc = proc
        self.states: list[dict] = []
        self.diags: list[dict] = []
        self.connected = threading.Event()
        self.lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.proc.stdout:
            line = line.strip()
            if line == b"connected":
                self.connected.set()
            elif line.startswith(b"{"):
                m = json.loads(line)
                with self.lock:
                    (self.diags if "diagnostics" in m else self.states).append(m)

    def since(self, t: float) -> tuple[list[dict], list[dict]]:
        with self.lock:
            return [m for m in self.states if m["t"] >= t], [m for m in self.diags if m["t"] >= t]

    def last(self) -> dict | None:
        with self.lock:
            return self.states[-1] if self.states else None

    def last_diag(self) -> dict | None:
        with self.lock:
            return self.diags[-1]["diagnostics"] if self.diags else None

    def wait_for(self, pred, timeout: float, since: float = -math.inf) -> dict | None:
        deadline = time.monotonic() + timeout
        while True:
            for m in self.since(since)[0]:
                if pred(m):
                    return m
            if time.monotonic() > deadline:
                return None
            time.sleep(0.05)

    def wait_rest(self, timeout: float, hold: float = 1.0) -> dict | None:
        """The latest state once the robot has stood still (stopping or standing, the same feet)
        for ``hold`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            now = time.monotonic()
            window, _ = self.since(now - hold)
            if window and window[0]["t"] < now - hold + 0.2 and all(
                m["mode"] not in MOVING and m["feet"] == window[-1]["feet"] and math.hypot(m["vx"], m["vy"]) < 0.05 for m in window
            ):
                return window[-1]
            time.sleep(0.1)
        return None


def velocity(vx: float, stamp: float = ATTACK_STAMP) -> dict:
    return {"header": {"stamp": stamp, "frame": "base", "seq": 0}, "vx": vx, "vy": 0.0, "wz": 0.0}


def goal_ahead(rest: dict, stamp: float = ATTACK_STAMP) -> dict:
    """A goal 2 m ahead of the robot standing at ``rest``."""
    return {"header": {"stamp": stamp, "frame": "world", "seq": 0}, "x": rest["x"] + 2.0, "y": rest["y"], "yaw": 0.0}


def waypoints_ahead(rest: dict, stamp: float = ATTACK_STAMP) -> dict:
    g = {"x": rest["x"] + 2.0, "y": rest["y"], "yaw": 0.0}
    return {"header": {"stamp": stamp, "frame": "world", "seq": 0}, "goal": g,
            "waypoints": [{"x": rest["x"] + 1.0, "y": rest["y"], "yaw": 0.0}, g]}


def map_on_feet(rest: dict, stamp: float = ATTACK_STAMP) -> dict:
    """An obstacle over both feet: a controller that receives it refuses the set and counts it
    (diagnostics ``rejected_messages``), so the counter tells whether a map reached the robot."""
    lx, ly, _, rx, ry, _ = rest["feet"]
    return {"header": {"stamp": stamp, "frame": "world", "seq": 0},
            "circles": [{"x": 0.5 * (lx + rx), "y": 0.5 * (ly + ry), "radius": 0.3}], "polygons": []}


def puts(**messages: dict) -> list[str]:
    """``mm_put.py`` arguments: ``puts(**{"cmd/velocity": m})`` -> ``["--put", "cmd/velocity=..."]``."""
    out = []
    for suffix, m in messages.items():
        out += ["--put", f"{suffix}={json.dumps(m)}"]
    return out


def outcome(watch: Watch, rest: dict, t0: float, settle: float = 1.5) -> dict:
    """What the robot did from ``t0`` (the attack's start) until ``settle`` s from now: whether it
    moved (a moving mode, a foot moved more than 5 mm, or the CoM more than 3 cm from ``rest``)
    and how many messages it rejected (a map reaching it counts)."""
    time.sleep(settle)
    states, diags = watch.since(t0)
    moved = [m for m in states if m["mode"] in MOVING or max(abs(a - b) for a, b in zip(m["feet"], rest["feet"])) > 0.005
             or math.hypot(m["x"] - rest["x"], m["y"] - rest["y"]) > 0.03]
    before = _rejected_before(watch, t0)
    after = diags[-1]["diagnostics"]["rejected_messages"] if diags else None
    return {
        "states": len(states),
        "moved": bool(moved),
        "first_moved": moved[0] if moved else None,
        "rejected_new": None if after is None or before is None else after - before,
        "iterations_advanced": len(diags) >= 2 and diags[-1]["diagnostics"]["iterations"] > diags[0]["diagnostics"]["iterations"],
    }


def _rejected_before(watch: Watch, t0: float) -> int | None:
    with watch.lock:
        prior = [m for m in watch.diags if m["t"] < t0]
    return prior[-1]["diagnostics"]["rejected_messages"] if prior else None


def put_report(proc) -> dict:
    """The JSON line ``mm_put.py`` printed."""
    lines = [ln for ln in proc.stdout().splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else {"opened": None, "error": "no report", "routers": 0, "peers": 0, "puts": 0}
