// Animation: sampling (STEP, LINEAR with slerp, CUBICSPLINE as glTF defines it), clamping, targeting by
// source index, Validate(), and AnimationFromPoses round trips.
#include "rigsolve/rig/animation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using Eigen::Vector4d;

constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A 3-vector key value (translation, scale) in the channel's 4-wide storage.
Vector4d V3(double x, double y, double z) { return Vector4d(x, y, z, 0); }
// A rotation key value: x, y, z, w as glTF stores it (Eigen's coefficient order).
Vector4d Q(const Quaterniond& q) { return q.coeffs(); }
Quaterniond AxisAngle(double x, double y, double z) { return AngleAxisToQuaternion(Vector3d(x, y, z)); }

AnimationChannel Channel(int target, ChannelPath path, Interpolation interpolation, std::vector<double> times,
                         std::vector<Vector4d> values) {
  AnimationChannel c;
  c.target = target;
  c.path = path;
  c.interpolation = interpolation;
  c.times = std::move(times);
  c.values = std::move(values);
  return c;
}

Animation OneChannel(AnimationChannel c) {
  Animation a;
  a.name = "test";
  a.channels.push_back(std::move(c));
  return a;
}

// Two joints, "root" and "child", whose source indices (glTF node indices) are 5 and 9, listed child first
// so that joint indices, raw indices and source indices all differ.
Skeleton TwoJoints() {
  RawSkeleton raw;
  raw.joints.resize(2);
  raw.joints[0].name = "child";
  raw.joints[0].parent = 1;
  raw.joints[0].rest_local.translation = Vector3d(0, 1, 0);
  raw.joints[0].source_index = 9;
  raw.joints[1].name = "root";
  raw.joints[1].source_index = 5;
  return *Skeleton::Build(raw);
}
constexpr int kRootNode = 5;
constexpr int kChildNode = 9;

// Samples `a` on TwoJoints() at time t, starting from the rest pose.
Pose SampleTwoJoints(const Animation& a, double t) {
  const Skeleton s = TwoJoints();
  EXPECT_TRUE(a.Validate().ok()) << a.Validate().ToString();
  Pose pose = RestPose(s);
  SampleAnimation(a, s, t, &pose);
  return pose;
}
const Transform<double>& RootOf(const Pose& p) { return p.local[TwoJoints().FindSource(kRootNode)]; }
const Transform<double>& ChildOf(const Pose& p) { return p.local[TwoJoints().FindSource(kChildNode)]; }

void ExpectFailsWith(const Animation& a, const std::string& part) {
  const Status s = a.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(part), std::string::npos) << s.message();
}

// ---------------------------------------------------------------------------------------------------
// Sampling

TEST(AnimationResult, StepHoldsTheKeyAtOrBefore) {
  const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kStep, {0, 1, 2},
                                         {V3(1, 0, 0), V3(2, 0, 0), V3(3, 0, 0)}));
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 0.0)).translation.x(), 1);
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 0.999)).translation.x(), 1);
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 1.0)).translation.x(), 2);
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 1.5)).translation.x(), 2);
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 2.0)).translation.x(), 3);
}

TEST(AnimationResult, LinearTranslationAndScale) {
  Animation a = OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kLinear, {1, 3},
                                   {V3(0, 0, 0), V3(4, -2, 8)}));
  a.channels.push_back(Channel(kChildNode, ChannelPath::kScale, Interpolation::kLinear, {0, 1}, {V3(1, 1, 1), V3(3, 1, 2)}));
  // t = 1.5: a quarter through the translation keys, past the scale keys (held at the last value).
  const Pose p = SampleTwoJoints(a, 1.5);
  EXPECT_LT((RootOf(p).translation - Vector3d(1, -0.5, 2)).norm(), 1e-15);
  EXPECT_EQ(ChildOf(p).scale, Vector3d(3, 1, 2));
  // t = 0.5: before the translation keys (held at the first value), halfway through the scale keys.
  const Pose q = SampleTwoJoints(a, 0.5);
  EXPECT_EQ(RootOf(q).translation, Vector3d::Zero());
  EXPECT_LT((ChildOf(q).scale - Vector3d(2, 1, 1.5)).norm(), 1e-15);
}

