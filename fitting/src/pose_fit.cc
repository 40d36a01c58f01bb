#include "rigsolve/fitting/pose_fit.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "pose_fit_ceres.h"
#include "pose_fit_problem.h"

namespace rigsolve {

using fit_internal::FrameStats;
using fit_internal::PoseFitProblem;
using fit_internal::Sample;
using fit_internal::CeresWindowResult;
using fit_internal::CeresWindowSolver;
using fit_internal::WindowFrame;

const char* PoseFitStatusName(PoseFitStatus status) {
  switch (status) {
    case PoseFitStatus::kConverged: return "converged";
    case PoseFitStatus::kBudgetExhausted: return "budget_exhausted";
    case PoseFitStatus::kStopped: return "stopped";
    case PoseFitStatus::kFailed: return "failed";
  }
  return "unknown";
}

double PoseFitReport::max_rmse_relative() const {
  double m = 0;
  for (const PoseFitFrameReport& f : frames) m = std::max(m, f.rmse_relative);
  return m;
}

Status PoseFitOptions::Validate() const {
  auto bad = [](const std::string& what) { return InvalidArgument("pose fit options: " + what); };
  if (method != SkinningMethod::kLbs && method != SkinningMethod::kDqs) {
    return bad(std::string("method '") + SkinningMethodName(method) + "' is not supported (lbs or dqs)");
  }
  if (loss.type != RobustLoss::kNone && !(loss.scale > 0 && std::isfinite(loss.scale))) return bad("robust loss scale must be > 0");
  if (!(rest_weight >= 0 && std::isfinite(rest_weight))) return bad("rest_weight must be >= 0");
  if (!(smoothness_weight >= 0 && std::isfinite(smoothness_weight))) return bad("smoothness_weight must be >= 0");
  if (window < 1) return bad("window must be >= 1");
  if (max_iterations < 1) return bad("max_iterations must be >= 1");
  if (!(rmse_tolerance >= 0)) return bad("rmse_tolerance must be >= 0");
  if (!(function_tolerance >= 0) || !(gradient_tolerance >= 0) || !(parameter_tolerance >= 0)) return bad("tolerances must be >= 0");
  if (!(initial_trust_region_radius > 0) || !std::isfinite(initial_trust_region_radius)) return bad("initial_trust_region_radius must be > 0");
  if (!(warm_start_trust_region_radius > 0) || !std::isfinite(warm_start_trust_region_radius)) {
    return bad("warm_start_trust_region_radius must be > 0");
  }
  if (threads < 1) return bad("threads must be >= 1");
  if (backend != FitBackend::kBuiltin && backend != FitBackend::kCeres) return bad("backend must be builtin or ceres");
  if (user_terms && backend != FitBackend::kCeres) return bad("user_terms need backend = FitBackend::kCeres (the builtin solver has no ceres::Problem to add them to)");
  for (size_t i = 0; i < confidence.size(); ++i) {
    if (!(confidence[i] >= 0 && std::isfinite(confidence[i]))) return bad("confidence[" + std::to_string(i) + "] must be finite and >= 0");
  }
  return Status::Ok();
}

struct PoseFitter::Impl {
  FitCharacter character;
  PoseFitOptions options;
  SkinWeights weights;              // normalised copy
  std::unique_ptr<IkRig> own_rig;   // when options.rig is null
  const IkRig* rig = nullptr;
  Points3d morphed_rest;            // rest + the character's morph, when it has one (character.rest points here)
  PoseFitProblem problem;
  bool markers = false;
  int num_obs = 0;
  double diagonal = 0;
};

namespace {

Status CheckCharacter(const FitCharacter& c) {
  if (!c.skeleton || !c.rest || !c.weights) return InvalidArgument("pose fit: the character needs a skeleton, a rest mesh and weights");
  if (c.rest->rows() == 0) return InvalidArgument("pose fit: the rest mesh has no vertices");
  if (c.weights->num_vertices() != c.rest->rows()) {
    return InvalidArgument("pose fit: " + std::to_string(c.weights->num_vertices()) + " weight rows for " +
                           std::to_string(c.rest->rows()) + " rest vertices");
  }
  if (!c.rest->allFinite()) return InvalidArgument("pose fit: the rest mesh holds NaN or Inf");
  return c.weights->Validate(c.skeleton->num_joints());
}

// The default parameterisation: weighted joints, their lowest common ancestor and the joints between
// them are balls; the ancestor translates.
Result<IkRig> DefaultRig(const Skeleton& skeleton, const SkinWeights& weights) {
  const int nj = skeleton.num_joints();
  std::vector<uint8_t> weighted(nj, 0);
  for (int v = 0; v < weights.num_vertices(); ++v) {
    for (int i = 0; i < weights.influences; ++i) {
      if (weights.weight(v, i) > 0) weighted[weights.joint(v, i)] = 1;
    }
  }
  int lca = -1;
  bool first = true;
  for (int j = 0; j < nj; ++j) {
    if (!weighted[j]) continue;
    if (first) { lca = j; first = false; continue; }
    while (lca >= 0 && !(lca <= j && j < skeleton.subtree_end(lca))) lca = skeleton.parent(lca);
  }
  IkRigDesc desc = IkRigDesc::AllLocked(skeleton);
  int translation = lca;
  for (int j = 0; j < nj; ++j) {
    if (!weighted[j]) continue;
    for (int v = j; v >= 0; v = skeleton.parent(v)) {
      desc.joints[v] = JointModel::Ball();
      if (v == lca) break;
      if (lca < 0 && skeleton.parent(v) < 0 && translation < 0) translation = v;  // a forest: its first weighted root
    }
  }
  desc.root_translates = translation >= 0;
  desc.translation_joint = std::max(translation, 0);
  return IkRig::Build(skeleton, desc);
}

double Diagonal(const Points3d& rest) {
  return (rest.colwise().maxCoeff() - rest.colwise().minCoeff()).norm();
}

}  // namespace

static Result<std::unique_ptr<PoseFitter::Impl>> MakeImpl(const FitCharacter& character, const PoseFitOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(CheckCharacter(character));
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  auto impl = std::make_unique<PoseFitter::Impl>();
  impl->character = character;
  if (!character.morph_targets.empty() || !character.morph_weights.empty()) {
    Status morphed = ApplyMorphTargets(*character.rest, character.morph_targets, character.morph_weights,
                                       MorphAttribute::kPositions, &impl->morphed_rest);
    if (!morphed.ok()) return morphed.WithContext("pose fit: the character's morph");
    impl->character.rest = &impl->morphed_rest;
    impl->character.morph_targets = {};
    impl->character.morph_weights = {};
  }
  impl->options = options;
  impl->weights = *character.weights;
  impl->weights.Normalize();
  if (options.rig) {
    if (&options.rig->skeleton() != character.skeleton) {
      return InvalidArgument("pose fit options: the rig was built on another skeleton than the character's");
    }
    impl->rig = options.rig;
  } else {
    Result<IkRig> rig = DefaultRig(*character.skeleton, impl->weights);
    if (!rig.ok()) return Status(rig.status().code(), "pose fit: no joint to fit: " + rig.status().message());
    impl->own_rig = std::make_unique<IkRig>(std::move(rig).value());
    impl->rig = impl->own_rig.get();
  }
  impl->diagonal = Diagonal(*impl->character.rest);
  return impl;
}

// Samples of vertex v appended with weight beta; false when its weights are all zero.
static bool AddVertexSample(const PoseFitter::Impl& impl, int v, double beta, std::vector<Sample>* samples,
                            std::vector<int>* joints, std::vector<double>* weights) {
  Sample s;
  s.rest = impl.character.rest->row(v).transpose();
  s.beta = beta;
  s.first_influence = static_cast<int>(joints->size());
  for (int i = 0; i < impl.weights.influences; ++i) {
    const float w = impl.weights.weight(v, i);
    if (!(w > 0)) continue;
    joints->push_back(impl.weights.joint(v, i));
    weights->push_back(w);
  }
  s.num_influences = static_cast<int>(joints->size()) - s.first_influence;
  if (s.num_influences == 0) return false;
  samples->push_back(s);
  return true;
}

Result<PoseFitter> PoseFitter::CreateForMesh(const FitCharacter& character, const PoseFitOptions& options) {
  auto made = MakeImpl(character, options);
  if (!made.ok()) return made.status();
  std::unique_ptr<Impl> impl = std::move(made).value();
  const int nv = static_cast<int>(character.rest->rows());
  if (!options.confidence.empty() && static_cast<int>(options.confidence.size()) != nv) {
    return InvalidArgument("pose fit options: " + std::to_string(options.confidence.size()) + " confidences for " +
                           std::to_string(nv) + " vertices");
  }
  std::vector<Sample> samples;
  std::vector<int> joints, begin;
  std::vector<double> weights;
  samples.reserve(nv);
  for (int v = 0; v < nv; ++v) {
    begin.push_back(static_cast<int>(samples.size()));
    if (!AddVertexSample(*impl, v, 1.0, &samples, &joints, &weights)) {
      return InvalidArgument("pose fit: vertex " + std::to_string(v) + " has no non-zero skin weight");
    }
  }
  begin.push_back(static_cast<int>(samples.size()));
  std::vector<double> confidence = options.confidence.empty() ? std::vector<double>(nv, 1.0) : options.confidence;
  impl->num_obs = nv;
  RIGSOLVE_RETURN_IF_ERROR(impl->problem.Init(*character.skeleton, *impl->rig, options.fit_translations, options.fit_scale,
                                              options.method, std::move(samples), std::move(joints), std::move(weights),
                                              std::move(begin), std::move(confidence), options.threads));
  return PoseFitter(std::move(impl));
}

Result<PoseFitter> PoseFitter::CreateForMarkers(const FitCharacter& character, std::span<const Marker> markers,
                                                const PoseFitOptions& options) {
  auto made = MakeImpl(character, options);
  if (!made.ok()) return made.status();
  std::unique_ptr<Impl> impl = std::move(made).value();
  const int nm = static_cast<int>(markers.size());
  if (nm == 0) return InvalidArgument("pose fit: no markers");
  if (!options.confidence.empty() && static_cast<int>(options.confidence.size()) != nm) {
    return InvalidArgument("pose fit options: " + std::to_string(options.confidence.size()) + " confidences for " +
                           std::to_string(nm) + " markers");
  }
  const Skeleton& skeleton = *character.skeleton;
  const int nv = static_cast<int>(character.rest->rows());
  std::vector<Sample> samples;
  std::vector<int> joints, begin;
  std::vector<double> weights;
  for (int m = 0; m < nm; ++m) {
    const Marker& mk = markers[m];
    const std::string who = "marker " + std::to_string(m) + (mk.name.empty() ? "" : " '" + mk.name + "'");
    begin.push_back(static_cast<int>(samples.size()));
    if (mk.kind == Marker::kJoint) {
      if (mk.joint < 0 || mk.joint >= skeleton.num_joints()) {
        return InvalidArgument(who + ": joint " + std::to_string(mk.joint) + " is not in the skeleton");
      }
      if (!mk.offset.allFinite()) return InvalidArgument(who + ": the offset holds NaN or Inf");
      const Eigen::Matrix3d ib = skeleton.inverse_bind(mk.joint).linear();
      if (!(std::abs(ib.determinant()) > 1e-12)) return InvalidArgument(who + ": its joint's inverse bind matrix is singular");
      Sample s;
      s.rest = skeleton.inverse_bind(mk.joint).inverse() * mk.offset;  // bind-time model space
      s.first_influence = static_cast<int>(joints.size());
      s.num_influences = 1;
      joints.push_back(mk.joint);
      weights.push_back(1.0);
      samples.push_back(s);
      continue;
    }
    double sum = 0;
    int used = 0;
    for (int c = 0; c < 3; ++c) {
      if (mk.vertices[c] < 0) continue;
      if (mk.vertices[c] >= nv) return InvalidArgument(who + ": vertex " + std::to_string(mk.vertices[c]) + " is not in the mesh");
      if (!(mk.barycentric[c] >= 0) || !std::isfinite(mk.barycentric[c])) return InvalidArgument(who + ": barycentric weights must be >= 0");
      sum += mk.barycentric[c];
      ++used;
    }
    if (used == 0) return InvalidArgument(who + ": a surface marker needs at least one vertex");
    if (std::abs(sum - 1) > 1e-6) return InvalidArgument(who + ": barycentric weights sum to " + std::to_string(sum) + ", not 1");
    for (int c = 0; c < 3; ++c) {
      if (mk.vertices[c] < 0 || mk.barycentric[c] == 0) continue;
      if (!AddVertexSample(*impl, mk.vertices[c], mk.barycentric[c], &samples, &joints, &weights)) {
        return InvalidArgument(who + ": vertex " + std::to_string(mk.vertices[c]) + " has no non-zero skin weight");
      }
    }
  }
  begin.push_back(static_cast<int>(samples.size()));
  std::vector<double> confidence = options.confidence.empty() ? std::vector<double>(nm, 1.0) : options.confidence;
  impl->markers = true;
  impl->num_obs = nm;
  RIGSOLVE_RETURN_IF_ERROR(impl->problem.Init(skeleton, *impl->rig, options.fit_translations, options.fit_scale, options.method,
                                              std::move(samples), std::move(joints), std::move(weights), std::move(begin),
                                              std::move(confidence), options.threads));
  return PoseFitter(std::move(impl));
}

PoseFitter::PoseFitter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PoseFitter::PoseFitter(PoseFitter&&) noexcept = default;
PoseFitter& PoseFitter::operator=(PoseFitter&&) noexcept = default;
PoseFitter::~PoseFitter() = default;

int PoseFitter::num_observations() const { return impl_->num_obs; }
int PoseFitter::num_params() const { return impl_->problem.num_params(); }
const IkRig& PoseFitter::rig() const { return *impl_->rig; }
double PoseFitter::diagonal() const { return impl_->diagonal; }

std::vector<double> PoseFitter::PoseToParams(const Pose& pose) const { return impl_->problem.PoseToParams(pose); }

Pose PoseFitter::ParamsToPose(std::span<const double> x, const Pose& base) const {
  Pose pose = base;
  impl_->problem.ParamsToPose(x.data(), &pose);
  return pose;
}

namespace {

bool PoseFinite(const Pose& p) {
  for (const Transform<double>& t : p.local) {
    if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite()) return false;
  }
  return true;
}

// One window of frames solved jointly by projected Levenberg-Marquardt over block-tridiagonal normal
// equations: per frame the data term's Gauss-Newton matrix plus the rest prior, coupled to the
// neighbouring frames by the smoothness term.
class WindowSolver {
 public:
  WindowSolver(PoseFitProblem* problem, const PoseFitOptions& options, std::span<const double> lower,
               std::span<const double> upper, double diagonal)
      : problem_(*problem), options_(options), n_(problem->num_params()), lower_(lower), upper_(upper),
        rmse_stop_(options.rmse_tolerance * diagonal) {}

