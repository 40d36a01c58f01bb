#include "pose_fit_problem.h"

#include <ceres/jet.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <type_traits>

#include "rigsolve/rig/fk.h"

namespace rigsolve::fit_internal {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix34 = Eigen::Matrix<double, 3, 4>;
using Matrix43 = Eigen::Matrix<double, 4, 3>;
using Matrix36 = Eigen::Matrix<double, 3, 6>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
constexpr int kMaxBelow = 64;
constexpr int kMaxChunks = 8;

// Quaternions as coefficient vectors (x, y, z, w), Eigen's coeffs() order.
Eigen::Vector4d QMul(const Eigen::Vector4d& a, const Eigen::Vector4d& b) {
  Eigen::Vector4d r;
  r.head<3>() = a.w() * b.head<3>() + b.w() * a.head<3>() + a.head<3>().cross(b.head<3>());
  r.w() = a.w() * b.w() - a.head<3>().dot(b.head<3>());
  return r;
}
Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}
// p ⊗ q = LeftMatrix(p) q.
Eigen::Matrix4d LeftMatrix(const Eigen::Vector4d& p) {
  Eigen::Matrix4d m;
  m.topLeftCorner<3, 3>() = p.w() * Eigen::Matrix3d::Identity() + Skew(p.head<3>());
  m.topRightCorner<3, 1>() = p.head<3>();
  m.bottomLeftCorner<1, 3>() = -p.head<3>().transpose();
  m(3, 3) = p.w();
  return m;
}
// p ⊗ q = RightMatrix(q) p.
Eigen::Matrix4d RightMatrix(const Eigen::Vector4d& q) {
  Eigen::Matrix4d m;
  m.topLeftCorner<3, 3>() = q.w() * Eigen::Matrix3d::Identity() - Skew(q.head<3>());
  m.topRightCorner<3, 1>() = q.head<3>();
  m.bottomLeftCorner<1, 3>() = -q.head<3>().transpose();
  m(3, 3) = q.w();
  return m;
}
const Eigen::Vector4d kConjugate(-1, -1, -1, 1);

// LBS: feature h = Σ β w (S_j r, 1); ∂p = E h for a 3x4 generator E.
struct LbsMethod {
  using Feature = Eigen::Vector4d;
  static constexpr int kPair = 16, kGrad = 12;
  static void AddPair(double* dst, const Feature& a, const Feature& b, double w) {
    Eigen::Map<Eigen::Matrix4d>(dst).noalias() += (w * a) * b.transpose();
  }
  static void AddGrad(double* dst, const Feature& a, const Eigen::Vector3d& r, double w) {
    Eigen::Map<Matrix43>(dst).noalias() += (w * a) * r.transpose();
  }
  static Eigen::Vector3d Apply(const Feature& f, const Matrix34& e, const Vector6d&) { return e * f; }
  // Σ_r E_k G E_lᵀ (trace) and E_k · gradᵀ.
  static double HessianEntry(const double* g, const Matrix34& ek, const Vector6d&, const Matrix34& el, const Vector6d&) {
    const Eigen::Map<const Eigen::Matrix4d> gm(g);
    return (ek * gm * el.transpose()).trace();
  }
  static double GradientEntry(const double* g, const Matrix34& ek, const Vector6d&) {
    return (ek.cwiseProduct(Eigen::Map<const Matrix43>(g).transpose())).sum();
  }
};

// DQS: feature K = ∂p/∂ξ (3 x 6) for a twist ξ = (ω, v) applied to the influences in the subtree.
struct DqsMethod {
  using Feature = Matrix36;
  static constexpr int kPair = 36, kGrad = 6;
  static void AddPair(double* dst, const Feature& a, const Feature& b, double w) {
    Eigen::Map<Matrix6d>(dst).noalias() += (w * a.transpose()) * b;
  }
  static void AddGrad(double* dst, const Feature& a, const Eigen::Vector3d& r, double w) {
    Eigen::Map<Vector6d>(dst).noalias() += (w * a.transpose()) * r;
  }
  static Eigen::Vector3d Apply(const Feature& f, const Matrix34&, const Vector6d& xi) { return f * xi; }
  // The same products for the top feature K = [−[p]× | I] (see ComputeFeatures), in closed form.
  static void AddTopPair(double* dst, const Eigen::Vector3d& p, double w) {
    Eigen::Map<Matrix6d> g(dst);
    const Eigen::Matrix3d px = Skew(p);
    g.topLeftCorner<3, 3>().noalias() += w * (p.squaredNorm() * Eigen::Matrix3d::Identity() - p * p.transpose());
    g.topRightCorner<3, 3>() += w * px;
    g.bottomLeftCorner<3, 3>() -= w * px;
    g.bottomRightCorner<3, 3>().diagonal().array() += w;
  }
  static void AddTopBelowPair(double* dst, const Eigen::Vector3d& p, const Feature& b, double w) {
    Eigen::Map<Matrix6d> g(dst);
    for (int c = 0; c < 6; ++c) g.col(c).head<3>() += w * p.cross(b.col(c));
    g.bottomRows<3>() += w * b;
  }
  static void AddTopGrad(double* dst, const Eigen::Vector3d& p, const Eigen::Vector3d& r, double w) {
    Eigen::Map<Vector6d> g(dst);
    g.head<3>() += w * p.cross(r);
    g.tail<3>() += w * r;
  }
  static double HessianEntry(const double* g, const Matrix34&, const Vector6d& xk, const Matrix34&, const Vector6d& xl) {
    return xk.dot(Eigen::Map<const Matrix6d>(g) * xl);
  }
  static double GradientEntry(const double* g, const Matrix34&, const Vector6d& xk) {
    return xk.dot(Eigen::Map<const Vector6d>(g));
  }
};

