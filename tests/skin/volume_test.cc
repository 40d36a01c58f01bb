// Mesh volume: boxes and a sphere of known volume, orientation, precision far from the origin, the
// posed-to-rest ratio, and the closed-mesh check's every failure.
#include "rigsolve/skin/volume.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace rigsolve {
namespace {

using Eigen::Vector3d;

// ---------------------------------------------------------------------------------------------------
// Fixtures, all generated here.

struct Mesh {
  Points3d positions;
  std::vector<uint32_t> indices;
};

void AddTriangle(Mesh* m, int a, int b, int c) {
  m->indices.push_back(a);
  m->indices.push_back(b);
  m->indices.push_back(c);
}

// An axis-aligned box, 8 vertices, 12 triangles counter-clockwise seen from outside.
Mesh Box(const Vector3d& lo, const Vector3d& hi) {
  Mesh m;
  m.positions.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    m.positions.row(i) = Eigen::RowVector3d(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    AddTriangle(&m, q[0], q[1], q[2]);
    AddTriangle(&m, q[0], q[2], q[3]);
  }
  return m;
}

// A UV sphere: two poles and `rings` - 1 latitude rings of `segments` vertices, outward winding.
Mesh Sphere(double radius, const Vector3d& centre, int rings, int segments) {
  Mesh m;
  const int n = (rings - 1) * segments + 2;
  m.positions.resize(n, 3);
  auto ring_vertex = [&](int i, int s) { return 2 + (i - 1) * segments + s % segments; };  // i in [1, rings)
  m.positions.row(0) = (centre + Vector3d(0, radius, 0)).transpose();
  m.positions.row(1) = (centre - Vector3d(0, radius, 0)).transpose();
  for (int i = 1; i < rings; ++i) {
    const double phi = M_PI * i / rings;  // from +Y
    for (int s = 0; s < segments; ++s) {
      const double theta = 2 * M_PI * s / segments;
      m.positions.row(ring_vertex(i, s)) =
          (centre + radius * Vector3d(std::sin(phi) * std::cos(theta), std::cos(phi), std::sin(phi) * std::sin(theta)))
              .transpose();
    }
  }
  for (int s = 0; s < segments; ++s) {
    AddTriangle(&m, 0, ring_vertex(1, s + 1), ring_vertex(1, s));
    AddTriangle(&m, 1, ring_vertex(rings - 1, s), ring_vertex(rings - 1, s + 1));
    for (int i = 1; i + 1 < rings; ++i) {
      AddTriangle(&m, ring_vertex(i, s), ring_vertex(i, s + 1), ring_vertex(i + 1, s + 1));
      AddTriangle(&m, ring_vertex(i, s), ring_vertex(i + 1, s + 1), ring_vertex(i + 1, s));
    }
  }
  return m;
}

Mesh Flipped(Mesh m) {
  for (size_t t = 0; t < m.indices.size(); t += 3) std::swap(m.indices[t + 1], m.indices[t + 2]);
  return m;
}

Mesh Union(const Mesh& a, const Mesh& b) {
  Mesh m;
  m.positions.resize(a.positions.rows() + b.positions.rows(), 3);
  m.positions << a.positions, b.positions;
  m.indices = a.indices;
  for (uint32_t i : b.indices) m.indices.push_back(i + static_cast<uint32_t>(a.positions.rows()));
  return m;
}

void ExpectError(const Status& s, StatusCode code, const std::vector<std::string>& parts) {
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), code) << s.ToString();
  for (const std::string& part : parts) {
    EXPECT_NE(s.message().find(part), std::string::npos) << "'" << part << "' not in: " << s.message();
  }
}

// ---------------------------------------------------------------------------------------------------
// Result

TEST(VolumeResult, UnitCubeIsOne) {
  const Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  EXPECT_TRUE(CheckClosedMesh(cube.positions.rows(), cube.indices).ok());
  Result<double> v = ClosedMeshVolume(cube.positions, cube.indices);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_NEAR(*v, 1.0, 1e-15);
  EXPECT_NEAR(SignedVolume(cube.positions, cube.indices), 1.0, 1e-15);
  const Mesh box = Box(Vector3d(-1, 2, 0.5), Vector3d(1, 5, 4.5));
  EXPECT_NEAR(*ClosedMeshVolume(box.positions, box.indices), 2.0 * 3.0 * 4.0, 1e-13);
}

