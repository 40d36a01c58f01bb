// The data term of a pose fit for one frame: residuals, cost and normal equations in joint-pair form.
//
// Each observation o is Σ_c β_c skin(sample c), a sample being a rest point with its influences. For
// the parameters of joint a, every influence in a's subtree moves by the same model-space perturbation
// E (LBS: a 3x4 affine derivative; DQS: a twist ξ = (ω, v)), so ∂p_o/∂θ_ak depends on the observation
// only through a "feature" of the influences in a's subtree: h = Σ β w (S_j r, 1) for LBS (∂p = E h), and
// K = Σ_c β_c (∂p_c/∂B_c) (∂B/∂ξ)(B_c restricted to the subtree) for DQS (∂p = K ξ). The feature is the
// same for every ancestor of the influences' lowest common ancestor L, so an observation has one "top"
// feature (applied to L and its ancestors) and one per parameterised joint strictly below L on the paths
// to its influences. Products of features are accumulated in slots keyed by those joints, pushed to the
// joint pairs once per evaluation, and mapped to parameters through each parameter's E or ξ.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/rig/dual_quaternion.h"
#include "rigsolve/skin/rigid_stretch.h"
#include "rigsolve/skin/skinning_job.h"

namespace rigsolve::fit_internal {

struct Sample {
  Eigen::Vector3d rest;
  double beta = 1;
  int first_influence = 0, num_influences = 0;
};

// Per observation: its samples and the static structure of its derivative.
struct ObservationInfo {
  int first_sample = 0, num_samples = 0;
  int lca = -1;          // lowest common ancestor of the influences (-1: they span several roots)
  int first_below = 0, num_below = 0;  // into below_slots_ / mixed_index_
  int first_pair = 0;    // pair slots for (below i, below j), i <= j, row by row
};

// Forward kinematics of one frame and each parameter's model-space derivative: what an observation's
// residual and Jacobian read (PoseFitProblem::PrepareJoints writes it).
struct JointState {
  Pose pose;
  std::vector<Affine3<double>> model, skinning;
  std::vector<JointRigidStretch<double>> split;
  std::vector<Eigen::Matrix<double, 3, 4>> gen_e;   // per parameter: model-space affine derivative
  std::vector<Eigen::Matrix<double, 6, 1>> gen_xi;  // per parameter: its rigid projection, a twist (ω, v)
};

struct FrameStats {
  double cost = 0;      // ½ Σ c ρ(|r|²)
  double sum_sq = 0;    // Σ |r|² over observed (unweighted)
  double max_sq = 0;
  int observed = 0;
};

class PoseFitProblem {
 public:
  // `influence_joints` / `influence_weights` are indexed by Sample::first_influence (weights > 0).
  Status Init(const Skeleton& skeleton, const IkRig& rig, bool fit_translations, bool fit_scale,
              SkinningMethod method, std::vector<Sample> samples, std::vector<int> influence_joints,
              std::vector<double> influence_weights, std::vector<int> observation_samples_begin,
              std::vector<double> confidence, int threads);

  int num_params() const { return num_params_; }
  int num_observations() const { return static_cast<int>(obs_.size()); }
  const IkRig& rig() const { return *rig_; }
  // Parameters no observation constrains (their joints' subtrees move nothing observed).
  std::span<const uint8_t> unobserved_params() const { return unobserved_; }
  std::span<const double> rest_params() const { return rest_params_; }

  std::vector<double> PoseToParams(const Pose& pose) const;
  void ParamsToPose(const double* x, Pose* pose) const;  // pose holds the base values

  // Parameter slots: one per joint with parameters, in skeleton order (PoseBlocks' blocks, same order).
  int num_slots() const { return static_cast<int>(slot_joint_.size()); }
  int slot_joint(int slot) const { return slot_joint_[slot]; }
  std::span<const int> slot_params(int slot) const { return slot_params_[slot]; }
  // The slots observation o's position depends on, ascending.
  std::span<const int> observation_slots(int o) const {
    return std::span<const int>(obs_slots_).subspan(obs_slots_begin_[o], obs_slots_begin_[o + 1] - obs_slots_begin_[o]);
  }
  double confidence(int o) const { return confidence_[o]; }

