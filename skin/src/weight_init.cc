#include "rigsolve/skin/weight_init.h"

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <unordered_map>
#include <utility>

namespace rigsolve {
namespace {

using Eigen::Vector3d;

// Joints whose distances agree within this relative tolerance share a vertex's heat equally.
constexpr double kTieTolerance = 1e-4;
// Below this fraction of the bounding box diagonal a distance counts as zero (blend's ε, heat's d floor).
constexpr double kBlendEpsilon = 1e-9;
constexpr double kHeatDistanceFloor = 1e-6;
// Vertices closer than this fraction of the diagonal are welded for the heat solve (glTF duplicates
// vertices along UV and normal seams; without welding heat would not cross a seam and the two sides
// would get different weights, tearing the skin open when posed).
constexpr double kWeldTolerance = 1e-7;
// A triangle is degenerate when twice its area is below this times its longest edge squared.
constexpr double kDegenerateArea = 1e-12;

std::string FormatDouble(double x) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%g", x);
  return buffer;
}

// (Built by appending: g++ 12 gives a false -Wrestrict warning on `"literal" + std::string`.)
std::string FormatPoint(const Vector3d& p) {
  std::string s = "(";
  s += FormatDouble(p.x());
  s += ", ";
  s += FormatDouble(p.y());
  s += ", ";
  s += FormatDouble(p.z());
  s += ")";
  return s;
}

// Distance from p to segment s, and the closest point on it.
double PointSegmentDistance(const Vector3d& p, const BoneSegment& s, Vector3d* closest) {
  const Vector3d d = s.end - s.start;
  const double length2 = d.squaredNorm();
  const double t = length2 > 0 ? std::clamp((p - s.start).dot(d) / length2, 0.0, 1.0) : 0.0;
  const Vector3d q = s.start + t * d;
  if (closest != nullptr) *closest = q;
  return (p - q).norm();
}

double BoxDiagonal(const Points3d& p) {
  return (p.colwise().maxCoeff() - p.colwise().minCoeff()).norm();
}

// The k largest (joint, weight) pairs of each vertex, largest first; ties keep the earlier insertion.
class TopKAccumulator {
 public:
  TopKAccumulator(int num_vertices, int k)
      : k_(k), joints_(static_cast<size_t>(num_vertices) * k, 0), weights_(static_cast<size_t>(num_vertices) * k, 0.0) {}

  void Add(int v, int joint, double w) {
    if (!(w > 0)) return;
    double* ws = &weights_[static_cast<size_t>(v) * k_];
    uint16_t* js = &joints_[static_cast<size_t>(v) * k_];
    if (w <= ws[k_ - 1]) return;
    int i = k_ - 1;
    while (i > 0 && ws[i - 1] < w) {
      ws[i] = ws[i - 1];
      js[i] = js[i - 1];
      --i;
    }
    ws[i] = w;
    js[i] = static_cast<uint16_t>(joint);
  }

  void Clear(int v) {
    std::fill_n(&weights_[static_cast<size_t>(v) * k_], k_, 0.0);
    std::fill_n(&joints_[static_cast<size_t>(v) * k_], k_, uint16_t{0});
  }

  bool Empty(int v) const { return !(weights_[static_cast<size_t>(v) * k_] > 0); }

  // Normalises each row, drops weights below min_weight and renormalises. Rows that are empty stay zero.
  SkinWeights Finish(double min_weight) const {
    const int n = static_cast<int>(weights_.size() / k_);
    SkinWeights out = SkinWeights::Zeros(n, k_);
    for (int v = 0; v < n; ++v) {
      const double* ws = &weights_[static_cast<size_t>(v) * k_];
      const uint16_t* js = &joints_[static_cast<size_t>(v) * k_];
      double sum = 0;
      for (int i = 0; i < k_; ++i) sum += ws[i];
      if (!(sum > 0)) continue;
      // Slot 0 holds at least 1 / k of the sum, above any allowed min_weight, so a row never empties.
      double kept = 0;
      for (int i = 0; i < k_; ++i) {
        if (ws[i] / sum >= min_weight) kept += ws[i];
      }
      for (int i = 0; i < k_; ++i) {
        if (!(ws[i] > 0) || ws[i] / sum < min_weight) continue;
        out.joint(v, i) = js[i];
        out.weight(v, i) = static_cast<float>(ws[i] / kept);
      }
    }
    return out;
  }

