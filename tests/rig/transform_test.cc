// Transform<T> (TRS), DecomposeTrs, the quaternion helpers and DualQuaternion<T>, checked against plain
// matrix products, Eigen's own conversions and Ceres' rotation.h.
#include "rigsolve/rig/transform.h"

#include <ceres/rotation.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "rigsolve/rig/dual_quaternion.h"
#include "rigsolve/rig/quaternion.h"

#include "common/test_rigs.h"

namespace rigsolve {
namespace {

using namespace rigsolve::testing;  // NOLINT: shared fixtures (common/test_rigs.h)

using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Quaterniond;
using Eigen::Vector3d;
using Eigen::Vector4d;


Transform<double> RandomTrs(std::mt19937& rng, bool uniform_scale) {
  Transform<double> t;
  t.translation = RandomVector(rng, -2, 2);
  t.rotation = RandomRotation(rng);
  t.scale = uniform_scale ? Vector3d::Constant(std::uniform_real_distribution<double>(0.5, 2)(rng))
                          : RandomVector(rng, 0.5, 2);
  return t;
}

// The TRS as an explicit 4x4 product T * R * S, built without Transform's own code.
Matrix4d TrsMatrix(const Transform<double>& t) {
  Matrix4d T = Matrix4d::Identity(), R = Matrix4d::Identity(), S = Matrix4d::Identity();
  T.block<3, 1>(0, 3) = t.translation;
  R.block<3, 3>(0, 0) = t.rotation.toRotationMatrix();
  S.diagonal().head<3>() = t.scale;
  return T * R * S;
}

// The same rotation (q and -q are one rotation).
double RotationGap(const Quaterniond& a, const Quaterniond& b) { return AngularDistance(a, b); }

// ---------------------------------------------------------------------------------------------------
// Transform

TEST(TransformResult, PointMapMatchesAffineAndMatrix) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    const Transform<double> t = RandomTrs(rng, /*uniform_scale=*/false);
    const Vector3d p = RandomVector(rng, -3, 3);
    const Vector3d expected = (TrsMatrix(t) * p.homogeneous()).head<3>();
    EXPECT_LT((t * p - expected).norm(), 1e-12);
    EXPECT_LT((t.ToAffine() * p - expected).norm(), 1e-12);
    EXPECT_LT((t.ToMatrix() - TrsMatrix(t)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(t.ToMatrix().row(3), Eigen::RowVector4d(0, 0, 0, 1));
  }
}

TEST(TransformResult, IdentityMapsPointsToThemselves) {
  const Vector3d p(0.3, -2, 5);
  EXPECT_EQ(Transform<double>::Identity() * p, p);
  EXPECT_TRUE(Transform<double>::Identity().ToMatrix().isIdentity(0));
}

TEST(TransformResult, ComposeMatchesMatrixProductWithUniformScale) {
  // Exact when the left factor's scale is uniform; the right one may be non-uniform.
  std::mt19937 rng(2);
  for (int trial = 0; trial < 20; ++trial) {
    const Transform<double> a = RandomTrs(rng, /*uniform_scale=*/true);
    const Transform<double> b = RandomTrs(rng, /*uniform_scale=*/false);
    const Transform<double> ab = a * b;
    EXPECT_LT((ab.ToMatrix() - TrsMatrix(a) * TrsMatrix(b)).cwiseAbs().maxCoeff(), 1e-12);
    const Vector3d p = RandomVector(rng);
    EXPECT_LT((ab * p - a * (b * p)).norm(), 1e-12);
  }
}

TEST(TransformResult, InverseWithUniformScale) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const Transform<double> a = RandomTrs(rng, /*uniform_scale=*/true);
    const Transform<double> inv = a.Inverse();
    EXPECT_LT((inv.ToMatrix() - TrsMatrix(a).inverse()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT(((a * inv).ToMatrix() - Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT(((inv * a).ToMatrix() - Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(TransformResult, NonUniformScaleComposesThroughAffine) {
  // Products of non-uniformly scaled TRS transforms carry shear; their ToAffine() products still give
  // the exact composed map, which is what forward kinematics relies on.
  std::mt19937 rng(4);
  for (int trial = 0; trial < 20; ++trial) {
    const Transform<double> a = RandomTrs(rng, /*uniform_scale=*/false);
    const Transform<double> b = RandomTrs(rng, /*uniform_scale=*/false);
    const Affine3<double> ab = a.ToAffine() * b.ToAffine();
    const Vector3d p = RandomVector(rng);
    EXPECT_LT((ab * p - a * (b * p)).norm(), 1e-12);
    EXPECT_LT((ab.matrix() - (TrsMatrix(a) * TrsMatrix(b)).topRows<3>()).cwiseAbs().maxCoeff(), 1e-12);
    // The inverse of the affine form is the inverse map, even where Transform::Inverse() is not exact.
    EXPECT_LT((a.ToAffine().inverse() * (a * p) - p).norm(), 1e-12);
  }
}

TEST(TransformResult, CastKeepsValues) {
  std::mt19937 rng(5);
  const Transform<double> a = RandomTrs(rng, false);
  const Transform<float> f = a.cast<float>();
  const Transform<double> back = f.cast<double>();
  EXPECT_LT((back.translation - a.translation).norm(), 1e-6);
  EXPECT_LT((back.scale - a.scale).norm(), 1e-6);
  EXPECT_LT((back.rotation.coeffs() - a.rotation.coeffs()).norm(), 1e-6);
}

// ---------------------------------------------------------------------------------------------------
// DecomposeTrs

TEST(DecomposeTrsResult, RoundTripsRandomTrs) {
  std::mt19937 rng(6);
  for (int trial = 0; trial < 50; ++trial) {
    const Transform<double> t = RandomTrs(rng, /*uniform_scale=*/false);
    Transform<double> out;
    ASSERT_TRUE(DecomposeTrs(t.ToAffine(), &out));
    EXPECT_LT((out.translation - t.translation).norm(), 1e-12);
    EXPECT_LT((out.scale - t.scale).norm(), 1e-12);
    EXPECT_LT(RotationGap(out.rotation, t.rotation), 1e-9);
    EXPECT_NEAR(out.rotation.norm(), 1.0, 1e-12);
    EXPECT_LT((out.ToAffine().matrix() - t.ToAffine().matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(DecomposeTrsResult, NegativeDeterminantPutsSignOnX) {
  // A mirror (here along y) cannot be a proper rotation: the sign goes on the x scale and the rotation
  // stays proper, so that recomposing gives back the matrix.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    Affine3<double> m;
    m.linear() = RandomRotation(rng).toRotationMatrix() * Vector3d(1.5, -0.7, 2.0).asDiagonal();
    m.translation() = RandomVector(rng);
    ASSERT_LT(m.linear().determinant(), 0);
    Transform<double> out;
    ASSERT_TRUE(DecomposeTrs(m, &out));
    EXPECT_LT(out.scale.x(), 0);
    EXPECT_GT(out.scale.y(), 0);
    EXPECT_GT(out.scale.z(), 0);
    EXPECT_NEAR(out.rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
    EXPECT_LT((out.ToAffine().matrix() - m.matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(DecomposeTrsValidity, RejectsShear) {
  std::mt19937 rng(8);
  Matrix3d shear = Matrix3d::Identity();
  shear(0, 1) = 0.3;
  Affine3<double> m = Affine3<double>::Identity();
  m.linear() = RandomRotation(rng).toRotationMatrix() * shear;
  Transform<double> out;
  EXPECT_FALSE(DecomposeTrs(m, &out));
  // Shear below the tolerance (float round-off in a file, say) is accepted.
  shear(0, 1) = 1e-8;
  m.linear() = RandomRotation(rng).toRotationMatrix() * shear;
  EXPECT_TRUE(DecomposeTrs(m, &out));
}

TEST(DecomposeTrsValidity, RejectsSingular) {
  Transform<double> out;
  Affine3<double> m = Affine3<double>::Identity();
  m.linear() = Vector3d(1, 0, 1).asDiagonal();  // a zero column
  EXPECT_FALSE(DecomposeTrs(m, &out));
  m.linear() = Matrix3d::Zero();
  EXPECT_FALSE(DecomposeTrs(m, &out));
  // Rank two with no zero column: two equal columns.
  m.linear() = Matrix3d::Identity();
  m.linear().col(2) = m.linear().col(1);
  EXPECT_FALSE(DecomposeTrs(m, &out));
}

TEST(DecomposeTrsValidity, RejectsNonFinite) {
  Transform<double> out;
  Affine3<double> m = Affine3<double>::Identity();
  m.translation().x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(DecomposeTrs(m, &out));
  m = Affine3<double>::Identity();
  m.linear()(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(DecomposeTrs(m, &out));
}

// ---------------------------------------------------------------------------------------------------
// Quaternion helpers

TEST(SlerpResult, ShortPathIgnoresSignOfEitherEnd) {
  std::mt19937 rng(10);
  for (int trial = 0; trial < 20; ++trial) {
    const Quaterniond a = RandomRotation(rng), b = RandomRotation(rng);
    const Quaterniond neg_b(-b.coeffs());
    for (double t : {0.1, 0.5, 0.8}) {
      const Quaterniond s = Slerp(a, b, t);
      EXPECT_LT((s.coeffs() - Slerp(a, neg_b, t).coeffs()).norm(), 1e-12);
      // On the short arc: the rotation travelled from a is t times the (short) angle between a and b.
      EXPECT_NEAR(AngularDistance(a, s), t * AngularDistance(a, b), 1e-9);
      EXPECT_NEAR(AngularDistance(s, b), (1 - t) * AngularDistance(a, b), 1e-9);
    }
  }
}

TEST(SlerpResult, Endpoints) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const Quaterniond a = RandomRotation(rng), b = RandomRotation(rng);
    EXPECT_LT((Slerp(a, b, 0.0).coeffs() - a.coeffs()).norm(), 1e-12);
    EXPECT_LT(RotationGap(Slerp(a, b, 1.0), b), 1e-9);
  }
}

TEST(SlerpResult, ConstantAngularSpeed) {
  const Quaterniond a = AngleAxisToQuaternion(Vector3d(0.2, -0.4, 0.1));
  const Quaterniond b = AngleAxisToQuaternion(Vector3d(-1.0, 0.9, 1.3));
  const double total = AngularDistance(a, b);
  ASSERT_GT(total, 0.5);
  constexpr int kSteps = 10;
  Quaterniond previous = a;
  for (int i = 1; i <= kSteps; ++i) {
    const Quaterniond s = Slerp(a, b, static_cast<double>(i) / kSteps);
    EXPECT_NEAR(s.norm(), 1.0, 1e-12);
    EXPECT_NEAR(AngularDistance(previous, s), total / kSteps, 1e-9) << "step " << i;
    previous = s;
  }
}

TEST(SlerpResult, MidpointOfNinetyDegreesIsFortyFive) {
  const Quaterniond b = AngleAxisToQuaternion(Vector3d(0, 0, kPi / 2));
  const Quaterniond mid = Slerp(Quaterniond::Identity(), b, 0.5);
  EXPECT_LT(RotationGap(mid, AngleAxisToQuaternion(Vector3d(0, 0, kPi / 4))), 1e-12);
}

TEST(SlerpResult, NlerpFallbackNearIdenticalQuaternions) {
  // Identical quaternions: slerp's 1 / sin(angle) would divide by zero; the nlerp branch returns a.
  const Quaterniond a = AngleAxisToQuaternion(Vector3d(0.3, 0.2, -0.5));
  const Quaterniond same = Slerp(a, a, 0.3);
  ASSERT_TRUE(same.coeffs().allFinite());
  EXPECT_LT((same.coeffs() - a.coeffs()).norm(), 1e-12);
  // Nearly identical (inside the nlerp threshold, either sign): still unit, on the arc, and at the
  // right fraction of it up to a third-order error in the angle.
  for (double angle : {1e-9, 1e-5, 1e-3, 0.05}) {
    const Quaterniond b = a * AngleAxisToQuaternion(Vector3d(angle, 0, 0));
    for (const Quaterniond& end : {b, Quaterniond(-b.coeffs())}) {
      const Quaterniond s = Slerp(a, end, 0.25);
      ASSERT_TRUE(s.coeffs().allFinite());
      EXPECT_NEAR(s.norm(), 1.0, 1e-12);
      // nlerp's error in angle is third order: about 0.004 angle^3 at t = 0.25 (5e-7 rad at 0.05).
      EXPECT_NEAR(AngularDistance(a, s), 0.25 * angle, 0.01 * angle * angle * angle + 1e-12) << angle;
    }
  }
}

TEST(QuaternionResult, NlerpIsUnitAndShortPath) {
  const Quaterniond a = AngleAxisToQuaternion(Vector3d(0, 1.0, 0));
  const Quaterniond b = AngleAxisToQuaternion(Vector3d(0, 2.0, 0));
  const Quaterniond s = Nlerp(a, Quaterniond(-b.coeffs()), 0.5);
  EXPECT_NEAR(s.norm(), 1.0, 1e-12);
  // Symmetric weights give the exact angular midpoint, whichever sign b had.
  EXPECT_LT(RotationGap(s, AngleAxisToQuaternion(Vector3d(0, 1.5, 0))), 1e-12);
}

TEST(QuaternionResult, AngleAxisMatchesEigenAndCeres) {
  std::mt19937 rng(12);
  for (int trial = 0; trial < 50; ++trial) {
    const Vector3d axis = RandomVector(rng).normalized();
    const double angle = std::uniform_real_distribution<double>(0.01, kPi - 0.01)(rng);
    const Vector3d aa = axis * angle;
    const Quaterniond q = AngleAxisToQuaternion(aa);
    const Quaterniond eigen(Eigen::AngleAxisd(angle, axis));
    EXPECT_LT((q.coeffs() - eigen.coeffs()).norm(), 1e-12);
    double wxyz[4];
    ceres::AngleAxisToQuaternion(aa.data(), wxyz);
    EXPECT_LT((q.coeffs() - FromCeresOrder(wxyz).coeffs()).norm(), 1e-12);
  }
}

TEST(QuaternionResult, AngleAxisRoundTrip) {
  std::mt19937 rng(13);
  for (int trial = 0; trial < 50; ++trial) {
    const Vector3d axis = RandomVector(rng).normalized();
    const double angle = std::uniform_real_distribution<double>(0.0, kPi - 1e-6)(rng);
    const Vector3d aa = axis * angle;
    const Quaterniond q = AngleAxisToQuaternion(aa);
    EXPECT_LT((QuaternionToAngleAxis(q) - aa).norm(), 1e-10);
    // q and -q are the same rotation and give the same rotation vector.
    EXPECT_LT((QuaternionToAngleAxis(Quaterniond(-q.coeffs())) - aa).norm(), 1e-10);
  }
  // Angles past pi come back as the equivalent rotation with angle 2 pi - angle about -axis.
  const Vector3d big(0, 0, 4.0);
  EXPECT_LT((QuaternionToAngleAxis(AngleAxisToQuaternion(big)) - Vector3d(0, 0, 4.0 - 2 * kPi)).norm(), 1e-12);
}

TEST(QuaternionResult, AngleAxisNearZero) {
  // The small-angle branch: exact identity at zero, first order just above it, no NaN.
  EXPECT_TRUE(AngleAxisToQuaternion(Vector3d(Vector3d::Zero())).coeffs().isApprox(Quaterniond::Identity().coeffs()));
  const Vector3d tiny(1e-14, -2e-14, 3e-14);
  const Quaterniond q = AngleAxisToQuaternion(tiny);
  EXPECT_LT((q.vec() - tiny / 2).norm(), 1e-28);
  EXPECT_EQ(q.w(), 1.0);
  EXPECT_LT((QuaternionToAngleAxis(q) - tiny).norm(), 1e-28);
  EXPECT_EQ(QuaternionToAngleAxis(Quaterniond::Identity()), Vector3d::Zero());
}

TEST(QuaternionResult, CeresOrderAgreesWithCeresRotation) {
  std::mt19937 rng(14);
  for (int trial = 0; trial < 20; ++trial) {
    const Quaterniond q = RandomRotation(rng);
    double wxyz[4];
    ToCeresOrder(q, wxyz);
    EXPECT_EQ(wxyz[0], q.w());
    const Vector3d p = RandomVector(rng, -2, 2);
    Vector3d rotated;
    ceres::QuaternionRotatePoint(wxyz, p.data(), rotated.data());  // takes w, x, y, z
    EXPECT_LT((rotated - q * p).norm(), 1e-12);
    EXPECT_EQ(FromCeresOrder(wxyz).coeffs(), q.coeffs());
    // Ceres' own quaternion -> angle-axis agrees with ours.
    Vector3d aa;
    ceres::QuaternionToAngleAxis(wxyz, aa.data());
    EXPECT_LT((aa - QuaternionToAngleAxis(q)).norm(), 1e-10);
    // x, y, z, w arrays (glTF's order) are Eigen's memory order.
    EXPECT_EQ(FromXyzw(q.coeffs().data()).coeffs(), q.coeffs());
  }
}

TEST(QuaternionResult, AngularDistanceKnownValues) {
  const Quaterniond a = AngleAxisToQuaternion(Vector3d(0.4, 0, 0));
  const Quaterniond b = AngleAxisToQuaternion(Vector3d(1.1, 0, 0));
  EXPECT_NEAR(AngularDistance(a, b), 0.7, 1e-12);
  EXPECT_NEAR(AngularDistance(a, Quaterniond(-b.coeffs())), 0.7, 1e-12);
  // Never more than pi: a 3 pi / 2 turn is a pi / 2 turn the other way.
  EXPECT_NEAR(AngularDistance(Quaterniond::Identity(), AngleAxisToQuaternion(Vector3d(0, 1.5 * kPi, 0))),
              0.5 * kPi, 1e-12);
}

// ---------------------------------------------------------------------------------------------------
// DualQuaternion

TEST(DualQuaternionResult, FromRigidTransformsLikeRotateThenTranslate) {
  std::mt19937 rng(20);
  for (int trial = 0; trial < 20; ++trial) {
    const Quaterniond q = RandomRotation(rng);
    const Vector3d t = RandomVector(rng, -3, 3);
    const DualQuaterniond dq = DualQuaterniond::FromRigid(q, t);
    const Vector3d p = RandomVector(rng, -2, 2);
    EXPECT_LT((dq.TransformPoint(p) - (q * p + t)).norm(), 1e-12);
    EXPECT_LT((dq.Translation() - t).norm(), 1e-12);
    EXPECT_EQ(dq.Rotation().coeffs(), q.coeffs());
    // A unit dual quaternion's parts are orthogonal.
    EXPECT_NEAR(dq.real.coeffs().dot(dq.dual.coeffs()), 0.0, 1e-12);
  }
}

TEST(DualQuaternionResult, NormalizedUndoesScaling) {
  std::mt19937 rng(21);
  const Quaterniond q = RandomRotation(rng);
  const Vector3d t(0.5, -1.0, 2.0);
  DualQuaterniond sum;
  sum.real.coeffs().setZero();
  sum.AddScaled(DualQuaterniond::FromRigid(q, t), 2.5);
  const DualQuaterniond n = sum.Normalized();
  EXPECT_NEAR(n.real.norm(), 1.0, 1e-12);
  EXPECT_LT((n.Translation() - t).norm(), 1e-12);
  const Vector3d p(1, 2, 3);
  EXPECT_LT((n.TransformPoint(p) - (q * p + t)).norm(), 1e-12);
}

TEST(DualQuaternionResult, NormalizedBlendOfSharedRotationAveragesTranslation) {
  // Two motions with one rotation: the normalised blend is that rotation with the weighted mean of the
  // translations (an exact answer DQS should give).
  std::mt19937 rng(22);
  const Quaterniond q = RandomRotation(rng);
  const Vector3d t1(1, 0, 0), t2(0, 2, -1);
  DualQuaterniond sum;
  sum.real.coeffs().setZero();
  sum.AddScaled(DualQuaterniond::FromRigid(q, t1), 0.3).AddScaled(DualQuaterniond::FromRigid(q, t2), 0.5);
  const DualQuaterniond n = sum.Normalized();
  EXPECT_NEAR(n.real.norm(), 1.0, 1e-12);
  EXPECT_NEAR(n.real.coeffs().dot(n.dual.coeffs()), 0.0, 1e-12);
  EXPECT_LT(RotationGap(n.Rotation(), q), 1e-12);
  EXPECT_LT((n.Translation() - (0.3 * t1 + 0.5 * t2) / 0.8).norm(), 1e-12);
}

TEST(DualQuaternionResult, NormalizedBlendIsRigid) {
  // Different rotations: the result is a unit dual quaternion, so it maps points rigidly.
  std::mt19937 rng(23);
  const Quaterniond q1 = RandomRotation(rng);
  Quaterniond q2 = q1 * AngleAxisToQuaternion(Vector3d(0.4, -0.3, 0.2));
  if (q1.dot(q2) < 0) q2.coeffs() = -q2.coeffs();  // align signs as DQS does
  DualQuaterniond sum;
  sum.real.coeffs().setZero();
  sum.AddScaled(DualQuaterniond::FromRigid(q1, RandomVector(rng)), 0.6)
      .AddScaled(DualQuaterniond::FromRigid(q2, RandomVector(rng)), 0.4);
  const DualQuaterniond n = sum.Normalized();
  EXPECT_NEAR(n.real.norm(), 1.0, 1e-12);
  EXPECT_NEAR(n.real.coeffs().dot(n.dual.coeffs()), 0.0, 1e-12);
  const Vector3d a(1, 0, 0), b(0, 1, 2);
  EXPECT_NEAR((n.TransformPoint(a) - n.TransformPoint(b)).norm(), (a - b).norm(), 1e-12);
  // The rotation is between the two, nearer the heavier one.
  EXPECT_LT(AngularDistance(n.Rotation(), q1), AngularDistance(n.Rotation(), q2));
}

}  // namespace
}  // namespace rigsolve
