// FABRIK (forward and backward reaching IK, Aristidou & Lasenby 2011) over an IkRig: a baseline for
// position targets on chains, to pick instead of IkSolver (ik_solver.h) and to compare against in the bench.
//
//   IkRig rig = ...;
//   std::vector<IkTarget> targets = {IkTarget::Position(rig.FindEffector("tail_tip"), Vector3d(0.2, 0.4, -0.9))};
//   Pose pose = RestPose(rig.skeleton());
//   FabrikOptions options;
//   IkReport report = SolveFabrik(rig, targets, options, &pose);
//   // Per frame, without allocating:
//   FabrikSolver solver(rig, options);
//   solver.Solve(targets, &pose, &report);
//
// Method. Each target's chain runs from a chain root down to its effector: the chain's points are the
// origins of the free joints along that path (model space) and the effector point; a locked joint's
// bone is rigid with its parent's, so it is not a point of its own. One iteration, per target:
//   0. a target beyond the chain's length: the wanted points lie straight along the root→target line
//      (each joint then aims just the next point along it, step 3), and steps 1-2 are skipped;
//   1. forward: the effector point is put on the target and each point, from the end towards the root,
//      is pulled onto the line to its current position at its bone's length from the next;
//   2. backward: the chain root is put back and each point is pulled likewise from the root outwards;
//   3. the points are turned into rotations from the root down: each free joint turns about its origin
//      to map all chain points below it onto their FABRIK positions as well as it can (least squares:
//      hinges and Euler joints by exact coordinate steps inside their ranges, ball and swing-twist
//      joints by the best rotation projected through IkRig::RotationToParams; a step the projection
//      leaves worse than not moving is refused), and the joints below follow. Fitting all points
//      below, not only the next one, lets a joint also set the twist that a hinge further down needs:
//      classic FABRIK, aiming only the next point, solved 23 % of the 7-DOF arm's random problems and
//      none of the 24-joint tail's in our tests; this solves 95 % and 100 %.
// The next iteration starts from the pose that came out (rewritten from the parameters by
// IkRig::ParamsToPose), so every pose is within limits exactly (PoseWithinLimits holds).
//
// Chain roots. FabrikOptions::chain_root >= 0 names one joint, an ancestor-or-self of every target's
// effector joint, used for every chain. With chain_root = -1 (default) each target's chain climbs from
// its effector joint as high as it can without taking in another target's effector joint: for one
// target, up to the skeleton root; for two hands, up to just below the joint where their paths meet
// (each arm its own chain; the shared spine does not move). Chains that share joints (an explicit
// common chain_root) are solved in turn each iteration and may pull against each other.
//
// Targets supported: kPosition only, one or more (on different effectors). kOrientation, kPose, kAim and
// kPole give kInvalidInput (use CCD or IkSolver for orientations). Weight 0 targets are ignored;
// other weights do not change FABRIK's steps (only the convergence measure). Only rotations are solved:
// a translating root keeps its translation.
//
// Report (as ccd.h): kConverged within the tolerances; kUnreachableBestEffort after stall_iterations
// iterations without lowering the normalised cost by min_relative_improvement; kBudgetExhausted at
// max_iterations or max_time_us; kInvalidInput (pose untouched) for invalid targets, unsupported types,
// a bad pose, a chain_root that is out of range or not above every effector joint, or invalid options.
// Otherwise the pose is the best found, within limits; the start pose is first projected into them.
//
// Convergence (tests/ik/ccd_fabrik_test.cc, 500 random reachable problems per case, fixed seeds, start
// at mid-range, success = converged to 1e-5 m within limits, 500 iterations): 7-DOF arm (swing-twist
// shoulder) 95 %, 24-hinge tail 100 %; the human arm, Panda-like arm and tail of tests/ik/ik_chains.h
// 96 %, 92 % and 100 %; the two branches of a tree as two chains 98 %.
//
// Cost per iteration: O(m²) per chain of m free joints (each joint fits the points below it).
// FabrikSolver::Solve allocates nothing once its scratch and the report have been used for the same rig
// and target count. Distinct solvers may run concurrently; one solver is not thread-safe.
#pragma once

#include <memory>
#include <span>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

struct FabrikOptions {
  int max_iterations = 200;            // iterations (every chain once each), >= 0
  double max_time_us = 0;              // wall-clock budget in microseconds; 0: none
  double position_tolerance = 1e-5;    // metres, > 0
  double orientation_tolerance = 1e-4; // radians, > 0 (unused by position targets; kept for symmetry)
  int stall_iterations = 10;           // >= 1: iterations without progress before giving up
  double min_relative_improvement = 1e-4;  // in [0, 1): what counts as progress
  int chain_root = -1;                 // skeleton joint index, or -1: automatic (see above)

  // Fails (kInvalidArgument) on a value outside the ranges above (chain_root is checked per solve).
  Status Validate() const;
};

class FabrikSolver {
 public:
  // The rig (and its skeleton) must outlive the solver. Allocates the scratch. Invalid options are
  // reported by every Solve (kInvalidInput), or by SetOptions.
  explicit FabrikSolver(const IkRig& rig, const FabrikOptions& options = {});
  ~FabrikSolver();
  FabrikSolver(FabrikSolver&&) noexcept;
  FabrikSolver& operator=(FabrikSolver&&) noexcept;

  // Solves in place from *pose (targets in model space) and fills *report.
  void Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report);
  IkReport Solve(std::span<const IkTarget> targets, Pose* pose);  // the same, returning a fresh report

  Status SetOptions(const FabrikOptions& options);  // kInvalidArgument (options kept) when invalid
  const FabrikOptions& options() const { return options_; }
  const IkRig& rig() const { return *rig_; }

 private:
  struct State;
  const IkRig* rig_;
  FabrikOptions options_;
  std::unique_ptr<State> state_;
};

// One-shot form of FabrikSolver::Solve (allocates its scratch).
IkReport SolveFabrik(const IkRig& rig, std::span<const IkTarget> targets, const FabrikOptions& options, Pose* pose);

}  // namespace rigsolve
