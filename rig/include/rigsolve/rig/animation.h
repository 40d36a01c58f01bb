// Animation: keyframed translation / rotation / scale channels, sampled into a Pose, and morph-target
// weight channels, sampled per mesh node.
//
//   Pose pose = RestPose(skeleton);
//   SampleAnimation(animation, skeleton, 0.5, &pose);   // channels override the joints they target
//   std::vector<double> w = mesh.morph_weights;        // the mesh's default weights (io/gltf.h)
//   SampleMorphWeights(animation, mesh.source_node, 0.5, w);   // a weights channel overrides them
//
// Channels target joints by *source index* (skeleton.source_index(j); for glTF, the node index) so that
// one animation can drive every skeleton built from the same file. Times are in seconds; outside the key
// range a channel holds its first or last value (glTF's clamping). Interpolation follows glTF 2.0:
// STEP, LINEAR (slerp for rotations, short path), CUBICSPLINE (Hermite with tangents scaled by the key
// interval; rotations renormalised).
#pragma once

#include <span>
#include <string>
#include <vector>

#include "rigsolve/rig/pose.h"
#include "rigsolve/rig/status.h"

namespace rigsolve {

enum class ChannelPath { kTranslation, kRotation, kScale };
enum class Interpolation { kStep, kLinear, kCubicSpline };

const char* ChannelPathName(ChannelPath path);
const char* InterpolationName(Interpolation interpolation);

struct AnimationChannel {
  int target = -1;  // source index of the targeted joint (glTF node index)
  ChannelPath path = ChannelPath::kRotation;
  Interpolation interpolation = Interpolation::kLinear;
  std::vector<double> times;  // K key times, strictly increasing
  // Key values, 3 (translation, scale) or 4 (rotation, x y z w) numbers each. LINEAR and STEP: K values.
  // CUBICSPLINE: 3K values, per key (in-tangent, value, out-tangent), as glTF stores them.
  std::vector<Eigen::Vector4d> values;
};

// Morph-target weights of one mesh node (glTF target path "weights"): N weights per key, one per target.
struct MorphWeightChannel {
  int target = -1;  // source index of the mesh's node (glTF node index)
  Interpolation interpolation = Interpolation::kLinear;
  std::vector<double> times;  // K key times, strictly increasing
  int num_weights = 0;        // N >= 1
  // Key values, N numbers each, key after key. LINEAR and STEP: K keys; CUBICSPLINE: 3K, per key
  // (in-tangent, value, out-tangent), as glTF stores them.
  std::vector<double> values;
};

struct Animation {
  std::string name;
  std::vector<AnimationChannel> channels;
  std::vector<MorphWeightChannel> morph_channels;

  // First and last key time over all channels, morph weights' too (0, 0 when there are none).
  double StartTime() const;
  double EndTime() const;
  // Fails (kInvalidArgument) when a channel has no keys, times are not finite and strictly increasing,
  // the value count does not match the interpolation (and N, for morph weights), or a value is not
  // finite.
  Status Validate() const;
};

// Writes the channels' values at time t into pose->local for every targeted joint of `skeleton`;
// channels whose target is not in the skeleton are skipped, joints no channel targets keep their value.
// Precondition: animation.Validate() is ok and pose has skeleton.num_joints() entries.
void SampleAnimation(const Animation& animation, const Skeleton& skeleton, double t, Pose* pose);

// Writes the weights at time t of the morph channel targeting `node` (the last one, if several) into
// `weights` and returns true; returns false, leaving `weights` as it is, when no channel targets it.
// Weights are interpolated as glTF says (STEP, LINEAR, CUBICSPLINE; held outside the key range) and not
// clamped. Precondition: animation.Validate() is ok and weights.size() is the channel's num_weights
// (a smaller span takes the first weights, a larger keeps the rest).
bool SampleMorphWeights(const Animation& animation, int node, double t, std::span<double> weights);

// A LINEAR animation with one key per pose for every joint's translation, rotation and scale.
// Fails when sizes disagree, times are not strictly increasing, or a pose has the wrong joint count.
Result<Animation> AnimationFromPoses(const Skeleton& skeleton, std::span<const double> times,
                                     std::span<const Pose> poses, std::string name = "animation");

}  // namespace rigsolve
