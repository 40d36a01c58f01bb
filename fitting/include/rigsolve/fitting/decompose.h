// Skinning decomposition: bones, weights and per-frame bone transforms from a mesh sequence alone (the
// SSDR family, Le & Deng 2012), and optionally a real skeleton inferred from those bones.
//
//   DecomposeProblem problem;
//   problem.rest = &rest;                        // V x 3, rest (bind-time) model space
//   problem.frames = frames;                     // F meshes, each V x 3, posed model space
//   problem.triangles = indices;                 // 3T corners: neighbourhoods and smoothness; may be empty
//   DecomposeOptions options;
//   options.num_bones = 8;
//   options.hierarchy = true;                    // infer a joint tree and re-fit with it as a constraint
//   options.progress = [](const DecomposeProgress& p) { printf("%d %g\n", p.iteration, p.rmse); return true; };
//   DecomposeResult result;
//   RIGSOLVE_RETURN_IF_ERROR(Decompose(problem, options, &result));
//   // result.weights: V x k over bones; result.transforms: F x B rigid skinning matrices;
//   // result.skeleton (one joint per bone: a tree with hierarchy, else roots) and result.poses (F poses).
//
// Algorithm.
// 1. Initialisation by clustering vertex trajectories into rigid parts. Every vertex's neighbourhood
//    (its mesh 1-ring, or its nearest rest neighbours without triangles) gets a rigid fit per frame and
//    a rigidity residual. Starting from one cluster holding every vertex, the cluster with the largest
//    summed error is split: its new bone is seeded with the neighbourhood transforms of one of its
//    vertices — drawn (with `seed`) among its most rigid half with probability proportional to the
//    squared error, as k-means++ draws — then k-means-like iterations assign every vertex to the bone
//    whose rigid transforms best explain its trajectory and refit each bone by weighted Kabsch per
//    frame. Clusters smaller than `min_cluster_size` or whose points are collinear are pruned (their
//    vertices reassigned). Splitting overshoots to init_oversegment x num_bones clusters, then the pair
//    of clusters (sharing a mesh edge or rest neighbours) whose union's rigid fit raises the error
//    least is merged, until `num_bones`: undoing a split that cut one rigid part in two costs nothing,
//    so the bones that remain follow the parts. Deterministic for a seed.
// 2. Alternation: FitWeights (weight_fit.h, from the current transforms, k influences, smoothness) then
//    FitTransforms (transform_fit.h, warm-started), RMSE after each iteration through `progress`
//    (false stops). Stops after max_iterations, or once the RMSE has improved by less than
//    `tolerance` (relative) for `patience` iterations in a row. Three things keep it fast and out of
//    local minima:
//    - the weight fit prices, at each vertex, only the bones weighted at the vertex, its mesh
//      neighbours and its 8 nearest rest neighbours (every bone on every fifth iteration and after a
//      re-seed or swap), so its cost does not grow with the bone count;
//    - Anderson acceleration (acceleration_depth iterations of history) extrapolates the transforms
//      from the last iterations, which the alternation alone approaches only linearly; an
//      extrapolation whose weight fit ends above the last plain iterate's error is dropped;
//    - a bone explaining less than 5 % of an even share of the vertices (in summed weight, or as the
//      largest weight) is re-seeded at the worst vertex's neighbourhood; and when progress is slow
//      (under 5 % over 3 iterations) while the error concentrates in one bone's region (its RMS above
//      twice the overall), the bone another bone replaces most cheaply (Σ_v w² Σ_f |(T_b − T_c) p_v|²)
//      hands its weight over and is re-seeded at the worst vertex: a trial of 5 iterations, kept when
//      the RMSE falls by 2 %, else undone (at most max_bone_swaps trials). This undoes the typical SSDR
//      local minimum, one rigid part covered by two bones while two parts share one.
// 3. Hierarchy (option): for every pair of bones (a, b) that share vertices, the joint point c minimising
//    the drift Σ_f |T_a^f c − T_b^f c|² (linear least squares, 3 unknowns, with a small pull towards the
//    shared vertices' centroid for the directions the motion leaves free, e.g. a hinge's axis); the tree
//    is the minimum spanning tree over those pairs weighted by their RMS drift (pairs without shared
//    vertices join only when the graph would otherwise be disconnected), rooted at `root_bone` or the
//    bone with the most weight. Joints sit at their joint points (the root at its vertices' weighted
//    centroid), rest rotations are the identity, inverse binds translate by −position. The poses are
//    then fitted with the tree as a constraint: PoseFitter (pose_fit.h) with ball joints everywhere and
//    a translating root, warm-started from the free transforms' relative rotations; then
//    `hierarchy_iterations` alternations of FitWeights (on the fitted poses' skinning matrices) and the
//    pose fit. Children stay attached by construction; the report gives the drift the free bones had
//    and the RMSE the constraint costs.
//
// Spaces and units: rest and frames in model space, metres; drift and RMSE in the same units (and
// relative to the rest bounding-box diagonal). Threads: `num_threads` is passed to the fits; every stage
// gives bitwise the same answer for every thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/fitting/fit_backend.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

