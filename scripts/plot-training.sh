#!/usr/bin/env bash
# Draws training curves (loss and validation MPJPE over wall-clock time) of one or more
# training runs into a PNG with gnuplot (apt-get install gnuplot-nox).
# Usage: scripts/plot-training.sh OUT.png RUN_DIR[=LABEL] ...
set -euo pipefail
out=$1; shift
command -v gnuplot >/dev/null || { echo "plot-training: gnuplot is missing (apt-get install gnuplot-nox)" >&2; exit 1; }
loss=""; val=""
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
n=0
for arg in "$@"; do
  dir=${arg%%=*}; label=${arg#*=}; [ "$label" = "$arg" ] && label=$(basename "$dir")
  csv="$dir/log.csv"
  [ -f "$csv" ] || { echo "plot-training: $csv not found" >&2; exit 1; }
  loss+="'$csv' using (\$2/60):3 with lines lw 2 title '$label loss',"
  n=$((n + 1)); awk -F, 'NR > 1 && $8 != ""' "$csv" > "$tmp/val$n.csv"
  val+="'$tmp/val$n.csv' using (\$2/60):8 with linespoints lw 2 pt 7 title '$label val MPJPE',"
done
gnuplot <<GP
set terminal pngcairo size 1100,450 font "DejaVu Sans,11"
set output "$out"
set datafile separator ","
set multiplot layout 1,2
set xlabel "wall-clock minutes"
set ylabel "training loss"
set logscale y
set grid
plot ${loss%,}
unset logscale y
set ylabel "validation MPJPE (cm)"
plot ${val%,}
unset multiplot
GP
echo "wrote $out"
