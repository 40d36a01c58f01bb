// The bad-input corpus (issue 8): table-driven cases for the failures that the public headers list and
// that no module test already covers, each with its exact code and a message fragment naming the
// problem; solver and skinning edge cases with their documented outcome, finite outputs and untouched
// inputs; and resource limits (huge accessor counts, deep and cyclic node hierarchies). The cases that
// module tests already hold are listed in docs/reliability.md (tests/io/gltf_reader_test.cc's
// EveryListedFailure, tests/rig/skeleton_test.cc, tests/skin/*_test.cc Validity suites,
// tests/ik/ik_solver_test.cc InvalidInputLeavesPoseUntouched and BudgetsAreHard).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <functional>
#include <iostream>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include "../fuzz/fuzz_body.h"
#include "common/test_rigs.h"
#include "ik/ik_chains.h"
#include "io/gltf_builder.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skinning_job.h"
#include "rigsolve/skin/weight_init.h"

// The largest single allocation since the last reset: resource-limit cases check that a reader rejects
// a file before allocating for what it declares. (Replaces the global operator new for this executable
// only; nothing else here replaces it.)
namespace {
std::atomic<size_t> g_largest_allocation{0};
}  // namespace
// g++ sees new and delete inlined into malloc and free here and warns at every use; they do match.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(size_t size) {
  size_t seen = g_largest_allocation.load(std::memory_order_relaxed);
  while (size > seen && !g_largest_allocation.compare_exchange_weak(seen, size, std::memory_order_relaxed)) {}
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t size) { return operator new(size); }
// The nothrow forms too (std::stable_sort's temporary buffer uses them): every new here pairs with the
// free below, which ASan's alloc-dealloc-mismatch check requires.
void* operator new(size_t size, const std::nothrow_t&) noexcept {
  try {
    return operator new(size);
  } catch (const std::bad_alloc&) {
    return nullptr;
  }
}
void* operator new[](size_t size, const std::nothrow_t&) noexcept { return operator new(size, std::nothrow); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

struct Case {
  std::string name;
  std::function<Status()> run;
  StatusCode code;
  std::string fragment;  // must appear in the message
};

void ExpectCases(const std::vector<Case>& cases) {
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const Status s = c.run();
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), c.code) << s.ToString();
    EXPECT_NE(s.message().find(c.fragment), std::string::npos) << s.message();
    if (std::getenv("RIGSOLVE_PRINT_MESSAGES")) std::cerr << c.name << ": " << s.ToString() << "\n";
  }
}

template <typename T>
Status StatusOf(const Result<T>& r) {
  return r.ok() ? Status::Ok() : r.status();
}

// ---- IkRig::Build ---------------------------------------------------------------------------------

