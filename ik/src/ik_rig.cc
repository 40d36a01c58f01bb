#include "rigsolve/ik/ik_rig.h"

#include <algorithm>
#include <cmath>
#include <set>

namespace rigsolve {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

double WrapAngle(double a) {
  a = std::fmod(a + kPi, 2 * kPi);
  if (a < 0) a += 2 * kPi;
  return a - kPi;
}

// Rotation angle of q about unit axis a, in (-pi, pi]: the twist of a swing-twist split q = S T.
double TwistAngle(const Eigen::Quaterniond& q, const Eigen::Vector3d& a) {
  return WrapAngle(2 * std::atan2(q.vec().dot(a), q.w()));
}

// The angle equivalent to `a` (mod 2 pi) nearest to the range [lo, hi], clamped into it: a range that
// reaches past +-pi (e.g. [100, 250] degrees) keeps angles that wrap to the other side.
double ClampAngle(double a, double lo, double hi) {
  double best = std::clamp(a, lo, hi), best_d = std::abs(best - a);
  for (double c : {a - 2 * kPi, a + 2 * kPi}) {
    const double cc = std::clamp(c, lo, hi);
    if (std::abs(cc - c) < best_d) { best = cc; best_d = std::abs(cc - c); }
  }
  return best;
}

std::string JointLabel(const Skeleton& s, int j) { return "joint " + std::to_string(j) + " ('" + s.name(j) + "')"; }

}  // namespace

const char* JointTypeName(JointType type) {
  switch (type) {
    case JointType::kLocked: return "locked";
    case JointType::kHinge: return "hinge";
    case JointType::kEuler: return "euler";
    case JointType::kBall: return "ball";
    case JointType::kSwingTwist: return "swing_twist";
  }
  return "unknown";
}

JointModel JointModel::Locked() { return JointModel(); }
JointModel JointModel::Ball(double stiffness) {
  JointModel m;
  m.type = JointType::kBall;
  m.stiffness = stiffness;
  return m;
}
JointModel JointModel::Hinge(const Eigen::Vector3d& axis, double min_angle, double max_angle) {
  JointModel m;
  m.type = JointType::kHinge;
  m.axis = axis.normalized();
  m.min_angle = min_angle;
  m.max_angle = max_angle;
  return m;
}
JointModel JointModel::SwingTwist(const Eigen::Vector3d& twist_axis, double twist_min, double twist_max, double swing_y,
                                  double swing_z) {
  JointModel m;
  m.type = JointType::kSwingTwist;
  m.axis = twist_axis.normalized();
  m.min_angle = twist_min;
  m.max_angle = twist_max;
  m.swing_y = swing_y;
  m.swing_z = swing_z;
  return m;
}
JointModel JointModel::Euler(const std::string& order, const Eigen::Vector3d& min, const Eigen::Vector3d& max) {
  JointModel m;
  m.type = JointType::kEuler;
  m.euler_order = order;
  m.euler_min = min;
  m.euler_max = max;
  return m;
}

