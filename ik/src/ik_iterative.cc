#include "ik_iterative.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/SVD>

#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve::ik_internal {

Status ValidateLoopSettings(const char* solver, const LoopSettings& s) {
  // The message is built only on failure: a valid call allocates nothing.
  auto fail = [&](const char* what) { return InvalidArgument(std::string(solver) + " options: " + what); };
  if (s.max_iterations < 0) return fail("max_iterations must be >= 0");
  if (!std::isfinite(s.max_time_us) || s.max_time_us < 0) return fail("max_time_us must be finite and >= 0");
  if (!std::isfinite(s.position_tolerance) || s.position_tolerance <= 0) return fail("position_tolerance must be > 0");
  if (!std::isfinite(s.orientation_tolerance) || s.orientation_tolerance <= 0) return fail("orientation_tolerance must be > 0");
  if (s.stall_iterations < 1) return fail("stall_iterations must be >= 1");
  if (!(s.min_relative_improvement >= 0 && s.min_relative_improvement < 1)) {
    return fail("min_relative_improvement must be in [0, 1)");
  }
  return Status::Ok();
}

void SolverScratch::Resize(const IkRig& rig) {
  const int n = rig.skeleton().num_joints();
  x.assign(rig.num_params(), 0.0);
  model.resize(n);
  eval.resize(n);
  best.local.resize(n);
  active.assign(n, 0);
}

Status CheckSolveInputs(const char* solver, const IkRig& rig, std::span<const IkTarget> targets, const Pose& pose,
                        std::span<const bool, 5> supported) {
  RIGSOLVE_RETURN_IF_ERROR(ValidateTargets(rig, targets));
  for (size_t i = 0; i < targets.size(); ++i) {
    if (!supported[static_cast<int>(targets[i].type)]) {
      return InvalidArgument(std::string(solver) + " does not handle " + IkTargetTypeName(targets[i].type) +
                             " targets (target " + std::to_string(i) + ")");
    }
  }
  const int n = rig.skeleton().num_joints();
  if (pose.num_joints() != n) {
    return InvalidArgument(std::string(solver) + ": the pose has " + std::to_string(pose.num_joints()) +
                           " joints, the rig's skeleton " + std::to_string(n));
  }
  for (int j = 0; j < n; ++j) {
    const Transform<double>& t = pose.local[j];
    if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite() ||
        t.rotation.norm() < 1e-9) {
      return InvalidArgument(std::string(solver) + ": the pose's joint " + std::to_string(j) + " holds NaN, Inf or a zero rotation");
    }
  }
  return Status::Ok();
}

Eigen::Quaterniond JointRotationFromParams(const IkRig& rig, int j, const double* p) {
  return rig.skeleton().rest_local(j).rotation * rig.JointDelta<double>(j, p);
}

namespace {

// Commits joint k's new local rotation and parameters; with `fit`, only if they fit better than not
// moving. rk: the joint's model rotation.
bool Commit(const IkRig& rig, int k, const RotationFit* fit, const Eigen::Quaterniond& rk, const Eigen::Quaterniond& new_local,
            const double* new_params, SolverScratch* s, Pose* pose, Affine3<double>* delta) {
  Affine3<double>& model = s->model[k];
  Eigen::Quaterniond& local = pose->local[k].rotation;
  // The model-space turn about the joint's origin: R_Δ = R_k (local⁻¹ local') R_k⁻¹.
  const Eigen::Matrix3d turn = (rk * (local.conjugate() * new_local) * rk.conjugate()).normalized().toRotationMatrix();
  if (fit != nullptr && fit->Gain(turn) < 0) return false;
  std::copy(new_params, new_params + rig.joint(k).num_params(), s->x.data() + rig.param_offset(k));
  local = new_local;
  Affine3<double> d;
  d.linear() = turn;
  d.translation() = model.translation() - turn * model.translation();
  model.linear() = turn * model.linear();  // the origin stays
  *delta = d;
  return true;
}

// The maximum of f(θ) = s sin θ + c cos θ over [lo, hi] (lo <= 0 <= hi).
double BestAngle(double s, double c, double lo, double hi) {
  if (s == 0 && c == 0) return 0;
  const double best = std::atan2(s, c);
  for (double candidate : {best, best - 2 * kPi, best + 2 * kPi}) {
    if (candidate >= lo && candidate <= hi) return candidate;
  }
  auto f = [&](double t) { return s * std::sin(t) + c * std::cos(t); };
  return f(lo) >= f(hi) ? lo : hi;
}

}  // namespace

