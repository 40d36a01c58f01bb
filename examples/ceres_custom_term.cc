// A term of your own in a pose fit: "planted feet stay on the floor".
//
//   ceres_custom_term CesiumMan.glb
//
// CesiumMan's walk, skinned by LBS, with 2 mm of noise on every vertex, is fitted back frame by frame,
// but the scanner "lost" the feet: every vertex that an ankle or toe joint moves is NaN (missing). With
// nothing to see, the fitter leaves the ankles and toes where they start (docs: PoseFitter, what the
// observations cannot see), and the feet drift through or above the floor. The fix is a residual the
// library does not have: while a foot is planted (here: told by the ground truth, as a contact detector
// would), its sole vertices' heights equal the floor's. It is written below as a templated functor over
// rigsolve's SkinnedPoint (the skinned position as a function of the pose's parameter blocks, Jet-safe)
// and added through PoseFitOptions::user_terms to the ceres::Problem of every frame.
//
// Printed and checked (exit 1 otherwise): without the term the planted soles drift off the floor (by more
// than 5 mm), with it they stay within 1 mm of it, and the RMSE of the observed vertices changes by less
// than 10 %. Exit 77 (skipped) when the model is not there.
#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <vector>

#include "rigsolve/fitting/pose_costs.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/io/mesh_sequence.h"
#include "rigsolve/rig/fk.h"
#include "rigsolve/skin/skin_mesh.h"

using namespace rigsolve;

namespace {

// The term: sqrt(weight) (height of the point − floor), height along model-space +y (glTF's up).
struct OnTheFloor {
  SkinnedPoint sole;
  double floor, sqrt_weight;
  template <typename T>
  bool operator()(T const* const* blocks, T* residual) const {
    Vector3<T> p;
    if (!sole(blocks, &p)) return false;
    residual[0] = (p.y() - T(floor)) * T(sqrt_weight);
    return true;
  }
};

struct Walk {
  std::vector<Points3d> truth, observed;         // per frame, V x 3
  std::vector<std::vector<int>> planted_soles;  // per frame: sole vertices on the floor
  std::vector<uint8_t> foot;                      // per vertex: moved by an ankle or toe joint
  double floor = 0;                               // y
};

Points3d SkinLbs(const Skeleton& skeleton, const SkinnedMeshSet& mesh, const Pose& pose) {
  std::vector<Affine3<double>> model(skeleton.num_joints()), skinning(skeleton.num_joints());
  LocalToModel<double>(skeleton, pose.local, model);
  SkinningMatrices<double>(skeleton, model, skinning);
  SkinMeshInput in;
  in.skinning = skinning;
  in.rest = &mesh.rest;
  in.weights = &mesh.weights;
  Points3d posed, normals;
  if (!SkinMesh(in, &posed, &normals).ok()) std::abort();  // the model was checked on reading
  return posed;
}

// Frames of the walk at 12 fps on a floor at y = 0: each frame's pose lowered (its root moved) until its
// lowest foot vertex touches it, as a walk on flat ground would be. The feet are missing from the
// observations; a sole vertex is planted where the truth has it within 1 mm of the floor.
Walk MakeWalk(const GltfDocument& doc, const SkinnedMeshSet& mesh) {
  const Skeleton& skeleton = doc.skins[0].skeleton;
  Walk w;
  const int nv = static_cast<int>(mesh.rest.rows());
  w.foot.assign(nv, 0);
  for (int v = 0; v < nv; ++v) {
    for (int i = 0; i < mesh.weights.influences; ++i) {
      const std::string& name = skeleton.name(mesh.weights.joint(v, i));
      const bool ankle_or_toe = name.ends_with("_3") || name.ends_with("_5");
      if (mesh.weights.weight(v, i) > 0 && name.starts_with("leg_joint") && ankle_or_toe) w.foot[v] = 1;
    }
  }
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.002);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int f = 0; f < 24; ++f) {
    Pose pose = RestPose(skeleton);
    SampleAnimation(doc.animations[0], skeleton, f / 12.0, &pose);
    Points3d posed = SkinLbs(skeleton, mesh, pose);
    double lowest = std::numeric_limits<double>::infinity();
    for (int v = 0; v < nv; ++v) if (w.foot[v]) lowest = std::min(lowest, posed(v, 1));
    pose.local[0].translation.y() -= lowest;  // joint 0 is a root: its translation is in model space
    w.truth.push_back(SkinLbs(skeleton, mesh, pose));
    Points3d seen = w.truth.back();
    std::vector<int> soles;
    for (int v = 0; v < nv; ++v) {
      if (w.foot[v]) {
        seen.row(v).setConstant(nan);
        if (w.truth.back()(v, 1) <= w.floor + 1e-3) soles.push_back(v);
      } else {
        seen.row(v) += Eigen::RowVector3d(noise(rng), noise(rng), noise(rng));
      }
    }
    w.observed.push_back(std::move(seen));
    w.planted_soles.push_back(std::move(soles));
  }
  return w;
}

