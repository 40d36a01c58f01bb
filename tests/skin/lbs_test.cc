// Linear blend skinning: invariants on a generated cylinder over a 3-joint chain, SkinLbs errors, normals,
// and Jacobians through ceres::Jet (w.r.t. pose parameters and w.r.t. weights) against finite differences.
#include "rigsolve/skin/lbs.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/quaternion.h"

#include "common/test_rigs.h"

namespace rigsolve {
namespace {

using namespace rigsolve::testing;  // NOLINT: shared fixtures (common/test_rigs.h)

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

// ---------------------------------------------------------------------------------------------------
// Fixtures, all generated here.

// A 3-joint chain up +y (joints at y = 0, 1, 2 at rest, with small rest twists), bound at rest: its
// inverse bind matrices are the inverse rest model transforms.
Skeleton Chain3() {
  RawSkeleton raw;
  raw.joints.resize(3);
  for (int i = 0; i < 3; ++i) {
    raw.joints[i].name = JointName(i);
    raw.joints[i].parent = i - 1;
    raw.joints[i].rest_local.translation = i == 0 ? Vector3d::Zero() : Vector3d(0, 1, 0);
    raw.joints[i].rest_local.rotation = AngleAxisToQuaternion(Vector3d(0, 0.1 * i, 0));
  }
  const Skeleton unbound = *Skeleton::Build(raw);
  std::vector<Affine3<double>> model(3);
  LocalToModel<double>(unbound, unbound.rest_locals(), model);
  for (int i = 0; i < 3; ++i) raw.joints[i].inverse_bind = model[i].inverse();
  return *Skeleton::Build(raw);
}

// A cylinder of radius 0.3 from y = 0 to y = 2: 17 rings (every 0.125, exact in float) of 8 vertices.
constexpr int kRings = 17, kSegments = 8;
Points3d Cylinder() {
  Points3d p(kRings * kSegments, 3);
  for (int r = 0; r < kRings; ++r) {
    for (int s = 0; s < kSegments; ++s) {
      const double a = 2 * 3.14159265358979323846 * s / kSegments;
      p.row(r * kSegments + s) << 0.3 * std::cos(a), 0.125 * r, 0.3 * std::sin(a);
    }
  }
  return p;
}

// Hat-function weights along the chain: a vertex at height y is shared by the joints just below and
// above it, in proportion to closeness; rows sum to one exactly.
SkinWeights ChainWeights(const Points3d& rest) {
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 2);
  for (int v = 0; v < rest.rows(); ++v) {
    const double y = rest(v, 1);
    const int lower = y < 1 ? 0 : 1;
    w.joint(v, 0) = static_cast<uint16_t>(lower);
    w.joint(v, 1) = static_cast<uint16_t>(lower + 1);
    w.weight(v, 1) = static_cast<float>(y - lower);
    w.weight(v, 0) = 1.0f - w.weight(v, 1);
  }
  return w;
}

Points3d SkinOrDie(std::span<const Affine3<double>> skinning, const Points3d& rest, const SkinWeights& w) {
  Points3d out;
  const Status status = SkinLbs(skinning, rest, w, &out);
  EXPECT_TRUE(status.ok()) << status.ToString();
  return out;
}

double MaxRowDistance(const Points3d& a, const Points3d& b) { return (a - b).rowwise().norm().maxCoeff(); }

// A random pose of the chain: rotations everywhere, translations and non-uniform scales when asked.
Pose RandomPose(std::mt19937& rng, const Skeleton& s, bool scaled) {
  Pose p = RestPose(s);
  for (Transform<double>& l : p.local) {
    l.rotation = RandomRotation(rng);
    l.translation += RandomVector(rng, -0.2, 0.2);
    if (scaled) l.scale = RandomVector(rng, 0.7, 1.4);
  }
  return p;
}

// ---------------------------------------------------------------------------------------------------
// Invariants

TEST(LbsResult, IdentityPoseGivesRestMesh) {
  const Skeleton s = Chain3();
  const Points3d rest = Cylinder();
  const SkinWeights w = ChainWeights(rest);
  EXPECT_LT(MaxRowDistance(SkinOrDie(SkinningFor(s, RestPose(s)), rest, w), rest), 1e-12);
  // Identity skinning matrices with any normalised weights give the rest mesh too.
  std::mt19937 rng(1);
  SkinWeights random = SkinWeights::Zeros(static_cast<int>(rest.rows()), 3);
  for (size_t i = 0; i < random.weights.size(); ++i) {
    random.joints[i] = static_cast<uint16_t>(rng() % 3);
    random.weights[i] = std::uniform_real_distribution<float>(0, 1)(rng);
  }
  random.Normalize();
  const std::vector<Affine3<double>> identity(3, Affine3<double>::Identity());
  EXPECT_LT(MaxRowDistance(SkinOrDie(identity, rest, random), rest), 1e-6);  // float weights sum to 1 +- 1e-7
}

TEST(LbsResult, SingleRigidBoneMovesVerticesRigidly) {
  const Skeleton s = Chain3();
  const Points3d rest = Cylinder();
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 1);
  for (int v = 0; v < rest.rows(); ++v) { w.joint(v, 0) = 1; w.weight(v, 0) = 1; }
  std::mt19937 rng(2);
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<Affine3<double>> skinning = SkinningFor(s, RandomPose(rng, s, /*scaled=*/false));
    const Points3d out = SkinOrDie(skinning, rest, w);
    for (int a = 0; a < rest.rows(); a += 7) {
      EXPECT_LT((out.row(a).transpose() - skinning[1] * rest.row(a).transpose()).norm(), 1e-12);
      for (int b = 0; b < rest.rows(); b += 5) {
        EXPECT_NEAR((out.row(a) - out.row(b)).norm(), (rest.row(a) - rest.row(b)).norm(), 1e-12);
      }
    }
  }
}

