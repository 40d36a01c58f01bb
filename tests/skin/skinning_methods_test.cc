// The property battery for every skinning method (LBS, DQS, CoR, blended), float and double: identity,
// rigidity, rigid equivariance, partition of unity, Jet derivatives against central finite differences
// (pose and weights; DQS around a sign flip and near antipodal blends), then the classic artefacts
// measured: the candy wrapper under a 180° twist and the bulge of a 90° bend, and scaled glTF joints.
#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <functional>

#include "common/test_rigs.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/cor.h"
#include "rigsolve/skin/dqs.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skinning_job.h"
#include "rigsolve/skin/vertex_transform.h"
#include "rigsolve/skin/volume.h"

namespace rigsolve {
namespace {

using Eigen::Vector3d;
using testing::kPi;
using testing::RandomRigid;
using testing::RandomRotation;
using testing::RandomVector;

constexpr SkinningMethod kMethods[] = {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor, SkinningMethod::kBlend};

// One vertex's affine map under `method` with scalar T (weights W), from T skinning matrices.
template <typename T, typename W>
Affine3<T> VertexMap(SkinningMethod method, const std::vector<Affine3<T>>& skinning, const uint16_t* idx, const W* w,
                     int k, const Vector3<T>& center) {
  std::vector<JointRigidStretch<T>> split;
  for (const auto& m : skinning) split.push_back(SplitRigidStretch<T>(m));
  switch (method) {
    case SkinningMethod::kLbs: return LbsVertexTransform<T, W>(skinning, idx, w, k);
    case SkinningMethod::kDqs: return DqsVertexTransform<T, W>(split, idx, w, k);
    case SkinningMethod::kCor: return CorVertexTransform<T, W>(skinning, split, idx, w, k, center);
    case SkinningMethod::kBlend: {
      Affine3<T> m;
      m.matrix() = LbsVertexTransform<T, W>(skinning, idx, w, k).matrix() * T(0.3) +
                   DqsVertexTransform<T, W>(split, idx, w, k).matrix() * T(0.7);
      return m;
    }
  }
  return Affine3<T>::Identity();
}

template <typename T>
std::vector<Affine3<T>> Cast(const std::vector<Affine3<double>>& m) {
  std::vector<Affine3<T>> out;
  for (const auto& a : m) out.push_back(a.template cast<T>());
  return out;
}

// Random influences: 4 distinct joints of 6, positive weights summing to one.
struct Influences {
  uint16_t idx[4];
  float w[4];
};
Influences RandomInfluences(std::mt19937& rng) {
  Influences in;
  std::vector<uint16_t> joints = {0, 1, 2, 3, 4, 5};
  std::shuffle(joints.begin(), joints.end(), rng);
  std::uniform_real_distribution<float> u(0.05f, 1.0f);
  float sum = 0;
  for (int i = 0; i < 4; ++i) { in.idx[i] = joints[i]; in.w[i] = u(rng); sum += in.w[i]; }
  for (float& x : in.w) x /= sum;
  return in;
}

// Rigid skinning matrices that stay within ~100° of each other (DQS and CoR blends are well defined).
std::vector<Affine3<double>> RandomNearbyRigid(std::mt19937& rng, int n) {
  const Transform<double> base = RandomRigid(rng);
  std::vector<Affine3<double>> out;
  for (int i = 0; i < n; ++i) {
    Transform<double> t = base;
    t.rotation = AngleAxisToQuaternion<double>(RandomVector(rng, -0.9, 0.9)) * base.rotation;
    t.translation += RandomVector(rng, -0.5, 0.5);
    out.push_back(t.ToAffine());
  }
  return out;
}

template <typename T>
// Weights are float (as stored in glTF): their sum is one only to ~1e-7, which bounds double results too.
double Tolerance() { return std::is_same_v<T, float> ? 2e-5 : 5e-7; }

template <typename T>
void CheckBattery(SkinningMethod method) {
  SCOPED_TRACE(SkinningMethodName(method));
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const Influences in = RandomInfluences(rng);
    const Vector3d p = RandomVector(rng, -1, 1), n = RandomVector(rng, -1, 1).normalized(), c = RandomVector(rng, -1, 1);
    const Vector3<T> pt = p.cast<T>(), nt = n.cast<T>(), ct = c.cast<T>();
    // Identity pose gives the rest vertex and normal.
    const std::vector<Affine3<T>> identity(6, Affine3<T>::Identity());
    Affine3<T> m = VertexMap<T, float>(method, identity, in.idx, in.w, 4, ct);
    EXPECT_LT((ApplyPoint(m, pt) - pt).norm(), Tolerance<T>());
    EXPECT_LT((ApplyNormal(m, nt) - nt).norm(), Tolerance<T>());
    // Partition of unity: every joint moved by the same matrix moves the vertex by it (rigid or scaled).
    for (bool scaled : {false, true}) {
      Transform<double> g = RandomRigid(rng);
      if (scaled) g.scale = RandomVector(rng, 0.5, 1.5);
      const Affine3<double> ga = g.ToAffine();
      m = VertexMap<T, float>(method, Cast<T>(std::vector<Affine3<double>>(6, ga)), in.idx, in.w, 4, ct);
      EXPECT_LT((ApplyPoint(m, pt).template cast<double>() - ga * p).norm(), 10 * Tolerance<T>()) << "scaled " << scaled;
    }
    // A single rigid bone moves the vertex rigidly, whatever indices sit in the zero-weight slots.
    const std::vector<Affine3<double>> random = RandomNearbyRigid(rng, 6);
    const Influences one = {{in.idx[0], in.idx[1], in.idx[2], in.idx[3]}, {1, 0, 0, 0}};
    m = VertexMap<T, float>(method, Cast<T>(random), one.idx, one.w, 4, ct);
    EXPECT_LT((ApplyPoint(m, pt).template cast<double>() - random[one.idx[0]] * p).norm(), 10 * Tolerance<T>());
    EXPECT_LT((ApplyNormal(m, nt).template cast<double>() - random[one.idx[0]].linear() * n).norm(), 10 * Tolerance<T>());
    // Rigid equivariance: a global rigid motion G of all joints moves the result by G.
    const Affine3<double> g = RandomRigid(rng).ToAffine();
    std::vector<Affine3<double>> moved;
    for (const auto& a : random) moved.push_back(g * a);
    const Affine3<T> m0 = VertexMap<T, float>(method, Cast<T>(random), in.idx, in.w, 4, ct);
    const Affine3<T> m1 = VertexMap<T, float>(method, Cast<T>(moved), in.idx, in.w, 4, ct);
    EXPECT_LT((ApplyPoint(m1, pt).template cast<double>() - g * ApplyPoint(m0, pt).template cast<double>()).norm(), 10 * Tolerance<T>());
    EXPECT_LT((ApplyNormal(m1, nt).template cast<double>() - g.linear() * ApplyNormal(m0, nt).template cast<double>()).norm(),
              10 * Tolerance<T>());
  }
}

TEST(SkinningMethodsResult, PropertyBatteryDouble) {
  for (SkinningMethod m : kMethods) CheckBattery<double>(m);
}
TEST(SkinningMethodsResult, PropertyBatteryFloat) {
  for (SkinningMethod m : kMethods) CheckBattery<float>(m);
}

// Jacobians. Parameters: per joint a rotation vector and a translation (6 per joint, 3 joints), applied
// on top of fixed random rigid bases; or the 3 weights of the vertex.
constexpr int kJoints = 3, kPoseParams = 6 * kJoints;
using PoseJet = ceres::Jet<double, kPoseParams>;

template <typename T>
std::vector<Affine3<T>> PoseSkinning(const std::vector<Transform<double>>& base, const T* x) {
  std::vector<Affine3<T>> out;
  for (int j = 0; j < kJoints; ++j) {
    Transform<T> t = base[j].cast<T>();
    t.rotation = AngleAxisToQuaternion<T>(Vector3<T>(x[6 * j], x[6 * j + 1], x[6 * j + 2])) * t.rotation;
    t.translation += Vector3<T>(x[6 * j + 3], x[6 * j + 4], x[6 * j + 5]);
    out.push_back(t.ToAffine());
  }
  return out;
}

// Central differences of f: R^n -> R^6 (position and normal) at x, against the Jet derivative.
template <int N>
void ExpectJacobian(const std::function<Eigen::Matrix<ceres::Jet<double, N>, 6, 1>(const ceres::Jet<double, N>*)>& jet_f,
                    const std::function<Eigen::Matrix<double, 6, 1>(const double*)>& f, std::vector<double> x,
                    double tolerance, const std::string& what) {
  SCOPED_TRACE(what);
  std::vector<ceres::Jet<double, N>> xj(N);
  for (int i = 0; i < N; ++i) xj[i] = ceres::Jet<double, N>(x[i], i);
  const auto yj = jet_f(xj.data());
  const auto y = f(x.data());
  for (int r = 0; r < 6; ++r) EXPECT_NEAR(yj[r].a, y[r], 1e-12);
  const double h = 1e-6;
  for (int i = 0; i < N; ++i) {
    std::vector<double> xp = x, xm = x;
    xp[i] += h;
    xm[i] -= h;
    const Eigen::Matrix<double, 6, 1> fd = (f(xp.data()) - f(xm.data())) / (2 * h);
    for (int r = 0; r < 6; ++r) EXPECT_NEAR(yj[r].v[i], fd[r], tolerance * (1 + std::abs(fd[r]))) << "param " << i << " row " << r;
  }
}

template <typename T, typename W>
Eigen::Matrix<T, 6, 1> PointAndNormal(SkinningMethod method, const std::vector<Affine3<T>>& skinning, const uint16_t* idx,
                                      const W* w, int k) {
  const Vector3<T> p(T(0.3), T(-0.2), T(0.5)), n = Vector3<T>(T(0.2), T(1), T(-0.4)).normalized(), c(T(0.1), T(0.1), T(0.2));
  const Affine3<T> m = VertexMap<T, W>(method, skinning, idx, w, k, c);
  Eigen::Matrix<T, 6, 1> out;
  out << ApplyPoint(m, p), ApplyNormal(m, n);
  return out;
}

std::vector<Transform<double>> JacobianBases(std::mt19937& rng, double spread) {
  const Transform<double> base = RandomRigid(rng);
  std::vector<Transform<double>> out;
  for (int j = 0; j < kJoints; ++j) {
    Transform<double> t = base;
    t.rotation = AngleAxisToQuaternion<double>(RandomVector(rng, -spread, spread)) * base.rotation;
    t.translation += RandomVector(rng, -0.5, 0.5);
    out.push_back(t);
  }
  return out;
}

void CheckPoseJacobian(SkinningMethod method, const std::vector<Transform<double>>& bases, std::vector<double> x,
                       const std::string& what) {
  const uint16_t idx[3] = {0, 1, 2};
  const float w[3] = {0.5f, 0.3f, 0.2f};
  ExpectJacobian<kPoseParams>(
      [&](const PoseJet* xj) { return PointAndNormal<PoseJet, float>(method, PoseSkinning<PoseJet>(bases, xj), idx, w, 3); },
      [&](const double* xd) { return PointAndNormal<double, float>(method, PoseSkinning<double>(bases, xd), idx, w, 3); }, x,
      1e-6, std::string(SkinningMethodName(method)) + " " + what);
}

TEST(SkinningMethodsJacobian, PoseParameters) {
  std::mt19937 rng(11);
  for (SkinningMethod method : kMethods) {
    const auto bases = JacobianBases(rng, 0.8);
    std::vector<double> x(kPoseParams);
    for (double& v : x) v = std::uniform_real_distribution<double>(-0.3, 0.3)(rng);
    CheckPoseJacobian(method, bases, x, "random");
    CheckPoseJacobian(method, bases, std::vector<double>(kPoseParams, 0.0), "zero rotation vectors");
  }
}

// Joint 1 rotated ~172° or ~188° from the pivot (joint 0): the quaternion dot is just above or just below
// zero, on either side of DQS's sign flip; the derivative must be right on both sides.
TEST(SkinningMethodsJacobian, DqsAroundSignFlipAndNearAntipodal) {
  for (double angle : {kPi - 0.15, kPi + 0.15, kPi - 0.01}) {
    std::vector<Transform<double>> bases(kJoints);
    bases[1].rotation = AngleAxisToQuaternion<double>(Vector3d(0, 0, angle));
    bases[2].rotation = AngleAxisToQuaternion<double>(Vector3d(0.2, 0, 0));
    for (SkinningMethod method : {SkinningMethod::kDqs, SkinningMethod::kCor}) {
      CheckPoseJacobian(method, bases, std::vector<double>(kPoseParams, 0.0), "angle " + std::to_string(angle));
    }
    // The blend stays finite and unit even for an exactly antipodal pair.
    std::vector<Affine3<double>> skinning = {Affine3<double>::Identity(), bases[1].ToAffine(), bases[2].ToAffine()};
    const uint16_t idx[3] = {0, 1, 2};
    const float w[3] = {0.5f, 0.5f, 0.0f};
    const auto y = PointAndNormal<double, float>(SkinningMethod::kDqs, skinning, idx, w, 3);
    EXPECT_TRUE(y.allFinite());
    EXPECT_NEAR(y.tail<3>().norm(), 1.0, 1e-12);
  }
}

TEST(SkinningMethodsJacobian, Weights) {
  using WJet = ceres::Jet<double, 3>;
  std::mt19937 rng(5);
  for (SkinningMethod method : kMethods) {
    const auto bases = JacobianBases(rng, 0.8);
    std::vector<double> x0(kPoseParams, 0.1);
    const auto skinning = PoseSkinning<double>(bases, x0.data());
    std::vector<Affine3<WJet>> skinning_jet;
    for (const auto& m : skinning) skinning_jet.push_back(m.cast<WJet>());
    const uint16_t idx[3] = {0, 1, 2};
    // Includes a zero weight: its derivative must not vanish (a weight fitter starts from zeros).
    for (std::vector<double> w : {std::vector<double>{0.5, 0.3, 0.2}, std::vector<double>{0.7, 0.3, 0.0}}) {
      ExpectJacobian<3>([&](const WJet* wj) { return PointAndNormal<WJet, WJet>(method, skinning_jet, idx, wj, 3); },
                        [&](const double* wd) { return PointAndNormal<double, double>(method, skinning, idx, wd, 3); }, w,
                        1e-6, std::string(SkinningMethodName(method)) + " weights");
    }
  }
}

// ---------------------------------------------------------------------------------------------------
// Artefacts on a two-bone tube (joint at y = 1).

// Joints 0, 1, 2 at y = 0, 1, 2: the tube follows joint 0 below y = 0.8, joint 1 above y = 1.2, and
// blends between them with a smoothstep (50/50 at the joint, y = 1).
SkinWeights ElbowWeights(const Points3d& rest) {
  SkinWeights w = SkinWeights::Zeros(static_cast<int>(rest.rows()), 2);
  for (int v = 0; v < rest.rows(); ++v) {
    const double s = std::clamp((rest(v, 1) - 0.8) / 0.4, 0.0, 1.0);
    w.joint(v, 0) = 0;
    w.joint(v, 1) = 1;
    w.weight(v, 1) = static_cast<float>(s * s * (3 - 2 * s));
    w.weight(v, 0) = 1.0f - w.weight(v, 1);
  }
  return w;
}

struct TwoBoneTube {
  Skeleton skeleton = testing::Chain(2, 1.0);
  testing::Tube tube = testing::MakeTube(2.0, 0.25, 81, 32, true);
  SkinWeights weights = ElbowWeights(tube.positions);
};

Points3d Skin(const TwoBoneTube& t, SkinningMethod method, const Pose& pose, const Points3d* centers = nullptr) {
  const auto skinning = testing::SkinningFor(t.skeleton, pose);
  SkinMeshInput in;
  in.method = method;
  in.skinning = skinning;
  in.rest = &t.tube.positions;
  in.weights = &t.weights;
  in.centers = centers;
  Points3d out, normals;
  const Status s = SkinMesh(in, &out, &normals);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return out;
}

// Area of ring r (a polygon of `segments` vertices) projected onto the plane normal to `axis`.
double RingArea(const Points3d& p, int ring, int segments, const Vector3d& axis) {
  Vector3d twice_area = Vector3d::Zero();
  const Vector3d o = p.row(ring * segments);
  for (int s = 1; s + 1 < segments; ++s) {
    twice_area += (Vector3d(p.row(ring * segments + s)) - o).cross(Vector3d(p.row(ring * segments + s + 1)) - o);
  }
  return std::abs(0.5 * twice_area.dot(axis));
}

TEST(SkinningMethodsResult, CandyWrapperUnder180DegreeTwist) {
  TwoBoneTube t;
  Result<Points3d> centers = ComputeRotationCenters(t.tube.positions, t.tube.triangles, t.weights);
  ASSERT_TRUE(centers.ok()) << centers.status().ToString();
  Pose pose = RestPose(t.skeleton);
  pose.local[1].rotation = AngleAxisToQuaternion<double>(Vector3d(0, kPi, 0));  // twist about the bone
  const int joint_ring = 40;                                                     // y = 1, weights 50/50
  const double rest_area = RingArea(t.tube.positions, joint_ring, 32, Vector3d::UnitY());
  const double lbs = RingArea(Skin(t, SkinningMethod::kLbs, pose), joint_ring, 32, Vector3d::UnitY()) / rest_area;
  const double dqs = RingArea(Skin(t, SkinningMethod::kDqs, pose), joint_ring, 32, Vector3d::UnitY()) / rest_area;
  const double cor = RingArea(Skin(t, SkinningMethod::kCor, pose, &*centers), joint_ring, 32, Vector3d::UnitY()) / rest_area;
  std::cout << "joint cross-section / rest under a 180° twist: LBS " << lbs << ", DQS " << dqs << ", CoR " << cor << "\n";
  EXPECT_LT(lbs, 0.2);
  EXPECT_NEAR(dqs, 1.0, 0.05);
  EXPECT_NEAR(cor, 1.0, 0.05);
}

// Distance from each vertex to the bent tube's ideal axis (bone 0 along +y to the joint, then bone 1
// rotated), minus the radius: positive is bulge. The largest over the joint region is reported.
double MaxBulge(const Points3d& p, const Vector3d& joint, const Vector3d& dir1, double radius) {
  double bulge = -1e9;
  for (int v = 0; v < p.rows(); ++v) {
    const Vector3d x = p.row(v);
    const double d0 = (x - Vector3d(0, std::clamp(x.y(), 0.0, joint.y()), 0)).norm();
    const double s = std::clamp((x - joint).dot(dir1), 0.0, 1.0);
    const double d1 = (x - (joint + s * dir1)).norm();
    if ((x - joint).norm() < 0.6) bulge = std::max(bulge, std::min(d0, d1) - radius);
  }
  return bulge;
}

TEST(SkinningMethodsResult, BulgeUnder90DegreeBend) {
  TwoBoneTube t;
  Result<Points3d> centers = ComputeRotationCenters(t.tube.positions, t.tube.triangles, t.weights);
  ASSERT_TRUE(centers.ok());
  Pose pose = RestPose(t.skeleton);
  pose.local[1].rotation = AngleAxisToQuaternion<double>(Vector3d(0, 0, kPi / 2));
  const Vector3d joint(0, 1, 0), dir1(-1, 0, 0);  // +y rotated 90° about z
  const double dqs = MaxBulge(Skin(t, SkinningMethod::kDqs, pose), joint, dir1, 0.25);
  const double cor = MaxBulge(Skin(t, SkinningMethod::kCor, pose, &*centers), joint, dir1, 0.25);
  const double lbs = MaxBulge(Skin(t, SkinningMethod::kLbs, pose), joint, dir1, 0.25);
  std::cout << "max bulge beyond the radius under a 90° bend: LBS " << lbs << ", DQS " << dqs << ", CoR " << cor << "\n";
  EXPECT_GT(dqs, 0.0);
  EXPECT_LT(cor, dqs);
}

// Volume of the closed (capped) tube: LBS collapses it under a twist; DQS and CoR keep it.
TEST(SkinningMethodsResult, VolumeUnderTwistAndBend) {
  TwoBoneTube t;
  Result<Points3d> centers = ComputeRotationCenters(t.tube.positions, t.tube.triangles, t.weights);
  ASSERT_TRUE(centers.ok());
  for (const auto& [name, rotation] : {std::pair<const char*, Vector3d>{"twist 180", Vector3d(0, kPi, 0)},
                                       std::pair<const char*, Vector3d>{"bend 90", Vector3d(0, 0, kPi / 2)}}) {
    Pose pose = RestPose(t.skeleton);
    pose.local[1].rotation = AngleAxisToQuaternion<double>(rotation);
    double ratio[3];
    int i = 0;
    for (SkinningMethod m : {SkinningMethod::kLbs, SkinningMethod::kDqs, SkinningMethod::kCor}) {
      Result<VolumeChange> c = VolumeRatio(t.tube.positions, Skin(t, m, pose, &*centers), t.tube.triangles);
      ASSERT_TRUE(c.ok()) << c.status().ToString();
      ratio[i++] = c->ratio;
    }
    std::cout << name << ": volume / rest: LBS " << ratio[0] << ", DQS " << ratio[1] << ", CoR " << ratio[2] << "\n";
    EXPECT_LT(ratio[0], ratio[1]) << name;
    EXPECT_NEAR(ratio[1], 1.0, 0.03) << name;
    EXPECT_NEAR(ratio[2], 1.0, 0.03) << name;
  }
}

TEST(SkinningMethodsResult, RotationCentersAndCache) {
  TwoBoneTube t;
  RotationCenterCache cache;
  Result<const Points3d*> a = cache.Get(t.tube.positions, t.tube.triangles, t.weights);
  ASSERT_TRUE(a.ok());
  Result<const Points3d*> b = cache.Get(t.tube.positions, t.tube.triangles, t.weights);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(*a, *b);
  EXPECT_EQ(cache.size(), 1);
  const Points3d& c = **a;
  for (int v = 0; v < c.rows(); ++v) {
    const bool single = t.weights.weight(v, 0) == 1.0f || t.weights.weight(v, 1) == 1.0f ||
                        t.weights.weight(v, 0) == 0.0f || t.weights.weight(v, 1) == 0.0f;
    if (single) {
      EXPECT_EQ(c.row(v), t.tube.positions.row(v)) << "vertex " << v;  // rigid vertices keep their own position
    } else {
      // The tube is symmetric about its axis: blended vertices rotate about a point on the axis.
      EXPECT_LT(std::hypot(c(v, 0), c(v, 2)), 0.02) << "vertex " << v;
      EXPECT_NEAR(c(v, 1), t.tube.positions(v, 1), 0.5);
    }
  }
  SkinWeights other = t.weights;
  other.weight(100, 0) = 0.25f;
  other.weight(100, 1) = 0.75f;
  ASSERT_TRUE(cache.Get(t.tube.positions, t.tube.triangles, other).ok());
  EXPECT_EQ(cache.size(), 2);
}

TEST(SkinningMethodsValidity, SkinMeshAndCentersRejectBadInput) {
  TwoBoneTube t;
  const auto skinning = testing::SkinningFor(t.skeleton, RestPose(t.skeleton));
  Points3d out, normals;
  SkinMeshInput in;
  in.skinning = skinning;
  EXPECT_EQ(SkinMesh(in, &out, &normals).code(), StatusCode::kInvalidArgument);  // no rest / weights
  in.rest = &t.tube.positions;
  in.weights = &t.weights;
  in.method = SkinningMethod::kCor;
  EXPECT_NE(SkinMesh(in, &out, &normals).message().find("centres"), std::string::npos);
  in.method = SkinningMethod::kBlend;
  std::vector<float> blend(t.tube.positions.rows(), 1.5f);
  in.blend = blend;
  EXPECT_NE(SkinMesh(in, &out, &normals).message().find("outside [0, 1]"), std::string::npos);
  in.blend = {};
  Points3d short_rest = t.tube.positions.topRows(10);
  in.rest = &short_rest;
  EXPECT_NE(SkinMesh(in, &out, &normals).message().find("weight rows"), std::string::npos);

  std::vector<uint32_t> bad = {0, 1, 99999};
  EXPECT_EQ(ComputeRotationCenters(t.tube.positions, bad, t.weights).status().code(), StatusCode::kOutOfRange);
  std::vector<uint32_t> not_triples = {0, 1};
  EXPECT_EQ(ComputeRotationCenters(t.tube.positions, not_triples, t.weights).status().code(), StatusCode::kInvalidArgument);
  RotationCenterOptions options;
  options.sigma = 0;
  EXPECT_EQ(ComputeRotationCenters(t.tube.positions, t.tube.triangles, t.weights, options).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_FALSE(ParseSkinningMethod("linear").ok());
  for (SkinningMethod m : kMethods) EXPECT_EQ(*ParseSkinningMethod(SkinningMethodName(m)), m);
}

// glTF joints with scale (non-rigid skinning matrices): wherever all of a vertex's influences share one
// skinning matrix, DQS must coincide with LBS.
TEST(SkinningMethodsResult, DqsEqualsLbsOnScaledJointsWhereInfluencesAgree) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    Transform<double> t = RandomRigid(rng);
    t.scale = RandomVector(rng, 0.3, 2.0);
    const Affine3<double> shared = Affine3<double>(t.ToAffine() * Transform<double>{Vector3d::Zero(), RandomRotation(rng), Vector3d::Ones()}.ToAffine());
    const std::vector<Affine3<double>> skinning(3, shared);  // non-uniform scale after a rotation: shear-free, non-TRS order
    const uint16_t idx[3] = {0, 1, 2};
    const float w[3] = {0.2f, 0.5f, 0.3f};
    const Vector3d p = RandomVector(rng, -1, 1);
    // Float weights sum to one only to ~1e-7, which scales the blended stretch by as much.
    EXPECT_LT((ApplyPoint(VertexMap<double, float>(SkinningMethod::kDqs, skinning, idx, w, 3, p), p) - shared * p).norm(), 1e-6);
  }
  const std::filesystem::path root = RIGSOLVE_GLTF_SAMPLES;
  if (!std::filesystem::exists(root / "CesiumMan")) GTEST_SKIP() << "glTF samples not found at " << root;
  for (const char* file : {"RiggedSimple/glTF-Binary/RiggedSimple.glb", "RiggedFigure/glTF-Binary/RiggedFigure.glb",
                           "CesiumMan/glTF-Binary/CesiumMan.glb"}) {
    SCOPED_TRACE(file);
    Result<GltfDocument> doc = ReadGltf((root / file).string());
    ASSERT_TRUE(doc.ok());
    const Skeleton& s = doc->skins[0].skeleton;
    const MeshPrimitive& prim = doc->meshes[0].primitives[0];
    SkinWeights w = prim.weights;
    w.Normalize();
    for (double time : {0.0, 0.5, 1.0, 1.7}) {
      Pose pose = RestPose(s);
      SampleAnimation(doc->animations[0], s, time, &pose);
      const auto skinning = testing::SkinningFor(s, pose);
      SkinMeshInput in;
      in.skinning = skinning;
      in.rest = &prim.positions;
      in.weights = &w;
      Points3d lbs, dqs, normals;
      ASSERT_TRUE(SkinMesh(in, &lbs, &normals).ok());
      in.method = SkinningMethod::kDqs;
      ASSERT_TRUE(SkinMesh(in, &dqs, &normals).ok());
      const double diag = (lbs.colwise().maxCoeff() - lbs.colwise().minCoeff()).norm();
      int checked = 0;
      for (int v = 0; v < w.num_vertices(); ++v) {
        bool agree = true;
        for (int i = 0; i < w.influences; ++i) {
          if (w.weight(v, i) > 0 && !skinning[w.joint(v, i)].matrix().isApprox(skinning[w.joint(v, 0)].matrix(), 1e-12)) agree = false;
        }
        if (!agree) continue;
        ++checked;
        EXPECT_LT((lbs.row(v) - dqs.row(v)).norm(), 1e-6 * diag) << "vertex " << v << " t " << time;
      }
      EXPECT_GT(checked, 0);
    }
  }
}