TEST(VolumeResult, SphereIsWithinOnePercent) {
  const double r = 0.7;
  const Mesh sphere = Sphere(r, Vector3d(0.3, -0.2, 1.0), 32, 64);
  Result<double> v = ClosedMeshVolume(sphere.positions, sphere.indices);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  const double exact = 4.0 / 3.0 * M_PI * r * r * r;
  EXPECT_NEAR(*v / exact, 1.0, 0.01);
  EXPECT_LT(*v, exact);  // an inscribed polyhedron
}

TEST(VolumeResult, SignFlipsWithOrientation) {
  const Mesh sphere = Sphere(1.0, Vector3d::Zero(), 16, 32);
  const double outward = *ClosedMeshVolume(sphere.positions, sphere.indices);
  Result<double> inward = ClosedMeshVolume(Flipped(sphere).positions, Flipped(sphere).indices);
  ASSERT_TRUE(inward.ok());
  EXPECT_GT(outward, 0);
  EXPECT_NEAR(*inward, -outward, 1e-14);
}

TEST(VolumeResult, ComponentsAddAndInwardShellsSubtract) {
  const Mesh outer = Box(Vector3d(0, 0, 0), Vector3d(2, 2, 2));
  const Mesh cavity = Flipped(Box(Vector3d(0.5, 0.5, 0.5), Vector3d(1.5, 1.5, 1.5)));
  const Mesh apart = Box(Vector3d(5, 0, 0), Vector3d(6, 1, 1));
  const Mesh hollow = Union(outer, cavity);
  EXPECT_NEAR(*ClosedMeshVolume(hollow.positions, hollow.indices), 8.0 - 1.0, 1e-14);
  const Mesh two = Union(outer, apart);
  EXPECT_NEAR(*ClosedMeshVolume(two.positions, two.indices), 9.0, 1e-14);
}

TEST(VolumeResult, FarFromTheOriginLosesNoDigits) {
  // Without re-centring, the triple products would be ~1e18 and cancel to ~1e2 error.
  const Vector3d offset(1e6, -2e6, 3e6);
  const Mesh cube = Box(offset, offset + Vector3d(1, 1, 1));
  EXPECT_NEAR(*ClosedMeshVolume(cube.positions, cube.indices), 1.0, 1e-9);
  const Mesh sphere = Sphere(0.5, offset, 24, 48);
  const Mesh here = Sphere(0.5, Vector3d::Zero(), 24, 48);
  EXPECT_NEAR(*ClosedMeshVolume(sphere.positions, sphere.indices), *ClosedMeshVolume(here.positions, here.indices),
              1e-9);
}

TEST(VolumeResult, UnusedVerticesDoNotMatter) {
  Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  cube.positions.conservativeResize(9, 3);
  cube.positions.row(8) = Eigen::RowVector3d(100, 100, 100);  // widens the box centre, changes nothing
  EXPECT_NEAR(*ClosedMeshVolume(cube.positions, cube.indices), 1.0, 1e-13);
}

TEST(VolumeResult, RatioOfPosedToRest) {
  const Mesh rest = Sphere(1.0, Vector3d(0, 1, 0), 16, 32);
  Points3d doubled = 2.0 * rest.positions;
  Result<VolumeChange> c = VolumeRatio(rest.positions, doubled, rest.indices);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_NEAR(c->ratio, 8.0, 1e-12);
  EXPECT_NEAR(c->posed_volume, 8.0 * c->rest_volume, 1e-12);

  const Eigen::Matrix3d rotation = Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  Points3d moved = (rest.positions * rotation.transpose()).rowwise() + Eigen::RowVector3d(4, -1, 2);
  Result<VolumeChange> rigid = VolumeRatio(rest.positions, moved, rest.indices);
  ASSERT_TRUE(rigid.ok());
  EXPECT_NEAR(rigid->ratio, 1.0, 1e-12);

  // Squashing a box along y to half loses half the volume.
  const Mesh box = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  Points3d squashed = box.positions;
  squashed.col(1) *= 0.5;
  EXPECT_NEAR(VolumeRatio(box.positions, squashed, box.indices)->ratio, 0.5, 1e-14);
}

