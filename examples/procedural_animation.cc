// Procedural animation with rigsolve's IK: a creature walks over uneven ground. Its leg plants the foot
// on a height field with the analytic two-bone IK (pole vector: the knee points forward; softened near
// full extension), and its 12-joint tail follows a moving target with IkSolver, warm-started from the
// previous frame and allocating nothing per frame. The result is written as an animated .glb (skeleton,
// skinned mesh, ground mesh, one animation) that Blender and three.js open.
//
//   procedural_animation [OUT.glb]          # default: procedural_animation.glb
//
// Prints per-frame stats (foot height error, tail target error, solve times) and exits non-zero when
// a check fails: the planted foot more than 1 mm off the ground (measured at the foot's actual position,
// not at its target), the swinging foot below the ground, the tail more than 1 mm from its target,
// a tail solve that allocates, a joint that leaves its limits, or the .glb write failing.
//
// Spaces: everything is in model space (metres, +Y up, the creature walks along +X).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <new>
#include <string>
#include <vector>

#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_solver.h"
#include "rigsolve/ik/two_bone.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/animation.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/weight_init.h"

// Allocation counting for the zero-allocation check: every global operator new while g_counting is on.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"  // malloc / free behind the replaced operators
namespace {
bool g_counting = false;
long g_allocations = 0;
}  // namespace
void* operator new(std::size_t size) {
  if (g_counting) ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace {

using Eigen::Vector3d;
using rigsolve::Affine3;
using rigsolve::IkReport;
using rigsolve::IkTarget;
using rigsolve::Pose;
using rigsolve::Skeleton;

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 30, kSeconds = 4;
constexpr double kSpeed = 0.4;                  // hips, m/s along +X
constexpr double kStep = 1.0, kStance = 0.6;    // gait period and stance fraction, seconds / fraction
constexpr double kAnkle = 0.05, kLift = 0.08;   // ankle height above the ground; swing lift
constexpr double kFootZ = 0.12;
constexpr double kFootTolerance = 1e-3, kTailTolerance = 1e-3;  // metres
constexpr int kTailJoints = 12;
constexpr double kTailLink = 0.07;

// The ground: a height field y = Ground(x, z).
double Ground(double x, double z) { return 0.06 * std::sin(2.1 * x) + 0.03 * std::sin(3.7 * x + 1.3 * z); }

struct Creature {
  Skeleton skeleton;
  int hips = 0, thigh = 1, shin = 2, foot = 3, toe = 4, tail0 = 5;
};

Creature MakeCreature() {
  rigsolve::RawSkeleton raw;
  auto add = [&](const std::string& name, int parent, const Vector3d& t) {
    rigsolve::RawJoint j;
    j.name = name;
    j.parent = parent;
    j.rest_local.translation = t;
    raw.joints.push_back(j);
    return static_cast<int>(raw.joints.size()) - 1;
  };
  add("hips", rigsolve::kNoParent, Vector3d(0, 0.75, 0));
  add("thigh", 0, Vector3d(0, -0.05, kFootZ));
  add("shin", 1, Vector3d(0, -0.42, 0));
  add("foot", 2, Vector3d(0, -0.42, 0));
  add("toe", 3, Vector3d(0.12, -0.04, 0));
  int parent = add("tail0", 0, Vector3d(-0.15, 0.05, 0));
  for (int i = 1; i < kTailJoints; ++i) parent = add("tail" + std::to_string(i), parent, Vector3d(-kTailLink, 0, 0));
  // Inverse bind matrices from the rest pose (the mesh is built in it).
  rigsolve::Result<Skeleton> rest = Skeleton::Build(raw);
  std::vector<Affine3<double>> model(rest->num_joints());
  rigsolve::LocalToModel<double>(*rest, rigsolve::RestPose(*rest).local, model);
  for (size_t j = 0; j < raw.joints.size(); ++j) raw.joints[j].inverse_bind = model[rest->FindJoint(raw.joints[j].name)].inverse();
  Creature c;
  c.skeleton = *Skeleton::Build(raw);
  return c;
}

// A closed tube along a polyline (radius per point, `segments` around), appended to positions/indices.
void AddTube(const std::vector<Vector3d>& points, const std::vector<double>& radii, int segments, std::vector<Vector3d>* positions,
             std::vector<uint32_t>* indices) {
  const uint32_t base = static_cast<uint32_t>(positions->size());
  const int n = static_cast<int>(points.size());
  for (int i = 0; i < n; ++i) {
    const Vector3d tangent = (points[std::min(i + 1, n - 1)] - points[std::max(i - 1, 0)]).normalized();
    const Vector3d helper = std::abs(tangent.y()) < 0.9 ? Vector3d::UnitY() : Vector3d::UnitX();
    const Vector3d u = tangent.cross(helper).normalized(), v = tangent.cross(u);
    for (int s = 0; s < segments; ++s) {
      const double a = 2 * kPi * s / segments;
      positions->push_back(points[i] + radii[i] * (std::cos(a) * u + std::sin(a) * v));
    }
  }
  for (int i = 0; i + 1 < n; ++i) {
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = base + i * segments + s, b = base + i * segments + (s + 1) % segments;
      const uint32_t c = a + segments, d = b + segments;
      for (uint32_t k : {a, c, b, b, c, d}) indices->push_back(k);
    }
  }
  for (int end = 0; end < 2; ++end) {  // caps: a centre vertex and a fan
    const int ring = end == 0 ? 0 : n - 1;
    const uint32_t centre = static_cast<uint32_t>(positions->size());
    positions->push_back(points[ring]);
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = base + ring * segments + s, b = base + ring * segments + (s + 1) % segments;
      if (end == 0) {
        for (uint32_t k : {centre, b, a}) indices->push_back(k);
      } else {
        for (uint32_t k : {centre, a, b}) indices->push_back(k);
      }
    }
  }
}

