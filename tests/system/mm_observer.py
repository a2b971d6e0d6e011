"""Observer of the multi-machine test: a Zenoh session (``--mode``, ``--connect``, no multicast
scouting) subscribed to ``footfall/<robot>/state``, printing one JSON line per ``--every``-th state:
``{"t": monotonic s, "seq", "x", "y", "vx", "vy", "mode", "feet"}``. ``connected`` once it has a router or
peer. CLOCK_MONOTONIC is shared by all network namespaces, so ``t`` compares with the test's.
``--zenoh FILE`` loads a config file first (the secure profile's TLS); ``--diagnostics`` also prints
``{"t", "diagnostics": {"iterations", "rejected_messages"}}`` per ``diagnostics`` message;
``--measured`` prints ``{"t", "measured_t", "x", "y", "vx", "vy", "base_z", "halted", "fallen"}`` per
20th ``measured`` message (``measured_t``: the robot's time, on the controller's clock as the
state's ``ct``; the CoM, the base height, whether the robot halted on its own or fell)."""

import argparse
import json
import signal
import sys
import threading
import time

import zenoh

ap = argparse.ArgumentParser()
ap.add_argument("--mode", default="client")
ap.add_argument("--connect", action="append", default=[])
ap.add_argument("--zenoh", help="Zenoh config file, loaded first")
ap.add_argument("--diagnostics", action="store_true")
ap.add_argument("--measured", action="store_true")
ap.add_argument("--robot", default="hrp2")
ap.add_argument("--every", type=int, default=4)
a = ap.parse_args()

stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
signal.signal(signal.SIGINT, lambda *_: stop.set())
c = zenoh.Config.from_file(a.zenoh) if a.zenoh else zenoh.Config()
c.insert_json5("mode", json.dumps(a.mode))
if a.connect:
    c.insert_json5("connect/endpoints", json.dumps(a.connect))
c.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(c)
lock = threading.Lock()
count = [0]


def emit(line: dict) -> None:
    """One JSON line on stdout, whole (the callbacks run on their own threads)."""
    with lock:
        sys.stdout.write(json.dumps(line) + "\n")
        sys.stdout.flush()


def on_state(sample):
    t = time.monotonic()
    m = json.loads(sample.payload.to_bytes())
    count[0] += 1
    if count[0] % a.every:
        return
    emit({"t": t, "ct": m["t"], "seq": m["header"]["seq"], "x": m["com"]["x"], "y": m["com"]["y"],
          "vx": m["com"]["vx"], "vy": m["com"]["vy"], "mode": m["mode"],
          "feet": [round(m[f][k], 4) for f in ("left_foot", "right_foot") for k in ("x", "y", "yaw")]})


def on_diagnostics(sample):
    t = time.monotonic()
    m = json.loads(sample.payload.to_bytes())
    emit({"t": t, "diagnostics": {k: m[k] for k in ("iterations", "rejected_messages")}})


measured = [0]


def on_measured(sample):
    t = time.monotonic()
    measured[0] += 1
    if measured[0] % 20:
        return
    m = json.loads(sample.payload.to_bytes())
    emit({"t": t, "measured_t": m["t"], "x": m["com"]["x"], "y": m["com"]["y"], "vx": m["com"]["vx"],
          "vy": m["com"]["vy"], "base_z": m["base"]["z"], "halted": m.get("halted", False), "fallen": m["fallen"]})


sub = session.declare_subscriber(f"footfall/{a.robot}/state", on_state)
dsub = session.declare_subscriber(f"footfall/{a.robot}/diagnostics", on_diagnostics) if a.diagnostics else None
msub = session.declare_subscriber(f"footfall/{a.robot}/measured", on_measured) if a.measured else None
while not stop.is_set():
    if list(session.info.routers_zid()) or list(session.info.peers_zid()):
        break
    time.sleep(0.05)
with lock:
    print("connected", flush=True)
stop.wait()
sub.undeclare()
session.close()