// ---------------------------------------------------------------------------------------------------
// Validity

TEST(VolumeValidity, OpenMeshIsRejected) {
  Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  cube.indices.resize(cube.indices.size() - 3);  // drop the last triangle (1, 7, 5)
  const Status s = CheckClosedMesh(cube.positions.rows(), cube.indices);
  ExpectError(s, StatusCode::kFailedPrecondition, {"not closed", "edge (", "only"});
  ExpectError(ClosedMeshVolume(cube.positions, cube.indices).status(), StatusCode::kFailedPrecondition,
              {"not closed"});
}

TEST(VolumeValidity, InconsistentOrientationIsRejected) {
  Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  std::swap(cube.indices[4], cube.indices[5]);  // flip triangle 1
  ExpectError(CheckClosedMesh(cube.positions.rows(), cube.indices), StatusCode::kFailedPrecondition,
              {"not consistently oriented", "same direction", "triangles 0 and 1"});
}

TEST(VolumeValidity, NonManifoldEdgeIsRejected) {
  Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  // A third triangle on edge (0, 3): the diagonal of the first face, to a new vertex.
  cube.positions.conservativeResize(9, 3);
  cube.positions.row(8) = Eigen::RowVector3d(0.5, 0.5, -1);
  AddTriangle(&cube, 0, 3, 8);
  ExpectError(CheckClosedMesh(cube.positions.rows(), cube.indices), StatusCode::kFailedPrecondition,
              {"edge (0, 3)", "3 triangles"});
}

TEST(VolumeValidity, MalformedTrianglesAreRejected) {
  const Mesh cube = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  ExpectError(CheckClosedMesh(8, {}), StatusCode::kInvalidArgument, {"no triangles"});
  ExpectError(CheckClosedMesh(-1, cube.indices), StatusCode::kInvalidArgument, {"negative"});
  std::vector<uint32_t> ragged(cube.indices.begin(), cube.indices.begin() + 10);
  ExpectError(CheckClosedMesh(8, ragged), StatusCode::kInvalidArgument, {"10", "multiple of 3"});
  std::vector<uint32_t> past = cube.indices;
  past[13] = 8;
  ExpectError(CheckClosedMesh(8, past), StatusCode::kOutOfRange, {"triangle 4", "index 8", "8 vertices"});
  std::vector<uint32_t> repeated = cube.indices;
  repeated[7] = repeated[6];
  ExpectError(CheckClosedMesh(8, repeated), StatusCode::kInvalidArgument, {"triangle 2", "repeats"});
  Points3d nan = cube.positions;
  nan(5, 0) = std::numeric_limits<double>::quiet_NaN();
  ExpectError(ClosedMeshVolume(nan, cube.indices).status(), StatusCode::kInvalidArgument, {"vertex 5", "finite"});
  EXPECT_EQ(SignedVolume(Points3d(0, 3), {}), 0.0);
}

TEST(VolumeValidity, RatioNeedsMatchingMeshesAndARestVolume) {
  const Mesh box = Box(Vector3d(0, 0, 0), Vector3d(1, 1, 1));
  const Points3d fewer = box.positions.topRows(7);
  ExpectError(VolumeRatio(box.positions, fewer, box.indices).status(), StatusCode::kInvalidArgument,
              {"8 vertices", "7"});
  Points3d nan = box.positions;
  nan(2, 2) = std::numeric_limits<double>::quiet_NaN();
  ExpectError(VolumeRatio(box.positions, nan, box.indices).status(), StatusCode::kInvalidArgument,
              {"posed mesh", "vertex 2"});
  ExpectError(VolumeRatio(nan, box.positions, box.indices).status(), StatusCode::kInvalidArgument,
              {"rest mesh", "vertex 2"});
  // A flat, double-sided triangle is closed but holds no volume.
  Mesh flat;
  flat.positions.resize(3, 3);
  flat.positions << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  AddTriangle(&flat, 0, 1, 2);
  AddTriangle(&flat, 0, 2, 1);
  ASSERT_TRUE(CheckClosedMesh(3, flat.indices).ok());
  ExpectError(VolumeRatio(flat.positions, flat.positions, flat.indices).status(), StatusCode::kInvalidArgument,
              {"rest mesh volume", "zero"});
}

}  // namespace
}  // namespace rigsolve
