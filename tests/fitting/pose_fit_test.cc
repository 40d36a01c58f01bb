// Pose fitting (issue 5): derivatives against central differences, normal equations against the dense
// Jacobian, recovery of known poses (generated tree character and CesiumMan's walk, LBS and DQS), noise,
// outliers, markers, windows, limits, determinism and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <thread>

#include "common/pose_fit_checks.h"
#include "common/tree_character.h"
#include "pose_fit_problem.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve {
namespace {

using testing::MakeTreeCharacter;
using testing::TreeCharacter;

using testing::MaxJointError;
using testing::RandomPose;
using testing::RotationAngle;

constexpr auto Skin = testing::SkinPosed;

struct Method {
  SkinningMethod method;
  const char* name;
};
class PoseFitMethods : public ::testing::TestWithParam<Method> {};
INSTANTIATE_TEST_SUITE_P(Both, PoseFitMethods,
                         ::testing::Values(Method{SkinningMethod::kLbs, "lbs"}, Method{SkinningMethod::kDqs, "dqs"}),
                         [](const auto& info) { return std::string(info.param.name); });

// Central differences of the residuals against EvaluateResiduals' Jacobian.
void CheckJacobian(PoseFitter& fitter, const Points3d& frame, const Pose& base, const std::vector<double>& x, double tol) {
  const int n = fitter.num_params(), m = 3 * fitter.num_observations();
  std::vector<double> r(m), j(static_cast<size_t>(m) * n), rp(m), rm(m);
  ASSERT_TRUE(fitter.EvaluateResiduals(frame, base, x, r, j).ok());
  double worst = 0, scale = 0;
  for (int p = 0; p < n; ++p) {
    const double h = 1e-6;
    std::vector<double> xp = x, xm = x;
    xp[p] += h;
    xm[p] -= h;
    ASSERT_TRUE(fitter.EvaluateResiduals(frame, base, xp, rp, {}).ok());
    ASSERT_TRUE(fitter.EvaluateResiduals(frame, base, xm, rm, {}).ok());
    for (int i = 0; i < m; ++i) {
      const double fd = (rp[i] - rm[i]) / (2 * h);
      worst = std::max(worst, std::abs(fd - j[static_cast<size_t>(i) * n + p]));
      scale = std::max(scale, std::abs(fd));
    }
  }
  EXPECT_LT(worst, tol * std::max(1.0, scale)) << "largest derivative " << scale;
}

TEST_P(PoseFitMethods, JacobianMatchesCentralDifferences) {
  const TreeCharacter c = MakeTreeCharacter(12, 400);
  PoseFitOptions options;
  options.method = GetParam().method;
  options.fit_translations = true;  // translation and scale generators too
  options.fit_scale = GetParam().method == SkinningMethod::kLbs;  // DQS: rigid perturbations only (exact)
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::mt19937 rng(3);
  for (int trial = 0; trial < 3; ++trial) {
    const Pose pose = RandomPose(c.skeleton, rng, 1.2);
    const Points3d frame = Skin(c.skeleton, c.rest, c.weights, RandomPose(c.skeleton, rng, 0.5), GetParam().method);
    CheckJacobian(*fitter, frame, RestPose(c.skeleton), fitter->PoseToParams(pose), 2e-6);
  }
}

TEST(PoseFitJacobian, LbsExactWithScaledJoints) {
  TreeCharacter c = MakeTreeCharacter(8, 200);
  PoseFitOptions options;
  options.fit_scale = true;
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  std::mt19937 rng(5);
  Pose base = RandomPose(c.skeleton, rng, 0.8);
  for (int j = 0; j < c.skeleton.num_joints(); ++j) base.local[j].scale = testing::RandomVector(rng, 0.7, 1.4);
  std::vector<double> x = fitter->PoseToParams(base);
  const Points3d frame = c.rest;
  CheckJacobian(*fitter, frame, base, x, 2e-6);
}

// DQS near its sign switch: two influences whose rotations are nearly antipodal relative to the pivot.
TEST(PoseFitJacobian, DqsAroundTheSignChoice) {
  const Skeleton s = testing::Chain(2, 0.5);
  Points3d rest(4, 3);
  rest << 0.05, 0.45, 0, -0.05, 0.5, 0.02, 0.0, 0.55, -0.04, 0.03, 0.6, 0.01;
  SkinWeights w = SkinWeights::Zeros(4, 2);
  for (int v = 0; v < 4; ++v) {
    w.joint(v, 0) = 1; w.weight(v, 0) = 0.6f;
    w.joint(v, 1) = 2; w.weight(v, 1) = 0.4f;
  }
  PoseFitOptions options;
  options.method = SkinningMethod::kDqs;
  auto fitter = PoseFitter::CreateForMesh({&s, &rest, &w}, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  for (double angle : {2.9, 3.0, 3.1, -3.1, 3.3}) {  // joint 2 turned almost half a turn relative to joint 1
    Pose pose = RestPose(s);
    pose.local[1].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0.2, 0, 0.1));
    pose.local[2].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0, 0, angle));
    CheckJacobian(*fitter, rest, RestPose(s), fitter->PoseToParams(pose), 1e-5);
  }
}

