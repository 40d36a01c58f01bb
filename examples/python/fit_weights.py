#!/usr/bin/env python3
"""Fit skinning weights to a folder of OBJ frames of a rigged character, plot the RMSE, write the .glb.

    python3 examples/python/fit_weights.py rig.glb frames/ --fps 24 --out fitted.glb --plot rmse.png
    python3 examples/python/fit_weights.py --demo demo/          # generated data, end to end

Reads a glTF rig (a skin with its skeleton and an animation) and a folder of OBJ frames (frame i is the
character at time start + i / fps of the first animation, vertices in the order of `rigsolve pose -o`
frames: every mesh bound to skin 0, in document order), computes each frame's skinning matrices from
the animation, fits the weights with rigsolve.fit_weights (LBS or DQS, --smoothness over the mesh's
edges), prints the error, plots the RMSE per Gauss-Seidel sweep to a PNG (matplotlib, Agg backend), and
writes the rig with the fitted weights as a .glb.

The curve is the input weights' RMSE (report.rmse_before) followed by report.sweep_rmse: the RMSE after
the first (unsmoothed) pass and after each Gauss-Seidel sweep, the last being rmse_after. Without
smoothing there are no sweeps: the plot shows before and after.

--demo DIR writes rigsolve's generated sample character (DIR/rig.glb) and DQS-skinned frames of its
animation (DIR/frames/frame_NNN.obj), then fits them as above (LBS weights, so the error is not zero).

Run from the build tree with PYTHONPATH=<build>/python, or after installing rigsolve.
"""

import argparse
import pathlib
import sys

import numpy as np

import rigsolve


def write_demo(directory, fps):
    """The sample character and its animation skinned with DQS at `fps`, as DIR/rig.glb + OBJ frames."""
    doc = rigsolve.sample_character(num_bones=4, segments=12, rings_per_bone=6, num_frames=12, fps=fps)
    skeleton = doc.skins[0].skeleton
    prim = doc.meshes[0].primitives[0]
    anim = doc.animations[0]
    frames_dir = directory / "frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    rigsolve.write_glb(directory / "rig.glb", doc)
    times = np.arange(anim.start_time, anim.end_time + 0.5 / fps, 1.0 / fps)
    for i, t in enumerate(times):
        skinning = rigsolve.skinning_matrices(skeleton, anim.sample(skeleton, t))
        posed = rigsolve.skin_dqs(skinning, prim.positions, prim.joint_indices, prim.joint_weights)
        rigsolve.write_obj(frames_dir / f"frame_{i:03d}.obj", posed, prim.faces)
    print(f"demo: wrote {directory / 'rig.glb'} and {len(times)} DQS frames in {frames_dir}")
    return directory / "rig.glb", frames_dir


