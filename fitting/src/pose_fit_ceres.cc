// The Ceres backend of PoseFitter. Per window: one parameter block per frame and joint with parameters
// (PoseBlocks), one residual block per observed observation and frame whose analytic Jacobian reads the
// frame's forward kinematics, prepared once per evaluation point by an EvaluationCallback (so that a
// vertex costs what it costs the built-in solver: its features, not its own forward kinematics), the
// rest and smoothness priors, and the user's terms.
#include "pose_fit_ceres.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <memory>

namespace rigsolve::fit_internal {
namespace {

using Storage = std::vector<std::vector<std::vector<double>>>;  // [frame][block] values

// One frame's data term without a robust loss, in square-root form at the current point: A (n x n) with
// AᵀA = H and r with Aᵀr = g, H and g the Gauss-Newton matrix and gradient of ½ Σ c |p − y|² as the
// built-in solver accumulates them (joint-pair form), and `rest` = sqrt(2 cost − |r|²) so that the
// residual [r; rest] has the data term's cost. Ceres then sees the same cost, gradient and Gauss-Newton
// model as from 3 V per-vertex rows, at the size of the frame's parameters.
struct FrameSquareRoot {
  bool ready = false;  // computed at the current point
  FrameStats stats;    // of that point (stats.cost: the data term's cost)
  Eigen::MatrixXd a;
  Eigen::VectorXd r;
  double rest = 0;
  bool ok = true;
};

// A = sqrt(D) Lᵀ P and r = sqrt(D)⁻¹ L⁻¹ P g from H = Pᵀ L D Lᵀ P (pivoted LDLᵀ: H is only positive
// semi-definite where a parameter moves nothing); pivots below 1e-14 of the largest count as zero.
void FactorFrame(const Eigen::MatrixXd& h, const Eigen::VectorXd& g, double cost, FrameSquareRoot* out) {
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(h);
  const Eigen::Index n = h.rows();
  const Eigen::VectorXd d = ldlt.vectorD();
  const double floor = 1e-14 * std::max(d.cwiseAbs().maxCoeff(), 1e-300);
  const Eigen::MatrixXd p = ldlt.transpositionsP() * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd lt = Eigen::MatrixXd(ldlt.matrixU()) * p;  // Lᵀ P
  const Eigen::VectorXd pg = p * g;
  const Eigen::VectorXd y = ldlt.matrixL().solve(pg);  // L⁻¹ P g
  out->a.resize(n, n);
  out->r.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double di = d[i] > floor ? std::sqrt(d[i]) : 0.0;
    out->a.row(i) = di * lt.row(i);
    out->r[i] = di > 0 ? y[i] / di : 0.0;
  }
  out->rest = std::sqrt(std::max(0.0, 2 * cost - out->r.squaredNorm()));
  out->ok = out->a.allFinite() && out->r.allFinite() && std::isfinite(out->rest);
}

// Prepares, before Ceres evaluates at a point, what the window's data residuals read: every frame's
// JointState (per-observation blocks) or its square-root data term (FrameDataCost).
class PrepareFrames final : public ceres::EvaluationCallback {
 public:
  PrepareFrames(PoseFitProblem& problem, const PoseBlocks& blocks, const RobustLoss& loss,
                std::span<const WindowFrame> frames, const Storage& storage, bool square_root)
      : problem_(problem), blocks_(blocks), loss_(loss), frames_(frames), storage_(storage), square_root_(square_root),
        states_(square_root ? 0 : frames.size(), problem.MakeJointState()), roots_(frames.size()) {}
  void PrepareForEvaluation(bool /*evaluate_jacobians*/, bool new_evaluation_point) override {
    for (size_t f = 0; f < frames_.size(); ++f) {
      if (new_evaluation_point) roots_[f].ready = false;
      if (!square_root_) {
        if (!new_evaluation_point) continue;
        const std::vector<double> x = blocks_.JoinParams(storage_[f]);
        problem_.PrepareJoints(x.data(), *frames_[f].base, &states_[f]);
        continue;
      }
      // The normal equations come with the cost (the built-in solver's evaluation computes both), even
      // when Ceres asks for the cost only: it asks for the Jacobian next at every accepted candidate.
      FrameSquareRoot& root = roots_[f];
      if (root.ready) continue;
      const std::vector<double> x = blocks_.JoinParams(storage_[f]);
      const WindowFrame& frame = frames_[f];
      root.ok = problem_.Evaluate(x.data(), *frame.base, *frame.y, frame.missing, loss_, &h_, &g_, &root.stats);
      root.ready = true;
      if (root.ok) FactorFrame(h_, g_, root.stats.cost, &root);
    }
  }
  bool square_root() const { return square_root_; }
  const JointState& state(int f) const { return states_[f]; }
  const FrameSquareRoot& root(int f) const { return roots_[f]; }

