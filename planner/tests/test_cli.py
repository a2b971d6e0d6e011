import json
import subprocess
import sys

import pytest

from footfall_planner.cli import build_parser, main, planner_config, zenoh_config

from conftest import MAPS_DIR, REPO
from test_node import PLANNER_DIR


def test_zenoh_flags_build_the_session_config():
    args = build_parser().parse_args(
        ["--mode", "client", "-e", "tcp/127.0.0.1:17598", "-e", "tcp/127.0.0.1:17599", "-l", "tcp/127.0.0.1:17597", "--no-multicast-scouting"]
    )
    conf = zenoh_config(args)
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17598", "tcp/127.0.0.1:17599"]
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:17597"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("timestamping/enabled")) is True


def test_zenoh_config_file_then_flags(tmp_path):
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } }, connect: { endpoints: ["tcp/127.0.0.1:17596"] } }')
    conf = zenoh_config(build_parser().parse_args(["--zenoh", str(path), "--mode", "router"]))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:17596"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


def test_planning_flags():
    config = planner_config(build_parser().parse_args(["--footprint", "0.3", "--margin", "0.2", "--seed", "9", "--stray", "0.7"]))
    assert (config.footprint_radius, config.margin, config.seed, config.stray_threshold) == (0.3, 0.2, 9, 0.7)


def test_plan_once_prints_a_valid_waypoints_message(schemas):
    cmd = [sys.executable, "-m", "footfall_planner", "--map", str(MAPS_DIR / "narrow_passage.toml"), "--plan-once", "--seed", "3"]
    runs = [subprocess.run(cmd, cwd=REPO, env={"PYTHONPATH": str(PLANNER_DIR)}, capture_output=True, text=True, timeout=60) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr
    message = json.loads(runs[0].stdout)
    schemas.validate("waypoints", message)
    assert message["waypoints"][-1] == {"x": 4.0, "y": 1.5, "yaw": 1.5708}
    assert json.loads(runs[1].stdout)["waypoints"] == message["waypoints"]


@pytest.mark.parametrize(
    "argv, text",
    [
        (["--map", "config/maps/nonexistent.toml"], "nonexistent.toml"),
        (["--schemas", "/nonexistent"], "schema file"),
        (["--map-goal"], "--map-goal needs"),
        (["--plan-once"], "--plan-once needs --map"),
        (["--map", str(MAPS_DIR / "default.toml"), "--plan-once", "--goal", "1.2", "0.1", "0"], "planning failed"),
    ],
)
def test_usage_errors_exit_non_zero(argv, text, caplog):
    assert main(argv) != 0
    assert text in caplog.text
