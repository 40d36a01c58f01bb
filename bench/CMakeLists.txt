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

# KDL (liborocos-kdl-dev), optional: ik_bench also runs its ChainIkSolverPos_LMA and _NR_JL on the same
# problems when found.
find_package(orocos_kdl QUIET)
if(orocos_kdl_FOUND)
  target_link_libraries(ik_bench PRIVATE ${orocos_kdl_LIBRARIES})
  target_include_directories(ik_bench PRIVATE ${orocos_kdl_INCLUDE_DIRS})
  target_compile_definitions(ik_bench PRIVATE RIGSOLVE_HAVE_KDL)
  message(STATUS "ik_bench: comparing against KDL ${orocos_kdl_VERSION}")
else()
  message(STATUS "ik_bench: orocos_kdl not found, KDL comparison off")
endif()

# Pose fitting (issue 5): warm-started frames on CesiumMan and a generated 50-joint character, and the
# vertex / frame scaling curves. Shares tests/common/tree_character.h.
add_executable(fit_bench fit_bench.cc)
target_link_libraries(fit_bench PRIVATE rigsolve::fitting rigsolve::io benchmark::benchmark)
target_include_directories(fit_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(fit_bench PRIVATE RIGSOLVE_GLTF_SAMPLES="${RIGSOLVE_GLTF_SAMPLES}")

# Skinning decomposition (issue 6): the 4,000-vertex, 100-frame, 8-bone case and the scaling in vertices,
# frames and bones, on the generated sequences of tests/common/generated_sequences.h.
add_executable(decompose_bench decompose_bench.cc)
target_link_libraries(decompose_bench PRIVATE rigsolve::fitting benchmark::benchmark)
target_include_directories(decompose_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)
