// AvatarPoser live in WebXR: every XR frame reads the headset's view pose and both controllers'
// grip poses (or, with hand tracking, the XRHand wrist joints) in a `local-floor` space, pushes
// them through the runtime (WebAssembly, avatarposer.mjs, with the OpenXR device calibration),
// and draws the body twice: as a mirror image in front of the user and as the user's own body in
// first person, with the trackers. "Send to PC" sends the same frames to `avatarposer serve
// --web` over a WebSocket (JSON protocol v1, docs/serve.md) and draws the body serve sends back.
//
// Without a headset (no WebXR, or ?emulate), the page installs IWER (Meta's WebXR emulation
// runtime) as a Meta Quest 3, with its dev UI to move the emulated devices.
// URL options: ?emulate, ?send (start in "Send to PC" mode), ?height=1.80, #key=KEY (serve's
// --shared-key, sent in each frame), ?selftest=CSV&ref=CSV
// (tests/web/run-webxr.sh: replays a device-pose CSV through the emulated devices and compares
// the bodies with `avatarposer run`'s; selftest.js).
import {
  AmbientLight,
  Color,
  DirectionalLight,
  GridHelper,
  Group,
  HemisphereLight,
  Matrix4,
  Mesh,
  MeshStandardMaterial,
  PerspectiveCamera,
  PlaneGeometry,
  Quaternion,
  Scene,
  Vector3,
  WebGLRenderer,
} from 'three';
import { SkeletonView, makeLabel, makeTracker } from '../../viewer/src/scene.js';

const params = new URLSearchParams(location.search);
const SHARED_KEY = new URLSearchParams(location.hash.slice(1)).get('key');
const $ = (id) => document.getElementById(id);
const TRACKERS = ['head', 'left', 'right'];
const HEAD_JOINT = 15;
const MIRROR_DISTANCE = 1.3; // the mirror stands this far in front of where the user first looks

// ---- status ----

function showMessage(text) {
  $('message').textContent = text;
}

function fail(what, e) {
  const text = `${what}: ${e && e.message ? e.message : e}`;
  showMessage(text);
  console.error(text);
  document.title = 'error: ' + text;
}

// ---- the scene ----

class LiveScene {
  constructor(canvas, parents) {
    this.renderer = new WebGLRenderer({ antialias: true, canvas });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.renderer.xr.enabled = true;
    this.renderer.xr.setReferenceSpaceType('local-floor');
    this.scene = new Scene();
    this.background = new Color(0xdfe5ec);
    this.scene.background = this.background;
    this.camera = new PerspectiveCamera(50, 1, 0.05, 100);
    // Before entering XR: behind the user's place, looking at the mirror.
    this.camera.position.set(1.1, 1.9, 1.9);
    this.camera.lookAt(0, 1.0, -MIRROR_DISTANCE);
    this.scene.add(new HemisphereLight(0xffffff, 0x8a8f99, 1.6));
    this.scene.add(new AmbientLight(0xffffff, 0.4));
    const sun = new DirectionalLight(0xffffff, 1.4);
    sun.position.set(2, 4, 3);
    this.scene.add(sun);
    this.floor = new GridHelper(8, 16, 0x7a8494, 0xb9c0cc);
    this.scene.add(this.floor);
    const mirror = new Mesh(
      new PlaneGeometry(1.8, 2.2),
      new MeshStandardMaterial({ color: 0xc9d6e8, roughness: 0.2, metalness: 0.1, transparent: true, opacity: 0.35 }),
    );
    mirror.position.y = 1.1;
    this.mirror = new Group();
    this.mirror.add(mirror);
    this.scene.add(this.mirror);
    const style = { jointRadius: 0.03, boneRadius: 0.018, opacity: 1 };
    // The mirror image: the body reflected in the mirror's plane.
    this.mirrorBody = new SkeletonView(parents, { ...style, head: HEAD_JOINT, jointColor: 0x2f6fd6, boneColor: 0x8fb3ea });
    // The user's own body: no head ball (the eyes are in it).
    this.ownBody = new SkeletonView(parents, { ...style, head: -1, jointColor: 0x2f6fd6, boneColor: 0x8fb3ea });
    this.ownBody.joints[HEAD_JOINT].visible = false;
    this.scene.add(this.mirrorBody.group, this.ownBody.group);
    this.mirrorBody.group.visible = this.ownBody.group.visible = false;
    this.trackers = new Group();
    this.mirrorTrackers = new Group();
    this.trackerObjects = TRACKERS.map((n) => this.trackers.add(makeTracker(n)) && this.trackers.children.at(-1));
    this.mirrorTrackerObjects = TRACKERS.map((n) => this.mirrorTrackers.add(makeTracker(n)) && this.mirrorTrackers.children.at(-1));
    this.scene.add(this.trackers, this.mirrorTrackers);
    this.label = makeLabel('', '#1d4fa8');
    this.label.position.y = 2.35;
    this.mirror.add(this.label);
    this.mirrored = new Float32Array(66);
    this.mirrorCentre = new Vector3();
    this.mirrorNormal = new Vector3(0, 0, 1);
    this.reflection = new Matrix4();
    this.rotation = new Matrix4();
    this.placeMirror([0, 1.6, 0], [1, 0, 0, 0]);
    this.zero = new Vector3();
    window.addEventListener('resize', () => this.resize());
    this.resize();
  }

