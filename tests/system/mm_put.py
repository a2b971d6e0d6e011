"""A Zenoh program that tries to drive the robot (the secure-profile tests' attacker, and the
operator): ``mm_put.py [--zenoh FILE] [--mode M] [--connect EP]... --put SUFFIX=JSON ...`` opens a
session (the file first, then the flags), waits up to ``--wait`` s for a router or peer, then puts
every message on ``footfall/<robot>/<SUFFIX>`` every ``--period`` s for ``--duration`` s (``seq``
counting up). Prints one JSON line: ``{"opened", "error", "routers", "peers", "puts"}``; a denied
put returns normally, so only the robot can tell whether it got through."""

import argparse
import json
import sys
import time

import zenoh

ap = argparse.ArgumentParser()
ap.add_argument("--zenoh", help="Zenoh config file, loaded first")
ap.add_argument("--mode")
ap.add_argument("--connect", action="append", default=[])
ap.add_argument("--listen", action="append", default=[])
ap.add_argument("--multicast", action="store_true", help="multicast scouting on (off by default)")
ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON5", help="any config entry, e.g. transport/link/tls/connect_certificate=null")
ap.add_argument("--robot", default="hrp2")
ap.add_argument("--put", action="append", default=[], metavar="SUFFIX=JSON", required=True)
ap.add_argument("--period", type=float, default=0.05)
ap.add_argument("--duration", type=float, default=1.5)
ap.add_argument("--wait", type=float, default=3.0)
a = ap.parse_args()

conf = zenoh.Config.from_file(a.zenoh) if a.zenoh else zenoh.Config()
if a.mode:
    conf.insert_json5("mode", json.dumps(a.mode))
if a.connect:
    conf.insert_json5("connect/endpoints", json.dumps(a.connect))
if a.listen:
    conf.insert_json5("listen/endpoints", json.dumps(a.listen))
conf.insert_json5("scouting/multicast/enabled", json.dumps(a.multicast))
for kv in a.set:
    k, v = kv.split("=", 1)
    conf.insert_json5(k, v)
out = {"opened": False, "error": None, "routers": 0, "peers": 0, "puts": 0}
try:
    session = zenoh.open(conf)
except Exception as e:  # noqa: BLE001 - the outcome is the report
    out["error"] = str(e).splitlines()[0].split(" at /")[0].strip()[:200]  # without the source location
    print(json.dumps(out), flush=True)
    sys.exit(0)
out["opened"] = True
deadline = time.monotonic() + a.wait
while time.monotonic() < deadline and not (list(session.info.routers_zid()) or list(session.info.peers_zid())):
    time.sleep(0.05)
time.sleep(0.3)  # the subscriptions reach us (write-side filtering)
messages = []
for p in a.put:
    suffix, payload = p.split("=", 1)
    messages.append((session.declare_publisher(f"footfall/{a.robot}/{suffix}", encoding=zenoh.Encoding.APPLICATION_JSON), json.loads(payload)))
end = time.monotonic() + a.duration
seq = 0
while time.monotonic() < end:
    seq += 1
    for pub, m in messages:
        m["header"]["seq"] = seq
        pub.put(json.dumps(m))
        out["puts"] += 1
    time.sleep(a.period)
out["routers"] = len(list(session.info.routers_zid()))
out["peers"] = len(list(session.info.peers_zid()))
time.sleep(0.2)
session.close()
print(json.dumps(out), flush=True)
