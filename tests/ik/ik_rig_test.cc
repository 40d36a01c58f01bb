// IkRig parameterisation (round trips, limits hold for any parameters within the box) and the JSON rig
// format (ik_rig_json.h): what it builds, and the message for every kind of bad input.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>
#include <string>

#include "ik/ik_chains.h"
#include "rigsolve/ik/ik_evaluate.h"
#include "rigsolve/ik/ik_rig.h"
#include "rigsolve/ik/ik_rig_json.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;
using testing::kDeg;

// A chain with one joint of every model (and the root translating), in a fixed random frame each.
std::unique_ptr<testing::IkChain> EveryModelChain() {
  std::mt19937 rng(7);
  RawSkeleton raw;
  const char* names[] = {"root", "ball", "hinge", "swing", "euler_xyz", "euler_zxz", "euler_yxz", "locked", "tip"};
  for (int i = 0; i < 9; ++i) {
    std::normal_distribution<double> g(0, 1);
    const Quaterniond r = Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
    raw.joints.push_back(testing::Joint(names[i], i - 1, i == 0 ? Vector3d(0.1, 0.2, 0.3) : Vector3d(0.2, 0.05, -0.03), r));
  }
  std::vector<JointModel> m = {
      JointModel::Hinge(Vector3d(1, 2, 3), -40 * kDeg, 70 * kDeg),
      JointModel::Ball(),
      JointModel::Hinge(Vector3d(0, 0, 1), 10 * kDeg, 150 * kDeg),  // rest (0) outside the range
      JointModel::SwingTwist(Vector3d(1, -1, 0.5), -60 * kDeg, 30 * kDeg, 50 * kDeg, 20 * kDeg),
      JointModel::Euler("XYZ", Vector3d(-30, -80, -10) * kDeg, Vector3d(45, 20, 90) * kDeg),
      JointModel::Euler("ZXZ", Vector3d(-90, 10, -45) * kDeg, Vector3d(90, 120, 45) * kDeg),
      JointModel::Euler("YXZ", Vector3d(-170, -60, -170) * kDeg, Vector3d(170, 60, 170) * kDeg),
      JointModel::Locked(),
      JointModel::Locked()};
  return testing::MakeChain("every model", raw, m, {{"tip", 8, Vector3d(0.1, 0, 0)}}, true, 0);
}

TEST(IkRigResult, ParameterLayout) {
  auto c = EveryModelChain();
  ASSERT_NE(c, nullptr);
  const IkRig& rig = *c->rig;
  EXPECT_EQ(rig.num_params(), 1 + 3 + 1 + 3 + 3 + 3 + 3 + 3);
  EXPECT_EQ(rig.param_offset(0), 0);
  EXPECT_EQ(rig.param_offset(1), 1);
  EXPECT_EQ(rig.param_offset(7), -1);
  EXPECT_EQ(rig.translation_offset(), rig.num_params() - 3);
  EXPECT_EQ(rig.translated_root(), 0);
  // Rest outside a hinge range is projected into it.
  const std::vector<double> rest = rig.RestParams();
  EXPECT_NEAR(rest[rig.param_offset(2)], 10 * kDeg, 1e-12);
  const std::vector<double> mid = rig.MidRangeParams();
  EXPECT_NEAR(mid[rig.param_offset(2)], 80 * kDeg, 1e-12);
  EXPECT_NEAR(mid[rig.param_offset(3)], -15 * kDeg, 1e-12);
  EXPECT_EQ(mid[rig.param_offset(3) + 1], 0);
}

TEST(IkRigResult, JointDeltaMatchesParamsToPose) {
  auto c = EveryModelChain();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(3);
  const std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
  const Pose pose = testing::PoseOf(rig, x);
  for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
    if (rig.param_offset(j) < 0) continue;
    const Quaterniond expected = rig.skeleton().rest_local(j).rotation * rig.JointDelta<double>(j, x.data() + rig.param_offset(j));
    EXPECT_LT(AngularDistance(expected, pose.local[j].rotation), 1e-14) << j;
  }
}