  resize() {
    const w = window.innerWidth;
    const h = window.innerHeight;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  // Stands the mirror MIRROR_DISTANCE in front of a head pose (p, q: [w, x, y, z]), upright,
  // facing it.
  placeMirror(p, q) {
    const forward = new Vector3(0, 0, -1).applyQuaternion(new Quaternion(q[1], q[2], q[3], q[0]));
    forward.y = 0;
    if (forward.lengthSq() < 1e-6) forward.set(0, 0, -1);
    forward.normalize();
    this.mirrorNormal.copy(forward).negate();
    this.mirrorCentre.set(p[0], 0, p[2]).addScaledVector(forward, MIRROR_DISTANCE);
    this.mirror.position.copy(this.mirrorCentre);
    this.mirror.rotation.set(0, Math.atan2(this.mirrorNormal.x, this.mirrorNormal.z), 0);
    const n = this.mirrorNormal;
    this.reflection.set(
      1 - 2 * n.x * n.x, -2 * n.x * n.y, -2 * n.x * n.z, 0,
      -2 * n.y * n.x, 1 - 2 * n.y * n.y, -2 * n.y * n.z, 0,
      -2 * n.z * n.x, -2 * n.z * n.y, 1 - 2 * n.z * n.z, 0,
      0, 0, 0, 1,
    );
  }

  // The point at a[i..i+2] reflected in the mirror's plane, into out (an array at i, or a Vector3).
  reflect(a, i, out) {
    const n = this.mirrorNormal;
    const c = this.mirrorCentre;
    const d = 2 * ((a[i] - c.x) * n.x + (a[i + 1] - c.y) * n.y + (a[i + 2] - c.z) * n.z);
    const [x, y, z] = [a[i] - d * n.x, a[i + 1] - d * n.y, a[i + 2] - d * n.z];
    if (out.isVector3) out.set(x, y, z);
    else [out[i], out[i + 1], out[i + 2]] = [x, y, z];
  }

  setLabel(text) {
    if (text === this.labelText) return;
    this.labelText = text;
    const old = this.label;
    this.label = makeLabel(text, '#1d4fa8');
    this.label.position.copy(old.position);
    this.mirror.remove(old);
    old.material.map.dispose();
    this.mirror.add(this.label);
  }

  // positions: 66 floats in the XR space (OpenXR convention), or null (no body yet).
  showBody(positions, ownBody) {
    this.mirrorBody.group.visible = !!positions;
    this.ownBody.group.visible = !!positions && ownBody;
    if (!positions) return;
    for (let i = 0; i < 66; i += 3) this.reflect(positions, i, this.mirrored);
    this.mirrorBody.update(this.mirrored, 0, this.zero);
    this.ownBody.update(positions, 0, this.zero);
  }

  // devices: [{p, q: [w, x, y, z], valid}] x 3, in the XR space. The head's box is only drawn in
  // the mirror (it would cover the eyes).
  showTrackers(devices, inXr) {
    devices.forEach((d, i) => {
      const own = this.trackerObjects[i];
      const mirror = this.mirrorTrackerObjects[i];
      own.visible = d.valid && !(inXr && i === 0);
      mirror.visible = d.valid;
      if (!d.valid) return;
      own.position.set(d.p[0], d.p[1], d.p[2]);
      own.quaternion.set(d.q[1], d.q[2], d.q[3], d.q[0]);
      // Reflected: position through the plane, rotation S R S (S the reflection, det -1).
      this.reflect(d.p, 0, mirror.position);
      this.rotation.makeRotationFromQuaternion(own.quaternion);
      this.rotation.premultiply(this.reflection).multiply(this.reflection);
      mirror.quaternion.setFromRotationMatrix(this.rotation);
    });
  }

  // Outside XR: a camera beside and behind the user's body, showing it and its mirror image.
  frameCamera(positions) {
    if (!positions || this.renderer.xr.isPresenting) return;
    const n = this.mirrorNormal;
    const pelvis = new Vector3(positions[0], positions[1], positions[2]);
    const target = pelvis.clone().lerp(this.mirrorCentre, 0.5).setY(1.0);
    const side = new Vector3(-n.z, 0, n.x);
    this.camera.position.copy(pelvis).addScaledVector(side, 1.9).addScaledVector(n, 1.1).setY(1.7);
    this.camera.lookAt(target);
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }
}

// ---- tracker input ----

function poseOf(transform) {
  const p = transform.position;
  const o = transform.orientation;
  return { p: [p.x, p.y, p.z], q: [o.w, o.x, o.y, o.z], valid: true };
}

const LOST = { p: [0, 0, 0], q: [1, 0, 0, 0], valid: false };

// The three devices of an XR frame (head, left, right), and whether the hands are XRHands.
function readDevices(frame, space) {
  const devices = [LOST, LOST, LOST];
  const viewer = frame.getViewerPose(space);
  if (viewer) devices[0] = poseOf(viewer.transform);
  let hands = false;
  for (const source of frame.session.inputSources) {
    const slot = source.handedness === 'left' ? 1 : source.handedness === 'right' ? 2 : 0;
    if (!slot) continue;
    let pose = null;
    if (source.hand) {
      const wrist = source.hand.get('wrist');
      pose = wrist && frame.getJointPose ? frame.getJointPose(wrist, space) : null;
      hands = true;
    } else if (source.gripSpace) {
      pose = frame.getPose(source.gripSpace, space);
    }
    if (pose) devices[slot] = poseOf(pose.transform);
  }
  return { devices, hands };
}

// ---- the bridge to serve (Send to PC) ----

class PcLink {
  constructor(onBody) {
    this.onBody = onBody;
    this.sent = 0;
    this.bodies = 0;
    this.open();
  }

