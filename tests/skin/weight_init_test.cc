// Weight initialisation: bones from the skeleton, nearest / blend / heat weights on a capped cylinder
// around a chain along +Y, robustness of heat (components, degenerate triangles, seams, occlusion), and
// every rejected input.
#include "rigsolve/skin/weight_init.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace rigsolve {
namespace {

using Eigen::Vector3d;

// ---------------------------------------------------------------------------------------------------
// Fixtures, all generated here.

// A chain up +Y with joints at `heights` (scaled by `scale`), bound at rest (inverse bind = inverse rest
// model transform). With `armature`, a non-joint root "armature" with the identity inverse bind comes
// first, as the glTF reader adds one; the chain's joints are then 1, 2, ...
Skeleton Chain(const std::vector<double>& heights, bool armature = false, double scale = 1.0) {
  RawSkeleton raw;
  if (armature) raw.joints.push_back({"armature", kNoParent, Transform<double>::Identity()});
  double previous = 0;
  for (size_t i = 0; i < heights.size(); ++i) {
    RawJoint joint;
    joint.name = "j";
    joint.name += std::to_string(i);
    joint.parent = static_cast<int>(raw.joints.size()) - 1;
    joint.rest_local.translation = Vector3d(0, scale * (heights[i] - previous), 0);
    joint.inverse_bind = Affine3<double>(Eigen::Translation3d(0, -scale * heights[i], 0));
    previous = heights[i];
    raw.joints.push_back(joint);
  }
  Result<Skeleton> s = Skeleton::Build(raw);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? *s : Skeleton();
}

// A capped cylinder of `radius` about the Y axis from y = 0 to `height`, `rings` rings of `segments`
// vertices (ring i at y = height i / (rings - 1)), then a bottom and a top centre. Triangles wind
// counter-clockwise seen from outside.
struct Cylinder {
  int rings = 0, segments = 0;
  Points3d positions;
  std::vector<uint32_t> indices;

