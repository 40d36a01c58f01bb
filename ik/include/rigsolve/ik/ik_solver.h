// IkSolver: every target at once over the rig's free joints, by bounded Levenberg-Marquardt. Built once
// per rig and target layout, reused every frame.
//
//   std::vector<IkTarget> targets = {IkTarget::Pose(rig.FindEffector("hand_l"), p, q),
//                                    IkTarget::Position(rig.FindEffector("foot_l"), f)};
//   IkSolverOptions options;
//   options.max_time_us = 200;                           // hard budgets: time and iterations
//   options.previous_weight = 1e-4;                      // stay near the last frame in the null space
//   Result<IkSolver> solver = IkSolver::Create(rig, targets, options);   // allocates, once
//   Pose pose = RestPose(rig.skeleton());
//   IkReport report;
//   for (each frame) {
//     targets[0].position = hand_target(frame);          // values change, layout does not
//     solver->Solve(targets, &pose, &report);            // warm-started from `pose`, no allocation
//     if (report.status == IkStatus::kInvalidInput) ...  // pose untouched, report.message says why
//   }
//
// The problem. Parameters x are the rig's (ik_rig.h): per free joint its model's parameters, plus the
// root translation; box bounds carry every joint limit, so the answer is always within limits. Each
// target contributes residuals, in model space, scaled by sqrt(weight):
//   position      p - p*                                   3 rows, metres
//   orientation   2 vec(q*⁻¹ q), sign taken with w >= 0    3 rows, |r| = 2 sin(angle / 2)
//   pose          both                                     6 rows
//   aim           dir - unit(p* - p), dir = q axis         3 rows, |r| = 2 sin(angle / 2)
//                 with `up`: unit(up ⊥ dir) - unit((pole - p) ⊥ dir)    3 more rows
//   pole          unit(limb plane normal) - unit(pole plane normal)      3 rows
// and the cost is ½ Σ |r|² + ½ Σᵢ wᵢ (xᵢ - cᵢ)², the regularisation pulling each parameter towards
// the rest parameters (weight rest_weight + the joint's stiffness) and towards the parameters of the pose
// passed in, the previous solution (weight previous_weight); cᵢ is their weighted mean. Parameter units:
// radians for hinge, Euler, ball (rotation vector) and twist; swing parameters are cone-normalised
// (1 ≈ 76 % of the half-angle); translation in metres.
//
// Solver: two backends over the same problem (IkSolverOptions::backend, IkBackendName).
// IkBackend::kBuiltin, the default, is rigsolve's own projected Levenberg-Marquardt in the manner of
// ceres::TinySolver (Nielsen's damping update, Marquardt's diagonal diag(JᵀJ) floored at 1e-2 of its
// largest entry, Ceres' tolerance names); it never calls ceres::Solve. It keeps an active set for the
// bounds (parameters at a bound whose gradient, or whose step, points out of the box stay fixed for the
// step) and projects each step onto the box. The linear system is solved in the smaller of its two
// forms: (JᵀJ + Λ) dx = -g when residuals outnumber parameters, else (I + J Λ⁻¹ Jᵀ) z = r - J s
// (Woodbury), which is what keeps a 24-joint tail with one position target at a 3 x 3 Cholesky per
// iteration. Jacobians are analytic for the kinematic chain (joint angular velocities crossed with lever
// arms) with each joint model's local derivative by ceres::Jet autodiff, and aim / pole residuals by Jet
// autodiff; the residual values (and the aim / pole partials) come from IkFrameResidual, the per-target
// code of ik_costs.h's cost functions; tests check them against central finite differences. Exact for
// uniform joint scale (any value); with non-uniform scale the rotation derivatives are approximate, which slows convergence but
// never the error measure. IkBackend::kCeres solves the same problem with Ceres itself: a ceres::Problem
// built once per solver and reused (the same analytic cost function, box bounds through
// SetParameterLowerBound / UpperBound, DENSE_QR, Ceres' Levenberg-Marquardt, one ceres::Solve per
// attempt). kBuiltin is the default because, as measured (docs/benchmarks.md, "Backends side by side":
// the TRAC-IK protocol on the 7-DOF arms, the 24-joint tail and the humanoid, 5 ms budget), it is 4.3 to
// 30 times faster on the median and succeeds within the budget at least as often on every row, and because
// ceres::Solve allocates on every call (it builds its reduced program, evaluator and linear solver each
// time) where runtime code must not allocate per solve. kCeres is a reference.
//
// Starts and restarts. The first attempt starts from `start` (the pose passed in, the rest pose, or the
// middle of every range); from rest or mid-range, when the translating root is a ball joint, the root
// is first moved by the rigid motion that best carries the position-bearing effectors onto their
// targets (weighted Kabsch; align_root), a cheap global guess for full bodies that face the wrong way.
// An attempt ends when every target is within tolerance (converged); when it stalls (the projected
// gradient, the step or the relative cost change below tolerance, or less than stall_relative_decrease
// progress over stall_iterations iterations); or after max_iterations_per_attempt iterations while
// restarts remain. Then, up to max_restarts times, a new attempt starts from parameters drawn uniformly
// within the limits (ball joints: a uniform random rotation; swing: uniform in 90 % of the cone; the
// root translation keeps the start's), every other one also root-aligned, by a generator seeded with
// `seed` on every Solve, so a solve is deterministic for a seed (and iteration budgets; a time budget
// makes the outcome depend on the machine). The best attempt (lowest target cost) is returned. With
// regularisation on, an attempt that stalls outside tolerance continues without regularisation from
// where it stopped (polish = true), so that the weights choose among the solutions without biasing the
// one found; note that reaching the regularised minimum along a curved null space can take many
// iterations, so per-frame budgets and small weights go together.
//
// Temporal coherence. Warm-started every frame with previous_weight > 0, the regularised solve moves
// each frame's answer the least (in parameters) from the last one: a minimum-norm step in the null
// space. Minimum-norm tracking is not cyclic: over a long path a redundant chain drifts along its null
// space, and a chain with tight limits (the Franka-Panda-like arm's q4 and q6) drifts into them, loses
// the target for some frames and then jumps to another branch. Limit avoidance (limit_avoidance_rate,
// on by default) counters the drift: a parameter near a bound has its regularisation centre moved a
// little towards the middle of its range, so that the regularised minimum slides along the null space
// away from the bound, by at most limit_avoidance_rate of the half-range per frame; the unregularised
// polish then only removes the small bias. Cold starts (rest, mid-range) and solves without
// previous_weight are unchanged. That is enough with position targets on the Panda-like arm (a 4-D null
// space), not with pose targets (a 1-D null space: the self-motion of the arm is a curve, cut by the
// limits into pieces). There, the centre shift also pulls along the Jacobian's weak directions (its
// damping, previous_weight, is of the order of the smallest squared singular value, 1e-4), so larger
// rates jump more; null_space_avoidance instead steps the start along the exact null space (damped at
// 1e-8 of trace(J Jᵀ)) down a barrier that grows without bound at the limits. Both only slow the drift:
// as the target moves, the piece of the self-motion curve the arm is on can shrink to nothing against
// the limits (on some of the 20 long random paths of the tests, after the arm passed near a wrist or
// shoulder alignment, q6 = 0 or pi, q2 = 0, onto a piece other than the path's own), and no local rule
// knows in advance which piece lasts. So with pose targets a jump can still come, and max_joint_step
// turns it into a glide: the answer stays within the step of the last frame, the frames of the glide
// report budget_exhausted with their errors, and the solve, warm-started from the solution the ordinary
// solve found (kept in the solver while each call starts from the pose the last one returned), goes on
// to the same branch until it is within reach. max_restarts > 0 helps it find one when the branch dies.
// Measured on those 20 pose paths (previous_weight 1e-4, 200 iterations, max_joint_step 0.08,
// null_space_avoidance 0.1, max_restarts 10): no joint moves more than 0.08 rad between frames, 98.3 %
// of the frames converge (the worst path 85.4 %; the others glide, budget_exhausted); without the step
// box 8 of the 20 paths jump by 0.2 to 3.1 rad. The "Franka-Panda-like 7-DOF pose" sweep line of
//   RIGSOLVE_IK_NULL_SPACE=0.1 RIGSOLVE_IK_MAX_JOINT_STEP=0.08 RIGSOLVE_IK_RESTARTS=10
//     build/release/tests/ik_test --gtest_also_run_disabled_tests
//     --gtest_filter=IkSolverResult.DISABLED_CoherenceSweep
// (one command line)
// prints the totals (converged frames, worst path's share, worst jump); the same without
// RIGSOLVE_IK_MAX_JOINT_STEP=0.08 prints the jumps without the box (per seed, and "seeds over 0.1").
//
// Report (ik_target.h): per-target errors by EvaluateTargets (the one measure every solver reports);
// status converged (every weighted target within tolerance: max errors <= position_tolerance,
// orientation_tolerance, and the aim's up error), unreachable_best_effort (some attempt ended at a local
// minimum outside tolerance: out of reach or blocked by limits; the pose is the best found),
// budget_exhausted (the iteration or time budget ran out before any attempt ended), invalid_input (see
// Solve); message is empty when converged. iterations counts every linear solve over all attempts,
// restarts the attempts after the first (>= 0; with max_joint_step the solve within the step box is
// the first attempt), time_us the wall time of the whole call.
//
// User terms (IkSolverOptions::user_terms). A callback adds residual blocks of the caller's own (ik_costs.h
// makes IK ones; any ceres::CostFunction will do) to the Ceres backend's problem, over the solver's
// parameter block; it runs once, when that problem is built (Create, and SetOptions whenever the old or
// the new options hold user terms). The problem owns the cost and loss functions added (Ceres' default
// ownership). User terms need backend = IkBackend::kCeres: with kBuiltin,
// IsValid / Validate reject them (kInvalidArgument), since the built-in solver has no ceres::Problem.
// With user terms an attempt does not stop when the targets come within tolerance (the user terms
// would be left unminimised): Ceres runs to its own convergence (function_tolerance, gradient_tolerance,
// parameter_tolerance above) or to the budget, and the status says where the targets stand at that
// point: converged when every weighted target is within tolerance, unreachable_best_effort when Ceres
// converged with some outside (a user term may pull against them), budget_exhausted as above.
//
//   IkSolverOptions options;
//   options.backend = IkBackend::kCeres;
//   options.user_terms = [&](const IkUserTermContext& c) {   // once, when the problem is built
//     c.problem->AddResidualBlock(MakeIkTargetCost(*c.rig, extra_target, c.base).value().release(), nullptr,
//                                 c.params);
//   };
//
// Allocation and threads: Create allocates everything; Solve allocates nothing once `report`'s vectors
// and message have grown to size (reuse one IkReport; IkBackend::kBuiltin only). A solver is not
// thread-safe; use one per thread (they may share the rig, which is read-only).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"

