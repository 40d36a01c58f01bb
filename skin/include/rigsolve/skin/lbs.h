// Reference linear blend skinning: the per-vertex template the fitters differentiate, and a plain loop
// over a mesh built on it. (The fast batch kernels are in their own header.)
//
//   std::vector<Affine3<double>> model(J), skinning(J);
//   LocalToModel<double>(skeleton, pose.local, model);
//   SkinningMatrices<double>(skeleton, model, skinning);
//   Vector3d p = LbsPoint<double>(skinning, &w.joints[v * k], &w.weights[v * k], k, rest.row(v));
//
// Spaces: rest positions are in model space at bind time (glTF: the mesh's POSITION, which the bind
// matrices map from); skinning[j] = model[j] * inverse_bind[j]; results are posed model space.
// p' = Σ_i w_i skinning[j_i] p. Weights are used as given (normalise them first if they must sum to one).
#pragma once

#include <cassert>
#include <cstdint>
#include <span>
#include <type_traits>

#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_weights.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {
// One vertex: `joints` and `weights` point at its k influences. W may differ from T (float weights with
// Jet poses) or equal it (Jet weights, when fitting weights).
template <typename T, typename W>
Vector3<T> LbsPoint(std::span<const Affine3<T>> skinning, const uint16_t* joints, const W* weights, int k,
                    const Vector3<T>& rest) {
  Vector3<T> p = Vector3<T>::Zero();
  for (int i = 0; i < k; ++i) {
    const W w = weights[i];
    if (internal::SkipInfluence(w, joints[i], skinning.size())) continue;
    p += (skinning[joints[i]] * rest) * T(w);
  }
  return p;
}

// The blended 3x3 linear part Σ w_i A_i, whose inverse transpose maps normals.
template <typename T, typename W>
Matrix3<T> LbsBlendedLinear(std::span<const Affine3<T>> skinning, const uint16_t* joints, const W* weights, int k) {
  return LbsVertexTransform<T, W>(skinning, joints, weights, k).linear();
}

// A normal through the blended matrix's cofactor (the inverse transpose up to a positive factor),
// renormalised; returns the input when the blend is degenerate.
template <typename T, typename W>
Vector3<T> LbsNormal(std::span<const Affine3<T>> skinning, const uint16_t* joints, const W* weights, int k,
                     const Vector3<T>& rest_normal) {
  return ApplyNormal<T>(LbsVertexTransform<T, W>(skinning, joints, weights, k), rest_normal);
}

// The whole mesh, double precision: `rest` and `out` are V x 3 (model space), weights V x k.
// Fails (kInvalidArgument) when the counts disagree, or with the status of Validate(skinning.size()) when
// the weights fail it (kOutOfRange for a joint index past the skinning matrices).
Status SkinLbs(std::span<const Affine3<double>> skinning, const Points3d& rest, const SkinWeights& weights,
               Points3d* out);

}  // namespace rigsolve
