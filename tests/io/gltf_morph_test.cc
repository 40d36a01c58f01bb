// glTF morph targets through the reader, the edit writer and the new-file writer (io/gltf.h): the
// targets (POSITION, NORMAL), default weights (node over mesh over zeros), extras.targetNames and
// "weights" animation channels as read from generated files (MorphTriangle(), io/gltf_builder.h); every
// morph failure the reader lists, with a message naming the item; an unchanged document passing through
// the edit with its morph data as it was; edited weights, displacements and animations; and documents
// built in memory written as new files and read back. Every .glb written here also goes to
// RIGSOLVE_TEST_OUTPUT, where the Khronos validator checks it after the tests.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include "io/gltf_builder.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/io/sample_character.h"
#include "rigsolve/skin/morph_targets.h"

namespace rigsolve {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using testing::GltfBuilder;
using testing::MorphFixture;
using testing::MorphTriangle;

constexpr int kMeshNode = MorphFixture::kMeshNode;

std::string OutputPath(const std::string& name) { return (fs::path(RIGSOLVE_TEST_OUTPUT) / name).string(); }

// The JSON chunk of a .glb.
Json GlbJson(const std::vector<uint8_t>& glb) {
  uint32_t length = 0;
  std::memcpy(&length, glb.data() + 12, 4);
  return Json::parse(glb.begin() + 20, glb.begin() + 20 + length);
}

GltfDocument Read(const std::vector<uint8_t>& bytes) {
  Result<GltfDocument> doc = ReadGltfFromMemory(bytes, "");
  EXPECT_TRUE(doc.ok()) << doc.status().ToString();
  return doc.ok() ? std::move(doc).value() : GltfDocument();
}

// Writes `doc` to memory and to RIGSOLVE_TEST_OUTPUT/name (for the validator), checks that both agree
// and that the write succeeded.
std::vector<uint8_t> Write(const GltfDocument& doc, const std::string& name, GltfWriteSummary* summary = nullptr) {
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(doc, {}, summary);
  EXPECT_TRUE(bytes.ok()) << bytes.status().ToString();
  if (!bytes.ok()) return {};
  Status written = WriteGlb(OutputPath(name), doc);
  EXPECT_TRUE(written.ok()) << written.ToString();
  return *bytes;
}

Points3d Rows(const std::vector<float>& v) {
  Points3d p(static_cast<Eigen::Index>(v.size() / 3), 3);
  for (size_t i = 0; i < v.size(); ++i) p(static_cast<Eigen::Index>(i / 3), static_cast<Eigen::Index>(i % 3)) = v[i];
  return p;
}

std::vector<double> Doubles(const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); }

// x rounded to float, as a file stores it.
double AsFloat(double x) { return static_cast<double>(static_cast<float>(x)); }
Points3d AsFloat(const Points3d& p) { return p.cast<float>().cast<double>(); }
std::vector<double> AsFloat(const std::vector<double>& v) {
  std::vector<double> out;
  for (double x : v) out.push_back(AsFloat(x));
  return out;
}

bool SamePoints(const Points3d& a, const Points3d& b) { return a.rows() == b.rows() && (a.rows() == 0 || a == b); }

// The morph data of two documents' meshes (targets, weights, names) and animations (morph channels),
// exactly.
void ExpectSameMorphData(const GltfDocument& a, const GltfDocument& b) {
  ASSERT_EQ(a.meshes.size(), b.meshes.size());
  for (size_t m = 0; m < a.meshes.size(); ++m) {
    SCOPED_TRACE("mesh " + std::to_string(m));
    const Mesh& x = a.meshes[m];
    const Mesh& y = b.meshes[m];
    EXPECT_EQ(x.morph_weights, y.morph_weights);
    EXPECT_EQ(x.morph_target_names, y.morph_target_names);
    ASSERT_EQ(x.primitives.size(), y.primitives.size());
    for (size_t p = 0; p < x.primitives.size(); ++p) {
      ASSERT_EQ(x.primitives[p].morph_targets.size(), y.primitives[p].morph_targets.size());
      for (size_t t = 0; t < x.primitives[p].morph_targets.size(); ++t) {
        SCOPED_TRACE("primitive " + std::to_string(p) + " target " + std::to_string(t));
        EXPECT_TRUE(SamePoints(x.primitives[p].morph_targets[t].positions, y.primitives[p].morph_targets[t].positions));
        EXPECT_TRUE(SamePoints(x.primitives[p].morph_targets[t].normals, y.primitives[p].morph_targets[t].normals));
      }
    }
  }
  ASSERT_EQ(a.animations.size(), b.animations.size());
  for (size_t i = 0; i < a.animations.size(); ++i) {
    SCOPED_TRACE("animation " + std::to_string(i));
    const Animation& x = a.animations[i];
    const Animation& y = b.animations[i];
    EXPECT_EQ(x.name, y.name);
    ASSERT_EQ(x.morph_channels.size(), y.morph_channels.size());
    for (size_t c = 0; c < x.morph_channels.size(); ++c) {
      EXPECT_EQ(x.morph_channels[c].target, y.morph_channels[c].target);
      EXPECT_EQ(x.morph_channels[c].interpolation, y.morph_channels[c].interpolation);
      EXPECT_EQ(x.morph_channels[c].num_weights, y.morph_channels[c].num_weights);
      EXPECT_EQ(x.morph_channels[c].times, y.morph_channels[c].times);
      EXPECT_EQ(x.morph_channels[c].values, y.morph_channels[c].values);
    }
  }
}

bool HasDiagnostic(const GltfDocument& doc, const std::string& code, const std::string& part) {
  for (const Diagnostic& d : doc.diagnostics) {
    if (d.code == code && d.message.find(part) != std::string::npos) return true;
  }
  return false;
}

