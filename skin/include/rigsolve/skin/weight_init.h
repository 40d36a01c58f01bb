// Skinning weights from a skeleton and a rest mesh: nearest bone, distance-blended, or bone heat
// (Baran & Popović 2007, "Automatic rigging and animation of 3D characters").
//
//   const Skin& skin = doc->skins[0];
//   const MeshPrimitive& body = doc->meshes[0].primitives[0];
//   Result<std::vector<uint8_t>> mask = JointMask(skin.skeleton.num_joints(), skin.joint_of_slot);
//   if (!mask.ok()) return mask.status();
//   WeightInitOptions options;                 // heat, 4 influences
//   WeightInitSummary summary;
//   Result<SkinWeights> w = InitializeSkinWeights(skin.skeleton, *mask, body.positions, body.indices,
//                                                 options, &summary);
//   if (!w.ok()) return w.status();            // "vertex 12: position (nan, 0, 1) is not finite"
//   // w->joint(v, i) is a skeleton joint index, rows sum to one, at most options.max_influences used.
//
// Spaces and shapes:
// - Joint positions at bind time come from the skeleton's inverse bind matrices: joint j sits at the
//   translation of inverse_bind(j).inverse(), in model space at bind time, the space of the rest mesh
//   (glTF: the primitive's POSITION). Rest local transforms are not used.
// - rest_positions: V x 3, model space at bind time. triangles: F x 3 vertex indices, flattened
//   row-major (3F entries, glTF's index buffer), counter-clockwise seen from outside where it matters
//   (it does not for any method here).
// - joint_mask: one entry per skeleton joint, non-zero where the joint may receive weight (a glTF skin's
//   joints, not the non-joint ancestors the reader adds, whose inverse bind is the identity); empty means
//   every joint.
//
// Bones. A bone is a segment in model space owned by the joint whose transform moves it: for every
// joint j in the mask, one segment from j to each of its children, where a child is the nearest masked
// descendant (masked-out joints in between are skipped, so their bind positions are never read). A
// masked joint with no masked child is a leaf: a segment continuing its parent bone's direction for
// leaf_bone_fraction of that bone's length (so a head or a toe reaches past its joint instead of tying
// with its parent's bone there); a point when the fraction is 0 or it has no masked ancestor.
//
// Methods (every one ends with: keep the top max_influences, drop weights below min_weight, normalise):
// - kNearest: the vertex's nearest bone (point-segment distance) gets weight 1; ties go to the lower
//   joint index. Not smooth: weights jump where the nearest bone changes.
// - kBlend: w_j ∝ ((d_min + ε) / (d_j + ε))^blend_power, d_j the distance from the vertex to joint j's
//   nearest segment, d_min the smallest over joints, ε = 1e-9 × the bounding box diagonal (a vertex on a
//   bone gets that bone alone). Smooth, scale-invariant, but blind to the mesh: a hand near a hip gets
//   hip weight.
// - kHeat: bone heat. For each masked joint j solve (−Δ + H) w_j = H p_j on the surface, where Δ is the
//   area-normalised cotangent Laplacian Δ = M⁻¹ L (L the cotangent stiffness matrix, M the lumped,
//   barycentric vertex areas), H_ii = heat_constant / d_i² with d_i the distance from vertex i to its
//   nearest *visible* bone, and p_j(i) = 1 where joint j owns that bone (split equally between joints
//   within a relative 1e-4 of the same distance). The system is solved in its symmetric form
//   (−L + M H) w_j = M H p_j: one SimplicialLDLT factorisation, one solve per joint. Then negative
//   values (obtuse triangles) are clamped to zero. Since Σ_j p_j = 1 wherever H > 0, each vertex's
//   weights already sum to one before top-k.
//   Visibility (heat_visibility): a bone is visible from a vertex when the segment from the vertex to
//   the bone's closest point crosses no triangle other than those around the vertex (a BVH over the
//   triangles). A vertex that sees no bone gets H_ii = 0 and its weight from its neighbours; a connected
//   component in which no vertex sees a bone uses plain nearest distances instead.
//   Robustness: vertices within 1e-7 × the bounding box diagonal of each other are welded first (glTF
//   splits vertices along UV and normal seams; unwelded, heat would not cross a seam and its two sides
//   would get different weights, opening the seam when posed), so coincident vertices always get equal
//   weights. Triangles with a repeated (welded) index or an area below 1e-12 × their longest edge² add
//   nothing to L or M. d_i is floored at 1e-6 × the diagonal (a vertex on a bone). A vertex left in no
//   triangle (unreferenced, or only in degenerate ones) gets its nearest bone directly; so does any
//   vertex whose solved weights are not finite or all zero, and every vertex should the factorisation
//   fail. These are counted in WeightInitSummary. Separate components are solved together (the matrix
//   is block diagonal) and each is positive definite because each has a vertex with H_ii > 0. Δ and H
//   scale alike, so the result does not depend on units.
//
// Threads: InitializeSkinWeights, BindBoneSegments and JointMask keep no state between calls; they may
// run concurrently (on shared, unmodified inputs), and give the same result on any thread.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

