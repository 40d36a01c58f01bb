#!/usr/bin/python3
"""End-to-end checks of the `rigsolve` command-line tool, run as a user would run it.

    cli_test.py --rigsolve BIN --data SAMPLES_DIR --out OUT_DIR

Contract under test (tools/src/main.cc): exit 0 on success, 1 on bad input with exactly one line on
stderr, `rigsolve: ...`, naming the file and the problem, 2 on bad usage. Outputs are written
atomically (no half-written file or `.tmp.` file is ever left behind) and never over an input.

Prints one line per check (PASS / FAIL / SKIP) and ends with `N passed, N failed`; exits 0 iff
nothing failed. Checks that need the shared sample assets (RiggedFigure, CesiumMan) are skipped with a
message when SAMPLES_DIR lacks them. Every .glb written goes under OUT_DIR, which the CTest run then
validates with the Khronos validator; deliberately broken inputs get non-glTF extensions
(.bad.bin, .bad.json) and are deleted at the end.

Python 3 standard library only.
"""

import argparse
import glob
import json
import math
import os
import random
import re
import shutil
import struct
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "io"))
import gltf_reference  # noqa: E402  (the spec-only glTF reader beside the io tests)

TIMEOUT_S = 300


class Checker:
    def __init__(self):
        self.passed = 0
        self.failed = 0
        self.skipped = 0

    def check(self, name, ok, detail=""):
        if ok:
            self.passed += 1
            print(f"PASS {name}")
        else:
            self.failed += 1
            print(f"FAIL {name}" + (f": {detail}" if detail else ""))
        sys.stdout.flush()
        return ok

    def skip(self, name, reason):
        self.skipped += 1
        print(f"SKIP {name}: {reason}")
        sys.stdout.flush()


class Result:
    def __init__(self, args, rc, out, err):
        self.args, self.rc, self.out, self.err = args, rc, out, err

    def describe(self):
        err = self.err.strip().replace("\n", " | ")
        return f"rc={self.rc} stderr='{err[:300]}' (command: rigsolve {' '.join(self.args)})"


def run(binary, *args):
    try:
        p = subprocess.run([binary, *args], capture_output=True, text=True, errors="replace",
                           timeout=TIMEOUT_S)
        return Result(list(args), p.returncode, p.stdout, p.stderr)
    except subprocess.TimeoutExpired:
        return Result(list(args), "timeout", "", f"timed out after {TIMEOUT_S} s")


def stderr_lines(r):
    return [line for line in r.err.splitlines() if line.strip()]


def tmp_leftovers(folder):
    """Names of `*.tmp.*` files anywhere under `folder` (the atomic writer's temporaries)."""
    found = []
    for root, _dirs, files in os.walk(folder):
        found += [os.path.join(root, f) for f in files if ".tmp." in f]
    return found


def read_bytes(path):
    with open(path, "rb") as f:
        return f.read()


def write_bytes(path, data):
    with open(path, "wb") as f:
        f.write(data)


def glb_header_ok(path):
    """(ok, why): magic 'glTF', version 2, declared length equal to the file size."""
    if not os.path.isfile(path):
        return False, f"{path} does not exist"
    data = read_bytes(path)
    if len(data) < 12:
        return False, f"{path} has only {len(data)} bytes"
    magic, version, length = struct.unpack_from("<4sII", data)
    if magic != b"glTF":
        return False, f"{path}: magic {magic!r}"
    if version != 2:
        return False, f"{path}: version {version}"
    if length != len(data):
        return False, f"{path}: header length {length}, file size {len(data)}"
    return True, ""


def glb_positions(path):
    """World-space POSITION rows of every mesh primitive of a .glb (node transforms ignored: rigsolve
    writes posed meshes as root nodes without transforms), read with the reference loader."""
    g = gltf_reference.load(path)
    rows = []
    for mesh in g.get("meshes"):
        for prim in mesh.get("primitives", []):
            rows.extend(tuple(r) for r in gltf_reference.read_accessor(g, prim["attributes"]["POSITION"]))
    return rows


G9 = re.compile(r"^-?(?:\d+(?:\.\d*)?|\.\d+)(?:e[+-]\d+)?$")


def significant_digits(token):
    mantissa = token.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa)


