// Private machinery shared by the CCD and FABRIK solvers: input checks, the per-joint limit projection,
// the best rotation of one joint for a set of vector pairs, and the iteration driver (budgets, stall
// detection, best-so-far, the report).
#pragma once

#include <chrono>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "ik_math.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_target.h"

namespace rigsolve::ik_internal {

// The budget and tolerance fields CcdOptions and FabrikOptions share.
struct LoopSettings {
  int max_iterations = 0;
  double max_time_us = 0;
  double position_tolerance = 0;
  double orientation_tolerance = 0;
  int stall_iterations = 0;
  double min_relative_improvement = 0;
};

Status ValidateLoopSettings(const char* solver, const LoopSettings& s);

// Scratch sized for one rig, reused by every solve (no allocation per solve once warm).
struct SolverScratch {
  void Resize(const IkRig& rig);
  std::vector<double> x;                 // rig parameters of the current pose
  std::vector<Affine3<double>> model;    // model transforms of the current pose
  std::vector<Affine3<double>> eval;     // EvaluateTargets scratch
  Pose best;                             // best pose so far
  std::vector<uint8_t> active;           // per joint: an ancestor-or-self of an active target's effector
  IkReport report;                       // per-iteration evaluation
};

// Checks everything a solve needs before touching the pose: the targets (ValidateTargets), the types
// the solver supports (`supported` true per IkTargetType value), the pose's size and finiteness.
Status CheckSolveInputs(const char* solver, const IkRig& rig, std::span<const IkTarget> targets, const Pose& pose,
                        std::span<const bool, 5> supported);

// Joint j's local rotation for its parameters p (joint(j).num_params() values): rest · IkRig::JointDelta,
// the map IkRig::ParamsToPose applies, for one joint, so a solver can move one joint in O(1). The
// drivers still pass the whole pose through ParamsToPose once per iteration.
Eigen::Quaterniond JointRotationFromParams(const IkRig& rig, int j, const double* p);

// The rotation about a joint's origin that best maps vectors `from` onto `to` (weighted least squares
// over rotations; for a hinge, over rotations about its axis): accumulate pairs, then Solve().
class RotationFit {
 public:
  void Clear() { m_.setZero(); count_ = 0; first_from_.setZero(); first_to_.setZero(); }
  void Add(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double weight) {
    m_.noalias() += weight * from * to.transpose();
    if (count_++ == 0) { first_from_ = from; first_to_ = to; }
  }
  // Adds the three frame axes of `from` and `to` (rotations) scaled by `length`: the least-squares term
  // of an orientation target at that lever arm.
  void AddFrame(const Eigen::Quaterniond& from, const Eigen::Quaterniond& to, double length, double weight) {
    m_.noalias() += (weight * length * length) * (from.toRotationMatrix() * to.toRotationMatrix().transpose());
    count_ += 3;
  }
  int count() const { return count_; }
  // How much better rotation r maps the pairs than the identity: tr(r M) − tr(M) (half the drop of
  // the weighted squared distances).
  double Gain(const Eigen::Matrix3d& r) const { return (r * m_).trace() - m_.trace(); }
  // The best rotation over all rotations. Identity when empty.
  Eigen::Quaterniond Solve() const;
  // For rotations by θ about unit axis a: tr(R(a, θ) M) = tr(M) + sin_term sin θ + cos_term (cos θ − 1).
  void AxisTerms(const Eigen::Vector3d& a, double* sin_term, double* cos_term) const;
  // The fit after turning every `from` by r: M ← r M.
  void Turn(const Eigen::Matrix3d& r) { m_ = r * m_; }

