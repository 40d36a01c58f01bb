// IkSolverOptions::user_terms: rejected with the built-in backend; the callback runs when the problem is
// built (Create, SetOptions), not per solve; on the Ceres backend a user term
// (the elbow kept above a plane, a joint angle pulled to a value) changes the solution as asked while the
// targets are still met, and without the term the same solve breaks the constraint.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "ik/ik_chains.h"
#include "rigsolve/ik/ik_costs.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// r = weight * max(0, height - y): joint `joint`'s model-space origin at or above the plane y = height.
struct AbovePlane {
  const IkRig* rig;
  const Pose* base;
  int joint;
  double height, weight;

  template <typename T>
  bool operator()(T const* const* parameters, T* residual) const {
    PoseT<T> pose;
    for (const Transform<double>& t : base->local) pose.local.push_back(t.cast<T>());
    rig->ParamsToPose<T>(parameters[0], &pose);
    std::vector<Affine3<T>> model(pose.local.size());
    LocalToModel<T>(rig->skeleton(), pose.local, model);
    const T below = T(height) - model[joint].translation().y();
    residual[0] = below > T(0) ? T(weight) * below : T(0);
    return true;
  }
};

IkUserTerms ElbowAbove(int elbow, double height, int* calls) {
  return [=](const IkUserTermContext& c) {
    ++*calls;
    auto* cost = new ceres::DynamicAutoDiffCostFunction<AbovePlane, kIkCostStride>(new AbovePlane{c.rig, c.base, elbow, height, 10.0});
    cost->AddParameterBlock(c.rig->num_params());
    cost->SetNumResiduals(1);
    c.problem->AddResidualBlock(cost, nullptr, c.params);
  };
}

// r = weight (x[index] - value).
struct PullParam {
  int index;
  double value, weight;
  template <typename T>
  bool operator()(T const* const* parameters, T* residual) const {
    residual[0] = T(weight) * (parameters[0][index] - T(value));
    return true;
  }
};

IkSolverOptions CeresOptions() {
  IkSolverOptions o;
  o.backend = IkBackend::kCeres;
  o.start = IkStart::kMidRange;
  o.max_restarts = 4;
  o.max_iterations = 400;
  o.function_tolerance = o.gradient_tolerance = o.parameter_tolerance = 1e-16;
  return o;
}

double ElbowHeight(const IkRig& rig, const Pose& pose, int elbow) {
  std::vector<Affine3<double>> model(rig.skeleton().num_joints());
  LocalToModel<double>(rig.skeleton(), pose.local, model);
  return model[elbow].translation().y();
}

TEST(IkUserTermsValidity, BuiltinBackendRejectsUserTerms) {
  IkSolverOptions o;
  o.user_terms = [](const IkUserTermContext&) {};
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("user_terms"), std::string::npos) << error;
  auto arm = testing::MakeHumanArm();
  const std::vector<IkTarget> targets = {IkTarget::Position(arm->tip, Vector3d(0.5, 1.2, 0.1))};
  EXPECT_EQ(IkSolver::Create(*arm->rig, targets, o).status().code(), StatusCode::kInvalidArgument);
  o.backend = IkBackend::kCeres;
  EXPECT_TRUE(IkSolver::Create(*arm->rig, targets, o).ok());
}

// The callback runs when the problem is built: at Create, and again when SetOptions brings user terms.
TEST(IkUserTermsResult, CallbackRunsWhenTheProblemIsBuilt) {
  auto arm = testing::MakeHumanArm();
  const std::vector<IkTarget> targets = {IkTarget::Position(arm->tip, Vector3d(0.5, 1.2, 0.1))};
  int calls = 0;
  IkSolverOptions o = CeresOptions();
  Result<IkSolver> solver = IkSolver::Create(*arm->rig, targets, o);
  ASSERT_TRUE(solver.ok());
  o.user_terms = [&](const IkUserTermContext& c) {
    ++calls;
    EXPECT_EQ(c.rig, arm->rig.get());
    EXPECT_EQ(c.base->num_joints(), arm->skeleton->num_joints());
  };
  ASSERT_TRUE(solver->SetOptions(o).ok());
  EXPECT_EQ(calls, 1);
  Pose pose = RestPose(*arm->skeleton);
  EXPECT_EQ(solver->Solve(targets, &pose).status, IkStatus::kConverged);
  EXPECT_EQ(calls, 1);
  ASSERT_TRUE(IkSolver::Create(*arm->rig, targets, o).ok());
  EXPECT_EQ(calls, 2);
}

