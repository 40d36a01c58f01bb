// ik_costs.h: input validation, Jacobians against Ceres' GradientChecker for every target type and
// joint model, the same residuals and Jacobian as IkSolver's built-in evaluation, residual norms against
// EvaluateTargets (known answers), and a ceres::Problem made only of these costs solving position targets.
#include <gtest/gtest.h>
#include <ceres/gradient_checker.h>

#include <cmath>
#include <random>

#include "ik/ik_chains.h"
#include "rigsolve/ik/ik_costs.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_solver.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

std::unique_ptr<ceres::CostFunction> TargetCost(const IkRig& rig, const IkTarget& t, const Pose* base = nullptr) {
  Result<std::unique_ptr<ceres::CostFunction>> cost = MakeIkTargetCost(rig, t, base);
  EXPECT_TRUE(cost.ok()) << cost.status().message();
  return cost.ok() ? std::move(cost).value() : nullptr;
}

// Residuals (and, when jacobian is not null, the row-major rows x n Jacobian) of one cost at x.
std::vector<double> Residuals(const ceres::CostFunction& cost, const std::vector<double>& x, std::vector<double>* jacobian = nullptr) {
  std::vector<double> r(cost.num_residuals());
  const double* params[] = {x.data()};
  double* jac[] = {nullptr};
  if (jacobian) {
    jacobian->assign(static_cast<size_t>(cost.num_residuals()) * x.size(), 0.0);
    jac[0] = jacobian->data();
  }
  EXPECT_TRUE(cost.Evaluate(params, r.data(), jacobian ? jac : nullptr));
  return r;
}

double Norm3(const double* r) { return std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]); }

// The rest pose with the locked joints turned, so that the base pose really enters the costs.
Pose TurnedBase(const IkRig& rig, std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  Pose base = RestPose(rig.skeleton());
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    if (rig.param_offset(j) < 0) base.local[j].rotation = Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
  }
  return base;
}

// Every target type, aimed near a random pose within limits.
std::vector<IkTarget> RandomTargets(const IkRig& rig, std::mt19937& rng) {
  return testing::EveryTarget(rig, testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng)), rng);
}

TEST(IkCostsValidity, BadInputIsRejected) {
  auto c = testing::BranchRig();
  const IkRig& rig = *c->rig;
  IkTarget bad = IkTarget::Position(17, Vector3d::Zero());
  EXPECT_EQ(MakeIkTargetCost(rig, bad).status().code(), StatusCode::kInvalidArgument);
  bad = IkTarget::Position(0, Vector3d(std::nan(""), 0, 0));
  EXPECT_EQ(MakeIkTargetCost(rig, bad).status().code(), StatusCode::kInvalidArgument);
  bad = IkTarget::Position(0, Vector3d::Zero(), -1);
  EXPECT_EQ(MakeIkTargetCost(rig, bad).status().code(), StatusCode::kInvalidArgument);
  Pose short_base;
  short_base.local.resize(2);
  EXPECT_EQ(MakeIkTargetCost(rig, IkTarget::Position(0, Vector3d::Zero()), &short_base).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeRestPriorCost(rig, -1).status().code(), StatusCode::kInvalidArgument);
  const std::vector<double> w(rig.num_params(), 1.0), c2(rig.num_params() - 1, 0.0);
  EXPECT_EQ(MakeParamPriorCost(rig.num_params(), w, c2).status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(MakeRestPriorCost(rig, 0.5).ok());
  EXPECT_EQ(MakeRestPriorCost(rig, 0.5).value()->num_residuals(), rig.num_params());
}

// Every target type on a rig with every joint model (ball root that translates, Euler, swing-twist,
// hinge, ball), at random parameters within limits and over a base pose with turned locked joints.
void CheckGradients(const testing::IkChain& c, uint32_t seed) {
  const IkRig& rig = *c.rig;
  std::mt19937 rng(seed);
  const Pose base = TurnedBase(rig, rng);
  // GradientChecker differentiates by Ridders' method, whose default first step (1e-2 of each
  // parameter) is large against the residuals' curvature and can cross the orientation rows' sign
  // switch at a half turn: 1e-4 keeps the probe local.
  ceres::NumericDiffOptions numeric;
  numeric.ridders_relative_initial_step_size = 1e-4;
  int probes = 0;
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
    const std::vector<IkTarget> targets = RandomTargets(rig, rng);
    std::vector<std::unique_ptr<ceres::CostFunction>> costs;
    for (const IkTarget& t : targets) costs.push_back(TargetCost(rig, t, &base));
    costs.push_back(std::move(MakeRestPriorCost(rig, 0.3)).value());
    for (size_t k = 0; k < costs.size(); ++k) {
      ASSERT_NE(costs[k], nullptr);
      ceres::GradientChecker checker(costs[k].get(), static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), numeric);
      ceres::GradientChecker::ProbeResults results;
      const double* params[] = {x.data()};
      EXPECT_TRUE(checker.Probe(params, 1e-6, &results))
          << (k < targets.size() ? IkTargetTypeName(targets[k].type) : "rest prior") << ", trial " << trial << ": " << results.error_log;
      ++probes;
    }
  }
  EXPECT_EQ(probes, 5 * 7);
}