 private:
  PoseFitProblem& problem_;
  const PoseBlocks& blocks_;
  const RobustLoss& loss_;
  std::span<const WindowFrame> frames_;
  const Storage& storage_;
  bool square_root_;
  std::vector<JointState> states_;
  std::vector<FrameSquareRoot> roots_;
  Eigen::MatrixXd h_;
  Eigen::VectorXd g_;
};

// Frame f's data term as one residual block [r; rest] over all its blocks (FrameSquareRoot).
class FrameDataCost final : public ceres::CostFunction {
 public:
  FrameDataCost(const PrepareFrames& prepared, const PoseBlocks& blocks, int f) : prepared_(prepared), blocks_(blocks), f_(f) {
    set_num_residuals(blocks.num_params() + 1);
    for (int b = 0; b < blocks.num_blocks(); ++b) mutable_parameter_block_sizes()->push_back(blocks.block_size(b));
  }
  bool Evaluate(double const* const* /*parameters: read through the prepared term*/, double* residuals,
                double** jacobians) const override {
    const FrameSquareRoot& root = prepared_.root(f_);
    const int n = blocks_.num_params();
    if (!root.ready || !root.ok) return false;
    std::copy(root.r.data(), root.r.data() + n, residuals);
    residuals[n] = root.rest;
    if (!jacobians) return true;
    for (int b = 0; b < blocks_.num_blocks(); ++b) {
      if (!jacobians[b]) continue;
      const std::span<const int> params = blocks_.block_params(b);
      const int size = static_cast<int>(params.size());
      double* jac = jacobians[b];
      for (int row = 0; row < n; ++row) {
        for (int k = 0; k < size; ++k) jac[row * size + k] = root.a(row, params[k]);
      }
      std::fill(jac + static_cast<size_t>(n) * size, jac + static_cast<size_t>(n + 1) * size, 0.0);
    }
    return true;
  }

 private:
  const PrepareFrames& prepared_;
  const PoseBlocks& blocks_;
  int f_;
};

// Observation o of one frame: p_o − y_o over its slots' blocks (confidence and loss outside, in the
// problem's loss function).
class ObservationCost final : public ceres::CostFunction {
 public:
  ObservationCost(const PoseFitProblem& problem, const JointState& state, int o, const Eigen::Vector3d& y)
      : problem_(problem), state_(state), o_(o), y_(y) {
    set_num_residuals(3);
    for (int slot : problem.observation_slots(o)) {
      mutable_parameter_block_sizes()->push_back(static_cast<int32_t>(problem.slot_params(slot).size()));
    }
  }
  bool Evaluate(double const* const* /*parameters: read through the prepared state*/, double* residuals,
                double** jacobians) const override {
    problem_.ObservationJacobian(o_, state_, y_, residuals, jacobians);
    return std::isfinite(residuals[0]) && std::isfinite(residuals[1]) && std::isfinite(residuals[2]);
  }