// The hand below the shoulder: left alone the arm drops its elbow below the shoulder's height; with the
// term the elbow stays at or above it (to 1e-6 m) and the hand still reaches its targets, solve after
// solve on the one problem (the callback runs once).
TEST(IkUserTermsResult, ElbowKeptAbovePlane) {
  auto arm = testing::MakeHumanArm();
  const IkRig& rig = *arm->rig;
  const int elbow = rig.skeleton().FindJoint("elbow");
  const double height = 1.4;  // the shoulder's
  const std::vector<Vector3d> goals = {Vector3d(0.55, 1.2, 0.1), Vector3d(0.5, 1.15, 0.2), Vector3d(0.6, 1.25, -0.1)};
  int calls = 0;
  IkSolverOptions with = CeresOptions();
  with.user_terms = ElbowAbove(elbow, height, &calls);
  std::vector<IkTarget> targets = {IkTarget::Position(arm->tip, goals[0])};
  Result<IkSolver> plain = IkSolver::Create(rig, targets, CeresOptions());
  Result<IkSolver> constrained = IkSolver::Create(rig, targets, with);
  ASSERT_TRUE(plain.ok() && constrained.ok());
  for (const Vector3d& goal : goals) {
    targets[0].position = goal;
    Pose free_pose = RestPose(rig.skeleton()), pose = RestPose(rig.skeleton());
    const IkReport free_report = plain->Solve(targets, &free_pose);
    const IkReport report = constrained->Solve(targets, &pose);
    EXPECT_EQ(free_report.status, IkStatus::kConverged);
    EXPECT_LT(ElbowHeight(rig, free_pose, elbow), height - 0.01) << "the constraint would hold anyway";
    EXPECT_EQ(report.status, IkStatus::kConverged) << report.message;
    EXPECT_LT(report.max_position_error, 1e-6);
    EXPECT_GE(ElbowHeight(rig, pose, elbow), height - 1e-6);
    EXPECT_TRUE(PoseWithinLimits(rig, pose));
  }
  EXPECT_EQ(calls, 1);
}

// The elbow angle pulled to 0.6 rad: with the term it lands there (to 1e-6) and the hand still reaches
// targets chosen within reach at that angle; without it the solve ends elsewhere. Converging means
// running to Ceres' convergence: stopping at target tolerance would leave the pull unfinished.
TEST(IkUserTermsResult, JointAnglePulledToValue) {
  auto arm = testing::MakeHumanArm();
  const IkRig& rig = *arm->rig;
  const int angle = rig.param_offset(rig.skeleton().FindJoint("elbow"));
  IkSolverOptions with = CeresOptions();
  with.user_terms = [&](const IkUserTermContext& c) {
    auto* cost = new ceres::DynamicAutoDiffCostFunction<PullParam, kIkCostStride>(new PullParam{angle, 0.6, 10.0});
    cost->AddParameterBlock(c.rig->num_params());
    cost->SetNumResiduals(1);
    c.problem->AddResidualBlock(cost, nullptr, c.params);
  };
  std::mt19937 rng(11);
  int pulled = 0, elsewhere = 0;
  const int problems = 20;
  for (int i = 0; i < problems; ++i) {
    std::vector<double> goal = testing::RandomParamsWithinLimits(rig, rng);
    goal[angle] = 0.6;
    Vector3d p;
    Quaterniond q;
    testing::EffectorFrame(rig, testing::PoseOf(rig, goal), arm->tip, &p, &q);
    const std::vector<IkTarget> targets = {IkTarget::Position(arm->tip, p)};
    Pose free_pose = RestPose(rig.skeleton()), pose = RestPose(rig.skeleton());
    const IkReport free_report = SolveIk(rig, targets, CeresOptions(), &free_pose);
    const IkReport report = SolveIk(rig, targets, with, &pose);
    std::vector<double> x(rig.num_params()), x_free(rig.num_params());
    rig.PoseToParams(pose, x.data());
    rig.PoseToParams(free_pose, x_free.data());
    elsewhere += free_report.ok() && std::abs(x_free[angle] - 0.6) > 1e-3;
    pulled += report.ok() && report.max_position_error < 1e-6 && std::abs(x[angle] - 0.6) < 1e-6;
  }
  EXPECT_GE(pulled, problems - 1);
  EXPECT_GE(elsewhere, problems - 1);
}

}  // namespace
}  // namespace rigsolve