rigsolve::Points3d ToPoints(const std::vector<Vector3d>& v) {
  rigsolve::Points3d p(v.size(), 3);
  for (size_t i = 0; i < v.size(); ++i) p.row(i) = v[i].transpose();
  return p;
}

// The creature's skinned body (leg, torso and tail tubes in the rest pose) and the ground.
rigsolve::Status BuildMeshes(const Creature& c, rigsolve::GltfDocument* doc) {
  std::vector<Affine3<double>> model(c.skeleton.num_joints());
  rigsolve::LocalToModel<double>(c.skeleton, rigsolve::RestPose(c.skeleton).local, model);
  auto at = [&](int j) { return Vector3d(model[j].translation()); };
  std::vector<Vector3d> positions;
  std::vector<uint32_t> indices;
  AddTube({at(c.thigh), at(c.shin), at(c.foot), at(c.toe)}, {0.06, 0.045, 0.035, 0.025}, 12, &positions, &indices);
  AddTube({at(c.hips) + Vector3d(0.3, 0.02, 0), at(c.hips), at(c.tail0)}, {0.10, 0.14, 0.09}, 16, &positions, &indices);
  std::vector<Vector3d> tail;
  std::vector<double> radii;
  for (int i = 0; i < kTailJoints; ++i) {
    tail.push_back(at(c.tail0 + i));
    radii.push_back(0.07 * (1 - 0.8 * i / kTailJoints));
  }
  tail.push_back(at(c.tail0 + kTailJoints - 1) + Vector3d(-kTailLink, 0, 0));
  radii.push_back(0.01);
  AddTube(tail, radii, 10, &positions, &indices);

  rigsolve::MeshPrimitive body;
  body.positions = ToPoints(positions);
  body.indices = indices;
  rigsolve::WeightInitOptions w;
  w.method = rigsolve::WeightInitMethod::kBlend;
  rigsolve::Result<rigsolve::SkinWeights> weights = rigsolve::InitializeSkinWeights(c.skeleton, {}, body.positions, body.indices, w);
  if (!weights.ok()) return weights.status();
  body.weights = std::move(weights).value();
  body.influence_sets = 1;
  doc->meshes.push_back({"creature", 0, {std::move(body)}});

  // Ground: a static height-field grid under the walk.
  const int nx = 60, nz = 16;
  const double x0 = -0.6, x1 = kSpeed * kSeconds + 0.6, z0 = -0.5, z1 = 0.6;
  std::vector<Vector3d> g;
  std::vector<uint32_t> gi;
  for (int i = 0; i <= nx; ++i) {
    for (int k = 0; k <= nz; ++k) {
      const double x = x0 + (x1 - x0) * i / nx, z = z0 + (z1 - z0) * k / nz;
      g.emplace_back(x, Ground(x, z), z);
    }
  }
  for (int i = 0; i < nx; ++i) {
    for (int k = 0; k < nz; ++k) {
      const uint32_t a = i * (nz + 1) + k, b = a + 1, c2 = a + nz + 1, d = c2 + 1;
      for (uint32_t v : {a, b, c2, c2, b, d}) gi.push_back(v);  // counter-clockwise seen from above
    }
  }
  rigsolve::MeshPrimitive ground;
  ground.positions = ToPoints(g);
  ground.indices = gi;
  doc->meshes.push_back({"ground", -1, {std::move(ground)}});
  return rigsolve::Status::Ok();
}

