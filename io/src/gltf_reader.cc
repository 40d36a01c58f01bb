// glTF 2.0 reader: tinygltf parses the JSON and the buffers; everything the spec says about accessors,
// the node hierarchy, skins and animations is applied and checked here, so that a malformed file gives
// one clear Status instead of a crash (tinygltf does not bound-check accessors nor apply sparse data).
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <unordered_map>

#include "gltf_source.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve {
namespace {

constexpr int kTriangles = TINYGLTF_MODE_TRIANGLES;

std::string Str(int64_t v) { return std::to_string(v); }

int ComponentSize(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
  }
}

int NumComponents(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT2: return 4;
    case TINYGLTF_TYPE_MAT3: return 9;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
  }
}

// One component at `p`, decoded; normalized integers map to [0, 1] or [-1, 1] as the spec's table says.
double DecodeComponent(const unsigned char* p, int component_type, bool normalized) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      int8_t v; std::memcpy(&v, p, 1);
      return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      int16_t v; std::memcpy(&v, p, 2);
      return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      uint16_t v; std::memcpy(&v, p, 2);
      return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      uint32_t v; std::memcpy(&v, p, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float v; std::memcpy(&v, p, 4);
      return v;
    }
  }
  return 0;
}

class Reader {
 public:
  Reader(const tinygltf::Model& model, const GltfReadOptions& options) : m_(model), options_(options) {}

  Result<GltfDocument> Read() {
    RIGSOLVE_RETURN_IF_ERROR(ReadHierarchy());
    for (int s = 0; s < static_cast<int>(m_.skins.size()); ++s) RIGSOLVE_RETURN_IF_ERROR(ReadSkin(s));
    for (int n = 0; n < static_cast<int>(m_.nodes.size()); ++n) RIGSOLVE_RETURN_IF_ERROR(ReadMeshNode(n));
    for (int a = 0; a < static_cast<int>(m_.animations.size()); ++a) RIGSOLVE_RETURN_IF_ERROR(ReadAnimation(a));
    return std::move(doc_);
  }

 private:
  void Diagnose(std::string code, std::string message) { doc_.diagnostics.push_back({std::move(code), std::move(message)}); }

  // Reads accessor `index` as count x components doubles (row-major), applying sparse substitution.
  // `allowed_types` lists the accessor types the caller accepts.
  Status ReadAccessor(int index, std::initializer_list<int> allowed_types, const std::string& what,
                      std::vector<double>* out, int* components, int64_t* count) {
    const std::string label = what + " (accessor " + Str(index) + ")";
    if (index < 0 || index >= static_cast<int>(m_.accessors.size())) {
      return OutOfRange(what + ": accessor index " + Str(index) + " is out of range");
    }
    const tinygltf::Accessor& a = m_.accessors[index];
    if (std::find(allowed_types.begin(), allowed_types.end(), a.type) == allowed_types.end()) {
      return InvalidArgument(label + ": unexpected accessor type " + Str(a.type));
    }
    const int nc = NumComponents(a.type);
    const int cs = ComponentSize(a.componentType);
    if (nc == 0 || cs == 0) return InvalidArgument(label + ": invalid component type " + Str(a.componentType));
    if ((a.type == TINYGLTF_TYPE_MAT2 || a.type == TINYGLTF_TYPE_MAT3) && cs < 4) {
      return Unimplemented(label + ": padded byte/short matrices are not supported");
    }
    const int64_t n = static_cast<int64_t>(a.count);
    if (n < 0 || n > options_.max_accessor_elements) {
      return InvalidArgument(label + ": count " + Str(n) + " exceeds the limit of " +
                             Str(options_.max_accessor_elements) + " elements");
    }
    *components = nc;
    *count = n;
    const int64_t elem = static_cast<int64_t>(nc) * cs;
    const unsigned char* base = nullptr;
    int64_t stride = 0, offset = 0;
    if (a.bufferView >= 0) {
      // Extents first: a small file must not make the reader allocate for a count its data cannot hold.
      int64_t view_length = 0;
      RIGSOLVE_RETURN_IF_ERROR(View(a.bufferView, label, &base, &view_length, &stride));
      if (stride == 0) stride = elem;
      if (stride < elem) return InvalidArgument(label + ": byteStride " + Str(stride) + " is smaller than an element");
      offset = static_cast<int64_t>(a.byteOffset);
      // offset + (n - 1) * stride + elem <= view_length, written so that nothing can overflow.
      if (n > 0 && (offset < 0 || offset > view_length - elem || (n - 1) > (view_length - elem - offset) / stride)) {
        return DataLoss(label + ": " + Str(n) + " elements at offset " + Str(offset) + " run past the end of buffer view " +
                        Str(a.bufferView) + " (" + Str(view_length) + " bytes)");
      }
    }
    out->assign(static_cast<size_t>(n) * nc, 0.0);
    if (a.bufferView >= 0) {
      for (int64_t i = 0; i < n; ++i) {
        const unsigned char* p = base + offset + i * stride;
        for (int c = 0; c < nc; ++c) (*out)[i * nc + c] = DecodeComponent(p + c * cs, a.componentType, a.normalized);
      }
    }
    if (a.sparse.isSparse) RIGSOLVE_RETURN_IF_ERROR(ApplySparse(a, label, nc, cs, out));
    for (double v : *out) {
      if (!std::isfinite(v)) return InvalidArgument(label + ": holds NaN or Inf");
    }
    return Status::Ok();
  }

