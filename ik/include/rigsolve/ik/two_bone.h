// Analytic two-bone IK: the start (hip, shoulder) and middle (knee, elbow) joint rotations that put the
// end of a three-joint limb on a target, with the limb's swivel set by a pole vector.
//
//   // From model-space transforms you already have (e.g. after sampling an animation):
//   TwoBoneIkJob job;
//   job.start_joint = model[hip];  job.mid_joint = model[knee];  job.end_joint = model[ankle];
//   job.target = foot_target;                     // model space
//   job.pole_vector = Vector3d(0, 0, 1);          // model space: the knee bends towards +z
//   job.mid_axis = Vector3d::UnitX();             // knee's hinge axis, knee local space
//   job.soften = 0.05;                            // ease into the last 5 % of the reach
//   TwoBoneIkResult r;
//   RIGSOLVE_RETURN_IF_ERROR(job.Run(&r));
//   pose.local[hip].rotation = pose.local[hip].rotation * r.start_correction;
//   pose.local[knee].rotation = pose.local[knee].rotation * r.mid_correction;
//   // Or in one call on a Pose (computes the model transforms, multiplies the corrections on):
//   RIGSOLVE_RETURN_IF_ERROR(ApplyTwoBoneIk(skeleton, hip, knee, ankle, job, &pose, &r));
//
// Spaces. Joint transforms, target and pole vector are in model space; mid_axis and end_offset are in
// the middle and end joints' local spaces; the two corrections are local-space rotations, to be
// multiplied on the right of the joints' local rotations (local' = local * correction). The start must
// be an ancestor of the middle joint and the middle an ancestor of the end; they need not be direct
// parents (joints in between keep their local transforms and move rigidly).
//
// The solution, exactly (no iteration):
//   - The middle joint turns about its hinge axis a (mid_axis in model space) by the angle θ that makes
//     |end − start| equal the wanted distance D. With u = mid − start and v = end − mid,
//     |u + R(a, θ) v|² = K + B cos(θ − φ) for constants K, B, φ, so any axis works, not only one
//     perpendicular to the limb; the reach is [d_min, d_max] = [√(K − B), √(K + B)]. Of the two
//     angles that give D, the job takes the one from which a *positive* rotation about mid_axis opens
//     the limb (for a bent limb, mid_axis = normalise((start − mid) × (end − mid)) in the middle joint's
//     local space keeps its current bending side; ozz-animation uses the same convention).
//   - The start joint then turns the end onto the start→target line (the shortest rotation), and swivels
//     about that line so that the middle joint lies in the plane through the start joint spanned by
//     start→target and pole_vector, on the pole vector's side; then by twist_angle about the line.
//   - D is the target distance, softened near full extension when soften > 0 (below), and clamped to
//     [d_min, d_max]: an unreachable target leaves the limb at full reach (straight, for an axis
//     perpendicular to the bones) pointing at the target, reached = false, never NaN.
//   - weight < 1 slerps both corrections from the identity (weight 0: identities, the pose unchanged).
//
// Soften: with s = soften and L = d_max, targets nearer than (1 − s) L are reached exactly; farther
// ones are followed at D = (1 − s) L + s L (1 − exp(−(|target − start| − (1 − s) L) / (s L))), which
// joins the exact solution with matching slope and approaches full reach only asymptotically, so the
// knee does not snap straight as the target recedes. D grows monotonically with the target distance and
// shrinks monotonically as soften grows. soften = 0 turns it off.
//
// Assumptions: model transforms are rigid up to a uniform scale (a joint's own scale may be anything;
// its parents' must be conformal for a local correction to act as the model-space rotation it stands
// for), with positive determinant (no mirroring). Joint limits are not applied (see ccd.h or
// ik_solver.h for limited chains).
//
// Cost: about a hundred flops and a handful of trigonometric calls; no allocation; Run() is const and
// thread-safe.
#pragma once

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

struct TwoBoneIkResult {
  // Joint local-space corrections: local' = local * correction. Unit, w >= 0.
  Eigen::Quaterniond start_correction = Eigen::Quaterniond::Identity();
  Eigen::Quaterniond mid_correction = Eigen::Quaterniond::Identity();
  // Whether the corrected end lands on the target (to 1e-9 of the limb's reach d_max): false when the
  // target is out of reach, inside the minimum reach, softened away (soften > 0 near full extension),
  // or weight < 1.
  bool reached = false;
};

struct TwoBoneIkJob {
  // Model-space transforms of the three joints (joint space to model space).
  Affine3<double> start_joint = Affine3<double>::Identity();
  Affine3<double> mid_joint = Affine3<double>::Identity();
  Affine3<double> end_joint = Affine3<double>::Identity();
  // The point that reaches the target, in the end joint's local space (default: its origin).
  Eigen::Vector3d end_offset = Eigen::Vector3d::Zero();

  // Where the end should go, model space (metres).
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  // Direction the middle joint should point to, model space; any non-zero length.
  Eigen::Vector3d pole_vector = Eigen::Vector3d::UnitY();
  // Middle joint's hinge axis, middle joint local space; any non-zero length. A positive rotation about
  // it opens (straightens) the limb.
  Eigen::Vector3d mid_axis = Eigen::Vector3d::UnitZ();
  // Extra swivel of the limb about the start→target line after the pole alignment, radians.
  double twist_angle = 0;
  // In [0, 1]: the fraction of the full reach over which the end eases towards full extension (0: off).
  double soften = 0;
  // In [0, 1]: blend from no correction (0) to the full one (1).
  double weight = 1;

  // Fails (kInvalidArgument, with a message) when: any input holds NaN/Inf; weight or soften is outside
  // [0, 1]; mid_axis or pole_vector is zero; a joint transform's linear part is singular or mirrored;
  // a bone (start→mid, mid→end point) has zero length (below 1e-9 of the limb's length, or 1e-12 m);
  // mid_axis is parallel to a bone (the hinge cannot bend the limb); the target coincides with the
  // start joint; pole_vector is parallel to the start→target line (the swivel plane is undefined; the
  // limb also flips as the pole crosses that line, so keep it well away).
  Status Validate() const;
  // Validates, then writes the corrections. result must not be null.
  Status Run(TwoBoneIkResult* result) const;
};

// Runs `job` on a pose in place: the joint transforms job.start_joint/mid_joint/end_joint are replaced by
// the model-space transforms of `pose` for joints start, mid and end (computed by walking each joint's
// ancestors: no allocation), and the corrections are multiplied onto pose->local[start].rotation and
// pose->local[mid].rotation. Fails, leaving the pose untouched, when pose->num_joints() differs from the
// skeleton's, an index is out of range, start is not an ancestor of mid or mid of end, or the job fails
// Validate(). result may be null.
Status ApplyTwoBoneIk(const Skeleton& skeleton, int start, int mid, int end, TwoBoneIkJob job, Pose* pose,
                      TwoBoneIkResult* result = nullptr);

}  // namespace rigsolve