 private:
  const PoseFitProblem& problem_;
  const JointState& state_;
  int o_;
  Eigen::Vector3d y_;
};

// Progress reports and the rmse_tolerance stop (USER_SUCCESS), after every iteration.
class WindowProgress final : public ceres::IterationCallback {
 public:
  WindowProgress(std::function<bool(int)> exact_fit, const std::function<bool(int, double)>& progress)
      : exact_fit_(std::move(exact_fit)), progress_(progress) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration == 0) return ceres::SOLVER_CONTINUE;
    if (progress_ && !progress_(summary.iteration, summary.cost)) { stopped = true; return ceres::SOLVER_TERMINATE_SUCCESSFULLY; }
    if (summary.step_is_successful && exact_fit_(summary.iteration)) return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    return ceres::SOLVER_CONTINUE;
  }
  bool stopped = false;

 private:
  std::function<bool(int)> exact_fit_;
  const std::function<bool(int, double)>& progress_;
};

PoseFitStatus StatusOf(const ceres::Solver::Summary& summary, bool stopped) {
  if (stopped) return PoseFitStatus::kStopped;
  switch (summary.termination_type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS: return PoseFitStatus::kConverged;
    case ceres::NO_CONVERGENCE: return PoseFitStatus::kBudgetExhausted;
    default: return PoseFitStatus::kFailed;
  }
}

// The data terms: without a robust loss one square-root block per frame (FrameDataCost); with one, one
// residual block per observation and frame, ρ through the Ceres loss and the confidence as its scale.
void AddObservations(const PoseFitProblem& fit, const PoseFitOptions& options, const PoseBlocks& blocks,
                     std::span<const WindowFrame> frames, Storage& storage, const PrepareFrames& prepared,
                     ceres::Problem* problem) {
  const RobustLoss& loss = options.loss;
  if (loss.type == RobustLoss::kNone) {
    for (size_t f = 0; f < frames.size(); ++f) {
      std::vector<double*> all;
      for (std::vector<double>& block : storage[f]) all.push_back(block.data());
      problem->AddResidualBlock(new FrameDataCost(prepared, blocks, static_cast<int>(f)), nullptr, all);
    }
    return;
  }
  ceres::LossFunction* shared = nullptr;  // owned by the problem once used
  auto loss_for = [&](double c) -> ceres::LossFunction* {
    if (c == 1) {
      if (!shared) shared = MakeCeresLoss(loss);
      return shared;
    }
    return new ceres::ScaledLoss(MakeCeresLoss(loss), c, ceres::TAKE_OWNERSHIP);
  };
  std::vector<double*> pointers;
  auto pointers_of = [&](std::span<const int> slots, int f) {
    pointers.clear();
    for (int slot : slots) pointers.push_back(storage[f][slot].data());
    return pointers;
  };
  for (size_t f = 0; f < frames.size(); ++f) {
    for (int obs = 0; obs < fit.num_observations(); ++obs) {
      const double c = fit.confidence(obs);
      if (!(c > 0) || (frames[f].missing && frames[f].missing[obs])) continue;
      const std::span<const int> slots = fit.observation_slots(obs);
      if (slots.empty()) continue;  // moves with no parameter: a constant of the cost
      const Eigen::Vector3d y = frames[f].y->row(obs).transpose();
      problem->AddResidualBlock(new ObservationCost(fit, prepared.state(static_cast<int>(f)), obs, y), loss_for(c),
                                pointers_of(slots, static_cast<int>(f)));
    }
  }
}

