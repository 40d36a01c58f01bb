// Internals of IkSolver shared by its two translation units: ik_solver.cc (problem evaluation, the
// built-in projected Levenberg-Marquardt IkBackend::kBuiltin, restarts, reports) and ik_solver_ceres.cc
// (IkBackend::kCeres, the ceres::Problem backend).
#pragma once

#include <chrono>
#include <memory>
#include <vector>

#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/rig/types.h"

namespace rigsolve::internal {

using IkClock = std::chrono::steady_clock;

// One target of the layout: its residual rows and the joints its residuals depend on.
struct IkTargetSlot {
  IkTargetType type = IkTargetType::kPosition;
  int effector = -1;
  int joint = -1;         // the effector's joint
  int parent = -1;        // pole: the effector joint's parent and grandparent
  int grand = -1;
  bool aim_up = false;    // aim with a non-zero up vector (3 more rows)
  int row = 0, rows = 0;  // first residual row and count
};

struct IkFreeJoint {
  int joint = -1;
  int offset = 0;  // first parameter
  int np = 0;      // parameters
  JointType type = JointType::kLocked;
};

// How an attempt (one descent from one start) ended.
enum class IkAttemptEnd { kConverged, kStalled, kAttemptCap, kBudget };

class IkCeresBackend {
 public:
  virtual ~IkCeresBackend() = default;
  // Runs one attempt from x (updated in place) within `iteration_cap` iterations (and the solve's
  // remaining budgets); adds the iterations used to *iterations.
  virtual IkAttemptEnd Run(double* x, int iteration_cap, bool use_regularization, int* iterations) = 0;
};

}  // namespace rigsolve::internal

namespace rigsolve {

struct IkSolver::Impl {
  const IkRig* rig = nullptr;
  const Skeleton* skeleton = nullptr;
  IkSolverOptions options;
  int n = 0;  // parameters
  int m = 0;  // target residual rows
  std::vector<internal::IkTargetSlot> slots;
  std::vector<internal::IkFreeJoint> free_joints;
  std::vector<int> fk_joints;  // joints whose model transform the targets need, in skeleton order
  // Jacobian sparsity: slot k's rows are non-zero only in columns cols[cols_begin[k], cols_begin[k+1]);
  // slots a and b share the column runs [begin, end) stored pairwise in common[common_begin[a * S + b],
  // common_begin[a * S + b + 1]) (S slots). The built-in LM (IkBackend::kBuiltin) keeps its Jacobian
  // column-major (m x n).
  std::vector<int> cols, cols_begin, common, common_begin;
  std::vector<double> lower, upper, rest_params;

  // Per solve.
  std::span<const IkTarget> targets;
  std::vector<Transform<double>> local;
  std::vector<Affine3<double>> model;
  std::vector<Eigen::Matrix3d> rotation;  // column-normalised model linear parts (fk joints)
  std::vector<Eigen::Vector3d> body_w;    // per rotation parameter: angular velocity in the joint's frame
  std::vector<Eigen::Vector3d> omega;     // ... and in model space
  std::vector<double> reg_weight, reg_center, prev_params;
  bool use_regularization = false;
  internal::IkClock::time_point deadline;
  bool has_deadline = false;
  int iterations_used = 0;

  // Levenberg-Marquardt workspace (sized in Create).
  std::vector<double> x, x_trial, x_best, x_start, r, r_trial, jac, jac_trial, grad, inv_lambda, shift, dx, step, jstep, diag;
  std::vector<double> normal;  // m x m (Woodbury form) or n x n (normal equations)
  std::vector<double> z;
  std::vector<char> fixed;       // per parameter: held at its bound for this step
  std::vector<char> slot_ok;     // per slot: within tolerance at the last Evaluate
  bool woodbury = false;
  bool step_box = false;         // lower / upper hold the per-frame step box (max_joint_step), not the limits
  // Across solves (max_joint_step): the answer last returned, and the far solution it moves towards
  // while `gliding`.
  std::vector<double> x_last, x_glide;
  bool gliding = false;
  std::unique_ptr<internal::IkCeresBackend> ceres;

  // Residuals r (m) and, when jac is not null, the Jacobian (m x n; row-major, or column-major when
  // column_major) at parameters p, using `targets` and the non-free values in `local`. Returns whether
  // every weighted target is within tolerance (per slot in slot_ok). Allocates nothing.
  bool Evaluate(const double* p, double* residuals, double* jacobian, bool column_major = false);
  double RegularizationCost(const double* p) const;
  bool BudgetLeft() const;
};

namespace internal {
std::unique_ptr<IkCeresBackend> MakeCeresBackend(IkSolver::Impl* impl);
}  // namespace internal

}  // namespace rigsolve