// K = (∂p/∂B) (∂B/∂ξ) for a blend B restricted to a subtree: ∂B.real = ½ ω̂ ⊗ B.real,
// ∂B.dual = ½ (ω̂ ⊗ B.dual + v̂ ⊗ B.real).
Matrix36 DqsFeature(const Matrix34& d_real, const Matrix34& d_dual, const Eigen::Vector4d& b_real,
                    const Eigen::Vector4d& b_dual) {
  const Matrix43 rr = RightMatrix(b_real).leftCols<3>();
  const Matrix43 rd = RightMatrix(b_dual).leftCols<3>();
  Matrix36 k;
  k.leftCols<3>() = 0.5 * (d_real * rr + d_dual * rd);
  k.rightCols<3>() = 0.5 * (d_dual * rr);
  return k;
}

}  // namespace

struct PoseFitProblem::Scratch : JointState {
  std::vector<std::vector<double>> chunk_acc;
  std::vector<FrameStats> chunk_stats;
  std::vector<uint8_t> chunk_ok;
  std::vector<double> pair_blocks;   // per active joint pair
  std::vector<double> grad_blocks;   // per slot
  std::vector<int> pair_of;          // slot a * F + slot b (a <= b) -> active pair, or -1
  std::vector<std::pair<int, int>> active_pairs;
};

PoseFitProblem::PoseFitProblem() = default;
PoseFitProblem::~PoseFitProblem() = default;
PoseFitProblem::PoseFitProblem(PoseFitProblem&&) noexcept = default;
PoseFitProblem& PoseFitProblem::operator=(PoseFitProblem&&) noexcept = default;

