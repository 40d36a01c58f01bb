#include "rigsolve/fitting/weight_fit.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "common/test_rigs.h"
#include "common/test_weights.h"
#include "fitting/fit_fixtures.h"
#include "fitting/weight_fit_fixtures.h"
#include "rigsolve/skin/dqs.h"

namespace rigsolve {
namespace {

using testing::DenseWeights;
using testing::FitScene;
using testing::MakeFitScene;
using testing::MakeNoisyTube;
using testing::NoisyTube;
using testing::ProblemForTube;
using testing::Roughness;

using testing::ProblemFor;

int JointsOf(const FitScene& s) { return s.skeleton.num_joints(); }

void ExpectValidOutput(const SkinWeights& w, int k, int joints) {
  ASSERT_EQ(w.influences, k);
  ASSERT_TRUE(w.Validate(joints).ok());
  for (int v = 0; v < w.num_vertices(); ++v) {
    double sum = 0;
    for (int i = 0; i < k; ++i) {
      EXPECT_GE(w.weight(v, i), 0.0f);
      sum += w.weight(v, i);
    }
    EXPECT_NEAR(sum, 1.0, 1e-6) << "vertex " << v;
  }
}

// ---- Building blocks --------------------------------------------------------------------------------------

// Exhaustive reference: the best equality-constrained minimiser over every support that is feasible.
double BruteForceSimplexQp(const Eigen::MatrixXd& h, const Eigen::VectorXd& g) {
  const int n = static_cast<int>(h.rows());
  double best = std::numeric_limits<double>::infinity();
  for (int mask = 1; mask < (1 << n); ++mask) {
    std::vector<int> s;
    for (int i = 0; i < n; ++i) {
      if (mask & (1 << i)) s.push_back(i);
    }
    const int m = static_cast<int>(s.size());
    Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(m + 1, m + 1);
    Eigen::VectorXd rhs(m + 1);
    for (int a = 0; a < m; ++a) {
      for (int b = 0; b < m; ++b) kkt(a, b) = h(s[a], s[b]);
      kkt(a, m) = kkt(m, a) = 1;
      rhs(a) = g(s[a]);
    }
    rhs(m) = 1;
    const Eigen::VectorXd z = kkt.fullPivLu().solve(rhs);
    if (z.head(m).minCoeff() < -1e-12) continue;
    Eigen::VectorXd w = Eigen::VectorXd::Zero(n);
    for (int a = 0; a < m; ++a) w(s[a]) = z(a);
    best = std::min(best, 0.5 * w.dot(h * w) - g.dot(w));
  }
  return best;
}

TEST(WeightFitConvergence, SimplexQpMatchesExhaustiveSearch) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n01(0, 1);
  int matched = 0;
  const int trials = 300;
  for (int t = 0; t < trials; ++t) {
    const int n = 2 + t % 5, rows = t % 3 == 0 ? n - 1 : 2 * n;  // some rank-deficient
    Eigen::MatrixXd a(rows, n);
    Eigen::VectorXd b(rows);
    for (int i = 0; i < rows; ++i) {
      b(i) = n01(rng);
      for (int j = 0; j < n; ++j) a(i, j) = n01(rng);
    }
    const Eigen::MatrixXd h = a.transpose() * a;
    const Eigen::VectorXd g = a.transpose() * b;
    Eigen::VectorXd w;
    internal::SolveSimplexQp(h, g, &w);
    ASSERT_EQ(w.size(), n);
    EXPECT_GE(w.minCoeff(), 0.0);
    EXPECT_NEAR(w.sum(), 1.0, 1e-12);
    const double cost = 0.5 * w.dot(h * w) - g.dot(w), ref = BruteForceSimplexQp(h, g);
    if (cost <= ref + 1e-9 * (1 + std::abs(ref))) ++matched;
  }
  EXPECT_EQ(matched, trials);
}

TEST(WeightFitJacobian, DqsPointMatchesTemplateAndFiniteDifferences) {
  std::mt19937 rng(3);
  for (int t = 0; t < 20; ++t) {
    const int n = 1 + t % 5;
    std::vector<JointRigidStretch<double>> splits(n);
    for (int i = 0; i < n; ++i) {
      Affine3<double> m = Affine3<double>::Identity();
      m.linear() = testing::RandomRotation(rng).toRotationMatrix();
      if (t % 2) m.linear() = m.linear() * Eigen::Vector3d(1.1, 0.9, 1.3).asDiagonal();  // scaled joints
      m.translation() = testing::RandomVector(rng);
      splits[i] = SplitRigidStretch(m);
    }
    std::vector<double> w(n);
    double sum = 0;
    for (double& x : w) sum += (x = std::uniform_real_distribution<double>(0.1, 1)(rng));
    for (double& x : w) x /= sum;
    std::vector<uint16_t> idx(n);
    for (int i = 0; i < n; ++i) idx[i] = static_cast<uint16_t>(i);
    const Eigen::Vector3d rest = testing::RandomVector(rng);
    Eigen::Vector3d point;
    Eigen::Matrix<double, 3, Eigen::Dynamic> jac;
    ASSERT_TRUE(internal::DqsPointAndJacobian(splits, w.data(), rest, &point, &jac));
    const std::span<const JointRigidStretch<double>> sp(splits);
    const Eigen::Vector3d ref = ApplyPoint(DqsVertexTransform<double, double>(sp, idx.data(), w.data(), n), rest);
    EXPECT_LT((point - ref).norm(), 1e-12);
    for (int i = 0; i < n; ++i) {
      const double h = 1e-6;
      std::vector<double> wp = w, wm = w;
      wp[i] += h;
      wm[i] -= h;
      const Eigen::Vector3d fp = ApplyPoint(DqsVertexTransform<double, double>(sp, idx.data(), wp.data(), n), rest);
      const Eigen::Vector3d fm = ApplyPoint(DqsVertexTransform<double, double>(sp, idx.data(), wm.data(), n), rest);
      EXPECT_LT((jac.col(i) - (fp - fm) / (2 * h)).norm(), 1e-7) << "trial " << t << " weight " << i;
    }
  }
}

// ---- Results ---------------------------------------------------------------------------------------------

TEST(WeightFitResult, RecoversLbsWeightsExactly) {
  const FitScene s = MakeFitScene(12, 600, 12, SkinningMethod::kLbs, 1);
  WeightFitOptions o;
  SkinWeights w;
  WeightFitReport r;
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &w, &r).ok()) << r.status.ToString();
  ExpectValidOutput(w, 4, JointsOf(s));
  const double err = (DenseWeights(w, JointsOf(s)) - DenseWeights(s.weights, JointsOf(s), true)).cwiseAbs().maxCoeff();
  EXPECT_LT(err, 1e-6);
  EXPECT_LT(r.rmse_after, 1e-7 * s.diagonal);
  EXPECT_GT(r.rmse_before, r.rmse_after);
  EXPECT_EQ(r.num_degenerate, 0);
  EXPECT_EQ(r.termination, WeightFitTermination::kConverged);
  EXPECT_EQ(static_cast<int>(r.vertex_rmse.size()), 600);
  std::printf("LBS recovery: max weight error %.3g, RMSE %.3g (diag %.3g), before %.3g, %.3f s\n", err, r.rmse_after,
              s.diagonal, r.rmse_before, r.time_seconds);
}

