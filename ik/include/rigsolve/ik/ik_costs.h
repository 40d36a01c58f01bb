// IK residuals as public Ceres cost functions over an IkRig's parameter vector: the same residuals,
// weighting and regularisation as IkSolver (ik_solver.h), so that a caller can assemble its own
// ceres::Problem from them, next to terms of its own.
//
//   std::vector<double> x = rig.RestParams();              // ONE parameter block, rig.num_params() values
//   IkTarget hand = IkTarget::Position(rig.FindEffector("hand"), Eigen::Vector3d(0.4, 1.2, 0.3));
//   ceres::Problem problem;                                // takes ownership of the cost functions
//   problem.AddResidualBlock(MakeIkTargetCost(rig, hand).value().release(), nullptr, x.data());
//   problem.AddResidualBlock(MakeRestPriorCost(rig, 1e-4).value().release(), nullptr, x.data());
//   SetIkBounds(rig, x.data(), &problem);                  // the joint limits as box bounds
//   ceres::Solver::Options options;
//   options.linear_solver_type = ceres::DENSE_QR;          // small problem (Debian defaults to sparse)
//   ceres::Solver::Summary summary;
//   ceres::Solve(options, &problem, &summary);
//   Pose pose = RestPose(rig.skeleton());
//   rig.ParamsToPose<double>(x.data(), &pose);             // within limits: x stayed in its box
//
// Parameters: x is the rig's parameter vector in the layout ik_rig.h documents (per free joint its
// model's parameters in skeleton order, then the root translation). Every cost has exactly one
// parameter block of rig.num_params() doubles.
//
// Residuals of one target (IkTargetResidual), in model space, each scaled by sqrt(weight): IkSolver's
// residual rows (ik_solver.h, "The problem"), whose built-in evaluation calls the same IkFrameResidual
// below. p is the effector point, q the effector joint's model rotation (its column-normalised linear
// part as a unit quaternion), p* and q* the target's position and orientation:
//   position      p - p*                                          3 rows, metres: |r| = position error
//   orientation   2 vec(d), d = q*⁻¹ q with w >= 0                3 rows: |r| = 2 sin(angle / 2)
//   pose          position rows, then orientation rows            6 rows
//   aim           dir - unit(p* - p), dir = unit(q axis)          3 rows: |r| = 2 sin(angle / 2)
//                 with `up`: unit(q up ⊥ dir) - unit((pole - p) ⊥ dir)    3 more rows
//   pole          unit((b - a) × (p - a)) - unit((pole - a) × (p - a))    3 rows, a and b the origins of
//                 the effector joint's grandparent and parent: |r| = 2 sin(angle between the planes / 2)
// where a normalisation would divide by (almost) zero (the point on the aim target, a degenerate plane)
// the rows are zero, as in the solver. For weight > 0, EvaluateTargets' errors follow from the rows:
// a position or pose target's position error is |r| / sqrt(weight) of its position rows, and the
// orientation error of orientation, pose, aim (its first three rows) and pole targets is
// 2 asin(|r| / (2 sqrt(weight))). (An aim's position error, the point's distance from the aim ray, is
// not a function of its rows.)
//
// Priors (IkParamPriorResidual): r_i = sqrt(w_i) (x_i - c_i), one row per parameter. MakeRestPriorCost
// is IkSolver's regularisation with previous_weight = 0: w_i = rest_weight + the joint's stiffness for
// rotation parameters, rest_weight for the root translation, c = rig.RestParams(). A pull towards the
// previous frame is MakeParamPriorCost(n, weights, previous parameters).
//
// Non-free values. Translations, scales and the rotations of locked joints come from a base pose
// (`base`; null means the skeleton's rest pose), read at every evaluation, so a caller may change its
// values between solves. Lifetimes: the rig (and its skeleton) and the base pose must outlive every
// cost function made from them. Failures: the factories return a Result, kInvalidArgument (with
// ValidateTargets' message naming the target, or naming the bad size or weight) on bad input.
// Derivatives: ceres::DynamicAutoDiffCostFunction with kIkCostStride derivatives per pass; the FK
// runs over the effector's ancestor chain only.
#pragma once

#include <ceres/ceres.h>

#include <memory>
#include <span>
#include <vector>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