Status PoseFitProblem::Init(const Skeleton& skeleton, const IkRig& rig, bool fit_translations, bool fit_scale,
                            SkinningMethod method, std::vector<Sample> samples, std::vector<int> influence_joints,
                            std::vector<double> influence_weights, std::vector<int> observation_samples_begin,
                            std::vector<double> confidence, int threads) {
  skeleton_ = &skeleton;
  rig_ = &rig;
  method_ = method;
  samples_ = std::move(samples);
  infl_joint_ = std::move(influence_joints);
  infl_weight_ = std::move(influence_weights);
  confidence_ = std::move(confidence);
  const int nj = skeleton.num_joints();

  // Parameter layout: the rig's, then extra translations and scales.
  num_params_ = rig.num_params();
  joints_.assign(nj, JointLayout{});
  slot_joint_.clear();
  for (int j = 0; j < nj; ++j) {
    JointLayout& l = joints_[j];
    l.rot_count = rig.joint(j).num_params();
    l.rot_offset = l.rot_count > 0 ? rig.param_offset(j) : -1;
    if (j == rig.translated_root()) l.trans_offset = rig.translation_offset();
  }
  for (int j = 0; j < nj; ++j) {
    JointLayout& l = joints_[j];
    if (fit_translations && l.rot_count > 0 && l.trans_offset < 0) { l.trans_offset = num_params_; num_params_ += 3; }
  }
  for (int j = 0; j < nj; ++j) {
    JointLayout& l = joints_[j];
    if (fit_scale && l.rot_count > 0) { l.scale_offset = num_params_; num_params_ += 1; }
  }
  param_slot_.assign(num_params_, -1);
  slot_params_.clear();
  for (int j = 0; j < nj; ++j) {
    JointLayout& l = joints_[j];
    std::vector<int> params;
    for (int k = 0; k < l.rot_count; ++k) params.push_back(l.rot_offset + k);
    if (l.trans_offset >= 0) for (int k = 0; k < 3; ++k) params.push_back(l.trans_offset + k);
    if (l.scale_offset >= 0) params.push_back(l.scale_offset);
    if (params.empty()) continue;
    l.slot = static_cast<int>(slot_joint_.size());
    slot_joint_.push_back(j);
    for (int p : params) param_slot_[p] = l.slot;
    slot_params_.push_back(std::move(params));
  }
  const int num_slots = static_cast<int>(slot_joint_.size());

  // Static derivative structure of every observation.
  const int num_obs = static_cast<int>(observation_samples_begin.size()) - 1;
  obs_.assign(num_obs, ObservationInfo{});
  infl_mask_.assign(infl_joint_.size(), 0);
  below_slot_.clear(); below_joint_.clear(); mixed_index_.clear(); pair_index_.clear();
  std::map<std::pair<int, int>, int> mixed_map, pair_map;
  mixed_key_.clear(); pair_key_.clear();
  top_used_.assign(nj, 0);
  std::vector<uint8_t> slot_observed(num_slots, 0);
  auto contains = [&](int a, int j) { return a <= j && j < skeleton.subtree_end(a); };
  for (int o = 0; o < num_obs; ++o) {
    ObservationInfo& info = obs_[o];
    info.first_sample = observation_samples_begin[o];
    info.num_samples = observation_samples_begin[o + 1] - info.first_sample;
    std::vector<int> terms;
    for (int c = info.first_sample; c < info.first_sample + info.num_samples; ++c) {
      for (int t = 0; t < samples_[c].num_influences; ++t) terms.push_back(infl_joint_[samples_[c].first_influence + t]);
    }
    int lca = terms.empty() ? -1 : terms[0];
    while (lca >= 0 && !std::all_of(terms.begin(), terms.end(), [&](int j) { return contains(lca, j); })) {
      lca = skeleton.parent(lca);
    }
    info.lca = lca;
    std::vector<int> below;
    for (int j : terms) {
      for (int v = j; v != lca && v >= 0; v = skeleton.parent(v)) {
        if (joints_[v].slot >= 0) below.push_back(v);
      }
    }
    std::sort(below.begin(), below.end());
    below.erase(std::unique(below.begin(), below.end()), below.end());
    if (static_cast<int>(below.size()) > kMaxBelow) {
      return InvalidArgument("observation " + std::to_string(o) + ": its influences span more than " +
                             std::to_string(kMaxBelow) + " parameterised joints below their common ancestor");
    }
    const bool observed = confidence_[o] > 0;
    info.first_below = static_cast<int>(below_slot_.size());
    info.num_below = static_cast<int>(below.size());
    for (int v : below) {
      const int s = joints_[v].slot;
      below_slot_.push_back(s);
      below_joint_.push_back(v);
      if (observed) slot_observed[s] = 1;
      int m = -1;
      if (lca >= 0) {
        auto [it, inserted] = mixed_map.emplace(std::make_pair(s, lca), static_cast<int>(mixed_key_.size()));
        if (inserted) mixed_key_.push_back({s, lca});
        m = it->second;
      }
      mixed_index_.push_back(m);
    }
    info.first_pair = static_cast<int>(pair_index_.size());
    for (int a = 0; a < info.num_below; ++a) {
      for (int b = a; b < info.num_below; ++b) {
        const std::pair<int, int> key(joints_[below[a]].slot, joints_[below[b]].slot);
        auto [it, inserted] = pair_map.emplace(key, static_cast<int>(pair_key_.size()));
        if (inserted) pair_key_.push_back(key);
        pair_index_.push_back(it->second);
      }
    }
    for (int c = info.first_sample; c < info.first_sample + info.num_samples; ++c) {
      for (int t = 0; t < samples_[c].num_influences; ++t) {
        const int i = samples_[c].first_influence + t;
        uint64_t mask = 0;
        for (int b = 0; b < info.num_below; ++b) {
          if (contains(below[b], infl_joint_[i])) mask |= uint64_t{1} << b;
        }
        infl_mask_[i] = mask;
      }
    }
    if (lca >= 0) top_used_[lca] = 1;
    if (lca >= 0 && observed) {
      for (int v = lca; v >= 0; v = skeleton.parent(v)) {
        if (joints_[v].slot >= 0) slot_observed[joints_[v].slot] = 1;
      }
    }
  }
  num_mixed_ = static_cast<int>(mixed_key_.size());
  num_pairs_ = static_cast<int>(pair_key_.size());
  anc_slots_.assign(nj, {});
  for (int j = 0; j < nj; ++j) {
    for (int v = j; v >= 0; v = skeleton.parent(v)) {
      if (joints_[v].slot >= 0) anc_slots_[j].push_back(joints_[v].slot);
    }
    std::reverse(anc_slots_[j].begin(), anc_slots_[j].end());
  }
  unobserved_.assign(num_params_, 0);
  for (int p = 0; p < num_params_; ++p) unobserved_[p] = slot_observed[param_slot_[p]] ? 0 : 1;

  obs_slots_.clear();
  obs_slots_begin_.assign(1, 0);
  for (int o = 0; o < num_obs; ++o) {
    const ObservationInfo& info = obs_[o];
    std::vector<int> slots = info.lca >= 0 ? anc_slots_[info.lca] : std::vector<int>{};
    for (int b = 0; b < info.num_below; ++b) slots.push_back(below_slot_[info.first_below + b]);
    std::sort(slots.begin(), slots.end());
    slots.erase(std::unique(slots.begin(), slots.end()), slots.end());
    obs_slots_.insert(obs_slots_.end(), slots.begin(), slots.end());
    obs_slots_begin_.push_back(static_cast<int>(obs_slots_.size()));
  }

  scratch_ = std::make_unique<Scratch>();
  Scratch& s = *scratch_;
  static_cast<JointState&>(s) = MakeJointState();
  // Joint pairs the normal equations can touch.
  s.pair_of.assign(static_cast<size_t>(num_slots) * num_slots, -1);
  auto activate = [&](int a, int b) {
    int& idx = s.pair_of[static_cast<size_t>(a) * num_slots + b];
    if (idx < 0) { idx = static_cast<int>(s.active_pairs.size()); s.active_pairs.push_back({a, b}); }
  };
  for (int j = 0; j < nj; ++j) {
    if (!top_used_[j]) continue;
    for (size_t x = 0; x < anc_slots_[j].size(); ++x)
      for (size_t y = x; y < anc_slots_[j].size(); ++y) activate(anc_slots_[j][x], anc_slots_[j][y]);
  }
  for (const auto& [d, lca] : mixed_key_) for (int a : anc_slots_[lca]) activate(a, d);
  for (const auto& [a, b] : pair_key_) activate(a, b);

  num_chunks_ = std::clamp(num_obs / 64, 1, kMaxChunks);
  const int per_pair = method == SkinningMethod::kDqs ? DqsMethod::kPair : LbsMethod::kPair;
  const int per_grad = method == SkinningMethod::kDqs ? DqsMethod::kGrad : LbsMethod::kGrad;
  const size_t acc_size = static_cast<size_t>(nj) * (per_pair + per_grad) + static_cast<size_t>(num_mixed_ + num_pairs_) * per_pair +
                          static_cast<size_t>(num_slots) * per_grad;
  s.chunk_acc.assign(num_chunks_, std::vector<double>(acc_size, 0.0));
  s.chunk_stats.assign(num_chunks_, FrameStats{});
  s.chunk_ok.assign(num_chunks_, 1);
  s.pair_blocks.assign(s.active_pairs.size() * per_pair, 0.0);
  s.grad_blocks.assign(static_cast<size_t>(num_slots) * per_grad, 0.0);
  pool_.reset();
  if (threads > 1 && num_chunks_ > 1) pool_ = std::make_unique<ThreadPool>(std::min(threads, num_chunks_));

  rest_params_ = PoseToParams(RestPose(skeleton));
  return Status::Ok();
}

