#include "rigsolve/ik/ik_solver.h"

#include <ceres/jet.h>

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <limits>

#include "ik_solver_internal.h"
#include "rigsolve/ik/ik_costs.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve {

using internal::IkAttemptEnd;
using internal::IkClock;
using internal::IkFreeJoint;
using internal::IkTargetSlot;

namespace {

constexpr double kPi = 3.14159265358979323846;
using Jet3 = ceres::Jet<double, 3>;
// Partial derivatives of a target's residuals with respect to the perturbations of: the effector point
// p (0-2), the effector rotation (3-5, a model-space angular velocity), the grandparent's origin a (6-8)
// and the parent's origin b (9-11).
constexpr int kPartials = 12;
using Jet12 = ceres::Jet<double, kPartials>;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The angle whose chord is |r|: |r| = 2 sin(angle / 2).
double ChordAngle(const double* r) {
  const double c = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  return 2 * std::asin(std::min(1.0, 0.5 * c));
}

inline void Put(double* p, const Eigen::Vector3d& v) { p[0] = v[0]; p[1] = v[1]; p[2] = v[2]; }

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// splitmix64: a tiny, seedable generator with no state beyond 64 bits (no allocation).
struct SplitMix {
  uint64_t state;
  uint64_t Next() {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)
  double Gaussian() {
    const double u1 = 1.0 - Uniform(), u2 = Uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * kPi * u2);
  }
};

bool PoseFinite(const Pose& pose) {
  for (const Transform<double>& t : pose.local) {
    if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite()) return false;
  }
  return true;
}

}  // namespace

const char* IkBackendName(IkBackend backend) {
  switch (backend) {
    case IkBackend::kBuiltin: return "builtin";
    case IkBackend::kCeres: return "ceres";
  }
  return "unknown";
}

const char* IkStartName(IkStart start) {
  switch (start) {
    case IkStart::kPose: return "pose";
    case IkStart::kRest: return "rest";
    case IkStart::kMidRange: return "mid-range";
  }
  return "unknown";
}

bool IkSolverOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = std::string("IkSolverOptions: ") + what;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(max_time_us >= 0) || !std::isfinite(max_time_us)) return fail("max_time_us must be finite and >= 0");
  if (max_restarts < 0) return fail("max_restarts must be >= 0");
  if (max_iterations_per_attempt < 1) return fail("max_iterations_per_attempt must be >= 1");
  if (!(position_tolerance > 0) || !std::isfinite(position_tolerance)) return fail("position_tolerance must be finite and > 0");
  if (!(orientation_tolerance > 0) || !std::isfinite(orientation_tolerance)) {
    return fail("orientation_tolerance must be finite and > 0");
  }
  if (!(rest_weight >= 0) || !std::isfinite(rest_weight)) return fail("rest_weight must be finite and >= 0");
  if (!(previous_weight >= 0) || !std::isfinite(previous_weight)) return fail("previous_weight must be finite and >= 0");
  if (!(limit_avoidance_rate >= 0 && limit_avoidance_rate <= 1)) return fail("limit_avoidance_rate must be in [0, 1]");
  if (!(limit_avoidance_margin > 0 && limit_avoidance_margin <= 1)) return fail("limit_avoidance_margin must be in (0, 1]");
  if (!(null_space_avoidance >= 0) || !std::isfinite(null_space_avoidance)) return fail("null_space_avoidance must be finite and >= 0");
  if (!(null_space_avoidance_step > 0) || !std::isfinite(null_space_avoidance_step)) {
    return fail("null_space_avoidance_step must be finite and > 0");
  }
  if (!(max_joint_step >= 0) || !std::isfinite(max_joint_step)) return fail("max_joint_step must be finite and >= 0");
  if (null_space_avoidance > 0 && !(previous_weight > 0)) {
    return fail("null_space_avoidance > 0 needs previous_weight > 0 (it moves the start along the null space of the pull "
                "towards the pose passed in)");
  }
  if (max_joint_step > 0 && backend == IkBackend::kCeres) {
    return fail("max_joint_step > 0 applies to the built-in solver only (IkBackend::kBuiltin), not to IkBackend::kCeres");
  }
  if (user_terms && backend != IkBackend::kCeres) {
    return fail("user_terms need backend = IkBackend::kCeres (the built-in solver has no ceres::Problem to add them to)");
  }
  if (!(initial_trust_region_radius > 0) || !std::isfinite(initial_trust_region_radius)) {
    return fail("initial_trust_region_radius must be finite and > 0");
  }
  if (!(warm_start_trust_region_radius > 0) || !std::isfinite(warm_start_trust_region_radius)) {
    return fail("warm_start_trust_region_radius must be finite and > 0");
  }
  if (!(min_relative_decrease >= 0 && min_relative_decrease < 1)) return fail("min_relative_decrease must be in [0, 1)");
  if (stall_iterations < 1) return fail("stall_iterations must be >= 1");
  if (!(stall_relative_decrease >= 0 && stall_relative_decrease < 1)) return fail("stall_relative_decrease must be in [0, 1)");
  if (!(function_tolerance >= 0) || !(gradient_tolerance >= 0) || !(parameter_tolerance >= 0)) {
    return fail("function_tolerance, gradient_tolerance and parameter_tolerance must be >= 0");
  }
  if (backend != IkBackend::kBuiltin && backend != IkBackend::kCeres) return fail("backend is not a known IkBackend");
  if (start != IkStart::kPose && start != IkStart::kRest && start != IkStart::kMidRange) return fail("start is not a known IkStart");
  return true;
}

Status IkSolverOptions::Validate() const {
  std::string error;
  return IsValid(&error) ? Status::Ok() : InvalidArgument(error);
}

// ---------------------------------------------------------------------------------------------------
// Evaluation.

double IkSolver::Impl::RegularizationCost(const double* p) const {
  if (!use_regularization) return 0;
  double c = 0;
  for (int i = 0; i < n; ++i) c += reg_weight[i] * (p[i] - reg_center[i]) * (p[i] - reg_center[i]);
  return 0.5 * c;
}

bool IkSolver::Impl::BudgetLeft() const {
  if (iterations_used >= options.max_iterations) return false;
  return !has_deadline || IkClock::now() < deadline;
}

