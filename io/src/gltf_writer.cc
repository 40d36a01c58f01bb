// WriteGlb / WriteGlbToMemory: a GltfDocument to one .glb through tinygltf's serialiser.
//
// Layout of what is written, chosen so that the Khronos validator reports nothing:
// - one buffer (the GLB BIN chunk); one buffer view per accessor, each starting on a 4-byte boundary,
//   tightly packed (so no byteStride), with target ARRAY_BUFFER / ELEMENT_ARRAY_BUFFER on vertex and
//   index views only (inverse bind matrices and animation data have none, as the spec asks);
// - per skin, one node per skeleton joint in skeleton order (skin.joints slot j is joint j, so JOINTS_n
//   values are skeleton joint indices); a skeleton with several roots gets an extra, non-joint root node
//   because the spec requires the joints of a skin to share one root;
// - per mesh, one node at the scene root (skinned mesh nodes carry no transform, as the spec requires);
// - per animation, one sampler per written channel; identical key-time arrays share one input accessor.
// Every double is written as float; values that overflow float are rejected like NaN/Inf.
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "atomic_file.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve {
namespace {

constexpr int kMaxInfluenceSets = 16;  // SkinWeights holds at most 64 influences
// A GLB's total length is a uint32; leave room for the JSON chunk.
constexpr size_t kMaxBinBytes = size_t{0xFFFFFFFF} - (size_t{64} << 20);

// Returns false when x is not finite as a float (NaN, Inf, or a finite double past float's range).
bool ToFloat(double x, float* out) {
  *out = static_cast<float>(x);
  return std::isfinite(*out);
}

// JSON strings must be valid UTF-8; the serialiser would otherwise fail (or throw) deep inside.
bool IsValidUtf8(const std::string& s) {
  size_t i = 0;
  const size_t n = s.size();
  while (i < n) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    int extra = 0;
    uint32_t cp = 0;
    if (c < 0x80) { ++i; continue; }
    if ((c & 0xE0) == 0xC0) { extra = 1; cp = c & 0x1F; }
    else if ((c & 0xF0) == 0xE0) { extra = 2; cp = c & 0x0F; }
    else if ((c & 0xF8) == 0xF0) { extra = 3; cp = c & 0x07; }
    else return false;
    if (i + extra >= n) return false;  // truncated sequence
    for (int k = 1; k <= extra; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3F);
    }
    // Overlong forms, surrogates and code points past U+10FFFF.
    if ((extra == 1 && cp < 0x80) || (extra == 2 && cp < 0x800) || (extra == 3 && cp < 0x10000) ||
        (cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF) {
      return false;
    }
    i += extra + 1;
  }
  return true;
}

Status CheckName(const std::string& name, const std::string& what) {
  if (!IsValidUtf8(name)) return InvalidArgument(what + ": name is not valid UTF-8");
  return Status::Ok();
}

std::string Label(const char* kind, size_t index, const std::string& name) {
  std::string s = std::string(kind) + " " + std::to_string(index);
  if (!name.empty() && IsValidUtf8(name)) s += " ('" + name + "')";
  return s;
}

// Builds the model's single buffer: each view 4-byte aligned, one accessor per view.
class BufferBuilder {
 public:
  explicit BufferBuilder(tinygltf::Model* model) : model_(model) {}

  // A view over `bytes` (copied) plus an accessor of `count` elements; returns the accessor index.
  int Add(const void* bytes, size_t num_bytes, int component_type, int type, size_t count, int target,
          std::vector<double> min_values = {}, std::vector<double> max_values = {}) {
    const size_t offset = data_.size();
    const auto* p = static_cast<const unsigned char*>(bytes);
    data_.insert(data_.end(), p, p + num_bytes);
    data_.resize((data_.size() + 3) & ~size_t{3}, 0);  // next view on a 4-byte boundary

    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = offset;
    view.byteLength = num_bytes;
    view.target = target;
    model_->bufferViews.push_back(std::move(view));

    tinygltf::Accessor accessor;
    accessor.bufferView = static_cast<int>(model_->bufferViews.size()) - 1;
    accessor.componentType = component_type;
    accessor.type = type;
    accessor.count = count;
    accessor.minValues = std::move(min_values);
    accessor.maxValues = std::move(max_values);
    model_->accessors.push_back(std::move(accessor));
    return static_cast<int>(model_->accessors.size()) - 1;
  }

