// Pose fitting example: "which poses explain these deformed meshes?"
//
//   fit_pose [MODEL.glb] OUT.glb
//
// Takes a rigged model (default: the generated sample character), makes observed frames by playing its
// first animation through DQS and adding 1 mm of noise, forgets the animation, fits the poses back with
// PoseFitter (DQS, warm-started frame by frame, Huber loss), prints each frame's error and writes the
// model with the fitted animation. Exits 1 when a frame's RMSE is not close to the noise level.
#include <cstdio>
#include <filesystem>
#include <random>

#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/io/sample_character.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/skin_mesh.h"

using namespace rigsolve;

int main(int argc, char** argv) {
  if (argc != 2 && argc != 3) {
    std::fprintf(stderr, "usage: fit_pose [MODEL.glb] OUT.glb\n");
    return 2;
  }
  const std::string out_path = argv[argc - 1];
  Result<GltfDocument> doc = argc == 3 ? ReadGltf(argv[1]) : MakeSampleCharacter({.num_bones = 6, .segments = 24});
  if (!doc.ok()) { std::fprintf(stderr, "%s\n", doc.status().message().c_str()); return 1; }
  if (doc->skins.size() != 1 || doc->animations.empty()) { std::fprintf(stderr, "need one skin and an animation\n"); return 1; }
  Result<SkinnedMeshSet> mesh = GatherSkinnedMeshes(*doc, 0);
  if (!mesh.ok()) { std::fprintf(stderr, "%s\n", mesh.status().message().c_str()); return 1; }
  mesh->weights.Normalize();
  const Skeleton& skeleton = doc->skins[0].skeleton;

  // Observed frames: the animation at 15 fps through DQS, plus Gaussian noise of 1 mm per coordinate.
  const double fps = 15, noise = 0.001;
  std::mt19937 rng(1);
  std::normal_distribution<double> gauss(0, noise);
  std::vector<Points3d> frames;
  for (int f = 0; f < 16; ++f) {
    Pose pose = RestPose(skeleton);
    SampleAnimation(doc->animations[0], skeleton, f / fps, &pose);
    std::vector<Affine3<double>> model(skeleton.num_joints()), skinning(skeleton.num_joints());
    LocalToModel<double>(skeleton, pose.local, model);
    SkinningMatrices<double>(skeleton, model, skinning);
    SkinMeshInput in;
    in.method = SkinningMethod::kDqs;
    in.skinning = skinning;
    in.rest = &mesh->rest;
    in.weights = &mesh->weights;
    Points3d posed, normals;
    if (Status s = SkinMesh(in, &posed, &normals); !s.ok()) { std::fprintf(stderr, "%s\n", s.message().c_str()); return 1; }
    for (Eigen::Index v = 0; v < posed.rows(); ++v) posed.row(v) += Eigen::RowVector3d(gauss(rng), gauss(rng), gauss(rng));
    frames.push_back(std::move(posed));
  }

  PoseFitOptions options;
  options.method = SkinningMethod::kDqs;
  options.loss = {RobustLoss::kHuber, 5 * noise};
  options.fit_translations = true;  // animations may move joints too
  Result<PoseFitter> fitter = PoseFitter::CreateForMesh({&skeleton, &mesh->rest, &mesh->weights}, options);
  if (!fitter.ok()) { std::fprintf(stderr, "%s\n", fitter.status().message().c_str()); return 1; }
  std::vector<Pose> poses;  // empty: start at rest
  PoseFitReport report;
  if (Status s = fitter->Fit(frames, &poses, &report); !s.ok()) { std::fprintf(stderr, "%s\n", s.message().c_str()); return 1; }

  const double noise_rms = noise * std::sqrt(3.0);
  bool ok = true;
  for (size_t f = 0; f < frames.size(); ++f) {
    const PoseFitFrameReport& r = report.frames[f];
    std::printf("frame %2zu: %-16s rmse %.3f mm (noise %.3f mm), max %.3f mm, %2d iterations, %.2f ms\n", f,
                PoseFitStatusName(r.status), 1e3 * r.rmse, 1e3 * noise_rms, 1e3 * r.max_error, r.iterations, r.time_ms);
    ok = ok && r.rmse < 1.1 * noise_rms;
  }
  std::printf("%zu frames, %d vertices, %d parameters a frame, %.1f ms in all\n", frames.size(), fitter->num_observations(),
              fitter->num_params(), report.time_ms);

  std::vector<double> times;
  for (size_t f = 0; f < frames.size(); ++f) times.push_back(f / fps);
  Result<Animation> animation = AnimationFromPoses(skeleton, times, poses, "fitted");
  if (!animation.ok()) { std::fprintf(stderr, "%s\n", animation.status().message().c_str()); return 1; }
  doc->animations.assign(1, std::move(*animation));
  const std::filesystem::path folder = std::filesystem::path(out_path).parent_path();
  std::error_code ec;
  if (!folder.empty()) std::filesystem::create_directories(folder, ec);
  if (Status s = WriteGlb(out_path, *doc); !s.ok()) { std::fprintf(stderr, "%s\n", s.message().c_str()); return 1; }
  std::printf("wrote %s\n", out_path.c_str());
  if (!ok) std::fprintf(stderr, "fit_pose: some frame's RMSE is more than 10 %% above the noise level\n");
  return ok ? 0 : 1;
}
