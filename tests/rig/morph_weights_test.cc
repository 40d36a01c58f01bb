// Morph-target weight channels (rig/animation.h MorphWeightChannel): SampleMorphWeights for STEP, LINEAR
// and CUBICSPLINE at, between, before and after the keys (hand-computed values; Hermite tangents scaled
// by the key interval), which channel a node gets, the span it writes, and what Validate() rejects;
// StartTime / EndTime over morph channels.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "rigsolve/rig/animation.h"

namespace rigsolve {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kNode = 4;       // the mesh node the channels target (a glTF node index)
constexpr int kOtherNode = 7;  // another mesh node

MorphWeightChannel MorphChannel(int target, Interpolation interpolation, std::vector<double> times, int num_weights,
                                std::vector<double> values) {
  MorphWeightChannel c;
  c.target = target;
  c.interpolation = interpolation;
  c.times = std::move(times);
  c.num_weights = num_weights;
  c.values = std::move(values);
  return c;
}

Animation OneMorphChannel(MorphWeightChannel c) {
  Animation a;
  a.name = "faces";
  a.morph_channels.push_back(std::move(c));
  return a;
}

// The weights of `node` at time t, from a validated animation; NaN-filled when no channel targets it.
std::vector<double> Sample(const Animation& a, double t, int n = 2, int node = kNode) {
  EXPECT_TRUE(a.Validate().ok()) << a.Validate().ToString();
  std::vector<double> w(n, kNaN);
  EXPECT_TRUE(SampleMorphWeights(a, node, t, w)) << "no channel for node " << node;
  return w;
}

void ExpectFailsWith(const Animation& a, const std::string& part) {
  const Status s = a.Validate();
  ASSERT_FALSE(s.ok()) << "accepted; expected a failure naming '" << part << "'";
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(part), std::string::npos) << s.message();
}

// ---------------------------------------------------------------------------------------------------
// Sampling

TEST(MorphWeightsResult, StepHoldsTheKeyAtOrBefore) {
  const Animation a = OneMorphChannel(
      MorphChannel(kNode, Interpolation::kStep, {0, 1, 2}, 2, {0.1, 0.9, 0.2, 0.8, 0.3, 0.7}));
  EXPECT_EQ(Sample(a, 0.0), (std::vector<double>{0.1, 0.9}));
  EXPECT_EQ(Sample(a, 0.999), (std::vector<double>{0.1, 0.9}));
  EXPECT_EQ(Sample(a, 1.0), (std::vector<double>{0.2, 0.8}));
  EXPECT_EQ(Sample(a, 1.5), (std::vector<double>{0.2, 0.8}));
  EXPECT_EQ(Sample(a, 2.0), (std::vector<double>{0.3, 0.7}));
}

TEST(MorphWeightsResult, LinearAtAndBetweenKeys) {
  // Three keys (1, 3, 4) of two weights; the second interval checks the key lookup past key 0.
  const Animation a = OneMorphChannel(
      MorphChannel(kNode, Interpolation::kLinear, {1, 3, 4}, 2, {0, 1, 4, -1, 2, 0}));
  EXPECT_EQ(Sample(a, 1.0), (std::vector<double>{0, 1}));
  EXPECT_EQ(Sample(a, 3.0), (std::vector<double>{4, -1}));
  EXPECT_EQ(Sample(a, 4.0), (std::vector<double>{2, 0}));
  // t = 1.5: a quarter of [1, 3]; t = 3.5: half of [3, 4].
  const std::vector<double> q = Sample(a, 1.5), h = Sample(a, 3.5);
  EXPECT_NEAR(q[0], 1.0, 1e-15);
  EXPECT_NEAR(q[1], 0.5, 1e-15);
  EXPECT_NEAR(h[0], 3.0, 1e-15);
  EXPECT_NEAR(h[1], -0.5, 1e-15);
}

TEST(MorphWeightsResult, WeightsAreNotClamped) {
  // glTF does not bound morph weights: negative and > 1 values come out as interpolated.
  const Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 1, {-2, 3}));
  EXPECT_NEAR(Sample(a, 0.1, 1)[0], -1.5, 1e-15);
  EXPECT_NEAR(Sample(a, 0.9, 1)[0], 2.5, 1e-15);
}