TEST_P(PoseFitMethods, MarkerJacobianMatchesCentralDifferences) {
  const TreeCharacter c = MakeTreeCharacter(10, 300);
  std::vector<Marker> markers;
  for (int j = 0; j < 10; j += 3) markers.push_back({"j", Marker::kJoint, j, Eigen::Vector3d(0.02, 0.05, -0.03)});
  Marker surface;
  surface.kind = Marker::kSurface;
  surface.vertices[0] = 5; surface.vertices[1] = 77; surface.vertices[2] = 140;
  surface.barycentric[0] = 0.2; surface.barycentric[1] = 0.5; surface.barycentric[2] = 0.3;
  markers.push_back(surface);
  PoseFitOptions options;
  options.method = GetParam().method;
  auto fitter = PoseFitter::CreateForMarkers({&c.skeleton, &c.rest, &c.weights}, markers, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::mt19937 rng(11);
  Points3d frame = Points3d::Zero(static_cast<int>(markers.size()), 3);
  CheckJacobian(*fitter, frame, RestPose(c.skeleton), fitter->PoseToParams(RandomPose(c.skeleton, rng, 1.0)), 2e-6);
}

// The joint-pair accumulation against JᵀW J and JᵀW r from the dense Jacobian (robust weights too).
TEST_P(PoseFitMethods, NormalEquationsMatchDenseJacobian) {
  const TreeCharacter c = MakeTreeCharacter(15, 600);
  PoseFitOptions options;
  options.method = GetParam().method;
  options.fit_translations = true;
  options.threads = 3;
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  // A second problem object over the same data, driven directly.
  SkinWeights w = c.weights;
  fit_internal::PoseFitProblem problem;
  std::vector<fit_internal::Sample> samples;
  std::vector<int> joints, begin;
  std::vector<double> weights;
  for (int v = 0; v < c.rest.rows(); ++v) {
    begin.push_back(v);
    fit_internal::Sample s;
    s.rest = c.rest.row(v).transpose();
    s.first_influence = static_cast<int>(joints.size());
    for (int i = 0; i < w.influences; ++i) {
      if (w.weight(v, i) > 0) { joints.push_back(w.joint(v, i)); weights.push_back(w.weight(v, i)); }
    }
    s.num_influences = static_cast<int>(joints.size()) - s.first_influence;
    samples.push_back(s);
  }
  begin.push_back(static_cast<int>(c.rest.rows()));
  std::vector<double> conf(c.rest.rows());
  for (size_t v = 0; v < conf.size(); ++v) conf[v] = 0.5 + (v % 3);
  ASSERT_TRUE(problem.Init(c.skeleton, fitter->rig(), true, false, GetParam().method, samples, joints, weights, begin, conf, 3).ok());
  std::mt19937 rng(17);
  const Pose pose = RandomPose(c.skeleton, rng, 0.7);
  const std::vector<double> x = problem.PoseToParams(pose);
  const Points3d frame = Skin(c.skeleton, c.rest, c.weights, RandomPose(c.skeleton, rng, 0.7), GetParam().method);
  const int n = problem.num_params(), m = 3 * problem.num_observations();
  for (RobustLoss loss : {RobustLoss{}, RobustLoss{RobustLoss::kCauchy, 0.05}}) {
    Eigen::MatrixXd h;
    Eigen::VectorXd g;
    fit_internal::FrameStats stats;
    ASSERT_TRUE(problem.Evaluate(x.data(), RestPose(c.skeleton), frame, nullptr, loss, &h, &g, &stats));
    Eigen::VectorXd r(m);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> j(m, n);
    problem.Jacobian(x.data(), RestPose(c.skeleton), frame, r.data(), j.data());
    // Residuals there are sqrt(c) r; the loss weight ρ'(|r|²) per observation.
    Eigen::VectorXd wdiag(m);
    for (int o = 0; o < m / 3; ++o) {
      const double sq = r.segment<3>(3 * o).squaredNorm() / conf[o];
      const double drho = loss.type == RobustLoss::kCauchy ? 1 / (1 + sq / (loss.scale * loss.scale)) : 1.0;
      wdiag.segment<3>(3 * o).setConstant(drho);
    }
    const Eigen::MatrixXd h_ref = j.transpose() * wdiag.asDiagonal() * j;
    const Eigen::VectorXd g_ref = j.transpose() * wdiag.asDiagonal() * r;
    EXPECT_LT((h - h_ref).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, h_ref.cwiseAbs().maxCoeff()));
    EXPECT_LT((g - g_ref).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, g_ref.cwiseAbs().maxCoeff()));
  }
}

