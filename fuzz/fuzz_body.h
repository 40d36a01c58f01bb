// The 9-joint body the IK rig JSON fuzzer parses descriptions against (and tests/reliability uses for
// its IkRigFromJson table): hips -> spine -> head, spine -> shoulder_l -> elbow_l -> wrist_l,
// hips -> hip_l -> knee_l -> ankle_l, +Y up, metres.
#pragma once

#include <utility>

#include "rigsolve/rig/skeleton.h"

namespace rigsolve::fuzz {

inline Skeleton MakeFuzzBody() {
  struct J { const char* name; int parent; double x, y, z; };
  const J joints[] = {{"hips", -1, 0, 1, 0},          {"spine", 0, 0, 0.2, 0},    {"head", 1, 0, 0.4, 0},
                      {"shoulder_l", 1, 0.2, 0.3, 0}, {"elbow_l", 3, 0.3, 0, 0},  {"wrist_l", 4, 0.25, 0, 0},
                      {"hip_l", 0, 0.1, -0.1, 0},     {"knee_l", 6, 0, -0.45, 0}, {"ankle_l", 7, 0, -0.45, 0}};
  RawSkeleton raw;
  for (const J& j : joints) {
    RawJoint r;
    r.name = j.name;
    r.parent = j.parent;
    r.rest_local.translation = Eigen::Vector3d(j.x, j.y, j.z);
    raw.joints.push_back(r);
  }
  return std::move(Skeleton::Build(raw)).value();
}

}  // namespace rigsolve::fuzz
