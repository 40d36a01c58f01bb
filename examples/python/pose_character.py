#!/usr/bin/env python3
"""Pose a rigged character with linear blend and dual quaternion skinning, and compare the two.

    python3 examples/python/pose_character.py                       # the generated sample character
    python3 examples/python/pose_character.py CesiumMan.glb --time 1.0 --out posed.glb

Reads a glTF file (or generates rigsolve's sample character: a cylinder on a chain of bones), samples
its first animation at --time seconds (or, without animations, bends every joint by --bend radians
about its local Z), skins its first skinned mesh with LBS and DQS, prints how far apart the two results
are (metres), and writes a .glb holding the rig with the DQS-posed mesh as a static mesh (and, unless
--no-animation, the original animation), which Blender and three.js open.

Run from the build tree with PYTHONPATH=<build>/python, or after installing rigsolve.
"""

import argparse
import pathlib
import sys

import numpy as np

import rigsolve


def load(path):
    if path is None:
        print("no input: using rigsolve.sample_character() (4 bones, 3 m tall)")
        return rigsolve.sample_character(num_bones=4, segments=24)
    doc = rigsolve.read_gltf(path)
    for d in doc.diagnostics:
        print(f"warning: {d.code}: {d.message}")
    return doc


def quat_mul(a, b):
    """Hamilton product a * b of x, y, z, w quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]


def pose_at(doc, skeleton, time, bend):
    if doc.animations:
        anim = doc.animations[0]
        t = min(max(time, anim.start_time), anim.end_time)
        print(f"animation '{anim.name}' ({anim.start_time:.3g}..{anim.end_time:.3g} s) at t = {t:.3g} s")
        return anim.sample(skeleton, t)
    print(f"no animation: bending every joint by {bend} rad about its local Z")
    pose = skeleton.rest_pose()
    bend_q = rigsolve.axis_angle_to_quaternion(np.array([0.0, 0.0, bend]))  # x, y, z, w
    for j in range(skeleton.num_joints):
        pose.rotations[j] = quat_mul(pose.rotations[j], bend_q)  # rest rotation, then the bend
    return pose


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("input", nargs="?", type=pathlib.Path, help=".gltf or .glb (default: generated character)")
    parser.add_argument("--time", type=float, default=0.5, help="animation time, seconds (default 0.5)")
    parser.add_argument("--bend", type=float, default=0.6, help="radians per joint without an animation")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("posed.glb"), help="output .glb")
    parser.add_argument("--no-animation", action="store_true", help="do not copy the animation to the output")
    args = parser.parse_args(argv)

    doc = load(args.input)
    skinned = [m for m in doc.meshes if m.skin >= 0]
    if not skinned:
        print("error: no skinned mesh in the input", file=sys.stderr)
        return 1
    mesh = skinned[0]
    skeleton = doc.skins[mesh.skin].skeleton
    prim = mesh.primitives[0]
    print(f"skin '{doc.skins[mesh.skin].name}': {skeleton.num_joints} joints; mesh '{mesh.name}': "
          f"{prim.num_vertices} vertices, k = {prim.joint_weights.shape[1]}")

    pose = pose_at(doc, skeleton, args.time, args.bend)
    skinning = rigsolve.skinning_matrices(skeleton, pose)  # (J, 4, 4): model @ inverse bind
    weights = prim.joint_weights
    sums = weights.sum(axis=1, keepdims=True)
    if np.any(np.abs(sums - 1) > 1e-3):
        print(f"note: {int(np.sum(np.abs(sums - 1) > 1e-3))} vertices' weights do not sum to one: renormalised")
        weights = np.where(sums > 0, weights / np.where(sums > 0, sums, 1), weights).astype(np.float32)

    normals = prim.normals
    if normals is not None:
        lbs, lbs_n = rigsolve.skin_lbs(skinning, prim.positions, prim.joint_indices, weights, normals=normals)
        dqs, dqs_n = rigsolve.skin_dqs(skinning, prim.positions, prim.joint_indices, weights, normals=normals)
    else:
        lbs = rigsolve.skin_lbs(skinning, prim.positions, prim.joint_indices, weights)
        dqs = rigsolve.skin_dqs(skinning, prim.positions, prim.joint_indices, weights)
        dqs_n = None

    d = np.linalg.norm(dqs - lbs, axis=1)
    size = np.linalg.norm(prim.positions.max(axis=0) - prim.positions.min(axis=0))
    worst = int(np.argmax(d))
    print(f"LBS vs DQS: max {d.max():.4g} m (vertex {worst}), mean {d.mean():.4g} m, "
          f"{100 * d.max() / size:.2f}% of the {size:.3g} m bounding box diagonal")
    if normals is not None:
        angle = np.degrees(np.arccos(np.clip(np.sum(lbs_n * dqs_n, axis=1), -1, 1)))
        print(f"normals: max {angle.max():.3g} deg apart")

    # The output: the rig as read, plus the DQS-posed mesh as a static mesh beside the skinned one.
    posed = rigsolve.MeshPrimitive(dqs, normals=dqs_n, faces=prim.faces)
    out_doc = rigsolve.GltfDocument(
        skins=doc.skins,
        meshes=[rigsolve.Mesh(mesh.name, mesh.skin, mesh.primitives), rigsolve.Mesh(mesh.name + "_dqs_posed", -1, [posed])],
        animations=[] if args.no_animation else doc.animations,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    rigsolve.write_glb(args.out, out_doc)
    print(f"wrote {args.out}")

    if d.max() == 0 and any(not np.allclose(m, np.eye(4)) for m in skinning):
        print("error: LBS and DQS agree exactly on a posed character", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