bool IkSolver::Impl::Evaluate(const double* p, double* res, double* jacobian, bool column_major) {
  const size_t rs = column_major ? 1 : n, cs = column_major ? m : 1;  // strides of (row, col)
  const Skeleton& s = *skeleton;
  // Joint models: local rotations and, for the Jacobian, each parameter's angular velocity in the
  // joint's own frame (Δ(p + ε e_k) = Δ(p) exp(ε w_k)).
  for (const IkFreeJoint& f : free_joints) {
    const double* q = p + f.offset;
    Eigen::Quaterniond d;
    if (jacobian && f.type != JointType::kHinge) {
      Jet3 qj[3];
      for (int k = 0; k < 3; ++k) qj[k] = Jet3(q[k], k);
      const Quaternion<Jet3> dj = rig->JointDelta<Jet3>(f.joint, qj);
      d = Eigen::Quaterniond(dj.w().a, dj.x().a, dj.y().a, dj.z().a);
      for (int k = 0; k < 3; ++k) {
        const Eigen::Quaterniond dk(dj.w().v[k], dj.x().v[k], dj.y().v[k], dj.z().v[k]);
        body_w[f.offset + k] = 2 * (d.conjugate() * dk).vec();
      }
    } else {
      d = rig->JointDelta<double>(f.joint, q);
      if (f.type == JointType::kHinge) body_w[f.offset] = rig->joint(f.joint).axis;
    }
    local[f.joint].rotation = s.rest_local(f.joint).rotation * d;
  }
  const int root = rig->translated_root();
  if (root >= 0) {
    const double* t = p + rig->translation_offset();
    local[root].translation = s.rest_local(root).translation + Eigen::Vector3d(t[0], t[1], t[2]);
  }
  for (int j : fk_joints) {
    const int parent = s.parent(j);
    model[j] = parent == kNoParent ? local[j].ToAffine() : Affine3<double>(model[parent] * local[j].ToAffine());
    rotation[j] = model[j].linear().colwise().normalized();
  }
  if (jacobian) {
    for (const IkFreeJoint& f : free_joints) {
      for (int k = 0; k < f.np; ++k) omega[f.offset + k] = rotation[f.joint] * body_w[f.offset + k];
    }
    std::fill(jacobian, jacobian + static_cast<size_t>(m) * n, 0.0);
  }

  bool within = true;
  const double ptol = options.position_tolerance, otol = options.orientation_tolerance;
  for (size_t ti = 0; ti < slots.size(); ++ti) {
    const IkTargetSlot& slot = slots[ti];
    const IkTarget& t = targets[ti];
    const Effector& e = rig->effector(slot.effector);
    const Eigen::Vector3d pt = model[slot.joint] * e.offset;
    const Eigen::Quaterniond qe = Eigen::Quaterniond(rotation[slot.joint]).normalized();
    const Eigen::Vector3d a = slot.grand >= 0 ? Eigen::Vector3d(model[slot.grand].translation()) : Eigen::Vector3d::Zero();
    const Eigen::Vector3d b = slot.parent >= 0 ? Eigen::Vector3d(model[slot.parent].translation()) : Eigen::Vector3d::Zero();
    const double sw = std::sqrt(t.weight);
    double* r = res + slot.row;
    // partials[row][c]: d r_row / d (p, omega, a, b)_c, already weighted.
    double partials[6][kPartials] = {};
    double pe = 0, oe = 0;
    slot_ok[ti] = 1;
    int orow = -1;  // first orientation row of a position + orientation target
    // Residual values by ik_costs.h's definition (the rows its cost functions give); the partials of
    // position and orientation rows are analytic, those of aim and pole rows by Jets of the same code.
    if (slot.type != IkTargetType::kAim && slot.type != IkTargetType::kPole) IkFrameResidual<double>(t, pt, qe, a, b, r);
    if (slot.type == IkTargetType::kPosition || slot.type == IkTargetType::kPose) {
      pe = (pt - t.position).norm();
      for (int i = 0; i < 3; ++i) partials[i][i] = sw;
      if (slot.type == IkTargetType::kPose) orow = 3;
    }
    if (slot.type == IkTargetType::kOrientation) orow = 0;
    if (orow >= 0) {
      const Eigen::Quaterniond qt = t.orientation.normalized();
      Eigen::Quaterniond d = qt.conjugate() * qe;
      if (d.w() < 0) d.coeffs() = -d.coeffs();
      oe = 2 * std::atan2(d.vec().norm(), d.w());
      const Eigen::Matrix3d dr = 2 * 0.5 * (d.w() * Eigen::Matrix3d::Identity() - Skew(d.vec())) * qt.toRotationMatrix().transpose();
      for (int i = 0; i < 3; ++i) {
        for (int c = 0; c < 3; ++c) partials[orow + i][3 + c] = sw * dr(i, c);
      }
    }
    if (slot.type == IkTargetType::kAim || slot.type == IkTargetType::kPole) {
      const int rows = slot.rows;
      if (jacobian) {
        Vector3<Jet12> pj, aj, bj, w;
        for (int i = 0; i < 3; ++i) {
          pj[i] = Jet12(pt[i], i);
          w[i] = Jet12(0.0, 3 + i);
          aj[i] = Jet12(a[i], 6 + i);
          bj[i] = Jet12(b[i], 9 + i);
        }
        // First-order left perturbation exp(w) q ≈ q + ½ (w ⊗ q): exact first derivatives.
        const Quaternion<Jet12> qj0 = qe.cast<Jet12>();
        const Quaternion<Jet12> wq = Quaternion<Jet12>(Jet12(0.0), w.x(), w.y(), w.z()) * qj0;
        const Quaternion<Jet12> qj(qj0.w() + Jet12(0.5) * wq.w(), qj0.x() + Jet12(0.5) * wq.x(), qj0.y() + Jet12(0.5) * wq.y(),
                                   qj0.z() + Jet12(0.5) * wq.z());
        Jet12 rj[6];
        IkFrameResidual<Jet12>(t, pj, qj, aj, bj, rj);
        for (int i = 0; i < rows; ++i) {
          r[i] = rj[i].a;
          for (int c = 0; c < kPartials; ++c) partials[i][c] = rj[i].v[c];
        }
      } else {
        IkFrameResidual<double>(t, pt, qe, a, b, r);
      }
      // Errors exactly as EvaluateTargets measures them.
      if (slot.type == IkTargetType::kAim) {
        const Eigen::Vector3d axis = (model[slot.joint].linear() * t.axis).normalized();
        const Eigen::Vector3d to = t.position - pt;
        const double dist = to.norm();
        if (dist > 1e-12) {
          oe = std::acos(std::clamp(axis.dot(to / dist), -1.0, 1.0));
          pe = (to - axis * std::max(0.0, axis.dot(to))).norm();
        }
        if (slot.aim_up && t.weight > 0) {
          double up[3];
          for (int i = 0; i < 3; ++i) up[i] = r[3 + i] / sw;
          if (ChordAngle(up) > otol) slot_ok[ti] = 0;
        }
      } else {
        const Eigen::Vector3d limb = (b - a).cross(pt - a), wanted = (t.pole - a).cross(pt - a);
        if (limb.norm() > 1e-12 && wanted.norm() > 1e-12) {
          oe = std::acos(std::clamp(limb.normalized().dot(wanted.normalized()), -1.0, 1.0));
        }
      }
    }
    if (t.weight > 0 && (pe > ptol || oe > otol)) slot_ok[ti] = 0;
    within = within && slot_ok[ti];
    if (!jacobian) continue;

    // Chain rule through the kinematic tree: a rotation parameter of joint j moves every point x below
    // it by omega × (x - o_j) and turns the effector by omega; the root translation moves its subtree.
    auto below = [&](int ancestor, int joint) { return joint >= 0 && ancestor <= joint && joint < s.subtree_end(ancestor); };
    for (const IkFreeJoint& f : free_joints) {
      if (!below(f.joint, slot.joint)) continue;
      const Eigen::Vector3d o = model[f.joint].translation();
      const bool moves_a = below(f.joint, slot.grand), moves_b = below(f.joint, slot.parent);
      const Eigen::Vector3d lp = pt - o, la = a - o, lb = b - o;
      for (int k = 0; k < f.np; ++k) {
        const Eigen::Vector3d& w = omega[f.offset + k];
        const int col = f.offset + k;
        if (orow >= 0 || slot.type == IkTargetType::kPosition) {
          // Position rows: sw (w × lever); orientation rows: their 3 x 3 partial times w.
          if (slot.type != IkTargetType::kOrientation) {
            const Eigen::Vector3d v = w.cross(lp);
            for (int i = 0; i < 3; ++i) jacobian[static_cast<size_t>(slot.row + i) * rs + col * cs] = sw * v[i];
          }
          if (orow >= 0) {
            for (int i = 0; i < 3; ++i) {
              jacobian[static_cast<size_t>(slot.row + orow + i) * rs + col * cs] =
                  partials[orow + i][3] * w[0] + partials[orow + i][4] * w[1] + partials[orow + i][5] * w[2];
            }
          }
          continue;
        }
        double in[kPartials];
        Put(in, w.cross(lp));
        Put(in + 3, w);
        Put(in + 6, moves_a ? Eigen::Vector3d(w.cross(la)) : Eigen::Vector3d::Zero());
        Put(in + 9, moves_b ? Eigen::Vector3d(w.cross(lb)) : Eigen::Vector3d::Zero());
        for (int i = 0; i < slot.rows; ++i) {
          double v = 0;
          for (int c = 0; c < kPartials; ++c) v += partials[i][c] * in[c];
          jacobian[static_cast<size_t>(slot.row + i) * rs + col * cs] = v;
        }
      }
    }
    if (root >= 0 && below(root, slot.joint)) {
      const int parent = s.parent(root);
      const bool moves_a = below(root, slot.grand), moves_b = below(root, slot.parent);
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d dt = parent == kNoParent ? Eigen::Vector3d(Eigen::Vector3d::Unit(k))
                                                       : Eigen::Vector3d(model[parent].linear().col(k));
        double in[kPartials] = {};
        Put(in, dt);
        if (moves_a) Put(in + 6, dt);
        if (moves_b) Put(in + 9, dt);
        const int col = rig->translation_offset() + k;
        for (int i = 0; i < slot.rows; ++i) {
          double v = 0;
          for (int c = 0; c < kPartials; ++c) v += partials[i][c] * in[c];
          jacobian[static_cast<size_t>(slot.row + i) * rs + col * cs] = v;
        }
      }
    }
  }
  return within;
}

