// Forward kinematics: LocalToModel against explicit matrix products, partial (subtree) updates,
// skinning matrices at rest, and derivatives through ceres::Jet against central finite differences.
#include "rigsolve/rig/fk.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/quaternion.h"

#include "common/test_rigs.h"

namespace rigsolve {
namespace {

using namespace rigsolve::testing;  // NOLINT: shared fixtures (common/test_rigs.h)

using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;


// A random tree (or chain) of n joints with random rest transforms, built into depth-first order.
Skeleton RandomSkeleton(std::mt19937& rng, int n, bool chain, bool non_uniform_scale) {
  RawSkeleton raw;
  for (int i = 0; i < n; ++i) {
    RawJoint j;
    j.name = JointName(i);
    j.parent = i == 0 ? kNoParent : chain ? i - 1 : std::uniform_int_distribution<int>(0, i - 1)(rng);
    j.rest_local = RandomLocal(rng, non_uniform_scale);
    raw.joints.push_back(j);
  }
  Result<Skeleton> s = Skeleton::Build(raw);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return std::move(s).value();
}

std::vector<Transform<double>> RandomLocals(std::mt19937& rng, int n, bool non_uniform_scale) {
  std::vector<Transform<double>> local(n);
  for (auto& l : local) l = RandomLocal(rng, non_uniform_scale);
  return local;
}

// T * R * S as a 4x4 matrix, built with Eigen's geometry types rather than Transform::ToAffine.
Matrix4d LocalMatrix(const Transform<double>& t) {
  return (Eigen::Translation3d(t.translation) * t.rotation * Eigen::Scaling(t.scale)).matrix();
}

// Joint j's model matrix as the product of local matrices from its root down (walking up the parents,
// so independent of FK's joint-order loop).
Matrix4d ReferenceModel(const Skeleton& s, const std::vector<Transform<double>>& local, int j) {
  Matrix4d m = Matrix4d::Identity();
  for (int k = j; k != kNoParent; k = s.parent(k)) m = LocalMatrix(local[k]) * m;
  return m;
}

double MaxAbsDiff(const Affine3<double>& a, const Affine3<double>& b) {
  return (a.matrix() - b.matrix()).cwiseAbs().maxCoeff();
}

// ---------------------------------------------------------------------------------------------------
// Result

TEST(FkResult, HandComputedChain) {
  // Root turned 90 degrees about +z; a child 1 m along its parent's x ends up 1 m along model y.
  RawSkeleton raw;
  raw.joints.resize(2);
  raw.joints[0].name = "root";
  raw.joints[0].rest_local.rotation = AngleAxisToQuaternion(Vector3d(0, 0, kPi / 2));
  raw.joints[1].name = "child";
  raw.joints[1].parent = 0;
  raw.joints[1].rest_local.translation = Vector3d(1, 0, 0);
  raw.joints[1].rest_local.scale = Vector3d(2, 1, 1);
  const Skeleton s = *Skeleton::Build(raw);
  const Pose pose = RestPose(s);
  std::vector<Affine3<double>> model(2);
  LocalToModel<double>(s, pose.local, model);
  EXPECT_LT((model[1].translation() - Vector3d(0, 1, 0)).norm(), 1e-15);
  // The child's x axis (scaled by 2) now points along model +y.
  EXPECT_LT((model[1].linear().col(0) - Vector3d(0, 2, 0)).norm(), 1e-15);
}

TEST(FkResult, LocalToModelMatchesMatrixProducts) {
  std::mt19937 rng(1);
  for (bool chain : {true, false}) {
    for (int trial = 0; trial < 5; ++trial) {
      const Skeleton s = RandomSkeleton(rng, 12, chain, /*non_uniform_scale=*/true);
      const std::vector<Transform<double>> local = RandomLocals(rng, s.num_joints(), true);
      std::vector<Affine3<double>> model(s.num_joints());
      LocalToModel<double>(s, local, model);
      for (int j = 0; j < s.num_joints(); ++j) {
        EXPECT_LT((model[j].matrix() - ReferenceModel(s, local, j).topRows<3>()).cwiseAbs().maxCoeff(), 1e-12)
            << (chain ? "chain" : "tree") << " joint " << j;
      }
    }
  }
}

TEST(FkResult, SubtreeUpdateEqualsFullRecompute) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 10; ++trial) {
    const Skeleton s = RandomSkeleton(rng, 15, /*chain=*/false, true);
    const int n = s.num_joints();
    std::vector<Transform<double>> local = RandomLocals(rng, n, true);
    std::vector<Affine3<double>> model(n);
    LocalToModel<double>(s, local, model);

    // Change a non-root joint and one of its descendants (when it has any).
    const int joint = std::uniform_int_distribution<int>(1, n - 1)(rng);
    const int end = s.subtree_end(joint);
    local[joint] = RandomLocal(rng, true);
    if (end > joint + 1) local[end - 1] = RandomLocal(rng, true);

    // Joints past the subtree must not be touched: mark them.
    Affine3<double> marker;
    marker.matrix().setConstant(7.0);
    std::vector<Affine3<double>> partial = model;
    for (int j = end; j < n; ++j) partial[j] = marker;
    LocalToModelSubtree<double>(s, joint, local, partial);

    std::vector<Affine3<double>> full(n);
    LocalToModel<double>(s, local, full);
    for (int j = 0; j < end; ++j) EXPECT_LT(MaxAbsDiff(partial[j], full[j]), 1e-14) << "joint " << j;
    for (int j = end; j < n; ++j) EXPECT_EQ(partial[j].matrix(), marker.matrix()) << "joint " << j;
    // Joints before `joint` are outside its subtree and unaffected by the change.
    for (int j = 0; j < joint; ++j) EXPECT_LT(MaxAbsDiff(full[j], model[j]), 1e-14);
  }
}

