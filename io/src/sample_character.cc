#include "rigsolve/io/sample_character.h"

#include <cmath>
#include <numbers>
#include <string>

#include "rigsolve/rig/quaternion.h"

namespace rigsolve {
namespace {

constexpr int kMaxBones = 1024;
constexpr int64_t kMaxVertices = int64_t{1} << 24;

bool PositiveFinite(double x) { return std::isfinite(x) && x > 0; }

Status ValidateOptions(const SampleCharacterOptions& o) {
  if (o.num_bones < 1 || o.num_bones > kMaxBones) {
    return InvalidArgument("num_bones is " + std::to_string(o.num_bones) + "; expected 1 to " +
                           std::to_string(kMaxBones));
  }
  if (o.rings_per_bone < 1) return InvalidArgument("rings_per_bone is " + std::to_string(o.rings_per_bone) + "; expected >= 1");
  if (o.segments < 3) return InvalidArgument("segments is " + std::to_string(o.segments) + "; expected >= 3");
  if (o.num_frames < 1) return InvalidArgument("num_frames is " + std::to_string(o.num_frames) + "; expected >= 1");
  if (!PositiveFinite(o.length)) return InvalidArgument("length must be positive and finite");
  if (!PositiveFinite(o.radius)) return InvalidArgument("radius must be positive and finite");
  if (!PositiveFinite(o.fps)) return InvalidArgument("fps must be positive and finite");
  if (!std::isfinite(o.bend_radians)) return InvalidArgument("bend_radians must be finite");
  // 64-bit arithmetic: rings_per_bone and segments are unbounded ints.
  const int64_t rings = int64_t{o.rings_per_bone} * o.num_bones + 1;
  if (rings > kMaxVertices || (rings + 2) * o.segments + 2 > kMaxVertices) {
    return InvalidArgument("the mesh would have more than 2^24 vertices (rings_per_bone * num_bones * segments too large)");
  }
  return Status::Ok();
}

// Weights of the (at most two) bones whose centres bracket height y; bone i spans [i h, (i + 1) h].
void BoneWeights(double y, double h, int num_bones, uint16_t* joints, float* weights) {
  const double u = y / h - 0.5;  // position in units of bone centres
  if (num_bones == 1 || u <= 0) {
    joints[0] = 0;
    weights[0] = 1.0f;
    return;
  }
  if (u >= num_bones - 1) {
    joints[0] = static_cast<uint16_t>(num_bones - 1);
    weights[0] = 1.0f;
    return;
  }
  const int i0 = static_cast<int>(std::floor(u));
  const double t = u - i0;
  const double s = t * t * (3 - 2 * t);  // smoothstep: C1 across bone centres
  const float w1 = static_cast<float>(s);
  joints[0] = static_cast<uint16_t>(i0);
  weights[0] = 1.0f - w1;  // computed in float so the pair sums to 1 exactly
  joints[1] = static_cast<uint16_t>(i0 + 1);
  weights[1] = w1;
}

}  // namespace

Result<GltfDocument> MakeSampleCharacter(const SampleCharacterOptions& options) {
  RIGSOLVE_RETURN_IF_ERROR(ValidateOptions(options).WithContext("MakeSampleCharacter"));
  const int num_bones = options.num_bones;
  const double h = options.length / num_bones;
  const int segments = options.segments;
  const int rings = options.rings_per_bone * num_bones + 1;

  // Skeleton: a chain along +Y.
  RawSkeleton raw;
  for (int j = 0; j < num_bones; ++j) {
    RawJoint joint;
    joint.name = "bone_" + std::to_string(j);
    joint.parent = j == 0 ? kNoParent : j - 1;
    joint.rest_local.translation = Vector3<double>(0, j == 0 ? 0.0 : h, 0);
    // The rest model transform is a translation by (0, j h, 0).
    joint.inverse_bind = Affine3<double>::Identity();
    joint.inverse_bind.translation() = Vector3<double>(0, -j * h, 0);
    raw.joints.push_back(std::move(joint));
  }
  Result<Skeleton> skeleton = Skeleton::Build(raw);
  if (!skeleton.ok()) return skeleton.status().WithContext("MakeSampleCharacter");

  // Mesh: side rings, then the bottom cap (centre + ring), then the top cap.
  const int num_vertices = (rings + 2) * segments + 2;
  MeshPrimitive prim;
  prim.positions.resize(num_vertices, 3);
  prim.normals.resize(num_vertices, 3);
  prim.weights = SkinWeights::Zeros(num_vertices, 4);
  prim.influence_sets = 1;
  int v = 0;
  auto add_vertex = [&](const Vector3<double>& p, const Vector3<double>& n) {
    prim.positions.row(v) = p.transpose();
    prim.normals.row(v) = n.transpose();
    BoneWeights(p.y(), h, num_bones, &prim.weights.joint(v, 0), &prim.weights.weight(v, 0));
    return v++;
  };
  auto ring_point = [&](int s, double y) {
    const double theta = 2 * std::numbers::pi * s / segments;
    return Vector3<double>(options.radius * std::cos(theta), y, options.radius * std::sin(theta));
  };
  for (int r = 0; r < rings; ++r) {
    const double y = options.length * r / (rings - 1);
    for (int s = 0; s < segments; ++s) {
      const Vector3<double> p = ring_point(s, y);
      add_vertex(p, Vector3<double>(p.x(), 0, p.z()).normalized());
    }
  }
  const int bottom_centre = add_vertex(Vector3<double>::Zero(), -Vector3<double>::UnitY());
  const int bottom_ring = v;
  for (int s = 0; s < segments; ++s) add_vertex(ring_point(s, 0), -Vector3<double>::UnitY());
  const int top_centre = add_vertex(Vector3<double>(0, options.length, 0), Vector3<double>::UnitY());
  const int top_ring = v;
  for (int s = 0; s < segments; ++s) add_vertex(ring_point(s, options.length), Vector3<double>::UnitY());

  // Winding: with theta increasing from +X towards +Z, (lower_s, upper_s, lower_s+1) faces outward.
  auto& idx = prim.indices;
  idx.reserve(static_cast<size_t>(6) * segments * rings);
  auto tri = [&idx](int a, int b, int c) {
    idx.push_back(static_cast<uint32_t>(a));
    idx.push_back(static_cast<uint32_t>(b));
    idx.push_back(static_cast<uint32_t>(c));
  };
  for (int r = 0; r + 1 < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const int s1 = (s + 1) % segments;
      const int a0 = r * segments + s, a1 = r * segments + s1;
      const int b0 = (r + 1) * segments + s, b1 = (r + 1) * segments + s1;
      tri(a0, b0, a1);
      tri(a1, b0, b1);
    }
  }
  for (int s = 0; s < segments; ++s) {
    const int s1 = (s + 1) % segments;
    tri(bottom_centre, bottom_ring + s, bottom_ring + s1);  // faces -Y
    tri(top_centre, top_ring + s1, top_ring + s);           // faces +Y
  }

  // Animation: every joint bends about its local Z, one sine period over the clip.
  Animation bend;
  bend.name = "bend";
  for (int j = 0; j < num_bones; ++j) {
    AnimationChannel c;
    c.target = skeleton->source_index(j);
    c.path = ChannelPath::kRotation;
    c.interpolation = Interpolation::kLinear;
    for (int f = 0; f < options.num_frames; ++f) {
      const double phase = options.num_frames > 1 ? 2 * std::numbers::pi * f / (options.num_frames - 1) : 0.0;
      const double angle = options.bend_radians * std::sin(phase);
      c.times.push_back(f / options.fps);
      c.values.push_back(AngleAxisToQuaternion(Vector3<double>(0, 0, angle)).coeffs());
    }
    bend.channels.push_back(std::move(c));
  }

  GltfDocument doc;
  Skin skin;
  skin.name = "sample_skin";
  skin.skeleton = std::move(skeleton).value();
  doc.skins.push_back(std::move(skin));
  Mesh mesh;
  mesh.name = "sample_character";
  mesh.skin = 0;
  mesh.primitives.push_back(std::move(prim));
  doc.meshes.push_back(std::move(mesh));
  doc.animations.push_back(std::move(bend));
  return doc;
}

}  // namespace rigsolve
