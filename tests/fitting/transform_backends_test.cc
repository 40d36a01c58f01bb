// FitTransforms' two refinement backends (builtin and ceres): the same rigid transforms on exact LBS and
// DQS data, the same RMSE with noise, locked bones kept, Ceres' terminations reported.
#include <gtest/gtest.h>

#include <random>

#include "fitting/fit_fixtures.h"
#include "rigsolve/fitting/transform_fit.h"

namespace rigsolve {
namespace {

using testing::FitScene;
using testing::MakeFitScene;

struct Fitted {
  std::vector<std::vector<Affine3<double>>> transforms;
  TransformFitReport report;
};

Fitted FitOn(FitBackend backend, const FitScene& s, SkinningMethod method, std::span<const Points3d> frames,
             std::span<const std::vector<Affine3<double>>> initial = {}, std::span<const uint8_t> locked = {}) {
  TransformFitProblem p;
  p.rest = &s.rest;
  p.weights = &s.weights;
  p.frames = frames;
  p.num_joints = s.skeleton.num_joints();
  p.initial = initial;
  p.locked_joints = locked;
  TransformFitOptions o;
  o.method = method;
  o.backend = backend;
  Fitted out;
  const Status st = FitTransforms(p, o, &out.transforms, &out.report);
  EXPECT_TRUE(st.ok()) << st.ToString();
  return out;
}

double MaxMatrixDifference(const std::vector<std::vector<Affine3<double>>>& a, const std::vector<std::vector<Affine3<double>>>& b) {
  double e = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    for (size_t j = 0; j < a[f].size(); ++j) e = std::max(e, (a[f][j].matrix() - b[f][j].matrix()).cwiseAbs().maxCoeff());
  }
  return e;
}

class TransformBackends : public ::testing::TestWithParam<SkinningMethod> {};
INSTANTIATE_TEST_SUITE_P(Methods, TransformBackends, ::testing::Values(SkinningMethod::kLbs, SkinningMethod::kDqs),
                         [](const auto& info) { return std::string(SkinningMethodName(info.param)); });

TEST_P(TransformBackends, RecoverTheSameTransformsFromExactData) {
  const FitScene s = MakeFitScene(8, 500, 3, GetParam(), 4);
  const Fitted builtin = FitOn(FitBackend::kBuiltin, s, GetParam(), s.frames);
  const Fitted ceres = FitOn(FitBackend::kCeres, s, GetParam(), s.frames);
  ASSERT_EQ(ceres.transforms.size(), s.frames.size());
  EXPECT_LT(MaxMatrixDifference(ceres.transforms, s.skinning), 1e-6);
  EXPECT_LT(MaxMatrixDifference(ceres.transforms, builtin.transforms), 1e-6);
  EXPECT_LT(ceres.report.rmse_after, 1e-8 * s.diagonal);
  EXPECT_NE(ceres.report.ceres_terminations.find("CONVERGENCE: 3"), std::string::npos) << ceres.report.ceres_terminations;
  EXPECT_TRUE(builtin.report.ceres_terminations.empty());
  for (const auto& frame : ceres.transforms) {
    for (const Affine3<double>& m : frame) EXPECT_NEAR(m.linear().determinant(), 1.0, 1e-9);  // rigid
  }
}

TEST_P(TransformBackends, TheSameRmseWithNoise) {
  FitScene s = MakeFitScene(8, 500, 3, GetParam(), 7);
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0, 0.01 * s.diagonal);
  for (Points3d& f : s.frames) for (int v = 0; v < f.rows(); ++v) f.row(v) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
  const Fitted builtin = FitOn(FitBackend::kBuiltin, s, GetParam(), s.frames);
  const Fitted ceres = FitOn(FitBackend::kCeres, s, GetParam(), s.frames);
  EXPECT_NEAR(ceres.report.rmse_after, builtin.report.rmse_after, 0.01 * builtin.report.rmse_after);
}

TEST(TransformBackendsLocks, LockedBonesKeepTheirInitialTransformsOnCeres) {
  const FitScene s = MakeFitScene(6, 300, 2, SkinningMethod::kLbs, 5);
  std::vector<uint8_t> locked(s.skeleton.num_joints(), 0);
  locked[2] = 1;
  std::vector<std::vector<Affine3<double>>> initial = s.skinning;
  for (auto& frame : initial) frame[2].translation() += Eigen::Vector3d(0.01, 0, 0);  // off the truth: must stay
  const Fitted ceres = FitOn(FitBackend::kCeres, s, SkinningMethod::kLbs, s.frames, initial, locked);
  ASSERT_EQ(ceres.transforms.size(), 2u);
  for (size_t f = 0; f < 2; ++f) EXPECT_LT((ceres.transforms[f][2].matrix() - initial[f][2].matrix()).cwiseAbs().maxCoeff(), 1e-12);
}

}  // namespace
}  // namespace rigsolve
