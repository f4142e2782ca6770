// bench.mjs: milliseconds per model frame of the WebAssembly runtime, in node or a browser, for
// `make bench` (scripts/bench.sh) and the WebXR page. `make web-runtime` copies it next to
// avatarposer.mjs in build-web/.
//   node build-web/bench.mjs [MODEL] [STEPS]   (default models/avatarposer.safetensors, 1000)
//     prints one line per measurement: "wasm network-step f32 0.351 ms" and so on.
//   import { bench } from './bench.mjs';  await bench(weightsBytes, {steps, wasmBinary})
//     -> {networkStep: {f32, int8}, engineFrame: {f32, int8}} in ms per model frame, each the
//     fastest of 5 rounds of `steps` (network_step.h):
//     networkStep: one PoseNetwork::Stream step with a full window (the native bench's step);
//     engineFrame: createEngine's push and pose per model frame (features, network, FK, IK,
//     filter) on trackers swinging at 60 Hz.
import { createEngine, loadRuntime } from './avatarposer.mjs';

const kPrecisions = { f32: 1, int8: 3 };  // ap_precision
const kNodeFs = 'node:fs';  // a variable: bundlers for the page leave the node-only import alone

function swinging(k) {
  const s = Math.sin(k / 20), c = Math.cos(k / 25);
  return [
    { p: [0.05 * s, 1.5 + 0.02 * c, 0.1 * s], q: [Math.cos(0.1 * s), 0, Math.sin(0.1 * s), 0] },
    { p: [0.6 - 0.2 * c, 1.3 + 0.1 * s, 0.2 * s], q: [1, 0, 0, 0] },
    { p: [-0.6 + 0.2 * s, 1.3 - 0.1 * c, -0.2 * s], q: [1, 0, 0, 0] },
  ];
}

export async function bench(weightsBytes, { steps = 1000, wasmBinary } = {}) {
  const M = await loadRuntime({ wasmBinary });
  const path = '/bench.safetensors';
  M.FS.writeFile(path, weightsBytes);
  const cpath = M._malloc(path.length + 1);
  M.stringToUTF8(path, cpath, path.length + 1);
  const result = { networkStep: {}, engineFrame: {} };
  try {
    for (const [name, p] of Object.entries(kPrecisions)) {
      const s = M._ap_web_time_network_step(cpath, p, steps);
      if (s < 0) throw new Error(`bench: the network step failed at ${name}`);
      result.networkStep[name] = 1000 * s;
      const engine = await createEngine(weightsBytes, { precision: name });
      for (let k = 0; k < 100; ++k) engine.push(k / 60, swinging(k));
      let best = Infinity;
      for (let round = 0, k = 100; round < 5; ++round) {
        let frames = 0;
        const t0 = performance.now();
        for (let i = 0; i < steps; ++i, ++k) {
          frames += engine.push(k / 60, swinging(k));
          engine.pose();
        }
        best = Math.min(best, (performance.now() - t0) / frames);
      }
      result.engineFrame[name] = best;
      engine.destroy();
    }
  } finally {
    M._free(cpath);
    M.FS.unlink(path);
  }
  return result;
}

if (typeof process !== 'undefined' && process.argv && import.meta.url.endsWith(process.argv[1])) {
  const fs = await import(kNodeFs);
  const here = new URL('.', import.meta.url);
  const model = process.argv[2] || new URL('../models/avatarposer.safetensors', here);
  const r = await bench(fs.readFileSync(model), {
    steps: Number(process.argv[3] || 1000),
    wasmBinary: fs.readFileSync(new URL('avatarposer.wasm', here)),
  });
  for (const [what, by] of Object.entries({ 'network-step': r.networkStep, 'engine-frame': r.engineFrame }))
    for (const [p, ms] of Object.entries(by)) console.log(`wasm ${what} ${p} ${ms.toFixed(3)} ms`);
}
