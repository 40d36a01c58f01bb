// Two-bone IK: reaches every reachable target, honours the pole, softens monotonically, stays finite
// and straight at unreachable targets, and rejects invalid jobs with a message.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "common/test_rigs.h"
#include "ik/alloc_counter.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/ik/two_bone.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using testing::kPi;

// A limb root -> start -> mid [-> between] -> end, with random rest transforms (the root carries a
// uniform scale), posed at random.
struct Limb {
  Skeleton skeleton;
  Pose pose;
  int start = 1, mid = 2, end = 3;
  Vector3d mid_axis;  // mid local space
};

Vector3d RandomDirection(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Vector3d(n(rng), n(rng), n(rng)).normalized();
}

// perpendicular_axis: the hinge axis is normal to the limb's plane (keeps the current bending side);
// otherwise a random axis at least 0.2 rad away from either bone.
Limb RandomLimb(std::mt19937& rng, bool perpendicular_axis, bool with_between) {
  std::uniform_real_distribution<double> length(0.1, 1.0), scale(0.5, 2.0);
  RawSkeleton raw;
  auto add = [&](const std::string& name, int parent, const Vector3d& offset) {
    RawJoint j;
    j.name = name;
    j.parent = parent;
    j.rest_local.translation = offset;
    j.rest_local.rotation = testing::RandomRotation(rng);
    raw.joints.push_back(j);
    return static_cast<int>(raw.joints.size()) - 1;
  };
  const int root = add("root", kNoParent, testing::RandomVector(rng, -2, 2));
  raw.joints[root].rest_local.scale = Vector3d::Constant(scale(rng));
  Limb l;
  l.start = add("start", root, testing::RandomVector(rng, -0.5, 0.5));
  l.mid = add("mid", l.start, length(rng) * RandomDirection(rng));
  int parent = l.mid;
  if (with_between) parent = add("between", l.mid, 0.5 * length(rng) * RandomDirection(rng));
  l.end = add("end", parent, length(rng) * RandomDirection(rng));
  l.skeleton = *Skeleton::Build(raw);
  l.start = l.skeleton.FindJoint("start");
  l.mid = l.skeleton.FindJoint("mid");
  l.end = l.skeleton.FindJoint("end");
  l.pose = RestPose(l.skeleton);
  for (auto& t : l.pose.local) t.rotation = testing::RandomRotation(rng);
  std::vector<Affine3<double>> model(l.skeleton.num_joints());
  LocalToModel<double>(l.skeleton, l.pose.local, model);
  const Vector3d s = model[l.start].translation(), m = model[l.mid].translation(), e = model[l.end].translation();
  const Eigen::Matrix3d mid_rot = model[l.mid].linear().colwise().normalized();
  if (perpendicular_axis) {
    l.mid_axis = mid_rot.transpose() * (s - m).cross(e - m).normalized();
  } else {
    for (;;) {
      const Vector3d a = RandomDirection(rng);
      const Vector3d am = mid_rot * a;
      if (am.cross((m - s).normalized()).norm() > std::sin(0.2) && am.cross((e - m).normalized()).norm() > std::sin(0.2)) {
        l.mid_axis = a;
        break;
      }
    }
  }
  return l;
}

std::vector<Affine3<double>> Model(const Limb& l, const Pose& pose) {
  std::vector<Affine3<double>> model(l.skeleton.num_joints());
  LocalToModel<double>(l.skeleton, pose.local, model);
  return model;
}

Vector3d Pos(const std::vector<Affine3<double>>& model, int j) { return model[j].translation(); }

// A target the limb can reach: the end joint after a random start rotation and a random hinge turn.
Vector3d ReachableTarget(const Limb& l, std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(-kPi, kPi);
  Pose p = l.pose;
  p.local[l.start].rotation = p.local[l.start].rotation * testing::RandomRotation(rng);
  p.local[l.mid].rotation = p.local[l.mid].rotation * AngleAxisToQuaternion<double>(l.mid_axis * angle(rng));
  return Pos(Model(l, p), l.end);
}

