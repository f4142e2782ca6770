#!/usr/bin/env bash
# The WebXR page in headless Chromium with IWER emulating a Meta Quest 3 (CTest webxr_iwer and
# webxr_serve; tests/webxr/CMakeLists.txt).
#   tests/webxr/run.sh local|serve BIN_DIR WEB_DIR OUT_DIR
# The emulated headset and controllers follow a real take: CMU 01_01's head and wrists, taken
# through the inverse of the OpenXR device calibration (`avatarposer trackers --devices xr
# --coords openxr`), with the left controller disconnected for one second (IWER's `connected`).
# The page reads them back through WebXR (viewer pose, grip spaces), and
#   local: runs the runtime in WebAssembly in the page (served by python3's http.server);
#   serve: sends the frames to `avatarposer serve --web --shared-key K` over WSS (its self-signed
#          certificate; the key from the page's #key=K), draws the bodies serve sends back, and
#          oscdump (liblo-tools) listens as VRChat.
# Checks: the page's bodies equal `avatarposer run --calibration xr` on the same device poses
# (MPJPE <= 0.5 cm over the bodies matched by time, lost controller included), the poses read
# back equal the poses set, the controller was seen lost, and (serve) VRChat OSC tracker
# messages arrived. Screenshot: OUT_DIR/webxr-MODE.png (the desktop view after the session).
set -euo pipefail
MODE=${1:?usage: run.sh local|serve BIN_DIR WEB_DIR OUT_DIR}
BIN=${2:?usage: run.sh local|serve BIN_DIR WEB_DIR OUT_DIR}
WEB=${3:?usage: run.sh local|serve BIN_DIR WEB_DIR OUT_DIR}
OUT=${4:?usage: run.sh local|serve BIN_DIR WEB_DIR OUT_DIR}
HERE=$(cd "$(dirname "$0")" && pwd)
AP="$BIN/avatarposer"
NODE=${NODE:-node}
TAKE=${AP_WEBXR_TAKE:-/usr/share/assimp/models/BVH/01_01.bvh}
ROWS=${AP_WEBXR_ROWS:-480} # 4 s of the 120 Hz take, one row per XR frame
fail() {
  echo "webxr test ($MODE) FAILED: $*" >&2
  exit 1
}
[ "$MODE" = local ] || [ "$MODE" = serve ] || fail "mode $MODE (local or serve)"
[ -x "$AP" ] || fail "$AP not built"
for f in index.html xr.js avatarposer.mjs avatarposer.wasm avatarposer.safetensors; do
  [ -f "$WEB/$f" ] || fail "$WEB/$f missing: run make web"
