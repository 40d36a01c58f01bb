#!/usr/bin/env python3
"""Lossless writing (issue 19): every command that writes a .glb from a .glb keeps what it did not compute.

Inputs: the shared glTF samples, and files made here from rigsolve's demo character with every kind of
part rigsolve does not compute: a material with textures (an embedded PNG and, in the .gltf variant, an
external one), two UV sets, vertex colours, tangents, morph targets with default and animated weights, a
rigid mesh under a bone, a second skin, a camera, a light (KHR_lights_punctual), an unknown extension and
extras, two scenes. Each is written by `convert`, `skin-weights`, `fit-pose` and `fit-weights`, and the
output compared part by part with the input after canonical ordering:
  - every JSON part but buffers / bufferViews / accessors is equal, except what the command computed;
  - every accessor the output still refers to where the input did is equal element for element (decoded,
    so that the buffer layout may change), except those of what the command computed;
  - images are the same bytes (URIs become buffer views);
  - the Khronos validator reports 0 errors and no warning code the input did not have.
Skips a sample (with a message) where ../shared/data/gltf is absent; the generated files always run.
"""
import argparse
import copy
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import zlib

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gltf_reference as ref  # noqa: E402

FAILURES = []
PASSED = [0]


def check(name, ok, detail=""):
    print(("ok    " if ok else "FAIL  ") + name + ("" if ok else ": " + str(detail)[:600]))
    if ok:
        PASSED[0] += 1
    else:
        FAILURES.append(name)


def run(argv):
    p = subprocess.run(argv, capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


# ---- a feature-rich file from the demo character ------------------------------------------------------

def png_bytes(rgb):
    """A 2 x 2 RGB PNG (stdlib only)."""
    raw = b"".join(b"\x00" + bytes(rgb) * 2 for _ in range(2))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 2, 2, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


class Builder:
    """Appends typed arrays to a binary blob as buffer views + accessors of a glTF JSON."""

    def __init__(self, doc, blob):
        self.doc, self.blob = doc, bytearray(blob)

    def view(self, data, target=None):
        while len(self.blob) % 4:
            self.blob.append(0)
        v = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target:
            v["target"] = target
        self.blob += data
        self.doc.setdefault("bufferViews", []).append(v)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, type_, target=34962, minmax=False):
        array = np.ascontiguousarray(array, dtype=np.float32)
        a = {"bufferView": self.view(array.tobytes(), target), "componentType": 5126,
             "count": int(array.shape[0]), "type": type_}
        if minmax:
            flat = array.reshape(array.shape[0], -1)
            a["min"] = [float(x) for x in flat.min(axis=0)]
            a["max"] = [float(x) for x in flat.max(axis=0)]
        self.doc["accessors"].append(a)
        return len(self.doc["accessors"]) - 1


