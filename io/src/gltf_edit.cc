// Writing a document back into the file it was read from: the source JSON is copied and only what the
// document changed is replaced (gltf.h WriteGlb has the contract). Indices of existing objects never
// change, so extensions that refer to them by index stay right; new objects are appended.
#include "gltf_edit.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstring>
#include <map>
#include <set>
#include <tuple>
#include <utility>

#include "gltf_encode.h"
#include "gltf_source.h"

namespace rigsolve::io_internal {
namespace {

using Json = nlohmann::json;

bool SamePoints(const Points3d& a, const Points3d& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && (a.size() == 0 || a == b);
}
bool SameWeights(const SkinWeights& a, const SkinWeights& b) {
  return a.influences == b.influences && a.joints == b.joints && a.weights == b.weights;
}
bool SameTransform(const Transform<double>& a, const Transform<double>& b) {
  return a.translation == b.translation && a.rotation.coeffs() == b.rotation.coeffs() && a.scale == b.scale;
}
bool SameChannel(const AnimationChannel& a, const AnimationChannel& b) {
  return a.target == b.target && a.path == b.path && a.interpolation == b.interpolation && a.times == b.times &&
         a.values == b.values;
}
bool SameMorphChannel(const MorphWeightChannel& a, const MorphWeightChannel& b) {
  return a.target == b.target && a.interpolation == b.interpolation && a.num_weights == b.num_weights &&
         a.times == b.times && a.values == b.values;
}
bool SameAnimation(const Animation& a, const Animation& b) {
  return a.name == b.name && std::equal(a.channels.begin(), a.channels.end(), b.channels.begin(), b.channels.end(), SameChannel) &&
         std::equal(a.morph_channels.begin(), a.morph_channels.end(), b.morph_channels.begin(), b.morph_channels.end(),
                    SameMorphChannel);
}
// Displacements, where none (0 rows) and all zero are the same (Python holds absent ones as zeros).
bool SameDisplacements(const Points3d& a, const Points3d& b) {
  if (a.rows() == 0 || b.rows() == 0) return (a.rows() == 0 || a.isZero(0)) && (b.rows() == 0 || b.isZero(0));
  return SamePoints(a, b);
}
bool SameTargets(const std::vector<MorphTarget>& a, const std::vector<MorphTarget>& b) {
  return std::equal(a.begin(), a.end(), b.begin(), b.end(), [](const MorphTarget& x, const MorphTarget& y) {
    return SameDisplacements(x.positions, y.positions) && SameDisplacements(x.normals, y.normals);
  });
}

const Skin* FindReadSkin(const GltfDocument& read, int source_skin) {
  for (const Skin& s : read.skins) {
    if (s.source_skin == source_skin && source_skin >= 0) return &s;
  }
  return nullptr;
}
const Mesh* FindReadMesh(const GltfDocument& read, int source_node) {
  for (const Mesh& m : read.meshes) {
    if (m.source_node == source_node && source_node >= 0) return &m;
  }
  return nullptr;
}
const MeshPrimitive* FindReadPrimitive(const Mesh& read, int source_primitive) {
  for (const MeshPrimitive& p : read.primitives) {
    if (p.source_primitive == source_primitive && source_primitive >= 0) return &p;
  }
  return nullptr;
}

bool SameJoints(const Skeleton& a, const Skeleton& b) {
  if (a.num_joints() != b.num_joints()) return false;
  for (int j = 0; j < a.num_joints(); ++j) {
    if (a.parent(j) != b.parent(j) || a.source_index(j) != b.source_index(j)) return false;
  }
  return true;
}

// A member of a JSON object, or null (which iterates as empty) when there is none.
const Json& Get(const Json& object, const char* key) {
  static const Json kNone;
  if (!object.is_object()) return kNone;
  auto it = object.find(key);
  return it == object.end() ? kNone : *it;
}

int IntAt(const Json& object, const char* key, int fallback = -1) {
  auto it = object.find(key);
  return it != object.end() && it->is_number_integer() ? it->get<int>() : fallback;
}

// The MIME type of encoded image bytes by their signature (PNG, JPEG, WebP, KTX2), or of a data URI.
std::string ImageMimeType(const std::vector<uint8_t>& b, const std::string& uri) {
  auto starts = [&](std::initializer_list<uint8_t> magic, size_t at = 0) {
    if (b.size() < at + magic.size()) return false;
    return std::equal(magic.begin(), magic.end(), b.begin() + static_cast<std::ptrdiff_t>(at));
  };
  if (starts({0x89, 'P', 'N', 'G'})) return "image/png";
  if (starts({0xFF, 0xD8, 0xFF})) return "image/jpeg";
  if (starts({'R', 'I', 'F', 'F'}) && starts({'W', 'E', 'B', 'P'}, 8)) return "image/webp";
  if (starts({0xAB, 'K', 'T', 'X', ' ', '2', '0', 0xBB})) return "image/ktx2";
  if (uri.rfind("data:", 0) == 0) {
    const size_t end = uri.find_first_of(";,", 5);
    if (end != std::string::npos && end > 5) return uri.substr(5, end - 5);
  }
  return "";
}

// Copies `src` (the document as read, `read`) into `out` with the document's changes applied.
class Editor {
 public:
  Editor(const GltfDocument& doc, const GltfWriteOptions& options, GltfWriteSummary* summary)
      : doc_(doc), read_(doc.source->as_read), src_(*doc.source), options_(options), summary_(summary), j_(src_.json) {}

  Result<std::vector<uint8_t>> Run() {
    RIGSOLVE_RETURN_IF_ERROR(MergeBuffers());
    CountReferences();
    EmbedImages();
    RIGSOLVE_RETURN_IF_ERROR(PrepareSlots());
    for (size_t m = 0; m < doc_.meshes.size(); ++m) {
      const Mesh& mesh = doc_.meshes[m];
      RIGSOLVE_RETURN_IF_ERROR(EditMesh(mesh).WithContext("mesh " + std::to_string(m) + " ('" + mesh.name + "')"));
    }
    for (size_t s = 0; s < doc_.skins.size(); ++s) {
      RIGSOLVE_RETURN_IF_ERROR(EditSkin(static_cast<int>(s)).WithContext("skin " + std::to_string(s) + " ('" + doc_.skins[s].name + "')"));
    }
    RIGSOLVE_RETURN_IF_ERROR(EditAnimations());
    if (bin_.size() > kMaxBinBytes) {
      return OutOfRange("binary data is " + std::to_string(bin_.size()) + " bytes; a .glb holds under 4 GiB");
    }
    // Arrays this edit looked at but the file did not have stay absent (glTF forbids empty ones).
    for (const char* key : {"accessors", "bufferViews", "images", "meshes", "nodes", "scenes", "skins", "animations"}) {
      if (j_.contains(key) && j_[key].is_array() && j_[key].empty()) j_.erase(key);
    }
    if (bin_.empty()) {
      j_.erase("buffers");
    } else {
      j_["buffers"] = Json::array({Json{{"byteLength", bin_.size()}}});
    }
    const std::string json = j_.dump(-1, ' ', false, Json::error_handler_t::replace);
    return GlbBytes(json, bin_);
  }

 private:
  void Loss(const std::string& code, const std::string& message) {
    if (summary_ != nullptr) summary_->losses.push_back({code, message});
  }

  Json& Array(const char* key) {
    if (!j_.contains(key) || !j_[key].is_array()) j_[key] = Json::array();
    return j_[key];
  }

  // Every buffer into the one binary chunk, each at a 4-byte boundary (so every view keeps its
  // alignment); views (and extensions' own buffer references, as EXT_meshopt_compression's) re-based.
  Status MergeBuffers() {
    std::vector<size_t> base;
    for (const std::vector<uint8_t>& b : src_.buffers) {
      bin_.resize((bin_.size() + 3) & ~size_t{3}, 0);
      base.push_back(bin_.size());
      bin_.insert(bin_.end(), b.begin(), b.end());
    }
    auto rebase = [&](Json& object, const std::string& where) -> Status {
      const int b = IntAt(object, "buffer");
      if (b < 0 || b >= static_cast<int>(base.size())) return OutOfRange(where + ": buffer " + std::to_string(b) + " is out of range");
      object["buffer"] = 0;
      if (base[b] != 0 || object.contains("byteOffset")) object["byteOffset"] = object.value("byteOffset", size_t{0}) + base[b];
      return Status::Ok();
    };
    Json& views = Array("bufferViews");
    for (size_t v = 0; v < views.size(); ++v) {
      const std::string where = "buffer view " + std::to_string(v);
      RIGSOLVE_RETURN_IF_ERROR(rebase(views[v], where));
      if (views[v].contains("extensions") && views[v]["extensions"].is_object()) {
        for (auto& [name, ext] : views[v]["extensions"].items()) {
          if (ext.is_object() && ext.contains("buffer")) RIGSOLVE_RETURN_IF_ERROR(rebase(ext, where + " " + name));
        }
      }
    }
    return Status::Ok();
  }

  // How many places refer to each accessor and buffer view: one that only the part being replaced
  // refers to is rewritten in place; a shared one is left to the others and a new one appended.
  void CountReferences() {
    accessor_refs_.assign(Array("accessors").size(), 0);
    view_refs_.assign(Array("bufferViews").size(), 0);
    auto accessor = [&](const Json& value) {
      if (value.is_number_integer()) {
        const int a = value.get<int>();
        if (a >= 0 && a < static_cast<int>(accessor_refs_.size())) ++accessor_refs_[a];
      }
    };
    auto attributes = [&](const Json& map) {
      if (!map.is_object()) return;
      for (const auto& [name, a] : map.items()) accessor(a);
    };
    for (const Json& mesh : Array("meshes")) {
      for (const Json& p : Get(mesh, "primitives")) {
        attributes(Get(p, "attributes"));
        if (p.contains("indices")) accessor(p["indices"]);
        for (const Json& t : Get(p, "targets")) attributes(t);
      }
    }
    for (const Json& skin : Array("skins")) {
      if (skin.contains("inverseBindMatrices")) accessor(skin["inverseBindMatrices"]);
    }
    for (const Json& anim : Array("animations")) {
      for (const Json& s : Get(anim, "samplers")) {
        if (s.contains("input")) accessor(s["input"]);
        if (s.contains("output")) accessor(s["output"]);
      }
    }
    for (const Json& node : Array("nodes")) {
      if (node.contains("extensions") && node["extensions"].contains("EXT_mesh_gpu_instancing")) {
        attributes(Get(node["extensions"]["EXT_mesh_gpu_instancing"], "attributes"));
      }
    }
    auto view = [&](const Json& value) {
      if (value.is_number_integer()) {
        const int v = value.get<int>();
        if (v >= 0 && v < static_cast<int>(view_refs_.size())) ++view_refs_[v];
      }
    };
    for (const Json& a : Array("accessors")) {
      if (a.contains("bufferView")) view(a["bufferView"]);
      if (a.contains("sparse")) {
        view(Get(Get(a["sparse"], "indices"), "bufferView"));
        view(Get(Get(a["sparse"], "values"), "bufferView"));
      }
    }
    for (const Json& image : Array("images")) {
      if (image.contains("bufferView")) view(image["bufferView"]);
    }
    // Extensions that point at buffer views (KHR_draco_mesh_compression, ...), wherever they are.
    CountExtensionViews(j_, false, view);
  }

  template <typename F>
  void CountExtensionViews(const Json& value, bool inside_extension, const F& view) {
    if (value.is_object()) {
      for (const auto& [key, item] : value.items()) {
        if (inside_extension && key == "bufferView") view(item);
        CountExtensionViews(item, inside_extension || key == "extensions", view);
      }
    } else if (value.is_array()) {
      for (const Json& item : value) CountExtensionViews(item, inside_extension, view);
    }
  }

  // Images given by a URI go into the binary chunk, so that the .glb stands alone wherever it is written.
  void EmbedImages() {
    Json& images = Array("images");
    for (size_t i = 0; i < images.size(); ++i) {
      Json& image = images[i];
      if (!image.contains("uri") || !image["uri"].is_string()) continue;
      const std::string uri = image["uri"].get<std::string>();
      const std::vector<uint8_t> none;
      const std::vector<uint8_t>& bytes = i < src_.image_bytes.size() ? src_.image_bytes[i] : none;
      const std::string mime = image.contains("mimeType") ? image.value("mimeType", "") : ImageMimeType(bytes, uri);
      if (bytes.empty() || mime.empty()) {
        if (uri.rfind("data:", 0) != 0) {
          Loss("IMAGE_NOT_EMBEDDED", "image " + std::to_string(i) + ": '" + uri.substr(0, 200) +
                                         "' could not be read beside the input; its URI is kept as written");
        }
        continue;
      }
      image["bufferView"] = AppendView(bytes, 0);
      ++view_refs_.back();
      image["mimeType"] = mime;
      image.erase("uri");
    }
  }

  int AppendView(const std::vector<uint8_t>& bytes, int target) {
    bin_.resize((bin_.size() + 3) & ~size_t{3}, 0);
    Json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes.size()}};
    if (target != 0) view["target"] = target;
    bin_.insert(bin_.end(), bytes.begin(), bytes.end());
    Array("bufferViews").push_back(std::move(view));
    view_refs_.push_back(0);
    return static_cast<int>(view_refs_.size()) - 1;
  }

