#!/usr/bin/env bash
# Runs every Footfall test on this machine: installs what the tests need (Debian packages when
# root, a Python venv in .venv with the planner, Zenoh, OMPL, MCAP and Pinocchio), then the Rust
# workspace tests (release: the scenario and oracle tests are numeric) and the Python tests,
# which start their own processes on loopback.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

SECONDS=0
step() { printf '\n==> %s (at %d s)\n' "$*" "$SECONDS"; }

if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  missing=""
  # npm, node: Foxglove's published JSON Schemas (@foxglove/schemas) for tests/bridge.
  for cmd in ip:iproute2 ping:iputils-ping openssl:openssl npm:npm node:nodejs; do  # openssl: scripts/make_pki.sh
    command -v "${cmd%%:*}" >/dev/null || missing="$missing ${cmd#*:}"
  done
  # EGL for MuJoCo's offscreen rendering in sim/ (its render test).
  for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing="$missing $pkg"
  done
  if [ -n "$missing" ]; then
    step "apt-get install$missing"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
  fi
fi

# The Python environment installs (mostly downloads) while the Rust steps build; its log is
# .venv-install.log, shown if it fails.
venv_pid=""
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import zenoh, ompl.base, mcap, pinocchio, example_robot_data, jsonschema, pytest, mujoco, footfall_planner, footfall_sim, google.protobuf, websockets' 2>/dev/null; then
  step "Python environment in .venv (in the background)"
  (
    set -e
    python3 -m venv .venv
    .venv/bin/pip install -q --upgrade pip
    .venv/bin/pip install -q "eclipse-zenoh==1.10.2" ompl mcap pytest jsonschema pin example-robot-data numpy matplotlib "mujoco==4.1.0" protobuf websockets
    .venv/bin/pip install -q -e planner -e sim
  ) >.venv-install.log 2>&1 &
  venv_pid=$!
fi
export FOOTFALL_PYTHON="$root/.venv/bin/python"

# Run every suite whatever the first gives, and fail if any failed (pytest's 5, "no tests
# collected", is a failure too).
set +e
step "Formatting (cargo fmt --all --check)"
cargo fmt --all --check
fmt=$?
# Clippy lints the workspace as it builds it: clippy-driver as the workspace's compiler wrapper is
# what `cargo clippy` runs, here on the one release build instead of a separate `check` pass over
# every dependency (the bench targets are built rather than checked: about the same time in all).
# Exported, so every later cargo command finds the same build.
step "Build and lint (clippy --workspace --all-targets -D warnings, release)"
export RUSTC_WORKSPACE_WRAPPER
RUSTC_WORKSPACE_WRAPPER=$(rustup which clippy-driver 2>/dev/null || command -v clippy-driver)
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"  # cargo clippy's encoding of `-D warnings`
if [ -x "$RUSTC_WORKSPACE_WRAPPER" ]; then
  cargo test --release --workspace --all-targets --no-run -q
  clippy=$?
else
  echo "clippy-driver not found (rustup component add clippy)"
  unset RUSTC_WORKSPACE_WRAPPER
  clippy=1
fi
if [ "$clippy" != 0 ]; then
  # A lint (or a build error): the tests still run, with the lints as warnings.
  step "Build without -D warnings, for the tests"
  export CLIPPY_ARGS=""
  cargo test --release --workspace --all-targets --no-run -q
fi
python=0
if [ -n "$venv_pid" ]; then
  step "Waiting for the Python environment"
  if ! wait "$venv_pid"; then
    cat .venv-install.log
    echo "the Python environment failed to install"
    python=1
  fi
fi
if [ ! -f .venv/npm/foxglove-jsonschema.json ]; then
  step "Foxglove JSON Schemas (npm @foxglove/schemas) in .venv/npm"
  (cd tests/bridge && "$FOOTFALL_PYTHON" -c 'import foxglove_messages as m; print(m.install_published_schemas())') || python=1
fi
step "Rust tests (cargo test --release --workspace --no-fail-fast)"
cargo test --release --workspace --no-fail-fast
rust=$?
# The binaries the Rust tests have just built, with the same features (a `-p controller -p bridge`
# build resolves the dependencies' features without the dev-dependencies' and rebuilds zenoh and
# everything above it: about 3 min on 2 cores).
step "Release binaries for the system tests"
cargo test --release --workspace --no-run
target_dir=${CARGO_TARGET_DIR:-target}
case "$target_dir" in /*) ;; *) target_dir="$root/$target_dir" ;; esac
export FOOTFALL_CONTROLLER="$target_dir/release/controller" FOOTFALL_BRIDGE="$target_dir/release/bridge"
# One pytest per suite: each has its own conftest.py, imported by name.
for suite in planner/tests tests/bridge tests/system sim/tests; do
  step "Python tests: $suite"
  .venv/bin/python -m pytest -q --tb=short "$suite" || python=1
done
set -e
echo "fmt: exit $fmt; clippy: exit $clippy; rust tests: exit $rust; python tests: exit $python; $SECONDS s in all"
[ "$fmt" = 0 ] && [ "$clippy" = 0 ] && [ "$rust" = 0 ] && [ "$python" = 0 ]
