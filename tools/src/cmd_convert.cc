// rigsolve convert IN OUT.glb: read and write back as one .glb (buffers and images embedded); everything
// passes through as it was (WriteGlb edits the file read).
#include <algorithm>

#include "cli_util.h"
#include "commands.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve::cli {

int RunConvert(const ConvertOptions& options) {
  if (Status s = CheckOutputPath(options.output, {".glb"}, {options.input}); !s.ok()) return Fail(s.message());
  Result<GltfDocument> doc = ReadGltf(options.input);
  if (!doc.ok()) return Fail(doc.status().message());
  GltfWriteOptions write;
  for (const Mesh& m : doc->meshes) {
    for (const MeshPrimitive& p : m.primitives) write.influence_sets = std::max(write.influence_sets, p.influence_sets);
  }
  Status s = WriteGlbOutput(options.output, {options.input}, *doc, write);
  if (!s.ok()) return Fail(s.message());
  return 0;
}

}  // namespace rigsolve::cli