  // Points `accessor` at `data`: in its own buffer view when nothing else uses that view and the data fits
  // there aligned, else in a new view.
  // Bytes one element of an accessor takes (0 for an unknown type).
  static size_t ElementBytes(const Json& accessor) {
    static const std::map<std::string, int> kComponents = {{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4},
                                                           {"MAT2", 4}, {"MAT3", 9}, {"MAT4", 16}};
    const Json& type = Get(accessor, "type");
    const int ct = IntAt(accessor, "componentType", 0);
    const int size = ct == 5120 || ct == 5121 ? 1 : ct == 5122 || ct == 5123 ? 2 : ct == 5125 || ct == 5126 ? 4 : 0;
    auto it = type.is_string() ? kComponents.find(type.get<std::string>()) : kComponents.end();
    return it == kComponents.end() ? 0 : static_cast<size_t>(size) * it->second;
  }

  // Overwrites `accessor`'s own bytes in a view it shares with others (CesiumMan keeps two vertex arrays
  // in one view) when the new data has its exact layout (same type, count, tightly packed) and no other
  // user of the view overlaps that range.
  bool OverwriteOwnRange(const Json& accessor, const AccessorData& data) {
    Json& views = Array("bufferViews");
    const int v = IntAt(accessor, "bufferView");
    if (v < 0 || v >= static_cast<int>(views.size()) || accessor.contains("sparse") || accessor.value("normalized", false)) return false;
    if (IntAt(accessor, "componentType", 0) != data.component_type || Get(accessor, "type") != AccessorTypeName(data.components) ||
        accessor.value("count", size_t{0}) != data.count || data.count == 0) {
      return false;
    }
    const size_t elem = data.bytes.size() / data.count, stride = views[v].value("byteStride", elem);
    const size_t view_offset = views[v].value("byteOffset", size_t{0}), view_length = views[v].value("byteLength", size_t{0});
    const size_t begin = accessor.value("byteOffset", size_t{0}), end = begin + data.bytes.size();
    if (stride != elem || end > view_length || (view_offset + begin) % 4 != 0 || view_offset + end > bin_.size()) return false;
    for (const Json& image : Array("images")) {
      if (IntAt(image, "bufferView") == v) return false;
    }
    for (const Json& other : Array("accessors")) {
      if (&other == &accessor) continue;
      const Json& sparse = Get(other, "sparse");
      if (IntAt(Get(sparse, "indices"), "bufferView") == v || IntAt(Get(sparse, "values"), "bufferView") == v) return false;
      if (IntAt(other, "bufferView") != v) continue;
      const size_t o = other.value("byteOffset", size_t{0}), n = other.value("count", size_t{0}), e = ElementBytes(other);
      if (e == 0 || n == 0) return false;
      const size_t o_end = o + (n - 1) * stride + e;
      if (o < end && begin < o_end) return false;
    }
    std::memcpy(bin_.data() + view_offset + begin, data.bytes.data(), data.bytes.size());
    return true;
  }

  void PlaceData(Json& accessor, const AccessorData& data) {
    Json& views = Array("bufferViews");
    int v = IntAt(accessor, "bufferView");
    if (v >= 0 && v < static_cast<int>(view_refs_.size()) && view_refs_[v] > 1 && OverwriteOwnRange(accessor, data)) {
      if (data.min.empty()) accessor.erase("min"); else accessor["min"] = data.min;
      if (data.max.empty()) accessor.erase("max"); else accessor["max"] = data.max;
      return;
    }
    bool in_place = false;
    if (v >= 0 && v < static_cast<int>(views.size()) && view_refs_[v] == 1 && !data.bytes.empty()) {
      const size_t offset = views[v].value("byteOffset", size_t{0}), length = views[v].value("byteLength", size_t{0});
      in_place = data.bytes.size() <= length && offset % 4 == 0 && offset + length <= bin_.size();
      if (in_place) {
        std::memcpy(bin_.data() + offset, data.bytes.data(), data.bytes.size());
        views[v]["byteLength"] = data.bytes.size();
        views[v].erase("byteStride");
        if (data.target != 0) views[v]["target"] = data.target; else views[v].erase("target");
      }
    }
    if (!in_place) {
      if (v >= 0 && v < static_cast<int>(view_refs_.size())) --view_refs_[v];
      v = AppendView(data.bytes, data.target);
      ++view_refs_[v];
    }
    accessor["bufferView"] = v;
    accessor.erase("byteOffset");
    accessor.erase("normalized");
    accessor.erase("sparse");
    accessor["componentType"] = data.component_type;
    accessor["type"] = AccessorTypeName(data.components);
    accessor["count"] = data.count;
    if (data.min.empty()) accessor.erase("min"); else accessor["min"] = data.min;
    if (data.max.empty()) accessor.erase("max"); else accessor["max"] = data.max;
  }

  // The accessor that replaces `old` (-1: none): `old` itself, rewritten, when only the caller refers to
  // it; otherwise a new one (the same new one for the same data, so shared data stays shared).
  int SetAccessor(int old, const AccessorData& data) {
    Json& accessors = Array("accessors");
    const bool valid = old >= 0 && old < static_cast<int>(accessors.size());
    if (valid && accessor_refs_[old] == 1 && rewritten_.count(old) == 0) {
      PlaceData(accessors[old], data);
      rewritten_.insert(old);
      return old;
    }
    if (valid) {
      for (const auto& [bytes, index] : replacement_[old]) {
        if (bytes == data.bytes) {
          --accessor_refs_[old];
          ++accessor_refs_[index];
          return index;
        }
      }
    }
    if (valid) --accessor_refs_[old];
    accessors.push_back(Json::object());
    PlaceData(accessors.back(), data);
    accessor_refs_.push_back(1);
    const int index = static_cast<int>(accessor_refs_.size()) - 1;
    rewritten_.insert(index);
    if (valid) replacement_[old].emplace_back(data.bytes, index);
    return index;
  }

  void DropAccessor(Json& holder, const std::string& key) {
    const int a = IntAt(holder, key.c_str());
    if (a >= 0 && a < static_cast<int>(accessor_refs_.size())) --accessor_refs_[a];
    holder.erase(key);
  }

  // Each skin's slot of every skeleton joint (-1: not a slot), from the document's joint_of_slot.
  Status PrepareSlots() {
    slots_.resize(doc_.skins.size());
    slot_of_joint_.resize(doc_.skins.size());
    for (size_t s = 0; s < doc_.skins.size(); ++s) {
      const Skin& skin = doc_.skins[s];
      slots_[s] = skin.joint_of_slot;
      slot_of_joint_[s].assign(skin.skeleton.num_joints(), -1);
      for (size_t slot = 0; slot < slots_[s].size(); ++slot) {
        const int j = slots_[s][slot];
        if (j < 0 || j >= skin.skeleton.num_joints()) return OutOfRange("joint_of_slot[" + std::to_string(slot) + "] is out of range");
        slot_of_joint_[s][j] = static_cast<int>(slot);
      }
    }
    return Status::Ok();
  }