TEST(AnimationResult, LinearRotationIsSlerp) {
  // A 90 degree turn about y over two seconds: 45 degrees at one second, 22.5 at half a second.
  const Quaterniond end = AxisAngle(0, kPi / 2, 0);
  const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kLinear, {0, 2},
                                         {Q(Quaterniond::Identity()), Q(end)}));
  const Quaterniond mid = RootOf(SampleTwoJoints(a, 1.0)).rotation;
  EXPECT_LT(AngularDistance(mid, AxisAngle(0, kPi / 4, 0)), 1e-12);
  EXPECT_NEAR(mid.norm(), 1.0, 1e-12);
  EXPECT_LT(AngularDistance(RootOf(SampleTwoJoints(a, 0.5)).rotation, AxisAngle(0, kPi / 8, 0)), 1e-12);
  // The same keys with the second one stored as -q: still the short 45 degree midpoint.
  const Animation flipped = OneChannel(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kLinear, {0, 2},
                                               {Q(Quaterniond::Identity()), -Q(end)}));
  EXPECT_LT(AngularDistance(RootOf(SampleTwoJoints(flipped, 1.0)).rotation, AxisAngle(0, kPi / 4, 0)), 1e-12);
}

TEST(AnimationResult, CubicSplineMatchesHandComputedHermite) {
  // Keys at t = 1 and t = 3 (interval 2 s). Per key: in-tangent, value, out-tangent.
  // At t = 1.5, s = 0.25: h00 = 0.84375, h10 = 0.140625, h01 = 0.15625, h11 = -0.046875, and
  // x = h00 * 1 + h10 * 2 * (out0 = 2) + h01 * 3 + h11 * 2 * (in1 = -1) = 1.96875.
  // The first key's in-tangent and the last key's out-tangent do not enter (set to 100 to show it).
  const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kCubicSpline, {1, 3},
                                         {V3(100, 0, 0), V3(1, 0, 0), V3(2, 0, 0),      // key 0
                                          V3(-1, 0, 0), V3(3, 0, 0), V3(100, 0, 0)}));  // key 1
  EXPECT_NEAR(RootOf(SampleTwoJoints(a, 1.5)).translation.x(), 1.96875, 1e-14);
  // At the keys: the values, not the tangents.
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 1.0)).translation.x(), 1);
  EXPECT_EQ(RootOf(SampleTwoJoints(a, 3.0)).translation.x(), 3);
}

TEST(AnimationResult, CubicSplineReproducesACubic) {
  // Hermite interpolation with the exact derivatives as tangents reproduces any cubic exactly, on
  // unequal intervals too (which is what the tangent scaling by the interval is for).
  auto p = [](double t) { return Vector3d(2 * t * t * t - t * t + 0.5 * t - 1, -t * t * t + 3 * t, 0.25 * t * t); };
  auto dp = [](double t) { return Vector3d(6 * t * t - 2 * t + 0.5, -3 * t * t + 3, 0.5 * t); };
  const std::vector<double> times = {0.0, 0.5, 1.5, 2.0};
  std::vector<Vector4d> values;
  for (double t : times) {
    const Vector3d d = dp(t), v = p(t);
    values.push_back(V3(d.x(), d.y(), d.z()));
    values.push_back(V3(v.x(), v.y(), v.z()));
    values.push_back(V3(d.x(), d.y(), d.z()));
  }
  const Animation a = OneChannel(Channel(kChildNode, ChannelPath::kTranslation, Interpolation::kCubicSpline, times, values));
  for (double t = 0.0; t <= 2.0; t += 0.0625) {
    EXPECT_LT((ChildOf(SampleTwoJoints(a, t)).translation - p(t)).norm(), 1e-12) << "t = " << t;
  }
}