TEST(IkCostsJacobian, EveryTargetAndJointModelPassGradientChecker) { CheckGradients(*testing::BranchRig(), 3); }
TEST(IkCostsJacobian, UniformNonUnitScalePassesGradientChecker) { CheckGradients(*testing::BranchRig(true), 4); }

// The costs and IkSolver's built-in evaluation compute the same residual rows and Jacobian.
TEST(IkCostsResult, SameResidualsAndJacobianAsTheSolver) {
  auto c = testing::BranchRig();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(5);
  const Pose base = TurnedBase(rig, rng);
  const int n = rig.num_params();
  for (int trial = 0; trial < 5; ++trial) {
    const std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
    const std::vector<IkTarget> targets = RandomTargets(rig, rng);
    Result<IkSolver> solver = IkSolver::Create(rig, targets);
    ASSERT_TRUE(solver.ok());
    const int m = solver->num_residuals();
    std::vector<double> r(m), jac(static_cast<size_t>(m) * n);
    ASSERT_TRUE(solver->EvaluateResiduals(targets, base, x, r, jac).ok());
    int row = 0;
    for (const IkTarget& t : targets) {
      std::vector<double> jc;
      const std::vector<double> rc = Residuals(*TargetCost(rig, t, &base), x, &jc);
      ASSERT_EQ(static_cast<int>(rc.size()), IkTargetResidualCount(t));
      for (size_t i = 0; i < rc.size(); ++i, ++row) {
        EXPECT_NEAR(rc[i], r[row], 1e-12) << IkTargetTypeName(t.type) << " row " << i;
        for (int col = 0; col < n; ++col) {
          EXPECT_NEAR(jc[i * n + col], jac[static_cast<size_t>(row) * n + col], 1e-9)
              << IkTargetTypeName(t.type) << " (" << i << ", " << col << ")";
        }
      }
    }
    EXPECT_EQ(row, m);
  }
}

