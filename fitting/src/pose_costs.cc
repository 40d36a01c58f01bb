#include "rigsolve/fitting/pose_costs.h"

#include <ceres/normal_prior.h>

#include <algorithm>
#include <limits>
#include <string>

namespace rigsolve {

PoseBlocks PoseBlocks::Create(const IkRig& rig, bool fit_translations, bool fit_scale) {
  PoseBlocks out;
  out.rig_ = &rig;
  const int nj = rig.skeleton().num_joints();
  out.num_params_ = rig.num_params();
  out.joints_.assign(nj, JointBlock{});
  std::vector<int> rot_at(nj, -1), trans_at(nj, -1), scale_at(nj, -1);  // flat offsets
  for (int j = 0; j < nj; ++j) {
    out.joints_[j].rotation = rig.joint(j).num_params();
    if (out.joints_[j].rotation > 0) rot_at[j] = rig.param_offset(j);
    if (j == rig.translated_root()) trans_at[j] = rig.translation_offset();
  }
  // The order PoseFitter documents: every extra translation, then every scale.
  for (int j = 0; j < nj; ++j) {
    if (fit_translations && out.joints_[j].rotation > 0 && trans_at[j] < 0) { trans_at[j] = out.num_params_; out.num_params_ += 3; }
  }
  for (int j = 0; j < nj; ++j) {
    if (fit_scale && out.joints_[j].rotation > 0) { scale_at[j] = out.num_params_; out.num_params_ += 1; }
  }
  for (int j = 0; j < nj; ++j) {
    JointBlock& jb = out.joints_[j];
    std::vector<int> params;
    for (int k = 0; k < jb.rotation; ++k) params.push_back(rot_at[j] + k);
    if (trans_at[j] >= 0) {
      jb.translation = static_cast<int>(params.size());
      for (int k = 0; k < 3; ++k) params.push_back(trans_at[j] + k);
    }
    if (scale_at[j] >= 0) {
      jb.scale = static_cast<int>(params.size());
      params.push_back(scale_at[j]);
    }
    if (params.empty()) continue;
    jb.block = static_cast<int>(out.block_joint_.size());
    out.block_joint_.push_back(j);
    out.block_params_.push_back(std::move(params));
  }
  return out;
}

double PoseBlocks::lower_bound(int b, int k) const {
  const int p = block_params_[b][k];
  return p < rig_->num_params() ? rig_->lower_bounds()[p] : -std::numeric_limits<double>::infinity();
}

double PoseBlocks::upper_bound(int b, int k) const {
  const int p = block_params_[b][k];
  return p < rig_->num_params() ? rig_->upper_bounds()[p] : std::numeric_limits<double>::infinity();
}

std::vector<std::vector<double>> PoseBlocks::SplitParams(std::span<const double> flat) const {
  std::vector<std::vector<double>> out(num_blocks());
  for (int b = 0; b < num_blocks(); ++b) {
    for (int p : block_params_[b]) out[b].push_back(p < static_cast<int>(flat.size()) ? flat[p] : 0.0);
  }
  return out;
}

std::vector<double> PoseBlocks::JoinParams(const std::vector<std::vector<double>>& blocks) const {
  std::vector<double> flat(num_params_, 0.0);
  for (int b = 0; b < num_blocks() && b < static_cast<int>(blocks.size()); ++b) {
    for (int k = 0; k < block_size(b); ++k) flat[block_params_[b][k]] = blocks[b][k];
  }
  return flat;
}

std::vector<double*> PoseBlocks::Pointers(std::span<const int> blocks, std::vector<std::vector<double>>& storage) const {
  std::vector<double*> out;
  out.reserve(blocks.size());
  for (int b : blocks) out.push_back(storage[b].data());
  return out;
}

void PoseBlocks::SetBounds(ceres::Problem* problem, std::vector<std::vector<double>>& storage) const {
  for (int b = 0; b < num_blocks(); ++b) {
    double* x = storage[b].data();
    if (!problem->HasParameterBlock(x)) continue;
    for (int k = 0; k < block_size(b); ++k) {
      if (std::isfinite(lower_bound(b, k))) problem->SetParameterLowerBound(x, k, lower_bound(b, k));
      if (std::isfinite(upper_bound(b, k))) problem->SetParameterUpperBound(x, k, upper_bound(b, k));
    }
  }
}

Pose PoseBlocks::ToPose(const std::vector<std::vector<double>>& blocks, const Pose& base) const {
  Pose pose = base;
  for (int b = 0; b < num_blocks() && b < static_cast<int>(blocks.size()); ++b) {
    const int j = block_joint_[b];
    pose.local[j] = Local<double>(j, blocks[b].data(), base.local[j]);
  }
  return pose;
}

namespace {

Status CheckSamples(const Skeleton& skeleton, std::vector<SkinSample>* samples) {
  if (samples->empty()) return InvalidArgument("skinned point: no sample");
  for (size_t c = 0; c < samples->size(); ++c) {
    SkinSample& s = (*samples)[c];
    const std::string who = "skinned point, sample " + std::to_string(c);
    if (!(s.beta >= 0) || !std::isfinite(s.beta)) return InvalidArgument(who + ": beta must be finite and >= 0");
    if (!s.rest.allFinite() || !s.center.allFinite()) return InvalidArgument(who + ": the rest position or centre holds NaN or Inf");
    if (!(s.blend >= 0 && s.blend <= 1)) return InvalidArgument(who + ": the blend factor must be in [0, 1]");
    double sum = 0;
    for (const auto& [joint, w] : s.influences) {
      if (joint < 0 || joint >= skeleton.num_joints()) return InvalidArgument(who + ": joint " + std::to_string(joint) + " is not in the skeleton");
      if (!(w >= 0) || !std::isfinite(w)) return InvalidArgument(who + ": weights must be finite and >= 0");
      sum += w;
    }
    if (!(sum > 0)) return InvalidArgument(who + ": its weights sum to zero");
    for (auto& influence : s.influences) influence.second /= sum;
  }
  return Status::Ok();
}

SkinSample VertexSample(const Points3d& rest, const SkinWeights& weights, int v, const Points3d* centers, double beta) {
  SkinSample s;
  s.rest = rest.row(v).transpose();
  s.beta = beta;
  if (centers) s.center = centers->row(v).transpose();
  for (int i = 0; i < weights.influences; ++i) {
    if (weights.weight(v, i) > 0) s.influences.push_back({weights.joint(v, i), weights.weight(v, i)});
  }
  return s;
}

Status CheckVertex(const Points3d& rest, const SkinWeights& weights, int v, const Points3d* centers, SkinningMethod method) {
  if (weights.num_vertices() != rest.rows()) return InvalidArgument("skinned point: the weights and the rest mesh have different vertex counts");
  if (v < 0 || v >= rest.rows()) return InvalidArgument("skinned point: vertex " + std::to_string(v) + " is not in the mesh");
  if (method == SkinningMethod::kCor && (!centers || centers->rows() != rest.rows())) {
    return InvalidArgument("skinned point: kCor needs one centre of rotation per vertex");
  }
  return Status::Ok();
}

}  // namespace

Result<SkinnedPoint> SkinnedPoint::Create(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                          std::vector<SkinSample> samples) {
  const Skeleton& skeleton = blocks.skeleton();
  if (base.num_joints() != skeleton.num_joints()) return InvalidArgument("skinned point: the base pose has the wrong joint count");
  if (method != SkinningMethod::kLbs && method != SkinningMethod::kDqs && method != SkinningMethod::kCor &&
      method != SkinningMethod::kBlend) {
    return InvalidArgument("skinned point: unknown skinning method");
  }
  RIGSOLVE_RETURN_IF_ERROR(CheckSamples(skeleton, &samples));
  SkinnedPoint out;
  out.layout_ = blocks;
  out.method_ = method;
  // The influences (compact, sorted) and every ancestor of theirs: the forward-kinematics chain.
  std::vector<int> influences;
  for (const SkinSample& s : samples) for (const auto& inf : s.influences) influences.push_back(inf.first);
  std::sort(influences.begin(), influences.end());
  influences.erase(std::unique(influences.begin(), influences.end()), influences.end());
  std::vector<uint8_t> needed(skeleton.num_joints(), 0);
  for (int j : influences) for (int a = j; a >= 0 && !needed[a]; a = skeleton.parent(a)) needed[a] = 1;
  std::vector<int> chain_of(skeleton.num_joints(), -1);
  for (int j = 0; j < skeleton.num_joints(); ++j) {  // depth-first: parents come first
    if (!needed[j]) continue;
    Chain link;
    link.joint = j;
    link.parent = skeleton.parent(j) >= 0 ? chain_of[skeleton.parent(j)] : -1;
    link.base = base.local[j];
    const int b = blocks.joint_block(j);
    if (b >= 0) {
      link.param = static_cast<int>(out.blocks_.size());
      out.blocks_.push_back(b);
      out.block_sizes_.push_back(blocks.block_size(b));
    }
    chain_of[j] = static_cast<int>(out.chain_.size());
    out.chain_.push_back(link);
  }
  std::vector<int> compact(skeleton.num_joints(), -1);
  for (size_t i = 0; i < influences.size(); ++i) {
    compact[influences[i]] = static_cast<int>(i);
    out.influence_chain_.push_back(chain_of[influences[i]]);
    out.inverse_bind_.push_back(skeleton.inverse_bind(influences[i]));
  }
  for (SkinSample& s : samples) {
    std::vector<uint16_t> idx;
    std::vector<double> w;
    for (const auto& [joint, weight] : s.influences) { idx.push_back(static_cast<uint16_t>(compact[joint])); w.push_back(weight); }
    out.sample_index_.push_back(std::move(idx));
    out.sample_weight_.push_back(std::move(w));
  }
  out.samples_ = std::move(samples);
  return out;
}

Result<SkinnedPoint> SkinnedPoint::ForVertex(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                             const Points3d& rest, const SkinWeights& weights, int v,
                                             const Points3d* centers, double blend) {
  RIGSOLVE_RETURN_IF_ERROR(CheckVertex(rest, weights, v, centers, method));
  SkinSample s = VertexSample(rest, weights, v, centers, 1.0);
  s.blend = blend;
  return Create(blocks, base, method, {std::move(s)});
}

Result<SkinnedPoint> SkinnedPoint::ForSurfacePoint(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                                   const Points3d& rest, const SkinWeights& weights,
                                                   const int vertices[3], const double barycentric[3],
                                                   const Points3d* centers) {
  std::vector<SkinSample> samples;
  double sum = 0;
  for (int c = 0; c < 3; ++c) {
    if (vertices[c] < 0) continue;
    RIGSOLVE_RETURN_IF_ERROR(CheckVertex(rest, weights, vertices[c], centers, method));
    if (!(barycentric[c] >= 0) || !std::isfinite(barycentric[c])) return InvalidArgument("skinned point: barycentric weights must be >= 0");
    sum += barycentric[c];
    samples.push_back(VertexSample(rest, weights, vertices[c], centers, barycentric[c]));
  }
  if (samples.empty()) return InvalidArgument("skinned point: a surface point needs at least one vertex");
  if (std::abs(sum - 1) > 1e-6) return InvalidArgument("skinned point: barycentric weights sum to " + std::to_string(sum) + ", not 1");
  return Create(blocks, base, method, std::move(samples));
}

Result<SkinnedPoint> SkinnedPoint::ForJointPoint(const PoseBlocks& blocks, const Pose& base, int joint,
                                                 const Eigen::Vector3d& offset) {
  const Skeleton& skeleton = blocks.skeleton();
  if (joint < 0 || joint >= skeleton.num_joints()) return InvalidArgument("skinned point: joint " + std::to_string(joint) + " is not in the skeleton");
  if (!offset.allFinite()) return InvalidArgument("skinned point: the offset holds NaN or Inf");
  const Eigen::Affine3d ib = skeleton.inverse_bind(joint);
  if (!(std::abs(ib.linear().determinant()) > 1e-12)) return InvalidArgument("skinned point: the joint's inverse bind matrix is singular");
  SkinSample s;
  s.rest = ib.inverse() * offset;  // bind-time model space: the point the joint alone carries to model * offset
  s.influences = {{joint, 1.0}};
  return Create(blocks, base, SkinningMethod::kLbs, {std::move(s)});
}

namespace {

struct SkinnedPointResidual {
  SkinnedPoint point;
  Eigen::Vector3d target;
  double sqrt_weight;
  template <typename T>
  bool operator()(T const* const* params, T* residuals) const {
    Vector3<T> p;
    if (!point(params, &p)) return false;
    for (int k = 0; k < 3; ++k) residuals[k] = (p[k] - T(target[k])) * T(sqrt_weight);
    return true;
  }
};

class BlockDifferenceCost final : public ceres::CostFunction {
 public:
  BlockDifferenceCost(int size, double weight) : size_(size), s_(std::sqrt(weight)) {
    set_num_residuals(size);
    mutable_parameter_block_sizes()->assign({size, size});
  }
  bool Evaluate(double const* const* x, double* r, double** jacobians) const override {
    for (int k = 0; k < size_; ++k) r[k] = s_ * (x[0][k] - x[1][k]);
    for (int b = 0; b < 2; ++b) {
      if (!jacobians || !jacobians[b]) continue;
      std::fill(jacobians[b], jacobians[b] + size_ * size_, 0.0);
      for (int k = 0; k < size_; ++k) jacobians[b][k * size_ + k] = b == 0 ? s_ : -s_;
    }
    return true;
  }

 private:
  int size_;
  double s_;
};

}  // namespace

ceres::CostFunction* MakeSkinnedPointCost(const SkinnedPoint& point, const Eigen::Vector3d& target, double weight) {
  if (point.blocks().empty()) return nullptr;
  // Stride 8: a joint's block holds 1-7 values and a vertex reads a few joints' blocks.
  auto* cost = new ceres::DynamicAutoDiffCostFunction<SkinnedPointResidual, 8>(
      new SkinnedPointResidual{point, target, std::sqrt(std::max(weight, 0.0))});
  for (int size : point.block_sizes()) cost->AddParameterBlock(size);
  cost->SetNumResiduals(3);
  return cost;
}

ceres::CostFunction* MakeBlockPriorCost(std::span<const double> center, double weight) {
  const int n = static_cast<int>(center.size());
  const Eigen::MatrixXd a = Eigen::MatrixXd::Identity(n, n) * std::sqrt(std::max(weight, 0.0));
  return new ceres::NormalPrior(a, Eigen::Map<const Eigen::VectorXd>(center.data(), n));
}

ceres::CostFunction* MakeBlockDifferenceCost(int size, double weight) { return new BlockDifferenceCost(size, std::max(weight, 0.0)); }

}  // namespace rigsolve