 private:
  int k_;
  std::vector<uint16_t> joints_;
  std::vector<double> weights_;
};

// An axis-aligned box tree over triangles, for "does this segment cross the mesh" queries.
class TriangleBvh {
 public:
  // `triangles` are index triples into `points`; only `ids` (non-degenerate triangles) are added.
  TriangleBvh(const std::vector<Vector3d>& points, const std::vector<std::array<int, 3>>& triangles,
              std::vector<int> ids, double padding)
      : points_(points), triangles_(triangles), ids_(std::move(ids)), padding_(padding) {
    if (ids_.empty()) return;
    centroids_.resize(triangles_.size());
    for (int t : ids_) {
      const auto& tri = triangles_[t];
      centroids_[t] = (points_[tri[0]] + points_[tri[1]] + points_[tri[2]]) / 3.0;
    }
    nodes_.reserve(2 * ids_.size() / kLeafSize + 2);
    nodes_.push_back({});
    Build(0, 0, static_cast<int>(ids_.size()));
  }

  // Whether the segment from -> to crosses a triangle that does not have `skip_vertex` as a corner.
  // Hits within a relative 1e-6 of `from` (coincident vertices) or at `to` itself do not count.
  bool SegmentBlocked(const Vector3d& from, const Vector3d& to, int skip_vertex) const {
    if (nodes_.empty()) return false;
    const Vector3d d = to - from;
    int stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& node = nodes_[stack[--top]];
      if (!SegmentHitsBox(from, d, node.box)) continue;
      if (node.count > 0) {
        for (int i = node.first; i < node.first + node.count; ++i) {
          const auto& tri = triangles_[ids_[i]];
          if (tri[0] == skip_vertex || tri[1] == skip_vertex || tri[2] == skip_vertex) continue;
          if (SegmentHitsTriangle(from, d, points_[tri[0]], points_[tri[1]], points_[tri[2]])) return true;
        }
      } else {
        stack[top++] = node.first;
        stack[top++] = node.first + 1;
      }
    }
    return false;
  }

 private:
  static constexpr int kLeafSize = 4;

  struct Node {
    Eigen::AlignedBox3d box;
    int first = 0;  // leaf: first entry in ids_; interior: index of the left child (right is first + 1)
    int count = 0;  // leaf: number of triangles; interior: 0
  };

  void Build(int node, int begin, int end) {
    Eigen::AlignedBox3d box, centre_box;
    for (int i = begin; i < end; ++i) {
      const auto& tri = triangles_[ids_[i]];
      for (int c = 0; c < 3; ++c) box.extend(points_[tri[c]]);
      centre_box.extend(centroids_[ids_[i]]);
    }
    box.min().array() -= padding_;
    box.max().array() += padding_;
    nodes_[node].box = box;
    if (end - begin <= kLeafSize) {
      nodes_[node].first = begin;
      nodes_[node].count = end - begin;
      return;
    }
    int axis = 0;
    centre_box.sizes().maxCoeff(&axis);
    const int mid = (begin + end) / 2;
    std::nth_element(ids_.begin() + begin, ids_.begin() + mid, ids_.begin() + end,
                     [&](int a, int b) { return centroids_[a][axis] < centroids_[b][axis]; });
    const int left = static_cast<int>(nodes_.size());
    nodes_.push_back({});
    nodes_.push_back({});
    nodes_[node].first = left;
    nodes_[node].count = 0;
    Build(left, begin, mid);
    Build(left + 1, mid, end);
  }