// The glTF "weights" channels of animation `a` in a file's JSON: (target node, sampler interpolation).
std::vector<std::pair<int, std::string>> WeightsChannels(const Json& json, int a) {
  std::vector<std::pair<int, std::string>> out;
  const Json& anim = json["animations"][a];
  for (const Json& c : anim["channels"]) {
    if (c["target"]["path"] != "weights") continue;
    const Json& s = anim["samplers"][c["sampler"].get<int>()];
    out.emplace_back(c["target"]["node"].get<int>(), s.value("interpolation", "LINEAR"));
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------
// Reader

// The fixture's accessor indices are the ones MorphFixture names, and the fixture is valid glTF (the
// validator sees this copy), so the edit outputs below can be too.
TEST(GltfMorphReadResult, FixtureLayout) {
  const GltfBuilder b = MorphTriangle();
  const Json& targets = b.j["meshes"][0]["primitives"][0]["targets"];
  EXPECT_EQ(targets[0]["POSITION"], MorphFixture::kTarget0Position);
  EXPECT_EQ(targets[0]["NORMAL"], MorphFixture::kTarget0Normal);
  EXPECT_EQ(targets[1]["POSITION"], MorphFixture::kTarget1Position);
  EXPECT_EQ(targets[1]["NORMAL"], MorphFixture::kTarget1Normal);
  EXPECT_EQ(b.j["animations"][0]["samplers"][1]["output"], MorphFixture::kLinearValues);
  EXPECT_EQ(b.j["animations"][1]["samplers"][0]["input"], MorphFixture::kBlinkTimes);
  EXPECT_EQ(b.j["animations"][1]["samplers"][0]["output"], MorphFixture::kCubicValues);
  const std::vector<uint8_t> glb = b.Glb();
  std::FILE* f = std::fopen(OutputPath("morph_fixture_source.glb").c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fwrite(glb.data(), 1, glb.size(), f), glb.size());
  std::fclose(f);
}

TEST(GltfMorphReadResult, TargetsWeightsNamesAndChannelsBothForms) {
  for (bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    const GltfBuilder b = MorphTriangle();
    Result<GltfDocument> doc = ReadGltfFromMemory(binary ? b.Glb() : b.GltfBytes(), "");
    ASSERT_TRUE(doc.ok()) << doc.status().ToString();
    ASSERT_EQ(doc->meshes.size(), 1u);
    const Mesh& mesh = doc->meshes[0];
    EXPECT_EQ(mesh.source_node, kMeshNode);
    ASSERT_EQ(mesh.primitives.size(), 1u);
    const MeshPrimitive& p = mesh.primitives[0];
    EXPECT_EQ(p.normals.rows(), 3);
    ASSERT_EQ(p.morph_targets.size(), 2u);
    EXPECT_EQ(p.morph_targets[0].positions, Rows(MorphFixture::kDp0));
    EXPECT_EQ(p.morph_targets[0].normals, Rows(MorphFixture::kDn0));
    EXPECT_EQ(p.morph_targets[1].positions, Rows(MorphFixture::kDp1));
    EXPECT_EQ(p.morph_targets[1].normals, Rows(MorphFixture::kDn1));
    // The node's weights override the mesh's.
    EXPECT_EQ(mesh.morph_weights, (std::vector<double>{0.75, 0.125}));
    EXPECT_EQ(mesh.morph_target_names, (std::vector<std::string>{"smile", "frown"}));

    ASSERT_EQ(doc->animations.size(), 2u);
    const Animation& bend = doc->animations[0];
    EXPECT_EQ(bend.channels.size(), 1u);  // the rotation channel, as before
    ASSERT_EQ(bend.morph_channels.size(), 1u);
    const MorphWeightChannel& linear = bend.morph_channels[0];
    EXPECT_EQ(linear.target, kMeshNode);
    EXPECT_EQ(linear.interpolation, Interpolation::kLinear);
    EXPECT_EQ(linear.num_weights, 2);
    EXPECT_EQ(linear.times, (std::vector<double>{0, 1}));
    EXPECT_EQ(linear.values, Doubles(MorphFixture::kLinearWeights));
    const Animation& blink = doc->animations[1];
    EXPECT_EQ(blink.name, "blink");
    EXPECT_TRUE(blink.channels.empty());
    ASSERT_EQ(blink.morph_channels.size(), 1u);
    const MorphWeightChannel& cubic = blink.morph_channels[0];
    EXPECT_EQ(cubic.target, kMeshNode);
    EXPECT_EQ(cubic.interpolation, Interpolation::kCubicSpline);
    EXPECT_EQ(cubic.num_weights, 2);
    EXPECT_EQ(cubic.times, (std::vector<double>{0, 2}));
    EXPECT_EQ(cubic.values, Doubles(MorphFixture::kCubicWeights));
    EXPECT_EQ(blink.StartTime(), 0.0);
    EXPECT_EQ(blink.EndTime(), 2.0);
    for (const Diagnostic& d : doc->diagnostics) EXPECT_NE(d.code, "MORPH_WEIGHTS_SKIPPED") << d.message;
  }
}

TEST(GltfMorphReadResult, SampledWeightsMatchHandComputedValues) {
  const GltfDocument doc = Read(MorphTriangle().Glb());
  ASSERT_EQ(doc.animations.size(), 2u);
  const int node = doc.meshes[0].source_node;
  std::vector<double> w = doc.meshes[0].morph_weights;
  // LINEAR, halfway: (0, 0) -> (1, 0.5).
  ASSERT_TRUE(SampleMorphWeights(doc.animations[0], node, 0.5, w));
  EXPECT_NEAR(w[0], 0.5, 1e-15);
  EXPECT_NEAR(w[1], 0.25, 1e-15);
  // CUBICSPLINE at t = 1 (s = 0.5 of a 2 s interval): h = (0.5, 0.125, 0.5, -0.125),
  //   w0 = 0.125 * 2 * 1 + 0.5 * 1 - 0.125 * 2 * 0.5 = 0.625;  w1 = 0.5 * 1 + 0.125 * 2 * -0.5 = 0.375.
  ASSERT_TRUE(SampleMorphWeights(doc.animations[1], node, 1.0, w));
  EXPECT_NEAR(w[0], 0.625, 1e-15);
  EXPECT_NEAR(w[1], 0.375, 1e-15);
  ASSERT_TRUE(SampleMorphWeights(doc.animations[1], node, 5.0, w));  // held after the last key
  EXPECT_EQ(w, (std::vector<double>{1, 0}));
}

TEST(GltfMorphReadResult, DefaultWeightsNodeOverMeshOverZeros) {
  GltfBuilder b = MorphTriangle();
  b.j["nodes"][kMeshNode].erase("weights");
  EXPECT_EQ(Read(b.Glb()).meshes[0].morph_weights, (std::vector<double>{0.25, 0.5}));
  b.j["meshes"][0].erase("weights");
  EXPECT_EQ(Read(b.Glb()).meshes[0].morph_weights, (std::vector<double>{0, 0}));
  // Node weights without mesh weights.
  b.j["nodes"][kMeshNode]["weights"] = {-1.5, 2};
  EXPECT_EQ(Read(b.Glb()).meshes[0].morph_weights, (std::vector<double>{-1.5, 2}));
  // No targetNames: no names.
  b.j["meshes"][0].erase("extras");
  EXPECT_TRUE(Read(b.Glb()).meshes[0].morph_target_names.empty());
}

TEST(GltfMorphReadResult, TargetWithPositionsOnlyAndMeshWithoutTargets) {
  GltfBuilder b = MorphTriangle();
  b.j["meshes"][0]["primitives"][0]["targets"][1].erase("NORMAL");
  GltfDocument doc = Read(b.Glb());
  ASSERT_EQ(doc.meshes[0].primitives[0].morph_targets.size(), 2u);
  EXPECT_EQ(doc.meshes[0].primitives[0].morph_targets[1].positions, Rows(MorphFixture::kDp1));
  EXPECT_EQ(doc.meshes[0].primitives[0].morph_targets[1].normals.rows(), 0);
  // The plain SkinnedTriangle: no targets, no weights, no morph channels.
  doc = Read(testing::SkinnedTriangle().Glb());
  EXPECT_TRUE(doc.meshes[0].primitives[0].morph_targets.empty());
  EXPECT_TRUE(doc.meshes[0].morph_weights.empty());
  EXPECT_TRUE(doc.meshes[0].morph_target_names.empty());
  EXPECT_TRUE(doc.animations[0].morph_channels.empty());
}

// A sparse target without a buffer view (zeros but for the listed vertices), as exporters often write
// morph targets.
TEST(GltfMorphReadResult, SparseTargetWithoutABufferView) {
  GltfBuilder b = MorphTriangle();
  const uint16_t idx[] = {1};
  const float val[] = {0.5f, -2, 4};
  const int iv = b.AddView(idx, sizeof(idx));
  const int vv = b.AddView(val, sizeof(val));
  Json& a = b.j["accessors"][MorphFixture::kTarget1Position];
  a.erase("bufferView");
  a["sparse"] = {{"count", 1}, {"indices", {{"bufferView", iv}, {"componentType", 5123}}}, {"values", {{"bufferView", vv}}}};
  a["min"] = {0, -2, 0};
  a["max"] = {0.5, 0, 4};
  const GltfDocument doc = Read(b.Glb());
  ASSERT_EQ(doc.meshes.size(), 1u);
  EXPECT_EQ(doc.meshes[0].primitives[0].morph_targets[1].positions, Rows({0, 0, 0, 0.5f, -2, 4, 0, 0, 0}));
  // Edited, it is written dense: the old sparse block must not come back.
  GltfDocument edited = doc;
  edited.meshes[0].primitives[0].morph_targets[1].positions.row(2) << 1, 1, 1;
  const GltfDocument back = Read(Write(edited, "morph_edit_sparse_target.glb"));
  ExpectSameMorphData(edited, back);
}

TEST(GltfMorphReadResult, WeightsChannelOfANodeWithoutTargetsIsSkipped) {
  GltfBuilder b = MorphTriangle();
  // A second weights channel, on joint node 1 ('root'), which has no mesh.
  b.j["animations"][0]["channels"].push_back({{"sampler", 1}, {"target", {{"node", 1}, {"path", "weights"}}}});
  const GltfDocument doc = Read(b.Glb());
  EXPECT_TRUE(HasDiagnostic(doc, "MORPH_WEIGHTS_SKIPPED", "node 1 ('root')")) << "no diagnostic naming node 1";
  ASSERT_EQ(doc.animations.size(), 2u);
  EXPECT_EQ(doc.animations[0].channels.size(), 1u);
  ASSERT_EQ(doc.animations[0].morph_channels.size(), 1u);  // the mesh node's, still read
  EXPECT_EQ(doc.animations[0].morph_channels[0].target, kMeshNode);
}

TEST(GltfMorphReadResult, WeightsWithoutTargetsAreDiagnosed) {
  GltfBuilder b = MorphTriangle();
  b.j["meshes"][0]["primitives"][0].erase("targets");
  const GltfDocument doc = Read(b.Glb());
  EXPECT_TRUE(doc.meshes[0].morph_weights.empty());
  EXPECT_TRUE(HasDiagnostic(doc, "MORPH_WEIGHTS_WITHOUT_TARGETS", "node 3 ('mesh')"));
  // Its weights channels now target a node without targets: skipped, one diagnostic each.
  EXPECT_TRUE(HasDiagnostic(doc, "MORPH_WEIGHTS_SKIPPED", "animation 0 ('bend')"));
  EXPECT_TRUE(HasDiagnostic(doc, "MORPH_WEIGHTS_SKIPPED", "animation 1 ('blink')"));
  for (const Animation& a : doc.animations) EXPECT_TRUE(a.morph_channels.empty());
}

// One row per morph failure the header lists: how to break the fixture, the code, and the words of the
// message that name the item.
struct BadMorph {
  const char* name;
  std::function<void(GltfBuilder&)> edit;
  StatusCode code;
  std::vector<std::string> parts;
};

void PatchFloat(GltfBuilder& b, int accessor, int element, float value) {
  const auto& view = b.j["bufferViews"][b.j["accessors"][accessor]["bufferView"].get<int>()];
  std::memcpy(b.bin.data() + view["byteOffset"].get<size_t>() + element * 4, &value, 4);
}

TEST(GltfMorphReadValidity, EveryListedFailure) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<BadMorph> cases = {
      {"primitives_differ_in_target_count",
       [](GltfBuilder& b) {
         Json second = b.j["meshes"][0]["primitives"][0];
         second["targets"].erase(1);
         b.j["meshes"][0]["primitives"].push_back(second);
       },
       StatusCode::kInvalidArgument, {"mesh 0", "primitive 1 has 1 morph targets, primitive 0 has 2"}},
      {"node_weights_count", [](GltfBuilder& b) { b.j["nodes"][kMeshNode]["weights"] = {0.5, 0.5, 0.5}; },
       StatusCode::kInvalidArgument, {"node 3 ('mesh')", "3 weights for 2 morph targets"}},
      {"mesh_weights_count",
       [](GltfBuilder& b) {
         b.j["nodes"][kMeshNode].erase("weights");
         b.j["meshes"][0]["weights"] = {0.5};
       },
       StatusCode::kInvalidArgument, {"mesh 0", "1 weights for 2 morph targets"}},
      {"target_position_vertex_count", [](GltfBuilder& b) { b.j["accessors"][MorphFixture::kTarget1Position]["count"] = 2; },
       StatusCode::kInvalidArgument, {"morph target 1 POSITION", "2 elements, but POSITION has 3"}},
      {"target_normal_vertex_count", [](GltfBuilder& b) { b.j["accessors"][MorphFixture::kTarget0Normal]["count"] = 2; },
       StatusCode::kInvalidArgument, {"morph target 0 NORMAL", "2 elements"}},
      {"nan_displacement", [&](GltfBuilder& b) { PatchFloat(b, MorphFixture::kTarget0Position, 4, nan); }, StatusCode::kInvalidArgument,
       {"morph target 0 POSITION", "NaN"}},
      {"linear_weight_value_count", [](GltfBuilder& b) { b.j["accessors"][MorphFixture::kLinearValues]["count"] = 3; },
       StatusCode::kInvalidArgument, {"animation 'bend' morph weight channel 0", "3 values for 2 LINEAR keys of 2 weights"}},
      {"cubic_weight_value_count", [](GltfBuilder& b) { b.j["accessors"][MorphFixture::kCubicValues]["count"] = 4; },
       StatusCode::kInvalidArgument, {"animation 'blink' morph weight channel 0", "(expected 12)"}},
      {"weight_key_times_not_increasing", [](GltfBuilder& b) { PatchFloat(b, MorphFixture::kBlinkTimes, 1, 0.0f); },
       StatusCode::kInvalidArgument, {"blink", "increasing"}},
      {"nan_weight_value", [&](GltfBuilder& b) { PatchFloat(b, MorphFixture::kCubicValues, 5, nan); }, StatusCode::kInvalidArgument,
       {"animation 1 ('blink')", "output"}},
  };
  for (const BadMorph& c : cases) {
    SCOPED_TRACE(c.name);
    GltfBuilder b = MorphTriangle();
    c.edit(b);
    Result<GltfDocument> doc = ReadGltfFromMemory(b.Glb(), "");
    ASSERT_FALSE(doc.ok()) << "accepted";
    EXPECT_EQ(doc.status().code(), c.code) << doc.status().ToString();
    for (const std::string& part : c.parts) {
      EXPECT_NE(doc.status().message().find(part), std::string::npos) << "'" << part << "' not in: " << doc.status().message();
    }
    if (std::getenv("RIGSOLVE_PRINT_MESSAGES")) std::cerr << c.name << ": " << doc.status().ToString() << "\n";
  }
}

// ---------------------------------------------------------------------------------------------------
// Edit writer (documents read from a file)

TEST(GltfMorphEditResult, UnchangedDocumentPassesThrough) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  const GltfDocument doc = Read(file);
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_unchanged.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  const Json in = GlbJson(file), json = GlbJson(out);
  EXPECT_EQ(json["meshes"], in["meshes"]);  // targets, weights, extras
  EXPECT_EQ(json["nodes"], in["nodes"]);    // the node's weights
  EXPECT_EQ(json["animations"], in["animations"]);
  EXPECT_EQ(json["accessors"], in["accessors"]);
  ExpectSameMorphData(doc, Read(out));
}