  open() {
    const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
    this.socket = new WebSocket(`${scheme}://${location.host}/ws`);
    this.socket.onmessage = (e) => {
      const m = JSON.parse(e.data);
      if (m.type === 'body' && Array.isArray(m.positions) && m.positions.length === 66) {
        ++this.bodies;
        this.onBody(m);
      }
    };
    this.socket.onclose = () => (this.state = 'closed');
    this.socket.onopen = () => (this.state = 'open');
    this.state = 'connecting';
  }

  // One frame of device poses (OpenXR convention) at time t, with serve's shared key when the
  // page's address carries one (#key=..., a fragment: the browser never sends it in a request).
  send(t, devices) {
    if (this.socket.readyState !== WebSocket.OPEN) return false;
    const frame = { v: 1, t };
    if (SHARED_KEY) frame.key = SHARED_KEY;
    TRACKERS.forEach((name, i) => {
      frame[name] = devices[i].valid ? { p: devices[i].p, q: devices[i].q } : null;
    });
    this.socket.send(JSON.stringify(frame));
    ++this.sent;
    return true;
  }

  close() {
    this.socket.close();
  }
}

// ---- the page ----

async function loadRuntime() {
  const runtime = await import('./avatarposer.mjs');
  await runtime.loadRuntime();
  const response = await fetch('./avatarposer.safetensors');
  if (!response.ok) throw new Error(`avatarposer.safetensors: HTTP ${response.status}`);
  const weights = new Uint8Array(await response.arrayBuffer());
  return { runtime, weights };
}

// WebXR from the browser, or IWER's emulated Quest 3 where there is none (or with ?emulate).
async function setUpXr() {
  const native = navigator.xr && (await navigator.xr.isSessionSupported('immersive-vr').catch(() => false));
  if (native && !params.has('emulate') && !params.has('selftest')) return { device: null };
  const { XRDevice, metaQuest3 } = await import('iwer');
  const device = new XRDevice(metaQuest3);
  device.installRuntime({ forceInstall: true });
  device.position.set(0, 1.6, 0);
  if (!params.has('selftest')) {
    // The dev UI (its own three.js and React) only for people: a separate bundle.
    const { DevUI } = await import('./devui.js');
    device.installDevUI(DevUI);
  }
  return { device };
}

class LivePage {
  constructor(runtime, weights, device) {
    this.runtime = runtime;
    this.weights = weights;
    this.device = device;
    this.scene = new LiveScene($('view'), runtime.jointParents);
    this.stepMs = 0;
    this.frameMs = 0;
    this.lastFrameTime = 0;
    this.hands = false;
    this.devices = [LOST, LOST, LOST];
    this.body = null;
    this.link = null;
    this.selftest = null;
    this.selftestFrames = 0;
    this.statusTime = -Infinity;
  }

