// Ground-truth frames for the fitting tests: a rest mesh deformed by its weights under each frame's
// skinning matrices with one skinning method, in double precision (through SkinMesh).
#pragma once

#include <cstdlib>
#include <span>
#include <vector>

#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::testing {

// `rest` skinned by `weights` under one frame's J skinning matrices; aborts on a SkinMesh error (a
// broken fixture).
inline Points3d SkinFrame(const Points3d& rest, const SkinWeights& weights, std::span<const Affine3<double>> skinning,
                          SkinningMethod method) {
  SkinMeshInput in;
  in.method = method;
  in.skinning = skinning;
  in.rest = &rest;
  in.weights = &weights;
  Points3d out, normals;
  if (!SkinMesh(in, &out, &normals).ok()) std::abort();
  return out;
}

// One V x 3 frame per entry of `skinning` (F x J).
inline std::vector<Points3d> DeformFrames(const Points3d& rest, const SkinWeights& weights,
                                          const std::vector<std::vector<Affine3<double>>>& skinning,
                                          SkinningMethod method) {
  std::vector<Points3d> frames;
  frames.reserve(skinning.size());
  for (const std::vector<Affine3<double>>& m : skinning) frames.push_back(SkinFrame(rest, weights, m, method));
  return frames;
}

}  // namespace rigsolve::testing
