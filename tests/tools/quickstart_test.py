#!/usr/bin/env python3
"""The README's Quick start, as a fresh clone sees it.

Reads the two commands of the README's Quick start block, checks that each names a script in the
repository, and runs every `rigsolve ...` line of the first script (setup.sh: the demo) with the built
command, from a folder that holds only what a fresh clone holds: a copy of the tracked files, no out/,
no build/. Fails when the demo cannot write its default output there (the bug of issue 18: out/ is
git-ignored, so a fresh clone has none), or when a file the script says it wrote is missing.
"""
import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile


def quick_start_commands(readme):
    text = open(readme, encoding="utf-8").read()
    section = text.split("## Quick start", 1)
    if len(section) != 2:
        sys.exit(f"{readme}: no '## Quick start' section")
    block = re.search(r"```sh\n(.*?)```", section[1], re.S)
    if not block:
        sys.exit(f"{readme}: the Quick start section has no ```sh block")
    commands = [line.split("#", 1)[0].strip() for line in block.group(1).splitlines()]
    return [c for c in commands if c]


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--source", required=True, help="the repository root")
    parser.add_argument("--rigsolve", required=True, help="the built rigsolve command")
    args = parser.parse_args()

    commands = quick_start_commands(os.path.join(args.source, "README.md"))
    if len(commands) != 2:
        sys.exit(f"README.md: the Quick start block has {len(commands)} commands, not 2: {commands}")
    scripts = []
    for command in commands:
        words = shlex.split(command)
        if words[:1] != ["bash"] or len(words) != 2:
            sys.exit(f"README.md: Quick start command '{command}' is not 'bash scripts/NAME.sh'")
        path = os.path.join(args.source, words[1])
        if not os.path.isfile(path):
            sys.exit(f"README.md: Quick start names {words[1]}, which the repository does not have")
        scripts.append(path)
    print(f"quick start: {commands[0]} ; {commands[1]}")

    # The rigsolve lines of setup.sh (after the build), with the command's variable or path replaced.
    setup = open(scripts[0], encoding="utf-8").read()
    demo_lines = [l.strip() for l in setup.splitlines() if re.search(r'(rigsolve"?|tools/rigsolve)\s+demo\b', l)]
    if not demo_lines:
        sys.exit(f"{scripts[0]}: runs no 'rigsolve demo' (the first command's main job)")

    tracked = subprocess.run(["git", "-C", args.source, "ls-files", "-z"], capture_output=True)
    with tempfile.TemporaryDirectory(prefix="rigsolve_quickstart_") as clone:
        if tracked.returncode == 0:
            for name in tracked.stdout.decode().split("\0"):
                if not name or not os.path.isfile(os.path.join(args.source, name)):
                    continue
                os.makedirs(os.path.dirname(os.path.join(clone, name)), exist_ok=True)
                shutil.copy2(os.path.join(args.source, name), os.path.join(clone, name))
        for ignored in ("out", "build"):
            if os.path.exists(os.path.join(clone, ignored)):
                sys.exit(f"{ignored}/ is tracked by git; a fresh clone would have it, so this test proves nothing")
        for line in demo_lines:
            words = shlex.split(line)
            at = next(i for i, w in enumerate(words) if w.endswith("rigsolve") or w == "$rigsolve")
            argv = [args.rigsolve] + words[at + 1:]
            run = subprocess.run(argv, cwd=clone, capture_output=True, text=True)
            print(f"$ {' '.join(words[at:])}\n{run.stdout}{run.stderr}", end="")
            if run.returncode != 0:
                sys.exit(f"{scripts[0]}: '{line}' exits {run.returncode} in a fresh clone")
        # Every out/... path the script tells the user about must exist now.
        promised = sorted(set(re.findall(r"\bout/[\w./-]+\.glb\b", setup)))
        if not promised:
            sys.exit(f"{scripts[0]}: names none of the files the demo writes")
        for path in promised:
            if not os.path.isfile(os.path.join(clone, path)):
                sys.exit(f"{scripts[0]}: says it wrote {path}, which the demo did not write")
            print(f"wrote {path} ({os.path.getsize(os.path.join(clone, path))} bytes)")
    print("1 passed, 0 failed")


if __name__ == "__main__":
    main()
