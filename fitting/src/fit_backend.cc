#include "rigsolve/fitting/fit_backend.h"

namespace rigsolve {

const char* FitBackendName(FitBackend backend) { return backend == FitBackend::kCeres ? "ceres" : "builtin"; }

Result<FitBackend> ParseFitBackend(const std::string& name) {
  if (name == "builtin") return FitBackend::kBuiltin;
  if (name == "ceres") return FitBackend::kCeres;
  return InvalidArgument("backend '" + name + "': expected builtin or ceres");
}

}  // namespace rigsolve
