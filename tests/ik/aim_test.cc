// Aim IK: the forward axis points exactly at the target (from an offset origin too), up turns towards
// the pole, weight blends, and invalid jobs are rejected with a message.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "common/test_rigs.h"
#include "ik/alloc_counter.h"
#include "rigsolve/ik/aim.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

Vector3d RandomDirection(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Vector3d(n(rng), n(rng), n(rng)).normalized();
}

// root (uniform scale) -> neck -> head, random rest transforms and pose.
struct Rig {
  Skeleton skeleton;
  Pose pose;
  int head = 2;
};

Rig RandomRig(std::mt19937& rng) {
  RawSkeleton raw;
  for (int i = 0; i < 3; ++i) {
    RawJoint j;
    j.name = testing::JointName(i);
    j.parent = i - 1;
    j.rest_local.translation = testing::RandomVector(rng, -1, 1);
    j.rest_local.rotation = testing::RandomRotation(rng);
    if (i == 0) j.rest_local.scale = Vector3d::Constant(std::uniform_real_distribution<double>(0.5, 2)(rng));
    raw.joints.push_back(j);
  }
  Rig r;
  r.skeleton = *Skeleton::Build(raw);
  r.pose = RestPose(r.skeleton);
  for (auto& t : r.pose.local) t.rotation = testing::RandomRotation(rng);
  return r;
}

Affine3<double> ModelOf(const Rig& r, const Pose& pose, int j) {
  std::vector<Affine3<double>> model(r.skeleton.num_joints());
  LocalToModel<double>(r.skeleton, pose.local, model);
  return model[j];
}

TEST(AimResult, PointsTheAxisExactlyAndKeepsUpTowardsThePole) {
  std::mt19937 rng(314);
  int exact = 0, up_ok = 0;
  const int kCases = 1000;
  for (int c = 0; c < kCases; ++c) {
    const Rig r = RandomRig(rng);
    AimIkJob job;
    job.forward = RandomDirection(rng) * 0.5;  // any length
    do job.up = RandomDirection(rng); while (job.up.normalized().cross(job.forward.normalized()).norm() < 0.1);
    const Affine3<double> m0 = ModelOf(r, r.pose, r.head);
    job.target = m0.translation() + RandomDirection(rng) * std::uniform_real_distribution<double>(0.1, 5)(rng);
    const Vector3d to = (job.target - m0.translation()).normalized();
    do job.pole_vector = RandomDirection(rng); while (job.pole_vector.cross(to).norm() < 0.05);
    Pose pose = r.pose;
    AimIkResult result;
    ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &result).ok());
    EXPECT_TRUE(result.reached);
    const Affine3<double> m = ModelOf(r, pose, r.head);
    EXPECT_LT((m.translation() - m0.translation()).norm(), 1e-12);  // turns about its origin
    const Vector3d forward = (m.linear() * job.forward).normalized();
    const Vector3d up = (m.linear() * job.up).normalized();
    exact += forward.dot(to) > 1 - 1e-12;
    // Up lies in the plane spanned by the aim direction and the pole, on the pole's side.
    const Vector3d n = to.cross(job.pole_vector).normalized();
    const Vector3d pole_across = job.pole_vector - to * to.dot(job.pole_vector);
    up_ok += std::abs(up.dot(n)) < 1e-9 && up.dot(pole_across) > 0;
  }
  EXPECT_EQ(exact, kCases);
  EXPECT_EQ(up_ok, kCases);
}

TEST(AimResult, OffsetRayPassesThroughTheTarget) {
  std::mt19937 rng(2718);
  for (int c = 0; c < 1000; ++c) {
    const Rig r = RandomRig(rng);
    AimIkJob job;
    job.forward = RandomDirection(rng);
    job.up = Vector3d::Zero();
    if (c % 2 == 0) {
      do job.up = RandomDirection(rng); while (job.up.cross(job.forward).norm() < 0.1);
    }
    job.offset = testing::RandomVector(rng, -0.2, 0.2);
    const Affine3<double> m0 = ModelOf(r, r.pose, r.head);
    // Far enough that the offset ray can pass through it (the offset is at most ~0.35 · scale away).
    job.target = m0.translation() + RandomDirection(rng) * std::uniform_real_distribution<double>(1.0, 5)(rng);
    const Vector3d to = (job.target - m0.translation()).normalized();
    do job.pole_vector = RandomDirection(rng); while (job.pole_vector.cross(to).norm() < 0.05);
    Pose pose = r.pose;
    AimIkResult result;
    ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &result).ok());
    EXPECT_TRUE(result.reached);
    const Affine3<double> m = ModelOf(r, pose, r.head);
    const Vector3d origin = m * job.offset, dir = (m.linear() * job.forward).normalized();
    const Vector3d v = job.target - origin;
    EXPECT_GT(v.dot(dir), 0) << c;                              // ahead of the aim origin
    EXPECT_LT((v - dir * v.dot(dir)).norm(), 1e-9 * v.norm()) << c;  // on the ray
    if (job.up.norm() > 0) {
      // Up, across the joint→target line, points along the pole's component across it.
      const Vector3d up = m.linear() * job.up;
      const Vector3d up_across = up - to * to.dot(up);
      const Vector3d pole_across = job.pole_vector - to * to.dot(job.pole_vector);
      if (up_across.norm() > 1e-6) {
        EXPECT_GT(up_across.normalized().dot(pole_across.normalized()), 1 - 1e-9) << c;
      }
    }
  }
}

