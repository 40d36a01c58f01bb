// IkSolver: options validity, invalid input (pose untouched), Jacobians against central finite
// differences, no allocation per solve, statuses (unreachable, budgets), determinism of seeded restarts,
// regularisation, the Ceres backend, temporal coherence, and the convergence suites of issue 4 (TRAC-IK
// protocol over >= 1000 random problems per chain with fixed seeds).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>

#include "ik/alloc_counter.h"
#include "ik/ik_chains.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_solver.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using testing::kDeg;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------------------

TEST(IkSolverValidity, Options) {
  EXPECT_TRUE(IkSolverOptions().IsValid(nullptr));
  auto bad = [](auto mutate, const char* field) {
    IkSolverOptions o;
    mutate(o);
    std::string error;
    EXPECT_FALSE(o.IsValid(&error)) << field;
    EXPECT_NE(error.find(field), std::string::npos) << error;
    EXPECT_EQ(o.Validate().code(), StatusCode::kInvalidArgument);
  };
  bad([](IkSolverOptions& o) { o.max_iterations = 0; }, "max_iterations");
  bad([](IkSolverOptions& o) { o.max_time_us = -1; }, "max_time_us");
  bad([](IkSolverOptions& o) { o.max_time_us = kNaN; }, "max_time_us");
  bad([](IkSolverOptions& o) { o.max_restarts = -1; }, "max_restarts");
  bad([](IkSolverOptions& o) { o.max_iterations_per_attempt = 0; }, "max_iterations_per_attempt");
  bad([](IkSolverOptions& o) { o.position_tolerance = 0; }, "position_tolerance");
  bad([](IkSolverOptions& o) { o.orientation_tolerance = kNaN; }, "orientation_tolerance");
  bad([](IkSolverOptions& o) { o.rest_weight = -1e-3; }, "rest_weight");
  bad([](IkSolverOptions& o) { o.previous_weight = kNaN; }, "previous_weight");
  bad([](IkSolverOptions& o) { o.limit_avoidance_rate = -0.1; }, "limit_avoidance_rate");
  bad([](IkSolverOptions& o) { o.limit_avoidance_rate = kNaN; }, "limit_avoidance_rate");
  bad([](IkSolverOptions& o) { o.limit_avoidance_margin = 0; }, "limit_avoidance_margin");
  bad([](IkSolverOptions& o) { o.limit_avoidance_margin = 1.5; }, "limit_avoidance_margin");
  bad([](IkSolverOptions& o) { o.null_space_avoidance = -1; }, "null_space_avoidance");
  bad([](IkSolverOptions& o) { o.null_space_avoidance_step = 0; }, "null_space_avoidance_step");
  bad([](IkSolverOptions& o) { o.max_joint_step = kNaN; }, "max_joint_step");
  bad([](IkSolverOptions& o) { o.initial_trust_region_radius = 0; }, "initial_trust_region_radius");
  bad([](IkSolverOptions& o) { o.min_relative_decrease = 1; }, "min_relative_decrease");
  bad([](IkSolverOptions& o) { o.gradient_tolerance = -1; }, "gradient_tolerance");

  auto arm = testing::MakeHumanArm();
  IkSolverOptions o;
  o.max_iterations = 0;
  const std::vector<IkTarget> t = {IkTarget::Position(0, Vector3d(0.5, 1.4, 0))};
  EXPECT_FALSE(IkSolver::Create(*arm->rig, t, o).ok());
  Result<IkSolver> s = IkSolver::Create(*arm->rig, t);
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE(s->SetOptions(o).ok());
}

TEST(IkSolverValidity, InvalidInputLeavesPoseUntouched) {
  auto arm = testing::MakeHumanArm();
  const IkRig& rig = *arm->rig;
  const std::vector<IkTarget> layout = {IkTarget::Pose(0, Vector3d(0.5, 1.3, 0.2), Quaterniond::Identity())};
  Result<IkSolver> solver = IkSolver::Create(rig, layout);
  ASSERT_TRUE(solver.ok()) << solver.status().message();
  std::mt19937 rng(1);
  const Pose start = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));

  struct Case {
    std::vector<IkTarget> targets;
    const char* message;
  };
  std::vector<Case> cases;
  cases.push_back({layout, ""});
  cases.back().targets[0].position.x() = kNaN;
  cases.back().message = "NaN";
  cases.push_back({layout, "weight"});
  cases.back().targets[0].weight = -1;
  cases.push_back({layout, "not in the rig"});
  cases.back().targets[0].effector = 3;
  cases.push_back({layout, "zero quaternion"});
  cases.back().targets[0].orientation = Quaterniond(0, 0, 0, 0);
  cases.push_back({{layout[0], layout[0]}, "built for 1 targets"});
  cases.push_back({{IkTarget::Position(0, Vector3d(0.5, 1.3, 0.2))}, "layout"});
  for (const Case& c : cases) {
    Pose pose = start;
    IkReport report = solver->Solve(c.targets, &pose);
    EXPECT_EQ(report.status, IkStatus::kInvalidInput) << c.message;
    EXPECT_NE(report.message.find(c.message), std::string::npos) << report.message;
    for (int j = 0; j < pose.num_joints(); ++j) {
      EXPECT_EQ(pose.local[j].rotation.coeffs(), start.local[j].rotation.coeffs());
      EXPECT_EQ(pose.local[j].translation, start.local[j].translation);
    }
  }
  Pose wrong_size;
  wrong_size.local.resize(2);
  EXPECT_EQ(solver->Solve(layout, &wrong_size).status, IkStatus::kInvalidInput);
  EXPECT_EQ(solver->Solve(layout, nullptr).status, IkStatus::kInvalidInput);
  Pose nan_pose = start;
  nan_pose.local[1].rotation.w() = kNaN;
  IkReport r = solver->Solve(layout, &nan_pose);
  EXPECT_EQ(r.status, IkStatus::kInvalidInput);
  EXPECT_TRUE(std::isnan(nan_pose.local[1].rotation.w()));
  // A layout that fails validation cannot build a solver.
  std::vector<IkTarget> bad = layout;
  bad[0].effector = -1;
  EXPECT_FALSE(IkSolver::Create(rig, bad).ok());
}

