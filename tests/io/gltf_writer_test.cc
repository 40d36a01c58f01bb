// glTF writer and the generated sample character: round trips through the reader (skeleton, mesh,
// weights, animation, posing), the file layout the spec asks for, and one case per failure the writer
// reports, each checked for its code and for a message naming the problem. Every .glb written here goes
// to RIGSOLVE_TEST_OUTPUT, where a later CTest step runs the Khronos validator over it.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "rigsolve/io/gltf.h"
#include "rigsolve/io/sample_character.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/rig/quaternion.h"
#include "rigsolve/skin/lbs.h"

namespace rigsolve {
namespace {

namespace fs = std::filesystem;

std::string OutputPath(const std::string& name) { return (fs::path(RIGSOLVE_TEST_OUTPUT) / name).string(); }

std::vector<uint8_t> ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Leftover temporaries of the atomic write (".NAME.tmp-...") in a folder.
// Temporary files left in `dir` whose name contains `stem` (tests run in parallel processes, so each
// counts only its own files).
int CountTemporaries(const fs::path& dir, const std::string& stem = "") {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.find(".tmp-") != std::string::npos && name.find(stem) != std::string::npos) ++n;
  }
  return n;
}

// A small sample character, fast to write and read.
GltfDocument SmallSample() {
  SampleCharacterOptions o;
  o.rings_per_bone = 2;
  o.segments = 6;
  o.num_frames = 5;
  Result<GltfDocument> doc = MakeSampleCharacter(o);
  EXPECT_TRUE(doc.ok()) << doc.status().ToString();
  return std::move(doc).value();
}

Skeleton BuildSkeleton(const RawSkeleton& raw) {
  Result<Skeleton> s = Skeleton::Build(raw);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(s).value() : Skeleton();
}

// Writes to memory and to RIGSOLVE_TEST_OUTPUT/name, checks both agree, and reads the bytes back.
Result<GltfDocument> RoundTrip(const GltfDocument& doc, const std::string& name, const GltfWriteOptions& options = {},
                               std::vector<uint8_t>* bytes_out = nullptr) {
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(doc, options);
  if (!bytes.ok()) return bytes.status();
  const std::string path = OutputPath(name);
  Status written = WriteGlb(path, doc, options);
  if (!written.ok()) return written;
  EXPECT_EQ(ReadFileBytes(path), *bytes) << "WriteGlb and WriteGlbToMemory disagree for " << name;
  if (bytes_out != nullptr) *bytes_out = *bytes;
  return ReadGltfFromMemory(*bytes, "");
}

// The JSON chunk of a .glb, after checking the container's header and chunk lengths.
nlohmann::json GlbJson(const std::vector<uint8_t>& glb, size_t* bin_length = nullptr) {
  auto u32 = [&](size_t at) {
    uint32_t v;
    std::memcpy(&v, glb.data() + at, 4);
    return v;
  };
  EXPECT_GE(glb.size(), 20u);
  if (glb.size() < 20) return {};
  EXPECT_EQ(std::memcmp(glb.data(), "glTF", 4), 0);
  EXPECT_EQ(u32(4), 2u);
  EXPECT_EQ(u32(8), glb.size());
  const uint32_t json_length = u32(12);
  EXPECT_EQ(u32(16), 0x4E4F534Au);
  EXPECT_EQ(json_length % 4, 0u);
  const size_t bin_at = 20 + json_length;
  if (bin_length != nullptr) *bin_length = 0;
  if (bin_at < glb.size()) {
    EXPECT_EQ(u32(bin_at + 4), 0x004E4942u);
    EXPECT_EQ(bin_at + 8 + u32(bin_at), glb.size());
    if (bin_length != nullptr) *bin_length = u32(bin_at);
  }
  return nlohmann::json::parse(glb.begin() + 20, glb.begin() + bin_at);
}

// Per vertex, joint -> weight over the non-zero influences.
std::vector<std::map<int, double>> DenseWeights(const SkinWeights& w) {
  std::vector<std::map<int, double>> out(w.num_vertices());
  for (int v = 0; v < w.num_vertices(); ++v) {
    for (int i = 0; i < w.influences; ++i) {
      if (w.weight(v, i) != 0) out[v][w.joint(v, i)] += w.weight(v, i);
    }
  }
  return out;
}

void ExpectWeightsNear(const std::vector<std::map<int, double>>& a, const std::vector<std::map<int, double>>& b,
                       double tolerance) {
  ASSERT_EQ(a.size(), b.size());
  int bad = 0;
  for (size_t v = 0; v < a.size() && bad < 5; ++v) {
    bool same = a[v].size() == b[v].size();
    for (const auto& [j, w] : a[v]) {
      auto it = b[v].find(j);
      same = same && it != b[v].end() && std::abs(it->second - w) <= tolerance;
    }
    if (!same) {
      ++bad;
      ADD_FAILURE() << "vertex " << v << ": weights differ";
    }
  }
}

// Elementwise equality to float precision (4 ulps), reporting the first few mismatches.
template <typename A, typename B>
void ExpectFloatEq(const A& a, const B& b, const std::string& what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  int bad = 0;
  for (Eigen::Index r = 0; r < a.rows(); ++r) {
    for (Eigen::Index c = 0; c < a.cols(); ++c) {
      const ::testing::internal::FloatingPoint<float> x(static_cast<float>(a(r, c))), y(static_cast<float>(b(r, c)));
      if (!x.AlmostEquals(y) && bad++ < 5) {
        ADD_FAILURE() << what << "(" << r << ", " << c << "): " << a(r, c) << " vs " << b(r, c);
      }
    }
  }
}

Points3d PosedVertices(const Skeleton& s, const Animation* animation, const MeshPrimitive& p, double t) {
  Pose pose = RestPose(s);
  if (animation != nullptr) SampleAnimation(*animation, s, t, &pose);
  std::vector<Affine3<double>> model(s.num_joints()), skinning(s.num_joints());
  LocalToModel<double>(s, pose.local, model);
  SkinningMatrices<double>(s, model, skinning);
  Points3d out;
  Status status = SkinLbs(skinning, p.positions, p.weights, &out);
  EXPECT_TRUE(status.ok()) << status.ToString();
  return out;
}

// ---------------------------------------------------------------------------------------------------
// The sample character itself.

