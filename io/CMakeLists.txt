rigsolve_add_module(io
  SOURCES src/gltf_reader.cc src/gltf_writer.cc src/sample_character.cc
  PUBLIC_DEPS rigsolve::rig rigsolve::skin
  PRIVATE_DEPS TinyGLTF::TinyGLTF)