// ParamsToPose ∘ PoseToParams ∘ ParamsToPose is ParamsToPose for parameters within limits.
TEST(IkRigResult, RoundTripWithinLimits) {
  auto c = EveryModelChain();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(11);
  double worst = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const std::vector<double> x = testing::RandomParamsWithinLimits(rig, rng);
    const Pose pose = testing::PoseOf(rig, x);
    std::vector<double> y(rig.num_params());
    rig.PoseToParams(pose, y.data());
    for (int i = 0; i < rig.num_params(); ++i) {
      ASSERT_GE(y[i], rig.lower_bounds()[i]);
      ASSERT_LE(y[i], rig.upper_bounds()[i]);
    }
    const Pose back = testing::PoseOf(rig, y);
    for (int j = 0; j < rig.skeleton().num_joints(); ++j) {
      worst = std::max(worst, AngularDistance(pose.local[j].rotation, back.local[j].rotation));
    }
    EXPECT_LT((pose.local[0].translation - back.local[0].translation).norm(), 1e-14);
    ASSERT_TRUE(PoseWithinLimits(rig, pose)) << trial;
  }
  EXPECT_LT(worst, 1e-9);
}

// Any parameters within the box bounds, however large the unbounded ones, give a pose within every
// limit, checked geometrically here rather than through the rig's own inverse.
TEST(IkRigResult, LimitsHoldForAnyParameters) {
  auto c = EveryModelChain();
  const IkRig& rig = *c->rig;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> wild(-40, 40), unit(0, 1);
  for (int trial = 0; trial < 2000; ++trial) {
    std::vector<double> x(rig.num_params());
    for (int i = 0; i < rig.num_params(); ++i) {
      const double lo = rig.lower_bounds()[i], hi = rig.upper_bounds()[i];
      x[i] = std::isfinite(lo) ? lo + unit(rng) * (hi - lo) : wild(rng);
    }
    const Pose pose = testing::PoseOf(rig, x);
    ASSERT_TRUE(PoseWithinLimits(rig, pose)) << trial;
    for (int j : {2, 3}) {
      const JointModel& m = rig.joint(j);
      const Quaterniond d = rig.skeleton().rest_local(j).rotation.conjugate() * pose.local[j].rotation;
      // Twist about the axis, then the swing that remains.
      double tw = 2 * std::atan2(d.vec().dot(m.axis), d.w());
      tw = std::remainder(tw, 2 * testing::kIkPi);
      EXPECT_GE(tw, m.min_angle - 1e-9);
      EXPECT_LE(tw, m.max_angle + 1e-9);
      const Quaterniond swing = d * Quaterniond(Eigen::AngleAxisd(tw, m.axis)).conjugate();
      const Vector3d s = QuaternionToAngleAxis(swing);
      if (m.type == JointType::kHinge) {
        EXPECT_LT(s.norm(), 1e-9);
      } else {
        const auto [e1, e2] = m.SwingAxes();
        EXPECT_LT(std::abs(s.dot(m.axis)), 1e-9);
        EXPECT_LE(std::pow(s.dot(e1) / m.swing_y, 2) + std::pow(s.dot(e2) / m.swing_z, 2), 1 + 1e-9);
      }
    }
  }
}

TEST(IkRigResult, PosesOutsideLimitsAreDetectedAndClamped) {
  auto c = EveryModelChain();
  const IkRig& rig = *c->rig;
  Pose pose = RestPose(rig.skeleton());
  EXPECT_FALSE(PoseWithinLimits(rig, pose));  // the hinge's rest (0) is outside [10, 150] degrees
  std::vector<double> x(rig.num_params());
  rig.PoseToParams(pose, x.data());
  pose = testing::PoseOf(rig, x);
  EXPECT_TRUE(PoseWithinLimits(rig, pose));
  // A hinge rotated about another axis is outside its limits.
  pose.local[2].rotation = rig.skeleton().rest_local(2).rotation * Quaterniond(Eigen::AngleAxisd(0.5, Vector3d::UnitX()));
  EXPECT_FALSE(PoseWithinLimits(rig, pose));
}

