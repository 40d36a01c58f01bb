// Quaternion helpers: short-path slerp and nlerp, axis-angle conversions, and the one place that converts
// between Eigen's memory order (x, y, z, w: glTF's order too) and Ceres' rotation.h order (w, x, y, z).
//
//   Quaterniond a = AngleAxisToQuaternion(Vector3d(0, 0, 1.5));   // axis * angle, radians
//   Quaterniond b = Slerp(a, Quaterniond::Identity(), 0.25);       // always along the short arc
//   double wxyz[4]; ToCeresOrder(b, wxyz);                          // for ceres::QuaternionRotatePoint
//
// Every function is templated on the scalar and Jet-safe: the small-angle branches avoid sqrt(0) and
// divisions by zero, as Ceres' AngleAxisToQuaternion does, so derivatives stay finite at the identity.
#pragma once

#include <cmath>

#include "rigsolve/rig/types.h"

namespace rigsolve {

// Eigen quaternion (x, y, z, w in memory) to and from a w, x, y, z array as Ceres' rotation.h expects.
template <typename T>
void ToCeresOrder(const Quaternion<T>& q, T* wxyz) {
  wxyz[0] = q.w(); wxyz[1] = q.x(); wxyz[2] = q.y(); wxyz[3] = q.z();
}
template <typename T>
Quaternion<T> FromCeresOrder(const T* wxyz) {
  return Quaternion<T>(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);  // Eigen's constructor takes w first
}
// Eigen quaternion from an x, y, z, w array (glTF, numpy (J, 4) arrays, Eigen's own memory order).
template <typename T>
Quaternion<T> FromXyzw(const T* xyzw) {
  return Quaternion<T>(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
}

// Rotation vector (unit axis times angle in radians) to a unit quaternion.
template <typename T>
Quaternion<T> AngleAxisToQuaternion(const Vector3<T>& aa) {
  using std::cos; using std::sin; using std::sqrt;
  const T theta2 = aa.squaredNorm();
  if (theta2 > T(1e-24)) {
    const T theta = sqrt(theta2);
    const T k = sin(theta * T(0.5)) / theta;
    return Quaternion<T>(cos(theta * T(0.5)), aa.x() * k, aa.y() * k, aa.z() * k);
  }
  // First-order expansion: exact derivative at zero, no sqrt(0).
  return Quaternion<T>(T(1), aa.x() * T(0.5), aa.y() * T(0.5), aa.z() * T(0.5));
}

// Unit quaternion to a rotation vector with angle in [0, pi] (q and -q give the same result).
template <typename T>
Vector3<T> QuaternionToAngleAxis(const Quaternion<T>& q_in) {
  using std::atan2; using std::sqrt;
  Quaternion<T> q = q_in;
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();
  const T s2 = q.vec().squaredNorm();
  if (s2 > T(1e-24)) {
    const T s = sqrt(s2);
    return q.vec() * (T(2) * atan2(s, q.w()) / s);
  }
  return q.vec() * T(2);
}

// Normalised linear interpolation along the short path (sign of b aligned with a).
template <typename T>
Quaternion<T> Nlerp(const Quaternion<T>& a, const Quaternion<T>& b, T t) {
  const T sign = a.dot(b) < T(0) ? T(-1) : T(1);
  Vector4<T> c = a.coeffs() * (T(1) - t) + b.coeffs() * (sign * t);
  return Quaternion<T>(c / c.norm());
}

// Spherical linear interpolation along the short path; falls back to nlerp when a and b nearly coincide
// (where slerp's 1 / sin(angle) blows up and nlerp is exact to second order).
template <typename T>
Quaternion<T> Slerp(const Quaternion<T>& a, const Quaternion<T>& b, T t) {
  using std::acos; using std::sin;
  T d = a.dot(b);
  Vector4<T> bc = b.coeffs();
  if (d < T(0)) { d = -d; bc = -bc; }
  if (d > T(0.99999)) return Nlerp(a, Quaternion<T>(bc), t);  // angle < 0.009 rad: nlerp error < 1e-8 rad
  const T angle = acos(d);
  const T inv_sin = T(1) / sin(angle);
  const T wa = sin((T(1) - t) * angle) * inv_sin;
  const T wb = sin(t * angle) * inv_sin;
  return Quaternion<T>(Vector4<T>(a.coeffs() * wa + bc * wb));
}

// The angle in [0, pi] of the rotation that takes a to b.
template <typename T>
T AngularDistance(const Quaternion<T>& a, const Quaternion<T>& b) {
  using std::abs; using std::atan2;
  const Quaternion<T> d = a.conjugate() * b;
  return T(2) * atan2(d.vec().norm(), abs(d.w()));
}

}  // namespace rigsolve
