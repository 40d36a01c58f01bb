#include "rigsolve/skin/cor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <thread>
#include <utility>

namespace rigsolve {

Status RotationCenterOptions::Validate() const {
  if (!(sigma > 0) || !std::isfinite(sigma)) return InvalidArgument("rotation centres: sigma must be positive and finite");
  if (!(min_weight >= 0)) return InvalidArgument("rotation centres: min_weight must be >= 0");
  if (threads < 0) return InvalidArgument("rotation centres: threads must be >= 0");
  return Status::Ok();
}

namespace {

struct SparseWeight {
  uint16_t joint;
  double weight;
};

// A vertex's or triangle's weights above the threshold, merged by joint and sorted by joint.
std::vector<SparseWeight> Sparse(const SkinWeights& w, std::span<const int> vertices, double min_weight) {
  std::map<uint16_t, double> acc;
  for (int v : vertices) {
    for (int i = 0; i < w.influences; ++i) {
      if (w.weight(v, i) > 0) acc[w.joint(v, i)] += w.weight(v, i) / vertices.size();
    }
  }
  std::vector<SparseWeight> out;
  for (auto [j, x] : acc) if (x > min_weight) out.push_back({j, x});
  return out;
}

// Triangles indexed by the joint pairs they carry, with what each pair term needs.
struct PairEntry {
  double wa, wb;        // the triangle's weights on the pair's joints
  double area;
  Eigen::Vector3d area_centroid;  // area * centroid
};

}  // namespace

Result<Points3d> ComputeRotationCenters(const Points3d& rest, std::span<const uint32_t> triangles,
                                        const SkinWeights& weights, const RotationCenterOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  const int nv = static_cast<int>(rest.rows());
  if (triangles.size() % 3 != 0) return InvalidArgument("rotation centres: triangle index count is not a multiple of 3");
  if (weights.num_vertices() != nv) {
    return InvalidArgument("rotation centres: " + std::to_string(weights.num_vertices()) + " weight rows for " +
                           std::to_string(nv) + " vertices");
  }
  if (!rest.allFinite()) return InvalidArgument("rotation centres: rest positions hold NaN or Inf");
  for (uint32_t i : triangles) {
    if (i >= static_cast<uint32_t>(nv)) return OutOfRange("rotation centres: triangle index " + std::to_string(i) + " >= " + std::to_string(nv));
  }
  int max_joint = 0;
  for (uint16_t j : weights.joints) max_joint = std::max<int>(max_joint, j);
  RIGSOLVE_RETURN_IF_ERROR(weights.Validate(max_joint + 1));

  std::map<std::pair<int, int>, std::vector<PairEntry>> by_pair;
  for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const int corners[3] = {static_cast<int>(triangles[t]), static_cast<int>(triangles[t + 1]), static_cast<int>(triangles[t + 2])};
    const Eigen::Vector3d a = rest.row(corners[0]), b = rest.row(corners[1]), c = rest.row(corners[2]);
    const double area = 0.5 * (b - a).cross(c - a).norm();
    if (!(area > 0)) continue;
    const std::vector<SparseWeight> w = Sparse(weights, corners, options.min_weight);
    for (size_t i = 0; i < w.size(); ++i) {
      for (size_t k = i + 1; k < w.size(); ++k) {
        by_pair[{w[i].joint, w[k].joint}].push_back({w[i].weight, w[k].weight, area, area * (a + b + c) / 3.0});
      }
    }
  }

  Points3d centers = rest;
  const double inv_sigma2 = 1.0 / (options.sigma * options.sigma);
  auto work = [&](int begin, int end) {
    for (int v = begin; v < end; ++v) {
      const int self[1] = {v};
      const std::vector<SparseWeight> w = Sparse(weights, self, options.min_weight);
      double den = 0;
      Eigen::Vector3d num = Eigen::Vector3d::Zero();
      for (size_t i = 0; i < w.size(); ++i) {
        for (size_t k = i + 1; k < w.size(); ++k) {
          auto it = by_pair.find({w[i].joint, w[k].joint});
          if (it == by_pair.end()) continue;
          const double pa = w[i].weight, pb = w[k].weight;
          for (const PairEntry& e : it->second) {
            const double d = pa * e.wb - pb * e.wa;
            const double s = pa * pb * e.wa * e.wb * std::exp(-d * d * inv_sigma2);
            den += s * e.area;
            num += s * e.area_centroid;
          }
        }
      }
      if (den > 1e-300) centers.row(v) = (num / den).transpose();
    }
  };
  int threads = options.threads > 0 ? options.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = std::max(1, std::min(threads, nv / 256 + 1));
  std::vector<std::thread> pool;
  const int chunk = (nv + threads - 1) / threads;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work, std::min(nv, t * chunk), std::min(nv, (t + 1) * chunk));
  work(0, std::min(nv, chunk));
  for (std::thread& th : pool) th.join();
  return centers;
}

uint64_t RotationCenterCache::Fingerprint(const Points3d& rest, std::span<const uint32_t> triangles,
                                          const SkinWeights& weights, const RotationCenterOptions& options) {
  // FNV-1a over the raw bytes: inputs that differ in any bit get different entries.
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const void* data, size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < bytes; ++i) h = (h ^ p[i]) * 1099511628211ull;
  };
  const int64_t rows = rest.rows();
  mix(&rows, sizeof(rows));
  mix(rest.data(), sizeof(double) * rest.size());
  mix(triangles.data(), sizeof(uint32_t) * triangles.size());
  mix(&weights.influences, sizeof(weights.influences));
  mix(weights.joints.data(), sizeof(uint16_t) * weights.joints.size());
  mix(weights.weights.data(), sizeof(float) * weights.weights.size());
  mix(&options.sigma, sizeof(options.sigma));
  mix(&options.min_weight, sizeof(options.min_weight));
  return h;
}

Result<const Points3d*> RotationCenterCache::Get(const Points3d& rest, std::span<const uint32_t> triangles,
                                                 const SkinWeights& weights, const RotationCenterOptions& options) {
  const uint64_t f = Fingerprint(rest, triangles, weights, options);
  for (const auto& e : entries_) {
    if (e->fingerprint == f) return &e->centers;
  }
  Result<Points3d> centers = ComputeRotationCenters(rest, triangles, weights, options);
  if (!centers.ok()) return centers.status();
  entries_.push_back(std::make_unique<Entry>(Entry{f, std::move(centers).value()}));
  return &entries_.back()->centers;
}

}  // namespace rigsolve
