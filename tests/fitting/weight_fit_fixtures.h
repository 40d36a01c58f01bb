// The weight fits' shared fixtures: a generated scene as a problem, a noisy tube on a chain, and the
// weights' roughness over its edges.
#pragma once

#include <random>
#include <span>
#include <vector>

#include "common/test_rigs.h"
#include "common/test_weights.h"
#include "fitting/fit_fixtures.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve::testing {

// A tube on a chain with smooth weights, LBS frames plus noise.
struct NoisyTube {
  Tube tube;
  Skeleton skeleton = Chain(4, 1.0);
  SkinWeights truth;
  std::vector<std::vector<Affine3<double>>> skinning;
  std::vector<Points3d> frames;
};

inline NoisyTube MakeNoisyTube(double noise) {
  NoisyTube t;
  t.tube = MakeTube(4.0, 0.3, 24, 12, false);
  t.truth = ChainWeights(t.tube.positions, 4, 1.0);
  std::mt19937 rng(11);
  std::normal_distribution<double> n01(0, noise);
  for (int f = 0; f < 8; ++f) {
    t.skinning.push_back(RandomPoseSkinning(t.skeleton, 0.6, 0.2, rng));
    SkinMeshInput in;
    in.skinning = t.skinning.back();
    in.rest = &t.tube.positions;
    in.weights = &t.truth;
    Points3d out, normals;
    EXPECT_TRUE(SkinMesh(in, &out, &normals).ok());
    for (int i = 0; i < out.size(); ++i) out.data()[i] += n01(rng);
    t.frames.push_back(out);
  }
  return t;
}

// A generated scene's frames with its true skinning matrices.
inline WeightFitProblem ProblemFor(const FitScene& s) {
  WeightFitProblem p;
  p.rest = &s.rest;
  p.skinning = s.skinning;
  p.frames = s.frames;
  return p;
}

inline WeightFitProblem ProblemForTube(const NoisyTube& t) {
  WeightFitProblem p;
  p.rest = &t.tube.positions;
  p.skinning = t.skinning;
  p.frames = t.frames;
  p.triangles = t.tube.triangles;
  return p;
}

inline double Roughness(const SkinWeights& w, std::span<const uint32_t> tris, int joints) {
  const Eigen::MatrixXd d = DenseWeights(w, joints);
  double r = 0;
  for (size_t i = 0; i < tris.size(); i += 3) {
    for (int e = 0; e < 3; ++e) r += (d.row(tris[i + e]) - d.row(tris[i + (e + 1) % 3])).squaredNorm();
  }
  return r;
}

}  // namespace rigsolve::testing