int JointModel::num_params() const {
  switch (type) {
    case JointType::kLocked: return 0;
    case JointType::kHinge: return 1;
    default: return 3;
  }
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> JointModel::SwingAxes() const {
  const Eigen::Vector3d a = axis.normalized();
  Eigen::Index least = 0;
  a.cwiseAbs().minCoeff(&least);
  const Eigen::Vector3d e1 = a.cross(Eigen::Vector3d::Unit(least)).normalized();
  return {e1, a.cross(e1)};
}

IkRigDesc IkRigDesc::AllLocked(const Skeleton& skeleton) {
  IkRigDesc d;
  d.joints.assign(skeleton.num_joints(), JointModel::Locked());
  return d;
}

Result<IkRig> IkRig::Build(const Skeleton& skeleton, IkRigDesc desc) {
  const int n = skeleton.num_joints();
  if (static_cast<int>(desc.joints.size()) != n) {
    return InvalidArgument("ik rig has " + std::to_string(desc.joints.size()) + " joint models for a " + std::to_string(n) +
                           "-joint skeleton");
  }
  IkRig rig;
  rig.skeleton_ = &skeleton;
  rig.param_offset_.assign(n, -1);
  rig.swing_axes_.resize(n);
  for (int j = 0; j < n; ++j) {
    JointModel& m = desc.joints[j];
    const std::string label = JointLabel(skeleton, j) + " (" + JointTypeName(m.type) + ")";
    if (!std::isfinite(m.stiffness) || m.stiffness < 0) return InvalidArgument(label + ": stiffness must be finite and >= 0");
    if (m.type == JointType::kHinge || m.type == JointType::kSwingTwist) {
      if (!m.axis.allFinite() || m.axis.norm() < 1e-9) return InvalidArgument(label + ": axis is zero or not finite");
      m.axis.normalize();
      if (!(m.min_angle <= m.max_angle) || !std::isfinite(m.min_angle) || !std::isfinite(m.max_angle)) {
        return InvalidArgument(label + ": angle range [" + std::to_string(m.min_angle) + ", " + std::to_string(m.max_angle) +
                               "] is empty or not finite");
      }
    }
    if (m.type == JointType::kSwingTwist) {
      for (double h : {m.swing_y, m.swing_z}) {
        if (!(h > 0 && h < kPi)) return InvalidArgument(label + ": swing half-angles must be in (0, pi)");
      }
      rig.swing_axes_[j] = m.SwingAxes();
    }
    if (m.type == JointType::kEuler) {
      const std::string& o = m.euler_order;
      const bool letters = o.size() == 3 && std::all_of(o.begin(), o.end(), [](char c) { return c == 'X' || c == 'Y' || c == 'Z'; });
      if (!letters || o[0] == o[1] || o[1] == o[2]) {
        return InvalidArgument(label + ": euler order '" + o + "' is not three of X, Y, Z with no two neighbours equal");
      }
      for (int a = 0; a < 3; ++a) {
        if (!(m.euler_min[a] <= m.euler_max[a]) || !std::isfinite(m.euler_min[a]) || !std::isfinite(m.euler_max[a])) {
          return InvalidArgument(label + ": euler range " + std::to_string(a) + " is empty or not finite");
        }
      }
    }
    if (m.type == JointType::kLocked) continue;
    rig.param_offset_[j] = rig.num_params_;
    const int np = m.num_params();
    for (int i = 0; i < np; ++i) {
      double lo = -kInf, hi = kInf;
      if (m.type == JointType::kHinge || (m.type == JointType::kSwingTwist && i == 0)) { lo = m.min_angle; hi = m.max_angle; }
      if (m.type == JointType::kEuler) { lo = m.euler_min[i]; hi = m.euler_max[i]; }
      rig.lower_.push_back(lo);
      rig.upper_.push_back(hi);
    }
    rig.num_params_ += np;
  }
  if (desc.root_translates) {
    if (desc.translation_joint < 0 || desc.translation_joint >= n) {
      return InvalidArgument("ik rig: translation joint " + std::to_string(desc.translation_joint) + " is out of range");
    }
    rig.translation_offset_ = rig.num_params_;
    rig.translated_root_ = desc.translation_joint;
    for (int i = 0; i < 3; ++i) { rig.lower_.push_back(-kInf); rig.upper_.push_back(kInf); }
    rig.num_params_ += 3;
  }
  if (rig.num_params_ == 0) return InvalidArgument("ik rig frees no joint and no translation: nothing to solve");
  std::set<std::string> names;
  for (const Effector& e : desc.effectors) {
    if (e.name.empty()) return InvalidArgument("ik rig: an effector has an empty name");
    if (!names.insert(e.name).second) return InvalidArgument("ik rig: effector '" + e.name + "' is defined twice");
    if (e.joint < 0 || e.joint >= n) return InvalidArgument("ik rig: effector '" + e.name + "' names joint " + std::to_string(e.joint) + ", out of range");
    if (!e.offset.allFinite()) return InvalidArgument("ik rig: effector '" + e.name + "' offset is not finite");
  }
  rig.desc_ = std::move(desc);
  return rig;
}

int IkRig::FindEffector(const std::string& name) const {
  for (int e = 0; e < num_effectors(); ++e) {
    if (desc_.effectors[e].name == name) return e;
  }
  return -1;
}

void IkRig::RotationToParams(int j, const Eigen::Quaterniond& local_rotation, double* x) const {
  const JointModel& m = desc_.joints[j];
  Eigen::Quaterniond d = (skeleton_->rest_local(j).rotation.conjugate() * local_rotation).normalized();
  switch (m.type) {
    case JointType::kLocked: return;
    case JointType::kHinge:
      x[0] = ClampAngle(TwistAngle(d, m.axis), m.min_angle, m.max_angle);
      return;
    case JointType::kBall: {
      const Eigen::Vector3d v = QuaternionToAngleAxis(d);
      x[0] = v.x(); x[1] = v.y(); x[2] = v.z();
      return;
    }
    case JointType::kEuler: {
      const Eigen::Matrix3d r = d.toRotationMatrix();
      auto idx = [](char c) { return c == 'X' ? 0 : c == 'Y' ? 1 : 2; };
      const Eigen::Vector3d e = r.eulerAngles(idx(m.euler_order[0]), idx(m.euler_order[1]), idx(m.euler_order[2]));
      // Two angle triples give the same rotation: take the one the box clamps least.
      const bool proper = m.euler_order[0] == m.euler_order[2];  // e.g. ZXZ
      const Eigen::Vector3d alt = proper ? Eigen::Vector3d(e[0] + kPi, -e[1], e[2] + kPi) : Eigen::Vector3d(e[0] + kPi, kPi - e[1], e[2] + kPi);
      double best = kInf;
      for (const Eigen::Vector3d& cand : {e, alt}) {
        Eigen::Vector3d w(WrapAngle(cand[0]), WrapAngle(cand[1]), WrapAngle(cand[2]));
        const Eigen::Vector3d c = w.cwiseMax(m.euler_min).cwiseMin(m.euler_max);
        const double cost = (c - w).squaredNorm();
        if (cost < best) { best = cost; x[0] = c[0]; x[1] = c[1]; x[2] = c[2]; }
      }
      return;
    }
    case JointType::kSwingTwist: {
      const double tw = TwistAngle(d, m.axis);
      const Eigen::Quaterniond twist(Eigen::AngleAxisd(tw, m.axis));
      const Eigen::Vector3d s = QuaternionToAngleAxis(Eigen::Quaterniond(d * twist.conjugate()));
      const auto& [e1, e2] = swing_axes_[j];
      Eigen::Vector2d u(s.dot(e1) / m.swing_y, s.dot(e2) / m.swing_z);  // inside the cone iff |u| < 1
      double rho = u.norm();
      // Largest |u| kept: tanh saturates to 1 in double near r = 19; 1 - 1e-12 moves a rotation on the
      // cone's edge by at most 1e-12 * half-angle, far inside PoseWithinLimits' default tolerance.
      const double max_rho = 1 - 1e-12;
      if (rho > max_rho) { u *= max_rho / rho; rho = max_rho; }
      const double scale = rho > 1e-12 ? std::atanh(rho) / rho : 1.0;
      x[0] = ClampAngle(tw, m.min_angle, m.max_angle);
      x[1] = u.x() * scale;
      x[2] = u.y() * scale;
      return;
    }
  }
}

void IkRig::PoseToParams(const Pose& pose, double* x) const {
  for (int j = 0; j < skeleton_->num_joints(); ++j) {
    if (param_offset_[j] >= 0) RotationToParams(j, pose.local[j].rotation, x + param_offset_[j]);
  }
  if (translation_offset_ >= 0) {
    const Eigen::Vector3d t = pose.local[translated_root_].translation - skeleton_->rest_local(translated_root_).translation;
    x[translation_offset_] = t.x(); x[translation_offset_ + 1] = t.y(); x[translation_offset_ + 2] = t.z();
  }
}

std::vector<double> IkRig::RestParams() const {
  std::vector<double> x(num_params_, 0.0);
  PoseToParams(RestPose(*skeleton_), x.data());
  return x;
}

std::vector<double> IkRig::MidRangeParams() const {
  std::vector<double> x = RestParams();
  for (int j = 0; j < skeleton_->num_joints(); ++j) {
    const JointModel& m = desc_.joints[j];
    double* p = x.data() + std::max(param_offset_[j], 0);
    if (m.type == JointType::kHinge) p[0] = 0.5 * (m.min_angle + m.max_angle);
    if (m.type == JointType::kSwingTwist) { p[0] = 0.5 * (m.min_angle + m.max_angle); p[1] = p[2] = 0; }
    if (m.type == JointType::kEuler) for (int a = 0; a < 3; ++a) p[a] = 0.5 * (m.euler_min[a] + m.euler_max[a]);
  }
  return x;
}

}  // namespace rigsolve
