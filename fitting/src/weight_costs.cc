// The simplex manifold and the weight residuals' constructors (weight_costs.h).
#include "rigsolve/fitting/weight_costs.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace rigsolve {

SimplexManifold::SimplexManifold(int size) : size_(size), sphere_(size) {}

bool SimplexManifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  const Eigen::Map<const Eigen::VectorXd> w(x, size_);
  const Eigen::VectorXd u = w.cwiseMax(0.0).cwiseSqrt();
  Eigen::VectorXd moved(size_);
  if (!sphere_.Plus(u.data(), delta, moved.data())) return false;
  Eigen::Map<Eigen::VectorXd>(x_plus_delta, size_) = moved.cwiseAbs2();
  return true;
}

bool SimplexManifold::PlusJacobian(const double* x, double* jacobian) const {
  const Eigen::Map<const Eigen::VectorXd> w(x, size_);
  const Eigen::VectorXd u = w.cwiseMax(0.0).cwiseSqrt();
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor sphere_jac(size_, size_ - 1);
  if (!sphere_.PlusJacobian(u.data(), sphere_jac.data())) return false;
  // d (u ∘ u) = 2 diag(u) du.
  Eigen::Map<RowMajor>(jacobian, size_, size_ - 1) = 2.0 * u.asDiagonal() * sphere_jac;
  return true;
}

bool SimplexManifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  const Eigen::VectorXd uy = Eigen::Map<const Eigen::VectorXd>(y, size_).cwiseMax(0.0).cwiseSqrt();
  const Eigen::VectorXd ux = Eigen::Map<const Eigen::VectorXd>(x, size_).cwiseMax(0.0).cwiseSqrt();
  return sphere_.Minus(uy.data(), ux.data(), y_minus_x);
}

bool SimplexManifold::MinusJacobian(const double* x, double* jacobian) const {
  const Eigen::VectorXd u = Eigen::Map<const Eigen::VectorXd>(x, size_).cwiseMax(0.0).cwiseSqrt();
  if (!(u.minCoeff() > 0)) return false;  // d sqrt(w) / dw is unbounded at a zero weight
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor sphere_jac(size_ - 1, size_);
  if (!sphere_.MinusJacobian(u.data(), sphere_jac.data())) return false;
  Eigen::Map<RowMajor>(jacobian, size_ - 1, size_) = sphere_jac * (0.5 * u.cwiseInverse()).asDiagonal();
  return true;
}

namespace {

Status CheckCommon(std::span<const int> joints, size_t num_joints, size_t frames, std::span<const double> observed,
                   double confidence) {
  if (joints.empty()) return InvalidArgument("WeightVertexResidual: no joints");
  for (int j : joints) {
    if (j < 0 || static_cast<size_t>(j) >= num_joints) {
      return InvalidArgument("WeightVertexResidual: joint " + std::to_string(j) + " is not below the joint count (" +
                             std::to_string(num_joints) + ")");
    }
  }
  if (observed.size() != 3 * frames) {
    return InvalidArgument("WeightVertexResidual: " + std::to_string(observed.size()) + " observed values for " +
                           std::to_string(frames) + " frames (expected 3 per frame)");
  }
  if (!std::isfinite(confidence) || confidence < 0) {
    return InvalidArgument("WeightVertexResidual: confidence is not a finite value >= 0");
  }
  return Status::Ok();
}

}  // namespace

Result<WeightVertexResidual> WeightVertexResidual::Lbs(std::span<const std::vector<Affine3<double>>> skinning,
                                                       std::span<const int> joints, const Eigen::Vector3d& rest,
                                                       std::span<const double> observed, double confidence) {
  size_t num_joints = skinning.empty() ? 0 : skinning[0].size();
  for (const auto& frame : skinning) num_joints = std::min(num_joints, frame.size());
  RIGSOLVE_RETURN_IF_ERROR(CheckCommon(joints, num_joints, skinning.size(), observed, confidence));
  WeightVertexResidual r;
  r.method_ = SkinningMethod::kLbs;
  r.n_ = static_cast<int>(joints.size());
  r.frames_ = static_cast<int>(skinning.size());
  r.sqrt_c_ = std::sqrt(confidence);
  r.rest_ = rest;
  r.observed_.assign(observed.begin(), observed.end());
  r.trajectories_.resize(3 * r.frames_, r.n_);
  for (int f = 0; f < r.frames_; ++f) {
    for (int i = 0; i < r.n_; ++i) r.trajectories_.block<3, 1>(3 * f, i) = skinning[f][joints[i]] * rest;
  }
  return r;
}

Result<WeightVertexResidual> WeightVertexResidual::Dqs(std::span<const JointRigidStretch<double>> splits,
                                                       int num_joints, std::span<const int> joints,
                                                       const Eigen::Vector3d& rest, std::span<const double> observed,
                                                       double confidence) {
  if (num_joints < 1 || splits.size() % num_joints != 0) {
    return InvalidArgument("WeightVertexResidual: " + std::to_string(splits.size()) +
                           " splits is not a multiple of the joint count (" + std::to_string(num_joints) + ")");
  }
  const size_t frames = splits.size() / num_joints;
  RIGSOLVE_RETURN_IF_ERROR(CheckCommon(joints, num_joints, frames, observed, confidence));
  WeightVertexResidual r;
  r.method_ = SkinningMethod::kDqs;
  r.n_ = static_cast<int>(joints.size());
  r.frames_ = static_cast<int>(frames);
  r.sqrt_c_ = std::sqrt(confidence);
  r.rest_ = rest;
  r.observed_.assign(observed.begin(), observed.end());
  r.splits_.resize(frames * r.n_);
  for (size_t f = 0; f < frames; ++f) {
    for (int i = 0; i < r.n_; ++i) r.splits_[f * r.n_ + i] = splits[f * num_joints + joints[i]];
  }
  return r;
}

ceres::CostFunction* MakeWeightVertexCost(const WeightVertexResidual& residual) {
  auto* cost = new ceres::DynamicAutoDiffCostFunction<WeightVertexResidual, 8>(new WeightVertexResidual(residual));
  cost->AddParameterBlock(residual.num_weights());
  cost->SetNumResiduals(residual.num_residuals());
  return cost;
}

}  // namespace rigsolve
