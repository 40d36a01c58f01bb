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

// Prepares every frame's JointState from the current block values before Ceres evaluates.
class PrepareFrames final : public ceres::EvaluationCallback {
 public:
  PrepareFrames(const PoseFitProblem& problem, const PoseBlocks& blocks, std::span<const WindowFrame> frames,
                const Storage& storage, std::vector<JointState>* states)
      : problem_(problem), blocks_(blocks), frames_(frames), storage_(storage), states_(*states) {}
  void PrepareForEvaluation(bool /*evaluate_jacobians*/, bool new_evaluation_point) override {
    if (!new_evaluation_point) return;
    for (size_t f = 0; f < frames_.size(); ++f) {
      const std::vector<double> x = blocks_.JoinParams(storage_[f]);
      problem_.PrepareJoints(x.data(), *frames_[f].base, &states_[f]);
    }
  }

 private:
  const PoseFitProblem& problem_;
  const PoseBlocks& blocks_;
  std::span<const WindowFrame> frames_;
  const Storage& storage_;
  std::vector<JointState>& states_;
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

  std::vector<JointState> states(w, problem_.MakeJointState());
  PrepareFrames prepare(problem_, blocks_, frames, storage, &states);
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

  // Observations: ρ through the loss, the confidence as its scale.
  const RobustLoss& loss = o.loss;
  ceres::LossFunction* shared = nullptr;  // owned by the problem once used
  auto loss_for = [&](double c) -> ceres::LossFunction* {
    if (c == 1) {
      if (!shared) shared = MakeCeresLoss(loss);
      return shared;
    }
    return new ceres::ScaledLoss(MakeCeresLoss(loss), c, ceres::TAKE_OWNERSHIP);
  };
  std::vector<double*> pointers;
  for (int f = 0; f < w; ++f) {
    for (int obs = 0; obs < problem_.num_observations(); ++obs) {
      const double c = problem_.confidence(obs);
      if (!(c > 0) || (frames[f].missing && frames[f].missing[obs])) continue;
      pointers.clear();
      for (int slot : problem_.observation_slots(obs)) pointers.push_back(storage[f][slot].data());
      if (pointers.empty()) continue;  // moves with no parameter: a constant of the cost
      problem.AddResidualBlock(new ObservationCost(problem_, states[f], obs, frames[f].y->row(obs).transpose()), loss_for(c), pointers);
    }
  }
  // Priors over the observed blocks.
  const std::span<const double> rest = problem_.rest_params();
  const std::vector<std::vector<double>> rest_blocks = blocks_.SplitParams(rest);
  std::vector<std::vector<double>> prev_blocks;
  if (prev) prev_blocks = blocks_.SplitParams({prev, static_cast<size_t>(n)});
  for (int b = 0; b < nb; ++b) {
    if (unobserved[blocks_.block_params(b)[0]]) continue;
    for (int f = 0; f < w; ++f) {
      double* block = storage[f][b].data();
      if (o.rest_weight > 0) problem.AddResidualBlock(MakeBlockPriorCost(rest_blocks[b], o.rest_weight), nullptr, block);
      if (o.smoothness_weight <= 0) continue;
      if (f > 0) {
        problem.AddResidualBlock(MakeBlockDifferenceCost(blocks_.block_size(b), o.smoothness_weight), nullptr, block,
                                 storage[f - 1][b].data());
      } else if (prev) {
        problem.AddResidualBlock(MakeBlockPriorCost(prev_blocks[b], o.smoothness_weight), nullptr, block);
      }
    }
  }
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

  ceres::Solver::Options so;
  so.linear_solver_type = o.ceres_linear_solver ? *o.ceres_linear_solver
                                                : (w > 1 ? ceres::SPARSE_NORMAL_CHOLESKY : ceres::DENSE_NORMAL_CHOLESKY);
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
  std::vector<FrameStats> current;
  WindowProgress callback(
      [&](int) {
        if (!(rmse_stop_ > 0)) return false;
        frame_stats(&current);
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
