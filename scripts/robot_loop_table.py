"""The walks of the robot-in-the-loop issue in MuJoCo, lockstep, default stabiliser: forward 20 s,
experiments A and B, the long sequence; each nominal, at friction 0.5 and with the simulated
trunk's CoM 2 cm off the controller's model. Runs `scripts/robot_loop.py` for each (two at a time
by default), writes one JSON per run and `table.md` into OUT, prints progress.

    .venv/bin/python scripts/robot_loop_table.py --out out/robot_loop [--jobs 2] [--reuse]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WALKS = [
    ("forward 20 s", ["--scenario", "config/scenarios/forward.toml", "--duration", "20"]),
    ("experiment A", ["--scenario", "config/scenarios/experiment_a.toml"]),
    ("experiment B", ["--scenario", "config/scenarios/experiment_b.toml"]),
    ("long sequence", ["--scenario", "config/scenarios/long_sequence.toml"]),
]
CONDITIONS = [("nominal", []), ("friction 0.5", ["--friction", "0.5"]), ("CoM +2 cm", ["--com-offset", "0.02"])]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=REPO / "out" / "robot_loop")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--reuse", action="store_true", help="keep the results already in OUT, run only the missing ones")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    runs = [(w, c, wa + ca) for c, ca in CONDITIONS for w, wa in WALKS]
    start = time.monotonic()
    done = 0

    def one(run):
        nonlocal done
        walk, cond, args = run
        path = a.out / f"{walk}-{cond}.json".replace(" ", "_").replace("+", "p")
        if a.reuse and path.exists():
            done += 1
            return walk, cond, json.loads(path.read_text())
        r = subprocess.run([sys.executable, str(REPO / "scripts" / "robot_loop.py"), *args, "--json", str(path)],
                           capture_output=True, text=True, cwd=REPO)
        done += 1
        result = json.loads(path.read_text()) if path.exists() else None
        verdict = "no result" if result is None else ("passes" if result["passes"] else "FAILS")
        print(f"[{done}/{len(runs)}, {time.monotonic() - start:.0f} s] {walk}, {cond}: {verdict}", flush=True)
        if result is None:
            print(r.stdout[-2000:] + r.stderr[-2000:], file=sys.stderr)
        return walk, cond, result

    with ThreadPoolExecutor(a.jobs) as pool:
        results = list(pool.map(one, runs))
    rows = ["| walk | condition | fell | steps taken | end drift (mm) | CoP in sole | CoP vs ZMP RMS (mm) | CoM vs NMPC RMS / max (mm) | keep-out clearance (m) | passes |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for walk, cond, r in results:
        if r is None:
            rows.append(f"| {walk} | {cond} | no result | | | | | | | no |")
            continue
        clear = "" if r["min_step_clearance_to_keep_out"] is None else f"{r['min_step_clearance_to_keep_out']:.3f}"
        rows.append(
            f"| {walk} | {cond} | {r['fell_at'] or 'no'} | {r['steps_taken']}/{r['steps_landed']} | {r['end_drift_feet'] * 1e3:.1f} "
            f"| {r['cop_in_sole_fraction'] * 100:.2f} % | {r['cop_vs_zmp_rms'] * 1e3:.1f} "
            f"| {r['com_tracking_rms'] * 1e3:.1f} / {r['com_tracking_max'] * 1e3:.1f} | {clear} | {'yes' if r['passes'] else 'no'} |")
    (a.out / "table.md").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))
    return 0 if all(r and r["passes"] for _, _, r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
