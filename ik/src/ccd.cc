#include "rigsolve/ik/ccd.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "ik_iterative.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve {

using ik_internal::LoopSettings;

namespace {

LoopSettings Settings(const CcdOptions& o) {
  return {o.max_iterations, o.max_time_us, o.position_tolerance, o.orientation_tolerance, o.stall_iterations,
          o.min_relative_improvement};
}

constexpr std::array<bool, 5> kSupported = {true, true, true, false, false};  // position, orientation, pose

// Mean distance between a joint and its parent at rest (ignoring coincident joints); 1 when there is none.
double MeanBoneLength(const Skeleton& s) {
  double sum = 0;
  int count = 0;
  for (int j = 0; j < s.num_joints(); ++j) {
    if (s.parent(j) == kNoParent) continue;
    const double l = s.rest_local(j).translation.norm();
    if (l > 0) { sum += l; ++count; }
  }
  return count > 0 ? sum / count : 1.0;
}

}  // namespace

Status CcdOptions::Validate() const {
  RIGSOLVE_RETURN_IF_ERROR(ik_internal::ValidateLoopSettings("CCD", Settings(*this)));
  if (!(max_step_angle > 0)) return InvalidArgument("CCD options: max_step_angle must be > 0");
  return Status::Ok();
}

struct CcdSolver::State {
  ik_internal::SolverScratch scratch;
  ik_internal::RotationFit fit;
  std::vector<int> effector_joints;  // distinct effector joints of the active targets
  double lever_floor = 1;
};

CcdSolver::CcdSolver(const IkRig& rig, const CcdOptions& options)
    : rig_(&rig), options_(options), state_(std::make_unique<State>()) {
  state_->scratch.Resize(rig);
  state_->effector_joints.reserve(rig.skeleton().num_joints());
  state_->lever_floor = MeanBoneLength(rig.skeleton());
}
CcdSolver::~CcdSolver() = default;
CcdSolver::CcdSolver(CcdSolver&&) noexcept = default;
CcdSolver& CcdSolver::operator=(CcdSolver&&) noexcept = default;

Status CcdSolver::SetOptions(const CcdOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  options_ = options;
  return Status::Ok();
}

IkReport CcdSolver::Solve(std::span<const IkTarget> targets, Pose* pose) {
  IkReport report;
  Solve(targets, pose, &report);
  return report;
}

void CcdSolver::Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report) {
  const CcdOptions& options = options_;
  const IkRig& rig = *rig_;
  const Skeleton& skeleton = rig.skeleton();
  State& st = *state_;
  ik_internal::SolverScratch& s = st.scratch;
  Status status = options.Validate();
  if (status.ok() && pose == nullptr) status = InvalidArgument("CCD: pose is null");
  if (status.ok()) status = ik_internal::CheckSolveInputs("CCD", rig, targets, *pose, kSupported);
  if (!status.ok()) {
    ik_internal::ReportInvalid(status, report);
    return;
  }

  // Joints that can move an active target: ancestors-or-self of its effector joint. And the effector
  // joints, whose model transforms the sweep keeps current.
  std::fill(s.active.begin(), s.active.end(), 0);
  st.effector_joints.clear();
  for (const IkTarget& t : targets) {
    if (!(t.weight > 0)) continue;
    const int ej = rig.effector(t.effector).joint;
    if (std::find(st.effector_joints.begin(), st.effector_joints.end(), ej) == st.effector_joints.end()) {
      st.effector_joints.push_back(ej);
    }
    for (int j = ej; j != kNoParent; j = skeleton.parent(j)) s.active[j] = 1;
  }

  const int n = skeleton.num_joints();
  auto sweep = [&](int /*iteration*/) {
    LocalToModel<double>(skeleton, pose->local, s.model);
    for (int k = n - 1; k >= 0; --k) {
      if (!s.active[k] || rig.param_offset(k) < 0) continue;
      const Eigen::Vector3d pivot = s.model[k].translation();
      st.fit.Clear();
      for (const IkTarget& t : targets) {
        if (!(t.weight > 0)) continue;
        const Effector& e = rig.effector(t.effector);
        if (e.joint != k && !ik_internal::IsAncestor(skeleton, k, e.joint)) continue;
        const Affine3<double>& me = s.model[e.joint];
        const Eigen::Vector3d from = me * e.offset - pivot;
        if (t.type == IkTargetType::kPosition || t.type == IkTargetType::kPose) {
          st.fit.Add(from, t.position - pivot, t.weight);
        }
        if (t.type == IkTargetType::kOrientation || t.type == IkTargetType::kPose) {
          const double lever = st.lever_floor;
          st.fit.AddFrame(ik_internal::RotationOf(me.linear()), t.orientation.normalized(), lever, t.weight);
        }
      }
      Affine3<double> delta;
      if (!ik_internal::TurnJointToFit(rig, k, st.fit, options.max_step_angle, &s, pose, &delta)) continue;
      for (int ej : st.effector_joints) {
        if (ik_internal::IsAncestor(skeleton, k, ej)) s.model[ej] = delta * s.model[ej];
      }
    }
  };
  ik_internal::RunIterations(rig, targets, Settings(options), &s, pose, report, sweep);
}

IkReport SolveCcd(const IkRig& rig, std::span<const IkTarget> targets, const CcdOptions& options, Pose* pose) {
  CcdSolver solver(rig, options);
  IkReport report;
  solver.Solve(targets, pose, &report);
  return report;
}

}  // namespace rigsolve
