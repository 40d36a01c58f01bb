#include "posing.h"

#include "cli_util.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/skin/lbs.h"

namespace rigsolve::cli {

Result<int> FindAnimation(const GltfDocument& doc, const std::string& text) {
  const int n = static_cast<int>(doc.animations.size());
  if (text.empty()) return n > 0 ? 0 : -1;
  for (int i = 0; i < n; ++i) {
    if (doc.animations[i].name == text) return i;
  }
  try {
    size_t used = 0;
    const int i = std::stoi(text, &used);
    if (used == text.size() && i >= 0 && i < n) return i;
  } catch (const std::exception&) {
  }
  return NotFound("no animation '" + text + "' (the file has " + std::to_string(n) + ")");
}

Result<PosableDocument> PreparePosing(const GltfDocument& doc) {
  PosableDocument p;
  p.doc = &doc;
  int unnormalized = 0, zero = 0;
  for (const Mesh& mesh : doc.meshes) {
    for (const MeshPrimitive& prim : mesh.primitives) {
      SkinWeights w = prim.weights;
      unnormalized += w.SumStats(1e-3).num_unnormalized;
      zero += w.Normalize();
      p.weights.push_back(std::move(w));
    }
  }
  if (unnormalized > 0) {
    Warn(std::to_string(unnormalized) + " vertices have weights that do not sum to one; renormalised");
  }
  if (zero > 0) Warn(std::to_string(zero) + " vertices have all-zero weights; they skin to the origin");
  return p;
}

Result<PosedPrimitives> PoseAt(const PosableDocument& posable, int animation, double t) {
  const GltfDocument& doc = *posable.doc;
  // Skinning matrices once per skin, shared by every mesh bound to it.
  std::vector<std::vector<Affine3<double>>> skinning(doc.skins.size());
  for (size_t s = 0; s < doc.skins.size(); ++s) {
    const Skeleton& skeleton = doc.skins[s].skeleton;
    Pose pose = RestPose(skeleton);
    if (animation >= 0) SampleAnimation(doc.animations[animation], skeleton, t, &pose);
    std::vector<Affine3<double>> model(skeleton.num_joints());
    skinning[s].resize(skeleton.num_joints());
    LocalToModel<double>(skeleton, pose.local, model);
    SkinningMatrices<double>(skeleton, model, skinning[s]);
  }
  PosedPrimitives out;
  size_t index = 0;
  for (const Mesh& mesh : doc.meshes) {
    for (const MeshPrimitive& prim : mesh.primitives) {
      const SkinWeights& w = posable.weights[index++];
      Points3d positions;
      if (mesh.skin < 0) {
        positions = prim.positions;
      } else {
        RIGSOLVE_RETURN_IF_ERROR(SkinLbs(skinning[mesh.skin], prim.positions, w, &positions));
      }
      Points3d normals(prim.normals.rows(), 3);
      for (Eigen::Index v = 0; v < prim.normals.rows() && mesh.skin >= 0; ++v) {
        const size_t o = static_cast<size_t>(v) * w.influences;
        normals.row(v) = LbsNormal<double, float>(skinning[mesh.skin], &w.joints[o], &w.weights[o], w.influences,
                                                  prim.normals.row(v).transpose()).transpose();
      }
      if (mesh.skin < 0) normals = prim.normals;
      out.positions.push_back(std::move(positions));
      out.normals.push_back(std::move(normals));
      out.indices.push_back(prim.indices);
    }
  }
  return out;
}

GltfDocument PosedDocument(const GltfDocument& source, const PosedPrimitives& posed) {
  GltfDocument out;
  size_t index = 0;
  for (const Mesh& mesh : source.meshes) {
    Mesh m;
    m.name = mesh.name;
    for (size_t p = 0; p < mesh.primitives.size(); ++p, ++index) {
      MeshPrimitive prim;
      prim.positions = posed.positions[index];
      prim.normals = posed.normals[index];
      prim.indices = posed.indices[index];
      m.primitives.push_back(std::move(prim));
    }
    out.meshes.push_back(std::move(m));
  }
  return out;
}

}  // namespace rigsolve::cli