TEST(GltfMorphEditResult, ChangedWeightsBecomeTheNodesWeights) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  GltfDocument doc = Read(file);
  doc.meshes[0].morph_weights = {0.5, -0.25};
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_weights.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  const Json in = GlbJson(file), json = GlbJson(out);
  EXPECT_EQ(json["nodes"][kMeshNode]["weights"], Json({0.5, -0.25}));
  EXPECT_EQ(json["meshes"][0]["weights"], in["meshes"][0]["weights"]);  // other nodes may show the mesh
  EXPECT_EQ(json["meshes"][0]["primitives"], in["meshes"][0]["primitives"]);
  const GltfDocument back = Read(out);
  EXPECT_EQ(back.meshes[0].morph_weights, (std::vector<double>{0.5, -0.25}));
  ExpectSameMorphData(doc, back);
}

TEST(GltfMorphEditResult, ChangedWeightsOfAMeshWithoutNodeWeights) {
  GltfBuilder b = MorphTriangle();
  b.j["nodes"][kMeshNode].erase("weights");
  const std::vector<uint8_t> file = b.Glb();
  // Unchanged: the node gains no weights.
  GltfDocument doc = Read(file);
  EXPECT_FALSE(GlbJson(Write(doc, "morph_edit_mesh_weights_unchanged.glb"))["nodes"][kMeshNode].contains("weights"));
  doc.meshes[0].morph_weights = {1, 0};
  const Json json = GlbJson(Write(doc, "morph_edit_mesh_weights.glb"));
  EXPECT_EQ(json["nodes"][kMeshNode]["weights"], Json({1, 0}));
  EXPECT_EQ(json["meshes"][0]["weights"], Json({0.25, 0.5}));
}