  size_t size() const { return data_.size(); }
  std::vector<unsigned char> Release() { return std::move(data_); }

 private:
  tinygltf::Model* model_;
  std::vector<unsigned char> data_;
};

// Float V x 3 from a double V x 3, failing on values that are not finite as floats.
Status ToFloatRows(const Points3d& in, const char* what, std::vector<float>* out) {
  out->resize(static_cast<size_t>(in.rows()) * 3);
  for (Eigen::Index v = 0; v < in.rows(); ++v) {
    for (int c = 0; c < 3; ++c) {
      if (!ToFloat(in(v, c), &(*out)[static_cast<size_t>(v) * 3 + c])) {
        return InvalidArgument(std::string(what) + " of vertex " + std::to_string(v) +
                               " is NaN, Inf or past float range");
      }
    }
  }
  return Status::Ok();
}

void MinMax3(const std::vector<float>& xyz, std::vector<double>* lo, std::vector<double>* hi) {
  lo->assign(3, std::numeric_limits<double>::infinity());
  hi->assign(3, -std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < xyz.size(); ++i) {
    (*lo)[i % 3] = std::min<double>((*lo)[i % 3], xyz[i]);
    (*hi)[i % 3] = std::max<double>((*hi)[i % 3], xyz[i]);
  }
}

