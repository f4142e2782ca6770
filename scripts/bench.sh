#!/usr/bin/env bash
# make bench: the speed figures of the project, each measured side by side in one run.
#  1. the runtime network on one core (paper model, streaming variant) at f32, bf16 and int8,
#     one user and 1..256 users per batched step, against libtorch's forward of the same
#     network, FLOPs per frame and the fraction of the core's peak at each precision, and a
#     closing summary of the rates and ratios;
#  2. the IK solvers (time per frame, wrist error);
#  3. training throughput of both variants with libtorch's and oneDNN's sgemm rates;
#  4. the whole pipeline (features, network, FK, IK) per frame on a real take;
#  5. data-parallel training: 1 process x 2 threads against 2 processes x 1 thread
#     (scripts/bench-data-parallel.sh, REPS times);
#  6. start-up: `avatarposer --version` and `inspect` (no libtorch), and the trainer binary's
#     --version (the one that links libtorch), best, median and range of 20 runs, with their
#     peak memory;
#  7. the runtime in WebAssembly (make web) in node and headless Chromium against the native one, the shipped
#     model on one core: the network step and the engine's frame at f32 and int8, and the ratio;
#  8. the ONNX export (avatarposer onnx, docs/onnx.md) in onnxruntime (node, one thread) against
#     our engine: the full window and the streaming step, ms per model frame, and the ratios.
# Sections 1-5 run each figure REPS times (default 3; a figure of a busy machine moves by 15%
# between runs minutes apart) and report the median and the range [min..max]: the benchmarks'
# own table (bench/bench_main.h: Google Benchmark's aggregates in place of the runs, then the
# median [min..max] of every figure), bench_runtime's closing summary, and the lines that close
# sections 4 and 5; section 6 adds the median and range of its 20 runs to the best.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/bin}
MODEL=${MODEL:-models/avatarposer.safetensors}
REPS=${REPS:-3}
spread() {  # numbers on stdin -> "median [min..max]" (format $1)
  sort -g | awk -v f="$1" '{ v[NR] = $1 } END {
    m = NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2
    printf f " [" f ".." f "]", m, v[1], v[NR] }'
}
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo
echo "== 1. runtime network (one core), f32 / bf16 / int8, one and many users, vs libtorch"
taskset -c 0 "$BIN/bench_runtime" --benchmark_min_time=0.3 --benchmark_repetitions="$REPS"
echo
echo "== 2. IK"
taskset -c 0 "$BIN/bench_ik" --benchmark_repetitions="$REPS"
if [ -x "$BIN/bench_train" ]; then
  echo
  echo "== 3. training throughput (windows/s) and BLAS rates"
  AP_BENCH_THREADS=${AP_BENCH_THREADS:-1} "$BIN/bench_train" --benchmark_filter='TrainStep.*/1/|Sgemm|Mm' \
    --benchmark_repetitions="$REPS"
fi
if [ -f "$MODEL" ]; then
  echo
  echo "== 4. whole pipeline on a real take (assimp-testmodels 01_01.bvh), $REPS runs"
  take_dir=$(mktemp -d)
  per_frame=""
  for _ in $(seq "$REPS"); do
    line=$(taskset -c 0 "$BIN/avatarposer" run --model "$MODEL" \
      --input /usr/share/assimp/models/BVH/01_01.bvh --out "$take_dir/bench.bvh" | sed -n 1p)
    echo "  $line"
    per_frame+=$(sed -E 's/.*; ([0-9.]+) us per model frame.*/\1/' <<<"$line")$'\n'
  done
  rm -rf "$take_dir"
  echo "  us per model frame: $(printf '%s' "$per_frame" | spread '%.1f')"
