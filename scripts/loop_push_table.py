"""Push limits in the loop: `controller run --lockstep --filter` and the MuJoCo robot
(`scripts/robot_loop.py`, one run per probe), with the NMPC open loop and with a feedback
configuration, side by side. Per cell (onset, direction) the largest 0.1 s trunk push after which
the robot has not fallen 3 s later, by bisection between --low and --high.

    .venv/bin/python scripts/loop_push_table.py --out OUT.json [--direction +y --direction -y]
        [--onsets 4.0,4.2,...] [--feedback "--gain 0.1 --set max_error=0.01"] [--jobs 2]

Prints one line per cell as it finishes and a summary (guaranteed = min over onsets, best = max).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
AXIS = {"+x": ("--push-fx", 1.0), "-x": ("--push-fx", -1.0), "+y": ("--push-fy", 1.0), "-y": ("--push-fy", -1.0)}


def survives(extra: list[str], onset: float, direction: str, force: float, settle: float) -> bool:
    flag, sign = AXIS[direction]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.json"
        cmd = [sys.executable, str(REPO / "scripts" / "robot_loop.py"), flag, str(sign * force), "--push-at", str(onset),
               "--duration", str(onset + settle), "--json", str(out)] + extra
        res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
        if not out.is_file():
            raise RuntimeError(f"robot_loop.py wrote no result:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
        return not json.loads(out.read_text())["fallen"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="JSON with every cell")
    p.add_argument("--direction", action="append", choices=sorted(AXIS), help="repeatable (--direction=-y); default +y, -y")
    p.add_argument("--onsets", default="4.0,4.2,4.4,4.6,4.8,5.0,5.2,5.4", help="s, comma-separated")
    p.add_argument("--feedback", default="--gain 0.1 --set max_error=0.01",
                   help="robot_loop.py flags of the feedback column (default: com_gain 0.1, errors above 1 cm refused)")
    p.add_argument("--low", type=float, default=100.0, help="N, assumed survived")
    p.add_argument("--high", type=float, default=220.0, help="N, assumed fallen")
    p.add_argument("--resolution", type=float, default=15.0, help="N")
    p.add_argument("--settle", type=float, default=3.0, help="s after the onset without a fall")
    p.add_argument("--jobs", type=int, default=2, help="loops at once (each is a controller and a robot)")
    a = p.parse_args()
    onsets = [float(v) for v in a.onsets.split(",")]
    modes = {"open loop": [], "feedback": shlex.split(a.feedback)}
    jobs = [(m, d, o) for m in modes for d in (a.direction or ["+y", "-y"]) for o in onsets]
    t0 = time.monotonic()

    def cell(job):
        mode, direction, onset = job
        lo, hi, probes = a.low, a.high, 0
        while hi - lo > a.resolution:
            mid = 0.5 * (lo + hi)
            probes += 1
            lo, hi = (mid, hi) if survives(modes[mode], onset, direction, mid, a.settle) else (lo, mid)
        return dict(mode=mode, direction=direction, onset=onset, survived=lo, failed=hi, probes=probes)

    cells = []
    with ThreadPoolExecutor(a.jobs) as ex:
        for c in ex.map(cell, jobs):
            cells.append(c)
            print(f"  {len(cells)}/{len(jobs)} ({time.monotonic() - t0:.0f} s): {c['mode']}, {c['direction']} at "
                  f"{c['onset']:.2f} s survives {c['survived']:.0f} N", file=sys.stderr, flush=True)
    summary = {}
    for mode in modes:
        for d in sorted({c["direction"] for c in cells}):
            v = [c["survived"] for c in cells if c["mode"] == mode and c["direction"] == d]
            summary.setdefault(mode, {})[d] = dict(guaranteed=min(v), best=max(v))
            print(f"{mode}: {d} guaranteed {min(v):.0f} N, best {max(v):.0f} N")
    a.out.write_text(json.dumps(dict(options=vars(a) | {"out": str(a.out)}, cells=cells, summary=summary,
                                     wall_time=time.monotonic() - t0), indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
