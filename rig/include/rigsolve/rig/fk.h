// Forward kinematics: joint-local transforms to model space, full or for one subtree.
//
//   std::vector<Affine3<double>> model(skeleton.num_joints()), skin(skeleton.num_joints());
//   LocalToModel<double>(skeleton, pose.local, model);            // every joint
//   pose.local[knee].rotation = ...;
//   LocalToModelSubtree<double>(skeleton, knee, pose.local, model); // only knee and its descendants
//   SkinningMatrices<double>(skeleton, model, skin);               // model * inverse bind
//
// Shapes: `local`, `model` and `skinning` each hold skeleton.num_joints() entries (debug-asserted).
// model[j] maps joint j's space to model space; skinning[j] maps a bind-pose vertex in model space to
// its posed position under joint j alone. No allocation; templated on the scalar (Jet-safe).
#pragma once

#include <cassert>
#include <span>

#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/transform.h"

namespace rigsolve {

namespace internal {
// Model transforms of joints [begin, end) in depth-first order; parents outside the range must be current.
template <typename T>
void LocalToModelRange(const Skeleton& skeleton, int begin, int end, std::span<const Transform<T>> local,
                       std::span<Affine3<T>> model) {
  for (int j = begin; j < end; ++j) {
    const int p = skeleton.parent(j);
    model[j] = p == kNoParent ? local[j].ToAffine() : Affine3<T>(model[p] * local[j].ToAffine());
  }
}
}  // namespace internal

template <typename T>
void LocalToModel(const Skeleton& skeleton, std::span<const Transform<T>> local, std::span<Affine3<T>> model) {
  const int n = skeleton.num_joints();
  assert(static_cast<int>(local.size()) == n && static_cast<int>(model.size()) == n);
  internal::LocalToModelRange<T>(skeleton, 0, n, local, model);
}

// Recomputes model[joint] and its descendants' from `local`; model[] of every ancestor of `joint` must
// already be current.
template <typename T>
void LocalToModelSubtree(const Skeleton& skeleton, int joint, std::span<const Transform<T>> local,
                         std::span<Affine3<T>> model) {
  assert(joint >= 0 && joint < skeleton.num_joints());
  internal::LocalToModelRange<T>(skeleton, joint, skeleton.subtree_end(joint), local, model);
}

template <typename T>
void SkinningMatrices(const Skeleton& skeleton, std::span<const Affine3<T>> model,
                      std::span<Affine3<T>> skinning) {
  const int n = skeleton.num_joints();
  assert(static_cast<int>(model.size()) == n && static_cast<int>(skinning.size()) == n);
  for (int j = 0; j < n; ++j) {
    skinning[j] = model[j] * skeleton.inverse_bind(j).template cast<T>();
  }
}

}  // namespace rigsolve