def make_feature_file(demo_glb, out_dir, stem, two_skins, external):
    g = ref.load(demo_glb)
    doc = copy.deepcopy(g.doc)
    b = Builder(doc, g.buffers[0])
    skinned_node = next(i for i, n in enumerate(doc["nodes"]) if "skin" in n and "mesh" in n)
    mesh = doc["meshes"][doc["nodes"][skinned_node]["mesh"]]
    prim = mesh["primitives"][0]
    pos = ref.read_accessor(g, prim["attributes"]["POSITION"]).reshape(-1, 3)
    nrm = ref.read_accessor(g, prim["attributes"]["NORMAL"]).reshape(-1, 3)
    nv = pos.shape[0]
    uv0 = np.stack([np.linspace(0, 1, nv), np.linspace(1, 0, nv)], axis=1)
    prim["attributes"]["TEXCOORD_0"] = b.accessor(uv0, "VEC2")
    prim["attributes"]["TEXCOORD_1"] = b.accessor(uv0[:, ::-1], "VEC2")
    prim["attributes"]["COLOR_0"] = b.accessor(np.tile([0.2, 0.5, 0.8, 1.0], (nv, 1)), "VEC4")
    t = np.cross(nrm, [0.0, 0.0, 1.0])
    t[np.linalg.norm(t, axis=1) < 1e-3] = [1.0, 0.0, 0.0]
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    prim["attributes"]["TANGENT"] = b.accessor(np.hstack([t, np.ones((nv, 1))]), "VEC4")
    # Two morph targets (a bulge along the normals, a shift), default weights, an animated weights channel.
    prim["targets"] = [{"POSITION": b.accessor(0.01 * nrm, "VEC3", minmax=True)},
                       {"POSITION": b.accessor(np.tile([0.0, 0.005, 0.0], (nv, 1)), "VEC3", minmax=True)}]
    mesh["weights"] = [0.25, 0.0]
    mesh["extras"] = {"targetNames": ["bulge", "shift"]}
    anim = doc["animations"][0]
    times = b.accessor(np.array([0.0, 0.5, 1.0]), "SCALAR", target=None, minmax=True)
    weights = b.accessor(np.array([0, 0, 1, 0.5, 0, 1], dtype=np.float32), "SCALAR", target=None)
    anim["samplers"].append({"input": times, "output": weights, "interpolation": "LINEAR"})
    anim["channels"].append({"sampler": len(anim["samplers"]) - 1, "target": {"node": skinned_node, "path": "weights"}})
    # Material: base colour from an image, normal map on the second UV set.
    png_a, png_b = png_bytes([200, 40, 40]), png_bytes([128, 128, 255])
    doc["images"] = [{"bufferView": b.view(png_a), "mimeType": "image/png", "name": "albedo"}]
    if external:
        with open(os.path.join(out_dir, stem + "_normal.png"), "wb") as f:
            f.write(png_b)
        doc["images"].append({"uri": stem + "_normal.png", "name": "normal"})
    else:
        doc["images"].append({"bufferView": b.view(png_b), "mimeType": "image/png", "name": "normal"})
    doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33648}]
    doc["textures"] = [{"sampler": 0, "source": 0}, {"sampler": 0, "source": 1}]
    doc["materials"] = [
        {"name": "skin", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.1},
         "normalTexture": {"index": 1, "texCoord": 1}, "doubleSided": True, "extras": {"artist": "a"}},
        {"name": "prop", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.9, 0.1, 1.0]}}]
    prim["material"] = 0
    # A rigid prop under the second joint: a triangle with its own material.
    joint = doc["skins"][0]["joints"][1]
    tri = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], dtype=np.float32)
    tri_positions = b.accessor(tri, "VEC3", minmax=True)
    idx = b.view(np.array([0, 1, 2, 0], dtype=np.uint16).tobytes(), 34963)
    doc["accessors"].append({"bufferView": idx, "componentType": 5123, "count": 3, "type": "SCALAR"})
    doc["meshes"].append({"name": "prop", "primitives": [{"attributes": {"POSITION": tri_positions},
                                                          "indices": len(doc["accessors"]) - 1, "material": 1}]})
    doc["nodes"].append({"name": "prop", "mesh": len(doc["meshes"]) - 1, "translation": [0.0, 0.02, 0.0]})
    doc["nodes"][joint].setdefault("children", []).append(len(doc["nodes"]) - 1)
    # Camera, light, an unknown extension with extras.
    doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01, "aspectRatio": 1.5}}]
    doc["nodes"].append({"name": "camera", "camera": 0, "translation": [0.0, 1.0, 3.0]})
    doc["nodes"].append({"name": "light", "translation": [1.0, 2.0, 1.0],
                         "extensions": {"KHR_lights_punctual": {"light": 0}}})
    doc["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 20.0, "color": [1, 0.9, 0.8]}]},
                         "EXT_rigsolve_unknown": {"anything": [1, 2, {"deep": True}]}}
    doc["extensionsUsed"] = ["KHR_lights_punctual", "EXT_rigsolve_unknown"]
    doc["extras"] = {"project": "rigsolve", "take": 3}
    doc["asset"]["extras"] = {"copyright": "test"}
    scene = doc["scenes"][doc.get("scene", 0)]
    scene["nodes"] += [len(doc["nodes"]) - 2, len(doc["nodes"]) - 1]
    scene["name"] = "main"
    doc["scenes"].append({"name": "camera only", "nodes": [len(doc["nodes"]) - 2]})
    if two_skins:
        # A second skin over the first joints, bound to a second (smaller) mesh: a copy of the triangle.
        skin0 = doc["skins"][0]
        ibm = ref.read_accessor(g, skin0["inverseBindMatrices"]).reshape(-1, 16)[:2]
        doc["skins"].append({"name": "second", "joints": skin0["joints"][:2], "skeleton": skin0["joints"][0],
                             "inverseBindMatrices": b.accessor(ibm, "MAT4", target=None)})
        j0 = b.view(np.tile(np.array([0, 1, 0, 0], dtype=np.uint16), (3, 1)).tobytes(), 34962)
        doc["accessors"].append({"bufferView": j0, "componentType": 5123, "count": 3, "type": "VEC4"})
        joints = len(doc["accessors"]) - 1
        w0 = b.accessor(np.tile([0.5, 0.5, 0, 0], (3, 1)), "VEC4")
        doc["meshes"].append({"name": "second_skinned", "primitives": [{"attributes": {
            "POSITION": b.accessor(tri, "VEC3", minmax=True), "JOINTS_0": joints, "WEIGHTS_0": w0}, "material": 1}]})
        doc["nodes"].append({"name": "second_skinned", "mesh": len(doc["meshes"]) - 1, "skin": 1})
        scene["nodes"].append(len(doc["nodes"]) - 1)
    doc["buffers"] = [{"byteLength": len(b.blob)}]
    if external:
        with open(os.path.join(out_dir, stem + ".bin"), "wb") as f:
            f.write(b.blob)
        doc["buffers"][0]["uri"] = stem + ".bin"
        path = os.path.join(out_dir, stem + ".gltf")
        with open(path, "w") as f:
            json.dump(doc, f, indent=1)
    else:
        path = os.path.join(out_dir, stem + ".glb")
        write_glb(path, doc, bytes(b.blob))
    return path


