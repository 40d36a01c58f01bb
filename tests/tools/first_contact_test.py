#!/usr/bin/env python3
"""A newcomer's first commands (issue 18), on rigsolve's own demo character (no shared data needed).

    first_contact_test.py --rigsolve BIN --out OUT_DIR

- `rigsolve demo` makes its folder with missing parents (the README's default out/demo in a fresh clone).
- `--frames` takes a list of files (what an unquoted `dir/*.obj` becomes) as well as a quoted pattern, in
  fit-pose, fit-weights and decompose, with the same result byte for byte.
- Every command refuses an output it cannot write (a missing folder, an input file) before any work:
  exit 1, one line naming the path, and none of the work's output on stdout.
- Range errors name the range in words (no 300-digit bound).
Ends with `N passed, N failed`.
"""
import argparse
import glob
import os
import re
import shutil
import subprocess
import sys

PASSED, FAILED = [], []


def check(name, ok, detail=""):
    (PASSED if ok else FAILED).append(name)
    print(("PASS " if ok else "FAIL ") + name + ("" if ok else f": {detail}"[:800]))


def run(*argv):
    p = subprocess.run(list(argv), capture_output=True, text=True, timeout=600)
    return p.returncode, p.stdout, p.stderr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rigsolve", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    rs, out = os.path.abspath(a.rigsolve), os.path.abspath(a.out)
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)

    demo = os.path.join(out, "fresh", "out", "demo")
    rc, so, se = run(rs, "demo", "--out-dir", demo)
    check("demo makes its folder and missing parents", rc == 0 and os.path.isfile(os.path.join(demo, "character.glb")), se)
    model = os.path.join(demo, "character.glb")
    frames = os.path.join(out, "frames")
    os.makedirs(frames)
    rc, _, se = run(rs, "pose", model, "--times", "0:1:0.25", "-o", os.path.join(frames, "f.obj"))
    rc2, _, se2 = run(rs, "pose", model, "-o", os.path.join(out, "rest.obj"))
    check("pose writes frames and the rest mesh", rc == 0 and rc2 == 0, se + se2)
    # A list in another order than natural order: the files are taken in natural order either way.
    files = sorted(glob.glob(os.path.join(frames, "f_*.obj")), reverse=True)
    pattern = os.path.join(frames, "f_*.obj")

    commands = {
        "fit-pose": lambda fr, o: [rs, "fit-pose", model, "--frames", *fr, "--fps", "4", "-o", o],
        "fit-weights": lambda fr, o: [rs, "fit-weights", model, "--frames", *fr, "--fps", "4", "-o", o],
        "decompose": lambda fr, o: [rs, "decompose", "--rest", os.path.join(out, "rest.obj"), "--frames", *fr,
                                    "--bones", "3", "--max-iterations", "3", "-o", o],
    }
    for name, argv in commands.items():
        a_out, b_out = os.path.join(out, name + "_pattern.glb"), os.path.join(out, name + "_list.glb")
        rc_a, so_a, se_a = run(*argv([pattern], a_out))
        rc_b, so_b, se_b = run(*argv(files, b_out))
        check(f"{name}: a quoted pattern works", rc_a == 0, se_a)
        check(f"{name}: a list of files works (an unquoted pattern)", rc_b == 0, se_b)
        if rc_a == 0 and rc_b == 0:
            same = open(a_out, "rb").read() == open(b_out, "rb").read()
            check(f"{name}: list and pattern give the same file byte for byte", same)
        # Outputs checked before any work.
        missing = os.path.join(out, "no", "such", "folder", "o.glb")
        rc, so, se = run(*argv([pattern], missing))
        check(f"{name}: a missing output folder is refused before any work",
              rc == 1 and os.path.join(out, "no", "such", "folder") in se and "frames:" not in so and len(se.splitlines()) == 1,
              f"rc={rc} stdout={so[:200]!r} stderr={se!r}")
        rc, so, se = run(*argv([pattern], a_out) + ["--report", files[0]])
        check(f"{name}: a report over a frame file is refused before the fit",
              rc == 1 and "refusing to overwrite the input" in se and "rmse" not in so, f"rc={rc} stdout={so[:200]!r} stderr={se!r}")
        rc, so, se = run(*argv([pattern], a_out) + ["--report", os.path.join(out, "no", "r.json")])
        check(f"{name}: a report in a missing folder is refused before any work",
              rc == 1 and "does not exist" in se and "frames:" not in so, f"rc={rc} stderr={se!r}")
    folder_glb = os.path.join(out, "folder.glb")
    os.makedirs(folder_glb)
    rc, so, se = run(rs, "fit-pose", model, "--frames", pattern, "-o", model)
    check("fit-pose refuses to write over its model before any work", rc == 1 and "refusing to overwrite" in se and not so, se)
    for argv in ([rs, "convert", model, os.path.join(out, "no", "c.glb")],
                 [rs, "skin-weights", model, "-o", os.path.join(out, "no", "s.glb")],
                 [rs, "pose", model, "--times", "0:1:0.5", "-o", os.path.join(out, "no", "p.obj")],
                 [rs, "ik", model, "--rig", "missing_rig.json", "--problems", "missing.csv", "-o", os.path.join(out, "no", "s.csv")],
                 [rs, "convert", model, folder_glb]):
        rc, so, se = run(*argv)
        check(f"{argv[1]}: an output that cannot be written is refused first, naming it",
              rc == 1 and len(se.splitlines()) == 1 and (os.path.join(out, "no") in se or "is a folder" in se), f"rc={rc} stderr={se!r}")
    # Range errors in words.
    for argv, words in (([rs, "decompose", "--rest", "r.obj", "--frames", "f.obj", "--bones", "0", "-o", "o.glb"], "greater than 0"),
                        ([rs, "fit-pose", model, "--frames", pattern, "--fps", "-1", "-o", "o.glb"], "greater than 0"),
                        ([rs, "fit-pose", model, "--frames", pattern, "--smoothness", "-1", "-o", "o.glb"], "0 or more")):
        rc, so, se = run(*argv)
        long_number = re.search(r"\d{12,}", se)
        check(f"'{' '.join(argv[1:2] + argv[-5:-3])}': a usage error naming the range in words",
              rc == 2 and words in se and not long_number, f"rc={rc} stderr={se!r}")
    print(f"{len(PASSED)} passed, {len(FAILED)} failed")
    return 1 if FAILED else 0


if __name__ == "__main__":
    sys.exit(main())
