// Runs a take's trackers through the WebAssembly engine (build-web/avatarposer.mjs) for
// test_wasm_parity.cc: node wasm_take.mjs WEB_DIR MODEL TRACKERS_IN POSES_OUT OPTIONS_JSON.
// TRACKERS_IN (little-endian): int32 frames, int32 trackers, then per frame a float64 time and
// per tracker 7 float32 (position, rotation w, x, y, z) and an int32 valid. POSES_OUT: per
// frame an int32 (model frames produced by that push) and the 66 float32 joint positions of
// the latest pose (NaN before the first).
import fs from 'node:fs';
import path from 'node:path';

const [webDir, model, input, output, optionsJson] = process.argv.slice(2);
const mjs = path.resolve(webDir, 'avatarposer.mjs'), wasm = path.resolve(webDir, 'avatarposer.wasm');
if (!fs.existsSync(mjs) || !fs.existsSync(wasm)) {
  console.error(`${mjs} or avatarposer.wasm is missing: run make web-runtime`);
  process.exit(2);
}
const ap = await import(mjs);
const options = { ...JSON.parse(optionsJson), wasmBinary: fs.readFileSync(wasm) };
const engine = await ap.createEngine(fs.readFileSync(model), options);

const buf = fs.readFileSync(input);
const dv = new DataView(buf.buffer, buf.byteOffset, buf.byteLength);
const frames = dv.getInt32(0, true), n = dv.getInt32(4, true);
if (n !== engine.numTrackers) throw new Error(`the model takes ${engine.numTrackers} trackers, the file has ${n}`);
const out = new DataView(new ArrayBuffer(frames * (4 + 66 * 4)));
let at = 8, o = 0;
const trackers = Array.from({ length: n }, () => ({ p: [0, 0, 0], q: [1, 0, 0, 0], valid: true }));
for (let f = 0; f < frames; ++f) {
  const time = dv.getFloat64(at, true);
  at += 8;
  for (const t of trackers) {
    for (let c = 0; c < 3; ++c) t.p[c] = dv.getFloat32(at + 4 * c, true);
    for (let c = 0; c < 4; ++c) t.q[c] = dv.getFloat32(at + 12 + 4 * c, true);
    t.valid = dv.getInt32(at + 28, true) !== 0;
    at += 32;
  }
  out.setInt32(o, engine.push(time, trackers), true);
  const pose = engine.pose();
  for (let i = 0; i < 66; ++i) out.setFloat32(o + 4 + 4 * i, pose ? pose.positions[i] : NaN, true);
  o += 4 + 66 * 4;
}
engine.destroy();
fs.writeFileSync(output, new Uint8Array(out.buffer));
