#include "rigsolve/io/gltf_rigged_mesh.h"

#include <algorithm>
#include <utility>

#include "rigsolve/rig/animation.h"

namespace rigsolve {

Result<GltfDocument> RiggedMeshDocument(const Skeleton& skeleton, MeshPrimitive primitive,
                                        std::span<const double> times, std::span<const Pose> poses,
                                        const std::string& name) {
  const int nv = static_cast<int>(primitive.positions.rows());
  if (nv == 0) return InvalidArgument("RiggedMeshDocument: the mesh has no vertices");
  if (primitive.weights.num_vertices() != nv) {
    return InvalidArgument("RiggedMeshDocument: weights for " + std::to_string(primitive.weights.num_vertices()) +
                           " vertices; the mesh has " + std::to_string(nv));
  }
  Result<Animation> animation = AnimationFromPoses(skeleton, times, poses, name);
  if (!animation.ok()) return animation.status();
  GltfDocument doc;
  doc.skins.push_back({name, skeleton, {}});
  Mesh mesh;
  mesh.name = name;
  mesh.skin = 0;
  mesh.primitives.push_back(std::move(primitive));
  doc.meshes.push_back(std::move(mesh));
  doc.animations.push_back(std::move(animation).value());
  return doc;
}

GltfWriteOptions AllInfluencesWriteOptions(const GltfDocument& document) {
  GltfWriteOptions options;
  for (const Mesh& mesh : document.meshes) {
    for (const MeshPrimitive& prim : mesh.primitives) {
      options.influence_sets = std::max(options.influence_sets, (prim.weights.influences + 3) / 4);
    }
  }
  return options;
}

}  // namespace rigsolve
