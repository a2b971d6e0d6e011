"""Record and replay: a lockstep session is recorded with ``bridge record``; its input channels
(velocity commands, goals, waypoints, obstacle maps, clock) are replayed with ``bridge replay``
into a fresh lockstep controller, whose footstep plans must equal the original ones exactly.
The controller runs before the replay starts, so the replay needs ``--allow-inputs``: without it,
``bridge replay`` withholds inputs from a namespace with a live controller (tested here too).

Real processes, Zenoh peers on 127.0.0.1:17700-17799, multicast scouting off. The driver listens;
the controller, the recorder and the replayer connect to it.
"""

from __future__ import annotations

import json
import os
import time

import pytest

from conftest import port_range
from footfall_client import Client, header
from mm_procs import Procs, ensure_binaries, read_mcap

ROBOT_KEY = "footfall/hrp2"
INPUTS = ["cmd/velocity", "goal", "plan/waypoints", "map/obstacles", "clock"]
ITERATIONS = 120
PERIOD = 0.1
# The driver pauses this long after each plan before sending the next inputs (the replay at 0.5
# keeps the original's pace).
GAP = 0.05
RATE = 0.5
MAP_A = {"circles": [{"x": 1.2, "y": 0.1, "radius": 0.25}, {"x": 2.0, "y": -1.1, "radius": 0.3}], "polygons": []}
MAP_B = {
    "circles": [{"x": 1.2, "y": 0.1, "radius": 0.25}, {"x": 2.6, "y": 0.9, "radius": 0.2}],
    "polygons": [{"points": [{"x": 3.5, "y": -0.6}, {"x": 3.9, "y": -0.6}, {"x": 3.9, "y": -0.2}, {"x": 3.5, "y": -0.2}]}],
}

free_port = port_range(17700, 17799, start=17700 + (os.getpid() % 10) * 10)


def zenoh_args(endpoint: str) -> list[str]:
    return ["--mode", "peer", "--connect", endpoint, "--no-multicast-scouting"]