// ---------------------------------------------------------------------------------------------------
// The projected Levenberg-Marquardt.

namespace {

// M[a rows, b rows] += Σ over the column runs of J[a rows, c] il[c] J[b rows, c] (column-major M, J),
// for a slot of kRows rows starting at row a0: the inner loops have a fixed length.
template <int kRows>
void AddBlock(const double* __restrict jac, const double* __restrict il, std::span<const int> runs, int a0, int b0, int brows, int m,
              double* __restrict M) {
  for (int b = b0; b < b0 + brows; ++b) {
    double acc[kRows] = {};
    for (size_t k = 0; k < runs.size(); k += 2) {
      for (int c = runs[k]; c < runs[k + 1]; ++c) {
        const double* jc = jac + static_cast<size_t>(c) * m;
        const double vb = il[c] * jc[b];
        for (int a = 0; a < kRows; ++a) acc[a] += jc[a0 + a] * vb;
      }
    }
    double* mb = M + static_cast<size_t>(b) * m + a0;
    for (int a = 0; a < kRows; ++a) mb[a] += acc[a];
  }
}

struct LmContext {
  IkSolver::Impl* s;

  double TargetCost(const double* r) const {
    double c = 0;
    for (int i = 0; i < s->m; ++i) c += r[i] * r[i];
    return 0.5 * c;
  }

  void Project(double* p) const {
    for (int i = 0; i < s->n; ++i) p[i] = std::clamp(p[i], s->lower[i], s->upper[i]);
  }

  // Ball parameters past pi name the same rotation with a shorter vector; keeps the exponential map
  // away from its singularity at 2 pi. Returns whether anything changed.
  bool Canonicalize(double* p) const {
    bool changed = false;
    if (s->step_box) return false;  // within a step of the previous frame: never far from it
    for (const IkFreeJoint& f : s->free_joints) {
      if (f.type != JointType::kBall) continue;
      Eigen::Map<Eigen::Vector3d> v(p + f.offset);
      const double a = v.norm();
      if (a > kPi) {
        v *= (a - 2 * kPi) / a;
        changed = true;
      }
    }
    return changed;
  }

  // The Jacobian (column-major: element (row, col) at jac[col * m + row]) is block-sparse by slot:
  // slot k's rows are non-zero only in the columns of the free joints above its effector (and the root
  // translation). Products with vectors run densely (exact zeros); the m x m Woodbury matrix, the
  // costly part, runs over the column runs each pair of slots shares.
  std::span<const int> CommonRuns(int a, int b) const {
    const int k = a * static_cast<int>(s->slots.size()) + b;
    return {s->common.data() + s->common_begin[k], s->common.data() + s->common_begin[k + 1]};
  }

  // Solves (JᵀJ + W + λD) dx = -g over the free parameters, the others fixed (dx = 0): those at a bound
  // whose gradient points out of the box, then any at a bound whose step would leave it (re-solved
  // until the step is consistent, at most a few rounds). Writes s->grad and s->dx.
  bool SolveStep(const double* p, double lambda, bool reg) {
    const int n = s->n, m = s->m;
    const double* __restrict jac = s->jac.data();
    const double* __restrict r = s->r.data();
    double* g = s->grad.data();
    for (int c = 0; c < n; ++c) {
      const double* jc = jac + static_cast<size_t>(c) * m;
      double gc = reg ? s->reg_weight[c] * (p[c] - s->reg_center[c]) : 0.0, dc = reg ? s->reg_weight[c] : 0.0;
      for (int row = 0; row < m; ++row) {
        gc += jc[row] * r[row];
        dc += jc[row] * jc[row];
      }
      g[c] = gc;
      s->diag[c] = dc;
      s->fixed[c] = (p[c] <= s->lower[c] && gc > 0) || (p[c] >= s->upper[c] && gc < 0);
    }
    {
      // Marquardt's diagonal, floored at 1e-2 of its largest entry (and 1e-6): a parameter the targets
      // barely see (a swing deep in its tanh map, near the cone's edge) would otherwise take huge steps.
      double dmax = 0;
      for (int c = 0; c < n; ++c) dmax = std::max(dmax, s->diag[c]);
      for (int c = 0; c < n; ++c) s->diag[c] = std::clamp(s->diag[c], std::max(1e-6, 1e-2 * dmax), 1e32);
    }
    for (int round = 0; round < 8; ++round) {
      if (!SolveFixed(p, lambda, reg)) return false;
      bool changed = false;
      for (int i = 0; i < n; ++i) {
        if (s->fixed[i]) continue;
        if ((p[i] <= s->lower[i] && s->dx[i] < 0) || (p[i] >= s->upper[i] && s->dx[i] > 0)) {
          s->fixed[i] = 1;
          changed = true;
        }
      }
      if (!changed) break;
    }
    return true;
  }