def plot_rmse(path, rmse, xlabel):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(range(len(rmse)), np.asarray(rmse) * 1000, marker="o")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("RMSE (mm)")
    ax.set_title("rigsolve.fit_weights")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rig", nargs="?", type=pathlib.Path, help=".glb / .gltf with a skin and an animation")
    parser.add_argument("frames", nargs="?", type=pathlib.Path, help="folder of OBJ frames (natural order)")
    parser.add_argument("--demo", type=pathlib.Path, metavar="DIR", help="generate the rig and frames in DIR first")
    parser.add_argument("--fps", type=float, default=24.0, help="frames per second of the OBJ frames (default 24)")
    parser.add_argument("--method", choices=["lbs", "dqs"], default="lbs", help="skinning to fit (default lbs)")
    parser.add_argument("--max-influences", type=int, default=4, help="weights per vertex (default 4)")
    parser.add_argument("--smoothness", type=float, default=1e-4, help="Laplacian smoothing weight (default 1e-4)")
    parser.add_argument("--threads", type=int, default=0, help="threads (default 0: every core)")
    parser.add_argument("--out", type=pathlib.Path, help="output .glb (default fitted.glb, or DIR/fitted.glb)")
    parser.add_argument("--plot", type=pathlib.Path, help="RMSE plot .png (default rmse.png, or DIR/rmse.png)")
    args = parser.parse_args(argv)

    if args.demo is not None:
        args.rig, args.frames = write_demo(args.demo, args.fps)
        base = args.demo
    elif args.rig is None or args.frames is None:
        parser.error("give RIG and FRAMES, or --demo DIR")
    else:
        base = pathlib.Path(".")
    out = args.out or base / "fitted.glb"
    plot = args.plot or base / "rmse.png"

    doc = rigsolve.read_gltf(args.rig)
    for d in doc.diagnostics:
        print(f"warning: {d.code}: {d.message}")
    if not doc.skins or not doc.animations:
        print("error: the rig needs a skin and an animation", file=sys.stderr)
        return 1
    skin = doc.skins[0]
    skeleton = skin.skeleton
    character = rigsolve.gather_skinned_meshes(doc, 0)
    rest = character.rest
    files, frames, _ = rigsolve.read_mesh_sequence(str(args.frames / "*.obj"))
    if frames.shape[1] == character.document_vertices and frames.shape[1] != len(rest):
        # `rigsolve pose -o` frames hold every mesh of the document: keep the skinned parts' rows.
        frames = np.concatenate([frames[:, p["document_first_vertex"]:p["document_first_vertex"] + p["num_vertices"]]
                                 for p in character.parts], axis=1)
    if frames.shape[1] != len(rest):
        print(f"error: frames have {frames.shape[1]} vertices, the skinned meshes {len(rest)}", file=sys.stderr)
        return 1

    anim = doc.animations[0]
    times = anim.start_time + np.arange(len(frames)) / args.fps
    skinning = rigsolve.skinning_matrices_per_frame(skeleton, [anim.sample(skeleton, t) for t in times])
    print(f"rig '{args.rig}': {skeleton.num_joints} joints, {len(rest)} vertices; {len(frames)} frames "
          f"({files[0]} ...), animation '{anim.name}' at {args.fps:g} fps")

    # Joints without a slot in the skin cannot be written: exclude them.
    slots = np.asarray(skin.joint_of_slot)
    joint_mask = np.zeros(skeleton.num_joints, bool)
    joint_mask[slots] = True
    options = dict(method=args.method, max_influences=args.max_influences, smoothness=args.smoothness,
                   triangles=character.faces, joint_mask=joint_mask, num_threads=args.threads,
                   initial=(character.joint_indices, character.joint_weights))
    ji, jw, report = rigsolve.fit_weights(rest, skinning, frames, **options)
    print(f"fit_weights ({args.method}, k = {args.max_influences}, smoothness {args.smoothness:g}): "
          f"{report.termination}, {report.sweeps} sweeps, {report.time_seconds:.3g} s")
    print(f"RMSE: input weights {report.rmse_before:.4g} m -> fitted {report.rmse_after:.4g} m "
          f"({100 * report.rmse_after / report.bbox_diagonal:.3g}% of the {report.bbox_diagonal:.3g} m diagonal); "
          f"max error {report.max_error:.4g} m")

    # The RMSE per sweep from the report (see the top of the file).
    sweep_rmse = report.sweep_rmse
    if len(sweep_rmse) != report.sweeps + 1 or sweep_rmse[-1] != report.rmse_after:
        print(f"error: sweep_rmse has {len(sweep_rmse)} entries for {report.sweeps} sweeps", file=sys.stderr)
        return 1
    curve = [report.rmse_before, *sweep_rmse]
    if report.sweeps > 0:
        xlabel = "0: input weights, 1: first pass, 1 + s: after Gauss-Seidel sweep s"
    else:
        xlabel = "0: input weights, 1: fitted"
    plot_rmse(plot, curve, xlabel)
    print(f"RMSE per sweep (m): {' '.join(f'{r:.4g}' for r in curve)}; plot: {plot}")

    # The fitted weights back into the primitives, as skin slots.
    slot_of_joint = np.full(skeleton.num_joints, -1, np.int64)
    slot_of_joint[slots] = np.arange(len(slots))
    slot_ji = np.where(jw > 0, slot_of_joint[ji], 0).astype(np.uint16)
    meshes = doc.meshes
    by_primitive = {(p["mesh"], p["primitive"]): p for p in character.parts}
    new_meshes = []
    for mi, mesh in enumerate(meshes):
        prims = []
        for pi, prim in enumerate(mesh.primitives):
            part = by_primitive.get((mi, pi))
            if part is not None:
                rows = slice(part["first_vertex"], part["first_vertex"] + part["num_vertices"])
                prim = rigsolve.MeshPrimitive(prim.positions, normals=prim.normals, faces=prim.faces,
                                              joint_indices=slot_ji[rows], joint_weights=jw[rows])
            prims.append(prim)
        new_meshes.append(rigsolve.Mesh(mesh.name, mesh.skin, prims))
    out.parent.mkdir(parents=True, exist_ok=True)
    rigsolve.write_glb(out, rigsolve.GltfDocument(skins=doc.skins, meshes=new_meshes, animations=doc.animations))
    print(f"wrote {out}")

    if not np.isfinite(report.rmse_after) or report.rmse_after > report.rmse_before + 1e-12:
        print("error: the fit is worse than the input weights", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