TEST(GltfMorphEditResult, ChangedDisplacementsAreWritten) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  GltfDocument doc = Read(file);
  MeshPrimitive& p = doc.meshes[0].primitives[0];
  p.morph_targets[1].positions.row(2) << 0.5, -0.5, 2.0;  // a new max in x and z, a new min in y
  p.morph_targets[0].normals.row(1) << -0.25, 0, 0.0625;
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_displacements.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  const GltfDocument back = Read(out);
  ExpectSameMorphData(doc, back);
  EXPECT_EQ(back.meshes[0].primitives[0].positions, doc.meshes[0].primitives[0].positions);
  // The edited POSITION displacement's min / max follow its values (glTF requires them).
  const Json json = GlbJson(out);
  const Json& accessor = json["accessors"][json["meshes"][0]["primitives"][0]["targets"][1]["POSITION"].get<int>()];
  const Points3d& d = p.morph_targets[1].positions;
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(accessor["min"][c].get<double>(), d.col(c).minCoeff()) << c;
    EXPECT_EQ(accessor["max"][c].get<double>(), d.col(c).maxCoeff()) << c;
  }
  // The animations did not change: they pass through as they were.
  EXPECT_EQ(json["animations"], GlbJson(file)["animations"]);
}

TEST(GltfMorphEditResult, RemovedDisplacementMorphsAsZero) {
  GltfDocument doc = Read(MorphTriangle().Glb());
  doc.meshes[0].primitives[0].morph_targets[0].normals = Points3d();
  const GltfDocument back = Read(Write(doc, "morph_edit_removed_normals.glb"));
  ASSERT_EQ(back.meshes[0].primitives[0].morph_targets.size(), 2u);
  // Written as absent or as zeros: either morphs the normals as the document says.
  const MeshPrimitive& p = doc.meshes[0].primitives[0];
  const MeshPrimitive& q = back.meshes[0].primitives[0];
  const std::vector<double> w = {0.5, 0.75};
  Points3d want, got;
  ASSERT_TRUE(ApplyMorphTargets(p.normals, p.morph_targets, w, MorphAttribute::kNormals, &want).ok());
  ASSERT_TRUE(ApplyMorphTargets(q.normals, q.morph_targets, w, MorphAttribute::kNormals, &got).ok());
  EXPECT_EQ(got, want);
  EXPECT_EQ(q.morph_targets[0].positions, p.morph_targets[0].positions);
  EXPECT_EQ(q.morph_targets[1].normals, p.morph_targets[1].normals);
}