  static bool SegmentHitsBox(const Vector3d& o, const Vector3d& d, const Eigen::AlignedBox3d& b) {
    double t0 = 0, t1 = 1;
    for (int k = 0; k < 3; ++k) {
      if (d[k] == 0) {
        if (o[k] < b.min()[k] || o[k] > b.max()[k]) return false;
        continue;
      }
      double ta = (b.min()[k] - o[k]) / d[k];
      double tb = (b.max()[k] - o[k]) / d[k];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) return false;
    }
    return true;
  }

  // Möller–Trumbore, segment o + t d for t in (1e-6, 1 - 1e-9), barycentric bounds padded by 1e-9 so a
  // segment through a shared edge is not missed by both triangles.
  static bool SegmentHitsTriangle(const Vector3d& o, const Vector3d& d, const Vector3d& a, const Vector3d& b,
                                  const Vector3d& c) {
    constexpr double kBary = 1e-9;
    const Vector3d e1 = b - a, e2 = c - a;
    const Vector3d p = d.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) <= 1e-14 * e1.norm() * e2.norm() * d.norm()) return false;  // parallel
    const double inv = 1.0 / det;
    const Vector3d s = o - a;
    const double u = s.dot(p) * inv;
    if (u < -kBary || u > 1 + kBary) return false;
    const Vector3d q = s.cross(e1);
    const double v = d.dot(q) * inv;
    if (v < -kBary || u + v > 1 + kBary) return false;
    const double t = e2.dot(q) * inv;
    return t > 1e-6 && t < 1 - 1e-9;
  }

  const std::vector<Vector3d>& points_;
  const std::vector<std::array<int, 3>>& triangles_;
  std::vector<int> ids_;
  double padding_;
  std::vector<Vector3d> centroids_;
  std::vector<Node> nodes_;
};

// Maps every vertex to the first vertex within `tolerance` of it (itself when none), through a hash grid
// of cells `tolerance` wide. Returns the number of distinct representatives; rep[v] indexes them densely.
int WeldVertices(const Points3d& positions, double tolerance, std::vector<int>* rep, std::vector<Vector3d>* welded) {
  const int n = static_cast<int>(positions.rows());
  rep->assign(n, -1);
  welded->clear();
  if (!(tolerance > 0)) {
    for (int v = 0; v < n; ++v) {
      (*rep)[v] = v;
      welded->push_back(positions.row(v).transpose());
    }
    return n;
  }
  const Vector3d origin = positions.colwise().minCoeff().transpose();
  auto cell_of = [&](const Vector3d& p) {
    const Eigen::Array3d c = ((p - origin) / tolerance).array().floor();
    return std::array<int64_t, 3>{static_cast<int64_t>(c[0]), static_cast<int64_t>(c[1]), static_cast<int64_t>(c[2])};
  };
  auto key_of = [](const std::array<int64_t, 3>& c) {
    return static_cast<uint64_t>(c[0]) * 73856093u ^ static_cast<uint64_t>(c[1]) * 19349663u ^
           static_cast<uint64_t>(c[2]) * 83492791u;
  };
  std::unordered_multimap<uint64_t, int> grid;  // cell key -> welded vertex
  grid.reserve(n);
  for (int v = 0; v < n; ++v) {
    const Vector3d p = positions.row(v).transpose();
    const std::array<int64_t, 3> c = cell_of(p);
    int found = -1;
    for (int dx = -1; dx <= 1 && found < 0; ++dx) {
      for (int dy = -1; dy <= 1 && found < 0; ++dy) {
        for (int dz = -1; dz <= 1 && found < 0; ++dz) {
          auto range = grid.equal_range(key_of({c[0] + dx, c[1] + dy, c[2] + dz}));
          for (auto it = range.first; it != range.second; ++it) {
            if (((*welded)[it->second] - p).norm() <= tolerance) {
              found = it->second;
              break;
            }
          }
        }
      }
    }
    if (found < 0) {
      found = static_cast<int>(welded->size());
      welded->push_back(p);
      grid.emplace(key_of(c), found);
    }
    (*rep)[v] = found;
  }
  return static_cast<int>(welded->size());
}

int FindRoot(std::vector<int>& parent, int x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}

// Per vertex: the joints of its nearest bones (ties split equally) and that distance.
struct NearestBones {
  std::vector<int> start;       // n + 1 offsets into joint/share
  std::vector<int> joint;
  std::vector<double> share;
  std::vector<double> distance;  // -1 where no bone is visible
};

class BoneDistances {
 public:
  BoneDistances(const std::vector<BoneSegment>& bones) : bones_(bones), dist_(bones.size()), closest_(bones.size()),
                                                          order_(bones.size()) {}

