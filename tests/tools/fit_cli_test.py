#!/usr/bin/python3
"""End-to-end checks of `rigsolve fit-weights` and `rigsolve decompose` (issue 6), run as a user would.

    fit_cli_test.py --rigsolve BIN --data SAMPLES_DIR --out OUT_DIR

Frames come from `rigsolve pose CesiumMan.glb --times A:B:STEP -o DIR/f.obj`; the fitted .glb files are
played back with `rigsolve pose OUT.glb --times ...` and compared with the frames. fit-weights also fits
CesiumMan's weights back from its own walk (LBS and DQS) and compares them with the file's; the error map
(COLOR_0) is written only with --error-colors, checked in the .glb's JSON chunk. Bad input (wrong
vertex count, missing frames, a model without skin, too many bones) must exit 1 with one `rigsolve:`
line. Exits 77 (skipped) when CesiumMan is absent. Python 3 standard library only.
"""

import argparse
import glob
import json
import math
import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "io"))
import gltf_reference  # noqa: E402  (the spec-only glTF reader beside the io tests)

FPS = 10.0
FRAMES = 8


def run(binary, *args):
    p = subprocess.run([binary, *args], capture_output=True, text=True, errors="replace", timeout=600)
    return p.returncode, p.stdout, p.stderr


def read_obj(path):
    verts = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append(tuple(float(x) for x in line.split()[1:4]))
    return verts


def rmse(a, b):
    s = sum((x - y) ** 2 for p, q in zip(a, b) for x, y in zip(p, q))
    return math.sqrt(s / max(1, len(a)))


def glb_attributes(path):
    """The attribute names of every mesh primitive of a .glb (io's reader drops COLOR_0)."""
    doc = gltf_reference.load(path).doc
    return {name for m in doc.get("meshes", []) for p in m["primitives"] for name in p["attributes"]}