TEST(WeightFitResult, DqsFitReproducesDqsFramesWhereLbsCannot) {
  const FitScene s = MakeFitScene(10, 400, 10, SkinningMethod::kDqs, 2, 4, 1.2);
  WeightFitOptions o;
  SkinWeights lbs, dqs;
  WeightFitReport rl, rd;
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &lbs, &rl).ok());
  o.method = SkinningMethod::kDqs;
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &dqs, &rd).ok()) << rd.status.ToString();
  ExpectValidOutput(dqs, 4, JointsOf(s));
  const double err = (DenseWeights(dqs, JointsOf(s)) - DenseWeights(s.weights, JointsOf(s), true)).cwiseAbs().maxCoeff();
  EXPECT_GT(rl.rmse_after, 1e-3 * s.diagonal);
  EXPECT_LT(rd.rmse_after, 1e-6 * s.diagonal);
  EXPECT_LT(err, 1e-5);
  std::printf("DQS frames: LBS fit RMSE %.3g (%.3g%% of diag), DQS fit RMSE %.3g, max weight error %.3g, %lld LM "
              "steps, %.3f s\n",
              rl.rmse_after, 100 * rl.rmse_after / s.diagonal, rd.rmse_after, err, rd.iterations, rd.time_seconds);
}

TEST(WeightFitResult, PrunesToKBetterThanTruncatingTheTruth) {
  const FitScene s = MakeFitScene(12, 500, 12, SkinningMethod::kLbs, 3);
  WeightFitOptions o;
  o.max_influences = 2;
  SkinWeights w;
  WeightFitReport r;
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &w, &r).ok());
  ExpectValidOutput(w, 2, JointsOf(s));
  EXPECT_GT(r.num_pruned, 0);
  // The truth cut to its top two influences, renormalised, is one feasible answer: the fit is no worse.
  WeightFitProblem p = ProblemFor(s);
  const SkinWeights truncated = s.weights.TopK(2);
  p.initial = &truncated;
  WeightFitReport r2;
  SkinWeights w2;
  ASSERT_TRUE(FitWeights(p, o, &w2, &r2).ok());
  EXPECT_LE(r2.rmse_after, r2.rmse_before + 1e-12);
  EXPECT_GT(r.rmse_after, 0);
  std::printf("k = 2 on 4-influence data: RMSE %.4g (truth cut to 2: %.4g)\n", r.rmse_after, r2.rmse_before);
}

