// Reads and validates a fingersynth-view scene (format described in ../README.md).
// Every problem found is reported with the path of the offending field, so that a
// writer of the format (the C++ `fingersynth view`) can fix it from the message alone.

export class SceneError extends Error {
  constructor(problems) {
    super(problems.join('\n'));
    this.name = 'SceneError';
    this.problems = problems;
  }
}

function decodeBase64(text) {
  if (typeof Uint8Array.fromBase64 === 'function') return Uint8Array.fromBase64(text);
  const bin = atob(text);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

const littleEndian = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;

class Checker {
  constructor() {
    this.problems = [];
  }
  fail(path, msg) {
    this.problems.push(`${path}: ${msg}`);
    return undefined;
  }
  field(obj, key, path) {
    if (obj === null || typeof obj !== 'object' || !(key in obj)) return this.fail(`${path}.${key}`, 'missing');
    return obj[key];
  }
  string(obj, key, path, fallback) {
    if (fallback !== undefined && (obj == null || !(key in obj))) return fallback;
    const v = this.field(obj, key, path);
    if (v === undefined) return undefined;
    if (typeof v !== 'string') return this.fail(`${path}.${key}`, `expected a string, got ${typeof v}`);
    return v;
  }
  number(obj, key, path, { integer = false, min = -Infinity } = {}) {
    const v = this.field(obj, key, path);
    if (v === undefined) return undefined;
    if (typeof v !== 'number' || !Number.isFinite(v)) return this.fail(`${path}.${key}`, `expected a number, got ${JSON.stringify(v)}`);
    if (integer && !Number.isInteger(v)) return this.fail(`${path}.${key}`, `expected an integer, got ${v}`);
    if (v < min) return this.fail(`${path}.${key}`, `must be >= ${min}, got ${v}`);
    return v;
  }
  array(obj, key, path) {
    const v = this.field(obj, key, path);
    if (v === undefined) return undefined;
    if (!Array.isArray(v)) return this.fail(`${path}.${key}`, `expected an array, got ${typeof v}`);
    return v;
  }
  intArray(obj, key, path, lo, hi, len) {
    const v = this.array(obj, key, path);
    if (v === undefined) return undefined;
    if (len !== undefined && v.length !== len) return this.fail(`${path}.${key}`, `expected ${len} entries, got ${v.length}`);
    for (let i = 0; i < v.length; i++) {
      const x = v[i];
      if (!Number.isInteger(x) || x < lo || x >= hi) return this.fail(`${path}.${key}[${i}]`, `expected an integer in [${lo}, ${hi}), got ${JSON.stringify(x)}`);
    }
    return v;
  }
  // Base64 of little-endian float32 (kind 'f32') or uint32 (kind 'u32'); `expected` is the element count.
  binary(obj, key, path, kind, expected, what) {
    const v = this.string(obj, key, path);
    if (v === undefined) return undefined;
    let bytes;
    try {
      bytes = decodeBase64(v.replace(/\s+/g, ''));
    } catch (e) {
      return this.fail(`${path}.${key}`, `not valid base64 (${e.message})`);
    }
    if (bytes.length % 4 !== 0) return this.fail(`${path}.${key}`, `decodes to ${bytes.length} bytes, not a multiple of 4`);
    const count = bytes.length / 4;
    if (expected !== undefined && count !== expected) {
      return this.fail(`${path}.${key}`, `expected ${what} = ${expected} ${kind} values, got ${count}`);
    }
    const buf = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.length);
    if (!littleEndian) {
      const dv = new DataView(buf);
      for (let i = 0; i < count; i++) dv.setUint32(i * 4, dv.getUint32(i * 4, true), false);
    }
    return kind === 'f32' ? new Float32Array(buf) : new Uint32Array(buf);
  }
}

