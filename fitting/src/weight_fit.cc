// Weight fitting (see weight_fit.h): validation, the per-vertex LBS and DQS solves, Gauss–Seidel
// smoothing and the report. The QP and the DQS Jacobian are in weight_fit_qp.cc.
#include "rigsolve/fitting/weight_fit.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <chrono>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/lbs.h"
#include "weight_fit_ceres.h"
#include "weight_fit_common.h"

namespace rigsolve {

const char* WeightFitTerminationName(WeightFitTermination t) {
  switch (t) {
    case WeightFitTermination::kConverged: return "converged";
    case WeightFitTermination::kMaxSweeps: return "max_sweeps";
    case WeightFitTermination::kCancelled: return "cancelled";
  }
  return "unknown";
}

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using internal::SimplexQpInfo;
using internal::SolveSimplexQp;

int NonZeroCount(const SkinWeights& w, int v) {
  int n = 0;
  for (int i = 0; i < w.influences; ++i) n += w.weight(v, i) > 0;
  return n;
}

std::string VertexPrefix(int v) { return "FitWeights: vertex " + std::to_string(v) + ": "; }

// The joints vertex v may use (sorted, unique): its candidates (or every joint) and its initial joints,
// less the excluded ones.
void AllowedJoints(const WeightFitProblem& p, const std::vector<uint8_t>& mask, int v, int num_joints,
                   std::vector<int>* out) {
  out->clear();
  if (p.candidates.empty()) {
    for (int j = 0; j < num_joints; ++j) {
      if (mask[j]) out->push_back(j);
    }
    return;
  }
  const int c = p.candidates_per_vertex;
  for (int i = 0; i < c; ++i) {
    const uint16_t j = p.candidates[static_cast<size_t>(v) * c + i];
    if (j != kNoCandidate && j < num_joints && mask[j]) out->push_back(j);
  }
  if (p.initial != nullptr) {
    for (int i = 0; i < p.initial->influences; ++i) {
      const uint16_t j = p.initial->joint(v, i);
      if (p.initial->weight(v, i) > 0 && j < num_joints && mask[j]) out->push_back(j);
    }
  }
  std::sort(out->begin(), out->end());
  out->erase(std::unique(out->begin(), out->end()), out->end());
}

}  // namespace

Status ValidateWeightFit(const WeightFitProblem& p, const WeightFitOptions& o) {
  if (p.rest == nullptr || p.rest->rows() == 0) return InvalidArgument("FitWeights: the rest mesh has no vertices");
  const int v_count = static_cast<int>(p.rest->rows());
  if (const int bad = internal::FirstNonFiniteRow(*p.rest); bad >= 0) {
    return InvalidArgument(VertexPrefix(bad) + "rest position " + internal::PointString(p.rest->row(bad).transpose()) +
                           " is not finite");
  }
  RIGSOLVE_RETURN_IF_ERROR(internal::CheckFrames(p.frames, v_count, "FitWeights"));
  if (p.skinning.size() != p.frames.size()) {
    return InvalidArgument("FitWeights: " + std::to_string(p.skinning.size()) + " frames of skinning matrices for " +
                           std::to_string(p.frames.size()) + " observed frames");
  }
  const size_t j_count = p.skinning[0].size();
  if (j_count == 0 || j_count > 65535) {
    return InvalidArgument("FitWeights: frame 0 has " + std::to_string(j_count) +
                           " skinning matrices; expected 1 .. 65535");
  }
  for (size_t f = 0; f < p.skinning.size(); ++f) {
    if (p.skinning[f].size() != j_count) {
      return InvalidArgument("FitWeights: frame " + std::to_string(f) + " has " + std::to_string(p.skinning[f].size()) +
                             " skinning matrices; frame 0 has " + std::to_string(j_count));
    }
    for (size_t j = 0; j < j_count; ++j) {
      if (!p.skinning[f][j].matrix().allFinite()) {
        return InvalidArgument("FitWeights: frame " + std::to_string(f) + ": skinning matrix " + std::to_string(j) +
                               " is not finite");
      }
    }
  }
  const int nj = static_cast<int>(j_count);
  RIGSOLVE_RETURN_IF_ERROR(internal::CheckConfidence(p.confidence, v_count, "FitWeights"));
  if (p.triangles.size() % 3 != 0) {
    return InvalidArgument("FitWeights: " + std::to_string(p.triangles.size()) +
                           " triangle indices is not a multiple of 3");
  }
  for (size_t i = 0; i < p.triangles.size(); ++i) {
    if (p.triangles[i] >= static_cast<uint32_t>(v_count)) {
      return InvalidArgument("FitWeights: triangle " + std::to_string(i / 3) + " has vertex index " +
                             std::to_string(p.triangles[i]) + "; the mesh has " + std::to_string(v_count) + " vertices");
    }
  }
  // Options.
  if (o.method != SkinningMethod::kLbs && o.method != SkinningMethod::kDqs) {
    return InvalidArgument(std::string("FitWeights: method ") + SkinningMethodName(o.method) +
                           " is not supported (lbs or dqs)");
  }
  const int k = o.max_influences;
  if (k < 1 || k > kMaxJobInfluences) {
    return InvalidArgument("FitWeights: max_influences is " + std::to_string(k) + "; expected 1 .. " +
                           std::to_string(kMaxJobInfluences));
  }
  if (o.num_candidates < 0 || (o.num_candidates > 0 && o.num_candidates < k)) {
    return InvalidArgument("FitWeights: num_candidates is " + std::to_string(o.num_candidates) +
                           "; expected 0 (2 x max_influences) or >= max_influences");
  }
  if (!std::isfinite(o.smoothness) || o.smoothness < 0) {
    return InvalidArgument("FitWeights: smoothness " + std::to_string(o.smoothness) + " is not a finite value >= 0");
  }
  if (!std::isfinite(o.sweep_tolerance) || o.sweep_tolerance < 0) {
    return InvalidArgument("FitWeights: sweep_tolerance is not a finite value >= 0");
  }
  if (o.max_sweeps < 1) return InvalidArgument("FitWeights: max_sweeps is " + std::to_string(o.max_sweeps) + "; expected >= 1");
  if (o.max_dqs_iterations < 1) {
    return InvalidArgument("FitWeights: max_dqs_iterations is " + std::to_string(o.max_dqs_iterations) + "; expected >= 1");
  }
  if (o.max_ceres_iterations < 1) {
    return InvalidArgument("FitWeights: max_ceres_iterations is " + std::to_string(o.max_ceres_iterations) +
                           "; expected >= 1");
  }
  if (o.backend != FitBackend::kBuiltin && o.backend != FitBackend::kCeres) {
    return InvalidArgument("FitWeights: backend is not builtin or ceres");
  }
  if (o.num_threads < 1) return InvalidArgument("FitWeights: num_threads is " + std::to_string(o.num_threads) + "; expected >= 1");
  // Joints, weights, locks, candidates.
  std::vector<uint8_t> mask(nj, 1);
  if (!p.joint_mask.empty()) {
    if (static_cast<int>(p.joint_mask.size()) != nj) {
      return InvalidArgument("FitWeights: joint_mask has " + std::to_string(p.joint_mask.size()) + " entries for " +
                             std::to_string(nj) + " joints");
    }
    for (int j = 0; j < nj; ++j) mask[j] = p.joint_mask[j] != 0;
    if (std::none_of(mask.begin(), mask.end(), [](uint8_t m) { return m != 0; })) {
      return InvalidArgument("FitWeights: joint_mask excludes every joint");
    }
  }
  if (p.initial != nullptr) {
    if (p.initial->num_vertices() != v_count) {
      return InvalidArgument("FitWeights: initial weights have " + std::to_string(p.initial->num_vertices()) +
                             " vertices; the rest mesh has " + std::to_string(v_count));
    }
    Status s = p.initial->Validate(nj);
    if (!s.ok()) return InvalidArgument(s.WithContext("FitWeights: initial weights").message());
  }
  if (!p.locked.empty()) {
    if (static_cast<int>(p.locked.size()) != v_count) {
      return InvalidArgument("FitWeights: locked has " + std::to_string(p.locked.size()) + " entries for " +
                             std::to_string(v_count) + " vertices");
    }
    for (int v = 0; v < v_count; ++v) {
      if (!p.locked[v]) continue;
      if (p.initial == nullptr) return InvalidArgument(VertexPrefix(v) + "locked, but no initial weights are given");
      const int nz = NonZeroCount(*p.initial, v);
      if (nz == 0) return InvalidArgument(VertexPrefix(v) + "locked with all-zero initial weights");
      if (nz > k) {
        return InvalidArgument(VertexPrefix(v) + "locked with " + std::to_string(nz) +
                               " non-zero weights, more than max_influences (" + std::to_string(k) + ")");
      }
    }
  }
  if (!p.candidates.empty() || p.candidates_per_vertex != 0) {
    const int c = p.candidates_per_vertex;
    if (c < 1 || p.candidates.size() != static_cast<size_t>(v_count) * c) {
      return InvalidArgument("FitWeights: candidates has " + std::to_string(p.candidates.size()) +
                             " entries; expected vertices (" + std::to_string(v_count) + ") x candidates_per_vertex (" +
                             std::to_string(c) + ")");
    }
    std::vector<int> allowed;
    for (int v = 0; v < v_count; ++v) {
      for (int i = 0; i < c; ++i) {
        const uint16_t j = p.candidates[static_cast<size_t>(v) * c + i];
        if (j != kNoCandidate && j >= nj) {
          return InvalidArgument(VertexPrefix(v) + "candidate joint " + std::to_string(j) + " is not below the joint count (" +
                                 std::to_string(nj) + ")");
        }
      }
      if (!p.locked.empty() && p.locked[v]) continue;
      AllowedJoints(p, mask, v, nj, &allowed);
      if (allowed.empty()) return InvalidArgument(VertexPrefix(v) + "no candidate joint is left after the exclusions");
    }
  }
  return Status::Ok();
}