TEST(BadInputValidity, IkRigBuildEveryListedFailure) {
  const Skeleton body = fuzz::MakeFuzzBody();
  const int elbow = body.FindJoint("elbow_l"), wrist = body.FindJoint("wrist_l");
  auto build = [&body, elbow, wrist](const std::function<void(IkRigDesc&)>& edit) {
    return [&body, elbow, wrist, edit] {
      IkRigDesc d = IkRigDesc::AllLocked(body);
      d.joints[elbow] = JointModel::Hinge(Vector3d::UnitZ(), 0, 2);
      d.effectors.push_back({"hand", wrist, Vector3d(0.1, 0, 0)});
      edit(d);
      return StatusOf(IkRig::Build(body, d));
    };
  };
  const StatusCode kIa = StatusCode::kInvalidArgument;
  ExpectCases({
      {"joint_count", build([](IkRigDesc& d) { d.joints.pop_back(); }), kIa, "8 joint models for a 9"},
      {"zero_axis", build([&](IkRigDesc& d) { d.joints[elbow].axis.setZero(); }), kIa, "axis is zero or not finite"},
      {"nan_axis", build([&](IkRigDesc& d) { d.joints[elbow].axis.x() = kNaN; }), kIa, "axis is zero or not finite"},
      {"hinge_min_above_max", build([&](IkRigDesc& d) { d.joints[elbow].min_angle = 1; d.joints[elbow].max_angle = 0.5; }), kIa, "angle range"},
      {"twist_min_above_max", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::SwingTwist(Vector3d::UnitX(), 1, -1, 0.5, 0.5); }), kIa, "angle range"},
      {"swing_zero", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::SwingTwist(Vector3d::UnitX(), -1, 1, 0, 0.5); }), kIa, "swing half-angles must be in (0, pi)"},
      {"swing_pi", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::SwingTwist(Vector3d::UnitX(), -1, 1, 0.5, 3.2); }), kIa, "swing half-angles"},
      {"euler_order_repeats", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::Euler("XXY", -Vector3d::Ones(), Vector3d::Ones()); }), kIa, "euler order 'XXY'"},
      {"euler_order_letters", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::Euler("XYW", -Vector3d::Ones(), Vector3d::Ones()); }), kIa, "euler order"},
      {"euler_range_empty", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::Euler("XYZ", Vector3d(0, 1, 0), Vector3d(0, 0, 0)); }), kIa, "euler range 1"},
      {"euler_range_nan", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::Euler("XYZ", Vector3d(0, 0, kNaN), Vector3d::Ones()); }), kIa, "euler range 2"},
      {"translation_joint_out_of_range", build([](IkRigDesc& d) { d.root_translates = true; d.translation_joint = 99; }), kIa, "translation joint 99 is out of range"},
      {"stiffness_negative", build([&](IkRigDesc& d) { d.joints[elbow].stiffness = -1; }), kIa, "stiffness must be finite and >= 0"},
      {"stiffness_inf", build([&](IkRigDesc& d) { d.joints[elbow].stiffness = kInf; }), kIa, "stiffness"},
      {"nothing_free", build([&](IkRigDesc& d) { d.joints[elbow] = JointModel::Locked(); }), kIa, "nothing to solve"},
      {"effector_empty_name", build([](IkRigDesc& d) { d.effectors[0].name.clear(); }), kIa, "empty name"},
      {"effector_repeated", build([](IkRigDesc& d) { d.effectors.push_back(d.effectors[0]); }), kIa, "effector 'hand' is defined twice"},
      {"effector_joint_out_of_range", build([](IkRigDesc& d) { d.effectors[0].joint = 9; }), kIa, "names joint 9, out of range"},
      {"effector_joint_negative", build([](IkRigDesc& d) { d.effectors[0].joint = -1; }), kIa, "out of range"},
      {"effector_offset_inf", build([](IkRigDesc& d) { d.effectors[0].offset.y() = kInf; }), kIa, "offset is not finite"},
  });
}

// ---- IkRigFromJson --------------------------------------------------------------------------------