TEST(MorphWeightsResult, CubicSplineMatchesHandComputedHermite) {
  // Keys at t = 1 and t = 3 (interval 2 s), two weights; per key: in-tangents, values, out-tangents.
  //   weight 0: v0 = 1, out0 = 2, in1 = -1, v1 = 3;   weight 1: v0 = 0, out0 = -0.5, in1 = 0.25, v1 = 1.
  // The first key's in-tangents and the last key's out-tangents do not enter (100 to show it).
  // Hermite basis at s: h00 = 2s³ - 3s² + 1, h10 = s³ - 2s² + s, h01 = -2s³ + 3s², h11 = s³ - s²;
  // x = h00 v0 + h10 dt out0 + h01 v1 + h11 dt in1 with dt = 2.
  //   t = 1.5, s = 0.25: h = (0.84375, 0.140625, 0.15625, -0.046875)
  //     weight 0: 0.84375 + 0.5625 + 0.46875 + 0.09375 = 1.96875
  //     weight 1: -0.140625 + 0.15625 - 0.0234375 = -0.0078125
  //   t = 2.5, s = 0.75: h = (0.15625, 0.046875, 0.84375, -0.140625)
  //     weight 0: 0.15625 + 0.1875 + 2.53125 + 0.28125 = 3.15625
  //     weight 1: -0.046875 + 0.84375 - 0.0703125 = 0.7265625
  // Unscaled tangents (dt taken as 1) would give 1.640625 and 2.921875 for weight 0.
  const Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kCubicSpline, {1, 3}, 2,
                                                   {100, 100, 1, 0, 2, -0.5,         // key 0
                                                    -1, 0.25, 3, 1, 100, 100}));     // key 1
  const std::vector<double> early = Sample(a, 1.5), late = Sample(a, 2.5);
  EXPECT_NEAR(early[0], 1.96875, 1e-14);
  EXPECT_NEAR(early[1], -0.0078125, 1e-14);
  EXPECT_NEAR(late[0], 3.15625, 1e-14);
  EXPECT_NEAR(late[1], 0.7265625, 1e-14);
  // At the keys: the values, not the tangents.
  EXPECT_EQ(Sample(a, 1.0), (std::vector<double>{1, 0}));
  EXPECT_EQ(Sample(a, 3.0), (std::vector<double>{3, 1}));
}

TEST(MorphWeightsResult, CubicSplineReproducesACubicOnUnequalIntervals) {
  // Hermite interpolation with the exact derivatives as tangents reproduces a cubic exactly, on unequal
  // intervals only when the tangents are scaled by each interval's length. Three weights, four keys.
  auto p = [](double t, int w) {
    return w == 0 ? 2 * t * t * t - t * t + 0.5 * t - 1 : w == 1 ? -t * t * t + 3 * t : 0.25 * t * t;
  };
  auto dp = [](double t, int w) { return w == 0 ? 6 * t * t - 2 * t + 0.5 : w == 1 ? -3 * t * t + 3 : 0.5 * t; };
  const std::vector<double> times = {0.0, 0.5, 1.5, 2.0};
  std::vector<double> values;
  for (double t : times) {
    for (int w = 0; w < 3; ++w) values.push_back(dp(t, w));  // in-tangents
    for (int w = 0; w < 3; ++w) values.push_back(p(t, w));   // values
    for (int w = 0; w < 3; ++w) values.push_back(dp(t, w));  // out-tangents
  }
  const Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kCubicSpline, times, 3, values));
  for (double t = 0.0; t <= 2.0; t += 0.0625) {
    const std::vector<double> got = Sample(a, t, 3);
    for (int w = 0; w < 3; ++w) EXPECT_NEAR(got[w], p(t, w), 1e-12) << "t = " << t << ", weight " << w;
  }
}

