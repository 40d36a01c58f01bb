// Builds small glTF files in memory for reader tests: a JSON document plus one binary buffer, written
// as .glb bytes or as .gltf text with the buffer embedded as a data: URI. Tests start from
// SkinnedTriangle() and break one thing at a time.
#pragma once

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace rigsolve::testing {

class GltfBuilder {
 public:
  nlohmann::json j = {{"asset", {{"version", "2.0"}}}};
  std::vector<uint8_t> bin;

  // Appends raw bytes (4-byte aligned) as a buffer view; returns its index.
  int AddView(const void* data, size_t bytes) {
    while (bin.size() % 4) bin.push_back(0);
    const size_t offset = bin.size();
    bin.insert(bin.end(), static_cast<const uint8_t*>(data), static_cast<const uint8_t*>(data) + bytes);
    j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}});
    return static_cast<int>(j["bufferViews"].size()) - 1;
  }
  template <typename T>
  int AddAccessor(const std::vector<T>& values, int component_type, const std::string& type, int count,
                  bool normalized = false) {
    const int view = AddView(values.data(), values.size() * sizeof(T));
    nlohmann::json a = {{"bufferView", view}, {"componentType", component_type}, {"type", type}, {"count", count}};
    if (normalized) a["normalized"] = true;
    j["accessors"].push_back(a);
    return static_cast<int>(j["accessors"].size()) - 1;
  }
  int AddFloats(const std::vector<float>& v, const std::string& type, int count) {
    return AddAccessor(v, 5126, type, count);
  }

  std::string Gltf() const {
    nlohmann::json out = j;
    out["buffers"] = {{{"byteLength", bin.size()}, {"uri", "data:application/octet-stream;base64," + Base64(bin)}}};
    return out.dump();
  }
  std::vector<uint8_t> GltfBytes() const {
    const std::string s = Gltf();
    return std::vector<uint8_t>(s.begin(), s.end());
  }
  std::vector<uint8_t> Glb() const {
    nlohmann::json out = j;
    std::vector<uint8_t> body = bin;
    while (body.size() % 4) body.push_back(0);
    out["buffers"] = {{{"byteLength", bin.size()}}};
    std::string json = out.dump();
    while (json.size() % 4) json.push_back(' ');
    std::vector<uint8_t> glb;
    auto u32 = [&](uint32_t v) { for (int i = 0; i < 4; ++i) glb.push_back(static_cast<uint8_t>(v >> (8 * i))); };
    for (char c : std::string("glTF")) glb.push_back(static_cast<uint8_t>(c));
    u32(2);
    u32(static_cast<uint32_t>(12 + 8 + json.size() + 8 + body.size()));
    u32(static_cast<uint32_t>(json.size()));
    u32(0x4E4F534A);  // JSON
    glb.insert(glb.end(), json.begin(), json.end());
    u32(static_cast<uint32_t>(body.size()));
    u32(0x004E4942);  // BIN
    glb.insert(glb.end(), body.begin(), body.end());
    return glb;
  }

  static std::string Base64(const std::vector<uint8_t>& in) {
    static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (size_t i = 0; i < in.size(); i += 3) {
      uint32_t v = in[i] << 16;
      if (i + 1 < in.size()) v |= in[i + 1] << 8;
      if (i + 2 < in.size()) v |= in[i + 2];
      out.push_back(k[(v >> 18) & 63]);
      out.push_back(k[(v >> 12) & 63]);
      out.push_back(i + 1 < in.size() ? k[(v >> 6) & 63] : '=');
      out.push_back(i + 2 < in.size() ? k[v & 63] : '=');
    }
    return out;
  }
};

