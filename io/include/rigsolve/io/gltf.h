// glTF 2.0 in and out (.gltf and .glb), through Debian's tinygltf; no tinygltf type leaves io/.
//
//   Result<GltfDocument> doc = ReadGltf("CesiumMan.glb");
//   if (!doc.ok()) { std::cerr << doc.status().message() << "\n"; return 1; }
//   const Skin& skin = doc->skins[0];
//   Pose pose = RestPose(skin.skeleton);
//   SampleAnimation(doc->animations[0], skin.skeleton, 0.5, &pose);
//   ... skin doc->meshes[m].primitives[p] with the pose (see skin/lbs.h) ...
//   RIGSOLVE_RETURN_IF_ERROR(WriteGlb("out.glb", *doc));
//
// What the reader builds, following the spec:
// - One Skin per glTF skin. Its Skeleton holds the skin's joints *and* every non-joint node between them
//   and the scene root (their transforms count in world space), depth-first; source_index(j) is the glTF
//   node index. Joints without inverseBindMatrices get the identity; the extra ancestors too.
// - One Mesh per node that has both `mesh` and `skin`, in node order; its primitives (triangles only)
//   with POSITION (bind-time model space), NORMAL if present, indices, and every JOINTS_n / WEIGHTS_n set
//   merged into k = 4n influences per vertex, joint indices remapped from skin.joints slots to skeleton
//   joints. The skinned mesh node's own transform is ignored, as the spec requires, so skinning with the
//   skeleton's model space gives glTF world space. Meshes without a skin are not read (counted only).
// - Morph targets of those primitives (POSITION and NORMAL displacements; TANGENT ones pass through to
//   the writer only), the default weights (node, else mesh, else zero) and extras.targetNames.
// - Every animation, channels targeting nodes by index (translation / rotation / scale, sampled by
//   rigsolve::SampleAnimation; morph-target weights of nodes with morph targets, by SampleMorphWeights;
//   a weights channel of a node without them is skipped with a diagnostic).
// - Sparse accessors are applied; normalized integer components are decoded; every accessor's extent is
//   checked against its buffer view and buffer.
//
// ReadGltf fails (message names the file and the item) on: an unreadable file; a truncated or corrupt
// .glb; JSON that is not glTF; an accessor, buffer view or sparse block past the end of its buffer; an
// index (node, accessor, buffer view, skin, mesh, sampler) out of range; NaN/Inf in positions, normals,
// matrices, node transforms or animation keys; a node matrix that is not a TRS (shear, projective); a
// node hierarchy with a cycle or a node with two parents; a skin whose joints do not share one root;
// JOINTS_n indices past skin.joints; negative weights; animation key times that are not increasing, or
// sampler input/output counts that disagree; primitives of a mesh with different morph-target counts, a
// target's attribute of another vertex count, or default weights of another count than the targets; more than `max_accessor_elements` in one accessor.
// Weights that do not sum to one are *not* an error: they are counted in diagnostics (and the `pose`
// command renormalises them with a warning).
// - The parsed file itself (GltfDocument::source, opaque): its JSON, buffers and image bytes, and a copy
//   of the document as read. WriteGlb edits that file rather than building a new one (see WriteGlb).
// Threads: the readers and writers keep no global state; they may run concurrently on distinct
// documents (and share input bytes), with the same results as on one thread.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "rigsolve/rig/animation.h"
#include "rigsolve/rig/skeleton.h"
#include "rigsolve/rig/status.h"
#include "rigsolve/rig/types.h"
#include "rigsolve/skin/morph_targets.h"
#include "rigsolve/skin/skin_weights.h"

