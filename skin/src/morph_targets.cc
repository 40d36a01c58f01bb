#include "rigsolve/skin/morph_targets.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

namespace rigsolve {

Status ValidateMorphTargets(Eigen::Index num_vertices, std::span<const MorphTarget> targets,
                            std::span<const double> weights) {
  if (weights.size() != targets.size()) {
    return InvalidArgument("morph targets: " + std::to_string(weights.size()) + " weights for " +
                           std::to_string(targets.size()) + " targets");
  }
  for (size_t t = 0; t < targets.size(); ++t) {
    if (!std::isfinite(weights[t])) return InvalidArgument("morph targets: weight " + std::to_string(t) + " is not finite");
    for (const auto& [d, what] : {std::pair<const Points3d*, const char*>{&targets[t].positions, "position"},
                                  {&targets[t].normals, "normal"}}) {
      if (d->rows() != 0 && d->rows() != num_vertices) {
        return InvalidArgument("morph target " + std::to_string(t) + ": " + std::to_string(d->rows()) + " " + what +
                               " displacements for " + std::to_string(num_vertices) + " vertices");
      }
    }
  }
  return Status::Ok();
}

Status ApplyMorphTargets(const Points3d& base, std::span<const MorphTarget> targets, std::span<const double> weights,
                         MorphAttribute attribute, Points3d* out) {
  if (base.rows() == 0) {  // no such attribute: nothing to morph, whatever the targets hold
    if (weights.size() != targets.size()) return ValidateMorphTargets(0, targets, weights);
    out->resize(0, 3);
    return Status::Ok();
  }
  RIGSOLVE_RETURN_IF_ERROR(ValidateMorphTargets(base.rows(), targets, weights));
  const char* what = attribute == MorphAttribute::kPositions ? "position" : "normal";
  for (size_t t = 0; t < targets.size(); ++t) {
    const Points3d& d = attribute == MorphAttribute::kPositions ? targets[t].positions : targets[t].normals;
    if (weights[t] != 0 && !d.allFinite()) {
      return InvalidArgument("morph target " + std::to_string(t) + ": " + what + " displacements hold NaN or Inf");
    }
  }
  if (out != &base) *out = base;
  for (size_t t = 0; t < targets.size(); ++t) {
    const Points3d& d = attribute == MorphAttribute::kPositions ? targets[t].positions : targets[t].normals;
    if (weights[t] != 0 && d.rows() != 0) *out += weights[t] * d;
  }
  return Status::Ok();
}

bool AnyMorphWeight(std::span<const double> weights) {
  return std::any_of(weights.begin(), weights.end(), [](double w) { return w != 0; });
}

}  // namespace rigsolve