// Returns the parsed, checked scene; throws SceneError listing every problem found.
export function parseScene(raw) {
  const c = new Checker();
  const s = raw;
  if (s === null || typeof s !== 'object' || Array.isArray(s)) throw new SceneError(['scene: expected a JSON object']);

  const format = c.string(s, 'format', 'scene');
  if (format !== undefined && format !== 'fingersynth-view') c.fail('scene.format', `expected "fingersynth-view", got ${JSON.stringify(format)}`);
  const version = c.number(s, 'version', 'scene', { integer: true });
  if (version !== undefined && version !== 1) c.fail('scene.version', `this viewer reads version 1, got ${version}`);
  if (c.problems.length) throw new SceneError(c.problems);

  const title = c.string(s, 'title', 'scene', 'fingersynth scene');
  const fps = c.number(s, 'fps', 'scene');
  if (fps !== undefined && fps <= 0) c.fail('scene.fps', `must be > 0, got ${fps}`);
  const N = c.number(s, 'num_frames', 'scene', { integer: true, min: 1 });
  // Optional: which frames of the take the scene's frames are (first_frame + i * frame_stride).
  const firstFrame = 'first_frame' in s ? c.number(s, 'first_frame', 'scene', { integer: true, min: 0 }) : 0;
  const frameStride = 'frame_stride' in s ? c.number(s, 'frame_stride', 'scene', { integer: true, min: 1 }) : 1;

  let up = [0, 1, 0];
  const upRaw = c.array(s, 'up', 'scene');
  if (upRaw !== undefined) {
    const len = upRaw.length === 3 && upRaw.every((x) => typeof x === 'number' && Number.isFinite(x)) ? Math.hypot(...upRaw) : 0;
    if (len < 1e-6) c.fail('scene.up', `expected 3 finite numbers, not all zero, got ${JSON.stringify(upRaw)}`);
    else up = upRaw.map((x) => x / len);
  }
  if (N === undefined) throw new SceneError(c.problems); // every array length depends on it

  const skeletons = [];
  const skRaw = c.array(s, 'skeletons', 'scene');
  if (skRaw !== undefined && (skRaw.length < 1 || skRaw.length > 2)) c.fail('scene.skeletons', `expected 1 or 2 skeletons, got ${skRaw.length}`);
  (skRaw || []).slice(0, 2).forEach((sk, i) => {
    const p = `scene.skeletons[${i}]`;
    if (sk === null || typeof sk !== 'object') return c.fail(p, 'expected an object');
    const name = c.string(sk, 'name', p, i === 0 ? 'synthesized' : 'captured');
    const jointNames = c.array(sk, 'joint_names', p);
    if (jointNames === undefined) return;
    const J = jointNames.length;
    if (J === 0) return c.fail(`${p}.joint_names`, 'no joints');
    jointNames.forEach((n, j) => {
      if (typeof n !== 'string') c.fail(`${p}.joint_names[${j}]`, 'expected a string');
    });
    const parents = c.intArray(sk, 'parents', p, -1, J, J);
    const positions = c.binary(sk, 'positions', p, 'f32', N * J * 3, `num_frames*J*3 = ${N}*${J}*3`);
    const handJoints = c.intArray(sk, 'hand_joints', p, 0, J);
    skeletons.push({ name, jointNames, parents, positions, handJoints, J });
  });

  const capsules = [];
  const capRaw = c.array(s, 'capsules', 'scene');
  (capRaw || []).forEach((cap, i) => {
    const p = `scene.capsules[${i}]`;
    if (cap === null || typeof cap !== 'object') return c.fail(p, 'expected an object');
    const sk = c.number(cap, 'skeleton', p, { integer: true, min: 0 });
    if (sk !== undefined && sk >= skeletons.length) return c.fail(`${p}.skeleton`, `no skeleton ${sk} (there are ${skeletons.length})`);
    const J = sk !== undefined && skeletons[sk] ? skeletons[sk].J : Infinity;
    const a = c.number(cap, 'joint_a', p, { integer: true, min: 0 });
    const b = c.number(cap, 'joint_b', p, { integer: true, min: 0 });
    if (a !== undefined && a >= J) c.fail(`${p}.joint_a`, `joint ${a} out of range (skeleton ${sk} has ${J} joints)`);
    if (b !== undefined && b >= J) c.fail(`${p}.joint_b`, `joint ${b} out of range (skeleton ${sk} has ${J} joints)`);
    const radius = c.number(cap, 'radius', p, { min: 0 });
    const name = c.string(cap, 'name', p, `capsule ${i}`);
    capsules.push({ skeleton: sk, a, b, radius, name, index: i });
  });
  const C = capsules.length;
  let depth = new Float32Array(0);
  if (C > 0 || (s && 'capsule_depth' in s)) {
    const d = c.binary(s, 'capsule_depth', 'scene', 'f32', N * C, `num_frames*C = ${N}*${C}`);
    if (d !== undefined) depth = d;
  }

  const colliders = [];
  const colRaw = c.array(s, 'colliders', 'scene');
  (colRaw || []).forEach((col, i) => {
    const p = `scene.colliders[${i}]`;
    if (col === null || typeof col !== 'object') return c.fail(p, 'expected an object');
    const name = c.string(col, 'name', p, `collider ${i}`);
    const cls = c.string(col, 'class', p, '');
    const vertices = c.binary(col, 'vertices', p, 'f32');
    if (vertices !== undefined && vertices.length % 3 !== 0) c.fail(`${p}.vertices`, `${vertices.length} floats, not a multiple of 3`);
    const faces = c.binary(col, 'faces', p, 'u32');
    if (faces !== undefined) {
      if (faces.length % 3 !== 0) c.fail(`${p}.faces`, `${faces.length} indices, not a multiple of 3`);
      const V = vertices ? vertices.length / 3 : Infinity;
      for (let k = 0; k < faces.length; k++) {
        if (faces[k] >= V) {
          c.fail(`${p}.faces`, `index ${faces[k]} at position ${k} out of range (${V} vertices)`);
          break;
        }
      }
    }
    const poses = c.binary(col, 'poses', p, 'f32', N * 7, `num_frames*7 = ${N}*7`);
    colliders.push({ name, cls, vertices, faces, poses });
  });

  const curves = [];
  const curRaw = c.array(s, 'curves', 'scene');
  (curRaw || []).forEach((cu, i) => {
    const p = `scene.curves[${i}]`;
    if (cu === null || typeof cu !== 'object') return c.fail(p, 'expected an object');
    const name = c.string(cu, 'name', p, `curve ${i}`);
    const unit = c.string(cu, 'unit', p, '');
    const values = c.binary(cu, 'values', p, 'f32', N, 'num_frames');
    curves.push({ name, unit, values });
  });

  if (c.problems.length) throw new SceneError(c.problems);
  return { title, fps, N, firstFrame, frameStride, up, skeletons, capsules, C, depth, colliders, curves };
}
