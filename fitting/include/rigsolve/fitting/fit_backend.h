// Which solver runs a fit: rigsolve's own (built-in Levenberg-Marquardt / active-set loops over its own
// normal equations) or Ceres (a ceres::Problem over the public cost functions, pose_costs.h).
//
//   options.backend = FitBackend::kCeres;          // or ParseFitBackend("ceres")
#pragma once

#include <string>

#include "rigsolve/rig/status.h"

namespace rigsolve {

enum class FitBackend { kBuiltin, kCeres };
const char* FitBackendName(FitBackend backend);  // "builtin", "ceres"
// "builtin" or "ceres"; anything else is kInvalidArgument naming both.
Result<FitBackend> ParseFitBackend(const std::string& name);

}  // namespace rigsolve
