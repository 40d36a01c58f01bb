#include "rigsolve/skin/skin_mesh.h"

#include <vector>

#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {

const char* SkinningMethodName(SkinningMethod method) {
  switch (method) {
    case SkinningMethod::kLbs: return "lbs";
    case SkinningMethod::kDqs: return "dqs";
    case SkinningMethod::kCor: return "cor";
    case SkinningMethod::kBlend: return "blend";
  }
  return "unknown";
}

Result<SkinningMethod> ParseSkinningMethod(const std::string& name) {
  for (SkinningMethod m : {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor, SkinningMethod::kBlend}) {
    if (name == SkinningMethodName(m)) return m;
  }
  return InvalidArgument("unknown skinning method '" + name + "' (expected lbs, dqs, cor or blend)");
}

Status SkinMesh(const SkinMeshInput& in, Points3d* positions, Points3d* normals) {
  if (!in.rest || !in.weights) return InvalidArgument("skin mesh: rest positions and weights are required");
  const Eigen::Index nv = in.rest->rows();
  const SkinWeights& w = *in.weights;
  if (w.num_vertices() != nv) {
    return InvalidArgument("skin mesh: " + std::to_string(w.num_vertices()) + " weight rows for " + std::to_string(nv) + " vertices");
  }
  RIGSOLVE_RETURN_IF_ERROR(w.Validate(static_cast<int>(in.skinning.size())));
  const bool with_normals = in.rest_normals && in.rest_normals->rows() > 0;
  if (with_normals && in.rest_normals->rows() != nv) return InvalidArgument("skin mesh: normal count differs from vertex count");
  if (in.method == SkinningMethod::kCor && (!in.centers || in.centers->rows() != nv)) {
    return InvalidArgument("skin mesh: centres of rotation need one centre per vertex");
  }
  if (in.method == SkinningMethod::kBlend && !in.blend.empty()) {
    if (static_cast<Eigen::Index>(in.blend.size()) != nv) return InvalidArgument("skin mesh: blend factors need one per vertex");
    for (float b : in.blend) {
      if (!(b >= 0 && b <= 1)) return InvalidArgument("skin mesh: blend factor " + std::to_string(b) + " is outside [0, 1]");
    }
  }
  // Morphed copies only when a weight moves something.
  Points3d morphed, morphed_normals;
  const Points3d* rest = in.rest;
  const Points3d* rest_normals = in.rest_normals;
  if (!in.morph_targets.empty() || !in.morph_weights.empty()) {
    RIGSOLVE_RETURN_IF_ERROR(ValidateMorphTargets(nv, in.morph_targets, in.morph_weights));
    if (AnyMorphWeight(in.morph_weights)) {
      RIGSOLVE_RETURN_IF_ERROR(
          ApplyMorphTargets(*in.rest, in.morph_targets, in.morph_weights, MorphAttribute::kPositions, &morphed));
      rest = &morphed;
      if (with_normals) {
        RIGSOLVE_RETURN_IF_ERROR(ApplyMorphTargets(*in.rest_normals, in.morph_targets, in.morph_weights,
                                                   MorphAttribute::kNormals, &morphed_normals));
        rest_normals = &morphed_normals;
      }
    }
  }
  std::vector<JointRigidStretch<double>> split;
  if (in.method != SkinningMethod::kLbs) {
    split.reserve(in.skinning.size());
    for (const Affine3<double>& m : in.skinning) split.push_back(SplitRigidStretch(m));
  }
  positions->resize(nv, 3);
  normals->resize(with_normals ? nv : 0, 3);
  const int k = w.influences;
  for (Eigen::Index v = 0; v < nv; ++v) {
    const uint16_t* idx = &w.joints[static_cast<size_t>(v) * k];
    const float* wt = &w.weights[static_cast<size_t>(v) * k];
    Affine3<double> m;
    switch (in.method) {
      case SkinningMethod::kLbs: m = LbsVertexTransform<double, float>(in.skinning, idx, wt, k); break;
      case SkinningMethod::kDqs: m = DqsVertexTransform<double, float>(split, idx, wt, k); break;
      case SkinningMethod::kCor:
        m = CorVertexTransform<double, float>(in.skinning, split, idx, wt, k, in.centers->row(v).transpose());
        break;
      case SkinningMethod::kBlend: {
        const double b = in.blend.empty() ? 0.5 : in.blend[v];
        m.matrix() = LbsVertexTransform<double, float>(in.skinning, idx, wt, k).matrix() * (1 - b) +
                     DqsVertexTransform<double, float>(split, idx, wt, k).matrix() * b;
        break;
      }
    }
    positions->row(v) = ApplyPoint(m, Eigen::Vector3d(rest->row(v).transpose())).transpose();
    if (with_normals) normals->row(v) = ApplyNormal(m, Eigen::Vector3d(rest_normals->row(v).transpose())).transpose();
  }
  return Status::Ok();
}

}  // namespace rigsolve
