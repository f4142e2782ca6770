#!/usr/bin/env bash
# csharp_unity_package: bindings/unity/pack.sh assembles com.avatarposer.runtime in a temporary
# folder; its package.json and .asmdef parse and say what Unity needs (the name, unsafe code),
# its C# layer is bindings/csharp's files unchanged, its native library is a real file exporting
# the C API, and its Runtime folder compiles as one assembly with mcs against UnityEngineStub.cs
# (the MonoBehaviour included; Unity itself is not here, so its behaviour is not tested).
#   unity_package.sh SOURCE_DIR BUILD_DIR
set -euo pipefail
src=$(cd "$1" && pwd)
build=$(cd "$2" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
pkg=$work/com.avatarposer.runtime
fail() { echo "csharp_unity_package: FAIL: $*" >&2; exit 1; }
for t in mcs python3 nm; do command -v "$t" >/dev/null || fail "$t not found"; done

bash "$src/bindings/unity/pack.sh" "$build" "$pkg" || fail "pack.sh"
python3 - "$pkg" <<'PY' || fail "package.json or the .asmdef"
import json, sys
pkg = sys.argv[1]
p = json.load(open(pkg + "/package.json"))
assert p["name"] == "com.avatarposer.runtime", p["name"]
assert p["version"] and p["unity"] and p["displayName"], p
a = json.load(open(pkg + "/Runtime/AvatarPoser.Runtime.asmdef"))
assert a["name"] == "AvatarPoser.Runtime" and a["allowUnsafeCode"] is True, a
PY
for f in "$src"/bindings/csharp/*.cs; do
  cmp -s "$f" "$pkg/Runtime/AvatarPoser/$(basename "$f")" || fail "Runtime/AvatarPoser/$(basename "$f") is not bindings/csharp's"
done
[ "$(ls "$pkg/Runtime/AvatarPoser" | wc -l)" = "$(ls "$src"/bindings/csharp/*.cs | wc -l)" ] ||
  fail "Runtime/AvatarPoser holds other files than bindings/csharp's"
so=$pkg/Runtime/Plugins/x86_64/libavatarposer.so
[ -f "$so" ] && [ ! -L "$so" ] || fail "Runtime/Plugins/x86_64/libavatarposer.so is not a file"
grep -qw ap_engine_create <<<"$(nm -D --defined-only "$so")" || fail "libavatarposer.so does not export ap_engine_create"

mcs -unsafe -warnaserror -target:library -out:"$work/UnityEngine.dll" "$src/tests/csharp/UnityEngineStub.cs"
mapfile -t sources < <(find "$pkg/Runtime" -name '*.cs' | sort)
[ "${#sources[@]}" -gt 1 ] || fail "no C# sources in Runtime"
grep -q 'class AvatarPoserBody : MonoBehaviour' "$pkg/Runtime/AvatarPoserBody.cs" || fail "no AvatarPoserBody"
mcs -unsafe -warnaserror -target:library -r:"$work/UnityEngine.dll" -out:"$work/AvatarPoser.Runtime.dll" "${sources[@]}" ||
  fail "the package's Runtime does not compile"
echo "csharp_unity_package: ok (${#sources[@]} C# files compiled against the Unity stub)"