TEST_P(PoseFitMethods, RecoversKnownPosesOfATreeCharacter) {
  const TreeCharacter c = MakeTreeCharacter(20, 2000);
  PoseFitOptions options;
  options.method = GetParam().method;
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  std::mt19937 rng(23);
  std::vector<Pose> truth;
  std::vector<Points3d> frames;
  for (int f = 0; f < 4; ++f) {
    truth.push_back(RandomPose(c.skeleton, rng, 0.6));
    frames.push_back(Skin(c.skeleton, c.rest, c.weights, truth.back(), GetParam().method));
  }
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  ASSERT_EQ(poses.size(), frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(report.frames[f].status, PoseFitStatus::kConverged) << f;
    EXPECT_LT(report.frames[f].rmse_relative, 1e-6) << f;
    EXPECT_LT(MaxJointError(*fitter, truth[f], poses[f]), 1e-6) << f;
    EXPECT_LT((poses[f].local[0].translation - truth[f].local[0].translation).norm(), 1e-6);
  }
}

// CesiumMan's walk: its rotation channels and the root's translation (the other channels are constant
// to float rounding, ~1e-6, and are held at rest so that the frames are exactly representable).
struct Cesium {
  GltfDocument doc;
  Points3d rest;
  SkinWeights weights;
};
std::unique_ptr<Cesium> LoadCesium() {
  auto doc = ReadGltf(std::string(RIGSOLVE_GLTF_SAMPLES) + "/CesiumMan/glTF-Binary/CesiumMan.glb");
  if (!doc.ok()) return nullptr;
  auto c = std::make_unique<Cesium>();
  c->doc = std::move(doc).value();
  c->rest = c->doc.meshes[0].primitives[0].positions;
  c->weights = c->doc.meshes[0].primitives[0].weights;
  c->weights.Normalize();
  return c;
}
Pose WalkPose(const Cesium& c, const PoseFitter& fitter, double t) {
  const Skeleton& s = c.doc.skins[0].skeleton;
  Pose p = RestPose(s);
  SampleAnimation(c.doc.animations[0], s, t, &p);
  for (int j = 0; j < s.num_joints(); ++j) {
    p.local[j].scale = s.rest_local(j).scale;
    if (j != fitter.rig().translated_root()) p.local[j].translation = s.rest_local(j).translation;
  }
  return p;
}

