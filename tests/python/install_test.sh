#!/usr/bin/env bash
# `import avatarposer` from an installed prefix: `cmake --install` of the build tree into a
# temporary prefix, then, from a folder without models/, the package from
# PREFIX/lib/python3/dist-packages: its files, the installed model as its default, one Engine run
# on CMU 01_01, no torch imported, and an extension that needs nothing from the build tree.
#   install_test.sh BUILD_DIR SOURCE_DIR PYTHON
set -euo pipefail
build=$(cd "$1" && pwd)
src=$(cd "$2" && pwd)
python=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
pkg=$prefix/lib/python3/dist-packages/avatarposer
fail() { echo "python install_test: FAIL: $*" >&2; exit 1; }
step() { echo "python install_test: $*"; }

step "cmake --install $build --prefix $prefix"
cmake --install "$build" --prefix "$prefix" >"$work/install.log" || { cat "$work/install.log"; fail "cmake --install"; }
for f in __init__.py _avatarposer.pyi py.typed; do
  [ -f "$pkg/$f" ] || fail "not installed: $pkg/$f"
done
so=$(ls "$pkg"/_avatarposer*.so 2>/dev/null) || fail "not installed: $pkg/_avatarposer*.so"
for f in "$src"/bindings/python/avatarposer/*.py; do  # the whole package, whoever wrote the file
  [ -f "$pkg/$(basename "$f")" ] || fail "not installed: $pkg/$(basename "$f")"
done
deps=$(ldd "$so")
if grep -q 'not found' <<<"$deps"; then echo "$deps"; fail "$so's dependencies"; fi
if grep -qF "$build" <<<"$(readelf -d "$so")"; then fail "$so names the build tree"; fi
step "installed: $(cd "$pkg" && ls | tr '\n' ' ')"

mkdir "$work/elsewhere"
cd "$work/elsewhere"
env -u PYTHONPATH PYTHONPATH="$prefix/lib/python3/dist-packages" PYTHONDONTWRITEBYTECODE=1 \
  "$python" - "$pkg" "$prefix/share/avatarposer/models/avatarposer.safetensors" <<'PY' ||
import os
import sys

import avatarposer as ap

pkg, model = sys.argv[1], sys.argv[2]
assert os.path.dirname(os.path.abspath(ap.__file__)) == pkg, ap.__file__
assert "torch" not in sys.modules, "import avatarposer imported torch"
assert ap.default_model() == model, (ap.default_model(), model)
take = ap.load_motion("/usr/share/assimp/models/BVH/01_01.bvh")
times, trackers = ap.take_trackers(take)
engine = ap.Engine()
assert engine.weights_path == model, engine.weights_path
bodies = engine.push_many(times, trackers)
pred = ap.Motion(bodies["local_rotations"], bodies["root_translation"], 60)
m = ap.evaluate(pred, take.resample(60))
assert len(bodies["time"]) == 1376 and 5 < m["mpjpe_cm"] < 10, (len(bodies["time"]), m["mpjpe_cm"])
print(f"python install_test: {len(bodies['time'])} bodies from {model}, MPJPE {m['mpjpe_cm']:.2f} cm")
PY
  fail "the installed package"
step "all installed-package checks passed"