  // Fills distances and closest points from p, and the bone order by distance (ties: lower bone first).
  void Compute(const Vector3d& p) {
    for (size_t b = 0; b < bones_.size(); ++b) dist_[b] = PointSegmentDistance(p, bones_[b], &closest_[b]);
    std::iota(order_.begin(), order_.end(), 0);
    std::sort(order_.begin(), order_.end(),
              [&](int a, int b) { return dist_[a] < dist_[b] || (dist_[a] == dist_[b] && a < b); });
  }

  // Appends to *out the joints of the nearest bones that `visible` accepts (ties within kTieTolerance
  // split equally); returns their distance, or -1 when none is visible.
  template <typename Visible>
  double NearestVisible(const Visible& visible, NearestBones* out) {
    const size_t first = out->joint.size();
    double nearest = -1;
    for (int b : order_) {
      if (nearest >= 0 && dist_[b] > nearest * (1 + kTieTolerance)) break;
      if (!visible(closest_[b])) continue;
      if (nearest < 0) nearest = dist_[b];
      const int j = bones_[b].joint;
      if (std::find(out->joint.begin() + first, out->joint.end(), j) == out->joint.end()) out->joint.push_back(j);
    }
    const size_t count = out->joint.size() - first;
    out->share.resize(out->joint.size(), count > 0 ? 1.0 / static_cast<double>(count) : 0.0);
    return nearest;
  }

  int NearestJoint() const { return bones_[order_[0]].joint; }

 private:
  const std::vector<BoneSegment>& bones_;
  std::vector<double> dist_;
  std::vector<Vector3d> closest_;
  std::vector<int> order_;
};

SkinWeights NearestWeights(const std::vector<BoneSegment>& bones, const Points3d& positions,
                           const WeightInitOptions& options) {
  const int n = static_cast<int>(positions.rows());
  TopKAccumulator acc(n, options.max_influences);
  for (int v = 0; v < n; ++v) {
    const Vector3d p = positions.row(v).transpose();
    double best = std::numeric_limits<double>::infinity();
    int joint = bones.front().joint;
    for (const BoneSegment& b : bones) {  // in joint order, so a tie keeps the lower joint
      const double d = PointSegmentDistance(p, b, nullptr);
      if (d < best) {
        best = d;
        joint = b.joint;
      }
    }
    acc.Add(v, joint, 1.0);
  }
  return acc.Finish(options.min_weight);
}

SkinWeights BlendWeights(const Skeleton& skeleton, const std::vector<BoneSegment>& bones, const Points3d& positions,
                         const WeightInitOptions& options) {
  const int n = static_cast<int>(positions.rows());
  const double epsilon = kBlendEpsilon * BoxDiagonal(positions);
  std::vector<int> joints;
  for (const BoneSegment& b : bones) {
    if (joints.empty() || joints.back() != b.joint) joints.push_back(b.joint);
  }
  std::vector<double> joint_distance(skeleton.num_joints());
  TopKAccumulator acc(n, options.max_influences);
  for (int v = 0; v < n; ++v) {
    const Vector3d p = positions.row(v).transpose();
    for (int j : joints) joint_distance[j] = std::numeric_limits<double>::infinity();
    double nearest = std::numeric_limits<double>::infinity();
    for (const BoneSegment& b : bones) {
      const double d = PointSegmentDistance(p, b, nullptr);
      joint_distance[b.joint] = std::min(joint_distance[b.joint], d);
      nearest = std::min(nearest, d);
    }
    // Relative to the nearest bone, so the largest weight is 1 and nothing overflows.
    for (int j : joints) {
      acc.Add(v, j, std::pow((nearest + epsilon) / (joint_distance[j] + epsilon), options.blend_power));
    }
  }
  return acc.Finish(options.min_weight);
}

// The welded surface the heat equation lives on.
struct Surface {
  std::vector<int> rep;                       // input vertex -> welded vertex
  std::vector<Vector3d> points;               // welded vertices, model space
  std::vector<std::array<int, 3>> triangles;  // in welded indices
  std::vector<int> good;                      // non-degenerate triangles
  std::vector<double> mass;                   // lumped (barycentric) vertex areas
  std::vector<Eigen::Triplet<double>> stiffness;  // −L, the cotangent stiffness matrix
  std::vector<int> component;                 // per welded vertex, -1 where isolated (in no good triangle)
  int num_components = 0;
  int num_degenerate = 0;
};