  // A state sized for this problem, and the state of parameters x over `base`. Const: threads may
  // prepare states of different frames at once.
  JointState MakeJointState() const;
  void PrepareJoints(const double* x, const Pose& base, JointState* state) const;
  // Observation o's position minus y (unscaled) and, for non-null jacobians[i], its 3 x size Jacobian
  // (row-major) with respect to slot observation_slots(o)[i]'s parameters, at `state`.
  void ObservationJacobian(int o, const JointState& state, const Eigen::Vector3d& y, double* residual,
                           double* const* jacobians) const;

  // Evaluates the frame at x over `base`. `missing` (optional, per observation) marks rows to skip.
  // With h and g non-null, also the Gauss-Newton normal equations (n x n, n-vector) of the data term.
  // Returns false when a value is not finite.
  bool Evaluate(const double* x, const Pose& base, const Points3d& y, const uint8_t* missing,
                const RobustLoss& loss, Eigen::MatrixXd* h, Eigen::VectorXd* g, FrameStats* stats);

  // Residuals sqrt(c)(p − y) and their dense Jacobian (row-major, 3·O x n) for tests.
  void Jacobian(const double* x, const Pose& base, const Points3d& y, double* residuals, double* jacobian);

  struct Scratch;

  PoseFitProblem();
  ~PoseFitProblem();
  PoseFitProblem(PoseFitProblem&&) noexcept;
  PoseFitProblem& operator=(PoseFitProblem&&) noexcept;

 private:
  struct JointLayout {
    int slot = -1;                 // index among joints with parameters
    int rot_offset = -1, rot_count = 0;
    int trans_offset = -1;         // 3 parameters
    int scale_offset = -1;         // 1 parameter (log of the uniform factor)
  };
  template <class M> void ObservationJacobianT(int o, const JointState& state, const Eigen::Vector3d& y,
                                               double* residual, double* const* jacobians) const;
  template <class M> void EvaluateT(const Points3d& y, const uint8_t* missing, const RobustLoss& loss,
                                    Eigen::MatrixXd* h, Eigen::VectorXd* g, FrameStats* stats);
  template <class M> void JacobianT(const Points3d& y, double* residuals, double* jacobian);

  const Skeleton* skeleton_ = nullptr;
  const IkRig* rig_ = nullptr;
  SkinningMethod method_ = SkinningMethod::kLbs;
  int num_params_ = 0;
  std::vector<JointLayout> joints_;
  std::vector<int> slot_joint_;                 // slot -> joint
  std::vector<std::vector<int>> slot_params_;   // slot -> its parameter indices
  std::vector<int> param_slot_;                 // parameter -> slot
  std::vector<uint8_t> unobserved_;
  std::vector<double> rest_params_;

  std::vector<Sample> samples_;
  std::vector<int> infl_joint_;
  std::vector<double> infl_weight_;
  std::vector<uint64_t> infl_mask_;     // per influence: bit i = below i of its observation contains it
  std::vector<ObservationInfo> obs_;
  std::vector<double> confidence_;
  std::vector<int> below_slot_;         // per observation's below entries: the joint's slot
  std::vector<int> below_joint_;
  std::vector<int> mixed_index_;        // per below entry: slot of (below, lca), or -1 when lca < 0
  std::vector<int> pair_index_;         // per observation pair entry: pair slot
  int num_mixed_ = 0, num_pairs_ = 0;
  std::vector<std::pair<int, int>> mixed_key_;   // mixed slot -> (below slot, lca joint)
  std::vector<std::pair<int, int>> pair_key_;    // pair slot -> (slot i, slot j), i <= j
  std::vector<std::vector<int>> anc_slots_;      // joint -> slots of its parameterised ancestors-or-self
  std::vector<uint8_t> top_used_;                // joint -> some observation has it as lca
  std::vector<int> obs_slots_, obs_slots_begin_;  // per observation: the slots its position depends on
  int num_chunks_ = 1;
  std::unique_ptr<ThreadPool> pool_;
  std::unique_ptr<Scratch> scratch_;
};

}  // namespace rigsolve::fit_internal
