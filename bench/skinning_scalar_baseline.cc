// The scalar baseline of skinning_bench: a straightforward LBS loop, one vertex at a time, built with
// -fno-tree-vectorize -fno-tree-slp-vectorize (bench/CMakeLists.txt) so that the compiler emits scalar
// code, as an engine's plain C++ loop compiled without SIMD would be.
#include "skinning_scalar_baseline.h"

#include <cmath>

namespace rigsolve::bench {

void ScalarLbs(const float* palette, const float* positions, const float* normals, const uint16_t* joints,
               const float* weights, int k, size_t num_vertices, float* out_positions, float* out_normals) {
  for (size_t v = 0; v < num_vertices; ++v) {
    float m[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (int i = 0; i < k; ++i) {
      const float* p = palette + 12 * joints[v * k + i];
      const float w = weights[v * k + i];
      for (int c = 0; c < 12; ++c) m[c] += w * p[c];
    }
    const float x = positions[3 * v], y = positions[3 * v + 1], z = positions[3 * v + 2];
    out_positions[3 * v] = m[0] * x + m[1] * y + m[2] * z + m[3];
    out_positions[3 * v + 1] = m[4] * x + m[5] * y + m[6] * z + m[7];
    out_positions[3 * v + 2] = m[8] * x + m[9] * y + m[10] * z + m[11];
    if (normals != nullptr) {
      // Cofactor of the linear part (columns c1 x c2, c2 x c0, c0 x c1), renormalised.
      const float nx = normals[3 * v], ny = normals[3 * v + 1], nz = normals[3 * v + 2];
      const float k00 = m[5] * m[10] - m[9] * m[6], k10 = m[9] * m[2] - m[1] * m[10], k20 = m[1] * m[6] - m[5] * m[2];
      const float k01 = m[6] * m[8] - m[10] * m[4], k11 = m[10] * m[0] - m[2] * m[8], k21 = m[2] * m[4] - m[6] * m[0];
      const float k02 = m[4] * m[9] - m[8] * m[5], k12 = m[8] * m[1] - m[0] * m[9], k22 = m[0] * m[5] - m[4] * m[1];
      const float ox = k00 * nx + k01 * ny + k02 * nz;
      const float oy = k10 * nx + k11 * ny + k12 * nz;
      const float oz = k20 * nx + k21 * ny + k22 * nz;
      const float n2 = ox * ox + oy * oy + oz * oz;
      const float s = n2 > 1e-30f ? 1.0f / std::sqrt(n2) : 0.0f;
      out_normals[3 * v] = ox * s;
      out_normals[3 * v + 1] = oy * s;
      out_normals[3 * v + 2] = oz * s;
    }
  }
}

}  // namespace rigsolve::bench
