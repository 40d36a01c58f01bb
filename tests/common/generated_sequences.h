// Generated animated mesh sequences with known rigs, weights and motion (issue 6's test data), made in
// code and deterministic for a seed:
//
//   SequenceParams p;
//   p.shape = SequenceShape::kCreature;  // or kTube
//   p.bones = 12;                        // J = B joints, one per bone
//   p.vertices = 8000;                   // V lands in [vertices, vertices + segments around a tube)
//   p.frames = 80;
//   p.method = SkinningMethod::kDqs;     // how `frames` are deformed
//   GeneratedSequence s = MakeSequence(p);
//   // s.rest: V x 3; s.triangles: 3T; s.weights: V x 4; s.skinning: F x J; s.frames: F x (V x 3)
//   DeformSequence(&s, SkinningMethod::kLbs);   // the same motion and weights, deformed the other way
//
// What is built (units metres and radians, model space +Y up, every quantity in bind-time/rest model
// space unless it is a frame):
// - Tube (MakeTaperedTube): a chain of B bones up +y from the origin, 1.2 m in all (bone lengths jittered
//   by up to ±20 %), inside one closed tube tapering from radius 0.12 to 0.05: rings x segments vertices
//   plus one centre vertex per cap, triangles wound outward. Weights: a smoothstep fall-off across each
//   joint over 30 % of the shorter adjacent bone on either side, so at most 2 influences, 1 in the middle
//   of each bone.
// - Creature (MakeCreature, B in [5, 30]): a horizontal spine along +x at 0.7 m height (the root is its
//   first bone), a neck ending in the head rising forward from the spine's end, a tail falling back from
//   the root, 2 legs at the pelvis (B < 9) or 4 legs (front pair at the spine's end): spine 1 .. 6
//   bones, neck 1 .. 4, tail 1 .. 8, legs 1 .. 3 each, lengths and directions jittered. Every chain is
//   straight at rest and has its own closed tapered tube; the mesh is the union of those tubes
//   (overlapping where limbs meet the body, no boolean merge). No vertex sits on a pivot between two
//   bones it blends (its split between them would be unidentifiable: both carry it alike): a chain hung
//   off another starts its tube half a radius back into its parent, and the neck and tail pivots sit a
//   third of the body radius inside the body's end caps.
//   Weights: for each bone a smooth kernel of the vertex's distance beyond the bone's segment along its
//   axis (scale 0.2 x bone length) and beyond its tube radius across it (scale 0.25 x radius); the 4
//   largest kernels minus max(5th, 0.01 x largest), clamped at 0 and normalised: continuous, at most 4
//   influences, several near the branching joints (hips, shoulders, neck, tail).
// - Weight rows hold multiples of 2^-20 and sum to exactly one in float (the largest takes the rest);
//   k = 4 slots, unused slots joint 0 weight 0.
// - Skeleton: bound at rest (inverse binds = inverse rest model transforms), identity rest rotations,
//   so a joint's local axes are model axes at rest. Joint j's bone starts at joint j and runs along
//   `bone_dir[j]` for `bone_length[j]` (leaf bones end at no joint).
// - Motion over F frames, time u = f / (F - 1) in [0, 1]: every joint bends by up to max_bend (45°)
//   about an axis perpendicular to its bone that itself swings smoothly, and twists by up to max_twist
//   (25°) about its bone; the root also translates (up to 0.25 x the rest diagonal along x and z,
//   0.08 x along y) and turns (up to 30° yaw, 10° pitch and roll). Each angle and offset is a sum of three
//   sinusoids of 0.5 .. 1.5 cycles per sequence with random phases and amplitudes summing to one, so the
//   bounds hold at every frame and the motion is the same whatever F (F only samples it); the bend axis
//   swings within ±90° of a random start at 0.25 .. 0.75 cycles.
// - skinning[f][j] = model_f(j) * inverse_bind(j): rest model space -> frame f's model space.
// - frames[f] = SkinMesh(method, skinning[f], rest, weights) in double precision.
// - diagonal: the rest mesh's bounding-box diagonal.
// The random draws do not depend on `method`, so the LBS and DQS versions of a seed share everything
// but the frames.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <utility>
#include <vector>

#include "common/deform_frames.h"
#include "common/test_rigs.h"
#include "rigsolve/skin/skin_mesh.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve::testing {

enum class SequenceShape { kTube, kCreature };

