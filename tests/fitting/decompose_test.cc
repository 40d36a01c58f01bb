#include "rigsolve/fitting/decompose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include <Eigen/LU>
#include <Eigen/QR>

#include "anderson.h"
#include "common/test_rigs.h"
#include "fitting/fit_fixtures.h"

namespace rigsolve {
namespace {

using testing::DenseWeights;
using testing::FitScene;
using testing::MakeFitScene;
using testing::MakeSceneOn;

DecomposeProblem ProblemFor(const FitScene& s) {
  DecomposeProblem p;
  p.rest = &s.rest;
  p.frames = s.frames;
  return p;
}

// For every recovered bone, the true joint sharing most weight with it; -1 entries or repeats mean a
// bone was lost or split.
std::vector<int> MatchBones(const FitScene& scene, const DecomposeResult& r) {
  const int nb = r.skeleton.num_joints(), nj = scene.skeleton.num_joints();
  const Eigen::MatrixXd overlap = DenseWeights(r.weights, nb).transpose() * DenseWeights(scene.weights, nj);
  std::vector<int> match(nb, -1);
  for (int b = 0; b < nb; ++b) {
    Eigen::Index j;
    if (overlap.row(b).maxCoeff(&j) > 0) match[b] = static_cast<int>(j);
  }
  return match;
}

bool IsPermutation(std::vector<int> m) {
  std::sort(m.begin(), m.end());
  for (size_t i = 0; i < m.size(); ++i) {
    if (m[i] != static_cast<int>(i)) return false;
  }
  return true;
}

std::set<std::pair<int, int>> Edges(std::span<const int> parents, std::span<const int> relabel) {
  std::set<std::pair<int, int>> e;
  for (size_t i = 0; i < parents.size(); ++i) {
    if (parents[i] == kNoParent) continue;
    const int a = relabel.empty() ? static_cast<int>(i) : relabel[i];
    const int b = relabel.empty() ? parents[i] : relabel[parents[i]];
    e.insert({std::min(a, b), std::max(a, b)});
  }
  return e;
}

TEST(DecomposeConvergence, RecoversEveryBoneOfLbsFrames) {
  int good = 0;
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const FitScene scene = MakeFitScene(6, 400, 12, SkinningMethod::kLbs, seed);
    DecomposeOptions o;
    o.num_bones = 6;
    std::vector<double> rmse;
    o.progress = [&](const DecomposeProgress& p) {
      if (p.stage == "alternate") rmse.push_back(p.rmse);
      return true;
    };
    DecomposeResult r;
    ASSERT_TRUE(Decompose(ProblemFor(scene), o, &r).ok());
    ASSERT_FALSE(rmse.empty());
    EXPECT_EQ(r.report.num_bones_used, 6);
    EXPECT_EQ(r.skeleton.num_joints(), 6);
    EXPECT_EQ(r.transforms.size(), scene.frames.size());
    EXPECT_EQ(r.poses.size(), scene.frames.size());
    EXPECT_LE(r.report.rmse, r.report.rmse_init);
    const bool ok = r.report.rmse < 1e-3 * scene.diagonal && IsPermutation(MatchBones(scene, r));
    if (!ok) ADD_FAILURE() << "seed " << seed << ": rmse " << r.report.rmse / scene.diagonal << " of the diagonal";
    good += ok;
  }
  EXPECT_EQ(good, 3);
}

TEST(DecomposeResult, PosesReproduceTheTransforms) {
  const FitScene scene = MakeFitScene(4, 300, 8, SkinningMethod::kLbs, 11);
  DecomposeOptions o;
  o.num_bones = 4;
  DecomposeResult r;
  ASSERT_TRUE(Decompose(ProblemFor(scene), o, &r).ok());
  std::vector<Affine3<double>> model(4), skin(4);
  for (size_t f = 0; f < r.poses.size(); ++f) {
    LocalToModel<double>(r.skeleton, r.poses[f].local, model);
    SkinningMatrices<double>(r.skeleton, model, skin);
    for (int b = 0; b < 4; ++b) EXPECT_LT((skin[b].matrix() - r.transforms[f][b].matrix()).norm(), 1e-9);
  }
  ASSERT_EQ(r.report.vertex_rmse.size(), 300u);
}

TEST(DecomposeResult, HierarchyMatchesTheTrueTreeWithLittleDrift) {
  struct Case { const char* name; Skeleton skeleton; };
  std::mt19937 tree_rng(5);
  std::vector<Case> cases;
  cases.push_back({"chain", testing::Chain(4, 0.6)});
  cases.push_back({"tree", testing::RandomTree(7, tree_rng)});
  for (Case& c : cases) {
    std::mt19937 rng(21);
    const int nj = c.skeleton.num_joints();
    const FitScene scene = MakeSceneOn(c.skeleton, 120 * nj, 16, SkinningMethod::kLbs, rng);
    DecomposeOptions o;
    o.num_bones = nj;
    o.hierarchy = true;
    DecomposeResult r;
    ASSERT_TRUE(Decompose(ProblemFor(scene), o, &r).ok()) << c.name;
    const std::vector<int> match = MatchBones(scene, r);
    ASSERT_TRUE(IsPermutation(match)) << c.name;
    EXPECT_EQ(Edges(r.parents, match), Edges(scene.skeleton.parents(), {})) << c.name;
    EXPECT_LT(r.report.max_joint_drift, 5e-3 * scene.diagonal) << c.name;
    EXPECT_LT(r.report.rmse_hierarchy, 1e-3 * scene.diagonal) << c.name;
    EXPECT_EQ(r.report.joint_drift.size(), static_cast<size_t>(nj));
    // Children stay attached: every joint's origin moves with its parent.
    for (size_t f = 0; f < r.poses.size(); ++f) {
      std::vector<Affine3<double>> model(nj);
      LocalToModel<double>(r.skeleton, r.poses[f].local, model);
      for (int j = 0; j < nj; ++j) {
        const int p = r.skeleton.parent(j);
        if (p == kNoParent) continue;
        const Eigen::Vector3d c_rest = r.bone_rest[j].translation();
        const double drift = (r.transforms[f][p] * c_rest - r.transforms[f][j] * c_rest).norm();
        EXPECT_LT(drift, 1e-9 * scene.diagonal);
      }
    }
  }
}

TEST(DecomposeResult, DeterministicForASeedAndThreadCount) {
  const FitScene scene = MakeFitScene(5, 400, 10, SkinningMethod::kLbs, 3);
  DecomposeOptions o;
  o.num_bones = 5;
  o.hierarchy = true;
  o.max_iterations = 5;
  DecomposeResult a, b, c;
  ASSERT_TRUE(Decompose(ProblemFor(scene), o, &a).ok());
  ASSERT_TRUE(Decompose(ProblemFor(scene), o, &b).ok());
  o.num_threads = 3;
  ASSERT_TRUE(Decompose(ProblemFor(scene), o, &c).ok());
  for (const DecomposeResult* x : {&b, &c}) {
    EXPECT_EQ(x->weights.joints, a.weights.joints);
    EXPECT_EQ(x->weights.weights, a.weights.weights);
    EXPECT_EQ(x->parents, a.parents);
    for (size_t f = 0; f < a.transforms.size(); ++f) {
      for (size_t j = 0; j < a.transforms[f].size(); ++j) {
        EXPECT_EQ(x->transforms[f][j].matrix(), a.transforms[f][j].matrix());
      }
    }
  }
}

TEST(DecomposeResult, ProgressCanStop) {
  const FitScene scene = MakeFitScene(3, 200, 6, SkinningMethod::kLbs, 4);
  DecomposeOptions o;
  o.num_bones = 3;
  int calls = 0;
  o.progress = [&](const DecomposeProgress& p) { return ++calls < 3 || p.stage == "init"; };
  DecomposeResult r;
  ASSERT_TRUE(Decompose(ProblemFor(scene), o, &r).ok());
  EXPECT_TRUE(r.report.stopped);
  EXPECT_EQ(r.skeleton.num_joints(), 3);
  EXPECT_EQ(r.weights.num_vertices(), 200);
}

TEST(DecomposeValidity, RejectsBadInput) {
  const FitScene scene = MakeFitScene(3, 50, 3, SkinningMethod::kLbs, 2);
  DecomposeOptions o;
  o.num_bones = 3;
  DecomposeResult r;
  auto fails = [&](DecomposeProblem p, DecomposeOptions opt, const std::string& needle) {
    const Status s = Decompose(p, opt, &r);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << needle;
    EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  };
  DecomposeProblem p = ProblemFor(scene);
  fails({}, o, "rest mesh is empty");
  DecomposeProblem no_frames = p;
  no_frames.frames = {};
  fails(no_frames, o, "no frames");
  std::vector<Points3d> frames = scene.frames;
  frames[1].conservativeResize(49, 3);
  DecomposeProblem short_frame = p;
  short_frame.frames = frames;
  fails(short_frame, o, "frame 1 has 49 vertices");
  frames = scene.frames;
  frames[2](7, 1) = std::numeric_limits<double>::quiet_NaN();
  DecomposeProblem nan = p;
  nan.frames = frames;
  fails(nan, o, "frame 2 holds NaN");
  DecomposeOptions zero = o;
  zero.num_bones = 0;
  fails(p, zero, "num_bones is 0");
  DecomposeOptions many = o;
  many.num_bones = 51;
  fails(p, many, "num_bones is 51");
  std::vector<uint32_t> tri = {0, 1, 50};
  DecomposeProblem bad_tri = p;
  bad_tri.triangles = tri;
  fails(bad_tri, o, "triangle index 50");
  DecomposeOptions bad_method = o;
  bad_method.method = SkinningMethod::kCor;
  fails(p, bad_method, "method");
  DecomposeOptions bad = o;
  bad.acceleration_depth = 21;
  fails(p, bad, "acceleration_depth must be in [0, 20]");
  bad = o;
  bad.init_oversegment = 0.5;
  fails(p, bad, "init_oversegment must be in [1, 8]");
  bad.init_oversegment = std::numeric_limits<double>::quiet_NaN();
  fails(p, bad, "init_oversegment must be in [1, 8]");
  bad = o;
  bad.max_bone_swaps = -1;
  fails(p, bad, "max_bone_swaps is negative");
}

TEST(DecomposeResult, JointPointOfARevoluteJoint) {
  // Bone b rotates about the point (1, 2, 3) relative to a fixed bone a; the axis is left free and
  // the anchor picks the point on it.
  std::vector<Affine3<double>> a(6, Affine3<double>::Identity()), b(6);
  const Eigen::Vector3d c(1, 2, 3);
  for (int f = 0; f < 6; ++f) {
    b[f] = Eigen::Translation3d(c) * Eigen::AngleAxisd(0.3 * f, Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(-c);
  }
  double drift = 1;
  const Eigen::Vector3d j = internal::JointPoint(a, b, Eigen::Vector3d(1, 2, 5), 1e-6, &drift);
  EXPECT_LT((j - Eigen::Vector3d(1, 2, 5)).norm(), 1e-5);
  EXPECT_LT(drift, 1e-5);
}

}  // namespace
}  // namespace rigsolve