TEST(BadInputValidity, IkRigFromJsonEveryListedFailure) {
  const Skeleton body = fuzz::MakeFuzzBody();
  auto json = [&body](std::string text) { return [&body, text] { return StatusOf(IkRigFromJson(body, text)); }; };
  const std::string arm = R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 150})";
  const std::string hand = R"("effectors": [{"name": "hand", "joint": "wrist_l"}])";
  auto with_joint = [&](const std::string& joint) { return "{\"joints\": {" + joint + "}, " + hand + "}"; };
  const StatusCode kIa = StatusCode::kInvalidArgument;
  ExpectCases({
      {"not_json", json("{\"joints\": "), kIa, "not valid JSON"},
      {"not_json_garbage", json("\x01\xff"), kIa, "not valid JSON"},
      {"duplicate_key", json("{\"joints\": {}, \"joints\": {}}"), kIa, "key 'joints' appears twice"},
      {"top_level_array", json("[]"), kIa, "(top level): expected an object, got an array"},
      {"unknown_top_key", json("{\"joint\": {}}"), kIa, "joint: unknown key"},
      {"unknown_joint_key", json(with_joint(R"("elbow_l": {"model": "ball", "colour": 1})")), kIa, "joints.elbow_l.colour: unknown key"},
      {"unknown_effector_key", json(R"({"joints": {)" + arm + R"(}, "effectors": [{"name": "h", "joint": "wrist_l", "size": 1}]})"), kIa, "effectors[0].size: unknown key"},
      {"joints_not_object", json("{\"joints\": []}"), kIa, "joints: expected an object"},
      {"joint_not_object", json(with_joint(R"("elbow_l": 3)")), kIa, "joints.elbow_l: expected an object, got a number"},
      {"effectors_not_array", json(R"({"joints": {)" + arm + R"(}, "effectors": {}})"), kIa, "effectors: expected an array"},
      {"effector_not_object", json(R"({"joints": {)" + arm + R"(}, "effectors": [1]})"), kIa, "effectors[0]: expected an object"},
      {"number_is_string", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": "0", "max": 150})")), kIa,
       "joints.elbow_l.min: expected a number, got a string"},
      {"number_overflows", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 1e999})")), kIa, "number overflow parsing '1e999'"},
      {"axis_short", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 1], "min": 0, "max": 150})")), kIa,
       "joints.elbow_l.axis: expected an array of 3 numbers, got 2 elements"},
      {"axis_not_array", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": 1, "min": 0, "max": 150})")), kIa, "expected an array of 3 numbers, got a number"},
      {"axis_element_type", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, null, 1], "min": 0, "max": 150})")), kIa, "axis[1]: expected a number, got a null"},
      {"model_not_string", json(with_joint(R"("elbow_l": {"model": 1})")), kIa, "joints.elbow_l.model: expected a string"},
      {"model_missing", json(with_joint(R"("elbow_l": {"axis": [0, 0, 1]})")), kIa, "joints.elbow_l: missing required key 'model'"},
      {"unknown_joint", json(with_joint(R"("elbow_r": {"model": "ball"})")), kIa, "joints.elbow_r: no joint named 'elbow_r'"},
      {"effector_unknown_joint", json(R"({"joints": {)" + arm + R"(}, "effectors": [{"name": "h", "joint": "hand_r"}]})"), kIa,
       "effectors[0].joint: no joint named 'hand_r'"},
      {"effector_missing_name", json(R"({"joints": {)" + arm + R"(}, "effectors": [{"joint": "wrist_l"}]})"), kIa, "effectors[0]: missing required key 'name'"},
      {"effector_name_type", json(R"({"joints": {)" + arm + R"(}, "effectors": [{"name": 1, "joint": "wrist_l"}]})"), kIa, "effectors[0].name: expected a string"},
      {"unknown_model", json(with_joint(R"("elbow_l": {"model": "spring"})")), kIa, "unknown model 'spring'"},
      {"key_of_another_model", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 150, "swing_y": 30})")), kIa,
       "joints.elbow_l.swing_y: unknown key for model 'hinge'"},
      {"locked_with_keys", json(with_joint(R"("elbow_l": {"model": "locked", "stiffness": 1})")), kIa, "unknown key for model 'locked'"},
      {"hinge_missing_axis", json(with_joint(R"("elbow_l": {"model": "hinge", "min": 0, "max": 150})")), kIa, "joints.elbow_l: missing required key 'axis'"},
      {"hinge_missing_max", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 0})")), kIa, "missing required key 'max'"},
      {"swing_twist_missing_swing_z", json(with_joint(R"("elbow_l": {"model": "swing_twist", "axis": [1, 0, 0], "twist_min": 0, "twist_max": 1, "swing_y": 30})")), kIa,
       "missing required key 'swing_z'"},
      {"euler_missing_min", json(with_joint(R"("elbow_l": {"model": "euler", "max": [1, 1, 1]})")), kIa, "missing required key 'min'"},
      {"euler_order_type", json(with_joint(R"("elbow_l": {"model": "euler", "order": 3, "min": [0, 0, 0], "max": [1, 1, 1]})")), kIa, "joints.elbow_l.order: expected a string"},
      {"hinge_min_above_max", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 1], "min": 10, "max": 5})")), kIa, "joints.elbow_l: min (10) > max (5)"},
      {"swing_out_of_range", json(with_joint(R"("elbow_l": {"model": "swing_twist", "axis": [1, 0, 0], "twist_min": 0, "twist_max": 1, "swing_y": 180, "swing_z": 30})")), kIa,
       "joints.elbow_l.swing_y: a swing half-angle must be in (0, 180) degrees"},
      {"axis_zero", json(with_joint(R"("elbow_l": {"model": "hinge", "axis": [0, 0, 0], "min": 0, "max": 150})")), kIa, "joints.elbow_l.axis: the axis is zero"},
      {"root_translates_type", json(R"({"root_translates": 1})"), kIa, "root_translates: expected a boolean"},
      {"translation_joint_type", json(R"({"translation_joint": 0})"), kIa, "translation_joint: expected a string"},
      {"translation_joint_unknown", json(R"({"translation_joint": "pelvis"})"), kIa, "translation_joint: no joint named 'pelvis'"},
      // IkRig::Build's rejections come through unchanged.
      {"build_nothing_to_solve", json("{}"), kIa, "nothing to solve"},
      {"build_euler_order", json(with_joint(R"("elbow_l": {"model": "euler", "order": "XXZ", "min": [0, 0, 0], "max": [1, 1, 1]})")), kIa, "euler order 'XXZ'"},
      {"build_negative_stiffness", json(with_joint(R"("elbow_l": {"model": "ball", "stiffness": -1})")), kIa, "stiffness"},
      {"build_effector_twice", json(R"({"joints": {)" + arm + R"(}, "effectors": [{"name": "h", "joint": "wrist_l"}, {"name": "h", "joint": "elbow_l"}]})"), kIa,
       "effector 'h' is defined twice"},
  });
  // ReadIkRig: a missing file (kNotFound, naming the path); its other failures are IkRigFromJson's,
  // prefixed with the path (tests/ik/ik_rig_test.cc, ReadIkRigNamesThePath).
  const Status missing = StatusOf(ReadIkRig(body, "/nonexistent/rig.json"));
  EXPECT_EQ(missing.code(), StatusCode::kNotFound);
  EXPECT_NE(missing.message().find("/nonexistent/rig.json"), std::string::npos);
}

