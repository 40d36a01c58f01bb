// Issue 6's generated sequences (tests/common/generated_sequences.h): the generator's own invariants,
// and weights fitted from the true transforms, LBS frames with the LBS model and DQS frames with the DQS
// model (issue: mean absolute weight error below 1e-4, RMSE below 1e-5 of the diagonal).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <Eigen/SVD>

#include "common/generated_sequences.h"
#include "fitting/fit_fixtures.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/skin/volume.h"

namespace rigsolve {
namespace {

using testing::DeformSequence;
using testing::DenseWeights;
using testing::GeneratedSequence;
using testing::MakeSequence;
using testing::SequenceParams;
using testing::SequenceShape;

// Spans the ranges (5–30 bones, 3,000–20,000 vertices, 50–100 frames) with five sequences; the
// weight fit runs DQS on all but the largest (DQS there alone takes ~10 s: see the LBS/DQS times printed).
std::vector<SequenceParams> Cases() {
  const auto p = [](SequenceShape shape, int bones, int vertices, int frames, unsigned seed) {
    return testing::Params(shape, bones, vertices, frames, seed);
  };
  return {p(SequenceShape::kTube, 5, 3000, 50, 1), p(SequenceShape::kTube, 16, 8000, 100, 2),
          p(SequenceShape::kCreature, 9, 6000, 60, 3), p(SequenceShape::kCreature, 30, 3000, 50, 5),
          p(SequenceShape::kCreature, 30, 19900, 100, 4)};
}

std::string Name(const SequenceParams& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "%s %d bones, %d vertices, %d frames",
                p.shape == SequenceShape::kTube ? "tube" : "creature", p.bones, p.vertices, p.frames);
  return buf;
}

// One generated sequence per case (LBS frames), made once for the whole executable.
const GeneratedSequence& Sequence(const SequenceParams& p) {
  static std::map<std::string, GeneratedSequence> cache;
  const std::string key = Name(p) + " seed " + std::to_string(p.seed);
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, MakeSequence(p)).first;
  return it->second;
}

double RotationAngle(const Eigen::Matrix3d& r) { return Eigen::AngleAxisd(r).angle(); }

// Over the vertices with two or more influences: the smallest singular value, per frame, of the
// trajectory differences M_b p − M_a p (a the vertex's largest influence, b the others), i.e. how far
// apart the influences carry the vertex. Zero would make its split between them unidentifiable.
double MinSeparation(const GeneratedSequence& g) {
  double least = std::numeric_limits<double>::infinity();
  const int nf = static_cast<int>(g.skinning.size());
  for (int v = 0; v < g.rest.rows(); ++v) {
    std::vector<int> joints;
    for (int i = 0; i < g.weights.influences; ++i) {
      if (g.weights.weight(v, i) > 0) joints.push_back(g.weights.joint(v, i));
    }
    if (joints.size() < 2) continue;
    const Eigen::Vector3d p = g.rest.row(v).transpose();
    Eigen::MatrixXd d(3 * nf, joints.size() - 1);
    for (int f = 0; f < nf; ++f) {
      for (size_t i = 1; i < joints.size(); ++i) {
        d.block<3, 1>(3 * f, i - 1) = g.skinning[f][joints[i]] * p - g.skinning[f][joints[0]] * p;
      }
    }
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(d);
    least = std::min(least, svd.singularValues().minCoeff() / std::sqrt(nf));
  }
  return least;
}

