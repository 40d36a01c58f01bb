// Morph targets (skin/morph_targets.h): ApplyMorphTargets' known answers (zero weights give the base
// exactly, linearity in the weights, attributes a target lacks add nothing, in place), every failure
// the header lists, and SkinMesh with morph targets against SkinMesh of ApplyMorphTargets' result
// (positions and normals, LBS and DQS).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "common/test_rigs.h"
#include "common/test_weights.h"
#include "rigsolve/skin/morph_targets.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve {
namespace {

using testing::RandomVector;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Points3d RandomPoints(int rows, std::mt19937& rng, double scale = 1) {
  Points3d p(rows, 3);
  for (int v = 0; v < rows; ++v) p.row(v) = scale * RandomVector(rng).transpose();
  return p;
}

// Two targets over `rows` vertices: 0 moves positions and normals, 1 positions only.
std::vector<MorphTarget> TwoTargets(int rows, std::mt19937& rng) {
  std::vector<MorphTarget> t(2);
  t[0].positions = RandomPoints(rows, rng, 0.2);
  t[0].normals = RandomPoints(rows, rng, 0.3);
  t[1].positions = RandomPoints(rows, rng, 0.1);
  return t;
}

double MaxAbs(const Points3d& a) { return a.rows() == 0 ? 0.0 : a.cwiseAbs().maxCoeff(); }

void ExpectInvalid(const Status& s, const std::string& part) {
  ASSERT_FALSE(s.ok()) << "accepted; expected a failure naming '" << part << "'";
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(part), std::string::npos) << s.message();
}

// ---------------------------------------------------------------------------------------------------
// ApplyMorphTargets

TEST(MorphTargetsResult, ZeroWeightsGiveTheBaseExactly) {
  std::mt19937 rng(1);
  const Points3d base = RandomPoints(17, rng);
  const std::vector<MorphTarget> targets = TwoTargets(17, rng);
  const std::vector<double> zeros = {0, 0};
  for (MorphAttribute attribute : {MorphAttribute::kPositions, MorphAttribute::kNormals}) {
    Points3d out = RandomPoints(3, rng);  // resized and overwritten
    ASSERT_TRUE(ApplyMorphTargets(base, targets, zeros, attribute, &out).ok());
    EXPECT_TRUE(out == base);
  }
  // No targets at all: the base.
  Points3d out;
  ASSERT_TRUE(ApplyMorphTargets(base, {}, {}, MorphAttribute::kPositions, &out).ok());
  EXPECT_TRUE(out == base);
  // A base with 0 rows gives 0 rows.
  std::vector<MorphTarget> empty(1);
  const std::vector<double> one = {0.7};
  ASSERT_TRUE(ApplyMorphTargets(Points3d(0, 3), empty, one, MorphAttribute::kPositions, &out).ok());
  EXPECT_EQ(out.rows(), 0);
}

TEST(MorphTargetsResult, LinearInTheWeights) {
  std::mt19937 rng(2);
  const Points3d base = RandomPoints(23, rng);
  const std::vector<MorphTarget> targets = TwoTargets(23, rng);
  const Points3d& a = targets[0].positions;
  const Points3d& b = targets[1].positions;
  // Weights inside and outside [0, 1]: glTF does not bound them.
  for (auto [w1, w2] : {std::pair(0.25, 0.5), std::pair(1.0, 1.0), std::pair(-0.75, 2.5), std::pair(0.0, -1.0)}) {
    SCOPED_TRACE(std::to_string(w1) + ", " + std::to_string(w2));
    const std::vector<double> weights = {w1, w2};
    Points3d out;
    ASSERT_TRUE(ApplyMorphTargets(base, targets, weights, MorphAttribute::kPositions, &out).ok());
    EXPECT_LT(MaxAbs(out - (base + w1 * a + w2 * b)), 1e-15);
    // Superposition: each target's displacement alone adds up to both together.
    Points3d only1, only2;
    ASSERT_TRUE(ApplyMorphTargets(base, targets, std::vector<double>{w1, 0}, MorphAttribute::kPositions, &only1).ok());
    ASSERT_TRUE(ApplyMorphTargets(base, targets, std::vector<double>{0, w2}, MorphAttribute::kPositions, &only2).ok());
    EXPECT_LT(MaxAbs((only1 - base) + (only2 - base) - (out - base)), 1e-14);
    // Normals: only target 0 has them.
    ASSERT_TRUE(ApplyMorphTargets(base, targets, weights, MorphAttribute::kNormals, &out).ok());
    EXPECT_LT(MaxAbs(out - (base + w1 * targets[0].normals)), 1e-15);
  }
}