struct DecomposeProblem {
  const Points3d* rest = nullptr;        // V x 3, rest model space
  std::span<const Points3d> frames;      // F entries, each V x 3, posed model space
  std::span<const uint32_t> triangles;   // 3T vertex indices, or empty (neighbours from rest distances)
};

struct DecomposeProgress {
  std::string stage;     // "init", "alternate", "hierarchy"
  int iteration = 0;     // within the stage
  double rmse = 0;       // model-space units, after this iteration
  double rmse_relative = 0;  // divided by the rest bounding-box diagonal
};
using DecomposeProgressCallback = std::function<bool(const DecomposeProgress&)>;

struct DecomposeOptions {
  int num_bones = 0;                           // B, 1 .. V
  SkinningMethod method = SkinningMethod::kLbs;  // kLbs or kDqs
  int max_influences = 4;                      // k, 1 .. 8
  double smoothness = 0;                       // FitWeights' λ (needs triangles)
  int max_iterations = 30;                     // alternations, >= 1
  double tolerance = 1e-4;                     // relative RMSE improvement that counts as progress, >= 0
  int patience = 3;                            // iterations without progress before stopping, >= 1
  int acceleration_depth = 5;                  // Anderson acceleration's history (0: off), 0 .. 20
  int max_bone_swaps = 4;                      // bone swap trials out of local minima (0: off), >= 0
  int init_iterations = 10;                    // k-means iterations per split, >= 1
  double init_oversegment = 2;                 // clusters split before merging down to B, x B, in [1, 8]
  int min_cluster_size = 0;                    // 0: max(4, V / (20 B)); else >= 1
  int neighbours = 8;                          // nearest rest neighbours per vertex without triangles, >= 1
  uint64_t seed = 0;
  bool hierarchy = false;
  int root_bone = -1;                          // the hierarchy's root (a bone index), -1: most weight
  int hierarchy_iterations = 2;                // weight/pose alternations after the first pose fit, >= 0
  int pose_max_iterations = 50;                // PoseFitter iterations per frame, >= 1
  int num_threads = 1;                         // >= 1
  // The solver of every step: the weight fits (WeightFitOptions::backend), the transform refinements
  // (TransformFitOptions::backend) and the hierarchy's pose fits (PoseFitOptions::backend). kBuiltin is
  // the default and the faster (docs/benchmarks.md "Backends side by side").
  FitBackend backend = FitBackend::kBuiltin;
  DecomposeProgressCallback progress;          // false stops (the result so far is kept, not an error)
};

struct DecomposeIteration {
  std::string stage;         // "init", "alternate", "hierarchy"
  int iteration = 0;
  double rmse = 0;           // after the iteration, model-space units
  double seconds = 0;        // time of this iteration
};