bool TurnJointToFit(const IkRig& rig, int k, const RotationFit& fit, double max_step_angle, SolverScratch* s,
                    Pose* pose, Affine3<double>* delta) {
  if (fit.count() == 0) return false;
  const JointModel& m = rig.joint(k);
  const double* x = s->x.data() + rig.param_offset(k);
  const Eigen::Quaterniond rk = RotationOf(s->model[k].linear());
  const Eigen::Quaterniond& local = pose->local[k].rotation;
  double p[3] = {0, 0, 0};
  if (m.type == JointType::kHinge || m.type == JointType::kEuler) {
    const int np = m.num_params();
    std::copy(x, x + np, p);
    // F = P · rest, the frame the angles act in: R_k = F Δ(p), so F = R_k Δ(p)⁻¹. Angle i turns about
    // F R_1(θ_1) … R_{i−1}(θ_{i−1}) e_i in model space.
    const Eigen::Quaterniond rest = rig.skeleton().rest_local(k).rotation;
    Eigen::Quaterniond frame = rk * (rest.conjugate() * local).conjugate();
    RotationFit f = np > 1 ? fit : RotationFit();  // the fit as earlier angles turn it (Euler only)
    const RotationFit& current = np > 1 ? f : fit;
    for (int i = 0; i < np; ++i) {
      const Eigen::Vector3d e = m.type == JointType::kHinge ? m.axis : internal::EulerAxis(m.euler_order[i]);
      const Eigen::Vector3d axis = (frame * e).normalized();
      const double lo = (m.type == JointType::kHinge ? m.min_angle : m.euler_min[i]) - p[i];
      const double hi = (m.type == JointType::kHinge ? m.max_angle : m.euler_max[i]) - p[i];
      double st = 0, ct = 0;
      current.AxisTerms(axis, &st, &ct);
      const double step = BestAngle(st, ct, std::max(lo, -max_step_angle), std::min(hi, max_step_angle));
      const double before = p[i];
      p[i] = std::clamp(before + step, m.type == JointType::kHinge ? m.min_angle : m.euler_min[i],
                        m.type == JointType::kHinge ? m.max_angle : m.euler_max[i]);
      if (i + 1 < np) {
        f.Turn(AxisAngleRotation(axis, p[i] - before).toRotationMatrix());
        frame = frame * internal::AxisAngle<double>(e, p[i]);
      }
    }
    if (std::equal(p, p + np, x)) return false;
    // Each angle moved to a maximum over a range holding its old value: never worse, no check needed.
    return Commit(rig, k, nullptr, rk, JointRotationFromParams(rig, k, p), p, s, pose, delta);
  }
  // Ball and swing-twist: the best rotation, projected.
  const Eigen::Quaterniond q = ClampAngle(fit.Solve(), max_step_angle);
  if (q.vec().squaredNorm() < 1e-32) return false;
  const Eigen::Quaterniond wanted = (local * (rk.conjugate() * q * rk)).normalized();
  rig.RotationToParams(k, wanted, p);
  return Commit(rig, k, &fit, rk, JointRotationFromParams(rig, k, p), p, s, pose, delta);
}