namespace rigsolve {

struct MeshPrimitive {
  Points3d positions;              // V x 3, bind-time model space
  Points3d normals;                // V x 3, or 0 rows when the file has none
  Points3d colors;                 // V x 3 linear RGB in [0, 1] written as COLOR_0 (the reader leaves it empty)
  std::vector<uint32_t> indices;   // F x 3 triangle corners (empty for a non-indexed primitive)
  SkinWeights weights;             // V x k, skeleton joint indices; empty for a static mesh
  int influence_sets = 0;          // how many JOINTS_n/WEIGHTS_n pairs the file held
  int source_primitive = -1;       // its index in the glTF mesh's primitives (reader); -1 for new ones
  // glTF morph targets: POSITION and NORMAL displacements (morph_targets.h). Every primitive of a mesh
  // has the same number, one per entry of Mesh::morph_weights.
  std::vector<MorphTarget> morph_targets = {};
};

struct Mesh {
  std::string name;
  int skin = -1;  // index into GltfDocument::skins, or -1 for a static (already posed) mesh
  std::vector<MeshPrimitive> primitives;
  // Default morph-target weights, one per target: the node's `weights`, else the mesh's, else zeros.
  // An animation's weights channel for source_node overrides them (SampleMorphWeights).
  std::vector<double> morph_weights = {};
  std::vector<std::string> morph_target_names = {};  // the mesh's extras.targetNames, when it has them
  // The glTF node and mesh this was read from (reader); -1 for meshes built in memory.
  int source_node = -1;
  int source_mesh = -1;
};

struct Skin {
  std::string name;
  Skeleton skeleton;
  // For each glTF skin.joints slot, its skeleton joint (the reader's remap; empty for written skins).
  std::vector<int> joint_of_slot;
  int source_skin = -1;  // the glTF skin this was read from (reader); -1 for skins built in memory
};

// A spec violation or a feature skipped while reading: a Khronos-validator-like code and a message.
struct Diagnostic {
  std::string code;     // e.g. "WEIGHTS_NON_NORMALIZED", "MORPH_WEIGHTS_SKIPPED"
  std::string message;
};

// The file a document was read from, as parsed (io/src/gltf_source.h; no tinygltf type). Shared and
// immutable: copies of a document share it.
struct GltfSource;

struct GltfDocument {
  std::vector<Skin> skins;
  std::vector<Mesh> meshes;
  std::vector<Animation> animations;
  std::vector<Diagnostic> diagnostics;
  int num_static_meshes = 0;  // meshes (node instances) without a skin, not read
  // Set by the reader; null for documents built in memory. Reset it to write a new file from the
  // document's own parts alone.
  std::shared_ptr<const GltfSource> source;
};

struct GltfReadOptions {
  // Upper bound on elements in one accessor, checked before anything is allocated.
  int64_t max_accessor_elements = int64_t{1} << 26;
};

Result<GltfDocument> ReadGltf(const std::string& path, const GltfReadOptions& options = {});
// From bytes in memory; `base_dir` resolves external buffer URIs (empty: external URIs are an error).
Result<GltfDocument> ReadGltfFromMemory(std::span<const uint8_t> bytes, const std::string& base_dir,
                                        const GltfReadOptions& options = {});

struct GltfWriteOptions {
  // Influences are written 4 per JOINTS_n/WEIGHTS_n set: the top 4 * influence_sets of each vertex,
  // renormalised. 1 gives the common JOINTS_0/WEIGHTS_0 only.
  int influence_sets = 1;
  std::string generator = "rigsolve";
};

// The parts of the file behind `document` (its source) that GltfDocument does not hold, one Diagnostic
// per kind present, code and a count in words, e.g. {"MATERIALS", "3 materials"}: materials, textures,
// images, UV sets (TEXCOORD_n), vertex colours, tangents, morph-target displacements other than
// POSITION and NORMAL, unskinned meshes, cameras, lights (KHR_lights_punctual), other extensions.
// These pass through WriteGlb's edit; a format or a write without them (OBJ, a new .glb) loses them.
// Empty for a document without a source.
std::vector<Diagnostic> GltfUncarriedParts(const GltfDocument& document);

// What a write did: whether it edited the source file, and every part of the source it could not carry
// (one Diagnostic per kind of loss, e.g. "LOSS_TANGENTS"; none when the source passed through whole).
struct GltfWriteSummary {
  bool edited_source = false;
  std::vector<Diagnostic> losses;
  // What the writer changed that the document did not: weights of the file that do not sum to one
  // (beyond float rounding) are written renormalised, as glTF requires ("WEIGHTS_RENORMALISED").
  std::vector<Diagnostic> repairs;
};

// Documents read from a file (document.source set) are written by editing that file: everything the
// document does not hold passes through as it was (materials, textures, images and samplers, every
// vertex attribute, unskinned meshes and their nodes, morph targets, cameras, lights, extensions and
// extras, node names, scenes), and only what differs from the document as read is replaced:
// - a primitive's POSITION, NORMAL, indices or weights (JOINTS_n / WEIGHTS_n, as skin slots; joints the
//   skin did not list are appended to it) when they differ, and COLOR_0 when colours are set;
// - a joint node's transform and name, a skin's inverse bind matrices, when they differ;
// - a primitive's morph-target displacements (a removed one as zeros), and a mesh's morph_weights as its
//   node's `weights`, when they differ (the target count must stay the file's);
// - animations: one equal to an animation as read passes through as it was; any other is written anew
//   (joint and morph-weight channels from the document, one per target, the later winning), keeping the
//   channels rigsolve does not read (pointer extensions) of the source animation of the same name;
//   source animations the document no longer holds are removed. A baked mesh (skin -1) is shown with
//   its morph_weights, its targets kept.
// Accessors are edited in place where nothing else shares them. Every buffer (external and data URIs
// too) goes into the .glb's binary chunk, as does every image given by a URI that the output could not
// resolve (files beside the input, data URIs). A document whose skins or meshes no longer match the file
// (a skeleton with other joints, a mesh built in memory, a removed mesh) is written as a new file below,
// and each kind of part that is lost is listed in `summary`.
//
// Documents built in memory are written as a new .glb: every skin's skeleton as a node tree (node per joint, in skeleton order; a skeleton with
// several roots gets one extra identity root node, since glTF wants a common root), each mesh as a root
// node (skinned when mesh.skin >= 0), every animation with its channels retargeted to the written nodes
// (channels whose target is in no skeleton are dropped; animations left empty are not written; rotation
// keys are normalised). Morph targets are written with their primitive, morph_weights as the mesh's
// `weights` (when one is non-zero), morph_target_names as extras.targetNames, and morph-weight channels
// whose target is a written mesh's source_node on that mesh's node. POSITION min/max are filled. The output passes the Khronos validator with 0
// errors. WriteGlb writes a temporary file beside `path` and renames it into place.
// Fails, before writing anything, with kOutOfRange when a mesh's skin is neither -1 nor a valid skin or
// a triangle index is >= V; with the weights' own Validate() status when they fail it; with kIoError
// when the OS refuses the write; and with kInvalidArgument when: influence_sets is outside 1-16; a skin's
// skeleton is empty; a mesh has no primitives or a primitive no vertices; positions, normals, transforms
// or keys hold NaN/Inf or values beyond float range; normals do not match the vertex count or are zero;
// a skinned primitive has no weights, weights for another vertex count, or a vertex whose weights are
// all zero; primitives of a mesh hold different numbers of morph targets, or morph_weights,
// morph_target_names or a morph-weight channel count another number; a non-indexed vertex count or an index count is not a multiple of 3; an animation fails
// Validate(), has negative key times, key times that collide once rounded to float, or a zero rotation;
// a name is not valid UTF-8.
Status WriteGlb(const std::string& path, const GltfDocument& document, const GltfWriteOptions& options = {},
                GltfWriteSummary* summary = nullptr);
// The same bytes, in memory.
Result<std::vector<uint8_t>> WriteGlbToMemory(const GltfDocument& document, const GltfWriteOptions& options = {},
                                              GltfWriteSummary* summary = nullptr);

}  // namespace rigsolve
