#include "rigsolve/ik/two_bone.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ik_math.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

using ik_internal::AxisAngleRotation;
using ik_internal::MinimalRotation;
using ik_internal::PositiveW;
using ik_internal::RotationOf;

constexpr double kReachTolerance = 1e-9;  // relative to d_max, for `reached`
constexpr double kParallelSine = 1e-6;    // sine below which two directions count as parallel

bool Parallel(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return a.normalized().cross(b.normalized()).norm() < kParallelSine;
}

// The limb's geometry in model space.
struct Limb {
  Eigen::Vector3d s, m, e;  // start, middle, end point
  Eigen::Vector3d a;        // hinge axis, unit
  Eigen::Vector3d u, v;     // s→m, m→e
  double l1 = 0, l2 = 0;
};

Limb MakeLimb(const TwoBoneIkJob& job) {
  Limb l;
  l.s = job.start_joint.translation();
  l.m = job.mid_joint.translation();
  l.e = job.end_joint * job.end_offset;
  l.a = (RotationOf(job.mid_joint.linear()) * job.mid_axis.normalized()).normalized();
  l.u = l.m - l.s;
  l.v = l.e - l.m;
  l.l1 = l.u.norm();
  l.l2 = l.v.norm();
  return l;
}

}  // namespace

Status TwoBoneIkJob::Validate() const {
  const bool finite = start_joint.matrix().allFinite() && mid_joint.matrix().allFinite() &&
                      end_joint.matrix().allFinite() && end_offset.allFinite() && target.allFinite() &&
                      pole_vector.allFinite() && mid_axis.allFinite() && std::isfinite(twist_angle) &&
                      std::isfinite(soften) && std::isfinite(weight);
  if (!finite) return InvalidArgument("two-bone IK: an input holds NaN or Inf");
  if (!(weight >= 0 && weight <= 1)) return InvalidArgument("two-bone IK: weight " + std::to_string(weight) + " is outside [0, 1]");
  if (!(soften >= 0 && soften <= 1)) return InvalidArgument("two-bone IK: soften " + std::to_string(soften) + " is outside [0, 1]");
  if (!(mid_axis.norm() > 1e-12)) return InvalidArgument("two-bone IK: mid_axis is zero");
  if (!(pole_vector.norm() > 1e-12)) return InvalidArgument("two-bone IK: pole_vector is zero");
  const char* names[3] = {"start", "mid", "end"};
  const Affine3<double>* joints[3] = {&start_joint, &mid_joint, &end_joint};
  for (int i = 0; i < 3; ++i) {
    if (!ik_internal::UsableLinear(joints[i]->linear())) {
      return InvalidArgument(std::string("two-bone IK: the ") + names[i] + " joint's transform is singular or mirrored");
    }
  }
  const Limb l = MakeLimb(*this);
  const double min_length = std::max(1e-12, 1e-9 * (l.l1 + l.l2));
  if (l.l1 < min_length) return InvalidArgument("two-bone IK: the start-to-mid bone has zero length");
  if (l.l2 < min_length) return InvalidArgument("two-bone IK: the mid-to-end bone has zero length");
  if (Parallel(l.u, l.a) || Parallel(l.v, l.a)) {
    return InvalidArgument("two-bone IK: mid_axis is parallel to a bone, so the hinge cannot bend the limb");
  }
  const Eigen::Vector3d to_target = target - l.s;
  if (to_target.norm() < min_length) return InvalidArgument("two-bone IK: the target coincides with the start joint");
  if (Parallel(to_target, pole_vector)) {
    return InvalidArgument("two-bone IK: pole_vector is parallel to the start-to-target line");
  }
  return Status::Ok();
}