void RotationFit::AxisTerms(const Eigen::Vector3d& a, double* sin_term, double* cos_term) const {
  // R(a, θ) = I + sin θ [a]× + (1 − cos θ) [a]×², tr([a]× M) and −tr([a]×² M) = tr(M) − aᵀ M a.
  const Eigen::Matrix3d& m = m_;
  *sin_term = a.x() * (m(1, 2) - m(2, 1)) + a.y() * (m(2, 0) - m(0, 2)) + a.z() * (m(0, 1) - m(1, 0));
  *cos_term = m.trace() - a.dot(m * a);
}

Eigen::Quaterniond RotationFit::Solve() const {
  if (count_ == 0) return Eigen::Quaterniond::Identity();
  if (count_ == 1) {
    // One pair: the shortest rotation (the twist about the pair is free; keep it).
    if (first_from_.norm() < 1e-300 || first_to_.norm() < 1e-300) return Eigen::Quaterniond::Identity();
    return MinimalRotation(first_from_, first_to_);
  }
  // Kabsch: M = U Σ Vᵀ, R = V diag(1, 1, det(V Uᵀ)) Uᵀ maximises tr(R M).
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m_, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv[0] > 0)) return Eigen::Quaterniond::Identity();
  if (sv[1] < 1e-12 * sv[0]) {
    // Rank one (all pairs collinear through the pivot): the shortest rotation between the directions.
    return MinimalRotation(svd.matrixU().col(0), svd.matrixV().col(0));
  }
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  return Eigen::Quaterniond(r).normalized();
}

Eigen::Quaterniond ClampAngle(const Eigen::Quaterniond& q_in, double max_angle) {
  if (max_angle >= kPi) return q_in;
  const Eigen::Quaterniond q = PositiveW(q_in);
  const double angle = 2 * std::atan2(q.vec().norm(), q.w());
  if (angle <= max_angle) return q;
  return AxisAngleRotation(q.vec().normalized(), max_angle);
}

double NormalisedCost(const IkReport& r, std::span<const IkTarget> targets, const LoopSettings& settings) {
  double cost = 0;
  for (size_t i = 0; i < targets.size(); ++i) {
    if (!(targets[i].weight > 0)) continue;
    const double p = r.position_errors[i] / settings.position_tolerance;
    const double o = r.orientation_errors[i] / settings.orientation_tolerance;
    cost += targets[i].weight * (p * p + o * o);
  }
  return cost;
}

void ReportInvalid(const Status& status, IkReport* report) {
  report->status = IkStatus::kInvalidInput;
  report->message = status.message();
  report->position_errors.clear();
  report->orientation_errors.clear();
  report->max_position_error = report->max_orientation_error = 0;
  report->iterations = report->restarts = 0;
  report->time_us = 0;
}

void FinishReport(const IkRig& rig, std::span<const IkTarget> targets, const LoopSettings& settings, bool stalled,
                  int iterations, double time_us, SolverScratch* s, const Pose& pose, IkReport* report) {
  EvaluateTargets(rig, pose, targets, report, s->eval);
  report->iterations = iterations;
  report->restarts = 0;
  report->time_us = time_us;
  if (WithinTolerance(*report, settings.position_tolerance, settings.orientation_tolerance)) {
    report->status = IkStatus::kConverged;
    report->message.clear();
    return;
  }
  char buffer[160];
  report->message.reserve(sizeof(buffer));  // once per report: later messages of any length fit
  if (stalled) {
    report->status = IkStatus::kUnreachableBestEffort;
    std::snprintf(buffer, sizeof(buffer), "no progress after %d iterations: max position error %.3g m, orientation %.3g rad",
                  iterations, report->max_position_error, report->max_orientation_error);
  } else {
    report->status = IkStatus::kBudgetExhausted;
    std::snprintf(buffer, sizeof(buffer), "budget spent after %d iterations (%.0f us): max position error %.3g m, orientation %.3g rad",
                  iterations, time_us, report->max_position_error, report->max_orientation_error);
  }
  report->message.assign(buffer);
}

}  // namespace rigsolve::ik_internal
