// Decomposition example: a mesh sequence in, a rigged .glb out, with its error report.
//
//   decompose_sequence FRAMES_DIR OUT.glb --bones N [--rest REST.obj] [--fps 30] [--max-rmse 1e-4]
//   decompose_sequence --demo DIR        # generates DIR/frames/*.obj first; writes DIR/decomposed.glb
//   decompose_sequence                   # the same in ./decompose_sequence_demo
//
// Reads the OBJ frames FRAMES_DIR/*.obj (natural order, one vertex order throughout; the rest mesh is
// REST.obj or the first frame), decomposes them into N bones with a skeleton inferred from the bones
// (fitting/decompose.h, DecomposeOptions::hierarchy), and writes OUT.glb (the skeleton, the rest mesh
// skinned to it, frame i as key i at i / fps: io/gltf_rigged_mesh.h) and OUT.json: the RMSE per
// iteration, the per-vertex error (summary and every vertex), timings and the joints' drift.
//
// The demo sequence is the bundled sample character (io/sample_character.h: a 434-vertex cylinder on a
// 4-bone chain, bending) posed over its animation with LBS, 25 frames written as OBJ; it is decomposed
// into 4 bones. The example then checks its own result and exits 1 when:
//  - the decomposition's RMSE is above --max-rmse (default kMaxRelativeRmse) of the rest bounding-box
//    diagonal, or
//  - OUT.glb, read back and posed at each frame's time (LBS), differs from a frame by more than that
//    (RMSE over its vertices), or its RMSE over every frame differs from the decomposition's by more
//    than 10 % (+ 1e-6 of the diagonal: float rounding in the file).
// kMaxRelativeRmse = 1e-4, the target (0.01 % of the diagonal, 0.3 mm on the 3 m character).
// Measured on the demo (Release, 2026-12-13 02:31 UTC): RMSE 4.8e-7 of the diagonal after the skeleton
// (3.5e-7 with free bones, joint drift before it up to 2.8e-6), the worst played-back frame 7.2e-7, in
// 0.11 s;
// the demo frames are exactly LBS with 4 bones, so what is left is the alternation's convergence. The
// bound keeps a margin of 100 on the demo and still fails on a wrong skeleton, weight or key, whose
// errors on this character are 1e-2 of the diagonal or more. Real sequences need a looser bound:
// CesiumMan's walk (61 frames at 30 fps from `rigsolve pose`, the first frame as rest) into 19 bones
// gives 7.1e-4 with the skeleton (3.7e-4 free), the worst played-back frame 1.1e-3, in 7.9 s
// (`--max-rmse 2e-3`; 2026-12-13 02:30 UTC).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "rigsolve/fitting/decompose.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/io/gltf_rigged_mesh.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/obj.h"
#include "rigsolve/io/sample_character.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/skin_mesh.h"

using namespace rigsolve;
namespace fs = std::filesystem;

namespace {

constexpr double kMaxRelativeRmse = 1e-4;

int Fail(const std::string& message) {
  std::fprintf(stderr, "decompose_sequence: %s\n", message.c_str());
  return 1;
}

// The mesh skinned (LBS) with `skeleton` posed by `animation` at time t: V x 3, model space.
Result<Points3d> PosedMesh(const Skeleton& skeleton, const Animation& animation, double t, const Points3d& rest,
                           const SkinWeights& weights) {
  Pose pose = RestPose(skeleton);
  SampleAnimation(animation, skeleton, t, &pose);
  std::vector<Affine3<double>> model(skeleton.num_joints()), skinning(skeleton.num_joints());
  LocalToModel<double>(skeleton, pose.local, model);
  SkinningMatrices<double>(skeleton, model, skinning);
  Points3d posed, normals;
  SkinMeshInput input;  // LBS
  input.skinning = skinning;
  input.rest = &rest;
  input.weights = &weights;
  RIGSOLVE_RETURN_IF_ERROR(SkinMesh(input, &posed, &normals));
  return posed;
}

// RMSE over the vertices of a - b.
double Rmse(const Points3d& a, const Points3d& b) { return std::sqrt((a - b).rowwise().squaredNorm().mean()); }

// The demo input: the sample character's animation at its key times, as DIR/frame_NNN.obj.
Status WriteDemoFrames(const fs::path& dir, int num_bones, int frames, double fps) {
  Result<GltfDocument> doc = MakeSampleCharacter({.num_bones = num_bones, .rings_per_bone = 6, .segments = 16,
                                                  .num_frames = frames, .fps = fps});
  RIGSOLVE_RETURN_IF_ERROR(doc.status());
  const Skeleton& skeleton = doc->skins[0].skeleton;
  const MeshPrimitive& body = doc->meshes[0].primitives[0];
  std::error_code ec;
  fs::create_directories(dir, ec);
  const Animation& animation = doc->animations[0];
  for (int f = 0; f < frames; ++f) {
    Result<Points3d> posed = PosedMesh(skeleton, animation, f / fps, body.positions, body.weights);
    RIGSOLVE_RETURN_IF_ERROR(posed.status());
    char name[32];
    std::snprintf(name, sizeof name, "frame_%03d.obj", f);
    RIGSOLVE_RETURN_IF_ERROR(WriteObj((dir / name).string(), *posed, body.indices));
  }
  std::printf("demo: %d frames of the sample character (%d bones, %d vertices) in %s\n", frames, num_bones,
              static_cast<int>(body.positions.rows()), dir.string().c_str());
  return Status::Ok();
}

// Sorted copy's value at fraction q (0 .. 1).
double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * (v.size() - 1) + 0.5)];
}

}  // namespace

