#!/usr/bin/env bash
# Quick start, part 1: the main job only. Installs the packages the libraries need, builds the libraries
# and the rigsolve command (release), and runs the demo into out/demo. The Python module, tests,
# benchmarks and fuzzers are scripts/test.sh's (or, for the module alone, the command printed at the end).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
# ccache: paths relative to the checkout, so clones in other folders share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-true}"
bash scripts/install_deps.sh
cmake --preset app >/dev/null
cmake --build --preset app
rigsolve=build/release/tools/rigsolve
"$rigsolve" demo --out-dir out/demo
cat <<END
rigsolve: set up in $(( $(date +%s) - start )) s
  the command:       $rigsolve (rigsolve --help)
  the demo's files:  out/demo/character.glb, out/demo/posed.glb
next, try:           $rigsolve info out/demo/character.glb
the Python module:   cmake --build --preset release --target rigsolve_python  (then PYTHONPATH=build/release/python)
the test suite:      bash scripts/test.sh
END
