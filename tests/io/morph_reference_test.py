#!/usr/bin/env python3
"""glTF morph targets with skinning: three.js, gltf_reference.py and `rigsolve pose`, each against another.

    morph_reference_test.py --rigsolve PATH_TO_BINARY --data DIR --out TMPDIR
        [--node NODE] [--validator tools/gltf_validator] [--threejs tools/threejs_reference]

Checks (pass: max vertex distance <= 1e-5 x the bounding-box diagonal of the second vertex set):
  validator  every file morph_samples.py writes has 0 errors in the Khronos validator;
  (a) three-ref     tools/threejs_reference/pose.mjs (three.js) against gltf_reference.py on those files;
  (b) rigsolve      `rigsolve pose FILE --time T -o x.obj` (no --time: the rest pose) against three.js
                    on the same files and times;
  (c) shared        three.js against gltf_reference.py on the shared samples (pose_reference_test.SAMPLES
                    under --data; skipped with a message where absent), so that the two peers are also
                    checked on files not made here.
Times for the generated files: the rest pose; before the first key (-0.5, and half the first key's time
where that is > 0); the first, a middle and the last key; a point inside every interval between keys
(37 % of the way); after the last key (+0.5). A file without animation: the rest pose, 0 and 1 (the
time must change nothing). For the shared samples: the rest pose and pose_reference_test's times.

The vertex order of all three is gltf_reference.py's (skinned nodes in node order, their primitives in
order, vertices in accessor order). A last "worst" line per file and check gives the largest relative
difference seen.

Exit: 0 all passed; 1 any failure, or the rigsolve binary missing; 77 (CTest SKIP_RETURN_CODE) when
Node.js, three or the validator are not installed (`bash scripts/install_deps.sh --tests` installs
them), except under CI (CI=true), where that is a failure too.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys

import numpy as np

# Keep the source tree clean when CTest runs us from it.
sys.dont_write_bytecode = True
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import gltf_reference as ref  # noqa: E402
import morph_samples  # noqa: E402
import pose_reference_test as prt  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(HERE))
INSTALL_HINT = "bash scripts/install_deps.sh --tests"
NODE_TIMEOUT_S = 300


class Worst:
    """Largest relative difference per (check, file), for the summary."""

    def __init__(self):
        self.rows = {}

    def add(self, check, name, got, expected):
        if got is None or expected is None or got.shape != expected.shape or len(got) == 0:
            return
        diag = float(np.linalg.norm(expected.max(0) - expected.min(0)))
        rel = float(np.linalg.norm(got - expected, axis=1).max()) / diag if diag > 0 else 0.0
        key = (check, name)
        self.rows[key] = max(self.rows.get(key, 0.0), rel)

    def report(self):
        for (check, name), rel in self.rows.items():
            print("worst %s %s: %.3g of the bounding-box diagonal" % (check, name, rel))


def missing_tools(node, validator, threejs):
    """What is not installed, as a list of messages."""
    missing = []
    if not node or not (os.path.isfile(node) and os.access(node, os.X_OK)):
        missing.append("Node.js (node) not found")
    if not os.path.isdir(os.path.join(threejs, "node_modules", "three")):
        missing.append("three.js not installed in %s/node_modules" % threejs)
    if not os.path.isdir(os.path.join(validator, "node_modules", "gltf-validator")):
        missing.append("gltf-validator not installed in %s/node_modules" % validator)
    return missing


def three_poses(node, threejs, path, times):
    """three.js poses of `path` at `times` (None: rest) from one pose.mjs run -> ({t: (N, 3)}, None)
    or (None, error)."""
    items = ",".join("rest" if t is None else prt.fmt_time(t) for t in times)
    cmd = [node, os.path.join(threejs, "pose.mjs"), path, "--times", items]
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=NODE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None, "pose.mjs timed out after %ds" % NODE_TIMEOUT_S
    if p.returncode != 0:
        return None, "pose.mjs exit %d: %s" % (p.returncode, p.stderr.decode("utf-8", "replace").strip()[-400:])
    blocks = []
    for line in p.stdout.decode("utf-8").splitlines():
        if line.startswith("# time "):
            blocks.append([])
        elif line.startswith("v ") and blocks:
            blocks[-1].append([float(x) for x in line.split()[1:4]])
    if len(blocks) != len(times):
        return None, "pose.mjs gave %d poses for %d times" % (len(blocks), len(times))
    return {t: np.asarray(b, dtype=np.float64).reshape(-1, 3) for t, b in zip(times, blocks)}, None


def time_label(t):
    return "rest" if t is None else "t=" + prt.fmt_time(t)


def morph_times(path):
    """The rest pose, then times before, on, between and after the keys of animation 0."""
    kt = [float(t) for t in ref.key_times(path, 0)]
    if not kt:
        return [None, 0.0, 1.0]
    first, last = kt[0], kt[-1]
    ts = {-0.5, first, kt[len(kt) // 2], last, last + 0.5}
    if first > 0:
        ts.add(0.5 * first)
    ts.update(a + 0.37 * (b - a) for a, b in zip(kt[:-1], kt[1:]))
    return [None] + sorted(ts)


def validate(node, validator, folder, paths, res):
    """The Khronos validator over `folder`: one PASS / FAIL per file (0 errors)."""
    cmd = [node, os.path.join(validator, "validate.mjs"), folder]
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=NODE_TIMEOUT_S)
        text = p.stdout.decode("utf-8", "replace")
    except subprocess.TimeoutExpired:
        text = ""
    counts = {}
    for line in text.splitlines():
        m = re.match(r"^(.*): (\d+) errors, (\d+) warnings, (\d+) infos$", line)
        if m:
            counts[os.path.abspath(m.group(1))] = (int(m.group(2)), int(m.group(3)))
    for path in paths:
        name = "validator %s" % os.path.basename(path)
        c = counts.get(os.path.abspath(path))
        if c is None:
            res.record(False, name, "no result from the validator: %s" % text.strip()[-400:])
        else:
            res.record(c[0] == 0, name, "%d errors, %d warnings" % c)


def test_generated(rigsolve, node, threejs, path, work, res, worst):
    tag = os.path.basename(path)
    times = morph_times(path)
    three, err = three_poses(node, threejs, path, times)
    obj = os.path.join(work, tag.replace(".", "_") + ".obj")
    for t in times:
        exp = ref.posed_vertices(path, t, 0)
        # (a) three.js against the spec-only evaluator.
        name = "three-ref %s %s" % (tag, time_label(t))
        if err:
            res.record(False, name, err)
        else:
            ok, detail = prt.compare(three[t], exp, exp)
            res.record(ok, name, detail)
            worst.add("three-ref", tag, three[t], exp)
        # (b) rigsolve against three.js (the spec-only evaluator where three.js failed).
        peer = exp if err else three[t]
        name = "rigsolve %s %s" % (tag, time_label(t))
        got, perr = prt.pose_once(rigsolve, path, obj, t)
        if perr:
            res.record(False, name, perr)
            continue
        ok, detail = prt.compare(got, peer, peer)
        res.record(ok, name, detail)
        worst.add("rigsolve", tag, got, peer)


def test_shared(node, threejs, data_dir, res, worst):
    present = [s for s in prt.SAMPLES if os.path.isfile(os.path.join(data_dir, s))]
    if not present:
        print("note: shared glTF samples not found at %s; check (c) not run" % data_dir)
        return
    for s in prt.SAMPLES:
        if s not in present:
            print("note: sample missing, not tested: %s" % s)
    for rel in present:
        src = os.path.join(data_dir, rel)
        times = [None] + prt.sample_times(src)
        three, err = three_poses(node, threejs, src, times)
        for t in times:
            name = "shared %s %s" % (rel, time_label(t))
            if err:
                res.record(False, name, err)
                continue
            exp = ref.posed_vertices(src, t, 0)
            ok, detail = prt.compare(three[t], exp, exp)
            res.record(ok, name, detail)
            worst.add("shared", rel, three[t], exp)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rigsolve", required=True, help="path to the rigsolve binary")
    ap.add_argument("--data", required=True, help="shared glTF samples directory")
    ap.add_argument("--out", required=True, help="scratch directory for outputs")
    ap.add_argument("--node", default="", help="Node.js binary (default: node on PATH)")
    ap.add_argument("--validator", default=os.path.join(ROOT, "tools", "gltf_validator"))
    ap.add_argument("--threejs", default=os.path.join(ROOT, "tools", "threejs_reference"))
    a = ap.parse_args(argv)

    # A missing binary is a build/config error, never a skip.
    if not (os.path.isfile(a.rigsolve) and os.access(a.rigsolve, os.X_OK)):
        print("ERROR: rigsolve binary not found or not executable: %s" % a.rigsolve)
        return 1
    node = a.node if a.node and not a.node.endswith("-NOTFOUND") else shutil.which("node") or ""
    missing = missing_tools(node, a.validator, a.threejs)
    if missing:
        print("%s: %s (install with: %s)" % ("ERROR" if os.environ.get("CI") == "true" else "SKIP",
                                             "; ".join(missing), INSTALL_HINT))
        return 1 if os.environ.get("CI") == "true" else 77

    shutil.rmtree(a.out, ignore_errors=True)
    inputs = os.path.join(a.out, "inputs")
    work = os.path.join(a.out, "posed")
    os.makedirs(work)
    paths = morph_samples.generate(inputs)

    res = prt.Results()
    worst = Worst()
    validate(node, a.validator, inputs, paths, res)
    for path in paths:
        try:
            test_generated(os.path.abspath(a.rigsolve), node, a.threejs, path, work, res, worst)
        except Exception as e:  # a broken file must not hide the others
            res.record(False, "file %s" % os.path.basename(path), "unexpected error: %r" % (e,))
    try:
        test_shared(node, a.threejs, a.data, res, worst)
    except Exception as e:
        res.record(False, "shared samples", "unexpected error: %r" % (e,))
    worst.report()
    print("%d passed, %d failed" % (res.passed, res.failed))
    if res.failed == 0:
        # The inputs are not rigsolve's output: keep them out of the folder the validator test reads.
        shutil.rmtree(inputs, ignore_errors=True)
    return 0 if res.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
