#!/usr/bin/env bash
# sononav set-up: idempotent, safe to rerun. Installs what the build needs and wires libtorch.
#
#   1. checks the Rust toolchain (cargo, rustc, rustfmt, clippy);
#   2. creates a project-local Python venv (.venv) with torch==2.11.0 (libtorch for tch 0.24)
#      and numpy, mcap, mcap-ros2-support, scikit-image, cyclonedds (independent readers and
#      peers the tests compare against), and, as root on Debian, the Fast DDS peer's packages;
#   3. writes .cargo/config.toml (git-ignored) so every cargo command finds libtorch
#      (LIBTORCH) and every built binary carries an rpath to torch/lib: nothing to export.
#
# Environment: SONONAV_SKIP_TORCH=1 skips step 2 (builds that do not need tch still work).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
TORCH_VERSION="2.11.0"
say() { printf '[setup] %s\n' "$*"; }

# 1. Rust toolchain.
for tool in cargo rustc; do
    command -v "$tool" >/dev/null || { say "error: $tool not found; install Rust (rustup) first"; exit 1; }
done
if command -v rustup >/dev/null; then
    for comp in rustfmt clippy; do
        if ! rustup component list --installed 2>/dev/null | grep -q "^$comp"; then
            say "installing rustup component $comp"
            rustup component add "$comp"
        fi
    done
fi
say "rust: $(rustc --version)"

# 2. Python venv with torch.
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
    say "creating venv $VENV"
    "$PY" -m venv "$VENV"
fi
if [ "${SONONAV_SKIP_TORCH:-0}" != "1" ]; then
    have="$("$VENV/bin/python" -c 'import torch; print(torch.__version__)' 2>/dev/null || true)"
    if [[ "$have" != "$TORCH_VERSION"* ]]; then
        say "installing torch==$TORCH_VERSION into the venv (about 4.7 GB, with its CUDA runtime libraries)"
        "$VENV/bin/python" -m pip install --quiet --upgrade pip
        "$VENV/bin/python" -m pip install --quiet "torch==$TORCH_VERSION"
    else
        say "torch $have already installed"
    fi
fi
if ! "$VENV/bin/python" -c 'import numpy, mcap, mcap_ros2, skimage, cyclonedds.domain, websockets' 2>/dev/null; then
    say "installing numpy, mcap, mcap-ros2-support, scikit-image, cyclonedds and websockets into the venv (independent test peers)"
    "$VENV/bin/python" -m pip install --quiet numpy mcap mcap-ros2-support scikit-image cyclonedds websockets
fi

# The Fast DDS peer of tests/tests/dds_peers.rs: Debian's Fast DDS 2.9, fastddsgen and g++.
need_apt=()
[ -f /usr/include/fastdds/dds/domain/DomainParticipant.hpp ] || need_apt+=(libfastrtps-dev)
command -v fastddsgen >/dev/null || need_apt+=(fastddsgen)
command -v g++ >/dev/null || need_apt+=(g++)
if [ ${#need_apt[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        say "installing ${need_apt[*]} (Debian packages of the Fast DDS test peer)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null
    else
        say "warning: install ${need_apt[*]} (Debian/Ubuntu: apt-get install ${need_apt[*]}) for the Fast DDS peer test; without them it is SKIPPED (and fails under CI)"
    fi
fi

# 3. Cargo configuration: LIBTORCH and the rpath.
TORCH_DIR="$("$VENV/bin/python" - <<'EOF' 2>/dev/null || true
import importlib.util, os
spec = importlib.util.find_spec("torch")
print(os.path.dirname(spec.origin) if spec else "")
EOF
)"
mkdir -p "$ROOT/.cargo"
CONFIG="$ROOT/.cargo/config.toml"
{
    echo "# Written by launch_scripts/setup.sh; do not edit (rerun setup instead)."
    echo "[env]"
    echo "ROS_AUTOMATIC_DISCOVERY_RANGE = \"LOCALHOST\""
    if [ -n "$TORCH_DIR" ]; then
        echo "LIBTORCH = \"$TORCH_DIR\""
        echo "LIBTORCH_BYPASS_VERSION_CHECK = \"1\""
        echo
        echo "[target.x86_64-unknown-linux-gnu]"
        echo "rustflags = [\"-C\", \"link-arg=-Wl,-rpath,$TORCH_DIR/lib\"]"
    fi
} >"$CONFIG.new"
if ! cmp -s "$CONFIG.new" "$CONFIG" 2>/dev/null; then
    mv "$CONFIG.new" "$CONFIG"
    say "wrote $CONFIG"
else
    rm -f "$CONFIG.new"
fi
if [ -n "$TORCH_DIR" ]; then
    say "libtorch: $TORCH_DIR (rpath baked into built binaries)"
else
    say "libtorch: not installed (SONONAV_SKIP_TORCH=1); crates that need tch will not build"
fi
touch "$VENV/.sononav-setup-done"
say "done"