// A triangle skinned to two joints under a non-joint "armature" ancestor, with a mesh node transform
// that the spec says to ignore, and one LINEAR rotation animation on the tip joint.
//   nodes: 0 armature (translation 0 0 1, not a joint) -> 1 root (joint 0) -> 2 tip (joint 1, at y = 1)
//          3 mesh node (translation 5 5 5: ignored), mesh 0, skin 0
// Accessors: 0 POSITION, 1 JOINTS_0 (ushort), 2 WEIGHTS_0, 3 indices, 4 IBMs, 5 key times, 6 rotations.
inline GltfBuilder SkinnedTriangle() {
  GltfBuilder b;
  b.j["nodes"] = {
      {{"name", "armature"}, {"translation", {0, 0, 1}}, {"children", {1}}},
      {{"name", "root"}, {"children", {2}}},
      {{"name", "tip"}, {"translation", {0, 1, 0}}},
      {{"name", "mesh"}, {"mesh", 0}, {"skin", 0}, {"translation", {5, 5, 5}}}};
  b.j["scenes"] = nlohmann::json::array({{{"nodes", {0, 3}}}});
  b.j["scene"] = 0;
  const int pos = b.AddFloats({0, 0, 1, 1, 0, 1, 0, 2, 1}, "VEC3", 3);
  const int joints = b.AddAccessor(std::vector<uint16_t>{0, 1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0}, 5123, "VEC4", 3);
  const int weights = b.AddFloats({1, 0, 0, 0, 0.5f, 0.5f, 0, 0, 1, 0, 0, 0}, "VEC4", 3);
  const int indices = b.AddAccessor(std::vector<uint16_t>{0, 1, 2, 0}, 5123, "SCALAR", 3);
  // Inverse binds: the joints' bind model transforms are translations (0,0,1) and (0,1,1).
  const int ibm = b.AddFloats({1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, -1, 1,
                               1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -1, -1, 1}, "MAT4", 2);
  nlohmann::json attributes = {{"POSITION", pos}, {"JOINTS_0", joints}, {"WEIGHTS_0", weights}};
  nlohmann::json primitive = {{"attributes", attributes}, {"indices", indices}};
  b.j["meshes"] = nlohmann::json::array({{{"primitives", nlohmann::json::array({primitive})}}});
  b.j["skins"] = nlohmann::json::array({{{"joints", {1, 2}}, {"inverseBindMatrices", ibm}}});
  const int times = b.AddFloats({0, 1}, "SCALAR", 2);
  b.j["accessors"][times]["min"] = {0};
  b.j["accessors"][times]["max"] = {1};
  const float s = 0.70710678f;
  const int rot = b.AddFloats({0, 0, 0, 1, 0, 0, s, s}, "VEC4", 2);
  nlohmann::json sampler = {{"input", times}, {"output", rot}, {"interpolation", "LINEAR"}};
  nlohmann::json channel = {{"sampler", 0}, {"target", {{"node", 2}, {"path", "rotation"}}}};
  b.j["animations"] = nlohmann::json::array(
      {{{"name", "bend"}, {"samplers", nlohmann::json::array({sampler})}, {"channels", nlohmann::json::array({channel})}}});
  return b;
}

// SkinnedTriangle() with morph targets, valid as the Khronos validator sees it (POSITION min / max):
// NORMAL (0, 0, 1) on every vertex; two targets, each with POSITION and NORMAL displacements (values
// exact in float); mesh weights (0.25, 0.5), node weights (0.75, 0.125) that override them, and
// extras.targetNames ("smile", "frown"). Animation 0 ("bend") gets a LINEAR weights channel on the mesh
// node (keys 0 and 1 s: (0, 0) -> (1, 0.5)); animation 1 ("blink") a CUBICSPLINE one (keys 0 and 2 s;
// in-tangent, value, out-tangent per key: (0, 0) (0, 1) (1, -0.5), then (0.5, 0) (1, 0) (0, 0)).
// Accessors added after SkinnedTriangle's 0-6: 7 NORMAL, 8 / 9 target 0 POSITION / NORMAL, 10 / 11
// target 1 POSITION / NORMAL, 12 LINEAR weight values, 13 blink key times, 14 CUBICSPLINE weight values.
struct MorphFixture {
  static constexpr int kMeshNode = 3;
  // Accessor indices.
  static constexpr int kTarget0Position = 8, kTarget0Normal = 9, kTarget1Position = 10, kTarget1Normal = 11;
  static constexpr int kLinearValues = 12, kBlinkTimes = 13, kCubicValues = 14;
  static inline const std::vector<float> kDp0 = {0.5f, 0, 0, 0, 0.25f, 0, 0, 0, -0.5f};
  static inline const std::vector<float> kDn0 = {0.125f, 0, 0, 0, 0.125f, 0, 0, 0, 0};
  static inline const std::vector<float> kDp1 = {0, 0, 0.125f, 0.25f, 0.25f, 0, -1, 0, 0};
  static inline const std::vector<float> kDn1 = {0, -0.25f, 0, 0, 0, 0, 0.375f, 0, 0};
  static inline const std::vector<float> kLinearWeights = {0, 0, 1, 0.5f};
  static inline const std::vector<float> kCubicWeights = {0, 0, 0, 1, 1, -0.5f, 0.5f, 0, 1, 0, 0, 0};
};