  // The file's weights of `r` break glTF's sum-to-one rule (the reader's tolerance) and can be repaired
  // (no all-zero row).
  static bool NeedsRenormalising(const MeshPrimitive& r) {
    if (r.weights.influences == 0) return false;
    const WeightSumStats stats = r.weights.SumStats(2e-6 * r.weights.influences);
    return stats.num_unnormalized > 0 && stats.num_zero == 0;
  }

  bool PrimitiveChanged(const MeshPrimitive& p, const MeshPrimitive& r) const {
    return !SamePoints(p.positions, r.positions) || !SamePoints(p.normals, r.normals) || p.colors.rows() != 0 ||
           p.indices != r.indices || !SameWeights(p.weights, r.weights) ||
           (SameWeights(p.weights, r.weights) && NeedsRenormalising(r)) || !SameTargets(p.morph_targets, r.morph_targets);
  }

  // The node's default morph weights where the document changed them (the node's own weights override
  // the mesh's, which other nodes may show).
  Status EditMorphWeights(const Mesh& mesh, const Mesh& read) {
    if (mesh.morph_weights == read.morph_weights) return Status::Ok();
    const size_t targets = mesh.primitives.empty() ? 0 : mesh.primitives[0].morph_targets.size();
    if (mesh.morph_weights.size() != targets) {
      return InvalidArgument(std::to_string(mesh.morph_weights.size()) + " morph weights for " + std::to_string(targets) +
                             " morph targets");
    }
    Json weights = Json::array();
    for (double w : mesh.morph_weights) {
      if (!(std::abs(w) <= std::numeric_limits<float>::max())) return InvalidArgument("a morph weight is not finite as a float");
      weights.push_back(w);
    }
    Array("nodes")[mesh.source_node]["weights"] = std::move(weights);
    return Status::Ok();
  }

  // A primitive's morph-target displacements where the document changed them (their count is the
  // file's: WhyNotEditable). A displacement removed is written as zeros: the same shape, and a target
  // keeps an attribute (glTF wants one).
  Status EditTargets(const MeshPrimitive& p, const MeshPrimitive& r, Json* prim) {
    Json& targets = (*prim)["targets"];
    const Eigen::Index nv = p.positions.rows();
    AccessorData data;
    for (size_t t = 0; t < p.morph_targets.size(); ++t) {
      const MorphTarget& mt = p.morph_targets[t];
      const MorphTarget& rt = r.morph_targets[t];
      for (const auto& [name, now, then] : {std::tuple<const char*, const Points3d*, const Points3d*>{"POSITION", &mt.positions, &rt.positions},
                                            {"NORMAL", &mt.normals, &rt.normals}}) {
        if (SameDisplacements(*now, *then)) continue;
        const Points3d zero = now->rows() == 0 ? Points3d::Zero(nv, 3) : Points3d();
        const MorphAttribute attribute = now == &mt.normals ? MorphAttribute::kNormals : MorphAttribute::kPositions;
        RIGSOLVE_RETURN_IF_ERROR(EncodeDisplacements(now->rows() == 0 ? zero : *now, nv, attribute, &data)
                                     .WithContext("morph target " + std::to_string(t) + " " + name));
        targets[t][name] = SetAccessor(IntAt(targets[t], name), data);
      }
    }
    return Status::Ok();
  }

  // The glTF mesh that node `n` may edit: `gm` itself when no other node shows it, else a copy (its
  // accessors shared, and counted so, until one is replaced), which node `n` then shows.
  int ShowMeshAlone(int n, int gm) {
    int users = 0;
    for (const Json& node : Array("nodes")) users += IntAt(node, "mesh") == gm;
    if (users <= 1) return gm;
    Json copy = Array("meshes")[gm];
    for (const Json& p : Get(copy, "primitives")) {
      for (const auto& [name, a] : Get(p, "attributes").items()) ++accessor_refs_.at(a.get<int>());
      if (p.contains("indices")) ++accessor_refs_.at(p["indices"].get<int>());
      for (const Json& t : Get(p, "targets")) {
        for (const auto& [name, a] : t.items()) ++accessor_refs_.at(a.get<int>());
      }
    }
    Array("meshes").push_back(std::move(copy));
    const int index = static_cast<int>(Array("meshes").size()) - 1;
    Array("nodes")[n]["mesh"] = index;
    return index;
  }

  Status EditMesh(const Mesh& mesh) {
    const Mesh& read = *FindReadMesh(read_, mesh.source_node);
    if (mesh.skin < 0) return BakeMesh(mesh);
    RIGSOLVE_RETURN_IF_ERROR(EditMorphWeights(mesh, read));
    bool changed = false;
    for (const MeshPrimitive& p : mesh.primitives) changed |= PrimitiveChanged(p, *FindReadPrimitive(read, p.source_primitive));
    if (!changed) return Status::Ok();
    RIGSOLVE_RETURN_IF_ERROR(CheckName(mesh.name, "mesh"));
    const int gm = ShowMeshAlone(mesh.source_node, mesh.source_mesh);
    for (const MeshPrimitive& p : mesh.primitives) {
      const MeshPrimitive& r = *FindReadPrimitive(read, p.source_primitive);
      if (!PrimitiveChanged(p, r)) continue;
      Json& prim = Array("meshes")[gm]["primitives"][p.source_primitive];
      RIGSOLVE_RETURN_IF_ERROR(EditPrimitive(mesh, p, r, &prim).WithContext("primitive " + std::to_string(p.source_primitive)));
    }
    return Status::Ok();
  }