// A pole direction well away from the start→target line.
Vector3d RandomPole(std::mt19937& rng, const Vector3d& line) {
  for (;;) {
    const Vector3d p = RandomDirection(rng);
    if (p.cross(line.normalized()).norm() > 0.05) return p;
  }
}

TwoBoneIkJob JobFor(const Limb& l, const Vector3d& target, const Vector3d& pole) {
  TwoBoneIkJob job;
  job.target = target;
  job.pole_vector = pole;
  job.mid_axis = l.mid_axis;
  return job;
}

bool Finite(const Pose& p) {
  for (const auto& t : p.local) {
    if (!t.rotation.coeffs().allFinite() || !t.translation.allFinite()) return false;
  }
  return true;
}

TEST(TwoBoneResult, ReachesEveryReachableTargetAndHonoursThePole) {
  std::mt19937 rng(2024);
  const int kCases = 2000;
  int reached = 0, on_target = 0, in_plane = 0, pole_side = 0, bent = 0;
  double worst = 0;
  for (int c = 0; c < kCases; ++c) {
    const Limb l = RandomLimb(rng, /*perpendicular_axis=*/c % 2 == 0, /*with_between=*/c % 3 == 0);
    const Vector3d s0 = Pos(Model(l, l.pose), l.start);
    const Vector3d target = ReachableTarget(l, rng);
    const Vector3d pole = RandomPole(rng, target - s0);
    Pose pose = l.pose;
    TwoBoneIkResult r;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, JobFor(l, target, pole), &pose, &r).ok());
    const auto model = Model(l, pose);
    const Vector3d s = Pos(model, l.start), m = Pos(model, l.mid), e = Pos(model, l.end);
    const double error = (e - target).norm();
    worst = std::max(worst, error);
    reached += r.reached;
    on_target += error < 1e-6;
    EXPECT_LT((s - s0).norm(), 1e-12);  // the start joint does not move
    // The middle joint in the plane through s spanned by s→target and the pole, on the pole's side.
    const Vector3d axis = (target - s).normalized();
    const Vector3d n = axis.cross(pole).normalized();
    in_plane += std::abs((m - s).dot(n)) < 1e-9;
    const Vector3d m_across = (m - s) - axis * axis.dot(m - s);
    if (m_across.norm() > 1e-6) {
      ++bent;
      pole_side += m_across.dot(pole - axis * axis.dot(pole)) > 0;
    }
  }
  std::printf("[ rates    ] two-bone: %d/%d within 1e-6 m (worst %.2g m), %d reached, %d in the pole plane, %d/%d on the "
              "pole's side\n",
              on_target, kCases, worst, reached, in_plane, pole_side, bent);
  EXPECT_EQ(on_target, kCases);
  EXPECT_EQ(reached, kCases);
  EXPECT_EQ(in_plane, kCases);
  EXPECT_EQ(pole_side, bent);
}

// Bending side: with mid_axis from the current bend, a target nearer than the current end keeps the
// middle joint bending the same way (positive rotation about mid_axis opens the limb).
TEST(TwoBoneResult, PositiveMidRotationOpensTheLimb) {
  std::mt19937 rng(77);
  for (int c = 0; c < 200; ++c) {
    const Limb l = RandomLimb(rng, true, false);
    const auto model0 = Model(l, l.pose);
    const Vector3d s0 = Pos(model0, l.start), m0 = Pos(model0, l.mid), e0 = Pos(model0, l.end);
    const double l1 = (m0 - s0).norm(), l2 = (e0 - m0).norm();
    // A target at the same direction, at a distance a bit shorter or longer (still reachable).
    const double d0 = (e0 - s0).norm();
    const double d = std::clamp(d0 * (c % 2 ? 0.9 : 1.05), std::abs(l1 - l2) * 1.01, (l1 + l2) * 0.99);
    const Vector3d target = s0 + d * (e0 - s0).normalized();
    // The pole: towards the current middle joint, so the solution stays in the same plane.
    const Vector3d pole = (m0 - s0) - (e0 - s0).normalized() * (e0 - s0).normalized().dot(m0 - s0);
    if (pole.norm() < 1e-3) continue;
    Pose pose = l.pose;
    TwoBoneIkResult r;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, JobFor(l, target, pole), &pose, &r).ok());
    // Same limb plane and side: the new bend normal equals the old one.
    const auto model = Model(l, pose);
    const Vector3d s = Pos(model, l.start), m = Pos(model, l.mid), e = Pos(model, l.end);
    const Vector3d n0 = (s0 - m0).cross(e0 - m0).normalized(), n = (s - m).cross(e - m).normalized();
    EXPECT_GT(n.dot(n0), 1 - 1e-9) << c;
    EXPECT_LT((e - target).norm(), 1e-9);
    // The correction is a rotation about mid_axis whose sign matches opening (longer) or closing.
    const Vector3d aa = QuaternionToAngleAxis(r.mid_correction);
    if (aa.norm() > 1e-9) {
      EXPECT_EQ(aa.dot(l.mid_axis) > 0, d > d0) << c;
    }
  }
}

