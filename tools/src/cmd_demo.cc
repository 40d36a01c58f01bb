// rigsolve demo: generate a skinned, animated character, pose it, and write both as .glb files.
#include <iostream>

#include "cli_util.h"
#include "commands.h"
#include "posing.h"
#include "rigsolve/io/sample_character.h"

namespace rigsolve::cli {

int RunDemo(const DemoOptions& options) {
  // The demo's folder is made with its parents: the README's default (out/demo) lies in a folder that a
  // fresh clone does not have.
  if (Status s = MakeFolders(options.out_dir); !s.ok()) return Fail(s.message());
  Result<GltfDocument> doc = MakeSampleCharacter();
  if (!doc.ok()) return Fail("sample character: " + doc.status().message());
  const std::string character = options.out_dir + "/character.glb";
  Status s = WriteFileAtomically(character, {}, [&](const std::string& temp) { return WriteGlb(temp, *doc); });
  if (!s.ok()) return Fail(s.message());

  // Read the file back (the path users take) and pose it half way through its animation.
  Result<GltfDocument> loaded = ReadGltf(character);
  if (!loaded.ok()) return Fail(loaded.status().message());
  Result<PosableDocument> posable = PreparePosing(*loaded);
  if (!posable.ok()) return Fail(posable.status().message());
  const Animation& animation = loaded->animations.at(0);
  const double t = 0.5 * (animation.StartTime() + animation.EndTime());
  Result<PosedPrimitives> posed = PoseAt(*posable, 0, t);
  if (!posed.ok()) return Fail(posed.status().message());

  const std::string posed_path = options.out_dir + "/posed.glb";
  Result<GltfDocument> baked = PosedDocument(*loaded, *posed);
  if (!baked.ok()) return Fail(baked.status().message());
  s = WriteGlbOutput(posed_path, {}, *baked, {});
  if (!s.ok()) return Fail(s.message());

  const Skeleton& skeleton = loaded->skins.at(0).skeleton;
  std::cout << "rigsolve demo: " << skeleton.num_joints() << "-joint character with "
            << loaded->meshes[0].primitives[0].positions.rows() << " vertices\n"
            << "  skinned + animated: " << character << "\n"
            << "  posed at t = " << t << " s of '" << animation.name << "' (LBS): " << posed_path << "\n";
  return 0;
}

}  // namespace rigsolve::cli