TEST(SampleCharacterResult, ClosedOutwardCylinder) {
  SampleCharacterOptions o;
  Result<GltfDocument> doc = MakeSampleCharacter(o);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const MeshPrimitive& p = doc->meshes[0].primitives[0];
  const int rings = o.rings_per_bone * o.num_bones + 1;
  ASSERT_EQ(p.positions.rows(), (rings + 2) * o.segments + 2);
  ASSERT_EQ(p.normals.rows(), p.positions.rows());
  ASSERT_EQ(p.indices.size() % 3, 0u);
  EXPECT_EQ(p.indices.size() / 3, static_cast<size_t>(2 * o.segments * (rings - 1) + 2 * o.segments));

  // Weld by position: every directed edge must appear once and its reverse once (closed, consistently
  // wound), and the signed volume must be the prism's (positive: outward winding).
  std::map<std::tuple<long, long, long>, int> weld;
  std::vector<int> id(p.positions.rows());
  for (Eigen::Index v = 0; v < p.positions.rows(); ++v) {
    const auto key = std::make_tuple(std::lround(p.positions(v, 0) * 1e6), std::lround(p.positions(v, 1) * 1e6),
                                     std::lround(p.positions(v, 2) * 1e6));
    id[v] = weld.emplace(key, static_cast<int>(weld.size())).first->second;
  }
  std::map<std::pair<int, int>, int> edges;
  double volume = 0;
  for (size_t f = 0; f < p.indices.size(); f += 3) {
    const uint32_t a = p.indices[f], b = p.indices[f + 1], c = p.indices[f + 2];
    const Vector3<double> pa = p.positions.row(a), pb = p.positions.row(b), pc = p.positions.row(c);
    volume += pa.dot(pb.cross(pc)) / 6;
    const Vector3<double> face = (pb - pa).cross(pc - pa);
    EXPECT_GT(face.dot(p.normals.row(a).transpose() + p.normals.row(b).transpose() + p.normals.row(c).transpose()), 0)
        << "triangle " << f / 3 << " faces against its normals";
    for (auto [u, w] : {std::pair(a, b), std::pair(b, c), std::pair(c, a)}) ++edges[{id[u], id[w]}];
  }
  for (const auto& [e, n] : edges) {
    EXPECT_EQ(n, 1) << "edge " << e.first << "-" << e.second;
    auto reverse = edges.find({e.second, e.first});
    EXPECT_TRUE(reverse != edges.end() && reverse->second == 1) << "edge " << e.first << "-" << e.second << " is open";
  }
  const double expected = 0.5 * o.segments * o.radius * o.radius * std::sin(2 * std::numbers::pi / o.segments) * o.length;
  EXPECT_NEAR(volume, expected, 1e-9);

  for (Eigen::Index v = 0; v < p.normals.rows(); ++v) EXPECT_NEAR(p.normals.row(v).norm(), 1.0, 1e-12);
  EXPECT_NEAR(p.positions.col(1).minCoeff(), 0.0, 1e-12);
  EXPECT_NEAR(p.positions.col(1).maxCoeff(), o.length, 1e-12);
}