std::vector<double> PoseFitProblem::PoseToParams(const Pose& pose) const {
  std::vector<double> x(num_params_, 0.0);
  rig_->PoseToParams(pose, x.data());
  for (int j = 0; j < skeleton_->num_joints(); ++j) {
    const JointLayout& l = joints_[j];
    const Transform<double>& rest = skeleton_->rest_local(j);
    if (l.trans_offset >= 0 && j != rig_->translated_root()) {
      const Eigen::Vector3d t = pose.local[j].translation - rest.translation;
      for (int k = 0; k < 3; ++k) x[l.trans_offset + k] = t[k];
    }
    if (l.scale_offset >= 0) {
      const double ratio = (pose.local[j].scale.array() / rest.scale.array()).mean();
      x[l.scale_offset] = ratio > 0 ? std::log(ratio) : 0.0;
    }
  }
  return x;
}

void PoseFitProblem::ParamsToPose(const double* x, Pose* pose) const {
  rig_->ParamsToPose<double>(x, pose);
  for (int j = 0; j < skeleton_->num_joints(); ++j) {
    const JointLayout& l = joints_[j];
    const Transform<double>& rest = skeleton_->rest_local(j);
    if (l.trans_offset >= 0 && j != rig_->translated_root()) {
      pose->local[j].translation = rest.translation + Eigen::Vector3d(x[l.trans_offset], x[l.trans_offset + 1], x[l.trans_offset + 2]);
    }
    if (l.scale_offset >= 0) pose->local[j].scale = rest.scale * std::exp(x[l.scale_offset]);
  }
}

JointState PoseFitProblem::MakeJointState() const {
  const int nj = skeleton_->num_joints();
  JointState s;
  s.pose = RestPose(*skeleton_);
  s.model.resize(nj);
  s.skinning.resize(nj);
  s.split.resize(nj);
  s.gen_e.assign(num_params_, Matrix34::Zero());
  s.gen_xi.assign(num_params_, Vector6d::Zero());
  return s;
}

