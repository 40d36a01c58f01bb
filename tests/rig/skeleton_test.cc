// Skeleton::Build: what it rejects (with which code and message), how it orders joints depth-first,
// subtree ranges, name and source-index lookup, ToRaw round trips and forests.
#include "rigsolve/rig/skeleton.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// "j7": joint names for generated skeletons. (Built by appending: g++ 12 gives a false -Wrestrict
// warning on `"literal" + std::to_string(i)`.)
std::string JointName(int i) {
  std::string name = "j";
  name += std::to_string(i);
  return name;
}

// A joint with a distinctive rest translation, so tests can tell joints apart after reordering.
RawJoint Joint(std::string name, int parent, Vector3d translation = Vector3d::Zero(), int source = -1) {
  RawJoint j;
  j.name = std::move(name);
  j.parent = parent;
  j.rest_local.translation = translation;
  j.source_index = source;
  return j;
}

// Expects Build to fail with `code` and a message holding every one of `parts` (e.g. the joint's name).
void ExpectBuildFails(const RawSkeleton& raw, StatusCode code, const std::vector<std::string>& parts) {
  const Result<Skeleton> s = Skeleton::Build(raw);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), code) << s.status().ToString();
  for (const std::string& part : parts) {
    EXPECT_NE(s.status().message().find(part), std::string::npos)
        << "'" << part << "' not in: " << s.status().message();
  }
}

// A small valid body: hips -> spine -> {neck, arm_l -> hand_l}, hips -> leg_l.
RawSkeleton SmallBody() {
  RawSkeleton raw;
  raw.joints = {Joint("hips", kNoParent, {0, 1, 0}), Joint("spine", 0, {0, 0.2, 0}), Joint("neck", 1, {0, 0.3, 0}),
                Joint("arm_l", 1, {0.2, 0.25, 0}), Joint("hand_l", 3, {0.3, 0, 0}), Joint("leg_l", 0, {0.1, -0.1, 0})};
  return raw;
}

// A random tree of n joints listed in a shuffled order, so parents often come after their children.
// Each joint's rest translation.x is its index in the unshuffled tree, to recognise it.
RawSkeleton ShuffledTree(std::mt19937& rng, int n, int roots = 1) {
  std::vector<int> tree_parent(n, kNoParent);
  for (int i = roots; i < n; ++i) tree_parent[i] = std::uniform_int_distribution<int>(0, i - 1)(rng);
  std::vector<int> slot(n);  // tree index -> raw index
  std::iota(slot.begin(), slot.end(), 0);
  std::shuffle(slot.begin(), slot.end(), rng);
  RawSkeleton raw;
  raw.joints.resize(n);
  for (int i = 0; i < n; ++i) {
    raw.joints[slot[i]] = Joint(JointName(i), tree_parent[i] == kNoParent ? kNoParent : slot[tree_parent[i]],
                                Vector3d(i, 0, 0));
  }
  return raw;
}

// Joint j's descendants, found by walking parents (independent of subtree_end).
std::set<int> Descendants(const Skeleton& s, int j) {
  std::set<int> out;
  for (int k = 0; k < s.num_joints(); ++k) {
    for (int p = s.parent(k); p != kNoParent; p = s.parent(p)) {
      if (p == j) { out.insert(k); break; }
    }
  }
  return out;
}

// The structural promises of a built skeleton: parents first, contiguous subtrees.
void ExpectDepthFirst(const Skeleton& s) {
  for (int j = 0; j < s.num_joints(); ++j) {
    EXPECT_LT(s.parent(j), j) << "joint " << j;
    const std::set<int> d = Descendants(s, j);
    std::set<int> range;
    for (int k = j + 1; k < s.subtree_end(j); ++k) range.insert(k);
    EXPECT_EQ(d, range) << "joint " << j << " subtree_end " << s.subtree_end(j);
  }
}

// ---------------------------------------------------------------------------------------------------
// Validity

TEST(SkeletonValidity, AcceptsSmallBody) {
  const Result<Skeleton> s = Skeleton::Build(SmallBody());
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->num_joints(), 6);
}

TEST(SkeletonValidity, RejectsEmpty) {
  ExpectBuildFails(RawSkeleton{}, StatusCode::kInvalidArgument, {"no joints"});
}

TEST(SkeletonValidity, RejectsMoreThan65535Joints) {
  // Skin weights store joint indices as uint16: 65535 joints fit, 65536 do not.
  RawSkeleton raw;
  raw.joints.reserve(65536);
  for (int i = 0; i < 65535; ++i) raw.joints.push_back(Joint(JointName(i), i == 0 ? kNoParent : i - 1));
  const Result<Skeleton> most = Skeleton::Build(raw);
  ASSERT_TRUE(most.ok()) << most.status().ToString();
  EXPECT_EQ(most->num_joints(), 65535);
  raw.joints.push_back(Joint("one_too_many", 0));
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"65536", "65535"});
}