  // A skinned mesh posed into world space: its node keeps its place, name and children but no longer
  // shows the mesh; a new root node (in every scene that showed it) shows a copy of the glTF mesh with
  // the posed POSITION and NORMAL, without JOINTS_n / WEIGHTS_n and tangents (not posed: a loss),
  // everything else (materials, UV sets, colours, morph targets) as it was.
  Status BakeMesh(const Mesh& mesh) {
    RIGSOLVE_RETURN_IF_ERROR(CheckName(mesh.name, "mesh"));
    Json& nodes = Array("nodes");
    const int n = mesh.source_node;
    const int gm = ShowMeshAlone(n, mesh.source_mesh);
    Json& primitives = Array("meshes")[gm]["primitives"];
    bool tangents = false;
    for (size_t p = 0; p < primitives.size(); ++p) {
      Json& attributes = primitives[p]["attributes"];
      std::vector<std::string> drop;
      for (const auto& [name, a] : attributes.items()) {
        if (name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0 || name == "TANGENT") drop.push_back(name);
        tangents |= name == "TANGENT";
      }
      for (const std::string& name : drop) DropAccessor(attributes, name);
    }
    for (const MeshPrimitive& p : mesh.primitives) {
      Json& attributes = primitives[p.source_primitive]["attributes"];
      const std::string where = "primitive " + std::to_string(p.source_primitive);
      AccessorData data;
      RIGSOLVE_RETURN_IF_ERROR(EncodePositions(p.positions, &data).WithContext(where));
      attributes["POSITION"] = SetAccessor(IntAt(attributes, "POSITION"), data);
      if (p.normals.rows() != 0) {
        RIGSOLVE_RETURN_IF_ERROR(EncodeNormals(p.normals, p.positions.rows(), &data).WithContext(where));
        attributes["NORMAL"] = SetAccessor(IntAt(attributes, "NORMAL"), data);
      }
      if (p.colors.rows() != 0) {
        RIGSOLVE_RETURN_IF_ERROR(EncodeColors(p.colors, p.positions.rows(), &data).WithContext(where));
        attributes["COLOR_0"] = SetAccessor(IntAt(attributes, "COLOR_0"), data);
      }
    }
    if (tangents) Loss("TANGENTS_NOT_POSED", "mesh '" + mesh.name + "': tangents are not posed; the baked mesh has none");
    Json node = {{"mesh", gm}};
    if (nodes[n].contains("name")) node["name"] = nodes[n]["name"];
    // The baked positions hold the document's morph weights; its targets stay, at those weights.
    if (!mesh.morph_weights.empty()) node["weights"] = mesh.morph_weights;
    else if (nodes[n].contains("weights")) node["weights"] = nodes[n]["weights"];
    nodes[n].erase("mesh");
    nodes[n].erase("skin");
    nodes[n].erase("weights");
    nodes.push_back(std::move(node));
    const int baked = static_cast<int>(nodes.size()) - 1;
    baked_node_[n] = baked;  // its weights channels follow the mesh
    // The scenes that show node n show it through its root.
    int root = n;
    for (bool moved = true; moved;) {
      moved = false;
      for (size_t p = 0; p < nodes.size() && !moved; ++p) {
        for (const Json& c : Get(nodes[p], "children")) {
          if (c.is_number_integer() && c.get<int>() == root) {
            root = static_cast<int>(p);
            moved = true;
            break;
          }
        }
      }
    }
    for (Json& scene : Array("scenes")) {
      bool shows = false;
      for (const Json& x : Get(scene, "nodes")) shows |= x.is_number_integer() && x.get<int>() == root;
      if (shows) scene["nodes"].push_back(baked);
    }
    return Status::Ok();
  }

  Status EditPrimitive(const Mesh& mesh, const MeshPrimitive& p, const MeshPrimitive& r, Json* prim) {
    Json& attributes = (*prim)["attributes"];
    const Eigen::Index nv = p.positions.rows();
    AccessorData data;
    if (!SamePoints(p.positions, r.positions)) {
      RIGSOLVE_RETURN_IF_ERROR(EncodePositions(p.positions, &data));
      attributes["POSITION"] = SetAccessor(IntAt(attributes, "POSITION"), data);
    }
    if (!SamePoints(p.normals, r.normals)) {
      if (p.normals.rows() == 0) {
        DropAccessor(attributes, "NORMAL");
      } else {
        RIGSOLVE_RETURN_IF_ERROR(EncodeNormals(p.normals, nv, &data));
        attributes["NORMAL"] = SetAccessor(IntAt(attributes, "NORMAL"), data);
      }
    }
    if (p.colors.rows() != 0) {
      if (attributes.contains("COLOR_0")) {
        Loss("COLOR_0_REPLACED", "mesh '" + mesh.name + "' primitive " + std::to_string(p.source_primitive) +
                                     ": the file's COLOR_0 is replaced by the document's colours");
      }
      RIGSOLVE_RETURN_IF_ERROR(EncodeColors(p.colors, nv, &data));
      attributes["COLOR_0"] = SetAccessor(IntAt(attributes, "COLOR_0"), data);
    }
    if (p.indices != r.indices) {
      if (p.indices.empty()) {
        if (nv % 3 != 0) return InvalidArgument("non-indexed primitive has " + std::to_string(nv) + " vertices, not a multiple of 3");
        DropAccessor(*prim, "indices");
      } else {
        RIGSOLVE_RETURN_IF_ERROR(EncodeIndices(p.indices, static_cast<size_t>(nv), &data));
        (*prim)["indices"] = SetAccessor(IntAt(*prim, "indices"), data);
      }
      prim->erase("mode");  // triangle lists (strips and fans were read as lists)
    }
    if (!SameTargets(p.morph_targets, r.morph_targets)) RIGSOLVE_RETURN_IF_ERROR(EditTargets(p, r, prim));
    if (!SameWeights(p.weights, r.weights)) {
      RIGSOLVE_RETURN_IF_ERROR(EditWeights(mesh, p, &attributes));
    } else if (NeedsRenormalising(r)) {
      RIGSOLVE_RETURN_IF_ERROR(EditWeights(mesh, p, &attributes));
      if (summary_ != nullptr) {
        summary_->repairs.push_back({"WEIGHTS_RENORMALISED", "mesh '" + mesh.name + "' primitive " + std::to_string(p.source_primitive) + ": " +
                                     std::to_string(r.weights.SumStats(2e-6 * r.weights.influences).num_unnormalized) +
                                     " vertices' weights did not sum to one; written renormalised"});
      }
    }
    return Status::Ok();
  }

  Status EditWeights(const Mesh& mesh, const MeshPrimitive& p, Json* attributes) {
    const int s = mesh.skin;
    const Skeleton& skeleton = doc_.skins[s].skeleton;
    RIGSOLVE_RETURN_IF_ERROR(p.weights.Validate(skeleton.num_joints()).WithContext("weights"));
    // Joints the skin did not list get a slot of their own (and the skin new inverse bind matrices).
    for (size_t i = 0; i < p.weights.joints.size(); ++i) {
      const int j = p.weights.joints[i];
      if (p.weights.weights[i] > 0 && slot_of_joint_[s][j] < 0) {
        slot_of_joint_[s][j] = static_cast<int>(slots_[s].size());
        slots_[s].push_back(j);
      }
    }
    const int sets = options_.influence_sets;
    std::vector<AccessorData> joints, weights;
    RIGSOLVE_RETURN_IF_ERROR(EncodeWeights(p.weights, p.positions.rows(), skeleton.num_joints(), sets, slot_of_joint_[s],
                                           &joints, &weights));
    for (int set = 0; set < sets; ++set) {
      const std::string n = std::to_string(set);
      (*attributes)["JOINTS_" + n] = SetAccessor(IntAt(*attributes, ("JOINTS_" + n).c_str()), joints[set]);
      (*attributes)["WEIGHTS_" + n] = SetAccessor(IntAt(*attributes, ("WEIGHTS_" + n).c_str()), weights[set]);
    }
    for (int set = sets; attributes->contains("JOINTS_" + std::to_string(set)) ||
                         attributes->contains("WEIGHTS_" + std::to_string(set)); ++set) {
      DropAccessor(*attributes, "JOINTS_" + std::to_string(set));
      DropAccessor(*attributes, "WEIGHTS_" + std::to_string(set));
    }
    return Status::Ok();
  }

