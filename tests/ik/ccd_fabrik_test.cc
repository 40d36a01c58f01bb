// CCD and FABRIK: convergence over random reachable problems (TRAC-IK's protocol: random joint values
// within limits, forward kinematics gives the target, start from mid-range), limits always honoured,
// invalid input rejected with the pose untouched.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "common/test_rigs.h"
#include "ik/alloc_counter.h"
#include "ik/ik_chains.h"
#include "rigsolve/ik/ccd.h"
#include "rigsolve/ik/fabrik.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve {
namespace {

using Eigen::Vector3d;
using testing::kPi;

// A skeleton and an IK rig over it (the rig points at the skeleton, so both live here).
struct Chain {
  Skeleton skeleton;
  IkRig rig;
  int effector = 0;
};

RawJoint Joint(const std::string& name, int parent, const Vector3d& offset) {
  RawJoint j;
  j.name = name;
  j.parent = parent;
  j.rest_local.translation = offset;
  return j;
}

// 7-DOF anthropomorphic arm hanging down -y: swing-twist shoulder (3), elbow hinge (1), Euler wrist (3),
// effector at the palm.
std::unique_ptr<Chain> MakeArm() {
  auto c = std::make_unique<Chain>();
  RawSkeleton raw;
  raw.joints.push_back(Joint("shoulder", kNoParent, Vector3d(0.2, 1.4, 0)));
  raw.joints.push_back(Joint("elbow", 0, Vector3d(0, -0.30, 0)));
  raw.joints.push_back(Joint("wrist", 1, Vector3d(0, -0.27, 0)));
  raw.joints.push_back(Joint("hand", 2, Vector3d(0, -0.08, 0)));
  c->skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(c->skeleton);
  desc.joints[0] = JointModel::SwingTwist(-Vector3d::UnitY(), -1.2, 1.2, 1.7, 1.3);
  desc.joints[1] = JointModel::Hinge(-Vector3d::UnitX(), 0.0, 2.5);
  desc.joints[2] = JointModel::Euler("YXZ", Vector3d(-1.4, -1.2, -0.35), Vector3d(1.4, 1.0, 0.5));
  desc.effectors.push_back({"palm", 3, Vector3d(0, -0.1, 0.02)});
  c->rig = *IkRig::Build(c->skeleton, desc);
  return c;
}

// 24 hinges alternating yaw (y) and pitch (x), 4 cm apart along -z, each within ±0.35 rad; tip effector.
std::unique_ptr<Chain> MakeTail() {
  auto c = std::make_unique<Chain>();
  RawSkeleton raw;
  for (int i = 0; i <= 24; ++i) {
    raw.joints.push_back(Joint(testing::JointName(i), i - 1, i == 0 ? Vector3d(0, 1.0, -0.1) : Vector3d(0, 0, -0.04)));
  }
  c->skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(c->skeleton);
  for (int i = 0; i < 24; ++i) {
    desc.joints[i] = JointModel::Hinge(i % 2 == 0 ? Vector3d::UnitY() : Vector3d::UnitX(), -0.35, 0.35);
  }
  desc.effectors.push_back({"tip", 24, Vector3d::Zero()});
  c->rig = *IkRig::Build(c->skeleton, desc);
  return c;
}

// Uniformly random parameters within the rig's limits (swing-twist swings uniform over the cone's disk,
// kept off its rim).
std::vector<double> RandomParams(const IkRig& rig, std::mt19937& rng) {
  std::vector<double> x = rig.MidRangeParams();
  std::uniform_real_distribution<double> u01(0, 1);
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    const JointModel& m = rig.joint(j);
    const int o = rig.param_offset(j);
    if (o < 0) continue;
    switch (m.type) {
      case JointType::kHinge: x[o] = m.min_angle + (m.max_angle - m.min_angle) * u01(rng); break;
      case JointType::kEuler:
        for (int a = 0; a < 3; ++a) x[o + a] = m.euler_min[a] + (m.euler_max[a] - m.euler_min[a]) * u01(rng);
        break;
      case JointType::kSwingTwist: {
        x[o] = m.min_angle + (m.max_angle - m.min_angle) * u01(rng);
        const double r = 0.98 * std::sqrt(u01(rng)), a = 2 * kPi * u01(rng);
        const double k = r > 0 ? std::atanh(r) / r : 1;
        x[o + 1] = r * std::cos(a) * k;
        x[o + 2] = r * std::sin(a) * k;
        break;
      }
      case JointType::kBall: {
        const Vector3d v = testing::RandomVector(rng, -1, 1);
        x[o] = v.x(); x[o + 1] = v.y(); x[o + 2] = v.z();
        break;
      }
      case JointType::kLocked: break;
    }
  }
  return x;
}

