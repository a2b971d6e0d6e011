"""Shared fixtures: references made by the real controller binary (no mocks)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from footfall_sim.model import repo_root

ROOT = repo_root()


def controller_binary() -> Path:
    return Path(os.environ.get("FOOTFALL_CONTROLLER", str(ROOT / "target" / "release" / "controller")))


def make_run(tmp_factory, scenario: str, config: str | None = None) -> Path:
    """``controller simulate --filter`` of a shipped scenario, with ``config/<config>.toml`` if given."""
    exe = controller_binary()
    if not exe.is_file() or not os.access(exe, os.X_OK):
        pytest.skip(f"controller binary {exe} not found (build it with `cargo build --release` or set FOOTFALL_CONTROLLER)")
    out = tmp_factory.mktemp(scenario if config is None else f"{config}_{scenario}")
    cmd = [str(exe), "simulate", str(ROOT / "config" / "scenarios" / f"{scenario}.toml"), "--out", str(out), "--filter"]
    if config is not None:
        cmd += ["--config", str(ROOT / "config" / f"{config}.toml")]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"{' '.join(cmd)} failed:\n{res.stdout}\n{res.stderr}"
    for f in ("joints.csv", "trajectory.csv", "steps.csv"):
        assert (out / f).is_file(), f"the controller did not write {f}"
    return out


@pytest.fixture(scope="session")
def forward_run(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory, "forward")


@pytest.fixture(scope="session")
def turn_run(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory, "turn_on_spot")


@pytest.fixture(scope="session")
def talos_forward_run(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory, "forward", config="talos")
