#!/usr/bin/env bash
# Builds the WebXR page into build-web/ (beside avatarposer.{mjs,wasm}, which `make web-runtime`
# builds): xr.js (web/src/xr.js, the viewer's scene objects and three.js bundled by esbuild, ES
# module), its lazily loaded chunks (IWER, its dev UI, the self-test), index.html and the shipped
# model. The JavaScript packages are the viewer's (viewer/package.json, pinned in its
# package-lock.json; `npm ci` when they are missing), so the page and the viewer share one three.js.
# Usage: web/build.sh [OUT_DIR]   (default build-web)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/build-web}
viewer=$root/viewer
if [ ! -x "$viewer/node_modules/.bin/esbuild" ] || [ ! -f "$viewer/node_modules/iwer/package.json" ] ||
  [ ! -f "$viewer/node_modules/@iwer/devui/package.json" ]; then
  (cd "$viewer" && npm ci --no-audit --no-fund --loglevel=error)
fi
mkdir -p "$out"
rm -rf "$out/chunks"
NODE_PATH="$viewer/node_modules" "$viewer/node_modules/.bin/esbuild" "$root/web/src/xr.js" \
  --bundle --splitting --format=esm --minify --target=es2020 --charset=utf8 --legal-comments=none \
  --log-level=warning --external:./avatarposer.mjs --entry-names='[name]' \
  --chunk-names='chunks/[name]-[hash]' --outdir="$out"
cp "$root/web/src/index.html" "$root/web/src/bench.html" "$out/"
cp "$root/models/avatarposer.safetensors" "$out/avatarposer.safetensors"
echo "web/build.sh: $out: page $(du -sk "$out/xr.js" | cut -f1) KB + chunks" \
  "$(du -sk "$out/chunks" | cut -f1) KB (three $(node -p "require('$viewer/node_modules/three/package.json').version"))"