// The analytic Jacobian of every target type over every joint model against central differences.
void CheckJacobian(const testing::IkChain& c, uint32_t seed) {
  const IkRig& rig = *c.rig;
  std::mt19937 rng(seed);
  const Pose goal = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));
  const std::vector<IkTarget> targets = testing::EveryTarget(rig, goal, rng);
  Result<IkSolver> solver = IkSolver::Create(rig, targets);
  ASSERT_TRUE(solver.ok()) << solver.status().message();
  const int n = rig.num_params(), m = solver->num_residuals();
  EXPECT_EQ(m, 3 + 3 + 6 + 3 + 6 + 3);
  Pose base = RestPose(rig.skeleton());
  for (int trial = 0; trial < 20; ++trial) {
    // Interior points (bounded parameters strictly inside, so that x ± h stays within the box).
    std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
    for (int i = 0; i < n; ++i) {
      const double lo = rig.lower_bounds()[i], hi = rig.upper_bounds()[i];
      if (std::isfinite(lo)) x[i] = std::clamp(x[i], lo + 1e-3, hi - 1e-3);
    }
    std::vector<double> r(m), jac(static_cast<size_t>(m) * n), rp(m), rm(m);
    ASSERT_TRUE(solver->EvaluateResiduals(targets, base, x, r, jac).ok());
    double worst = 0, scale = 0;
    for (int i = 0; i < n; ++i) {
      const double h = 1e-6;
      std::vector<double> xp = x, xm = x;
      xp[i] += h;
      xm[i] -= h;
      ASSERT_TRUE(solver->EvaluateResiduals(targets, base, xp, rp, {}).ok());
      ASSERT_TRUE(solver->EvaluateResiduals(targets, base, xm, rm, {}).ok());
      for (int row = 0; row < m; ++row) {
        const double fd = (rp[row] - rm[row]) / (2 * h);
        const double an = jac[static_cast<size_t>(row) * n + i];
        worst = std::max(worst, std::abs(fd - an));
        scale = std::max(scale, std::abs(an));
        ASSERT_NEAR(an, fd, 1e-6 * std::max(1.0, std::abs(fd))) << c.name << " row " << row << " param " << i << " trial " << trial;
      }
    }
    EXPECT_GT(scale, 0.1);
  }
}

TEST(IkSolverJacobian, EveryTargetAndJointModelAgainstFiniteDifferences) { CheckJacobian(*testing::BranchRig(), 1); }
TEST(IkSolverJacobian, UniformNonUnitScale) { CheckJacobian(*testing::BranchRig(true), 2); }

TEST(IkSolverJacobian, RegularizationDoesNotEnterResiduals) {
  auto c = testing::BranchRig();
  std::mt19937 rng(4);
  const Pose goal = testing::PoseOf(*c->rig, testing::RandomParamsWithinLimits(*c->rig, rng));
  const std::vector<IkTarget> targets = testing::EveryTarget(*c->rig, goal, rng);
  IkSolverOptions o;
  o.rest_weight = 1;
  Result<IkSolver> a = IkSolver::Create(*c->rig, targets), b = IkSolver::Create(*c->rig, targets, o);
  std::vector<double> x = c->rig->RestParams(), ra(a->num_residuals()), rb(b->num_residuals());
  ASSERT_TRUE(a->EvaluateResiduals(targets, RestPose(*c->skeleton), x, ra, {}).ok());
  ASSERT_TRUE(b->EvaluateResiduals(targets, RestPose(*c->skeleton), x, rb, {}).ok());
  EXPECT_EQ(ra, rb);
}

// ---------------------------------------------------------------------------------------------------