  Status View(int view_index, const std::string& label, const unsigned char** base, int64_t* length, int64_t* stride) {
    if (view_index < 0 || view_index >= static_cast<int>(m_.bufferViews.size())) {
      return OutOfRange(label + ": buffer view " + Str(view_index) + " is out of range");
    }
    const tinygltf::BufferView& v = m_.bufferViews[view_index];
    if (v.buffer < 0 || v.buffer >= static_cast<int>(m_.buffers.size())) {
      return OutOfRange(label + ": buffer view " + Str(view_index) + " names missing buffer " + Str(v.buffer));
    }
    const auto& data = m_.buffers[v.buffer].data;
    if (v.byteOffset + v.byteLength > data.size() || v.byteOffset + v.byteLength < v.byteOffset) {
      return DataLoss(label + ": buffer view " + Str(view_index) + " (offset " + Str(v.byteOffset) + ", length " +
                      Str(v.byteLength) + ") runs past the end of buffer " + Str(v.buffer) + " (" + Str(data.size()) +
                      " bytes)");
    }
    *base = data.data() + v.byteOffset;
    *length = static_cast<int64_t>(v.byteLength);
    *stride = static_cast<int64_t>(v.byteStride);
    return Status::Ok();
  }

  Status ApplySparse(const tinygltf::Accessor& a, const std::string& label, int nc, int cs, std::vector<double>* out) {
    const int64_t k = a.sparse.count;
    const int64_t n = static_cast<int64_t>(a.count);
    if (k < 1 || k > n) return InvalidArgument(label + ": sparse count " + Str(k) + " is not in [1, " + Str(n) + "]");
    const unsigned char *ibase = nullptr, *vbase = nullptr;
    int64_t ilen = 0, vlen = 0, unused = 0;
    RIGSOLVE_RETURN_IF_ERROR(View(a.sparse.indices.bufferView, label + " sparse indices", &ibase, &ilen, &unused));
    RIGSOLVE_RETURN_IF_ERROR(View(a.sparse.values.bufferView, label + " sparse values", &vbase, &vlen, &unused));
    const int ics = ComponentSize(a.sparse.indices.componentType);
    if (a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        a.sparse.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      return InvalidArgument(label + ": sparse indices must be unsigned integers");
    }
    const int64_t ioff = a.sparse.indices.byteOffset, voff = a.sparse.values.byteOffset;
    if (ioff < 0 || ioff + k * ics > ilen) return DataLoss(label + ": sparse indices run past their buffer view");
    if (voff < 0 || voff + k * nc * cs > vlen) return DataLoss(label + ": sparse values run past their buffer view");
    int64_t previous = -1;
    for (int64_t i = 0; i < k; ++i) {
      const int64_t target = static_cast<int64_t>(DecodeComponent(ibase + ioff + i * ics, a.sparse.indices.componentType, false));
      if (target >= n || target <= previous) {
        return InvalidArgument(label + ": sparse index " + Str(target) + " is out of range or not increasing");
      }
      previous = target;
      for (int c = 0; c < nc; ++c) {
        (*out)[target * nc + c] = DecodeComponent(vbase + voff + (i * nc + c) * cs, a.componentType, a.normalized);
      }
    }
    return Status::Ok();
  }

  std::string NodeLabel(int n) const {
    return "node " + Str(n) + (m_.nodes[n].name.empty() ? "" : " ('" + m_.nodes[n].name + "')");
  }