TEST(TwoBoneResult, UnreachableTargetsGiveAStraightLimbPointingAtThemNeverNaN) {
  std::mt19937 rng(99);
  for (int c = 0; c < 500; ++c) {
    const Limb l = RandomLimb(rng, true, c % 2 == 0);
    const auto model0 = Model(l, l.pose);
    const Vector3d s0 = Pos(model0, l.start), m0 = Pos(model0, l.mid), e0 = Pos(model0, l.end);
    const double l1 = (m0 - s0).norm(), l2 = (e0 - m0).norm();
    const Vector3d dir = RandomDirection(rng);
    const bool far = c % 2 == 0;
    // Beyond full reach, or inside the minimum reach |l1 − l2| (skip near-equal bones there).
    if (!far && std::abs(l1 - l2) < 0.05) continue;
    const double d = far ? (l1 + l2) * (1.001 + 3 * std::uniform_real_distribution<double>(0, 1)(rng))
                         : std::abs(l1 - l2) * std::uniform_real_distribution<double>(0.05, 0.95)(rng);
    const Vector3d target = s0 + d * dir;
    Pose pose = l.pose;
    TwoBoneIkResult r;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, JobFor(l, target, RandomPole(rng, dir)), &pose, &r).ok());
    ASSERT_TRUE(Finite(pose));
    EXPECT_FALSE(r.reached);
    const auto model = Model(l, pose);
    const Vector3d s = Pos(model, l.start), e = Pos(model, l.end);
    EXPECT_NEAR((e - s).norm(), far ? l1 + l2 : std::abs(l1 - l2), 1e-9 * (l1 + l2));  // straight / folded
    EXPECT_GT((e - s).normalized().dot(dir), 1 - 1e-12);                               // pointing at the target
  }
}

