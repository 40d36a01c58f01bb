# CTest driver: installs the build tree into a scratch prefix, then imports rigsolve from there with a
# clean environment (PYTHONPATH = only the installed package folder) and checks it is the installed copy.
#   cmake -DBUILD_DIR=... -DWORK_DIR=... -DPYTHON=... -DPYTHON_DIR=<relative install dir> -P install_import_test.cmake
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${WORK_DIR}/prefix
  RESULT_VARIABLE r OUTPUT_QUIET)
if(r)
  message(FATAL_ERROR "install failed: ${r}")
endif()
set(site ${WORK_DIR}/prefix/${PYTHON_DIR})
foreach(f __init__.py __init__.pyi py.typed)
  if(NOT EXISTS ${site}/rigsolve/${f})
    message(FATAL_ERROR "not installed: ${site}/rigsolve/${f}")
  endif()
endforeach()
execute_process(
  COMMAND ${CMAKE_COMMAND} -E env --unset=PYTHONPATH PYTHONPATH=${site} PYTHONDONTWRITEBYTECODE=1
    ${PYTHON} -c "import pathlib, sys, rigsolve; \
here = pathlib.Path(rigsolve.__file__).resolve(); \
assert here.is_relative_to(pathlib.Path(sys.argv[1]).resolve()), here; \
doc = rigsolve.sample_character(); \
assert len(rigsolve.write_glb_bytes(doc)) > 1000; \
print('rigsolve', rigsolve.__version__, 'imported from', here.parent)" ${site}
  WORKING_DIRECTORY ${WORK_DIR}
  RESULT_VARIABLE r)
if(r)
  message(FATAL_ERROR "import from the install tree failed: ${r}")
endif()