  Status ReadHierarchy() {
    const int n = static_cast<int>(m_.nodes.size());
    parent_.assign(n, kNoParent);
    local_.resize(n);
    for (int i = 0; i < n; ++i) {
      const tinygltf::Node& node = m_.nodes[i];
      for (int c : node.children) {
        if (c < 0 || c >= n) return OutOfRange(NodeLabel(i) + ": child index " + Str(c) + " is out of range");
        if (c == i) return InvalidArgument(NodeLabel(i) + " is its own child");
        if (parent_[c] != kNoParent) return InvalidArgument(NodeLabel(c) + " has two parents (" + Str(parent_[c]) + " and " + Str(i) + ")");
        parent_[c] = i;
      }
      Transform<double>& t = local_[i];
      if (node.matrix.size() == 16) {
        Affine3<double> m;
        Eigen::Matrix4d full = Eigen::Map<const Eigen::Matrix4d>(node.matrix.data());  // column-major
        if (!full.allFinite()) return InvalidArgument(NodeLabel(i) + ": matrix holds NaN or Inf");
        if ((full.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-6) {
          return InvalidArgument(NodeLabel(i) + ": matrix is projective (last row is not 0 0 0 1)");
        }
        m.matrix() = full.topRows<3>();
        if (!DecomposeTrs(m, &t, 1e-4)) {
          return InvalidArgument(NodeLabel(i) + ": matrix is not decomposable into translation, rotation and scale");
        }
      } else if (!node.matrix.empty()) {
        return InvalidArgument(NodeLabel(i) + ": matrix has " + Str(node.matrix.size()) + " numbers, not 16");
      } else {
        if (node.translation.size() == 3) t.translation = Eigen::Vector3d(node.translation.data());
        else if (!node.translation.empty()) return InvalidArgument(NodeLabel(i) + ": translation must have 3 numbers");
        if (node.rotation.size() == 4) t.rotation = Quaternion<double>(Eigen::Vector4d(node.rotation.data()));
        else if (!node.rotation.empty()) return InvalidArgument(NodeLabel(i) + ": rotation must have 4 numbers");
        if (node.scale.size() == 3) t.scale = Eigen::Vector3d(node.scale.data());
        else if (!node.scale.empty()) return InvalidArgument(NodeLabel(i) + ": scale must have 3 numbers");
        if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite()) {
          return InvalidArgument(NodeLabel(i) + ": translation, rotation or scale holds NaN or Inf");
        }
        const double qn = t.rotation.norm();
        if (std::abs(qn - 1.0) > 1e-3) {
          return InvalidArgument(NodeLabel(i) + ": rotation is not a unit quaternion (norm " + std::to_string(qn) + ")");
        }
        t.rotation.normalize();
      }
    }
    // A cycle leaves every node on it with a parent. Walk up from each node until a node whose root is
    // known, marking the path, so that every node is visited once: linear time and no recursion even for
    // a 100k-deep chain (walking to the top from every node was quadratic). Meeting a node of the
    // current path again is a cycle.
    constexpr int kUnvisited = -1, kOnPath = -2;
    root_.assign(n, kUnvisited);
    std::vector<int> path;
    for (int i = 0; i < n; ++i) {
      path.clear();
      int x = i;
      while (root_[x] == kUnvisited && parent_[x] != kNoParent) {
        root_[x] = kOnPath;
        path.push_back(x);
        x = parent_[x];
      }
      if (root_[x] == kOnPath) return InvalidArgument(NodeLabel(x) + " is on a cycle of the node hierarchy");
      if (root_[x] == kUnvisited) root_[x] = x;  // a root
      for (int p : path) root_[p] = root_[x];
    }
    return Status::Ok();
  }

  int Root(int node) const { return root_[node]; }

  Status ReadSkin(int s) {
    const tinygltf::Skin& skin = m_.skins[s];
    const std::string label = "skin " + Str(s) + (skin.name.empty() ? "" : " ('" + skin.name + "')");
    const int n = static_cast<int>(m_.nodes.size());
    if (skin.joints.empty()) return InvalidArgument(label + ": has no joints");
    std::set<int> unique;
    for (int j : skin.joints) {
      if (j < 0 || j >= n) return OutOfRange(label + ": joint node " + Str(j) + " is out of range");
      if (!unique.insert(j).second) return InvalidArgument(label + ": joint node " + Str(j) + " is listed twice");
    }
    const int root = Root(skin.joints[0]);
    for (int j : skin.joints) {
      if (Root(j) != root) {
        return InvalidArgument(label + ": joints are not in one tree (" + NodeLabel(j) + " and " +
                               NodeLabel(skin.joints[0]) + " have different roots)");
      }
    }
    std::vector<Affine3<double>> ibm(skin.joints.size(), Affine3<double>::Identity());
    if (skin.inverseBindMatrices >= 0) {
      std::vector<double> data;
      int nc = 0;
      int64_t count = 0;
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(skin.inverseBindMatrices, {TINYGLTF_TYPE_MAT4}, label + " inverseBindMatrices",
                                            &data, &nc, &count));
      if (count < static_cast<int64_t>(skin.joints.size())) {
        return InvalidArgument(label + ": " + Str(count) + " inverse bind matrices for " + Str(skin.joints.size()) + " joints");
      }
      for (size_t j = 0; j < skin.joints.size(); ++j) {
        Eigen::Matrix4d full = Eigen::Map<const Eigen::Matrix4d>(&data[j * 16]);
        if ((full.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-5) {
          return InvalidArgument(label + ": inverse bind matrix " + Str(j) + " is not affine (last row is not 0 0 0 1)");
        }
        ibm[j].matrix() = full.topRows<3>();
      }
    }
    // The joints plus every ancestor up to the root: ancestors' transforms move the joints in world space.
    std::unordered_map<int, int> slot_of_node;
    for (size_t j = 0; j < skin.joints.size(); ++j) slot_of_node[skin.joints[j]] = static_cast<int>(j);
    std::vector<int> nodes;
    std::set<int> in_set;
    for (int j : skin.joints) {
      for (int x = j; x != kNoParent && in_set.insert(x).second; x = parent_[x]) nodes.push_back(x);
    }
    std::sort(nodes.begin(), nodes.end());
    std::unordered_map<int, int> raw_of_node;
    for (size_t i = 0; i < nodes.size(); ++i) raw_of_node[nodes[i]] = static_cast<int>(i);
    RawSkeleton raw;
    std::set<std::string> names;
    for (int x : nodes) {
      RawJoint j;
      j.name = m_.nodes[x].name.empty() ? "node_" + Str(x) : m_.nodes[x].name;
      if (!names.insert(j.name).second) {
        Diagnose("JOINT_NAME_DUPLICATE", label + ": " + NodeLabel(x) + " renamed to '" + j.name + "#" + Str(x) + "'");
        j.name += "#" + Str(x);
        names.insert(j.name);
      }
      j.parent = parent_[x] == kNoParent ? kNoParent : raw_of_node.at(parent_[x]);
      j.rest_local = local_[x];
      auto slot = slot_of_node.find(x);
      if (slot != slot_of_node.end()) j.inverse_bind = ibm[slot->second];
      j.source_index = x;
      raw.joints.push_back(std::move(j));
    }
    Result<Skeleton> skeleton = Skeleton::Build(raw);
    if (!skeleton.ok()) return skeleton.status().WithContext(label);
    Skin out;
    out.name = skin.name.empty() ? "skin_" + Str(s) : skin.name;
    out.skeleton = std::move(skeleton).value();
    for (int j : skin.joints) out.joint_of_slot.push_back(out.skeleton.FindSource(j));
    out.source_skin = s;
    doc_.skins.push_back(std::move(out));
    return Status::Ok();
  }

