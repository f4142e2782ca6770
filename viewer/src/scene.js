// Scene objects shared by the motion viewer (viewer.js) and the WebXR page (web/src/xr.js): a
// skeleton drawn as joint balls and bone cylinders (with a ball for the head), a tracker drawn
// as a device box with its axes, a text label, and the error colour scale.
import {
  AxesHelper,
  BoxGeometry,
  CanvasTexture,
  CylinderGeometry,
  Group,
  Mesh,
  MeshStandardMaterial,
  SRGBColorSpace,
  SphereGeometry,
  Sprite,
  SpriteMaterial,
  Vector3,
} from 'three';

// Green (no error) through yellow to red (error >= full).
export function errorColor(e, full, out) {
  const t = Math.min(1, Math.max(0, e / full));
  return out.setHSL((1 - t) * (120 / 360), 0.85, 0.47);
}

const Y = new Vector3(0, 1, 0);

// The joint named "head" (SMPL-22's 15), or -1.
export function headIndex(names) {
  return (names || []).findIndex((n) => /^(gt_)?head$/i.test(n));
}

export class SkeletonView {
  constructor(parents, opts) {
    this.parents = parents;
    this.group = new Group();
    const jointGeo = new SphereGeometry(opts.jointRadius, 16, 12);
    const boneGeo = new CylinderGeometry(opts.boneRadius, opts.boneRadius, 1, 10, 1);
    this.joints = parents.map(() => {
      const m = new Mesh(jointGeo, new MeshStandardMaterial({ color: opts.jointColor, roughness: 0.5, transparent: opts.opacity < 1, opacity: opts.opacity }));
      this.group.add(m);
      return m;
    });
    this.bones = parents.map((p) => {
      if (p < 0) return null;
      const m = new Mesh(boneGeo, new MeshStandardMaterial({ color: opts.boneColor, roughness: 0.6, transparent: opts.opacity < 1, opacity: opts.opacity }));
      this.group.add(m);
      return m;
    });
    // SMPL's head joint sits at the base of the skull: a ball above it reads as a head.
    this.headBall = null;
    this.head = opts.head;
    if (this.head > 0) {
      this.headBall = new Mesh(new SphereGeometry(0.085, 20, 14), new MeshStandardMaterial({ color: opts.boneColor, roughness: 0.6, transparent: true, opacity: 0.55 * opts.opacity, depthWrite: false }));
      this.group.add(this.headBall);
    }
    this.a = new Vector3();
    this.b = new Vector3();
  }

  // positions: flat array; base: index of this frame's joint 0 x; offset: Vector3 added.
  update(positions, base, offset) {
    const J = this.parents.length;
    for (let j = 0; j < J; ++j) {
      const i = base + j * 3;
      this.joints[j].position.set(positions[i] + offset.x, positions[i + 1] + offset.y, positions[i + 2] + offset.z);
    }
    for (let j = 0; j < J; ++j) {
      const bone = this.bones[j];
      if (!bone) continue;
      this.a.copy(this.joints[this.parents[j]].position);
      this.b.copy(this.joints[j].position).sub(this.a);
      const len = this.b.length();
      bone.visible = len > 1e-6;
      if (!bone.visible) continue;
      bone.position.copy(this.a).addScaledVector(this.b, 0.5);
      bone.quaternion.setFromUnitVectors(Y, this.b.divideScalar(len));
      bone.scale.set(1, len, 1);
    }
    if (this.headBall) {
      // 9 cm up the neck-to-head direction.
      const head = this.joints[this.head].position;
      this.b.copy(head).sub(this.joints[this.parents[this.head]].position);
      const len = this.b.length();
      this.headBall.position.copy(head).addScaledVector(this.b, len > 1e-6 ? 0.09 / len : 0);
    }
  }

  setColors(errors, base, full) {
    const J = this.parents.length;
    for (let j = 0; j < J; ++j) errorColor(errors[base + j], full, this.joints[j].material.color);
    for (let j = 0; j < J; ++j) {
      const bone = this.bones[j];
      if (bone) errorColor(0.5 * (errors[base + j] + errors[base + this.parents[j]]), full, bone.material.color);
    }
    if (this.headBall) errorColor(errors[base + this.head], full, this.headBall.material.color);
  }
}

export function makeLabel(text, color) {
  const canvas = document.createElement('canvas');
  canvas.width = 512;
  canvas.height = 96;
  const g = canvas.getContext('2d');
  g.font = 'bold 52px sans-serif';
  g.textAlign = 'center';
  g.textBaseline = 'middle';
  g.fillStyle = 'rgba(255,255,255,0.85)';
  const w = g.measureText(text).width + 40;
  g.fillRect(256 - w / 2, 10, w, 76);
  g.fillStyle = color;
  g.fillText(text, 256, 50);
  const map = new CanvasTexture(canvas);
  map.colorSpace = SRGBColorSpace;
  const sprite = new Sprite(new SpriteMaterial({ map, depthTest: false }));
  sprite.scale.set(0.8, 0.15, 1);
  sprite.renderOrder = 10;
  return sprite;
}

export function makeTracker(name) {
  const g = new Group();
  const head = name === 'head';
  const size = head ? [0.19, 0.1, 0.12] : [0.05, 0.05, 0.14];
  const box = new Mesh(
    new BoxGeometry(...size),
    new MeshStandardMaterial({ color: 0x2a2a33, roughness: 0.4, metalness: 0.2, transparent: true, opacity: 0.75 }),
  );
  g.add(box);
  g.add(new AxesHelper(head ? 0.16 : 0.12));
  return g;
}
