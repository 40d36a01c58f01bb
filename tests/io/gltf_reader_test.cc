// glTF reader: results on generated files and on the shared samples, and one case per failure that
// io/gltf.h lists (table-driven), each checked for its code and for a message naming the problem.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <limits>

#include "io/gltf_builder.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/lbs.h"

namespace rigsolve {
namespace {

using testing::GltfBuilder;
using testing::SkinnedTriangle;

Result<GltfDocument> ReadGlb(const GltfBuilder& b) { return ReadGltfFromMemory(b.Glb(), ""); }
Result<GltfDocument> ReadText(const GltfBuilder& b) { return ReadGltfFromMemory(b.GltfBytes(), ""); }

Points3d PoseFirstPrimitive(const GltfDocument& doc, double t) {
  const Skeleton& s = doc.skins[0].skeleton;
  Pose pose = RestPose(s);
  SampleAnimation(doc.animations[0], s, t, &pose);
  std::vector<Affine3<double>> model(s.num_joints()), skin(s.num_joints());
  LocalToModel<double>(s, pose.local, model);
  SkinningMatrices<double>(s, model, skin);
  Points3d out;
  EXPECT_TRUE(SkinLbs(skin, doc.meshes[0].primitives[0].positions, doc.meshes[0].primitives[0].weights, &out).ok());
  return out;
}

TEST(GltfReaderResult, SkinnedTriangleBothForms) {
  for (bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    Result<GltfDocument> doc = binary ? ReadGlb(SkinnedTriangle()) : ReadText(SkinnedTriangle());
    ASSERT_TRUE(doc.ok()) << doc.status().ToString();
    ASSERT_EQ(doc->skins.size(), 1u);
    const Skeleton& s = doc->skins[0].skeleton;
    // The non-joint ancestor is part of the skeleton, ahead of the joints.
    ASSERT_EQ(s.num_joints(), 3);
    EXPECT_EQ(s.name(0), "armature");
    EXPECT_EQ(s.parent(1), 0);
    EXPECT_EQ(s.name(2), "tip");
    EXPECT_EQ(s.source_index(2), 2);
    EXPECT_EQ(doc->skins[0].joint_of_slot, (std::vector<int>{1, 2}));
    EXPECT_TRUE(s.inverse_bind(0).matrix().isApprox(Affine3<double>::Identity().matrix()));
    EXPECT_NEAR(s.inverse_bind(2).translation().y(), -1.0, 1e-7);
    ASSERT_EQ(doc->meshes.size(), 1u);
    const MeshPrimitive& p = doc->meshes[0].primitives[0];
    EXPECT_EQ(p.positions.rows(), 3);
    EXPECT_EQ(p.indices, (std::vector<uint32_t>{0, 1, 2}));
    EXPECT_EQ(p.influence_sets, 1);
    EXPECT_EQ(p.weights.joint(2, 0), 2);  // slot 1 remapped to skeleton joint 2
    ASSERT_EQ(doc->animations.size(), 1u);
    EXPECT_EQ(doc->animations[0].name, "bend");
    EXPECT_EQ(doc->animations[0].channels[0].target, 2);
    EXPECT_DOUBLE_EQ(doc->animations[0].EndTime(), 1.0);

    // Rest pose: the mesh node's translation (5, 5, 5) is ignored, the armature's counts through the IBMs.
    Points3d rest = PoseFirstPrimitive(*doc, -1.0);
    EXPECT_LT((rest - p.positions).cwiseAbs().maxCoeff(), 1e-6);
    // t = 1: the tip turned 90° about z at (0, 1, 1): (0, 2, 1) -> (-1, 1, 1); the half/half vertex
    // (1, 0, 1) -> average of (1, 0, 1) and (1, 2, 1).
    Points3d bent = PoseFirstPrimitive(*doc, 1.0);
    EXPECT_LT((bent.row(2) - Eigen::RowVector3d(-1, 1, 1)).norm(), 1e-6);
    EXPECT_LT((bent.row(1) - Eigen::RowVector3d(1, 1, 1)).norm(), 1e-6);
    // Clamped after the last key.
    EXPECT_LT((PoseFirstPrimitive(*doc, 7.0) - bent).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(GltfReaderResult, DiagnosesNonRootSkinnedMesh) {
  GltfBuilder b = SkinnedTriangle();
  b.j["nodes"][0]["children"] = {1, 3};
  b.j["scenes"][0]["nodes"] = {0};
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  bool found = false;
  for (const Diagnostic& d : doc->diagnostics) found |= d.code == "NODE_SKINNED_MESH_NON_ROOT";
  EXPECT_TRUE(found);
}

TEST(GltfReaderResult, AppliesSparseAccessor) {
  GltfBuilder b = SkinnedTriangle();
  const uint16_t idx[] = {2};
  const float val[] = {7, 8, 9};
  const int iv = b.AddView(idx, sizeof(idx));
  const int vv = b.AddView(val, sizeof(val));
  b.j["accessors"][0]["sparse"] = {{"count", 1}, {"indices", {{"bufferView", iv}, {"componentType", 5123}}},
                                   {"values", {{"bufferView", vv}}}};
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->meshes[0].primitives[0].positions.row(2), Eigen::RowVector3d(7, 8, 9));
  EXPECT_EQ(doc->meshes[0].primitives[0].positions.row(1), Eigen::RowVector3d(1, 0, 1));
}

TEST(GltfReaderResult, DecodesNormalizedWeightsAndCountsUnnormalized) {
  GltfBuilder b = SkinnedTriangle();
  // Unsigned-byte normalized weights; vertex 2 sums to 128/255.
  const int w = b.AddAccessor(std::vector<uint8_t>{255, 0, 0, 0, 128, 127, 0, 0, 128, 0, 0, 0}, 5121, "VEC4", 3, true);
  b.j["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"] = w;
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_NEAR(doc->meshes[0].primitives[0].weights.weight(1, 1), 127.0 / 255.0, 1e-7);
  bool found = false;
  for (const Diagnostic& d : doc->diagnostics) {
    if (d.code == "WEIGHTS_NON_NORMALIZED") {
      found = true;
      EXPECT_NE(d.message.find("1 vertices"), std::string::npos) << d.message;
    }
  }
  EXPECT_TRUE(found);
}

TEST(GltfReaderResult, MergesSecondInfluenceSet) {
  GltfBuilder b = SkinnedTriangle();
  const int j1 = b.AddAccessor(std::vector<uint16_t>(12, 0), 5123, "VEC4", 3);
  const int w1 = b.AddFloats(std::vector<float>(12, 0.0f), "VEC4", 3);
  b.j["meshes"][0]["primitives"][0]["attributes"]["JOINTS_1"] = j1;
  b.j["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_1"] = w1;
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->meshes[0].primitives[0].influence_sets, 2);
  EXPECT_EQ(doc->meshes[0].primitives[0].weights.influences, 8);
}

TEST(GltfReaderResult, CubicSplineAndStepChannels) {
  GltfBuilder b = SkinnedTriangle();
  const int times = b.AddFloats({0, 2}, "SCALAR", 2);
  // in-tangent, value, out-tangent per key: translation x goes 0 -> 1 with zero tangents.
  const int values = b.AddFloats({0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0}, "VEC3", 6);
  b.j["animations"][0]["samplers"].push_back({{"input", times}, {"output", values}, {"interpolation", "CUBICSPLINE"}});
  b.j["animations"][0]["channels"].push_back({{"sampler", 1}, {"target", {{"node", 1}, {"path", "translation"}}}});
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const Skeleton& s = doc->skins[0].skeleton;
  Pose pose = RestPose(s);
  SampleAnimation(doc->animations[0], s, 1.0, &pose);
  EXPECT_NEAR(pose.local[1].translation.x(), 0.5, 1e-7);  // Hermite midpoint with zero tangents
  EXPECT_NEAR(pose.local[1].translation.y(), 1.0, 1e-7);
}

TEST(GltfReaderResult, ConvertsTriangleStrip) {
  GltfBuilder b = SkinnedTriangle();
  b.j["meshes"][0]["primitives"][0]["mode"] = 5;
  b.j["meshes"][0]["primitives"][0].erase("indices");
  Result<GltfDocument> doc = ReadGlb(b);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_EQ(doc->meshes[0].primitives[0].indices, (std::vector<uint32_t>{0, 1, 2}));
}

// One row per failure the header lists: how to break the file, the code, and a word of the message.
struct BadCase {
  const char* name;
  std::function<void(GltfBuilder&)> edit;
  StatusCode code;
  const char* message_part;
};

std::vector<uint8_t> FloatBytes(float f) {
  std::vector<uint8_t> out(4);
  std::memcpy(out.data(), &f, 4);
  return out;
}

void PatchFloat(GltfBuilder& b, int accessor, int element, float value) {
  const auto& view = b.j["bufferViews"][b.j["accessors"][accessor]["bufferView"].get<int>()];
  const size_t at = view["byteOffset"].get<size_t>() + element * 4;
  const auto bytes = FloatBytes(value);
  std::copy(bytes.begin(), bytes.end(), b.bin.begin() + at);
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();

std::vector<BadCase> BadCases() {
  return {
      {"accessor_past_view", [](GltfBuilder& b) { b.j["accessors"][0]["count"] = 4; }, StatusCode::kDataLoss, "past the end of buffer view"},
      {"accessor_offset_past_view", [](GltfBuilder& b) { b.j["accessors"][0]["byteOffset"] = 8; }, StatusCode::kDataLoss, "past the end"},
      {"view_past_buffer", [](GltfBuilder& b) { b.j["bufferViews"][0]["byteLength"] = 100000; }, StatusCode::kDataLoss, "past the end of buffer 0"},
      {"huge_accessor_count", [](GltfBuilder& b) { b.j["accessors"][0]["count"] = 1000000000; }, StatusCode::kInvalidArgument, "exceeds the limit"},
      {"accessor_index_out_of_range", [](GltfBuilder& b) { b.j["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 99; }, StatusCode::kOutOfRange, "accessor index 99"},
      {"joint_index_past_skin", [](GltfBuilder& b) { b.j["accessors"][1]["count"] = 3;
          const int j = b.AddAccessor(std::vector<uint16_t>{0, 0, 0, 0, 5, 0, 0, 0, 1, 0, 0, 0}, 5123, "VEC4", 3);
          b.j["meshes"][0]["primitives"][0]["attributes"]["JOINTS_0"] = j; }, StatusCode::kOutOfRange, "past the skin's 2 joints"},
      {"nan_position", [](GltfBuilder& b) { PatchFloat(b, 0, 4, kNaN); }, StatusCode::kInvalidArgument, "NaN"},
      {"inf_inverse_bind", [](GltfBuilder& b) { PatchFloat(b, 4, 12, std::numeric_limits<float>::infinity()); }, StatusCode::kInvalidArgument, "inverseBindMatrices"},
      {"nan_animation_key", [](GltfBuilder& b) { PatchFloat(b, 6, 5, kNaN); }, StatusCode::kInvalidArgument, "output"},
      {"negative_weight", [](GltfBuilder& b) { PatchFloat(b, 2, 0, -0.5f); }, StatusCode::kInvalidArgument, "negative weight"},
      {"weights_without_joints", [](GltfBuilder& b) { b.j["meshes"][0]["primitives"][0]["attributes"].erase("JOINTS_0"); }, StatusCode::kInvalidArgument, "pairs"},
      {"skinned_without_weights", [](GltfBuilder& b) { auto& a = b.j["meshes"][0]["primitives"][0]["attributes"]; a.erase("JOINTS_0"); a.erase("WEIGHTS_0"); }, StatusCode::kInvalidArgument, "no JOINTS_0"},
      {"no_position", [](GltfBuilder& b) { b.j["meshes"][0]["primitives"][0]["attributes"].erase("POSITION"); }, StatusCode::kInvalidArgument, "POSITION"},
      {"index_past_vertices", [](GltfBuilder& b) { const int i = b.AddAccessor(std::vector<uint16_t>{0, 1, 9, 0}, 5123, "SCALAR", 3);
          b.j["meshes"][0]["primitives"][0]["indices"] = i; }, StatusCode::kOutOfRange, "past the 3 vertices"},
      {"joints_not_one_tree", [](GltfBuilder& b) { b.j["nodes"][1].erase("children"); b.j["scenes"][0]["nodes"] = {0, 2, 3}; }, StatusCode::kInvalidArgument, "not in one tree"},
      {"animation_missing_node", [](GltfBuilder& b) { b.j["animations"][0]["channels"][0]["target"]["node"] = 42; }, StatusCode::kOutOfRange, "missing node 42"},
      {"times_not_increasing", [](GltfBuilder& b) { PatchFloat(b, 5, 1, 0.0f); }, StatusCode::kInvalidArgument, "increasing"},
      {"sampler_count_mismatch", [](GltfBuilder& b) { b.j["accessors"][6]["count"] = 1; }, StatusCode::kInvalidArgument, "values for 2"},
      {"node_cycle", [](GltfBuilder& b) { b.j["nodes"][2]["children"] = {0}; b.j["scenes"][0]["nodes"] = {3}; }, StatusCode::kInvalidArgument, "cycle"},
      {"two_parents", [](GltfBuilder& b) { b.j["nodes"][3]["children"] = {2}; }, StatusCode::kInvalidArgument, "two parents"},
      {"shear_matrix", [](GltfBuilder& b) { b.j["nodes"][1]["matrix"] = {1, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }, StatusCode::kInvalidArgument, "not decomposable"},
      {"non_unit_rotation", [](GltfBuilder& b) { b.j["nodes"][1]["rotation"] = {0, 0, 0, 2}; }, StatusCode::kInvalidArgument, "unit quaternion"},
      {"too_few_inverse_binds", [](GltfBuilder& b) { b.j["accessors"][4]["count"] = 1; }, StatusCode::kInvalidArgument, "inverse bind matrices for 2"},
      {"skin_joint_repeated", [](GltfBuilder& b) { b.j["skins"][0]["joints"] = {1, 1}; }, StatusCode::kInvalidArgument, "twice"},
      {"mesh_out_of_range", [](GltfBuilder& b) { b.j["nodes"][3]["mesh"] = 3; }, StatusCode::kOutOfRange, "mesh 3 is out of range"},
  };
}

TEST(GltfReaderValidity, EveryListedFailure) {
  for (const BadCase& c : BadCases()) {
    SCOPED_TRACE(c.name);
    GltfBuilder b = SkinnedTriangle();
    c.edit(b);
    Result<GltfDocument> doc = ReadGlb(b);
    ASSERT_FALSE(doc.ok());
    EXPECT_EQ(doc.status().code(), c.code) << doc.status().ToString();
    EXPECT_NE(doc.status().message().find(c.message_part), std::string::npos) << doc.status().message();
    EXPECT_FALSE(doc.status().message().empty());
    if (std::getenv("RIGSOLVE_PRINT_MESSAGES")) std::cerr << c.name << ": " << doc.status().ToString() << "\n";
  }
}

TEST(GltfReaderValidity, TruncatedAndCorruptGlb) {
  const std::vector<uint8_t> glb = SkinnedTriangle().Glb();
  for (size_t n : {size_t{0}, size_t{3}, size_t{12}, size_t{19}, size_t{40}, glb.size() / 2, glb.size() - 1}) {
    SCOPED_TRACE(n);
    Result<GltfDocument> doc = ReadGltfFromMemory(std::span<const uint8_t>(glb.data(), n), "");
    ASSERT_FALSE(doc.ok());
    EXPECT_FALSE(doc.status().message().empty());
  }
  std::vector<uint8_t> corrupt = glb;
  corrupt[12] = 0xff;  // JSON chunk length past the file
  corrupt[13] = 0xff;
  EXPECT_EQ(ReadGltfFromMemory(corrupt, "").status().code(), StatusCode::kDataLoss);
  std::vector<uint8_t> version = glb;
  version[4] = 1;
  EXPECT_EQ(ReadGltfFromMemory(version, "").status().code(), StatusCode::kUnimplemented);
}

TEST(GltfReaderValidity, NotGltf) {
  const std::string not_json = "hello";
  const std::string not_gltf = "{\"foo\": 1}";
  const std::string old = "{\"asset\": {\"version\": \"1.0\"}}";
  for (const std::string& s : {not_json, not_gltf, old}) {
    SCOPED_TRACE(s);
    Result<GltfDocument> doc = ReadGltfFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size()), "");
    ASSERT_FALSE(doc.ok());
    EXPECT_FALSE(doc.status().message().empty());
  }
}

TEST(GltfReaderValidity, ExternalBufferWithoutBaseFolder) {
  GltfBuilder b = SkinnedTriangle();
  nlohmann::json j = b.j;
  j["buffers"] = {{{"byteLength", b.bin.size()}, {"uri", "triangle.bin"}}};
  const std::string s = j.dump();
  Result<GltfDocument> doc = ReadGltfFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size()), "");
  ASSERT_FALSE(doc.ok());
  EXPECT_NE(doc.status().message().find("triangle.bin"), std::string::npos) << doc.status().message();
}

TEST(GltfReaderValidity, MissingFileNamesThePath) {
  Result<GltfDocument> doc = ReadGltf("/nonexistent/file.glb");
  ASSERT_FALSE(doc.ok());
  EXPECT_EQ(doc.status().code(), StatusCode::kIoError);
  EXPECT_NE(doc.status().message().find("/nonexistent/file.glb"), std::string::npos);
}

// The shared samples, where present: counts as their README states.
TEST(GltfReaderResult, SharedSamples) {
  const std::filesystem::path root = RIGSOLVE_GLTF_SAMPLES;
  if (!std::filesystem::exists(root / "CesiumMan")) GTEST_SKIP() << "glTF samples not found at " << root;
  struct Expect { const char* file; int joints; int vertices; int unnormalized; };
  for (const Expect& e : {Expect{"SimpleSkin/glTF/SimpleSkin.gltf", 2, 10, 0}, Expect{"RiggedSimple/glTF-Binary/RiggedSimple.glb", 2, 96, 0},
                          Expect{"RiggedFigure/glTF-Binary/RiggedFigure.glb", 19, 370, 31}, Expect{"CesiumMan/glTF-Binary/CesiumMan.glb", 19, 3273, 0},
                          Expect{"CesiumMan/glTF/CesiumMan.gltf", 19, 3273, 0}}) {
    SCOPED_TRACE(e.file);
    Result<GltfDocument> doc = ReadGltf((root / e.file).string());
    ASSERT_TRUE(doc.ok()) << doc.status().ToString();
    ASSERT_EQ(doc->skins.size(), 1u);
    EXPECT_EQ(static_cast<int>(doc->skins[0].joint_of_slot.size()), e.joints);
    int vertices = 0, unnormalized = 0;
    for (const Mesh& m : doc->meshes) {
      for (const MeshPrimitive& p : m.primitives) {
        vertices += static_cast<int>(p.positions.rows());
        unnormalized += p.weights.SumStats(1e-3).num_unnormalized;
      }
    }
    EXPECT_EQ(vertices, e.vertices);
    EXPECT_EQ(unnormalized, e.unnormalized);
    EXPECT_EQ(doc->animations.size(), 1u);
  }
}

}  // namespace
}  // namespace rigsolve