Pose PoseFromParams(const IkRig& rig, const std::vector<double>& x) {
  Pose pose = RestPose(rig.skeleton());
  rig.ParamsToPose<double>(x.data(), &pose);
  return pose;
}

Vector3d EffectorPoint(const IkRig& rig, const Pose& pose, int effector) {
  std::vector<Affine3<double>> model(rig.skeleton().num_joints());
  LocalToModel<double>(rig.skeleton(), pose.local, model);
  const Effector& e = rig.effector(effector);
  return model[e.joint] * e.offset;
}

bool PoseFinite(const Pose& pose) {
  for (const auto& t : pose.local) {
    if (!t.rotation.coeffs().allFinite() || !t.translation.allFinite()) return false;
  }
  return true;
}

bool SamePose(const Pose& a, const Pose& b) {
  for (int j = 0; j < a.num_joints(); ++j) {
    if (a.local[j].rotation.coeffs() != b.local[j].rotation.coeffs() || a.local[j].translation != b.local[j].translation) return false;
  }
  return true;
}

struct Rates {
  int problems = 0, successes = 0, within_limits = 0, finite = 0;
  int stalled = 0, budget = 0;
  int near_misses = 0;  // failures with an error below 1e-3 m
  double mean_iterations = 0, worst_error = 0;
  double Success() const { return static_cast<double>(successes) / problems; }
};

// TRAC-IK protocol, position targets: success = converged, error < 1e-5 m, within limits.
template <typename Solve>
Rates RunProtocol(const Chain& c, int problems, unsigned seed, Solve&& solve) {
  std::mt19937 rng(seed);
  Rates r;
  const std::vector<double> mid = c.rig.MidRangeParams();
  for (int p = 0; p < problems; ++p) {
    const Pose goal = PoseFromParams(c.rig, RandomParams(c.rig, rng));
    const IkTarget target = IkTarget::Position(c.effector, EffectorPoint(c.rig, goal, c.effector));
    Pose pose = PoseFromParams(c.rig, mid);
    const IkReport report = solve(std::span<const IkTarget>(&target, 1), &pose);
    const bool limits = PoseWithinLimits(c.rig, pose);
    const double error = (EffectorPoint(c.rig, pose, c.effector) - target.position).norm();
    ++r.problems;
    r.within_limits += limits;
    r.finite += PoseFinite(pose);
    r.successes += report.status == IkStatus::kConverged && error < 1e-5 && limits;
    r.mean_iterations += report.iterations;
    r.stalled += report.status == IkStatus::kUnreachableBestEffort;
    r.budget += report.status == IkStatus::kBudgetExhausted;
    r.near_misses += report.status != IkStatus::kConverged && error < 1e-3;
    if (report.status == IkStatus::kConverged) r.worst_error = std::max(r.worst_error, error);
    EXPECT_NEAR(report.max_position_error, error, 1e-12);
  }
  r.mean_iterations /= problems;
  return r;
}

void Print(const char* what, const Rates& r) {
  std::printf("[ rates    ] %s: %d/%d converged (%.1f %%), %d within limits, mean %.1f iterations; failures: %d stalled, "
              "%d budget, %d within 1 mm\n",
              what, r.successes, r.problems, 100 * r.Success(), r.within_limits, r.mean_iterations, r.stalled, r.budget,
              r.near_misses);
}

constexpr int kProblems = 500;

CcdOptions TestCcdOptions() {
  CcdOptions o;
  o.max_iterations = 500;
  return o;
}

FabrikOptions TestFabrikOptions() {
  FabrikOptions o;
  o.max_iterations = 500;
  return o;
}

TEST(CcdConvergence, ArmPositionTargets) {
  const auto arm = MakeArm();
  CcdSolver solver(arm->rig, TestCcdOptions());
  IkReport report;
  const Rates r = RunProtocol(*arm, kProblems, 7, [&](std::span<const IkTarget> t, Pose* pose) {
    solver.Solve(t, pose, &report);
    return report;
  });
  Print("CCD, 7-DOF arm, position", r);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_EQ(r.finite, r.problems);
  EXPECT_GE(r.Success(), 0.91);  // measured 93.2 % (466/500)
}

