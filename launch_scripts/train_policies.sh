#!/usr/bin/env bash
# Trains (or goes on training) the v2 navigation policies of the `cpu` preset, one process per
# view, in the background at the lowest priority, each on one thread. Every run checkpoints
# every 1000 updates (and on SIGINT / SIGTERM) into runs/v2_cpu/<view>_<asr|noasr>[_heading]/checkpoint/
# and resumes from there exactly: run this script again after a stop (or a reboot) and it goes
# on where it was, with the binary it started with (a hard link in the run's folder).
#
#   launch_scripts/train_policies.sh [views...] [--no-asr] [--heading] [--augment] [--extra-subjects=N] [--compact] [--train-seed=N] [--supervised-updates=N] [--dagger=P] [--stop-at=N]
#   (default views: psl psap tsp)
#   tail -f runs/v2_cpu/psl_asr/train.log
#
# --heading: the net also reads the probe's heading from the robot's kinematics, and learns
# the supervised policy's own turns (`--turn-above 0`): the heading says which way is shorter.
# --augment: each training episode is seen through a random look (zoom, depth shift, gain,
# gamma); runs go to <view>_<asr|noasr>[_heading]_aug/.
# --extra-subjects=N: also trains on N further subjects (one volume each, about 0.25 GB of
# memory per volume); runs go to <view>_..._xN/.
# --compact: the bricked volume layout, about 0.12 GB less per volume (runs go to <view>_..._c/).
# --train-seed=N: the trainer's random stream (starts, ε, replay draws, the net's initial
# weights; the config's `seed`), for the spread between runs of one recipe; runs go to
# <view>_..._seedN/. Seed 0 is the default and keeps the plain folder name.
# --supervised-updates=N: a supervised phase of N updates instead of the preset's 2 000; runs
# go to <view>_..._supN/ (models/rl_policy/README.md, "A longer supervised phase").
# --dagger=P: DAgger's roll-in in the supervised phase (from a third of it on, the net's own
# greedy action takes each step with probability P, the labels stay the supervised policy's);
# runs go to <view>_..._dagP/.
# --stop-at=N: stop (checkpointed) once N updates are done; the script resumes it later (a
# resumed run keeps going to the next --stop-at given, or to the end without one).
#
# Snapshots every 500 updates (about 1 MB each): single snapshots swing by several mm, so
# runs are compared by the mean over several (models/rl_policy/README.md).
#
# Stop a run with `kill <pid>` (pids in runs/v2_cpu/*/pid): SIGTERM makes it finish the update in
# progress and write a checkpoint. After a harder stop (SIGKILL, power) at most the updates since its last
# checkpoint are lost, and they are redone the same way.
set -euo pipefail
cd "$(dirname "$0")/.."
views=()
asr=asr
suffix=
aug=
more=
compact=
seed=
sup=
dag=
extra=()
for a in "$@"; do
  case "$a" in
    --no-asr) asr=noasr; extra+=(--no-asr) ;;
    --heading) suffix=_heading; extra+=(--heading --turn-above 0) ;;
    --augment) aug=_aug; extra+=(--augment) ;;
    --extra-subjects=*) more=_x${a#*=}; extra+=(--extra-subjects "${a#*=}") ;;
    --compact) compact=_c; extra+=(--compact) ;;
    --supervised-updates=*) sup=_sup${a#*=}; extra+=(--supervised-updates "${a#*=}") ;;
    --dagger=*) dag=_dag${a#*=}; extra+=(--dagger "${a#*=}") ;;
    --stop-at=*) extra+=(--stop-at "${a#*=}") ;;
    --train-seed=0) ;;  # the default: the plain folder name
    --train-seed=*) seed=_seed${a#*=}; extra+=(--train-seed "${a#*=}") ;;
    *) views+=("$a") ;;
  esac
done
[ ${#views[@]} -eq 0 ] && views=(psl psap tsp)
torch_lib=$(ls -d .venv/lib/python3*/site-packages/torch/lib | head -1)
export LD_LIBRARY_PATH="$PWD/$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" OMP_NUM_THREADS=1
for v in "${views[@]}"; do
  out=runs/v2_cpu/${v}_$asr$suffix$aug$more$compact$sup$dag$seed
  mkdir -p "$out"
  if [ -f "$out/pid" ] && kill -0 "$(cat "$out/pid")" 2>/dev/null; then
    echo "$v: already running (pid $(cat "$out/pid"))"; continue
  fi
  resume=()
  [ -d "$out/checkpoint" ] || [ -d "$out/checkpoint.old" ] && resume=(--resume)
  # The binary a run started with (runs before 2026-12-24 started with runs/bin/sononav).
  bin=$out/sononav
  if [ ! -x "$bin" ] && [ ${#resume[@]} -gt 0 ] && [ -x runs/bin/sononav ]; then
    bin=runs/bin/sononav
  elif [ ! -x "$bin" ]; then
    cargo build --release -p sononav
    ln -f target/release/sononav "$bin" 2>/dev/null || cp target/release/sononav "$bin"
  fi
  nohup nice -n 19 "$bin" train-policy --view "$v" --preset cpu --model v2 "${extra[@]}" \
    --snapshot-every 500 --checkpoint-every 1000 --out "$out" "${resume[@]}" >>"$out/train.log" 2>&1 &
  echo $! >"$out/pid"
  echo "$v: pid $!, ${resume[*]:-new run}, log $out/train.log"
done