def parse_obj(path):
    """{'v': [(x, y, z)], 'f': [(a, b, c)], 'v_tokens': [...], 'errors': [...]} for an OBJ file."""
    obj = {"v": [], "f": [], "v_tokens": [], "errors": []}
    with open(path, "r", errors="replace") as f:
        for n, line in enumerate(f, 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            if parts[0] == "v":
                if len(parts) != 4:
                    obj["errors"].append(f"line {n}: 'v' with {len(parts) - 1} values")
                    continue
                try:
                    obj["v"].append(tuple(float(t) for t in parts[1:]))
                except ValueError:
                    obj["errors"].append(f"line {n}: 'v' value is not a number: {line.strip()}")
                    continue
                obj["v_tokens"] += parts[1:]
            elif parts[0] == "f":
                if len(parts) != 4:
                    obj["errors"].append(f"line {n}: 'f' with {len(parts) - 1} corners")
                    continue
                try:
                    obj["f"].append(tuple(int(t.split("/")[0]) for t in parts[1:]))
                except ValueError:
                    obj["errors"].append(f"line {n}: 'f' index is not an integer: {line.strip()}")
            else:
                obj["errors"].append(f"line {n}: unexpected record '{parts[0]}'")
    return obj


def max_relative_difference(va, vb):
    """max |a - b| over all coordinates, relative to the larger mesh's max |coordinate| (>= 1e-30)."""
    scale = max([abs(c) for v in va + vb for c in v] + [1e-30])
    worst = 0.0
    for a, b in zip(va, vb):
        for x, y in zip(a, b):
            worst = max(worst, abs(x - y))
    return worst / scale


def find_sample(data_dir, name):
    """The .glb form of a sample if present, else the .gltf; None when SAMPLES_DIR lacks it."""
    candidates = [os.path.join(data_dir, name, "glTF-Binary", name + ".glb"),
                  os.path.join(data_dir, name, "glTF", name + ".gltf")]
    candidates += sorted(glob.glob(os.path.join(data_dir, "**", name + ".gl*"), recursive=True))
    for c in candidates:
        if os.path.isfile(c):
            return c
    return None


def sample_forms(data_dir, name):
    """Every form (.glb and .gltf) of a sample found in SAMPLES_DIR."""
    forms = []
    for c in [os.path.join(data_dir, name, "glTF-Binary", name + ".glb"),
              os.path.join(data_dir, name, "glTF", name + ".gltf")]:
        if os.path.isfile(c):
            forms.append(c)
    return forms


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rigsolve", required=True, help="the rigsolve binary")
    ap.add_argument("--data", required=True, help="glTF sample assets folder (shared/data/gltf)")
    ap.add_argument("--out", required=True, help="folder for everything this test writes")
    ap.add_argument("--keep", action="store_true", help="keep the deliberately broken inputs")
    args = ap.parse_args()

    B = os.path.abspath(args.rigsolve)
    data = os.path.abspath(args.data)
    out = os.path.abspath(args.out)
    c = Checker()

    if not os.access(B, os.X_OK):
        print(f"FAIL rigsolve binary: {B} is not executable")
        print("0 passed, 1 failed")
        return 1

    # Folders this script owns under OUT_DIR, emptied first so that stale files cannot satisfy or
    # break a check.
    dirs = {k: os.path.join(out, k) for k in ("demo", "bad", "pose", "convert")}
    for d in dirs.values():
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)

    def bad_input(name, r, names, also=None):
        """Exit 1, exactly one stderr line, starting 'rigsolve:', naming one of `names`."""
        lines = stderr_lines(r)
        if r.rc != 1:
            return c.check(name, False, "expected exit 1, got " + r.describe())
        if len(lines) != 1:
            return c.check(name, False, f"expected one line on stderr, got {len(lines)}: " + r.describe())
        if not lines[0].startswith("rigsolve:"):
            return c.check(name, False, "stderr does not start with 'rigsolve:': " + r.describe())
        if not any(n in lines[0] for n in names):
            return c.check(name, False, f"message does not name {' or '.join(repr(n) for n in names)}: "
                           + r.describe())
        if also is not None:
            ok, why = also()
            if not ok:
                return c.check(name, False, why)
        return c.check(name, True)

    def usage_error(name, r):
        if r.rc != 2:
            return c.check(name, False, "expected exit 2, got " + r.describe())
        return c.check(name, len(r.err.strip()) > 0, "no message on stderr: " + r.describe())

    # ---------------------------------------------------------------------------------------------
    # demo: the character every other check uses (it needs no sample assets).
    demo_dir = dirs["demo"]
    r = run(B, "demo", "--out-dir", demo_dir)
    c.check("demo --out-dir exits 0", r.rc == 0, r.describe())
    printed = re.findall(r"(\S+\.glb)\b", r.out)
    c.check("demo prints the paths of two .glb files", len(set(printed)) == 2, f"stdout: {r.out!r}")
    for p in sorted(set(printed)):
        ok, why = glb_header_ok(p)
        c.check(f"demo output {os.path.basename(p)} exists, non-empty, valid GLB header", ok, why)
        c.check(f"demo output {os.path.basename(p)} is inside --out-dir",
                os.path.dirname(os.path.abspath(p)) == demo_dir, p)
    c.check("demo leaves no .tmp. files", not tmp_leftovers(demo_dir), str(tmp_leftovers(demo_dir)))
    demo_summary = re.search(r"(\d+)-joint character with (\d+) vertices", r.out)
    character = os.path.join(demo_dir, "character.glb")
    if not os.path.isfile(character):
        character = next((p for p in printed if os.path.isfile(p) and "posed" not in os.path.basename(p)), None)
    posed = next((p for p in printed if os.path.isfile(p) and p != character), None)
    r = run(B, "demo", "-o", demo_dir)
    c.check("demo again into the existing folder exits 0", r.rc == 0, r.describe())
    c.check("demo again leaves no .tmp. files", not tmp_leftovers(demo_dir), str(tmp_leftovers(demo_dir)))
    missing_parent = os.path.join(out, "bad", "no_such_parent", "demo")
    r = run(B, "demo", "--out-dir", missing_parent)
    # The README's default (out/demo) has no parent in a fresh clone: demo makes its folder with its parents.
    c.check("demo into a folder whose parent is missing makes both and exits 0",
            r.rc == 0 and os.path.isfile(os.path.join(missing_parent, "character.glb")), r.describe())

    if character is None or not os.path.isfile(character):
        c.check("demo character available for the remaining checks", False, "no character .glb; stopping")
        print(f"{c.passed} passed, {c.failed} failed")
        return 1

    # ---------------------------------------------------------------------------------------------
    # Usage errors: exit 2.
    usage_error("no subcommand -> exit 2", run(B))
    usage_error("unknown subcommand -> exit 2", run(B, "frobnicate", character))
    usage_error("pose without -o -> exit 2", run(B, "pose", character, "--time", "0.5"))
    usage_error("pose --time and --times together -> exit 2",
                run(B, "pose", character, "--time", "0.5", "--times", "0:1:0.5",
                    "-o", os.path.join(dirs["pose"], "usage.obj")))
    usage_error("pose --method xyz -> exit 2",
                run(B, "pose", character, "--method", "xyz", "-o", os.path.join(dirs["pose"], "usage.obj")))
    usage_error("info without a file -> exit 2", run(B, "info"))
    usage_error("convert without an output -> exit 2", run(B, "convert", character))
    c.check("usage errors write no output", not os.path.exists(os.path.join(dirs["pose"], "usage.obj")))
    r = run(B, "pose", character, "--method", "lbs", "--time", "0.25", "-o", os.path.join(dirs["pose"], "lbs.obj"))
    c.check("pose --method lbs is accepted (exit 0)", r.rc == 0, r.describe())

    # ---------------------------------------------------------------------------------------------
    # Bad input: exit 1 with one line `rigsolve: ...` naming the file.
    bad = dirs["bad"]
    missing = os.path.join(bad, "does_not_exist.glb")
    bad_input("info on a missing file -> exit 1", run(B, "info", missing), [missing])
    bad_input("pose on a missing file -> exit 1",
              run(B, "pose", missing, "-o", os.path.join(bad, "m.obj")), [missing])

    garbage = os.path.join(bad, "garbage.bad.bin")
    write_bytes(garbage, bytes(random.Random(20240611).randrange(256) for _ in range(4096)))
    bad_input("info on garbage bytes -> exit 1", run(B, "info", garbage), [garbage])
    bad_input("pose on garbage bytes -> exit 1",
              run(B, "pose", garbage, "--time", "0", "-o", os.path.join(bad, "g.obj")), [garbage])
    empty = os.path.join(bad, "empty.bad.bin")
    write_bytes(empty, b"")
    bad_input("info on an empty file -> exit 1", run(B, "info", empty), [empty])
    bad_input("info on a folder -> exit 1", run(B, "info", bad), [bad])

    glb = read_bytes(character)
    truncations = [("half", len(glb) // 2), ("header only", 20), ("one byte short", len(glb) - 1)]
    for label, size in truncations:
        path = os.path.join(bad, f"truncated_{size}.bad.bin")
        write_bytes(path, glb[:size])
        bad_input(f"info on a truncated .glb ({label}, {size} of {len(glb)} bytes) -> exit 1",
                  run(B, "info", path), [path])
    path = os.path.join(bad, "truncated_convert.bad.bin")
    write_bytes(path, glb[: len(glb) // 3])
    convert_out = os.path.join(bad, "from_truncated.glb")
    bad_input("convert of a truncated .glb -> exit 1, no output", run(B, "convert", path, convert_out), [path],
              lambda: (not os.path.exists(convert_out), f"{convert_out} was written"))

    cesium = find_sample(data, "CesiumMan")
    if cesium and cesium.endswith(".glb"):
        sample = read_bytes(cesium)
        path = os.path.join(bad, "CesiumMan_truncated.bad.bin")
        write_bytes(path, sample[: len(sample) * 2 // 3])
        bad_input("info on a truncated CesiumMan.glb -> exit 1", run(B, "info", path), [path])
    else:
        c.skip("info on a truncated CesiumMan.glb", f"CesiumMan.glb not found under {data}")

    not_gltf = os.path.join(bad, "not_gltf.bad.json")
    with open(not_gltf, "w") as f:
        json.dump({"hello": "world", "numbers": [1, 2, 3]}, f)
    bad_input("info on JSON that is not glTF -> exit 1", run(B, "info", not_gltf), [not_gltf])
    bad_input("pose on JSON that is not glTF -> exit 1",
              run(B, "pose", not_gltf, "-o", os.path.join(bad, "j.obj")), [not_gltf])
    array_json = os.path.join(bad, "array.bad.json")
    with open(array_json, "w") as f:
        f.write("[1, 2, 3]\n")
    bad_input("info on a JSON array -> exit 1", run(B, "info", array_json), [array_json])
    broken_json = os.path.join(bad, "broken.bad.json")
    with open(broken_json, "w") as f:
        f.write('{"asset": {"version": "2.0"}, "nodes": [')
    bad_input("info on truncated JSON -> exit 1", run(B, "info", broken_json), [broken_json])
    v1 = os.path.join(bad, "version1.bad.json")
    with open(v1, "w") as f:
        json.dump({"asset": {"version": "1.0"}}, f)
    bad_input("info on asset.version 1.0 -> exit 1", run(B, "info", v1), [v1])
    no_buffer = os.path.join(bad, "missing_buffer.bad.json")
    with open(no_buffer, "w") as f:
        json.dump({"asset": {"version": "2.0"}, "buffers": [{"uri": "no_such_buffer.bin", "byteLength": 12}]}, f)
    bad_input("info on glTF whose external buffer is missing -> exit 1", run(B, "info", no_buffer),
              [no_buffer, "no_such_buffer.bin"])
    os.makedirs(os.path.join(bad, "folder_buffer.bin"), exist_ok=True)
    dir_buffer = os.path.join(bad, "folder_buffer.bad.json")
    with open(dir_buffer, "w") as f:
        json.dump({"asset": {"version": "2.0"}, "buffers": [{"uri": "folder_buffer.bin", "byteLength": 12}]}, f)
    bad_input("info on glTF whose external buffer is a folder -> exit 1", run(B, "info", dir_buffer),
              [dir_buffer, "folder_buffer.bin"])

    obj_out = os.path.join(bad, "never.obj")
    no_output = lambda: (not os.path.exists(obj_out), f"{obj_out} was written")  # noqa: E731
    bad_input("pose --time abc -> exit 1 naming the input",
              run(B, "pose", character, "--time", "abc", "-o", obj_out), [character], no_output)
    bad_input("pose --time nan -> exit 1 naming the input",
              run(B, "pose", character, "--time", "nan", "-o", obj_out), [character], no_output)
    bad_input("pose --times 1:0:0.1 (B before A) -> exit 1 naming the input",
              run(B, "pose", character, "--times", "1:0:0.1", "-o", obj_out), [character], no_output)
    bad_input("pose --times 0:1:0 (zero step) -> exit 1 naming the input",
              run(B, "pose", character, "--times", "0:1:0", "-o", obj_out), [character], no_output)
    bad_input("pose --times 0:1 (no step) -> exit 1 naming the input",
              run(B, "pose", character, "--times", "0:1", "-o", obj_out), [character], no_output)
    bad_input("pose --animation 7 on a 1-animation file -> exit 1",
              run(B, "pose", character, "--animation", "7", "--time", "0", "-o", obj_out), [character], no_output)
    bad_input("pose --animation no_such_name -> exit 1",
              run(B, "pose", character, "--animation", "no_such_name", "-o", obj_out), [character], no_output)
    txt = os.path.join(bad, "pose.txt")
    bad_input("pose -o OUT.txt (unknown extension) -> exit 1", run(B, "pose", character, "-o", txt), [txt],
              lambda: (not os.path.exists(txt), f"{txt} was written"))
    noext = os.path.join(bad, "pose_no_extension")
    bad_input("pose -o OUT (no extension) -> exit 1", run(B, "pose", character, "-o", noext), [noext],
              lambda: (not os.path.exists(noext), f"{noext} was written"))
    conv_obj = os.path.join(bad, "convert.obj")
    bad_input("convert onto .obj (not .glb) -> exit 1", run(B, "convert", character, conv_obj), [conv_obj],
              lambda: (not os.path.exists(conv_obj), f"{conv_obj} was written"))

    # Refusing to overwrite the input.
    self_copy = os.path.join(dirs["convert"], "self.glb")
    shutil.copyfile(character, self_copy)
    before = read_bytes(self_copy)
    unchanged = lambda: (read_bytes(self_copy) == before, "the input file changed")  # noqa: E731
    bad_input("convert onto its own input -> exit 1, input byte-identical",
              run(B, "convert", self_copy, self_copy), [self_copy], unchanged)
    other_spelling = os.path.join(dirs["convert"], ".", "..", "convert", "self.glb")
    bad_input("convert onto its own input spelled differently -> exit 1, input byte-identical",
              run(B, "convert", self_copy, other_spelling), [self_copy, other_spelling], unchanged)
    link = os.path.join(dirs["convert"], "self_link.glb")
    try:
        os.symlink(self_copy, link)
        bad_input("convert onto a symlink to its input -> exit 1, input byte-identical",
                  run(B, "convert", self_copy, link), [self_copy, link], unchanged)
    except OSError as e:
        c.skip("convert onto a symlink to its input", f"cannot create a symlink: {e}")
    bad_input("pose -o onto its own .glb input -> exit 1, input byte-identical",
              run(B, "pose", self_copy, "--time", "0.1", "-o", self_copy), [self_copy], unchanged)
    c.check("refused overwrites leave no .tmp. files", not tmp_leftovers(dirs["convert"]),
            str(tmp_leftovers(dirs["convert"])))
    if os.path.islink(link):
        os.remove(link)

    # Output into a missing folder: nothing left behind.
    missing_dir = os.path.join(bad, "no_such_folder")
    leaked = []
    for label, cmd in [("pose -o missing/x.obj", ["pose", character, "--time", "0.2", "-o",
                                                  os.path.join(missing_dir, "x.obj")]),
                       ("pose -o missing/x.glb", ["pose", character, "--time", "0.2", "-o",
                                                  os.path.join(missing_dir, "x.glb")]),
                       ("pose --times -o missing/f.obj", ["pose", character, "--times", "0:0.5:0.25", "-o",
                                                          os.path.join(missing_dir, "f.obj")]),
                       ("convert onto missing/x.glb", ["convert", character, os.path.join(missing_dir, "x.glb")])]:
        target = cmd[-1]
        names = [target, target.replace("f.obj", "f_0000.obj")]
        r = run(B, *cmd)
        bad_input(f"{label} -> exit 1, nothing left behind", r, names,
                  lambda: (not os.path.exists(missing_dir), f"{missing_dir} was created"))
        if ".tmp." in r.err:
            leaked.append(r.err.strip())
    c.check("missing-folder errors name the output, not its temporary .tmp. file", not leaked,
            f"{len(leaked)} of 4 messages name the temporary file, e.g. '{leaked[0] if leaked else ''}'")
    c.check("writes into a missing folder leave no .tmp. files", not tmp_leftovers(bad), str(tmp_leftovers(bad)))

    # Output whose final rename fails (the path is a folder): the temporary file must be removed.
    folder_target = os.path.join(bad, "is_a_folder.obj")
    os.makedirs(folder_target, exist_ok=True)
    bad_input("pose -o onto an existing folder -> exit 1", run(B, "pose", character, "-o", folder_target),
              [folder_target])
    c.check("failed rename leaves no .tmp. files", not tmp_leftovers(bad), str(tmp_leftovers(bad)))
    folder_glb = os.path.join(bad, "is_a_folder_glb")
    os.makedirs(os.path.join(folder_glb, "x.glb"), exist_ok=True)
    bad_input("convert onto an existing folder named x.glb -> exit 1",
              run(B, "convert", character, os.path.join(folder_glb, "x.glb")), [os.path.join(folder_glb, "x.glb")])
    c.check("failed convert rename leaves no .tmp. files", not tmp_leftovers(bad), str(tmp_leftovers(bad)))

    # ---------------------------------------------------------------------------------------------
    # info on the demo character: text and JSON agree.
    r_text = run(B, "info", character)
    r_json = run(B, "info", "--json", character)
    c.check("info (text) on the demo character exits 0", r_text.rc == 0, r_text.describe())
    c.check("info --json on the demo character exits 0", r_json.rc == 0, r_json.describe())
    info = None
    try:
        info = json.loads(r_json.out)
        c.check("info --json output parses as JSON", True)
    except ValueError as e:
        c.check("info --json output parses as JSON", False, str(e))
    if isinstance(info, dict):
        keys = ["skins", "meshes", "animations", "diagnostics"]
        c.check("info --json has skins/meshes/animations/diagnostics lists",
                all(isinstance(info.get(k), list) for k in keys), f"keys: {sorted(info)}")
        skins = info.get("skins") or []
        meshes = info.get("meshes") or []
        anims = info.get("animations") or []
        c.check("demo character: 1 skin, >= 1 mesh, 1 animation",
                len(skins) == 1 and len(meshes) >= 1 and len(anims) == 1,
                f"{len(skins)} skins, {len(meshes)} meshes, {len(anims)} animations")
        text_joints = [int(n) for n in re.findall(r"^skin '.*': (\d+) joints", r_text.out, re.M)]
        json_joints = [len(s.get("joints", [])) for s in skins]
        c.check("joint counts agree between text and --json", text_joints == json_joints and json_joints,
                f"text {text_joints}, json {json_joints}")
        json_vertices = [p.get("vertices") for m in meshes for p in m.get("primitives", [])]
        text_vertices = [int(n) for n in re.findall(r"^\s+(\d+) vertices,", r_text.out, re.M)]
        c.check("vertex counts agree between text and --json", text_vertices == json_vertices and json_vertices,
                f"text {text_vertices}, json {json_vertices}")
        text_anims = re.findall(r"^animation '", r_text.out, re.M)
        c.check("animation counts agree between text and --json", len(text_anims) == len(anims),
                f"text {len(text_anims)}, json {len(anims)}")
        m = re.search(r"^(\d+) spec violation", r_text.out, re.M)
        c.check("diagnostic counts agree between text and --json",
                m is not None and int(m.group(1)) == len(info.get("diagnostics", [])),
                f"text {m.group(1) if m else None}, json {len(info.get('diagnostics', []))}")
        if demo_summary:
            c.check("demo's printed joint/vertex counts match info",
                    json_joints[:1] == [int(demo_summary.group(1))] and
                    json_vertices[:1] == [int(demo_summary.group(2))],
                    f"demo said {demo_summary.group(0)!r}; info: joints {json_joints}, vertices {json_vertices}")
        else:
            c.check("demo's printed joint/vertex counts match info", False, "no 'N-joint character with V "
                    "vertices' line in demo's output")
        unnorm = [p.get("weight_sum", {}).get("unnormalized") for m in meshes for p in m.get("primitives", [])]
        c.check("demo character's weights all sum to one", all(u == 0 for u in unnorm), f"unnormalized {unnorm}")
        dur = anims[0].get("duration") if anims else None
        c.check("demo animation has a positive finite duration",
                isinstance(dur, (int, float)) and math.isfinite(dur) and dur > 0, f"duration {dur}")
        total_vertices = sum(v for v in json_vertices if isinstance(v, int))
        total_triangles = sum(p.get("triangles", 0) for m in meshes for p in m.get("primitives", []))
        anim_name = anims[0].get("name") if anims else None
    else:
        total_vertices = total_triangles = None
        anim_name = None
    if posed:
        # The reader skips meshes without a skin (it only counts them), so a posed file reads as
        # static_meshes (its skeleton stays, posed, with no mesh bound); its vertices are checked from
        # the GLB itself.
        r = run(B, "info", "--json", posed)
        try:
            pj = json.loads(r.out)
            c.check("info on demo's posed.glb: exits 0, one static mesh, no skinned mesh",
                    r.rc == 0 and pj["static_meshes"] >= 1 and pj["meshes"] == [],
                    f"static_meshes {pj.get('static_meshes')}, meshes {len(pj.get('meshes', []))}")
        except (ValueError, KeyError, TypeError) as e:
            c.check("info on demo's posed.glb", False, f"{e}; " + r.describe())
        try:
            c.check("demo's posed.glb holds the character's vertex count",
                    len(glb_positions(posed)) == total_vertices, f"{len(glb_positions(posed))} vs {total_vertices}")
        except (ValueError, KeyError, IndexError, struct.error) as e:
            c.check("demo's posed.glb POSITION readable", False, str(e))

    # ---------------------------------------------------------------------------------------------
    # pose: OBJ format, frame ranges, .glb output.
    pose_dir = dirs["pose"]
    obj_path = os.path.join(pose_dir, "demo_t0.3.obj")
    r = run(B, "pose", character, "--time", "0.3", "-o", obj_path)
    c.check("pose --time 0.3 -o OUT.obj exits 0", r.rc == 0, r.describe())
    c.check("pose of the demo character prints nothing on stderr", r.err.strip() == "", r.describe())
    if os.path.isfile(obj_path):
        obj = parse_obj(obj_path)
        c.check("OBJ has only v/f records, 3 values each", not obj["errors"], "; ".join(obj["errors"][:3]))
        c.check("OBJ vertex count equals info's", total_vertices is not None and len(obj["v"]) == total_vertices,
                f"{len(obj['v'])} v lines, info says {total_vertices}")
        c.check("OBJ face count equals info's triangles",
                total_triangles is not None and len(obj["f"]) == total_triangles,
                f"{len(obj['f'])} f lines, info says {total_triangles}")
        nv = len(obj["v"])
        out_of_range = [f for f in obj["f"] if not all(1 <= i <= nv for i in f)]
        c.check("OBJ f indices are within 1..V", nv > 0 and not out_of_range and obj["f"],
                f"{len(out_of_range)} faces out of range, e.g. {out_of_range[:2]}")
        not_g9 = [t for t in obj["v_tokens"] if not G9.match(t) or "%.9g" % float(t) != t]
        c.check("OBJ v values are printed as %.9g", not not_g9, f"e.g. {not_g9[:3]}")
        digits = [significant_digits(t) for t in obj["v_tokens"]]
        c.check("OBJ v values carry up to 9 significant digits (not %g's 6)",
                digits and max(digits) > 6 and max(digits) <= 9, f"max digits {max(digits) if digits else None}")
        finite = all(math.isfinite(x) for v in obj["v"] for x in v)
        c.check("OBJ vertices are finite", finite)
        demo_t03 = obj
    else:
        c.check("pose wrote the OBJ file", False, obj_path)
        demo_t03 = None

    r = run(B, "pose", character, "-o", os.path.join(pose_dir, "rest.obj"))
    c.check("pose without --time (rest pose) exits 0", r.rc == 0 and os.path.isfile(os.path.join(pose_dir, "rest.obj")),
            r.describe())

    if anim_name:
        by_name = os.path.join(pose_dir, "by_name.obj")
        r = run(B, "pose", character, "--animation", anim_name, "--time", "0.3", "-o", by_name)
        c.check("pose --animation NAME exits 0", r.rc == 0, r.describe())
        by_index = os.path.join(pose_dir, "by_index.obj")
        r = run(B, "pose", character, "--animation", "0", "--time", "0.3", "-o", by_index)
        c.check("pose --animation 0 exits 0", r.rc == 0, r.describe())
        if os.path.isfile(by_name) and os.path.isfile(by_index) and os.path.isfile(obj_path):
            c.check("--animation NAME, --animation 0 and the default give the same OBJ",
                    read_bytes(by_name) == read_bytes(by_index) == read_bytes(obj_path))

    frames_dir = os.path.join(pose_dir, "frames")
    os.makedirs(frames_dir)
    r = run(B, "pose", character, "--times", "0:1:0.5", "-o", os.path.join(frames_dir, "f.obj"))
    c.check("pose --times 0:1:0.5 exits 0", r.rc == 0, r.describe())
    written = sorted(os.listdir(frames_dir))
    expected = ["f_0000.obj", "f_0001.obj", "f_0002.obj"]
    c.check("--times 0:1:0.5 writes exactly f_0000.obj..f_0002.obj", written == expected, f"wrote {written}")
    single = os.path.join(pose_dir, "single_t0.5.obj")
    run(B, "pose", character, "--time", "0.5", "-o", single)
    f1 = os.path.join(frames_dir, "f_0001.obj")
    if os.path.isfile(f1) and os.path.isfile(single):
        c.check("frame f_0001 (t = 0.5) equals pose --time 0.5", read_bytes(f1) == read_bytes(single))
    f0, f2 = os.path.join(frames_dir, "f_0000.obj"), os.path.join(frames_dir, "f_0002.obj")
    if os.path.isfile(f0) and os.path.isfile(f2):
        c.check("frames at t = 0 and t = 1 differ (the animation moves)", read_bytes(f0) != read_bytes(f2))
        frame_objs = [parse_obj(p) for p in (f0, f1, f2) if os.path.isfile(p)]
        c.check("every frame has the same vertex and face counts",
                len({(len(o["v"]), len(o["f"])) for o in frame_objs}) == 1)

    glb_path = os.path.join(pose_dir, "demo_t0.3.glb")
    r = run(B, "pose", character, "--time", "0.3", "-o", glb_path)
    c.check("pose -o OUT.glb exits 0", r.rc == 0, r.describe())
    ok, why = glb_header_ok(glb_path)
    c.check("pose -o OUT.glb writes a GLB (magic 'glTF', version 2, length = file size)", ok, why)
    if ok:
        r = run(B, "info", "--json", glb_path)
        c.check("posed .glb reads back (info exits 0)", r.rc == 0, r.describe())
        try:
            rows = glb_positions(glb_path)
            same = demo_t03 is not None and len(rows) == len(demo_t03["v"])
            diff = max_relative_difference(rows, demo_t03["v"]) if same else float("inf")
            c.check("pose -o .glb and -o .obj at the same time give the same vertices (<= 1e-6 relative)",
                    same and diff <= 1e-6,
                    f"{len(rows)} vs {len(demo_t03['v']) if demo_t03 else None} vertices, max rel diff {diff:.3g}")
        except (ValueError, KeyError, IndexError, struct.error) as e:
            c.check("posed .glb POSITION readable", False, str(e))
    glb_frames = os.path.join(pose_dir, "glb_frames")
    os.makedirs(glb_frames)
    r = run(B, "pose", character, "--times", "0:0.5:0.25", "-o", os.path.join(glb_frames, "g.glb"))
    written = sorted(os.listdir(glb_frames))
    c.check("--times 0:0.5:0.25 -o g.glb writes exactly g_0000.glb..g_0002.glb",
            r.rc == 0 and written == ["g_0000.glb", "g_0001.glb", "g_0002.glb"], f"wrote {written}; " + r.describe())
    c.check("pose leaves no .tmp. files", not tmp_leftovers(pose_dir), str(tmp_leftovers(pose_dir)))

    # ---------------------------------------------------------------------------------------------
    # convert, then pose both at the same time: identical vertices.
    conv_dir = dirs["convert"]
    converted = os.path.join(conv_dir, "character_converted.glb")
    r = run(B, "convert", character, converted)
    c.check("convert demo character -> .glb exits 0", r.rc == 0, r.describe())
    ok, why = glb_header_ok(converted)
    c.check("convert writes a GLB", ok, why)
    if ok:
        ri = run(B, "info", "--json", converted)
        try:
            cj = json.loads(ri.out)
            same = (info is not None and [len(s["joints"]) for s in cj["skins"]] == [len(s["joints"]) for s in info["skins"]]
                    and [p["vertices"] for m in cj["meshes"] for p in m["primitives"]]
                    == [p["vertices"] for m in info["meshes"] for p in m["primitives"]]
                    and len(cj["animations"]) == len(info["animations"]))
            c.check("converted file has the same joints, vertices and animations", same)
        except (ValueError, KeyError, TypeError) as e:
            c.check("converted file reads back", False, f"{e}; " + ri.describe())
        for t in ("0.3", "0.7"):
            a, b = os.path.join(conv_dir, f"orig_{t}.obj"), os.path.join(conv_dir, f"conv_{t}.obj")
            ra = run(B, "pose", character, "--time", t, "-o", a)
            rb = run(B, "pose", converted, "--time", t, "-o", b)
            if ra.rc != 0 or rb.rc != 0:
                c.check(f"pose original and converted at t = {t}", False, ra.describe() + " / " + rb.describe())
                continue
            oa, ob = parse_obj(a), parse_obj(b)
            same_shape = len(oa["v"]) == len(ob["v"]) and oa["f"] == ob["f"]
            diff = max_relative_difference(oa["v"], ob["v"]) if same_shape else float("inf")
            c.check(f"convert then pose at t = {t}: identical vertices (<= 1e-6 relative) and faces",
                    same_shape and diff <= 1e-6, f"{len(oa['v'])} vs {len(ob['v'])} vertices, max rel diff {diff:.3g}")
    c.check("convert leaves no .tmp. files", not tmp_leftovers(conv_dir), str(tmp_leftovers(conv_dir)))

    # ---------------------------------------------------------------------------------------------
    # Sample assets (skipped when SAMPLES_DIR lacks them).
    figure_forms = sample_forms(data, "RiggedFigure") or ([find_sample(data, "RiggedFigure")]
                                                          if find_sample(data, "RiggedFigure") else [])
    if not figure_forms:
        c.skip("RiggedFigure checks", f"RiggedFigure not found under {data}")
    for figure in figure_forms:
        form = os.path.splitext(figure)[1]
        r = run(B, "info", "--json", figure)
        try:
            fj = json.loads(r.out)
            unnorm = sum(p["weight_sum"]["unnormalized"] for m in fj["meshes"] for p in m["primitives"])
            c.check(f"RiggedFigure{form} info --json: weight_sum.unnormalized == 31", r.rc == 0 and unnorm == 31,
                    f"unnormalized {unnorm}")
            codes = [d.get("code") for d in fj["diagnostics"]]
            c.check(f"RiggedFigure{form}: a WEIGHTS_NON_NORMALIZED diagnostic", "WEIGHTS_NON_NORMALIZED" in codes,
                    f"codes {codes}")
            verts = sum(p["vertices"] for m in fj["meshes"] for p in m["primitives"])
            c.check(f"RiggedFigure{form}: 370 vertices, 19 skin joints", verts == 370 and
                    [s["skin_joints"] for s in fj["skins"]] == [19],
                    f"{verts} vertices, skin joints {[s['skin_joints'] for s in fj['skins']]}")
        except (ValueError, KeyError, TypeError) as e:
            c.check(f"RiggedFigure{form} info --json", False, f"{e}; " + r.describe())
        objp = os.path.join(pose_dir, f"RiggedFigure{form.replace('.', '_')}_t0.5.obj")
        r = run(B, "pose", figure, "--time", "0.5", "-o", objp)
        c.check(f"pose RiggedFigure{form} --time 0.5 -o x.obj exits 0", r.rc == 0, r.describe())
        warn = [line for line in stderr_lines(r) if line.startswith("rigsolve:") and
                re.search(r"renormali[sz]", line, re.I)]
        c.check(f"pose RiggedFigure{form} warns about renormalising on stderr", bool(warn), r.describe())
        if os.path.isfile(objp):
            o = parse_obj(objp)
            c.check(f"RiggedFigure{form} OBJ: 370 vertices, 256 faces in range",
                    len(o["v"]) == 370 and len(o["f"]) == 256 and
                    all(1 <= i <= len(o["v"]) for f in o["f"] for i in f), f"{len(o['v'])} v, {len(o['f'])} f")

    cesium_forms = sample_forms(data, "CesiumMan") or ([cesium] if cesium else [])
    if not cesium_forms:
        c.skip("CesiumMan checks", f"CesiumMan not found under {data}")
    for man in cesium_forms:
        form = os.path.splitext(man)[1]
        r = run(B, "info", "--json", man)
        try:
            mj = json.loads(r.out)
            c.check(f"CesiumMan{form}: 19 skin joints", r.rc == 0 and [s["skin_joints"] for s in mj["skins"]] == [19],
                    f"skin joints {[s['skin_joints'] for s in mj['skins']]}")
            verts = sum(p["vertices"] for m in mj["meshes"] for p in m["primitives"])
            c.check(f"CesiumMan{form}: 3273 vertices", verts == 3273, f"{verts}")
            an = mj["animations"]
            c.check(f"CesiumMan{form}: one animation of duration ~2.0 s",
                    len(an) == 1 and abs(an[0]["duration"] - 2.0) < 1e-3,
                    f"{len(an)} animations, durations {[a.get('duration') for a in an]}")
            c.check(f"CesiumMan{form}: no WEIGHTS_NON_NORMALIZED diagnostic",
                    "WEIGHTS_NON_NORMALIZED" not in [d.get("code") for d in mj["diagnostics"]])
        except (ValueError, KeyError, TypeError) as e:
            c.check(f"CesiumMan{form} info --json", False, f"{e}; " + r.describe())
    if cesium_forms:
        man = cesium_forms[-1]  # the .gltf form when present: external .bin and image
        form = os.path.splitext(man)[1]
        conv = os.path.join(conv_dir, "CesiumMan_converted.glb")
        r = run(B, "convert", man, conv)
        ok, why = glb_header_ok(conv)
        c.check(f"convert CesiumMan{form} -> .glb exits 0 and writes a GLB", r.rc == 0 and ok, why + " " + r.describe())
        if ok:
            a, b = os.path.join(conv_dir, "CesiumMan_orig_1.0.obj"), os.path.join(conv_dir, "CesiumMan_conv_1.0.obj")
            ra = run(B, "pose", man, "--time", "1.0", "-o", a)
            rb = run(B, "pose", conv, "--time", "1.0", "-o", b)
            if ra.rc == 0 and rb.rc == 0:
                oa, ob = parse_obj(a), parse_obj(b)
                same_shape = len(oa["v"]) == len(ob["v"]) == 3273 and oa["f"] == ob["f"] and len(oa["f"]) == 4672
                diff = max_relative_difference(oa["v"], ob["v"]) if same_shape else float("inf")
                c.check(f"CesiumMan{form} convert then pose at t = 1.0: identical vertices (<= 1e-6 relative)",
                        same_shape and diff <= 1e-6,
                        f"{len(oa['v'])} vs {len(ob['v'])} vertices, {len(oa['f'])} faces, max rel diff {diff:.3g}")
            else:
                c.check(f"pose CesiumMan{form} original and converted", False, ra.describe() + " / " + rb.describe())

    c.check("no .tmp. files anywhere under OUT_DIR", not tmp_leftovers(out), str(tmp_leftovers(out)))

    # Deliberately broken inputs go; everything else (valid .glb files included) stays for the validator.
    if not args.keep:
        shutil.rmtree(bad, ignore_errors=True)
    if c.skipped:
        print(f"({c.skipped} check group(s) skipped: sample assets missing)")
    print(f"{c.passed} passed, {c.failed} failed")
    return 0 if c.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