TEST(CcdConvergence, TailPositionTargets) {
  const auto tail = MakeTail();
  CcdSolver solver(tail->rig, TestCcdOptions());
  IkReport report;
  const Rates r = RunProtocol(*tail, kProblems, 11, [&](std::span<const IkTarget> t, Pose* pose) {
    solver.Solve(t, pose, &report);
    return report;
  });
  Print("CCD, 24-joint tail, position", r);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_EQ(r.finite, r.problems);
  EXPECT_GE(r.Success(), 0.93);  // measured 95.4 % (477/500); the rest are slow, within 1 mm
}

TEST(FabrikConvergence, ArmPositionTargets) {
  const auto arm = MakeArm();
  FabrikSolver solver(arm->rig, TestFabrikOptions());
  IkReport report;
  const Rates r = RunProtocol(*arm, kProblems, 7, [&](std::span<const IkTarget> t, Pose* pose) {
    solver.Solve(t, pose, &report);
    return report;
  });
  Print("FABRIK, 7-DOF arm, position", r);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_EQ(r.finite, r.problems);
  EXPECT_GE(r.Success(), 0.93);  // measured 95.4 % (477/500)
}

TEST(FabrikConvergence, TailPositionTargets) {
  const auto tail = MakeTail();
  FabrikSolver solver(tail->rig, TestFabrikOptions());
  IkReport report;
  const Rates r = RunProtocol(*tail, kProblems, 11, [&](std::span<const IkTarget> t, Pose* pose) {
    solver.Solve(t, pose, &report);
    return report;
  });
  Print("FABRIK, 24-joint tail, position", r);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_EQ(r.finite, r.problems);
  EXPECT_GE(r.Success(), 0.99);  // measured 100 % (500/500)
}

// Pose targets (position and orientation of the palm): CCD only.
TEST(CcdConvergence, ArmPoseTargets) {
  const auto arm = MakeArm();
  CcdSolver solver(arm->rig);
  IkReport report;
  std::mt19937 rng(23);
  int successes = 0, within_limits = 0, stalled = 0;
  const std::vector<double> mid = arm->rig.MidRangeParams();
  std::vector<Affine3<double>> model(arm->skeleton.num_joints());
  for (int p = 0; p < kProblems; ++p) {
    const Pose goal = PoseFromParams(arm->rig, RandomParams(arm->rig, rng));
    LocalToModel<double>(arm->skeleton, goal.local, model);
    const Effector& e = arm->rig.effector(0);
    const IkTarget target =
        IkTarget::Pose(0, model[e.joint] * e.offset, Eigen::Quaterniond(model[e.joint].linear()).normalized());
    Pose pose = PoseFromParams(arm->rig, mid);
    CcdOptions options = TestCcdOptions();
    options.max_iterations = 1000;
    ASSERT_TRUE(solver.SetOptions(options).ok());
    solver.Solve(std::span<const IkTarget>(&target, 1), &pose, &report);
    const bool limits = PoseWithinLimits(arm->rig, pose);
    within_limits += limits;
    stalled += report.status == IkStatus::kUnreachableBestEffort;
    successes += report.status == IkStatus::kConverged && report.max_position_error < 1e-5 &&
                 report.max_orientation_error < 1e-4 && limits;
  }
  std::printf("[ rates    ] CCD, 7-DOF arm, pose: %d/%d converged (%.1f %%), %d stalled\n", successes, kProblems,
              100.0 * successes / kProblems, stalled);
  EXPECT_EQ(within_limits, kProblems);
  EXPECT_GE(successes, 0.76 * kProblems);  // measured 78.8 % (394/500): CCD is weak on 6-D targets
}

