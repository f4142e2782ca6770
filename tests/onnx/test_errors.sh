#!/usr/bin/env bash
# `avatarposer onnx`'s refusals (ctest onnx_errors): each bad request exits with its code and a
# message naming the problem, and writes no file. Also writes the opset 15 and 16 graphs.
#   test_errors.sh AVATARPOSER MODEL WORKDIR   (AVATARPOSER_PYTHON: a python3 with torch, onnx)
set -uo pipefail
tool=$1 model=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
fails=0
# expect CODE PATTERN ARGS...: the command's exit code and a line of its stderr.
expect() {
  local code=$1 pattern=$2
  shift 2
  "$@" >"$work/stdout" 2>"$work/stderr"
  local rc=$?
  if [ "$rc" != "$code" ] || ! grep -qE "$pattern" "$work/stderr"; then
    echo "FAIL: $* -> exit $rc (want $code), stderr:" && cat "$work/stderr"
    echo "  (want a line matching: $pattern)"
    fails=$((fails + 1))
  else
    echo "ok: exit $rc: $(grep -m1 -E "$pattern" "$work/stderr")"
  fi
}

expect 2 "model is required|required" "$tool" onnx
expect 2 "out is required|required" "$tool" onnx "$model"
expect 2 "opset.*14|14.*not in" "$tool" onnx "$model" "$work/x.onnx" --opset 14
expect 1 "no such weights file" "$tool" onnx "$work/none.safetensors" "$work/x.onnx"
printf 'not weights' >"$work/text.safetensors"
expect 1 "not a safetensors file|header" "$tool" onnx "$work/text.safetensors" "$work/x.onnx"
expect 1 "cannot write: no folder" "$tool" onnx "$model" "$work/no/such/dir/x.onnx"
expect 1 "no python3 with PyTorch and onnx found" \
  env AVATARPOSER_PYTHON="$work/no-python3" "$tool" onnx "$model" "$work/x.onnx"
# A python whose torch does not import (a package that raises ImportError in its place).
mkdir -p "$work/notorch/torch"
echo 'raise ImportError("No module named torch (test)")' >"$work/notorch/torch/__init__.py"
expect 1 "needs PyTorch and onnx for Python.*apt-get install python3-torch" \
  env PYTHONPATH="$work/notorch" "$tool" onnx "$model" "$work/x.onnx"
[ ! -e "$work/x.onnx" ] || { echo "FAIL: a refused export wrote $work/x.onnx"; fails=$((fails + 1)); }

# The other opsets: written and checked (onnx.checker), their operators printed.
for opset in 15 16; do
  if "$tool" onnx "$model" "$work/opset$opset.onnx" --streaming --opset "$opset" >"$work/stdout"; then
    echo "ok: $(cat "$work/stdout")"
  else
    echo "FAIL: opset $opset"
    fails=$((fails + 1))
  fi
done
[ "$fails" = 0 ] || { echo "$fails failed"; exit 1; }
