// One three.js scene per skeleton: ground grid, lights, bones, joints, finger capsules and
// the colliders with their per-frame poses. All viewports share one camera (see main.js).
import {
  BufferAttribute,
  BufferGeometry,
  Color,
  CylinderGeometry,
  DirectionalLight,
  DoubleSide,
  GridHelper,
  HemisphereLight,
  InstancedMesh,
  Matrix4,
  Mesh,
  MeshStandardMaterial,
  Quaternion,
  Scene,
  SphereGeometry,
  Vector3,
} from 'three';
import { toCreasedNormals } from 'three/examples/jsm/utils/BufferGeometryUtils.js';
import * as COLORS from './colors.js';

const Y = new Vector3(0, 1, 0);
const tmpA = new Vector3();
const tmpB = new Vector3();
const tmpMid = new Vector3();
const tmpDir = new Vector3();
const tmpQ = new Quaternion();
const tmpS = new Vector3();
const tmpM = new Matrix4();
const ZERO = new Matrix4().makeScale(0, 0, 0);

const unitCylinder = new CylinderGeometry(1, 1, 1, 16, 1, true);
const unitCylinderLow = new CylinderGeometry(1, 1, 1, 8, 1, true);
const unitSphere = new SphereGeometry(1, 20, 14);
const unitSphereLow = new SphereGeometry(1, 12, 8);

export const COLLIDER_MODES = ['translucent', 'solid', 'wireframe', 'hidden'];

// Builds the collider geometries once; each viewport makes its own meshes sharing them.
export function buildColliderGeometries(colliders) {
  return colliders.map((col) => {
    const g = new BufferGeometry();
    g.setAttribute('position', new BufferAttribute(col.vertices, 3));
    g.setIndex(new BufferAttribute(col.faces, 1));
    // Smooth shading except across sharp edges (a mug's rim and bottom stay crisp).
    const creased = toCreasedNormals(g, Math.PI / 5);
    creased.computeBoundingSphere();
    return creased;
  });
}

function setSegment(out, a, b, radius) {
  tmpMid.addVectors(a, b).multiplyScalar(0.5);
  tmpDir.subVectors(b, a);
  const len = tmpDir.length();
  if (!(len > 1e-9) || !Number.isFinite(len)) {
    out.copy(ZERO);
    return false;
  }
  tmpQ.setFromUnitVectors(Y, tmpDir.multiplyScalar(1 / len));
  out.compose(tmpMid, tmpQ, tmpS.set(radius, len, radius));
  return true;
}

function finite(v) {
  return Number.isFinite(v.x) && Number.isFinite(v.y) && Number.isFinite(v.z);
}

