// Private helpers shared by the analytic and iterative IK solvers (two_bone, aim, ccd, fabrik).
#pragma once

#include <cmath>

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/types.h"

namespace rigsolve::ik_internal {

inline constexpr double kPi = 3.14159265358979323846;

// Whether a model-space linear part can give a rotation: finite, no zero column, positive determinant.
inline bool UsableLinear(const Eigen::Matrix3d& m) {
  if (!m.allFinite()) return false;
  const double scale = m.colwise().norm().maxCoeff();
  if (!(scale > 1e-12)) return false;
  if (m.colwise().norm().minCoeff() < 1e-9 * scale) return false;
  return m.determinant() > 1e-9 * scale * scale * scale;
}

// The rotation part of a linear map that is a rotation times a (possibly non-uniform) scale: its
// columns normalised. Caller ensures UsableLinear().
inline Eigen::Quaterniond RotationOf(const Eigen::Matrix3d& m) {
  return Eigen::Quaterniond(Eigen::Matrix3d(m.colwise().normalized())).normalized();
}

// w >= 0 representative of a unit quaternion.
inline Eigen::Quaterniond PositiveW(const Eigen::Quaterniond& q) {
  return q.w() < 0 ? Eigen::Quaterniond(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

// The shortest rotation taking direction a to direction b (both non-zero). When they are opposite, a
// half turn about an axis perpendicular to a.
inline Eigen::Quaterniond MinimalRotation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d x = a.normalized(), y = b.normalized();
  const double c = x.dot(y);
  if (c < -1 + 1e-12) {
    Eigen::Index least = 0;
    x.cwiseAbs().minCoeff(&least);
    const Eigen::Vector3d axis = x.cross(Eigen::Vector3d::Unit(least)).normalized();
    return Eigen::Quaterniond(0, axis.x(), axis.y(), axis.z());
  }
  // q = (1 + c, x × y) normalised: half the angle, exactly, without trigonometry.
  const Eigen::Vector3d v = x.cross(y);
  return Eigen::Quaterniond(1 + c, v.x(), v.y(), v.z()).normalized();
}

// Rotation by `angle` radians about unit `axis`.
inline Eigen::Quaterniond AxisAngleRotation(const Eigen::Vector3d& axis, double angle) {
  const double s = std::sin(0.5 * angle);
  return Eigen::Quaterniond(std::cos(0.5 * angle), axis.x() * s, axis.y() * s, axis.z() * s);
}

// Signed angle about unit `axis` from the components of a and b perpendicular to it; 0 when either
// component vanishes.
inline double SignedAngleAbout(const Eigen::Vector3d& axis, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d pa = a - axis * axis.dot(a), pb = b - axis * axis.dot(b);
  const double s = axis.dot(pa.cross(pb)), c = pa.dot(pb);
  if (s == 0 && c == 0) return 0;
  return std::atan2(s, c);
}

// Joint j's model transform for `pose`, walking its ancestors (no allocation).
inline Affine3<double> ModelTransformOf(const Skeleton& skeleton, const Pose& pose, int j) {
  Affine3<double> m = pose.local[j].ToAffine();
  for (int p = skeleton.parent(j); p != kNoParent; p = skeleton.parent(p)) m = pose.local[p].ToAffine() * m;
  return m;
}

inline bool IsAncestor(const Skeleton& skeleton, int ancestor, int j) {
  return ancestor < j && j < skeleton.subtree_end(ancestor);
}

}  // namespace rigsolve::ik_internal
