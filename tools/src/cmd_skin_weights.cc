// rigsolve skin-weights MODEL.glb --method nearest|blend|heat [--max-influences 4] -o OUT.glb
//
// Replaces the weights of every skinned mesh primitive with ones computed from its skin's skeleton at
// bind time (skin/weight_init.h), targeting only the skin's joints (not the ancestors the reader adds),
// and writes the document back as .glb with ceil(k / 4) JOINTS_n/WEIGHTS_n sets; the rest of the file
// passes through as it was.
#include <cstdio>
#include <numeric>
#include <string>
#include <vector>

#include "cli_util.h"
#include "commands.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/weight_init.h"

namespace rigsolve::cli {

int RunSkinWeights(const SkinWeightsOptions& options) {
  if (Status s = CheckOutputPath(options.output, {".glb"}, {options.file}); !s.ok()) return Fail(s.message());
  Result<WeightInitMethod> method = ParseWeightInitMethod(options.method);
  if (!method.ok()) return Fail(options.file + ": " + method.status().message());
  WeightInitOptions init;
  init.method = *method;
  init.max_influences = options.max_influences;
  if (Status s = init.Validate(); !s.ok()) return Fail(options.file + ": " + s.message());

  Result<GltfDocument> doc = ReadGltf(options.file);
  if (!doc.ok()) return Fail(doc.status().message());  // the reader's message starts with the file

  int num_primitives = 0;
  for (Mesh& mesh : doc->meshes) {
    if (mesh.skin < 0) continue;
    const Skin& skin = doc->skins[mesh.skin];
    // A skin read from a file lists its joints; one built in memory (empty list) uses every joint.
    std::vector<uint8_t> mask;
    if (!skin.joint_of_slot.empty()) {
      Result<std::vector<uint8_t>> m = JointMask(skin.skeleton.num_joints(), skin.joint_of_slot);
      if (!m.ok()) return Fail(options.file + ": skin '" + skin.name + "': " + m.status().message());
      mask = std::move(*m);
    }
    for (size_t p = 0; p < mesh.primitives.size(); ++p) {
      MeshPrimitive& primitive = mesh.primitives[p];
      const std::string where = options.file + ": mesh '" + mesh.name + "' primitive " + std::to_string(p);
      std::vector<uint32_t> sequential;  // a non-indexed primitive: consecutive vertex triples
      if (primitive.indices.empty()) {
        sequential.resize(primitive.positions.rows());
        std::iota(sequential.begin(), sequential.end(), 0u);
      }
      const std::vector<uint32_t>& triangles = primitive.indices.empty() ? sequential : primitive.indices;
      WeightInitSummary summary;
      Result<SkinWeights> weights =
          InitializeSkinWeights(skin.skeleton, mask, primitive.positions, triangles, init, &summary);
      if (!weights.ok()) return Fail(where + ": " + weights.status().message());
      primitive.weights = std::move(*weights);
      primitive.influence_sets = (init.max_influences + 3) / 4;
      std::string extra;
      if (summary.num_fallback_vertices > 0) {
        extra += ", " + std::to_string(summary.num_fallback_vertices) + " on their nearest bone";
      }
      if (summary.num_vertices_without_visible_bone > 0) {
        extra += ", " + std::to_string(summary.num_vertices_without_visible_bone) + " see no bone";
      }
      std::printf("%s[%zu]: %d vertices, %s, %d influences, %d joints, %.1f ms%s\n", mesh.name.c_str(), p,
                  summary.num_vertices, WeightInitMethodName(init.method), init.max_influences,
                  summary.num_weight_joints, 1e3 * summary.seconds, extra.c_str());
      ++num_primitives;
    }
  }
  if (num_primitives == 0) return Fail(options.file + ": has no skinned mesh to weight");

  GltfWriteOptions write;
  write.influence_sets = (init.max_influences + 3) / 4;
  Status s = WriteGlbOutput(options.output, {options.file}, *doc, write);
  if (!s.ok()) return Fail(s.message());
  return 0;
}

}  // namespace rigsolve::cli
