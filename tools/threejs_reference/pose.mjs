#!/usr/bin/env node
// A peer evaluation of glTF 2.0 skinned meshes with morph targets, by three.js (npm package `three`,
// pinned in package.json): GLTFLoader reads the file, an AnimationMixer plays one animation, and each
// vertex comes from three's own CPU path, SkinnedMesh.getVertexPosition (morph targets, then skinning),
// taken to world space with the mesh's world matrix.
//
//   node pose.mjs FILE.glb|FILE.gltf [--time T | --times LIST] [--animation N] [--raw-rotations]
//
// --times LIST: several poses from one run (Node.js start-up is most of the cost of one pose), LIST a
// comma-separated list of times and the word `rest` (the rest pose); each pose is preceded by a
// "# time T" line ("# time rest"), and each is evaluated on a freshly parsed copy of the file.
//
// Output (stdout), the order of tests/io/gltf_reference.py's CLI: nodes in glTF node index order that
// have both `mesh` and `skin`; within each, the mesh's primitives in order; within each primitive, the
// vertices in accessor order. One "# node N mesh M primitive P vertices K" line per primitive, then one
// "v x y z" line per vertex (shortest round-trip decimal, i.e. up to 17 significant digits).
//
// Time: without --time, the rest pose: node TRS / matrix as stored, morph weights node.weights over
// mesh.weights (zeros where neither). With --time T, animation N (default 0) is played with LoopOnce
// and clampWhenFinished, which hold the first / last key value outside the key range as glTF does:
// the action clamps clip time to [0, duration] (duration = the last key of any channel; glTF times are
// >= 0), and each track holds its own first / last value outside its own keys. An animation index the
// file does not have gives the rest pose (as gltf_reference.py).
//
// Mapping three.js objects back to glTF indices: GLTFLoader's parser.associations maps each primitive's
// Mesh to {meshes, primitives} and each node's Object3D to {nodes}. A node whose mesh has one primitive
// is that Mesh itself (both entries on one object); a node whose mesh has several is a Group holding one
// Mesh per primitive, so the node index is on the parent.
//
// Where three.js differs from the glTF specification (the generated test files avoid all of these):
//   * Only JOINTS_0 / WEIGHTS_0 are read: four influences per vertex; JOINTS_1 / WEIGHTS_1 are ignored.
//   * Weights are renormalised by GLTFLoader (SkinnedMesh.normalizeSkinWeights); a zero-sum vertex is
//     bound to its first joint with weight 1 (the spec leaves it undefined).
//   * The skinned mesh node's transform: three r187 binds with the identity bind matrix and, in the
//     default "attached" bind mode, applies the inverse of the mesh's current world matrix after
//     skinning, so mesh.matrixWorld * getVertexPosition() is the spec's sum_i w_i joint_i * IBM_i * v
//     whatever the node's transform. Earlier releases bound with the mesh's world matrix at load time.
//     The generated files still keep skinned mesh nodes at identity.
//   * Only the default scene is built; joints outside it are updated here through their parents.
//   * Keyframe times and values are stored as float32 (glTF's own type); interpolated values are
//     float32 too, a relative error near 1e-7.
//   * Rotations are used as stored and as interpolated, not renormalised: a node rotation or key that
//     is only nearly unit (SimpleSkin's keys are rounded to 3 digits, |q| = 1.00023) makes a matrix
//     that is not a rotation (SimpleSkin at the key t = 0.5: 1.5e-4 of the bounding-box diagonal), and
//     slerp between such keys (Quaternion.slerpFlat) takes its angle from their unnormalised dot
//     product (SimpleSkin at t = 0.185, even with the result renormalised: 1.8e-5). The spec asks for
//     unit quaternions and slerps between unit keys, so this script divides every STEP / LINEAR
//     rotation key by its length before playing and every node's quaternion after the mixer has run;
//     --raw-rotations leaves three's values as they are.
// Textures are not loaded (Node.js has no image decoder): a plugin answers every texture with null.
//
// .glb is parsed from its bytes. .gltf: buffers with relative file URIs are read here and handed to the
// loader as data: URIs (fetch in Node.js reads data: URIs but not files); embedded data: URIs as is.
//
// Exit: 0 success, 1 the file cannot be read or evaluated, 2 bad usage.

import fs from 'node:fs';
import path from 'node:path';
import { AnimationMixer, LoopOnce, Vector3 } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

// FileLoader (which GLTFLoader uses for a .gltf's buffers) reports progress with the DOM's ProgressEvent,
// which Node.js 20 lacks; a stand-in carrying the same fields is enough.
if (typeof globalThis.ProgressEvent === 'undefined') {
  globalThis.ProgressEvent = class ProgressEvent extends Event {
    constructor(type, init = {}) {
      super(type);
      this.lengthComputable = Boolean(init.lengthComputable);
      this.loaded = init.loaded || 0;
      this.total = init.total || 0;
    }
  };
}

const USAGE = 'usage: node pose.mjs FILE.glb|FILE.gltf [--time T | --times LIST] [--animation N] [--raw-rotations]';

