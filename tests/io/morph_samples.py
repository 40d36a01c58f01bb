#!/usr/bin/env python3
"""Generator of glTF 2.0 test files with morph targets on a skinned tube.

    morph_samples.py OUT_DIR        writes every variant, prints one path a line

Usage as a module:
    generate(out_dir) -> list of paths written, in VARIANTS order

Every file holds one tube along a chain of three joints (root, mid, tip)
under an "armature" node with its own rotation and translation, skinned with
one influence set (JOINTS_0 / WEIGHTS_0, up to three non-zero weights per
vertex), and three morph targets:
  0 "bulge"  radial POSITION displacement with a NORMAL displacement,
  1 "shear"  POSITION displacement growing along the tube (no NORMAL),
  2 "ripple" POSITION on about a quarter of the vertices, NORMAL on all.
The skinned mesh node sits at the scene root with the identity transform.
Animation 0 (where there is one) rotates mid and tip, moves root and scales
tip, with keys from 0.25 s to 2 s; a "weights" channel, where present, has
keys from 0.5 s to 2.5 s and weights in [-0.25, 1.25].

The variants (VARIANTS) differ in where the weights come from and how they are
stored: mesh.weights only, node.weights over mesh.weights, animated weights
with LINEAR, STEP and CUBICSPLINE samplers (the CUBICSPLINE file's joint
channels are cubic too), two primitives on one mesh, sparse accessors for two
targets' displacements (one with, one without a base buffer view), targets
with no animation at all; .glb files and .gltf files with the buffer embedded
as a data: URI. Each variant draws from numpy's default_rng with its own fixed
seed, so the files are the same on every run.

These files keep to what three.js evaluates as the spec says (one influence
set; the skinned mesh node at identity), so that tools/threejs_reference can
serve as a peer on them. They pass the Khronos validator with 0 errors.
"""

import base64
import json
import math
import os
import struct
import sys

import numpy as np

FLOAT, UBYTE, USHORT = 5126, 5121, 5123
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
COMPONENTS = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}

TARGET_NAMES = ["bulge", "shear", "ripple"]
JOINT_KEYS = [0.25, 0.75, 1.25, 2.0]
WEIGHT_KEYS = [0.5, 1.0, 1.5, 2.5]
TUBE_HEIGHT = 2.0
SEGMENT = 0.7  # root -> mid -> tip spacing along the tube

# name: (seed, options). Options: form ("glb" / "gltf"), weights ("mesh": mesh.weights only; "node":
# node.weights over mesh.weights; None: neither), channel (interpolation of the "weights" channel or
# None), joints (interpolation of the joint channels or None for no animation), primitives (1 or 2),
# sparse (targets 1 and 2 as sparse accessors).
VARIANTS = {
    "morph_mesh_weights.glb": (101, dict(weights="mesh", channel=None, joints="LINEAR")),
    "morph_node_weights.glb": (102, dict(weights="node", channel=None, joints="LINEAR")),
    "morph_linear.glb": (103, dict(weights=None, channel="LINEAR", joints="LINEAR")),
    "morph_linear.gltf": (103, dict(weights=None, channel="LINEAR", joints="LINEAR")),
    "morph_step.glb": (104, dict(weights="mesh", channel="STEP", joints="LINEAR")),
    "morph_cubic.glb": (105, dict(weights="node", channel="CUBICSPLINE", joints="CUBICSPLINE")),
    "morph_cubic.gltf": (105, dict(weights="node", channel="CUBICSPLINE", joints="CUBICSPLINE")),
    "morph_two_primitives.glb": (106, dict(weights="mesh", channel="LINEAR", joints="LINEAR", primitives=2)),
    "morph_sparse.glb": (107, dict(weights="mesh", channel="LINEAR", joints="LINEAR", sparse=True)),
    "morph_sparse.gltf": (107, dict(weights="mesh", channel="LINEAR", joints="LINEAR", sparse=True)),
    "morph_static.glb": (108, dict(weights="node", channel=None, joints=None)),
}


