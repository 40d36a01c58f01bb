#!/usr/bin/python3
"""End-to-end checks of `rigsolve fit-pose` (docs/fitting.md), run as a user would run it.

    fit_pose_cli_test.py --rigsolve BIN --data SAMPLES_DIR --out OUT_DIR

Frames are made by `rigsolve pose` from CesiumMan's walk; fit-pose must reproduce them when its output
is posed again (to 1e-6 of the bounding-box diagonal with --fit-translations), both from OBJ frames and
from markers, and must reject bad input with exit code 1 and one line naming the problem. Exits 77
(skipped) when CesiumMan is absent. Python 3 standard library only.
"""

import argparse
import glob
import json
import math
import os
import shutil
import subprocess
import sys


def run(args):
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def read_obj(path):
    with open(path) as f:
        return [tuple(float(x) for x in line.split()[1:4]) for line in f if line.startswith("v ")]


def max_distance(a, b):
    return max(math.dist(p, q) for p, q in zip(a, b))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rigsolve", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    model = os.path.join(a.data, "CesiumMan", "glTF-Binary", "CesiumMan.glb")
    if not os.path.exists(model):
        print(f"SKIP: {model} not found (shared sample assets absent)")
        return 77
    shutil.rmtree(a.out, ignore_errors=True)
    os.makedirs(os.path.join(a.out, "frames"))
    os.makedirs(os.path.join(a.out, "back"))
    failed = 0

    def check(name, ok, detail=""):
        nonlocal failed
        print(("PASS " if ok else "FAIL ") + name + ("" if ok else ": " + detail))
        failed += 0 if ok else 1

    rs = a.rigsolve
    rc, out, err = run([rs, "pose", model, "--times", "0:1:0.125", "-o", os.path.join(a.out, "frames", "f.obj")])
    check("pose writes frames", rc == 0, err)
    frames = sorted(glob.glob(os.path.join(a.out, "frames", "*.obj")))
    check("nine frames", len(frames) == 9, str(frames))
    verts = [read_obj(f) for f in frames]
    lo = [min(v[i] for v in verts[0]) for i in range(3)]
    hi = [max(v[i] for v in verts[0]) for i in range(3)]
    diag = math.dist(lo, hi)

    def round_trip(name, fitted, tolerance, rows=None):
        back = os.path.join(a.out, "back", name)
        os.makedirs(back, exist_ok=True)
        rc, _, err = run([rs, "pose", fitted, "--times", "0:1:0.125", "-o", os.path.join(back, "b.obj")])
        got = sorted(glob.glob(os.path.join(back, "*.obj")))
        if rc != 0 or len(got) != len(frames):
            check(name + " poses back", False, err)
            return
        pick = (lambda v: [v[i] for i in rows]) if rows else (lambda v: v)
        worst = max(max_distance(pick(v), pick(read_obj(g))) for v, g in zip(verts, got))
        check(f"{name} reproduces the frames (worst {worst / diag:.2e} of the diagonal)", worst <= tolerance * diag)

    pattern = os.path.join(a.out, "frames", "*.obj")
    for method in ("lbs", "dqs"):
        fitted = os.path.join(a.out, f"fit_{method}.glb")
        report = os.path.join(a.out, f"fit_{method}.json")
        rc, out, err = run([rs, "fit-pose", model, "--frames", pattern, "--fps", "8", "--fit-translations",
                            "--method", method, "-o", fitted, "--report", report])
        check(f"fit-pose {method} exits 0", rc == 0, err)
        check(f"fit-pose {method} prints every frame", out.count("frame ") >= 9, out)
        if method == "lbs":  # the frames were skinned by LBS; DQS cannot reproduce them exactly
            round_trip("fit-pose lbs", fitted, 1e-6)
        with open(report) as f:
            r = json.load(f)
        check(f"{method} report has 9 frames", len(r["frames"]) == 9)
        check(f"{method} report names sources", r["frames"][3]["source"].endswith("f_0003.obj"), str(r["frames"][3]))
        check(f"{method} report statuses", all(fr["status"] in ("converged", "budget_exhausted") for fr in r["frames"]))
        if method == "lbs":
            check("lbs report rmse tiny", max(fr["rmse_relative"] for fr in r["frames"]) < 1e-6, str(r["frames"][0]))

    # The Ceres backend: the same frames back, its termination in the report, any Ceres loss.
    fitted = os.path.join(a.out, "fit_ceres.glb")
    report = os.path.join(a.out, "fit_ceres.json")
    rc, out, err = run([rs, "fit-pose", model, "--frames", pattern, "--fps", "8", "--fit-translations",
                        "--backend", "ceres", "-o", fitted, "--report", report])
    check("fit-pose --backend ceres exits 0", rc == 0, err)
    check("fit-pose --backend ceres says so", "(ceres)" in out and ", ceres " in out, out)
    if rc == 0:
        round_trip("fit-pose --backend ceres", fitted, 1e-6)
        with open(report) as f:
            r = json.load(f)
        check("ceres report names the backend and Ceres' termination",
              r["backend"] == "ceres" and all(fr["ceres_termination"] in ("CONVERGENCE", "USER_SUCCESS") for fr in r["frames"])
              and "Ceres Solver Report" in r["frames"][0]["ceres_report"], str(r["frames"][0]))
    rc, out, err = run([rs, "fit-pose", model, "--frames", pattern, "--fps", "8", "--backend", "ceres",
                        "--robust", "tukey:0.02", "-o", os.path.join(a.out, "tukey.glb")])
    check("fit-pose --backend ceres --robust tukey:0.02", rc == 0, err)

    # Rotations only: the walk's constant translation offsets (a few mm) remain, and are reported.
    rc, out, err = run([rs, "fit-pose", model, "--frames", pattern, "--fps", "8", "-o", os.path.join(a.out, "rot.glb"),
                        "--robust", "huber:0.01", "--window", "3", "--smoothness", "1e-8"])
    check("rotation-only fit with a window and a robust loss", rc == 0, err)

    # Markers: one vertex marker every 25 vertices, observed from the frames, a quarter missing in frame 4.
    # Rotations only; the walk's few-mm translation offsets stay in the error.
    markers = os.path.join(a.out, "markers.csv")
    obs = os.path.join(a.out, "observations.csv")
    ids = list(range(0, len(verts[0]), 25))
    with open(markers, "w") as f:
        f.write("name,attach,target,x,y,z\n")
        for m in ids:
            f.write(f"m{m},vertex,{m},,,\n")
        f.write("hip,joint,Skeleton_torso_joint_1,0,0,0\n")
    with open(obs, "w") as f:
        f.write("frame,name,x,y,z\n")
        for fi, v in enumerate(verts):
            for k, m in enumerate(ids):
                if fi == 4 and k % 4 == 0:
                    continue  # missing
                f.write(f"{fi},m{m},{v[m][0]!r},{v[m][1]!r},{v[m][2]!r}\n")
    fitted = os.path.join(a.out, "fit_markers.glb")
    rc, out, err = run([rs, "fit-pose", model, "--markers", markers, "--frames", obs, "--fps", "8", "-o", fitted])
    check("marker fit exits 0", rc == 0, err)
    if rc == 0:
        # Only the markers are observed; how far the rest of the skin follows depends on the marker set
        # (tests/fitting/pose_fit_test.cc asserts that for a designed one).
        round_trip("marker fit", fitted, 5e-3, rows=ids)

    def fails(name, args, fragment):
        rc, out, err = run([rs, "fit-pose"] + args)
        check(name, rc == 1 and fragment in err and err.count("\n") == 1, f"rc {rc}, stderr {err!r}")

    short = os.path.join(a.out, "short.obj")
    with open(short, "w") as f:
        f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    fails("wrong vertex count", [model, "--frames", short, "-o", os.path.join(a.out, "x.glb")], "3273")
    fails("no frames", [model, "--frames", os.path.join(a.out, "none_*.obj"), "-o", os.path.join(a.out, "x.glb")],
          "no file matches")
    fails("output must be .glb", [model, "--frames", pattern, "-o", os.path.join(a.out, "x.obj")], "must end in .glb")
    fails("bad robust loss", [model, "--frames", pattern, "--robust", "l1", "-o", os.path.join(a.out, "x.glb")],
          "robust loss 'l1'")
    rc, out, err = run([rs, "fit-pose", model, "--frames", pattern, "--backend", "lm", "-o", os.path.join(a.out, "x.glb")])
    check("an unknown backend is a usage error naming both", rc == 2 and "--backend" in err and "builtin" in err
          and "ceres" in err, f"rc {rc}, stderr {err!r}")
    bad_markers = os.path.join(a.out, "bad_markers.csv")
    with open(bad_markers, "w") as f:
        f.write("name,attach,target,x,y,z\nm0,joint,no_such_joint,0,0,0\n")
    fails("unknown marker joint", [model, "--markers", bad_markers, "--frames", obs, "-o", os.path.join(a.out, "x.glb")],
          "no joint named 'no_such_joint'")
    with open(bad_markers, "w") as f:
        f.write("name,attach,target,x,y,z\nm0,vertex,99999,,,\n")
    fails("marker vertex out of range", [model, "--markers", bad_markers, "--frames", obs, "-o", os.path.join(a.out, "x.glb")],
          "vertex 99999 is not in the model")
    with open(bad_markers, "w") as f:
        f.write("\ufeffname,attach,target\nm0,vertex,1\n")
    fails("marker set with another header", [model, "--markers", bad_markers, "--frames", obs, "-o", os.path.join(a.out, "x.glb")],
          "the header must be exactly name,attach,target,x,y,z, got name,attach,target")
    bad_obs = os.path.join(a.out, "bad_obs.csv")
    with open(bad_obs, "w") as f:
        f.write("frame,name,x,y,z\n0,nobody,1,2,3\n")
    fails("observation of an unknown marker", [model, "--markers", markers, "--frames", bad_obs, "-o", os.path.join(a.out, "x.glb")],
          "marker 'nobody' is not in the marker set")
    fails("refuses to overwrite its input", [model, "--frames", pattern, "-o", model], "")
    check("no temporary files left", not glob.glob(os.path.join(a.out, "*.tmp*")))
    print(f"{'FAILED' if failed else 'ok'}: {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
