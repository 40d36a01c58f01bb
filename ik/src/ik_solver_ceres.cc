// IkBackend::kCeres: the same problem as the built-in solver, through a ceres::Problem built once per
// solver and reused for every attempt: one parameter block (the rig's parameters) with the joint limits
// as box bounds, one residual block (targets, then one regularisation row per parameter) evaluated by
// IkSolver::Impl::Evaluate, DENSE_QR, Levenberg-Marquardt, plus the residual blocks the options' user
// terms add when the problem is built. Without user terms an iteration callback stops at tolerance; with
// them Ceres runs to its own convergence (ik_solver.h, "User terms"). The iteration budget goes to
// max_num_iterations, the time budget to max_solver_time_in_seconds.
#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "ik_solver_internal.h"

namespace rigsolve::internal {
namespace {

class IkCostFunction final : public ceres::CostFunction {
 public:
  IkCostFunction(IkSolver::Impl* s, const bool* use_regularization) : s_(s), use_regularization_(use_regularization) {
    set_num_residuals(s->m + s->n);
    mutable_parameter_block_sizes()->push_back(s->n);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const int n = s_->n, m = s_->m;
    const double* x = parameters[0];
    double* jacobian = jacobians != nullptr ? jacobians[0] : nullptr;
    s_->Evaluate(x, residuals, jacobian);  // the first m rows of a row-major (m + n) x n block
    const bool reg = *use_regularization_;
    for (int i = 0; i < n; ++i) {
      const double sw = reg ? std::sqrt(s_->reg_weight[i]) : 0.0;
      residuals[m + i] = sw * (x[i] - s_->reg_center[i]);
      if (jacobian) {
        double* row = jacobian + static_cast<size_t>(m + i) * n;
        std::fill(row, row + n, 0.0);
        row[i] = sw;
      }
    }
    return true;
  }

 private:
  IkSolver::Impl* s_;
  const bool* use_regularization_;
};

// Stops at tolerance (USER_SUCCESS) and at the solve's iteration budget.
class ToleranceCallback final : public ceres::IterationCallback {
 public:
  ToleranceCallback(IkSolver::Impl* s, const double* x, std::vector<double>* scratch) : s_(s), x_(x), scratch_(scratch) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (s_->Evaluate(x_, scratch_->data(), nullptr)) return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    return ceres::SOLVER_CONTINUE;
  }

 private:
  IkSolver::Impl* s_;
  const double* x_;
  std::vector<double>* scratch_;
};

class CeresBackend final : public IkCeresBackend {
 public:
  explicit CeresBackend(IkSolver::Impl* s)
      : s_(s),
        x_(s->n, 0.0),
        scratch_(std::max(s->m, 1), 0.0),
        base_{s->local},
        user_terms_(static_cast<bool>(s->options.user_terms)),
        callback_(s, x_.data(), &scratch_) {
    // The problem owns every cost function, the solver's and the user terms' alike (Ceres' default).
    problem_ = std::make_unique<ceres::Problem>();
    problem_->AddResidualBlock(new IkCostFunction(s, &use_regularization_), nullptr, x_.data());
    for (int i = 0; i < s->n; ++i) {
      if (std::isfinite(s->lower[i])) problem_->SetParameterLowerBound(x_.data(), i, s->lower[i]);
      if (std::isfinite(s->upper[i])) problem_->SetParameterUpperBound(x_.data(), i, s->upper[i]);
    }
    if (user_terms_) s->options.user_terms(IkUserTermContext{problem_.get(), x_.data(), s->rig, &base_});
  }

  IkAttemptEnd Run(double* x, int iteration_cap, bool use_regularization, int* iterations) override {
    const IkSolverOptions& o = s_->options;
    std::copy(x, x + s_->n, x_.begin());
    for (int i = 0; i < s_->n; ++i) x_[i] = std::clamp(x_[i], s_->lower[i], s_->upper[i]);
    use_regularization_ = use_regularization;
    std::copy(s_->local.begin(), s_->local.end(), base_.local.begin());  // the user terms' base pose
    if (!user_terms_ && s_->Evaluate(x_.data(), scratch_.data(), nullptr)) return IkAttemptEnd::kConverged;

    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;  // Debian's Ceres would pick a sparse solver otherwise
    so.minimizer_type = ceres::TRUST_REGION;
    so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    so.update_state_every_iteration = true;  // the callback reads x_
    if (!user_terms_) so.callbacks.push_back(&callback_);
    const int remaining = o.max_iterations - s_->iterations_used;
    so.max_num_iterations = std::max(1, std::min(iteration_cap, remaining));
    if (s_->has_deadline) {
      so.max_solver_time_in_seconds =
          std::max(0.0, std::chrono::duration<double>(s_->deadline - IkClock::now()).count());
    }
    // initial_trust_region_radius is the built-in solver's: Ceres' own default suits its scaling better.
    so.min_relative_decrease = o.min_relative_decrease;
    so.function_tolerance = o.function_tolerance;
    so.gradient_tolerance = o.gradient_tolerance;
    so.parameter_tolerance = o.parameter_tolerance;
    ceres::Solver::Summary summary;
    ceres::Solve(so, problem_.get(), &summary);
    *iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    std::copy(x_.begin(), x_.end(), x);
    switch (summary.termination_type) {
      case ceres::USER_SUCCESS: return IkAttemptEnd::kConverged;
      case ceres::CONVERGENCE:  // with user terms, Ceres' convergence is the attempt's: where are the targets?
        return user_terms_ && s_->Evaluate(x_.data(), scratch_.data(), nullptr) ? IkAttemptEnd::kConverged : IkAttemptEnd::kStalled;
      case ceres::NO_CONVERGENCE: {
        const bool budget = s_->iterations_used + *iterations >= o.max_iterations ||
                            (s_->has_deadline && IkClock::now() >= s_->deadline);
        return budget ? IkAttemptEnd::kBudget : IkAttemptEnd::kAttemptCap;
      }
      default: return IkAttemptEnd::kStalled;
    }
  }

 private:
  IkSolver::Impl* s_;
  std::vector<double> x_, scratch_;
  Pose base_;               // IkUserTermContext::base: the current solve's pose
  bool user_terms_ = false;  // the options held user terms when the problem was built
  bool use_regularization_ = false;
  ToleranceCallback callback_;
  std::unique_ptr<ceres::Problem> problem_;
};

}  // namespace

std::unique_ptr<IkCeresBackend> MakeCeresBackend(IkSolver::Impl* impl) { return std::make_unique<CeresBackend>(impl); }

}  // namespace rigsolve::internal