struct SequenceParams {
  SequenceShape shape = SequenceShape::kTube;
  int bones = 8;              // B = J; tube >= 1, creature 5 .. 30
  // Target V (>= 200): the mesh gets V in [vertices, vertices + segments), segments (8 .. 96) around
  // every tube; more only where every chain is down to its least rings (2 per bone + 2).
  int vertices = 4000;
  int frames = 100;           // F >= 2
  SkinningMethod method = SkinningMethod::kLbs;  // kLbs or kDqs
  unsigned seed = 1;
  double max_bend = 45 * kPi / 180;   // radians, per joint
  double max_twist = 25 * kPi / 180;  // radians, per joint
  bool root_motion = true;
};

// Sanitizer builds (ASan, TSan) run these sequences 10-30x slower: the accuracy suites run their full
// size in the release build and only a small part (or nothing) under sanitizers, whose job is memory
// and thread errors, which the small fixtures of the other fitting tests already exercise.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitizedBuild = true;
#else
inline constexpr bool kSanitizedBuild = false;
#endif

// The parameters of a sequence in one call (the other fields at their defaults).
inline SequenceParams Params(SequenceShape shape, int bones, int vertices, int frames, unsigned seed,
                             SkinningMethod method = SkinningMethod::kLbs) {
  SequenceParams p;
  p.shape = shape;
  p.bones = bones;
  p.vertices = vertices;
  p.frames = frames;
  p.seed = seed;
  p.method = method;
  return p;
}

struct GeneratedSequence {
  SequenceParams params;
  Skeleton skeleton;                                   // J = B joints, bound at rest
  std::vector<Eigen::Vector3d> bone_dir;               // J unit directions, rest model space
  std::vector<double> bone_length;                     // J, metres
  Points3d rest;                                       // V x 3, rest model space
  std::vector<uint32_t> triangles;                     // 3T corners, outward
  SkinWeights weights;                                 // ground truth, V x 4
  std::vector<std::vector<Affine3<double>>> skinning;  // F x J, model * inverse bind
  std::vector<Points3d> frames;                        // F x (V x 3), posed model space
  double diagonal = 1;                                 // rest bounding-box diagonal
};