TEST(SkeletonValidity, RejectsEmptyName) {
  RawSkeleton raw = SmallBody();
  raw.joints[4].name.clear();
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"joint 4", "empty name"});
}

TEST(SkeletonValidity, RejectsDuplicateName) {
  RawSkeleton raw = SmallBody();
  raw.joints[5].name = "spine";
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"joint 5", "'spine'", "repeats joint 1"});
}

TEST(SkeletonValidity, RejectsParentOutOfRange) {
  RawSkeleton raw = SmallBody();
  raw.joints[3].parent = 6;
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'arm_l'", "parent index 6", "out of range"});
  raw.joints[3].parent = -2;  // only kNoParent (-1) means "no parent"
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'arm_l'", "parent index -2"});
}

TEST(SkeletonValidity, RejectsSelfParent) {
  RawSkeleton raw = SmallBody();
  raw.joints[2].parent = 2;
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'neck'", "its own parent"});
}

TEST(SkeletonValidity, RejectsCycleNamingAJointOnIt) {
  // tail hangs below the cycle a <-> b and is listed first; the message must name a or b, not tail.
  RawSkeleton raw;
  raw.joints = {Joint("root", kNoParent), Joint("tail", 2), Joint("a", 3), Joint("b", 2)};
  const Result<Skeleton> s = Skeleton::Build(raw);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  const std::string& m = s.status().message();
  EXPECT_NE(m.find("cycle"), std::string::npos) << m;
  EXPECT_TRUE(m.find("('a') is on") != std::string::npos || m.find("('b') is on") != std::string::npos) << m;
  EXPECT_EQ(m.find("tail"), std::string::npos) << m;
}

TEST(SkeletonValidity, RejectsCycleWithoutAnyRoot) {
  RawSkeleton raw;
  raw.joints = {Joint("x", 2), Joint("y", 0), Joint("z", 1)};
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"cycle", "'x'", "'y'", "'z'"});
}

TEST(SkeletonValidity, RejectsNonFiniteTransforms) {
  {
    RawSkeleton raw = SmallBody();
    raw.joints[2].rest_local.translation.y() = kNaN;
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'neck'", "NaN"});
  }
  {
    RawSkeleton raw = SmallBody();
    raw.joints[1].rest_local.rotation.coeffs()(0) = kNaN;
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'spine'", "NaN"});
  }
  {
    RawSkeleton raw = SmallBody();
    raw.joints[4].rest_local.scale.z() = std::numeric_limits<double>::infinity();
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'hand_l'", "Inf"});
  }
  {
    RawSkeleton raw = SmallBody();
    raw.joints[5].inverse_bind.matrix()(1, 3) = kNaN;
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'leg_l'", "inverse bind"});
  }
}

TEST(SkeletonValidity, RejectsNonUnitQuaternion) {
  RawSkeleton raw = SmallBody();
  raw.joints[3].rest_local.rotation.coeffs() = Eigen::Vector4d(0, 0, 0, 1.01);
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'arm_l'", "unit quaternion"});
  raw.joints[3].rest_local.rotation.coeffs().setZero();
  ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"'arm_l'", "unit quaternion"});
}

TEST(SkeletonValidity, NormalisesNearlyUnitQuaternion) {
  // Within 1e-3 of unit (float round-off in a file) is accepted and stored normalised.
  RawSkeleton raw = SmallBody();
  raw.joints[3].rest_local.rotation = Quaterniond(Eigen::Vector4d(0.6, 0, 0, 0.8) * 1.0005);
  const Result<Skeleton> s = Skeleton::Build(raw);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const Quaterniond q = s->rest_local(s->FindJoint("arm_l")).rotation;
  EXPECT_NEAR(q.norm(), 1.0, 1e-15);
  EXPECT_NEAR(q.x(), 0.6, 1e-15);
}

TEST(SkeletonValidity, RejectsRepeatedSourceIndex) {
  {
    RawSkeleton raw = SmallBody();
    raw.joints[1].source_index = 7;
    raw.joints[4].source_index = 7;
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"source index 7", "repeats"});
  }
  {
    // An explicit source index may also collide with another joint's implicit one (its raw index).
    RawSkeleton raw = SmallBody();
    raw.joints[5].source_index = 0;
    ExpectBuildFails(raw, StatusCode::kInvalidArgument, {"source index 0", "repeats"});
  }
}

// ---------------------------------------------------------------------------------------------------
// Result

