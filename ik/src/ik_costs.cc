#include "rigsolve/ik/ik_costs.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "rigsolve/ik/ik_evaluate.h"

namespace rigsolve {
namespace {

template <typename Functor>
std::unique_ptr<ceres::CostFunction> AutoDiff(Functor* functor, int num_params) {
  auto cost = std::make_unique<ceres::DynamicAutoDiffCostFunction<Functor, kIkCostStride>>(functor);
  cost->AddParameterBlock(num_params);
  cost->SetNumResiduals(functor->num_residuals());
  return cost;
}

}  // namespace

int IkTargetResidualCount(const IkTarget& target) {
  if (target.type == IkTargetType::kPose) return 6;
  if (target.type == IkTargetType::kAim && target.up.squaredNorm() > 0) return 6;
  return 3;
}

IkTargetResidual::IkTargetResidual(const IkRig& rig, const IkTarget& target, const Pose* base)
    : rig_(&rig), target_(target), base_(base) {
  for (int j = rig.effector(target.effector).joint; j != kNoParent; j = rig.skeleton().parent(j)) chain_.push_back(j);
  std::reverse(chain_.begin(), chain_.end());
}

IkParamPriorResidual::IkParamPriorResidual(std::span<const double> weights, std::span<const double> centers)
    : centers_(centers.begin(), centers.end()) {
  for (double w : weights) sqrt_weights_.push_back(std::sqrt(w));
}

Result<std::unique_ptr<ceres::CostFunction>> MakeIkTargetCost(const IkRig& rig, const IkTarget& target, const Pose* base) {
  RIGSOLVE_RETURN_IF_ERROR(ValidateTargets(rig, std::span<const IkTarget>(&target, 1)));
  if (base != nullptr && base->num_joints() != rig.skeleton().num_joints()) {
    return InvalidArgument("MakeIkTargetCost: base pose has " + std::to_string(base->num_joints()) + " joints, the skeleton " +
                           std::to_string(rig.skeleton().num_joints()));
  }
  return AutoDiff(new IkTargetResidual(rig, target, base), rig.num_params());
}

Result<std::unique_ptr<ceres::CostFunction>> MakeRestPriorCost(const IkRig& rig, double rest_weight) {
  if (!(rest_weight >= 0) || !std::isfinite(rest_weight)) return InvalidArgument("MakeRestPriorCost: rest_weight must be finite and >= 0");
  std::vector<double> weights(rig.num_params(), rest_weight);
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    const int o = rig.param_offset(j);
    for (int k = 0; o >= 0 && k < rig.joint(j).num_params(); ++k) weights[o + k] += rig.joint(j).stiffness;
  }
  return MakeParamPriorCost(rig.num_params(), weights, rig.RestParams());
}

Result<std::unique_ptr<ceres::CostFunction>> MakeParamPriorCost(int num_params, std::span<const double> weights,
                                                                std::span<const double> centers) {
  if (static_cast<int>(weights.size()) != num_params || static_cast<int>(centers.size()) != num_params) {
    return InvalidArgument("MakeParamPriorCost: weights and centers must hold num_params (" + std::to_string(num_params) + ") values");
  }
  for (int i = 0; i < num_params; ++i) {
    if (!(weights[i] >= 0) || !std::isfinite(weights[i]) || !std::isfinite(centers[i])) {
      return InvalidArgument("MakeParamPriorCost: parameter " + std::to_string(i) + " has a negative or non-finite weight or centre");
    }
  }
  return AutoDiff(new IkParamPriorResidual(weights, centers), num_params);
}

void SetIkBounds(const IkRig& rig, double* x, ceres::Problem* problem) {
  for (int i = 0; i < rig.num_params(); ++i) {
    if (std::isfinite(rig.lower_bounds()[i])) problem->SetParameterLowerBound(x, i, rig.lower_bounds()[i]);
    if (std::isfinite(rig.upper_bounds()[i])) problem->SetParameterUpperBound(x, i, rig.upper_bounds()[i]);
  }
}

}  // namespace rigsolve