// Soften: the reached distance grows monotonically with the target's distance, shrinks monotonically
// as soften grows, is exact below (1 − soften) · reach, never exceeds the reach, and never jumps.
TEST(TwoBoneResult, SoftenIsMonotonic) {
  RawSkeleton raw;
  for (int i = 0; i < 3; ++i) {
    RawJoint j;
    j.name = testing::JointName(i);
    j.parent = i - 1;
    j.rest_local.translation = i == 0 ? Vector3d::Zero() : Vector3d(0, i == 1 ? 0.5 : 0.4, 0);
    raw.joints.push_back(j);
  }
  const Skeleton skeleton = *Skeleton::Build(raw);
  Pose bent = RestPose(skeleton);
  bent.local[1].rotation = AngleAxisToQuaternion(Vector3d(0, 0, -0.6));  // knee bent; +z opens it
  const Vector3d dir = Vector3d(0.3, 1, 0.2).normalized();
  const double reach = 0.9;
  auto reached_distance = [&](double distance, double soften, bool* reached) {
    Pose pose = bent;
    TwoBoneIkJob job;
    job.target = distance * dir;
    job.pole_vector = Vector3d::UnitX();
    job.mid_axis = Vector3d::UnitZ();
    job.soften = soften;
    TwoBoneIkResult r;
    EXPECT_TRUE(ApplyTwoBoneIk(skeleton, 0, 1, 2, job, &pose, &r).ok());
    std::vector<Affine3<double>> model(3);
    LocalToModel<double>(skeleton, pose.local, model);
    const Vector3d e = model[2].translation();
    EXPECT_GT(e.normalized().dot(dir), 1 - 1e-12);  // always pointing at the target
    *reached = r.reached;
    return e.norm();
  };
  const double softens[] = {0.0, 0.05, 0.2, 0.5, 1.0};
  const double step = 0.002;
  std::vector<double> previous_by_soften;
  for (double d = 0.2; d < 2.0; d += step) {
    double previous_soften_value = std::numeric_limits<double>::infinity();
    for (double soften : softens) {
      bool reached = false;
      const double got = reached_distance(d, soften, &reached);
      EXPECT_LE(got, reach + 1e-12);
      EXPECT_LE(got, previous_soften_value + 1e-12) << "d " << d << " soften " << soften;  // more soften, less reach
      previous_soften_value = got;
      if (d <= (1 - soften) * reach) {
        EXPECT_NEAR(got, d, 1e-9);
        EXPECT_TRUE(reached);
      } else if (d > (1 - soften) * reach + 1e-6) {  // clear of the boundary, where rounding decides
        EXPECT_LT(got, d);
        EXPECT_FALSE(reached) << "d " << d << " soften " << soften;
      }
    }
  }
  for (double soften : softens) {
    double previous = 0;
    for (double d = 0.2; d < 2.0; d += step) {
      bool reached = false;
      const double got = reached_distance(d, soften, &reached);
      EXPECT_GE(got, previous - 1e-12) << "d " << d << " soften " << soften;  // monotonic in distance
      if (d > 0.2 + step / 2) {
        EXPECT_LE(got - previous, step + 1e-9);  // no jump (slope <= 1)
      }
      previous = got;
    }
    if (soften > 0) {
      EXPECT_LT(previous, reach);  // approaches the reach only asymptotically
    }
  }
}

TEST(TwoBoneResult, WeightZeroLeavesThePoseUnchangedAndWeightBlends) {
  std::mt19937 rng(5);
  for (int c = 0; c < 100; ++c) {
    const Limb l = RandomLimb(rng, c % 2 == 0, false);
    const Vector3d target = ReachableTarget(l, rng);
    const Vector3d pole = RandomPole(rng, target - Pos(Model(l, l.pose), l.start));
    TwoBoneIkJob job = JobFor(l, target, pole);
    job.weight = 0;
    Pose pose = l.pose;
    TwoBoneIkResult r;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &r).ok());
    EXPECT_FALSE(r.reached);
    EXPECT_EQ(r.start_correction.coeffs(), Quaterniond::Identity().coeffs());
    EXPECT_EQ(r.mid_correction.coeffs(), Quaterniond::Identity().coeffs());
    for (int j = 0; j < l.skeleton.num_joints(); ++j) {
      EXPECT_EQ(pose.local[j].rotation.coeffs(), l.pose.local[j].rotation.coeffs());
    }
    // Weight 0.4: each correction is the full one slerped 40 % of the way from the identity.
    job.weight = 1;
    TwoBoneIkResult full, part;
    pose = l.pose;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &full).ok());
    job.weight = 0.4;
    pose = l.pose;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &part).ok());
    EXPECT_FALSE(part.reached);
    EXPECT_LT(AngularDistance(part.start_correction, Slerp(Quaterniond::Identity(), full.start_correction, 0.4)), 1e-12);
    EXPECT_LT(AngularDistance(part.mid_correction, Slerp(Quaterniond::Identity(), full.mid_correction, 0.4)), 1e-12);
  }
}