def write_glb(path, doc, blob):
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    with open(path, "wb") as f:
        f.write(struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js +
                struct.pack("<I4s", len(blob), b"BIN\0") + blob)


# ---- comparison ---------------------------------------------------------------------------------------

def image_bytes(g, i):
    img = g.doc["images"][i]
    if "bufferView" in img:
        v = g.doc["bufferViews"][img["bufferView"]]
        return bytes(g.buffers[v["buffer"]][v.get("byteOffset", 0):v.get("byteOffset", 0) + v["byteLength"]])
    uri = img["uri"]
    if uri.startswith("data:"):
        return ref._decode_data_uri(uri)
    return None  # external: compared by the file the test wrote


def animation_names(doc):
    """Animations by name; unnamed ones as unnamed_N in their order (indices shift when one is added)."""
    names, unnamed = [], 0
    for anim in doc.get("animations", []):
        if "name" in anim:
            names.append(anim["name"])
        else:
            names.append(f"unnamed_{unnamed}")
            unnamed += 1
    return names


def node_matrix(node):
    """A node's local transform as a 4 x 4 matrix (from matrix or TRS), rounded for comparison."""
    if "matrix" in node:
        m = ref.col_major(node["matrix"])
    else:
        m = ref.trs_matrix(*ref.node_rest_trs(node))
    return [round(float(x), 5) for x in np.asarray(m).reshape(-1)]