// The top `k` influences of one vertex: duplicates of a joint merged, sorted by weight (ties keep the
// earlier slot), renormalised so that their float sum is 1 as the validator adds it; unused slots get
// joint 0 and weight 0 (a non-zero joint with zero weight is a validator warning).
// `scratch` is reused across vertices so that packing allocates once per primitive.
Status PackVertexWeights(const SkinWeights& w, int v, int k, std::vector<std::pair<uint16_t, double>>* scratch,
                         uint16_t* joints, float* weights) {
  std::vector<std::pair<uint16_t, double>>& merged = *scratch;
  merged.clear();
  for (int i = 0; i < w.influences; ++i) {
    const float x = w.weight(v, i);
    if (x <= 0) continue;
    const uint16_t j = w.joint(v, i);
    auto it = std::find_if(merged.begin(), merged.end(), [j](const auto& e) { return e.first == j; });
    if (it == merged.end()) {
      merged.emplace_back(j, x);
    } else {
      it->second += x;
    }
  }
  if (merged.empty()) {
    return InvalidArgument("vertex " + std::to_string(v) + " has no non-zero weight (glTF needs weights summing to 1)");
  }
  std::stable_sort(merged.begin(), merged.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  if (static_cast<int>(merged.size()) > k) merged.resize(k);
  double sum = 0;
  for (const auto& e : merged) sum += e.second;
  std::fill(joints, joints + k, uint16_t{0});
  std::fill(weights, weights + k, 0.0f);
  for (size_t i = 0; i < merged.size(); ++i) {
    weights[i] = static_cast<float>(merged[i].second / sum);
    joints[i] = weights[i] > 0 ? merged[i].first : uint16_t{0};
  }
  // Put the float rounding residue on the largest weight (slot 0), summing in float as the validator does.
  float acc = 0.0f;
  for (int i = 0; i < k; ++i) acc += weights[i];
  weights[0] += 1.0f - acc;
  return Status::Ok();
}

struct SkinNodes {
  int first_node = 0;  // node of skeleton joint 0; joint j is first_node + j
  int root_node = 0;   // the skin's skeleton root (a joint, or the extra root of a forest)
};

Status WriteSkin(const Skin& skin, size_t index, tinygltf::Model* model, BufferBuilder* buffer,
                 std::vector<int>* scene_nodes, SkinNodes* nodes) {
  const Skeleton& s = skin.skeleton;
  const int n = s.num_joints();
  if (n == 0) return InvalidArgument("skeleton has no joints");
  RIGSOLVE_RETURN_IF_ERROR(CheckName(skin.name, "skin"));
  nodes->first_node = static_cast<int>(model->nodes.size());
  std::vector<int> roots;
  std::vector<float> ibm(static_cast<size_t>(n) * 16);
  for (int j = 0; j < n; ++j) {
    const std::string where = Label("joint", j, s.name(j));
    RIGSOLVE_RETURN_IF_ERROR(CheckName(s.name(j), where));
    const Transform<double>& t = s.rest_local(j);
    float tf[3], rf[4], sf[3];
    bool finite = true;
    for (int c = 0; c < 3; ++c) {
      finite &= ToFloat(t.translation[c], &tf[c]);
      finite &= ToFloat(t.scale[c], &sf[c]);
    }
    for (int c = 0; c < 4; ++c) finite &= ToFloat(t.rotation.coeffs()[c], &rf[c]);  // x y z w, as glTF
    if (!finite) return InvalidArgument(where + ": rest transform is past float range");

    tinygltf::Node node;
    node.name = s.name(j);
    if (tf[0] != 0 || tf[1] != 0 || tf[2] != 0) node.translation = {tf[0], tf[1], tf[2]};
    if (rf[0] != 0 || rf[1] != 0 || rf[2] != 0 || rf[3] != 1) node.rotation = {rf[0], rf[1], rf[2], rf[3]};
    if (sf[0] != 1 || sf[1] != 1 || sf[2] != 1) node.scale = {sf[0], sf[1], sf[2]};
    for (int c = j + 1; c < s.subtree_end(j); ++c) {
      if (s.parent(c) == j) node.children.push_back(nodes->first_node + c);
    }
    model->nodes.push_back(std::move(node));
    if (s.parent(j) == kNoParent) roots.push_back(nodes->first_node + j);

    // Column-major 4 x 4 with the affine bottom row 0 0 0 1.
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topRows<3>() = s.inverse_bind(j).matrix();
    for (int c = 0; c < 16; ++c) {
      if (!ToFloat(m(c % 4, c / 4), &ibm[static_cast<size_t>(j) * 16 + c])) {
        return InvalidArgument(where + ": inverse bind matrix is past float range");
      }
    }
  }

  if (roots.size() == 1) {
    nodes->root_node = roots[0];
  } else {
    // A forest: glTF wants one common root, so add a non-joint node (identity) above the roots, named
    // so that it cannot collide with a joint when the file is read back into one skeleton.
    std::string name = (skin.name.empty() ? "skin_" + std::to_string(index) : skin.name) + "_root";
    while (s.FindJoint(name) >= 0) name += "_";
    tinygltf::Node root;
    root.name = name;
    root.children = roots;
    nodes->root_node = static_cast<int>(model->nodes.size());
    model->nodes.push_back(std::move(root));
  }
  scene_nodes->push_back(nodes->root_node);

  tinygltf::Skin out;
  out.name = skin.name;
  out.skeleton = nodes->root_node;
  for (int j = 0; j < n; ++j) out.joints.push_back(nodes->first_node + j);
  out.inverseBindMatrices = buffer->Add(ibm.data(), ibm.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                        TINYGLTF_TYPE_MAT4, n, 0);
  model->skins.push_back(std::move(out));
  return Status::Ok();
}

Status WritePrimitive(const MeshPrimitive& p, const Skeleton* skeleton, int influence_sets,
                      BufferBuilder* buffer, tinygltf::Primitive* out) {
  const Eigen::Index num_vertices = p.positions.rows();
  if (num_vertices == 0) return InvalidArgument("primitive has no vertices");
  if (num_vertices > std::numeric_limits<int32_t>::max()) return OutOfRange("primitive has more than 2^31 vertices");
  const size_t nv = static_cast<size_t>(num_vertices);
  out->mode = TINYGLTF_MODE_TRIANGLES;

  std::vector<float> positions;
  RIGSOLVE_RETURN_IF_ERROR(ToFloatRows(p.positions, "position", &positions));
  std::vector<double> lo, hi;
  MinMax3(positions, &lo, &hi);
  out->attributes["POSITION"] =
      buffer->Add(positions.data(), positions.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                  TINYGLTF_TYPE_VEC3, nv, TINYGLTF_TARGET_ARRAY_BUFFER, std::move(lo), std::move(hi));

  if (p.normals.rows() != 0) {
    if (p.normals.rows() != num_vertices) {
      return InvalidArgument(std::to_string(p.normals.rows()) + " normals for " + std::to_string(num_vertices) +
                             " vertices");
    }
    std::vector<float> normals(nv * 3);
    for (Eigen::Index v = 0; v < num_vertices; ++v) {
      const Vector3<double> n = p.normals.row(v).transpose();
      const double len = n.norm();
      if (!std::isfinite(len) || !(len > 1e-12)) {
        return InvalidArgument("normal of vertex " + std::to_string(v) + " is zero, NaN or Inf");
      }
      // Normalised in double, then rounded: unit to float precision, as the validator checks.
      for (int c = 0; c < 3; ++c) normals[static_cast<size_t>(v) * 3 + c] = static_cast<float>(n[c] / len);
    }
    out->attributes["NORMAL"] = buffer->Add(normals.data(), normals.size() * sizeof(float),
                                            TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, nv,
                                            TINYGLTF_TARGET_ARRAY_BUFFER);
  }

  if (p.colors.rows() != 0) {
    if (p.colors.rows() != num_vertices) {
      return InvalidArgument(std::to_string(p.colors.rows()) + " colours for " + std::to_string(num_vertices) + " vertices");
    }
    std::vector<float> colors(nv * 3);
    for (Eigen::Index v = 0; v < num_vertices; ++v) {
      for (int c = 0; c < 3; ++c) {
        const double x = p.colors(v, c);
        if (!(x >= 0 && x <= 1)) return InvalidArgument("colour of vertex " + std::to_string(v) + " is outside [0, 1]");
        colors[static_cast<size_t>(v) * 3 + c] = static_cast<float>(x);
      }
    }
    out->attributes["COLOR_0"] = buffer->Add(colors.data(), colors.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                             TINYGLTF_TYPE_VEC3, nv, TINYGLTF_TARGET_ARRAY_BUFFER);
  }

  if (p.indices.empty()) {
    if (nv % 3 != 0) {
      return InvalidArgument("non-indexed primitive has " + std::to_string(nv) +
                             " vertices, not a multiple of 3");
    }
  } else {
    if (p.indices.size() % 3 != 0) {
      return InvalidArgument(std::to_string(p.indices.size()) + " indices, not a multiple of 3");
    }
    for (size_t i = 0; i < p.indices.size(); ++i) {
      if (p.indices[i] >= nv) {
        return OutOfRange("index " + std::to_string(i) + " is " + std::to_string(p.indices[i]) + ", past the " +
                          std::to_string(nv) + " vertices");
      }
    }
    // 16-bit when every index fits below the primitive-restart value 65535.
    if (nv <= 65535) {
      std::vector<uint16_t> idx(p.indices.begin(), p.indices.end());
      out->indices = buffer->Add(idx.data(), idx.size() * sizeof(uint16_t), TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                                 TINYGLTF_TYPE_SCALAR, idx.size(), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    } else {
      out->indices = buffer->Add(p.indices.data(), p.indices.size() * sizeof(uint32_t),
                                 TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, p.indices.size(),
                                 TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    }
  }

  if (skeleton == nullptr) return Status::Ok();  // a static mesh: weights, if any, are not written
  const SkinWeights& w = p.weights;
  if (w.influences == 0 && w.weights.empty()) return InvalidArgument("skinned primitive has no weights");
  RIGSOLVE_RETURN_IF_ERROR(w.Validate(skeleton->num_joints()).WithContext("weights"));
  if (w.num_vertices() != num_vertices) {
    return InvalidArgument("weights have " + std::to_string(w.num_vertices()) + " vertices, positions " +
                           std::to_string(num_vertices));
  }
  const int k = 4 * influence_sets;
  std::vector<uint16_t> joints(nv * k);
  std::vector<float> weights(nv * k);
  std::vector<std::pair<uint16_t, double>> scratch;
  for (size_t v = 0; v < nv; ++v) {
    RIGSOLVE_RETURN_IF_ERROR(PackVertexWeights(w, static_cast<int>(v), k, &scratch, &joints[v * k], &weights[v * k])
                                 .WithContext("weights"));
  }
  // Set n holds influences 4n .. 4n + 3 of every vertex.
  std::vector<uint16_t> set_joints(nv * 4);
  std::vector<float> set_weights(nv * 4);
  for (int set = 0; set < influence_sets; ++set) {
    for (size_t v = 0; v < nv; ++v) {
      for (int c = 0; c < 4; ++c) {
        set_joints[v * 4 + c] = joints[v * k + set * 4 + c];
        set_weights[v * 4 + c] = weights[v * k + set * 4 + c];
      }
    }
    const std::string n = std::to_string(set);
    out->attributes["JOINTS_" + n] =
        buffer->Add(set_joints.data(), set_joints.size() * sizeof(uint16_t), TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT,
                    TINYGLTF_TYPE_VEC4, nv, TINYGLTF_TARGET_ARRAY_BUFFER);
    out->attributes["WEIGHTS_" + n] =
        buffer->Add(set_weights.data(), set_weights.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                    TINYGLTF_TYPE_VEC4, nv, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  return Status::Ok();
}

Status WriteMesh(const Mesh& mesh, const GltfDocument& document, int influence_sets, tinygltf::Model* model,
                 BufferBuilder* buffer, std::vector<int>* scene_nodes) {
  RIGSOLVE_RETURN_IF_ERROR(CheckName(mesh.name, "mesh"));
  if (mesh.skin < -1 || mesh.skin >= static_cast<int>(document.skins.size())) {
    return OutOfRange("skin index " + std::to_string(mesh.skin) + " is not -1 or in [0, " +
                      std::to_string(document.skins.size()) + ")");
  }
  if (mesh.primitives.empty()) return InvalidArgument("mesh has no primitives");
  const Skeleton* skeleton = mesh.skin >= 0 ? &document.skins[mesh.skin].skeleton : nullptr;
  tinygltf::Mesh out;
  out.name = mesh.name;
  for (size_t i = 0; i < mesh.primitives.size(); ++i) {
    tinygltf::Primitive prim;
    RIGSOLVE_RETURN_IF_ERROR(WritePrimitive(mesh.primitives[i], skeleton, influence_sets, buffer, &prim)
                                 .WithContext("primitive " + std::to_string(i)));
    out.primitives.push_back(std::move(prim));
  }
  model->meshes.push_back(std::move(out));
  tinygltf::Node node;
  node.name = mesh.name;
  node.mesh = static_cast<int>(model->meshes.size()) - 1;
  node.skin = mesh.skin;
  scene_nodes->push_back(static_cast<int>(model->nodes.size()));
  model->nodes.push_back(std::move(node));
  return Status::Ok();
}

// Key times as floats: strictly increasing and non-negative after rounding, as glTF requires.
Status ChannelTimes(const AnimationChannel& c, std::vector<float>* out) {
  out->resize(c.times.size());
  for (size_t k = 0; k < c.times.size(); ++k) {
    if (!ToFloat(c.times[k], &(*out)[k])) return InvalidArgument("key time " + std::to_string(k) + " is past float range");
    if ((*out)[k] < 0) return InvalidArgument("key time " + std::to_string(k) + " is negative (glTF times are >= 0)");
    if (k > 0 && !((*out)[k] > (*out)[k - 1])) {
      return InvalidArgument("key times " + std::to_string(k - 1) + " and " + std::to_string(k) +
                             " are equal once rounded to float");
    }
  }
  return Status::Ok();
}

// Key values as floats (VEC3 or VEC4). Rotation values (not CUBICSPLINE tangents) that are not unit to
// float precision are normalised, since glTF requires unit quaternions; unit ones are kept bit-exact.
Status ChannelValues(const AnimationChannel& c, std::vector<float>* out) {
  const bool rotation = c.path == ChannelPath::kRotation;
  const bool cubic = c.interpolation == Interpolation::kCubicSpline;
  const int width = rotation ? 4 : 3;
  out->resize(c.values.size() * width);
  for (size_t k = 0; k < c.values.size(); ++k) {
    Eigen::Vector4d v = c.values[k];
    const bool is_value = !cubic || k % 3 == 1;
    if (rotation && is_value) {
      const double norm = v.norm();
      if (!(norm > 1e-12)) return InvalidArgument("rotation key " + std::to_string(k) + " is a zero quaternion");
      if (std::abs(norm - 1) > 1e-6) v /= norm;
    }
    for (int i = 0; i < width; ++i) {
      if (!ToFloat(v[i], &(*out)[k * width + i])) {
        return InvalidArgument("key value " + std::to_string(k) + " is past float range");
      }
    }
  }
  return Status::Ok();
}

Status WriteAnimation(const Animation& animation, const GltfDocument& document,
                      const std::vector<SkinNodes>& skin_nodes, tinygltf::Model* model, BufferBuilder* buffer) {
  RIGSOLVE_RETURN_IF_ERROR(animation.Validate());
  RIGSOLVE_RETURN_IF_ERROR(CheckName(animation.name, "animation"));
  // (node, path) -> source channel. A later channel on the same target replaces an earlier one, as it
  // does in SampleAnimation, and glTF forbids two channels on one target.
  std::map<std::pair<int, int>, size_t> channel_of_target;
  std::vector<std::pair<int, int>> order;  // targets in first-seen order, for a stable file
  for (size_t i = 0; i < animation.channels.size(); ++i) {
    const AnimationChannel& c = animation.channels[i];
    for (size_t s = 0; s < document.skins.size(); ++s) {
      const int j = document.skins[s].skeleton.FindSource(c.target);
      if (j < 0) continue;
      const std::pair<int, int> key(skin_nodes[s].first_node + j, static_cast<int>(c.path));
      if (channel_of_target.emplace(key, i).second) {
        order.push_back(key);
      } else {
        channel_of_target[key] = i;
      }
    }
  }
  if (order.empty()) return Status::Ok();  // nothing in any skeleton: the animation is dropped

  tinygltf::Animation out;
  out.name = animation.name;
  std::map<std::vector<float>, int> input_of_times;  // shared key-time accessors
  std::map<size_t, int> sampler_of_channel;          // one sampler per source channel, shared by skins
  for (const auto& key : order) {
    const size_t i = channel_of_target[key];
    const AnimationChannel& c = animation.channels[i];
    auto it = sampler_of_channel.find(i);
    if (it == sampler_of_channel.end()) {
      const std::string where = "channel " + std::to_string(i) + " (" + ChannelPathName(c.path) + ")";
      std::vector<float> times, values;
      RIGSOLVE_RETURN_IF_ERROR(ChannelTimes(c, &times).WithContext(where));
      RIGSOLVE_RETURN_IF_ERROR(ChannelValues(c, &values).WithContext(where));
      tinygltf::AnimationSampler sampler;
      auto t = input_of_times.find(times);
      if (t == input_of_times.end()) {
        const int input = buffer->Add(times.data(), times.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                      TINYGLTF_TYPE_SCALAR, times.size(), 0, {times.front()}, {times.back()});
        t = input_of_times.emplace(std::move(times), input).first;
      }
      sampler.input = t->second;
      const bool rotation = c.path == ChannelPath::kRotation;
      const size_t width = rotation ? 4 : 3;
      Interpolation interpolation = c.interpolation;
      if (interpolation == Interpolation::kCubicSpline && c.times.size() == 1) {
        // glTF wants two keys for CUBICSPLINE; one key is a constant either way, so write it as STEP.
        values.erase(values.begin() + 2 * width, values.end());
        values.erase(values.begin(), values.begin() + width);
        interpolation = Interpolation::kStep;
      }
      sampler.output = buffer->Add(values.data(), values.size() * sizeof(float), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                   rotation ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3, values.size() / width, 0);
      sampler.interpolation = InterpolationName(interpolation);
      out.samplers.push_back(std::move(sampler));
      it = sampler_of_channel.emplace(i, static_cast<int>(out.samplers.size()) - 1).first;
    }
    tinygltf::AnimationChannel channel;
    channel.sampler = it->second;
    channel.target_node = key.first;
    channel.target_path = ChannelPathName(c.path);
    out.channels.push_back(std::move(channel));
  }
  model->animations.push_back(std::move(out));
  return Status::Ok();
}

Status BuildModel(const GltfDocument& document, const GltfWriteOptions& options, tinygltf::Model* model) {
  if (options.influence_sets < 1 || options.influence_sets > kMaxInfluenceSets) {
    return InvalidArgument("influence_sets is " + std::to_string(options.influence_sets) + "; expected 1 to " +
                           std::to_string(kMaxInfluenceSets));
  }
  RIGSOLVE_RETURN_IF_ERROR(CheckName(options.generator, "generator"));
  model->asset.version = "2.0";
  model->asset.generator = options.generator;

  BufferBuilder buffer(model);
  std::vector<int> scene_nodes;
  std::vector<SkinNodes> skin_nodes(document.skins.size());
  for (size_t s = 0; s < document.skins.size(); ++s) {
    const Skin& skin = document.skins[s];
    RIGSOLVE_RETURN_IF_ERROR(
        WriteSkin(skin, s, model, &buffer, &scene_nodes, &skin_nodes[s]).WithContext(Label("skin", s, skin.name)));
  }
  for (size_t m = 0; m < document.meshes.size(); ++m) {
    const Mesh& mesh = document.meshes[m];
    RIGSOLVE_RETURN_IF_ERROR(WriteMesh(mesh, document, options.influence_sets, model, &buffer, &scene_nodes)
                                 .WithContext(Label("mesh", m, mesh.name)));
  }
  for (size_t a = 0; a < document.animations.size(); ++a) {
    const Animation& anim = document.animations[a];
    RIGSOLVE_RETURN_IF_ERROR(WriteAnimation(anim, document, skin_nodes, model, &buffer)
                                 .WithContext(Label("animation", a, anim.name)));
  }

  if (buffer.size() > kMaxBinBytes) {
    return OutOfRange("binary data is " + std::to_string(buffer.size()) + " bytes; a .glb holds under 4 GiB");
  }
  if (buffer.size() > 0) {
    tinygltf::Buffer bin;
    bin.data = buffer.Release();
    model->buffers.push_back(std::move(bin));
  }
  if (!scene_nodes.empty()) {
    tinygltf::Scene scene;
    scene.nodes = std::move(scene_nodes);
    model->scenes.push_back(std::move(scene));
    model->defaultScene = 0;
  }
  return Status::Ok();
}

}  // namespace

Result<std::vector<uint8_t>> WriteGlbToMemory(const GltfDocument& document, const GltfWriteOptions& options) {
  tinygltf::Model model;
  RIGSOLVE_RETURN_IF_ERROR(BuildModel(document, options, &model));
  std::ostringstream stream(std::ios::out | std::ios::binary);
  bool written = false;
  // tinygltf's JSON layer may throw (allocation); rigsolve reports a Status instead.
  try {
    tinygltf::TinyGLTF gltf;
    written = gltf.WriteGltfSceneToStream(&model, stream, /*prettyPrint=*/false, /*writeBinary=*/true);
  } catch (const std::exception& e) {
    return Status(StatusCode::kInternal, std::string("glTF serialisation failed: ") + e.what());
  }
  if (!written || !stream) return Status(StatusCode::kInternal, "glTF serialisation failed");
  const std::string s = std::move(stream).str();
  return std::vector<uint8_t>(s.begin(), s.end());
}

Status WriteGlb(const std::string& path, const GltfDocument& document, const GltfWriteOptions& options) {
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(document, options);
  if (!bytes.ok()) return bytes.status().WithContext(path);
  return io_internal::WriteFileAtomically(
      path, std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
}

}  // namespace rigsolve
