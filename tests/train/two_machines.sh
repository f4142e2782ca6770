#!/usr/bin/env bash
# Two machines for real (tests/train/test_data_parallel.cc): rank 0 and rank 1 of a run in two
# network namespaces this script makes, joined by a veth pair of their own (10.231.7.1/30 and
# 10.231.7.2/30, nowhere else), each rank started as docs/training.md's two-machine commands say:
# MASTER_ADDR rank 0's address, GLOO_SOCKET_IFNAME the veth. Removes the namespaces (and with
# them the veth pair) on any exit. Exit 77 with the reason when namespaces cannot be made here.
# Usage: two_machines.sh TOOL CONFIG OUT_DIR LOG_DIR [--set key=value ...]
set -euo pipefail
tool=$1 config=$2 out=$3 logs=$4
shift 4
command -v ip >/dev/null 2>&1 || { echo "two_machines.sh: no 'ip' (install iproute2)"; exit 77; }
a="ap-ddp-$$-a" b="ap-ddp-$$-b"
cleanup() {
  local ranks
  ranks=$(jobs -p)
  [ -z "$ranks" ] || kill $ranks 2>/dev/null || true
  wait 2>/dev/null || true
  ip netns del "$a" 2>/dev/null || true
  ip netns del "$b" 2>/dev/null || true
}
trap cleanup EXIT
trap 'exit 1' INT TERM
if ! err=$(ip netns add "$a" 2>&1); then
  echo "two_machines.sh: cannot make a network namespace here: $err"
  exit 77
fi
ip netns add "$b"
# Both ends are made inside the namespaces: no interface of the host is touched.
ip link add ap0 netns "$a" type veth peer name ap1 netns "$b"
ip -n "$a" addr add 10.231.7.1/30 dev ap0
ip -n "$b" addr add 10.231.7.2/30 dev ap1
for ns in "$a" "$b"; do ip -n "$ns" link set lo up; done
ip -n "$a" link set ap0 up
ip -n "$b" link set ap1 up

port=29500
ip netns exec "$a" env RANK=0 WORLD_SIZE=2 MASTER_ADDR=10.231.7.1 MASTER_PORT=$port \
  GLOO_SOCKET_IFNAME=ap0 "$tool" train --config "$config" --set "run.out_dir=$out" "$@" \
  >"$logs/rank0.log" 2>&1 &
r0=$!
ip netns exec "$b" env RANK=1 WORLD_SIZE=2 MASTER_ADDR=10.231.7.1 MASTER_PORT=$port \
  GLOO_SOCKET_IFNAME=ap1 "$tool" train --config "$config" --set "run.out_dir=$out" "$@" \
  >"$logs/rank1.log" 2>&1 &
r1=$!
status=0
wait "$r0" || status=$?
wait "$r1" || status=$?
exit "$status"
