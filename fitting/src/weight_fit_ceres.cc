#include "weight_fit_ceres.h"

#include <ceres/normal_prior.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <vector>

namespace rigsolve::internal {
namespace {

constexpr double kDropWeight = 1e-3;  // below this after a solve: tried at zero
constexpr int kMaxRounds = 6;

constexpr int kFirstRoundIterations = 25;

// One Ceres solve of E over `positions` from w (their entries, > 0, summing to one).
ceres::Solver::Summary SolveOnSupport(const SubsetResidual& data, std::span<const int> positions, double rho,
                                      const Eigen::VectorXd& wbar, int max_iterations, Eigen::VectorXd* w) {
  const int n = static_cast<int>(positions.size());
  ceres::Problem problem;
  problem.AddResidualBlock(MakeWeightVertexCost(data(positions)), nullptr, w->data());
  if (rho > 0) {  // the Gauss-Seidel smoothness term ρ |w − w̄|² as sqrt(ρ) I (w − w̄)
    Eigen::VectorXd b(n);
    for (int i = 0; i < n; ++i) b(i) = wbar(positions[i]);
    problem.AddResidualBlock(new ceres::NormalPrior(std::sqrt(rho) * Eigen::MatrixXd::Identity(n, n), b), nullptr,
                             w->data());
  }
  problem.SetManifold(w->data(), new SimplexManifold(n));
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = max_iterations;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  // Tight enough for weights to ~1e-11 (the cost's curvature in w is about 1 / F); tighter, a solve that
  // starts at its optimum sees steps whose model change is only rounding, and Ceres ends it as FAILURE
  // after five such "invalid steps".
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-12;
  options.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  return summary;
}

// E at the full row w and its gradient; *curvature: the largest diagonal entry of JᵀJ + ρ I.
double CostAndGradient(const ceres::CostFunction& cost, const Eigen::VectorXd& w, double rho, const Eigen::VectorXd& wbar,
                       Eigen::VectorXd* gradient, double* curvature) {
  const int n = static_cast<int>(w.size()), m = cost.num_residuals();
  Eigen::VectorXd r(m);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jac(m, n);
  const double* params[] = {w.data()};
  double* jacobians[] = {jac.data()};
  cost.Evaluate(params, r.data(), jacobians);
  *gradient = jac.transpose() * r + rho * (w - wbar);
  *curvature = jac.colwise().squaredNorm().maxCoeff() + rho;
  return 0.5 * (r.squaredNorm() + rho * (w - wbar).squaredNorm());
}

}  // namespace

CeresVertexResult SolveVertexOnCeres(const SubsetResidual& data, const Eigen::VectorXd& start, double rho,
                                     const Eigen::VectorXd& wbar_in, int max_iterations) {
  CeresVertexResult out;
  const int n = static_cast<int>(start.size());
  out.w = start;
  if (n < 2) return out;
  const Eigen::VectorXd wbar = rho > 0 ? wbar_in : Eigen::VectorXd::Zero(n);
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  const std::unique_ptr<ceres::CostFunction> full(MakeWeightVertexCost(data(all)));
  // Every weight of the first support positive: a zero one could never move on the manifold.
  Eigen::VectorXd w = 0.95 * start + Eigen::VectorXd::Constant(n, 0.05 / n);
  std::vector<int> support = all;
  double best = INFINITY;
  for (int round = 0; round < kMaxRounds; ++round) {
    Eigen::VectorXd ws(support.size());
    for (size_t i = 0; i < support.size(); ++i) ws(i) = w(support[i]);
    ws /= ws.sum();
    ceres::Solver::Summary summary;
    if (support.size() >= 2) {
      const int cap = round == 0 ? std::min(max_iterations, kFirstRoundIterations) : max_iterations;
      summary = SolveOnSupport(data, support, rho, wbar, cap, &ws);
      out.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    }
    w.setZero();
    for (size_t i = 0; i < support.size(); ++i) w(support[i]) = ws(i);
    Eigen::VectorXd g;
    double curvature = 0;
    const double e = CostAndGradient(*full, w, rho, wbar, &g, &curvature);
    if (e < best) {
      best = e;
      out.w = w;
      // A first-round cap is not the answer's: the rounds after it decide.
      out.termination = support.size() >= 2 ? summary.termination_type : ceres::CONVERGENCE;
      out.brief = support.size() >= 2 ? summary.BriefReport() : "one weight: no solve";
    }
    // Weights near zero: solve again without them (the rest lies inside the simplex).
    std::vector<int> kept;
    for (int i : support) {
      if (w(i) >= kDropWeight) kept.push_back(i);
    }
    if (kept.empty()) kept.push_back(support[0]);
    if (kept.size() < support.size()) {
      support = kept;
      continue;
    }
    // Pricing: a zero weight j lowers E when its multiplier g_j − ν is negative (ν: the support's mean).
    double nu = 0;
    for (int i : support) nu += g(i);
    nu /= static_cast<double>(support.size());
    std::vector<uint8_t> in(n, 0);
    for (int i : support) in[i] = 1;
    bool added = false;
    for (int j = 0; j < n; ++j) {
      if (!in[j] && g(j) - nu < -1e-12 * curvature) {
        support.push_back(j);
        w(j) = kDropWeight;
        added = true;
      }
    }
    if (!added) break;
    std::sort(support.begin(), support.end());
  }
  return out;
}

}  // namespace rigsolve::internal