TEST(TwoBoneResult, TwistSwivelsTheLimbAboutTheStartToTargetLine) {
  std::mt19937 rng(8);
  for (int c = 0; c < 100; ++c) {
    const Limb l = RandomLimb(rng, c % 2 == 0, false);
    const Vector3d s = Pos(Model(l, l.pose), l.start);
    const Vector3d target = ReachableTarget(l, rng);
    TwoBoneIkJob job = JobFor(l, target, RandomPole(rng, target - s));
    Pose a = l.pose, b = l.pose;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &a).ok());
    job.twist_angle = 0.7;
    ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &b).ok());
    const Vector3d ma = Pos(Model(l, a), l.mid), mb = Pos(Model(l, b), l.mid);
    const Vector3d expected = s + AngleAxisToQuaternion<double>((target - s).normalized() * 0.7) * (ma - s);
    EXPECT_LT((mb - expected).norm(), 1e-9);
    EXPECT_LT((Pos(Model(l, b), l.end) - target).norm(), 1e-9);
  }
}

// The job on model transforms gives the same corrections as the Pose convenience.
TEST(TwoBoneResult, JobOnModelTransformsMatchesThePoseForm) {
  std::mt19937 rng(12);
  const Limb l = RandomLimb(rng, false, true);
  const Vector3d target = ReachableTarget(l, rng);
  const auto model = Model(l, l.pose);
  TwoBoneIkJob job = JobFor(l, target, RandomPole(rng, target - Pos(model, l.start)));
  job.start_joint = model[l.start];
  job.mid_joint = model[l.mid];
  job.end_joint = model[l.end];
  TwoBoneIkResult direct, via_pose;
  ASSERT_TRUE(job.Run(&direct).ok());
  Pose pose = l.pose;
  ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &via_pose).ok());
  EXPECT_LT(AngularDistance(direct.start_correction, via_pose.start_correction), 1e-12);
  EXPECT_LT(AngularDistance(direct.mid_correction, via_pose.mid_correction), 1e-12);
  EXPECT_GE(direct.start_correction.w(), 0);
  EXPECT_GE(direct.mid_correction.w(), 0);
}

// An end offset (a point in the end joint's frame, e.g. the sole) reaches the target instead.
TEST(TwoBoneResult, EndOffsetReachesTheTarget) {
  std::mt19937 rng(41);
  for (int c = 0; c < 200; ++c) {
    const Limb l = RandomLimb(rng, false, false);
    TwoBoneIkJob probe;
    const Vector3d offset = testing::RandomVector(rng, -0.2, 0.2);
    // Reachable: the offset point after a random start rotation and hinge turn.
    std::uniform_real_distribution<double> angle(-kPi, kPi);
    Pose p = l.pose;
    p.local[l.start].rotation = p.local[l.start].rotation * testing::RandomRotation(rng);
    p.local[l.mid].rotation = p.local[l.mid].rotation * AngleAxisToQuaternion<double>(l.mid_axis * angle(rng));
    const Vector3d target = Model(l, p)[l.end] * offset;
    TwoBoneIkJob job = JobFor(l, target, RandomPole(rng, target - Pos(Model(l, l.pose), l.start)));
    job.end_offset = offset;
    Pose pose = l.pose;
    TwoBoneIkResult r;
    const Status st = ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &r);
    if (!st.ok()) continue;  // the offset made the axis parallel to the mid-to-end-point bone (rare)
    EXPECT_TRUE(r.reached);
    EXPECT_LT((Model(l, pose)[l.end] * offset - target).norm(), 1e-9);
  }
}

// A valid job on a limb bent in the xy plane; tests below break one thing at a time.
TwoBoneIkJob ValidJob() {
  TwoBoneIkJob job;
  job.start_joint.translation() = Vector3d(0, 1, 0);
  job.mid_joint.translation() = Vector3d(0, 0.5, 0.1);
  job.end_joint.translation() = Vector3d(0, 0, 0);
  job.mid_axis = Vector3d::UnitX();
  job.target = Vector3d(0.2, 0.2, 0.1);
  job.pole_vector = Vector3d::UnitZ();
  return job;
}

