# The Python bindings: the extension module rigsolve._rigsolve and the package files around it, laid out
# in the build tree as python/rigsolve/ (PYTHONPATH=<build>/python imports it) and installed to
# RIGSOLVE_PYTHON_INSTALL_DIR under the install prefix.
if(NOT RIGSOLVE_PYTHON_DEPS_FOUND)
  message(FATAL_ERROR "RIGSOLVE_BUILD_PYTHON is ON but pybind11 or the development files of "
    "${RIGSOLVE_PYTHON_EXECUTABLE} were not found (Debian: apt-get install pybind11-dev python3-dev python3-numpy), "
    "or configure with -DRIGSOLVE_BUILD_PYTHON=OFF")
endif()
message(STATUS "rigsolve: Python bindings for ${Python3_EXECUTABLE} (${Python3_VERSION}), pybind11 ${pybind11_VERSION}")

set(RIGSOLVE_PYTHON_PACKAGE_DIR ${CMAKE_CURRENT_BINARY_DIR}/rigsolve)

pybind11_add_module(rigsolve_python MODULE NO_EXTRAS  # no LTO: slow links, GCC 12 false warnings
  src/module.cc src/common.cc src/bind_rig.cc src/bind_skin.cc src/bind_io.cc src/bind_ik.cc src/bind_pose_fit.cc
  src/bind_weight_fit.cc src/bind_decompose.cc)
target_link_libraries(rigsolve_python PRIVATE rigsolve::rig rigsolve::skin rigsolve::io rigsolve::ik rigsolve::fitting)
set_target_properties(rigsolve_python PROPERTIES
  OUTPUT_NAME _rigsolve
  # The generator expression keeps multi-config generators from adding a per-configuration folder.
  LIBRARY_OUTPUT_DIRECTORY ${RIGSOLVE_PYTHON_PACKAGE_DIR}$<0:>)
if(BUILD_SHARED_LIBS)
  set_target_properties(rigsolve_python PROPERTIES INSTALL_RPATH ${CMAKE_INSTALL_FULL_LIBDIR})
endif()

# Pure-Python files, copied beside the extension (configure_file reruns CMake when they change);
# __init__.py gets __version__ from the project version.
set(RIGSOLVE_PYTHON_FILES __init__.py __init__.pyi py.typed)
configure_file(rigsolve/__init__.py ${RIGSOLVE_PYTHON_PACKAGE_DIR}/__init__.py @ONLY)
configure_file(rigsolve/__init__.pyi ${RIGSOLVE_PYTHON_PACKAGE_DIR}/__init__.pyi COPYONLY)
configure_file(rigsolve/py.typed ${RIGSOLVE_PYTHON_PACKAGE_DIR}/py.typed COPYONLY)

# Install location, relative to the prefix. Debian's interpreter searches /usr/local/lib/python3.X/dist-packages
# (the default prefix /usr/local) and /usr/lib/python3/dist-packages (prefix /usr); for any other prefix
# add <prefix>/<RIGSOLVE_PYTHON_INSTALL_DIR> to PYTHONPATH.
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(_rigsolve_python_dir lib/python3/dist-packages)
else()
  set(_rigsolve_python_dir lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages)
endif()
set(RIGSOLVE_PYTHON_INSTALL_DIR ${_rigsolve_python_dir} CACHE STRING
  "Where the rigsolve Python package is installed, relative to the install prefix")
install(TARGETS rigsolve_python LIBRARY DESTINATION ${RIGSOLVE_PYTHON_INSTALL_DIR}/rigsolve COMPONENT python)
list(TRANSFORM RIGSOLVE_PYTHON_FILES PREPEND ${RIGSOLVE_PYTHON_PACKAGE_DIR}/ OUTPUT_VARIABLE _rigsolve_python_built)
install(FILES ${_rigsolve_python_built} DESTINATION ${RIGSOLVE_PYTHON_INSTALL_DIR}/rigsolve COMPONENT python)
