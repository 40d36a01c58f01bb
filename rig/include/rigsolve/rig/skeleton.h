// Skeleton: an immutable joint hierarchy, built and validated once from a RawSkeleton.
//
//   RawSkeleton raw;
//   raw.joints.push_back({"hip", kNoParent, Transform<double>::Identity()});
//   raw.joints.push_back({"knee", 0, {Vector3d(0, -0.5, 0)}});
//   Result<Skeleton> s = Skeleton::Build(raw);      // checks names, parents, cycles, finiteness
//   int knee = s->FindJoint("knee");
//
// Joints are stored depth-first (every parent before its children, each subtree contiguous), which is
// what forward kinematics relies on; `source_index(j)` maps a joint back to its index in the raw list
// unless the raw joint names another source index (the glTF reader stores the node index). A Skeleton may hold several roots (a forest).
//
// Spaces: rest_local(j) is joint j's rest transform in its parent's space (model space for a root);
// inverse_bind(j) maps model space to joint j's space at bind time (glTF's inverseBindMatrices).
#pragma once

#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/transform.h"

namespace rigsolve {

inline constexpr int kNoParent = -1;

struct RawJoint {
  std::string name;
  int parent = kNoParent;  // index into RawSkeleton::joints, or kNoParent
  Transform<double> rest_local;  // in the parent's space
  Affine3<double> inverse_bind = Affine3<double>::Identity();  // model space -> joint space at bind
  int source_index = -1;  // where the joint came from (glTF node index); -1: its index in the raw list
};

// A mutable joint list in any order (parents may come after children).
struct RawSkeleton {
  std::vector<RawJoint> joints;
};

// Immutable after Build: safe to share between threads.
class Skeleton {
 public:
  // Validates and orders `raw`. Fails (kInvalidArgument, naming the joint) when: the list is empty or
  // has more than 65535 joints (skin indices are uint16); a name is empty or repeated; a parent index is
  // out of range or the joint itself; the parents form a cycle; a rest transform or inverse bind matrix
  // holds NaN/Inf; a source index repeats; a rest rotation's norm is not within 1e-3 of 1 (rotations within it are normalised).
  static Result<Skeleton> Build(const RawSkeleton& raw);

  Skeleton() = default;

  int num_joints() const { return static_cast<int>(parents_.size()); }
  const std::string& name(int j) const { return names_[j]; }
  int parent(int j) const { return parents_[j]; }
  std::span<const int> parents() const { return parents_; }
  // One past the last joint of j's subtree: descendants of j are (j, subtree_end(j)).
  int subtree_end(int j) const { return subtree_end_[j]; }
  const Transform<double>& rest_local(int j) const { return rest_local_[j]; }
  std::span<const Transform<double>> rest_locals() const { return rest_local_; }
  const Affine3<double>& inverse_bind(int j) const { return inverse_bind_[j]; }
  std::span<const Affine3<double>> inverse_binds() const { return inverse_bind_; }
  int source_index(int j) const { return source_index_[j]; }

  // Joint index for a name or a source index; -1 when there is none.
  int FindJoint(const std::string& name) const;
  int FindSource(int source_index) const;

  // Reorders back to a RawSkeleton in this skeleton's own (depth-first) order.
  RawSkeleton ToRaw() const;

 private:
  std::vector<std::string> names_;
  std::vector<int> parents_;
  std::vector<int> subtree_end_;
  std::vector<Transform<double>> rest_local_;
  std::vector<Affine3<double>> inverse_bind_;
  std::vector<int> source_index_;
  std::unordered_map<int, int> joint_of_source_;  // source index -> joint (sources may be sparse)
};

}  // namespace rigsolve