  bool SolveFixed(const double* p, double lambda, bool reg) {
    const int n = s->n, m = s->m, slots = static_cast<int>(s->slots.size());
    const double* __restrict jac = s->jac.data();
    const double* g = s->grad.data();
    if (s->woodbury) {
      // dx = -s - Λ⁻¹Jᵀ (I + JΛ⁻¹Jᵀ)⁻¹ (r - J s), s = Λ⁻¹ W (x - c), Λ = W + λD: no cancellation as λ -> 0.
      double* __restrict il = s->inv_lambda.data();
      double* __restrict shift = s->shift.data();
      double* __restrict z = s->z.data();
      for (int i = 0; i < n; ++i) {
        const double w = reg ? s->reg_weight[i] : 0.0;
        il[i] = s->fixed[i] ? 0.0 : 1.0 / (w + lambda * s->diag[i]);
        shift[i] = reg ? w * (p[i] - s->reg_center[i]) * il[i] : 0.0;
      }
      for (int a = 0; a < m; ++a) z[a] = s->r[a];
      if (reg) {
        for (int c = 0; c < n; ++c) {
          const double* jc = jac + static_cast<size_t>(c) * m;
          for (int a = 0; a < m; ++a) z[a] -= jc[a] * shift[c];
        }
      }
      double* __restrict M = s->normal.data();  // column-major m x m
      std::fill(M, M + static_cast<size_t>(m) * m, 0.0);
      for (int A = 0; A < slots; ++A) {
        const IkTargetSlot& sa = s->slots[A];
        for (int B = 0; B <= A; ++B) {
          const IkTargetSlot& sb = s->slots[B];
          const std::span<const int> runs = CommonRuns(A, B);
          // Block (rows of A) x (rows of B) += Σ_c J[A rows, c] Λ⁻¹_c J[B rows, c]ᵀ.
          if (sa.rows == 6) {
            AddBlock<6>(jac, il, runs, sa.row, sb.row, sb.rows, m, M);
          } else if (sa.rows == 3) {
            AddBlock<3>(jac, il, runs, sa.row, sb.row, sb.rows, m, M);
          } else {  // (no target has other row counts today)
            for (size_t k = 0; k < runs.size(); k += 2) {
              for (int c = runs[k]; c < runs[k + 1]; ++c) {
                const double* jc = jac + static_cast<size_t>(c) * m;
                for (int b = sb.row; b < sb.row + sb.rows; ++b) {
                  const double vb = il[c] * jc[b];
                  double* mb = M + static_cast<size_t>(b) * m;
                  for (int a = sa.row; a < sa.row + sa.rows; ++a) mb[a] += jc[a] * vb;
                }
              }
            }
          }
          if (B != A) {  // mirror into the (B rows) x (A rows) block
            for (int b = sb.row; b < sb.row + sb.rows; ++b) {
              for (int a = sa.row; a < sa.row + sa.rows; ++a) M[static_cast<size_t>(a) * m + b] = M[static_cast<size_t>(b) * m + a];
            }
          }
        }
      }
      for (int a = 0; a < m; ++a) M[static_cast<size_t>(a) * m + a] += 1.0;
      Eigen::Map<Eigen::MatrixXd> Mm(M, m, m);
      Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(Mm);
      if (llt.info() != Eigen::Success) return false;
      Eigen::Map<Eigen::VectorXd> zv(z, m);
      llt.solveInPlace(zv);
      for (int c = 0; c < n; ++c) {
        const double* jc = jac + static_cast<size_t>(c) * m;
        double v = 0;
        for (int a = 0; a < m; ++a) v += jc[a] * z[a];
        s->dx[c] = -shift[c] - il[c] * v;
      }
    } else {
      Eigen::Map<Eigen::MatrixXd> H(s->normal.data(), n, n);
      for (int a = 0; a < n; ++a) {
        const double* ja = jac + static_cast<size_t>(a) * m;
        for (int b = 0; b <= a; ++b) {
          double v = 0;
          if (!s->fixed[a] && !s->fixed[b]) {
            const double* jb = jac + static_cast<size_t>(b) * m;
            for (int row = 0; row < m; ++row) v += ja[row] * jb[row];
          }
          H(a, b) = H(b, a) = v;
        }
      }
      for (int i = 0; i < n; ++i) {
        if (s->fixed[i]) {
          H(i, i) = 1;
          s->dx[i] = 0;
        } else {
          H(i, i) += (reg ? s->reg_weight[i] : 0.0) + lambda * s->diag[i];
          s->dx[i] = -g[i];
        }
      }
      Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(H);
      if (llt.info() != Eigen::Success) return false;
      Eigen::Map<Eigen::VectorXd> d(s->dx.data(), n);
      llt.solveInPlace(d);
    }
    return true;
  }

  // |J v|².
  double JacobianNorm2(const double* v) const {
    const int n = s->n, m = s->m;
    double* jv = s->jstep.data();
    std::fill(jv, jv + m, 0.0);
    for (int c = 0; c < n; ++c) {
      const double* jc = s->jac.data() + static_cast<size_t>(c) * m;
      for (int row = 0; row < m; ++row) jv[row] += jc[row] * v[c];
    }
    double sum = 0;
    for (int row = 0; row < m; ++row) sum += jv[row] * jv[row];
    return sum;
  }

