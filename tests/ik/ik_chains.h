// IK fixtures shared by the IK tests and bench/ik_bench.cc, generated in code: the convergence chains
// of issue 4 (a 7-DOF anthropomorphic arm, a Franka-Panda-like arm, a 24-joint tail) and the TRAC-IK
// protocol (random configuration within limits -> forward kinematics gives the target -> solve from
// mid-range -> success = position error < 1e-5 m, orientation error < 1e-4 rad and within limits).
#pragma once

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"

namespace rigsolve::testing {

inline constexpr double kIkPi = 3.14159265358979323846;
inline constexpr double kDeg = kIkPi / 180.0;

// A skeleton and a rig on it, kept at stable addresses (the rig points at the skeleton).
struct IkChain {
  std::string name;
  std::unique_ptr<Skeleton> skeleton;
  std::unique_ptr<IkRig> rig;
  int tip = -1;  // the chain's end effector
};

inline std::unique_ptr<IkChain> MakeChain(const std::string& name, const RawSkeleton& raw,
                                          const std::vector<JointModel>& models, std::vector<Effector> effectors,
                                          bool root_translates = false, int translation_joint = 0) {
  auto chain = std::make_unique<IkChain>();
  chain->name = name;
  chain->skeleton = std::make_unique<Skeleton>(*Skeleton::Build(raw));
  IkRigDesc desc = IkRigDesc::AllLocked(*chain->skeleton);
  for (size_t j = 0; j < models.size(); ++j) desc.joints[j] = models[j];
  desc.effectors = std::move(effectors);
  desc.root_translates = root_translates;
  desc.translation_joint = translation_joint;
  Result<IkRig> rig = IkRig::Build(*chain->skeleton, desc);
  if (!rig.ok()) return nullptr;
  chain->rig = std::make_unique<IkRig>(std::move(rig).value());
  chain->tip = 0;
  return chain;
}

inline RawJoint Joint(const std::string& name, int parent, const Eigen::Vector3d& t,
                      const Eigen::Quaterniond& r = Eigen::Quaterniond::Identity()) {
  RawJoint j;
  j.name = name;
  j.parent = parent;
  j.rest_local.translation = t;
  j.rest_local.rotation = r;
  return j;
}

// 7-DOF human arm in a T-pose along +X (Y up, Z forward): a 3-DOF shoulder (Euler: horizontal flexion
// about Y, elevation about Z, humeral twist about X), an elbow hinge (0..145 degrees from straight), a
// 3-DOF wrist (pronation about X, flexion about Y, deviation about Z). Upper arm 0.30 m, forearm
// 0.25 m, hand effector 0.08 m past the wrist.
inline std::unique_ptr<IkChain> MakeHumanArm() {
  RawSkeleton raw;
  raw.joints = {Joint("shoulder", kNoParent, Eigen::Vector3d(0.2, 1.4, 0)), Joint("elbow", 0, Eigen::Vector3d(0.30, 0, 0)),
                Joint("wrist", 1, Eigen::Vector3d(0.25, 0, 0))};
  std::vector<JointModel> m = {
      JointModel::Euler("YZX", Eigen::Vector3d(-45, -85, -90) * kDeg, Eigen::Vector3d(135, 60, 90) * kDeg),
      JointModel::Hinge(Eigen::Vector3d(0, -1, 0), 0.0, 145 * kDeg),
      JointModel::Euler("XYZ", Eigen::Vector3d(-85, -70, -30) * kDeg, Eigen::Vector3d(85, 70, 20) * kDeg)};
  auto c = MakeChain("human arm 7-DOF", raw, m, {{"hand", 2, Eigen::Vector3d(0.08, 0, 0)}});
  return c;
}

// Franka Emika Panda kinematics (modified DH: a, d, alpha per joint; revolute about each frame's Z) with
// its asymmetric joint limits (radians) and the 0.107 m flange as the effector.
inline std::unique_ptr<IkChain> MakePandaArm() {
  const double a[7] = {0, 0, 0, 0.0825, -0.0825, 0, 0.088};
  const double d[7] = {0.333, 0, 0.316, 0, 0.384, 0, 0};
  const double alpha[7] = {0, -kIkPi / 2, kIkPi / 2, kIkPi / 2, -kIkPi / 2, kIkPi / 2, kIkPi / 2};
  const double lo[7] = {-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
  const double hi[7] = {2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};
  RawSkeleton raw;
  std::vector<JointModel> m;
  for (int i = 0; i < 7; ++i) {
    // RotX(alpha) TransX(a) RotZ(q) TransZ(d) = Trans(a x + RotX(alpha) d z) RotX(alpha) RotZ(q).
    const Eigen::Quaterniond rx(Eigen::AngleAxisd(alpha[i], Eigen::Vector3d::UnitX()));
    const Eigen::Vector3d t = Eigen::Vector3d(a[i], 0, 0) + rx * Eigen::Vector3d(0, 0, d[i]);
    std::string name = "panda_joint";
    name += std::to_string(i + 1);
    raw.joints.push_back(Joint(name, i - 1, t, rx));
    m.push_back(JointModel::Hinge(Eigen::Vector3d::UnitZ(), lo[i], hi[i]));
  }
  return MakeChain("Franka-Panda-like 7-DOF", raw, m, {{"flange", 6, Eigen::Vector3d(0, 0, 0.107)}});
}

// 24 hinges alternating yaw (about Y) and pitch (about Z), 5 cm links along +X, +-25 degrees each.
inline std::unique_ptr<IkChain> MakeTail(int joints = 24, double limit = 25 * kDeg) {
  RawSkeleton raw;
  std::vector<JointModel> m;
  for (int i = 0; i < joints; ++i) {
    std::string name = "tail";
    name += std::to_string(i);
    raw.joints.push_back(Joint(name, i - 1, i == 0 ? Eigen::Vector3d(0, 1, -0.2) : Eigen::Vector3d(0.05, 0, 0)));
    m.push_back(JointModel::Hinge(i % 2 == 0 ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ(), -limit, limit));
  }
  return MakeChain(std::to_string(joints) + "-joint tail", raw, m, {{"tip", joints - 1, Eigen::Vector3d(0.05, 0, 0)}});
}

// Parameters drawn uniformly within the rig's limits: hinge, Euler and twist ranges uniform; ball joints
// a uniform random rotation; swing uniform over the cone's disc (radius < 0.98 in the tanh map); the
// root translation uniform in [-translation_range, translation_range]^3.
inline std::vector<double> RandomParamsWithinLimits(const IkRig& rig, std::mt19937& rng, double translation_range = 0.2) {
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  std::vector<double> x(rig.num_params(), 0.0);
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    const int o = rig.param_offset(j);
    if (o < 0) continue;
    const JointModel& m = rig.joint(j);
    switch (m.type) {
      case JointType::kHinge:
      case JointType::kEuler:
        for (int k = 0; k < m.num_params(); ++k) {
          x[o + k] = rig.lower_bounds()[o + k] + u(rng) * (rig.upper_bounds()[o + k] - rig.lower_bounds()[o + k]);
        }
        break;
      case JointType::kBall: {
        const Eigen::Quaterniond q = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
        const Eigen::Vector3d v = QuaternionToAngleAxis(q);
        for (int k = 0; k < 3; ++k) x[o + k] = v[k];
        break;
      }
      case JointType::kSwingTwist: {
        x[o] = m.min_angle + u(rng) * (m.max_angle - m.min_angle);
        const double rho = 0.98 * std::sqrt(u(rng)), phi = 2 * kIkPi * u(rng);
        const double s = rho > 0 ? std::atanh(rho) / rho : 1.0;
        x[o + 1] = rho * std::cos(phi) * s;
        x[o + 2] = rho * std::sin(phi) * s;
        break;
      }
      case JointType::kLocked: break;
    }
  }
  if (rig.translation_offset() >= 0) {
    for (int k = 0; k < 3; ++k) x[rig.translation_offset() + k] = translation_range * (2 * u(rng) - 1);
  }
  return x;
}

// The pose of parameters x over the rest pose.
inline Pose PoseOf(const IkRig& rig, const std::vector<double>& x) {
  Pose pose = RestPose(rig.skeleton());
  rig.ParamsToPose<double>(x.data(), &pose);
  return pose;
}

// Model-space position and rotation of effector e in `pose`.
inline void EffectorFrame(const IkRig& rig, const Pose& pose, int e, Eigen::Vector3d* p, Eigen::Quaterniond* q) {
  std::vector<Affine3<double>> model(rig.skeleton().num_joints());
  LocalToModel<double>(rig.skeleton(), pose.local, model);
  const Effector& eff = rig.effector(e);
  *p = model[eff.joint] * eff.offset;
  *q = Eigen::Quaterniond(Eigen::Matrix3d(model[eff.joint].linear().colwise().normalized())).normalized();
}

// A branching rig with every joint model and a translating root, for the Jacobian and cost tests:
// root(ball, translates) -> spine(euler) -> shoulder(swing_twist) -> elbow(hinge) -> wrist(ball) -> hand
//                        -> hip(euler ZXZ) -> knee(hinge) -> foot
inline std::unique_ptr<IkChain> BranchRig(bool non_unit_scale = false) {
  std::mt19937 rng(21);
  std::normal_distribution<double> g(0, 1);
  auto rot = [&] { return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized(); };
  RawSkeleton raw;
  raw.joints = {Joint("root", kNoParent, Eigen::Vector3d(0.1, 1.0, -0.2), rot()),
                Joint("spine", 0, Eigen::Vector3d(0, 0.3, 0.02), rot()),
                Joint("shoulder", 1, Eigen::Vector3d(0.2, 0.25, 0), rot()),
                Joint("elbow", 2, Eigen::Vector3d(0.3, 0.01, 0.02), rot()),
                Joint("wrist", 3, Eigen::Vector3d(0.25, 0, -0.01), rot()),
                Joint("hand", 4, Eigen::Vector3d(0.08, 0.01, 0), rot()),
                Joint("hip", 0, Eigen::Vector3d(0.1, -0.1, 0), rot()),
                Joint("knee", 6, Eigen::Vector3d(0, -0.45, 0.03), rot()),
                Joint("foot", 7, Eigen::Vector3d(0, -0.42, -0.02), rot())};
  if (non_unit_scale) raw.joints[0].rest_local.scale = Eigen::Vector3d::Constant(0.01);  // uniform, like a cm armature
  std::vector<JointModel> m = {JointModel::Ball(),
                               JointModel::Euler("XYZ", Eigen::Vector3d(-40, -50, -30) * kDeg, Eigen::Vector3d(40, 50, 30) * kDeg),
                               JointModel::SwingTwist(Eigen::Vector3d(1, 0.2, 0), -80 * kDeg, 60 * kDeg, 70 * kDeg, 40 * kDeg),
                               JointModel::Hinge(Eigen::Vector3d(0, 0, 1), -10 * kDeg, 140 * kDeg),
                               JointModel::Ball(),
                               JointModel::Locked(),
                               JointModel::Euler("ZXZ", Eigen::Vector3d(-60, 10, -45) * kDeg, Eigen::Vector3d(60, 100, 45) * kDeg),
                               JointModel::Hinge(Eigen::Vector3d(1, 0, 0), 0, 150 * kDeg),
                               JointModel::Locked()};
  return MakeChain("branch", raw, m,
                   {{"hand", 5, Eigen::Vector3d(0.05, 0.02, -0.01)},
                    {"wrist", 4, Eigen::Vector3d::Zero()},
                    {"foot", 8, Eigen::Vector3d(0, 0, 0.1)}},
                   true, 0);
}

// Targets of every type on the branch rig, with values from `goal` perturbed so residuals are non-zero.
inline std::vector<IkTarget> EveryTarget(const IkRig& rig, const Pose& goal, std::mt19937& rng) {
  const int hand = rig.FindEffector("hand"), wrist = rig.FindEffector("wrist"), foot = rig.FindEffector("foot");
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  EffectorFrame(rig, goal, hand, &p, &q);
  std::normal_distribution<double> g(0, 0.1);
  auto jitter = [&](const Eigen::Vector3d& v) { return Eigen::Vector3d(v + Eigen::Vector3d(g(rng), g(rng), g(rng))); };
  const Eigen::Quaterniond dq(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  std::vector<IkTarget> t = {IkTarget::Position(hand, jitter(p), 0.7), IkTarget::Orientation(wrist, dq * q, 2.0),
                             IkTarget::Pose(foot, jitter(p), q * dq, 1.5), IkTarget::Aim(wrist, Eigen::Vector3d(0, 1, 0), jitter(p + Eigen::Vector3d(1, 0, 0))),
                             IkTarget::Aim(hand, Eigen::Vector3d(1, 0, 1).normalized(), jitter(p + Eigen::Vector3d(0, 0, 1)), 0.5),
                             IkTarget::Pole(foot, jitter(Eigen::Vector3d(0.3, 0.5, 1.0)))};
  t[4].up = Eigen::Vector3d(0, 1, 0);
  t[4].pole = jitter(Eigen::Vector3d(0, 3, 0));
  return t;
}

// Target kinds the convergence protocol uses.
enum class ProtocolTargets { kPose, kPosition };

// Targets for the chain's tip reached by `goal`.
inline std::vector<IkTarget> TipTargets(const IkChain& c, const Pose& goal, ProtocolTargets kind) {
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  EffectorFrame(*c.rig, goal, c.tip, &p, &q);
  if (kind == ProtocolTargets::kPose) return {IkTarget::Pose(c.tip, p, q)};
  return {IkTarget::Position(c.tip, p)};
}

struct ProtocolResult {
  int problems = 0, successes = 0, within_limits = 0;
  std::vector<double> time_us;     // per problem
  std::vector<int> iterations;     // per problem
  double worst_position = 0, worst_orientation = 0;
  int restarts = 0;

  double SuccessRate() const { return problems ? static_cast<double>(successes) / problems : 0; }
  double Percentile(double p) const {
    if (time_us.empty()) return 0;
    std::vector<double> t = time_us;
    std::sort(t.begin(), t.end());
    return t[std::min(t.size() - 1, static_cast<size_t>(p * (t.size() - 1) + 0.5))];
  }
  double MeanIterations() const {
    double s = 0;
    for (int i : iterations) s += i;
    return iterations.empty() ? 0 : s / iterations.size();
  }
};

// Success by the protocol from a solver's report (its errors are EvaluateTargets' measure).
inline bool ProtocolSuccess(const IkRig& rig, const Pose& pose, const IkReport& report) {
  return report.status != IkStatus::kInvalidInput && report.max_position_error < 1e-5 && report.max_orientation_error < 1e-4 &&
         PoseWithinLimits(rig, pose);
}

// Success by the protocol, measured here (EvaluateTargets on the returned pose), not taken from the
// solver's report: every weighted target within 1e-5 m and 1e-4 rad, and every joint within limits.
inline bool ProtocolSuccess(const IkRig& rig, const Pose& pose, std::span<const IkTarget> targets) {
  IkReport measured;
  EvaluateTargets(rig, pose, targets, &measured);
  return measured.max_position_error < 1e-5 && measured.max_orientation_error < 1e-4 && PoseWithinLimits(rig, pose);
}

// Runs `problems` random problems: make_targets(goal pose) gives the targets, solved from mid-range
// (options.start is forced to kMidRange) with one solver reused throughout.
template <typename MakeTargets>
ProtocolResult RunProtocol(const IkRig& rig, MakeTargets make_targets, IkSolverOptions options, int problems, uint32_t seed,
                           double translation_range = 0.2) {
  ProtocolResult result;
  std::mt19937 rng(seed);
  options.start = IkStart::kMidRange;
  const Pose first_goal = PoseOf(rig, RandomParamsWithinLimits(rig, rng, translation_range));
  std::vector<IkTarget> targets = make_targets(first_goal);
  Result<IkSolver> solver = IkSolver::Create(rig, targets, options);
  if (!solver.ok()) return result;
  IkReport report;
  Pose pose = RestPose(rig.skeleton());
  for (int i = 0; i < problems; ++i) {
    const Pose goal = i == 0 ? first_goal : PoseOf(rig, RandomParamsWithinLimits(rig, rng, translation_range));
    targets = make_targets(goal);
    pose = RestPose(rig.skeleton());
    solver->Solve(targets, &pose, &report);
    ++result.problems;
    const bool within = PoseWithinLimits(rig, pose);
    result.within_limits += within;
    result.successes += ProtocolSuccess(rig, pose, targets);
    result.time_us.push_back(report.time_us);
    result.iterations.push_back(report.iterations);
    result.restarts += report.restarts;
    result.worst_position = std::max(result.worst_position, report.max_position_error);
    result.worst_orientation = std::max(result.worst_orientation, report.max_orientation_error);
  }
  return result;
}

// The humanoid: CesiumMan (glTF sample) with tests/ik/data/cesium_man_rig.json; hands and feet as pose
// targets plus a head aim (the face's axis at a point 1 m in front of it).
struct Humanoid {
  std::unique_ptr<GltfDocument> doc;  // owns the skeleton the rig points at
  std::unique_ptr<IkRig> rig;
  Eigen::Vector3d face;  // the head's forward axis, in its frame
};

// Null (with *why) when the sample or the rig file is missing or fails to load.
inline std::unique_ptr<Humanoid> LoadHumanoid(const std::string& samples_dir, const std::string& data_dir, std::string* why) {
  const std::string glb = samples_dir + "/CesiumMan/glTF-Binary/CesiumMan.glb";
  if (!std::ifstream(glb)) {
    *why = "CesiumMan sample not found at " + glb;
    return nullptr;
  }
  auto h = std::make_unique<Humanoid>();
  Result<GltfDocument> doc = ReadGltf(glb);
  if (!doc.ok()) {
    *why = doc.status().message();
    return nullptr;
  }
  h->doc = std::make_unique<GltfDocument>(std::move(doc).value());
  Result<IkRig> rig = ReadIkRig(h->doc->skins[0].skeleton, data_dir + "/cesium_man_rig.json");
  if (!rig.ok()) {
    *why = rig.status().message();
    return nullptr;
  }
  h->rig = std::make_unique<IkRig>(std::move(rig).value());
  h->face = Eigen::Vector3d(-0.0113, 0, -0.9999).normalized();
  return h;
}

// position_only: the hands and feet as position targets (the head aim stays).
inline std::vector<IkTarget> HumanoidTargets(const Humanoid& h, const Pose& goal, bool position_only = false) {
  const IkRig& rig = *h.rig;
  std::vector<IkTarget> t;
  for (const char* name : {"hand_r", "hand_l", "foot_r", "foot_l"}) {
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
    EffectorFrame(rig, goal, rig.FindEffector(name), &p, &q);
    t.push_back(position_only ? IkTarget::Position(rig.FindEffector(name), p) : IkTarget::Pose(rig.FindEffector(name), p, q));
  }
  Eigen::Vector3d p;
  Eigen::Quaterniond q;
  const int head = rig.FindEffector("head");
  EffectorFrame(rig, goal, head, &p, &q);
  t.push_back(IkTarget::Aim(head, h.face, p + q * h.face));
  return t;
}

}  // namespace rigsolve::testing
