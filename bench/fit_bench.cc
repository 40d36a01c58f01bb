// Pose fitting (issue 5): one frame warm-started from the previous one, CesiumMan (19 joints, 3273
// vertices) and a generated 50-joint tree character, LBS and DQS; and the time per frame as vertices and
// frames grow (the linear-scaling curve in docs/benchmarks.md). One thread unless the name says so.
//
//   build/release/bench/fit_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>
#include <tuple>

#include "common/tree_character.h"
#include "fitting/fit_fixtures.h"
#include "rigsolve/fitting/weight_fit.h"
#include "rigsolve/fitting/pose_fit.h"
#include "rigsolve/io/gltf.h"
#include "rigsolve/skin/skin_mesh.h"

namespace rigsolve {
namespace {

constexpr auto Skin = testing::SkinPosed;

// A smooth motion: every joint swings about a fixed axis, 1/30 s a frame.
Pose MotionPose(const Skeleton& s, int frame) {
  Pose p = RestPose(s);
  std::mt19937 rng(5);
  for (int j = 0; j < s.num_joints(); ++j) {
    const Eigen::Vector3d axis = testing::RandomVector(rng).normalized();
    p.local[j].rotation = s.rest_local(j).rotation * AngleAxisToQuaternion<double>(axis * (0.5 * std::sin(0.2 * frame + j)));
  }
  p.local[0].translation.x() += 0.01 * frame;
  return p;
}

struct Scene {
  Skeleton skeleton;
  Points3d rest;
  SkinWeights weights;
  std::vector<Points3d> frames;
};

// Fits frame i + 1 warm-started from frame i's solution (the pose every window starts from): each
// iteration of the loop is one warm-started frame.
void RunWarmFrames(benchmark::State& state, const Scene& scene, const PoseFitOptions& options) {
  auto fitter = PoseFitter::CreateForMesh({&scene.skeleton, &scene.rest, &scene.weights}, options);
  if (!fitter.ok()) { state.SkipWithError(fitter.status().message().c_str()); return; }
  // Solutions of every frame, from a cold fit once.
  std::vector<Pose> solved;
  PoseFitReport report;
  if (!fitter->Fit(scene.frames, &solved, &report).ok()) { state.SkipWithError("fit failed"); return; }
  size_t f = 0;
  double iterations = 0, rmse = 0;
  int64_t fits = 0;
  for (auto _ : state) {
    const size_t next = 1 + f % (scene.frames.size() - 1);
    std::vector<Pose> poses(1, solved[next - 1]);
    if (!fitter->Fit(std::span<const Points3d>(&scene.frames[next], 1), &poses, &report).ok()) std::abort();
    iterations += report.frames[0].iterations;
    rmse = std::max(rmse, report.frames[0].rmse_relative);
    ++f;
    ++fits;
  }
  state.counters["vertices"] = static_cast<double>(scene.rest.rows());
  state.counters["joints"] = scene.skeleton.num_joints();
  state.counters["iterations"] = iterations / std::max<int64_t>(fits, 1);
  state.counters["max_rmse_rel"] = rmse;
}

void RunWarmFrames(benchmark::State& state, const Scene& scene, SkinningMethod method, int threads) {
  PoseFitOptions options;
  options.method = method;
  options.threads = threads;
  RunWarmFrames(state, scene, options);
}

Scene MakeScene(const Skeleton& s, const Points3d& rest, const SkinWeights& w, int frames, SkinningMethod m) {
  Scene scene{s, rest, w, {}};
  for (int f = 0; f < frames; ++f) scene.frames.push_back(Skin(s, rest, w, MotionPose(s, f), m));
  return scene;
}

const Scene* CesiumScene(SkinningMethod m) {
  static std::unique_ptr<Scene> scenes[2];
  std::unique_ptr<Scene>& scene = scenes[m == SkinningMethod::kDqs];
  if (!scene) {
    auto doc = ReadGltf(std::string(RIGSOLVE_GLTF_SAMPLES) + "/CesiumMan/glTF-Binary/CesiumMan.glb");
    if (!doc.ok()) return nullptr;
    SkinWeights w = doc->meshes[0].primitives[0].weights;
    w.Normalize();
    // CesiumMan's own walk, 30 fps, rotations and root translation (see tests/fitting/pose_fit_test.cc).
    const Skeleton& s = doc->skins[0].skeleton;
    const int root = s.FindJoint("Skeleton_torso_joint_1");  // the weighted joints' common ancestor
    scene = std::make_unique<Scene>(Scene{s, doc->meshes[0].primitives[0].positions, w, {}});
    for (int f = 0; f < 31; ++f) {
      Pose p = RestPose(s);
      SampleAnimation(doc->animations[0], s, 0.1 + f / 30.0, &p);
      for (int j = 0; j < s.num_joints(); ++j) {
        p.local[j].scale = s.rest_local(j).scale;
        if (j != root) p.local[j].translation = s.rest_local(j).translation;
      }
      scene->frames.push_back(Skin(s, scene->rest, w, p, m));
    }
  }
  return scene.get();
}

void BM_CesiumManFrame(benchmark::State& state) {
  const SkinningMethod m = state.range(0) ? SkinningMethod::kDqs : SkinningMethod::kLbs;
  const Scene* scene = CesiumScene(m);
  if (!scene) { state.SkipWithError("CesiumMan.glb not found (shared sample assets absent)"); return; }
  RunWarmFrames(state, *scene, m, 1);
  state.SetLabel(state.range(0) ? "dqs" : "lbs");
}
BENCHMARK(BM_CesiumManFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

const Scene& TreeScene(int joints, int vertices, SkinningMethod m) {
  static std::map<std::tuple<int, int, int>, std::unique_ptr<Scene>> cache;
  auto& scene = cache[{joints, vertices, static_cast<int>(m)}];
  if (!scene) {
    testing::TreeCharacter c = testing::MakeTreeCharacter(joints, vertices);
    scene = std::make_unique<Scene>(MakeScene(c.skeleton, c.rest, c.weights, 8, m));
  }
  return *scene;
}

// The generated 50-joint character at 20,000 vertices, and the vertex-scaling curve.
void BM_TreeFrame(benchmark::State& state) {
  const SkinningMethod m = state.range(2) ? SkinningMethod::kDqs : SkinningMethod::kLbs;
  RunWarmFrames(state, TreeScene(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), m), m,
                static_cast<int>(state.range(3)));
  state.SetLabel(std::string(state.range(2) ? "dqs" : "lbs") + " threads=" + std::to_string(state.range(3)));
}
BENCHMARK(BM_TreeFrame)
    ->Args({50, 5000, 0, 1})->Args({50, 10000, 0, 1})->Args({50, 20000, 0, 1})->Args({50, 40000, 0, 1})
    ->Args({50, 20000, 1, 1})->Args({50, 20000, 0, 2})->Args({50, 20000, 1, 2})
    ->Unit(benchmark::kMillisecond);

// Frames: a whole sequence of F frames, frame by frame (time per call grows with F).
void BM_TreeSequence(benchmark::State& state) {
  const int frames = static_cast<int>(state.range(0));
  testing::TreeCharacter c = testing::MakeTreeCharacter(50, 10000);
  const Scene scene = MakeScene(c.skeleton, c.rest, c.weights, frames, SkinningMethod::kLbs);
  auto fitter = PoseFitter::CreateForMesh({&scene.skeleton, &scene.rest, &scene.weights});
  for (auto _ : state) {
    std::vector<Pose> poses;
    PoseFitReport report;
    if (!fitter->Fit(scene.frames, &poses, &report).ok()) std::abort();
    state.counters["ms_per_frame"] = report.time_ms / frames;
  }
  state.counters["frames"] = frames;
}
BENCHMARK(BM_TreeSequence)->Arg(4)->Arg(8)->Arg(16)->Unit(benchmark::kMillisecond)->Iterations(2);

// Backends side by side (docs/benchmarks.md): the same warm-started frames, and a 30-frame window with
// smoothness, on the built-in solver and on Ceres. Args: case, backend (0 builtin, 1 ceres), and for
// Ceres the linear solver (0 the default: PoseFitOptions::ceres_linear_solver; 1 SPARSE_NORMAL_CHOLESKY;
// 2 DENSE_QR).
PoseFitOptions BackendOptions(const benchmark::State& state, SkinningMethod method) {
  PoseFitOptions options;
  options.method = method;
  options.backend = state.range(1) ? FitBackend::kCeres : FitBackend::kBuiltin;
  if (state.range(2) == 1) options.ceres_linear_solver = ceres::SPARSE_NORMAL_CHOLESKY;
  if (state.range(2) == 2) options.ceres_linear_solver = ceres::DENSE_QR;
  return options;
}

void BM_BackendFrame(benchmark::State& state) {
  // 0, 1: CesiumMan LBS, DQS; 2: tree 50 joints 20k LBS; 3: CesiumMan LBS with a Huber loss.
  const int which = static_cast<int>(state.range(0));
  const SkinningMethod m = which == 1 ? SkinningMethod::kDqs : SkinningMethod::kLbs;
  const Scene* scene = which == 2 ? &TreeScene(50, 20000, m) : CesiumScene(m);
  if (!scene) { state.SkipWithError("CesiumMan.glb not found (shared sample assets absent)"); return; }
  PoseFitOptions options = BackendOptions(state, m);
  if (which == 3) options.loss = {RobustLoss::kHuber, 0.01};
  RunWarmFrames(state, *scene, options);
  static const char* names[] = {"cesiumman lbs", "cesiumman dqs", "tree 50 joints 20k lbs", "cesiumman lbs huber:0.01"};
  state.SetLabel(std::string(names[which]) + (state.range(1) ? " ceres" : " builtin"));
}
BENCHMARK(BM_BackendFrame)
    ->Args({0, 0, 0})->Args({0, 1, 0})->Args({0, 1, 1})->Args({0, 1, 2})
    ->Args({1, 0, 0})->Args({1, 1, 0})->Args({1, 1, 1})
    ->Args({2, 0, 0})->Args({2, 1, 0})->Args({2, 1, 1})
    ->Args({3, 0, 0})->Args({3, 1, 0})->Args({3, 1, 1})
    ->Unit(benchmark::kMillisecond);

// CesiumMan's walk, 30 frames as one window with smoothness (a smoothing pass), each frame starting
// from its own frame-by-frame solution.
void BM_BackendWindow(benchmark::State& state) {
  const Scene* scene = CesiumScene(SkinningMethod::kLbs);
  if (!scene) { state.SkipWithError("CesiumMan.glb not found (shared sample assets absent)"); return; }
  const std::span<const Points3d> window(scene->frames.data(), 30);
  std::vector<Pose> start;
  PoseFitReport report;
  auto per_frame = PoseFitter::CreateForMesh({&scene->skeleton, &scene->rest, &scene->weights});
  if (!per_frame.ok() || !per_frame->Fit(window, &start, &report).ok()) { state.SkipWithError("frame fit failed"); return; }
  PoseFitOptions options = BackendOptions(state, SkinningMethod::kLbs);
  options.window = 30;
  options.smoothness_weight = 1e-4;
  options.rmse_tolerance = 0;  // minimise data and smoothness both (the frames alone fit exactly)
  auto fitter = PoseFitter::CreateForMesh({&scene->skeleton, &scene->rest, &scene->weights}, options);
  if (!fitter.ok()) { state.SkipWithError(fitter.status().message().c_str()); return; }
  double iterations = 0, rmse = 0;
  for (auto _ : state) {
    std::vector<Pose> poses = start;
    if (!fitter->Fit(window, &poses, &report).ok()) std::abort();
    iterations = report.frames[0].iterations;
    rmse = report.max_rmse_relative();
  }
  state.counters["iterations"] = iterations;
  state.counters["max_rmse_rel"] = rmse;
  state.counters["converged"] = report.status == PoseFitStatus::kConverged;
  state.SetLabel(std::string("cesiumman lbs, 30-frame window") + (state.range(1) ? " ceres" : " builtin"));
}
// The weight fit of the size: 10,000 vertices x 20 frames x 30 joints (LBS, exact frames of a
// random tree, k = 4), from scratch, on each backend. One fit per row (the Ceres one takes seconds).
void BM_BackendWeights(benchmark::State& state) {
  static const testing::FitScene scene = testing::MakeFitScene(30, 10000, 20, SkinningMethod::kLbs, 11);
  WeightFitProblem problem;
  problem.rest = &scene.rest;
  problem.skinning = scene.skinning;
  problem.frames = scene.frames;
  WeightFitOptions options;
  options.backend = state.range(1) ? FitBackend::kCeres : FitBackend::kBuiltin;
  double rmse = 0;
  for (auto _ : state) {
    SkinWeights weights;
    WeightFitReport report;
    if (!FitWeights(problem, options, &weights, &report).ok()) std::abort();
    rmse = report.rmse_after / scene.diagonal;
  }
  state.counters["rmse_rel"] = rmse;
  state.SetLabel(std::string("weights 10k x 20 frames x 30 joints") + (state.range(1) ? " ceres" : " builtin"));
}
BENCHMARK(BM_BackendWeights)->Args({0, 0, 0})->Args({0, 1, 0})->Unit(benchmark::kMillisecond)->Iterations(1);

BENCHMARK(BM_BackendWindow)->Args({0, 0, 0})->Args({0, 1, 0})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace rigsolve

BENCHMARK_MAIN();
