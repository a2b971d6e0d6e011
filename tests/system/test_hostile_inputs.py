"""Malformed and hostile messages are rejected and counted; the node keeps running, keeps its plan
and never publishes NaN."""

from __future__ import annotations

import json
import math
import time

from footfall_client import header

H = json.dumps(header(0))
HB = json.dumps(header(0, frame="base"))

HOSTILE = [
    ("cmd/velocity", b"not json at all"),
    ("cmd/velocity", b'{"header": '),
    ("cmd/velocity", f'{{"header":{HB},"vx":NaN,"vy":0,"wz":0}}'.encode()),
    ("cmd/velocity", f'{{"header":{HB},"vx":1e400,"vy":0,"wz":0}}'.encode()),
    ("cmd/velocity", f'{{"header":{HB},"vx":1e308,"vy":0,"wz":0}}'.encode()),
    ("cmd/velocity", f'{{"header":{HB},"vx":0.39,"vy":-0.6,"wz":0}}'.encode()),  # beyond twice vy_max
    ("cmd/velocity", f'{{"header":{HB},"vx":"fast","vy":0,"wz":0}}'.encode()),
    ("cmd/velocity", f'{{"header":{HB},"vx":0.1,"vy":0}}'.encode()),
    ("cmd/velocity", f'{{"header":{HB},"vx":0.1,"vy":0,"wz":0,"extra":1}}'.encode()),
    ("cmd/velocity", f'{{"header":{H},"vx":0.1,"vy":0,"wz":0}}'.encode()),  # frame world, not base
    ("cmd/velocity", b'{"header":{"stamp":-1,"frame":"base","seq":0},"vx":0.1,"vy":0,"wz":0}'),
    ("cmd/velocity", b'{"header":{"stamp":0,"frame":"base","seq":-3},"vx":0.1,"vy":0,"wz":0}'),
    ("cmd/velocity", b"[" * 10000 + b"]" * 10000),
    ("cmd/velocity", b'{"header":' + json.dumps(header(0, frame="base")).encode() + b',"vx":0.1,"vy":0,"wz":0,"pad":"' + b"x" * (2 << 20) + b'"}'),
    ("goal", f'{{"header":{H},"x":1e9,"y":0,"yaw":0}}'.encode()),
    ("goal", f'{{"header":{H},"x":1,"y":Infinity,"yaw":0}}'.encode()),
    ("goal", f'{{"header":{H},"x":1,"y":0,"yaw":1e12}}'.encode()),
    ("goal", f'{{"header":{H},"x":[1],"y":0,"yaw":0}}'.encode()),
    ("goal", b'{"header":{"stamp":0,"frame":"","seq":0},"x":1,"y":0,"yaw":0}'),
    ("plan/waypoints", f'{{"header":{H},"goal":{{"x":1,"y":0,"yaw":0}},"waypoints":[{{"x":NaN,"y":0,"yaw":0}}]}}'.encode()),
    ("plan/waypoints", f'{{"header":{H},"goal":{{"x":1e9,"y":0,"yaw":0}},"waypoints":[]}}'.encode()),
    ("plan/waypoints", f'{{"header":{H},"goal":{{"x":1,"y":0,"yaw":0}},"waypoints":"none"}}'.encode()),
    ("map/obstacles", f'{{"header":{H},"circles":[{{"x":1,"y":0,"radius":-1}}],"polygons":[]}}'.encode()),
    ("map/obstacles", f'{{"header":{H},"circles":[{{"x":1,"y":0,"radius":1e6}}],"polygons":[]}}'.encode()),
    ("map/obstacles", f'{{"header":{H},"circles":[],"polygons":[{{"points":[{{"x":0,"y":0}},{{"x":2,"y":0}},{{"x":1,"y":0.5}},{{"x":2,"y":2}},{{"x":0,"y":2}}]}}]}}'.encode()),
    ("map/obstacles", f'{{"header":{H},"circles":[],"polygons":[{{"points":[{{"x":0,"y":0}},{{"x":1,"y":0}}]}}]}}'.encode()),
    ("map/obstacles", f'{{"header":{H},"circles":[{{"x":1e300,"y":0,"radius":1}}],"polygons":[]}}'.encode()),
    ("clock", f'{{"header":{H},"t":-5}}'.encode()),
    ("clock", b"\xff\xfe\x00garbage"),
]


def finite(x) -> bool:
    if isinstance(x, dict):
        return all(finite(v) for v in x.values())
    if isinstance(x, list):
        return all(finite(v) for v in x)
    if isinstance(x, float):
        return math.isfinite(x)
    return True


def test_hostile_messages_are_rejected_and_counted(start_controller, connect):
    ctl = start_controller()
    outputs = ("state", "plan/footsteps", "trajectory", "diagnostics")
    client = connect(ctl, *outputs)
    client.wait_matching(*{t for t, _ in HOSTILE})
    assert client["diagnostics"].wait_for(lambda m: True, 5.0) is not None
    # The goals first: the log keeps 10 lines a second, and the check below looks for a goal's.
    for topic, payload in sorted(HOSTILE, key=lambda tp: tp[0] != "goal"):
        client.put(topic, payload)
    # An obstacle on the support foot is refused as a set (and counted); the old set stays.
    client.put("map/obstacles", {"header": header(1), "circles": [{"x": 0.0, "y": -0.1, "radius": 0.3}], "polygons": []})
    expected = len(HOSTILE) + 1
    diag = client["diagnostics"].wait_for(lambda m: m["rejected_messages"] >= expected, 10.0)
    assert diag is not None, client["diagnostics"].last()
    time.sleep(1.0)
    last = client["diagnostics"].last()
    assert last["rejected_messages"] == expected, last
    assert ctl.running()
    # Nothing moved the robot: it is still standing where it started, and still publishing.
    n = client["state"].count()
    time.sleep(0.5)
    assert client["state"].count() > n + 50
    state = client["state"].last()
    assert state["mode"] == "standing" and abs(state["com"]["x"]) < 1e-6, state
    for t in outputs:
        assert not client[t].bad, client[t].bad[:3]
        assert all(finite(m) for m in client[t].messages())
    assert all(p["steps"] == [] for p in client["plan/footsteps"].messages())
    # Rejections are logged with their reason, rate-limited.
    assert ctl.stop() == 0
    err = ctl.stderr()
    assert "rejected message on footfall/hrp2/goal: goal: x = 1000000000 is beyond" in err or "x = 1000000000" in err, err[-2000:]
    assert "obstacle set refused" in err
    assert err.count("rejected message") <= 12, "logging is rate-limited"
    assert "messages accepted" in ctl.stdout()