  // One descent from s->x (updated in place).
  IkAttemptEnd Run(int iteration_cap, bool reg, double radius) {
    IkSolver::Impl& S = *s;
    const IkSolverOptions& o = S.options;
    const int n = S.n;
    double* x = S.x.data();
    Project(x);
    Canonicalize(x);
    bool within = S.Evaluate(x, S.r.data(), S.jac.data(), true);
    double cost = TargetCost(S.r.data()) + (reg ? S.RegularizationCost(x) : 0.0);
    if (within) return IkAttemptEnd::kConverged;
    double lambda = 1.0 / radius, nu = 2;
    int it = 0;
    double checkpoint = cost;
    while (true) {
      if (!S.BudgetLeft()) return IkAttemptEnd::kBudget;
      if (it >= iteration_cap) return IkAttemptEnd::kAttemptCap;
      if (it > 0 && it % o.stall_iterations == 0) {
        if (cost > checkpoint * (1 - o.stall_relative_decrease)) return IkAttemptEnd::kStalled;
        checkpoint = cost;
      }
      if (!SolveStep(x, lambda, reg)) {
        lambda *= nu;
        nu *= 2;
        ++it;
        ++S.iterations_used;
        if (lambda > 1e32) return IkAttemptEnd::kStalled;
        continue;
      }
      // Projected gradient: a local minimum of the bounded problem when nothing moves.
      double pg = 0;
      for (int i = 0; i < n; ++i) pg = std::max(pg, std::abs(std::clamp(x[i] - S.grad[i], S.lower[i], S.upper[i]) - x[i]));
      if (pg <= o.gradient_tolerance) return IkAttemptEnd::kStalled;
      double step2 = 0, x2 = 0;
      for (int i = 0; i < n; ++i) {
        S.x_trial[i] = std::clamp(x[i] + S.dx[i], S.lower[i], S.upper[i]);
        S.step[i] = S.x_trial[i] - x[i];
        step2 += S.step[i] * S.step[i];
        x2 += x[i] * x[i];
      }
      ++it;
      ++S.iterations_used;
      if (std::sqrt(step2) <= o.parameter_tolerance * (std::sqrt(x2) + o.parameter_tolerance)) return IkAttemptEnd::kStalled;
      // Predicted reduction of the (regularised) quadratic model at the projected step.
      double gs = 0, wss = 0, js2 = 0;
      for (int i = 0; i < n; ++i) {
        gs += S.grad[i] * S.step[i];
        if (reg) wss += S.reg_weight[i] * S.step[i] * S.step[i];
      }
      js2 = JacobianNorm2(S.step.data());
      const double predicted = -gs - 0.5 * (js2 + wss);
      const bool within_trial = S.Evaluate(S.x_trial.data(), S.r_trial.data(), S.jac_trial.data(), true);
      const double cost_trial = TargetCost(S.r_trial.data()) + (reg ? S.RegularizationCost(S.x_trial.data()) : 0.0);
      const double actual = cost - cost_trial;
      const double rho = predicted > 0 ? actual / predicted : (actual > 0 ? 1.0 : -1.0);
      if (rho > o.min_relative_decrease) {
        std::swap(S.x, S.x_trial);
        std::swap(S.r, S.r_trial);
        std::swap(S.jac, S.jac_trial);
        x = S.x.data();
        within = within_trial;
        if (Canonicalize(x)) within = S.Evaluate(x, S.r.data(), S.jac.data(), true);
        const double previous = cost;
        cost = cost_trial;
        if (within) return IkAttemptEnd::kConverged;
        if (std::abs(actual) <= o.function_tolerance * previous) return IkAttemptEnd::kStalled;
        const double t = 2 * rho - 1;
        lambda = std::max(lambda * std::max(1.0 / 3.0, 1.0 - t * t * t), 1e-15);
        nu = 2;
      } else {
        lambda *= nu;
        nu *= 2;
        if (lambda > 1e32) return IkAttemptEnd::kStalled;
      }
    }
  }
};

// A uniformly random parameter vector within the limits (the root translation keeps `keep`'s).
void RandomParams(const IkSolver::Impl& s, SplitMix* rng, const double* keep, double* p) {
  for (const IkFreeJoint& f : s.free_joints) {
    const JointModel& jm = s.rig->joint(f.joint);
    double* q = p + f.offset;
    switch (f.type) {
      case JointType::kHinge:
      case JointType::kEuler:
        for (int k = 0; k < f.np; ++k) q[k] = s.lower[f.offset + k] + rng->Uniform() * (s.upper[f.offset + k] - s.lower[f.offset + k]);
        break;
      case JointType::kBall: {
        Eigen::Quaterniond r(rng->Gaussian(), rng->Gaussian(), rng->Gaussian(), rng->Gaussian());
        r.normalize();
        Put(q, QuaternionToAngleAxis(r));
        break;
      }
      case JointType::kSwingTwist: {
        q[0] = jm.min_angle + rng->Uniform() * (jm.max_angle - jm.min_angle);
        const double rad = 0.9 * std::sqrt(rng->Uniform()), ang = 2 * kPi * rng->Uniform();
        const double scale = rad > 1e-12 ? std::atanh(rad) / rad : 1.0;
        q[1] = rad * std::cos(ang) * scale;
        q[2] = rad * std::sin(ang) * scale;
        break;
      }
      case JointType::kLocked: break;
    }
  }
  if (s.rig->translation_offset() >= 0) {
    for (int k = 0; k < 3; ++k) p[s.rig->translation_offset() + k] = keep[s.rig->translation_offset() + k];
  }
}

// Turns and moves the translating root (a ball joint) by the rigid motion that best carries the
// position-bearing effector points onto their targets (weighted Kabsch; translation only with fewer
// than three points), writing its parameters into p. A cheap global guess for full-body problems whose
// start faces the wrong way. Returns false when it does not apply.
bool AlignRoot(IkSolver::Impl& s, double* p) {
  const IkRig& rig = *s.rig;
  const int root = rig.translated_root();
  if (root < 0 || rig.joint(root).type != JointType::kBall) return false;
  s.Evaluate(p, s.r_trial.data(), nullptr);
  Eigen::Vector3d pc = Eigen::Vector3d::Zero(), tc = Eigen::Vector3d::Zero();
  double wsum = 0;
  int count = 0;
  for (size_t k = 0; k < s.slots.size(); ++k) {
    const IkTarget& t = s.targets[k];
    if ((t.type != IkTargetType::kPosition && t.type != IkTargetType::kPose) || t.weight <= 0) continue;
    const Effector& e = rig.effector(t.effector);
    pc += t.weight * (s.model[e.joint] * e.offset);
    tc += t.weight * t.position;
    wsum += t.weight;
    ++count;
  }
  if (count == 0) return false;
  pc /= wsum;
  tc /= wsum;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  if (count >= 3) {
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < s.slots.size(); ++k) {
      const IkTarget& t = s.targets[k];
      if ((t.type != IkTargetType::kPosition && t.type != IkTargetType::kPose) || t.weight <= 0) continue;
      const Effector& e = rig.effector(t.effector);
      cov += t.weight * (t.position - tc) * (s.model[e.joint] * e.offset - pc).transpose();
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
    if (svd.singularValues()[1] > 1e-9 * std::max(1.0, svd.singularValues()[0])) {  // not collinear
      Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
      d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
      rotation = svd.matrixU() * d * svd.matrixV().transpose();
    }
  }
  // Model-space motion x -> R (x - pc) + tc applied to the root: new local = parent⁻¹ A parent local.
  Affine3<double> a = Affine3<double>::Identity();
  a.linear() = rotation;
  a.translation() = tc - rotation * pc;
  const int parent = rig.skeleton().parent(root);
  const Affine3<double> pm = parent == kNoParent ? Affine3<double>::Identity() : s.model[parent];
  const Affine3<double> local = Affine3<double>(pm.inverse() * a * pm) * s.local[root].ToAffine();
  const Eigen::Matrix3d rl = local.linear().colwise().normalized();
  rig.RotationToParams(root, Eigen::Quaterniond(rl).normalized(), p + rig.param_offset(root));
  const Eigen::Vector3d t = local.translation() - rig.skeleton().rest_local(root).translation;
  for (int k = 0; k < 3; ++k) p[rig.translation_offset() + k] = t[k];
  return true;
}

// Null-space limit avoidance (ik_solver.h): moves x along the null space of the targets' Jacobian at x
// down the gradient of the limit barrier Σ 1 / (1 - tᵢ²) (tᵢ: a bounded parameter's place in its range,
// -1 at the lower bound, 1 at the upper), by null_space_avoidance times the projected gradient and at
// most null_space_avoidance_step per parameter. Needs fewer residual rows than parameters; the
// projection I - Jᵀ (J Jᵀ + εI)⁻¹ J runs in the m x m workspace. Allocates nothing.
void NullSpaceStep(IkSolver::Impl& s, double* x) {
  const IkSolverOptions& o = s.options;
  const int n = s.n, m = s.m;
  if (m >= n) return;
  s.Evaluate(x, s.r.data(), s.jac.data(), true);
  double* g = s.grad.data();
  for (int i = 0; i < n; ++i) {
    g[i] = 0;
    if (!std::isfinite(s.lower[i]) || !std::isfinite(s.upper[i]) || !(s.upper[i] > s.lower[i])) continue;
    const double half = 0.5 * (s.upper[i] - s.lower[i]), mid = 0.5 * (s.upper[i] + s.lower[i]);
    const double t = std::clamp((x[i] - mid) / half, -0.999, 0.999), d = 1 - t * t;
    g[i] = 2 * t / (d * d * half);
  }
  const double* jac = s.jac.data();
  double* u = s.z.data();
  Eigen::Map<Eigen::MatrixXd> M(s.normal.data(), m, m);
  M.setZero();
  for (int a = 0; a < m; ++a) u[a] = 0;
  for (int c = 0; c < n; ++c) {
    const double* jc = jac + static_cast<size_t>(c) * m;
    for (int a = 0; a < m; ++a) {
      u[a] += jc[a] * g[c];
      for (int b = 0; b < m; ++b) M(a, b) += jc[a] * jc[b];
    }
  }
  const double eps = 1e-8 * M.trace() + 1e-12;
  for (int a = 0; a < m; ++a) M(a, a) += eps;
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(M);
  if (llt.info() != Eigen::Success) return;
  Eigen::Map<Eigen::VectorXd> uv(u, m);
  llt.solveInPlace(uv);
  double* d = s.step.data();
  double dmax = 0;
  for (int c = 0; c < n; ++c) {
    const double* jc = jac + static_cast<size_t>(c) * m;
    double v = 0;
    for (int a = 0; a < m; ++a) v += jc[a] * u[a];
    d[c] = -o.null_space_avoidance * (g[c] - v);
    dmax = std::max(dmax, std::abs(d[c]));
  }
  const double scale = dmax > o.null_space_avoidance_step ? o.null_space_avoidance_step / dmax : 1.0;
  for (int c = 0; c < n; ++c) x[c] = std::clamp(x[c] + scale * d[c], s.lower[c], s.upper[c]);
}

// Tightens (on) the box of every rotation parameter to within max_joint_step of the previous frame's
// value, or restores the rig's limits (off). The root translation keeps its limits.
void SetStepBox(IkSolver::Impl& s, bool on) {
  const std::span<const double> lo = s.rig->lower_bounds(), hi = s.rig->upper_bounds();
  std::copy(lo.begin(), lo.end(), s.lower.begin());
  std::copy(hi.begin(), hi.end(), s.upper.begin());
  s.step_box = on;
  if (!on) return;
  const double step = s.options.max_joint_step;
  for (const IkFreeJoint& f : s.free_joints) {
    for (int k = 0; k < f.np; ++k) {
      const int i = f.offset + k;
      s.lower[i] = std::max(s.lower[i], s.prev_params[i] - step);
      s.upper[i] = std::min(s.upper[i], s.prev_params[i] + step);
    }
  }
}

void SetMessage(IkReport* report, const char* format, double a = 0, double b = 0, double c = 0) {
  char buffer[256];
  std::snprintf(buffer, sizeof buffer, format, a, b, c);
  report->message.assign(buffer);
}

Status CheckLayout(const IkSolver::Impl& s, std::span<const IkTarget> targets) {
  if (targets.size() != s.slots.size()) {
    return InvalidArgument("the solver was built for " + std::to_string(s.slots.size()) + " targets, got " +
                           std::to_string(targets.size()));
  }
  for (size_t i = 0; i < targets.size(); ++i) {
    const IkTargetSlot& slot = s.slots[i];
    const IkTarget& t = targets[i];
    if (t.type != slot.type || t.effector != slot.effector ||
        (t.type == IkTargetType::kAim && (t.up.squaredNorm() > 0) != slot.aim_up)) {
      return InvalidArgument("target " + std::to_string(i) + " differs from the solver's layout (type, effector or aim up)");
    }
  }
  return Status::Ok();
}

}  // namespace

