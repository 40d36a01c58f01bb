// The skeleton of a decomposition (see decompose.h, step 3): joint points per bone pair, the minimum
// drift spanning tree, and the pose re-fit with the tree as a constraint.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "decompose_internal.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/rig/fk.h"

namespace rigsolve::decompose_internal {
namespace {

using Eigen::Vector3d;

std::string BoneName(int b) { return "bone_" + std::to_string(b); }

Transform<double> RigidToTrs(const Affine3<double>& m) {
  Transform<double> t;
  t.rotation = Eigen::Quaterniond(m.linear());
  t.rotation.normalize();
  t.translation = m.translation();
  return t;
}

// Bone b's transforms over the frames.
std::vector<Affine3<double>> Track(const Transforms& transforms, int b) {
  std::vector<Affine3<double>> out(transforms.size());
  for (size_t f = 0; f < transforms.size(); ++f) out[f] = transforms[f][b];
  return out;
}

struct Pair {
  double shared = 0;                    // evidence that the bones touch
  Vector3d anchor_sum = Vector3d::Zero();
  Vector3d joint = Vector3d::Zero();
  double drift = 0, cost = 0;
};

int Find(std::vector<int>& up, int i) {
  while (up[i] != i) i = up[i] = up[up[i]];
  return i;
}

// Skinning matrices of every frame's pose.
Transforms PoseSkinning(const Skeleton& s, const std::vector<Pose>& poses) {
  Transforms out(poses.size(), std::vector<Affine3<double>>(s.num_joints()));
  std::vector<Affine3<double>> model(s.num_joints());
  for (size_t f = 0; f < poses.size(); ++f) {
    LocalToModel<double>(s, poses[f].local, model);
    SkinningMatrices<double>(s, model, out[f]);
  }
  return out;
}

Status FitPoses(const Context& ctx, const Skeleton& skeleton, const SkinWeights& weights, std::vector<Pose>* poses) {
  const DecomposeOptions& o = *ctx.options;
  FitCharacter character{&skeleton, ctx.rest, &weights};
  PoseFitOptions po;
  po.method = ctx.method;
  po.max_iterations = o.pose_max_iterations;
  po.threads = o.num_threads;
  po.backend = o.backend;
  Result<PoseFitter> fitter = PoseFitter::CreateForMesh(character, po);
  if (!fitter.ok()) return fitter.status().WithContext("Decompose: hierarchy pose fit");
  PoseFitReport report;
  return fitter->Fit(ctx.frames, poses, &report);
}

}  // namespace

Status FreeSkeleton(const Context& ctx, DecomposeResult* result) {
  const int nb = static_cast<int>(result->bone_rest.size());
  RawSkeleton raw;
  for (int b = 0; b < nb; ++b) {
    RawJoint j;
    j.name = BoneName(b);
    j.rest_local.translation = result->bone_rest[b].translation();
    j.inverse_bind = result->bone_rest[b].inverse();
    raw.joints.push_back(j);
  }
  Result<Skeleton> s = Skeleton::Build(raw);
  if (!s.ok()) return s.status().WithContext("Decompose");
  result->skeleton = std::move(s).value();
  result->parents.assign(nb, kNoParent);
  result->poses.assign(ctx.num_frames, Pose());
  for (int f = 0; f < ctx.num_frames; ++f) {
    result->poses[f].local.resize(nb);
    for (int b = 0; b < nb; ++b) {
      result->poses[f].local[b] = RigidToTrs(result->transforms[f][b] * result->bone_rest[b]);
    }
  }
  return Status::Ok();
}

Status FitHierarchy(const Context& ctx, DecomposeResult* result) {
  const DecomposeOptions& o = *ctx.options;
  DecomposeReport& report = result->report;
  const int nb = static_cast<int>(result->bone_rest.size()), nv = ctx.num_vertices, nf = ctx.num_frames;
  const SkinWeights& w = result->weights;
  const Transforms& free = result->transforms;
  const double scale = ctx.diagonal > 0 ? ctx.diagonal : 1.0;

  // Evidence of contact: vertices blended between two bones, and mesh neighbours whose dominant bones
  // differ. The anchor is where the contact is (for directions the motion leaves free).
  std::vector<int> dominant(nv, 0);
  for (int v = 0; v < nv; ++v) {
    int best = 0;
    for (int i = 1; i < w.influences; ++i) {
      if (w.weight(v, i) > w.weight(v, best)) best = i;
    }
    dominant[v] = w.joint(v, best);
  }
  std::map<std::pair<int, int>, Pair> pairs;
  for (int v = 0; v < nv; ++v) {
    const Vector3d p = ctx.rest->row(v).transpose();
    for (int i = 0; i < w.influences; ++i) {
      for (int j = i + 1; j < w.influences; ++j) {
        const int a = w.joint(v, i), b = w.joint(v, j);
        const double s = std::min(w.weight(v, i), w.weight(v, j));
        if (a == b || !(s > 0)) continue;
        Pair& pr = pairs[{std::min(a, b), std::max(a, b)}];
        pr.shared += s;
        pr.anchor_sum += s * p;
      }
    }
    for (int u : ctx.neighbours[v]) {
      if (u <= v || dominant[u] == dominant[v]) continue;
      const int a = dominant[u], b = dominant[v];
      Pair& pr = pairs[{std::min(a, b), std::max(a, b)}];
      pr.shared += 1;
      pr.anchor_sum += 0.5 * (p + ctx.rest->row(u).transpose());
    }
  }
  std::vector<std::vector<Affine3<double>>> tracks(nb);
  for (int b = 0; b < nb; ++b) tracks[b] = Track(free, b);
  const double reg = 1e-6 * nf;
  auto solve_pair = [&](int a, int b, const Vector3d& anchor, Pair* pr) {
    pr->joint = internal::JointPoint(tracks[a], tracks[b], anchor, reg, &pr->drift);
    pr->cost = pr->drift + 1e-3 * (pr->joint - anchor).norm();
  };
  std::vector<std::pair<std::pair<int, int>, Pair*>> edges;
  for (auto& [key, pr] : pairs) {
    solve_pair(key.first, key.second, pr.anchor_sum / pr.shared, &pr);
    edges.push_back({key, &pr});
  }
  auto by_cost = [](const auto& x, const auto& y) { return x.second->cost < y.second->cost || (x.second->cost == y.second->cost && x.first < y.first); };
  std::sort(edges.begin(), edges.end(), by_cost);
  // Kruskal; pairs without contact join only to connect what contact leaves apart.
  std::vector<int> up(nb);
  std::iota(up.begin(), up.end(), 0);
  std::vector<std::vector<std::pair<int, const Pair*>>> adj(nb);
  int joined = 0;
  auto kruskal = [&](const auto& list) {
    for (const auto& [key, pr] : list) {
      const int ra = Find(up, key.first), rb = Find(up, key.second);
      if (ra == rb) continue;
      up[ra] = rb;
      adj[key.first].push_back({key.second, pr});
      adj[key.second].push_back({key.first, pr});
      ++joined;
    }
  };
  kruskal(edges);
  std::map<std::pair<int, int>, Pair> extra;
  if (joined < nb - 1) {
    std::vector<std::pair<std::pair<int, int>, Pair*>> more;
    for (int a = 0; a < nb; ++a) {
      for (int b = a + 1; b < nb; ++b) {
        if (pairs.count({a, b}) || Find(up, a) == Find(up, b)) continue;
        Pair& pr = extra[{a, b}];
        solve_pair(a, b, 0.5 * (result->bone_rest[a].translation() + result->bone_rest[b].translation()), &pr);
        more.push_back({{a, b}, &pr});
      }
    }
    std::sort(more.begin(), more.end(), by_cost);
    kruskal(more);
  }

  // Root, then depth-first order (children by bone index) as the new bone labels.
  int root = o.root_bone;
  if (root < 0) {
    std::vector<double> total(nb, 0.0);
    for (int v = 0; v < nv; ++v) {
      for (int i = 0; i < w.influences; ++i) total[w.joint(v, i)] += w.weight(v, i);
    }
    root = static_cast<int>(std::max_element(total.begin(), total.end()) - total.begin());
  }
  std::vector<int> order, old_parent(nb, kNoParent);
  std::vector<const Pair*> via(nb, nullptr);
  std::vector<std::pair<int, int>> stack{{root, kNoParent}};
  while (!stack.empty()) {
    const auto [b, p] = stack.back();
    stack.pop_back();
    order.push_back(b);
    old_parent[b] = p;
    std::vector<std::pair<int, const Pair*>> kids;
    for (const auto& e : adj[b]) {
      if (e.first != p) kids.push_back(e);
    }
    std::sort(kids.begin(), kids.end());
    for (auto it = kids.rbegin(); it != kids.rend(); ++it) {
      via[it->first] = it->second;
      stack.push_back({it->first, b});
    }
  }
  std::vector<int> label(nb);
  for (int i = 0; i < nb; ++i) label[order[i]] = i;

  // Joint positions and the drift the free bones have at them.
  std::vector<Vector3d> position(nb);
  result->parents.assign(nb, kNoParent);
  report.joint_drift.assign(nb, 0.0);
  report.max_joint_drift = 0;
  for (int i = 0; i < nb; ++i) {
    const int b = order[i];
    if (old_parent[b] == kNoParent) {
      position[i] = result->bone_rest[b].translation();
    } else {
      position[i] = via[b]->joint;
      result->parents[i] = label[old_parent[b]];
      report.joint_drift[i] = via[b]->drift;
      report.max_joint_drift = std::max(report.max_joint_drift, via[b]->drift);
    }
  }
  // Relabel weights and transforms.
  SkinWeights weights = w;
  for (auto& j : weights.joints) j = static_cast<uint16_t>(label[j]);
  Transforms transforms(nf, std::vector<Affine3<double>>(nb));
  for (int f = 0; f < nf; ++f) {
    for (int b = 0; b < nb; ++b) transforms[f][label[b]] = free[f][b];
  }

  RawSkeleton raw;
  for (int i = 0; i < nb; ++i) {
    RawJoint j;
    j.name = BoneName(i);
    j.parent = result->parents[i];
    j.rest_local.translation = j.parent == kNoParent ? position[i] : Vector3d(position[i] - position[j.parent]);
    j.inverse_bind = Affine3<double>(Eigen::Translation3d(-position[i]));
    raw.joints.push_back(j);
  }
  Result<Skeleton> built = Skeleton::Build(raw);
  if (!built.ok()) return built.status().WithContext("Decompose: hierarchy");
  for (int i = 0; i < nb; ++i) {
    if (built->name(i) != BoneName(i)) return Status(StatusCode::kInternal, "Decompose: skeleton reordered its joints");
  }
  const Skeleton& s = *built;

  // Starting poses from the free transforms: model rotation R_i, local = R_parent⁻¹ R_i; the root
  // translates to its bone's image of its position.
  std::vector<Pose> poses(nf, RestPose(s));
  for (int f = 0; f < nf; ++f) {
    for (int i = 0; i < nb; ++i) {
      const Eigen::Matrix3d r = transforms[f][i].linear();
      const int p = s.parent(i);
      const Eigen::Matrix3d local = p == kNoParent ? r : Eigen::Matrix3d(transforms[f][p].linear().transpose() * r);
      poses[f].local[i].rotation = Eigen::Quaterniond(local).normalized();
      if (p == kNoParent) poses[f].local[i].translation = transforms[f][i] * position[i];
    }
  }
  RIGSOLVE_RETURN_IF_ERROR(FitPoses(ctx, s, weights, &poses));
  Transforms constrained = PoseSkinning(s, poses);
  std::vector<double> vertex_sq;
  double rmse = SkinnedErrors(ctx, constrained, weights, &vertex_sq, nullptr);
  auto notify = [&](int iteration, double value, double seconds) {
    report.iterations.push_back({"hierarchy", iteration, value, seconds});
    if (!o.progress) return true;
    return o.progress({"hierarchy", iteration, value, value / scale});
  };
  bool go_on = notify(0, rmse, 0);
  for (int it = 1; it <= o.hierarchy_iterations && go_on; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    SkinWeights next;
    RIGSOLVE_RETURN_IF_ERROR(FitWeightsFor(ctx, constrained, weights, &next, nullptr));
    std::vector<Pose> next_poses = poses;
    RIGSOLVE_RETURN_IF_ERROR(FitPoses(ctx, s, next, &next_poses));
    Transforms next_skinning = PoseSkinning(s, next_poses);
    const double next_rmse = SkinnedErrors(ctx, next_skinning, next, &vertex_sq, nullptr);
    go_on = notify(it, next_rmse, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (!(next_rmse < rmse)) break;  // keep the best
    weights = std::move(next);
    poses = std::move(next_poses);
    constrained = std::move(next_skinning);
    const double gain = rmse - next_rmse;
    rmse = next_rmse;
    if (gain <= o.tolerance * (rmse + gain)) break;
  }
  if (!go_on) report.stopped = true;
  report.rmse_hierarchy = rmse;
  result->weights = std::move(weights);
  result->transforms = std::move(constrained);
  result->bone_rest.assign(nb, Affine3<double>::Identity());
  for (int i = 0; i < nb; ++i) result->bone_rest[i].translation() = position[i];
  result->skeleton = s;
  result->poses = std::move(poses);
  return Status::Ok();
}

}  // namespace rigsolve::decompose_internal