int main(int argc, char** argv) {
  std::string frames_dir, out_glb, rest_path, demo_dir;
  int bones = 0;
  double fps = 30, max_rmse = kMaxRelativeRmse;
  std::vector<std::string> positional;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--demo" && has_value) demo_dir = argv[++i];
    else if (a == "--rest" && has_value) rest_path = argv[++i];
    else if (a == "--bones" && has_value) bones = std::atoi(argv[++i]);
    else if (a == "--fps" && has_value) fps = std::atof(argv[++i]);
    else if (a == "--max-rmse" && has_value) max_rmse = std::atof(argv[++i]);
    else if (a.starts_with("-")) {
      std::fprintf(stderr, "usage: decompose_sequence FRAMES_DIR OUT.glb --bones N [--rest REST.obj] [--fps 30] "
                           "[--max-rmse 1e-4]\n"
                           "       decompose_sequence [--demo DIR]\n");
      return 2;
    } else {
      positional.push_back(a);
    }
  }
  if (positional.empty() && demo_dir.empty()) demo_dir = "decompose_sequence_demo";
  if (!demo_dir.empty()) {
    constexpr int kDemoBones = 4, kDemoFrames = 25;
    frames_dir = (fs::path(demo_dir) / "frames").string();
    out_glb = (fs::path(demo_dir) / "decomposed.glb").string();
    bones = bones > 0 ? bones : kDemoBones;
    if (Status s = WriteDemoFrames(frames_dir, kDemoBones, kDemoFrames, fps); !s.ok()) return Fail(s.message());
  } else if (positional.size() == 2 && bones > 0 && fps > 0 && max_rmse > 0) {
    frames_dir = positional[0];
    out_glb = positional[1];
  } else {
    return Fail("give FRAMES_DIR OUT.glb --bones N (N > 0; --fps and --max-rmse > 0), or --demo DIR");
  }
  const auto start = std::chrono::steady_clock::now();

  // A mesh sequence in.
  Result<MeshSequence> seq = ReadMeshSequence((fs::path(frames_dir) / "*.obj").string());
  if (!seq.ok()) return Fail(seq.status().message());
  ObjMesh rest{seq->frames[0], seq->indices};
  if (!rest_path.empty()) {
    Result<ObjMesh> r = ReadObj(rest_path);
    if (!r.ok()) return Fail(r.status().message());
    if (r->positions.rows() != rest.positions.rows()) return Fail(rest_path + ": another vertex count than the frames");
    rest = std::move(r).value();
  }
  const int nv = static_cast<int>(rest.positions.rows()), nf = static_cast<int>(seq->frames.size());
  std::printf("input: %d frames of %d vertices (%s ...), rest %s\n", nf, nv, seq->files[0].c_str(),
              rest_path.empty() ? "= the first frame" : rest_path.c_str());

  // Decompose, with a skeleton.
  DecomposeProblem problem;
  problem.rest = &rest.positions;
  problem.frames = seq->frames;
  problem.triangles = rest.indices;
  DecomposeOptions options;
  options.num_bones = bones;
  options.hierarchy = true;
  options.progress = [](const DecomposeProgress& p) {
    if (p.stage != "init") std::printf("  %s %d: rmse %.3g of the diagonal\n", p.stage.c_str(), p.iteration, p.rmse_relative);
    return true;
  };
  DecomposeResult result;
  if (Status s = Decompose(problem, options, &result); !s.ok()) return Fail(s.message());
  const DecomposeReport& report = result.report;
  const double diagonal = report.bbox_diagonal > 0 ? report.bbox_diagonal : 1.0;
  std::printf("decomposed: %d bones (%d with weight), rmse %.3g of the diagonal (free bones %.3g; joint drift before "
              "the skeleton up to %.3g), %.2f s\n", bones, report.num_bones_used, report.rmse / diagonal,
              report.rmse_free / diagonal, report.max_joint_drift / diagonal, report.time_total);

  // A rigged .glb out.
  std::vector<double> times(nf);
  for (int f = 0; f < nf; ++f) times[f] = f / fps;
  MeshPrimitive body;
  body.positions = rest.positions;
  body.indices = rest.indices;
  body.weights = result.weights;
  Result<GltfDocument> doc = RiggedMeshDocument(result.skeleton, std::move(body), times, result.poses, "decomposed");
  if (!doc.ok()) return Fail(doc.status().message());
  std::error_code ec;
  if (const fs::path folder = fs::path(out_glb).parent_path(); !folder.empty()) fs::create_directories(folder, ec);
  if (Status s = WriteGlb(out_glb, *doc, AllInfluencesWriteOptions(*doc)); !s.ok()) return Fail(s.message());

  // Check: the .glb read back and posed at each frame's time reproduces the frames.
  Result<GltfDocument> back = ReadGltf(out_glb);
  if (!back.ok()) return Fail(back.status().message());
  Result<SkinnedMeshSet> skinned = GatherSkinnedMeshes(*back, 0);
  if (!skinned.ok() || back->animations.empty()) return Fail(out_glb + ": no skinned mesh or animation read back");
  double worst_played = 0, played_sq = 0;
  for (int f = 0; f < nf; ++f) {
    Result<Points3d> posed = PosedMesh(back->skins[0].skeleton, back->animations[0], times[f], skinned->rest, skinned->weights);
    if (!posed.ok()) return Fail(posed.status().message());
    const double e = Rmse(*posed, seq->frames[f]) / diagonal;
    worst_played = std::max(worst_played, e);
    played_sq += e * e;
  }
  const double played = std::sqrt(played_sq / nf), rmse = report.rmse / diagonal;
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  // The error report.
  nlohmann::json iterations = nlohmann::json::array();
  for (const DecomposeIteration& it : report.iterations) {
    iterations.push_back({{"stage", it.stage}, {"iteration", it.iteration}, {"rmse_relative", it.rmse / diagonal},
                          {"seconds", it.seconds}});
  }
  nlohmann::json joints = nlohmann::json::array();
  for (int j = 0; j < result.skeleton.num_joints(); ++j) {
    joints.push_back({{"name", result.skeleton.name(j)}, {"parent", result.skeleton.parent(j)},
                      {"drift_relative", report.joint_drift[j] / diagonal}});
  }
  const nlohmann::json json = {
      {"frames", nf}, {"vertices", nv}, {"bones", bones}, {"bones_used", report.num_bones_used}, {"fps", fps},
      {"diagonal", report.bbox_diagonal}, {"rmse_relative", rmse},
      {"rmse_free_relative", report.rmse_free / diagonal}, {"max_error_relative", report.max_error / diagonal},
      {"playback_rmse_relative", played}, {"playback_max_frame_rmse_relative", worst_played},
      {"max_relative_rmse_allowed", max_rmse},
      {"iterations", iterations},
      {"vertex_error_relative", {{"median", Quantile(report.vertex_rmse, 0.5) / diagonal},
                                 {"p95", Quantile(report.vertex_rmse, 0.95) / diagonal},
                                 {"max", Quantile(report.vertex_rmse, 1.0) / diagonal}}},
      {"vertex_rmse", report.vertex_rmse}, {"joints", joints},
      {"max_joint_drift_relative", report.max_joint_drift / diagonal},
      {"timings", {{"init_seconds", report.time_init}, {"alternate_seconds", report.time_alternate},
                   {"hierarchy_seconds", report.time_hierarchy}, {"total_seconds", seconds}}}};
  const std::string out_json = fs::path(out_glb).replace_extension(".json").string();
  std::ofstream(out_json) << json.dump(2) << "\n";
  std::printf("wrote %s and %s; played back: rmse %.3g of the diagonal, the worst frame's %.3g\n", out_glb.c_str(),
              out_json.c_str(), played, worst_played);

  if (!(rmse <= max_rmse) || !(worst_played <= max_rmse)) {
    return Fail("the rmse is above " + std::to_string(max_rmse) + " of the diagonal (--max-rmse)");
  }
  if (!(std::abs(played - rmse) <= 0.1 * rmse + 1e-6)) return Fail("the .glb played back does not match the decomposition");
  return 0;
}