fi
if [ -x "$BIN/bench_train" ]; then
  echo
  echo "== 5. data-parallel training, 1 process x 2 threads vs 2 processes x 1 thread, $REPS runs"
  dp=""
  for _ in $(seq "$REPS"); do
    run_out=$(BIN="$BIN" bash scripts/bench-data-parallel.sh)
    sed 's/^/  /' <<<"$run_out"
    # "windows/s: 1x2 A, 2x1 B, ratio 2x1 / 1x2 = R" -> "A B R"
    dp+=$(sed -n 's/^windows\/s: 1x2 \([0-9.]*\), 2x1 \([0-9.]*\), .* = \([0-9.]*\)$/\1 \2 \3/p' <<<"$run_out")$'\n'
  done
  echo "  windows/s 1x2 $(awk 'NF { print $1 }' <<<"$dp" | spread '%.1f')," \
    "2x1 $(awk 'NF { print $2 }' <<<"$dp" | spread '%.1f')," \
    "ratio 2x1 / 1x2 $(awk 'NF { print $3 }' <<<"$dp" | spread '%.2f')"
fi
echo
echo "== 6. start-up (best, then median [min..max] of 20; only avatarposer-train links libtorch)"
startup() {  # label, command...: the wall times of 20 runs and the peak RSS of the last
  local label=$1 best=999999 t0 t1 ms rss all=""
  shift
  for _ in $(seq 20); do
    t0=$(date +%s%N)
    "$@" >/dev/null 2>&1 || true
    t1=$(date +%s%N)
    ms=$(( (t1 - t0) / 1000 ))
    [ "$ms" -lt "$best" ] && best=$ms
    all+="$(awk -v us="$ms" 'BEGIN { print us / 1000 }')"$'\n'
  done
  local tmp
  tmp=$(mktemp)
  /usr/bin/time -f '%M' -o "$tmp" "$@" >/dev/null 2>&1 || true
  rss=$(tail -1 "$tmp")
  rm -f "$tmp"
  printf '  %-44s %8.1f ms  %6d KB peak RSS  (%s ms)\n' "$label" \
    "$(awk -v us="$best" 'BEGIN { print us / 1000 }')" "$rss" "$(printf '%s' "$all" | spread '%.1f')"
}
startup "avatarposer --version" "$BIN/avatarposer" --version
startup "avatarposer inspect 01_01.bvh" "$BIN/avatarposer" inspect /usr/share/assimp/models/BVH/01_01.bvh
if [ -x "$BIN/avatarposer-train" ]; then
  startup "avatarposer-train --version (libtorch)" "$BIN/avatarposer-train" --version
fi
echo
echo "== 7. the runtime in WebAssembly (node and headless Chromium, one core) vs native, $MODEL, ms per model frame"
WEB=${WEB:-build-web}
if [ ! -f "$WEB/avatarposer.mjs" ] || [ ! -f "$WEB/bench.mjs" ] || [ ! -f "$WEB/bench.html" ]; then
  echo "  $WEB/avatarposer.mjs, bench.mjs or bench.html is missing: run make web first"
else
  # web/wasm/network_step.cc natively, web/wasm/bench.mjs in node and in Chromium (bench.html,
  # served by python3's http.server, driven by tests/viewer/cdp.js): the same steps, best of 5.
  native=$(taskset -c 0 "$BIN/web_network_step" "$MODEL")
  wasm=$(taskset -c 0 node --no-experimental-fetch "$WEB/bench.mjs" "$MODEL")
  port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  python3 -m http.server --bind 127.0.0.1 --directory "$WEB" "$port" >/dev/null 2>&1 &
  http=$!
  sleep 1
  shot=$(mktemp --suffix=.png)
  # "title: ok network-step f32 MS int8 MS engine-frame f32 MS int8 MS"
  chromium=$(taskset -c 0 node tests/viewer/cdp.js --timeout 170 "http://127.0.0.1:$port/bench.html" "$shot" |
    sed -n 's/^title: ok //p' | awk '{ print "wasm", $1, $2, $3; print "wasm", $1, $4, $5;
      print "wasm", $6, $7, $8; print "wasm", $6, $9, $10 }')
  kill "$http" 2>/dev/null || true
  rm -f "$shot"
  printf '  %-22s %10s %10s %8s %10s %8s\n' "" "native" "node" "ratio" "chromium" "ratio"
  for what in network-step engine-frame; do
    for p in f32 int8; do
      n=$(awk -v w="$what" -v p="$p" '$2 == w && $3 == p { print $4 }' <<<"$native")
      m=$(awk -v w="$what" -v p="$p" '$2 == w && $3 == p { print $4 }' <<<"$wasm")
      c=$(awk -v w="$what" -v p="$p" '$2 == w && $3 == p { print $4 }' <<<"$chromium")
      printf '  %-22s %7.3f ms %7.3f ms %7.2fx %7.3f ms %7.2fx\n' "$what $p" "$n" "$m" \
        "$(awk -v a="$m" -v b="$n" 'BEGIN { print a / b }')" "${c:-0}" \
        "$(awk -v a="${c:-0}" -v b="$n" 'BEGIN { print a / b }')"
    done
  done
  echo "  goal: <= 0.5 ms per model frame (the engine frame at the page's f32) on one core of this machine"
