// Dual quaternion skinning (Kavan, Collins, Žára, O'Sullivan 2008, "Geometric skinning with approximate
// dual quaternion blending"), per vertex, as an affine map (see vertex_transform.h).
//
//   Affine3<double> m = DqsVertexTransform<double, float>(split, joints, weights, k);  // split: rigid_stretch.h
//   Vector3d p = ApplyPoint(m, rest);
//
// Each influence's dual quaternion has its sign aligned to the pivot (the influence with the largest
// weight: deterministic, and stable while a fitter moves the weights), the blend Σ w_i s_i dq_i is
// normalised by its real part's norm, and the stretch parts blend linearly and apply first:
//   x -> R(q) (S x) + t,  q = b.real / |b.real|,  t = 2 vec(b.dual conj(b.real)) / |b.real|^2.
// When |b.real| is (near) zero — no valid influence, or weights that cancel — the pivot's own motion is
// used (Jet-safe: no division by zero).
#pragma once

#include <span>

#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {

// The blended (unnormalised) dual quaternion and stretch of one vertex; returns false when the vertex has
// no valid influence.
template <typename T, typename W>
bool DqsBlend(std::span<const JointRigidStretch<T>> joints, const uint16_t* index, const W* weights, int k,
              DualQuaternion<T>* blend, Matrix3<T>* stretch, int* pivot_joint) {
  const int pivot = internal::PivotSlot(index, weights, k, joints.size());
  if (pivot < 0) return false;
  const Quaternion<T>& pivot_real = joints[index[pivot]].dq.real;
  blend->real.coeffs().setZero();
  blend->dual.coeffs().setZero();
  stretch->setZero();
  for (int i = 0; i < k; ++i) {
    if (internal::SkipInfluence(weights[i], index[i], joints.size())) continue;
    const JointRigidStretch<T>& j = joints[index[i]];
    const T w = T(weights[i]);
    const T signed_w = pivot_real.coeffs().dot(j.dq.real.coeffs()) < T(0) ? -w : w;
    blend->AddScaled(j.dq, signed_w);
    *stretch += j.stretch * w;
  }
  *pivot_joint = index[pivot];
  return true;
}

template <typename T, typename W>
Affine3<T> DqsVertexTransform(std::span<const JointRigidStretch<T>> joints, const uint16_t* index, const W* weights, int k) {
  DualQuaternion<T> b;
  Matrix3<T> s;
  int pivot = -1;
  Affine3<T> m = Affine3<T>::Identity();
  if (!DqsBlend<T, W>(joints, index, weights, k, &b, &s, &pivot)) return m;
  using std::sqrt;
  const T n2 = b.real.coeffs().squaredNorm();
  if (!(n2 > T(1e-16))) {
    const DualQuaternion<T>& p = joints[pivot].dq;  // weights cancel: the pivot's rigid motion
    m.linear() = p.real.toRotationMatrix() * s;
    m.translation() = p.Translation();
    return m;
  }
  const T n = sqrt(n2);
  m.linear() = Quaternion<T>(b.real.coeffs() / n).toRotationMatrix() * s;
  m.translation() = (b.dual * b.real.conjugate()).vec() * (T(2) / n2);
  return m;
}

}  // namespace rigsolve