// Adds one OnTheFloor residual per planted sole vertex of every frame of the window. In these frames no
// observation sees the ankles and toes (their vertices are missing), so only this term moves them; each
// block it reads gets a weak pull to its starting value for the directions a few contacts leave open
// (a foot's turn about the vertical, a toe in the air), and is made variable in case the fitter held it
// constant (a joint no observation sees in any frame).
PoseFitUserTerms FeetOnTheFloor(const Walk& walk, const SkinnedMeshSet& mesh) {
  return [&walk, &mesh](const PoseFitTermContext& ctx) -> Status {
    for (int f = 0; f < ctx.num_frames; ++f) {
      std::vector<double*> freed;
      for (int v : walk.planted_soles[ctx.first_frame + f]) {
        Result<SkinnedPoint> sole = SkinnedPoint::ForVertex(*ctx.blocks, ctx.base(f), ctx.method, *ctx.character->rest,
                                                            mesh.weights, v);
        if (!sole.ok()) return sole.status();
        auto* cost = new ceres::DynamicAutoDiffCostFunction<OnTheFloor, 8>(new OnTheFloor{*sole, walk.floor, 30.0});
        for (int size : sole->block_sizes()) cost->AddParameterBlock(size);
        cost->SetNumResiduals(1);
        const std::vector<double*> blocks = ctx.BlocksFor(*sole, f);
        ctx.problem->AddResidualBlock(cost, nullptr, blocks);
        for (double* b : blocks) {
          if (std::count(freed.begin(), freed.end(), b)) continue;
          ctx.problem->SetParameterBlockVariable(b);
          freed.push_back(b);
          const int size = ctx.problem->ParameterBlockSize(b);
          ctx.problem->AddResidualBlock(MakeBlockPriorCost(std::span<const double>(b, size), 1e-4), nullptr, b);
        }
      }
    }
    return Status::Ok();
  };
}

struct Outcome {
  double worst_sole_mm = 0;  // the largest |height − floor| of a planted sole vertex, fitted
  double rmse_mm = 0;        // of the observed vertices against the noisy observations, over all frames
};

Result<Outcome> FitWalk(const Skeleton& skeleton, const SkinnedMeshSet& mesh, const Walk& walk, bool with_term) {
  PoseFitOptions options;
  options.nan_is_missing = true;
  options.backend = FitBackend::kCeres;
  if (with_term) options.user_terms = FeetOnTheFloor(walk, mesh);
  Result<PoseFitter> fitter = PoseFitter::CreateForMesh({&skeleton, &mesh.rest, &mesh.weights}, options);
  if (!fitter.ok()) return fitter.status();
  std::vector<Pose> poses;
  PoseFitReport report;
  RIGSOLVE_RETURN_IF_ERROR(fitter->Fit(walk.observed, &poses, &report));
  if (report.status == PoseFitStatus::kFailed) return Status(StatusCode::kInternal, report.message);
  Outcome out;
  double sum_sq = 0;
  int count = 0;
  for (size_t f = 0; f < poses.size(); ++f) {
    const Points3d fitted = SkinLbs(skeleton, mesh, poses[f]);
    for (int v : walk.planted_soles[f]) out.worst_sole_mm = std::max(out.worst_sole_mm, 1e3 * std::abs(fitted(v, 1) - walk.floor));
    sum_sq += report.frames[f].rmse * report.frames[f].rmse * report.frames[f].observed;
    count += report.frames[f].observed;
  }
  out.rmse_mm = 1e3 * std::sqrt(sum_sq / std::max(count, 1));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: ceres_custom_term CesiumMan.glb\n");
    return 2;
  }
  if (!std::filesystem::exists(argv[1])) {
    std::printf("ceres_custom_term: %s not found (shared sample assets absent): skipped\n", argv[1]);
    return 77;
  }
  Result<GltfDocument> doc = ReadGltf(argv[1]);
  if (!doc.ok()) { std::fprintf(stderr, "%s\n", doc.status().message().c_str()); return 1; }
  if (doc->skins.size() != 1 || doc->animations.empty()) { std::fprintf(stderr, "%s: need one skin and an animation\n", argv[1]); return 1; }
  Result<SkinnedMeshSet> mesh = GatherSkinnedMeshes(*doc, 0);
  if (!mesh.ok()) { std::fprintf(stderr, "%s\n", mesh.status().message().c_str()); return 1; }
  mesh->weights.Normalize();
  const Skeleton& skeleton = doc->skins[0].skeleton;
  const Walk walk = MakeWalk(*doc, *mesh);
  int planted = 0, missing = 0;
  for (const auto& s : walk.planted_soles) planted += static_cast<int>(s.size());
  for (uint8_t m : walk.foot) missing += m;
  std::printf("%zu frames, %d of %d vertices missing (the feet), floor at y = %.4f m, %d planted sole vertices in all\n",
              walk.observed.size(), missing, static_cast<int>(walk.foot.size()), walk.floor, planted);

  Result<Outcome> plain = FitWalk(skeleton, *mesh, walk, false);
  Result<Outcome> floor = FitWalk(skeleton, *mesh, walk, true);
  if (!plain.ok() || !floor.ok()) {
    std::fprintf(stderr, "%s\n", (!plain.ok() ? plain.status() : floor.status()).message().c_str());
    return 1;
  }
  std::printf("without the term: planted soles up to %.2f mm off the floor, observed rmse %.3f mm\n", plain->worst_sole_mm, plain->rmse_mm);
  std::printf("with the term:    planted soles up to %.2f mm off the floor, observed rmse %.3f mm\n", floor->worst_sole_mm, floor->rmse_mm);
  const double change = std::abs(floor->rmse_mm - plain->rmse_mm) / plain->rmse_mm;
  std::printf("rmse change %.2f %%\n", 100 * change);
  bool ok = true;
  if (!(plain->worst_sole_mm > 5)) { std::fprintf(stderr, "expected the feet to drift without the term\n"); ok = false; }
  if (!(floor->worst_sole_mm <= 1)) { std::fprintf(stderr, "the term did not keep the planted soles within 1 mm of the floor\n"); ok = false; }
  if (!(change < 0.1)) { std::fprintf(stderr, "the term changed the observed vertices' rmse by 10 %% or more\n"); ok = false; }
  return ok ? 0 : 1;
}