TEST(LbsResult, RingsOnAJointFollowItRigidly) {
  // In the blended mesh, the rings at y = 0, 1, 2 have all their weight on one joint each.
  const Skeleton s = Chain3();
  const Points3d rest = Cylinder();
  const SkinWeights w = ChainWeights(rest);
  std::mt19937 rng(3);
  const std::vector<Affine3<double>> skinning = SkinningFor(s, RandomPose(rng, s, /*scaled=*/false));
  const Points3d out = SkinOrDie(skinning, rest, w);
  for (int joint = 0; joint < 3; ++joint) {
    const int ring = joint * (kRings - 1) / 2;
    for (int k = 0; k < kSegments; ++k) {
      const int v = ring * kSegments + k;
      EXPECT_LT((out.row(v).transpose() - skinning[joint] * rest.row(v).transpose()).norm(), 1e-12) << v;
    }
  }
}

TEST(LbsResult, GlobalRigidMotionOfRootMovesResultRigidly) {
  const Skeleton s = Chain3();
  const Points3d rest = Cylinder();
  const SkinWeights w = ChainWeights(rest);
  std::mt19937 rng(4);
  for (int trial = 0; trial < 5; ++trial) {
    Pose pose = RandomPose(rng, s, /*scaled=*/true);
    const Points3d before = SkinOrDie(SkinningFor(s, pose), rest, w);
    const Transform<double> g = RandomRigid(rng);
    pose.local[0] = g * pose.local[0];  // exact: g has unit scale
    const Points3d after = SkinOrDie(SkinningFor(s, pose), rest, w);
    for (int v = 0; v < rest.rows(); ++v) {
      EXPECT_LT((after.row(v).transpose() - g * before.row(v).transpose()).norm(), 1e-12) << v;
    }
  }
}

TEST(LbsResult, PartitionOfUnity) {
  // Weights summing to one over joints that share a matrix A give A's image, whatever A is.
  std::mt19937 rng(5);
  Affine3<double> a;
  for (int c = 0; c < 3; ++c) a.linear().col(c) = RandomVector(rng, -1, 1);
  a.linear() += 2 * Matrix3d::Identity();  // a general (sheared, non-rigid) linear part
  a.translation() = RandomVector(rng, -1, 1);
  const std::vector<Affine3<double>> skinning(4, a);
  const Points3d rest = Cylinder();
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 4);
  for (size_t i = 0; i < w.weights.size(); ++i) {
    w.joints[i] = static_cast<uint16_t>(rng() % 4);
    w.weights[i] = std::uniform_real_distribution<float>(0.01f, 1)(rng);
  }
  w.Normalize();
  const Points3d out = SkinOrDie(skinning, rest, w);
  for (int v = 0; v < rest.rows(); ++v) {
    const Vector3d expected = a * rest.row(v).transpose();
    EXPECT_LT((out.row(v).transpose() - expected).norm(), 1e-6 * (1 + expected.norm())) << v;
  }
}

