#!/usr/bin/env bash
# End to end on loopback with the real liblo tools, bounded in time (~5 s, 25 s at most): starts
# `avatarposer serve`, sends JSON-lines frames (python3, UDP) and OSC frames (oscsend),
# captures the VRChat and VMC output with oscdump, checks the messages (finite values, the
# hips below the head, every tracker and bone present) and prints the receive->send latency.
# Usage: serve_e2e.sh AVATARPOSER SOURCE_DIR (model: $AP_SERVE_MODEL, else the shipped
# models/avatarposer.safetensors). Exit 77 (CTest: skipped) without the tools.
set -u
AP=${1:?avatarposer binary}
SRC=${2:?source dir}
for t in oscsend oscdump python3; do
  command -v "$t" >/dev/null || { echo "serve_e2e: $t missing (liblo-tools): skipped"; exit 77; }
done
work=$(mktemp -d /tmp/serve_e2e.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  wait 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "serve_e2e: FAIL: $*"; echo "--- serve log (tail)"; tail -n 20 "$work/serve.log"; exit 1; }

# Ports from the process id, so concurrent runs rarely collide.
base=$((20000 + ($$ % 4000) * 10))
JSON=$base OSC=$((base + 1)) VRC=$((base + 2)) VMC=$((base + 3))
model=(--model "${AP_SERVE_MODEL:-$SRC/models/avatarposer.safetensors}")
echo "serve_e2e: model: ${model[*]}"
N_JSON=60 N_OSC=3

oscdump -L "$VRC" >"$work/vrchat.txt" 2>&1 & pids+=($!)
oscdump -L "$VMC" >"$work/vmc.txt" 2>&1 & pids+=($!)
"$AP" serve "${model[@]}" --port "$JSON" --osc-port "$OSC" --vrchat "127.0.0.1:$VRC" \
  --vmc "127.0.0.1:$VMC" --coords openxr --calibration "$SRC/configs/calibration.json" \
  --duration 20 --max-frames $((N_JSON + N_OSC)) --log-every 1 --log-frames \
  >"$work/serve.log" 2>&1 &
serve_pid=$!
pids+=($serve_pid)
for _ in $(seq 100); do
  grep -q "listening" "$work/serve.log" && break
  kill -0 $serve_pid 2>/dev/null || fail "serve exited early"
  sleep 0.1
done
grep -q "listening" "$work/serve.log" || fail "serve did not start listening"
sleep 0.3  # let oscdump bind too

# JSON lines at 90 Hz: a user facing OpenXR -Z, head bobbing, hands swinging, controllers in
# the neutral hold (grip Rx(+90deg)); one bad line and one frame with the left hand lost.
python3 - "$JSON" "$N_JSON" <<'PY' || fail "the JSON sender failed"
import json, math, socket, sys, time
port, n = int(sys.argv[1]), int(sys.argv[2])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
grip = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
s.sendto(b'{"v":1,"t":"not a time"}\n', ("127.0.0.1", port))
for k in range(n):
    t = k / 90.0
    sw = 0.15 * math.sin(2 * math.pi * t)
    f = {"v": 1, "t": t,
         "head": {"p": [0.0, 1.65 + 0.02 * math.sin(4 * math.pi * t), -0.3 * t], "q": [1, 0, 0, 0]},
         "left": {"p": [-0.25, 1.0, -0.15 - sw - 0.3 * t], "q": grip},
         "right": {"p": [0.25, 1.0, -0.15 + sw - 0.3 * t], "q": grip}}
    if k == 40:
        f["left"] = None
    s.sendto((json.dumps(f) + "\n").encode(), ("127.0.0.1", port))
    time.sleep(1 / 90.0)
PY
# OSC frames with oscsend, continuing the clock.
for k in $(seq 0 $((N_OSC - 1))); do
  t=$(printf '1.%03d' $((k * 34)))
  oscsend 127.0.0.1 "$OSC" /avatarposer/tracker sfffffff head 0 1.65 -0.3 1 0 0 0
  oscsend 127.0.0.1 "$OSC" /avatarposer/tracker sfffffff left -0.25 1.0 -0.45 0.7071068 0.7071068 0 0
  oscsend 127.0.0.1 "$OSC" /avatarposer/tracker sfffffff right 0.25 1.0 -0.45 0.7071068 0.7071068 0 0
  oscsend 127.0.0.1 "$OSC" /avatarposer/frame d "$t"
done
for _ in $(seq 200); do
  kill -0 $serve_pid 2>/dev/null || break
  sleep 0.1
done
kill -0 $serve_pid 2>/dev/null && fail "serve did not stop after its frames"
wait $serve_pid || fail "serve exited with status $?"
sleep 0.3  # the last datagrams into oscdump's pipe

python3 - "$work" "$N_JSON" "$N_OSC" <<'PY'
import math, re, sys
work, n_json, n_osc = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def fail(msg):
    print("serve_e2e: FAIL:", msg)
    print(open(work + "/serve.log").read()[-3000:])
    sys.exit(1)