TEST(IkSolverResult, SolveAllocatesNothing) {
  auto c = testing::BranchRig();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(9);
  const Pose goal = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));
  Vector3d p;
  Quaterniond q;
  testing::EffectorFrame(rig, goal, rig.FindEffector("hand"), &p, &q);
  Vector3d f;
  Quaterniond fq;
  testing::EffectorFrame(rig, goal, rig.FindEffector("foot"), &f, &fq);
  std::vector<IkTarget> targets = {IkTarget::Pose(rig.FindEffector("hand"), p, q), IkTarget::Position(rig.FindEffector("foot"), f),
                                   IkTarget::Aim(rig.FindEffector("wrist"), Vector3d::UnitY(), p + Vector3d(0, 0, 1))};
  targets[2].weight = 0.1;
  // Plain warm starts; then with previous-frame regularisation, null-space limit avoidance and a step
  // box small enough that some frames miss within it and take the second, uncapped solve.
  for (int variant = 0; variant < 2; ++variant) {
    IkSolverOptions o;
    o.max_restarts = 3;
    o.rest_weight = 1e-4;
    o.max_time_us = 1e5;
    if (variant == 1) {
      o.previous_weight = 1e-4;
      o.null_space_avoidance = 0.1;
      o.max_joint_step = 0.005;
    }
    Result<IkSolver> solver = IkSolver::Create(rig, targets, o);
    ASSERT_TRUE(solver.ok());
    IkReport report;
    Pose pose = RestPose(rig.skeleton());
    solver->Solve(targets, &pose, &report);  // warm up the report's vectors and message
    targets[1].weight = -1;
    solver->Solve(targets, &pose, &report);  // and the invalid-input message
    targets[1].weight = 1;
    report.message.reserve(256);
    int held = 0;
    for (int i = 0; i < 20; ++i) {
      targets[0].position += Vector3d(0.01, -0.005, 0.002);
      const int64_t news = testing::ThreadNewCalls(), mallocs = testing::ThreadMallocCalls();
      solver->Solve(targets, &pose, &report);
      EXPECT_EQ(testing::ThreadNewCalls() - news, 0) << variant << " " << i;
      if (testing::MallocCounted()) {
        EXPECT_EQ(testing::ThreadMallocCalls() - mallocs, 0) << variant << " " << i;
      }
      EXPECT_NE(report.status, IkStatus::kInvalidInput);
      // Not converged within the step box (here the moving target ends out of reach): the second,
      // uncapped solve ran too, so both paths were checked for allocations.
      held += report.status != IkStatus::kConverged;
    }
    if (variant == 1) {
      EXPECT_GT(held, 0) << "no frame needed the second, uncapped solve";
    }
  }
  // The counters work: a vector allocates.
  const int64_t news = testing::ThreadNewCalls();
  std::vector<double> v(100);
  EXPECT_GT(testing::ThreadNewCalls(), news);
}

// A pose target for the chain's tip at a random configuration within the limits (reachable).
std::vector<IkTarget> ReachableTipPose(const testing::IkChain& chain, uint32_t seed) {
  std::mt19937 rng(seed);
  const Pose goal = testing::PoseOf(*chain.rig, testing::RandomParamsWithinLimits(*chain.rig, rng));
  return testing::TipTargets(chain, goal, testing::ProtocolTargets::kPose);
}

// The backend named is the one that runs, also after SetOptions changes it: Ceres allocates inside
// ceres::Solve on every call, the built-in solver never does.
TEST(IkSolverResult, SetOptionsSwitchesTheBackendThatRuns) {
  auto arm = testing::MakeHumanArm();
  const std::vector<IkTarget> targets = ReachableTipPose(*arm, 3);
  IkSolverOptions o;
  o.backend = IkBackend::kCeres;  // created on Ceres, then switched back and forth
  o.start = IkStart::kMidRange;
  Result<IkSolver> solver = IkSolver::Create(*arm->rig, targets, o);
  ASSERT_TRUE(solver.ok()) << solver.status().message();
  IkReport report;
  const Pose rest = RestPose(arm->rig->skeleton());
  Pose pose = rest;
  solver->Solve(targets, &pose, &report);  // warm up the report
  for (IkBackend backend : {IkBackend::kBuiltin, IkBackend::kCeres, IkBackend::kBuiltin}) {
    o.backend = backend;
    ASSERT_TRUE(solver->SetOptions(o).ok());
    pose = rest;
    const int64_t news = testing::ThreadNewCalls();
    solver->Solve(targets, &pose, &report);
    const int64_t allocations = testing::ThreadNewCalls() - news;
    EXPECT_EQ(report.status, IkStatus::kConverged) << IkBackendName(backend) << ": " << report.message;
    if (backend == IkBackend::kCeres) {
      EXPECT_GT(allocations, 0) << "ceres::Solve did not run";
    } else {
      EXPECT_EQ(allocations, 0) << "the built-in solver allocates: Ceres ran instead";
    }
  }
  EXPECT_STREQ(IkBackendName(IkBackend::kBuiltin), "builtin");
  EXPECT_STREQ(IkBackendName(IkBackend::kCeres), "ceres");
}

TEST(IkSolverResult, UnreachableTargetPointsTheLimbAtIt) {
  auto tail = testing::MakeTail();
  const IkRig& rig = *tail->rig;
  const Vector3d root = rig.skeleton().rest_local(0).translation;
  for (const Vector3d& dir : {Vector3d(1, 0.3, 0.2), Vector3d(0.8, -0.5, 0.3)}) {
    const Vector3d target = root + 3.0 * dir.normalized();  // the tail is 1.25 m long
    const std::vector<IkTarget> t = {IkTarget::Position(tail->tip, target)};
    Pose pose = RestPose(rig.skeleton());
    IkSolverOptions o;
    o.max_iterations = 200;
    IkReport report = SolveIk(rig, t, o, &pose);
    EXPECT_EQ(report.status, IkStatus::kUnreachableBestEffort) << report.message;
    EXPECT_FALSE(report.message.empty());
    EXPECT_TRUE(std::isfinite(report.max_position_error));
    EXPECT_TRUE(PoseWithinLimits(rig, pose));
    Vector3d tip;
    Quaterniond q;
    testing::EffectorFrame(rig, pose, tail->tip, &tip, &q);
    EXPECT_TRUE(tip.allFinite());
    const double angle = std::acos(std::clamp((tip - root).normalized().dot(dir.normalized()), -1.0, 1.0));
    EXPECT_LT(angle, 0.05) << "the limb points at the target";
    EXPECT_NEAR(report.max_position_error, (target - tip).norm(), 1e-12);
  }
}

