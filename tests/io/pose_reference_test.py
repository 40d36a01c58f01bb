#!/usr/bin/env python3
"""Compare `rigsolve pose` / `rigsolve convert` against gltf_reference.py.

    pose_reference_test.py --rigsolve PATH_TO_BINARY --data DIR --out TMPDIR

CLI contract exercised (per sample file FILE):
  rigsolve pose FILE --time T -o OUT.obj        posed vertices as "v x y z"
  rigsolve pose FILE -o OUT.obj                 rest pose (node TRS as stored)
  rigsolve pose FILE --times A:B:STEP -o D/x.obj  one file per time
        A, A+STEP, ... up to and including B, named D/x_0000.obj, x_0001.obj...
  rigsolve convert FILE OUT.glb                 re-export; animation 0 kept
OBJ vertex order must follow the reference: skinned nodes (mesh + skin) in
node index order, their primitives in order, vertices in accessor order.

Pass criterion: max vertex distance <= 1e-5 * bounding-box diagonal of the
reference posed vertices at that time.

Exit: 0 all passed, 1 any failure (or binary missing), 77 when the samples
are not found (CTest SKIP_RETURN_CODE).
"""

import argparse
import glob
import math
import os
import subprocess
import sys

import numpy as np

# Keep the source tree clean when CTest runs us from it.
sys.dont_write_bytecode = True
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gltf_reference as ref  # noqa: E402

SAMPLES = [
    "SimpleSkin/glTF/SimpleSkin.gltf",
    "RiggedSimple/glTF/RiggedSimple.gltf",
    "RiggedSimple/glTF-Binary/RiggedSimple.glb",
    "RiggedFigure/glTF/RiggedFigure.gltf",
    "RiggedFigure/glTF-Binary/RiggedFigure.glb",
    "CesiumMan/glTF/CesiumMan.gltf",
    "CesiumMan/glTF-Binary/CesiumMan.glb",
]
REL_TOL = 1e-5
RUN_TIMEOUT_S = 300


class Results:
    def __init__(self):
        self.passed = 0
        self.failed = 0

    def record(self, ok, name, detail):
        if ok:
            self.passed += 1
        else:
            self.failed += 1
        print("%s %s: %s" % ("PASS" if ok else "FAIL", name, detail), flush=True)


def read_obj_vertices(path):
    """Positions of the `v` lines of an OBJ; all other lines are ignored."""
    verts = []
    with open(path, "r") as f:
        for line in f:
            tok = line.split()
            if tok and tok[0] == "v":
                verts.append([float(x) for x in tok[1:4]])
    return np.asarray(verts, dtype=np.float64).reshape(-1, 3)


def tolerance(reference):
    if len(reference) == 0:
        return 0.0
    return REL_TOL * float(np.linalg.norm(reference.max(0) - reference.min(0)))


def compare(got, expected, tol_from):
    """(ok, detail) for two vertex arrays; tolerance from `tol_from`."""
    tol = tolerance(tol_from)
    if got.shape != expected.shape:
        return False, "vertex count %d, expected %d" % (len(got), len(expected))
    if len(got) == 0:
        return True, "no vertices"
    dist = np.linalg.norm(got - expected, axis=1)
    worst = int(np.argmax(dist))
    ok = bool(dist[worst] <= tol)
    detail = "max dist %.3g (vertex %d) tol %.3g, %d vertices" % (
        dist[worst], worst, tol, len(got))
    return ok, detail


def fmt_time(t):
    # repr() round-trips the double exactly, so key times hit keys exactly.
    return repr(float(t))


def run(cmd):
    """Run the binary; returns None on success, else a failure description."""
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return "timed out after %ds: %s" % (RUN_TIMEOUT_S, " ".join(cmd))
    except OSError as e:
        return "could not run %s: %s" % (cmd[0], e)
    if p.returncode != 0:
        tail = (p.stderr or p.stdout).decode("utf-8", "replace").strip()[-400:]
        return "exit %d from %s: %s" % (p.returncode, " ".join(cmd), tail)
    return None


def remove(paths):
    # Stale outputs from an earlier run must never be mistaken for new ones.
    for p in paths:
        if os.path.exists(p):
            os.remove(p)


def pose_once(binary, gltf, obj, time=None):
    """rigsolve pose -> (vertices, None) or (None, error)."""
    remove([obj])
    cmd = [binary, "pose", gltf] + ([] if time is None else ["--time", fmt_time(time)])
    err = run(cmd + ["-o", obj])
    if err:
        return None, err
    if not os.path.isfile(obj):
        return None, "no output file %s" % obj
    return read_obj_vertices(obj), None


def sample_times(path):
    """Times inside and outside the key range of animation 0."""
    kt = ref.key_times(path, 0)
    if len(kt) == 0:
        return [0.0]
    first, last = float(kt[0]), float(kt[-1])
    # A time strictly between the first two keys: exercises interpolation.
    nonkey = first + 0.37 * (float(kt[1]) - first) if len(kt) > 1 else first + 0.1
    ts = [-1.0, 0.0, first, 0.5 * (first + last), nonkey, last, last + 1.0]
    return sorted(set(ts))


