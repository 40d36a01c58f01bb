// Pose fitting of a character with morph targets (fitting/pose_fit.h FitCharacter::morph_targets /
// morph_weights): frames skinned from the morphed rest at known poses are recovered exactly by a fitter
// that has the same morph and clearly not by one without it (LBS and DQS); zero weights fit as no morph;
// the morph is copied at creation; mismatched morph inputs fail at creation.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "common/pose_fit_checks.h"
#include "common/test_rigs.h"
#include "common/tree_character.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/skin/morph_targets.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve {
namespace {

using testing::MakeTreeCharacter;
using testing::TreeCharacter;

using testing::MaxJointError;
using testing::RandomPose;
using testing::RotationAngle;

// The tree character with two non-rigid targets: a per-vertex jitter of a few centimetres and a bulge
// along y that grows with x.
struct MorphCharacter {
  TreeCharacter c = MakeTreeCharacter(12, 1200);
  std::vector<MorphTarget> targets;
  std::vector<double> weights = {0.6, -0.4};
};

MorphCharacter MakeMorphCharacter() {
  MorphCharacter m;
  const Eigen::Index nv = m.c.rest.rows();
  std::mt19937 rng(43);
  m.targets.resize(2);
  m.targets[0].positions.resize(nv, 3);
  m.targets[1].positions.resize(nv, 3);
  for (Eigen::Index v = 0; v < nv; ++v) {
    m.targets[0].positions.row(v) = 0.05 * testing::RandomVector(rng).transpose();
    m.targets[1].positions.row(v) << 0, 0.08 * std::sin(3 * m.c.rest(v, 0)), 0.02 * m.c.rest(v, 2);
  }
  return m;
}

// `m.c.rest` with the morph, skinned by `pose` (SkinMesh applies the targets before skinning).
Points3d SkinMorphed(const MorphCharacter& m, const Pose& pose, SkinningMethod method) {
  const std::vector<Affine3<double>> skinning = testing::SkinningFor(m.c.skeleton, pose);
  SkinMeshInput in;
  in.method = method;
  in.skinning = skinning;
  in.rest = &m.c.rest;
  in.weights = &m.c.weights;
  in.morph_targets = m.targets;
  in.morph_weights = m.weights;
  Points3d out, normals;
  EXPECT_TRUE(SkinMesh(in, &out, &normals).ok());
  return out;
}

FitCharacter WithMorph(const MorphCharacter& m) {
  FitCharacter fc{&m.c.skeleton, &m.c.rest, &m.c.weights};
  fc.morph_targets = m.targets;
  fc.morph_weights = m.weights;
  return fc;
}

class PoseFitMorphMethods : public ::testing::TestWithParam<SkinningMethod> {};
INSTANTIATE_TEST_SUITE_P(LbsAndDqs, PoseFitMorphMethods, ::testing::Values(SkinningMethod::kLbs, SkinningMethod::kDqs),
                         [](const auto& info) { return std::string(SkinningMethodName(info.param)); });

TEST_P(PoseFitMorphMethods, RecoversKnownPosesOfAMorphedCharacter) {
  const MorphCharacter m = MakeMorphCharacter();
  std::mt19937 rng(47);
  std::vector<Pose> truth;
  std::vector<Points3d> frames;
  for (int f = 0; f < 3; ++f) {
    truth.push_back(RandomPose(m.c.skeleton, rng, 0.6));
    frames.push_back(SkinMorphed(m, truth.back(), GetParam()));
  }
  PoseFitOptions options;
  options.method = GetParam();
  auto fitter = PoseFitter::CreateForMesh(WithMorph(m), options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok()) << report.message;
  ASSERT_EQ(poses.size(), frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(report.frames[f].status, PoseFitStatus::kConverged) << f;
    EXPECT_LT(report.frames[f].rmse_relative, 1e-6) << f;
    EXPECT_LT(MaxJointError(*fitter, truth[f], poses[f]), 1e-6) << f;
    EXPECT_LT((poses[f].local[0].translation - truth[f].local[0].translation).norm(), 1e-6) << f;
  }

  // Without the morph the model cannot reach the frames: a clear gap.
  auto plain = PoseFitter::CreateForMesh({&m.c.skeleton, &m.c.rest, &m.c.weights}, options);
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  PoseFitReport plain_report;
  ASSERT_TRUE(plain->Fit(frames, &poses, &plain_report).ok()) << plain_report.message;
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_GT(plain_report.frames[f].rmse_relative, 1e-3) << f;
    EXPECT_GT(plain_report.frames[f].rmse_relative, 1000 * report.frames[f].rmse_relative) << f;
  }
}