  Status ReadMeshNode(int n) {
    const tinygltf::Node& node = m_.nodes[n];
    if (node.mesh < 0) return Status::Ok();
    if (node.mesh >= static_cast<int>(m_.meshes.size())) return OutOfRange(NodeLabel(n) + ": mesh " + Str(node.mesh) + " is out of range");
    if (node.skin < 0) { ++doc_.num_static_meshes; return Status::Ok(); }
    if (node.skin >= static_cast<int>(m_.skins.size())) return OutOfRange(NodeLabel(n) + ": skin " + Str(node.skin) + " is out of range");
    if (parent_[n] != kNoParent) {
      Diagnose("NODE_SKINNED_MESH_NON_ROOT", NodeLabel(n) + " is a skinned mesh below the scene root; its transform is ignored");
    }
    const tinygltf::Mesh& mesh = m_.meshes[node.mesh];
    Mesh out;
    out.name = mesh.name.empty() ? (node.name.empty() ? "mesh_" + Str(node.mesh) : node.name) : mesh.name;
    out.skin = node.skin;
    out.source_node = n;
    out.source_mesh = node.mesh;
    for (int p = 0; p < static_cast<int>(mesh.primitives.size()); ++p) {
      const std::string label = NodeLabel(n) + " mesh " + Str(node.mesh) + " primitive " + Str(p);
      MeshPrimitive prim;
      bool keep = true;
      RIGSOLVE_RETURN_IF_ERROR(ReadPrimitive(mesh.primitives[p], doc_.skins[node.skin], m_.skins[node.skin], label, &prim, &keep));
      prim.source_primitive = p;
      if (keep) out.primitives.push_back(std::move(prim));
    }
    RIGSOLVE_RETURN_IF_ERROR(ReadMorphWeights(n, &out));
    doc_.meshes.push_back(std::move(out));
    return Status::Ok();
  }

  // The number of morph targets of node n's mesh (0 without a mesh), checked equal across primitives.
  Result<int> MorphTargetCount(int n) {
    const tinygltf::Node& node = m_.nodes[n];
    if (node.mesh < 0 || node.mesh >= static_cast<int>(m_.meshes.size())) return 0;
    const tinygltf::Mesh& mesh = m_.meshes[node.mesh];
    const int count = mesh.primitives.empty() ? 0 : static_cast<int>(mesh.primitives[0].targets.size());
    for (size_t p = 1; p < mesh.primitives.size(); ++p) {
      if (static_cast<int>(mesh.primitives[p].targets.size()) != count) {
        return InvalidArgument("mesh " + Str(node.mesh) + ": primitive " + Str(static_cast<int64_t>(p)) + " has " +
                               Str(static_cast<int64_t>(mesh.primitives[p].targets.size())) +
                               " morph targets, primitive 0 has " + Str(count) + " (glTF wants the same number)");
      }
    }
    return count;
  }

  // Default weights (node over mesh over zeros) and target names of node n's mesh.
  Status ReadMorphWeights(int n, Mesh* out) {
    const tinygltf::Node& node = m_.nodes[n];
    const tinygltf::Mesh& mesh = m_.meshes[node.mesh];
    Result<int> count = MorphTargetCount(n);
    if (!count.ok()) return count.status();
    const std::vector<double>& given = node.weights.empty() ? mesh.weights : node.weights;
    const std::string whose = node.weights.empty() ? "mesh " + Str(node.mesh) : NodeLabel(n);
    if (*count == 0) {
      if (!given.empty()) Diagnose("MORPH_WEIGHTS_WITHOUT_TARGETS", whose + ": has weights but no morph targets; ignored");
      return Status::Ok();
    }
    if (!given.empty() && static_cast<int>(given.size()) != *count) {
      return InvalidArgument(whose + ": " + Str(static_cast<int64_t>(given.size())) + " weights for " + Str(*count) +
                             " morph targets");
    }
    for (double w : given) {
      if (!std::isfinite(w)) return InvalidArgument(whose + ": a morph target weight is not finite");
    }
    out->morph_weights = given.empty() ? std::vector<double>(*count, 0.0) : given;
    if (mesh.extras.Has("targetNames") && mesh.extras.Get("targetNames").IsArray()) {
      const tinygltf::Value& names = mesh.extras.Get("targetNames");
      for (size_t i = 0; i < names.ArrayLen(); ++i) {
        out->morph_target_names.push_back(names.Get(static_cast<int>(i)).IsString() ? names.Get(static_cast<int>(i)).Get<std::string>() : "");
      }
    }
    return Status::Ok();
  }

