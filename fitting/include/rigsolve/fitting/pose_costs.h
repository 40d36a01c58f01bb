// Pose-fit residuals as public Ceres cost functions: the differentiable skinning layer.
//
//   PoseBlocks blocks = PoseBlocks::Create(rig);                  // one parameter block per moving joint
//   std::vector<std::vector<double>> x = blocks.SplitParams(rig.RestParams());
//   Result<SkinnedPoint> hand = SkinnedPoint::ForVertex(blocks, RestPose(skeleton), SkinningMethod::kDqs,
//                                                       rest, weights, vertex);
//   ceres::Problem problem;
//   problem.AddResidualBlock(MakeSkinnedPointCost(*hand, observed, 1.0), new ceres::HuberLoss(0.01),
//                            blocks.Pointers(hand->blocks(), x));
//   blocks.SetBounds(&problem, x);                                  // the rig's limits as box bounds
//   ceres::Solver::Options options;  ceres::Solver::Summary summary;
//   ceres::Solve(options, &problem, &summary);
//   Pose pose = blocks.ToPose(x, RestPose(skeleton));
//
// Parameters. A pose fit's parameter vector (PoseFitter's layout: an IkRig's parameters, then a local
// translation per free joint when fit_translations, then a log uniform scale per free joint when
// fit_scale) is grouped into one block per joint that has any: [the joint's rotation parameters (ik_rig.h),
// its translation (3, when it is the rig's translated root or translations are fitted), its log scale (1,
// when scale is fitted)]. Block b belongs to joint block_joint(b); blocks are in skeleton order. A joint's
// local transform is
//   rotation = rest_local.rotation * Δ(rotation params),  translation = rest_local.translation + t,
//   scale = rest_local.scale * exp(s),
// and a joint (or part) without parameters keeps the base pose's value.
//
// SkinnedPoint is the skinned position of a vertex, a barycentric surface point or a joint-attached
// point under LBS, DQS, CoR or the LBS/DQS blend (skin/vertex_transform.h and the method headers), as a
// templated function of the blocks of the joints it depends on (its influences and their ancestors), so
// it runs through ceres::Jet: DQS's derivative includes the normalisation of the blend and the polar
// split of scaled joints. Forward kinematics runs over those joints only. All positions are in bind-time /
// posed model space as in vertex_transform.h.
//
// Ownership: a SkinnedPoint copies what it needs (the grouping, rest positions, influences, base locals,
// inverse binds); the IkRig (and its skeleton) must outlive every PoseBlocks and SkinnedPoint built on it.
#pragma once

#include <ceres/ceres.h>

#include <cmath>
#include <span>
#include <utility>
#include <vector>

#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"
#include "rigsolve/skin/vertex_transform.h"

namespace rigsolve {

class PoseBlocks {
 public:
  // The grouping for `rig` (which must outlive this object) with optional fitted translations and scales.
  static PoseBlocks Create(const IkRig& rig, bool fit_translations = false, bool fit_scale = false);

  const IkRig& rig() const { return *rig_; }
  const Skeleton& skeleton() const { return rig_->skeleton(); }
  int num_params() const { return num_params_; }  // of the flat vector
  int num_blocks() const { return static_cast<int>(block_joint_.size()); }
  int block_joint(int b) const { return block_joint_[b]; }
  int joint_block(int j) const { return joints_[j].block; }  // -1: the joint has no parameters
  int block_size(int b) const { return static_cast<int>(block_params_[b].size()); }
  // Indices into the flat vector of block b's entries, in block order.
  std::span<const int> block_params(int b) const { return block_params_[b]; }
  // Bounds of block b's entry k (the rig's; ±inf for translations and scales).
  double lower_bound(int b, int k) const;
  double upper_bound(int b, int k) const;

