// WriteGlb / WriteGlbToMemory: a document read from a file is written by editing that file
// (gltf_edit.cc); any other, or one that no longer matches its file, as a new .glb through tinygltf's
// serialiser (here).
//
// Layout of a new file, chosen so that the Khronos validator reports nothing:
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
#include "gltf_edit.h"
#include "gltf_encode.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve {
namespace {

using io_internal::AccessorData;
using io_internal::CheckName;
using io_internal::IsValidUtf8;
using io_internal::kMaxBinBytes;
using io_internal::kMaxInfluenceSets;

// Returns false when x is not finite as a float (NaN, Inf, or a finite double past float's range).
bool ToFloat(double x, float* out) {
  *out = static_cast<float>(x);
  return std::isfinite(*out);
}

int TinyGltfType(int components) {
  switch (components) {
    case 3: return TINYGLTF_TYPE_VEC3;
    case 4: return TINYGLTF_TYPE_VEC4;
    case 16: return TINYGLTF_TYPE_MAT4;
  }
  return TINYGLTF_TYPE_SCALAR;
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

  // A view over `data`'s bytes (copied) plus an accessor; returns the accessor index.
  int Add(const AccessorData& data) {
    const size_t offset = data_.size();
    data_.insert(data_.end(), data.bytes.begin(), data.bytes.end());
    data_.resize((data_.size() + 3) & ~size_t{3}, 0);  // next view on a 4-byte boundary

    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = offset;
    view.byteLength = data.bytes.size();
    view.target = data.target;
    model_->bufferViews.push_back(std::move(view));

    tinygltf::Accessor accessor;
    accessor.bufferView = static_cast<int>(model_->bufferViews.size()) - 1;
    accessor.componentType = data.component_type;
    accessor.type = TinyGltfType(data.components);
    accessor.count = data.count;
    accessor.minValues = data.min;
    accessor.maxValues = data.max;
    model_->accessors.push_back(std::move(accessor));
    return static_cast<int>(model_->accessors.size()) - 1;
  }

  size_t size() const { return data_.size(); }
  std::vector<unsigned char> Release() { return std::move(data_); }

 private:
  tinygltf::Model* model_;
  std::vector<unsigned char> data_;
};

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
  std::vector<Affine3<double>> ibm(n);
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

    ibm[j] = s.inverse_bind(j);
    float unused;
    for (double x : ibm[j].matrix().reshaped()) {
      if (!ToFloat(x, &unused)) return InvalidArgument(where + ": inverse bind matrix is past float range");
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
  AccessorData ibm_data;
  RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeMatrices(ibm, "joint", &ibm_data));
  out.inverseBindMatrices = buffer->Add(ibm_data);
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

  AccessorData data;
  RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodePositions(p.positions, &data));
  out->attributes["POSITION"] = buffer->Add(data);
  if (p.normals.rows() != 0) {
    RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeNormals(p.normals, num_vertices, &data));
    out->attributes["NORMAL"] = buffer->Add(data);
  }
  if (p.colors.rows() != 0) {
    RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeColors(p.colors, num_vertices, &data));
    out->attributes["COLOR_0"] = buffer->Add(data);
  }
  if (p.indices.empty()) {
    if (nv % 3 != 0) {
      return InvalidArgument("non-indexed primitive has " + std::to_string(nv) + " vertices, not a multiple of 3");
    }
  } else {
    RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeIndices(p.indices, nv, &data));
    out->indices = buffer->Add(data);
  }

  for (size_t t = 0; t < p.morph_targets.size(); ++t) {
    const MorphTarget& target = p.morph_targets[t];
    std::map<std::string, int> attributes;
    if (target.positions.rows() != 0) {
      RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeDisplacements(target.positions, num_vertices, MorphAttribute::kPositions, &data)
                                   .WithContext("morph target " + std::to_string(t) + " POSITION"));
      attributes["POSITION"] = buffer->Add(data);
    }
    if (target.normals.rows() != 0) {
      RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeDisplacements(target.normals, num_vertices, MorphAttribute::kNormals, &data)
                                   .WithContext("morph target " + std::to_string(t) + " NORMAL"));
      attributes["NORMAL"] = buffer->Add(data);
    }
    // glTF wants every target to displace something: an empty one displaces positions by zero.
    if (attributes.empty()) {
      RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeDisplacements(Points3d::Zero(num_vertices, 3), num_vertices,
                                                                MorphAttribute::kPositions, &data));
      attributes["POSITION"] = buffer->Add(data);
    }
    out->targets.push_back(std::move(attributes));
  }
  if (skeleton == nullptr) return Status::Ok();  // a static mesh: weights, if any, are not written
  std::vector<AccessorData> joints, weights;
  RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeWeights(p.weights, num_vertices, skeleton->num_joints(), influence_sets,
                                                      {}, &joints, &weights));
  for (int set = 0; set < influence_sets; ++set) {
    out->attributes["JOINTS_" + std::to_string(set)] = buffer->Add(joints[set]);
    out->attributes["WEIGHTS_" + std::to_string(set)] = buffer->Add(weights[set]);
  }
  return Status::Ok();
}