void ExpectInvalid(const TwoBoneIkJob& job, const std::string& needle) {
  const Status s = job.Validate();
  EXPECT_FALSE(s.ok()) << needle;
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  TwoBoneIkResult r;
  r.reached = true;
  EXPECT_FALSE(job.Run(&r).ok());
}

TEST(TwoBoneValidity, AcceptsAValidJob) {
  const TwoBoneIkJob job = ValidJob();
  EXPECT_TRUE(job.Validate().ok()) << job.Validate().message();
  TwoBoneIkResult r;
  EXPECT_TRUE(job.Run(&r).ok());
  EXPECT_FALSE(job.Run(nullptr).ok());
}

TEST(TwoBoneValidity, RejectsEachFailureCondition) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  TwoBoneIkJob j = ValidJob();
  j.target.x() = nan;
  ExpectInvalid(j, "NaN");
  j = ValidJob();
  j.mid_joint.linear()(1, 1) = inf;
  ExpectInvalid(j, "NaN or Inf");
  j = ValidJob();
  j.pole_vector.z() = nan;
  ExpectInvalid(j, "NaN");
  j = ValidJob();
  j.twist_angle = inf;
  ExpectInvalid(j, "NaN");
  j = ValidJob();
  j.weight = -0.1;
  ExpectInvalid(j, "weight");
  j = ValidJob();
  j.weight = 1.5;
  ExpectInvalid(j, "weight");
  j = ValidJob();
  j.soften = 1.01;
  ExpectInvalid(j, "soften");
  j = ValidJob();
  j.soften = -1;
  ExpectInvalid(j, "soften");
  j = ValidJob();
  j.mid_axis = Vector3d::Zero();
  ExpectInvalid(j, "mid_axis is zero");
  j = ValidJob();
  j.pole_vector = Vector3d::Zero();
  ExpectInvalid(j, "pole_vector is zero");
  j = ValidJob();
  j.mid_joint.translation() = j.start_joint.translation();
  ExpectInvalid(j, "start-to-mid bone has zero length");
  j = ValidJob();
  j.end_joint.translation() = j.mid_joint.translation();
  ExpectInvalid(j, "mid-to-end bone has zero length");
  j = ValidJob();
  j.mid_axis = Vector3d(0, -0.5, 0.1);  // along the upper bone
  ExpectInvalid(j, "parallel to a bone");
  j = ValidJob();
  j.target = j.start_joint.translation();
  ExpectInvalid(j, "coincides with the start joint");
  j = ValidJob();
  j.pole_vector = j.target - j.start_joint.translation();
  ExpectInvalid(j, "parallel to the start-to-target line");
  j.pole_vector = -j.pole_vector;
  ExpectInvalid(j, "parallel to the start-to-target line");
  j = ValidJob();
  j.start_joint.linear().setZero();
  ExpectInvalid(j, "singular or mirrored");
  j = ValidJob();
  j.mid_joint.linear() = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  ExpectInvalid(j, "singular or mirrored");
}

TEST(TwoBoneValidity, PoseFormRejectsBadIndicesAndLeavesThePoseUntouched) {
  std::mt19937 rng(1);
  const Limb l = RandomLimb(rng, true, false);
  const TwoBoneIkJob job = JobFor(l, ReachableTarget(l, rng), Vector3d::UnitY());
  Pose pose = l.pose;
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.mid, l.start, l.end, job, &pose).ok());   // order
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, 99, job, &pose).ok());      // range
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, -1, l.mid, l.end, job, &pose).ok());
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.start, l.start, l.end, job, &pose).ok());  // not a chain
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, nullptr).ok());
  TwoBoneIkJob bad = job;
  bad.target.y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, bad, &pose).ok());
  for (int j = 0; j < l.skeleton.num_joints(); ++j) EXPECT_EQ(pose.local[j].rotation.coeffs(), l.pose.local[j].rotation.coeffs());
  Pose short_pose = l.pose;
  short_pose.local.pop_back();
  EXPECT_FALSE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &short_pose).ok());
}

