"""The planner node as a real subprocess, talking to a test Zenoh session over loopback TCP."""

from __future__ import annotations

import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from footfall_planner.geometry import Circle, Obstacles, Pose
from footfall_planner.messages import Headers, goal_message, obstacle_map_message, obstacles_from_message
from footfall_planner.planning import Plan

from conftest import MAPS_DIR, REPO
from test_messages import state
from test_planning import CLEARANCE, dense_min_clearance

PLANNER_DIR = Path(__file__).resolve().parents[1]
TOPICS = ("plan/waypoints", "map/obstacles", "goal")


class Probe:
    """A test peer: listens on a loopback port, plays the controller, records what it hears."""

    def __init__(self, port: int, robot: str = "hrp2"):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.prefix = f"footfall/{robot}"
        self.headers = Headers()
        self.queues = {t: queue.Queue() for t in TOPICS}
        self.counts = {t: 0 for t in TOPICS}
        self.encodings: set[str] = set()
        self.untimestamped = 0
        self._subs = [
            self.session.declare_subscriber(f"{self.prefix}/{t}", self._recorder(t), allowed_origin=zenoh.Locality.REMOTE)
            for t in TOPICS
        ]
        self.pose: Pose | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._publish_state, daemon=True)

    def _recorder(self, topic):
        def record(sample):
            self.encodings.add(str(sample.encoding))
            self.untimestamped += sample.timestamp is None
            self.counts[topic] += 1
            self.queues[topic].put(sample.payload.to_bytes())

        return record

    def put(self, topic: str, payload) -> None:
        if isinstance(payload, dict):
            payload = json.dumps(payload)
        self.session.put(f"{self.prefix}/{topic}", payload)

    def start_controller(self, pose: Pose) -> None:
        """Publish robot states at 20 Hz from now on (the controller is seen)."""
        self.pose = pose
        if not self._thread.is_alive():
            self._thread.start()

    def _publish_state(self) -> None:
        while not self._stop.is_set():
            p = self.pose
            msg = state(p.x, p.y, p.yaw, p.yaw)
            msg["header"] = self.headers.next("state")
            self.put("state", msg)
            self._stop.wait(0.05)

    def wait(self, topic: str, predicate=lambda m: True, timeout: float = 15.0, resend=None) -> dict:
        """The next message on ``topic`` (raw JSON) that satisfies ``predicate``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if resend is not None:
                resend()
            try:
                raw = self.queues[topic].get(timeout=0.2)
            except queue.Empty:
                continue
            message = json.loads(raw)
            if predicate(message):
                return message
        raise AssertionError(f"no matching message on {topic} within {timeout} s")

    def drain(self, topic: str) -> None:
        while not self.queues[topic].empty():
            self.queues[topic].get_nowait()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2)
        for s in self._subs:
            s.undeclare()
        self.session.close()


class NodeProcess:
    """``python -m footfall_planner`` connecting to the probe's port."""

    def __init__(self, port: int, log_path: Path, *args: str):
        env = dict(os.environ, PYTHONPATH=str(PLANNER_DIR))
        cmd = [
            sys.executable, "-m", "footfall_planner",
            "--mode", "peer", "--connect", f"tcp/127.0.0.1:{port}", "--no-multicast-scouting",
            "--seed", "1", "--publish-period", "0.3", "--status-period", "0.5", *args,
        ]
        self.log_path = log_path
        self._log = log_path.open("w")
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def log(self) -> str:
        return self.log_path.read_text()

    def wait_log(self, text: str, timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            out = self.log()
            if text in out:
                return out
            assert self.proc.poll() is None, f"planner exited early:\n{out}"
            time.sleep(0.1)
        raise AssertionError(f"{text!r} not in the planner's log:\n{self.log()}")

    def interrupt(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=15)
        finally:
            self._log.close()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        self._log.close()


@pytest.fixture
def probe(port):
    p = Probe(port)
    yield p
    p.close()


@pytest.fixture
def start_node(port, tmp_path):
    nodes = []

    def start(*args):
        node = NodeProcess(port, tmp_path / f"planner{len(nodes)}.log", *args)
        nodes.append(node)
        return node

    yield start
    for node in nodes:
        node.kill()


def as_plan(start: Pose, message: dict) -> Plan:
    goal = Pose(**message["goal"])
    return Plan(start, goal, tuple(Pose(**w) for w in message["waypoints"]), 0.0)


def goal_is(x, y, yaw):
    return lambda m: m["goal"] == {"x": x, "y": y, "yaw": yaw} and m["waypoints"]


DEFAULT_MAP = str(MAPS_DIR / "default.toml")


def test_node_plans_to_a_published_goal_and_replans_when_straying(probe, start_node, schemas, default_map):
    node = start_node("--map", DEFAULT_MAP)
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    goal = goal_message(Pose(4.0, 0.5, 0.0), probe.headers.next("goal"))

    message = probe.wait("plan/waypoints", goal_is(4.0, 0.5, 0.0), resend=lambda: probe.put("goal", goal))
    schemas.validate("waypoints", message)
    plan = as_plan(Pose(0.0, 0.0), message)
    assert dense_min_clearance(plan, default_map.obstacles) >= CLEARANCE - 1e-9
    assert message["waypoints"][-1] == {"x": 4.0, "y": 0.5, "yaw": 0.0}
    assert message["header"]["frame"] == "world"

    obstacle_map = probe.wait("map/obstacles")
    schemas.validate("obstacle_map", obstacle_map)
    assert obstacles_from_message(obstacle_map) == default_map.obstacles

    # Periodic republication carries the same plan with a new sequence number.
    again = probe.wait("plan/waypoints", lambda m: m["header"]["seq"] > message["header"]["seq"])
    assert again["waypoints"] == message["waypoints"]

    stray = Pose(0.0, -1.8, 0.0)
    probe.pose = stray
    moved = probe.wait("plan/waypoints", lambda m: m["waypoints"] != message["waypoints"])
    schemas.validate("waypoints", moved)
    new_plan = as_plan(stray, moved)
    assert math.dist(new_plan.polyline[0], new_plan.polyline[1]) <= 1.0 + 1e-9
    assert dense_min_clearance(new_plan, default_map.obstacles) >= CLEARANCE - 1e-9
    assert "replanned (strayed" in node.wait_log("replanned (strayed")

    assert probe.encodings == {"application/json"} and probe.untimestamped == 0
    assert node.interrupt() == 0
    log = node.log()
    assert "planner node stopped" in log and "session closed" in log
    assert "Traceback" not in log


def test_node_publishes_its_cli_goal_once_the_controller_is_seen(probe, start_node, schemas):
    node = start_node("--map", DEFAULT_MAP, "--goal", "4", "0.5", "0.25")
    probe.wait("map/obstacles")
    time.sleep(0.8)
    assert probe.counts["goal"] == 0 and probe.counts["plan/waypoints"] == 0
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    goal = probe.wait("goal")
    schemas.validate("goal", goal)
    assert (goal["x"], goal["y"], goal["yaw"]) == (4.0, 0.5, 0.25)
    schemas.validate("waypoints", probe.wait("plan/waypoints", goal_is(4.0, 0.5, 0.25)))
    time.sleep(1.0)
    assert probe.counts["goal"] == 1
    assert node.interrupt() == 0


def test_node_rejects_and_counts_malformed_messages(probe, start_node, schemas):
    node = start_node("--map", DEFAULT_MAP)
    probe.wait("map/obstacles")
    good_state = state(0.0, 0.0)
    nan_state = json.dumps(good_state).replace('"vx": 0.0', '"vx": NaN')
    assert "NaN" in nan_state
    bad = [
        ("state", b"{not json"),
        ("state", nan_state),
        ("state", json.dumps(good_state).replace('"x": 0.0', '"x": 1e999', 1)),
        ("state", {"header": good_state["header"], "t": 1.0}),
        ("goal", {"header": {"stamp": 0.0, "frame": "world", "seq": 0}, "x": 1.0, "y": 2.0}),
        ("goal", goal_message(Pose(1.0, 2.0, 0.0), {"stamp": 0.0, "frame": "base", "seq": 0})),
        ("goal", b"\xff\xfe\x00"),
        ("map/obstacles", {"header": {"stamp": 0.0, "frame": "world", "seq": 0}, "circles": [{"x": 1, "y": 1, "radius": -1}], "polygons": []}),
        ("map/obstacles", {"header": {"stamp": 0.0, "frame": "world", "seq": 0}, "circles": [], "polygons": [{"points": [{"x": 0, "y": 0}, {"x": 2, "y": 0}, {"x": 1, "y": 0.5}, {"x": 2, "y": 1}, {"x": 0, "y": 1}]}]}),
        ("map/obstacles", "[]"),
    ]
    for topic, payload in bad:
        probe.put(topic, payload)
    log = node.wait_log(f"rejected {len(bad)} (goal=3 map/obstacles=3 state=4)")
    assert log.count("rejected message on footfall/hrp2/") == len(bad)
    assert f", {len(bad)} total)" in log
    for reason in ("invalid JSON", "non-finite", "robot_state schema", "goal schema", "frame 'base'", "not UTF-8", "not convex"):
        assert reason in log, reason

    # Still alive and planning.
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    goal = goal_message(Pose(4.0, 0.5, 0.0), probe.headers.next("goal"))
    schemas.validate("waypoints", probe.wait("plan/waypoints", goal_is(4.0, 0.5, 0.0), resend=lambda: probe.put("goal", goal)))
    assert node.interrupt() == 0
    assert f"rejected {len(bad)}" in node.log().split("planner node stopped")[-1]


def test_node_adopts_a_map_published_by_another_node(probe, start_node, schemas, default_map):
    node = start_node("--map", DEFAULT_MAP)
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    goal = goal_message(Pose(4.0, 0.5, 0.0), probe.headers.next("goal"))
    first = probe.wait("plan/waypoints", goal_is(4.0, 0.5, 0.0), resend=lambda: probe.put("goal", goal))
    plan = as_plan(Pose(0.0, 0.0), first)
    mid = plan.polyline[len(plan.polyline) // 2]
    blocked = Obstacles(default_map.obstacles.circles + (Circle(mid[0], mid[1], 0.3),))
    probe.put("map/obstacles", obstacle_map_message(blocked, probe.headers.next("map/obstacles")))
    replanned = probe.wait("plan/waypoints", lambda m: m["waypoints"] != first["waypoints"])
    schemas.validate("waypoints", replanned)
    assert dense_min_clearance(as_plan(Pose(0.0, 0.0), replanned), blocked) >= CLEARANCE - 1e-9
    node.wait_log("adopting the obstacle map")
    time.sleep(0.5)
    probe.drain("map/obstacles")
    time.sleep(1.0)
    assert probe.queues["map/obstacles"].empty()
    assert node.interrupt() == 0


def test_node_without_a_map_file_waits_for_a_published_map(probe, start_node, schemas, default_map):
    node = start_node("--bounds", "-2", "-3", "6", "3")
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    node.wait_log("controller seen")
    node.wait_log("waiting for map")
    goal = goal_message(Pose(4.0, 0.5, 0.0), probe.headers.next("goal"))
    obstacle_map = obstacle_map_message(default_map.obstacles, probe.headers.next("map/obstacles"))

    def resend():
        probe.put("goal", goal)
        probe.put("map/obstacles", obstacle_map)

    message = probe.wait("plan/waypoints", goal_is(4.0, 0.5, 0.0), resend=resend)
    schemas.validate("waypoints", message)
    assert dense_min_clearance(as_plan(Pose(0.0, 0.0), message), default_map.obstacles) >= CLEARANCE - 1e-9
    assert probe.counts["map/obstacles"] == 0
    assert node.interrupt() == 0


def test_node_publishes_an_empty_plan_for_an_unreachable_goal(probe, start_node, schemas, default_map):
    node = start_node("--map", DEFAULT_MAP)
    probe.start_controller(Pose(0.0, 0.0, 0.0))
    c = default_map.obstacles.circles[0]
    goal = goal_message(Pose(c.x, c.y, 0.0), probe.headers.next("goal"))
    message = probe.wait("plan/waypoints", lambda m: m["goal"]["x"] == c.x, resend=lambda: probe.put("goal", goal))
    schemas.validate("waypoints", message)
    assert message["waypoints"] == []
    again = probe.wait("plan/waypoints", lambda m: m["header"]["seq"] > message["header"]["seq"])
    assert again["waypoints"] == [] and again["goal"] == message["goal"]
    assert "planning failed (goal changed): goal" in node.wait_log("planning failed")
    assert node.interrupt() == 0