// Writes the mesh's node; `node_of_source` maps mesh.source_node to it, for morph-weight channels.
Status WriteMesh(const Mesh& mesh, const GltfDocument& document, int influence_sets, tinygltf::Model* model,
                 BufferBuilder* buffer, std::vector<int>* scene_nodes, std::map<int, int>* node_of_source) {
  RIGSOLVE_RETURN_IF_ERROR(CheckName(mesh.name, "mesh"));
  if (mesh.skin < -1 || mesh.skin >= static_cast<int>(document.skins.size())) {
    return OutOfRange("skin index " + std::to_string(mesh.skin) + " is not -1 or in [0, " +
                      std::to_string(document.skins.size()) + ")");
  }
  if (mesh.primitives.empty()) return InvalidArgument("mesh has no primitives");
  const Skeleton* skeleton = mesh.skin >= 0 ? &document.skins[mesh.skin].skeleton : nullptr;
  const size_t targets = mesh.primitives[0].morph_targets.size();
  for (size_t i = 1; i < mesh.primitives.size(); ++i) {
    if (mesh.primitives[i].morph_targets.size() != targets) {
      return InvalidArgument("primitive " + std::to_string(i) + " has " + std::to_string(mesh.primitives[i].morph_targets.size()) +
                             " morph targets, primitive 0 has " + std::to_string(targets) + " (glTF wants the same number)");
    }
  }
  if (!mesh.morph_weights.empty() && mesh.morph_weights.size() != targets) {
    return InvalidArgument(std::to_string(mesh.morph_weights.size()) + " morph weights for " + std::to_string(targets) +
                           " morph targets");
  }
  tinygltf::Mesh out;
  out.name = mesh.name;
  for (double w : mesh.morph_weights) {
    float f = 0;
    if (!ToFloat(w, &f)) return InvalidArgument("a morph weight is not finite as a float");
  }
  if (AnyMorphWeight(mesh.morph_weights)) out.weights = mesh.morph_weights;
  if (!mesh.morph_target_names.empty()) {
    if (mesh.morph_target_names.size() != targets) {
      return InvalidArgument(std::to_string(mesh.morph_target_names.size()) + " morph target names for " +
                             std::to_string(targets) + " morph targets");
    }
    tinygltf::Value::Array names;
    for (const std::string& name : mesh.morph_target_names) {
      RIGSOLVE_RETURN_IF_ERROR(CheckName(name, "morph target"));
      names.emplace_back(name);
    }
    tinygltf::Value::Object extras;
    extras["targetNames"] = tinygltf::Value(std::move(names));
    out.extras = tinygltf::Value(std::move(extras));
  }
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
  if (mesh.source_node >= 0) (*node_of_source)[mesh.source_node] = static_cast<int>(model->nodes.size());
  scene_nodes->push_back(static_cast<int>(model->nodes.size()));
  model->nodes.push_back(std::move(node));
  return Status::Ok();
}

// An animation's morph-weight channels on the meshes written (node_of_source; channels on no written
// mesh are dropped), the later channel of a node winning.
Status WriteMorphChannels(const Animation& animation, const GltfDocument& document, const std::map<int, int>& node_of_source,
                          std::vector<std::pair<std::vector<uint8_t>, int>>* input_of_times, BufferBuilder* buffer,
                          tinygltf::Animation* out) {
  std::map<int, size_t> channel_of_node;
  std::vector<int> order;
  for (size_t i = 0; i < animation.morph_channels.size(); ++i) {
    const MorphWeightChannel& c = animation.morph_channels[i];
    auto node = node_of_source.find(c.target);
    if (node == node_of_source.end()) continue;
    for (const Mesh& mesh : document.meshes) {
      if (mesh.source_node == c.target && mesh.primitives[0].morph_targets.size() != static_cast<size_t>(c.num_weights)) {
        return InvalidArgument("morph weight channel " + std::to_string(i) + " has " + std::to_string(c.num_weights) +
                               " weights; mesh '" + mesh.name + "' has " + std::to_string(mesh.primitives[0].morph_targets.size()) +
                               " morph targets");
      }
    }
    if (channel_of_node.emplace(node->second, i).second) order.push_back(node->second);
    else channel_of_node[node->second] = i;
  }
  for (int node : order) {
    const size_t i = channel_of_node[node];
    AccessorData times, values;
    Interpolation interpolation;
    RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeMorphChannel(animation.morph_channels[i], &times, &values, &interpolation)
                                 .WithContext("morph weight channel " + std::to_string(i)));
    tinygltf::AnimationSampler sampler;
    auto t = std::find_if(input_of_times->begin(), input_of_times->end(), [&](const auto& e) { return e.first == times.bytes; });
    if (t == input_of_times->end()) t = input_of_times->insert(t, {times.bytes, buffer->Add(times)});
    sampler.input = t->second;
    sampler.output = buffer->Add(values);
    sampler.interpolation = InterpolationName(interpolation);
    out->samplers.push_back(std::move(sampler));
    tinygltf::AnimationChannel channel;
    channel.sampler = static_cast<int>(out->samplers.size()) - 1;
    channel.target_node = node;
    channel.target_path = "weights";
    out->channels.push_back(std::move(channel));
  }
  return Status::Ok();
}