TEST(AnimationResult, CubicSplineRotationIsNormalised) {
  const Quaterniond q0 = AxisAngle(0.2, 0, 0), q1 = AxisAngle(0, 1.2, 0.3);
  const Vector4d zero = Vector4d::Zero();
  const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kCubicSpline, {0, 1},
                                         {zero, Q(q0), zero, zero, Q(q1), zero}));
  for (double t : {0.0, 0.3, 0.5, 0.9, 1.0}) {
    const Quaterniond r = RootOf(SampleTwoJoints(a, t)).rotation;
    EXPECT_NEAR(r.norm(), 1.0, 1e-12) << t;
  }
  // With zero tangents the curve is symmetric: the midpoint is the normalised mean of the keys.
  const Quaterniond expected(Vector4d((Q(q0) + Q(q1)).normalized()));
  EXPECT_LT(AngularDistance(RootOf(SampleTwoJoints(a, 0.5)).rotation, expected), 1e-12);
  EXPECT_LT(AngularDistance(RootOf(SampleTwoJoints(a, 1.0)).rotation, q1), 1e-12);
}

TEST(AnimationResult, ClampsOutsideTheKeyRange) {
  for (Interpolation interpolation : {Interpolation::kStep, Interpolation::kLinear, Interpolation::kCubicSpline}) {
    SCOPED_TRACE(InterpolationName(interpolation));
    const bool cubic = interpolation == Interpolation::kCubicSpline;
    std::vector<Vector4d> values;
    for (double x : {10.0, 20.0, 30.0}) {
      if (cubic) values.push_back(V3(-7, -7, -7));  // tangents must not leak into the held values
      values.push_back(V3(x, 0, 0));
      if (cubic) values.push_back(V3(7, 7, 7));
    }
    const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kTranslation, interpolation, {1, 2, 4}, values));
    EXPECT_EQ(RootOf(SampleTwoJoints(a, -5.0)).translation, Vector3d(10, 0, 0));
    EXPECT_EQ(RootOf(SampleTwoJoints(a, 0.999)).translation, Vector3d(10, 0, 0));
    EXPECT_EQ(RootOf(SampleTwoJoints(a, 4.0)).translation, Vector3d(30, 0, 0));
    EXPECT_EQ(RootOf(SampleTwoJoints(a, 100.0)).translation, Vector3d(30, 0, 0));
  }
}

TEST(AnimationResult, SingleKeyHoldsEverywhere) {
  const Animation a = OneChannel(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0.5}, {V3(2, 3, 4)}));
  for (double t : {-1.0, 0.5, 3.0}) EXPECT_EQ(RootOf(SampleTwoJoints(a, t)).scale, Vector3d(2, 3, 4));
}

TEST(AnimationResult, TargetsJointsBySourceIndex) {
  // Node 9 is the child, which is joint 1 here (and raw joint 0): only it moves.
  const Animation a = OneChannel(Channel(kChildNode, ChannelPath::kTranslation, Interpolation::kLinear, {0},
                                         {V3(1, 2, 3)}));
  const Pose p = SampleTwoJoints(a, 0.0);
  EXPECT_EQ(ChildOf(p).translation, Vector3d(1, 2, 3));
  EXPECT_EQ(RootOf(p).translation, Vector3d::Zero());
  EXPECT_EQ(TwoJoints().name(TwoJoints().FindSource(kChildNode)), "child");
}

TEST(AnimationResult, IgnoresChannelsForMissingTargets) {
  // Nodes 0 (a raw index, not a source index here), 42 and -1 are not joints of this skeleton.
  Animation a;
  for (int target : {0, 42, -1}) {
    a.channels.push_back(Channel(target, ChannelPath::kTranslation, Interpolation::kLinear, {0}, {V3(9, 9, 9)}));
  }
  a.channels.push_back(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0}, {V3(2, 2, 2)}));
  const Pose p = SampleTwoJoints(a, 0.0);
  // Untargeted values keep the rest pose; the root's scale channel still applies.
  EXPECT_EQ(ChildOf(p).translation, Vector3d(0, 1, 0));
  EXPECT_EQ(RootOf(p).translation, Vector3d::Zero());
  EXPECT_EQ(RootOf(p).scale, Vector3d(2, 2, 2));
  EXPECT_EQ(ChildOf(p).rotation.coeffs(), Quaterniond::Identity().coeffs());
}

