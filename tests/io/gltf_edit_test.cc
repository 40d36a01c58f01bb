// Writing a document read from a file by editing that file (gltf.h WriteGlb, io/src/gltf_edit.cc): what
// passes through untouched, what is replaced, where accessors go, and when the writer falls back to a
// new file and says what is lost. The command-level round trip over real and generated files is
// tests/io/roundtrip_test.py.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/sample_character.h"

namespace rigsolve {
namespace {

using Json = nlohmann::json;

// The JSON chunk of a .glb.
Json GlbJson(const std::vector<uint8_t>& glb) {
  uint32_t length = 0;
  std::memcpy(&length, glb.data() + 12, 4);
  return Json::parse(glb.begin() + 20, glb.begin() + 20 + length);
}

// A .glb with the JSON replaced (the binary chunk kept as it was).
std::vector<uint8_t> WithJson(const std::vector<uint8_t>& glb, const Json& json) {
  uint32_t json_length = 0;
  std::memcpy(&json_length, glb.data() + 12, 4);
  std::string text = json.dump();
  while (text.size() % 4) text += ' ';
  const std::vector<uint8_t> bin(glb.begin() + 20 + json_length, glb.end());
  std::vector<uint8_t> out;
  auto u32 = [&out](uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
  };
  u32(0x46546C67);
  u32(2);
  u32(static_cast<uint32_t>(12 + 8 + text.size() + bin.size()));
  u32(static_cast<uint32_t>(text.size()));
  u32(0x4E4F534A);
  out.insert(out.end(), text.begin(), text.end());
  out.insert(out.end(), bin.begin(), bin.end());
  return out;
}

// The sample character as a file, with a material and an unknown extension added to its JSON.
std::vector<uint8_t> SampleFile() {
  SampleCharacterOptions o;
  o.rings_per_bone = 2;
  o.segments = 6;
  o.num_frames = 4;
  Result<GltfDocument> doc = MakeSampleCharacter(o);
  EXPECT_TRUE(doc.ok());
  Result<std::vector<uint8_t>> glb = WriteGlbToMemory(*doc);
  EXPECT_TRUE(glb.ok());
  Json json = GlbJson(*glb);
  json["materials"] = Json::array({{{"name", "red"}, {"pbrMetallicRoughness", {{"baseColorFactor", {1, 0, 0, 1}}}}}});
  json["meshes"][0]["primitives"][0]["material"] = 0;
  json["extensionsUsed"] = Json::array({"EXT_rigsolve_unknown"});
  json["extensions"] = {{"EXT_rigsolve_unknown", {{"keep", {1, 2, 3}}}}};
  json["nodes"][0]["extras"] = {{"note", "kept"}};
  return WithJson(*glb, json);
}

GltfDocument Read(const std::vector<uint8_t>& bytes) {
  Result<GltfDocument> doc = ReadGltfFromMemory(bytes, "");
  EXPECT_TRUE(doc.ok()) << doc.status().ToString();
  return doc.ok() ? std::move(doc).value() : GltfDocument();
}

TEST(GltfEditResult, UnchangedDocumentPassesThrough) {
  const std::vector<uint8_t> file = SampleFile();
  const GltfDocument doc = Read(file);
  ASSERT_NE(doc.source, nullptr);
  GltfWriteSummary summary;
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc, {}, &summary);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_TRUE(summary.edited_source);
  EXPECT_TRUE(summary.losses.empty());
  // One buffer either way, and the same binary chunk: the JSON is the input's, as it was.
  EXPECT_EQ(GlbJson(*out), GlbJson(file));
  EXPECT_EQ(*out, file);
}

TEST(GltfEditResult, ReplacesWeightsInPlaceAndKeepsTheRest) {
  const std::vector<uint8_t> file = SampleFile();
  GltfDocument doc = Read(file);
  MeshPrimitive& p = doc.meshes[0].primitives[0];
  const int last = doc.skins[0].skeleton.num_joints() - 1;
  for (int v = 0; v < p.weights.num_vertices(); ++v) {
    for (int i = 0; i < p.weights.influences; ++i) p.weights.weight(v, i) = i == 0 ? 1.0f : 0.0f;
    p.weights.joint(v, 0) = static_cast<uint16_t>(last);
  }
  GltfWriteSummary summary;
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc, {}, &summary);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_TRUE(summary.losses.empty());
  const Json in = GlbJson(file), json = GlbJson(*out);
  // Same accessor and view counts: the weights went into their own accessors' views.
  EXPECT_EQ(json["accessors"].size(), in["accessors"].size());
  EXPECT_EQ(json["bufferViews"].size(), in["bufferViews"].size());
  EXPECT_EQ(json["materials"], in["materials"]);
  EXPECT_EQ(json["extensions"], in["extensions"]);
  EXPECT_EQ(json["nodes"], in["nodes"]);
  EXPECT_EQ(json["animations"], in["animations"]);
  const GltfDocument back = Read(*out);
  const SkinWeights& w = back.meshes[0].primitives[0].weights;
  for (int v = 0; v < w.num_vertices(); ++v) {
    EXPECT_EQ(w.joint(v, 0), last);
    EXPECT_EQ(w.weight(v, 0), 1.0f);
  }
  EXPECT_TRUE(back.meshes[0].primitives[0].positions == doc.meshes[0].primitives[0].positions);
}