TEST_P(PoseFitMethods, RecoversCesiumManWalk) {
  auto c = LoadCesium();
  if (!c) GTEST_SKIP() << "CesiumMan.glb not found under " << RIGSOLVE_GLTF_SAMPLES << " (shared sample assets absent)";
  const Skeleton& s = c->doc.skins[0].skeleton;
  PoseFitOptions options;
  options.method = GetParam().method;
  auto fitter = PoseFitter::CreateForMesh({&s, &c->rest, &c->weights}, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::vector<Pose> truth;
  std::vector<Points3d> frames;
  for (int f = 0; f < 12; ++f) {
    truth.push_back(WalkPose(*c, *fitter, 0.05 + f / 6.0));
    frames.push_back(Skin(s, c->rest, c->weights, truth.back(), GetParam().method));
  }
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(report.frames[f].status, PoseFitStatus::kConverged) << f;
    EXPECT_LT(report.frames[f].rmse_relative, 1e-6) << f;
    EXPECT_LT(MaxJointError(*fitter, truth[f], poses[f]), 1e-6) << f;
  }
}

TEST(PoseFitNoise, RmseMatchesTheNoiseLevel) {
  const TreeCharacter c = MakeTreeCharacter(20, 3000);
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights});
  ASSERT_TRUE(fitter.ok());
  std::mt19937 rng(29);
  const Pose truth = RandomPose(c.skeleton, rng, 0.5);
  Points3d frame = Skin(c.skeleton, c.rest, c.weights, truth, SkinningMethod::kLbs);
  const double sigma = 0.005 * fitter->diagonal() / std::sqrt(3.0);  // 0.5 % of the diagonal per vertex (RMS length)
  std::normal_distribution<double> n(0, sigma);
  double noise_sq = 0;
  for (int v = 0; v < frame.rows(); ++v) {
    const Eigen::Vector3d e(n(rng), n(rng), n(rng));
    frame.row(v) += e.transpose();
    noise_sq += e.squaredNorm();
  }
  const double noise_rms = std::sqrt(noise_sq / frame.rows());
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(std::vector<Points3d>{frame}, &poses, &report).ok());
  EXPECT_EQ(report.frames[0].status, PoseFitStatus::kConverged);
  EXPECT_NEAR(report.frames[0].rmse, noise_rms, 0.1 * noise_rms);
  EXPECT_LE(report.frames[0].rmse, noise_rms);  // the truth is a candidate: the fit can only do better
}

TEST(PoseFitRobust, OutliersDoNotMoveThePose) {
  const TreeCharacter c = MakeTreeCharacter(20, 3000);
  std::mt19937 rng(31);
  const Pose truth = RandomPose(c.skeleton, rng, 0.5);
  Points3d frame = Skin(c.skeleton, c.rest, c.weights, truth, SkinningMethod::kLbs);
  std::uniform_real_distribution<double> u(0, 1);
  for (int v = 0; v < frame.rows(); ++v) {
    if (u(rng) < 0.1) frame.row(v) += (0.3 * testing::RandomVector(rng)).transpose();  // far away
  }
  for (RobustLoss loss : {RobustLoss{RobustLoss::kHuber, 0.0005}, RobustLoss{RobustLoss::kCauchy, 0.005}}) {
    PoseFitOptions options;
    options.loss = loss;
    options.max_iterations = 100;
    auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
    ASSERT_TRUE(fitter.ok());
    std::vector<Pose> poses;
    PoseFitReport report;
    ASSERT_TRUE(fitter->Fit(std::vector<Points3d>{frame}, &poses, &report).ok());
    EXPECT_LT(MaxJointError(*fitter, truth, poses[0]), 1e-3) << loss.type;
  }
  // Without a robust loss the same outliers bend the fit well beyond that.
  auto plain = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights});
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(plain->Fit(std::vector<Points3d>{frame}, &poses, &report).ok());
  EXPECT_GT(MaxJointError(*plain, truth, poses[0]), 1e-2);
}