TEST(GeneratedSequenceValidity, MeetsItsContract) {
  for (const SequenceParams& p : Cases()) {
    SCOPED_TRACE(Name(p));
    const GeneratedSequence& g = Sequence(p);
    const int nv = static_cast<int>(g.rest.rows()), nj = g.skeleton.num_joints();
    EXPECT_EQ(nj, p.bones);
    EXPECT_GE(nv, p.vertices);
    EXPECT_LT(nv, p.vertices + 100);
    ASSERT_EQ(g.weights.num_vertices(), nv);
    ASSERT_TRUE(g.weights.Validate(nj).ok());
    ASSERT_EQ(g.skinning.size(), static_cast<size_t>(p.frames));
    ASSERT_EQ(g.frames.size(), static_cast<size_t>(p.frames));

    // Weights: at most 4 non-zero, summing to exactly one in float; every bone used.
    std::vector<int> histogram(5, 0);
    std::vector<double> bone_weight(nj, 0);
    for (int v = 0; v < nv; ++v) {
      float sum = 0;
      int nonzero = 0;
      for (int i = 0; i < g.weights.influences; ++i) {
        sum += g.weights.weight(v, i);
        nonzero += g.weights.weight(v, i) > 0;
        bone_weight[g.weights.joint(v, i)] += g.weights.weight(v, i);
      }
      ASSERT_EQ(sum, 1.0f) << "vertex " << v;
      ASSERT_GE(nonzero, 1);
      ++histogram[nonzero];
    }
    for (int j = 0; j < nj; ++j) EXPECT_GT(bone_weight[j], 10) << "bone " << j;

    // A closed mesh wound outward: every edge in exactly two triangles, once each way; positive volume.
    ASSERT_EQ(g.triangles.size() % 3, 0u);
    const Status closed = CheckClosedMesh(nv, g.triangles);
    ASSERT_TRUE(closed.ok()) << closed.message();
    const Result<double> volume = ClosedMeshVolume(g.rest, g.triangles);
    ASSERT_TRUE(volume.ok());
    EXPECT_GT(*volume, 0);

    // The rest pose reproduces the rest mesh under both methods.
    const std::vector<Affine3<double>> rest_skinning = testing::SkinningFor(g.skeleton, RestPose(g.skeleton));
    for (SkinningMethod m : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
      SkinMeshInput in;
      in.method = m;
      in.skinning = rest_skinning;
      in.rest = &g.rest;
      in.weights = &g.weights;
      Points3d out, normals;
      ASSERT_TRUE(SkinMesh(in, &out, &normals).ok());
      EXPECT_LT((out - g.rest).cwiseAbs().maxCoeff(), 1e-12 * g.diagonal);
    }

    // Rigid skinning matrices; each joint's rotation relative to its parent (its local rotation: the rest
    // rotations are the identity) within bend + twist, and the motion smooth from frame to frame.
    double max_relative = 0, max_step = 0, max_root_shift = 0;  // radians, metres
    for (size_t f = 0; f < g.frames.size(); ++f) {
      ASSERT_TRUE(g.frames[f].allFinite());
      for (int j = 0; j < nj; ++j) {
        const Eigen::Matrix3d r = g.skinning[f][j].linear();
        ASSERT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-12);
        const int parent = g.skeleton.parent(j);
        if (parent != kNoParent) {
          max_relative = std::max(max_relative, RotationAngle(g.skinning[f][parent].linear().transpose() * r));
        } else {
          const Eigen::Vector3d shift = g.skinning[f][j].translation() - g.skinning[0][j].translation();
          max_root_shift = std::max(max_root_shift, shift.norm());
        }
        if (f > 0) max_step = std::max(max_step, RotationAngle(g.skinning[f - 1][j].linear().transpose() * r));
      }
    }
    EXPECT_LE(max_relative, p.max_bend + p.max_twist + 1e-9);
    EXPECT_GT(max_relative, 0.3);
    EXPECT_GT(max_root_shift, 0.01 * g.diagonal);
    const double separation = MinSeparation(g);
    EXPECT_GT(separation, 1e-4 * g.diagonal);
    std::printf("%s: V %d, %zu triangles, diagonal %.3f m, influences 1/2/3/4: %d/%d/%d/%d, largest relative "
                "rotation %.1f deg, largest model-space step of a joint between frames %.1f deg, least influence "
                "separation %.3g of the diagonal\n",
                Name(p).c_str(), nv, g.triangles.size() / 3, g.diagonal, histogram[1], histogram[2], histogram[3],
                histogram[4], max_relative * 180 / testing::kPi, max_step * 180 / testing::kPi,
                separation / g.diagonal);
  }
}