enum class WeightInitMethod { kNearest, kBlend, kHeat };

// "nearest", "blend", "heat".
const char* WeightInitMethodName(WeightInitMethod method);
// The inverse of WeightInitMethodName; kInvalidArgument for any other text.
Result<WeightInitMethod> ParseWeightInitMethod(const std::string& name);

struct WeightInitOptions {
  WeightInitMethod method = WeightInitMethod::kHeat;
  // k, the influences per vertex of the result (SkinWeights::influences): 1 to 8.
  int max_influences = 4;
  // Length of a leaf joint's segment as a fraction of its parent bone's length; 0 makes leaves points.
  double leaf_bone_fraction = 0.5;
  // After top-k and normalisation, weights below this are dropped and the row renormalised (the
  // largest weight, at least 1 / k, always stays). 0 keeps every positive weight.
  double min_weight = 1e-3;
  // kBlend: the fall-off exponent p. 4 makes a bone's weight 1/4 of its neighbour's one mesh radius
  // past their shared joint; larger is sharper (closer to kNearest).
  double blend_power = 4.0;
  // kHeat: c in H_ii = c / d_i². The paper's 1; larger follows the nearest bone more closely.
  double heat_constant = 1.0;
  // kHeat: only bones visible from a vertex heat it (the paper's choice); false uses the nearest bone.
  bool heat_visibility = true;

  // kInvalidArgument, naming the field, when: max_influences is not in [1, 8]; leaf_bone_fraction is not
  // finite or not in [0, 10]; min_weight is not in [0, 0.1]; blend_power is not finite or not in (0, 64];
  // heat_constant is not finite and positive; method is not one of the enum's values.
  Status Validate() const;
};

struct WeightInitSummary {
  WeightInitMethod method = WeightInitMethod::kHeat;
  int num_vertices = 0;
  int num_triangles = 0;
  int num_weight_joints = 0;        // joints in the mask
  int num_bones = 0;                // segments (see "Bones" above)
  // kHeat only:
  int num_welded_vertices = 0;       // vertices merged into an earlier one at the same place
  int num_degenerate_triangles = 0;  // left out of the Laplacian
  int num_components = 0;            // connected components of the welded, non-degenerate triangles
  int num_components_without_visible_bone = 0;  // solved with nearest distances instead
  int num_vertices_without_visible_bone = 0;    // H_ii = 0: weight from their neighbours
  int num_fallback_vertices = 0;     // given their nearest bone (isolated, or the solve failed there)
  // Counts of vertices above are of input vertices (a welded group counts once per member).
  double seconds = 0;               // wall time of InitializeSkinWeights
};

// One bone: a segment in model space at bind time, owned by skeleton joint `joint` (start == end for a
// point bone).
struct BoneSegment {
  int joint = 0;
  Eigen::Vector3d start = Eigen::Vector3d::Zero();
  Eigen::Vector3d end = Eigen::Vector3d::Zero();
};

// A joint mask (num_joints entries, 1 for each listed joint, 0 elsewhere), e.g. from Skin::joint_of_slot.
// Repeated joints are allowed. kOutOfRange when a joint is negative or >= num_joints; kInvalidArgument
// when num_joints is negative.
Result<std::vector<uint8_t>> JointMask(int num_joints, std::span<const int> joints);

// The bones of `skeleton` at bind time, in joint order (see "Bones" above). Fails with
// kInvalidArgument when: the skeleton has no joints; joint_mask is neither empty nor num_joints long;
// no joint is in the mask ("no usable bones"); a masked joint's inverse bind matrix is singular
// (|det| <= 1e-12 ‖linear‖³) or its inverse not finite; leaf_bone_fraction is not finite or negative.
Result<std::vector<BoneSegment>> BindBoneSegments(const Skeleton& skeleton, std::span<const uint8_t> joint_mask,
                                                  double leaf_bone_fraction = 0.5);

// Weights for a rest mesh bound to `skeleton` (see the top of this file). `summary` may be null.
// Fails, before any work, with options.Validate()'s status; with BindBoneSegments' status; and with
// kInvalidArgument when: the mesh has no vertices; a position is NaN/Inf; triangles.size() is not a
// multiple of 3; the method is kHeat and there are no triangles; with kOutOfRange when a triangle
// index is >= V. Repeated indices within a triangle are allowed (the triangle is degenerate).
Result<SkinWeights> InitializeSkinWeights(const Skeleton& skeleton, std::span<const uint8_t> joint_mask,
                                          const Points3d& rest_positions, std::span<const uint32_t> triangles,
                                          const WeightInitOptions& options, WeightInitSummary* summary = nullptr);

}  // namespace rigsolve