namespace ceres {
class Problem;
}  // namespace ceres

namespace rigsolve {

// What a user term receives when the Ceres backend builds its problem (see "User terms" above).
struct IkUserTermContext {
  ceres::Problem* problem = nullptr;  // the solver's problem: add residual blocks (or blocks of your own)
  double* params = nullptr;           // its parameter block: rig->num_params() values, the rig's layout
  const IkRig* rig = nullptr;
  // The non-free values (translations, scales, locked rotations) of the pose passed to the current
  // Solve, refreshed before every attempt; pass it as MakeIkTargetCost's base. Its free joints'
  // rotations and the root translation are stale: take them from params (IkRig::ParamsToPose).
  // Owned by the solver, valid as long as the problem.
  const Pose* base = nullptr;
};
using IkUserTerms = std::function<void(const IkUserTermContext&)>;

enum class IkStart {
  kPose,      // the pose passed to Solve (warm start: the previous frame's solution)
  kRest,      // IkRig::RestParams()
  kMidRange,  // IkRig::MidRangeParams(): hinge, Euler and twist at mid-range, swing zero, balls at rest
};
const char* IkStartName(IkStart start);  // "pose", "rest", "mid-range"

// Which solver runs (see "Solver" above).
enum class IkBackend {
  kBuiltin,  // rigsolve's projected Levenberg-Marquardt; no allocation per solve; the default
  kCeres,    // Ceres: a ceres::Problem reused across calls, DENSE_QR; allocates inside ceres::Solve
};
const char* IkBackendName(IkBackend backend);  // "builtin", "ceres": the CLI's --backend and Python's backend=

struct IkSolverOptions {
  IkBackend backend = IkBackend::kBuiltin;
  IkStart start = IkStart::kPose;