namespace {

// Everything a per-vertex solve reads (shared, read-only during a pass) and the state it writes (its own
// vertex's rows only).
struct Fit {
  const WeightFitProblem* p = nullptr;
  const WeightFitOptions* o = nullptr;
  int nv = 0, nf = 0, nj = 0, k = 0, m = 0;
  double data_scale = 1;  // 1 / (F s²)
  std::vector<uint8_t> mask;
  std::vector<JointRigidStretch<double>> splits;  // F x J, DQS only
  std::vector<int> adj_begin, adj;                // CSR neighbours (smoothing only)
  // State: V x k joints and weights (double), count per vertex.
  std::vector<uint16_t> joints;
  std::vector<double> weights;
  std::vector<uint8_t> counts;
  std::vector<uint8_t> locked;
  // Per-vertex statistics (summed serially afterwards).
  std::vector<int> iterations;
  std::vector<uint8_t> degenerate, pruned;
  std::vector<double> rigid_error;  // best single joint's Σ_f |M_j p − o|², first pass
  // Ceres backend: solves per termination (converged, no convergence, other) and the last BriefReport.
  std::vector<std::array<int, 3>> ceres_ends;
  std::vector<std::string> ceres_brief;
  double lambda = 0;

  double Confidence(int v) const { return p->confidence.empty() ? 1.0 : p->confidence[v]; }
  double Alpha(int v) const { return Confidence(v) * data_scale; }
  int Degree(int v) const { return adj_begin.empty() ? 0 : adj_begin[v + 1] - adj_begin[v]; }
  double StateWeight(int v, int joint) const {
    for (int i = 0; i < counts[v]; ++i) {
      if (joints[static_cast<size_t>(v) * k + i] == joint) return weights[static_cast<size_t>(v) * k + i];
    }
    return 0;
  }
};

// Per-thread scratch (reused across vertices; its contents never carry from one vertex to the next).
struct Workspace {
  std::vector<int> allowed;      // joints vertex v may use
  MatrixXd traj;                 // 3F x |allowed|: column a = (M_{allowed[a]}^f p) over frames
  VectorXd obs;                  // 3F
  std::vector<double> wbar;      // J: the neighbours' mean weights (zero outside their support)
  std::vector<int> wbar_touched;
  std::vector<double> rank_cost;
  std::vector<int> order;
  std::vector<JointRigidStretch<double>> local_splits;
};

Workspace& ThreadWorkspace() {
  thread_local Workspace ws;
  return ws;
}

void BuildTrajectories(const Fit& fit, int v, Workspace& ws) {
  const int na = static_cast<int>(ws.allowed.size());
  ws.traj.resize(3 * fit.nf, na);
  ws.obs.resize(3 * fit.nf);
  const Eigen::Vector3d p = fit.p->rest->row(v).transpose();
  for (int f = 0; f < fit.nf; ++f) {
    ws.obs.segment<3>(3 * f) = fit.p->frames[f].row(v).transpose();
    const std::vector<Affine3<double>>& m = fit.p->skinning[f];
    for (int a = 0; a < na; ++a) ws.traj.block<3, 1>(3 * f, a) = m[ws.allowed[a]] * p;
  }
}

// w̄ over the joints from the neighbours' current weights (all zero without smoothing: nothing carries
// over from the thread's previous vertex); returns the degree.
int BuildPrior(const Fit& fit, int v, bool smooth, Workspace& ws) {
  for (int j : ws.wbar_touched) ws.wbar[j] = 0;
  ws.wbar_touched.clear();
  ws.wbar.resize(fit.nj, 0.0);
  const int d = smooth ? fit.Degree(v) : 0;
  if (d == 0) return 0;
  for (int e = fit.adj_begin[v]; e < fit.adj_begin[v + 1]; ++e) {
    const int u = fit.adj[e];
    for (int i = 0; i < fit.counts[u]; ++i) {
      const int j = fit.joints[static_cast<size_t>(u) * fit.k + i];
      if (ws.wbar[j] == 0) ws.wbar_touched.push_back(j);
      ws.wbar[j] += fit.weights[static_cast<size_t>(u) * fit.k + i] / d;
    }
  }
  std::sort(ws.wbar_touched.begin(), ws.wbar_touched.end());  // a fixed order for the sums below
  return d;
}

double PriorWeight(const Workspace& ws, int j) { return j < static_cast<int>(ws.wbar.size()) ? ws.wbar[j] : 0.0; }

// Orders the allowed joints by how well each alone (plus the prior) explains the vertex; returns the best
// single joint's raw squared error over the frames.
double RankSingles(const Fit& fit, double alpha, double rho, bool prior, Workspace& ws) {
  const int na = static_cast<int>(ws.allowed.size());
  ws.rank_cost.resize(na);
  double best_raw = INFINITY;
  for (int a = 0; a < na; ++a) {
    const double raw = (ws.traj.col(a) - ws.obs).squaredNorm();
    best_raw = std::min(best_raw, raw);
    double c = alpha * raw;
    if (prior) c += rho * (1 - 2 * PriorWeight(ws, ws.allowed[a]));
    if (alpha == 0 && rho == 0) c = raw;
    ws.rank_cost[a] = c;
  }
  ws.order.resize(na);
  std::iota(ws.order.begin(), ws.order.end(), 0);
  std::stable_sort(ws.order.begin(), ws.order.end(), [&](int a, int b) { return ws.rank_cost[a] < ws.rank_cost[b]; });
  (void)fit;
  return best_raw;
}

// The candidate set (indices into ws.allowed): the m best singles plus the current support, with start
// weights from the current state (or `initial` in the first pass).
void StartSet(const Fit& fit, int v, bool first_pass, const Workspace& ws, std::vector<int>* set, VectorXd* start) {
  set->clear();
  std::vector<double> start_w;
  auto index_of = [&](int joint) {
    auto it = std::lower_bound(ws.allowed.begin(), ws.allowed.end(), joint);
    return it != ws.allowed.end() && *it == joint ? static_cast<int>(it - ws.allowed.begin()) : -1;
  };
  auto add = [&](int a, double w) {
    for (size_t i = 0; i < set->size(); ++i) {
      if ((*set)[i] == a) {
        start_w[i] += w;
        return;
      }
    }
    set->push_back(a);
    start_w.push_back(w);
  };
  if (first_pass) {
    if (fit.p->initial != nullptr) {
      const SkinWeights& in = *fit.p->initial;
      for (int i = 0; i < in.influences; ++i) {
        if (in.weight(v, i) <= 0) continue;
        const int a = index_of(in.joint(v, i));
        if (a >= 0) add(a, in.weight(v, i));
      }
    }
  } else {
    for (int i = 0; i < fit.counts[v]; ++i) {
      const int a = index_of(fit.joints[static_cast<size_t>(v) * fit.k + i]);
      if (a >= 0) add(a, fit.weights[static_cast<size_t>(v) * fit.k + i]);
    }
  }
  double sum = 0;
  for (double w : start_w) sum += w;
  const bool has_start = sum > 0;
  const int m = std::min<int>(fit.m, static_cast<int>(ws.allowed.size()));
  for (int r = 0; r < m; ++r) add(ws.order[r], 0.0);
  start->resize(static_cast<Eigen::Index>(set->size()));
  for (size_t i = 0; i < set->size(); ++i) (*start)(i) = has_start ? start_w[i] / sum : 0.0;
  if (!has_start) start->resize(0);  // SolveSimplexQp starts at the best vertex
}

// H = α T_Sᵀ T_S + ρ I, g = α T_Sᵀ o + ρ w̄_S over the set S (indices into ws.allowed).
void LbsNormalEquations(double alpha, double rho, const std::vector<int>& set, const Workspace& ws, MatrixXd* h,
                        VectorXd* g) {
  const int n = static_cast<int>(set.size());
  MatrixXd ts(ws.traj.rows(), n);
  for (int i = 0; i < n; ++i) ts.col(i) = ws.traj.col(set[i]);
  *h = alpha * (ts.transpose() * ts);
  *g = alpha * (ts.transpose() * ws.obs);
  for (int i = 0; i < n; ++i) {
    (*h)(i, i) += rho;
    (*g)(i) += rho * PriorWeight(ws, ws.allowed[set[i]]);
  }
}

double QpCost(const MatrixXd& h, const VectorXd& g, const VectorXd& w) { return 0.5 * w.dot(h * w) - g.dot(w); }

// Keeps at most k non-zero weights of the QP (h, g) at w: the k largest, re-solved, then single swaps with
// the dropped ones while one lowers the cost. Returns whether pruning was needed.
template <typename SolveOn>
bool PruneToK(int k, VectorXd* w, const SolveOn& solve_on, int* iterations) {
  std::vector<int> support;
  for (int i = 0; i < w->size(); ++i) {
    if ((*w)(i) > 0) support.push_back(i);
  }
  if (static_cast<int>(support.size()) <= k) return false;
  std::stable_sort(support.begin(), support.end(), [&](int a, int b) { return (*w)(a) > (*w)(b); });
  std::vector<int> kept(support.begin(), support.begin() + k), dropped(support.begin() + k, support.end());
  VectorXd best;
  double best_cost = solve_on(kept, *w, &best, iterations);
  for (int pass = 0; pass < 2 * k; ++pass) {
    bool improved = false;
    for (int a = k - 1; a >= 0 && !improved; --a) {
      for (size_t b = 0; b < dropped.size() && !improved; ++b) {
        std::vector<int> trial = kept;
        trial[a] = dropped[b];
        VectorXd w_trial;
        const double c = solve_on(trial, *w, &w_trial, iterations);
        if (c < best_cost - 1e-12 * std::abs(best_cost) - 1e-300) {
          std::swap(kept[a], dropped[b]);
          best = w_trial;
          best_cost = c;
          improved = true;
        }
      }
    }
    if (!improved) break;
  }
  *w = best;
  return true;
}

// Writes the vertex's new state from weights over `set` (indices into ws.allowed), largest first.
void WriteState(Fit& fit, int v, const std::vector<int>& set, const VectorXd& w, const Workspace& ws) {
  std::vector<std::pair<double, int>> nz;
  for (size_t i = 0; i < set.size(); ++i) {
    if (w(i) > 0) nz.emplace_back(w(i), ws.allowed[set[i]]);
  }
  std::stable_sort(nz.begin(), nz.end(), [](const auto& a, const auto& b) {
    return a.first > b.first || (a.first == b.first && a.second < b.second);
  });
  if (static_cast<int>(nz.size()) > fit.k) nz.resize(fit.k);
  double sum = 0;
  for (const auto& e : nz) sum += e.first;
  const size_t base = static_cast<size_t>(v) * fit.k;
  fit.counts[v] = static_cast<uint8_t>(nz.size());
  for (int i = 0; i < fit.k; ++i) {
    fit.joints[base + i] = i < static_cast<int>(nz.size()) ? static_cast<uint16_t>(nz[i].second) : 0;
    fit.weights[base + i] = i < static_cast<int>(nz.size()) ? nz[i].first / sum : 0.0;
  }
}

// What both solves start from: vertex v's allowed joints, trajectories, prior and weights of its terms,
// with the allowed joints ranked; returns the best single joint's raw error.
struct VertexTerms {
  double alpha = 0, rho = 0;  // data and smoothness weights
  bool prior = false;
};
double PrepareVertex(const Fit& fit, int v, bool smooth, Workspace& ws, VertexTerms* terms) {
  AllowedJoints(*fit.p, fit.mask, v, fit.nj, &ws.allowed);
  BuildTrajectories(fit, v, ws);
  terms->alpha = fit.Alpha(v);
  const int degree = BuildPrior(fit, v, smooth, ws);
  terms->rho = fit.lambda * degree;
  terms->prior = degree > 0;
  return RankSingles(fit, terms->alpha, terms->rho, terms->prior, ws);
}

void SolveLbsVertex(Fit& fit, int v, bool first_pass, bool smooth) {
  Workspace& ws = ThreadWorkspace();
  VertexTerms terms;
  const double raw = PrepareVertex(fit, v, smooth, ws, &terms);
  const double alpha = terms.alpha, rho = terms.rho;
  if (first_pass) fit.rigid_error[v] = raw;
  std::vector<int> set;
  VectorXd w;
  StartSet(fit, v, first_pass, ws, &set, &w);
  MatrixXd h;
  VectorXd g;
  int iterations = 0;
  bool degenerate = alpha == 0 && rho == 0;
  const int na = static_cast<int>(ws.allowed.size());
  for (int round = 0;; ++round) {
    LbsNormalEquations(alpha, rho, set, ws, &h, &g);
    const SimplexQpInfo info = SolveSimplexQp(h, g, &w);
    iterations += info.iterations;
    if (round == 8 || static_cast<int>(set.size()) == na) {
      degenerate |= info.degenerate || info.capped;
      break;
    }
    // Pricing: the multipliers of the joints outside the set, α t_jᵀ r − ρ w̄_j − ν.
    VectorXd r = -ws.obs;
    for (size_t i = 0; i < set.size(); ++i) r += ws.traj.col(set[i]) * w(i);
    const VectorXd grad = h * w - g;
    double nu = 0;
    int nfree = 0;
    for (int i = 0; i < w.size(); ++i) {
      if (w(i) > 0) {
        nu += grad(i);
        ++nfree;
      }
    }
    nu /= std::max(nfree, 1);
    const double tol = 1e-12 * std::max(h.diagonal().maxCoeff(), 1e-300);
    std::vector<std::pair<double, int>> violators;
    std::vector<uint8_t> in_set(na, 0);
    for (int a : set) in_set[a] = 1;
    for (int a = 0; a < na; ++a) {
      if (in_set[a]) continue;
      const double lambda = alpha * ws.traj.col(a).dot(r) - rho * PriorWeight(ws, ws.allowed[a]) - nu;
      if (lambda < -tol) violators.emplace_back(lambda, a);
    }
    if (violators.empty()) {
      degenerate |= info.degenerate || info.capped;
      break;
    }
    std::stable_sort(violators.begin(), violators.end());
    const size_t add = std::min<size_t>(violators.size(), 4);
    VectorXd w_ext = VectorXd::Zero(static_cast<Eigen::Index>(set.size() + add));
    w_ext.head(w.size()) = w;
    for (size_t i = 0; i < add; ++i) set.push_back(violators[i].second);
    w = w_ext;
  }
  auto solve_on = [&](const std::vector<int>& sub, const VectorXd& from, VectorXd* out, int* its) {
    const int n = static_cast<int>(sub.size());
    MatrixXd hs(n, n);
    VectorXd gs(n), ws_start(n);
    for (int a = 0; a < n; ++a) {
      gs(a) = g(sub[a]);
      ws_start(a) = from(sub[a]);
      for (int b = 0; b < n; ++b) hs(a, b) = h(sub[a], sub[b]);
    }
    const double s = ws_start.sum();
    if (s > 0) ws_start /= s;
    const SimplexQpInfo info = SolveSimplexQp(hs, gs, &ws_start);
    *its += info.iterations;
    out->setZero(from.size());
    for (int a = 0; a < n; ++a) (*out)(sub[a]) = ws_start(a);
    return QpCost(h, g, *out);
  };
  if (PruneToK(fit.k, &w, solve_on, &iterations)) fit.pruned[v] = 1;
  fit.iterations[v] += iterations;
  fit.degenerate[v] = degenerate;
  WriteState(fit, v, set, w, ws);
}

// E(w) = α Σ_f |DQS_f(w) p − o_f|² + ρ |w − w̄|² over the set; residuals and Jacobian (3F x n) filled.
double DqsEvaluate(const Fit& fit, int v, const std::vector<int>& set, const VectorXd& w, double alpha, double rho,
                   Workspace& ws, VectorXd* r, MatrixXd* jac, bool* ok) {
  const int n = static_cast<int>(set.size());
  r->resize(3 * fit.nf);
  jac->resize(3 * fit.nf, n);
  ws.local_splits.resize(n);
  const Eigen::Vector3d p = fit.p->rest->row(v).transpose();
  Eigen::Vector3d point;
  Eigen::Matrix<double, 3, Eigen::Dynamic> jf(3, n);
  *ok = true;
  for (int f = 0; f < fit.nf; ++f) {
    for (int i = 0; i < n; ++i) ws.local_splits[i] = fit.splits[static_cast<size_t>(f) * fit.nj + ws.allowed[set[i]]];
    *ok &= internal::DqsPointAndJacobian(ws.local_splits, w.data(), p, &point, &jf);
    r->segment<3>(3 * f) = point - ws.obs.segment<3>(3 * f);
    jac->middleRows<3>(3 * f) = jf;
  }
  double e = alpha * r->squaredNorm();
  for (int i = 0; i < n; ++i) {
    const double d = w(i) - PriorWeight(ws, ws.allowed[set[i]]);
    e += rho * d * d;
  }
  return e;
}

// Levenberg–Marquardt over the simplex on `set` from w (feasible); returns false on a degenerate blend.
// *cost (optional) gets E at the final w.
bool DqsLm(const Fit& fit, int v, const std::vector<int>& set, double alpha, double rho, Workspace& ws, VectorXd* w,
           int* iterations, bool* capped, double* cost = nullptr) {
  VectorXd r, r_new;
  MatrixXd jac, jac_new;
  bool ok = true, ok_new = true;
  double e = DqsEvaluate(fit, v, set, *w, alpha, rho, ws, &r, &jac, &ok);
  const int n = static_cast<int>(set.size());
  VectorXd wbar(n);
  for (int i = 0; i < n; ++i) wbar(i) = PriorWeight(ws, ws.allowed[set[i]]);
  double mu = -1;
  *capped = true;
  for (int it = 0; it < fit.o->max_dqs_iterations; ++it) {
    const MatrixXd jtj = alpha * (jac.transpose() * jac);
    const double dmax = std::max(jtj.diagonal().maxCoeff() + rho, 1e-300);
    if (mu < 0) mu = 1e-6 * dmax;
    MatrixXd h = jtj;
    h.diagonal().array() += rho + mu;
    const VectorXd g = alpha * (jac.transpose() * (jac * *w - r)) + rho * wbar + mu * *w;
    VectorXd w_new = *w;
    const SimplexQpInfo info = SolveSimplexQp(h, g, &w_new);
    ++*iterations;
    (void)info;
    const double step = (w_new - *w).cwiseAbs().maxCoeff();
    if (step < 1e-13) {
      *capped = false;
      break;
    }
    const double e_new = DqsEvaluate(fit, v, set, w_new, alpha, rho, ws, &r_new, &jac_new, &ok_new);
    if (e_new < e) {
      *w = w_new;
      std::swap(r, r_new);
      std::swap(jac, jac_new);
      ok = ok_new;
      const double decrease = e - e_new;
      e = e_new;
      mu = std::max(mu / 4, 1e-15 * dmax);
      if (step < 1e-11 || decrease <= 1e-16 * e_new) {
        *capped = false;
        break;
      }
    } else {
      mu *= 8;
      if (mu > 1e10 * dmax) {
        *capped = false;  // no descent left at this precision
        break;
      }
    }
  }
  if (cost != nullptr) *cost = e;
  return ok;
}

void SolveDqsVertex(Fit& fit, int v, bool smooth) {
  Workspace& ws = ThreadWorkspace();
  VertexTerms terms;
  PrepareVertex(fit, v, smooth, ws, &terms);
  const double alpha = terms.alpha, rho = terms.rho;
  if (alpha == 0 && rho == 0) return;  // nothing to fit: keeps the LBS pass's answer (counted there)
  std::vector<int> set;
  VectorXd w;
  StartSet(fit, v, /*first_pass=*/false, ws, &set, &w);
  if (w.size() == 0) return;
  int iterations = 0;
  bool capped = false;
  double cost = 0;
  bool ok = DqsLm(fit, v, set, alpha, rho, ws, &w, &iterations, &capped, &cost);
  // The DQS error is not convex in the weights: LM from the LBS answer can settle above the given
  // weights' error. A second start from `initial` (its joints added to the set); the lower end wins.
  // In the DQS pass only: a smoothing sweep starts from the current answer, which already beat
  // `initial` there (repeating the start every sweep was a second LM solve per vertex and sweep).
  if (fit.p->initial != nullptr && !smooth) {
    std::vector<int> set2 = set;
    VectorXd w2 = VectorXd::Zero(static_cast<Eigen::Index>(set.size()));
    double total = 0;
    for (int i = 0; i < fit.p->initial->influences; ++i) {
      const float wi = fit.p->initial->weight(v, i);
      const auto it = std::lower_bound(ws.allowed.begin(), ws.allowed.end(), static_cast<int>(fit.p->initial->joint(v, i)));
      if (!(wi > 0) || it == ws.allowed.end() || *it != fit.p->initial->joint(v, i)) continue;
      const int a = static_cast<int>(it - ws.allowed.begin());
      auto pos = std::find(set2.begin(), set2.end(), a);
      if (pos == set2.end()) {
        set2.push_back(a);
        w2.conservativeResize(w2.size() + 1);
        w2(w2.size() - 1) = 0;
        pos = set2.end() - 1;
      }
      w2(pos - set2.begin()) += wi;
      total += wi;
    }
    if (total > 0) {
      w2 /= total;
      int its2 = 0;
      bool capped2 = false;
      double cost2 = 0;
      const bool ok2 = DqsLm(fit, v, set2, alpha, rho, ws, &w2, &its2, &capped2, &cost2);
      iterations += its2;
      if (cost2 < cost) {
        set = std::move(set2);
        w = std::move(w2);
        ok = ok2;
        capped = capped2;
      }
    }
  }
  int nz = 0;
  for (int i = 0; i < w.size(); ++i) nz += w(i) > 0;
  if (nz > fit.k) {
    fit.pruned[v] = 1;
    std::vector<int> order(w.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return w(a) > w(b); });
    std::vector<int> sub;
    VectorXd ws_start(fit.k);
    for (int i = 0; i < fit.k; ++i) {
      sub.push_back(set[order[i]]);
      ws_start(i) = w(order[i]);
    }
    ws_start /= ws_start.sum();
    set = sub;
    w = ws_start;
    ok &= DqsLm(fit, v, set, alpha, rho, ws, &w, &iterations, &capped);
  }
  fit.iterations[v] += iterations;
  if (!ok || capped) fit.degenerate[v] = 1;
  WriteState(fit, v, set, w, ws);
}

