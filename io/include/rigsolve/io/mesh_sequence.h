// Mesh sequences for pose and weight fitting: a numbered set of OBJ frames, and the model's skinned
// vertices gathered in the order those frames must follow.
//
//   Result<GltfDocument> model = ReadGltf("character.glb");
//   Result<SkinnedMeshSet> set = GatherSkinnedMeshes(*model, /*skin=*/0);
//   Result<MeshSequence> seq = ReadMeshSequence("scan/frame_*.obj", set->rest.rows());
//   if (!seq.ok()) { std::cerr << seq.status().message() << "\n"; return 1; }
//   // seq->frames[f].row(v) observes set->rest.row(v), skinned by set->weights, at frame f.
//
// Frame patterns. `*`, `?` and `[...]` (fnmatch(3), as the shell, `\` escaping) are matched in the
// file-name part only ("DIR/*.obj", "frame_??.obj"); the folder part is taken literally, so a folder
// may be called "take [2]". Names starting with '.' are matched only by a pattern that starts with '.',
// as in the shell; only regular files (or links to them) count. The matches are returned as "DIR/NAME"
// (DIR exactly as written in the pattern; none when it has none), in natural order (NaturalLess):
// frame2 < frame10, 9.obj < 10.obj. A pattern without a wildcard names one file. Errors:
// kInvalidArgument for an empty pattern or one ending in '/'; kNotFound when nothing matches ("no file
// matches 'PATTERN'"), the folder does not exist, or a wildcard-free pattern names a folder; kIoError
// when the folder cannot be listed.
//
// Vertex order of the fitting commands. `rigsolve pose MODEL -o OUT.obj` writes, in this order, every
// primitive of every mesh of the document (GltfDocument::meshes order; each primitive's vertices in
// their glTF order, meshes of every skin interleaved as the document holds them). GatherSkinnedMeshes
// (doc, s) concatenates the same primitives, restricted to the meshes bound to skin s, in the same
// order. So for a document with one skin (every glTF file whose skinned meshes share one skin, as
// CesiumMan, RiggedFigure and the sample character), an OBJ written by `pose -o` has exactly the vertex
// count and order of SkinnedMeshSet::rest, and the fitting commands require observed frames to have
// that order. With several skins, the rows of skin s in a `pose -o` frame are, for every part,
// [document_first_vertex, document_first_vertex + num_vertices); SkinnedMeshSet::document_vertices is
// that frame's vertex count.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/obj.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

// True when `a` sorts before `b` in natural order: maximal runs of ASCII digits compare by value,
// everything else byte by byte, a proper prefix first; of names equal but for leading zeros, the one
// with fewer zeros in the first run where they differ comes first ("f1" < "f01"). A strict total order.
bool NaturalLess(std::string_view a, std::string_view b);

// The files `pattern` names, in natural order (see above).
Result<std::vector<std::string>> ExpandFramePattern(const std::string& pattern);

// Several files or patterns, as a shell leaves `--frames dir/*.obj` unquoted: each is expanded as above,
// and all the files are taken in natural order of their paths. One item is ExpandFramePattern(item).
// Errors: those of ExpandFramePattern for any item; kInvalidArgument for no item or a file named twice.
Result<std::vector<std::string>> ExpandFrameList(const std::vector<std::string>& items);

struct MeshSequence {
  std::vector<std::string> files;  // one per frame, in natural order
  std::vector<Points3d> frames;    // one V x 3 array per file, the files' space (as written: model space)
  std::vector<uint32_t> indices;   // F x 3 triangle corners of the first frame
};

// Reads every file of ExpandFramePattern(pattern) with ReadObj. Every frame must have `expected_vertices`
// vertices when that is >= 0, else as many as the first frame: otherwise kInvalidArgument naming the file
// and both counts. Other frames' faces are not compared. Errors of ReadObj and ExpandFramePattern pass
// through (they name the file and line).
Result<MeshSequence> ReadMeshSequence(const std::string& pattern, int expected_vertices = -1,
                                      const ObjReadOptions& options = {});
// The same over ExpandFrameList(frames).
Result<MeshSequence> ReadMeshSequence(const std::vector<std::string>& frames, int expected_vertices = -1,
                                      const ObjReadOptions& options = {});

// Every primitive of every mesh bound to one skin, as one mesh.
struct SkinnedMeshSet {
  Points3d rest;                  // V x 3, bind-time model space (MeshPrimitive::positions, concatenated)
  SkinWeights weights;            // V x k, k the largest influence count of the parts; padded slots are
                                  // joint 0 with weight 0; skeleton joint indices of doc.skins[skin]
  std::vector<uint32_t> indices;  // F x 3 corners into `rest` (non-indexed primitives get 0 1 2, 3 4 5, ...)
  struct Part {
    int mesh = 0;                   // index into GltfDocument::meshes
    int primitive = 0;              // index into that mesh's primitives
    int first_vertex = 0;           // its first row in `rest`
    int num_vertices = 0;
    int document_first_vertex = 0;  // its first row in a `rigsolve pose -o OUT.obj` frame (all meshes)
  };
  std::vector<Part> parts;  // document order
  int document_vertices = 0;  // vertices of every primitive of every mesh: the rows of a `pose -o` frame
  // The parts' morph targets over the V gathered vertices: every target of every mesh with parts, in
  // mesh order, displacing that mesh's rows only (zero elsewhere), and the meshes' default weights.
  // The character as the file shows it at rest is rest + Σ w δ (MorphedRest; what `pose` skins).
  std::vector<MorphTarget> morph_targets;
  std::vector<double> morph_weights;
};

// rest with the set's default morph weights applied (rest itself when there are none).
Points3d MorphedRest(const SkinnedMeshSet& set);

// The triangle corners of a primitive (F x 3): its indices, or 0 1 2, 3 4 5, ... when it is non-indexed
// (glTF draws consecutive vertex triples; a trailing 1 or 2 vertices make no triangle).
std::vector<uint32_t> TriangleCorners(const MeshPrimitive& primitive);

// Fails with kOutOfRange when `skin` is not an index into doc.skins; kNotFound when no mesh is bound to
// it; kInvalidArgument when a bound primitive has no vertices, weights for another vertex count or no
// weights, a non-indexed vertex count that is not a multiple of 3, an index count that is not a multiple
// of 3, or the total passes 2^31 - 1 vertices; kOutOfRange when an index is past its primitive's vertices.
Result<SkinnedMeshSet> GatherSkinnedMeshes(const GltfDocument& doc, int skin);

}  // namespace rigsolve