// ---------------------------------------------------------------------------------------------------
// IkSolver.

IkSolver::IkSolver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
IkSolver::IkSolver(IkSolver&&) noexcept = default;
IkSolver& IkSolver::operator=(IkSolver&&) noexcept = default;
IkSolver::~IkSolver() = default;

const IkSolverOptions& IkSolver::options() const { return impl_->options; }
const IkRig& IkSolver::rig() const { return *impl_->rig; }
int IkSolver::num_residuals() const { return impl_->m; }

Result<IkSolver> IkSolver::Create(const IkRig& rig, std::span<const IkTarget> layout, const IkSolverOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  RIGSOLVE_RETURN_IF_ERROR(ValidateTargets(rig, layout));
  auto impl = std::make_unique<Impl>();
  Impl& s = *impl;
  s.rig = &rig;
  s.skeleton = &rig.skeleton();
  s.options = options;
  s.n = rig.num_params();
  const Skeleton& sk = *s.skeleton;
  const int nj = sk.num_joints();
  std::vector<char> needed(nj, 0);
  for (const IkTarget& t : layout) {
    IkTargetSlot slot;
    slot.type = t.type;
    slot.effector = t.effector;
    slot.joint = rig.effector(t.effector).joint;
    slot.aim_up = t.type == IkTargetType::kAim && t.up.squaredNorm() > 0;
    if (t.type == IkTargetType::kPole) {
      slot.parent = sk.parent(slot.joint);
      slot.grand = sk.parent(slot.parent);
    }
    slot.row = s.m;
    slot.rows = IkTargetResidualCount(t);
    s.m += slot.rows;
    s.slots.push_back(slot);
    for (int j = slot.joint; j != kNoParent; j = sk.parent(j)) needed[j] = 1;
  }
  for (int j = 0; j < nj; ++j) {
    if (needed[j]) s.fk_joints.push_back(j);
    if (rig.param_offset(j) >= 0) s.free_joints.push_back({j, rig.param_offset(j), rig.joint(j).num_params(), rig.joint(j).type});
  }
  // Sparsity: the columns each slot depends on (ascending), and the columns each pair shares.
  auto below = [&](int ancestor, int joint) { return ancestor <= joint && joint < sk.subtree_end(ancestor); };
  std::vector<std::vector<int>> slot_cols(s.slots.size());
  for (size_t k = 0; k < s.slots.size(); ++k) {
    for (const IkFreeJoint& f : s.free_joints) {
      if (below(f.joint, s.slots[k].joint)) for (int i = 0; i < f.np; ++i) slot_cols[k].push_back(f.offset + i);
    }
    if (rig.translated_root() >= 0 && below(rig.translated_root(), s.slots[k].joint)) {
      for (int i = 0; i < 3; ++i) slot_cols[k].push_back(rig.translation_offset() + i);
    }
    std::sort(slot_cols[k].begin(), slot_cols[k].end());
  }
  s.cols_begin.push_back(0);
  for (const auto& c : slot_cols) {
    s.cols.insert(s.cols.end(), c.begin(), c.end());
    s.cols_begin.push_back(static_cast<int>(s.cols.size()));
  }
  s.common_begin.push_back(0);
  for (size_t a = 0; a < s.slots.size(); ++a) {
    for (size_t b = 0; b < s.slots.size(); ++b) {
      std::vector<int> shared;
      std::set_intersection(slot_cols[a].begin(), slot_cols[a].end(), slot_cols[b].begin(), slot_cols[b].end(),
                            std::back_inserter(shared));
      for (size_t i = 0; i < shared.size();) {  // as [begin, end) runs
        size_t e = i + 1;
        while (e < shared.size() && shared[e] == shared[e - 1] + 1) ++e;
        s.common.push_back(shared[i]);
        s.common.push_back(shared[e - 1] + 1);
        i = e;
      }
      s.common_begin.push_back(static_cast<int>(s.common.size()));
    }
  }
  s.lower.assign(rig.lower_bounds().begin(), rig.lower_bounds().end());
  s.upper.assign(rig.upper_bounds().begin(), rig.upper_bounds().end());

  s.rest_params = rig.RestParams();
  s.local.resize(nj);
  s.model.resize(nj, Affine3<double>::Identity());
  s.rotation.resize(nj, Eigen::Matrix3d::Identity());
  s.body_w.resize(s.n, Eigen::Vector3d::Zero());
  s.omega.resize(s.n, Eigen::Vector3d::Zero());
  const int n = s.n, m = s.m;
  for (auto* v : {&s.reg_weight, &s.reg_center, &s.prev_params, &s.x, &s.x_trial, &s.x_best, &s.x_start, &s.x_last, &s.x_glide, &s.grad,
                  &s.inv_lambda, &s.shift, &s.dx, &s.step, &s.diag}) {
    v->assign(n, 0.0);
  }
  for (auto* v : {&s.r, &s.r_trial, &s.jstep, &s.z}) v->assign(std::max(m, 1), 0.0);
  s.jac.assign(static_cast<size_t>(std::max(m, 1)) * n, 0.0);
  s.fixed.assign(n, 0);
  s.slot_ok.assign(s.slots.size(), 0);
  s.jac_trial.assign(s.jac.size(), 0.0);
  s.woodbury = m <= n;
  s.normal.assign(s.woodbury ? static_cast<size_t>(std::max(m, 1)) * std::max(m, 1) : static_cast<size_t>(n) * n, 0.0);
  if (options.backend == IkBackend::kCeres) s.ceres = internal::MakeCeresBackend(&s);
  return IkSolver(std::move(impl));
}