  // A primitive's morph targets: POSITION and NORMAL displacements of v_count vertices each.
  Status ReadMorphTargets(const tinygltf::Primitive& p, const std::string& label, int64_t v_count, MeshPrimitive* out) {
    for (size_t t = 0; t < p.targets.size(); ++t) {
      const std::string tlabel = label + " morph target " + Str(static_cast<int64_t>(t));
      MorphTarget target;
      for (const auto& [name, accessor] : p.targets[t]) {
        if (name == "POSITION") RIGSOLVE_RETURN_IF_ERROR(ReadPoints(accessor, tlabel + " POSITION", v_count, &target.positions));
        if (name == "NORMAL") RIGSOLVE_RETURN_IF_ERROR(ReadPoints(accessor, tlabel + " NORMAL", v_count, &target.normals));
      }
      out->morph_targets.push_back(std::move(target));
    }
    return Status::Ok();
  }

  Status ReadPoints(int accessor, const std::string& what, int64_t expected, Points3d* out) {
    std::vector<double> data;
    int nc = 0;
    int64_t count = 0;
    RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(accessor, {TINYGLTF_TYPE_VEC3}, what, &data, &nc, &count));
    if (expected >= 0 && count != expected) {
      return InvalidArgument(what + ": " + Str(count) + " elements, but POSITION has " + Str(expected));
    }
    *out = Eigen::Map<const Points3d>(data.data(), count, 3);
    return Status::Ok();
  }

  Status ReadPrimitive(const tinygltf::Primitive& p, const Skin& skin, const tinygltf::Skin& gskin,
                       const std::string& label, MeshPrimitive* out, bool* keep) {
    const int mode = p.mode < 0 ? kTriangles : p.mode;
    if (mode != kTriangles && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      Diagnose("PRIMITIVE_MODE_SKIPPED", label + ": mode " + Str(mode) + " (points or lines) is not read");
      *keep = false;
      return Status::Ok();
    }
    auto attr = [&](const std::string& name) {
      auto it = p.attributes.find(name);
      return it == p.attributes.end() ? -1 : it->second;
    };
    if (attr("POSITION") < 0) return InvalidArgument(label + ": has no POSITION");
    RIGSOLVE_RETURN_IF_ERROR(ReadPoints(attr("POSITION"), label + " POSITION", -1, &out->positions));
    const int64_t v_count = out->positions.rows();
    if (attr("NORMAL") >= 0) RIGSOLVE_RETURN_IF_ERROR(ReadPoints(attr("NORMAL"), label + " NORMAL", v_count, &out->normals));
    RIGSOLVE_RETURN_IF_ERROR(ReadMorphTargets(p, label, v_count, out));

    std::vector<uint32_t> corners;
    if (p.indices >= 0) {
      std::vector<double> data;
      int nc = 0;
      int64_t count = 0;
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(p.indices, {TINYGLTF_TYPE_SCALAR}, label + " indices", &data, &nc, &count));
      const int ct = m_.accessors[p.indices].componentType;
      if (ct == TINYGLTF_COMPONENT_TYPE_FLOAT || ct == TINYGLTF_COMPONENT_TYPE_BYTE || ct == TINYGLTF_COMPONENT_TYPE_SHORT) {
        return InvalidArgument(label + ": indices must be unsigned integers");
      }
      corners.reserve(data.size());
      for (double d : data) {
        if (d >= static_cast<double>(v_count)) {
          return OutOfRange(label + ": index " + Str(static_cast<int64_t>(d)) + " is past the " + Str(v_count) + " vertices");
        }
        corners.push_back(static_cast<uint32_t>(d));
      }
    } else if (mode != kTriangles) {
      for (int64_t i = 0; i < v_count; ++i) corners.push_back(static_cast<uint32_t>(i));
    }
    // Strips and fans become triangle lists (winding kept), so every primitive downstream is a list.
    if (mode == TINYGLTF_MODE_TRIANGLE_STRIP || mode == TINYGLTF_MODE_TRIANGLE_FAN) {
      for (size_t i = 2; i < corners.size(); ++i) {
        if (mode == TINYGLTF_MODE_TRIANGLE_FAN) out->indices.insert(out->indices.end(), {corners[0], corners[i - 1], corners[i]});
        else if (i % 2 == 0) out->indices.insert(out->indices.end(), {corners[i - 2], corners[i - 1], corners[i]});
        else out->indices.insert(out->indices.end(), {corners[i - 1], corners[i - 2], corners[i]});
      }
    } else {
      if (corners.size() % 3 != 0) return InvalidArgument(label + ": " + Str(corners.size()) + " indices is not a multiple of 3");
      out->indices = std::move(corners);
      if (p.indices < 0 && v_count % 3 != 0) return InvalidArgument(label + ": non-indexed triangles need a multiple of 3 vertices");
    }

    // JOINTS_n / WEIGHTS_n sets, 4 influences each, merged per vertex.
    int sets = 0;
    while (attr("JOINTS_" + Str(sets)) >= 0 || attr("WEIGHTS_" + Str(sets)) >= 0) ++sets;
    if (sets == 0) return InvalidArgument(label + ": is skinned but has no JOINTS_0 / WEIGHTS_0");
    out->influence_sets = sets;
    out->weights = SkinWeights::Zeros(static_cast<int>(v_count), 4 * sets);
    const int slots = static_cast<int>(gskin.joints.size());
    for (int s = 0; s < sets; ++s) {
      const int ja = attr("JOINTS_" + Str(s)), wa = attr("WEIGHTS_" + Str(s));
      if (ja < 0 || wa < 0) return InvalidArgument(label + ": JOINTS_" + Str(s) + " and WEIGHTS_" + Str(s) + " must come in pairs");
      std::vector<double> jd, wd;
      int nc = 0;
      int64_t jc = 0, wc = 0;
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(ja, {TINYGLTF_TYPE_VEC4}, label + " JOINTS_" + Str(s), &jd, &nc, &jc));
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(wa, {TINYGLTF_TYPE_VEC4}, label + " WEIGHTS_" + Str(s), &wd, &nc, &wc));
      if (jc != v_count || wc != v_count) {
        return InvalidArgument(label + ": JOINTS_" + Str(s) + "/WEIGHTS_" + Str(s) + " have " + Str(jc) + "/" + Str(wc) +
                               " elements for " + Str(v_count) + " vertices");
      }
      const int jt = m_.accessors[ja].componentType;
      if (jt != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && jt != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT) {
        return InvalidArgument(label + ": JOINTS_" + Str(s) + " must be unsigned byte or unsigned short");
      }
      for (int64_t v = 0; v < v_count; ++v) {
        for (int c = 0; c < 4; ++c) {
          const int slot = static_cast<int>(jd[v * 4 + c]);
          const double w = wd[v * 4 + c];
          if (slot >= slots) {
            return OutOfRange(label + ": vertex " + Str(v) + " JOINTS_" + Str(s) + " index " + Str(slot) +
                              " is past the skin's " + Str(slots) + " joints");
          }
          if (w < 0) return InvalidArgument(label + ": vertex " + Str(v) + " has negative weight " + std::to_string(w));
          out->weights.joint(static_cast<int>(v), 4 * s + c) = static_cast<uint16_t>(skin.joint_of_slot[slot]);
          out->weights.weight(static_cast<int>(v), 4 * s + c) = static_cast<float>(w);
        }
      }
    }
    // The spec's tolerance for weight sums: 2e-7 per non-zero weight is float rounding; be a bit looser.
    const WeightSumStats stats = out->weights.SumStats(2e-6 * out->weights.influences);
    if (stats.num_unnormalized > 0) {
      Diagnose("WEIGHTS_NON_NORMALIZED", label + ": " + Str(stats.num_unnormalized) + " vertices have weights that do not sum to one (sums " +
                                             std::to_string(stats.min_sum) + " to " + std::to_string(stats.max_sum) + ")");
    }
    return Status::Ok();
  }

  static Result<Interpolation> ReadInterpolation(const tinygltf::AnimationSampler& s, const std::string& clabel) {
    if (s.interpolation.empty() || s.interpolation == "LINEAR") return Interpolation::kLinear;
    if (s.interpolation == "STEP") return Interpolation::kStep;
    if (s.interpolation == "CUBICSPLINE") return Interpolation::kCubicSpline;
    return InvalidArgument(clabel + ": unknown interpolation '" + s.interpolation + "'");
  }

  // A "weights" channel: N = the target node's morph-target count weights per key.
  Status ReadMorphChannel(const tinygltf::Animation& a, const tinygltf::AnimationChannel& ch, const std::string& clabel,
                          Animation* out) {
    Result<int> count = MorphTargetCount(ch.target_node);
    if (!count.ok()) return count.status().WithContext(clabel);
    if (*count == 0) {
      Diagnose("MORPH_WEIGHTS_SKIPPED", clabel + ": animates the weights of " + NodeLabel(ch.target_node) +
                                            ", which has no morph targets; skipped");
      return Status::Ok();
    }
    const tinygltf::AnimationSampler& s = a.samplers[ch.sampler];
    MorphWeightChannel c;
    c.target = ch.target_node;
    c.num_weights = *count;
    Result<Interpolation> interpolation = ReadInterpolation(s, clabel);
    if (!interpolation.ok()) return interpolation.status();
    c.interpolation = *interpolation;
    int nc = 0;
    int64_t tc = 0, vc = 0;
    RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(s.input, {TINYGLTF_TYPE_SCALAR}, clabel + " input", &c.times, &nc, &tc));
    RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(s.output, {TINYGLTF_TYPE_SCALAR}, clabel + " output", &c.values, &nc, &vc));
    out->morph_channels.push_back(std::move(c));
    return Status::Ok();
  }

  Status ReadAnimation(int index) {
    const tinygltf::Animation& a = m_.animations[index];
    Animation out;
    out.name = a.name.empty() ? "animation_" + Str(index) : a.name;
    const std::string label = "animation " + Str(index) + " ('" + out.name + "')";
    for (int c = 0; c < static_cast<int>(a.channels.size()); ++c) {
      const tinygltf::AnimationChannel& ch = a.channels[c];
      const std::string clabel = label + " channel " + Str(c);
      if (ch.target_node < 0) {
        Diagnose("CHANNEL_WITHOUT_NODE", clabel + ": has no target node; skipped");
        continue;
      }
      if (ch.target_node >= static_cast<int>(m_.nodes.size())) {
        return OutOfRange(clabel + ": targets missing node " + Str(ch.target_node));
      }
      if (ch.sampler < 0 || ch.sampler >= static_cast<int>(a.samplers.size())) {
        return OutOfRange(clabel + ": sampler " + Str(ch.sampler) + " is out of range");
      }
      AnimationChannel out_c;
      out_c.target = ch.target_node;
      int want = 3;
      if (ch.target_path == "translation") out_c.path = ChannelPath::kTranslation;
      else if (ch.target_path == "scale") out_c.path = ChannelPath::kScale;
      else if (ch.target_path == "rotation") { out_c.path = ChannelPath::kRotation; want = 4; }
      else if (ch.target_path == "weights") {
        RIGSOLVE_RETURN_IF_ERROR(ReadMorphChannel(a, ch, clabel, &out));
        continue;
      } else {
        return InvalidArgument(clabel + ": unknown target path '" + ch.target_path + "'");
      }
      const tinygltf::AnimationSampler& s = a.samplers[ch.sampler];
      Result<Interpolation> interpolation = ReadInterpolation(s, clabel);
      if (!interpolation.ok()) return interpolation.status();
      out_c.interpolation = *interpolation;
      std::vector<double> times, values;
      int nc = 0;
      int64_t tc = 0, vc = 0;
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(s.input, {TINYGLTF_TYPE_SCALAR}, clabel + " input", &times, &nc, &tc));
      RIGSOLVE_RETURN_IF_ERROR(ReadAccessor(s.output, {want == 4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3},
                                            clabel + " output", &values, &nc, &vc));
      out_c.times = std::move(times);
      for (int64_t k = 0; k < vc; ++k) {
        Eigen::Vector4d v = Eigen::Vector4d::Zero();
        for (int i = 0; i < want; ++i) v[i] = values[k * want + i];
        out_c.values.push_back(v);
      }
      out.channels.push_back(std::move(out_c));
    }
    Status valid = out.Validate();
    if (!valid.ok()) return valid;
    doc_.animations.push_back(std::move(out));
    return Status::Ok();
  }

  const tinygltf::Model& m_;
  const GltfReadOptions& options_;
  GltfDocument doc_;
  std::vector<int> parent_;
  std::vector<int> root_;  // each node's root, filled by ReadHierarchy
  std::vector<Transform<double>> local_;
};

