// ceres::GradientChecker with an absolute + relative tolerance, for the cost-function tests.
#pragma once

#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

namespace rigsolve::testing {

// The checker's numeric derivative is Ridders' extrapolation from steps of `ridders_step` times the
// parameter (Ceres' default 1e-2): probes near a discontinuity need a smaller one. Entries are compared
// to `precision` (1 + |numeric|): the checker's own test is relative only, which fails on entries that
// are zero to rounding (1e-17 against 1e-16).
inline void ExpectGradientMatches(const ceres::CostFunction& cost, const std::vector<double*>& params, double precision,
                                  const std::string& what, double ridders_step = 1e-2) {
  ceres::NumericDiffOptions numeric;
  numeric.ridders_relative_initial_step_size = ridders_step;
  ceres::GradientChecker checker(&cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), numeric);
  ceres::GradientChecker::ProbeResults results;
  checker.Probe(params.data(), precision, &results);
  ASSERT_TRUE(results.return_value) << what << ": the cost function failed";
  ASSERT_EQ(results.jacobians.size(), params.size());
  for (size_t b = 0; b < params.size(); ++b) {
    const Eigen::MatrixXd& user = results.jacobians[b];
    const Eigen::MatrixXd& num = results.numeric_jacobians[b];
    for (Eigen::Index r = 0; r < user.rows(); ++r) {
      for (Eigen::Index c = 0; c < user.cols(); ++c) {
        EXPECT_NEAR(user(r, c), num(r, c), precision * (1 + std::abs(num(r, c))))
            << what << ", block " << b << " (" << r << ", " << c << ")";
      }
    }
  }
}

}  // namespace rigsolve::testing