TEST(GeneratedSequenceValidity, DeterministicAndMethodIndependent) {
  SequenceParams p;
  p.shape = SequenceShape::kCreature;
  p.bones = 12;
  p.vertices = 3000;
  p.frames = 50;
  p.seed = 9;
  const GeneratedSequence a = MakeSequence(p);
  const GeneratedSequence b = MakeSequence(p);
  ASSERT_EQ(a.rest.rows(), b.rest.rows());
  EXPECT_EQ(a.rest, b.rest);
  EXPECT_EQ(a.weights.joints, b.weights.joints);
  EXPECT_EQ(a.weights.weights, b.weights.weights);
  for (size_t f = 0; f < a.frames.size(); ++f) EXPECT_EQ(a.frames[f], b.frames[f]);
  p.method = SkinningMethod::kDqs;
  GeneratedSequence d = MakeSequence(p);
  EXPECT_EQ(a.weights.weights, d.weights.weights);
  EXPECT_EQ(a.skinning[7][3].matrix(), d.skinning[7][3].matrix());
  EXPECT_GT((a.frames[20] - d.frames[20]).cwiseAbs().maxCoeff(), 1e-4);  // LBS and DQS differ
  DeformSequence(&d, SkinningMethod::kLbs);
  EXPECT_EQ(a.frames[20], d.frames[20]);
  p.seed = 10;
  EXPECT_NE(MakeSequence(p).weights.weights, a.weights.weights);
  for (int bones = 5; bones <= 30; ++bones) {  // every creature size builds, one joint per bone
    p.bones = bones;
    p.frames = 2;
    EXPECT_EQ(MakeSequence(p).skeleton.num_joints(), bones);
  }
}

// Weights from the true transforms: the thresholds, LBS frames with LBS and DQS with DQS.
TEST(GeneratedSequenceResult, WeightFitFromTrueTransformsRecoversTheWeights) {
  std::vector<SequenceParams> cases = Cases();
  if (testing::kSanitizedBuild) cases.resize(1);  // the smallest; the release build runs them all
  for (const SequenceParams& p : cases) {
    for (SkinningMethod method : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
      if (method == SkinningMethod::kDqs && p.vertices > 10000) continue;
      SCOPED_TRACE(Name(p) + " " + SkinningMethodName(method));
      // The cached LBS sequence by reference; a copy only to deform it the other way.
      const GeneratedSequence& cached = Sequence(p);
      GeneratedSequence deformed;
      if (method != SkinningMethod::kLbs) {
        deformed = cached;
        DeformSequence(&deformed, method);
      }
      const GeneratedSequence& g = method != SkinningMethod::kLbs ? deformed : cached;
      const int nj = g.skeleton.num_joints();
      WeightFitProblem problem;
      problem.rest = &g.rest;
      problem.skinning = g.skinning;
      problem.frames = g.frames;
      problem.triangles = g.triangles;
      WeightFitOptions options;
      options.method = method;
      SkinWeights w;
      WeightFitReport report;
      ASSERT_TRUE(FitWeights(problem, options, &w, &report).ok());
      const Eigen::MatrixXd error = DenseWeights(w, nj, true) - DenseWeights(g.weights, nj);
      const double mean_abs = error.cwiseAbs().mean();
      const double mean_l1 = error.cwiseAbs().rowwise().sum().mean();
      std::printf("%s, %s: weight error mean |e| %.3g (per vertex L1 %.3g, max %.3g), RMSE %.3g of the diagonal "
                  "(max %.3g), %d degenerate, %d pruned, %.2f s\n",
                  Name(p).c_str(), SkinningMethodName(method), mean_abs, mean_l1, error.cwiseAbs().maxCoeff(),
                  report.rmse_after / g.diagonal, report.max_error / g.diagonal, report.num_degenerate,
                  report.num_pruned, report.time_seconds);
      EXPECT_LT(mean_abs, 1e-4);   // the measure, over the V x J entries
      EXPECT_LT(mean_l1, 1e-4);    // stricter: per vertex, the sum over its joints
      EXPECT_LT(report.rmse_after, 1e-5 * g.diagonal);
    }
  }
}

}  // namespace
}  // namespace rigsolve
