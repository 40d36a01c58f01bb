// SkinWeights: k influences per vertex, each a joint index (uint16) and a weight.
//
//   SkinWeights w = SkinWeights::Zeros(num_vertices, 4);
//   w.joint(v, 0) = 3; w.weight(v, 0) = 1.0f;
//   RIGSOLVE_RETURN_IF_ERROR(w.Validate(skeleton.num_joints()));
//   WeightSumStats s = w.SumStats();        // how far the rows are from summing to one
//   w.Normalize();                          // rows scaled to sum to one
//
// Layout: vertex-major, V x k arrays `joints` and `weights` (row v holds vertex v's k influences).
// Joint indices are skeleton joint indices (rigsolve order, not the file's). Unused slots have weight 0.
#pragma once

#include <cstdint>
#include <vector>

#include "rigsolve/rig/status.h"

namespace rigsolve {

struct WeightSumStats {
  double min_sum = 0, max_sum = 0;
  int num_unnormalized = 0;  // rows whose sum differs from 1 by more than the tolerance
  int num_zero = 0;          // rows whose weights are all zero
};

struct SkinWeights {
  int influences = 0;              // k
  std::vector<uint16_t> joints;    // V x k
  std::vector<float> weights;      // V x k

  static SkinWeights Zeros(int num_vertices, int influences);

  int num_vertices() const { return influences > 0 ? static_cast<int>(weights.size()) / influences : 0; }
  uint16_t& joint(int v, int i) { return joints[static_cast<size_t>(v) * influences + i]; }
  uint16_t joint(int v, int i) const { return joints[static_cast<size_t>(v) * influences + i]; }
  float& weight(int v, int i) { return weights[static_cast<size_t>(v) * influences + i]; }
  float weight(int v, int i) const { return weights[static_cast<size_t>(v) * influences + i]; }

  // Fails, naming the first bad vertex, with kInvalidArgument when: influences is not in [1, 64]; the
  // arrays are not V x k; a weight is NaN, Inf or negative; and with kOutOfRange when a joint index with
  // non-zero weight is >= num_joints.
  // Rows that do not sum to one are *not* an error here: see SumStats() and Normalize().
  Status Validate(int num_joints) const;

  // Statistics of the row sums; a row is unnormalised when |sum - 1| > tolerance.
  WeightSumStats SumStats(double tolerance = 1e-3) const;

  // Scales every row with a positive sum to sum to one. Rows that are all zero are left as they are (they
  // skin to the origin); the return value counts them so callers can warn.
  int Normalize();

  // The `k` largest influences of each vertex, renormalised to sum to one (ties keep the lower slot).
  SkinWeights TopK(int k) const;
};

}  // namespace rigsolve