TEST(MorphTargetsResult, TargetsWithoutTheAttributeAddNothing) {
  std::mt19937 rng(3);
  const Points3d base = RandomPoints(9, rng);
  std::vector<MorphTarget> targets(3);
  targets[0].positions = RandomPoints(9, rng);  // positions only
  targets[1].normals = RandomPoints(9, rng);    // normals only
  // targets[2]: neither
  const std::vector<double> weights = {0.5, 2.0, 7.0};
  Points3d positions, normals;
  ASSERT_TRUE(ApplyMorphTargets(base, targets, weights, MorphAttribute::kPositions, &positions).ok());
  ASSERT_TRUE(ApplyMorphTargets(base, targets, weights, MorphAttribute::kNormals, &normals).ok());
  EXPECT_LT(MaxAbs(positions - (base + 0.5 * targets[0].positions)), 1e-15);
  EXPECT_LT(MaxAbs(normals - (base + 2.0 * targets[1].normals)), 1e-15);
}

TEST(MorphTargetsResult, InPlace) {
  std::mt19937 rng(4);
  const Points3d base = RandomPoints(11, rng);
  const std::vector<MorphTarget> targets = TwoTargets(11, rng);
  const std::vector<double> weights = {0.3, -1.2};
  for (MorphAttribute attribute : {MorphAttribute::kPositions, MorphAttribute::kNormals}) {
    Points3d copy;
    ASSERT_TRUE(ApplyMorphTargets(base, targets, weights, attribute, &copy).ok());
    Points3d in_place = base;
    ASSERT_TRUE(ApplyMorphTargets(in_place, targets, weights, attribute, &in_place).ok());
    EXPECT_TRUE(in_place == copy);
    EXPECT_GT(MaxAbs(in_place - base), 0.01);  // it did move
  }
}

TEST(MorphTargetsResult, AnyMorphWeight) {
  EXPECT_FALSE(AnyMorphWeight({}));
  EXPECT_FALSE(AnyMorphWeight(std::vector<double>{0, 0, -0.0}));
  EXPECT_TRUE(AnyMorphWeight(std::vector<double>{0, 1e-300}));
  EXPECT_TRUE(AnyMorphWeight(std::vector<double>{-0.5, 0}));
}

TEST(MorphTargetsValidity, EveryListedFailure) {
  std::mt19937 rng(5);
  const Points3d base = RandomPoints(5, rng);
  const std::vector<MorphTarget> targets = TwoTargets(5, rng);
  Points3d out;
  // Weights and targets differ in count.
  ExpectInvalid(ApplyMorphTargets(base, targets, std::vector<double>{0.5}, MorphAttribute::kPositions, &out),
                "1 weights for 2 targets");
  ExpectInvalid(ApplyMorphTargets(base, targets, std::vector<double>{0, 0, 0}, MorphAttribute::kPositions, &out),
                "3 weights for 2 targets");
  ExpectInvalid(ApplyMorphTargets(base, {}, std::vector<double>{1}, MorphAttribute::kPositions, &out),
                "1 weights for 0 targets");
  // Displacements of another row count (neither 0 nor base.rows()), for either attribute.
  std::vector<MorphTarget> short_positions = targets;
  short_positions[1].positions = RandomPoints(4, rng);
  ExpectInvalid(ApplyMorphTargets(base, short_positions, std::vector<double>{0.5, 0.5}, MorphAttribute::kPositions, &out),
                "morph target 1: 4 position displacements for 5 vertices");
  std::vector<MorphTarget> long_normals = targets;
  long_normals[0].normals = RandomPoints(6, rng);
  ExpectInvalid(ApplyMorphTargets(base, long_normals, std::vector<double>{0.5, 0.5}, MorphAttribute::kNormals, &out),
                "morph target 0: 6 normal displacements for 5 vertices");
  // Non-finite weights.
  for (double bad : {kNaN, kInf, -kInf}) {
    ExpectInvalid(ApplyMorphTargets(base, targets, std::vector<double>{0.5, bad}, MorphAttribute::kPositions, &out),
                  "weight 1 is not finite");
  }
  // A non-finite displacement that a non-zero weight uses.
  std::vector<MorphTarget> nan_target = targets;
  nan_target[0].positions(3, 1) = kNaN;
  ExpectInvalid(ApplyMorphTargets(base, nan_target, std::vector<double>{0.5, 0}, MorphAttribute::kPositions, &out),
                "morph target 0: position displacements hold NaN or Inf");
}