  // Hard budgets per Solve call, over every attempt. An iteration is one linear solve (accepted or
  // not); the clock is read after each, so the overrun is at most one iteration.
  int max_iterations = 100;       // >= 1
  double max_time_us = 0;         // wall time; 0: no time budget

  // Seeded random restarts (see above). max_iterations_per_attempt only ends an attempt while restarts
  // remain; the last attempt runs until the budget or convergence.
  int max_restarts = 0;                  // >= 0
  int max_iterations_per_attempt = 40;   // >= 1
  uint64_t seed = 0;
  // Rest / mid-range starts and every other restart first move a translating ball-joint root by the
  // rigid motion that best carries the position-bearing effectors onto their targets (see above).
  bool align_root = true;

  // Convergence: every weighted target's position error (metres) and orientation error (radians)
  // within these, by EvaluateTargets' measure.
  double position_tolerance = 1e-6;      // > 0
  double orientation_tolerance = 1e-5;   // > 0

  // Regularisation weights (>= 0): towards the rest parameters (plus each joint's stiffness) and towards
  // the parameters of the pose passed in. In units of the residuals' squares per parameter unit squared.
  double rest_weight = 0;
  double previous_weight = 0;
  bool polish = true;
  // Joint-limit avoidance for warm starts (IkStart::kPose with previous_weight > 0; see above): a
  // bounded parameter whose previous value lies in the outer limit_avoidance_margin (in (0, 1]) of its
  // half-range has its previous-frame centre moved towards the middle by up to limit_avoidance_rate
  // (in [0, 1]; 0 turns it off) times the half-range, growing linearly from 0 at the margin to the full
  // amount at the bound. The solver then slides along the null space away from the limit, by at most
  // about that much per frame (0.02 of the Panda's q1 half-range of 2.9 rad: 0.058 rad).
  double limit_avoidance_rate = 0.02;
  double limit_avoidance_margin = 0.6;
  // Null-space limit avoidance for warm starts (IkStart::kPose with previous_weight > 0; fewer residual
  // rows than parameters; see above): before the solve, the start moves along the null space of the
  // targets' Jacobian down the gradient of the barrier Σ 1 / (1 - tᵢ²) over the bounded parameters (tᵢ in
  // [-1, 1] across the range), by null_space_avoidance (>= 0; 0 turns it off) times the projected
  // gradient, at most null_space_avoidance_step (> 0; radians for rotations) per parameter and frame.
  // null_space_avoidance > 0 needs previous_weight > 0: IsValid / Validate reject it otherwise.
  double null_space_avoidance = 0;
  double null_space_avoidance_step = 0.02;
  // Per-frame step box for warm starts (IkStart::kPose, IkBackend::kBuiltin; >= 0, 0 turns it off): no
  // rotation parameter moves more than max_joint_step (radians for hinge, Euler, ball and twist) from the
  // pose passed in. When the targets cannot be met within it, the answer moves towards the ordinary
  // solve's answer by that much, status budget_exhausted ("per-frame joint step ... spent"); the next
  // solves, started from the pose returned, go on towards the same solution (see above).
  // max_joint_step > 0 with backend IkBackend::kCeres is rejected by IsValid / Validate (the built-in
  // solver only). With a cold start (rest, mid-range) it has no effect.
  double max_joint_step = 0;

