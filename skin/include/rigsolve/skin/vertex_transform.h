// Per-vertex skinning as an affine map: every method (LBS, DQS, centres of rotation, blended) turns a
// vertex's influences into one map x -> A x + b, applied to the rest position and, through the cofactor
// of A, to the rest normal. These templates are the reference the batch kernels are tested against and
// what the fitters differentiate (T may be ceres::Jet; W is the weight type: float, double or Jet).
//
//   Affine3<double> m = LbsVertexTransform<double, float>(skinning, &w.joints[v * k], &w.weights[v * k], k);
//   Vector3d p = ApplyPoint(m, rest);
//   Vector3d n = ApplyNormal(m, rest_normal);
//
// Spaces: skinning[j] = model[j] * inverse_bind[j] maps bind-time model space to posed model space.
#pragma once

#include <cassert>
#include <cstdint>
#include <span>
#include <type_traits>

#include "rigsolve/rig/types.h"

namespace rigsolve {
namespace internal {

// Whether influence slot (joint, w) can be left out of a blend. A zero float or double weight adds
// nothing. A Jet weight whose value is zero still carries a derivative (a weight fitter needs it to move
// the weight off zero), so it is left out only in an unused slot, one whose joint index lies past the
// skinning matrices (SkinWeights::Validate() allows any index where the weight is zero).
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

// The slot with the largest weight (first on ties): DQS and CoR align every quaternion's sign to it.
template <typename W>
int PivotSlot(const uint16_t* joints, const W* weights, int k, size_t num_joints) {
  int pivot = -1;
  for (int i = 0; i < k; ++i) {
    if (joints[i] >= num_joints) continue;
    if (pivot < 0 || weights[pivot] < weights[i]) pivot = i;
  }
  return pivot;
}

}  // namespace internal

// Linear blend: A = Σ w_i A_i, b = Σ w_i b_i over the vertex's k influences.
template <typename T, typename W>
Affine3<T> LbsVertexTransform(std::span<const Affine3<T>> skinning, const uint16_t* joints, const W* weights, int k) {
  Affine3<T> m;
  m.matrix().setZero();
  for (int i = 0; i < k; ++i) {
    if (internal::SkipInfluence(weights[i], joints[i], skinning.size())) continue;
    m.matrix() += skinning[joints[i]].matrix() * T(weights[i]);
  }
  return m;
}

template <typename T>
Vector3<T> ApplyPoint(const Affine3<T>& m, const Vector3<T>& p) {
  return m.linear() * p + m.translation();
}

// The cofactor matrix of A (det(A) A^{-T}): maps normals for any invertible A, with no division.
template <typename T>
Matrix3<T> Cofactor(const Matrix3<T>& a) {
  Matrix3<T> c;
  c.col(0) = a.col(1).cross(a.col(2));
  c.col(1) = a.col(2).cross(a.col(0));
  c.col(2) = a.col(0).cross(a.col(1));
  return c;
}

// The normal under m (cofactor, renormalised); the rest normal itself when A is degenerate. Mirroring
// blends (det A < 0) flip the cofactor, so the sign is fixed to keep the outward side.
template <typename T>
Vector3<T> ApplyNormal(const Affine3<T>& m, const Vector3<T>& n) {
  using std::sqrt;
  const Matrix3<T> a = m.linear();
  Vector3<T> out = Cofactor<T>(a) * n;
  if (a.determinant() < T(0)) out = -out;
  const T n2 = out.squaredNorm();
  if (!(n2 > T(1e-30))) return n;
  return out / sqrt(n2);
}

}  // namespace rigsolve