// ---------------------------------------------------------------------------------------------------
// SkinMesh with morph targets

// A capped tube on a 2-bone chain, hat-function weights, and a bent, twisted pose.
struct MorphScene {
  Skeleton skeleton = testing::Chain(2, 0.5);
  Points3d rest, rest_normals;
  SkinWeights weights;
  std::vector<MorphTarget> targets;
  std::vector<Affine3<double>> skinning;
};

MorphScene MakeMorphScene() {
  MorphScene s;
  const testing::Tube tube = testing::MakeTube(1.0, 0.2, 6, 8, true);
  s.rest = tube.positions;
  s.rest_normals = tube.normals;
  s.weights = testing::ChainWeights(s.rest, 2, 0.5);
  std::mt19937 rng(6);
  s.targets = TwoTargets(static_cast<int>(s.rest.rows()), rng);
  Pose pose = RestPose(s.skeleton);
  pose.local[1].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0.2, 0.1, 0.9));
  pose.local[2].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0.0, 1.4, 0.3));
  pose.local[0].translation = Eigen::Vector3d(0.3, -0.2, 0.1);
  s.skinning = testing::SkinningFor(s.skeleton, pose);
  return s;
}

class MorphSkinMethods : public ::testing::TestWithParam<SkinningMethod> {};
INSTANTIATE_TEST_SUITE_P(LbsAndDqs, MorphSkinMethods, ::testing::Values(SkinningMethod::kLbs, SkinningMethod::kDqs),
                         [](const auto& info) { return std::string(SkinningMethodName(info.param)); });

TEST_P(MorphSkinMethods, SkinMeshMorphsBeforeSkinning) {
  const MorphScene s = MakeMorphScene();
  const std::vector<double> weights = {0.6, -0.4};
  // Reference: morph by hand, then skin without targets.
  Points3d morphed, morphed_normals;
  ASSERT_TRUE(ApplyMorphTargets(s.rest, s.targets, weights, MorphAttribute::kPositions, &morphed).ok());
  ASSERT_TRUE(ApplyMorphTargets(s.rest_normals, s.targets, weights, MorphAttribute::kNormals, &morphed_normals).ok());
  SkinMeshInput plain;
  plain.method = GetParam();
  plain.skinning = s.skinning;
  plain.rest = &morphed;
  plain.rest_normals = &morphed_normals;
  plain.weights = &s.weights;
  Points3d want, want_normals;
  ASSERT_TRUE(SkinMesh(plain, &want, &want_normals).ok());
  // The same through SkinMeshInput's morph fields.
  SkinMeshInput in = plain;
  in.rest = &s.rest;
  in.rest_normals = &s.rest_normals;
  in.morph_targets = s.targets;
  in.morph_weights = weights;
  Points3d got, got_normals;
  ASSERT_TRUE(SkinMesh(in, &got, &got_normals).ok());
  ASSERT_EQ(got.rows(), want.rows());
  ASSERT_EQ(got_normals.rows(), want_normals.rows());
  EXPECT_LT(MaxAbs(got - want), 1e-12);
  EXPECT_LT(MaxAbs(got_normals - want_normals), 1e-12);
  // The morph shows: skinning the base mesh gives something clearly different.
  SkinMeshInput base = in;
  base.morph_targets = {};
  base.morph_weights = {};
  Points3d unmorphed, unmorphed_normals;
  ASSERT_TRUE(SkinMesh(base, &unmorphed, &unmorphed_normals).ok());
  EXPECT_GT(MaxAbs(got - unmorphed), 0.05);
  EXPECT_GT(MaxAbs(got_normals - unmorphed_normals), 0.05);
}