TEST(AimResult, WithoutUpTheShortestRotationAims) {
  std::mt19937 rng(1);
  for (int c = 0; c < 200; ++c) {
    const Rig r = RandomRig(rng);
    AimIkJob job;
    job.forward = RandomDirection(rng);
    job.up = Vector3d::Zero();
    const Affine3<double> m0 = ModelOf(r, r.pose, r.head);
    job.target = m0.translation() + RandomDirection(rng) * 2;
    Pose pose = r.pose;
    AimIkResult result;
    ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &result).ok());
    // The correction's angle is exactly the angle between the old forward direction and the target's.
    const Vector3d f0 = (m0.linear() * job.forward).normalized(), to = (job.target - m0.translation()).normalized();
    const double angle = 2 * std::atan2(result.correction.vec().norm(), result.correction.w());
    EXPECT_NEAR(angle, std::acos(std::clamp(f0.dot(to), -1.0, 1.0)), 1e-9);
    EXPECT_GE(result.correction.w(), 0);
  }
}

TEST(AimResult, TooNearForTheOffsetRayIsBestEffortAndFinite) {
  AimIkJob job;
  job.forward = Vector3d::UnitZ();
  job.offset = Vector3d(0, 0.5, 0);  // the ray runs 0.5 from the joint's origin
  job.target = Vector3d(0.1, 0.1, 0.1);
  AimIkResult result;
  ASSERT_TRUE(job.Run(&result).ok());
  EXPECT_FALSE(result.reached);
  EXPECT_TRUE(result.correction.coeffs().allFinite());
  EXPECT_NEAR(result.correction.norm(), 1, 1e-12);
  // Best effort: the ray's nearest point to the joint (its foot, the offset) turns towards the target.
  const Vector3d foot = result.correction * job.offset;
  EXPECT_GT(foot.normalized().dot(job.target.normalized()), 1 - 1e-12);
}

TEST(AimResult, WeightZeroLeavesThePoseUnchangedAndTwistTurnsAboutTheLine) {
  std::mt19937 rng(9);
  const Rig r = RandomRig(rng);
  AimIkJob job;
  job.target = ModelOf(r, r.pose, r.head).translation() + Vector3d(1, 2, 3);
  job.weight = 0;
  Pose pose = r.pose;
  AimIkResult result;
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &result).ok());
  EXPECT_FALSE(result.reached);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(pose.local[j].rotation.coeffs(), r.pose.local[j].rotation.coeffs());
  // Weight 0.3 slerps from the identity.
  job.weight = 1;
  AimIkResult full, part;
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &full).ok());
  job.weight = 0.3;
  pose = r.pose;
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &part).ok());
  EXPECT_LT(AngularDistance(part.correction, Slerp(Quaterniond::Identity(), full.correction, 0.3)), 1e-12);
  // Twist: the up axis turns by the twist about the aim line; the aim stays exact.
  job.weight = 1;
  Pose a = r.pose, b = r.pose;
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &a).ok());
  job.twist_angle = 0.9;
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &b).ok());
  const Affine3<double> ma = ModelOf(r, a, r.head), mb = ModelOf(r, b, r.head);
  const Vector3d to = (job.target - ma.translation()).normalized();
  EXPECT_GT((mb.linear() * job.forward).normalized().dot(to), 1 - 1e-12);
  const Vector3d up_a = ma.linear() * job.up, up_b = mb.linear() * job.up;
  EXPECT_LT((AngleAxisToQuaternion<double>(to * 0.9) * up_a - up_b).norm(), 1e-9);
}

AimIkJob ValidJob() {
  AimIkJob job;
  job.target = Vector3d(0, 0, 2);
  job.forward = Vector3d::UnitX();
  job.up = Vector3d::UnitY();
  job.pole_vector = Vector3d::UnitY();
  return job;
}