  async start() {
    this.engine = await this.runtime.createEngine(this.weights, { coords: 'openxr', floor: 'plant' });
    if (params.has('height')) $('height').value = params.get('height');
    this.applyCalibration();
    $('height').addEventListener('change', () => this.applyCalibration());
    $('tpose').addEventListener('click', () => this.beginTPose());
    $('send').checked = params.has('send');
    $('send').addEventListener('change', () => this.setSend($('send').checked));
    this.setSend($('send').checked);
    $('tpose').disabled = false;
    for (const mode of ['vr', 'ar']) {
      const supported = await navigator.xr.isSessionSupported('immersive-' + mode).catch(() => false);
      const button = $('enter-' + mode);
      button.hidden = !supported && mode === 'ar';
      button.disabled = !supported;
      button.addEventListener('click', () => this.enter('immersive-' + mode).catch((e) => fail('Enter ' + mode.toUpperCase(), e)));
    }
    this.scene.renderer.setAnimationLoop((time, frame) => this.onFrame(time, frame));
  }

  // The OpenXR device calibration (controllers or hands), at the height in the field.
  applyCalibration() {
    let cal = this.hands ? this.runtime.calibrationXrHands() : this.runtime.calibrationXrDevices();
    const height = Number($('height').value);
    if (height) {
      try {
        cal = this.runtime.calibrationSetStature(cal, height, 0);
      } catch (e) {
        showMessage(`height ${height} m: ${e.message}`);
        return;
      }
    }
    this.engine.setCalibration(cal);
    showMessage(`${this.hands ? 'hands' : 'controllers'}${height ? `, height ${height} m` : ', SMPL size (set your height)'}`);
  }

  beginTPose() {
    this.engine.beginTPose(3);
    this.mirrorPlaced = false; // and the mirror comes to where the user now looks
    showMessage('T-pose: stand upright, arms straight out to the sides, palms down (3 s)');
  }

  setSend(on) {
    if (this.link) this.link.close();
    this.link = on ? new PcLink((m) => (this.pcBody = m)) : null;
    this.pcBody = null;
  }