export class SkeletonView {
  // scene: parsed scene (scene.js); index: skeleton index; colliderGeometries: shared geometries;
  // groundLevel: height of the grid along scene.up.
  constructor(scene, index, colliderGeometries, groundLevel) {
    this.data = scene;
    this.index = index;
    this.sk = scene.skeletons[index];
    this.scene = new Scene();
    const up = new Vector3(...scene.up);

    // Lights: a sky/ground fill and a key light that follows the camera (updateLights).
    const hemi = new HemisphereLight(0xffffff, 0x505050, 1.6);
    hemi.position.copy(up);
    this.scene.add(hemi);
    this.key = new DirectionalLight(0xffffff, 2.2);
    this.scene.add(this.key);
    this.scene.add(this.key.target);

    // Ground grid, 10 cm cells, perpendicular to up.
    const grid = new GridHelper(6, 60, new Color(COLORS.GRID_CENTER), new Color(COLORS.GRID_LINES));
    grid.quaternion.setFromUnitVectors(Y, up);
    grid.position.copy(up).multiplyScalar(groundLevel);
    this.scene.add(grid);

    // Colliders.
    this.colliderMats = {
      translucent: new MeshStandardMaterial({ color: COLORS.COLLIDER, roughness: 0.55, metalness: 0.0, transparent: true, opacity: 0.55, depthWrite: false, side: DoubleSide }),
      solid: new MeshStandardMaterial({ color: COLORS.COLLIDER, roughness: 0.55, metalness: 0.0, side: DoubleSide }),
      wireframe: new MeshStandardMaterial({ color: COLORS.COLLIDER, roughness: 0.55, wireframe: true }),
    };
    this.colliderMeshes = colliderGeometries.map((g, i) => {
      const m = new Mesh(g, this.colliderMats.translucent);
      m.name = scene.colliders[i].name;
      m.renderOrder = 1;
      this.scene.add(m);
      return m;
    });
    this.colliderMode = 'translucent';

    // Capsules of this skeleton.
    const handColor = COLORS.HAND[index] || COLORS.HAND[0];
    const jointColor = COLORS.HAND_JOINT[index] || COLORS.HAND_JOINT[0];
    this.handMat = new MeshStandardMaterial({ color: handColor, roughness: 0.45, metalness: 0.0 });
    this.penMat = new MeshStandardMaterial({ color: COLORS.PENETRATING, emissive: COLORS.PENETRATING_EMISSIVE, roughness: 0.4 });
    this.capsules = scene.capsules.filter((c) => c.skeleton === index);
    const J = this.sk.J;
    const jointRadius = new Float32Array(J);
    const covered = new Set();
    this.capsuleMeshes = this.capsules.map((c) => {
      const body = new Mesh(unitCylinder, this.handMat);
      const endA = new Mesh(unitSphere, this.handMat);
      const endB = new Mesh(unitSphere, this.handMat);
      for (const m of [body, endA, endB]) {
        m.matrixAutoUpdate = false;
        this.scene.add(m);
      }
      jointRadius[c.a] = Math.max(jointRadius[c.a], c.radius);
      jointRadius[c.b] = Math.max(jointRadius[c.b], c.radius);
      covered.add(`${Math.min(c.a, c.b)}:${Math.max(c.a, c.b)}`);
      return { body, endA, endB, penetrating: false };
    });

    // Joints: hand joints just wider than their capsules, body joints grey.
    const hand = new Set(this.sk.handJoints);
    this.jointRadius = new Float32Array(J);
    const handIdx = [];
    const bodyIdx = [];
    for (let j = 0; j < J; j++) {
      if (hand.has(j)) {
        handIdx.push(j);
        this.jointRadius[j] = jointRadius[j] > 0 ? jointRadius[j] * 1.12 : 0.006;
      } else {
        bodyIdx.push(j);
        this.jointRadius[j] = jointRadius[j] > 0 ? jointRadius[j] * 1.12 : 0.014;
      }
    }
    this.handJointIdx = handIdx;
    this.bodyJointIdx = bodyIdx;
    this.handJoints = new InstancedMesh(unitSphereLow, new MeshStandardMaterial({ color: jointColor, roughness: 0.5 }), Math.max(1, handIdx.length));
    this.bodyJoints = new InstancedMesh(unitSphereLow, new MeshStandardMaterial({ color: COLORS.BODY, roughness: 0.6 }), Math.max(1, bodyIdx.length));
    this.handJoints.count = handIdx.length;
    this.bodyJoints.count = bodyIdx.length;

    // Bones not drawn as capsules: thin between hand joints, thicker grey for the body.
    const handBones = [];
    const bodyBones = [];
    for (let j = 0; j < J; j++) {
      const p = this.sk.parents[j];
      if (p < 0 || covered.has(`${Math.min(p, j)}:${Math.max(p, j)}`)) continue;
      (hand.has(p) && hand.has(j) ? handBones : bodyBones).push([p, j]);
    }
    this.handBoneList = handBones;
    this.bodyBoneList = bodyBones;
    this.handBones = new InstancedMesh(unitCylinderLow, new MeshStandardMaterial({ color: jointColor, roughness: 0.5 }), Math.max(1, handBones.length));
    this.bodyBones = new InstancedMesh(unitCylinderLow, new MeshStandardMaterial({ color: COLORS.BODY, roughness: 0.6 }), Math.max(1, bodyBones.length));
    this.handBones.count = handBones.length;
    this.bodyBones.count = bodyBones.length;
    for (const m of [this.handJoints, this.bodyJoints, this.handBones, this.bodyBones]) {
      m.frustumCulled = false;
      this.scene.add(m);
    }
  }

