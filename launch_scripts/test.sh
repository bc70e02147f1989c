#!/usr/bin/env bash
# The whole sononav test suite: set-up if needed, then format, lints and every test.
# DDS traffic stays on loopback; each test picks its own ROS_DOMAIN_ID (tests/README.md).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

# Idempotent and quick when everything is there; installs whatever is missing.
bash launch_scripts/setup.sh

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOCALHOST_ONLY=1
export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-60}"
export SONONAV_SHARED_DATA="${SONONAV_SHARED_DATA:-$ROOT/../shared/data}"
export PATH="$ROOT/.venv/bin:$PATH"
# One libtorch (OpenMP) thread per test process: nextest runs a test per core, and two
# processes each spinning two OpenMP threads on 2 cores made the two learning tests 339 s
# side by side against 39 s with one thread each (12 s and 27 s alone).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
# A clean CI build gains nothing from incremental caches and pays for writing them.
if [ -n "${CI:-}" ]; then
    export CARGO_INCREMENTAL=0
fi

# Each phase says when it starts, in seconds since this script did (where CI time goes).
phase() { echo "[test +${SECONDS}s] $*"; }
phase "set-up done"
phase "cargo fmt --check"
cargo fmt --all -- --check
phase "cargo clippy --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --quiet -- -D warnings
# `cargo test --workspace` builds every package's binaries, which the integration tests start,
# before it runs any test. A separate `cargo build --bins` compiled them all a second time:
# the tests' dev-dependencies unify other features into shared crates (rustdds and up).
# cargo-nextest, where installed, runs the test binaries side by side (the multi-process DDS
# tests mostly wait on the clock): the same 270 tests in 305 s against 377 s here (2 cores,
# BENCHMARKS.md "Test suite"). It does not run doctests, so those follow.
if cargo nextest --version >/dev/null 2>&1; then
    phase "cargo nextest run (builds the tests, then runs them; then the doctests)"
    cargo nextest run --workspace --no-fail-fast --final-status-level slow "$@"
    phase "cargo test --doc"
    cargo test --workspace --doc --quiet
else
    phase "cargo test (cargo-nextest not installed)"
    cargo test --workspace --no-fail-fast "$@"
fi
phase "all passed"
