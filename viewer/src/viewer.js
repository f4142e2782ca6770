// AvatarPoser motion viewer: plays a predicted SMPL-22 skeleton and its ground truth (side by
// side or overlaid), the head and wrist trackers, a time slider with play/pause, and colours each
// predicted joint by its error against the ground truth (green to red) with the per-frame MPJPE.
//
// Data comes from the inline <script id="ap-data" type="application/json"> element, written by
// ap::WriteViewerPage (src/viz/viewer_page.cc):
//   { version, title, fps, frames, names[J], parents[J], pred[frames*J*3], gt[...] | null,
//     trackers: [{name, pos[frames*3], quat[frames*4] (x y z w)}], side_by_side, error_full_red }
// or { version, title, glb: base64, ... }: a .glb (ap::WriteGltf) loaded with GLTFLoader, its
// first animation sampled per frame; nodes named gt_* are the ground truth. A .glb dropped on the
// page is shown the same way.
//
// URL options: ?overlay starts with the skeletons overlaid, ?frame=N at frame N.
// Self-test (tests/viewer/run.sh): with ?selftest in the URL the page plays, and once the
// animation loop has advanced through frames it sets document.title to
// "ok frame F of N mpjpe M mm[ nodes K duration D]" or to "error: ..." on any error.
import {
  AmbientLight,
  Color,
  DirectionalLight,
  Fog,
  GridHelper,
  Group,
  HemisphereLight,
  PerspectiveCamera,
  Quaternion,
  Scene,
  AnimationMixer,
  Vector3,
  WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { SkeletonView, errorColor, headIndex, makeLabel, makeTracker } from './scene.js';

const selftest = /selftest/.test(location.search + location.hash);
const errors = [];
let reportedDone = false;

function $(id) {
  return document.getElementById(id);
}

function setStatus(text) {
  $('ap-status').textContent = text;
  if (selftest) document.title = text;
}

function fail(message) {
  errors.push(String(message));
  setStatus('error: ' + errors.join('; '));
  $('message').textContent = 'Error: ' + message;
  $('message').style.display = 'block';
}

window.addEventListener('error', (e) => fail(e.message || 'script error'));
window.addEventListener('unhandledrejection', (e) => fail(e.reason ? e.reason.message || e.reason : 'rejected promise'));
const consoleError = console.error.bind(console);
console.error = (...args) => {
  fail(args.map(String).join(' '));
  consoleError(...args);
};

// ---- data ----

function readInlineData() {
  const el = $('ap-data');
  try {
    return JSON.parse(el.textContent);
  } catch (e) {
    throw new Error('no motion data in this page (it is the bare template; write pages with avatarposer view)');
  }
}

function base64ToArrayBuffer(b64) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
  return bytes.buffer;
}

const TRACKER_NODES = ['head', 'left_wrist', 'right_wrist'];

