// Wavefront OBJ meshes in and out: vertex positions and triangles, nothing else (the observed frames of
// pose and weight fitting, and the `rigsolve pose -o OUT.obj` output).
//
//   Result<ObjMesh> mesh = ReadObj("scan/frame_0003.obj");
//   if (!mesh.ok()) { std::cerr << mesh.status().message() << "\n"; return 1; }
//   // mesh->positions: V x 3, the file's space (rigsolve writes glTF world space: metres, +Y up)
//   // mesh->indices:   F x 3 triangle corners, 0-based, polygons fan-triangulated
//   RIGSOLVE_RETURN_IF_ERROR(WriteObj("copy.obj", mesh->positions, mesh->indices));
//
// Reading. Vertex order is the file's order of `v` statements; a face's corners keep their order, and a
// polygon a b c d ... becomes the fan (a b c), (a c d), ... What is read:
// - `v x y z`, `v x y z w` (w ignored) and `v x y z r g b` (colours ignored); numbers in C syntax (an
//   optional sign, decimal or exponent form; no hex), read the same in every locale;
// - `f` with corners `i`, `i/t`, `i//n` or `i/t/n` (t and n are checked to be integers, then ignored);
//   i > 0 counts from the first vertex of the file, i < 0 back from the last vertex defined before the
//   face (-1 is the latest). Positive indices may name vertices defined further down the file;
// - `#` to the end of a line is a comment; blank lines, `\r\n` line ends and a UTF-8 byte-order mark are
//   accepted;
// - every other statement of the OBJ specification is skipped without a look at its arguments: vt, vn,
//   vp, o, g, s, mg, usemtl, mtllib, l, p, the free-form geometry statements (cstype, deg, bmat, step,
//   curv, curv2, surf, parm, trim, hole, scrv, sp, end, con) and the display ones (bevel, c_interp,
//   d_interp, lod, maplib, usemap, shadow_obj, trace_obj, ctech, stech). Line continuation (`\` at the
//   end of a line) is not supported.
//
// ReadObjFromString is a pure function of its bytes (no global state, no locale, no assertion on input,
// no exception out): garbage gives a Status, never a crash or a hang. Every message starts with
// "NAME:LINE: " (NAME is the path, or `name` for text in memory) and names the item:
// - kDataLoss: a statement that is not OBJ (unknown keyword, binary bytes), a number that does not parse
//   ("1.2.3", "1e", "0x10"), a `v` with other than 3, 4 or 6 numbers, a corner that is not i, i/t, i//n
//   or i/t/n with integers;
// - kInvalidArgument: a coordinate that is NaN or Inf or outside the range of a double (1e999); a face
//   with fewer than 3 corners; index 0; more vertices or triangles than the options allow (checked in a
//   first pass that allocates nothing, before any buffer is sized); a file without any `v`
//   ("NAME: no vertices");
// - kOutOfRange: a face index past the file's vertices, or a relative index reaching before the first.
// ReadObj also fails with kIoError when the path does not exist, is not a regular file (a folder, a
// FIFO, a device) or cannot be read.
//
// Writing. `v x y z` lines for every vertex, then one `f a b c` line per triangle (1-based), after the
// options' comment as `#` lines; "\n" line ends. Numbers are written by std::to_chars, so the same in
// every locale. ObjPrecision::kFloat (the default, and what `rigsolve pose` writes) is printf's %.9g:
// 9 significant digits, the float round trip (a float written and read back, then rounded to float, is
// the same float, so glTF's float32 data loses nothing a float can hold), and for any double a relative
// error of at most 5e-9 (5 nm on a 1 m character) as ReadObj returns it. ObjPrecision::kExact writes
// the shortest text that reads back as the same double (0.1 stays "0.1"; 17 significant digits at
// most), for a bit-exact round trip of every double, -0 and denormals included; choose it for data
// that is compared exactly. The file is written beside `path` and renamed into place (as WriteGlb): a
// failure never leaves a partial file, and readers see the old file or the whole new one.
// Empty indices write no `f` line (a point set, as ReadObj returns for a file without faces), so every
// ObjMesh that ReadObj returns writes and reads back unchanged; a glTF non-indexed primitive needs its
// corners spelled out (TriangleCorners in mesh_sequence.h).
// WriteObj fails before writing anything with kInvalidArgument when a position is NaN or Inf, an index
// count is not a multiple of 3, or the parts and index lists differ in number; with kOutOfRange when an index is >= its part's vertex count; and
// with kIoError when the OS refuses the write.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve {

struct ObjMesh {
  Points3d positions;             // V x 3, in the file's space and units
  std::vector<uint32_t> indices;  // F x 3 triangle corners, 0-based; polygons fan-triangulated
};

struct ObjReadOptions {
  // Upper bounds on `v` statements and on triangles after fan triangulation (each at most 2^32 - 1,
  // since indices are uint32). Checked before the arrays are allocated.
  int64_t max_vertices = 50'000'000;
  int64_t max_triangles = 50'000'000;
};

Result<ObjMesh> ReadObj(const std::string& path, const ObjReadOptions& options = {});
Result<ObjMesh> ReadObjFromString(std::string_view text, const std::string& name = "<memory>",
                                  const ObjReadOptions& options = {});

enum class ObjPrecision {
  kFloat,  // %.9g: exact once rounded to float; relative error <= 5e-9 as a double
  kExact,  // shortest round-trip form: bit-exact for every double (up to 17 significant digits)
};

struct ObjWriteOptions {
  ObjPrecision precision = ObjPrecision::kFloat;
  std::string comment;  // when not empty, written first: "# " before each of its lines
};

// One mesh: `positions` V x 3, `indices` F x 3 triangle corners (0-based; empty: no faces).
Status WriteObj(const std::string& path, const Points3d& positions, std::span<const uint32_t> indices,
                const ObjWriteOptions& options = {});
// Several parts as one mesh: every part's vertices in order, then every part's triangles, each part's
// indices offset by the vertices of the parts before it. `indices[i]` empty: part i has no faces.
Status WriteObj(const std::string& path, const std::vector<Points3d>& positions,
                const std::vector<std::vector<uint32_t>>& indices, const ObjWriteOptions& options = {});
// The text WriteObj writes (same checks, nothing touches the disk).
Result<std::string> WriteObjToString(const std::vector<Points3d>& positions,
                                     const std::vector<std::vector<uint32_t>>& indices,
                                     const ObjWriteOptions& options = {});

}  // namespace rigsolve
