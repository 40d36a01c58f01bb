// Reference skinning of a whole mesh in double precision with any method: the per-vertex templates in
// a plain loop. Offline tools use it; runtime code uses the batch kernels (skinning_job.h).
//
//   SkinMeshInput in;
//   in.method = SkinningMethod::kDqs;
//   in.skinning = skinning;                 // J matrices: model * inverse bind
//   in.rest = &prim.positions;              // V x 3, bind-time model space
//   in.rest_normals = &prim.normals;        // V x 3 or empty
//   in.weights = &prim.weights;             // V x k
//   Points3d positions, normals;
//   RIGSOLVE_RETURN_IF_ERROR(SkinMesh(in, &positions, &normals));
#pragma once

#include <span>
#include <string>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/morph_targets.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

enum class SkinningMethod {
  kLbs,    // linear blend skinning
  kDqs,    // dual quaternion skinning (dqs.h)
  kCor,    // optimised centres of rotation (cor.h)
  kBlend,  // per-vertex mix of LBS and DQS: (1 - b) LBS + b DQS
};

const char* SkinningMethodName(SkinningMethod method);  // "lbs", "dqs", "cor", "blend"
Result<SkinningMethod> ParseSkinningMethod(const std::string& name);

struct SkinMeshInput {
  SkinningMethod method = SkinningMethod::kLbs;
  std::span<const Affine3<double>> skinning;  // J skinning matrices
  const Points3d* rest = nullptr;             // V x 3
  const Points3d* rest_normals = nullptr;     // V x 3, or null / 0 rows for no normals
  const SkinWeights* weights = nullptr;       // V x k
  const Points3d* centers = nullptr;          // kCor: V x 3 centres of rotation (cor.h)
  std::span<const float> blend;               // kBlend: V factors in [0, 1]; empty: 0.5 everywhere
  // Morph targets applied to rest and rest_normals before skinning (morph_targets.h), one weight each;
  // empty: none. kCor's centres are used as given (compute them on the base mesh, as a file's are).
  std::span<const MorphTarget> morph_targets = {};
  std::span<const double> morph_weights = {};
};

// Fails (kInvalidArgument) when rest or weights is null, counts disagree (weights, normals, centres,
// blend, morph targets and their weights), the weights fail Validate(J), a blend factor is outside [0, 1], or kCor has no centres.
// `normals` is resized to 0 rows when there are no rest normals. Safe to call concurrently with
// distinct outputs (the inputs are only read).
Status SkinMesh(const SkinMeshInput& input, Points3d* positions, Points3d* normals);

}  // namespace rigsolve
