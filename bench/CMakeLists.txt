# Benchmarks (Google Benchmark, Debian's libbenchmark-dev). Figures are ratios against baselines measured
# in the same run: see docs/benchmarks.md.
find_package(benchmark REQUIRED)

add_executable(skinning_bench skinning_bench.cc skinning_scalar_baseline.cc)
target_link_libraries(skinning_bench PRIVATE rigsolve::skin benchmark::benchmark)
# The baseline is a plain scalar loop: no auto-vectorisation, and sqrt as one instruction.
set_source_files_properties(skinning_scalar_baseline.cc PROPERTIES
  COMPILE_OPTIONS "-fno-tree-vectorize;-fno-tree-slp-vectorize;-fno-math-errno")

# Inverse kinematics (issue 4): TRAC-IK-protocol convergence and timing per chain, CCD / FABRIK baselines.
# Shares the chain fixtures of tests/ik/ik_chains.h.
add_executable(ik_bench ik_bench.cc)
target_link_libraries(ik_bench PRIVATE rigsolve::ik rigsolve::io benchmark::benchmark)
target_include_directories(ik_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
if(NOT DEFINED RIGSOLVE_GLTF_SAMPLES)
  set(RIGSOLVE_GLTF_SAMPLES "${PROJECT_SOURCE_DIR}/../shared/data/gltf")
endif()
target_compile_definitions(ik_bench PRIVATE
  RIGSOLVE_GLTF_SAMPLES="${RIGSOLVE_GLTF_SAMPLES}"
  RIGSOLVE_IK_DATA="${PROJECT_SOURCE_DIR}/tests/ik/data")
