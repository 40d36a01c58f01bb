#include "rigsolve/ik/aim.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ik_math.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

constexpr double kParallelSine = 1e-6;

bool Parallel(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return a.normalized().cross(b.normalized()).norm() < kParallelSine;
}

}  // namespace

Status AimIkJob::Validate() const {
  const bool finite = joint.matrix().allFinite() && target.allFinite() && forward.allFinite() && offset.allFinite() &&
                      up.allFinite() && pole_vector.allFinite() && std::isfinite(twist_angle) && std::isfinite(weight);
  if (!finite) return InvalidArgument("aim IK: an input holds NaN or Inf");
  if (!(weight >= 0 && weight <= 1)) return InvalidArgument("aim IK: weight " + std::to_string(weight) + " is outside [0, 1]");
  if (!(forward.norm() > 1e-12)) return InvalidArgument("aim IK: forward is zero");
  const bool has_up = up.norm() > 0;
  if (has_up && Parallel(up, forward)) return InvalidArgument("aim IK: up is parallel to forward");
  if (!ik_internal::UsableLinear(joint.linear())) return InvalidArgument("aim IK: the joint's transform is singular or mirrored");
  const Eigen::Vector3d to_target = target - joint.translation();
  const double scale = joint.linear().colwise().norm().maxCoeff();
  if (!(to_target.norm() > std::max(1e-12, 1e-9 * scale * offset.norm()))) {
    return InvalidArgument("aim IK: the target coincides with the joint's origin");
  }
  if (has_up) {
    if (!(pole_vector.norm() > 1e-12)) return InvalidArgument("aim IK: pole_vector is zero");
    if (Parallel(pole_vector, to_target)) return InvalidArgument("aim IK: pole_vector is parallel to the joint-to-target line");
  }
  return Status::Ok();
}

Status AimIkJob::Run(AimIkResult* result) const {
  if (result == nullptr) return InvalidArgument("aim IK: result is null");
  RIGSOLVE_RETURN_IF_ERROR(Validate());
  *result = AimIkResult();
  if (weight == 0) return Status::Ok();

  // Model-space vectors relative to the joint's origin c.
  const Eigen::Matrix3d& l = joint.linear();
  const Eigen::Vector3d c = joint.translation();
  const Eigen::Vector3d o = l * offset;               // ray origin − c
  const Eigen::Vector3d f = (l * forward).normalized();  // ray direction
  const Eigen::Vector3d p = target - c;
  const double r = p.norm();

  // The ray point at distance r from c: |o + t f|² = r², the larger root, t >= 0.
  const double b = o.dot(f);
  const double disc = b * b - o.squaredNorm() + r * r;  // r² − (ray's distance from c)²
  double t = -b + std::sqrt(std::max(disc, 0.0));
  const bool hit = disc >= 0 && t >= 0;
  t = std::max(t, 0.0);
  const Eigen::Vector3d q = o + t * f;  // non-zero: |q| = r on a hit; otherwise the nearest ray point
  const Eigen::Quaterniond aim = q.norm() > 0 ? ik_internal::MinimalRotation(q, p) : Eigen::Quaterniond::Identity();

  // Swivel about the c→target line: up towards the pole.
  const Eigen::Vector3d axis = p / r;
  double swivel = 0;
  if (up.norm() > 0) {
    const Eigen::Vector3d up_now = aim * (l * up);
    const Eigen::Vector3d up_across = up_now - axis * axis.dot(up_now);
    if (up_across.norm() > 1e-9 * up_now.norm()) swivel = ik_internal::SignedAngleAbout(axis, up_across, pole_vector);
  }
  const Eigen::Quaterniond rotation = ik_internal::AxisAngleRotation(axis, swivel + twist_angle) * aim;

  const Eigen::Quaterniond rj = ik_internal::RotationOf(l);
  Eigen::Quaterniond correction = ik_internal::PositiveW((rj.conjugate() * rotation * rj).normalized());
  if (weight < 1) correction = Slerp(Eigen::Quaterniond::Identity(), correction, weight);
  result->correction = correction;
  result->reached = hit && weight == 1;
  return Status::Ok();
}

Status ApplyAimIk(const Skeleton& skeleton, int joint, AimIkJob job, Pose* pose, AimIkResult* result) {
  if (pose == nullptr) return InvalidArgument("aim IK: pose is null");
  const int n = skeleton.num_joints();
  if (pose->num_joints() != n) {
    return InvalidArgument("aim IK: the pose has " + std::to_string(pose->num_joints()) + " joints, the skeleton " +
                           std::to_string(n));
  }
  if (joint < 0 || joint >= n) return InvalidArgument("aim IK: joint index " + std::to_string(joint) + " is out of range");
  job.joint = ik_internal::ModelTransformOf(skeleton, *pose, joint);
  AimIkResult local_result;
  AimIkResult* r = result != nullptr ? result : &local_result;
  RIGSOLVE_RETURN_IF_ERROR(job.Run(r));
  if (job.weight == 0) return Status::Ok();
  Eigen::Quaterniond& qj = pose->local[joint].rotation;
  qj = (qj * r->correction).normalized();
  return Status::Ok();
}

}  // namespace rigsolve
