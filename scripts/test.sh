#!/usr/bin/env bash
# Quick start, part 2: build (release preset) and run the whole test suite through CTest.
# Extra arguments go to ctest (e.g. -R gltf).
set -euo pipefail
cd "$(dirname "$0")/.."
# ccache: paths relative to the checkout, so clones in other folders share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-true}"
bash scripts/install_deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
ctest --preset release "$@"
