// Fixtures shared by the tests, all generated in code with fixed seeds: random rotations and
// transforms, a chain skeleton bound at its rest pose, and a capped tube mesh around it (weights for it:
// test_weights.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/quaternion.h"
#include "rigsolve/rig/skeleton.h"

namespace rigsolve::testing {

inline constexpr double kPi = 3.14159265358979323846;

// "j7". (Built by appending: g++ 12 gives a false -Wrestrict warning on `"literal" + std::to_string(i)`.)
inline std::string JointName(int i) {
  std::string name = "j";
  name += std::to_string(i);
  return name;
}

inline Eigen::Vector3d RandomVector(std::mt19937& rng, double lo = -1, double hi = 1) {
  std::uniform_real_distribution<double> u(lo, hi);
  return Eigen::Vector3d(u(rng), u(rng), u(rng));
}

// Uniform on SO(3): a normalised 4D Gaussian.
inline Eigen::Quaterniond RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
}

inline Transform<double> RandomLocal(std::mt19937& rng, bool non_uniform_scale) {
  Transform<double> t;
  t.translation = RandomVector(rng, -1, 1);
  t.rotation = RandomRotation(rng);
  t.scale = non_uniform_scale ? RandomVector(rng, 0.6, 1.6) : Eigen::Vector3d::Ones();
  return t;
}

inline Transform<double> RandomRigid(std::mt19937& rng) { return RandomLocal(rng, false); }

// The skinning matrices (model * inverse bind) of `pose`.
inline std::vector<Affine3<double>> SkinningFor(const Skeleton& s, const Pose& pose) {
  std::vector<Affine3<double>> model(s.num_joints()), skinning(s.num_joints());
  LocalToModel<double>(s, pose.local, model);
  SkinningMatrices<double>(s, model, skinning);
  return skinning;
}

// `raw` with inverse binds set to its inverse rest model transforms, built (dies on a bad fixture).
inline Skeleton BindAtRest(RawSkeleton raw) {
  const Skeleton unbound = *Skeleton::Build(raw);
  std::vector<Affine3<double>> model(unbound.num_joints());
  LocalToModel<double>(unbound, unbound.rest_locals(), model);
  for (int j = 0; j < unbound.num_joints(); ++j) raw.joints[unbound.source_index(j)].inverse_bind = model[j].inverse();
  return *Skeleton::Build(raw);
}

// `bones + 1` joints up +y, `bone_length` apart, bound at rest.
inline Skeleton Chain(int bones, double bone_length) {
  RawSkeleton raw;
  for (int i = 0; i <= bones; ++i) {
    RawJoint j;
    j.name = JointName(i);
    j.parent = i - 1;
    j.rest_local.translation = i == 0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0, bone_length, 0);
    raw.joints.push_back(j);
  }
  return BindAtRest(raw);
}

// A tube of radius r along +y from 0 to `length`: `rings` rings of `segments` vertices, triangles
// wound outward; with caps, one centre vertex per end closes it.
struct Tube {
  Points3d positions;
  Points3d normals;
  std::vector<uint32_t> triangles;  // F x 3
};
inline Tube MakeTube(double length, double radius, int rings, int segments, bool caps) {
  Tube t;
  const int n = rings * segments + (caps ? 2 : 0);
  t.positions.resize(n, 3);
  t.normals.resize(n, 3);
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const double a = 2 * kPi * s / segments;
      t.positions.row(r * segments + s) << radius * std::cos(a), length * r / (rings - 1), radius * std::sin(a);
      t.normals.row(r * segments + s) << std::cos(a), 0, std::sin(a);
    }
  }
  auto at = [&](int r, int s) { return static_cast<uint32_t>(r * segments + (s % segments)); };
  for (int r = 0; r + 1 < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      // Angle grows from +x towards +z; (r, s), (r+1, s), (r, s+1) faces outward.
      t.triangles.insert(t.triangles.end(), {at(r, s), at(r + 1, s), at(r, s + 1)});
      t.triangles.insert(t.triangles.end(), {at(r, s + 1), at(r + 1, s), at(r + 1, s + 1)});
    }
  }
  if (caps) {
    const uint32_t bottom = rings * segments, top = bottom + 1;
    t.positions.row(bottom) << 0, 0, 0;
    t.normals.row(bottom) << 0, -1, 0;
    t.positions.row(top) << 0, length, 0;
    t.normals.row(top) << 0, 1, 0;
    for (int s = 0; s < segments; ++s) {
      t.triangles.insert(t.triangles.end(), {bottom, at(0, s), at(0, s + 1)});
      t.triangles.insert(t.triangles.end(), {top, at(rings - 1, s + 1), at(rings - 1, s)});
    }
  }
  return t;
}

}  // namespace rigsolve::testing