void PoseFitProblem::PrepareJoints(const double* x, const Pose& base, JointState* state) const {
  JointState& s = *state;
  s.pose.local = base.local;
  ParamsToPose(x, &s.pose);
  LocalToModel<double>(*skeleton_, s.pose.local, s.model);
  SkinningMatrices<double>(*skeleton_, s.model, s.skinning);
  if (method_ == SkinningMethod::kDqs) {
    for (int j = 0; j < skeleton_->num_joints(); ++j) s.split[j] = SplitRigidStretch<double>(s.skinning[j]);
  }
  using Jet = ceres::Jet<double, 3>;
  for (size_t slot = 0; slot < slot_joint_.size(); ++slot) {
    const int j = slot_joint_[slot];
    const JointLayout& l = joints_[j];
    const int parent = skeleton_->parent(j);
    const Eigen::Matrix3d parent_linear = parent < 0 ? Eigen::Matrix3d::Identity() : Eigen::Matrix3d(s.model[parent].linear());
    const Eigen::Matrix3d inv_linear = s.model[j].linear().inverse();
    const Eigen::Vector3d inv_translation = -inv_linear * s.model[j].translation();
    const Transform<double>& local = s.pose.local[j];
    const Eigen::Matrix3d rotation = local.rotation.toRotationMatrix();
    // E = model_parent · ∂local · model_j⁻¹ for a derivative ∂local = [dl | dt] (parent space).
    auto generator = [&](const Eigen::Matrix3d& dl, const Eigen::Vector3d& dt, int p) {
      const Eigen::Matrix3d a = parent_linear * dl;
      Matrix34 e;
      e.leftCols<3>() = a * inv_linear;
      e.col(3) = a * inv_translation + parent_linear * dt;
      s.gen_e[p] = e;
      const Eigen::Matrix3d w = 0.5 * (e.leftCols<3>() - e.leftCols<3>().transpose());
      s.gen_xi[p] << w(2, 1), w(0, 2), w(1, 0), e.col(3);
    };
    if (l.rot_count > 0) {
      Jet p[3];
      for (int k = 0; k < l.rot_count; ++k) p[k] = Jet(x[l.rot_offset + k], k);
      const Quaternion<Jet> q = skeleton_->rest_local(j).rotation.cast<Jet>() * rig_->JointDelta<Jet>(j, p);
      const Matrix3<Jet> r = q.toRotationMatrix();
      for (int k = 0; k < l.rot_count; ++k) {
        Eigen::Matrix3d dr;
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) dr(a, b) = r(a, b).v[k];
        generator(dr * local.scale.asDiagonal(), Eigen::Vector3d::Zero(), l.rot_offset + k);
      }
    }
    if (l.trans_offset >= 0) {
      for (int k = 0; k < 3; ++k) generator(Eigen::Matrix3d::Zero(), Eigen::Vector3d::Unit(k), l.trans_offset + k);
    }
    if (l.scale_offset >= 0) generator(rotation * local.scale.asDiagonal(), Eigen::Vector3d::Zero(), l.scale_offset);
  }
}

namespace {

// The skinned position of observation o and its features (see the file comment of the header).
template <class M>
struct Features {
  Eigen::Vector3d p;
  typename M::Feature top;
  typename M::Feature below[kMaxBelow];
};

}  // namespace

