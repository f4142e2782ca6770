#!/usr/bin/env bash
# Rebuilds viewer/dist/viewer-template.html: viewer.js with three.js (from the npm registry,
# versions pinned in package-lock.json) bundled by esbuild into one minified inline script in
# index.html. The result is committed, so the C++ build (viewer/embed.cmake) needs no node.
# Usage: viewer/build.sh   (runs `npm ci` first when node_modules is missing)
set -euo pipefail
cd "$(dirname "$0")"
[ -x node_modules/.bin/esbuild ] || npm ci --no-audit --no-fund
mkdir -p dist
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
node_modules/.bin/esbuild src/viewer.js --bundle --minify --format=iife --charset=ascii \
  --target=es2020 --legal-comments=none --log-level=warning --outfile="$tmp/viewer.js"
if grep -qi '</script' "$tmp/viewer.js"; then
  echo "build.sh: the bundle contains </script; it cannot be inlined" >&2
  exit 1
fi
for marker in AP_VIEWER_DATA AP_VIEWER_TITLE; do
  if grep -q "$marker" "$tmp/viewer.js"; then
    echo "build.sh: the bundle contains the marker $marker" >&2
    exit 1
  fi
done
node -e '
  const fs = require("fs");
  const [html, js, out] = process.argv.slice(1);
  const page = fs.readFileSync(html, "utf8");
  const parts = page.split("<!--AP_BUNDLE-->");
  if (parts.length !== 2) throw new Error(html + ": want exactly one <!--AP_BUNDLE--> marker");
  const text = parts[0] + "<script>\n" + fs.readFileSync(js, "utf8") + "</script>" + parts[1];
  if (/[^\t\n\r\x20-\x7e]/.test(text)) throw new Error("the page is not ASCII");
  fs.writeFileSync(out + ".tmp", text);
  fs.renameSync(out + ".tmp", out);
' src/index.html "$tmp/viewer.js" dist/viewer-template.html
echo "viewer/build.sh: dist/viewer-template.html $(wc -c < dist/viewer-template.html) bytes" \
  "(three $(node -p 'require("./node_modules/three/package.json").version'))"
