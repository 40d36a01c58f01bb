find_package(nlohmann_json REQUIRED)
rigsolve_add_module(io
  SOURCES src/atomic_file.cc src/gltf_reader.cc src/gltf_edit.cc src/gltf_encode.cc src/gltf_rigged_mesh.cc src/gltf_writer.cc src/mesh_sequence.cc src/obj.cc src/sample_character.cc
  PUBLIC_DEPS rigsolve::rig rigsolve::skin
  PRIVATE_DEPS TinyGLTF::TinyGLTF)
# nlohmann_json is header-only and private to the glTF reader and editor: keep it out of the exported
# link interface (as ik/ does).
target_link_libraries(rigsolve_io PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