TEST(SampleCharacterResult, SkeletonWeightsAndBend) {
  SampleCharacterOptions o;
  o.num_bones = 4;
  Result<GltfDocument> doc = MakeSampleCharacter(o);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  const Skeleton& s = doc->skins[0].skeleton;
  ASSERT_EQ(s.num_joints(), 4);
  std::vector<Affine3<double>> model(4);
  LocalToModel<double>(s, s.rest_locals(), model);
  for (int j = 0; j < 4; ++j) {
    EXPECT_EQ(s.name(j), "bone_" + std::to_string(j));
    EXPECT_EQ(s.parent(j), j - 1);
    EXPECT_EQ(s.source_index(j), j);
    EXPECT_NEAR(model[j].translation().y(), j * o.length / 4, 1e-12);
    EXPECT_TRUE((model[j] * s.inverse_bind(j)).matrix().isApprox(Affine3<double>::Identity().matrix(), 1e-12));
  }
  const MeshPrimitive& p = doc->meshes[0].primitives[0];
  ASSERT_TRUE(p.weights.Validate(4).ok());
  const WeightSumStats stats = p.weights.SumStats(1e-6);
  EXPECT_EQ(stats.num_unnormalized, 0);
  for (const auto& row : DenseWeights(p.weights)) {
    ASSERT_GE(row.size(), 1u);
    ASSERT_LE(row.size(), 2u);
    if (row.size() == 2) {
      EXPECT_EQ(row.rbegin()->first - row.begin()->first, 1);  // neighbouring bones
    }
  }

  // The rest pose reproduces the bind mesh; the animation holds rest at both ends and bends mid-clip.
  ASSERT_EQ(doc->animations.size(), 1u);
  const Animation& bend = doc->animations[0];
  EXPECT_EQ(bend.name, "bend");
  ASSERT_TRUE(bend.Validate().ok());
  ASSERT_EQ(bend.channels.size(), 4u);
  double peak = 0;
  for (const AnimationChannel& c : bend.channels) {
    EXPECT_EQ(c.path, ChannelPath::kRotation);
    EXPECT_EQ(c.interpolation, Interpolation::kLinear);
    ASSERT_EQ(c.times.size(), static_cast<size_t>(o.num_frames));
    EXPECT_DOUBLE_EQ(c.times.back(), (o.num_frames - 1) / o.fps);
    for (const auto& q : c.values) {
      EXPECT_NEAR(q.norm(), 1.0, 1e-12);
      EXPECT_NEAR(q.x(), 0.0, 1e-15);  // about Z only
      EXPECT_NEAR(q.y(), 0.0, 1e-15);
      peak = std::max(peak, QuaternionToAngleAxis(Quaternion<double>(q)).norm());
    }
  }
  EXPECT_LE(peak, o.bend_radians + 1e-12);
  EXPECT_GT(peak, 0.9 * o.bend_radians);
  EXPECT_LT((PosedVertices(s, &bend, p, 0.0) - p.positions).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((PosedVertices(s, &bend, p, bend.EndTime()) - p.positions).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT((PosedVertices(s, &bend, p, bend.EndTime() / 4) - p.positions).cwiseAbs().maxCoeff(), 0.5);
}

TEST(SampleCharacterValidity, RejectsBadOptions) {
  const std::vector<std::pair<std::string, std::function<void(SampleCharacterOptions*)>>> cases = {
      {"num_bones", [](SampleCharacterOptions* o) { o->num_bones = 0; }},
      {"num_bones", [](SampleCharacterOptions* o) { o->num_bones = 5000; }},
      {"length", [](SampleCharacterOptions* o) { o->length = 0; }},
      {"radius", [](SampleCharacterOptions* o) { o->radius = std::numeric_limits<double>::quiet_NaN(); }},
      {"rings_per_bone", [](SampleCharacterOptions* o) { o->rings_per_bone = 0; }},
      {"segments", [](SampleCharacterOptions* o) { o->segments = 2; }},
      {"bend_radians", [](SampleCharacterOptions* o) { o->bend_radians = std::numeric_limits<double>::infinity(); }},
      {"num_frames", [](SampleCharacterOptions* o) { o->num_frames = 0; }},
      {"fps", [](SampleCharacterOptions* o) { o->fps = -24; }},
      {"2^24", [](SampleCharacterOptions* o) { o->rings_per_bone = 1 << 20; o->segments = 1 << 10; }},
  };
  for (const auto& [needle, mutate] : cases) {
    SampleCharacterOptions o;
    mutate(&o);
    Result<GltfDocument> doc = MakeSampleCharacter(o);
    ASSERT_FALSE(doc.ok()) << needle;
    EXPECT_EQ(doc.status().code(), StatusCode::kInvalidArgument) << needle;
    EXPECT_NE(doc.status().message().find(needle), std::string::npos) << doc.status().message();
  }
  // One bone and one frame are fine.
  SampleCharacterOptions o;
  o.num_bones = 1;
  o.num_frames = 1;
  Result<GltfDocument> doc = MakeSampleCharacter(o);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  EXPECT_TRUE(doc->animations[0].Validate().ok());
  Result<GltfDocument> back = RoundTrip(*doc, "sample_one_bone.glb");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
}

// ---------------------------------------------------------------------------------------------------
// Round trips through the reader.

TEST(GltfWriterResult, RoundTripSampleCharacter) {
  Result<GltfDocument> made = MakeSampleCharacter();
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  const GltfDocument& doc = *made;
  Result<GltfDocument> back = RoundTrip(doc, "sample_character.glb");
  ASSERT_TRUE(back.ok()) << back.status().ToString();

  ASSERT_EQ(back->skins.size(), 1u);
  EXPECT_EQ(back->skins[0].name, "sample_skin");
  const Skeleton& a = doc.skins[0].skeleton;
  const Skeleton& b = back->skins[0].skeleton;
  ASSERT_EQ(b.num_joints(), a.num_joints());
  for (int j = 0; j < a.num_joints(); ++j) {
    SCOPED_TRACE("joint " + std::to_string(j));
    EXPECT_EQ(b.name(j), a.name(j));
    EXPECT_EQ(b.parent(j), a.parent(j));
    ExpectFloatEq(b.rest_local(j).translation, a.rest_local(j).translation, "translation");
    ExpectFloatEq(b.rest_local(j).rotation.coeffs(), a.rest_local(j).rotation.coeffs(), "rotation");
    ExpectFloatEq(b.rest_local(j).scale, a.rest_local(j).scale, "scale");
    ExpectFloatEq(b.inverse_bind(j).matrix(), a.inverse_bind(j).matrix(), "inverse bind");
  }

  ASSERT_EQ(back->meshes.size(), 1u);
  EXPECT_EQ(back->meshes[0].name, "sample_character");
  EXPECT_EQ(back->meshes[0].skin, 0);
  ASSERT_EQ(back->meshes[0].primitives.size(), 1u);
  const MeshPrimitive& p = doc.meshes[0].primitives[0];
  const MeshPrimitive& q = back->meshes[0].primitives[0];
  ExpectFloatEq(q.positions, p.positions, "position");
  ExpectFloatEq(q.normals, p.normals, "normal");
  EXPECT_EQ(q.indices, p.indices);
  EXPECT_EQ(q.influence_sets, 1);
  EXPECT_EQ(q.weights.influences, 4);
  ExpectWeightsNear(DenseWeights(q.weights), DenseWeights(p.weights), 1e-6);
  for (size_t i = 0; i < q.weights.weights.size(); ++i) {
    if (q.weights.weights[i] == 0) {
      EXPECT_EQ(q.weights.joints[i], 0) << "slot " << i;
    }
  }

  ASSERT_EQ(back->animations.size(), 1u);
  const Animation& x = doc.animations[0];
  const Animation& y = back->animations[0];
  EXPECT_EQ(y.name, "bend");
  ASSERT_EQ(y.channels.size(), x.channels.size());
  for (size_t c = 0; c < x.channels.size(); ++c) {
    SCOPED_TRACE("channel " + std::to_string(c));
    const AnimationChannel& cx = x.channels[c];
    const AnimationChannel& cy = y.channels[c];
    // Targets are node indices in the file: compare the joints they name.
    ASSERT_GE(b.FindSource(cy.target), 0);
    EXPECT_EQ(b.name(b.FindSource(cy.target)), a.name(a.FindSource(cx.target)));
    EXPECT_EQ(cy.path, cx.path);
    EXPECT_EQ(cy.interpolation, cx.interpolation);
    ASSERT_EQ(cy.times.size(), cx.times.size());
    ASSERT_EQ(cy.values.size(), cx.values.size());
    for (size_t k = 0; k < cx.times.size(); ++k) EXPECT_FLOAT_EQ(cy.times[k], cx.times[k]);
    for (size_t k = 0; k < cx.values.size(); ++k) ExpectFloatEq(cy.values[k], cx.values[k], "value");
  }
}

TEST(GltfWriterResult, PosingMatchesAfterRoundTrip) {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 5, .bend_radians = 0.9, .num_frames = 30});
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  Result<GltfDocument> back = RoundTrip(*made, "sample_character_5_bones.glb");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const Animation& anim = made->animations[0];
  double moved = 0;
  for (int i = 0; i <= 20; ++i) {
    const double t = anim.EndTime() * i / 20 + 0.013;  // off the keys too
    const Points3d before = PosedVertices(made->skins[0].skeleton, &anim, made->meshes[0].primitives[0], t);
    const Points3d after =
        PosedVertices(back->skins[0].skeleton, &back->animations[0], back->meshes[0].primitives[0], t);
    EXPECT_LT((after - before).cwiseAbs().maxCoeff(), 2e-5) << "t = " << t;
    moved = std::max(moved, (before - made->meshes[0].primitives[0].positions).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(moved, 1.0);  // the comparison saw real bends, not only the rest pose
}

// Twelve distinct weights per vertex: the writer keeps the largest 4 * influence_sets, renormalised.
TEST(GltfWriterResult, InfluenceSetsKeepTheLargestWeights) {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 12, .rings_per_bone = 1, .segments = 5});
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  GltfDocument doc = std::move(made).value();
  SkinWeights& w = doc.meshes[0].primitives[0].weights;
  const int nv = w.num_vertices();
  w = SkinWeights::Zeros(nv, 12);
  for (int v = 0; v < nv; ++v) {
    for (int i = 0; i < 12; ++i) {
      w.joint(v, i) = static_cast<uint16_t>(i);
      w.weight(v, i) = static_cast<float>(1 + (v + 5 * i) % 12);  // a permutation of 1 .. 12
    }
  }
  for (int sets : {1, 2}) {
    SCOPED_TRACE("influence_sets = " + std::to_string(sets));
    const int k = 4 * sets;
    std::vector<uint8_t> bytes;
    Result<GltfDocument> back =
        RoundTrip(doc, "influences_" + std::to_string(k) + ".glb", {.influence_sets = sets}, &bytes);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    const MeshPrimitive& q = back->meshes[0].primitives[0];
    EXPECT_EQ(q.influence_sets, sets);
    EXPECT_EQ(q.weights.influences, k);
    const nlohmann::json j = GlbJson(bytes);
    const auto& attributes = j["meshes"][0]["primitives"][0]["attributes"];
    for (int s = 0; s < 3; ++s) {
      EXPECT_EQ(attributes.contains("JOINTS_" + std::to_string(s)), s < sets);
      EXPECT_EQ(attributes.contains("WEIGHTS_" + std::to_string(s)), s < sets);
    }
    std::vector<std::map<int, double>> expected(nv);
    const double total = (12 + (12 - k + 1)) * k / 2.0;  // the sum of the k largest of 1 .. 12
    for (int v = 0; v < nv; ++v) {
      for (int i = 0; i < 12; ++i) {
        const int rank = (v + 5 * i) % 12;  // weight - 1
        if (rank >= 12 - k) expected[v][i] = (rank + 1) / total;
      }
    }
    ExpectWeightsNear(DenseWeights(q.weights), expected, 1e-6);
  }
}

