// Posing a whole glTF document: sample an animation, run forward kinematics per skin, skin every mesh.
#pragma once

#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve::cli {

// Resolves --animation (an index or a name) to an animation index; empty text gives 0 (or -1 when the
// document has no animations).
Result<int> FindAnimation(const GltfDocument& doc, const std::string& text);

// The document's skinned primitives, in order, ready to pose: weights copied and renormalised (with one
// warning for the whole document when some rows did not sum to one).
// For kCor, the centres of rotation are computed here, once per primitive.
struct PosableDocument {
  const GltfDocument* doc = nullptr;
  SkinningMethod method = SkinningMethod::kLbs;
  std::vector<SkinWeights> weights;  // one per primitive, document order
  std::vector<Points3d> centers;     // kCor: one per primitive
};
Result<PosableDocument> PreparePosing(const GltfDocument& doc, SkinningMethod method = SkinningMethod::kLbs);

// A mesh's morph weights at time t: its defaults, overridden by the animation's weights channel for its
// node (animation -1: the defaults).
std::vector<double> MorphWeightsAt(const GltfDocument& doc, const Mesh& mesh, int animation, double t);

// World-space positions and normals of every skinned primitive at time t of animation `animation`
// (-1: the rest pose), document order; morph targets applied first (MorphWeightsAt).
struct PosedPrimitives {
  std::vector<Pose> poses;  // one per skin: its joints' local transforms at t
  std::vector<Points3d> positions;
  std::vector<Points3d> normals;
  std::vector<std::vector<uint32_t>> indices;
};
Result<PosedPrimitives> PoseAt(const PosableDocument& posable, int animation, double t);

// Volume change of every skinned primitive that is a closed surface once vertices at identical rest
// positions (glTF's seams) are welded; one line per primitive to stdout ("not closed: why" otherwise).
void PrintVolumeChanges(const GltfDocument& doc, const PosedPrimitives& posed, double t);

// The document at the posed time: every skinned mesh baked (world-space positions and normals, no skin),
// every skeleton's rest pose set to the pose (so that what hangs under a joint follows), morph weights
// zero (the baked positions hold the morph), no animation.
// It keeps the source's file: written, everything else of it passes through (gltf.h WriteGlb).
Result<GltfDocument> PosedDocument(const GltfDocument& source, const PosedPrimitives& posed);

}  // namespace rigsolve::cli
