// Helpers shared by the subcommands: safe output files, argument parsing. (OBJ writing: rigsolve/io/obj.h.)
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"

namespace rigsolve::cli {

// Prints "rigsolve: <message>" to stderr and returns 1, the bad-input exit code.
int Fail(const std::string& message);
void Warn(const std::string& message);

// Writes through `write` into a temporary file beside `path`, then renames it into place, so that a
// failure never leaves a half-written output. Refuses to overwrite any of `inputs` (same file on disk).
Status WriteFileAtomically(const std::string& path, const std::vector<std::string>& inputs,
                           const std::function<Status(const std::string& temp_path)>& write);

// Checks, before any work starts, that `path` can be written as an output: not empty, one of
// `extensions` (lower case with the dot, e.g. {".glb"}; empty: any), not a folder, in a folder that
// exists and can be written, and not the same file as any of `inputs`. The message names the path.
Status CheckOutputPath(const std::string& path, const std::vector<std::string>& extensions,
                       const std::vector<std::string>& inputs = {});

// Creates `folder` and any missing parents (mkdir -p); fails naming the first one that cannot be made.
Status MakeFolders(const std::string& folder);

// Writes `doc` as a .glb at `path` atomically (WriteFileAtomically, WriteGlb: a document read from a
// file is written by editing it) and prints one warning line per kind of loss the writer reports; the
// losses are also returned in `losses` (for --report) when not null.
Status WriteGlbOutput(const std::string& path, const std::vector<std::string>& inputs, const GltfDocument& doc,
                      const GltfWriteOptions& options, std::vector<Diagnostic>* losses = nullptr);

// One warning line per kind of part of `source` (read from `file`) that an output without them does
// not carry (`what`: e.g. "OBJ holds positions and triangles only"); returned as well.
std::vector<Diagnostic> WarnUncarried(const std::string& output, const GltfDocument& source, const std::string& what);

// "1.5" -> 1.5; fails on anything that is not one finite number.
Result<double> ParseTime(const std::string& text);
// "A:B:STEP" -> A, A+STEP, ..., up to B inclusive (within 1e-9 STEP); STEP > 0, at most 100000 times.
Result<std::vector<double>> ParseTimeRange(const std::string& text);

// "out.obj" with frame 3 -> "out_0003.obj".
std::string FramePath(const std::string& path, int frame);
std::string Extension(const std::string& path);  // lower case, with the dot; "" when none

// One CSV line into fields (RFC 4180 quoting, no embedded newlines); surrounding spaces trimmed.
std::vector<std::string> SplitCsv(const std::string& line);
// A CSV file whose first line (a UTF-8 BOM allowed) must be exactly `header`: its rows with their file
// line numbers, blank lines skipped. Fails naming the file and line: cannot open (kNotFound), empty,
// another header, a row without header.size() fields (kInvalidArgument).
struct CsvRow {
  int line = 0;
  std::vector<std::string> fields;
};
Result<std::vector<CsvRow>> ReadCsv(const std::string& path, const std::vector<std::string>& header);

// One finite number; the error names `where`.
Result<double> ParseNumber(const std::string& text, const std::string& where);

}  // namespace rigsolve::cli