TEST(AnimationResult, StartAndEndTime) {
  Animation a;
  EXPECT_EQ(a.StartTime(), 0);
  EXPECT_EQ(a.EndTime(), 0);
  a.channels.push_back(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0.5, 2}, {V3(1, 1, 1), V3(1, 1, 1)}));
  a.channels.push_back(Channel(kChildNode, ChannelPath::kScale, Interpolation::kLinear, {1, 3.5}, {V3(1, 1, 1), V3(1, 1, 1)}));
  EXPECT_EQ(a.StartTime(), 0.5);
  EXPECT_EQ(a.EndTime(), 3.5);
}

// ---------------------------------------------------------------------------------------------------
// Validity

TEST(AnimationValidity, AcceptsWellFormed) {
  Animation a;
  EXPECT_TRUE(a.Validate().ok()) << "no channels is a valid (empty) animation";
  a.channels.push_back(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kCubicSpline, {0, 1},
                               std::vector<Vector4d>(6, V3(0, 0, 0))));
  a.channels.push_back(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kStep, {0}, {Q(Quaterniond::Identity())}));
  EXPECT_TRUE(a.Validate().ok()) << a.Validate().ToString();
}

TEST(AnimationValidity, RejectsChannelWithoutKeys) {
  Animation a = OneChannel(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0}, {V3(1, 1, 1)}));
  a.channels.push_back(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kLinear, {}, {}));
  ExpectFailsWith(a, "channel 1 (rotation): no keys");
}

TEST(AnimationValidity, RejectsNonIncreasingTimes) {
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0, 1, 1},
                                     std::vector<Vector4d>(3, V3(1, 1, 1)))),
                  "not strictly increasing at key 2");
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0, 2, 1},
                                     std::vector<Vector4d>(3, V3(1, 1, 1)))),
                  "not strictly increasing at key 2");
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kScale, Interpolation::kLinear, {0, kNaN},
                                     std::vector<Vector4d>(2, V3(1, 1, 1)))),
                  "key time 1 is not finite");
}

TEST(AnimationValidity, RejectsWrongValueCount) {
  // CUBICSPLINE needs three values per key, LINEAR and STEP one.
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kCubicSpline, {0, 1},
                                     std::vector<Vector4d>(2, V3(0, 0, 0)))),
                  "expected 6");
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kLinear, {0, 1},
                                     std::vector<Vector4d>(6, V3(0, 0, 0)))),
                  "expected 2");
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kStep, {0, 1},
                                     std::vector<Vector4d>(1, V3(0, 0, 0)))),
                  "expected 2");
}

TEST(AnimationValidity, RejectsNonFiniteValues) {
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kRotation, Interpolation::kLinear, {0, 1},
                                     {Q(Quaterniond::Identity()), Vector4d(0, kNaN, 0, 1)})),
                  "value 1 is not finite");
  ExpectFailsWith(OneChannel(Channel(kRootNode, ChannelPath::kTranslation, Interpolation::kCubicSpline, {0},
                                     {V3(std::numeric_limits<double>::infinity(), 0, 0), V3(0, 0, 0), V3(0, 0, 0)})),
                  "value 0 is not finite");
}

// ---------------------------------------------------------------------------------------------------
// AnimationFromPoses

// Three joints (with explicit source indices) and random poses.
Skeleton ThreeJoints() {
  RawSkeleton raw;
  raw.joints.resize(3);
  const char* names[] = {"a", "b", "c"};
  for (int i = 0; i < 3; ++i) {
    raw.joints[i].name = names[i];
    raw.joints[i].parent = i - 1;
    raw.joints[i].source_index = 20 + i;
  }
  return *Skeleton::Build(raw);
}

std::vector<Pose> RandomPoses(std::mt19937& rng, const Skeleton& s, int count) {
  std::uniform_real_distribution<double> u(-1, 1), pos(0.5, 2);
  std::vector<Pose> poses(count, RestPose(s));
  for (Pose& p : poses) {
    for (Transform<double>& l : p.local) {
      l.translation = Vector3d(u(rng), u(rng), u(rng));
      l.rotation = AxisAngle(2 * u(rng), 2 * u(rng), 2 * u(rng));
      l.scale = Vector3d(pos(rng), pos(rng), pos(rng));
    }
  }
  return poses;
}

