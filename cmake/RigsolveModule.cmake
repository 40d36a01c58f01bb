# rigsolve_add_module(NAME SOURCES ... DEPS ...): defines rigsolve_NAME with alias rigsolve::NAME,
# public headers in NAME/include, installed and exported.
function(rigsolve_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(rigsolve_${name} ${ARG_SOURCES})
  add_library(rigsolve::${name} ALIAS rigsolve_${name})
  set_target_properties(rigsolve_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME rigsolve_${name})
  target_include_directories(rigsolve_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(rigsolve_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_features(rigsolve_${name} PUBLIC cxx_std_20)
  install(TARGETS rigsolve_${name} EXPORT rigsolveTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()