inline constexpr int kIkCostStride = 8;  // Jet width of the autodiff passes (n / 8 passes per evaluation)

// Residual rows of a target: 6 for pose and for aim with a non-zero `up`, else 3.
int IkTargetResidualCount(const IkTarget& target);

// The rows above (IkTargetResidualCount(t), scaled by sqrt(t.weight)) from the effector's frame, all
// in model space: p the effector point, q the effector joint's unit model rotation, a and b the
// grandparent's and the parent's origins (read by pole targets only). T may be a ceres::Jet.
template <typename T>
void IkFrameResidual(const IkTarget& t, const Vector3<T>& p, const Quaternion<T>& q, const Vector3<T>& a,
                     const Vector3<T>& b, T* r);

// One target as a Ceres functor over the rig's parameter block. Expects a target that passes
// ValidateTargets (MakeIkTargetCost checks) and, when not null, a base pose with the skeleton's joint
// count; keeps pointers to rig and base.
class IkTargetResidual {
 public:
  IkTargetResidual(const IkRig& rig, const IkTarget& target, const Pose* base = nullptr);

  int num_residuals() const { return IkTargetResidualCount(target_); }
  const IkTarget& target() const { return target_; }

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const;

 private:
  const IkRig* rig_;
  IkTarget target_;
  const Pose* base_;
  std::vector<int> chain_;  // the effector joint and its ancestors, root first
};

// r_i = sqrt(w_i) (x_i - c_i) over the rig's parameter block (weights >= 0, one per parameter).
class IkParamPriorResidual {
 public:
  IkParamPriorResidual(std::span<const double> weights, std::span<const double> centers);

  int num_residuals() const { return static_cast<int>(centers_.size()); }

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const {
    const T* x = parameters[0];
    for (size_t i = 0; i < centers_.size(); ++i) residuals[i] = T(sqrt_weights_[i]) * (x[i] - T(centers_[i]));
    return true;
  }

 private:
  std::vector<double> sqrt_weights_, centers_;
};

// Owned cost functions for Problem::AddResidualBlock (release() hands them over).
Result<std::unique_ptr<ceres::CostFunction>> MakeIkTargetCost(const IkRig& rig, const IkTarget& target,
                                                              const Pose* base = nullptr);
// IkSolver's rest regularisation (above); fails when rest_weight is negative or not finite.
Result<std::unique_ptr<ceres::CostFunction>> MakeRestPriorCost(const IkRig& rig, double rest_weight);
// Any per-parameter prior; fails when the sizes differ or differ from num_params, or a weight is
// negative or not finite, or a centre is not finite.
Result<std::unique_ptr<ceres::CostFunction>> MakeParamPriorCost(int num_params, std::span<const double> weights,
                                                                std::span<const double> centers);

// The rig's box bounds (its joint limits) on parameter block x of `problem`; infinite bounds are left
// unset. x must already be a parameter block of `problem`.
void SetIkBounds(const IkRig& rig, double* x, ceres::Problem* problem);

// ---------------------------------------------------------------------------------------------------
// Implementation of the templates.

namespace internal {

template <typename T>
bool IkNormalize(const Vector3<T>& v, Vector3<T>* out) {
  using std::sqrt;
  const T n2 = v.squaredNorm();
  if (n2 < T(1e-24)) return false;
  *out = v / sqrt(n2);
  return true;
}

// Unit vector of v with the component along unit `dir` removed; false when it vanishes.
template <typename T>
bool IkPerpendicular(const Vector3<T>& v, const Vector3<T>& dir, Vector3<T>* out) {
  return IkNormalize<T>(Vector3<T>(v - dir * dir.dot(v)), out);
}

// Aim and pole rows, unweighted (zero where a normalisation fails).
template <typename T>
void IkGeometricRows(const IkTarget& t, const Vector3<T>& p, const Quaternion<T>& q, const Vector3<T>& a,
                     const Vector3<T>& b, T* r) {
  if (t.type == IkTargetType::kAim) {
    Vector3<T> dir, u;
    if (!IkNormalize<T>(Vector3<T>(q * t.axis.cast<T>()), &dir)) return;
    if (!IkNormalize<T>(Vector3<T>(t.position.cast<T>() - p), &u)) return;  // the point sits on the target
    for (int i = 0; i < 3; ++i) r[i] = dir[i] - u[i];
    if (t.up.squaredNorm() > 0) {
      Vector3<T> up, pole;
      if (!IkPerpendicular<T>(Vector3<T>(q * t.up.cast<T>()), dir, &up)) return;
      if (!IkPerpendicular<T>(Vector3<T>(t.pole.cast<T>() - p), dir, &pole)) return;
      for (int i = 0; i < 3; ++i) r[3 + i] = up[i] - pole[i];
    }
  } else if (t.type == IkTargetType::kPole) {
    Vector3<T> limb, wanted;
    if (!IkNormalize<T>(Vector3<T>((b - a).cross(p - a)), &limb)) return;
    if (!IkNormalize<T>(Vector3<T>((t.pole.cast<T>() - a).cross(p - a)), &wanted)) return;
    for (int i = 0; i < 3; ++i) r[i] = limb[i] - wanted[i];
  }
}

}  // namespace internal