  // Residual blocks of the caller's own, added to the Ceres problem (see "User terms" above); empty:
  // none. Needs backend = IkBackend::kCeres, and changes what ends an attempt.
  IkUserTerms user_terms;

  // Levenberg-Marquardt, as in ceres::Solver::Options.
  // > 0; an attempt's first damping is the inverse. Ceres' default is 1e4 (nearly a Gauss-Newton first
  // step), right for a warm start near the answer (2 iterations a frame for the humanoid following a
  // smooth path, against 8 with 1); starts from rest, mid-range or a random restart are far from the
  // answer, where 1 saves the rejected first steps (half the iterations on the Panda-like arm, a third
  // on the humanoid of the convergence tests). IkBackend::kCeres keeps Ceres' own default.
  double initial_trust_region_radius = 1;      // rest / mid-range starts and restarts
  double warm_start_trust_region_radius = 1e4;  // the first attempt of an IkStart::kPose start
  double min_relative_decrease = 1e-3;       // in [0, 1): a step is accepted when actual / predicted > this
  double function_tolerance = 1e-6;          // >= 0: stall when |Δcost| <= function_tolerance * cost
  double gradient_tolerance = 1e-10;         // >= 0: stall when max |x - Project(x - g)| <= this
  double parameter_tolerance = 1e-8;         // >= 0: stall when |dx| <= tolerance * (|x| + tolerance)
  // Slow progress counts as a stall too: every stall_iterations iterations (>= 1), the cost must have
  // fallen by a fraction stall_relative_decrease (in [0, 1)) since the last check. Far, unreachable
  // targets (large residuals, where Gauss-Newton's model is poor) otherwise crawl for hundreds of steps.
  int stall_iterations = 10;
  double stall_relative_decrease = 1e-3;

