// FitWeights' Ceres backend for one vertex (see WeightFitOptions::backend): ceres::Problems over the
// vertex's weight row on the SimplexManifold, inside an outer active-set loop.
#pragma once

#include <functional>
#include <span>
#include <string>

#include <Eigen/Core>

#include "rigsolve/fitting/weight_costs.h"

namespace rigsolve::internal {

// The data residual over the weights at the given positions of the row (sorted, a subset of 0 .. n−1).
using SubsetResidual = std::function<WeightVertexResidual(std::span<const int> positions)>;

struct CeresVertexResult {
  Eigen::VectorXd w;               // the row, on the simplex; exact zeros outside the final support
  // The solve that gave w: its termination and Solver::Summary::BriefReport() (empty: none ran).
  ceres::TerminationType termination = ceres::CONVERGENCE;
  std::string brief;
  int iterations = 0;  // Ceres iterations over every round
};

// Minimises E(w) = ½ (|data(w)|² + ρ |w − w̄|²) over the simplex from `start` (on the simplex; its zero
// entries are raised, see SimplexManifold). Why a loop: on the manifold a weight can approach zero only
// linearly (Gauss-Newton misses the curvature there), so each round solves on a support, drops weights
// below 1e-3 and solves again on the rest (strictly inside: fast), then prices the dropped ones by their
// Lagrange multipliers (the gradient of E against the support's mean, as the built-in active set does)
// and re-admits those that would lower E; at most 6 rounds, the lowest E wins. The first round's solve
// only has to find the support: it stops after 25 iterations. Single-threaded dense QR.
CeresVertexResult SolveVertexOnCeres(const SubsetResidual& data, const Eigen::VectorXd& start, double rho,
                                     const Eigen::VectorXd& wbar, int max_iterations);

}  // namespace rigsolve::internal