// rigsolve decodes no textures: every image is accepted as it is (no stb decoding or allocations); the
// encoded bytes of images given by a URI are kept for the writer, which embeds them (those in a buffer
// view are in the buffers already).
bool KeepImageBytes(tinygltf::Image* image, const int, std::string*, std::string*, int, int, const unsigned char* bytes,
                    int size, void*) {
  if (image->bufferView < 0 && bytes != nullptr && size > 0) {
    image->image.assign(bytes, bytes + size);
    image->as_is = true;
  }
  return true;
}

// The file as parsed, for the writer to edit. Fails only when the JSON that tinygltf accepted does not
// parse here; the document is then written anew, and says so.
bool KeepSource(std::span<const uint8_t> json_bytes, tinygltf::Model* model, GltfDocument* doc) {
  auto source = std::make_shared<GltfSource>();
  source->json = nlohmann::json::parse(json_bytes.begin(), json_bytes.end(), nullptr, /*allow_exceptions=*/false);
  if (!source->json.is_object()) return false;
  for (tinygltf::Buffer& b : model->buffers) source->buffers.push_back(std::move(b.data));
  for (tinygltf::Image& image : model->images) {
    source->image_bytes.push_back(image.as_is ? std::move(image.image) : std::vector<unsigned char>{});
  }
  source->as_read = *doc;
  doc->source = std::move(source);
  return true;
}