// ---- Skinning: SkinMesh and the palette --------------------------------------------------------------

TEST(BadInputValidity, SkinMeshAndPaletteListedFailures) {
  const Skeleton chain = testing::Chain(2, 1.0);
  const testing::Tube tube = testing::MakeTube(2.0, 0.2, 4, 6, false);
  const SkinWeights weights = SkinWeights::Zeros(static_cast<int>(tube.positions.rows()), 1);
  std::vector<Affine3<double>> skinning(chain.num_joints(), Affine3<double>::Identity());
  auto skin = [&](const std::function<void(SkinMeshInput&, SkinWeights&, Points3d&, std::vector<float>&)>& edit) {
    return [&, edit] {
      SkinWeights w = weights;
      for (int v = 0; v < w.num_vertices(); ++v) w.weight(v, 0) = 1;
      Points3d normals = tube.normals, out, out_normals;
      std::vector<float> blend;
      SkinMeshInput in;
      in.skinning = skinning;
      in.rest = &tube.positions;
      in.rest_normals = &normals;
      in.weights = &w;
      edit(in, w, normals, blend);
      in.blend = blend;
      return SkinMesh(in, &out, &out_normals);
    };
  };
  const StatusCode kIa = StatusCode::kInvalidArgument;
  ExpectCases({
      {"no_rest", skin([](SkinMeshInput& in, SkinWeights&, Points3d&, std::vector<float>&) { in.rest = nullptr; }), kIa, "rest positions and weights are required"},
      {"no_weights", skin([](SkinMeshInput& in, SkinWeights&, Points3d&, std::vector<float>&) { in.weights = nullptr; }), kIa, "required"},
      {"weight_rows", skin([](SkinMeshInput&, SkinWeights& w, Points3d&, std::vector<float>&) { w = SkinWeights::Zeros(3, 1); }), kIa, "3 weight rows for 24 vertices"},
      {"normal_rows", skin([](SkinMeshInput&, SkinWeights&, Points3d& n, std::vector<float>&) { n.conservativeResize(5, 3); }), kIa, "normal count differs"},
      {"cor_without_centres", skin([](SkinMeshInput& in, SkinWeights&, Points3d&, std::vector<float>&) { in.method = SkinningMethod::kCor; }), kIa, "centres of rotation"},
      {"blend_count", skin([](SkinMeshInput& in, SkinWeights&, Points3d&, std::vector<float>& b) { in.method = SkinningMethod::kBlend; b.assign(3, 0.5f); }), kIa,
       "blend factors need one per vertex"},
      {"blend_outside", skin([](SkinMeshInput& in, SkinWeights&, Points3d&, std::vector<float>& b) { in.method = SkinningMethod::kBlend; b.assign(24, 0.5f); b[3] = 1.5f; }), kIa,
       "outside [0, 1]"},
      {"weights_joint_past_skeleton", skin([](SkinMeshInput&, SkinWeights& w, Points3d&, std::vector<float>&) { w.joint(2, 0) = 7; }), StatusCode::kOutOfRange, "vertex 2"},
      {"weights_nan", skin([](SkinMeshInput&, SkinWeights& w, Points3d&, std::vector<float>&) { w.weight(1, 0) = std::numeric_limits<float>::quiet_NaN(); }), kIa, "vertex 1"},
  });
  SkinningPaletteF palette(chain.num_joints());
  std::vector<Affine3<double>> nan_skinning = skinning;
  nan_skinning[1].matrix()(0, 3) = kNaN;
  ExpectCases({
      {"palette_size", [&] { return palette.Update(std::span<const Affine3<double>>(skinning).first(2)); }, kIa, "2"},
      {"palette_nan", [&] { return palette.Update(std::span<const Affine3<double>>(nan_skinning)); }, kIa, "matrix 1 is not finite"},
  });
  EXPECT_FALSE(palette.ready());  // a failed Update leaves the palette unusable until a good one
}

// ---- Solvers: degenerate problems -------------------------------------------------------------------

std::vector<double> PoseNumbers(const Pose& pose) {
  std::vector<double> out;
  for (const Transform<double>& t : pose.local) {
    out.insert(out.end(), t.translation.data(), t.translation.data() + 3);
    out.insert(out.end(), t.rotation.coeffs().data(), t.rotation.coeffs().data() + 4);
  }
  return out;
}