Status WriteAnimation(const Animation& animation, const GltfDocument& document, const std::vector<SkinNodes>& skin_nodes,
                      const std::map<int, int>& node_of_source, tinygltf::Model* model, BufferBuilder* buffer) {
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
  tinygltf::Animation out;
  out.name = animation.name;
  std::vector<std::pair<std::vector<uint8_t>, int>> input_of_times;  // shared key-time accessors
  std::map<size_t, int> sampler_of_channel;          // one sampler per source channel, shared by skins
  for (const auto& key : order) {
    const size_t i = channel_of_target[key];
    const AnimationChannel& c = animation.channels[i];
    auto it = sampler_of_channel.find(i);
    if (it == sampler_of_channel.end()) {
      const std::string where = "channel " + std::to_string(i) + " (" + ChannelPathName(c.path) + ")";
      AccessorData times, values;
      Interpolation interpolation;
      RIGSOLVE_RETURN_IF_ERROR(io_internal::EncodeChannel(c, &times, &values, &interpolation).WithContext(where));
      tinygltf::AnimationSampler sampler;
      auto t = std::find_if(input_of_times.begin(), input_of_times.end(), [&](const auto& e) { return e.first == times.bytes; });
      if (t == input_of_times.end()) t = input_of_times.insert(t, {times.bytes, buffer->Add(times)});
      sampler.input = t->second;
      sampler.output = buffer->Add(values);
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
  RIGSOLVE_RETURN_IF_ERROR(WriteMorphChannels(animation, document, node_of_source, &input_of_times, buffer, &out));
  if (out.channels.empty()) return Status::Ok();  // nothing in any skeleton or mesh: the animation is dropped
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
  std::map<int, int> node_of_source;
  for (size_t m = 0; m < document.meshes.size(); ++m) {
    const Mesh& mesh = document.meshes[m];
    RIGSOLVE_RETURN_IF_ERROR(WriteMesh(mesh, document, options.influence_sets, model, &buffer, &scene_nodes, &node_of_source)
                                 .WithContext(Label("mesh", m, mesh.name)));
  }
  for (size_t a = 0; a < document.animations.size(); ++a) {
    const Animation& anim = document.animations[a];
    RIGSOLVE_RETURN_IF_ERROR(WriteAnimation(anim, document, skin_nodes, node_of_source, model, &buffer)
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

// A new file from the document's own parts (tinygltf's serialiser).
Result<std::vector<uint8_t>> BuildGlb(const GltfDocument& document, const GltfWriteOptions& options) {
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

}  // namespace

Result<std::vector<uint8_t>> WriteGlbToMemory(const GltfDocument& document, const GltfWriteOptions& options,
                                              GltfWriteSummary* summary) {
  GltfWriteSummary local;
  GltfWriteSummary& out = summary != nullptr ? *summary : local;
  out = GltfWriteSummary{};
  if (document.source != nullptr) {
    const std::string why = io_internal::WhyNotEditable(document);
    if (why.empty()) {
      try {
        return io_internal::EditGlb(document, options, &out);
      } catch (const std::exception& e) {  // nlohmann's JSON layer (allocation, a malformed source value)
        return Status(StatusCode::kInternal, std::string("glTF edit failed: ") + e.what());
      }
    }
    std::string lost;
    for (const Diagnostic& part : GltfUncarriedParts(document)) lost += (lost.empty() ? "" : ", ") + part.message;
    out.losses.push_back({"SOURCE_NOT_EDITED", why + ": written as a new file from the document alone" +
                                                   (lost.empty() ? std::string() : "; not carried: " + lost)});
  }
  return BuildGlb(document, options);
}

Status WriteGlb(const std::string& path, const GltfDocument& document, const GltfWriteOptions& options,
                GltfWriteSummary* summary) {
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(document, options, summary);
  if (!bytes.ok()) return bytes.status().WithContext(path);
  return io_internal::WriteFileAtomically(
      path, std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
}

}  // namespace rigsolve
