// Synthetic fitting problems with known answers, generated in code with fixed seeds: a random branching
// skeleton bound at rest, vertices scattered around its joints with sparse random weights (each vertex's
// joint and some of its tree neighbours), random poses (bends up to a given angle, root motion), and the
// frames those weights and poses give under LBS or DQS.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "common/deform_frames.h"
#include "common/test_rigs.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::testing {

struct FitScene {
  Skeleton skeleton;
  Points3d rest;                                        // V x 3, bind-time model space
  SkinWeights weights;                                  // ground truth, V x 4
  std::vector<std::vector<Affine3<double>>> skinning;   // F x J
  std::vector<Points3d> frames;                         // F x (V x 3)
  double diagonal = 1;                                  // rest bounding-box diagonal
};

// A random tree of `joints` joints (parents earlier), bones of length 0.6 .. 1.2, bound at rest.
inline Skeleton RandomTree(int joints, std::mt19937& rng) {
  RawSkeleton raw;
  std::uniform_real_distribution<double> len(0.6, 1.2);
  for (int i = 0; i < joints; ++i) {
    RawJoint j;
    j.name = JointName(i);
    j.parent = i == 0 ? kNoParent : std::uniform_int_distribution<int>(std::max(0, i - 3), i - 1)(rng);
    if (i > 0) {
      Eigen::Vector3d dir = RandomVector(rng) + Eigen::Vector3d(0, 1.5, 0);
      j.rest_local.translation = dir.normalized() * len(rng);
    }
    raw.joints.push_back(j);
  }
  return BindAtRest(raw);
}

// Skinning matrices of a pose bending every joint by up to `max_angle` about a random axis, with root
// translation up to `root_motion`.
inline std::vector<Affine3<double>> RandomPoseSkinning(const Skeleton& s, double max_angle, double root_motion,
                                                       std::mt19937& rng) {
  Pose pose = RestPose(s);
  std::uniform_real_distribution<double> angle(-max_angle, max_angle);
  for (int j = 0; j < s.num_joints(); ++j) {
    const Eigen::Vector3d axis = RandomVector(rng).normalized();
    pose.local[j].rotation = pose.local[j].rotation * Eigen::Quaterniond(Eigen::AngleAxisd(angle(rng), axis));
  }
  pose.local[0].translation += RandomVector(rng, -root_motion, root_motion);
  return SkinningFor(s, pose);
}

// Frames of `scene.rest` under `scene.weights` with `method`.
inline void DeformScene(FitScene* scene, SkinningMethod method) {
  scene->frames = DeformFrames(scene->rest, scene->weights, scene->skinning, method);
}

// `vertices` around the joints of a `joints`-joint random tree, each with 1 .. max_influences weights
// (about 0.1 or more each, rows summing to exactly one) on its joint and that joint's parent and children; `frames` random poses.
// The same on a given skeleton (bound at rest), with the generator's state as it is.
inline FitScene MakeSceneOn(Skeleton skeleton, int vertices, int frames, SkinningMethod method, std::mt19937& rng,
                            int max_influences = 4, double max_angle = 0.8) {
  FitScene scene;
  scene.skeleton = std::move(skeleton);
  const Skeleton& s = scene.skeleton;
  std::vector<Affine3<double>> model(s.num_joints());
  LocalToModel<double>(s, s.rest_locals(), model);
  std::vector<std::vector<int>> near(s.num_joints());
  for (int j = 0; j < s.num_joints(); ++j) {
    near[j].push_back(j);
    if (s.parent(j) != kNoParent) {
      near[j].push_back(s.parent(j));
      near[s.parent(j)].push_back(j);
    }
  }
  scene.rest.resize(vertices, 3);
  scene.weights = SkinWeights::Zeros(vertices, 4);
  std::uniform_int_distribution<int> pick_joint(0, s.num_joints() - 1);
  std::uniform_real_distribution<double> u(0.1, 1.0);
  for (int v = 0; v < vertices; ++v) {
    const int j = pick_joint(rng);
    scene.rest.row(v) = (model[j].translation() + RandomVector(rng, -0.4, 0.4)).transpose();
    std::vector<int> cand = near[j];
    std::shuffle(cand.begin() + 1, cand.end(), rng);
    const int n = std::uniform_int_distribution<int>(1, std::min<int>(max_influences, static_cast<int>(cand.size())))(rng);
    double sum = 0;
    std::vector<double> w(n);
    for (int i = 0; i < n; ++i) sum += (w[i] = u(rng));
    // Multiples of 2^-20, the last one 1 minus the others: exact in float, so each row sums to exactly one.
    double rest_weight = 1;
    for (int i = 0; i < n; ++i) {
      const double q = i + 1 < n ? std::round(w[i] / sum * 1048576.0) / 1048576.0 : rest_weight;
      rest_weight -= q;
      scene.weights.joint(v, i) = static_cast<uint16_t>(cand[i]);
      scene.weights.weight(v, i) = static_cast<float>(q);
    }
  }
  scene.diagonal = (scene.rest.colwise().maxCoeff() - scene.rest.colwise().minCoeff()).norm();
  for (int f = 0; f < frames; ++f) scene.skinning.push_back(RandomPoseSkinning(s, max_angle, 0.5, rng));
  DeformScene(&scene, method);
  return scene;
}

inline FitScene MakeFitScene(int joints, int vertices, int frames, SkinningMethod method, unsigned seed,
                             int max_influences = 4, double max_angle = 0.8) {
  std::mt19937 rng(seed);
  Skeleton skeleton = RandomTree(joints, rng);
  return MakeSceneOn(std::move(skeleton), vertices, frames, method, rng, max_influences, max_angle);
}

// Dense V x J copy of a weight set (for comparisons independent of slot order); with `normalize`, rows
// scaled to sum to one in double precision (float weights sum to one only to rounding).
inline Eigen::MatrixXd DenseWeights(const SkinWeights& w, int joints, bool normalize = false) {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(w.num_vertices(), joints);
  for (int v = 0; v < w.num_vertices(); ++v) {
    for (int i = 0; i < w.influences; ++i) d(v, w.joint(v, i)) += w.weight(v, i);
    if (normalize && d.row(v).sum() > 0) d.row(v) /= d.row(v).sum();
  }
  return d;
}

}  // namespace rigsolve::testing
