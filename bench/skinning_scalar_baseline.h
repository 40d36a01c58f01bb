// The scalar LBS loop skinning_bench measures every kernel against (see the .cc for how it is built).
#pragma once

#include <cstddef>
#include <cstdint>

namespace rigsolve::bench {

// palette: J x 12 row-major 3x4 matrices; positions, normals (null: positions only) and outputs V x 3;
// joints and weights V x k.
void ScalarLbs(const float* palette, const float* positions, const float* normals, const uint16_t* joints,
               const float* weights, int k, size_t num_vertices, float* out_positions, float* out_normals);

}  // namespace rigsolve::bench
