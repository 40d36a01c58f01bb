#include "rigsolve/skin/volume.h"

#include <cassert>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <unordered_map>

namespace rigsolve {
namespace {

std::string EdgeName(uint32_t a, uint32_t b) {
  return "edge (" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

// How an undirected edge (lo, hi) is used: counts per direction and the first two triangles seen.
struct EdgeUse {
  int forward = 0;   // as lo -> hi
  int backward = 0;  // as hi -> lo
  int64_t first = -1, second = -1;
};

Status CheckFinite(const Points3d& positions) {
  for (Eigen::Index v = 0; v < positions.rows(); ++v) {
    if (!positions.row(v).allFinite()) {
      return InvalidArgument("vertex " + std::to_string(v) + ": position is not finite");
    }
  }
  return Status::Ok();
}

}  // namespace

Status CheckClosedMesh(int64_t num_vertices, std::span<const uint32_t> triangles) {
  if (num_vertices < 0) return InvalidArgument("vertex count " + std::to_string(num_vertices) + " is negative");
  if (triangles.empty()) return InvalidArgument("mesh has no triangles");
  if (triangles.size() % 3 != 0) {
    return InvalidArgument("triangle index count " + std::to_string(triangles.size()) + " is not a multiple of 3");
  }
  const int64_t num_triangles = static_cast<int64_t>(triangles.size() / 3);
  std::unordered_map<uint64_t, EdgeUse> edges;
  edges.reserve(triangles.size());
  for (int64_t t = 0; t < num_triangles; ++t) {
    const uint32_t* tri = &triangles[3 * t];
    for (int c = 0; c < 3; ++c) {
      if (tri[c] >= num_vertices) {
        return OutOfRange("triangle " + std::to_string(t) + ": vertex index " + std::to_string(tri[c]) +
                          " is past the mesh's " + std::to_string(num_vertices) + " vertices");
      }
    }
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[2] == tri[0]) {
      return InvalidArgument("triangle " + std::to_string(t) + " repeats a vertex (" + std::to_string(tri[0]) + ", " +
                             std::to_string(tri[1]) + ", " + std::to_string(tri[2]) + ")");
    }
    for (int c = 0; c < 3; ++c) {
      const uint32_t a = tri[c], b = tri[(c + 1) % 3];
      const uint32_t lo = std::min(a, b), hi = std::max(a, b);
      EdgeUse& e = edges[(static_cast<uint64_t>(lo) << 32) | hi];
      (a < b ? e.forward : e.backward) += 1;
      if (e.first < 0) {
        e.first = t;
      } else if (e.second < 0) {
        e.second = t;
      }
    }
  }
  // Report the problem that appears first in triangle order, so the message does not depend on hashing.
  const EdgeUse* worst = nullptr;
  uint64_t worst_key = 0;
  for (const auto& [key, e] : edges) {
    if (e.forward == 1 && e.backward == 1) continue;
    if (worst == nullptr || e.first < worst->first || (e.first == worst->first && key < worst_key)) {
      worst = &e;
      worst_key = key;
    }
  }
  if (worst == nullptr) return Status::Ok();
  const uint32_t lo = static_cast<uint32_t>(worst_key >> 32), hi = static_cast<uint32_t>(worst_key);
  const int uses = worst->forward + worst->backward;
  const std::string where = EdgeName(lo, hi);
  if (uses == 1) {
    return Status(StatusCode::kFailedPrecondition,
                  "mesh is not closed: " + where + " belongs to triangle " + std::to_string(worst->first) +
                      " only (a hole or a border)");
  }
  if (uses > 2) {
    return Status(StatusCode::kFailedPrecondition,
                  "mesh is not closed: " + where + " belongs to " + std::to_string(uses) + " triangles (" +
                      std::to_string(worst->first) + ", " + std::to_string(worst->second) +
                      ", ...); a closed surface shares each edge between two");
  }
  return Status(StatusCode::kFailedPrecondition,
                "mesh is not consistently oriented: triangles " + std::to_string(worst->first) + " and " +
                    std::to_string(worst->second) + " both use " + where + " in the same direction");
}

double SignedVolume(const Points3d& positions, std::span<const uint32_t> triangles) {
  if (positions.rows() == 0 || triangles.size() < 3) return 0;
  // About the box centre: the sum is translation invariant for a closed mesh, and small coordinates
  // keep the triple products from cancelling digits away.
  const Eigen::RowVector3d centre = 0.5 * (positions.colwise().minCoeff() + positions.colwise().maxCoeff());
  double sum = 0, compensation = 0;  // Neumaier
  for (size_t i = 0; i + 2 < triangles.size(); i += 3) {
    assert(triangles[i] < positions.rows() && triangles[i + 1] < positions.rows() &&
           triangles[i + 2] < positions.rows());
    const Eigen::Vector3d a = (positions.row(triangles[i]) - centre).transpose();
    const Eigen::Vector3d b = (positions.row(triangles[i + 1]) - centre).transpose();
    const Eigen::Vector3d c = (positions.row(triangles[i + 2]) - centre).transpose();
    const double term = a.dot(b.cross(c));
    const double t = sum + term;
    compensation += std::abs(sum) >= std::abs(term) ? (sum - t) + term : (term - t) + sum;
    sum = t;
  }
  return (sum + compensation) / 6.0;
}

Result<double> ClosedMeshVolume(const Points3d& positions, std::span<const uint32_t> triangles) {
  RIGSOLVE_RETURN_IF_ERROR(CheckClosedMesh(positions.rows(), triangles));
  RIGSOLVE_RETURN_IF_ERROR(CheckFinite(positions));
  return SignedVolume(positions, triangles);
}

Result<VolumeChange> VolumeRatio(const Points3d& rest_positions, const Points3d& posed_positions,
                                 std::span<const uint32_t> triangles) {
  if (rest_positions.rows() != posed_positions.rows()) {
    return InvalidArgument("rest mesh has " + std::to_string(rest_positions.rows()) + " vertices, posed mesh " +
                           std::to_string(posed_positions.rows()));
  }
  Result<double> rest = ClosedMeshVolume(rest_positions, triangles);
  if (!rest.ok()) return rest.status().WithContext("rest mesh");
  Result<double> posed = ClosedMeshVolume(posed_positions, triangles);
  if (!posed.ok()) return posed.status().WithContext("posed mesh");
  const double diagonal = (rest_positions.colwise().maxCoeff() - rest_positions.colwise().minCoeff()).norm();
  if (!(std::abs(*rest) > 1e-12 * diagonal * diagonal * diagonal)) {
    char volume[32];
    std::snprintf(volume, sizeof(volume), "%g", *rest);
    return InvalidArgument(std::string("rest mesh volume is ") + volume + ", too close to zero for a ratio (a flat mesh?)");
  }
  VolumeChange change;
  change.rest_volume = *rest;
  change.posed_volume = *posed;
  change.ratio = *posed / *rest;
  return change;
}

}  // namespace rigsolve
