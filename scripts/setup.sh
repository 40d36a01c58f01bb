#!/usr/bin/env bash
# Quick start, part 1: install dependencies, build (release preset), run the demo.
set -euo pipefail
cd "$(dirname "$0")/.."
# ccache: paths relative to the checkout, so clones in other folders share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-true}"
bash scripts/install_deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
./build/release/tools/rigsolve demo --out-dir out/demo
