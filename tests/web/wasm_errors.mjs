// The WebAssembly module's errors (ctest web_wasm_errors): a bad weights file, a wrong tracker
// count, bad options and a destroyed engine throw Errors carrying the C API's message (or the
// module's own, naming the option); a misuse of one engine leaves it working.
// node wasm_errors.mjs WEB_DIR MODEL
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';

const [webDir, model] = process.argv.slice(2);
const mjs = path.resolve(webDir, 'avatarposer.mjs'), wasm = path.resolve(webDir, 'avatarposer.wasm');
if (!fs.existsSync(mjs) || !fs.existsSync(wasm)) {
  console.error(`${mjs} or avatarposer.wasm is missing: run make web-runtime`);
  process.exit(2);
}
const ap = await import(mjs);
const wasmBinary = fs.readFileSync(wasm);
const bytes = fs.readFileSync(model);

await assert.rejects(ap.createEngine(bytes.subarray(0, 4000), { wasmBinary }),
                     /weights\.safetensors: truncated/);
await assert.rejects(ap.createEngine(new Uint8Array(16), { wasmBinary }), /weights\.safetensors/);
await assert.rejects(ap.createEngine('model.safetensors'), /must be a Uint8Array or an ArrayBuffer/);
await assert.rejects(ap.createEngine(bytes, { ik: 'fast' }), /options\.ik must be 'off', 'analytic'/);
await assert.rejects(ap.createEngine(bytes, { floors: 'off' }), /unknown option 'floors'/);
await assert.rejects(ap.createEngine(bytes, { modelFps: 5000 }), /model_fps must be in \[1, 1000\]/);
await assert.rejects(ap.createEngine(bytes, { smoothing: 1 }), /options\.smoothing must be true or false/);

const e = await ap.createEngine(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.length),
                                { coords: 'openxr' });
assert.equal(e.numTrackers, 3);
const rest = [{ p: [0, 1.5, 0], q: [1, 0, 0, 0] }, { p: [-0.68, 1.37, 0], q: [1, 0, 0, 0] },
              { p: [0.68, 1.37, 0], q: [1, 0, 0, 0], valid: true }];
assert.throws(() => e.push(0, rest.slice(0, 2)), /ap_engine_push: the model takes 3 trackers, got 2/);
assert.throws(() => e.push(0, [...rest, rest[0], rest[0]]), /the model takes 3 trackers, got 5/);
assert.throws(() => e.push(0, [rest[0], { p: [0, 1] }, rest[2]]), /trackers\[1\] must be/);
assert.equal(e.pose(), null);
assert.equal(e.push(0, rest), 1);  // still works
const pose = e.pose();
assert.equal(pose.positions.length, 66);
assert.ok(Math.abs(pose.positions[15 * 3 + 1] - 1.5) < 1e-4);  // the head joint on the head tracker
assert.throws(() => e.beginTPose(-1), /seconds/);
assert.throws(() => e.setCalibration({ headHeight: 0, wristSpan: 0 }), /deviceRotation must be 4/);
const xr = ap.calibrationXrDevices();
assert.throws(() => e.setCalibration({ ...xr, headHeight: 9 }), /ap_engine_set_calibration: calibration: a head height of 9.000000 m/);
e.setCalibration(xr);
assert.deepEqual(e.getCalibration().deviceOffset[0].map((x) => Math.round(x * 100)), [0, -7, -9]);
assert.throws(() => ap.calibrationSetStature(xr, 9, 0), /height outside/);
assert.ok(ap.calibrationSetStature(xr, 1.8, 0).headHeight > 1.5);
e.beginTPose(1);
assert.equal(e.tposeState().state, 'capturing');
e.destroy();
assert.throws(() => e.push(0, rest), /push: the engine was destroyed/);
assert.deepEqual([ap.jointNames[0], ap.jointNames[15], ap.jointParents[21]], ['pelvis', 'head', 19]);
console.log('web_wasm_errors: every error came back as an Error with its message');