  // Joint nodes' transforms and names where the document changed them; the joint list and inverse bind
  // matrices where they changed or slots were added.
  Status EditSkin(int s) {
    const Skin& skin = doc_.skins[s];
    const Skin& read = *FindReadSkin(read_, skin.source_skin);
    const Skeleton& k = skin.skeleton;
    Json& nodes = Array("nodes");
    for (int j = 0; j < k.num_joints(); ++j) {
      Json& node = nodes[k.source_index(j)];
      const std::string where = "joint " + std::to_string(j) + " ('" + k.name(j) + "')";
      if (!SameTransform(k.rest_local(j), read.skeleton.rest_local(j))) {
        const Transform<double>& t = k.rest_local(j);
        if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite()) {
          return InvalidArgument(where + ": rest transform is not finite");
        }
        SetTrs(t, &node);
      }
      if (k.name(j) != read.skeleton.name(j)) {
        RIGSOLVE_RETURN_IF_ERROR(CheckName(k.name(j), where));
        node["name"] = k.name(j);
      }
    }
    bool binds_changed = slots_[s] != read.joint_of_slot;
    for (int j : slots_[s]) binds_changed |= !(k.inverse_bind(j).matrix() == read.skeleton.inverse_bind(j).matrix());
    if (!binds_changed) return Status::Ok();
    Json& gskin = Array("skins")[skin.source_skin];
    Json joints = Json::array();
    std::vector<Affine3<double>> binds;
    for (int j : slots_[s]) {
      joints.push_back(k.source_index(j));
      binds.push_back(k.inverse_bind(j));
    }
    gskin["joints"] = std::move(joints);
    // Added slots may lie above the skin's `skeleton` node, which must be a common root: the skeleton's
    // root (joint 0, depth-first) is one.
    if (slots_[s].size() > read.joint_of_slot.size() && gskin.contains("skeleton")) gskin["skeleton"] = k.source_index(0);
    AccessorData data;
    RIGSOLVE_RETURN_IF_ERROR(EncodeMatrices(binds, "joint", &data));
    gskin["inverseBindMatrices"] = SetAccessor(IntAt(gskin, "inverseBindMatrices"), data);
    return Status::Ok();
  }

  // glTF forbids animating a node given by a matrix: such a node targeted by a channel written here gets
  // the same transform as translation, rotation and scale (the reader's decomposition of its matrix).
  Status MatrixToTrs(int node_index) {
    Json& node = Array("nodes")[node_index];
    if (!node.contains("matrix")) return Status::Ok();
    for (const Skin& skin : doc_.skins) {
      const int j = skin.skeleton.FindSource(node_index);
      if (j < 0) continue;
      SetTrs(skin.skeleton.rest_local(j), &node);
      return Status::Ok();
    }
    return InvalidArgument("node " + std::to_string(node_index) + " is given by a matrix and in no skin: it cannot be animated");
  }

  static void SetTrs(const Transform<double>& t, Json* node) {
    node->erase("matrix");
    (*node)["translation"] = {t.translation.x(), t.translation.y(), t.translation.z()};
    (*node)["rotation"] = {t.rotation.x(), t.rotation.y(), t.rotation.z(), t.rotation.w()};
    (*node)["scale"] = {t.scale.x(), t.scale.y(), t.scale.z()};
  }

  // The morph targets of node n's mesh in the file (0 without a mesh).
  int FileTargetCount(int n) {
    const int gm = IntAt(Array("nodes")[n], "mesh");
    if (gm < 0 || gm >= static_cast<int>(Array("meshes").size())) return 0;
    const Json& primitives = Get(Array("meshes")[gm], "primitives");
    return primitives.empty() ? 0 : static_cast<int>(Get(primitives[0], "targets").size());
  }

  // An animation's morph-weight channels (one per node, the later winning, as SampleMorphWeights does).
  Status NewMorphChannels(const Animation& a, std::vector<std::pair<std::vector<uint8_t>, int>>* input_of_times,
                          Json* samplers, Json* channels) {
    std::map<int, size_t> channel_of_node;
    std::vector<int> order;
    const int num_nodes = static_cast<int>(Array("nodes").size());
    for (size_t i = 0; i < a.morph_channels.size(); ++i) {
      const MorphWeightChannel& c = a.morph_channels[i];
      const std::string where = "morph weight channel " + std::to_string(i);
      if (c.target < 0 || c.target >= num_nodes) {
        return OutOfRange(where + " targets node " + std::to_string(c.target) + ", not in the file");
      }
      const int node = NodeShowing(c.target);
      if (FileTargetCount(node) != c.num_weights) {
        return InvalidArgument(where + " has " + std::to_string(c.num_weights) + " weights; node " + std::to_string(node) +
                               "'s mesh has " + std::to_string(FileTargetCount(node)) + " morph targets");
      }
      if (channel_of_node.emplace(node, i).second) order.push_back(node);
      else channel_of_node[node] = i;
    }
    for (int node : order) {
      const size_t i = channel_of_node[node];
      AccessorData times, values;
      Interpolation interpolation;
      RIGSOLVE_RETURN_IF_ERROR(EncodeMorphChannel(a.morph_channels[i], &times, &values, &interpolation)
                                   .WithContext("morph weight channel " + std::to_string(i)));
      auto t = std::find_if(input_of_times->begin(), input_of_times->end(), [&](const auto& e) { return e.first == times.bytes; });
      if (t == input_of_times->end()) t = input_of_times->insert(t, {times.bytes, SetAccessor(-1, times)});
      samplers->push_back({{"input", t->second}, {"output", SetAccessor(-1, values)}, {"interpolation", InterpolationName(interpolation)}});
      channels->push_back({{"sampler", samplers->size() - 1}, {"target", {{"node", node}, {"path", "weights"}}}});
    }
    return Status::Ok();
  }

  // One animation of the document, written anew: its channels (one per target and path, the later
  // winning, as SampleAnimation does), then the channels of `carried` that rigsolve does not read.
  Status NewAnimation(const Animation& a, const Json* carried, Json* out) {
    RIGSOLVE_RETURN_IF_ERROR(a.Validate());
    RIGSOLVE_RETURN_IF_ERROR(CheckName(a.name, "animation"));
    std::map<std::pair<int, int>, size_t> channel_of_target;
    std::vector<std::pair<int, int>> order;
    const int num_nodes = static_cast<int>(Array("nodes").size());
    for (size_t i = 0; i < a.channels.size(); ++i) {
      const AnimationChannel& c = a.channels[i];
      if (c.target < 0 || c.target >= num_nodes) {
        return OutOfRange("channel " + std::to_string(i) + " targets node " + std::to_string(c.target) + ", not in the file");
      }
      RIGSOLVE_RETURN_IF_ERROR(MatrixToTrs(c.target));
      const std::pair<int, int> key(c.target, static_cast<int>(c.path));
      if (channel_of_target.emplace(key, i).second) order.push_back(key);
      else channel_of_target[key] = i;
    }
    Json samplers = Json::array(), channels = Json::array();
    std::vector<std::pair<std::vector<uint8_t>, int>> input_of_times;  // shared key-time accessors
    for (const auto& key : order) {
      const size_t i = channel_of_target[key];
      const AnimationChannel& c = a.channels[i];
      AccessorData times, values;
      Interpolation interpolation;
      RIGSOLVE_RETURN_IF_ERROR(EncodeChannel(c, &times, &values, &interpolation)
                                   .WithContext("channel " + std::to_string(i) + " (" + ChannelPathName(c.path) + ")"));
      auto t = std::find_if(input_of_times.begin(), input_of_times.end(), [&](const auto& e) { return e.first == times.bytes; });
      if (t == input_of_times.end()) t = input_of_times.insert(t, {times.bytes, SetAccessor(-1, times)});
      samplers.push_back({{"input", t->second}, {"output", SetAccessor(-1, values)}, {"interpolation", InterpolationName(interpolation)}});
      channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", c.target}, {"path", ChannelPathName(c.path)}}}});
    }
    RIGSOLVE_RETURN_IF_ERROR(NewMorphChannels(a, &input_of_times, &samplers, &channels));
    if (carried != nullptr) {
      const Json& old_samplers = Get(*carried, "samplers");
      for (const Json& c : carried->value("channels", Json::array())) {
        const Json& target_path = Get(Get(c, "target"), "path");
        const std::string path = target_path.is_string() ? target_path.get<std::string>() : "";
        const int sampler = IntAt(c, "sampler");
        if (path == "translation" || path == "rotation" || path == "scale" || path == "weights") continue;
        if (sampler < 0 || sampler >= static_cast<int>(old_samplers.size())) continue;
        samplers.push_back(old_samplers[sampler]);
        Json copy = c;
        copy["sampler"] = samplers.size() - 1;
        channels.push_back(std::move(copy));
      }
    }
    *out = carried != nullptr ? *carried : Json::object();
    (*out)["name"] = a.name;
    (*out)["samplers"] = std::move(samplers);
    (*out)["channels"] = std::move(channels);
    return Status::Ok();
  }

  // Weights channels of a mesh that BakeMesh moved to a new node target that node.
  void RetargetBakedWeights(Json* animation) const {
    if (baked_node_.empty() || !animation->contains("channels")) return;
    for (Json& c : (*animation)["channels"]) {
      const Json& target = Get(c, "target");
      const Json& path = Get(target, "path");
      const auto moved = baked_node_.find(IntAt(target, "node"));
      if (path.is_string() && path.get<std::string>() == "weights" && moved != baked_node_.end()) {
        c["target"]["node"] = moved->second;
      }
    }
  }
  int NodeShowing(int node) const {
    const auto moved = baked_node_.find(node);
    return moved == baked_node_.end() ? node : moved->second;
  }

  // Animations equal to ones read pass through; others are written anew, carrying what rigsolve does not
  // read from the file's animation of the same name.
  Status EditAnimations() {
    const Json source = Array("animations");
    std::vector<bool> used(source.size(), false);
    Json out = Json::array();
    for (size_t i = 0; i < doc_.animations.size(); ++i) {
      const Animation& a = doc_.animations[i];
      size_t match = source.size();
      for (size_t r = 0; r < read_.animations.size() && r < source.size() && match == source.size(); ++r) {
        if (!used[r] && SameAnimation(a, read_.animations[r])) match = r;
      }
      if (match < source.size()) {
        used[match] = true;
        out.push_back(source[match]);
        RetargetBakedWeights(&out.back());
        continue;
      }
      const Json* carried = nullptr;
      for (size_t r = 0; r < read_.animations.size() && r < source.size() && carried == nullptr; ++r) {
        if (!used[r] && read_.animations[r].name == a.name) {
          used[r] = true;
          carried = &source[r];
        }
      }
      Json anim;
      RIGSOLVE_RETURN_IF_ERROR(NewAnimation(a, carried, &anim).WithContext("animation " + std::to_string(i) + " ('" + a.name + "')"));
      if (!anim["channels"].empty()) out.push_back(std::move(anim));
    }
    if (out.empty()) j_.erase("animations");
    else j_["animations"] = std::move(out);
    return Status::Ok();
  }

  const GltfDocument& doc_;
  const GltfDocument& read_;
  const GltfSource& src_;
  const GltfWriteOptions& options_;
  GltfWriteSummary* summary_;
  Json j_;
  std::vector<uint8_t> bin_;
  std::vector<int> accessor_refs_, view_refs_;
  std::set<int> rewritten_;                                   // accessors written by this edit
  // Per shared accessor replaced: the new accessors by their data (so that shared data stays shared).
  std::map<int, std::vector<std::pair<std::vector<uint8_t>, int>>> replacement_;
  std::vector<std::vector<int>> slots_;                       // per skin: skeleton joint of each slot
  std::vector<std::vector<int>> slot_of_joint_;               // per skin: slot of each joint, -1 if none
  std::map<int, int> baked_node_;                             // node of a baked mesh -> the node now showing it
};

