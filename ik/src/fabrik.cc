#include "rigsolve/ik/fabrik.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "ik_iterative.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve {

using ik_internal::LoopSettings;

namespace {

LoopSettings Settings(const FabrikOptions& o) {
  return {o.max_iterations, o.max_time_us, o.position_tolerance, o.orientation_tolerance, o.stall_iterations,
          o.min_relative_improvement};
}


constexpr std::array<bool, 5> kSupported = {true, false, false, false, false};  // position only

}  // namespace

Status FabrikOptions::Validate() const {
  RIGSOLVE_RETURN_IF_ERROR(ik_internal::ValidateLoopSettings("FABRIK", Settings(*this)));
  if (chain_root < -1) return InvalidArgument("FABRIK options: chain_root must be a joint index or -1");
  return Status::Ok();
}

struct FabrikSolver::State {
  ik_internal::SolverScratch scratch;
  // Chains, one per active target: joints from the chain root down to the effector joint, flattened.
  std::vector<int> chain_joints;
  std::vector<int> chain_begin;   // per chain, into chain_joints; one extra entry at the end
  std::vector<int> chain_target;  // per chain, the target index
  // Per chain point (joints then the effector point): current positions, FABRIK positions, bone lengths.
  std::vector<Eigen::Vector3d> points, goals;
  std::vector<double> lengths;
  ik_internal::RotationFit fit;
  double length_scale = 1;
};

FabrikSolver::FabrikSolver(const IkRig& rig, const FabrikOptions& options)
    : rig_(&rig), options_(options), state_(std::make_unique<State>()) {
  const int n = rig.skeleton().num_joints();
  state_->scratch.Resize(rig);
  state_->points.resize(n + 1);
  state_->goals.resize(n + 1);
  state_->lengths.resize(n + 1);
  state_->chain_joints.reserve(n);
  double extent = 0;
  for (int j = 0; j < n; ++j) extent += rig.skeleton().rest_local(j).translation.norm();
  state_->length_scale = extent > 0 ? extent : 1.0;
}
FabrikSolver::~FabrikSolver() = default;
FabrikSolver::FabrikSolver(FabrikSolver&&) noexcept = default;
FabrikSolver& FabrikSolver::operator=(FabrikSolver&&) noexcept = default;

Status FabrikSolver::SetOptions(const FabrikOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  options_ = options;
  return Status::Ok();
}

IkReport FabrikSolver::Solve(std::span<const IkTarget> targets, Pose* pose) {
  IkReport report;
  Solve(targets, pose, &report);
  return report;
}