  int Vertex(int ring, int segment) const { return ring * segments + (segment % segments); }
  double Height(int ring) const { return positions(Vertex(ring, 0), 1); }
};

Cylinder MakeCylinder(double radius = 0.25, double height = 2.0, int rings = 41, int segments = 24,
                      double scale = 1.0) {
  Cylinder c;
  c.rings = rings;
  c.segments = segments;
  c.positions.resize(rings * segments + 2, 3);
  for (int i = 0; i < rings; ++i) {
    for (int s = 0; s < segments; ++s) {
      const double theta = 2 * M_PI * s / segments;
      c.positions.row(c.Vertex(i, s)) =
          scale * Eigen::RowVector3d(radius * std::cos(theta), height * i / (rings - 1), radius * std::sin(theta));
    }
  }
  const uint32_t bottom = rings * segments, top = bottom + 1;
  c.positions.row(bottom) = Eigen::RowVector3d(0, 0, 0);
  c.positions.row(top) = scale * Eigen::RowVector3d(0, height, 0);
  auto add = [&](int a, int b, int d) {
    c.indices.push_back(a);
    c.indices.push_back(b);
    c.indices.push_back(d);
  };
  for (int i = 0; i + 1 < rings; ++i) {
    for (int s = 0; s < segments; ++s) {
      add(c.Vertex(i, s), c.Vertex(i + 1, s), c.Vertex(i + 1, s + 1));
      add(c.Vertex(i, s), c.Vertex(i + 1, s + 1), c.Vertex(i, s + 1));
    }
  }
  for (int s = 0; s < segments; ++s) {
    add(bottom, c.Vertex(0, s), c.Vertex(0, s + 1));
    add(top, c.Vertex(rings - 1, s + 1), c.Vertex(rings - 1, s));
  }
  return c;
}

// Appends an axis-aligned closed box (8 vertices, 12 outward triangles) to a mesh.
void AppendBox(const Vector3d& lo, const Vector3d& hi, Points3d* positions, std::vector<uint32_t>* indices) {
  const int base = static_cast<int>(positions->rows());
  positions->conservativeResize(base + 8, 3);
  for (int i = 0; i < 8; ++i) {
    positions->row(base + i) =
        Eigen::RowVector3d(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    for (int t : {0, 2}) {
      indices->push_back(base + q[0]);
      indices->push_back(base + q[t == 0 ? 1 : 2]);
      indices->push_back(base + q[t == 0 ? 2 : 3]);
    }
  }
}

// V x num_joints dense weights.
Eigen::MatrixXd Dense(const SkinWeights& w, int num_joints) {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(w.num_vertices(), num_joints);
  for (int v = 0; v < w.num_vertices(); ++v) {
    for (int i = 0; i < w.influences; ++i) d(v, w.joint(v, i)) += w.weight(v, i);
  }
  return d;
}

WeightInitOptions Method(WeightInitMethod method, int k = 4) {
  WeightInitOptions o;
  o.method = method;
  o.max_influences = k;
  return o;
}

SkinWeights Solve(const Skeleton& skeleton, const Points3d& positions, const std::vector<uint32_t>& indices,
                  const WeightInitOptions& options, std::span<const uint8_t> mask = {},
                  WeightInitSummary* summary = nullptr) {
  Result<SkinWeights> w = InitializeSkinWeights(skeleton, mask, positions, indices, options, summary);
  EXPECT_TRUE(w.ok()) << w.status().ToString();
  return w.ok() ? *w : SkinWeights();
}

// Rows sum to one, weights are finite and >= 0, at most k non-zero per row, joints in [0, num_joints).
void ExpectPartitionOfUnity(const SkinWeights& w, int k, int num_joints) {
  ASSERT_EQ(w.influences, k);
  ASSERT_TRUE(w.Validate(num_joints).ok()) << w.Validate(num_joints).ToString();
  for (int v = 0; v < w.num_vertices(); ++v) {
    double sum = 0;
    for (int i = 0; i < k; ++i) {
      EXPECT_GE(w.weight(v, i), 0.0f);
      sum += w.weight(v, i);
    }
    ASSERT_NEAR(sum, 1.0, 1e-5) << "vertex " << v;
  }
}

constexpr WeightInitMethod kAllMethods[] = {WeightInitMethod::kNearest, WeightInitMethod::kBlend,
                                            WeightInitMethod::kHeat};

// ---------------------------------------------------------------------------------------------------
// Bones

TEST(WeightInitResult, BonesRunFromEachJointToItsChildrenAndPastLeaves) {
  const Skeleton s = Chain({0, 1, 2});
  Result<std::vector<BoneSegment>> bones = BindBoneSegments(s, {}, 0.5);
  ASSERT_TRUE(bones.ok()) << bones.status().ToString();
  ASSERT_EQ(bones->size(), 3u);
  EXPECT_EQ((*bones)[0].joint, 0);
  EXPECT_TRUE((*bones)[0].start.isApprox(Vector3d(0, 0, 0)));
  EXPECT_TRUE((*bones)[0].end.isApprox(Vector3d(0, 1, 0)));
  EXPECT_EQ((*bones)[1].joint, 1);
  EXPECT_TRUE((*bones)[1].end.isApprox(Vector3d(0, 2, 0)));
  // The leaf continues its parent bone for half its length.
  EXPECT_EQ((*bones)[2].joint, 2);
  EXPECT_TRUE((*bones)[2].start.isApprox(Vector3d(0, 2, 0)));
  EXPECT_TRUE((*bones)[2].end.isApprox(Vector3d(0, 2.5, 0)));

  Result<std::vector<BoneSegment>> points = BindBoneSegments(s, {}, 0.0);
  ASSERT_TRUE(points.ok());
  EXPECT_EQ((*points)[2].start, (*points)[2].end);
}

TEST(WeightInitResult, BonesComeFromTheInverseBindNotTheRestPose) {
  RawSkeleton raw;
  raw.joints.push_back({"a", kNoParent, Transform<double>::Identity()});
  raw.joints.push_back({"b", 0, {Vector3d(0, 1, 0)}});
  // Bound somewhere else than the rest pose: b at (3, 0, 0) at bind time.
  raw.joints[1].inverse_bind = Affine3<double>(Eigen::Translation3d(-3, 0, 0));
  Result<Skeleton> s = Skeleton::Build(raw);
  ASSERT_TRUE(s.ok());
  Result<std::vector<BoneSegment>> bones = BindBoneSegments(*s, {}, 0.0);
  ASSERT_TRUE(bones.ok());
  EXPECT_TRUE((*bones)[0].end.isApprox(Vector3d(3, 0, 0)));
}

TEST(WeightInitResult, BonesSkipMaskedOutJointsAndBranch) {
  // root -> (x, masked out) -> tip, and root -> side: root owns two segments, x none.
  RawSkeleton raw;
  auto add = [&](const std::string& name, int parent, const Vector3d& bind) {
    RawJoint j;
    j.name = name;
    j.parent = parent;
    j.inverse_bind = Affine3<double>(Eigen::Translation3d(-bind));
    raw.joints.push_back(j);
  };
  add("root", kNoParent, Vector3d(0, 0, 0));
  add("x", 0, Vector3d(0, 5, 5));  // a bogus bind position that must never be read
  add("tip", 1, Vector3d(0, 1, 0));
  add("side", 0, Vector3d(1, 0, 0));
  Result<Skeleton> s = Skeleton::Build(raw);
  ASSERT_TRUE(s.ok());
  const int root = s->FindJoint("root"), tip = s->FindJoint("tip"), side = s->FindJoint("side");
  Result<std::vector<uint8_t>> mask = JointMask(s->num_joints(), std::vector<int>{root, tip, side});
  ASSERT_TRUE(mask.ok());
  Result<std::vector<BoneSegment>> bones = BindBoneSegments(*s, *mask, 0.5);
  ASSERT_TRUE(bones.ok()) << bones.status().ToString();
  int root_segments = 0;
  for (const BoneSegment& b : *bones) {
    EXPECT_NE(b.joint, s->FindJoint("x"));
    if (b.joint == root) {
      ++root_segments;
      EXPECT_TRUE(b.end.isApprox(Vector3d(0, 1, 0)) || b.end.isApprox(Vector3d(1, 0, 0))) << b.end.transpose();
    }
    if (b.joint == tip) {
      EXPECT_TRUE(b.end.isApprox(Vector3d(0, 1.5, 0))) << b.end.transpose();
    }
  }
  EXPECT_EQ(root_segments, 2);
  EXPECT_EQ(bones->size(), 4u);
}

// ---------------------------------------------------------------------------------------------------
// Nearest

TEST(WeightInitResult, NearestGivesEachVertexTheBoneItSitsBeside) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  const SkinWeights w = Solve(s, c.positions, c.indices, Method(WeightInitMethod::kNearest));
  ExpectPartitionOfUnity(w, 4, s.num_joints());
  for (int i = 0; i < c.rings; ++i) {
    const double y = c.Height(i);
    if (std::abs(y - 1) < 0.01 || y > 1.99) continue;  // at a joint two bones tie
    const int expected = y < 1 ? 0 : 1;
    for (int seg = 0; seg < c.segments; ++seg) {
      const int v = c.Vertex(i, seg);
      EXPECT_EQ(w.joint(v, 0), expected) << "y = " << y;
      EXPECT_EQ(w.weight(v, 0), 1.0f);
      for (int k = 1; k < 4; ++k) EXPECT_EQ(w.weight(v, k), 0.0f);
    }
  }
}

TEST(WeightInitResult, NearestNeedsNoTriangles) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  const SkinWeights w = Solve(s, c.positions, {}, Method(WeightInitMethod::kNearest, 1));
  ExpectPartitionOfUnity(w, 1, s.num_joints());
}