TEST(GltfMorphEditResult, AChangedJointAnimationKeepsItsMorphChannel) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  const GltfDocument read = Read(file);
  GltfDocument doc = read;
  AnimationChannel& rotation = doc.animations[0].channels[0];
  rotation.values[1] = Eigen::Vector4d(0, 0.6, 0, 0.8);  // another key rotation
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_joint_animation.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  EXPECT_NE(GlbJson(out)["animations"][0], GlbJson(file)["animations"][0]);  // written anew
  EXPECT_EQ(WeightsChannels(GlbJson(out), 0), (std::vector<std::pair<int, std::string>>{{kMeshNode, "LINEAR"}}));
  const GltfDocument back = Read(out);
  ExpectSameMorphData(read, back);
  ASSERT_EQ(back.animations[0].channels.size(), 1u);
  for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(back.animations[0].channels[0].values[1][i], rotation.values[1][i]);
}

TEST(GltfMorphEditResult, ChangedAndAddedMorphChannelsAreWritten) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  GltfDocument doc = Read(file);
  doc.animations[1].morph_channels[0].values[4] = 0.75;  // blink: key 1's value of weight 0
  Animation added;
  added.name = "added";
  MorphWeightChannel c;
  c.target = kMeshNode;
  c.interpolation = Interpolation::kStep;
  c.times = {0.5, 1.5, 2.5};
  c.num_weights = 2;
  c.values = {0, 1, 0.25, 0.5, 1, 0};
  added.morph_channels.push_back(c);
  doc.animations.push_back(added);
  const std::vector<uint8_t> out = Write(doc, "morph_edit_morph_channels.glb");
  ASSERT_FALSE(out.empty());
  const Json json = GlbJson(out);
  EXPECT_EQ(json["animations"][0], GlbJson(file)["animations"][0]);  // unchanged: as it was
  EXPECT_EQ(WeightsChannels(json, 1), (std::vector<std::pair<int, std::string>>{{kMeshNode, "CUBICSPLINE"}}));
  EXPECT_EQ(WeightsChannels(json, 2), (std::vector<std::pair<int, std::string>>{{kMeshNode, "STEP"}}));
  ExpectSameMorphData(doc, Read(out));
}

TEST(GltfMorphEditResult, AnotherTargetCountWritesANewFile) {
  GltfDocument doc = Read(MorphTriangle().Glb());
  Mesh& mesh = doc.meshes[0];
  MorphTarget third;
  third.positions = Rows({0, 0, 1, 0, 0, 2, 0, 0, 3});
  mesh.primitives[0].morph_targets.push_back(third);
  mesh.morph_weights.push_back(0.5);
  mesh.morph_target_names.push_back("gasp");
  // The morph channels have two weights per key; give them a third.
  for (Animation& a : doc.animations) {
    for (MorphWeightChannel& c : a.morph_channels) {
      std::vector<double> values;
      for (size_t k = 0; k < c.values.size(); k += 2) values.insert(values.end(), {c.values[k], c.values[k + 1], 0.125});
      c.values = values;
      c.num_weights = 3;
    }
  }
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_target_count.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_FALSE(summary.edited_source);
  ASSERT_EQ(summary.losses.size(), 1u);
  EXPECT_EQ(summary.losses[0].code, "SOURCE_NOT_EDITED");
  EXPECT_NE(summary.losses[0].message.find("mesh 'mesh' primitive 0 has another number of morph targets"), std::string::npos)
      << summary.losses[0].message;
  GltfDocument back = Read(out);
  // The new file's nodes are numbered anew: compare the morph channels by the mesh they drive.
  ASSERT_EQ(back.meshes.size(), 1u);
  for (Animation& a : back.animations) {
    for (MorphWeightChannel& c : a.morph_channels) {
      EXPECT_EQ(c.target, back.meshes[0].source_node);
      c.target = kMeshNode;
    }
  }
  ExpectSameMorphData(doc, back);
}

// The loss report of a document written as a new file names what the new file lacks. The new-file
// writer writes POSITION and NORMAL morph targets, so they are not lost.
TEST(GltfMorphEditResult, NewFileFallbackDoesNotReportWrittenMorphTargetsAsLost) {
  GltfDocument doc = Read(MorphTriangle().Glb());
  doc.meshes[0].primitives[0].morph_targets.pop_back();
  doc.meshes[0].morph_weights.pop_back();
  doc.meshes[0].morph_target_names.pop_back();
  doc.animations.clear();
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_fallback_losses.glb", &summary);
  ASSERT_FALSE(out.empty());
  ASSERT_FALSE(summary.edited_source);
  ASSERT_EQ(Read(out).meshes[0].primitives[0].morph_targets.size(), 1u);  // written
  // The reason may name the targets; the list of what is lost (after "not carried") must not.
  for (const Diagnostic& loss : summary.losses) {
    const size_t lost = loss.message.find("not carried");
    if (lost != std::string::npos) {
      EXPECT_EQ(loss.message.find("morph targets", lost), std::string::npos) << loss.code << ": " << loss.message;
    }
  }
}