done
command -v "$NODE" >/dev/null || fail "node not found (scripts/install-deps.sh installs nodejs)"
[ -x "${CHROMIUM:-/usr/bin/chromium}" ] || fail "chromium not found (scripts/install-deps.sh)"
[ -r "$TAKE" ] || fail "$TAKE missing (Debian package assimp-testmodels)"
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
SITE="$OUT/site-$MODE"
rm -rf "$SITE"
mkdir -p "$SITE"
# The page's files, and the take's device poses beside them
# (copies: serve refuses symbolic links that lead out of its folder)
cp -r "$WEB"/index.html "$WEB"/*.js "$WEB"/chunks "$WEB"/avatarposer.* "$SITE/"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT

# Rows 2..ROWS+1 of a tracking CSV, the left controller lost for rows 300-419 (1 s).
cut_take() {
  awk -F, -v OFS=, -v rows="$ROWS" 'NR == 1 { print; next } NR > rows + 1 { exit }
    { if (NR >= 301 && NR < 421) for (i = 9; i <= 15; ++i) $i = "nan"; print }' "$1"
}
timeout 60 "$AP" trackers "$TAKE" --devices xr --coords openxr --out "$OUT/devices-xr.csv" >/dev/null
timeout 60 "$AP" trackers "$TAKE" --devices xr --out "$OUT/devices.csv" >/dev/null
cut_take "$OUT/devices-xr.csv" >"$SITE/take-xr.txt"
cut_take "$OUT/devices.csv" >"$OUT/take.csv"
# The reference: the native engine with the page's options (the C API's defaults with the feet
# planted, analytic IK, the model's filter), on the same device poses through the same calibration.
timeout 60 "$AP" run --input "$OUT/take.csv" --calibration xr --floor plant --out "$OUT/ref.bvh" \
  --positions "$SITE/take-ref.txt" >/dev/null

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
PORT=$(free_port)
flags=""
if [ "$MODE" = local ]; then
  python3 -m http.server --bind 127.0.0.1 --directory "$SITE" "$PORT" >"$OUT/http.log" 2>&1 &
  pids+=($!)
  URL="http://127.0.0.1:$PORT/index.html?selftest=take-xr.txt&ref=take-ref.txt"
else
  command -v oscdump >/dev/null || fail "oscdump not found (Debian liblo-tools)"
  OSC=$(free_port)
  oscdump -L "$OSC" >"$OUT/oscdump.log" 2>&1 &
  pids+=($!)
  XDG_CONFIG_HOME="$OUT/config" timeout 220 "$AP" serve --web "$PORT" --web-root "$SITE" --port 0 --osc-port -1 \
    --vrchat "127.0.0.1:$OSC" --no-vmc --floor plant --duration 200 --log-every 0 \
    --shared-key webxr-test-key >"$OUT/serve.log" 2>&1 &
  pids+=($!)
  URL="https://127.0.0.1:$PORT/index.html?selftest=take-xr.txt&ref=take-ref.txt&send#key=webxr-test-key"
  flags="--ignore-certificate-errors"
fi
for _ in $(seq 100); do
  (echo >"/dev/tcp/127.0.0.1/$PORT") 2>/dev/null && break
  sleep 0.1
done

CHROMIUM_EXTRA_FLAGS="$flags" timeout 200 "$NODE" "$HERE/../viewer/cdp.js" --timeout 190 --size 640x360 \
  "$URL" "$OUT/webxr-$MODE.png" | tee "$OUT/cdp-$MODE.log" || fail "chromium run failed (see above)"
title=$(sed -n 's/^title: //p' "$OUT/cdp-$MODE.log")
# "ok rows R bodies B matched N mpjpe M cm max X cm lost L readback E mm A deg"
read -r _ _ rows _ bodies _ matched _ mpjpe _ _ max _ _ lost _ readback _ readdeg _ <<<"$title"
awk -v rows="$rows" -v want="$ROWS" -v b="$bodies" -v n="$matched" -v m="$mpjpe" -v x="$max" \
  -v lost="$lost" -v rb="$readback" -v rd="$readdeg" 'BEGIN {
  bad = 0
  if (rows != want) { print "the page replayed " rows " rows, want " want; bad = 1 }
  if (!(b > 0.45 * want)) { print "only " b " bodies for " want " rows at 120 Hz"; bad = 1 }
  if (!(n >= 0.95 * b)) { print n " of " b " bodies match a reference frame by time"; bad = 1 }
  if (!(m <= 0.5)) { print "MPJPE page vs avatarposer run " m " cm > 0.5 cm"; bad = 1 }
  if (!(x <= 2.0)) { print "worst frame " x " cm"; bad = 1 }
  if (lost != 120) { print "the page saw the left controller lost in " lost " frames, want 120"; bad = 1 }
  if (!(rb < 0.1 && rd < 0.5)) { print "poses read back " rb " mm, " rd " deg from those set"; bad = 1 }
  exit bad }' || fail "numbers disagree: $title"
if [ "$MODE" = serve ]; then
  kill "${pids[@]}" 2>/dev/null || true
  wait 2>/dev/null || true
  n=$(grep -c '/tracking/trackers/' "$OUT/oscdump.log" || true)
  [ "$n" -gt 100 ] || fail "oscdump received $n VRChat tracker messages (serve.log: $(tail -3 "$OUT/serve.log"))"
  echo "VRChat OSC: $n tracker messages at oscdump"
fi
[ "$(wc -c <"$OUT/webxr-$MODE.png")" -gt 10000 ] || fail "webxr-$MODE.png is suspiciously small"
echo "webxr test ($MODE) passed: $title; screenshot $OUT/webxr-$MODE.png"