bool AllFinite(const Pose& pose) {
  for (double v : PoseNumbers(pose)) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

// Solves once; checks that the targets are untouched, the outputs finite and the pose within the
// rig's limits; returns the report.
IkReport SolveChecked(const IkRig& rig, const std::vector<IkTarget>& targets, Pose* pose, IkSolverOptions options = {}) {
  const std::vector<IkTarget> before = targets;
  Result<IkSolver> solver = IkSolver::Create(rig, targets, options);
  EXPECT_TRUE(solver.ok()) << solver.status().message();
  if (!solver.ok()) return {};
  const IkReport report = solver->Solve(targets, pose);
  for (size_t i = 0; i < targets.size(); ++i) {
    EXPECT_EQ(targets[i].position, before[i].position);
    EXPECT_EQ(targets[i].orientation.coeffs(), before[i].orientation.coeffs());
  }
  EXPECT_TRUE(AllFinite(*pose));
  EXPECT_TRUE(std::isfinite(report.max_position_error) && std::isfinite(report.max_orientation_error));
  std::vector<double> x(rig.num_params());
  rig.PoseToParams(*pose, x.data());
  std::vector<double> y(rig.num_params());
  rig.PoseToParams(testing::PoseOf(rig, x), y.data());
  for (int i = 0; i < rig.num_params(); ++i) EXPECT_NEAR(x[i], y[i], 1e-6) << "parameter " << i << " off its limits";
  return report;
}

TEST(BadInputSolver, NonFiniteTargetsAreInvalidInputAndLeaveThePose) {
  auto arm = testing::MakeHumanArm();
  for (double bad : {kNaN, kInf, -kInf}) {
    for (int which = 0; which < 2; ++which) {
      const std::vector<IkTarget> layout = {IkTarget::Pose(0, Vector3d(0.5, 1.3, 0.2), Quaterniond::Identity())};
      std::vector<IkTarget> targets = layout;
      if (which == 0) targets[0].position.y() = bad;
      else targets[0].orientation.x() = bad;
      Result<IkSolver> solver = IkSolver::Create(*arm->rig, layout);
      ASSERT_TRUE(solver.ok());
      Pose pose = RestPose(*arm->skeleton);
      const std::vector<double> before = PoseNumbers(pose);
      const IkReport report = solver->Solve(targets, &pose);
      EXPECT_EQ(report.status, IkStatus::kInvalidInput);
      EXPECT_NE(report.message.find("target 0 (pose): holds NaN or Inf"), std::string::npos) << report.message;
      EXPECT_EQ(PoseNumbers(pose), before);
    }
  }
  // A pose holding Inf (the NaN case is ik_solver_test's).
  std::vector<IkTarget> targets = {IkTarget::Position(0, Vector3d(0.5, 1.3, 0.2))};
  Pose pose = RestPose(*arm->skeleton);
  pose.local[1].translation.x() = kInf;
  Result<IkSolver> solver = IkSolver::Create(*arm->rig, targets);
  ASSERT_TRUE(solver.ok());
  EXPECT_EQ(solver->Solve(targets, &pose).status, IkStatus::kInvalidInput);
  EXPECT_EQ(pose.local[1].translation.x(), kInf);
}

TEST(BadInputSolver, TargetAtTheRoot) {
  // The arm's hand cannot reach its own shoulder (the elbow bends at most 145 degrees): best effort,
  // finite, within limits. A 3-ball chain whose tip can fold back onto the root converges.
  auto arm = testing::MakeHumanArm();
  Pose pose = RestPose(*arm->skeleton);
  const Vector3d shoulder = arm->skeleton->rest_local(0).translation;
  IkSolverOptions options;
  options.max_restarts = 4;
  IkReport report = SolveChecked(*arm->rig, {IkTarget::Position(0, shoulder)}, &pose, options);
  EXPECT_EQ(report.status, IkStatus::kUnreachableBestEffort) << report.message;
  EXPECT_GT(report.max_position_error, 0.05);

  RawSkeleton raw;
  raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d(0, 1, 0)),
                testing::Joint("c", 1, Vector3d(0, 1, 0))};
  auto balls = testing::MakeChain("balls", raw, {JointModel::Ball(), JointModel::Ball(), JointModel::Ball()},
                                  {{"tip", 2, Vector3d(0, 1, 0)}});
  ASSERT_TRUE(balls);
  Pose p = RestPose(*balls->skeleton);
  report = SolveChecked(*balls->rig, {IkTarget::Position(0, Vector3d::Zero())}, &p, options);
  EXPECT_EQ(report.status, IkStatus::kConverged) << report.message;
}

