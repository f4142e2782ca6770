// avatarposer.mjs: the AvatarPoser runtime (src/core, src/runtime: the C API of
// include/avatarposer/avatarposer.h) in WebAssembly, as an ES module for browsers and node.
// `make web-runtime` builds build-web/avatarposer.mjs (emscripten's loader followed by this file)
// and build-web/avatarposer.wasm, which the module finds next to itself (import.meta.url).
//
//   import { createEngine } from './avatarposer.mjs';
//   const bytes = new Uint8Array(await (await fetch('avatarposer.safetensors')).arrayBuffer());
//   const engine = await createEngine(bytes, { coords: 'openxr', floor: 'clamp' });
//   engine.push(t, [{ p: [x, y, z], q: [w, x, y, z], valid: true }, left, right]);
//   const pose = engine.pose();  // null until the first model frame
//
// In node, hand it the .wasm's bytes (emscripten's web loader fetches it otherwise):
//   createEngine(bytes, { wasmBinary: fs.readFileSync('build-web/avatarposer.wasm') })
//
// Exports:
//   loadRuntime({wasmBinary, locateFile} = {}) -> Promise of emscripten's module object:
//     instantiates the module once (the first call's options count, until a load fails: then the
//     next call tries again; createEngine calls it with its own). The exports below but
//     createEngine need it done.
//   createEngine(weightsBytes, options = {}) -> Promise<Engine>: weightsBytes is the
//     .safetensors file (Uint8Array, ArrayBuffer or another ArrayBufferView); ap_engine_create.
//     options (each optional, the C API's defaults):
//       ik: 'analytic' | 'off' | 'adam' | 'lm'      ikWristRotation: false
//       smoothing: true (the weights' own filter) | false
//       floor: 'off' | 'clamp' (feet above the floor) | 'plant' (and held where they stand)
//       floorY: 0        modelFps: 60        easeS: 0.25        resetGapS: 2
//       precision: 'auto' | 'f32' | 'bf16' | 'int8'
//       coords: 'smpl' (the C API's frame) | 'openxr' | 'unity': push() takes its trackers and
//         pose() gives the body in that convention (ap_convert_trackers / ap_convert_pose). The
//         calibration is the C API's whatever the coords (device_rotation and device_offset are
//         in the joints' own frames).
//       wasmBinary, locateFile: for loadRuntime.
//     Throws an Error with the C API's message for a bad file or option, or with this module's
//     for an option name or value it does not know.
//   calibrationXrDevices() -> Calibration (ap_calibration_xr_devices): headset and controllers'
//     grip poses; calibrationXrHands() (ap_calibration_xr_hands): the headset and the tracked
//     hands' wrist joint poses.
//   calibrationSetStature(cal, statureM, armSpanM) -> a new Calibration with the size set
//     (ap_calibration_set_stature; 0: unknown); throws for a height outside (0.5, 3) m or a span
//     outside (0.5, 3.5) m.
//   jointNames: the 22 SMPL joint names (ap_joint_name); jointParents: their parents
//     (ap_joint_parent, -1 for the pelvis). Empty arrays until loadRuntime is done.
//   createAvatarposerModule (default export): emscripten's module factory itself.
//
// Engine (each call is the C API call on its ap_engine; a failed one throws an Error with
// ap_engine_last_error's message):
//   numTrackers: 3, or 4 for a four-input model (head, left wrist, right wrist[, pelvis]).
//   push(timeSeconds, trackers) -> the number of model frames produced (ap_engine_push);
//     trackers: numTrackers objects {p: [x, y, z], q: [w, x, y, z], valid: true} (metres,
//     valid false: tracking lost, the last pose is held; omitted: true).
//   pose() -> null before the first frame, else {time, positions: Float32Array(66) (x, y, z per
//     joint), localRotations: Float32Array(88) (w, x, y, z per joint; [0] the pelvis' global
//     orientation), globalRotations: Float32Array(88), rootTranslation: Float32Array(3),
//     tracking: bool}, fresh arrays each call.
//   setCalibration(cal | null), getCalibration() -> Calibration: {headHeight, wristSpan,
//     deviceRotation: [[w, x, y, z] x 4], deviceOffset: [[x, y, z] x 4]} (head, left, right,
//     pelvis); null: none (the trackers are the joints).
//   beginTPose(seconds); tposeState() -> {state: 'none' | 'capturing' | 'done' | 'failed',
//     message}.
//   reset(); destroy() (then every call throws).
// Nothing is allocated in the WebAssembly heap per frame: each engine keeps one buffer for its
// trackers, its pose and its calibration.

let runtime = null;  // the promise of {M, L}: the module and the structs' layout
let ready = null;    // the same, once resolved

export let jointNames = [];
export let jointParents = [];

