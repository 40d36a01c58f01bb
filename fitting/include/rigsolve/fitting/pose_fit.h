// PoseFitter: skeleton poses from observed deformed meshes or motion-capture markers, through LBS or DQS.
//
//   FitCharacter character{&skeleton, &rest, &weights};           // bind-time mesh and its skin weights
//   PoseFitOptions options;
//   options.method = SkinningMethod::kDqs;
//   options.loss = {RobustLoss::kHuber, 0.01};                    // metres: outliers count linearly
//   Result<PoseFitter> fitter = PoseFitter::CreateForMesh(character, options);   // allocates, once
//   std::vector<Pose> poses;                                      // empty: start at rest
//   PoseFitReport report;
//   RIGSOLVE_RETURN_IF_ERROR(fitter->Fit(frames, &poses, &report));   // frames: V x 3 each
//   for (const PoseFitFrameReport& f : report.frames) printf("%g\n", f.rmse_relative);
//
// The problem, per frame f with parameters x_f:
//   cost = ½ Σ_o c_o ρ(|p_o(x_f) − y_o|²) + ½ rest_weight Σ_i (x_fi − rest_i)² + ½ smoothness Σ_i (x_fi − x_(f−1)i)²
// where p_o is the skinned position (of the rest mesh with the character's morph targets applied) of observation o (a vertex; or a marker: a point on a joint or on the
// surface), y_o its observed position, c_o its confidence and ρ the robust loss (identity, Huber or Cauchy
// with a scale in metres: ρ(s) = s for s ≤ scale², 2 scale √s − scale² beyond for Huber; scale² log(1 +
// s / scale²) for Cauchy). Parameters are an IkRig's (ik_rig.h: joint models with exact limits as box
// bounds, units radians), optionally followed by a local translation (metres, in the parent's space) and
// a uniform scale (log of the factor) per free joint. Without a rig the fitter builds one: every joint
// that carries a skin weight, the lowest common ancestor of those joints and every joint on the paths
// between them is a ball joint; the common ancestor also translates. Joints above the common ancestor
// stay at their pose's values: their motion is the same as the ancestor's and the mesh cannot tell them
// apart.
//
// What the observations cannot see: a joint whose subtree moves no observation is left out of the
// problem (it keeps its starting value), and a direction the observations barely constrain (the twist
// of a bone whose vertices lie on its axis) is held near its starting value by the damping; set a small
// rest_weight to pull such directions to rest instead. With limits from a rig, the answer is within them.
//
// Solver: Levenberg-Marquardt over the normal equations (projected onto the box bounds, with an active
// set), built in, in the manner of ceres::TinySolver. It never forms the per-vertex Jacobian: each
// vertex's derivative with respect to a joint's motion depends only on the influences in that joint's
// subtree, so the normal equations are accumulated in a joint-pair form (4 x 4 blocks for LBS, 6 x 6
// twist blocks for DQS), at most a few blocks per vertex, and mapped to parameters once per iteration;
// forward kinematics and the per-joint derivatives are computed once per evaluation. Robust losses are
// iteratively reweighted (ρ' scales each observation; Ceres' Triggs correction is not applied), which
// has the same minimisers. LBS derivatives are exact for any joint scale; DQS derivatives treat each
// joint's perturbation as rigid (exact without scale, approximate when a chain is non-uniformly scaled,
// which slows convergence but does not change the answer). Frames are fitted in consecutive windows of
// `window` frames solved jointly (the smoothness term couples neighbours; the window's normal equations
// are block tridiagonal and solved as such), each window warm-started from the previous one's last
// frame, and the first from the poses passed in (or rest).
//
// Threads: evaluation runs over `threads` threads with a fixed split into chunks, so results are
// bitwise identical for every thread count. A PoseFitter is not thread-safe; use one per thread (they
// may share the character, which must outlive them).
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/fitting/fit_backend.h"
#include "rigsolve/fitting/pose_costs.h"
#include "rigsolve/fitting/robust_loss.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

