#!/usr/bin/env bash
# Installs what rigsolve needs from Debian 12 packages, once: packages already present are not touched,
# so this is cheap to run again.
#
#   scripts/install_deps.sh          the libraries, the rigsolve command and the Python module (setup.sh)
#   scripts/install_deps.sh --tests  the above, and what only the tests, benchmarks and fuzzers need:
#                                    GoogleTest, Google Benchmark, pytest, matplotlib, clang + libFuzzer,
#                                    KDL (the IK peer), Node.js + the Khronos glTF validator and three.js
#                                    (the morph target peer) (test.sh)
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(
  build-essential cmake ninja-build ccache git
  libeigen3-dev libceres-dev libtinygltf-dev nlohmann-json3-dev libcli11-dev libnanoflann-dev
  python3 python3-numpy pybind11-dev python3-dev
)
tests=0
case "${1:-}" in
  --tests) tests=1 ;;
  "") ;;
  *) echo "usage: scripts/install_deps.sh [--tests]" >&2; exit 2 ;;
esac
if ((tests)); then
  packages+=(
    libgtest-dev libgmock-dev libbenchmark-dev
    python3-pytest python3-matplotlib
    clang-14 libfuzzer-14-dev liborocos-kdl-dev
  )
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((tests)); then
  # Node.js and npm by command: some images ship a Node.js build that bundles npm (and conflicts with
  # Debian's npm package); a plain Debian 12 gets both from Debian.
  command -v node >/dev/null || missing+=(nodejs)
  command -v npm >/dev/null || missing+=(npm)
fi
if ((${#missing[@]})); then
  echo "rigsolve: installing ${missing[*]}"
  SUDO=""
  [[ $(id -u) -ne 0 ]] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# The Khronos glTF validator (a Node.js library) that the tests run on every .glb they write.
if ((tests)) && [[ ! -d tools/gltf_validator/node_modules/gltf-validator ]]; then
  echo "rigsolve: installing the Khronos glTF validator (npm ci)"
  npm ci --prefix tools/gltf_validator --no-audit --no-fund --loglevel=error >/dev/null
fi
# three.js (a Node.js library), the peer that tests/io/morph_reference_test.py checks rigsolve pose against.
if ((tests)) && [[ ! -d tools/threejs_reference/node_modules/three ]]; then
  echo "rigsolve: installing three.js for the morph target peer (npm ci)"
  npm ci --prefix tools/threejs_reference --no-audit --no-fund --loglevel=error >/dev/null
fi