// Computes features for one observation; templated per method by a small dispatcher below.
template <class M>
static void ComputeFeatures(const ObservationInfo& info, const std::vector<Sample>& samples,
                            const std::vector<int>& infl_joint, const std::vector<double>& infl_weight,
                            const std::vector<uint64_t>& infl_mask, const std::vector<Affine3<double>>& skinning,
                            const std::vector<JointRigidStretch<double>>& split, Features<M>* f) {
  f->top.setZero();
  for (int b = 0; b < info.num_below; ++b) f->below[b].setZero();
  if constexpr (std::is_same_v<M, LbsMethod>) {
    for (int c = info.first_sample; c < info.first_sample + info.num_samples; ++c) {
      const Sample& smp = samples[c];
      for (int t = 0; t < smp.num_influences; ++t) {
        const int i = smp.first_influence + t;
        Eigen::Vector4d phi;
        phi.head<3>() = skinning[infl_joint[i]] * smp.rest;
        phi.w() = 1;
        phi *= smp.beta * infl_weight[i];
        f->top += phi;
        for (uint64_t m = infl_mask[i]; m; m &= m - 1) f->below[__builtin_ctzll(m)] += phi;
      }
    }
    f->p = f->top.template head<3>();
  } else {
    f->p.setZero();
    Eigen::Vector4d below_real[kMaxBelow], below_dual[kMaxBelow];
    for (int c = info.first_sample; c < info.first_sample + info.num_samples; ++c) {
      const Sample& smp = samples[c];
      const int first = smp.first_influence, k = smp.num_influences;
      int pivot = first;
      for (int i = first + 1; i < first + k; ++i) if (infl_weight[pivot] < infl_weight[i]) pivot = i;
      const Eigen::Vector4d pivot_real = split[infl_joint[pivot]].dq.real.coeffs();
      Eigen::Vector4d b0 = Eigen::Vector4d::Zero(), be = Eigen::Vector4d::Zero();
      Eigen::Matrix3d stretch = Eigen::Matrix3d::Zero();
      for (int b = 0; b < info.num_below; ++b) { below_real[b].setZero(); below_dual[b].setZero(); }
      for (int i = first; i < first + k; ++i) {
        const JointRigidStretch<double>& js = split[infl_joint[i]];
        const double w = infl_weight[i];
        const double sw = pivot_real.dot(js.dq.real.coeffs()) < 0 ? -w : w;
        b0 += sw * js.dq.real.coeffs();
        be += sw * js.dq.dual.coeffs();
        stretch += w * js.stretch;
        for (uint64_t m = infl_mask[i]; m; m &= m - 1) {
          const int b = __builtin_ctzll(m);
          below_real[b] += sw * js.dq.real.coeffs();
          below_dual[b] += sw * js.dq.dual.coeffs();
        }
      }
      const Eigen::Vector3d y = stretch * smp.rest;
      const double n2 = b0.squaredNorm();
      if (!(n2 > 1e-16)) {  // the weights cancel: the pivot's rigid motion, no derivative
        const DualQuaternion<double>& dq = split[infl_joint[pivot]].dq;
        f->p += smp.beta * (dq.real * y + dq.Translation());
        continue;
      }
      const Eigen::Vector4d yq(y.x(), y.y(), y.z(), 0);
      const Eigen::Vector4d b0c = b0.cwiseProduct(kConjugate);
      const Eigen::Vector4d u = QMul(yq, b0c), w = QMul(b0, yq);
      const Eigen::Vector3d rotated = QMul(w, b0c).head<3>() / n2;
      const Eigen::Vector3d translation = 2 * QMul(be, b0c).head<3>() / n2;
      f->p += smp.beta * (rotated + translation);
      if (info.num_below == 0) continue;  // the top feature needs no ∂p/∂B (below)
      const Eigen::RowVector4d dn = 2 * b0.transpose() / n2;
      const Eigen::Matrix4d conj = kConjugate.asDiagonal();
      Matrix34 d_real = (RightMatrix(u) + LeftMatrix(w) * conj).topRows<3>() / n2 - rotated * dn;
      d_real += 2 * (LeftMatrix(be) * conj).topRows<3>() / n2 - translation * dn;
      const Matrix34 d_dual = 2 * RightMatrix(b0c).topRows<3>() / n2;
      for (int b = 0; b < info.num_below; ++b) {
        f->below[b] += smp.beta * DqsFeature(d_real, d_dual, below_real[b], below_dual[b]);
      }
    }
    // Every influence moved by one twist moves the normalised blend rigidly (B -> ξ ⊗ B), so the top
    // feature is the rigid motion's own derivative at p, pivots and cancelling weights included.
    f->top.template leftCols<3>() = -Skew(f->p);
    f->top.template rightCols<3>().setIdentity();
  }
}