TEST(SkeletonResult, OrdersChildrenFirstListDepthFirst) {
  // The small body listed leaves first: hand_l, neck, arm_l, leg_l, spine, hips.
  RawSkeleton raw;
  raw.joints = {Joint("hand_l", 2, {4, 0, 0}), Joint("neck", 4, {2, 0, 0}),  Joint("arm_l", 4, {3, 0, 0}),
                Joint("leg_l", 5, {5, 0, 0}),  Joint("spine", 5, {1, 0, 0}), Joint("hips", kNoParent, {0, 0, 0})};
  const Result<Skeleton> built = Skeleton::Build(raw);
  ASSERT_TRUE(built.ok()) << built.status().ToString();
  const Skeleton& s = *built;
  ExpectDepthFirst(s);
  EXPECT_EQ(s.name(0), "hips");
  EXPECT_EQ(s.parent(0), kNoParent);
  // The hierarchy is kept by name, and every joint keeps its own rest transform and raw index.
  const std::map<std::string, std::string> parent_of = {
      {"hand_l", "arm_l"}, {"neck", "spine"}, {"arm_l", "spine"}, {"leg_l", "hips"}, {"spine", "hips"}};
  for (int j = 1; j < s.num_joints(); ++j) {
    EXPECT_EQ(s.name(s.parent(j)), parent_of.at(s.name(j)));
  }
  for (int j = 0; j < s.num_joints(); ++j) {
    const int r = s.source_index(j);
    ASSERT_GE(r, 0);
    ASSERT_LT(r, 6);
    EXPECT_EQ(raw.joints[r].name, s.name(j));
    EXPECT_EQ(s.rest_local(j).translation, raw.joints[r].rest_local.translation);
  }
}

TEST(SkeletonResult, ShuffledRandomTreesAreDepthFirst) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 20; ++trial) {
    const RawSkeleton raw = ShuffledTree(rng, 40);
    const Result<Skeleton> built = Skeleton::Build(raw);
    ASSERT_TRUE(built.ok()) << built.status().ToString();
    const Skeleton& s = *built;
    ASSERT_EQ(s.num_joints(), 40);
    ExpectDepthFirst(s);
    for (int j = 0; j < s.num_joints(); ++j) {
      const RawJoint& r = raw.joints[s.source_index(j)];
      EXPECT_EQ(r.name, s.name(j));
      const int expected_parent = r.parent == kNoParent ? kNoParent : s.FindJoint(raw.joints[r.parent].name);
      EXPECT_EQ(s.parent(j), expected_parent);
    }
    EXPECT_EQ(s.subtree_end(0), 40);  // one root: its subtree is everything
  }
}

TEST(SkeletonResult, SubtreeEndOfSmallBody) {
  const Result<Skeleton> built = Skeleton::Build(SmallBody());
  ASSERT_TRUE(built.ok());
  const Skeleton& s = *built;
  auto end_of = [&](const char* name) {
    const int j = s.FindJoint(name);
    return s.subtree_end(j) - j - 1;  // number of descendants
  };
  EXPECT_EQ(end_of("hips"), 5);
  EXPECT_EQ(end_of("spine"), 3);
  EXPECT_EQ(end_of("arm_l"), 1);
  EXPECT_EQ(end_of("hand_l"), 0);
  EXPECT_EQ(end_of("neck"), 0);
  EXPECT_EQ(end_of("leg_l"), 0);
  ExpectDepthFirst(s);
}

TEST(SkeletonResult, FindJointAndSource) {
  // glTF-style explicit source indices (node indices with gaps).
  RawSkeleton raw = SmallBody();
  const int nodes[] = {10, 3, 7, 12, 4, 0};
  for (int i = 0; i < 6; ++i) raw.joints[i].source_index = nodes[i];
  const Result<Skeleton> built = Skeleton::Build(raw);
  ASSERT_TRUE(built.ok()) << built.status().ToString();
  const Skeleton& s = *built;
  for (int i = 0; i < 6; ++i) {
    const int j = s.FindJoint(raw.joints[i].name);
    ASSERT_GE(j, 0);
    EXPECT_EQ(s.source_index(j), nodes[i]);
    EXPECT_EQ(s.FindSource(nodes[i]), j);
  }
  EXPECT_EQ(s.FindJoint("missing"), -1);
  EXPECT_EQ(s.FindJoint(""), -1);
  for (int gap : {-1, 1, 2, 5, 11, 13, 1000}) EXPECT_EQ(s.FindSource(gap), -1) << gap;
}