TEST(PoseFitMorph, ZeroWeightsFitAsNoMorph) {
  MorphCharacter m = MakeMorphCharacter();
  m.weights = {0, 0};
  std::mt19937 rng(53);
  const std::vector<Points3d> frames = {testing::SkinPosed(m.c.skeleton, m.c.rest, m.c.weights,
                                                           RandomPose(m.c.skeleton, rng, 0.5), SkinningMethod::kLbs)};
  auto with = PoseFitter::CreateForMesh(WithMorph(m));
  auto without = PoseFitter::CreateForMesh({&m.c.skeleton, &m.c.rest, &m.c.weights});
  ASSERT_TRUE(with.ok()) << with.status().message();
  ASSERT_TRUE(without.ok()) << without.status().message();
  EXPECT_EQ(with->diagonal(), without->diagonal());
  std::vector<Pose> a, b;
  PoseFitReport ra, rb;
  ASSERT_TRUE(with->Fit(frames, &a, &ra).ok());
  ASSERT_TRUE(without->Fit(frames, &b, &rb).ok());
  EXPECT_LT(ra.frames[0].rmse_relative, 1e-6);
  EXPECT_NEAR(ra.frames[0].rmse, rb.frames[0].rmse, 1e-12);
  for (int j = 0; j < m.c.skeleton.num_joints(); ++j) {
    // Coefficients, not the angle: acos near 1 resolves only ~3e-8 rad.
    EXPECT_LT((a[0].local[j].rotation.coeffs() - b[0].local[j].rotation.coeffs()).norm(), 1e-12) << j;
  }
}

TEST(PoseFitMorph, TheMorphIsCopiedAtCreation) {
  MorphCharacter m = MakeMorphCharacter();
  std::mt19937 rng(59);
  const Pose truth = RandomPose(m.c.skeleton, rng, 0.5);
  const std::vector<Points3d> frames = {SkinMorphed(m, truth, SkinningMethod::kLbs)};
  auto fitter = PoseFitter::CreateForMesh(WithMorph(m));
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  // The caller's targets and weights change after creation: the fitter keeps what it was given.
  m.weights = {0, 0};
  m.targets.clear();
  m.targets.shrink_to_fit();
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok()) << report.message;
  EXPECT_LT(report.frames[0].rmse_relative, 1e-6);
  EXPECT_LT(MaxJointError(*fitter, truth, poses[0]), 1e-6);
}

TEST(PoseFitMorphValidity, MismatchedMorphInputsFailAtCreation) {
  const MorphCharacter m = MakeMorphCharacter();
  auto expect_invalid = [](const Result<PoseFitter>& r, const std::string& part) {
    ASSERT_FALSE(r.ok()) << "accepted; expected a failure naming '" << part << "'";
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("pose fit"), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(part), std::string::npos) << r.status().message();
  };
  FitCharacter fc = WithMorph(m);
  const std::vector<double> one = {0.5};
  fc.morph_weights = one;
  expect_invalid(PoseFitter::CreateForMesh(fc), "1 weights for 2 targets");
  const std::vector<double> three = {0.5, 0.5, 0.5};
  fc.morph_weights = three;
  expect_invalid(PoseFitter::CreateForMesh(fc), "3 weights for 2 targets");
  fc.morph_targets = {};
  fc.morph_weights = one;
  expect_invalid(PoseFitter::CreateForMesh(fc), "1 weights for 0 targets");
  // A target of another vertex count.
  std::vector<MorphTarget> short_target = m.targets;
  short_target[1].positions = short_target[1].positions.topRows(10).eval();
  fc = WithMorph(m);
  fc.morph_targets = short_target;
  expect_invalid(PoseFitter::CreateForMesh(fc), "morph target 1: 10 position displacements for 1200 vertices");
  // A non-finite weight.
  const std::vector<double> nan = {std::nan(""), 0.5};
  fc = WithMorph(m);
  fc.morph_weights = nan;
  expect_invalid(PoseFitter::CreateForMesh(fc), "weight 0 is not finite");
  // The marker fitter checks the same.
  std::vector<Marker> markers = {{"j", Marker::kJoint, 3, Eigen::Vector3d::Zero()}};
  fc = WithMorph(m);
  fc.morph_weights = one;
  expect_invalid(PoseFitter::CreateForMarkers(fc, markers), "1 weights for 2 targets");
}

}  // namespace
}  // namespace rigsolve