void AppendU32(std::vector<uint8_t>* out, uint32_t v) {
  const uint8_t b[4] = {uint8_t(v), uint8_t(v >> 8), uint8_t(v >> 16), uint8_t(v >> 24)};
  out->insert(out->end(), b, b + 4);
}

}  // namespace

std::string WhyNotEditable(const GltfDocument& doc) {
  if (doc.source == nullptr) return "the document was not read from a file";
  const GltfDocument& read = doc.source->as_read;
  std::set<int> skins, nodes;
  for (const Skin& skin : doc.skins) {
    const Skin* r = FindReadSkin(read, skin.source_skin);
    if (r == nullptr) return "skin '" + skin.name + "' is not one of the file's";
    if (!skins.insert(skin.source_skin).second) return "skin '" + skin.name + "' is in the document twice";
    if (!SameJoints(skin.skeleton, r->skeleton)) return "skin '" + skin.name + "' has other joints than the file's";
  }
  for (const Mesh& mesh : doc.meshes) {
    const Mesh* r = FindReadMesh(read, mesh.source_node);
    if (r == nullptr || r->source_mesh != mesh.source_mesh) return "mesh '" + mesh.name + "' is not one of the file's";
    if (!nodes.insert(mesh.source_node).second) return "mesh '" + mesh.name + "' is in the document twice";
    const bool baked = mesh.skin == -1;  // posed into world space: written as a static mesh
    if (!baked && (mesh.skin < 0 || mesh.skin >= static_cast<int>(doc.skins.size()) ||
                   doc.skins[mesh.skin].source_skin != read.skins.at(r->skin).source_skin)) {
      return "mesh '" + mesh.name + "' is bound to another skin than in the file";
    }
    std::set<int> primitives;
    for (const MeshPrimitive& p : mesh.primitives) {
      const MeshPrimitive* rp = FindReadPrimitive(*r, p.source_primitive);
      if (rp == nullptr || !primitives.insert(p.source_primitive).second) {
        return "mesh '" + mesh.name + "' has a primitive that is not one of the file's";
      }
      if (p.positions.rows() != rp->positions.rows()) {
        return "mesh '" + mesh.name + "' primitive " + std::to_string(p.source_primitive) + " has another vertex count";
      }
      if (p.morph_targets.size() != rp->morph_targets.size()) {
        return "mesh '" + mesh.name + "' primitive " + std::to_string(p.source_primitive) + " has another number of morph targets";
      }
    }
    if (primitives.size() != r->primitives.size()) return "mesh '" + mesh.name + "' lost primitives";
  }
  for (const Mesh& r : read.meshes) {
    if (nodes.count(r.source_node) == 0) return "mesh '" + r.name + "' of the file is not in the document";
  }
  return "";
}