TEST(PoseFitMarkers, CesiumManWithMissingMarkers) {
  auto c = LoadCesium();
  if (!c) GTEST_SKIP() << "CesiumMan.glb not found under " << RIGSOLVE_GLTF_SAMPLES << " (shared sample assets absent)";
  const Skeleton& s = c->doc.skins[0].skeleton;
  // 40 surface markers placed as on a capture suit: two on every skinned joint's segment (the vertex it
  // weighs most, and the one that spans the widest triangle with it and the joint), two more on the head.
  std::vector<Marker> markers;
  const int nv = static_cast<int>(c->rest.rows());
  auto weight_of = [&](int v, int j) {
    double w = 0;
    for (int i = 0; i < c->weights.influences; ++i) if (c->weights.joint(v, i) == j) w += c->weights.weight(v, i);
    return w;
  };
  auto add_marker = [&](int v) {
    Marker mk;
    mk.kind = Marker::kSurface;
    mk.vertices[0] = v;
    mk.barycentric[0] = 1;
    markers.push_back(mk);
  };
  int head = -1;
  for (int j = 0; j < s.num_joints(); ++j) {
    int first = -1;
    for (int v = 0; v < nv; ++v) if (weight_of(v, j) > 0.5 && (first < 0 || weight_of(v, j) > weight_of(first, j))) first = v;
    if (first < 0) continue;
    const Eigen::Vector3d origin = s.inverse_bind(j).inverse().translation();
    const Eigen::Vector3d a = c->rest.row(first).transpose() - origin;
    int second = -1;
    double best = 0;
    for (int v = 0; v < nv; ++v) {
      if (weight_of(v, j) <= 0.5) continue;
      const double area = a.cross(c->rest.row(v).transpose() - origin).norm();
      if (area > best) { best = area; second = v; }
    }
    add_marker(first);
    add_marker(second);
    head = j;  // the last skinned joint in depth-first order: the neck's end
  }
  for (int v = 0, extra = 0; v < nv && extra < 2; v += 97) {
    if (weight_of(v, head) > 0.9) { add_marker(v); ++extra; }
  }
  ASSERT_EQ(markers.size(), 40u);
  auto mesh_fitter = PoseFitter::CreateForMesh({&s, &c->rest, &c->weights});
  // Frame by frame from rest, each warm-started from the last: where markers are missing, the directions
  // they constrained keep the previous frame's values.
  PoseFitOptions options;
  auto fitter = PoseFitter::CreateForMarkers({&s, &c->rest, &c->weights}, markers, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::mt19937 rng(37);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Pose> truth;
  std::vector<Points3d> frames;
  for (int f = 0; f < 10; ++f) {
    truth.push_back(WalkPose(*c, *mesh_fitter, 0.1 + f * 0.08));
    const Points3d all = Skin(s, c->rest, c->weights, truth.back(), SkinningMethod::kLbs);
    Points3d y(40, 3);
    for (int m = 0; m < 40; ++m) y.row(m) = all.row(markers[m].vertices[0]);
    // Missing markers in every third frame.
    if (f % 3 == 1) {
      for (int m = 0; m < 40; ++m) if (u(rng) < 0.3) y.row(m).setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    frames.push_back(y);
  }
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok()) << report.message;
  for (size_t f = 0; f < frames.size(); ++f) {
    const Points3d want = Skin(s, c->rest, c->weights, truth[f], SkinningMethod::kLbs);
    const Points3d got = Skin(s, c->rest, c->weights, poses[f], SkinningMethod::kLbs);
    const double worst = (want - got).rowwise().norm().maxCoeff();
    EXPECT_LT(worst, 0.01 * fitter->diagonal()) << "frame " << f << " status " << PoseFitStatusName(report.frames[f].status);
  }
}

TEST(PoseFitWindow, JointWindowsWithSmoothnessRecoverASequence) {
  const TreeCharacter c = MakeTreeCharacter(12, 1200);
  std::mt19937 rng(41);
  const Pose a = RandomPose(c.skeleton, rng, 0.4), b = RandomPose(c.skeleton, rng, 0.4);
  std::vector<Pose> truth;
  std::vector<Points3d> frames;
  for (int f = 0; f < 9; ++f) {
    Pose p = a;
    const double t = f / 8.0;
    for (int j = 0; j < c.skeleton.num_joints(); ++j) p.local[j].rotation = a.local[j].rotation.slerp(t, b.local[j].rotation);
    p.local[0].translation = (1 - t) * a.local[0].translation + t * b.local[0].translation;
    truth.push_back(p);
    frames.push_back(Skin(c.skeleton, c.rest, c.weights, p, SkinningMethod::kLbs));
  }
  PoseFitOptions options;
  options.window = 4;
  options.smoothness_weight = 1e-9;  // tiny: the data decides, the coupling is exercised
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  ASSERT_TRUE(fitter.ok());
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_LT(report.frames[f].rmse_relative, 1e-6) << f;
    EXPECT_LT(MaxJointError(*fitter, truth[f], poses[f]), 1e-5) << f;
  }
}