// The analytic answer is IkSolver's (its default, builtin backend): a ball hip and a hinge knee (bending one way, by its
// limits), a position target and a pole target (IkTarget::Pole's point = start + pole_vector) fix the
// limb exactly, and both solvers land on the same pose.
TEST(TwoBoneResult, AgreesWithIkSolver) {
  RawSkeleton raw;
  for (int i = 0; i < 3; ++i) {
    RawJoint j;
    j.name = testing::JointName(i);
    j.parent = i - 1;
    j.rest_local.translation = i == 0 ? Vector3d(0, 1, 0) : Vector3d(0, i == 1 ? -0.45 : -0.42, 0);
    raw.joints.push_back(j);
  }
  const Skeleton skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(skeleton);
  desc.joints[0] = JointModel::Ball();
  desc.joints[1] = JointModel::Hinge(Vector3d::UnitX(), 0.05, 3.0);  // +x bends: -x opens
  desc.effectors.push_back({"ankle", 2, Vector3d::Zero()});
  const IkRig rig = *IkRig::Build(skeleton, desc);
  IkSolverOptions options;
  options.start = IkStart::kRest;
  options.max_iterations = 200;
  options.max_restarts = 8;
  options.seed = 3;
  std::vector<IkTarget> targets = {IkTarget::Position(0, Vector3d::Zero()), IkTarget::Pole(0, Vector3d(0, 1, 1))};
  Result<IkSolver> solver = IkSolver::Create(rig, targets, options);
  ASSERT_TRUE(solver.ok()) << solver.status().message();

  std::mt19937 rng(606);
  std::uniform_real_distribution<double> knee(0.2, 2.8);
  const int kCases = 300;
  int solved = 0, same_limb = 0, same_side = 0;
  for (int c = 0; c < kCases; ++c) {
    Pose goal = RestPose(skeleton);
    goal.local[0].rotation = testing::RandomRotation(rng);
    goal.local[1].rotation = AngleAxisToQuaternion<double>(Vector3d::UnitX() * knee(rng));
    std::vector<Affine3<double>> model(3);
    LocalToModel<double>(skeleton, goal.local, model);
    const Vector3d s = model[0].translation(), target = model[2].translation();
    const Vector3d pole = RandomPole(rng, target - s);
    targets[0].position = target;
    targets[1].pole = s + pole;

    Pose analytic = RestPose(skeleton);
    TwoBoneIkJob job;
    job.target = target;
    job.pole_vector = pole;
    job.mid_axis = -Vector3d::UnitX();
    ASSERT_TRUE(ApplyTwoBoneIk(skeleton, 0, 1, 2, job, &analytic).ok());
    EXPECT_TRUE(PoseWithinLimits(rig, analytic)) << c;  // the analytic knee bends the hinge's way
    Pose numeric = RestPose(skeleton);
    IkReport report;
    solver->Solve(targets, &numeric, &report);
    if (report.status != IkStatus::kConverged) continue;
    ++solved;
    std::vector<Affine3<double>> ma(3), mn(3);
    LocalToModel<double>(skeleton, analytic.local, ma);
    LocalToModel<double>(skeleton, numeric.local, mn);
    // Both in the pole plane with the same knee angle and the same end...
    const Vector3d n = (target - s).cross(pole).normalized();
    const bool limb = (ma[2].translation() - mn[2].translation()).norm() < 1e-5 &&
                      AngularDistance(analytic.local[1].rotation, numeric.local[1].rotation) < 1e-4 &&
                      std::abs((ma[1].translation() - s).dot(n)) < 1e-9 && std::abs((mn[1].translation() - s).dot(n)) < 1e-4;
    same_limb += limb;
    EXPECT_TRUE(limb) << c;
    // ...and the knee on the same side of the start→target line: the pole's, as ik_target.h documents.
    same_side += (ma[1].translation() - mn[1].translation()).norm() < 1e-5;
  }
  std::printf("[ rates    ] two-bone vs IkSolver: %d/%d converged numerically, %d same limb plane, knee and end, "
              "%d same knee side\n",
              solved, kCases, same_limb, same_side);
  EXPECT_GE(solved, 0.95 * kCases);
  EXPECT_EQ(same_limb, solved);
  EXPECT_EQ(same_side, solved)
      << "IkSolver puts the knee on the side opposite the pole: EvaluateTargets' kPole measure "
         "(ik_evaluate.cc: limb = (b - a) x (p - a) against wanted = (p - a) x (pole - a)) is zero there, against "
         "ik_target.h's 'on the pole's side'";
}