inline GltfBuilder MorphTriangle() {
  GltfBuilder b = SkinnedTriangle();
  auto min_max = [&](int accessor, const std::vector<float>& v) {
    std::vector<float> lo(v.begin(), v.begin() + 3), hi = lo;
    for (size_t i = 0; i < v.size(); ++i) {
      lo[i % 3] = std::min(lo[i % 3], v[i]);
      hi[i % 3] = std::max(hi[i % 3], v[i]);
    }
    b.j["accessors"][accessor]["min"] = lo;
    b.j["accessors"][accessor]["max"] = hi;
  };
  min_max(0, {0, 0, 1, 1, 0, 1, 0, 2, 1});
  auto& primitive = b.j["meshes"][0]["primitives"][0];
  primitive["attributes"]["NORMAL"] = b.AddFloats({0, 0, 1, 0, 0, 1, 0, 0, 1}, "VEC3", 3);
  const int p0 = b.AddFloats(MorphFixture::kDp0, "VEC3", 3);
  min_max(p0, MorphFixture::kDp0);
  const int n0 = b.AddFloats(MorphFixture::kDn0, "VEC3", 3);
  const int p1 = b.AddFloats(MorphFixture::kDp1, "VEC3", 3);
  min_max(p1, MorphFixture::kDp1);
  const int n1 = b.AddFloats(MorphFixture::kDn1, "VEC3", 3);
  primitive["targets"] = nlohmann::json::array({{{"POSITION", p0}, {"NORMAL", n0}}, {{"POSITION", p1}, {"NORMAL", n1}}});
  b.j["meshes"][0]["weights"] = {0.25, 0.5};
  b.j["meshes"][0]["extras"] = {{"targetNames", {"smile", "frown"}}};
  b.j["nodes"][MorphFixture::kMeshNode]["weights"] = {0.75, 0.125};
  // "bend": its rotation channel's key times (accessor 5) drive the weights too.
  const int linear = b.AddFloats(MorphFixture::kLinearWeights, "SCALAR", 4);
  b.j["animations"][0]["samplers"].push_back({{"input", 5}, {"output", linear}, {"interpolation", "LINEAR"}});
  b.j["animations"][0]["channels"].push_back(
      {{"sampler", 1}, {"target", {{"node", MorphFixture::kMeshNode}, {"path", "weights"}}}});
  const int times = b.AddFloats({0, 2}, "SCALAR", 2);
  b.j["accessors"][times]["min"] = {0};
  b.j["accessors"][times]["max"] = {2};
  const int cubic = b.AddFloats(MorphFixture::kCubicWeights, "SCALAR", 12);
  nlohmann::json sampler = {{"input", times}, {"output", cubic}, {"interpolation", "CUBICSPLINE"}};
  nlohmann::json channel = {{"sampler", 0}, {"target", {{"node", MorphFixture::kMeshNode}, {"path", "weights"}}}};
  b.j["animations"].push_back({{"name", "blink"}, {"samplers", nlohmann::json::array({sampler})},
                               {"channels", nlohmann::json::array({channel})}});
  return b;
}

}  // namespace rigsolve::testing
