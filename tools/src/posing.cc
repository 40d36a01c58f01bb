#include "posing.h"

#include <algorithm>
#include <array>
#include <iostream>
#include <map>

#include "cli_util.h"
#include "rigsolve/skin/volume.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/morph_targets.h"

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

std::vector<double> MorphWeightsAt(const GltfDocument& doc, const Mesh& mesh, int animation, double t) {
  std::vector<double> weights = mesh.morph_weights;
  if (animation >= 0) SampleMorphWeights(doc.animations[animation], mesh.source_node, t, weights);
  return weights;
}

Result<PosableDocument> PreparePosing(const GltfDocument& doc, SkinningMethod method) {
  PosableDocument p;
  p.doc = &doc;
  p.method = method;
  int unnormalized = 0, zero = 0;
  for (const Mesh& mesh : doc.meshes) {
    for (const MeshPrimitive& prim : mesh.primitives) {
      SkinWeights w = prim.weights;
      unnormalized += w.SumStats(1e-3).num_unnormalized;
      zero += w.Normalize();
      if (method == SkinningMethod::kCor) {
        std::vector<uint32_t> implicit;  // non-indexed triangles: consecutive vertex triples
        if (prim.indices.empty()) {
          for (uint32_t v = 0; v + 2 < static_cast<uint32_t>(prim.positions.rows()); v += 3) implicit.insert(implicit.end(), {v, v + 1, v + 2});
        }
        Result<Points3d> centers =
            ComputeRotationCenters(prim.positions, prim.indices.empty() ? implicit : prim.indices, w);
        if (!centers.ok()) return centers.status().WithContext("mesh '" + mesh.name + "' centres of rotation");
        p.centers.push_back(std::move(centers).value());
      }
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
  std::vector<Pose> poses;
  for (size_t s = 0; s < doc.skins.size(); ++s) {
    const Skeleton& skeleton = doc.skins[s].skeleton;
    Pose pose = RestPose(skeleton);
    if (animation >= 0) SampleAnimation(doc.animations[animation], skeleton, t, &pose);
    std::vector<Affine3<double>> model(skeleton.num_joints());
    skinning[s].resize(skeleton.num_joints());
    LocalToModel<double>(skeleton, pose.local, model);
    SkinningMatrices<double>(skeleton, model, skinning[s]);
    poses.push_back(std::move(pose));
  }
  PosedPrimitives out;
  out.poses = std::move(poses);
  size_t index = 0;
  for (const Mesh& mesh : doc.meshes) {
    const std::vector<double> weights = MorphWeightsAt(doc, mesh, animation, t);
    for (const MeshPrimitive& prim : mesh.primitives) {
      const size_t i = index++;
      Points3d positions, normals;
      if (mesh.skin < 0) {
        RIGSOLVE_RETURN_IF_ERROR(ApplyMorphTargets(prim.positions, prim.morph_targets, weights, MorphAttribute::kPositions, &positions));
        RIGSOLVE_RETURN_IF_ERROR(ApplyMorphTargets(prim.normals, prim.morph_targets, weights, MorphAttribute::kNormals, &normals));
      } else {
        SkinMeshInput in;
        in.method = posable.method;
        in.skinning = skinning[mesh.skin];
        in.rest = &prim.positions;
        in.rest_normals = &prim.normals;
        in.weights = &posable.weights[i];
        in.morph_targets = prim.morph_targets;
        in.morph_weights = weights;
        if (posable.method == SkinningMethod::kCor) in.centers = &posable.centers[i];
        RIGSOLVE_RETURN_IF_ERROR(SkinMesh(in, &positions, &normals));
      }
      out.positions.push_back(std::move(positions));
      out.normals.push_back(std::move(normals));
      out.indices.push_back(prim.indices);
    }
  }
  return out;
}

void PrintVolumeChanges(const GltfDocument& doc, const PosedPrimitives& posed, double t) {
  size_t index = 0;
  for (const Mesh& mesh : doc.meshes) {
    for (size_t p = 0; p < mesh.primitives.size(); ++p, ++index) {
      const MeshPrimitive& prim = mesh.primitives[p];
      // Weld seams: the first vertex at each exact rest position stands for all of them.
      std::map<std::array<double, 3>, uint32_t> first;
      std::vector<uint32_t> representative(prim.positions.rows());
      for (Eigen::Index v = 0; v < prim.positions.rows(); ++v) {
        const std::array<double, 3> key = {prim.positions(v, 0), prim.positions(v, 1), prim.positions(v, 2)};
        representative[v] = first.emplace(key, static_cast<uint32_t>(v)).first->second;
      }
      std::vector<uint32_t> triangles;
      const size_t corners = prim.indices.empty() ? static_cast<size_t>(prim.positions.rows()) / 3 * 3 : prim.indices.size();
      for (size_t c = 0; c < corners; ++c) triangles.push_back(representative[prim.indices.empty() ? c : prim.indices[c]]);
      Result<VolumeChange> change = VolumeRatio(prim.positions, posed.positions[index], triangles);
      std::cout << "volume t=" << t << " mesh '" << mesh.name << "' primitive " << p << ": ";
      if (change.ok()) {
        std::cout << "rest " << change->rest_volume << ", posed " << change->posed_volume << ", ratio " << change->ratio << "\n";
      } else {
        std::cout << "not closed: " << change.status().message() << "\n";
      }
    }
  }
}

Result<GltfDocument> PosedDocument(const GltfDocument& source, const PosedPrimitives& posed) {
  GltfDocument out = source;
  for (size_t s = 0; s < out.skins.size(); ++s) {
    const Skeleton& k = source.skins[s].skeleton;
    RawSkeleton raw;
    for (int j = 0; j < k.num_joints(); ++j) {
      RawJoint joint;
      joint.name = k.name(j);
      joint.parent = k.parent(j);
      joint.rest_local = posed.poses.at(s).local[j];
      joint.inverse_bind = k.inverse_bind(j);
      joint.source_index = k.source_index(j);
      raw.joints.push_back(std::move(joint));
    }
    Result<Skeleton> skeleton = Skeleton::Build(raw);
    if (!skeleton.ok()) return skeleton.status().WithContext("skin '" + source.skins[s].name + "' posed");
    out.skins[s].skeleton = std::move(skeleton).value();
  }
  size_t index = 0;
  for (Mesh& mesh : out.meshes) {
    for (MeshPrimitive& prim : mesh.primitives) {
      prim.positions = posed.positions[index];
      prim.normals = posed.normals[index];
      prim.weights = SkinWeights();
      ++index;
    }
    mesh.skin = -1;
    // The posed positions hold the morph; the targets stay in the file at weight zero.
    std::fill(mesh.morph_weights.begin(), mesh.morph_weights.end(), 0.0);
  }
  out.animations.clear();
  return out;
}

}  // namespace rigsolve::cli