// The sample animations keep every frame's rotations in one hemisphere (SkinningPalette::one_hemisphere(),
// and so direct_rigid_blend(): the float kernels' direct rigid blend), and that path's DQS on the sample meshes matches the double
// templates (SkinMesh) to float precision.
TEST(SkinningMethodsResult, SampleAnimationsTakeTheDirectRigidBlend) {
  const std::filesystem::path root = RIGSOLVE_GLTF_SAMPLES;
  if (!std::filesystem::exists(root / "CesiumMan")) GTEST_SKIP() << "glTF samples not found at " << root;
  for (const char* file : {"SimpleSkin/glTF/SimpleSkin.gltf", "RiggedSimple/glTF-Binary/RiggedSimple.glb",
                           "RiggedFigure/glTF-Binary/RiggedFigure.glb", "CesiumMan/glTF-Binary/CesiumMan.glb"}) {
    SCOPED_TRACE(file);
    Result<GltfDocument> doc = ReadGltf((root / file).string());
    ASSERT_TRUE(doc.ok());
    const Skeleton& s = doc->skins[0].skeleton;
    const MeshPrimitive& prim = doc->meshes[0].primitives[0];
    SkinWeights w = prim.weights;
    w.Normalize();
    const int nv = w.num_vertices();
    std::vector<float> rest(3 * static_cast<size_t>(nv)), out(rest.size());
    for (int v = 0; v < nv; ++v) {
      for (int c = 0; c < 3; ++c) rest[3 * v + c] = static_cast<float>(prim.positions(v, c));
    }
    SkinningPaletteF palette(s.num_joints());
    const Animation& anim = doc->animations[0];
    const int frames = 48;
    double smallest_dot = 1;  // over every pair of joints' stored rotations and every frame
    for (int f = 0; f <= frames; ++f) {
      const double time = anim.StartTime() + (anim.EndTime() - anim.StartTime()) * f / frames;
      Pose pose = RestPose(s);
      SampleAnimation(anim, s, time, &pose);
      const auto skinning = testing::SkinningFor(s, pose);
      ASSERT_TRUE(palette.Update(skinning).ok());
      EXPECT_TRUE(palette.one_hemisphere()) << "t " << time;
      for (int a = 0; a < s.num_joints(); ++a) {
        for (int b = a + 1; b < s.num_joints(); ++b) {
          const float* qa = palette.rigid_data() + a * SkinningPaletteF::kRigidEntry + SkinningPaletteF::kRigidRealOffset;
          const float* qb = palette.rigid_data() + b * SkinningPaletteF::kRigidEntry + SkinningPaletteF::kRigidRealOffset;
          smallest_dot = std::min(smallest_dot, double(qa[0]) * qb[0] + double(qa[1]) * qb[1] +
                                                    double(qa[2]) * qb[2] + double(qa[3]) * qb[3]);
        }
      }
      EXPECT_TRUE(palette.direct_rigid_blend()) << "t " << time;
      SkinningJobF job;
      job.method = SkinningMethod::kDqs;
      job.influences = w.influences;
      job.palette = &palette;
      job.end = static_cast<size_t>(nv);
      job.in_positions = Vec3Stream<const float>::Packed(rest.data(), nv);
      job.out_positions = Vec3Stream<float>::Packed(out.data(), nv);
      job.joint_indices = {w.joints.data(), static_cast<size_t>(nv), w.influences * sizeof(uint16_t)};
      job.joint_weights = {w.weights.data(), static_cast<size_t>(nv), w.influences * sizeof(float)};
      ASSERT_TRUE(job.Run().ok()) << job.Validate().ToString();
      SkinMeshInput in;
      in.skinning = skinning;
      in.rest = &prim.positions;
      in.weights = &w;
      in.method = SkinningMethod::kDqs;
      Points3d dqs, normals;
      ASSERT_TRUE(SkinMesh(in, &dqs, &normals).ok());
      const double diag = (dqs.colwise().maxCoeff() - dqs.colwise().minCoeff()).norm();
      double worst = 0;
      for (int v = 0; v < nv; ++v) {
        worst = std::max(worst, (Eigen::Vector3d(out[3 * v], out[3 * v + 1], out[3 * v + 2]) - dqs.row(v).transpose()).norm());
      }
      EXPECT_LT(worst, 1e-5 * diag) << "t " << time;
    }
    std::printf("%s: %d joints, smallest dot product of two joints' rotations over %d frames %.3f\n", file,
                s.num_joints(), frames + 1, smallest_dot);
  }
}

}  // namespace
}  // namespace rigsolve
