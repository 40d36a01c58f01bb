// libFuzzer target: the glTF reader on arbitrary bytes (.glb when they start with "glTF", .gltf JSON
// otherwise), through ReadGltfFromMemory with no base folder (external URIs are refused, nothing is read
// from disk). What a user does next with a document that reads is exercised too: rest-pose forward
// kinematics, animation and morph-weight sampling, morph targets and LBS of every primitive, and
// writing it back as .glb. The reader must
// return a Status for every input: never crash, leak, hang or trip a sanitizer.
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/lbs.h"
#include "rigsolve/skin/morph_targets.h"

namespace {

// Keeps the work per input small: larger documents are only read, not posed or written.
constexpr int64_t kMaxPosedVertices = 20000;

void Exercise(const rigsolve::GltfDocument& doc) {
  using namespace rigsolve;
  int64_t vertices = 0;
  for (const Mesh& m : doc.meshes) {
    for (const MeshPrimitive& p : m.primitives) vertices += p.positions.rows();
  }
  if (vertices > kMaxPosedVertices) return;
  for (const Mesh& m : doc.meshes) {
    if (m.skin < 0 || m.skin >= static_cast<int>(doc.skins.size())) __builtin_trap();  // reader contract
    const Skeleton& s = doc.skins[m.skin].skeleton;
    Pose pose = RestPose(s);
    if (!doc.animations.empty()) SampleAnimation(doc.animations[0], s, 0.5 * doc.animations[0].EndTime(), &pose);
    std::vector<Affine3<double>> model(s.num_joints()), skinning(s.num_joints());
    LocalToModel<double>(s, pose.local, model);
    SkinningMatrices<double>(s, model, skinning);
    // Morph weights at the same time, applied before skinning as `rigsolve pose` does.
    std::vector<double> morph = m.morph_weights;
    if (!doc.animations.empty()) SampleMorphWeights(doc.animations[0], m.source_node, 0.5 * doc.animations[0].EndTime(), morph);
    for (const MeshPrimitive& p : m.primitives) {
      if (p.morph_targets.size() != morph.size()) __builtin_trap();  // reader contract: one weight per target
      Points3d morphed, out;
      // Fails only on weights that overflowed in sampling (huge cubic tangents): a status, not a crash.
      if (!ApplyMorphTargets(p.positions, p.morph_targets, morph, MorphAttribute::kPositions, &morphed).ok()) continue;
      (void)SkinLbs(skinning, morphed, p.weights, &out);
    }
  }
  (void)WriteGlbToMemory(doc);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // An accessor without a buffer view (zeros plus sparse values) is allocated at its declared count:
  // the documented bound is max_accessor_elements, which callers lower for untrusted files, as here
  // (at the default, 2^26 MAT4 elements would be 8 GiB, past the fuzzer's memory limit).
  rigsolve::GltfReadOptions options;
  options.max_accessor_elements = int64_t{1} << 20;
  rigsolve::Result<rigsolve::GltfDocument> doc =
      rigsolve::ReadGltfFromMemory(std::span<const uint8_t>(data, size), /*base_dir=*/"", options);
  if (doc.ok()) Exercise(*doc);
  else if (doc.status().message().empty()) __builtin_trap();  // every failure names its cause
  return 0;
}