// Two nodes show the fixture's mesh: editing one instance's targets and weights leaves the other's as
// it was (the mesh is copied, the accessors it shares are not overwritten).
TEST(GltfMorphEditResult, OneInstanceOfASharedMeshIsEdited) {
  GltfBuilder b = MorphTriangle();
  Json second = b.j["nodes"][kMeshNode];
  second["name"] = "second";
  second.erase("weights");  // shows the mesh's weights (0.25, 0.5)
  b.j["nodes"].push_back(second);
  b.j["scenes"][0]["nodes"].push_back(b.j["nodes"].size() - 1);
  const GltfDocument read = Read(b.Glb());
  ASSERT_EQ(read.meshes.size(), 2u);
  EXPECT_EQ(read.meshes[1].morph_weights, (std::vector<double>{0.25, 0.5}));
  GltfDocument doc = read;
  doc.meshes[1].primitives[0].morph_targets[0].positions.row(0) << 0, 0, 4;
  doc.meshes[1].morph_weights = {1, 1};
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_edit_instance.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_TRUE(summary.edited_source);
  const GltfDocument back = Read(out);
  ASSERT_EQ(back.meshes.size(), 2u);
  EXPECT_EQ(back.meshes[0].primitives[0].morph_targets[0].positions, Rows(MorphFixture::kDp0));
  EXPECT_EQ(back.meshes[0].morph_weights, (std::vector<double>{0.75, 0.125}));
  EXPECT_EQ(back.meshes[1].primitives[0].morph_targets[0].positions, doc.meshes[1].primitives[0].morph_targets[0].positions);
  EXPECT_EQ(back.meshes[1].morph_weights, (std::vector<double>{1, 1}));
  ExpectSameMorphData(doc, back);
}

// Two targets share one NORMAL accessor (exporters share a zero accessor so): editing one target's
// normals leaves the other's as it was.
TEST(GltfMorphEditResult, AnAccessorSharedByTwoTargetsIsNotOverwritten) {
  GltfBuilder b = MorphTriangle();
  b.j["meshes"][0]["primitives"][0]["targets"][1]["NORMAL"] = b.j["meshes"][0]["primitives"][0]["targets"][0]["NORMAL"];
  GltfDocument doc = Read(b.Glb());
  ASSERT_EQ(doc.meshes[0].primitives[0].morph_targets[1].normals, Rows(MorphFixture::kDn0));
  doc.meshes[0].primitives[0].morph_targets[1].normals.row(0) << 0, 0, -1;
  const GltfDocument back = Read(Write(doc, "morph_edit_shared_accessor.glb"));
  EXPECT_EQ(back.meshes[0].primitives[0].morph_targets[0].normals, Rows(MorphFixture::kDn0));
  ExpectSameMorphData(doc, back);
}

// A skinned mesh made static (mesh.skin = -1: the edit bakes it onto a new node, as `pose` output is)
// keeps its weights channels on the node that now shows its morph targets. glTF forbids a weights
// channel on a node without them (validator: ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS), and the
// reader skips such a channel.
TEST(GltfMorphEditResult, ABakedMeshKeepsItsWeightsChannels) {
  for (bool animation_changed : {false, true}) {
    SCOPED_TRACE(animation_changed ? "animation changed" : "animations as read");
    GltfDocument doc = Read(MorphTriangle().Glb());
    for (MeshPrimitive& p : doc.meshes[0].primitives) p.weights = SkinWeights();
    doc.meshes[0].skin = -1;
    if (animation_changed) doc.animations[0].channels[0].values[1] = Eigen::Vector4d(0, 0.6, 0, 0.8);
    Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc);
    if (!out.ok()) {  // not ASSERT: the other case still runs
      ADD_FAILURE() << out.status().ToString();
      continue;
    }
    const Json json = GlbJson(*out);
    for (size_t a = 0; a < json["animations"].size(); ++a) {
      for (const auto& [node, interpolation] : WeightsChannels(json, static_cast<int>(a))) {
        const Json& n = json["nodes"][node];
        if (!n.contains("mesh")) {
          ADD_FAILURE() << "animation " << a << ": a weights channel on node " << node << ", which shows no mesh: " << n.dump();
          continue;
        }
        EXPECT_EQ(json["meshes"][n["mesh"].get<int>()]["primitives"][0]["targets"].size(), 2u);
      }
    }
    const GltfDocument back = Read(*out);
    for (const Diagnostic& d : back.diagnostics) EXPECT_NE(d.code, "MORPH_WEIGHTS_SKIPPED") << d.message;
    EXPECT_EQ(back.animations.size(), 2u);
    for (const Animation& a : back.animations) EXPECT_EQ(a.morph_channels.size(), 1u) << a.name;
  }
}