template <class M>
void PoseFitProblem::EvaluateT(const Points3d& y, const uint8_t* missing, const RobustLoss& loss, Eigen::MatrixXd* h,
                               Eigen::VectorXd* g, FrameStats* stats) {
  Scratch& s = *scratch_;
  const int nj = skeleton_->num_joints();
  const int num_slots = static_cast<int>(slot_joint_.size());
  const bool normal = h != nullptr;
  const size_t top_grad_at = static_cast<size_t>(nj) * M::kPair;
  const size_t mixed_at = top_grad_at + static_cast<size_t>(nj) * M::kGrad;
  const size_t pair_at = mixed_at + static_cast<size_t>(num_mixed_) * M::kPair;
  const size_t below_grad_at = pair_at + static_cast<size_t>(num_pairs_) * M::kPair;
  const int num_obs = num_observations();
  auto task = [&](int chunk) {
    std::vector<double>& acc = s.chunk_acc[chunk];
    if (normal) std::fill(acc.begin(), acc.end(), 0.0);
    FrameStats st;
    bool ok = true;
    Features<M> f;
    const int begin = static_cast<int>(static_cast<int64_t>(num_obs) * chunk / num_chunks_);
    const int end = static_cast<int>(static_cast<int64_t>(num_obs) * (chunk + 1) / num_chunks_);
    for (int o = begin; o < end; ++o) {
      const double conf = confidence_[o];
      if (!(conf > 0) || (missing && missing[o])) continue;
      const ObservationInfo& info = obs_[o];
      ComputeFeatures<M>(info, samples_, infl_joint_, infl_weight_, infl_mask_, s.skinning, s.split, &f);
      const Eigen::Vector3d r = f.p - y.row(o).transpose();
      const double sq = r.squaredNorm();
      double drho = 1;
      const double rho = RobustRho(loss, sq, &drho);
      st.cost += 0.5 * conf * rho;
      st.sum_sq += sq;
      st.max_sq = std::max(st.max_sq, sq);
      ++st.observed;
      if (!std::isfinite(sq)) ok = false;
      if (!normal) continue;
      const double w = conf * drho;
      double* a = acc.data();
      if (info.lca >= 0) {
        if constexpr (std::is_same_v<M, DqsMethod>) {
          M::AddTopPair(a + static_cast<size_t>(info.lca) * M::kPair, f.p, w);
          M::AddTopGrad(a + top_grad_at + static_cast<size_t>(info.lca) * M::kGrad, f.p, r, w);
        } else {
          M::AddPair(a + static_cast<size_t>(info.lca) * M::kPair, f.top, f.top, w);
          M::AddGrad(a + top_grad_at + static_cast<size_t>(info.lca) * M::kGrad, f.top, r, w);
        }
      }
      int pair = info.first_pair;
      for (int b = 0; b < info.num_below; ++b) {
        const int e = info.first_below + b;
        if (mixed_index_[e] >= 0) {
          double* dst = a + mixed_at + static_cast<size_t>(mixed_index_[e]) * M::kPair;
          if constexpr (std::is_same_v<M, DqsMethod>) {
            M::AddTopBelowPair(dst, f.p, f.below[b], w);
          } else {
            M::AddPair(dst, f.top, f.below[b], w);
          }
        }
        M::AddGrad(a + below_grad_at + static_cast<size_t>(below_slot_[e]) * M::kGrad, f.below[b], r, w);
        for (int c = b; c < info.num_below; ++c, ++pair) {
          M::AddPair(a + pair_at + static_cast<size_t>(pair_index_[pair]) * M::kPair, f.below[b], f.below[c], w);
        }
      }
    }
    s.chunk_stats[chunk] = st;
    s.chunk_ok[chunk] = ok;
  };
  if (pool_) {
    pool_->ParallelFor(num_chunks_, task);
  } else {
    for (int c = 0; c < num_chunks_; ++c) task(c);
  }
  // Reduce in chunk order (the same for every thread count).
  *stats = FrameStats{};
  bool ok = true;
  for (int c = 0; c < num_chunks_; ++c) {
    stats->cost += s.chunk_stats[c].cost;
    stats->sum_sq += s.chunk_stats[c].sum_sq;
    stats->max_sq = std::max(stats->max_sq, s.chunk_stats[c].max_sq);
    stats->observed += s.chunk_stats[c].observed;
    ok = ok && s.chunk_ok[c];
  }
  if (!ok) stats->cost = std::numeric_limits<double>::infinity();
  if (!normal) return;
  std::vector<double>& acc = s.chunk_acc[0];
  for (int c = 1; c < num_chunks_; ++c) {
    const std::vector<double>& other = s.chunk_acc[c];
    for (size_t i = 0; i < acc.size(); ++i) acc[i] += other[i];
  }
  // Push the slots to the joint pairs.
  std::fill(s.pair_blocks.begin(), s.pair_blocks.end(), 0.0);
  std::fill(s.grad_blocks.begin(), s.grad_blocks.end(), 0.0);
  auto pair_block = [&](int a, int b) {
    return s.pair_blocks.data() + static_cast<size_t>(s.pair_of[static_cast<size_t>(a) * num_slots + b]) * M::kPair;
  };
  auto add = [](double* dst, const double* src, int n) { for (int i = 0; i < n; ++i) dst[i] += src[i]; };
  for (int j = 0; j < nj; ++j) {
    if (!top_used_[j]) continue;
    const std::vector<int>& anc = anc_slots_[j];
    for (size_t x = 0; x < anc.size(); ++x) {
      add(s.grad_blocks.data() + static_cast<size_t>(anc[x]) * M::kGrad, acc.data() + top_grad_at + static_cast<size_t>(j) * M::kGrad, M::kGrad);
      for (size_t z = x; z < anc.size(); ++z) add(pair_block(anc[x], anc[z]), acc.data() + static_cast<size_t>(j) * M::kPair, M::kPair);
    }
  }
  for (int m = 0; m < num_mixed_; ++m) {
    const auto& [d, lca] = mixed_key_[m];
    for (int a : anc_slots_[lca]) add(pair_block(a, d), acc.data() + mixed_at + static_cast<size_t>(m) * M::kPair, M::kPair);
  }
  for (int p = 0; p < num_pairs_; ++p) {
    add(pair_block(pair_key_[p].first, pair_key_[p].second), acc.data() + pair_at + static_cast<size_t>(p) * M::kPair, M::kPair);
  }
  add(s.grad_blocks.data(), acc.data() + below_grad_at, num_slots * M::kGrad);
  // Map the joint pairs to parameters.
  h->setZero(num_params_, num_params_);
  g->setZero(num_params_);
  for (size_t i = 0; i < s.active_pairs.size(); ++i) {
    const auto& [a, b] = s.active_pairs[i];
    const double* block = s.pair_blocks.data() + i * M::kPair;
    for (int k : slot_params_[a]) {
      for (int l : slot_params_[b]) {
        const double v = M::HessianEntry(block, s.gen_e[k], s.gen_xi[k], s.gen_e[l], s.gen_xi[l]);
        if (a == b) {
          (*h)(k, l) = v;
        } else {
          (*h)(k, l) = v;
          (*h)(l, k) = v;
        }
      }
    }
  }
  for (int a = 0; a < num_slots; ++a) {
    for (int k : slot_params_[a]) (*g)(k) = M::GradientEntry(s.grad_blocks.data() + static_cast<size_t>(a) * M::kGrad, s.gen_e[k], s.gen_xi[k]);
  }
  // A diagonal block a == b accumulates Σ h_a h_aᵀ, symmetric for LBS but its DQS map ξᵀ G ξ is
  // symmetric too; symmetrise against rounding.
  *h = 0.5 * (*h + h->transpose()).eval();
}

