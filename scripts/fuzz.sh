#!/usr/bin/env bash
# Runs the libFuzzer targets of build-fuzz (make build-fuzz) for SECONDS each, one after the
# other, from their seeds (fuzz/seeds/NAME; binary ones kept as base64, NAME.b64) and the corpus
# kept in build-fuzz/corpus/fuzz_NAME. Prints one line per target: runs, executions per second,
# coverage edges, corpus size, peak RSS. Stops at the first crash, leak, timeout (an input that
# takes over 10 s) or out-of-memory (2 GB), with the log's tail.
#   scripts/fuzz.sh SECONDS [TARGET...]     (TARGET: bvh, apds, ...; default: all)
# make fuzz runs 15 s each (part of make test); make fuzz-long FUZZ_SECONDS=600 the long runs
# reported in docs/fuzzing.md.
set -euo pipefail
seconds=${1:?usage: scripts/fuzz.sh SECONDS [TARGET...]}
shift
cd "$(dirname "$0")/.."
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for f in build-fuzz/bin/fuzz_*; do targets+=("${f##*/fuzz_}"); done
fi
for name in "${targets[@]}"; do
  bin=build-fuzz/bin/fuzz_$name log=build-fuzz/fuzz_$name.log
  [ -x "$bin" ] || { echo "fuzz: no target $bin (make build-fuzz)" >&2; exit 1; }
  # Seeds decoded per target (two runs of this script on different targets do not collide).
  seeds=build-fuzz/seeds/$name
  rm -rf "$seeds"
  mkdir -p "build-fuzz/corpus/fuzz_$name" "$seeds"
  for s in fuzz/seeds/"$name"/*; do
    [ -e "$s" ] || continue
    case $s in
      *.b64) base64 -d "$s" > "$seeds/$(basename "${s%.b64}")" ;;
      *) cp "$s" "$seeds/" ;;
    esac
  done
  if ASAN_OPTIONS=detect_leaks=1 "$bin" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 -artifact_prefix="build-fuzz/fuzz_$name-" \
      "build-fuzz/corpus/fuzz_$name" "build-fuzz/seeds/$name" > "$log" 2>&1; then
    stat() { grep -o "^stat::$1: *[0-9]*" "$log" | grep -o '[0-9]*$' || echo '?'; }
    echo "fuzz: fuzz_$name: $(stat number_of_executed_units) runs in ${seconds} s," \
      "$(stat average_exec_per_sec) exec/s, coverage" \
      "$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2) edges," \
      "corpus $(grep -o 'corp: [0-9]*' "$log" | tail -1 | cut -d' ' -f2) inputs," \
      "peak RSS $(stat peak_rss_mb) MB"
  else
    echo "fuzz: fuzz_$name FAILED; see $log (the input is build-fuzz/fuzz_$name-*)"
    tail -40 "$log"
    exit 1
  fi
done