void ExpectInvalid(const AimIkJob& job, const std::string& needle) {
  const Status s = job.Validate();
  EXPECT_FALSE(s.ok()) << needle;
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(needle), std::string::npos) << s.message();
  AimIkResult r;
  EXPECT_FALSE(job.Run(&r).ok());
}

TEST(AimValidity, AcceptsAValidJob) {
  EXPECT_TRUE(ValidJob().Validate().ok());
  AimIkResult r;
  EXPECT_TRUE(ValidJob().Run(&r).ok());
  EXPECT_FALSE(ValidJob().Run(nullptr).ok());
  // Without up, a pole parallel to the line does not matter.
  AimIkJob j = ValidJob();
  j.up = Vector3d::Zero();
  j.pole_vector = Vector3d::UnitZ();
  EXPECT_TRUE(j.Validate().ok());
}

TEST(AimValidity, RejectsEachFailureCondition) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  AimIkJob j = ValidJob();
  j.target.y() = nan;
  ExpectInvalid(j, "NaN");
  j = ValidJob();
  j.joint.translation().x() = inf;
  ExpectInvalid(j, "NaN or Inf");
  j = ValidJob();
  j.offset.z() = nan;
  ExpectInvalid(j, "NaN");
  j = ValidJob();
  j.weight = 1.0001;
  ExpectInvalid(j, "weight");
  j = ValidJob();
  j.weight = -1;
  ExpectInvalid(j, "weight");
  j = ValidJob();
  j.forward = Vector3d::Zero();
  ExpectInvalid(j, "forward is zero");
  j = ValidJob();
  j.up = -2 * j.forward;
  ExpectInvalid(j, "up is parallel to forward");
  j = ValidJob();
  j.joint.linear().setZero();
  ExpectInvalid(j, "singular or mirrored");
  j = ValidJob();
  j.target = j.joint.translation();
  ExpectInvalid(j, "coincides with the joint");
  j = ValidJob();
  j.pole_vector = Vector3d::Zero();
  ExpectInvalid(j, "pole_vector is zero");
  j = ValidJob();
  j.pole_vector = Vector3d(0, 0, -3);
  ExpectInvalid(j, "parallel to the joint-to-target line");
}

TEST(AimValidity, PoseFormRejectsBadInputAndLeavesThePoseUntouched) {
  std::mt19937 rng(4);
  const Rig r = RandomRig(rng);
  Pose pose = r.pose;
  EXPECT_FALSE(ApplyAimIk(r.skeleton, 3, ValidJob(), &pose).ok());
  EXPECT_FALSE(ApplyAimIk(r.skeleton, -1, ValidJob(), &pose).ok());
  EXPECT_FALSE(ApplyAimIk(r.skeleton, 1, ValidJob(), nullptr).ok());
  AimIkJob bad = ValidJob();
  bad.forward = Vector3d::Zero();
  EXPECT_FALSE(ApplyAimIk(r.skeleton, 1, bad, &pose).ok());
  for (int j = 0; j < 3; ++j) EXPECT_EQ(pose.local[j].rotation.coeffs(), r.pose.local[j].rotation.coeffs());
  Pose short_pose = r.pose;
  short_pose.local.pop_back();
  EXPECT_FALSE(ApplyAimIk(r.skeleton, 1, ValidJob(), &short_pose).ok());
}

TEST(AimResult, RunAllocatesNothing) {
  std::mt19937 rng(6);
  const Rig r = RandomRig(rng);
  AimIkJob job = ValidJob();
  job.offset = Vector3d(0, 0.1, 0.05);
  job.target = ModelOf(r, r.pose, r.head).translation() + Vector3d(1, 0.5, 2);
  Pose pose = r.pose;
  AimIkResult result;
  ASSERT_TRUE(job.Run(&result).ok());
  ASSERT_TRUE(ApplyAimIk(r.skeleton, r.head, job, &pose, &result).ok());
  const int64_t news = testing::ThreadNewCalls(), mallocs = testing::ThreadMallocCalls();
  for (int i = 0; i < 10; ++i) {
    (void)job.Run(&result);
    (void)ApplyAimIk(r.skeleton, r.head, job, &pose, &result);
  }
  const int64_t new_calls = testing::ThreadNewCalls() - news, malloc_calls = testing::ThreadMallocCalls() - mallocs;
  EXPECT_EQ(new_calls, 0);
  if (testing::MallocCounted()) {
    EXPECT_EQ(malloc_calls, 0);
  }
}

}  // namespace
}  // namespace rigsolve
