// Analytic aim (look-at) IK for one joint: the rotation that points a joint-frame axis at a target,
// optionally from an offset origin (the eyes, a gun barrel), with an up axis turned towards a pole vector.
//
//   AimIkJob job;
//   job.joint = model[head];                      // model space
//   job.target = Vector3d(0, 1.6, 2);             // model space
//   job.forward = Vector3d::UnitZ();              // head local space: the face looks along +z
//   job.up = Vector3d::UnitY();                   // head local space
//   job.pole_vector = Vector3d::UnitY();          // model space: keep the head upright
//   job.offset = Vector3d(0, 0.08, 0.09);         // head local space: between the eyes
//   AimIkResult r;
//   RIGSOLVE_RETURN_IF_ERROR(job.Run(&r));
//   pose.local[head].rotation = pose.local[head].rotation * r.correction;
//   // Or in one call on a Pose:
//   RIGSOLVE_RETURN_IF_ERROR(ApplyAimIk(skeleton, head, job, &pose, &r));
//
// Spaces. joint, target and pole_vector are in model space; forward, up and offset are in the joint's
// local space (the frame of its model transform, scale included); the correction is a joint local-space
// rotation multiplied on the right of its local rotation (local' = local * correction), turning the joint
// about its own origin.
//
// The solution, exactly: the aim ray is origin + t forward (t >= 0) in the joint frame, origin = offset.
// The job turns the joint about its origin c so that the ray passes through the target: it takes the
// point q of the ray at the target's distance r = |target − c| from c and applies the shortest rotation
// taking q − c onto target − c. With zero offset, q lies on the forward axis and the axis points exactly
// at the target. Then it swivels about the c→target line so that `up` (projected across that line) points
// towards pole_vector (projected likewise) — with zero offset, the classic look-at: up lies in the
// plane spanned by the aim direction and pole_vector, on the pole's side — and then by twist_angle.
// A target nearer to c than the ray's distance from c (possible only with an offset) cannot be hit:
// the ray passes as close as it can, reached = false. weight < 1 slerps the correction from identity.
//
// Assumptions as for two_bone.h: model transforms rigid up to a uniform scale in the parents, positive
// determinant. Joint limits are not applied.
//
// Cost: a few dozen flops; no allocation; Run() is const and thread-safe.
#pragma once

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

struct AimIkResult {
  // Joint local-space correction: local' = local * correction. Unit, w >= 0.
  Eigen::Quaterniond correction = Eigen::Quaterniond::Identity();
  // Whether the corrected aim ray passes through the target (false for a target too near the joint for
  // the offset ray, or weight < 1).
  bool reached = false;
};

struct AimIkJob {
  // The aiming joint's model-space transform (joint space to model space).
  Affine3<double> joint = Affine3<double>::Identity();
  // The point to aim at, model space (metres).
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  // Axis that should point at the target, joint local space; any non-zero length.
  Eigen::Vector3d forward = Eigen::Vector3d::UnitZ();
  // Origin of the aim ray, joint local space (default: the joint's origin).
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  // Axis turned towards pole_vector, joint local space, not parallel to forward; zero: no up constraint
  // (the shortest rotation that aims).
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  // Direction `up` should point to, model space; any non-zero length (unused when up is zero).
  Eigen::Vector3d pole_vector = Eigen::Vector3d::UnitY();
  // Extra rotation about the joint→target line after the up alignment, radians.
  double twist_angle = 0;
  // In [0, 1]: blend from no correction (0) to the full one (1).
  double weight = 1;

  // Fails (kInvalidArgument, with a message) when: any input holds NaN/Inf; weight is outside [0, 1];
  // forward is zero; up is parallel to forward; the joint transform's linear part is singular or
  // mirrored; the target coincides with the joint's origin; with a non-zero up, pole_vector is zero or
  // parallel to the joint→target line (the up alignment is undefined there and flips across it).
  Status Validate() const;
  // Validates, then writes the correction. result must not be null.
  Status Run(AimIkResult* result) const;
};

// Runs `job` on joint `joint` of a pose in place: job.joint is replaced by the pose's model transform of
// that joint (walking its ancestors: no allocation) and the correction is multiplied onto
// pose->local[joint].rotation. Fails, leaving the pose untouched, when pose->num_joints() differs from
// the skeleton's, the index is out of range, or the job fails Validate(). result may be null.
Status ApplyAimIk(const Skeleton& skeleton, int joint, AimIkJob job, Pose* pose, AimIkResult* result = nullptr);

}  // namespace rigsolve
