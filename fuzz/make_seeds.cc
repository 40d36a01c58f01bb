// Writes the fuzzers' generated seeds: small glTF files (the reader tests' skinned triangle and
// variants of it, each as .glb and as .gltf with an embedded buffer) and IK rig descriptions for the
// ik_rig_json target's skeleton, and small OBJ files.
// Usage: fuzz_make_seeds <gltf folder> <ik_rig_json folder> <obj folder>.
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "io/gltf_builder.h"

namespace {

using rigsolve::testing::GltfBuilder;
using rigsolve::testing::SkinnedTriangle;

bool Write(const std::string& path, const void* data, size_t size) {
  std::ofstream out(path, std::ios::binary);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  return out.good();
}

std::vector<std::pair<std::string, GltfBuilder>> GltfSeeds() {
  std::vector<std::pair<std::string, GltfBuilder>> seeds;
  seeds.push_back({"triangle", SkinnedTriangle()});
  {
    GltfBuilder b = SkinnedTriangle();  // triangle strip, no indices
    b.j["meshes"][0]["primitives"][0]["mode"] = 5;
    b.j["meshes"][0]["primitives"][0].erase("indices");
    seeds.push_back({"strip", b});
  }
  {
    // Sparse weights with byte indices over an accessor that has no buffer view (zeros elsewhere).
    GltfBuilder b = SkinnedTriangle();
    const uint8_t rows[] = {0, 2};
    const float w[] = {1, 0, 0, 0, 0.25f, 0.75f, 0, 0};
    nlohmann::json sparse = {{"count", 2},
                             {"indices", {{"bufferView", b.AddView(rows, sizeof(rows))}, {"componentType", 5121}}},
                             {"values", {{"bufferView", b.AddView(w, sizeof(w))}}}};
    b.j["accessors"].push_back({{"componentType", 5126}, {"type", "VEC4"}, {"count", 3}, {"sparse", sparse}});
    b.j["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"] = b.j["accessors"].size() - 1;
    seeds.push_back({"sparse", b});
  }
  {
    GltfBuilder b = SkinnedTriangle();  // normalized byte weights, a second influence set, normals
    const int w = b.AddAccessor(std::vector<uint8_t>{255, 0, 0, 0, 128, 127, 0, 0, 128, 0, 0, 0}, 5121, "VEC4", 3, true);
    auto& attributes = b.j["meshes"][0]["primitives"][0]["attributes"];
    attributes["WEIGHTS_0"] = w;
    attributes["JOINTS_1"] = b.AddAccessor(std::vector<uint8_t>{1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, 5121, "VEC4", 3);
    attributes["WEIGHTS_1"] = b.AddFloats({0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, "VEC4", 3);
    attributes["NORMAL"] = b.AddFloats({0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3", 3);
    seeds.push_back({"two_sets", b});
  }
  {
    GltfBuilder b = SkinnedTriangle();  // node matrix, STEP and CUBICSPLINE channels, a scale channel
    b.j["nodes"][1]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    b.j["animations"][0]["samplers"][0]["interpolation"] = "STEP";
    const int t = b.AddFloats({0, 1}, "SCALAR", 2);
    const int v = b.AddFloats({0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 2, 2, 2, 0, 0, 0}, "VEC3", 6);
    b.j["animations"][0]["samplers"].push_back({{"input", t}, {"output", v}, {"interpolation", "CUBICSPLINE"}});
    b.j["animations"][0]["channels"].push_back({{"sampler", 1}, {"target", {{"node", 1}, {"path", "scale"}}}});
    seeds.push_back({"channels", b});
  }
  // Morph targets (POSITION + NORMAL), mesh and node weights, target names, LINEAR and CUBICSPLINE
  // weights channels.
  seeds.push_back({"morph", rigsolve::testing::MorphTriangle()});
  return seeds;
}

const char* kRigSeeds[][2] = {
    {"every_model",
     R"({"comment": "every joint model", "root_translates": true, "translation_joint": "hips",
 "joints": {"hips": {"model": "ball"}, "spine": {"model": "euler", "order": "ZXY", "min": [-30, -20, -10], "max": [30, 20, 10]},
  "shoulder_l": {"model": "swing_twist", "axis": [1, 0, 0], "twist_min": -80, "twist_max": 80, "swing_y": 90, "swing_z": 60},
  "elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 150, "stiffness": 0.1},
  "head": {"model": "locked"}, "hip_l": {"model": "ball", "stiffness": 0.5},
  "knee_l": {"model": "hinge", "axis": [1, 0, 0], "min": -150, "max": 0}},
 "effectors": [{"name": "hand_l", "joint": "wrist_l", "offset": [0.08, 0, 0]}, {"name": "foot_l", "joint": "ankle_l"}]})"},
    {"arm", R"({"joints": {"shoulder_l": {"model": "ball"}, "elbow_l": {"model": "hinge", "axis": [0, 1, 0], "min": 0, "max": 145}},
 "effectors": [{"name": "hand", "joint": "wrist_l"}]})"},
    {"leg_wide", R"({"joints": {"hip_l": {"model": "euler", "min": [-120, -45, -45], "max": [45, 45, 45]},
  "knee_l": {"model": "hinge", "axis": [1, 0, 0], "min": -350, "max": 350}}, "effectors": [{"name": "foot", "joint": "ankle_l", "offset": [0, -0.05, 0.1]}]})"},
    {"bad_key", R"({"joints": {"elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 150, "swing_y": 3}}})"},
    {"empty", R"({})"},
};

const char* kObjSeeds[][2] = {
    {"quad", "# a quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"},
    {"corners", "v 0 0 0 1\nv 1e-3 -2.5E2 +3\nv 1 1 1 0.5 0.5 0.5\nvt 0 0\nvn 0 0 1\ng part\nusemtl m\n"
                "f 1/1/1 2/1/1 3/1/1\nf -3//1 -2//1 -1//1\r\nf 1/1 2/1 3/1\n"},
    {"forward", "\xEF\xBB\xBF" "f 1 2 3\nv 0 0 0\nv 0 1 0\nv 1 0 0\ns off\no obj\n"},
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s <gltf folder> <ik_rig_json folder> <obj folder>\n", argv[0]);
    return 2;
  }
  const std::string gltf_dir = argv[1], rig_dir = argv[2], obj_dir = argv[3];
  bool ok = true;
  for (const auto& [name, b] : GltfSeeds()) {
    const std::vector<uint8_t> glb = b.Glb();
    const std::string gltf = b.Gltf();
    ok &= Write(gltf_dir + "/seed_" + name + ".glb", glb.data(), glb.size());
    ok &= Write(gltf_dir + "/seed_" + name + ".gltf", gltf.data(), gltf.size());
  }
  for (const auto& seed : kRigSeeds) {
    const std::string text = seed[1];
    ok &= Write(rig_dir + "/seed_" + seed[0] + ".json", text.data(), text.size());
  }
  for (const auto& seed : kObjSeeds) {
    const std::string text = seed[1];
    ok &= Write(obj_dir + "/seed_" + seed[0] + ".obj", text.data(), text.size());
  }
  return ok ? 0 : 1;
}
