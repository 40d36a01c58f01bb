// A generated branching character for the fitting tests and benchmarks: a random joint tree (each joint
// hung off an earlier one, so limbs branch), bound at rest, with vertices scattered around its bones and
// weighted to the bone, its parent and sometimes a third joint, like a painted character. Fixed seed.
#pragma once

#include <algorithm>
#include <cstdlib>
#include <random>

#include "common/deform_frames.h"
#include "common/test_rigs.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::testing {

struct TreeCharacter {
  Skeleton skeleton;
  Points3d rest;
  SkinWeights weights;
};

// `num_joints` joints (>= 2), `num_vertices` vertices, k = 4 influence slots (at most 3 used).
inline TreeCharacter MakeTreeCharacter(int num_joints, int num_vertices, unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  RawSkeleton raw;
  std::vector<Eigen::Vector3d> origin(num_joints);
  for (int i = 0; i < num_joints; ++i) {
    RawJoint j;
    j.name = JointName(i);
    j.parent = i == 0 ? kNoParent : static_cast<int>(u(rng) * std::min(i, 1 + i / 2)) + (i > 2 ? i / 3 : 0);
    if (j.parent >= i) j.parent = i - 1;
    if (i > 0) {
      Eigen::Vector3d d = RandomVector(rng);
      d.y() = std::abs(d.y()) + 0.3;  // limbs grow outward and up, away from the parent
      j.rest_local.translation = d.normalized() * (0.25 + 0.2 * u(rng));
      j.rest_local.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * u(rng), RandomVector(rng).normalized()));
    }
    raw.joints.push_back(j);
  }
  TreeCharacter c;
  c.skeleton = BindAtRest(raw);
  const Skeleton& s = c.skeleton;
  std::vector<Affine3<double>> model(s.num_joints());
  LocalToModel<double>(s, s.rest_locals(), model);
  c.rest.resize(num_vertices, 3);
  c.weights = SkinWeights::Zeros(num_vertices, 4);
  for (int v = 0; v < num_vertices; ++v) {
    const int bone = 1 + v % (num_joints - 1);  // the bone from parent(bone) to bone
    const int parent = s.parent(bone);
    const Eigen::Vector3d a = model[parent].translation(), b = model[bone].translation();
    const double t = u(rng);
    Eigen::Vector3d radial = RandomVector(rng);
    radial -= radial.dot((b - a).normalized()) * (b - a).normalized();
    c.rest.row(v) = (a + t * (b - a) + 0.06 * radial.normalized()).transpose();
    // Near the parent's end the parent shares the vertex; near the child's end, the child's first child.
    double w_bone = 0.5 + 0.5 * t, w_other = 1 - w_bone;
    c.weights.joint(v, 0) = static_cast<uint16_t>(bone);
    c.weights.joint(v, 1) = static_cast<uint16_t>(parent);
    int slots = 2;
    if (u(rng) < 0.3) {
      const int third = static_cast<int>(u(rng) * num_joints) % num_joints;
      if (third != bone && third != parent) {
        c.weights.joint(v, 2) = static_cast<uint16_t>(third);
        c.weights.weight(v, 2) = 0.15f;
        slots = 3;
      }
    }
    const double rest_share = slots == 3 ? 0.85 : 1.0;
    c.weights.weight(v, 0) = static_cast<float>(w_bone * rest_share);
    c.weights.weight(v, 1) = static_cast<float>(w_other * rest_share);
  }
  c.weights.Normalize();
  return c;
}

// `rest` skinned by `pose` with `method` (the reference loop, double precision); dies on a bad fixture.
inline Points3d SkinPosed(const Skeleton& s, const Points3d& rest, const SkinWeights& w, const Pose& pose,
                          SkinningMethod method) {
  return SkinFrame(rest, w, SkinningFor(s, pose), method);
}

}  // namespace rigsolve::testing