// |r| against EvaluateTargets' errors, and against answers known by construction.
TEST(IkCostsResult, ResidualNormsAgreeWithEvaluateTargets) {
  auto c = testing::BranchRig();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(6);
  for (int trial = 0; trial < 10; ++trial) {
    const std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
    const Pose pose = testing::PoseOf(rig, x);
    std::vector<IkTarget> targets = RandomTargets(rig, rng);
    // Known answers: the hand 5 cm off, the wrist turned by 0.3 rad, weight 4 (sqrt 2).
    Vector3d p;
    Quaterniond q;
    testing::EffectorFrame(rig, pose, rig.FindEffector("hand"), &p, &q);
    targets.push_back(IkTarget::Position(rig.FindEffector("hand"), p + Vector3d(0.03, -0.04, 0), 4.0));
    testing::EffectorFrame(rig, pose, rig.FindEffector("wrist"), &p, &q);
    const Quaterniond turn(Eigen::AngleAxisd(0.3, Vector3d(2, -1, 1).normalized()));
    targets.push_back(IkTarget::Orientation(rig.FindEffector("wrist"), q * turn, 4.0));
    IkReport report;
    EvaluateTargets(rig, pose, targets, &report);
    for (size_t k = 0; k < targets.size(); ++k) {
      const IkTarget& t = targets[k];
      const double sw = std::sqrt(t.weight);
      const std::vector<double> r = Residuals(*TargetCost(rig, t), x);
      auto angle = [&](const double* rows) { return 2 * std::asin(std::min(1.0, Norm3(rows) / (2 * sw))); };
      switch (t.type) {
        case IkTargetType::kPosition: EXPECT_NEAR(Norm3(r.data()) / sw, report.position_errors[k], 1e-12); break;
        case IkTargetType::kOrientation: EXPECT_NEAR(angle(r.data()), report.orientation_errors[k], 1e-9); break;
        case IkTargetType::kPose:
          EXPECT_NEAR(Norm3(r.data()) / sw, report.position_errors[k], 1e-12);
          EXPECT_NEAR(angle(r.data() + 3), report.orientation_errors[k], 1e-9);
          break;
        case IkTargetType::kAim:
        case IkTargetType::kPole: EXPECT_NEAR(angle(r.data()), report.orientation_errors[k], 1e-9) << IkTargetTypeName(t.type); break;
      }
    }
    const size_t known = targets.size() - 2;
    EXPECT_NEAR(Norm3(Residuals(*TargetCost(rig, targets[known]), x).data()), 2 * 0.05, 1e-12);
    EXPECT_NEAR(Norm3(Residuals(*TargetCost(rig, targets[known + 1]), x).data()), 2 * 2 * std::sin(0.15), 1e-12);
  }
}

// A problem of these costs only, the limits as bounds: reachable position targets to 1e-6 m, from
// mid-range and, where Levenberg-Marquardt stops at a local minimum against the limits, from up to
// three random starts within them (the rig's one parameter block is simply reset).
int SolvedByCeresProblem(const IkRig& rig, int tip, int problems, uint32_t seed) {
  std::mt19937 rng(seed);
  int solved = 0;
  for (int i = 0; i < problems; ++i) {
    const Pose goal = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));
    Vector3d p;
    Quaterniond q;
    testing::EffectorFrame(rig, goal, tip, &p, &q);
    const IkTarget target = IkTarget::Position(tip, p);
    std::vector<double> x = rig.MidRangeParams();
    ceres::Problem problem;
    problem.AddResidualBlock(MakeIkTargetCost(rig, target).value().release(), nullptr, x.data());
    SetIkBounds(rig, x.data(), &problem);
    ceres::Solver::Options options;
    options.linear_solver_type = ceres::DENSE_QR;
    options.max_num_iterations = 200;
    options.function_tolerance = options.gradient_tolerance = options.parameter_tolerance = 1e-16;
    IkReport report;
    for (int start = 0; start < 4; ++start) {
      if (start > 0) {  // in place: the problem holds x.data()
        const std::vector<double> random = testing::RandomParamsWithinLimits(rig, rng);
        std::copy(random.begin(), random.end(), x.begin());
      }
      ceres::Solver::Summary summary;
      ceres::Solve(options, &problem, &summary);
      const Pose pose = testing::PoseOf(rig, x);
      EXPECT_TRUE(PoseWithinLimits(rig, pose)) << "problem " << i;
      EvaluateTargets(rig, pose, std::span<const IkTarget>(&target, 1), &report);
      if (report.max_position_error < 1e-6 && PoseWithinLimits(rig, pose)) {
        ++solved;
        break;
      }
    }
  }
  return solved;
}

TEST(IkCostsConvergence, CeresProblemOfTheCostsReachesPositionTargets) {
  auto arm = testing::MakeHumanArm();
  auto branch = testing::BranchRig();
  EXPECT_GE(SolvedByCeresProblem(*arm->rig, arm->tip, 50, 7), 49);
  EXPECT_GE(SolvedByCeresProblem(*branch->rig, branch->rig->FindEffector("hand"), 50, 8), 49);
}

}  // namespace
}  // namespace rigsolve
