// Skinning with optimised centres of rotation (Le & Hodgins 2016, "Real-time skeletal skinning with
// optimized centers of rotation"): each vertex rotates by the sign-aligned quaternion blend of its
// joints about a precomputed centre p*, and translates as LBS moves p*. Removes LBS's candy wrapper and
// DQS's bulge.
//
//   RotationCenterOptions options;                                           // sigma = 0.1
//   Result<Points3d> centers = ComputeRotationCenters(rest, triangles, weights, options);   // once
//   Affine3<double> m = CorVertexTransform<double, float>(skinning, split, joints, weights, k,
//                                                         centers->row(v).transpose());
//   Vector3d p = ApplyPoint(m, rest.row(v).transpose());
//
// Per vertex: q = normalised Σ w_i s_i q_i (signs aligned to the largest-weight pivot), R = R(q),
// S = Σ w_i S_i (the stretch parts of rigid_stretch.h), x -> R S (x - p*) + Σ w_i M_i p*.
// Spaces: rest positions and centres in bind-time model space; skinning as in vertex_transform.h.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "rigsolve/rig/status.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/skin_weights.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {

template <typename T, typename W>
Affine3<T> CorVertexTransform(std::span<const Affine3<T>> skinning, std::span<const JointRigidStretch<T>> split,
                              const uint16_t* index, const W* weights, int k, const Vector3<T>& center) {
  using std::sqrt;
  assert(skinning.size() == split.size());
  const int pivot = internal::PivotSlot(index, weights, k, split.size());
  Affine3<T> out = Affine3<T>::Identity();
  if (pivot < 0) return out;
  const Quaternion<T>& pivot_q = split[index[pivot]].dq.real;
  Vector4<T> q = Vector4<T>::Zero();
  Matrix3<T> s = Matrix3<T>::Zero();
  Vector3<T> moved_center = Vector3<T>::Zero();
  for (int i = 0; i < k; ++i) {
    if (internal::SkipInfluence(weights[i], index[i], split.size())) continue;
    const int j = index[i];
    const T w = T(weights[i]);
    const Quaternion<T>& qj = split[j].dq.real;
    q += qj.coeffs() * (pivot_q.coeffs().dot(qj.coeffs()) < T(0) ? -w : w);
    s += split[j].stretch * w;
    moved_center += (skinning[j] * center) * w;
  }
  const T n2 = q.squaredNorm();
  const Matrix3<T> r = n2 > T(1e-16) ? Quaternion<T>(q / sqrt(n2)).toRotationMatrix() : pivot_q.toRotationMatrix();
  out.linear() = r * s;
  out.translation() = moved_center - out.linear() * center;
  return out;
}

struct RotationCenterOptions {
  // Width of the weight-similarity kernel exp(-(w_pj w_vk - w_pk w_vj)^2 / sigma^2); the paper's 0.1.
  double sigma = 0.1;
  // Weights below this are ignored when pairing joints (they add cost and almost no similarity).
  double min_weight = 1e-4;
  // Worker threads (std::thread); 0 = std::thread::hardware_concurrency().
  int threads = 0;

  // Fails when sigma <= 0 or is not finite, min_weight is negative, or threads < 0.
  Status Validate() const;
};

// The optimised centre of rotation of every vertex (V x 3, bind-time model space), eq. (4)-(6) of the
// paper: p*_i = Σ_t s(w_i, w_t) a_t c_t / Σ_t s(w_i, w_t) a_t over triangles t (area a_t, centroid c_t,
// weights w_t the mean of its corners'), s(w_p, w_v) = Σ_{j<k} w_pj w_pk w_vj w_vk
// exp(-(w_pj w_vk - w_pk w_vj)^2 / sigma^2). A vertex with no similar triangle (a single influence, or
// no shared pair of joints) gets its own position, which makes its motion exactly rigid.
// Exact: cost is Σ_i Σ_{pairs (j,k) of i} #triangles weighted on both j and k (O(V T) in the worst case,
// two bones sharing every vertex), parallel over vertices.
// Fails when `triangles` is not F x 3 or holds an index >= V, a position is not finite, or the weights
// fail Validate(max joint + 1) or have another vertex count.
Result<Points3d> ComputeRotationCenters(const Points3d& rest, std::span<const uint32_t> triangles,
                                        const SkinWeights& weights, const RotationCenterOptions& options = {});

// Centres keyed by a fingerprint of their inputs (positions, triangles, weights, options), so that a
// runtime computes them once per mesh and weight set. Thread-compatible: guard concurrent use.
class RotationCenterCache {
 public:
  // The cached centres for these inputs, computing them on a miss.
  Result<const Points3d*> Get(const Points3d& rest, std::span<const uint32_t> triangles, const SkinWeights& weights,
                              const RotationCenterOptions& options = {});
  int size() const { return static_cast<int>(entries_.size()); }
  void Clear() { entries_.clear(); }

  static uint64_t Fingerprint(const Points3d& rest, std::span<const uint32_t> triangles, const SkinWeights& weights,
                              const RotationCenterOptions& options);

 private:
  struct Entry {
    uint64_t fingerprint;
    Points3d centers;
  };
  std::vector<std::unique_ptr<Entry>> entries_;  // stable addresses for the returned pointers
};

}  // namespace rigsolve
