"""A Zenoh router for the multi-machine test: ``mm_router.py CONFIG.json5`` opens a session with
that config (config/zenoh/router.json5: mode router, tcp/0.0.0.0:7447, no multicast scouting),
prints ``ready <zid>`` and runs until SIGTERM/SIGINT."""

import signal
import sys
import threading

import zenoh

stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
signal.signal(signal.SIGINT, lambda *_: stop.set())
session = zenoh.open(zenoh.Config.from_file(sys.argv[1]))
print("ready", session.info.zid(), flush=True)
stop.wait()
session.close()
