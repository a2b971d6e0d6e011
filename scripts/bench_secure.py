"""The secure profile's cost: QUIC with mutual TLS and access control against plain TCP, in the same run.

On loopback, each profile in turn: a router (a Python session in router mode, like
tests/system/mm_router.py), the controller and the bench's sessions as its clients (two hops each
way, as on several machines). Secure: scripts/make_pki.sh in a temporary directory and the
config/zenoh/secure/ configs, each session with its identity (operator: velocity commands; sim:
the clock; controller: the blasted states; recorder: bridge record).

1. Command to applied (real time): as scripts/bench_latency.py, a velocity command to the first
   `state` in mode starting (includes the wait for the next NMPC iteration, up to one
   `timing.replan_period`).
2. Lockstep round trip: `clock` tick to its `plan/footsteps` (transport plus one iteration).
3. Recorder throughput: a publisher puts ``--messages`` copies of a real `state` message
   (reliable, blocking congestion control) as fast as it can; `bridge record` records them; the
   rate is messages over the span of their MCAP log times.

    .venv/bin/python scripts/bench_secure.py [--cycles 30] [--ticks 300] [--messages 20000] [--config FILE]

Binaries: $FOOTFALL_CONTROLLER, $FOOTFALL_BRIDGE, else $CARGO_TARGET_DIR (default target/)/release.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from bench_latency import command_latencies, fmt, quantiles
from footfall_client import REPO, Client, Lockstep, controller_binary, header

PYTHON = sys.executable


def bridge_binary() -> Path:
    env = os.environ.get("FOOTFALL_BRIDGE")
    return Path(env) if env else REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "bridge"


class Profile:
    """A router on 127.0.0.1:``port`` and the configs of its clients."""

    def __init__(self, name: str, port: int, tmp: Path):
        self.name, self.port, self.tmp = name, port, tmp
        self.endpoint = f"{'quic' if name == 'secure' else 'tcp'}/127.0.0.1:{port}"
        if name == "secure":
            subprocess.run([str(REPO / "scripts" / "make_pki.sh"), str(tmp / "pki"), "127.0.0.1"], check=True, capture_output=True)
            text = (tmp / "pki" / "zenoh" / "router.json5").read_text().replace("quic/0.0.0.0:7447", self.endpoint)
        else:
            text = json.dumps({"mode": "router", "listen": {"endpoints": [self.endpoint]}, "scouting": {"multicast": {"enabled": False}}})
        self.router_conf = tmp / f"router-{name}.json5"
        self.router_conf.write_text(text)
        self.router = subprocess.Popen([PYTHON, str(REPO / "tests/system/mm_router.py"), str(self.router_conf)],
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        if not self.router.stdout.readline().startswith("ready"):
            raise RuntimeError(f"{name} router did not start")

    def args(self, identity: str) -> list[str]:
        """Zenoh flags of a Rust node with ``identity``."""
        if self.name == "secure":
            return ["--zenoh", str(self.tmp / "pki" / "zenoh" / f"{identity}.json5"), "--connect", self.endpoint]
        return ["--mode", "client", "--connect", self.endpoint, "--no-multicast-scouting"]

    def client(self, identity: str) -> Client:
        """A footfall_client.Client of the router with ``identity`` (secure: its config file)."""
        if self.name == "secure":
            return Client([self.endpoint], config=self.tmp / "pki" / "zenoh" / f"{identity}.json5")
        return Client([self.endpoint], mode="client")

    def controller(self, *extra: str, config: Path | None) -> subprocess.Popen:
        log = open(self.tmp / f"controller-{self.name}.err", "ab")
        return subprocess.Popen([str(controller_binary()), "run", "--config", str(config or REPO / "config/hrp2.toml"),
                                 *self.args("controller"), *extra], stdout=subprocess.DEVNULL, stderr=log)

    def close(self) -> None:
        self.router.terminate()
        self.router.wait(10)


def stop(p: subprocess.Popen) -> None:
    p.terminate()
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


def real_time(prof: Profile, cycles: int, config: Path | None) -> dict:
    ctl = prof.controller("--command-timeout", "5", config=config)
    op = prof.client("operator")
    try:
        op.subscribe("state")
        op.wait_connected()
        op.wait_matching("cmd/velocity")
        rec = op["state"]
        if rec.wait_for(lambda m: True, 15.0) is None:
            raise RuntimeError("no state from the controller")
        return quantiles(command_latencies(op, rec, cycles, lambda k: 0.05 + 0.1 * (2 * k % 7) / 7))
    finally:
        op.close()
        stop(ctl)


def lockstep(prof: Profile, ticks: int) -> dict:
    ctl = prof.controller("--lockstep", config=None)
    sim, op = prof.client("sim"), prof.client("operator")
    try:
        sim.subscribe("plan/footsteps")
        sim.wait_connected()
        op.wait_connected()
        op.wait_matching("cmd/velocity")
        step = Lockstep(sim)
        rtt = []
        for i in range(ticks):
            if i % 5 == 0:
                op.put("cmd/velocity", {"header": header(i, frame="base"), "vx": 0.2, "vy": 0.0, "wz": 0.1})
                time.sleep(0.002)
            t = time.monotonic()
            step.tick()
            rtt.append(time.monotonic() - t)
        return quantiles(rtt[10:])
    finally:
        sim.close()
        op.close()
        stop(ctl)


STATE = json.dumps({"header": header(0, 1.0), "t": 1.0, "com": {"x": 0.1, "y": 0.0, "z": 0.814, "vx": 0.2, "vy": 0.01, "ax": 0.0, "ay": 0.0},
                    "cop": {"x": 0.1, "y": -0.01}, "left_foot": {"x": 0.0, "y": 0.1, "z": 0.0, "yaw": 0.0},
                    "right_foot": {"x": 0.2, "y": -0.1, "z": 0.03, "yaw": 0.0}, "support": "left", "mode": "walking"})


def throughput(prof: Profile, n: int) -> dict:
    out = prof.tmp / f"throughput-{prof.name}.mcap"
    rec = subprocess.Popen([str(bridge_binary()), "record", "--out", str(out), "--key", "footfall/bench/**", *prof.args("recorder")],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    pub_c = prof.client("controller")
    try:
        pub = pub_c.session.declare_publisher("footfall/bench/state", encoding=zenoh.Encoding.APPLICATION_JSON,
                                      congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
        deadline = time.monotonic() + 20
        while not pub.matching_status.matching:
            if time.monotonic() > deadline:
                raise RuntimeError("the recorder did not subscribe")
            time.sleep(0.02)
        time.sleep(0.5)
        payload = STATE.encode()
        t0 = time.monotonic()
        for _ in range(n):
            pub.put(payload)
        sent_s = time.monotonic() - t0
        time.sleep(2.0)
    finally:
        pub_c.close()
        rec.terminate()
        rec.wait(30)
    from mcap.reader import make_reader

    with open(out, "rb") as f:
        # The recorder also writes each state's Foxglove transform (/footfall/bench/tf): not counted.
        times = [m.log_time for _, ch, m in make_reader(f).iter_messages() if ch.topic == "footfall/bench/state"]
    span = (max(times) - min(times)) * 1e-9 if len(times) > 1 else float("nan")
    return {"sent": n, "recorded": len(times), "bytes": len(payload), "publish_s": sent_s, "span_s": span,
            "rate": len(times) / span if span else float("nan")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cycles", type=int, default=30, help="start/stop cycles in real time, per profile")
    p.add_argument("--ticks", type=int, default=300, help="lockstep ticks, per profile")
    p.add_argument("--messages", type=int, default=20000, help="messages for the recorder throughput, per profile")
    p.add_argument("--port", type=int, default=17680, help="the TCP router's port (secure: the next, UDP)")
    p.add_argument("--config", type=Path, help="the controller's settings for the real-time part (default config/hrp2.toml)")
    p.add_argument("--only", choices=["latency", "lockstep", "throughput"], action="append", help="run only these parts")
    args = p.parse_args(argv)
    parts = args.only or ["latency", "lockstep", "throughput"]
    print("load average before: %.2f %.2f %.2f; %d CPUs" % (*os.getloadavg(), os.cpu_count()), flush=True)
    with tempfile.TemporaryDirectory(prefix="footfall-bench-secure-") as d:
        profiles = [Profile("tcp", args.port, Path(d)), Profile("secure", args.port + 1, Path(d))]
        try:
            # Part by part, TCP then secure: the two see the same load.
            for prof in profiles if "latency" in parts else []:
                print(fmt(f"{prof.name}: command -> applied (real time, state mode)", real_time(prof, args.cycles, args.config)), flush=True)
            for prof in profiles if "lockstep" in parts else []:
                print(fmt(f"{prof.name}: clock tick -> footstep plan (lockstep round trip)", lockstep(prof, args.ticks)), flush=True)
            for prof in profiles if "throughput" in parts else []:
                r = throughput(prof, args.messages)
                print(f"{prof.name}: recorder throughput: {r['recorded']} of {r['sent']} messages of {r['bytes']} B recorded, "
                      f"{r['rate']:.0f} msg/s ({r['rate'] * r['bytes'] / 1e6:.2f} MB/s) over {r['span_s']:.2f} s; "
                      f"publisher {r['sent'] / r['publish_s']:.0f} msg/s", flush=True)
        finally:
            for prof in profiles:
                prof.close()
    print("load average after: %.2f %.2f %.2f" % os.getloadavg())
    return 0


if __name__ == "__main__":
    sys.exit(main())