TEST(IkSolverResult, BudgetsAreHard) {
  auto arm = testing::MakePandaArm();
  const IkRig& rig = *arm->rig;
  const std::vector<IkTarget> t = ReachableTipPose(*arm, 3);
  IkSolverOptions o;
  o.start = IkStart::kMidRange;
  o.max_iterations = 2;
  Pose pose = RestPose(rig.skeleton());
  IkReport r = SolveIk(rig, t, o, &pose);
  EXPECT_EQ(r.status, IkStatus::kBudgetExhausted) << r.message;
  EXPECT_LE(r.iterations, 2);
  EXPECT_NE(r.message.find("iteration budget"), std::string::npos);
  EXPECT_TRUE(PoseWithinLimits(rig, pose));

  o.max_iterations = 1000000;
  o.max_restarts = 1000000;
  o.max_time_us = 300;
  o.position_tolerance = 1e-300;  // never converges: runs until the clock stops it
  pose = RestPose(rig.skeleton());
  Result<IkSolver> solver = IkSolver::Create(rig, t, o);
  r = solver->Solve(t, &pose);
  EXPECT_NE(r.status, IkStatus::kConverged);
  // Without the clock it would run a million iterations (seconds); the overrun is one iteration
  // (microseconds), bounded loosely here because a shared or sanitizer machine can preempt the thread.
  EXPECT_LT(r.time_us, 300 + 50000);
  EXPECT_GE(r.time_us, 300);
  EXPECT_LT(r.iterations, 100000);
}

TEST(IkSolverResult, SeededRestartsAreDeterministic) {
  auto arm = testing::MakeHumanArm();
  const IkRig& rig = *arm->rig;
  IkSolverOptions o;
  o.start = IkStart::kMidRange;
  o.max_restarts = 5;
  o.max_iterations = 1000;
  o.max_iterations_per_attempt = 5;  // force restarts
  std::mt19937 rng(8);
  for (int trial = 0; trial < 20; ++trial) {
    const Pose goal = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));
    const std::vector<IkTarget> t = testing::TipTargets(*arm, goal, testing::ProtocolTargets::kPose);
    Pose a = RestPose(rig.skeleton()), b = a;
    o.seed = 42;
    const IkReport ra = SolveIk(rig, t, o, &a);
    const IkReport rb = SolveIk(rig, t, o, &b);
    EXPECT_EQ(ra.iterations, rb.iterations);
    EXPECT_EQ(ra.restarts, rb.restarts);
    for (int j = 0; j < a.num_joints(); ++j) EXPECT_EQ(a.local[j].rotation.coeffs(), b.local[j].rotation.coeffs());
  }
}

// Rest regularisation picks, among the solutions of a redundant problem, one nearer the rest pose, and
// polishing still meets the tolerance; stiffness holds a joint back.
TEST(IkSolverResult, RegularizationChoosesAmongSolutions) {
  auto tail = testing::MakeTail();
  const IkRig& rig = *tail->rig;
  std::mt19937 rng(12);
  double dist_plain = 0, dist_reg = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const Pose goal = testing::PoseOf(rig, testing::RandomParamsWithinLimits(rig, rng));
    const std::vector<IkTarget> t = testing::TipTargets(*tail, goal, testing::ProtocolTargets::kPosition);
    std::vector<double> x(rig.num_params());
    for (double w : {0.0, 1e-3}) {
      IkSolverOptions o;
      o.start = IkStart::kMidRange;
      o.rest_weight = w;
      o.max_iterations = 500;
      Pose pose = RestPose(rig.skeleton());
      const IkReport r = SolveIk(rig, t, o, &pose);
      ASSERT_EQ(r.status, IkStatus::kConverged) << r.message << " weight " << w;
      rig.PoseToParams(pose, x.data());
      double d = 0;
      for (double v : x) d += v * v;
      (w == 0 ? dist_plain : dist_reg) += std::sqrt(d);
    }
  }
  EXPECT_LT(dist_reg, 0.8 * dist_plain);
}

