// Skinning decomposition (see decompose.h): rigid-part clustering, weight/transform alternation, and
// the skeleton inferred from the bones (decompose_hierarchy.cc).
#include "rigsolve/fitting/decompose.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <nanoflann.hpp>

#include "anderson.h"
#include "decompose_internal.h"
#include "weight_fit_common.h"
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

// The `k` nearest rest neighbours of every vertex (excluding itself), by a k-d tree (nanoflann).
std::vector<std::vector<int>> NearestNeighbours(const Points3d& rest, int k) {
  const int n = static_cast<int>(rest.rows());
  std::vector<std::vector<int>> out(n);
  k = std::min(k, n - 1);
  if (k <= 0) return out;
  using Tree = nanoflann::KDTreeEigenMatrixAdaptor<Points3d, 3, nanoflann::metric_L2_Simple>;
  const Tree tree(3, std::cref(rest), 16);
  std::vector<Eigen::Index> index(k + 1);
  std::vector<double> dist(k + 1);
  for (int v = 0; v < n; ++v) {
    const Vector3d p = rest.row(v).transpose();
    const size_t found = tree.index->knnSearch(p.data(), k + 1, index.data(), dist.data());
    for (size_t i = 0; i < found && static_cast<int>(out[v].size()) < k; ++i) {
      if (index[i] != v) out[v].push_back(static_cast<int>(index[i]));
    }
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
    m.linear() = internal::NearestRotation(cov);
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
  std::vector<int> label;                           // V; -1: none yet
  std::vector<double> error;                        // V, Σ_f squared error under its bone
  // Bookkeeping that keeps Assign and Refit incremental: bones whose transforms changed since the last
  // Assign, and bones whose members changed since their last fit.
  std::vector<uint8_t> changed, dirty;
  void MarkAll() { changed.assign(bones.size(), 1); }
};

// Every vertex to the bone whose transforms best explain its trajectory (the lowest index on ties).
// Incremental: a vertex whose bone did not change was already at its best among the unchanged bones,
// so it is compared with the changed ones only; the others scan every bone.
void Assign(const Context& ctx, Clustering* c) {
  const int nb = static_cast<int>(c->bones.size());
  c->changed.resize(nb, 1);
  c->dirty.resize(nb, 0);
  std::vector<int> changed;
  for (int b = 0; b < nb; ++b) {
    if (c->changed[b]) changed.push_back(b);
  }
  std::vector<int> old = c->label;
  ctx.ParallelOverVertices([&](int v) {
    const int l = c->label[v];
    const bool full = l < 0 || l >= nb || c->changed[l];
    int best = full ? -1 : l;
    double best_e = full ? INFINITY : c->error[v];
    auto consider = [&](int b) {
      const double e = TrajectoryError(ctx, c->bones[b], v);
      if (e < best_e || (e == best_e && b < best)) best_e = e, best = b;
    };
    if (full) {
      for (int b = 0; b < nb; ++b) consider(b);
    } else {
      for (int b : changed) consider(b);
    }
    c->label[v] = best;
    c->error[v] = best_e;
  });
  for (size_t v = 0; v < old.size(); ++v) {
    if (old[v] == c->label[v]) continue;
    if (old[v] >= 0 && old[v] < nb) c->dirty[old[v]] = 1;
    c->dirty[c->label[v]] = 1;
  }
  c->changed.assign(nb, 0);
}

std::vector<std::vector<int>> Members(const Clustering& c) {
  std::vector<std::vector<int>> m(c.bones.size());
  for (int v = 0; v < static_cast<int>(c.label.size()); ++v) {
    if (c.label[v] >= 0) m[c.label[v]].push_back(v);
  }
  return m;
}

// Refits the bones whose members changed since their last fit.
void Refit(const Context& ctx, Clustering* c) {
  const std::vector<std::vector<int>> m = Members(*c);
  const int nb = static_cast<int>(c->bones.size());
  c->changed.resize(nb, 1);
  c->dirty.resize(nb, 1);
  ctx.ParallelFor(nb, [&](int b) {
    if (!c->dirty[b] || m[b].empty()) return;
    c->bones[b] = FitRigid(ctx, m[b]);
    c->changed[b] = 1;
  });
  c->dirty.assign(nb, 0);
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
  next.error = c->error;
  next.changed.assign(keep.size(), 0);
  next.dirty.assign(keep.size(), 0);
  for (size_t i = 0; i < keep.size(); ++i) {
    next.changed[i] = c->changed.size() > static_cast<size_t>(keep[i]) && c->changed[keep[i]];
    next.dirty[i] = c->dirty.size() > static_cast<size_t>(keep[i]) && c->dirty[keep[i]];
  }
  for (size_t v = 0; v < c->label.size(); ++v) {
    next.label[v] = remap[c->label[v]];  // -1 for a pruned bone's vertices: a full scan
    if (next.label[v] < 0) next.error[v] = INFINITY;
  }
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


// Merges clusters down to `target`: greedily the pair of clusters sharing a mesh edge (any pair where
// none does) whose union's rigid fit raises the summed trajectory error least. Splitting overshoots
// and merging comes back: a split that cut one rigid part in two costs nothing to undo, while two
// parts a split never separated would stay merged.
void MergeDown(const Context& ctx, int target, Clustering* c) {
  const int nb = static_cast<int>(c->bones.size());
  if (nb <= target) return;
  std::vector<std::vector<int>> m = Members(*c);
  std::vector<std::set<int>> adjacent(nb);
  for (int v = 0; v < ctx.num_vertices; ++v) {
    for (int u : ctx.neighbours[v]) {
      const int a = c->label[v], b = c->label[u];
      if (a != b) adjacent[a].insert(b), adjacent[b].insert(a);
    }
  }
  std::vector<double> own(nb, 0.0);
  for (int v = 0; v < ctx.num_vertices; ++v) own[c->label[v]] += c->error[v];
  // The cost of merging a pair, cached; after a merge only the merged cluster's pairs are re-evaluated.
  struct Candidate {
    double cost = 0;
    std::vector<Affine3<double>> fit;
  };
  std::map<std::pair<int, int>, Candidate> cache;
  auto evaluate = [&](const std::vector<std::pair<int, int>>& pairs) {
    std::vector<Candidate> out(pairs.size());
    ctx.ParallelFor(static_cast<int>(pairs.size()), [&](int i) {
      const auto [a, b] = pairs[i];
      std::vector<int> both = m[a];
      both.insert(both.end(), m[b].begin(), m[b].end());
      out[i].fit = FitRigid(ctx, both);
      double e = 0;
      for (int v : both) e += TrajectoryError(ctx, out[i].fit, v);
      out[i].cost = e - own[a] - own[b];
    });
    for (size_t i = 0; i < pairs.size(); ++i) cache[pairs[i]] = std::move(out[i]);
  };
  std::vector<uint8_t> alive(nb, 1);
  {
    std::vector<std::pair<int, int>> pairs;
    for (int a = 0; a < nb; ++a) {
      for (int b : adjacent[a]) {
        if (a < b) pairs.emplace_back(a, b);
      }
    }
    evaluate(pairs);
  }
  for (int count = nb; count > target; --count) {
    if (cache.empty()) {  // no alive pair touches another: every pair of the alive clusters
      std::vector<std::pair<int, int>> pairs;
      for (int a = 0; a < nb; ++a) {
        for (int b = a + 1; b < nb && alive[a]; ++b) {
          if (alive[b]) pairs.emplace_back(a, b);
        }
      }
      evaluate(pairs);
    }
    auto best = cache.begin();
    for (auto it = cache.begin(); it != cache.end(); ++it) {
      if (it->second.cost < best->second.cost) best = it;
    }
    const auto [a, b] = best->first;
    c->bones[a] = std::move(best->second.fit);
    m[a].insert(m[a].end(), m[b].begin(), m[b].end());
    m[b].clear();
    alive[b] = 0;
    own[a] = 0;
    for (int v : m[a]) {
      c->label[v] = a;
      c->error[v] = TrajectoryError(ctx, c->bones[a], v);
      own[a] += c->error[v];
    }
    for (int x : adjacent[b]) {
      adjacent[x].erase(b);
      if (x != a) adjacent[x].insert(a), adjacent[a].insert(x);
    }
    adjacent[a].erase(b);
    adjacent[a].erase(a);
    adjacent[b].clear();
    for (auto it = cache.begin(); it != cache.end();) {
      const auto [x, y] = it->first;
      it = (x == a || y == a || x == b || y == b) ? cache.erase(it) : std::next(it);
    }
    std::vector<std::pair<int, int>> pairs;
    for (int x : adjacent[a]) pairs.emplace_back(std::min(a, x), std::max(a, x));
    evaluate(pairs);
  }
  // Compact: drop the merged-away bones, relabel.
  std::vector<int> remap(nb, -1);
  std::vector<std::vector<Affine3<double>>> bones;
  for (int i = 0; i < nb; ++i) {
    if (!alive[i]) continue;
    remap[i] = static_cast<int>(bones.size());
    bones.push_back(std::move(c->bones[i]));
  }
  c->bones = std::move(bones);
  for (int& l : c->label) l = remap[l];
}

// The bone that another bone sharing its vertices replaces at the least cost
// Σ_v w_vb² Σ_f |(T_b^f − T_c^f) p_v|² (b's vertices moved by c instead), skipping `excluded`; and that
// other bone c. {-1, -1} when no bone shares vertices with another.
std::pair<int, int> CheapestBone(const Context& ctx, const Transforms& t, const SkinWeights& w,
                                 const std::vector<uint8_t>& excluded) {
  const int nb = static_cast<int>(t[0].size());
  std::vector<std::vector<int>> vertices(nb);
  std::vector<std::vector<uint8_t>> shares(nb, std::vector<uint8_t>(nb, 0));
  for (int v = 0; v < ctx.num_vertices; ++v) {
    for (int i = 0; i < w.influences; ++i) {
      if (!(w.weight(v, i) > 0)) continue;
      vertices[w.joint(v, i)].push_back(v);
      for (int j = 0; j < w.influences; ++j) {
        if (j != i && w.weight(v, j) > 0) shares[w.joint(v, i)][w.joint(v, j)] = 1;
      }
    }
  }
  std::vector<std::pair<double, int>> best(nb, {INFINITY, -1});
  ctx.ParallelFor(nb, [&](int b) {
    if (excluded[b]) return;
    for (int c = 0; c < nb; ++c) {
      if (!shares[b][c]) continue;
      double cost = 0;
      for (int v : vertices[b]) {
        double wb = 0;
        for (int i = 0; i < w.influences; ++i) {
          if (w.joint(v, i) == b) wb += w.weight(v, i);
        }
        const Vector3d p = ctx.rest->row(v).transpose();
        double e = 0;
        for (int f = 0; f < ctx.num_frames; ++f) e += ((t[f][b] * p) - (t[f][c] * p)).squaredNorm();
        cost += wb * wb * e;
      }
      if (cost < best[b].first) best[b] = {cost, c};
    }
  });
  int b = -1;
  for (int i = 0; i < nb; ++i) {
    if (best[i].second >= 0 && (b < 0 || best[i].first < best[b].first)) b = i;
  }
  return b < 0 ? std::make_pair(-1, -1) : std::make_pair(b, best[b].second);
}

// Bone b's weight handed to bone c at every vertex (rows keep their sums).
void HandOver(int b, int c, SkinWeights* w) {
  for (int v = 0; v < w->num_vertices(); ++v) {
    int slot_b = -1, slot_c = -1;
    for (int i = 0; i < w->influences; ++i) {
      if (w->joint(v, i) == b && w->weight(v, i) > 0) slot_b = i;
      if (w->joint(v, i) == c && w->weight(v, i) > 0) slot_c = i;
    }
    if (slot_b < 0) continue;
    if (slot_c < 0) {
      w->joint(v, slot_b) = static_cast<uint16_t>(c);
    } else {
      w->weight(v, slot_c) += w->weight(v, slot_b);
      w->weight(v, slot_b) = 0;
      w->joint(v, slot_b) = 0;
    }
  }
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

std::vector<uint16_t> LocalCandidates(const Context& ctx, const SkinWeights& weights) {
  std::vector<uint16_t> out(static_cast<size_t>(ctx.num_vertices) * kLocalCandidates, kNoCandidate);
  ctx.ParallelOverVertices([&](int v) {
    std::vector<std::pair<double, int>> score;  // (−summed weight, bone)
    auto add = [&](int u) {
      for (int i = 0; i < weights.influences; ++i) {
        const float w = weights.weight(u, i);
        if (!(w > 0)) continue;
        const int b = weights.joint(u, i);
        auto it = std::find_if(score.begin(), score.end(), [&](const auto& s) { return s.second == b; });
        if (it == score.end()) {
          score.emplace_back(-w, b);
        } else {
          it->first -= w;
        }
      }
    };
    add(v);
    for (int u : ctx.neighbours[v]) add(u);
    for (int u : ctx.nearest[v]) add(u);
    std::sort(score.begin(), score.end());
    for (int i = 0; i < kLocalCandidates && i < static_cast<int>(score.size()); ++i) {
      out[static_cast<size_t>(v) * kLocalCandidates + i] = static_cast<uint16_t>(score[i].second);
    }
  });
  return out;
}

Status FitWeightsFor(const Context& ctx, const Transforms& transforms, const SkinWeights& initial, SkinWeights* out,
                     WeightFitReport* report, bool local) {
  const DecomposeOptions& o = *ctx.options;
  WeightFitOptions wopt;
  wopt.method = ctx.method;
  wopt.max_influences = o.max_influences;
  wopt.smoothness = ctx.triangles.empty() ? 0 : o.smoothness;
  wopt.num_threads = o.num_threads;
  wopt.backend = o.backend;
  wopt.runner = ctx.runner;
  wopt.report_rmse_before = false;
  WeightFitProblem wp;
  wp.rest = ctx.rest;
  wp.skinning = transforms;
  wp.frames = ctx.frames;
  if (wopt.smoothness > 0) wp.triangles = ctx.triangles;
  wp.initial = &initial;
  std::vector<uint16_t> candidates;
  if (local) {
    candidates = LocalCandidates(ctx, initial);
    wp.candidates = candidates;
    wp.candidates_per_vertex = kLocalCandidates;
  }
  return FitWeights(wp, wopt, out, report);
}

Eigen::VectorXd PackTransforms(const Transforms& t, double scale) {
  const int nf = static_cast<int>(t.size()), nb = nf > 0 ? static_cast<int>(t[0].size()) : 0;
  Eigen::VectorXd x(12 * static_cast<Eigen::Index>(nf) * nb);
  Eigen::Index i = 0;
  for (int f = 0; f < nf; ++f) {
    for (int b = 0; b < nb; ++b) {
      for (int c = 0; c < 3; ++c) {
        for (int r = 0; r < 3; ++r) x(i++) = t[f][b].linear()(r, c);
      }
      for (int r = 0; r < 3; ++r) x(i++) = t[f][b].translation()(r) / scale;
    }
  }
  return x;
}

Transforms UnpackTransforms(const Eigen::VectorXd& x, int num_frames, int num_bones, double scale) {
  Transforms t(num_frames, std::vector<Affine3<double>>(num_bones, Affine3<double>::Identity()));
  Eigen::Index i = 0;
  for (int f = 0; f < num_frames; ++f) {
    for (int b = 0; b < num_bones; ++b) {
      Matrix3d m;
      for (int c = 0; c < 3; ++c) {
        for (int r = 0; r < 3; ++r) m(r, c) = x(i++);
      }
      t[f][b].linear() = internal::NearestRotation(m);
      for (int r = 0; r < 3; ++r) t[f][b].translation()(r) = x(i++) * scale;
    }
  }
  return t;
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
  if (!(o.init_oversegment >= 1 && o.init_oversegment <= 8)) {
    return InvalidArgument(Prefix() + "init_oversegment must be in [1, 8]");
  }
  if (o.max_bone_swaps < 0) return InvalidArgument(Prefix() + "max_bone_swaps is negative");
  if (o.acceleration_depth < 0 || o.acceleration_depth > 20) {
    return InvalidArgument(Prefix() + "acceleration_depth must be in [0, 20]");
  }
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
  ctx.nearest = NearestNeighbours(*problem.rest, std::min(nv - 1, 8));
  // Rigidity residual of every vertex's neighbourhood: how much its distances to its neighbours change
  // over the frames (0 for a rigidly moving neighbourhood; cheaper than a rigid fit per frame).
  std::vector<double> rigidity(nv);
  ctx.ParallelOverVertices([&](int v) {
    double e = 0;
    for (int u : ctx.neighbours[v]) {
      const double d0 = (problem.rest->row(v) - problem.rest->row(u)).norm();
      for (int f = 0; f < nf; ++f) {
        const double d = (problem.frames[f].row(v) - problem.frames[f].row(u)).norm() - d0;
        e += d * d;
      }
    }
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
  // Split past the bone count (init_oversegment), then merge back down to it.
  const int nc_target = std::min(nv, std::max(nb_target, static_cast<int>(std::lround(options.init_oversegment * nb_target))));
  const int max_splits = 4 * nc_target + 16;
  for (int split = 0; static_cast<int>(c.bones.size()) < nc_target && split < max_splits; ++split) {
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
    c.changed.push_back(1);
    c.dirty.push_back(0);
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
      c.changed[worst] = 1;
    }
    Assign(ctx, &c);
    Refit(ctx, &c);
    Assign(ctx, &c);
    // Pruning only while there are splits to spare; afterwards keep every bone.
    if (split < 3 * nc_target) Prune(ctx, min_size, &c);
    double sum = 0;
    for (double e : c.error) sum += e;
    if (!notify("init", split + 1, std::sqrt(sum / (static_cast<double>(nv) * nf)), Seconds(t0))) {
      report.stopped = true;
      break;
    }
  }
  if (static_cast<int>(c.bones.size()) > nb_target) {
    MergeDown(ctx, nb_target, &c);
    c.MarkAll();
    c.dirty.assign(c.bones.size(), 1);
    Assign(ctx, &c);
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
  topt.backend = options.backend;
  topt.runner = pool.get();
  double previous = report.rmse_init;
  int stall = 0;
  int reseeds_left = 2 * nb_target;
  bool force_full = false;  // price every bone at every vertex in the next weight fit
  // The weight fit from `transforms`, re-seeding bones left without weight at the worst-explained
  // vertices' neighbourhoods (which changes `transforms`; *reseeded tells).
  // Local candidates (LocalCandidates) except every fifth iteration and after a re-seed, when every
  // bone is priced at every vertex so that bones can claim distant vertices.
  auto fit_weights = [&](int it, SkinWeights* next, WeightFitReport* wr, bool* reseeded) -> Status {
    *reseeded = false;
    for (int attempt = 0;; ++attempt) {
      const bool local = attempt == 0 && it % 5 != 1 && !force_full;
      RIGSOLVE_RETURN_IF_ERROR(decompose_internal::FitWeightsFor(ctx, transforms, weights, next, wr, local));
      std::vector<double> total(nb_target, 0.0), dominant(nb_target, 0.0);
      for (int v = 0; v < nv; ++v) {
        for (int i = 0; i < k; ++i) total[next->joint(v, i)] += next->weight(v, i);
        if (next->weight(v, 0) > 0) dominant[next->joint(v, 0)] += 1;  // slot 0 holds the largest weight
      }
      // Lost: less than 5 % of an even share of the vertices in weight or as the largest weight (and
      // under half a vertex's weight for tiny meshes): a bone that explains next to nothing, or only
      // as a minor blend, is worth more re-seeded where the error is.
      std::vector<int> lost;
      const double floor = std::max(0.5, 0.05 * nv / nb_target);
      for (int b = 0; b < nb_target; ++b) {
        if (total[b] < floor || (dominant[b] < floor && nv >= 20 * nb_target)) lost.push_back(b);
      }
      if (lost.empty() || reseeds_left <= 0 || attempt >= 2) return Status::Ok();
      std::vector<int> order(nv);
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return wr->vertex_rmse[a] > wr->vertex_rmse[b]; });
      for (size_t i = 0; i < lost.size() && i < order.size() && reseeds_left > 0; ++i, --reseeds_left) {
        const std::vector<Affine3<double>> t = decompose_internal::NeighbourhoodTransforms(ctx, order[i]);
        for (int f = 0; f < nf; ++f) transforms[f][lost[i]] = t[f];
        ++report.num_reseeded;
        *reseeded = true;
      }
    }
  };
  // The alternation converges linearly; Anderson acceleration extrapolates the transforms from the
  // last few iterations. An extrapolation whose weight fit ends above the last plain iterate's error
  // is dropped (back to that iterate, history cleared), so the error never rises.
  internal::AndersonAccelerator accelerator(options.acceleration_depth);
  Transforms plain;  // the last transform fit's output (before extrapolation)
  bool extrapolated = false;
  // Bone swaps: the alternation can settle with one rigid part covered by two bones and two parts by
  // one (a local minimum no weight or transform step leaves). When progress is slow and the error
  // concentrates in one bone's region, the bone that a neighbour replaces most cheaply hands its
  // weight over and is re-seeded at the worst vertex; kept if the error then falls, else undone.
  struct Backup {
    SkinWeights weights;
    Transforms transforms;
    double rmse = 0;
  } backup;
  int swaps_left = options.max_bone_swaps, trial_end = -1;
  std::vector<uint8_t> swap_tried(nb_target, 0);
  std::vector<double> history;  // RMSE after each iteration
  for (int it = 1; it <= options.max_iterations && !report.stopped; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    SkinWeights next;
    WeightFitReport wr;
    bool reseeded = false;
    RIGSOLVE_RETURN_IF_ERROR(fit_weights(it, &next, &wr, &reseeded));
    if (extrapolated && !reseeded && !(wr.rmse_after < previous)) {
      transforms = plain;
      accelerator.Reset();
      ++report.num_rejected_extrapolations;
      RIGSOLVE_RETURN_IF_ERROR(fit_weights(it, &next, &wr, &reseeded));
    }
    if (reseeded) accelerator.Reset();
    force_full = false;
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
    const double rmse = tr.rmse_after;
    const bool go_on = notify("alternate", it, rmse, Seconds(t0));
    if (!go_on) report.stopped = true;
    bool done = false;
    if (previous - rmse <= options.tolerance * previous) {
      done = ++stall >= options.patience;
    } else {
      stall = 0;
    }
    previous = rmse;
    done |= rmse <= 1e-12 * scale;
    history.push_back(rmse);
    if (it == trial_end || (trial_end > it && (done || report.stopped || it == options.max_iterations))) {
      // The end of a swap's trial: keep it if the error fell by 2 %, else undo it.
      trial_end = -1;
      if (!(rmse < 0.98 * backup.rmse)) {
        weights = std::move(backup.weights);
        fitted = std::move(backup.transforms);
        previous = backup.rmse;
        history.push_back(previous);
        accelerator.Reset();
        extrapolated = false;
        done = false;
      } else {
        ++report.num_bone_swaps;
      }
      stall = 0;
    } else if (trial_end < 0 && swaps_left > 0 && it + 5 <= options.max_iterations && history.size() >= 4 &&
               history[history.size() - 4] - rmse < 0.05 * history[history.size() - 4] && rmse > 1e-12 * scale) {
      // Slow: does the error concentrate in one bone's region (its dominant vertices)?
      std::vector<double> region_sq(nb_target, 0.0);
      std::vector<int> region_n(nb_target, 0);
      for (int v = 0; v < nv; ++v) {
        region_sq[weights.joint(v, 0)] += wr.vertex_rmse[v] * wr.vertex_rmse[v];
        ++region_n[weights.joint(v, 0)];
      }
      int worst = 0;
      for (int b = 1; b < nb_target; ++b) {
        if (region_n[b] > 0 && region_sq[b] / region_n[b] > region_sq[worst] / std::max(region_n[worst], 1)) worst = b;
      }
      const double worst_rms = std::sqrt(region_sq[worst] / std::max(region_n[worst], 1));
      std::vector<uint8_t> excluded = swap_tried;
      excluded[worst] = 1;
      const auto [b, c] = worst_rms > 2 * rmse ? CheapestBone(ctx, fitted, weights, excluded) : std::make_pair(-1, -1);
      if (b >= 0) {
        --swaps_left;
        swap_tried[b] = 1;
        backup = {weights, fitted, rmse};
        int seed_vertex = -1;
        for (int v = 0; v < nv; ++v) {
          if (weights.joint(v, 0) == worst && (seed_vertex < 0 || wr.vertex_rmse[v] > wr.vertex_rmse[seed_vertex])) seed_vertex = v;
        }
        HandOver(b, c, &weights);
        const std::vector<Affine3<double>> t = decompose_internal::NeighbourhoodTransforms(ctx, seed_vertex);
        for (int f = 0; f < nf; ++f) fitted[f][b] = t[f];
        trial_end = it + 5;
        force_full = true;
        accelerator.Reset();
        extrapolated = false;
        stall = 0;
        done = false;
        transforms = std::move(fitted);
        continue;
      }
    }
    if (trial_end > it) done = false;  // a trial runs to its end
    if (done || report.stopped || it == options.max_iterations || options.acceleration_depth == 0) {
      transforms = std::move(fitted);
      if (done) break;
      continue;
    }
    const Eigen::VectorXd x = decompose_internal::PackTransforms(transforms, scale);
    const Eigen::VectorXd gx = decompose_internal::PackTransforms(fitted, scale);
    plain = std::move(fitted);
    transforms = decompose_internal::UnpackTransforms(accelerator.Step(x, gx), nf, nb_target, scale);
    extrapolated = true;
  }
  // A final extrapolation is never left unfitted: the loop ends on a transform fit's output.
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
    // The constrained fit changed the transforms and weights: the final errors are theirs.
    report.rmse = decompose_internal::SkinnedErrors(ctx, result->transforms, result->weights, &vertex_sq, &report.max_error);
  } else {
    // The free bones' skeleton keeps the transforms and weights: rmse_free's errors are final.
    RIGSOLVE_RETURN_IF_ERROR(decompose_internal::FreeSkeleton(ctx, result));
  }
  report.time_hierarchy = Seconds(t_h);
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
