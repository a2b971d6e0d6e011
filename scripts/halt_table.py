"""References cut mid-walk: the MuJoCo robot holding the last reference against the robot's own
halt (`sim/footfall_sim/halt.py`), at cut times over a gait cycle of `forward`. One
`footfall-sim play --cut T [--halt] --hold 3` per cell (two at a time by default); writes
`halt_table.json` and `halt_table.md` into OUT and prints progress.

    .venv/bin/python scripts/halt_table.py --run-dir RUN --out out/halt [--first 4.0] [--cycle 1.6] [--cuts 16]

RUN: a `controller simulate config/scenarios/forward.toml --filter --out RUN` directory.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "sim"))


def one(run_dir: str, t_cut: float, halt: bool) -> dict:
    from footfall_sim.play import PlayOptions, play

    s = play(run_dir, PlayOptions(cut=t_cut, halt=halt, hold=3.0, write_outputs=False))
    return dict(cut=t_cut, halt=halt, fell_at=s["fell_at"], fall_reason=s["fall_reason"],
                cop_in_sole=s["cop_in_sole_fraction"], swing=(s["halt"] or {}).get("swing"),
                touchdown=(s["halt"] or {}).get("touchdown"), end_drift=s["end_drift"]["feet_vs_reference_max"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run-dir", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--first", type=float, default=4.0, help="s, the first cut")
    p.add_argument("--cycle", type=float, default=1.6, help="s, the gait cycle the cuts cover")
    p.add_argument("--cuts", type=int, default=16)
    p.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cuts = [round(a.first + i * a.cycle / a.cuts, 4) for i in range(a.cuts)]
    t0, rows = time.monotonic(), []
    with ProcessPoolExecutor(a.jobs) as ex:
        futs = [ex.submit(one, a.run_dir, t, h) for t in cuts for h in (False, True)]
        for i, f in enumerate(futs):
            rows.append(f.result())
            r = rows[-1]
            print(f"[{i + 1}/{len(futs)}] cut {r['cut']:.3f} s {'halt' if r['halt'] else 'hold'}: "
                  f"{'fell at %.2f s' % r['fell_at'] if r['fell_at'] else 'standing'} ({time.monotonic() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    (out / "halt_table.json").write_text(json.dumps(rows, indent=1) + "\n")
    lines = ["| cut (s) | hold: fell at (s) | halt: swing sole, touchdown after (s) | halt: fell at | halt: CoP in sole | halt: feet vs plan (mm) |",
             "|---|---|---|---|---|---|"]
    for t in cuts:
        ho = next(r for r in rows if r["cut"] == t and not r["halt"])
        ha = next(r for r in rows if r["cut"] == t and r["halt"])
        lines.append(f"| {t:.2f} | {ho['fell_at'] or 'no fall'} | {ha['swing'] or 'double support'}, {ha['touchdown']:.2f} | "
                     f"{ha['fell_at'] or 'no fall'} | {100 * ha['cop_in_sole']:.2f} % | {1000 * ha['end_drift']:.1f} |")
    held = sum(1 for r in rows if not r["halt"] and r["fell_at"] is None)
    halted = sum(1 for r in rows if r["halt"] and r["fell_at"] is None)
    lines.append(f"\nStanding 3 s after the end: hold {held}/{len(cuts)}, halt {halted}/{len(cuts)}.")
    (out / "halt_table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