  // False (and *error says which field and why) when a bound above is broken or a value is NaN.
  bool IsValid(std::string* error) const;
  Status Validate() const;  // kInvalidArgument with IsValid's message
};

class IkSolver {
 public:
  // Fails (kInvalidArgument) when options are invalid or the layout fails ValidateTargets (its values
  // do not matter beyond that: only types, effectors and whether an aim has an `up` are fixed). Keeps
  // pointers to `rig` (and through it the skeleton): both must outlive the solver.
  static Result<IkSolver> Create(const IkRig& rig, std::span<const IkTarget> layout, const IkSolverOptions& options = {});

  IkSolver(IkSolver&&) noexcept;
  IkSolver& operator=(IkSolver&&) noexcept;
  ~IkSolver();

  // Solves for `targets` (model space) starting as options().start says, writing the free joints' local
  // rotations and the root translation into *pose (other joints keep pose's values: its translations,
  // scales and locked rotations are part of the problem). invalid_input, with *pose untouched and the
  // message naming the cause, when: targets fail ValidateTargets; they differ from the layout in count,
  // type, effector or aim `up` (zero or not); pose is null, has the wrong joint count or holds NaN/Inf.
  void Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report);
  IkReport Solve(std::span<const IkTarget> targets, Pose* pose);  // the same, returning a fresh report

  // Validated; nothing reallocated, except that the Ceres problem is rebuilt (and the user terms' callback
  // run) when the old or the new options hold user terms.
  Status SetOptions(const IkSolverOptions& options);
  const IkSolverOptions& options() const;
  const IkRig& rig() const;
  int num_residuals() const;  // target residual rows (regularisation excluded)

  // The target residuals (num_residuals()) and, when `jacobian` is not empty, their Jacobian
  // (num_residuals() x rig().num_params(), row-major) at parameters x over `base`'s non-free values.
  // For tests and tools; allocates nothing. Fails like Solve on bad input, or when a size is wrong.
  Status EvaluateResiduals(std::span<const IkTarget> targets, const Pose& base, std::span<const double> x,
                           std::span<double> residuals, std::span<double> jacobian);

  struct Impl;

 private:
  explicit IkSolver(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// One-off convenience: creates a solver for `targets` and solves once (allocates; for tools and tests).
IkReport SolveIk(const IkRig& rig, std::span<const IkTarget> targets, const IkSolverOptions& options, Pose* pose);

}  // namespace rigsolve