def inputs_for(i: int) -> list[tuple[str, dict]]:
    """The messages sent before clock tick i + 1 (iteration i + 1): every input changes over time,
    so a message taken one iteration early or late changes the plans."""
    out = []
    if i == 0:
        out.append(("map/obstacles", {"header": header(0), **MAP_A}))
    if i == 60:
        out.append(("map/obstacles", {"header": header(1), **MAP_B}))
    if i < 35 and i % 3 == 0:
        out.append(("cmd/velocity", {"header": header(i, frame="base"), "vx": 0.1 + 0.005 * i, "vy": 0.02 * ((i // 3) % 3 - 1), "wz": 0.1 - 0.004 * i}))
    if 40 <= i < 80 and i % 4 == 0:
        out.append(("goal", {"header": header(i), "x": 2.5 + 0.02 * (i - 40), "y": 0.3 + 0.01 * (i - 40), "yaw": 0.5 - 0.01 * (i - 40)}))
    if i >= 80 and i % 4 == 0:
        wps = [{"x": 2.0 + 0.5 * k, "y": 0.4 + 0.1 * k + 0.005 * (i - 80), "yaw": 0.2} for k in range(4)]
        out.append(("plan/waypoints", {"header": header(i), "goal": {"x": 3.6, "y": 0.8, "yaw": 0.0}, "waypoints": wps}))
    return out


class Session:
    """A driver (listening peer), a lockstep controller and a recorder connected to it."""

    def __init__(self, procs: Procs, name: str, mcap_path, controller_bin, bridge_bin):
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.client = Client([], listen=[self.endpoint])
        self.client.subscribe("plan/footsteps")
        self.ctl = procs.start(f"{name}-controller", [
            controller_bin, "run", "--lockstep", "--config", "config/hrp2.toml", *zenoh_args(self.endpoint),
        ])
        # The controller first: until the recorder runs, only it subscribes to the inputs.
        self.client.wait_matching(*INPUTS, timeout=20)
        assert self.client.alive("controller", timeout=5), procs.logs()
        self.rec = procs.start(f"{name}-recorder", [
            bridge_bin, "record", "--out", mcap_path, "--key", f"{ROBOT_KEY}/**", *zenoh_args(self.endpoint),
        ])
        self.client.wait_matching("probe", timeout=20)  # only the recorder subscribes to it

    def plans(self) -> dict[int, dict]:
        return {m["iteration"]: m for m in self.client["plan/footsteps"].messages()}

    def finish(self) -> None:
        time.sleep(0.3)
        assert self.rec.stop() == 0, self.rec.tail()
        assert self.ctl.running(), self.ctl.tail()
        assert self.ctl.stop() == 0, self.ctl.tail()
        self.client.close()


def poses(plan: dict) -> list[tuple]:
    return [(s["side"], s["x"], s["y"], s["yaw"], s["t_land"]) for s in plan["steps"]]


def recorded_plans(messages) -> dict[int, dict]:
    plans = {}
    for topic, _, m in messages:
        if topic == f"{ROBOT_KEY}/plan/footsteps":
            assert m["iteration"] not in plans, f"iteration {m['iteration']} twice"
            plans[m["iteration"]] = m
    return plans


def input_sequence(messages) -> list[tuple[str, str]]:
    """The recorded inputs in file order, clock ticks included."""
    return [(t, json.dumps(m, sort_keys=True)) for t, _, m in messages if t.removeprefix(ROBOT_KEY + "/") in INPUTS]


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.stop_all()


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """The recorded original session: ``(mcap path, {iteration: plan}, messages, seconds)``."""
    controller_bin, bridge_bin = ensure_binaries()
    tmp = tmp_path_factory.mktemp("original")
    procs = Procs(tmp)
    t0 = time.monotonic()
    try:
        path = tmp / "original.mcap"
        s = Session(procs, "original", path, controller_bin, bridge_bin)
        for i in range(ITERATIONS):
            for suffix, msg in inputs_for(i):
                s.client.put(suffix, msg)
            n = i + 1
            s.client.put("clock", {"header": header(n, n * PERIOD), "t": n * PERIOD})
            assert s.client["plan/footsteps"].wait_for(lambda m: m["iteration"] == n, 10) is not None, procs.logs()
            time.sleep(GAP)
        live = s.plans()
        s.finish()
    finally:
        procs.stop_all()
    channels, messages = read_mcap(path)
    plans = recorded_plans(messages)
    assert sorted(plans) == list(range(1, ITERATIONS + 1)), "every plan recorded"
    assert plans == live, "the recording holds what the driver received"
    assert sum(len(p["steps"]) for p in plans.values()) > 100, "the robot walked"
    for suffix in INPUTS:
        assert f"{ROBOT_KEY}/{suffix}" in channels, (suffix, sorted(channels))
    return path, plans, messages, time.monotonic() - t0


def replay(procs, tmp_path, orig_path, rate: float, allow_inputs: bool = True):
    """Replays the inputs of ``orig_path`` at ``rate`` into a fresh lockstep controller:
    ``(replayer, controller stdout, {iteration: plan} recorded, recorded messages, seconds)``.
    The controller is already alive, so inputs are replayed only with ``allow_inputs``."""
    controller_bin, bridge_bin = ensure_binaries()
    t1 = time.monotonic()
    path = tmp_path / "replayed.mcap"
    r = Session(procs, "replay", path, controller_bin, bridge_bin)
    keys = [a for suffix in INPUTS for a in ("--key", f"{ROBOT_KEY}/{suffix}")]
    allow = ["--allow-inputs"] if allow_inputs else []
    rep = procs.start("replayer", [bridge_bin, "replay", orig_path, "--rate", rate, *keys, *allow, "--wait", "10", *zenoh_args(r.endpoint)])
    assert rep.wait(180) == 0, rep.tail()
    if allow_inputs:
        r.client["plan/footsteps"].wait_for(lambda m: m["iteration"] == ITERATIONS, 10)
    time.sleep(0.5)
    r.finish()
    _, messages = read_mcap(path)
    return rep, r.ctl.stdout(), recorded_plans(messages), messages, time.monotonic() - t1


@pytest.mark.parametrize("rate", [0.0, RATE, 2.0])
def test_replay_reproduces_the_footstep_plans_exactly(procs, tmp_path, original, rate):
    """At any rate, 0 (as fast as possible) included: in lockstep the controller queues the inputs
    with the ticks in arrival order and takes those received before each tick, and neither the
    replay nor the controller drops anything (both block)."""
    orig_path, plans, messages, t_orig = original
    rep, ctl_out, replayed, replay_messages, t_rep = replay(procs, tmp_path, orig_path, rate)
    print(f"original session {t_orig:.1f} s, replay at rate {rate} {t_rep:.1f} s; {rep.stderr().strip()}; {ctl_out.strip()}")
    assert input_sequence(replay_messages) == input_sequence(messages), "the replay sent the recorded inputs in order"
    n_inputs = len(input_sequence(messages))
    assert f"{ITERATIONS} iterations" in ctl_out, ctl_out
    assert f"messages accepted {n_inputs}, rejected 0" in ctl_out, (n_inputs, ctl_out)
    assert sorted(replayed) == list(range(1, ITERATIONS + 1)), (sorted(replayed)[-3:], rep.tail())
    differ = [k for k in plans if poses(plans[k]) != poses(replayed[k])]
    assert not differ, f"footstep plans differ from iteration {differ[0]} on ({len(differ)} of {ITERATIONS})"
    assert replayed == plans, "whole footstep plan messages equal"


def test_replay_withholds_the_inputs_of_a_live_controller(procs, tmp_path, original):
    """Without ``--allow-inputs`` the replayer sees the controller's liveliness token and sends it
    none of the recorded inputs: no plan is computed, and stderr names the namespace and keys."""
    orig_path, _, _, _ = original
    rep, ctl_out, replayed, replay_messages, _ = replay(procs, tmp_path, orig_path, 0.0, allow_inputs=False)
    err = rep.stderr()
    print(err.strip())
    assert f"a controller is alive in {ROBOT_KEY}/ ({ROBOT_KEY}/alive/controller)" in err, err
    for suffix in INPUTS:
        assert f"{ROBOT_KEY}/{suffix}" in err, (suffix, err)
    assert "--allow-inputs" in err, err
    assert "replayed 0 messages" in err, err
    assert input_sequence(replay_messages) == [], "an input reached the live controller"
    assert not replayed, "the controller planned on replayed inputs"
    assert " 0 iterations" in ctl_out and "messages accepted 0," in ctl_out, ctl_out
