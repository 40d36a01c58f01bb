// Transform fitting: free rigid bone transforms per frame, with the skinning weights fixed (the
// transform half of SSDR, Le & Deng 2012, "Smooth skinning decomposition with rigid bones").
//
//   TransformFitProblem problem;
//   problem.rest = &rest;                 // V x 3, bind-time model space
//   problem.weights = &weights;           // V x k, fixed
//   problem.frames = observed;            // F meshes, each V x 3, posed model space
//   problem.initial = guess;              // optional: F x J skinning matrices to start from
//   TransformFitOptions options;          // LBS, 10 sweeps, refinement on
//   std::vector<std::vector<Affine3<double>>> transforms;   // out: F x J rigid skinning matrices
//   TransformFitReport report;
//   RIGSOLVE_RETURN_IF_ERROR(FitTransforms(problem, options, &transforms, &report));
//
// The problem, per frame f (frames are independent): rigid M_j = [R_j | t_j] (R_j a rotation, det +1),
// as skinning matrices (bind-time model space to posed model space), minimising
//   Σ_v c_v |skin(M; w_v) p_v − o_v|²,  skin = LBS Σ_j w_vj M_j, or DQS (dqs.h).
// Algorithm:
// 1. Start: `initial` when given; else each bone's weighted Kabsch fit of its vertices as if they were
//    rigidly attached (weights w_vj c_v).
// 2. SSDR sweeps (LBS model): bone by bone, the others fixed, the exact minimiser of that bone alone —
//    the contributions of the other bones subtracted, a weighted Procrustes problem solved in closed
//    form (Kabsch by SVD with the reflection guard R = U diag(1, 1, det(U Vᵀ)) Vᵀ, so mirrored data give
//    the best rotation, never a reflection). Each update lowers the error. Sweeps stop after max_sweeps
//    or when the error falls by less than sweep_tolerance (relative).
// 3. Refinement (refine, default on): Levenberg–Marquardt over all bones of the frame together (6 per
//    bone: a rotation increment R ← exp(ω) R and a translation increment), which converges
//    quadratically where the sweeps crawl (vertices shared by bones couple the updates). The normal
//    equations are dense, 6J x 6J: refinement is skipped above kMaxRefineJoints joints.
// Cost. The LBS error of a frame is a quadratic form in the bones' 3 x 4 matrices A = [A_0 .. A_J-1]:
// E(A) = tr(A G Aᵀ) − 2 tr(A Cᵀ) + S, with the Gram matrix G = Σ_v c_v x_v x_vᵀ (x_v's block j =
// w_vj [p_v; 1]) shared by every frame and C, S one pass over the frame's vertices. The sweeps and the
// LM steps (gradient and Gauss–Newton Hessian in closed form from G, A and C) therefore cost O(J²) per
// frame, not O(V): a frame costs three passes over its vertices (C, and the error before and after)
// whatever the number of sweeps and iterations. (Coordinates are centred on the rest and frame centroids, so the
// quadratic form keeps its precision.)
// DQS: the sweeps use the LBS model (the closed form needs linearity) and give the initial guess; the
// refinement then minimises the DQS error itself, with a central-difference Jacobian per bone (only the
// vertices a bone influences are re-evaluated). With refine off, DQS returns the LBS answer.
// Bones that influence no vertex keep their initial transform (identity without `initial`).
// Locked joints keep their initial matrices exactly (requires `initial`).
// Parallel over frames; the results do not depend on the thread count.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/fitting/fit_backend.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"
#include "rigsolve/skin/skinning_job.h"

namespace rigsolve {

inline constexpr int kMaxRefineJoints = 96;

struct TransformFitProblem {
  const Points3d* rest = nullptr;                          // V x 3, bind-time model space
  const SkinWeights* weights = nullptr;                    // V x k, fixed; joint indices < J
  std::span<const Points3d> frames;                        // F entries, each V x 3, posed model space
  std::span<const double> confidence;                      // V values >= 0, or empty (all 1)
  // F entries of J skinning matrices to start from (their rigid parts are used), or empty.
  std::span<const std::vector<Affine3<double>>> initial;
  int num_joints = 0;                                      // J; 0: from `initial`, else 1 + the largest joint used
  std::span<const uint8_t> locked_joints;                  // J, non-zero: keep `initial`; or empty
};

struct TransformFitOptions {
  SkinningMethod method = SkinningMethod::kLbs;  // kLbs or kDqs
  int max_sweeps = 10;             // SSDR sweeps per frame (>= 0)
  double sweep_tolerance = 1e-9;   // stop sweeping when the error falls by less than this fraction
  bool refine = true;              // LM over all bones after the sweeps (J <= kMaxRefineJoints)
  int max_refine_iterations = 20;  // >= 1
  int num_threads = 1;             // >= 1, over frames
  // The refinement's solver: kBuiltin (the default; LBS in Gram form, DQS by central differences) or
  // kCeres (per frame a ceres::Problem: a quaternion block on ceres::EigenQuaternionManifold and a
  // translation block per bone, one autodiff residual block per vertex through the LBS / DQS templates;
  // its iteration budget is max_refine_iterations). The sweeps before it are the same.
  FitBackend backend = FitBackend::kBuiltin;
  ParallelRunner* runner = nullptr;
  std::function<bool(double)> progress;  // fraction of frames done; false cancels (kFailedPrecondition)
};

struct TransformFitReport {
  Status status;
  double rmse_before = 0, rmse_after = 0;  // over all frames and vertices, model-space units;
                                           // before: the start (initial or the rigid Kabsch start)
  double max_error = 0;                    // largest |skinned − observed|, after
  std::vector<double> frame_rmse;          // F, after
  double time_seconds = 0;
  int sweeps = 0;                          // SSDR sweeps, summed over frames
  int refine_iterations = 0;               // LM iterations, summed over frames
  int num_unsupported_joints = 0;          // joints influencing no vertex (kept at their start)
  // On Ceres: frames per termination type, e.g. "CONVERGENCE: 12, NO_CONVERGENCE: 1"; else empty.
  std::string ceres_terminations;
};

// Fails with kInvalidArgument, naming the item, when: rest is null or empty; weights is null, has other
// than V rows, or fails Validate(J); there are no frames, or a frame has other than V rows; a position,
// initial matrix or confidence is NaN/Inf (or a confidence negative, or confidence not V long); initial
// is neither empty nor F entries of J matrices; num_joints < 0, or smaller than a joint used;
// locked_joints is neither empty nor J long, or set without initial; method is not kLbs or kDqs;
// max_sweeps < 0, max_refine_iterations < 1, num_threads < 1, sweep_tolerance negative or not finite.
Status ValidateTransformFit(const TransformFitProblem& problem, const TransformFitOptions& options);

// Validates, then fits: `transforms` gets F x J rigid skinning matrices. `report` may be null.
Status FitTransforms(const TransformFitProblem& problem, const TransformFitOptions& options,
                     std::vector<std::vector<Affine3<double>>>* transforms, TransformFitReport* report = nullptr);

namespace internal {
// The rotation R (det +1) and translation t minimising Σ_i c_i |R p_i + t − q_i|² (weights c_i >= 0),
// by SVD with the reflection guard. Returns false (identity rotation, weighted centroid offset) when the
// weights sum to zero.
bool WeightedKabsch(std::span<const Eigen::Vector3d> p, std::span<const Eigen::Vector3d> q, std::span<const double> c,
                    Eigen::Matrix3d* r, Eigen::Vector3d* t);
}  // namespace internal

}  // namespace rigsolve