TEST(BadInputSolver, ZeroLengthBonesAndCoincidentJoints) {
  // b sits on a (a zero-length bone), c on b, and the effector on c: the first joints have no lever
  // arm for the tip, so their Jacobian columns are zero. The solve still converges with the others.
  RawSkeleton raw;
  raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d::Zero()),
                testing::Joint("c", 1, Vector3d::Zero()), testing::Joint("d", 2, Vector3d(0, 1, 0))};
  auto chain = testing::MakeChain("coincident", raw,
                                  {JointModel::Ball(), JointModel::Hinge(Vector3d::UnitZ(), -2, 2), JointModel::Ball(), JointModel::Ball()},
                                  {{"tip", 3, Vector3d(0, 1, 0)}});
  ASSERT_TRUE(chain);
  Pose pose = RestPose(*chain->skeleton);
  IkReport report = SolveChecked(*chain->rig, {IkTarget::Position(0, Vector3d(0.8, 0.9, 0.3))}, &pose);
  EXPECT_EQ(report.status, IkStatus::kConverged) << report.message;
  // All bones zero long, effector offset zero: every target but the root's own position is out of
  // reach, and nothing moves the point: best effort with the error it started with.
  RawSkeleton flat;
  flat.joints = {testing::Joint("a", kNoParent, Vector3d(0, 1, 0)), testing::Joint("b", 0, Vector3d::Zero())};
  auto point = testing::MakeChain("point", flat, {JointModel::Ball(), JointModel::Ball()}, {{"tip", 1, Vector3d::Zero()}});
  ASSERT_TRUE(point);
  Pose p = RestPose(*point->skeleton);
  report = SolveChecked(*point->rig, {IkTarget::Position(0, Vector3d(1, 1, 0))}, &p);
  EXPECT_EQ(report.status, IkStatus::kUnreachableBestEffort) << report.message;
  EXPECT_NEAR(report.max_position_error, 1.0, 1e-9);
}

TEST(BadInputSolver, SingularFullyStretchedChain) {
  // A straight two-hinge chain (its rest pose is the singular, fully stretched configuration): targets
  // exactly at full reach and beyond it along the chain, and one off to the side from the straight start.
  RawSkeleton raw;
  raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d(1, 0, 0)),
                testing::Joint("c", 1, Vector3d(1, 0, 0))};
  auto chain = testing::MakeChain("straight", raw,
                                  {JointModel::Hinge(Vector3d::UnitZ(), -3, 3), JointModel::Hinge(Vector3d::UnitZ(), -3, 3)},
                                  {{"tip", 2, Vector3d::Zero()}});
  ASSERT_TRUE(chain);
  struct Goal { Vector3d p; IkStatus status; };
  for (const Goal& g : {Goal{Vector3d(2, 0, 0), IkStatus::kConverged}, Goal{Vector3d(3, 0, 0), IkStatus::kUnreachableBestEffort},
                        Goal{Vector3d(0.5, 1.2, 0), IkStatus::kConverged}, Goal{Vector3d(1.9, 0, 0), IkStatus::kConverged}}) {
    SCOPED_TRACE(g.p.transpose());
    Pose pose = RestPose(*chain->skeleton);
    IkSolverOptions options;
    options.max_restarts = 2;
    const IkReport report = SolveChecked(*chain->rig, {IkTarget::Position(0, g.p)}, &pose, options);
    EXPECT_EQ(report.status, g.status) << report.message;
    if (g.status == IkStatus::kUnreachableBestEffort) {
      EXPECT_NEAR(report.max_position_error, 1.0, 1e-4);
    }
  }
}

TEST(BadInputSolver, TinyTimeBudgetReturnsBudgetExhaustedPromptly) {
  auto tail = testing::MakeTail();
  IkSolverOptions options;
  options.max_time_us = 1;
  options.max_iterations = 1000000;
  options.max_restarts = 1000;
  std::vector<IkTarget> targets = {IkTarget::Position(0, Vector3d(0.6, 1.4, 0.5))};
  Result<IkSolver> solver = IkSolver::Create(*tail->rig, targets, options);
  ASSERT_TRUE(solver.ok());
  Pose pose = RestPose(*tail->skeleton);
  const auto start = std::chrono::steady_clock::now();
  const IkReport report = solver->Solve(targets, &pose);
  const double wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(report.status, IkStatus::kBudgetExhausted) << report.message;
  EXPECT_LE(report.iterations, 2);      // the clock is read after every iteration
  EXPECT_LT(wall_ms, 200.0);            // one iteration of a 24-joint chain, even under sanitizers
  EXPECT_TRUE(AllFinite(pose));
}

// ---- Skinning edge cases ----------------------------------------------------------------------------