  async enter(mode) {
    const session = await navigator.xr.requestSession(mode, { requiredFeatures: ['local-floor'], optionalFeatures: ['hand-tracking'] });
    this.scene.scene.background = mode === 'immersive-ar' ? null : this.scene.background;
    this.scene.floor.visible = mode !== 'immersive-ar';
    await this.scene.renderer.xr.setSession(session);
    session.addEventListener('end', () => (this.scene.scene.background = this.scene.background));
    session.addEventListener('selectstart', () => (this.selectStart = performance.now()));
    session.addEventListener('selectend', () => {
      // A trigger held for a second starts a T-pose capture (no DOM buttons in VR).
      if (performance.now() - this.selectStart > 1000) this.beginTPose();
    });
    return session;
  }

  onFrame(time, frame) {
    if (this.lastFrameTime) this.frameMs += 0.05 * (time - this.lastFrameTime - this.frameMs);
    this.lastFrameTime = time;
    if (frame) {
      const { devices, hands } = readDevices(frame, this.scene.renderer.xr.getReferenceSpace());
      if (hands !== this.hands) {
        this.hands = hands;
        this.applyCalibration();
      }
      this.devices = devices;
      if (!this.mirrorPlaced && devices[0].valid) {
        this.scene.placeMirror(devices[0].p, devices[0].q);
        this.mirrorPlaced = true;
      }
      // The engine's clock: the XR frame's, or the replayed take's in the self-test.
      const t = this.selftest ? this.selftest.time() : time / 1000;
      if (t !== null) this.step(t, devices);
      if (this.selftest) this.selftest.afterFrame(this);
    }
    const body = this.link ? this.pcBody && this.pcBody.positions : this.body && this.body.positions;
    this.scene.showBody(body || null, $('own-body').checked);
    this.scene.frameCamera(body);
    this.scene.showTrackers(this.devices, !!frame);
    // The status lines and the mirror's label four times a second, not every frame (the label
    // is a new canvas texture whenever its text changes).
    if (!(time - this.statusTime < 250)) {
      this.statusTime = time;
      this.updateStatus();
    }
    // The self-test draws one frame in 30 (software rendering would pace the replay).
    if (!this.selftest || this.selftest.done || ++this.selftestFrames % 30 === 0) this.scene.render();
  }

  step(t, devices) {
    if (this.link) {
      this.link.send(t, devices);
      return;
    }
    const t0 = performance.now();
    const made = this.engine.push(t, devices);
    if (made > 0) {
      this.stepMs += 0.05 * ((performance.now() - t0) / made - this.stepMs);
      this.body = this.engine.pose();
    }
  }

  updateStatus() {
    const fps = this.frameMs > 0 ? 1000 / this.frameMs : 0;
    const seen = TRACKERS.map((n, i) => `${n} ${this.devices[i].valid ? 'ok' : '--'}`).join(', ');
    const tpose = this.engine.tposeState();
    let mode = `in the page: engine ${this.stepMs.toFixed(2)} ms per model frame`;
    if (this.link) mode = `Send to PC: ${this.link.state}, ${this.link.sent} frames sent, ${this.link.bodies} bodies back`;
    const text = `${mode}\n${fps.toFixed(0)} fps; ${seen} (${this.hands ? 'hands' : 'controllers'})`;
    $('stats').textContent = text + (tpose.state !== 'none' ? `\nT-pose: ${tpose.state} ${tpose.message || ''}` : '');
    const engine = this.link ? 'PC' : `${this.stepMs.toFixed(2)} ms`;
    this.scene.setLabel(tpose.state === 'capturing' ? 'T-pose: hold still' : `${engine}  ${fps.toFixed(0)} fps`);
  }
}

async function main() {
  try {
    const [{ runtime, weights }, { device }] = await Promise.all([loadRuntime(), setUpXr()]);
    const page = new LivePage(runtime, weights, device);
    await page.start();
    if (params.has('selftest')) {
      const { Selftest } = await import('./selftest.js');
      page.selftest = await Selftest.load(params.get('selftest'), params.get('ref'), device, page);
      await page.enter('immersive-vr');
    }
    window.apPage = page;
  } catch (e) {
    fail('start', e);
  }
}

main();
