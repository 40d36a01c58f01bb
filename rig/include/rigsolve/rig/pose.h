// Pose: one local transform per joint, in the skeleton's joint order.
//
//   Pose pose = RestPose(skeleton);
//   pose.local[knee].rotation = AngleAxisToQuaternion(Vector3d(0.8, 0, 0));
//
// local[j] is joint j's transform in its parent's space (model space for a root).
#pragma once

#include <vector>

#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/transform.h"

namespace rigsolve {

template <typename T>
struct PoseT {
  std::vector<Transform<T>> local;
  int num_joints() const { return static_cast<int>(local.size()); }
};
using Pose = PoseT<double>;

// The skeleton's rest pose (its rest local transforms).
inline Pose RestPose(const Skeleton& skeleton) {
  Pose p;
  p.local.assign(skeleton.rest_locals().begin(), skeleton.rest_locals().end());
  return p;
}

}  // namespace rigsolve
