#!/usr/bin/env bash
# Runs the Khronos glTF validator over every .glb/.gltf the tests wrote. Exit 77 (skip) only outside CI
# when the validator is not installed; in CI its absence is a failure.
set -u
validator_dir=$1 out_dir=$2
if [[ ! -d $validator_dir/node_modules/gltf-validator ]] || ! command -v node >/dev/null; then
  echo "gltf-validator not installed (run scripts/install_deps.sh)"
  [[ ${CI:-} == true ]] && exit 1
  exit 77
fi
# --allow-empty: a subset of the tests (ctest -R) may write no file at all.
exec node "$validator_dir/validate.mjs" --allow-empty "$out_dir"
