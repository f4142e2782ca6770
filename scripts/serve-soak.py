#!/usr/bin/env python3
"""Soak benchmark of `avatarposer serve` (docs/serve.md, "Soak"): USERS simulated users, each
with their own serve process (one user per serve, as deployed today), send valid JSON-lines
frames at RATE Hz for SECONDS, while every serve also gets malformed traffic on both of its
ports: random bytes, broken JSON, absurd times (1e300, 1e20, NaN), positions far outside
any room, unit-less quaternions, unknown OSC addresses, truncated OSC packets. The outputs go to
one sink socket that counts them.

Reports per serve and overall: RSS at start, peak and end (sampled every second), frames
received and dropped, bad messages counted, poses sent, recv->send latency p50/p99/max (serve's
own figures), and the time each took to stop on SIGTERM. Fails (exit 1) when a valid frame was
lost (received != sent or any dropped for its time), when a serve's RSS grew by more than
RSS_SLACK_MB between the end of the first minute (or tenth of the run) and the end, or when a
serve took over a second to stop.

  scripts/serve-soak.py AVATARPOSER [--users 16] [--seconds 600] [--rate 72] [--bad-rate 200]
                        [--model models/avatarposer.safetensors]
"""
import argparse
import json
import math
import os
import random
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time

RSS_SLACK_MB = 8.0


def rss_mb(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def osc_string(s):
    b = s.encode() + b"\0"
    return b + b"\0" * ((4 - len(b) % 4) % 4)


def osc_message(address, types, args):
    out = osc_string(address) + osc_string("," + types)
    for t, a in zip(types, args):
        if t == "s":
            out += osc_string(a)
        elif t == "f":
            out += struct.pack(">f", a)
        elif t == "d":
            out += struct.pack(">d", a)
    return out


def valid_frame(t, phase):
    # A user facing OpenXR -Z, head bobbing, hands swinging, controllers in the neutral hold.
    bob = 0.02 * math.sin(2 * math.pi * 1.5 * t + phase)
    swing = 0.15 * math.sin(2 * math.pi * 0.8 * t + phase)
    grip = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]
    return json.dumps({
        "v": 1, "t": round(t, 6),
        "head": {"p": [0, 1.62 + bob, 0], "q": [1, 0, 0, 0]},
        "left": {"p": [-0.25, 1.0, -0.15 + swing], "q": grip},
        "right": {"p": [0.25, 1.0, -0.15 - swing], "q": grip},
    }).encode()


