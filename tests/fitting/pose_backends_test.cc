// PoseFitter's two backends (builtin and ceres) on the recovery suites: the same poses on noise-free
// data, the same RMSE with noise and every robust loss, windows with smoothness, markers with gaps,
// confidences, limits; Ceres' report; user terms.
#include <gtest/gtest.h>

#include <random>

#include "common/pose_fit_checks.h"
#include "common/tree_character.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/ik/ik_evaluate.h"

namespace rigsolve {
namespace {

using testing::MakeTreeCharacter;
using testing::MaxJointError;
using testing::RandomPose;
using testing::TreeCharacter;

struct Fitted {
  std::vector<Pose> poses;
  PoseFitReport report;
};

Fitted FitWith(FitBackend backend, const FitCharacter& c, PoseFitOptions options, const std::vector<Points3d>& frames,
               std::span<const Marker> markers = {}) {
  options.backend = backend;
  auto fitter = markers.empty() ? PoseFitter::CreateForMesh(c, options) : PoseFitter::CreateForMarkers(c, markers, options);
  EXPECT_TRUE(fitter.ok()) << fitter.status().message();
  Fitted out;
  if (!fitter.ok()) return out;
  Status s = fitter->Fit(frames, &out.poses, &out.report);
  EXPECT_TRUE(s.ok()) << s.message();
  return out;
}

// Largest joint-rotation angle and root-translation difference between two fits, over every frame.
double MaxPoseDifference(const std::vector<Pose>& a, const std::vector<Pose>& b) {
  double m = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    for (int j = 0; j < a[f].num_joints(); ++j) {
      m = std::max(m, testing::RotationAngle(a[f].local[j].rotation, b[f].local[j].rotation));
      m = std::max(m, (a[f].local[j].translation - b[f].local[j].translation).norm());
    }
  }
  return m;
}

std::vector<Points3d> RandomFrames(const TreeCharacter& c, SkinningMethod method, int n, unsigned seed, double angle,
                                   std::vector<Pose>* truth = nullptr) {
  std::mt19937 rng(seed);
  std::vector<Points3d> frames;
  for (int f = 0; f < n; ++f) {
    const Pose p = RandomPose(c.skeleton, rng, angle);
    if (truth) truth->push_back(p);
    frames.push_back(testing::SkinPosed(c.skeleton, c.rest, c.weights, p, method));
  }
  return frames;
}

class PoseBackends : public ::testing::TestWithParam<SkinningMethod> {};
INSTANTIATE_TEST_SUITE_P(Methods, PoseBackends, ::testing::Values(SkinningMethod::kLbs, SkinningMethod::kDqs),
                         [](const auto& info) { return std::string(SkinningMethodName(info.param)); });

TEST_P(PoseBackends, AgreeOnNoiseFreeFrames) {
  const TreeCharacter c = MakeTreeCharacter(16, 1500);
  std::vector<Pose> truth;
  const std::vector<Points3d> frames = RandomFrames(c, GetParam(), 3, 23, 0.6, &truth);
  PoseFitOptions options;
  options.method = GetParam();
  const FitCharacter character{&c.skeleton, &c.rest, &c.weights};
  const Fitted builtin = FitWith(FitBackend::kBuiltin, character, options, frames);
  const Fitted ceres = FitWith(FitBackend::kCeres, character, options, frames);
  ASSERT_EQ(ceres.poses.size(), frames.size());
  EXPECT_EQ(ceres.report.backend, FitBackend::kCeres);
  EXPECT_EQ(builtin.report.backend, FitBackend::kBuiltin);
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(ceres.report.frames[f].status, PoseFitStatus::kConverged) << ceres.report.frames[f].ceres_report;
    EXPECT_LT(ceres.report.frames[f].rmse_relative, 1e-7) << f;
    EXPECT_FALSE(ceres.report.frames[f].ceres_termination.empty());
    EXPECT_NE(ceres.report.frames[f].ceres_report.find("Ceres Solver Report"), std::string::npos);
    EXPECT_TRUE(builtin.report.frames[f].ceres_report.empty());
  }
  EXPECT_LT(MaxPoseDifference(builtin.poses, ceres.poses), 1e-6);
  EXPECT_LT(MaxPoseDifference(truth, ceres.poses), 1e-6);
}