TEST(PoseFitLimits, AnswersStayWithinTheRigsLimits) {
  const Skeleton s = testing::Chain(2, 0.5);
  Points3d rest(60, 3);
  SkinWeights w = SkinWeights::Zeros(60, 1);
  for (int v = 0; v < 60; ++v) {
    const double y = v / 60.0;
    rest.row(v) << 0.05 * std::cos(v), y, 0.05 * std::sin(v);
    w.joint(v, 0) = y < 0.5 ? 0 : 1;
    w.weight(v, 0) = 1;
  }
  IkRigDesc desc = IkRigDesc::AllLocked(s);
  desc.joints[0] = JointModel::Ball();
  desc.joints[1] = JointModel::Hinge(Eigen::Vector3d::UnitZ(), -0.5, 0.5);
  Result<IkRig> rig = IkRig::Build(s, desc);
  ASSERT_TRUE(rig.ok());
  Pose truth = RestPose(s);
  truth.local[1].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0, 0, 1.2));  // beyond the hinge's range
  const Points3d frame = Skin(s, rest, w, truth, SkinningMethod::kLbs);
  PoseFitOptions options;
  options.rig = &*rig;
  auto fitter = PoseFitter::CreateForMesh({&s, &rest, &w}, options);
  ASSERT_TRUE(fitter.ok()) << fitter.status().message();
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(std::vector<Points3d>{frame}, &poses, &report).ok());
  const Eigen::AngleAxisd hinge(poses[0].local[1].rotation);
  EXPECT_NEAR(std::abs(hinge.angle()), 0.5, 1e-9);
  EXPECT_GT(report.frames[0].rmse, 0.01);  // the limit holds even though the frame asks for more
}

TEST(PoseFitThreads, BitwiseIdenticalForEveryThreadCount) {
  const TreeCharacter c = MakeTreeCharacter(16, 5000);
  std::mt19937 rng(43);
  const Points3d frame = Skin(c.skeleton, c.rest, c.weights, RandomPose(c.skeleton, rng, 0.5), SkinningMethod::kDqs);
  std::vector<std::vector<Pose>> results;
  for (int threads : {1, 2, 5}) {
    PoseFitOptions options;
    options.method = SkinningMethod::kDqs;
    options.threads = threads;
    options.max_iterations = 4;
    auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
    ASSERT_TRUE(fitter.ok());
    std::vector<Pose> poses;
    PoseFitReport report;
    ASSERT_TRUE(fitter->Fit(std::vector<Points3d>{frame}, &poses, &report).ok());
    results.push_back(poses);
  }
  for (size_t r = 1; r < results.size(); ++r) {
    for (int j = 0; j < c.skeleton.num_joints(); ++j) {
      EXPECT_EQ(results[r][0].local[j].rotation.coeffs(), results[0][0].local[j].rotation.coeffs()) << j;
      EXPECT_EQ(results[r][0].local[j].translation, results[0][0].local[j].translation) << j;
    }
  }
}

// Thread-compatibility (issue 8): separate fitters over one shared character, fitted concurrently, give
// exactly the single-threaded answers.
TEST(PoseFitThreads, SeparateFittersRunConcurrently) {
  const TreeCharacter c = MakeTreeCharacter(12, 1500);
  std::mt19937 rng(59);
  std::vector<Points3d> frames;
  for (int f = 0; f < 4; ++f) frames.push_back(Skin(c.skeleton, c.rest, c.weights, RandomPose(c.skeleton, rng, 0.5), SkinningMethod::kLbs));
  auto fit = [&](int f, SkinningMethod m) {
    PoseFitOptions options;
    options.method = m;
    auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
    std::vector<Pose> poses;
    PoseFitReport report;
    EXPECT_TRUE(fitter->Fit(std::span<const Points3d>(&frames[f], 1), &poses, &report).ok());
    return poses[0];
  };
  std::vector<Pose> serial, parallel(8);
  for (int t = 0; t < 8; ++t) serial.push_back(fit(t % 4, t < 4 ? SkinningMethod::kLbs : SkinningMethod::kDqs));
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) threads.emplace_back([&, t] { parallel[t] = fit(t % 4, t < 4 ? SkinningMethod::kLbs : SkinningMethod::kDqs); });
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < 8; ++t) {
    for (int j = 0; j < c.skeleton.num_joints(); ++j) {
      EXPECT_EQ(parallel[t].local[j].rotation.coeffs(), serial[t].local[j].rotation.coeffs()) << t << " " << j;
      EXPECT_EQ(parallel[t].local[j].translation, serial[t].local[j].translation) << t << " " << j;
    }
  }
}

