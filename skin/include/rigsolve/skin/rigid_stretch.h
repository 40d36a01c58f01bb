// A skinning matrix split into its rigid part and the rest: M = [R S | t] with R a rotation (as a unit
// dual quaternion together with t) and S = R^T A, which is symmetric positive definite for any matrix
// with det > 0 (the polar decomposition) and the identity for a rigid M. glTF allows scaled joints;
// dual quaternion skinning and centres of rotation blend R and t as rigid motions and S linearly, and
// apply S first (in bind space): x -> R_blend (S_blend x) + t_blend.
//
//   std::vector<JointRigidStretch<double>> split(J);
//   for (int j = 0; j < J; ++j) split[j] = SplitRigidStretch(skinning[j]);
//
// The rotation is found by Newton's polar iteration X <- (X + X^{-T}) / 2, which needs only products and
// 3x3 inverses, so it is exact to rounding for rigid matrices (one step) and differentiable for Jets.
// A mirroring matrix (det < 0) gets R from -A's polar factor and S = R^T A (negative definite).
// A singular A (a joint scaled to zero) gives R = identity and S = A.
#pragma once

#include <cmath>

#include "rigsolve/rig/dual_quaternion.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

template <typename T>
struct JointRigidStretch {
  DualQuaternion<T> dq;                              // R and t as a unit dual quaternion
  Matrix3<T> stretch = Matrix3<T>::Identity();       // S = R^T A
};

template <typename T>
Matrix3<T> PolarRotation(const Matrix3<T>& a_in) {
  using std::abs;
  Matrix3<T> a = a_in;
  T det = a.determinant();
  if (det < T(0)) { a = -a; det = -det; }
  const T scale = a.cwiseAbs().maxCoeff();
  if (!(det > T(1e-12) * scale * scale * scale)) return Matrix3<T>::Identity();
  Matrix3<T> x = a;
  for (int it = 0; it < 30; ++it) {
    const Matrix3<T> next = (x + x.inverse().transpose()) * T(0.5);
    const T change = (next - x).cwiseAbs().maxCoeff();
    x = next;
    if (change < T(1e-14)) break;
  }
  return x;
}

template <typename T>
JointRigidStretch<T> SplitRigidStretch(const Affine3<T>& m) {
  JointRigidStretch<T> out;
  const Matrix3<T> r = PolarRotation<T>(m.linear());
  out.stretch = r.transpose() * m.linear();
  Quaternion<T> q(r);
  q.normalize();
  out.dq = DualQuaternion<T>::FromRigid(q, m.translation());
  return out;
}

}  // namespace rigsolve
