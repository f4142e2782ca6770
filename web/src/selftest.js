// The WebXR page's self-test (tests/web/run-webxr.sh, ?selftest=DEVICES.csv&ref=POSITIONS.csv):
// replays a take's device poses through IWER's emulated Quest 3, one CSV row per XR frame (the
// headset's pose and both controllers' grip poses; a row whose controller is lost disconnects
// it), so the page reads them back through WebXR as it reads a real headset. The engine runs
// on the take's clock. At the end it compares the page's bodies with `avatarposer run
// --positions` on the same take (matched by time) and sets document.title to
//   "ok rows R bodies B matched N mpjpe M cm max X cm lost L readback E mm A deg"
// or "error: ...". DEVICES.csv is `avatarposer trackers --devices xr --coords openxr`, REF.csv
// is in the API frame: the openxr map (runtime/coords.h, (-x, y, -z)) is applied to compare.

import { Matrix4, Quaternion, Vector3 } from 'three';
import { metaQuest3 } from 'iwer';

async function fetchCsv(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  const lines = (await r.text()).split('\n').filter((l) => l && !/^[a-z#]/i.test(l));
  return lines.map((l) => l.split(',').map(Number));
}

export class Selftest {
  static async load(devicesUrl, refUrl, device, page) {
    if (!device) throw new Error('selftest: no emulated device');
    const rows = await fetchCsv(devicesUrl);
    const ref = refUrl ? await fetchCsv(refUrl) : [];
    if (rows.length < 2) throw new Error(`${devicesUrl}: ${rows.length} rows`);
    return new Selftest(rows, ref, device, page);
  }

  constructor(rows, ref, device, page) {
    this.rows = rows;
    this.ref = new Map(ref.map((r) => [r[0].toFixed(4), r]));
    this.device = device;
    this.page = page;
    this.next = 0; // the row the emulated devices show in the coming frame
    this.applied = -1;
    this.bodies = [];
    this.lastBodyTime = -1;
    this.lostFrames = 0;
    this.readback = 0; // largest distance between a set and a read device position, m
    this.readbackDeg = 0; // and angle between the orientations, degrees
    this.done = false;
    // IWER moves a controller by its target-ray pose; the grip pose (what the page reads) is
    // that pose times the Quest 3 controllers' grip offset, so the grip rows are set as
    // row * offset^-1.
    this.gripOffsetInverse = ['left', 'right'].map((side) =>
      new Matrix4().fromArray(metaQuest3.controllerConfig.layout[side].gripOffsetMatrix).invert(),
    );
    this.m = new Matrix4();
    this.p = new Vector3();
    this.q = new Quaternion();
    this.s = new Vector3();
  }

  // The take time of the row the devices show now (the frame's clock); null before the first.
  time() {
    return this.applied >= 0 ? this.rows[this.applied][0] : null;
  }

  // Called after the page pushed a frame: record the body, check what the page read, and move
  // the devices to the next row.
  afterFrame(page) {
    if (this.done) return;
    if (this.applied >= 0) {
      const row = this.rows[this.applied];
      page.devices.forEach((d, i) => {
        const lost = Number.isNaN(row[1 + 7 * i]);
        if (lost === d.valid) this.fail(`row ${this.applied}: tracker ${i} ${d.valid ? 'seen' : 'lost'}, want ${lost ? 'lost' : 'seen'}`);
        if (lost) {
          ++this.lostFrames;
          return;
        }
        const e = Math.hypot(d.p[0] - row[1 + 7 * i], d.p[1] - row[2 + 7 * i], d.p[2] - row[3 + 7 * i]);
        const dot = d.q[0] * row[4 + 7 * i] + d.q[1] * row[5 + 7 * i] + d.q[2] * row[6 + 7 * i] + d.q[3] * row[7 + 7 * i];
        this.readback = Math.max(this.readback, e);
        this.readbackDeg = Math.max(this.readbackDeg, (2 * Math.acos(Math.min(1, Math.abs(dot))) * 180) / Math.PI);
      });
      const body = page.link ? page.pcBody : page.body;
      if (body) {
        const t = page.link ? body.t : body.time;
        if (t !== this.lastBodyTime) {
          this.lastBodyTime = t;
          this.bodies.push({ t, positions: Float32Array.from(body.positions) });
        }
      }
    }
    if (this.next >= this.rows.length) {
      // Bodies from the PC come back a little later: wait for them.
      if (!page.link || ++this.waited > 120) this.finish();
      return;
    }
    this.show(this.rows[this.next]);
    this.applied = this.next++;
    this.waited = 0;
  }

  show(row) {
    const d = this.device;
    d.position.set(row[1], row[2], row[3]);
    d.quaternion.set(row[5], row[6], row[7], row[4]);
    ['left', 'right'].forEach((side, k) => {
      const c = d.controllers[side];
      const at = 8 + 7 * k;
      const lost = Number.isNaN(row[at]);
      if (c.connected === lost) c.connected = !lost;
      if (lost) return;
      this.p.set(row[at], row[at + 1], row[at + 2]);
      this.q.set(row[at + 4], row[at + 5], row[at + 6], row[at + 3]);
      this.m.compose(this.p, this.q, this.s.set(1, 1, 1)).multiply(this.gripOffsetInverse[k]);
      this.m.decompose(this.p, this.q, this.s);
      c.position.set(this.p.x, this.p.y, this.p.z);
      c.quaternion.set(this.q.x, this.q.y, this.q.z, this.q.w);
    });
  }

  fail(text) {
    if (this.done) return;
    this.done = true;
    console.error('selftest: ' + text);
    document.title = 'error: ' + text;
  }

  finish() {
    this.done = true;
    let sum = 0;
    let max = 0;
    let n = 0;
    for (const b of this.bodies) {
      const r = this.ref.get(b.t.toFixed(4));
      if (!r) continue;
      let frame = 0;
      for (let j = 0; j < 22; ++j) {
        const [x, y, z] = [-r[1 + 3 * j], r[2 + 3 * j], -r[3 + 3 * j]];
        frame += Math.hypot(b.positions[3 * j] - x, b.positions[3 * j + 1] - y, b.positions[3 * j + 2] - z);
      }
      frame /= 22;
      sum += frame;
      max = Math.max(max, frame);
      ++n;
    }
    if (this.ref.size && n === 0) {
      document.title = `error: none of the ${this.bodies.length} bodies has a reference frame at its time`;
      return;
    }
    const cm = (m) => (100 * m).toFixed(4);
    const text =
      `ok rows ${this.rows.length} bodies ${this.bodies.length} matched ${n} mpjpe ${cm(n ? sum / n : 0)} cm ` +
      `max ${cm(max)} cm lost ${this.lostFrames} readback ${(1000 * this.readback).toFixed(4)} mm ${this.readbackDeg.toFixed(4)} deg`;
    // The result stands once the session has ended and the page shows its desktop view of the
    // last body (the screenshot).
    const session = this.page.scene.renderer.xr.getSession();
    const show = () => setTimeout(() => (document.title = text), 500);
    if (session) session.end().then(show);
    else show();
    window.apSelftestBodies = this.bodies;
  }
}
