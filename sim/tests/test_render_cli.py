import json
import os
import subprocess
import sys

import pytest

from footfall_sim.render import gl_available


def test_cli_play_short_run(forward_run, tmp_path):
    cmd = [sys.executable, "-m", "footfall_sim.cli", "play", "--run-dir", str(forward_run), "--out", str(tmp_path),
           "--duration", "2.0", "--quiet"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "walked" in res.stdout
    s = json.loads((tmp_path / "sim_summary.json").read_text())
    assert s["walked"] and s["sim_time"] == pytest.approx(2.0)
    assert s["steps"]["planned"] == s["steps"]["taken"] == 1


def test_cli_rejects_a_bad_push(forward_run, tmp_path):
    cmd = [sys.executable, "-m", "footfall_sim.cli", "play", "--run-dir", str(forward_run), "--push", "1,2,3"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "t,fx,fy,duration" in res.stderr


def test_render_strip(forward_run, tmp_path):
    ok, why = gl_available()
    if not ok:
        pytest.skip(why)
    from footfall_sim.play import PlayOptions, play

    png = tmp_path / "strip.png"
    play(forward_run, PlayOptions(duration=3.0, render=png, render_frames=4, render_size=(160, 120)), out_dir=tmp_path)
    import matplotlib.image as mpimg

    img = mpimg.imread(str(png))
    assert img.shape[0] == 120 and img.shape[1] == 4 * 160 + 3 * 4
    # not a blank image: the robot and the floor differ
    assert img[..., :3].std() > 0.05


def test_model_cli_writes_mjcf(tmp_path):
    out = tmp_path / "hrp2.xml"
    res = subprocess.run([sys.executable, "-m", "footfall_sim.cli", "model", "--out", str(out)],
                         capture_output=True, text=True, timeout=120, env={**os.environ})
    assert res.returncode == 0, res.stderr
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 28 and abs(sum(m.body_mass) - 57.7) < 0.05