TEST(GltfWriterResult, MergesDuplicateJointsAndNormalises) {
  GltfDocument doc = SmallSample();
  SkinWeights& w = doc.meshes[0].primitives[0].weights;
  const int nv = w.num_vertices();
  w = SkinWeights::Zeros(nv, 6);
  for (int v = 0; v < nv; ++v) {
    // Joint 1 twice (0.5 + 0.5), joint 2 once (1.5), joint 0 at zero weight, joint 2 again at 0.5;
    // nothing sums to one. Expected: joint 2 -> 2/3, joint 1 -> 1/3.
    const uint16_t joints[6] = {1, 2, 0, 1, 2, 0};
    const float weights[6] = {0.5f, 1.5f, 0.0f, 0.5f, 0.5f, 0.0f};
    for (int i = 0; i < 6; ++i) {
      w.joint(v, i) = joints[i];
      w.weight(v, i) = weights[i];
    }
  }
  Result<GltfDocument> back = RoundTrip(doc, "merged_weights.glb");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const SkinWeights& q = back->meshes[0].primitives[0].weights;
  ASSERT_EQ(q.influences, 4);
  for (int v = 0; v < nv; ++v) {
    EXPECT_EQ(q.joint(v, 0), 2);
    EXPECT_NEAR(q.weight(v, 0), 2.0 / 3, 1e-7);
    EXPECT_EQ(q.joint(v, 1), 1);
    EXPECT_NEAR(q.weight(v, 1), 1.0 / 3, 1e-7);
    for (int i = 2; i < 4; ++i) {
      EXPECT_EQ(q.weight(v, i), 0.0f);
      EXPECT_EQ(q.joint(v, i), 0);
    }
  }
}