// A hinge range past +-180 degrees keeps angles that wrap to the other side.
TEST(IkRigResult, HingeRangePastPi) {
  RawSkeleton raw;
  raw.joints = {testing::Joint("a", kNoParent, Vector3d::Zero()), testing::Joint("b", 0, Vector3d(1, 0, 0))};
  auto c = testing::MakeChain("wide hinge", raw, {JointModel::Hinge(Vector3d::UnitZ(), 100 * kDeg, 250 * kDeg)},
                              {{"tip", 1, Vector3d::Zero()}});
  ASSERT_NE(c, nullptr);
  const double x = 200 * kDeg;
  const Pose pose = testing::PoseOf(*c->rig, {x});
  double y = 0;
  c->rig->PoseToParams(pose, &y);
  EXPECT_NEAR(y, x, 1e-12);
}

// ---------------------------------------------------------------------------------------------------
// JSON.

// root -> upper -> lower -> hand, and a second child "other" of the root.
Skeleton JsonSkeleton() {
  RawSkeleton raw;
  raw.joints = {testing::Joint("root", kNoParent, Vector3d::Zero()), testing::Joint("upper", 0, Vector3d(0, 1, 0)),
                testing::Joint("lower", 1, Vector3d(0.3, 0, 0)), testing::Joint("hand", 2, Vector3d(0.25, 0, 0)),
                testing::Joint("other", 0, Vector3d(0, 0.5, 0))};
  return *Skeleton::Build(raw);
}

constexpr const char* kGoodRig = R"({
  "comment": "every model",
  "root_translates": true,
  "translation_joint": "root",
  "joints": {
    "root": {"model": "ball", "stiffness": 0.5},
    "upper": {"model": "swing_twist", "axis": [1, 0, 0], "twist_min": -90, "twist_max": 45, "swing_y": 80, "swing_z": 60},
    "lower": {"model": "hinge", "axis": [0, 0, 2], "min": 0, "max": 150, "comment": "elbow"},
    "hand": {"model": "euler", "order": "ZXY", "min": [-10, -20, -30], "max": [10, 20, 30]},
    "other": {"model": "locked"}
  },
  "effectors": [
    {"name": "palm", "joint": "hand", "offset": [0.05, 0, 0]},
    {"name": "elbow", "joint": "lower"}
  ]
})";

TEST(IkRigJson, ReadsEveryModelInDegrees) {
  const Skeleton s = JsonSkeleton();
  Result<IkRig> rig = IkRigFromJson(s, kGoodRig);
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  EXPECT_EQ(rig->joint(0).type, JointType::kBall);
  EXPECT_EQ(rig->joint(0).stiffness, 0.5);
  EXPECT_EQ(rig->joint(1).type, JointType::kSwingTwist);
  EXPECT_NEAR(rig->joint(1).min_angle, -90 * kDeg, 1e-15);
  EXPECT_NEAR(rig->joint(1).max_angle, 45 * kDeg, 1e-15);
  EXPECT_NEAR(rig->joint(1).swing_y, 80 * kDeg, 1e-15);
  EXPECT_NEAR(rig->joint(1).swing_z, 60 * kDeg, 1e-15);
  EXPECT_EQ(rig->joint(2).type, JointType::kHinge);
  EXPECT_TRUE(rig->joint(2).axis.isApprox(Vector3d::UnitZ()));  // normalised
  EXPECT_NEAR(rig->joint(2).max_angle, 150 * kDeg, 1e-15);
  EXPECT_EQ(rig->joint(3).type, JointType::kEuler);
  EXPECT_EQ(rig->joint(3).euler_order, "ZXY");
  EXPECT_TRUE(rig->joint(3).euler_min.isApprox(Vector3d(-10, -20, -30) * kDeg));
  EXPECT_EQ(rig->joint(4).type, JointType::kLocked);
  EXPECT_TRUE(rig->desc().root_translates);
  EXPECT_EQ(rig->translated_root(), 0);
  ASSERT_EQ(rig->num_effectors(), 2);
  EXPECT_EQ(rig->effector(rig->FindEffector("palm")).joint, 3);
  EXPECT_TRUE(rig->effector(rig->FindEffector("palm")).offset.isApprox(Vector3d(0.05, 0, 0)));
  EXPECT_EQ(rig->effector(rig->FindEffector("elbow")).offset, Vector3d::Zero());
  EXPECT_EQ(rig->num_params(), 3 + 3 + 1 + 3 + 3);
}