void FabrikSolver::Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report) {
  const FabrikOptions& options = options_;
  const IkRig& rig = *rig_;
  const Skeleton& skeleton = rig.skeleton();
  const int n = skeleton.num_joints();
  State& st = *state_;
  ik_internal::SolverScratch& s = st.scratch;
  Status status = options.Validate();
  if (status.ok() && pose == nullptr) status = InvalidArgument("FABRIK: pose is null");
  if (status.ok()) status = ik_internal::CheckSolveInputs("FABRIK", rig, targets, *pose, kSupported);
  if (status.ok() && options.chain_root >= n) {
    status = InvalidArgument("FABRIK: chain_root " + std::to_string(options.chain_root) + " is out of range");
  }
  if (status.ok() && options.chain_root >= 0) {
    for (size_t i = 0; i < targets.size(); ++i) {
      const int ej = rig.effector(targets[i].effector).joint;
      if (ej != options.chain_root && !ik_internal::IsAncestor(skeleton, options.chain_root, ej)) {
        status = InvalidArgument("FABRIK: chain_root " + std::to_string(options.chain_root) +
                                 " is not above the effector joint of target " + std::to_string(i));
        break;
      }
    }
  }
  if (!status.ok()) {
    ik_internal::ReportInvalid(status, report);
    return;
  }

  // Chains.
  st.chain_joints.clear();
  st.chain_begin.clear();
  st.chain_target.clear();
  for (size_t i = 0; i < targets.size(); ++i) {
    if (!(targets[i].weight > 0)) continue;
    const int ej = rig.effector(targets[i].effector).joint;
    int root = options.chain_root;
    if (root < 0) {
      // Climb while the parent's subtree holds no other active target's effector joint.
      root = ej;
      for (int p = skeleton.parent(root); p != kNoParent; p = skeleton.parent(p)) {
        bool shared = false;
        for (size_t o = 0; o < targets.size() && !shared; ++o) {
          if (o == i || !(targets[o].weight > 0)) continue;
          const int oj = rig.effector(targets[o].effector).joint;
          shared = oj != ej && (oj == p || ik_internal::IsAncestor(skeleton, p, oj));
        }
        if (shared) break;
        root = p;
      }
    }
    // The free joints of the path (a locked joint's bone is rigid with its parent's: not a chain point).
    const int begin = static_cast<int>(st.chain_joints.size());
    for (int j = ej;; j = skeleton.parent(j)) {
      if (rig.param_offset(j) >= 0) st.chain_joints.push_back(j);
      if (j == root) break;
    }
    std::reverse(st.chain_joints.begin() + begin, st.chain_joints.end());
    st.chain_begin.push_back(begin);
    st.chain_target.push_back(static_cast<int>(i));
  }
  st.chain_begin.push_back(static_cast<int>(st.chain_joints.size()));
  const int num_chains = static_cast<int>(st.chain_target.size());
  const double tiny = 1e-12 * st.length_scale;

  auto solve_chain = [&](int c) {
    const int* joints = st.chain_joints.data() + st.chain_begin[c];
    const int m = st.chain_begin[c + 1] - st.chain_begin[c];  // free joints; points are m + 1
    if (m == 0) return;
    const IkTarget& target = targets[st.chain_target[c]];
    const Effector& effector = rig.effector(target.effector);
    LocalToModel<double>(skeleton, pose->local, s.model);
    Eigen::Vector3d* p = st.points.data();  // where the chain points are at the start of this pass
    Eigen::Vector3d* q = st.goals.data();   // where FABRIK wants them
    double* d = st.lengths.data();
    for (int i = 0; i < m; ++i) p[i] = s.model[joints[i]].translation();
    p[m] = s.model[effector.joint] * effector.offset;
    for (int i = 0; i < m; ++i) d[i] = (p[i + 1] - p[i]).norm();
    double reach = 0;
    for (int i = 0; i < m; ++i) reach += d[i];
    const Eigen::Vector3d to_target = target.position - p[0];
    const bool out_of_reach = to_target.norm() >= reach && to_target.norm() > tiny;
    if (out_of_reach) {
      // Out of reach: the chain straight along the root→target line (the paper's first case).
      const Eigen::Vector3d dir = to_target.normalized();
      q[0] = p[0];
      for (int i = 0; i < m; ++i) q[i + 1] = q[i] + d[i] * dir;
    } else {
      // Forward: from the target back to the root.
      q[m] = target.position;
      for (int i = m - 1; i >= 0; --i) {
        Eigen::Vector3d dir = p[i] - q[i + 1];
        if (dir.norm() <= tiny) dir = p[i] - p[i + 1];
        q[i] = d[i] > tiny && dir.norm() > tiny ? Eigen::Vector3d(q[i + 1] + d[i] * dir.normalized()) : q[i + 1];
      }
      // Backward: from the root out.
      q[0] = p[0];
      for (int i = 0; i < m; ++i) {
        Eigen::Vector3d dir = q[i + 1] - q[i];
        if (dir.norm() <= tiny) dir = p[i + 1] - p[i];
        q[i + 1] = d[i] > tiny && dir.norm() > tiny ? Eigen::Vector3d(q[i] + d[i] * dir.normalized()) : q[i];
      }
    }
    // Rotations, root down, within limits: each joint turns the chain points below it onto their
    // FABRIK positions as well as it can (least squares). Out of reach, the wanted chain is a straight
    // line and each joint aims just the next point along it. Every turn moves everything below it, so
    // the points and the joints' model transforms below the last turned joint are their starting ones
    // under one composite rigid motion `moved`, applied when needed (O(1) per turn, not O(m)).
    Affine3<double> moved = Affine3<double>::Identity();
    for (int i = 0; i < m; ++i) {
      const int k = joints[i];
      s.model[k] = moved * s.model[k];
      const Eigen::Vector3d pivot = s.model[k].translation();
      st.fit.Clear();
      for (int j = i + 1; j <= (out_of_reach ? std::min(i + 1, m) : m); ++j) {
        const Eigen::Vector3d from = moved * p[j] - pivot, to = q[j] - pivot;
        if (from.norm() > tiny && to.norm() > tiny) st.fit.Add(from, to, 1.0);
      }
      Affine3<double> delta;
      if (!ik_internal::TurnJointToFit(rig, k, st.fit, ik_internal::kPi, &s, pose, &delta)) continue;
      moved = delta * moved;
    }
  };
  auto sweep = [&](int /*iteration*/) {
    for (int c = 0; c < num_chains; ++c) solve_chain(c);
  };
  ik_internal::RunIterations(rig, targets, Settings(options), &s, pose, report, sweep);
}

IkReport SolveFabrik(const IkRig& rig, std::span<const IkTarget> targets, const FabrikOptions& options, Pose* pose) {
  FabrikSolver solver(rig, options);
  IkReport report;
  solver.Solve(targets, pose, &report);
  return report;
}

}  // namespace rigsolve