// ---------------------------------------------------------------------------------------------------
// Blend

TEST(WeightInitResult, BlendRowsSumToOneWithAtMostKInfluences) {
  const Skeleton s = Chain({0, 0.5, 1, 1.5, 2});
  const Cylinder c = MakeCylinder();
  for (int k = 1; k <= 8; ++k) {
    const SkinWeights w = Solve(s, c.positions, c.indices, Method(WeightInitMethod::kBlend, k));
    ExpectPartitionOfUnity(w, k, s.num_joints());
  }
}

TEST(WeightInitResult, BlendVariesSmoothlyAlongTheCylinder) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  const Eigen::MatrixXd w = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kBlend)), 3);
  // Rings are 0.05 apart (a fifth of the radius): no weight may jump between neighbouring rings.
  double largest_step = 0;
  for (int i = 0; i + 1 < c.rings; ++i) {
    for (int seg = 0; seg < c.segments; ++seg) {
      largest_step = std::max(largest_step,
                              (w.row(c.Vertex(i, seg)) - w.row(c.Vertex(i + 1, seg))).cwiseAbs().maxCoeff());
    }
  }
  EXPECT_LT(largest_step, 0.15);
  // Both bones share the ring at their joint, and each rules away from it.
  EXPECT_NEAR(w(c.Vertex(20, 0), 0), 0.5, 0.05);
  EXPECT_NEAR(w(c.Vertex(20, 0), 1), 0.5, 0.05);
  EXPECT_GT(w(c.Vertex(4, 0), 0), 0.95);
  EXPECT_GT(w(c.Vertex(30, 0), 1), 0.9);
}

