#include "rigsolve/fitting/transform_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "common/test_rigs.h"
#include "fitting/fit_fixtures.h"

namespace rigsolve {
namespace {

using testing::FitScene;
using testing::MakeFitScene;

TransformFitProblem ProblemFor(const FitScene& s) {
  TransformFitProblem p;
  p.rest = &s.rest;
  p.weights = &s.weights;
  p.frames = s.frames;
  p.num_joints = s.skeleton.num_joints();
  return p;
}

double MaxMatrixError(const std::vector<std::vector<Affine3<double>>>& a,
                      const std::vector<std::vector<Affine3<double>>>& b) {
  double e = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    for (size_t j = 0; j < a[f].size(); ++j) e = std::max(e, (a[f][j].matrix() - b[f][j].matrix()).cwiseAbs().maxCoeff());
  }
  return e;
}

TEST(TransformFitResult, KabschRecoversRigidMotionAndGuardsReflections) {
  std::mt19937 rng(1);
  std::vector<Eigen::Vector3d> p(30), q(30), mirrored(30);
  std::vector<double> c(30);
  const Eigen::Matrix3d r_true = testing::RandomRotation(rng).toRotationMatrix();
  const Eigen::Vector3d t_true(0.3, -1, 2);
  for (int i = 0; i < 30; ++i) {
    p[i] = testing::RandomVector(rng);
    p[i].z() *= 0.05;  // nearly planar: its mirror image is close to a rotation of it
    q[i] = r_true * p[i] + t_true;
    mirrored[i] = Eigen::Vector3d(p[i].x(), p[i].y(), -p[i].z());
    c[i] = 0.5 + i % 3;
  }
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  ASSERT_TRUE(internal::WeightedKabsch(p, q, c, &r, &t));
  EXPECT_LT((r - r_true).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((t - t_true).cwiseAbs().maxCoeff(), 1e-12);
  // Mirrored targets: the unguarded answer is the reflection diag(1, 1, -1); the guard gives a rotation,
  // and no rotation does better (checked against random rotations).
  ASSERT_TRUE(internal::WeightedKabsch(p, mirrored, c, &r, &t));
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
  EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  auto cost = [&](const Eigen::Matrix3d& rr, const Eigen::Vector3d& tt) {
    double s = 0;
    for (int i = 0; i < 30; ++i) s += c[i] * (rr * p[i] + tt - mirrored[i]).squaredNorm();
    return s;
  };
  const double best = cost(r, t);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix3d rr = (Eigen::AngleAxisd(0.2 * std::uniform_real_distribution<double>(-1, 1)(rng),
                                            testing::RandomVector(rng).normalized()) *
                          Eigen::Quaterniond(r))
                             .toRotationMatrix();
    Eigen::Vector3d centroid_p = Eigen::Vector3d::Zero(), centroid_q = Eigen::Vector3d::Zero();
    double sum = 0;
    for (int i = 0; i < 30; ++i) {
      centroid_p += c[i] * p[i];
      centroid_q += c[i] * mirrored[i];
      sum += c[i];
    }
    EXPECT_GE(cost(rr, (centroid_q - rr * centroid_p) / sum), best - 1e-12);
  }
}

TEST(TransformFitResult, ReflectedFrameGivesRotations) {
  FitScene s = MakeFitScene(4, 200, 1, SkinningMethod::kLbs, 2);
  s.frames[0].col(2) *= -1;  // a mirrored observation
  TransformFitProblem p = ProblemFor(s);
  std::vector<std::vector<Affine3<double>>> m;
  TransformFitReport r;
  ASSERT_TRUE(FitTransforms(p, TransformFitOptions(), &m, &r).ok());
  for (const Affine3<double>& a : m[0]) {
    EXPECT_NEAR(a.linear().determinant(), 1.0, 1e-9);
    EXPECT_LT((a.linear() * a.linear().transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  }
  EXPECT_GT(r.rmse_after, 0);
}

TEST(TransformFitResult, RecoversKnownRigidTransformsLbs) {
  const FitScene s = MakeFitScene(12, 800, 6, SkinningMethod::kLbs, 3);
  std::vector<std::vector<Affine3<double>>> m;
  TransformFitReport r;
  ASSERT_TRUE(FitTransforms(ProblemFor(s), TransformFitOptions(), &m, &r).ok()) << r.status.ToString();
  const double err = MaxMatrixError(m, s.skinning);
  EXPECT_LT(err, 1e-8);
  EXPECT_LT(r.rmse_after, 1e-9 * s.diagonal);
  ASSERT_EQ(r.frame_rmse.size(), 6u);
  std::printf("LBS transform fit: max matrix error %.3g, RMSE %.3g (start %.3g), %d sweeps, %d LM iterations, %.3f s\n",
              err, r.rmse_after, r.rmse_before, r.sweeps, r.refine_iterations, r.time_seconds);
  // Sweeps alone (no refinement) lower the error from the rigid start too.
  TransformFitOptions o;
  o.refine = false;
  o.max_sweeps = 30;
  TransformFitReport r2;
  ASSERT_TRUE(FitTransforms(ProblemFor(s), o, &m, &r2).ok());
  EXPECT_LT(r2.rmse_after, r2.rmse_before);
  std::printf("  SSDR sweeps only (30): RMSE %.3g, max matrix error %.3g\n", r2.rmse_after, MaxMatrixError(m, s.skinning));
}

TEST(TransformFitResult, RecoversKnownRigidTransformsDqs) {
  const FitScene s = MakeFitScene(8, 500, 4, SkinningMethod::kDqs, 4);
  TransformFitOptions o;
  o.method = SkinningMethod::kDqs;
  std::vector<std::vector<Affine3<double>>> m;
  TransformFitReport r;
  ASSERT_TRUE(FitTransforms(ProblemFor(s), o, &m, &r).ok());
  const double err = MaxMatrixError(m, s.skinning);
  EXPECT_LT(err, 1e-8);
  std::printf("DQS transform fit: max matrix error %.3g, RMSE %.3g (LBS start %.3g), %d LM iterations, %.3f s\n", err,
              r.rmse_after, r.rmse_before, r.refine_iterations, r.time_seconds);
}

TEST(TransformFitResult, LockedJointsKeepInitialAndThreadsAgree) {
  const FitScene s = MakeFitScene(6, 300, 5, SkinningMethod::kLbs, 5);
  std::vector<std::vector<Affine3<double>>> initial = s.skinning;
  for (auto& frame : initial) {
    for (auto& a : frame) a.translation() += Eigen::Vector3d(0.05, 0, 0);
  }
  std::vector<uint8_t> locked(6, 0);
  locked[2] = 1;
  TransformFitProblem p = ProblemFor(s);
  p.initial = initial;
  p.locked_joints = locked;
  std::vector<std::vector<Affine3<double>>> m1, m3;
  TransformFitOptions o;
  ASSERT_TRUE(FitTransforms(p, o, &m1).ok());
  for (size_t f = 0; f < m1.size(); ++f) EXPECT_EQ(m1[f][2].matrix(), initial[f][2].matrix());
  o.num_threads = 3;
  ASSERT_TRUE(FitTransforms(p, o, &m3).ok());
  for (size_t f = 0; f < m1.size(); ++f) {
    for (size_t j = 0; j < m1[f].size(); ++j) EXPECT_EQ(m1[f][j].matrix(), m3[f][j].matrix());
  }
}

TEST(TransformFitValidity, RejectsBadInput) {
  const FitScene s = MakeFitScene(4, 30, 2, SkinningMethod::kLbs, 6);
  const TransformFitProblem good = ProblemFor(s);
  ASSERT_TRUE(ValidateTransformFit(good, TransformFitOptions()).ok());
  auto expect_bad = [&](const TransformFitProblem& p, const TransformFitOptions& o, const char* what) {
    std::vector<std::vector<Affine3<double>>> m;
    TransformFitReport r;
    const Status st = FitTransforms(p, o, &m, &r);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << what;
    EXPECT_FALSE(st.message().empty()) << what;
    EXPECT_TRUE(m.empty()) << what;
  };
  const TransformFitOptions o;
  TransformFitProblem p = good;
  p.rest = nullptr;
  expect_bad(p, o, "null rest");
  p = good;
  p.weights = nullptr;
  expect_bad(p, o, "null weights");
  SkinWeights short_w = SkinWeights::Zeros(10, 4);
  p.weights = &short_w;
  expect_bad(p, o, "weights rows");
  p = good;
  p.frames = {};
  expect_bad(p, o, "no frames");
  std::vector<Points3d> frames = s.frames;
  frames[1](2, 0) = std::numeric_limits<double>::quiet_NaN();
  p.frames = frames;
  expect_bad(p, o, "NaN frame");
  frames = s.frames;
  frames[0].conservativeResize(29, 3);
  p.frames = frames;
  expect_bad(p, o, "frame rows");
  p = good;
  p.num_joints = 2;
  expect_bad(p, o, "joint index past num_joints");
  p = good;
  std::vector<std::vector<Affine3<double>>> init(1, s.skinning[0]);
  p.initial = init;
  expect_bad(p, o, "initial frame count");
  init = s.skinning;
  init[1][0].matrix()(1, 1) = std::numeric_limits<double>::infinity();
  p.initial = init;
  expect_bad(p, o, "Inf initial");
  p = good;
  std::vector<uint8_t> locked(4, 1);
  p.locked_joints = locked;
  expect_bad(p, o, "locks without initial");
  TransformFitOptions bad = o;
  bad.method = SkinningMethod::kBlend;
  expect_bad(good, bad, "method");
  bad = o;
  bad.num_threads = 0;
  expect_bad(good, bad, "threads");
  bad = o;
  bad.max_refine_iterations = 0;
  expect_bad(good, bad, "refine iterations");
  EXPECT_EQ(FitTransforms(good, o, nullptr).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigsolve
