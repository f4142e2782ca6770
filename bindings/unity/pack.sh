#!/usr/bin/env bash
# Assembles the Unity package com.avatarposer.runtime in OUT_DIR from this folder (package.json,
# the MonoBehaviour, the .asmdef), the C# layer of bindings/csharp (copied into Runtime/AvatarPoser,
# so there is one copy of it in the repository) and the native library of BUILD_DIR (into
# Runtime/Plugins/x86_64). Put OUT_DIR in a project's Packages/ folder (an embedded package) or
# add it with the Package Manager's "Add package from disk". README.md has the steps.
#   pack.sh BUILD_DIR OUT_DIR
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: pack.sh BUILD_DIR OUT_DIR" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
csharp=$here/../csharp
lib=$1/lib/libavatarposer.so
out=$2
[ -f "$lib" ] || { echo "pack.sh: $lib missing: cmake --build $1 --target avatarposer_shared" >&2; exit 1; }
mkdir -p "$out/Runtime/Plugins/x86_64"
rm -rf "$out/Runtime/AvatarPoser" # the copy of bindings/csharp, renewed whole
mkdir -p "$out/Runtime/AvatarPoser"
cp "$here/package.json" "$here/README.md" "$out/"
cp "$here"/Runtime/*.cs "$here"/Runtime/*.asmdef "$out/Runtime/"
cp "$csharp"/*.cs "$out/Runtime/AvatarPoser/"
cp -L "$lib" "$out/Runtime/Plugins/x86_64/libavatarposer.so"
echo "pack.sh: com.avatarposer.runtime in $out ($(ls "$csharp"/*.cs | wc -l) C# files of bindings/csharp, $lib)"
