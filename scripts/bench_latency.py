"""Command-to-applied latency of the controller node on loopback.

1. Real time: with the robot standing, publish a velocity command stamped with the
   send time and measure until the first `state` whose mode shows the command applied
   (`starting`); then command zero until it stops again, and repeat. This includes the wait for
   the next NMPC iteration (`timing.replan_period`), so expect a spread of about one period.
2. Lockstep: `clock` tick to its `plan/footsteps` (round trip plus one NMPC iteration).

    .venv/bin/python scripts/bench_latency.py [--cycles 40] [--ticks 300] [--port 17695] [--config FILE]
    .venv/bin/python scripts/bench_latency.py --cpu 30 [--config FILE]   # the node's CPU share walking
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import time
from pathlib import Path

from footfall_client import Client, Controller, Lockstep, header


def quantiles(xs: list[float]) -> dict:
    s = sorted(xs)
    q = lambda p: s[min(len(s) - 1, round(p * (len(s) - 1)))]  # noqa: E731
    return {"largest_ms": [round(x * 1e3, 1) for x in s[-5:]], "n": len(s), "p50_ms": q(0.5) * 1e3, "p99_ms": q(0.99) * 1e3, "max_ms": s[-1] * 1e3, "mean_ms": statistics.fmean(s) * 1e3}


def fmt(name: str, r: dict) -> str:
    return f"{name}: n={r['n']} p50 {r['p50_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms, max {r['max_ms']:.1f} ms, mean {r['mean_ms']:.1f} ms; largest {r['largest_ms']}"


def command_latencies(client: Client, rec, cycles: int, pause) -> list[float]:
    """Seconds from each velocity command to the first ``state`` showing it applied (``rec``: the
    client's ``state`` subscription), the robot brought back to ``standing`` between cycles;
    ``pause(k)`` s before cycle ``k`` sets its phase against the iterations."""
    seq = 0
    lat = []
    for k in range(cycles):
        time.sleep(pause(k))
        start = rec.count()
        seq += 1
        sent = time.monotonic()
        client.put("cmd/velocity", {"header": header(seq, stamp=time.time(), frame="base"), "vx": 0.1, "vy": 0.0, "wz": 0.0})
        m = rec.wait_for(lambda m: m["mode"] in ("starting", "walking"), 5.0, start=start)
        if m is None:
            raise RuntimeError("command not applied within 5 s")
        with rec.lock:
            t = next(t for t, x in rec.items[start:] if x is m)
        lat.append(t - sent)
        seq += 1
        client.put("cmd/velocity", {"header": header(seq, stamp=time.time(), frame="base"), "vx": 0.0, "vy": 0.0, "wz": 0.0})
        start = rec.count()
        # From `standing` only: a restart while `stopping` may wait for the generator's own
        # conditions (feet side by side), which is not the node's latency.
        if rec.wait_for(lambda m: m["mode"] == "standing", 30.0, start=start) is None:
            raise RuntimeError("did not stop within 30 s")
    return lat


def real_time(port: int, cycles: int, config: Path | None) -> dict:
    ctl = Controller(port, "--command-timeout", "5", config=config)
    client = Client([ctl.endpoint])
    try:
        client.subscribe("state")
        client.wait_connected()
        client.wait_matching("cmd/velocity")
        rec = client["state"]
        if rec.wait_for(lambda m: True, 10.0) is None:
            raise RuntimeError("no state from the controller")
        return quantiles(command_latencies(client, rec, cycles, lambda k: random.uniform(0.0, 0.1)))
    finally:
        client.close()
        ctl.stop()


def cpu_share(port: int, seconds: float, config: Path | None) -> dict:
    """The controller's CPU time (user + system, all its threads) over wall time while it walks
    in real time at 0.2 m/s, from /proc/<pid>/stat."""
    ctl = Controller(port, "--command-timeout", "5", config=config)
    client = Client([ctl.endpoint])
    tick = os.sysconf("SC_CLK_TCK")

    def cpu() -> float:
        fields = Path(f"/proc/{ctl.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / tick

    try:
        client.subscribe("state")
        client.wait_connected()
        client.wait_matching("cmd/velocity")
        rec = client["state"]
        send = lambda k: client.put("cmd/velocity", {"header": header(k, stamp=time.time(), frame="base"), "vx": 0.2, "vy": 0.0, "wz": 0.0})  # noqa: E731
        send(0)
        if rec.wait_for(lambda m: m["mode"] == "walking", 10.0) is None:
            raise RuntimeError("the robot did not start walking")
        c0, w0, k = cpu(), time.monotonic(), 1
        while time.monotonic() - w0 < seconds:
            time.sleep(0.25)
            send(k)
            k += 1
        c1, w1 = cpu(), time.monotonic()
        return {"cpu_s": c1 - c0, "wall_s": w1 - w0, "share": (c1 - c0) / (w1 - w0)}
    finally:
        client.close()
        ctl.stop()


def lockstep(port: int, ticks: int) -> dict:
    ctl = Controller(port, "--lockstep")
    client = Client([ctl.endpoint])
    try:
        client.subscribe("plan/footsteps")
        client.wait_connected()
        client.wait_matching("cmd/velocity")
        step = Lockstep(client)
        rtt = []
        for i in range(ticks):
            if i % 5 == 0:
                client.put("cmd/velocity", {"header": header(i, frame="base"), "vx": 0.2, "vy": 0.0, "wz": 0.1})
            t = time.monotonic()
            step.tick()
            rtt.append(time.monotonic() - t)
        return quantiles(rtt[10:])
    finally:
        client.close()
        ctl.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cycles", type=int, default=40, help="start/stop cycles in real time")
    p.add_argument("--ticks", type=int, default=300, help="lockstep ticks")
    p.add_argument("--port", type=int, default=17695, help="controller port (the lockstep one uses the next)")
    p.add_argument("--config", type=Path, help="the controller's settings (default config/hrp2.toml), e.g. with "
                   "timing.replan_period = 0.005")
    p.add_argument("--cpu", type=float, metavar="SECONDS", help="only measure the controller's CPU share "
                   "while walking for this long (real time)")
    args = p.parse_args(argv)
    print("load average before: %.2f %.2f %.2f" % os.getloadavg(), flush=True)
    if args.cpu:
        r = cpu_share(args.port, args.cpu, args.config)
        print(f"controller CPU while walking: {r['cpu_s']:.2f} s over {r['wall_s']:.1f} s wall = "
              f"{100 * r['share']:.1f} % of one core")
        return 0
    rt = real_time(args.port, args.cycles, args.config)
    print(fmt("command -> applied (real time, state mode)", rt), flush=True)
    ls = lockstep(args.port + 1, args.ticks)
    print(fmt("clock tick -> footstep plan (lockstep round trip)", ls))
    return 0


if __name__ == "__main__":
    sys.exit(main())
