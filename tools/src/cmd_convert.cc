// rigsolve convert IN OUT.glb: read and write back through rigsolve's own types.
#include <algorithm>

#include "cli_util.h"
#include "commands.h"
#include "rigsolve/io/gltf.h"

namespace rigsolve::cli {

int RunConvert(const ConvertOptions& options) {
  if (Extension(options.output) != ".glb") return Fail(options.output + ": the output must be a .glb file");
  Result<GltfDocument> doc = ReadGltf(options.input);
  if (!doc.ok()) return Fail(doc.status().message());
  GltfWriteOptions write;
  for (const Mesh& m : doc->meshes) {
    for (const MeshPrimitive& p : m.primitives) write.influence_sets = std::max(write.influence_sets, p.influence_sets);
  }
  Status s = WriteFileAtomically(options.output, {options.input},
                                 [&](const std::string& temp) { return WriteGlb(temp, *doc, write); });
  if (!s.ok()) return Fail(s.message());
  return 0;
}

}  // namespace rigsolve::cli
