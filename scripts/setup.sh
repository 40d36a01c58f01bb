#!/usr/bin/env bash
# Quick start, part 1: install dependencies, build (release preset), run the demo.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
./build/release/tools/rigsolve demo --out-dir out/demo
