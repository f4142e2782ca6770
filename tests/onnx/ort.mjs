// onnxruntime (npm onnxruntime-node, tools/onnxruntime) on the graphs `avatarposer onnx` writes:
//   node ort.mjs parity NODE_MODULES GRAPH.onnx REFDIR   the engine's outputs (onnx_reference
//       dump) within 1e-4: full window (8 windows as one batch, a 10-frame window) or streaming
//       (150 steps, the caches fed back), by the graph's inputs
//   node ort.mjs bench NODE_MODULES GRAPH.onnx REFDIR   ms per call (a 40-frame window, or a
//       step on a full cache) on one thread (intra_op 1), CPU time, best of 5, on REFDIR's frames
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import path from 'node:path';

const [mode, modules, graph, arg] = process.argv.slice(2);
if (!['parity', 'bench'].includes(mode) || !arg) {
  console.error('usage: node ort.mjs parity|bench NODE_MODULES GRAPH.onnx REFDIR');
  process.exit(2);
}
let ort;
try {
  ort = createRequire(path.join(path.resolve(modules), 'x.js'))('onnxruntime-node');
} catch (e) {
  console.error(`onnxruntime-node is not in ${modules}: run scripts/install-deps.sh (${e.message})`);
  process.exit(1);
}
const session = await ort.InferenceSession.create(graph, {
  intraOpNumThreads: 1,
  interOpNumThreads: 1,
  executionMode: 'sequential',
  graphOptimizationLevel: 'all',
});
const streaming = session.inputNames.includes('past_keys');
const f32 = (data, dims) => new ort.Tensor('float32', data, dims);

// The caches of `batch` fresh streams and a step's feeds.
function freshState(batch, layers, window, dModel) {
  const n = batch * layers * (window - 1) * dModel;
  const dims = [batch, layers, window - 1, dModel];
  return {
    past_keys: f32(new Float32Array(n), dims),
    past_values: f32(new Float32Array(n), dims),
    past_frames: new ort.Tensor('int64', new BigInt64Array(batch), [batch]),
  };
}
const stepFeeds = (features, state) => ({ features, ...state });
const nextState = (r) => ({ past_keys: r.keys, past_values: r.values, past_frames: r.frames });

const ref = JSON.parse(readFileSync(path.join(arg, 'reference.json'), 'utf8'));
const read = (name) => {
  const b = readFileSync(path.join(arg, name));
  return new Float32Array(b.buffer, b.byteOffset, b.byteLength / 4);
};

if (mode === 'parity') {
  const F = ref.input_dim, W = ref.window, O = ref.output_dim;
  let worst = 0;
  const compare = (what, got, want) => {
    if (got.length !== want.length) throw new Error(`${what}: ${got.length} outputs, want ${want.length}`);
    let d = 0;
    for (let i = 0; i < got.length; ++i) d = Math.max(d, Math.abs(got[i] - want[i]));
    if (!(d <= 1e-4)) throw new Error(`${what}: differs from the engine by ${d} (> 1e-4)`);
    worst = Math.max(worst, d);
    return d;
  };
  if (!streaming) {
    const r = await session.run({ window: f32(read('windows.f32'), [ref.windows, W, F]) });
    const d1 = compare('full windows', r.pose.data, read('window_out.f32'));
    const s = await session.run({ window: f32(read('short_window.f32'), [1, ref.short_frames, F]) });
    const d2 = compare(`${ref.short_frames}-frame window`, s.pose.data, read('short_out.f32'));
    console.log(`onnxruntime full window vs engine on ${ref.take}: ${ref.windows} windows of ${W} ` +
      `frames max |diff| ${d1.toExponential(2)}, a ${ref.short_frames}-frame window ${d2.toExponential(2)}`);
  } else {
    // Two streams in one batch: row 0 from the first frame, row 1 from frame late_start on (a
    // reset row: zero caches, past_frames 0; zeros before), each against the engine's stream.
    const feats = read('stream_in.f32'), want = read('stream_out.f32'), late = read('late_out.f32');
    const T = ref.stream_frames, L = ref.late_start, rowCache = ref.layers * (W - 1) * ref.d_model;
    let state = freshState(2, ref.layers, W, ref.d_model);
    const got = new Float32Array(T * O), gotLate = new Float32Array((T - L) * O);
    const x = new Float32Array(2 * F);
    for (let t = 0; t < T; ++t) {
      x.set(feats.subarray(t * F, (t + 1) * F), 0);
      if (t >= L) x.set(feats.subarray(t * F, (t + 1) * F), F);
      if (t === L) {
        for (const k of ['past_keys', 'past_values']) state[k].data.fill(0, rowCache);
        state.past_frames.data[1] = 0n;
      }
      const r = await session.run(stepFeeds(f32(x, [2, F]), state));
      got.set(r.pose.data.subarray(0, O), t * O);
      if (t >= L) gotLate.set(r.pose.data.subarray(O, 2 * O), (t - L) * O);
      state = nextState(r);
    }
    const frames = state.past_frames.data;
    if (frames[0] !== BigInt(W - 1) || frames[1] !== BigInt(W - 1))
      throw new Error(`frames output ${frames} after full caches, want ${W - 1} each`);
    compare('streaming steps', got, want);
    compare(`the stream started at frame ${L} in the same batch`, gotLate, late);
    console.log(`onnxruntime streaming step vs engine on ${ref.take}: ${T} steps (caches fed ` +
      `back), a second stream from frame ${L} in the same batch: max |diff| ${worst.toExponential(2)}`);
  }
} else {
  // The engine's own bench (onnx_reference bench) times the same calls on the same kind of data.
  const F = ref.input_dim, W = ref.window;
  const best = async (n, call) => {
    let ms = Infinity;
    for (let round = 0; round < 5; ++round) {
      // This process's CPU time (all its threads), as onnx_reference: a shared machine's other
      // processes do not count.
      const t0 = process.cpuUsage();
      for (let i = 0; i < n; ++i) await call(i);
      const t = process.cpuUsage(t0);
      ms = Math.min(ms, (t.user + t.system) / 1e3 / n);
    }
    return ms;
  };
  const x = read('stream_in.f32');
  const frames = ref.stream_frames - W;
  if (!streaming) {
    const ms = await best(100, (i) =>
      session.run({ window: f32(x.slice((i % frames) * F, (i % frames + W) * F), [1, W, F]) }));
    console.log(`full-window ${ms.toFixed(4)}`);
  } else {
    let state = freshState(1, ref.layers, W, ref.d_model);
    const step = async (i) => {
      const r = await session.run(stepFeeds(f32(x.slice((i % frames) * F, (i % frames + 1) * F), [1, F]), state));
      state = nextState(r);
    };
    for (let t = 0; t < W; ++t) await step(t);  // a full cache, as the engine's bench
    console.log(`streaming-step ${(await best(500, step)).toFixed(4)}`);
  }
}