 private:
  Eigen::Matrix3d m_ = Eigen::Matrix3d::Zero();  // Σ w from toᵀ
  int count_ = 0;
  Eigen::Vector3d first_from_ = Eigen::Vector3d::Zero(), first_to_ = Eigen::Vector3d::Zero();
};

class RotationFit;

// Turns free joint k about its origin to fit `fit` (pairs relative to the joint's origin) better,
// within its limits, and returns false if it does not move. Writes pose->local[k].rotation,
// scratch->x and scratch->model[k], and sets *delta to the rigid motion Δ (model space) the turn
// applies to everything below k: model[d] ← Δ model[d] for each descendant d the caller tracks. Needs
// scratch->model[k] and scratch->x current; reads no other model transform.
//   hinge, euler   exact coordinate steps inside the box: each angle in turn moves to the maximum of
//                  the fit (a sinusoid in that angle) over its range (and over ±max_step_angle);
//                  the new parameters are box-feasible by construction and written as they are;
//   ball, swing-twist  the best rotation (RotationFit::Solve), its angle clamped to max_step_angle,
//                  projected through IkRig::RotationToParams;
// and then, for every type, the move is refused if it fits worse than not moving, so a joint step
// never raises the fitted cost.
bool TurnJointToFit(const IkRig& rig, int k, const RotationFit& fit, double max_step_angle, SolverScratch* s,
                    Pose* pose, Affine3<double>* delta);

// Clamps a rotation's angle to max_angle (radians; >= pi: unchanged).
Eigen::Quaterniond ClampAngle(const Eigen::Quaterniond& q, double max_angle);

// The iteration driver. `sweep(iteration)` runs one iteration on `pose` (moving joints through
// TurnJoint, which keeps scratch->x current); after each the driver rewrites the pose from scratch->x
// through IkRig::ParamsToPose, so every pose it keeps is the rig's map of in-limit parameters. It projects the start pose into the limits, evaluates after each sweep,
// keeps the best pose, stops on convergence, stall or budget, restores the best pose and fills the
// report. Inputs are checked by the caller.
template <typename Sweep>
void RunIterations(const IkRig& rig, std::span<const IkTarget> targets, const LoopSettings& settings,
                   SolverScratch* s, Pose* pose, IkReport* report, Sweep&& sweep);

// Σ over weighted targets of (position error / tolerance)² + (orientation error / tolerance)².
double NormalisedCost(const IkReport& r, std::span<const IkTarget> targets, const LoopSettings& settings);

// kInvalidInput with the status's message; errors cleared (capacity kept).
void ReportInvalid(const Status& status, IkReport* report);

void FinishReport(const IkRig& rig, std::span<const IkTarget> targets, const LoopSettings& settings, bool stalled,
                  int iterations, double time_us, SolverScratch* s, const Pose& pose, IkReport* report);

template <typename Sweep>
void RunIterations(const IkRig& rig, std::span<const IkTarget> targets, const LoopSettings& settings,
                   SolverScratch* s, Pose* pose, IkReport* report, Sweep&& sweep) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  auto elapsed_us = [&] { return std::chrono::duration<double, std::micro>(Clock::now() - t0).count(); };

  // The start pose, within limits.
  rig.PoseToParams(*pose, s->x.data());
  rig.ParamsToPose<double>(s->x.data(), pose);
  EvaluateTargets(rig, *pose, targets, &s->report, s->eval);
  double best_cost = NormalisedCost(s->report, targets, settings);
  s->best.local = pose->local;
  bool stalled = false;
  int iterations = 0, since_progress = 0;
  while (!WithinTolerance(s->report, settings.position_tolerance, settings.orientation_tolerance)) {
    if (iterations >= settings.max_iterations) break;
    if (settings.max_time_us > 0 && elapsed_us() >= settings.max_time_us) break;
    sweep(iterations);
    rig.ParamsToPose<double>(s->x.data(), pose);  // the rig's own map of the parameters: limits exact
    ++iterations;
    EvaluateTargets(rig, *pose, targets, &s->report, s->eval);
    const double cost = NormalisedCost(s->report, targets, settings);
    if (cost < best_cost) {
      const bool progress = cost < best_cost * (1 - settings.min_relative_improvement);
      best_cost = cost;
      s->best.local = pose->local;
      since_progress = progress ? 0 : since_progress + 1;
    } else {
      ++since_progress;
    }
    if (since_progress >= settings.stall_iterations) {
      stalled = !WithinTolerance(s->report, settings.position_tolerance, settings.orientation_tolerance);
      break;
    }
  }
  pose->local = s->best.local;
  FinishReport(rig, targets, settings, stalled, iterations, elapsed_us(), s, *pose, report);
}

}  // namespace rigsolve::ik_internal