  using Frame = WindowFrame;

  // x: W x n parameters (in: start, out: solution); prev: the fixed frame before the window, or null.
  PoseFitStatus Solve(std::span<const Frame> frames, const double* prev, double radius, Eigen::VectorXd* x, std::vector<FrameStats>* initial,
                      std::vector<FrameStats>* final_stats, int* iterations, const std::function<bool(int, double)>& progress) {
    const int w = static_cast<int>(frames.size());
    const int nw = w * n_;
    h_.resize(w); g_.resize(w); hc_.resize(w); gc_.resize(w);
    std::vector<FrameStats> stats(w), cand(w);
    Project(x);
    double cost = 0;
    if (!EvaluateAll(frames, prev, *x, &h_, &g_, &stats, &cost)) return PoseFitStatus::kFailed;
    *initial = stats;
    double mu = 1.0 / radius, nu = 2;
    *iterations = 0;
    PoseFitStatus status = PoseFitStatus::kBudgetExhausted;
    Eigen::VectorXd dx(nw), xn(nw), step(nw);
    while (*iterations < options_.max_iterations) {
      if (cost == 0 || ExactFit(stats) || ProjectedGradientNorm(*x) <= options_.gradient_tolerance) {
        status = PoseFitStatus::kConverged;
        break;
      }
      ++*iterations;
      std::vector<uint8_t> fixed = FixedMask(*x);
      if (!SolveDamped(mu, fixed, &dx)) { mu *= nu; nu *= 2; continue; }
      xn = *x + dx;
      Project(&xn);
      step = xn - *x;
      if (step.norm() <= options_.parameter_tolerance * (x->norm() + options_.parameter_tolerance)) {
        status = PoseFitStatus::kConverged;
        break;
      }
      const double predicted = -(Gradient().dot(step) + 0.5 * step.dot(MultiplyA(step)));
      double new_cost = 0;
      const bool ok = EvaluateAll(frames, prev, xn, &hc_, &gc_, &cand, &new_cost);
      const double ratio = ok && predicted > 0 ? (cost - new_cost) / predicted : -1;
      if (ok && ratio > 1e-3) {
        const double change = cost - new_cost;
        *x = xn;
        cost = new_cost;
        std::swap(h_, hc_);
        std::swap(g_, gc_);
        stats = cand;
        mu *= std::max(1.0 / 3.0, 1 - std::pow(2 * ratio - 1, 3));
        nu = 2;
        if (progress && !progress(*iterations, cost)) { status = PoseFitStatus::kStopped; break; }
        if (change <= options_.function_tolerance * cost) { status = PoseFitStatus::kConverged; break; }
      } else {
        mu *= nu;
        nu *= 2;
        if (progress && !progress(*iterations, cost)) { status = PoseFitStatus::kStopped; break; }
      }
    }
    *final_stats = stats;
    return status;
  }

