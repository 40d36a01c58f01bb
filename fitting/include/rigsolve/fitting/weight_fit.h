// Weight fitting: skinning weights from a rest mesh, per-frame skinning matrices and observed frames.
//
//   std::vector<std::vector<Affine3<double>>> skinning(F);     // per frame, J matrices: model * inverse bind
//   for (int f = 0; f < F; ++f) skinning[f] = SkinningFor(skeleton, poses[f]);   // rig/fk.h
//   WeightFitProblem problem;
//   problem.rest = &rest;                          // V x 3, bind-time model space
//   problem.skinning = skinning;                   // F x J
//   problem.frames = observed;                     // F meshes, each V x 3, posed model space
//   problem.triangles = indices;                   // 3T vertex indices (for smoothness), may be empty
//   WeightFitOptions options;                      // LBS, 4 influences, no smoothness, 1 thread
//   options.method = SkinningMethod::kDqs;
//   options.smoothness = 1e-4;
//   options.backend = FitBackend::kCeres;         // optional: Ceres per vertex (default kBuiltin)
//   SkinWeights weights;
//   WeightFitReport report;
//   RIGSOLVE_RETURN_IF_ERROR(FitWeights(problem, options, &weights, &report));
//   // weights: V x max_influences, non-negative, rows sum to one, report.rmse_after in metres.
//
// The problem. For every vertex v with rest position p_v, observed positions o_v^f and confidence c_v,
// find weights w_v over the joints (w_v >= 0, Σ_j w_vj = 1, at most k non-zero) minimising
//   E = Σ_v c_v / (F s²) Σ_f |skin_f(w_v) p_v − o_v^f|²  +  λ Σ_{edges (u,v)} |w_u − w_v|²
// where skin_f is LBS (Σ_j w_j M_j^f) or DQS (dqs.h) with frame f's skinning matrices M^f, s is the rest
// mesh's bounding-box diagonal (so λ does not depend on the units or on F), and the edges are those of
// the triangles (a uniform graph Laplacian). Without smoothness (λ = 0, the default, or no triangles)
// every vertex is an independent problem and c_v does not change its answer.
//
// Algorithms.
// - LBS, per vertex: a convex quadratic over the simplex, solved exactly by a primal active-set method
//   (Lawson–Hanson with the affine constraint Σ w = 1 kept as an equality in every subproblem: each
//   subproblem is an equality-constrained least squares on the free set, solved through its KKT system;
//   infeasible steps are cut back to the boundary and the blocking weights fixed at zero; a zero weight
//   is freed when its Lagrange multiplier is negative). It starts on a candidate set: the
//   `num_candidates` joints whose transforms alone best explain the vertex's trajectory, plus the
//   vertex's initial (or current) joints; then every other allowed joint is priced by its multiplier
//   and the most violating ones added until none is left, so the answer is the optimum over all allowed
//   joints, not only over the candidates. When more than k weights are non-zero, the k largest are kept
//   and the problem re-solved on them, then single swaps between kept and dropped joints are tried
//   while one lowers the error (a local search over supports).
// - DQS, per vertex: non-linear in the weights. Levenberg–Marquardt from the LBS answer, on the LBS
//   support plus the candidates, with the analytic Jacobian of DqsVertexTransform; each step's linear
//   model is minimised over the simplex exactly by the same active-set solver (so iterates stay
//   feasible, and weights can leave or reach zero). With `initial` given, a second LM start from its
//   row (the error is not convex; the lower end wins) — in this pass only, not in smoothing sweeps,
//   which start from the current answer. More than k non-zero: the k largest kept, then LM again on them.
// - Smoothness (λ > 0 with triangles): block Gauss–Seidel, one vertex at a time with its neighbours
//   fixed (the vertex's problem gains λ d_v |w − w̄_v|², w̄_v the mean of its d_v neighbours). Vertices
//   are greedily coloured (in index order) so that no two neighbours share a colour; a sweep updates the
//   colours in order, each colour's vertices in parallel. Sweeps stop when no weight changes by more
//   than sweep_tolerance, or after max_sweeps. Convex for LBS, so the sweeps descend to its optimum
//   (before pruning).
// Results are bitwise independent of the thread count: each vertex's computation is the same wherever
// it runs, and the Gauss–Seidel order is fixed by the colouring.
//
// Locks and exclusions. A locked vertex keeps its row of `initial` (renormalised to sum to one); it is a
// fixed neighbour for smoothness. Excluded joints (joint_mask zero) never receive weight at an unlocked
// vertex. `candidates` restricts each vertex to its own joints (pricing stays within them).
//
// Degenerate vertices (report.num_degenerate): the fit was not unique — the free joints' trajectories
// are linearly dependent on the final support (e.g. two joints that never move relative to each other,
// both with weight: the least-norm split is returned; where one of them alone already fits, the other
// stays at zero and the vertex is not counted), or the vertex has zero confidence and no smoothing (it keeps its
// initial row, or its best single joint) — or the solver hit its iteration cap.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "rigsolve/fitting/fit_backend.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/skin_mesh.h"      // SkinningMethod
#include "rigsolve/skin/skin_weights.h"
#include "rigsolve/skin/skinning_job.h"   // ParallelRunner