// Gait: where the ankle should be at time t (model space), and whether the foot is planted.
Vector3d FootTarget(double t, bool* planted) {
  const int k = static_cast<int>(std::floor(t / kStep));
  const double phase = t / kStep - k;
  auto plant = [](int cycle) { return kSpeed * (cycle * kStep + 0.5 * kStance * kStep); };  // under the hips mid-stance
  *planted = phase < kStance;
  double x, lift = 0;
  if (*planted) {
    x = plant(k);
  } else {
    const double s = (phase - kStance) / (1 - kStance);
    const double e = s * s * (3 - 2 * s);
    x = plant(k) + e * (plant(k + 1) - plant(k));
    lift = kLift * std::sin(kPi * s);
  }
  return Vector3d(x, Ground(x, kFootZ) + kAnkle + lift, kFootZ);
}

// The tail target: a point circling behind and above the tail's base (model space).
Vector3d TailTarget(double t, const Vector3d& base) {
  return base + Vector3d(-0.55 + 0.05 * std::sin(2 * kPi * 0.3 * t), 0.15 + 0.15 * std::sin(2 * kPi * 0.5 * t), 0.25 * std::sin(2 * kPi * 0.35 * t));
}

}  // namespace

int main(int argc, char** argv) {
  const std::string out = argc > 1 ? argv[1] : "procedural_animation.glb";
  const Creature c = MakeCreature();
  const Skeleton& sk = c.skeleton;

  // The tail's IK rig: alternating yaw / pitch hinges of +-35 degrees; the effector at the tip.
  rigsolve::IkRigDesc desc = rigsolve::IkRigDesc::AllLocked(sk);
  for (int i = 0; i < kTailJoints; ++i) {
    desc.joints[c.tail0 + i] = rigsolve::JointModel::Hinge(i % 2 == 0 ? Vector3d::UnitY() : Vector3d::UnitZ(), -35 * kPi / 180, 35 * kPi / 180);
  }
  desc.effectors.push_back({"tail_tip", c.tail0 + kTailJoints - 1, Vector3d(-kTailLink, 0, 0)});
  rigsolve::Result<rigsolve::IkRig> rig = rigsolve::IkRig::Build(sk, desc);
  if (!rig.ok()) {
    std::fprintf(stderr, "ik rig: %s\n", rig.status().message().c_str());
    return 1;
  }
  std::vector<IkTarget> tail_targets = {IkTarget::Position(rig->FindEffector("tail_tip"), Vector3d::Zero())};
  rigsolve::IkSolverOptions options;  // warm start (IkStart::kPose): the previous frame's tail
  options.previous_weight = 1e-4;     // temporal coherence: stay near the last frame in the null space
  options.max_iterations = 50;       // a game would add max_time_us; here the checks must not depend on
                                      // the machine's load (a descheduled frame would miss its target)
  rigsolve::Result<rigsolve::IkSolver> solver = rigsolve::IkSolver::Create(*rig, tail_targets, options);  // allocates, once
  if (!solver.ok()) {
    std::fprintf(stderr, "ik solver: %s\n", solver.status().message().c_str());
    return 1;
  }

  rigsolve::GltfDocument doc;
  doc.skins.push_back({"creature", sk, {}});
  if (rigsolve::Status st = BuildMeshes(c, &doc); !st.ok()) {
    std::fprintf(stderr, "mesh: %s\n", st.message().c_str());
    return 1;
  }

  const int frames = static_cast<int>(kSeconds * kFps) + 1;
  std::vector<double> times;
  std::vector<Pose> poses;
  Pose pose = rigsolve::RestPose(sk);
  std::vector<Affine3<double>> model(sk.num_joints());
  IkReport report;
  report.position_errors.reserve(1);
  report.orientation_errors.reserve(1);
  report.message.reserve(256);
  double worst_foot = 0, worst_tail = 0, worst_swing_clearance = 1e9, two_bone_us = 0, tail_us = 0, worst_tail_us = 0;
  int failures = 0, tail_iterations = 0, not_converged = 0;
  long allocations = 0;
  std::printf("frame  time  planted  foot height err (m)  tail err (m)  two-bone us  tail us  tail iters\n");
  for (int f = 0; f < frames; ++f) {
    const double t = f / kFps;
    // The body: hips move along +X and follow the ground's height with a small bob.
    const double hx = kSpeed * t;
    pose.local[c.hips].translation = Vector3d(hx, 0.75 + Ground(hx, kFootZ) + 0.015 * std::cos(4 * kPi * t / kStep), 0);
    // Leg: two-bone IK from the rest rotations every frame, knee towards +X.
    pose.local[c.thigh].rotation = sk.rest_local(c.thigh).rotation;
    pose.local[c.shin].rotation = sk.rest_local(c.shin).rotation;
    bool planted = false;
    rigsolve::TwoBoneIkJob job;
    job.target = FootTarget(t, &planted);
    job.pole_vector = Vector3d::UnitX();
    job.mid_axis = Vector3d::UnitZ();  // the knee hinge, shin space: positive opens the leg
    job.soften = 0.05;
    rigsolve::TwoBoneIkResult leg;
    const auto t0 = std::chrono::steady_clock::now();
    g_counting = true;
    const rigsolve::Status leg_status = rigsolve::ApplyTwoBoneIk(sk, c.thigh, c.shin, c.foot, job, &pose, &leg);
    const auto t1 = std::chrono::steady_clock::now();
    // Tail: warm-started from last frame's tail (still in `pose`), no allocation.
    rigsolve::LocalToModel<double>(sk, pose.local, model);
    tail_targets[0].position = TailTarget(t, model[c.tail0].translation());
    if (f == 0) {
      // The first frame starts from the straight rest tail, far from the answer: a one-off larger budget
      // with seeded restarts (SetOptions reallocates nothing).
      rigsolve::IkSolverOptions first = options;
      first.max_iterations = 1000;
      first.max_restarts = 20;
      (void)solver->SetOptions(first);
    } else if (f == 1) {
      (void)solver->SetOptions(options);
    }
    const auto t2 = std::chrono::steady_clock::now();
    solver->Solve(tail_targets, &pose, &report);
    const auto t3 = std::chrono::steady_clock::now();
    g_counting = false;
    allocations += g_allocations;
    g_allocations = 0;
    if (!leg_status.ok()) {
      std::fprintf(stderr, "frame %d: two-bone IK failed: %s\n", f, leg_status.message().c_str());
      ++failures;
    }

    // Checks, measured on the posed skeleton: the ankle against the ground under it.
    rigsolve::LocalToModel<double>(sk, pose.local, model);
    const Vector3d ankle = model[c.foot].translation();
    const double clearance = ankle.y() - (Ground(ankle.x(), ankle.z()) + kAnkle);
    const double foot_error = planted ? std::abs(clearance) : 0.0;
    const double tail_error = (model[c.tail0 + kTailJoints - 1] * Vector3d(-kTailLink, 0, 0) - tail_targets[0].position).norm();
    if (!planted) worst_swing_clearance = std::min(worst_swing_clearance, clearance);
    worst_foot = std::max(worst_foot, foot_error);
    worst_tail = std::max(worst_tail, tail_error);
    not_converged += report.status != rigsolve::IkStatus::kConverged;
    const double leg_us = std::chrono::duration<double, std::micro>(t1 - t0).count();
    const double tail_solve_us = std::chrono::duration<double, std::micro>(t3 - t2).count();
    two_bone_us += leg_us;
    tail_us += tail_solve_us;
    worst_tail_us = std::max(worst_tail_us, tail_solve_us);
    tail_iterations += report.iterations;
    if (!rigsolve::PoseWithinLimits(*rig, pose)) {
      std::fprintf(stderr, "frame %d: the tail left its joint limits\n", f);
      ++failures;
    }
    if (f % 10 == 0 || foot_error > kFootTolerance || tail_error > kTailTolerance) {
      std::printf("%5d  %4.2f  %-7s  %19.2e  %12.2e  %11.2f  %7.1f  %10d\n", f, t, planted ? "yes" : "no", foot_error, tail_error, leg_us,
                  tail_solve_us, report.iterations);
    }
    times.push_back(t);
    poses.push_back(pose);
  }

  rigsolve::Result<rigsolve::Animation> animation = rigsolve::AnimationFromPoses(sk, times, poses, "walk");
  if (!animation.ok()) {
    std::fprintf(stderr, "animation: %s\n", animation.status().message().c_str());
    return 1;
  }
  doc.animations.push_back(std::move(animation).value());
  const std::filesystem::path parent = std::filesystem::path(out).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  if (rigsolve::Status st = rigsolve::WriteGlb(out, doc); !st.ok()) {
    std::fprintf(stderr, "write %s: %s\n", out.c_str(), st.message().c_str());
    return 1;
  }

  std::printf("\n%d frames at %.0f fps written to %s\n", frames, kFps, out.c_str());
  std::printf("foot (two-bone, planted frames): worst height error %.2e m (tolerance %.0e), mean %.2f us per solve\n", worst_foot,
              kFootTolerance, two_bone_us / frames);
  std::printf("foot (swing frames): lowest clearance above the ankle height %.4f m\n", worst_swing_clearance);
  std::printf("tail (IkSolver, 12 hinges, warm-started): worst target error %.2e m (tolerance %.0e), %d / %d frames converged, "
              "mean %.1f us, max %.1f us, mean %.1f iterations, %ld allocations in %d frames of IK\n",
              worst_tail, kTailTolerance, frames - not_converged, frames, tail_us / frames, worst_tail_us,
              static_cast<double>(tail_iterations) / frames, allocations, frames);
  bool ok = failures == 0;
  auto check = [&](bool pass, const char* what) {
    if (!pass) std::fprintf(stderr, "CHECK FAILED: %s\n", what);
    ok = ok && pass;
  };
  check(worst_foot <= kFootTolerance, "the planted foot is within 1 mm of the ground");
  check(worst_swing_clearance >= -kFootTolerance, "the swinging foot stays above the ground");
  check(worst_tail <= kTailTolerance, "the tail tip is within 1 mm of its target");
  check(allocations == 0, "the per-frame IK allocates nothing");
  return ok ? 0 : 1;
}
