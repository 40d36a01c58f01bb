// DualQuaternion<T>: a rigid motion as real + ε dual, the blending unit of dual quaternion skinning.
//
//   DualQuaterniond dq = DualQuaterniond::FromRigid(q, t);   // rotate by q, then translate by t
//   Vector3d p2 = dq.TransformPoint(p);
//
// real is the rotation q; dual = 0.5 (0, t) q. For blending, sum w_i dq_i (with each sign aligned to a
// pivot) then Normalized() divides both parts by |real| and removes the dual's component along real.
#pragma once

#include "rigsolve/rig/types.h"

namespace rigsolve {

template <typename T>
struct DualQuaternion {
  Quaternion<T> real = Quaternion<T>::Identity();
  Quaternion<T> dual = Quaternion<T>(T(0), T(0), T(0), T(0));

  static DualQuaternion FromRigid(const Quaternion<T>& q, const Vector3<T>& t) {
    DualQuaternion d;
    d.real = q;
    const Quaternion<T> tq(T(0), t.x(), t.y(), t.z());
    d.dual.coeffs() = (tq * q).coeffs() * T(0.5);
    return d;
  }
  Quaternion<T> Rotation() const { return real; }
  Vector3<T> Translation() const {
    // t = 2 dual real*, for a unit real part.
    return (dual * real.conjugate()).vec() * T(2);
  }
  Vector3<T> TransformPoint(const Vector3<T>& p) const { return real * p + Translation(); }

  // Blending helpers: a linear combination of coefficients, as DQS accumulates them.
  DualQuaternion& AddScaled(const DualQuaternion& o, T w) {
    real.coeffs() += o.real.coeffs() * w;
    dual.coeffs() += o.dual.coeffs() * w;
    return *this;
  }
  // Unit dual quaternion nearest to this one: both parts divided by |real|, then the dual part made
  // orthogonal to the real part. Precondition: |real| > 0 (callers guard against a zero blend).
  DualQuaternion Normalized() const {
    using std::sqrt;
    const T n = real.coeffs().norm();
    DualQuaternion r;
    r.real.coeffs() = real.coeffs() / n;
    r.dual.coeffs() = dual.coeffs() / n;
    r.dual.coeffs() -= r.real.coeffs() * r.real.coeffs().dot(r.dual.coeffs());
    return r;
  }
};

using DualQuaterniond = DualQuaternion<double>;
using DualQuaternionf = DualQuaternion<float>;

}  // namespace rigsolve