template <typename T>
void IkFrameResidual(const IkTarget& t, const Vector3<T>& p, const Quaternion<T>& q, const Vector3<T>& a,
                     const Vector3<T>& b, T* r) {
  using std::sqrt;
  const int rows = IkTargetResidualCount(t);
  for (int i = 0; i < rows; ++i) r[i] = T(0);
  const double sw = sqrt(t.weight);
  int orow = -1;  // first orientation row
  if (t.type == IkTargetType::kPosition || t.type == IkTargetType::kPose) {
    for (int i = 0; i < 3; ++i) r[i] = T(sw) * (p[i] - T(t.position[i]));
    if (t.type == IkTargetType::kPose) orow = 3;
  }
  if (t.type == IkTargetType::kOrientation) orow = 0;
  if (orow >= 0) {
    Quaternion<T> d = t.orientation.normalized().conjugate().template cast<T>() * q;
    if (d.w() < T(0)) d.coeffs() = -d.coeffs();  // the shorter way round
    for (int i = 0; i < 3; ++i) r[orow + i] = T(sw * 2) * d.vec()[i];
  } else if (t.type == IkTargetType::kAim || t.type == IkTargetType::kPole) {
    internal::IkGeometricRows<T>(t, p, q, a, b, r);
    for (int i = 0; i < rows; ++i) r[i] *= T(sw);
  }
}

template <typename T>
bool IkTargetResidual::operator()(T const* const* parameters, T* residuals) const {
  const T* x = parameters[0];
  const Skeleton& s = rig_->skeleton();
  const int root = rig_->translated_root();
  // Model transforms along the chain (parent(j) < j and chain_ is root first, so each parent is ready).
  std::vector<Affine3<T>> model(chain_.size());
  Vector3<T> a = Vector3<T>::Zero(), b = Vector3<T>::Zero();
  const int n = static_cast<int>(chain_.size());
  for (int c = 0; c < n; ++c) {
    const int j = chain_[c];
    const Transform<double>& base = base_ != nullptr ? base_->local[j] : s.rest_local(j);
    Transform<T> local = base.cast<T>();
    // As IkRig::ParamsToPose: free joints rest * Δ(x), the translating root rest + t.
    if (rig_->param_offset(j) >= 0) {
      local.rotation = s.rest_local(j).rotation.template cast<T>() * rig_->JointDelta<T>(j, x + rig_->param_offset(j));
    }
    if (j == root) {
      const T* t = x + rig_->translation_offset();
      local.translation = s.rest_local(j).translation.template cast<T>() + Vector3<T>(t[0], t[1], t[2]);
    }
    model[c] = c == 0 ? local.ToAffine() : Affine3<T>(model[c - 1] * local.ToAffine());
    if (c == n - 3) a = model[c].translation();
    if (c == n - 2) b = model[c].translation();
  }
  const Affine3<T>& m = model.back();
  const Vector3<T> p = m * rig_->effector(target_.effector).offset.cast<T>();
  const Matrix3<T> rotation = m.linear().colwise().normalized();
  const Quaternion<T> q = Quaternion<T>(rotation).normalized();
  IkFrameResidual<T>(target_, p, q, a, b, residuals);
  return true;
}

}  // namespace rigsolve