Surface BuildSurface(const Points3d& positions, std::span<const uint32_t> triangles, double diagonal) {
  Surface s;
  const int n = WeldVertices(positions, kWeldTolerance * diagonal, &s.rep, &s.points);
  const int num_triangles = static_cast<int>(triangles.size() / 3);
  s.triangles.resize(num_triangles);
  s.mass.assign(n, 0.0);
  s.stiffness.reserve(static_cast<size_t>(num_triangles) * 12 + n);
  std::vector<int> parent(n);  // union-find over good triangles
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<char> isolated(n, 1);
  for (int t = 0; t < num_triangles; ++t) {
    auto& tri = s.triangles[t];
    for (int c = 0; c < 3; ++c) tri[c] = s.rep[triangles[3 * t + c]];
    const Vector3d& a = s.points[tri[0]];
    const Vector3d& b = s.points[tri[1]];
    const Vector3d& c = s.points[tri[2]];
    const double twice_area = (b - a).cross(c - a).norm();
    const double longest2 = std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[2] == tri[0] || !(twice_area > kDegenerateArea * longest2)) {
      ++s.num_degenerate;
      continue;
    }
    s.good.push_back(t);
    for (int k = 0; k < 3; ++k) {
      const int o = tri[k], i = tri[(k + 1) % 3], j = tri[(k + 2) % 3];
      const Vector3d u = s.points[i] - s.points[o], w = s.points[j] - s.points[o];
      const double half_cot = 0.5 * u.dot(w) / twice_area;  // |u × w| is twice the area at every corner
      s.stiffness.emplace_back(i, j, -half_cot);
      s.stiffness.emplace_back(j, i, -half_cot);
      s.stiffness.emplace_back(i, i, half_cot);
      s.stiffness.emplace_back(j, j, half_cot);
      s.mass[o] += twice_area / 6.0;
      isolated[o] = 0;
    }
    const int root = FindRoot(parent, tri[0]);
    parent[FindRoot(parent, tri[1])] = root;
    parent[FindRoot(parent, tri[2])] = root;
  }
  // Dense component ids.
  s.component.assign(n, -1);
  std::vector<int> id_of_root(n, -1);
  for (int v = 0; v < n; ++v) {
    if (isolated[v]) continue;
    int& id = id_of_root[FindRoot(parent, v)];
    if (id < 0) id = s.num_components++;
    s.component[v] = id;
  }
  return s;
}

// The heat sources of every welded vertex: its nearest bones that `visible(v, closest_point)` accepts.
template <typename Visible>
NearestBones FindNearestBones(const std::vector<BoneSegment>& bones, const std::vector<Vector3d>& points,
                              const Visible& visible, std::vector<int>* nearest_joint) {
  const int n = static_cast<int>(points.size());
  BoneDistances distances(bones);
  NearestBones nearest;
  nearest.start.assign(n + 1, 0);
  nearest.distance.assign(n, -1);
  nearest_joint->resize(n);
  for (int v = 0; v < n; ++v) {
    distances.Compute(points[v]);
    (*nearest_joint)[v] = distances.NearestJoint();
    nearest.distance[v] = distances.NearestVisible([&](const Vector3d& q) { return visible(v, q); }, &nearest);
    nearest.start[v + 1] = static_cast<int>(nearest.joint.size());
  }
  return nearest;
}

