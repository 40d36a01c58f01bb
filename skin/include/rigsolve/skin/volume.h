// Volume of a closed triangle mesh, the check that a mesh is closed, and a posed-to-rest volume ratio
// (how much a skinning method inflates or collapses a character: LBS loses volume at bent joints).
//
//   RIGSOLVE_RETURN_IF_ERROR(CheckClosedMesh(rest.rows(), body.indices));  // why, when it is not
//   Result<double> v = ClosedMeshVolume(rest, body.indices);             // checked; > 0 when outward
//   double fast = SignedVolume(posed, body.indices);                     // unchecked, per frame
//   Result<VolumeChange> c = VolumeRatio(rest, posed, body.indices);     // c->ratio: 1 keeps volume
//
// Shapes and spaces: positions are V x 3 (any one space; model space for skinned meshes, and the same
// space for rest and posed); triangles are F x 3 vertex indices flattened row-major (3F entries, glTF's
// index buffer). Volume is in the positions' units cubed.
//
// Maths: by the divergence theorem, V = Σ_f (a_f · (b_f × c_f)) / 6 over triangles (a, b, c), positive
// when every triangle winds counter-clockwise seen from outside (outward normals, as glTF expects) and
// negative when they all wind the other way. The sum is translation invariant only for a closed mesh,
// which is why the checked functions insist on one.
//
// Precision: each term is formed relative to the bounding box centre, so a mesh far from the origin
// loses no digits to the offset (at 1e6 m from the origin a unit cube still gives 1 to ~1e-15), and the
// terms are added with Neumaier's compensated summation, so the error does not grow with F. The result
// is then good to a few units of 1e-16 × Σ_f |a_f · (b_f × c_f)| / 6 — relative error ~1e-15 for a
// solid mesh, worse only where the signed terms cancel (a thin shell, a nearly flat mesh). Positions
// themselves, when they come from float buffers, carry ~6e-8 relative error each, which dominates.
#pragma once

#include <cstdint>
#include <span>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

// Whether triangles over num_vertices vertices form a closed, consistently oriented surface: every edge
// is used by exactly two triangles, once in each direction. Several components, and vertices that no
// triangle uses, are fine. Fails with kInvalidArgument when: num_vertices is negative; there are no
// triangles; triangles.size() is not a multiple of 3; a triangle repeats a vertex. With kOutOfRange when
// an index is >= num_vertices. With kFailedPrecondition (the mesh is well formed but not closed), naming
// the edge and its triangles, when: an edge belongs to one triangle only (a hole or a border); an edge
// belongs to more than two triangles (non-manifold); two triangles use an edge in the same direction
// (orientations disagree). Of several problems, the one whose first triangle comes first is reported.
Status CheckClosedMesh(int64_t num_vertices, std::span<const uint32_t> triangles);

// Σ_f (a_f · (b_f × c_f)) / 6, unchecked: indices must be < positions.rows() (debug-asserted); meaningful
// only for a closed mesh. Allocates nothing, so it suits per-frame use.
double SignedVolume(const Points3d& positions, std::span<const uint32_t> triangles);

// SignedVolume after CheckClosedMesh; also kInvalidArgument, naming the vertex, when a position is
// NaN/Inf.
Result<double> ClosedMeshVolume(const Points3d& positions, std::span<const uint32_t> triangles);

struct VolumeChange {
  double rest_volume = 0;   // signed
  double posed_volume = 0;  // signed
  double ratio = 1;         // posed / rest: 1 keeps the volume, < 1 loses it
};

// Volumes of a rest and a posed copy of one closed mesh (same triangles) and their ratio. Fails with
// ClosedMeshVolume's status for either mesh; with kInvalidArgument when the two have different vertex
// counts, or when the rest volume is zero or below 1e-12 × its bounding box diagonal cubed (a flat
// mesh, or one whose inside-out parts cancel the rest, has no meaningful ratio).
Result<VolumeChange> VolumeRatio(const Points3d& rest_positions, const Points3d& posed_positions,
                                 std::span<const uint32_t> triangles);

}  // namespace rigsolve