// ---------------------------------------------------------------------------------------------------
// Heat

TEST(WeightInitResult, HeatIsNonNegativeAndSumsToOne) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  for (int k : {1, 2, 4, 8}) {
    WeightInitSummary summary;
    const SkinWeights w = Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat, k), {}, &summary);
    ExpectPartitionOfUnity(w, k, s.num_joints());
    EXPECT_EQ(summary.num_components, 1);
    EXPECT_EQ(summary.num_fallback_vertices, 0);
    EXPECT_EQ(summary.num_vertices_without_visible_bone, 0);  // a convex tube sees its axis everywhere
    EXPECT_EQ(summary.num_bones, 3);
    EXPECT_EQ(summary.num_vertices, c.positions.rows());
  }
}

// The largest change of any joint's weight along a mesh edge, per unit of edge length.
double LargestGradient(const Cylinder& c, const Eigen::MatrixXd& w) {
  double largest = 0;
  for (size_t t = 0; t < c.indices.size(); t += 3) {
    for (int e = 0; e < 3; ++e) {
      const int a = c.indices[t + e], b = c.indices[t + (e + 1) % 3];
      const double length = (c.positions.row(a) - c.positions.row(b)).norm();
      largest = std::max(largest, (w.row(a) - w.row(b)).cwiseAbs().maxCoeff() / length);
    }
  }
  return largest;
}

TEST(WeightInitResult, HeatIsSmoothBetweenNeighbours) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  const Eigen::MatrixXd heat = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat)), 3);
  // At most 2.5 per metre: the blend between two bones spreads over about 1.6 radii (0.4 m) or more;
  // neighbouring rings 0.05 m apart differ by at most 0.125. Nearest jumps by 1 across one edge.
  EXPECT_LT(LargestGradient(c, heat), 2.5);
  const Eigen::MatrixXd nearest = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kNearest)), 3);
  EXPECT_GT(LargestGradient(c, nearest), 10.0);
}