Status TwoBoneIkJob::Run(TwoBoneIkResult* result) const {
  if (result == nullptr) return InvalidArgument("two-bone IK: result is null");
  RIGSOLVE_RETURN_IF_ERROR(Validate());
  *result = TwoBoneIkResult();
  if (weight == 0) return Status::Ok();  // identities, not reached

  const Limb l = MakeLimb(*this);
  // |u + R(a, θ) v|² = K + P cos θ + Q sin θ, splitting v along a and across it.
  const Eigen::Vector3d v_along = l.a * l.a.dot(l.v);
  const Eigen::Vector3d v_across = l.v - v_along;
  const Eigen::Vector3d w = l.a.cross(v_across);
  const double k = l.u.squaredNorm() + l.v.squaredNorm() + 2 * l.u.dot(v_along);
  const double p = 2 * l.u.dot(v_across), q = 2 * l.u.dot(w);
  const double b = std::hypot(p, q);  // > 0: Validate() excludes a bone parallel to the axis
  const double phi = std::atan2(q, p);
  const double d_max = std::sqrt(std::max(k + b, 0.0));
  const double d_min = std::sqrt(std::max(k - b, 0.0));

  // Wanted start-to-end distance: the target's, softened near full reach, clamped to the reach.
  const Eigen::Vector3d to_target = target - l.s;
  const double target_distance = to_target.norm();
  double distance = target_distance;
  if (soften > 0) {
    const double ds = soften * d_max, da = d_max - ds;
    if (distance > da) distance = da + ds * (1 - std::exp(-(distance - da) / ds));
  }
  distance = std::clamp(distance, d_min, d_max);

  // The hinge angle: cos(θ − φ) = (D² − K) / B, on the side from which +θ opens the limb.
  const double c = std::clamp((distance * distance - k) / b, -1.0, 1.0);
  double theta = phi - std::acos(c);
  if (theta <= -ik_internal::kPi) theta += 2 * ik_internal::kPi;
  const Eigen::Quaterniond mid_rotation = AxisAngleRotation(l.a, theta);  // model space, about l.m
  const Eigen::Vector3d end = l.m + mid_rotation * l.v;

  // The start joint: end onto the start→target line, then swivel the middle joint into the pole plane.
  const Eigen::Vector3d axis = to_target / target_distance;
  const Eigen::Quaterniond align = MinimalRotation(end - l.s, axis);
  const Eigen::Vector3d pole_across = pole_vector - axis * axis.dot(pole_vector);  // non-zero (Validate)
  const Eigen::Vector3d mid_dir = align * l.u;
  const Eigen::Vector3d mid_across = mid_dir - axis * axis.dot(mid_dir);
  double swivel = 0;
  if (mid_across.norm() > 1e-9 * l.l1) {
    swivel = ik_internal::SignedAngleAbout(axis, mid_across, pole_across);
  } else {
    // The limb is straight: orient its hinge so that closing it would move the middle joint towards
    // the pole (a closing rotation −δ about a moves the middle joint along a × axis).
    const Eigen::Vector3d bend = (align * l.a).cross(axis);
    if (bend.norm() > 1e-9) swivel = ik_internal::SignedAngleAbout(axis, bend, pole_across);
  }
  const Eigen::Quaterniond start_rotation = AxisAngleRotation(axis, swivel + twist_angle) * align;

  // Model-space rotations to local corrections: C = R⁻¹ Q R with R the joint's model rotation.
  const Eigen::Quaterniond rs = RotationOf(start_joint.linear());
  Eigen::Quaterniond start_correction = PositiveW((rs.conjugate() * start_rotation * rs).normalized());
  Eigen::Quaterniond mid_correction = PositiveW(AxisAngleRotation(mid_axis.normalized(), theta));
  if (weight < 1) {
    start_correction = Slerp(Eigen::Quaterniond::Identity(), start_correction, weight);
    mid_correction = Slerp(Eigen::Quaterniond::Identity(), mid_correction, weight);
  }
  result->start_correction = start_correction;
  result->mid_correction = mid_correction;
  result->reached = weight == 1 && std::abs(distance - target_distance) <= kReachTolerance * d_max;
  return Status::Ok();
}

Status ApplyTwoBoneIk(const Skeleton& skeleton, int start, int mid, int end, TwoBoneIkJob job, Pose* pose,
                      TwoBoneIkResult* result) {
  if (pose == nullptr) return InvalidArgument("two-bone IK: pose is null");
  const int n = skeleton.num_joints();
  if (pose->num_joints() != n) {
    return InvalidArgument("two-bone IK: the pose has " + std::to_string(pose->num_joints()) + " joints, the skeleton " +
                           std::to_string(n));
  }
  for (int j : {start, mid, end}) {
    if (j < 0 || j >= n) return InvalidArgument("two-bone IK: joint index " + std::to_string(j) + " is out of range");
  }
  if (!ik_internal::IsAncestor(skeleton, start, mid) || !ik_internal::IsAncestor(skeleton, mid, end)) {
    return InvalidArgument("two-bone IK: joints " + std::to_string(start) + ", " + std::to_string(mid) + ", " +
                           std::to_string(end) + " are not an ancestor chain (start above mid above end)");
  }
  job.start_joint = ik_internal::ModelTransformOf(skeleton, *pose, start);
  job.mid_joint = ik_internal::ModelTransformOf(skeleton, *pose, mid);
  job.end_joint = ik_internal::ModelTransformOf(skeleton, *pose, end);
  TwoBoneIkResult local_result;
  TwoBoneIkResult* r = result != nullptr ? result : &local_result;
  RIGSOLVE_RETURN_IF_ERROR(job.Run(r));
  if (job.weight == 0) return Status::Ok();  // bit-for-bit unchanged
  Eigen::Quaterniond& qs = pose->local[start].rotation;
  Eigen::Quaterniond& qm = pose->local[mid].rotation;
  qs = (qs * r->start_correction).normalized();
  qm = (qm * r->mid_correction).normalized();
  return Status::Ok();
}

}  // namespace rigsolve