fi
echo
echo "== 8. ONNX export in onnxruntime (node, intra_op 1) vs our engine, $MODEL, ms per model frame"
ORT=tools/onnxruntime/node_modules
PY=""
for p in python3 /usr/bin/python3; do
  if "$p" -c "import torch, onnx" 2>/dev/null; then PY=$p && break; fi
done
if [ ! -x "$BIN/onnx_reference" ] || [ ! -d "$ORT/onnxruntime-node" ] || [ -z "$PY" ]; then
  echo "  needs $BIN/onnx_reference, $ORT (scripts/install-deps.sh) and python3 with torch and onnx"
else
  # The same take's frames for both (onnx_reference dump), the graphs of `avatarposer onnx`, and
  # graphs that compute nothing between the same inputs and outputs: node's floor per call.
  onnx_dir=$(mktemp -d)
  "$BIN/onnx_reference" dump "$MODEL" "$onnx_dir" >/dev/null
  AVATARPOSER_PYTHON=$PY "$BIN/avatarposer" onnx "$MODEL" "$onnx_dir/full.onnx" >/dev/null
  AVATARPOSER_PYTHON=$PY "$BIN/avatarposer" onnx "$MODEL" "$onnx_dir/step.onnx" --streaming >/dev/null
  "$PY" tests/onnx/io_only_graph.py "$onnx_dir"
  # Three rounds, ours and onnxruntime in turn, the best of each (a busy machine varies).
  ours="" ort=""
  for round in 1 2 3; do
    ours+=$(taskset -c 0 "$BIN/onnx_reference" bench "$MODEL")$'\n'
    for graph in full step io_full io_step; do
      ort+="$graph $(taskset -c 0 node tests/onnx/ort.mjs bench "$ORT" "$onnx_dir/$graph.onnx" "$onnx_dir" | awk '{ print $2 }')"$'\n'
    done
  done
  best() { awk -v a="$1" -v b="${2:-}" '$1 == a && (b == "" || $2 == b) { v = $NF; if (m == "" || v < m) m = v } END { print m }'; }
  printf '  %-16s %10s %12s %8s %14s %10s %10s\n' "" "ours f32" "onnxruntime" "ratio" "ort io floor" "ours bf16" "ours int8"
  for what in full-window streaming-step; do
    graph=full && [ "$what" = streaming-step ] && graph=step
    f32=$(best "$what" f32 <<<"$ours")
    o=$(best "$graph" <<<"$ort")
    # A precision this CPU does not run fast is not timed: "-".
    mine() { v=$(best "$what" "$1" <<<"$ours"); [ -n "$v" ] && printf '%.3f ms' "$v" || echo "-"; }
    printf '  %-16s %7.3f ms %9.3f ms %7.2fx %11.3f ms %10s %10s\n' "$what" "$f32" "$o" \
      "$(awk -v a="$o" -v b="$f32" 'BEGIN { print a / b }')" "$(best "io_$graph" <<<"$ort")" \
      "$(mine bf16)" "$(mine int8)"
  done
  rm -rf "$onnx_dir"
fi