TEST(MorphWeightsResult, HeldBeforeTheFirstAndAfterTheLastKey) {
  const std::vector<double> times = {0.5, 1.5};
  const Animation step = OneMorphChannel(MorphChannel(kNode, Interpolation::kStep, times, 2, {0.25, 0.5, 0.75, 1}));
  const Animation linear = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, times, 2, {0.25, 0.5, 0.75, 1}));
  // CUBICSPLINE: the held values are the keys' values, not their (large) tangents.
  const Animation cubic = OneMorphChannel(MorphChannel(kNode, Interpolation::kCubicSpline, times, 2,
                                                       {-9, -9, 0.25, 0.5, 9, 9, -9, -9, 0.75, 1, 9, 9}));
  for (const Animation* a : {&step, &linear, &cubic}) {
    SCOPED_TRACE(InterpolationName(a->morph_channels[0].interpolation));
    EXPECT_EQ(Sample(*a, -3.0), (std::vector<double>{0.25, 0.5}));
    EXPECT_EQ(Sample(*a, 0.0), (std::vector<double>{0.25, 0.5}));
    EXPECT_EQ(Sample(*a, 0.5), (std::vector<double>{0.25, 0.5}));
    EXPECT_EQ(Sample(*a, 1.5), (std::vector<double>{0.75, 1}));
    EXPECT_EQ(Sample(*a, 2.0), (std::vector<double>{0.75, 1}));
    EXPECT_EQ(Sample(*a, 1e9), (std::vector<double>{0.75, 1}));
  }
  // One key: held everywhere.
  const Animation single = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {1}, 2, {0.3, 0.6}));
  EXPECT_EQ(Sample(single, 0.0), (std::vector<double>{0.3, 0.6}));
  EXPECT_EQ(Sample(single, 5.0), (std::vector<double>{0.3, 0.6}));
}

TEST(MorphWeightsResult, NodeWithoutChannelReturnsFalseAndKeepsWeights) {
  Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 2, {0, 0, 1, 1}));
  // A joint channel on the other node does not count: it animates its transform, not its weights.
  AnimationChannel joint;
  joint.target = kOtherNode;
  joint.path = ChannelPath::kTranslation;
  joint.times = {0, 1};
  joint.values = {Eigen::Vector4d::Zero(), Eigen::Vector4d::Ones()};
  a.channels.push_back(joint);
  ASSERT_TRUE(a.Validate().ok()) << a.Validate().ToString();
  std::vector<double> w = {0.125, 0.875};
  EXPECT_FALSE(SampleMorphWeights(a, kOtherNode, 0.5, w));
  EXPECT_EQ(w, (std::vector<double>{0.125, 0.875}));
  EXPECT_FALSE(SampleMorphWeights(a, -1, 0.5, w));
  EXPECT_EQ(w, (std::vector<double>{0.125, 0.875}));
  EXPECT_FALSE(SampleMorphWeights(Animation(), kNode, 0.5, w));
  EXPECT_EQ(w, (std::vector<double>{0.125, 0.875}));
  EXPECT_TRUE(SampleMorphWeights(a, kNode, 0.5, w));
  EXPECT_EQ(w, (std::vector<double>{0.5, 0.5}));
}

TEST(MorphWeightsResult, TheLastChannelOfANodeWins) {
  Animation a;
  a.name = "two";
  a.morph_channels.push_back(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 2, {1, 1, 1, 1}));
  a.morph_channels.push_back(MorphChannel(kOtherNode, Interpolation::kLinear, {0, 1}, 1, {5, 5}));
  a.morph_channels.push_back(MorphChannel(kNode, Interpolation::kStep, {0, 1}, 2, {2, 3, 4, 5}));
  a.morph_channels.push_back(MorphChannel(kOtherNode + 1, Interpolation::kLinear, {0, 1}, 2, {6, 6, 6, 6}));
  EXPECT_EQ(Sample(a, 0.5), (std::vector<double>{2, 3}));
  EXPECT_EQ(Sample(a, 1.0), (std::vector<double>{4, 5}));
  EXPECT_EQ(Sample(a, 0.5, 1, kOtherNode), (std::vector<double>{5}));
}

TEST(MorphWeightsResult, SpanShorterOrLongerThanTheChannel) {
  const Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 3, {0, 0, 0, 2, 4, 6}));
  // A smaller span takes the first weights; a larger keeps the rest as it was.
  std::vector<double> two = {-1, -1};
  EXPECT_TRUE(SampleMorphWeights(a, kNode, 0.5, two));
  EXPECT_EQ(two, (std::vector<double>{1, 2}));
  std::vector<double> five = {-1, -1, -1, -1, -1};
  EXPECT_TRUE(SampleMorphWeights(a, kNode, 0.5, five));
  EXPECT_EQ(five, (std::vector<double>{1, 2, 3, -1, -1}));
}