// Byte offsets of the C API's structs in this build, read from ap_web_layout (web_api.cc).
function readLayout(M) {
  const names = [
    'tracker', 'trackerPosition', 'trackerRotation', 'trackerValid',
    'options', 'modelFps', 'ik', 'ikWristRotation', 'easeS', 'resetGapS', 'smoothing', 'floor',
    'floorY', 'precision',
    'pose', 'poseTime', 'poseLocal', 'poseGlobal', 'posePosition', 'poseRoot', 'poseTracking',
    'calibration', 'headHeight', 'wristSpan', 'deviceRotation', 'deviceOffset',
  ];
  const at = M._ap_web_layout() >> 2;
  const L = {};
  names.forEach((n, i) => { L[n] = M.HEAP32[at + i]; });
  return L;
}

// The promise of {M, L}, the module instantiated on the first call.
function instantiate(options) {
  if (!runtime) {
    const config = {};
    if (options.wasmBinary) config.wasmBinary = options.wasmBinary;
    if (options.locateFile) config.locateFile = options.locateFile;
    runtime = createAvatarposerModule(config).then((M) => {
      const L = readLayout(M);
      L.scratch = M._malloc(L.calibration);  // the module-wide calibration calls' struct
      if (!L.scratch) throw new Error('avatarposer: out of WebAssembly memory');
      const names = [], parents = [];
      for (let j = 0; M._ap_joint_name(j); ++j) {
        names.push(M.UTF8ToString(M._ap_joint_name(j)));
        parents.push(M._ap_joint_parent(j));
      }
      jointNames = names;
      jointParents = parents;
      ready = { M, L };
      return ready;
    }, (e) => {
      runtime = null;  // a later call may try again (with a wasmBinary, another locateFile)
      throw e;
    });
  }
  return runtime;
}

export function loadRuntime(options = {}) {
  return instantiate(options).then((r) => r.M);
}

function loaded(who) {
  if (!ready) throw new Error(`${who}: the runtime is not loaded yet (await loadRuntime() first)`);
  return ready;
}

function enumValue(who, name, value, table) {
  const i = table.indexOf(value);
  if (i < 0) {
    throw new Error(`${who}: options.${name} must be ${table.map((s) => `'${s}'`).join(', ')}` +
                    `, got ${JSON.stringify(value)}`);
  }
  return i;
}

const kIk = ['off', 'analytic', 'adam', 'lm'];  // ap_ik
const kFloor = ['off', 'clamp', 'plant'];
const kPrecision = ['auto', 'f32', 'bf16', 'int8'];  // ap_precision
const kCoords = ['smpl', 'openxr', 'unity'];         // ap_coords
const kTPose = ['none', 'capturing', 'done', 'failed'];  // ap_tpose_state
const kOptions = ['ik', 'ikWristRotation', 'smoothing', 'floor', 'floorY', 'modelFps', 'easeS',
                  'resetGapS', 'precision', 'coords', 'wasmBinary', 'locateFile'];

function writeCalibration(M, L, at, cal, who) {
  if (!cal || typeof cal !== 'object') throw new Error(`${who}: the calibration must be an object`);
  const rot = cal.deviceRotation, off = cal.deviceOffset;
  const ok = (a, n) => Array.isArray(a) && a.length === 4 && a.every((r) => r && r.length === n);
  if (!ok(rot, 4) || !ok(off, 3)) {
    throw new Error(`${who}: deviceRotation must be 4 [w, x, y, z] and deviceOffset 4 [x, y, z]`);
  }
  M._ap_calibration_default(at);
  M.HEAPF64[(at + L.headHeight) >> 3] = cal.headHeight ?? 0;
  M.HEAPF64[(at + L.wristSpan) >> 3] = cal.wristSpan ?? 0;
  for (let i = 0; i < 4; ++i) {
    for (let c = 0; c < 4; ++c) M.HEAPF32[((at + L.deviceRotation) >> 2) + 4 * i + c] = rot[i][c];
    for (let c = 0; c < 3; ++c) M.HEAPF32[((at + L.deviceOffset) >> 2) + 3 * i + c] = off[i][c];
  }
}

function readCalibration(M, L, at) {
  const rot = [], off = [];
  for (let i = 0; i < 4; ++i) {
    const r = (at + L.deviceRotation) >> 2, o = (at + L.deviceOffset) >> 2;
    rot.push(Array.from(M.HEAPF32.subarray(r + 4 * i, r + 4 * i + 4)));
    off.push(Array.from(M.HEAPF32.subarray(o + 3 * i, o + 3 * i + 3)));
  }
  return {
    headHeight: M.HEAPF64[(at + L.headHeight) >> 3],
    wristSpan: M.HEAPF64[(at + L.wristSpan) >> 3],
    deviceRotation: rot,
    deviceOffset: off,
  };
}

