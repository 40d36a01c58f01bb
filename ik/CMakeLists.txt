# Ceres is public: ik_costs.h gives IK targets as ceres cost functions, and IkSolver takes user terms
# through a ceres::Problem.
find_package(Ceres REQUIRED)
find_package(nlohmann_json REQUIRED)
rigsolve_add_module(ik
  SOURCES src/ik_rig.cc src/ik_evaluate.cc src/ik_rig_json.cc src/ik_solver.cc src/ik_solver_ceres.cc src/ik_costs.cc src/two_bone.cc src/aim.cc src/ik_iterative.cc src/ccd.cc src/fabrik.cc
  PUBLIC_DEPS rigsolve::rig Ceres::ceres)
# nlohmann_json is header-only and private to ik_rig_json.cc: keep it out of the exported link interface.
target_link_libraries(rigsolve_ik PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