def messages(path):
    out = []
    for line in open(path):
        tok = line.split()
        # Accept both forms: "PATH TYPES ARGS" and "TIMETAG PATH TYPES ARGS".
        while tok and not tok[0].startswith("/"):
            tok = tok[1:]
        if len(tok) < 2:
            continue
        addr, types, args = tok[0], tok[1], tok[2:]
        vals = []
        for ty, a in zip(types, args):
            vals.append(a.strip('"') if ty == "s" else float(a))
        out.append((addr, types, vals))
    return out
log = open(work + "/serve.log").read()
m = re.search(r"done after [\d.]+ s: received (\d+) frames \(json (\d+), osc (\d+), bad messages (\d+), dropped for their time (\d+)\), sent (\d+) poses", log)
if not m:
    fail("no final summary line")
frames, nj, no, bad, time_drops, poses = map(int, m.groups())
if time_drops != 0:
    fail(f"{time_drops} valid frames dropped for their time")
if nj != n_json or no != n_osc:
    fail(f"serve received {nj} JSON and {no} OSC frames, sent {n_json} and {n_osc}")
if bad < 1:
    fail("the bad JSON line was not reported")
lat = [float(x) for x in re.findall(r"recv->send ([\d.]+) us", log)]
if len(lat) != poses or poses < 30:
    fail(f"{poses} poses sent, {len(lat)} latency lines")
vr = messages(work + "/vrchat.txt")
vm = messages(work + "/vmc.txt")
if not vr or not vm:
    fail(f"oscdump captured {len(vr)} VRChat and {len(vm)} VMC messages")
for addr, types, vals in vr + vm:
    for v in vals:
        if isinstance(v, float) and not math.isfinite(v):
            fail(f"non-finite value in {addr}")
addrs = {}
for addr, types, vals in vr:
    if not re.fullmatch(r"/tracking/trackers/([1-8]|head)/(position|rotation)", addr) or types != "fff":
        fail(f"unexpected VRChat message {addr} {types}")
    addrs[addr] = addrs.get(addr, 0) + 1
want = [f"/tracking/trackers/{n}/{w}" for n in list(range(1, 9)) + ["head"] for w in ("position", "rotation")]
missing = [a for a in want if addrs.get(a, 0) != poses]
if missing:
    fail(f"VRChat messages missing or short: {missing[:4]} (want {poses} each)")
# Per pose: hips (tracker 1) below the head, feet (3, 4) below the knees (5, 6) below the hips.
pose, below, checked = {}, 0, 0
for addr, types, vals in vr:
    if addr.endswith("/position"):
        pose[addr.split("/")[3]] = vals
    if addr == "/tracking/trackers/head/position":
        checked += 1
        ok = pose["1"][1] < pose["head"][1] - 0.3 and pose["3"][1] < pose["5"][1] < pose["1"][1]
        below += ok
if below != checked:
    fail(f"hips below the head (and feet below knees below hips) in only {below} of {checked} poses")
bones = [vals[0] for addr, types, vals in vm if addr == "/VMC/Ext/Bone/Pos"]
names = set(bones)
need = {"Hips", "Spine", "Chest", "UpperChest", "Neck", "Head", "LeftUpperLeg", "RightUpperLeg",
        "LeftLowerLeg", "RightLowerLeg", "LeftFoot", "RightFoot", "LeftToes", "RightToes",
        "LeftShoulder", "RightShoulder", "LeftUpperArm", "RightUpperArm", "LeftLowerArm",
        "RightLowerArm", "LeftHand", "RightHand"}
if names != need or len(bones) != 22 * poses:
    fail(f"VMC bones: {len(bones)} for {poses} poses, names {sorted(names ^ need)} differ")
oks = sum(1 for a, t, v in vm if a == "/VMC/Ext/OK")
roots = sum(1 for a, t, v in vm if a == "/VMC/Ext/Root/Pos")
if oks != poses or roots != poses:
    fail(f"VMC OK {oks} / Root {roots} for {poses} poses")
head = [v for a, t, v in vr if a == "/tracking/trackers/head/position"]
hips = [v for a, t, v in vr if a == "/tracking/trackers/1/position"]
print(f"serve_e2e: {nj} JSON + {no} OSC frames in, {poses} poses out: {len(vr)} VRChat and {len(vm)} VMC "
      f"messages captured by oscdump, all finite; hips y {sum(h[1] for h in hips)/len(hips):.3f} m "
      f"below head y {sum(h[1] for h in head)/len(head):.3f} m in every pose")
print(f"serve_e2e: receive->send latency over {len(lat)} poses: mean {sum(lat)/len(lat):.1f} us, "
      f"max {max(lat):.1f} us")
summary = re.search(r"recv->send latency over \d+ poses: .*", log)
print("serve_e2e: serve's own summary:", summary.group(0) if summary else "none")
print("serve_e2e: PASS")
PY
