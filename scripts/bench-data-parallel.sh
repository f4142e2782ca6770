#!/usr/bin/env bash
# make bench, section 5: data-parallel training on this machine, side by side in one run:
# 1 process x 2 threads against 2 processes x 1 thread (`avatarposer train --nproc 2`, Gloo over
# localhost), the shipped streaming configuration at batch 128, windows/s of the whole run, the
# all-reduce wait per step, and rank 0's peak RSS and PSS. On the prepared P1 training set when
# it is there (make data/prepared/p1-train.apds: the memory-mapped data is shared between the
# ranks, so PSS counts it half per rank), else on synthetic motion.
# Usage: scripts/bench-data-parallel.sh [ITERATIONS]   (default 30)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/bin}
IT=${1:-30}
DATA=data/prepared/p1-train.apds
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
args=(--config configs/avatarposer-streaming.json --set train.batch=128 --set "train.iterations=$IT"
  --set run.progress=false --set run.val_every=1000000 --set run.checkpoint_every=1000000
  --set run.log_every=10)
if [ -f "$DATA" ]; then
  echo "data: $DATA (memory-mapped), augmentation as the shipped recipe"
  args+=(--set "data.train=$DATA#train" --set data.augment=true --set data.twist_deg=60
    --set data.twist_rate_dps=120 --set loss.w_vel=1)
else
  echo "data: synthetic ($DATA not prepared)"
  args+=(--set data.synthetic=true --set data.synthetic_sequences=64 --set data.synthetic_frames=600)
fi
run() {  # name, extra args...
  local name=$1
  shift
  "$BIN/avatarposer" train "${args[@]}" --set "run.out_dir=$out/$name" "$@" | grep '^trained'
}
one=$(run one --set run.threads=2)
two=$(run two --set run.threads=1 --nproc 2)
wps() { sed -E 's/.* ([0-9.]+) windows\/s.*/\1/' <<<"$1"; }
echo "1 process x 2 threads:   $one"
echo "2 processes x 1 thread:  $two"
awk -v a="$(wps "$one")" -v b="$(wps "$two")" \
  'BEGIN { printf "windows/s: 1x2 %.1f, 2x1 %.1f, ratio 2x1 / 1x2 = %.2f\n", a, b, b / a }'