TEST(GltfEditResult, AnInstancedMeshIsCopiedBeforeOneInstanceIsEdited) {
  std::vector<uint8_t> file = SampleFile();
  Json json = GlbJson(file);
  Json second = json["nodes"][json["scenes"][0]["nodes"].back().get<int>()];  // the skinned mesh node
  ASSERT_TRUE(second.contains("mesh"));
  second["name"] = "second instance";
  json["nodes"].push_back(second);
  json["scenes"][0]["nodes"].push_back(json["nodes"].size() - 1);
  file = WithJson(file, json);
  GltfDocument doc = Read(file);
  ASSERT_EQ(doc.meshes.size(), 2u);
  const SkinWeights original = doc.meshes[0].primitives[0].weights;
  SkinWeights& w = doc.meshes[1].primitives[0].weights;
  for (int v = 0; v < w.num_vertices(); ++v) {
    for (int i = 0; i < w.influences; ++i) w.weight(v, i) = i == 0 ? 1.0f : 0.0f;
  }
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  const Json edited = GlbJson(*out);
  EXPECT_EQ(edited["meshes"].size(), json["meshes"].size() + 1);
  const GltfDocument back = Read(*out);
  ASSERT_EQ(back.meshes.size(), 2u);
  EXPECT_EQ(back.meshes[0].primitives[0].weights.weights, original.weights);
  EXPECT_EQ(back.meshes[1].primitives[0].weights.weights, w.weights);
  // The copy shares what was not edited: its POSITION is the original mesh's accessor.
  const int copy = edited["nodes"].back()["mesh"].get<int>();
  EXPECT_EQ(edited["meshes"][copy]["primitives"][0]["attributes"]["POSITION"],
            edited["meshes"][0]["primitives"][0]["attributes"]["POSITION"]);
}

TEST(GltfEditResult, AChangedAnimationIsWrittenAnewAndAnotherAdded) {
  const std::vector<uint8_t> file = SampleFile();
  GltfDocument doc = Read(file);
  ASSERT_FALSE(doc.animations.empty());
  Animation changed = doc.animations[0];
  changed.channels[0].values[0] *= -1;  // the same rotation
  Animation added = changed;
  added.name = "added";
  doc.animations = {changed, added};
  GltfWriteSummary summary;
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc, {}, &summary);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_TRUE(summary.losses.empty());
  const GltfDocument back = Read(*out);
  ASSERT_EQ(back.animations.size(), 2u);
  EXPECT_EQ(back.animations[1].name, "added");
  EXPECT_EQ(back.animations[0].channels.size(), changed.channels.size());
  EXPECT_EQ(GlbJson(*out)["materials"], GlbJson(file)["materials"]);
}