 private:
  // Data + priors for every frame at x: per-frame matrices h (with the priors' diagonal), gradients g.
  bool EvaluateAll(std::span<const Frame> frames, const double* prev, const Eigen::VectorXd& x, std::vector<Eigen::MatrixXd>* h,
                   std::vector<Eigen::VectorXd>* g, std::vector<FrameStats>* stats, double* cost) {
    const int w = static_cast<int>(frames.size());
    const std::span<const double> rest = problem_.rest_params();
    const Eigen::Map<const Eigen::VectorXd> rest_v(rest.data(), n_);
    *cost = 0;
    w_ = w;
    for (int f = 0; f < w; ++f) {
      const double* xf = x.data() + static_cast<size_t>(f) * n_;
      if (!problem_.Evaluate(xf, *frames[f].base, *frames[f].y, frames[f].missing, options_.loss, &(*h)[f], &(*g)[f], &(*stats)[f])) {
        return false;
      }
      *cost += (*stats)[f].cost;
      const Eigen::Map<const Eigen::VectorXd> xv(xf, n_);
      if (options_.rest_weight > 0) {
        (*g)[f] += options_.rest_weight * (xv - rest_v);
        (*h)[f].diagonal().array() += options_.rest_weight;
        *cost += 0.5 * options_.rest_weight * (xv - rest_v).squaredNorm();
      }
      const double lambda = options_.smoothness_weight;
      if (lambda > 0) {
        const double* before = f > 0 ? x.data() + static_cast<size_t>(f - 1) * n_ : prev;
        if (before) {
          const Eigen::Map<const Eigen::VectorXd> bv(before, n_);
          (*g)[f] += lambda * (xv - bv);
          (*h)[f].diagonal().array() += lambda;
          *cost += 0.5 * lambda * (xv - bv).squaredNorm();
        }
        if (f + 1 < w) {
          const Eigen::Map<const Eigen::VectorXd> av(x.data() + static_cast<size_t>(f + 1) * n_, n_);
          (*g)[f] += lambda * (xv - av);
          (*h)[f].diagonal().array() += lambda;
        }
      }
    }
    return std::isfinite(*cost);
  }