TEST(IkRigJson, UnlistedJointsAreLocked) {
  const Skeleton s = JsonSkeleton();
  Result<IkRig> rig = IkRigFromJson(s, R"({"joints": {"lower": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 90}}})");
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  EXPECT_EQ(rig->num_params(), 1);
  EXPECT_EQ(rig->joint(0).type, JointType::kLocked);
}

struct BadRig {
  const char* json;
  const char* message;  // expected substring
};

class IkRigJsonErrors : public ::testing::TestWithParam<BadRig> {};

TEST_P(IkRigJsonErrors, NamesTheKey) {
  const Skeleton s = JsonSkeleton();
  Result<IkRig> rig = IkRigFromJson(s, GetParam().json);
  ASSERT_FALSE(rig.ok());
  EXPECT_EQ(rig.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(rig.status().message().find(GetParam().message), std::string::npos) << rig.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    Validity, IkRigJsonErrors,
    ::testing::Values(
        BadRig{"{", "not valid JSON"},
        BadRig{"[1, 2]", "(top level): expected an object, got an array"},
        BadRig{R"({"joint": {}})", "joint: unknown key"},
        BadRig{R"({"joints": {"nobody": {"model": "ball"}}})", "joints.nobody: no joint named 'nobody'"},
        BadRig{R"({"joints": {"upper": {"model": "ball", "colour": 1}}})", "joints.upper.colour: unknown key for model 'ball'"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 0, 1], "min": 0, "max": 1, "swing_y": 3}}})",
               "joints.upper.swing_y: unknown key for model 'hinge'"},
        BadRig{R"({"joints": {"upper": {"model": "spring"}}})", "joints.upper.model: unknown model 'spring'"},
        BadRig{R"({"joints": {"upper": {"axis": [0, 0, 1]}}})", "joints.upper: missing required key 'model'"},
        BadRig{R"({"joints": {"upper": {"model": 3}}})", "joints.upper.model: expected a string, got a number"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 0, 1], "min": 0}}})", "joints.upper: missing required key 'max'"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 0, 1], "min": "0", "max": 1}}})",
               "joints.upper.min: expected a number, got a string"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 1], "min": 0, "max": 1}}})",
               "joints.upper.axis: expected an array of 3 numbers, got 2 elements"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, "y", 0], "min": 0, "max": 1}}})",
               "joints.upper.axis[1]: expected a number, got a string"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 0, 0], "min": 0, "max": 1}}})", "joints.upper.axis: the axis is zero"},
        BadRig{R"({"joints": {"upper": {"model": "hinge", "axis": [0, 0, 1], "min": 10, "max": 1}}})", "joints.upper: min (10) > max (1)"},
        BadRig{R"({"joints": {"upper": {"model": "swing_twist", "axis": [1, 0, 0], "twist_min": 0, "twist_max": 1, "swing_y": 190, "swing_z": 10}}})",
               "joints.upper.swing_y: a swing half-angle must be in (0, 180) degrees"},
        BadRig{R"({"joints": {"upper": {"model": "euler", "min": [0, 5, 0], "max": [1, 1, 1]}}})", "joints.upper: min[1] (5) > max[1] (1)"},
        BadRig{R"({"joints": {"upper": {"model": "euler", "order": "XXY", "min": [0, 0, 0], "max": [1, 1, 1]}}})", "euler order 'XXY'"},
        BadRig{R"({"joints": {"upper": {"model": "euler", "order": 5, "min": [0, 0, 0], "max": [1, 1, 1]}}})",
               "joints.upper.order: expected a string, got a number"},
        BadRig{R"({"joints": {"upper": {"model": "ball", "stiffness": -1}}})", "stiffness must be finite and >= 0"},
        BadRig{R"({"joints": {"upper": {"model": "ball", "stiffness": true}}})", "joints.upper.stiffness: expected a number, got a boolean"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}, "upper": {"model": "locked"}}})", "key 'upper' appears twice"},
        BadRig{R"({"joints": {"upper": {"model": "locked"}}})", "nothing to solve"},
        BadRig{R"({"joints": []})", "joints: expected an object (joint name -> model), got an array"},
        BadRig{R"({"root_translates": 1, "joints": {"upper": {"model": "ball"}}})", "root_translates: expected a boolean, got a number"},
        BadRig{R"({"translation_joint": "hips", "joints": {"upper": {"model": "ball"}}})", "translation_joint: no joint named 'hips'"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": {}})", "effectors: expected an array, got an object"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": [{"name": "a", "joint": "foot"}]})",
               "effectors[0].joint: no joint named 'foot'"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": [{"joint": "hand"}]})", "effectors[0]: missing required key 'name'"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": [{"name": "a", "joint": "hand", "offset": [0, 0]}]})",
               "effectors[0].offset: expected an array of 3 numbers"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": [{"name": "a", "joint": "hand", "size": 1}]})",
               "effectors[0].size: unknown key"},
        BadRig{R"({"joints": {"upper": {"model": "ball"}}, "effectors": [{"name": "a", "joint": "hand"}, {"name": "a", "joint": "lower"}]})",
               "effector 'a' is defined twice"}));