// A Y-shaped tree: a 3-joint trunk, then two 4-joint ball-jointed branches, a position target on each tip.
std::unique_ptr<Chain> MakeFork() {
  auto c = std::make_unique<Chain>();
  RawSkeleton raw;
  raw.joints.push_back(Joint("root", kNoParent, Vector3d::Zero()));
  raw.joints.push_back(Joint("trunk1", 0, Vector3d(0, 0.2, 0)));
  raw.joints.push_back(Joint("trunk2", 1, Vector3d(0, 0.2, 0)));
  for (int side = 0; side < 2; ++side) {
    const double sx = side == 0 ? 1 : -1;
    int parent = 2;
    for (int i = 0; i < 4; ++i) {
      std::string name = side == 0 ? "l" : "r";  // appended: g++ 12 warns falsely on "literal" + to_string
      name += std::to_string(i);
      raw.joints.push_back(Joint(name, parent, Vector3d(sx * 0.15, 0.05, 0)));
      parent = static_cast<int>(raw.joints.size()) - 1;
    }
  }
  c->skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(c->skeleton);
  for (int j = 0; j < c->skeleton.num_joints(); ++j) {
    desc.joints[j] = JointModel::SwingTwist(Vector3d::UnitY(), -0.5, 0.5, 0.8, 0.8);
  }
  desc.effectors.push_back({"l_tip", c->skeleton.FindJoint("l3"), Vector3d(0.1, 0, 0)});
  desc.effectors.push_back({"r_tip", c->skeleton.FindJoint("r3"), Vector3d(-0.1, 0, 0)});
  c->rig = *IkRig::Build(c->skeleton, desc);
  return c;
}

template <typename Solver>
Rates RunForkProtocol(const Chain& c, Solver& solver, unsigned seed) {
  std::mt19937 rng(seed);
  Rates r;
  IkReport report;
  const std::vector<double> mid = c.rig.MidRangeParams();
  for (int p = 0; p < kProblems; ++p) {
    const Pose goal = PoseFromParams(c.rig, RandomParams(c.rig, rng));
    const IkTarget targets[2] = {IkTarget::Position(0, EffectorPoint(c.rig, goal, 0)),
                                 IkTarget::Position(1, EffectorPoint(c.rig, goal, 1))};
    Pose pose = PoseFromParams(c.rig, mid);
    solver.Solve(targets, &pose, &report);
    const bool limits = PoseWithinLimits(c.rig, pose);
    ++r.problems;
    r.within_limits += limits;
    r.finite += PoseFinite(pose);
    r.successes += report.status == IkStatus::kConverged && report.max_position_error < 1e-5 && limits;
    r.stalled += report.status == IkStatus::kUnreachableBestEffort;
    r.budget += report.status == IkStatus::kBudgetExhausted;
    r.mean_iterations += report.iterations;
  }
  r.mean_iterations /= r.problems;
  return r;
}

TEST(CcdConvergence, TwoEffectorsOnATree) {
  const auto fork = MakeFork();
  CcdSolver solver(fork->rig, TestCcdOptions());
  const Rates r = RunForkProtocol(*fork, solver, 31);
  Print("CCD, fork, two position targets", r);
  EXPECT_EQ(r.within_limits, r.problems);
  EXPECT_GE(r.Success(), 0.96);  // measured 98.4 % (492/500)
}

// FABRIK, two targets: each branch is its own chain (the shared trunk stays), so targets are drawn with
// the trunk at its mid-range pose.
TEST(FabrikConvergence, TwoChainsOnATree) {
  const auto fork = MakeFork();
  FabrikSolver solver(fork->rig, TestFabrikOptions());
  std::mt19937 rng(37);
  IkReport report;
  const std::vector<double> mid = fork->rig.MidRangeParams();
  int successes = 0, within_limits = 0;
  for (int p = 0; p < kProblems; ++p) {
    std::vector<double> x = RandomParams(fork->rig, rng);
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 3; ++i) x[fork->rig.param_offset(j) + i] = mid[fork->rig.param_offset(j) + i];
    }
    const Pose goal = PoseFromParams(fork->rig, x);
    const IkTarget targets[2] = {IkTarget::Position(0, EffectorPoint(fork->rig, goal, 0)),
                                 IkTarget::Position(1, EffectorPoint(fork->rig, goal, 1))};
    Pose pose = PoseFromParams(fork->rig, mid);
    solver.Solve(targets, &pose, &report);
    const bool limits = PoseWithinLimits(fork->rig, pose);
    within_limits += limits;
    successes += report.status == IkStatus::kConverged && limits;
    // The trunk never moves.
    for (int j = 0; j < 3; ++j) EXPECT_LT(AngularDistance(pose.local[j].rotation, PoseFromParams(fork->rig, mid).local[j].rotation), 1e-12);
  }
  std::printf("[ rates    ] FABRIK, fork, two chains: %d/%d converged (%.1f %%)\n", successes, kProblems,
              100.0 * successes / kProblems);
  EXPECT_EQ(within_limits, kProblems);
  EXPECT_GE(successes, 0.96 * kProblems);  // measured 98.0 % (490/500)
}