TEST(WeightInitResult, HeatIsMonotoneAlongTheAxisNearTheJoint) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  WeightInitOptions options = Method(WeightInitMethod::kHeat);
  options.min_weight = 0;  // pruning would step the weights by up to min_weight
  const Eigen::MatrixXd w = Dense(Solve(s, c.positions, c.indices, options), 3);
  for (int seg = 0; seg < c.segments; ++seg) {
    for (int i = 10; i < 30; ++i) {  // y from 0.5 to 1.5 around the joint at y = 1
      const int a = c.Vertex(i, seg), b = c.Vertex(i + 1, seg);
      EXPECT_LE(w(b, 0), w(a, 0) + 1e-6) << "ring " << i;  // the lower bone fades going up
      EXPECT_GE(w(b, 1), w(a, 1) - 1e-6) << "ring " << i;  // the upper bone grows
    }
  }
  // And the crossing is at the joint.
  EXPECT_NEAR(w(c.Vertex(20, 0), 0), w(c.Vertex(20, 0), 1), 0.1);
}

TEST(WeightInitResult, HeatFarEndOfABoneIsDominatedByIt) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  const Eigen::MatrixXd w = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat)), 3);
  for (int seg = 0; seg < c.segments; ++seg) {
    EXPECT_GT(w(c.Vertex(2, seg), 0), 0.95);   // y = 0.1, the root end of bone 0
    EXPECT_GT(w(c.Vertex(38, seg), 1), 0.75);  // y = 1.9, the tip end of bone 1 (the leaf shares it)
    EXPECT_GT(w(c.Vertex(30, seg), 1), 0.85);  // y = 1.5, bone 1's middle
  }
}

TEST(WeightInitResult, HeatDoesNotDependOnUnits) {
  const Cylinder metres = MakeCylinder();
  const Cylinder centimetres = MakeCylinder(0.25, 2.0, 41, 24, 100.0);
  const SkinWeights a = Solve(Chain({0, 1, 2}), metres.positions, metres.indices, Method(WeightInitMethod::kHeat));
  const SkinWeights b =
      Solve(Chain({0, 1, 2}, false, 100.0), centimetres.positions, centimetres.indices, Method(WeightInitMethod::kHeat));
  EXPECT_LT((Dense(a, 3) - Dense(b, 3)).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(WeightInitResult, HeatWeldsSeamsSoBothSidesMatch) {
  // Split the cylinder along segment 0: the last column of quads uses copies of segment 0's vertices,
  // as a glTF exporter does at a UV seam.
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  Points3d split = c.positions;
  std::vector<uint32_t> indices = c.indices;
  const int base = static_cast<int>(split.rows());
  split.conservativeResize(base + c.rings, 3);
  for (int i = 0; i < c.rings; ++i) split.row(base + i) = c.positions.row(c.Vertex(i, 0));
  for (size_t t = 0; t < indices.size(); t += 3) {
    bool last_column = false;
    for (int e = 0; e < 3; ++e) last_column |= static_cast<int>(indices[t + e]) % c.segments == c.segments - 1 &&
                                               static_cast<int>(indices[t + e]) < c.rings * c.segments;
    if (!last_column) continue;
    for (int e = 0; e < 3; ++e) {
      const int v = indices[t + e];
      if (v < c.rings * c.segments && v % c.segments == 0) indices[t + e] = base + v / c.segments;
    }
  }
  WeightInitSummary summary;
  const Eigen::MatrixXd whole = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat)), 3);
  const Eigen::MatrixXd seam =
      Dense(Solve(s, split, indices, Method(WeightInitMethod::kHeat), {}, &summary), 3);
  EXPECT_EQ(summary.num_welded_vertices, c.rings);
  EXPECT_LT((seam.topRows(whole.rows()) - whole).cwiseAbs().maxCoeff(), 1e-6);
  for (int i = 0; i < c.rings; ++i) EXPECT_EQ(seam.row(base + i), seam.row(c.Vertex(i, 0)));
}

