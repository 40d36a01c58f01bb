find_package(GTest REQUIRED)
find_package(nlohmann_json REQUIRED)
include(GoogleTest)

# rigsolve_add_test(NAME SOURCES... LIBS...): one executable per module, tests discovered by CTest.
function(rigsolve_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    RIGSOLVE_GLTF_SAMPLES="${RIGSOLVE_GLTF_SAMPLES}"
    RIGSOLVE_TEST_OUTPUT="${RIGSOLVE_TEST_OUTPUT}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit FIXTURES_REQUIRED glb_output)
endfunction()

# Where the shared sample assets live (tests skip with a message when absent), and where tests write
# the .glb files that the validator check reads afterwards.
set(RIGSOLVE_GLTF_SAMPLES "${PROJECT_SOURCE_DIR}/../shared/data/gltf" CACHE PATH "glTF sample assets")
set(RIGSOLVE_TEST_OUTPUT "${CMAKE_BINARY_DIR}/test_output")
file(MAKE_DIRECTORY ${RIGSOLVE_TEST_OUTPUT})

find_package(Ceres REQUIRED)
rigsolve_add_test(rig_test
  SOURCES rig/status_test.cc rig/transform_test.cc rig/skeleton_test.cc rig/fk_test.cc rig/animation_test.cc rig/morph_weights_test.cc
  LIBS rigsolve::rig Ceres::ceres)
rigsolve_add_test(skin_test
  SOURCES skin/skin_weights_test.cc skin/lbs_test.cc skin/skinning_methods_test.cc skin/weight_init_test.cc skin/volume_test.cc skin/skinning_job_test.cc skin/morph_targets_test.cc
  LIBS rigsolve::skin rigsolve::io Ceres::ceres)
rigsolve_add_test(io_test
  SOURCES io/gltf_reader_test.cc io/gltf_writer_test.cc io/gltf_edit_test.cc io/obj_test.cc io/gltf_morph_test.cc io/mesh_sequence_morph_test.cc
  LIBS rigsolve::io nlohmann_json::nlohmann_json)

# Tests write .glb files into RIGSOLVE_TEST_OUTPUT; each requires the fixture `glb_output`, whose setup
# empties the folder and whose cleanup runs the Khronos validator over everything written (0 errors).
add_test(NAME test_output_clean COMMAND ${CMAKE_COMMAND} -E rm -rf ${RIGSOLVE_TEST_OUTPUT})
add_test(NAME test_output_create COMMAND ${CMAKE_COMMAND} -E make_directory ${RIGSOLVE_TEST_OUTPUT})
set_tests_properties(test_output_clean PROPERTIES FIXTURES_SETUP glb_output_clean)
set_tests_properties(test_output_create PROPERTIES FIXTURES_SETUP glb_output FIXTURES_REQUIRED glb_output_clean)
find_program(RIGSOLVE_NODE node)
add_test(NAME gltf_validator_on_test_output
  COMMAND ${PROJECT_SOURCE_DIR}/tests/validate_test_output.sh ${PROJECT_SOURCE_DIR}/tools/gltf_validator ${RIGSOLVE_TEST_OUTPUT})
set_tests_properties(gltf_validator_on_test_output PROPERTIES FIXTURES_CLEANUP glb_output SKIP_RETURN_CODE 77 LABELS validator)

find_package(Python3 COMPONENTS Interpreter)
set(RIGSOLVE_PYTHON /usr/bin/python3)  # Debian's interpreter has numpy; a PATH python3 may not
if(TARGET rigsolve_cli)
  # rigsolve pose against an independent evaluation written from the spec, and convert round trips.
  add_test(NAME gltf_pose_reference
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/io/pose_reference_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/pose_reference)
  set_tests_properties(gltf_pose_reference PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED glb_output LABELS cli)
  # Morph targets with skinning: three.js (tools/threejs_reference) against gltf_reference.py on generated,
  # validated files and on the shared samples, and rigsolve pose against three.js (skips without Node.js,
  # three or the validator: scripts/install_deps.sh --tests installs them).
  add_test(NAME gltf_morph_reference
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/io/morph_reference_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/morph_reference
      --node=${RIGSOLVE_NODE} --validator ${PROJECT_SOURCE_DIR}/tools/gltf_validator
      --threejs ${PROJECT_SOURCE_DIR}/tools/threejs_reference)
  set_tests_properties(gltf_morph_reference PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED glb_output LABELS cli)
  add_test(NAME cli
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/cli_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/cli)
  set_tests_properties(cli PROPERTIES FIXTURES_REQUIRED glb_output LABELS cli)
  add_test(NAME fit_cli
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/fit_cli_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/fit_cli)
  set_tests_properties(fit_cli PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED glb_output LABELS cli)
  # rigsolve fit-pose on CesiumMan frames made by rigsolve pose (skips without CesiumMan).
  add_test(NAME fit_pose_cli
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/fit_pose_cli_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/fit_pose_cli)
  set_tests_properties(fit_pose_cli PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED glb_output LABELS cli)
  # Lossless writing: convert, skin-weights, fit-pose and fit-weights keep every part they did not compute
  # (generated feature files always; the shared samples where present), checked by the validator too.
  add_test(NAME gltf_roundtrip
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/io/roundtrip_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/roundtrip
      --validator ${PROJECT_SOURCE_DIR}/tools/gltf_validator)
  set_tests_properties(gltf_roundtrip PROPERTIES FIXTURES_REQUIRED glb_output LABELS cli)
  # A newcomer's first commands: frame lists, outputs checked before work, range messages (issue 18).
  add_test(NAME first_contact
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/first_contact_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --out ${RIGSOLVE_TEST_OUTPUT}/first_contact)
  set_tests_properties(first_contact PROPERTIES FIXTURES_REQUIRED glb_output LABELS cli)
  # The README's Quick start: its scripts exist, and setup.sh's demo works in a fresh clone (no out/).
  add_test(NAME quickstart
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/quickstart_test.py
      --source ${PROJECT_SOURCE_DIR} --rigsolve $<TARGET_FILE:rigsolve_cli>)
  set_tests_properties(quickstart PROPERTIES LABELS cli)
endif()

# find_package(rigsolve) from the install tree, in a separate project.
add_test(NAME install_consumer
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DWORK_DIR=${CMAKE_BINARY_DIR}/install_consumer
    -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install_consumer -P ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer/run.cmake)
set_tests_properties(install_consumer PROPERTIES LABELS install RUN_SERIAL ON)

# IK (issue 4): one source file per line; alloc_counter.cc replaces the global allocation functions for
# the whole executable (see tests/ik/alloc_counter.h), so no other file here may.
rigsolve_add_test(ik_test
  SOURCES
    ik/alloc_counter.cc
    ik/ik_rig_test.cc
    ik/ik_solver_test.cc
    ik/ik_costs_test.cc
    ik/ik_user_terms_test.cc
    ik/two_bone_test.cc
    ik/aim_test.cc
    ik/ccd_fabrik_test.cc
  LIBS rigsolve::ik rigsolve::io Ceres::ceres)
target_compile_definitions(ik_test PRIVATE RIGSOLVE_IK_DATA="${CMAKE_CURRENT_SOURCE_DIR}/ik/data")

# Python bindings (python/): the pytest suite against the build tree's package, the example script on
# generated data, and `import rigsolve` from an install tree. Any non-zero pytest exit status fails the
# test, including 5 (no tests collected); nothing here sets SKIP_RETURN_CODE.
if(TARGET rigsolve_python)
  set(RIGSOLVE_PYTHON_TEST_ENV
    PYTHONPATH=$<TARGET_FILE_DIR:rigsolve_python>/.. PYTHONDONTWRITEBYTECODE=1
    RIGSOLVE_GLTF_SAMPLES=${RIGSOLVE_GLTF_SAMPLES} RIGSOLVE_TEST_OUTPUT=${RIGSOLVE_TEST_OUTPUT}/python)
  add_test(NAME python_pytest
    COMMAND ${CMAKE_COMMAND} -E env ${RIGSOLVE_PYTHON_TEST_ENV}
      ${RIGSOLVE_PYTHON_EXECUTABLE} -m pytest -c ${CMAKE_CURRENT_SOURCE_DIR}/python/pytest.ini
      --rootdir=${CMAKE_CURRENT_SOURCE_DIR}/python -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  add_test(NAME python_example_pose_character
    COMMAND ${CMAKE_COMMAND} -E env ${RIGSOLVE_PYTHON_TEST_ENV}
      ${RIGSOLVE_PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/pose_character.py
      --time 0.25 --out ${RIGSOLVE_TEST_OUTPUT}/python_example/posed.glb)
  set_tests_properties(python_pytest python_example_pose_character PROPERTIES
    LABELS python FIXTURES_REQUIRED glb_output)
  add_test(NAME python_example_fit_weights
    COMMAND ${CMAKE_COMMAND} -E env ${RIGSOLVE_PYTHON_TEST_ENV}
      ${RIGSOLVE_PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/fit_weights.py
      --demo ${RIGSOLVE_TEST_OUTPUT}/python_example/fit_weights --threads 1)
  set_tests_properties(python_example_fit_weights PROPERTIES LABELS python FIXTURES_REQUIRED glb_output)
  add_test(NAME python_install_import
    COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DWORK_DIR=${CMAKE_BINARY_DIR}/python_install_import
      -DPYTHON=${RIGSOLVE_PYTHON_EXECUTABLE} -DPYTHON_DIR=${RIGSOLVE_PYTHON_INSTALL_DIR}
      -P ${PROJECT_SOURCE_DIR}/python/cmake/install_import_test.cmake)
  set_tests_properties(python_install_import PROPERTIES LABELS "python;install" RUN_SERIAL ON)
endif()
if(TARGET rigsolve_cli)
  # rigsolve ik, its answers checked by an independent forward kinematics (skips without CesiumMan).
  add_test(NAME ik_cli
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/ik_cli_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES}
      --rig ${CMAKE_CURRENT_SOURCE_DIR}/ik/data/cesium_man_rig.json --out ${RIGSOLVE_TEST_OUTPUT}/ik_cli)
  set_tests_properties(ik_cli PROPERTIES SKIP_RETURN_CODE 77 FIXTURES_REQUIRED glb_output LABELS cli)
endif()

# Fitting (issues 5 and 6): pose fit, weight fit, transform fit.
rigsolve_add_test(fitting_test
  SOURCES
    fitting/pose_fit_test.cc
    fitting/pose_fit_morph_test.cc
    fitting/pose_costs_test.cc
    fitting/pose_backends_test.cc
    fitting/weight_costs_test.cc
    fitting/weight_backends_test.cc
    fitting/weight_fit_test.cc
    fitting/transform_fit_test.cc
    fitting/transform_backends_test.cc
    fitting/decompose_test.cc
    fitting/generated_sequence_test.cc
    fitting/decompose_generated_test.cc
  LIBS rigsolve::fitting rigsolve::io Ceres::ceres GTest::gmock)
# The pose-fit tests also drive the internal problem (fitting/src/pose_fit_problem.h) directly.
target_include_directories(fitting_test PRIVATE ${PROJECT_SOURCE_DIR}/fitting/src)

# --- reliability (issue 8) block: owned by the reliability work ---
# Bad inputs and concurrency (tests/reliability/), and the fuzzers' regression corpus replayed without
# libFuzzer: each fuzz/<name>_fuzzer.cc with fuzz/replay_main.cc, run over fuzz/corpus/<name>/ (label
# unit, so the ASan stage replays it too). The fuzzers themselves: the `fuzz` preset, scripts/fuzz.sh.
rigsolve_add_test(reliability_test
  SOURCES
    reliability/bad_input_test.cc
    reliability/concurrency_test.cc
  LIBS rigsolve::ik rigsolve::io rigsolve::skin Ceres::ceres nlohmann_json::nlohmann_json)
set(RIGSOLVE_FUZZ_TARGETS gltf ik_rig_json)
get_target_property(rigsolve_io_sources rigsolve_io SOURCES)  # the OBJ target once io/ builds obj
list(FILTER rigsolve_io_sources INCLUDE REGEX "obj")
if(rigsolve_io_sources)
  list(APPEND RIGSOLVE_FUZZ_TARGETS obj)
endif()
foreach(fuzzer ${RIGSOLVE_FUZZ_TARGETS})
  add_executable(fuzz_replay_${fuzzer} ${PROJECT_SOURCE_DIR}/fuzz/${fuzzer}_fuzzer.cc ${PROJECT_SOURCE_DIR}/fuzz/replay_main.cc)
  target_link_libraries(fuzz_replay_${fuzzer} PRIVATE rigsolve::io rigsolve::ik)
  add_test(NAME fuzz_replay_${fuzzer} COMMAND fuzz_replay_${fuzzer} ${PROJECT_SOURCE_DIR}/fuzz/corpus/${fuzzer})
  set_tests_properties(fuzz_replay_${fuzzer} PROPERTIES LABELS unit TIMEOUT 300)
endforeach()
# The `tsan` preset builds only rigsolve_tsan_tests and runs the threaded tests (label tsan).
if(CMAKE_CXX_FLAGS MATCHES "-fsanitize=thread")
  add_custom_target(rigsolve_tsan_tests DEPENDS skin_test reliability_test fitting_test)
  add_test(NAME tsan_skinning_job COMMAND skin_test --gtest_filter=SkinningJob*)
  add_test(NAME tsan_concurrency COMMAND reliability_test --gtest_filter=Concurrency*)
  # Pose fits on their own thread pools and several fitters on several threads.
  add_test(NAME tsan_pose_fit COMMAND fitting_test --gtest_filter=PoseFitThreads*)
  set_tests_properties(tsan_skinning_job tsan_concurrency tsan_pose_fit PROPERTIES LABELS tsan
    ENVIRONMENT "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1")
endif()
# --- end reliability block ---
