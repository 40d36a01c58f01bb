#include "rigsolve/rig/skeleton.h"

#include <cmath>
#include <unordered_map>

namespace rigsolve {
namespace {

std::string JointLabel(const RawSkeleton& raw, int i) {
  return "joint " + std::to_string(i) + " ('" + raw.joints[i].name + "')";
}

}  // namespace

Result<Skeleton> Skeleton::Build(const RawSkeleton& raw) {
  const int n = static_cast<int>(raw.joints.size());
  if (n == 0) return InvalidArgument("skeleton has no joints");
  if (n > 65535) return InvalidArgument("skeleton has " + std::to_string(n) + " joints; at most 65535");
  std::unordered_map<std::string, int> by_name;
  std::vector<std::vector<int>> children(n);
  std::vector<int> roots;
  for (int i = 0; i < n; ++i) {
    const RawJoint& j = raw.joints[i];
    if (j.name.empty()) return InvalidArgument("joint " + std::to_string(i) + " has an empty name");
    if (!by_name.emplace(j.name, i).second) {
      return InvalidArgument(JointLabel(raw, i) + ": name repeats joint " + std::to_string(by_name[j.name]));
    }
    if (j.parent != kNoParent && (j.parent < 0 || j.parent >= n)) {
      return InvalidArgument(JointLabel(raw, i) + ": parent index " + std::to_string(j.parent) +
                             " is out of range [0, " + std::to_string(n) + ")");
    }
    if (j.parent == i) return InvalidArgument(JointLabel(raw, i) + " is its own parent");
    const Transform<double>& t = j.rest_local;
    if (!t.translation.allFinite() || !t.rotation.coeffs().allFinite() || !t.scale.allFinite()) {
      return InvalidArgument(JointLabel(raw, i) + ": rest transform holds NaN or Inf");
    }
    if (std::abs(t.rotation.norm() - 1.0) > 1e-3) {
      return InvalidArgument(JointLabel(raw, i) + ": rest rotation is not a unit quaternion (norm " +
                             std::to_string(t.rotation.norm()) + ")");
    }
    if (!j.inverse_bind.matrix().allFinite()) {
      return InvalidArgument(JointLabel(raw, i) + ": inverse bind matrix holds NaN or Inf");
    }
    (j.parent == kNoParent ? roots : children[j.parent]).push_back(i);
  }

  // Depth-first order from each root; joints never reached sit on a cycle.
  Skeleton s;
  std::vector<int> placed(n, -1);
  std::vector<int> order;
  order.reserve(n);
  std::vector<std::pair<int, int>> stack;  // (raw index, new parent index)
  for (auto it = roots.rbegin(); it != roots.rend(); ++it) stack.push_back({*it, kNoParent});
  std::vector<int> new_parent(n, kNoParent);
  while (!stack.empty()) {
    auto [i, p] = stack.back();
    stack.pop_back();
    const int id = static_cast<int>(order.size());
    order.push_back(i);
    new_parent[id] = p;
    placed[i] = id;
    for (auto c = children[i].rbegin(); c != children[i].rend(); ++c) stack.push_back({*c, id});
  }
  if (static_cast<int>(order.size()) != n) {
    // A joint never reached has no root above it, but it may merely hang below a cycle. Following
    // parents n times from it lands on the cycle itself: name a joint on it and spell the cycle out.
    int i = 0;
    while (placed[i] >= 0) ++i;
    for (int step = 0; step < n; ++step) i = raw.joints[i].parent;
    std::string cycle = "'" + raw.joints[i].name + "'";
    for (int k = raw.joints[i].parent; k != i; k = raw.joints[k].parent) cycle += " -> '" + raw.joints[k].name + "'";
    return InvalidArgument(JointLabel(raw, i) + " is on a parent cycle (" + cycle + " -> '" +
                           raw.joints[i].name + "')");
  }
  s.names_.resize(n);
  s.parents_.resize(n);
  s.rest_local_.resize(n);
  s.inverse_bind_.resize(n);
  s.source_index_.resize(n);
  for (int id = 0; id < n; ++id) {
    const RawJoint& j = raw.joints[order[id]];
    const int src = j.source_index < 0 ? order[id] : j.source_index;
    s.source_index_[id] = src;
    if (!s.joint_of_source_.emplace(src, id).second) {
      return InvalidArgument(JointLabel(raw, order[id]) + ": source index " + std::to_string(src) +
                             " repeats");
    }
    s.names_[id] = j.name;
    s.parents_[id] = new_parent[id];
    s.rest_local_[id] = j.rest_local;
    s.rest_local_[id].rotation.normalize();
    s.inverse_bind_[id] = j.inverse_bind;
  }
  s.subtree_end_.assign(n, 0);
  for (int id = n - 1; id >= 0; --id) {
    s.subtree_end_[id] = std::max(s.subtree_end_[id], id + 1);
    const int p = s.parents_[id];
    if (p != kNoParent) s.subtree_end_[p] = std::max(s.subtree_end_[p], s.subtree_end_[id]);
  }
  return s;
}

int Skeleton::FindJoint(const std::string& name) const {
  for (int j = 0; j < num_joints(); ++j) {
    if (names_[j] == name) return j;
  }
  return -1;
}

int Skeleton::FindSource(int source_index) const {
  const auto it = joint_of_source_.find(source_index);
  return it == joint_of_source_.end() ? -1 : it->second;
}

RawSkeleton Skeleton::ToRaw() const {
  RawSkeleton raw;
  raw.joints.resize(num_joints());
  for (int j = 0; j < num_joints(); ++j) {
    raw.joints[j] = {names_[j], parents_[j], rest_local_[j], inverse_bind_[j], source_index_[j]};
  }
  return raw;
}

}  // namespace rigsolve
