cmake_minimum_required(VERSION 3.20)
project(rigsolve VERSION 0.1.0 LANGUAGES CXX)

# Tests, tools, examples and benchmarks default on only when rigsolve is the top-level project,
# so that add_subdirectory() users get just the libraries.
set(RIGSOLVE_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(RIGSOLVE_TOP_LEVEL ON)
endif()
option(RIGSOLVE_BUILD_TESTS "Build the unit tests" ${RIGSOLVE_TOP_LEVEL})
option(RIGSOLVE_BUILD_TOOLS "Build the rigsolve command" ${RIGSOLVE_TOP_LEVEL})
option(RIGSOLVE_BUILD_BENCH "Build the benchmarks" ${RIGSOLVE_TOP_LEVEL})
option(RIGSOLVE_BUILD_EXAMPLES "Build the C++ examples" ${RIGSOLVE_TOP_LEVEL})

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(RIGSOLVE_CCACHE ccache)
if(RIGSOLVE_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${RIGSOLVE_CCACHE})
endif()

include(GNUInstallDirs)
include(cmake/RigsolveModule.cmake)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TinyGLTF REQUIRED)
find_package(Threads REQUIRED)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

add_subdirectory(rig)
add_subdirectory(skin)
add_subdirectory(io)
add_subdirectory(ik)
add_subdirectory(fitting)

# Umbrella target.
add_library(rigsolve INTERFACE)
add_library(rigsolve::rigsolve ALIAS rigsolve)
target_link_libraries(rigsolve INTERFACE rigsolve::rig rigsolve::skin rigsolve::io rigsolve::ik rigsolve::fitting)
set_target_properties(rigsolve PROPERTIES EXPORT_NAME rigsolve)

if(RIGSOLVE_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
# Python bindings (python/): a pybind11 module for RIGSOLVE_PYTHON_EXECUTABLE (/usr/bin/python3 by default).
# On by default only when rigsolve is the top-level project, pybind11 and the Python development files
# are found, and the build is not a sanitizer build (the module could not be imported without preloading
# the sanitizer runtime).
if(RIGSOLVE_TOP_LEVEL OR RIGSOLVE_BUILD_PYTHON)
  include(python/cmake/RigsolvePython.cmake)
endif()
set(RIGSOLVE_PYTHON_DEFAULT OFF)
if(RIGSOLVE_TOP_LEVEL AND RIGSOLVE_PYTHON_DEPS_FOUND AND NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize")
  set(RIGSOLVE_PYTHON_DEFAULT ON)
endif()
option(RIGSOLVE_BUILD_PYTHON "Build the Python bindings (pybind11)" ${RIGSOLVE_PYTHON_DEFAULT})
if(RIGSOLVE_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(RIGSOLVE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RIGSOLVE_BUILD_BENCH)
  add_subdirectory(bench)
endif()
# After tests/: example runs use its output folder and validator fixture.
if(RIGSOLVE_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
# libFuzzer targets (clang only; the `fuzz` preset, scripts/fuzz.sh).
option(RIGSOLVE_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang)" OFF)
if(RIGSOLVE_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# Install: headers, libraries and a CMake config package for find_package(rigsolve).
install(TARGETS rigsolve EXPORT rigsolveTargets)
install(EXPORT rigsolveTargets NAMESPACE rigsolve:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigsolve)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/rigsolveConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/rigsolveConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigsolve)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/rigsolveConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/rigsolveConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/rigsolveConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigsolve)
