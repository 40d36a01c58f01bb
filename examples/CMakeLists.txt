# C++ examples (owned by the examples work; each may register a CTest run).

# Procedural animation (issue 4): a leg on uneven ground by two-bone IK, a tail following a moving target
# by IkSolver, written as an animated .glb. Its CTest fails when the example's own checks fail (foot off
# the ground, tail off its target, per-frame allocation); the validator check then reads the .glb.
add_executable(procedural_animation procedural_animation.cc)
target_link_libraries(procedural_animation PRIVATE rigsolve::ik rigsolve::io rigsolve::skin)

if(RIGSOLVE_BUILD_TESTS)
  # tests/ sets RIGSOLVE_TEST_OUTPUT in its own scope; the same folder here.
  if(NOT DEFINED RIGSOLVE_TEST_OUTPUT)
    set(RIGSOLVE_TEST_OUTPUT "${CMAKE_BINARY_DIR}/test_output")
  endif()
  add_test(NAME example_procedural_animation
    COMMAND procedural_animation ${RIGSOLVE_TEST_OUTPUT}/examples/procedural_animation.glb)
  set_tests_properties(example_procedural_animation PROPERTIES FIXTURES_REQUIRED glb_output LABELS example)
endif()

# Pose fitting (issue 5): noisy DQS frames of the sample character fitted back; fails when a frame's RMSE
# is more than 10 % above the noise level.
add_executable(fit_pose fit_pose.cc)
target_link_libraries(fit_pose PRIVATE rigsolve::fitting rigsolve::io rigsolve::skin)
if(RIGSOLVE_BUILD_TESTS)
  add_test(NAME example_fit_pose COMMAND fit_pose ${RIGSOLVE_TEST_OUTPUT}/examples/fit_pose.glb)
  set_tests_properties(example_fit_pose PROPERTIES FIXTURES_REQUIRED glb_output LABELS example)
endif()

# Decomposition (issue 6): a mesh sequence in (OBJ frames; the CTest generates them from the sample
# character), a rigged .glb and its JSON error report out; fails when the RMSE, or the .glb played back,
# is above 0.1 % of the diagonal (see the top of decompose_sequence.cc).
find_package(nlohmann_json REQUIRED)
add_executable(decompose_sequence decompose_sequence.cc)
target_link_libraries(decompose_sequence PRIVATE rigsolve::fitting rigsolve::io rigsolve::skin nlohmann_json::nlohmann_json)
if(RIGSOLVE_BUILD_TESTS)
  add_test(NAME example_decompose_sequence
    COMMAND decompose_sequence --demo ${RIGSOLVE_TEST_OUTPUT}/examples/decompose_sequence)
  set_tests_properties(example_decompose_sequence PROPERTIES FIXTURES_REQUIRED glb_output LABELS example)
endif()

# A user term in a pose fit (issue 20): CesiumMan's walk with its feet missing, fitted with and without a
# "planted feet on the floor" residual written in the example; fails when the feet do not drift without
# it, leave the floor by more than 1 mm with it, or the observed RMSE changes by 10 % or more.
add_executable(ceres_custom_term ceres_custom_term.cc)
target_link_libraries(ceres_custom_term PRIVATE rigsolve::fitting rigsolve::io rigsolve::skin)
if(RIGSOLVE_BUILD_TESTS)
  set(RIGSOLVE_GLTF_SAMPLES "${PROJECT_SOURCE_DIR}/../shared/data/gltf" CACHE PATH "glTF sample assets")
  add_test(NAME example_ceres_custom_term
    COMMAND ceres_custom_term ${RIGSOLVE_GLTF_SAMPLES}/CesiumMan/glTF-Binary/CesiumMan.glb)
  set_tests_properties(example_ceres_custom_term PROPERTIES SKIP_RETURN_CODE 77 LABELS example)
endif()
