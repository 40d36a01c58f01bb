// What the pose-fitting tests share: random known poses and the joint-rotation error of a fit.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>

#include "common/test_rigs.h"
#include "rigsolve/fitting/pose_fit.h"

namespace rigsolve::testing {

// A random pose: every joint turned by up to `angle` radians, the root moved.
inline Pose RandomPose(const Skeleton& s, std::mt19937& rng, double angle) {
  Pose p = RestPose(s);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int j = 0; j < s.num_joints(); ++j) {
    const Eigen::Vector3d aa = RandomVector(rng).normalized() * (angle * std::abs(u(rng)));
    p.local[j].rotation = s.rest_local(j).rotation * AngleAxisToQuaternion(aa);
  }
  p.local[0].translation += 0.3 * RandomVector(rng);
  return p;
}

inline double RotationAngle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  const double d = std::min(1.0, std::abs(a.normalized().dot(b.normalized())));
  return 2 * std::acos(d);
}

// The largest rotation angle between the truth and the fit over the joints the fitter does not lock.
inline double MaxJointError(const PoseFitter& fitter, const Pose& truth, const Pose& fit) {
  double m = 0;
  for (int j = 0; j < truth.num_joints(); ++j) {
    if (fitter.rig().joint(j).type == JointType::kLocked) continue;
    m = std::max(m, RotationAngle(truth.local[j].rotation, fit.local[j].rotation));
  }
  return m;
}

}  // namespace rigsolve::testing