// Rest and smoothness priors over the observed blocks (the frame before the window, when given, fixed).
void AddPriors(const PoseFitProblem& fit, const PoseFitOptions& o, const PoseBlocks& blocks_, const double* prev,
               Storage& storage, ceres::Problem* problem) {
  const int w = static_cast<int>(storage.size());
  const std::span<const uint8_t> unobserved = fit.unobserved_params();
  const std::vector<std::vector<double>> rest_blocks = blocks_.SplitParams(fit.rest_params());
  std::vector<std::vector<double>> prev_blocks;
  if (prev) prev_blocks = blocks_.SplitParams({prev, static_cast<size_t>(fit.num_params())});
  for (int b = 0; b < blocks_.num_blocks(); ++b) {
    if (unobserved[blocks_.block_params(b)[0]]) continue;
    for (int f = 0; f < w; ++f) {
      double* block = storage[f][b].data();
      if (o.rest_weight > 0) problem->AddResidualBlock(MakeBlockPriorCost(rest_blocks[b], o.rest_weight), nullptr, block);
      if (o.smoothness_weight <= 0) continue;
      if (f > 0) {
        problem->AddResidualBlock(MakeBlockDifferenceCost(blocks_.block_size(b), o.smoothness_weight), nullptr, block,
                                  storage[f - 1][b].data());
      } else if (prev) {
        problem->AddResidualBlock(MakeBlockPriorCost(prev_blocks[b], o.smoothness_weight), nullptr, block);
      }
    }
  }
}

// Levenberg-Marquardt with the fitter's budget, tolerances and radius; measured defaults for the linear
// solver (docs/benchmarks.md "Backends side by side").
ceres::Solver::Options SolverOptions(const PoseFitOptions& o, int window, double radius) {
  ceres::Solver::Options so;
  // Measured (fit_bench BM_BackendFrame / BM_BackendWindow): one frame in square-root form is a small
  // dense problem (dense normal Cholesky 20-25 % faster than sparse); per-observation blocks and windows
  // are sparse (sparse 20 % faster on a frame with a robust loss; dense is cubic in a window's size).
  const bool small_dense = window == 1 && o.loss.type == RobustLoss::kNone;
  so.linear_solver_type = o.ceres_linear_solver ? *o.ceres_linear_solver
                                                : small_dense ? ceres::DENSE_NORMAL_CHOLESKY : ceres::SPARSE_NORMAL_CHOLESKY;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = o.function_tolerance;
  so.gradient_tolerance = o.gradient_tolerance;
  so.parameter_tolerance = o.parameter_tolerance;
  so.initial_trust_region_radius = radius;
  so.num_threads = o.threads;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.update_state_every_iteration = true;  // the iteration callback reads the blocks
  return so;
}


}  // namespace

CeresWindowSolver::CeresWindowSolver(PoseFitProblem* problem, const PoseFitOptions& options,
                                     const FitCharacter* character, double diagonal)
    : problem_(*problem), options_(options), character_(character),
      blocks_(PoseBlocks::Create(problem->rig(), options.fit_translations, options.fit_scale)),
      rmse_stop_(options.rmse_tolerance * diagonal) {
  assert(blocks_.num_blocks() == problem_.num_slots() && blocks_.num_params() == problem_.num_params());
}

CeresWindowSolver::~CeresWindowSolver() = default;

