rigsolve_add_module(io
  SOURCES src/atomic_file.cc src/gltf_reader.cc src/gltf_rigged_mesh.cc src/gltf_writer.cc src/mesh_sequence.cc src/obj.cc src/sample_character.cc
  PUBLIC_DEPS rigsolve::rig rigsolve::skin
  PRIVATE_DEPS TinyGLTF::TinyGLTF)
