#!/usr/bin/env bash
# The csharp tests' setup (ctest fixture "csharp"): compiles bindings/csharp with Mono's mcs into
# AvatarPoser.dll and tests/csharp/Tests.cs into AvatarPoserTests.exe, and writes the data the
# cases compare against with the native tool: a CMU take's trackers in the SMPL frame and in
# Unity's convention, and the native engine's joint positions on it (the C API's defaults:
# analytic IK, the model's output filter, no floor).
#   build.sh SOURCE_DIR AVATARPOSER_TOOL OUT_DIR
# Anything missing fails (nothing is skipped).
set -euo pipefail
src=$1
tool=$2
out=$3
take=/usr/share/assimp/models/BVH/01_01.bvh
fail() { echo "csharp_build: FAIL: $*" >&2; exit 1; }
for t in mcs mono; do
  command -v "$t" >/dev/null || fail "$t not found (Debian: apt-get install mono-mcs mono-runtime)"
done
[ -f "$take" ] || fail "$take missing (Debian: assimp-testmodels)"
mkdir -p "$out"
mcs -unsafe -warnaserror -target:library -out:"$out/AvatarPoser.dll" "$src"/bindings/csharp/*.cs
mcs -unsafe -warnaserror -r:"$out/AvatarPoser.dll" -out:"$out/AvatarPoserTests.exe" "$src/tests/csharp/Tests.cs"
"$tool" trackers "$take" --out "$out/take.csv"
"$tool" trackers "$take" --coords unity --out "$out/take-unity.csv"
"$tool" run --model "$src/models/avatarposer.safetensors" --input "$out/take.csv" --out "$out/ref.bvh" \
  --positions "$out/ref.csv" --floor off
echo "csharp_build: AvatarPoser.dll, AvatarPoserTests.exe and the take's data in $out"