// The rigged character a fit poses (not owned; must outlive the fitter).
struct FitCharacter {
  const Skeleton* skeleton = nullptr;
  const Points3d* rest = nullptr;         // V x 3, bind-time model space
  const SkinWeights* weights = nullptr;   // V x k, skeleton joint indices; rows are normalised by the fitter
  // Morph targets over the rest mesh and their weights (morph_targets.h; a glTF character's default
  // weights: SkinnedMeshSet::morph_targets / morph_weights). The observation model skins
  // rest + Σ_t w_t Δ_t, as glTF and three.js apply morphs before skinning; the weights are given, not
  // fitted. Copied at creation; empty: none.
  std::span<const MorphTarget> morph_targets = {};
  std::span<const double> morph_weights = {};
};

// A marker: a point attached to a joint (offset in its frame) or to the skin (a vertex, or a barycentric
// point of up to three vertices), moving with it.
struct Marker {
  enum Kind { kJoint, kSurface };
  std::string name;
  Kind kind = kJoint;
  int joint = -1;                                  // kJoint: skeleton joint index
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // kJoint: in the joint's frame
  int vertices[3] = {-1, -1, -1};                  // kSurface: vertex indices (-1: unused)
  double barycentric[3] = {1, 0, 0};               // kSurface: weights of the vertices, summing to one
};

struct PoseFitProgress {
  int frame = 0;          // the frame being fitted (the last of its window)
  int frames_done = 0;    // frames finished before this one
  int num_frames = 0;
  int iteration = 0;      // within the current window
  double cost = 0;
};
// Called after every iteration; return false to stop (the fit ends with kStopped, poses so far kept).
using PoseFitProgressCallback = std::function<bool(const PoseFitProgress&)>;

// What a user term sees: the ceres::Problem of one window of frames, built by the fitter, and the
// parameter blocks of each of its frames (PoseBlocks' layout: one block per joint with parameters).
// Blocks that no observation constrains are held constant, as the built-in solver holds them; a term
// that constrains one may call problem->SetParameterBlockVariable on it. Terms may add residual blocks
// (the problem owns their cost and loss functions, as Ceres' default options do) and bounds; they must
// not remove the fitter's blocks. Costs add to the fit's: ½ Σ ρ(|r|²) per residual block.
struct PoseFitTermContext {
  ceres::Problem* problem = nullptr;
  const PoseBlocks* blocks = nullptr;       // the grouping of each frame's parameters
  const FitCharacter* character = nullptr;  // as fitted: its rest mesh with the morph applied
  SkinningMethod method = SkinningMethod::kLbs;
  int first_frame = 0;                      // index, in Fit's frames, of the window's first frame
  int num_frames = 0;                       // frames in this window
  // Frame f's (0 <= f < num_frames) block of joint j, or null when the joint has no parameters.
  double* block(int f, int joint) const;
  // The blocks `point` reads, for frame f, in its order (point built on *blocks).
  std::vector<double*> BlocksFor(const SkinnedPoint& point, int f) const;
  // The pose frame f starts from: joints without parameters keep its values (SkinnedPoint's base).
  const Pose& base(int f) const { return *bases[f]; }

  // Set by the fitter, read through block(), BlocksFor() and base(): each frame's block values (Ceres
  // parameter blocks, [frame][block]) and starting poses.
  std::vector<std::vector<std::vector<double>>>* storage = nullptr;
  std::vector<const Pose*> bases;
};
// Adds terms to the window's problem; a non-OK status ends Fit with that status (poses untouched).
using PoseFitUserTerms = std::function<Status(const PoseFitTermContext&)>;

struct PoseFitOptions {
  SkinningMethod method = SkinningMethod::kLbs;  // kLbs or kDqs
  // Joint models, limits and the translating joint; null: built as described above. Must be built on the
  // character's skeleton and outlive the fitter.
  const IkRig* rig = nullptr;
  bool fit_translations = false;  // a local translation per free joint (besides the rig's root translation)
  bool fit_scale = false;         // a uniform scale per free joint
  RobustLoss loss;
  // Per observation (vertex or marker) confidence >= 0 (0: ignored); empty: 1 everywhere.
  std::vector<double> confidence;
  // Mesh fits: rows of a frame that hold NaN are missing from that frame (else NaN is an error). Marker
  // fits always treat NaN rows as missing markers.
  bool nan_is_missing = false;

