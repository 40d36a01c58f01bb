// Posing a whole glTF document: sample an animation, run forward kinematics per skin, skin every mesh.
#pragma once

#include <vector>

#include "rigsolve/io/gltf.h"

namespace rigsolve::cli {

// Resolves --animation (an index or a name) to an animation index; empty text gives 0 (or -1 when the
// document has no animations).
Result<int> FindAnimation(const GltfDocument& doc, const std::string& text);

// The document's skinned primitives, in order, ready to pose: weights copied and renormalised (with one
// warning for the whole document when some rows did not sum to one).
struct PosableDocument {
  const GltfDocument* doc = nullptr;
  std::vector<SkinWeights> weights;  // one per primitive, document order
};
Result<PosableDocument> PreparePosing(const GltfDocument& doc);

// World-space positions and normals of every skinned primitive at time t of animation `animation`
// (-1: the rest pose), document order.
struct PosedPrimitives {
  std::vector<Points3d> positions;
  std::vector<Points3d> normals;
  std::vector<std::vector<uint32_t>> indices;
};
Result<PosedPrimitives> PoseAt(const PosableDocument& posable, int animation, double t);

// The posed primitives as a static document (no skins): one mesh per source mesh, world space.
GltfDocument PosedDocument(const GltfDocument& source, const PosedPrimitives& posed);

}  // namespace rigsolve::cli