namespace rigsolve {

// An unused slot in WeightFitProblem::candidates.
inline constexpr uint16_t kNoCandidate = 0xFFFF;

struct WeightFitProblem {
  const Points3d* rest = nullptr;                          // V x 3, bind-time model space
  std::span<const std::vector<Affine3<double>>> skinning;  // F entries of J matrices (model * inverse bind)
  std::span<const Points3d> frames;                        // F entries, each V x 3, posed model space
  std::span<const double> confidence;                      // V values >= 0, or empty (all 1)
  std::span<const uint32_t> triangles;                     // 3T vertex indices (flattened T x 3), or empty
  // Optional weights, V x k0 (any k0): a starting point and extra candidates for every vertex, the
  // kept rows of locked vertices, and the weights of report.rmse_before.
  const SkinWeights* initial = nullptr;
  std::span<const uint8_t> locked;                         // V, non-zero: keep `initial`'s row; or empty
  std::span<const uint8_t> joint_mask;                     // J, zero: joint excluded; or empty (all allowed)
  // Optional per-vertex joint sets, V x candidates_per_vertex, kNoCandidate in unused slots: vertex v
  // may only receive weight from its listed joints (and its initial ones). Empty: every allowed joint.
  std::span<const uint16_t> candidates;
  int candidates_per_vertex = 0;
};

struct WeightFitOptions {
  SkinningMethod method = SkinningMethod::kLbs;  // kLbs or kDqs
  int max_influences = 4;        // k, 1 .. 8 (kMaxJobInfluences)
  int num_candidates = 0;        // m, joints in the first candidate set; 0: 2k; else >= k
  double smoothness = 0;         // λ >= 0 (see above); needs triangles
  int max_sweeps = 20;           // Gauss–Seidel sweeps when smoothing (>= 1)
  double sweep_tolerance = 1e-6; // stop sweeping when no weight changes by more than this
  int max_dqs_iterations = 30;   // LM iterations per vertex and DQS solve (>= 1)
  // kBuiltin (the algorithms above) or kCeres: per vertex, ceres::Problems over its weight row on the
  // SimplexManifold (weight_costs.h: w = u ∘ u, u on the unit sphere) with the residual
  // MakeWeightVertexCost (LBS or DQS) scaled by sqrt(c_v / (F s²)), solved by Ceres' Levenberg-Marquardt.
  // Support: the built-in solver's first candidate set (the m best single joints plus the current or
  // initial joints, within candidates and joint_mask; in smoothing sweeps also the neighbours' joints);
  // the built-in pricing of joints outside it is not done, so such a joint never gets weight. On the
  // manifold a weight can approach zero only slowly, so the solves run inside an outer active-set loop
  // (weights below 1e-3 re-solved at zero, dropped ones re-admitted by their multipliers;
  // fitting/src/weight_fit_ceres.h), which ends on exact zeros.
  // DQS runs an LBS pass first, as the built-in path does, then DQS from it (no second start from
  // `initial`). More than k non-zero: the k largest kept, renormalised, and solved again (no swap
  // search). Smoothness: the same coloured Gauss-Seidel sweeps, each vertex's problem gaining
  // ρ |w − w̄|² as a ceres::NormalPrior (per-vertex problems keep the fixed order, so the answer does not
  // depend on the thread count; one problem over every vertex would need Ceres' own threads and lose the
  // colouring's parallel loop). Locks, joint_mask, candidates and confidences as above. It checks the
  // built-in solver and shows the residuals in use; it is 17.6 times slower (docs/benchmarks.md
  // "Backends side by side": 10k vertices x 20 frames x 30 joints), hence not the default. Where pruning
  // to k is common the built-in swap search finds lower energies (weight_backends_test: +0.2 % RMSE on
  // noisy LBS data with 8 joints; with no pruning needed, 4 joints and k = 4, the RMSE agrees to 0.02 %).
  FitBackend backend = FitBackend::kBuiltin;
  int max_ceres_iterations = 100;  // per vertex and Ceres solve (>= 1)
  bool report_rmse_before = true;  // false: report.rmse_before is 0 (saves a pass over every vertex and frame)
  int num_threads = 1;           // >= 1; a pool of this size is made per call unless `runner` is set
  ParallelRunner* runner = nullptr;  // optional: run on this pool (num_threads tasks at a time)
  // Called on the calling thread between batches of vertices with the fraction done (0 .. 1); returning
  // false cancels (see WeightFitTermination::kCancelled).
  std::function<bool(double)> progress;
};

enum class WeightFitTermination {
  kConverged,  // every stage finished (sweeps: change below sweep_tolerance)
  kMaxSweeps,  // smoothing stopped at max_sweeps; the weights are the last sweep's
  kCancelled,  // the progress callback returned false after the first pass: the weights are those of
               // the last finished stage (a first-pass cancel fails instead, see FitWeights)
};
const char* WeightFitTerminationName(WeightFitTermination t);  // "converged", "max_sweeps", "cancelled"

struct WeightFitReport {
  Status status;                 // the value FitWeights returned
  WeightFitTermination termination = WeightFitTermination::kConverged;
  // Errors in model-space units (metres): RMSE over every vertex and frame of |skinned − observed|,
  // unweighted by confidence. Before: with `initial` when given, else each vertex bound rigidly to its
  // best single joint. After: with the returned (float) weights.
  double rmse_before = 0, rmse_after = 0;
  // The RMSE (as rmse_after) after the first pass (LBS, then DQS) and after each Gauss–Seidel sweep:
  // 1 + sweeps entries, the last equal to rmse_after (one entry without smoothing; after a cancel inside
  // a sweep, one more: the partly swept weights'). Costs one error evaluation (F skinned points per
  // vertex) per sweep: about 2% of the fit time (CesiumMan, 30 frames, 20 sweeps), skipped when
  // FitWeights is given no report.
  std::vector<double> sweep_rmse;
  double max_error = 0;          // largest |skinned − observed| over vertices and frames, after
  double bbox_diagonal = 0;      // s, of the rest mesh
  std::vector<double> vertex_rmse;  // V, after, over the frames
  double time_seconds = 0;
  int sweeps = 0;                // Gauss–Seidel sweeps run (0 without smoothness)
  long long iterations = 0;      // active-set changes (LBS) and LM steps (DQS), summed over vertices
  int num_degenerate = 0;        // vertices whose fit was not unique or hit an iteration cap (see above)
  int num_pruned = 0;            // vertices whose best weights had more than k non-zero, before pruning
  int num_locked = 0;
  FitBackend backend = FitBackend::kBuiltin;  // the solver that ran
  // On Ceres: how many per-vertex solves ended CONVERGENCE, NO_CONVERGENCE (max_ceres_iterations hit:
  // the vertex counts as degenerate) or otherwise (FAILURE, ...), over every stage; and the
  // Solver::Summary::BriefReport() of the last solve of the vertex with the most Ceres iterations
  // (the lowest index on ties). Zero and empty on the built-in solver.
  int ceres_converged = 0, ceres_no_convergence = 0, ceres_failed = 0;
  std::string ceres_report;
};

// Fails with kInvalidArgument, naming the item, when:
//  - rest is null or has no vertices; there are no frames; skinning and frames differ in count; a
//    frame has other than V rows; the frames' matrix counts differ or are 0 or above 65535;
//  - a rest position, observed position, skinning matrix or confidence is NaN or Inf, a confidence is
//    negative, or confidence is neither empty nor V long;
//  - triangles is not a multiple of 3 long or holds an index >= V;
//  - method is not kLbs or kDqs; max_influences is not in [1, 8]; num_candidates < 0 or in [1, k);
//    smoothness is negative or not finite; max_sweeps, max_dqs_iterations or max_ceres_iterations < 1;
//    num_threads < 1; backend is not kBuiltin or kCeres;
//    sweep_tolerance negative or not finite;
//  - joint_mask is neither empty nor J long, or excludes every joint;
//  - initial is not V rows or fails Validate(J); locked is neither empty nor V long; a vertex is locked
//    without initial weights, or its initial row is all zero or has more than k non-zero weights;
//  - candidates is not V x candidates_per_vertex, or holds an index >= J other than kNoCandidate;
//  - an unlocked vertex has no candidate joint left after the exclusions.
Status ValidateWeightFit(const WeightFitProblem& problem, const WeightFitOptions& options);

// Validates, then fits. On success `weights` is V x k (slots by decreasing weight, unused slots joint 0
// weight 0). Fails with ValidateWeightFit's status (weights untouched), or with kFailedPrecondition
// ("cancelled ...") when the progress callback cancels before every vertex has its first fit.
// `report` may be null; it is filled in either case.
Status FitWeights(const WeightFitProblem& problem, const WeightFitOptions& options, SkinWeights* weights,
                  WeightFitReport* report = nullptr);

// ---- Internal: the building blocks, for tests -------------------------------------------------------------
namespace internal {

struct SimplexQpInfo {
  int iterations = 0;       // active-set changes
  bool degenerate = false;  // the final free set's KKT system was rank-deficient (least-norm solution)
  bool capped = false;      // stopped at the iteration cap
};

// min ½ wᵀ H w − gᵀ w  subject to  w >= 0, Σ w = 1;  H (n x n) symmetric positive semi-definite.
// `w` holds the start on entry (feasible: non-negative, summing to one; otherwise the best vertex of the
// simplex is used) and the minimiser on exit.
SimplexQpInfo SolveSimplexQp(const Eigen::MatrixXd& h, const Eigen::VectorXd& g, Eigen::VectorXd* w);

// One vertex under DQS: the posed position of `rest` with weights w over the n joints `splits[0..n)`
// (one frame), and its Jacobian d position / d w (3 x n), the derivative of DqsVertexTransform with the
// same pivot and sign alignment. Returns false when the blend is degenerate (no derivative).
bool DqsPointAndJacobian(std::span<const JointRigidStretch<double>> splits, const double* w,
                         const Eigen::Vector3d& rest, Eigen::Vector3d* point, Eigen::Matrix<double, 3, Eigen::Dynamic>* jacobian);

}  // namespace internal
}  // namespace rigsolve