  double rest_weight = 0;        // >= 0, pull towards the rest parameters (per parameter unit²)
  double smoothness_weight = 0;  // >= 0, pull towards the neighbouring frames' parameters
  int window = 1;                // >= 1 frames solved jointly

  int max_iterations = 50;           // >= 1, per window
  // Stop when every frame's RMSE is at most this fraction of the rest mesh's bounding-box diagonal (an
  // exact fit needs no more: Gauss-Newton would only polish rounding); 0 disables it.
  double rmse_tolerance = 1e-9;
  double function_tolerance = 1e-12;   // stop when |Δcost| <= tolerance * cost
  double gradient_tolerance = 1e-14;   // stop when max |projected gradient| <= tolerance
  double parameter_tolerance = 1e-12;  // stop when |dx| <= tolerance * (|x| + tolerance)
  // Levenberg-Marquardt's first damping is the inverse of the radius. A cold start (the first window,
  // from rest) is far from the answer: 1 saves rejected steps (a CesiumMan marker fit from rest: 14
  // iterations against 159 with 1e4). A window warm-started from the previous one (or the first window
  // when poses are passed in) is close: 1e4 is nearly Gauss-Newton (CesiumMan walk frames 1/6 s apart,
  // with rmse_tolerance 0: 8 iterations a frame against 16 at 1).
  double initial_trust_region_radius = 1;
  double warm_start_trust_region_radius = 1e4;
  int threads = 1;  // >= 1
  PoseFitProgressCallback progress;

  // kBuiltin (the default: measured faster on every row of docs/benchmarks.md "Backends side by side")
  // or kCeres: a ceres::Problem per window with one parameter block per joint and frame (PoseBlocks),
  // solved by Ceres' Levenberg-Marquardt with the limits as bounds, the same tolerances, iteration budget,
  // trust-region radii and rmse_tolerance stop (an iteration callback). Its data residuals:
  //  - no robust loss: one block per frame holding the data term in square-root form, [r; ρ] with AᵀA
  //    the built-in solver's Gauss-Newton matrix and Aᵀr its gradient (pivoted LDLᵀ), so Ceres minimises
  //    the same cost with the same Gauss-Newton model at the size of the frame's parameters (3 V rows
  //    per frame, as the robust path below has, cost 13x the built-in solver's time);
  //  - a robust loss: one block per observation and frame (analytic Jacobian, the built-in solver's
  //    derivatives) with the Ceres loss function and the confidence as ceres::ScaledLoss: Ceres' own
  //    robust treatment (its Triggs correction included), at 13x the built-in solver's time.
  // Rest and smoothness are NormalPrior / block-difference costs. Ceres keeps the limits by projecting
  // its steps: with many limits active it may stop at a point the built-in active set improves on
  // (tests/fitting/pose_backends_test.cc: 3-7 % lower RMSE for the built-in solver on frames posed far
  // beyond ±0.2 rad limits).
  FitBackend backend = FitBackend::kBuiltin;
  // Ceres' linear solver; unset, as measured fastest: DENSE_NORMAL_CHOLESKY for one frame without a
  // robust loss, else SPARSE_NORMAL_CHOLESKY (the dense solvers factor a whole window as one matrix).
  std::optional<ceres::LinearSolverType> ceres_linear_solver;
  // Extra residuals (feet on the floor, symmetry, a learned prior), called once per window; they need
  // backend kCeres (Validate fails otherwise: the built-in solver has no ceres::Problem to add them to).
  PoseFitUserTerms user_terms;

  Status Validate() const;  // kInvalidArgument naming the field
};

enum class PoseFitStatus {
  kConverged,        // a tolerance was met
  kBudgetExhausted,  // max_iterations spent first; the pose is the best so far
  kStopped,          // the progress callback asked to stop; the pose is the best so far
  kFailed,           // numerical failure (non-finite cost); the pose is the last finite one
};
const char* PoseFitStatusName(PoseFitStatus status);  // "converged", "budget_exhausted", "stopped", "failed"

