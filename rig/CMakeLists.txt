rigsolve_add_module(rig
  SOURCES src/status.cc src/transform.cc src/skeleton.cc src/animation.cc
  PUBLIC_DEPS Eigen3::Eigen)