// Animations retarget by source index: a channel reaches every skin whose skeleton holds its target, and
// channels on joints of no skeleton are dropped. STEP, CUBICSPLINE and per-path widths survive.
TEST(GltfWriterResult, RetargetsChannelsBySourceIndex) {
  auto chain = [](const std::string& a, const std::string& b, int source_a, int source_b) {
    RawSkeleton raw;
    raw.joints.push_back({a, kNoParent, Transform<double>::Identity(), Affine3<double>::Identity(), source_a});
    Transform<double> up;
    up.translation = Vector3<double>(0, 1, 0);
    Affine3<double> ibm = Affine3<double>::Identity();
    ibm.translation() = Vector3<double>(0, -1, 0);
    raw.joints.push_back({b, 0, up, ibm, source_b});
    return raw;
  };
  auto triangle = [](int skin) {
    Mesh m;
    m.name = "triangle_" + std::to_string(skin);
    m.skin = skin;
    MeshPrimitive p;
    p.positions.resize(3, 3);
    p.positions << 0, 0, 0, 1, 1, 0, 0, 2, 0;
    p.indices = {0, 1, 2};
    p.weights = SkinWeights::Zeros(3, 2);
    p.weights.weight(0, 0) = 1;
    p.weights.weight(1, 0) = 0.5f;
    p.weights.joint(1, 1) = 1;
    p.weights.weight(1, 1) = 0.5f;
    p.weights.joint(2, 0) = 1;
    p.weights.weight(2, 0) = 1;
    m.primitives.push_back(p);
    return m;
  };
  GltfDocument doc;
  doc.skins.push_back({"left", BuildSkeleton(chain("hip", "knee", 10, 11)), {}});
  doc.skins.push_back({"right", BuildSkeleton(chain("hip", "knee", 11, 12)), {}});
  doc.meshes = {triangle(0), triangle(1)};
  Animation anim;
  anim.name = "mixed";
  // Rotation of source 11: the knee of "left" and the hip of "right".
  AnimationChannel rot;
  rot.target = 11;
  rot.path = ChannelPath::kRotation;
  rot.interpolation = Interpolation::kCubicSpline;
  rot.times = {0.0, 0.5, 1.25};
  const Quaternion<double> qs[3] = {Quaternion<double>::Identity(), AngleAxisToQuaternion(Vector3<double>(0, 0, 0.7)),
                                    AngleAxisToQuaternion(Vector3<double>(0.3, 0, -0.4))};
  for (int k = 0; k < 3; ++k) {
    rot.values.push_back(Eigen::Vector4d(0.1 * k, -0.2, 0.05, 0.0));  // in-tangent
    rot.values.push_back(qs[k].coeffs());
    rot.values.push_back(Eigen::Vector4d(0.0, 0.3, -0.1 * k, 0.2));   // out-tangent
  }
  AnimationChannel step;
  step.target = 10;
  step.path = ChannelPath::kTranslation;
  step.interpolation = Interpolation::kStep;
  step.times = {0.0, 0.5, 1.25};  // the same times: one shared input accessor
  step.values = {Eigen::Vector4d(0, 0, 0, 0), Eigen::Vector4d(0.25, 0, 0, 0), Eigen::Vector4d(0.5, -0.125, 1, 0)};
  AnimationChannel scale;
  scale.target = 12;
  scale.path = ChannelPath::kScale;
  scale.times = {0.2, 1.0};
  scale.values = {Eigen::Vector4d(1, 1, 1, 0), Eigen::Vector4d(1.5, 0.5, 1, 0)};
  AnimationChannel orphan = step;
  orphan.target = 99;  // in no skeleton
  anim.channels = {rot, step, scale, orphan};
  doc.animations.push_back(anim);
  Animation unused;
  unused.name = "nobody";
  unused.channels = {orphan};
  doc.animations.push_back(unused);  // every channel dropped: the animation is not written

  std::vector<uint8_t> bytes;
  Result<GltfDocument> back = RoundTrip(doc, "retargeted.glb", {}, &bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const nlohmann::json j = GlbJson(bytes);
  ASSERT_EQ(j["animations"].size(), 1u);
  EXPECT_EQ(j["animations"][0]["channels"].size(), 4u);  // rot twice, step, scale
  EXPECT_EQ(j["animations"][0]["samplers"].size(), 3u);  // rot's sampler shared
  std::set<int> inputs;
  for (const auto& s : j["animations"][0]["samplers"]) inputs.insert(s["input"].get<int>());
  EXPECT_EQ(inputs.size(), 2u);

  ASSERT_EQ(back->animations.size(), 1u);
  const Animation& y = back->animations[0];
  ASSERT_EQ(y.channels.size(), 4u);
  // Each written channel, identified by (skin, joint name, path), carries its source channel's keys.
  struct Expect { int skin; std::string joint; const AnimationChannel* source; };
  const std::vector<Expect> expected = {{0, "knee", &rot}, {1, "hip", &rot}, {0, "hip", &step}, {1, "knee", &scale}};
  for (const Expect& e : expected) {
    SCOPED_TRACE(e.joint + " of skin " + std::to_string(e.skin) + " " + ChannelPathName(e.source->path));
    const Skeleton& s = back->skins[e.skin].skeleton;
    const AnimationChannel* found = nullptr;
    for (const AnimationChannel& c : y.channels) {
      const int joint = s.FindSource(c.target);
      if (joint >= 0 && s.name(joint) == e.joint && c.path == e.source->path) found = &c;
    }
    ASSERT_NE(found, nullptr);
    EXPECT_EQ(found->interpolation, e.source->interpolation);
    ASSERT_EQ(found->times.size(), e.source->times.size());
    for (size_t k = 0; k < found->times.size(); ++k) EXPECT_FLOAT_EQ(found->times[k], e.source->times[k]);
    ASSERT_EQ(found->values.size(), e.source->values.size());
    const int width = e.source->path == ChannelPath::kRotation ? 4 : 3;
    for (size_t k = 0; k < found->values.size(); ++k) {
      ExpectFloatEq(found->values[k].head(width), e.source->values[k].head(width), "value");
    }
  }

  // Both skins pose alike before and after.
  for (int s = 0; s < 2; ++s) {
    for (double t : {0.0, 0.3, 0.7, 1.1, 2.0}) {
      const Points3d before = PosedVertices(doc.skins[s].skeleton, &anim, doc.meshes[s].primitives[0], t);
      const Points3d after = PosedVertices(back->skins[s].skeleton, &y, back->meshes[s].primitives[0], t);
      EXPECT_LT((after - before).cwiseAbs().maxCoeff(), 1e-5) << "skin " << s << " t = " << t;
    }
  }
}

// Inputs rigsolve accepts but glTF forbids are written in the equivalent allowed form: a rotation key that
// is not unit is normalised (the sampler normalises anyway), a one-key CUBICSPLINE becomes one STEP key.
TEST(GltfWriterResult, WritesTheAllowedEquivalent) {
  GltfDocument doc = SmallSample();
  AnimationChannel& rot = doc.animations[0].channels[1];
  const Eigen::Vector4d unit = rot.values[1];
  rot.values[1] *= 2;
  AnimationChannel one;
  one.target = 2;
  one.path = ChannelPath::kTranslation;
  one.interpolation = Interpolation::kCubicSpline;
  one.times = {0.5};
  one.values = {Eigen::Vector4d(9, 9, 9, 0), Eigen::Vector4d(0, 1.5, 0.25, 0), Eigen::Vector4d(-9, -9, -9, 0)};
  doc.animations[0].channels.push_back(one);
  Result<GltfDocument> back = RoundTrip(doc, "allowed_equivalents.glb");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const Animation& y = back->animations[0];
  ASSERT_EQ(y.channels.size(), 4u);
  ExpectFloatEq(y.channels[1].values[1], unit, "normalised key");
  EXPECT_EQ(y.channels[3].interpolation, Interpolation::kStep);
  ASSERT_EQ(y.channels[3].values.size(), 1u);
  ExpectFloatEq(y.channels[3].values[0].head<3>(), one.values[1].head<3>(), "single key");
  for (double t : {0.0, 0.1, 0.16}) {
    const Points3d before = PosedVertices(doc.skins[0].skeleton, &doc.animations[0], doc.meshes[0].primitives[0], t);
    const Points3d after = PosedVertices(back->skins[0].skeleton, &y, back->meshes[0].primitives[0], t);
    EXPECT_LT((after - before).cwiseAbs().maxCoeff(), 1e-5) << "t = " << t;
  }
}

// A skeleton with two roots gets one extra, non-joint root node; the mesh poses the same.
TEST(GltfWriterResult, ForestGetsACommonRoot) {
  GltfDocument doc = SmallSample();
  RawSkeleton raw = doc.skins[0].skeleton.ToRaw();
  RawJoint extra;
  extra.name = "sample_skin_root";  // the name the writer would pick first: it must pick another
  extra.rest_local.translation = Vector3<double>(1, 0, 0);
  extra.inverse_bind.translation() = Vector3<double>(-1, 0, 0);
  extra.source_index = 7;
  raw.joints.push_back(extra);
  doc.skins[0].skeleton = BuildSkeleton(raw);
  ASSERT_EQ(doc.skins[0].skeleton.num_joints(), 4);
  // Vertex 0 follows the second root.
  SkinWeights& w = doc.meshes[0].primitives[0].weights;
  w.joint(0, 0) = static_cast<uint16_t>(doc.skins[0].skeleton.FindJoint("sample_skin_root"));
  w.weight(0, 0) = 1;
  w.weight(0, 1) = 0;
  Pose moved = RestPose(doc.skins[0].skeleton);
  for (auto& l : moved.local) l.rotation = AngleAxisToQuaternion(Vector3<double>(0.2, 0.1, 0.4));
  std::vector<double> times = {0.0, 1.0};
  std::vector<Pose> poses = {RestPose(doc.skins[0].skeleton), moved};
  Result<Animation> anim = AnimationFromPoses(doc.skins[0].skeleton, times, poses, "wobble");
  ASSERT_TRUE(anim.ok()) << anim.status().ToString();
  doc.animations = {*anim};

  std::vector<uint8_t> bytes;
  Result<GltfDocument> back = RoundTrip(doc, "forest.glb", {}, &bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const nlohmann::json j = GlbJson(bytes);
  const int root = j["skins"][0]["skeleton"].get<int>();
  EXPECT_EQ(j["skins"][0]["joints"].size(), 4u);
  for (const auto& joint : j["skins"][0]["joints"]) EXPECT_NE(joint.get<int>(), root);
  EXPECT_EQ(j["nodes"][root]["children"].size(), 2u);
  EXPECT_NE(j["nodes"][root]["name"].get<std::string>(), "sample_skin_root");

  const Skeleton& b = back->skins[0].skeleton;
  EXPECT_EQ(b.num_joints(), 5);  // the extra root is read back as a non-joint ancestor
  for (double t : {0.0, 0.5, 1.0}) {
    const Points3d before = PosedVertices(doc.skins[0].skeleton, &doc.animations[0], doc.meshes[0].primitives[0], t);
    const Points3d after = PosedVertices(b, &back->animations[0], back->meshes[0].primitives[0], t);
    EXPECT_LT((after - before).cwiseAbs().maxCoeff(), 1e-5) << "t = " << t;
  }
}

TEST(GltfWriterResult, LayoutFollowsTheSpec) {
  std::vector<uint8_t> bytes;
  const GltfDocument doc = SmallSample();
  Result<GltfDocument> back = RoundTrip(doc, "layout.glb", {.generator = "rigsolve test"}, &bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  size_t bin_length = 0;
  const nlohmann::json j = GlbJson(bytes, &bin_length);
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_EQ(j["asset"]["generator"], "rigsolve test");
  ASSERT_EQ(j["buffers"].size(), 1u);
  EXPECT_FALSE(j["buffers"][0].contains("uri"));
  EXPECT_LE(j["buffers"][0]["byteLength"].get<size_t>(), bin_length);

  const auto& accessors = j["accessors"];
  const auto& views = j["bufferViews"];
  auto view_of = [&](int accessor) -> const nlohmann::json& { return views[accessors[accessor]["bufferView"].get<int>()]; };
  for (const auto& v : views) {
    EXPECT_EQ(v["buffer"], 0);
    EXPECT_EQ(v.value("byteOffset", 0) % 4, 0);
    EXPECT_FALSE(v.contains("byteStride"));  // one tightly packed accessor per view
  }
  for (const auto& a : accessors) EXPECT_EQ(a.value("byteOffset", 0), 0);

  // Vertex data: ARRAY_BUFFER; indices: ELEMENT_ARRAY_BUFFER, 16-bit for this small mesh.
  const auto& prim = j["meshes"][0]["primitives"][0];
  EXPECT_EQ(prim["mode"], 4);
  for (const auto& [name, index] : prim["attributes"].items()) EXPECT_EQ(view_of(index)["target"], 34962) << name;
  const int pos = prim["attributes"]["POSITION"];
  EXPECT_EQ(accessors[pos]["componentType"], 5126);
  EXPECT_EQ(accessors[pos]["type"], "VEC3");
  const Points3f positions = doc.meshes[0].primitives[0].positions.cast<float>();
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(accessors[pos]["min"][c].get<double>(), positions.col(c).minCoeff());
    EXPECT_EQ(accessors[pos]["max"][c].get<double>(), positions.col(c).maxCoeff());
  }
  EXPECT_EQ(accessors[prim["attributes"]["NORMAL"].get<int>()]["type"], "VEC3");
  const auto& joints = accessors[prim["attributes"]["JOINTS_0"].get<int>()];
  EXPECT_EQ(joints["componentType"], 5123);
  EXPECT_EQ(joints["type"], "VEC4");
  const auto& weights = accessors[prim["attributes"]["WEIGHTS_0"].get<int>()];
  EXPECT_EQ(weights["componentType"], 5126);
  EXPECT_EQ(weights["type"], "VEC4");
  EXPECT_FALSE(weights.value("normalized", false));
  const int indices = prim["indices"];
  EXPECT_EQ(accessors[indices]["componentType"], 5123);
  EXPECT_EQ(accessors[indices]["type"], "SCALAR");
  EXPECT_EQ(view_of(indices)["target"], 34963);

  // Inverse binds and animation data carry no target.
  const auto& skin = j["skins"][0];
  const int ibm = skin["inverseBindMatrices"];
  EXPECT_EQ(accessors[ibm]["type"], "MAT4");
  EXPECT_EQ(accessors[ibm]["componentType"], 5126);
  EXPECT_EQ(accessors[ibm]["count"], 3);
  EXPECT_FALSE(view_of(ibm).contains("target"));
  std::set<int> inputs;
  for (const auto& s : j["animations"][0]["samplers"]) {
    inputs.insert(s["input"].get<int>());
    EXPECT_EQ(s["interpolation"], "LINEAR");
    EXPECT_FALSE(view_of(s["input"]).contains("target"));
    EXPECT_FALSE(view_of(s["output"]).contains("target"));
    EXPECT_EQ(accessors[s["output"].get<int>()]["type"], "VEC4");
    const auto& in = accessors[s["input"].get<int>()];
    ASSERT_TRUE(in.contains("min") && in.contains("max"));
    EXPECT_EQ(in["min"][0].get<double>(), 0.0);
    EXPECT_EQ(in["max"][0].get<double>(), static_cast<double>(static_cast<float>(4 / 24.0)));
  }
  EXPECT_EQ(inputs.size(), 1u);  // the three channels share one key-time accessor
  EXPECT_EQ(j["animations"][0]["channels"].size(), 3u);

  // Nodes: one per joint (names, TRS, children), the skin's root and the mesh node in the one scene.
  const auto& nodes = j["nodes"];
  ASSERT_EQ(nodes.size(), 4u);
  const auto& skin_joints = skin["joints"];
  ASSERT_EQ(skin_joints.size(), 3u);
  EXPECT_EQ(skin["skeleton"], skin_joints[0]);
  for (int k = 0; k < 3; ++k) {
    const auto& n = nodes[skin_joints[k].get<int>()];
    EXPECT_EQ(n["name"], "bone_" + std::to_string(k));
    EXPECT_FALSE(n.contains("matrix"));
    EXPECT_EQ(n.contains("translation"), k > 0);  // the root sits at the origin
    EXPECT_FALSE(n.contains("rotation"));
    EXPECT_FALSE(n.contains("scale"));
    if (k < 2) {
      EXPECT_EQ(n["children"], nlohmann::json::array({skin_joints[k + 1]}));
    }
  }
  ASSERT_EQ(j["scenes"].size(), 1u);
  const auto& scene_nodes = j["scenes"][j["scene"].get<int>()]["nodes"];
  ASSERT_EQ(scene_nodes.size(), 2u);
  EXPECT_EQ(scene_nodes[0], skin_joints[0]);
  const auto& mesh_node = nodes[scene_nodes[1].get<int>()];
  EXPECT_EQ(mesh_node["mesh"], 0);
  EXPECT_EQ(mesh_node["skin"], 0);
  for (const char* key : {"translation", "rotation", "scale", "matrix", "children"}) EXPECT_FALSE(mesh_node.contains(key));
}

TEST(GltfWriterResult, LargeMeshUses32BitIndices) {
  Result<GltfDocument> made = MakeSampleCharacter({.num_bones = 2, .rings_per_bone = 200, .segments = 180, .num_frames = 3});
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  ASSERT_GT(made->meshes[0].primitives[0].positions.rows(), 65535);
  std::vector<uint8_t> bytes;
  Result<GltfDocument> back = RoundTrip(*made, "large_mesh.glb", {}, &bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  const nlohmann::json j = GlbJson(bytes);
  EXPECT_EQ(j["accessors"][j["meshes"][0]["primitives"][0]["indices"].get<int>()]["componentType"], 5125);
  EXPECT_EQ(back->meshes[0].primitives[0].indices, made->meshes[0].primitives[0].indices);
}

TEST(GltfWriterResult, StaticAndNonIndexedMeshes) {
  GltfDocument doc = SmallSample();
  Mesh still;
  still.name = "prop";
  MeshPrimitive p;
  p.positions.resize(3, 3);
  p.positions << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  p.normals.resize(3, 3);
  p.normals << 0, 0, 2, 0, 0, 3, 0, 0, 0.5;  // written normalised
  still.primitives.push_back(p);
  doc.meshes.push_back(still);
  Mesh loose;  // skinned, no indices: three vertices make one triangle
  loose.name = "loose";
  loose.skin = 0;
  p.weights = SkinWeights::Zeros(3, 1);
  for (int v = 0; v < 3; ++v) p.weights.weight(v, 0) = 1;
  loose.primitives.push_back(p);
  doc.meshes.push_back(loose);
  std::vector<uint8_t> bytes;
  Result<GltfDocument> back = RoundTrip(doc, "static_and_loose.glb", {}, &bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->num_static_meshes, 1);
  ASSERT_EQ(back->meshes.size(), 2u);
  EXPECT_EQ(back->meshes[1].name, "loose");
  const MeshPrimitive& q = back->meshes[1].primitives[0];
  EXPECT_TRUE(q.indices.empty());
  for (int v = 0; v < 3; ++v) EXPECT_NEAR(q.normals(v, 2), 1.0, 1e-7);
  const nlohmann::json j = GlbJson(bytes);
  EXPECT_FALSE(j["nodes"][4].contains("skin"));  // the static mesh node, after three joints and the body
  EXPECT_FALSE(j["meshes"][1]["primitives"][0]["attributes"].contains("JOINTS_0"));
}

// Real files read, written and read again pose the same (weights renormalised first: the writer
// normalises them, RiggedFigure's are not).
TEST(GltfWriterResult, RewritesSharedSamples) {
  const fs::path root = RIGSOLVE_GLTF_SAMPLES;
  if (!fs::exists(root / "CesiumMan")) GTEST_SKIP() << "glTF samples not found at " << root;
  for (const char* file : {"SimpleSkin/glTF/SimpleSkin.gltf", "RiggedSimple/glTF-Binary/RiggedSimple.glb",
                           "RiggedFigure/glTF-Binary/RiggedFigure.glb", "CesiumMan/glTF-Binary/CesiumMan.glb"}) {
    SCOPED_TRACE(file);
    if (!fs::exists(root / file)) {
      std::cout << "note: sample missing, not tested: " << file << "\n";
      continue;
    }
    Result<GltfDocument> read = ReadGltf((root / file).string());
    ASSERT_TRUE(read.ok()) << read.status().ToString();
    GltfDocument doc = std::move(read).value();
    for (Mesh& m : doc.meshes) {
      for (MeshPrimitive& p : m.primitives) EXPECT_EQ(p.weights.Normalize(), 0);
    }
    Result<GltfDocument> back = RoundTrip(doc, "rewritten_" + fs::path(file).stem().string() + ".glb");
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    ASSERT_EQ(back->meshes.size(), doc.meshes.size());
    ASSERT_EQ(back->animations.size(), doc.animations.size());
    const Animation* a = doc.animations.empty() ? nullptr : &doc.animations[0];
    const Animation* b = back->animations.empty() ? nullptr : &back->animations[0];
    for (size_t m = 0; m < doc.meshes.size(); ++m) {
      ASSERT_EQ(back->meshes[m].primitives.size(), doc.meshes[m].primitives.size());
      const Skeleton& sa = doc.skins[doc.meshes[m].skin].skeleton;
      const Skeleton& sb = back->skins[back->meshes[m].skin].skeleton;
      for (size_t p = 0; p < doc.meshes[m].primitives.size(); ++p) {
        const MeshPrimitive& pa = doc.meshes[m].primitives[p];
        const MeshPrimitive& pb = back->meshes[m].primitives[p];
        EXPECT_EQ(pb.indices, pa.indices);
        for (int i = 0; i <= 4; ++i) {
          const double t = a == nullptr ? 0.0 : a->StartTime() + (a->EndTime() - a->StartTime()) * i / 4;
          const Points3d before = PosedVertices(sa, a, pa, t);
          const Points3d after = PosedVertices(sb, b, pb, t);
          const double scale = 1 + before.cwiseAbs().maxCoeff();
          EXPECT_LT((after - before).cwiseAbs().maxCoeff(), 1e-5 * scale) << "mesh " << m << " t = " << t;
        }
      }
    }
  }
}

TEST(GltfWriterResult, EmptyDocument) {
  GltfDocument doc;
  Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(doc);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  const nlohmann::json j = GlbJson(*bytes);
  EXPECT_FALSE(j.contains("buffers"));
  EXPECT_FALSE(j.contains("scenes"));
  ASSERT_TRUE(WriteGlb(OutputPath("empty.glb"), doc).ok());
  Result<GltfDocument> back = ReadGltfFromMemory(*bytes, "");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_TRUE(back->skins.empty());
  EXPECT_TRUE(back->meshes.empty());
}

// ---------------------------------------------------------------------------------------------------
// Failures: every bad input gets its code and a message that names the problem.

struct BadInput {
  std::string name;
  std::function<void(GltfDocument*, GltfWriteOptions*)> mutate;
  StatusCode code;
  std::vector<std::string> needles;  // each must appear in the message
};

TEST(GltfWriterValidity, EveryBadInput) {
  using D = GltfDocument*;
  using O = GltfWriteOptions*;
  auto prim = [](D d) -> MeshPrimitive& { return d->meshes[0].primitives[0]; };
  auto rot = [](D d) -> AnimationChannel& { return d->animations[0].channels[0]; };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<BadInput> cases = {
      {"skin past the end", [](D d, O) { d->meshes[0].skin = 1; }, StatusCode::kOutOfRange, {"mesh 0", "skin index 1"}},
      {"skin below -1", [](D d, O) { d->meshes[0].skin = -2; }, StatusCode::kOutOfRange, {"skin index -2"}},
      {"negative weight", [&](D d, O) { prim(d).weights.weight(5, 0) = -0.5f; }, StatusCode::kInvalidArgument,
       {"primitive 0", "vertex 5", "negative"}},
      {"NaN weight", [&](D d, O) { prim(d).weights.weight(2, 1) = static_cast<float>(nan); }, StatusCode::kInvalidArgument,
       {"vertex 2", "not finite"}},
      {"weight on a missing joint", [&](D d, O) { prim(d).weights.joint(3, 0) = 3; }, StatusCode::kOutOfRange,
       {"vertex 3", "joint index 3"}},
      {"weights of another mesh size", [&](D d, O) { prim(d).weights = SkinWeights::Zeros(4, 4); },
       StatusCode::kInvalidArgument, {"weights have 4 vertices"}},
      {"weights not V x k", [&](D d, O) { prim(d).weights.joints.pop_back(); }, StatusCode::kInvalidArgument,
       {"not V x k"}},
      {"no weights on a skinned mesh", [&](D d, O) { prim(d).weights = SkinWeights(); }, StatusCode::kInvalidArgument,
       {"no weights"}},
      {"vertex without weight", [&](D d, O) { prim(d).weights.weight(4, 0) = 0, prim(d).weights.weight(4, 1) = 0; },
       StatusCode::kInvalidArgument, {"vertex 4", "no non-zero weight"}},
      {"index count", [&](D d, O) { prim(d).indices.pop_back(); }, StatusCode::kInvalidArgument, {"multiple of 3"}},
      {"index past the vertices", [&](D d, O) { prim(d).indices[7] = static_cast<uint32_t>(prim(d).positions.rows()); },
       StatusCode::kOutOfRange, {"index 7", "past the"}},
      {"non-indexed count", [&](D d, O) { prim(d).indices.clear(); }, StatusCode::kInvalidArgument,
       {"non-indexed", "multiple of 3"}},
      {"NaN position", [&](D d, O) { prim(d).positions(6, 1) = nan; }, StatusCode::kInvalidArgument, {"position of vertex 6"}},
      {"Inf position", [&](D d, O) { prim(d).positions(0, 2) = -inf; }, StatusCode::kInvalidArgument, {"position of vertex 0"}},
      {"position past float", [&](D d, O) { prim(d).positions(1, 0) = 1e39; }, StatusCode::kInvalidArgument,
       {"position of vertex 1", "float"}},
      {"zero normal", [&](D d, O) { prim(d).normals.row(3).setZero(); }, StatusCode::kInvalidArgument, {"normal of vertex 3"}},
      {"NaN normal", [&](D d, O) { prim(d).normals(2, 0) = nan; }, StatusCode::kInvalidArgument, {"normal of vertex 2"}},
      {"normal count", [&](D d, O) { prim(d).normals.conservativeResize(5, 3); }, StatusCode::kInvalidArgument,
       {"5 normals"}},
      {"no vertices", [&](D d, O) { prim(d) = MeshPrimitive(); }, StatusCode::kInvalidArgument, {"no vertices"}},
      {"no primitives", [](D d, O) { d->meshes[0].primitives.clear(); }, StatusCode::kInvalidArgument, {"no primitives"}},
      {"empty skeleton", [](D d, O) { d->skins[0].skeleton = Skeleton(); }, StatusCode::kInvalidArgument,
       {"skin 0", "no joints"}},
      {"times not increasing", [&](D d, O) { rot(d).times[2] = rot(d).times[1]; }, StatusCode::kInvalidArgument,
       {"animation 0 ('bend')", "strictly increasing"}},
      {"value count", [&](D d, O) { rot(d).values.pop_back(); }, StatusCode::kInvalidArgument, {"expected 5"}},
      {"NaN key value", [&](D d, O) { rot(d).values[1].x() = nan; }, StatusCode::kInvalidArgument, {"value 1", "not finite"}},
      {"no keys", [&](D d, O) { rot(d).times.clear(), rot(d).values.clear(); }, StatusCode::kInvalidArgument, {"no keys"}},
      {"negative time", [&](D d, O) { rot(d).times[0] = -0.5; }, StatusCode::kInvalidArgument, {"key time 0", "negative"}},
      {"times equal as floats", [&](D d, O) { rot(d).times[1] = rot(d).times[2] - 1e-12; }, StatusCode::kInvalidArgument,
       {"key times 1 and 2", "float"}},
      {"zero quaternion", [&](D d, O) { rot(d).values[3].setZero(); }, StatusCode::kInvalidArgument,
       {"rotation key 3", "zero quaternion"}},
      {"influence sets 0", [](D, O o) { o->influence_sets = 0; }, StatusCode::kInvalidArgument, {"influence_sets is 0"}},
      {"influence sets 17", [](D, O o) { o->influence_sets = 17; }, StatusCode::kInvalidArgument, {"influence_sets is 17"}},
      {"bad UTF-8", [](D d, O) { d->meshes[0].name = "body\xC3"; }, StatusCode::kInvalidArgument, {"mesh 0", "UTF-8"}},
  };
  int i = 0;
  for (const BadInput& c : cases) {
    SCOPED_TRACE(c.name);
    GltfDocument doc = SmallSample();
    GltfWriteOptions options;
    c.mutate(&doc, &options);
    Result<std::vector<uint8_t>> bytes = WriteGlbToMemory(doc, options);
    ASSERT_FALSE(bytes.ok());
    EXPECT_EQ(bytes.status().code(), c.code) << bytes.status().ToString();
    for (const std::string& needle : c.needles) {
      EXPECT_NE(bytes.status().message().find(needle), std::string::npos)
          << "'" << needle << "' not in: " << bytes.status().message();
    }
    // The same through WriteGlb: the same code, the path in the message, and no file.
    const std::string path = OutputPath("bad_input_" + std::to_string(i++) + ".glb.rejected");
    Status status = WriteGlb(path, doc, options);
    EXPECT_EQ(status.code(), c.code);
    EXPECT_NE(status.message().find(path), std::string::npos) << status.message();
    EXPECT_FALSE(fs::exists(path));
  }
  EXPECT_EQ(CountTemporaries(RIGSOLVE_TEST_OUTPUT, "bad_input_"), 0);
}

TEST(GltfWriterValidity, AtomicWrite) {
  // Its own folder: other tests write (and rename) files in RIGSOLVE_TEST_OUTPUT at the same time.
  const fs::path dir = fs::path(RIGSOLVE_TEST_OUTPUT) / "atomic_write";
  fs::create_directories(dir);
  const GltfDocument doc = SmallSample();
  // A missing folder: an I/O error naming the path, and nothing created.
  const fs::path missing = dir / "no_such_folder";
  fs::remove_all(missing);
  const std::string in_missing = (missing / "out.glb").string();
  Status status = WriteGlb(in_missing, doc);
  EXPECT_EQ(status.code(), StatusCode::kIoError) << status.ToString();
  EXPECT_NE(status.message().find(in_missing), std::string::npos) << status.message();
  EXPECT_FALSE(fs::exists(missing));

  // A path that is a folder: the rename fails, the temporary is removed.
  const fs::path folder = dir / "a_folder.glb";
  fs::create_directories(folder);
  status = WriteGlb(folder.string(), doc);
  EXPECT_EQ(status.code(), StatusCode::kIoError) << status.ToString();
  EXPECT_TRUE(fs::is_directory(folder));
  EXPECT_EQ(CountTemporaries(dir.string()), 0);
  fs::remove_all(folder);

  // No file name at all.
  EXPECT_EQ(WriteGlb("", doc).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteGlb(dir.string() + "/", doc).code(), StatusCode::kInvalidArgument);

  // Replacing a file: a failed write keeps the old one whole; a good one replaces it.
  const std::string path = (dir / "replaced.glb").string();
  ASSERT_TRUE(WriteGlb(path, doc).ok());
  const std::vector<uint8_t> first = ReadFileBytes(path);
  GltfDocument bad = doc;
  bad.meshes[0].skin = 3;
  EXPECT_FALSE(WriteGlb(path, bad).ok());
  EXPECT_EQ(ReadFileBytes(path), first);
  GltfDocument other = doc;
  other.meshes[0].name = "renamed";
  ASSERT_TRUE(WriteGlb(path, other).ok());
  Result<std::vector<uint8_t>> expected = WriteGlbToMemory(other);
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(ReadFileBytes(path), *expected);
  EXPECT_NE(ReadFileBytes(path), first);
  EXPECT_EQ(CountTemporaries(dir.string()), 0);
}

}  // namespace
}  // namespace rigsolve