// Ceres backend: weights this small at the end are zero (SimplexManifold approaches zero only linearly).
constexpr double kCeresZeroWeight = 1e-9;

// Ceres backend: solves vertex v's terms over `set` (indices into ws.allowed) from `start`, records the
// termination; returns the row and whether the solve ended other than converged.
bool CeresSolveOn(Fit& fit, int v, bool dqs, const VertexTerms& terms, const Workspace& ws,
                  const std::vector<int>& set, const VectorXd& start, VectorXd* w) {
  const int n = static_cast<int>(set.size());
  std::vector<int> joints(n);
  VectorXd wbar(n);
  for (int i = 0; i < n; ++i) {
    joints[i] = ws.allowed[set[i]];
    wbar(i) = PriorWeight(ws, joints[i]);
  }
  const Eigen::Vector3d p = fit.p->rest->row(v).transpose();
  const std::span<const double> obs(ws.obs.data(), static_cast<size_t>(ws.obs.size()));
  const internal::SubsetResidual data = [&](std::span<const int> positions) {
    std::vector<int> sub(positions.size());
    for (size_t i = 0; i < positions.size(); ++i) sub[i] = joints[positions[i]];
    Result<WeightVertexResidual> r = dqs ? WeightVertexResidual::Dqs(fit.splits, fit.nj, sub, p, obs, terms.alpha)
                                         : WeightVertexResidual::Lbs(fit.p->skinning, sub, p, obs, terms.alpha);
    assert(r.ok());  // allowed joints, 3F observed values: validated inputs
    return std::move(*r);
  };
  const internal::CeresVertexResult r =
      internal::SolveVertexOnCeres(data, start, terms.rho, wbar, fit.o->max_ceres_iterations);
  *w = r.w;
  for (int i = 0; i < n; ++i) {
    if ((*w)(i) < kCeresZeroWeight) (*w)(i) = 0;
  }
  fit.iterations[v] += r.iterations;
  if (r.brief.empty()) return false;  // one weight: nothing solved
  const int end = r.termination == ceres::CONVERGENCE ? 0 : r.termination == ceres::NO_CONVERGENCE ? 1 : 2;
  ++fit.ceres_ends[v][end];
  fit.ceres_brief[v] = r.brief;
  return end != 0;
}

