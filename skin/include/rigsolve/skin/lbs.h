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

namespace rigsolve {
namespace internal {

// Whether influence slot (joint, w) can be left out of a blend. A zero float or double weight adds
// nothing. A Jet weight whose value is zero still carries a derivative (a weight fitter needs it to move
// the weight off zero), so it is left out only in an unused slot, one whose joint index lies past the
// skinning matrices (Validate() allows any index where the weight is zero).
template <typename W>
bool SkipInfluence(const W& w, uint16_t joint, size_t num_joints) {
  if (joint >= num_joints) {
    assert(w == W(0) && "joint index past the skinning matrices");
    return true;
  }
  if constexpr (std::is_arithmetic_v<W>) {
    return w == W(0);
  } else {
    return false;
  }
}

}  // namespace internal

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
  Matrix3<T> m = Matrix3<T>::Zero();
  for (int i = 0; i < k; ++i) {
    if (internal::SkipInfluence(weights[i], joints[i], skinning.size())) continue;
    m += skinning[joints[i]].linear() * T(weights[i]);
  }
  return m;
}

// A normal through the blended matrix's cofactor (the inverse transpose up to a positive factor for
// orientation-preserving blends), renormalised; returns the input when the blend is degenerate.
template <typename T, typename W>
Vector3<T> LbsNormal(std::span<const Affine3<T>> skinning, const uint16_t* joints, const W* weights, int k,
                     const Vector3<T>& rest_normal) {
  using std::sqrt;
  const Matrix3<T> m = LbsBlendedLinear<T, W>(skinning, joints, weights, k);
  Matrix3<T> cof;
  cof.col(0) = m.col(1).cross(m.col(2));
  cof.col(1) = m.col(2).cross(m.col(0));
  cof.col(2) = m.col(0).cross(m.col(1));
  Vector3<T> n = cof * rest_normal;
  const T n2 = n.squaredNorm();
  if (!(n2 > T(1e-30))) return rest_normal;
  return n / sqrt(n2);
}

// The whole mesh, double precision: `rest` and `out` are V x 3 (model space), weights V x k.
// Fails (kInvalidArgument) when the counts disagree, or with the status of Validate(skinning.size()) when
// the weights fail it (kOutOfRange for a joint index past the skinning matrices).
Status SkinLbs(std::span<const Affine3<double>> skinning, const Points3d& rest, const SkinWeights& weights,
               Points3d* out);

}  // namespace rigsolve