// Two free ball joints, 1 m bones along +y: the simplest limb, for unreachable and budget cases.
std::unique_ptr<Chain> MakeBallLimb() {
  auto c = std::make_unique<Chain>();
  RawSkeleton raw;
  raw.joints.push_back(Joint("a", kNoParent, Vector3d::Zero()));
  raw.joints.push_back(Joint("b", 0, Vector3d(0, 1, 0)));
  raw.joints.push_back(Joint("c", 1, Vector3d(0, 1, 0)));
  c->skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(c->skeleton);
  desc.joints[0] = JointModel::Ball();
  desc.joints[1] = JointModel::Ball();
  desc.effectors.push_back({"tip", 2, Vector3d::Zero()});
  c->rig = *IkRig::Build(c->skeleton, desc);
  return c;
}

template <typename Options, typename Solve>
void ExpectUnreachableStraight(Solve&& solve) {
  const auto limb = MakeBallLimb();
  Pose pose = RestPose(limb->skeleton);
  pose.local[1].rotation = AngleAxisToQuaternion(Vector3d(0.5, 0, 0.4));
  const Vector3d far(3, 2, -1);
  const IkTarget target = IkTarget::Position(0, far);
  const IkReport report = solve(limb->rig, std::span<const IkTarget>(&target, 1), Options(), &pose);
  EXPECT_EQ(report.status, IkStatus::kUnreachableBestEffort) << report.message;
  EXPECT_FALSE(report.message.empty());
  ASSERT_TRUE(PoseFinite(pose));
  const Vector3d tip = EffectorPoint(limb->rig, pose, 0);
  EXPECT_NEAR(tip.norm(), 2.0, 1e-6);                          // straight
  EXPECT_GT(tip.normalized().dot(far.normalized()), 1 - 1e-9);  // pointing at the target
  EXPECT_NEAR(report.max_position_error, far.norm() - 2, 1e-6);
}

TEST(CcdConvergence, UnreachableTargetGivesAStraightLimbPointingAtIt) {
  ExpectUnreachableStraight<CcdOptions>(SolveCcd);
}

TEST(FabrikConvergence, UnreachableTargetGivesAStraightLimbPointingAtIt) {
  ExpectUnreachableStraight<FabrikOptions>(SolveFabrik);
}

template <typename Options, typename Solve>
void ExpectBudgets(Solve&& solve) {
  const auto tail = MakeTail();
  std::mt19937 rng(5);
  const Pose goal = PoseFromParams(tail->rig, RandomParams(tail->rig, rng));
  const IkTarget target = IkTarget::Position(0, EffectorPoint(tail->rig, goal, 0));
  {
    Pose pose = PoseFromParams(tail->rig, tail->rig.MidRangeParams());
    Options o;
    o.max_iterations = 2;
    const IkReport r = solve(tail->rig, std::span<const IkTarget>(&target, 1), o, &pose);
    EXPECT_EQ(r.status, IkStatus::kBudgetExhausted);
    EXPECT_EQ(r.iterations, 2);
    EXPECT_TRUE(PoseWithinLimits(tail->rig, pose));
  }
  {
    // Out of reach, and never stalling: only the clock stops it.
    Pose pose = PoseFromParams(tail->rig, tail->rig.MidRangeParams());
    Options o;
    o.max_iterations = 1000000;
    o.stall_iterations = 1000000;
    o.min_relative_improvement = 0;
    o.max_time_us = 2000;
    const IkTarget far = IkTarget::Position(0, Vector3d(5, 5, 5));
    const IkReport r = solve(tail->rig, std::span<const IkTarget>(&far, 1), o, &pose);
    EXPECT_EQ(r.status, IkStatus::kBudgetExhausted);
    EXPECT_GE(r.time_us, 2000);
    EXPECT_LT(r.time_us, 200000);  // stops within a sweep or two of the budget (generous for slow CI)
  }
  {
    // Already there: converged with no iteration, pose unchanged.
    Pose pose = goal;
    const IkReport r = solve(tail->rig, std::span<const IkTarget>(&target, 1), Options(), &pose);
    EXPECT_EQ(r.status, IkStatus::kConverged);
    EXPECT_EQ(r.iterations, 0);
    EXPECT_TRUE(r.message.empty());
  }
}