// Loads a .glb and samples its first animation into the inline-data format.
function glbToData(buffer, base) {
  return new Promise((resolve, reject) => {
    new GLTFLoader().parse(
      buffer,
      '',
      (gltf) => {
        try {
          const clip = gltf.animations[0];
          if (!clip) throw new Error('the .glb has no animation');
          const fileNodes = (gltf.parser.json.nodes || []).length;
          const nodes = [];
          gltf.scene.traverse((o) => {
            if (o !== gltf.scene) nodes.push(o);
          });
          // The joints: a skinned file's bones (not its armature and body nodes), or every node
          // of a skin-less one (.glb files written before ap::WriteGltf made armatures).
          const objects = nodes.some((o) => o.isBone) ? nodes.filter((o) => o.isBone) : nodes;
          const groups = { pred: [], gt: [] };
          for (const o of objects) (o.name.startsWith('gt_') ? groups.gt : groups.pred).push(o);
          if (groups.pred.length === 0) throw new Error('the .glb has no nodes');
          let fps = Number(gltf.userData.fps);
          if (!(fps > 0)) {
            const times = clip.tracks.length ? clip.tracks[0].times : [0];
            fps = times.length > 1 ? (times.length - 1) / (times[times.length - 1] - times[0]) : 30;
          }
          const frames = Math.max(1, Math.round(clip.duration * fps) + 1);
          const mixer = new AnimationMixer(gltf.scene);
          mixer.clipAction(clip).play();
          const parentsOf = (list) => list.map((o) => list.indexOf(o.parent));
          const sample = (list) => new Array(frames * list.length * 3);
          const pred = sample(groups.pred);
          const gt = groups.gt.length === groups.pred.length ? sample(groups.gt) : null;
          const trackerSource = gt ? groups.gt : groups.pred;
          const trackers = [];
          for (const name of TRACKER_NODES) {
            const o = trackerSource.find((n) => n.name.replace(/^gt_/, '') === name);
            if (o) trackers.push({ name, node: o, pos: [], quat: [] });
          }
          const v = new Vector3();
          const q = new Quaternion();
          for (let f = 0; f < frames; ++f) {
            mixer.setTime(Math.min(f / fps, clip.duration));
            gltf.scene.updateMatrixWorld(true);
            groups.pred.forEach((o, j) => {
              o.getWorldPosition(v);
              v.toArray(pred, (f * groups.pred.length + j) * 3);
            });
            if (gt)
              groups.gt.forEach((o, j) => {
                o.getWorldPosition(v);
                v.toArray(gt, (f * groups.gt.length + j) * 3);
              });
            for (const t of trackers) {
              t.node.getWorldPosition(v);
              t.node.getWorldQuaternion(q);
              t.pos.push(v.x, v.y, v.z);
              t.quat.push(q.x, q.y, q.z, q.w);
            }
          }
          resolve(
            Object.assign({}, base, {
              fps,
              frames,
              names: groups.pred.map((o) => o.name),
              parents: parentsOf(groups.pred),
              pred,
              gt,
              trackers: trackers.map(({ name, pos, quat }) => ({ name, pos, quat })),
              glbInfo: { nodes: fileNodes, sceneNodes: objects.length, duration: clip.duration, name: clip.name },
            }),
          );
        } catch (e) {
          reject(e);
        }
      },
      (e) => reject(e instanceof Error ? e : new Error(String(e && e.message ? e.message : e))),
    );
  });
}

function checkData(d) {
  const J = d.parents.length;
  if (!(d.fps > 0) || !(d.frames >= 1) || J < 1) throw new Error('bad motion data (fps, frames or joints)');
  if (d.pred.length !== d.frames * J * 3) throw new Error('prediction has ' + d.pred.length + ' values, want ' + d.frames * J * 3);
  if (d.gt && d.gt.length !== d.frames * J * 3) throw new Error('ground truth has ' + d.gt.length + ' values, want ' + d.frames * J * 3);
  for (const t of d.trackers || [])
    if (t.pos.length < d.frames * 3 || t.quat.length < d.frames * 4) throw new Error('tracker ' + t.name + ' is short');
}

// ---- per-frame errors ----

function computeErrors(d) {
  const J = d.parents.length;
  if (!d.gt) return null;
  const joint = new Float32Array(d.frames * J);
  const mpjpe = new Float32Array(d.frames);
  let total = 0;
  for (let f = 0; f < d.frames; ++f) {
    let sum = 0;
    for (let j = 0; j < J; ++j) {
      const i = (f * J + j) * 3;
      const e = Math.hypot(d.pred[i] - d.gt[i], d.pred[i + 1] - d.gt[i + 1], d.pred[i + 2] - d.gt[i + 2]);
      joint[f * J + j] = e;
      sum += e;
    }
    mpjpe[f] = sum / J;
    total += mpjpe[f];
  }
  return { joint, mpjpe, mean: total / d.frames };
}

// ---- the viewer ----

class Viewer {
  constructor() {
    this.renderer = new WebGLRenderer({ antialias: true, canvas: $('view') });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.scene = new Scene();
    this.scene.background = new Color(0xeef1f5);
    this.scene.fog = new Fog(0xeef1f5, 7, 22);
    this.camera = new PerspectiveCamera(40, 1, 0.05, 200);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.scene.add(new HemisphereLight(0xffffff, 0x8890a0, 1.6));
    this.scene.add(new AmbientLight(0xffffff, 0.3));
    const sun = new DirectionalLight(0xffffff, 1.6);
    sun.position.set(2, 5, 3);
    this.scene.add(sun);
    this.content = null;
    this.playing = true;
    this.speed = 1;
    this.time = 0;
    this.frame = -1;
    this.framesShown = 0;
    this.distinctFrames = new Set();
    this.last = performance.now();
    window.addEventListener('resize', () => this.resize());
    this.resize();
    this.bindUi();
  }

  resize() {
    const w = window.innerWidth;
    const h = window.innerHeight;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / Math.max(1, h);
    this.camera.updateProjectionMatrix();
  }

  bindUi() {
    $('play').addEventListener('click', () => this.setPlaying(!this.playing));
    $('slider').addEventListener('input', (e) => {
      this.time = Number(e.target.value) / this.d.fps;
      this.showFrame(Number(e.target.value));
    });
    $('speed').addEventListener('change', (e) => (this.speed = Number(e.target.value)));
    $('overlay').addEventListener('change', (e) => this.setSideBySide(!e.target.checked));
    $('follow').addEventListener('change', (e) => (this.follow = e.target.checked));
    $('trackers').addEventListener('change', (e) => {
      if (this.trackerGroup) this.trackerGroup.visible = e.target.checked;
    });
    window.addEventListener('keydown', (e) => {
      if (!this.d || e.target.tagName === 'SELECT') return;
      if (e.key === ' ') {
        this.setPlaying(!this.playing);
        e.preventDefault();
      } else if (e.key === 'ArrowRight' || e.key === 'ArrowLeft') {
        this.setPlaying(false);
        const f = (this.frame + (e.key === 'ArrowRight' ? 1 : -1) + this.d.frames) % this.d.frames;
        this.time = f / this.d.fps;
        this.showFrame(f);
      }
    });
    document.addEventListener('dragover', (e) => e.preventDefault());
    document.addEventListener('drop', (e) => {
      e.preventDefault();
      const file = e.dataTransfer.files[0];
      if (!file) return;
      file.arrayBuffer().then((buf) => glbToData(buf, { title: file.name, error_full_red: 0.1, side_by_side: true })).then((d) => this.load(d), (err) => fail(err.message || err));
    });
  }

  setPlaying(p) {
    this.playing = p;
    $('play').textContent = p ? 'Pause' : 'Play';
    this.last = performance.now();
  }

  load(d) {
    checkData(d);
    this.d = d;
    if (this.content) {
      this.scene.remove(this.content);
    }
    this.content = new Group();
    this.scene.add(this.content);
    const J = d.parents.length;
    this.err = computeErrors(d);
    this.full = d.error_full_red > 0 ? d.error_full_red : 0.1;
    document.title = d.title || 'AvatarPoser viewer';
    if (selftest) document.title = 'running';
    $('title').textContent = d.title || '';

    // Extent of the motion: the floor under the lowest joint, a side-by-side shift across the
    // direction the pelvis travels least.
    let minY = Infinity;
    const lo = [Infinity, Infinity];
    const hi = [-Infinity, -Infinity];
    for (const arr of [d.pred, d.gt]) {
      if (!arr) continue;
      for (let i = 0; i < arr.length; i += 3) minY = Math.min(minY, arr[i + 1]);
      for (let f = 0; f < d.frames; ++f) {
        const i = f * J * 3;
        lo[0] = Math.min(lo[0], arr[i]);
        hi[0] = Math.max(hi[0], arr[i]);
        lo[1] = Math.min(lo[1], arr[i + 2]);
        hi[1] = Math.max(hi[1], arr[i + 2]);
      }
    }
    this.floorY = isFinite(minY) ? minY : 0;
    const grid = new GridHelper(40, 80, 0x9aa3b0, 0xc9cfd8);
    grid.position.y = this.floorY - 0.002;
    this.content.add(grid);
    const acrossX = hi[0] - lo[0] <= hi[1] - lo[1];
    this.shift = acrossX ? new Vector3(0.55, 0, 0) : new Vector3(0, 0, 0.55);

    const head = headIndex(d.names);
    this.labelJoint = head >= 0 ? head : d.parents.length - 1;
    this.predView = new SkeletonView(d.parents, { head, jointRadius: 0.024, boneRadius: 0.014, jointColor: 0x2f6fd6, boneColor: 0x8fb3ea, opacity: 1 });
    this.content.add(this.predView.group);
    this.gtView = null;
    if (d.gt) {
      this.gtView = new SkeletonView(d.parents, { head, jointRadius: 0.02, boneRadius: 0.012, jointColor: 0x555b66, boneColor: 0x9aa0aa, opacity: 1 });
      this.content.add(this.gtView.group);
      this.predLabel = makeLabel('prediction', '#1d4fa8');
      this.gtLabel = makeLabel('ground truth', '#444a55');
      this.content.add(this.predLabel, this.gtLabel);
    }
    this.trackerGroup = new Group();
    this.trackerGroup.visible = $('trackers').checked;
    this.trackers = (d.trackers || []).map((t) => {
      const obj = makeTracker(t.name);
      this.trackerGroup.add(obj);
      return { data: t, obj };
    });
    this.content.add(this.trackerGroup);

    $('slider').max = String(d.frames - 1);
    $('overlay-box').style.display = d.gt ? '' : 'none';
    $('legend').style.display = this.err ? '' : 'none';
    $('legend-max').textContent = (this.full * 100).toFixed(0) + ' cm';
    $('mean').textContent = this.err ? 'mean MPJPE ' + (this.err.mean * 100).toFixed(2) + ' cm over ' + d.frames + ' frames' : 'no ground truth';
    this.follow = $('follow').checked;
    const overlay = /overlay/.test(location.search + location.hash);
    this.setSideBySide(d.side_by_side !== false && !overlay && !!d.gt);
    $('overlay').checked = !this.sideBySide;
    const start = /frame=(\d+)/.exec(location.search + location.hash);
    const f0 = start ? Math.min(d.frames - 1, Number(start[1])) : 0;
    this.startFrame = f0;
    this.time = f0 / d.fps;
    this.frame = -1;
    this.showFrame(f0);
    this.placeCamera();
    this.setPlaying(this.playing);
    $('message').style.display = 'none';
  }

  setSideBySide(on) {
    this.sideBySide = on && !!this.gtView;
    if (this.gtView) {
      for (const m of [...this.gtView.joints, ...this.gtView.bones]) {
        if (!m) continue;
        m.material.transparent = !this.sideBySide;
        m.material.opacity = this.sideBySide ? 1 : 0.35;
        m.material.depthWrite = this.sideBySide;
      }
      this.predLabel.visible = this.gtLabel.visible = this.sideBySide;
    }
    if (this.frame >= 0) {
      const f = this.frame;
      this.frame = -1;
      this.showFrame(f);
    }
  }

  // The point the camera looks at: the middle of the pelvis (pelvises) in this frame.
  focus(out) {
    const p = this.predView.joints[0].position;
    out.copy(p);
    if (this.gtView) out.add(this.gtView.joints[0].position).multiplyScalar(0.5);
    out.y = this.floorY + 0.9;
    return out;
  }

  placeCamera() {
    const c = this.focus(new Vector3());
    this.camera.position.set(c.x + 0.5, c.y + 0.75, c.z + (this.gtView ? 3.7 : 3.0));
    this.controls.target.copy(c);
    this.controls.update();
    this.lastFocus = c.clone();
  }

