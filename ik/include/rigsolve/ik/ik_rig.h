// IkRig: which joints an IK solve may move, how (joint models with exact limits), and where its
// effectors sit, layered on a Skeleton. It also owns the parameterisation every solver shares.
//
//   IkRigDesc desc = IkRigDesc::AllLocked(skeleton);
//   desc.joints[shoulder] = JointModel::Ball();
//   desc.joints[elbow] = JointModel::Hinge(Vector3d::UnitZ(), 0.0, 2.6);   // radians
//   desc.effectors.push_back({"hand", wrist, Vector3d(0, 0.1, 0)});       // offset in the wrist's frame
//   Result<IkRig> rig = IkRig::Build(skeleton, desc);                      // or IkRigFromJson (ik_rig_json.h)
//   std::vector<double> x = rig->RestParams();                             // rig->num_params() values
//   Pose pose = RestPose(skeleton);
//   rig->ParamsToPose<double>(x.data(), &pose);
//
// Spaces: a joint model acts on the joint's *local* rotation relative to its rest rotation:
//   local.rotation = rest_local.rotation * Δ(params),
// so axes are in the joint's local frame as it sits at rest (its children's offsets are in that frame).
// One joint (IkRigDesc::translation_joint, the root by default) may also translate:
// local.translation = rest_local.translation + t, t in its parent's space.
//
// Parameters per joint, in skeleton order (the layout every solver uses):
//   locked       0
//   hinge        1  θ in [min, max]  (a box bound)                         Δ = exp(θ axis)
//   euler        3  angles in [min, max] per axis (box bounds), order "XYZ" etc.: Δ = R_1(θ1) R_2(θ2) R_3(θ3)
//   ball         3  rotation vector v (unbounded)                           Δ = exp(v)
//   swing_twist  3  twist τ in [min, max] (box) and an unbounded 2-vector (x, y) mapped smoothly into the
//                   elliptical cone: swing = (sy x, sz y) tanh(r) / r, r = |(x, y)|, so every parameter
//                   value is within the cone;                               Δ = exp(swing) exp(τ axis)
//   root translation (when root_translates) 3, unbounded, after the root's rotation parameters.
// Every parameter vector within the box bounds gives a pose within every limit: limits hold exactly.
#pragma once

#include <limits>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/quaternion.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

enum class JointType { kLocked, kHinge, kEuler, kBall, kSwingTwist };
const char* JointTypeName(JointType type);  // "locked", "hinge", "euler", "ball", "swing_twist"

struct JointModel {
  JointType type = JointType::kLocked;
  // Hinge axis or twist axis, unit, in the joint's rest-local frame.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  // Hinge angle or twist range, radians, min <= 0 <= max is not required (rest may lie outside).
  double min_angle = 0, max_angle = 0;
  // Swing cone half-angles (radians, in (0, pi)) about the two axes perpendicular to `axis`:
  // swing_y about SwingAxes().first, swing_z about SwingAxes().second.
  double swing_y = 0, swing_z = 0;
  // Euler: axis order as three of 'X', 'Y', 'Z' (e.g. "XYZ", "ZXY"), and per-axis ranges (radians).
  std::string euler_order = "XYZ";
  Eigen::Vector3d euler_min = Eigen::Vector3d::Zero(), euler_max = Eigen::Vector3d::Zero();
  // Weight on moving the joint away from rest, added to the solver's rest regularisation (>= 0).
  double stiffness = 0;

  static JointModel Locked();
  static JointModel Ball(double stiffness = 0);
  static JointModel Hinge(const Eigen::Vector3d& axis, double min_angle, double max_angle);
  static JointModel SwingTwist(const Eigen::Vector3d& twist_axis, double twist_min, double twist_max, double swing_y,
                               double swing_z);
  static JointModel Euler(const std::string& order, const Eigen::Vector3d& min, const Eigen::Vector3d& max);

  int num_params() const;
  // The two unit axes perpendicular to `axis` that the swing half-angles refer to (a fixed, documented
  // choice: e1 = normalise(axis x ref) with ref the coordinate axis least aligned with `axis`, e2 = axis x e1).
  std::pair<Eigen::Vector3d, Eigen::Vector3d> SwingAxes() const;
};

// A named point on a joint that targets refer to.
struct Effector {
  std::string name;
  int joint = -1;                                      // skeleton joint index
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();    // in the joint's frame (its local space)
};

struct IkRigDesc {
  std::vector<JointModel> joints;  // one per skeleton joint (skeleton order)
  // Whether `translation_joint` (default joint 0, the first root; for a glTF skeleton often the hips)
  // may translate in its parent's space.
  bool root_translates = false;
  int translation_joint = 0;
  std::vector<Effector> effectors;

  static IkRigDesc AllLocked(const Skeleton& skeleton);
};

// Immutable after Build: one rig may be shared, read-only, by solvers on any number of threads.
class IkRig {
 public:
  // Fails (kInvalidArgument, naming the joint or effector) when: joints.size() differs from the
  // skeleton's; an axis is zero or not finite; min > max for a hinge, twist or Euler axis; a swing
  // half-angle is not in (0, pi); an Euler order is not three of X, Y, Z with no two neighbours equal;
  // translation_joint is out of range while root_translates;
  // a stiffness is negative or not finite; no joint is free and the root does not translate; an effector
  // name is empty or repeated, its joint is out of range, or its offset is not finite.
  static Result<IkRig> Build(const Skeleton& skeleton, IkRigDesc desc);