TEST(CcdConvergence, IterationAndTimeBudgets) { ExpectBudgets<CcdOptions>(SolveCcd); }
TEST(FabrikConvergence, IterationAndTimeBudgets) { ExpectBudgets<FabrikOptions>(SolveFabrik); }

// Invalid input: kInvalidInput with a message, the pose bit-for-bit untouched.
template <typename Options, typename Solve>
void ExpectInvalid(Solve&& solve, std::span<const IkTarget> targets, const Options& options, const std::string& what) {
  const auto arm = MakeArm();
  std::mt19937 rng(3);
  Pose pose = PoseFromParams(arm->rig, RandomParams(arm->rig, rng));
  pose.local[0].rotation = AngleAxisToQuaternion(Vector3d(0, 3.0, 0));  // outside the twist range: would be projected
  const Pose before = pose;
  const IkReport r = solve(arm->rig, targets, options, &pose);
  EXPECT_EQ(r.status, IkStatus::kInvalidInput) << what;
  EXPECT_FALSE(r.message.empty()) << what;
  EXPECT_TRUE(SamePose(pose, before)) << what;
}

template <typename Options, typename Solve>
void InvalidInputCases(Solve&& solve, bool orientation_supported) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const IkTarget good = IkTarget::Position(0, Vector3d(0.3, 1.0, 0.2));
  IkTarget t = good;
  t.position.x() = nan;
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "NaN position");
  t = good;
  t.position.z() = inf;
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "Inf position");
  t = good;
  t.weight = -1;
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "negative weight");
  t = good;
  t.effector = 5;
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "effector not in the rig");
  const IkTarget two[2] = {good, IkTarget::Position(0, Vector3d(nan, 0, 0))};
  ExpectInvalid(solve, two, Options(), "second target NaN");
  t = IkTarget::Aim(0, Vector3d::UnitZ(), Vector3d(0, 1, 1));
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "aim target");
  t = IkTarget::Pole(0, Vector3d(0, 1, 1));
  ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "pole target");
  if (!orientation_supported) {
    t = IkTarget::Pose(0, Vector3d(0.3, 1.0, 0.2), Eigen::Quaterniond::Identity());
    ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "pose target");
    t = IkTarget::Orientation(0, Eigen::Quaterniond::Identity());
    ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "orientation target");
  } else {
    t = IkTarget::Orientation(0, Eigen::Quaterniond(nan, 0, 0, 0));
    ExpectInvalid(solve, std::span<const IkTarget>(&t, 1), Options(), "NaN orientation");
  }
  Options bad;
  bad.position_tolerance = 0;
  ExpectInvalid(solve, std::span<const IkTarget>(&good, 1), bad, "zero tolerance");
  bad = Options();
  bad.max_time_us = nan;
  ExpectInvalid(solve, std::span<const IkTarget>(&good, 1), bad, "NaN time budget");
  // A pose of the wrong size or holding NaN.
  const auto arm = MakeArm();
  Pose short_pose = RestPose(arm->skeleton);
  short_pose.local.pop_back();
  EXPECT_EQ(solve(arm->rig, std::span<const IkTarget>(&good, 1), Options(), &short_pose).status, IkStatus::kInvalidInput);
  Pose nan_pose = RestPose(arm->skeleton);
  nan_pose.local[1].translation.y() = nan;
  const Pose nan_before = nan_pose;
  EXPECT_EQ(solve(arm->rig, std::span<const IkTarget>(&good, 1), Options(), &nan_pose).status, IkStatus::kInvalidInput);
  EXPECT_TRUE(std::isnan(nan_pose.local[1].translation.y()));
  EXPECT_EQ(nan_pose.local[0].rotation.coeffs(), nan_before.local[0].rotation.coeffs());
}

TEST(CcdValidity, InvalidInputLeavesThePoseUntouched) { InvalidInputCases<CcdOptions>(SolveCcd, true); }
TEST(FabrikValidity, InvalidInputLeavesThePoseUntouched) {
  InvalidInputCases<FabrikOptions>(SolveFabrik, false);
  FabrikOptions o;
  o.chain_root = 99;
  const IkTarget good = IkTarget::Position(0, Vector3d(0.3, 1.0, 0.2));
  ExpectInvalid(SolveFabrik, std::span<const IkTarget>(&good, 1), o, "chain_root out of range");
}