def times_range(path):
    """A:B:STEP spanning the key range with margins; exact binary fractions
    so that A + i*STEP lands on B exactly and the frame count is unambiguous."""
    kt = ref.key_times(path, 0)
    last = float(kt[-1]) if len(kt) else 1.0
    step = 0.25
    a = -0.5
    b = math.ceil((last + 0.5) / step) * step
    n = int(round((b - a) / step)) + 1
    return a, b, step, [a + i * step for i in range(n)]


def test_sample(binary, data_dir, rel, out_dir, res):
    src = os.path.join(data_dir, rel)
    tag = os.path.basename(rel)
    work = os.path.join(out_dir, tag.replace(".", "_"))
    os.makedirs(work, exist_ok=True)
    obj = os.path.join(work, "x.obj")

    ref_cache = {}

    def reference(path, t):
        key = (path, t)
        if key not in ref_cache:
            ref_cache[key] = ref.posed_vertices(path, t, 0)
        return ref_cache[key]

    times = sample_times(src)

    # 1. pose at single times (and the rest pose) against the reference.
    posed = {}
    for t in [None] + times:
        name = "pose %s %s" % (rel, "rest" if t is None else "t=" + fmt_time(t))
        got, err = pose_once(binary, src, obj, t)
        if err:
            res.record(False, name, err)
            continue
        if t is not None:
            posed[t] = got
        exp = reference(src, t)
        ok, detail = compare(got, exp, exp)
        res.record(ok, name, detail)

    # 2. --times A:B:STEP writes x_%04d.obj, one per time.
    a, b, step, seq = times_range(src)
    spec = "%s:%s:%s" % (fmt_time(a), fmt_time(b), fmt_time(step))
    name = "pose %s --times %s" % (rel, spec)
    remove(glob.glob(os.path.join(work, "x_*.obj")) + [obj])
    err = run([binary, "pose", src, "--times", spec, "-o", obj])
    if err:
        res.record(False, name, err)
    else:
        for i, t in enumerate(seq):
            frame = os.path.join(work, "x_%04d.obj" % i)
            fname = "%s frame %d t=%s" % (name, i, fmt_time(t))
            if not os.path.isfile(frame):
                res.record(False, fname, "missing %s" % frame)
                continue
            exp = reference(src, t)
            ok, detail = compare(read_obj_vertices(frame), exp, exp)
            res.record(ok, fname, detail)
        extra = os.path.join(work, "x_%04d.obj" % len(seq))
        res.record(not os.path.exists(extra), name + " frame count",
                   "expected %d files%s" % (len(seq), ", found extra %s" % extra
                                            if os.path.exists(extra) else ""))

    # 3. Round trip through convert: the re-exported GLB must pose the same.
    rt = os.path.join(work, "rt.glb")
    remove([rt])
    name = "convert %s -> rt.glb" % rel
    err = run([binary, "convert", src, rt])
    if err or not os.path.isfile(rt):
        res.record(False, name, err or "no output file %s" % rt)
        return
    res.record(True, name, "%d bytes" % os.path.getsize(rt))
    rt_obj = os.path.join(work, "rt.obj")
    for t in times:
        exp_ref = reference(src, t)
        # 3a. The reference reads the converted file like the original: checks
        # the export independently of rigsolve's own reader.
        name = "convert-ref %s t=%s" % (rel, fmt_time(t))
        try:
            ok, detail = compare(reference(rt, t), exp_ref, exp_ref)
        except Exception as e:  # malformed export: report, keep going
            ok, detail = False, "reference cannot evaluate rt.glb: %r" % (e,)
        res.record(ok, name, detail)
        # 3b. rigsolve poses rt.glb as it posed the original.
        name = "convert-pose %s t=%s" % (rel, fmt_time(t))
        got, err = pose_once(binary, rt, rt_obj, t)
        if err:
            res.record(False, name, err)
        elif t not in posed:
            res.record(False, name, "no pose of the original to compare with")
        else:
            ok, detail = compare(got, posed[t], exp_ref)
            res.record(ok, name, detail)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rigsolve", required=True, help="path to the rigsolve binary")
    ap.add_argument("--data", required=True, help="glTF samples directory")
    ap.add_argument("--out", required=True, help="scratch directory for outputs")
    a = ap.parse_args(argv)

    # A missing binary is a build/config error, never a skip.
    if not (os.path.isfile(a.rigsolve) and os.access(a.rigsolve, os.X_OK)):
        print("ERROR: rigsolve binary not found or not executable: %s" % a.rigsolve)
        return 1
    present = [s for s in SAMPLES if os.path.isfile(os.path.join(a.data, s))]
    if not present:
        print("SKIP: glTF samples not found at %s" % a.data)
        return 77
    for s in SAMPLES:
        if s not in present:
            print("note: sample missing, not tested: %s" % s)
    os.makedirs(a.out, exist_ok=True)

    res = Results()
    for rel in present:
        try:
            test_sample(os.path.abspath(a.rigsolve), a.data, rel, a.out, res)
        except Exception as e:  # a broken sample must not hide the others
            res.record(False, "sample %s" % rel, "unexpected error: %r" % (e,))
    print("%d passed, %d failed" % (res.passed, res.failed))
    return 0 if res.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
