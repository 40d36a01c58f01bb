// Weight-fit residuals as public Ceres cost functions, and the simplex as a Ceres manifold.
//
//   std::vector<int> joints = {2, 3, 5};                          // the joints of vertex v's weight row
//   Result<WeightVertexResidual> r = WeightVertexResidual::Lbs(skinning, joints, rest.row(v).transpose(),
//                                                              observed_v, /*confidence=*/1.0);
//   std::vector<double> w = {1.0 / 3, 1.0 / 3, 1.0 / 3};          // strictly positive start
//   ceres::Problem problem;
//   problem.AddResidualBlock(MakeWeightVertexCost(*r), nullptr, w.data());
//   problem.SetManifold(w.data(), new SimplexManifold(3));       // w >= 0, Σ w = 1 at every iterate
//   ceres::Solver::Options options;  ceres::Solver::Summary summary;
//   ceres::Solve(options, &problem, &summary);
//
// The residual of one vertex v with rest position p (bind-time model space), over the frames given,
//   r_f = sqrt(c) (skin_f(w) p − o_f)      (3 rows per frame, posed model space)
// where skin_f blends frame f's skinning matrices (model * inverse bind) of the row's joints with weights
// w: LBS Σ_i w_i M_i (so r is linear in w), or DQS (dqs.h, scaled joints through their rigid/stretch
// split, rigid_stretch.h). Pass one frame's matrices and position for a one-frame residual, all of
// them for all frames. The weights are used as given (the manifold keeps them summing to one).
//
// SimplexManifold: the row w of n >= 2 weights is stored as is, and moved as w = u ∘ u with u on the unit
// sphere (ceres::SphereManifold), so every iterate is non-negative and sums to one, and the manifold is
// smooth everywhere: Levenberg-Marquardt's linear model and trust region stay valid, where a projection
// onto the simplex (clipping at zero) would make Plus non-differentiable on the simplex's faces and
// Ceres' steps disagree with the model it solved. The price: d w_i / d u_i = 2 u_i, zero where w_i = 0,
// so a weight at exactly zero can never grow again, and a weight whose optimum is zero approaches it
// slowly (Gauss-Newton halves u_i per step on exact data; with noise, LM's model lacks the curvature
// there), never reaching it. A fit therefore starts from strictly positive weights, and ends on exact
// zeros by solving again without the weights that head for zero (FitWeights' Ceres backend: a start
// mixed with 5 % of the uniform row, then an outer active-set loop; see WeightFitOptions::backend). MinusJacobian divides by sqrt(w): it is defined
// only where every weight is positive (Ceres' solver does not call it).
#pragma once

#include <ceres/ceres.h>

#include <span>
#include <vector>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/skin_mesh.h"  // SkinningMethod

namespace rigsolve {

class SimplexManifold final : public ceres::Manifold {
 public:
  explicit SimplexManifold(int size);  // n >= 2 weights
  int AmbientSize() const override { return size_; }
  int TangentSize() const override { return size_ - 1; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;  // n x (n−1), row-major
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;  // (n−1) x n; every x_i > 0

 private:
  int size_;
  ceres::SphereManifold<ceres::DYNAMIC> sphere_;
};

class WeightVertexResidual {
 public:
  // LBS over skinning[f][joints[i]] for every frame f given. observed: 3F values (x, y, z per frame).
  // Fails (kInvalidArgument) when joints is empty or holds an index outside a frame's matrices, the
  // frames' count differs from observed's, or confidence is negative or not finite.
  static Result<WeightVertexResidual> Lbs(std::span<const std::vector<Affine3<double>>> skinning,
                                          std::span<const int> joints, const Eigen::Vector3d& rest,
                                          std::span<const double> observed, double confidence);
  // DQS over splits: F x num_joints rigid/stretch splits (frame-major, SplitRigidStretch of each
  // skinning matrix). Fails as Lbs, and when splits is not a multiple of num_joints long.
  static Result<WeightVertexResidual> Dqs(std::span<const JointRigidStretch<double>> splits, int num_joints,
                                          std::span<const int> joints, const Eigen::Vector3d& rest,
                                          std::span<const double> observed, double confidence);

  int num_weights() const { return n_; }
  int num_residuals() const { return 3 * frames_; }

  // Residuals r (3F) at weights w (n); T is double or ceres::Jet.
  template <typename T>
  bool Evaluate(const T* w, T* r) const;
  // The form ceres::DynamicAutoDiffCostFunction calls: one parameter block, the weight row.
  template <typename T>
  bool operator()(T const* const* params, T* r) const { return Evaluate(params[0], r); }

 private:
  SkinningMethod method_ = SkinningMethod::kLbs;
  int n_ = 0, frames_ = 0;
  double sqrt_c_ = 1;
  Eigen::Vector3d rest_ = Eigen::Vector3d::Zero();
  std::vector<double> observed_;                  // 3F
  Eigen::MatrixXd trajectories_;                  // LBS: 3F x n, column i = (M_i^f p) over frames
  std::vector<JointRigidStretch<double>> splits_;  // DQS: F x n
};

// A ceres::DynamicAutoDiffCostFunction over the row (one block of num_weights()); the caller owns it
// (or hands it to a ceres::Problem, which then does).
ceres::CostFunction* MakeWeightVertexCost(const WeightVertexResidual& residual);

// ---- Implementation ------------------------------------------------------------------------------------

namespace internal {
template <typename T>
JointRigidStretch<T> CastSplit(const JointRigidStretch<double>& s) {
  JointRigidStretch<T> out;
  out.dq.real = Quaternion<T>(s.dq.real.coeffs().cast<T>());
  out.dq.dual = Quaternion<T>(s.dq.dual.coeffs().cast<T>());
  out.stretch = s.stretch.cast<T>();
  return out;
}
}  // namespace internal

template <typename T>
bool WeightVertexResidual::Evaluate(const T* w, T* r) const {
  const T sc(sqrt_c_);
  if (method_ == SkinningMethod::kLbs) {
    // Σ_i w_i (M_i p) equals LbsPoint's (Σ_i w_i M_i) p; the products are precomputed.
    for (int row = 0; row < 3 * frames_; ++row) {
      T s(-observed_[row]);
      for (int i = 0; i < n_; ++i) s += w[i] * trajectories_(row, i);
      r[row] = sc * s;
    }
    return true;
  }
  std::vector<JointRigidStretch<T>> split(n_);
  std::vector<uint16_t> index(n_);
  for (int i = 0; i < n_; ++i) index[i] = static_cast<uint16_t>(i);
  const Vector3<T> p = rest_.cast<T>();
  for (int f = 0; f < frames_; ++f) {
    for (int i = 0; i < n_; ++i) split[i] = internal::CastSplit<T>(splits_[static_cast<size_t>(f) * n_ + i]);
    const Vector3<T> q = ApplyPoint(DqsVertexTransform<T, T>(split, index.data(), w, n_), p);
    for (int a = 0; a < 3; ++a) r[3 * f + a] = sc * (q(a) - T(observed_[3 * f + a]));
  }
  return true;
}

}  // namespace rigsolve