TEST(LbsResult, WeightsAreUsedAsGiven) {
  // Not normalised inside: rows summing to one half put vertices halfway to the origin.
  const Points3d rest = Cylinder();
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 2);
  for (int v = 0; v < rest.rows(); ++v) { w.weight(v, 0) = 0.25f; w.joint(v, 1) = 1; w.weight(v, 1) = 0.25f; }
  const std::vector<Affine3<double>> identity(2, Affine3<double>::Identity());
  EXPECT_LT(MaxRowDistance(SkinOrDie(identity, rest, w), Points3d(0.5 * rest)), 1e-15);
}

// ---------------------------------------------------------------------------------------------------
// SkinLbs validity

TEST(LbsValidity, RejectsVertexCountMismatch) {
  const Points3d rest = Cylinder();
  const SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()) - 1, 2);
  const std::vector<Affine3<double>> identity(3, Affine3<double>::Identity());
  Points3d out;
  const Status s = SkinLbs(identity, rest, w, &out);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("136 vertices"), std::string::npos) << s.message();
}

TEST(LbsValidity, RejectsBadWeights) {
  const Points3d rest = Cylinder();
  const std::vector<Affine3<double>> identity(3, Affine3<double>::Identity());
  Points3d out;
  {
    SkinWeights w = ChainWeights(rest);
    w.weight(3, 0) = std::numeric_limits<float>::quiet_NaN();
    const Status s = SkinLbs(identity, rest, w, &out);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("vertex 3"), std::string::npos) << s.message();
  }
  {
    // A joint past the skinning matrices given (3 here): Validate's out-of-range code comes through.
    SkinWeights w = ChainWeights(rest);
    w.joint(10, 1) = 3;
    w.weight(10, 1) = 0.5f;
    const Status s = SkinLbs(identity, rest, w, &out);
    EXPECT_EQ(s.code(), StatusCode::kOutOfRange);
    EXPECT_NE(s.message().find("vertex 10"), std::string::npos) << s.message();
  }
  {
    SkinWeights w = ChainWeights(rest);
    w.weight(0, 0) = -0.5f;
    EXPECT_EQ(SkinLbs(identity, rest, w, &out).code(), StatusCode::kInvalidArgument);
  }
}

// ---------------------------------------------------------------------------------------------------
// Normals

// Three random invertible, orientation-preserving affine maps with non-uniform scale.
std::vector<Affine3<double>> RandomScaledSkinning(std::mt19937& rng) {
  std::vector<Affine3<double>> m(3);
  for (Affine3<double>& a : m) {
    a.linear() = RandomRotation(rng).toRotationMatrix() * RandomVector(rng, 0.5, 2).asDiagonal();
    a.translation() = RandomVector(rng, -1, 1);
  }
  return m;
}

TEST(LbsResult, BlendedLinearIsWeightedSum) {
  std::mt19937 rng(6);
  const std::vector<Affine3<double>> m = RandomScaledSkinning(rng);
  const uint16_t joints[] = {2, 0, 1};
  const double weights[] = {0.5, 0.3, 0.0};
  const Matrix3d blended = LbsBlendedLinear<double, double>(m, joints, weights, 3);
  EXPECT_LT((blended - (0.5 * m[2].linear() + 0.3 * m[0].linear())).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(LbsResult, NormalIsInverseTransposeDirection) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const std::vector<Affine3<double>> m = RandomScaledSkinning(rng);
    const uint16_t joints[] = {0, 1, 2};
    const float weights[] = {0.5f, 0.3f, 0.2f};
    const Matrix3d blend = LbsBlendedLinear<double, float>(m, joints, weights, 3);
    if (blend.determinant() <= 0.05) continue;  // the cofactor form promises the direction for det > 0
    const Vector3d n = RandomVector(rng, -1, 1).normalized();
    const Vector3d got = LbsNormal<double, float>(m, joints, weights, 3, n);
    const Vector3d expected = (blend.inverse().transpose() * n).normalized();
    EXPECT_LT((got - expected).norm(), 1e-12);
    // What makes it the right normal: still perpendicular to every deformed tangent.
    const Vector3d tangent = n.unitOrthogonal();
    EXPECT_NEAR(got.dot(blend * tangent), 0.0, 1e-12);
  }
}