  // The flat vector split into blocks and back.
  std::vector<std::vector<double>> SplitParams(std::span<const double> flat) const;
  std::vector<double> JoinParams(const std::vector<std::vector<double>>& blocks) const;
  // Pointers to the given blocks of `storage` (one vector per block), in the order given.
  std::vector<double*> Pointers(std::span<const int> blocks, std::vector<std::vector<double>>& storage) const;
  // The rig's limits as bounds on every block of `storage` already in `problem`.
  void SetBounds(ceres::Problem* problem, std::vector<std::vector<double>>& storage) const;
  // The pose of the blocks over `base` (joints without parameters keep base's values).
  Pose ToPose(const std::vector<std::vector<double>>& blocks, const Pose& base) const;

  // Joint j's local transform for its block (null when it has none: base). T may be a ceres::Jet.
  template <typename T>
  Transform<T> Local(int j, const T* block, const Transform<double>& base) const;

 private:
  struct JointBlock {
    int block = -1;
    int rotation = 0;      // number of rotation parameters (first in the block)
    int translation = -1;  // offset of the translation in the block, or -1
    int scale = -1;        // offset of the log scale, or -1
  };
  const IkRig* rig_ = nullptr;
  int num_params_ = 0;
  std::vector<JointBlock> joints_;
  std::vector<int> block_joint_;
  std::vector<std::vector<int>> block_params_;
};

// One skinned sample: a bind-time rest position, its influences (skeleton joint, weight; normalised by
// the factories) and its share beta of the point (barycentric weight; 1 for a vertex).
struct SkinSample {
  Eigen::Vector3d rest = Eigen::Vector3d::Zero();
  double beta = 1;
  std::vector<std::pair<int, double>> influences;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // kCor: the sample's centre of rotation
  double blend = 0.5;                                 // kBlend: (1 − blend) LBS + blend DQS
};

class SkinnedPoint {
 public:
  // Fails (kInvalidArgument) when there is no sample, a beta or weight is negative or not finite, a
  // sample's weights sum to zero, a joint is out of range, or the method is not one of the four.
  static Result<SkinnedPoint> Create(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                     std::vector<SkinSample> samples);
  // Vertex v of a rest mesh with its skin weights (centres: ComputeRotationCenters' output, for kCor).
  static Result<SkinnedPoint> ForVertex(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                        const Points3d& rest, const SkinWeights& weights, int v,
                                        const Points3d* centers = nullptr, double blend = 0.5);
  // Σ_c barycentric[c] · vertex[c] (up to three vertices; -1 unused).
  static Result<SkinnedPoint> ForSurfacePoint(const PoseBlocks& blocks, const Pose& base, SkinningMethod method,
                                              const Points3d& rest, const SkinWeights& weights, const int vertices[3],
                                              const double barycentric[3], const Points3d* centers = nullptr);
  // A point fixed in joint j's frame (offset in its local space), e.g. a joint marker.
  static Result<SkinnedPoint> ForJointPoint(const PoseBlocks& blocks, const Pose& base, int joint,
                                            const Eigen::Vector3d& offset);

  // The PoseBlocks blocks the point reads, in the order operator() takes them, and their sizes.
  std::span<const int> blocks() const { return blocks_; }
  std::span<const int> block_sizes() const { return block_sizes_; }

  // The posed position for parameter blocks params[i] (of blocks()[i]). T may be a ceres::Jet.
  template <typename T>
  bool operator()(T const* const* params, Vector3<T>* point) const;