SkinWeights HeatWeights(const Skeleton& skeleton, const std::vector<BoneSegment>& bones, const Points3d& positions,
                        std::span<const uint32_t> triangles, const WeightInitOptions& options,
                        WeightInitSummary* summary) {
  const int num_input = static_cast<int>(positions.rows());
  const double diagonal = BoxDiagonal(positions);
  Surface surface = BuildSurface(positions, triangles, diagonal);
  const int n = static_cast<int>(surface.points.size());
  summary->num_welded_vertices = num_input - n;
  summary->num_degenerate_triangles = surface.num_degenerate;
  summary->num_components = surface.num_components;

  // Heat sources: the nearest visible bones, or the nearest bones in a component that sees none (there
  // −L + MH would be singular).
  std::vector<int> nearest_joint;  // ignoring visibility: every fallback uses it
  NearestBones sources;
  std::vector<char> unseen(n, 0);
  const auto anything = [](int, const Vector3d&) { return true; };
  if (options.heat_visibility) {
    const TriangleBvh bvh(surface.points, surface.triangles, surface.good, 1e-9 * diagonal);
    sources = FindNearestBones(
        bones, surface.points, [&](int v, const Vector3d& q) { return !bvh.SegmentBlocked(surface.points[v], q, v); },
        &nearest_joint);
    std::vector<char> component_sees(surface.num_components, 0);
    for (int v = 0; v < n; ++v) {
      if (surface.component[v] >= 0 && sources.distance[v] >= 0) component_sees[surface.component[v]] = 1;
    }
    for (char sees : component_sees) summary->num_components_without_visible_bone += !sees;
    if (summary->num_components_without_visible_bone > 0) {
      const NearestBones plain = FindNearestBones(bones, surface.points, anything, &nearest_joint);
      NearestBones merged;
      merged.start.assign(n + 1, 0);
      merged.distance.assign(n, -1);
      for (int v = 0; v < n; ++v) {
        const int c = surface.component[v];
        const NearestBones& from = c >= 0 && !component_sees[c] ? plain : sources;
        for (int i = from.start[v]; i < from.start[v + 1]; ++i) {
          merged.joint.push_back(from.joint[i]);
          merged.share.push_back(from.share[i]);
        }
        merged.distance[v] = from.distance[v];
        merged.start[v + 1] = static_cast<int>(merged.joint.size());
      }
      sources = std::move(merged);
    }
    for (int v = 0; v < n; ++v) unseen[v] = surface.component[v] >= 0 && sources.distance[v] < 0;
  } else {
    sources = FindNearestBones(bones, surface.points, anything, &nearest_joint);
  }

  // A = −L + M H (an isolated vertex: the identity row); b_j = M H p_j (isolated: its nearest bone).
  const double floor = kHeatDistanceFloor * diagonal;
  std::vector<double> mh(n, 0.0);
  std::vector<Eigen::Triplet<double>>& entries = surface.stiffness;
  for (int v = 0; v < n; ++v) {
    if (surface.component[v] < 0) {
      entries.emplace_back(v, v, 1.0);
    } else if (sources.distance[v] >= 0) {
      const double d = std::max(sources.distance[v], floor);
      mh[v] = surface.mass[v] * options.heat_constant / (d * d);
      entries.emplace_back(v, v, mh[v]);
    }
  }
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(entries.begin(), entries.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt;
  ldlt.compute(a);
  const bool factored = ldlt.info() == Eigen::Success;

  TopKAccumulator acc(n, options.max_influences);
  std::vector<char> failed(n, factored ? 0 : 1);
  if (factored) {
    std::vector<std::vector<std::pair<int, double>>> rhs(skeleton.num_joints());  // sparse b_j
    for (int v = 0; v < n; ++v) {
      if (surface.component[v] < 0) {
        rhs[nearest_joint[v]].emplace_back(v, 1.0);
        continue;
      }
      for (int i = sources.start[v]; i < sources.start[v + 1]; ++i) {
        rhs[sources.joint[i]].emplace_back(v, mh[v] * sources.share[i]);
      }
    }
    Eigen::VectorXd b(n), x(n);
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      if (rhs[j].empty()) continue;  // no vertex is nearest to j: its heat is zero everywhere
      b.setZero();
      for (const auto& [v, value] : rhs[j]) b[v] = value;
      x = ldlt.solve(b);
      for (int v = 0; v < n; ++v) {
        if (!std::isfinite(x[v])) {
          failed[v] = 1;
        } else {
          acc.Add(v, j, x[v]);  // negative values (obtuse triangles) are dropped here
        }
      }
    }
  }
  std::vector<char> fallback(n, 0);
  for (int v = 0; v < n; ++v) {
    if (failed[v] || acc.Empty(v)) {
      acc.Clear(v);
      acc.Add(v, nearest_joint[v], 1.0);
      fallback[v] = 1;
    }
    fallback[v] |= surface.component[v] < 0;
  }
  const SkinWeights welded = acc.Finish(options.min_weight);

  // Every input vertex takes its welded vertex's weights.
  const int k = options.max_influences;
  SkinWeights out = SkinWeights::Zeros(num_input, k);
  for (int v = 0; v < num_input; ++v) {
    const int r = surface.rep[v];
    summary->num_vertices_without_visible_bone += unseen[r];
    summary->num_fallback_vertices += fallback[r];
    for (int i = 0; i < k; ++i) {
      out.joint(v, i) = welded.joint(r, i);
      out.weight(v, i) = welded.weight(r, i);
    }
  }
  return out;
}

}  // namespace

