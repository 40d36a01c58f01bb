# What the Python bindings need, found once from the top-level CMakeLists.txt (which then decides the
# default of RIGSOLVE_BUILD_PYTHON): the interpreter they are built and tested for, its development
# files, and pybind11 (Debian: pybind11-dev) in FindPython mode. Sets RIGSOLVE_PYTHON_DEPS_FOUND.
#
# The interpreter is RIGSOLVE_PYTHON_EXECUTABLE, by default Debian's /usr/bin/python3, which has numpy
# (python3-numpy); the python3 first on PATH may be another one (pyenv, a venv) without it.
if(EXISTS /usr/bin/python3)
  set(_rigsolve_python_default /usr/bin/python3)
else()
  find_program(_rigsolve_python_default NAMES python3 python)
endif()
set(RIGSOLVE_PYTHON_EXECUTABLE ${_rigsolve_python_default} CACHE FILEPATH
  "Python interpreter the bindings are built and tested for (needs numpy; pytest for the tests)")
set(Python3_EXECUTABLE ${RIGSOLVE_PYTHON_EXECUTABLE})
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
set(RIGSOLVE_PYTHON_DEPS_FOUND OFF)
if(Python3_FOUND)
  set(PYBIND11_FINDPYTHON ON)  # use the Python3 found above (FindPython), not pybind11's old finder
  find_package(pybind11 2.6 CONFIG QUIET)
  if(pybind11_FOUND)
    set(RIGSOLVE_PYTHON_DEPS_FOUND ON)
  endif()
endif()