TEST(FkResult, SubtreeUpdateOfSecondRootInForest) {
  RawSkeleton raw;
  for (int i = 0; i < 6; ++i) {
    RawJoint j;
    j.name = JointName(i);
    j.parent = (i == 0 || i == 3) ? kNoParent : i - 1;  // two chains: 0-1-2 and 3-4-5
    raw.joints.push_back(j);
  }
  const Skeleton s = *Skeleton::Build(raw);
  std::mt19937 rng(3);
  std::vector<Transform<double>> local = RandomLocals(rng, 6, true);
  std::vector<Affine3<double>> model(6), full(6);
  LocalToModel<double>(s, local, model);
  const int second_root = s.FindJoint("j3");
  local[second_root] = RandomLocal(rng, true);
  LocalToModelSubtree<double>(s, second_root, local, model);
  LocalToModel<double>(s, local, full);
  for (int j = 0; j < 6; ++j) EXPECT_LT(MaxAbsDiff(model[j], full[j]), 1e-14) << "joint " << j;
}

TEST(FkResult, SkinningMatricesAreIdentityAtRest) {
  std::mt19937 rng(4);
  const Skeleton unbound = RandomSkeleton(rng, 10, /*chain=*/false, /*non_uniform_scale=*/true);
  const int n = unbound.num_joints();
  std::vector<Affine3<double>> rest_model(n);
  LocalToModel<double>(unbound, RestPose(unbound).local, rest_model);
  // glTF's inverse bind matrices: the inverse rest model transforms.
  RawSkeleton raw = unbound.ToRaw();
  for (int j = 0; j < n; ++j) raw.joints[j].inverse_bind = rest_model[j].inverse();
  const Skeleton s = *Skeleton::Build(raw);

  std::vector<Affine3<double>> skinning(n);
  SkinningMatrices<double>(s, rest_model, skinning);
  for (int j = 0; j < n; ++j) {
    EXPECT_LT(MaxAbsDiff(skinning[j], Affine3<double>::Identity()), 1e-12) << "joint " << j;
  }

  // Posed: the skinning matrix takes a bind-pose point attached to joint j to where joint j carries it.
  const std::vector<Transform<double>> posed_local = RandomLocals(rng, n, true);
  std::vector<Affine3<double>> posed(n);
  LocalToModel<double>(s, posed_local, posed);
  SkinningMatrices<double>(s, posed, skinning);
  const Vector3d in_joint(0.3, -0.2, 0.5);  // a point fixed in joint space
  for (int j = 0; j < n; ++j) {
    EXPECT_LT((skinning[j] * (rest_model[j] * in_joint) - posed[j] * in_joint).norm(), 1e-12) << "joint " << j;
  }
}

// ---------------------------------------------------------------------------------------------------
// Jacobian: FK on Jets, parameters = each joint's rotation vector and translation.

constexpr int kJacobianJoints = 6;
constexpr int kParamsPerJoint = 6;  // rotation vector (3), translation (3)
constexpr int kNumParams = kJacobianJoints * kParamsPerJoint;
constexpr int kOutputsPerJoint = 12;  // model translation (3), linear part (9)
using Jet = ceres::Jet<double, kNumParams>;