TEST(WeightFitResult, LockedVerticesKeepTheirWeights) {
  const FitScene s = MakeFitScene(8, 300, 10, SkinningMethod::kLbs, 4);
  SkinWeights given = SkinWeights::Zeros(300, 4);
  std::vector<uint8_t> locked(300, 0);
  for (int v = 0; v < 300; ++v) {
    given.joint(v, 0) = static_cast<uint16_t>(v % 8);
    given.weight(v, 0) = 1;
    locked[v] = v % 3 == 0;
  }
  WeightFitProblem p = ProblemFor(s);
  p.initial = &given;
  p.locked = locked;
  SkinWeights w;
  WeightFitReport r;
  ASSERT_TRUE(FitWeights(p, WeightFitOptions(), &w, &r).ok()) << r.status.ToString();
  EXPECT_EQ(r.num_locked, 100);
  const Eigen::MatrixXd d = DenseWeights(w, 8), truth = DenseWeights(s.weights, 8, true), g = DenseWeights(given, 8);
  for (int v = 0; v < 300; ++v) {
    if (locked[v]) {
      EXPECT_EQ(d.row(v), g.row(v)) << "vertex " << v;
    } else {
      EXPECT_LT((d.row(v) - truth.row(v)).cwiseAbs().maxCoeff(), 1e-6) << "vertex " << v;
    }
  }
}