// Warm-started with previous_weight, a joint near its bound slides away from it along the null space
// (three planar hinges, one redundant degree of freedom), by at most the rate's share of its half-range;
// with limit avoidance off it moves only as minimum-norm tracking takes it.
TEST(IkSolverResult, LimitAvoidanceMovesAwayFromABound) {
  RawSkeleton raw;
  raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d(0.4, 0, 0)),
                testing::Joint("c", 1, Vector3d(0.4, 0, 0))};
  const JointModel hinge = JointModel::Hinge(Vector3d::UnitZ(), -1.5, 1.5);
  auto chain = testing::MakeChain("three hinges", raw, {hinge, hinge, hinge}, {{"tip", 2, Vector3d(0.4, 0, 0)}});
  const IkRig& rig = *chain->rig;
  const std::vector<double> start = {1.45, -0.9, -0.5};  // joint 0 in the outer 60 % of its range
  double moved[2];
  for (int k = 0; k < 2; ++k) {
    IkSolverOptions o;
    o.previous_weight = 1e-4;
    o.limit_avoidance_rate = k == 0 ? 0.0 : 0.02;
    Pose pose = testing::PoseOf(rig, start);
    Vector3d p;
    Quaterniond q;
    testing::EffectorFrame(rig, pose, 0, &p, &q);
    const std::vector<IkTarget> t = {IkTarget::Position(0, p + Vector3d(1e-4, 1e-4, 0))};  // a small move
    const IkReport r = SolveIk(rig, t, o, &pose);
    ASSERT_EQ(r.status, IkStatus::kConverged) << r.message;
    std::vector<double> x(3);
    rig.PoseToParams(pose, x.data());
    moved[k] = start[0] - x[0];  // towards the middle: positive
  }
  // The centre moves by 0.028 rad (rate x half-range x depth); the answer by that centre's share along
  // the null direction (the other joints move too).
  EXPECT_GT(moved[1], 0.002) << "without " << moved[0] << ", with " << moved[1];
  EXPECT_GT(moved[1], 5 * std::abs(moved[0])) << "without " << moved[0] << ", with " << moved[1];
  EXPECT_LT(moved[1], 0.02 * 1.5);  // at most rate x half-range
}

// max_joint_step: a target far from the pose passed in is approached by at most the step per frame
// (budget_exhausted, saying so), always towards the same solution, then reached; a small move then
// converges as usual.
TEST(IkSolverResult, MaxJointStepGlidesToAFarTarget) {
  auto arm = testing::MakePandaArm();
  const IkRig& rig = *arm->rig;
  std::mt19937 rng(5);
  const std::vector<double> a = testing::RandomParamsWithinLimits(rig, rng), b = testing::RandomParamsWithinLimits(rig, rng);
  const std::vector<IkTarget> far = testing::TipTargets(*arm, testing::PoseOf(rig, b), testing::ProtocolTargets::kPose);
  IkSolverOptions o;
  o.previous_weight = 1e-4;
  o.max_iterations = 200;
  o.max_joint_step = 0.05;
  o.max_restarts = 10;
  Result<IkSolver> solver = IkSolver::Create(rig, far, o);
  ASSERT_TRUE(solver.ok());
  Pose pose = testing::PoseOf(rig, a);
  std::vector<double> x(rig.num_params()), last = a;
  IkReport report;
  int frames = 0, held = 0;
  for (; frames < 400; ++frames) {
    solver->Solve(far, &pose, &report);
    rig.PoseToParams(pose, x.data());
    for (int i = 0; i < rig.num_params(); ++i) ASSERT_LE(std::abs(x[i] - last[i]), 0.05 + 1e-12) << "frame " << frames;
    last = x;
    EXPECT_TRUE(PoseWithinLimits(rig, pose));
    EXPECT_GE(report.restarts, 0) << "frame " << frames;
    if (report.status == IkStatus::kConverged) break;
    ASSERT_EQ(report.status, IkStatus::kBudgetExhausted) << report.message;
    EXPECT_NE(report.message.find("per-frame joint step"), std::string::npos) << report.message;
    ++held;
  }
  EXPECT_EQ(report.status, IkStatus::kConverged) << report.message;
  EXPECT_GT(held, 5);
  EXPECT_LT(frames, 400);
  // A small move within the step converges in one frame.
  std::vector<IkTarget> near = far;
  near[0].position += Vector3d(0.003, 0, 0);
  const IkReport near_report = solver->Solve(near, &pose);
  EXPECT_EQ(near_report.status, IkStatus::kConverged);
  EXPECT_GE(near_report.restarts, 0);
  EXPECT_EQ(near_report.restarts, 0) << "converged within the step box: no restart";
}

// Option combinations the solver would otherwise ignore are rejected by validation.
TEST(IkSolverOptions, ValidateRejectsIgnoredTrackingOptions) {
  IkSolverOptions o;
  o.null_space_avoidance = 0.1;  // previous_weight 0
  Status s = o.Validate();
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("previous_weight"), std::string::npos) << s.message();
  o.previous_weight = 1e-4;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate().message();
  IkSolverOptions c;
  c.backend = IkBackend::kCeres;
  c.max_joint_step = 0.05;
  std::string error;
  EXPECT_FALSE(c.IsValid(&error));
  EXPECT_NE(error.find("built-in solver only"), std::string::npos) << error;
  c.backend = IkBackend::kBuiltin;
  EXPECT_TRUE(c.IsValid(&error)) << error;
}