TEST(LbsResult, NormalOfRigidBoneIsRotated) {
  std::mt19937 rng(8);
  const Transform<double> r = RandomRigid(rng);
  const std::vector<Affine3<double>> m = {r.ToAffine()};
  const uint16_t joints[] = {0};
  const float weights[] = {1.0f};
  const Vector3d n = Vector3d(1, 2, -1).normalized();
  EXPECT_LT((LbsNormal<double, float>(m, joints, weights, 1, n) - r.rotation * n).norm(), 1e-12);
}

TEST(LbsResult, NormalOfDegenerateBlendIsUnchanged) {
  const std::vector<Affine3<double>> m = {Affine3<double>::Identity()};
  const uint16_t joints[] = {0, 0};
  const float weights[] = {0.0f, 0.0f};
  const Vector3d n(0, 0, 1);
  EXPECT_EQ((LbsNormal<double, float>(m, joints, weights, 2, n)), n);
}

// ---------------------------------------------------------------------------------------------------
// Jacobians

// Pose parameters: per joint of Chain3, rotation vector (3) and translation (3); scales stay fixed.
constexpr int kPoseParams = 18;
using PoseJet = ceres::Jet<double, kPoseParams>;

// A few vertices with three random influences each (every joint gets a say somewhere).
struct VertexSample {
  Points3d rest;
  SkinWeights weights;
};
VertexSample JacobianVertices(std::mt19937& rng) {
  VertexSample s;
  s.rest.resize(6, 3);
  s.weights = SkinWeights::Zeros(6, 3);
  for (int v = 0; v < 6; ++v) {
    s.rest.row(v) = RandomVector(rng, -0.5, 2.5).transpose();
    for (int i = 0; i < 3; ++i) {
      s.weights.joint(v, i) = static_cast<uint16_t>(i);
      s.weights.weight(v, i) = std::uniform_real_distribution<float>(0.1f, 1)(rng);
    }
  }
  s.weights.Normalize();
  return s;
}

// Posed positions of the sample's vertices (3 per vertex) for pose parameters x, through FK.
template <typename T>
std::vector<T> SkinnedPositions(const Skeleton& s, const std::vector<Vector3d>& scales, const VertexSample& vs,
                                const T* x) {
  std::vector<Transform<T>> local(3);
  for (int j = 0; j < 3; ++j) {
    local[j].rotation = AngleAxisToQuaternion(Vector3<T>(x[6 * j], x[6 * j + 1], x[6 * j + 2]));
    local[j].translation = Vector3<T>(x[6 * j + 3], x[6 * j + 4], x[6 * j + 5]);
    local[j].scale = scales[j].cast<T>();
  }
  std::vector<Affine3<T>> model(3), skinning(3);
  LocalToModel<T>(s, local, model);
  SkinningMatrices<T>(s, model, skinning);
  std::vector<T> out;
  const int k = vs.weights.influences;
  for (int v = 0; v < vs.rest.rows(); ++v) {
    const Vector3<T> rest = vs.rest.row(v).transpose().cast<T>();
    const Vector3<T> p = LbsPoint<T, float>(skinning, &vs.weights.joints[v * k], &vs.weights.weights[v * k], k, rest);
    for (int r = 0; r < 3; ++r) out.push_back(p(r));
  }
  return out;
}