  bool ExactFit(const std::vector<FrameStats>& stats) const {
    for (const FrameStats& st : stats) {
      if (st.observed > 0 && !(st.sum_sq <= rmse_stop_ * rmse_stop_ * st.observed)) return false;
    }
    return true;
  }

  Eigen::VectorXd Gradient() const {
    Eigen::VectorXd g(static_cast<Eigen::Index>(w_) * n_);
    for (int f = 0; f < w_; ++f) g.segment(static_cast<Eigen::Index>(f) * n_, n_) = g_[f];
    return g;
  }

  // A v with A's off-diagonal blocks −λ I between neighbouring frames.
  Eigen::VectorXd MultiplyA(const Eigen::VectorXd& v) const {
    Eigen::VectorXd r(v.size());
    const double lambda = options_.smoothness_weight;
    for (int f = 0; f < w_; ++f) {
      auto seg = r.segment(static_cast<Eigen::Index>(f) * n_, n_);
      seg = h_[f] * v.segment(static_cast<Eigen::Index>(f) * n_, n_);
      if (lambda > 0 && f > 0) seg -= lambda * v.segment(static_cast<Eigen::Index>(f - 1) * n_, n_);
      if (lambda > 0 && f + 1 < w_) seg -= lambda * v.segment(static_cast<Eigen::Index>(f + 1) * n_, n_);
    }
    return r;
  }

  // Parameters held this step: unobserved ones, and those at a bound whose descent direction leaves the box.
  std::vector<uint8_t> FixedMask(const Eigen::VectorXd& x) const {
    std::vector<uint8_t> fixed(x.size(), 0);
    const std::span<const uint8_t> unobserved = problem_.unobserved_params();
    for (int f = 0; f < w_; ++f) {
      for (int i = 0; i < n_; ++i) {
        const size_t k = static_cast<size_t>(f) * n_ + i;
        const double gi = g_[f](i);
        const bool at_lower = i < static_cast<int>(lower_.size()) && x[k] <= lower_[i] && gi > 0;
        const bool at_upper = i < static_cast<int>(upper_.size()) && x[k] >= upper_[i] && gi < 0;
        fixed[k] = unobserved[i] || at_lower || at_upper;
      }
    }
    return fixed;
  }

  // (A + μ D) dx = −g over the free parameters, block tridiagonal (block Thomas with Cholesky pivots).
  bool SolveDamped(double mu, const std::vector<uint8_t>& fixed, Eigen::VectorXd* dx) {
    const double lambda = options_.smoothness_weight;
    double max_diag = 0;
    for (int f = 0; f < w_; ++f) max_diag = std::max(max_diag, h_[f].diagonal().maxCoeff());
    const double floor = 1e-8 * max_diag + 1e-300;
    const bool coupled = lambda > 0 && w_ > 1;
    s_inv_.resize(w_);
    c_.resize(w_);
    dx->resize(static_cast<Eigen::Index>(w_) * n_);
    Eigen::MatrixXd a;
    for (int f = 0; f < w_; ++f) {
      a = h_[f];
      Eigen::VectorXd b = -g_[f];
      for (int i = 0; i < n_; ++i) a(i, i) += mu * std::max(a(i, i), floor);
      for (int i = 0; i < n_; ++i) {
        if (!fixed[static_cast<size_t>(f) * n_ + i]) continue;
        a.row(i).setZero(); a.col(i).setZero(); a(i, i) = 1; b(i) = 0;
      }
      if (f > 0 && coupled) {
        // Coupling −λ M_{f−1} M_f with M the free masks.
        Eigen::VectorXd coupling(n_);
        for (int i = 0; i < n_; ++i) {
          coupling(i) = fixed[static_cast<size_t>(f - 1) * n_ + i] || fixed[static_cast<size_t>(f) * n_ + i] ? 0.0 : lambda;
        }
        a -= coupling.asDiagonal() * s_inv_[f - 1] * coupling.asDiagonal();
        b += coupling.asDiagonal() * (s_inv_[f - 1] * c_[f - 1]);
        coupling_.push_back(coupling);
      }
      llt_.compute(a);
      if (llt_.info() != Eigen::Success) { coupling_.clear(); return false; }
      if (!coupled) {  // frames independent: no Schur complement to carry
        dx->segment(static_cast<Eigen::Index>(f) * n_, n_) = llt_.solve(b);
        continue;
      }
      s_inv_[f] = llt_.solve(Eigen::MatrixXd::Identity(n_, n_));
      c_[f] = b;
    }
    if (!coupled) return dx->allFinite();
    for (int f = w_ - 1; f >= 0; --f) {
      Eigen::VectorXd rhs = c_[f];
      if (f + 1 < w_) rhs += coupling_[f].cwiseProduct(dx->segment(static_cast<Eigen::Index>(f + 1) * n_, n_));
      dx->segment(static_cast<Eigen::Index>(f) * n_, n_) = s_inv_[f] * rhs;
    }
    coupling_.clear();
    return dx->allFinite();
  }