TEST(IkRigJson, ReadIkRigNamesThePath) {
  const Skeleton s = JsonSkeleton();
  Result<IkRig> missing = ReadIkRig(s, "/nonexistent/rig.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/rig.json"), std::string::npos);

  const std::string path = std::string(RIGSOLVE_TEST_OUTPUT) + "/ik_rig_test_bad.json";
  {
    std::ofstream out(path);
    out << R"({"joints": {"upper": {"model": "ball", "colour": 1}}})";
  }
  Result<IkRig> bad = ReadIkRig(s, path);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message().rfind(path + ": joints.upper.colour", 0), 0u) << bad.status().message();
  std::remove(path.c_str());
}

TEST(IkRigJson, CesiumManRigLoads) {
  const std::string glb = std::string(RIGSOLVE_GLTF_SAMPLES) + "/CesiumMan/glTF-Binary/CesiumMan.glb";
  if (!std::ifstream(glb)) GTEST_SKIP() << "CesiumMan sample not found at " << glb;
  Result<GltfDocument> doc = ReadGltf(glb);
  ASSERT_TRUE(doc.ok()) << doc.status().message();
  const Skeleton& s = doc->skins[0].skeleton;
  Result<IkRig> rig = ReadIkRig(s, std::string(RIGSOLVE_IK_DATA) + "/cesium_man_rig.json");
  ASSERT_TRUE(rig.ok()) << rig.status().message();
  EXPECT_EQ(rig->num_effectors(), 5);
  EXPECT_EQ(rig->translated_root(), s.FindJoint("Skeleton_torso_joint_1"));
  // The rest pose is within the limits this file gives (every range contains the rest).
  EXPECT_TRUE(PoseWithinLimits(*rig, RestPose(s)));
}

}  // namespace
}  // namespace rigsolve
