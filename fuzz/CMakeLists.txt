# libFuzzer targets (issue 8), built by the `fuzz` preset with clang: the libraries are compiled with
# -fsanitize=fuzzer-no-link,address,undefined (the preset's CMAKE_CXX_FLAGS), the targets link with
# -fsanitize=fuzzer. scripts/fuzz.sh builds and runs them; the gcc build replays fuzz/corpus/ as CTest
# tests (tests/CMakeLists.txt, reliability block). Targets: fuzz_<name> from fuzz/<name>_fuzzer.cc.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "RIGSOLVE_BUILD_FUZZ needs clang (libFuzzer): use the `fuzz` preset")
endif()
find_package(nlohmann_json REQUIRED)

function(rigsolve_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(fuzz_${name} ${name}_fuzzer.cc)
  target_link_libraries(fuzz_${name} PRIVATE ${ARG_LIBS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endfunction()

rigsolve_add_fuzzer(gltf LIBS rigsolve::io)
rigsolve_add_fuzzer(ik_rig_json LIBS rigsolve::ik)
# The OBJ reader's target once io/ builds it (its source listed in rigsolve_io).
get_target_property(rigsolve_io_sources rigsolve_io SOURCES)
list(FILTER rigsolve_io_sources INCLUDE REGEX "obj")
if(rigsolve_io_sources)
  rigsolve_add_fuzzer(obj LIBS rigsolve::io)
endif()

# The seed generator (no fuzzing engine): small glTF files and rig descriptions.
add_executable(fuzz_make_seeds make_seeds.cc)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(fuzz_make_seeds PRIVATE nlohmann_json::nlohmann_json)