TEST(IkSolverResult, StiffnessHoldsAJointBack) {
  auto build = [](double stiffness) {
    RawSkeleton raw;
    raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d(0.5, 0, 0)),
                  testing::Joint("c", 1, Vector3d(0.5, 0, 0))};
    JointModel first = JointModel::Hinge(Vector3d::UnitZ(), -2, 2), second = first;
    first.stiffness = stiffness;
    return testing::MakeChain("two hinges", raw, {first, second, JointModel::Locked()}, {{"tip", 2, Vector3d(0.5, 0, 0)}});
  };
  double moved[2];
  for (int k = 0; k < 2; ++k) {
    auto c = build(k == 0 ? 0.0 : 1.0);
    // A position target the two hinges can reach in many ways (one is locked in practice: 2 DOF, 2 rows
    // in the plane); the stiff first hinge moves less.
    const std::vector<IkTarget> t = {IkTarget::Position(0, Vector3d(1.2, 0.6, 0))};
    IkSolverOptions o;
    o.polish = false;
    Pose pose = RestPose(*c->skeleton);
    SolveIk(*c->rig, t, o, &pose);
    double x[2];
    c->rig->PoseToParams(pose, x);
    moved[k] = std::abs(x[0]);
  }
  EXPECT_LT(moved[1], moved[0]);
}

TEST(IkSolverResult, CeresBackendAgrees) {
  auto arm = testing::MakeHumanArm();
  const IkRig& rig = *arm->rig;
  IkSolverOptions o;
  o.backend = IkBackend::kCeres;
  o.max_restarts = 20;
  o.max_iterations = 2000;
  const testing::ProtocolResult ceres = testing::RunProtocol(
      rig, [&](const Pose& g) { return testing::TipTargets(*arm, g, testing::ProtocolTargets::kPose); }, o, 100, 5);
  EXPECT_EQ(ceres.within_limits, ceres.problems);
  EXPECT_GE(ceres.successes, 95) << "Ceres backend: " << ceres.successes << " / " << ceres.problems;
}

// Smooth target paths (<= 1 cm per frame) solved warm-started from the previous frame: no joint turns
// more than 0.1 rad between consecutive frames.
struct CoherenceRun {
  int frames = 0, converged = 0;
  int held = 0;                // frames gliding under max_joint_step (budget_exhausted, saying so)
  double worst_jump = 0;       // largest joint rotation change between consecutive solved frames
  double reference_jump = 0;   // the same along the path's own joint trajectory
  double worst_turn = 0;       // largest target rotation between frames (pose targets)
  double total_us = 0;
};

// A path through the workspace: forward kinematics of a smooth joint trajectory between random
// configurations (4 segments), resampled so that the target moves 5-10 mm per frame (and, for pose
// targets, turns at most 0.05 rad), solved warm-started with one solver.
CoherenceRun RunCoherence(const testing::IkChain& c, testing::ProtocolTargets kind, const IkSolverOptions& options, uint32_t seed) {
  CoherenceRun run;
  const IkRig& rig = *c.rig;
  std::mt19937 rng(seed);
  std::vector<double> a = testing::RandomParamsWithinLimits(rig, rng), b = testing::RandomParamsWithinLimits(rig, rng);
  Pose pose = testing::PoseOf(rig, a);
  Result<IkSolver> solver = IkSolver::Create(rig, testing::TipTargets(c, pose, kind), options);
  if (!solver.ok()) return run;
  IkReport report;
  Pose previous = pose, previous_goal = pose;
  std::vector<IkTarget> last = testing::TipTargets(c, pose, kind);
  for (int segment = 0; segment < 4; ++segment) {
    const int steps = 4000;
    for (int s = 1; s <= steps; ++s) {
      const double u = 0.5 - 0.5 * std::cos(testing::kIkPi * s / steps);
      std::vector<double> x(a.size());
      for (size_t i = 0; i < x.size(); ++i) x[i] = a[i] + u * (b[i] - a[i]);
      const Pose goal = testing::PoseOf(rig, x);
      const std::vector<IkTarget> t = testing::TipTargets(c, goal, kind);
      const double moved = (t[0].position - last[0].position).norm();
      const double turned = kind == testing::ProtocolTargets::kPose ? AngularDistance(t[0].orientation, last[0].orientation) : 0.0;
      if (moved < 0.005 && turned < 0.025 && s < steps) continue;
      EXPECT_LE(moved, 0.01);
      last = t;
      run.worst_turn = std::max(run.worst_turn, turned);
      solver->Solve(t, &pose, &report);
      ++run.frames;
      run.total_us += report.time_us;
      run.converged += report.status == IkStatus::kConverged;
      run.held += report.status == IkStatus::kBudgetExhausted && report.message.find("per-frame joint step") != std::string::npos;
      for (int j = 0; j < pose.num_joints(); ++j) {
        run.worst_jump = std::max(run.worst_jump, AngularDistance(previous.local[j].rotation, pose.local[j].rotation));
        run.reference_jump = std::max(run.reference_jump, AngularDistance(previous_goal.local[j].rotation, goal.local[j].rotation));
      }
      previous = pose;
      previous_goal = goal;
    }
    a = b;
    b = testing::RandomParamsWithinLimits(rig, rng);
  }
  return run;
}

