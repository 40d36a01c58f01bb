// FitTransforms' Ceres backend: a frame's rigid bone transforms refined by a ceres::Problem (see
// TransformFitOptions::backend).
#pragma once

#include <span>
#include <string>
#include <vector>

#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::fit_internal {

struct CeresTransformFrame {
  const Points3d* rest = nullptr;        // V x 3
  const SkinWeights* weights = nullptr;  // V x k
  const Points3d* observed = nullptr;    // V x 3
  std::span<const double> confidence;    // V, or empty (all 1)
  std::span<const uint8_t> free;         // J: non-zero where the bone may move
  SkinningMethod method = SkinningMethod::kLbs;
  int max_iterations = 20;
};

struct CeresTransformResult {
  int iterations = 0;
  std::string termination;  // ceres::TerminationTypeToString
};

// Refines rotations / translations (J each, in and out): one quaternion block (Eigen order, on
// ceres::EigenQuaternionManifold) and one translation block per bone, one residual block per vertex
// (sqrt(c) (skin(M; w_v) p_v − o_v) by automatic differentiation through the LBS / DQS templates), bones
// that may not move held constant.
CeresTransformResult RefineTransformsWithCeres(const CeresTransformFrame& frame, std::vector<Eigen::Matrix3d>* rotations,
                                               std::vector<Eigen::Vector3d>* translations);

}  // namespace rigsolve::fit_internal
