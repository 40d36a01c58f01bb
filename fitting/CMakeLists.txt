find_package(Ceres REQUIRED)
# Nearest rest neighbours for the decomposition (Debian's libnanoflann-dev, header-only).
find_package(nanoflann REQUIRED)
rigsolve_add_module(fitting
  SOURCES
    src/pose_fit.cc
    src/pose_fit_problem.cc
    src/pose_fit_ceres.cc
    src/pose_costs.cc
    src/robust_loss.cc
    src/fit_backend.cc
    src/weight_fit.cc
    src/weight_fit_qp.cc
    src/weight_fit_ceres.cc
    src/weight_costs.cc
    src/transform_fit.cc
    src/transform_fit_ceres.cc
    src/decompose.cc
    src/decompose_hierarchy.cc
  PUBLIC_DEPS rigsolve::ik rigsolve::skin rigsolve::rig Ceres::ceres
  PRIVATE_DEPS nanoflann::nanoflann Threads::Threads)