  void Project(Eigen::VectorXd* x) const {
    for (int f = 0; f < static_cast<int>(x->size() / n_); ++f) {
      for (int i = 0; i < static_cast<int>(lower_.size()); ++i) {
        double& v = (*x)[static_cast<size_t>(f) * n_ + i];
        v = std::clamp(v, lower_[i], upper_[i]);
      }
    }
  }

  double ProjectedGradientNorm(const Eigen::VectorXd& x) const {
    Eigen::VectorXd y = x - Gradient();
    Project(&y);
    const std::span<const uint8_t> unobserved = problem_.unobserved_params();
    double m = 0;
    for (Eigen::Index k = 0; k < x.size(); ++k) {
      if (!unobserved[k % n_]) m = std::max(m, std::abs(x[k] - y[k]));
    }
    return m;
  }

  PoseFitProblem& problem_;
  const PoseFitOptions& options_;
  const int n_;
  std::span<const double> lower_, upper_;
  std::vector<Eigen::MatrixXd> h_, hc_, s_inv_;
  std::vector<Eigen::VectorXd> g_, gc_, c_;
  // coupling_[f − 1] couples frames f − 1 and f (filled while eliminating).
  std::vector<Eigen::VectorXd> coupling_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  int w_ = 0;
  double rmse_stop_ = 0;
};

PoseFitStatus Worse(PoseFitStatus a, PoseFitStatus b) {
  auto rank = [](PoseFitStatus s) {
    switch (s) {
      case PoseFitStatus::kConverged: return 0;
      case PoseFitStatus::kBudgetExhausted: return 1;
      case PoseFitStatus::kStopped: return 2;
      case PoseFitStatus::kFailed: return 3;
    }
    return 3;
  };
  return rank(a) >= rank(b) ? a : b;
}

}  // namespace