TEST(PoseFitObservability, UnseenJointsKeepTheirStartingValue) {
  const TreeCharacter c = MakeTreeCharacter(10, 500);
  std::vector<double> confidence(c.rest.rows(), 1.0);
  // Hide every vertex of joint 9's bone (a leaf here) and its neighbours' weights on it.
  SkinWeights w = c.weights;
  for (int v = 0; v < w.num_vertices(); ++v) {
    for (int i = 0; i < w.influences; ++i) if (w.joint(v, i) == 9 && w.weight(v, i) > 0) confidence[v] = 0;
  }
  PoseFitOptions options;
  options.confidence = confidence;
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &w}, options);
  ASSERT_TRUE(fitter.ok());
  ASSERT_EQ(c.skeleton.subtree_end(9), 10) << "fixture: joint 9 should be a leaf";
  std::mt19937 rng(47);
  const Pose truth = RandomPose(c.skeleton, rng, 0.5);
  Pose start = RestPose(c.skeleton);
  start.local[9].rotation = AngleAxisToQuaternion(Eigen::Vector3d(0.1, 0.2, 0.3));
  std::vector<Pose> poses(1, start);
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(std::vector<Points3d>{Skin(c.skeleton, c.rest, w, truth, SkinningMethod::kLbs)}, &poses, &report).ok());
  EXPECT_LT(RotationAngle(poses[0].local[9].rotation, start.local[9].rotation), 1e-12);
  EXPECT_LT(report.frames[0].rmse_relative, 1e-6);
}

TEST(PoseFitProgress, CallbackStopsTheFit) {
  const TreeCharacter c = MakeTreeCharacter(10, 500);
  std::mt19937 rng(53);
  std::vector<Points3d> frames;
  for (int f = 0; f < 5; ++f) frames.push_back(Skin(c.skeleton, c.rest, c.weights, RandomPose(c.skeleton, rng, 0.5), SkinningMethod::kLbs));
  int calls = 0;
  PoseFitOptions options;
  options.progress = [&](const PoseFitProgress& p) { ++calls; return p.frames_done < 2; };
  auto fitter = PoseFitter::CreateForMesh({&c.skeleton, &c.rest, &c.weights}, options);
  std::vector<Pose> poses;
  PoseFitReport report;
  ASSERT_TRUE(fitter->Fit(frames, &poses, &report).ok());
  EXPECT_EQ(report.status, PoseFitStatus::kStopped);
  EXPECT_EQ(report.frames[4].status, PoseFitStatus::kStopped);
  EXPECT_NE(report.frames[0].status, PoseFitStatus::kStopped);
  EXPECT_EQ(poses.size(), frames.size());
  EXPECT_GT(calls, 0);
  EXPECT_NE(report.message.find("stopped"), std::string::npos);
}

