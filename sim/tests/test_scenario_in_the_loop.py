"""A scenario in the loop: experiment A's command and obstacle go over Zenoh to `controller run
--lockstep --filter`, whose joint references walk the MuJoCo robot (`footfall-sim robot --lockstep`)
around the obstacle (`scripts/robot_loop.py --scenario`)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CONTROLLER = os.environ.get("FOOTFALL_CONTROLLER", str(REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "controller"))


@pytest.mark.skipif(not Path(CONTROLLER).exists(), reason="needs the controller binary (FOOTFALL_CONTROLLER)")
def test_experiment_a_in_the_loop_goes_around_the_obstacle(tmp_path):
    out = tmp_path / "a.json"
    # 14 s: the keep-out circle (0.23 + 0.4 m about x = 1.5) is met from about 4 s on.
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "robot_loop.py"), "--scenario",
                        str(REPO / "config" / "scenarios" / "experiment_a.toml"), "--duration", "14", "--json", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=REPO)
    assert out.exists(), r.stdout[-2000:] + r.stderr[-2000:]
    res = json.loads(out.read_text())
    print(res)
    assert not res["fallen"] and res["controller_fallen_at"] is None
    assert res["sim_time"] == pytest.approx(14.0, abs=0.01)
    assert res["steps_landed"] >= 14 and res["steps_taken"] == res["steps_landed"]
    assert res["min_step_clearance_to_keep_out"] is not None and res["min_step_clearance_to_keep_out"] >= -1e-9  # on the circle: the constraint is active
    # The walk went around: the closest landed step is within 0.25 m of the keep-out circle.
    assert res["min_step_clearance_to_keep_out"] < 0.25
    assert res["cop_in_sole_fraction"] >= 0.99 and res["cop_vs_zmp_rms"] < 0.015
    assert res["end_drift_feet"] < 0.05
    assert res["passes"]