const char* WeightInitMethodName(WeightInitMethod method) {
  switch (method) {
    case WeightInitMethod::kNearest: return "nearest";
    case WeightInitMethod::kBlend: return "blend";
    case WeightInitMethod::kHeat: return "heat";
  }
  return "unknown";
}

Result<WeightInitMethod> ParseWeightInitMethod(const std::string& name) {
  for (WeightInitMethod m : {WeightInitMethod::kNearest, WeightInitMethod::kBlend, WeightInitMethod::kHeat}) {
    if (name == WeightInitMethodName(m)) return m;
  }
  return InvalidArgument("unknown weight initialisation method '" + name + "'; expected nearest, blend or heat");
}

Status WeightInitOptions::Validate() const {
  if (method != WeightInitMethod::kNearest && method != WeightInitMethod::kBlend &&
      method != WeightInitMethod::kHeat) {
    return InvalidArgument("method " + std::to_string(static_cast<int>(method)) + " is not a WeightInitMethod");
  }
  if (max_influences < 1 || max_influences > 8) {
    return InvalidArgument("max_influences is " + std::to_string(max_influences) + "; expected 1 to 8");
  }
  if (!std::isfinite(leaf_bone_fraction) || leaf_bone_fraction < 0 || leaf_bone_fraction > 10) {
    return InvalidArgument("leaf_bone_fraction is " + FormatDouble(leaf_bone_fraction) + "; expected 0 to 10");
  }
  if (!(min_weight >= 0 && min_weight <= 0.1)) {
    return InvalidArgument("min_weight is " + FormatDouble(min_weight) + "; expected 0 to 0.1");
  }
  if (!(blend_power > 0 && blend_power <= 64)) {
    return InvalidArgument("blend_power is " + FormatDouble(blend_power) + "; expected more than 0, at most 64");
  }
  if (!std::isfinite(heat_constant) || !(heat_constant > 0)) {
    return InvalidArgument("heat_constant is " + FormatDouble(heat_constant) + "; expected a positive number");
  }
  return Status::Ok();
}

Result<std::vector<uint8_t>> JointMask(int num_joints, std::span<const int> joints) {
  if (num_joints < 0) return InvalidArgument("num_joints is " + std::to_string(num_joints));
  std::vector<uint8_t> mask(num_joints, 0);
  for (size_t i = 0; i < joints.size(); ++i) {
    if (joints[i] < 0 || joints[i] >= num_joints) {
      return OutOfRange("joint " + std::to_string(joints[i]) + " (entry " + std::to_string(i) +
                        ") is not one of the skeleton's " + std::to_string(num_joints) + " joints");
    }
    mask[joints[i]] = 1;
  }
  return mask;
}

