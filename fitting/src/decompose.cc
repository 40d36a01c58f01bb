// Skinning decomposition (see decompose.h): rigid-part clustering, weight/transform alternation, and
// the skeleton inferred from the bones (decompose_hierarchy.cc).
#include "rigsolve/fitting/decompose.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include "decompose_internal.h"
#include "rigsolve/fitting/transform_fit.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using decompose_internal::Context;
using decompose_internal::Transforms;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string Prefix() { return "Decompose: "; }

bool Finite(const Points3d& p) { return p.allFinite(); }

// ---- Neighbourhoods ------------------------------------------------------------------------------------

// The `k` nearest rest neighbours of every vertex (excluding itself), by a uniform grid.
std::vector<std::vector<int>> NearestNeighbours(const Points3d& rest, int k) {
  const int n = static_cast<int>(rest.rows());
  std::vector<std::vector<int>> out(n);
  k = std::min(k, n - 1);
  if (k <= 0) return out;
  const Vector3d lo = rest.colwise().minCoeff().transpose(), hi = rest.colwise().maxCoeff().transpose();
  const Vector3d extent = (hi - lo).cwiseMax(1e-12);
  // About two points per cell along the occupied volume.
  const double cell = std::max(std::cbrt(extent.prod() * 2.0 / n), extent.maxCoeff() / 1024.0);
  const Eigen::Vector3i dims = ((extent / cell).array().floor().cast<int>() + 1).matrix();
  auto cell_of = [&](const Vector3d& p) {
    Eigen::Vector3i c = ((p - lo) / cell).array().floor().cast<int>().matrix();
    return c.cwiseMax(0).cwiseMin(dims - Eigen::Vector3i::Ones());
  };
  auto key = [&](const Eigen::Vector3i& c) { return (static_cast<long long>(c.z()) * dims.y() + c.y()) * dims.x() + c.x(); };
  std::vector<std::pair<long long, int>> sorted(n);
  for (int v = 0; v < n; ++v) sorted[v] = {key(cell_of(rest.row(v).transpose())), v};
  std::sort(sorted.begin(), sorted.end());
  auto find_cell = [&](long long kk) {
    auto it = std::lower_bound(sorted.begin(), sorted.end(), std::make_pair(kk, -1));
    return it;
  };
  std::vector<std::pair<double, int>> cand;
  for (int v = 0; v < n; ++v) {
    const Vector3d p = rest.row(v).transpose();
    const Eigen::Vector3i c = cell_of(p);
    cand.clear();
    for (int r = 0;; ++r) {
      // Visit the shell of cells at Chebyshev distance r.
      for (int z = c.z() - r; z <= c.z() + r; ++z) {
        for (int y = c.y() - r; y <= c.y() + r; ++y) {
          for (int x = c.x() - r; x <= c.x() + r; ++x) {
            if (std::max({std::abs(x - c.x()), std::abs(y - c.y()), std::abs(z - c.z())}) != r) continue;
            if (x < 0 || y < 0 || z < 0 || x >= dims.x() || y >= dims.y() || z >= dims.z()) continue;
            const long long kk = key({x, y, z});
            for (auto it = find_cell(kk); it != sorted.end() && it->first == kk; ++it) {
              if (it->second != v) cand.push_back({(rest.row(it->second).transpose() - p).squaredNorm(), it->second});
            }
          }
        }
      }
      const bool covered = r >= dims.maxCoeff();
      if (static_cast<int>(cand.size()) >= k) {
        std::nth_element(cand.begin(), cand.begin() + (k - 1), cand.end());
        const double reach = r * cell;  // every point closer than this has been seen
        if (cand[k - 1].first <= reach * reach || covered) break;
      } else if (covered) {
        break;
      }
    }
    std::sort(cand.begin(), cand.end());
    for (int i = 0; i < k && i < static_cast<int>(cand.size()); ++i) out[v].push_back(cand[i].second);
    std::sort(out[v].begin(), out[v].end());
  }
  return out;
}

