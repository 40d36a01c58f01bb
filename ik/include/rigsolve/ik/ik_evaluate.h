// What a pose achieves: each target's error by forward kinematics, the same measure for every solver
// (IkSolver on either backend, analytic, CCD, FABRIK), so their reports compare.
//
//   Status s = ValidateTargets(rig, targets);             // kInvalidArgument names the bad target
//   EvaluateTargets(rig, pose, targets, &report);         // fills errors and the max fields
//   bool done = WithinTolerance(report, 1e-5, 1e-4);
#pragma once

#include <span>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"

namespace rigsolve {

// Fails (kInvalidArgument, naming target i) when: an effector index is not in the rig; a weight is
// negative or not finite; a position, orientation, axis, up or pole holds NaN/Inf; an orientation is the
// zero quaternion; an aim axis is zero; a pole target's effector joint has no grandparent.
Status ValidateTargets(const IkRig& rig, std::span<const IkTarget> targets);

// Model-space transforms of `pose` (scratch: rig.skeleton().num_joints() entries) and each target's
// errors into report (resized to targets.size()). Targets with weight 0 report their error but do not
// count in the max fields.
void EvaluateTargets(const IkRig& rig, const Pose& pose, std::span<const IkTarget> targets, IkReport* report,
                     std::span<Affine3<double>> model_scratch);
// The same, allocating its own scratch.
void EvaluateTargets(const IkRig& rig, const Pose& pose, std::span<const IkTarget> targets, IkReport* report);

inline bool WithinTolerance(const IkReport& r, double position_tolerance, double orientation_tolerance) {
  return r.max_position_error <= position_tolerance && r.max_orientation_error <= orientation_tolerance;
}

// Whether every free joint of `pose` lies within its limits (to `tolerance` radians), i.e. the pose is
// reachable by the rig's parameters: PoseToParams then ParamsToPose gives the same local rotations.
bool PoseWithinLimits(const IkRig& rig, const Pose& pose, double tolerance = 1e-9);

}  // namespace rigsolve
