#!/usr/bin/env bash
# Makes bags/sim_probe_small_phantom.mcap: 3 s of the sim_probe node (default small phantom,
# probe upright over the middle of the patient, 10 Hz) with the confidence_map node running
# live on its images, recorded by `sononav bag record`. Loopback DDS only.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_LOCALHOST_ONLY=1 ROS_DISTRO=jazzy
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-68}"
cargo build --release -q -p sononav -p sim_probe -p confidence_map
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
target/release/sononav phantom --size small --out "$tmp/ph" >/dev/null
target/release/sim_probe --ros-args -p "volume:=$tmp/ph/phantom.mha" -p rate_hz:=10.0 2>"$tmp/sim.log" &
sim=$!
target/release/confidence_map --ros-args -r /us/image:=/us/image_raw 2>"$tmp/conf.log" &
conf=$!
sleep 2
out=bags/sim_probe_small_phantom.mcap
target/release/sononav bag record -o "$out" /us/image_raw /probe/pose /us/confidence /us/confidence_roi --duration 3
kill -INT "$sim" "$conf"
wait "$sim" "$conf" || true
target/release/sononav bag info "$out"