  const Skeleton& skeleton() const { return *skeleton_; }
  const IkRigDesc& desc() const { return desc_; }
  const JointModel& joint(int j) const { return desc_.joints[j]; }
  int num_params() const { return num_params_; }
  // First parameter of joint j (its rotation parameters; -1 when locked), and of the root translation
  // (-1 when no joint translates); translated_root() is desc().translation_joint or -1.
  int param_offset(int j) const { return param_offset_[j]; }
  int translation_offset() const { return translation_offset_; }
  int translated_root() const { return translated_root_; }
  // Box bounds per parameter (-inf / +inf where unbounded).
  std::span<const double> lower_bounds() const { return lower_; }
  std::span<const double> upper_bounds() const { return upper_; }
  int FindEffector(const std::string& name) const;  // -1 when absent
  const Effector& effector(int e) const { return desc_.effectors[e]; }
  int num_effectors() const { return static_cast<int>(desc_.effectors.size()); }

  // Parameters of the rest pose (each joint's Δ = identity, projected into its limits when the rest
  // lies outside them), and of the middle of every range (hinge and Euler mid-angles, twist mid, zero
  // swing; ball joints at rest).
  std::vector<double> RestParams() const;
  std::vector<double> MidRangeParams() const;

  // Writes the free joints' local rotations (and the root translation) for parameters x into pose;
  // other joints keep pose's values. T may be a ceres::Jet. pose must have skeleton().num_joints() joints.
  template <typename T>
  void ParamsToPose(const T* x, PoseT<T>* pose) const;
  // Joint j's rotation relative to its rest rotation, Δ, for its joint(j).num_params() parameters at p
  // (identity for a locked joint): local rotation = rest_local(j).rotation * Δ. T may be a ceres::Jet.
  template <typename T>
  Quaternion<T> JointDelta(int j, const T* p) const;

  // The parameters within limits whose pose is nearest to `pose` joint by joint (limits clamp; a ball
  // takes the exact rotation; swing-twist splits swing from twist about its axis). Writes num_params().
  void PoseToParams(const Pose& pose, double* x) const;
  // The same for one joint's local rotation: writes joint(j).num_params() values at x.
  void RotationToParams(int j, const Eigen::Quaterniond& local_rotation, double* x) const;

 private:
  const Skeleton* skeleton_ = nullptr;  // not owned: the skeleton must outlive the rig
  IkRigDesc desc_;
  int num_params_ = 0;
  std::vector<int> param_offset_;
  int translation_offset_ = -1;
  int translated_root_ = -1;
  std::vector<double> lower_, upper_;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> swing_axes_;
};

// ---------------------------------------------------------------------------------------------------
// Implementation of the template.

namespace internal {

template <typename T>
Quaternion<T> AxisAngle(const Eigen::Vector3d& axis, const T& angle) {
  using std::cos; using std::sin;
  const T h = angle * T(0.5);
  const T s = sin(h);
  return Quaternion<T>(cos(h), T(axis.x()) * s, T(axis.y()) * s, T(axis.z()) * s);
}

// tanh(r) / r, Jet-safe at r = 0.
template <typename T>
T TanhOverR(const T& r2) {
  using std::sqrt; using std::tanh;
  if (r2 < T(1e-12)) return T(1) - r2 / T(3);
  const T r = sqrt(r2);
  return tanh(r) / r;
}

inline Eigen::Vector3d EulerAxis(char c) {
  return c == 'X' ? Eigen::Vector3d::UnitX() : c == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
}

}  // namespace internal

template <typename T>
Quaternion<T> IkRig::JointDelta(int j, const T* p) const {
  const JointModel& m = desc_.joints[j];
  switch (m.type) {
    case JointType::kHinge: return internal::AxisAngle<T>(m.axis, p[0]);
    case JointType::kEuler:
      return internal::AxisAngle<T>(internal::EulerAxis(m.euler_order[0]), p[0]) *
             internal::AxisAngle<T>(internal::EulerAxis(m.euler_order[1]), p[1]) *
             internal::AxisAngle<T>(internal::EulerAxis(m.euler_order[2]), p[2]);
    case JointType::kBall: return AngleAxisToQuaternion<T>(Vector3<T>(p[0], p[1], p[2]));
    case JointType::kSwingTwist: {
      const auto& [e1, e2] = swing_axes_[j];
      const T k = internal::TanhOverR<T>(p[1] * p[1] + p[2] * p[2]);
      const Vector3<T> swing = e1.cast<T>() * (T(m.swing_y) * p[1] * k) + e2.cast<T>() * (T(m.swing_z) * p[2] * k);
      return AngleAxisToQuaternion<T>(swing) * internal::AxisAngle<T>(m.axis, p[0]);
    }
    case JointType::kLocked: break;
  }
  return Quaternion<T>::Identity();
}

template <typename T>
void IkRig::ParamsToPose(const T* x, PoseT<T>* pose) const {
  const int n = skeleton_->num_joints();
  for (int j = 0; j < n; ++j) {
    if (desc_.joints[j].type == JointType::kLocked) continue;
    pose->local[j].rotation = skeleton_->rest_local(j).rotation.template cast<T>() * JointDelta<T>(j, x + param_offset_[j]);
  }
  if (translation_offset_ >= 0) {
    const T* t = x + translation_offset_;
    pose->local[translated_root_].translation =
        skeleton_->rest_local(translated_root_).translation.template cast<T>() + Vector3<T>(t[0], t[1], t[2]);
  }
}

}  // namespace rigsolve