// Model transforms of `s` for parameters x (kNumParams values); scales are fixed per joint.
template <typename T>
std::vector<T> FkOutputs(const Skeleton& s, const std::vector<Vector3d>& scales, const T* x) {
  const int n = s.num_joints();
  std::vector<Transform<T>> local(n);
  for (int j = 0; j < n; ++j) {
    const T* p = x + kParamsPerJoint * j;
    local[j].rotation = AngleAxisToQuaternion(Vector3<T>(p[0], p[1], p[2]));
    local[j].translation = Vector3<T>(p[3], p[4], p[5]);
    local[j].scale = scales[j].cast<T>();
  }
  std::vector<Affine3<T>> model(n);
  LocalToModel<T>(s, local, model);
  std::vector<T> out;
  for (int j = 0; j < n; ++j) {
    for (int r = 0; r < 3; ++r) out.push_back(model[j].translation()(r));
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r) out.push_back(model[j].linear()(r, c));
    }
  }
  return out;
}

// Compares the Jet Jacobian at x with central finite differences of the double version.
void ExpectFkJacobianMatchesFiniteDifferences(const Skeleton& s, const std::vector<Vector3d>& scales,
                                              const std::vector<double>& x) {
  std::vector<Jet> xj(kNumParams);
  for (int i = 0; i < kNumParams; ++i) xj[i] = Jet(x[i], i);
  const std::vector<Jet> f = FkOutputs<Jet>(s, scales, xj.data());
  ASSERT_EQ(f.size(), static_cast<size_t>(kJacobianJoints * kOutputsPerJoint));
  const std::vector<double> f0 = FkOutputs<double>(s, scales, x.data());
  for (size_t o = 0; o < f.size(); ++o) EXPECT_NEAR(f[o].a, f0[o], 1e-14) << "value " << o;

  constexpr double kStep = 1e-6;
  int checked_nonzero = 0;
  for (int i = 0; i < kNumParams; ++i) {
    std::vector<double> xp = x, xm = x;
    xp[i] += kStep;
    xm[i] -= kStep;
    const std::vector<double> fp = FkOutputs<double>(s, scales, xp.data());
    const std::vector<double> fm = FkOutputs<double>(s, scales, xm.data());
    for (size_t o = 0; o < f.size(); ++o) {
      const double fd = (fp[o] - fm[o]) / (2 * kStep);
      const double jet = f[o].v[i];
      ASSERT_TRUE(std::isfinite(jet)) << "output " << o << " param " << i;
      EXPECT_NEAR(jet, fd, 1e-6 * std::max(1.0, std::abs(fd))) << "output " << o << " param " << i;
      if (std::abs(fd) > 1e-3) ++checked_nonzero;
    }
  }
  // Guard against a vacuous pass (e.g. everything zero): FK depends on most parameters.
  EXPECT_GT(checked_nonzero, kNumParams * 4);
}

// A random 6-joint tree with non-uniform scales (where products of TRS carry shear).
Skeleton JacobianTree(std::mt19937& rng, std::vector<Vector3d>* scales) {
  const Skeleton s = RandomSkeleton(rng, kJacobianJoints, /*chain=*/false, /*non_uniform_scale=*/true);
  scales->clear();
  for (int j = 0; j < kJacobianJoints; ++j) scales->push_back(RandomVector(rng, 0.6, 1.6));
  return s;
}

TEST(FkJacobian, MatchesFiniteDifferencesAtRandomPose) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 3; ++trial) {
    std::vector<Vector3d> scales;
    const Skeleton s = JacobianTree(rng, &scales);
    std::vector<double> x(kNumParams);
    std::uniform_real_distribution<double> u(-1.2, 1.2);
    for (double& v : x) v = u(rng);
    ExpectFkJacobianMatchesFiniteDifferences(s, scales, x);
  }
}

TEST(FkJacobian, MatchesFiniteDifferencesAtZeroRotation) {
  // Every rotation vector exactly zero: AngleAxisToQuaternion takes its Jet-safe small-angle branch,
  // whose derivative must still be the true one (not NaN from sqrt(0), not zero).
  std::mt19937 rng(6);
  std::vector<Vector3d> scales;
  const Skeleton s = JacobianTree(rng, &scales);
  std::vector<double> x(kNumParams, 0.0);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int j = 0; j < kJacobianJoints; ++j) {
    for (int k = 3; k < 6; ++k) x[kParamsPerJoint * j + k] = u(rng);
  }
  ExpectFkJacobianMatchesFiniteDifferences(s, scales, x);
}

}  // namespace
}  // namespace rigsolve