TEST(WeightFitResult, ExcludedJointsGetNoWeight) {
  const FitScene s = MakeFitScene(8, 300, 10, SkinningMethod::kLbs, 5);
  std::vector<uint8_t> mask(8, 1);
  mask[2] = 0;
  mask[5] = 0;
  WeightFitProblem p = ProblemFor(s);
  p.joint_mask = mask;
  SkinWeights w;
  ASSERT_TRUE(FitWeights(p, WeightFitOptions(), &w).ok());
  const Eigen::MatrixXd d = DenseWeights(w, 8), truth = DenseWeights(s.weights, 8, true);
  EXPECT_EQ(d.col(2).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(d.col(5).cwiseAbs().maxCoeff(), 0.0);
  for (int v = 0; v < 300; ++v) {
    if (truth(v, 2) == 0 && truth(v, 5) == 0) {
      EXPECT_LT((d.row(v) - truth.row(v)).cwiseAbs().maxCoeff(), 1e-6);
    }
  }
}

TEST(WeightFitResult, CandidatesRestrictEachVertex) {
  const FitScene s = MakeFitScene(8, 200, 8, SkinningMethod::kLbs, 6);
  std::vector<uint16_t> cand(200 * 2, kNoCandidate);
  for (int v = 0; v < 200; ++v) {
    cand[2 * v] = static_cast<uint16_t>(v % 8);
    if (v % 2) cand[2 * v + 1] = static_cast<uint16_t>((v + 3) % 8);
  }
  WeightFitProblem p = ProblemFor(s);
  p.candidates = cand;
  p.candidates_per_vertex = 2;
  SkinWeights w;
  ASSERT_TRUE(FitWeights(p, WeightFitOptions(), &w).ok());
  for (int v = 0; v < 200; ++v) {
    for (int i = 0; i < 4; ++i) {
      if (w.weight(v, i) > 0) {
        EXPECT_TRUE(w.joint(v, i) == cand[2 * v] || w.joint(v, i) == cand[2 * v + 1]);
      }
    }
  }
}

TEST(WeightFitResult, SmoothnessReducesRoughnessOnNoisyData) {
  const NoisyTube t = MakeNoisyTube(0.05);
  const WeightFitProblem p = ProblemForTube(t);
  WeightFitOptions o;
  SkinWeights rough, smooth;
  WeightFitReport rr, rs;
  ASSERT_TRUE(FitWeights(p, o, &rough, &rr).ok());
  o.smoothness = 1e-4;
  ASSERT_TRUE(FitWeights(p, o, &smooth, &rs).ok());
  const int nj = t.skeleton.num_joints();
  const double r0 = Roughness(rough, t.tube.triangles, nj), r1 = Roughness(smooth, t.tube.triangles, nj);
  const double e0 = (DenseWeights(rough, nj) - DenseWeights(t.truth, nj)).cwiseAbs().mean();
  const double e1 = (DenseWeights(smooth, nj) - DenseWeights(t.truth, nj)).cwiseAbs().mean();
  EXPECT_LT(r1, 0.5 * r0);
  EXPECT_LT(e1, e0);
  EXPECT_GT(rs.sweeps, 0);
  std::printf("noisy tube: roughness %.4g -> %.4g, mean weight error %.4g -> %.4g, RMSE %.4g -> %.4g, %d sweeps (%s)\n",
              r0, r1, e0, e1, rr.rmse_after, rs.rmse_after, rs.sweeps, WeightFitTerminationName(rs.termination));
}

bool SameBits(const SkinWeights& a, const SkinWeights& b) {
  return a.influences == b.influences && a.joints == b.joints && a.weights.size() == b.weights.size() &&
         std::memcmp(a.weights.data(), b.weights.data(), a.weights.size() * sizeof(float)) == 0;
}

TEST(WeightFitResult, DeterministicAcrossThreadCounts) {
  const NoisyTube t = MakeNoisyTube(0.01);
  const WeightFitProblem p = ProblemForTube(t);
  for (SkinningMethod method : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
    WeightFitOptions o;
    o.method = method;
    o.smoothness = 1e-4;
    o.max_sweeps = 4;
    SkinWeights one;
    WeightFitReport r1;
    ASSERT_TRUE(FitWeights(p, o, &one, &r1).ok());
    for (int threads : {2, 3}) {
      o.num_threads = threads;
      SkinWeights many;
      WeightFitReport rn;
      ASSERT_TRUE(FitWeights(p, o, &many, &rn).ok());
      EXPECT_TRUE(SameBits(one, many)) << SkinningMethodName(method) << " with " << threads << " threads";
      EXPECT_EQ(r1.rmse_after, rn.rmse_after);
      EXPECT_EQ(r1.iterations, rn.iterations);
    }
  }
}

TEST(WeightFitResult, ProgressAndCancellation) {
  const FitScene s = MakeFitScene(6, 2000, 4, SkinningMethod::kLbs, 8);
  WeightFitOptions o;
  std::vector<double> seen;
  o.progress = [&](double f) {
    seen.push_back(f);
    return true;
  };
  SkinWeights w;
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &w).ok());
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_NEAR(seen.back(), 1.0, 1e-12);
  // Cancelled in the first pass: an error, weights untouched.
  o.progress = [](double) { return false; };
  SkinWeights untouched;
  WeightFitReport r;
  const Status st = FitWeights(ProblemFor(s), o, &untouched, &r);
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(r.termination, WeightFitTermination::kCancelled);
  EXPECT_EQ(untouched.num_vertices(), 0);
  // Cancelled later (DQS stage): usable weights, termination kCancelled.
  o.method = SkinningMethod::kDqs;
  o.progress = [](double f) { return f < 0.3; };
  ASSERT_TRUE(FitWeights(ProblemFor(s), o, &w, &r).ok());
  EXPECT_EQ(r.termination, WeightFitTermination::kCancelled);
  ExpectValidOutput(w, 4, 6);
}