TEST(SkeletonResult, DefaultSourceIndexIsRawIndex) {
  const RawSkeleton raw = SmallBody();
  const Result<Skeleton> built = Skeleton::Build(raw);
  ASSERT_TRUE(built.ok());
  for (int i = 0; i < 6; ++i) {
    const int j = built->FindSource(i);
    ASSERT_GE(j, 0);
    EXPECT_EQ(built->name(j), raw.joints[i].name);
  }
}

TEST(SkeletonResult, ToRawRoundTrip) {
  std::mt19937 rng(7);
  RawSkeleton raw = ShuffledTree(rng, 25, /*roots=*/2);
  for (size_t i = 0; i < raw.joints.size(); ++i) {
    raw.joints[i].inverse_bind.translation() = Vector3d(0.0, static_cast<double>(i), 0.0);
    raw.joints[i].rest_local.rotation = Quaterniond(Eigen::AngleAxisd(0.1 * i, Vector3d::UnitZ()));
    raw.joints[i].source_index = static_cast<int>(100 + 2 * i);
  }
  const Result<Skeleton> first = Skeleton::Build(raw);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const RawSkeleton back = first->ToRaw();
  ASSERT_EQ(back.joints.size(), raw.joints.size());
  const Result<Skeleton> second = Skeleton::Build(back);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  // Already depth-first, so rebuilding keeps every joint where it is.
  for (int j = 0; j < first->num_joints(); ++j) {
    EXPECT_EQ(back.joints[j].name, first->name(j));
    EXPECT_EQ(back.joints[j].parent, first->parent(j));
    EXPECT_EQ(second->name(j), first->name(j));
    EXPECT_EQ(second->parent(j), first->parent(j));
    EXPECT_EQ(second->subtree_end(j), first->subtree_end(j));
    EXPECT_EQ(second->source_index(j), first->source_index(j));
    EXPECT_EQ(second->rest_local(j).translation, first->rest_local(j).translation);
    EXPECT_EQ(second->rest_local(j).rotation.coeffs(), first->rest_local(j).rotation.coeffs());
    EXPECT_EQ(second->inverse_bind(j).matrix(), first->inverse_bind(j).matrix());
    // And each joint still carries its original data.
    const RawJoint& r = raw.joints[(first->source_index(j) - 100) / 2];
    EXPECT_EQ(r.name, first->name(j));
    EXPECT_EQ(first->inverse_bind(j).matrix(), r.inverse_bind.matrix());
  }
}

TEST(SkeletonResult, Forest) {
  // Two trees with their joints interleaved in the raw list.
  RawSkeleton raw;
  raw.joints = {Joint("a_child", 2), Joint("b_root", kNoParent), Joint("a_root", kNoParent),
                Joint("b_child", 1), Joint("a_grandchild", 0), Joint("b_child2", 1)};
  const Result<Skeleton> built = Skeleton::Build(raw);
  ASSERT_TRUE(built.ok()) << built.status().ToString();
  const Skeleton& s = *built;
  ExpectDepthFirst(s);
  std::vector<int> roots;
  for (int j = 0; j < s.num_joints(); ++j) {
    if (s.parent(j) == kNoParent) roots.push_back(j);
  }
  ASSERT_EQ(roots.size(), 2u);
  EXPECT_EQ(roots[0], 0);
  // The first tree ends where the second begins, and the second runs to the end.
  EXPECT_EQ(s.subtree_end(roots[0]), roots[1]);
  EXPECT_EQ(s.subtree_end(roots[1]), s.num_joints());
  EXPECT_EQ(s.parent(s.FindJoint("a_grandchild")), s.FindJoint("a_child"));
  EXPECT_EQ(s.parent(s.FindJoint("b_child2")), s.FindJoint("b_root"));
  EXPECT_EQ(s.subtree_end(s.FindJoint("a_root")) - s.FindJoint("a_root"), 3);
  EXPECT_EQ(s.subtree_end(s.FindJoint("b_root")) - s.FindJoint("b_root"), 3);
}

TEST(SkeletonResult, SpansMatchAccessors) {
  const Result<Skeleton> built = Skeleton::Build(SmallBody());
  ASSERT_TRUE(built.ok());
  const Skeleton& s = *built;
  ASSERT_EQ(static_cast<int>(s.parents().size()), s.num_joints());
  ASSERT_EQ(static_cast<int>(s.rest_locals().size()), s.num_joints());
  ASSERT_EQ(static_cast<int>(s.inverse_binds().size()), s.num_joints());
  for (int j = 0; j < s.num_joints(); ++j) {
    EXPECT_EQ(s.parents()[j], s.parent(j));
    EXPECT_EQ(s.rest_locals()[j].translation, s.rest_local(j).translation);
    EXPECT_EQ(s.inverse_binds()[j].matrix(), s.inverse_bind(j).matrix());
  }
}

}  // namespace
}  // namespace rigsolve
