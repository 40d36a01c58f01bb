// PoseFitter's Ceres backend: one window of frames as a ceres::Problem (see PoseFitOptions::backend).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "pose_fit_problem.h"
#include "rigsolve/fitting/pose_costs.h"
#include "rigsolve/fitting/pose_fit.h"

namespace rigsolve::fit_internal {

struct WindowFrame {
  const Points3d* y = nullptr;
  const uint8_t* missing = nullptr;  // per observation, or null
  const Pose* base = nullptr;
};

struct CeresWindowResult {
  PoseFitStatus status = PoseFitStatus::kFailed;
  int iterations = 0;
  std::string termination, report;
};

class CeresWindowSolver {
 public:
  CeresWindowSolver(PoseFitProblem* problem, const PoseFitOptions& options, const FitCharacter* character,
                    double diagonal);
  ~CeresWindowSolver();

  // x: W x n flat parameters (in: start, out: solution); prev: the fixed frame before the window, or null.
  // Fails only when a user term does; numerical trouble is a status in *result.
  Status Solve(std::span<const WindowFrame> frames, int first_frame, const double* prev, double radius,
               Eigen::VectorXd* x, std::vector<FrameStats>* initial, std::vector<FrameStats>* final_stats,
               const std::function<bool(int, double)>& progress, CeresWindowResult* result);

 private:
  PoseFitProblem& problem_;
  const PoseFitOptions& options_;
  const FitCharacter* character_;
  PoseBlocks blocks_;
  double rmse_stop_ = 0;
};

}  // namespace rigsolve::fit_internal