Result<std::vector<uint8_t>> EditGlb(const GltfDocument& document, const GltfWriteOptions& options,
                                     GltfWriteSummary* summary) {
  if (options.influence_sets < 1 || options.influence_sets > kMaxInfluenceSets) {
    return InvalidArgument("influence_sets is " + std::to_string(options.influence_sets) + "; expected 1 to " +
                           std::to_string(kMaxInfluenceSets));
  }
  Editor editor(document, options, summary);
  Result<std::vector<uint8_t>> bytes = editor.Run();
  if (bytes.ok() && summary != nullptr) summary->edited_source = true;
  return bytes;
}

std::vector<uint8_t> GlbBytes(const std::string& json, const std::vector<uint8_t>& bin) {
  const size_t json_padded = (json.size() + 3) & ~size_t{3}, bin_padded = (bin.size() + 3) & ~size_t{3};
  const size_t total = 12 + 8 + json_padded + (bin.empty() ? 0 : 8 + bin_padded);
  std::vector<uint8_t> out;
  out.reserve(total);
  AppendU32(&out, 0x46546C67);  // "glTF"
  AppendU32(&out, 2);
  AppendU32(&out, static_cast<uint32_t>(total));
  AppendU32(&out, static_cast<uint32_t>(json_padded));
  AppendU32(&out, 0x4E4F534A);  // "JSON"
  out.insert(out.end(), json.begin(), json.end());
  out.resize(20 + json_padded, ' ');
  if (!bin.empty()) {
    AppendU32(&out, static_cast<uint32_t>(bin_padded));
    AppendU32(&out, 0x004E4942);  // "BIN\0"
    out.insert(out.end(), bin.begin(), bin.end());
    out.resize(total, 0);
  }
  return out;
}

}  // namespace rigsolve::io_internal

namespace rigsolve {

std::vector<Diagnostic> GltfUncarriedParts(const GltfDocument& document) {
  using Json = nlohmann::json;
  using io_internal::Get;
  using io_internal::IntAt;
  std::vector<Diagnostic> parts;
  if (document.source == nullptr) return parts;
  const Json& j = document.source->json;
  auto count = [&](const char* key) { return j.contains(key) && j[key].is_array() ? static_cast<int>(j[key].size()) : 0; };
  auto add = [&](const char* code, int n, const std::string& what) {
    if (n > 0) parts.push_back({code, std::to_string(n) + " " + what});
  };
  add("MATERIALS", count("materials"), "materials");
  add("TEXTURES", count("textures"), "textures");
  add("IMAGES", count("images"), "images");
  int uv = 0, colors = 0, tangents = 0, target_attributes = 0, unskinned = 0;
  std::set<int> skinned_meshes;
  for (const Json& node : Get(j, "nodes")) {
    if (node.contains("skin")) skinned_meshes.insert(io_internal::IntAt(node, "mesh"));
  }
  const Json& meshes = Get(j, "meshes");
  for (size_t m = 0; m < meshes.size(); ++m) {
    if (skinned_meshes.count(static_cast<int>(m)) == 0) ++unskinned;
    for (const Json& p : Get(meshes[m], "primitives")) {
      for (const auto& [name, a] : Get(p, "attributes").items()) {
        uv += name.rfind("TEXCOORD_", 0) == 0;
        colors += name.rfind("COLOR_", 0) == 0;
        tangents += name == "TANGENT";
      }
      // POSITION and NORMAL displacements are the document's (MeshPrimitive::morph_targets).
      for (const Json& t : Get(p, "targets")) {
        for (const auto& [name, a] : t.items()) target_attributes += name != "POSITION" && name != "NORMAL";
      }
    }
  }
  add("UV_SETS", uv, "UV sets (TEXCOORD_n) over all primitives");
  add("VERTEX_COLORS", colors, "vertex colour sets (COLOR_n)");
  add("TANGENTS", tangents, "primitives with tangents");
  add("MORPH_TARGET_ATTRIBUTES", target_attributes, "morph-target displacements other than POSITION and NORMAL (tangents)");
  add("UNSKINNED_MESHES", unskinned, "unskinned meshes");
  add("CAMERAS", count("cameras"), "cameras");
  const Json& ext = Get(j, "extensions");
  add("LIGHTS", static_cast<int>(Get(Get(ext, "KHR_lights_punctual"), "lights").size()), "lights");
  std::string others;
  for (const Json& e : Get(j, "extensionsUsed")) {
    if (e.is_string() && e.get<std::string>() != "KHR_lights_punctual") others += (others.empty() ? "" : ", ") + e.get<std::string>();
  }
  if (!others.empty()) parts.push_back({"EXTENSIONS", "extensions " + others});
  return parts;
}

}  // namespace rigsolve