function usageError(msg) {
  console.error(`pose.mjs: ${msg}`);
  console.error(USAGE);
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { file: null, time: null, times: null, animation: 0, rawRotations: false };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    const value = () => {
      if (i + 1 >= argv.length) usageError(`${a} needs a value`);
      return argv[++i];
    };
    if (a === '-h' || a === '--help') {
      console.log(USAGE);
      process.exit(0);
    } else if (a === '--time') {
      opts.time = parseTime(value(), a);
    } else if (a === '--times') {
      opts.times = value().split(',').map((v) => (v.trim() === 'rest' ? null : parseTime(v, a)));
    } else if (a === '--animation') {
      const v = value();
      if (!/^\d+$/.test(v)) usageError(`--animation needs a non-negative integer, got '${v}'`);
      opts.animation = Number(v);
    } else if (a === '--raw-rotations') {
      opts.rawRotations = true;
    } else if (a.startsWith('-') && a !== '-') {
      usageError(`unknown option '${a}'`);
    } else if (opts.file === null) {
      opts.file = a;
    } else {
      usageError(`more than one FILE given ('${opts.file}', '${a}')`);
    }
  }
  if (opts.file === null) usageError('no FILE given');
  if (opts.time !== null && opts.times !== null) usageError('--time and --times exclude each other');
  return opts;
}

function parseTime(v, option) {
  const t = Number(v);
  if (v.trim() === '' || !Number.isFinite(t)) usageError(`${option} needs numbers, got '${v}'`);
  return t;
}

// The bytes GLTFLoader.parse gets: a .glb as stored; a .gltf's JSON with every relative buffer URI
// replaced by a data: URI of that file's bytes.
function loaderInput(file) {
  const buf = fs.readFileSync(file);
  const isGlb = buf.length >= 4 && buf.toString('latin1', 0, 4) === 'glTF';
  if (isGlb) return buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
  const doc = JSON.parse(buf.toString('utf8').replace(/^\uFEFF/, ''));
  const baseDir = path.dirname(path.resolve(file));
  for (const b of doc.buffers || []) {
    if (b.uri === undefined || /^data:/i.test(b.uri)) continue;
    const bytes = fs.readFileSync(path.resolve(baseDir, decodeURIComponent(b.uri)));
    b.uri = 'data:application/octet-stream;base64,' + bytes.toString('base64');
  }
  return JSON.stringify(doc);
}

function load(input) {
  const loader = new GLTFLoader();
  loader.register(() => ({
    name: 'RIGSOLVE_no_textures',
    loadTexture: () => Promise.resolve(null),
  }));
  return new Promise((resolve, reject) => {
    loader.parse(input, '', resolve, reject);
  });
}

// [{node, mesh, primitive, object}] for every skinned primitive, in output order.
function skinnedPrimitives(gltf) {
  const { associations, json } = gltf.parser;
  const out = [];
  gltf.scene.traverse((o) => {
    if (!o.isSkinnedMesh) return;
    const own = associations.get(o) || {};
    const nodeIndex = own.nodes !== undefined ? own.nodes : (associations.get(o.parent) || {}).nodes;
    if (nodeIndex === undefined || own.primitives === undefined) {
      throw new Error(`skinned mesh '${o.name}' has no glTF node / primitive association`);
    }
    if (json.nodes[nodeIndex].skin === undefined) return;
    out.push({ node: nodeIndex, mesh: own.meshes, primitive: own.primitives, object: o });
  });
  out.sort((a, b) => a.node - b.node || a.primitive - b.primitive);
  return out;
}

// Each STEP / LINEAR rotation key divided by its length (a copy: the loader's track may share the
// accessor's array). CUBICSPLINE tracks hold tangents too and are left alone; their interpolant
// normalises its result.
function normalizeRotationKeys(clip) {
  for (const track of clip.tracks) {
    if (track.ValueTypeName !== 'quaternion' || track.values.length !== track.times.length * 4) continue;
    const v = Float32Array.from(track.values);
    for (let i = 0; i < v.length; i += 4) {
      const n = Math.hypot(v[i], v[i + 1], v[i + 2], v[i + 3]);
      if (n > 0) for (let c = 0; c < 4; c++) v[i + c] /= n;
    }
    track.values = v;
  }
}

function pose(gltf, time, animation, normalizeRotations) {
  if (time !== null && animation < gltf.animations.length) {
    const clip = gltf.animations[animation];
    if (normalizeRotations) normalizeRotationKeys(clip);
    const mixer = new AnimationMixer(gltf.scene);
    const action = mixer.clipAction(clip);
    action.setLoop(LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    mixer.setTime(time);
  }
  if (normalizeRotations) gltf.scene.traverse((o) => o.quaternion.normalize());
  gltf.scene.updateMatrixWorld(true);
}

const opts = parseArgs(process.argv.slice(2));

// The "# node ..." and "v ..." lines of one pose.
function poseLines(gltf, lines) {
  const v = new Vector3();
  for (const p of skinnedPrimitives(gltf)) {
    const mesh = p.object;
    // Joints outside the default scene get their world matrices from their own parent chain.
    for (const bone of mesh.skeleton.bones) bone.updateWorldMatrix(true, false);
    const count = mesh.geometry.attributes.position.count;
    lines.push(`# node ${p.node} mesh ${p.mesh} primitive ${p.primitive} vertices ${count}`);
    for (let i = 0; i < count; i++) {
      mesh.getVertexPosition(i, v);
      v.applyMatrix4(mesh.matrixWorld);
      lines.push(`v ${v.x} ${v.y} ${v.z}`);
    }
  }
}

async function main() {
  const input = loaderInput(opts.file);
  for (const time of opts.times ?? [opts.time]) {
    const gltf = await load(input);
    pose(gltf, time, opts.animation, !opts.rawRotations);
    const lines = opts.times ? [`# time ${time === null ? 'rest' : time}`] : [];
    poseLines(gltf, lines);
    if (lines.length) process.stdout.write(lines.join('\n') + '\n');
  }
  return 0;
}

main().then(
  (code) => { process.exitCode = code; },
  (err) => { console.error(`pose.mjs: ${opts.file}: ${err && err.stack ? err.stack : err}`); process.exitCode = 1; },
);