bool PoseFitProblem::Evaluate(const double* x, const Pose& base, const Points3d& y, const uint8_t* missing,
                              const RobustLoss& loss, Eigen::MatrixXd* h, Eigen::VectorXd* g, FrameStats* stats) {
  PrepareJoints(x, base, scratch_.get());
  if (method_ == SkinningMethod::kDqs) {
    EvaluateT<DqsMethod>(y, missing, loss, h, g, stats);
  } else {
    EvaluateT<LbsMethod>(y, missing, loss, h, g, stats);
  }
  if (!std::isfinite(stats->cost)) return false;
  if (h && !(h->allFinite() && g->allFinite())) return false;
  return true;
}

template <class M>
void PoseFitProblem::JacobianT(const Points3d& y, double* residuals, double* jacobian) {
  Scratch& s = *scratch_;
  Features<M> f;
  const int n = num_params_;
  for (int o = 0; o < num_observations(); ++o) {
    const ObservationInfo& info = obs_[o];
    const double sc = std::sqrt(std::max(confidence_[o], 0.0));
    ComputeFeatures<M>(info, samples_, infl_joint_, infl_weight_, infl_mask_, s.skinning, s.split, &f);
    const Eigen::Vector3d r = sc * (f.p - y.row(o).transpose());
    for (int k = 0; k < 3; ++k) residuals[3 * o + k] = r[k];
    if (!jacobian) continue;
    for (int p = 0; p < n; ++p) {
      const int j = slot_joint_[param_slot_[p]];
      const typename M::Feature* feature = nullptr;
      if (info.lca >= 0 && j <= info.lca && info.lca < skeleton_->subtree_end(j)) feature = &f.top;
      for (int b = 0; b < info.num_below && !feature; ++b) {
        if (below_joint_[info.first_below + b] == j) feature = &f.below[b];
      }
      const Eigen::Vector3d d = feature ? Eigen::Vector3d(sc * M::Apply(*feature, s.gen_e[p], s.gen_xi[p])) : Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) jacobian[static_cast<size_t>(3 * o + k) * n + p] = d[k];
    }
  }
}

void PoseFitProblem::Jacobian(const double* x, const Pose& base, const Points3d& y, double* residuals, double* jacobian) {
  PrepareJoints(x, base, scratch_.get());
  if (method_ == SkinningMethod::kDqs) {
    JacobianT<DqsMethod>(y, residuals, jacobian);
  } else {
    JacobianT<LbsMethod>(y, residuals, jacobian);
  }
}

}  // namespace rigsolve::fit_internal

namespace rigsolve::fit_internal {

template <class M>
void PoseFitProblem::ObservationJacobianT(int o, const JointState& s, const Eigen::Vector3d& y, double* residual,
                                          double* const* jacobians) const {
  const ObservationInfo& info = obs_[o];
  Features<M> f;
  ComputeFeatures<M>(info, samples_, infl_joint_, infl_weight_, infl_mask_, s.skinning, s.split, &f);
  Eigen::Map<Eigen::Vector3d> r(residual);
  r = f.p - y;
  if (!jacobians) return;
  const std::span<const int> slots = observation_slots(o);
  for (size_t i = 0; i < slots.size(); ++i) {
    if (!jacobians[i]) continue;
    const int j = slot_joint_[slots[i]];
    const typename M::Feature* feature = nullptr;
    if (info.lca >= 0 && j <= info.lca && info.lca < skeleton_->subtree_end(j)) feature = &f.top;
    for (int b = 0; b < info.num_below && !feature; ++b) {
      if (below_joint_[info.first_below + b] == j) feature = &f.below[b];
    }
    const std::vector<int>& params = slot_params_[slots[i]];
    const int size = static_cast<int>(params.size());
    for (int k = 0; k < size; ++k) {
      const Eigen::Vector3d d = feature ? M::Apply(*feature, s.gen_e[params[k]], s.gen_xi[params[k]]) : Eigen::Vector3d::Zero();
      for (int r = 0; r < 3; ++r) jacobians[i][r * size + k] = d[r];
    }
  }
}

void PoseFitProblem::ObservationJacobian(int o, const JointState& state, const Eigen::Vector3d& y, double* residual,
                                         double* const* jacobians) const {
  if (method_ == SkinningMethod::kDqs) {
    ObservationJacobianT<DqsMethod>(o, state, y, residual, jacobians);
  } else {
    ObservationJacobianT<LbsMethod>(o, state, y, residual, jacobians);
  }
}

}  // namespace rigsolve::fit_internal
