#include "transform_fit_ceres.h"

#include <ceres/ceres.h>

#include <cmath>

#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve::fit_internal {
namespace {

// One vertex under its k bones: parameters (quaternion x y z w, translation) per bone, in slot order.
struct BoneVertexResidual {
  Eigen::Vector3d rest, observed;
  double sqrt_confidence = 1;
  std::vector<double> weights;
  bool dqs = false;

  template <typename T>
  bool operator()(T const* const* p, T* residual) const {
    const int k = static_cast<int>(weights.size());
    std::vector<Affine3<T>> m(k);
    std::vector<JointRigidStretch<T>> split(dqs ? k : 0);
    std::vector<uint16_t> index(k);
    for (int i = 0; i < k; ++i) {
      const T* q = p[2 * i];
      const T* t = p[2 * i + 1];
      const Quaternion<T> rotation(q[3], q[0], q[1], q[2]);
      const Vector3<T> translation(t[0], t[1], t[2]);
      m[i].linear() = rotation.toRotationMatrix();
      m[i].translation() = translation;
      if (dqs) split[i].dq = DualQuaternion<T>::FromRigid(rotation, translation);
      index[i] = static_cast<uint16_t>(i);
    }
    const Affine3<T> blend = dqs ? DqsVertexTransform<T, double>(split, index.data(), weights.data(), k)
                                 : LbsVertexTransform<T, double>(m, index.data(), weights.data(), k);
    const Vector3<T> x = ApplyPoint<T>(blend, rest.cast<T>());
    for (int c = 0; c < 3; ++c) residual[c] = (x[c] - T(observed[c])) * T(sqrt_confidence);
    return true;
  }
};

}  // namespace

CeresTransformResult RefineTransformsWithCeres(const CeresTransformFrame& frame, std::vector<Eigen::Matrix3d>* rotations,
                                               std::vector<Eigen::Vector3d>* translations) {
  const int nj = static_cast<int>(rotations->size());
  std::vector<Eigen::Vector4d> q(nj);
  std::vector<Eigen::Vector3d>& t = *translations;
  for (int j = 0; j < nj; ++j) q[j] = Eigen::Quaterniond((*rotations)[j]).normalized().coeffs();
  ceres::Problem problem;
  std::vector<uint8_t> added(nj, 0);
  auto add_bone = [&](int j) {
    if (added[j]) return;
    added[j] = 1;
    problem.AddParameterBlock(q[j].data(), 4, new ceres::EigenQuaternionManifold);
    problem.AddParameterBlock(t[j].data(), 3);
    if (!frame.free[j]) {
      problem.SetParameterBlockConstant(q[j].data());
      problem.SetParameterBlockConstant(t[j].data());
    }
  };
  const SkinWeights& w = *frame.weights;
  bool any_free = false;
  for (int v = 0; v < frame.rest->rows(); ++v) {
    const double c = frame.confidence.empty() ? 1.0 : frame.confidence[v];
    if (!(c > 0)) continue;
    auto* residual = new BoneVertexResidual{frame.rest->row(v).transpose(), frame.observed->row(v).transpose(), std::sqrt(c), {},
                                            frame.method == SkinningMethod::kDqs};
    std::vector<double*> blocks;
    bool moves = false;
    for (int i = 0; i < w.influences; ++i) {
      const float wi = w.weight(v, i);
      if (!(wi > 0)) continue;
      const int j = w.joint(v, i);
      add_bone(j);
      moves = moves || frame.free[j];
      residual->weights.push_back(wi);
      blocks.push_back(q[j].data());
      blocks.push_back(t[j].data());
    }
    if (!moves) { delete residual; continue; }
    any_free = true;
    auto* cost = new ceres::DynamicAutoDiffCostFunction<BoneVertexResidual, 8>(residual);
    for (size_t b = 0; b < blocks.size(); ++b) cost->AddParameterBlock(b % 2 == 0 ? 4 : 3);
    cost->SetNumResiduals(3);
    problem.AddResidualBlock(cost, nullptr, blocks);
  }
  CeresTransformResult result;
  if (!any_free) { result.termination = "NO_FREE_BONE"; return result; }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  options.max_num_iterations = frame.max_iterations;
  options.num_threads = 1;  // frames already run in parallel
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  result.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  result.termination = ceres::TerminationTypeToString(summary.termination_type);
  for (int j = 0; j < nj; ++j) {
    if (added[j]) (*rotations)[j] = Eigen::Quaterniond(q[j]).normalized().toRotationMatrix();
  }
  return result;
}

}  // namespace rigsolve::fit_internal
