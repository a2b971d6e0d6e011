"""The robot node's streaming reference: keeping only the last 2 s (``Controller.trim``) gives the
same torques as keeping everything, so that a node running for hours keeps a bounded memory and
time per reference message."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from footfall_sim.controller import Controller, ControllerSettings
from footfall_sim.model import ModelOptions, build
from footfall_sim.reference import Reference, Steps, load


def _streaming(nominal, full: Reference) -> Controller:
    nv = nominal.model.nv
    ref = Reference(
        t=full.t[:1], qpos=full.qpos[:1], qvel=full.qvel[:1], qacc=np.zeros((1, nv)), com=np.zeros((1, 3)),
        com_vel=np.zeros((1, 2)), zmp=np.full((1, 2), np.nan), feet={}, support=["auto"],
        steps=Steps(np.zeros(0), [], np.zeros((0, 2)), np.zeros(0)), run_dir=Path("."),
    )
    return Controller(nominal, ref, ControllerSettings())


def test_trimmed_reference_gives_the_same_torques(forward_run):
    nominal = build(ModelOptions())
    full = load(forward_run, nominal)
    kept, trimmed = _streaming(nominal, full), _streaming(nominal, full)
    m = nominal.model
    datas = [mujoco.MjData(m) for _ in range(2)]
    for d in datas:
        d.qpos[:] = full.qpos[0]
        mujoco.mj_forward(m, d)
    dt, chunk, dropped, t = m.opt.timestep, 20, 0, 0.0
    n = int(6.0 / 0.005)  # 6 s of references, 20 samples (0.1 s) per message
    for k in range(1, n, chunk):
        sl = slice(k, min(k + chunk, n))
        for c in (kept, trimmed):
            c.extend(full.t[sl], full.qpos[sl], full.qvel[sl])
        dropped += trimmed.trim(t - 2.0)
        newest = float(full.t[sl.stop - 1])
        while t + dt <= newest - 0.1 + 1e-9:
            taus = []
            for c, d in zip((kept, trimmed), datas):
                mujoco.mj_step1(m, d)
                tau = c.compute(d, t, dt)
                d.ctrl[:] = tau
                mujoco.mj_step2(m, d)
                taus.append(tau)
            assert np.array_equal(taus[0], taus[1]), f"torques differ at t = {t:.3f} s"
            t += dt
    assert dropped > 500, f"only {dropped} samples forgotten"
    assert len(trimmed.ref.t) <= 2.2 / 0.005 + chunk and len(trimmed.tau_ff) == len(trimmed.ref.t)
    assert len(kept.ref.t) == n