TEST(PoseBackendsNoise, TheSameRmseWithNoiseAndEveryRobustLoss) {
  const TreeCharacter c = MakeTreeCharacter(16, 2000);
  std::vector<Points3d> frames = RandomFrames(c, SkinningMethod::kLbs, 1, 29, 0.5);
  std::mt19937 rng(31);
  std::normal_distribution<double> noise(0, 0.002);
  std::uniform_real_distribution<double> u(0, 1);
  for (int v = 0; v < frames[0].rows(); ++v) {
    frames[0].row(v) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
    if (u(rng) < 0.05) frames[0].row(v) += (0.2 * testing::RandomVector(rng)).transpose();  // outliers
  }
  const FitCharacter character{&c.skeleton, &c.rest, &c.weights};
  for (const char* text : {"none", "huber:0.004", "cauchy:0.004", "soft_l1:0.004", "arctan:0.004", "tukey:0.01"}) {
    PoseFitOptions options;
    options.loss = *ParseRobustLoss(text);
    options.max_iterations = 200;
    const Fitted builtin = FitWith(FitBackend::kBuiltin, character, options, frames);
    const Fitted ceres = FitWith(FitBackend::kCeres, character, options, frames);
    ASSERT_FALSE(ceres.report.frames.empty());
    const double a = builtin.report.frames[0].rmse, b = ceres.report.frames[0].rmse;
    EXPECT_NEAR(b, a, 0.01 * a) << text << ": builtin " << a << ", ceres " << b << "\n" << ceres.report.frames[0].ceres_report;
    EXPECT_NEAR(ceres.report.frames[0].cost, builtin.report.frames[0].cost, 0.01 * builtin.report.frames[0].cost) << text;
  }
}

TEST(PoseBackendsWindow, AgreeOnWindowsWithSmoothness) {
  const TreeCharacter c = MakeTreeCharacter(10, 800);
  std::mt19937 rng(41);
  std::vector<Points3d> frames = RandomFrames(c, SkinningMethod::kLbs, 7, 43, 0.3);
  std::normal_distribution<double> noise(0, 0.003);
  for (Points3d& f : frames) for (int v = 0; v < f.rows(); ++v) f.row(v) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
  PoseFitOptions options;
  options.window = 4;
  options.smoothness_weight = 1.0;  // strong enough to change the answer: both must minimise the same cost
  options.rest_weight = 0.01;
  options.max_iterations = 200;
  options.rmse_tolerance = 0;
  const FitCharacter character{&c.skeleton, &c.rest, &c.weights};
  const Fitted builtin = FitWith(FitBackend::kBuiltin, character, options, frames);
  const Fitted ceres = FitWith(FitBackend::kCeres, character, options, frames);
  ASSERT_EQ(ceres.poses.size(), frames.size());
  EXPECT_LT(MaxPoseDifference(builtin.poses, ceres.poses), 1e-5);
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_NEAR(ceres.report.frames[f].rmse, builtin.report.frames[f].rmse, 0.01 * builtin.report.frames[f].rmse) << f;
  }
}

TEST(PoseBackendsMarkers, AgreeWithMissingMarkersAndConfidences) {
  const TreeCharacter c = MakeTreeCharacter(12, 600);
  std::vector<Marker> markers;
  for (int j = 0; j < c.skeleton.num_joints(); ++j) {
    Marker m;
    m.kind = Marker::kJoint;
    m.joint = j;
    m.offset = Eigen::Vector3d(0.05, 0.02 * j, -0.03);
    markers.push_back(m);
  }
  for (int v = 0; v < 600; v += 37) {
    Marker m;
    m.kind = Marker::kSurface;
    m.vertices[0] = v; m.vertices[1] = v + 1;
    m.barycentric[0] = 0.25; m.barycentric[1] = 0.75; m.barycentric[2] = 0;
    markers.push_back(m);
  }
  // Observed marker positions: a builtin fit's own model at a known pose, then gaps.
  std::mt19937 rng(47);
  const Pose truth = RandomPose(c.skeleton, rng, 0.4);
  PoseFitOptions options;
  options.confidence.assign(markers.size(), 1.0);
  for (size_t i = 0; i < markers.size(); i += 3) options.confidence[i] = 2.5;
  auto fitter = PoseFitter::CreateForMarkers({&c.skeleton, &c.rest, &c.weights}, markers, options);
  ASSERT_TRUE(fitter.ok());
  const std::vector<double> x = fitter->PoseToParams(truth);
  std::vector<double> residuals(3 * markers.size());
  Points3d zero = Points3d::Zero(static_cast<int>(markers.size()), 3);
  ASSERT_TRUE(fitter->EvaluateResiduals(zero, RestPose(c.skeleton), x, residuals, {}).ok());
  Points3d observed(static_cast<int>(markers.size()), 3);
  for (size_t m = 0; m < markers.size(); ++m) {
    for (int k = 0; k < 3; ++k) observed(m, k) = residuals[3 * m + k] / std::sqrt(options.confidence[m]);
  }
  observed.row(2).setConstant(std::nan(""));
  observed.row(15).setConstant(std::nan(""));
  const std::vector<Points3d> frames = {observed};
  const FitCharacter character{&c.skeleton, &c.rest, &c.weights};
  const Fitted builtin = FitWith(FitBackend::kBuiltin, character, options, frames, markers);
  const Fitted ceres = FitWith(FitBackend::kCeres, character, options, frames, markers);
  ASSERT_EQ(ceres.poses.size(), 1u);
  EXPECT_EQ(ceres.report.frames[0].observed, static_cast<int>(markers.size()) - 2);
  EXPECT_LT(ceres.report.frames[0].rmse, 1e-7);
  EXPECT_LT(MaxPoseDifference(builtin.poses, ceres.poses), 1e-6);
}

