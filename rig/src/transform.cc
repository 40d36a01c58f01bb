#include "rigsolve/rig/transform.h"

namespace rigsolve {

bool DecomposeTrs(const Affine3<double>& m, Transform<double>* out, double tolerance) {
  *out = Transform<double>::Identity();
  if (!m.matrix().allFinite()) return false;
  out->translation = m.translation();
  Matrix3<double> l = m.linear();
  Vector3<double> s(l.col(0).norm(), l.col(1).norm(), l.col(2).norm());
  const double smax = s.maxCoeff();
  if (!(smax > 0) || s.minCoeff() <= 1e-12 * smax) return false;
  if (l.determinant() < 0) s.x() = -s.x();
  Matrix3<double> r = l * s.cwiseInverse().asDiagonal();
  // A TRS linear part has orthonormal columns after removing the scale; anything else is shear.
  const double shear = (r.transpose() * r - Matrix3<double>::Identity()).cwiseAbs().maxCoeff();
  out->rotation = Quaternion<double>(r).normalized();
  out->scale = s;
  return shear <= tolerance;
}

}  // namespace rigsolve