TEST(WeightInitResult, HeatSurvivesComponentsDegenerateTrianglesAndStrayVertices) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  Points3d positions = c.positions;
  std::vector<uint32_t> indices = c.indices;
  // A box off to the side: every ray from it to a bone crosses the cylinder, so it sees no bone.
  AppendBox(Vector3d(1.5, 0.9, -0.1), Vector3d(1.7, 1.1, 0.1), &positions, &indices);
  // A box above the tip: a second component that sees the leaf bone.
  AppendBox(Vector3d(-0.1, 2.2, -0.1), Vector3d(0.1, 2.4, 0.1), &positions, &indices);
  // Degenerate triangles: a repeated index, and three collinear points.
  const int n = static_cast<int>(positions.rows());
  positions.conservativeResize(n + 4, 3);
  positions.row(n) = Eigen::RowVector3d(0.5, 3, 0);
  positions.row(n + 1) = Eigen::RowVector3d(0.6, 3, 0);
  positions.row(n + 2) = Eigen::RowVector3d(0.7, 3, 0);
  positions.row(n + 3) = Eigen::RowVector3d(0.3, 0.5, 0);  // referenced by no triangle
  for (uint32_t v : {0u, 0u, 1u, static_cast<uint32_t>(n), static_cast<uint32_t>(n + 1), static_cast<uint32_t>(n + 2)}) {
    indices.push_back(v);
  }

  WeightInitSummary summary;
  const SkinWeights w = Solve(s, positions, indices, Method(WeightInitMethod::kHeat), {}, &summary);
  ExpectPartitionOfUnity(w, 4, s.num_joints());
  EXPECT_EQ(summary.num_components, 3);
  EXPECT_EQ(summary.num_components_without_visible_bone, 1);
  EXPECT_EQ(summary.num_degenerate_triangles, 2);
  EXPECT_EQ(summary.num_fallback_vertices, 4);  // the three collinear points and the stray vertex
  // The stray vertex and the upper box take their nearest bones.
  const Eigen::MatrixXd dense = Dense(w, 3);
  EXPECT_EQ(dense(n + 3, 0), 1.0);
  EXPECT_GT(dense(c.positions.rows() + 8, 2), 0.99);
  // The cylinder's own weights do not change: components are solved independently.
  const Eigen::MatrixXd alone = Dense(Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat)), 3);
  EXPECT_LT((dense.topRows(alone.rows()) - alone).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(WeightInitResult, HeatWithoutVisibilityStillSumsToOne) {
  const Skeleton s = Chain({0, 1, 2});
  const Cylinder c = MakeCylinder();
  WeightInitOptions options = Method(WeightInitMethod::kHeat);
  options.heat_visibility = false;
  const SkinWeights w = Solve(s, c.positions, c.indices, options);
  ExpectPartitionOfUnity(w, 4, s.num_joints());
  // On a convex tube every bone is visible, so visibility changes nothing.
  const SkinWeights v = Solve(s, c.positions, c.indices, Method(WeightInitMethod::kHeat));
  EXPECT_LT((Dense(w, 3) - Dense(v, 3)).cwiseAbs().maxCoeff(), 1e-6);
}

// ---------------------------------------------------------------------------------------------------
// Every method

TEST(WeightInitResult, MaskedOutJointsGetNoWeight) {
  const Skeleton s = Chain({0, 1, 2}, /*armature=*/true);  // joint 0 is the non-joint root
  const Cylinder c = MakeCylinder();
  Result<std::vector<uint8_t>> mask = JointMask(s.num_joints(), std::vector<int>{1, 2, 3});
  ASSERT_TRUE(mask.ok());
  for (WeightInitMethod m : kAllMethods) {
    WeightInitSummary summary;
    const SkinWeights w = Solve(s, c.positions, c.indices, Method(m), *mask, &summary);
    ExpectPartitionOfUnity(w, 4, s.num_joints());
    EXPECT_EQ(summary.num_weight_joints, 3);
    for (int v = 0; v < w.num_vertices(); ++v) {
      for (int i = 0; i < 4; ++i) {
        if (w.weight(v, i) > 0) {
          EXPECT_NE(w.joint(v, i), 0) << WeightInitMethodName(m) << " vertex " << v;
        }
      }
    }
  }
}

TEST(WeightInitResult, SingleJointTakesEverything) {
  const Skeleton s = Chain({0});
  const Cylinder c = MakeCylinder();
  for (WeightInitMethod m : kAllMethods) {
    const SkinWeights w = Solve(s, c.positions, c.indices, Method(m));
    ExpectPartitionOfUnity(w, 4, 1);
    for (int v = 0; v < w.num_vertices(); ++v) EXPECT_EQ(w.weight(v, 0), 1.0f);
  }
}

TEST(WeightInitResult, MethodNamesRoundTrip) {
  for (WeightInitMethod m : kAllMethods) {
    Result<WeightInitMethod> parsed = ParseWeightInitMethod(WeightInitMethodName(m));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, m);
  }
}