TEST_P(MorphSkinMethods, ZeroWeightsSkinTheBaseMesh) {
  const MorphScene s = MakeMorphScene();
  SkinMeshInput in;
  in.method = GetParam();
  in.skinning = s.skinning;
  in.rest = &s.rest;
  in.rest_normals = &s.rest_normals;
  in.weights = &s.weights;
  Points3d want, want_normals;
  ASSERT_TRUE(SkinMesh(in, &want, &want_normals).ok());
  const std::vector<double> zeros = {0, 0};
  in.morph_targets = s.targets;
  in.morph_weights = zeros;
  Points3d got, got_normals;
  ASSERT_TRUE(SkinMesh(in, &got, &got_normals).ok());
  EXPECT_TRUE(got == want);
  EXPECT_TRUE(got_normals == want_normals);
}

TEST_P(MorphSkinMethods, WithoutRestNormalsTheMorphMovesPositionsOnly) {
  const MorphScene s = MakeMorphScene();
  const std::vector<double> weights = {0.5, 0.5};
  Points3d morphed;
  ASSERT_TRUE(ApplyMorphTargets(s.rest, s.targets, weights, MorphAttribute::kPositions, &morphed).ok());
  SkinMeshInput plain;
  plain.method = GetParam();
  plain.skinning = s.skinning;
  plain.rest = &morphed;
  plain.weights = &s.weights;
  Points3d want, none;
  ASSERT_TRUE(SkinMesh(plain, &want, &none).ok());
  SkinMeshInput in = plain;
  in.rest = &s.rest;
  in.morph_targets = s.targets;  // target 0 has normal displacements; there are no normals to move
  in.morph_weights = weights;
  Points3d got, normals = Points3d::Ones(3, 3);
  ASSERT_TRUE(SkinMesh(in, &got, &normals).ok());
  EXPECT_LT(MaxAbs(got - want), 1e-12);
  EXPECT_EQ(normals.rows(), 0);
}

TEST(MorphSkinValidity, BadMorphInputsFail) {
  const MorphScene s = MakeMorphScene();
  SkinMeshInput in;
  in.skinning = s.skinning;
  in.rest = &s.rest;
  in.rest_normals = &s.rest_normals;
  in.weights = &s.weights;
  in.morph_targets = s.targets;
  Points3d positions, normals;
  // Weights and targets differ in count (zero weights too: the counts still disagree).
  const std::vector<double> one = {0.5};
  in.morph_weights = one;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "1 weights for 2 targets");
  const std::vector<double> three_zeros = {0, 0, 0};
  in.morph_weights = three_zeros;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "3 weights for 2 targets");
  in.morph_targets = {};
  in.morph_weights = one;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "1 weights for 0 targets");
  // A target of another vertex count, used by a non-zero weight.
  std::vector<MorphTarget> bad = s.targets;
  bad[1].positions = bad[1].positions.topRows(5).eval();
  const std::vector<double> two = {0.5, 0.5};
  in.morph_targets = bad;
  in.morph_weights = two;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "morph target 1: 5 position displacements");
  // Normal displacements of another vertex count.
  bad = s.targets;
  bad[0].normals = bad[0].normals.topRows(3).eval();
  in.morph_targets = bad;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "morph target 0: 3 normal displacements");
  // A non-finite weight.
  const std::vector<double> nan = {kNaN, 0.5};
  in.morph_targets = s.targets;
  in.morph_weights = nan;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "weight 0 is not finite");
}

// A target of another vertex count is a count disagreement whatever the weights are: SkinMesh rejects it
// at zero weights too, as ApplyMorphTargets and the pose fitter do, rather than only on the frames whose
// weights become non-zero.
TEST(MorphSkinValidity, ATargetOfAnotherVertexCountFailsAtZeroWeights) {
  const MorphScene s = MakeMorphScene();
  std::vector<MorphTarget> bad = s.targets;
  bad[1].positions = bad[1].positions.topRows(5).eval();
  const std::vector<double> zeros = {0, 0};
  Points3d out;
  ExpectInvalid(ApplyMorphTargets(s.rest, bad, zeros, MorphAttribute::kPositions, &out), "morph target 1: 5 position displacements");
  SkinMeshInput in;
  in.skinning = s.skinning;
  in.rest = &s.rest;
  in.weights = &s.weights;
  in.morph_targets = bad;
  in.morph_weights = zeros;
  Points3d positions, normals;
  ExpectInvalid(SkinMesh(in, &positions, &normals), "morph target 1: 5 position displacements");
}

}  // namespace
}  // namespace rigsolve