Status PoseFitter::Fit(std::span<const Points3d> frames, std::vector<Pose>* poses, PoseFitReport* report) {
  const auto start = std::chrono::steady_clock::now();
  if (!poses || !report) return InvalidArgument("pose fit: poses and report must not be null");
  const Skeleton& skeleton = *impl_->character.skeleton;
  const PoseFitOptions& options = impl_->options;
  const int nf = static_cast<int>(frames.size());
  const int no = impl_->num_obs;
  const bool allow_missing = impl_->markers || options.nan_is_missing;
  const char* row_name = impl_->markers ? "markers" : "vertices";
  std::vector<std::vector<uint8_t>> missing(nf);
  for (int f = 0; f < nf; ++f) {
    if (frames[f].rows() != no) {
      return InvalidArgument("pose fit: frame " + std::to_string(f) + " has " + std::to_string(frames[f].rows()) + " " + row_name +
                             ", the " + (impl_->markers ? "marker set has " : "model has ") + std::to_string(no));
    }
    missing[f].assign(no, 0);
    for (int o = 0; o < no; ++o) {
      const auto row = frames[f].row(o);
      if (row.allFinite()) continue;
      if (allow_missing && row.array().isNaN().all()) { missing[f][o] = 1; continue; }
      return InvalidArgument("pose fit: frame " + std::to_string(f) + ", row " + std::to_string(o) + " holds " +
                             (allow_missing ? "Inf or a partial NaN (a missing row is NaN in all three coordinates)"
                                            : "NaN or Inf (set nan_is_missing to treat NaN rows as missing)"));
    }
  }
  if (!poses->empty()) {
    if (static_cast<int>(poses->size()) != nf) {
      return InvalidArgument("pose fit: " + std::to_string(poses->size()) + " starting poses for " + std::to_string(nf) + " frames");
    }
    for (int f = 0; f < nf; ++f) {
      if ((*poses)[f].num_joints() != skeleton.num_joints() || !PoseFinite((*poses)[f])) {
        return InvalidArgument("pose fit: starting pose " + std::to_string(f) + " has the wrong joint count or holds NaN/Inf");
      }
    }
  }
  std::vector<Pose> base = poses->empty() ? std::vector<Pose>(nf, RestPose(skeleton)) : *poses;
  report->frames.assign(nf, PoseFitFrameReport{});
  report->diagonal = impl_->diagonal;
  report->message.clear();
  report->status = PoseFitStatus::kConverged;

  PoseFitProblem& problem = impl_->problem;
  const int n = problem.num_params();
  const IkRig& rig = *impl_->rig;
  WindowSolver solver(&problem, options, rig.lower_bounds(), rig.upper_bounds(), impl_->diagonal);
  const bool use_ceres = options.backend == FitBackend::kCeres;
  report->backend = use_ceres ? FitBackend::kCeres : FitBackend::kBuiltin;
  std::unique_ptr<CeresWindowSolver> ceres_solver;
  if (use_ceres) ceres_solver = std::make_unique<CeresWindowSolver>(&problem, options, &impl_->character, impl_->diagonal);
  std::vector<double> prev;
  bool stopped = false;
  std::vector<Pose> out = base;
  const double diag = impl_->diagonal > 0 ? impl_->diagonal : 1.0;
  for (int f0 = 0; f0 < nf && !stopped; f0 += options.window) {
    const auto window_start = std::chrono::steady_clock::now();
    const int w = std::min(options.window, nf - f0);
    std::vector<WindowSolver::Frame> window(w);
    Eigen::VectorXd x(static_cast<Eigen::Index>(w) * n);
    for (int i = 0; i < w; ++i) {
      window[i] = {&frames[f0 + i], missing[f0 + i].data(), &base[f0 + i]};
      const std::vector<double> xi = prev.empty() ? problem.PoseToParams(base[f0 + i]) : prev;
      x.segment(static_cast<Eigen::Index>(i) * n, n) = Eigen::Map<const Eigen::VectorXd>(xi.data(), n);
    }
    std::vector<FrameStats> initial, final_stats;
    int iterations = 0;
    const bool warm = !prev.empty() || !poses->empty();
    auto progress = [&](int iteration, double cost) {
      if (!options.progress) return true;
      PoseFitProgress p{f0 + w - 1, f0, nf, iteration, cost};
      return options.progress(p);
    };
    const double radius = warm ? options.warm_start_trust_region_radius : options.initial_trust_region_radius;
    const double* before = prev.empty() ? nullptr : prev.data();
    CeresWindowResult ceres_result;
    PoseFitStatus status;
    if (ceres_solver) {
      RIGSOLVE_RETURN_IF_ERROR(ceres_solver->Solve(window, f0, before, radius, &x, &initial, &final_stats, progress, &ceres_result));
      status = ceres_result.status;
      iterations = ceres_result.iterations;
    } else {
      status = solver.Solve(window, before, radius, &x, &initial, &final_stats, &iterations, progress);
    }
    if (status == PoseFitStatus::kStopped) stopped = true;
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - window_start).count();
    for (int i = 0; i < w; ++i) {
      PoseFitFrameReport& fr = report->frames[f0 + i];
      fr.status = status;
      fr.iterations = iterations;
      fr.time_ms = ms / w;
      fr.ceres_termination = ceres_result.termination;
      fr.ceres_report = ceres_result.report;
      if (!final_stats.empty() || !initial.empty()) {
        const FrameStats& st = final_stats.empty() ? initial[i] : final_stats[i];
        fr.observed = st.observed;
        fr.rmse = st.observed ? std::sqrt(st.sum_sq / st.observed) : 0;
        fr.max_error = std::sqrt(st.max_sq);
        fr.cost = st.cost;
        fr.rmse_relative = fr.rmse / diag;
        fr.max_error_relative = fr.max_error / diag;
      }
      if (!initial.empty()) fr.initial_rmse = initial[i].observed ? std::sqrt(initial[i].sum_sq / initial[i].observed) : 0;
      if (status != PoseFitStatus::kFailed) {
        problem.ParamsToPose(x.data() + static_cast<size_t>(i) * n, &out[f0 + i]);
      }
      report->status = Worse(report->status, status);
    }
    if (status == PoseFitStatus::kFailed && report->message.empty()) {
      report->message = "frame " + std::to_string(f0) + ": the cost is not finite (degenerate skinning matrices?)";
    }
    prev.assign(x.data() + static_cast<size_t>(w - 1) * n, x.data() + static_cast<size_t>(w) * n);
    if (stopped) {
      for (int f = f0 + w; f < nf; ++f) report->frames[f].status = PoseFitStatus::kStopped;
      report->message = "stopped by the progress callback after frame " + std::to_string(f0 + w - 1);
    }
  }
  if (report->status == PoseFitStatus::kBudgetExhausted && report->message.empty()) {
    report->message = "some frames used every iteration before converging (max_iterations " + std::to_string(options.max_iterations) + ")";
  }
  *poses = std::move(out);
  report->time_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return Status::Ok();
}

Status PoseFitter::EvaluateResiduals(const Points3d& frame, const Pose& base, std::span<const double> x,
                                     std::span<double> residuals, std::span<double> jacobian) {
  const int n = num_params(), no = num_observations();
  if (frame.rows() != no) return InvalidArgument("pose fit: the frame has " + std::to_string(frame.rows()) + " rows, expected " + std::to_string(no));
  if (static_cast<int>(x.size()) != n) return InvalidArgument("pose fit: x has " + std::to_string(x.size()) + " values, expected " + std::to_string(n));
  if (static_cast<int>(residuals.size()) != 3 * no) return InvalidArgument("pose fit: residuals must hold 3 per observation");
  if (!jacobian.empty() && jacobian.size() != static_cast<size_t>(3 * no) * n) return InvalidArgument("pose fit: jacobian must be 3·O x n");
  if (base.num_joints() != impl_->character.skeleton->num_joints()) return InvalidArgument("pose fit: base pose has the wrong joint count");
  impl_->problem.Jacobian(x.data(), base, frame, residuals.data(), jacobian.empty() ? nullptr : jacobian.data());
  return Status::Ok();
}

}  // namespace rigsolve
