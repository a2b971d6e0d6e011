"""Command timeout: when commands stop, the robot stops within the timeout plus the stopping
steps; it walks again when commands come back."""

from __future__ import annotations

import threading
import time

from footfall_client import header

TIMEOUT = 1.0
# Stopping takes at most six 0.8 s steps (controller/src/wpg/mod.rs STOP_MAX_STEPS) and the CoM coming to rest.
STOP_MARGIN = 6.0


class Teleop(threading.Thread):
    """Publishes a velocity command at 10 Hz while ``on`` is set."""

    def __init__(self, client):
        super().__init__(daemon=True)
        self.client, self.on, self.quit, self.seq = client, threading.Event(), threading.Event(), 0

    def run(self):
        while not self.quit.is_set():
            if self.on.is_set():
                self.seq += 1
                self.client.put("cmd/velocity", {"header": header(self.seq, frame="base"), "vx": 0.3, "vy": 0.0, "wz": 0.0})
            time.sleep(0.1)


def speed(state: dict) -> float:
    return (state["com"]["vx"] ** 2 + state["com"]["vy"] ** 2) ** 0.5


def test_robot_stops_without_commands_and_resumes(start_controller, connect):
    ctl = start_controller("--command-timeout", str(TIMEOUT))
    client = connect(ctl, "state", "diagnostics")
    client.wait_matching("cmd/velocity")
    teleop = Teleop(client)
    teleop.start()
    teleop.on.set()
    try:
        walking = client["state"].wait_for(lambda m: m["mode"] == "walking" and speed(m) > 0.15, 15.0)
        assert walking is not None, client["state"].last()
        time.sleep(2.0)
        teleop.on.clear()
        cut = time.monotonic()
        start = client["state"].count()
        # `mode` says stopping from the stop request on; the walk has stopped once the feet stay
        # put in double support for longer than a walking double support (0.1 s).
        held = {"since": None}

        def at_rest(m: dict) -> bool:
            feet = (m["left_foot"], m["right_foot"])
            if m["mode"] not in ("stopping", "standing") or m["support"] != "double" or (held["since"] and held["since"][1] != feet):
                held["since"] = None
            if m["mode"] in ("stopping", "standing") and m["support"] == "double" and held["since"] is None:
                held["since"] = (m["t"], feet)
            return held["since"] is not None and m["t"] - held["since"][0] >= 0.3 and speed(m) < 0.02

        stopped = client["state"].wait_for(at_rest, TIMEOUT + STOP_MARGIN, start=start)
        assert stopped is not None, client["state"].last()
        with client["state"].lock:
            t_stop = next(t for t, m in client["state"].items[start:] if m is stopped)
            first_stopping = next((t for t, m in client["state"].items[start:] if m["mode"] in ("stopping", "standing")), None)
        assert t_stop - cut <= TIMEOUT + STOP_MARGIN
        # It kept walking for about the timeout before giving up (not stopped at once).
        assert first_stopping is not None and first_stopping - cut >= TIMEOUT * 0.8
        assert speed(stopped) < 0.02
        x_stopped = stopped["com"]["x"]
        time.sleep(1.0)
        now = client["state"].last()
        assert (now["left_foot"], now["right_foot"]) == (stopped["left_foot"], stopped["right_foot"]), "no step after stopping"
        assert abs(now["com"]["x"] - x_stopped) < 0.05, "the CoM only settles between the feet"
        assert client["state"].last()["mode"] in ("stopping", "standing")
        # Commands come back: it walks again.
        teleop.on.set()
        start = client["state"].count()
        again = client["state"].wait_for(lambda m: m["mode"] == "walking" and m["com"]["x"] > x_stopped + 0.2, 10.0, start=start)
        assert again is not None, client["state"].last()
    finally:
        teleop.quit.set()
        teleop.join()
    assert ctl.running()
    assert ctl.stop() == 0
    out = ctl.stdout()
    assert "command timeouts 1" in out, out
    assert not client["state"].bad
    assert not client.alive("controller", timeout=1.0), "liveliness token undeclared on exit"