Status IkSolver::SetOptions(const IkSolverOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  const bool had_user_terms = static_cast<bool>(impl_->options.user_terms);
  impl_->options = options;
  // User terms are added when the problem is built: new ones (or none after some) need a new problem.
  if (options.backend == IkBackend::kCeres && (!impl_->ceres || had_user_terms || options.user_terms)) {
    impl_->ceres = internal::MakeCeresBackend(impl_.get());
  }
  return Status::Ok();
}

Status IkSolver::EvaluateResiduals(std::span<const IkTarget> targets, const Pose& base, std::span<const double> x,
                                   std::span<double> residuals, std::span<double> jacobian) {
  Impl& s = *impl_;
  RIGSOLVE_RETURN_IF_ERROR(ValidateTargets(*s.rig, targets));
  RIGSOLVE_RETURN_IF_ERROR(CheckLayout(s, targets));
  if (base.num_joints() != s.skeleton->num_joints()) return InvalidArgument("base pose has the wrong joint count");
  if (static_cast<int>(x.size()) != s.n || static_cast<int>(residuals.size()) != s.m ||
      (!jacobian.empty() && jacobian.size() != static_cast<size_t>(s.m) * s.n)) {
    return InvalidArgument("EvaluateResiduals: x, residuals or jacobian has the wrong size");
  }
  s.targets = targets;
  std::copy(base.local.begin(), base.local.end(), s.local.begin());
  s.Evaluate(x.data(), residuals.data(), jacobian.empty() ? nullptr : jacobian.data());
  return Status::Ok();
}

IkReport IkSolver::Solve(std::span<const IkTarget> targets, Pose* pose) {
  IkReport report;
  Solve(targets, pose, &report);
  return report;
}

