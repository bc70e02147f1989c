#!/usr/bin/env bash
# Trains (or goes on training) the v2 navigation policies of the `cpu` preset, one process per
# view, in the background at the lowest priority, each on one thread. Every run checkpoints
# every 1000 updates (and on SIGINT / SIGTERM) into runs/v2_cpu/<view>_<asr|noasr>/checkpoint/ and resumes from there
# exactly: run this script again after a stop (or a reboot) and it goes on where it was.
#
#   launch_scripts/train_policies.sh [views...] [--no-asr]     (default: psl psap tsp)
#   tail -f runs/v2_cpu/psl_asr/train.log
#
# Stop a run with `kill <pid>` (pids in runs/v2_cpu/*/pid): SIGTERM makes it finish the update in
# progress and write a checkpoint. After a harder stop (SIGKILL, power) at most the updates since its last
# checkpoint are lost, and they are redone the same way.
set -euo pipefail
cd "$(dirname "$0")/.."
views=()
asr=asr
extra=()
for a in "$@"; do
  case "$a" in
    --no-asr) asr=noasr; extra+=(--no-asr) ;;
    *) views+=("$a") ;;
  esac
done
[ ${#views[@]} -eq 0 ] && views=(psl psap tsp)
bin=runs/bin/sononav
if [ ! -x "$bin" ]; then
  cargo build --release -p sononav
  mkdir -p runs/bin && cp target/release/sononav "$bin"
fi
torch_lib=$(ls -d .venv/lib/python3*/site-packages/torch/lib | head -1)
export LD_LIBRARY_PATH="$PWD/$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" OMP_NUM_THREADS=1
for v in "${views[@]}"; do
  out=runs/v2_cpu/${v}_$asr
  mkdir -p "$out"
  if [ -f "$out/pid" ] && kill -0 "$(cat "$out/pid")" 2>/dev/null; then
    echo "$v: already running (pid $(cat "$out/pid"))"; continue
  fi
  resume=()
  [ -d "$out/checkpoint" ] || [ -d "$out/checkpoint.old" ] && resume=(--resume)
  nohup nice -n 19 "$bin" train-policy --view "$v" --preset cpu --model v2 "${extra[@]}" \
    --snapshot-every 2500 --checkpoint-every 1000 --out "$out" "${resume[@]}" >>"$out/train.log" 2>&1 &
  echo $! >"$out/pid"
  echo "$v: pid $!, ${resume[*]:-new run}, log $out/train.log"
done
