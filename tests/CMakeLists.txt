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
  SOURCES rig/status_test.cc rig/transform_test.cc rig/skeleton_test.cc rig/fk_test.cc rig/animation_test.cc
  LIBS rigsolve::rig Ceres::ceres)
rigsolve_add_test(skin_test
  SOURCES skin/skin_weights_test.cc skin/lbs_test.cc skin/skinning_methods_test.cc skin/weight_init_test.cc skin/volume_test.cc skin/skinning_job_test.cc
  LIBS rigsolve::skin rigsolve::io Ceres::ceres)
rigsolve_add_test(io_test
  SOURCES io/gltf_reader_test.cc io/gltf_writer_test.cc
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
  add_test(NAME cli
    COMMAND ${RIGSOLVE_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tools/cli_test.py
      --rigsolve $<TARGET_FILE:rigsolve_cli> --data ${RIGSOLVE_GLTF_SAMPLES} --out ${RIGSOLVE_TEST_OUTPUT}/cli)
  set_tests_properties(cli PROPERTIES FIXTURES_REQUIRED glb_output LABELS cli)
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
