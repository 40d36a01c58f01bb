#!/usr/bin/python3
"""End-to-end checks of `rigsolve ik`, with the answers checked by an independent forward kinematics.

    ik_cli_test.py --rigsolve BIN --data SAMPLES_DIR --rig RIG.json --out OUT_DIR

S.csv holds every joint's local rotation and translation so that its answers can be checked without
trusting the solver's own error figures: this script reads the node hierarchy and scales from the
.glb, composes the written local transforms itself, and compares the effector frames with the targets.
Reachable targets are made by the same means: a first run solves arbitrary targets, and the effector
frames of its answers (by this script's FK) become the targets of a second run.

Prints PASS / FAIL / SKIP lines and `N passed, N failed`; exits 0 iff nothing failed, 77 (skipped)
when the CesiumMan sample is absent. Python 3 standard library only.
"""

import argparse
import csv
import json
import math
import os
import struct
import subprocess
import sys


class Checker:
    def __init__(self):
        self.passed = self.failed = 0

    def check(self, name, ok, detail=""):
        if ok:
            self.passed += 1
            print(f"PASS {name}")
        else:
            self.failed += 1
            print(f"FAIL {name}" + (f": {detail}" if detail else ""))
        sys.stdout.flush()
        return ok


def run(args):
    p = subprocess.run(args, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


# Quaternions as (x, y, z, w), as glTF and S.csv store them.
def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def qrot(q, v):
    x, y, z, w = qmul(qmul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return (x, y, z)


def qangle(a, b):
    d = qmul((-a[0], -a[1], -a[2], a[3]), b)
    return 2 * math.atan2(math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2), abs(d[3]))


def matrix_to_quat(m):  # column-major 4x4 list (glTF), rotation part assumed orthonormal
    r = [[m[0], m[4], m[8]], [m[1], m[5], m[9]], [m[2], m[6], m[10]]]
    t = r[0][0] + r[1][1] + r[2][2]
    if t > 0:
        s = math.sqrt(t + 1) * 2
        return ((r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, s / 4)
    i = max(range(3), key=lambda k: r[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1 + r[i][i] - r[j][j] - r[k][k]) * 2
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = s / 4
    q[j] = (r[j][i] + r[i][j]) / s
    q[k] = (r[k][i] + r[i][k]) / s
    q[3] = (r[k][j] - r[j][k]) / s
    return tuple(q)


def read_glb_nodes(path):
    with open(path, "rb") as f:
        data = f.read()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    nodes = doc["nodes"]
    parent = {}
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            parent[c] = i
    out = {}
    for i, n in enumerate(nodes):
        scale = n.get("scale", [1, 1, 1])
        out[n.get("name", f"node{i}")] = {"parent": nodes[parent[i]].get("name") if i in parent else None, "scale": scale,
                                          "matrix": n.get("matrix")}
    return out


def fk(joint_names, locals_, nodes):
    """World (rotation, translation, scale-per-axis of the frame) per joint: p' = t + R (s * p)."""
    world = {}
    for name in joint_names:  # skeleton order: parents first
        q, t = locals_[name]
        s = nodes[name]["scale"] if nodes[name]["matrix"] is None else [1, 1, 1]
        p = nodes[name]["parent"]
        if p is None or p not in world:
            world[name] = (q, t, s)
        else:
            pq, pt, ps = world[p]
            # parent maps x -> pt + pq (ps * x); uniform parent scale keeps this a TRS.
            st = tuple(ps[k] * t[k] for k in range(3))
            rt = qrot(pq, st)
            world[name] = (qmul(pq, q), tuple(pt[k] + rt[k] for k in range(3)), tuple(ps[k] * s[k] for k in range(3)))
    return world


def effector_frame(world, effector):
    q, t, s = world[effector["joint"]]
    off = effector.get("offset", [0, 0, 0])
    r = qrot(q, tuple(s[k] * off[k] for k in range(3)))
    return tuple(t[k] + r[k] for k in range(3)), q


def read_solutions(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return header, body


def solution_locals(header, row):
    out = {}
    names = []
    for c in range(6, len(header), 7):
        name = header[c][:-3]
        vals = [float(v) for v in row[c:c + 7]]
        out[name] = (tuple(vals[0:4]), tuple(vals[4:7]))
        names.append(name)
    return names, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rigsolve", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--rig", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    glb = os.path.join(a.data, "CesiumMan", "glTF-Binary", "CesiumMan.glb")
    if not os.path.exists(glb):
        print(f"SKIP CesiumMan sample not found at {glb}")
        return 77
    os.makedirs(a.out, exist_ok=True)
    ck = Checker()
    nodes = read_glb_nodes(glb)
    with open(a.rig) as f:
        rig = json.load(f)
    effectors = {e["name"]: e for e in rig["effectors"]}

    # Run 1: arbitrary targets around the body (some unreachable), from rest.
    p1 = os.path.join(a.out, "p1.csv")
    s1 = os.path.join(a.out, "s1.csv")
    with open(p1, "w") as f:
        f.write("id,effector,px,py,pz,qx,qy,qz,qw,weight\n")
        spots = [(-0.45, 0.95, 0.25), (-0.3, 1.3, 0.1), (-0.5, 0.7, -0.1), (-0.2, 1.0, 0.35), (-3.0, 1.0, 0.0)]
        for i, (x, y, z) in enumerate(spots):
            f.write(f"p{i},hand_r,{x},{y},{z},,,,,\n")
            f.write(f"p{i},hand_l,{-x},{y},{z},,,,,0.5\n")
            f.write(f"p{i},foot_r,-0.08,0.08,0.0,,,,,\n")
            f.write(f"p{i},foot_l,0.08,0.08,0.0,,,,,\n")
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", s1, "--restarts", "4"])
    ck.check("ik run 1 exits 0", rc == 0, err)
    ck.check("ik prints a summary naming the solver and backend that ran", "5 problems (solver lm, backend builtin): " in out, out)
    header, rows = read_solutions(s1)
    joint_names = [header[c][:-3] for c in range(6, len(header), 7)]
    ck.check("S.csv header", header[:6] == ["id", "status", "iterations", "time_us", "max_position_error", "max_orientation_error"]
             and len(header) == 6 + 7 * len(joint_names) and all(n in nodes for n in joint_names), str(header[:8]))
    ck.check("one row per problem, in order", [r[0] for r in rows] == [f"p{i}" for i in range(5)], str([r[0] for r in rows]))
    statuses = {r[0]: r[1] for r in rows}
    ck.check("a far target is unreachable_best_effort", statuses["p4"] == "unreachable_best_effort", str(statuses))

    # Independent FK of run 1's answers: the reported errors match.
    worst = 0.0
    for r in rows:
        names, loc = solution_locals(header, r)
        world = fk(names, loc, nodes)
        spot = spots[int(r[0][1:])]
        targets = {"hand_r": spot, "hand_l": (-spot[0], spot[1], spot[2]), "foot_r": (-0.08, 0.08, 0.0), "foot_l": (0.08, 0.08, 0.0)}
        errors = []
        for e, t in targets.items():
            p, _ = effector_frame(world, effectors[e])
            errors.append(math.dist(p, t))
        worst = max(worst, abs(max(errors) - float(r[4])))
    ck.check("reported max_position_error matches independent FK", worst < 1e-6, f"worst difference {worst:g}")

    # Run 2: the effector frames of run 1's answers as targets (reachable), hands as pose targets.
    p2 = os.path.join(a.out, "p2.csv")
    s2 = os.path.join(a.out, "s2.csv")
    goals = {}
    with open(p2, "w") as f:
        f.write("id,effector,px,py,pz,qx,qy,qz,qw,weight\n")
        for r in rows[:4]:
            names, loc = solution_locals(header, r)
            world = fk(names, loc, nodes)
            goals[r[0]] = {}
            for e in ["hand_r", "hand_l", "foot_r", "foot_l"]:
                p, q = effector_frame(world, effectors[e])
                goals[r[0]][e] = (p, q if e.startswith("hand") else None)
                qs = ",".join(f"{v:.17g}" for v in q) if e.startswith("hand") else ",,,"
                f.write(f"{r[0]},{e},{p[0]:.17g},{p[1]:.17g},{p[2]:.17g},{qs},\n")
    iterations = {}
    for start, backend in [("rest", "builtin"), ("mid-range", "builtin"), ("previous", "builtin"), ("rest", "ceres")]:
        rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p2, "-o", s2, "--start", start, "--restarts", "20",
                            "--backend", backend])
        if backend != "builtin":
            start = f"{start}, --backend {backend}"
        ck.check(f"ik run 2 ({start}) exits 0", rc == 0, err)
        ck.check(f"ik run 2 ({start}) names the backend", f"(solver lm, backend {backend}): " in out, out)
        header2, rows2 = read_solutions(s2)
        iterations[start] = [r[2] for r in rows2]
        worst_p = worst_o = 0.0
        for r in rows2:
            names, loc = solution_locals(header2, r)
            world = fk(names, loc, nodes)
            for e, (t, tq) in goals[r[0]].items():
                p, q = effector_frame(world, effectors[e])
                worst_p = max(worst_p, math.dist(p, t))
                if tq is not None:
                    worst_o = max(worst_o, qangle(q, tq))
        ck.check(f"reachable targets met by independent FK ({start})",
                 all(r[1] == "converged" for r in rows2) and worst_p < 1e-5 and worst_o < 1e-4,
                 f"statuses {[r[1] for r in rows2]}, worst {worst_p:g} m {worst_o:g} rad")
    # --backend ceres runs another solver (Ceres' Levenberg-Marquardt, its own step control) on the same
    # problems and iteration budget: the iteration counts differ (tests/ik's SetOptionsSwitchesTheBackendThatRuns
    # checks by allocations that ceres::Solve runs).
    ck.check("--backend ceres runs another solver than --backend builtin (iteration counts differ)",
             iterations["rest"] != iterations["rest, --backend ceres"], str(iterations))

    # Run 3, tracking: the right hand jumps to a far spot and stays there. With --max-joint-step the
    # answers glide (no rotation moves more than the step per parameter: at most 3 steps of angle for a
    # 3-parameter joint), the jump reports budget_exhausted, and the glide ends converged; without it
    # the jump is taken in one problem.
    p3 = os.path.join(a.out, "p3.csv")
    with open(p3, "w") as f:
        f.write("id,effector,px,py,pz,qx,qy,qz,qw,weight\n")
        for i in range(60):
            x, y, z = (-0.3, 1.0, 0.2) if i < 3 else (-0.35, 1.35, -0.05)
            f.write(f"t{i},hand_r,{x},{y},{z},,,,,\n")
            f.write(f"t{i},foot_r,-0.08,0.08,0.0,,,,,\n")
            f.write(f"t{i},foot_l,0.08,0.08,0.0,,,,,\n")
    step = 0.05

    def largest_rotation_change(path):
        header3, rows3 = read_solutions(path)
        worst = 0.0
        for prev, cur in zip(rows3, rows3[1:]):
            _, lp = solution_locals(header3, prev)
            names, lc = solution_locals(header3, cur)
            for n in names:
                worst = max(worst, qangle(lp[n][0], lc[n][0]))
        return rows3, worst

    s3 = os.path.join(a.out, "s3.csv")
    track = ["--start", "previous", "--previous-weight", "1e-4"]
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p3, "-o", s3] + track)
    ck.check("ik tracking run exits 0", rc == 0, err)
    _, free_jump = largest_rotation_change(s3)
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p3, "-o", s3] + track +
                       ["--max-joint-step", str(step), "--null-space-avoidance", "0.1"])
    ck.check("ik tracking run with --max-joint-step exits 0", rc == 0, err)
    rows3, capped_jump = largest_rotation_change(s3)
    statuses3 = [r[1] for r in rows3]
    print(f"INFO tracking: largest joint rotation change {free_jump:.3f} rad without --max-joint-step, "
          f"{capped_jump:.3f} rad with --max-joint-step {step}; {statuses3.count('budget_exhausted')} of "
          f"{len(statuses3)} problems budget_exhausted")
    ck.check("without --max-joint-step the jump is taken at once", free_jump > 3 * step, f"largest change {free_jump:g} rad")
    ck.check("--max-joint-step bounds every joint's change per problem", capped_jump <= 3 * step + 1e-9,
             f"largest change {capped_jump:g} rad, bound {3 * step:g}")
    ck.check("--max-joint-step reports the glide as budget_exhausted, then converges",
             "budget_exhausted" in statuses3 and statuses3[-1] == "converged", str(statuses3))
    for bad_args, message in [(["--max-joint-step", "0.1"], "need --start previous"),
                              (["--start", "previous", "--null-space-avoidance", "0.1"], "needs --previous-weight"),
                              (track + ["--max-joint-step", "0.1", "--backend", "ceres"], "built-in solver only")]:
        rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p3, "-o", os.path.join(a.out, "never.csv")] + bad_args)
        ck.check(f"tracking options misused: {message}", rc == 1 and message in err, err)

    for solver in ["ccd", "fabrik"]:
        rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", os.path.join(a.out, f"s_{solver}.csv"),
                            "--solver", solver, "--budget-us", "20000"])
        ck.check(f"--solver {solver} runs", rc == 0 and f"5 problems (solver {solver}): " in out, err + out)
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", os.path.join(a.out, "s_ccd.csv"),
                        "--solver", "ccd", "--budget-us", "20000", "--backend", "ceres"])
    ck.check("--backend ceres with --solver ccd: a warning, ignored", rc == 0 and "--backend ceres apply to --solver lm only" in err
             and "(solver ccd): " in out, err + out)

    # Old spellings: a usage error (exit 2) whose first line names the new spelling.
    for old, new in [(["--solver", "ceres"], ["it ran rigsolve's built-in solver", "--solver lm --backend builtin (the same)",
                                              "--backend ceres (Ceres)"]),
                     (["--ceres-problem"], ["--ceres-problem is gone", "use --backend ceres"])]:
        rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", os.path.join(a.out, "never.csv")] + old)
        first = (err.strip().splitlines() or [""])[0]
        ck.check(f"{' '.join(old)} is a usage error naming the new spelling", rc == 2 and all(n in first for n in new), err)
    rc, out, err = run([a.rigsolve, "ik", "--help"])
    ck.check("--help lists --solver lm and --backend, not --ceres-problem",
             rc == 0 and "{lm,ccd,fabrik}=lm" in out and "{builtin,ceres}=builtin" in out and "--ceres-problem" not in out, out)

    # Bad input: exit 1, one line naming the file and the problem.
    bad = os.path.join(a.out, "bad.csv")
    cases = [("id,effector,px,py,pz,qx,qy,qz,qw,weight\nx,nose,1,2,3,,,,,\n", "effector 'nose' is not in the rig"),
             ("id,effector,px,py,pz\n", "the header must be exactly"),
             ("id,effector,px,py,pz,qx,qy,qz,qw,weight\nx,hand_r,1,nan,3,,,,,\n", "is not a finite number"),
             ("id,effector,px,py,pz,qx,qy,qz,qw,weight\nx,hand_r,1,2,3,0,0,,1,\n", "give all of qx,qy,qz,qw"),
             ("id,effector,px,py,pz,qx,qy,qz,qw,weight\nx,hand_r,1,2,3,,,,,-1\n", "weight must be >= 0")]
    for text, message in cases:
        with open(bad, "w") as f:
            f.write(text)
        rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", bad, "-o", os.path.join(a.out, "never.csv")])
        lines = err.strip().splitlines()
        ck.check(f"bad problems file: {message}", rc == 1 and len(lines) == 1 and message in lines[0] and bad in lines[0], err)
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", p1])
    ck.check("refuses to overwrite the problems file", rc == 1 and "refusing to overwrite" in err, err)
    rc, out, err = run([a.rigsolve, "ik", glb, "--rig", a.rig, "--problems", p1, "-o", s1, "--start", "sideways"])
    ck.check("bad usage exits 2", rc == 2, err)
    ck.check("no file left for failed runs", not os.path.exists(os.path.join(a.out, "never.csv")))
    os.remove(bad)
    print(f"{ck.passed} passed, {ck.failed} failed")
    return 0 if ck.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
