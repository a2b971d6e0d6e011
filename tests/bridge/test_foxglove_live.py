"""The live view: during the walk of conftest.py, ``bridge record --serve`` runs a Foxglove
WebSocket server; a client of the protocol (foxglove_ws.py) connects, subscribes to the scene as
it is advertised and decodes it. The footprints of the controller's plans and the planner's
obstacles arrive, equal to what was published, within 100 ms of their arrival on Zenoh (both
clocks are this machine's).
"""
from __future__ import annotations

import math
import statistics

ROBOT = "hrp2"
LATENCY_LIMIT_MS = 100.0


def _meta(entity) -> dict:
    return {kv["key"]: kv["value"] for kv in entity["metadata"]}


def _entity(msg, id_):
    return next(e for e in msg["entities"] if e["id"] == id_)


def _latencies(name, pairs):
    ms = sorted(pairs)
    p50 = statistics.median(ms)
    p99 = ms[min(len(ms) - 1, math.ceil(0.99 * len(ms)) - 1)]
    print(f"{name}: {len(ms)} messages, latency p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {ms[-1]:.2f} ms")
    return ms


def test_server_speaks_the_protocol(walk):
    ws = walk.ws
    assert ws.server_info is not None and ws.server_info["name"].startswith("footfall-bridge")
    topics = {c["topic"]: c["schemaName"] for c in ws.channels.values()}
    for suffix, name in [("scene/footsteps", "foxglove.SceneUpdate"), ("scene/obstacles", "foxglove.SceneUpdate"),
                         ("scene/com", "foxglove.SceneUpdate"), ("tf", "foxglove.FrameTransforms"),
                         ("log", "foxglove.Log"), ("path", "foxglove.PosesInFrame")]:
        assert topics.get(f"/footfall/{ROBOT}/{suffix}") == name, topics
    assert not ws.errors, ws.errors


def test_footprints_arrive_within_100_ms_of_the_plans(walk):
    plans = {m["iteration"]: (t, m) for t, m in walk.zenoh["plan/footsteps"]}
    # The first message of a channel is the last one before the subscription (replayed to a new
    # subscriber), and plans older than the Zenoh client are unknown to it: both are left out.
    scenes = walk.ws.received("/scene/footsteps")[1:]
    latencies = []
    for r in scenes:
        planned = _entity(r.message, "planned")
        if int(_meta(planned)["iteration"]) not in plans:
            continue
        t_zenoh, plan = plans[int(_meta(planned)["iteration"])]
        got = [(c["pose"]["position"]["x"], c["pose"]["position"]["y"]) for c in planned["cubes"]]
        assert got == [(s["x"], s["y"]) for s in plan["steps"]]
        latencies.append((r.arrival_ns - t_zenoh) / 1e6)
    assert len(latencies) > 20, len(latencies)
    ms = _latencies("footprints", latencies)
    assert ms[-1] < LATENCY_LIMIT_MS, ms[-5:]


def test_obstacles_arrive_within_100_ms_of_the_map(walk):
    maps = {m["header"]["seq"]: (t, m) for t, m in walk.zenoh["map/obstacles"]}
    scenes = walk.ws.received("/scene/obstacles")
    latencies = []
    for r in scenes:
        solid = _entity(r.message, "obstacles")
        seq = int(_meta(solid)["seq"])
        if seq not in maps:
            continue
        t_zenoh, m = maps[seq]
        got = [(c["pose"]["position"]["x"], c["pose"]["position"]["y"], c["size"]["x"] / 2) for c in solid["cylinders"]]
        assert got == [(c["x"], c["y"], c["radius"]) for c in m["circles"]]
        latencies.append((r.arrival_ns - t_zenoh) / 1e6)
    assert len(latencies) >= 10, len(latencies)
    ms = _latencies("obstacles", latencies)
    assert ms[-1] < LATENCY_LIMIT_MS, ms[-5:]


def test_a_late_client_gets_the_last_map_and_plan(walk):
    """Connected after the planner stopped publishing: the map comes from the server's memory."""
    late = walk.late
    last_map = walk.zenoh["map/obstacles"][-1][1]
    obstacles = late.received("/scene/obstacles")
    assert len(obstacles) == 1, len(obstacles)
    assert _meta(_entity(obstacles[0].message, "obstacles"))["seq"] == str(last_map["header"]["seq"])
    assert late.received("/scene/footsteps"), "footprints too"
    assert not late.errors, late.errors
