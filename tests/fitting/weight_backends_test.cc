// FitWeights' two backends (builtin and ceres): the same weights on exact LBS and DQS data, the same
// RMSE with noise, smoothing on both, locks and exclusions on Ceres, Ceres' report, thread counts.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "common/test_weights.h"
#include "fitting/fit_fixtures.h"
#include "fitting/weight_fit_fixtures.h"
#include "rigsolve/fitting/weight_fit.h"

namespace rigsolve {
namespace {

using testing::DenseWeights;
using testing::FitScene;
using testing::MakeFitScene;

struct Fitted {
  SkinWeights weights;
  WeightFitReport report;
};

Fitted FitWith(FitBackend backend, const WeightFitProblem& p, WeightFitOptions o) {
  o.backend = backend;
  Fitted out;
  const Status s = FitWeights(p, o, &out.weights, &out.report);
  EXPECT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(out.report.backend, backend);
  return out;
}

using testing::ProblemFor;

double MaxWeightDifference(const SkinWeights& a, const SkinWeights& b, int joints) {
  return (DenseWeights(a, joints, true) - DenseWeights(b, joints, true)).cwiseAbs().maxCoeff();
}

void PrintCeres(const char* what, const Fitted& b, const Fitted& c) {
  std::printf("%s: builtin RMSE %.6g (%.3f s), ceres RMSE %.6g (%.3f s); ceres %d converged, %d no convergence, "
              "%d failed; %s\n",
              what, b.report.rmse_after, b.report.time_seconds, c.report.rmse_after, c.report.time_seconds,
              c.report.ceres_converged, c.report.ceres_no_convergence, c.report.ceres_failed,
              c.report.ceres_report.c_str());
}

TEST(WeightBackendsResult, SameWeightsOnExactLbsData) {
  const FitScene s = MakeFitScene(10, 300, 10, SkinningMethod::kLbs, 1);
  const WeightFitProblem p = ProblemFor(s);
  const Fitted b = FitWith(FitBackend::kBuiltin, p, {}), c = FitWith(FitBackend::kCeres, p, {});
  PrintCeres("exact LBS", b, c);
  const int nj = s.skeleton.num_joints();
  EXPECT_LT(MaxWeightDifference(b.weights, c.weights, nj), 1e-6);
  EXPECT_LT(MaxWeightDifference(c.weights, s.weights, nj), 1e-6);
  EXPECT_GT(c.report.ceres_converged, 0);
  EXPECT_EQ(c.report.ceres_no_convergence + c.report.ceres_failed, 0);
  EXPECT_FALSE(c.report.ceres_report.empty());
  EXPECT_EQ(b.report.ceres_converged, 0);
  EXPECT_TRUE(b.report.ceres_report.empty());
}

TEST(WeightBackendsResult, SameWeightsOnExactDqsData) {
  const FitScene s = MakeFitScene(8, 200, 10, SkinningMethod::kDqs, 2, 4, 1.2);
  WeightFitOptions o;
  o.method = SkinningMethod::kDqs;
  const WeightFitProblem p = ProblemFor(s);
  const Fitted b = FitWith(FitBackend::kBuiltin, p, o), c = FitWith(FitBackend::kCeres, p, o);
  PrintCeres("exact DQS", b, c);
  const int nj = s.skeleton.num_joints();
  EXPECT_LT(MaxWeightDifference(b.weights, c.weights, nj), 1e-6);
  EXPECT_LT(c.report.rmse_after, 1e-6 * s.diagonal);
}

TEST(WeightBackendsResult, SimilarRmseWithNoise) {
  for (SkinningMethod method : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
    FitScene s = MakeFitScene(8, 200, 10, method, 3);
    std::mt19937 rng(5);
    std::normal_distribution<double> noise(0, 0.01 * s.diagonal);
    for (Points3d& f : s.frames) {
      for (Eigen::Index i = 0; i < f.size(); ++i) f.data()[i] += noise(rng);
    }
    WeightFitOptions o;
    o.method = method;
    const WeightFitProblem p = ProblemFor(s);
    const Fitted b = FitWith(FitBackend::kBuiltin, p, o), c = FitWith(FitBackend::kCeres, p, o);
    PrintCeres(SkinningMethodName(method), b, c);
    EXPECT_NEAR(c.report.rmse_after, b.report.rmse_after, 0.01 * b.report.rmse_after) << SkinningMethodName(method);
  }
}

TEST(WeightBackendsResult, SmoothingOnBothReducesRoughness) {
  const testing::NoisyTube t = testing::MakeNoisyTube(0.05);
  const WeightFitProblem p = testing::ProblemForTube(t);
  const int nj = t.skeleton.num_joints();
  WeightFitOptions o;
  const Fitted rough = FitWith(FitBackend::kBuiltin, p, o);
  o.smoothness = 1e-4;
  const Fitted b = FitWith(FitBackend::kBuiltin, p, o), c = FitWith(FitBackend::kCeres, p, o);
  PrintCeres("smoothed tube", b, c);
  const double r0 = testing::Roughness(rough.weights, t.tube.triangles, nj);
  const double rb = testing::Roughness(b.weights, t.tube.triangles, nj);
  const double rc = testing::Roughness(c.weights, t.tube.triangles, nj);
  std::printf("roughness: unsmoothed %.4g, builtin %.4g (%d sweeps), ceres %.4g (%d sweeps)\n", r0, rb, b.report.sweeps,
              rc, c.report.sweeps);
  EXPECT_LT(rb, 0.5 * r0);
  EXPECT_LT(rc, 0.5 * r0);
  EXPECT_GT(c.report.sweeps, 0);
  EXPECT_NEAR(c.report.rmse_after, b.report.rmse_after, 0.03 * b.report.rmse_after);
}

TEST(WeightBackendsResult, CeresRespectsLocksAndExclusions) {
  const FitScene s = MakeFitScene(8, 300, 10, SkinningMethod::kLbs, 4);
  SkinWeights given = SkinWeights::Zeros(300, 4);
  std::vector<uint8_t> locked(300, 0), mask(8, 1);
  for (int v = 0; v < 300; ++v) {
    given.joint(v, 0) = static_cast<uint16_t>(v % 8);
    given.weight(v, 0) = 1;
    locked[v] = v % 3 == 0;
  }
  mask[5] = 0;
  WeightFitProblem p = ProblemFor(s);
  p.initial = &given;
  p.locked = locked;
  p.joint_mask = mask;
  const Fitted c = FitWith(FitBackend::kCeres, p, {});
  EXPECT_EQ(c.report.num_locked, 100);
  const Eigen::MatrixXd d = DenseWeights(c.weights, 8), g = DenseWeights(given, 8);
  for (int v = 0; v < 300; ++v) {
    if (locked[v]) {
      EXPECT_EQ(d.row(v), g.row(v)) << "vertex " << v;
    } else {
      EXPECT_EQ(d(v, 5), 0.0) << "vertex " << v;
    }
  }
}

TEST(WeightBackendsResult, CeresIsDeterministicAcrossThreadCounts) {
  const testing::NoisyTube t = testing::MakeNoisyTube(0.01);
  const WeightFitProblem p = testing::ProblemForTube(t);
  WeightFitOptions o;
  o.smoothness = 1e-4;
  o.max_sweeps = 3;
  const Fitted one = FitWith(FitBackend::kCeres, p, o);
  o.num_threads = 3;
  const Fitted many = FitWith(FitBackend::kCeres, p, o);
  EXPECT_EQ(one.weights.joints, many.weights.joints);
  EXPECT_EQ(0, std::memcmp(one.weights.weights.data(), many.weights.weights.data(),
                           one.weights.weights.size() * sizeof(float)));
  EXPECT_EQ(one.report.ceres_report, many.report.ceres_report);
}

TEST(WeightBackendsValidity, RejectsBadCeresOptions) {
  const FitScene s = MakeFitScene(4, 20, 3, SkinningMethod::kLbs, 9);
  WeightFitOptions o;
  o.backend = FitBackend::kCeres;
  o.max_ceres_iterations = 0;
  const Status st = ValidateWeightFit(ProblemFor(s), o);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("max_ceres_iterations"), std::string::npos);
}

}  // namespace
}  // namespace rigsolve