namespace generated_internal {

// One straight chain of bones: joints `joints` (raw indices, root to tip; set by AddChain), each bone along
// `dir` with its own length; a tube from `start - extension * dir` to the chain's end, radius tapering
// linearly from r0 at the first joint to r1 at the end.
struct ChainSpec {
  std::vector<int> joints;
  Eigen::Vector3d start = Eigen::Vector3d::Zero(), dir = Eigen::Vector3d::UnitY();
  std::vector<double> lengths;
  double r0 = 0.1, r1 = 0.05, extension = 0;
  int rings = 2;  // set by AllotRings
  double length() const {
    double l = 0;
    for (double b : lengths) l += b;
    return l;
  }
  double Radius(double s) const { return r0 + (r1 - r0) * std::clamp(s / length(), 0.0, 1.0); }
};

struct Layout {
  RawSkeleton raw;
  std::vector<Eigen::Vector3d> start, dir;  // per raw joint, rest model space
  std::vector<double> length;               // per raw joint
  std::vector<ChainSpec> chains;
};

// Appends chain `c` to the layout: its joints hang off raw joint `parent` (kNoParent: the root).
inline void AddChain(Layout* layout, ChainSpec c, int parent) {
  Eigen::Vector3d p = c.start;
  c.joints.clear();
  for (size_t i = 0; i < c.lengths.size(); ++i) {
    RawJoint j;
    j.name = JointName(static_cast<int>(layout->raw.joints.size()));
    j.parent = i == 0 ? parent : c.joints.back();
    const Eigen::Vector3d parent_at = j.parent == kNoParent ? Eigen::Vector3d::Zero() : layout->start[j.parent];
    j.rest_local.translation = p - parent_at;
    c.joints.push_back(static_cast<int>(layout->raw.joints.size()));
    layout->raw.joints.push_back(j);
    layout->start.push_back(p);
    layout->dir.push_back(c.dir);
    layout->length.push_back(c.lengths[i]);
    p += c.lengths[i] * c.dir;
  }
  layout->chains.push_back(std::move(c));
}

// `n` lengths summing to `total`, each jittered by up to ±`jitter` before rescaling.
inline std::vector<double> JitteredLengths(int n, double total, double jitter, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(1 - jitter, 1 + jitter);
  std::vector<double> l(n);
  double sum = 0;
  for (double& x : l) sum += (x = u(rng));
  for (double& x : l) x *= total / sum;
  return l;
}

// Segments around every tube and rings per chain so that V = Σ rings x segments + 2 chains lands in
// [target, target + segments): segments from the mean circumference for square-ish quads, rings shared
// in proportion to length with at least 2 per bone + 2.
inline int AllotRings(std::vector<ChainSpec>* chains, int target) {
  double area = 0, length = 0;
  for (const ChainSpec& c : *chains) {
    const double l = c.length() + c.extension;
    length += l;
    area += l * kPi * (c.r0 + c.r1);
  }
  const int n = static_cast<int>(chains->size());
  int segments = static_cast<int>(std::lround(std::sqrt(target * (area / length) / length)));
  segments = std::clamp(segments, 8, 96);
  const int total = std::max(1, (target - 2 * n + segments - 1) / segments);
  int sum = 0;
  for (ChainSpec& c : *chains) {
    const int least = 2 * static_cast<int>(c.lengths.size()) + 2;
    c.rings = std::max(least, static_cast<int>(total * (c.length() + c.extension) / length));
    sum += c.rings;
  }
  // Give or take rings where the density is lowest / highest until the total is met (or every chain is
  // at its minimum).
  while (sum != total) {
    int best = -1;
    double best_density = 0;
    for (int i = 0; i < n; ++i) {
      ChainSpec& c = (*chains)[i];
      const double density = c.rings / (c.length() + c.extension);
      const bool above_least = c.rings > 2 * static_cast<int>(c.lengths.size()) + 2;
      if (sum < total ? (best < 0 || density < best_density)
                      : (above_least && (best < 0 || density > best_density))) {
        best = i;
        best_density = density;
      }
    }
    if (best < 0) break;
    (*chains)[best].rings += sum < total ? 1 : -1;
    sum += sum < total ? 1 : -1;
  }
  return segments;
}

// A unit vector perpendicular to unit `d`.
inline Eigen::Vector3d Perpendicular(const Eigen::Vector3d& d) {
  const Eigen::Vector3d a = std::abs(d.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return (a - a.dot(d) * d).normalized();
}

// Appends chain c's closed tube (rings x segments + 2 cap centres) to `positions` / `triangles`, and
// each vertex's axial coordinate along the chain (from its first joint) to `axial`.
inline void AppendTube(const ChainSpec& c, int segments, std::vector<Eigen::Vector3d>* positions,
                       std::vector<double>* axial, std::vector<uint32_t>* triangles) {
  // e2 x e1 = dir, as MakeTube's (z, x, y): the winding below then faces outward.
  const Eigen::Vector3d e1 = Perpendicular(c.dir), e2 = e1.cross(c.dir);
  const uint32_t base = static_cast<uint32_t>(positions->size());
  const double s0 = -c.extension, s1 = c.length();
  for (int r = 0; r < c.rings; ++r) {
    const double s = s0 + (s1 - s0) * r / (c.rings - 1);
    for (int k = 0; k < segments; ++k) {
      const double a = 2 * kPi * k / segments;
      positions->push_back(c.start + s * c.dir + c.Radius(s) * (std::cos(a) * e1 + std::sin(a) * e2));
      axial->push_back(s);
    }
  }
  auto at = [&](int r, int k) { return base + static_cast<uint32_t>(r * segments + (k % segments)); };
  for (int r = 0; r + 1 < c.rings; ++r) {
    for (int k = 0; k < segments; ++k) {
      triangles->insert(triangles->end(), {at(r, k), at(r + 1, k), at(r, k + 1)});
      triangles->insert(triangles->end(), {at(r, k + 1), at(r + 1, k), at(r + 1, k + 1)});
    }
  }
  const uint32_t bottom = static_cast<uint32_t>(positions->size()), top = bottom + 1;
  positions->push_back(c.start + s0 * c.dir);
  axial->push_back(s0);
  positions->push_back(c.start + s1 * c.dir);
  axial->push_back(s1);
  for (int k = 0; k < segments; ++k) {
    triangles->insert(triangles->end(), {bottom, at(0, k), at(0, k + 1)});
    triangles->insert(triangles->end(), {top, at(c.rings - 1, k + 1), at(c.rings - 1, k)});
  }
}

// Writes (joint, weight) pairs (weights > 0, any scale) into row v of `w` (k = 4 slots): the 4 largest,
// as multiples of 2^-20 summing to exactly one (the largest takes the remainder).
inline void SetRow(std::vector<std::pair<double, int>> row, int v, SkinWeights* w) {
  std::sort(row.begin(), row.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  if (row.size() > 4) row.resize(4);
  double sum = 0;
  for (const auto& [x, j] : row) sum += x;
  double rest = 1;
  int slot = 1;
  for (size_t i = 1; i < row.size(); ++i) {
    const double q = std::round(row[i].first / sum * 1048576.0) / 1048576.0;
    if (q <= 0) continue;
    rest -= q;
    w->joint(v, slot) = static_cast<uint16_t>(row[i].second);
    w->weight(v, slot++) = static_cast<float>(q);
  }
  w->joint(v, 0) = static_cast<uint16_t>(row[0].second);
  w->weight(v, 0) = static_cast<float>(rest);
}

inline double SmoothStep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

// A smooth signal on [0, 1] with |value| <= 1: three sinusoids of `lo` .. `hi` cycles, random phases,
// amplitudes summing to one.
struct Wave {
  std::array<double, 3> amplitude{}, cycles{}, phase{};
  explicit Wave(std::mt19937& rng, double lo = 0.5, double hi = 1.5) {
    std::uniform_real_distribution<double> u(0, 1);
    double sum = 0;
    for (int i = 0; i < 3; ++i) {
      sum += (amplitude[i] = 0.2 + u(rng));
      cycles[i] = lo + (hi - lo) * u(rng);
      phase[i] = 2 * kPi * u(rng);
    }
    for (double& a : amplitude) a /= sum;
  }
  double operator()(double u) const {
    double x = 0;
    for (int i = 0; i < 3; ++i) x += amplitude[i] * std::sin(2 * kPi * cycles[i] * u + phase[i]);
    return x;
  }
};

// Per-joint bend and twist waves, root waves; skinning matrices for every frame.
inline std::vector<std::vector<Affine3<double>>> MakeMotion(const Skeleton& s, const std::vector<Eigen::Vector3d>& dir,
                                                            double diagonal, const SequenceParams& p,
                                                            std::mt19937& rng) {
  const int nj = s.num_joints();
  struct JointWaves {
    Wave bend, swing, twist;
    double swing0;
  };
  std::vector<JointWaves> waves;
  std::uniform_real_distribution<double> u(0, 2 * kPi);
  for (int j = 0; j < nj; ++j) waves.push_back({Wave(rng), Wave(rng, 0.25, 0.75), Wave(rng), u(rng)});
  std::vector<Wave> root;
  for (int i = 0; i < 6; ++i) root.emplace_back(rng);
  std::vector<std::vector<Affine3<double>>> skinning;
  for (int f = 0; f < p.frames; ++f) {
    const double t = static_cast<double>(f) / (p.frames - 1);
    Pose pose = RestPose(s);
    for (int j = 0; j < nj; ++j) {
      const JointWaves& w = waves[j];
      const Eigen::Vector3d e1 = Perpendicular(dir[j]), e2 = dir[j].cross(e1);
      const double swing = w.swing0 + kPi / 2 * w.swing(t);
      const Eigen::Vector3d axis = std::cos(swing) * e1 + std::sin(swing) * e2;
      pose.local[j].rotation = Eigen::Quaterniond(Eigen::AngleAxisd(p.max_bend * w.bend(t), axis)) *
                               Eigen::Quaterniond(Eigen::AngleAxisd(p.max_twist * w.twist(t), dir[j]));
    }
    if (p.root_motion) {
      for (int r = 0; r < nj; ++r) {
        if (s.parent(r) != kNoParent) continue;
        const Eigen::Quaterniond turn = Eigen::AngleAxisd(kPi / 6 * root[0](t), Eigen::Vector3d::UnitY()) *
                                        Eigen::AngleAxisd(kPi / 18 * root[1](t), Eigen::Vector3d::UnitZ()) *
                                        Eigen::AngleAxisd(kPi / 18 * root[2](t), Eigen::Vector3d::UnitX());
        pose.local[r].rotation = turn * pose.local[r].rotation;
        pose.local[r].translation +=
            diagonal * Eigen::Vector3d(0.25 * root[3](t), 0.08 * root[4](t), 0.25 * root[5](t));
      }
    }
    skinning.push_back(SkinningFor(s, pose));
  }
  return skinning;
}

// Builds the skeleton, mesh and motion of `layout`; weights by `weigh(vertex position, its chain, its
// axial coordinate, skeleton joint of each raw joint, weights row out)`.
template <typename Weigh>
GeneratedSequence Finish(Layout layout, const SequenceParams& p, std::mt19937& rng, Weigh weigh) {
  GeneratedSequence g;
  g.params = p;
  g.skeleton = BindAtRest(layout.raw);
  const int nj = g.skeleton.num_joints();
  std::vector<int> joint_of_raw(nj);
  for (int j = 0; j < nj; ++j) joint_of_raw[g.skeleton.source_index(j)] = j;
  g.bone_dir.resize(nj);
  g.bone_length.resize(nj);
  for (int r = 0; r < nj; ++r) {
    g.bone_dir[joint_of_raw[r]] = layout.dir[r];
    g.bone_length[joint_of_raw[r]] = layout.length[r];
  }
  const int segments = AllotRings(&layout.chains, p.vertices);
  std::vector<Eigen::Vector3d> positions;
  std::vector<double> axial;
  std::vector<int> chain_of;
  for (size_t c = 0; c < layout.chains.size(); ++c) {
    AppendTube(layout.chains[c], segments, &positions, &axial, &g.triangles);
    chain_of.resize(positions.size(), static_cast<int>(c));
  }
  const int nv = static_cast<int>(positions.size());
  g.rest.resize(nv, 3);
  g.weights = SkinWeights::Zeros(nv, 4);
  for (int v = 0; v < nv; ++v) {
    g.rest.row(v) = positions[v].transpose();
    std::vector<std::pair<double, int>> row;
    weigh(layout, positions[v], chain_of[v], axial[v], joint_of_raw, &row);
    SetRow(std::move(row), v, &g.weights);
  }
  g.diagonal = (g.rest.colwise().maxCoeff() - g.rest.colwise().minCoeff()).norm();
  g.skinning = MakeMotion(g.skeleton, g.bone_dir, g.diagonal, p, rng);
  return g;
}

}  // namespace generated_internal

// frames = the skinning of rest by weights under `method`, frame by frame (double precision).
inline void DeformSequence(GeneratedSequence* g, SkinningMethod method) {
  g->params.method = method;
  g->frames = DeformFrames(g->rest, g->weights, g->skinning, method);
}

// The tube (see the top). p.bones >= 1.
inline GeneratedSequence MakeTaperedTube(const SequenceParams& p) {
  using namespace generated_internal;
  std::mt19937 rng(p.seed);
  Layout layout;
  ChainSpec c;
  c.lengths = JitteredLengths(p.bones, 1.2, 0.2, rng);
  c.r0 = 0.12;
  c.r1 = 0.05;
  AddChain(&layout, std::move(c), kNoParent);
  GeneratedSequence g = Finish(std::move(layout), p, rng,
      [](const Layout& l, const Eigen::Vector3d&, int chain, double s, const std::vector<int>& joint_of_raw,
         std::vector<std::pair<double, int>>* row) {
        // w_i = U_i - U_{i+1}, U_i the smoothstep ramp across joint i (U_0 = 1, U_B = 0): rows sum to
        // one, and the ramps do not overlap, so at most two are non-zero.
        const ChainSpec& c = l.chains[chain];
        const int n = static_cast<int>(c.lengths.size());
        std::vector<double> ramp(n + 1, 0.0);
        ramp[0] = 1;
        double at = 0;
        for (int i = 1; i < n; ++i) {
          at += c.lengths[i - 1];
          const double h = 0.3 * std::min(c.lengths[i - 1], c.lengths[i]);
          ramp[i] = SmoothStep((s - at + h) / (2 * h));
        }
        for (int i = 0; i < n; ++i) {
          if (ramp[i] - ramp[i + 1] > 0) row->push_back({ramp[i] - ramp[i + 1], joint_of_raw[c.joints[i]]});
        }
      });
  DeformSequence(&g, p.method);
  return g;
}

// The creature (see the top). p.bones in [5, 30].
inline GeneratedSequence MakeCreature(const SequenceParams& p) {
  using namespace generated_internal;
  if (p.bones < 5 || p.bones > 30) std::abort();
  std::mt19937 rng(p.seed);
  std::uniform_real_distribution<double> jitter(-1, 1);
  // Bones per chain: one each, then round-robin legs (as a group, up to 3), spine (6), tail (8), neck (4).
  const int legs = p.bones < 9 ? 2 : 4;
  int spine = 1, neck = 1, tail = 1, leg = 1, left = p.bones - 3 - legs;
  while (left > 0) {
    const int before = left;
    if (leg < 3 && left >= legs) { ++leg; left -= legs; }
    if (left > 0 && spine < 6) { ++spine; --left; }
    if (left > 0 && tail < 8) { ++tail; --left; }
    if (left > 0 && neck < 4) { ++neck; --left; }
    if (left == before) { tail += left; left = 0; }
  }
  auto vary = [&](double x, double by) { return x * (1 + by * jitter(rng)); };
  auto direction = [&](Eigen::Vector3d d, double by) { return (d.normalized() + by * RandomVector(rng)).normalized(); };
  Layout layout;
  const double height = 0.7;
  ChainSpec body;
  body.start = Eigen::Vector3d(0, height, 0);
  body.dir = Eigen::Vector3d::UnitX();
  body.lengths = JitteredLengths(spine, vary(0.8, 0.1), 0.15, rng);
  body.r0 = vary(0.14, 0.1);
  body.r1 = vary(0.12, 0.1);
  AddChain(&layout, body, kNoParent);
  const int root = 0, shoulder = layout.chains[0].joints.back();
  const Eigen::Vector3d spine_end = body.start + body.length() * body.dir;
  auto limb = [&](Eigen::Vector3d start, Eigen::Vector3d dir, int bones, double length, double r0, double r1,
                  int parent) {
    ChainSpec c;
    c.start = start;
    c.dir = dir;
    c.lengths = JitteredLengths(bones, length, 0.15, rng);
    c.r0 = r0;
    c.r1 = r1;
    c.extension = 0.5 * r0;
    AddChain(&layout, std::move(c), parent);
  };
  const Eigen::Vector3d inset = body.r0 / 3 * body.dir;
  limb(spine_end - inset, direction({1, 1.2, 0}, 0.1), neck, vary(0.45, 0.1), vary(0.07, 0.1), vary(0.05, 0.1),
       shoulder);
  limb(body.start + inset, direction({-1, -0.3, 0}, 0.1), tail, vary(0.7, 0.1), vary(0.07, 0.1), vary(0.015, 0.1),
       root);
  for (int i = 0; i < legs; ++i) {
    const bool front = legs == 4 && i < 2;
    const double side = i % 2 == 0 ? 1 : -1;
    const Eigen::Vector3d at = (front ? spine_end : body.start) + Eigen::Vector3d(0, -0.04, side * 0.10);
    limb(at, direction({0, -1, side * 0.1}, 0.05), leg, vary(0.62, 0.05), vary(0.055, 0.1), vary(0.03, 0.1),
         front ? shoulder : root);
  }
  GeneratedSequence g = Finish(std::move(layout), p, rng,
      [](const Layout& l, const Eigen::Vector3d& x, int, double, const std::vector<int>& joint_of_raw,
         std::vector<std::pair<double, int>>* row) {
        // Kernel per bone: beyond the segment's ends along its axis (scale 0.2 x its length) and beyond
        // its tube's radius across it (scale 0.25 x that radius).
        std::vector<std::pair<double, int>> k;
        for (const ChainSpec& c : l.chains) {
          double at = 0;
          for (size_t i = 0; i < c.joints.size(); ++i) {
            const int r = c.joints[i];
            const double len = l.length[r];
            const Eigen::Vector3d d = x - l.start[r];
            const double t = d.dot(l.dir[r]) / len;
            const double along = len * std::max({-t, t - 1, 0.0});
            const double radius = c.Radius(at + std::clamp(t, 0.0, 1.0) * len);
            const double across = std::max((d - t * len * l.dir[r]).norm() - radius, 0.0);
            const double a = along / (0.2 * len), b = across / (0.25 * radius);
            k.push_back({std::exp(-a * a - b * b), joint_of_raw[r]});
            at += len;
          }
        }
        std::sort(k.begin(), k.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
        const double floor = std::max(k.size() > 4 ? k[4].first : 0.0, 0.01 * k[0].first);
        for (size_t i = 0; i < std::min<size_t>(4, k.size()); ++i) {
          if (k[i].first > floor) row->push_back({k[i].first - floor, k[i].second});
        }
        // A vertex far from every bone (none here) would keep its nearest one.
        if (row->empty()) row->push_back({1, k[0].second});
      });
  DeformSequence(&g, p.method);
  return g;
}

inline GeneratedSequence MakeSequence(const SequenceParams& p) {
  return p.shape == SequenceShape::kTube ? MakeTaperedTube(p) : MakeCreature(p);
}

}  // namespace rigsolve::testing