def bad_datagram(rng, t):
    """(port index 0 JSON / 1 OSC, bytes): one of the malformed kinds."""
    kind = rng.randrange(10)
    if kind == 0:
        return 0, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
    if kind == 1:
        return 0, b'{"v":1,"t":' + str(t).encode() + b',"head":{"p":[0,1'
    if kind == 2:
        return 0, b'{"v":1,"t":' + rng.choice([b"1e300", b"-1e300", b"1e20", b"NaN", b"\"x\""]) + b"}"
    if kind == 3:
        return 0, b'{"v":1,"t":0.5,"head":{"p":"abc","q":[1,0,0]},"right":[]}'
    if kind == 4:
        return 0, b'{"v":1,"head":{"p":[1e30,0,0],"q":[1,0,0,0]},"left":{"p":[0,0,0],"q":[9,9,9,9]}}'
    if kind == 5:
        return 0, b'{"v":2}\n\n{"v":1,"head":7}\n' + b"\xff" * 40
    if kind == 6:
        return 1, osc_message("/avatarposer/frame", "d", [rng.choice([1e300, float("nan"), -1e20])])
    if kind == 7:
        return 1, osc_message("/avatarposer/tracker", "sfffffff", ["tail", 0, 1, 0, 1, 0, 0, 0])
    if kind == 8:
        return 1, osc_message("/some/other", "i", [])[: rng.randrange(1, 16)]
    return 1, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("avatarposer")
    ap.add_argument("--users", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=600)
    ap.add_argument("--rate", type=float, default=72)
    ap.add_argument("--bad-rate", type=float, default=200, help="malformed datagrams/s per serve")
    ap.add_argument("--model", default="models/avatarposer.safetensors")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sink_port = sink.getsockname()[1]
    base = 20000 + (os.getpid() % 1000) * 40
    work = tempfile.mkdtemp(prefix="serve_soak.")
    procs, logs, ports = [], [], []
    for u in range(a.users):
        jp, op = base + 2 * u, base + 2 * u + 1
        log = open(os.path.join(work, f"serve{u}.log"), "w")
        p = subprocess.Popen([a.avatarposer, "serve", "--model", a.model, "--port", str(jp),
                              "--osc-port", str(op), "--vrchat", f"127.0.0.1:{sink_port}",
                              "--vmc", f"127.0.0.1:{sink_port}", "--coords", "openxr",
                              "--log-every", "0"], stdout=log, stderr=subprocess.STDOUT)
        procs.append(p)
        logs.append(log.name)
        ports.append((jp, op))
    deadline = time.time() + 30
    while time.time() < deadline:
        if all("listening" in open(l, errors="replace").read() for l in logs):
            break
        if any(p.poll() is not None for p in procs):
            break
        time.sleep(0.1)
    for u, l in enumerate(logs):
        if "listening" not in open(l, errors="replace").read():
            print(f"serve-soak: serve {u} did not start:\n" + open(l, errors="replace").read())
            for p in procs:
                p.kill()
            return 1

    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent_valid = [0] * a.users
    sent_bad = [0] * a.users
    rss = [[] for _ in range(a.users)]  # (seconds, MB)
    sink_messages = 0
    phases = [rng.uniform(0, 6.28) for _ in range(a.users)]
    start = time.time()
    next_frame = start
    next_rss = start
    frame_dt = 1.0 / a.rate
    bad_per_frame = a.bad_rate / a.rate
    bad_credit = 0.0
    k = 0
    while True:
        now = time.time()
        if now - start >= a.seconds:
            break
        if now >= next_rss:
            for u, p in enumerate(procs):
                rss[u].append((now - start, rss_mb(p.pid)))
            next_rss += 1.0
        if now >= next_frame:
            t = k * frame_dt
            bad_credit += bad_per_frame
            n_bad = int(bad_credit)
            bad_credit -= n_bad
            for u in range(a.users):
                jp, op = ports[u]
                out.sendto(valid_frame(t, phases[u]), ("127.0.0.1", jp))
                sent_valid[u] += 1
                for _ in range(n_bad):
                    which, data = bad_datagram(rng, t)
                    out.sendto(data, ("127.0.0.1", jp if which == 0 else op))
                    sent_bad[u] += 1
            k += 1
            next_frame = start + k * frame_dt
        # Drain the sink while waiting for the next frame.
        timeout = max(0.0, min(next_frame, next_rss) - time.time())
        r, _, _ = select.select([sink], [], [], timeout)
        while r:
            try:
                sink.recv(65536, socket.MSG_DONTWAIT)
                sink_messages += 1
            except BlockingIOError:
                break
    time.sleep(0.5)  # the last frames through
    stop_s = []
    for p in procs:
        t0 = time.time()
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        stop_s.append(time.time() - t0)

    failed = []
    rows = []
    all_p99 = []
    pat = re.compile(r"done after .*received (\d+) frames \(json (\d+), osc (\d+), bad messages "
                     r"(\d+), dropped for their time (\d+)\), sent (\d+) poses.*p50 ([\d.]+) us, "
                     r"p99 ([\d.]+) us, max ([\d.]+) us")
    for u in range(a.users):
        text = open(logs[u], errors="replace").read()
        m = pat.search(text)
        if not m:
            failed.append(f"serve {u}: no final status line (exit {procs[u].returncode})")
            print(text[-2000:])
            continue
        received, json_n, osc_n, bad, dropped, poses = map(int, m.groups()[:6])
        p50, p99, mx = map(float, m.groups()[6:])
        all_p99.append(p99)
        series = rss[u]
        settle = min(60.0, a.seconds / 10)
        settled = [mb for s, mb in series if s >= settle] or [series[-1][1]]
        growth = series[-1][1] - settled[0]
        peak = max(mb for _, mb in series)
        rows.append((u, series[0][1], peak, series[-1][1], growth, sent_valid[u], json_n, dropped,
                     sent_bad[u], bad, poses, p50, p99, mx, stop_s[u]))
        if json_n != sent_valid[u] or dropped != 0:
            failed.append(f"serve {u}: {sent_valid[u]} valid frames sent, {json_n} received, "
                          f"{dropped} dropped for their time")
        if growth > RSS_SLACK_MB:
            failed.append(f"serve {u}: RSS grew by {growth:.1f} MB after the first {settle:.0f} s")
        if stop_s[u] > 1.0 or procs[u].returncode != 0:
            failed.append(f"serve {u}: took {stop_s[u]:.2f} s to stop on SIGTERM, exit "
                          f"{procs[u].returncode}")

    print(f"serve-soak: {a.users} users x {a.seconds:.0f} s, valid frames at {a.rate:g} Hz, "
          f"{a.bad_rate:g} malformed datagrams/s per serve; model {a.model}; "
          f"{sink_messages} output datagrams at the sink")
    print("| user | RSS start / peak / end (MB) | RSS growth after settling (MB) | valid sent / "
          "received / dropped | malformed sent / counted bad | poses sent | latency p50 / p99 / "
          "max (us) | SIGTERM to exit (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for (u, r0, rp, r1, g, vs, vr, dr, bs, bc, ps, p50, p99, mx, st) in rows:
        print(f"| {u} | {r0:.1f} / {rp:.1f} / {r1:.1f} | {g:+.1f} | {vs} / {vr} / {dr} | {bs} / {bc} "
              f"| {ps} | {p50:.1f} / {p99:.1f} / {mx:.1f} | {st:.2f} |")
    if all_p99:
        print(f"serve-soak: worst p99 {max(all_p99):.1f} us, median p99 "
              f"{sorted(all_p99)[len(all_p99) // 2]:.1f} us")
    for f in failed:
        print("serve-soak: FAIL: " + f)
    print("serve-soak: " + ("FAILED" if failed else "passed") + f" (logs in {work})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