  showFrame(f) {
    const d = this.d;
    f = Math.max(0, Math.min(d.frames - 1, f | 0));
    if (f === this.frame) return;
    this.frame = f;
    const J = d.parents.length;
    const base = f * J * 3;
    const zero = new Vector3();
    const predOffset = this.sideBySide ? this.shift.clone().multiplyScalar(-1) : zero;
    const gtOffset = this.sideBySide ? this.shift : zero;
    this.predView.update(d.pred, base, predOffset);
    if (this.gtView) {
      this.gtView.update(d.gt, base, gtOffset);
      this.predView.setColors(this.err.joint, f * J, this.full);
      this.predLabel.position.copy(this.predView.joints[this.labelJoint].position).add(new Vector3(0, 0.32, 0));
      this.gtLabel.position.copy(this.gtView.joints[this.labelJoint].position).add(new Vector3(0, 0.32, 0));
    }
    for (const t of this.trackers) {
      const p = t.data.pos;
      const q = t.data.quat;
      t.obj.position.set(p[3 * f] + predOffset.x, p[3 * f + 1] + predOffset.y, p[3 * f + 2] + predOffset.z);
      t.obj.quaternion.set(q[4 * f], q[4 * f + 1], q[4 * f + 2], q[4 * f + 3]).normalize();
    }
    for (let i = base; i < base + J * 3; ++i) {
      if (!Number.isFinite(d.pred[i]) || (d.gt && !Number.isFinite(d.gt[i]))) throw new Error('non-finite joint position in frame ' + f);
    }
    $('slider').value = String(f);
    $('frame').textContent = 'frame ' + f + ' / ' + (d.frames - 1) + '   t = ' + (f / d.fps).toFixed(2) + ' s';
    $('mpjpe').textContent = this.err ? 'MPJPE ' + (this.err.mpjpe[f] * 100).toFixed(2) + ' cm' : '';
    this.distinctFrames.add(f);
  }

  tick(now) {
    const dt = Math.min(0.25, Math.max(0, (now - this.last) / 1000));
    this.last = now;
    if (this.d) {
      if (this.playing) {
        const duration = this.d.frames / this.d.fps;
        this.time = (this.time + dt * this.speed) % duration;
        this.showFrame(Math.floor(this.time * this.d.fps));
      }
      if (this.follow) {
        const c = this.focus(new Vector3());
        const delta = c.clone().sub(this.lastFocus);
        this.camera.position.add(delta);
        this.controls.target.add(delta);
        this.lastFocus = c;
      }
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
      ++this.framesShown;
      this.maybeReport();
    }
  }

  maybeReport() {
    if (!selftest || reportedDone || errors.length) return;
    const d = this.d;
    const want = Math.min(8, d.frames);
    if (this.framesShown < 12 || this.distinctFrames.size < want) return;
    const gl = this.renderer.getContext();
    const glError = gl.getError();
    if (glError !== 0) {
      fail('WebGL error ' + glError);
      return;
    }
    reportedDone = true;
    this.setPlaying(false);
    if (this.startFrame > 0) {
      // Back to the requested frame, for a screenshot of it.
      this.time = this.startFrame / d.fps;
      this.showFrame(this.startFrame);
      if (this.follow) this.placeCamera();
      this.renderer.render(this.scene, this.camera);
    }
    let text = 'ok frame ' + this.frame + ' of ' + d.frames + ' joints ' + d.parents.length;
    text += this.err ? ' mpjpe ' + (this.err.mean * 1000).toFixed(2) + ' mm' : ' mpjpe none';
    if (d.glbInfo) text += ' nodes ' + d.glbInfo.nodes + ' duration ' + d.glbInfo.duration.toFixed(4);
    setStatus(text);
  }
}

function main() {
  let viewer;
  try {
    viewer = new Viewer();
  } catch (e) {
    fail('cannot start WebGL: ' + (e.message || e));
    return;
  }
  const loop = (now) => {
    try {
      viewer.tick(now);
    } catch (e) {
      fail(e.message || e);
      return;
    }
    requestAnimationFrame(loop);
  };
  let d;
  try {
    d = readInlineData();
  } catch (e) {
    fail(e.message);
    return;
  }
  const ready = d.glb ? glbToData(base64ToArrayBuffer(d.glb), d) : Promise.resolve(d);
  ready.then(
    (data) => {
      try {
        viewer.load(data);
      } catch (e) {
        fail(e.message || e);
        return;
      }
      requestAnimationFrame(loop);
    },
    (e) => fail('cannot read the .glb: ' + (e.message || e)),
  );
}

main();