Status CeresWindowSolver::Solve(std::span<const WindowFrame> frames, int first_frame, const double* prev, double radius,
                                Eigen::VectorXd* x, std::vector<FrameStats>* initial, std::vector<FrameStats>* final_stats,
                                const std::function<bool(int, double)>& progress, CeresWindowResult* result) {
  const int w = static_cast<int>(frames.size());
  const int n = problem_.num_params();
  const int nb = blocks_.num_blocks();
  const PoseFitOptions& o = options_;
  // Start inside the bounds, as the built-in solver does.
  for (int f = 0; f < w; ++f) {
    for (int p = 0; p < static_cast<int>(problem_.rig().lower_bounds().size()); ++p) {
      double& v = (*x)[static_cast<Eigen::Index>(f) * n + p];
      v = std::clamp(v, problem_.rig().lower_bounds()[p], problem_.rig().upper_bounds()[p]);
    }
  }
  Storage storage(w);
  for (int f = 0; f < w; ++f) storage[f] = blocks_.SplitParams({x->data() + static_cast<size_t>(f) * n, static_cast<size_t>(n)});
  auto frame_stats = [&](std::vector<FrameStats>* stats) {
    stats->assign(w, FrameStats{});
    bool ok = true;
    for (int f = 0; f < w; ++f) {
      const std::vector<double> xf = blocks_.JoinParams(storage[f]);
      ok = problem_.Evaluate(xf.data(), *frames[f].base, *frames[f].y, frames[f].missing, o.loss, nullptr, nullptr, &(*stats)[f]) && ok;
    }
    return ok;
  };
  if (!frame_stats(initial)) { result->status = PoseFitStatus::kFailed; return Status::Ok(); }

  PrepareFrames prepare(problem_, blocks_, o.loss, frames, storage, o.loss.type == RobustLoss::kNone);
  ceres::Problem::Options po;
  po.evaluation_callback = &prepare;
  ceres::Problem problem(po);

  // Parameter blocks with bounds; the ones no observation constrains held constant.
  const std::span<const uint8_t> unobserved = problem_.unobserved_params();
  for (int f = 0; f < w; ++f) {
    for (int b = 0; b < nb; ++b) {
      double* block = storage[f][b].data();
      problem.AddParameterBlock(block, blocks_.block_size(b));
      if (unobserved[blocks_.block_params(b)[0]]) problem.SetParameterBlockConstant(block);
    }
  }
  for (int f = 0; f < w; ++f) blocks_.SetBounds(&problem, storage[f]);

  AddObservations(problem_, o, blocks_, frames, storage, prepare, &problem);
  AddPriors(problem_, o, blocks_, prev, storage, &problem);
  if (o.user_terms) {
    PoseFitTermContext context;
    context.problem = &problem;
    context.blocks = &blocks_;
    context.character = character_;
    context.method = o.method;
    context.first_frame = first_frame;
    context.num_frames = w;
    context.storage = &storage;
    for (const WindowFrame& frame : frames) context.bases.push_back(frame.base);
    Status added = o.user_terms(context);
    if (!added.ok()) return added.WithContext("pose fit: user terms of frames " + std::to_string(first_frame) + "-" +
                                              std::to_string(first_frame + w - 1));
  }

  ceres::Solver::Options so = SolverOptions(o, w, radius);
  std::vector<FrameStats> current;
  // With update_state_every_iteration the blocks hold the accepted point when the callback runs.
  // In square-root form the last point evaluated before a successful step's callback is that step's:
  // its statistics are at hand.
  WindowProgress callback(
      [&](int) {
        if (!(rmse_stop_ > 0)) return false;
        if (prepare.square_root()) {
          current.resize(w);
          for (int f = 0; f < w; ++f) current[f] = prepare.root(f).stats;
        } else {
          frame_stats(&current);
        }
        for (const FrameStats& st : current) {
          if (st.observed > 0 && !(st.sum_sq <= rmse_stop_ * rmse_stop_ * st.observed)) return false;
        }
        return true;
      },
      progress);
  so.callbacks.push_back(&callback);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);

  result->status = StatusOf(summary, callback.stopped);
  result->iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  result->termination = ceres::TerminationTypeToString(summary.termination_type);
  result->report = summary.BriefReport();
  for (int f = 0; f < w; ++f) {
    const std::vector<double> xf = blocks_.JoinParams(storage[f]);
    std::copy(xf.begin(), xf.end(), x->data() + static_cast<size_t>(f) * n);
  }
  if (!frame_stats(final_stats) && result->status != PoseFitStatus::kStopped) result->status = PoseFitStatus::kFailed;
  return Status::Ok();
}

}  // namespace rigsolve::fit_internal

namespace rigsolve {

double* PoseFitTermContext::block(int f, int joint) const {
  const int b = blocks->joint_block(joint);
  return b < 0 ? nullptr : (*storage)[f][b].data();
}

std::vector<double*> PoseFitTermContext::BlocksFor(const SkinnedPoint& point, int f) const {
  std::vector<double*> out;
  for (int b : point.blocks()) out.push_back((*storage)[f][b].data());
  return out;
}

}  // namespace rigsolve