// The pole measure every solver reports agrees with the two-bone job's (documented) pole side.
TEST(TwoBoneResult, EvaluateTargetsScoresTheDocumentedPoleSideAsZero) {
  RawSkeleton raw;
  for (int i = 0; i < 3; ++i) {
    RawJoint j;
    j.name = testing::JointName(i);
    j.parent = i - 1;
    j.rest_local.translation = i == 0 ? Vector3d::Zero() : Vector3d(0, -0.5, 0);
    raw.joints.push_back(j);
  }
  const Skeleton skeleton = *Skeleton::Build(raw);
  IkRigDesc desc = IkRigDesc::AllLocked(skeleton);
  desc.joints[0] = JointModel::Ball();
  desc.joints[1] = JointModel::Hinge(Vector3d::UnitX(), 0, 3);
  desc.effectors.push_back({"ankle", 2, Vector3d::Zero()});
  const IkRig rig = *IkRig::Build(skeleton, desc);
  // Knee bent forward (+z): the middle joint is on the +z side of the hip→ankle line.
  Pose pose = RestPose(skeleton);
  pose.local[0].rotation = AngleAxisToQuaternion(Vector3d(-0.5, 0, 0));
  pose.local[1].rotation = AngleAxisToQuaternion(Vector3d(1.0, 0, 0));
  std::vector<Affine3<double>> model(3);
  LocalToModel<double>(skeleton, pose.local, model);
  ASSERT_GT(model[1].translation().z(), model[2].translation().z() * 0.5);  // fixture: knee in front
  const IkTarget front = IkTarget::Pole(0, Vector3d(0, -0.5, 2));   // a pole in front of the knee
  const IkTarget back = IkTarget::Pole(0, Vector3d(0, -0.5, -2));   // and one behind
  IkReport r;
  const IkTarget both[2] = {front, back};
  EvaluateTargets(rig, pose, both, &r);
  EXPECT_LT(r.orientation_errors[0], 1e-9) << "knee on the pole's side should score 0 (ik_target.h)";
  EXPECT_NEAR(r.orientation_errors[1], 3.14159265358979, 1e-9) << "knee opposite the pole should score pi";
}

TEST(TwoBoneResult, RunAllocatesNothing) {
  std::mt19937 rng(3);
  const Limb l = RandomLimb(rng, true, true);
  const Vector3d target = ReachableTarget(l, rng);
  TwoBoneIkJob job = JobFor(l, target, RandomPole(rng, target - Pos(Model(l, l.pose), l.start)));
  const auto model = Model(l, l.pose);
  job.start_joint = model[l.start];
  job.mid_joint = model[l.mid];
  job.end_joint = model[l.end];
  Pose pose = l.pose;
  TwoBoneIkResult r;
  ASSERT_TRUE(job.Run(&r).ok());
  ASSERT_TRUE(ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &r).ok());
  const int64_t news = testing::ThreadNewCalls(), mallocs = testing::ThreadMallocCalls();
  for (int i = 0; i < 10; ++i) {
    (void)job.Run(&r);
    (void)ApplyTwoBoneIk(l.skeleton, l.start, l.mid, l.end, job, &pose, &r);
  }
  const int64_t new_calls = testing::ThreadNewCalls() - news, malloc_calls = testing::ThreadMallocCalls() - mallocs;
  EXPECT_EQ(new_calls, 0);
  if (testing::MallocCounted()) {
    EXPECT_EQ(malloc_calls, 0);
  }
}

}  // namespace
}  // namespace rigsolve