struct DecomposeReport {
  std::vector<DecomposeIteration> iterations;
  double bbox_diagonal = 0;          // of the rest mesh
  double rmse_init = 0;              // after clustering (rigid parts, one bone per vertex)
  double rmse_free = 0;              // after the alternation (free bones)
  double rmse_hierarchy = 0;         // after the constrained fit (hierarchy only)
  double rmse = 0;                   // final: rmse_hierarchy with hierarchy, else rmse_free
  double max_error = 0;              // final, largest |skinned − observed|
  std::vector<double> vertex_rmse;   // V, final, over the frames
  int num_bones_used = 0;            // bones with some weight at the end
  int num_reseeded = 0;              // bones re-seeded during the alternation
  int num_rejected_extrapolations = 0;  // Anderson steps dropped because they raised the error
  int num_bone_swaps = 0;            // bone swaps kept (each lowered the error by 2 % or more)
  bool stopped = false;              // the progress callback asked to stop
  // Hierarchy: per joint (skeleton order), the RMS over frames of |T_parent c − T_child c| with the free
  // transforms before constraining (0 for the root), and its maximum. Constrained, it is 0 by construction.
  std::vector<double> joint_drift;
  double max_joint_drift = 0;
  double time_init = 0, time_alternate = 0, time_hierarchy = 0, time_total = 0;  // seconds
};

struct DecomposeResult {
  SkinWeights weights;  // V x k; joint indices are bone indices (= skeleton joints with hierarchy)
  // F x B rigid skinning matrices (rest model space -> posed model space); with hierarchy, those of the
  // fitted poses (so children are attached).
  std::vector<std::vector<Affine3<double>>> transforms;
  // Bone b's rest frame in model space: with hierarchy its joint position, else its vertices' weighted
  // centroid (identity rotation). Model transform at frame f = transforms[f][b] * bone_rest[b].
  std::vector<Affine3<double>> bone_rest;
  // Parents (bone indices, kNoParent for a root; parents before children), the skeleton (joint j is
  // bone j, named "bone_j") and one pose per frame. With hierarchy, the inferred tree; without, a
  // forest of root joints (every parent kNoParent) whose poses are the bones' free transforms.
  std::vector<int> parents;
  Skeleton skeleton;
  std::vector<Pose> poses;
  DecomposeReport report;
};

// Fails with kInvalidArgument, naming the item, when: rest is null or empty; there are no frames; a
// frame has other than V rows; a rest or frame position is NaN or Inf; triangles is not a multiple of 3
// long or holds an index >= V; num_bones < 1 or > V or > 65535; method is not kLbs or kDqs;
// max_influences not in [1, 8]; smoothness negative or not finite; max_iterations, patience,
// init_iterations, neighbours or num_threads < 1; min_cluster_size < 0; tolerance negative or not
// finite; root_bone < -1 or >= num_bones; hierarchy_iterations < 0; pose_max_iterations < 1;
// acceleration_depth not in [0, 20]; init_oversegment not in [1, 8] (or NaN); max_bone_swaps < 0.
Status ValidateDecompose(const DecomposeProblem& problem, const DecomposeOptions& options);

// Validates, then decomposes into *result. A stop from the progress callback ends early with Ok and
// report.stopped set (the result is complete and consistent at the stage reached).
Status Decompose(const DecomposeProblem& problem, const DecomposeOptions& options, DecomposeResult* result);

namespace internal {
// The point c minimising Σ_f |a_f c − b_f c|² + reg |c − anchor|² over rigid a_f, b_f; and the RMS of
// |a_f c − b_f c| over the frames.
Eigen::Vector3d JointPoint(std::span<const Affine3<double>> a, std::span<const Affine3<double>> b,
                           const Eigen::Vector3d& anchor, double reg, double* rms_drift);
}  // namespace internal

}  // namespace rigsolve