std::vector<std::vector<int>> Neighbourhoods(const Points3d& rest, std::span<const uint32_t> triangles, int k) {
  const int n = static_cast<int>(rest.rows());
  std::vector<std::vector<int>> ring(n);
  for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
    for (int a = 0; a < 3; ++a) {
      const int u = static_cast<int>(triangles[t + a]), w = static_cast<int>(triangles[t + (a + 1) % 3]);
      if (u == w) continue;
      ring[u].push_back(w);
      ring[w].push_back(u);
    }
  }
  bool need_knn = triangles.empty();
  for (auto& r : ring) {
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
    if (r.size() < 3) need_knn = true;
  }
  if (!need_knn) return ring;
  std::vector<std::vector<int>> knn = NearestNeighbours(rest, k);
  for (int v = 0; v < n; ++v) {
    if (ring[v].size() >= 3) continue;
    ring[v].insert(ring[v].end(), knn[v].begin(), knn[v].end());
    std::sort(ring[v].begin(), ring[v].end());
    ring[v].erase(std::unique(ring[v].begin(), ring[v].end()), ring[v].end());
  }
  return ring;
}

// ---- Rigid fits ----------------------------------------------------------------------------------------

// Sums for a weighted Kabsch fit of one frame.
struct KabschSums {
  double w = 0;
  Vector3d p = Vector3d::Zero(), q = Vector3d::Zero();
  Matrix3d qp = Matrix3d::Zero();  // Σ w q pᵀ
  void Add(const Vector3d& pp, const Vector3d& qq, double ww) {
    w += ww;
    p += ww * pp;
    q += ww * qq;
    qp += ww * qq * pp.transpose();
  }
  Affine3<double> Solve() const {
    Affine3<double> m = Affine3<double>::Identity();
    if (!(w > 0)) return m;
    const Vector3d pc = p / w, qc = q / w;
    const Matrix3d cov = qp - w * qc * pc.transpose();
    Eigen::JacobiSVD<Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vector3d d(1, 1, (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1);
    m.linear() = svd.matrixU() * d.asDiagonal() * svd.matrixV().transpose();
    m.translation() = qc - m.linear() * pc;
    return m;
  }
};

// The rigid transforms (per frame) of a vertex set, uniform weights.
std::vector<Affine3<double>> FitRigid(const Context& ctx, std::span<const int> members) {
  std::vector<Affine3<double>> out(ctx.num_frames);
  for (int f = 0; f < ctx.num_frames; ++f) {
    KabschSums s;
    for (int v : members) s.Add(ctx.rest->row(v).transpose(), ctx.frames[f].row(v).transpose(), 1.0);
    out[f] = s.Solve();
  }
  return out;
}

// Σ_f |T^f p_v − o_v^f|² for a bone's transforms (bone-major: t[f]).
double TrajectoryError(const Context& ctx, const std::vector<Affine3<double>>& t, int v) {
  const Vector3d p = ctx.rest->row(v).transpose();
  double e = 0;
  for (int f = 0; f < ctx.num_frames; ++f) e += (t[f] * p - ctx.frames[f].row(v).transpose()).squaredNorm();
  return e;
}

// Whether a cluster's rest points span less than a plane's worth (collinear or one point): its rigid
// transform is not determined.
bool Degenerate(const Context& ctx, std::span<const int> members) {
  if (members.size() < 3) return true;
  Vector3d mean = Vector3d::Zero();
  for (int v : members) mean += ctx.rest->row(v).transpose();
  mean /= static_cast<double>(members.size());
  Matrix3d cov = Matrix3d::Zero();
  for (int v : members) {
    const Vector3d d = ctx.rest->row(v).transpose() - mean;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Matrix3d> eig(cov);
  return eig.eigenvalues()(1) <= 1e-10 * std::max(eig.eigenvalues()(2), 1e-300);
}

// ---- Clustering ----------------------------------------------------------------------------------------

struct Clustering {
  std::vector<std::vector<Affine3<double>>> bones;  // B x F
  std::vector<int> label;                           // V
  std::vector<double> error;                        // V, Σ_f squared error under its bone
};

void Assign(const Context& ctx, Clustering* c) {
  const int nb = static_cast<int>(c->bones.size());
  ctx.ParallelOverVertices([&](int v) {
    int best = c->label[v];
    double best_e = best >= 0 && best < nb ? TrajectoryError(ctx, c->bones[best], v) : INFINITY;
    for (int b = 0; b < nb; ++b) {
      if (b == best) continue;
      const double e = TrajectoryError(ctx, c->bones[b], v);
      if (e < best_e || (e == best_e && b < best)) best_e = e, best = b;
    }
    c->label[v] = best;
    c->error[v] = best_e;
  });
}

std::vector<std::vector<int>> Members(const Clustering& c) {
  std::vector<std::vector<int>> m(c.bones.size());
  for (int v = 0; v < static_cast<int>(c.label.size()); ++v) m[c.label[v]].push_back(v);
  return m;
}

void Refit(const Context& ctx, Clustering* c) {
  const std::vector<std::vector<int>> m = Members(*c);
  const int nb = static_cast<int>(c->bones.size());
  ctx.ParallelFor(nb, [&](int b) {
    if (!m[b].empty()) c->bones[b] = FitRigid(ctx, m[b]);
  });
}

// Removes bones whose clusters are too small or degenerate; their vertices go to the best other bone.
int Prune(const Context& ctx, int min_size, Clustering* c) {
  const std::vector<std::vector<int>> m = Members(*c);
  std::vector<int> keep;
  for (int b = 0; b < static_cast<int>(m.size()); ++b) {
    if (static_cast<int>(m[b].size()) >= min_size && !Degenerate(ctx, m[b])) keep.push_back(b);
  }
  if (keep.empty() || keep.size() == m.size()) return 0;
  std::vector<int> remap(m.size(), -1);
  Clustering next;
  for (int i = 0; i < static_cast<int>(keep.size()); ++i) {
    remap[keep[i]] = i;
    next.bones.push_back(std::move(c->bones[keep[i]]));
  }
  next.label.resize(c->label.size());
  next.error.assign(c->label.size(), 0);
  for (size_t v = 0; v < c->label.size(); ++v) next.label[v] = remap[c->label[v]];
  const int pruned = static_cast<int>(m.size() - keep.size());
  *c = std::move(next);
  Assign(ctx, c);
  return pruned;
}

// A seed vertex for splitting cluster `members`: among its more rigid half, drawn with probability
// proportional to the squared trajectory error (k-means++), deterministic for the generator's state.
int PickSeed(const Clustering& c, std::span<const int> members, std::span<const double> rigidity, std::mt19937_64* rng) {
  std::vector<double> r;
  for (int v : members) r.push_back(rigidity[v]);
  std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
  const double median = r[r.size() / 2];
  std::vector<int> pool;
  std::vector<double> weight;
  double total = 0;
  for (int v : members) {
    if (rigidity[v] > median) continue;
    pool.push_back(v);
    weight.push_back(c.error[v] * c.error[v]);
    total += weight.back();
  }
  if (!(total > 0)) return pool.front();
  // A uniform draw from the generator's bits, mapped through the cumulative weights (no distribution
  // object, whose output may differ between standard libraries).
  const double u = static_cast<double>((*rng)() >> 11) * 0x1.0p-53 * total;
  double acc = 0;
  for (size_t i = 0; i < pool.size(); ++i) {
    acc += weight[i];
    if (u < acc) return pool[i];
  }
  return pool.back();
}

}  // namespace

namespace decompose_internal {

void Context::ParallelFor(int n, const std::function<void(int)>& fn) const {
  if (runner == nullptr || n < 2) {
    for (int i = 0; i < n; ++i) fn(i);
    return;
  }
  runner->ParallelFor(n, [&](int i) { fn(i); });
}

void Context::ParallelOverVertices(const std::function<void(int)>& fn) const {
  constexpr int kChunk = 256;
  const int chunks = (num_vertices + kChunk - 1) / kChunk;
  ParallelFor(chunks, [&](int c) {
    for (int v = c * kChunk; v < std::min(num_vertices, (c + 1) * kChunk); ++v) fn(v);
  });
}

std::vector<Affine3<double>> NeighbourhoodTransforms(const Context& ctx, int v) {
  std::vector<int> members = ctx.neighbours[v];
  members.push_back(v);
  return FitRigid(ctx, members);
}

double SkinnedErrors(const Context& ctx, const Transforms& transforms, const SkinWeights& weights,
                     std::vector<double>* vertex_sq, double* max_error) {
  vertex_sq->assign(ctx.num_vertices, 0.0);
  std::vector<Points3d> posed(ctx.num_frames);
  ctx.ParallelFor(ctx.num_frames, [&](int f) {
    SkinMeshInput in;
    in.method = ctx.method;
    in.skinning = transforms[f];
    in.rest = ctx.rest;
    in.weights = &weights;
    Points3d normals;
    if (!SkinMesh(in, &posed[f], &normals).ok()) posed[f] = Points3d::Constant(ctx.num_vertices, 3, NAN);
  });
  double sum = 0, mx = 0;
  for (int f = 0; f < ctx.num_frames; ++f) {
    for (int v = 0; v < ctx.num_vertices; ++v) {
      const double e = (posed[f].row(v) - ctx.frames[f].row(v)).squaredNorm();
      (*vertex_sq)[v] += e;
      mx = std::max(mx, e);
    }
  }
  for (double e : *vertex_sq) sum += e;
  if (max_error != nullptr) *max_error = std::sqrt(mx);
  return std::sqrt(sum / (static_cast<double>(ctx.num_vertices) * ctx.num_frames));
}

Status FitWeightsFor(const Context& ctx, const Transforms& transforms, const SkinWeights& initial, SkinWeights* out,
                     WeightFitReport* report) {
  const DecomposeOptions& o = *ctx.options;
  WeightFitOptions wopt;
  wopt.method = ctx.method;
  wopt.max_influences = o.max_influences;
  wopt.smoothness = ctx.triangles.empty() ? 0 : o.smoothness;
  wopt.num_threads = o.num_threads;
  wopt.runner = ctx.runner;
  WeightFitProblem wp;
  wp.rest = ctx.rest;
  wp.skinning = transforms;
  wp.frames = ctx.frames;
  if (wopt.smoothness > 0) wp.triangles = ctx.triangles;
  wp.initial = &initial;
  return FitWeights(wp, wopt, out, report);
}

Transforms FrameMajor(const std::vector<std::vector<Affine3<double>>>& bone_major, int num_frames) {
  Transforms out(num_frames, std::vector<Affine3<double>>(bone_major.size()));
  for (size_t b = 0; b < bone_major.size(); ++b) {
    for (int f = 0; f < num_frames; ++f) out[f][b] = bone_major[b][f];
  }
  return out;
}

}  // namespace decompose_internal

namespace internal {

Eigen::Vector3d JointPoint(std::span<const Affine3<double>> a, std::span<const Affine3<double>> b,
                           const Eigen::Vector3d& anchor, double reg, double* rms_drift) {
  Matrix3d ata = reg * Matrix3d::Identity();
  Vector3d atd = reg * anchor;
  for (size_t f = 0; f < a.size(); ++f) {
    const Matrix3d m = a[f].linear() - b[f].linear();
    const Vector3d d = a[f].translation() - b[f].translation();
    ata += m.transpose() * m;
    atd -= m.transpose() * d;
  }
  const Vector3d c = ata.ldlt().solve(atd);
  if (rms_drift != nullptr) {
    double sum = 0;
    for (size_t f = 0; f < a.size(); ++f) sum += (a[f] * c - b[f] * c).squaredNorm();
    *rms_drift = a.empty() ? 0 : std::sqrt(sum / static_cast<double>(a.size()));
  }
  return c;
}

}  // namespace internal

Status ValidateDecompose(const DecomposeProblem& problem, const DecomposeOptions& o) {
  if (problem.rest == nullptr || problem.rest->rows() == 0) return InvalidArgument(Prefix() + "the rest mesh is empty");
  const int n = static_cast<int>(problem.rest->rows());
  if (!Finite(*problem.rest)) return InvalidArgument(Prefix() + "the rest mesh holds NaN or Inf");
  if (problem.frames.empty()) return InvalidArgument(Prefix() + "there are no frames");
  for (size_t f = 0; f < problem.frames.size(); ++f) {
    if (problem.frames[f].rows() != n) {
      return InvalidArgument(Prefix() + "frame " + std::to_string(f) + " has " + std::to_string(problem.frames[f].rows()) +
                             " vertices, the rest mesh " + std::to_string(n));
    }
    if (!Finite(problem.frames[f])) return InvalidArgument(Prefix() + "frame " + std::to_string(f) + " holds NaN or Inf");
  }
  if (problem.triangles.size() % 3 != 0) return InvalidArgument(Prefix() + "triangles is not a multiple of 3 long");
  for (uint32_t i : problem.triangles) {
    if (i >= static_cast<uint32_t>(n)) return InvalidArgument(Prefix() + "triangle index " + std::to_string(i) + " is not below " + std::to_string(n));
  }
  if (o.num_bones < 1 || o.num_bones > n || o.num_bones > 65535) {
    return InvalidArgument(Prefix() + "num_bones is " + std::to_string(o.num_bones) + "; it must be in [1, " +
                           std::to_string(std::min(n, 65535)) + "] (at most one bone per vertex)");
  }
  if (o.method != SkinningMethod::kLbs && o.method != SkinningMethod::kDqs) return InvalidArgument(Prefix() + "method must be lbs or dqs");
  if (o.max_influences < 1 || o.max_influences > 8) return InvalidArgument(Prefix() + "max_influences must be in [1, 8]");
  if (!(o.smoothness >= 0) || !std::isfinite(o.smoothness)) return InvalidArgument(Prefix() + "smoothness must be finite and >= 0");
  if (o.max_iterations < 1) return InvalidArgument(Prefix() + "max_iterations must be >= 1");
  if (o.patience < 1) return InvalidArgument(Prefix() + "patience must be >= 1");
  if (o.init_iterations < 1) return InvalidArgument(Prefix() + "init_iterations must be >= 1");
  if (o.neighbours < 1) return InvalidArgument(Prefix() + "neighbours must be >= 1");
  if (o.num_threads < 1) return InvalidArgument(Prefix() + "num_threads must be >= 1");
  if (o.min_cluster_size < 0) return InvalidArgument(Prefix() + "min_cluster_size must be >= 0");
  if (!(o.tolerance >= 0) || !std::isfinite(o.tolerance)) return InvalidArgument(Prefix() + "tolerance must be finite and >= 0");
  if (o.root_bone < -1 || o.root_bone >= o.num_bones) return InvalidArgument(Prefix() + "root_bone must be -1 or a bone index");
  if (o.hierarchy_iterations < 0) return InvalidArgument(Prefix() + "hierarchy_iterations must be >= 0");
  if (o.pose_max_iterations < 1) return InvalidArgument(Prefix() + "pose_max_iterations must be >= 1");
  return Status::Ok();
}

Status Decompose(const DecomposeProblem& problem, const DecomposeOptions& options, DecomposeResult* result) {
  RIGSOLVE_RETURN_IF_ERROR(ValidateDecompose(problem, options));
  const auto start = std::chrono::steady_clock::now();
  *result = DecomposeResult();
  DecomposeReport& report = result->report;

  std::unique_ptr<ThreadPool> pool;
  if (options.num_threads > 1) pool = std::make_unique<ThreadPool>(options.num_threads);
  Context ctx;
  ctx.rest = problem.rest;
  ctx.frames = problem.frames;
  ctx.num_vertices = static_cast<int>(problem.rest->rows());
  ctx.num_frames = static_cast<int>(problem.frames.size());
  ctx.method = options.method;
  ctx.runner = pool.get();
  ctx.options = &options;
  ctx.triangles = problem.triangles;
  ctx.diagonal = (problem.rest->colwise().maxCoeff() - problem.rest->colwise().minCoeff()).norm();
  report.bbox_diagonal = ctx.diagonal;
  const double scale = ctx.diagonal > 0 ? ctx.diagonal : 1.0;
  const int nv = ctx.num_vertices, nf = ctx.num_frames, nb_target = options.num_bones;
  auto notify = [&](const std::string& stage, int iteration, double rmse, double seconds) {
    report.iterations.push_back({stage, iteration, rmse, seconds});
    if (!options.progress) return true;
    return options.progress({stage, iteration, rmse, rmse / scale});
  };

  // 1. Clustering into rigid parts.
  ctx.neighbours = Neighbourhoods(*problem.rest, problem.triangles, options.neighbours);
  std::vector<double> rigidity(nv);
  ctx.ParallelOverVertices([&](int v) {
    const std::vector<Affine3<double>> t = decompose_internal::NeighbourhoodTransforms(ctx, v);
    double e = TrajectoryError(ctx, t, v);
    for (int u : ctx.neighbours[v]) e += TrajectoryError(ctx, t, u);
    rigidity[v] = e / (1.0 + ctx.neighbours[v].size());
  });
  const int min_size = options.min_cluster_size > 0 ? options.min_cluster_size : std::max(4, nv / (20 * nb_target));
  Clustering c;
  c.label.assign(nv, 0);
  c.error.assign(nv, 0);
  {
    std::vector<int> all(nv);
    std::iota(all.begin(), all.end(), 0);
    c.bones.push_back(FitRigid(ctx, all));
    Assign(ctx, &c);
  }
  std::mt19937_64 rng(options.seed);
  const int max_splits = 4 * nb_target + 16;
  for (int split = 0; static_cast<int>(c.bones.size()) < nb_target && split < max_splits; ++split) {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<std::vector<int>> m = Members(c);
    int worst = -1;
    double worst_e = -1;
    for (int b = 0; b < static_cast<int>(m.size()); ++b) {
      if (m[b].size() < 2) continue;
      double e = 0;
      for (int v : m[b]) e += c.error[v];
      if (e > worst_e) worst_e = e, worst = b;
    }
    if (worst < 0) break;  // every cluster is a single vertex
    const int seed_vertex = PickSeed(c, m[worst], rigidity, &rng);
    const int nb = static_cast<int>(c.bones.size());
    c.bones.push_back(decompose_internal::NeighbourhoodTransforms(ctx, seed_vertex));
    // Local k-means between the split cluster and its new bone, then a global pass.
    std::vector<int> local = m[worst];
    for (int it = 0; it < options.init_iterations; ++it) {
      std::vector<int> a, b;
      for (int v : local) {
        (TrajectoryError(ctx, c.bones[nb], v) < TrajectoryError(ctx, c.bones[worst], v) ? b : a).push_back(v);
      }
      if (a.empty() || b.empty()) break;
      std::vector<Affine3<double>> ta = FitRigid(ctx, a), tb = FitRigid(ctx, b);
      c.bones[worst] = std::move(ta);
      c.bones[nb] = std::move(tb);
    }
    Assign(ctx, &c);
    Refit(ctx, &c);
    Assign(ctx, &c);
    // Pruning only while there are splits to spare; afterwards keep every bone.
    if (split < 3 * nb_target) Prune(ctx, min_size, &c);
    double sum = 0;
    for (double e : c.error) sum += e;
    if (!notify("init", split + 1, std::sqrt(sum / (static_cast<double>(nv) * nf)), Seconds(t0))) {
      report.stopped = true;
      break;
    }
  }
  for (int it = 0; it < options.init_iterations && !report.stopped; ++it) {
    const std::vector<int> before = c.label;
    Refit(ctx, &c);
    Assign(ctx, &c);
    if (c.label == before) break;
  }
  // Fewer clusters than bones (a stop, or too few distinct vertices): the remaining bones copy the
  // worst vertex's neighbourhood, so the output always has num_bones bones.
  while (static_cast<int>(c.bones.size()) < nb_target) {
    const int v = static_cast<int>(std::max_element(c.error.begin(), c.error.end()) - c.error.begin());
    c.bones.push_back(decompose_internal::NeighbourhoodTransforms(ctx, v));
    c.label[v] = static_cast<int>(c.bones.size()) - 1;
    c.error[v] = TrajectoryError(ctx, c.bones.back(), v);
  }
  Transforms transforms = decompose_internal::FrameMajor(c.bones, nf);
  const int k = options.max_influences;
  SkinWeights weights = SkinWeights::Zeros(nv, k);
  for (int v = 0; v < nv; ++v) {
    weights.joint(v, 0) = static_cast<uint16_t>(c.label[v]);
    weights.weight(v, 0) = 1.0f;
  }
  std::vector<double> vertex_sq;
  report.rmse_init = decompose_internal::SkinnedErrors(ctx, transforms, weights, &vertex_sq, nullptr);
  report.time_init = Seconds(start);

  // 2. Alternation of the weight and transform fits.
  const auto t_alt = std::chrono::steady_clock::now();
  TransformFitOptions topt;
  topt.method = options.method;
  topt.num_threads = options.num_threads;
  topt.runner = pool.get();
  double previous = report.rmse_init;
  int stall = 0;
  int reseeds_left = 2 * nb_target;
  for (int it = 1; it <= options.max_iterations && !report.stopped; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    SkinWeights next;
    for (int attempt = 0;; ++attempt) {
      WeightFitReport wr;
      RIGSOLVE_RETURN_IF_ERROR(decompose_internal::FitWeightsFor(ctx, transforms, weights, &next, &wr));
      // Bones left without weight are re-seeded at the worst-explained vertex's neighbourhood.
      std::vector<double> total(nb_target, 0.0);
      for (int v = 0; v < nv; ++v) {
        for (int i = 0; i < k; ++i) total[next.joint(v, i)] += next.weight(v, i);
      }
      std::vector<int> lost;
      for (int b = 0; b < nb_target; ++b) {
        if (total[b] < 0.5) lost.push_back(b);
      }
      if (lost.empty() || reseeds_left <= 0 || attempt >= 2) break;
      std::vector<int> order(nv);
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return wr.vertex_rmse[a] > wr.vertex_rmse[b]; });
      for (size_t i = 0; i < lost.size() && i < order.size() && reseeds_left > 0; ++i, --reseeds_left) {
        const std::vector<Affine3<double>> t = decompose_internal::NeighbourhoodTransforms(ctx, order[i]);
        for (int f = 0; f < nf; ++f) transforms[f][lost[i]] = t[f];
        ++report.num_reseeded;
      }
    }
    weights = std::move(next);
    TransformFitProblem tp;
    tp.rest = problem.rest;
    tp.weights = &weights;
    tp.frames = problem.frames;
    tp.initial = transforms;
    tp.num_joints = nb_target;
    Transforms fitted;
    TransformFitReport tr;
    RIGSOLVE_RETURN_IF_ERROR(FitTransforms(tp, topt, &fitted, &tr));
    transforms = std::move(fitted);
    const double rmse = tr.rmse_after;
    const bool go_on = notify("alternate", it, rmse, Seconds(t0));
    if (!go_on) report.stopped = true;
    if (previous - rmse <= options.tolerance * previous) {
      if (++stall >= options.patience) break;
    } else {
      stall = 0;
    }
    previous = rmse;
    if (rmse <= 1e-12 * scale) break;
  }
  report.rmse_free = decompose_internal::SkinnedErrors(ctx, transforms, weights, &vertex_sq, &report.max_error);
  report.time_alternate = Seconds(t_alt);

  // Bone rest frames: weighted centroids.
  result->bone_rest.assign(nb_target, Affine3<double>::Identity());
  {
    std::vector<double> wsum(nb_target, 0.0);
    std::vector<Vector3d> psum(nb_target, Vector3d::Zero());
    for (int v = 0; v < nv; ++v) {
      for (int i = 0; i < k; ++i) {
        const double w = weights.weight(v, i);
        wsum[weights.joint(v, i)] += w;
        psum[weights.joint(v, i)] += w * problem.rest->row(v).transpose();
      }
    }
    for (int b = 0; b < nb_target; ++b) {
      if (wsum[b] > 0) result->bone_rest[b].translation() = psum[b] / wsum[b];
    }
  }
  result->weights = std::move(weights);
  result->transforms = std::move(transforms);
  report.rmse = report.rmse_free;

  // 3. The skeleton: a forest of free bones, or the inferred hierarchy re-fitted.
  const auto t_h = std::chrono::steady_clock::now();
  if (options.hierarchy && !report.stopped) {
    RIGSOLVE_RETURN_IF_ERROR(decompose_internal::FitHierarchy(ctx, result));
    report.rmse = report.rmse_hierarchy;
  } else {
    RIGSOLVE_RETURN_IF_ERROR(decompose_internal::FreeSkeleton(ctx, result));
  }
  report.time_hierarchy = Seconds(t_h);
  report.rmse = decompose_internal::SkinnedErrors(ctx, result->transforms, result->weights, &vertex_sq, &report.max_error);
  report.vertex_rmse.resize(nv);
  for (int v = 0; v < nv; ++v) report.vertex_rmse[v] = std::sqrt(vertex_sq[v] / nf);
  {
    std::vector<double> total(nb_target, 0.0);
    for (int v = 0; v < nv; ++v) {
      for (int i = 0; i < k; ++i) total[result->weights.joint(v, i)] += result->weights.weight(v, i);
    }
    report.num_bones_used = static_cast<int>(std::count_if(total.begin(), total.end(), [](double t) { return t > 0; }));
  }
  report.time_total = Seconds(start);
  return Status::Ok();
}

}  // namespace rigsolve