TEST(MorphWeightsResult, SampleAnimationIgnoresMorphChannels) {
  RawSkeleton raw;
  raw.joints.resize(1);
  raw.joints[0].name = "root";
  raw.joints[0].source_index = kNode;  // the same node index as the morph channel's target
  raw.joints[0].rest_local.translation = Eigen::Vector3d(1, 2, 3);
  const Skeleton s = *Skeleton::Build(raw);
  const Animation a = OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 2, {0, 0, 1, 1}));
  Pose pose = RestPose(s);
  SampleAnimation(a, s, 0.5, &pose);
  EXPECT_EQ(pose.local[0].translation, Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(pose.local[0].rotation.coeffs() == Eigen::Quaterniond::Identity().coeffs());
  EXPECT_EQ(pose.local[0].scale, Eigen::Vector3d::Ones());
}

// ---------------------------------------------------------------------------------------------------
// Time range

TEST(MorphWeightsResult, StartAndEndTimeWithOnlyMorphChannels) {
  Animation a;
  a.morph_channels.push_back(MorphChannel(kNode, Interpolation::kLinear, {0.5, 2}, 1, {0, 1}));
  a.morph_channels.push_back(MorphChannel(kOtherNode, Interpolation::kStep, {0.25, 1}, 1, {0, 1}));
  EXPECT_EQ(a.StartTime(), 0.25);
  EXPECT_EQ(a.EndTime(), 2.0);
  // A joint channel inside that range changes nothing; one outside it widens the range.
  AnimationChannel joint;
  joint.target = 0;
  joint.path = ChannelPath::kScale;
  joint.times = {1, 1.5};
  joint.values = {Eigen::Vector4d::Ones(), Eigen::Vector4d::Ones()};
  a.channels.push_back(joint);
  EXPECT_EQ(a.StartTime(), 0.25);
  EXPECT_EQ(a.EndTime(), 2.0);
  a.channels[0].times = {0.125, 3};
  EXPECT_EQ(a.StartTime(), 0.125);
  EXPECT_EQ(a.EndTime(), 3.0);
  EXPECT_EQ(Animation().StartTime(), 0.0);
  EXPECT_EQ(Animation().EndTime(), 0.0);
}

// ---------------------------------------------------------------------------------------------------
// Validate()

TEST(MorphWeightsValidity, AcceptsEveryInterpolation) {
  for (Interpolation i : {Interpolation::kStep, Interpolation::kLinear, Interpolation::kCubicSpline}) {
    SCOPED_TRACE(InterpolationName(i));
    const size_t per_key = i == Interpolation::kCubicSpline ? 3 : 1;
    const Animation a = OneMorphChannel(MorphChannel(kNode, i, {0, 1, 2}, 2, std::vector<double>(3 * per_key * 2, 0.5)));
    EXPECT_TRUE(a.Validate().ok()) << a.Validate().ToString();
  }
}

TEST(MorphWeightsValidity, ValueCountMismatch) {
  // LINEAR: 2 keys x 2 weights = 4 values.
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 2, {0, 0, 1})),
                  "3 values for 2 LINEAR keys of 2 weights (expected 4)");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kStep, {0, 1}, 2, {0, 0, 1, 1, 1})),
                  "expected 4");
  // CUBICSPLINE: three per key and weight, so the LINEAR count is too few.
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kCubicSpline, {0, 1}, 2, {0, 0, 1, 1})),
                  "(expected 12)");
  // The channel is named by its index and its animation.
  Animation two;
  two.name = "faces";
  two.morph_channels.push_back(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 1, {0, 1}));
  two.morph_channels.push_back(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 1, {0}));
  ExpectFailsWith(two, "animation 'faces' morph weight channel 1");
}

TEST(MorphWeightsValidity, NumWeightsBelowOne) {
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 0, {})),
                  "num_weights must be at least 1");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, -2, {0, 0, 0, 0})),
                  "num_weights");
}

TEST(MorphWeightsValidity, NonFiniteValueOrTime) {
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 1}, 2, {0, 0, 1, kNaN})),
                  "value 3 is not finite");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kCubicSpline, {0}, 1, {0, -kInf, 0})),
                  "value 1 is not finite");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, kInf}, 1, {0, 1})),
                  "key time 1 is not finite");
}

TEST(MorphWeightsValidity, TimesNotStrictlyIncreasingOrMissing) {
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {0, 2, 1}, 1, {0, 1, 2})),
                  "not strictly increasing at key 2");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kStep, {0, 1, 1}, 1, {0, 1, 2})),
                  "not strictly increasing at key 2");
  ExpectFailsWith(OneMorphChannel(MorphChannel(kNode, Interpolation::kLinear, {}, 1, {})), "no keys");
}

}  // namespace
}  // namespace rigsolve
