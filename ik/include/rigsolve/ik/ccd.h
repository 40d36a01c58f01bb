// Cyclic coordinate descent (CCD) IK over an IkRig: a simple, robust baseline to pick instead of
// IkSolver (ik_solver.h), and the one the convergence bench compares against.
//
//   IkRig rig = ...;                                        // joint models with limits, effectors
//   std::vector<IkTarget> targets = {IkTarget::Position(rig.FindEffector("hand"), Vector3d(0.3, 1.1, 0.2))};
//   Pose pose = RestPose(rig.skeleton());                   // the start pose (e.g. the previous frame)
//   CcdOptions options;
//   options.max_time_us = 2000;                             // a hard wall-clock budget
//   IkReport report = SolveCcd(rig, targets, options, &pose);
//   if (report.status == IkStatus::kInvalidInput) { /* report.message says why; pose untouched */ }
//   // Per frame, without allocating: make a solver once and reuse it and the report.
//   CcdSolver solver(rig, options);
//   solver.Solve(targets, &pose, &report);
//
// Method. One iteration sweeps the free joints from the leaves towards the root (descending skeleton
// index, so every joint after its descendants). Each joint that is an ancestor of (or is) an active
// target's effector joint turns about its own origin to lower, over the targets below it, the cost
//   Σ w (|effector point − target|² + L² ‖R_effector − R_target‖²_F),
// i.e. it maps the vectors from the joint to the effector points onto the vectors to the targets
// (position and pose targets) and the effector frames' axes, scaled by one lever arm L (the rig's mean
// bone length), onto the target frames' (orientation and pose targets), in the weighted least-squares
// sense. Every joint lowers the same cost, which makes CCD a true block coordinate descent (a lever
// that changed from joint to joint, such as the joint-to-effector distance, made the joints undo each
// other: 4 % instead of 79 % success on the 7-DOF arm's pose targets in our tests). Per joint model:
//   hinge, euler        exact coordinate steps inside the limits: each angle in turn moves to the
//                       minimum of the cost along it (a sinusoid) over its range;
//   ball, swing_twist   the best rotation (the shortest one for a single position pair, Kabsch
//                       otherwise), projected into the limits through IkRig::RotationToParams;
// and a step that the projection leaves worse than not moving is refused, so the cost never rises
// within a sweep. The joint's local rotation is rewritten from its parameters (IkRig::JointDelta), and
// after each sweep the whole pose from the parameter vector (IkRig::ParamsToPose), so every pose is
// within limits exactly (PoseWithinLimits holds). Several targets on different effectors are handled
// together (every joint sees all targets below it).
//
// Targets supported: kPosition, kOrientation, kPose, any number, any effectors. kAim and kPole give
// kInvalidInput (use aim.h / two_bone.h, or IkSolver). Targets with weight 0 are ignored.
// Only rotations are solved: a translating root (IkRigDesc::root_translates) keeps its translation.
// Joint stiffness and the rest / previous-frame regularisers of IkSolver are not used.
//
// Report (see ik_target.h; errors measured by EvaluateTargets, as for every solver):
//   kConverged             every weighted target within position_tolerance (m) and
//                          orientation_tolerance (rad);
//   kUnreachableBestEffort stall_iterations iterations in a row without lowering the normalised cost
//                          Σ w ((e_p / position_tolerance)² + (e_o / orientation_tolerance)²) by a
//                          fraction min_relative_improvement (target out of reach, blocked by limits,
//                          or a local minimum of CCD);
//   kBudgetExhausted       max_iterations or max_time_us reached first;
//   kInvalidInput          ValidateTargets fails, an unsupported target type, a pose of the wrong size
//                          or holding NaN/Inf, or invalid options: the pose is untouched.
// Otherwise the pose is the best found (lowest normalised cost), within limits. The start pose is
// first projected into the limits.
//
// Convergence (tests/ik/ccd_fabrik_test.cc, 500 random reachable problems per case, fixed seeds, TRAC-IK
// protocol: start at mid-range, success = converged to 1e-5 m and 1e-4 rad within limits; 500
// iterations, 1000 for pose targets): position targets on a 7-DOF arm (swing-twist shoulder) 93 %, the
// human arm, Panda-like arm and 24-joint tail of tests/ik/ik_chains.h 87 %, 91 % and 98 %, two effectors
// on an 11-joint tree 98 %; pose targets on those arms 79 %, 77 % and 51 %. CCD converges linearly: the
// failures are local minima against limits (stalled) or slow tails (budget spent within 1 mm).
//
// Cost per iteration: O(free joints x targets) plus two forward-kinematics passes and one
// IkRig::ParamsToPose.
// CcdSolver::Solve allocates nothing once its scratch and the report have been used for the same rig
// and target count. Distinct solvers may run concurrently; one solver is not thread-safe.
#pragma once

#include <memory>
#include <span>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

struct CcdOptions {
  int max_iterations = 200;            // sweeps, >= 0
  double max_time_us = 0;              // wall-clock budget in microseconds; 0: none
  double position_tolerance = 1e-5;    // metres, > 0
  double orientation_tolerance = 1e-4; // radians, > 0
  int stall_iterations = 10;           // >= 1: sweeps without progress before giving up
  double min_relative_improvement = 1e-4;  // in [0, 1): what counts as progress
  double max_step_angle = 3.14159265358979323846;  // radians, > 0: a joint turns at most this per sweep

  // Fails (kInvalidArgument) on a value outside the ranges above.
  Status Validate() const;
};

class CcdSolver {
 public:
  // The rig (and its skeleton) must outlive the solver. Allocates the scratch. Invalid options are
  // reported by every Solve (kInvalidInput), or by SetOptions.
  explicit CcdSolver(const IkRig& rig, const CcdOptions& options = {});
  ~CcdSolver();
  CcdSolver(CcdSolver&&) noexcept;
  CcdSolver& operator=(CcdSolver&&) noexcept;

  // Solves in place from *pose (targets in model space) and fills *report.
  void Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report);
  IkReport Solve(std::span<const IkTarget> targets, Pose* pose);  // the same, returning a fresh report

  Status SetOptions(const CcdOptions& options);  // kInvalidArgument (options kept) when invalid
  const CcdOptions& options() const { return options_; }
  const IkRig& rig() const { return *rig_; }

 private:
  struct State;
  const IkRig* rig_;
  CcdOptions options_;
  std::unique_ptr<State> state_;
};

// One-shot form of CcdSolver::Solve (allocates its scratch).
IkReport SolveCcd(const IkRig& rig, std::span<const IkTarget> targets, const CcdOptions& options, Pose* pose);

}  // namespace rigsolve
