// Skinning decomposition (issue 6): Decompose (fitting/decompose.h) on generated LBS sequences of
// tests/common/generated_sequences.h (smooth bends up to 45°, twists up to 25°, root motion), with the
// true bone count, one thread and default options (the mesh's triangles given). The headline case is
// 4,000 vertices x 100 frames x 8 bones (issue: under 5 s on one core), on the tube and on the creature;
// then the tube's scaling in vertices, frames and bones around it, and larger creatures up to 30 bones
// (40 alternations). Each case runs once (Iterations(1)).
//
// Counters: V, F, B; rmse_pct, the final RMSE in percent of the rest bounding-box diagonal (issue:
// below 0.01), and rmse_init_pct after the clustering; iterations, the alternations run; init_s and
// alternate_s, the stages' wall times (the report's); baseline_s, one FitWeights from the true
// transforms plus one FitTransforms from the true weights on the same data, measured in the same run
// (the least of three), and x_baseline, the decomposition's time over it (how many such passes the
// whole decomposition costs). Both in process CPU seconds, as the CPU column (on a shared machine the
// wall times stretch with the load; one thread's CPU time much less).
//
//   build/release/bench/decompose_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <algorithm>
#include <ctime>
#include <string>

#include "common/generated_sequences.h"
#include "rigsolve/fitting/decompose.h"
#include "rigsolve/fitting/transform_fit.h"
#include "rigsolve/fitting/weight_fit.h"

namespace rigsolve {
namespace {

using testing::GeneratedSequence;
using testing::SequenceParams;
using testing::SequenceShape;

// CPU seconds of the whole process (the fits may run on a pool thread even with one thread).
double ProcessCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// The baseline: one pass of each half of the alternation, from the truth, in process CPU seconds; -1 on
// failure.
double OneAlternation(const GeneratedSequence& g) {
  const double start = ProcessCpuSeconds();
  WeightFitProblem wp;
  wp.rest = &g.rest;
  wp.skinning = g.skinning;
  wp.frames = g.frames;
  SkinWeights weights;
  if (!FitWeights(wp, WeightFitOptions(), &weights).ok()) return -1;
  TransformFitProblem tp;
  tp.rest = &g.rest;
  tp.weights = &g.weights;
  tp.frames = g.frames;
  tp.num_joints = g.skeleton.num_joints();
  std::vector<std::vector<Affine3<double>>> transforms;
  if (!FitTransforms(tp, TransformFitOptions(), &transforms).ok()) return -1;
  return ProcessCpuSeconds() - start;
}

// state.range: vertices, frames, bones; the generator's seed and the alternations' cap from the capture.
void BM_Decompose(benchmark::State& state, SequenceShape shape, int max_iterations, unsigned seed = 1) {
  SequenceParams p;
  p.shape = shape;
  p.vertices = static_cast<int>(state.range(0));
  p.frames = static_cast<int>(state.range(1));
  p.bones = static_cast<int>(state.range(2));
  p.method = SkinningMethod::kLbs;
  p.seed = seed;
  const GeneratedSequence g = testing::MakeSequence(p);
  double baseline = OneAlternation(g);
  for (int i = 0; i < 2 && baseline >= 0; ++i) baseline = std::min(baseline, OneAlternation(g));  // least of 3
  if (baseline < 0) {
    state.SkipWithError("baseline fit failed");
    return;
  }
  DecomposeProblem problem;
  problem.rest = &g.rest;
  problem.frames = g.frames;
  problem.triangles = g.triangles;
  DecomposeOptions options;
  options.num_bones = p.bones;
  options.num_threads = 1;
  options.max_iterations = max_iterations;
  DecomposeResult result;
  double cpu = 0;
  for (auto _ : state) {
    const double start = ProcessCpuSeconds();
    const Status status = Decompose(problem, options, &result);
    if (!status.ok()) {
      state.SkipWithError(status.message().c_str());
      return;
    }
    cpu += ProcessCpuSeconds() - start;
  }
  const DecomposeReport& r = result.report;
  int iterations = 0;
  for (const DecomposeIteration& it : r.iterations) iterations += it.stage == "alternate";
  state.counters["V"] = static_cast<double>(g.rest.rows());
  state.counters["F"] = p.frames;
  state.counters["B"] = p.bones;
  state.counters["rmse_pct"] = 100 * r.rmse / r.bbox_diagonal;
  state.counters["rmse_init_pct"] = 100 * r.rmse_init / r.bbox_diagonal;
  state.counters["iterations"] = iterations;
  state.counters["bones_used"] = r.num_bones_used;
  state.counters["swaps"] = r.num_bone_swaps;
  state.counters["reseeds"] = r.num_reseeded;
  state.counters["init_s"] = r.time_init;
  state.counters["alternate_s"] = r.time_alternate;
  state.counters["baseline_s"] = baseline;
  state.counters["x_baseline"] = cpu / static_cast<double>(state.iterations()) / baseline;
}

void Once(benchmark::internal::Benchmark* b) {
  b->ArgNames({"V", "F", "B"})->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime()->MeasureProcessCPUTime();
}

// The headline case on both shapes (default options: 30 alternations at most).
BENCHMARK_CAPTURE(BM_Decompose, tube, SequenceShape::kTube, 30)->Apply(Once)->Args({4000, 100, 8});
BENCHMARK_CAPTURE(BM_Decompose, creature, SequenceShape::kCreature, 30)->Apply(Once)->Args({4000, 100, 8});
// Scaling on the tube around the headline case (which completes each series).
BENCHMARK_CAPTURE(BM_Decompose, tube_vertices, SequenceShape::kTube, 30)
    ->Apply(Once)->Args({1000, 100, 8})->Args({2000, 100, 8})->Args({8000, 100, 8});
BENCHMARK_CAPTURE(BM_Decompose, tube_frames, SequenceShape::kTube, 30)
    ->Apply(Once)->Args({4000, 25, 8})->Args({4000, 50, 8})->Args({4000, 200, 8});
BENCHMARK_CAPTURE(BM_Decompose, tube_bones, SequenceShape::kTube, 30)
    ->Apply(Once)->Args({4000, 100, 4})->Args({4000, 100, 16});
// Larger creatures, up to the 30 bones, with 40 alternations (the harder local minima need
// the bone swaps' trials); the 24-bone one with the generator's seed 3.
BENCHMARK_CAPTURE(BM_Decompose, creature_large, SequenceShape::kCreature, 40)
    ->Apply(Once)->Args({8000, 60, 20})->Args({10000, 50, 30});
BENCHMARK_CAPTURE(BM_Decompose, creature_large_seed3, SequenceShape::kCreature, 40, 3u)
    ->Apply(Once)->Args({12000, 60, 24});

}  // namespace
}  // namespace rigsolve

BENCHMARK_MAIN();