TEST(AnimationFromPosesResult, SamplingAtKeyTimesReturnsThePoses) {
  std::mt19937 rng(3);
  const Skeleton s = ThreeJoints();
  const std::vector<double> times = {0.0, 0.5, 1.25, 2.0};
  const std::vector<Pose> poses = RandomPoses(rng, s, 4);
  const Result<Animation> a = AnimationFromPoses(s, times, poses, "walk");
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(a->Validate().ok());
  EXPECT_EQ(a->name, "walk");
  EXPECT_EQ(a->channels.size(), 9u);  // translation, rotation, scale for each joint
  for (const AnimationChannel& c : a->channels) {
    EXPECT_EQ(c.interpolation, Interpolation::kLinear);
    EXPECT_NE(s.FindSource(c.target), -1) << "channels target source indices";
  }
  EXPECT_EQ(a->StartTime(), 0.0);
  EXPECT_EQ(a->EndTime(), 2.0);
  for (size_t k = 0; k < times.size(); ++k) {
    Pose sampled = RestPose(s);
    SampleAnimation(*a, s, times[k], &sampled);
    for (int j = 0; j < s.num_joints(); ++j) {
      EXPECT_LT((sampled.local[j].translation - poses[k].local[j].translation).norm(), 1e-12) << k << "/" << j;
      EXPECT_LT((sampled.local[j].scale - poses[k].local[j].scale).norm(), 1e-12) << k << "/" << j;
      EXPECT_LT(AngularDistance(sampled.local[j].rotation, poses[k].local[j].rotation), 1e-9) << k << "/" << j;
    }
  }
}

TEST(AnimationFromPosesResult, RotationKeysStayOnOneHemisphere) {
  // Poses whose quaternions alternate sign: the keys are flipped onto one hemisphere, so linear
  // sampling between them takes the short way.
  const Skeleton s = ThreeJoints();
  std::vector<Pose> poses(3, RestPose(s));
  const Quaterniond q0 = AxisAngle(0, 0.1, 0), q1 = AxisAngle(0, 0.3, 0), q2 = AxisAngle(0, 0.5, 0);
  poses[0].local[1].rotation = q0;
  poses[1].local[1].rotation = Quaterniond(-q1.coeffs());
  poses[2].local[1].rotation = q2;
  const std::vector<double> times = {0, 1, 2};
  const Result<Animation> a = AnimationFromPoses(s, times, poses);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  for (const AnimationChannel& c : a->channels) {
    if (c.path != ChannelPath::kRotation) continue;
    for (size_t k = 1; k < c.values.size(); ++k) EXPECT_GE(c.values[k].dot(c.values[k - 1]), 0) << k;
  }
  Pose mid = RestPose(s);
  SampleAnimation(*a, s, 0.5, &mid);
  EXPECT_LT(AngularDistance(mid.local[1].rotation, AxisAngle(0, 0.2, 0)), 1e-12);
}

TEST(AnimationFromPosesValidity, RejectsBadInput) {
  std::mt19937 rng(4);
  const Skeleton s = ThreeJoints();
  const std::vector<Pose> poses = RandomPoses(rng, s, 3);
  auto fails_with = [&](std::vector<double> times, std::vector<Pose> p, const std::string& part) {
    const Result<Animation> a = AnimationFromPoses(s, times, p);
    ASSERT_FALSE(a.ok());
    EXPECT_EQ(a.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(a.status().message().find(part), std::string::npos) << a.status().message();
  };
  fails_with({0, 1}, poses, "2 times for 3 poses");
  fails_with({}, {}, "no poses");
  fails_with({0, 1, 1}, poses, "at pose 2");
  fails_with({0, kNaN, 2}, poses, "at pose 1");
  std::vector<Pose> short_pose = poses;
  short_pose[1].local.pop_back();
  fails_with({0, 1, 2}, short_pose, "pose 1 has 2 joints");
}

}  // namespace
}  // namespace rigsolve
