// A rigged, skinned, animated document from a skeleton, a mesh with weights and per-frame poses at
// given times: what a fit (rigsolve decompose, examples/decompose_sequence.cc) writes out.
//
//   MeshPrimitive body;
//   body.positions = rest;                   // V x 3, bind-time model space
//   body.indices = triangles;                // F x 3 corners
//   body.weights = weights;                  // V x k over the skeleton's joints
//   Result<GltfDocument> doc = RiggedMeshDocument(skeleton, std::move(body), times, poses, "fitted");
//   if (!doc.ok()) return doc.status();
//   RIGSOLVE_RETURN_IF_ERROR(WriteGlb("fitted.glb", *doc, AllInfluencesWriteOptions(*doc)));
//
// The document holds one skin (`skeleton`, named `name`), one mesh (`name`) bound to it with the one
// primitive, and one LINEAR animation (`name`) with a key per pose for every joint's translation,
// rotation and scale (AnimationFromPoses, rig/animation.h): pose i at times[i] seconds. How many
// influences WriteGlb writes is GltfWriteOptions::influence_sets: AllInfluencesWriteOptions(doc) keeps
// all k of them. The primitive's optional colours are written as COLOR_0. Played back with SampleAnimation at times[i] and skinned with the weights, the
// mesh gives pose i's skinned mesh (glTF world space = the skeleton's model space).
//
// Fails with AnimationFromPoses' status (sizes disagree, times not strictly increasing, a pose with the
// wrong joint count), or with kInvalidArgument when the primitive has no vertices, or weights for
// another vertex count. WriteGlb checks the rest (weights, indices, finiteness).
#pragma once

#include <span>
#include <string>

#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

Result<GltfDocument> RiggedMeshDocument(const Skeleton& skeleton, MeshPrimitive primitive,
                                        std::span<const double> times, std::span<const Pose> poses,
                                        const std::string& name = "rigged");

// Write options that keep every influence of every primitive of any `document`: influence_sets = the
// largest ceil(k / 4) over its skinned primitives (at least 1).
GltfWriteOptions AllInfluencesWriteOptions(const GltfDocument& document);

}  // namespace rigsolve