TEST(BadInputSkinning, VertexWithAllZeroWeightsSkinsToTheOriginAndStaysFinite) {
  // Documented (skin_weights.h, skinning_job.h): an all-zero row skins to the origin under LBS; every
  // method keeps it finite, and the other vertices are unaffected.
  const Skeleton chain = testing::Chain(2, 1.0);
  testing::Tube tube = testing::MakeTube(2.0, 0.2, 4, 6, false);
  const int v = static_cast<int>(tube.positions.rows());
  SkinWeights w = SkinWeights::Zeros(v, 2);
  for (int i = 0; i < v; ++i) { w.joint(i, 0) = 1; w.weight(i, 0) = 1; }
  w.weight(5, 0) = 0;  // vertex 5: all zero
  EXPECT_EQ(w.SumStats().num_zero, 1);
  SkinWeights normalized = w;
  EXPECT_EQ(normalized.Normalize(), 1);
  std::mt19937 rng(5);
  Pose pose = RestPose(chain);
  pose.local[1].rotation = testing::RandomRotation(rng);
  const std::vector<Affine3<double>> skinning = testing::SkinningFor(chain, pose);
  const Points3d rest_before = tube.positions;
  Points3d centers = tube.positions;  // any centres will do for the edge case
  for (SkinningMethod method : {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor, SkinningMethod::kBlend}) {
    SCOPED_TRACE(SkinningMethodName(method));
    SkinMeshInput in;
    in.method = method;
    in.skinning = skinning;
    in.rest = &tube.positions;
    in.rest_normals = &tube.normals;
    in.weights = &w;
    in.centers = &centers;
    Points3d out, normals;
    ASSERT_TRUE(SkinMesh(in, &out, &normals).ok());
    EXPECT_TRUE(out.allFinite());
    EXPECT_TRUE(normals.allFinite());
    if (method == SkinningMethod::kLbs) {
      EXPECT_EQ(out.row(5), Eigen::RowVector3d::Zero());
    }
    EXPECT_EQ(tube.positions, rest_before);
  }
  // The batch job, float: the same.
  std::vector<float> rest(3 * v), out(3 * v);
  for (int i = 0; i < v; ++i) for (int c = 0; c < 3; ++c) rest[3 * i + c] = static_cast<float>(tube.positions(i, c));
  SkinningPaletteF palette(chain.num_joints());
  ASSERT_TRUE(palette.Update(std::span<const Affine3<double>>(skinning)).ok());
  for (SkinningMethod method : {SkinningMethod::kLbs, SkinningMethod::kDqs}) {
    SkinningJobF job;
    job.method = method;
    job.influences = 2;
    job.palette = &palette;
    job.end = v;
    job.in_positions = Vec3Stream<const float>::Packed(rest.data(), v);
    job.joint_indices = {w.joints.data(), static_cast<size_t>(v), 2 * sizeof(uint16_t)};
    job.joint_weights = {w.weights.data(), static_cast<size_t>(v), 2 * sizeof(float)};
    job.out_positions = Vec3Stream<float>::Packed(out.data(), v);
    ASSERT_TRUE(job.Run().ok());
    for (float x : out) EXPECT_TRUE(std::isfinite(x)) << SkinningMethodName(method);
  }
}

TEST(BadInputSkinning, EmptyMeshAndMoreBonesThanVertices) {
  const Skeleton chain = testing::Chain(12, 0.2);
  std::vector<Affine3<double>> skinning(chain.num_joints(), Affine3<double>::Identity());
  Points3d empty(0, 3), out, normals;
  SkinWeights none = SkinWeights::Zeros(0, 4);
  SkinMeshInput in;
  in.skinning = skinning;
  in.rest = &empty;
  in.weights = &none;
  ASSERT_TRUE(SkinMesh(in, &out, &normals).ok());  // nothing to skin is not an error
  EXPECT_EQ(out.rows(), 0);
  // Two vertices, thirteen joints: weight initialisation gives each vertex rows that sum to one.
  Points3d two(2, 3);
  two << 0.05, 0.5, 0, -0.05, 1.9, 0;
  WeightInitOptions options;
  options.method = WeightInitMethod::kBlend;
  Result<SkinWeights> w = InitializeSkinWeights(chain, {}, two, {}, options);
  ASSERT_TRUE(w.ok()) << w.status().message();
  EXPECT_EQ(w->SumStats(1e-5).num_unnormalized, 0);
  EXPECT_TRUE(w->Validate(chain.num_joints()).ok());
}

// ---- Resource limits: glTF ----------------------------------------------------------------------

Result<GltfDocument> ReadJson(const nlohmann::json& j) {
  const std::string s = j.dump();
  return ReadGltfFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size()), "");
}

