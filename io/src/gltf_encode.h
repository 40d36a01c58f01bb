// Internal to io/: rigsolve's arrays encoded as glTF accessor data, the same bytes for both writers
// (gltf_writer.cc builds a new file from them, gltf_edit.cc replaces parts of a file read).
//
// Every double becomes a float; a value that is not finite as a float is an error naming the item.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"

namespace rigsolve::io_internal {

// glTF's numbers for component types and buffer-view targets.
inline constexpr int kUnsignedShort = 5123, kUnsignedInt = 5125, kFloat = 5126;
inline constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

// One accessor's data, tightly packed, with what its JSON needs.
struct AccessorData {
  std::vector<uint8_t> bytes;
  int component_type = kFloat;
  int components = 1;  // 1 SCALAR, 3 VEC3, 4 VEC4, 16 MAT4
  size_t count = 0;
  int target = 0;      // kArrayBuffer, kElementArrayBuffer, or 0 (none: animation and skin data)
  std::vector<double> min, max;  // filled for POSITION and animation inputs
};
const char* AccessorTypeName(int components);  // "SCALAR", "VEC3", "VEC4", "MAT4"

// The largest index set a .glb holds, and a GLB's binary-chunk limit (4 GiB less room for the JSON).
inline constexpr int kMaxInfluenceSets = 16;
inline constexpr size_t kMaxBinBytes = size_t{0xFFFFFFFF} - (size_t{64} << 20);

// JSON strings must be valid UTF-8.
bool IsValidUtf8(const std::string& s);
Status CheckName(const std::string& name, const std::string& what);

// V x 3 positions as float VEC3 with min / max.
Status EncodePositions(const Points3d& positions, AccessorData* out);
// V x 3 normals, each normalised (in double, then rounded: unit to float precision); fails on a count
// other than `num_vertices` and on zero or non-finite normals.
Status EncodeNormals(const Points3d& normals, Eigen::Index num_vertices, AccessorData* out);
// V x 3 linear RGB in [0, 1] as float VEC3 (COLOR_0).
Status EncodeColors(const Points3d& colors, Eigen::Index num_vertices, AccessorData* out);
// Triangle corners (a multiple of 3, each < num_vertices): 16-bit when every index fits below the
// primitive-restart value 65535, else 32-bit.
Status EncodeIndices(const std::vector<uint32_t>& indices, size_t num_vertices, AccessorData* out);
// A primitive's weights as `influence_sets` JOINTS_n (unsigned short VEC4) / WEIGHTS_n (float VEC4)
// pairs: each vertex's top 4 * influence_sets influences, duplicates of a joint merged, renormalised so
// that their float sum is 1. `slot_of_joint` maps skeleton joints to the values written (empty: the
// joint index itself). Fails on weights that fail Validate(num_joints), another vertex count, or a
// vertex without a non-zero weight.
Status EncodeWeights(const SkinWeights& weights, Eigen::Index num_vertices, int num_joints, int influence_sets,
                     const std::vector<int>& slot_of_joint, std::vector<AccessorData>* joints,
                     std::vector<AccessorData>* weight_sets);
// Column-major 4 x 4 float matrices (MAT4), the affine bottom row 0 0 0 1.
Status EncodeMatrices(const std::vector<Affine3<double>>& matrices, const std::string& what, AccessorData* out);

// An animation channel's key times (SCALAR, min / max) and values (VEC3 / VEC4); rotations that are not
// unit to float precision are normalised. A CUBICSPLINE channel with one key becomes STEP (glTF wants
// two keys for a spline; one is a constant either way): `interpolation` says what was written.
Status EncodeChannel(const AnimationChannel& channel, AccessorData* times, AccessorData* values,
                     Interpolation* interpolation);
// A morph-weight channel's key times and values (SCALAR, N per key), the same single-key rule.
Status EncodeMorphChannel(const MorphWeightChannel& channel, AccessorData* times, AccessorData* values,
                          Interpolation* interpolation);
// A morph target's V x 3 displacements of `attribute` as float VEC3, with min / max for positions (glTF
// wants them there, and only there).
Status EncodeDisplacements(const Points3d& displacements, Eigen::Index num_vertices, MorphAttribute attribute,
                           AccessorData* out);

}  // namespace rigsolve::io_internal