// Ceres backend, smoothing: the neighbours' joints (allowed ones) join the set at weight zero. The
// built-in solver reaches them by pricing; here the prior's pull towards them needs them in the set.
void AddNeighbourJoints(const Workspace& ws, std::vector<int>* set, VectorXd* w) {
  for (int j : ws.wbar_touched) {
    const auto it = std::lower_bound(ws.allowed.begin(), ws.allowed.end(), j);
    if (it == ws.allowed.end() || *it != j) continue;
    const int a = static_cast<int>(it - ws.allowed.begin());
    if (std::find(set->begin(), set->end(), a) != set->end()) continue;
    set->push_back(a);
    w->conservativeResize(w->size() + 1);
    (*w)(w->size() - 1) = 0;
  }
}

// The Ceres backend's solve of vertex v (WeightFitOptions::backend): the built-in start set, a Ceres solve
// on the simplex, then at most k weights (the k largest, solved again).
void SolveCeresVertex(Fit& fit, int v, bool first_pass, bool smooth, bool dqs) {
  Workspace& ws = ThreadWorkspace();
  VertexTerms terms;
  const double raw = PrepareVertex(fit, v, smooth, ws, &terms);
  if (terms.alpha == 0 && terms.rho == 0) {  // nothing to fit: the built-in rule (initial row or best joint)
    if (first_pass) SolveLbsVertex(fit, v, first_pass, smooth);
    return;
  }
  if (first_pass) fit.rigid_error[v] = raw;
  std::vector<int> set;
  VectorXd w;
  StartSet(fit, v, first_pass, ws, &set, &w);
  if (w.size() != static_cast<Eigen::Index>(set.size())) w = VectorXd::Constant(set.size(), 1.0 / set.size());
  if (smooth) AddNeighbourJoints(ws, &set, &w);
  const int n = static_cast<int>(set.size());
  bool bad = CeresSolveOn(fit, v, dqs, terms, ws, set, w, &w);
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return w(a) > w(b); });
  if (n > fit.k && w(order[fit.k]) > 0) {
    fit.pruned[v] = 1;
    std::vector<int> kept(fit.k);
    VectorXd kept_start(fit.k);
    for (int i = 0; i < fit.k; ++i) {
      kept[i] = set[order[i]];
      kept_start(i) = w(order[i]);
    }
    kept_start /= kept_start.sum();
    bad |= CeresSolveOn(fit, v, dqs, terms, ws, kept, kept_start, &w);
    set = std::move(kept);
  }
  if (dqs) {
    fit.degenerate[v] |= bad;
  } else {
    fit.degenerate[v] = bad;
  }
  WriteState(fit, v, set, w, ws);
}