// Frames posed well beyond ±0.2 rad Euler limits: both answers are within the limits. Ceres handles
// bounds by projecting its steps, which stops at a point the built-in active set improves on (here 3-7 %
// lower RMSE for the built-in solver, both converged): documented at PoseFitOptions::backend.
TEST(PoseBackendsLimits, CeresAnswersStayWithinTheRigsLimits) {
  const TreeCharacter c = MakeTreeCharacter(8, 600);
  IkRigDesc desc = IkRigDesc::AllLocked(c.skeleton);
  for (int j = 0; j < c.skeleton.num_joints(); ++j) {
    desc.joints[j] = JointModel::Euler("XYZ", Eigen::Vector3d::Constant(-0.2), Eigen::Vector3d::Constant(0.2));
  }
  desc.root_translates = true;
  const IkRig rig = *IkRig::Build(c.skeleton, desc);
  const std::vector<Points3d> frames = RandomFrames(c, SkinningMethod::kLbs, 2, 53, 0.8);
  PoseFitOptions options;
  options.rig = &rig;
  options.max_iterations = 500;
  const Fitted ceres = FitWith(FitBackend::kCeres, {&c.skeleton, &c.rest, &c.weights}, options, frames);
  const Fitted builtin = FitWith(FitBackend::kBuiltin, {&c.skeleton, &c.rest, &c.weights}, options, frames);
  ASSERT_EQ(ceres.poses.size(), 2u);
  for (size_t f = 0; f < 2; ++f) {
    EXPECT_TRUE(PoseWithinLimits(rig, ceres.poses[f], 1e-9)) << f;
    EXPECT_EQ(ceres.report.frames[f].status, PoseFitStatus::kConverged) << ceres.report.frames[f].ceres_report;
    EXPECT_LE(builtin.report.frames[f].rmse, ceres.report.frames[f].rmse * (1 + 1e-9)) << f;
    EXPECT_LT(ceres.report.frames[f].rmse, 1.1 * builtin.report.frames[f].rmse) << f;
  }
}

TEST(PoseBackendsProgress, TheCallbackStopsACeresFit) {
  const TreeCharacter c = MakeTreeCharacter(8, 500);
  const std::vector<Points3d> frames = RandomFrames(c, SkinningMethod::kLbs, 3, 59, 0.6);
  PoseFitOptions options;
  options.backend = FitBackend::kCeres;
  int calls = 0;
  options.progress = [&](const PoseFitProgress&) { return ++calls < 2; };
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  EXPECT_EQ(report.status, PoseFitStatus::kStopped);
  EXPECT_EQ(calls, 2);
}

// A user term: joint 3's block pulled hard to a value. It must change the answer to (near) that value
// and see every frame of its window; the builtin backend refuses user terms.
TEST(PoseBackendsUserTerms, ATermIsAddedToEveryWindowAndMovesTheAnswer) {
  const TreeCharacter c = MakeTreeCharacter(8, 500);
  const std::vector<Points3d> frames = RandomFrames(c, SkinningMethod::kLbs, 4, 61, 0.5);
  PoseFitOptions options;
  options.window = 2;
  options.backend = FitBackend::kCeres;
  const int joint = 3;
  std::vector<int> seen_first_frames;
  options.user_terms = [&](const PoseFitTermContext& ctx) {
    seen_first_frames.push_back(ctx.first_frame);
    EXPECT_EQ(ctx.num_frames, 2);
    for (int f = 0; f < ctx.num_frames; ++f) {
      double* block = ctx.block(f, joint);
      if (!block) return InvalidArgument("joint 3 has no block");
      const int size = ctx.blocks->block_size(ctx.blocks->joint_block(joint));
      const std::vector<double> target(size, 0.25);
      ctx.problem->AddResidualBlock(MakeBlockPriorCost(target, 1e8), nullptr, block);
    }
    return Status::Ok();
  };
  PoseFitOptions on_builtin = options;
  on_builtin.backend = FitBackend::kBuiltin;
  auto refused = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, on_builtin);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("user_terms need backend"), std::string::npos) << refused.status().message();
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  EXPECT_EQ(report.backend, FitBackend::kCeres);
  EXPECT_EQ(seen_first_frames, (std::vector<int>{0, 2}));
  for (const Pose& p : poses) {
    const std::vector<double> x = fitter->PoseToParams(p);
    const int offset = fitter->rig().param_offset(joint);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(x[offset + k], 0.25, 1e-4);
  }
  // A term that fails ends the fit with its status, poses untouched.
  options.user_terms = [](const PoseFitTermContext&) { return InvalidArgument("no floor given"); };
  auto failing = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  std::vector<Pose> untouched;
  Status s = failing->Fit(frames, &untouched, &report);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("no floor given"), std::string::npos) << s.message();
  EXPECT_TRUE(untouched.empty());
}

}  // namespace
}  // namespace rigsolve
