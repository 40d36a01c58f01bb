// rigsolve pose FILE [--animation N|NAME] [--time T | --times A:B:STEP] [--method lbs|dqs|cor|blend] -o OUT.obj|OUT.glb
#include <iostream>

#include "cli_util.h"
#include "commands.h"
#include "posing.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/obj.h"

namespace rigsolve::cli {
int RunPose(const PoseOptions& options) {
  const std::string ext = Extension(options.output);
  if (Status s = CheckOutputPath(options.output, {".obj", ".glb"}, {options.file}); !s.ok()) return Fail(s.message());
  Result<GltfDocument> doc = ReadGltf(options.file);
  if (!doc.ok()) return Fail(doc.status().message());
  if (doc->meshes.empty()) return Fail(options.file + ": has no skinned mesh to pose");

  std::vector<double> times;
  bool range = false;
  if (!options.times.empty()) {
    Result<std::vector<double>> r = ParseTimeRange(options.times);
    if (!r.ok()) return Fail(options.file + ": " + r.status().message());
    times = *r;
    range = true;
  } else if (!options.time.empty()) {
    Result<double> t = ParseTime(options.time);
    if (!t.ok()) return Fail(options.file + ": " + t.status().message());
    times = {*t};
  }
  int animation = -1;  // the rest pose unless a time or an animation is asked for
  if (!times.empty() || !options.animation.empty()) {
    Result<int> a = FindAnimation(*doc, options.animation);
    if (!a.ok()) return Fail(options.file + ": " + a.status().message());
    animation = *a;
    if (animation < 0) Warn(options.file + " has no animation; writing the rest pose");
  }
  if (times.empty()) times = {0.0};

  Result<SkinningMethod> method = ParseSkinningMethod(options.method);
  if (!method.ok()) return Fail(method.status().message());
  Result<PosableDocument> posable = PreparePosing(*doc, *method);
  if (!posable.ok()) return Fail(options.file + ": " + posable.status().message());
  // OBJ faces: every primitive's triangles, non-indexed ones spelled out (the vertex order is
  // GatherSkinnedMeshes' for a single-skin document; see io/mesh_sequence.h).
  ObjWriteOptions obj_options;
  obj_options.comment = "rigsolve pose";
  std::vector<std::vector<uint32_t>> corners;
  for (const Mesh& mesh : doc->meshes) {
    for (const MeshPrimitive& prim : mesh.primitives) corners.push_back(TriangleCorners(prim));
  }
  // What an OBJ does not hold of the file: one warning per kind, before the frames. (A posed .glb is
  // the file edited: the writer names what it could not carry.)
  if (ext == ".obj") WarnUncarried(options.output, *doc, "OBJ holds the posed skinned positions and triangles only");
  for (size_t i = 0; i < times.size(); ++i) {
    Result<PosedPrimitives> posed = PoseAt(*posable, animation, times[i]);
    if (!posed.ok()) return Fail(options.file + ": " + posed.status().message());
    if (options.volume) PrintVolumeChanges(*doc, *posed, times[i]);
    const std::string path = range ? FramePath(options.output, static_cast<int>(i)) : options.output;
    Status s = WriteFileAtomically(path, {options.file}, [&](const std::string& temp) {
      if (ext == ".obj") return WriteObj(temp, posed->positions, corners, obj_options);
      Result<GltfDocument> baked = PosedDocument(*doc, *posed);
      if (!baked.ok()) return baked.status();
      GltfWriteSummary summary;
      RIGSOLVE_RETURN_IF_ERROR(WriteGlb(temp, *baked, {}, &summary));
      if (i == 0) {
        for (const Diagnostic& loss : summary.losses) Warn(path + ": " + loss.message);
        for (const Diagnostic& repair : summary.repairs) Warn(path + ": " + repair.message);
      }
      return Status::Ok();
    });
    if (!s.ok()) return Fail(s.message());
  }
  return 0;
}

}  // namespace rigsolve::cli
