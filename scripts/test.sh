#!/usr/bin/env bash
# Quick start, part 2: installs what the tests need as well, builds everything (release preset: the
# libraries, the command, the Python module, tests, benchmarks, examples) and runs the whole test suite
# through CTest. Extra arguments go to ctest (e.g. -R gltf).
set -euo pipefail
cd "$(dirname "$0")/.."
# ccache: paths relative to the checkout, so clones in other folders share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-true}"
bash scripts/install_deps.sh --tests
cmake --preset release >/dev/null
cmake --build --preset release
ctest --preset release "$@"