// External buffers: only regular files are read (tinygltf's own reader aborts on a folder). With no base
// folder, external URIs are refused instead of being resolved against the process's current folder (the
// in-memory reader is also what the fuzzers drive).
bool RegularFileExists(const std::string& path, void*) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}
bool ReadRegularFile(std::vector<unsigned char>* out, std::string* err, const std::string& path, void*) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    if (err) *err += "external file '" + path + "' is missing or not a regular file\n";
    return false;
  }
  std::ifstream in(path, std::ios::binary);
  out->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) {
    if (err) *err += "external file '" + path + "' could not be read\n";
    return false;
  }
  return true;
}
bool NoFileExists(const std::string&, void*) { return false; }
bool NoFileRead(std::vector<unsigned char>*, std::string* err, const std::string& path, void*) {
  if (err) *err += "external file '" + path + "' refused: no base folder given\n";
  return false;
}

std::string FirstLine(const std::string& s) {
  std::string line = s.substr(0, s.find('\n'));
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return line;
}

// tinygltf converts `extras` and `extensions` values recursively, so deeply nested JSON overflows the
// stack (found with the gltf fuzz target: 20000 nested arrays). The nesting of arrays and objects outside strings is
// bounded here, before tinygltf sees the text; real files nest a dozen levels.
constexpr int kMaxJsonDepth = 512;
bool JsonDepthWithin(std::span<const uint8_t> json, int limit) {
  int depth = 0;
  bool in_string = false, escape = false;
  for (const uint8_t c : json) {
    if (in_string) {
      if (escape) escape = false;
      else if (c == '\\') escape = true;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > limit) return false;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return true;
}

Result<GltfDocument> Parse(std::span<const uint8_t> bytes, const std::string& base_dir, const GltfReadOptions& options) {
  if (bytes.size() > 0xffffffffu) return InvalidArgument("file is larger than 4 GiB");
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  if (binary) {
    // Check the GLB header before tinygltf does, for a precise message.
    if (bytes.size() < 20) return DataLoss("truncated .glb: " + Str(bytes.size()) + " bytes, the header alone needs 20");
    uint32_t version = 0, length = 0, chunk0 = 0;
    std::memcpy(&version, bytes.data() + 4, 4);
    std::memcpy(&length, bytes.data() + 8, 4);
    std::memcpy(&chunk0, bytes.data() + 12, 4);
    if (version != 2) return Unimplemented(".glb version " + Str(version) + "; only glTF 2 is supported");
    if (length > bytes.size()) {
      return DataLoss("truncated .glb: header declares " + Str(length) + " bytes, the file has " + Str(bytes.size()));
    }
    if (uint64_t{chunk0} + 20 > length) return DataLoss("corrupt .glb: the JSON chunk runs past the declared length");
    if (!JsonDepthWithin(bytes.subspan(20, chunk0), kMaxJsonDepth)) {
      return InvalidArgument("not valid glTF: JSON nested deeper than " + Str(kMaxJsonDepth) + " levels");
    }
  } else {
    size_t i = 0;
    while (i < bytes.size() && std::isspace(bytes[i])) ++i;
    if (i == bytes.size() || bytes[i] != '{') return InvalidArgument("not a glTF file: neither a .glb header nor a JSON object");
    if (!JsonDepthWithin(bytes, kMaxJsonDepth)) {
      return InvalidArgument("not valid glTF: JSON nested deeper than " + Str(kMaxJsonDepth) + " levels");
    }
  }
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&KeepImageBytes, nullptr);
  if (base_dir.empty()) {
    loader.SetFsCallbacks({&NoFileExists, &tinygltf::ExpandFilePath, &NoFileRead, &tinygltf::WriteWholeFile, nullptr});
  } else {
    loader.SetFsCallbacks({&RegularFileExists, &tinygltf::ExpandFilePath, &ReadRegularFile, &tinygltf::WriteWholeFile, nullptr});
  }
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(), static_cast<unsigned>(bytes.size()), base_dir)
                         : loader.LoadASCIIFromString(&model, &err, &warn, reinterpret_cast<const char*>(bytes.data()),
                                                      static_cast<unsigned>(bytes.size()), base_dir);
  if (!ok) return InvalidArgument("not valid glTF: " + FirstLine(err.empty() ? warn : err));
  if (model.asset.version.rfind("2.", 0) != 0) return Unimplemented("asset.version is '" + model.asset.version + "'; only glTF 2.x is supported");
  Reader reader(model, options);
  Result<GltfDocument> doc = reader.Read();
  if (!doc.ok()) return doc;
  if (!warn.empty()) doc->diagnostics.push_back({"TINYGLTF_WARNING", FirstLine(warn)});
  uint32_t json_length = static_cast<uint32_t>(bytes.size());
  if (binary) std::memcpy(&json_length, bytes.data() + 12, 4);
  if (!KeepSource(bytes.subspan(binary ? 20 : 0, json_length), &model, &*doc)) {
    doc->diagnostics.push_back({"SOURCE_NOT_KEPT", "the JSON could not be kept for writing back; a written file is built anew"});
  }
  return doc;
}