// CSR adjacency of the triangles' edges (unique, sorted).
void BuildAdjacency(std::span<const uint32_t> tris, int nv, std::vector<int>* begin, std::vector<int>* adj) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(tris.size() * 2);
  for (size_t t = 0; t + 2 < tris.size(); t += 3) {
    for (int e = 0; e < 3; ++e) {
      const int a = static_cast<int>(tris[t + e]), b = static_cast<int>(tris[t + (e + 1) % 3]);
      if (a == b) continue;
      edges.emplace_back(a, b);
      edges.emplace_back(b, a);
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  begin->assign(nv + 1, 0);
  for (const auto& e : edges) ++(*begin)[e.first + 1];
  for (int v = 0; v < nv; ++v) (*begin)[v + 1] += (*begin)[v];
  adj->resize(edges.size());
  for (size_t i = 0; i < edges.size(); ++i) (*adj)[i] = edges[i].second;
}

// Greedy colouring in index order: no two neighbours share a colour. Returns the vertices per colour.
std::vector<std::vector<int>> ColourClasses(const Fit& fit) {
  std::vector<int> colour(fit.nv, -1);
  std::vector<std::vector<int>> classes;
  std::vector<int> used;
  for (int v = 0; v < fit.nv; ++v) {
    used.clear();
    for (int e = fit.adj_begin[v]; e < fit.adj_begin[v + 1]; ++e) {
      if (colour[fit.adj[e]] >= 0) used.push_back(colour[fit.adj[e]]);
    }
    std::sort(used.begin(), used.end());
    int c = 0;
    for (int u : used) {
      if (u == c) ++c;
      else if (u > c) break;
    }
    colour[v] = c;
    if (c >= static_cast<int>(classes.size())) classes.resize(c + 1);
    if (!fit.locked[v]) classes[c].push_back(v);
  }
  return classes;
}

double StateChange(const Fit& fit, int v, const uint16_t* old_j, const double* old_w, int old_n) {
  double change = 0;
  const size_t base = static_cast<size_t>(v) * fit.k;
  for (int i = 0; i < old_n; ++i) change = std::max(change, std::abs(old_w[i] - fit.StateWeight(v, old_j[i])));
  for (int i = 0; i < fit.counts[v]; ++i) {
    double before = 0;
    for (int a = 0; a < old_n; ++a) {
      if (old_j[a] == fit.joints[base + i]) before = old_w[a];
    }
    change = std::max(change, std::abs(fit.weights[base + i] - before));
  }
  return change;
}

// Σ_f |skin_f(w) p − o_f|² and max_f |·| of vertex v for the weights row `w` (V x kw).
void VertexError(const Fit& fit, const SkinWeights& w, int v, double* sum_sq, double* max_err) {
  const Eigen::Vector3d p = fit.p->rest->row(v).transpose();
  const size_t base = static_cast<size_t>(v) * w.influences;
  *sum_sq = 0;
  *max_err = 0;
  for (int f = 0; f < fit.nf; ++f) {
    Eigen::Vector3d q;
    if (fit.o->method == SkinningMethod::kDqs) {
      const std::span<const JointRigidStretch<double>> split(fit.splits.data() + static_cast<size_t>(f) * fit.nj,
                                                             fit.nj);
      q = ApplyPoint(DqsVertexTransform<double, float>(split, &w.joints[base], &w.weights[base], w.influences), p);
    } else {
      q = LbsPoint<double, float>(fit.p->skinning[f], &w.joints[base], &w.weights[base], w.influences, p);
    }
    const double e2 = (q - fit.p->frames[f].row(v).transpose()).squaredNorm();
    *sum_sq += e2;
    *max_err = std::max(*max_err, std::sqrt(e2));
  }
}

// The state as the returned weights: float, V x k, rows normalised.
SkinWeights StateWeights(const Fit& fit) {
  SkinWeights out = SkinWeights::Zeros(fit.nv, fit.k);
  for (int v = 0; v < fit.nv; ++v) {
    const size_t base = static_cast<size_t>(v) * fit.k;
    for (int i = 0; i < fit.counts[v]; ++i) {
      out.joints[base + i] = fit.joints[base + i];
      out.weights[base + i] = static_cast<float>(fit.weights[base + i]);
    }
  }
  out.Normalize();
  return out;
}

// RMSE over vertices and frames of the current state, as rmse_after would give it (report.sweep_rmse).
double StateRmse(const Fit& fit, internal::StagedLoop& loop) {
  const SkinWeights w = StateWeights(fit);
  std::vector<double> sum(fit.nv);
  loop.RunAll(fit.nv, [&](int v) {
    double unused;
    VertexError(fit, w, v, &sum[v], &unused);
  });
  return std::sqrt(std::accumulate(sum.begin(), sum.end(), 0.0) / (static_cast<double>(fit.nv) * fit.nf));
}

// The Ceres fields of the report: termination counts, and the brief report of the vertex with the most
// iterations (a serial pass: the same for any thread count).
void ReportCeres(const Fit& fit, WeightFitReport* rep) {
  int hardest = -1;
  for (int v = 0; v < fit.nv; ++v) {
    rep->ceres_converged += fit.ceres_ends[v][0];
    rep->ceres_no_convergence += fit.ceres_ends[v][1];
    rep->ceres_failed += fit.ceres_ends[v][2];
    if (!fit.ceres_brief[v].empty() && (hardest < 0 || fit.iterations[v] > fit.iterations[hardest])) hardest = v;
  }
  if (hardest >= 0) rep->ceres_report = "vertex " + std::to_string(hardest) + ": " + fit.ceres_brief[hardest];
}

}  // namespace