# --------------------------------------------------------------------------
# Small maths
# --------------------------------------------------------------------------

def quat_axis_angle(axis, angle):
    """Unit quaternion (x, y, z, w) of a rotation by `angle` about `axis`."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.append(axis * math.sin(angle / 2), math.cos(angle / 2))


def quat_matrix(q):
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_product(p, q):
    """Hamilton product p * q of (x, y, z, w) quaternions, normalised."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    r = np.array([pw * qx + px * qw + py * qz - pz * qy,
                  pw * qy - px * qz + py * qw + pz * qx,
                  pw * qz + px * qy - py * qx + pz * qw,
                  pw * qw - px * qx - py * qy - pz * qz])
    return r / np.linalg.norm(r)


def local_matrix(t=(0, 0, 0), r=(0, 0, 0, 1), s=(1, 1, 1)):
    m = np.eye(4)
    m[:3, :3] = quat_matrix(r) @ np.diag(s)
    m[:3, 3] = t
    return m


def inverse_rigid(m):
    """Inverse of a rotation + translation matrix, with an exact (0, 0, 0, 1) last row."""
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def random_rotation(rng, max_angle):
    return quat_axis_angle(rng.normal(size=3), rng.uniform(-max_angle, max_angle))


# --------------------------------------------------------------------------
# The buffer and the JSON
# --------------------------------------------------------------------------

class Asset:
    """A glTF JSON document and its one binary buffer, built up piece by piece."""

    def __init__(self):
        self.json = {"asset": {"version": "2.0", "generator": "rigsolve tests/io/morph_samples.py"},
                     "accessors": [], "bufferViews": []}
        self.blob = bytearray()

    def view(self, data, target=None):
        """Appends bytes as a new buffer view (4-byte aligned); returns its index."""
        self.blob += b"\0" * (-len(self.blob) % 4)
        v = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        self.blob += data
        self.json["bufferViews"].append(v)
        return len(self.json["bufferViews"]) - 1

    def _add(self, accessor):
        self.json["accessors"].append(accessor)
        return len(self.json["accessors"]) - 1

    def accessor(self, values, kind, component=FLOAT, target=None, bounds=False):
        """An accessor over a new view holding `values` ((count, n) or (count,))."""
        dtype = {FLOAT: "<f4", UBYTE: "<u1", USHORT: "<u2"}[component]
        arr = np.ascontiguousarray(values, dtype=dtype).reshape(-1, COMPONENTS[kind])
        acc = {"bufferView": self.view(arr.tobytes(), target), "componentType": component,
               "count": len(arr), "type": kind}
        if bounds:
            acc["min"], acc["max"] = bounds_of(arr)
        return self._add(acc)

    def sparse_accessor(self, values, indices, base=None):
        """A float VEC3 accessor whose elements at `indices` are values[indices], the rest those of
        `base` ((count, 3) array, stored in its own view) or zeros when base is None."""
        values = np.asarray(values, dtype=np.float32)
        indices = np.asarray(indices, dtype=np.uint16)
        effective = np.zeros_like(values) if base is None else np.array(base, dtype=np.float32)
        effective[indices] = values[indices]
        acc = {"componentType": FLOAT, "count": len(values), "type": "VEC3",
               "sparse": {"count": len(indices),
                          "indices": {"bufferView": self.view(indices.tobytes()), "componentType": USHORT},
                          "values": {"bufferView": self.view(values[indices].tobytes())}}}
        if base is not None:
            acc["bufferView"] = self.view(np.asarray(base, dtype="<f4").tobytes(), ARRAY_BUFFER)
        acc["min"], acc["max"] = bounds_of(effective)
        return self._add(acc)

    def glb_bytes(self):
        self.json["buffers"] = [{"byteLength": len(self.blob)}]
        text = json.dumps(self.json, separators=(",", ":")).encode("utf-8")
        text += b" " * (-len(text) % 4)
        data = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(data), 0x004E4942) + data
        return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks

    def gltf_bytes(self):
        """The JSON with the buffer embedded as a base64 data: URI."""
        uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.blob)).decode("ascii")
        self.json["buffers"] = [{"byteLength": len(self.blob), "uri": uri}]
        return json.dumps(self.json, indent=1).encode("utf-8")


def bounds_of(arr):
    """min / max per component, as the float32 values stored (the validator compares exactly)."""
    arr = np.asarray(arr)
    return [float(x) for x in arr.min(axis=0)], [float(x) for x in arr.max(axis=0)]


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------

def tube(rings, segments, radius, height):
    """Positions and normals (local frame, axis +Y from 0 to height) and per-ring heights."""
    heights = np.linspace(0.0, height, rings)
    angles = np.arange(segments) * (2 * math.pi / segments)
    y, a = np.meshgrid(heights, angles, indexing="ij")
    radial = np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], axis=-1).reshape(-1, 3)
    pos = radial * radius + np.stack([np.zeros(y.size), y.reshape(-1), np.zeros(y.size)], axis=1)
    return pos, radial, heights


def tube_triangles(rings, segments):
    """Counter-clockwise (seen from outside) triangles of the tube's side."""
    tris = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            tris += [(a, c, b), (b, c, d)]
    return np.array(tris, dtype=np.uint16)


def skin_weights(y, rng):
    """JOINTS_0 (N, 4) and WEIGHTS_0 (N, 4) over joints 0, 1, 2 along the tube: hat functions between
    the segment middles, plus a little seeded noise so that many vertices have three influences.
    Per vertex the influences come largest first; unused slots name joint 0 with weight 0."""
    knots = np.array([0.5, 1.5, 2.5]) * SEGMENT
    w = np.stack([np.interp(y, knots, np.eye(3)[j]) for j in range(3)], axis=1)
    w += rng.uniform(0.0, 0.08, size=w.shape) * (rng.uniform(size=w.shape) < 0.5)
    w /= w.sum(axis=1, keepdims=True)
    order = np.argsort(-w, axis=1, kind="stable")
    w = np.take_along_axis(w, order, axis=1).astype(np.float32)
    # The largest weight takes the float32 rounding, so the stored weights sum to one and stay >= 0.
    w[:, 0] = np.float32(1.0) - w[:, 1] - w[:, 2]
    joints = np.where(w > 0, order, 0).astype(np.uint8)
    pad = np.zeros((len(y), 1))
    return np.hstack([joints, pad]).astype(np.uint8), np.hstack([w, pad]).astype(np.float32)


def morph_displacements(radial, y, rng):
    """(positions, normals) per target, local frame; normals None where a target has none."""
    n = len(y)
    along = np.sin(math.pi * y / TUBE_HEIGHT)[:, None]
    bulge = 0.12 * along * radial
    bulge_n = 0.2 * np.cos(math.pi * y / TUBE_HEIGHT)[:, None] * np.array([0.0, -1.0, 0.0]) * np.ones((n, 1))
    shear = np.stack([0.15 * (y / TUBE_HEIGHT) ** 2, 0.02 * y, -0.05 * y], axis=1) + rng.normal(0, 0.01, (n, 3))
    ripple = np.zeros((n, 3))
    picked = np.sort(rng.choice(n, size=n // 4, replace=False))
    ripple[picked] = rng.normal(0, 0.05, (len(picked), 3))
    ripple_n = rng.normal(0, 0.1, (n, 3))
    return [(bulge, bulge_n), (shear, None), (ripple, ripple_n)], picked


# --------------------------------------------------------------------------
# One file
# --------------------------------------------------------------------------

def build(seed, weights=None, channel=None, joints="LINEAR", primitives=1, sparse=False):
    rng = np.random.default_rng(seed)
    asset = Asset()
    doc = asset.json

    # Nodes: 0 the skinned tube (identity), 1 armature, 2 root, 3 mid, 4 tip.
    armature_trs = dict(t=rng.uniform(-0.5, 0.5, 3), r=random_rotation(rng, 0.6))
    root_trs = dict(t=np.zeros(3), r=random_rotation(rng, 0.3))
    mid_trs = dict(t=np.array([0.0, SEGMENT, 0.0]), r=random_rotation(rng, 0.2))
    tip_trs = dict(t=np.array([0.0, SEGMENT, 0.0]), r=np.array([0.0, 0.0, 0.0, 1.0]))
    world_root = local_matrix(**armature_trs) @ local_matrix(**root_trs)
    world_mid = world_root @ local_matrix(**mid_trs)
    world_tip = world_mid @ local_matrix(**tip_trs)
    ibm = np.stack([inverse_rigid(m).T.reshape(-1) for m in (world_root, world_mid, world_tip)])

    rings, segments = 11, 12
    pos_local, radial, heights = tube(rings, segments, 0.3, TUBE_HEIGHT)
    y = np.repeat(heights, segments)
    # The bind pose: the tube laid along the root joint's axis, in world space (= mesh space).
    to_world = world_root[:3, :3]
    pos = pos_local @ to_world.T + world_root[:3, 3]
    normals = radial @ to_world.T
    jnt, wgt = skin_weights(y, rng)
    targets, picked = morph_displacements(radial, y, rng)
    targets = [(d @ to_world.T, None if nd is None else nd @ to_world.T) for d, nd in targets]

    # Vertex ranges of the primitives: one tube, or its lower and upper halves (rings overlap at the cut).
    if primitives == 1:
        ranges = [(0, rings)]
    else:
        ranges = [(0, rings // 2 + 1), (rings // 2, rings)]
    prims = []
    for r0, r1 in ranges:
        sel = slice(r0 * segments, r1 * segments)
        tris = tube_triangles(r1 - r0, segments)
        prim = {"attributes": {
            "POSITION": asset.accessor(pos[sel], "VEC3", target=ARRAY_BUFFER, bounds=True),
            "NORMAL": asset.accessor(normals[sel], "VEC3", target=ARRAY_BUFFER),
            "JOINTS_0": asset.accessor(jnt[sel], "VEC4", UBYTE, target=ARRAY_BUFFER),
            "WEIGHTS_0": asset.accessor(wgt[sel], "VEC4", target=ARRAY_BUFFER)},
            "indices": asset.accessor(tris.reshape(-1), "SCALAR", USHORT, target=ELEMENT_ARRAY_BUFFER),
            "targets": []}
        for k, (d, nd) in enumerate(targets):
            d = d[sel]
            if sparse and k == 2:
                # Only the displaced vertices are stored; the rest are zeros (no base view).
                local = np.flatnonzero(np.any(d != 0, axis=1))
                t = {"POSITION": asset.sparse_accessor(d, local)}
            elif sparse and k == 1:
                # A base view of the smooth shear, with every fifth vertex replaced by a jolt.
                jolt = d + rng.normal(0, 0.04, d.shape)
                t = {"POSITION": asset.sparse_accessor(jolt, np.arange(0, len(d), 5), base=d)}
            else:
                t = {"POSITION": asset.accessor(d, "VEC3", target=ARRAY_BUFFER, bounds=True)}
            if nd is not None:
                t["NORMAL"] = asset.accessor(nd[sel], "VEC3", target=ARRAY_BUFFER)
            prim["targets"].append(t)
        prims.append(prim)
    mesh = {"name": "tube", "primitives": prims, "extras": {"targetNames": TARGET_NAMES}}
    tube_node = {"name": "tube", "mesh": 0, "skin": 0}
    if weights in ("mesh", "node"):
        mesh["weights"] = [float(x) for x in rng.uniform(0.0, 1.0, 3)]
    if weights == "node":
        tube_node["weights"] = [float(x) for x in rng.uniform(-0.2, 1.2, 3)]
    doc["meshes"] = [mesh]

    def trs(name, p, children=()):
        node = {"name": name, "translation": [float(x) for x in p["t"]],
                "rotation": [float(x) for x in p["r"]]}
        if children:
            node["children"] = list(children)
        return node
    doc["nodes"] = [tube_node, trs("armature", armature_trs, [2]), trs("root", root_trs, [3]),
                    trs("mid", mid_trs, [4]), trs("tip", tip_trs)]
    doc["skins"] = [{"name": "chain", "joints": [2, 3, 4], "skeleton": 2,
                     "inverseBindMatrices": asset.accessor(ibm, "MAT4")}]
    doc["scenes"] = [{"name": "scene", "nodes": [0, 1]}]
    doc["scene"] = 0

    if joints is not None:
        doc["animations"] = [animation(asset, rng, joints, channel, mid_trs, tip_trs)]
    return asset


def animation(asset, rng, joints, channel, mid_trs, tip_trs):
    """Joint channels (rotation of mid and tip, translation of root, scale of tip), interpolated as
    `joints`, and a "weights" channel on the tube node interpolated as `channel` (None: none)."""
    anim = {"name": "bend", "samplers": [], "channels": []}
    k = len(JOINT_KEYS)

    def times(keys):
        return asset.accessor(np.array(keys), "SCALAR", bounds=True)

    def add(node, path, interpolation, input_, values):
        """values: (K, n) key values; CUBICSPLINE gets seeded tangents around them."""
        values = np.asarray(values, dtype=np.float64)
        if interpolation == "CUBICSPLINE":
            spread = 0.5 * (np.abs(values).max() + 0.1)
            a = rng.normal(0, spread, values.shape)
            b = rng.normal(0, spread, values.shape)
            values = np.stack([a, values, b], axis=1).reshape(-1, values.shape[1])
        # A weights output is scalar: the weights of all targets, key after key.
        kind = "SCALAR" if path == "weights" else {3: "VEC3", 4: "VEC4"}[values.shape[1]]
        out = asset.accessor(values, kind)
        anim["samplers"].append({"input": input_, "output": out, "interpolation": interpolation})
        anim["channels"].append({"sampler": len(anim["samplers"]) - 1, "target": {"node": node, "path": path}})

    joint_times = times(JOINT_KEYS)

    def rotations(base):
        # Each key is the rest rotation followed by a seeded rotation of up to 70 degrees.
        out = []
        for _ in range(k):
            q = random_rotation(rng, math.radians(70))
            out.append(quat_product(base, q))
        return np.array(out)

    add(3, "rotation", joints, joint_times, rotations(mid_trs["r"]))
    add(4, "rotation", joints, joint_times, rotations(tip_trs["r"]))
    add(2, "translation", joints, joint_times, rng.uniform(-0.2, 0.2, (k, 3)))
    add(4, "scale", joints, joint_times, rng.uniform(0.8, 1.25, (k, 3)))
    if channel is not None:
        add(0, "weights", channel, times(WEIGHT_KEYS), rng.uniform(-0.25, 1.25, (len(WEIGHT_KEYS), 3)))
    return anim


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------

def generate(out_dir):
    """Writes every variant into out_dir; returns the paths in VARIANTS order."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, (seed, options) in VARIANTS.items():
        asset = build(seed, **options)
        path = os.path.join(out_dir, name)
        with open(path, "wb") as f:
            f.write(asset.glb_bytes() if name.endswith(".glb") else asset.gltf_bytes())
        paths.append(path)
    return paths


def main(argv):
    if len(argv) != 1 or argv[0].startswith("-"):
        print("usage: morph_samples.py OUT_DIR", file=sys.stderr)
        return 2
    for p in generate(argv[0]):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
