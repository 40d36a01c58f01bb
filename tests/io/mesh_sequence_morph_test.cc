// Morph targets of GatherSkinnedMeshes (io/mesh_sequence.h SkinnedMeshSet::morph_targets / morph_weights)
// and MorphedRest: every target of every mesh with parts, spread over the gathered rows and zero outside
// its mesh's; the meshes' default weights; the morphed rest against ApplyMorphTargets per primitive.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/sample_character.h"
#include "rigsolve/skin/morph_targets.h"

namespace rigsolve {
namespace {

double MaxAbs(const Points3d& a) { return a.rows() == 0 ? 0.0 : a.cwiseAbs().maxCoeff(); }

// A V x 3 displacement, distinct per vertex and seed.
Points3d Displacement(Eigen::Index rows, double seed) {
  Points3d d(rows, 3);
  for (Eigen::Index v = 0; v < rows; ++v) d.row(v) << std::sin(seed + v), 0.5 * std::cos(seed * v), 0.01 * v - seed;
  return d;
}

// The sample character's body on skin 0 with two targets (0: positions and normals, 1: positions only)
// and weights (0.3, -0.7); then "prop" on skin 0 without targets; "other" on skin 1 with one target;
// "pair" on skin 0, two primitives with one target (positions on both, normals on the second only) and
// weight 0.5.
//   skin 0 parts: body [0, nb), prop [nb, 2 nb), pair/0 [2 nb, 2 nb + 6), pair/1 [2 nb + 6, 3 nb + 6).
GltfDocument MorphDocument() {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 3, .rings_per_bone = 2, .segments = 6});
  EXPECT_TRUE(made.ok()) << made.status().ToString();
  GltfDocument doc = std::move(made).value();
  doc.skins.push_back(doc.skins[0]);
  doc.skins.back().name = "second";
  Mesh& body = doc.meshes[0];
  const MeshPrimitive base = body.primitives[0];
  const Eigen::Index nb = base.positions.rows();
  body.primitives[0].morph_targets.resize(2);
  body.primitives[0].morph_targets[0].positions = Displacement(nb, 1);
  body.primitives[0].morph_targets[0].normals = Displacement(nb, 2);
  body.primitives[0].morph_targets[1].positions = Displacement(nb, 3);
  body.morph_weights = {0.3, -0.7};
  Mesh prop;
  prop.name = "prop";
  prop.skin = 0;
  prop.primitives = {base};
  Mesh other = body;
  other.name = "other";
  other.skin = 1;
  other.primitives[0].morph_targets.resize(1);
  other.morph_weights = {0.9};
  Mesh pair;
  pair.name = "pair";
  pair.skin = 0;
  MeshPrimitive small;
  small.positions = Points3d(6, 3);
  small.positions << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 0, 1, 1;
  small.weights = SkinWeights::Zeros(6, 2);
  for (int v = 0; v < 6; ++v) {
    small.weights.joint(v, 0) = 1;
    small.weights.weight(v, 0) = 1.0f;
  }
  small.morph_targets.resize(1);
  small.morph_targets[0].positions = Displacement(6, 4);
  MeshPrimitive large = base;
  large.morph_targets.resize(1);
  large.morph_targets[0].positions = Displacement(nb, 5);
  large.morph_targets[0].normals = Displacement(nb, 6);
  pair.primitives = {small, large};
  pair.morph_weights = {0.5};
  doc.meshes.push_back(prop);
  doc.meshes.push_back(other);
  doc.meshes.push_back(pair);
  return doc;
}

TEST(GatherSkinnedMeshesMorph, TargetsSpreadOverTheirMeshsRows) {
  const GltfDocument doc = MorphDocument();
  const int nb = static_cast<int>(doc.meshes[0].primitives[0].positions.rows());
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->parts.size(), 4u);
  const int total = 3 * nb + 6;
  ASSERT_EQ(set->rest.rows(), total);
  // body's two targets, then pair's one; prop and other (skin 1) add none.
  ASSERT_EQ(set->morph_targets.size(), 3u);
  EXPECT_EQ(set->morph_weights, (std::vector<double>{0.3, -0.7, 0.5}));
  for (const MorphTarget& t : set->morph_targets) EXPECT_EQ(t.positions.rows(), total);

  const std::vector<MorphTarget>& body = doc.meshes[0].primitives[0].morph_targets;
  const std::vector<MorphTarget>& small = doc.meshes[3].primitives[0].morph_targets;
  const std::vector<MorphTarget>& large = doc.meshes[3].primitives[1].morph_targets;
  // Target 0: body's rows, zero elsewhere; its normals too.
  const MorphTarget& t0 = set->morph_targets[0];
  EXPECT_EQ(t0.positions.topRows(nb), body[0].positions);
  EXPECT_EQ(MaxAbs(t0.positions.bottomRows(total - nb)), 0.0);
  ASSERT_EQ(t0.normals.rows(), total);
  EXPECT_EQ(t0.normals.topRows(nb), body[0].normals);
  EXPECT_EQ(MaxAbs(t0.normals.bottomRows(total - nb)), 0.0);
  // Target 1: positions only.
  const MorphTarget& t1 = set->morph_targets[1];
  EXPECT_EQ(t1.positions.topRows(nb), body[1].positions);
  EXPECT_EQ(MaxAbs(t1.positions.bottomRows(total - nb)), 0.0);
  EXPECT_EQ(t1.normals.rows(), 0);
  // Target 2: pair's two primitives; normals from the second, zero on the first's rows.
  const MorphTarget& t2 = set->morph_targets[2];
  EXPECT_EQ(MaxAbs(t2.positions.topRows(2 * nb)), 0.0);
  EXPECT_EQ(t2.positions.middleRows(2 * nb, 6), small[0].positions);
  EXPECT_EQ(t2.positions.bottomRows(nb), large[0].positions);
  ASSERT_EQ(t2.normals.rows(), total);
  EXPECT_EQ(MaxAbs(t2.normals.topRows(2 * nb + 6)), 0.0);
  EXPECT_EQ(t2.normals.bottomRows(nb), large[0].normals);

  // Skin 1: only "other"'s one target, over its rows alone.
  Result<SkinnedMeshSet> second = GatherSkinnedMeshes(doc, 1);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  ASSERT_EQ(second->morph_targets.size(), 1u);
  EXPECT_EQ(second->morph_weights, (std::vector<double>{0.9}));
  EXPECT_EQ(second->morph_targets[0].positions, body[0].positions);
}