TEST(BadInputResources, HugeAccessorCountsAreRejectedBeforeAllocating) {
  // Counts at the limit (2^26 elements, 4 GiB as MAT4 doubles) over a 12-byte buffer view: the extent
  // check comes before the allocation. (Counts past the limit: gltf_reader_test's huge_accessor_count.)
  for (const char* type : {"VEC3", "MAT4"}) {
    SCOPED_TRACE(type);
    testing::GltfBuilder b = testing::SkinnedTriangle();
    b.j["accessors"][type == std::string("VEC3") ? 0 : 4]["count"] = int64_t{1} << 26;
    g_largest_allocation = 0;
    Result<GltfDocument> doc = ReadGltfFromMemory(b.Glb(), "");
    ASSERT_FALSE(doc.ok());
    EXPECT_EQ(doc.status().code(), StatusCode::kDataLoss) << doc.status().ToString();
    EXPECT_NE(doc.status().message().find("run past the end of buffer view"), std::string::npos) << doc.status().message();
    EXPECT_LT(g_largest_allocation.load(), size_t{1} << 20);
  }
  // A byteStride and byteOffset that would overflow the extent arithmetic.
  testing::GltfBuilder b = testing::SkinnedTriangle();
  b.j["accessors"][0]["byteOffset"] = int64_t{1} << 62;
  EXPECT_EQ(ReadGltfFromMemory(b.Glb(), "").status().code(), StatusCode::kDataLoss);
}

// `n` nodes, node i the only child of node i - 1 (node 0 the root), or, with `cycle`, node n - 1's
// child is node 0 again. With `skin_leaf`, a skinned mesh whose skin's joint is the deepest node.
nlohmann::json Hierarchy(int n, bool cycle, bool skin_leaf) {
  nlohmann::json j = {{"asset", {{"version", "2.0"}}}};
  nlohmann::json nodes = nlohmann::json::array();
  for (int i = 0; i < n; ++i) {
    nlohmann::json node = nlohmann::json::object();
    if (i + 1 < n) node["children"] = {i + 1};
    else if (cycle) node["children"] = {0};
    nodes.push_back(std::move(node));
  }
  j["nodes"] = std::move(nodes);
  if (skin_leaf) j["skins"] = nlohmann::json::array({{{"joints", {n - 1}}}});
  return j;
}

TEST(BadInputResources, DeepAndCyclicNodeHierarchies) {
  const int n = 100000;
  // 100k nested nodes: read in linear time without recursion (no skin: nothing else to build).
  auto start = std::chrono::steady_clock::now();
  Result<GltfDocument> deep = ReadJson(Hierarchy(n, false, false));
  EXPECT_TRUE(deep.ok()) << deep.status().ToString();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 30.0);
  // A skin on the deepest node needs every ancestor as a joint: past the skeleton's 65535 joints.
  Result<GltfDocument> skinned = ReadJson(Hierarchy(n, false, true));
  ASSERT_FALSE(skinned.ok());
  EXPECT_EQ(skinned.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(skinned.status().message().find("at most 65535"), std::string::npos) << skinned.status().message();
  // Within the limit, a 60000-deep skeleton builds (iteratively) and its pose evaluates.
  Result<GltfDocument> deep_skin = ReadJson(Hierarchy(60000, false, true));
  ASSERT_TRUE(deep_skin.ok()) << deep_skin.status().ToString();
  EXPECT_EQ(deep_skin->skins[0].skeleton.num_joints(), 60000);
  // A 100k ring: rejected as a cycle, before any skeleton is built.
  start = std::chrono::steady_clock::now();
  Result<GltfDocument> ring = ReadJson(Hierarchy(n, true, true));
  ASSERT_FALSE(ring.ok());
  EXPECT_EQ(ring.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(ring.status().message().find("cycle"), std::string::npos) << ring.status().message();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 30.0);
}

TEST(BadInputResources, DeeplyNestedJsonIsRejectedWithoutStackOverflow) {
  // 100k nested arrays in `extras` (tinygltf converts extras recursively).
  std::string s = R"({"asset": {"version": "2.0"}, "extras": )";
  s += std::string(100000, '[') + std::string(100000, ']') + "}";
  Result<GltfDocument> doc = ReadGltfFromMemory(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(s.data()), s.size()), "");
  ASSERT_FALSE(doc.ok());
  EXPECT_EQ(doc.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(doc.status().message().find("nested"), std::string::npos) << doc.status().message();
  // The same depth in an IK rig description (nlohmann's parser is iterative).
  const Skeleton body = fuzz::MakeFuzzBody();
  const std::string rig = "{\"comment\": " + std::string(100000, '[') + std::string(100000, ']') + "}";
  EXPECT_EQ(IkRigFromJson(body, rig).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigsolve
