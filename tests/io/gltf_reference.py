#!/usr/bin/env python3
"""Independent reference evaluator of glTF 2.0 skinned-mesh posing.

Written from the glTF 2.0 specification only (standard library + numpy), so
that rigsolve's loader, animation sampler and skinning can be checked against
an implementation that shares none of their code or their mistakes.

Usage as a CLI:
    gltf_reference.py FILE.gltf|FILE.glb [--time T] [--animation N]
prints the posed, skinned vertices as OBJ-style "v x y z" lines, preceded by
one "# node ... primitive ..." comment line per primitive.

Usage as a module:
    posed_vertices(path, time=None, animation=0) -> (N, 3) float64 array

Output order (the contract rigsolve's `pose` OBJ output is compared with):
nodes in glTF node index order that have both `mesh` and `skin`; within each,
mesh primitives in order; within each primitive, vertices in accessor order.

Semantics:
  * world = sum_i w_i * jointWorld_i * IBM_i * v, v the morphed position; the
    skinned mesh node's own transform is ignored, as the spec requires.
  * All JOINTS_n / WEIGHTS_n sets are used. Per vertex, weights that sum to
    something other than 1 (but > 0) are renormalised (rigsolve's documented
    behaviour; RiggedFigure has such vertices). A vertex whose weights sum to
    0 is undefined by the spec; it evaluates to the origin and a warning is
    printed on stderr.
  * Morph targets (spec: Meshes, Morph Targets) are applied before skinning:
    v = POSITION + sum_i w_i * targets[i].POSITION (a target without POSITION
    displaces nothing). Normals are not evaluated, so NORMAL displacements are
    not used. The weights are the node's `weights`, else the mesh's, else
    zeros; an animated "weights" channel on the node replaces them at time t
    (its output holds one weight per target for each key; CUBICSPLINE stores
    in-tangents, values, out-tangents, one weight per target each).
  * time=None, or an animation index the file does not have, gives the rest
    pose (node TRS / matrix as stored, default morph weights).
  * Outside the key range a sampler holds its first / last value.
"""

import argparse
import base64
import json
import os
import struct
import sys
import urllib.parse

import numpy as np

# --------------------------------------------------------------------------
# Loading (.gltf with external / data: URI buffers, .glb)
# --------------------------------------------------------------------------

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


class Gltf:
    """Parsed JSON plus the raw bytes of every buffer."""

    def __init__(self, doc, buffers):
        self.doc = doc
        self.buffers = buffers
        self._accessor_cache = {}

    def get(self, key):
        return self.doc.get(key, [])


def _decode_data_uri(uri):
    # data:[<mediatype>][;base64],<data>
    header, _, payload = uri.partition(",")
    if header.endswith(";base64"):
        return base64.b64decode(payload)
    return urllib.parse.unquote_to_bytes(payload)


def _parse_glb(blob):
    magic, version, length = struct.unpack_from("<4sII", blob, 0)
    if magic != GLB_MAGIC or version != 2:
        raise ValueError("not a glTF 2.0 binary file")
    doc, bin_chunk = None, None
    pos = 12
    while pos + 8 <= min(length, len(blob)):
        chunk_len, chunk_type = struct.unpack_from("<II", blob, pos)
        data = blob[pos + 8:pos + 8 + chunk_len]
        if chunk_type == CHUNK_JSON:
            doc = json.loads(data.decode("utf-8"))
        elif chunk_type == CHUNK_BIN and bin_chunk is None:
            bin_chunk = data  # only the first BIN chunk is meaningful
        pos += 8 + chunk_len  # chunks are already 4-byte padded
    if doc is None:
        raise ValueError("GLB without a JSON chunk")
    return doc, bin_chunk


def load(path):
    with open(path, "rb") as f:
        blob = f.read()
    # Decide by content, not extension: a .glb may be mis-named and vice versa.
    if blob[:4] == GLB_MAGIC:
        doc, bin_chunk = _parse_glb(blob)
    else:
        doc, bin_chunk = json.loads(blob.decode("utf-8-sig")), None
    base_dir = os.path.dirname(os.path.abspath(path))
    buffers = []
    for i, buf in enumerate(doc.get("buffers", [])):
        uri = buf.get("uri")
        if uri is None:
            # Only buffer 0 of a GLB may omit the uri: it is the BIN chunk.
            if i != 0 or bin_chunk is None:
                raise ValueError("buffer %d has no uri and no GLB BIN chunk" % i)
            data = bin_chunk
        elif uri.startswith("data:"):
            data = _decode_data_uri(uri)
        else:
            # Relative URIs are percent-encoded (e.g. %20 for a space).
            rel = urllib.parse.unquote(uri)
            with open(os.path.join(base_dir, rel), "rb") as f:
                data = f.read()
        if len(data) < buf["byteLength"]:
            raise ValueError("buffer %d shorter than its byteLength" % i)
        buffers.append(data)
    return Gltf(doc, buffers)


# --------------------------------------------------------------------------
# Accessors
# --------------------------------------------------------------------------

COMPONENT_DTYPE = {
    5120: np.dtype("<i1"), 5121: np.dtype("<u1"),
    5122: np.dtype("<i2"), 5123: np.dtype("<u2"),
    5125: np.dtype("<u4"), 5126: np.dtype("<f4"),
}
TYPE_SHAPE = {  # (columns, rows): a vector is one column
    "SCALAR": (1, 1), "VEC2": (1, 2), "VEC3": (1, 3), "VEC4": (1, 4),
    "MAT2": (2, 2), "MAT3": (3, 3), "MAT4": (4, 4),
}


def _element_layout(comp_dtype, acc_type):
    """Byte offsets of each column in one element and the packed element size.

    Matrix columns start on 4-byte boundaries (spec 3.6.2.4), which matters for
    MAT2/MAT3 of 1- or 2-byte components."""
    cols, rows = TYPE_SHAPE[acc_type]
    col_bytes = rows * comp_dtype.itemsize
    if cols > 1:
        col_stride = (col_bytes + 3) // 4 * 4
    else:
        col_stride = col_bytes
    return [c * col_stride for c in range(cols)], cols * col_stride, rows


def _read_raw(data, offset, count, stride, comp_dtype, acc_type):
    """Read `count` elements (raw component values) into (count, n) array."""
    col_offsets, packed, rows = _element_layout(comp_dtype, acc_type)
    stride = stride or packed
    need = stride * count
    chunk = bytes(data[offset:offset + need])
    # The last element need not be followed by a full stride's padding.
    chunk = chunk + b"\0" * (need - len(chunk))
    dt = np.dtype({
        "names": ["c%d" % i for i in range(len(col_offsets))],
        "formats": [(comp_dtype, (rows,))] * len(col_offsets),
        "offsets": col_offsets,
        "itemsize": stride,
    })
    rec = np.frombuffer(chunk, dtype=dt, count=count)
    cols = [rec["c%d" % i].reshape(count, rows) for i in range(len(col_offsets))]
    return np.concatenate(cols, axis=1)  # column-major component order


def _normalize(raw, comp_type):
    # Spec 3.11 (normalized integers): signed uses max(c / MAX, -1).
    maxval = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0,
              5125: 4294967295.0}[comp_type]
    out = raw.astype(np.float64) / maxval
    if comp_type in (5120, 5122):
        out = np.maximum(out, -1.0)
    return out


def read_accessor(g, index):
    """Accessor contents as (count, ncomp) array, sparse substitution applied.

    Floats and normalized integers come back as float64, other integers as
    int64. Matrices are flattened column-major, as stored."""
    if index in g._accessor_cache:
        return g._accessor_cache[index]
    acc = g.get("accessors")[index]
    ctype = acc["componentType"]
    cdt = COMPONENT_DTYPE[ctype]
    count = acc["count"]
    ncomp = TYPE_SHAPE[acc["type"]][0] * TYPE_SHAPE[acc["type"]][1]

    if "bufferView" in acc:
        view = g.get("bufferViews")[acc["bufferView"]]
        data = g.buffers[view["buffer"]]
        offset = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        raw = _read_raw(data, offset, count, view.get("byteStride", 0),
                        cdt, acc["type"]).copy()
    else:
        # No bufferView: all zeros (typically the base of a sparse accessor).
        raw = np.zeros((count, ncomp), dtype=cdt)

    sparse = acc.get("sparse")
    if sparse:
        n = sparse["count"]
        si, sv = sparse["indices"], sparse["values"]
        iview = g.get("bufferViews")[si["bufferView"]]
        idx = _read_raw(g.buffers[iview["buffer"]],
                        iview.get("byteOffset", 0) + si.get("byteOffset", 0),
                        n, 0, COMPONENT_DTYPE[si["componentType"]],
                        "SCALAR")[:, 0].astype(np.int64)
        vview = g.get("bufferViews")[sv["bufferView"]]
        vals = _read_raw(g.buffers[vview["buffer"]],
                         vview.get("byteOffset", 0) + sv.get("byteOffset", 0),
                         n, 0, cdt, acc["type"])
        raw[idx] = vals

    if ctype == 5126:
        out = raw.astype(np.float64)
    elif acc.get("normalized", False):
        out = _normalize(raw, ctype)
    else:
        out = raw.astype(np.int64)
    g._accessor_cache[index] = out
    return out


# --------------------------------------------------------------------------
# Transforms
# --------------------------------------------------------------------------

def quat_normalize(q):
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q)
    # A zero quaternion has no rotation to recover; treat it as identity.
    return q / n if n > 0 else np.array([0.0, 0.0, 0.0, 1.0])


def quat_to_mat3(q):
    x, y, z, w = quat_normalize(q)  # glTF order is (x, y, z, w)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def trs_matrix(t, r, s):
    """T * R * S as a 4x4 matrix (spec 3.5.3)."""
    m = np.eye(4)
    m[:3, :3] = quat_to_mat3(r) * np.asarray(s, dtype=np.float64)[None, :]
    m[:3, 3] = t
    return m


def col_major(values):
    """glTF stores matrices column-major."""
    return np.asarray(values, dtype=np.float64).reshape(4, 4).T


def node_rest_trs(node):
    return (np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64),
            np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64),
            np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64))


# --------------------------------------------------------------------------
# Animation sampling
# --------------------------------------------------------------------------

def slerp(q0, q1, u):
    """Shortest-path spherical interpolation of unit quaternions."""
    q0 = quat_normalize(q0)
    q1 = quat_normalize(q1)
    d = float(np.dot(q0, q1))
    if d < 0.0:  # q and -q are the same rotation: take the short arc
        q1, d = -q1, -d
    if d > 0.9995:
        # Nearly parallel: sin(theta) ~ 0, lerp is accurate and stable.
        return quat_normalize(q0 + u * (q1 - q0))
    theta = np.arccos(min(d, 1.0))
    s = np.sin(theta)
    return quat_normalize((np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / s)


def sample(times, values, interpolation, path, t):
    """Value of one sampler at time t (spec 3.11 / appendix C).

    times: (K,) key times; values: (K, n) or (3K, n) for CUBICSPLINE, laid out
    as in-tangent a_k, value v_k, out-tangent b_k per key."""
    cubic = interpolation == "CUBICSPLINE"
    keyvals = values[1::3] if cubic else values
    k_count = len(times)
    if t <= times[0] or k_count == 1:
        out = keyvals[0]  # before the range: hold the first value
    elif t >= times[-1]:
        out = keyvals[-1]  # after the range: hold the last value
    else:
        # Largest k with times[k] <= t; side="right" steps past duplicate
        # key times so that times[k+1] > times[k] strictly.
        k = int(np.searchsorted(times, t, side="right")) - 1
        t0, t1 = times[k], times[k + 1]
        dt = t1 - t0
        u = (t - t0) / dt
        if interpolation == "STEP":
            out = keyvals[k]
        elif cubic:
            v0, b0 = values[3 * k + 1], values[3 * k + 2]
            a1, v1 = values[3 * (k + 1)], values[3 * (k + 1) + 1]
            u2, u3 = u * u, u * u * u
            # Hermite basis; tangents are per second, so scale by dt.
            out = ((2 * u3 - 3 * u2 + 1) * v0 + (u3 - 2 * u2 + u) * dt * b0
                   + (-2 * u3 + 3 * u2) * v1 + (u3 - u2) * dt * a1)
        elif path == "rotation":
            out = slerp(keyvals[k], keyvals[k + 1], u)
        else:
            out = (1 - u) * keyvals[k] + u * keyvals[k + 1]
    out = np.asarray(out, dtype=np.float64)
    if path == "rotation":
        out = quat_normalize(out)  # cubic output and stored keys need not be unit
    return out


def _animation(g, time, animation):
    """The animation to apply at `time`, or None for the rest pose."""
    anims = g.get("animations")
    if time is None or not (0 <= animation < len(anims)):
        return None
    return anims[animation]


def _sampler_arrays(g, sampler):
    times = read_accessor(g, sampler["input"])[:, 0].astype(np.float64)
    values = read_accessor(g, sampler["output"]).astype(np.float64)
    return times, values


def animated_trs(g, time, animation):
    """Per-node (t, r, s) after applying the animation at `time`."""
    nodes = g.get("nodes")
    trs = [list(node_rest_trs(n)) for n in nodes]
    anim = _animation(g, time, animation)
    if anim is None:
        return trs
    slot = {"translation": 0, "rotation": 1, "scale": 2}
    for ch in anim.get("channels", []):
        target = ch.get("target", {})
        path = target.get("path")
        # "weights" (morphs) and pointer-extension channels do not move joints.
        if "node" not in target or path not in slot:
            continue
        # A node with a matrix cannot be animated (spec); ignore such a channel.
        if "matrix" in nodes[target["node"]]:
            continue
        s = anim["samplers"][ch["sampler"]]
        times, values = _sampler_arrays(g, s)
        trs[target["node"]][slot[path]] = sample(
            times, values, s.get("interpolation", "LINEAR"), path, float(time))
    return trs


def target_count(g, mesh_index):
    """Number of morph targets of a mesh (every primitive has the same)."""
    prims = g.get("meshes")[mesh_index]["primitives"]
    return max((len(p.get("targets", [])) for p in prims), default=0)


def morph_weights(g, time, animation):
    """Per node, the (n_targets,) morph weights at `time`; None for a node
    without a mesh or whose mesh has no targets."""
    nodes = g.get("nodes")
    meshes = g.get("meshes")
    out = [None] * len(nodes)
    for i, node in enumerate(nodes):
        if "mesh" not in node:
            continue
        n = target_count(g, node["mesh"])
        if n == 0:
            continue
        default = node.get("weights", meshes[node["mesh"]].get("weights"))
        w = np.zeros(n)
        if default is not None:
            m = min(n, len(default))  # a valid file has exactly n
            w[:m] = np.asarray(default[:m], dtype=np.float64)
        out[i] = w
    anim = _animation(g, time, animation)
    if anim is None:
        return out
    for ch in anim.get("channels", []):
        target = ch.get("target", {})
        if target.get("path") != "weights" or "node" not in target:
            continue
        ni = target["node"]
        if out[ni] is None:
            continue  # no targets to weight
        n = len(out[ni])
        s = anim["samplers"][ch["sampler"]]
        times, values = _sampler_arrays(g, s)
        # The output is scalar, n weights per key (3n for CUBICSPLINE):
        # one row per key (per in-tangent / value / out-tangent) of n weights.
        values = values.reshape(-1, n)
        out[ni] = sample(times, values, s.get("interpolation", "LINEAR"),
                         "weights", float(time))
    return out


# --------------------------------------------------------------------------
# Scene graph and skinning
# --------------------------------------------------------------------------

def world_matrices(g, trs):
    """World matrix of every node: product of local matrices from its root.

    For nodes reachable from the scene roots this is exactly the traversal
    from those roots; following parent links also covers joints that are not
    in the active scene."""
    nodes = g.get("nodes")
    parent = [None] * len(nodes)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            parent[c] = i
    local = []
    for i, n in enumerate(nodes):
        if "matrix" in n:
            local.append(col_major(n["matrix"]))
        else:
            local.append(trs_matrix(*trs[i]))
    world = [None] * len(nodes)

    def resolve(i):
        if world[i] is None:
            p = parent[i]
            world[i] = local[i] if p is None else resolve(p) @ local[i]
        return world[i]

    for i in range(len(nodes)):
        resolve(i)
    return world


def _warn(msg):
    print("gltf_reference: warning: " + msg, file=sys.stderr)


def morphed_positions(g, prim, weights=None):
    """POSITION plus the weighted POSITION displacements of the targets, (N, 3).

    weights: (n_targets,) or None (no morphing)."""
    pos = read_accessor(g, prim["attributes"]["POSITION"]).astype(np.float64)
    if weights is None:
        return pos
    pos = pos.copy()
    for w, target in zip(weights, prim.get("targets", [])):
        if w != 0 and "POSITION" in target:
            pos += w * read_accessor(g, target["POSITION"]).astype(np.float64)
    return pos


def skin_primitive(g, prim, joint_mats, morph=None):
    """Skinned world positions of one primitive, (N, 3); morph: the morph
    weights (n_targets,) or None."""
    attrs = prim["attributes"]
    if "POSITION" not in attrs:
        return np.zeros((0, 3))
    pos = morphed_positions(g, prim, morph)
    n = len(pos)
    # Gather every JOINTS_n/WEIGHTS_n set into (N, 4*sets) arrays.
    joints, weights = [], []
    s = 0
    while "JOINTS_%d" % s in attrs and "WEIGHTS_%d" % s in attrs:
        joints.append(read_accessor(g, attrs["JOINTS_%d" % s]).astype(np.int64))
        weights.append(read_accessor(g, attrs["WEIGHTS_%d" % s]).astype(np.float64))
        s += 1
    if not joints:
        joints, weights = [np.zeros((n, 1), np.int64)], [np.zeros((n, 1))]
    J = np.concatenate(joints, axis=1)
    W = np.concatenate(weights, axis=1)

    wsum = W.sum(axis=1)
    zero = wsum <= 0
    if np.any(zero):
        _warn("%d vertices have zero total weight" % int(zero.sum()))
    # Renormalise where the weights do not sum to one (divide is a no-op
    # where they already do); zero-sum rows stay zero.
    W = np.where(zero[:, None], 0.0, W / np.where(zero, 1.0, wsum)[:, None])

    # Zero-weight influences may name any joint index; never index with them.
    J = np.where(W != 0, J, 0)
    if np.any(J >= len(joint_mats)):
        raise ValueError("joint index out of range of the skin")

    ph = np.concatenate([pos, np.ones((n, 1))], axis=1)  # homogeneous
    out = np.zeros((n, 4))
    for c in range(J.shape[1]):
        m = joint_mats[J[:, c]]  # (N, 4, 4)
        out += W[:, c:c + 1] * np.einsum("nij,nj->ni", m, ph)
    return out[:, :3]


def posed_blocks(path_or_gltf, time=None, animation=0):
    """List of (node_index, primitive_index, (N, 3) positions) in output order."""
    g = path_or_gltf if isinstance(path_or_gltf, Gltf) else load(path_or_gltf)
    world = world_matrices(g, animated_trs(g, time, animation))
    morph = morph_weights(g, time, animation)
    blocks = []
    for ni, node in enumerate(g.get("nodes")):
        if "mesh" not in node or "skin" not in node:
            continue
        skin = g.get("skins")[node["skin"]]
        jn = skin["joints"]
        if "inverseBindMatrices" in skin:
            ibm = read_accessor(g, skin["inverseBindMatrices"])
            ibm = np.stack([col_major(m) for m in ibm])
        else:
            ibm = np.stack([np.eye(4)] * len(jn))
        joint_mats = np.stack([world[j] @ ibm[i] for i, j in enumerate(jn)])
        # The skinned node's own world matrix is deliberately not used.
        for pi, prim in enumerate(g.get("meshes")[node["mesh"]]["primitives"]):
            blocks.append((ni, pi, skin_primitive(g, prim, joint_mats, morph[ni])))
    return blocks


def posed_vertices(path_or_gltf, time=None, animation=0):
    """All posed vertices, concatenated in output order, as (N, 3)."""
    blocks = posed_blocks(path_or_gltf, time, animation)
    if not blocks:
        return np.zeros((0, 3))
    return np.concatenate([b[2] for b in blocks], axis=0)


def key_range(path_or_gltf, animation=0):
    """(first, last) key time over all samplers of an animation, or None."""
    g = path_or_gltf if isinstance(path_or_gltf, Gltf) else load(path_or_gltf)
    anims = g.get("animations")
    if not (0 <= animation < len(anims)):
        return None
    lo, hi = np.inf, -np.inf
    for s in anims[animation].get("samplers", []):
        t = read_accessor(g, s["input"])[:, 0]
        lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
    return (lo, hi) if lo <= hi else None


def key_times(path_or_gltf, animation=0):
    """Sorted union of key times over all samplers of an animation."""
    g = path_or_gltf if isinstance(path_or_gltf, Gltf) else load(path_or_gltf)
    anims = g.get("animations")
    if not (0 <= animation < len(anims)):
        return np.zeros(0)
    ts = [read_accessor(g, s["input"])[:, 0] for s in anims[animation]["samplers"]]
    return np.unique(np.concatenate(ts)) if ts else np.zeros(0)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--time", type=float, default=None,
                    help="animation time in seconds (omit for the rest pose)")
    ap.add_argument("--animation", type=int, default=0)
    a = ap.parse_args(argv)
    for ni, pi, v in posed_blocks(a.file, a.time, a.animation):
        print("# node %d primitive %d vertices %d" % (ni, pi, len(v)))
        for x, y, z in v:
            print("v %.9g %.9g %.9g" % (x, y, z))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