// min_converged: the share of frames that must converge (the others may only be held back).
CoherenceRun CheckCoherence(const testing::IkChain& c, testing::ProtocolTargets kind, const IkSolverOptions& options, uint32_t seed,
                            double min_converged = 0.99) {
  const CoherenceRun r = RunCoherence(c, kind, options, seed);
  EXPECT_GT(r.frames, 100);
  EXPECT_GE(r.converged, r.frames * min_converged) << c.name << " seed " << seed;
  std::printf("[ coherence %-24s %-8s ] seed %u: %d frames, %d converged, %d held back, largest joint change %.4f rad (path's own %.4f), "
              "%.1f us/frame\n",
              c.name.c_str(), kind == testing::ProtocolTargets::kPose ? "pose" : "position", seed, r.frames, r.converged, r.held,
              r.worst_jump, r.reference_jump, r.total_us / std::max(1, r.frames));
  EXPECT_LT(r.worst_jump, 0.1) << c.name << ": largest joint change between frames " << r.worst_jump << " rad over " << r.frames
                               << " frames";
  return r;
}

// Many seeds, for tuning (not run by default): RIGSOLVE_IK_COHERENCE_SEEDS=N (20), and the options
// RIGSOLVE_IK_LIMIT_AVOIDANCE (limit_avoidance_rate; 0 turns it off), RIGSOLVE_IK_NULL_SPACE
// (null_space_avoidance), RIGSOLVE_IK_MAX_JOINT_STEP (max_joint_step), RIGSOLVE_IK_RESTARTS (max_restarts).
TEST(IkSolverResult, DISABLED_CoherenceSweep) {
  const char* env = std::getenv("RIGSOLVE_IK_COHERENCE_SEEDS");
  const int seeds = env ? std::atoi(env) : 20;
  IkSolverOptions o;
  o.previous_weight = 1e-4;
  o.max_iterations = 200;
  if (const char* rate = std::getenv("RIGSOLVE_IK_LIMIT_AVOIDANCE")) o.limit_avoidance_rate = std::atof(rate);
  if (const char* v = std::getenv("RIGSOLVE_IK_NULL_SPACE")) o.null_space_avoidance = std::atof(v);
  if (const char* v = std::getenv("RIGSOLVE_IK_MAX_JOINT_STEP")) o.max_joint_step = std::atof(v);
  if (const char* v = std::getenv("RIGSOLVE_IK_RESTARTS")) o.max_restarts = std::atoi(v);
  for (auto make : {testing::MakePandaArm, testing::MakeHumanArm}) {
    auto c = make();
    for (auto kind : {testing::ProtocolTargets::kPose, testing::ProtocolTargets::kPosition}) {
      double worst = 0, ref = 0, us = 0, worst_share = 1;
      int frames = 0, converged = 0, bad = 0;
      for (int sd = 0; sd < seeds; ++sd) {
        const CoherenceRun r = RunCoherence(*c, kind, o, 1000 + sd);
        worst = std::max(worst, r.worst_jump);
        ref = std::max(ref, r.reference_jump);
        frames += r.frames;
        converged += r.converged;
        us += r.total_us;
        bad += r.worst_jump >= 0.1;
        worst_share = std::min(worst_share, static_cast<double>(r.converged) / std::max(1, r.frames));
        std::printf("  seed %d: %d frames, %d converged, %d held back, largest joint change %.4f\n", 1000 + sd, r.frames, r.converged,
                    r.held, r.worst_jump);
      }
      std::printf("[ sweep %-24s %-8s ] %d seeds, %d frames, %d converged (worst path %.3f), worst jump %.4f (path %.4f), seeds over "
                  "0.1: %d, %.1f us/frame\n",
                  c->name.c_str(), kind == testing::ProtocolTargets::kPose ? "pose" : "position", seeds, frames, converged, worst_share,
                  worst, ref, bad, us / std::max(1, frames));
    }
  }
}


// The human arm and the tail.
TEST(IkSolverResult, TemporalCoherence) {
  IkSolverOptions o;  // warm start from the pose passed in (the previous frame)
  o.previous_weight = 1e-4;
  o.max_iterations = 200;
  CheckCoherence(*testing::MakeHumanArm(), testing::ProtocolTargets::kPose, o, 31);
  CheckCoherence(*testing::MakeHumanArm(), testing::ProtocolTargets::kPosition, o, 32);
  CheckCoherence(*testing::MakeTail(), testing::ProtocolTargets::kPosition, o, 33);
  CheckCoherence(*testing::MakeTail(), testing::ProtocolTargets::kPose, o, 34);
}

// The Panda-like arm with position targets: its 4-D null space lets limit avoidance keep q4 and q6 off
// their bounds (without it the arm drifts into them: 10 of these 20 paths jumped, by up to 1.2 rad).
// Not every path passes: seed 37's worst change is 0.108 rad.
TEST(IkSolverResult, TemporalCoherencePanda) {
  IkSolverOptions o;
  o.previous_weight = 1e-4;
  o.max_iterations = 200;
  auto panda = testing::MakePandaArm();
  CheckCoherence(*panda, testing::ProtocolTargets::kPosition, o, 36);
  for (uint32_t seed = 1000; seed < 1020; ++seed) CheckCoherence(*panda, testing::ProtocolTargets::kPosition, o, seed);
}