// tinygltf and its JSON parser may throw (std::bad_alloc on absurd sizes): the core never lets an
// exception out, so they become a Status here.
Result<GltfDocument> ParseNoThrow(std::span<const uint8_t> bytes, const std::string& base_dir, const GltfReadOptions& options) {
  try {
    return Parse(bytes, base_dir, options);
  } catch (const std::bad_alloc&) {
    return DataLoss("out of memory while parsing (a size in the file is far too large)");
  } catch (const std::exception& e) {
    return InvalidArgument(std::string("not valid glTF: ") + e.what());
  }
}

}  // namespace

Result<GltfDocument> ReadGltfFromMemory(std::span<const uint8_t> bytes, const std::string& base_dir,
                                        const GltfReadOptions& options) {
  return ParseNoThrow(bytes, base_dir, options);
}

Result<GltfDocument> ReadGltf(const std::string& path, const GltfReadOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return IoError(path + ": no such file");
  if (!std::filesystem::is_regular_file(path, ec)) return IoError(path + ": not a regular file");
  std::ifstream in(path, std::ios::binary);
  if (!in) return IoError(path + ": cannot open for reading");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return IoError(path + ": read failed");
  const size_t slash = path.find_last_of('/');
  const std::string base_dir = slash == std::string::npos ? "." : path.substr(0, slash);
  Result<GltfDocument> doc = ParseNoThrow(bytes, base_dir, options);
  if (!doc.ok()) return doc.status().WithContext(path);
  return doc;
}

}  // namespace rigsolve