def diagonal(verts):
    lo = [min(v[i] for v in verts) for i in range(3)]
    hi = [max(v[i] for v in verts) for i in range(3)]
    return math.dist(lo, hi)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rigsolve", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    model = os.path.join(args.data, "CesiumMan", "glTF-Binary", "CesiumMan.glb")
    if not os.path.exists(model):
        print(f"SKIP: {model} is absent")
        return 77
    out = args.out
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    failed = 0

    def check(name, ok, detail=""):
        nonlocal failed
        print(("PASS " if ok else "FAIL ") + name + ("" if ok else f": {detail}"))
        sys.stdout.flush()
        failed += 0 if ok else 1

    times = f"0:{(FRAMES - 1) / FPS}:{1 / FPS}"
    frames_dir = os.path.join(out, "frames")
    os.makedirs(frames_dir)
    rc, _, err = run(args.rigsolve, "pose", model, "--times", times, "-o", os.path.join(frames_dir, "f.obj"))
    frames = sorted(glob.glob(os.path.join(frames_dir, "*.obj")))
    check("pose writes the frames", rc == 0 and len(frames) == FRAMES, err)
    observed = [read_obj(f) for f in frames]
    diag = diagonal(observed[0])

    def playback(glb, name, method="lbs"):
        d = os.path.join(out, name)
        os.makedirs(d, exist_ok=True)
        rc, _, err = run(args.rigsolve, "pose", glb, "--times", times, "--method", method, "-o", os.path.join(d, "p.obj"))
        played = [read_obj(f) for f in sorted(glob.glob(os.path.join(d, "*.obj")))]
        if rc != 0 or len(played) != FRAMES:
            return float("inf"), err
        return max(rmse(a, b) for a, b in zip(played, observed)) / diag, ""

    # fit-weights: the model's own frames are reproduced by the fitted weights, which are the file's.
    fw = os.path.join(out, "fit_weights.glb")
    report = os.path.join(out, "fit_weights.json")
    rc, so, err = run(args.rigsolve, "fit-weights", model, "--frames", os.path.join(frames_dir, "*.obj"),
                      "--fps", str(FPS), "-o", fw, "--report", report)
    check("fit-weights runs", rc == 0 and os.path.exists(fw), err)
    if rc == 0:
        r = json.load(open(report))
        check("fit-weights report", r["rmse_relative"] < 1e-5 and len(r["vertex_rmse"]) == len(observed[0]), str(r.get("rmse_relative")))
        check("fit-weights report: one iteration without smoothing",
              [i["stage"] for i in r["iterations"]] == ["first_pass"] and r["iterations"][-1]["rmse"] == r["rmse"],
              str(r["iterations"]))
        c = r["compare_file_weights"]
        # The frames are the file's weights skinned (float OBJ), so the fit finds them again: a 1e-8-of-the-
        # diagonal fit, weights within 1e-4 (measured 1.4e-5 on 61 frames), the same dominant joint everywhere.
        check("fit-weights matches the file's weights",
              c["rmse_fitted_relative"] < 1e-6 and c["rmse_file_weights_relative"] < 1e-6 and
              c["max_abs_difference"] < 1e-4 and c["mean_abs_difference"] <= c["max_abs_difference"] and
              c["same_dominant_joint_fraction"] == 1.0 and c["rmse_fitted"] == r["rmse"] and
              c["rmse_file_weights"] == r["rmse_before"], json.dumps(c))
        check("fit-weights summary line", "against the file's weights" in so, so)
        check("fit-weights: no COLOR_0 without --error-colors", "COLOR_0" not in glb_attributes(fw), str(glb_attributes(fw)))
        e, err = playback(fw, "fw_play")
        check("fit-weights playback reproduces the frames", e < 1e-5, f"{e} {err}")
        check("fit-weights report names the backend", r["backend"] == "builtin" and "backend builtin" in so, so)
        # --backend ceres: the same weights (both within 1e-4 of the file's, as the builtin ones are) and RMSE.
        fwc = os.path.join(out, "fit_weights_ceres.glb")
        rep_c = os.path.join(out, "fit_weights_ceres.json")
        rc, so, err = run(args.rigsolve, "fit-weights", model, "--frames", os.path.join(frames_dir, "*.obj"),
                          "--fps", str(FPS), "--backend", "ceres", "-o", fwc, "--report", rep_c)
        check("fit-weights --backend ceres runs", rc == 0 and os.path.exists(fwc), err)
        if rc == 0:
            rcj = json.load(open(rep_c))
            cc = rcj["compare_file_weights"]
            check("fit-weights --backend ceres matches the builtin result",
                  rcj["backend"] == "ceres" and "backend ceres" in so and "ceres:" in so and
                  rcj["ceres"]["converged"] > 0 and rcj["ceres"]["failed"] == 0 and
                  cc["max_abs_difference"] < 1e-4 and cc["same_dominant_joint_fraction"] == 1.0 and
                  rcj["rmse_relative"] < 1e-5 and abs(rcj["rmse"] - r["rmse"]) <= 1e-6 * r["diagonal"],
                  json.dumps({"compare": cc, "ceres": rcj.get("ceres"), "rmse": rcj["rmse"], "builtin_rmse": r["rmse"]}))
        rc, _, err = run(args.rigsolve, "fit-weights", model, "--frames", os.path.join(frames_dir, "*.obj"),
                         "--backend", "tiny", "-o", os.path.join(out, "bad.glb"))
        check("fit-weights --backend tiny is refused", rc != 0 and "tiny" in err, err)
    # With smoothing: the RMSE after the first pass, then after each sweep; the error map on request.
    fws = os.path.join(out, "fit_weights_smooth.glb")
    rep_s = os.path.join(out, "fit_weights_smooth.json")
    rc, so, err = run(args.rigsolve, "fit-weights", model, "--frames", os.path.join(frames_dir, "*.obj"),
                      "--fps", str(FPS), "--smooth", "1e-4", "--error-colors", "-o", fws, "--report", rep_s)
    check("fit-weights --smooth runs", rc == 0 and os.path.exists(fws), err)
    if rc == 0:
        r = json.load(open(rep_s))
        its = r["iterations"]
        check("fit-weights --smooth: RMSE per sweep",
              r["sweeps"] >= 1 and len(its) == r["sweeps"] + 1 and its[0]["stage"] == "first_pass" and
              all(i["stage"] == "sweep" for i in its[1:]) and its[-1]["rmse"] == r["rmse"] and
              its[0]["rmse"] < its[-1]["rmse"],  # smoothing trades accuracy on the frames for smooth weights
              json.dumps(its[:3]))
        check("fit-weights --error-colors writes COLOR_0", "COLOR_0" in glb_attributes(fws), str(glb_attributes(fws)))
    # DQS: frames skinned by DQS with the file's weights, fitted back with DQS.
    dqs_dir = os.path.join(out, "frames_dqs")
    os.makedirs(dqs_dir)
    rc, _, err = run(args.rigsolve, "pose", model, "--times", times, "--method", "dqs", "-o", os.path.join(dqs_dir, "f.obj"))
    check("pose --method dqs writes the frames", rc == 0, err)
    fwd = os.path.join(out, "fit_weights_dqs.glb")
    rep_d = os.path.join(out, "fit_weights_dqs.json")
    rc, so, err = run(args.rigsolve, "fit-weights", model, "--frames", os.path.join(dqs_dir, "*.obj"), "--fps", str(FPS),
                      "--method", "dqs", "-o", fwd, "--report", rep_d)
    check("fit-weights --method dqs runs", rc == 0 and os.path.exists(fwd), err)
    if rc == 0:
        c = json.load(open(rep_d))["compare_file_weights"]
        # The file's weights give ~1e-9 of the diagonal; the DQS fit, also started from them, recovers them
        # (61 frames: 1.1e-8 of the diagonal, see docs/fitting.md).
        check("fit-weights --method dqs against the file's weights",
              c["rmse_file_weights_relative"] < 1e-6 and c["rmse_fitted_relative"] < 1e-6 and
              c["same_dominant_joint_fraction"] > 0.99 and 0 <= c["mean_abs_difference"] <= c["max_abs_difference"] <= 1,
              json.dumps(c))
    # decompose, free bones and with a hierarchy.
    for hierarchy in (False, True):
        tag = "hierarchy" if hierarchy else "free"
        glb = os.path.join(out, f"decompose_{tag}.glb")
        rep = os.path.join(out, f"decompose_{tag}.json")
        extra = ["--hierarchy", "--error-colors"] if hierarchy else []
        rc, so, err = run(args.rigsolve, "decompose", "--rest", frames[0], "--frames", os.path.join(frames_dir, "*.obj"),
                          "--bones", "6", "--max-iterations", "8", "--fps", str(FPS), *extra, "-o", glb, "--report", rep)
        check(f"decompose ({tag}) runs", rc == 0 and os.path.exists(glb), err)
        if rc != 0:
            continue
        r = json.load(open(rep))
        check(f"decompose ({tag}) report", r["bones_used"] == 6 and len(r["iterations"]) > 0 and
              (not hierarchy or "max_joint_drift_before" in r), json.dumps({k: r[k] for k in ("bones_used", "rmse_relative")}))
        e, err = playback(glb, f"dec_{tag}_play")
        check(f"decompose ({tag}) playback matches its report", abs(e - r["rmse_relative"]) < 0.2 * r["rmse_relative"] + 1e-6 or e < 0.01,
              f"played {e} report {r['rmse_relative']} {err}")
        check(f"decompose ({tag}) error is small", e < 0.01, str(e))
        check(f"decompose ({tag}): COLOR_0 only with --error-colors", ("COLOR_0" in glb_attributes(glb)) == hierarchy,
              str(glb_attributes(glb)))

    # decompose on Ceres: every weight, transform and pose fit through a ceres::Problem.
    glb = os.path.join(out, "decompose_ceres.glb")
    rep = os.path.join(out, "decompose_ceres.json")
    rc, so, err = run(args.rigsolve, "decompose", "--rest", frames[0], "--frames", os.path.join(frames_dir, "*.obj"),
                      "--bones", "6", "--max-iterations", "8", "--fps", str(FPS), "--backend", "ceres", "-o", glb, "--report", rep)
    check("decompose --backend ceres runs", rc == 0 and os.path.exists(glb), err)
    if rc == 0:
        r = json.load(open(rep))
        e, err = playback(glb, "dec_ceres_play")
        check("decompose --backend ceres: named in the report, error small", r["backend"] == "ceres" and e < 0.01, f"{e} {err}")

    # Bad input: exit 1 and one message line naming the problem.
    def bad(name, needle, *cmd):
        rc, _, err = run(args.rigsolve, *cmd)
        lines = [l for l in err.splitlines() if l.strip()]
        check(name, rc == 1 and lines and lines[-1].startswith("rigsolve:") and needle in err, f"rc={rc} err={err.strip()[:300]}")

    wrong = os.path.join(out, "wrong")
    os.makedirs(wrong)
    with open(os.path.join(wrong, "a.obj"), "w") as f:
        f.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    bad("fit-weights: wrong vertex count", "vertices", "fit-weights", model, "--frames", os.path.join(wrong, "*.obj"), "-o", os.path.join(out, "x.glb"))
    bad("fit-weights: missing frames", "no file matches", "fit-weights", model, "--frames", os.path.join(frames_dir, "nomatch_*.obj"), "-o", os.path.join(out, "x.glb"))
    noskin = os.path.join(out, "noskin.glb")
    run(args.rigsolve, "pose", model, "--time", "0", "-o", noskin)  # a posed, static copy (its skeleton kept)
    bad("fit-weights: model without skinned mesh", "no mesh is bound to skin", "fit-weights", noskin, "--frames", os.path.join(frames_dir, "*.obj"), "-o", os.path.join(out, "x.glb"))
    bad("decompose: wrong vertex count", "vertices", "decompose", "--rest", frames[0], "--frames", os.path.join(wrong, "*.obj"), "--bones", "3", "-o", os.path.join(out, "x.glb"))
    bad("decompose: more bones than vertices", "more than", "decompose", "--rest", os.path.join(wrong, "a.obj"), "--frames", os.path.join(wrong, "*.obj"), "--bones", "5", "-o", os.path.join(out, "x.glb"))
    copy = os.path.join(out, "model_copy.glb")
    shutil.copy(model, copy)
    bad("fit-weights: refuses to overwrite its input", "input", "fit-weights", copy, "--frames", os.path.join(frames_dir, "*.obj"), "-o", copy)
    with open(copy, "rb") as a, open(model, "rb") as b:
        check("fit-weights: the input is untouched", a.read() == b.read())
    os.remove(copy)
    check("no temporaries left", not glob.glob(os.path.join(out, "**", "*.tmp.*"), recursive=True))
    os.remove(noskin) if os.path.exists(noskin) else None
    print(f"{'FAILED' if failed else 'OK'}: {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
