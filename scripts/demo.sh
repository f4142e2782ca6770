#!/usr/bin/env bash
# make demo: the shipped model on a real CMU take that every Debian machine can have
# (assimp-testmodels' 01_01.bvh): its head and hands become the tracker input, the predicted
# body is written as BVH, drawn next to the take's own body, and scored against it.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/bin}
OUT=${OUT:-out/demo}
MODEL=${MODEL:-models/avatarposer.safetensors}
TAKE=${TAKE:-/usr/share/assimp/models/BVH/01_01.bvh}
mkdir -p "$OUT"
[ -f "$MODEL" ] || { echo "demo: no model at $MODEL (make model trains one)" >&2; exit 1; }
[ -f "$TAKE" ] || { echo "demo: $TAKE is missing (apt-get install assimp-testmodels)" >&2; exit 1; }

echo "== the take: $TAKE"
"$BIN/avatarposer" inspect "$TAKE" | head -4
echo
echo "== its head and hands through the model ($MODEL)"
"$BIN/avatarposer" run --model "$MODEL" --input "$TAKE" --out "$OUT/01_01-avatarposer.bvh" \
  --png "$OUT/01_01-avatarposer.png"
"$BIN/avatarposer" retarget "$TAKE" "$OUT/01_01-take-smpl.bvh" >/dev/null
if "$BIN/avatarposer" view --help >/dev/null 2>&1; then
  "$BIN/avatarposer" view "$OUT/01_01-avatarposer.bvh" --gt "$OUT/01_01-take-smpl.bvh" \
    --out "$OUT/viewer.html"
fi
echo
echo "== files"
for f in "$OUT"/*; do echo "  $f"; done
echo "Open $OUT/viewer.html in a browser, or import $OUT/01_01-avatarposer.bvh in Blender."
