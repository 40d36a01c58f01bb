// A generated rigged character for tests, examples and benchmarks: a capped cylinder skinned to a chain
// of bones, with one bending animation. No file needed, every size adjustable.
//
//   Result<GltfDocument> doc = MakeSampleCharacter({.num_bones = 4, .segments = 24});
//   if (!doc.ok()) return doc.status();
//   const Skeleton& skeleton = doc->skins[0].skeleton;        // bone_0 (root) -> bone_1 -> ...
//   const MeshPrimitive& body = doc->meshes[0].primitives[0];
//   Pose pose = RestPose(skeleton);
//   SampleAnimation(doc->animations[0], skeleton, 0.5, &pose); // the "bend" animation at t = 0.5 s
//   RIGSOLVE_RETURN_IF_ERROR(WriteGlb("sample.glb", *doc));   // opens in Blender and three.js
//
// What it builds (metres, radians, seconds; +Y up):
// - skins[0]: a chain of `num_bones` joints "bone_0" ... along +Y, the root at the origin and each bone
//   length / num_bones long. rest_local(j) is a pure translation (0, length / num_bones, 0) in the parent's
//   space (zero for the root); inverse_bind(j) is the inverse of joint j's rest model transform.
//   source_index(j) == j.
// - meshes[0] ("sample_character", skin 0), one primitive: a cylinder of `radius` from y = 0 to y = length,
//   closed by flat caps. Sides: rings_per_bone * num_bones + 1 rings of `segments` vertices; each cap: a
//   centre and its own ring of `segments` vertices (so cap normals are flat). V = (rings + 2) * segments
//   + 2 vertices, F = 2 * segments * (rings - 1) + 2 * segments triangles.
//   positions, normals: V x 3, bind-time model space (normals unit length, outward);
//   indices: F x 3, counter-clockwise seen from outside (outward winding);
//   weights: V x 4, at most two non-zero (the two bones whose centres bracket the vertex's height,
//   blended by a smoothstep; a single bone at 1 below the first centre and above the last), sum 1,
//   unused slots joint 0 weight 0; influence_sets = 1.
// - animations[0] "bend": one LINEAR rotation channel per joint, num_frames keys at t = f / fps. Joint j
//   rotates about its local Z by bend_radians * sin(2 pi f / (num_frames - 1)) (0 at the first and last
//   frame, so the clip loops; a single frame holds the rest pose).
//
// Fails (kInvalidArgument) when num_bones is not in [1, 1024], rings_per_bone < 1, segments < 3,
// num_frames < 1, length, radius or fps is not positive and finite, bend_radians is not finite, or the
// mesh would exceed 2^24 vertices.
#pragma once

#include "rigsolve/io/gltf.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

struct SampleCharacterOptions {
  int num_bones = 3;          // joints in the chain
  double length = 3.0;        // cylinder height along +Y, metres
  double radius = 0.25;       // metres
  int rings_per_bone = 8;     // side rings per bone (more rings: smoother bends)
  int segments = 16;          // vertices around each ring
  double bend_radians = 1.2;  // peak rotation of each joint about its local Z
  int num_frames = 24;        // animation keys
  double fps = 24;            // keys per second
};

Result<GltfDocument> MakeSampleCharacter(const SampleCharacterOptions& options = {});

}  // namespace rigsolve