Result<std::vector<BoneSegment>> BindBoneSegments(const Skeleton& skeleton, std::span<const uint8_t> joint_mask,
                                                  double leaf_bone_fraction) {
  const int n = skeleton.num_joints();
  if (n == 0) return InvalidArgument("skeleton has no joints");
  if (!joint_mask.empty() && static_cast<int>(joint_mask.size()) != n) {
    return InvalidArgument("joint mask has " + std::to_string(joint_mask.size()) + " entries; expected one per joint (" +
                           std::to_string(n) + ") or none");
  }
  if (!std::isfinite(leaf_bone_fraction) || leaf_bone_fraction < 0) {
    return InvalidArgument("leaf_bone_fraction is " + FormatDouble(leaf_bone_fraction) + "; expected 0 or more");
  }
  auto in_mask = [&](int j) { return joint_mask.empty() || joint_mask[j] != 0; };

  std::vector<Vector3d> position(n, Vector3d::Zero());
  int num_masked = 0;
  for (int j = 0; j < n; ++j) {
    if (!in_mask(j)) continue;
    ++num_masked;
    const Eigen::Matrix3d linear = skeleton.inverse_bind(j).linear();
    const double det = linear.determinant();
    const double scale = linear.norm();
    if (!(std::abs(det) > 1e-12 * scale * scale * scale)) {
      return InvalidArgument("joint '" + skeleton.name(j) + "': inverse bind matrix is singular (det " +
                             FormatDouble(det) + "), so the joint has no bind position");
    }
    position[j] = skeleton.inverse_bind(j).inverse().translation();
    if (!position[j].allFinite()) {
      return InvalidArgument("joint '" + skeleton.name(j) + "': bind position " + FormatPoint(position[j]) +
                             " is not finite");
    }
  }
  if (num_masked == 0) {
    return InvalidArgument("skeleton has no usable bones: the joint mask selects none of its " + std::to_string(n) +
                           " joints");
  }

  // Nearest masked ancestor-or-self of each joint (parents come first), then masked parents and children.
  std::vector<int> anchor(n, -1), masked_parent(n, -1);
  std::vector<std::vector<int>> children(n);
  for (int j = 0; j < n; ++j) {
    const int p = skeleton.parent(j);
    masked_parent[j] = p == kNoParent ? -1 : anchor[p];
    anchor[j] = in_mask(j) ? j : masked_parent[j];
    if (in_mask(j) && masked_parent[j] >= 0) children[masked_parent[j]].push_back(j);
  }
  std::vector<BoneSegment> bones;
  for (int j = 0; j < n; ++j) {
    if (!in_mask(j)) continue;
    for (int c : children[j]) bones.push_back({j, position[j], position[c]});
    if (!children[j].empty()) continue;
    const int p = masked_parent[j];
    const Vector3d end =
        p >= 0 ? Vector3d(position[j] + leaf_bone_fraction * (position[j] - position[p])) : position[j];
    bones.push_back({j, position[j], end});
  }
  return bones;
}

Result<SkinWeights> InitializeSkinWeights(const Skeleton& skeleton, std::span<const uint8_t> joint_mask,
                                          const Points3d& rest_positions, std::span<const uint32_t> triangles,
                                          const WeightInitOptions& options, WeightInitSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  RIGSOLVE_RETURN_IF_ERROR(options.Validate());
  Result<std::vector<BoneSegment>> bones = BindBoneSegments(skeleton, joint_mask, options.leaf_bone_fraction);
  if (!bones.ok()) return bones.status();
  const int n = static_cast<int>(rest_positions.rows());
  if (n == 0) return InvalidArgument("mesh has no vertices");
  for (int v = 0; v < n; ++v) {
    if (!rest_positions.row(v).allFinite()) {
      return InvalidArgument("vertex " + std::to_string(v) + ": position " +
                             FormatPoint(rest_positions.row(v).transpose()) + " is not finite");
    }
  }
  if (triangles.size() % 3 != 0) {
    return InvalidArgument("triangle index count " + std::to_string(triangles.size()) + " is not a multiple of 3");
  }
  for (size_t i = 0; i < triangles.size(); ++i) {
    if (triangles[i] >= static_cast<uint32_t>(n)) {
      return OutOfRange("triangle " + std::to_string(i / 3) + ": vertex index " + std::to_string(triangles[i]) +
                        " is past the mesh's " + std::to_string(n) + " vertices");
    }
  }
  if (options.method == WeightInitMethod::kHeat && triangles.empty()) {
    return InvalidArgument("heat weights need triangles; the mesh has none (use nearest or blend for a point cloud)");
  }

  WeightInitSummary local;
  local.method = options.method;
  local.num_vertices = n;
  local.num_triangles = static_cast<int>(triangles.size() / 3);
  local.num_bones = static_cast<int>(bones->size());
  for (int j = 0; j < skeleton.num_joints(); ++j) local.num_weight_joints += joint_mask.empty() || joint_mask[j] != 0;

  SkinWeights weights;
  switch (options.method) {
    case WeightInitMethod::kNearest: weights = NearestWeights(*bones, rest_positions, options); break;
    case WeightInitMethod::kBlend: weights = BlendWeights(skeleton, *bones, rest_positions, options); break;
    case WeightInitMethod::kHeat:
      weights = HeatWeights(skeleton, *bones, rest_positions, triangles, options, &local);
      break;
  }
  local.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary != nullptr) *summary = local;
  return weights;
}

}  // namespace rigsolve
