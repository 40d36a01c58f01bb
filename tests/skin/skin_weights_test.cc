// SkinWeights: layout, Validate(), SumStats(), Normalize() and TopK().
#include "rigsolve/skin/skin_weights.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace rigsolve {
namespace {

// Weights for V vertices with k influences from per-row lists (joints and weights of equal length k).
SkinWeights FromRows(const std::vector<std::vector<uint16_t>>& joints, const std::vector<std::vector<float>>& weights) {
  const int k = static_cast<int>(weights.front().size());
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(weights.size()), k);
  for (size_t v = 0; v < weights.size(); ++v) {
    for (int i = 0; i < k; ++i) {
      w.joint(static_cast<int>(v), i) = joints[v][i];
      w.weight(static_cast<int>(v), i) = weights[v][i];
    }
  }
  return w;
}

double RowSum(const SkinWeights& w, int v) {
  double s = 0;
  for (int i = 0; i < w.influences; ++i) s += w.weight(v, i);
  return s;
}

void ExpectInvalid(const SkinWeights& w, int num_joints, StatusCode code, const std::vector<std::string>& parts) {
  const Status s = w.Validate(num_joints);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), code) << s.ToString();
  for (const std::string& part : parts) {
    EXPECT_NE(s.message().find(part), std::string::npos) << "'" << part << "' not in: " << s.message();
  }
}

// ---------------------------------------------------------------------------------------------------
// Layout

TEST(SkinWeightsResult, ZerosIsVertexMajor) {
  SkinWeights w = SkinWeights::Zeros(5, 3);
  EXPECT_EQ(w.num_vertices(), 5);
  EXPECT_EQ(w.joints.size(), 15u);
  EXPECT_EQ(w.weights.size(), 15u);
  w.joint(2, 1) = 9;
  w.weight(2, 1) = 0.5f;
  // Row v holds vertex v's k influences: (2, 1) is element 2 * 3 + 1.
  EXPECT_EQ(w.joints[7], 9);
  EXPECT_EQ(w.weights[7], 0.5f);
  EXPECT_EQ(SkinWeights().num_vertices(), 0);
}

// ---------------------------------------------------------------------------------------------------
// Validity

TEST(SkinWeightsValidity, AcceptsWellFormed) {
  SkinWeights w = FromRows({{0, 1}, {2, 0}, {1, 1}}, {{0.5f, 0.5f}, {1.0f, 0.0f}, {0.3f, 0.2f}});
  EXPECT_TRUE(w.Validate(3).ok()) << w.Validate(3).ToString();
  // All-zero rows and unnormalised rows are allowed here (SumStats reports them).
  EXPECT_TRUE(SkinWeights::Zeros(4, 4).Validate(1).ok());
  EXPECT_TRUE(SkinWeights::Zeros(1, 64).Validate(1).ok());
}

TEST(SkinWeightsValidity, RejectsBadInfluenceCount) {
  ExpectInvalid(SkinWeights::Zeros(3, 0), 4, StatusCode::kInvalidArgument, {"influences per vertex is 0"});
  ExpectInvalid(SkinWeights::Zeros(3, 65), 4, StatusCode::kInvalidArgument, {"influences per vertex is 65"});
  SkinWeights negative;
  negative.influences = -2;
  ExpectInvalid(negative, 4, StatusCode::kInvalidArgument, {"influences per vertex is -2"});
}

TEST(SkinWeightsValidity, RejectsShapeMismatch) {
  SkinWeights w = SkinWeights::Zeros(3, 2);
  w.joints.pop_back();
  ExpectInvalid(w, 4, StatusCode::kInvalidArgument, {"not V x k"});
  SkinWeights ragged = SkinWeights::Zeros(3, 2);
  ragged.joints.push_back(0);
  ragged.weights.push_back(0.0f);  // 7 entries with k = 2
  ExpectInvalid(ragged, 4, StatusCode::kInvalidArgument, {"not V x k", "k = 2"});
}

TEST(SkinWeightsValidity, RejectsOutOfRangeJoint) {
  SkinWeights w = FromRows({{0, 1}, {1, 2}, {4, 5}}, {{1, 0}, {0.5f, 0.5f}, {0.8f, 0.2f}});
  ExpectInvalid(w, 5, StatusCode::kOutOfRange, {"vertex 2", "joint index 5"});
  EXPECT_TRUE(w.Validate(6).ok());
  // An unused slot (weight zero) may carry any index, as glTF's JOINTS_n often do.
  w.weight(2, 1) = 0.0f;
  EXPECT_TRUE(w.Validate(5).ok()) << w.Validate(5).ToString();
}

TEST(SkinWeightsValidity, RejectsNegativeOrNonFiniteWeight) {
  for (float bad : {-0.1f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    SCOPED_TRACE(bad);
    SkinWeights w = FromRows({{0, 1}, {0, 1}, {0, 1}}, {{0.5f, 0.5f}, {0.5f, 0.5f}, {0.5f, 0.5f}});
    w.weight(1, 1) = bad;
    ExpectInvalid(w, 2, StatusCode::kInvalidArgument, {"vertex 1", "negative or not finite"});
  }
}

// ---------------------------------------------------------------------------------------------------
// SumStats, Normalize, TopK

TEST(SkinWeightsResult, SumStats) {
  // Row sums: 1, 0.5, 0, 1.0005, 1.2.
  const SkinWeights w = FromRows({{0, 1}, {0, 1}, {0, 1}, {0, 1}, {0, 1}},
                                 {{0.25f, 0.75f}, {0.5f, 0.0f}, {0.0f, 0.0f}, {0.5f, 0.5005f}, {0.6f, 0.6f}});
  const WeightSumStats s = w.SumStats();
  EXPECT_EQ(s.min_sum, 0.0);
  EXPECT_NEAR(s.max_sum, 1.2, 1e-6);
  EXPECT_EQ(s.num_unnormalized, 3);  // 0.5, 0 and 1.2; 1.0005 is within the default 1e-3
  EXPECT_EQ(s.num_zero, 1);
  EXPECT_EQ(w.SumStats(1e-4).num_unnormalized, 4);  // a tighter tolerance counts 1.0005 too
  const WeightSumStats empty = SkinWeights::Zeros(0, 4).SumStats();
  EXPECT_EQ(empty.num_unnormalized, 0);
  EXPECT_EQ(empty.num_zero, 0);
}

TEST(SkinWeightsResult, NormalizeScalesRowsAndCountsZeroRows) {
  SkinWeights w = FromRows({{0, 1, 2}, {0, 1, 2}, {3, 4, 5}, {0, 1, 2}},
                           {{1.0f, 2.0f, 1.0f}, {0.0f, 0.0f, 0.0f}, {0.1f, 0.0f, 0.3f}, {0.0f, 0.0f, 0.0f}});
  EXPECT_EQ(w.Normalize(), 2);
  EXPECT_NEAR(w.weight(0, 0), 0.25f, 1e-7);
  EXPECT_NEAR(w.weight(0, 1), 0.5f, 1e-7);
  EXPECT_NEAR(w.weight(2, 0), 0.25f, 1e-7);
  EXPECT_NEAR(w.weight(2, 2), 0.75f, 1e-7);
  EXPECT_EQ(w.weight(2, 1), 0.0f);
  for (int v : {0, 2}) EXPECT_NEAR(RowSum(w, v), 1.0, 1e-6);
  // Zero rows are left zero (not NaN from 0 / 0), and joints are never changed.
  for (int v : {1, 3}) EXPECT_EQ(RowSum(w, v), 0.0);
  EXPECT_EQ(w.joint(2, 2), 5);
  const WeightSumStats s = w.SumStats();
  EXPECT_EQ(s.num_zero, 2);
  EXPECT_EQ(s.num_unnormalized, 2);  // only the zero rows remain off one
}

TEST(SkinWeightsResult, TopKKeepsLargestAndRenormalises) {
  const SkinWeights w = FromRows({{3, 1, 7, 2}, {0, 1, 2, 3}, {4, 5, 6, 7}},
                                 {{0.1f, 0.4f, 0.3f, 0.2f}, {0.25f, 0.25f, 0.25f, 0.25f}, {0, 0, 0, 0}});
  const SkinWeights top = w.TopK(2);
  ASSERT_EQ(top.influences, 2);
  ASSERT_EQ(top.num_vertices(), 3);
  // Largest first, the joint travelling with its weight.
  EXPECT_EQ(top.joint(0, 0), 1);
  EXPECT_EQ(top.joint(0, 1), 7);
  EXPECT_NEAR(top.weight(0, 0), 0.4 / 0.7, 1e-6);
  EXPECT_NEAR(top.weight(0, 1), 0.3 / 0.7, 1e-6);
  // Ties keep the lower slot.
  EXPECT_EQ(top.joint(1, 0), 0);
  EXPECT_EQ(top.joint(1, 1), 1);
  EXPECT_NEAR(top.weight(1, 0), 0.5, 1e-7);
  // A zero row stays zero.
  EXPECT_EQ(RowSum(top, 2), 0.0);
  EXPECT_TRUE(top.Validate(8).ok());

  const SkinWeights one = w.TopK(1);
  EXPECT_EQ(one.joint(0, 0), 1);
  EXPECT_FLOAT_EQ(one.weight(0, 0), 1.0f);
}

TEST(SkinWeightsResult, TopKWiderThanInputPadsWithZeros) {
  const SkinWeights w = FromRows({{3, 1}}, {{0.2f, 0.6f}});
  const SkinWeights top = w.TopK(4);
  ASSERT_EQ(top.influences, 4);
  EXPECT_EQ(top.joint(0, 0), 1);
  EXPECT_NEAR(top.weight(0, 0), 0.75, 1e-7);
  EXPECT_NEAR(top.weight(0, 1), 0.25, 1e-7);
  EXPECT_EQ(top.weight(0, 2), 0.0f);
  EXPECT_EQ(top.weight(0, 3), 0.0f);
}

}  // namespace
}  // namespace rigsolve