// ---- Validity ----------------------------------------------------------------------------------------------

TEST(WeightFitValidity, RejectsBadInput) {
  const FitScene s = MakeFitScene(4, 20, 3, SkinningMethod::kLbs, 9);
  const WeightFitProblem good = ProblemFor(s);
  const WeightFitOptions ok_options;
  ASSERT_TRUE(ValidateWeightFit(good, ok_options).ok());
  auto expect_bad = [&](const WeightFitProblem& p, const WeightFitOptions& o, const char* what) {
    SkinWeights w;
    WeightFitReport r;
    const Status st = FitWeights(p, o, &w, &r);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << what;
    EXPECT_FALSE(st.message().empty()) << what;
    EXPECT_EQ(r.status.code(), st.code()) << what;
    EXPECT_EQ(w.num_vertices(), 0) << what;
  };
  {
    WeightFitProblem p = good;
    p.rest = nullptr;
    expect_bad(p, ok_options, "null rest");
    Points3d empty(0, 3);
    p.rest = &empty;
    expect_bad(p, ok_options, "empty rest");
  }
  {
    WeightFitProblem p = good;
    p.frames = {};
    p.skinning = {};
    expect_bad(p, ok_options, "no frames");
  }
  {
    WeightFitProblem p = good;
    p.skinning = std::span(s.skinning).first(2);
    expect_bad(p, ok_options, "frames vs matrices");
  }
  {
    std::vector<Points3d> frames = s.frames;
    frames[1].conservativeResize(19, 3);
    WeightFitProblem p = good;
    p.frames = frames;
    expect_bad(p, ok_options, "frame vertex count");
  }
  {
    std::vector<std::vector<Affine3<double>>> m = s.skinning;
    m[2].pop_back();
    WeightFitProblem p = good;
    p.skinning = m;
    expect_bad(p, ok_options, "matrix count per frame");
    m[2] = m[0];
    m[2][1].matrix()(0, 3) = std::numeric_limits<double>::infinity();
    expect_bad(p, ok_options, "Inf matrix");
    std::vector<std::vector<Affine3<double>>> none(s.skinning.size());
    p.skinning = none;
    expect_bad(p, ok_options, "zero joints");
  }
  {
    Points3d rest = s.rest;
    rest(3, 1) = std::nan("");
    WeightFitProblem p = good;
    p.rest = &rest;
    expect_bad(p, ok_options, "NaN rest");
    std::vector<Points3d> frames = s.frames;
    frames[0](5, 2) = std::nan("");
    p = good;
    p.frames = frames;
    expect_bad(p, ok_options, "NaN frame");
  }
  {
    std::vector<double> conf(20, 1.0);
    WeightFitProblem p = good;
    conf[4] = -1;
    p.confidence = conf;
    expect_bad(p, ok_options, "negative confidence");
    conf[4] = std::nan("");
    expect_bad(p, ok_options, "NaN confidence");
    p.confidence = std::span(conf).first(10);
    expect_bad(p, ok_options, "short confidence");
  }
  {
    std::vector<uint32_t> tris = {0, 1, 2, 3, 4};
    WeightFitProblem p = good;
    p.triangles = tris;
    expect_bad(p, ok_options, "triangles not multiple of 3");
    tris = {0, 1, 20};
    p.triangles = tris;
    expect_bad(p, ok_options, "triangle index");
  }
  for (int k : {0, 9, -1}) {
    WeightFitOptions o;
    o.max_influences = k;
    expect_bad(good, o, "k out of range");
  }
  {
    WeightFitOptions o;
    o.method = SkinningMethod::kCor;
    expect_bad(good, o, "method");
    o = WeightFitOptions();
    o.num_candidates = 2;
    expect_bad(good, o, "num_candidates < k");
    o = WeightFitOptions();
    o.smoothness = -1;
    expect_bad(good, o, "negative smoothness");
    o.smoothness = std::nan("");
    expect_bad(good, o, "NaN smoothness");
    o = WeightFitOptions();
    o.num_threads = 0;
    expect_bad(good, o, "threads");
    o = WeightFitOptions();
    o.max_sweeps = 0;
    expect_bad(good, o, "sweeps");
    o = WeightFitOptions();
    o.max_dqs_iterations = 0;
    expect_bad(good, o, "dqs iterations");
  }
  {
    std::vector<uint8_t> mask(4, 0);
    WeightFitProblem p = good;
    p.joint_mask = mask;
    expect_bad(p, ok_options, "all joints excluded");
    p.joint_mask = std::span(mask).first(3);
    expect_bad(p, ok_options, "mask size");
  }
  {
    std::vector<uint8_t> locked(20, 0);
    locked[3] = 1;
    WeightFitProblem p = good;
    p.locked = locked;
    expect_bad(p, ok_options, "locked without initial");
    SkinWeights zero = SkinWeights::Zeros(20, 4);
    p.initial = &zero;
    expect_bad(p, ok_options, "locked all-zero row");
    SkinWeights wide = SkinWeights::Zeros(20, 4);
    for (int i = 0; i < 4; ++i) {
      wide.joint(3, i) = static_cast<uint16_t>(i);
      wide.weight(3, i) = 0.25f;
    }
    p.initial = &wide;
    WeightFitOptions o;
    o.max_influences = 2;
    expect_bad(p, o, "locked row wider than k");
    SkinWeights bad_joint = SkinWeights::Zeros(20, 1);
    bad_joint.joint(0, 0) = 7;
    bad_joint.weight(0, 0) = 1;
    p = good;
    p.initial = &bad_joint;
    expect_bad(p, ok_options, "initial joint out of range");
    SkinWeights short_w = SkinWeights::Zeros(10, 1);
    p.initial = &short_w;
    expect_bad(p, ok_options, "initial rows");
    p = good;
    p.locked = std::span(locked).first(5);
    expect_bad(p, ok_options, "locked size");
  }
  {
    std::vector<uint16_t> cand(20, kNoCandidate);
    for (int v = 1; v < 20; ++v) cand[v] = 1;
    WeightFitProblem p = good;
    p.candidates = cand;
    p.candidates_per_vertex = 1;
    expect_bad(p, ok_options, "vertex without candidate");
    cand[0] = 9;
    expect_bad(p, ok_options, "candidate index");
    p.candidates_per_vertex = 2;
    cand[0] = 1;
    expect_bad(p, ok_options, "candidate shape");
    std::vector<uint8_t> mask = {1, 0, 1, 1};
    cand[0] = 1;
    p.candidates_per_vertex = 1;
    p.joint_mask = mask;
    expect_bad(p, ok_options, "candidates all excluded");
  }
  SkinWeights w;
  EXPECT_EQ(FitWeights(good, ok_options, nullptr).code(), StatusCode::kInvalidArgument);
}

