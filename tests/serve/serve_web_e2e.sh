#!/usr/bin/env bash
# End to end for serve --web on loopback, bounded in time (~3 s, 25 s at most): starts the real
# `avatarposer serve --web 0` with a page folder and a fresh config folder (the self-signed
# certificate is made there), fetches the page over HTTPS and checks its type and the
# certificate's fingerprint against the log, sends 60 frames at 60 Hz over WSS (python3's ssl, a
# tiny WebSocket client), reads the body messages that come back, and checks that oscdump,
# listening on the VRChat port, received /tracking/trackers/... for them. Prints the page's
# round trip (frame sent -> body received) and serve's own message -> body written latency.
# Usage: serve_web_e2e.sh AVATARPOSER SOURCE_DIR (model: $AP_SERVE_MODEL, else the shipped one).
# Exit 77 (CTest: skipped) without oscdump or python3.
set -u
AP=${1:?avatarposer binary}
SRC=${2:?source dir}
for t in oscdump python3; do
  command -v "$t" >/dev/null || { echo "serve_web_e2e: $t missing: skipped"; exit 77; }
done
work=$(mktemp -d /tmp/serve_web_e2e.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  wait 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "serve_web_e2e: FAIL: $*"; echo "--- serve log (tail)"; tail -n 20 "$work/serve.log"; exit 1; }

mkdir -p "$work/page" "$work/config"
echo '<!doctype html><title>avatarposer</title>' >"$work/page/index.html"
echo 'export const ok = true;' >"$work/page/app.mjs"
N=60
# A free UDP port for oscdump (the VRChat receiver).
VRC=$(python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
oscdump -L "$VRC" >"$work/vrchat.txt" 2>&1 & pids+=($!)
XDG_CONFIG_HOME="$work/config" "$AP" serve --model "${AP_SERVE_MODEL:-$SRC/models/avatarposer.safetensors}" \
  --port 0 --osc-port -1 --vrchat "127.0.0.1:$VRC" --no-vmc --web 0 --web-root "$work/page" \
  --duration 20 --log-every 0 >"$work/serve.log" 2>&1 &
serve_pid=$!
pids+=($serve_pid)
for _ in $(seq 100); do
  grep -q "web page https://" "$work/serve.log" && break
  kill -0 $serve_pid 2>/dev/null || fail "serve exited early"
  sleep 0.1
done
port=$(grep -o 'web page https://127.0.0.1:[0-9]*' "$work/serve.log" | grep -o '[0-9]*$')
[ -n "$port" ] || fail "serve did not log its web port"
fingerprint=$(grep -o 'SHA-256 fingerprint [0-9A-F:]*' "$work/serve.log" | cut -d' ' -f3)
[ -f "$work/config/avatarposer/web-cert.pem" ] || fail "no certificate in XDG_CONFIG_HOME/avatarposer"
sleep 0.2  # oscdump binds

python3 - "$port" "$N" "$fingerprint" >"$work/client.txt" 2>&1 <<'PY' || { cat "$work/client.txt"; fail "the WebSocket client failed"; }
import base64, hashlib, json, math, os, socket, ssl, struct, sys, time
port, n, fingerprint = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
ctx = ssl.create_default_context()
ctx.check_hostname = False
ctx.verify_mode = ssl.CERT_NONE

def connect():
    s = ctx.wrap_socket(socket.create_connection(("127.0.0.1", port), timeout=5),
                        server_hostname="localhost")
    return s

def read_until(s, marker, buf=b""):
    while marker not in buf:
        chunk = s.recv(65536)
        if not chunk:
            break
        buf += chunk
    return buf

# The page over HTTPS, and the certificate the log named.
s = connect()
seen = hashlib.sha256(s.getpeercert(binary_form=True)).hexdigest().upper()
assert ":".join(seen[i:i + 2] for i in range(0, len(seen), 2)) == fingerprint, (seen, fingerprint)
s.sendall(b"GET /app.mjs HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
reply = read_until(s, b"never")
head = reply.split(b"\r\n\r\n")[0].decode().lower()
assert head.startswith("http/1.1 200"), head
assert "content-type: text/javascript" in head, head
s.close()

# The WebSocket.
s = connect()
key = base64.b64encode(os.urandom(16)).decode()
s.sendall(("GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           "Sec-WebSocket-Key: %s\r\nSec-WebSocket-Version: 13\r\n\r\n" % key).encode())
buf = read_until(s, b"\r\n\r\n")
head, buf = buf.split(b"\r\n\r\n", 1)
assert head.startswith(b"HTTP/1.1 101"), head

def send_text(text):
    data = text.encode()
    mask = os.urandom(4)
    hdr = bytes([0x81]) + (bytes([0x80 | len(data)]) if len(data) < 126
                           else bytes([0x80 | 126]) + struct.pack(">H", len(data)))
    s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

def read_frame(buf):
    while True:
        if len(buf) >= 2:
            ln, at = buf[1] & 0x7f, 2
            if ln == 126 and len(buf) >= 4:
                ln, at = struct.unpack(">H", buf[2:4])[0], 4
            if (buf[1] & 0x7f) < 126 or at == 4:
                if len(buf) >= at + ln:
                    return buf[0] & 0x0f, buf[at:at + ln], buf[at + ln:]
        chunk = s.recv(65536)
        if not chunk:
            raise SystemExit("closed")
        buf += chunk

grip = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
trips, bodies = [], 0
for k in range(n):
    t = k / 60.0
    sw = 0.15 * math.sin(2 * math.pi * t)
    f = {"v": 1, "t": t, "user": "quest",
         "head": {"p": [0.0, 1.65, 0.0], "q": [1, 0, 0, 0]},
         "left": {"p": [-0.25, 1.0, -0.15 - sw], "q": grip},
         "right": {"p": [0.25, 1.0, -0.15 + sw], "q": grip}}
    sent = time.perf_counter()
    send_text(json.dumps(f))
    op, payload, buf = read_frame(buf)
    assert op == 1, op
    trips.append((time.perf_counter() - sent) * 1e6)
    body = json.loads(payload)
    assert body["type"] == "body" and body["user"] == "quest" and len(body["positions"]) == 66
    head_y, pelvis_y = body["positions"][46], body["positions"][1]
    assert all(math.isfinite(v) for v in body["positions"]), body
    assert pelvis_y < head_y - 0.3, (pelvis_y, head_y)
    bodies += 1
    time.sleep(max(0.0, 1 / 60.0 - (time.perf_counter() - sent)))
trips.sort()
print("bodies %d; page round trip (frame sent -> body received) mean %.0f us, p50 %.0f us, max %.0f us"
      % (bodies, sum(trips) / len(trips), trips[len(trips) // 2], trips[-1]))
PY
cat "$work/client.txt"
kill -TERM $serve_pid  # as Ctrl-C: serve stops cleanly and logs its summary
for _ in $(seq 50); do
  kill -0 $serve_pid 2>/dev/null || break
  sleep 0.1
done
kill -0 $serve_pid 2>/dev/null && fail "serve did not stop within 5 s of SIGTERM"
wait $serve_pid || fail "serve exited with status $?"
sleep 0.2
poses=$(grep -c '/tracking/trackers/1/position' "$work/vrchat.txt")
[ "$poses" -ge $((N - 1)) ] || fail "oscdump saw $poses hip positions for $N WebSocket frames"
grep -q '/tracking/trackers/head/rotation' "$work/vrchat.txt" || fail "no head rotation"
grep -q "websocket $N, bad messages 0" "$work/serve.log" || fail "serve did not count $N WebSocket frames"
echo "serve_web_e2e: $poses VRChat poses from $N WebSocket frames"
grep -o 'WebSocket message -> body written: [^;]*' "$work/serve.log"
echo "serve_web_e2e: OK"