struct PoseFitFrameReport {
  PoseFitStatus status = PoseFitStatus::kFailed;
  int observed = 0;                // observations with confidence > 0 and no NaN in this frame
  double rmse = 0, max_error = 0;  // metres, over the observed, unweighted
  double rmse_relative = 0, max_error_relative = 0;  // divided by the rest mesh's bounding-box diagonal
  double initial_rmse = 0;         // before fitting
  double cost = 0;                 // final cost of the frame's data term (with the loss and confidences)
  int iterations = 0;              // of its window
  double time_ms = 0;              // its window's, divided by the window's frames
  // On Ceres: its window's ceres::TerminationType name ("CONVERGENCE", "NO_CONVERGENCE", "USER_SUCCESS"
  // for rmse_tolerance, ...) and Solver::Summary::BriefReport(); empty on the built-in solver.
  std::string ceres_termination, ceres_report;
};

struct PoseFitReport {
  std::vector<PoseFitFrameReport> frames;
  PoseFitStatus status = PoseFitStatus::kFailed;  // the worst frame's (kStopped if stopped)
  std::string message;
  double time_ms = 0;
  double diagonal = 0;  // the rest mesh's bounding-box diagonal
  FitBackend backend = FitBackend::kBuiltin;  // the solver that ran
  double max_rmse_relative() const;
};

class PoseFitter {
 public:
  // Observations are the character's vertices (frames are V x 3). Fails (kInvalidArgument) when the
  // character is incomplete, counts disagree, the rest mesh or weights are not finite / fail
  // SkinWeights::Validate, a row of weights is all zero, the options are invalid or the rig was built
  // on another skeleton, or the method is not kLbs / kDqs.
  static Result<PoseFitter> CreateForMesh(const FitCharacter& character, const PoseFitOptions& options = {});
  // Observations are markers (frames are M x 3; a NaN row is a missing marker). Also fails on a marker
  // with a joint or vertex out of range, barycentric weights that are negative or do not sum to one, or a
  // non-finite offset.
  static Result<PoseFitter> CreateForMarkers(const FitCharacter& character, std::span<const Marker> markers,
                                             const PoseFitOptions& options = {});

  PoseFitter(PoseFitter&&) noexcept;
  PoseFitter& operator=(PoseFitter&&) noexcept;
  ~PoseFitter();

  // Fits every frame. *poses: empty (start at rest), or one pose per frame (each window starts from the
  // previous window's last solution, the first from (*poses)[0]); joints outside the problem keep those
  // poses' values. Written with one pose per frame. Fails (kInvalidArgument, poses untouched) when a
  // frame has the wrong row count or holds NaN/Inf that is not a missing row, or *poses has the wrong
  // size or joint count or is not finite. A numerical failure or a stop is a status in the report.
  Status Fit(std::span<const Points3d> frames, std::vector<Pose>* poses, PoseFitReport* report);

  int num_observations() const;
  int num_params() const;      // per frame
  const IkRig& rig() const;    // the rig in use (the given one or the built one)
  double diagonal() const;     // the rest mesh's bounding-box diagonal

  // The parameter vector of a pose (joints projected into limits) and back (joints outside the problem
  // keep `base`'s values).
  std::vector<double> PoseToParams(const Pose& pose) const;
  Pose ParamsToPose(std::span<const double> x, const Pose& base) const;

  // For tests and tools: the residuals sqrt(c_o) (p_o − y_o) (3 per observation, loss not applied,
  // missing rows zero) and, when `jacobian` is not empty, their Jacobian (3·num_observations() x
  // num_params(), row-major) at parameters x over `base`.
  Status EvaluateResiduals(const Points3d& frame, const Pose& base, std::span<const double> x,
                           std::span<double> residuals, std::span<double> jacobian);

  struct Impl;

 private:
  explicit PoseFitter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rigsolve