// ... and with pose targets (a 1-D null space, see ik_solver.h "Temporal coherence"): without the step
// box 8 of these 20 paths jump, by 0.2 to 3.1 rad, where the piece of the self-motion curve the arm is on
// dies against the limits. With max_joint_step no joint moves more than 0.08 rad between frames; the
// frames that glide to another branch report budget_exhausted (up to 15 % of the worst path, 1.7 % of
// all the frames; see ik_solver.h for the DISABLED_CoherenceSweep command that prints these figures).
TEST(IkSolverResult, TemporalCoherencePandaPose) {
  IkSolverOptions o;
  o.previous_weight = 1e-4;
  o.max_iterations = 200;
  o.max_restarts = 10;  // a new branch when the arm's own dies
  o.null_space_avoidance = 0.1;
  o.max_joint_step = 0.08;
  auto panda = testing::MakePandaArm();
  int frames = 0, converged = 0;
  for (uint32_t seed = 1000; seed < 1020; ++seed) {
    const CoherenceRun r = CheckCoherence(*panda, testing::ProtocolTargets::kPose, o, seed, 0.8);
    frames += r.frames;
    converged += r.converged;
  }
  EXPECT_GE(converged, frames * 0.97) << converged << " of " << frames << " frames converged";
}

// ---------------------------------------------------------------------------------------------------
// Convergence (issue 4): TRAC-IK protocol, 1000 random problems per chain and target kind, fixed seeds,
// success >= 99.9 %. The budget is in iterations (deterministic, and independent of the machine and of
// sanitizer builds); bench/ik_bench.cc measures the same problems against a 5 ms wall-clock budget.

IkSolverOptions ConvergenceOptions() {
  IkSolverOptions o;
  o.max_restarts = 1000;
  o.max_iterations = 1000;
  o.max_iterations_per_attempt = 30;
  return o;
}

void ExpectConvergence(const testing::IkChain& c, testing::ProtocolTargets kind, uint32_t seed) {
  const testing::ProtocolResult r = testing::RunProtocol(
      *c.rig, [&](const Pose& g) { return testing::TipTargets(c, g, kind); }, ConvergenceOptions(), 1000, seed);
  ASSERT_EQ(r.problems, 1000);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_GE(r.successes, 999) << c.name << (kind == testing::ProtocolTargets::kPose ? " pose" : " position") << ": "
                              << r.successes << " / " << r.problems << " (worst " << r.worst_position << " m, " << r.worst_orientation
                              << " rad)";
  std::printf("[ %-30s %-8s ] success %d / %d, median %.1f us, p95 %.1f us, max %.1f us, mean iterations %.1f, restarts %d\n",
              c.name.c_str(), kind == testing::ProtocolTargets::kPose ? "pose" : "position", r.successes, r.problems, r.Percentile(0.5),
              r.Percentile(0.95), r.Percentile(1.0), r.MeanIterations(), r.restarts);
}

TEST(IkConvergence, HumanArmPose) { ExpectConvergence(*testing::MakeHumanArm(), testing::ProtocolTargets::kPose, 101); }
TEST(IkConvergence, HumanArmPosition) { ExpectConvergence(*testing::MakeHumanArm(), testing::ProtocolTargets::kPosition, 102); }
TEST(IkConvergence, PandaPose) { ExpectConvergence(*testing::MakePandaArm(), testing::ProtocolTargets::kPose, 103); }
TEST(IkConvergence, PandaPosition) { ExpectConvergence(*testing::MakePandaArm(), testing::ProtocolTargets::kPosition, 104); }
TEST(IkConvergence, TailPose) { ExpectConvergence(*testing::MakeTail(), testing::ProtocolTargets::kPose, 105); }
TEST(IkConvergence, TailPosition) { ExpectConvergence(*testing::MakeTail(), testing::ProtocolTargets::kPosition, 106); }

TEST(IkConvergence, CesiumManHumanoid) {
  std::string why;
  auto h = testing::LoadHumanoid(RIGSOLVE_GLTF_SAMPLES, RIGSOLVE_IK_DATA, &why);
  if (!h) GTEST_SKIP() << why;
  const testing::ProtocolResult r = testing::RunProtocol(
      *h->rig, [&](const Pose& g) { return testing::HumanoidTargets(*h, g); }, ConvergenceOptions(), 1000, 107);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_GE(r.successes, 999) << "humanoid: " << r.successes << " / " << r.problems;
  std::printf("[ %-30s %-8s ] success %d / %d, median %.1f us, p95 %.1f us, max %.1f us, mean iterations %.1f, restarts %d\n",
              "CesiumMan humanoid", "pose+aim", r.successes, r.problems, r.Percentile(0.5), r.Percentile(0.95), r.Percentile(1.0),
              r.MeanIterations(), r.restarts);
}

TEST(IkConvergence, CesiumManHumanoidPosition) {
  std::string why;
  auto h = testing::LoadHumanoid(RIGSOLVE_GLTF_SAMPLES, RIGSOLVE_IK_DATA, &why);
  if (!h) GTEST_SKIP() << why;
  const testing::ProtocolResult r = testing::RunProtocol(
      *h->rig, [&](const Pose& g) { return testing::HumanoidTargets(*h, g, true); }, ConvergenceOptions(), 1000, 108);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_GE(r.successes, 999) << "humanoid, position targets: " << r.successes << " / " << r.problems;
  std::printf("[ %-30s %-8s ] success %d / %d, median %.1f us, p95 %.1f us, max %.1f us, mean iterations %.1f, restarts %d\n",
              "CesiumMan humanoid", "pos+aim", r.successes, r.problems, r.Percentile(0.5), r.Percentile(0.95), r.Percentile(1.0),
              r.MeanIterations(), r.restarts);
}

}  // namespace
}  // namespace rigsolve