void ExpectPoseJacobianMatches(const std::vector<double>& x) {
  const Skeleton s = Chain3();
  std::mt19937 rng(9);
  const std::vector<Vector3d> scales = {Vector3d(1.2, 0.8, 1.0), Vector3d(0.9, 1.3, 0.7), Vector3d(1.1, 1.0, 0.6)};
  const VertexSample vs = JacobianVertices(rng);
  std::vector<PoseJet> xj(kPoseParams);
  for (int i = 0; i < kPoseParams; ++i) xj[i] = PoseJet(x[i], i);
  const std::vector<PoseJet> f = SkinnedPositions<PoseJet>(s, scales, vs, xj.data());
  const std::vector<double> f0 = SkinnedPositions<double>(s, scales, vs, x.data());
  constexpr double kStep = 1e-6;
  int nonzero = 0;
  for (int i = 0; i < kPoseParams; ++i) {
    std::vector<double> xp = x, xm = x;
    xp[i] += kStep;
    xm[i] -= kStep;
    const std::vector<double> fp = SkinnedPositions<double>(s, scales, vs, xp.data());
    const std::vector<double> fm = SkinnedPositions<double>(s, scales, vs, xm.data());
    for (size_t o = 0; o < f.size(); ++o) {
      EXPECT_NEAR(f[o].a, f0[o], 1e-14);
      const double fd = (fp[o] - fm[o]) / (2 * kStep);
      ASSERT_TRUE(std::isfinite(f[o].v[i])) << "output " << o << " param " << i;
      EXPECT_NEAR(f[o].v[i], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "output " << o << " param " << i;
      if (std::abs(fd) > 1e-3) ++nonzero;
    }
  }
  EXPECT_GT(nonzero, kPoseParams * 6);  // not a vacuous pass: every parameter moves several vertices
}

TEST(LbsJacobian, PoseParametersMatchFiniteDifferences) {
  std::mt19937 rng(10);
  std::vector<double> x(kPoseParams);
  for (double& v : x) v = std::uniform_real_distribution<double>(-1, 1)(rng);
  ExpectPoseJacobianMatches(x);
}

TEST(LbsJacobian, PoseParametersAtZeroRotation) {
  // Zero rotation vectors: the Jet-safe branch of AngleAxisToQuaternion.
  std::vector<double> x(kPoseParams, 0.0);
  x[4] = 0.1;  // some translation
  x[9] = -0.2;
  ExpectPoseJacobianMatches(x);
}

// Weights as parameters (fitting weights): T = W = Jet with one derivative slot per influence.
constexpr int kInfluences = 3;
using WeightJet = ceres::Jet<double, kInfluences>;

TEST(LbsJacobian, WeightsMatchFiniteDifferences) {
  const Skeleton s = Chain3();
  std::mt19937 rng(11);
  const std::vector<Affine3<double>> skinning = SkinningFor(s, RandomPose(rng, s, /*scaled=*/true));
  std::vector<Affine3<WeightJet>> skinning_jet;
  for (const Affine3<double>& m : skinning) skinning_jet.push_back(m.cast<WeightJet>());
  const uint16_t joints[kInfluences] = {0, 1, 2};
  const Vector3d rest(0.2, 1.4, -0.1);

  // The last weight is exactly zero, as a nearest-bone initialisation leaves most of them: its
  // derivative must still be there, or a fitter could never turn that influence on.
  for (const std::vector<double>& w : {std::vector<double>{0.6, 0.4, 0.0}, std::vector<double>{0.2, 0.5, 0.3}}) {
    WeightJet wj[kInfluences];
    for (int i = 0; i < kInfluences; ++i) wj[i] = WeightJet(w[i], i);
    const Vector3<WeightJet> p =
        LbsPoint<WeightJet, WeightJet>(skinning_jet, joints, wj, kInfluences, rest.cast<WeightJet>());
    const Vector3<WeightJet> n =
        LbsNormal<WeightJet, WeightJet>(skinning_jet, joints, wj, kInfluences, Vector3d(0, 0, 1).cast<WeightJet>());
    constexpr double kStep = 1e-6;
    for (int i = 0; i < kInfluences; ++i) {
      std::vector<double> wp = w, wm = w;
      wp[i] += kStep;
      wm[i] -= kStep;
      const Vector3d pd = (LbsPoint<double, double>(skinning, joints, wp.data(), kInfluences, rest) -
                           LbsPoint<double, double>(skinning, joints, wm.data(), kInfluences, rest)) / (2 * kStep);
      const Vector3d nd = (LbsNormal<double, double>(skinning, joints, wp.data(), kInfluences, Vector3d(0, 0, 1)) -
                           LbsNormal<double, double>(skinning, joints, wm.data(), kInfluences, Vector3d(0, 0, 1))) /
                          (2 * kStep);
      // The point is linear in the weights: its derivative is the joint's image of the rest point.
      EXPECT_LT((pd - skinning[joints[i]] * rest).norm(), 1e-8);
      for (int r = 0; r < 3; ++r) {
        EXPECT_NEAR(p(r).v[i], pd(r), 1e-6 * std::max(1.0, std::abs(pd(r)))) << "weight " << i << " row " << r;
        EXPECT_NEAR(n(r).v[i], nd(r), 1e-6 * std::max(1.0, std::abs(nd(r)))) << "weight " << i << " row " << r;
      }
    }
  }
}

}  // namespace
}  // namespace rigsolve