def accessor_refs(doc):
    """(where, accessor) for every accessor reference, where a JSON-pointer-like path."""
    out = []
    for m, mesh in enumerate(doc.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            for k, a in prim.get("attributes", {}).items():
                out.append((f"meshes/{m}/primitives/{p}/attributes/{k}", a))
            if "indices" in prim:
                out.append((f"meshes/{m}/primitives/{p}/indices", prim["indices"]))
            for t, target in enumerate(prim.get("targets", [])):
                for k, a in target.items():
                    out.append((f"meshes/{m}/primitives/{p}/targets/{t}/{k}", a))
    for s, skin in enumerate(doc.get("skins", [])):
        if "inverseBindMatrices" in skin:
            out.append((f"skins/{s}/inverseBindMatrices", skin["inverseBindMatrices"]))
    for anim, name in zip(doc.get("animations", []), animation_names(doc)):
        for s, sampler in enumerate(anim.get("samplers", [])):
            out.append((f"animations[{name}]/samplers/{s}/input", sampler["input"]))
            out.append((f"animations[{name}]/samplers/{s}/output", sampler["output"]))
    return out


ACCESSOR_KEYS = ("bufferView", "byteOffset", "sparse")  # layout: may change


def canonical(doc, computed):
    """The JSON with every accessor index replaced by the accessor's own description (layout keys dropped),
    buffers, views and image locations dropped, and the computed parts (regexes over paths) removed."""
    doc = copy.deepcopy(doc)
    accessors = doc.get("accessors", [])

    def describe(a):
        return {k: v for k, v in accessors[a].items() if k not in ACCESSOR_KEYS}
    for m, mesh in enumerate(doc.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            attrs = prim.get("attributes", {})
            for k in list(attrs):
                if any(re.fullmatch(c, f"meshes/{m}/primitives/{p}/attributes/{k}") for c in computed):
                    del attrs[k]
                else:
                    attrs[k] = describe(attrs[k])
            if "indices" in prim:
                prim["indices"] = describe(prim["indices"])
            prim["targets"] = [{k: describe(a) for k, a in t.items()} for t in prim.get("targets", [])]
    for skin in doc.get("skins", []):
        if "inverseBindMatrices" in skin:
            skin["inverseBindMatrices"] = describe(skin["inverseBindMatrices"])
    anims = {}
    for anim, name in zip(doc.get("animations", []), animation_names(doc)):
        if any(re.fullmatch(c, f"animations[{name}]") for c in computed):
            continue
        for s in anim.get("samplers", []):
            s["input"], s["output"] = describe(s["input"]), describe(s["output"])
        anims[name] = anim
    doc["animations"] = anims
    for key in ("accessors", "bufferViews", "buffers"):
        doc.pop(key, None)
    for node in doc.get("nodes", []):  # a matrix may become the same transform as TRS (animated nodes)
        node["transform"] = node_matrix(node)
        for k in ("matrix", "translation", "rotation", "scale"):
            node.pop(k, None)
    for img in doc.get("images", []):
        for k in ("uri", "bufferView", "mimeType"):
            img.pop(k, None)
    for c in computed:  # whole JSON parts the command rewrote, e.g. nodes/3/rotation
        m = re.fullmatch(r"nodes/(\d+)/(\w+)", c)
        if m and int(m.group(1)) < len(doc.get("nodes", [])):
            doc["nodes"][int(m.group(1))].pop(m.group(2), None)
    return doc


def first_difference(a, b, path=""):
    if path.endswith("/transform"):  # matrices: to float precision
        return None if np.allclose(a, b, atol=1e-5) else f"{path}: {a} vs {b}"
    if type(a) != type(b) and not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return f"{path}: {type(a).__name__} vs {type(b).__name__}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}/{k}: only in {'output' if k in b else 'input'}"
            d = first_difference(a[k], b[k], f"{path}/{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} vs {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}/{i}")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {str(a)[:80]} vs {str(b)[:80]}"


def compare(name, inp, out, computed=()):
    gi, go = ref.load(inp), ref.load(out)
    d = first_difference(canonical(gi.doc, computed), canonical(go.doc, computed))
    check(f"{name}: every JSON part it did not compute is equal", d is None, d)
    # Accessor data: every reference of the input that is not computed, decoded, equal in the output.
    out_refs = dict(accessor_refs(go.doc))
    bad = []
    for where, a in accessor_refs(gi.doc):
        if any(re.fullmatch(c, where) or re.fullmatch(c, where.rsplit("/samplers", 1)[0]) for c in computed):
            continue
        if where not in out_refs:
            bad.append(f"{where} missing")
            continue
        x, y = ref.read_accessor(gi, a), ref.read_accessor(go, out_refs[where])
        if x.shape != y.shape or not np.array_equal(x, y):
            bad.append(where)
    check(f"{name}: every accessor it did not compute is equal element for element", not bad, bad[:5])
    imgs = [i for i in range(len(gi.doc.get("images", [])))
            if image_bytes(gi, i) is not None and image_bytes(gi, i) != image_bytes(go, i)]
    check(f"{name}: images are the same bytes", not imgs, imgs)
    unreferenced = [i for i in range(len(go.doc.get("images", []))) if "bufferView" not in go.doc["images"][i]]
    check(f"{name}: every image is embedded", not unreferenced, unreferenced)
    return gi, go


def validator_codes(validator, path):
    rc, out, err = run(["node", os.path.join(validator, "validate.mjs"), "--verbose", path])
    codes = {}
    for line in out.splitlines():
        m = re.match(r"\s+(error|warning|info|hint) (\S+) ", line)
        if m:
            codes.setdefault(m.group(1), set()).add(m.group(2))
    return rc, codes, out


def check_validator(name, validator, inp, out, declared=()):
    if not validator:
        return
    _, before, _ = validator_codes(validator, inp)
    rc, after, text = validator_codes(validator, out)
    # An input that already has errors (RiggedFigure's unnormalised weights) keeps them where they pass through.
    new_errors = after.get("error", set()) - before.get("error", set())
    check(f"{name}: the validator reports no error the input did not have", not new_errors, text[-800:])
    new = after.get("warning", set()) - before.get("warning", set()) - set(declared)
    check(f"{name}: no new validator warning (but those of a loss it declared)", not new, new)


# ---- the commands ---------------------------------------------------------------------------------------

def skinned_weight_paths(doc):
    paths = []
    for m, mesh in enumerate(doc.get("meshes", [])):
        for p, prim in enumerate(mesh.get("primitives", [])):
            if any(k.startswith("JOINTS_") for k in prim.get("attributes", {})):
                paths.append(f"meshes/{m}/primitives/{p}/attributes/(JOINTS|WEIGHTS)_\\d+")
    return paths


def one_skin(path):
    return len(ref.load(path).doc.get("skins", [])) == 1


def exercise(rs, validator, inp, out_dir, label, fit=True):
    stem = os.path.join(out_dir, label)
    gi = ref.load(inp).doc
    rc, _, err = run([rs, "convert", inp, stem + "_convert.glb"])
    # The one change convert may make: weights that break glTF's sum-to-one rule are renormalised, and
    # it says so (RiggedFigure has 31 such vertices).
    renormalised = "written renormalised" in err
    losses = [l for l in err.splitlines() if "warning" in l and "written renormalised" not in l]
    check(f"{label}: convert exits 0 and warns of no loss", rc == 0 and not losses, err)
    if rc == 0:
        compare(f"{label}: convert", inp, stem + "_convert.glb", skinned_weight_paths(gi) if renormalised else ())
        check_validator(f"{label}: convert", validator, inp, stem + "_convert.glb")
        # The input's size: the file, its external buffers and images (what the .glb embeds).
        g = ref.load(inp)
        size_in = os.path.getsize(inp)
        if inp.endswith(".gltf"):
            size_in += sum(len(b) for b, d in zip(g.buffers, g.doc.get("buffers", [])) if "uri" in d)
            size_in += sum(len(image_bytes(g, i) or b"") or os.path.getsize(os.path.join(os.path.dirname(inp), img["uri"]))
                           for i, img in enumerate(g.doc.get("images", [])) if "uri" in img)
        size_out = os.path.getsize(stem + "_convert.glb")
        # A .gltf's indented JSON is larger than the .glb's: only an upper bound there.
        near = abs(size_out - size_in) <= 0.05 * size_in if inp.endswith(".glb") else size_out <= 1.05 * size_in
        check(f"{label}: convert's output is within 5 % of the input's size ({size_out} vs {size_in} bytes)",
              near, (size_out, size_in))
    if not gi.get("skins"):
        return
    rc, _, err = run([rs, "skin-weights", inp, "--method", "heat", "-o", stem + "_heat.glb"])
    check(f"{label}: skin-weights exits 0 and warns of no loss", rc == 0 and "warning: " + stem not in err, err)
    if rc == 0:
        compare(f"{label}: skin-weights", inp, stem + "_heat.glb", skinned_weight_paths(gi))
        # New weights of the same layout (unsigned-short joints, float weights) go where the old ones were.
        same_layout = all(gi["accessors"][a]["componentType"] == (5123 if k.startswith("JOINTS") else 5126)
                          for m in gi.get("meshes", []) for p in m["primitives"]
                          for k, a in p.get("attributes", {}).items() if k.startswith(("JOINTS_", "WEIGHTS_")))
        if inp.endswith(".glb") and same_layout:
            size_in, size_out = os.path.getsize(inp), os.path.getsize(stem + "_heat.glb")
            check(f"{label}: skin-weights' output is within 5 % of the input's size ({size_out} vs {size_in} bytes)",
                  abs(size_out - size_in) <= 0.05 * size_in, (size_out, size_in))
        check_validator(f"{label}: skin-weights", validator, inp, stem + "_heat.glb")
    if gi.get("animations"):
        check_posed(rs, validator, inp, stem)
    if not fit or not one_skin(inp) or not gi.get("animations"):
        return
    frames = os.path.join(out_dir, label + "_frames")
    os.makedirs(frames, exist_ok=True)
    rc, _, err = run([rs, "pose", inp, "--times", "0:0.5:0.25", "-o", os.path.join(frames, "f.obj")])
    check(f"{label}: pose writes frames", rc == 0, err)
    if rc != 0:
        return
    rc, out, err = run([rs, "fit-pose", inp, "--frames", os.path.join(frames, "f_*.obj"), "--fps", "4",
                        "-o", stem + "_fitpose.glb", "--report", stem + "_fitpose.json"])
    check(f"{label}: fit-pose exits 0", rc == 0, err)
    if rc == 0:
        repaired = skinned_weight_paths(gi) if "written renormalised" in err else []
        _, go = compare(f"{label}: fit-pose", inp, stem + "_fitpose.glb", [r"animations\[fit-pose\]"] + repaired)
        names = [a.get("name") for a in go.doc.get("animations", [])]
        check(f"{label}: fit-pose's animation comes first, the file's follow", names[:1] == ["fit-pose"] and
              len(names) == len(gi.get("animations", [])) + 1, names)
        report = json.load(open(stem + "_fitpose.json"))
        check(f"{label}: fit-pose's report lists no output loss", report.get("output_losses") == [], report.get("output_losses"))
        check_validator(f"{label}: fit-pose", validator, inp, stem + "_fitpose.glb")
    rc, out, err = run([rs, "fit-weights", inp, "--frames", os.path.join(frames, "f_*.obj"), "--fps", "4",
                        "-o", stem + "_fitweights.glb", "--error-colors"])
    check(f"{label}: fit-weights exits 0", rc == 0, err)
    if rc == 0:
        computed = skinned_weight_paths(gi) + [p.replace("(JOINTS|WEIGHTS)_\\d+", "COLOR_0") for p in skinned_weight_paths(gi)]
        compare(f"{label}: fit-weights", inp, stem + "_fitweights.glb", computed)
        check_validator(f"{label}: fit-weights", validator, inp, stem + "_fitweights.glb")


def check_posed(rs, validator, inp, stem):
    """pose -o X.glb: the file at that time, skinned meshes baked; everything else passes through."""
    rc, _, err = run([rs, "pose", inp, "--time", "0.25", "-o", stem + "_posed.glb"])
    # Tangents are not posed: the baked mesh drops them, says so, and a viewer generates them (the
    # validator's MESH_PRIMITIVE_GENERATED_TANGENT_SPACE warning where a normal map is used).
    declared = ["MESH_PRIMITIVE_GENERATED_TANGENT_SPACE"] if "tangents are not posed" in err else []
    had_tangents = any("TANGENT" in p.get("attributes", {}) for m in ref.load(inp).doc.get("meshes", []) for p in m["primitives"])
    check(f"{os.path.basename(stem)}: pose -o .glb declares the tangents it drops", had_tangents == bool(declared), err)
    rc2, _, err2 = run([rs, "pose", inp, "--time", "0.25", "-o", stem + "_posed.obj"])
    label = os.path.basename(stem)
    check(f"{label}: pose -o .glb and .obj exit 0", rc == 0 and rc2 == 0, err + err2)
    if rc != 0 or rc2 != 0:
        return
    gi, go = ref.load(inp), ref.load(stem + "_posed.glb")
    for key in ("materials", "textures", "samplers", "cameras", "extensions", "extensionsUsed", "extras", "asset"):
        check(f"{label}: pose -o .glb keeps {key}", gi.doc.get(key) == go.doc.get(key), key)
    check(f"{label}: pose -o .glb has no skinned mesh and no animation",
          not any("skin" in n and "mesh" in n for n in go.doc.get("nodes", [])) and not go.doc.get("animations"))
    # The baked vertices are the OBJ's (same order: every skinned primitive in document order).
    obj = [list(map(float, l.split()[1:4])) for l in open(stem + "_posed.obj") if l.startswith("v ")]
    skinned = [i for i, n in enumerate(gi.doc["nodes"]) if "skin" in n and "mesh" in n]
    baked = []
    for i in skinned:
        name = gi.doc["nodes"][i].get("name")
        node = next(n for n in go.doc["nodes"][len(gi.doc["nodes"]):] if n.get("name") == name)
        for p, prim in enumerate(go.doc["meshes"][node["mesh"]]["primitives"]):
            if prim.get("mode", 4) in (4, 5, 6):
                baked.append(ref.read_accessor(go, prim["attributes"]["POSITION"]).reshape(-1, 3))
            src = gi.doc["meshes"][gi.doc["nodes"][i]["mesh"]]["primitives"][p]
            same = all(np.array_equal(ref.read_accessor(gi, src["attributes"][k]), ref.read_accessor(go, a))
                       for k, a in prim["attributes"].items() if k not in ("POSITION", "NORMAL"))
            check(f"{label}: baked primitive {p} keeps its other attributes and material",
                  same and prim.get("material") == src.get("material") and
                  not any(k.startswith(("JOINTS_", "WEIGHTS_")) for k in prim["attributes"]))
    baked = np.vstack(baked) if baked else np.zeros((0, 3))
    check(f"{label}: baked positions are the posed OBJ's",
          baked.shape == (len(obj), 3) and np.allclose(baked, np.array(obj), atol=1e-5 * (1 + np.abs(baked).max())),
          (baked.shape, len(obj)))
    check_validator(f"{label}: pose -o .glb", validator, inp, stem + "_posed.glb", declared)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rigsolve", required=True)
    ap.add_argument("--data", default="")
    ap.add_argument("--out", required=True)
    ap.add_argument("--validator", default="", help="tools/gltf_validator (with node_modules) or empty")
    a = ap.parse_args()
    shutil.rmtree(a.out, ignore_errors=True)
    os.makedirs(a.out)
    validator = a.validator if a.validator and os.path.isdir(os.path.join(a.validator, "node_modules", "gltf-validator")) else ""
    if not validator:
        print("note: the Khronos validator is not installed; validator checks skipped")
    inputs = os.path.join(a.out, "inputs")
    os.makedirs(inputs)
    demo = os.path.join(a.out, "demo")
    rc, _, err = run([a.rigsolve, "demo", "--out-dir", demo])
    check("demo writes the base character", rc == 0, err)
    if rc != 0:
        sys.exit(1)
    base = os.path.join(demo, "character.glb")
    generated = [("features", make_feature_file(base, inputs, "features", two_skins=False, external=False)),
                 ("features_two_skins", make_feature_file(base, inputs, "features_two_skins", two_skins=True, external=False)),
                 ("features_external", make_feature_file(base, inputs, "features_external", two_skins=False, external=True))]
    for label, path in generated:
        _, codes, text = validator_codes(validator, path) if validator else (0, {}, "")
        check(f"{label}: the generated input is valid glTF", not codes.get("error"), text[-800:])
        exercise(a.rigsolve, validator, path, a.out, label)
    samples = []
    if os.path.isdir(a.data):
        for root, _, files in os.walk(a.data):
            samples += [os.path.join(root, f) for f in files if f.endswith((".glb", ".gltf"))]
    if not samples:
        print(f"note: no glTF samples in '{a.data}'; only the generated files were run")
    for path in sorted(samples):
        label = os.path.splitext(os.path.basename(path))[0] + ("_glb" if path.endswith(".glb") else "_gltf")
        exercise(a.rigsolve, validator, path, a.out, label)
    # The generated inputs are not rigsolve's output: keep them out of the folder the validator test reads.
    shutil.rmtree(inputs, ignore_errors=True)
    print(f"{PASSED[0]} passed, {len(FAILURES)} failed")
    sys.exit(1 if FAILURES else 0)


if __name__ == "__main__":
    main()