TEST(GltfMorphEditValidity, BadMorphEditsFailNamingTheItem) {
  const std::vector<uint8_t> file = MorphTriangle().Glb();
  struct Case {
    const char* name;
    std::function<void(GltfDocument&)> edit;
    StatusCode code;
    std::vector<std::string> parts;
  };
  const std::vector<Case> cases = {
      {"weights_count", [](GltfDocument& d) { d.meshes[0].morph_weights = {1}; }, StatusCode::kInvalidArgument,
       {"1 morph weights for 2 morph targets"}},
      {"weight_past_float", [](GltfDocument& d) { d.meshes[0].morph_weights = {1e39, 0}; }, StatusCode::kInvalidArgument,
       {"morph weight", "float"}},
      {"nan_weight", [](GltfDocument& d) { d.meshes[0].morph_weights = {std::nan(""), 0}; }, StatusCode::kInvalidArgument,
       {"morph weight"}},
      {"channel_weight_count",
       [](GltfDocument& d) {
         MorphWeightChannel& c = d.animations[0].morph_channels[0];
         c.num_weights = 1;
         c.values = {0, 1};
       },
       StatusCode::kInvalidArgument, {"morph weight channel 0 has 1 weights", "2 morph targets"}},
      {"channel_past_the_nodes", [](GltfDocument& d) { d.animations[0].morph_channels[0].target = 40; },
       StatusCode::kOutOfRange, {"morph weight channel 0", "node 40"}},
      {"displacement_rows", [](GltfDocument& d) { d.meshes[0].primitives[0].morph_targets[1].positions = Rows({0, 0, 1}); },
       StatusCode::kInvalidArgument, {"morph target 1 POSITION", "1 displacements for 3 vertices"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    GltfDocument doc = Read(file);
    c.edit(doc);
    Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc);
    ASSERT_FALSE(out.ok()) << "accepted";
    EXPECT_EQ(out.status().code(), c.code) << out.status().ToString();
    for (const std::string& part : c.parts) {
      EXPECT_NE(out.status().message().find(part), std::string::npos) << "'" << part << "' not in: " << out.status().message();
    }
  }
}

// ---------------------------------------------------------------------------------------------------
// New-file writer (documents built in memory, or with the source reset)

constexpr int kInMemoryNode = 50;  // the mesh's source_node: what the morph channel targets

// The small sample character with two morph targets (a bulge with its normals, a lift of positions
// only), weights, names and a CUBICSPLINE morph channel in its "bend" animation; values not exact in float.
GltfDocument MorphedSample() {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 3, .rings_per_bone = 2, .segments = 6, .num_frames = 5});
  EXPECT_TRUE(made.ok()) << made.status().ToString();
  GltfDocument doc = std::move(made).value();
  EXPECT_EQ(doc.source, nullptr);
  Mesh& mesh = doc.meshes[0];
  MeshPrimitive& p = mesh.primitives[0];
  const Eigen::Index nv = p.positions.rows();
  MorphTarget bulge, lift;
  bulge.positions = Points3d::Zero(nv, 3);
  bulge.normals = Points3d::Zero(nv, 3);
  lift.positions = Points3d::Zero(nv, 3);
  for (Eigen::Index v = 0; v < nv; ++v) {
    const double y = p.positions(v, 1);
    bulge.positions.row(v) = 0.1 * std::sin(y) * p.normals.row(v);
    bulge.normals.row(v) << 0.01 * std::cos(y), 0.1 / 3, 0;
    lift.positions.row(v) << 0, 0.2 + 0.01 * v, 0;
  }
  p.morph_targets = {bulge, lift};
  mesh.morph_weights = {0.3, -0.7};
  mesh.morph_target_names = {"bulge", "lift"};
  mesh.source_node = kInMemoryNode;
  MorphWeightChannel c;
  c.target = kInMemoryNode;
  c.interpolation = Interpolation::kCubicSpline;
  c.times = {0, 0.1, 1.0 / 6};
  c.num_weights = 2;
  c.values = {0, 0, 0.1, 0.2, 1.0 / 3, 0,  0.5, 0.5, 0.9, 1.1, -0.1, 0.3,  0, 0, 0.7, 2.0 / 3, 0, 0};
  doc.animations[0].morph_channels.push_back(c);
  return doc;
}

TEST(GltfMorphWriterResult, InMemoryDocumentRoundTrips) {
  const GltfDocument doc = MorphedSample();
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_new_in_memory.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_FALSE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  const GltfDocument back = Read(out);
  ASSERT_EQ(back.meshes.size(), 1u);
  const Mesh& m = back.meshes[0];
  const MeshPrimitive& p = doc.meshes[0].primitives[0];
  const MeshPrimitive& q = m.primitives[0];
  ASSERT_EQ(q.morph_targets.size(), 2u);
  // At float precision: exactly the float rounding of the document's values.
  EXPECT_EQ(q.morph_targets[0].positions, AsFloat(p.morph_targets[0].positions));
  EXPECT_EQ(q.morph_targets[0].normals, AsFloat(p.morph_targets[0].normals));
  EXPECT_EQ(q.morph_targets[1].positions, AsFloat(p.morph_targets[1].positions));
  EXPECT_EQ(q.morph_targets[1].normals.rows(), 0);
  EXPECT_EQ(m.morph_weights, doc.meshes[0].morph_weights);  // JSON numbers, not a float accessor
  EXPECT_EQ(m.morph_target_names, (std::vector<std::string>{"bulge", "lift"}));
  // The morph channel drives the written mesh node.
  ASSERT_EQ(back.animations.size(), 1u);
  ASSERT_EQ(back.animations[0].morph_channels.size(), 1u);
  const MorphWeightChannel& x = doc.animations[0].morph_channels[0];
  const MorphWeightChannel& y = back.animations[0].morph_channels[0];
  EXPECT_EQ(y.target, m.source_node);
  EXPECT_EQ(y.interpolation, Interpolation::kCubicSpline);
  EXPECT_EQ(y.num_weights, 2);
  EXPECT_EQ(y.times, AsFloat(x.times));
  EXPECT_EQ(y.values, AsFloat(x.values));
  EXPECT_EQ(back.animations[0].channels.size(), doc.animations[0].channels.size());
  // The JSON: mesh weights, target names, POSITION displacements with min / max.
  const Json json = GlbJson(out);
  const Json& gm = json["meshes"][json["nodes"][m.source_node]["mesh"].get<int>()];
  EXPECT_EQ(gm["weights"].size(), 2u);
  EXPECT_EQ(gm["extras"]["targetNames"], Json({"bulge", "lift"}));
  for (const Json& t : gm["primitives"][0]["targets"]) {
    const Json& a = json["accessors"][t["POSITION"].get<int>()];
    EXPECT_TRUE(a.contains("min") && a.contains("max")) << a.dump();
  }
  EXPECT_EQ(WeightsChannels(json, 0), (std::vector<std::pair<int, std::string>>{{m.source_node, "CUBICSPLINE"}}));
}

TEST(GltfMorphWriterResult, ReadDocumentWithTheSourceResetRoundTrips) {
  GltfDocument doc = Read(MorphTriangle().Glb());
  doc.source = nullptr;
  GltfWriteSummary summary;
  const std::vector<uint8_t> out = Write(doc, "morph_new_from_read.glb", &summary);
  ASSERT_FALSE(out.empty());
  EXPECT_FALSE(summary.edited_source);
  GltfDocument back = Read(out);
  ASSERT_EQ(back.meshes.size(), 1u);
  for (Animation& a : back.animations) {
    for (MorphWeightChannel& c : a.morph_channels) {
      EXPECT_EQ(c.target, back.meshes[0].source_node);
      c.target = kMeshNode;  // compare with the source's numbering
    }
  }
  ExpectSameMorphData(doc, back);  // every value of the fixture is exact in float
}