export function calibrationXrDevices() {
  const { M, L } = loaded('calibrationXrDevices');
  M._ap_calibration_xr_devices(L.scratch);
  return readCalibration(M, L, L.scratch);
}

export function calibrationXrHands() {
  const { M, L } = loaded('calibrationXrHands');
  M._ap_calibration_xr_hands(L.scratch);
  return readCalibration(M, L, L.scratch);
}

export function calibrationSetStature(cal, statureM, armSpanM) {
  const { M, L } = loaded('calibrationSetStature');
  writeCalibration(M, L, L.scratch, cal, 'calibrationSetStature');
  if (M._ap_calibration_set_stature(L.scratch, statureM, armSpanM) !== 0) {
    throw new Error(`calibrationSetStature: a height outside (0.5, 3) m or an arm span outside ` +
                    `(0.5, 3.5) m (got ${statureM}, ${armSpanM})`);
  }
  return readCalibration(M, L, L.scratch);
}

// ap_options from the JavaScript options, into the struct at `at`.
function writeOptions(M, L, at, options) {
  const who = 'createEngine';
  for (const k of Object.keys(options)) {
    if (!kOptions.includes(k)) throw new Error(`${who}: unknown option '${k}' (${kOptions.join(', ')})`);
  }
  M._ap_options_default(at);
  const i32 = (off, v) => { M.HEAP32[(at + off) >> 2] = v; };
  const f64 = (off, v) => { M.HEAPF64[(at + off) >> 3] = v; };
  const bool = (name, v) => {
    if (typeof v !== 'boolean') throw new Error(`${who}: options.${name} must be true or false`);
    return v ? 1 : 0;
  };
  if (options.ik !== undefined) i32(L.ik, enumValue(who, 'ik', options.ik, kIk));
  if (options.ikWristRotation !== undefined) {
    i32(L.ikWristRotation, bool('ikWristRotation', options.ikWristRotation));
  }
  if (options.smoothing !== undefined) i32(L.smoothing, bool('smoothing', options.smoothing));
  if (options.floor !== undefined) i32(L.floor, enumValue(who, 'floor', options.floor, kFloor));
  if (options.precision !== undefined) {
    i32(L.precision, enumValue(who, 'precision', options.precision, kPrecision));
  }
  for (const [name, off] of [['floorY', L.floorY], ['modelFps', L.modelFps], ['easeS', L.easeS],
                             ['resetGapS', L.resetGapS]]) {
    if (options[name] === undefined) continue;
    if (typeof options[name] !== 'number') throw new Error(`${who}: options.${name} must be a number`);
    f64(off, options[name]);
  }
}

function toBytes(weightsBytes) {
  if (weightsBytes instanceof Uint8Array) return weightsBytes;
  if (weightsBytes instanceof ArrayBuffer) return new Uint8Array(weightsBytes);
  if (ArrayBuffer.isView(weightsBytes)) {
    return new Uint8Array(weightsBytes.buffer, weightsBytes.byteOffset, weightsBytes.byteLength);
  }
  throw new Error('createEngine: weightsBytes must be a Uint8Array or an ArrayBuffer of the ' +
                  '.safetensors file');
}

const kWeightsPath = '/weights.safetensors';
const kErrorBytes = 1024;

export async function createEngine(weightsBytes, options = {}) {
  const bytes = toBytes(weightsBytes);
  const { M, L } = await instantiate(options);
  const coords = options.coords === undefined ? 0 :
    enumValue('createEngine', 'coords', options.coords, kCoords);
  // One block for the engine's life: 4 trackers, a pose, a calibration, a pointer slot; the
  // options and the error buffer of the create call go in the same place first.
  const maxTrackers = 4;
  const trackersAt = 0, poseAt = maxTrackers * L.tracker, calAt = poseAt + L.pose;
  const slotAt = calAt + L.calibration;
  const size = Math.max(slotAt + 8, L.options + kErrorBytes);
  const block = M._malloc(size);
  if (!block) throw new Error('createEngine: out of WebAssembly memory');
  let engine = 0;
  try {
    writeOptions(M, L, block, options);
    M.FS.writeFile(kWeightsPath, bytes);
    const err = block + L.options;
    engine = M._ap_engine_create(pathPtr(M), block, err, kErrorBytes);
    M.FS.unlink(kWeightsPath);
    if (!engine) throw new Error(M.UTF8ToString(err));
  } catch (e) {
    M._free(block);
    throw e;
  }
  return new Engine(M, L, engine, block, { trackersAt, poseAt, calAt, slotAt, maxTrackers },
                    coords);
}

