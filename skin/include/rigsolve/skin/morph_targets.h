// Morph targets (blend shapes): per-vertex displacements added to a primitive's bind-time positions and
// normals before skinning, weighted per mesh, as glTF 2.0 defines them and three.js applies them:
//   p = p0 + Σ_t w_t Δp_t,   n = n0 + Σ_t w_t Δn_t   (skinning renormalises the normals it maps).
//
//   Points3d morphed;
//   RIGSOLVE_RETURN_IF_ERROR(ApplyMorphTargets(prim.positions, prim.morph_targets, weights,
//                                              MorphAttribute::kPositions, &morphed));
//
// Weights are used as given: glTF does not bound them (negative and > 1 extrapolate), and a zero weight
// adds nothing. SkinMesh (skin_mesh.h) takes the targets and weights itself.
#pragma once

#include <span>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

struct MorphTarget {
  Points3d positions;  // V x 3 displacements, or 0 rows when the target moves no position
  Points3d normals;    // V x 3 displacements, or 0 rows
};

enum class MorphAttribute { kPositions, kNormals };

// out = base + Σ_t weights[t] × (targets[t]'s displacements of `attribute`); targets without that
// attribute add nothing. `out` may be `&base`. A base with 0 rows (a primitive without normals) gives 0
// rows. Fails (kInvalidArgument) when weights and targets differ in count, a target's displacements
// have neither 0 nor base.rows() rows, a weight is not finite, or a displacement with a non-zero weight
// holds NaN or Inf (zero-weight targets are not read).
Status ApplyMorphTargets(const Points3d& base, std::span<const MorphTarget> targets, std::span<const double> weights,
                         MorphAttribute attribute, Points3d* out);

// Counts only: one weight per target, each finite; every target's positions and normals 0 or
// num_vertices rows (kInvalidArgument naming the target otherwise).
Status ValidateMorphTargets(Eigen::Index num_vertices, std::span<const MorphTarget> targets,
                            std::span<const double> weights);

// Whether any weight is non-zero (a mesh at its base shape needs no morphing).
bool AnyMorphWeight(std::span<const double> weights);

}  // namespace rigsolve