namespace rigsolve {
namespace {

// Anderson acceleration (fitting/src/anderson.h) on a linear fixed-point iteration x <- M x + b whose
// contraction is slow (spectral radius 0.95): plain iteration gains ~0.95 per step; the accelerated one
// ends over a thousand times closer to the fixed point after the same 40 steps.
TEST(AndersonAccelerator, SpeedsUpALinearContraction) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0, 1);
  const int dim = 20;
  Eigen::MatrixXd q = Eigen::MatrixXd::NullaryExpr(dim, dim, [&] { return n(rng); });
  q = Eigen::HouseholderQR<Eigen::MatrixXd>(q).householderQ();
  Eigen::VectorXd eig = Eigen::VectorXd::LinSpaced(dim, 0.1, 0.95);
  const Eigen::MatrixXd m = q * eig.asDiagonal() * q.transpose();
  const Eigen::VectorXd b = Eigen::VectorXd::NullaryExpr(dim, [&] { return n(rng); });
  const Eigen::VectorXd fixed = (Eigen::MatrixXd::Identity(dim, dim) - m).lu().solve(b);
  Eigen::VectorXd plain = Eigen::VectorXd::Zero(dim), x = plain;
  internal::AndersonAccelerator aa(5);
  for (int it = 0; it < 40; ++it) {
    plain = m * plain + b;
    x = aa.Step(x, m * x + b);
  }
  const double plain_error = (plain - fixed).norm() / fixed.norm(), error = (x - fixed).norm() / fixed.norm();
  std::printf("[ anderson ] after 40 steps: plain %.1e, accelerated %.1e (relative)\n", plain_error, error);
  EXPECT_GT(plain_error, 1e-2);
  EXPECT_LT(error, 1e-3 * plain_error);
  aa.Reset();  // after a reset the first step is the plain one
  const Eigen::VectorXd y = Eigen::VectorXd::Ones(dim);
  EXPECT_EQ(aa.Step(y, m * y + b), m * y + b);
}

}  // namespace
}  // namespace rigsolve
