// IK targets and the report every solver returns.
//
//   IkTarget hand = IkTarget::Position(rig.FindEffector("hand_l"), Vector3d(0.3, 1.1, 0.2));
//   IkTarget head = IkTarget::Aim(rig.FindEffector("head"), Vector3d::UnitZ(), Vector3d(0, 1.6, 2));
//   std::vector<IkTarget> targets = {hand, head};
//
// All target quantities are in model space (the skeleton's root space; for glTF, world space).
#pragma once

#include <string>
#include <vector>

#include "rigsolve/rig/types.h"

namespace rigsolve {

enum class IkTargetType {
  kPosition,     // the effector point reaches `position`
  kOrientation,  // the effector joint's model rotation equals `orientation`
  kPose,         // both
  kAim,          // the effector joint's `axis` (joint frame) points from the effector point at `position`;
                 // with a non-zero `up` (joint frame) and `pole` (model space), `up` turns towards `pole`
  kPole,         // swivel of a two-bone limb ending at the effector: the middle joint (the effector joint's
                 // parent) lies in the plane through the limb's root (grandparent), the effector point and
                 // `pole`, on the pole's side; the error is the angle between the limb's plane and that one
};
const char* IkTargetTypeName(IkTargetType type);

struct IkTarget {
  IkTargetType type = IkTargetType::kPosition;
  int effector = -1;                                            // IkRig effector index
  Eigen::Vector3d position = Eigen::Vector3d::Zero();           // kPosition, kPose, kAim: the point
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();  // kOrientation, kPose
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();              // kAim: unit, in the effector joint's frame
  Eigen::Vector3d up = Eigen::Vector3d::Zero();                 // kAim: optional, in the joint's frame
  Eigen::Vector3d pole = Eigen::Vector3d::Zero();               // kAim (with up), kPole: model space
  double weight = 1.0;                                          // >= 0; 0 disables the target

  static IkTarget Position(int effector, const Eigen::Vector3d& p, double weight = 1.0);
  static IkTarget Orientation(int effector, const Eigen::Quaterniond& q, double weight = 1.0);
  static IkTarget Pose(int effector, const Eigen::Vector3d& p, const Eigen::Quaterniond& q, double weight = 1.0);
  static IkTarget Aim(int effector, const Eigen::Vector3d& axis, const Eigen::Vector3d& at, double weight = 1.0);
  static IkTarget Pole(int effector, const Eigen::Vector3d& pole, double weight = 1.0);
};

enum class IkStatus {
  kConverged,              // every weighted target within tolerance
  kUnreachableBestEffort,  // the solver stopped at a local best with targets out of tolerance (out of
                           // reach, or blocked by limits); the pose is the best found, within limits
  kBudgetExhausted,        // iteration or time budget spent before convergence; pose is the best so far
  kInvalidInput,           // NaN/Inf or malformed input; the pose is untouched
};
const char* IkStatusName(IkStatus status);  // "converged", "unreachable_best_effort", ...

struct IkReport {
  IkStatus status = IkStatus::kInvalidInput;
  std::string message;                 // why, for anything but kConverged
  // Per target, in the order given: position error (metres; aim: distance of the point from the aim
  // ray) and orientation error (radians; aim: angle between axis and direction; pole: angle between
  // planes). 0 where unused.
  std::vector<double> position_errors;
  std::vector<double> orientation_errors;
  double max_position_error = 0, max_orientation_error = 0;
  int iterations = 0;
  int restarts = 0;                    // random restarts used
  double time_us = 0;                  // wall time of the solve
  bool ok() const { return status == IkStatus::kConverged; }
};

}  // namespace rigsolve