TEST(FabrikValidity, ChainRootMustBeAboveTheEffector) {
  const auto fork = MakeFork();
  FabrikOptions o;
  o.chain_root = fork->skeleton.FindJoint("r0");  // not above l_tip
  const IkTarget t = IkTarget::Position(0, Vector3d(0.3, 0.5, 0));
  Pose pose = RestPose(fork->skeleton);
  const IkReport r = SolveFabrik(fork->rig, std::span<const IkTarget>(&t, 1), o, &pose);
  EXPECT_EQ(r.status, IkStatus::kInvalidInput);
  EXPECT_NE(r.message.find("chain_root"), std::string::npos) << r.message;
}

// Targets with weight 0 are ignored: they neither move the pose nor count towards convergence.
TEST(CcdConvergence, ZeroWeightTargetsAreIgnored) {
  const auto limb = MakeBallLimb();
  Pose pose = RestPose(limb->skeleton);
  const IkTarget targets[2] = {IkTarget::Position(0, Vector3d(1, 1, 0)), IkTarget::Position(0, Vector3d(9, 9, 9), 0.0)};
  const IkReport r = SolveCcd(limb->rig, targets, CcdOptions(), &pose);
  EXPECT_EQ(r.status, IkStatus::kConverged) << r.message;
  EXPECT_LT(r.position_errors[0], 1e-5);
  EXPECT_GT(r.position_errors[1], 1);  // reported, not counted
}

// The chains IkSolver's tests and the bench use (tests/ik/ik_chains.h), same protocol: the
// CCD and FABRIK figures the bench compares against.
struct SharedChainCase {
  std::unique_ptr<testing::IkChain> (*make)();
  double ccd_position, fabrik_position, ccd_pose;  // asserted success-rate floors (pose < 0: not run)
};

template <typename Solve>
testing::ProtocolResult RunShared(const testing::IkChain& c, testing::ProtocolTargets kind, unsigned seed, Solve&& solve) {
  testing::ProtocolResult result;
  std::mt19937 rng(seed);
  const std::vector<double> mid = c.rig->MidRangeParams();
  IkReport report;
  for (int p = 0; p < kProblems; ++p) {
    const Pose goal = testing::PoseOf(*c.rig, testing::RandomParamsWithinLimits(*c.rig, rng));
    const std::vector<IkTarget> targets = testing::TipTargets(c, goal, kind);
    Pose pose = testing::PoseOf(*c.rig, mid);
    solve(targets, &pose, &report);
    ++result.problems;
    result.within_limits += PoseWithinLimits(*c.rig, pose);
    result.successes += report.status == IkStatus::kConverged && testing::ProtocolSuccess(*c.rig, pose, report);
    result.iterations.push_back(report.iterations);
    result.time_us.push_back(report.time_us);
  }
  return result;
}

void PrintShared(const char* solver, const testing::IkChain& c, const char* kind, const testing::ProtocolResult& r) {
  std::printf("[ rates    ] %s, %s, %s: %d/%d converged (%.1f %%), %d within limits, mean %.1f iterations, median %.0f us\n",
              solver, c.name.c_str(), kind, r.successes, r.problems, 100 * r.SuccessRate(), r.within_limits,
              r.MeanIterations(), r.Percentile(0.5));
}

const SharedChainCase kSharedChains[] = {
    // measured: CCD 86.6 %, FABRIK 95.8 %, CCD pose 76.8 %
    {[] { return testing::MakeHumanArm(); }, 0.84, 0.93, 0.74},
    // measured: CCD 91.2 %, FABRIK 92.0 %, CCD pose 50.6 %
    {[] { return testing::MakePandaArm(); }, 0.89, 0.90, 0.48},
    // measured: CCD 98.4 %, FABRIK 100 %
    {[] { return testing::MakeTail(); }, 0.96, 0.99, -1},
};

