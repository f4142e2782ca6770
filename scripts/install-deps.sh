#!/usr/bin/env bash
# Installs the Debian 12 packages the build, tests and demo need, skipping those present, and the
# npm glTF validator the tests run.
# Usage: scripts/install-deps.sh [--no-torch]   (--no-torch skips the trainer's libtorch-dev and
# libgloo-dev, the headers of libtorch's data-parallel Gloo backend, and python3-torch, which the
# PyTorch model definition and the ONNX export use)
set -euo pipefail
pkgs=(cmake ninja-build g++ clang libclang-rt-14-dev libfuzzer-14-dev libeigen3-dev libzip-dev
  libpng-dev zlib1g-dev libcli11-dev nlohmann-json3-dev libgtest-dev libgmock-dev
  libbenchmark-dev assimp-testmodels xz-utils liblo-dev liblo-tools
  chromium nodejs libtorch-dev libgloo-dev time iproute2
  emscripten libfast-float-dev libwebsockets-dev libssl-dev openssl
  python3-pybind11 python3-numpy python3-dev python3-torch python3-onnx mono-mcs mono-runtime)
# npm installs the glTF validator (below) and rebuilds the viewer bundle (viewer/build.sh);
# NodeSource's nodejs ships its own npm.
command -v npm >/dev/null 2>&1 || pkgs+=(npm)
for a in "$@"; do
  case "$a" in
    --no-torch) pkgs=("${pkgs[@]/libtorch-dev}") pkgs=("${pkgs[@]/libgloo-dev}") pkgs=("${pkgs[@]/python3-torch}") ;;
    *) echo "install-deps.sh: unknown option '$a' (known: --no-torch)" >&2; exit 2 ;;
  esac
done
missing=()
for p in "${pkgs[@]}"; do
  [ -n "$p" ] || continue
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps.sh: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# The Khronos glTF validator (npm gltf-validator, the version pinned in its package-lock.json)
# that test_core runs on exported files, into tools/gltf-validate/node_modules (git-ignored).
validator="$(cd "$(dirname "$0")/.." && pwd)/tools/gltf-validate"
if [ ! -f "$validator/node_modules/gltf-validator/package.json" ]; then
  echo "install-deps.sh: installing the glTF validator into $validator/node_modules"
  (cd "$validator" && npm ci --no-audit --no-fund --loglevel=error)
fi
# onnxruntime (npm onnxruntime-node, pinned in tools/onnxruntime/package-lock.json) that the
# ONNX export's tests and make bench run, into tools/onnxruntime/node_modules (git-ignored).
# --ignore-scripts: its install script fetches CUDA provider files from a host out of reach; the
# CPU library for linux x64 is inside the package.
ort="$(cd "$(dirname "$0")/.." && pwd)/tools/onnxruntime"
if [ ! -f "$ort/node_modules/onnxruntime-node/package.json" ]; then
  echo "install-deps.sh: installing onnxruntime-node into $ort/node_modules"
  (cd "$ort" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
fi
