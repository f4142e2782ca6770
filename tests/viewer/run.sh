#!/usr/bin/env bash
# Headless Chromium test of the viewer page (CTest viewer_chromium; tests/viewer/CMakeLists.txt).
#   tests/viewer/run.sh BIN_DIR OUT_DIR
# Retargets a real take (CMU 01_01 from Debian's assimp-testmodels) to SMPL-22, converts it to
# 60 Hz (the ground truth), perturbs every joint angle by up to 3 degrees (the "prediction"),
# writes a viewer page of both with `avatarposer view`, and a .glb of both with `avatarposer
# convert` viewed through three.js's GLTFLoader, and the same as .gltf text. The pages run in headless Chromium (cdp.js)
# in self-test mode; checks: no console errors, the animation loop advanced, frame count, the
# page's mean MPJPE equals the one avatarposer computed, and the .glb page has 48 nodes (22 + 22
# gt_ joints, two armatures, two skinned bodies), the take's duration and the same MPJPE over the
# 22 joints (three.js's animation of the .glb = our FK); the .gltf page shows what the .glb page
# does. Screenshots: OUT_DIR/viewer.png, viewer-glb.png and viewer-gltf.png.
set -euo pipefail
BIN=${1:?usage: run.sh BIN_DIR OUT_DIR}
OUT=${2:?usage: run.sh BIN_DIR OUT_DIR}
HERE=$(cd "$(dirname "$0")" && pwd)
AP="$BIN/avatarposer"
NODE=${NODE:-node}
TAKE=${AP_VIEWER_TAKE:-/usr/share/assimp/models/BVH/01_01.bvh}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
rm -f "$OUT"/*.bvh "$OUT"/*.glb "$OUT"/*.gltf "$OUT"/*.html "$OUT"/*.png "$OUT"/*.log

fail() {
  echo "viewer test FAILED: $*" >&2
  exit 1
}

[ -x "$AP" ] || fail "$AP not built"
command -v "$NODE" >/dev/null || fail "node not found (scripts/install-deps.sh installs nodejs)"
[ -x "${CHROMIUM:-/usr/bin/chromium}" ] ||
  fail "${CHROMIUM:-/usr/bin/chromium} not found (scripts/install-deps.sh installs chromium)"
[ -r "$TAKE" ] || fail "$TAKE missing (Debian package assimp-testmodels)"
timeout 60 "$AP" retarget "$TAKE" "$OUT/take.bvh" >/dev/null
timeout 30 "$AP" convert "$OUT/take.bvh" "$OUT/gt.bvh" --fps 60
frames=$(awk '/^Frames:/ { print $2 }' "$OUT/gt.bvh")
[ "$frames" -gt 100 ] || fail "gt.bvh has $frames frames"

# The prediction: every rotation channel (columns 7 on; 1-3 root position, 4-6 root rotation)
# off by a smooth angle of up to 3 degrees (AP_VIEWER_PERTURB_DEG).
awk -v deg="${AP_VIEWER_PERTURB_DEG:-3}" 'm { for (i = 7; i <= NF; ++i) $i = sprintf("%.5f", $i + deg * sin(0.9 * i + 0.02 * NR)); }
     { print } /^Frame Time:/ { m = 1 }' "$OUT/gt.bvh" >"$OUT/pred.bvh"

view_log=$(timeout 30 "$AP" view "$OUT/pred.bvh" --gt "$OUT/gt.bvh" --out "$OUT/view.html" \
  --title "01_01: perturbed vs retargeted")
echo "$view_log"
cm=$(sed -n 's/.*MPJPE \([0-9.]*\) cm.*/\1/p' <<<"$view_log")
[ -n "$cm" ] || fail "avatarposer view printed no MPJPE"
timeout 30 "$AP" convert "$OUT/pred.bvh" "$OUT/pred.glb" --gt "$OUT/gt.bvh"
timeout 30 "$AP" view "$OUT/pred.glb" --out "$OUT/glb.html"
timeout 30 "$AP" convert "$OUT/pred.bvh" "$OUT/pred.gltf" --gt "$OUT/gt.bvh"
timeout 30 "$AP" view "$OUT/pred.gltf" --out "$OUT/gltf.html"
size=$(wc -c <"$OUT/view.html")
echo "view.html: $size bytes"

timeout 90 "$NODE" "$HERE/cdp.js" --timeout 80 --size 960x540 \
  "file://$OUT/view.html?selftest" "$OUT/viewer.png" \
  "file://$OUT/glb.html?selftest" "$OUT/viewer-glb.png" \
  "file://$OUT/gltf.html?selftest" "$OUT/viewer-gltf.png" | tee "$OUT/cdp.log" ||
  fail "chromium run failed (see above)"

t1=$(sed -n 's/^title: //p' "$OUT/cdp.log" | sed -n 1p)
t2=$(sed -n 's/^title: //p' "$OUT/cdp.log" | sed -n 2p)
t3=$(sed -n 's/^title: //p' "$OUT/cdp.log" | sed -n 3p)
# "ok frame F of N joints 22 mpjpe M mm[ nodes K duration D]"
read -r _ _ f1 _ n1 _ j1 _ m1 _ <<<"$t1"
read -r _ _ f2 _ n2 _ j2 _ m2 _ _ k2 _ d2 <<<"$t2"
read -r _ _ f3 _ n3 _ j3 _ m3 _ _ k3 _ d3 <<<"$t3"
[ "$n3" = "$n2" ] && [ "$k3" = "$k2" ] && [ "$m3" = "$m2" ] && [ "$d3" = "$d2" ] ||
  fail "the .gltf page ($t3) differs from the .glb page ($t2)"
[ "$n1" = "$frames" ] || fail "page 1 has $n1 frames, gt.bvh $frames"
[ "$j1" = 22 ] && [ "$j2" = 22 ] || fail "joints $j1 / $j2, want 22"
[ "$f1" -gt 0 ] && [ "$f2" -gt 0 ] || fail "the animation did not advance (frames $f1, $f2)"
[ "$n2" = "$frames" ] || fail "the .glb page has $n2 frames, want $frames"
[ "$k2" = 48 ] || fail "the .glb has $k2 nodes, want 48 (22 + 22 gt_ joints, 2 armatures, 2 bodies)"
awk -v m1="$m1" -v m2="$m2" -v cm="$cm" -v d="$d2" -v n="$frames" 'BEGIN {
  bad = 0
  if (!(m1 > 1)) { print "page MPJPE " m1 " mm: the perturbation should show"; bad = 1 }
  if ((m1 - 10 * cm) ^ 2 > 0.06 ^ 2) { print "page MPJPE " m1 " mm vs avatarposer " cm " cm"; bad = 1 }
  if ((m2 - m1) ^ 2 > 0.1 ^ 2) { print ".glb page MPJPE " m2 " mm vs " m1 " mm"; bad = 1 }
  if ((d - (n - 1) / 60) ^ 2 > 0.001 ^ 2) { print ".glb duration " d " s, want " (n - 1) / 60; bad = 1 }
  exit bad }' || fail "numbers disagree"
for png in viewer.png viewer-glb.png viewer-gltf.png; do
  [ "$(head -c 8 "$OUT/$png" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] ||
    fail "$png is not a PNG"
  [ "$(wc -c <"$OUT/$png")" -gt 20000 ] || fail "$png is suspiciously small (blank page?)"
done
echo "viewer test passed: $frames frames, MPJPE $m1 mm (avatarposer: $cm cm), .glb $k2 nodes," \
  "${d2} s; screenshots in $OUT"
