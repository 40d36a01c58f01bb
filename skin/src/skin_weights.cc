#include "rigsolve/skin/skin_weights.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

namespace rigsolve {

SkinWeights SkinWeights::Zeros(int num_vertices, int influences) {
  SkinWeights w;
  w.influences = influences;
  w.joints.assign(static_cast<size_t>(num_vertices) * influences, 0);
  w.weights.assign(static_cast<size_t>(num_vertices) * influences, 0.0f);
  return w;
}

Status SkinWeights::Validate(int num_joints) const {
  if (influences < 1 || influences > 64) {
    return InvalidArgument("influences per vertex is " + std::to_string(influences) + "; expected 1 to 64");
  }
  if (joints.size() != weights.size() || weights.size() % influences != 0) {
    return InvalidArgument("skin weight arrays are not V x k (" + std::to_string(joints.size()) + " joints, " +
                           std::to_string(weights.size()) + " weights, k = " + std::to_string(influences) + ")");
  }
  for (size_t i = 0; i < weights.size(); ++i) {
    const int v = static_cast<int>(i / influences);
    if (!std::isfinite(weights[i]) || weights[i] < 0) {
      return InvalidArgument("vertex " + std::to_string(v) + ": weight " + std::to_string(weights[i]) +
                             " is negative or not finite");
    }
    if (weights[i] > 0 && joints[i] >= num_joints) {
      return OutOfRange("vertex " + std::to_string(v) + ": joint index " + std::to_string(joints[i]) +
                        " is past the skeleton's " + std::to_string(num_joints) + " joints");
    }
  }
  return Status::Ok();
}

WeightSumStats SkinWeights::SumStats(double tolerance) const {
  WeightSumStats s;
  const int n = num_vertices();
  for (int v = 0; v < n; ++v) {
    double sum = 0;
    for (int i = 0; i < influences; ++i) sum += weight(v, i);
    if (v == 0 || sum < s.min_sum) s.min_sum = sum;
    if (v == 0 || sum > s.max_sum) s.max_sum = sum;
    if (std::abs(sum - 1.0) > tolerance) ++s.num_unnormalized;
    if (sum == 0) ++s.num_zero;
  }
  return s;
}

int SkinWeights::Normalize() {
  int zero = 0;
  const int n = num_vertices();
  for (int v = 0; v < n; ++v) {
    double sum = 0;
    for (int i = 0; i < influences; ++i) sum += weight(v, i);
    if (sum <= 0) { ++zero; continue; }
    for (int i = 0; i < influences; ++i) weight(v, i) = static_cast<float>(weight(v, i) / sum);
  }
  return zero;
}

SkinWeights SkinWeights::TopK(int k) const {
  const int n = num_vertices();
  SkinWeights out = Zeros(n, k);
  std::vector<int> order(influences);
  for (int v = 0; v < n; ++v) {
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return weight(v, a) > weight(v, b); });
    for (int i = 0; i < std::min(k, influences); ++i) {
      out.joint(v, i) = joint(v, order[i]);
      out.weight(v, i) = weight(v, order[i]);
    }
  }
  out.Normalize();
  return out;
}

}  // namespace rigsolve