TEST(GltfMorphWriterResult, ZeroOrMissingWeightsAreNotWritten) {
  for (const std::vector<double>& weights : {std::vector<double>{0, 0}, std::vector<double>{}}) {
    SCOPED_TRACE(weights.size());
    GltfDocument doc = MorphedSample();
    doc.meshes[0].morph_weights = weights;
    const std::vector<uint8_t> out = Write(doc, "morph_new_zero_weights_" + std::to_string(weights.size()) + ".glb");
    ASSERT_FALSE(out.empty());
    const Json json = GlbJson(out);
    for (const Json& m : json["meshes"]) EXPECT_FALSE(m.contains("weights")) << m.dump();
    for (const Json& n : json["nodes"]) EXPECT_FALSE(n.contains("weights")) << n.dump();
    EXPECT_EQ(Read(out).meshes[0].morph_weights, (std::vector<double>{0, 0}));
  }
}

TEST(GltfMorphWriterResult, ATargetWithoutDisplacementsDisplacesPositionsByZero) {
  GltfDocument doc = MorphedSample();
  doc.meshes[0].primitives[0].morph_targets[1] = MorphTarget();
  const std::vector<uint8_t> out = Write(doc, "morph_new_empty_target.glb");
  ASSERT_FALSE(out.empty());
  const GltfDocument back = Read(out);
  const MorphTarget& t = back.meshes[0].primitives[0].morph_targets[1];
  EXPECT_EQ(t.positions, Points3d::Zero(doc.meshes[0].primitives[0].positions.rows(), 3));
  EXPECT_EQ(t.normals.rows(), 0);
}

TEST(GltfMorphWriterResult, MorphChannelsOnNoWrittenMeshAreDropped) {
  GltfDocument doc = MorphedSample();
  doc.animations[0].morph_channels[0].target = kInMemoryNode + 1;  // no mesh has that source node
  Animation only_morph;
  only_morph.name = "only_morph";
  only_morph.morph_channels.push_back(doc.animations[0].morph_channels[0]);
  doc.animations.push_back(only_morph);
  const std::vector<uint8_t> out = Write(doc, "morph_new_dropped_channel.glb");
  ASSERT_FALSE(out.empty());
  const GltfDocument back = Read(out);
  ASSERT_EQ(back.animations.size(), 1u);  // "only_morph" had nothing left to write
  EXPECT_EQ(back.animations[0].name, "bend");
  EXPECT_TRUE(back.animations[0].morph_channels.empty());
  EXPECT_EQ(back.animations[0].channels.size(), doc.animations[0].channels.size());
}

// glTF wants two keys for a spline: a one-key CUBICSPLINE channel is written as one STEP key of its value.
TEST(GltfMorphWriterResult, OneKeyCubicSplineBecomesOneStepKey) {
  GltfDocument doc = MorphedSample();
  MorphWeightChannel& c = doc.animations[0].morph_channels[0];
  c.times = {0.25};
  c.values = {9, 9, 0.5, -1.5, 9, 9};  // in-tangents, values, out-tangents
  const GltfDocument back = Read(Write(doc, "morph_new_one_key_cubic.glb"));
  ASSERT_EQ(back.animations.size(), 1u);
  ASSERT_EQ(back.animations[0].morph_channels.size(), 1u);
  const MorphWeightChannel& y = back.animations[0].morph_channels[0];
  EXPECT_EQ(y.interpolation, Interpolation::kStep);
  EXPECT_EQ(y.times, (std::vector<double>{0.25}));
  EXPECT_EQ(y.values, (std::vector<double>{0.5, -1.5}));
}

TEST(GltfMorphWriterValidity, EveryBadMorphInput) {
  struct Case {
    const char* name;
    std::function<void(GltfDocument&)> edit;
    std::vector<std::string> parts;
  };
  auto prim = [](GltfDocument& d) -> MeshPrimitive& { return d.meshes[0].primitives[0]; };
  const std::vector<Case> cases = {
      {"weights_count", [](GltfDocument& d) { d.meshes[0].morph_weights = {1, 2, 3}; },
       {"mesh 0", "3 morph weights for 2 morph targets"}},
      {"names_count", [](GltfDocument& d) { d.meshes[0].morph_target_names = {"one"}; },
       {"mesh 0", "1 morph target names for 2 morph targets"}},
      {"name_not_utf8", [](GltfDocument& d) { d.meshes[0].morph_target_names[1] = "lift\xC3"; }, {"mesh 0", "UTF-8"}},
      {"nan_weight", [](GltfDocument& d) { d.meshes[0].morph_weights[0] = std::nan(""); }, {"mesh 0", "morph weight"}},
      {"primitives_differ",
       [&](GltfDocument& d) {
         MeshPrimitive second = prim(d);
         second.morph_targets.pop_back();
         d.meshes[0].primitives.push_back(second);
       },
       {"mesh 0", "primitive 1 has 1 morph targets, primitive 0 has 2"}},
      {"displacement_rows", [&](GltfDocument& d) { prim(d).morph_targets[0].positions.conservativeResize(4, 3); },
       {"morph target 0 POSITION", "4 displacements for"}},
      {"normal_displacement_rows", [&](GltfDocument& d) { prim(d).morph_targets[0].normals.conservativeResize(2, 3); },
       {"morph target 0 NORMAL", "2 displacements for"}},
      {"nan_displacement", [&](GltfDocument& d) { prim(d).morph_targets[1].positions(3, 1) = std::nan(""); },
       {"morph target 1 POSITION"}},
      {"channel_weight_count",
       [](GltfDocument& d) {
         MorphWeightChannel& c = d.animations[0].morph_channels[0];
         c.num_weights = 3;
         c.values.resize(27, 0.0);
       },
       {"animation 0 ('bend')", "morph weight channel 0 has 3 weights", "2 morph targets"}},
      {"channel_value_count", [](GltfDocument& d) { d.animations[0].morph_channels[0].values.pop_back(); },
       {"animation 0 ('bend')", "morph weight channel 0", "expected 18"}},
      {"channel_negative_time", [](GltfDocument& d) { d.animations[0].morph_channels[0].times[0] = -1; },
       {"animation 0 ('bend')", "key time 0", "negative"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    GltfDocument doc = MorphedSample();
    c.edit(doc);
    Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc);
    ASSERT_FALSE(out.ok()) << "accepted";
    EXPECT_EQ(out.status().code(), StatusCode::kInvalidArgument) << out.status().ToString();
    for (const std::string& part : c.parts) {
      EXPECT_NE(out.status().message().find(part), std::string::npos) << "'" << part << "' not in: " << out.status().message();
    }
  }
}

}  // namespace
}  // namespace rigsolve