  joint(f, j, out) {
    const P = this.sk.positions;
    const o = (f * this.sk.J + j) * 3;
    return out.set(P[o], P[o + 1], P[o + 2]);
  }

  // Poses everything at frame f; returns the penetrating capsules [{name, depth}] of this skeleton.
  update(f) {
    const sk = this.sk;
    const fill = (mesh, list, radius) => {
      list.forEach((j, k) => {
        this.joint(f, j, tmpA);
        if (!finite(tmpA)) mesh.setMatrixAt(k, ZERO);
        else mesh.setMatrixAt(k, tmpM.compose(tmpA, tmpQ.identity(), tmpS.setScalar(radius[j])));
      });
      mesh.instanceMatrix.needsUpdate = true;
    };
    fill(this.handJoints, this.handJointIdx, this.jointRadius);
    fill(this.bodyJoints, this.bodyJointIdx, this.jointRadius);
    const bones = (mesh, list, r) => {
      list.forEach(([p, j], k) => {
        this.joint(f, p, tmpA);
        this.joint(f, j, tmpB);
        setSegment(tmpM, tmpA, tmpB, r);
        mesh.setMatrixAt(k, tmpM);
      });
      mesh.instanceMatrix.needsUpdate = true;
    };
    bones(this.handBones, this.handBoneList, 0.0025);
    bones(this.bodyBones, this.bodyBoneList, 0.007);

    const pen = [];
    const { depth, C } = this.data;
    this.capsules.forEach((c, k) => {
      const m = this.capsuleMeshes[k];
      this.joint(f, c.a, tmpA);
      this.joint(f, c.b, tmpB);
      const ok = finite(tmpA) && finite(tmpB);
      m.body.visible = m.endA.visible = m.endB.visible = ok;
      if (!ok) return;
      if (!setSegment(m.body.matrix, tmpA, tmpB, c.radius)) m.body.visible = false;
      m.endA.matrix.compose(tmpA, tmpQ.identity(), tmpS.setScalar(c.radius));
      m.endB.matrix.compose(tmpB, tmpQ.identity(), tmpS.setScalar(c.radius));
      m.body.matrixWorldNeedsUpdate = m.endA.matrixWorldNeedsUpdate = m.endB.matrixWorldNeedsUpdate = true;
      const d = depth[f * C + c.index];
      const isPen = d > COLORS.PENETRATION_THRESHOLD_M;
      if (isPen) pen.push({ name: c.name, depth: d });
      if (isPen !== m.penetrating) {
        m.penetrating = isPen;
        m.body.material = m.endA.material = m.endB.material = isPen ? this.penMat : this.handMat;
      }
    });

    this.data.colliders.forEach((col, i) => {
      const mesh = this.colliderMeshes[i];
      const o = f * 7;
      const P = col.poses;
      mesh.position.set(P[o], P[o + 1], P[o + 2]);
      mesh.quaternion.set(P[o + 3], P[o + 4], P[o + 5], P[o + 6]);
      const qn = mesh.quaternion.length();
      const ok = finite(mesh.position) && Number.isFinite(qn) && qn > 1e-6;
      if (ok) mesh.quaternion.normalize();
      mesh.visible = ok && this.colliderMode !== 'hidden';
    });
    pen.sort((a, b) => b.depth - a.depth);
    return pen;
  }

  setColliderMode(mode) {
    this.colliderMode = mode;
    for (const m of this.colliderMeshes) {
      if (mode !== 'hidden') m.material = this.colliderMats[mode];
      m.visible = mode !== 'hidden';
    }
  }

  // Key light from over the viewer's shoulder, so the hand is always lit from the front.
  updateLights(camera, target) {
    tmpDir.subVectors(camera.position, target);
    const right = tmpB.crossVectors(tmpDir, camera.up).normalize();
    this.key.position.copy(camera.position).addScaledVector(camera.up, tmpDir.length() * 0.6).addScaledVector(right, -tmpDir.length() * 0.4);
    this.key.target.position.copy(target);
    this.key.target.updateMatrixWorld();
  }
}