 private:
  struct Chain {            // a joint of the forward kinematics, in skeleton order
    int joint = -1;
    int parent = -1;        // index into chain_, or -1 (a root, or a parent outside the chain: identity)
    int param = -1;         // index into the params array, or -1
    Transform<double> base;
  };
  PoseBlocks layout_;
  SkinningMethod method_ = SkinningMethod::kLbs;
  std::vector<Chain> chain_;
  std::vector<int> blocks_, block_sizes_;
  std::vector<int> influence_chain_;           // compact influence -> chain index
  std::vector<Eigen::Affine3d> inverse_bind_;  // per compact influence
  std::vector<SkinSample> samples_;            // influences' joints replaced by compact indices
  std::vector<std::vector<uint16_t>> sample_index_;
  std::vector<std::vector<double>> sample_weight_;
};

// r = sqrt(weight) (point − target): 3 residuals over point.blocks(), by automatic differentiation
// (ceres::DynamicAutoDiffCostFunction). The returned cost function owns a copy of the point; null when
// the point reads no block (none of its joints has parameters: it cannot move).
ceres::CostFunction* MakeSkinnedPointCost(const SkinnedPoint& point, const Eigen::Vector3d& target, double weight = 1.0);

// r = sqrt(weight) (x − center) over one block of `size` values (a rest or stiffness prior).
ceres::CostFunction* MakeBlockPriorCost(std::span<const double> center, double weight);
// r = sqrt(weight) (a − b) over two blocks of `size` values each (smoothness between frames).
ceres::CostFunction* MakeBlockDifferenceCost(int size, double weight);

// ---------------------------------------------------------------------------------------------------
// Implementation of the templates.

template <typename T>
Transform<T> PoseBlocks::Local(int j, const T* block, const Transform<double>& base) const {
  Transform<T> local = base.cast<T>();
  if (block == nullptr) return local;
  const JointBlock& jb = joints_[j];
  const Transform<double>& rest = skeleton().rest_local(j);
  if (jb.rotation > 0) local.rotation = rest.rotation.template cast<T>() * rig_->JointDelta<T>(j, block);
  if (jb.translation >= 0) {
    const T* t = block + jb.translation;
    local.translation = rest.translation.template cast<T>() + Vector3<T>(t[0], t[1], t[2]);
  }
  if (jb.scale >= 0) {
    using std::exp;
    local.scale = rest.scale.template cast<T>() * exp(block[jb.scale]);
  }
  return local;
}

template <typename T>
bool SkinnedPoint::operator()(T const* const* params, Vector3<T>* point) const {
  std::vector<Affine3<T>> model(chain_.size());
  for (size_t c = 0; c < chain_.size(); ++c) {
    const Chain& link = chain_[c];
    const T* block = link.param >= 0 ? params[link.param] : nullptr;
    const Affine3<T> local = layout_.Local<T>(link.joint, block, link.base).ToAffine();
    model[c] = link.parent >= 0 ? Affine3<T>(model[link.parent] * local) : local;
  }
  const size_t ni = influence_chain_.size();
  std::vector<Affine3<T>> skinning(ni);
  for (size_t i = 0; i < ni; ++i) skinning[i] = model[influence_chain_[i]] * inverse_bind_[i].template cast<T>();
  std::vector<JointRigidStretch<T>> split;
  if (method_ != SkinningMethod::kLbs) {
    split.resize(ni);
    for (size_t i = 0; i < ni; ++i) split[i] = SplitRigidStretch<T>(skinning[i]);
  }
  const std::span<const Affine3<T>> sk(skinning);
  const std::span<const JointRigidStretch<T>> sp(split);
  point->setZero();
  for (size_t c = 0; c < samples_.size(); ++c) {
    const SkinSample& s = samples_[c];
    const uint16_t* idx = sample_index_[c].data();
    const double* w = sample_weight_[c].data();
    const int k = static_cast<int>(sample_index_[c].size());
    Affine3<T> m;
    switch (method_) {
      case SkinningMethod::kLbs: m = LbsVertexTransform<T, double>(sk, idx, w, k); break;
      case SkinningMethod::kDqs: m = DqsVertexTransform<T, double>(sp, idx, w, k); break;
      case SkinningMethod::kCor: m = CorVertexTransform<T, double>(sk, sp, idx, w, k, s.center.cast<T>()); break;
      case SkinningMethod::kBlend:
        m.matrix() = LbsVertexTransform<T, double>(sk, idx, w, k).matrix() * T(1 - s.blend) +
                     DqsVertexTransform<T, double>(sp, idx, w, k).matrix() * T(s.blend);
        break;
    }
    *point += ApplyPoint<T>(m, s.rest.cast<T>()) * T(s.beta);
  }
  return true;
}

}  // namespace rigsolve