// ---------------------------------------------------------------------------------------------------
// Validity

void ExpectError(const Status& s, StatusCode code, const std::vector<std::string>& parts) {
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), code) << s.ToString();
  for (const std::string& part : parts) {
    EXPECT_NE(s.message().find(part), std::string::npos) << "'" << part << "' not in: " << s.message();
  }
}

Status RunInit(const Skeleton& s, const Points3d& p, const std::vector<uint32_t>& indices,
           const WeightInitOptions& options, std::span<const uint8_t> mask = {}) {
  Result<SkinWeights> w = InitializeSkinWeights(s, mask, p, indices, options);
  return w.ok() ? Status::Ok() : w.status();
}

TEST(WeightInitValidity, OptionsNameTheBadField) {
  EXPECT_TRUE(WeightInitOptions().Validate().ok());
  struct Case {
    WeightInitOptions options;
    std::string field;
  };
  std::vector<Case> cases;
  auto with = [&](auto change, const std::string& field) {
    WeightInitOptions o;
    change(o);
    cases.push_back({o, field});
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  with([](WeightInitOptions& o) { o.max_influences = 0; }, "max_influences");
  with([](WeightInitOptions& o) { o.max_influences = 9; }, "max_influences");
  with([](WeightInitOptions& o) { o.leaf_bone_fraction = -0.1; }, "leaf_bone_fraction");
  with([&](WeightInitOptions& o) { o.leaf_bone_fraction = nan; }, "leaf_bone_fraction");
  with([](WeightInitOptions& o) { o.min_weight = 0.2; }, "min_weight");
  with([&](WeightInitOptions& o) { o.min_weight = nan; }, "min_weight");
  with([](WeightInitOptions& o) { o.blend_power = 0; }, "blend_power");
  with([&](WeightInitOptions& o) { o.blend_power = nan; }, "blend_power");
  with([](WeightInitOptions& o) { o.heat_constant = -1; }, "heat_constant");
  with([](WeightInitOptions& o) { o.heat_constant = std::numeric_limits<double>::infinity(); }, "heat_constant");
  with([](WeightInitOptions& o) { o.method = static_cast<WeightInitMethod>(7); }, "method");
  const Skeleton s = Chain({0, 1});
  const Cylinder c = MakeCylinder();
  for (const Case& k : cases) {
    ExpectError(k.options.Validate(), StatusCode::kInvalidArgument, {k.field});
    ExpectError(RunInit(s, c.positions, c.indices, k.options), StatusCode::kInvalidArgument, {k.field});
  }
}

TEST(WeightInitValidity, RejectsBadMeshes) {
  const Skeleton s = Chain({0, 1});
  const Cylinder c = MakeCylinder();
  for (WeightInitMethod m : kAllMethods) {
    const WeightInitOptions o = Method(m);
    ExpectError(RunInit(s, Points3d(0, 3), {}, o), StatusCode::kInvalidArgument, {"no vertices"});
    Points3d nan = c.positions;
    nan(7, 1) = std::numeric_limits<double>::quiet_NaN();
    ExpectError(RunInit(s, nan, c.indices, o), StatusCode::kInvalidArgument, {"vertex 7", "not finite"});
    Points3d inf = c.positions;
    inf(3, 2) = std::numeric_limits<double>::infinity();
    ExpectError(RunInit(s, inf, c.indices, o), StatusCode::kInvalidArgument, {"vertex 3"});
    std::vector<uint32_t> short_list(c.indices.begin(), c.indices.begin() + 7);
    ExpectError(RunInit(s, c.positions, short_list, o), StatusCode::kInvalidArgument, {"7", "multiple of 3"});
    std::vector<uint32_t> past = c.indices;
    past[7] = static_cast<uint32_t>(c.positions.rows());
    ExpectError(RunInit(s, c.positions, past, o), StatusCode::kOutOfRange, {"triangle 2", "past the mesh"});
  }
  ExpectError(RunInit(s, c.positions, {}, Method(WeightInitMethod::kHeat)), StatusCode::kInvalidArgument,
              {"heat", "triangles"});
  // Repeated indices are only a degenerate triangle, not an error.
  std::vector<uint32_t> repeated = c.indices;
  repeated[1] = repeated[0];
  EXPECT_TRUE(RunInit(s, c.positions, repeated, Method(WeightInitMethod::kHeat)).ok());
}

TEST(WeightInitValidity, RejectsSkeletonsWithoutUsableBones) {
  const Cylinder c = MakeCylinder();
  const WeightInitOptions o;
  ExpectError(RunInit(Skeleton(), c.positions, c.indices, o), StatusCode::kInvalidArgument, {"no joints"});
  const Skeleton s = Chain({0, 1}, /*armature=*/true);
  const std::vector<uint8_t> none(3, 0);
  ExpectError(RunInit(s, c.positions, c.indices, o, none), StatusCode::kInvalidArgument, {"no usable bones"});
  const std::vector<uint8_t> wrong_size(2, 1);
  ExpectError(RunInit(s, c.positions, c.indices, o, wrong_size), StatusCode::kInvalidArgument,
              {"mask has 2 entries", "3"});

  RawSkeleton raw = Chain({0, 1}).ToRaw();
  raw.joints[1].inverse_bind.linear().setZero();
  Result<Skeleton> singular = Skeleton::Build(raw);
  ASSERT_TRUE(singular.ok());
  ExpectError(RunInit(*singular, c.positions, c.indices, o), StatusCode::kInvalidArgument, {"'j1'", "singular"});
  // Masked out, the same joint is not read.
  const std::vector<uint8_t> only_root = {1, 0};
  EXPECT_TRUE(RunInit(*singular, c.positions, c.indices, o, only_root).ok());
}

TEST(WeightInitValidity, JointMaskAndMethodNames) {
  Result<std::vector<uint8_t>> mask = JointMask(3, std::vector<int>{2, 0, 2});
  ASSERT_TRUE(mask.ok());
  EXPECT_EQ(*mask, (std::vector<uint8_t>{1, 0, 1}));
  ExpectError(JointMask(3, std::vector<int>{1, 3}).status(), StatusCode::kOutOfRange, {"joint 3", "entry 1"});
  ExpectError(JointMask(3, std::vector<int>{-1}).status(), StatusCode::kOutOfRange, {"joint -1"});
  ExpectError(JointMask(-1, {}).status(), StatusCode::kInvalidArgument, {"-1"});
  ExpectError(ParseWeightInitMethod("bbw").status(), StatusCode::kInvalidArgument, {"'bbw'", "heat"});
  ExpectError(BindBoneSegments(Chain({0, 1}), {}, -1).status(), StatusCode::kInvalidArgument,
              {"leaf_bone_fraction"});
}

}  // namespace
}  // namespace rigsolve
