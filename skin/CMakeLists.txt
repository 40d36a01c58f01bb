rigsolve_add_module(skin
  SOURCES src/skin_weights.cc src/lbs.cc
  PUBLIC_DEPS rigsolve::rig)