void IkSolver::Solve(std::span<const IkTarget> targets, Pose* pose, IkReport* report) {
  const IkClock::time_point start_time = IkClock::now();
  Impl& s = *impl_;
  const IkSolverOptions& o = s.options;
  report->iterations = 0;
  report->restarts = 0;
  auto finish_time = [&] {
    report->time_us = std::chrono::duration<double, std::micro>(IkClock::now() - start_time).count();
  };
  auto invalid = [&](const Status& status) {
    report->status = IkStatus::kInvalidInput;
    report->message.assign(status.message());
    report->position_errors.clear();
    report->orientation_errors.clear();
    report->max_position_error = report->max_orientation_error = 0;
    finish_time();
  };
  if (Status st = ValidateTargets(*s.rig, targets); !st.ok()) return invalid(st);
  if (Status st = CheckLayout(s, targets); !st.ok()) return invalid(st);
  if (pose == nullptr) return invalid(InvalidArgument("pose is null"));
  if (pose->num_joints() != s.skeleton->num_joints()) {
    return invalid(InvalidArgument("pose has " + std::to_string(pose->num_joints()) + " joints, the skeleton " +
                                   std::to_string(s.skeleton->num_joints())));
  }
  if (!PoseFinite(*pose)) return invalid(InvalidArgument("pose holds NaN or Inf"));

  s.targets = targets;
  std::copy(pose->local.begin(), pose->local.end(), s.local.begin());
  s.iterations_used = 0;
  s.has_deadline = o.max_time_us > 0;
  s.deadline = start_time + std::chrono::duration_cast<IkClock::duration>(std::chrono::duration<double, std::micro>(o.max_time_us));

  // Regularisation: per parameter weight and centre (weighted mean of rest and previous).
  const int n = s.n;
  s.rig->PoseToParams(*pose, s.prev_params.data());
  s.use_regularization = false;
  for (const IkFreeJoint& f : s.free_joints) {
    const double wr = o.rest_weight + s.rig->joint(f.joint).stiffness;
    for (int k = 0; k < f.np; ++k) {
      const int i = f.offset + k;
      s.reg_weight[i] = wr + o.previous_weight;
      s.reg_center[i] = s.reg_weight[i] > 0 ? (wr * s.rest_params[i] + o.previous_weight * s.prev_params[i]) / s.reg_weight[i] : 0.0;
    }
  }
  if (const int t = s.rig->translation_offset(); t >= 0) {
    for (int k = 0; k < 3; ++k) {
      s.reg_weight[t + k] = o.rest_weight + o.previous_weight;
      s.reg_center[t + k] = s.reg_weight[t + k] > 0
                                ? (o.rest_weight * s.rest_params[t + k] + o.previous_weight * s.prev_params[t + k]) / s.reg_weight[t + k]
                                : 0.0;
    }
  }
  for (int i = 0; i < n; ++i) s.use_regularization = s.use_regularization || s.reg_weight[i] > 0;
  // Limit avoidance on warm starts: the previous-frame centre of a bounded parameter in the outer margin
  // of its range moves towards the middle by up to limit_avoidance_rate of its half-range (ik_solver.h).
  if (o.start == IkStart::kPose && o.previous_weight > 0 && o.limit_avoidance_rate > 0) {
    const double margin = o.limit_avoidance_margin;
    for (int i = 0; i < n; ++i) {
      if (!std::isfinite(s.lower[i]) || !std::isfinite(s.upper[i]) || !(s.upper[i] > s.lower[i])) continue;
      const double half = 0.5 * (s.upper[i] - s.lower[i]), mid = 0.5 * (s.upper[i] + s.lower[i]);
      const double t = (s.prev_params[i] - mid) / half;  // -1 at the lower bound, 1 at the upper
      const double depth = std::clamp((std::abs(t) - (1 - margin)) / margin, 0.0, 1.0);
      if (depth <= 0) continue;
      const double shift = std::min(o.limit_avoidance_rate * half * depth, std::abs(s.prev_params[i] - mid)) * (t > 0 ? -1 : 1);
      s.reg_center[i] += o.previous_weight * shift / s.reg_weight[i];
    }
  }

  // The first start.
  std::vector<double>& x = s.x;
  switch (o.start) {
    case IkStart::kPose:
      std::copy(s.prev_params.begin(), s.prev_params.end(), x.begin());
      if (o.previous_weight > 0 && o.null_space_avoidance > 0) {
        NullSpaceStep(s, x.data());
        for (int i = 0; i < n; ++i) s.reg_center[i] += o.previous_weight * (x[i] - s.prev_params[i]) / s.reg_weight[i];
      }
      break;
    case IkStart::kRest: std::copy(s.rest_params.begin(), s.rest_params.end(), x.begin()); break;
    case IkStart::kMidRange: {
      std::copy(s.rest_params.begin(), s.rest_params.end(), x.begin());
      for (const IkFreeJoint& f : s.free_joints) {
        const JointModel& jm = s.rig->joint(f.joint);
        double* p = x.data() + f.offset;
        if (f.type == JointType::kHinge) p[0] = 0.5 * (jm.min_angle + jm.max_angle);
        if (f.type == JointType::kSwingTwist) { p[0] = 0.5 * (jm.min_angle + jm.max_angle); p[1] = p[2] = 0; }
        if (f.type == JointType::kEuler) for (int a = 0; a < 3; ++a) p[a] = 0.5 * (jm.euler_min[a] + jm.euler_max[a]);
      }
      break;
    }
  }
  SplitMix rng{o.seed};
  LmContext lm{&s};
  double best_cost = std::numeric_limits<double>::infinity();
  bool best_within = false, any_stalled = false, have_best = false;
  int attempts = 0;
  std::copy(x.begin(), x.end(), s.x_best.begin());
  std::copy(x.begin(), x.end(), s.x_start.begin());  // random restarts keep its root translation
  if (o.align_root && o.start != IkStart::kPose) AlignRoot(s, x.data());
  auto run_attempt = [&](bool reg, bool last) -> IkAttemptEnd {
    const int cap = last ? std::numeric_limits<int>::max() : o.max_iterations_per_attempt;
    IkAttemptEnd end;
    if (o.backend == IkBackend::kCeres) {  // s.ceres is made by Create / SetOptions; kept after a switch back
      int used = 0;
      end = s.ceres->Run(x.data(), cap, reg, &used);
      s.iterations_used += used;
    } else {
      // A warm start (the pose passed in, on the first attempt) is near the answer: Gauss-Newton-like.
      const bool warm = o.start == IkStart::kPose && attempts == 0;
      end = lm.Run(cap, reg, warm ? o.warm_start_trust_region_radius : o.initial_trust_region_radius);
    }
    return end;
  };
  auto consider = [&](IkAttemptEnd end) {
    // Score the attempt by its target cost (regularisation excluded).
    const bool within = s.Evaluate(s.x.data(), s.r.data(), nullptr);
    const double cost = lm.TargetCost(s.r.data());
    if (end == IkAttemptEnd::kStalled) any_stalled = true;
    if (!have_best || (within && !best_within) || (within == best_within && cost < best_cost)) {
      have_best = true;
      best_cost = cost;
      best_within = within;
      std::copy(s.x.begin(), s.x.end(), s.x_best.begin());
    }
  };
  // Per-frame step box (warm starts, max_joint_step): first a solve within it; when that misses the
  // targets, the ordinary solve below finds x_far and the answer moves towards it by at most the step.
  const bool step_capped = o.start == IkStart::kPose && o.max_joint_step > 0 && o.backend == IkBackend::kBuiltin;
  bool held_back = false;
  int box_attempts = 0;  // the solve within the step box counts as an attempt (restarts = attempts - 1)
  if (step_capped) {
    ++box_attempts;
    SetStepBox(s, true);
    IkAttemptEnd end = run_attempt(s.use_regularization, true);
    if (end == IkAttemptEnd::kStalled && s.use_regularization && o.polish) end = run_attempt(false, true);
    consider(end);
    SetStepBox(s, false);
    if (!best_within && s.BudgetLeft()) {
      held_back = true;
      // Still gliding from the answer last returned: track the same far solution.
      bool continuing = s.gliding;
      for (int i = 0; i < n && continuing; ++i) continuing = std::abs(s.prev_params[i] - s.x_last[i]) <= 1e-9;
      const std::vector<double>& from = continuing ? s.x_glide : s.x_start;
      std::copy(from.begin(), from.end(), x.begin());
      have_best = any_stalled = false;
      best_cost = std::numeric_limits<double>::infinity();
    }
  }
  while (!step_capped || held_back) {
    const bool last = attempts >= o.max_restarts;
    IkAttemptEnd end = run_attempt(s.use_regularization, last);
    if (end == IkAttemptEnd::kStalled && s.use_regularization && o.polish) {
      // The regularised minimum missed the targets: continue without regularisation from there.
      end = run_attempt(false, last);
    }
    consider(end);
    ++attempts;
    if (best_within || end == IkAttemptEnd::kBudget || attempts > o.max_restarts || !s.BudgetLeft()) break;
    // A full random restart; every other one also aligns the root (alternating keeps both kinds of
    // start: aligned ones fix a body facing the wrong way, unaligned ones escape a misleading alignment).
    RandomParams(s, &rng, s.x_start.data(), x.data());
    if (o.align_root && attempts % 2 == 1) AlignRoot(s, x.data());
  }
  if (!best_within && s.use_regularization && o.polish && s.BudgetLeft() && (!step_capped || held_back)) {
    std::copy(s.x_best.begin(), s.x_best.end(), x.begin());
    consider(run_attempt(false, true));
  }
  s.gliding = held_back && best_within;
  if (s.gliding) std::copy(s.x_best.begin(), s.x_best.end(), s.x_glide.begin());
  if (held_back) {
    // Towards the far answer by at most max_joint_step per rotation parameter.
    for (const IkFreeJoint& f : s.free_joints) {
      for (int k = 0; k < f.np; ++k) {
        const int i = f.offset + k;
        s.x_best[i] = std::clamp(s.x_best[i], s.prev_params[i] - o.max_joint_step, s.prev_params[i] + o.max_joint_step);
      }
    }
  }

  // Write the answer and report it by the shared measure.
  const bool within = s.Evaluate(s.x_best.data(), s.r.data(), nullptr);
  s.rig->ParamsToPose<double>(s.x_best.data(), pose);
  if (step_capped) s.rig->PoseToParams(*pose, s.x_last.data());
  EvaluateTargets(*s.rig, *pose, targets, report, s.model);
  report->iterations = s.iterations_used;
  report->restarts = std::max(0, box_attempts + attempts - 1);
  if (within) {
    report->status = IkStatus::kConverged;
    report->message.clear();
  } else if (s.gliding) {
    report->status = IkStatus::kBudgetExhausted;
    SetMessage(report, "per-frame joint step (%.3g rad) spent: max position error %.3g m, orientation error %.3g rad",
               o.max_joint_step, report->max_position_error, report->max_orientation_error);
  } else if (any_stalled) {
    report->status = IkStatus::kUnreachableBestEffort;
    SetMessage(report, "targets missed at a local minimum: max position error %.3g m, orientation error %.3g rad",
               report->max_position_error, report->max_orientation_error);
  } else {
    report->status = IkStatus::kBudgetExhausted;
    if (s.iterations_used >= o.max_iterations) {
      SetMessage(report, "iteration budget (%.0f) spent: max position error %.3g m, orientation error %.3g rad",
                 o.max_iterations, report->max_position_error, report->max_orientation_error);
    } else {
      SetMessage(report, "time budget (%.0f us) spent: max position error %.3g m, orientation error %.3g rad", o.max_time_us,
                 report->max_position_error, report->max_orientation_error);
    }
  }
  finish_time();
}

IkReport SolveIk(const IkRig& rig, std::span<const IkTarget> targets, const IkSolverOptions& options, Pose* pose) {
  Result<IkSolver> solver = IkSolver::Create(rig, targets, options);
  if (!solver.ok()) {
    IkReport report;
    report.status = IkStatus::kInvalidInput;
    report.message = solver.status().message();
    return report;
  }
  return solver->Solve(targets, pose);
}

}  // namespace rigsolve