Status FitWeights(const WeightFitProblem& problem, const WeightFitOptions& options, SkinWeights* weights,
                  WeightFitReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  WeightFitReport local;
  WeightFitReport& rep = report != nullptr ? *report : local;
  rep = WeightFitReport();
  auto finish = [&](Status s) {
    rep.status = s;
    rep.time_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return s;
  };
  if (weights == nullptr) return finish(InvalidArgument("FitWeights: weights output is null"));
  RIGSOLVE_RETURN_IF_ERROR(finish(ValidateWeightFit(problem, options)));

  Fit fit;
  fit.p = &problem;
  fit.o = &options;
  fit.nv = static_cast<int>(problem.rest->rows());
  fit.nf = static_cast<int>(problem.frames.size());
  fit.nj = static_cast<int>(problem.skinning[0].size());
  fit.k = options.max_influences;
  fit.m = options.num_candidates > 0 ? options.num_candidates : 2 * fit.k;
  rep.bbox_diagonal = internal::BoundingBoxDiagonal(*problem.rest);
  const double s = rep.bbox_diagonal > 0 ? rep.bbox_diagonal : 1.0;
  fit.data_scale = 1.0 / (fit.nf * s * s);
  fit.mask.assign(fit.nj, 1);
  for (size_t j = 0; j < problem.joint_mask.size(); ++j) fit.mask[j] = problem.joint_mask[j] != 0;
  const bool dqs = options.method == SkinningMethod::kDqs;
  // Splits are also what the DQS error evaluation reads.
  if (dqs) {
    fit.splits.resize(static_cast<size_t>(fit.nf) * fit.nj);
    for (int f = 0; f < fit.nf; ++f) {
      for (int j = 0; j < fit.nj; ++j) fit.splits[static_cast<size_t>(f) * fit.nj + j] = SplitRigidStretch(problem.skinning[f][j]);
    }
  }
  const bool smooth = options.smoothness > 0 && !problem.triangles.empty();
  fit.lambda = options.smoothness;
  if (smooth) BuildAdjacency(problem.triangles, fit.nv, &fit.adj_begin, &fit.adj);
  const size_t vk = static_cast<size_t>(fit.nv) * fit.k;
  fit.joints.assign(vk, 0);
  fit.weights.assign(vk, 0.0);
  fit.counts.assign(fit.nv, 0);
  fit.locked.assign(fit.nv, 0);
  fit.iterations.assign(fit.nv, 0);
  fit.degenerate.assign(fit.nv, 0);
  fit.pruned.assign(fit.nv, 0);
  fit.rigid_error.assign(fit.nv, 0.0);
  const bool ceres = options.backend == FitBackend::kCeres;
  if (ceres) {
    fit.ceres_ends.assign(fit.nv, {0, 0, 0});
    fit.ceres_brief.assign(fit.nv, std::string());
  }
  for (int v = 0; v < fit.nv; ++v) {
    if (problem.locked.empty() || !problem.locked[v]) continue;
    fit.locked[v] = 1;
    ++rep.num_locked;
    const SkinWeights& in = *problem.initial;
    std::vector<std::pair<double, int>> nz;
    for (int i = 0; i < in.influences; ++i) {
      if (in.weight(v, i) > 0) nz.emplace_back(in.weight(v, i), in.joint(v, i));
    }
    std::stable_sort(nz.begin(), nz.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    double sum = 0;
    for (const auto& e : nz) sum += e.first;
    fit.counts[v] = static_cast<uint8_t>(nz.size());
    for (size_t i = 0; i < nz.size(); ++i) {
      fit.joints[static_cast<size_t>(v) * fit.k + i] = static_cast<uint16_t>(nz[i].second);
      fit.weights[static_cast<size_t>(v) * fit.k + i] = nz[i].first / sum;
    }
  }

  const double dqs_cost = 4;
  const double sweep_cost = dqs ? dqs_cost : 1;
  const double total = fit.nv * (2.0 + (dqs ? dqs_cost : 0) + (smooth ? options.max_sweeps * sweep_cost : 0));
  internal::StagedLoop loop(options.runner, options.num_threads, &options.progress, total);

  // Pass 1: LBS, independent vertices.
  if (!loop.ForEach(fit.nv, 1.0, [&](int v) {
        if (fit.locked[v]) return;
        if (ceres) {
          SolveCeresVertex(fit, v, /*first_pass=*/true, /*smooth=*/false, /*dqs=*/false);
        } else {
          SolveLbsVertex(fit, v, /*first_pass=*/true, /*smooth=*/false);
        }
      })) {
    rep.termination = WeightFitTermination::kCancelled;
    return finish(Status(StatusCode::kFailedPrecondition,
                         "FitWeights: cancelled by the progress callback before every vertex had weights"));
  }
  // Pass 2: DQS from the LBS answer.
  if (dqs) {
    loop.ForEach(fit.nv, dqs_cost, [&](int v) {
      if (fit.locked[v]) return;
      if (ceres) {
        SolveCeresVertex(fit, v, /*first_pass=*/false, /*smooth=*/false, /*dqs=*/true);
      } else {
        SolveDqsVertex(fit, v, /*smooth=*/false);
      }
    });
  }
  // Smoothing sweeps.
  if (smooth && !loop.cancelled()) {
    const std::vector<std::vector<int>> classes = ColourClasses(fit);
    std::vector<double> change(fit.nv, 0.0);
    rep.termination = WeightFitTermination::kMaxSweeps;
    for (int sweep = 0; sweep < options.max_sweeps && !loop.cancelled(); ++sweep) {
      // The previous stage's RMSE (the last sweep's is rmse_after, pushed below). Only a caller's
      // report can read it: skip the evaluation (a copy of the state and F skinned points per vertex)
      // without one.
      if (report != nullptr) rep.sweep_rmse.push_back(StateRmse(fit, loop));
      for (const std::vector<int>& cls : classes) {
        loop.ForEach(static_cast<int>(cls.size()), sweep_cost, [&](int i) {
          const int v = cls[i];
          const size_t base = static_cast<size_t>(v) * fit.k;
          uint16_t old_j[kMaxJobInfluences];
          double old_w[kMaxJobInfluences];
          const int old_n = fit.counts[v];
          std::copy_n(&fit.joints[base], fit.k, old_j);
          std::copy_n(&fit.weights[base], fit.k, old_w);
          if (ceres) {
            SolveCeresVertex(fit, v, /*first_pass=*/false, /*smooth=*/true, dqs);
          } else if (dqs) {
            SolveDqsVertex(fit, v, /*smooth=*/true);
          } else {
            SolveLbsVertex(fit, v, /*first_pass=*/false, /*smooth=*/true);
          }
          change[v] = StateChange(fit, v, old_j, old_w, old_n);
        });
        if (loop.cancelled()) break;
      }
      if (loop.cancelled()) break;
      ++rep.sweeps;
      const double max_change = *std::max_element(change.begin(), change.end());
      std::fill(change.begin(), change.end(), 0.0);
      if (max_change <= options.sweep_tolerance) {
        rep.termination = WeightFitTermination::kConverged;
        break;
      }
    }
  }
  if (loop.cancelled()) rep.termination = WeightFitTermination::kCancelled;

  // Output.
  SkinWeights out = StateWeights(fit);

  // Report.
  std::vector<double> sum_after(fit.nv), max_after(fit.nv), sum_before(fit.nv);
  const SkinWeights* before = problem.initial;
  loop.RunAll(fit.nv, [&](int v) {
    VertexError(fit, out, v, &sum_after[v], &max_after[v]);
    double unused;
    if (!options.report_rmse_before) {
      sum_before[v] = 0;
    } else if (before != nullptr) {
      VertexError(fit, *before, v, &sum_before[v], &unused);
    } else if (fit.locked[v]) {
      sum_before[v] = sum_after[v];
    } else {
      sum_before[v] = fit.rigid_error[v];
    }
  });
  loop.Advance(fit.nv);
  double total_after = 0, total_before = 0;
  rep.vertex_rmse.resize(fit.nv);
  for (int v = 0; v < fit.nv; ++v) {
    total_after += sum_after[v];
    total_before += sum_before[v];
    rep.vertex_rmse[v] = std::sqrt(sum_after[v] / fit.nf);
    rep.max_error = std::max(rep.max_error, max_after[v]);
    rep.iterations += fit.iterations[v];
    rep.num_degenerate += fit.degenerate[v];
    rep.num_pruned += fit.pruned[v];
  }
  const double samples = static_cast<double>(fit.nv) * fit.nf;
  rep.rmse_after = std::sqrt(total_after / samples);
  rep.rmse_before = std::sqrt(total_before / samples);
  rep.sweep_rmse.push_back(rep.rmse_after);
  rep.backend = options.backend;
  if (ceres) ReportCeres(fit, &rep);
  *weights = std::move(out);
  return finish(Status::Ok());
}

}  // namespace rigsolve