// The weights path as a C string, in a buffer allocated once.
let pathBuffer = 0;
function pathPtr(M) {
  if (!pathBuffer) {
    const n = M.lengthBytesUTF8(kWeightsPath) + 1;
    pathBuffer = M._malloc(n);
    M.stringToUTF8(kWeightsPath, pathBuffer, n);
  }
  return pathBuffer;
}

class Engine {
  #M; #L; #e; #block; #at; #coords;

  constructor(M, L, e, block, at, coords) {
    this.#M = M;
    this.#L = L;
    this.#e = e;
    this.#block = block;
    this.#at = at;
    this.#coords = coords;
    this.numTrackers = M._ap_engine_num_trackers(e);
  }

  #live(who) {
    if (!this.#e) throw new Error(`${who}: the engine was destroyed`);
    return this.#e;
  }

  #fail(who) {
    throw new Error(this.#M.UTF8ToString(this.#M._ap_engine_last_error(this.#e)) ||
                    `${who}: failed`);
  }

  push(timeSeconds, trackers) {
    const e = this.#live('push'), M = this.#M, L = this.#L;
    if (!Array.isArray(trackers)) throw new Error('push: trackers must be an array');
    const at = this.#block + this.#at.trackersAt;
    // Only as many as the buffer holds: a wrong count is the C API's error, before it reads any.
    const n = Math.min(trackers.length, this.#at.maxTrackers);
    const f32 = M.HEAPF32, i32 = M.HEAP32;
    for (let i = 0; i < n; ++i) {
      const t = trackers[i], base = at + i * L.tracker;
      if (!t || !t.p || t.p.length !== 3 || !t.q || t.q.length !== 4) {
        throw new Error(`push: trackers[${i}] must be {p: [x, y, z], q: [w, x, y, z], valid}`);
      }
      const p = (base + L.trackerPosition) >> 2, q = (base + L.trackerRotation) >> 2;
      f32[p] = t.p[0]; f32[p + 1] = t.p[1]; f32[p + 2] = t.p[2];
      f32[q] = t.q[0]; f32[q + 1] = t.q[1]; f32[q + 2] = t.q[2]; f32[q + 3] = t.q[3];
      i32[(base + L.trackerValid) >> 2] = t.valid === undefined || t.valid ? 1 : 0;
    }
    if (this.#coords) M._ap_convert_trackers(this.#coords, at, n);
    const produced = M._ap_engine_push(e, timeSeconds, at, trackers.length);
    if (produced < 0) this.#fail('push');
    return produced;
  }

  pose() {
    const e = this.#live('pose'), M = this.#M, L = this.#L;
    const at = this.#block + this.#at.poseAt;
    if (M._ap_engine_get_pose(e, at) !== 0) return null;
    if (this.#coords) M._ap_convert_pose(this.#coords, at);
    const f = (off, n) => M.HEAPF32.slice((at + off) >> 2, ((at + off) >> 2) + n);
    return {
      time: M.HEAPF64[(at + L.poseTime) >> 3],
      positions: f(L.posePosition, 66),
      localRotations: f(L.poseLocal, 88),
      globalRotations: f(L.poseGlobal, 88),
      rootTranslation: f(L.poseRoot, 3),
      tracking: M.HEAP32[(at + L.poseTracking) >> 2] !== 0,
    };
  }

  setCalibration(cal) {
    const e = this.#live('setCalibration'), M = this.#M;
    const at = this.#block + this.#at.calAt;
    if (cal !== null && cal !== undefined) writeCalibration(M, this.#L, at, cal, 'setCalibration');
    if (M._ap_engine_set_calibration(e, cal === null || cal === undefined ? 0 : at) !== 0) {
      this.#fail('setCalibration');
    }
  }

  getCalibration() {
    const e = this.#live('getCalibration'), M = this.#M, L = this.#L;
    const at = this.#block + this.#at.calAt;
    M._ap_calibration_default(at);  // sets struct_size
    if (M._ap_engine_get_calibration(e, at) !== 0) throw new Error('getCalibration: failed');
    return readCalibration(M, L, at);
  }

  beginTPose(seconds) {
    const e = this.#live('beginTPose');
    if (this.#M._ap_engine_begin_tpose(e, seconds) !== 0) this.#fail('beginTPose');
  }

  tposeState() {
    const e = this.#live('tposeState'), M = this.#M;
    const slot = this.#block + this.#at.slotAt;
    const state = M._ap_engine_tpose_state(e, slot);
    return { state: kTPose[state], message: M.UTF8ToString(M.HEAPU32[slot >> 2]) };
  }

  reset() {
    this.#M._ap_engine_reset(this.#live('reset'));
  }

  destroy() {
    if (!this.#e) return;
    this.#M._ap_engine_destroy(this.#e);
    this.#M._free(this.#block);
    this.#e = 0;
  }
}
