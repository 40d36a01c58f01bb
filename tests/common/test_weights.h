// Skin weights for the generated fixtures of test_rigs.h.
#pragma once

#include <algorithm>
#include <cmath>

#include "common/test_rigs.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::testing {

// Weights along a chain of joints `bone_length` apart on +y: a vertex at height y is shared by the
// joints just below and above it in proportion to closeness (hat functions; rows sum to one), clamped
// to the chain's ends.
inline SkinWeights ChainWeights(const Points3d& rest, int bones, double bone_length) {
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 2);
  for (int v = 0; v < rest.rows(); ++v) {
    const double y = std::clamp(rest(v, 1) / bone_length, 0.0, static_cast<double>(bones));
    const int lower = std::min(static_cast<int>(std::floor(y)), bones - 1);
    w.joint(v, 0) = static_cast<uint16_t>(lower);
    w.joint(v, 1) = static_cast<uint16_t>(lower + 1);
    w.weight(v, 1) = static_cast<float>(y - lower);
    w.weight(v, 0) = 1.0f - w.weight(v, 1);
  }
  return w;
}

}  // namespace rigsolve::testing
