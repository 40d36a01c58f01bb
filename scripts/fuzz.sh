#!/usr/bin/env bash
# Builds the libFuzzer targets (the `fuzz` preset: clang-14, ASan + UBSan) and runs each for a bounded
# time, seeded from the generated small files (fuzz_make_seeds), the shared glTF samples in
# ../shared/data/gltf (when present) and the regression corpus fuzz/corpus/<target>/ in the repo.
#
#   scripts/fuzz.sh [seconds per target, default 60] [target ...]   (targets: gltf ik_rig_json obj)
#
# Fails (exit 1) when any target crashes, leaks, trips a sanitizer, runs out of memory or times out on
# an input; each such input is copied into fuzz/corpus/<target>/ (commit it: the gcc build replays that
# folder as the CTest test fuzz_replay_<target>). New coverage-increasing inputs go to the working
# corpus build/fuzz/corpus/<target>/, kept between runs. Every run appends a line per target to
# build/fuzz/fuzz_stats.tsv (date, target, seconds, executions, result); docs/reliability.md keeps totals.
# Installs nothing: clang-14 and libfuzzer-14-dev come from scripts/install_deps.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}" CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-true}"

build=build/fuzz
cmake --preset fuzz >/dev/null
available=(gltf ik_rig_json)
# The OBJ target exists once io/ builds the OBJ reader (fuzz/CMakeLists.txt checks).
if cmake --build "$build" --target help 2>/dev/null | grep -q '^fuzz_obj:'; then available+=(obj); fi
targets=("$@")
((${#targets[@]})) || targets=("${available[@]}")
cmake --build "$build" -j2 --target fuzz_make_seeds "${targets[@]/#/fuzz_}"

run="$build/run"
rm -rf "$run/seeds" "$run/artifacts"
for t in "${targets[@]}"; do mkdir -p "$run/seeds/$t" "$run/artifacts/$t" "$build/corpus/$t" "fuzz/corpus/$t"; done
mkdir -p "$run/seeds/gltf" "$run/seeds/ik_rig_json" "$run/seeds/obj"
"$build/fuzz/fuzz_make_seeds" "$run/seeds/gltf" "$run/seeds/ik_rig_json" "$run/seeds/obj"
samples=../shared/data/gltf
if [[ -d $samples ]]; then
  # Sample files up to 128 KiB (larger ones slow every mutation down); .gltf files with external
  # buffers only reach the reader's refusal, which is still worth a seed.
  find "$samples" -type f \( -name '*.glb' -o -name '*.gltf' \) -size -128k -exec cp {} "$run/seeds/gltf/" \;
  cp tests/ik/data/*.json "$run/seeds/ik_rig_json/" 2>/dev/null || true
else
  echo "fuzz: $samples not found; seeding the glTF target from generated files only"
fi

stats="$build/fuzz_stats.tsv"
failed=()
for t in "${targets[@]}"; do
  log="$run/$t.log"
  echo "fuzz: $t for ${seconds} s"
  set +e
  ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:${ASAN_OPTIONS:-}" UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1" \
    "$build/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$run/artifacts/$t/" "$build/corpus/$t" "fuzz/corpus/$t" "$run/seeds/$t" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  result=ok
  if ((rc != 0)) || compgen -G "$run/artifacts/$t/*" >/dev/null; then
    result="failed (exit $rc)"
    failed+=("$t")
    tail -60 "$log"
    for a in "$run/artifacts/$t"/*; do
      [[ -f $a ]] || continue
      cp "$a" "fuzz/corpus/$t/$(basename "$a")"
      echo "fuzz: $t: kept $(basename "$a") in fuzz/corpus/$t/ (commit it as a regression input)"
    done
  fi
  printf '%s\t%s\t%s\t%s\t%s\n' "$(date -u +%FT%TZ)" "$t" "$seconds" "${execs:-0}" "$result" >>"$stats"
  echo "fuzz: $t: ${execs:-0} executions, $result"
done
if ((${#failed[@]})); then
  echo "fuzz: FAILED: ${failed[*]} (logs in $run/)"
  exit 1
fi
echo "fuzz: every target ran ${seconds} s cleanly"
