// The public pose-fit cost functions (pose_costs.h): every cost against ceres::GradientChecker's numeric
// derivatives (LBS, DQS near the quaternion sign switch, CoR, the blend, scaled joints, every joint
// model), their values against the reference skinning loop, the fitter's analytic observation Jacobian
// against the autodiff one, the block layout against PoseFitter's, and the robust losses against Ceres'.
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <random>

#include "common/gradient_check.h"
#include "common/test_rigs.h"
#include "pose_fit_problem.h"
#include "rigsolve/fitting/pose_costs.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/fitting/robust_loss.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve {
namespace {

using testing::ExpectGradientMatches;
using testing::RandomVector;

// A 6-joint chain with random rest locals (non-uniform scale when `scaled`), one joint of each model.
struct Scene {
  Skeleton skeleton;
  IkRig rig;
  Points3d rest;
  SkinWeights weights;
};

std::unique_ptr<Scene> MakeScene(bool scaled, unsigned seed) {
  std::mt19937 rng(seed);
  RawSkeleton raw;
  for (int i = 0; i < 6; ++i) {
    RawJoint j;
    j.name = testing::JointName(i);
    j.parent = i - 1;
    j.rest_local = testing::RandomLocal(rng, scaled);
    j.rest_local.translation = Eigen::Vector3d(0, 0.5, 0) + 0.2 * RandomVector(rng);
    raw.joints.push_back(j);
  }
  auto scene = std::make_unique<Scene>();
  scene->skeleton = testing::BindAtRest(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(scene->skeleton);
  desc.joints[0] = JointModel::Ball();
  desc.joints[1] = JointModel::Hinge(Eigen::Vector3d(0, 0, 1), -1.5, 1.5);
  desc.joints[2] = JointModel::Euler("ZXY", Eigen::Vector3d::Constant(-1), Eigen::Vector3d::Constant(1));
  desc.joints[3] = JointModel::SwingTwist(Eigen::Vector3d(0, 1, 0), -0.8, 0.8, 0.9, 0.6);
  desc.joints[4] = JointModel::Ball();
  desc.root_translates = true;
  scene->rig = *IkRig::Build(scene->skeleton, desc);
  const int nv = 40;
  scene->rest.resize(nv, 3);
  scene->weights = SkinWeights::Zeros(nv, 3);
  std::vector<Affine3<double>> model(6);
  LocalToModel<double>(scene->skeleton, scene->skeleton.rest_locals(), model);
  std::uniform_int_distribution<int> joint(0, 5);
  std::uniform_real_distribution<double> u(0.1, 1);
  for (int v = 0; v < nv; ++v) {
    const int j = joint(rng);
    scene->rest.row(v) = (model[j] * (0.3 * RandomVector(rng))).transpose();
    float sum = 0;
    for (int i = 0; i < 3; ++i) {
      scene->weights.joint(v, i) = static_cast<uint16_t>(std::clamp(j + i - 1, 0, 5));
      scene->weights.weight(v, i) = static_cast<float>(u(rng));
      sum += scene->weights.weight(v, i);
    }
    for (int i = 0; i < 3; ++i) scene->weights.weight(v, i) /= sum;
  }
  return scene;
}

// Random parameters inside the bounds (and random extra translations / scales).
std::vector<std::vector<double>> RandomBlocks(const PoseBlocks& blocks, std::mt19937& rng, double spread) {
  std::vector<double> flat(blocks.num_params());
  std::uniform_real_distribution<double> u(-spread, spread);
  for (double& x : flat) x = u(rng);
  std::vector<std::vector<double>> out = blocks.SplitParams(flat);
  for (int b = 0; b < blocks.num_blocks(); ++b) {
    for (int k = 0; k < blocks.block_size(b); ++k) out[b][k] = std::clamp(out[b][k], blocks.lower_bound(b, k), blocks.upper_bound(b, k));
  }
  return out;
}

struct MethodCase {
  SkinningMethod method;
  bool scaled;
  const char* name;
};
class SkinnedPointCosts : public ::testing::TestWithParam<MethodCase> {};
INSTANTIATE_TEST_SUITE_P(
    Methods, SkinnedPointCosts,
    ::testing::Values(MethodCase{SkinningMethod::kLbs, false, "lbs"}, MethodCase{SkinningMethod::kLbs, true, "lbs_scaled"},
                      MethodCase{SkinningMethod::kDqs, false, "dqs"}, MethodCase{SkinningMethod::kDqs, true, "dqs_scaled"},
                      MethodCase{SkinningMethod::kCor, false, "cor"}, MethodCase{SkinningMethod::kCor, true, "cor_scaled"},
                      MethodCase{SkinningMethod::kBlend, true, "blend_scaled"}),
    [](const auto& info) { return std::string(info.param.name); });

TEST_P(SkinnedPointCosts, PassTheGradientCheckerAndMatchTheReferenceSkinning) {
  const MethodCase mc = GetParam();
  auto scene = MakeScene(mc.scaled, 3);
  std::vector<uint32_t> triangles;  // any triangles: the centres only need to differ from the vertices
  for (uint32_t v = 0; v + 2 < 40; v += 3) triangles.insert(triangles.end(), {v, v + 1, v + 2});
  Result<Points3d> centers = ComputeRotationCenters(scene->rest, triangles, scene->weights);
  ASSERT_TRUE(centers.ok()) << centers.status().message();
  for (bool fit_extras : {false, true}) {
    const PoseBlocks blocks = PoseBlocks::Create(scene->rig, fit_extras, fit_extras);
    std::mt19937 rng(11);
    for (int trial = 0; trial < 3; ++trial) {
      std::vector<std::vector<double>> x = RandomBlocks(blocks, rng, 0.8);
      const Pose base = RestPose(scene->skeleton);
      const Pose pose = blocks.ToPose(x, base);
      // The reference loop over the whole mesh at the same pose.
      SkinMeshInput in;
      in.rest = &scene->rest;
      in.weights = &scene->weights;
      const std::vector<Affine3<double>> skinning = testing::SkinningFor(scene->skeleton, pose);
      in.skinning = skinning;
      in.method = mc.method;
      in.centers = &*centers;
      Points3d positions, normals;
      ASSERT_TRUE(SkinMesh(in, &positions, &normals).ok());
      for (int v = 0; v < scene->rest.rows(); v += 7) {
        auto point = SkinnedPoint::ForVertex(blocks, base, mc.method, scene->rest, scene->weights, v, &*centers);
        ASSERT_TRUE(point.ok()) << point.status().message();
        std::vector<double*> params = blocks.Pointers(point->blocks(), x);
        Eigen::Vector3d p;
        ASSERT_TRUE((*point)(params.data(), &p));
        // 1e-6: SkinMesh blends the float weights as given, SkinnedPoint renormalises them in double.
        EXPECT_LT((p - positions.row(v).transpose()).norm(), 1e-6) << "vertex " << v;
        std::unique_ptr<ceres::CostFunction> cost(MakeSkinnedPointCost(*point, Eigen::Vector3d(0.1, 0.2, 0.3), 2.0));
        ASSERT_NE(cost, nullptr);
        ExpectGradientMatches(*cost, params, 1e-6, std::string(mc.name) + " vertex " + std::to_string(v));
      }
    }
  }
}

// DQS aligns every quaternion's sign to the pivot's: near a rotation half a turn from the pivot's the
// sign flips. On either side the derivative is smooth, and the autodiff one follows it.
TEST(SkinnedPointCostsDqs, NearTheAntipodalSignSwitch) {
  const Skeleton s = testing::Chain(2, 0.5);
  IkRigDesc desc = IkRigDesc::AllLocked(s);
  desc.joints[1] = JointModel::Hinge(Eigen::Vector3d(0, 0, 1), -4, 4);
  const IkRig rig = *IkRig::Build(s, desc);
  const PoseBlocks blocks = PoseBlocks::Create(rig);
  Points3d rest(1, 3);
  rest << 0.05, 0.5, 0.02;
  SkinWeights w = SkinWeights::Zeros(1, 2);
  w.joint(0, 0) = 0; w.weight(0, 0) = 0.6f;
  w.joint(0, 1) = 1; w.weight(0, 1) = 0.4f;
  auto point = SkinnedPoint::ForVertex(blocks, RestPose(s), SkinningMethod::kDqs, rest, w, 0);
  ASSERT_TRUE(point.ok());
  std::unique_ptr<ceres::CostFunction> cost(MakeSkinnedPointCost(*point, Eigen::Vector3d::Zero()));
  for (double angle : {3.1, 3.13, 3.15, 3.2}) {  // the switch is at pi; the probe's steps reach 3e-4 from it
    std::vector<std::vector<double>> x = {{angle}};
    ExpectGradientMatches(*cost, blocks.Pointers(point->blocks(), x), 1e-6, "hinge at " + std::to_string(angle), 1e-4);
  }
}

TEST(SkinnedPointCostsMarkers, JointAndSurfacePointsPassTheGradientChecker) {
  auto scene = MakeScene(true, 5);
  const PoseBlocks blocks = PoseBlocks::Create(scene->rig, false, true);
  std::mt19937 rng(13);
  std::vector<std::vector<double>> x = RandomBlocks(blocks, rng, 0.7);
  const Pose base = RestPose(scene->skeleton);
  auto joint_point = SkinnedPoint::ForJointPoint(blocks, base, 4, Eigen::Vector3d(0.1, 0.05, -0.02));
  ASSERT_TRUE(joint_point.ok());
  // Known answer: the point is the joint's model transform applied to the offset.
  std::vector<Affine3<double>> model(6);
  LocalToModel<double>(scene->skeleton, blocks.ToPose(x, base).local, model);
  std::vector<double*> params = blocks.Pointers(joint_point->blocks(), x);
  Eigen::Vector3d p;
  ASSERT_TRUE((*joint_point)(params.data(), &p));
  EXPECT_LT((p - model[4] * Eigen::Vector3d(0.1, 0.05, -0.02)).norm(), 1e-12);
  std::unique_ptr<ceres::CostFunction> cost(MakeSkinnedPointCost(*joint_point, Eigen::Vector3d::Ones()));
  ExpectGradientMatches(*cost, params, 1e-6, "joint marker");

  const int vertices[3] = {2, 9, 30};
  const double bary[3] = {0.2, 0.5, 0.3};
  for (SkinningMethod m : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
    auto surface = SkinnedPoint::ForSurfacePoint(blocks, base, m, scene->rest, scene->weights, vertices, bary);
    ASSERT_TRUE(surface.ok()) << surface.status().message();
    std::unique_ptr<ceres::CostFunction> c(MakeSkinnedPointCost(*surface, Eigen::Vector3d::Zero()));
    ExpectGradientMatches(*c, blocks.Pointers(surface->blocks(), x), 1e-6, std::string("surface ") + SkinningMethodName(m));
  }
}

TEST(SkinnedPointCostsPriors, PriorAndDifferenceCostsPassTheGradientChecker) {
  const std::vector<double> center = {0.1, -0.2, 0.3};
  std::unique_ptr<ceres::CostFunction> prior(MakeBlockPriorCost(center, 4.0));
  std::vector<double> a = {0.5, 0.5, 0.5}, b = {-0.1, 0.2, 0.0};
  std::vector<double*> one = {a.data()};
  ExpectGradientMatches(*prior, one, 1e-8, "prior");
  double r[3];
  const double* pa = a.data();
  ASSERT_TRUE(prior->Evaluate(&pa, r, nullptr));
  EXPECT_NEAR(r[0], 2 * (0.5 - 0.1), 1e-15);  // sqrt(4) (x − c)
  std::unique_ptr<ceres::CostFunction> diff(MakeBlockDifferenceCost(3, 9.0));
  std::vector<double*> two = {a.data(), b.data()};
  ExpectGradientMatches(*diff, two, 1e-8, "difference");
  ASSERT_TRUE(diff->Evaluate(two.data(), r, nullptr));
  EXPECT_NEAR(r[1], 3 * (0.5 - 0.2), 1e-15);
}

// The Ceres backend's per-observation analytic Jacobian (the built-in solver's derivatives) against the
// public autodiff cost, block by block: exact for LBS with scale and for DQS without.
TEST(SkinnedPointCostsFitter, AnalyticObservationJacobianMatchesAutodiff) {
  for (auto [method, scaled] : {std::pair{SkinningMethod::kLbs, true}, std::pair{SkinningMethod::kDqs, false}}) {
    auto scene = MakeScene(scaled, 17);
    PoseFitOptions options;
    options.method = method;
    options.rig = &scene->rig;
    options.fit_translations = true;
    options.fit_scale = method == SkinningMethod::kLbs;
    auto fitter = PoseFitter::CreateForMesh({&scene->skeleton, &scene->rest, &scene->weights}, options);
    ASSERT_TRUE(fitter.ok()) << fitter.status().message();
    const PoseBlocks blocks = PoseBlocks::Create(scene->rig, options.fit_translations, options.fit_scale);
    ASSERT_EQ(blocks.num_params(), fitter->num_params());
    std::mt19937 rng(19);
    std::vector<std::vector<double>> x = RandomBlocks(blocks, rng, 0.6);
    const std::vector<double> flat = blocks.JoinParams(x);
    const Pose base = RestPose(scene->skeleton);
    // The flat layout is PoseFitter's: the same pose both ways.
    const Pose via_fitter = fitter->ParamsToPose(flat, base), via_blocks = blocks.ToPose(x, base);
    for (int j = 0; j < 6; ++j) {
      EXPECT_LT((via_fitter.local[j].ToAffine().matrix() - via_blocks.local[j].ToAffine().matrix()).norm(), 1e-14) << j;
    }
    // The fitter's dense Jacobian (rows 3v..3v+2) against the autodiff cost's blocks.
    const int nv = static_cast<int>(scene->rest.rows()), n = fitter->num_params();
    std::vector<double> residuals(3 * nv), jacobian(static_cast<size_t>(3 * nv) * n);
    const Points3d zero = Points3d::Zero(nv, 3);
    ASSERT_TRUE(fitter->EvaluateResiduals(zero, base, flat, residuals, jacobian).ok());
    for (int v = 0; v < nv; ++v) {
      auto point = SkinnedPoint::ForVertex(blocks, base, method, scene->rest, scene->weights, v);
      ASSERT_TRUE(point.ok());
      std::unique_ptr<ceres::CostFunction> cost(MakeSkinnedPointCost(*point, Eigen::Vector3d::Zero()));
      std::vector<double*> params = blocks.Pointers(point->blocks(), x);
      std::vector<std::vector<double>> jac(params.size());
      std::vector<double*> jac_ptr;
      for (size_t i = 0; i < params.size(); ++i) { jac[i].resize(3 * point->block_sizes()[i]); jac_ptr.push_back(jac[i].data()); }
      double r[3];
      ASSERT_TRUE(cost->Evaluate(params.data(), r, jac_ptr.data()));
      // Tolerances: the fitter normalises the float weight rows in float, SkinnedPoint in double (~1e-7
      // relative), and the polar split's Newton iteration stops at rounding, its derivative a little later.
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(r[k], residuals[3 * v + k], 1e-6 * (1 + std::abs(r[k])));
      for (size_t i = 0; i < params.size(); ++i) {
        const int b = point->blocks()[i];
        for (int k = 0; k < blocks.block_size(b); ++k) {
          for (int row = 0; row < 3; ++row) {
            const double a = jac[i][row * blocks.block_size(b) + k];
            EXPECT_NEAR(a, jacobian[static_cast<size_t>(3 * v + row) * n + blocks.block_params(b)[k]], 1e-6 * (1 + std::abs(a)))
                << SkinningMethodName(method) << " vertex " << v << " block " << b << " entry " << k;
          }
        }
      }
    }
  }
}

TEST(SkinnedPointCostsValidity, BadPointsAreRejected) {
  auto scene = MakeScene(false, 23);
  const PoseBlocks blocks = PoseBlocks::Create(scene->rig);
  const Pose base = RestPose(scene->skeleton);
  EXPECT_FALSE(SkinnedPoint::ForVertex(blocks, base, SkinningMethod::kLbs, scene->rest, scene->weights, 400).ok());
  EXPECT_FALSE(SkinnedPoint::ForVertex(blocks, base, SkinningMethod::kCor, scene->rest, scene->weights, 0).ok());  // no centres
  EXPECT_FALSE(SkinnedPoint::ForJointPoint(blocks, base, 9, Eigen::Vector3d::Zero()).ok());
  EXPECT_FALSE(SkinnedPoint::Create(blocks, base, SkinningMethod::kLbs, {}).ok());
  SkinSample zero;
  zero.influences = {{1, 0.0}};
  EXPECT_FALSE(SkinnedPoint::Create(blocks, base, SkinningMethod::kLbs, {zero}).ok());
  const int vertices[3] = {0, 1, -1};
  const double bary[3] = {0.5, 0.4, 0};
  EXPECT_FALSE(SkinnedPoint::ForSurfacePoint(blocks, base, SkinningMethod::kLbs, scene->rest, scene->weights, vertices, bary).ok());
}

TEST(RobustLosses, MatchCeresLossesAndParse) {
  for (const char* text : {"huber:0.02", "cauchy:0.02", "soft_l1:0.02", "arctan:0.02", "tukey:0.02"}) {
    Result<RobustLoss> loss = ParseRobustLoss(text);
    ASSERT_TRUE(loss.ok()) << text;
    EXPECT_EQ(std::string(RobustLossName(loss->type)) + ":0.02", text);
    std::unique_ptr<ceres::LossFunction> ceres_loss(MakeCeresLoss(*loss));
    ASSERT_NE(ceres_loss, nullptr);
    for (double s : {0.0, 1e-6, 1e-4, 4e-4, 1e-3, 0.5}) {
      double rho[3], d = 0;
      ceres_loss->Evaluate(s, rho);
      const double value = RobustRho(*loss, s, &d);
      EXPECT_NEAR(value, rho[0], 1e-12 * (1 + rho[0])) << text << " s=" << s;
      EXPECT_NEAR(d, rho[1], 1e-9) << text << " s=" << s;
      if (s < 1e-5) {
        EXPECT_NEAR(value, s, 0.05 * s + 1e-15) << text << ": ρ(s) ≈ s near zero";
      }
    }
  }
  EXPECT_EQ(MakeCeresLoss(RobustLoss{}), nullptr);
  EXPECT_FALSE(ParseRobustLoss("welsch:0.1").ok());
  EXPECT_FALSE(ParseRobustLoss("tukey").ok());
  EXPECT_FALSE(ParseRobustLoss("tukey:-1").ok());
}

}  // namespace
}  // namespace rigsolve
