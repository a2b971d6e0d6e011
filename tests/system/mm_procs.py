"""Helpers of the multi-machine and replay system tests (test_multimachine*.py, test_replay.py):
binaries, processes with log files that are always stopped, MCAP reading, the reader of an
``mm_observer.py`` process, the default map's goal distance and a test's time bound.

Binaries: ``$FOOTFALL_CONTROLLER`` / ``$FOOTFALL_BRIDGE``, else the release build in
``$CARGO_TARGET_DIR`` (default target/, see README.md)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PYTHON = os.environ.get("FOOTFALL_PYTHON") or str(REPO / ".venv" / "bin" / "python")
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", "target"))


def binary(name: str) -> Path:
    env = os.environ.get(f"FOOTFALL_{name.upper()}")
    if env:
        return Path(env)
    return (REPO / TARGET) / "release" / name


def ensure_binaries() -> tuple[Path, Path]:
    """The controller and bridge binaries, built into ``$CARGO_TARGET_DIR`` (default target/) if
    either is missing."""
    ctl, br = binary("controller"), binary("bridge")
    if not (ctl.exists() and br.exists()):
        subprocess.run(["cargo", "build", "--release", "-p", "controller", "-p", "bridge"], cwd=REPO, check=True)
        ctl, br = binary("controller"), binary("bridge")
    return ctl, br


class Proc:
    """A child process with stdout/stderr in ``log_dir/name.out|err``; ``stop()`` sends SIGTERM,
    then SIGKILL after a grace period. Only this process (by its pid) is signalled."""

    def __init__(self, name: str, cmd: list[str], log_dir: Path, *, stdout_pipe: bool = False):
        self.name, self.cmd = name, [str(c) for c in cmd]
        self.out_path, self.err_path = log_dir / f"{name}.out", log_dir / f"{name}.err"
        self._err = open(self.err_path, "wb")
        self._out = None if stdout_pipe else open(self.out_path, "wb")
        self.proc = subprocess.Popen(
            self.cmd, cwd=REPO, stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if stdout_pipe else self._out, stderr=self._err,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout)

    def stop(self, grace: float = 10.0) -> int:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self._out, self._err):
            if f:
                f.close()
        return self.proc.returncode

    def stdout(self) -> str:
        return self.out_path.read_text(errors="replace") if self.out_path.exists() else ""

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def tail(self, n: int = 2000) -> str:
        return f"--- {self.name} {' '.join(self.cmd)}\n[stdout] {self.stdout()[-n:]}\n[stderr] {self.stderr()[-n:]}"


class Procs:
    """Every process started through it is stopped by ``stop_all`` (reverse order)."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.items: list[Proc] = []

    def start(self, name: str, cmd: list, **kw) -> Proc:
        p = Proc(name, cmd, self.log_dir, **kw)
        self.items.append(p)
        return p

    def stop_all(self) -> None:
        for p in reversed(self.items):
            try:
                p.stop()
            except Exception:  # noqa: BLE001 - keep stopping the others
                pass

    def logs(self) -> str:
        return "\n".join(p.tail() for p in self.items)


def wait_until(pred, timeout: float, step: float = 0.05):
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            return v
        time.sleep(step)


def read_mcap(path: Path) -> tuple[dict, list[tuple[str, int, dict]]]:
    """``({topic: (schema name, schema encoding, message encoding)}, [(topic, log_time, message)])``,
    the messages of the JSON channels; uses the summary if there is one, else a linear scan
    (NonSeekingReader)."""
    from mcap.reader import NonSeekingReader, make_reader

    channels: dict = {}
    messages: list = []
    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            reader.get_summary()
            it = reader.iter_messages(log_time_order=False)
            rows = list(it)
        except Exception:  # noqa: BLE001 - no summary: linear scan
            f.seek(0)
            rows = list(NonSeekingReader(f).iter_messages(log_time_order=False))
    for schema, channel, message in rows:
        channels[channel.topic] = (schema.name if schema else None, schema.encoding if schema else None, channel.message_encoding)
        if channel.message_encoding == "json":  # not the Foxglove scene's protobuf channels
            messages.append((channel.topic, message.log_time, json.loads(message.data)))
    return channels, messages


class Observer:
    """Reads the JSON lines of an ``mm_observer.py`` process."""

    def __init__(self, proc):
        self.proc = proc
        self.items: list[dict] = []
        self.measured: list[dict] = []  # with --measured: the robot's time, every 0.1 s
        self.connected = threading.Event()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        for line in self.proc.proc.stdout:
            line = line.strip()
            if line == b"connected":
                self.connected.set()
            elif line.startswith(b"{"):
                m = json.loads(line)
                with self.lock:
                    (self.measured if "measured_t" in m else self.items).append(m)

    def snapshot(self, since: float = -math.inf) -> list[dict]:
        with self.lock:
            return [m for m in self.items if m["t"] >= since]

    def last(self) -> dict | None:
        with self.lock:
            return self.items[-1] if self.items else None

    def robot_time(self) -> float | None:
        """The newest ``measured`` time seen (``--measured``)."""
        with self.lock:
            return self.measured[-1]["measured_t"] if self.measured else None

    def measured_since(self, since: float = -math.inf) -> list[dict]:
        with self.lock:
            return [m for m in self.measured if m["t"] >= since]

    def wait_measured(self, pred, timeout: float, since: float = -math.inf) -> dict | None:
        """The first ``measured`` line since ``since`` for which ``pred`` holds, within ``timeout``."""
        return _poll(lambda: self.measured_since(since), pred, timeout)

    def wait_for(self, pred, timeout: float, since: float = -math.inf) -> dict | None:
        """The first state line since ``since`` for which ``pred`` holds, within ``timeout``."""
        return _poll(lambda: self.snapshot(since), pred, timeout)


def _poll(lines, pred, timeout: float) -> dict | None:
    """The first of ``lines()`` for which ``pred`` holds, polled every 50 ms until ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        for m in lines():
            if pred(m):
                return m
        if time.monotonic() > deadline:
            return None
        time.sleep(0.05)


def settled(obs, since: float, timeout: float, hold: float = 0.5) -> dict | None:
    """The first state in mode stopping or standing from which the feet stay where they are for
    ``hold`` s: the last step has landed (``mode`` says ``stopping`` from the stop request on,
    while the last steps are walked; a walking double support lasts 0.1 s)."""
    deadline = time.monotonic() + timeout
    while True:
        ms = obs.snapshot(since)
        for i, m in enumerate(ms):
            if m["mode"] not in ("stopping", "standing") or ms[-1]["t"] < m["t"] + hold:
                continue
            window = [n for n in ms[i:] if n["t"] <= m["t"] + hold]
            if all(n["feet"] == m["feet"] and n["mode"] in ("stopping", "standing") for n in window):
                return m
        if time.monotonic() > deadline:
            return None
        time.sleep(0.05)


def speed(m: dict) -> float:
    return math.hypot(m["vx"], m["vy"])


GOAL = (4.0, 0.5)  # config/maps/default.toml


def dist_to_goal(m: dict) -> float:
    """A state's or measured state's CoM distance to the default map's goal."""
    return math.hypot(m["x"] - GOAL[0], m["y"] - GOAL[1])


class Overall(Exception):
    """A system test ran past its time bound."""


def bound(seconds: float, name: str):
    """Raises :class:`Overall` in the main thread after ``seconds`` (SIGALRM); returns the function
    that lifts the bound (call it in the test's ``finally``)."""

    def _alarm(*_):
        raise Overall(f"{name} exceeded {seconds:.0f} s")

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)

    def lift() -> None:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)

    return lift