TEST(GatherSkinnedMeshesMorph, MorphedRestAppliesTheDefaultWeightsPerMesh) {
  const GltfDocument doc = MorphDocument();
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  const Points3d morphed = MorphedRest(*set);
  ASSERT_EQ(morphed.rows(), set->rest.rows());
  // Each part is its primitive morphed by its own mesh's weights.
  for (const SkinnedMeshSet::Part& part : set->parts) {
    SCOPED_TRACE("mesh " + std::to_string(part.mesh) + " primitive " + std::to_string(part.primitive));
    const Mesh& mesh = doc.meshes[part.mesh];
    const MeshPrimitive& prim = mesh.primitives[part.primitive];
    Points3d want;
    ASSERT_TRUE(ApplyMorphTargets(prim.positions, prim.morph_targets, mesh.morph_weights, MorphAttribute::kPositions, &want).ok());
    EXPECT_LT(MaxAbs(morphed.middleRows(part.first_vertex, part.num_vertices) - want), 1e-15);
  }
  // The morph shows on body and pair; prop is the rest exactly.
  const int nb = static_cast<int>(doc.meshes[0].primitives[0].positions.rows());
  EXPECT_GT(MaxAbs(morphed.topRows(nb) - set->rest.topRows(nb)), 0.1);
  EXPECT_TRUE(morphed.middleRows(nb, nb) == set->rest.middleRows(nb, nb));
  EXPECT_GT(MaxAbs(morphed.bottomRows(nb + 6) - set->rest.bottomRows(nb + 6)), 0.1);
}

TEST(GatherSkinnedMeshesMorph, NoTargetsOrZeroWeightsGiveTheRest) {
  Result<GltfDocument> plain = MakeSampleCharacter({.num_bones = 3, .rings_per_bone = 2, .segments = 6});
  ASSERT_TRUE(plain.ok());
  Result<SkinnedMeshSet> set = GatherSkinnedMeshes(*plain, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  EXPECT_TRUE(set->morph_targets.empty());
  EXPECT_TRUE(set->morph_weights.empty());
  EXPECT_TRUE(MorphedRest(*set) == set->rest);

  GltfDocument doc = MorphDocument();
  for (Mesh& m : doc.meshes) std::fill(m.morph_weights.begin(), m.morph_weights.end(), 0.0);
  set = GatherSkinnedMeshes(doc, 0);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  EXPECT_EQ(set->morph_targets.size(), 3u);
  EXPECT_EQ(set->morph_weights, (std::vector<double>{0, 0, 0}));
  EXPECT_TRUE(MorphedRest(*set) == set->rest);
}

// Through a file: the document written and read back gathers the same targets (float precision).
TEST(GatherSkinnedMeshesMorph, SameAfterAWriteAndRead) {
  GltfDocument doc = MorphDocument();
  doc.meshes.erase(doc.meshes.begin() + 2);  // "other" (skin 1)
  doc.skins.pop_back();
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(doc);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  Result<GltfDocument> back = ReadGltfFromMemory(*bytes, "");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  Result<SkinnedMeshSet> a = GatherSkinnedMeshes(doc, 0);
  Result<SkinnedMeshSet> b = GatherSkinnedMeshes(*back, 0);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(b->morph_targets.size(), a->morph_targets.size());
  EXPECT_EQ(b->morph_weights, a->morph_weights);
  for (size_t t = 0; t < a->morph_targets.size(); ++t) {
    SCOPED_TRACE("target " + std::to_string(t));
    EXPECT_TRUE(b->morph_targets[t].positions == a->morph_targets[t].positions.cast<float>().cast<double>());
    EXPECT_EQ(b->morph_targets[t].normals.rows(), a->morph_targets[t].normals.rows());
  }
  EXPECT_LT(MaxAbs(MorphedRest(*b) - MorphedRest(*a)), 1e-6);
}

}  // namespace
}  // namespace rigsolve