TEST(PoseFitValidity, BadInputIsRejectedWithAMessage) {
  const TreeCharacter c = MakeTreeCharacter(6, 100);
  const FitCharacter ch{&c.skeleton, &c.rest, &c.weights};
  auto fitter = PoseFitter::CreateForMesh(ch);
  ASSERT_TRUE(fitter.ok());
  std::vector<Pose> poses;
  PoseFitReport report;
  auto fails = [&](const std::vector<Points3d>& frames, const char* fragment) {
    std::vector<Pose> p = poses;
    const Status s = fitter->Fit(frames, &p, &report);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << fragment;
    EXPECT_NE(s.message().find(fragment), std::string::npos) << s.message();
  };
  fails({Points3d::Zero(99, 3)}, "has 99 vertices, the model has 100");
  Points3d nan = c.rest;
  nan(3, 1) = std::numeric_limits<double>::quiet_NaN();
  fails({nan}, "row 3 holds NaN or Inf");
  poses.assign(2, RestPose(c.skeleton));
  fails({c.rest}, "2 starting poses for 1 frames");
  poses.assign(1, RestPose(c.skeleton));
  poses[0].local[2].translation.x() = std::numeric_limits<double>::infinity();
  fails({c.rest}, "starting pose 0");
  // Missing rows when allowed.
  PoseFitOptions missing;
  missing.nan_is_missing = true;
  auto tolerant = PoseFitter::CreateForMesh(ch, missing);
  Points3d holes = c.rest;
  holes.row(4).setConstant(std::numeric_limits<double>::quiet_NaN());
  std::vector<Pose> p;
  ASSERT_TRUE(tolerant->Fit(std::vector<Points3d>{holes}, &p, &report).ok());
  EXPECT_EQ(report.frames[0].observed, 99);

  auto create_fails = [&](const FitCharacter& character, const PoseFitOptions& o, const char* fragment) {
    auto f = PoseFitter::CreateForMesh(character, o);
    ASSERT_FALSE(f.ok()) << fragment;
    EXPECT_NE(f.status().message().find(fragment), std::string::npos) << f.status().message();
  };
  create_fails({&c.skeleton, nullptr, &c.weights}, {}, "needs a skeleton, a rest mesh and weights");
  Points3d short_rest = c.rest.topRows(50);
  create_fails({&c.skeleton, &short_rest, &c.weights}, {}, "100 weight rows for 50 rest vertices");
  SkinWeights zero = c.weights;
  for (int i = 0; i < zero.influences; ++i) zero.weight(7, i) = 0;
  create_fails({&c.skeleton, &c.rest, &zero}, {}, "vertex 7 has no non-zero skin weight");
  PoseFitOptions o;
  o.method = SkinningMethod::kCor;
  create_fails(ch, o, "method 'cor' is not supported");
  o = {};
  o.window = 0;
  create_fails(ch, o, "window must be >= 1");
  o = {};
  o.confidence.assign(3, 1.0);
  create_fails(ch, o, "3 confidences for 100 vertices");
  o = {};
  o.loss = {RobustLoss::kHuber, -1};
  create_fails(ch, o, "scale must be > 0");
  const Skeleton other = testing::Chain(5, 0.2);
  Result<IkRig> other_rig = IkRig::Build(other, [&] { IkRigDesc d = IkRigDesc::AllLocked(other); d.joints[1] = JointModel::Ball(); return d; }());
  o = {};
  o.rig = &*other_rig;
  create_fails(ch, o, "the rig was built on another skeleton");

  Marker bad;
  bad.kind = Marker::kSurface;
  bad.vertices[0] = 500;
  auto m = PoseFitter::CreateForMarkers(ch, std::vector<Marker>{bad});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("vertex 500 is not in the mesh"), std::string::npos);
  bad.vertices[0] = 1;
  bad.barycentric[0] = 0.7;
  m = PoseFitter::CreateForMarkers(ch, std::vector<Marker>{bad});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("sum to 0.7"), std::string::npos);
  Marker joint_marker{"hand", Marker::kJoint, 42};
  m = PoseFitter::CreateForMarkers(ch, std::vector<Marker>{joint_marker});
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("marker 0 'hand': joint 42 is not in the skeleton"), std::string::npos);
}

TEST(PoseFitValidity, ParsesRobustLosses) {
  EXPECT_EQ(ParseRobustLoss("none")->type, RobustLoss::kNone);
  EXPECT_EQ(ParseRobustLoss("huber:0.01")->scale, 0.01);
  EXPECT_EQ(ParseRobustLoss("cauchy:2")->type, RobustLoss::kCauchy);
  for (const char* bad : {"huber", "huber:", "huber:-1", "l1:0.1", "cauchy:abc"}) EXPECT_FALSE(ParseRobustLoss(bad).ok()) << bad;
}

}  // namespace
}  // namespace rigsolve