TEST(GltfEditResult, JointTransformsAndNamesAreEdited) {
  const std::vector<uint8_t> file = SampleFile();
  GltfDocument doc = Read(file);
  const Skeleton s = doc.skins[0].skeleton;
  RawSkeleton raw;
  for (int j = 0; j < s.num_joints(); ++j) {
    RawJoint joint;
    joint.name = j == 1 ? "renamed" : s.name(j);
    joint.parent = s.parent(j);
    joint.rest_local = s.rest_local(j);
    if (j == 1) joint.rest_local.translation.y() += 0.5;
    joint.inverse_bind = s.inverse_bind(j);
    joint.source_index = s.source_index(j);
    raw.joints.push_back(joint);
  }
  Result<Skeleton> edited = Skeleton::Build(raw);
  ASSERT_TRUE(edited.ok()) << edited.status().ToString();
  doc.skins[0].skeleton = *edited;
  GltfWriteSummary summary;
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc, {}, &summary);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_TRUE(summary.edited_source);
  const GltfDocument back = Read(*out);
  EXPECT_EQ(back.skins[0].skeleton.name(1), "renamed");
  EXPECT_NEAR(back.skins[0].skeleton.rest_local(1).translation.y(), s.rest_local(1).translation.y() + 0.5, 1e-12);
  EXPECT_EQ(GlbJson(*out)["nodes"][0]["extras"], GlbJson(file)["nodes"][0]["extras"]);
}

TEST(GltfEditResult, AMeshBuiltInMemoryMakesANewFileAndNamesTheLoss) {
  const std::vector<uint8_t> file = SampleFile();
  GltfDocument doc = Read(file);
  Mesh extra = doc.meshes[0];
  extra.name = "built";
  extra.source_node = -1;
  doc.meshes.push_back(extra);
  GltfWriteSummary summary;
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc, {}, &summary);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_FALSE(summary.edited_source);
  ASSERT_EQ(summary.losses.size(), 1u);
  EXPECT_EQ(summary.losses[0].code, "SOURCE_NOT_EDITED");
  EXPECT_NE(summary.losses[0].message.find("mesh 'built' is not one of the file's"), std::string::npos)
      << summary.losses[0].message;
  EXPECT_NE(summary.losses[0].message.find("1 materials"), std::string::npos) << summary.losses[0].message;
  EXPECT_NE(summary.losses[0].message.find("EXT_rigsolve_unknown"), std::string::npos) << summary.losses[0].message;
  EXPECT_FALSE(GlbJson(*out).contains("materials"));
  // Without the source the same document is simply a new file: nothing to report.
  doc.source = nullptr;
  GltfWriteSummary plain;
  ASSERT_TRUE(WriteGlbToMemory(doc, {}, &plain).ok());
  EXPECT_TRUE(plain.losses.empty());
}

TEST(GltfEditValidity, BadEditsFailNamingTheItem) {
  const std::vector<uint8_t> file = SampleFile();
  GltfDocument doc = Read(file);
  doc.meshes[0].primitives[0].positions(0, 0) = std::numeric_limits<double>::quiet_NaN();
  Result<std::vector<uint8_t>> out = WriteGlbToMemory(doc);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(out.status().message().find("position of vertex 0"), std::string::npos) << out.status().message();
  GltfWriteOptions options;
  options.influence_sets = 0;
  EXPECT_EQ(WriteGlbToMemory(Read(file), options).status().code(), StatusCode::kInvalidArgument);
}

TEST(GltfUncarriedParts, CountsWhatTheDocumentDoesNotHold) {
  const GltfDocument doc = Read(SampleFile());
  std::vector<std::string> codes;
  for (const Diagnostic& d : GltfUncarriedParts(doc)) codes.push_back(d.code);
  EXPECT_EQ(codes, (std::vector<std::string>{"MATERIALS", "EXTENSIONS"}));
  EXPECT_TRUE(GltfUncarriedParts(GltfDocument()).empty());
}

}  // namespace
}  // namespace rigsolve
