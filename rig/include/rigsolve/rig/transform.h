// Transform<T>: translation, unit rotation and per-axis scale, the TRS form glTF uses for nodes.
//
//   Transform<double> local{Vector3d(0, 1, 0), Quaterniond::Identity(), Vector3d::Ones()};
//   Vector3d p = local * Vector3d(1, 0, 0);     // scale, then rotate, then translate
//   Affine3<double> m = local.ToAffine();       // the same map as a 3x4 matrix
//
// A point maps as p' = t + R (s ∘ p). Composition and inversion are exact when the scale is uniform;
// with non-uniform scale the product of two TRS transforms may contain shear and is not a TRS any more,
// which is why forward kinematics composes in Affine3 (see fk.h). Templated on the scalar (Jet-safe).
#pragma once

#include <cmath>

#include "rigsolve/rig/types.h"

namespace rigsolve {

template <typename T>
struct Transform {
  Vector3<T> translation = Vector3<T>::Zero();
  Quaternion<T> rotation = Quaternion<T>::Identity();  // unit
  Vector3<T> scale = Vector3<T>::Ones();

  static Transform Identity() { return Transform(); }

  Vector3<T> operator*(const Vector3<T>& p) const {
    return translation + rotation * scale.cwiseProduct(p);
  }

  // this ∘ b: apply b first. Exact when this->scale is uniform (then R_a S_a R_b = R_a R_b S_a).
  Transform operator*(const Transform& b) const {
    Transform r;
    r.translation = (*this) * b.translation;
    r.rotation = rotation * b.rotation;
    r.scale = scale.cwiseProduct(b.scale);
    return r;
  }

  // The inverse map; exact when the scale is uniform and non-zero.
  Transform Inverse() const {
    Transform r;
    r.rotation = rotation.conjugate();
    r.scale = scale.cwiseInverse();
    r.translation = -(r.scale.cwiseProduct(r.rotation * translation));
    return r;
  }

  Affine3<T> ToAffine() const {
    Affine3<T> m;
    m.linear() = rotation.toRotationMatrix() * scale.asDiagonal();
    m.translation() = translation;
    return m;
  }
  Matrix4<T> ToMatrix() const {
    Matrix4<T> m = Matrix4<T>::Identity();
    m.template topRows<3>() = ToAffine().matrix();
    return m;
  }

  template <typename U>
  Transform<U> cast() const {
    return Transform<U>{translation.template cast<U>(), rotation.template cast<U>(), scale.template cast<U>()};
  }
};

// Splits an affine matrix into TRS. Scale is the column norms, with the sign of the determinant put on
// x so that the rotation is proper. Returns false (leaving *out best effort) when the linear part has
// shear beyond `tolerance` (relative to the largest scale), is singular, or holds NaN/Inf.
bool DecomposeTrs(const Affine3<double>& m, Transform<double>* out, double tolerance = 1e-5);

}  // namespace rigsolve
