#include "rigsolve/ik/ik_evaluate.h"

#include <cmath>
#include <vector>

#include "rigsolve/rig/fk.h"

namespace rigsolve {
namespace {

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

const char* IkTargetTypeName(IkTargetType type) {
  switch (type) {
    case IkTargetType::kPosition: return "position";
    case IkTargetType::kOrientation: return "orientation";
    case IkTargetType::kPose: return "pose";
    case IkTargetType::kAim: return "aim";
    case IkTargetType::kPole: return "pole";
  }
  return "unknown";
}

const char* IkStatusName(IkStatus status) {
  switch (status) {
    case IkStatus::kConverged: return "converged";
    case IkStatus::kUnreachableBestEffort: return "unreachable_best_effort";
    case IkStatus::kBudgetExhausted: return "budget_exhausted";
    case IkStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

IkTarget IkTarget::Position(int effector, const Eigen::Vector3d& p, double weight) {
  IkTarget t;
  t.type = IkTargetType::kPosition;
  t.effector = effector;
  t.position = p;
  t.weight = weight;
  return t;
}
IkTarget IkTarget::Orientation(int effector, const Eigen::Quaterniond& q, double weight) {
  IkTarget t;
  t.type = IkTargetType::kOrientation;
  t.effector = effector;
  t.orientation = q;
  t.weight = weight;
  return t;
}
IkTarget IkTarget::Pose(int effector, const Eigen::Vector3d& p, const Eigen::Quaterniond& q, double weight) {
  IkTarget t = Position(effector, p, weight);
  t.type = IkTargetType::kPose;
  t.orientation = q;
  return t;
}
IkTarget IkTarget::Aim(int effector, const Eigen::Vector3d& axis, const Eigen::Vector3d& at, double weight) {
  IkTarget t = Position(effector, at, weight);
  t.type = IkTargetType::kAim;
  t.axis = axis;
  return t;
}
IkTarget IkTarget::Pole(int effector, const Eigen::Vector3d& pole, double weight) {
  IkTarget t;
  t.type = IkTargetType::kPole;
  t.effector = effector;
  t.pole = pole;
  t.weight = weight;
  return t;
}

Status ValidateTargets(const IkRig& rig, std::span<const IkTarget> targets) {
  for (size_t i = 0; i < targets.size(); ++i) {
    const IkTarget& t = targets[i];
    // Built only on failure: validation runs on every solve, which must not allocate.
    auto label = [&] { return "target " + std::to_string(i) + " (" + IkTargetTypeName(t.type) + ")"; };
    if (t.effector < 0 || t.effector >= rig.num_effectors()) {
      return InvalidArgument(label() + ": effector " + std::to_string(t.effector) + " is not in the rig");
    }
    if (!std::isfinite(t.weight) || t.weight < 0) return InvalidArgument(label() + ": weight must be finite and >= 0");
    if (!Finite(t.position) || !Finite(t.axis) || !Finite(t.up) || !Finite(t.pole) || !t.orientation.coeffs().allFinite()) {
      return InvalidArgument(label() + ": holds NaN or Inf");
    }
    if ((t.type == IkTargetType::kOrientation || t.type == IkTargetType::kPose) && t.orientation.norm() < 1e-9) {
      return InvalidArgument(label() + ": orientation is the zero quaternion");
    }
    if (t.type == IkTargetType::kAim && t.axis.norm() < 1e-9) return InvalidArgument(label() + ": aim axis is zero");
    if (t.type == IkTargetType::kPole) {
      const int j = rig.effector(t.effector).joint;
      const int p = rig.skeleton().parent(j);
      if (p == kNoParent || rig.skeleton().parent(p) == kNoParent) {
        return InvalidArgument(label() + ": a pole target needs an effector joint with a grandparent");
      }
    }
  }
  return Status::Ok();
}

void EvaluateTargets(const IkRig& rig, const Pose& pose, std::span<const IkTarget> targets, IkReport* report,
                     std::span<Affine3<double>> model) {
  LocalToModel<double>(rig.skeleton(), pose.local, model);
  report->position_errors.assign(targets.size(), 0.0);
  report->orientation_errors.assign(targets.size(), 0.0);
  report->max_position_error = report->max_orientation_error = 0;
  for (size_t i = 0; i < targets.size(); ++i) {
    const IkTarget& t = targets[i];
    const Effector& e = rig.effector(t.effector);
    const Affine3<double>& m = model[e.joint];
    const Eigen::Vector3d p = m * e.offset;
    // Rotation part of the model transform (scale removed) for orientation errors.
    const Eigen::Quaterniond r(Eigen::Matrix3d(m.linear().colwise().normalized()));
    double pe = 0, oe = 0;
    switch (t.type) {
      case IkTargetType::kPosition: pe = (p - t.position).norm(); break;
      case IkTargetType::kOrientation: oe = AngularDistance(r.normalized(), t.orientation.normalized()); break;
      case IkTargetType::kPose:
        pe = (p - t.position).norm();
        oe = AngularDistance(r.normalized(), t.orientation.normalized());
        break;
      case IkTargetType::kAim: {
        const Eigen::Vector3d axis = (m.linear() * t.axis).normalized();
        const Eigen::Vector3d to = t.position - p;
        const double d = to.norm();
        if (d > 1e-12) {
          oe = std::acos(std::clamp(axis.dot(to / d), -1.0, 1.0));
          pe = (to - axis * std::max(0.0, axis.dot(to))).norm();  // distance of the point from the aim ray
        }
        break;
      }
      case IkTargetType::kPole: {
        // Signed distance of the effector point from the plane (grandparent, parent, pole) is what the
        // pole swivels; reported as the angle between the limb plane's normal and the pole plane's, both
        // oriented the same way ((middle or pole) - root, crossed with effector - root), so the middle
        // joint on the pole's side scores 0 and on the opposite side pi.
        const int parent = rig.skeleton().parent(e.joint);
        const int grand = rig.skeleton().parent(parent);
        const Eigen::Vector3d a = model[grand].translation(), b = model[parent].translation();
        const Eigen::Vector3d limb = (b - a).cross(p - a), wanted = (t.pole - a).cross(p - a);
        if (limb.norm() > 1e-12 && wanted.norm() > 1e-12) {
          oe = std::acos(std::clamp(limb.normalized().dot(wanted.normalized()), -1.0, 1.0));
        }
        break;
      }
    }
    report->position_errors[i] = pe;
    report->orientation_errors[i] = oe;
    if (t.weight > 0) {
      report->max_position_error = std::max(report->max_position_error, pe);
      report->max_orientation_error = std::max(report->max_orientation_error, oe);
    }
  }
}

void EvaluateTargets(const IkRig& rig, const Pose& pose, std::span<const IkTarget> targets, IkReport* report) {
  std::vector<Affine3<double>> model(rig.skeleton().num_joints());
  EvaluateTargets(rig, pose, targets, report, model);
}

bool PoseWithinLimits(const IkRig& rig, const Pose& pose, double tolerance) {
  std::vector<double> x(rig.num_params());
  rig.PoseToParams(pose, x.data());
  Pose projected = pose;
  rig.ParamsToPose<double>(x.data(), &projected);
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    if (rig.param_offset(j) < 0) continue;
    if (AngularDistance(projected.local[j].rotation, pose.local[j].rotation) > tolerance) return false;
  }
  return true;
}

}  // namespace rigsolve