TEST(WeightFitValidity, ZeroConfidenceVertexIsDegenerateNotFatal) {
  const FitScene s = MakeFitScene(5, 50, 5, SkinningMethod::kLbs, 10);
  std::vector<double> conf(50, 1.0);
  conf[7] = 0;
  WeightFitProblem p = ProblemFor(s);
  p.confidence = conf;
  SkinWeights w;
  WeightFitReport r;
  ASSERT_TRUE(FitWeights(p, WeightFitOptions(), &w, &r).ok());
  EXPECT_EQ(r.num_degenerate, 1);
  ExpectValidOutput(w, 4, 5);
}

TEST(WeightFitValidity, IdenticalJointsAreDegenerateButFit) {
  // Two joints with identical motion in every frame: the split between them is not determined.
  FitScene s = MakeFitScene(5, 60, 6, SkinningMethod::kLbs, 12);
  for (auto& frame : s.skinning) frame[4] = frame[3];
  testing::DeformScene(&s, SkinningMethod::kLbs);
  SkinWeights w;
  WeightFitReport r;
  ASSERT_TRUE(FitWeights(ProblemFor(s), WeightFitOptions(), &w, &r).ok());
  ExpectValidOutput(w, 4, 5);
  EXPECT_LT(r.rmse_after, 1e-7 * s.diagonal);
  // The split between the two is free; their sum is determined.
  const Eigen::MatrixXd d = DenseWeights(w, 5), truth = DenseWeights(s.weights, 5, true);
  EXPECT_LT((d.col(3) + d.col(4) - truth.col(3) - truth.col(4)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((d.leftCols(3) - truth.leftCols(3)).cwiseAbs().maxCoeff(), 1e-6);
}

// ---- Timing (run with --gtest_also_run_disabled_tests) -----------------------------------------------------

TEST(WeightFitTiming, DISABLED_TenThousandVertices) {
  const FitScene lbs = MakeFitScene(30, 10000, 20, SkinningMethod::kLbs, 13);
  const FitScene dqs = MakeFitScene(30, 10000, 20, SkinningMethod::kDqs, 13);
  for (int threads : {1, 2}) {
    WeightFitOptions o;
    o.num_threads = threads;
    WeightFitReport r;
    SkinWeights w;
    ASSERT_TRUE(FitWeights(ProblemFor(lbs), o, &w, &r).ok());
    const double err = (DenseWeights(w, 30) - DenseWeights(lbs.weights, 30, true)).cwiseAbs().maxCoeff();
    std::printf("LBS 10k x 20 x 30, %d thread(s): %.3f s, RMSE %.3g, max weight error %.3g\n", threads,
                r.time_seconds, r.rmse_after, err);
    o.method = SkinningMethod::kDqs;
    ASSERT_TRUE(FitWeights(ProblemFor(dqs), o, &w, &r).ok());
    const double err_d = (DenseWeights(w, 30) - DenseWeights(dqs.weights, 30, true)).cwiseAbs().maxCoeff();
    std::printf("DQS 10k x 20 x 30, %d thread(s): %.3f s, RMSE %.3g, max weight error %.3g, %d degenerate\n", threads,
                r.time_seconds, r.rmse_after, err_d, r.num_degenerate);
  }
}

}  // namespace
}  // namespace rigsolve
