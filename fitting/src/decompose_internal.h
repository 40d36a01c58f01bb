// Shared between decompose.cc and decompose_hierarchy.cc (not installed).
#pragma once

#include <functional>
#include <span>
#include <vector>

#include "rigsolve/fitting/decompose.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/skin/skinning_job.h"

namespace rigsolve::decompose_internal {

using Transforms = std::vector<std::vector<Affine3<double>>>;  // F x B skinning matrices

struct Context {
  const Points3d* rest = nullptr;
  std::span<const Points3d> frames;
  std::span<const uint32_t> triangles;
  int num_vertices = 0, num_frames = 0;
  SkinningMethod method = SkinningMethod::kLbs;
  ParallelRunner* runner = nullptr;  // null: serial
  const DecomposeOptions* options = nullptr;
  double diagonal = 0;
  std::vector<std::vector<int>> neighbours;  // V lists of rest neighbours (mesh ring or nearest)
  std::vector<std::vector<int>> nearest;     // V lists of the nearest rest neighbours (across components)

  // fn(i) for i in [0, n), on the runner when there is one; fn must write only its own outputs.
  void ParallelFor(int n, const std::function<void(int)>& fn) const;
  void ParallelOverVertices(const std::function<void(int)>& fn) const;
};

// Rigid per-frame fit of vertex v and its neighbours.
std::vector<Affine3<double>> NeighbourhoodTransforms(const Context& ctx, int v);

// RMSE of the skinned rest against the frames; vertex_sq gets Σ_f |error|² per vertex.
double SkinnedErrors(const Context& ctx, const Transforms& transforms, const SkinWeights& weights,
                     std::vector<double>* vertex_sq, double* max_error);

// FitWeights from `transforms`, warm-started from (and with the candidates of) `initial`, with the
// decomposition's method, influences, smoothness and threads.
// `local` restricts every vertex to LocalCandidates (the full pricing otherwise).
Status FitWeightsFor(const Context& ctx, const Transforms& transforms, const SkinWeights& initial, SkinWeights* out,
                     WeightFitReport* report, bool local = false);

// Per vertex (V x kLocalCandidates, kNoCandidate padded): the bones weighted at the vertex, at its mesh
// neighbours and at its nearest rest neighbours, the most weighted first. A bone that explains a vertex
// sits nearby, so this keeps the weight fit's cost per vertex independent of the bone count.
inline constexpr int kLocalCandidates = 12;
std::vector<uint16_t> LocalCandidates(const Context& ctx, const SkinWeights& weights);

// F x B rigid transforms as one vector (per frame and bone: the rotation column-major, then the
// translation / scale) and back (rotations projected onto SO(3) by their polar factor).
Eigen::VectorXd PackTransforms(const Transforms& t, double scale);
Transforms UnpackTransforms(const Eigen::VectorXd& x, int num_frames, int num_bones, double scale);

// B x F (bone-major) to F x B.
Transforms FrameMajor(const std::vector<std::vector<Affine3<double>>>& bone_major, int num_frames);

// result holds weights, transforms and bone_rest of free bones: fill skeleton (one root per bone) and poses.
Status FreeSkeleton(const Context& ctx, DecomposeResult* result);
// The same input: infer the tree, relabel bones in its depth-first order, re-fit with it as a
// constraint; fills parents, skeleton, poses, transforms, weights, bone_rest and the report's drift and
// rmse_hierarchy.
Status FitHierarchy(const Context& ctx, DecomposeResult* result);

}  // namespace rigsolve::decompose_internal