TEST(CcdConvergence, SharedBenchChains) {
  for (const SharedChainCase& sc : kSharedChains) {
    const auto c = sc.make();
    ASSERT_NE(c, nullptr);
    CcdSolver solver(*c->rig);
    auto solve = [&](std::span<const IkTarget> t, Pose* pose, IkReport* report) {
      CcdOptions o = TestCcdOptions();
      if (t[0].type == IkTargetType::kPose) o.max_iterations = 1000;
      EXPECT_TRUE(solver.SetOptions(o).ok());
      solver.Solve(t, pose, report);
    };
    const testing::ProtocolResult position = RunShared(*c, testing::ProtocolTargets::kPosition, 17, solve);
    PrintShared("CCD", *c, "position", position);
    EXPECT_EQ(position.within_limits, position.problems) << c->name;
    EXPECT_GE(position.SuccessRate(), sc.ccd_position) << c->name;
    if (sc.ccd_pose < 0) continue;
    const testing::ProtocolResult pose = RunShared(*c, testing::ProtocolTargets::kPose, 17, solve);
    PrintShared("CCD", *c, "pose", pose);
    EXPECT_EQ(pose.within_limits, pose.problems) << c->name;
    EXPECT_GE(pose.SuccessRate(), sc.ccd_pose) << c->name;
  }
}

TEST(FabrikConvergence, SharedBenchChains) {
  for (const SharedChainCase& sc : kSharedChains) {
    const auto c = sc.make();
    ASSERT_NE(c, nullptr);
    FabrikSolver solver(*c->rig, TestFabrikOptions());
    const testing::ProtocolResult r =
        RunShared(*c, testing::ProtocolTargets::kPosition, 17, [&](std::span<const IkTarget> t, Pose* pose, IkReport* report) {
          solver.Solve(t, pose, report);
        });
    PrintShared("FABRIK", *c, "position", r);
    EXPECT_EQ(r.within_limits, r.problems) << c->name;
    EXPECT_GE(r.SuccessRate(), sc.fabrik_position) << c->name;
  }
}

// Once a solver and its report have been used, solving again allocates nothing.
template <typename Solver, typename Options>
void ExpectNoAllocation(Solver& solver, const Options& options, const std::vector<IkTarget>& targets, Pose start) {
  IkReport report;
  Pose pose = start;
  ASSERT_TRUE(solver.SetOptions(options).ok());
  solver.Solve(targets, &pose, &report);  // warm: sizes the report
  for (int i = 0; i < 3; ++i) {
    pose = start;
    const int64_t news = testing::ThreadNewCalls(), mallocs = testing::ThreadMallocCalls();
    solver.Solve(targets, &pose, &report);
    const int64_t new_calls = testing::ThreadNewCalls() - news, malloc_calls = testing::ThreadMallocCalls() - mallocs;
    EXPECT_EQ(new_calls, 0) << IkStatusName(report.status);
    if (testing::MallocCounted()) {
      EXPECT_EQ(malloc_calls, 0) << IkStatusName(report.status);
    }
  }
}

TEST(CcdConvergence, SolveAllocatesNothingOnceWarm) {
  const auto c = testing::MakeHumanArm();
  CcdSolver solver(*c->rig);
  std::mt19937 rng(1);
  const Pose goal = testing::PoseOf(*c->rig, testing::RandomParamsWithinLimits(*c->rig, rng));
  const Pose start = testing::PoseOf(*c->rig, c->rig->MidRangeParams());
  ExpectNoAllocation(solver, CcdOptions(), testing::TipTargets(*c, goal, testing::ProtocolTargets::kPose), start);
  CcdOptions few;
  few.max_iterations = 3;  // ends in budget_exhausted, with a message
  ExpectNoAllocation(solver, few, testing::TipTargets(*c, goal, testing::ProtocolTargets::kPosition), start);
}

TEST(FabrikConvergence, SolveAllocatesNothingOnceWarm) {
  const auto c = testing::MakeTail();
  FabrikSolver solver(*c->rig);
  std::mt19937 rng(2);
  const Pose goal = testing::PoseOf(*c->rig, testing::RandomParamsWithinLimits(*c->rig, rng));
  const Pose start = testing::PoseOf(*c->rig, c->rig->MidRangeParams());
  ExpectNoAllocation(solver, FabrikOptions(), testing::TipTargets(*c, goal, testing::ProtocolTargets::kPosition), start);
  FabrikOptions few;
  few.max_iterations = 3;
  ExpectNoAllocation(solver, few, testing::TipTargets(*c, goal, testing::ProtocolTargets::kPosition), start);
}

}  // namespace
}  // namespace rigsolve
